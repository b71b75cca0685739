//! The tangent-linear model: the directional derivative of the whole run (and of J) along a
//! direction in the space of all model inputs.

use super::InputVector;
use crate::error::{Result, Tg1dError};
use crate::forward::{
    assemble_rhs, boundary_system, element, kernel_pass, solve2x2, windkessel_row_jac, BcData,
    BcKind, Element, Setup, Side, Workspace,
};
use crate::observe::{Misfit, ObsOperator, Observations};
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
    let (b, nb, h, sigma) = s.side_nodes(side);
    let sys = boundary_system(s, side, n, a, q)?;
    let x = solve2x2(&sys.theta, &sys.t);
    let (_, jac) = characteristics_jac(&s.node_input(b, a[b], q[b]), &s.sc);
    let dx = [
        da[b], dq[b], d.a0[b], d.beta0[b], dda0[b], ddb0[b], d.alpha, d.beta1, d.kr,
    ];
    let mut dch = [0.0; 3];
    for r in 0..3 {
        dch[r] = (0..NIN).map(|j| jac[r][j] * dx[j]).sum();
    }
    let (lam_c, dlam_c, dlam_o) = match side {
        Side::Inlet => (sys.ch.lambda2, dch[1], dch[0]),
        Side::Outlet => (sys.ch.lambda1, dch[0], dch[1]),
    };
    let lam_o = match side {
        Side::Inlet => sys.ch.lambda1,
        Side::Outlet => sys.ch.lambda2,
    };
    let ub = Vector2::new(a[b], q[b]);
    let unb = Vector2::new(a[nb], q[nb]);
    let dub = Vector2::new(da[b], dq[b]);
    let dunb = Vector2::new(da[nb], dq[nb]);
    let de = dub
        - (sigma * s.dt / h) * (dlam_c * (unb - ub) + lam_c * (dunb - dub))
        - Vector2::new(0.0, s.dt * dch[2]);
    let l_out = Vector2::new(-lam_o, 1.0);
    let dl_out = Vector2::new(-dlam_o, 0.0);
    let dt1 = dl_out.dot(&sys.e) + l_out.dot(&de);
    let bc = s.bc(side);
    let dsamples = match side {
        Side::Inlet => &d.inlet,
        Side::Outlet => &d.outlet,
    };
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
            let u0 = match side {
                Side::Inlet => s.u0_in,
                Side::Outlet => s.u0_out,
            };
            let du0 = Vector2::new(d.initial_area[b], d.initial_flux[b]);
            let l_in = Vector2::new(-lam_c, 1.0);
            let dl_in = Vector2::new(-dlam_c, 0.0);
            (
                dl_in,
                dl_in.dot(&Vector2::new(u0[0], u0[1])) + l_in.dot(&du0),
            )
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
    };
    let dtheta = Matrix2::new(drow[0], drow[1], dl_out[0], dl_out[1]);
    let rhs = Vector2::new(dt0, dt1) - dtheta * x;
    Ok((x, solve2x2(&sys.theta, &rhs)))
}

/// Tangent of step n: `(a, q) = U^n`, `(da, dq) = dU^n` -> `(an, qn)`, `(dan, dqn)`.
#[allow(clippy::too_many_arguments)]
fn tangent_step(
    s: &Setup,
    ws: &mut Workspace,
    dws: &mut Workspace,
    n: usize,
    a: &[f64],
    q: &[f64],
    da: &[f64],
    dq: &[f64],
    d: &InputVector,
    dda0: &[f64],
    ddb0: &[f64],
    an: &mut [f64],
    qn: &mut [f64],
    dan: &mut [f64],
    dqn: &mut [f64],
) -> Result<()> {
    let nn = s.n;
    let dt = s.dt;
    kernel_pass(s, ws, n, a, q)?;
    // kernel tangents
    for i in 0..nn {
        let (_, jac) = kernel_jac(&s.node_input(i, a[i], q[i]), &s.sc);
        let dx = [
            da[i], dq[i], d.a0[i], d.beta0[i], dda0[i], ddb0[i], d.alpha, d.beta1, d.kr,
        ];
        let t = |r: usize| -> f64 { (0..NIN).map(|j| jac[r][j] * dx[j]).sum() };
        dws.f2[i] = t(0);
        dws.b2[i] = t(1);
        dws.h21[i] = t(2);
        dws.h22[i] = t(3);
        dws.bu21[i] = t(4);
        dws.bu22[i] = t(5);
    }
    let (xl, dxl) = tangent_boundary(s, Side::Inlet, n, a, q, da, dq, d, dda0, ddb0)?;
    let (xr, dxr) = tangent_boundary(s, Side::Outlet, n, a, q, da, dq, d, dda0, ddb0)?;
    assemble_rhs(s, ws, a, q);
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
    ws.ra[1] -= h0 * xl[0];
    ws.rq[1] -= h0 * xl[1];
    ws.ra[nn - 2] -= hl * xr[0];
    ws.rq[nn - 2] -= hl * xr[1];
    dws.ra[1] -= h0 * dxl[0];
    dws.rq[1] -= h0 * dxl[1];
    dws.ra[nn - 2] -= hl * dxr[0];
    dws.rq[nn - 2] -= hl * dxr[1];
    s.mass.solve2(&mut ws.ra[1..nn - 1], &mut ws.rq[1..nn - 1]);
    s.mass
        .solve2(&mut dws.ra[1..nn - 1], &mut dws.rq[1..nn - 1]);
    an[1..nn - 1].copy_from_slice(&ws.ra[1..nn - 1]);
    qn[1..nn - 1].copy_from_slice(&ws.rq[1..nn - 1]);
    dan[1..nn - 1].copy_from_slice(&dws.ra[1..nn - 1]);
    dqn[1..nn - 1].copy_from_slice(&dws.rq[1..nn - 1]);
    an[0] = xl[0];
    qn[0] = xl[1];
    an[nn - 1] = xr[0];
    qn[nn - 1] = xr[1];
    dan[0] = dxl[0];
    dqn[0] = dxl[1];
    dan[nn - 1] = dxr[0];
    dqn[nn - 1] = dxr[1];
    Ok(())
}

/// Run the tangent-linear model along direction `d` (shaped like [`InputVector::zeros_for`]).
pub fn tangent(
    problem: &crate::model::Problem,
    obs: &Observations,
    d: &InputVector,
) -> Result<TangentRun> {
    let s = Setup::new(problem)?;
    let nn = s.n;
    check_shape("a0", &d.a0, nn)?;
    check_shape("beta0", &d.beta0, nn)?;
    check_shape("initial_area", &d.initial_area, nn)?;
    check_shape("initial_flux", &d.initial_flux, nn)?;
    check_shape("inlet", &d.inlet, s.inlet.samples().len())?;
    check_shape("outlet", &d.outlet, s.outlet.samples().len())?;
    let n_wk = if matches!(problem.outlet, crate::model::Condition::Windkessel(_)) {
        3
    } else {
        0
    };
    if !(d.windkessel.is_empty() && n_wk == 0) {
        check_shape("windkessel", &d.windkessel, n_wk)?;
    }
    for (name, v) in [("beta1", d.beta1), ("alpha", d.alpha), ("kr", d.kr)] {
        check_shape(name, &[v], 1)?;
    }
    let mut op = ObsOperator::new(obs, &s)?;
    let dda0 = problem.vessel.mesh.derivative(&d.a0);
    let ddb0 = problem.vessel.mesh.derivative(&d.beta0);
    let (mut a, mut q) = (s.a_init.clone(), s.q_init.clone());
    let (mut da, mut dq) = (d.initial_area.clone(), d.initial_flux.clone());
    s.check_state(0, &a, &q)?;
    let (mut an, mut qn, mut dan, mut dqn) =
        (vec![0.0; nn], vec![0.0; nn], vec![0.0; nn], vec![0.0; nn]);
    let mut ws = Workspace::new(nn);
    let mut dws = Workspace::new(nn);
    let (mut dma, mut dmq) = (
        vec![0.0; obs.nt() * obs.nz()],
        vec![0.0; obs.nt() * obs.nz()],
    );
    let mut dmp = vec![
        0.0;
        if op.has_pressure() {
            obs.nt() * obs.nz()
        } else {
            0
        }
    ];
    let dpar = (d.a0.as_slice(), d.beta0.as_slice(), d.beta1);
    op.accumulate(0, &a, &q);
    op.accumulate_into(0, &a, &da, &dq, dpar, &mut dma, &mut dmq, &mut dmp);
    for k in 0..s.n_steps {
        tangent_step(
            &s, &mut ws, &mut dws, k, &a, &q, &da, &dq, d, &dda0, &ddb0, &mut an, &mut qn,
            &mut dan, &mut dqn,
        )?;
        std::mem::swap(&mut a, &mut an);
        std::mem::swap(&mut q, &mut qn);
        std::mem::swap(&mut da, &mut dan);
        std::mem::swap(&mut dq, &mut dqn);
        op.accumulate(k + 1, &a, &q);
        op.accumulate_into(k + 1, &a, &da, &dq, dpar, &mut dma, &mut dmq, &mut dmp);
    }
    s.check_state(s.n_steps, &a, &q)?;
    let misfit = op.finish()?;
    let dj = op.tangent_cost(&dma, &dmq, &dmp);
    let (ma, mq) = op.model_values();
    Ok(TangentRun {
        misfit,
        dj,
        d_area: dma,
        d_flux: dmq,
        area: ma.to_vec(),
        flux: mq.to_vec(),
        d_pressure: dmp,
    })
}
