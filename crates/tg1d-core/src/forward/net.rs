//! The network stepper (docs/model.md §9): every vessel's kernel pass and boundary systems,
//! then each junction's Newton solve, then every vessel's interior. A single-vessel problem is
//! the network of one vessel: the same functions, in the same order, so its results are
//! bitwise those of the single-vessel stepper.
//!
//! State layout: vessel v occupies `[off_v, off_v + 2 f_v)` of the network state, its area at
//! `[off_v, off_v + n_v)` and its flux at `[off_v + f_v, off_v + f_v + n_v)`, with
//! `f_v = ceil(n_v / 4) 4` (both parts aligned for the vector passes). For one vessel this is
//! the single-vessel state layout.

use super::junction::{self, EndEq};
use super::{
    assemble_rhs, boundary_system, compat, kernel_pass, solve2x2, BcKind, Compat, Setup, Side,
    Workspace,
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
    /// block start of every vessel in the state
    pub(crate) offs: Vec<usize>,
    /// state length
    pub(crate) len: usize,
    pub(crate) dt: f64,
    pub(crate) n_steps: usize,
    pub(crate) rho: f64,
}

impl NetSetup {
    /// Precompute what the stepper needs for `problem`.
    pub fn new(problem: &NetProblem) -> Result<NetSetup> {
        problem.validate()?;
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
        let mut len = 0;
        for s in &vessels {
            offs.push(len);
            len += 2 * flux_offset(s.n);
        }
        NetSetup {
            vessels,
            names,
            junctions,
            offs,
            len,
            dt,
            n_steps,
            rho,
        }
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
        let (o, n) = (self.offs[v], self.vessels[v].n);
        let f = flux_offset(n);
        (&u[o..o + n], &u[o + f..o + f + n])
    }

    /// [`NetSetup::parts`], mutable.
    #[inline]
    pub fn parts_mut<'a>(&self, v: usize, u: &'a mut [f64]) -> (&'a mut [f64], &'a mut [f64]) {
        let (o, n) = (self.offs[v], self.vessels[v].n);
        let f = flux_offset(n);
        let (a, q) = u[o..o + 2 * f].split_at_mut(f);
        (&mut a[..n], &mut q[..n])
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

/// Scratch of the network stepper (allocated once per run).
#[derive(Clone, Debug)]
pub struct NetWorkspace {
    pub(crate) ws: Vec<Workspace>,
    /// end values `[U_0^{n+1}, U_N^{n+1}]` of every vessel
    pub(crate) ub: Vec<[[f64; 2]; 2]>,
    pub(crate) jeq: Vec<EndEq>,
    pub(crate) ja: Vec<f64>,
    pub(crate) jq: Vec<f64>,
    pub(crate) jp: Vec<f64>,
    pub(crate) jd: Vec<f64>,
}

impl NetWorkspace {
    /// Scratch for `s`.
    pub fn new(s: &NetSetup) -> NetWorkspace {
        let k = s.max_junction_ends();
        NetWorkspace {
            ws: s.vessels.iter().map(|v| Workspace::new(v.n)).collect(),
            ub: vec![[[0.0; 2]; 2]; s.vessels.len()],
            jeq: vec![EndEq::default(); k],
            ja: vec![0.0; k],
            jq: vec![0.0; k],
            jp: vec![0.0; k],
            jd: vec![0.0; k],
        }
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
    for side in [Side::Inlet, Side::Outlet] {
        if s.bc(side).kind != BcKind::Junction {
            let sys = boundary_system(s, side, n, a, q)?;
            let x = solve2x2(&sys.theta, &sys.t);
            ub[side_ix(side)] = [x[0], x[1]];
        }
    }
    Ok(())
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
    let [ul, ur] = *ub;
    assemble_rhs(s, ws, a, q);
    let nn = s.n;
    // boundary values to the right-hand side: M_IB U_B
    ws.ra[1] -= s.h6[0] * ul[0];
    ws.rq[1] -= s.h6[0] * ul[1];
    ws.ra[nn - 2] -= s.h6[nn - 2] * ur[0];
    ws.rq[nn - 2] -= s.h6[nn - 2] * ur[1];
    s.mass.solve2_into(
        &ws.ra[1..nn - 1],
        &ws.rq[1..nn - 1],
        &mut an[1..nn - 1],
        &mut qn[1..nn - 1],
    );
    an[0] = ul[0];
    qn[0] = ul[1];
    an[nn - 1] = ur[0];
    qn[nn - 1] = ur[1];
}

/// Phase 2 of a step: junction j's root from `U^n`, into `nw.ub`.
pub(crate) fn solve_junction(
    ns: &NetSetup,
    nw: &mut NetWorkspace,
    j: usize,
    n: usize,
    u: &[f64],
) -> Result<()> {
    let js = &ns.junctions[j];
    let k = js.ends.len();
    let pref = ns.vessels[js.ends[0].0].pext;
    for (m, &(v, side)) in js.ends.iter().enumerate() {
        let s = &ns.vessels[v];
        let (a, q) = ns.parts(v, u);
        nw.jeq[m] = end_eq(s, side, &compat(s, side, a, q), pref);
        nw.ja[m] = a[s.side_nodes(side).0];
    }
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
    let mut nw = NetWorkspace::new(s);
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
        net_step(s, &mut nw, k, &u, &mut un)?;
        std::mem::swap(&mut u, &mut un);
        if (k + 1) % every == 0 || k + 1 == s.n_steps {
            keep(k + 1, &u, &mut tr);
        }
    }
    s.check_state(s.n_steps, &u)?;
    Ok(tr)
}
