//! `tg1d.Problem` (a forward problem: simulate, misfit, gradient, parameters) and
//! `tg1d.Simulation`.

use crate::conditions::{condition_of, condition_to_py};
use crate::convert::{
    arr0, arr1, arr2, count_from, flag_or, float, grid, opt_count, scalar_or_len, scalar_or_nodes,
    text, type_name, vec1, Mask,
};
use crate::errors::{input_err, type_err, Result};
use crate::gil::detached;
use crate::network::PyNetwork;
use crate::observations::{obs_of, PyMisfit};
use crate::pickling::{problem_from_json, problem_json, restorer};
use crate::vessel::PyVessel;
use numpy::{PyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};
use tg1d_core::adjoint::{self, InputVector, RunStats};
use tg1d_core::forward::{self, Trajectory};
use tg1d_core::model::Problem;
use tg1d_core::model::MIN_STEPS;
use tg1d_core::network::{NetProblem, Network};
use tg1d_core::observe::Misfit;
use tg1d_core::params::{Param, PARAM_NAMES};

/// A simulated trajectory: `t (n_kept,)`, `z (N+1,)`, `area`, `flux`, `pressure` `(n_kept, N+1)`.
#[pyclass(module = "tg1d._tg1d", name = "Simulation", frozen)]
pub struct PySimulation {
    t: Py<PyArrayDyn<f64>>,
    z: Py<PyArrayDyn<f64>>,
    area: Py<PyArrayDyn<f64>>,
    flux: Py<PyArrayDyn<f64>>,
    pressure: Py<PyArrayDyn<f64>>,
    steps: Py<PyAny>,
}

impl PySimulation {
    pub(crate) fn from_core(
        py: Python<'_>,
        tr: Trajectory,
        z: Vec<f64>,
        pressure: Vec<f64>,
    ) -> Result<Self> {
        let (nk, n) = (tr.t.len(), tr.n_nodes);
        let steps: Vec<i64> = tr.steps.iter().map(|&s| s as i64).collect();
        let steps = numpy::ndarray::Array1::from(steps);
        Ok(PySimulation {
            t: arr1(py, tr.t).unbind(),
            z: arr1(py, z).unbind(),
            area: arr2(py, tr.area, nk, n).unbind(),
            flux: arr2(py, tr.flux, nk, n).unbind(),
            pressure: arr2(py, pressure, nk, n).unbind(),
            steps: numpy::IntoPyArray::into_pyarray(steps, py)
                .into_any()
                .unbind(),
        })
    }
}

#[pymethods]
impl PySimulation {
    #[new]
    #[pyo3(signature = (t, z, area, flux, pressure, steps=None))]
    fn new(
        py: Python<'_>,
        t: &Bound<'_, PyAny>,
        z: &Bound<'_, PyAny>,
        area: &Bound<'_, PyAny>,
        flux: &Bound<'_, PyAny>,
        pressure: &Bound<'_, PyAny>,
        steps: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let tv = vec1(t, "t")?;
        let zv = vec1(z, "z")?;
        let (nk, n) = (tv.len(), zv.len());
        let g = |o: &Bound<'_, PyAny>, name: &str| -> Result<Py<PyArrayDyn<f64>>> {
            Ok(arr2(py, grid(o, name, (nk, n), ("t", "z"), Mask::Refuse)?, nk, n).unbind())
        };
        let steps = match steps.filter(|s| !s.is_none()) {
            Some(s) => s.clone().unbind(),
            None => py.None(),
        };
        Ok(PySimulation {
            area: g(area, "area")?,
            flux: g(flux, "flux")?,
            pressure: g(pressure, "pressure")?,
            t: arr1(py, tv).unbind(),
            z: arr1(py, zv).unbind(),
            steps,
        })
    }
    /// times of the kept steps (n_kept,)
    #[getter]
    fn t(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.t.clone_ref(py)
    }
    /// node coordinates (N+1,)
    #[getter]
    fn z(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.z.clone_ref(py)
    }
    /// areas (n_kept, N+1)
    #[getter]
    fn area(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.area.clone_ref(py)
    }
    /// fluxes (n_kept, N+1)
    #[getter]
    fn flux(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.flux.clone_ref(py)
    }
    /// pressures `Pext + psi(A)` (n_kept, N+1)
    #[getter]
    fn pressure(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.pressure.clone_ref(py)
    }
    /// step indices of the kept states (n_kept,) int64
    #[getter]
    fn steps(&self, py: Python<'_>) -> Py<PyAny> {
        self.steps.clone_ref(py)
    }
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> Result<(Bound<'py, pyo3::types::PyType>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let s = slf.get();
        let args = PyTuple::new(
            py,
            [
                s.t.clone_ref(py).into_any(),
                s.z.clone_ref(py).into_any(),
                s.area.clone_ref(py).into_any(),
                s.flux.clone_ref(py).into_any(),
                s.pressure.clone_ref(py).into_any(),
                s.steps.clone_ref(py),
            ],
        )?;
        Ok((slf.get_type(), args))
    }
    fn __repr__(&self, py: Python<'_>) -> String {
        let shape = self.area.bind(py).shape().to_vec();
        format!(
            "Simulation(n_kept={}, n_nodes={})",
            shape.first().unwrap_or(&0),
            shape.get(1).unwrap_or(&0)
        )
    }
}

/// A complete forward problem: a vessel with its inlet and outlet conditions, or a network;
/// time step, number of steps, initial state, and the memory the adjoint may keep.
///
/// `tg1d.Problem(vessel, inlet, outlet, dt, n_steps, initial=None, memory_budget=None)`, or
/// `tg1d.Problem(network, dt=..., n_steps=..., initial=None, memory_budget=None)` with
/// `initial` a dict name -> (area, flux).
#[pyclass(module = "tg1d._tg1d", name = "Problem", frozen)]
#[derive(Clone)]
pub struct PyProblem {
    /// the core problem
    pub kind: ProblemKind,
    /// bytes the adjoint may keep (None: full history when it fits in 2 GiB, binomial checkpointing inside 2 GiB otherwise)
    pub memory_budget: Option<usize>,
}

/// A single-vessel problem, or a network problem.
#[derive(Clone, PartialEq)]
pub enum ProblemKind {
    /// one vessel, a condition at each end
    Single(Problem),
    /// a network
    Network(NetProblem),
}

impl PyProblem {
    /// The single-vessel problem, or an error saying that `what` takes one (for the calls not
    /// available on networks yet).
    pub(crate) fn single(&self, what: &str) -> Result<&Problem> {
        match &self.kind {
            ProblemKind::Single(p) => Ok(p),
            ProblemKind::Network(_) => Err(input_err(
                what,
                "is available for single-vessel problems only (not yet for a network)",
            )),
        }
    }
}

/// Is the parameter a scalar (returned as a 0-d array)?
pub(crate) fn is_scalar(p: Param) -> bool {
    matches!(
        p,
        Param::Beta
            | Param::Beta1
            | Param::Alpha
            | Param::Friction
            | Param::R1
            | Param::C
            | Param::R2
            | Param::Rt
    )
}

/// A parameter's values as an array: shape `()` for scalars, `(n,)` otherwise.
pub(crate) fn param_array<'py>(
    py: Python<'py>,
    p: Param,
    v: Vec<f64>,
) -> Bound<'py, PyArrayDyn<f64>> {
    if is_scalar(p) && v.len() == 1 {
        arr0(py, v[0])
    } else {
        arr1(py, v)
    }
}

/// Parse a parameter name and check that `problem` has it (before any work).
pub(crate) fn param_for(problem: &Problem, name: &str) -> Result<Param> {
    let p = Param::parse(name)?;
    p.size(problem)?;
    Ok(p)
}

/// Parameter names from a str or a sequence of str.
pub(crate) fn names_of(obj: &Bound<'_, PyAny>, what: &str) -> Result<Vec<String>> {
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(vec![s.to_str()?.to_string()]);
    }
    let it = obj.try_iter().map_err(|_| {
        type_err(
            what,
            format!(
                "must be a list of parameter names; got a {}",
                type_name(obj)
            ),
        )
    })?;
    let mut out = Vec::new();
    for item in it {
        let item = item?;
        let s = item.cast::<PyString>().map_err(|_| {
            type_err(
                what,
                format!(
                    "must contain parameter names (str); got a {}",
                    type_name(&item)
                ),
            )
        })?;
        out.push(s.to_str()?.to_string());
    }
    Ok(out)
}

pub(crate) fn stats_dict<'py>(py: Python<'py>, s: &RunStats) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("n_steps", s.n_steps)?;
    d.set_item("slots", s.slots)?;
    d.set_item("slots_used", s.slots_used)?;
    d.set_item("bytes_held", s.bytes_held)?;
    d.set_item("forward_steps", s.forward_steps)?;
    d.set_item("recomputed_steps", s.recomputed_steps)?;
    Ok(d)
}

#[pymethods]
impl PyProblem {
    #[new]
    #[pyo3(signature = (vessel, inlet=None, outlet=None, dt=None, n_steps=None, initial=None, memory_budget=None))]
    fn new(
        vessel: &Bound<'_, PyAny>,
        inlet: Option<&Bound<'_, PyAny>>,
        outlet: Option<&Bound<'_, PyAny>>,
        dt: Option<&Bound<'_, PyAny>>,
        n_steps: Option<&Bound<'_, PyAny>>,
        initial: Option<&Bound<'_, PyAny>>,
        memory_budget: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let memory_budget = opt_count(memory_budget, "memory_budget")?;
        fn need<'py>(o: Option<&Bound<'py, PyAny>>, name: &str) -> Result<Bound<'py, PyAny>> {
            o.filter(|x| !x.is_none())
                .cloned()
                .ok_or_else(|| input_err(name, "is required"))
        }
        if let Ok(net) = vessel.cast::<PyNetwork>() {
            if inlet.is_some_and(|x| !x.is_none()) || outlet.is_some_and(|x| !x.is_none()) {
                return Err(input_err(
                    "inlet, outlet",
                    "a network carries its conditions (Network(inlets=..., outlets=...)) -- write Problem(network, dt=..., n_steps=...)",
                ));
            }
            let net = net.get().inner.clone();
            let dt = float(&need(dt, "dt")?, "dt")?;
            let n_steps = count_from(&need(n_steps, "n_steps")?, "n_steps", MIN_STEPS)?;
            let initial = match initial.filter(|i| !i.is_none()) {
                None => None,
                Some(i) => Some(net_initial(&net, i)?),
            };
            let inner = NetProblem::new(net, dt, n_steps, initial)?;
            return Ok(PyProblem {
                kind: ProblemKind::Network(inner),
                memory_budget,
            });
        }
        let vessel = vessel
            .cast::<PyVessel>()
            .map_err(|_| {
                type_err(
                    "vessel",
                    format!(
                        "must be a tg1d.Vessel or a tg1d.Network; got a {}",
                        type_name(vessel)
                    ),
                )
            })?
            .get()
            .inner
            .clone();
        let inlet = condition_of(&need(inlet, "inlet")?, "inlet")?;
        let outlet = condition_of(&need(outlet, "outlet")?, "outlet")?;
        let n_steps = count_from(&need(n_steps, "n_steps")?, "n_steps", MIN_STEPS)?;
        let dt = float(&need(dt, "dt")?, "dt")?;
        let initial = match initial.filter(|i| !i.is_none()) {
            None => None,
            Some(i) => Some(pair_of(i, "initial")?),
        };
        let inner = Problem::new(vessel, inlet, outlet, dt, n_steps, initial)?;
        Ok(PyProblem {
            kind: ProblemKind::Single(inner),
            memory_budget,
        })
    }

    /// The network (None for a single-vessel problem).
    #[getter]
    fn network(&self) -> Option<PyNetwork> {
        match &self.kind {
            ProblemKind::Network(p) => Some(PyNetwork {
                inner: p.network().clone(),
            }),
            ProblemKind::Single(_) => None,
        }
    }

    /// Run the model, keeping steps `0, every, 2 every, ...` and the last one.
    #[pyo3(signature = (every=None))]
    fn simulate(&self, py: Python<'_>, every: Option<&Bound<'_, PyAny>>) -> Result<Py<PyAny>> {
        let every = opt_count(every, "every")?.unwrap_or(1);
        let p = match &self.kind {
            ProblemKind::Single(p) => p,
            ProblemKind::Network(np) => {
                return Ok(Py::new(py, crate::network::simulate(py, np, every)?)?.into_any())
            }
        };
        let (tr, pressure) = detached(py, |_| -> tg1d_core::Result<(Trajectory, Vec<f64>)> {
            let tr = forward::simulate(p, every)?;
            let pressure = p.vessel().pressure_rows(&tr.area)?;
            Ok((tr, pressure))
        })?;
        Ok(Py::new(
            py,
            PySimulation::from_core(py, tr, p.vessel().mesh().z().to_vec(), pressure)?,
        )?
        .into_any())
    }

    /// Run cycle after cycle, each from the end of the one before, until the change from one
    /// cycle to the next is below the tolerance at every vessel (docs/model.md §9, "The
    /// periodic state"). The cycle is the period of the periodic boundary samples (all of one
    /// period, a whole number of steps `dt`); the problem's `n_steps` is not used.
    ///
    /// Keywords: `tol_mmhg=1.0` (max over the kept instants and every node of
    /// `|P_k - P_{k-1}|`, mmHg; None: off), `rtol=None` (relative change of the state at the
    /// cycle's start), `max_cycles=50`, `every=None` (keep and compare every k-th step of a
    /// cycle; None: about 100 per cycle), `progress=False` (a line per cycle on stderr),
    /// `callback=None` (called with a dict after every cycle; raise StopIteration to stop),
    /// `require_converged=False` (at the cap raise `tg1d.NotPeriodicError` instead of
    /// returning `converged == False`), `anderson=0` (start each cycle, once two have run, from
    /// Anderson's mix of the last `anderson + 1`: for tight tolerances; a mixed cycle never
    /// ends the run).
    ///
    /// Returns a `tg1d.PeriodicResult`: `.converged`, `.cycles`, `.initial` (the periodic
    /// state, for `initial=`), `.problem` (one cycle from it), `.simulation` (the last cycle),
    /// `.report` and `.table()` (per vessel: the change, where, how fast it contracts).
    ///
    /// >>> from tg1d.examples.bifurcation import bifurcation
    /// >>> problem = bifurcation()               # three vessels, RCR outlets, from rest
    /// >>> res = problem.periodic(tol_mmhg=0.5)
    /// >>> res.converged, res.cycles, res.slowest
    /// (True, 9, 'c1')
    /// >>> print(res.table(limit=1), end="")     # doctest: +ELLIPSIS
    /// periodic after 9 cycles (max |dP| < 0.5 mmHg); the last vessel to get there: 'c1' ...
    /// vessel  max|dP| mmHg    at z cm    at t s  rms mid mmHg  rel change     x tol  met at    rate  to go
    /// c1            0.4265      2.000    0.0000        0.3154    3.460e-4     0.853       9   0.509      0
    /// ... 2 more vessels
    /// >>> again = tg1d.Problem(problem.network, dt=problem.dt, n_steps=res.steps_per_cycle,
    /// ...                      initial=res.initial)
    /// >>> again == res.problem
    /// True
    #[pyo3(
        signature = (**options),
        text_signature = "($self, *, tol_mmhg=1.0, rtol=None, max_cycles=50, every=None, progress=False, callback=None, require_converged=False, anderson=0)"
    )]
    fn periodic(
        &self,
        py: Python<'_>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> Result<crate::periodic::PyPeriodicResult> {
        crate::periodic::periodic(py, self, options)
    }

    /// The misfit of the observations (one forward run, no history kept).
    fn misfit(&self, py: Python<'_>, obs: &Bound<'_, PyAny>) -> Result<PyMisfit> {
        let p = match &self.kind {
            ProblemKind::Single(p) => p,
            ProblemKind::Network(np) => {
                return Ok(PyMisfit {
                    m: crate::network::misfit(py, np, obs)?,
                })
            }
        };
        let obs = obs_of(obs)?;
        let m = detached(py, |_| adjoint::misfit(p, &obs))?;
        Ok(PyMisfit { m })
    }

    /// `(J, {name: dJ/dname})` by the exact discrete adjoint. `wrt`: parameter names (default:
    /// every parameter this problem has). With `return_stats=True`, also a dict of the memory
    /// and recomputation figures of the sweep.
    #[pyo3(signature = (obs, wrt=None, return_stats=None))]
    fn gradient<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        wrt: Option<&Bound<'py, PyAny>>,
        return_stats: Option<&Bound<'py, PyAny>>,
    ) -> Result<Bound<'py, PyTuple>> {
        let return_stats = flag_or(return_stats, "return_stats", false)?;
        let p = match &self.kind {
            ProblemKind::Single(p) => p,
            ProblemKind::Network(np) => {
                return crate::network::gradient(py, np, obs, wrt, return_stats, self.memory_budget)
            }
        };
        let obs = obs_of(obs)?;
        let names = match wrt.filter(|w| !w.is_none()) {
            Some(w) => names_of(w, "wrt")?,
            None => PARAM_NAMES
                .iter()
                .filter(|n| Param::parse(n).and_then(|q| q.size(p)).is_ok())
                .map(|s| s.to_string())
                .collect(),
        };
        let mut params = Vec::with_capacity(names.len());
        for (k, n) in names.iter().enumerate() {
            if names[..k].contains(n) {
                return Err(input_err("wrt", format!("names {n:?} twice")));
            }
            params.push(param_for(p, n)?);
        }
        let budget = self.memory_budget;
        let (m, g, stats): (Misfit, InputVector, RunStats) =
            detached(py, |_| adjoint::gradient(p, &obs, budget))?;
        let d = PyDict::new(py);
        for (n, q) in names.iter().zip(&params) {
            let v = q.pullback(p, &g)?;
            d.set_item(n, param_array(py, *q, v))?;
        }
        Ok(if return_stats {
            PyTuple::new(
                py,
                [
                    pyo3::types::PyFloat::new(py, m.j).into_any(),
                    d.into_any(),
                    stats_dict(py, &stats)?.into_any(),
                ],
            )?
        } else {
            PyTuple::new(
                py,
                [pyo3::types::PyFloat::new(py, m.j).into_any(), d.into_any()],
            )?
        })
    }

    /// The current value of a parameter (shape `()` for scalars).
    fn get_param<'py>(
        &self,
        py: Python<'py>,
        name: &Bound<'py, PyAny>,
    ) -> Result<Bound<'py, PyArrayDyn<f64>>> {
        let name = text(name, "name")?;
        let p = match &self.kind {
            ProblemKind::Single(p) => p,
            ProblemKind::Network(np) => return crate::network::get_param(py, np, &name),
        };
        let q = param_for(p, &name)?;
        Ok(param_array(py, q, q.get(p)?))
    }

    /// A copy carrying new parameter values: `problem.with_params(beta=2e5, area0=a)`.
    #[pyo3(signature = (**values))]
    fn with_params(&self, values: Option<&Bound<'_, PyDict>>) -> Result<PyProblem> {
        let mut p = match &self.kind {
            ProblemKind::Single(p) => p.clone(),
            ProblemKind::Network(np) => {
                return Ok(PyProblem {
                    kind: ProblemKind::Network(crate::network::with_params(np, values)?),
                    memory_budget: self.memory_budget,
                })
            }
        };
        if let Some(values) = values {
            for (k, v) in values.iter() {
                let name = text(&k, "with_params keyword")?;
                let q = param_for(&p, &name)?;
                let n = q.size(&p)?;
                let x = if q.is_field() {
                    scalar_or_nodes(&v, &name, n)?
                } else {
                    scalar_or_len(&v, &name, n)?
                };
                let x = if x.len() == 1 && n != 1 {
                    vec![x[0]; n]
                } else {
                    x
                };
                q.set(&mut p, &x)?;
            }
        }
        Ok(PyProblem {
            kind: ProblemKind::Single(p),
            memory_budget: self.memory_budget,
        })
    }

    /// the vessel (single-vessel problems)
    #[getter]
    fn vessel(&self) -> Result<PyVessel> {
        Ok(PyVessel {
            inner: self.single("Problem.vessel")?.vessel().clone(),
        })
    }
    /// the inlet condition (single-vessel problems)
    #[getter]
    fn inlet(&self, py: Python<'_>) -> Result<Py<PyAny>> {
        condition_to_py(py, self.single("Problem.inlet")?.inlet())
    }
    /// the outlet condition (single-vessel problems)
    #[getter]
    fn outlet(&self, py: Python<'_>) -> Result<Py<PyAny>> {
        condition_to_py(py, self.single("Problem.outlet")?.outlet())
    }
    #[getter]
    fn dt(&self) -> f64 {
        match &self.kind {
            ProblemKind::Single(p) => p.dt(),
            ProblemKind::Network(p) => p.dt(),
        }
    }
    #[getter]
    fn n_steps(&self) -> usize {
        match &self.kind {
            ProblemKind::Single(p) => p.n_steps(),
            ProblemKind::Network(p) => p.n_steps(),
        }
    }
    /// `n_steps * dt`
    #[getter]
    fn t_end(&self) -> f64 {
        self.n_steps() as f64 * self.dt()
    }
    /// node coordinates (N+1,) (single-vessel problems)
    #[getter]
    fn z<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyArrayDyn<f64>>> {
        Ok(arr1(
            py,
            self.single("Problem.z")?.vessel().mesh().z().to_vec(),
        ))
    }
    /// None (rest state) or `(area, flux)`; for a network a dict name -> (area, flux)
    #[getter]
    fn initial<'py>(&self, py: Python<'py>) -> Result<Option<Bound<'py, PyAny>>> {
        let pair =
            |a: &[f64], q: &[f64]| PyTuple::new(py, [arr1(py, a.to_vec()), arr1(py, q.to_vec())]);
        match &self.kind {
            ProblemKind::Single(p) => match (&p.initial_area(), &p.initial_flux()) {
                (Some(a), Some(q)) => Ok(Some(pair(a, q)?.into_any())),
                _ => Ok(None),
            },
            ProblemKind::Network(p) => match &p.initial() {
                Some(init) => {
                    let d = PyDict::new(py);
                    for (v, (a, q)) in init.iter().enumerate() {
                        d.set_item(p.network().name(v), pair(a, q)?)?;
                    }
                    Ok(Some(d.into_any()))
                }
                None => Ok(None),
            },
        }
    }
    #[getter]
    fn memory_budget(&self) -> Option<usize> {
        self.memory_budget
    }
    /// The problem as JSON (the core's serialization plus the memory budget).
    fn to_json(&self) -> Result<String> {
        problem_json(self)
    }
    /// A problem from [`Problem.to_json`].
    #[staticmethod]
    fn from_json(s: &Bound<'_, PyAny>) -> Result<PyProblem> {
        problem_from_json(&text(s, "s")?)
    }
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> Result<(Bound<'py, PyAny>, (&'static str, String))> {
        Ok((restorer(py)?, ("Problem", problem_json(self)?)))
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyProblem>()
            .map(|o| o.get().kind == self.kind && o.get().memory_budget == self.memory_budget)
            .unwrap_or(false)
    }
    fn __repr__(&self) -> String {
        let p = match &self.kind {
            ProblemKind::Single(p) => p,
            ProblemKind::Network(p) => {
                return format!(
                    "Problem(Network({} vessels: {}), dt={:e}, n_steps={})",
                    p.network().len(),
                    p.network().names().collect::<Vec<_>>().join(", "),
                    p.dt(),
                    p.n_steps()
                )
            }
        };
        format!(
            "Problem({}, inlet={}, outlet={}, dt={:e}, n_steps={}{})",
            PyVessel {
                inner: p.vessel().clone()
            }
            .__repr__(),
            p.inlet().kind(),
            p.outlet().kind(),
            p.dt(),
            p.n_steps(),
            match self.memory_budget {
                Some(b) => format!(", memory_budget={b}"),
                None => String::new(),
            }
        )
    }
}

pub(crate) fn problem_of(obj: &Bound<'_, PyAny>) -> Result<PyProblem> {
    Ok(obj
        .cast::<PyProblem>()
        .map_err(|_| {
            type_err(
                "problem",
                format!("must be a tg1d.Problem; got a {}", type_name(obj)),
            )
        })?
        .get()
        .clone())
}

/// Give this thread's spare snapshot buffer back to the system. Each thread keeps the snapshot
/// buffer of its last gradient (up to 64 MiB) so that the next gradient of the same size, as an
/// optimizer asks for, costs no fresh pages; call this when no more gradients are coming and
/// the memory matters.
#[pyfunction]
pub fn release_snapshot_buffer(py: Python<'_>) {
    // (no GIL release: the buffer belongs to the calling thread, where gradients run too)
    let _ = py;
    adjoint::release_snapshot_buffer();
}

/// A pair `(area, flux)` of arrays.
fn pair_of(i: &Bound<'_, PyAny>, what: &str) -> Result<(Vec<f64>, Vec<f64>)> {
    let parts: Vec<Bound<'_, PyAny>> = i
        .try_iter()
        .and_then(|it| it.collect::<PyResult<Vec<_>>>())
        .map_err(|_| {
            input_err(
                what,
                "must be None or a pair (area, flux) of arrays of shape (N+1,)",
            )
        })?;
    if parts.len() != 2 {
        return Err(input_err(
            what,
            format!("must be a pair (area, flux); got {} items", parts.len()),
        ));
    }
    Ok((
        vec1(&parts[0], &format!("{what} area"))?,
        vec1(&parts[1], &format!("{what} flux"))?,
    ))
}

/// A network's initial state from a dict name -> (area, flux) naming every vessel.
fn net_initial(net: &Network, i: &Bound<'_, PyAny>) -> Result<Vec<(Vec<f64>, Vec<f64>)>> {
    let d = i.cast::<PyDict>().map_err(|_| {
        type_err(
            "initial",
            format!(
                "must be None or a dict vessel name -> (area, flux); got a {}",
                type_name(i)
            ),
        )
    })?;
    let mut out = Vec::with_capacity(net.len());
    for name in net.names() {
        let item = d.get_item(name)?.ok_or_else(|| {
            input_err(
                "initial",
                format!("has no state for vessel '{name}' -- give every vessel's (area, flux)"),
            )
        })?;
        out.push(pair_of(&item, &format!("initial['{name}']"))?);
    }
    for (k, _) in d.iter() {
        let k = text(&k, "initial key")?;
        if net.index(&k).is_none() {
            return Err(input_err(
                "initial",
                format!("names '{k}', which is no vessel of the network"),
            ));
        }
    }
    Ok(out)
}
