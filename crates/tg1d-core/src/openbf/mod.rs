//! openBF models as input (docs/model.md §10, docs/model.md §10): read an openBF YAML network (SI
//! units) into a network problem of §9 (CGS units).
//!
//! Both flavours of openBF files are read: the older one (keys with spaces, `project name`,
//! `inlet: Q`, `inlet file`, `inlet number`, `outlet: wk3|wk2|reflection`) and the newer one
//! (keys with underscores, `project_name`, a top-level `inlet_file`, outlets told by their keys).
//! A key is normalized by turning spaces and `-` into `_` before it is looked up, so
//! `gamma profile`, `gamma_profile` and `visco-elastic`/`visco_elastic` are the same key.
//!
//! **Mapping** (openBF's `src/initialise.jl` of its 2018-2023 releases, and `src/vessel.jl`,
//! `src/network.jl` of its current one; differences are named):
//!
//! - mesh: `N = max(5, M, ceil(L / 1 mm))` uniform elements (`meshVessel`), `M` absent = 5;
//!   [`MeshRule::Balanced`] coarsens each vessel to its own wave speed for the common `dt`;
//! - radius: `R0`, or `Rp`/`Rd` tapered linearly in `z` (initialise.jl: `radius_slope =
//!   (Rd - Rp)/L`, `R0[i] = radius_slope z_i + Rp`), `A0 = pi R(z)^2` at every node. (openBF's
//!   current `vessel.jl` writes `radius_slope = (Rd - Rp)/(M - 1)` times `(i - 1) dx`, which
//!   tapers by `(Rd - Rp) dx` only: a slip; the true linear taper is used here.)
//! - wall thickness: `h0`, or Avolio's fit on the mean radius `(Rp + Rd)/2` (initialise.jl:
//!   `Rmean = 0.5 (Rp + Rd)`, `computeThickness`), one value per vessel. (Current openBF
//!   evaluates the fit at every node's radius; docs/model.md §10 and the older code use the mean.)
//! - `beta0 = (4/3) E h0 / R(z)` at every node, with the local radius (both versions:
//!   `beta = sqrt(pi/A0) h0 E / (1 - 0.5^2)`), `beta1 = 1/2`, `alpha = 1`;
//! - friction `Kr = 2 (gamma + 2) pi mu / rho`, `gamma_profile` default 9 (docs/model.md §10 and
//!   initialise.jl `computeViscousTerm`; current openBF defaults to 2);
//! - `Pext` default 0; outlets: `wk3` (`R1`, `R2`, `Cc`, optional `Pout`), `wk2` (`R1` the
//!   resistance, `Cc`: `r1 = 0`, `r2 = R1`, docs/model.md §10), `reflection` (`Rt`). Without an `outlet`
//!   key the kind follows the keys given, as current openBF does: `R2` present is a wk3, `R1`
//!   and `Cc` a wk2, `Rt` a reflection. `outlet: wk3` without `R2` (the in-vitro model) is read
//!   as the wk2 it describes (current openBF: "WK3 is activated when R2 is provided").
//! - graph: a vessel runs from `sn` to `tn`. At a node where vessels end and others start they
//!   meet at a junction: one ending and one starting (`k = 2`) with total pressure, any other
//!   junction with static pressure (openBF's conjunction / bifurcation / anastomosis choice,
//!   docs/model.md §9). A node where one vessel starts and none ends is an inlet (a periodic flux from the
//!   inlet file); a node where vessels end and none starts gives each of them its own outlet.
//! - inlet file: two columns `t` (s), `Q` (m³/s), one cycle; its period is its last time
//!   (openBF's `Heart`: `cardiac_period = input_data[end, 1]`). A file that starts at
//!   `t0 > 0` gets the sample `(0, Q_last)` in front (the periodic continuation, so the data
//!   span `[0, T]` and wrap continuously); samples out of time order (a digitized curve) are
//!   sorted by time; a file whose last value differs from its first
//!   (one that stops a sample short of the end) wraps with that jump at every cycle start,
//!   exactly as openBF's interpolation does. The file is the vessel's `inlet file`, else the
//!   top-level `inlet_file`, else `<project_name>_inlet.dat` (openBF's `get_inlet_file`),
//!   relative to the YAML's folder.
//! - units: m -> cm (x100), Pa -> dyn/cm² (x10), m³/s -> cm³/s (x1e6), Pa s/m³ -> dyn s/cm⁵
//!   (x1e-5), m³/Pa -> cm⁵/dyn (x1e5), kg/m³ -> g/cm³ (x1e-3), Pa s -> poise (x10).
//!
//! **Time step.** `dt = None`: `dt_max = DT_SAFETY * CFL_LIMIT * min over all nodes of
//! h / (c0 (1 + m))`, with `h` the smaller element beside the node, `c0 = sqrt(beta0 beta1 /
//! rho)` the rest-state wave speed, `m = max |Q_in| / (A0 c0)` the peak inflow speed at the
//! inlets in units of their wave speed (the flow adds `|u|` to `|lambda|`), and `DT_SAFETY =
//! 0.7` (the margin for faster flow in branches and the rise of `c` with pressure); then rounded
//! down so that an integer number of steps makes one cycle:
//! `dt = T / ceil(T / dt_max)`. A given `dt` is used as it is, with `ceil(n_cycles T / dt)`
//! steps. `n_cycles = None` takes the file's `solver: cycles`, or [`DEFAULT_CYCLES`].
//!
//! Keys that only steer openBF's own solver or output (`Ccfl`, `jump`,
//! `convergence_tolerance`, `write_results`, `output_directory`, `to_save`, `inlet number`)
//! are read and have no effect; a model key tg1d does not model (`Rc`,
//! `inlet_impedance_matching: true`, a non-zero `initial_flow` or `initial_pressure`) is an
//! error that says so; an unknown key is an error listing the known ones.
//!
//! **Visco-elastic walls** (docs/model.md §14): `phi` (Pa s) gives `Gamma = (2/3) sqrt(pi) phi
//! h0` (Alastruey et al. 2011), `Cv` (m²/s) gives `Gamma = Cv rho sqrt(A0)` (openBF's own
//! `Cv = Gamma / (rho sqrt(A0))`), and `visco-elastic: true` alone openBF's built-in `Gamma =
//! 0.6 + 0.0015 / (2 R0)` (SI, current `src/vessel.jl`); kg/s -> g/s (x1e3). Both `phi` and
//! `Cv`, or either with `visco-elastic: false`, is an error; `phi: 0`, `Cv: 0` ask for nothing.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use yaml_rust2::{Yaml, YamlLoader};

use crate::error::{Result, Tg1dError};
use crate::forward::CFL_LIMIT;
use crate::mesh::Mesh;
use crate::model::{Condition, Series, Vessel};
use crate::network::{Junction, JunctionPressure, NetProblem, Network};
use serde::{Deserialize, Serialize};

mod parts;
mod read;

pub use parts::{openbf_default_gamma, openbf_gamma_from_phi};
use read::{read_inlet, yaml_text};

/// Safety factor on the CFL limit of the rest state when `dt` is chosen (module docs).
pub const DT_SAFETY: f64 = 0.7;
/// Number of cycles when neither the caller nor the file (`solver: cycles`) gives one.
pub const DEFAULT_CYCLES: usize = 10;
/// Default velocity-profile exponent (docs/model.md §10).
pub const DEFAULT_GAMMA_PROFILE: f64 = 9.0;

const M_TO_CM: f64 = 100.0;
const PA_TO_CGS: f64 = 10.0;
const FLOW_SI_TO_CGS: f64 = 1e6;
const RES_SI_TO_CGS: f64 = 1e-5;
const COMP_SI_TO_CGS: f64 = 1e5;
const RHO_SI_TO_CGS: f64 = 1e-3;
const MU_SI_TO_CGS: f64 = 10.0;

const TOP_KEYS: &[&str] = &[
    "project_name",
    "inlet_file",
    "write_results",
    "output_directory",
    "results_folder",
    "blood",
    "solver",
    "network",
];
const SOLVER_KEYS: &[&str] = &["Ccfl", "cycles", "jump", "convergence_tolerance"];
const BLOOD_KEYS: &[&str] = &["rho", "mu"];
const VESSEL_KEYS: &[&str] = &[
    "label",
    "sn",
    "tn",
    "L",
    "E",
    "R0",
    "Rp",
    "Rd",
    "h0",
    "M",
    "Pext",
    "gamma_profile",
    "visco_elastic",
    "phi",
    "Cv",
    "inlet",
    "inlet_file",
    "inlet_number",
    "outlet",
    "R1",
    "R2",
    "Cc",
    "Rt",
    "Pout",
    "to_save",
];
/// Keys of openBF models that tg1d does not model, with what they mean.
const UNMODELLED: &[(&str, &str)] = &[
    ("Rc", "a catheter in the lumen"),
    (
        "inlet_impedance_matching",
        "an outlet R1 matched to the vessel's impedance",
    ),
    ("initial_flow", "an initial flow other than rest"),
    ("initial_pressure", "an initial pressure other than rest"),
];

/// An openBF model read into tg1d: the problem and what the file said about it.
#[derive(Clone, Debug)]
pub struct OpenBfModel {
    /// the network problem (CGS)
    pub problem: NetProblem,
    /// `project_name` (or the file's stem)
    pub project_name: String,
    /// the cycle period (s): the longest period of the inlet files
    pub period: f64,
    /// number of cycles run
    pub n_cycles: usize,
    /// steps per cycle (`period / dt` when dt was chosen, else the rounded-up ratio)
    pub steps_per_cycle: usize,
    /// per vessel, in the network's order: openBF's `(sn, tn)`
    pub nodes: Vec<(i64, i64)>,
    /// per junction, in the network's order: its graph node
    pub junction_nodes: Vec<i64>,
    /// how the file was read where it needed a reading (`outlet: wk3` without `R2`, inlet
    /// samples sorted or completed), one sentence each
    pub notes: Vec<String>,
}

/// Read an openBF YAML file into a network problem (see the module docs).
pub fn load(path: &Path, dt: Option<f64>, n_cycles: Option<usize>) -> Result<NetProblem> {
    Ok(load_model(path, dt, n_cycles)?.problem)
}

/// [`load`] from the text of a YAML file; inlet files are read relative to `base_dir`.
pub fn load_str(
    yaml: &str,
    base_dir: &Path,
    dt: Option<f64>,
    n_cycles: Option<usize>,
) -> Result<NetProblem> {
    Ok(load_model_str(yaml, base_dir, "<string>", dt, n_cycles)?.problem)
}

/// [`load`], with what the file said about the run.
pub fn load_model(path: &Path, dt: Option<f64>, n_cycles: Option<usize>) -> Result<OpenBfModel> {
    load_model_with(
        path,
        &LoadOptions {
            dt,
            n_cycles,
            mesh: MeshRule::OpenBf,
        },
    )
}

/// [`load_str`], with what the file said about the run; `file` names the source in messages.
pub fn load_model_str(
    yaml: &str,
    base_dir: &Path,
    file: &str,
    dt: Option<f64>,
    n_cycles: Option<usize>,
) -> Result<OpenBfModel> {
    load_model_str_with(
        yaml,
        base_dir,
        file,
        &LoadOptions {
            dt,
            n_cycles,
            mesh: MeshRule::OpenBf,
        },
    )
}

/// The one YAML document of a model file.
fn one_document(yaml: &str, file: &str) -> Result<Yaml> {
    let mut docs = YamlLoader::load_from_str(yaml).map_err(|e| {
        Tg1dError::data(
            "openBF model",
            format!("{file} is not valid YAML: {e} -- fix the syntax"),
        )
    })?;
    match docs.len() {
        1 => Ok(docs.remove(0)),
        0 => Err(Tg1dError::data(
            "openBF model",
            format!("{file} is empty -- give an openBF model"),
        )),
        n => Err(Tg1dError::data(
            "openBF model",
            format!("{file} holds {n} YAML documents -- give one model per file"),
        )),
    }
}

/// How [`load_model_with`] meshes the vessels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshRule {
    /// openBF's: `max(5, M, ceil(L / 1 mm))` uniform elements per vessel
    #[default]
    #[serde(rename = "openbf")]
    OpenBf,
    /// each vessel's elements sized to its own wave speed for the common `dt`: openBF's mesh
    /// coarsened (never refined) until the vessel's CFL number reaches the margin the fastest
    /// vessel sets, at least 5 elements (docs/model.md §10)
    Balanced,
}

/// The options of [`load_model_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LoadOptions {
    /// the time step (None: the stable one of the module docs)
    pub dt: Option<f64>,
    /// cycles (None: the file's `solver: cycles`, or [`DEFAULT_CYCLES`])
    pub n_cycles: Option<usize>,
    /// the meshes
    pub mesh: MeshRule,
}

/// [`load_model`] with every option.
pub fn load_model_with(path: &Path, opts: &LoadOptions) -> Result<OpenBfModel> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        Tg1dError::data(
            "openBF model",
            format!(
                "cannot read {}: {e} -- give the path of an openBF .yaml file",
                path.display()
            ),
        )
    })?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut m = load_model_str_with(&text, &base, &path.display().to_string(), opts)?;
    if m.project_name.is_empty() {
        m.project_name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
    }
    Ok(m)
}

/// [`load_model_str`] with every option.
pub fn load_model_str_with(
    yaml: &str,
    base_dir: &Path,
    file: &str,
    opts: &LoadOptions,
) -> Result<OpenBfModel> {
    let doc = one_document(yaml, file)?;
    let cx = Ctx {
        file,
        base_dir,
        notes: Default::default(),
    };
    cx.model(&doc, opts)
}

/// Where we are, for messages.
struct Ctx<'a> {
    file: &'a str,
    base_dir: &'a Path,
    notes: std::cell::RefCell<Vec<String>>,
}

/// A mapping with normalized keys: normalized key -> (key as written, value).
struct Map<'y> {
    entries: BTreeMap<String, (String, &'y Yaml)>,
    /// "the top level", "section `blood`", "vessel 'aorta' (network entry 3)"
    place: String,
}

impl<'a> Ctx<'a> {
    fn model(&self, doc: &Yaml, opts: &LoadOptions) -> Result<OpenBfModel> {
        let (dt, n_cycles) = (opts.dt, opts.n_cycles);
        let top = self.map(doc, "the top level".into(), TOP_KEYS, false)?;
        let project_name = self.string_opt(&top, "project_name")?.unwrap_or_default();
        let top_inlet = self.string_opt(&top, "inlet_file")?;

        // blood
        let (_, bv) = self.get(&top, "blood").ok_or_else(|| {
            self.err(
                "the top level",
                "blood",
                "is missing -- give `blood: {rho: ..., mu: ...}` (SI)",
            )
        })?;
        let blood = self.map(bv, "section `blood`".into(), BLOOD_KEYS, false)?;
        let rho =
            self.positive(&blood, "rho", "the blood density in kg/m^3, e.g. 1060")? * RHO_SI_TO_CGS;
        let mu = self.positive(&blood, "mu", "the dynamic viscosity in Pa s, e.g. 0.004")?
            * MU_SI_TO_CGS;

        // solver: only `cycles` matters to tg1d
        let mut file_cycles = None;
        if let Some((_, sv)) = self.get(&top, "solver") {
            let solver = self.map(sv, "section `solver`".into(), SOLVER_KEYS, false)?;
            if let Some(c) = self.int_opt(&solver, "cycles")? {
                if c < 1 {
                    return Err(self.err(
                        &solver.place,
                        "cycles",
                        format!("must be >= 1 (got {c})"),
                    ));
                }
                file_cycles = Some(c as usize);
            }
            for k in ["Ccfl", "jump", "convergence_tolerance"] {
                self.num_opt(&solver, k)?; // must be numbers, if given; tg1d picks its own dt
            }
        }

        // network entries
        let (_, nv) = self.get(&top, "network").ok_or_else(|| {
            self.err(
                "the top level",
                "network",
                "is missing -- give the list of vessels",
            )
        })?;
        let Yaml::Array(entries) = nv else {
            return Err(self.err(
                "the top level",
                "network",
                format!("must be a list of vessels (got {})", yaml_text(nv)),
            ));
        };
        if entries.is_empty() {
            return Err(self.err(
                "the top level",
                "network",
                "has no vessel -- list at least one",
            ));
        }
        let mut raws = Vec::with_capacity(entries.len());
        let mut labels = BTreeSet::new();
        for (i, e) in entries.iter().enumerate() {
            // the label first, so that every later message names the vessel
            let entry = match e {
                Yaml::Hash(h) => match h.get(&Yaml::String("label".into())) {
                    Some(Yaml::String(l)) => format!("vessel '{l}' (network entry {})", i + 1),
                    _ => format!("network entry {}", i + 1),
                },
                _ => format!("network entry {}", i + 1),
            };
            let pre = self.map(e, entry, VESSEL_KEYS, true)?;
            let label = self.string_opt(&pre, "label")?.ok_or_else(|| {
                self.err(
                    &pre.place,
                    "label",
                    "is missing -- name every vessel with `label`",
                )
            })?;
            let place = format!("vessel '{label}' (network entry {})", i + 1);
            if !labels.insert(label.clone()) {
                return Err(self.err(
                    &place,
                    "label",
                    format!("'{label}' names two vessels -- give each its own label"),
                ));
            }
            let m = Map {
                entries: pre.entries,
                place,
            };
            raws.push((label, m));
        }

        // graph
        let mut nodes = Vec::with_capacity(raws.len());
        for (_, m) in &raws {
            let sn = self.int_opt(m, "sn")?.ok_or_else(|| {
                self.err(
                    &m.place,
                    "sn",
                    "is missing -- give the vessel's source node `sn`",
                )
            })?;
            let tn = self.int_opt(m, "tn")?.ok_or_else(|| {
                self.err(
                    &m.place,
                    "tn",
                    "is missing -- give the vessel's target node `tn`",
                )
            })?;
            if sn < 1 || tn < 1 {
                return Err(self.err(
                    &m.place,
                    "sn",
                    format!("node numbers must be >= 1 (sn = {sn}, tn = {tn})"),
                ));
            }
            if sn == tn {
                return Err(self.err(
                    &m.place,
                    "tn",
                    format!("sn = tn = {sn}: a vessel must join two different nodes"),
                ));
            }
            nodes.push((sn, tn));
        }
        let max_node = nodes.iter().map(|&(s, t)| s.max(t)).max().unwrap_or(1);
        let used: BTreeSet<i64> = nodes.iter().flat_map(|&(s, t)| [s, t]).collect();
        if let Some(gap) = (1..=max_node).find(|n| !used.contains(n)) {
            return Err(self.err(
                "the network",
                "sn",
                format!(
                    "node {gap} has no vessel (nodes run 1..{max_node}, as openBF numbers them) -- \
                     check the `sn`/`tn` of the vessels near it for a typo, or renumber the nodes"
                ),
            ));
        }
        let mut ending: BTreeMap<i64, Vec<usize>> = BTreeMap::new();
        let mut starting: BTreeMap<i64, Vec<usize>> = BTreeMap::new();
        for (v, &(sn, tn)) in nodes.iter().enumerate() {
            starting.entry(sn).or_default().push(v);
            ending.entry(tn).or_default().push(v);
        }

        // vessels
        let mut vessels = Vec::with_capacity(raws.len());
        for (label, m) in &raws {
            vessels.push((label.clone(), self.vessel(m, rho, mu, None)?));
        }

        // junctions, inlets, outlets
        let name = |v: usize| raws[v].0.as_str();
        let mut junctions = Vec::new();
        let mut junction_nodes = Vec::new();
        let mut inlets = Vec::new();
        let mut outlets = Vec::new();
        let mut period: f64 = 0.0;
        let empty = Vec::new();
        for &node in &used {
            let ends = ending.get(&node).unwrap_or(&empty);
            let starts = starting.get(&node).unwrap_or(&empty);
            if ends.is_empty() {
                if starts.len() > 1 {
                    let list: Vec<&str> = starts.iter().map(|&v| name(v)).collect();
                    return Err(self.err(
                        "the network",
                        "sn",
                        format!(
                            "node {node} starts vessels {} and no vessel ends there: an inlet node starts \
                             one vessel -- add the vessel that feeds them, or give each its own inlet node",
                            list.join(", ")
                        ),
                    ));
                }
                let v = starts[0];
                let (series, t_end) =
                    self.inlet(&raws[v].1, &project_name, top_inlet.as_deref())?;
                period = period.max(t_end);
                inlets.push((name(v).to_string(), Condition::Flux(series)));
            } else if starts.is_empty() {
                for &v in ends {
                    outlets.push((name(v).to_string(), self.outlet(&raws[v].1, node)?));
                }
            } else {
                let pressure = if ends.len() == 1 && starts.len() == 1 {
                    JunctionPressure::Total
                } else {
                    JunctionPressure::Static
                };
                let p: Vec<&str> = ends.iter().map(|&v| name(v)).collect();
                let c: Vec<&str> = starts.iter().map(|&v| name(v)).collect();
                junctions.push(Junction::new(&p, &c, pressure));
                junction_nodes.push(node);
            }
        }
        // keys that belong to the other kind of end
        for (v, (_, m)) in raws.iter().enumerate() {
            let (sn, tn) = nodes[v];
            if !ending.get(&sn).unwrap_or(&empty).is_empty() {
                for k in ["inlet", "inlet_file", "inlet_number"] {
                    if let Some((raw, _)) = self.get(m, k) {
                        return Err(self.err(
                            &m.place,
                            raw,
                            format!("the vessel starts at node {sn}, where another vessel ends (a junction, not an inlet) -- remove `{raw}` or fix `sn`"),
                        ));
                    }
                }
            }
            if !starting.get(&tn).unwrap_or(&empty).is_empty() {
                for k in ["outlet", "R1", "R2", "Cc", "Rt", "Pout"] {
                    if let Some((raw, _)) = self.get(m, k) {
                        return Err(self.err(
                            &m.place,
                            raw,
                            format!("the vessel ends at node {tn}, where another vessel starts (a junction, not an outlet) -- remove `{raw}` or fix `tn`"),
                        ));
                    }
                }
            }
        }

        let network = Network::new(vessels, junctions, inlets, outlets)
            .map_err(|e| self.err("the network", "network", format!("{e}")))?;
        let n_cycles = n_cycles.or(file_cycles).unwrap_or(DEFAULT_CYCLES);
        if n_cycles == 0 {
            return Err(Tg1dError::input("n_cycles", "must be at least 1"));
        }
        let (dt, steps_per_cycle) = match dt {
            Some(dt) => {
                if !(dt > 0.0) || !dt.is_finite() {
                    return Err(Tg1dError::input(
                        "dt",
                        format!("must be finite and > 0 (got {dt})"),
                    ));
                }
                (dt, (period / dt - 1e-9).ceil().max(1.0) as usize)
            }
            None => {
                let dt_max = stable_dt(&network);
                let k = (period / dt_max).ceil().max(1.0);
                (period / k, k as usize)
            }
        };
        let network = match opts.mesh {
            MeshRule::OpenBf => network,
            MeshRule::Balanced => self.balanced(&raws, network, dt, rho, mu)?,
        };
        let n_steps = ((n_cycles as f64 * period / dt) - 1e-9).ceil().max(1.0) as usize;
        let problem = NetProblem::new(network, dt, n_steps, None)?;
        let order: Vec<usize> = (0..problem.network.len())
            .map(|i| {
                raws.iter()
                    .position(|(l, _)| l == problem.network.name(i))
                    .unwrap_or(i)
            })
            .collect();
        Ok(OpenBfModel {
            problem,
            project_name,
            period,
            n_cycles,
            steps_per_cycle,
            nodes: order.iter().map(|&i| nodes[i]).collect(),
            junction_nodes,
            notes: self.notes.borrow().clone(),
        })
    }
}

impl<'a> Ctx<'a> {
    /// [`MeshRule::Balanced`]: every vessel's openBF mesh coarsened to `ceil(N dt / dt_v)`
    /// elements (`dt_v` its own stable step on openBF's mesh, [`vessel_dt`]), between 5 (or
    /// openBF's count if smaller) and openBF's count; a note says how many nodes it saved.
    fn balanced(
        &self,
        raws: &[(String, Map)],
        network: Network,
        dt: f64,
        rho: f64,
        mu: f64,
    ) -> Result<Network> {
        let m = inflow_speed(&network);
        let mut spec = network.spec().clone();
        let (mut before, mut after) = (0usize, 0usize);
        for (label, ves) in spec.vessels.iter_mut() {
            let n_el = ves.mesh.n_elements();
            // the vessel's CFL number grows by N'/N: N' = ceil(N dt / dt_v) keeps it at the
            // margin or below
            let fit = (n_el as f64 * dt / vessel_dt(ves, m)).ceil() as usize;
            let cells = fit.clamp(5.min(n_el), n_el);
            before += n_el + 1;
            after += cells + 1;
            if cells < n_el {
                let (_, map) = raws
                    .iter()
                    .find(|(l, _)| l == label)
                    .expect("a vessel of the file");
                *ves = self.vessel(map, rho, mu, Some(cells))?;
            }
        }
        self.note(format!(
            "meshes balanced for dt = {dt:.4e} s: {after} nodes instead of openBF's {before}"
        ));
        Network::try_from(spec).map_err(|e| self.err("the network", "network", format!("{e}")))
    }
}

/// The largest peak inflow speed `max |Q| / A0` of the inlets, in units of their rest wave
/// speed `c0`.
fn inflow_speed(net: &Network) -> f64 {
    let mut m: f64 = 0.0;
    for &(v, side, ref c) in net.conditions() {
        if let (crate::forward::Side::Inlet, Condition::Flux(s)) = (side, c) {
            let vs = net.vessel(v);
            let q = s.v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            m = m.max(q / vs.a0[0] / (vs.beta0[0] * vs.beta1 / vs.rho).sqrt());
        }
    }
    m
}

/// One vessel's stable step: `DT_SAFETY * CFL_LIMIT * min h / (c0 (1 + m))` over its nodes.
pub fn vessel_dt(vs: &Vessel, m: f64) -> f64 {
    let h = vs.mesh.h();
    let n = vs.mesh.n_nodes();
    let mut dt = f64::INFINITY;
    for i in 0..n {
        let hl = if i > 0 { h[i - 1] } else { f64::INFINITY };
        let hr = if i + 1 < n { h[i] } else { f64::INFINITY };
        let c = (vs.beta0[i] * vs.beta1 / vs.rho).sqrt();
        dt = dt.min(hl.min(hr) / (c * (1.0 + m)));
    }
    DT_SAFETY * CFL_LIMIT * dt
}

/// Avolio's wall thickness (m) for a lumen radius `r` (m): `r (0.2802 exp(-505.3 r) + 0.1324
/// exp(-11.14 r))` (openBF's `computeThickness`; docs/model.md §10 writes it with `r` in cm).
pub fn avolio_h0(r: f64) -> f64 {
    r * (0.2802 * (-505.3 * r).exp() + 0.1324 * (-11.14 * r).exp())
}

/// openBF's cell count: `max(5, M, ceil(L / 1 mm))`, `L` in m (`meshVessel`).
pub fn mesh_cells(l_si: f64, m: Option<usize>) -> usize {
    let by_length = (l_si * 1e3).ceil() as usize;
    5.max(m.unwrap_or(5)).max(by_length)
}

/// The time step of the module docs: `DT_SAFETY * CFL_LIMIT * min h / (c0 (1 + m))` over the
/// nodes of every vessel, `c0` the rest-state wave speed, `m` the largest peak inflow speed
/// `max |Q| / A0` of the inlets in units of their `c0`.
pub fn stable_dt(net: &Network) -> f64 {
    let m = inflow_speed(net);
    (0..net.len())
        .map(|v| vessel_dt(net.vessel(v), m))
        .fold(f64::INFINITY, f64::min)
}
