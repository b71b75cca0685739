//! The gradient through the periodic state (docs/model.md §9, "The gradient through the
//! periodic state"). The misfit `J(x, theta)` of one cycle from the start state `x`, at the
//! periodic state `x*(theta) = Phi(x*(theta), theta)` of the cycle map `Phi`, has the total
//! derivative (implicit function theorem)
//!
//! ```text
//! dJ/dtheta = J_theta + Phi_theta^T mu,   mu = J_x + Phi_x^T mu
//! ```
//!
//! One backward sweep of the cycle with the misfit and the terminal adjoint `mu` (the adjoint
//! of the final state, [`GradientRun::set_terminal_adjoint`]) gives both sides at once: in its
//! initial-state entries `F(mu) = J_x + Phi_x^T mu`, in the others `J_theta + Phi_theta^T mu`. The
//! fixed point `mu = F(mu)` is linear with the contraction of the forward cycles (its transpose):
//! sweeps from `mu = 0` (the one-cycle gradient) mixed by Anderson ([`crate::forward::anderson`],
//! the dual weights of the periodic driver's) until `|| F(mu) - mu || <= rtol || F(mu) ||`. The
//! sweep from `mu = 0` is the plain gradient of the cycle; `k` sweeps without mixing are the
//! gradient through `k` cycles from the periodic state.

use super::driver::GradientRun;
use super::{InputVector, TangentRun};
use crate::error::{Result, Tg1dError};
use crate::forward::anderson::{weighted_norm, Anderson};
use crate::forward::periodic::{flatten, state_weights, unflatten};
use crate::network::NetProblem;
use crate::observe::{Misfit, Observations};
use serde::{Deserialize, Serialize};

/// Options of [`gradient_network_periodic`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PeriodicGradientOptions {
    /// stop when `|| F(mu) - mu || <= rtol || F(mu) ||` (dual weights)
    pub rtol: f64,
    /// at most this many backward sweeps (each a forward and a backward run of one cycle)
    pub max_sweeps: usize,
    /// Anderson's memory (0: plain sweeps, the gradient through as many cycles)
    pub anderson: usize,
}

impl Default for PeriodicGradientOptions {
    fn default() -> Self {
        PeriodicGradientOptions {
            rtol: 1e-8,
            max_sweeps: 30,
            anderson: 5,
        }
    }
}

impl PeriodicGradientOptions {
    /// Check the options.
    pub fn validate(&self) -> Result<()> {
        if !(self.rtol > 0.0 && self.rtol < 1.0) {
            return Err(Tg1dError::input(
                "rtol",
                format!("must be in (0, 1) (got {}); 1e-8 is the default", self.rtol),
            ));
        }
        if self.max_sweeps < 1 {
            return Err(Tg1dError::input("max_sweeps", "must be at least 1"));
        }
        if self.anderson > crate::forward::periodic::MAX_ANDERSON {
            return Err(Tg1dError::input(
                "anderson",
                format!(
                    "must be at most {} differences (got {})",
                    crate::forward::periodic::MAX_ANDERSON,
                    self.anderson
                ),
            ));
        }
        Ok(())
    }
}

/// A gradient run of `problem` with the `beta1` adjoints `beta1` asks for (None: every one).
fn new_run(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    budget: Option<usize>,
    beta1: Option<&[bool]>,
) -> Result<GradientRun> {
    let mut run = GradientRun::new_network(problem, obs, budget)?;
    if let Some(b) = beta1 {
        run.beta1_wanted(b)?;
    }
    Ok(run)
}

/// Every vessel's node count.
fn n_nodes_of(problem: &NetProblem) -> Vec<usize> {
    let net = problem.network();
    (0..net.len())
        .map(|v| net.vessel(v).mesh.n_nodes())
        .collect()
}

/// The residual `d = F(x) - x` of a fixed-point iterate and its size relative to `F(x)` in the
/// weights `w` (0 when `F(x) = 0`).
fn residual(w: &[f64], f: &[f64], x: &[f64]) -> (Vec<f64>, f64) {
    let d: Vec<f64> = f.iter().zip(x).map(|(f, x)| f - x).collect();
    let nf = weighted_norm(w, f);
    let res = if nf > 0.0 {
        weighted_norm(w, &d) / nf
    } else {
        0.0
    };
    (d, res)
}

/// The next iterate after `(x, F(x))` with residual `d`: `F(x)` plainly (`anderson = 0`), else
/// Anderson's mix with the pairs held.
fn next_iterate(
    anderson: usize,
    acc: &mut Anderson,
    x: Vec<f64>,
    f: Vec<f64>,
    d: Vec<f64>,
) -> Vec<f64> {
    if anderson == 0 {
        f
    } else {
        acc.push(x, d);
        acc.next()
    }
}

/// The outcome of [`gradient_network_periodic`].
#[derive(Clone, Debug)]
pub struct PeriodicGradient {
    /// J of the cycle
    pub misfit: Misfit,
    /// dJ/d(every input of every vessel) through the periodic state; the initial-state entries
    /// are zero (the start state is not an input: it follows from the others)
    pub grads: Vec<InputVector>,
    /// the adjoint of the start state `mu` of the last sweep, per vessel (area, flux)
    pub mu: Vec<(Vec<f64>, Vec<f64>)>,
    /// backward sweeps run
    pub sweeps: usize,
    /// per sweep, `|| F(mu) - mu || / || F(mu) ||`
    pub residuals: Vec<f64>,
    /// the last residual is below `rtol`
    pub converged: bool,
}

/// The gradient of the misfit of one cycle of `problem` through its periodic state (see the
/// module docs). `problem` is one cycle from the periodic state of its own parameters (from
/// [`crate::forward::periodic::run_network_to_periodic`]: `run.next_problem()`); the gradient
/// is exact to the extent that its start state is periodic. `beta1`: the vessels whose `beta1`
/// adjoint is wanted (None: every one).
pub fn gradient_network_periodic(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    budget: Option<usize>,
    beta1: Option<&[bool]>,
    opts: &PeriodicGradientOptions,
) -> Result<PeriodicGradient> {
    opts.validate()?;
    let mut run = new_run(problem, obs, budget, beta1)?;
    let misfit = run.forward()?;
    gradient_network_periodic_from(problem, obs, budget, beta1, opts, misfit, &mut run)
}

/// [`gradient_network_periodic`] from a run of `problem` whose forward sweep is done (`run`, its
/// `misfit`: the run an optimizer already made for J). The run's backward sweep is the first
/// sweep, from `mu = 0`: the plain gradient of the cycle. (Starting instead from the last
/// gradient's `mu`, at the optimizer's previous point, took more sweeps on the bifurcation
/// twins: 49 and 48 against 44 and 46.)
pub fn gradient_network_periodic_from(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    budget: Option<usize>,
    beta1: Option<&[bool]>,
    opts: &PeriodicGradientOptions,
    misfit: Misfit,
    run: &mut GradientRun,
) -> Result<PeriodicGradient> {
    opts.validate()?;
    let n_nodes = n_nodes_of(problem);
    let w: Vec<f64> = state_weights(problem.network())
        .iter()
        .map(|w| 1.0 / w)
        .collect();
    let mut acc = Anderson::new(opts.anderson.max(1), w.clone());
    let mut mu = vec![0.0; w.len()];
    let mut residuals = Vec::new();
    let mut grads = run.backward_network()?;
    let mut sweep = 1;
    loop {
        let f: Vec<f64> = flatten(
            &grads
                .iter()
                .map(|g| (g.initial_area.clone(), g.initial_flux.clone()))
                .collect::<Vec<_>>(),
        );
        let (d, res) = residual(&w, &f, &mu);
        residuals.push(res);
        let converged = res <= opts.rtol;
        if converged || sweep >= opts.max_sweeps {
            for g in grads.iter_mut() {
                g.initial_area.iter_mut().for_each(|x| *x = 0.0);
                g.initial_flux.iter_mut().for_each(|x| *x = 0.0);
            }
            return Ok(PeriodicGradient {
                misfit,
                grads,
                mu: unflatten(&mu, &n_nodes),
                sweeps: sweep,
                residuals,
                converged,
            });
        }
        mu = next_iterate(opts.anderson, &mut acc, std::mem::take(&mut mu), f, d);
        sweep += 1;
        let mut run = new_run(problem, obs, budget, beta1)?;
        run.set_terminal_adjoint(Some(&unflatten(&mu, &n_nodes)))?;
        run.forward()?;
        grads = run.backward_network()?;
    }
}

/// The outcome of [`tangent_network_periodic_many`].
#[derive(Clone, Debug)]
pub struct PeriodicTangents {
    /// per direction, its tangent run of the cycle from the periodic state's tangent: the
    /// tangents of the model values through the periodic state
    pub runs: Vec<TangentRun>,
    /// per direction, the tangent of the periodic state (area, flux per vessel)
    pub d_start: Vec<Vec<(Vec<f64>, Vec<f64>)>>,
    /// per direction, the tangent runs it took
    pub sweeps: Vec<usize>,
    /// per direction, its last `|| F(dx) - dx || / || F(dx) ||`
    pub residuals: Vec<f64>,
    /// every direction's residual below `rtol`
    pub converged: bool,
}

/// The tangents of the misfit's model values of one cycle of `problem` through its periodic
/// state (docs/model.md §9, "The gradient through the periodic state"): along each parameter
/// direction `d` of `ds` (their initial-state entries are not used), the tangent of the periodic
/// state solves `dx = Phi_x dx + Phi_theta d`, the fixed point of tangent runs of the cycle from
/// `dx` (`F(dx)` is the run's final-state tangent), mixed by Anderson per direction with the
/// periodic driver's weights until `|| F(dx) - dx || <= rtol || F(dx) ||`; the run from that
/// `dx` is the direction's tangent. The directions still moving are run together, in runs of
/// [`crate::identify::TANGENT_CHUNK`]. `problem` is one cycle from the periodic state of its
/// own parameters (as for [`gradient_network_periodic`]).
pub fn tangent_network_periodic_many(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    ds: &[Vec<InputVector>],
    opts: &PeriodicGradientOptions,
) -> Result<PeriodicTangents> {
    opts.validate()?;
    let n_nodes = n_nodes_of(problem);
    let w = state_weights(problem.network());
    let nd = ds.len();
    let mut dirs: Vec<Vec<InputVector>> = ds.to_vec();
    for d in dirs.iter_mut() {
        for g in d.iter_mut() {
            g.initial_area.iter_mut().for_each(|x| *x = 0.0);
            g.initial_flux.iter_mut().for_each(|x| *x = 0.0);
        }
    }
    let mut dx: Vec<Vec<f64>> = vec![vec![0.0; w.len()]; nd];
    let mut acc: Vec<Anderson> = (0..nd)
        .map(|_| Anderson::new(opts.anderson.max(1), w.clone()))
        .collect();
    let mut runs: Vec<Option<TangentRun>> = vec![None; nd];
    let mut sweeps = vec![0usize; nd];
    let mut residuals = vec![f64::INFINITY; nd];
    let mut active: Vec<usize> = (0..nd).collect();
    while !active.is_empty() {
        let mut next_active = Vec::new();
        for chunk in active.chunks(crate::identify::TANGENT_CHUNK) {
            let batch: Vec<Vec<InputVector>> = chunk.iter().map(|&j| dirs[j].clone()).collect();
            let out = super::tangent_network_many(problem, obs, &batch)?;
            for (&j, run) in chunk.iter().zip(out) {
                sweeps[j] += 1;
                let f = flatten(&run.d_end);
                let (d, res) = residual(&w, &f, &dx[j]);
                residuals[j] = res;
                runs[j] = Some(run);
                if res <= opts.rtol || sweeps[j] >= opts.max_sweeps {
                    continue;
                }
                dx[j] = next_iterate(opts.anderson, &mut acc[j], std::mem::take(&mut dx[j]), f, d);
                for (g, (a, q)) in dirs[j].iter_mut().zip(unflatten(&dx[j], &n_nodes)) {
                    g.initial_area = a;
                    g.initial_flux = q;
                }
                next_active.push(j);
            }
        }
        active = next_active;
    }
    let converged = residuals.iter().all(|r| *r <= opts.rtol);
    Ok(PeriodicTangents {
        runs: runs
            .into_iter()
            .map(|r| r.expect("every direction ran"))
            .collect(),
        d_start: dx.iter().map(|x| unflatten(x, &n_nodes)).collect(),
        sweeps,
        residuals,
        converged,
    })
}
