//! `tg1d.estimate` and the items of `tg1d.estimate_batch` on network problems: the bounds and
//! starts of `"<vessel>.<name>"` parameters from Python values, the result as the dict the
//! Python `EstimateResult` is built from. The rules are the core's
//! (`tg1d_core::optim::estimate_network`, `tg1d_core::optim::batch`).

use crate::convert::{arr1, arr_i8, scalar_or_len, text, type_name};
use crate::errors::{input_err, type_err, Result};
use crate::estimate::{core_callback, params_dict, trace_dict};
use crate::gil::detached;
use crate::network::{net_obs_of, param_of};
use crate::problem::{ProblemKind, PyProblem};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use tg1d_core::network::NetProblem;
use tg1d_core::optim::batch::NetBatchItem;
use tg1d_core::optim::{estimate_network, EstimateOptions, NetBounds, NetEstimateResult};
use tg1d_core::params::{NetParam, NetParamSet, Param};

/// The shape kind of each estimated block (a shared factor is a scalar).
pub(crate) fn kinds_of(bounds: &[NetBounds]) -> Vec<Param> {
    bounds
        .iter()
        .map(|b| match &b.param {
            NetParam::Vessel { param, .. } => *param,
            NetParam::Factor { .. } => Param::Alpha,
        })
        .collect()
}

/// One network estimation from Python values: `obs` one `tg1d.Observations` or a list of them
/// (each naming its vessel), `params` a dict `"<vessel>.<name>"` -> `(lo, hi)` (floats, or
/// arrays for fields, None for no bound), `x0` None or a dict of starts (missing names: the
/// problem's values).
pub(crate) fn net_item_of(
    p: &NetProblem,
    obs: &Bound<'_, PyAny>,
    params: &Bound<'_, PyAny>,
    x0: Option<&Bound<'_, PyAny>>,
) -> Result<NetBatchItem> {
    let obs = net_obs_of(p, obs)?;
    let d = params.cast::<PyDict>().map_err(|_| {
        type_err(
            "params",
            format!(
                "must be a dict \"<vessel>.<name>\" -> (lo, hi); got a {}",
                type_name(params)
            ),
        )
    })?;
    if d.is_empty() {
        return Err(input_err(
            "params",
            "is empty -- name at least one parameter, e.g. {\"aorta.r2\": (1e2, 1e5)}",
        ));
    }
    let x0d = match x0.filter(|x| !x.is_none()) {
        Some(x) => Some(
            x.cast::<PyDict>()
                .map_err(|_| {
                    type_err(
                        "x0",
                        format!(
                            "must be None or a dict \"<vessel>.<name>\" -> start; got a {}",
                            type_name(x)
                        ),
                    )
                })?
                .clone(),
        ),
        None => None,
    };
    let mut bounds = Vec::with_capacity(d.len());
    let mut names = Vec::with_capacity(d.len());
    let mut starts: Option<Vec<f64>> = x0d.as_ref().map(|_| Vec::new());
    for (k, v) in d.iter() {
        let name = text(&k, "params key")?;
        let (q, _) = param_of(p, &name)?;
        let one = NetParamSet::new(p, std::slice::from_ref(&q))?;
        let n = one.len();
        let (lo, hi) = crate::estimate::bound_pair(&v, &name, n)?;
        if let (Some(st), Some(xd)) = (starts.as_mut(), x0d.as_ref()) {
            let x = match xd.get_item(&name)? {
                Some(x) => scalar_or_len(&x, &format!("x0[{name:?}]"), n)?,
                None => one.get(p)?,
            };
            st.extend(if x.len() == 1 && n != 1 {
                vec![x[0]; n]
            } else {
                x
            });
        }
        names.push(name);
        bounds.push(NetBounds { param: q, lo, hi });
    }
    if let Some(xd) = &x0d {
        for k in xd.keys() {
            let name = text(&k, "x0 key")?;
            if !names.contains(&name) {
                return Err(input_err(
                    "x0",
                    format!(
                        "names {name:?}, which is not estimated -- estimated: {}",
                        names.join(", ")
                    ),
                ));
            }
        }
    }
    Ok(NetBatchItem {
        problem: p.clone(),
        obs,
        bounds,
        x0: starts,
    })
}

/// The start of an item: its `x0`, or the problem's values.
pub(crate) fn start_values(it: &NetBatchItem) -> Result<Vec<f64>> {
    match &it.x0 {
        Some(x) => Ok(x.clone()),
        None => {
            let params: Vec<NetParam> = it.bounds.iter().map(|b| b.param.clone()).collect();
            Ok(NetParamSet::new(&it.problem, &params)?.get(&it.problem)?)
        }
    }
}

/// The core result as a dict (the Python `EstimateResult` is built from it); `x_start` the
/// start of the local search, `kinds` the shape kind of each block.
pub(crate) fn net_result_dict<'py>(
    py: Python<'py>,
    r: NetEstimateResult,
    x_start: Vec<f64>,
    kinds: &[Param],
    budget: Option<usize>,
) -> Result<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("params", params_dict(py, &r.names, &r.sizes, kinds, &r.x)?)?;
    out.set_item("names", PyList::new(py, &r.names)?)?;
    out.set_item("sizes", PyList::new(py, &r.sizes)?)?;
    out.set_item("x", arr1(py, r.x))?;
    out.set_item("fun", r.fun)?;
    out.set_item("jac", arr1(py, r.jac))?;
    out.set_item("nit", r.nit)?;
    out.set_item("nfev", r.nfev)?;
    out.set_item("njev", r.njev)?;
    out.set_item("n_scan", 0)?;
    out.set_item("restarts", r.restarts)?;
    out.set_item("periodic_cycles", r.periodic_cycles)?;
    out.set_item("periodic_sweeps", r.periodic_sweeps)?;
    out.set_item("x_start", arr1(py, x_start))?;
    out.set_item("success", r.success)?;
    out.set_item("status", r.status)?;
    out.set_item("termination", r.termination.name())?;
    out.set_item("message", r.message)?;
    out.set_item("history", arr1(py, r.history))?;
    out.set_item("trace", trace_dict(py, &r.trace)?)?;
    out.set_item("J", r.misfit.j)?;
    out.set_item("J_rel", r.misfit.j_rel)?;
    out.set_item("explained", r.misfit.explained)?;
    out.set_item("active", arr_i8(py, r.active))?;
    out.set_item(
        "problem",
        Py::new(
            py,
            PyProblem {
                kind: ProblemKind::Network(r.problem),
                memory_budget: budget,
            },
        )?,
    )?;
    Ok(out)
}

/// `tg1d.estimate` on a network problem (the local search of the single-vessel estimator: no
/// global scan, no field regularization on networks), `callback` as for one vessel.
#[allow(clippy::too_many_arguments)]
pub(crate) fn estimate<'py>(
    py: Python<'py>,
    p: &NetProblem,
    budget: Option<usize>,
    obs: &Bound<'py, PyAny>,
    params: &Bound<'py, PyAny>,
    x0: Option<&Bound<'py, PyAny>>,
    opts: &EstimateOptions,
    user: Option<Py<PyAny>>,
) -> Result<Bound<'py, PyDict>> {
    let item = net_item_of(p, obs, params, x0)?;
    let kinds = kinds_of(&item.bounds);
    let x_start = start_values(&item)?;
    let names = NetParamSet::new(
        p,
        &item
            .bounds
            .iter()
            .map(|b| b.param.clone())
            .collect::<Vec<_>>(),
    )?;
    let (sizes, names) = (names.sizes.clone(), names.names(p.network()));
    let k2 = kinds.clone();
    let r = detached(py, |interrupt| {
        let cb = core_callback(user, interrupt.clone(), names, sizes, k2);
        estimate_network(
            &item.problem,
            &item.obs_refs(),
            &item.bounds,
            item.x0.clone(),
            opts,
            Some(cb),
        )
    })?;
    net_result_dict(py, r, x_start, &kinds, budget)
}
