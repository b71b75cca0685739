//! `Problem.periodic` and `tg1d.PeriodicResult`: the run to the periodic state
//! (`tg1d_core::forward::periodic`), its progress line and callback, its per-vessel report.
//! Conversion only: the criteria, the diagnostics and their table are the core's.

use crate::convert::{arr1, count, flag, float, type_name};
use crate::errors::{input_err, Result};
use crate::gil::{detached, Interrupt};
use crate::network::{net_simulation, pressures_of};
use crate::problem::{ProblemKind, PyProblem, PySimulation};
use numpy::PyArray1;
use pyo3::exceptions::PyStopIteration;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use tg1d_core::forward::net::NetTrajectory;
use tg1d_core::forward::periodic::{
    run_network_to_periodic_with, CycleProgress, PeriodicOptions, PeriodicReport, MMHG,
};
use tg1d_core::network::NetProblem;

/// The keywords of `Problem.periodic`.
const KEYWORDS: [&str; 8] = [
    "tol_mmhg",
    "rtol",
    "max_cycles",
    "every",
    "progress",
    "callback",
    "require_converged",
    "anderson",
];

/// The result of `Problem.periodic`: how the run ended, the periodic state, the last cycle,
/// and the per-vessel report.
#[pyclass(module = "tg1d._tg1d", name = "PeriodicResult", frozen)]
pub struct PyPeriodicResult {
    report: PeriodicReport,
    initial: Py<PyAny>,
    problem: Py<PyProblem>,
    simulation: Py<PyAny>,
}

fn opt_none<'a, 'py>(o: Option<&'a Bound<'py, PyAny>>) -> Option<&'a Bound<'py, PyAny>> {
    o.filter(|x| !x.is_none())
}

/// The options from the keywords (absent: the defaults; `tol_mmhg=None` turns the pressure
/// criterion off).
fn options_of(
    kw: Option<&Bound<'_, PyDict>>,
) -> Result<(PeriodicOptions, bool, Option<Py<PyAny>>)> {
    let mut o = PeriodicOptions::default();
    let (mut progress, mut callback) = (false, None);
    let Some(kw) = kw else {
        return Ok((o, progress, callback));
    };
    for (k, v) in kw.iter() {
        let key: String = k.extract()?;
        let v = Some(&v);
        match key.as_str() {
            "tol_mmhg" => o.tol_mmhg = opt_none(v).map(|x| float(x, "tol_mmhg")).transpose()?,
            "rtol" => o.rtol = opt_none(v).map(|x| float(x, "rtol")).transpose()?,
            "max_cycles" => {
                o.max_cycles = match opt_none(v) {
                    Some(x) => count(x, "max_cycles")?,
                    None => {
                        return Err(input_err("max_cycles", "must be an integer >= 1, not None"))
                    }
                }
            }
            "every" => o.every = opt_none(v).map(|x| count(x, "every")).transpose()?,
            "anderson" => {
                o.anderson = match opt_none(v) {
                    Some(x) => count(x, "anderson")?,
                    None => 0,
                }
            }
            "progress" => {
                progress = opt_none(v)
                    .map(|x| flag(x, "progress"))
                    .transpose()?
                    .unwrap_or(false)
            }
            "require_converged" => {
                o.require_converged = opt_none(v)
                    .map(|x| flag(x, "require_converged"))
                    .transpose()?
                    .unwrap_or(false)
            }
            "callback" => {
                callback = match opt_none(v) {
                    Some(c) if !c.is_callable() => {
                        return Err(input_err(
                            "callback",
                            format!(
                                "must be callable (it gets a dict after every cycle); got a {}",
                                type_name(c)
                            ),
                        ))
                    }
                    Some(c) => Some(c.clone().unbind()),
                    None => None,
                }
            }
            _ => {
                return Err(input_err(
                    "periodic",
                    format!("has no keyword '{key}' (keywords: {})", KEYWORDS.join(", ")),
                ))
            }
        }
    }
    o.validate()?;
    Ok((o, progress, callback))
}

/// What the callback gets after every cycle.
fn info_dict<'py>(py: Python<'py>, c: &CycleProgress<'_>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("cycle", c.cycle)?;
    d.set_item("max_cycles", c.max_cycles)?;
    d.set_item("vessel", c.vessel)?;
    d.set_item("dp_max_mmhg", c.dp_max_mmhg)?;
    d.set_item("rel", c.rel)?;
    d.set_item("ratio", c.ratio)?;
    d.set_item("converged", c.converged)?;
    d.set_item("accelerated", c.accelerated)?;
    d.set_item("seconds", c.seconds)?;
    d.set_item("elapsed", c.elapsed)?;
    Ok(d)
}

/// The progress line of a cycle.
fn progress_line(c: &CycleProgress<'_>) -> String {
    let dp = if c.dp_max_mmhg.is_nan() {
        "max |dP| -- (first cycle)".to_string()
    } else {
        format!(
            "max |dP| {:.4} mmHg at '{}' ({:.2} x tol)",
            c.dp_max_mmhg, c.vessel, c.ratio
        )
    };
    format!(
        "tg1d: periodic: cycle {}/{}{}: {dp}, {:.2} s/cycle, {:.1} s in all",
        c.cycle,
        c.max_cycles,
        if c.accelerated {
            " (Anderson's start; change from start to end)"
        } else {
            ""
        },
        c.seconds,
        c.elapsed
    )
}

/// `s` to Python's `sys.stderr`, flushed.
pub(crate) fn write_stderr(py: Python<'_>, s: &str) -> PyResult<()> {
    let err = py.import("sys")?.getattr("stderr")?;
    err.call_method1("write", (s,))?;
    err.call_method0("flush")?;
    Ok(())
}

fn is_tty(py: Python<'_>) -> bool {
    py.import("sys")
        .and_then(|s| s.getattr("stderr"))
        .and_then(|e| e.call_method0("isatty"))
        .and_then(|b| b.extract::<bool>())
        .unwrap_or(false)
}

/// After every cycle: Ctrl-C, the progress line, the user's callback (`StopIteration` stops
/// the run; another exception stops it and is raised).
fn on_cycle(
    interrupt: &Interrupt,
    progress: bool,
    tty: bool,
    user: &Option<Py<PyAny>>,
    c: &CycleProgress<'_>,
) -> bool {
    if !interrupt.poll() {
        return false;
    }
    if !progress && user.is_none() {
        return true;
    }
    Python::attach(|py| {
        if progress {
            let line = progress_line(c);
            let _ = if tty {
                write_stderr(py, &format!("\r{line}\x1b[K"))
            } else {
                write_stderr(py, &format!("{line}\n"))
            };
        }
        let Some(cb) = user else { return true };
        let r = info_dict(py, c).and_then(|d| cb.call1(py, (d,)));
        match r {
            Ok(_) => true,
            Err(e) if e.is_instance_of::<PyStopIteration>(py) => false,
            Err(e) => {
                interrupt.fail(e);
                false
            }
        }
    })
}

/// `Problem.periodic(**options)`.
pub(crate) fn periodic(
    py: Python<'_>,
    pp: &PyProblem,
    kw: Option<&Bound<'_, PyDict>>,
) -> Result<PyPeriodicResult> {
    let (opts, progress, user) = options_of(kw)?;
    let (np, single) = match &pp.kind {
        ProblemKind::Single(p) => (NetProblem::from_problem(p)?, true),
        ProblemKind::Network(p) => (p.clone(), false),
    };
    let tty = progress && is_tty(py);
    type Out = (tg1d_core::forward::periodic::NetPeriodicRun, Vec<Vec<f64>>);
    let out = detached(py, |interrupt| -> tg1d_core::Result<Out> {
        let run = run_network_to_periodic_with(&np, &opts, &mut |c| {
            on_cycle(interrupt, progress, tty, &user, c)
        })?;
        let pr = pressures_of(&run.problem, &run.last)?;
        Ok((run, pr))
    });
    if tty {
        let _ = write_stderr(py, "\n");
    }
    let (run, pressures) = out?;
    let init = run.initial();
    let next = run.next_problem();
    let pair = |a: &[f64], q: &[f64]| -> PyResult<Bound<'_, PyTuple>> {
        PyTuple::new(py, [arr1(py, a.to_vec()), arr1(py, q.to_vec())])
    };
    let (initial, problem, simulation) = if single {
        let ProblemKind::Single(p0) = &pp.kind else {
            unreachable!("single")
        };
        let p = p0
            .clone()
            .with_n_steps(next.n_steps())?
            .with_initial(Some(init[0].clone()))?;
        let NetTrajectory {
            t,
            steps,
            mut area,
            mut flux,
            n_nodes,
        } = run.last;
        let tr = tg1d_core::forward::Trajectory {
            t,
            steps,
            area: area.swap_remove(0),
            flux: flux.swap_remove(0),
            n_nodes: n_nodes[0],
        };
        let sim = PySimulation::from_core(
            py,
            tr,
            p.vessel().mesh().z().to_vec(),
            pressures.into_iter().next().unwrap_or_default(),
        )?;
        (
            pair(&init[0].0, &init[0].1)?.into_any().unbind(),
            ProblemKind::Single(p),
            Py::new(py, sim)?.into_any(),
        )
    } else {
        let d = PyDict::new(py);
        for (v, (a, q)) in init.iter().enumerate() {
            d.set_item(next.network().name(v), pair(a, q)?)?;
        }
        let sim = net_simulation(py, &run.problem, run.last, pressures)?;
        (
            d.into_any().unbind(),
            ProblemKind::Network(next),
            Py::new(py, sim)?.into_any(),
        )
    };
    Ok(PyPeriodicResult {
        report: run.report,
        initial,
        problem: Py::new(
            py,
            PyProblem {
                kind: problem,
                memory_budget: pp.memory_budget,
            },
        )?,
        simulation,
    })
}

#[pymethods]
impl PyPeriodicResult {
    /// every criterion met at every vessel
    #[getter]
    fn converged(&self) -> bool {
        self.report.converged()
    }
    /// "converged", "max_cycles" (the cap reached first) or "stopped" (the callback raised StopIteration)
    #[getter]
    fn status(&self) -> &'static str {
        self.report.status.name()
    }
    /// cycles run
    #[getter]
    fn cycles(&self) -> usize {
        self.report.cycles
    }
    /// one line: how the run ended, the slowest vessel and how far it is
    #[getter]
    fn message(&self) -> String {
        self.report.message()
    }
    /// the cycle T (s), from the periodic boundary samples
    #[getter]
    fn period(&self) -> f64 {
        self.report.period
    }
    /// steps per cycle, T / dt
    #[getter]
    fn steps_per_cycle(&self) -> usize {
        self.report.steps_per_cycle
    }
    /// the kept (and compared) steps of a cycle: every `every`-th and the last
    #[getter]
    fn every(&self) -> usize {
        self.report.every
    }
    /// the pressure tolerance (mmHg), or None
    #[getter]
    fn tol_mmhg(&self) -> Option<f64> {
        self.report.options.tol_mmhg
    }
    /// the relative tolerance, or None
    #[getter]
    fn rtol(&self) -> Option<f64> {
        self.report.options.rtol
    }
    /// Anderson's memory (0: off)
    #[getter]
    fn anderson(&self) -> usize {
        self.report.options.anderson
    }
    /// Anderson's mixes given up (the cycle run again from the end of the one before)
    #[getter]
    fn fallbacks(&self) -> usize {
        self.report.fallbacks
    }
    /// wall time of the run, s
    #[getter]
    fn seconds(&self) -> f64 {
        self.report.cycle_seconds.iter().sum()
    }
    /// wall time of every cycle, s (cycles,)
    #[getter]
    fn cycle_seconds<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        arr1(py, self.report.cycle_seconds.clone()).into_any()
    }
    /// per cycle, the largest relative change of the cycle's start state over the vessels (cycles,)
    #[getter]
    fn changes<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        arr1(py, self.report.changes.clone()).into_any()
    }
    /// the periodic state (the end of the last cycle): (area, flux), or for a network a dict
    /// name -> (area, flux); give it as `initial=` to a Problem
    #[getter]
    fn initial(&self, py: Python<'_>) -> Py<PyAny> {
        self.initial.clone_ref(py)
    }
    /// one cycle from `initial` (the next cycle): a Problem
    #[getter]
    fn problem(&self, py: Python<'_>) -> Py<PyProblem> {
        self.problem.clone_ref(py)
    }
    /// the last cycle run, kept every `every` steps (a Simulation, or a NetworkSimulation)
    #[getter]
    fn simulation(&self, py: Python<'_>) -> Py<PyAny> {
        self.simulation.clone_ref(py)
    }
    /// the vessel names, in the network's order
    #[getter]
    fn names(&self) -> Vec<String> {
        self.report.vessels.iter().map(|v| v.name.clone()).collect()
    }
    /// the vessel farthest from its tolerance at the last cycle
    #[getter]
    fn limiting(&self) -> String {
        self.report.vessels[self.report.limiting()].name.clone()
    }
    /// the vessel that met the criteria last (one still failing counts as the latest)
    #[getter]
    fn slowest(&self) -> String {
        self.report.vessels[self.report.slowest()].name.clone()
    }
    /// dict name -> dict of that vessel's diagnostics at the last cycle (`dp_max_mmhg`, `dp_z`,
    /// `dp_t`, `dp_node`, `dp_rms_mid_mmhg` openBF's measure, `rel`, `ratio` (below 1 passes),
    /// `met_at`, `rate`, `cycles_to_go`) and `history`, a dict of arrays over the cycles
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let out = PyDict::new(py);
        for v in &self.report.vessels {
            let h = v.last();
            let d = PyDict::new(py);
            d.set_item("dp_max_mmhg", h.dp_max / MMHG)?;
            d.set_item("dp_node", h.dp_node)?;
            d.set_item("dp_z", h.dp_z)?;
            d.set_item("dp_t", h.dp_t)?;
            d.set_item("dp_rms_mid_mmhg", h.dp_rms_mid / MMHG)?;
            d.set_item("rel", h.rel)?;
            d.set_item("ratio", h.ratio)?;
            d.set_item("met_at", v.met_at)?;
            d.set_item("rate", v.rate)?;
            d.set_item("cycles_to_go", v.cycles_to_go)?;
            let hist = PyDict::new(py);
            let col = |f: &dyn Fn(&tg1d_core::forward::periodic::CycleChange) -> f64| {
                arr1(py, v.history.iter().map(f).collect())
            };
            hist.set_item("dp_max_mmhg", col(&|c| c.dp_max / MMHG))?;
            hist.set_item("dp_rms_mid_mmhg", col(&|c| c.dp_rms_mid / MMHG))?;
            hist.set_item("rel", col(&|c| c.rel))?;
            hist.set_item("ratio", col(&|c| c.ratio))?;
            hist.set_item(
                "accelerated",
                PyArray1::from_vec(py, v.history.iter().map(|c| c.accelerated).collect()),
            )?;
            d.set_item("history", hist)?;
            out.set_item(&v.name, d)?;
        }
        Ok(out)
    }
    /// The per-vessel table at the last cycle, worst first (at most `limit` rows).
    #[pyo3(signature = (limit=None))]
    fn table(&self, limit: Option<&Bound<'_, PyAny>>) -> Result<String> {
        let limit = crate::convert::opt_count(limit, "limit")?;
        Ok(self.report.table(limit))
    }
    /// Raise `tg1d.NotPeriodicError` (naming the vessel farthest from its tolerance) unless converged.
    fn check_converged(&self) -> Result<()> {
        Ok(self.report.check_converged()?)
    }
    fn __repr__(&self) -> String {
        format!(
            "PeriodicResult(status={:?}, cycles={}, vessels={}, limiting={:?})",
            self.report.status.name(),
            self.report.cycles,
            self.report.vessels.len(),
            self.report.vessels[self.report.limiting()].name
        )
    }
    fn __str__(&self) -> String {
        self.report.table(Some(20))
    }
}
