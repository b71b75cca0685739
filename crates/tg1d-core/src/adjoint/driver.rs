//! The sweep: a first forward pass that stores snapshots as the checkpoint schedule says and
//! evaluates J, then the backward pass that runs the schedule's reversals (recomputing from
//! snapshots where the budget did not allow keeping every state).

use super::step::{
    reverse_net_step, reverse_visco, AdjWorkspace, BarLayout, GradAcc, JunctionBars,
};
use super::InputVector;
use crate::clinical::ClinicalOp;
use crate::error::{Result, Tg1dError};
use crate::forward::net::{net_step, NetSetup, NetWorkspace};
use crate::forward::visco::ViscoLin;
use crate::history::pages::PageBuf;
use crate::history::plan::MemoryPlan;
use crate::history::store::SnapshotStore;
use crate::history::{revolve, Action, Schedule};
use crate::interrupt::Ticker;
use crate::mesh::Mesh;
use crate::model::Problem;
use crate::network::NetProblem;
use crate::observe::{misfit_from_sums, Misfit, ObsOperator, Observations};
use crate::simd::AVec;
use serde::{Deserialize, Serialize};

/// Memory and recomputation of one gradient.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunStats {
    /// steps of the run
    pub n_steps: usize,
    /// snapshot slots the schedule could use
    pub slots: usize,
    /// largest number of snapshots held at once
    pub slots_used: usize,
    /// bytes held at the peak: states (snapshots + working + next state + two adjoint states)
    /// and the schedule itself
    pub bytes_held: usize,
    /// bytes of the checkpoint schedule (part of `bytes_held`)
    pub schedule_bytes: usize,
    /// forward steps computed in all (first sweep included, the final step included)
    pub forward_steps: u64,
    /// forward steps computed more than once
    pub recomputed_steps: u64,
}

/// A gradient evaluation split in its two halves, so that an optimizer can evaluate J at a
/// trial point (forward) and pay for the backward sweep only at accepted points. It runs on
/// the network state (a single-vessel problem is the network of one vessel).
pub struct GradientRun {
    setup: NetSetup,
    /// observation sets, each bound to its vessel
    ops: Vec<(usize, ObsOperator)>,
    /// the clinical terms of every set (docs/model.md §5.1), if any
    clin: Option<ClinicalOp>,
    /// how the memory budget is spent (`history::plan`)
    plan: MemoryPlan,
    schedule: Schedule,
    split: usize,
    /// checks the caller's interrupt hook every few thousand node-steps
    ticker: Ticker,
    /// the snapshots (`history::store`); when it holds the working state, `work` is stale
    store: SnapshotStore,
    work: AVec,
    next: AVec,
    nw: NetWorkspace,
    ub_final: Vec<[[f64; 2]; 2]>,
    /// the final state `U^{Nt}` (pressure observations at the last step need its areas; also
    /// [`GradientRun::end_states`])
    final_state: Vec<f64>,
    misfit: Option<Misfit>,
    /// every vessel's mesh (the transposed nodal derivative of the fields)
    meshes: Vec<Mesh>,
    /// every vessel's gradient shape
    shapes: Vec<InputVector>,
    /// per vessel: compute its `beta1` adjoint (a logarithm per node and step); see
    /// [`GradientRun::beta1_wanted`]
    beta1: Vec<bool>,
    /// an adjoint added to that of the final state `U^{Nt}` (the bar layout's), see
    /// [`GradientRun::set_terminal_adjoint`]
    terminal: Option<Vec<f64>>,
}

/// Ask the processor to bring `v` into L2 (no effect on results; nothing on other
/// architectures than x86-64). The backward sweep reads the snapshots in decreasing step order,
/// each in increasing addresses, a pattern the hardware prefetchers do not follow from one
/// state to the next; hint T1, the state two reversals ahead (measurements:
/// docs/performance.md, "the snapshot two reversals ahead prefetched").
#[inline]
fn prefetch(v: &[f64]) {
    #[cfg(target_arch = "x86_64")]
    for c in v.chunks(8) {
        // SAFETY: a prefetch of an address inside a live slice (it never faults, and has no
        // effect on memory contents).
        unsafe {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T1};
            _mm_prefetch::<_MM_HINT_T1>(c.as_ptr() as *const i8);
        }
    }
}

/// Bind observation sets (vessel index, observations) to the vessels of a run.
fn bind_observations(
    s: &NetSetup,
    obs: &[(usize, &Observations)],
) -> Result<Vec<(usize, ObsOperator)>> {
    let nv = s.n_vessels();
    obs.iter()
        .map(|&(v, o)| {
            if v >= nv {
                return Err(Tg1dError::input(
                    "observations vessel",
                    format!("index {v} is no vessel of the network ({nv} vessels)"),
                ));
            }
            ObsOperator::new(o, s.vessel(v))
                .map(|op| (v, op))
                .map_err(|e| e.in_vessel(&s.names[v], nv))
        })
        .collect()
}

/// Bind the clinical data of the observation sets (after [`bind_observations`] checked the
/// vessels); None when there are none.
fn bind_clinical(s: &NetSetup, obs: &[(usize, &Observations)]) -> Result<Option<ClinicalOp>> {
    let sets: Vec<(usize, &[crate::clinical::Clinical])> = obs
        .iter()
        .map(|&(v, o)| (v, o.clinical.as_slice()))
        .collect();
    ClinicalOp::new(s, &sets)
}

/// Resolve named observation sets `(vessel name, observations)` of a network problem.
pub fn resolve_observations<'a>(
    problem: &NetProblem,
    obs: &'a [(String, Observations)],
) -> Result<Vec<(usize, &'a Observations)>> {
    obs.iter()
        .enumerate()
        .map(|(k, (name, o))| {
            problem.network.index(name).map(|v| (v, o)).ok_or_else(|| {
                Tg1dError::input(
                    format!("observations {k} vessel"),
                    format!("'{name}' is no vessel of the network"),
                )
            })
        })
        .collect()
}

impl GradientRun {
    /// Prepare a gradient of the misfit of `obs` for `problem`, holding at most `budget` bytes
    /// of states (None: full history when it fits in 2 GiB, binomial checkpointing inside 2 GiB otherwise).
    pub fn new(
        problem: &Problem,
        obs: &Observations,
        budget: Option<usize>,
    ) -> Result<GradientRun> {
        let setup = NetSetup::from_problem(problem)?;
        let shapes = vec![InputVector::zeros_for(problem)];
        GradientRun::with_setup(
            setup,
            &[(0, obs)],
            budget,
            vec![problem.vessel.mesh.clone()],
            shapes,
        )
    }

    /// [`GradientRun::new`] for a network problem and observation sets bound to its vessels.
    pub fn new_network(
        problem: &NetProblem,
        obs: &[(usize, &Observations)],
        budget: Option<usize>,
    ) -> Result<GradientRun> {
        let setup = NetSetup::new(problem)?;
        let net = &problem.network;
        let meshes = (0..net.len()).map(|v| net.vessel(v).mesh.clone()).collect();
        let shapes = InputVector::zeros_for_network(net);
        GradientRun::with_setup(setup, obs, budget, meshes, shapes)
    }

    fn with_setup(
        setup: NetSetup,
        obs: &[(usize, &Observations)],
        budget: Option<usize>,
        meshes: Vec<Mesh>,
        shapes: Vec<InputVector>,
    ) -> Result<GradientRun> {
        let ops = bind_observations(&setup, obs)?;
        let clin = bind_clinical(&setup, obs)?;
        let state = setup.state_len() * std::mem::size_of::<f64>();
        let plan = MemoryPlan::new(budget, state, setup.n_steps)?;
        let mut schedule = revolve(setup.n_steps, plan.slots)
            .map_err(|e| Tg1dError::input("memory_budget", e.to_string()))?;
        schedule.actions.shrink_to_fit();
        let split = schedule
            .actions
            .iter()
            .position(|a| matches!(a, Action::Reverse { .. }))
            .unwrap_or(schedule.actions.len());
        let len = setup.state_len();
        let ticker = Ticker::new(setup.n_nodes());
        Ok(GradientRun {
            plan,
            store: SnapshotStore::new(len),
            work: AVec::zeros(len),
            next: AVec::zeros(len),
            nw: NetWorkspace::for_forward(&setup),
            ub_final: vec![[[0.0; 2]; 2]; setup.n_vessels()],
            final_state: Vec::new(),
            misfit: None,
            meshes,
            beta1: vec![true; setup.n_vessels()],
            terminal: None,
            shapes,
            setup,
            ops,
            clin,
            schedule,
            split,
            ticker,
        })
    }

    /// Write the snapshots with streaming stores (`true`) or step into them (`false`) whatever
    /// the sizes (the default is chosen from them, see the performance notes): for tests and
    /// measurements, the results are bitwise the same.
    pub fn set_streaming_stores(&mut self, on: bool) {
        self.store.set_streaming(on);
    }

    /// Memory and recomputation figures.
    pub fn stats(&self) -> RunStats {
        RunStats {
            n_steps: self.setup.n_steps,
            slots: self.schedule.slots,
            slots_used: self.schedule.max_slots_used,
            bytes_held: self
                .plan
                .bytes_held(self.schedule.max_slots_used, self.schedule_bytes()),
            schedule_bytes: self.schedule_bytes(),
            forward_steps: self.schedule.forward_steps + 1,
            recomputed_steps: self.schedule.recomputed_steps,
        }
    }

    fn schedule_bytes(&self) -> usize {
        self.schedule.actions.capacity() * std::mem::size_of::<Action>()
    }

    fn apply_storage(&mut self, act: Action) -> Result<()> {
        self.store
            .apply(act, &self.work, self.schedule.max_slots_used)
    }

    /// Add the observations of state `u` (step k) to the model values (and to the window
    /// integrals of the clinical terms).
    fn observe(
        ops: &mut [(usize, ObsOperator)],
        clin: &mut Option<ClinicalOp>,
        s: &NetSetup,
        k: usize,
        u: &[f64],
    ) {
        for (v, op) in ops.iter_mut() {
            let (a, q) = s.parts(*v, u);
            op.accumulate(k, a, q);
        }
        if let Some(c) = clin {
            c.accumulate(s, k, u);
        }
    }

    /// Step k from the working state into `next` (which becomes the working state), or into
    /// slot `into` (the working state then lives there); observe `U^{k+1}` if asked.
    fn step_once(&mut self, k: usize, into: Option<usize>, observe: bool) -> Result<()> {
        let (s, nw, st) = (&self.setup, &mut self.nw, &mut self.store);
        match (st.current(), into) {
            (None, None) => {
                net_step(s, nw, k, &self.work, &mut self.next)?;
                std::mem::swap(&mut self.work, &mut self.next);
            }
            (Some(c), None) => {
                net_step(s, nw, k, st.slot(c), &mut self.work)?;
                st.release();
            }
            (None, Some(d)) => {
                net_step(s, nw, k, &self.work, st.slot_mut(d))?;
                st.hold(d);
            }
            (Some(c), Some(d)) => {
                let (src, dst) = st.pair(c, d);
                net_step(s, nw, k, src, dst)?;
                st.hold(d);
            }
        }
        if observe {
            let u = self.store.working(&self.work);
            GradientRun::observe(&mut self.ops, &mut self.clin, &self.setup, k + 1, u);
        }
        Ok(())
    }

    fn advance(&mut self, from: usize, to: usize, observe: bool) -> Result<()> {
        for k in from..to {
            self.ticker.tick()?;
            self.step_once(k, None, observe)?;
        }
        Ok(())
    }

    /// The first sweep: J (and every snapshot the backward sweep needs).
    pub fn forward(&mut self) -> Result<Misfit> {
        let ns = self.setup.n_steps;
        for (_, op) in self.ops.iter_mut() {
            op.reset();
        }
        if let Some(c) = &mut self.clin {
            c.reset();
        }
        self.work.copy_from_slice(&self.setup.initial());
        self.setup.check_state(0, &self.work)?;
        GradientRun::observe(&mut self.ops, &mut self.clin, &self.setup, 0, &self.work);
        self.store.ensure(self.schedule.max_slots_used)?;
        self.store
            .start_sweep(self.schedule.max_slots_used, self.plan.state_bytes);
        let mut idx = 0;
        while idx < self.split {
            let act = self.schedule.actions[idx];
            match act {
                Action::Advance { from, to } => {
                    // a step whose result is stored next goes straight into its slot
                    match self.schedule.actions.get(idx + 1) {
                        Some(&Action::Store { slot, step })
                            if step == to
                                && self.store.current() != Some(slot)
                                && !self.store.streaming() =>
                        {
                            self.advance(from, to - 1, true)?;
                            self.ticker.tick()?;
                            self.step_once(to - 1, Some(slot), true)?;
                            idx += 1;
                        }
                        _ => self.advance(from, to, true)?,
                    }
                }
                _ => self.apply_storage(act)?,
            }
            idx += 1;
        }
        // the last step, into `next`, keeping U^{Nt-1} as the working state
        {
            let u = self.store.working(&self.work);
            net_step(&self.setup, &mut self.nw, ns - 1, u, &mut self.next)?;
            self.setup.check_state(ns, &self.next)?;
            GradientRun::observe(&mut self.ops, &mut self.clin, &self.setup, ns, &self.next);
            self.setup.end_values(&self.next, &mut self.ub_final);
            // (kept for the pressure data's sources, the viscous step's reverse and
            // `end_states`)
            self.final_state.clear();
            self.final_state.extend_from_slice(&self.next);
        }
        // (the buffer's pages are in now)
        self.store.end_sweep();
        let m = self.finish()?;
        self.misfit = Some(m);
        Ok(m)
    }

    fn finish(&mut self) -> Result<Misfit> {
        finish_ops(&self.setup, &mut self.ops, self.clin.as_mut())
    }

    /// The state `U^{Nt}` after the last step of the forward sweep, as (area, flux) per vessel
    /// in the network's order: the initial state of a run that continues this one (the
    /// periodic restart of [`crate::optim::estimate_network`]). Empty before the forward sweep.
    pub fn end_states(&self) -> Vec<(Vec<f64>, Vec<f64>)> {
        if self.final_state.is_empty() {
            return Vec::new();
        }
        (0..self.setup.n_vessels())
            .map(|v| {
                let (a, q) = self.setup.parts(v, &self.final_state);
                (a.to_vec(), q.to_vec())
            })
            .collect()
    }

    /// Differentiate `J + <mu, U^{Nt}>` instead of `J`: `mu` (per vessel in the network's order,
    /// the weights of its final areas and fluxes) is added to the adjoint of the final state
    /// before the backward sweep (None: J alone). The sweep then gives, in the initial-state
    /// entries, `dJ/dU^0 + (dU^{Nt}/dU^0)^T mu`, and in the others `dJ/dtheta + (dU^{Nt}/dtheta)^T
    /// mu`: the transposed cycle map of the periodic gradient ([`super::periodic`]).
    pub fn set_terminal_adjoint(&mut self, mu: Option<&[(Vec<f64>, Vec<f64>)]>) -> Result<()> {
        let Some(mu) = mu else {
            self.terminal = None;
            return Ok(());
        };
        let nv = self.setup.n_vessels();
        if mu.len() != nv {
            return Err(Tg1dError::input(
                "terminal adjoint",
                format!("has {} vessels, the network {nv}", mu.len()),
            ));
        }
        let bl = BarLayout::new(&self.setup);
        let mut bar = vec![0.0; bl.len];
        for (v, (ma, mq)) in mu.iter().enumerate() {
            let (ab, qb) = bl.parts_mut(v, &mut bar);
            if ma.len() != ab.len() || mq.len() != qb.len() {
                return Err(Tg1dError::input(
                    "terminal adjoint",
                    format!(
                        "of vessel '{}' has {} and {} values, the vessel {} nodes",
                        self.setup.names[v],
                        ma.len(),
                        mq.len(),
                        ab.len()
                    ),
                ));
            }
            ab.copy_from_slice(ma);
            qb.copy_from_slice(mq);
        }
        self.terminal = Some(bar);
        Ok(())
    }

    /// The backward sweep (after [`GradientRun::forward`]): dJ with respect to every input of
    /// the first (for a single-vessel problem: the only) vessel.
    pub fn backward(&mut self) -> Result<InputVector> {
        Ok(self.backward_network()?.swap_remove(0))
    }

    /// Step the vessels `0..cut` on this thread and the others on a helper, whatever the
    /// network's size and the process setting (tests of the two-core sweeps); `false` if the
    /// cut leaves a group empty (nothing changes then).
    #[doc(hidden)]
    pub fn use_two_cores_at(&mut self, cut: usize) -> bool {
        match NetWorkspace::two_cores_at(&self.setup, cut) {
            Some(nw) => {
                self.nw = nw;
                true
            }
            None => false,
        }
    }

    /// Which vessels' `beta1` adjoint the backward sweep computes (all by default). It costs a
    /// logarithm per node and step; a vessel left out gets `beta1 = NaN` in its gradient (a
    /// vessel built from the paper's `beta` has `beta1 = 1/2` fixed and reports 0 either way).
    pub fn beta1_wanted(&mut self, wanted: &[bool]) -> Result<()> {
        if wanted.len() != self.setup.n_vessels() {
            return Err(Tg1dError::input(
                "beta1_wanted",
                format!(
                    "has {} entries for {} vessels",
                    wanted.len(),
                    self.setup.n_vessels()
                ),
            ));
        }
        self.beta1.copy_from_slice(wanted);
        Ok(())
    }

    /// The backward sweep: dJ with respect to every input of every vessel, in the network's
    /// order.
    pub fn backward_network(&mut self) -> Result<Vec<InputVector>> {
        if self.misfit.is_none() {
            self.forward()?;
        }
        let nv = self.setup.n_vessels();
        let bl = BarLayout::new(&self.setup);
        let mut aw: Vec<AdjWorkspace> = (0..nv)
            .map(|v| AdjWorkspace::new(self.setup.vessel(v).n))
            .collect();
        let mut jb = JunctionBars::new(self.setup.max_junction_ends(), self.setup.n_vessels());
        let mut acc: Vec<GradAcc> = (0..nv)
            .map(|v| {
                let mut a = GradAcc::new(self.setup.vessel(v));
                a.with_beta1 &= self.beta1[v];
                a
            })
            .collect();
        let mut bar_next = AVec::zeros(bl.len);
        let mut bar = AVec::zeros(bl.len);
        if let Some(t) = &self.terminal {
            bar_next.copy_from_slice(t);
        }
        for (v, op) in &self.ops {
            let (ab, qb) = bl.parts_mut(*v, &mut bar_next);
            let a_final = if op.has_pressure() {
                self.setup.parts(*v, &self.final_state).0
            } else {
                &[]
            };
            let g = &mut acc[*v];
            op.add_source(
                self.setup.n_steps,
                a_final,
                ab,
                qb,
                &mut g.a0,
                &mut g.b0,
                &mut g.beta1,
            );
        }
        if let Some(c) = &self.clin {
            let ns = self.setup.n_steps;
            clinical_source(
                c,
                &self.setup,
                &bl,
                ns,
                &self.final_state,
                &mut bar_next,
                &mut acc,
            );
        }
        // the viscous step of visco-elastic vessels: its reverse comes first in each reversed
        // step, from the state after the step (docs/model.md §14)
        let mut vlin = vec![ViscoLin::default(); nv];
        let n_steps = self.setup.n_steps;
        if n_steps > 0 {
            reverse_visco(
                &self.setup,
                &bl,
                &mut vlin,
                &self.final_state,
                &mut bar_next,
                &mut acc,
            );
        }
        let mut ub_next = self.ub_final.clone();
        for idx in self.split..self.schedule.actions.len() {
            let act = self.schedule.actions[idx];
            match act {
                Action::Advance { from, to } => self.advance(from, to, false)?,
                Action::Reverse { step: k } => {
                    self.ticker.tick()?;
                    // the state restored two reversals ahead (full history alternates Restore
                    // and Reverse), else the next one, on its way to the caches while this one
                    // runs (see prefetch)
                    let ahead = |j: usize| match self.schedule.actions.get(idx + j) {
                        Some(&Action::Restore { slot, .. }) => Some(slot),
                        _ => None,
                    };
                    if let Some(slot) = ahead(3).or_else(|| ahead(1)) {
                        prefetch(self.store.slot(slot));
                    }
                    // (reverse_net_step writes the adjoint of U^k: no zeroing)
                    {
                        let u = self.store.working(&self.work);
                        reverse_net_step(
                            &self.setup,
                            &bl,
                            &mut aw,
                            &mut jb,
                            k,
                            u,
                            &ub_next,
                            &mut bar_next,
                            &mut bar,
                            &mut acc,
                            self.nw.two.as_deref_mut(),
                        )?;
                        for (v, op) in &self.ops {
                            let (a, _) = self.setup.parts(*v, u);
                            let (ab, qb) = bl.parts_mut(*v, &mut bar);
                            let g = &mut acc[*v];
                            op.add_source(k, a, ab, qb, &mut g.a0, &mut g.b0, &mut g.beta1);
                        }
                        if let Some(c) = &self.clin {
                            clinical_source(c, &self.setup, &bl, k, u, &mut bar, &mut acc);
                        }
                        if k > 0 {
                            // U^k came out of step k - 1's viscous correction
                            reverse_visco(&self.setup, &bl, &mut vlin, u, &mut bar, &mut acc);
                        }
                        self.setup.end_values(u, &mut ub_next);
                    }
                    std::mem::swap(&mut bar, &mut bar_next);
                }
                _ => self.apply_storage(act)?,
            }
        }
        // bar_next now holds the adjoint of U^0
        let mut out = Vec::with_capacity(nv);
        for (v, mut acc) in acc.into_iter().enumerate() {
            let st = self.setup.vessel(v);
            let mut g = self.shapes[v].clone();
            acc.consts.sum_nodes();
            let b1_consts = super::kernel::constants_pullback(
                &st.nc,
                &acc.consts,
                &st.a0,
                &st.b0,
                &st.da0,
                &st.db0,
                st.sc.beta1,
                st.sc.rho,
                &mut acc.a0,
                &mut acc.b0,
                &mut acc.da0,
                &mut acc.db0,
            );
            acc.alpha += acc.consts.alpha;
            acc.kr += acc.consts.kr;
            acc.beta1 += b1_consts;
            g.a0.copy_from_slice(&acc.a0);
            g.beta0.copy_from_slice(&acc.b0);
            let mesh = &self.meshes[v];
            mesh.derivative_transpose_add(&acc.da0, &mut g.a0);
            mesh.derivative_transpose_add(&acc.db0, &mut g.beta0);
            g.alpha = acc.alpha;
            // a vessel built from beta fixes beta1 = 1/2: its adjoint is not computed; one
            // left out by `beta1_wanted` says so with NaN
            g.beta1 = if acc.with_beta1 {
                acc.beta1
            } else if self.setup.vessel(v).beta_vessel.is_none() {
                f64::NAN
            } else {
                0.0
            };
            g.kr = acc.kr;
            g.inlet = acc.inlet;
            g.outlet = acc.outlet;
            let s_n = st.n;
            let (ab, qb) = bl.parts_mut(v, &mut bar_next);
            g.initial_area.copy_from_slice(ab);
            g.initial_flux.copy_from_slice(qb);
            g.initial_area[0] += acc.u0_in[0];
            g.initial_flux[0] += acc.u0_in[1];
            if !g.windkessel.is_empty() {
                g.windkessel.copy_from_slice(&acc.wk);
            }
            g.initial_area[s_n - 1] += acc.u0_out[0];
            g.initial_flux[s_n - 1] += acc.u0_out[1];
            g.rt = acc.rt;
            g.wall_viscosity = acc.gamma;
            out.push(g);
        }
        Ok(out)
    }

    /// Model values at the observations after [`GradientRun::forward`] (the first set's).
    pub fn model_values(&self) -> (&[f64], &[f64]) {
        self.ops[0].1.model_values()
    }

    /// The model values of the measured clinical terms after [`GradientRun::forward`] (in the
    /// order of the sets and their items; systolic before diastolic); empty without any.
    pub fn clinical_values(&self) -> &[f64] {
        self.clin.as_ref().map_or(&[], |c| c.model_values())
    }

    /// Model values at every observation set after [`GradientRun::forward`].
    pub fn model_values_all(&self) -> Vec<(&[f64], &[f64])> {
        self.ops.iter().map(|(_, op)| op.model_values()).collect()
    }
}

/// The clinical terms' sources at step k: `u` the network state of step k (the final state at
/// `k = Nt`; only pressure sites read it), `bar` the adjoint of U^k.
fn clinical_source(
    c: &ClinicalOp,
    s: &NetSetup,
    bl: &BarLayout,
    k: usize,
    u: &[f64],
    bar: &mut [f64],
    acc: &mut [GradAcc],
) {
    for (v, g) in acc.iter_mut().enumerate() {
        let a = if u.is_empty() {
            &[][..]
        } else {
            s.parts(v, u).0
        };
        let (ab, qb) = bl.parts_mut(v, bar);
        c.add_source(v, k, a, ab, qb, &mut g.a0, &mut g.b0, &mut g.beta1);
    }
}

/// Give the calling thread's spare snapshot buffer back to the system. Each thread keeps the
/// snapshot buffer of its last gradient (up to 64 MiB) for a next one of the same size, which
/// then costs no fresh pages (an optimizer asks for one gradient after another of the same
/// size); call this when no more gradients are coming and the memory matters.
pub fn release_snapshot_buffer() {
    PageBuf::release_spare();
}

/// J, dJ/d(every input), and the memory figures, in one forward and one backward sweep.
pub fn gradient(
    problem: &Problem,
    obs: &Observations,
    budget: Option<usize>,
) -> Result<(Misfit, InputVector, RunStats)> {
    let mut run = GradientRun::new(problem, obs, budget)?;
    let m = run.forward()?;
    let g = run.backward()?;
    Ok((m, g, run.stats()))
}

/// J alone (one forward run, no history kept).
pub fn misfit(problem: &Problem, obs: &Observations) -> Result<Misfit> {
    let s = NetSetup::from_problem(problem)?;
    net_misfit(&s, &[(0, obs)])
}

/// J, dJ/d(every input of every vessel), and the memory figures of a network problem, for
/// observation sets bound to its vessels.
pub fn gradient_network(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    budget: Option<usize>,
) -> Result<(Misfit, Vec<InputVector>, RunStats)> {
    let mut run = GradientRun::new_network(problem, obs, budget)?;
    let m = run.forward()?;
    let g = run.backward_network()?;
    Ok((m, g, run.stats()))
}

/// [`gradient_network`] computing the `beta1` adjoint only where `beta1[v]` (see
/// [`GradientRun::beta1_wanted`]; the others' `beta1` entries are NaN).
pub fn gradient_network_beta1(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    budget: Option<usize>,
    beta1: &[bool],
) -> Result<(Misfit, Vec<InputVector>, RunStats)> {
    let mut run = GradientRun::new_network(problem, obs, budget)?;
    run.beta1_wanted(beta1)?;
    let m = run.forward()?;
    let g = run.backward_network()?;
    Ok((m, g, run.stats()))
}

/// J alone for a network problem (one forward run, no history kept).
pub fn misfit_network(problem: &NetProblem, obs: &[(usize, &Observations)]) -> Result<Misfit> {
    let s = NetSetup::new(problem)?;
    net_misfit(&s, obs)
}

fn net_misfit(s: &NetSetup, obs: &[(usize, &Observations)]) -> Result<Misfit> {
    let mut ops = bind_observations(s, obs)?;
    let mut clin = bind_clinical(s, obs)?;
    let mut u = s.initial();
    s.check_state(0, &u)?;
    let mut un = AVec::zeros(s.state_len());
    let mut nw = NetWorkspace::for_forward(s);
    GradientRun::observe(&mut ops, &mut clin, s, 0, &u);
    let mut ticker = Ticker::new(s.n_nodes());
    for k in 0..s.n_steps {
        ticker.tick()?;
        net_step(s, &mut nw, k, &u, &mut un)?;
        std::mem::swap(&mut u, &mut un);
        if ops.iter().any(|(_, op)| op.touches(k + 1))
            || clin.as_ref().is_some_and(|c| c.touches(k + 1))
        {
            GradientRun::observe(&mut ops, &mut clin, s, k + 1, &u);
        }
    }
    s.check_state(s.n_steps, &u)?;
    finish_ops(s, &mut ops, clin.as_mut())
}

/// J of the observation sets once every step is accumulated: one set's own (its messages name
/// its vessel), or the sums over several sets and the clinical terms.
pub(crate) fn finish_ops(
    s: &NetSetup,
    ops: &mut [(usize, ObsOperator)],
    clin: Option<&mut ClinicalOp>,
) -> Result<Misfit> {
    let nv = s.n_vessels();
    if let ([(v, op)], None) = (&mut *ops, &clin) {
        let v = *v;
        return op.finish().map_err(|e| e.in_vessel(&s.names[v], nv));
    }
    let (mut num, mut den) = (0.0, 0.0);
    for (_, op) in ops.iter_mut() {
        num += op.finish_sum();
        den += op.denom();
    }
    if let Some(c) = clin {
        let (cn, cd) = c.finish()?;
        num += cn;
        den += cd;
    }
    let one = if let [(v, _)] = ops { Some(*v) } else { None };
    misfit_from_sums(num, den).map_err(|e| match one {
        Some(v) => e.in_vessel(&s.names[v], nv),
        None => e,
    })
}
