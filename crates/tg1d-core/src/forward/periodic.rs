//! The periodic state (docs/model.md §9, "The periodic state"): one cardiac cycle again and
//! again, each from the end of the one before, until the change from one cycle to the next is
//! below a tolerance at every vessel. One code path for a network and for one vessel (the
//! network of one vessel, [`run_to_periodic`]).
//!
//! The cycle is the period `T` of the periodic boundary samples (every sampled condition must be
//! periodic, with one period) and `T / dt` steps, a whole number. Each cycle is the problem run
//! from `t = 0` for those steps from the previous cycle's final state, so the state returned
//! ([`NetPeriodicRun::initial`]) reproduces the periodic cycle when given as a problem's initial
//! state (a non-reflecting or reflection end measures its characteristic from the problem's
//! initial state, docs/model.md §4 and §9: restarting each cycle keeps the two consistent).
//!
//! Criteria, per vessel, at cycle `k` against cycle `k - 1` (either or both; all must pass at
//! every vessel):
//! * `tol_mmhg`: `max |P_k - P_{k-1}|` over the kept instants of the cycle (the same steps of each
//!   cycle, every `every`-th) and every node, in mmHg (`MMHG` dyn/cm² each). openBF compares the
//!   root mean square over its 100 instants of the pressure at each vessel's middle node only;
//!   that measure is reported too (`dp_rms_mid`) and is never larger than the maximum.
//! * `rtol`: the relative change of the state at the start of the cycle,
//!   `max_i max(|dA_i| / A0_i, |dQ_i| / max|Q|)`, `max|Q|` over the vessel's kept states of the
//!   cycle (defined from the first cycle on, against the initial state).
//!
//! With `anderson = m > 0` the start of a cycle is, once two cycles have been run from the
//! iteration's own states, Anderson's mix of the last `m + 1` cycles ([`super::anderson`]) instead
//! of the end of the cycle before. A cycle that starts from a mixed state cannot be compared
//! with the one before (it did not start where that one ended): its change is the change of the
//! state from the cycle's start to its end, in the same units (`CycleChange::accelerated`), and it
//! never ends the run. When that change is below half the tolerance the next cycle starts at the
//! end of this one, and the comparison of those two ends the run as without acceleration. A
//! mixed start that is not a state (an area <= 0), a mix whose cycle fails, or one that does not
//! decrease the residual starts the history again from the last cycle.

use super::anderson::Anderson;
use super::net::{simulate_network, NetTrajectory};
use super::Trajectory;
use crate::error::{Result, Tg1dError};
use crate::model::Problem;
use crate::network::{end_name, NetProblem};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::time::Instant;

/// One mmHg in dyn/cm² (133.322 Pa; openBF divides by 133.332, 1e-4 relative from this).
pub const MMHG: f64 = 1333.22;

/// About this many states of a cycle are kept (and compared) when `every` is not given
/// (openBF's `jump` default).
pub const KEPT_PER_CYCLE: usize = 100;

/// At most this many differences in Anderson's mix ([`PeriodicOptions::anderson`]).
pub const MAX_ANDERSON: usize = 20;

/// Options of [`run_network_to_periodic`] and [`run_to_periodic`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PeriodicOptions {
    /// pressure criterion: `max |P_k - P_{k-1}|` below this many mmHg at every vessel (None: off)
    pub tol_mmhg: Option<f64>,
    /// relative criterion: the relative change of the state at the cycle's start below this at
    /// every vessel (None: off)
    pub rtol: Option<f64>,
    /// at most this many cycles
    pub max_cycles: usize,
    /// keep (and compare) every k-th step of each cycle, and its last step; None: about
    /// [`KEPT_PER_CYCLE`] states per cycle
    pub every: Option<usize>,
    /// at the cap, fail with [`Tg1dError::NotPeriodic`] rather than return `converged == false`
    pub require_converged: bool,
    /// Anderson acceleration with this many differences of past cycles (0: off, each cycle
    /// starts where the one before ended; see the module docs)
    pub anderson: usize,
}

impl Default for PeriodicOptions {
    fn default() -> Self {
        PeriodicOptions {
            tol_mmhg: Some(1.0),
            rtol: None,
            max_cycles: 50,
            every: None,
            require_converged: false,
            anderson: 0,
        }
    }
}

impl PeriodicOptions {
    /// Check the options.
    pub fn validate(&self) -> Result<()> {
        if self.max_cycles == 0 {
            return Err(Tg1dError::input("max_cycles", "must be at least 1"));
        }
        for (name, v) in [("tol_mmhg", self.tol_mmhg), ("rtol", self.rtol)] {
            if let Some(v) = v {
                if !(v > 0.0) || !v.is_finite() {
                    return Err(Tg1dError::input(
                        name,
                        format!("must be a finite number > 0 or None (got {v})"),
                    ));
                }
            }
        }
        if self.tol_mmhg.is_none() && self.rtol.is_none() {
            return Err(Tg1dError::input(
                "tol_mmhg, rtol",
                "are both None: nothing would say when the state is periodic -- give at least one (tol_mmhg=1.0 is openBF's usual)",
            ));
        }
        if self.every == Some(0) {
            return Err(Tg1dError::input("every", "must be at least 1 (or None)"));
        }
        if self.anderson > MAX_ANDERSON {
            return Err(Tg1dError::input(
                "anderson",
                format!(
                    "must be at most {MAX_ANDERSON} differences (got {}): a few are enough, 3 is a good choice (0: off)",
                    self.anderson
                ),
            ));
        }
        Ok(())
    }
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PeriodicStatus {
    /// every vessel met every criterion
    Converged,
    /// `max_cycles` reached first
    MaxCycles,
    /// the progress callback asked to stop
    Stopped,
}

impl PeriodicStatus {
    /// `"converged"`, `"max_cycles"`, `"stopped"`.
    pub fn name(self) -> &'static str {
        match self {
            PeriodicStatus::Converged => "converged",
            PeriodicStatus::MaxCycles => "max_cycles",
            PeriodicStatus::Stopped => "stopped",
        }
    }
}

/// The change of one vessel from one cycle to the next.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleChange {
    /// `max |P_k - P_{k-1}|` over the kept instants and nodes, dyn/cm² (NaN at cycle 1)
    pub dp_max: f64,
    /// node of that maximum
    pub dp_node: usize,
    /// its coordinate
    pub dp_z: f64,
    /// its time within the cycle
    pub dp_t: f64,
    /// openBF's measure: the RMS over the kept instants of `P_k - P_{k-1}` at the middle node
    /// (index `n_nodes / 2`), dyn/cm² (NaN at cycle 1)
    pub dp_rms_mid: f64,
    /// relative change of the state at the cycle's start (see the module docs)
    pub rel: f64,
    /// the largest of `dp_max / tol_mmhg` and `rel / rtol` over the criteria in use (infinite
    /// at cycle 1 with the pressure criterion); below 1 passes
    pub ratio: f64,
    /// the cycle started from Anderson's mix, not from the end of the cycle before: `dp_max` is
    /// then the change of the pressure from the cycle's start to its end (`dp_t` the period,
    /// `dp_rms_mid` that change at the middle node), and the cycle cannot end the run
    #[serde(default)]
    pub accelerated: bool,
}

/// One vessel's convergence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VesselReport {
    /// the vessel's name
    pub name: String,
    /// its change at every cycle, from cycle 1
    pub history: Vec<CycleChange>,
    /// the first cycle from which it passed at every later cycle (None: fails at the last)
    pub met_at: Option<usize>,
    /// the contraction of its ratio per cycle, from its last two finite values
    pub rate: Option<f64>,
    /// cycles still needed at that rate, when it fails at the last cycle and contracts
    pub cycles_to_go: Option<usize>,
}

impl VesselReport {
    /// Its change at the last cycle.
    pub fn last(&self) -> &CycleChange {
        self.history.last().expect("at least one cycle")
    }
}

/// What a run to the periodic state did, vessel by vessel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeriodicReport {
    /// how it ended
    pub status: PeriodicStatus,
    /// cycles run
    pub cycles: usize,
    /// the cycle `T`, s
    pub period: f64,
    /// steps per cycle, `T / dt`
    pub steps_per_cycle: usize,
    /// the kept (and compared) steps: every `every`-th, and the last
    pub every: usize,
    /// per cycle, the largest relative change of the start state over the vessels (the `rtol`
    /// measure)
    pub changes: Vec<f64>,
    /// per cycle, its wall time, s
    pub cycle_seconds: Vec<f64>,
    /// one per vessel, in the network's order
    pub vessels: Vec<VesselReport>,
    /// the options of the run
    pub options: PeriodicOptions,
    /// Anderson's mixes given up (a start with an area <= 0, or whose cycle failed): the cycle
    /// was run again from the end of the cycle before
    #[serde(default)]
    pub fallbacks: usize,
}

/// What the progress callback sees after each cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct CycleProgress<'a> {
    /// the cycle just run, from 1
    pub cycle: usize,
    /// the cap
    pub max_cycles: usize,
    /// the vessel farthest from its tolerance
    pub vessel: &'a str,
    /// the largest `max |P_k - P_{k-1}|` over the vessels, mmHg (NaN at cycle 1)
    pub dp_max_mmhg: f64,
    /// the largest relative change over the vessels
    pub rel: f64,
    /// the largest ratio (below 1: every vessel passes)
    pub ratio: f64,
    /// every vessel passes
    pub converged: bool,
    /// the cycle started from Anderson's mix (its change is from its start to its end)
    pub accelerated: bool,
    /// wall time of this cycle, s
    pub seconds: f64,
    /// wall time since the start, s
    pub elapsed: f64,
}

/// The outcome of [`run_network_to_periodic`].
#[derive(Clone, Debug)]
pub struct NetPeriodicRun {
    /// cycles, criteria, the per-vessel diagnostics
    pub report: PeriodicReport,
    /// the last cycle
    pub last: NetTrajectory,
    /// the problem of the last cycle (one cycle; its initial state is the start of that cycle)
    pub problem: NetProblem,
}

/// The outcome of [`run_to_periodic`] (one vessel).
#[derive(Clone, Debug)]
pub struct PeriodicRun {
    /// cycles run
    pub cycles: usize,
    /// the change of the start state per cycle (`PeriodicReport::changes`)
    pub changes: Vec<f64>,
    /// every criterion met
    pub converged: bool,
    /// the last cycle
    pub last: Trajectory,
    /// the problem of the last cycle (its initial state is the start of that cycle)
    pub problem: Problem,
    /// the diagnostics (one vessel, named `"vessel"`)
    pub report: PeriodicReport,
}

/// The cycle of a problem: the period `T` of its periodic boundary samples and the whole number
/// of steps `T / dt`. Every condition with samples must be periodic, all with one period.
pub fn cycle_of(problem: &NetProblem) -> Result<(f64, usize)> {
    let net = &problem.network;
    let place = |v: usize, side: super::Side| {
        if net.len() == 1 {
            side.name().to_string()
        } else {
            format!("vessel '{}' {}", net.name(v), end_name(side))
        }
    };
    let mut period: Option<(f64, String)> = None;
    for &(v, side, ref c) in net.conditions() {
        let Some(s) = c.series() else { continue };
        let what = format!("{} {}", place(v, side), c.kind());
        if !s.periodic {
            return Err(Tg1dError::input(
                what,
                "is not periodic, but the run to the periodic state repeats one cycle of the boundary data -- \
                 give samples over one cycle marked periodic (tg1d.Flux(t, q, periodic=True))",
            ));
        }
        let t = s.t[s.t.len() - 1] - s.t[0];
        match &period {
            None => period = Some((t, what)),
            Some((t0, w0)) => {
                if (t - t0).abs() > 1e-9 * t0 {
                    return Err(Tg1dError::input(
                        what,
                        format!(
                            "has the period {t} s but {w0} has {t0} s: a periodic state needs one cycle -- \
                             give every periodic condition samples over the same cycle"
                        ),
                    ));
                }
            }
        }
    }
    let (t, _) = period.ok_or_else(|| {
        Tg1dError::input(
            "boundary conditions",
            "have no periodic samples, so nothing sets the cardiac cycle -- give the inlet as samples \
             over one cycle marked periodic (tg1d.Flux(t, q, periodic=True))",
        )
    })?;
    let dt = problem.dt;
    let k = (t / dt).round();
    if !(k >= 1.0) || (k * dt - t).abs() > 1e-6 * dt || k > crate::model::MAX_STEPS as f64 {
        let kk = k.max(1.0);
        return Err(Tg1dError::input(
            "dt",
            format!(
                "the cycle T = {t} s is {} steps of dt = {dt:e} s, not a whole number -- take dt = T/{kk} = {:e} s",
                t / dt,
                t / kk
            ),
        ));
    }
    Ok((t, k as usize))
}

/// The check of a problem of data of the periodic state (estimation and identifiability with
/// `periodic`): it is one cycle, `n_steps = T / dt` ([`cycle_of`]); else an `Input` error naming
/// `n_steps`. Returns the steps of the cycle.
pub fn require_one_cycle(problem: &NetProblem) -> Result<usize> {
    let (_, spc) = cycle_of(problem)?;
    if problem.n_steps() != spc {
        return Err(Tg1dError::input(
            "n_steps",
            format!(
                "is {} but data of the periodic state are fitted and analysed over one cycle of {spc} steps (T / dt) \
                 from the periodic state -- give n_steps = {spc} and data over that cycle",
                problem.n_steps()
            ),
        ));
    }
    Ok(spc)
}

impl PeriodicOptions {
    /// The search of a periodic state inside estimation and identifiability: the relative
    /// criterion `rtol` alone, Anderson with memory 5, at most 200 cycles, an error at the cap.
    pub fn searched(rtol: f64) -> PeriodicOptions {
        PeriodicOptions {
            tol_mmhg: None,
            rtol: Some(rtol),
            max_cycles: 200,
            every: None,
            require_converged: true,
            anderson: 5,
        }
    }
}

/// The states kept of a cycle of `steps` steps: every `every`-th (given or about
/// [`KEPT_PER_CYCLE`]).
fn every_of(opts: &PeriodicOptions, steps: usize) -> usize {
    opts.every
        .unwrap_or_else(|| (steps / KEPT_PER_CYCLE).max(1))
}

/// Run a network to its periodic state (see the module docs): cycle after cycle until every
/// criterion of `opts` passes at every vessel, or `max_cycles`.
pub fn run_network_to_periodic(
    problem: &NetProblem,
    opts: &PeriodicOptions,
) -> Result<NetPeriodicRun> {
    run_network_to_periodic_with(problem, opts, &mut |_| true)
}

/// [`run_network_to_periodic`], calling `progress` after every cycle; it returns `false` to stop
/// the run (status [`PeriodicStatus::Stopped`], the last cycle and the diagnostics kept).
pub fn run_network_to_periodic_with(
    problem: &NetProblem,
    opts: &PeriodicOptions,
    progress: &mut dyn FnMut(&CycleProgress<'_>) -> bool,
) -> Result<NetPeriodicRun> {
    opts.validate()?;
    let (period, spc) = cycle_of(problem)?;
    let every = every_of(opts, spc);
    let mut p = problem.clone().with_n_steps(spc)?;
    let net = p.network.clone();
    let nv = net.len();
    let t_start = Instant::now();
    let mut changes = Vec::new();
    let mut cycle_seconds = Vec::new();
    let mut history: Vec<Vec<CycleChange>> = vec![Vec::new(); nv];
    let mut prev_p: Option<Vec<Vec<f64>>> = None;
    let mut status = PeriodicStatus::MaxCycles;
    let mut cycle = 0;
    let mut acc = (opts.anderson > 0).then(|| Anderson::new(opts.anderson, state_weights(&net)));
    // a start from rest is far from the cycle: its pair would spoil the first mixes
    let from_rest = p.initial.is_none();
    // this cycle starts where the cycle before ended (or is the first)
    let mut plain = true;
    let mut fallbacks = 0usize;
    // the end of the cycle before, the start of a plain cycle
    let mut last_end: Option<Vec<(Vec<f64>, Vec<f64>)>> = None;
    loop {
        cycle += 1;
        let t0 = Instant::now();
        let tr = match simulate_network(&p, every) {
            Ok(tr) => tr,
            Err(_) if !plain && last_end.is_some() => {
                // Anderson's start did not run: this cycle again from the end of the one before
                fallbacks += 1;
                if let Some(a) = &mut acc {
                    a.keep_last();
                }
                p.initial = last_end.clone();
                plain = true;
                cycle -= 1;
                continue;
            }
            Err(e) => {
                return Err(Tg1dError::InCycle {
                    cycle,
                    source: Box::new(e),
                })
            }
        };
        let pressures: Vec<Vec<f64>> = (0..nv)
            .map(|v| net.vessel(v).pressure_rows(&tr.area[v]))
            .collect::<Result<_>>()
            .map_err(|e| Tg1dError::InCycle {
                cycle,
                source: Box::new(e),
            })?;
        let k = tr.t.len() - 1;
        let mut all_pass = true;
        let mut worst = (0usize, f64::NEG_INFINITY);
        let (mut dp_all, mut rel_all) = (f64::NAN, 0.0f64);
        for v in 0..nv {
            let n = tr.n_nodes[v];
            let (a0, q0) = p.initial_state(v);
            let vessel = net.vessel(v);
            let (a1, q1) = (
                &tr.area[v][k * n..(k + 1) * n],
                &tr.flux[v][k * n..(k + 1) * n],
            );
            let qmax = tr.flux[v]
                .iter()
                .fold(0.0f64, |m, x| m.max(x.abs()))
                .max(1e-300);
            let mut rel = 0.0f64;
            for i in 0..n {
                rel = rel
                    .max((a1[i] - a0[i]).abs() / vessel.a0[i])
                    .max((q1[i] - q0[i]).abs() / qmax);
            }
            let mut ch = CycleChange {
                dp_max: f64::NAN,
                dp_node: 0,
                dp_z: vessel.mesh.z()[0],
                dp_t: 0.0,
                dp_rms_mid: f64::NAN,
                rel,
                ratio: 0.0,
                accelerated: !plain,
            };
            let mid = n / 2;
            if !plain {
                // from the cycle's start to its end
                let start = vessel.pressure(&a0);
                let end = &pressures[v][k * n..(k + 1) * n];
                let (mut best, mut at) = (-1.0f64, 0usize);
                for i in 0..n {
                    let d = (end[i] - start[i]).abs();
                    if d > best {
                        best = d;
                        at = i;
                    }
                }
                ch.dp_max = best;
                ch.dp_node = at;
                ch.dp_z = vessel.mesh.z()[at];
                ch.dp_t = tr.t[k];
                ch.dp_rms_mid = (end[mid] - start[mid]).abs();
            } else if let Some(pp) = &prev_p {
                let (cur, old) = (&pressures[v], &pp[v]);
                let (mut best, mut at, mut s2) = (-1.0f64, 0usize, 0.0f64);
                for r in 0..=k {
                    for i in 0..n {
                        let d = (cur[r * n + i] - old[r * n + i]).abs();
                        if d > best {
                            best = d;
                            at = r * n + i;
                        }
                    }
                    let d = cur[r * n + mid] - old[r * n + mid];
                    s2 += d * d;
                }
                ch.dp_max = best;
                ch.dp_node = at % n;
                ch.dp_z = vessel.mesh.z()[at % n];
                ch.dp_t = tr.t[at / n];
                ch.dp_rms_mid = (s2 / (k + 1) as f64).sqrt();
            }
            ch.ratio = ratio_of(&ch, opts);
            if !(ch.ratio < 1.0) || !plain {
                all_pass = false;
            }
            if ch.ratio > worst.1 || v == 0 {
                worst = (v, ch.ratio);
            }
            if ch.dp_max.is_finite() {
                dp_all = if dp_all.is_nan() {
                    ch.dp_max
                } else {
                    dp_all.max(ch.dp_max)
                };
            }
            rel_all = rel_all.max(rel);
            history[v].push(ch);
        }
        changes.push(rel_all);
        let secs = t0.elapsed().as_secs_f64();
        cycle_seconds.push(secs);
        let info = CycleProgress {
            cycle,
            max_cycles: opts.max_cycles,
            vessel: net.name(worst.0),
            dp_max_mmhg: dp_all / MMHG,
            rel: rel_all,
            ratio: worst.1,
            converged: all_pass,
            accelerated: !plain,
            seconds: secs,
            elapsed: t_start.elapsed().as_secs_f64(),
        };
        let go_on = progress(&info);
        let done = if all_pass {
            status = PeriodicStatus::Converged;
            true
        } else if cycle == opts.max_cycles {
            status = PeriodicStatus::MaxCycles;
            true
        } else if !go_on {
            status = PeriodicStatus::Stopped;
            true
        } else {
            false
        };
        if done {
            let report = PeriodicReport {
                status,
                cycles: cycle,
                period,
                steps_per_cycle: spc,
                every,
                changes,
                cycle_seconds,
                vessels: history
                    .into_iter()
                    .enumerate()
                    .map(|(v, h)| vessel_report(net.name(v), h))
                    .collect(),
                options: *opts,
                fallbacks,
            };
            if opts.require_converged && status == PeriodicStatus::MaxCycles {
                return Err(report.not_periodic());
            }
            return Ok(NetPeriodicRun {
                report,
                last: tr,
                problem: p,
            });
        }
        let end = final_states(&tr);
        let mut next = None;
        if let Some(a) = &mut acc {
            if !(cycle == 1 && from_rest) {
                let x: Vec<(Vec<f64>, Vec<f64>)> = (0..nv).map(|v| p.initial_state(v)).collect();
                let (x, y) = (flatten(&x), flatten(&end));
                let f = y.iter().zip(&x).map(|(y, x)| y - x).collect();
                a.push(x, f);
                // a mix that did not decrease the residual: the history again from this cycle
                if !plain
                    && a.previous_norm()
                        .is_some_and(|prev| !(a.last_norm() < prev))
                {
                    a.keep_last();
                }
                // near the tolerance after a mix: the next cycle continues this one, to compare
                let compare = !plain && worst.1 < 0.5;
                if a.len() >= 2 && !compare {
                    let st = unflatten(&a.next(), &tr.n_nodes);
                    let is_state = st.iter().all(|(ar, qr)| {
                        ar.iter().all(|x| x.is_finite() && *x > 0.0)
                            && qr.iter().all(|x| x.is_finite())
                    });
                    if is_state {
                        next = Some(st);
                    } else {
                        fallbacks += 1;
                        a.keep_last();
                    }
                }
            }
        }
        plain = next.is_none();
        p.initial = Some(next.unwrap_or_else(|| end.clone()));
        last_end = Some(end);
        prev_p = Some(pressures);
    }
}

/// The weights of Anderson's least squares (one unit, dyn/cm², for every component of the
/// network's state, vessel by vessel, areas then fluxes): `psi'(A0)` for an area, `rho c0 / A0
/// = sqrt(rho psi'(A0) / A0)` for a flux (the pressure of a simple wave carrying it).
pub(crate) fn state_weights(net: &crate::network::Network) -> Vec<f64> {
    let mut w = Vec::new();
    for v in 0..net.len() {
        let ve = net.vessel(v);
        let s: Vec<f64> = (0..ve.a0.len())
            .map(|i| ve.beta0[i] * ve.beta1 / ve.a0[i])
            .collect();
        w.extend_from_slice(&s);
        w.extend((0..ve.a0.len()).map(|i| (ve.rho * s[i] / ve.a0[i]).sqrt()));
    }
    w
}

/// Every vessel's (area, flux) in one vector: vessel by vessel, areas then fluxes.
pub(crate) fn flatten(st: &[(Vec<f64>, Vec<f64>)]) -> Vec<f64> {
    let mut out = Vec::with_capacity(st.iter().map(|(a, q)| a.len() + q.len()).sum());
    for (a, q) in st {
        out.extend_from_slice(a);
        out.extend_from_slice(q);
    }
    out
}

/// The inverse of [`flatten`] for vessels of `n_nodes` nodes.
pub(crate) fn unflatten(x: &[f64], n_nodes: &[usize]) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut at = 0;
    n_nodes
        .iter()
        .map(|&n| {
            let a = x[at..at + n].to_vec();
            let q = x[at + n..at + 2 * n].to_vec();
            at += 2 * n;
            (a, q)
        })
        .collect()
}

/// The last kept state of every vessel of a trajectory.
fn final_states(tr: &NetTrajectory) -> Vec<(Vec<f64>, Vec<f64>)> {
    let k = tr.t.len() - 1;
    (0..tr.n_nodes.len())
        .map(|v| {
            let n = tr.n_nodes[v];
            (
                tr.area[v][k * n..(k + 1) * n].to_vec(),
                tr.flux[v][k * n..(k + 1) * n].to_vec(),
            )
        })
        .collect()
}

fn ratio_of(ch: &CycleChange, opts: &PeriodicOptions) -> f64 {
    let mut r = 0.0f64;
    if let Some(t) = opts.tol_mmhg {
        r = r.max(if ch.dp_max.is_nan() {
            f64::INFINITY
        } else {
            ch.dp_max / (t * MMHG)
        });
    }
    if let Some(t) = opts.rtol {
        r = r.max(ch.rel / t);
    }
    r
}

fn vessel_report(name: &str, history: Vec<CycleChange>) -> VesselReport {
    let mut met_at = None;
    for (c, h) in history.iter().enumerate().rev() {
        if h.ratio < 1.0 {
            met_at = Some(c + 1);
        } else {
            break;
        }
    }
    let h = history.len();
    let rate = if h >= 2 {
        let (a, b) = (history[h - 2].ratio, history[h - 1].ratio);
        (a.is_finite() && b.is_finite() && a > 0.0).then(|| b / a)
    } else {
        None
    };
    let last = history.last().map_or(f64::INFINITY, |h| h.ratio);
    let cycles_to_go = match rate {
        _ if last < 1.0 => Some(0),
        Some(r) if r > 0.0 && r < 1.0 && last.is_finite() => {
            Some((last.ln() / -r.ln()).ceil().max(1.0) as usize)
        }
        _ => None,
    };
    VesselReport {
        name: name.to_string(),
        history,
        met_at,
        rate,
        cycles_to_go,
    }
}

impl PeriodicReport {
    /// Every criterion met at every vessel.
    pub fn converged(&self) -> bool {
        self.status == PeriodicStatus::Converged
    }

    /// The vessel farthest from its tolerance at the last cycle (largest ratio; the first of
    /// equals).
    pub fn limiting(&self) -> usize {
        let mut best = 0;
        for (v, r) in self.vessels.iter().enumerate() {
            if r.last().ratio > self.vessels[best].last().ratio {
                best = v;
            }
        }
        best
    }

    /// The vessel that met the criteria last (a vessel still failing counts as the latest;
    /// among equals the one with the largest ratio at the last cycle).
    pub fn slowest(&self) -> usize {
        let key = |r: &VesselReport| r.met_at.unwrap_or(usize::MAX);
        let mut best = 0;
        for (v, r) in self.vessels.iter().enumerate() {
            let b = &self.vessels[best];
            if key(r) > key(b) || (key(r) == key(b) && r.last().ratio > b.last().ratio) {
                best = v;
            }
        }
        best
    }

    /// One line: how the run ended, the slowest vessel and how far it is.
    pub fn message(&self) -> String {
        let s = &self.vessels[self.slowest()];
        let l = &self.vessels[self.limiting()];
        let crit = self.criteria();
        match self.status {
            PeriodicStatus::Converged => format!(
                "periodic after {} cycles ({crit}); the last vessel to get there: '{}' (cycle {}, at {:.2} of its tolerance)",
                self.cycles,
                s.name,
                s.met_at.unwrap_or(self.cycles),
                s.last().ratio
            ),
            PeriodicStatus::MaxCycles | PeriodicStatus::Stopped => format!(
                "not periodic after {} cycles ({}; {crit}): vessel '{}' is at {:.3} times its tolerance{}",
                self.cycles,
                if self.status == PeriodicStatus::MaxCycles {
                    "max_cycles reached"
                } else {
                    "stopped by the callback"
                },
                l.name,
                l.last().ratio,
                to_go(l)
            ),
        }
    }

    fn criteria(&self) -> String {
        let mut c = Vec::new();
        if let Some(t) = self.options.tol_mmhg {
            c.push(format!("max |dP| < {t} mmHg"));
        }
        if let Some(t) = self.options.rtol {
            c.push(format!("relative change < {t:e}"));
        }
        c.join(" and ")
    }

    /// [`Tg1dError::NotPeriodic`] for the vessel farthest from its tolerance.
    pub fn not_periodic(&self) -> Tg1dError {
        let l = &self.vessels[self.limiting()];
        let h = l.last();
        let p_ratio = self
            .options
            .tol_mmhg
            .map(|t| h.dp_max / (t * MMHG))
            .unwrap_or(f64::NEG_INFINITY);
        let r_ratio = self
            .options
            .rtol
            .map(|t| h.rel / t)
            .unwrap_or(f64::NEG_INFINITY);
        let (quantity, change, tol) = if p_ratio.is_nan() || p_ratio >= r_ratio {
            (
                "mmHg (max |P_k - P_k-1|)".to_string(),
                h.dp_max / MMHG,
                self.options.tol_mmhg.unwrap_or(f64::NAN),
            )
        } else {
            (
                "(relative change of the state at the cycle's start)".to_string(),
                h.rel,
                self.options.rtol.unwrap_or(f64::NAN),
            )
        };
        Tg1dError::NotPeriodic {
            cycles: self.cycles,
            vessel: l.name.clone(),
            quantity,
            change,
            tol,
            hint: to_go(l),
        }
    }

    /// `Ok` when converged, else [`PeriodicReport::not_periodic`].
    pub fn check_converged(&self) -> Result<()> {
        if self.converged() {
            Ok(())
        } else {
            Err(self.not_periodic())
        }
    }

    /// The per-vessel table at the last cycle, worst first (`limit`: at most that many rows).
    pub fn table(&self, limit: Option<usize>) -> String {
        let mut order: Vec<usize> = (0..self.vessels.len()).collect();
        order.sort_by(|&a, &b| {
            let (ra, rb) = (self.vessels[a].last().ratio, self.vessels[b].last().ratio);
            rb.partial_cmp(&ra).unwrap_or(std::cmp::Ordering::Equal)
        });
        let w = self
            .vessels
            .iter()
            .map(|r| r.name.len())
            .max()
            .unwrap_or(6)
            .max(6);
        let mut s = String::new();
        let _ = writeln!(s, "{}", self.message());
        let _ = writeln!(
            s,
            "{:<w$}  {:>12}  {:>9}  {:>8}  {:>12}  {:>10}  {:>8}  {:>6}  {:>6}  {:>5}",
            "vessel",
            "max|dP| mmHg",
            "at z cm",
            "at t s",
            "rms mid mmHg",
            "rel change",
            "x tol",
            "met at",
            "rate",
            "to go"
        );
        let n = limit.unwrap_or(order.len()).min(order.len());
        for &v in &order[..n] {
            let r = &self.vessels[v];
            let h = r.last();
            let opt = |x: Option<usize>| x.map_or("-".to_string(), |c| c.to_string());
            let _ = writeln!(
                s,
                "{:<w$}  {:>12.4}  {:>9.3}  {:>8.4}  {:>12.4}  {:>10.3e}  {:>8.3}  {:>6}  {:>6}  {:>5}",
                r.name,
                h.dp_max / MMHG,
                h.dp_z,
                h.dp_t,
                h.dp_rms_mid / MMHG,
                h.rel,
                h.ratio,
                opt(r.met_at),
                r.rate.map_or("-".to_string(), |x| format!("{x:.3}")),
                opt(r.cycles_to_go)
            );
        }
        if n < order.len() {
            let _ = writeln!(s, "... {} more vessels", order.len() - n);
        }
        s
    }
}

fn to_go(r: &VesselReport) -> String {
    match (r.cycles_to_go, r.rate) {
        (Some(c), Some(rate)) if c > 0 => {
            format!(" (its change contracts by {rate:.3} per cycle: about {c} more cycles)")
        }
        (_, Some(rate)) if rate >= 1.0 => {
            format!(" (its change does not contract: {rate:.3} per cycle)")
        }
        _ => String::new(),
    }
}

impl NetPeriodicRun {
    /// The periodic state: every vessel's state at the end of the last cycle (the start of the
    /// next), in the network's order, for `NetProblem::initial`.
    pub fn initial(&self) -> Vec<(Vec<f64>, Vec<f64>)> {
        final_states(&self.last)
    }

    /// One cycle from [`NetPeriodicRun::initial`].
    pub fn next_problem(&self) -> NetProblem {
        let mut p = self.problem.clone();
        p.initial = Some(self.initial());
        p
    }
}

/// Run a one-cycle single-vessel problem to its periodic state: the network of one vessel
/// through [`run_network_to_periodic`] (bitwise its results).
pub fn run_to_periodic(problem: &Problem, opts: &PeriodicOptions) -> Result<PeriodicRun> {
    run_to_periodic_with(problem, opts, &mut |_| true)
}

/// [`run_to_periodic`] with a progress callback (see [`run_network_to_periodic_with`]).
pub fn run_to_periodic_with(
    problem: &Problem,
    opts: &PeriodicOptions,
    progress: &mut dyn FnMut(&CycleProgress<'_>) -> bool,
) -> Result<PeriodicRun> {
    let np = NetProblem::from_problem(problem)?;
    let run = run_network_to_periodic_with(&np, opts, progress)?;
    let mut p = problem.clone();
    p.n_steps = run.problem.n_steps;
    if let Some(init) = &run.problem.initial {
        p.initial_area = Some(init[0].0.clone());
        p.initial_flux = Some(init[0].1.clone());
    }
    let NetTrajectory {
        t,
        steps,
        mut area,
        mut flux,
        n_nodes,
    } = run.last;
    Ok(PeriodicRun {
        cycles: run.report.cycles,
        changes: run.report.changes.clone(),
        converged: run.report.converged(),
        last: Trajectory {
            t,
            steps,
            area: area.swap_remove(0),
            flux: flux.swap_remove(0),
            n_nodes: n_nodes[0],
        },
        problem: p,
        report: run.report,
    })
}
