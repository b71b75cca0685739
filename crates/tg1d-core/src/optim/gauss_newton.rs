//! The damped Gauss–Newton (Levenberg–Marquardt) estimator of networks
//! (`EstimateOptions::method = Method::GaussNewton`; docs/model.md §6, "Gauss–Newton").
//!
//! The misfit is a sum of squares, `J = 1/2 |r|^2` with one residual `r_k = w_k (m_k - d_k)` per
//! measured datum (waveform samples, then clinical values, in the order of
//! [`crate::identify`]'s rows). Each iteration takes the Jacobian `S = dr/dy` from one
//! tangent-linear run per parameter component (the columns identifiability computes) and solves
//! `(S_F^T S_F + mu I) s_F = -S_F^T r` over the free components `F` (those not held at a bound
//! by a gradient pointing outwards), in the scaled variables `y` of the L-BFGS estimator (each
//! bound range mapped onto [0, 1], linearly or in the logarithm). The trial point is projected
//! onto the bounds; it is accepted when the actual decrease is at least `1e-4` of the decrease
//! the linear model predicts for the projected step, and `mu` follows Nielsen's rule (divided by
//! up to 3 after a good step, doubled and doubled again after each rejection). A trial whose run
//! fails (an unstable point: CFL, a negative area, a junction) is a rejection, not an error.
//!
//! Cost: one tangent run along every component per iteration (one forward run, a tangent per
//! component, [`crate::adjoint::tangent_network_many`]), one
//! forward run per trial, and one adjoint sweep of the accepted trial's run (its gradient, for
//! the stopping tests; the Jacobian there is made only when another iteration follows). Against L-BFGS it pays where the problem is a least-squares problem
//! with small residuals and a wide spread of curvatures (the noise-free twins of many
//! parameters), where its steps follow the determined directions at once.

use super::estimate::{clamped, Callback, EstimateOptions, IterInfo, Scaling};
use super::network::{active_bounds, layout, NetBounds, NetEstimateResult, Periodic};
use super::projected_lbfgs::Termination;
use crate::adjoint::periodic::{gradient_network_periodic_from, tangent_network_periodic_many};
use crate::adjoint::GradientRun;
use crate::error::{Result, Tg1dError};
use crate::identify::{column, data_of, net_tangents, rows_of};
use crate::network::NetProblem;
use crate::observe::{Misfit, Observations};
use crate::params::NetParamSet;
use nalgebra::{DMatrix, DVector};

/// The smallest ratio of actual to predicted decrease a step must reach.
const ACCEPT: f64 = 1e-4;

/// Residuals and Jacobian (in `y`) at one point.
struct Linearization {
    /// `r_k = w_k (m_k - d_k)` (0 for a datum not measured)
    r: Vec<f64>,
    /// `S[k][j] = dr_k/dy_j`, by columns
    cols: Vec<Vec<f64>>,
    /// the misfit of the run
    misfit: Misfit,
}

/// The residual vector and its Jacobian with respect to `y` of the run of `p` (one tangent run
/// per component; with `per`, through the periodic state: `p` is then the cycle from it, and
/// each column a tangent fixed point, `adjoint::periodic::tangent_network_periodic_many`).
fn linearize(
    p: &NetProblem,
    obs: &[(usize, &Observations)],
    set: &NetParamSet,
    dtheta_dy: &[f64],
    per: Option<&mut Periodic>,
) -> Result<Linearization> {
    let sets: Vec<&Observations> = obs.iter().map(|(_, o)| *o).collect();
    let unit = crate::identify::Noise {
        area: 1.0,
        flux: 1.0,
        pressure: 1.0,
        split: 1.0,
    };
    let (mut w, _) = rows_of(&sets, &unit);
    let mut d = data_of(&sets);
    let mut cols = Vec::with_capacity(set.len());
    let mut r = Vec::new();
    let mut misfit = None;
    let tangents = match per {
        None => net_tangents(p, obs, set)?,
        Some(per) => {
            let ds = (0..set.len())
                .map(|j| set.pushforward(p, j))
                .collect::<Result<Vec<_>>>()?;
            let pt = tangent_network_periodic_many(p, obs, &ds, &per.adjoint)?;
            per.sweeps += pt.sweeps.iter().sum::<usize>() as u64;
            pt.runs
        }
    };
    for (j, t) in tangents.into_iter().enumerate() {
        if j == 0 {
            for row in &t.clinical {
                w.push(row.weight);
                d.push(row.datum);
            }
            let m = model_values(&t);
            r = (0..w.len())
                .map(|k| {
                    if w[k] == 0.0 || !d[k].is_finite() {
                        0.0
                    } else {
                        w[k] * (m[k] - d[k])
                    }
                })
                .collect();
            misfit = Some(t.misfit);
        }
        let c = column(&t);
        cols.push(
            c.iter()
                .zip(&w)
                .map(|(ck, wk)| wk * ck * dtheta_dy[j])
                .collect(),
        );
    }
    Ok(Linearization {
        r,
        cols,
        misfit: misfit.ok_or_else(|| Tg1dError::input("parameters", "none to estimate"))?,
    })
}

/// The model values of a tangent run in the order of its columns.
fn model_values(t: &crate::adjoint::TangentRun) -> Vec<f64> {
    let mut m = Vec::with_capacity(
        t.area.len() + t.flux.len() + t.pressure.len() + t.clinical_values.len(),
    );
    m.extend_from_slice(&t.area);
    m.extend_from_slice(&t.flux);
    m.extend_from_slice(&t.pressure);
    m.extend_from_slice(&t.clinical_values);
    m
}

/// `g = S^T r` and `H = S^T S`.
fn normal_equations(l: &Linearization) -> (DVector<f64>, DMatrix<f64>) {
    let p = l.cols.len();
    let g = DVector::from_fn(p, |j, _| dot(&l.cols[j], &l.r));
    let mut h = DMatrix::zeros(p, p);
    for a in 0..p {
        for b in a..p {
            let x = dot(&l.cols[a], &l.cols[b]);
            h[(a, b)] = x;
            h[(b, a)] = x;
        }
    }
    (g, h)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The components free to move: not at a bound with the gradient pushing out of the box.
fn free_set(y: &[f64], g: &DVector<f64>, ylo: &[f64], yhi: &[f64]) -> Vec<usize> {
    (0..y.len())
        .filter(|&i| !((y[i] <= ylo[i] && g[i] > 0.0) || (y[i] >= yhi[i] && g[i] < 0.0)))
        .collect()
}

/// The step over the free set `f`: `(H_FF + mu I) s_F = -g_F`, zero elsewhere; None when the
/// damped matrix is not positive definite in floating point (the caller raises `mu`).
fn damped_step(h: &DMatrix<f64>, g: &DVector<f64>, f: &[usize], mu: f64) -> Option<Vec<f64>> {
    let n = f.len();
    let mut m = DMatrix::from_fn(n, n, |a, b| h[(f[a], f[b])]);
    for a in 0..n {
        m[(a, a)] += mu;
    }
    let rhs = DVector::from_fn(n, |a, _| -g[f[a]]);
    let sol = m.cholesky()?.solve(&rhs);
    let mut s = vec![0.0; g.len()];
    for (a, &i) in f.iter().enumerate() {
        s[i] = sol[a];
    }
    s.iter().all(|x| x.is_finite()).then_some(s)
}

/// The inf-norm of the projected gradient `g` at `y` (components at a bound whose gradient
/// points outwards count 0).
fn projected_norm(y: &[f64], g: &DVector<f64>, ylo: &[f64], yhi: &[f64]) -> f64 {
    (0..y.len())
        .map(|i| {
            let pg = (y[i] - g[i]).clamp(ylo[i], yhi[i]) - y[i];
            pg.abs()
        })
        .fold(0.0, f64::max)
}

/// Nielsen's update of the damping after a step with gain ratio `rho`.
fn damping_after_success(mu: f64, rho: f64) -> f64 {
    mu * f64::max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0).powi(3))
}

/// [`super::estimate_network`] by damped Gauss–Newton (see the module docs). The options used:
/// `max_iter`, `gtol`, `ftol` (as for L-BFGS, on `J / J_start` in the scaled variables),
/// `maxls` (trials per iteration), `log_scale`, `periodic` (every run from the periodic state of
/// its own parameters, the Jacobian and the gradient through it); `restart_every` must be 0.
pub(crate) fn estimate_network_gn(
    base: &NetProblem,
    obs: &[(usize, &Observations)],
    bounds: &[NetBounds],
    x0: Option<Vec<f64>>,
    opts: &EstimateOptions,
    mut callback: Option<Callback>,
) -> Result<NetEstimateResult> {
    if opts.restart_every != 0 {
        return Err(Tg1dError::input(
            "restart_every",
            "is for the L-BFGS method; with method gauss_newton, which keeps no memory between iterations, restart between calls (Problem.periodic at the estimate, then estimate again) -- or set restart_every = 0",
        ));
    }
    let mut per = Periodic::new(base, opts)?;
    let (set, lo, hi, x0) = layout(base, bounds, x0)?;
    let scaling = if opts.log_scale {
        Scaling::new_log(&lo, &hi, &x0)
    } else {
        Scaling::new(&lo, &hi, &x0)
    };
    let (ylo, yhi) = (scaling.y(&lo), scaling.y(&hi));
    let theta_of = |y: &[f64]| clamped(&scaling.theta(y), &lo, &hi);
    let p_count = set.len() as u64;
    let mut y = scaling.y(&x0);
    let mut theta = theta_of(&y);
    // the run's problem at theta: the parameters applied, and with `periodic` the cycle from
    // their periodic state
    let problem_at = |theta: &[f64], per: &mut Option<Periodic>| -> Result<NetProblem> {
        let p = set.apply(base, theta)?;
        match per {
            None => Ok(p),
            Some(per) => per.cycle_of(p),
        }
    };
    let mut p_now = problem_at(&theta, &mut per)?;
    // the linearization at the current point, made when an iteration needs it
    let first = linearize(&p_now, obs, &set, &scaling.dtheta_dy(&y), per.as_mut())?;
    let mut njev = p_count;
    let mut nfev = 0u64;
    let mut misfit = first.misfit;
    let j_start = misfit.j;
    let j_scale = if j_start.is_finite() && j_start > 0.0 {
        j_start
    } else {
        1.0
    };
    let (mut g, h0) = normal_equations(&first);
    let mut lin = Some((first, h0));
    let mut mu = {
        let h = &lin.as_ref().unwrap().1;
        1e-3 * (0..h.nrows()).map(|i| h[(i, i)]).fold(0.0, f64::max)
    };
    if !(mu > 0.0) {
        mu = 1e-3;
    }
    let mut nu = 2.0;
    let mut nit = 0;
    let mut history = vec![j_start];
    let mut trace = Vec::new();
    let beta1 = set.beta1_vessels(base.network.len());
    let termination = loop {
        let pg = projected_norm(&y, &g, &ylo, &yhi) / j_scale;
        if pg <= opts.gtol {
            break Termination::Gtol {
                pg_norm: pg,
                gtol: opts.gtol,
            };
        }
        if nit >= opts.max_iter {
            break Termination::MaxIter {
                max_iter: opts.max_iter,
            };
        }
        if lin.is_none() {
            let l = linearize(&p_now, obs, &set, &scaling.dtheta_dy(&y), per.as_mut())?;
            njev += p_count;
            let (gl, hl) = normal_equations(&l);
            g = gl;
            lin = Some((l, hl));
        }
        let h = &lin.as_ref().unwrap().1;
        let f = free_set(&y, &g, &ylo, &yhi);
        let j_now = misfit.j;
        let mut accepted = None;
        let mut trials = 0u64;
        let mut last_error = None;
        while trials < opts.maxls.max(1) as u64 {
            trials += 1;
            let Some(s) = damped_step(h, &g, &f, mu) else {
                mu *= nu;
                nu *= 2.0;
                continue;
            };
            let yt: Vec<f64> = (0..y.len())
                .map(|i| (y[i] + s[i]).clamp(ylo[i], yhi[i]))
                .collect();
            let st: Vec<f64> = (0..y.len()).map(|i| yt[i] - y[i]).collect();
            let hs = h * DVector::from_column_slice(&st);
            let pred = -(dot(g.as_slice(), &st) + 0.5 * dot(&st, hs.as_slice()));
            let tt = theta_of(&yt);
            nfev += 1;
            // the trial's run, kept for its gradient if it is accepted
            let run = problem_at(&tt, &mut per).and_then(|p| {
                let mut run = GradientRun::new_network(&p, obs, opts.memory_budget)?;
                run.beta1_wanted(&beta1)?;
                let m = run.forward()?;
                Ok((p, run, m))
            });
            match run {
                Ok((p, run, m))
                    if m.j.is_finite() && pred > 0.0 && (j_now - m.j) >= ACCEPT * pred =>
                {
                    mu = damping_after_success(mu, (j_now - m.j) / pred);
                    nu = 2.0;
                    accepted = Some((yt, tt, p, run, m, st));
                    break;
                }
                Ok(_) => {}
                Err(e) => last_error = Some(e.to_string()),
            }
            mu *= nu;
            nu *= 2.0;
        }
        nit += 1;
        let Some((yt, tt, p, mut run, m, st)) = accepted else {
            break Termination::LineSearchFailed { trials, last_error };
        };
        let reduction = (j_now - m.j) / j_now.max(m.j).max(j_start);
        // the gradient at the new point: one adjoint sweep of its run (the tests need it; the
        // Jacobian is made only if another iteration follows), through the periodic state with
        // `periodic`
        let gi = match per.as_mut() {
            None => run.backward_network()?,
            Some(pr) => {
                let pg = gradient_network_periodic_from(
                    &p,
                    obs,
                    opts.memory_budget,
                    Some(&beta1),
                    &pr.adjoint,
                    m,
                    &mut run,
                )?;
                pr.sweeps += pg.sweeps as u64;
                pg.grads
            }
        };
        njev += 1;
        let gt = set.pullback(&p, &gi)?;
        y = yt;
        theta = tt;
        misfit = m;
        lin = None;
        p_now = p;
        g = DVector::from_iterator(
            gt.len(),
            gt.iter().zip(scaling.dtheta_dy(&y)).map(|(a, b)| a * b),
        );
        history.push(misfit.j);
        let info = IterInfo {
            iteration: nit,
            fun: misfit.j,
            pg_norm: projected_norm(&y, &g, &ylo, &yhi) / j_scale,
            step: 1.0,
            step_norm: st.iter().fold(0.0, |m, x| f64::max(m, x.abs())),
            n_active: (0..y.len())
                .filter(|&i| y[i] <= ylo[i] || y[i] >= yhi[i])
                .count() as u64,
            ls_trials: trials,
            ls_evals: trials,
            x: theta.clone(),
            nfev,
        };
        let go_on = callback.as_mut().map(|cb| cb(&info)).unwrap_or(true);
        trace.push(info);
        if !go_on {
            break Termination::Stopped;
        }
        if reduction <= opts.ftol {
            break Termination::Ftol {
                reduction,
                ftol: opts.ftol,
            };
        }
    };
    // dJ/dtheta = (dJ/dy) / (dtheta/dy)
    let jac: Vec<f64> = g
        .iter()
        .zip(&scaling.dtheta_dy(&y))
        .map(|(gy, s)| gy / s)
        .collect();
    let active = active_bounds(&theta, &lo, &hi, &jac);
    Ok(NetEstimateResult {
        names: set.names(&base.network),
        sizes: set.sizes.clone(),
        problem: p_now,
        restarts: 0,
        periodic_cycles: per.as_ref().map_or(0, |p| p.cycles),
        periodic_sweeps: per.as_ref().map_or(0, |p| p.sweeps),
        x: theta,
        fun: misfit.j,
        jac,
        nit,
        nfev,
        njev,
        success: termination.is_converged(),
        status: termination.status(),
        message: termination.to_string(),
        termination,
        history,
        trace,
        misfit,
        active,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_damped_step_solves_the_damped_normal_equations_on_the_free_set() {
        let h = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]);
        let g = DVector::from_column_slice(&[1.0, -2.0, 0.5]);
        let s = damped_step(&h, &g, &[0, 2], 0.1).unwrap();
        assert_eq!(s[1], 0.0);
        // (H_FF + mu I) s_F = -g_F
        let r0 = (4.1) * s[0] + 0.5 * s[2] + 1.0;
        let r2 = 0.5 * s[0] + 2.1 * s[2] + 0.5;
        assert!(r0.abs() < 1e-14 && r2.abs() < 1e-14, "{r0} {r2}");
        // a matrix that is not positive definite gives None
        let bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(
            damped_step(&bad, &DVector::from_column_slice(&[1.0, 1.0]), &[0, 1], 0.0).is_none()
        );
    }

    #[test]
    fn a_component_at_a_bound_pushed_outwards_is_held() {
        let g = DVector::from_column_slice(&[1.0, -1.0, 1.0, -1.0]);
        let y = [0.0, 1.0, 0.5, 0.0];
        let (lo, hi) = ([0.0; 4], [1.0; 4]);
        // 0 at lo with g > 0 (descent pushes below), 1 at hi with g < 0: held
        assert_eq!(free_set(&y, &g, &lo, &hi), vec![2, 3]);
        assert_eq!(projected_norm(&y, &g, &lo, &hi), 1.0);
    }

    #[test]
    fn the_damping_falls_at_most_threefold_and_grows_after_a_poor_step() {
        assert_eq!(damping_after_success(3.0, 1.0), 1.0);
        assert!(damping_after_success(1.0, 0.5) == 1.0);
        assert!(damping_after_success(1.0, 1e-4) > 1.9);
    }
}
