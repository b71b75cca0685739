//! The oracle of `estimate`: which parameters a problem has, bounds of every shape, the error
//! the documented validation must raise first, and one checked call.
#![allow(clippy::all)]

use std::time::Instant;

use super::*;
use tg1d_core::model::{Condition, Problem};
use tg1d_core::observe::Observations;
use tg1d_core::optim::{estimate, Bounds, EstimateOptions, GlobalSearch, Regularization};
use tg1d_core::params::Param;
use tg1d_core::Tg1dError;

/// Does the problem have the parameter (the documented rules, written out)?
pub fn applicable(name: &str, p: &Problem) -> bool {
    match name {
        "beta" => p.vessel().beta().is_some(),
        "beta0" | "beta1" => p.vessel().beta().is_none(),
        "area0" | "alpha" | "friction" => true,
        "inlet" => p.inlet().series().is_some(),
        "outlet" => p.outlet().series().is_some(),
        "r1" | "c" | "r2" => matches!(p.outlet(), Condition::Windkessel(_)),
        _ => Param::parse(name).and_then(|q| q.size(p)).is_ok(),
    }
}

pub fn block_values(name: &str, p: &Problem) -> Vec<f64> {
    Param::parse(name)
        .and_then(|q| q.get(p))
        .unwrap_or_else(|_| vec![1.0])
}

pub fn make_bounds(kind: u8, scalar: bool, u1: f64, u2: f64, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = x.len();
    let (fl, fh) = (10f64.powf(-2.0 * u1), 10f64.powf(2.0 * u2));
    let mut lo: Vec<f64> = Vec::with_capacity(n);
    let mut hi: Vec<f64> = Vec::with_capacity(n);
    for &xi in x {
        let (l, h) = if xi > 0.0 {
            (xi * fl, xi * fh)
        } else if xi == 0.0 {
            (0.0, fh)
        } else {
            (xi * fh, xi * fl)
        };
        lo.push(l);
        hi.push(h);
    }
    if scalar && kind != 1 {
        lo = vec![lo.iter().cloned().fold(f64::INFINITY, f64::min)];
        hi = vec![hi.iter().cloned().fold(f64::NEG_INFINITY, f64::max)];
    }
    match kind {
        1 => (x.to_vec(), x.to_vec()),
        2 => {
            let l = if u1 < 0.5 {
                vec![f64::NEG_INFINITY; lo.len()]
            } else {
                lo
            };
            (l, vec![f64::INFINITY; hi.len()])
        }
        3 => (vec![-1e308], vec![1e308]),
        4 => (hi, lo),
        5 => {
            lo[0] = f64::NAN;
            (lo, hi)
        }
        6 => (vec![lo[0]; n + 1], vec![hi[0]; n + 1]),
        7 => {
            let m = x.iter().fold(0.0f64, |m, v| m.max(v.abs())) + 1.0;
            (vec![4.0 * m], vec![8.0 * m])
        }
        8 => (vec![f64::INFINITY], vec![f64::INFINITY]),
        9 => (vec![1e300], vec![1.5e300]),
        _ => (lo, hi),
    }
}

pub fn expand(v: &[f64], n: usize) -> Option<Vec<f64>> {
    match v.len() {
        1 => Some(vec![v[0]; n]),
        k if k == n => Some(v.to_vec()),
        _ => None,
    }
}

/// The validation error `estimate` must raise first, if any: (name, is it raised before any
/// evaluation?).
pub fn predicted_estimate_error(
    names: &[String],
    p: &Problem,
    bounds: &[Bounds],
    x0: &Option<Vec<f64>>,
    opts: &EstimateOptions,
) -> Option<(String, bool)> {
    for (k, nm) in names.iter().enumerate() {
        if names[..k].contains(nm) {
            return Some(("parameters".into(), true));
        }
        if !applicable(nm, p) {
            return Some((nm.clone(), true));
        }
    }
    if names.is_empty() {
        return Some(("parameters".into(), true));
    }
    let mut lo = Vec::new();
    let mut hi = Vec::new();
    let mut sizes = Vec::new();
    for (b, nm) in bounds.iter().zip(names) {
        let n = block_values(nm, p).len();
        sizes.push(n);
        let (Some(l), Some(h)) = (expand(&b.lo, n), expand(&b.hi, n)) else {
            return Some((format!("bounds of {nm}"), true));
        };
        if l.iter()
            .zip(&h)
            .any(|(l, h)| l.is_nan() || h.is_nan() || l > h)
        {
            return Some((format!("bounds of {nm}"), true));
        }
        lo.extend(l);
        hi.extend(h);
    }
    let x: Vec<f64> = match x0 {
        Some(x) => x.clone(),
        None => names.iter().flat_map(|nm| block_values(nm, p)).collect(),
    };
    if x.len() != lo.len() {
        return Some(("x0".into(), true));
    }
    let mut off = 0;
    for (nm, n) in names.iter().zip(&sizes) {
        for i in off..off + n {
            // a start must be a number inside the bounds (an infinite start inside infinite bounds
            // is no start)
            if !(x[i] >= lo[i] && x[i] <= hi[i]) || !x[i].is_finite() {
                return Some((format!("start of {nm}"), true));
            }
        }
        off += n;
    }
    let is_field = |n: &String| n == "beta0" || n == "area0";
    let has_field = names.iter().any(is_field);
    let early = !(has_field && opts.regularization != Regularization::None);
    if let Regularization::Smooth(g) | Regularization::Identity(g) = opts.regularization {
        // an explicit term needs a field parameter (issue #18, H9d), before any forward run
        if !has_field {
            return Some(("regularization".into(), true));
        }
        // a finite weight, small enough that the penalty at a deviation of the prior's size
        // does not overflow (H9e)
        let n_field: usize = names
            .iter()
            .zip(&sizes)
            .filter(|(n, _)| is_field(n))
            .map(|(_, s)| *s)
            .sum();
        if !(g >= 0.0) || !g.is_finite() || g > f64::MAX / (4.0 * n_field.max(1) as f64) {
            return Some(("regularization".into(), false));
        }
    }
    let finite = lo.iter().chain(&hi).all(|v| v.is_finite());
    if matches!(opts.global_search, GlobalSearch::Scan(_)) && (lo.len() > 2 || !finite) {
        return Some(("global_search".into(), early));
    }
    let bad_solver = opts.maxcor == 0
        || opts.maxls == 0
        || !(opts.gtol >= 0.0)
        || !(opts.ftol >= 0.0)
        || lo.iter().any(|l| *l == f64::INFINITY)
        || hi.iter().any(|h| *h == f64::NEG_INFINITY);
    if bad_solver && opts.global_search == GlobalSearch::Off {
        return Some(("ProjectedLbfgs".into(), early));
    }
    None
}

/// One call of `estimate`, checked against the oracle of its validation and the contract of its
/// result. Returns the time it took.
#[allow(clippy::too_many_arguments)]
pub fn check_estimate(
    p: &Problem,
    obs: &Observations,
    names: &[String],
    bounds: &[Bounds],
    x0: Option<Vec<f64>>,
    opts: &EstimateOptions,
    cb: Option<tg1d_core::optim::estimate::Callback>,
    stops: bool,
    t: &mut Tally,
    ex: &dyn Fn(&str) -> String,
) -> f64 {
    let start = Instant::now();
    let gamma = match opts.regularization {
        Regularization::Smooth(g) | Regularization::Identity(g) => g,
        _ => 0.0,
    };
    let predicted = predicted_estimate_error(names, p, bounds, &x0, opts);
    let nan_in_inputs = bounds
        .iter()
        .any(|b| b.lo.iter().chain(&b.hi).any(|v| v.is_nan()))
        || x0.as_ref().is_some_and(|x| x.iter().any(|v| v.is_nan()))
        || gamma.is_nan()
        || opts.gtol.is_nan()
        || opts.ftol.is_nan();
    let r = catch(|| estimate(p, obs, bounds, x0.clone(), opts, cb));
    t.result("estimate", &r);
    if let Ok(Err(e)) = &r {
        // what the refusals are, without their numbers
        let m: String = e
            .to_string()
            .chars()
            .filter(|ch| !ch.is_ascii_digit())
            .take(70)
            .collect();
        t.note(&format!("{}: {m}", variant(e)));
    }
    match &r {
        Err(pm) => t.violation("estimate panics", || ex(pm)),
        Ok(Ok(res)) => {
            if let Some((name, true)) = &predicted {
                t.violation("estimate accepts what its validation must refuse", || {
                    ex(&format!("expected an error naming {name}"))
                });
            }
            if !all_finite(&res.x)
                || !res.fun.is_finite()
                || !all_finite(&res.jac)
                || !all_finite(&res.x_start)
                || !all_finite(&res.history)
            {
                t.violation(
                    "estimate: non-finite x, fun, jac, x_start or history in Ok",
                    || {
                        ex(&format!(
                            "x {:?} fun {} jac {:?} history {:?}",
                            res.x, res.fun, res.jac, res.history
                        ))
                    },
                );
            }
            if !misfit_finite(&res.misfit) {
                let class = if res.misfit.j.is_finite() {
                    "estimate: misfit J_rel / explained NaN in Ok (nothing measured)"
                } else {
                    "estimate: misfit J not finite in Ok"
                };
                t.violation(class, || ex(&format!("{:?}", res.misfit)));
            }
            // inside the bounds, shaped as asked
            let mut off = 0;
            for (bd, nm) in bounds.iter().zip(names) {
                let n = block_values(nm, p).len();
                let (l, h) = (
                    expand(&bd.lo, n).unwrap_or_default(),
                    expand(&bd.hi, n).unwrap_or_default(),
                );
                for i in 0..n.min(l.len()).min(h.len()) {
                    let v = res.x.get(off + i).copied().unwrap_or(f64::NAN);
                    if !(v >= l[i] && v <= h[i]) {
                        t.violation("estimate: x outside the bounds", || {
                            ex(&format!("{nm}[{i}] = {v} not in [{}, {}]", l[i], h[i]))
                        });
                    }
                }
                off += n;
            }
            if res.x.len() != off || res.names != names {
                t.violation(
                    "estimate: names / sizes of the result do not match the request",
                    || ex(&format!("{:?}", res.names)),
                );
            }
            if res.n_outside_bounds != 0 {
                t.violation("estimate: evaluations outside the bounds", || {
                    ex(&res.n_outside_bounds.to_string())
                });
            }
            if !(0..=3).contains(&res.status) {
                t.violation("estimate: unknown status", || ex(&res.status.to_string()));
            }
            if stops && res.nit > 1 {
                t.violation(
                    "estimate: the callback returned false but the iterations went on",
                    || ex(&res.nit.to_string()),
                );
            }
        }
        Ok(Err(e)) => {
            let m = e.to_string();
            match &predicted {
                Some((name, early)) => {
                    let named = m.contains(name.as_str())
                        && (name == "ProjectedLbfgs" || input_name(e) == Some(name.as_str()));
                    if !named
                        && (*early
                            || !(e.is_unstable_state()
                                || matches!(e, Tg1dError::Input { .. } | Tg1dError::Estimation(_))))
                    {
                        let inf_start = name.starts_with("start of")
                            && x0
                                .as_ref()
                                .is_some_and(|x| x.iter().any(|v| v.is_infinite()));
                        let class = if inf_start {
                            "estimate: an infinite start inside infinite bounds is accepted (then the scaling makes NaN)"
                        } else {
                            "estimate: a validation error other than the documented one"
                        };
                        t.violation(class, || ex(&format!("expected {name}; got {m}")));
                    }
                }
                None => {
                    if !nan_in_inputs
                        && matches!(e, Tg1dError::Input { .. } | Tg1dError::Estimation(_))
                        && (m.contains("NaN") || m.contains("(got inf)"))
                    {
                        // finite bounds whose width hi - lo overflows to inf break the scaling
                        let overflow = bounds.iter().any(|b| {
                            b.lo.iter()
                                .zip(b.hi.iter().cycle())
                                .chain(b.hi.iter().zip(b.lo.iter().cycle()).map(|(h, l)| (l, h)))
                                .any(|(l, h)| {
                                    l.is_finite() && h.is_finite() && !(h - l).is_finite()
                                })
                        });
                        let class = if overflow {
                            "estimate: an error about a NaN the caller never gave (finite bounds whose width overflows)"
                        } else {
                            "estimate: an error about a NaN / inf the caller never gave"
                        };
                        t.violation(class, || {
                            ex(&format!(
                                "{m} [regularization {:?}, global search {:?}]",
                                opts.regularization, opts.global_search
                            ))
                        });
                    }
                }
            }
        }
    }
    let secs = start.elapsed().as_secs_f64();
    if secs > 30.0 {
        t.violation("an estimation takes more than 30 s (hang?)", || {
            ex(&format!("{secs:.1} s"))
        });
    }
    secs
}
