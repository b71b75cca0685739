//! Estimation on networks: the local search of [`super::estimate`] (the same projected L-BFGS,
//! the same scaling of every component onto its bound range, the same scale-free stopping tests
//! on `J / J_start`, the same observer and termination) over network parameters
//! ([`NetParam`]: `"<vessel>.<name>"` and shared factors), observation sets bound to vessels,
//! and the exact gradient of the whole network.
//!
//! Not (yet) here, unlike the single-vessel estimator: the global scan against cycle skipping
//! and the Tikhonov term on fields (a network's basin strategy and field regularization are
//! future work); an estimation starts its local search at `x0`.
//!
//! Here only: the periodic restart (`EstimateOptions::restart_every`, docs/model.md §9,
//! "Estimation from the periodic state"): every `k`-th gradient at an accepted point makes that
//! run's end state the start of every later run, and the solver re-evaluates at its point. And
//! estimation on the periodic state (`EstimateOptions::periodic`, docs/model.md §9, "Estimation
//! on the periodic state"): every run is the cycle from the periodic state of its own parameters,
//! its gradient through that state ([`crate::adjoint::periodic`]).

use super::estimate::{clamped, Callback, EstimateOptions, IterInfo, Method, Progress, Scaling};
use super::projected_lbfgs::{ProjectedLbfgs, Termination};
use crate::adjoint::periodic::{gradient_network_periodic_from, PeriodicGradientOptions};
use crate::adjoint::{misfit_network, GradientRun, InputVector};
use crate::error::{Result, Tg1dError};
use crate::forward::periodic::{require_one_cycle, run_network_to_periodic, PeriodicOptions};
use crate::network::NetProblem;
use crate::observe::{Misfit, Observations};
use crate::params::{NetParam, NetParamSet};
use argmin::core::observers::ObserverMode;
use argmin::core::{CostFunction, Error as ArgminError, Executor, Gradient, State};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Bounds of one network parameter (one value for every component, or one per component).
#[derive(Clone, Debug, PartialEq)]
pub struct NetBounds {
    /// the parameter
    pub param: NetParam,
    /// lower bounds
    pub lo: Vec<f64>,
    /// upper bounds
    pub hi: Vec<f64>,
}

/// The result of a network estimation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct NetEstimateResult {
    /// parameter names in the order of `x`
    pub names: Vec<String>,
    /// sizes of the blocks
    pub sizes: Vec<usize>,
    /// the estimate
    pub x: Vec<f64>,
    /// J at the estimate
    pub fun: f64,
    /// dJ/dx at the estimate
    pub jac: Vec<f64>,
    /// iterations
    pub nit: u64,
    /// forward runs (every one, the start's included)
    pub nfev: u64,
    /// gradient evaluations
    pub njev: u64,
    /// converged (gtol or ftol)?
    pub success: bool,
    /// `termination.status()`
    pub status: i32,
    /// which test ended the run
    pub termination: Termination,
    /// `termination.to_string()`
    pub message: String,
    /// J at the start, then after each iteration
    pub history: Vec<f64>,
    /// what the solver computed at each iteration
    pub trace: Vec<IterInfo>,
    /// misfit at the estimate
    pub misfit: Misfit,
    /// -1 at a lower bound, +1 at an upper bound, 0 free
    pub active: Vec<i8>,
    /// the problem carrying the estimate (and, after periodic restarts, the start state its
    /// last runs used)
    pub problem: NetProblem,
    /// periodic restarts made (`EstimateOptions::restart_every`)
    #[serde(default)]
    pub restarts: u64,
    /// with `EstimateOptions::periodic`: the cycles run to find the periodic states
    #[serde(default)]
    pub periodic_cycles: u64,
    /// with `EstimateOptions::periodic`: the runs of the cycle made through the periodic state:
    /// the backward sweeps of the gradients (each a forward and a backward run) and, with
    /// Gauss–Newton, the tangent runs of the Jacobian's columns (one per column and sweep)
    #[serde(default)]
    pub periodic_sweeps: u64,
}

/// A cached run: its point, the restart generation it started from, the problem, the run, J.
type Cached = (Vec<f64>, u64, NetProblem, GradientRun, Misfit);

/// The periodic restart's state (`EstimateOptions::restart_every`).
#[derive(Default)]
struct Restart {
    /// every this many gradients at accepted points (0: never)
    every: usize,
    /// the start state of every run (None: the problem's own)
    start: Option<Vec<(Vec<f64>, Vec<f64>)>>,
    /// how many times the start changed (part of the cache key)
    generation: u64,
    /// gradients counted since the last restart
    count: usize,
    /// the next gradient is the solver's re-evaluation after a restart (not counted)
    refreshing: bool,
    /// raised for the solver at each restart
    flag: Arc<AtomicBool>,
}

/// Estimation on the periodic state (`EstimateOptions::periodic`), for both methods.
pub(super) struct Periodic {
    /// the driver's options (relative criterion, Anderson)
    driver: PeriodicOptions,
    /// the fixed points of the adjoint and of the tangents
    pub(super) adjoint: PeriodicGradientOptions,
    /// the periodic state found last (the next search starts there)
    last: Option<Vec<(Vec<f64>, Vec<f64>)>>,
    /// cycles run; sweeps of the cycle made through the periodic state (backward sweeps of the
    /// gradients, tangent runs of Gauss–Newton's columns)
    pub(super) cycles: u64,
    pub(super) sweeps: u64,
}

impl Periodic {
    /// The cycle from the periodic state of `p`'s parameters (searched from the last one found).
    pub(super) fn cycle_of(&mut self, p: NetProblem) -> Result<NetProblem> {
        let p = p.with_initial(self.last.clone())?;
        let run = run_network_to_periodic(&p, &self.driver)?;
        self.cycles += run.report.cycles as u64;
        let next = run.next_problem();
        self.last = next.initial().map(|s| s.to_vec());
        Ok(next)
    }

    /// The periodic mode's checks: without restarts, a problem of one cycle.
    pub(super) fn new(base: &NetProblem, opts: &EstimateOptions) -> Result<Option<Periodic>> {
        if !opts.periodic {
            return Ok(None);
        }
        if opts.restart_every > 0 {
            return Err(Tg1dError::input(
                "restart_every",
                "and periodic are two ways to the periodic state -- periodic (every run from the periodic \
                 state of its own parameters, the gradient through it) replaces the restarts: set restart_every = 0",
            ));
        }
        if !(opts.periodic_rtol > 0.0 && opts.periodic_rtol < 1e-2) {
            return Err(Tg1dError::input(
                "periodic_rtol",
                format!(
                    "must be in (0, 1e-2) (got {}); 1e-8 is the default",
                    opts.periodic_rtol
                ),
            ));
        }
        require_one_cycle(base)?;
        Ok(Some(Periodic {
            driver: PeriodicOptions::searched(opts.periodic_rtol),
            adjoint: PeriodicGradientOptions {
                rtol: opts.periodic_rtol,
                ..PeriodicGradientOptions::default()
            },
            last: base.initial().map(|s| s.to_vec()),
            cycles: 0,
            sweeps: 0,
        }))
    }
}

struct NetObjective<'a> {
    base: &'a NetProblem,
    obs: &'a [(usize, &'a Observations)],
    set: &'a NetParamSet,
    scaling: Scaling,
    lo: &'a [f64],
    hi: &'a [f64],
    budget: Option<usize>,
    cache: RefCell<Option<Cached>>,
    j_scale: f64,
    runs: Arc<AtomicU64>,
    restart: RefCell<Restart>,
    periodic: Option<RefCell<Periodic>>,
}

impl NetObjective<'_> {
    fn theta(&self, y: &[f64]) -> Vec<f64> {
        clamped(&self.scaling.theta(y), self.lo, self.hi)
    }

    fn cached(&self, y: &[f64]) -> Option<Misfit> {
        let generation = self.restart.borrow().generation;
        match &*self.cache.borrow() {
            Some((yc, gc, _, _, m)) if yc.as_slice() == y && *gc == generation => Some(*m),
            _ => None,
        }
    }

    /// The problem at `theta`, started from the restart's state if there is one.
    fn problem_at(&self, theta: &[f64]) -> Result<NetProblem> {
        let p = self.set.apply(self.base, theta)?;
        match &self.restart.borrow().start {
            Some(s) => p.with_initial(Some(s.clone())),
            None => Ok(p),
        }
    }

    /// The run's problem at `theta`: [`NetObjective::problem_at`], or with `periodic` the cycle
    /// from the periodic state of theta (searched from the last one found).
    fn run_problem_at(&self, theta: &[f64]) -> Result<NetProblem> {
        let p = self.problem_at(theta)?;
        match &self.periodic {
            None => Ok(p),
            Some(per) => per.borrow_mut().cycle_of(p),
        }
    }

    /// J at `y`, keeping the run for the gradient.
    fn raw(&self, y: &[f64]) -> Result<f64> {
        if let Some(m) = self.cached(y) {
            return Ok(m.j);
        }
        let p = self.run_problem_at(&self.theta(y))?;
        drop(self.cache.borrow_mut().take());
        self.runs.fetch_add(1, Ordering::Relaxed);
        let mut run = GradientRun::new_network(&p, self.obs, self.budget)?;
        run.beta1_wanted(&self.set.beta1_vessels(p.network.len()))?;
        let m = run.forward()?;
        let generation = self.restart.borrow().generation;
        *self.cache.borrow_mut() = Some((y.to_vec(), generation, p, run, m));
        Ok(m.j)
    }

    fn grad(&self, y: &[f64]) -> Result<Vec<f64>> {
        if self.cached(y).is_none() {
            self.raw(y)?;
        }
        let mut c = self.cache.borrow_mut();
        let (_, _, p, run, m) = c
            .as_mut()
            .ok_or_else(|| Tg1dError::Estimation("internal: no cached run".into()))?;
        let g: Vec<InputVector> = match &self.periodic {
            None => run.backward_network()?,
            Some(per) => {
                let mut per = per.borrow_mut();
                let beta1 = self.set.beta1_vessels(p.network.len());
                let pg = gradient_network_periodic_from(
                    p,
                    self.obs,
                    self.budget,
                    Some(&beta1),
                    &per.adjoint,
                    *m,
                    run,
                )?;
                per.sweeps += pg.sweeps as u64;
                pg.grads
            }
        };
        let gt = self.set.pullback(p, &g)?;
        let chain = self.scaling.dtheta_dy(y);
        // a gradient is asked for at each accepted point: the restart counts them
        let mut r = self.restart.borrow_mut();
        if r.every > 0 {
            if r.refreshing {
                r.refreshing = false;
            } else {
                r.count += 1;
                if r.count >= r.every {
                    r.count = 0;
                    r.start = Some(run.end_states());
                    r.generation += 1;
                    r.refreshing = true;
                    r.flag.store(true, Ordering::SeqCst);
                }
            }
        }
        Ok(gt
            .iter()
            .zip(&chain)
            .map(|(g, s)| g * s / self.j_scale)
            .collect())
    }
}

impl CostFunction for NetObjective<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, y: &Self::Param) -> std::result::Result<f64, ArgminError> {
        self.raw(y)
            .map(|j| j / self.j_scale)
            .map_err(ArgminError::new)
    }
}

impl Gradient for NetObjective<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, y: &Self::Param) -> std::result::Result<Vec<f64>, ArgminError> {
        self.grad(y).map_err(ArgminError::new)
    }
}

/// Per component: -1 at its lower bound with `jac` pushing it down, +1 at its upper bound with
/// `jac` pushing it up, 0 otherwise (`NetEstimateResult::active`).
pub(super) fn active_bounds(theta: &[f64], lo: &[f64], hi: &[f64], jac: &[f64]) -> Vec<i8> {
    (0..theta.len())
        .map(|i| {
            if theta[i] <= lo[i] && jac[i] >= 0.0 {
                -1
            } else if theta[i] >= hi[i] && jac[i] <= 0.0 {
                1
            } else {
                0
            }
        })
        .collect()
}

/// The parameter set, the bounds over theta and the start.
pub(super) type Layout = (NetParamSet, Vec<f64>, Vec<f64>, Vec<f64>);

/// Check the bounds and the start, and lay them out over theta.
pub(super) fn layout(
    base: &NetProblem,
    bounds: &[NetBounds],
    x0: Option<Vec<f64>>,
) -> Result<Layout> {
    let params: Vec<NetParam> = bounds.iter().map(|b| b.param.clone()).collect();
    let set = NetParamSet::new(base, &params)?;
    let names = set.names(&base.network);
    let (mut lo, mut hi) = (Vec::new(), Vec::new());
    for (k, b) in bounds.iter().enumerate() {
        let n = set.sizes[k];
        let ex = |v: &[f64], what: &str| -> Result<Vec<f64>> {
            match v.len() {
                1 => Ok(vec![v[0]; n]),
                m if m == n => Ok(v.to_vec()),
                m => Err(Tg1dError::input(
                    format!("bounds of {}", names[k]),
                    format!("{what} has {m} values; give one value or {n}"),
                )),
            }
        };
        let (l, h) = (ex(&b.lo, "lower bound")?, ex(&b.hi, "upper bound")?);
        for i in 0..n {
            if l[i].is_nan() || h[i].is_nan() || l[i] > h[i] {
                return Err(Tg1dError::input(
                    format!("bounds of {}", names[k]),
                    format!(
                        "component {i}: lo = {} > hi = {} (or NaN) -- give lo <= hi",
                        l[i], h[i]
                    ),
                ));
            }
        }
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
            if !(x0[i].is_finite() && x0[i] >= lo[i] && x0[i] <= hi[i]) {
                return Err(Tg1dError::input(
                    format!("start of {}", names[k]),
                    format!(
                        "component {} = {} is not finite or lies outside its bounds [{}, {}] -- start inside the bounds",
                        i - off,
                        x0[i],
                        lo[i],
                        hi[i]
                    ),
                ));
            }
        }
    }
    Ok((set, lo, hi, x0))
}

/// Estimate the network parameters named in `bounds` from observation sets bound to vessels,
/// starting from `x0` (None: the values in `base`), by the projected L-BFGS with the exact
/// gradient of the whole network (one forward and one backward sweep per gradient, within
/// `opts.memory_budget`). `opts.global_search` and `opts.regularization` are not used (see the
/// module docs); the stopping tests are those of [`super::estimate`].
pub fn estimate_network(
    base: &NetProblem,
    obs: &[(usize, &Observations)],
    bounds: &[NetBounds],
    x0: Option<Vec<f64>>,
    opts: &EstimateOptions,
    callback: Option<Callback>,
) -> Result<NetEstimateResult> {
    if opts.method == Method::GaussNewton {
        return super::gauss_newton::estimate_network_gn(base, obs, bounds, x0, opts, callback);
    }
    let (set, lo, hi, x0) = layout(base, bounds, x0)?;
    let scaling = if opts.log_scale {
        Scaling::new_log(&lo, &hi, &x0)
    } else {
        Scaling::new(&lo, &hi, &x0)
    };
    let (ylo, yhi) = (scaling.y(&lo), scaling.y(&hi));
    let runs = Arc::new(AtomicU64::new(0));
    let mut obj = NetObjective {
        base,
        obs,
        set: &set,
        scaling: scaling.clone(),
        lo: &lo,
        hi: &hi,
        budget: opts.memory_budget,
        cache: RefCell::new(None),
        j_scale: 1.0,
        runs: runs.clone(),
        restart: RefCell::new(Restart {
            every: opts.restart_every,
            ..Restart::default()
        }),
        periodic: Periodic::new(base, opts)?.map(RefCell::new),
    };
    let refresh = obj.restart.borrow().flag.clone();
    let y0 = scaling.y(&x0);
    let f_start = obj.raw(&y0)?;
    obj.j_scale = if f_start.is_finite() && f_start > 0.0 {
        f_start
    } else {
        1.0
    };
    let stop = Arc::new(AtomicBool::new(false));
    let trace = Arc::new(Mutex::new(Vec::new()));
    let solver = ProjectedLbfgs::new(ylo, yhi)
        .and_then(|s| s.with_maxcor(opts.maxcor))
        .and_then(|s| s.with_gtol(opts.gtol))
        .and_then(|s| s.with_ftol(opts.ftol))
        .and_then(|s| s.with_maxls(opts.maxls))
        .map_err(|e| Tg1dError::Estimation(e.to_string()))?
        .with_stop_flag(stop.clone())
        .with_refresh_flag(refresh);
    let progress = Progress {
        scaling: scaling.clone(),
        j_scale: obj.j_scale,
        runs: runs.clone(),
        trace: trace.clone(),
        callback,
        stop,
    };
    let j_scale = obj.j_scale;
    let mut res = Executor::new(obj, solver)
        .configure(|state| state.param(y0.clone()).max_iters(opts.max_iter))
        .add_observer(progress, ObserverMode::Always)
        .run()
        .map_err(|e| match e.downcast_ref::<Tg1dError>() {
            Some(t) => t.clone(),
            None => Tg1dError::Estimation(e.to_string()),
        })?;
    let state = res.state();
    let termination = Termination::from_argmin(
        res.solver().termination(),
        state.get_termination_reason(),
        opts.max_iter,
    );
    let y = state.get_param().cloned().unwrap_or(y0);
    let gy = state
        .get_gradient()
        .cloned()
        .unwrap_or_else(|| vec![f64::NAN; set.len()]);
    let nit = state.get_iter();
    let njev = res
        .problem
        .counts
        .get("gradient_count")
        .copied()
        .unwrap_or(0);
    let obj = res
        .problem
        .take_problem()
        .ok_or_else(|| Tg1dError::Estimation("internal: objective lost".into()))?;
    let theta = obj.theta(&y);
    let restarts = obj.restart.borrow().generation;
    let (problem, misfit) = match (obj.cached(&y), obj.cache.borrow().as_ref()) {
        (Some(m), Some((_, _, p, _, _))) => (p.clone(), m),
        _ => {
            let problem = obj.run_problem_at(&theta)?;
            runs.fetch_add(1, Ordering::Relaxed);
            let m = misfit_network(&problem, obs)?;
            (problem, m)
        }
    };
    let (periodic_cycles, periodic_sweeps) = obj
        .periodic
        .as_ref()
        .map_or((0, 0), |p| (p.borrow().cycles, p.borrow().sweeps));
    let jac: Vec<f64> = gy
        .iter()
        .zip(&scaling.dtheta_dy(&y))
        .map(|(g, s)| g * j_scale / s)
        .collect();
    let active = active_bounds(&theta, &lo, &hi, &jac);
    let trace = trace.lock().map(|t| t.clone()).unwrap_or_default();
    let mut history = vec![f_start];
    history.extend(trace.iter().map(|i| i.fun));
    Ok(NetEstimateResult {
        names: set.names(&base.network),
        sizes: set.sizes.clone(),
        problem,
        restarts,
        periodic_cycles,
        periodic_sweeps,
        x: theta,
        fun: misfit.j,
        jac,
        nit,
        nfev: runs.load(Ordering::Relaxed),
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
