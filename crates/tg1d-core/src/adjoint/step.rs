//! The reverse (vector–Jacobian product) of one step, map by map.

use super::kernel::{kernel_vjp, ConstBar, KernelBar, NodeConst};
use crate::cpu::{dispatch, Level};
use crate::error::Result;
use crate::forward::junction::{self, EndEq};
use crate::forward::net::{all_compat, end_eq, side_ix, NetSetup};
use crate::forward::parallel::TwoCores;
use crate::forward::visco::{self, ViscoLin};
use crate::forward::{
    boundary_system_with, kernel_pass_range, solve2x2_transpose, windkessel_row_jac, BcKind,
    Compat, KernelOut, Setup, Side,
};
use crate::simd::{blocks, staggered_stride, AVec, MulAdd, Real};
use crate::wall_law::{self, characteristics_vjp, NIN};
use nalgebra::Vector2;

/// Accumulated adjoints of the model inputs over the sweep.
#[derive(Clone, Debug)]
pub(crate) struct GradAcc {
    pub a0: Vec<f64>,
    pub b0: Vec<f64>,
    pub da0: Vec<f64>,
    pub db0: Vec<f64>,
    pub alpha: f64,
    pub beta1: f64,
    pub kr: f64,
    pub inlet: Vec<f64>,
    pub outlet: Vec<f64>,
    /// adjoint of U^0 at the inlet / outlet node through the non-reflecting conditions
    pub u0_in: [f64; 2],
    pub u0_out: [f64; 2],
    /// adjoints of the Windkessel values (r1, c, r2)
    pub wk: [f64; 3],
    /// adjoints of the reflection coefficients at the start and the end
    pub rt: [f64; 2],
    /// adjoints of the fast kernel's per-node constants
    pub consts: ConstBar,
    /// compute the beta1 adjoint (a log per node and step)
    pub with_beta1: bool,
    /// adjoint of the Kelvin–Voigt coefficient per node (empty for an elastic vessel)
    pub gamma: Vec<f64>,
}

impl GradAcc {
    pub fn new(s: &Setup) -> GradAcc {
        let n = s.n;
        GradAcc {
            a0: vec![0.0; n],
            b0: vec![0.0; n],
            da0: vec![0.0; n],
            db0: vec![0.0; n],
            alpha: 0.0,
            beta1: 0.0,
            kr: 0.0,
            inlet: vec![0.0; s.inlet.samples().len()],
            outlet: vec![0.0; s.outlet.samples().len()],
            u0_in: [0.0; 2],
            u0_out: [0.0; 2],
            wk: [0.0; 3],
            rt: [0.0; 2],
            consts: ConstBar::new(n),
            // a vessel built from beta has beta1 = 1/2 fixed: no beta1 adjoint (saves a log per node)
            with_beta1: s.beta_vessel.is_none(),
            gamma: vec![0.0; s.visco.as_ref().map_or(0, |_| n)],
        }
    }

    /// Add a node-input gradient (order of `wall_law::NodeInput::as_array`) at node i.
    #[inline(always)]
    fn add_node(&mut self, i: usize, g: &[f64; NIN], ubar_a: &mut f64, ubar_q: &mut f64) {
        *ubar_a += g[0];
        *ubar_q += g[1];
        self.a0[i] += g[2];
        self.b0[i] += g[3];
        self.da0[i] += g[4];
        self.db0[i] += g[5];
        self.alpha += g[6];
        self.beta1 += g[7];
        self.kr += g[8];
    }
}

/// Scratch of the reverse step.
#[derive(Clone, Debug)]
pub(crate) struct AdjWorkspace {
    ga: AVec,
    gq: AVec,
    /// the kernel of one chunk: `f2, b2, h21, h22, bu21, bu22, 1/A, r^beta1` [`KSTRIDE`]
    /// entries apart (one register addresses them all, as for [`ElemBars`])
    kern: AVec,
    eb: ElemBars,
}

/// Entries from one chunk-kernel array to the next (the chunk's nodes, a multiple of four;
/// 1056 bytes: the starts spread over the page offsets).
const KSTRIDE: usize = CHUNK + 4;

/// The chunk kernel's arrays, in the order of [`KernelOut`].
const K_F2: usize = 0;
const K_B2: usize = KSTRIDE;
const K_H21: usize = 2 * KSTRIDE;
const K_H22: usize = 3 * KSTRIDE;
const K_BU21: usize = 4 * KSTRIDE;
const K_BU22: usize = 5 * KSTRIDE;
const K_IA: usize = 6 * KSTRIDE;
const K_P: usize = 7 * KSTRIDE;

impl AdjWorkspace {
    pub fn new(n: usize) -> AdjWorkspace {
        AdjWorkspace {
            kern: AVec::zeros(8 * KSTRIDE),
            ga: AVec::zeros(n),
            gq: AVec::zeros(n),
            eb: ElemBars::new(),
        }
    }
}

/// Add `databar` to the samples that a datum with interpolation weights `(k, w)` interpolates.
#[inline]
fn add_to_samples((k, w): (usize, f64), databar: f64, out: &mut [f64]) {
    out[k] += (1.0 - w) * databar;
    out[k + 1] += w * databar;
}

/// Reverse of one boundary system: `xbar` is the adjoint of `U_b^{n+1}`; adds to `ubar` (the
/// adjoint of `U^n`) and to the input adjoints.
#[allow(clippy::too_many_arguments)]
fn reverse_boundary(
    s: &Setup,
    side: Side,
    comp: Compat,
    n: usize,
    a: &[f64],
    q: &[f64],
    x: Vector2<f64>,
    xbar: Vector2<f64>,
    abar: &mut [f64],
    qbar: &mut [f64],
    acc: &mut GradAcc,
) -> Result<()> {
    let (b, _, _, _) = s.side_nodes(side);
    let sys = boundary_system_with(s, side, n, a, q, comp)?;
    let (lam_c, lam_o) = (comp.lam_c, comp.lam_o);
    let tbar = solve2x2_transpose(&sys.theta, &xbar);
    // Thetabar = -tbar x^T
    let th_bar0 = Vector2::new(-tbar[0] * x[0], -tbar[0] * x[1]);
    let rhs_bar = tbar[0];
    // the physical row's part of the speeds' adjoints
    let (mut lam_c_phys, mut lam_o_phys) = (0.0, 0.0);
    let bc = s.bc(side);
    match bc.kind {
        BcKind::Flux | BcKind::Area => {
            let out = match side {
                Side::Inlet => &mut acc.inlet,
                Side::Outlet => &mut acc.outlet,
            };
            add_to_samples(sys.wts, rhs_bar, out);
        }
        BcKind::Pressure => {
            let p = bc.value_at(sys.wts);
            let g = wall_law::area_from_pressure_grad(
                p,
                s.pext,
                s.a0[b],
                s.b0[b],
                s.sc.beta1,
                sys.datum,
                acc.with_beta1,
            );
            let out = match side {
                Side::Inlet => &mut acc.inlet,
                Side::Outlet => &mut acc.outlet,
            };
            add_to_samples(sys.wts, rhs_bar * g[0], out);
            acc.a0[b] += rhs_bar * g[1];
            acc.b0[b] += rhs_bar * g[2];
            acc.beta1 += rhs_bar * g[3];
        }
        BcKind::NonReflecting => {
            let u0 = match side {
                Side::Inlet => s.u0_in,
                Side::Outlet => s.u0_out,
            };
            let l_in = Vector2::new(-lam_c, 1.0);
            // row = l_in, rhs = l_in . u0
            let l_in_bar = th_bar0 + rhs_bar * Vector2::new(u0[0], u0[1]);
            lam_c_phys += -l_in_bar[0];
            let u0_bar = match side {
                Side::Inlet => &mut acc.u0_in,
                Side::Outlet => &mut acc.u0_out,
            };
            u0_bar[0] += rhs_bar * l_in[0];
            u0_bar[1] += rhs_bar * l_in[1];
        }
        BcKind::Reflection => {
            let u0 = match side {
                Side::Inlet => s.u0_in,
                Side::Outlet => s.u0_out,
            };
            let l_out = Vector2::new(-lam_o, 1.0);
            // row = l_in + rt l_out, rhs = row . u0
            let row = Vector2::new(-lam_c, 1.0) + bc.rt * l_out;
            let row_bar = th_bar0 + rhs_bar * Vector2::new(u0[0], u0[1]);
            lam_c_phys += -row_bar[0];
            lam_o_phys += -bc.rt * row_bar[0];
            acc.rt[side_ix(side)] += row_bar.dot(&l_out);
            let u0_bar = match side {
                Side::Inlet => &mut acc.u0_in,
                Side::Outlet => &mut acc.u0_out,
            };
            u0_bar[0] += rhs_bar * row[0];
            u0_bar[1] += rhs_bar * row[1];
        }
        BcKind::Windkessel => {
            // row = (row_a, row_q), rhs: functions of (A_b^n, Q_b^n, A0_b, beta0_b, beta1, R1, C, R2)
            let (_, jw) = windkessel_row_jac(s, b, a[b], q[b], &bc.wk);
            let bars = [th_bar0[0], th_bar0[1], rhs_bar];
            let mut g = [0.0; 8];
            for (r, br) in bars.iter().enumerate() {
                for (k, gk) in g.iter_mut().enumerate() {
                    *gk += jw[r][k] * br;
                }
            }
            abar[b] += g[0];
            qbar[b] += g[1];
            acc.a0[b] += g[2];
            acc.b0[b] += g[3];
            acc.beta1 += g[4];
            acc.wk[0] += g[5];
            acc.wk[1] += g[6];
            acc.wk[2] += g[7];
        }
        BcKind::Junction => unreachable!("reverse_boundary of a junction end"),
    }
    reverse_compat(
        s, side, a, q, &comp, x, tbar[1], lam_c_phys, lam_o_phys, abar, qbar, acc,
    );
    Ok(())
}

/// Reverse of the compatibility row `l_out . U^{n+1} = l_out . e` of an end (docs/model.md
/// §4) with multiplier `tbar1` at the end's new state `x`; `lam_c_phys`, `lam_o_phys`: the
/// physical row's part of the adjoints of the two speeds. Adds to the adjoint of `U^n` and to
/// the node inputs.
#[allow(clippy::too_many_arguments)]
#[inline]
fn reverse_compat(
    s: &Setup,
    side: Side,
    a: &[f64],
    q: &[f64],
    comp: &Compat,
    x: Vector2<f64>,
    tbar1: f64,
    lam_c_phys: f64,
    lam_o_phys: f64,
    abar: &mut [f64],
    qbar: &mut [f64],
    acc: &mut GradAcc,
) {
    let (b, nb, h, sigma) = s.side_nodes(side);
    let lam_c = comp.lam_c;
    // the row l_out = (-lam_o, 1) and its right-hand side l_out . e; Thetabar = -tbar1 x^T
    let th_bar1 = Vector2::new(-tbar1 * x[0], -tbar1 * x[1]);
    let l_out = Vector2::new(-comp.lam_o, 1.0);
    let l_out_bar = th_bar1 + tbar1 * comp.e;
    // (a zero physical part is not added: the bits of the conditions without one stay put)
    let lam_o_bar = if lam_o_phys == 0.0 {
        -l_out_bar[0]
    } else {
        -l_out_bar[0] + lam_o_phys
    };
    let e_bar = tbar1 * l_out;
    let mut lam_c_bar = 0.0;
    lam_c_bar += lam_c_phys;
    // e = ub - (sigma lam_c dt/h)(unb - ub) - (0, dt s2)
    let c = sigma * lam_c * s.dt / h;
    abar[b] += (1.0 + c) * e_bar[0];
    qbar[b] += (1.0 + c) * e_bar[1];
    abar[nb] -= c * e_bar[0];
    qbar[nb] -= c * e_bar[1];
    lam_c_bar += -(sigma * s.dt / h) * (e_bar[0] * (a[nb] - a[b]) + e_bar[1] * (q[nb] - q[b]));
    let s2_bar = -s.dt * e_bar[1];
    let (l1_bar, l2_bar) = match side {
        Side::Inlet => (lam_o_bar, lam_c_bar),
        Side::Outlet => (lam_c_bar, lam_o_bar),
    };
    let g = characteristics_vjp(
        &s.node_input(b, a[b], q[b]),
        &s.sc,
        [l1_bar, l2_bar, s2_bar],
        acc.with_beta1,
    );
    let (ab, qb) = (&mut abar[b], &mut qbar[b]);
    acc.add_node(b, &g, ab, qb);
}

/// Scratch of the reverse junction solves (the largest junction's size).
#[derive(Clone, Debug)]
pub(crate) struct JunctionBars {
    /// every vessel's ends' compatibility conditions from `U^n` (inlet, outlet; the junction
    /// equations' data, the boundary systems and the reverse of the compatibility rows use them)
    ends: Vec<[Compat; 2]>,
    eq: Vec<EndEq>,
    xa: Vec<f64>,
    xq: Vec<f64>,
    ab: Vec<f64>,
    qb: Vec<f64>,
    lc: Vec<f64>,
    lp: Vec<f64>,
}

impl JunctionBars {
    /// Scratch for junctions of at most `k` ends in a network of `nv` vessels.
    pub fn new(k: usize, nv: usize) -> JunctionBars {
        JunctionBars {
            ends: vec![Compat::default(); nv]
                .into_iter()
                .map(|c| [c, c])
                .collect(),
            eq: vec![EndEq::default(); k],
            xa: vec![0.0; k],
            xq: vec![0.0; k],
            ab: vec![0.0; k],
            qb: vec![0.0; k],
            lc: vec![0.0; k],
            lp: vec![0.0; k],
        }
    }
}

/// The adjoint state of a network: vessel v's area part at `[o_v, o_v + n_v)`, its flux part
/// at `[o_v + s_v, o_v + s_v + n_v)` with `s_v = staggered_stride(n_v)` (the two parts do not
/// alias modulo 4096).
#[derive(Clone, Debug)]
pub(crate) struct BarLayout {
    pub offs: Vec<usize>,
    pub strides: Vec<usize>,
    pub ns: Vec<usize>,
    pub len: usize,
}

impl BarLayout {
    pub fn new(ns: &NetSetup) -> BarLayout {
        let mut l = BarLayout {
            offs: Vec::new(),
            strides: Vec::new(),
            ns: Vec::new(),
            len: 0,
        };
        for s in &ns.vessels {
            let st = staggered_stride(s.n);
            l.offs.push(l.len);
            l.strides.push(st);
            l.ns.push(s.n);
            l.len += st + s.n;
        }
        l
    }

    /// Vessel v's (area, flux) parts of `x`, a slice of an adjoint state from entry `base` on.
    #[inline]
    pub fn parts_mut_from<'a>(
        &self,
        v: usize,
        base: usize,
        x: &'a mut [f64],
    ) -> (&'a mut [f64], &'a mut [f64]) {
        let (o, st, n) = (self.offs[v] - base, self.strides[v], self.ns[v]);
        let (a, q) = x[o..o + st + n].split_at_mut(st);
        (&mut a[..n], q)
    }

    /// Vessel v's (area, flux) parts.
    #[inline]
    pub fn parts_mut<'a>(&self, v: usize, x: &'a mut [f64]) -> (&'a mut [f64], &'a mut [f64]) {
        let (o, st, n) = (self.offs[v], self.strides[v], self.ns[v]);
        let (a, q) = x[o..o + st + n].split_at_mut(st);
        (&mut a[..n], q)
    }
}

/// Reverse of the viscous correction (docs/model.md §14) of every visco-elastic vessel at the
/// step that produced `u`: on entry `bar` is the adjoint of that state, on exit the adjoint of
/// the elastic step's output; the coefficient's and the rest area's adjoints go to `acc`.
pub(crate) fn reverse_visco(
    ns: &NetSetup,
    bl: &BarLayout,
    lin: &mut [ViscoLin],
    u: &[f64],
    bar: &mut [f64],
    acc: &mut [GradAcc],
) {
    for v in 0..ns.vessels.len() {
        if let Some(vi) = &ns.vessels[v].visco {
            let (a, q) = ns.parts(v, u);
            let (ab, qb) = bl.parts_mut(v, bar);
            lin[v].at(vi, a, q);
            let g = &mut acc[v];
            visco::correct_vjp(vi, &mut lin[v], a, q, ab, qb, &mut g.gamma, &mut g.a0);
        }
    }
}

/// Reverse of step n of a network. On entry `bar_next` is the adjoint of `U^{n+1}` (it is
/// consumed); the adjoint of `U^n` through this step is written to `bar` (overwritten); `u`
/// is `U^n`, `ub_next` every vessel's end values `[U_0^{n+1}, U_N^{n+1}]`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn reverse_net_step(
    ns: &NetSetup,
    bl: &BarLayout,
    ws: &mut [AdjWorkspace],
    jb: &mut JunctionBars,
    n: usize,
    u: &[f64],
    ub_next: &[[[f64; 2]; 2]],
    bar_next: &mut [f64],
    bar: &mut [f64],
    acc: &mut [GradAcc],
    two: Option<&mut TwoCores>,
) -> Result<()> {
    let nv = ns.vessels.len();
    // 5' and 3' + 1' of every vessel: each vessel's own, so on two cores the two groups at
    // once (the rest of the step, which couples vessels, follows on this thread in the serial
    // order: the same bits)
    match two {
        Some(t) => {
            let c = t.cut();
            let split = bl.offs[c];
            let (ws1, ws2) = ws.split_at_mut(c);
            let (acc1, acc2) = acc.split_at_mut(c);
            let (bn1, bn2) = bar_next.split_at_mut(split);
            let (b1, b2) = bar.split_at_mut(split);
            let mut second = || reverse_interiors(ns, bl, c, ws2, u, bn2, b2, acc2);
            t.join(
                || reverse_interiors(ns, bl, 0, ws1, u, bn1, b1, acc1),
                &mut second,
            );
        }
        None => reverse_interiors(ns, bl, 0, ws, u, bar_next, bar, acc),
    }
    // every end's compatibility condition, at once (as the forward step computes them)
    all_compat(ns, u, &mut jb.ends);
    // junctions
    for js in &ns.junctions {
        let k = js.ends.len();
        let pref = ns.vessels[js.ends[0].0].pext;
        for (m, &(v, side)) in js.ends.iter().enumerate() {
            let s = &ns.vessels[v];
            let b = s.side_nodes(side).0;
            jb.eq[m] = end_eq(s, side, &jb.ends[v][side_ix(side)], pref);
            let x = ub_next[v][side_ix(side)];
            jb.xa[m] = x[0];
            jb.xq[m] = x[1];
            let (anb, qnb) = bl.parts_mut(v, bar_next);
            jb.ab[m] = anb[b];
            jb.qb[m] = qnb[b];
        }
        junction::adjoint(
            &jb.eq[..k],
            ns.rho,
            js.total,
            &jb.xa[..k],
            &jb.xq[..k],
            &jb.ab[..k],
            &jb.qb[..k],
            &mut jb.lc[..k],
            &mut jb.lp[..k],
        );
        for (m, &(v, side)) in js.ends.iter().enumerate() {
            let s = &ns.vessels[v];
            let (a, q) = ns.parts(v, u);
            let b = s.side_nodes(side).0;
            let x = Vector2::new(jb.xa[m], jb.xq[m]);
            let (ab, qb) = bl.parts_mut(v, bar);
            let acc_v = &mut acc[v];
            let comp = &jb.ends[v][side_ix(side)];
            reverse_compat(s, side, a, q, comp, x, jb.lc[m], 0.0, 0.0, ab, qb, acc_v);
            // the pressure Pi_m through the wall law at the end node
            let p = junction::end_pi(&jb.eq[m], x[0], x[1], ns.rho, js.total);
            let g = junction::pi_param_grad(&jb.eq[m], x[0], p.pw);
            acc_v.a0[b] -= jb.lp[m] * g[0];
            acc_v.b0[b] -= jb.lp[m] * g[1];
            if acc_v.with_beta1 {
                acc_v.beta1 -= jb.lp[m] * g[2];
            }
        }
    }
    // 4'. boundary systems
    for v in 0..nv {
        let s = &ns.vessels[v];
        let (a, q) = ns.parts(v, u);
        let nn = s.n;
        let (anb, qnb) = bl.parts_mut(v, bar_next);
        let (xl, xr) = (
            Vector2::new(anb[0], qnb[0]),
            Vector2::new(anb[nn - 1], qnb[nn - 1]),
        );
        let (ab, qb) = bl.parts_mut(v, bar);
        for (side, xbar) in [(Side::Inlet, xl), (Side::Outlet, xr)] {
            if s.bc(side).kind != BcKind::Junction {
                let x = ub_next[v][side_ix(side)];
                reverse_boundary(
                    s,
                    side,
                    jb.ends[v][side_ix(side)],
                    n,
                    a,
                    q,
                    Vector2::new(x[0], x[1]),
                    xbar,
                    ab,
                    qb,
                    &mut acc[v],
                )
                .map_err(|e| e.in_vessel(&ns.names[v], nv))?;
            }
        }
    }
    Ok(())
}

/// [`reverse_interior`] of the vessels `v0..v0 + ws.len()`, whose adjoint blocks start at
/// `bar_next`'s and `bar`'s first entries (their [`BarLayout`] offsets minus vessel v0's).
#[allow(clippy::too_many_arguments)]
fn reverse_interiors(
    ns: &NetSetup,
    bl: &BarLayout,
    v0: usize,
    ws: &mut [AdjWorkspace],
    u: &[f64],
    bar_next: &mut [f64],
    bar: &mut [f64],
    acc: &mut [GradAcc],
) {
    let base = bl.offs[v0];
    for (i, (w, g)) in ws.iter_mut().zip(acc.iter_mut()).enumerate() {
        let v = v0 + i;
        let (a, q) = ns.parts(v, u);
        let (anb, qnb) = bl.parts_mut_from(v, base, bar_next);
        let (ab, qb) = bl.parts_mut_from(v, base, bar);
        reverse_interior(&ns.vessels[v], w, a, q, anb, qnb, ab, qb, g);
    }
}

/// Reverse of one vessel's interior: the mass solve (5'), then the element assembly and the
/// nodal kernels (3' + 1'), which write (not add to) the adjoint of `U^n`. The boundary nodes'
/// entries of `(an_bar, qn_bar)` are left as the adjoint of the end values `U_b^{n+1}`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn reverse_interior(
    s: &Setup,
    w: &mut AdjWorkspace,
    a: &[f64],
    q: &[f64],
    an_bar: &mut [f64],
    qn_bar: &mut [f64],
    abar: &mut [f64],
    qbar: &mut [f64],
    acc: &mut GradAcc,
) {
    let nn = s.n;
    // 5'. interior solve: rbar = M_II^{-1} Ubar_I^{n+1}; Ubar_B^{n+1} -= M_IB^T rbar
    w.ga[0] = 0.0;
    w.gq[0] = 0.0;
    w.ga[nn - 1] = 0.0;
    w.gq[nn - 1] = 0.0;
    s.mass.solve2_into(
        &an_bar[1..nn - 1],
        &qn_bar[1..nn - 1],
        &mut w.ga[1..nn - 1],
        &mut w.gq[1..nn - 1],
    );
    an_bar[0] -= s.h6[0] * w.ga[1];
    qn_bar[0] -= s.h6[0] * w.gq[1];
    an_bar[nn - 1] -= s.h6[nn - 2] * w.ga[nn - 2];
    qn_bar[nn - 1] -= s.h6[nn - 2] * w.gq[nn - 2];
    // 3'. + 1'. element-wise assembly of the right-hand side (see forward::assemble_rhs)
    // and the nodal kernel VJP: they write (not add to) the adjoint of U^n
    assembly_and_kernel_vjp(s, w, a, q, abar, qbar, acc);
}

/// Entries before a chunk's first element in the element-bar arrays: four, so that element e
/// sits at the same offset modulo the four lanes as node e in the other arrays (the element
/// pass's stores then do not straddle cache lines more often than its loads). Entry `PAD - 1`
/// holds the previous chunk's last element (zero for the first chunk: node 0 has no left
/// element); after the last chunk's elements, one zero entry (the last node has no right
/// element).
const PAD: usize = 4;

/// The element bars of the reversed assembly (pass 1 of 2), for one chunk of elements
/// `e0..e1` (see [`CHUNK`]). Element `e0 + j` writes at index `j + PAD`, so that node
/// `e0 + j` finds the part of its left element (of which it is the right node) at
/// `[j - 1 + PAD]` (`*_r`) and the part of its right element (of which it is the left node)
/// at `[j + PAD]` (`*_l`). The four mean-value bars are shared by both nodes of an element.
///
/// (One fused pass, the bars of four elements going to their nodes through a lane shift in
/// registers, was slower: the 16 AVX2 registers spill; docs/performance.md.)
///
/// The 12 arrays lie in one buffer [`STRIDE`] entries apart, a constant: the passes address
/// all of them from one register (the offsets fold into the instructions), instead of 12
/// pointers that the 16 general registers cannot hold beside the others.
#[derive(Clone, Debug)]
pub(crate) struct ElemBars {
    /// `da_l, dq_l, f2_l, b2_l, da_r, dq_r, f2_r, b2_r, h21, h22, bu21, bu22`, bar j at
    /// `[j STRIDE, (j + 1) STRIDE)`
    buf: AVec,
}

/// Entries from one element-bar array to the next: a chunk and its padding, a multiple of four
/// (alignment), 1088 bytes (the arrays' starts spread over the page offsets, against 4K
/// aliasing).
const STRIDE: usize = CHUNK + 8;

impl ElemBars {
    fn new() -> ElemBars {
        ElemBars {
            buf: AVec::zeros(12 * STRIDE),
        }
    }

    /// Set entry k of every bar array.
    fn set_all(&mut self, k: usize, v: f64) {
        for j in 0..12 {
            self.buf[j * STRIDE + k] = v;
        }
    }

    /// Copy entry `from` of every bar array to entry `to`.
    fn copy_all(&mut self, from: usize, to: usize) {
        for j in 0..12 {
            self.buf[j * STRIDE + to] = self.buf[j * STRIDE + from];
        }
    }
}

/// Elements per chunk of the backward step's kernel, element and node passes (a multiple of
/// four): the kernel values (8 arrays) and the element bars (12) of a chunk, 20 KiB, stay in
/// L1 between the passes. Measured (`cargo run --release -p tg1d-benches --bin split -- 1024
/// 2000`, the backward sweep in forwards): whole-mesh passes 1.43-1.49, chunks of 64
/// elements 1.39, of 128 1.32-1.38 (the kernel chunked too: 1.33-1.35), of 256 1.47. Meshes
/// of at most 128 elements are one chunk. (An earlier attempt, before the arrays were
/// aligned and staggered against 4K aliasing, had found no gain.)
const CHUNK: usize = 128;

/// The reversed element assembly, then the nodal kernel VJP: pass 1 over the elements,
/// pass 2 over the nodes, four at a time each, chunk by chunk of [`CHUNK`] elements so that
/// the element bars stay in L1 (one chunk-sized set of bar arrays, reused).
#[inline(always)]
fn assembly_and_kernel_vjp(
    s: &Setup,
    w: &mut AdjWorkspace,
    a: &[f64],
    q: &[f64],
    abar: &mut [f64],
    qbar: &mut [f64],
    acc: &mut GradAcc,
) {
    let n = s.n;
    let m = n - 1;
    // the left element of node 0: none
    w.eb.set_all(PAD - 1, 0.0);
    let mut e0 = 0;
    while e0 < m {
        let e1 = (e0 + CHUNK).min(m);
        // the kernel at the chunk's nodes e0..=e1 (node e1 again with the next chunk)
        {
            let mut parts = w.kern.chunks_exact_mut(KSTRIDE);
            let mut part = || parts.next().expect("8 parts of KSTRIDE");
            let out = KernelOut {
                k: std::array::from_fn(|_| part()),
                keep: Some([part(), part()]),
            };
            kernel_pass_range(s, out, a, q, e0, e1 + 1);
        }
        element_bars(s, w, q, e0, e1);
        // nodes e0..e1, and the last node with the last chunk
        let i1 = if e1 == m {
            // the right element of the last node: none
            w.eb.set_all(PAD + m - e0, 0.0);
            n
        } else {
            e1
        };
        node_pass(s, w, a, q, abar, qbar, acc, e0, i1);
        // the last element of this chunk is the left element of the next chunk's first node
        w.eb.copy_all(PAD - 1 + e1 - e0, PAD - 1);
        e0 = e1;
    }
}

/// What the element pass reads for one chunk of elements `e0..e1`, every slice cut to its
/// exact length once (element arrays `e1 - e0`, node arrays one more), so that the compiler
/// sees the block loads in bounds.
struct ElemIn<'a> {
    dt: f64,
    ih: &'a [f64],
    h3: &'a [f64],
    h6: &'a [f64],
    ga: &'a [f64],
    gq: &'a [f64],
    q: &'a [f64],
    /// the chunk's kernel (see [`AdjWorkspace::kern`]), node `e0 + j` at `K_* + j`
    kern: &'a [f64],
}

/// Pass 1: the adjoint of the element-by-element assembly of `forward::assemble_rhs`, from
/// the solved adjoints `(ga, gq)` of the right-hand side.
/// Elements `e0..e1` (their bars at `e - e0 + PAD`).
/// At the CPU feature level of the process ([`crate::cpu`]; each level's copy not inlined).
fn element_bars(s: &Setup, w: &mut AdjWorkspace, q: &[f64], e0: usize, e1: usize) {
    element_bars_at_level(s, w, q, e0, e1)
}

dispatch! {
    /// [`element_bars`] at the level of the process.
    fn element_bars_at_level(s: &Setup, w: &mut AdjWorkspace, q: &[f64], e0: usize, e1: usize)
        => element_bars_at
}

/// [`element_bars`] at level `L`.
#[inline(always)]
fn element_bars_at<L: Level>(s: &Setup, w: &mut AdjWorkspace, q: &[f64], e0: usize, e1: usize) {
    let m = e1 - e0;
    let (el, nd) = (e0..e1, e0..e1 + 1);
    let x = ElemIn {
        dt: s.dt,
        ih: &s.ih[el.clone()],
        h3: &s.h3[el.clone()],
        h6: &s.h6[el],
        ga: &w.ga[nd.clone()],
        gq: &w.gq[nd.clone()],
        q: &q[nd.clone()],
        kern: &w.kern[..8 * KSTRIDE],
    };
    // element e0 + e of bar j at j STRIDE + PAD + e (m <= CHUNK: the compiler sees the
    // stores in bounds)
    let out = &mut w.eb.buf[..12 * STRIDE];
    blocks!(m.min(CHUNK), |e, T| {
        let b = element_bar::<L, T>(e, &x);
        for j in 0..12 {
            b[j].store(out, j * STRIDE + PAD + e);
        }
    });
}

/// What the node pass reads for one chunk of nodes (slices of the chunk's length) ...
struct NodeIn<'a> {
    alpha: f64,
    kr: f64,
    beta1: f64,
    a: &'a [f64],
    q: &'a [f64],
    ia: &'a [f64],
    p: &'a [f64],
    a0: &'a [f64],
    inv_a0: &'a [f64],
    k: &'a [f64],
    g: &'a [f64],
    ca: &'a [f64],
    cb: &'a [f64],
    e1: &'a [f64],
}

/// ... and what it writes or adds to (the same).
struct NodeOut<'a> {
    abar: &'a mut [f64],
    qbar: &'a mut [f64],
    inv_a0: &'a mut [f64],
    k: &'a mut [f64],
    g: &'a mut [f64],
    ca: &'a mut [f64],
    cb: &'a mut [f64],
    e1: &'a mut [f64],
    alpha: &'a mut [f64],
    kr: &'a mut [f64],
    beta1: &'a mut [f64],
}

/// Pass 2: at every node, the bars of its two elements summed (left element's part first),
/// then the kernel VJP.
/// Nodes `i0..i1` of the chunk whose first element is `i0` (bars of element `i0 + j` at
/// `j + PAD`, of element `i0 - 1` at `PAD - 1`).
/// With the direct `beta1` part when `acc.with_beta1`. At the CPU feature level of the process
/// ([`crate::cpu`]; each level's copy not inlined).
#[allow(clippy::too_many_arguments)]
fn node_pass(
    s: &Setup,
    w: &AdjWorkspace,
    a: &[f64],
    q: &[f64],
    abar: &mut [f64],
    qbar: &mut [f64],
    acc: &mut GradAcc,
    i0: usize,
    i1: usize,
) {
    if acc.with_beta1 {
        node_pass_b1(s, w, a, q, abar, qbar, acc, i0, i1);
    } else {
        node_pass_plain(s, w, a, q, abar, qbar, acc, i0, i1);
    }
}

dispatch! {
    /// [`node_pass`] with the direct `beta1` part, at the level of the process.
    fn node_pass_b1(
        s: &Setup,
        w: &AdjWorkspace,
        a: &[f64],
        q: &[f64],
        abar: &mut [f64],
        qbar: &mut [f64],
        acc: &mut GradAcc,
        i0: usize,
        i1: usize,
    ) => node_pass_at[true]
}

dispatch! {
    /// [`node_pass`] without the direct `beta1` part, at the level of the process.
    fn node_pass_plain(
        s: &Setup,
        w: &AdjWorkspace,
        a: &[f64],
        q: &[f64],
        abar: &mut [f64],
        qbar: &mut [f64],
        acc: &mut GradAcc,
        i0: usize,
        i1: usize,
    ) => node_pass_at[false]
}

/// [`node_pass`] at level `L`, with the direct `beta1` part when `B1`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn node_pass_at<L: Level, const B1: bool>(
    s: &Setup,
    w: &AdjWorkspace,
    a: &[f64],
    q: &[f64],
    abar: &mut [f64],
    qbar: &mut [f64],
    acc: &mut GradAcc,
    i0: usize,
    i1: usize,
) {
    let n = i1 - i0;
    let r = i0..i1;
    let k = &w.kern[..8 * KSTRIDE];
    let c = &s.nc;
    let x = NodeIn {
        alpha: s.sc.alpha,
        kr: s.sc.kr,
        beta1: s.sc.beta1,
        a: &a[r.clone()],
        q: &q[r.clone()],
        ia: &k[K_IA..K_IA + n],
        p: &k[K_P..K_P + n],
        a0: &s.a0[r.clone()],
        inv_a0: &c.inv_a0[r.clone()],
        k: &c.k[r.clone()],
        g: &c.g[r.clone()],
        ca: &c.ca[r.clone()],
        cb: &c.cb[r.clone()],
        e1: &c.e1[r.clone()],
    };
    let cb = &mut acc.consts;
    let mut o = NodeOut {
        abar: &mut abar[r.clone()],
        qbar: &mut qbar[r.clone()],
        inv_a0: &mut cb.inv_a0[r.clone()],
        k: &mut cb.k[r.clone()],
        g: &mut cb.g[r.clone()],
        ca: &mut cb.ca[r.clone()],
        cb: &mut cb.cb[r.clone()],
        e1: &mut cb.e1[r.clone()],
        alpha: &mut cb.node_alpha[r.clone()],
        kr: &mut cb.node_kr[r.clone()],
        beta1: &mut cb.node_beta1[r],
    };
    // node i0 + j: its left element's `_r` part at [j - 1 + PAD], its right element's `_l`
    // part at [j + PAD]
    let eb = &w.eb.buf[..12 * STRIDE];
    // (n <= CHUNK + 1: the compiler sees the loads in bounds)
    blocks!(n.min(CHUNK + 1), |i, T| {
        let two = |r: usize, l: usize| {
            T::load(eb, r * STRIDE + PAD - 1 + i) + T::load(eb, l * STRIDE + PAD + i)
        };
        let kb = KernelBar {
            f2: two(6, 2),
            b2: two(7, 3),
            h21: two(8, 8),
            h22: two(9, 9),
            bu21: two(10, 10),
            bu22: two(11, 11),
        };
        let (da, dq) = (two(4, 0), two(5, 1));
        node_vjp::<L, T, B1>(i, &kb, da, dq, &x, &mut o);
    });
}

/// The 12 bars one element passes to its nodes, in the order
/// `da_l, dq_l, f2_l, b2_l, da_r, dq_r, f2_r, b2_r, h21, h22, bu21, bu22` (`_l`: to its left
/// node, `_r`: to its right node; the last four, halves of the bars of the element means, go
/// to both); of elements `e..e+4` with `T = F64x4`.
///
/// The reverse of [`crate::forward::assemble_rhs`] for one element (see [`element`] for the
/// forward quantities), written on the sums `s21 = H21_a + H21_b`, ... (the means are half of
/// them) with the constant factors folded and fused multiply-adds: the forward element
/// `w1 = dt^2/2 v2`, `w2 = dt^2/2 (he21 v1 + he22 v2)`, `x2 = dt^2/4 (be21 dq + be22 df2)`,
/// `z_n = q_n + zfac b2_n`, `zfac = -dt + dt^2/2 be22`, `v1 = dq/h`, `v2 = (b2_a + b2_b)/2 + df2/h`.
#[inline(always)]
fn element_bar<L: Level, T: MulAdd<L>>(e: usize, x: &ElemIn) -> [T; 12] {
    let dt = x.dt;
    let sp = T::splat;
    let ld = T::load;
    let hdt = sp(0.5 * dt);
    let hdt2 = sp(0.5 * dt * dt);
    let half = sp(0.5);
    let (ia, ib) = (e, e + 1);
    let (gaa, gab, gqa, gqb) = (ld(x.ga, ia), ld(x.ga, ib), ld(x.gq, ia), ld(x.gq, ib));
    let (ih, h3, h6) = (ld(x.ih, e), ld(x.h3, e), ld(x.h6, e));
    let k = |off: usize, i: usize| ld(x.kern, off + i);
    let (b2a, b2b) = (k(K_B2, ia), k(K_B2, ib));
    // the element's forward quantities (sums, not means)
    let s21 = k(K_H21, ia) + k(K_H21, ib);
    let s22 = k(K_H22, ia) + k(K_H22, ib);
    let t21 = k(K_BU21, ia) + k(K_BU21, ib);
    let t22 = k(K_BU22, ia) + k(K_BU22, ib);
    let dq = ld(x.q, ib) - ld(x.q, ia);
    let df2 = k(K_F2, ib) - k(K_F2, ia);
    let v1 = dq * ih;
    let v2 = df2.mul_add(ih, half * (b2a + b2b));
    let zfac = sp(0.25 * dt * dt).mul_add(t22, sp(-dt));
    // adjoints of the row parts
    let w1_bar = gaa - gab;
    let x2_bar = gqa + gqb;
    let za2_bar = h3.mul_add(gqa, h6 * gqb);
    let zb2_bar = h6.mul_add(gqa, h3 * gqb);
    // hh = dt^2/4 w2bar (= half the factor of he21, he22), qh = dt^2/8 x2bar (of be21, be22)
    let hh = sp(0.25 * dt * dt) * (gqa - gqb);
    let qh = sp(0.125 * dt * dt) * x2_bar;
    let v1_bar = hh * s21;
    let v2_bar = hh.mul_add(s22, hdt2 * w1_bar);
    let dq_bar = qh.mul_add(t21, v1_bar * ih);
    let df2_bar = qh.mul_add(t22, v2_bar * ih);
    let hv2 = half * v2_bar;
    [
        // the left node ia
        h3.mul_add(gaa, h6 * gab),
        hdt.mul_add(gab, za2_bar - dq_bar),
        hdt.mul_add(gqb, -df2_bar),
        zfac.mul_add(za2_bar, hv2),
        // the right node ib
        h6.mul_add(gaa, h3 * gab),
        (-hdt).mul_add(gaa, zb2_bar + dq_bar),
        (-hdt).mul_add(gqa, df2_bar),
        zfac.mul_add(zb2_bar, hv2),
        // both nodes: halves of the bars of the element means
        hh * v1,
        hh * v2,
        qh * dq,
        sp(0.25 * dt * dt).mul_add(za2_bar.mul_add(b2a, zb2_bar * b2b), qh * df2),
    ]
}

/// The kernel VJP of nodes `i..i+LANES` with kernel bars `kb` and direct bars `(da, dq)`,
/// accumulated into the state adjoints and the per-node adjoints of the constants.
#[inline(always)]
fn node_vjp<L: Level, T: MulAdd<L>, const B1: bool>(
    i: usize,
    kb: &KernelBar<T>,
    da: T,
    dq: T,
    x: &NodeIn,
    o: &mut NodeOut,
) {
    let ld = T::load;
    let nc = NodeConst {
        a0: ld(x.a0, i),
        inv_a0: ld(x.inv_a0, i),
        k: ld(x.k, i),
        g: ld(x.g, i),
        ca: ld(x.ca, i),
        cb: ld(x.cb, i),
        e1: ld(x.e1, i),
    };
    let (ab, qb, c) = kernel_vjp::<L, T>(
        &nc,
        ld(x.a, i),
        ld(x.q, i),
        ld(x.ia, i),
        ld(x.p, i),
        x.alpha,
        x.kr,
        x.beta1,
        kb,
        B1,
    );
    (da + ab).store(o.abar, i);
    (dq + qb).store(o.qbar, i);
    c.inv_a0.add_to(o.inv_a0, i);
    c.k.add_to(o.k, i);
    c.g.add_to(o.g, i);
    c.ca.add_to(o.ca, i);
    c.cb.add_to(o.cb, i);
    c.e1.add_to(o.e1, i);
    c.alpha.add_to(o.alpha, i);
    c.kr.add_to(o.kr, i);
    if B1 {
        c.beta1.add_to(o.beta1, i);
    }
}
