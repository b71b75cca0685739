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
use std::path::{Path, PathBuf};

use yaml_rust2::{Yaml, YamlLoader};

use crate::error::{Result, Tg1dError};
use crate::forward::CFL_LIMIT;
use crate::mesh::Mesh;
use crate::model::{Condition, Series, Vessel, Windkessel};
use crate::network::{Junction, JunctionPressure, NetProblem, Network};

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
    let mut m = load_model_str(&text, &base, &path.display().to_string(), dt, n_cycles)?;
    if m.project_name.is_empty() {
        m.project_name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
    }
    Ok(m)
}

/// [`load_str`], with what the file said about the run; `file` names the source in messages.
pub fn load_model_str(
    yaml: &str,
    base_dir: &Path,
    file: &str,
    dt: Option<f64>,
    n_cycles: Option<usize>,
) -> Result<OpenBfModel> {
    let docs = YamlLoader::load_from_str(yaml).map_err(|e| {
        Tg1dError::data(
            "openBF model",
            format!("{file} is not valid YAML: {e} -- fix the syntax"),
        )
    })?;
    let doc = match docs.as_slice() {
        [d] => d,
        [] => {
            return Err(Tg1dError::data(
                "openBF model",
                format!("{file} is empty -- give an openBF model"),
            ))
        }
        _ => {
            return Err(Tg1dError::data(
                "openBF model",
                format!(
                    "{file} holds {} YAML documents -- give one model per file",
                    docs.len()
                ),
            ))
        }
    };
    let cx = Ctx {
        file,
        base_dir,
        notes: Default::default(),
    };
    cx.model(doc, dt, n_cycles)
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

fn normalize(key: &str) -> String {
    key.trim().replace([' ', '-'], "_")
}

fn yaml_text(v: &Yaml) -> String {
    match v {
        Yaml::Real(s) | Yaml::String(s) => format!("{s:?}"),
        Yaml::Integer(i) => i.to_string(),
        Yaml::Boolean(b) => b.to_string(),
        Yaml::Null => "null (nothing)".into(),
        Yaml::Array(_) => "a list".into(),
        Yaml::Hash(_) => "a mapping".into(),
        _ => "an unreadable value".into(),
    }
}

impl<'a> Ctx<'a> {
    fn note(&self, n: String) {
        self.notes.borrow_mut().push(n);
    }

    fn err(&self, place: &str, key: &str, reason: impl std::fmt::Display) -> Tg1dError {
        let name = if key.is_empty() {
            "openBF model".to_string()
        } else {
            format!("openBF key {key}")
        };
        Tg1dError::input(name, format!("in {}, {place}: {reason}", self.file))
    }

    fn map<'y>(
        &self,
        v: &'y Yaml,
        place: String,
        known: &[&str],
        unmodelled: bool,
    ) -> Result<Map<'y>> {
        let Yaml::Hash(h) = v else {
            return Err(self.err(
                &place,
                "",
                format!("must be a mapping of keys to values (got {})", yaml_text(v)),
            ));
        };
        let mut entries = BTreeMap::new();
        for (k, val) in h {
            let raw = match k {
                Yaml::String(s) | Yaml::Real(s) => s.clone(),
                Yaml::Integer(i) => i.to_string(),
                Yaml::Boolean(b) => b.to_string(),
                other => {
                    return Err(self.err(
                        &place,
                        "",
                        format!("has a key that is {}", yaml_text(other)),
                    ))
                }
            };
            let norm = normalize(&raw);
            if unmodelled {
                if let Some((_, what)) = UNMODELLED.iter().find(|(u, _)| *u == norm) {
                    if !is_default_of_unmodelled(&norm, val) {
                        return Err(self.err(
                            &place,
                            &raw,
                            format!(
                                "tg1d does not model {what} (`{raw}: {}`) -- remove the key \
                                 (or set it to false / 0) to run the model without it",
                                yaml_text(val)
                            ),
                        ));
                    }
                    continue;
                }
            }
            if !known.contains(&norm.as_str()) {
                return Err(self.err(
                    &place,
                    &raw,
                    format!(
                        "unknown key `{raw}` -- the keys known here are {} (spaces or `-` may stand for `_`)",
                        known.join(", ")
                    ),
                ));
            }
            if let Some((first, _)) = entries.get(&norm) {
                return Err(self.err(
                    &place,
                    &raw,
                    format!("`{raw}` repeats `{first}` (the same key) -- keep one of the two"),
                ));
            }
            entries.insert(norm, (raw, val));
        }
        Ok(Map { entries, place })
    }

    fn get<'m, 'y>(&self, m: &'m Map<'y>, key: &str) -> Option<(&'m str, &'y Yaml)> {
        m.entries.get(key).map(|(raw, v)| (raw.as_str(), *v))
    }

    fn num_opt(&self, m: &Map, key: &str) -> Result<Option<f64>> {
        let Some((raw, v)) = self.get(m, key) else {
            return Ok(None);
        };
        let x = match v {
            Yaml::Integer(i) => *i as f64,
            // a YAML 1.2 float, or a plain scalar a YAML 1.1 reader would keep as a string
            // (`500.0e3`, an exponent without a sign): openBF reads both as numbers
            Yaml::Real(s) | Yaml::String(s) => s.trim().parse::<f64>().map_err(|_| {
                self.err(
                    &m.place,
                    raw,
                    format!(
                        "must be a number (got {}) -- write e.g. 5.0e5",
                        yaml_text(v)
                    ),
                )
            })?,
            other => {
                return Err(self.err(
                    &m.place,
                    raw,
                    format!(
                        "must be a number (got {}) -- write e.g. 5.0e5",
                        yaml_text(other)
                    ),
                ))
            }
        };
        if !x.is_finite() {
            return Err(self.err(&m.place, raw, format!("must be finite (got {x})")));
        }
        Ok(Some(x))
    }

    fn num(&self, m: &Map, key: &str, what: &str) -> Result<f64> {
        self.num_opt(m, key)?
            .ok_or_else(|| self.err(&m.place, key, format!("is missing -- give `{key}`, {what}")))
    }

    fn positive(&self, m: &Map, key: &str, what: &str) -> Result<f64> {
        let x = self.num(m, key, what)?;
        if !(x > 0.0) {
            return Err(self.err(&m.place, key, format!("must be > 0 (got {x}): {what}")));
        }
        Ok(x)
    }

    fn int_opt(&self, m: &Map, key: &str) -> Result<Option<i64>> {
        let Some((raw, v)) = self.get(m, key) else {
            return Ok(None);
        };
        let bad = || {
            self.err(
                &m.place,
                raw,
                format!("must be an integer (got {})", yaml_text(v)),
            )
        };
        match v {
            Yaml::Integer(i) => Ok(Some(*i)),
            Yaml::Real(s) | Yaml::String(s) => {
                let x: f64 = s.trim().parse().map_err(|_| bad())?;
                if x.fract() == 0.0 && x.abs() < 1e15 {
                    Ok(Some(x as i64))
                } else {
                    Err(bad())
                }
            }
            _ => Err(bad()),
        }
    }

    fn string_opt(&self, m: &Map, key: &str) -> Result<Option<String>> {
        let Some((raw, v)) = self.get(m, key) else {
            return Ok(None);
        };
        match v {
            Yaml::String(s) | Yaml::Real(s) => Ok(Some(s.clone())),
            Yaml::Integer(i) => Ok(Some(i.to_string())),
            other => Err(self.err(
                &m.place,
                raw,
                format!("must be a text (got {})", yaml_text(other)),
            )),
        }
    }

    fn model(&self, doc: &Yaml, dt: Option<f64>, n_cycles: Option<usize>) -> Result<OpenBfModel> {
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
            vessels.push((label.clone(), self.vessel(m, rho, mu)?));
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

    fn vessel(&self, m: &Map, rho: f64, mu: f64) -> Result<Vessel> {
        let l_si = self.positive(m, "L", "the length in m")?;
        let e = self.positive(m, "E", "Young's modulus of the wall in Pa")? * PA_TO_CGS;
        let r0 = self.num_opt(m, "R0")?;
        let rp = self.num_opt(m, "Rp")?;
        let rd = self.num_opt(m, "Rd")?;
        let (rp, rd) = match (r0, rp, rd) {
            (Some(r), None, None) => (r, r),
            (None, Some(p), Some(d)) => (p, d),
            (None, Some(p), None) => (p, p),
            (None, None, Some(_)) => {
                return Err(self.err(
                    &m.place,
                    "Rd",
                    "comes without `Rp` -- give `Rp` (proximal) and `Rd` (distal), or `R0`",
                ))
            }
            (None, None, None) => {
                return Err(self.err(
                    &m.place,
                    "R0",
                    "is missing -- give the lumen radius `R0`, or `Rp` and `Rd` (m)",
                ))
            }
            _ => {
                return Err(self.err(
                    &m.place,
                    "R0",
                    "is given with `Rp`/`Rd` -- give either `R0` or `Rp` and `Rd`",
                ))
            }
        };
        for (k, r) in [("Rp", rp), ("Rd", rd)] {
            if !(r > 0.0) {
                return Err(self.err(&m.place, k, format!("the radius must be > 0 (got {r})")));
            }
        }
        let h0_si = match self.num_opt(m, "h0")? {
            Some(h) if h > 0.0 => h,
            Some(h) => return Err(self.err(&m.place, "h0", format!("must be > 0 (got {h})"))),
            None => avolio_h0(0.5 * (rp + rd)),
        };
        let m_file = self.int_opt(m, "M")?;
        if let Some(k) = m_file {
            if k < 1 {
                return Err(self.err(&m.place, "M", format!("must be >= 1 (got {k})")));
            }
        }
        let n_el = mesh_cells(l_si, m_file.map(|k| k as usize));
        let gamma = self
            .num_opt(m, "gamma_profile")?
            .unwrap_or(DEFAULT_GAMMA_PROFILE);
        if !(gamma > -2.0) {
            return Err(self.err(
                &m.place,
                "gamma_profile",
                format!("must be > -2 (got {gamma})"),
            ));
        }
        let pext = self.num_opt(m, "Pext")?.unwrap_or(0.0) * PA_TO_CGS;
        let len = l_si * M_TO_CM;
        let mesh = Mesh::uniform(0.0, len, n_el).map_err(|e| self.err(&m.place, "L", e))?;
        let (rp, rd, h0) = (rp * M_TO_CM, rd * M_TO_CM, h0_si * M_TO_CM);
        let radius: Vec<f64> = mesh
            .z()
            .iter()
            .map(|&z| rp + (rd - rp) * (z / len))
            .collect();
        let a0 = radius
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .collect();
        let beta0 = radius.iter().map(|r| 4.0 / 3.0 * e * h0 / r).collect();
        let kr = 2.0 * (gamma + 2.0) * std::f64::consts::PI * mu / rho;
        let gamma_v = self.wall_viscosity(m, &radius, h0_si, rho)?;
        Vessel::new(mesh, a0, beta0, 0.5, 1.0, kr, rho, pext)
            .and_then(|v| v.with_wall_viscosity(gamma_v))
            .map_err(|e| self.err(&m.place, "vessel", e))
    }

    /// The Kelvin–Voigt coefficient `Gamma` (g/s) at every node of radius `radius` (cm), from
    /// the vessel's `visco-elastic`, `phi` or `Cv` (docs/model.md §10, §14); empty for an
    /// elastic wall.
    fn wall_viscosity(&self, m: &Map, radius: &[f64], h0_si: f64, rho: f64) -> Result<Vec<f64>> {
        let flag = match self.get(m, "visco_elastic") {
            None => None,
            Some((_, Yaml::Boolean(b))) => Some(*b),
            Some((raw, v)) => {
                return Err(self.err(
                    &m.place,
                    raw,
                    format!("must be true or false (got {})", yaml_text(v)),
                ))
            }
        };
        let phi = self.num_opt(m, "phi")?.filter(|x| *x != 0.0);
        let cv = self.num_opt(m, "Cv")?.filter(|x| *x != 0.0);
        for (k, x) in [("phi", phi), ("Cv", cv)] {
            if let Some(x) = x {
                if !(x > 0.0) {
                    return Err(self.err(&m.place, k, format!("must be >= 0 (got {x})")));
                }
                if flag == Some(false) {
                    return Err(self.err(
                        &m.place,
                        k,
                        format!("is {x} but `visco-elastic: false` -- remove one of the two"),
                    ));
                }
            }
        }
        let r_si = radius.iter().map(|r| r / M_TO_CM);
        Ok(match (phi, cv, flag) {
            (Some(_), Some(_), _) => {
                return Err(self.err(
                    &m.place,
                    "phi",
                    "is given with `Cv` -- give one of them (Gamma = (2/3) sqrt(pi) phi h0, or Gamma = Cv rho sqrt(A0))",
                ))
            }
            (Some(phi), None, _) => {
                let g = openbf_gamma_from_phi(phi, h0_si) * GAMMA_SI_TO_CGS;
                vec![g; radius.len()]
            }
            (None, Some(cv), _) => r_si
                .map(|r| cv * rho * 1e3 * std::f64::consts::PI.sqrt() * r * GAMMA_SI_TO_CGS)
                .collect(),
            (None, None, Some(true)) => {
                self.note(format!(
                    "{}: `visco-elastic: true` without `phi` or `Cv` takes openBF's built-in wall \
                     viscosity Gamma = 0.6 + 0.00075 / R0 (SI, current src/vessel.jl)",
                    m.place
                ));
                r_si.map(|r| openbf_default_gamma(r) * GAMMA_SI_TO_CGS).collect()
            }
            (None, None, _) => Vec::new(),
        })
    }

    /// The flux series of an inlet vessel and the cycle period of its file.
    fn inlet(&self, m: &Map, project: &str, top: Option<&str>) -> Result<(Series, f64)> {
        if let Some(kind) = self.string_opt(m, "inlet")? {
            if kind.trim() != "Q" {
                return Err(self.err(
                    &m.place,
                    "inlet",
                    format!(
                        "inlet `{kind}` is not supported -- tg1d reads flux inlets, `inlet: Q`"
                    ),
                ));
            }
        }
        self.int_opt(m, "inlet_number")?;
        let (file, key) = match (self.string_opt(m, "inlet_file")?, top) {
            (Some(f), _) => (f, "inlet file"),
            (None, Some(f)) => (f.to_string(), "inlet_file"),
            (None, None) if !project.is_empty() => (format!("{project}_inlet.dat"), "project_name"),
            (None, None) => {
                return Err(self.err(
                    &m.place,
                    "inlet_file",
                    "the vessel is an inlet and no inlet file is named -- give `inlet_file` (top level) or `inlet file` (this vessel)",
                ))
            }
        };
        let path = self.base_dir.join(&file);
        let (t, q, notes) = read_inlet(&path).map_err(|reason| {
            Tg1dError::data(
                format!("openBF inlet file {}", path.display()),
                format!(
                    "(named by `{key}` in {}, for {}): {reason}",
                    self.file, m.place
                ),
            )
        })?;
        for n in notes {
            self.note(format!("inlet file {} ({}): {n}", path.display(), m.place));
        }
        let period = *t.last().unwrap();
        let series = Series::new(&format!("inlet of {}", m.place), t, q, true)?;
        Ok((series, period))
    }

    fn outlet(&self, m: &Map, node: i64) -> Result<Condition> {
        let kind = self.string_opt(m, "outlet")?;
        let has = |k: &str| self.get(m, k).is_some();
        let kind = match kind.as_deref().map(str::trim) {
            Some("wk3") if !has("R2") => {
                self.note(format!(
                    "{}: `outlet: wk3` without `R2` read as a wk2 (R1 the resistance, no proximal resistance)",
                    m.place
                ));
                "wk2"
            }
            Some(k @ ("wk3" | "wk2" | "reflection")) => k,
            Some(other) => {
                return Err(self.err(
                    &m.place,
                    "outlet",
                    format!("outlet `{other}` is not known -- use wk3 (R1, R2, Cc), wk2 (R1, Cc) or reflection (Rt)"),
                ))
            }
            None if has("R2") => "wk3",
            None if has("R1") || has("Cc") => "wk2",
            None if has("Rt") => "reflection",
            None => {
                return Err(self.err(
                    &m.place,
                    "outlet",
                    format!(
                        "the vessel ends at node {node}, where no vessel starts, and has no outlet condition -- \
                         give `Rt` (reflection), `R1` and `Cc` (wk2) or `R1`, `R2` and `Cc` (wk3)"
                    ),
                ))
            }
        };
        let forbid = |keys: &[&str]| -> Result<()> {
            for k in keys {
                if let Some((raw, _)) = self.get(m, k) {
                    return Err(self.err(
                        &m.place,
                        raw,
                        format!("does not belong to a {kind} outlet -- remove `{raw}` or change the outlet"),
                    ));
                }
            }
            Ok(())
        };
        let p_out = self.num_opt(m, "Pout")?.unwrap_or(0.0) * PA_TO_CGS;
        let wk = |r1: f64, c: f64, r2: f64| {
            Windkessel::new(r1, c, r2, p_out)
                .map_err(|e| self.err(&m.place, "outlet", e))
                .map(Condition::Windkessel)
        };
        match kind {
            "reflection" => {
                forbid(&["R1", "R2", "Cc", "Pout"])?;
                let rt = self.num(m, "Rt", "the reflection coefficient in [-1, 1]")?;
                if !(-1.0..=1.0).contains(&rt) {
                    return Err(self.err(
                        &m.place,
                        "Rt",
                        format!("must lie in [-1, 1] (got {rt})"),
                    ));
                }
                Ok(Condition::Reflection(rt))
            }
            "wk2" => {
                forbid(&["Rt", "R2"])?;
                let r = self.positive(m, "R1", "the peripheral resistance in Pa s/m^3")?
                    * RES_SI_TO_CGS;
                let c =
                    self.positive(m, "Cc", "the peripheral compliance in m^3/Pa")? * COMP_SI_TO_CGS;
                wk(0.0, c, r)
            }
            _ => {
                forbid(&["Rt"])?;
                let r1 = self.num(m, "R1", "the proximal resistance in Pa s/m^3")?;
                if !(r1 >= 0.0) {
                    return Err(self.err(&m.place, "R1", format!("must be >= 0 (got {r1})")));
                }
                let r2 =
                    self.positive(m, "R2", "the distal resistance in Pa s/m^3")? * RES_SI_TO_CGS;
                let c =
                    self.positive(m, "Cc", "the peripheral compliance in m^3/Pa")? * COMP_SI_TO_CGS;
                wk(r1 * RES_SI_TO_CGS, c, r2)
            }
        }
    }
}

/// `inlet_impedance_matching: false`, `initial_flow: 0`...:
/// the value that asks for nothing tg1d lacks.
fn is_default_of_unmodelled(key: &str, v: &Yaml) -> bool {
    match (key, v) {
        ("inlet_impedance_matching", Yaml::Boolean(false)) => true,
        ("initial_flow" | "initial_pressure", Yaml::Integer(0)) => true,
        ("initial_flow" | "initial_pressure", Yaml::Real(s)) => s.trim().parse::<f64>() == Ok(0.0),
        _ => false,
    }
}

/// kg/s (SI) -> g/s (CGS): the unit of the Kelvin–Voigt coefficient `Gamma`.
const GAMMA_SI_TO_CGS: f64 = 1e3;

/// openBF's built-in wall viscosity for `visco-elastic: true` (current `src/vessel.jl`):
/// `Gamma = b0 + b1 / (2 R0)`, `b0 = 0.6`, `b1 = 0.0015` (SI: kg/s, with `R0` in m).
pub fn openbf_default_gamma(r0_si: f64) -> f64 {
    0.6 + 0.0015 * 0.5 / r0_si
}

/// `Gamma = (2/3) sqrt(pi) phi h0` (SI), the Kelvin–Voigt coefficient of a thin wall of viscosity
/// `phi` (Pa s) and thickness `h0` (m) (Alastruey et al. 2011, J Biomech 44:2250).
pub fn openbf_gamma_from_phi(phi: f64, h0_si: f64) -> f64 {
    2.0 / 3.0 * std::f64::consts::PI.sqrt() * phi * h0_si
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
    // the inflow's peak speed at each inlet, as a fraction of the wave speed there
    let mut m: f64 = 0.0;
    for &(v, side, ref c) in net.conditions() {
        if let (crate::forward::Side::Inlet, Condition::Flux(s)) = (side, c) {
            let vs = net.vessel(v);
            let q = s.v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            m = m.max(q / vs.a0[0] / (vs.beta0[0] * vs.beta1 / vs.rho).sqrt());
        }
    }
    let mut dt = f64::INFINITY;
    for v in 0..net.len() {
        let vs = net.vessel(v);
        let h = vs.mesh.h();
        let n = vs.mesh.n_nodes();
        for i in 0..n {
            let hl = if i > 0 { h[i - 1] } else { f64::INFINITY };
            let hr = if i + 1 < n { h[i] } else { f64::INFINITY };
            let c = (vs.beta0[i] * vs.beta1 / vs.rho).sqrt();
            dt = dt.min(hl.min(hr) / (c * (1.0 + m)));
        }
    }
    DT_SAFETY * CFL_LIMIT * dt
}

/// Read a two-column inlet file `t Q` (SI), returning `t` (s) and `Q` (cm³/s), with the sample
/// `(0, Q_last)` put in front of a file that starts after 0 (module docs).
type Samples = (Vec<f64>, Vec<f64>, Vec<String>);

fn read_inlet(path: &PathBuf) -> std::result::Result<Samples, String> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        format!("cannot be read: {e} -- put the file next to the model, or fix its name")
    })?;
    let (mut t, mut q) = (Vec::new(), Vec::new());
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .collect();
        if cols.len() != 2 {
            return Err(format!(
                "line {} has {} columns ({line:?}) -- give two columns, t (s) and Q (m^3/s)",
                ln + 1,
                cols.len()
            ));
        }
        let parse = |s: &str| {
            s.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    format!(
                        "line {}: {s:?} is not a number -- give two numbers per line",
                        ln + 1
                    )
                })
        };
        t.push(parse(cols[0])?);
        q.push(parse(cols[1])? * FLOW_SI_TO_CGS);
    }
    if t.len() < 2 {
        return Err(format!(
            "has {} samples -- give at least two lines `t Q` (one cardiac cycle)",
            t.len()
        ));
    }
    let mut notes = Vec::new();
    if let Some(i) = (1..t.len()).find(|&i| !(t[i] > t[i - 1])) {
        // digitized curves come with a few samples out of order (openBF's own Circle of Willis
        // inlet has four): sorted by time, as the curve they sample; equal times are an error
        let first = (t[i - 1], t[i], i, i + 1);
        let mut pairs: Vec<(f64, f64)> = t.iter().copied().zip(q.iter().copied()).collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        if let Some(k) = (1..pairs.len()).find(|&k| pairs[k].0 == pairs[k - 1].0) {
            return Err(format!(
                "two samples at t = {} -- give each time once",
                pairs[k].0
            ));
        }
        let n_bad = (1..t.len()).filter(|&i| !(t[i] > t[i - 1])).count();
        notes.push(format!(
            "{} sample(s) out of time order (first t = {} then {}, lines {} and {}) were sorted by time",
            n_bad, first.0, first.1, first.2, first.3
        ));
        t = pairs.iter().map(|p| p.0).collect();
        q = pairs.iter().map(|p| p.1).collect();
    }
    if t[0] < 0.0 {
        return Err(format!(
            "starts at t = {} < 0 -- one cycle starts at t = 0",
            t[0]
        ));
    }
    if t[0] > 0.0 {
        let q_last = *q.last().unwrap();
        notes.push(format!(
            "starts at t = {} > 0: the sample (0, Q_last) was put in front",
            t[0]
        ));
        t.insert(0, 0.0);
        q.insert(0, q_last);
    }
    Ok((t, q, notes))
}
