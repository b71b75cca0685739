//! Estimation: named parameters with bounds, internal scaling, an optional coarse global scan
//! against cycle skipping, then the projected L-BFGS (an argmin `Solver`).

pub use super::projected_lbfgs::Termination;
use super::projected_lbfgs::{ProjectedLbfgs, ProjectedLbfgsState};
use crate::adjoint::{GradientRun, InputVector};
use crate::error::{Result, Tg1dError};
use crate::model::Problem;
use crate::observe::{Misfit, Observations};
use crate::params::{Param, ParamSet};
use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{CostFunction, Error as ArgminError, Executor, Gradient, State, KV};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

mod scan;
use scan::{global_scan, scan_points};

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

/// Tikhonov term for field parameters (docs/model.md §5): `gamma/2 || D (theta - prior) / s ||^2`, with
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
    /// stop when the inf-norm of the projected gradient of `J / J_start` with respect to the
    /// scaled parameters (each bound range mapped onto [0, 1]) is at most this: a test
    /// independent of the scale of the weights and of the parameters' units (see [`estimate`])
    pub gtol: f64,
    /// stop when `(J_k - J_{k+1}) / max(J_k, J_{k+1}, J_start)` is at most this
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
    /// networks only ([`crate::optim::estimate_network`]): every this many iterations, start
    /// every later run from the end state of the current iterate's run (a periodic restart:
    /// with runs of whole cycles, the start approaches the periodic state of the current
    /// parameters as the estimate settles), re-evaluate there and go on with the L-BFGS memory
    /// kept; 0: every run starts from the problem's initial state
    #[serde(default)]
    pub restart_every: usize,
    /// networks only: scale every parameter component with bounds `0 < lo < hi < inf` in its
    /// logarithm rather than linearly between its bounds (the solver's variable `y` in [0, 1]
    /// is then `ln(theta / lo) / ln(hi / lo)`; its stopping tests and steps are in those units)
    #[serde(default)]
    pub log_scale: bool,
    /// networks only: the local search's method (projected L-BFGS, or damped Gauss–Newton:
    /// [`crate::optim::gauss_newton`])
    #[serde(default)]
    pub method: Method,
    /// networks only: the problem is one cycle, and every run is that cycle from the
    /// periodic state of its own parameters (found by the Anderson-accelerated driver, each
    /// from the periodic state found last), its gradient (and Gauss–Newton's Jacobian) through
    /// that state
    /// ([`crate::adjoint::periodic`]; docs/model.md §9, "Estimation on the periodic state")
    #[serde(default)]
    pub periodic: bool,
    /// with `periodic`: the relative tolerance of the periodic state (the driver's `rtol`) and of
    /// the adjoint's fixed point
    #[serde(default = "default_periodic_rtol")]
    pub periodic_rtol: f64,
}

fn default_periodic_rtol() -> f64 {
    1e-8
}

impl Method {
    /// The method named `name` (`"lbfgs"` or `"gauss_newton"`), or an error listing them.
    pub fn from_name(name: &str) -> Result<Method> {
        match name {
            "lbfgs" => Ok(Method::Lbfgs),
            "gauss_newton" => Ok(Method::GaussNewton),
            _ => Err(Tg1dError::input(
                "method",
                format!("{name:?} is not a method -- give \"lbfgs\" or \"gauss_newton\""),
            )),
        }
    }
}

/// The local search of a network estimation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// the projected L-BFGS with the adjoint gradient (one forward and one backward sweep per
    /// gradient, whatever the number of parameters)
    #[default]
    Lbfgs,
    /// damped Gauss–Newton (Levenberg–Marquardt) with the Jacobian from one tangent-linear run
    /// per parameter component, for least-squares misfits with few parameters and a wide spread
    /// of curvatures
    GaussNewton,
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
            restart_every: 0,
            log_scale: false,
            method: Method::Lbfgs,
            periodic: false,
            periodic_rtol: default_periodic_rtol(),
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

/// What the callback sees after each iteration, and what [`EstimateResult::trace`] keeps: the
/// values the solver computed (the tests compare `pg_norm` with `gtol`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterInfo {
    /// iteration number (1-based)
    pub iteration: u64,
    /// the objective (misfit + regularization), in the user's units
    pub fun: f64,
    /// inf-norm of the projected gradient (components at an active bound are 0) of the scaled
    /// problem the solver sees: `J / J_start` over parameters mapped onto the unit box (see
    /// [`estimate`]); the quantity compared with `gtol`
    pub pg_norm: f64,
    /// the accepted line-search step `a` (the trial point is `P(x + a d)`); 0 when it failed
    #[serde(default)]
    pub step: f64,
    /// inf-norm of the change of the parameters in scaled variables (fractions of the bound
    /// range)
    #[serde(default)]
    pub step_norm: f64,
    /// components at an active bound
    #[serde(default)]
    pub n_active: u64,
    /// line-search trials of this iteration
    #[serde(default)]
    pub ls_trials: u64,
    /// those trials whose objective was evaluated (one forward run each)
    #[serde(default)]
    pub ls_evals: u64,
    /// the parameters
    pub x: Vec<f64>,
    /// forward runs so far (the global scan and the start included)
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
    /// forward runs, every one: the start, the regularization weight, the global scan, the
    /// line-search trials, the final misfit when it was not the last run
    pub nfev: u64,
    /// gradient (backward) evaluations
    pub njev: u64,
    /// forward runs of the global scan's grid (part of `nfev`)
    pub n_scan: u64,
    /// the start of the local search (after the scan)
    pub x_start: Vec<f64>,
    /// converged (gtol or ftol)? `termination.is_converged()`
    pub success: bool,
    /// `termination.status()`: 0 converged, 1 iteration limit, 2 line search failed / other,
    /// 3 stopped
    pub status: i32,
    /// which test ended the run
    pub termination: Termination,
    /// why it stopped: `termination.to_string()`
    pub message: String,
    /// objective at the start of the local search, then after each iteration
    pub history: Vec<f64>,
    /// what the solver computed at each iteration (the callback saw the same)
    #[serde(default)]
    pub trace: Vec<IterInfo>,
    /// misfit at the estimate
    pub misfit: Misfit,
    /// -1 at a lower bound, +1 at an upper bound, 0 free
    pub active: Vec<i8>,
    /// the problem carrying the estimate
    pub problem: Problem,
    /// evaluations that were asked for outside the bounds (0 unless the solver is broken)
    pub n_outside_bounds: u64,
}

impl EstimateResult {
    /// The estimate split into its named blocks.
    pub fn params(&self) -> Vec<(&str, &[f64])> {
        split_blocks(&self.names, &self.sizes, &self.x)
    }
}

/// `x` split into the blocks `names` of lengths `sizes` (a short `x` gives short blocks).
pub fn split_blocks<'a>(
    names: &'a [String],
    sizes: &[usize],
    x: &'a [f64],
) -> Vec<(&'a str, &'a [f64])> {
    let mut off = 0;
    names
        .iter()
        .zip(sizes)
        .map(|(name, &n)| {
            let a = off.min(x.len());
            let b = (off + n).min(x.len());
            off += n;
            (name.as_str(), &x[a..b])
        })
        .collect()
}

/// Per-component affine scaling `theta = off + sc * y`.
#[derive(Clone, Debug)]
pub(crate) struct Scaling {
    pub(crate) off: Vec<f64>,
    pub(crate) sc: Vec<f64>,
    /// components scaled in `ln theta` (`theta = exp(off + sc y)`; `EstimateOptions::log_scale`)
    pub(crate) log: Vec<bool>,
}

impl Scaling {
    pub(crate) fn new(lo: &[f64], hi: &[f64], x0: &[f64]) -> Scaling {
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
        let log = vec![false; lo.len()];
        Scaling { off, sc, log }
    }

    /// [`Scaling::new`], but a component with bounds `0 < lo < hi < inf` is scaled in its
    /// logarithm: `theta = exp(ln lo + y (ln hi - ln lo))`, so that `y` in [0, 1] spans the
    /// range by factors, not by steps (a resistance between 1e3 and 1e6 has as much room
    /// below 1e4 as above 1e5).
    pub(crate) fn new_log(lo: &[f64], hi: &[f64], x0: &[f64]) -> Scaling {
        let mut s = Scaling::new(lo, hi, x0);
        for i in 0..lo.len() {
            if lo[i] > 0.0 && hi[i] > lo[i] && hi[i].is_finite() {
                s.off[i] = lo[i].ln();
                s.sc[i] = hi[i].ln() - lo[i].ln();
                s.log[i] = true;
            }
        }
        s
    }

    pub(crate) fn theta(&self, y: &[f64]) -> Vec<f64> {
        (0..y.len())
            .map(|i| {
                let t = self.off[i] + self.sc[i] * y[i];
                if self.log[i] {
                    t.exp()
                } else {
                    t
                }
            })
            .collect()
    }

    pub(crate) fn y(&self, theta: &[f64]) -> Vec<f64> {
        (0..theta.len())
            .map(|i| {
                let t = if self.log[i] { theta[i].ln() } else { theta[i] };
                (t - self.off[i]) / self.sc[i]
            })
            .collect()
    }

    /// `d theta / d y` of every component at `y` (the scale itself for a linear component).
    pub(crate) fn dtheta_dy(&self, y: &[f64]) -> Vec<f64> {
        let th = self.theta(y);
        (0..y.len())
            .map(|i| {
                if self.log[i] {
                    self.sc[i] * th[i]
                } else {
                    self.sc[i]
                }
            })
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
pub(crate) fn clamped(theta: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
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
/// point just evaluated costs only the backward sweep, and a second request for the value at
/// that point costs nothing.
///
/// The solver sees `J(theta(y)) / j_scale`: with `j_scale` the objective at the start of the
/// local search, its absolute tests (gtol, ftol) are tests relative to that value, whatever the
/// scale of the weights.
struct Objective<'a> {
    base: &'a Problem,
    obs: &'a Observations,
    prep: &'a Prepared,
    tik: Option<Tikhonov>,
    budget: Option<usize>,
    cache: RefCell<Option<Cached>>,
    /// the objective is divided by this
    j_scale: f64,
    /// forward runs made so far, the global scan's included (shared with the observer)
    runs: Arc<AtomicU64>,
    /// evaluations asked for outside the box (must stay 0: the solver projects every trial)
    outside: std::cell::Cell<u64>,
}

impl Objective<'_> {
    fn theta(&self, y: &[f64]) -> Vec<f64> {
        clamped(&self.prep.scaling.theta(y), &self.prep.lo, &self.prep.hi)
    }

    fn count_run(&self) {
        self.runs.fetch_add(1, Ordering::Relaxed);
    }

    /// The misfit of the last run if it was at `y`.
    fn cached_misfit(&self, y: &[f64]) -> Option<Misfit> {
        match &*self.cache.borrow() {
            Some((yc, _, _, m)) if yc.as_slice() == y => Some(*m),
            _ => None,
        }
    }

    /// The objective in the user's units at `y`, keeping the run (with its history) for the
    /// gradient.
    fn raw(&self, y: &[f64]) -> Result<f64> {
        let tol = 1e-12;
        let (ylo, yhi) = (&self.prep.ylo, &self.prep.yhi);
        if y.iter()
            .enumerate()
            .any(|(i, v)| !(*v >= ylo[i] - tol && *v <= yhi[i] + tol))
        {
            self.outside.set(self.outside.get() + 1);
        }
        let theta = self.theta(y);
        if let Some(m) = self.cached_misfit(y) {
            return Ok(m.j + regularization(self.tik.as_ref(), &theta));
        }
        let p = self.prep.set.apply(self.base, &theta)?;
        // the last run's snapshot buffer becomes this thread's spare one, which the new run
        // takes (no fresh pages per evaluation)
        drop(self.cache.borrow_mut().take());
        self.count_run();
        let mut run = GradientRun::new(&p, self.obs, self.budget)?;
        let m = run.forward()?;
        let f = m.j + regularization(self.tik.as_ref(), &theta);
        *self.cache.borrow_mut() = Some((y.to_vec(), p, run, m));
        Ok(f)
    }

    /// The objective and misfit at `y` without keeping a run (the cached one if it is at `y`).
    fn value_at(&self, y: &[f64]) -> Result<(f64, Misfit)> {
        let theta = self.theta(y);
        let m = match self.cached_misfit(y) {
            Some(m) => m,
            None => {
                self.count_run();
                crate::adjoint::misfit(&self.prep.set.apply(self.base, &theta)?, self.obs)?
            }
        };
        Ok((m.j + regularization(self.tik.as_ref(), &theta), m))
    }

    /// What the solver sees.
    fn evaluate(&self, y: &[f64]) -> Result<f64> {
        Ok(self.raw(y)? / self.j_scale)
    }

    fn grad(&self, y: &[f64]) -> Result<Vec<f64>> {
        if self.cached_misfit(y).is_none() {
            self.raw(y)?;
        }
        let mut c = self.cache.borrow_mut();
        let (_, p, run, _) = c
            .as_mut()
            .ok_or_else(|| Tg1dError::Estimation("internal: no cached run".into()))?;
        let g_in: InputVector = run.backward()?;
        let theta = self.prep.set.get(p)?;
        let mut g = self.prep.set.pullback(p, &g_in)?;
        if let Some(t) = &self.tik {
            t.value_grad(&theta, &mut g);
        }
        Ok(g.iter()
            .zip(&self.prep.scaling.sc)
            .map(|(g, s)| g * s / self.j_scale)
            .collect())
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

/// The observer: records every iteration and calls the callback.
pub(crate) struct Progress {
    pub(crate) scaling: Scaling,
    pub(crate) j_scale: f64,
    pub(crate) runs: Arc<AtomicU64>,
    pub(crate) trace: Arc<Mutex<Vec<IterInfo>>>,
    pub(crate) callback: Option<Callback>,
    pub(crate) stop: Arc<AtomicBool>,
}

impl Observe<ProjectedLbfgsState> for Progress {
    fn observe_iter(
        &mut self,
        state: &ProjectedLbfgsState,
        kv: &KV,
    ) -> std::result::Result<(), ArgminError> {
        let float = |k: &str| kv.get(k).and_then(|v| v.get_float()).unwrap_or(f64::NAN);
        let uint = |k: &str| kv.get(k).and_then(|v| v.get_uint()).unwrap_or(0);
        let info = IterInfo {
            iteration: state.get_iter() + 1,
            fun: state.get_cost() * self.j_scale,
            pg_norm: float("pg_norm"),
            step: float("step"),
            step_norm: float("step_norm"),
            n_active: uint("n_active"),
            ls_trials: uint("ls_trials"),
            ls_evals: uint("ls_evals"),
            x: state
                .get_param()
                .map(|y| self.scaling.theta(y))
                .unwrap_or_default(),
            nfev: self.runs.load(Ordering::Relaxed),
        };
        if let Some(cb) = self.callback.as_mut() {
            if !cb(&info) {
                self.stop.store(true, Ordering::SeqCst);
            }
        }
        if let Ok(mut t) = self.trace.lock() {
            t.push(info);
        }
        Ok(())
    }
}

/// The most forward runs a global scan may ask for (points per component, to the power of the
/// number of components).
pub const MAX_SCAN_POINTS: usize = 10_000;

/// The request checked and laid out: the parameter set, the component bounds, the start, the
/// scaling onto the unit box.
struct Prepared {
    set: ParamSet,
    lo: Vec<f64>,
    hi: Vec<f64>,
    x0: Vec<f64>,
    scaling: Scaling,
    ylo: Vec<f64>,
    yhi: Vec<f64>,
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

/// Step 1: check the request and lay it out.
fn prepare(base: &Problem, bounds: &[Bounds], x0: Option<Vec<f64>>) -> Result<Prepared> {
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
    Ok(Prepared {
        set,
        lo,
        hi,
        x0,
        scaling,
        ylo,
        yhi,
    })
}

/// Step 2: the Tikhonov term on the field blocks (None without field parameters or when off).
/// The automatic weight needs J at the start: one forward run, kept for the next steps.
fn regularize(obj: &Objective<'_>, opts: &EstimateOptions) -> Result<Option<Tikhonov>> {
    let prep = obj.prep;
    let set = &prep.set;
    let has_field = set.params.iter().any(|p| p.is_field());
    if !has_field {
        // Auto means "where it applies"; an explicit weight on no field would be a silent no-op
        if let Regularization::Smooth(_) | Regularization::Identity(_) = opts.regularization {
            let names: Vec<&str> = set.params.iter().map(|p| p.name()).collect();
            return Err(Tg1dError::input(
                "regularization",
                format!(
                    "a Tikhonov term acts on field parameters (one value per node: area0, beta0, ...) and none of {names:?} is one -- drop the regularization (None) or estimate a field"
                ),
            ));
        }
        return Ok(None);
    }
    if opts.regularization == Regularization::None {
        return Ok(None);
    }
    let (gamma, smooth) = match opts.regularization {
        Regularization::Auto => {
            let j0 = obj.raw(&prep.scaling.y(&prep.x0))?;
            (1e-2 * j0.max(f64::MIN_POSITIVE), true)
        }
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
    // the term is 0.5 gamma sum (d_i / s)^2 (s the prior's mean size): at a deviation of the
    // size of the prior it is about gamma n, which must not overflow (a weight of 1.7e308 gave
    // an infinite penalty next to the start, NaN derivatives with it)
    let n_field: usize = (0..set.params.len())
        .filter(|&k| set.params[k].is_field())
        .map(|k| set.range(k).1)
        .sum();
    let most = f64::MAX / (4.0 * n_field.max(1) as f64);
    if gamma > most {
        return Err(Tg1dError::input(
            "regularization",
            format!(
                "weight {gamma:e} makes the penalty overflow within a deviation of the size of the prior ({n_field} field values) -- give a weight of at most {most:e}"
            ),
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
        None => prep.x0.clone(),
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
    Ok(Some(Tikhonov { blocks, gamma }))
}

/// What the local search leaves.
struct Local {
    /// the final point (scaled) and the gradient the solver saw there
    y: Vec<f64>,
    gy: Vec<f64>,
    nit: u64,
    njev: u64,
    termination: Termination,
    trace: Vec<IterInfo>,
}

/// The solver on the scaled box with the options checked (before any forward run of the scan
/// or the start), and its stop flag.
fn solver(prep: &Prepared, opts: &EstimateOptions) -> Result<(ProjectedLbfgs, Arc<AtomicBool>)> {
    let stop = Arc::new(AtomicBool::new(false));
    let solver = ProjectedLbfgs::new(prep.ylo.clone(), prep.yhi.clone())
        .and_then(|s| s.with_maxcor(opts.maxcor))
        .and_then(|s| s.with_gtol(opts.gtol))
        .and_then(|s| s.with_ftol(opts.ftol))
        .and_then(|s| s.with_maxls(opts.maxls))
        .map_err(|e| Tg1dError::Estimation(e.to_string()))?
        .with_stop_flag(stop.clone());
    Ok((solver, stop))
}

/// Step 4: the projected L-BFGS from `y_start` on the problem scaled by its objective there,
/// `f_start`.
fn local_search<'a>(
    mut obj: Objective<'a>,
    (solver, stop): (ProjectedLbfgs, Arc<AtomicBool>),
    y_start: &[f64],
    f_start: f64,
    opts: &EstimateOptions,
    callback: Option<Callback>,
) -> Result<(Local, Objective<'a>)> {
    let prep = obj.prep;
    obj.j_scale = if f_start.is_finite() && f_start > 0.0 {
        f_start
    } else {
        1.0
    };
    let trace = Arc::new(Mutex::new(Vec::new()));
    let progress = Progress {
        scaling: prep.scaling.clone(),
        j_scale: obj.j_scale,
        runs: obj.runs.clone(),
        trace: trace.clone(),
        callback,
        stop,
    };
    let y0 = y_start.to_vec();
    let mut res = Executor::new(obj, solver)
        .configure(|state| state.param(y0).max_iters(opts.max_iter))
        .add_observer(progress, ObserverMode::Always)
        .run()
        .map_err(|e| match e.downcast_ref::<Tg1dError>() {
            Some(t) => t.clone(),
            None => Tg1dError::Estimation(e.to_string()),
        })?;
    let state = res.state();
    let n = prep.set.len();
    let termination = Termination::from_argmin(
        res.solver().termination(),
        state.get_termination_reason(),
        opts.max_iter,
    );
    let local = Local {
        // the solver's current point is its best (the line search only accepts decrease)
        y: state
            .get_param()
            .cloned()
            .unwrap_or_else(|| y_start.to_vec()),
        gy: state
            .get_gradient()
            .cloned()
            .unwrap_or_else(|| vec![f64::NAN; n]),
        nit: state.get_iter(),
        njev: res
            .problem
            .counts
            .get("gradient_count")
            .copied()
            .unwrap_or(0),
        termination,
        trace: trace.lock().map(|t| t.clone()).unwrap_or_default(),
    };
    let obj = res
        .problem
        .take_problem()
        .ok_or_else(|| Tg1dError::Estimation("internal: objective lost".into()))?;
    Ok((local, obj))
}

/// Step 5: the result in the user's units.
fn assemble(
    obj: &Objective<'_>,
    y_start: &[f64],
    f_start: f64,
    n_scan: u64,
    local: Local,
) -> Result<EstimateResult> {
    let prep = obj.prep;
    let (lo, hi) = (&prep.lo, &prep.hi);
    let (fun, misfit) = obj.value_at(&local.y)?;
    let theta = obj.theta(&local.y);
    let jac: Vec<f64> = local
        .gy
        .iter()
        .zip(&prep.scaling.sc)
        .map(|(g, s)| g * obj.j_scale / s)
        .collect();
    let active: Vec<i8> = (0..theta.len())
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
    let mut history = Vec::with_capacity(local.trace.len() + 1);
    history.push(f_start);
    history.extend(local.trace.iter().map(|i| i.fun));
    let problem = prep.set.apply(obj.base, &theta)?;
    Ok(EstimateResult {
        names: prep
            .set
            .params
            .iter()
            .map(|p| p.name().to_string())
            .collect(),
        sizes: prep.set.sizes.clone(),
        x: theta,
        fun,
        jac,
        nit: local.nit,
        nfev: obj.runs.load(Ordering::Relaxed),
        njev: local.njev,
        n_scan,
        x_start: obj.theta(y_start),
        success: local.termination.is_converged(),
        status: local.termination.status(),
        message: local.termination.to_string(),
        termination: local.termination,
        history,
        trace: local.trace,
        misfit,
        active,
        problem,
        n_outside_bounds: obj.outside.get(),
    })
}

/// Estimate the parameters named in `bounds` from `obs`, starting from `x0` (None: the values in
/// `base`), by the projected L-BFGS; with [`GlobalSearch::Auto`] a coarse scan first picks the
/// basin when there are at most two parameter components.
///
/// The steps: `prepare` (check, lay out, scale each component onto the unit box when its
/// bounds are finite, else by its start), `regularize` (the Tikhonov term on field
/// parameters), the checks of the scan's size and of the solver's options (`solver`), then the
/// forward runs: `global_scan`, `local_search`, `assemble`.
///
/// # Stopping tests and scale
///
/// The solver minimizes `J(theta(y)) / J_start` over the scaled parameters `y`, with `J_start`
/// the objective at the start of the local search (1 if that is 0). Its tests are then scipy's
/// absolute ones on a problem of unit scale: `gtol` bounds the inf-norm of the projected
/// gradient of `J / J_start` with respect to `y` (a relative change of J per bound range),
/// `ftol` bounds `(J_k - J_{k+1}) / max(J_k, J_{k+1}, J_start)`. Multiplying every weight (so J)
/// by any factor, or the parameters and their bounds by any factor, leaves the iterates and the
/// estimate unchanged (up to round-off).
///
/// Every forward run counts in `nfev`: the start, the run for the automatic regularization
/// weight (shared with the start when they coincide), the scan, the line-search trials, and
/// the final misfit when the last run was elsewhere.
pub fn estimate(
    base: &Problem,
    obs: &Observations,
    bounds: &[Bounds],
    x0: Option<Vec<f64>>,
    opts: &EstimateOptions,
    callback: Option<Callback>,
) -> Result<EstimateResult> {
    if opts.log_scale {
        return Err(Tg1dError::input(
            "log_scale",
            "the logarithmic scaling is an option of network estimation -- make the problem a \
             one-vessel network (Rust: Network::single; Python: a tg1d.Network of that one vessel) to use it",
        ));
    }
    if opts.method != Method::Lbfgs {
        return Err(Tg1dError::input(
            "method",
            "gauss_newton is a method of network estimation -- make the problem a \
             one-vessel network (Rust: Network::single; Python: a tg1d.Network of that one vessel) to use it",
        ));
    }
    if opts.restart_every > 0 {
        return Err(Tg1dError::input(
            "restart_every",
            "the periodic restart is an option of network estimation -- make the problem a \
             one-vessel network (Rust: Network::single; Python: a tg1d.Network of that one vessel) to use it",
        ));
    }
    if opts.periodic {
        return Err(Tg1dError::input(
            "periodic",
            "estimation on the periodic state is an option of network estimation -- make the problem a \
             one-vessel network (Rust: Network::single; Python: a tg1d.Network of that one vessel) to use it",
        ));
    }
    let prep = prepare(base, bounds, x0)?;
    let mut obj = Objective {
        base,
        obs,
        prep: &prep,
        tik: None,
        budget: opts.memory_budget,
        cache: RefCell::new(None),
        j_scale: 1.0,
        runs: Arc::new(AtomicU64::new(0)),
        outside: std::cell::Cell::new(0),
    };
    obj.tik = regularize(&obj, opts)?;
    let points = scan_points(opts, &prep)?;
    let solver = solver(&prep, opts)?;
    let (y_start, _, n_scan) = global_scan(&obj, points)?;
    // the objective at the start (the scan's value), its run kept for the first gradient
    let f_start = obj.raw(&y_start)?;
    let (local, obj) = local_search(obj, solver, &y_start, f_start, opts, callback)?;
    assemble(&obj, &y_start, f_start, n_scan, local)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scaled_variables_do_not_depend_on_the_units_of_the_parameters() {
        // the solver works on y: parameters (and their bounds) in other units give the same y,
        // so the same iterates and the same stopping decisions
        let at = |c: f64| {
            let lo = vec![1e4 * c, f64::NEG_INFINITY, 0.0];
            let hi = vec![2e6 * c, f64::INFINITY, 5.0 * c];
            let x0 = vec![2.5e5 * c, -3.0 * c, 1.0 * c];
            let s = Scaling::new(&lo, &hi, &x0);
            let probe: Vec<f64> = vec![7e5 * c, 4.0 * c, 2.5 * c];
            (s.y(&x0), s.y(&probe), s.y(&lo), s.y(&hi))
        };
        let one = at(1.0);
        for c in [1e-8, 1e-3, 1e3, 1e8] {
            let other = at(c);
            for (a, b) in [(&one.0, &other.0), (&one.1, &other.1)] {
                for (u, v) in a.iter().zip(b) {
                    assert!(
                        (u - v).abs() <= 1e-12 * u.abs().max(1.0),
                        "c = {c}: {a:?} vs {b:?}"
                    );
                }
            }
            assert_eq!(one.2[0], 0.0);
            assert_eq!(other.3[0], 1.0);
        }
    }
}
