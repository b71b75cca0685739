//! Choosing the Tikhonov weight: discrepancy principle and L-curve (see docs/identifiability.md).
//!
//! [`estimate`] minimizes `J(theta) + gamma R(theta)`, with the misfit `J` of docs/model.md §5 and, on
//! every field block (`area0`, `beta0`), the Tikhonov term
//!
//! ```text
//! gamma R(theta) = gamma/2 sum_blocks || D (theta_b - prior_b) / s_b ||^2,
//! ```
//!
//! `D` the first difference along z ([`Regularization::Smooth`]) or the identity
//! ([`Regularization::Identity`]), `prior` the start of the estimation and `s_b` the mean
//! magnitude of the prior on the block. [`choose_gamma`] runs one estimation per trial `gamma`
//! and picks the weight by one of two rules:
//!
//! - **discrepancy principle** (Morozov): the largest `gamma` whose fit reaches the noise level,
//!   `2 J(theta_gamma) <= tau * sum_k w_k^2 sigma_k^2` over the measured data (`tau` slightly
//!   above 1). `gamma` is searched downwards on a geometric grid from `gamma_max`; once a grid
//!   point passes, the bracket (passing, failing) is bisected in `log gamma`.
//! - **L-curve** (Hansen): the estimation at every grid point, the curve
//!   `(log J(theta_gamma), log R(theta_gamma))`, and its corner, the grid point of largest
//!   curvature.
//!
//! Both return the whole path (gamma, J, R, a summary of each estimation), so that the L-curve
//! data come out of a discrepancy search too, and the estimation at the chosen weight.
//!
//! `J` is the misfit alone (computed by a forward run at the estimate, [`crate::adjoint::misfit`]);
//! `EstimateResult::fun` is `J + gamma R`. `R` is recomputed here with the formula above, the
//! prior being the start `x0` of the search (by default the values in `base`).
//!
//! **Warm starts.** [`GridOptions::warm_start`] starts each estimation from the previous
//! solution instead of `x0`. `estimate` takes its prior from its start, so a warm-started run
//! regularizes towards the previous solution, not towards `x0`: the weight then no longer means
//! the same thing from one run to the next (for a decreasing sequence of `gamma` this is
//! iterated Tikhonov, which drifts towards the unregularized fit). The option is therefore off
//! by default; it becomes exact once `estimate` accepts a prior separate from its start.

use super::estimate::{estimate, Bounds, EstimateOptions, EstimateResult, Regularization};
use crate::error::{Result, Tg1dError};
use crate::identify::Noise;
use crate::model::Problem;
use crate::observe::Observations;
use crate::params::{Param, ParamSet};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The trial weights: a geometric grid from `gamma_max` down to `gamma_min`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridOptions {
    /// largest weight tried first (None: `1e3 * E`, `E = sum w^2 sigma^2` the noise level: the
    /// natural scale of gamma, since `J ~ E/2` at the solution and `R` is of the order of the
    /// squared relative variations of the fields)
    pub gamma_max: Option<f64>,
    /// smallest weight (None: `1e-3 * E`)
    pub gamma_min: Option<f64>,
    /// ratio of two successive grid points (> 1)
    pub factor: f64,
    /// start each estimation from the previous solution (see the module documentation: with the
    /// current `estimate`, this also moves the prior)
    pub warm_start: bool,
}

impl Default for GridOptions {
    fn default() -> Self {
        GridOptions {
            gamma_max: None,
            gamma_min: None,
            factor: 10.0,
            warm_start: false,
        }
    }
}

/// How to choose the weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Method {
    /// the largest gamma with `2 J <= tau E`, found on the grid then bisected in log gamma
    Discrepancy {
        /// safety factor (about 1 to 1.1)
        tau: f64,
        /// the grid searched downwards
        grid: GridOptions,
        /// at most this many bisections of the bracket
        max_bisections: usize,
        /// stop bisecting when `gamma_fail / gamma_pass < 1 + rtol`
        rtol: f64,
    },
    /// the corner (largest curvature) of `(log J, log R)` over the whole grid
    LCurve {
        /// the grid (every point is estimated)
        grid: GridOptions,
    },
}

impl Method {
    /// The discrepancy principle with `tau = 1.05`, the default grid (factor 10), at most 6
    /// bisections, `rtol = 0.1`.
    pub fn discrepancy() -> Method {
        Method::Discrepancy {
            tau: 1.05,
            grid: GridOptions::default(),
            max_bisections: 6,
            rtol: 0.1,
        }
    }

    /// The L-curve on the default grid, with the factor given.
    pub fn l_curve(factor: f64) -> Method {
        Method::LCurve {
            grid: GridOptions {
                factor,
                ..GridOptions::default()
            },
        }
    }

    fn grid(&self) -> &GridOptions {
        match self {
            Method::Discrepancy { grid, .. } | Method::LCurve { grid } => grid,
        }
    }
}

/// What is kept of each estimation along the path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// iterations of the projected L-BFGS
    pub nit: u64,
    /// forward evaluations
    pub nfev: u64,
    /// gradient evaluations
    pub njev: u64,
    /// converged?
    pub success: bool,
    /// why it stopped
    pub message: String,
    /// `J + gamma R` at the estimate (`EstimateResult::fun`)
    pub fun: f64,
    /// wall-clock seconds
    pub seconds: f64,
}

/// One trial weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PathPoint {
    /// the weight
    pub gamma: f64,
    /// misfit alone at the estimate, `1/2 sum w^2 (d - m)^2`
    pub j: f64,
    /// relative misfit at the estimate
    pub j_rel: f64,
    /// regularization norm at the estimate, `1/2 sum_blocks ||D (theta_b - prior_b)/s_b||^2`
    /// (without gamma)
    pub r: f64,
    /// does the fit reach the noise level, `2 J <= tau E`? (`tau = 1` for the L-curve)
    pub passes: bool,
    /// curvature of the L-curve at this point (NaN at the ends or when not computed)
    pub curvature: f64,
    /// the estimate
    pub x: Vec<f64>,
    /// the estimation
    pub summary: RunSummary,
}

/// The chosen weight, the path that led to it, and the estimation there.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GammaChoice {
    /// the chosen weight
    pub gamma: f64,
    /// `E = sum_k w_k^2 sigma_k^2` over the measured data (the expected `2 J` at the truth)
    pub noise_level: f64,
    /// `tau E`, the discrepancy target for `2 J` (`E` for the L-curve)
    pub target: f64,
    /// did the rule find its weight? Discrepancy: a grid point passed and, unless the very first
    /// one did, a failing one bracketed it. L-curve: at least 3 grid points and a positive
    /// curvature somewhere.
    pub found: bool,
    /// what happened, in words
    pub message: String,
    /// every estimation, in the order run (descending gamma on the grid, then the bisections)
    pub path: Vec<PathPoint>,
    /// index in `path` of the chosen weight
    pub chosen: usize,
    /// the estimation at the chosen weight
    pub result: EstimateResult,
    /// wall-clock seconds of the whole search
    pub seconds: f64,
}

/// `E = sum_k w_k^2 sigma_k^2` over the measured (finite) data: the expected value of `2 J` at
/// the true parameters when the data carry independent noise of standard deviations `noise`.
pub fn noise_level(obs: &Observations, noise: &Noise) -> f64 {
    let mut e = 0.0;
    for k in 0..obs.area.len() {
        if obs.area[k].is_finite() {
            e += obs.weight_area[k].powi(2) * noise.area.powi(2);
        }
        if obs.flux[k].is_finite() {
            e += obs.weight_flux[k].powi(2) * noise.flux.powi(2);
        }
    }
    if let Some(p) = &obs.pressure {
        for (v, w) in p.iter().zip(&obs.weight_pressure) {
            if v.is_finite() {
                e += w.powi(2) * noise.pressure.powi(2);
            }
        }
    }
    e
}

/// The field blocks of `theta` with their prior and scale, as [`estimate`] builds them.
#[derive(Clone, Debug)]
pub struct Penalty {
    /// (offset, prior, 1/s^2) per field block
    blocks: Vec<(usize, Vec<f64>, f64)>,
    smooth: bool,
}

impl Penalty {
    /// The penalty of `estimate` for parameters `params` of `base`, prior `x0`, first differences
    /// (`smooth`) or identity.
    pub fn new(base: &Problem, params: &[Param], x0: &[f64], smooth: bool) -> Result<Penalty> {
        let set = ParamSet::new(base, params)?;
        if x0.len() != set.len() {
            return Err(Tg1dError::input(
                "x0",
                format!("has {} values, expected {}", x0.len(), set.len()),
            ));
        }
        let mut blocks = Vec::new();
        for (k, p) in set.params.iter().enumerate() {
            if p.is_field() {
                let (off, len) = set.range(k);
                let prior = x0[off..off + len].to_vec();
                let s = prior.iter().map(|v| v.abs()).sum::<f64>() / len as f64;
                blocks.push((off, prior, 1.0 / (s * s).max(f64::MIN_POSITIVE)));
            }
        }
        Ok(Penalty { blocks, smooth })
    }

    /// Are there field blocks at all?
    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// `R(theta) = 1/2 sum_blocks ||D (theta_b - prior_b)/s_b||^2` (without gamma).
    pub fn value(&self, theta: &[f64]) -> f64 {
        let mut r = 0.0;
        for (off, prior, is2) in &self.blocks {
            let d: Vec<f64> = prior
                .iter()
                .enumerate()
                .map(|(i, p)| theta[off + i] - p)
                .collect();
            let s: f64 = if self.smooth {
                d.windows(2).map(|w| (w[1] - w[0]) * (w[1] - w[0])).sum()
            } else {
                d.iter().map(|v| v * v).sum()
            };
            r += 0.5 * is2 * s;
        }
        r
    }
}

/// Signed curvature of the planar curve `(x(t), y(t))` at the interior points, by second-order
/// finite differences on a possibly non-uniform `t`; NaN at the two ends. Positive for a turn
/// counter-clockwise as `t` increases (the L-curve corner, with `t = log gamma`, `x = log J`,
/// `y = log R`).
pub fn curvature(t: &[f64], x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = t.len();
    let mut k = vec![f64::NAN; n];
    for i in 1..n.saturating_sub(1) {
        let (h1, h2) = (t[i] - t[i - 1], t[i + 1] - t[i]);
        let d1 = |f: &[f64]| -> f64 {
            (-h2 / (h1 * (h1 + h2))) * f[i - 1]
                + ((h2 - h1) / (h1 * h2)) * f[i]
                + (h1 / (h2 * (h1 + h2))) * f[i + 1]
        };
        let d2 = |f: &[f64]| -> f64 {
            2.0 * (f[i - 1] / (h1 * (h1 + h2)) - f[i] / (h1 * h2) + f[i + 1] / (h2 * (h1 + h2)))
        };
        let (xp, yp, xpp, ypp) = (d1(x), d1(y), d2(x), d2(y));
        let den = (xp * xp + yp * yp).powf(1.5);
        k[i] = if den > 0.0 {
            (xp * ypp - yp * xpp) / den
        } else {
            f64::NAN
        };
    }
    k
}

/// The bisection part of the discrepancy principle, on any `pass(gamma)`: `gamma_pass < gamma_fail`,
/// `pass(gamma_pass)`, not `pass(gamma_fail)`; bisects in log gamma at most `max_bisections`
/// times or until `gamma_fail / gamma_pass < 1 + rtol`, returns the final bracket.
pub fn bisect_log<F: FnMut(f64) -> Result<bool>>(
    mut gamma_pass: f64,
    mut gamma_fail: f64,
    max_bisections: usize,
    rtol: f64,
    mut pass: F,
) -> Result<(f64, f64)> {
    for _ in 0..max_bisections {
        if gamma_fail / gamma_pass < 1.0 + rtol {
            break;
        }
        let g = (gamma_pass * gamma_fail).sqrt();
        if pass(g)? {
            gamma_pass = g;
        } else {
            gamma_fail = g;
        }
    }
    Ok((gamma_pass, gamma_fail))
}

fn summary(r: &EstimateResult, seconds: f64) -> RunSummary {
    RunSummary {
        nit: r.nit,
        nfev: r.nfev,
        njev: r.njev,
        success: r.success,
        message: r.message.clone(),
        fun: r.fun,
        seconds,
    }
}

/// Choose the Tikhonov weight of the field blocks by the discrepancy principle or the L-curve
/// (module documentation), running [`estimate`] for each trial weight with `opts` (whose
/// `regularization` gives the kind: `Smooth`/`Auto` first differences, `Identity` the identity;
/// its weight is ignored). The prior and the start are the values in `base` of the parameters
/// named in `bounds`; at least one of them must be a field (`area0`, `beta0`).
pub fn choose_gamma(
    base: &Problem,
    obs: &Observations,
    bounds: &[Bounds],
    noise: &Noise,
    opts: &EstimateOptions,
    method: &Method,
) -> Result<GammaChoice> {
    let t_all = Instant::now();
    let params: Vec<Param> = bounds.iter().map(|b| b.param).collect();
    let set = ParamSet::new(base, &params)?;
    let x0 = set.get(base)?;
    let smooth = match opts.regularization {
        Regularization::Identity(_) => false,
        Regularization::Smooth(_) | Regularization::Auto => true,
        Regularization::None => {
            return Err(Tg1dError::input(
                "regularization",
                "choose_gamma weighs a Tikhonov term: give Regularization::Smooth(_) or Identity(_) (the weight is ignored)",
            ))
        }
    };
    let pen = Penalty::new(base, &params, &x0, smooth)?;
    if pen.is_empty() {
        return Err(Tg1dError::input(
            "parameters",
            "choose_gamma weighs the regularization of field parameters: name area0 or beta0 among the bounds",
        ));
    }
    let e = noise_level(obs, noise);
    if !(e > 0.0) || !e.is_finite() {
        return Err(Tg1dError::input(
            "noise",
            format!("the noise level sum w^2 sigma^2 over the data is {e:e}: give positive standard deviations of the measured quantities"),
        ));
    }
    let grid = method.grid();
    let gmax = grid.gamma_max.unwrap_or(1e3 * e);
    let gmin = grid.gamma_min.unwrap_or(1e-3 * e);
    if !(gmax > 0.0 && gmin > 0.0 && gmax >= gmin && gmax.is_finite()) {
        return Err(Tg1dError::input(
            "grid",
            format!("need 0 < gamma_min <= gamma_max < inf (got {gmin:e}, {gmax:e})"),
        ));
    }
    if !(grid.factor > 1.0) || !grid.factor.is_finite() {
        return Err(Tg1dError::input(
            "grid factor",
            format!("must be a finite number > 1 (got {})", grid.factor),
        ));
    }
    let tau = match method {
        Method::Discrepancy { tau, rtol, .. } => {
            if !(*tau > 0.0) || !tau.is_finite() || !(*rtol > 0.0) {
                return Err(Tg1dError::input(
                    "discrepancy",
                    format!("need tau > 0 and rtol > 0 (got {tau}, {rtol})"),
                ));
            }
            *tau
        }
        Method::LCurve { .. } => 1.0,
    };
    let target = tau * e;
    let mut grid_pts = vec![gmax];
    while *grid_pts.last().unwrap_or(&gmin) / grid.factor >= gmin * (1.0 - 1e-12) {
        let g = grid_pts[grid_pts.len() - 1] / grid.factor;
        grid_pts.push(g);
    }

    // one estimation per weight
    let mut path: Vec<PathPoint> = Vec::new();
    let mut results: Vec<EstimateResult> = Vec::new();
    let warm = grid.warm_start;
    let run = |gamma: f64,
               path: &mut Vec<PathPoint>,
               results: &mut Vec<EstimateResult>|
     -> Result<bool> {
        let reg = if smooth {
            Regularization::Smooth(gamma)
        } else {
            Regularization::Identity(gamma)
        };
        let o = EstimateOptions {
            regularization: reg,
            ..opts.clone()
        };
        let start = if warm {
            // the nearest weight already run
            path.iter()
                .enumerate()
                .min_by(|a, b| {
                    (a.1.gamma.ln() - gamma.ln())
                        .abs()
                        .total_cmp(&(b.1.gamma.ln() - gamma.ln()).abs())
                })
                .map(|(i, _)| results[i].x.clone())
        } else {
            None
        };
        let t0 = Instant::now();
        let r = estimate(
            base,
            obs,
            bounds,
            start.or_else(|| Some(x0.clone())),
            &o,
            None,
        )?;
        let secs = t0.elapsed().as_secs_f64();
        // J alone at the estimate
        let m = crate::adjoint::misfit(&r.problem, obs)?;
        let rv = pen.value(&r.x);
        let passes = 2.0 * m.j <= target;
        path.push(PathPoint {
            gamma,
            j: m.j,
            j_rel: m.j_rel,
            r: rv,
            passes,
            curvature: f64::NAN,
            x: r.x.clone(),
            summary: summary(&r, secs),
        });
        results.push(r);
        Ok(passes)
    };

    let (chosen, found, message) = match method {
        Method::Discrepancy {
            max_bisections,
            rtol,
            ..
        } => {
            let mut first_pass = None;
            for (k, &g) in grid_pts.iter().enumerate() {
                if run(g, &mut path, &mut results)? {
                    first_pass = Some(k);
                    break;
                }
            }
            match first_pass {
                None => {
                    let i = path.len() - 1;
                    (
                        i,
                        false,
                        format!(
                            "no weight down to gamma_min = {gmin:e} reaches the noise level (2 J = {:e} > tau E = {target:e}): \
                             the model cannot fit the data to the noise (model error, or the noise is underestimated); \
                             the smallest weight is returned",
                            2.0 * path[i].j
                        ),
                    )
                }
                Some(0) => (
                    0,
                    false,
                    format!(
                        "the largest weight gamma_max = {gmax:e} already reaches the noise level (2 J = {:e} <= tau E = {target:e}): \
                         the data do not ask for anything beyond the prior's smoothness; give a larger gamma_max to bracket it",
                        2.0 * path[0].j
                    ),
                ),
                Some(k) => {
                    let (gp, gf) = (grid_pts[k], grid_pts[k - 1]);
                    let (gp, gf) = bisect_log(gp, gf, *max_bisections, *rtol, |g| run(g, &mut path, &mut results))?;
                    let i = path
                        .iter()
                        .position(|p| p.gamma == gp)
                        .ok_or_else(|| Tg1dError::Estimation("internal: bisection lost its point".into()))?;
                    (
                        i,
                        true,
                        format!(
                            "discrepancy principle: gamma = {gp:e} (2 J = {:e} <= tau E = {target:e}; gamma = {gf:e} fails), \
                             {} estimations",
                            2.0 * path[i].j,
                            path.len()
                        ),
                    )
                }
            }
        }
        Method::LCurve { .. } => {
            for &g in &grid_pts {
                run(g, &mut path, &mut results)?;
            }
            // ascending gamma for the curvature
            let mut idx: Vec<usize> = (0..path.len()).collect();
            idx.sort_by(|&a, &b| path[a].gamma.total_cmp(&path[b].gamma));
            let t: Vec<f64> = idx.iter().map(|&i| path[i].gamma.ln()).collect();
            let x: Vec<f64> = idx
                .iter()
                .map(|&i| path[i].j.max(f64::MIN_POSITIVE).ln())
                .collect();
            let y: Vec<f64> = idx
                .iter()
                .map(|&i| path[i].r.max(f64::MIN_POSITIVE).ln())
                .collect();
            let k = curvature(&t, &x, &y);
            for (c, &i) in idx.iter().enumerate() {
                path[i].curvature = k[c];
            }
            let best = (0..idx.len())
                .filter(|&c| k[c].is_finite())
                .max_by(|&a, &b| k[a].total_cmp(&k[b]));
            match best {
                Some(c) if k[c] > 0.0 => (
                    idx[c],
                    true,
                    format!(
                        "L-curve corner: gamma = {:e} (curvature {:.3}), {} estimations",
                        path[idx[c]].gamma,
                        k[c],
                        path.len()
                    ),
                ),
                _ => {
                    // no corner: the weight where 2J first reaches E from above, else the smallest
                    let i = idx
                        .iter()
                        .rev()
                        .copied()
                        .find(|&i| path[i].passes)
                        .unwrap_or(idx[0]);
                    (i, false, format!("the L-curve has no corner on this grid ({} points); gamma = {:e} returned", path.len(), path[i].gamma))
                }
            }
        }
    };
    let result = results.swap_remove(chosen);
    Ok(GammaChoice {
        gamma: path[chosen].gamma,
        noise_level: e,
        target,
        found,
        message,
        path,
        chosen,
        result,
        seconds: t_all.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Mesh;
    use crate::model::{Condition, Series, Vessel};

    #[test]
    fn curvature_of_a_circle_is_one_over_its_radius() {
        // counter-clockwise circle of radius 2 on a non-uniform parameter
        let t: Vec<f64> = (0..30)
            .map(|i| 0.1 * i as f64 + 0.01 * (i as f64).sin())
            .collect();
        let x: Vec<f64> = t.iter().map(|t| 2.0 * t.cos()).collect();
        let y: Vec<f64> = t.iter().map(|t| 2.0 * t.sin()).collect();
        let k = curvature(&t, &x, &y);
        assert!(k[0].is_nan() && k[29].is_nan());
        for v in &k[1..29] {
            assert!((v - 0.5).abs() < 5e-3, "{v}");
        }
        // clockwise: negative
        let yr: Vec<f64> = y.iter().map(|v| -v).collect();
        assert!(curvature(&t, &x, &yr)[5] < 0.0);
    }

    #[test]
    fn the_corner_of_a_synthetic_l_curve_is_found() {
        // rho(gamma) = 1 + gamma, eta(gamma) = 1 + 1/gamma: corner near gamma = 1
        let g: Vec<f64> = (0..41).map(|i| 10f64.powf(-4.0 + 0.2 * i as f64)).collect();
        let t: Vec<f64> = g.iter().map(|g| g.ln()).collect();
        let x: Vec<f64> = g.iter().map(|g| (1.0 + g).ln()).collect();
        let y: Vec<f64> = g.iter().map(|g| (1.0 + 1.0 / g).ln()).collect();
        let k = curvature(&t, &x, &y);
        let best = (1..40).max_by(|&a, &b| k[a].total_cmp(&k[b])).unwrap();
        assert!(
            (g[best].log10()).abs() <= 0.2 + 1e-12,
            "corner at gamma = {}",
            g[best]
        );
        assert!(k[best] > 0.0);
    }

    #[test]
    fn bisection_brackets_the_largest_passing_weight() {
        // 2J(gamma) = E (0.9 + gamma / 50): passes (tau = 1) for gamma <= 5
        let mut calls = 0;
        let (gp, gf) = bisect_log(1.0, 10.0, 20, 0.01, |g| {
            calls += 1;
            Ok(0.9 + g / 50.0 <= 1.0)
        })
        .unwrap();
        assert!(gp <= 5.0 && gf > 5.0 && gf / gp < 1.01, "{gp} {gf}");
        assert!(calls <= 9, "{calls} calls");
        // a bracket already tight: no call
        let (gp, gf) = bisect_log(1.0, 1.05, 5, 0.1, |_| panic!("no evaluation expected")).unwrap();
        assert_eq!((gp, gf), (1.0, 1.05));
    }

    fn tiny() -> (Problem, Observations) {
        let mesh = Mesh::uniform(0.0, 2.0, 16).unwrap();
        let z = mesh.z().to_vec();
        let a0: Vec<f64> = z
            .iter()
            .map(|&z| 0.8 * (1.0 - 0.2 * (-((z - 1.0) / 0.25).powi(2)).exp()))
            .collect();
        let b0 = vec![3e5; z.len()];
        let truth_v = Vessel::builder(mesh.clone(), a0)
            .beta0(b0.clone())
            .friction(0.75)
            .build()
            .unwrap();
        let dt = 2e-5;
        let n_steps = 400;
        let ts: Vec<f64> = (0..=n_steps).map(|k| k as f64 * dt).collect();
        let q: Vec<f64> = ts
            .iter()
            .map(|&t| {
                if t < 2e-3 {
                    20.0 * (std::f64::consts::PI * t / 2e-3).sin()
                } else {
                    0.0
                }
            })
            .collect();
        let inlet = Condition::Flux(Series::new("q", ts, q, false).unwrap());
        let truth = Problem::new(
            truth_v,
            inlet.clone(),
            Condition::NonReflecting,
            dt,
            n_steps,
            None,
        )
        .unwrap();
        let tr = crate::forward::simulate(&truth, 40).unwrap();
        let n = tr.n_nodes;
        let secs: Vec<usize> = (0..n).step_by(2).collect();
        let mut area = Vec::new();
        let mut flux = Vec::new();
        for k in 0..tr.t.len() {
            for &i in &secs {
                area.push(tr.area[k * n + i]);
                flux.push(tr.flux[k * n + i]);
            }
        }
        area[3] = f64::NAN; // one measurement not taken
        let obs = Observations::new(
            secs.iter().map(|&i| z[i]).collect(),
            tr.t.clone(),
            area,
            flux,
            vec![1.0],
            vec![0.1],
        )
        .unwrap();
        let v = Vessel::builder(mesh, vec![0.8; n])
            .beta0(b0)
            .friction(0.75)
            .build()
            .unwrap();
        (
            Problem::new(v, inlet, Condition::NonReflecting, dt, n_steps, None).unwrap(),
            obs,
        )
    }

    #[test]
    fn noise_level_counts_measured_data_only() {
        let (_, obs) = tiny();
        let m = obs.nt() * obs.nz();
        let e = noise_level(
            &obs,
            &Noise {
                area: 2.0,
                flux: 3.0,
                pressure: 5.0,
                split: 0.0,
            },
        );
        let expect = (m - 1) as f64 * 4.0 + m as f64 * 0.01 * 9.0;
        assert!((e - expect).abs() < 1e-12 * expect, "{e} vs {expect}");
    }

    #[test]
    fn the_penalty_is_the_one_estimate_minimizes() {
        // fun = J + gamma R at the estimate, R computed here
        let (base, obs) = tiny();
        let n = base.vessel.mesh.n_nodes();
        let bounds = [Bounds {
            param: Param::Area0,
            lo: vec![0.3],
            hi: vec![1.2],
        }];
        for (reg, smooth) in [
            (Regularization::Smooth(0.3), true),
            (Regularization::Identity(0.3), false),
        ] {
            let opts = EstimateOptions {
                regularization: reg,
                max_iter: 5,
                ..Default::default()
            };
            let r = estimate(&base, &obs, &bounds, None, &opts, None).unwrap();
            let pen = Penalty::new(&base, &[Param::Area0], &vec![0.8; n], smooth).unwrap();
            let j = crate::adjoint::misfit(&r.problem, &obs).unwrap().j;
            let lhs = r.fun;
            let rhs = j + 0.3 * pen.value(&r.x);
            assert!((lhs - rhs).abs() <= 1e-10 * lhs.abs(), "{lhs} vs {rhs}");
            assert!(pen.value(&r.x) > 0.0);
        }
    }

    #[test]
    fn discrepancy_principle_on_a_tiny_problem() {
        // noise-free data, a pretend noise level: the chosen weight's 2J is below the target and
        // the next larger weight tried is above it
        let (base, obs) = tiny();
        let bounds = [Bounds {
            param: Param::Area0,
            lo: vec![0.3],
            hi: vec![1.2],
        }];
        let opts = EstimateOptions {
            regularization: Regularization::Smooth(1.0),
            max_iter: 60,
            ..Default::default()
        };
        let noise = Noise {
            area: 2e-3,
            flux: 2e-2,
            pressure: 0.0,
            split: 0.0,
        };
        let m = Method::Discrepancy {
            tau: 1.0,
            grid: GridOptions {
                gamma_max: Some(1e2),
                gamma_min: Some(1e-4),
                factor: 100.0,
                warm_start: false,
            },
            max_bisections: 3,
            rtol: 0.5,
        };
        let c = choose_gamma(&base, &obs, &bounds, &noise, &opts, &m).unwrap();
        assert!(c.found, "{}", c.message);
        let p = &c.path[c.chosen];
        assert!(2.0 * p.j <= c.target && p.passes);
        assert_eq!(c.result.x, p.x);
        let above = c
            .path
            .iter()
            .filter(|q| q.gamma > c.gamma)
            .min_by(|a, b| a.gamma.total_cmp(&b.gamma))
            .unwrap();
        assert!(!above.passes && 2.0 * above.j > c.target);
        // J grows with gamma along the path, R shrinks
        let mut pts = c.path.clone();
        pts.sort_by(|a, b| a.gamma.total_cmp(&b.gamma));
        for w in pts.windows(2) {
            assert!(
                w[1].j >= w[0].j * (1.0 - 1e-6) && w[1].r <= w[0].r * (1.0 + 1e-6),
                "{w:?}"
            );
        }
        // an error without a field parameter or without a Tikhonov kind
        let b = [Bounds {
            param: Param::Friction,
            lo: vec![0.0],
            hi: vec![10.0],
        }];
        assert!(choose_gamma(&base, &obs, &b, &noise, &opts, &m).is_err());
        let o = EstimateOptions {
            regularization: Regularization::None,
            ..opts
        };
        assert!(choose_gamma(&base, &obs, &bounds, &noise, &o, &m).is_err());
    }
}
