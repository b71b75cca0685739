//! The forward model: one Taylor–Galerkin step (docs/model.md §3) with its boundary and
//! compatibility conditions (docs/model.md §4), and the checks made at every step.

pub(crate) mod anderson;
mod boundary;
pub mod junction;
mod kernel;
pub mod net;
pub mod parallel;
pub mod periodic;
pub mod tridiag;
pub(crate) mod visco;

use crate::error::{try_vec, Result, Tg1dError};
use crate::model::{Condition, Problem};
use crate::simd::{blocks, AVec, Real};
use crate::wall_law::{characteristics, kernel, NodeInput, Scalars};
pub(crate) use boundary::{
    boundary_system, boundary_system_with, compat, compat4, solve2x2, solve2x2_transpose,
    windkessel_row_jac, Compat, EndRef,
};
pub(crate) use kernel::{kernel_pass, kernel_pass_checked, kernel_pass_range, KernelOut};
pub use tridiag::MassFactor;

/// Stability limit of the CFL number `max |lambda| dt / h` for this TG2 scheme with consistent
/// mass: `1/sqrt(3)` (von Neumann analysis of the linear scheme; measured by
/// `tests/forward.rs::cfl_limit_is_one_over_sqrt3`).
pub const CFL_LIMIT: f64 = 0.577_350_269_189_625_8;

/// Which end of the vessel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// z = z_0
    Inlet,
    /// z = z_N
    Outlet,
}

impl Side {
    /// "inlet" / "outlet"
    pub fn name(self) -> &'static str {
        match self {
            Side::Inlet => "inlet",
            Side::Outlet => "outlet",
        }
    }
}

/// Kind of physical condition, as the stepper uses it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum BcKind {
    Flux,
    Pressure,
    Area,
    NonReflecting,
    Windkessel,
    /// reflection coefficient `rt` (docs/model.md §9)
    Reflection,
    /// the end sits at a junction of a network: no condition of its own
    Junction,
}

/// A boundary condition as the stepper uses it: the datum of step n (at `t^{n+1}`) is the
/// linear interpolation of the samples.
#[derive(Clone, Debug)]
pub(crate) struct BcData {
    pub kind: BcKind,
    /// Windkessel values (r1, c, r2, p_out)
    pub wk: [f64; 4],
    /// reflection coefficient (0 unless a reflection)
    pub rt: f64,
    series: Option<crate::model::Series>,
    dt: f64,
}

impl BcData {
    /// The end of a vessel that sits at a junction.
    pub(crate) fn junction(dt: f64) -> BcData {
        BcData {
            kind: BcKind::Junction,
            wk: [0.0; 4],
            rt: 0.0,
            series: None,
            dt,
        }
    }

    fn new(c: &Condition, dt: f64, n_steps: usize, side: Side) -> Result<BcData> {
        let kind = match c {
            Condition::Flux(_) => BcKind::Flux,
            Condition::Pressure(_) => BcKind::Pressure,
            Condition::Area(_) => BcKind::Area,
            Condition::NonReflecting => BcKind::NonReflecting,
            Condition::Windkessel(_) => BcKind::Windkessel,
            Condition::Reflection(_) => BcKind::Reflection,
        };
        let rt = match c {
            Condition::Reflection(rt) => *rt,
            _ => 0.0,
        };
        let wk = match c {
            Condition::Windkessel(w) => [w.r1, w.c, w.r2, w.p_out],
            _ => [0.0; 4],
        };
        let series = c.series().cloned();
        // Problem::validate checked the coverage of every step; check again (a Setup is cheap)
        if let Some(s) = &series {
            for t in [dt, n_steps as f64 * dt] {
                if s.weights(t).is_none() {
                    return Err(Tg1dError::data(
                        format!("{} {}", side.name(), c.kind()),
                        format!("no sample covers t = {t:e} -- extend the samples"),
                    ));
                }
            }
        }
        Ok(BcData {
            kind,
            wk,
            rt,
            series,
            dt,
        })
    }

    /// Interpolation weights of the datum of step n (at `t^{n+1}`): `(k, w)` with
    /// `value = (1 - w) v[k] + w v[k+1]`. Computed on the fly (a binary search), so that a
    /// long run keeps no per-step table.
    #[inline]
    pub fn weights(&self, n: usize) -> (usize, f64) {
        match &self.series {
            Some(s) => s
                .weights((n + 1) as f64 * self.dt)
                .unwrap_or((s.t.len() - 2, 1.0)),
            None => (0, 0.0),
        }
    }

    /// The sample values.
    #[inline]
    pub fn samples(&self) -> &[f64] {
        self.series.as_ref().map_or(&[], |s| &s.v)
    }

    /// The datum for step n.
    #[inline]
    pub fn value(&self, n: usize) -> f64 {
        self.value_at(self.weights(n))
    }

    /// The datum for interpolation weights `(k, w)` (of [`BcData::weights`]).
    #[inline]
    pub fn value_at(&self, (k, w): (usize, f64)) -> f64 {
        let v = self.samples();
        (1.0 - w) * v[k] + w * v[k + 1]
    }
}

/// Everything about a run that does not depend on the state: fields and their nodal
/// derivatives, the factored mass matrix, boundary interpolation weights.
#[derive(Clone, Debug)]
pub struct Setup {
    pub(crate) n: usize,
    pub(crate) z: Vec<f64>,
    pub(crate) h: AVec,
    /// `1 / h`
    pub(crate) ih: AVec,
    /// `h / 3` and `h / 6` (the mass matrix entries of an element)
    pub(crate) h3: AVec,
    pub(crate) h6: AVec,
    pub(crate) a0: Vec<f64>,
    pub(crate) b0: Vec<f64>,
    pub(crate) da0: Vec<f64>,
    pub(crate) db0: Vec<f64>,
    pub(crate) sc: Scalars,
    pub(crate) pext: f64,
    pub(crate) dt: f64,
    pub(crate) n_steps: usize,
    pub(crate) mass: MassFactor,
    /// `CFL_LIMIT * min(h_left, h_right) / dt` at every node
    pub(crate) lim_h: Vec<f64>,
    pub(crate) inlet: BcData,
    pub(crate) outlet: BcData,
    /// initial state at the inlet and outlet nodes (non-reflecting conditions)
    pub(crate) u0_in: [f64; 2],
    pub(crate) u0_out: [f64; 2],
    pub(crate) a_init: Vec<f64>,
    pub(crate) q_init: Vec<f64>,
    /// per-node constants of the fast kernel (see [`NodeConsts`])
    pub(crate) nc: NodeConsts,
    /// the paper's beta when the vessel was built from it
    pub(crate) beta_vessel: Option<f64>,
    /// the viscous step of a visco-elastic wall (docs/model.md §14), `None` for an elastic one
    pub(crate) visco: Option<visco::Visco>,
}

/// Per-node constants of the hot kernel, so that a node costs one division and one `sqrt`
/// (for `beta1 = 1/2`): with `r = A/A0`, `p = r^beta1`,
/// `f2 = alpha Q u + K (r p - 1)`, `b2 = Kr u + (r p - 1) ca + A (p - 1) e1`,
/// `h21 = G p - alpha u^2`, `bu21 = -Kr u/A + p cb + (p - 1) e1`, where
/// `K = beta0 beta1 A0 / (rho (beta1+1))`, `G = beta0 beta1/rho`, `ca = -(K/A0) A0' - (K/beta0) beta0'`,
/// `cb = -(G/A0) A0'`, `e1 = beta0'/rho` (docs/model.md §1 rearranged).
#[derive(Clone, Debug)]
pub(crate) struct NodeConsts {
    pub(crate) inv_a0: AVec,
    pub(crate) k: AVec,
    pub(crate) g: AVec,
    pub(crate) ca: AVec,
    pub(crate) cb: AVec,
    pub(crate) e1: AVec,
}

impl NodeConsts {
    pub(crate) fn new(
        a0: &[f64],
        b0: &[f64],
        da0: &[f64],
        db0: &[f64],
        sc: &Scalars,
    ) -> NodeConsts {
        let n = a0.len();
        let irho = 1.0 / sc.rho;
        let mut c = NodeConsts {
            inv_a0: AVec::zeros(n),
            k: AVec::zeros(n),
            g: AVec::zeros(n),
            ca: AVec::zeros(n),
            cb: AVec::zeros(n),
            e1: AVec::zeros(n),
        };
        for i in 0..n {
            let k = b0[i] * sc.beta1 * a0[i] * irho / (sc.beta1 + 1.0);
            let g = b0[i] * sc.beta1 * irho;
            c.inv_a0[i] = 1.0 / a0[i];
            c.k[i] = k;
            c.g[i] = g;
            c.ca[i] = -(k / a0[i]) * da0[i] - (k / b0[i]) * db0[i];
            c.cb[i] = -(g / a0[i]) * da0[i];
            c.e1[i] = db0[i] * irho;
        }
        c
    }
}

/// What a kernel pass reads besides the state: the scalars shared by its nodes, the per-node
/// constants and CFL limits. A vessel's ([`Setup::kernel_consts`]) or a network's nodes
/// concatenated when its vessels share the scalars (`net::Fused`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct KernelConsts<'a> {
    pub alpha: f64,
    pub kr: f64,
    pub beta1: f64,
    pub nc: &'a NodeConsts,
    pub lim: &'a [f64],
}

/// `r^beta1` strategies, chosen once per pass (a branch inside the loop would let the
/// compiler evaluate `pow` speculatively for every node).
pub(crate) trait PowB1 {
    fn pow<T: Real>(r: T, beta1: f64) -> T;
}
/// `beta1 = 1/2`
pub(crate) struct SqrtPow;
/// any `beta1`
pub(crate) struct GeneralPow;
impl PowB1 for SqrtPow {
    #[inline(always)]
    fn pow<T: Real>(r: T, _: f64) -> T {
        r.sqrt()
    }
}
impl PowB1 for GeneralPow {
    #[inline(always)]
    fn pow<T: Real>(r: T, beta1: f64) -> T {
        r.powf(beta1)
    }
}

impl Setup {
    /// Precompute what the stepper needs for `problem`.
    pub fn new(problem: &Problem) -> Result<Setup> {
        let (a_init, q_init) = problem.initial_state();
        Setup::for_vessel(
            &problem.vessel,
            Some(&problem.inlet),
            Some(&problem.outlet),
            problem.dt,
            problem.n_steps,
            a_init,
            q_init,
        )
    }

    /// Precompute what the stepper needs for one vessel (validated by the caller) with the
    /// condition at each end (`None`: the end sits at a junction of a network), the run's
    /// `dt` and step count, and the vessel's initial state.
    pub(crate) fn for_vessel(
        v: &crate::model::Vessel,
        start: Option<&Condition>,
        end: Option<&Condition>,
        dt: f64,
        n_steps: usize,
        a_init: Vec<f64>,
        q_init: Vec<f64>,
    ) -> Result<Setup> {
        let mesh = &v.mesh;
        let n = mesh.n_nodes();
        let h = mesh.h().to_vec();
        resolvable_elements(mesh)?;
        let lim_h = (0..n)
            .map(|i| {
                let hl = if i > 0 { h[i - 1] } else { f64::INFINITY };
                let hr = if i < n - 1 { h[i] } else { f64::INFINITY };
                CFL_LIMIT * hl.min(hr) / dt
            })
            .collect();
        let da0 = mesh.derivative(&v.a0);
        let db0 = mesh.derivative(&v.beta0);
        let nc = NodeConsts::new(&v.a0, &v.beta0, &da0, &db0, &v.scalars());
        let bc = |c: Option<&Condition>, side| match c {
            Some(c) => BcData::new(c, dt, n_steps, side),
            None => Ok(BcData::junction(dt)),
        };
        let visco = v
            .is_viscous()
            .then(|| visco::Visco::new(&v.wall_viscosity, &v.a0, &h, v.rho, dt));
        let s = Setup {
            nc,
            visco,
            beta_vessel: v.beta,
            n,
            z: mesh.z().to_vec(),
            mass: MassFactor::new(&h),
            ih: AVec::from_slice(&h.iter().map(|h| 1.0 / h).collect::<Vec<_>>()),
            h3: AVec::from_slice(&h.iter().map(|h| h / 3.0).collect::<Vec<_>>()),
            h6: AVec::from_slice(&h.iter().map(|h| h / 6.0).collect::<Vec<_>>()),
            h: AVec::from_slice(&h),
            a0: v.a0.clone(),
            b0: v.beta0.clone(),
            da0,
            db0,
            sc: v.scalars(),
            pext: v.pext,
            dt,
            n_steps,
            lim_h,
            inlet: bc(start, Side::Inlet)?,
            outlet: bc(end, Side::Outlet)?,
            u0_in: [a_init[0], q_init[0]],
            u0_out: [a_init[n - 1], q_init[n - 1]],
            a_init,
            q_init,
        };
        s.computable_at_rest()?;
        Ok(s)
    }

    /// The wave speeds of the rest state (`A = A0`, `Q = 0`) are finite at every node, with
    /// `lambda2 < 0 < lambda1`: otherwise `area0` or `beta0` is too small or too large to
    /// compute with in double precision (a subnormal `area0` gave NaN wave speeds, reported as
    /// a supercritical inflow at step 0). An `Input` error naming the quantity out of scale.
    fn computable_at_rest(&self) -> Result<()> {
        for i in 0..self.n {
            let ch = characteristics(&self.node_input(i, self.a0[i], 0.0), &self.sc);
            if ch.lambda1.is_finite()
                && ch.lambda2.is_finite()
                && ch.lambda2 < 0.0
                && ch.lambda1 > 0.0
            {
                continue;
            }
            let (a0, b0) = (self.a0[i], self.b0[i]);
            let extreme = |x: f64, unit: f64| (x / unit).log10().abs();
            let name = if extreme(a0, 1.0) >= extreme(b0, 1e5) {
                "area0"
            } else {
                "beta0"
            };
            return Err(Tg1dError::input(
                name,
                format!(
                    "the wave speeds at rest cannot be computed at node {i} (area0 = {a0:e}, beta0 = {b0:e}, beta1 = {}): values of this size are out of reach of double precision -- give area0 in cm^2 and beta0 in dyn/cm^2 of physical size",
                    self.sc.beta1
                ),
            ));
        }
        Ok(())
    }

    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.n
    }

    /// Number of steps of the run.
    pub fn n_steps(&self) -> usize {
        self.n_steps
    }

    /// Initial state.
    pub fn initial(&self) -> (&[f64], &[f64]) {
        (&self.a_init, &self.q_init)
    }

    #[inline(always)]
    pub(crate) fn node_input(&self, i: usize, a: f64, q: f64) -> NodeInput {
        NodeInput {
            a,
            q,
            a0: self.a0[i],
            b0: self.b0[i],
            da0: self.da0[i],
            db0: self.db0[i],
        }
    }

    /// The constants of this vessel's kernel pass.
    #[inline]
    pub(crate) fn kernel_consts(&self) -> KernelConsts<'_> {
        KernelConsts {
            alpha: self.sc.alpha,
            kr: self.sc.kr,
            beta1: self.sc.beta1,
            nc: &self.nc,
            lim: &self.lim_h,
        }
    }

    /// The element geometry of this vessel's assembly.
    #[inline]
    pub(crate) fn elem_geom(&self) -> ElemGeom<'_> {
        let m = self.n - 1;
        ElemGeom {
            dt: self.dt,
            h: &self.h[..m],
            ih: &self.ih[..m],
            h3: &self.h3[..m],
            h6: &self.h6[..m],
        }
    }

    pub(crate) fn bc(&self, side: Side) -> &BcData {
        match side {
            Side::Inlet => &self.inlet,
            Side::Outlet => &self.outlet,
        }
    }

    /// (boundary node, neighbour, element size, sigma) of a side.
    #[inline]
    pub(crate) fn side_nodes(&self, side: Side) -> (usize, usize, f64, f64) {
        match side {
            Side::Inlet => (0, 1, self.h[0], 1.0),
            Side::Outlet => (self.n - 1, self.n - 2, self.h[self.n - 2], -1.0),
        }
    }

    /// The full diagnosis of node i of state (a, q) at step n, on the slow path.
    pub(crate) fn diagnose(&self, step: usize, i: usize, a: f64, q: f64) -> Tg1dError {
        let t = step as f64 * self.dt;
        if !a.is_finite() {
            return Tg1dError::NonFinite {
                quantity: "area",
                node: i,
                step,
                t,
                value: a,
            };
        }
        if !(a > 0.0) {
            return Tg1dError::NegativeArea {
                node: i,
                z: self.z[i],
                step,
                t,
                value: a,
            };
        }
        if !q.is_finite() {
            return Tg1dError::NonFinite {
                quantity: "flux",
                node: i,
                step,
                t,
                value: q,
            };
        }
        let ch = characteristics(&self.node_input(i, a, q), &self.sc);
        if !(ch.lambda2 < 0.0 && ch.lambda1 > 0.0) {
            return Tg1dError::Supercritical {
                node: i,
                step,
                t,
                speed: (q / a).abs(),
                lambda1: ch.lambda1,
                lambda2: ch.lambda2,
            };
        }
        let lmax = ch.lambda1.abs().max(ch.lambda2.abs());
        let hmin = self.lim_h[i] * self.dt / CFL_LIMIT;
        let cfl = lmax * self.dt / hmin;
        Tg1dError::Cfl {
            cfl,
            limit: CFL_LIMIT,
            node: i,
            step,
            dt: self.dt,
            dt_max: 0.9 * CFL_LIMIT * hmin / lmax,
        }
    }

    /// [`Setup::diagnose`] of node i; for a CFL violation the suggested time step and the node
    /// named are those of the worst node of the whole state, so the suggested `dt` passes.
    pub(crate) fn diagnose_state(&self, step: usize, i: usize, a: &[f64], q: &[f64]) -> Tg1dError {
        let mut err = self.diagnose(step, i, a[i], q[i]);
        if let Tg1dError::Cfl { .. } = err {
            let mut worst: Option<Tg1dError> = None;
            let mut best_dt = f64::INFINITY;
            for j in 0..self.n {
                if let Tg1dError::Cfl { dt_max, .. } = self.diagnose(step, j, a[j], q[j]) {
                    // ties (within round-off) keep the first node
                    if dt_max < best_dt * (1.0 - 1e-9) {
                        best_dt = dt_max;
                        worst = Some(self.diagnose(step, j, a[j], q[j]));
                    }
                } else if let e @ (Tg1dError::NegativeArea { .. }
                | Tg1dError::NonFinite { .. }
                | Tg1dError::Supercritical { .. }) = self.diagnose(step, j, a[j], q[j])
                {
                    // a worse failure elsewhere comes first
                    return e;
                }
            }
            if let Some(w) = worst {
                err = w;
            }
        }
        err
    }

    /// Check every node of a state (used for `U^0` and the final state; the stepper checks
    /// `U^n` inside its kernel pass).
    pub fn check_state(&self, step: usize, a: &[f64], q: &[f64]) -> Result<()> {
        for i in 0..self.n {
            if !self.node_ok(i, a[i], q[i]) {
                return Err(self.diagnose_state(step, i, a, q));
            }
        }
        Ok(())
    }

    /// Fast check: positive finite area, finite flux, subcritical, CFL.
    #[inline(always)]
    fn node_ok(&self, i: usize, a: f64, q: f64) -> bool {
        let k = kernel(&self.node_input(i, a, q), &self.sc);
        self.kernel_ok(i, a, q, k.h21)
    }

    /// Checks from kernel values: `h21 = c^2 - alpha u^2 > 0` is exactly `lambda2 < 0 < lambda1`,
    /// and `max|lambda| <= lim` is `(lim - alpha|u|)^2 >= h21 + alpha^2 u^2` with `lim > alpha |u|`.
    #[inline(always)]
    pub(crate) fn kernel_ok(&self, i: usize, a: f64, q: f64, h21: f64) -> bool {
        state_ok(self.lim_h[i], self.sc.alpha, a, q, q / a, h21)
    }
}

/// The checks of [`Setup::kernel_ok`] for one node: `lim = CFL_LIMIT h_min / dt`, `u = q / a`.
#[inline(always)]
fn state_ok(lim: f64, alpha: f64, a: f64, q: f64, u: f64, h21: f64) -> bool {
    let au = alpha * u.abs();
    let s = lim - au;
    a > 0.0 && q.is_finite() && a.is_finite() && h21 > 0.0 && s > 0.0 && s * s >= h21 + au * au
}

/// Scratch arrays of the stepper (allocated once per run, never in the time loop).
#[derive(Clone, Debug)]
pub struct Workspace {
    pub(crate) f2: AVec,
    pub(crate) b2: AVec,
    pub(crate) h21: AVec,
    pub(crate) h22: AVec,
    pub(crate) bu21: AVec,
    pub(crate) bu22: AVec,
    pub(crate) ra: AVec,
    pub(crate) rq: AVec,
}

impl Workspace {
    /// Scratch for `n` nodes.
    pub fn new(n: usize) -> Workspace {
        let z = || AVec::zeros(n);
        Workspace {
            f2: z(),
            b2: z(),
            h21: z(),
            h22: z(),
            bu21: z(),
            bu22: z(),
            ra: z(),
            rq: z(),
        }
    }
}

/// The kernel outputs of one state, every array cut to the node count (so that the passes
/// that read them see their lengths).
#[derive(Clone, Copy, Debug)]
pub(crate) struct KernelView<'a> {
    pub f2: &'a [f64],
    pub b2: &'a [f64],
    pub h21: &'a [f64],
    pub h22: &'a [f64],
    pub bu21: &'a [f64],
    pub bu22: &'a [f64],
}

impl Workspace {
    /// The kernel outputs of the first `n` nodes.
    pub(crate) fn kernel_view(&self, n: usize) -> KernelView<'_> {
        KernelView {
            f2: &self.f2[..n],
            b2: &self.b2[..n],
            h21: &self.h21[..n],
            h22: &self.h22[..n],
            bu21: &self.bu21[..n],
            bu22: &self.bu22[..n],
        }
    }
}

/// The element quantities of the assembly of docs/model.md §3 (the forward and the tangent share them;
/// the adjoint's `element_bar` uses them as sums, with its constants folded):
/// the element means of H and B_U, the differences of Q and F2, `v = B_s/2 + dF/h` and
/// `zfac = -dt + dt^2/2 BU_e22` (so that `Z_n = (A_n, Q_n + zfac B2_n)`). `T` is `f64` (one
/// element) or [`F64x4`] (four consecutive elements).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Element<T> {
    pub h: T,
    pub ih: T,
    pub he21: T,
    pub he22: T,
    pub be21: T,
    pub be22: T,
    pub dq: T,
    pub df2: T,
    pub v1: T,
    pub v2: T,
    pub zfac: T,
}

/// [`Element`] of element e (nodes e, e+1) from the kernel values `k` and the fluxes `q`;
/// with `T = F64x4`, of elements `e..e+4`.
#[inline(always)]
pub(crate) fn element<T: Real>(
    e: usize,
    h: T,
    ih: T,
    dt: f64,
    q: &[f64],
    k: &KernelView,
) -> Element<T> {
    let (ia, ib) = (e, e + 1);
    let half = T::splat(0.5);
    let ld = T::load;
    let he21 = half * (ld(k.h21, ia) + ld(k.h21, ib));
    let he22 = half * (ld(k.h22, ia) + ld(k.h22, ib));
    let be21 = half * (ld(k.bu21, ia) + ld(k.bu21, ib));
    let be22 = half * (ld(k.bu22, ia) + ld(k.bu22, ib));
    let dq = ld(q, ib) - ld(q, ia);
    let df2 = ld(k.f2, ib) - ld(k.f2, ia);
    Element {
        h,
        ih,
        he21,
        he22,
        be21,
        be22,
        dq,
        df2,
        v1: dq * ih,
        v2: half * (ld(k.b2, ia) + ld(k.b2, ib)) + df2 * ih,
        zfac: T::splat(-dt) + T::splat(0.5 * dt * dt) * be22,
    }
}

/// Interior right-hand side of docs/model.md §3 for every interior node, into `ws.ra`, `ws.rq`
/// (indices 1..N-1 used). Assembled element by element:
///
/// for element (a, b) of size h, with `W = dt^2/2 H_e (B_s/2 + dF/h)`, `X = dt^2/4 BU_e dF`,
/// `Z_n = U_n - dt B_n + dt^2/2 BU_e B_n`:
/// row a gets `-dt/2 F_b + W + X + h/3 Z_a + h/6 Z_b`, row b gets `dt/2 F_a - W + X + h/6 Z_a + h/3 Z_b`.
///
/// Four elements at a time: row i is the part of element i-1 (its right node) plus the part of
/// element i (its left node); the right-node parts of a block move up one lane, the last one
/// carried to the next block.
#[inline]
pub(crate) fn assemble_rhs(s: &Setup, ws: &mut Workspace, a: &[f64], q: &[f64]) {
    assemble_rhs_with(&s.elem_geom(), ws, a, q, s.n);
}

crate::cpu::dispatch! {
    /// [`assemble_rhs`] of `n` nodes with element geometry `g` (`n - 1` elements), at the CPU
    /// feature level of the process ([`crate::cpu`]).
    pub(crate) fn assemble_rhs_with(g: &ElemGeom, ws: &mut Workspace, a: &[f64], q: &[f64], n: usize)
        => assemble_rhs_at
}

/// [`assemble_rhs_with`] at level `L`.
#[inline(always)]
fn assemble_rhs_at<L: crate::cpu::Level>(
    g: &ElemGeom,
    ws: &mut Workspace,
    a: &[f64],
    q: &[f64],
    n: usize,
) {
    let m = n - 1;
    // every array sliced to the node count once: no bounds checks in the loop
    let (a, q) = (&a[..n], &q[..n]);
    let Workspace {
        f2,
        b2,
        h21,
        h22,
        bu21,
        bu22,
        ra,
        rq,
        ..
    } = ws;
    let k = KernelView {
        f2: &f2[..n],
        b2: &b2[..n],
        h21: &h21[..n],
        h22: &h22[..n],
        bu21: &bu21[..n],
        bu22: &bu22[..n],
    };
    let (ra, rq) = (&mut ra[..n], &mut rq[..n]);
    let g = ElemGeom {
        dt: g.dt,
        h: &g.h[..m],
        ih: &g.ih[..m],
        h3: &g.h3[..m],
        h6: &g.h6[..m],
    };
    // the right-node parts of the previous element
    let (mut ca, mut cq) = (0.0, 0.0);
    blocks!(m, |e, T| {
        let [la, lq, rqa, rqq] = element_rows::<T>(e, &g, a, q, &k);
        (rqa.shift_in(ca) + la).store(ra, e);
        (rqq.shift_in(cq) + lq).store(rq, e);
        ca = rqa.last();
        cq = rqq.last();
    });
    ra[m] = ca;
    rq[m] = cq;
}

/// The element sizes and the time step, every array cut to the element count.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ElemGeom<'a> {
    pub dt: f64,
    pub h: &'a [f64],
    pub ih: &'a [f64],
    pub h3: &'a [f64],
    pub h6: &'a [f64],
}

/// The parts of the right-hand side of element e: `[row a (A, Q), row b (A, Q)]`
/// (see [`assemble_rhs`]); of elements `e..e+4` with `T = F64x4`.
#[inline(always)]
fn element_rows<T: Real>(e: usize, g: &ElemGeom, a: &[f64], q: &[f64], k: &KernelView) -> [T; 4] {
    let dt = g.dt;
    let sp = T::splat;
    let (hdt2, qdt2, hdt) = (sp(0.5 * dt * dt), sp(0.25 * dt * dt), sp(0.5 * dt));
    let (ia, ib) = (e, e + 1);
    let Element {
        he21,
        he22,
        be21,
        be22,
        dq,
        df2,
        v1,
        v2,
        zfac,
        ..
    } = element(e, T::load(g.h, e), T::load(g.ih, e), dt, q, k);
    let ld = T::load;
    let (qa, qb, aa, ab) = (ld(q, ia), ld(q, ib), ld(a, ia), ld(a, ib));
    let w1 = hdt2 * v2;
    let w2 = hdt2 * (he21 * v1 + he22 * v2);
    let x2 = qdt2 * (be21 * dq + be22 * df2);
    let za2 = qa + zfac * ld(k.b2, ia);
    let zb2 = qb + zfac * ld(k.b2, ib);
    let (h3, h6) = (ld(g.h3, e), ld(g.h6, e));
    [
        -hdt * qb + w1 + h3 * aa + h6 * ab,
        -hdt * ld(k.f2, ib) + w2 + x2 + h3 * za2 + h6 * zb2,
        hdt * qa - w1 + h6 * aa + h3 * ab,
        hdt * ld(k.f2, ia) - w2 + x2 + h6 * za2 + h3 * zb2,
    ]
}

/// Every element size is a normal number (at least `f64::MIN_POSITIVE`, about 2.2e-308): a
/// smaller one has an infinite `1/h` and no time step passes its CFL limit (nodes 5e-324 apart
/// were reported as "use dt <= 0e0"). An `Input` error on `nodes` naming the element.
fn resolvable_elements(mesh: &crate::mesh::Mesh) -> Result<()> {
    let (z, h) = (mesh.z(), mesh.h());
    if let Some(i) = h.iter().position(|h| !(*h >= f64::MIN_POSITIVE)) {
        return Err(Tg1dError::input(
            "nodes",
            format!(
                "the element between z[{i}] = {:e} and z[{}] = {:e} has size {:e}, below the smallest normal number {:e}: its 1/h overflows and no time step passes its CFL limit -- merge such nodes (elements of a size the scheme can resolve)",
                z[i],
                i + 1,
                z[i + 1],
                h[i],
                f64::MIN_POSITIVE
            ),
        ));
    }
    Ok(())
}

/// One step `U^n -> U^{n+1}` (docs/model.md §3–4) of a vessel with a condition at each end: the
/// network step of a network of one vessel ([`net::net_step`]'s phases). `a`, `q` hold `U^n`;
/// the result goes to `an`, `qn`.
pub fn step(
    s: &Setup,
    ws: &mut Workspace,
    n: usize,
    a: &[f64],
    q: &[f64],
    an: &mut [f64],
    qn: &mut [f64],
) -> Result<()> {
    let mut ub = [[0.0; 2]; 2];
    net::vessel_kernel_and_boundaries(s, ws, &mut ub, n, a, q)?;
    net::vessel_interior(s, ws, &ub, a, q, an, qn);
    Ok(())
}

/// The largest trajectory [`simulate`] keeps (8 GiB).
pub const MAX_TRAJECTORY_BYTES: f64 = 8.0 * (1u64 << 30) as f64;

/// What to change when the system refuses the memory of a trajectory.
pub(crate) const TRAJECTORY_FIX: &str = "keep fewer steps (a larger `every`) or free memory";

/// A simulated trajectory, sampled every `every` steps.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// times of the kept steps
    pub t: Vec<f64>,
    /// kept step indices
    pub steps: Vec<usize>,
    /// areas, row-major (n_kept x n_nodes)
    pub area: Vec<f64>,
    /// fluxes, row-major
    pub flux: Vec<f64>,
    /// number of nodes
    pub n_nodes: usize,
}

/// Run `problem` to its end, keeping steps `0, every, 2 every, ...` (and the last step).
pub fn simulate(problem: &Problem, every: usize) -> Result<Trajectory> {
    let setup = Setup::new(problem)?;
    simulate_setup(&setup, every)
}

/// [`simulate`] from a prepared [`Setup`].
pub fn simulate_setup(s: &Setup, every: usize) -> Result<Trajectory> {
    if every == 0 {
        return Err(Tg1dError::input("every", "must be at least 1"));
    }
    let n = s.n;
    let n_keep = s.n_steps / every + 1 + usize::from(s.n_steps % every != 0);
    let bytes = (n_keep as f64) * (n as f64) * 16.0;
    if bytes > MAX_TRAJECTORY_BYTES {
        return Err(Tg1dError::input(
            "every",
            format!(
                "keeping {n_keep} states of {n} nodes needs {:.1} GiB -- keep fewer steps (a larger `every`)",
                bytes / (1u64 << 30) as f64
            ),
        ));
    }
    let mut tr = Trajectory {
        t: try_vec(n_keep, "the trajectory's times", TRAJECTORY_FIX)?,
        steps: try_vec(n_keep, "the trajectory's steps", TRAJECTORY_FIX)?,
        area: try_vec(n_keep * n, "the trajectory's areas", TRAJECTORY_FIX)?,
        flux: try_vec(n_keep * n, "the trajectory's fluxes", TRAJECTORY_FIX)?,
        n_nodes: n,
    };
    // (fresh pages for tens of megabytes: huge ones, see history::pages)
    crate::history::pages::advise_huge_pages(&mut tr.area);
    crate::history::pages::advise_huge_pages(&mut tr.flux);
    // aligned storage, as in the gradient's sweeps (see simd::AVec)
    let (mut a, mut q) = (AVec::from_slice(&s.a_init), AVec::from_slice(&s.q_init));
    s.check_state(0, &a, &q)?;
    let (mut an, mut qn) = (AVec::zeros(n), AVec::zeros(n));
    let mut ws = Workspace::new(n);
    let keep = |k: usize, a: &[f64], q: &[f64], tr: &mut Trajectory| {
        tr.t.push(k as f64 * s.dt);
        tr.steps.push(k);
        tr.area.extend_from_slice(a);
        tr.flux.extend_from_slice(q);
    };
    keep(0, &a, &q, &mut tr);
    let mut ticker = crate::interrupt::Ticker::new(n);
    for k in 0..s.n_steps {
        ticker.tick()?;
        step(s, &mut ws, k, &a, &q, &mut an, &mut qn)?;
        std::mem::swap(&mut a, &mut an);
        std::mem::swap(&mut q, &mut qn);
        if (k + 1) % every == 0 || k + 1 == s.n_steps {
            keep(k + 1, &a, &q, &mut tr);
        }
    }
    s.check_state(s.n_steps, &a, &q)?;
    Ok(tr)
}

#[cfg(test)]
mod tests {
    use super::boundary::windkessel_row;
    use super::*;
    use crate::mesh::Mesh;
    use crate::model::{Series, Vessel, Windkessel};
    use crate::wall_law;

    fn problem(beta1: f64, outlet: Condition) -> Problem {
        let mesh = Mesh::from_nodes(vec![0.0, 0.3, 0.55, 0.9, 1.2]).unwrap();
        let a0 = vec![0.8, 0.75, 0.6, 0.72, 0.7];
        let b0 = vec![3e5, 3.2e5, 3.5e5, 3.1e5, 3.0e5];
        let v = Vessel::builder(mesh, a0)
            .beta0(b0)
            .beta1(beta1)
            .alpha(1.1)
            .friction(0.8)
            .density(1.05)
            .external_pressure(10.0)
            .build()
            .unwrap();
        let s = Series::new("q", vec![0.0, 1.0], vec![1.0, 2.0], false).unwrap();
        Problem::new(v, Condition::Flux(s), outlet, 1e-5, 10, None).unwrap()
    }

    #[test]
    fn fast_kernel_pass_equals_the_reference_kernel() {
        for beta1 in [0.5, 0.6] {
            let p = problem(beta1, Condition::NonReflecting);
            let s = Setup::new(&p).unwrap();
            let a = [0.83, 0.7, 0.65, 0.7, 0.69];
            let q = [3.0, 2.0, -1.0, 0.5, 0.1];
            let mut ws = Workspace::new(5);
            kernel_pass(&s, &mut ws, 0, &a, &q).unwrap();
            for i in 0..5 {
                let k = wall_law::kernel(&s.node_input(i, a[i], q[i]), &s.sc);
                let fast = [
                    ws.f2[i], ws.b2[i], ws.h21[i], ws.h22[i], ws.bu21[i], ws.bu22[i],
                ];
                for (x, y) in fast.iter().zip(k.as_array()) {
                    assert!(
                        (x - y).abs() <= 1e-13 * y.abs().max(1e-300) + 1e-300,
                        "node {i}: {x} vs {y}"
                    );
                }
            }
        }
    }

    /// Four ends at once are four ends one by one, bit for bit: lanes of different vessels
    /// (beta1 1/2 and 0.6, so the square root and the general power), both sides, states with a
    /// negative flux.
    #[test]
    fn four_compatibility_conditions_at_once_are_four_one_by_one_bitwise() {
        let (p5, p6) = (
            problem(0.5, Condition::NonReflecting),
            problem(0.6, Condition::NonReflecting),
        );
        let (s5, s6) = (Setup::new(&p5).unwrap(), Setup::new(&p6).unwrap());
        let a = [0.83, 0.7, 0.65, 0.7, 0.69];
        let q = [3.0, 2.0, -1.0, 0.5, -0.1];
        let bits = |c: &Compat| [c.lam_c, c.lam_o, c.e[0], c.e[1]].map(f64::to_bits);
        let lanes: [[(&Setup, Side); 4]; 3] = [
            [
                (&s5, Side::Inlet),
                (&s5, Side::Outlet),
                (&s5, Side::Outlet),
                (&s5, Side::Inlet),
            ],
            [
                (&s6, Side::Inlet),
                (&s5, Side::Outlet),
                (&s6, Side::Outlet),
                (&s5, Side::Inlet),
            ],
            [
                (&s6, Side::Outlet),
                (&s6, Side::Inlet),
                (&s6, Side::Inlet),
                (&s6, Side::Outlet),
            ],
        ];
        for l in lanes {
            let ends: [EndRef<'_>; 4] = l.map(|(s, side)| (s, side, &a[..], &q[..]));
            let four = compat4(&ends);
            for (k, (s, side)) in l.iter().enumerate() {
                assert_eq!(bits(&four[k]), bits(&compat(s, *side, &a, &q)), "lane {k}");
            }
        }
    }

    #[test]
    fn windkessel_row_jacobian_matches_central_differences() {
        for beta1 in [0.5, 0.58] {
            let wk = Windkessel::new(900.0, 2e-4, 1.2e4, 40.0).unwrap();
            let p = problem(beta1, Condition::Windkessel(wk));
            let s = Setup::new(&p).unwrap();
            let (a, q) = (0.73, 4.5);
            let x0 = [a, q, s.a0[4], s.b0[4], beta1, wk.r1, wk.c, wk.r2];
            let (_, jac) = windkessel_row_jac(&s, 4, a, q, &[wk.r1, wk.c, wk.r2, wk.p_out]);
            let f = |x: &[f64; 8]| {
                let mut pp = p.clone();
                pp.vessel.a0[4] = x[2];
                pp.vessel.beta0[4] = x[3];
                pp.vessel.beta1 = x[4];
                let ss = Setup::new(&pp).unwrap();
                let w = windkessel_row(&ss, 4, x[0], x[1], &[x[5], x[6], x[7], wk.p_out]);
                [w.row_a, w.row_q, w.rhs]
            };
            for k in 0..8 {
                let h = 1e-6 * x0[k].abs();
                let (mut xp, mut xm) = (x0, x0);
                xp[k] += h;
                xm[k] -= h;
                let (fp, fm) = (f(&xp), f(&xm));
                for r in 0..3 {
                    let d = (fp[r] - fm[r]) / (2.0 * h);
                    let scale = d.abs().max(jac[r][k].abs()).max(1e-300);
                    // truncation O(h^2) plus the round-off of the difference, 10 eps |f| / h
                    let roundoff = 10.0 * f64::EPSILON * fp[r].abs().max(fm[r].abs()) / h;
                    assert!(
                        (d - jac[r][k]).abs() <= 1e-7 * scale + roundoff,
                        "row {r} col {k}: {} vs {d}",
                        jac[r][k]
                    );
                }
            }
        }
    }
}
