//! The sweep: a first forward pass that stores snapshots as the checkpoint schedule says and
//! evaluates J, then the backward pass that runs the schedule's reversals (recomputing from
//! snapshots where the budget did not allow keeping every state).

use super::step::{reverse_step, AdjWorkspace, GradAcc};
use super::InputVector;
use crate::error::{Result, Tg1dError};
use crate::forward::{step, Setup, Workspace};
use crate::history::pages::PageBuf;
use crate::history::{revolve, slots_for_budget, state_bytes, Action, Schedule};
use crate::model::Problem;
use crate::observe::{Misfit, ObsOperator, Observations};
use crate::simd::{staggered_stride, AVec};
use serde::{Deserialize, Serialize};

/// The memory the adjoint uses when no budget is given (2 GiB): every state when they fit,
/// binomial checkpointing inside it when they do not.
pub const DEFAULT_BUDGET: usize = 2 << 30;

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
/// trial point (forward) and pay for the backward sweep only at accepted points.
pub struct GradientRun {
    setup: Setup,
    op: ObsOperator,
    schedule: Schedule,
    split: usize,
    /// the snapshots, slot k at `[w k, w (k + 1))` with `w` the state length (see
    /// [`state_parts`]), one allocation (grown as slots are first filled, in slot order)
    slots: PageBuf,
    /// copy stored states with streaming stores instead of stepping into their slots (see
    /// [`streams`]; chosen at each first sweep)
    stream: bool,
    /// `set_streaming_stores`'s choice, if any
    stream_choice: Option<bool>,
    /// the snapshot buffer is fresh from the system (not yet written)
    slots_fresh: bool,
    work: AVec,
    next: AVec,
    /// `Some(k)`: the working state is the content of slot k (restored, or stepped into it,
    /// without a copy), `work` is stale
    cur: Option<usize>,
    ws: Workspace,
    ub_final: [[f64; 2]; 2],
    /// the area of the final state (pressure observations at the last step need it)
    final_area: Vec<f64>,
    misfit: Option<Misfit>,
    problem: Problem,
}

impl Drop for GradientRun {
    /// The snapshot buffer becomes this thread's spare one (see `history::pages`).
    fn drop(&mut self) {
        std::mem::replace(&mut self.slots, PageBuf::zeros(0)).give_back();
    }
}

/// Ask the processor to bring `v` into L2 (no effect on results; nothing on other
/// architectures than x86-64). The backward sweep reads the snapshots in decreasing step order,
/// each in increasing addresses, a pattern the hardware prefetchers do not follow from one
/// state to the next: measured (`split -- 128 16000`), the backward sweep 2.10 -> 1.55
/// forwards with the next state prefetched during a reversal, 1.48 with the one after it
/// (hint T1: T0 was slower at N = 1024, its 16 KiB pushing the sweep's data out of L1).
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

/// Whether the first sweep writes its snapshots with streaming stores ([`PageBuf::stream_from`],
/// a copy from the working state) rather than stepping straight into their slots: for
/// snapshot buffers of more than 8 MiB (four times this machine's L2) of states of at least
/// 4 KiB (256 nodes), and for any buffer of more than 32 MiB. Measured (`cargo run --release
/// -p tg1d-benches --bin split -- N STEPS`, the first sweep in forwards, plain -> streaming):
/// N = 1024, 1000 steps 1.25 -> 1.09, 2000 steps 1.23 -> 1.10; N = 512, 2000 steps 1.24 ->
/// 1.12; N = 256, 8000 steps 1.22-1.31 -> 1.11-1.14; N = 128, 30 000 steps (63 MB) 1.42 ->
/// 1.11, 16 000 steps (34 MB) 1.17 -> 1.11; N = 1024, 250 and 500 steps and N = 128, 8000 steps
/// (17 MB) the same either way; N = 128, 4000 steps (8 MB): slower (the backward sweep 1.27 ->
/// 1.37). Only into a buffer whose pages are in (a thread's spare, or a run's second sweep):
/// into fresh pages, which the kernel zeroes as they are first written, streaming stores were
/// slower (N = 128, 200 000 steps: first sweep 1.36-1.39 -> 1.56). Results are bitwise the
/// same either way.
fn streams(slots_used: usize, n_nodes: usize) -> bool {
    let state = state_bytes(n_nodes);
    let bytes = slots_used.saturating_mul(state);
    (state >= 4096 && bytes > 8 << 20) || bytes > 32 << 20
}

/// Offset of the flux part of a stored state of n nodes: the area at `[0, n)`, the flux at
/// `[off, off + n)`, `off` a multiple of four (both parts aligned); the state is `2 off` long.
fn flux_offset(n: usize) -> usize {
    n.div_ceil(4) * 4
}

/// The (area, flux) parts of a state.
fn state_parts(v: &[f64], n: usize) -> (&[f64], &[f64]) {
    let off = flux_offset(n);
    (&v[..n], &v[off..off + n])
}

/// The working state: slot `cur` of the snapshot buffer, or `work` (a free function over the
/// fields, so that the other fields stay free to borrow).
fn working_state<'a>(cur: Option<usize>, slots: &'a [f64], work: &'a [f64]) -> &'a [f64] {
    let w = work.len();
    match cur {
        Some(c) => &slots[c * w..(c + 1) * w],
        None => work,
    }
}

/// [`state_parts`], mutable.
fn split_state(v: &mut [f64], n: usize) -> (&mut [f64], &mut [f64]) {
    let off = flux_offset(n);
    let (a, q) = v.split_at_mut(off);
    (&mut a[..n], &mut q[..n])
}

impl GradientRun {
    /// Prepare a gradient of the misfit of `obs` for `problem`, holding at most `budget` bytes
    /// of states (None: full history when it fits in 2 GiB, binomial checkpointing inside 2 GiB otherwise).
    pub fn new(
        problem: &Problem,
        obs: &Observations,
        budget: Option<usize>,
    ) -> Result<GradientRun> {
        let setup = Setup::new(problem)?;
        let op = ObsOperator::new(obs, &setup)?;
        let n = setup.n;
        // two adjoint states and the schedule (at most 4 actions per step) are held besides
        // the forward states; without a budget, full history when it fits in DEFAULT_BUDGET,
        // checkpointing within it when it does not
        let schedule_bound = 4 * setup.n_steps * std::mem::size_of::<Action>();
        let given = budget;
        let budget = budget.unwrap_or(DEFAULT_BUDGET);
        let budget_states = Some(budget.saturating_sub(2 * state_bytes(n) + schedule_bound));
        let slots = slots_for_budget(budget_states, n, setup.n_steps).ok_or_else(|| {
            Tg1dError::input(
                "memory_budget",
                format!(
                    "{} bytes{} cannot hold the 5 states of {} bytes and the schedule ({} bytes) the adjoint needs at least -- give at least {} bytes",
                    budget,
                    if given.is_none() { " (the default budget)" } else { "" },
                    state_bytes(n),
                    schedule_bound,
                    5 * state_bytes(n) + schedule_bound
                ),
            )
        })?;
        let mut schedule = revolve(setup.n_steps, slots)
            .map_err(|e| Tg1dError::input("memory_budget", e.to_string()))?;
        schedule.actions.shrink_to_fit();
        let split = schedule
            .actions
            .iter()
            .position(|a| matches!(a, Action::Reverse { .. }))
            .unwrap_or(schedule.actions.len());
        Ok(GradientRun {
            slots: PageBuf::zeros(0),
            stream: false,
            stream_choice: None,
            slots_fresh: true,
            cur: None,
            work: AVec::zeros(2 * flux_offset(n)),
            next: AVec::zeros(2 * flux_offset(n)),
            ws: Workspace::new(n),
            ub_final: [[0.0; 2]; 2],
            final_area: Vec::new(),
            misfit: None,
            problem: problem.clone(),
            setup,
            op,
            schedule,
            split,
        })
    }

    /// Write the snapshots with streaming stores (`true`) or step into them (`false`) whatever
    /// the sizes (the default is chosen from them, see the performance notes): for tests and
    /// measurements, the results are bitwise the same.
    pub fn set_streaming_stores(&mut self, on: bool) {
        self.stream_choice = Some(on);
    }

    /// Memory and recomputation figures.
    pub fn stats(&self) -> RunStats {
        let n = self.setup.n;
        RunStats {
            n_steps: self.setup.n_steps,
            slots: self.schedule.slots,
            slots_used: self.schedule.max_slots_used,
            bytes_held: (self.schedule.max_slots_used + 4) * state_bytes(n) + self.schedule_bytes(),
            schedule_bytes: self.schedule_bytes(),
            forward_steps: self.schedule.forward_steps + 1,
            recomputed_steps: self.schedule.recomputed_steps,
        }
    }

    fn schedule_bytes(&self) -> usize {
        self.schedule.actions.capacity() * std::mem::size_of::<Action>()
    }

    /// The snapshot buffer, every slot the schedule uses: the thread's spare buffer when it has
    /// this size (see `history::pages`; every slot is written before it is read), fresh pages
    /// from the system otherwise.
    fn ensure_slots(&mut self) {
        let need = self.schedule.max_slots_used * self.work.len();
        if self.slots.len() < need {
            std::mem::replace(&mut self.slots, PageBuf::zeros(0)).give_back();
            self.slots = PageBuf::take(need);
            self.slots_fresh = self.slots.is_fresh();
        }
    }

    fn apply_storage(&mut self, act: Action) {
        let w = self.work.len();
        match act {
            Action::Store { slot, .. } => {
                self.ensure_slots();
                match self.cur {
                    None if self.stream => self.slots.stream_from(slot * w, &self.work),
                    None => self.slots[slot * w..(slot + 1) * w].copy_from_slice(&self.work),
                    Some(c) if c != slot => self.slots.copy_within(c * w..(c + 1) * w, slot * w),
                    Some(_) => {}
                }
            }
            // no copy: the next step or reversal reads the slot
            Action::Restore { slot, .. } => self.cur = Some(slot),
            _ => {}
        }
    }

    /// Step k from the working state into `next` (which becomes the working state), or into
    /// slot `into` (the working state then lives there); observe `U^{k+1}` if asked.
    fn step_once(&mut self, k: usize, into: Option<usize>, observe: bool) -> Result<()> {
        let n = self.setup.n;
        let w = self.work.len();
        match (self.cur, into) {
            (None, None) => {
                let (a, q) = state_parts(&self.work, n);
                let (an, qn) = split_state(&mut self.next, n);
                step(&self.setup, &mut self.ws, k, a, q, an, qn)?;
                std::mem::swap(&mut self.work, &mut self.next);
            }
            (Some(c), None) => {
                let (a, q) = state_parts(&self.slots[c * w..(c + 1) * w], n);
                let (an, qn) = split_state(&mut self.work, n);
                step(&self.setup, &mut self.ws, k, a, q, an, qn)?;
                self.cur = None;
            }
            (None, Some(d)) => {
                let (a, q) = state_parts(&self.work, n);
                let (an, qn) = split_state(&mut self.slots[d * w..(d + 1) * w], n);
                step(&self.setup, &mut self.ws, k, a, q, an, qn)?;
                self.cur = Some(d);
            }
            (Some(c), Some(d)) => {
                let (lo, hi) = self.slots.split_at_mut(c.max(d) * w);
                let (src, dst): (&[f64], &mut [f64]) = if c < d {
                    (&lo[c * w..(c + 1) * w], &mut hi[..w])
                } else {
                    (&hi[..w], &mut lo[d * w..(d + 1) * w])
                };
                let (a, q) = state_parts(src, n);
                let (an, qn) = split_state(dst, n);
                step(&self.setup, &mut self.ws, k, a, q, an, qn)?;
                self.cur = Some(d);
            }
        }
        if observe {
            let (a, q) = state_parts(working_state(self.cur, &self.slots, &self.work), n);
            self.op.accumulate(k + 1, a, q);
        }
        Ok(())
    }

    fn advance(&mut self, from: usize, to: usize, observe: bool) -> Result<()> {
        for k in from..to {
            self.step_once(k, None, observe)?;
        }
        Ok(())
    }

    /// The first sweep: J (and every snapshot the backward sweep needs).
    pub fn forward(&mut self) -> Result<Misfit> {
        let n = self.setup.n;
        let ns = self.setup.n_steps;
        self.op.reset();
        {
            let (a, q) = split_state(&mut self.work, n);
            a.copy_from_slice(&self.setup.a_init);
            q.copy_from_slice(&self.setup.q_init);
        }
        {
            let (a, q) = state_parts(&self.work, n);
            self.setup.check_state(0, a, q)?;
            self.op.accumulate(0, a, q);
        }
        self.cur = None;
        self.ensure_slots();
        let (slots_used, n_nodes) = (self.schedule.max_slots_used, n);
        self.stream = self
            .stream_choice
            .unwrap_or_else(|| streams(slots_used, n_nodes) && !self.slots_fresh);
        let mut idx = 0;
        while idx < self.split {
            let act = self.schedule.actions[idx];
            match act {
                Action::Advance { from, to } => {
                    // a step whose result is stored next goes straight into its slot
                    match self.schedule.actions.get(idx + 1) {
                        Some(&Action::Store { slot, step })
                            if step == to && self.cur != Some(slot) && !self.stream =>
                        {
                            self.advance(from, to - 1, true)?;
                            self.step_once(to - 1, Some(slot), true)?;
                            idx += 1;
                        }
                        _ => self.advance(from, to, true)?,
                    }
                }
                _ => self.apply_storage(act),
            }
            idx += 1;
        }
        // the last step, into `next`, keeping U^{Nt-1} as the working state
        {
            let (a, q) = state_parts(working_state(self.cur, &self.slots, &self.work), n);
            let (an, qn) = split_state(&mut self.next, n);
            step(&self.setup, &mut self.ws, ns - 1, a, q, an, qn)?;
            self.setup.check_state(ns, an, qn)?;
            self.op.accumulate(ns, an, qn);
            self.ub_final = [[an[0], qn[0]], [an[n - 1], qn[n - 1]]];
            if self.op.has_pressure() {
                self.final_area.clear();
                self.final_area.extend_from_slice(an);
            }
        }
        // (the buffer's pages are in now)
        self.slots_fresh = false;
        let m = self.op.finish()?;
        self.misfit = Some(m);
        Ok(m)
    }

    /// The backward sweep (after [`GradientRun::forward`]): dJ with respect to every input.
    pub fn backward(&mut self) -> Result<InputVector> {
        if self.misfit.is_none() {
            self.forward()?;
        }
        let s_n = self.setup.n;
        let mut aw = AdjWorkspace::new(s_n);
        let mut acc = GradAcc::new(&self.setup);
        // state adjoints: the area part at [0, n), the flux part at [off, off + n), off
        // staggered so that the two parts do not alias modulo 4096 (see simd::staggered_stride)
        let off = staggered_stride(s_n);
        let mut bar_next = AVec::zeros(off + s_n);
        let mut bar = AVec::zeros(off + s_n);
        fn split_bar(v: &mut [f64], off: usize, n: usize) -> (&mut [f64], &mut [f64]) {
            let (x, y) = v.split_at_mut(off);
            (&mut x[..n], y)
        }
        {
            let (ab, qb) = split_bar(&mut bar_next, off, s_n);
            let a_final = &self.final_area;
            self.op.add_source(
                self.setup.n_steps,
                a_final,
                ab,
                qb,
                &mut acc.a0,
                &mut acc.b0,
                &mut acc.beta1,
            );
        }
        let mut ub_next = self.ub_final;
        for idx in self.split..self.schedule.actions.len() {
            let act = self.schedule.actions[idx];
            match act {
                Action::Advance { from, to } => self.advance(from, to, false)?,
                Action::Reverse { step: k } => {
                    // the state restored two reversals ahead (full history alternates Restore
                    // and Reverse), else the next one, on its way to the caches while this one
                    // runs (see prefetch)
                    let ahead = |j: usize| match self.schedule.actions.get(idx + j) {
                        Some(&Action::Restore { slot, .. }) => Some(slot),
                        _ => None,
                    };
                    if let Some(slot) = ahead(3).or_else(|| ahead(1)) {
                        let w = self.work.len();
                        prefetch(&self.slots[slot * w..(slot + 1) * w]);
                    }
                    // (reverse_step writes the adjoint of U^k: no zeroing)
                    {
                        let (a, q) =
                            state_parts(working_state(self.cur, &self.slots, &self.work), s_n);
                        let (anb, qnb) = split_bar(&mut bar_next, off, s_n);
                        let (ab, qb) = split_bar(&mut bar, off, s_n);
                        reverse_step(
                            &self.setup,
                            &mut aw,
                            k,
                            a,
                            q,
                            ub_next,
                            anb,
                            qnb,
                            ab,
                            qb,
                            &mut acc,
                        )?;
                        self.op
                            .add_source(k, a, ab, qb, &mut acc.a0, &mut acc.b0, &mut acc.beta1);
                        ub_next = [[a[0], q[0]], [a[s_n - 1], q[s_n - 1]]];
                    }
                    std::mem::swap(&mut bar, &mut bar_next);
                }
                _ => self.apply_storage(act),
            }
        }
        // bar_next now holds the adjoint of U^0
        let mesh = &self.problem.vessel.mesh;
        let mut g = InputVector::zeros_for(&self.problem);
        let st = &self.setup;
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
        mesh.derivative_transpose_add(&acc.da0, &mut g.a0);
        mesh.derivative_transpose_add(&acc.db0, &mut g.beta0);
        g.alpha = acc.alpha;
        // a vessel built from beta fixes beta1 = 1/2: its adjoint is not computed
        g.beta1 = if acc.with_beta1 { acc.beta1 } else { 0.0 };
        g.kr = acc.kr;
        g.inlet = acc.inlet;
        g.outlet = acc.outlet;
        g.initial_area.copy_from_slice(&bar_next[..s_n]);
        g.initial_flux.copy_from_slice(&bar_next[off..]);
        g.initial_area[0] += acc.u0_in[0];
        g.initial_flux[0] += acc.u0_in[1];
        if !g.windkessel.is_empty() {
            g.windkessel.copy_from_slice(&acc.wk);
        }
        g.initial_area[s_n - 1] += acc.u0_out[0];
        g.initial_flux[s_n - 1] += acc.u0_out[1];
        Ok(g)
    }

    /// Model values at the observations after [`GradientRun::forward`].
    pub fn model_values(&self) -> (&[f64], &[f64]) {
        self.op.model_values()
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
    let s = Setup::new(problem)?;
    let mut op = ObsOperator::new(obs, &s)?;
    let n = s.n;
    // aligned storage, as in the gradient's sweeps (see simd::AVec)
    let (mut a, mut q) = (AVec::from_slice(&s.a_init), AVec::from_slice(&s.q_init));
    s.check_state(0, &a, &q)?;
    let (mut an, mut qn) = (AVec::zeros(n), AVec::zeros(n));
    let mut ws = Workspace::new(n);
    op.accumulate(0, &a, &q);
    for k in 0..s.n_steps {
        step(&s, &mut ws, k, &a, &q, &mut an, &mut qn)?;
        std::mem::swap(&mut a, &mut an);
        std::mem::swap(&mut q, &mut qn);
        if op.touches(k + 1) {
            op.accumulate(k + 1, &a, &q);
        }
    }
    s.check_state(s.n_steps, &a, &q)?;
    op.finish()
}
