//! Projected L-BFGS: an [`argmin`] solver for bound-constrained minimization.
//!
//! argmin 0.11 ships no bounded L-BFGS, so this module provides [`ProjectedLbfgs`], which
//! minimizes a smooth `J(x)` subject to `lower <= x <= upper` (component-wise; infinite bounds
//! are allowed).
//!
//! # Algorithm
//!
//! Each iteration, at the current point `x` with gradient `g`:
//!
//! 1. **Projected gradient and active set.** Component `i` of the projected gradient is `0` when
//!    `x_i` sits at its lower bound and `g_i > 0`, or at its upper bound and `g_i < 0` (the
//!    gradient pushes it out of the box); otherwise it is `g_i`. Those components form the active
//!    set; the others are free.
//! 2. **Direction.** The L-BFGS two-loop recursion is run on the free variables only (the stored
//!    `(s, y)` pairs restricted to the free set, pairs whose restricted curvature `s·y` is not
//!    positive are left out of the recursion), and the active components of the direction `d` are
//!    zero. If `d` is not a descent direction (`g·d >= 0`) the memory is reset and `d` becomes the
//!    projected steepest-descent direction `-g` on the free set.
//! 3. **Line search** along the projected path `x(a) = P(x + a d)` (`P` clips to the box) with
//!    backtracking Armijo: a trial is accepted when `J(x(a)) <= J(x) + c1 g·(x(a) - x)`,
//!    `c1 = 1e-4`. The first trial is `a = 1`, except when the direction is steepest descent
//!    (first iteration, or after a memory reset), where `a = min(1, 1/|d|_inf)` so that the first
//!    step moves no component by more than 1. Failed trials shrink `a` by a safeguarded quadratic
//!    interpolation clamped to `[0.1, 0.5]` (or by `0.5` when no cost value is available), up to
//!    `maxls` trials. Every trial point is projected *before* it is evaluated, so the objective is
//!    never evaluated outside the box. A trial whose cost evaluation returns `Err` or a
//!    non-finite value (and a trial whose gradient at an otherwise accepted point is non-finite)
//!    counts as a failed trial: this is how a forward model that hits an unstable region is
//!    backtracked. If no trial is accepted and the direction came from a non-empty memory, the
//!    memory is reset and the line search is retried once with steepest descent; if that fails too, the run ends with
//!    [`Termination::LineSearchFailed`] (not an error).
//! 4. **Update.** With `s = x_new - x` and `y = g_new - g`, the pair is stored only if
//!    `s·y > eps y·y` (`eps = 2.2e-16`); otherwise the update is skipped and counted.
//!
//! The gradient is requested only at accepted points, right after the cost at the same point (an
//! objective that caches its last forward run can serve it cheaply). All evaluations go through
//! argmin's [`Problem`], so `cost_count` and `gradient_count` in the final
//! [`Problem::counts`] are the numbers of function and gradient evaluations (scipy's `nfev` and
//! `njev`).
//!
//! # Termination
//!
//! Checked by [`Solver::terminate`] before every iteration:
//!
//! * inf-norm of the projected gradient `<= gtol`: [`Termination::Gtol`];
//! * `(J_k - J_{k+1}) / max(|J_k|, |J_{k+1}|, 1) <= ftol`: [`Termination::Ftol`];
//! * the stop flag set with [`ProjectedLbfgs::with_stop_flag`] is raised: [`Termination::Stopped`];
//!
//! plus line-search failure ([`Termination::LineSearchFailed`], set inside the iteration) and
//! argmin's own `max_iters` ([`TerminationReason::MaxItersReached`]). The tests are absolute, as
//! scipy's: the caller makes them scale-free by handing the solver a scaled problem (the
//! estimation driver divides J by its value at the start and maps the parameters onto the unit
//! box). The solver's own endings are typed: [`ProjectedLbfgs::termination`] returns the
//! [`Termination`] (argmin's state carries its text as [`TerminationReason::SolverExit`]);
//! [`Termination::from_argmin`] turns any argmin ending into one.
//!
//! # Telemetry
//!
//! Every iteration returns a [`KV`] (seen by argmin observers) with the keys `"J"`,
//! `"pg_norm"` (inf-norm of the projected gradient at the new point), `"step"` (accepted `a`,
//! `0` if the line search failed), `"step_norm"` (inf-norm of `x_new - x`), `"n_active"`, `"ls_trials"`, `"skipped_updates"` (running
//! total), `"failed_evals"` (trials whose evaluation failed in this iteration) and
//! `"memory_resets"` (running total).
//!
//! # Example
//!
//! ```
//! use argmin::core::{CostFunction, Error, Executor, Gradient};
//! use tg1d_core::optim::ProjectedLbfgs;
//!
//! /// (x0 - 2)^2 + (x1 + 1)^2 on the box [0, 1]^2: the minimum is the corner (1, 0)
//! struct Bowl;
//! impl CostFunction for Bowl {
//!     type Param = Vec<f64>;
//!     type Output = f64;
//!     fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
//!         Ok((x[0] - 2.0).powi(2) + (x[1] + 1.0).powi(2))
//!     }
//! }
//! impl Gradient for Bowl {
//!     type Param = Vec<f64>;
//!     type Gradient = Vec<f64>;
//!     fn gradient(&self, x: &Vec<f64>) -> Result<Vec<f64>, Error> {
//!         Ok(vec![2.0 * (x[0] - 2.0), 2.0 * (x[1] + 1.0)])
//!     }
//! }
//! let solver = ProjectedLbfgs::new(vec![0.0; 2], vec![1.0; 2])?.with_gtol(1e-10)?;
//! let res = Executor::new(Bowl, solver).configure(|s| s.param(vec![0.5, 0.5]).max_iters(50)).run()?;
//! assert_eq!(res.state().best_param.as_deref(), Some(&[1.0, 0.0][..]));
//! assert_eq!(res.solver().active_bounds(), vec![1, -1]);
//! # Ok::<(), Error>(())
//! ```

use argmin::core::{
    ArgminError, CostFunction, Error, Gradient, IterState, Problem, Solver, State,
    TerminationReason, TerminationStatus, KV,
};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The argmin state used by [`ProjectedLbfgs`]: parameter and gradient are `Vec<f64>`, the cost
/// is `f64`.
pub type ProjectedLbfgsState = IterState<Vec<f64>, Vec<f64>, (), (), (), f64>;

/// Which test ended a run. [`std::fmt::Display`] gives the readable message.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Termination {
    /// The inf-norm of the projected gradient fell to `gtol` or below (converged).
    Gtol {
        /// the inf-norm of the projected gradient
        pg_norm: f64,
        /// the tolerance
        gtol: f64,
    },
    /// The relative reduction of the cost fell to `ftol` or below (converged).
    Ftol {
        /// `(J_k - J_{k+1}) / max(|J_k|, |J_{k+1}|, 1)`
        reduction: f64,
        /// the tolerance
        ftol: f64,
    },
    /// The iteration limit was reached.
    MaxIter {
        /// the limit
        max_iter: u64,
    },
    /// No line-search trial gave a sufficient decrease (after the steepest-descent retry).
    LineSearchFailed {
        /// trials made in the last iteration
        trials: u64,
        /// the last evaluation failure, if a trial failed to evaluate
        last_error: Option<String>,
    },
    /// The stop flag was raised (the callback asked to stop).
    Stopped,
    /// Another ending of argmin's (timeout, interrupt), with its text.
    Other(String),
}

impl Termination {
    /// A convergence test ended the run (gtol or ftol).
    pub fn is_converged(&self) -> bool {
        matches!(self, Termination::Gtol { .. } | Termination::Ftol { .. })
    }

    /// scipy-like status code: 0 converged, 1 iteration limit, 2 line search failed or other,
    /// 3 stopped.
    pub fn status(&self) -> i32 {
        match self {
            Termination::Gtol { .. } | Termination::Ftol { .. } => 0,
            Termination::MaxIter { .. } => 1,
            Termination::LineSearchFailed { .. } | Termination::Other(_) => 2,
            Termination::Stopped => 3,
        }
    }

    /// A short stable name: `"gtol"`, `"ftol"`, `"max_iter"`, `"line_search_failed"`,
    /// `"stopped"`, `"other"`.
    pub fn name(&self) -> &'static str {
        match self {
            Termination::Gtol { .. } => "gtol",
            Termination::Ftol { .. } => "ftol",
            Termination::MaxIter { .. } => "max_iter",
            Termination::LineSearchFailed { .. } => "line_search_failed",
            Termination::Stopped => "stopped",
            Termination::Other(_) => "other",
        }
    }

    /// The ending of a run: the solver's own (`solver`, from [`ProjectedLbfgs::termination`])
    /// when it set one, else argmin's `reason` (`max_iter`: the limit it was run with).
    pub fn from_argmin(
        solver: Option<&Termination>,
        reason: Option<&TerminationReason>,
        max_iter: u64,
    ) -> Termination {
        match (solver, reason) {
            (Some(t), _) => t.clone(),
            (None, Some(TerminationReason::MaxItersReached)) => Termination::MaxIter { max_iter },
            (None, Some(r)) => Termination::Other(r.text().to_string()),
            (None, None) => Termination::Other("not terminated".to_string()),
        }
    }
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Termination::Gtol { pg_norm, gtol } => write!(
                f,
                "converged: projected gradient {pg_norm:.3e} <= gtol = {gtol:e}"
            ),
            Termination::Ftol { reduction, ftol } => write!(
                f,
                "converged: relative reduction of J {reduction:.3e} <= ftol = {ftol:e}"
            ),
            Termination::MaxIter { max_iter } => write!(
                f,
                "iteration limit reached (max_iter = {max_iter}) -- raise max_iter or loosen gtol/ftol"
            ),
            Termination::LineSearchFailed { trials, last_error } => {
                write!(f, "line search failed: no sufficient decrease after {trials} trials")?;
                if let Some(e) = last_error {
                    write!(f, " (last evaluation failure: {e})")?;
                }
                Ok(())
            }
            Termination::Stopped => write!(f, "stopped by the callback"),
            Termination::Other(text) => write!(f, "{text}"),
        }
    }
}

/// Armijo sufficient-decrease constant.
const C1: f64 = 1e-4;

/// Curvature safeguard: a pair is stored only if `s·y > CURVATURE_EPS * y·y`.
const CURVATURE_EPS: f64 = 2.2e-16;

/// Bound-constrained L-BFGS with projection onto the box `lower <= x <= upper`.
///
/// See the [module documentation](self) for the algorithm, the termination criteria and the
/// telemetry. Options use scipy's L-BFGS-B names (`maxcor`, `gtol`, `ftol`, `maxls`); the
/// iteration limit is argmin's `max_iters`, set on the executor's state.
///
/// The start point must be given with `Executor::configure(|s| s.param(x0))` and must lie inside
/// the bounds; it is not projected silently.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProjectedLbfgs {
    /// Lower bounds, one per component.
    lower: Vec<f64>,
    /// Upper bounds, one per component.
    upper: Vec<f64>,
    /// Number of stored correction pairs.
    maxcor: usize,
    /// Tolerance on the inf-norm of the projected gradient.
    gtol: f64,
    /// Tolerance on the relative reduction of the cost.
    ftol: f64,
    /// Maximum number of line-search trials per attempt.
    maxls: usize,
    /// Stored steps `s_k = x_{k+1} - x_k`, oldest first.
    s: VecDeque<Vec<f64>>,
    /// Stored gradient changes `y_k = g_{k+1} - g_k`, oldest first.
    y: VecDeque<Vec<f64>>,
    /// Number of updates skipped by the curvature safeguard.
    skipped_updates: u64,
    /// Number of times the memory was reset (non-descent direction or failed line search).
    memory_resets: u64,
    /// Active set at the last point seen: -1 at lower, +1 at upper, 0 free.
    active: Vec<i8>,
    /// Inf-norm of the projected gradient at the last point seen.
    pg_norm: f64,
    /// External stop request, checked in `terminate`.
    #[serde(skip)]
    stop_flag: Option<Arc<AtomicBool>>,
    /// Raised by the objective when its function changed (a periodic restart): the next
    /// iteration re-evaluates the cost and gradient at the current point first.
    #[serde(skip)]
    refresh_flag: Option<Arc<AtomicBool>>,
    /// How the run ended, once it has.
    termination: Option<Termination>,
}

/// Result of one line-search attempt.
struct LineSearchOutcome {
    /// Accepted point, its cost, gradient and step length.
    accepted: Option<(Vec<f64>, f64, Vec<f64>, f64)>,
    /// Number of trials made.
    trials: u64,
    /// Number of trials whose evaluation failed (Err or non-finite).
    failed_evals: u64,
    /// Number of trials whose cost was evaluated (a trial along which the projected chord does
    /// not descend is shrunk without an evaluation).
    evals: u64,
    /// Text of the last evaluation error, if any.
    last_error: Option<String>,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn dot_free(a: &[f64], b: &[f64], free: &[bool]) -> f64 {
    a.iter()
        .zip(b)
        .zip(free)
        .filter(|(_, &f)| f)
        .map(|((x, y), _)| x * y)
        .sum()
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn invalid(text: String) -> Error {
    ArgminError::InvalidParameter { text }.into()
}

/// Checks lengths, NaNs and ordering of the bounds.
fn validate_bounds(lower: &[f64], upper: &[f64]) -> Result<(), Error> {
    if lower.len() != upper.len() {
        return Err(invalid(format!(
            "ProjectedLbfgs: lower has {} components but upper has {}; give both bound vectors \
             the same length as the parameter vector",
            lower.len(),
            upper.len()
        )));
    }
    for (i, (&lo, &hi)) in lower.iter().zip(upper).enumerate() {
        if lo.is_nan() || hi.is_nan() {
            return Err(invalid(format!(
                "ProjectedLbfgs: bounds of component {i} are [{lo}, {hi}], which contains NaN; \
                 use a number, or -inf/+inf for an unbounded side"
            )));
        }
        if lo > hi {
            return Err(invalid(format!(
                "ProjectedLbfgs: lower bound {lo} of component {i} exceeds its upper bound {hi}; \
                 lower[{i}] must be <= upper[{i}] (swap or fix them)"
            )));
        }
        if lo == f64::INFINITY || hi == f64::NEG_INFINITY {
            return Err(invalid(format!(
                "ProjectedLbfgs: bounds of component {i} are [{lo}, {hi}], which contains no \
                 finite value; use a finite bound or -inf for lower / +inf for upper"
            )));
        }
    }
    Ok(())
}

impl ProjectedLbfgs {
    /// Creates the solver for the box `lower <= x <= upper` with scipy's defaults
    /// (`maxcor = 10`, `gtol = 1e-5`, `ftol = 2.220446049250313e-09`, `maxls = 20`).
    ///
    /// Infinite bounds (`-inf` lower, `+inf` upper) mean "unbounded on that side"; a component
    /// with `lower == upper` is fixed.
    ///
    /// # Errors
    ///
    /// If the two vectors differ in length, contain NaN, have `lower[i] > upper[i]` for some
    /// component, or a side that admits no finite value (`lower = +inf` or `upper = -inf`). The
    /// message names the first offending component and its values.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Self, Error> {
        validate_bounds(&lower, &upper)?;
        let n = lower.len();
        Ok(ProjectedLbfgs {
            lower,
            upper,
            maxcor: 10,
            gtol: 1e-5,
            ftol: 2.220446049250313e-09,
            maxls: 20,
            s: VecDeque::new(),
            y: VecDeque::new(),
            skipped_updates: 0,
            memory_resets: 0,
            active: vec![0; n],
            pg_norm: f64::INFINITY,
            stop_flag: None,
            refresh_flag: None,
            termination: None,
        })
    }

    /// Sets the number of stored correction pairs (scipy's `maxcor`, default 10).
    ///
    /// # Errors
    ///
    /// If `maxcor` is 0.
    pub fn with_maxcor(mut self, maxcor: usize) -> Result<Self, Error> {
        if maxcor == 0 {
            return Err(invalid(
                "ProjectedLbfgs: maxcor must be at least 1 (number of stored correction pairs); \
                 scipy's default is 10"
                    .to_string(),
            ));
        }
        self.maxcor = maxcor;
        Ok(self)
    }

    /// Stops when the inf-norm of the projected gradient is `<= gtol` (default `1e-5`).
    ///
    /// # Errors
    ///
    /// If `gtol` is negative or NaN.
    pub fn with_gtol(mut self, gtol: f64) -> Result<Self, Error> {
        if gtol.is_nan() || gtol < 0.0 {
            return Err(invalid(format!(
                "ProjectedLbfgs: gtol = {gtol} is invalid; it must be >= 0 (0 disables the \
                 projected-gradient test)"
            )));
        }
        self.gtol = gtol;
        Ok(self)
    }

    /// Stops when `(J_k - J_{k+1}) / max(|J_k|, |J_{k+1}|, 1) <= ftol`
    /// (default `2.220446049250313e-09`).
    ///
    /// # Errors
    ///
    /// If `ftol` is negative or NaN.
    pub fn with_ftol(mut self, ftol: f64) -> Result<Self, Error> {
        if ftol.is_nan() || ftol < 0.0 {
            return Err(invalid(format!(
                "ProjectedLbfgs: ftol = {ftol} is invalid; it must be >= 0 (0 stops only when \
                 J no longer decreases)"
            )));
        }
        self.ftol = ftol;
        Ok(self)
    }

    /// Sets the maximum number of line-search trials per iteration (scipy's `maxls`,
    /// default 20). The steepest-descent retry after a failed line search gets the same number
    /// again.
    ///
    /// # Errors
    ///
    /// If `maxls` is 0.
    pub fn with_maxls(mut self, maxls: usize) -> Result<Self, Error> {
        if maxls == 0 {
            return Err(invalid(
                "ProjectedLbfgs: maxls must be at least 1 (line-search trials per iteration); \
                 scipy's default is 20"
                    .to_string(),
            ));
        }
        self.maxls = maxls;
        Ok(self)
    }

    /// Installs an external stop flag: when it becomes `true`, the run ends before the next
    /// iteration with [`Termination::Stopped`], keeping the last accepted state. (Stopping from
    /// an observer by returning `Err` would discard the final state; raise this flag instead.)
    pub fn with_stop_flag(mut self, flag: Arc<AtomicBool>) -> Self {
        self.stop_flag = Some(flag);
        self
    }

    /// A flag the objective raises when its function changed between iterations (it starts
    /// its runs from another state): the next iteration then re-evaluates the cost and the
    /// gradient at its point before it searches, and keeps its memory (the correction pairs
    /// of the former function stay: they describe nearly the same curvature).
    pub fn with_refresh_flag(mut self, flag: Arc<AtomicBool>) -> Self {
        self.refresh_flag = Some(flag);
        self
    }

    /// Lower and upper bounds.
    pub fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.lower, &self.upper)
    }

    /// Active set at the last point seen (after a run: the final point): `-1` for a component at
    /// its lower bound with the gradient pushing outward, `+1` likewise at the upper bound, `0`
    /// for a free component. Before `init` it is all zeros.
    pub fn active_bounds(&self) -> Vec<i8> {
        self.active.clone()
    }

    /// Inf-norm of the projected gradient at the last point seen (`inf` before `init`).
    pub fn projected_gradient_norm(&self) -> f64 {
        self.pg_norm
    }

    /// How the run ended, when the solver ended it (`None` before the end, and when argmin's own
    /// limits did: see [`Termination::from_argmin`]).
    pub fn termination(&self) -> Option<&Termination> {
        self.termination.as_ref()
    }

    /// Number of quasi-Newton updates skipped by the curvature safeguard.
    pub fn skipped_updates(&self) -> u64 {
        self.skipped_updates
    }

    /// Number of times the memory was reset (non-descent direction or failed line search).
    pub fn memory_resets(&self) -> u64 {
        self.memory_resets
    }

    /// Projected gradient of `g` at `x`: component `i` is `0` when `x_i` is at its lower bound
    /// and `g_i > 0`, or at its upper bound and `g_i < 0`, and `g_i` otherwise. Its inf-norm is
    /// zero exactly at a KKT point of the box-constrained problem. `x` and `g` should have one
    /// component per bound; the result has as many components as the shortest of the three.
    pub fn projected_gradient(&self, x: &[f64], g: &[f64]) -> Vec<f64> {
        let active = self.active_set(x, g);
        g.iter()
            .zip(&active)
            .map(|(&gi, &a)| if a == 0 { gi } else { 0.0 })
            .collect()
    }

    /// Active set at `x` for gradient `g` (see [`ProjectedLbfgs::active_bounds`]). A fixed
    /// component (`lower == upper`) is always active.
    fn active_set(&self, x: &[f64], g: &[f64]) -> Vec<i8> {
        x.iter()
            .zip(g)
            .zip(self.lower.iter().zip(&self.upper))
            .map(|((&xi, &gi), (&lo, &hi))| {
                let at_lo = xi <= lo;
                let at_hi = xi >= hi;
                if at_lo && at_hi {
                    if gi >= 0.0 {
                        -1
                    } else {
                        1
                    }
                } else if at_lo && gi > 0.0 {
                    -1
                } else if at_hi && gi < 0.0 {
                    1
                } else {
                    0
                }
            })
            .collect()
    }

    /// Records active set and projected-gradient norm at `(x, g)`.
    fn record_point(&mut self, x: &[f64], g: &[f64]) {
        let active = self.active_set(x, g);
        self.pg_norm = g
            .iter()
            .zip(&active)
            .filter(|(_, &a)| a == 0)
            .fold(0.0, |m, (gi, _)| m.max(gi.abs()));
        self.active = active;
    }

    fn n_active(&self) -> u64 {
        self.active.iter().filter(|&&a| a != 0).count() as u64
    }

    fn reset_memory(&mut self) {
        self.s.clear();
        self.y.clear();
        self.memory_resets += 1;
    }

    /// Clips `x` into the box.
    fn project(&self, x: &mut [f64]) {
        for ((xi, &lo), &hi) in x.iter_mut().zip(&self.lower).zip(&self.upper) {
            *xi = xi.clamp(lo, hi);
        }
    }

    /// Two-loop recursion on the free variables. Returns the direction and whether it is plain
    /// steepest descent (no usable pair).
    fn direction(&self, g: &[f64], free: &[bool]) -> (Vec<f64>, bool) {
        let mut q: Vec<f64> = g
            .iter()
            .zip(free)
            .map(|(&gi, &f)| if f { gi } else { 0.0 })
            .collect();
        // Newest first: (index, rho, alpha).
        let mut used: Vec<(usize, f64, f64)> = Vec::with_capacity(self.s.len());
        let mut gamma = None;
        for k in (0..self.s.len()).rev() {
            let (sk, yk) = (&self.s[k], &self.y[k]);
            let sy = dot_free(sk, yk, free);
            let yy = dot_free(yk, yk, free);
            let usable = sy > CURVATURE_EPS * yy && yy > 0.0;
            if !usable {
                continue;
            }
            if gamma.is_none() {
                gamma = Some(sy / yy);
            }
            let rho = 1.0 / sy;
            let alpha = rho * dot_free(sk, &q, free);
            for ((qi, &yi), &f) in q.iter_mut().zip(yk).zip(free) {
                if f {
                    *qi -= alpha * yi;
                }
            }
            used.push((k, rho, alpha));
        }
        let Some(gamma) = gamma else {
            return (q.iter().map(|v| -v).collect(), true);
        };
        let mut r: Vec<f64> = q.iter().map(|v| gamma * v).collect();
        for &(k, rho, alpha) in used.iter().rev() {
            let (sk, yk) = (&self.s[k], &self.y[k]);
            let beta = rho * dot_free(yk, &r, free);
            for ((ri, &si), &f) in r.iter_mut().zip(sk).zip(free) {
                if f {
                    *ri += (alpha - beta) * si;
                }
            }
        }
        (r.iter().map(|v| -v).collect(), false)
    }

    /// Backtracking Armijo search along the projected path `P(x + a d)`, starting at `a0`.
    fn line_search<O>(
        &self,
        problem: &mut Problem<O>,
        x: &[f64],
        f: f64,
        g: &[f64],
        d: &[f64],
        a0: f64,
    ) -> Result<LineSearchOutcome, Error>
    where
        O: CostFunction<Param = Vec<f64>, Output = f64>
            + Gradient<Param = Vec<f64>, Gradient = Vec<f64>>,
    {
        let mut out = LineSearchOutcome {
            accepted: None,
            trials: 0,
            failed_evals: 0,
            evals: 0,
            last_error: None,
        };
        let mut a = a0;
        while out.trials < self.maxls as u64 {
            out.trials += 1;
            let mut xt: Vec<f64> = x.iter().zip(d).map(|(xi, di)| xi + a * di).collect();
            self.project(&mut xt);
            let step: Vec<f64> = xt.iter().zip(x).map(|(a, b)| a - b).collect();
            let dphi = dot(g, &step);
            // No first-order decrease along the projected chord (e.g. the step vanished or
            // clipping turned it uphill): shrink without evaluating.
            let descends = dphi < 0.0;
            if !descends {
                a *= 0.5;
                continue;
            }
            out.evals += 1;
            match problem.cost(&xt) {
                Ok(ft) if ft.is_finite() => {
                    if ft <= f + C1 * dphi {
                        let gt = problem.gradient(&xt).map_err(|e| {
                            e.context(
                                "ProjectedLbfgs: gradient evaluation failed at a point whose \
                                 cost evaluated fine",
                            )
                        })?;
                        if gt.len() != x.len() {
                            return Err(invalid(format!(
                                "ProjectedLbfgs: gradient has {} components but the parameter \
                                 has {}",
                                gt.len(),
                                x.len()
                            )));
                        }
                        if gt.iter().all(|v| v.is_finite()) {
                            out.accepted = Some((xt, ft, gt, a));
                            return Ok(out);
                        }
                        out.failed_evals += 1;
                        out.last_error = Some("non-finite gradient".to_string());
                        a *= 0.5;
                    } else {
                        // Quadratic model through J(x), the chord slope and J(x(a)), in units of
                        // the current trial; its minimizer, clamped to [0.1, 0.5].
                        let curv = 2.0 * (ft - f - dphi);
                        let ratio = if curv > 0.0 {
                            (-dphi / curv).clamp(0.1, 0.5)
                        } else {
                            0.5
                        };
                        a *= ratio;
                    }
                }
                Ok(ft) => {
                    out.failed_evals += 1;
                    out.last_error = Some(format!("non-finite cost {ft}"));
                    a *= 0.5;
                }
                Err(e) => {
                    // a stop the caller asked for is no region to backtrack from
                    if matches!(
                        e.downcast_ref::<crate::Tg1dError>(),
                        Some(crate::Tg1dError::Interrupted)
                    ) {
                        return Err(e);
                    }
                    out.failed_evals += 1;
                    out.last_error = Some(e.to_string());
                    a *= 0.5;
                }
            }
        }
        Ok(out)
    }

    /// Initial trial step for a steepest-descent direction: at most 1 in inf-norm.
    fn sd_step(d: &[f64]) -> f64 {
        let dn = inf_norm(d);
        if dn > 1.0 {
            1.0 / dn
        } else {
            1.0
        }
    }
}

impl<O> Solver<O, ProjectedLbfgsState> for ProjectedLbfgs
where
    O: CostFunction<Param = Vec<f64>, Output = f64>
        + Gradient<Param = Vec<f64>, Gradient = Vec<f64>>,
{
    fn name(&self) -> &str {
        "Projected L-BFGS"
    }

    fn init(
        &mut self,
        problem: &mut Problem<O>,
        mut state: ProjectedLbfgsState,
    ) -> Result<(ProjectedLbfgsState, Option<KV>), Error> {
        validate_bounds(&self.lower, &self.upper)?;
        let x0 = state.take_param().ok_or_else(|| -> Error {
            ArgminError::NotInitialized {
                text: "ProjectedLbfgs: no start point; provide one with \
                       `Executor::configure(|state| state.param(x0))`"
                    .to_string(),
            }
            .into()
        })?;
        let n = self.lower.len();
        if x0.len() != n {
            return Err(invalid(format!(
                "ProjectedLbfgs: start point has {} components but the bounds have {n}; give \
                 one lower and one upper bound per parameter",
                x0.len()
            )));
        }
        for (i, ((&xi, &lo), &hi)) in x0.iter().zip(&self.lower).zip(&self.upper).enumerate() {
            if xi.is_nan() || xi < lo || xi > hi {
                return Err(invalid(format!(
                    "ProjectedLbfgs: start point component {i} = {xi} lies outside its bounds \
                     [{lo}, {hi}]; move the start point inside the box (it is not projected \
                     automatically) or widen the bounds"
                )));
            }
        }
        let f0 = problem
            .cost(&x0)
            .map_err(|e| e.context("ProjectedLbfgs: cost evaluation at the start point failed"))?;
        if !f0.is_finite() {
            return Err(invalid(format!(
                "ProjectedLbfgs: cost at the start point is {f0}; the start point must give a \
                 finite cost"
            )));
        }
        let g0 = problem.gradient(&x0).map_err(|e| {
            e.context("ProjectedLbfgs: gradient evaluation at the start point failed")
        })?;
        if g0.len() != n {
            return Err(invalid(format!(
                "ProjectedLbfgs: gradient has {} components but the parameter has {n}",
                g0.len()
            )));
        }
        if let Some(i) = g0.iter().position(|v| !v.is_finite()) {
            return Err(invalid(format!(
                "ProjectedLbfgs: gradient component {i} at the start point is {}; the start \
                 point must give a finite gradient",
                g0[i]
            )));
        }
        self.s.clear();
        self.y.clear();
        self.skipped_updates = 0;
        self.memory_resets = 0;
        self.termination = None;
        self.record_point(&x0, &g0);
        let kv = argmin::kv!(
            "J" => f0;
            "pg_norm" => self.pg_norm;
            "n_active" => self.n_active();
        );
        Ok((state.param(x0).cost(f0).gradient(g0), Some(kv)))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<O>,
        mut state: ProjectedLbfgsState,
    ) -> Result<(ProjectedLbfgsState, Option<KV>), Error> {
        let missing = |what: &str| -> Error {
            ArgminError::PotentialBug {
                text: format!("ProjectedLbfgs: {what} missing from the state"),
            }
            .into()
        };
        let x = state
            .get_param()
            .ok_or_else(|| missing("parameter"))?
            .clone();
        let mut g = state
            .get_gradient()
            .ok_or_else(|| missing("gradient"))?
            .clone();
        let mut f = state.get_cost();
        if self
            .refresh_flag
            .as_ref()
            .is_some_and(|r| r.swap(false, Ordering::SeqCst))
        {
            f = problem
                .cost(&x)
                .map_err(|e| e.context("ProjectedLbfgs: cost after the objective changed"))?;
            g = problem
                .gradient(&x)
                .map_err(|e| e.context("ProjectedLbfgs: gradient after the objective changed"))?;
            if !f.is_finite() || g.iter().any(|v| !v.is_finite()) {
                return Err(invalid(format!(
                    "ProjectedLbfgs: the changed objective is not finite at the current point \
                     (cost {f})"
                )));
            }
            // (so that the ftol test compares two values of the same function)
            state = state.cost(f);
        }

        self.record_point(&x, &g);
        let free: Vec<bool> = self.active.iter().map(|&a| a == 0).collect();
        let sd_dir: Vec<f64> = g
            .iter()
            .zip(&free)
            .map(|(&gi, &fr)| if fr { -gi } else { 0.0 })
            .collect();

        let (mut d, mut steepest) = self.direction(&g, &free);
        let gd = dot(&g, &d);
        let descent = gd < 0.0 && d.iter().all(|v| v.is_finite());
        if !steepest && !descent {
            self.reset_memory();
            d = sd_dir.clone();
            steepest = true;
        }
        let a0 = if steepest { Self::sd_step(&d) } else { 1.0 };
        let mut ls = self.line_search(problem, &x, f, &g, &d, a0)?;
        let mut trials = ls.trials;
        let mut failed_evals = ls.failed_evals;
        let mut evals = ls.evals;
        if ls.accepted.is_none() && !steepest {
            self.reset_memory();
            let retry = self.line_search(problem, &x, f, &g, &sd_dir, Self::sd_step(&sd_dir))?;
            trials += retry.trials;
            failed_evals += retry.failed_evals;
            evals += retry.evals;
            let last_error = retry.last_error.or(ls.last_error);
            ls = LineSearchOutcome {
                last_error,
                ..retry
            };
        }

        let Some((x_new, f_new, g_new, step)) = ls.accepted else {
            let t = Termination::LineSearchFailed {
                trials,
                last_error: ls.last_error,
            };
            let text = t.to_string();
            self.termination = Some(t);
            let kv = argmin::kv!(
                "J" => f;
                "pg_norm" => self.pg_norm;
                "step" => 0.0;
                "step_norm" => 0.0;
                "n_active" => self.n_active();
                "ls_trials" => trials;
                "skipped_updates" => self.skipped_updates;
                "failed_evals" => failed_evals;
                "ls_evals" => evals;
                "memory_resets" => self.memory_resets;
            );
            return Ok((
                state.terminate_with(TerminationReason::SolverExit(text)),
                Some(kv),
            ));
        };

        let s: Vec<f64> = x_new.iter().zip(&x).map(|(a, b)| a - b).collect();
        let step_norm = inf_norm(&s);
        let y: Vec<f64> = g_new.iter().zip(&g).map(|(a, b)| a - b).collect();
        if dot(&s, &y) > CURVATURE_EPS * dot(&y, &y) {
            if self.s.len() >= self.maxcor {
                self.s.pop_front();
                self.y.pop_front();
            }
            self.s.push_back(s);
            self.y.push_back(y);
        } else {
            self.skipped_updates += 1;
        }

        self.record_point(&x_new, &g_new);
        let kv = argmin::kv!(
            "J" => f_new;
            "pg_norm" => self.pg_norm;
            "step" => step;
            "step_norm" => step_norm;
            "n_active" => self.n_active();
            "ls_trials" => trials;
            "skipped_updates" => self.skipped_updates;
            "failed_evals" => failed_evals;
                "ls_evals" => evals;
            "memory_resets" => self.memory_resets;
        );
        Ok((state.param(x_new).cost(f_new).gradient(g_new), Some(kv)))
    }

    fn terminate(&mut self, state: &ProjectedLbfgsState) -> TerminationStatus {
        let mut end = None;
        if let (Some(x), Some(g)) = (state.get_param(), state.get_gradient()) {
            self.record_point(x, g);
            if self.pg_norm <= self.gtol {
                end = Some(Termination::Gtol {
                    pg_norm: self.pg_norm,
                    gtol: self.gtol,
                });
            }
        }
        let (f_prev, f_cur) = (state.get_prev_cost(), state.get_cost());
        if end.is_none() && state.get_iter() > 0 && f_prev.is_finite() && f_cur.is_finite() {
            let scale = f_prev.abs().max(f_cur.abs()).max(1.0);
            let reduction = (f_prev - f_cur) / scale;
            if reduction <= self.ftol {
                end = Some(Termination::Ftol {
                    reduction,
                    ftol: self.ftol,
                });
            }
        }
        if end.is_none()
            && self
                .stop_flag
                .as_ref()
                .is_some_and(|flag| flag.load(Ordering::SeqCst))
        {
            end = Some(Termination::Stopped);
        }
        match end {
            Some(t) => {
                let text = t.to_string();
                self.termination = Some(t);
                TerminationStatus::Terminated(TerminationReason::SolverExit(text))
            }
            None => TerminationStatus::NotTerminated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use argmin::core::observers::{Observe, ObserverMode};
    use argmin::core::{Executor, OptimizationResult};
    use std::sync::Mutex;

    type Res<O> = OptimizationResult<O, ProjectedLbfgs, ProjectedLbfgsState>;

    /// n-D Rosenbrock.
    #[derive(Clone)]
    struct Rosenbrock;

    fn rosen(x: &[f64]) -> f64 {
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum()
    }

    fn rosen_grad(x: &[f64]) -> Vec<f64> {
        let mut g = vec![0.0; x.len()];
        for i in 0..x.len() - 1 {
            let t = x[i + 1] - x[i] * x[i];
            g[i] += -400.0 * x[i] * t - 2.0 * (1.0 - x[i]);
            g[i + 1] += 200.0 * t;
        }
        g
    }

    impl CostFunction for Rosenbrock {
        type Param = Vec<f64>;
        type Output = f64;
        fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
            Ok(rosen(x))
        }
    }

    impl Gradient for Rosenbrock {
        type Param = Vec<f64>;
        type Gradient = Vec<f64>;
        fn gradient(&self, x: &Vec<f64>) -> Result<Vec<f64>, Error> {
            Ok(rosen_grad(x))
        }
    }

    /// Wrapper that panics if evaluated outside the box.
    struct InBox<O> {
        inner: O,
        lower: Vec<f64>,
        upper: Vec<f64>,
    }

    impl<O> InBox<O> {
        fn new(inner: O, lower: &[f64], upper: &[f64]) -> Self {
            InBox {
                inner,
                lower: lower.to_vec(),
                upper: upper.to_vec(),
            }
        }

        fn check(&self, x: &[f64]) {
            for (i, &xi) in x.iter().enumerate() {
                assert!(
                    xi >= self.lower[i] && xi <= self.upper[i],
                    "evaluated outside the box: x[{i}] = {xi} not in [{}, {}]",
                    self.lower[i],
                    self.upper[i]
                );
            }
        }
    }

    impl<O: CostFunction<Param = Vec<f64>, Output = f64>> CostFunction for InBox<O> {
        type Param = Vec<f64>;
        type Output = f64;
        fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
            self.check(x);
            self.inner.cost(x)
        }
    }

    impl<O: Gradient<Param = Vec<f64>, Gradient = Vec<f64>>> Gradient for InBox<O> {
        type Param = Vec<f64>;
        type Gradient = Vec<f64>;
        fn gradient(&self, x: &Vec<f64>) -> Result<Vec<f64>, Error> {
            self.check(x);
            self.inner.gradient(x)
        }
    }

    /// Separable quadratic sum_i (x_i - c_i)^2 whose evaluation fails (Err, or NaN when
    /// `nan` is set) where x_0 > `fail_above`.
    struct Quadratic {
        center: Vec<f64>,
        fail_above: f64,
        nan: bool,
    }

    impl CostFunction for Quadratic {
        type Param = Vec<f64>;
        type Output = f64;
        fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
            if x[0] > self.fail_above {
                if self.nan {
                    return Ok(f64::NAN);
                }
                return Err(invalid(format!("unstable at x0 = {}", x[0])));
            }
            Ok(x.iter()
                .zip(&self.center)
                .map(|(a, c)| (a - c).powi(2))
                .sum())
        }
    }

    impl Gradient for Quadratic {
        type Param = Vec<f64>;
        type Gradient = Vec<f64>;
        fn gradient(&self, x: &Vec<f64>) -> Result<Vec<f64>, Error> {
            assert!(
                x[0] <= self.fail_above,
                "gradient asked at a rejected point"
            );
            Ok(x.iter()
                .zip(&self.center)
                .map(|(a, c)| 2.0 * (a - c))
                .collect())
        }
    }

    fn quadratic(center: Vec<f64>) -> Quadratic {
        Quadratic {
            center,
            fail_above: f64::INFINITY,
            nan: false,
        }
    }

    /// Observer that stores every iteration's KV and raises a flag after `stop_after` iterations.
    #[derive(Default)]
    struct Recorder {
        kvs: Arc<Mutex<Vec<KV>>>,
        flag: Option<(Arc<AtomicBool>, u64)>,
    }

    impl Observe<ProjectedLbfgsState> for Recorder {
        fn observe_iter(&mut self, state: &ProjectedLbfgsState, kv: &KV) -> Result<(), Error> {
            self.kvs.lock().unwrap().push(kv.clone());
            if let Some((flag, n)) = &self.flag {
                if state.get_iter() + 1 >= *n {
                    flag.store(true, Ordering::SeqCst);
                }
            }
            Ok(())
        }
    }

    fn run<O>(problem: O, solver: ProjectedLbfgs, x0: Vec<f64>) -> Result<Res<O>, Error>
    where
        O: CostFunction<Param = Vec<f64>, Output = f64>
            + Gradient<Param = Vec<f64>, Gradient = Vec<f64>>,
    {
        Executor::new(problem, solver)
            .configure(|s| s.param(x0).max_iters(1000))
            .run()
    }

    fn reason<O>(res: &Res<O>) -> String {
        res.state()
            .get_termination_reason()
            .map(|r| r.text().to_string())
            .unwrap_or_default()
    }

    /// The name of the typed termination (argmin's limits included).
    fn kind<O>(res: &Res<O>) -> &'static str {
        let t = Termination::from_argmin(
            res.solver().termination(),
            res.state().get_termination_reason(),
            res.state().get_max_iters(),
        );
        // the text argmin carries is the typed ending's message
        if let Some(TerminationReason::SolverExit(text)) = res.state().get_termination_reason() {
            assert_eq!(text, &t.to_string());
        }
        t.name()
    }

    fn param<O>(res: &Res<O>) -> Vec<f64> {
        res.state().get_param().unwrap().clone()
    }

    fn counts<O>(res: &Res<O>) -> (u64, u64) {
        let c = &res.problem().counts;
        (
            c.get("cost_count").copied().unwrap_or(0),
            c.get("gradient_count").copied().unwrap_or(0),
        )
    }

    /// Checks KKT at the final point against the solver's own report and an independent
    /// computation; returns the independent active set.
    fn check_kkt(x: &[f64], g: &[f64], lo: &[f64], hi: &[f64], tol: f64) -> Vec<i8> {
        let mut active = vec![0i8; x.len()];
        for i in 0..x.len() {
            assert!(x[i] >= lo[i] && x[i] <= hi[i]);
            if x[i] == lo[i] && g[i] > 0.0 {
                active[i] = -1;
            } else if x[i] == hi[i] && g[i] < 0.0 {
                active[i] = 1;
            } else {
                assert!(g[i].abs() <= tol, "KKT violated at {i}: g = {}", g[i]);
            }
        }
        active
    }

    #[test]
    fn rosenbrock_2d_unconstrained() {
        let solver = ProjectedLbfgs::new(vec![-1e10; 2], vec![1e10; 2])
            .unwrap()
            .with_gtol(1e-8)
            .unwrap()
            .with_ftol(0.0)
            .unwrap();
        let res = run(Rosenbrock, solver, vec![-1.2, 1.0]).unwrap();
        let x = param(&res);
        let (nfev, njev) = counts(&res);
        println!(
            "2-D Rosenbrock: {} iterations, nfev {nfev}, njev {njev}, reason '{}', x = {x:?}",
            res.state().get_iter(),
            reason(&res)
        );
        assert_eq!(kind(&res), "gtol");
        assert!(res.solver().termination().unwrap().is_converged());
        for xi in &x {
            assert!((xi - 1.0).abs() < 1e-7, "{x:?}");
        }
        assert!(res.state().get_iter() < 100);
        assert!(res.solver().projected_gradient_norm() <= 1e-8);
        assert_eq!(res.solver().active_bounds(), vec![0, 0]);
        assert!(njev <= nfev && nfev > 0);
        assert_eq!(njev, res.state().get_iter() + 1);
    }

    #[test]
    fn rosenbrock_10d_unconstrained() {
        let solver = ProjectedLbfgs::new(vec![-1e10; 10], vec![1e10; 10])
            .unwrap()
            .with_gtol(1e-8)
            .unwrap()
            .with_ftol(0.0)
            .unwrap();
        let x0: Vec<f64> = (0..10)
            .map(|i| if i % 2 == 0 { -1.2 } else { 1.0 })
            .collect();
        let res = run(Rosenbrock, solver, x0).unwrap();
        let x = param(&res);
        let (nfev, njev) = counts(&res);
        println!(
            "10-D Rosenbrock: {} iterations, nfev {nfev}, njev {njev}, reason '{}'",
            res.state().get_iter(),
            reason(&res)
        );
        assert_eq!(kind(&res), "gtol");
        for xi in &x {
            assert!((xi - 1.0).abs() < 1e-6, "{x:?}");
        }
        assert!(res.state().get_iter() < 200);
    }

    #[test]
    fn rosenbrock_2d_bounded() {
        let (lo, hi) = (vec![-2.0, -2.0], vec![0.5, 2.0]);
        let solver = ProjectedLbfgs::new(lo.clone(), hi.clone())
            .unwrap()
            .with_gtol(1e-10)
            .unwrap()
            .with_ftol(0.0)
            .unwrap();
        let problem = InBox::new(Rosenbrock, &lo, &hi);
        let res = run(problem, solver, vec![-1.2, 1.0]).unwrap();
        let x = param(&res);
        let g = rosen_grad(&x);
        println!(
            "bounded 2-D Rosenbrock: {} iterations, reason '{}', x = {x:?}, g = {g:?}",
            res.state().get_iter(),
            reason(&res)
        );
        assert_eq!(kind(&res), "gtol");
        assert_eq!(x[0], 0.5);
        assert!((x[1] - 0.25).abs() < 1e-9);
        assert!(g[0] < 0.0);
        let active = check_kkt(&x, &g, &lo, &hi, 1e-8);
        assert_eq!(active, vec![1, 0]);
        assert_eq!(res.solver().active_bounds(), active);
        assert!(res.solver().projected_gradient_norm() <= 1e-10);
        let pg = res.solver().projected_gradient(&x, &g);
        assert_eq!(pg[0], 0.0);
    }

    #[test]
    fn rosenbrock_10d_bounded_lower_and_upper_active() {
        let mut lo = vec![-2.0; 10];
        let mut hi = vec![2.0; 10];
        hi[2] = 0.5;
        lo[6] = 1.5;
        hi[8] = 0.8;
        let x0: Vec<f64> = (0..10)
            .map(|i| if i % 2 == 0 { -1.2 } else { 1.0 })
            .zip(lo.iter().zip(&hi))
            .map(|(v, (&l, &h))| f64::clamp(v, l, h))
            .collect();
        let solver = ProjectedLbfgs::new(lo.clone(), hi.clone())
            .unwrap()
            .with_gtol(1e-5)
            .unwrap()
            .with_ftol(0.0)
            .unwrap();
        let problem = InBox::new(Rosenbrock, &lo, &hi);
        let res = run(problem, solver, x0).unwrap();
        let x = param(&res);
        let g = rosen_grad(&x);
        println!(
            "bounded 10-D Rosenbrock: {} iterations, reason '{}', J = {}, pg = {:e}, x = {x:?}",
            res.state().get_iter(),
            reason(&res),
            res.state().get_cost(),
            res.solver().projected_gradient_norm()
        );
        assert_eq!(kind(&res), "gtol");
        let active = check_kkt(&x, &g, &lo, &hi, 1e-5);
        let mut expected = vec![0i8; 10];
        expected[6] = -1;
        expected[8] = 1;
        assert_eq!(active, expected);
        assert_eq!(res.solver().active_bounds(), expected);
        // scipy L-BFGS-B (gtol 1e-12) from the same start point.
        let reference = [
            0.7056157206536349,
            0.4958075353298745,
            0.23863690491707776,
            0.02593426762439054,
            -0.7850438782003988,
            1.1280913363674758,
            1.5,
            1.1357529240891309,
            0.8,
            0.64,
        ];
        let err = x
            .iter()
            .zip(&reference)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        println!("max |x - x_scipy| = {err:e}");
        assert!(err < 1e-6, "{x:?}");
        assert!((res.state().get_cost() - 246.74083535267616).abs() < 1e-9);
    }

    #[test]
    fn quadratic_1d_ends_at_lower_bound() {
        let (lo, hi) = (vec![1.0], vec![3.0]);
        let solver = ProjectedLbfgs::new(lo.clone(), hi.clone()).unwrap();
        let res = run(
            InBox::new(quadratic(vec![0.0]), &lo, &hi),
            solver,
            vec![2.5],
        )
        .unwrap();
        assert_eq!(param(&res), vec![1.0]);
        assert_eq!(res.solver().active_bounds(), vec![-1]);
        assert_eq!(res.solver().projected_gradient_norm(), 0.0);
        assert_eq!(kind(&res), "gtol");
    }

    #[test]
    fn start_on_the_bound_is_accepted() {
        let (lo, hi) = (vec![1.0, -1.0], vec![3.0, 1.0]);
        let solver = ProjectedLbfgs::new(lo.clone(), hi.clone()).unwrap();
        let problem = InBox::new(quadratic(vec![0.0, 2.0]), &lo, &hi);
        let res = run(problem, solver, vec![1.0, 1.0]).unwrap();
        assert_eq!(param(&res), vec![1.0, 1.0]);
        assert_eq!(res.solver().active_bounds(), vec![-1, 1]);
        assert_eq!(res.state().get_iter(), 0);
    }

    #[test]
    fn err_region_is_backtracked() {
        for nan in [false, true] {
            let (lo, hi) = (vec![-2.0, -2.0], vec![2.0, 2.0]);
            let problem = Quadratic {
                center: vec![1.0, 0.5],
                fail_above: 0.8,
                nan,
            };
            let solver = ProjectedLbfgs::new(lo.clone(), hi.clone()).unwrap();
            let kvs = Arc::new(Mutex::new(Vec::new()));
            let rec = Recorder {
                kvs: kvs.clone(),
                flag: None,
            };
            let res = Executor::new(InBox::new(problem, &lo, &hi), solver)
                .configure(|s| s.param(vec![0.0, 0.0]).max_iters(200))
                .add_observer(rec, ObserverMode::Always)
                .run()
                .unwrap();
            let x = param(&res);
            let failed: u64 = kvs
                .lock()
                .unwrap()
                .iter()
                .map(|kv| kv.get("failed_evals").unwrap().get_uint().unwrap())
                .sum();
            println!(
                "err region (nan = {nan}): {} iterations, reason '{}', x = {x:?}, failed \
                 evaluations {failed}",
                res.state().get_iter(),
                reason(&res)
            );
            assert!(x[0] <= 0.8);
            assert!(x[0] > 0.79, "{x:?}");
            assert!(res.state().get_cost() < 1.25);
            assert!(failed > 0);
            assert!(res.state().get_cost().is_finite());
        }
    }

    #[test]
    fn line_search_failure_is_a_termination_not_an_error() {
        /// Cost fails everywhere except at the start point.
        struct OnlyStart;
        impl CostFunction for OnlyStart {
            type Param = Vec<f64>;
            type Output = f64;
            fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
                if x[0] == 0.0 {
                    Ok(1.0)
                } else {
                    Err(invalid("forward model diverged".to_string()))
                }
            }
        }
        impl Gradient for OnlyStart {
            type Param = Vec<f64>;
            type Gradient = Vec<f64>;
            fn gradient(&self, _x: &Vec<f64>) -> Result<Vec<f64>, Error> {
                Ok(vec![1.0])
            }
        }
        let solver = ProjectedLbfgs::new(vec![-1.0], vec![1.0])
            .unwrap()
            .with_maxls(5)
            .unwrap();
        let res = run(OnlyStart, solver, vec![0.0]).unwrap();
        let r = reason(&res);
        println!("{r}");
        assert!(r.starts_with("line search failed"), "{r}");
        assert_eq!(kind(&res), "line_search_failed");
        assert!(r.contains("forward model diverged"), "{r}");
        assert!(!res.solver().termination().unwrap().is_converged());
        assert_eq!(param(&res), vec![0.0]);
        assert_eq!(res.state().get_cost(), 1.0);
        assert_eq!(counts(&res).0, 1 + 5);
    }

    #[test]
    fn start_outside_bounds_is_an_error() {
        let solver = ProjectedLbfgs::new(vec![0.0, 0.0, 0.0], vec![1.0, 1.0, 1.0]).unwrap();
        let err = run(quadratic(vec![0.0; 3]), solver, vec![0.5, 1.5, 2.0])
            .err()
            .unwrap()
            .to_string();
        println!("{err}");
        assert!(err.contains("component 1"), "{err}");
        assert!(err.contains("1.5"), "{err}");
        assert!(err.contains("[0, 1]"), "{err}");

        let solver = ProjectedLbfgs::new(vec![0.0], vec![1.0]).unwrap();
        let err = run(quadratic(vec![0.0]), solver, vec![0.0, 0.0])
            .err()
            .unwrap();
        assert!(err.to_string().contains("2 components"), "{err}");

        let solver = ProjectedLbfgs::new(vec![0.0], vec![1.0]).unwrap();
        let err = run(quadratic(vec![0.0]), solver, vec![f64::NAN])
            .err()
            .unwrap();
        assert!(err.to_string().contains("component 0"), "{err}");

        let solver = ProjectedLbfgs::new(vec![0.0], vec![1.0]).unwrap();
        let err = Executor::new(quadratic(vec![0.0]), solver)
            .run()
            .err()
            .unwrap();
        assert!(err.to_string().contains("start point"), "{err}");
    }

    #[test]
    fn invalid_bounds_and_options_are_errors() {
        let err = ProjectedLbfgs::new(vec![0.0, 2.0], vec![1.0, 1.0])
            .err()
            .unwrap()
            .to_string();
        println!("{err}");
        assert!(err.contains("component 1"), "{err}");
        assert!(err.contains('2') && err.contains('1'), "{err}");
        assert!(ProjectedLbfgs::new(vec![0.0], vec![1.0, 2.0]).is_err());
        assert!(ProjectedLbfgs::new(vec![f64::NAN], vec![1.0]).is_err());
        assert!(ProjectedLbfgs::new(vec![f64::INFINITY], vec![f64::INFINITY]).is_err());
        assert!(ProjectedLbfgs::new(vec![f64::NEG_INFINITY], vec![f64::INFINITY]).is_ok());
        assert!(ProjectedLbfgs::new(vec![1.0], vec![1.0]).is_ok());
        let s = || ProjectedLbfgs::new(vec![0.0], vec![1.0]).unwrap();
        assert!(s().with_maxcor(0).is_err());
        assert!(s().with_maxls(0).is_err());
        assert!(s().with_gtol(-1.0).is_err());
        assert!(s().with_gtol(f64::NAN).is_err());
        assert!(s().with_ftol(-1.0).is_err());
        assert!(s().with_ftol(f64::NAN).is_err());
        assert!(s().with_maxcor(3).unwrap().with_gtol(0.0).is_ok());
    }

    #[test]
    fn ftol_termination() {
        let solver = ProjectedLbfgs::new(vec![-5.0; 2], vec![5.0; 2])
            .unwrap()
            .with_gtol(0.0)
            .unwrap()
            .with_ftol(1e-3)
            .unwrap();
        let res = run(Rosenbrock, solver, vec![-1.2, 1.0]).unwrap();
        println!(
            "ftol 1e-3: {} iterations, J = {}",
            res.state().get_iter(),
            res.state().get_cost()
        );
        assert_eq!(kind(&res), "ftol");
        assert!(res.solver().termination().unwrap().is_converged());
        let (fp, fc) = (res.state().get_prev_cost(), res.state().get_cost());
        assert!((fp - fc) / fp.abs().max(fc.abs()).max(1.0) <= 1e-3);
    }

    #[test]
    fn gtol_termination_with_default_options() {
        let solver = ProjectedLbfgs::new(vec![-5.0; 2], vec![5.0; 2]).unwrap();
        let res = run(quadratic(vec![1.0, -2.0]), solver, vec![0.0, 0.0]).unwrap();
        assert_eq!(kind(&res), "gtol");
        assert!(res.solver().projected_gradient_norm() <= 1e-5);
        let x = param(&res);
        assert!((x[0] - 1.0).abs() < 1e-5 && (x[1] + 2.0).abs() < 1e-5);
    }

    #[test]
    fn max_iters_is_argmins() {
        let solver = ProjectedLbfgs::new(vec![-5.0; 2], vec![5.0; 2]).unwrap();
        let res = Executor::new(Rosenbrock, solver)
            .configure(|s| s.param(vec![-1.2, 1.0]).max_iters(3))
            .run()
            .unwrap();
        assert_eq!(
            res.state().get_termination_reason(),
            Some(&TerminationReason::MaxItersReached)
        );
        assert_eq!(res.state().get_iter(), 3);
        assert_eq!(kind(&res), "max_iter");
        let t = Termination::from_argmin(
            res.solver().termination(),
            res.state().get_termination_reason(),
            3,
        );
        assert_eq!(t, Termination::MaxIter { max_iter: 3 });
        assert_eq!(t.status(), 1);
        assert!(t.to_string().contains("max_iter = 3"), "{t}");
    }

    /// `level + sum (x - c)^2 + (x - c)^4`, whose level rises by `jump` and whose centre moves at
    /// the `at`-th gradient
    /// (an objective that changed, as after a periodic restart), raising the refresh flag.
    struct Shifting {
        center: std::cell::RefCell<Vec<f64>>,
        level: std::cell::Cell<f64>,
        grads: std::cell::Cell<usize>,
        at: usize,
        jump: f64,
        flag: Arc<AtomicBool>,
    }

    impl CostFunction for Shifting {
        type Param = Vec<f64>;
        type Output = f64;
        fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
            let c = self.center.borrow();
            Ok(self.level.get()
                + x.iter()
                    .zip(c.iter())
                    .map(|(a, c)| (a - c).powi(2) + (a - c).powi(4))
                    .sum::<f64>())
        }
    }

    impl Gradient for Shifting {
        type Param = Vec<f64>;
        type Gradient = Vec<f64>;
        fn gradient(&self, x: &Vec<f64>) -> Result<Vec<f64>, Error> {
            let g = x
                .iter()
                .zip(self.center.borrow().iter())
                .map(|(a, c)| 2.0 * (a - c) + 4.0 * (a - c).powi(3))
                .collect();
            self.grads.set(self.grads.get() + 1);
            if self.grads.get() == self.at {
                self.level.set(self.level.get() + self.jump);
                self.center.borrow_mut()[0] += 0.3;
                self.flag.store(true, Ordering::SeqCst);
            }
            Ok(g)
        }
    }

    /// After the objective changed (refresh flag), the next iteration re-evaluates at its point:
    /// a rise of J at the change is not read as a failed reduction (the ftol test compares two
    /// values of one function), and the search ends at the new function's minimum.
    #[test]
    fn a_refresh_re_evaluates_and_the_search_goes_on() {
        let flag = Arc::new(AtomicBool::new(false));
        let obj = Shifting {
            center: std::cell::RefCell::new(vec![0.2, -0.4]),
            level: std::cell::Cell::new(0.0),
            grads: std::cell::Cell::new(0),
            at: 2,
            jump: 5.0,
            flag: flag.clone(),
        };
        let solver = ProjectedLbfgs::new(vec![-2.0, -2.0], vec![2.0, 2.0])
            .unwrap()
            .with_ftol(0.0)
            .unwrap()
            .with_gtol(1e-10)
            .unwrap()
            .with_refresh_flag(flag.clone());
        let res = run(obj, solver, vec![1.5, 1.5]).unwrap();
        let x = param(&res);
        assert!(res.state().get_iter() > 2, "{}", reason(&res));
        assert!(
            (x[0] - 0.5).abs() < 1e-6 && (x[1] + 0.4).abs() < 1e-6,
            "{x:?} {}",
            reason(&res)
        );
        assert!(!flag.load(Ordering::SeqCst));
        // without the flag the solver never learns of the change: its line search compares the
        // new function's values with the old one's J and fails
        let obj2 = Shifting {
            center: std::cell::RefCell::new(vec![0.2, -0.4]),
            level: std::cell::Cell::new(0.0),
            grads: std::cell::Cell::new(0),
            at: 2,
            jump: 5.0,
            flag: Arc::new(AtomicBool::new(false)),
        };
        let plain = ProjectedLbfgs::new(vec![-2.0, -2.0], vec![2.0, 2.0])
            .unwrap()
            .with_ftol(0.0)
            .unwrap();
        let res2 = run(obj2, plain, vec![1.5, 1.5]).unwrap();
        assert_eq!(kind(&res2), "line_search_failed", "{}", reason(&res2));
    }

    #[test]
    fn stop_flag_keeps_final_state() {
        let flag = Arc::new(AtomicBool::new(false));
        let (lo, hi) = (vec![-2.0, -2.0], vec![0.5, 2.0]);
        let solver = ProjectedLbfgs::new(lo.clone(), hi.clone())
            .unwrap()
            .with_stop_flag(flag.clone());
        let kvs = Arc::new(Mutex::new(Vec::new()));
        let rec = Recorder {
            kvs: kvs.clone(),
            flag: Some((flag.clone(), 3)),
        };
        let res = Executor::new(InBox::new(Rosenbrock, &lo, &hi), solver)
            .configure(|s| s.param(vec![-1.2, 1.0]).max_iters(1000))
            .add_observer(rec, ObserverMode::Always)
            .run()
            .unwrap();
        assert_eq!(kind(&res), "stopped");
        assert_eq!(res.state().get_iter(), 3);
        let x = param(&res);
        let last = kvs.lock().unwrap().last().unwrap().clone();
        assert_eq!(
            last.get("J").unwrap().get_float().unwrap(),
            res.state().get_cost()
        );
        assert_eq!(rosen(&x), res.state().get_cost());
        assert!(res.state().get_cost() < rosen(&[-1.2, 1.0]));
        assert!(!res.solver().termination().unwrap().is_converged());

        // Raised before the run: no iteration, the start point is the final state.
        let solver = ProjectedLbfgs::new(lo, hi).unwrap().with_stop_flag(flag);
        let res = run(Rosenbrock, solver, vec![-1.2, 1.0]).unwrap();
        assert_eq!(kind(&res), "stopped");
        assert_eq!(res.state().get_iter(), 0);
        assert_eq!(param(&res), vec![-1.2, 1.0]);
    }

    #[test]
    fn telemetry_keys_every_iteration() {
        let kvs = Arc::new(Mutex::new(Vec::new()));
        let rec = Recorder {
            kvs: kvs.clone(),
            flag: None,
        };
        let (lo, hi) = (vec![-2.0, -2.0], vec![0.5, 2.0]);
        let solver = ProjectedLbfgs::new(lo, hi).unwrap();
        let res = Executor::new(Rosenbrock, solver)
            .configure(|s| s.param(vec![-1.2, 1.0]).max_iters(1000))
            .add_observer(rec, ObserverMode::Always)
            .run()
            .unwrap();
        let kvs = kvs.lock().unwrap();
        assert_eq!(kvs.len() as u64, res.state().get_iter());
        for kv in kvs.iter() {
            for key in ["J", "pg_norm", "step"] {
                assert!(kv.get(key).unwrap().get_float().is_some(), "{key}");
            }
            for key in ["n_active", "ls_trials", "skipped_updates"] {
                assert!(kv.get(key).unwrap().get_uint().is_some(), "{key}");
            }
            assert!(kv.get("ls_trials").unwrap().get_uint().unwrap() >= 1);
        }
        let last = kvs.last().unwrap();
        assert_eq!(last.get("n_active").unwrap().get_uint(), Some(1));
        assert_eq!(
            last.get("pg_norm").unwrap().get_float().unwrap(),
            res.solver().projected_gradient_norm()
        );
    }

    #[test]
    fn curvature_safeguard_skips_updates() {
        /// J(x) = -x: zero curvature, so every pair fails `s·y > eps y·y`.
        struct Linear;
        impl CostFunction for Linear {
            type Param = Vec<f64>;
            type Output = f64;
            fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
                Ok(-x[0])
            }
        }
        impl Gradient for Linear {
            type Param = Vec<f64>;
            type Gradient = Vec<f64>;
            fn gradient(&self, _x: &Vec<f64>) -> Result<Vec<f64>, Error> {
                Ok(vec![-1.0])
            }
        }
        let (lo, hi) = (vec![0.0], vec![10.0]);
        let solver = ProjectedLbfgs::new(lo.clone(), hi.clone())
            .unwrap()
            .with_ftol(0.0)
            .unwrap();
        let res = run(InBox::new(Linear, &lo, &hi), solver, vec![0.0]).unwrap();
        assert_eq!(param(&res), vec![10.0]);
        assert_eq!(res.solver().active_bounds(), vec![1]);
        assert_eq!(kind(&res), "gtol");
        assert_eq!(res.solver().skipped_updates(), res.state().get_iter());
        assert!(res.state().get_iter() >= 1);
    }

    #[test]
    fn fixed_component_stays_fixed() {
        let (lo, hi) = (vec![0.3, -5.0], vec![0.3, 5.0]);
        let solver = ProjectedLbfgs::new(lo.clone(), hi.clone()).unwrap();
        let problem = InBox::new(quadratic(vec![1.0, 2.0]), &lo, &hi);
        let res = run(problem, solver, vec![0.3, 0.0]).unwrap();
        let x = param(&res);
        assert_eq!(x[0], 0.3);
        assert!((x[1] - 2.0).abs() < 1e-5);
        assert_eq!(res.solver().active_bounds(), vec![1, 0]);
    }
}
