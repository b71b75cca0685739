//! Estimation: named parameters with bounds, internal scaling, an optional coarse global scan
//! against cycle skipping, then the projected L-BFGS (an argmin `Solver`).

use super::projected_lbfgs::{is_converged, ProjectedLbfgs, ProjectedLbfgsState};
use crate::adjoint::{GradientRun, InputVector};
use crate::error::{Result, Tg1dError};
use crate::model::Problem;
use crate::observe::{Misfit, Observations};
use crate::params::{Param, ParamSet};
use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{CostFunction, Error as ArgminError, Executor, Gradient, State, KV};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// Global search before the local quasi-Newton iterations.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum GlobalSearch {
    /// a coarse scan when there are at most 2 parameter components with finite bounds
    Auto,
    /// local search from the start only
    Off,
    /// a coarse scan with this many points per component (at most 2 components)
    Scan(usize),
}

/// Tikhonov term for field parameters (SPEC §5): `gamma/2 || D (theta - prior) / s ||^2`, with
/// `s` the mean magnitude of the prior (so that gamma is dimensionless relative to J).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Regularization {
    /// none
    None,
    /// first differences along z (smoothness), weight chosen from J at the start:
    /// `gamma = 1e-2 * J(x0)`
    Auto,
    /// first differences with weight gamma
    Smooth(f64),
    /// identity (distance to the prior) with weight gamma
    Identity(f64),
}

/// Options of [`estimate`], named as in scipy's L-BFGS-B where they mean the same.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimateOptions {
    /// maximum number of iterations
    pub max_iter: u64,
    /// stop when the inf-norm of the projected gradient (in scaled variables) is below this
    pub gtol: f64,
    /// stop when the relative reduction of J is below this
    pub ftol: f64,
    /// L-BFGS memory
    pub maxcor: usize,
    /// maximum line-search trials per iteration
    pub maxls: usize,
    /// global search against cycle skipping
    pub global_search: GlobalSearch,
    /// regularization of field parameters
    pub regularization: Regularization,
    /// bytes of state history the adjoint may keep (None: full history when it fits in 2 GiB, binomial checkpointing inside 2 GiB otherwise)
    pub memory_budget: Option<usize>,
    /// the prior `theta_prior` of the Tikhonov term, over all of theta (only the field blocks are
    /// used); None: the start `x0` (so that a warm start with x0 set moves the prior too unless
    /// this is given)
    #[serde(default)]
    pub prior: Option<Vec<f64>>,
}

impl Default for EstimateOptions {
    fn default() -> Self {
        EstimateOptions {
            max_iter: 100,
            gtol: 1e-8,
            ftol: 1e-10,
            maxcor: 10,
            maxls: 20,
            global_search: GlobalSearch::Auto,
            regularization: Regularization::Auto,
            memory_budget: None,
            prior: None,
        }
    }
}

/// Bounds of one parameter block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    /// the parameter
    pub param: Param,
    /// lower bounds (one per component, or one for all)
    pub lo: Vec<f64>,
    /// upper bounds
    pub hi: Vec<f64>,
}

/// What the callback sees after each iteration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterInfo {
    /// iteration number (1-based)
    pub iteration: u64,
    /// the objective (misfit + regularization)
    pub fun: f64,
    /// inf-norm of the projected gradient (scaled variables)
    pub pg_norm: f64,
    /// the parameters
    pub x: Vec<f64>,
    /// evaluations so far
    pub nfev: u64,
}

/// The outcome of an estimation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimateResult {
    /// parameter names in the order of `x`
    pub names: Vec<String>,
    /// sizes of the blocks
    pub sizes: Vec<usize>,
    /// the estimate
    pub x: Vec<f64>,
    /// objective at the estimate
    pub fun: f64,
    /// gradient of the objective at the estimate (unscaled)
    pub jac: Vec<f64>,
    /// iterations of the local search
    pub nit: u64,
    /// forward evaluations (scan included)
    pub nfev: u64,
    /// gradient (backward) evaluations
    pub njev: u64,
    /// forward evaluations of the global scan
    pub n_scan: u64,
    /// the start of the local search (after the scan)
    pub x_start: Vec<f64>,
    /// converged (gtol or ftol)?
    pub success: bool,
    /// 0 converged, 1 iteration limit, 2 line search failed / other, 3 stopped
    pub status: i32,
    /// why it stopped
    pub message: String,
    /// objective after each iteration (the start first)
    pub history: Vec<f64>,
    /// misfit at the estimate
    pub misfit: Misfit,
    /// -1 at a lower bound, +1 at an upper bound, 0 free
    pub active: Vec<i8>,
    /// the problem carrying the estimate
    pub problem: Problem,
    /// evaluations that were asked for outside the bounds (0 unless the solver is broken)
    pub n_outside_bounds: u64,
}

/// Per-component affine scaling `theta = off + sc * y`.
#[derive(Clone, Debug)]
struct Scaling {
    off: Vec<f64>,
    sc: Vec<f64>,
}

impl Scaling {
    fn new(lo: &[f64], hi: &[f64], x0: &[f64]) -> Scaling {
        let mut off = Vec::with_capacity(lo.len());
        let mut sc = Vec::with_capacity(lo.len());
        for i in 0..lo.len() {
            if lo[i].is_finite()
                && hi[i].is_finite()
                && hi[i] > lo[i]
                && (hi[i] - lo[i]).is_finite()
            {
                off.push(lo[i]);
                sc.push(hi[i] - lo[i]);
            } else {
                off.push(x0[i]);
                sc.push(if x0[i] != 0.0 && x0[i].abs() < 1e300 {
                    x0[i].abs()
                } else {
                    1.0
                });
            }
        }
        Scaling { off, sc }
    }
    fn theta(&self, y: &[f64]) -> Vec<f64> {
        y.iter()
            .zip(self.off.iter().zip(&self.sc))
            .map(|(y, (o, s))| o + s * y)
            .collect()
    }
    fn y(&self, theta: &[f64]) -> Vec<f64> {
        theta
            .iter()
            .zip(self.off.iter().zip(&self.sc))
            .map(|(t, (o, s))| (t - o) / s)
            .collect()
    }
}

/// The Tikhonov term on the field blocks.
#[derive(Clone, Debug)]
struct Tikhonov {
    /// (offset, len, prior, 1/s^2, smooth?) per field block
    blocks: Vec<(usize, usize, Vec<f64>, f64, bool)>,
    gamma: f64,
}

impl Tikhonov {
    fn value_grad(&self, theta: &[f64], g: &mut [f64]) -> f64 {
        let mut r = 0.0;
        for (off, len, prior, is2, smooth) in &self.blocks {
            let d: Vec<f64> = (0..*len).map(|i| theta[off + i] - prior[i]).collect();
            if *smooth {
                for i in 0..len - 1 {
                    let e = d[i + 1] - d[i];
                    r += 0.5 * self.gamma * is2 * e * e;
                    g[off + i + 1] += self.gamma * is2 * e;
                    g[off + i] -= self.gamma * is2 * e;
                }
            } else {
                for i in 0..*len {
                    r += 0.5 * self.gamma * is2 * d[i] * d[i];
                    g[off + i] += self.gamma * is2 * d[i];
                }
            }
        }
        r
    }
}

/// The objective at a point without keeping its run (no history): what the global scan needs,
/// and nothing a thread could not share. The same value as `Objective::evaluate` (the same
/// forward sweep, the same regularization).
struct ValueOnly<'a> {
    base: &'a Problem,
    obs: &'a Observations,
    set: &'a ParamSet,
    tik: Option<&'a Tikhonov>,
    lo: &'a [f64],
    hi: &'a [f64],
}

impl ValueOnly<'_> {
    fn value(&self, theta: &[f64]) -> Result<f64> {
        let theta = clamped(theta, self.lo, self.hi);
        let p = self.set.apply(self.base, &theta)?;
        let m = crate::adjoint::misfit(&p, self.obs)?;
        Ok(m.j + regularization(self.tik, &theta))
    }
}

/// `theta` clamped to `[lo, hi]` (points are projected by the solver; this guards against
/// round-off at the bounds).
fn clamped(theta: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    theta
        .iter()
        .enumerate()
        .map(|(i, t)| t.clamp(lo[i], hi[i]))
        .collect()
}

/// The Tikhonov term at `theta` (0 without one).
fn regularization(tik: Option<&Tikhonov>, theta: &[f64]) -> f64 {
    let mut dummy = vec![0.0; theta.len()];
    tik.map_or(0.0, |t| t.value_grad(theta, &mut dummy))
}

/// The last evaluation: the scaled point, its problem, its forward run, its misfit.
type Cached = (Vec<f64>, Problem, GradientRun, Misfit);

/// The objective in scaled variables, caching the last forward run so that `gradient` at the
/// point just evaluated costs only the backward sweep.
struct Objective<'a> {
    base: &'a Problem,
    obs: &'a Observations,
    set: &'a ParamSet,
    scaling: &'a Scaling,
    tik: Option<Tikhonov>,
    budget: Option<usize>,
    cache: RefCell<Option<Cached>>,
    lo: &'a [f64],
    hi: &'a [f64],
    ylo: &'a [f64],
    yhi: &'a [f64],
    /// evaluations asked for outside the box (must stay 0: the solver projects every trial)
    outside: std::cell::Cell<u64>,
}

impl Objective<'_> {
    fn evaluate(&self, y: &[f64]) -> Result<f64> {
        let tol = 1e-12;
        if y.iter()
            .enumerate()
            .any(|(i, v)| !(*v >= self.ylo[i] - tol && *v <= self.yhi[i] + tol))
        {
            self.outside.set(self.outside.get() + 1);
        }
        let theta = clamped(&self.scaling.theta(y), self.lo, self.hi);
        let p = self.set.apply(self.base, &theta)?;
        // the last run's snapshot buffer becomes this thread's spare one, which the new run
        // takes (no fresh pages per evaluation)
        drop(self.cache.borrow_mut().take());
        let mut run = GradientRun::new(&p, self.obs, self.budget)?;
        let m = run.forward()?;
        let f = m.j + regularization(self.tik.as_ref(), &theta);
        *self.cache.borrow_mut() = Some((y.to_vec(), p, run, m));
        Ok(f)
    }

    fn grad(&self, y: &[f64]) -> Result<Vec<f64>> {
        let hit = matches!(&*self.cache.borrow(), Some((yc, ..)) if yc.as_slice() == y);
        if !hit {
            self.evaluate(y)?;
        }
        let mut c = self.cache.borrow_mut();
        let (_, p, run, _) = c
            .as_mut()
            .ok_or_else(|| Tg1dError::Estimation("internal: no cached run".into()))?;
        let g_in: InputVector = run.backward()?;
        let theta = self.set.get(p)?;
        let mut g = self.set.pullback(p, &g_in)?;
        if let Some(t) = &self.tik {
            t.value_grad(&theta, &mut g);
        }
        Ok(g.iter().zip(&self.scaling.sc).map(|(g, s)| g * s).collect())
    }
}

impl CostFunction for Objective<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, y: &Self::Param) -> std::result::Result<f64, ArgminError> {
        self.evaluate(y).map_err(ArgminError::new)
    }
}

impl Gradient for Objective<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, y: &Self::Param) -> std::result::Result<Vec<f64>, ArgminError> {
        self.grad(y).map_err(ArgminError::new)
    }
}

/// The user's per-iteration callback: return `false` to stop.
pub type Callback = Box<dyn FnMut(&IterInfo) -> bool + Send>;

struct Progress {
    scaling: Scaling,
    history: Arc<Mutex<Vec<f64>>>,
    callback: Option<Callback>,
    stop: Arc<AtomicBool>,
}

impl Observe<ProjectedLbfgsState> for Progress {
    fn observe_iter(
        &mut self,
        state: &ProjectedLbfgsState,
        _kv: &KV,
    ) -> std::result::Result<(), ArgminError> {
        let f = state.get_cost();
        if let Ok(mut h) = self.history.lock() {
            h.push(f);
        }
        if let Some(cb) = self.callback.as_mut() {
            let x = state
                .get_param()
                .map(|y| self.scaling.theta(y))
                .unwrap_or_default();
            let pg = state
                .get_gradient()
                .map(|g| g.iter().fold(0.0f64, |m, v| m.max(v.abs())))
                .unwrap_or(f64::NAN);
            let counts = state.get_func_counts();
            let nfev = counts.get("cost_count").copied().unwrap_or(0);
            let info = IterInfo {
                iteration: state.get_iter() + 1,
                fun: f,
                pg_norm: pg,
                x,
                nfev,
            };
            if !cb(&info) {
                self.stop.store(true, Ordering::SeqCst);
            }
        }
        Ok(())
    }
}

fn expand_bounds(b: &Bounds, n: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    let ex = |v: &[f64], what: &str| -> Result<Vec<f64>> {
        match v.len() {
            1 => Ok(vec![v[0]; n]),
            k if k == n => Ok(v.to_vec()),
            k => Err(Tg1dError::input(
                format!("bounds of {}", b.param.name()),
                format!("{what} has {k} values; give one value or {n}"),
            )),
        }
    };
    let lo = ex(&b.lo, "lower bound")?;
    let hi = ex(&b.hi, "upper bound")?;
    for i in 0..n {
        if lo[i].is_nan() || hi[i].is_nan() || lo[i] > hi[i] {
            return Err(Tg1dError::input(
                format!("bounds of {}", b.param.name()),
                format!(
                    "component {i}: lo = {} > hi = {} (or NaN) -- give lo <= hi",
                    lo[i], hi[i]
                ),
            ));
        }
    }
    Ok((lo, hi))
}

/// Estimate the parameters named in `bounds` from `obs`, starting from `x0` (None: the values in
/// `base`), by the projected L-BFGS; with [`GlobalSearch::Auto`] a coarse scan first picks the
/// basin when there are at most two parameter components.
pub fn estimate(
    base: &Problem,
    obs: &Observations,
    bounds: &[Bounds],
    x0: Option<Vec<f64>>,
    opts: &EstimateOptions,
    callback: Option<Callback>,
) -> Result<EstimateResult> {
    let params: Vec<Param> = bounds.iter().map(|b| b.param).collect();
    let set = ParamSet::new(base, &params)?;
    let mut lo = Vec::with_capacity(set.len());
    let mut hi = Vec::with_capacity(set.len());
    for (b, &n) in bounds.iter().zip(&set.sizes) {
        let (l, h) = expand_bounds(b, n)?;
        lo.extend(l);
        hi.extend(h);
    }
    let x0 = match x0 {
        Some(x) => x,
        None => set.get(base)?,
    };
    if x0.len() != set.len() {
        return Err(Tg1dError::input(
            "x0",
            format!("has {} values, expected {}", x0.len(), set.len()),
        ));
    }
    for k in 0..set.params.len() {
        let (off, len) = set.range(k);
        for i in off..off + len {
            if !x0[i].is_finite() {
                return Err(Tg1dError::input(
                    format!("start of {}", set.params[k].name()),
                    format!("component {} is {} -- give a finite start", i - off, x0[i]),
                ));
            }
            if !(x0[i] >= lo[i] && x0[i] <= hi[i]) {
                return Err(Tg1dError::input(
                    format!("start of {}", set.params[k].name()),
                    format!(
                        "component {} = {} lies outside its bounds [{}, {}] -- start inside the bounds or widen them",
                        i - off,
                        x0[i],
                        lo[i],
                        hi[i]
                    ),
                ));
            }
        }
    }
    let scaling = Scaling::new(&lo, &hi, &x0);
    let ylo = scaling.y(&lo);
    let yhi = scaling.y(&hi);
    let mut obj = Objective {
        base,
        obs,
        set: &set,
        scaling: &scaling,
        tik: None,
        budget: opts.memory_budget,
        cache: RefCell::new(None),
        lo: &lo,
        hi: &hi,
        ylo: &ylo,
        yhi: &yhi,
        outside: std::cell::Cell::new(0),
    };
    // Tikhonov on field blocks
    let has_field = set.params.iter().any(|p| p.is_field());
    if has_field && opts.regularization != Regularization::None {
        let j0 = obj.evaluate(&scaling.y(&x0))?;
        let (gamma, smooth) = match opts.regularization {
            Regularization::Auto => (1e-2 * j0.max(f64::MIN_POSITIVE), true),
            Regularization::Smooth(g) => (g, true),
            Regularization::Identity(g) => (g, false),
            Regularization::None => (0.0, true),
        };
        if !(gamma >= 0.0) || !gamma.is_finite() {
            return Err(Tg1dError::input(
                "regularization",
                format!("weight must be finite and >= 0 (got {gamma})"),
            ));
        }
        let prior_all = match &opts.prior {
            Some(pr) if pr.len() == set.len() => pr.clone(),
            Some(pr) => {
                return Err(Tg1dError::input(
                    "prior",
                    format!(
                        "has {} values; give one per component of theta ({})",
                        pr.len(),
                        set.len()
                    ),
                ))
            }
            None => x0.clone(),
        };
        if let Some(i) = prior_all.iter().position(|v| !v.is_finite()) {
            return Err(Tg1dError::input(
                "prior",
                format!("component {i} is {} -- give finite values", prior_all[i]),
            ));
        }
        let mut blocks = Vec::new();
        for (k, p) in set.params.iter().enumerate() {
            if p.is_field() {
                let (off, len) = set.range(k);
                let prior = prior_all[off..off + len].to_vec();
                let s = prior.iter().map(|v| v.abs()).sum::<f64>() / len as f64;
                blocks.push((
                    off,
                    len,
                    prior,
                    1.0 / (s * s).max(f64::MIN_POSITIVE),
                    smooth,
                ));
            }
        }
        obj.tik = Some(Tikhonov { blocks, gamma });
    }
    // global scan
    let n = set.len();
    let finite = lo.iter().chain(&hi).all(|v| v.is_finite());
    let points = match opts.global_search {
        GlobalSearch::Off => 0,
        GlobalSearch::Auto if n <= 2 && finite => {
            if n == 1 {
                16
            } else {
                8
            }
        }
        GlobalSearch::Auto => 0,
        GlobalSearch::Scan(k) => {
            if n > 2 || !finite {
                return Err(Tg1dError::input(
                    "global_search",
                    "a scan needs at most 2 parameter components with finite bounds -- turn the scan off (global_search = \"off\"; GlobalSearch::Off in Rust)",
                ));
            }
            k.max(2)
        }
    };
    let mut y_start = scaling.y(&x0);
    let mut n_scan = 0u64;
    if points > 0 {
        let grid = |i: usize| -> Vec<f64> {
            (0..points)
                .map(|k| {
                    let f = (k as f64 + 0.5) / points as f64;
                    let v = if lo[i] > 0.0 {
                        // in log space without forming hi/lo (it may overflow)
                        (lo[i].ln() + f * (hi[i].ln() - lo[i].ln())).exp()
                    } else {
                        lo[i] + f * (hi[i] - lo[i])
                    };
                    v.clamp(lo[i], hi[i])
                })
                .collect()
        };
        let axes: Vec<Vec<f64>> = (0..n).map(grid).collect();
        let total = axes.iter().map(|a| a.len()).product::<usize>();
        // the start, then the grid points; forward runs only (no history), on all cores; the
        // first of the lowest values wins, in this order (the same choice as one by one)
        let mut ys = vec![y_start.clone()];
        for idx in 0..total {
            let mut theta = Vec::with_capacity(n);
            let mut r = idx;
            for a in &axes {
                theta.push(a[r % a.len()]);
                r /= a.len();
            }
            ys.push(scaling.y(&theta));
        }
        let values: Vec<Result<f64>> = {
            use rayon::prelude::*;
            let v = ValueOnly {
                base: obj.base,
                obs: obj.obs,
                set: obj.set,
                tik: obj.tik.as_ref(),
                lo: obj.lo,
                hi: obj.hi,
            };
            let sc = obj.scaling;
            ys.par_iter().map(|y| v.value(&sc.theta(y))).collect()
        };
        n_scan += ys.len() as u64;
        let mut best = (f64::INFINITY, y_start.clone());
        for (y, v) in ys.into_iter().zip(values) {
            if let Ok(f) = v {
                if f < best.0 {
                    best = (f, y);
                }
            }
        }
        y_start = best.1;
    }
    // local search
    let stop = Arc::new(AtomicBool::new(false));
    let history = Arc::new(Mutex::new(Vec::new()));
    let solver = ProjectedLbfgs::new(ylo.clone(), yhi.clone())
        .and_then(|s| s.with_maxcor(opts.maxcor))
        .and_then(|s| s.with_gtol(opts.gtol))
        .and_then(|s| s.with_ftol(opts.ftol))
        .and_then(|s| s.with_maxls(opts.maxls))
        .map_err(|e| Tg1dError::Estimation(e.to_string()))?
        .with_stop_flag(stop.clone());
    let progress = Progress {
        scaling: scaling.clone(),
        history: history.clone(),
        callback,
        stop,
    };
    let y0 = y_start.clone();
    let f_start = obj.evaluate(&y_start).unwrap_or(f64::NAN);
    let res = Executor::new(obj, solver)
        .configure(|state| state.param(y0).max_iters(opts.max_iter))
        .add_observer(progress, ObserverMode::Always)
        .run()
        .map_err(|e| match e.downcast_ref::<Tg1dError>() {
            Some(t) => t.clone(),
            None => Tg1dError::Estimation(e.to_string()),
        })?;
    let state = &res.state;
    let counts = &res.problem.counts;
    let nfev = counts.get("cost_count").copied().unwrap_or(0) + n_scan;
    let njev = counts.get("gradient_count").copied().unwrap_or(0);
    let reason = state.get_termination_reason().cloned();
    let status_txt = state.get_termination_status().to_string();
    let (success, status) = match &reason {
        Some(r) if is_converged(r) => (true, 0),
        Some(argmin::core::TerminationReason::MaxItersReached) => (false, 1),
        Some(argmin::core::TerminationReason::SolverExit(s)) if s.starts_with("stopped") => {
            (false, 3)
        }
        _ => (false, 2),
    };
    // the solver's current point is its best (the line search only accepts decrease)
    let y_best = state
        .get_param()
        .cloned()
        .unwrap_or_else(|| y_start.clone());
    let f = state.get_cost();
    let gy = state
        .get_gradient()
        .cloned()
        .unwrap_or_else(|| vec![f64::NAN; n]);
    let obj = res
        .problem
        .problem
        .as_ref()
        .ok_or_else(|| Tg1dError::Estimation("internal: objective lost".into()))?;
    let theta = scaling.theta(&y_best);
    let theta: Vec<f64> = theta
        .iter()
        .enumerate()
        .map(|(i, t)| t.clamp(lo[i], hi[i]))
        .collect();
    let jac: Vec<f64> = gy.iter().zip(&scaling.sc).map(|(g, s)| g / s).collect();
    let problem = set.apply(base, &theta)?;
    let cached = match &*obj.cache.borrow() {
        Some((yc, _, _, m)) if yc == &y_best => Some(*m),
        _ => None,
    };
    let misfit = match cached {
        Some(m) => m,
        None => crate::adjoint::misfit(&problem, obs)?,
    };
    let active: Vec<i8> = (0..n)
        .map(|i| {
            if theta[i] <= lo[i] && jac[i] >= 0.0 {
                -1
            } else if theta[i] >= hi[i] && jac[i] <= 0.0 {
                1
            } else {
                0
            }
        })
        .collect();
    let mut hist = history.lock().map(|h| h.clone()).unwrap_or_default();
    hist.insert(0, f_start);
    Ok(EstimateResult {
        names: set.params.iter().map(|p| p.name().to_string()).collect(),
        sizes: set.sizes.clone(),
        x: theta,
        fun: f,
        jac,
        nit: state.get_iter(),
        nfev,
        njev,
        n_scan,
        x_start: scaling.theta(&y_start),
        success,
        status,
        message: status_txt,
        history: hist,
        misfit,
        active,
        problem,
        n_outside_bounds: obj.outside.get(),
    })
}
