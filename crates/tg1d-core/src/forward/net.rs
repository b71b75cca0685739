//! The network stepper (docs/model.md §9): every vessel's kernel pass and boundary systems,
//! then each junction's Newton solve, then every vessel's interior. A single-vessel problem is
//! the network of one vessel: the same functions, in the same order, so its results are
//! bitwise those of the single-vessel stepper.
//!
//! State layout: the areas of every vessel, one after the other, then their fluxes: with
//! `off_v` the number of nodes of the vessels before v and `F = ceil(N / 4) 4` for N nodes in
//! all, vessel v's area is at `[off_v, off_v + n_v)` and its flux at
//! `[F + off_v, F + off_v + n_v)`. For one vessel this is the single-vessel state layout.
//!
//! When the vessels share `alpha`, `K_R`, `beta1` (and so every node runs the same kernel),
//! the kernel pass and the assembly run once over the concatenated nodes ([`Fused`]): the
//! element between the last node of one vessel and the first of the next is a placeholder
//! whose rows land on boundary nodes, which the assembly does not use. Every value is
//! bitwise that of the vessel-by-vessel passes (the same operations on the same numbers).

use super::junction::{self, EndEq};
use super::parallel::TwoCores;
use super::{
    assemble_rhs, assemble_rhs_with, boundary_system_with, compat, compat4, kernel_pass,
    kernel_pass_checked, solve2x2, BcKind, Compat, ElemGeom, EndRef, KernelConsts, NodeConsts,
    Setup, Side, Workspace,
};
use crate::error::{Result, Tg1dError};
use crate::model::Problem;
use crate::network::NetProblem;
use crate::simd::AVec;
use nalgebra::Vector2;

/// Offset of the flux part of a vessel block of n nodes.
#[inline]
pub(crate) fn flux_offset(n: usize) -> usize {
    n.div_ceil(4) * 4
}

/// A junction as the stepper uses it.
#[derive(Clone, Debug)]
pub(crate) struct JunctionSetup {
    /// (vessel, side) of every end
    pub ends: Vec<(usize, Side)>,
    /// continuity of total (true) or static pressure
    pub total: bool,
    /// "j (parents a; children b, c)", for messages
    pub label: String,
}

/// Everything about a network run that does not depend on the state.
#[derive(Clone, Debug)]
pub struct NetSetup {
    pub(crate) vessels: Vec<Setup>,
    pub(crate) names: Vec<String>,
    pub(crate) junctions: Vec<JunctionSetup>,
    /// first node of every vessel in the concatenated nodes (see the module docs)
    pub(crate) offs: Vec<usize>,
    /// start of the fluxes in the state
    pub(crate) fo: usize,
    /// state length
    pub(crate) len: usize,
    /// the concatenated kernel constants and geometry, when the vessels share their scalars
    pub(crate) fused: Option<Fused>,
    pub(crate) dt: f64,
    pub(crate) n_steps: usize,
    pub(crate) rho: f64,
}

impl NetSetup {
    /// Precompute what the stepper needs for `problem`.
    pub fn new(problem: &NetProblem) -> Result<NetSetup> {
        let net = &problem.network;
        let nv = net.len();
        let mut vessels = Vec::with_capacity(nv);
        for v in 0..nv {
            let (a, q) = problem.initial_state(v);
            let s = Setup::for_vessel(
                net.vessel(v),
                net.condition(v, Side::Inlet),
                net.condition(v, Side::Outlet),
                problem.dt,
                problem.n_steps,
                a,
                q,
            )
            .map_err(|e| e.in_vessel(net.name(v), nv))?;
            vessels.push(s);
        }
        let junctions = (0..net.junctions().len())
            .map(|j| JunctionSetup {
                ends: net.junction_ends(j).to_vec(),
                total: net.junctions()[j].pressure == crate::network::JunctionPressure::Total,
                label: format!("{j} {}", net.junctions()[j].describe()),
            })
            .collect();
        Ok(NetSetup::assemble(
            vessels,
            net.names().map(String::from).collect(),
            junctions,
            problem.dt,
            problem.n_steps,
            net.density(),
        ))
    }

    /// The network of one vessel of a single-vessel problem (its [`Setup`] exactly as
    /// [`Setup::new`] makes it).
    pub fn from_problem(problem: &Problem) -> Result<NetSetup> {
        let s = Setup::new(problem)?;
        let rho = s.sc.rho;
        Ok(NetSetup::assemble(
            vec![s],
            vec!["vessel".to_string()],
            vec![],
            problem.dt,
            problem.n_steps,
            rho,
        ))
    }

    fn assemble(
        vessels: Vec<Setup>,
        names: Vec<String>,
        junctions: Vec<JunctionSetup>,
        dt: f64,
        n_steps: usize,
        rho: f64,
    ) -> NetSetup {
        let mut offs = Vec::with_capacity(vessels.len());
        let mut nodes = 0;
        for s in &vessels {
            offs.push(nodes);
            nodes += s.n;
        }
        let fo = flux_offset(nodes);
        let fused = Fused::new(&vessels);
        NetSetup {
            vessels,
            names,
            junctions,
            offs,
            fo,
            len: 2 * fo,
            fused,
            dt,
            n_steps,
            rho,
        }
    }

    /// This setup stepping vessel by vessel even where its vessels share their scalars (the
    /// fused passes of the module docs off): for tests that the two agree bitwise.
    #[doc(hidden)]
    pub fn without_fused_passes(mut self) -> NetSetup {
        self.fused = None;
        self
    }

    /// Whether the kernel pass and assembly run once over every node (module docs).
    pub fn fused(&self) -> bool {
        self.fused.is_some()
    }

    /// Does some vessel have a visco-elastic wall (docs/model.md §14)?
    pub fn any_viscous(&self) -> bool {
        self.vessels.iter().any(|v| v.visco.is_some())
    }

    /// Number of vessels.
    pub fn n_vessels(&self) -> usize {
        self.vessels.len()
    }

    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.n_steps
    }

    /// Time step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Length of a network state (see the module docs).
    pub fn state_len(&self) -> usize {
        self.len
    }

    /// Total number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.vessels.iter().map(|s| s.n).sum()
    }

    /// Vessel v's setup.
    pub fn vessel(&self, v: usize) -> &Setup {
        &self.vessels[v]
    }

    /// The (area, flux) of vessel v in a network state.
    #[inline]
    pub fn parts<'a>(&self, v: usize, u: &'a [f64]) -> (&'a [f64], &'a [f64]) {
        let (o, n, f) = (self.offs[v], self.vessels[v].n, self.fo);
        (&u[o..o + n], &u[f + o..f + o + n])
    }

    /// [`NetSetup::parts`], mutable.
    #[inline]
    pub fn parts_mut<'a>(&self, v: usize, u: &'a mut [f64]) -> (&'a mut [f64], &'a mut [f64]) {
        let (o, n, f) = (self.offs[v], self.vessels[v].n, self.fo);
        let (a, q) = u[..2 * f].split_at_mut(f);
        (&mut a[o..o + n], &mut q[o..o + n])
    }

    /// The initial state.
    pub(crate) fn initial(&self) -> AVec {
        let mut u = AVec::zeros(self.len);
        for (v, s) in self.vessels.iter().enumerate() {
            let (a, q) = self.parts_mut(v, &mut u);
            a.copy_from_slice(&s.a_init);
            q.copy_from_slice(&s.q_init);
        }
        u
    }

    /// Check every node of every vessel of a state.
    pub fn check_state(&self, step: usize, u: &[f64]) -> Result<()> {
        let nv = self.vessels.len();
        for (v, s) in self.vessels.iter().enumerate() {
            let (a, q) = self.parts(v, u);
            s.check_state(step, a, q)
                .map_err(|e| e.in_vessel(&self.names[v], nv))?;
        }
        Ok(())
    }

    /// The end values `[U_0, U_N]` of every vessel of a state.
    pub(crate) fn end_values(&self, u: &[f64], out: &mut [[[f64; 2]; 2]]) {
        for (v, s) in self.vessels.iter().enumerate() {
            let (a, q) = self.parts(v, u);
            out[v] = [[a[0], q[0]], [a[s.n - 1], q[s.n - 1]]];
        }
    }

    /// Largest number of ends of a junction.
    pub(crate) fn max_junction_ends(&self) -> usize {
        self.junctions
            .iter()
            .map(|j| j.ends.len())
            .max()
            .unwrap_or(0)
    }
}

/// Index of `side` in the per-vessel end arrays.
#[inline]
pub(crate) fn side_ix(side: Side) -> usize {
    match side {
        Side::Inlet => 0,
        Side::Outlet => 1,
    }
}

/// The kernel constants and element geometry of every vessel concatenated (see the module
/// docs), for vessels that share `alpha`, `K_R` and `beta1`.
#[derive(Clone, Debug)]
pub(crate) struct Fused {
    /// nodes in all
    pub n: usize,
    pub alpha: f64,
    pub kr: f64,
    pub beta1: f64,
    pub nc: NodeConsts,
    pub lim: AVec,
    /// per element (`n - 1`, the placeholders between vessels included): h, 1/h, h/3, h/6
    pub h: AVec,
    pub ih: AVec,
    pub h3: AVec,
    pub h6: AVec,
    pub dt: f64,
}

impl Fused {
    /// The fused constants of `vessels`, if there are several and they share the scalars.
    pub(crate) fn new(vessels: &[Setup]) -> Option<Fused> {
        let s0 = vessels.first()?;
        let same = |s: &Setup| {
            s.sc.alpha == s0.sc.alpha && s.sc.kr == s0.sc.kr && s.sc.beta1 == s0.sc.beta1
        };
        if vessels.len() < 2 || !vessels.iter().all(same) {
            return None;
        }
        let n: usize = vessels.iter().map(|s| s.n).sum();
        let cat = |f: &dyn Fn(&Setup) -> &[f64]| {
            let mut v = AVec::zeros(n);
            let mut o = 0;
            for s in vessels {
                v[o..o + s.n].copy_from_slice(f(s));
                o += s.n;
            }
            v
        };
        // elements: each vessel's, then a placeholder (h = 1) before the next vessel
        let cat_el = |f: &dyn Fn(&Setup) -> &[f64], fill: f64| {
            let mut v = AVec::zeros(n - 1);
            let mut o = 0;
            for s in vessels {
                let m = s.n - 1;
                v[o..o + m].copy_from_slice(&f(s)[..m]);
                if o + m < n - 1 {
                    v[o + m] = fill;
                }
                o += s.n;
            }
            v
        };
        Some(Fused {
            n,
            alpha: s0.sc.alpha,
            kr: s0.sc.kr,
            beta1: s0.sc.beta1,
            nc: NodeConsts {
                inv_a0: cat(&|s| &s.nc.inv_a0),
                k: cat(&|s| &s.nc.k),
                g: cat(&|s| &s.nc.g),
                ca: cat(&|s| &s.nc.ca),
                cb: cat(&|s| &s.nc.cb),
                e1: cat(&|s| &s.nc.e1),
            },
            lim: cat(&|s| &s.lim_h),
            h: cat_el(&|s| &s.h, 1.0),
            ih: cat_el(&|s| &s.ih, 1.0),
            h3: cat_el(&|s| &s.h3, 1.0 / 3.0),
            h6: cat_el(&|s| &s.h6, 1.0 / 6.0),
            dt: s0.dt,
        })
    }

    pub(crate) fn kernel_consts(&self) -> KernelConsts<'_> {
        KernelConsts {
            alpha: self.alpha,
            kr: self.kr,
            beta1: self.beta1,
            nc: &self.nc,
            lim: &self.lim,
        }
    }

    pub(crate) fn elem_geom(&self) -> ElemGeom<'_> {
        ElemGeom {
            dt: self.dt,
            h: &self.h,
            ih: &self.ih,
            h3: &self.h3,
            h6: &self.h6,
        }
    }
}

/// Scratch of the network stepper (allocated once per run), and the second core of a large
/// network's forward steps when the process asks for two ([`super::parallel`]).
#[derive(Debug)]
pub struct NetWorkspace {
    pub(crate) ws: Vec<Workspace>,
    /// the kernel values and right-hand sides of every node (a fused network)
    pub(crate) fws: Option<Workspace>,
    /// end values `[U_0^{n+1}, U_N^{n+1}]` of every vessel
    pub(crate) ub: Vec<[[f64; 2]; 2]>,
    /// every vessel's ends' compatibility conditions from `U^n` (inlet, outlet; the fused step)
    pub(crate) ends: Vec<[Compat; 2]>,
    pub(crate) jeq: Vec<EndEq>,
    pub(crate) ja: Vec<f64>,
    pub(crate) jq: Vec<f64>,
    pub(crate) jp: Vec<f64>,
    pub(crate) jd: Vec<f64>,
    /// the helper thread and the two vessel groups (forward runs of large networks)
    pub(crate) two: Option<Box<TwoCores>>,
}

impl NetWorkspace {
    /// Scratch for `s`.
    pub fn new(s: &NetSetup) -> NetWorkspace {
        let mut nw = NetWorkspace::new_without_kernel_scratch(s);
        if let Some(f) = &s.fused {
            nw.fws = Some(Workspace::new(f.n));
        } else {
            nw.ws = s.vessels.iter().map(|v| Workspace::new(v.n)).collect();
        }
        nw
    }

    /// The junction and end scratch of `s`, without the kernel passes' (`ws`, `fws` empty).
    pub(crate) fn new_without_kernel_scratch(s: &NetSetup) -> NetWorkspace {
        let k = s.max_junction_ends();
        NetWorkspace {
            ws: vec![],
            fws: None,
            ub: vec![[[0.0; 2]; 2]; s.vessels.len()],
            ends: vec![[Compat::default(); 2]; s.vessels.len()],
            jeq: vec![EndEq::default(); k],
            ja: vec![0.0; k],
            jq: vec![0.0; k],
            jp: vec![0.0; k],
            jd: vec![0.0; k],
            two: None,
        }
    }

    /// Scratch for the forward steps of a run: [`NetWorkspace::new`]'s, with the second core
    /// when [`super::parallel::threads`] is 2 and the network is large (results bitwise the
    /// same).
    pub fn for_forward(s: &NetSetup) -> NetWorkspace {
        match TwoCores::for_network(s) {
            Some(t) => NetWorkspace::with_two_cores(s, t),
            None => NetWorkspace::new(s),
        }
    }

    /// [`NetWorkspace::new`] with the vessels `0..cut` on this thread and the others on a
    /// helper (tests of the two-core step on small networks; `None` if the cut leaves a group
    /// empty).
    #[doc(hidden)]
    pub fn two_cores_at(s: &NetSetup, cut: usize) -> Option<NetWorkspace> {
        TwoCores::with_cut(s, cut).map(|t| NetWorkspace::with_two_cores(s, t))
    }

    /// The scratch of a two-core run: the groups have their own kernel scratch, so none for
    /// the whole network (the serial step that reports a failure makes the vessels' own).
    fn with_two_cores(s: &NetSetup, t: TwoCores) -> NetWorkspace {
        let mut nw = NetWorkspace::new_without_kernel_scratch(s);
        nw.two = Some(Box::new(t));
        nw
    }

    /// Whether the forward steps run on two cores.
    pub fn two_cores(&self) -> bool {
        self.two.is_some()
    }
}

/// The junction equations' data of end (vessel v, side) from its compatibility condition `c`
/// (from `U^n` of that vessel), its external pressure relative to `pref` (the junction's first
/// end's).
#[inline]
pub(crate) fn end_eq(s: &Setup, side: Side, c: &Compat, pref: f64) -> EndEq {
    let b = s.side_nodes(side).0;
    EndEq {
        sign: match side {
            Side::Outlet => 1.0,
            Side::Inlet => -1.0,
        },
        mu: c.lam_o,
        w: Vector2::new(-c.lam_o, 1.0).dot(&c.e),
        a0: s.a0[b],
        b0: s.b0[b],
        b1: s.sc.beta1,
        pext: s.pext - pref,
    }
}

/// Phase 1 of a step for vessel v: kernel pass (with the checks of `U^n`) and the boundary
/// systems of its ends that have conditions, into `ub`.
#[inline]
pub(crate) fn vessel_kernel_and_boundaries(
    s: &Setup,
    ws: &mut Workspace,
    ub: &mut [[f64; 2]; 2],
    n: usize,
    a: &[f64],
    q: &[f64],
) -> Result<()> {
    kernel_pass(s, ws, n, a, q)?;
    vessel_boundaries(s, ub, n, a, q)
}

/// The boundary systems of vessel v's ends that have conditions (from `U^n`), into `ub`.
#[inline]
pub(crate) fn vessel_boundaries(
    s: &Setup,
    ub: &mut [[f64; 2]; 2],
    n: usize,
    a: &[f64],
    q: &[f64],
) -> Result<()> {
    vessel_boundaries_with(s, ub, n, a, q, |side| compat(s, side, a, q))
}

/// [`vessel_boundaries`] with each end's compatibility condition from `comp` (computed there,
/// or beforehand by [`all_compat`]).
#[inline]
fn vessel_boundaries_with(
    s: &Setup,
    ub: &mut [[f64; 2]; 2],
    n: usize,
    a: &[f64],
    q: &[f64],
    comp: impl Fn(Side) -> Compat,
) -> Result<()> {
    for side in [Side::Inlet, Side::Outlet] {
        if s.bc(side).kind != BcKind::Junction {
            let sys = boundary_system_with(s, side, n, a, q, comp(side))?;
            let x = solve2x2(&sys.theta, &sys.t);
            ub[side_ix(side)] = [x[0], x[1]];
        }
    }
    Ok(())
}

/// Every end's compatibility condition from `U^n`, into `out` (inlet, outlet per vessel): one
/// loop of independent, latency-bound evaluations (two divisions and two square roots each)
/// that the processor overlaps, instead of one at a time between the ends' systems. The same
/// operations as [`compat`] at each end, so the same bits.
#[inline]
pub(crate) fn all_compat(ns: &NetSetup, u: &[f64], out: &mut [[Compat; 2]]) {
    let nv = ns.vessels.len();
    let end = |v: usize, side: Side| -> EndRef<'_> {
        let (a, q) = ns.parts(v, u);
        (&ns.vessels[v], side, a, q)
    };
    // two vessels (four ends) at a time, the last odd vessel alone
    let mut v = 0;
    while v + 2 <= nv {
        let c = compat4(&[
            end(v, Side::Inlet),
            end(v, Side::Outlet),
            end(v + 1, Side::Inlet),
            end(v + 1, Side::Outlet),
        ]);
        out[v] = [c[0], c[1]];
        out[v + 1] = [c[2], c[3]];
        v += 2;
    }
    if v < nv {
        let s = &ns.vessels[v];
        let (a, q) = ns.parts(v, u);
        out[v] = [compat(s, Side::Inlet, a, q), compat(s, Side::Outlet, a, q)];
    }
}

/// Phase 3 of a step for vessel v: the interior from the end values `ub`.
#[inline]
pub(crate) fn vessel_interior(
    s: &Setup,
    ws: &mut Workspace,
    ub: &[[f64; 2]; 2],
    a: &[f64],
    q: &[f64],
    an: &mut [f64],
    qn: &mut [f64],
) {
    assemble_rhs(s, ws, a, q);
    vessel_solve(s, ub, &mut ws.ra[..s.n], &mut ws.rq[..s.n], an, qn);
}

/// The end of phase 3 for vessel v: its assembled right-hand side `(ra, rq)` (its n rows) with
/// the end values `ub` moved to it, the mass solve, the end values set, and the viscous step
/// of a visco-elastic wall.
#[inline]
pub(crate) fn vessel_solve(
    s: &Setup,
    ub: &[[f64; 2]; 2],
    ra: &mut [f64],
    rq: &mut [f64],
    an: &mut [f64],
    qn: &mut [f64],
) {
    let [ul, ur] = *ub;
    let nn = s.n;
    // boundary values to the right-hand side: M_IB U_B
    ra[1] -= s.h6[0] * ul[0];
    rq[1] -= s.h6[0] * ul[1];
    ra[nn - 2] -= s.h6[nn - 2] * ur[0];
    rq[nn - 2] -= s.h6[nn - 2] * ur[1];
    s.mass.solve2_into(
        &ra[1..nn - 1],
        &rq[1..nn - 1],
        &mut an[1..nn - 1],
        &mut qn[1..nn - 1],
    );
    an[0] = ul[0];
    qn[0] = ul[1];
    an[nn - 1] = ur[0];
    qn[nn - 1] = ur[1];
    if let Some(v) = &s.visco {
        // the Kelvin–Voigt correction of the flux (docs/model.md §14); ra, rq are free now
        super::visco::correct(v, an, qn, ra, rq);
    }
}

/// Phase 2 of a step: junction j's root from `U^n`, into `nw.ub`.
pub(crate) fn solve_junction(
    ns: &NetSetup,
    nw: &mut NetWorkspace,
    j: usize,
    n: usize,
    u: &[f64],
) -> Result<()> {
    for &(v, side) in &ns.junctions[j].ends {
        let s = &ns.vessels[v];
        let (a, q) = ns.parts(v, u);
        nw.ends[v][side_ix(side)] = compat(s, side, a, q);
    }
    solve_junction_from(ns, nw, j, n, u)
}

/// [`solve_junction`] from the ends' compatibility conditions in `nw.ends` ([`all_compat`]).
fn solve_junction_from(
    ns: &NetSetup,
    nw: &mut NetWorkspace,
    j: usize,
    n: usize,
    u: &[f64],
) -> Result<()> {
    let js = &ns.junctions[j];
    let pref = ns.vessels[js.ends[0].0].pext;
    for (m, &(v, side)) in js.ends.iter().enumerate() {
        let s = &ns.vessels[v];
        nw.jeq[m] = end_eq(s, side, &nw.ends[v][side_ix(side)], pref);
        nw.ja[m] = u[ns.offs[v] + s.side_nodes(side).0];
    }
    let k = js.ends.len();
    junction::newton(
        &nw.jeq[..k],
        ns.rho,
        js.total,
        &mut nw.ja[..k],
        &mut nw.jq[..k],
        &mut nw.jp[..k],
        &mut nw.jd[..k],
    )
    .map_err(|f| Tg1dError::Junction {
        junction: js.label.clone(),
        step: n,
        iterations: f.iterations,
        residual: f.residual,
        reason: f.reason.to_string(),
    })?;
    for (m, &(v, side)) in js.ends.iter().enumerate() {
        nw.ub[v][side_ix(side)] = [nw.ja[m], nw.jq[m]];
    }
    Ok(())
}

/// One step `U^n -> U^{n+1}` of the network: `u` holds `U^n`, the result goes to `un`.
pub fn net_step(
    ns: &NetSetup,
    nw: &mut NetWorkspace,
    n: usize,
    u: &[f64],
    un: &mut [f64],
) -> Result<()> {
    if let Some(t) = &mut nw.two {
        if t.step(ns, n, u, un) {
            return Ok(());
        }
        // a check or a junction failed on some core: the serial step says where
    }
    if let (Some(f), Some(fws)) = (&ns.fused, &mut nw.fws) {
        let (fo, nt) = (ns.fo, f.n);
        if kernel_pass_checked(&f.kernel_consts(), fws, &u[..nt], &u[fo..fo + nt], nt) {
            return fused_step(ns, nw, n, u, un);
        }
        // a node failed its checks: the vessel-by-vessel step names it
        return unfused_step(ns, nw, n, u, un);
    }
    unfused_step(ns, nw, n, u, un)
}

/// [`net_step`] after the fused kernel pass (`nw.fws` holds its values).
fn fused_step(
    ns: &NetSetup,
    nw: &mut NetWorkspace,
    n: usize,
    u: &[f64],
    un: &mut [f64],
) -> Result<()> {
    let nv = ns.vessels.len();
    all_compat(ns, u, &mut nw.ends);
    for v in 0..nv {
        let (a, q) = ns.parts(v, u);
        let c = nw.ends[v];
        vessel_boundaries_with(&ns.vessels[v], &mut nw.ub[v], n, a, q, |side| {
            c[side_ix(side)]
        })
        .map_err(|e| e.in_vessel(&ns.names[v], nv))?;
    }
    for j in 0..ns.junctions.len() {
        solve_junction_from(ns, nw, j, n, u)?;
    }
    let (f, fws) = (ns.fused.as_ref().unwrap(), nw.fws.as_mut().unwrap());
    let (fo, nt) = (ns.fo, f.n);
    assemble_rhs_with(&f.elem_geom(), fws, &u[..nt], &u[fo..fo + nt], nt);
    for v in 0..nv {
        let (o, m) = (ns.offs[v], ns.vessels[v].n);
        let (an, qn) = ns.parts_mut(v, un);
        vessel_solve(
            &ns.vessels[v],
            &nw.ub[v],
            &mut fws.ra[o..o + m],
            &mut fws.rq[o..o + m],
            an,
            qn,
        );
    }
    Ok(())
}

/// [`net_step`] vessel by vessel.
fn unfused_step(
    ns: &NetSetup,
    nw: &mut NetWorkspace,
    n: usize,
    u: &[f64],
    un: &mut [f64],
) -> Result<()> {
    if nw.ws.is_empty() {
        // (a fused network's scratch: the vessels' own, once, on this slow path)
        nw.ws = ns.vessels.iter().map(|v| Workspace::new(v.n)).collect();
    }
    let nv = ns.vessels.len();
    for v in 0..nv {
        let (a, q) = ns.parts(v, u);
        vessel_kernel_and_boundaries(&ns.vessels[v], &mut nw.ws[v], &mut nw.ub[v], n, a, q)
            .map_err(|e| e.in_vessel(&ns.names[v], nv))?;
    }
    for j in 0..ns.junctions.len() {
        solve_junction(ns, nw, j, n, u)?;
    }
    for v in 0..nv {
        let (a, q) = ns.parts(v, u);
        let (an, qn) = ns.parts_mut(v, un);
        vessel_interior(&ns.vessels[v], &mut nw.ws[v], &nw.ub[v], a, q, an, qn);
    }
    Ok(())
}

/// A network trajectory, sampled every `every` steps.
#[derive(Clone, Debug)]
pub struct NetTrajectory {
    /// times of the kept steps
    pub t: Vec<f64>,
    /// kept step indices
    pub steps: Vec<usize>,
    /// per vessel: areas, row-major (n_kept x n_nodes of that vessel)
    pub area: Vec<Vec<f64>>,
    /// per vessel: fluxes, row-major
    pub flux: Vec<Vec<f64>>,
    /// per vessel: node count
    pub n_nodes: Vec<usize>,
}

/// Run a network problem to its end, keeping steps `0, every, 2 every, ...` (and the last).
pub fn simulate_network(problem: &NetProblem, every: usize) -> Result<NetTrajectory> {
    let s = NetSetup::new(problem)?;
    simulate_net_setup(&s, every)
}

/// [`simulate_network`] from a prepared [`NetSetup`].
pub fn simulate_net_setup(s: &NetSetup, every: usize) -> Result<NetTrajectory> {
    simulate_net_setup_with(s, &mut NetWorkspace::for_forward(s), every)
}

/// [`simulate_net_setup`] stepping with the scratch `nw` (made for `s`; e.g. one of
/// [`NetWorkspace::two_cores_at`]).
pub fn simulate_net_setup_with(
    s: &NetSetup,
    nw: &mut NetWorkspace,
    every: usize,
) -> Result<NetTrajectory> {
    if every == 0 {
        return Err(Tg1dError::input("every", "must be at least 1"));
    }
    let n_keep = s.n_steps / every + 1 + usize::from(s.n_steps % every != 0);
    let n_tot = s.n_nodes();
    let bytes = (n_keep as f64) * (n_tot as f64) * 16.0;
    if bytes > super::MAX_TRAJECTORY_BYTES {
        return Err(Tg1dError::input(
            "every",
            format!(
                "keeping {n_keep} states of {n_tot} nodes needs {:.1} GiB -- keep fewer steps (a larger `every`)",
                bytes / (1u64 << 30) as f64
            ),
        ));
    }
    let nv = s.vessels.len();
    let fix = super::TRAJECTORY_FIX;
    let rows = |what: &str| -> Result<Vec<Vec<f64>>> {
        s.vessels
            .iter()
            .map(|v| crate::error::try_vec(n_keep * v.n, what, fix))
            .collect()
    };
    let mut tr = NetTrajectory {
        t: crate::error::try_vec(n_keep, "the trajectory's times", fix)?,
        steps: crate::error::try_vec(n_keep, "the trajectory's steps", fix)?,
        area: rows("the trajectory's areas")?,
        flux: rows("the trajectory's fluxes")?,
        n_nodes: s.vessels.iter().map(|v| v.n).collect(),
    };
    for v in 0..nv {
        crate::history::pages::advise_huge_pages(&mut tr.area[v]);
        crate::history::pages::advise_huge_pages(&mut tr.flux[v]);
    }
    let mut u = s.initial();
    s.check_state(0, &u)?;
    let mut un = AVec::zeros(s.len);
    let keep = |k: usize, u: &[f64], tr: &mut NetTrajectory| {
        tr.t.push(k as f64 * s.dt);
        tr.steps.push(k);
        for v in 0..nv {
            let (a, q) = s.parts(v, u);
            tr.area[v].extend_from_slice(a);
            tr.flux[v].extend_from_slice(q);
        }
    };
    keep(0, &u, &mut tr);
    let mut ticker = crate::interrupt::Ticker::new(n_tot);
    for k in 0..s.n_steps {
        ticker.tick()?;
        net_step(s, nw, k, &u, &mut un)?;
        std::mem::swap(&mut u, &mut un);
        if (k + 1) % every == 0 || k + 1 == s.n_steps {
            keep(k + 1, &u, &mut tr);
        }
    }
    s.check_state(s.n_steps, &u)?;
    Ok(tr)
}
