//! `tg1d.identifiability`: the Gauss–Newton analysis of `tg1d_core::identify` for a single
//! vessel or a network, as a dict of NumPy arrays.

use crate::convert::{arr1, arr2, type_name};
use crate::errors::{input_err, Result};
use crate::gil::detached;
use crate::network::{net_obs_of, refs};
use crate::problem::{names_of, problem_of, ProblemKind, PyProblem};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use tg1d_core::identify::{identifiability_network, identifiability_network_periodic, Noise};
use tg1d_core::network::NetProblem;
use tg1d_core::params::{NetParam, Param};

/// The noise standard deviations from a dict `{"area": .., "flux": .., "pressure": ..,
/// "split": ..}` (absent keys: 0, i.e. that quantity's rows carry no noise).
fn noise_of(obj: &Bound<'_, PyAny>) -> Result<Noise> {
    let d = obj.cast::<PyDict>().map_err(|_| {
        input_err(
            "noise",
            format!(
                "must be a dict {{\"area\": sd, \"flux\": sd, \"pressure\": sd, \"split\": sd}}; got a {}",
                type_name(obj)
            ),
        )
    })?;
    let mut n = Noise {
        area: 0.0,
        flux: 0.0,
        pressure: 0.0,
        split: 0.0,
    };
    for (k, v) in d.iter() {
        let key: String = k.extract().map_err(|_| {
            input_err(
                "noise",
                "keys must be \"area\", \"flux\", \"pressure\" or \"split\"",
            )
        })?;
        let x: f64 = v.extract().map_err(|_| {
            input_err(
                format!("noise[{key:?}]"),
                format!("must be a number; got a {}", type_name(&v)),
            )
        })?;
        if !(x >= 0.0 && x.is_finite()) {
            return Err(input_err(
                format!("noise[{key:?}]"),
                format!("{x} is not a finite standard deviation >= 0"),
            ));
        }
        match key.as_str() {
            "area" => n.area = x,
            "flux" => n.flux = x,
            "pressure" => n.pressure = x,
            "split" => n.split = x,
            _ => {
                return Err(input_err(
                    "noise",
                    format!(
                    "unknown key {key:?}: the keys are \"area\", \"flux\", \"pressure\", \"split\""
                ),
                ))
            }
        }
    }
    Ok(n)
}

/// Identifiability of `params` at the values in `problem`, for the observations `obs` and
/// measurement noise of standard deviations `noise` (a dict with keys "area", "flux",
/// "pressure", "split", in the data's units; missing keys are 0). Clinical data in `obs` add
/// one row per measured value: a cuff's systolic and diastolic values with the "pressure"
/// noise, a mean flow with the "flux" noise, a flow split with the "split" noise (a fraction).
///
/// Built from the tangent-linear sensitivities of the model values at the observations (one
/// tangent run per parameter component): the Gauss–Newton matrix `H = S^T W S` (`W` the
/// squared weights, NaN data left out), its eigen-decomposition in relative units
/// (`theta_j / |theta_j|`), the covariance of the least-squares estimate under that noise, the
/// standard errors (`inf` for a component in a direction the data do not determine), the
/// correlations, and per observed site how strongly it informs each component.
///
/// `params` are names as for `gradient` (`"<vessel>.<name>"` on a network). Returns a dict:
/// `names`, `sizes`, `theta`, `std_errors`, `correlations` (p, p), `covariance` (p, p),
/// `gauss_newton` (p, p), `eigenvalues` (descending) and `eigenvectors` (p, p, columns, relative
/// units), `scale`, `null_directions`, `condition`, `poorly_determined` (the three weakest
/// directions: eigenvalue and the components' weights by label) and `sites` (a list of dicts
/// `vessel`, `set`, `z`, `quantity`, `sensitivity` (p,); `quantity` is "area", "flux",
/// "pressure", or for a clinical value "systolic", "diastolic", "mean_flow", "flow_split").
///
/// `periodic=True` (a network of one cycle, data of the periodic state): the analysis at the
/// cycle from the periodic state of the problem's parameters (found from its initial state to
/// the relative change `periodic_rtol`), with the tangents through that state, so that the
/// standard errors are those of `estimate(..., periodic=True)` (docs/model.md §9); the dict's
/// `problem` is that cycle.
///
/// >>> import numpy as np, tg1d
/// >>> v = tg1d.Vessel(nodes=np.linspace(0, 10, 21), area0=3.0, beta=1e5)
/// >>> t = np.linspace(0, 0.05, 51)
/// >>> p = tg1d.Problem(v, tg1d.Flux(t, 20 * np.sin(np.pi * t / 0.05) ** 2),
/// ...                  tg1d.Windkessel(r1=100.0, c=1e-4, r2=1e3), dt=2e-4, n_steps=250)
/// >>> sim = p.simulate()
/// >>> obs = tg1d.Observations(z=[5.0], t=sim.t[::25], flux=sim.flux[::25, 10:11])
/// >>> id = tg1d.identifiability(p, obs, ["beta", "r1"], noise={"flux": 0.1})
/// >>> id["names"], id["std_errors"].shape
/// (['beta', 'r1'], (2,))
#[pyfunction]
#[pyo3(signature = (problem, obs, params, *, noise, periodic=None, periodic_rtol=None))]
pub fn identifiability<'py>(
    py: Python<'py>,
    problem: &Bound<'py, PyAny>,
    obs: &Bound<'py, PyAny>,
    params: &Bound<'py, PyAny>,
    noise: &Bound<'py, PyAny>,
    periodic: Option<&Bound<'py, PyAny>>,
    periodic_rtol: Option<&Bound<'py, PyAny>>,
) -> Result<Bound<'py, PyDict>> {
    let periodic = crate::convert::flag_or(periodic, "periodic", false)?;
    let rtol = crate::convert::float_or(periodic_rtol, "periodic_rtol", 1e-10)?;
    let pp = problem_of(problem)?;
    let names = names_of(params, "params")?;
    if names.is_empty() {
        return Err(input_err("params", "name at least one parameter"));
    }
    let noise = noise_of(noise)?;
    // one path: a single-vessel problem is the network of one vessel (its names unprefixed)
    let (np, qs): (NetProblem, Vec<NetParam>) = match &pp.kind {
        ProblemKind::Single(p) => {
            let np = NetProblem::from_problem(p)?;
            let qs = names
                .iter()
                .map(|n| {
                    Ok(NetParam::Vessel {
                        vessel: 0,
                        param: Param::parse(n)?,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            (np, qs)
        }
        ProblemKind::Network(p) => {
            let qs = names
                .iter()
                .map(|n| Ok(NetParam::parse(p.network(), n)?))
                .collect::<Result<Vec<_>>>()?;
            (p.clone(), qs)
        }
    };
    if periodic && matches!(pp.kind, ProblemKind::Single(_)) {
        return Err(input_err(
            "periodic",
            "the analysis through the periodic state is for networks -- make the problem a one-vessel network (a tg1d.Network of that one vessel)",
        ));
    }
    let obs = net_obs_of(&np, obs)?;
    let (id, sites, cycle) = detached(py, |_| {
        if periodic {
            identifiability_network_periodic(&np, &refs(&obs), &qs, &noise, rtol)
                .map(|(i, s, c)| (i, s, Some(c)))
        } else {
            identifiability_network(&np, &refs(&obs), &qs, &noise).map(|(i, s)| (i, s, None))
        }
    })?;
    let p = id.theta.len();
    // component labels: "name" for a scalar, "name[i]" for a field's i-th value
    let mut labels = Vec::with_capacity(p);
    for (n, &s) in names.iter().zip(&id.sizes) {
        if s == 1 {
            labels.push(n.clone());
        } else {
            labels.extend((0..s).map(|i| format!("{n}[{i}]")));
        }
    }
    let d = PyDict::new(py);
    d.set_item("names", names)?;
    d.set_item("sizes", id.sizes.clone())?;
    d.set_item("labels", labels.clone())?;
    d.set_item("theta", arr1(py, id.theta.clone()))?;
    d.set_item("std_errors", arr1(py, id.std_errors.clone()))?;
    d.set_item("correlations", arr2(py, id.correlations.clone(), p, p))?;
    d.set_item("covariance", arr2(py, id.covariance.clone(), p, p))?;
    d.set_item("gauss_newton", arr2(py, id.gauss_newton.clone(), p, p))?;
    d.set_item("eigenvalues", arr1(py, id.eigenvalues.clone()))?;
    d.set_item("eigenvectors", arr2(py, id.eigenvectors.clone(), p, p))?;
    d.set_item("scale", arr1(py, id.scale.clone()))?;
    d.set_item("null_directions", id.null_directions)?;
    d.set_item("condition", id.condition)?;
    let weak = PyList::empty(py);
    for c in (0..p).rev().take(3) {
        let w = PyDict::new(py);
        w.set_item("eigenvalue", id.eigenvalues[c])?;
        let comp = PyDict::new(py);
        for (a, l) in labels.iter().enumerate() {
            comp.set_item(l, id.eigenvectors[a * p + c])?;
        }
        w.set_item("components", comp)?;
        weak.append(w)?;
    }
    d.set_item("poorly_determined", weak)?;
    let sl = PyList::empty(py);
    for s in sites {
        let e = PyDict::new(py);
        e.set_item("vessel", s.vessel)?;
        e.set_item("set", s.set)?;
        e.set_item("z", s.z)?;
        e.set_item("quantity", s.quantity)?;
        e.set_item("sensitivity", arr1(py, s.values))?;
        sl.append(e)?;
    }
    d.set_item("sites", sl)?;
    d.set_item("periodic", periodic)?;
    if let Some(c) = cycle {
        d.set_item(
            "problem",
            Py::new(
                py,
                PyProblem {
                    kind: ProblemKind::Network(c),
                    memory_budget: pp.memory_budget,
                },
            )?,
        )?;
    }
    Ok(d)
}
