//! The tangent-linear model: the directional derivative of the whole run (and of J) along a
//! direction in the space of all model inputs.

use super::InputVector;
use crate::error::{Result, Tg1dError};
use crate::forward::junction;
use crate::forward::net::{side_ix, solve_junction, vessel_solve, NetSetup, NetWorkspace};
use crate::forward::visco::{self, ViscoLin};
use crate::forward::{
    assemble_rhs, boundary_system, compat, element, kernel_pass, solve2x2, windkessel_row_jac,
    BcData, BcKind, Compat, Element, Setup, Side, Workspace,
};
use crate::network::NetProblem;
use crate::observe::{misfit_from_sums, Misfit, ObsOperator, Observations};
use crate::simd::AVec;
use crate::wall_law::{self, characteristics_jac, kernel_jac, NIN};
use nalgebra::{Matrix2, Vector2};

/// Result of a tangent-linear run.
#[derive(Clone, Debug)]
pub struct TangentRun {
    /// the misfit at the base point
    pub misfit: Misfit,
    /// dJ along the direction
    pub dj: f64,
    /// tangent of the model values at the observations (area, nt x nz)
    pub d_area: Vec<f64>,
    /// tangent of the model values at the observations (flux, nt x nz)
    pub d_flux: Vec<f64>,
    /// the model values at the observations (area)
    pub area: Vec<f64>,
    /// the model values at the observations (flux)
    pub flux: Vec<f64>,
    /// tangent of the model pressures at the observations (empty without pressure data)
    pub d_pressure: Vec<f64>,
    /// the model pressures at the observations (empty without pressure data)
    pub pressure: Vec<f64>,
    /// every measured clinical value (docs/model.md §5.1): what and where it is, its weight
    pub clinical: Vec<crate::clinical::ClinicalRow>,
    /// their model values at the base point
    pub clinical_values: Vec<f64>,
    /// their tangents
    pub d_clinical: Vec<f64>,
    /// the tangent of the final state `U^{Nt}`, per vessel (area, flux)
    pub d_end: Vec<(Vec<f64>, Vec<f64>)>,
}

#[inline]
fn interp_tangent(bc: &BcData, n: usize, dv: &[f64]) -> f64 {
    let (k, w) = bc.weights(n);
    (1.0 - w) * dv[k] + w * dv[k + 1]
}

fn check_shape(name: &str, v: &[f64], n: usize) -> Result<()> {
    if v.len() != n {
        return Err(Tg1dError::input(
            format!("direction {name}"),
            format!("has {} entries, expected {n}", v.len()),
        ));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(Tg1dError::input(
            format!("direction {name}"),
            format!("entry {i} is {} -- give finite values", v[i]),
        ));
    }
    Ok(())
}

/// Tangent of an end's compatibility row (docs/model.md §4): the row `l_out` and its right-hand
/// side `l_out . e` with their tangents `dl_out`, `dt1`, and the speeds' tangents.
struct CompatTangent {
    comp: Compat,
    dlam_c: f64,
    dl_out: Vector2<f64>,
    dt1: f64,
}

#[allow(clippy::too_many_arguments)]
fn compat_tangent(
    s: &Setup,
    side: Side,
    a: &[f64],
    q: &[f64],
    da: &[f64],
    dq: &[f64],
    d: &InputVector,
    dda0: &[f64],
    ddb0: &[f64],
) -> CompatTangent {
    let (b, nb, h, sigma) = s.side_nodes(side);
    let comp = compat(s, side, a, q);
    let (_, jac) = characteristics_jac(&s.node_input(b, a[b], q[b]), &s.sc);
    let dx = [
        da[b], dq[b], d.a0[b], d.beta0[b], dda0[b], ddb0[b], d.alpha, d.beta1, d.kr,
    ];
    let mut dch = [0.0; 3];
    for r in 0..3 {
        dch[r] = (0..NIN).map(|j| jac[r][j] * dx[j]).sum();
    }
    let (dlam_c, dlam_o) = match side {
        Side::Inlet => (dch[1], dch[0]),
        Side::Outlet => (dch[0], dch[1]),
    };
    let ub = Vector2::new(a[b], q[b]);
    let unb = Vector2::new(a[nb], q[nb]);
    let dub = Vector2::new(da[b], dq[b]);
    let dunb = Vector2::new(da[nb], dq[nb]);
    let de = dub
        - (sigma * s.dt / h) * (dlam_c * (unb - ub) + comp.lam_c * (dunb - dub))
        - Vector2::new(0.0, s.dt * dch[2]);
    let l_out = Vector2::new(-comp.lam_o, 1.0);
    let dl_out = Vector2::new(-dlam_o, 0.0);
    let dt1 = dl_out.dot(&comp.e) + l_out.dot(&de);
    CompatTangent {
        comp,
        dlam_c,
        dl_out,
        dt1,
    }
}

/// Tangent of one boundary system.
#[allow(clippy::too_many_arguments)]
fn tangent_boundary(
    s: &Setup,
    side: Side,
    n: usize,
    a: &[f64],
    q: &[f64],
    da: &[f64],
    dq: &[f64],
    d: &InputVector,
    dda0: &[f64],
    ddb0: &[f64],
) -> Result<(Vector2<f64>, Vector2<f64>)> {
    let (b, _, _, _) = s.side_nodes(side);
    let sys = boundary_system(s, side, n, a, q)?;
    let x = solve2x2(&sys.theta, &sys.t);
    let CompatTangent {
        comp,
        dlam_c,
        dl_out,
        dt1,
    } = compat_tangent(s, side, a, q, da, dq, d, dda0, ddb0);
    let lam_c = comp.lam_c;
    let bc = s.bc(side);
    let dsamples = match side {
        Side::Inlet => &d.inlet,
        Side::Outlet => &d.outlet,
    };
    let u0 = match side {
        Side::Inlet => s.u0_in,
        Side::Outlet => s.u0_out,
    };
    let u0 = Vector2::new(u0[0], u0[1]);
    let du0 = Vector2::new(d.initial_area[b], d.initial_flux[b]);
    let (drow, dt0) = match bc.kind {
        BcKind::Flux | BcKind::Area => (Vector2::zeros(), interp_tangent(bc, n, dsamples)),
        BcKind::Pressure => {
            let p = bc.value(n);
            let g = wall_law::area_from_pressure_grad(
                p, s.pext, s.a0[b], s.b0[b], s.sc.beta1, sys.datum, true,
            );
            let dp = interp_tangent(bc, n, dsamples);
            (
                Vector2::zeros(),
                g[0] * dp + g[1] * d.a0[b] + g[2] * d.beta0[b] + g[3] * d.beta1,
            )
        }
        BcKind::NonReflecting => {
            let l_in = Vector2::new(-lam_c, 1.0);
            let dl_in = Vector2::new(-dlam_c, 0.0);
            (dl_in, dl_in.dot(&u0) + l_in.dot(&du0))
        }
        BcKind::Reflection => {
            // row = l_in + rt l_out, rhs = row . u0
            let l_out = Vector2::new(-comp.lam_o, 1.0);
            let row = Vector2::new(-lam_c, 1.0) + bc.rt * l_out;
            let drt = d.rt[side_ix(side)];
            let drow = Vector2::new(-dlam_c, 0.0) + bc.rt * dl_out + drt * l_out;
            (drow, drow.dot(&u0) + row.dot(&du0))
        }
        BcKind::Windkessel => {
            let (_, jw) = windkessel_row_jac(s, b, a[b], q[b], &bc.wk);
            let dwk = if d.windkessel.len() == 3 {
                [d.windkessel[0], d.windkessel[1], d.windkessel[2]]
            } else {
                [0.0; 3]
            };
            let dxw = [
                da[b], dq[b], d.a0[b], d.beta0[b], d.beta1, dwk[0], dwk[1], dwk[2],
            ];
            let t = |r: usize| -> f64 { (0..8).map(|k| jw[r][k] * dxw[k]).sum() };
            (Vector2::new(t(0), t(1)), t(2))
        }
        BcKind::Junction => unreachable!("tangent_boundary of a junction end"),
    };
    let dtheta = Matrix2::new(drow[0], drow[1], dl_out[0], dl_out[1]);
    let rhs = Vector2::new(dt0, dt1) - dtheta * x;
    Ok((x, solve2x2(&sys.theta, &rhs)))
}

/// Per-vessel data of a tangent run: the direction and its fields' nodal derivatives.
struct VesselDir<'a> {
    d: &'a InputVector,
    dda0: Vec<f64>,
    ddb0: Vec<f64>,
}

/// Tangent of vessel v's kernel pass along every direction: `ws` gets the kernel itself,
/// `dws[k][v]` its tangent along direction k (state tangent `du[k]`, inputs `dirs[k][v]`). Each
/// node's Jacobian is computed once for all the directions, into `jb` (entry `(r, j)` of node
/// i at `(r NIN + j) n + i`), then each direction's products run along the nodes.
#[allow(clippy::too_many_arguments)]
fn tangent_kernels(
    ns: &NetSetup,
    v: usize,
    ws: &mut Workspace,
    dws: &mut [Vec<Workspace>],
    jb: &mut Vec<f64>,
    n: usize,
    u: &[f64],
    du: &[AVec],
    dirs: &[Vec<VesselDir>],
) -> Result<()> {
    let s = &ns.vessels[v];
    let (a, q) = ns.parts(v, u);
    kernel_pass(s, ws, n, a, q)?;
    let nn = s.n;
    jb.resize(6 * NIN * nn, 0.0);
    for i in 0..nn {
        let (_, jac) = kernel_jac(&s.node_input(i, a[i], q[i]), &s.sc);
        for (r, row) in jac.iter().enumerate() {
            for (j, x) in row.iter().enumerate() {
                jb[(r * NIN + j) * nn + i] = *x;
            }
        }
    }
    for (k, dw) in dws.iter_mut().enumerate() {
        let dw = &mut dw[v];
        let (da, dq) = ns.parts(v, &du[k]);
        let vd = &dirs[k][v];
        let d = vd.d;
        let cols: [&[f64]; 6] = [da, dq, &d.a0, &d.beta0, &vd.dda0, &vd.ddb0];
        let scal = [d.alpha, d.beta1, d.kr];
        let outs: [&mut [f64]; 6] = [
            &mut dw.f2[..nn],
            &mut dw.b2[..nn],
            &mut dw.h21[..nn],
            &mut dw.h22[..nn],
            &mut dw.bu21[..nn],
            &mut dw.bu22[..nn],
        ];
        for (r, out) in outs.into_iter().enumerate() {
            let row = |j: usize| &jb[(r * NIN + j) * nn..(r * NIN + j + 1) * nn];
            let (j0, j1, j2, j3, j4, j5) = (row(0), row(1), row(2), row(3), row(4), row(5));
            let (j6, j7, j8) = (row(6), row(7), row(8));
            let (c0, c1, c2, c3, c4, c5) = (
                &cols[0][..nn],
                &cols[1][..nn],
                &cols[2][..nn],
                &cols[3][..nn],
                &cols[4][..nn],
                &cols[5][..nn],
            );
            // the sum in the order of the inputs (that of the one-node product it replaces)
            for i in 0..nn {
                out[i] = j0[i] * c0[i]
                    + j1[i] * c1[i]
                    + j2[i] * c2[i]
                    + j3[i] * c3[i]
                    + j4[i] * c4[i]
                    + j5[i] * c5[i]
                    + j6[i] * scal[0]
                    + j7[i] * scal[1]
                    + j8[i] * scal[2];
            }
        }
    }
    Ok(())
}

/// One vessel's interior at step n from its end values `(xl, xr)`: the forward step into
/// `(an, qn)` (the kernel values in `ws` are kept for the tangents), and the viscous step's
/// matrix in `lin` for a visco-elastic wall.
#[allow(clippy::too_many_arguments)]
fn forward_interior(
    s: &Setup,
    ws: &mut Workspace,
    a: &[f64],
    q: &[f64],
    ends: [[f64; 2]; 2],
    an: &mut [f64],
    qn: &mut [f64],
    lin: &mut ViscoLin,
) {
    // the forward step's own interior (and viscous correction, docs/model.md §14)
    assemble_rhs(s, ws, a, q);
    vessel_solve(s, &ends, &mut ws.ra[..s.n], &mut ws.rq[..s.n], an, qn);
    if let Some(v) = &s.visco {
        // its matrix for the tangents
        lin.at(v, an, qn);
    }
}

/// Tangent of one vessel's interior along one direction, after [`forward_interior`] (`ws`
/// holds the kernel values at `U^n`, `(an, qn)` the new state, `lin` its viscous matrix): from
/// the end values' tangents `(dxl, dxr)` into `(dan, dqn)`.
#[allow(clippy::too_many_arguments)]
fn tangent_interior(
    s: &Setup,
    ws: &Workspace,
    dws: &mut Workspace,
    q: &[f64],
    da: &[f64],
    dq: &[f64],
    dends: [[f64; 2]; 2],
    an: &[f64],
    qn: &[f64],
    dan: &mut [f64],
    dqn: &mut [f64],
    d: &InputVector,
    lin: &mut ViscoLin,
) {
    let nn = s.n;
    let dt = s.dt;
    let [[dxl0, dxl1], [dxr0, dxr1]] = dends;
    // tangent of the assembly (product rule on forward::assemble_rhs)
    let hdt2 = 0.5 * dt * dt;
    let qdt2 = 0.25 * dt * dt;
    let hdt = 0.5 * dt;
    dws.ra.iter_mut().for_each(|v| *v = 0.0);
    dws.rq.iter_mut().for_each(|v| *v = 0.0);
    for e in 0..nn - 1 {
        let (ia, ib) = (e, e + 1);
        let Element {
            h,
            ih,
            he21,
            he22,
            be21,
            be22,
            dq: dqe,
            df2,
            v1,
            v2,
            zfac,
        } = element(e, s.h[e], s.ih[e], dt, q, &ws.kernel_view(nn));
        let (h3, h6) = (h / 3.0, h / 6.0);
        let dhe21 = 0.5 * (dws.h21[ia] + dws.h21[ib]);
        let dhe22 = 0.5 * (dws.h22[ia] + dws.h22[ib]);
        let dbe21 = 0.5 * (dws.bu21[ia] + dws.bu21[ib]);
        let dbe22 = 0.5 * (dws.bu22[ia] + dws.bu22[ib]);
        let ddq = dq[ib] - dq[ia];
        let ddf2 = dws.f2[ib] - dws.f2[ia];
        let dv1 = ddq * ih;
        let dv2 = 0.5 * (dws.b2[ia] + dws.b2[ib]) + ddf2 * ih;
        let dw1 = hdt2 * dv2;
        let dw2 = hdt2 * (dhe21 * v1 + he21 * dv1 + dhe22 * v2 + he22 * dv2);
        let dx2 = qdt2 * (dbe21 * dqe + be21 * ddq + dbe22 * df2 + be22 * ddf2);
        let dzfac = hdt2 * dbe22;
        let dza2 = dq[ia] + dzfac * ws.b2[ia] + zfac * dws.b2[ia];
        let dzb2 = dq[ib] + dzfac * ws.b2[ib] + zfac * dws.b2[ib];
        dws.ra[ia] += -hdt * dq[ib] + dw1 + h3 * da[ia] + h6 * da[ib];
        dws.rq[ia] += -hdt * dws.f2[ib] + dw2 + dx2 + h3 * dza2 + h6 * dzb2;
        dws.ra[ib] += hdt * dq[ia] - dw1 + h6 * da[ia] + h3 * da[ib];
        dws.rq[ib] += hdt * dws.f2[ia] - dw2 + dx2 + h6 * dza2 + h3 * dzb2;
    }
    let (h0, hl) = (s.h[0] / 6.0, s.h[nn - 2] / 6.0);
    dws.ra[1] -= h0 * dxl0;
    dws.rq[1] -= h0 * dxl1;
    dws.ra[nn - 2] -= hl * dxr0;
    dws.rq[nn - 2] -= hl * dxr1;
    s.mass
        .solve2(&mut dws.ra[1..nn - 1], &mut dws.rq[1..nn - 1]);
    dan[1..nn - 1].copy_from_slice(&dws.ra[1..nn - 1]);
    dqn[1..nn - 1].copy_from_slice(&dws.rq[1..nn - 1]);
    dan[0] = dxl0;
    dqn[0] = dxl1;
    dan[nn - 1] = dxr0;
    dqn[nn - 1] = dxr1;
    if let Some(v) = &s.visco {
        visco::correct_tangent(v, lin, an, qn, dan, dqn, &d.wall_viscosity, &d.a0);
    }
}

/// Scratch of the tangent steps (allocated once per run): the stepper's, every vessel's end
/// values and, per direction, their tangents, and the junctions' tangent data.
struct TangentScratch {
    nw: NetWorkspace,
    /// per vessel end: (A, Q) at t^{n+1}
    ends: Vec<[[f64; 2]; 2]>,
    /// per direction, per vessel end: (dA, dQ) at t^{n+1}
    dends: Vec<Vec<[[f64; 2]; 2]>>,
    rc: Vec<f64>,
    dp: Vec<f64>,
    dxa: Vec<f64>,
    dxq: Vec<f64>,
    /// the viscous step's matrix (visco-elastic vessels)
    lin: ViscoLin,
    /// the kernel Jacobians of one vessel's nodes
    jb: Vec<f64>,
}

impl TangentScratch {
    fn new(ns: &NetSetup, n_dirs: usize) -> TangentScratch {
        let k = ns.max_junction_ends();
        let nv = ns.vessels.len();
        TangentScratch {
            nw: NetWorkspace::new(ns),
            ends: vec![[[0.0; 2]; 2]; nv],
            dends: vec![vec![[[0.0; 2]; 2]; nv]; n_dirs],
            rc: vec![0.0; k],
            dp: vec![0.0; k],
            dxa: vec![0.0; k],
            dxq: vec![0.0; k],
            lin: ViscoLin::default(),
            jb: Vec::new(),
        }
    }
}

/// Tangent of step n of a network along every direction: `u = U^n` -> `un` (once), and
/// `du[k] = dU^n` -> `dun[k]` for direction k. Each direction's operations are those of a run
/// along it alone (the same bits); what does not depend on the direction (the forward step, the
/// nodes' kernel Jacobians) is computed once.
#[allow(clippy::too_many_arguments)]
fn tangent_net_step(
    ns: &NetSetup,
    ws: &mut [Workspace],
    dws: &mut [Vec<Workspace>],
    sc: &mut TangentScratch,
    dirs: &[Vec<VesselDir>],
    n: usize,
    u: &[f64],
    du: &[AVec],
    un: &mut [f64],
    dun: &mut [AVec],
) -> Result<()> {
    let nv = ns.vessels.len();
    let nd = dirs.len();
    for v in 0..nv {
        let s = &ns.vessels[v];
        let (a, q) = ns.parts(v, u);
        tangent_kernels(ns, v, &mut ws[v], dws, &mut sc.jb, n, u, du, dirs)
            .map_err(|e| e.in_vessel(&ns.names[v], nv))?;
        for side in [Side::Inlet, Side::Outlet] {
            if s.bc(side).kind != BcKind::Junction {
                for k in 0..nd {
                    let (da, dq) = ns.parts(v, &du[k]);
                    let vd = &dirs[k][v];
                    let (x, dx) =
                        tangent_boundary(s, side, n, a, q, da, dq, vd.d, &vd.dda0, &vd.ddb0)
                            .map_err(|e| e.in_vessel(&ns.names[v], nv))?;
                    sc.ends[v][side_ix(side)] = [x[0], x[1]];
                    sc.dends[k][v][side_ix(side)] = [dx[0], dx[1]];
                }
            }
        }
    }
    for (j, js) in ns.junctions.iter().enumerate() {
        solve_junction(ns, &mut sc.nw, j, n, u)?;
        let kk = js.ends.len();
        for k in 0..nd {
            for (m, &(v, side)) in js.ends.iter().enumerate() {
                let s = &ns.vessels[v];
                let (a, q) = ns.parts(v, u);
                let (da, dq) = ns.parts(v, &du[k]);
                let vd = &dirs[k][v];
                let b = s.side_nodes(side).0;
                let x = sc.nw.ub[v][side_ix(side)];
                let ct = compat_tangent(s, side, a, q, da, dq, vd.d, &vd.dda0, &vd.ddb0);
                // -mu dA + dQ = dt1 - dl_out . x
                sc.rc[m] = ct.dt1 - ct.dl_out.dot(&Vector2::new(x[0], x[1]));
                // (solve_junction left each end's equation data in jeq, the root in ja, jq)
                let eq = &sc.nw.jeq[m];
                let p = junction::end_pi(eq, x[0], x[1], ns.rho, js.total);
                let g = junction::pi_param_grad(eq, x[0], p.pw);
                sc.dp[m] = g[0] * vd.d.a0[b] + g[1] * vd.d.beta0[b] + g[2] * vd.d.beta1;
            }
            let nw = &sc.nw;
            junction::tangent(
                &nw.jeq[..kk],
                ns.rho,
                js.total,
                &nw.ja[..kk],
                &nw.jq[..kk],
                &sc.rc[..kk],
                &sc.dp[..kk],
                &mut sc.dxa[..kk],
                &mut sc.dxq[..kk],
            );
            for (m, &(v, side)) in js.ends.iter().enumerate() {
                sc.ends[v][side_ix(side)] = [nw.ja[m], nw.jq[m]];
                sc.dends[k][v][side_ix(side)] = [sc.dxa[m], sc.dxq[m]];
            }
        }
    }
    for v in 0..nv {
        let s = &ns.vessels[v];
        let (a, q) = ns.parts(v, u);
        let (an, qn) = ns.parts_mut(v, un);
        forward_interior(s, &mut ws[v], a, q, sc.ends[v], an, qn, &mut sc.lin);
        for k in 0..nd {
            let (da, dq) = ns.parts(v, &du[k]);
            let (dan, dqn) = ns.parts_mut(v, &mut dun[k]);
            tangent_interior(
                s,
                &ws[v],
                &mut dws[k][v],
                q,
                da,
                dq,
                sc.dends[k][v],
                an,
                qn,
                dan,
                dqn,
                dirs[k][v].d,
                &mut sc.lin,
            );
        }
    }
    Ok(())
}

fn check_direction(s: &Setup, d: &InputVector, what: &str) -> Result<()> {
    let nn = s.n;
    let name = |n: &str| format!("{what}{n}");
    check_shape(&name("a0"), &d.a0, nn)?;
    check_shape(&name("beta0"), &d.beta0, nn)?;
    check_shape(&name("initial_area"), &d.initial_area, nn)?;
    check_shape(&name("initial_flux"), &d.initial_flux, nn)?;
    check_shape(&name("inlet"), &d.inlet, s.inlet.samples().len())?;
    check_shape(&name("outlet"), &d.outlet, s.outlet.samples().len())?;
    let n_wk = if s.outlet.kind == BcKind::Windkessel {
        3
    } else {
        0
    };
    if !(d.windkessel.is_empty() && n_wk == 0) {
        check_shape(&name("windkessel"), &d.windkessel, n_wk)?;
    }
    for (n, v) in [("beta1", d.beta1), ("alpha", d.alpha), ("kr", d.kr)] {
        check_shape(&name(n), &[v], 1)?;
    }
    check_shape(&name("rt"), &d.rt, 2)?;
    // a visco-elastic vessel's direction has one coefficient entry per node; an elastic
    // vessel's none, or zeros (the coefficient does not exist there)
    let n_visc = if s.visco.is_some() { nn } else { 0 };
    if !(d.wall_viscosity.iter().all(|x| *x == 0.0) && n_visc == 0) {
        check_shape(&name("wall_viscosity"), &d.wall_viscosity, n_visc)?;
    }
    Ok(())
}

/// Run the tangent-linear model along direction `d` (shaped like [`InputVector::zeros_for`]).
pub fn tangent(
    problem: &crate::model::Problem,
    obs: &Observations,
    d: &InputVector,
) -> Result<TangentRun> {
    let mut runs = tangent_many(problem, obs, std::slice::from_ref(d))?;
    Ok(runs.remove(0))
}

/// [`tangent`] along several directions at once: one forward run and one tangent per
/// direction, each bitwise the run along it alone (the direction-free work, the forward step
/// and the nodes' kernel Jacobians, done once per step). At least one direction.
pub fn tangent_many(
    problem: &crate::model::Problem,
    obs: &Observations,
    ds: &[InputVector],
) -> Result<Vec<TangentRun>> {
    let ns = NetSetup::from_problem(problem)?;
    let meshes = [&problem.vessel.mesh];
    let dirs: Vec<&[InputVector]> = ds.iter().map(std::slice::from_ref).collect();
    run_tangent(&ns, &meshes, &[(0, obs)], &dirs)
}

/// The tangent-linear model of a network problem along `d` (one direction per vessel, shaped
/// like [`InputVector::zeros_for_network`]), for observation sets bound to its vessels. The
/// tangent model values of the sets are concatenated in [`TangentRun`].
pub fn tangent_network(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    d: &[InputVector],
) -> Result<TangentRun> {
    let mut runs = tangent_network_many(problem, obs, &[d.to_vec()])?;
    Ok(runs.remove(0))
}

/// [`tangent_network`] along several directions at once (see [`tangent_many`]).
pub fn tangent_network_many(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    ds: &[Vec<InputVector>],
) -> Result<Vec<TangentRun>> {
    let ns = NetSetup::new(problem)?;
    let net = &problem.network;
    let meshes: Vec<&crate::mesh::Mesh> = (0..net.len()).map(|v| &net.vessel(v).mesh).collect();
    let dirs: Vec<&[InputVector]> = ds.iter().map(|d| d.as_slice()).collect();
    run_tangent(&ns, &meshes, obs, &dirs)
}

fn run_tangent(
    ns: &NetSetup,
    meshes: &[&crate::mesh::Mesh],
    obs: &[(usize, &Observations)],
    ds: &[&[InputVector]],
) -> Result<Vec<TangentRun>> {
    let nv = ns.n_vessels();
    let nd = ds.len();
    if nd == 0 {
        return Err(Tg1dError::input(
            "directions",
            "none given -- give at least one direction",
        ));
    }
    for (k, d) in ds.iter().enumerate() {
        if d.len() != nv {
            return Err(Tg1dError::input(
                "direction",
                format!(
                    "{}has {} vessel directions; the network has {nv} vessels",
                    if nd > 1 {
                        format!("{k} ")
                    } else {
                        String::new()
                    },
                    d.len()
                ),
            ));
        }
        for v in 0..nv {
            let mut what = if nv == 1 {
                String::new()
            } else {
                format!("vessel '{}' ", ns.names[v])
            };
            if nd > 1 {
                what = format!("{k}: {what}");
            }
            check_direction(ns.vessel(v), &d[v], &what)?;
        }
    }
    let dirs: Vec<Vec<VesselDir>> = ds
        .iter()
        .map(|d| {
            (0..nv)
                .map(|v| VesselDir {
                    d: &d[v],
                    dda0: meshes[v].derivative(&d[v].a0),
                    ddb0: meshes[v].derivative(&d[v].beta0),
                })
                .collect()
        })
        .collect();
    let mut ops = Vec::with_capacity(obs.len());
    for &(v, o) in obs {
        if v >= nv {
            return Err(Tg1dError::input(
                "observations vessel",
                format!("index {v} is no vessel"),
            ));
        }
        ops.push((v, ObsOperator::new(o, ns.vessel(v))?, o.nt() * o.nz()));
    }
    let sets: Vec<(usize, &[crate::clinical::Clinical])> = obs
        .iter()
        .map(|&(v, o)| (v, o.clinical.as_slice()))
        .collect();
    let mut clin = crate::clinical::ClinicalOp::new(ns, &sets)?;
    let mut dclin: Vec<Vec<f64>> = (0..nd)
        .map(|_| clin.as_ref().map_or(Vec::new(), |c| c.tangent_buffer()))
        .collect();
    let mut u = ns.initial();
    let mut du: Vec<AVec> = (0..nd).map(|_| AVec::zeros(ns.state_len())).collect();
    for (k, d) in ds.iter().enumerate() {
        for v in 0..nv {
            let (a, q) = ns.parts_mut(v, &mut du[k]);
            a.copy_from_slice(&d[v].initial_area);
            q.copy_from_slice(&d[v].initial_flux);
        }
    }
    ns.check_state(0, &u)?;
    let mut un = AVec::zeros(ns.state_len());
    let mut dun: Vec<AVec> = (0..nd).map(|_| AVec::zeros(ns.state_len())).collect();
    let mut ws: Vec<Workspace> = ns.vessels.iter().map(|s| Workspace::new(s.n)).collect();
    let mut dws: Vec<Vec<Workspace>> = (0..nd)
        .map(|_| ns.vessels.iter().map(|s| Workspace::new(s.n)).collect())
        .collect();
    let mut sc = TangentScratch::new(ns, nd);
    type Tans = (Vec<f64>, Vec<f64>, Vec<f64>);
    let mut tans: Vec<Vec<Tans>> = (0..nd)
        .map(|_| {
            ops.iter()
                .map(|(_, op, m)| {
                    (
                        vec![0.0; *m],
                        vec![0.0; *m],
                        vec![0.0; if op.has_pressure() { *m } else { 0 }],
                    )
                })
                .collect()
        })
        .collect();
    let observe = |k: usize,
                   u: &[f64],
                   du: &[AVec],
                   ops: &mut Vec<(usize, ObsOperator, usize)>,
                   tans: &mut [Vec<Tans>]| {
        for (i, (v, op, _)) in ops.iter_mut().enumerate() {
            let (a, q) = ns.parts(*v, u);
            op.accumulate(k, a, q);
            for (dir, t) in tans.iter_mut().enumerate() {
                let (da, dq) = ns.parts(*v, &du[dir]);
                let dd = &ds[dir][*v];
                let dpar = (dd.a0.as_slice(), dd.beta0.as_slice(), dd.beta1);
                let (dma, dmq, dmp) = &mut t[i];
                op.accumulate_into(k, a, da, dq, dpar, dma, dmq, dmp);
            }
        }
    };
    let observe_clin = |k: usize,
                        u: &[f64],
                        du: &[AVec],
                        clin: &mut Option<crate::clinical::ClinicalOp>,
                        dclin: &mut [Vec<f64>]| {
        if let Some(c) = clin {
            c.accumulate(ns, k, u);
            for (dir, dc) in dclin.iter_mut().enumerate() {
                let dpar = |v: usize| {
                    let dd = &ds[dir][v];
                    (dd.a0.as_slice(), dd.beta0.as_slice(), dd.beta1)
                };
                c.accumulate_tangent(ns, k, u, &du[dir], dpar, dc);
            }
        }
    };
    observe(0, &u, &du, &mut ops, &mut tans);
    observe_clin(0, &u, &du, &mut clin, &mut dclin);
    let mut ticker = crate::interrupt::Ticker::new(ns.n_nodes() * nd);
    for k in 0..ns.n_steps {
        ticker.tick()?;
        tangent_net_step(
            ns, &mut ws, &mut dws, &mut sc, &dirs, k, &u, &du, &mut un, &mut dun,
        )?;
        std::mem::swap(&mut u, &mut un);
        std::mem::swap(&mut du, &mut dun);
        observe(k + 1, &u, &du, &mut ops, &mut tans);
        observe_clin(k + 1, &u, &du, &mut clin, &mut dclin);
    }
    ns.check_state(ns.n_steps, &u)?;
    let (mut num, mut den) = (0.0, 0.0);
    for (_, op, _) in ops.iter_mut() {
        num += op.finish_sum();
        den += op.denom();
    }
    if let Some(c) = &mut clin {
        let (cn, cd) = c.finish()?;
        num += cn;
        den += cd;
    }
    let misfit = misfit_from_sums(num, den)?;
    let mut runs = Vec::with_capacity(nd);
    for (dir, t) in tans.into_iter().enumerate() {
        let mut out = TangentRun {
            misfit,
            dj: 0.0,
            d_area: Vec::new(),
            d_flux: Vec::new(),
            area: Vec::new(),
            flux: Vec::new(),
            d_pressure: Vec::new(),
            pressure: Vec::new(),
            clinical: Vec::new(),
            clinical_values: Vec::new(),
            d_clinical: Vec::new(),
            d_end: (0..nv)
                .map(|v| {
                    let (a, q) = ns.parts(v, &du[dir]);
                    (a.to_vec(), q.to_vec())
                })
                .collect(),
        };
        for ((_, op, _), (dma, dmq, dmp)) in ops.iter().zip(t) {
            out.dj += op.tangent_cost(&dma, &dmq, &dmp);
            let (ma, mq) = op.model_values();
            out.area.extend_from_slice(ma);
            out.flux.extend_from_slice(mq);
            out.d_area.extend(dma);
            out.d_flux.extend(dmq);
            out.d_pressure.extend(dmp);
            out.pressure.extend_from_slice(op.model_pressure());
        }
        if let Some(c) = &clin {
            out.dj += c.tangent_cost(&dclin[dir]);
            out.clinical = c.rows();
            out.clinical_values = c.model_values().to_vec();
            out.d_clinical = c.term_tangents(&dclin[dir]);
        }
        runs.push(out);
    }
    Ok(runs)
}
