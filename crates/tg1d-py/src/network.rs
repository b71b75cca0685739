//! `tg1d.Junction`, `tg1d.Network` and what a network problem does (simulate, misfit,
//! gradient, parameters): conversion and messages only, the rules are the core's
//! (`tg1d_core::network`, `tg1d_core::params::NetParamSet`).

use crate::conditions::{condition_of, condition_to_py};
use crate::convert::{scalar_or_len, text, type_name};
use crate::errors::{input_err, type_err, Result};
use crate::gil::detached;
use crate::observations::PyObservations;
use crate::problem::{names_of, param_array, stats_dict, PySimulation};
use crate::vessel::PyVessel;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};
use tg1d_core::adjoint::{self, InputVector, RunStats};
use tg1d_core::forward::net::{simulate_network, NetTrajectory};
use tg1d_core::model::Condition;
use tg1d_core::network::{Junction, JunctionPressure, NetProblem, Network};
use tg1d_core::observe::{Misfit, Observations};
use tg1d_core::params::{NetParam, NetParamSet, Param, PARAM_NAMES};

/// A junction of vessel ends: `parents` end there (their z = L), `children` start there (their
/// z = 0); `pressure` is `"total"` (default) or `"static"`, the pressure continuous across it.
///
/// >>> j = tg1d.Junction(parents=["aorta"], children=["iliac_L", "iliac_R"], pressure="static")
/// >>> j.children
/// ['iliac_L', 'iliac_R']
#[pyclass(module = "tg1d._tg1d", name = "Junction", frozen)]
#[derive(Clone)]
pub struct PyJunction {
    /// the core junction
    pub inner: Junction,
}

fn str_list(obj: Option<&Bound<'_, PyAny>>, what: &str) -> Result<Vec<String>> {
    match obj.filter(|o| !o.is_none()) {
        None => Ok(Vec::new()),
        Some(o) if o.cast::<PyString>().is_ok() => Err(input_err(
            what,
            "must be a list of vessel names, not one string -- write [\"name\"]",
        )),
        Some(o) => names_of(o, what),
    }
}

#[pymethods]
impl PyJunction {
    #[new]
    #[pyo3(signature = (parents=None, children=None, pressure=None))]
    fn new(
        parents: Option<&Bound<'_, PyAny>>,
        children: Option<&Bound<'_, PyAny>>,
        pressure: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let pressure = match pressure.filter(|p| !p.is_none()) {
            Some(p) => JunctionPressure::parse(&text(p, "pressure")?)?,
            None => JunctionPressure::Total,
        };
        Ok(PyJunction {
            inner: Junction {
                parents: str_list(parents, "parents")?,
                children: str_list(children, "children")?,
                pressure,
            },
        })
    }
    /// vessels ending at the junction
    #[getter]
    fn parents(&self) -> Vec<String> {
        self.inner.parents.clone()
    }
    /// vessels starting at the junction
    #[getter]
    fn children(&self) -> Vec<String> {
        self.inner.children.clone()
    }
    /// "total" or "static"
    #[getter]
    fn pressure(&self) -> &'static str {
        self.inner.pressure.name()
    }
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> Result<(Bound<'py, pyo3::types::PyType>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let j = &slf.get().inner;
        let args = PyTuple::new(
            py,
            [
                PyList::new(py, &j.parents)?.into_any(),
                PyList::new(py, &j.children)?.into_any(),
                PyString::new(py, j.pressure.name()).into_any(),
            ],
        )?;
        Ok((slf.get_type(), args))
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyJunction>()
            .map(|o| o.get().inner == self.inner)
            .unwrap_or(false)
    }
    fn __repr__(&self) -> String {
        format!(
            "Junction(parents={:?}, children={:?}, pressure={:?})",
            self.inner.parents,
            self.inner.children,
            self.inner.pressure.name()
        )
    }
}

/// A network of named vessels (one density) joined at junctions, with a condition at every
/// vessel end that meets no junction.
///
/// >>> net = tg1d.Network(vessels={"p": v0, "c1": v1, "c2": v2},
/// ...                    junctions=[tg1d.Junction(parents=["p"], children=["c1", "c2"])],
/// ...                    inlets={"p": tg1d.Flux(t, q, periodic=True)},
/// ...                    outlets={"c1": tg1d.Windkessel(r1=700.0, c=4e-5, r2=3e4),
/// ...                             "c2": tg1d.Reflection(rt=0.2)})
/// >>> net.names
/// ['p', 'c1', 'c2']
#[pyclass(module = "tg1d._tg1d", name = "Network", frozen)]
#[derive(Clone)]
pub struct PyNetwork {
    /// the core network
    pub inner: Network,
}

fn dict_of<'py>(
    obj: Option<&Bound<'py, PyAny>>,
    what: &str,
) -> Result<Vec<(String, Bound<'py, PyAny>)>> {
    match obj.filter(|o| !o.is_none()) {
        None => Ok(Vec::new()),
        Some(o) => {
            let d = o.cast::<PyDict>().map_err(|_| {
                type_err(
                    what,
                    format!(
                        "must be a dict vessel name -> value; got a {}",
                        type_name(o)
                    ),
                )
            })?;
            d.iter()
                .map(|(k, v)| Ok((text(&k, &format!("{what} key"))?, v)))
                .collect()
        }
    }
}

#[pymethods]
impl PyNetwork {
    #[new]
    #[pyo3(signature = (vessels, junctions=None, inlets=None, outlets=None))]
    fn new(
        vessels: &Bound<'_, PyAny>,
        junctions: Option<&Bound<'_, PyAny>>,
        inlets: Option<&Bound<'_, PyAny>>,
        outlets: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let vs = dict_of(Some(vessels), "vessels")?
            .into_iter()
            .map(|(name, v)| {
                let v = v.cast::<PyVessel>().map_err(|_| {
                    type_err(
                        format!("vessels['{name}']"),
                        format!("must be a tg1d.Vessel; got a {}", type_name(&v)),
                    )
                })?;
                Ok((name, v.get().inner.clone()))
            })
            .collect::<Result<Vec<_>>>()?;
        let js = match junctions.filter(|j| !j.is_none()) {
            None => Vec::new(),
            Some(j) => {
                let it = j.try_iter().map_err(|_| {
                    type_err(
                        "junctions",
                        format!("must be a list of tg1d.Junction; got a {}", type_name(j)),
                    )
                })?;
                it.enumerate()
                    .map(|(k, item)| {
                        let item = item?;
                        let jn = item.cast::<PyJunction>().map_err(|_| {
                            type_err(
                                format!("junctions[{k}]"),
                                format!("must be a tg1d.Junction; got a {}", type_name(&item)),
                            )
                        })?;
                        Ok(jn.get().inner.clone())
                    })
                    .collect::<Result<Vec<_>>>()?
            }
        };
        let conds = |obj, what: &str| -> Result<Vec<(String, Condition)>> {
            dict_of(obj, what)?
                .into_iter()
                .map(|(name, c)| {
                    Ok((
                        name.clone(),
                        condition_of(&c, &format!("{what}['{name}']"))?,
                    ))
                })
                .collect()
        };
        let inner = Network::new(vs, js, conds(inlets, "inlets")?, conds(outlets, "outlets")?)?;
        Ok(PyNetwork { inner })
    }
    /// vessel names, in the order given
    #[getter]
    fn names(&self) -> Vec<String> {
        self.inner.names().map(String::from).collect()
    }
    /// dict name -> tg1d.Vessel
    #[getter]
    fn vessels<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, v) in &self.inner.spec().vessels {
            d.set_item(name, Py::new(py, PyVessel { inner: v.clone() })?)?;
        }
        Ok(d)
    }
    /// list of tg1d.Junction
    #[getter]
    fn junctions(&self) -> Vec<PyJunction> {
        self.inner
            .junctions()
            .iter()
            .map(|j| PyJunction { inner: j.clone() })
            .collect()
    }
    /// dict name -> condition at z = 0
    #[getter]
    fn inlets<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, c) in &self.inner.spec().inlets {
            d.set_item(name, condition_to_py(py, c)?)?;
        }
        Ok(d)
    }
    /// dict name -> condition at z = L
    #[getter]
    fn outlets<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, c) in &self.inner.spec().outlets {
            d.set_item(name, condition_to_py(py, c)?)?;
        }
        Ok(d)
    }
    fn __len__(&self) -> usize {
        self.inner.len()
    }
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> Result<(Bound<'py, PyAny>, (&'static str, String))> {
        let s = serde_json::to_string(&self.inner)
            .map_err(|e| crate::pickling::json_err("Network", e))?;
        Ok((crate::pickling::restorer(py)?, ("Network", s)))
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyNetwork>()
            .map(|o| o.get().inner == self.inner)
            .unwrap_or(false)
    }
    fn __repr__(&self) -> String {
        format!(
            "Network({} vessels, {} junctions, {} conditions)",
            self.inner.len(),
            self.inner.junctions().len(),
            self.inner.conditions().len()
        )
    }
}

/// A network's simulated trajectory: `t`, `steps`, `names`, and `sim[name]` the
/// `tg1d.Simulation` of one vessel (`z`, `area`, `flux`, `pressure`).
#[pyclass(module = "tg1d._tg1d", name = "NetworkSimulation", frozen)]
pub struct PyNetSimulation {
    names: Vec<String>,
    vessels: Vec<Py<PySimulation>>,
    t: Py<PyAny>,
    steps: Py<PyAny>,
}

#[pymethods]
impl PyNetSimulation {
    /// times of the kept steps (n_kept,)
    #[getter]
    fn t(&self, py: Python<'_>) -> Py<PyAny> {
        self.t.clone_ref(py)
    }
    /// step indices of the kept states (n_kept,)
    #[getter]
    fn steps(&self, py: Python<'_>) -> Py<PyAny> {
        self.steps.clone_ref(py)
    }
    /// the vessel names, in the network's order
    #[getter]
    fn names(&self) -> Vec<String> {
        self.names.clone()
    }
    fn __getitem__(&self, py: Python<'_>, name: &Bound<'_, PyAny>) -> Result<Py<PySimulation>> {
        let name = text(name, "vessel name")?;
        match self.names.iter().position(|n| *n == name) {
            Some(v) => Ok(self.vessels[v].clone_ref(py)),
            None => Err(input_err(
                "vessel name",
                format!(
                    "'{name}' is no vessel of the network (vessels: {})",
                    self.names.join(", ")
                ),
            )),
        }
    }
    fn __len__(&self) -> usize {
        self.names.len()
    }
    fn __repr__(&self) -> String {
        format!(
            "NetworkSimulation({} vessels: {})",
            self.names.len(),
            self.names.join(", ")
        )
    }
}

/// Run a network problem, keeping every `every` steps.
pub(crate) fn simulate(py: Python<'_>, p: &NetProblem, every: usize) -> Result<PyNetSimulation> {
    let (tr, pressures) = detached(
        py,
        |_| -> tg1d_core::Result<(NetTrajectory, Vec<Vec<f64>>)> {
            let tr = simulate_network(p, every)?;
            let pr = pressures_of(p, &tr)?;
            Ok((tr, pr))
        },
    )?;
    net_simulation(py, p, tr, pressures)
}

/// The pressure rows of every vessel of a trajectory (run with the GIL released).
pub(crate) fn pressures_of(p: &NetProblem, tr: &NetTrajectory) -> tg1d_core::Result<Vec<Vec<f64>>> {
    (0..p.network().len())
        .map(|v| p.network().vessel(v).pressure_rows(&tr.area[v]))
        .collect()
}

/// A `tg1d.NetworkSimulation` of a trajectory and its pressures.
pub(crate) fn net_simulation(
    py: Python<'_>,
    p: &NetProblem,
    tr: NetTrajectory,
    pressures: Vec<Vec<f64>>,
) -> Result<PyNetSimulation> {
    let names: Vec<String> = p.network().names().map(String::from).collect();
    let mut vessels = Vec::with_capacity(names.len());
    for (v, pr) in pressures.into_iter().enumerate() {
        let one = tg1d_core::forward::Trajectory {
            t: tr.t.clone(),
            steps: tr.steps.clone(),
            area: tr.area[v].clone(),
            flux: tr.flux[v].clone(),
            n_nodes: tr.n_nodes[v],
        };
        let sim = PySimulation::from_core(py, one, p.network().vessel(v).mesh().z().to_vec(), pr)?;
        vessels.push(Py::new(py, sim)?);
    }
    let steps: Vec<i64> = tr.steps.iter().map(|&s| s as i64).collect();
    Ok(PyNetSimulation {
        names,
        vessels,
        t: crate::convert::arr1(py, tr.t).into_any().unbind(),
        steps: numpy::IntoPyArray::into_pyarray(numpy::ndarray::Array1::from(steps), py)
            .into_any()
            .unbind(),
    })
}

/// Observation sets of a network problem: one `tg1d.Observations` or clinical datum
/// (`tg1d.CuffPressure`, `tg1d.MeanFlow`, `tg1d.FlowSplit`), or a list of them, each naming its
/// vessel (`vessel=`; may be omitted for a network of one vessel). The clinical data of a
/// vessel form one set of their own (after the waveform sets, in the order given).
pub(crate) fn net_obs_of(
    p: &NetProblem,
    obj: &Bound<'_, PyAny>,
) -> Result<Vec<(usize, Observations)>> {
    let items: Vec<Bound<'_, PyAny>> = if crate::clinical::is_item(obj) {
        vec![obj.clone()]
    } else {
        obj.try_iter()
            .map_err(|_| {
                type_err(
                    "obs",
                    format!(
                        "must be a tg1d.Observations, a clinical datum or a list of them; got a {}",
                        type_name(obj)
                    ),
                )
            })?
            .collect::<PyResult<Vec<_>>>()?
    };
    if items.is_empty() {
        return Err(input_err(
            "obs",
            "is an empty list -- give at least one tg1d.Observations",
        ));
    }
    let net = &p.network();
    let vessel_of = |k: usize, vessel: &Option<String>| -> Result<usize> {
        match vessel {
            Some(name) => net.index(name).ok_or_else(|| {
                input_err(format!("obs[{k}] vessel"), format!("'{name}' is no vessel of the network (vessels: {})", net.names().collect::<Vec<_>>().join(", ")))
            }),
            None if net.len() == 1 => Ok(0),
            None => Err(input_err(
                format!("obs[{k}]"),
                "names no vessel -- give tg1d.Observations(..., vessel=\"<name>\") (or the clinical datum's vessel=) for a network",
            )),
        }
    };
    let mut sets = Vec::new();
    let mut clinical: Vec<(usize, Vec<tg1d_core::clinical::Clinical>)> = Vec::new();
    for (k, o) in items.iter().enumerate() {
        if let Some((vessel, c)) = crate::clinical::clinical_of(o) {
            let v = vessel_of(k, &vessel)?;
            match clinical.iter_mut().find(|(w, _)| *w == v) {
                Some((_, list)) => list.push(c),
                None => clinical.push((v, vec![c])),
            }
            continue;
        }
        let o = o.cast::<PyObservations>().map_err(|_| {
            type_err(
                format!("obs[{k}]"),
                format!(
                    "must be a tg1d.Observations or a clinical datum; got a {}",
                    type_name(o)
                ),
            )
        })?;
        let o = o.get();
        sets.push((vessel_of(k, &o.vessel)?, o.inner.clone()));
    }
    for (v, list) in clinical {
        sets.push((v, Observations::clinical_only(list)?));
    }
    Ok(sets)
}

pub(crate) fn refs(o: &[(usize, Observations)]) -> Vec<(usize, &Observations)> {
    o.iter().map(|(v, o)| (*v, o)).collect()
}

/// J of a network problem.
pub(crate) fn misfit(py: Python<'_>, p: &NetProblem, obs: &Bound<'_, PyAny>) -> Result<Misfit> {
    let obs = net_obs_of(p, obs)?;
    detached(py, |_| adjoint::misfit_network(p, &refs(&obs)))
}

/// Every parameter name of a network problem, `"<vessel>.<name>"` in the network's order.
pub(crate) fn all_names(p: &NetProblem) -> Vec<String> {
    let net = &p.network();
    let mut out = Vec::new();
    for v in 0..net.len() {
        for n in PARAM_NAMES {
            let name = format!("{}.{n}", net.name(v));
            if let Ok(q) = NetParam::parse(net, &name) {
                if NetParamSet::new(p, &[q]).is_ok() {
                    out.push(name);
                }
            }
        }
    }
    out
}

pub(crate) fn param_of(p: &NetProblem, name: &str) -> Result<(NetParam, Param)> {
    let q = NetParam::parse(p.network(), name)?;
    NetParamSet::new(p, std::slice::from_ref(&q))?;
    // (the shape kind: a factor is one scalar, shaped as a scalar parameter)
    let param = match &q {
        NetParam::Vessel { param, .. } => *param,
        NetParam::Factor { .. } => Param::Alpha,
    };
    Ok((q, param))
}

/// `(J, {name: dJ/dname}[, stats])` of a network problem.
pub(crate) fn gradient<'py>(
    py: Python<'py>,
    p: &NetProblem,
    obs: &Bound<'py, PyAny>,
    wrt: Option<&Bound<'py, PyAny>>,
    return_stats: bool,
    budget: Option<usize>,
) -> Result<Bound<'py, PyTuple>> {
    let obs = net_obs_of(p, obs)?;
    let names = match wrt.filter(|w| !w.is_none()) {
        Some(w) => names_of(w, "wrt")?,
        None => all_names(p),
    };
    let mut params = Vec::with_capacity(names.len());
    for (k, n) in names.iter().enumerate() {
        if names[..k].contains(n) {
            return Err(input_err("wrt", format!("names {n:?} twice")));
        }
        params.push(param_of(p, n)?);
    }
    // the beta1 adjoints (a logarithm per node and step) only of the vessels asked for
    let qs: Vec<NetParam> = params.iter().map(|(q, _)| q.clone()).collect();
    let beta1 = NetParamSet::new(p, &qs)?.beta1_vessels(p.network().len());
    let (m, g, stats): (Misfit, Vec<InputVector>, RunStats) = detached(py, |_| {
        adjoint::gradient_network_beta1(p, &refs(&obs), budget, &beta1)
    })?;
    let d = PyDict::new(py);
    for (n, (q, param)) in names.iter().zip(&params) {
        let v = NetParamSet::new(p, std::slice::from_ref(q))?.pullback(p, &g)?;
        d.set_item(n, param_array(py, *param, v))?;
    }
    let j = pyo3::types::PyFloat::new(py, m.j).into_any();
    Ok(if return_stats {
        PyTuple::new(py, [j, d.into_any(), stats_dict(py, &stats)?.into_any()])?
    } else {
        PyTuple::new(py, [j, d.into_any()])?
    })
}

/// The value of `"<vessel>.<name>"`.
pub(crate) fn get_param<'py>(
    py: Python<'py>,
    p: &NetProblem,
    name: &str,
) -> Result<Bound<'py, PyArrayDyn<f64>>> {
    let (q, param) = param_of(p, name)?;
    Ok(param_array(py, param, NetParamSet::new(p, &[q])?.get(p)?))
}

/// A copy of `p` with new values of `"<vessel>.<name>"` parameters.
pub(crate) fn with_params(
    p: &NetProblem,
    values: Option<&Bound<'_, PyDict>>,
) -> Result<NetProblem> {
    let mut p = p.clone();
    if let Some(values) = values {
        for (k, v) in values.iter() {
            let name = text(&k, "with_params keyword")?;
            let (q, _) = param_of(&p, &name)?;
            let set = NetParamSet::new(&p, std::slice::from_ref(&q))?;
            let n = set.len();
            let x = scalar_or_len(&v, &name, n)?;
            let x = if x.len() == 1 && n != 1 {
                vec![x[0]; n]
            } else {
                x
            };
            p = set.apply(&p, &x)?;
        }
    }
    Ok(p)
}

/// An openBF model (YAML, SI units) as a network problem in CGS: vessels named by `label`,
/// openBF's meshes (`mesh="openbf"`, the default) or each vessel's coarsened to its own wave
/// speed (`mesh="balanced"`), the inlet file read next to the YAML, `dt` chosen stably when
/// None (and rounded to a whole number of steps per cardiac cycle), `n_cycles` cycles (None:
/// the file's).
#[pyfunction]
#[pyo3(signature = (path, dt=None, n_cycles=None, mesh=None))]
pub fn load_openbf(
    path: &Bound<'_, PyAny>,
    dt: Option<&Bound<'_, PyAny>>,
    n_cycles: Option<&Bound<'_, PyAny>>,
    mesh: Option<&Bound<'_, PyAny>>,
) -> Result<crate::problem::PyProblem> {
    let path: std::path::PathBuf = path.extract().map_err(|_| {
        type_err(
            "path",
            format!("must be a str or a path; got a {}", type_name(path)),
        )
    })?;
    let dt = match dt.filter(|d| !d.is_none()) {
        Some(d) => Some(crate::convert::float(d, "dt")?),
        None => None,
    };
    let n_cycles = crate::convert::opt_count(n_cycles, "n_cycles")?;
    use tg1d_core::openbf::{load_model_with, LoadOptions, MeshRule};
    let mesh = match mesh.filter(|m| !m.is_none()) {
        None => MeshRule::OpenBf,
        Some(m) => match text(m, "mesh")?.as_str() {
            "openbf" => MeshRule::OpenBf,
            "balanced" => MeshRule::Balanced,
            other => {
                return Err(input_err(
                    "mesh",
                    format!("is {other:?} -- give \"openbf\" (openBF's meshes) or \"balanced\" (each vessel's elements sized to its wave speed)"),
                ))
            }
        },
    };
    let p = load_model_with(&path, &LoadOptions { dt, n_cycles, mesh })?.problem;
    Ok(crate::problem::PyProblem {
        kind: crate::problem::ProblemKind::Network(p),
        memory_budget: None,
    })
}
