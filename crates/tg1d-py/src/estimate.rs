//! `estimate` and `estimate_batch`: one options parser, the bounds and start from Python
//! values, the result as a dict.

use crate::convert::{
    arr1, arr_i8, count, finite_f64, flag_or, opt_count, opt_float, scalar_or_len, scalar_or_nodes,
    type_name, vec1,
};
use crate::errors::{input_err, type_err, Error, Result};
use crate::gil::{detached, Interrupt};
use crate::observations::obs_of;
use crate::problem::{param_array, param_for, problem_of, ProblemKind, PyProblem};
use pyo3::exceptions::PyStopIteration;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};
use tg1d_core::model::Problem;
use tg1d_core::optim::batch::{estimate_jobs_with_progress, BatchItem, Job, JobResult};
use tg1d_core::optim::estimate::Callback;
use tg1d_core::optim::scan_report::{with_scan_hook, ScanReport};
use tg1d_core::optim::{
    self, split_blocks, Bounds, EstimateOptions, EstimateResult, GlobalSearch, IterInfo,
    Regularization,
};
use tg1d_core::params::Param;

pub(crate) fn global_search_of(obj: Option<&Bound<'_, PyAny>>) -> Result<GlobalSearch> {
    let Some(o) = obj else {
        return Ok(GlobalSearch::Auto);
    };
    if o.is_none() {
        return Ok(GlobalSearch::Off);
    }
    if let Ok(b) = o.cast::<pyo3::types::PyBool>() {
        return Ok(if b.is_true() {
            GlobalSearch::Auto
        } else {
            GlobalSearch::Off
        });
    }
    if let Ok(s) = o.cast::<PyString>() {
        return match s.to_str()?.to_ascii_lowercase().as_str() {
            "auto" => Ok(GlobalSearch::Auto),
            "off" | "none" => Ok(GlobalSearch::Off),
            other => Err(input_err(
                "global_search",
                format!("unknown value {other:?} -- give \"auto\", \"off\" or a number of scan points per component"),
            )),
        };
    }
    let k = count(o, "global_search")?;
    if k < 2 {
        return Err(input_err(
            "global_search",
            format!("a scan needs at least 2 points per component (got {k})"),
        ));
    }
    Ok(GlobalSearch::Scan(k))
}

pub(crate) fn regularization_of(obj: Option<&Bound<'_, PyAny>>) -> Result<Regularization> {
    let Some(o) = obj else {
        return Ok(Regularization::Auto);
    };
    let bad = || {
        input_err(
            "regularization",
            "must be \"auto\", None, (\"smooth\", gamma) or (\"identity\", gamma) with gamma >= 0",
        )
    };
    if o.is_none() {
        return Ok(Regularization::None);
    }
    if let Ok(s) = o.cast::<PyString>() {
        return match s.to_str()?.to_ascii_lowercase().as_str() {
            "auto" => Ok(Regularization::Auto),
            "none" | "off" => Ok(Regularization::None),
            _ => Err(bad()),
        };
    }
    let parts: Vec<Bound<'_, PyAny>> = o
        .try_iter()
        .and_then(|it| it.collect())
        .map_err(|_| bad())?;
    if parts.len() != 2 {
        return Err(bad());
    }
    let kind: String = parts[0].extract().map_err(|_| bad())?;
    let gamma = finite_f64(&parts[1], "regularization gamma")?;
    if gamma < 0.0 {
        return Err(bad());
    }
    match kind.to_ascii_lowercase().as_str() {
        "smooth" => Ok(Regularization::Smooth(gamma)),
        "identity" => Ok(Regularization::Identity(gamma)),
        _ => Err(bad()),
    }
}

/// Bounds of every named parameter, in the order of `params`.
pub(crate) fn bounds_of(
    problem: &Problem,
    params: &Bound<'_, PyAny>,
) -> Result<Vec<(String, Param, usize, Bounds)>> {
    let d = params.cast::<PyDict>().map_err(|_| {
        type_err(
            "params",
            format!(
                "must be a dict name -> (lo, hi), e.g. {{\"beta\": (1e4, 2e6)}}; got a {}",
                type_name(params)
            ),
        )
    })?;
    if d.is_empty() {
        return Err(input_err(
            "params",
            "is empty -- name at least one parameter, e.g. {\"beta\": (1e4, 2e6)}",
        ));
    }
    let mut out = Vec::with_capacity(d.len());
    for (k, v) in d.iter() {
        let name: String = k.extract().map_err(|_| {
            type_err(
                "params",
                format!(
                    "keys must be parameter names (str); got a {}",
                    type_name(&k)
                ),
            )
        })?;
        let p = param_for(problem, &name)?;
        let n = p.size(problem)?;
        let (lo, hi) = bound_pair(&v, &name, n)?;
        out.push((name, p, n, Bounds { param: p, lo, hi }));
    }
    Ok(out)
}

/// The `(lo, hi)` of `params[name]` for a parameter of `n` components: each a float (one value
/// for every component), an array of `n`, or None (no bound on that side).
pub(crate) fn bound_pair(
    v: &Bound<'_, PyAny>,
    name: &str,
    n: usize,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let what = format!("params[{name:?}]");
    let pair: Vec<Bound<'_, PyAny>> = v
        .try_iter()
        .and_then(|it| it.collect())
        .map_err(|_| input_err(&what, "must be a pair (lo, hi)"))?;
    if pair.len() != 2 {
        return Err(input_err(
            &what,
            format!("must be a pair (lo, hi); got {} items", pair.len()),
        ));
    }
    let side = |o: &Bound<'_, PyAny>, which: &str, inf: f64| -> Result<Vec<f64>> {
        if o.is_none() {
            return Ok(vec![inf]);
        }
        scalar_or_len(o, &format!("{what} {which}"), n)
    };
    Ok((
        side(&pair[0], "lo", f64::NEG_INFINITY)?,
        side(&pair[1], "hi", f64::INFINITY)?,
    ))
}

/// The start vector from a dict name -> value (missing names: the problem's values) or a flat array.
pub(crate) fn start_of(
    problem: &Problem,
    blocks: &[(String, Param, usize, Bounds)],
    x0: Option<&Bound<'_, PyAny>>,
) -> Result<Option<Vec<f64>>> {
    let Some(x0) = x0.filter(|x| !x.is_none()) else {
        return Ok(None);
    };
    let total: usize = blocks.iter().map(|b| b.2).sum();
    if let Ok(d) = x0.cast::<PyDict>() {
        for k in d.keys() {
            let name: String = k
                .extract()
                .map_err(|_| input_err("x0", "keys must be parameter names (str)"))?;
            if !blocks.iter().any(|b| b.0 == name) {
                let known: Vec<&str> = blocks.iter().map(|b| b.0.as_str()).collect();
                return Err(input_err(
                    "x0",
                    format!(
                        "names {name:?}, which is not estimated -- estimated: {}",
                        known.join(", ")
                    ),
                ));
            }
        }
        let mut x = Vec::with_capacity(total);
        for (name, p, n, _) in blocks {
            match d.get_item(name)? {
                Some(v) => {
                    let v = scalar_or_nodes(&v, &format!("x0[{name:?}]"), *n)?;
                    x.extend(v);
                }
                None => x.extend(p.get(problem)?),
            }
        }
        return Ok(Some(x));
    }
    let x = vec1(x0, "x0")?;
    if x.len() != total {
        return Err(input_err(
            "x0",
            format!("has {} values; the parameters have {total} in all", x.len()),
        ));
    }
    Ok(Some(x))
}

/// The options `estimate` and `estimate_batch` take besides their arguments.
pub(crate) const OPTIONS: [&str; 13] = [
    "max_iter",
    "gtol",
    "ftol",
    "maxcor",
    "maxls",
    "global_search",
    "regularization",
    "memory_budget",
    "restart_every",
    "log_scale",
    "method",
    "periodic",
    "periodic_rtol",
];

/// The memory budget an estimation uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Budget {
    /// the problem's (`memory_budget` not given)
    Problem,
    /// this one (None: the core's default)
    Given(Option<usize>),
}

impl Budget {
    pub(crate) fn of(self, problem: &PyProblem) -> Option<usize> {
        match self {
            Budget::Problem => problem.memory_budget,
            Budget::Given(b) => b,
        }
    }
}

/// The one options parser. An option not given takes its default; None means: for `max_iter`,
/// `gtol`, `ftol`, `maxcor`, `maxls` the default; for `global_search` no scan; for
/// `regularization` none; for `memory_budget` the core's default (full history when it fits
/// in 2 GiB, binomial checkpointing inside 2 GiB otherwise), while not giving it means the
/// problem's budget. An unknown name is an error naming it.
pub(crate) fn options_of(
    max_iter: Option<&Bound<'_, PyAny>>,
    options: Option<&Bound<'_, PyDict>>,
    function: &str,
) -> Result<(EstimateOptions, Budget)> {
    let mut opts = EstimateOptions::default();
    let mut budget = Budget::Problem;
    if let Some(m) = opt_count(max_iter, "max_iter")? {
        opts.max_iter = m as u64;
    }
    let Some(options) = options else {
        return Ok((opts, budget));
    };
    for (k, v) in options.iter() {
        let name = k.extract::<String>().unwrap_or_default();
        let v = Some(&v);
        match name.as_str() {
            "max_iter" => {
                if let Some(m) = opt_count(v, "max_iter")? {
                    opts.max_iter = m as u64;
                }
            }
            "gtol" => opts.gtol = opt_float(v, "gtol")?.unwrap_or(opts.gtol),
            "ftol" => opts.ftol = opt_float(v, "ftol")?.unwrap_or(opts.ftol),
            "maxcor" => opts.maxcor = opt_count(v, "maxcor")?.unwrap_or(opts.maxcor),
            "maxls" => opts.maxls = opt_count(v, "maxls")?.unwrap_or(opts.maxls),
            "global_search" => opts.global_search = global_search_of(v)?,
            "regularization" => opts.regularization = regularization_of(v)?,
            "memory_budget" => budget = Budget::Given(opt_count(v, "memory_budget")?),
            "restart_every" => opts.restart_every = opt_count(v, "restart_every")?.unwrap_or(0),
            "log_scale" => opts.log_scale = flag_or(v, "log_scale", false)?,
            "periodic" => opts.periodic = flag_or(v, "periodic", false)?,
            "periodic_rtol" => {
                opts.periodic_rtol = opt_float(v, "periodic_rtol")?.unwrap_or(opts.periodic_rtol)
            }
            "method" => {
                if let Some(v) = v.filter(|v| !v.is_none()) {
                    let name: String = v.extract().map_err(|_| {
                        input_err("method", "must be a string: \"lbfgs\" or \"gauss_newton\"")
                    })?;
                    opts.method = tg1d_core::optim::Method::from_name(&name)?;
                }
            }
            _ => {
                return Err(input_err(
                    name.clone(),
                    format!(
                        "unknown option of {function} -- known options: {}",
                        OPTIONS.join(", ")
                    ),
                ))
            }
        }
    }
    Ok((opts, budget))
}

/// The estimated parameters as a dict name -> array (shape `()` for scalars), split by the
/// core's rule; `kinds[k]` the parameter kind of block `k` (its shape rule).
pub(crate) fn params_dict<'py>(
    py: Python<'py>,
    names: &[String],
    sizes: &[usize],
    kinds: &[Param],
    x: &[f64],
) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for ((name, v), p) in split_blocks(names, sizes, x).into_iter().zip(kinds) {
        d.set_item(name, param_array(py, *p, v.to_vec()))?;
    }
    Ok(d)
}

/// The kinds of single-vessel blocks (their names are the kinds).
fn kinds_of_names(names: &[String]) -> Result<Vec<Param>> {
    Ok(names
        .iter()
        .map(|n| Param::parse(n))
        .collect::<tg1d_core::Result<_>>()?)
}

/// The per-iteration records as a dict of arrays (float64, and uint64 for counts).
pub(crate) fn trace_dict<'py>(py: Python<'py>, trace: &[IterInfo]) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let f = |g: fn(&IterInfo) -> f64| arr1(py, trace.iter().map(g).collect());
    let u = |g: fn(&IterInfo) -> u64| {
        numpy::PyArray1::from_vec(py, trace.iter().map(g).collect::<Vec<u64>>())
    };
    d.set_item("nit", u(|i| i.iteration))?;
    d.set_item("fun", f(|i| i.fun))?;
    d.set_item("pg_norm", f(|i| i.pg_norm))?;
    d.set_item("step", f(|i| i.step))?;
    d.set_item("step_norm", f(|i| i.step_norm))?;
    d.set_item("n_active", u(|i| i.n_active))?;
    d.set_item("ls_trials", u(|i| i.ls_trials))?;
    d.set_item("ls_evals", u(|i| i.ls_evals))?;
    d.set_item("nfev", u(|i| i.nfev))?;
    Ok(d)
}

/// The core result as a dict (the Python `EstimateResult` is built from it).
pub(crate) fn result_dict<'py>(
    py: Python<'py>,
    r: EstimateResult,
    budget: Option<usize>,
) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let kinds = kinds_of_names(&r.names)?;
    d.set_item("params", params_dict(py, &r.names, &r.sizes, &kinds, &r.x)?)?;
    d.set_item("names", PyList::new(py, &r.names)?)?;
    d.set_item("sizes", PyList::new(py, &r.sizes)?)?;
    d.set_item("x", arr1(py, r.x))?;
    d.set_item("fun", r.fun)?;
    d.set_item("jac", arr1(py, r.jac))?;
    d.set_item("nit", r.nit)?;
    d.set_item("nfev", r.nfev)?;
    d.set_item("njev", r.njev)?;
    d.set_item("n_scan", r.n_scan)?;
    d.set_item("x_start", arr1(py, r.x_start))?;
    d.set_item("success", r.success)?;
    d.set_item("status", r.status)?;
    d.set_item("termination", r.termination.name())?;
    d.set_item("message", r.message)?;
    d.set_item("history", arr1(py, r.history))?;
    d.set_item("trace", trace_dict(py, &r.trace)?)?;
    d.set_item("J", r.misfit.j)?;
    d.set_item("J_rel", r.misfit.j_rel)?;
    d.set_item("explained", r.misfit.explained)?;
    d.set_item("active", arr_i8(py, r.active))?;
    d.set_item(
        "problem",
        Py::new(
            py,
            PyProblem {
                kind: crate::problem::ProblemKind::Single(r.problem),
                memory_budget: budget,
            },
        )?,
    )?;
    Ok(d)
}

/// What the Python callback receives after each iteration.
fn info_dict<'py>(
    py: Python<'py>,
    info: &IterInfo,
    names: &[String],
    sizes: &[usize],
    kinds: &[Param],
) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("nit", info.iteration)?;
    d.set_item("fun", info.fun)?;
    d.set_item("pg_norm", info.pg_norm)?;
    d.set_item("step", info.step)?;
    d.set_item("step_norm", info.step_norm)?;
    d.set_item("n_active", info.n_active)?;
    d.set_item("ls_trials", info.ls_trials)?;
    d.set_item("ls_evals", info.ls_evals)?;
    d.set_item("nfev", info.nfev)?;
    d.set_item("params", params_dict(py, names, sizes, kinds, &info.x)?)?;
    d.set_item("x", arr1(py, info.x.clone()))?;
    Ok(d)
}

/// A callback for the core that polls for Ctrl-C and calls the Python callback (if any) with
/// a dict of the iteration's values. `StopIteration` stops the run (status 3); any other
/// exception (KeyboardInterrupt included) stops it and is raised after the run.
pub(crate) fn core_callback(
    user: Option<Py<PyAny>>,
    interrupt: Interrupt,
    names: Vec<String>,
    sizes: Vec<usize>,
    kinds: Vec<Param>,
) -> Callback {
    Box::new(move |info: &IterInfo| -> bool {
        if !interrupt.poll() {
            return false;
        }
        let Some(cb) = &user else { return true };
        Python::attach(|py| {
            let arg = match info_dict(py, info, &names, &sizes, &kinds) {
                Ok(a) => a,
                Err(e) => {
                    interrupt.fail(e.into());
                    return false;
                }
            };
            match cb.call1(py, (arg,)) {
                Ok(_) => true,
                Err(e) if e.is_instance_of::<PyStopIteration>(py) => false,
                Err(e) => {
                    interrupt.fail(e);
                    false
                }
            }
        })
    })
}

/// The Python callback, checked (None: no callback).
fn user_callback(callback: Option<&Bound<'_, PyAny>>) -> Result<Option<Py<PyAny>>> {
    match callback.filter(|c| !c.is_none()) {
        Some(c) if !c.is_callable() => Err(type_err(
            "callback",
            format!("must be callable; got a {}", type_name(c)),
        )),
        Some(c) => Ok(Some(c.clone().unbind())),
        None => Ok(None),
    }
}

/// One estimation of a batch from Python values: the core's inputs, single-vessel or network
/// by the kind of the problem.
fn job_of(
    problem: &Bound<'_, PyAny>,
    obs: &Bound<'_, PyAny>,
    params: &Bound<'_, PyAny>,
    x0: Option<&Bound<'_, PyAny>>,
) -> Result<(PyProblem, Job)> {
    let pp = problem_of(problem)?;
    if let ProblemKind::Network(np) = &pp.kind {
        let item = crate::net_estimate::net_item_of(np, obs, params, x0)?;
        return Ok((pp, Job::Network(item)));
    }
    let (pp, item) = item_of(pp, obs, params, x0)?;
    Ok((pp, Job::Single(item)))
}

/// One single-vessel estimation from Python values: the core's inputs.
fn item_of(
    pp: PyProblem,
    obs: &Bound<'_, PyAny>,
    params: &Bound<'_, PyAny>,
    x0: Option<&Bound<'_, PyAny>>,
) -> Result<(PyProblem, BatchItem)> {
    let obs = obs_of(obs)?;
    let single = pp.single("estimate")?;
    let blocks = bounds_of(single, params)?;
    let x0 = start_of(single, &blocks, x0)?;
    let item = BatchItem {
        problem: single.clone(),
        obs,
        bounds: blocks.into_iter().map(|b| b.3).collect(),
        x0,
    };
    Ok((pp, item))
}

/// Low-level estimation (the public `tg1d.estimate` wraps it): returns a dict of the result.
/// Options (see [`options_of`]): `gtol`, `ftol`, `maxcor`, `maxls`, `global_search`,
/// `regularization`, `memory_budget`. `scan_progress=True`: a line on stderr when the global
/// scan ends (its points, failures, time, best and start J).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (problem, obs, params, x0=None, max_iter=None, callback=None, scan_progress=None, **options))]
pub fn estimate<'py>(
    py: Python<'py>,
    problem: &Bound<'py, PyAny>,
    obs: &Bound<'py, PyAny>,
    params: &Bound<'py, PyAny>,
    x0: Option<&Bound<'py, PyAny>>,
    max_iter: Option<&Bound<'py, PyAny>>,
    callback: Option<&Bound<'py, PyAny>>,
    scan_progress: Option<&Bound<'py, PyAny>>,
    options: Option<&Bound<'py, PyDict>>,
) -> Result<Bound<'py, PyDict>> {
    let scan_progress = flag_or(scan_progress, "scan_progress", false)?;
    let pp = problem_of(problem)?;
    let (mut opts, budget) = options_of(max_iter, options, "estimate")?;
    opts.memory_budget = budget.of(&pp);
    let user = user_callback(callback)?;
    if let ProblemKind::Network(np) = &pp.kind {
        return crate::net_estimate::estimate(
            py,
            np,
            pp.memory_budget,
            obs,
            params,
            x0,
            &opts,
            user,
        );
    }
    let (pp, item) = item_of(pp, obs, params, x0)?;
    let names: Vec<String> = item
        .bounds
        .iter()
        .map(|b| b.param.name().to_string())
        .collect();
    let sizes: Vec<usize> = item
        .bounds
        .iter()
        .map(|b| b.param.size(&item.problem))
        .collect::<tg1d_core::Result<_>>()?;
    let kinds = kinds_of_names(&names)?;
    let res = detached(py, |interrupt| {
        let cb = core_callback(user, interrupt.clone(), names, sizes, kinds);
        let run = || {
            optim::estimate(
                &item.problem,
                &item.obs,
                &item.bounds,
                item.x0.clone(),
                &opts,
                Some(cb),
            )
        };
        if scan_progress {
            with_scan_hook(
                |r: &ScanReport| {
                    // (a line that cannot be written is dropped: the estimation goes on)
                    Python::attach(|py| {
                        let _ = crate::periodic::write_stderr(py, &format!("{}\n", scan_line(r)));
                    });
                },
                run,
            )
        } else {
            run()
        }
    })?;
    result_dict(py, res, pp.memory_budget)
}

/// The progress line of the end of a global scan.
fn scan_line(r: &ScanReport) -> String {
    format!(
        "tg1d: estimate: global scan: {} points ({} failed) in {:.2} s, best J = {:.6e} (start J = {:.6e})",
        r.points, r.failed, r.seconds, r.best, r.start
    )
}

/// The progress line of item `k` of a batch, the `c`-th of `n` to finish, after `secs` seconds.
fn batch_line(k: usize, c: usize, n: usize, r: &tg1d_core::Result<JobResult>, secs: f64) -> String {
    let what = match r {
        Ok(JobResult::Single(e)) => format!("J = {:.6e}, {} iterations", e.fun, e.nit),
        Ok(JobResult::Network(e)) => format!("J = {:.6e}, {} iterations", e.fun, e.nit),
        Err(e) => format!("failed: {e}"),
    };
    format!("tg1d: estimate_batch: item {k} done ({c}/{n}): {what}, {secs:.2} s")
}

/// Many independent estimations in parallel on all cores (`threads=None`) or on `threads`
/// threads (at most `tg1d_core::optim::batch::MAX_THREADS`), the GIL released: `items` is a
/// list of `(problem, obs, params, x0)` tuples (`x0` may be None), single-vessel and network
/// problems mixed at will (for a network, `obs` a list of per-vessel `tg1d.Observations` and
/// `params` names `"<vessel>.<name>"`, as for `estimate`). Returns a list of result dicts, in
/// order; the results are bitwise those of the serial runs and of `estimate` item by item. An item that fails
/// becomes its exception object in the list when `return_errors=True`; otherwise the first
/// failure is raised, of its class and with its attributes, its index in the message. Options
/// as for `estimate` (`max_iter` among them). `progress=True`: a line on stderr as each item
/// finishes (its index, J and iterations or its error, its time).
#[pyfunction]
#[pyo3(signature = (items, threads=None, return_errors=None, progress=None, **options))]
pub fn estimate_batch<'py>(
    py: Python<'py>,
    items: &Bound<'py, PyAny>,
    threads: Option<&Bound<'py, PyAny>>,
    return_errors: Option<&Bound<'py, PyAny>>,
    progress: Option<&Bound<'py, PyAny>>,
    options: Option<&Bound<'py, PyDict>>,
) -> Result<Bound<'py, PyList>> {
    let return_errors = flag_or(return_errors, "return_errors", false)?;
    let progress = flag_or(progress, "progress", false)?;
    let (opts, budget) = options_of(None, options, "estimate_batch")?;
    let threads = opt_count(threads, "threads")?;
    tg1d_core::optim::batch::check_threads(threads)?;
    let list = items.cast::<PyList>().map_err(|_| {
        type_err(
            "items",
            format!(
                "must be a list of (problem, obs, params, x0) tuples; got a {}",
                type_name(items)
            ),
        )
    })?;
    let mut batch = Vec::with_capacity(list.len());
    let mut item_opts = Vec::with_capacity(list.len());
    let mut budgets = Vec::with_capacity(list.len());
    for (k, it) in list.iter().enumerate() {
        let at = |e: Error| Error::Py(e.into_pyerr_at(&format!("items[{k}]")));
        let tup = it.cast::<PyTuple>().map_err(|_| {
            input_err(
                format!("items[{k}]"),
                "must be a tuple (problem, obs, params, x0)".to_string(),
            )
        })?;
        if tup.len() != 4 {
            return Err(input_err(
                format!("items[{k}]"),
                format!("has {} entries; give (problem, obs, params, x0)", tup.len()),
            ));
        }
        let x0 = tup.get_item(3)?;
        let (pp, item) = job_of(
            &tup.get_item(0)?,
            &tup.get_item(1)?,
            &tup.get_item(2)?,
            Some(&x0),
        )
        .map_err(at)?;
        budgets.push(pp.memory_budget);
        item_opts.push(EstimateOptions {
            memory_budget: budget.of(&pp),
            ..opts.clone()
        });
        batch.push(item);
    }
    let n_items = batch.len();
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let done = |k: usize, r: &tg1d_core::Result<JobResult>, secs: f64| {
        if progress {
            let c = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            let line = batch_line(k, c, n_items, r, secs);
            // (a line that cannot be written is dropped: the estimation goes on)
            Python::attach(|py| {
                let _ = crate::periodic::write_stderr(py, &format!("{line}\n"));
            });
        }
    };
    let results = detached(py, |_| {
        estimate_jobs_with_progress(&batch, &|k| &item_opts[k], threads, &done)
    })?;
    let out = PyList::empty(py);
    for (k, ((r, budget), job)) in results.into_iter().zip(budgets).zip(&batch).enumerate() {
        match (r, job) {
            (Ok(JobResult::Single(r)), _) => out.append(result_dict(py, r, budget)?)?,
            (Ok(JobResult::Network(r)), Job::Network(it)) => {
                let kinds = crate::net_estimate::kinds_of(&it.bounds);
                let x_start = crate::net_estimate::start_values(it)?;
                out.append(crate::net_estimate::net_result_dict(
                    py, r, x_start, &kinds, budget,
                )?)?
            }
            (Ok(JobResult::Network(_)), Job::Single(_)) => {
                return Err(tg1d_core::Tg1dError::Estimation(format!(
                    "internal: items[{k}] gave a network result for a single-vessel problem"
                ))
                .into())
            }
            (Err(e), _) => {
                let err = Error::from(e).into_pyerr_at(&format!("items[{k}]"));
                if return_errors {
                    out.append(err.value(py))?;
                } else {
                    return Err(err.into());
                }
            }
        }
    }
    Ok(out)
}
