//! The boundary treatment of one vessel end (docs/model.md §4): the compatibility condition
//! extrapolated from `U^n`, the 2x2 system of the physical condition with it, and the
//! Windkessel's implicit row.

use super::{BcKind, Setup, Side};
use crate::error::{Result, Tg1dError};
use crate::simd::{F64x4, Real};
use crate::wall_law::{self, characteristics};
use nalgebra::{Matrix2, Vector2};

/// The 2x2 boundary system `Theta U_b^{n+1} = T` of one end (docs/model.md §4, paper eq. 19).
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoundarySystem {
    pub theta: Matrix2<f64>,
    pub t: Vector2<f64>,
    /// the datum of the physical condition (data value, or area from pressure)
    pub datum: f64,
    /// interpolation weights of the datum (`BcData::weights` of step n; unused without data)
    pub wts: (usize, f64),
}

/// The compatibility condition of one end (docs/model.md §4): the outgoing
/// pseudo-characteristic extrapolated from `U^n`, `l_out . U^{n+1} = l_out . e`, with
/// `l_out = (-lam_o, 1)` the left eigenvector of the outgoing speed `lam_c`.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Compat {
    /// the outgoing speed (`lambda2` at z = 0, `lambda1` at z = L)
    pub lam_c: f64,
    /// the other speed (`l_out = (-lam_o, 1)`)
    pub lam_o: f64,
    /// the extrapolated state
    pub e: Vector2<f64>,
}

/// [`Compat`] of `side` from the state `(a, q)` at step n.
#[inline]
pub(crate) fn compat(s: &Setup, side: Side, a: &[f64], q: &[f64]) -> Compat {
    let (b, nb, h, sigma) = s.side_nodes(side);
    let x = s.node_input(b, a[b], q[b]);
    let ch = characteristics(&x, &s.sc);
    let (lam_c, lam_o) = match side {
        Side::Inlet => (ch.lambda2, ch.lambda1),
        Side::Outlet => (ch.lambda1, ch.lambda2),
    };
    let ub = Vector2::new(a[b], q[b]);
    let unb = Vector2::new(a[nb], q[nb]);
    let e = ub - (sigma * lam_c * s.dt / h) * (unb - ub) - Vector2::new(0.0, s.dt * ch.s2);
    Compat { lam_c, lam_o, e }
}

/// One end of [`compat4`]: its vessel, its side, and the vessel's state `(a, q)` at step n.
pub(crate) type EndRef<'a> = (&'a Setup, Side, &'a [f64], &'a [f64]);

/// [`compat`] of four ends at once, lane by lane the same operations in the same order (so the
/// same bits as four calls): the two divisions and two square roots of each end, which are a
/// latency-bound chain one end at a time, run as vector instructions of four lanes.
#[inline]
pub(crate) fn compat4(ends: &[EndRef<'_>; 4]) -> [Compat; 4] {
    let mut g = [[0.0f64; 4]; 16];
    let mut half = true;
    for (l, &(s, side, a, q)) in ends.iter().enumerate() {
        let (b, nb, h, sigma) = s.side_nodes(side);
        let vals = [
            a[b], q[b], s.a0[b], s.b0[b], s.da0[b], s.db0[b], a[nb], q[nb], sigma, h, s.sc.alpha,
            s.sc.beta1, s.sc.kr, s.sc.rho, s.dt, 0.0,
        ];
        for (k, v) in vals.into_iter().enumerate() {
            g[k][l] = v;
        }
        half &= s.sc.beta1 == 0.5;
    }
    let x = |k: usize| F64x4(g[k]);
    let (a, q, a0, b0, da0, db0, anb, qnb) = (x(0), x(1), x(2), x(3), x(4), x(5), x(6), x(7));
    let (sigma, h, alpha, beta1, kr, rho, dt) = (x(8), x(9), x(10), x(11), x(12), x(13), x(14));
    let one = F64x4::splat(1.0);
    // char_parts
    let ia = one / a;
    let u = q * ia;
    let r = a / a0;
    let p = if half {
        r.sqrt()
    } else {
        F64x4(std::array::from_fn(|l| {
            wall_law::pow_b1(r.0[l], beta1.0[l])
        }))
    };
    let irho = one / rho;
    let c2 = b0 * beta1 * p * irho;
    let sq = (c2 + alpha * (alpha - one) * u * u).sqrt();
    let gg = c2 * r;
    // characteristics
    let lambda1 = alpha * u + sq;
    let lambda2 = alpha * u - sq;
    let s2 = kr * u - gg * da0 + a * (p - one) * irho * db0;
    let inlet = |l: usize| matches!(ends[l].1, Side::Inlet);
    let lam_c = F64x4(std::array::from_fn(|l| {
        if inlet(l) {
            lambda2.0[l]
        } else {
            lambda1.0[l]
        }
    }));
    let lam_o = F64x4(std::array::from_fn(|l| {
        if inlet(l) {
            lambda1.0[l]
        } else {
            lambda2.0[l]
        }
    }));
    let k = sigma * lam_c * dt / h;
    let e0 = a - k * (anb - a) - F64x4::splat(0.0);
    let e1 = q - k * (qnb - q) - dt * s2;
    std::array::from_fn(|l| Compat {
        lam_c: lam_c.0[l],
        lam_o: lam_o.0[l],
        e: Vector2::new(e0.0[l], e1.0[l]),
    })
}

/// Build the boundary system of `side` for step n from the state `(a, q)` at step n (an end
/// with a condition; junction ends are solved by [`junction`]).
pub(crate) fn boundary_system(
    s: &Setup,
    side: Side,
    n: usize,
    a: &[f64],
    q: &[f64],
) -> Result<BoundarySystem> {
    boundary_system_with(s, side, n, a, q, compat(s, side, a, q))
}

/// [`boundary_system`] from the end's compatibility condition `c` (`compat(s, side, a, q)`,
/// computed beforehand: the network step computes every end's at once).
#[inline]
pub(crate) fn boundary_system_with(
    s: &Setup,
    side: Side,
    n: usize,
    a: &[f64],
    q: &[f64],
    c: Compat,
) -> Result<BoundarySystem> {
    let (b, _, _, _) = s.side_nodes(side);
    let Compat {
        lam_c, lam_o, e, ..
    } = c;
    let l_out = Vector2::new(-lam_o, 1.0);
    let bc = s.bc(side);
    let wts = bc.weights(n);
    let (row, rhs, datum) = match bc.kind {
        BcKind::Flux => {
            let d = bc.value_at(wts);
            (Vector2::new(0.0, 1.0), d, d)
        }
        BcKind::Area => {
            let d = bc.value_at(wts);
            (Vector2::new(1.0, 0.0), d, d)
        }
        BcKind::Pressure => {
            let p = bc.value_at(wts);
            let ab = wall_law::area_from_pressure(p, s.pext, s.a0[b], s.b0[b], s.sc.beta1)
                .map_err(|base| Tg1dError::WallLaw {
                    place: side.name(),
                    step: n + 1,
                    pressure: p,
                    beta0: s.b0[b],
                    base,
                })?;
            (Vector2::new(1.0, 0.0), ab, ab)
        }
        BcKind::NonReflecting => {
            let u0 = match side {
                Side::Inlet => s.u0_in,
                Side::Outlet => s.u0_out,
            };
            let l_in = Vector2::new(-lam_c, 1.0);
            (l_in, l_in.dot(&Vector2::new(u0[0], u0[1])), 0.0)
        }
        BcKind::Windkessel => {
            let wr = windkessel_row(s, b, a[b], q[b], &bc.wk);
            (Vector2::new(wr.row_a, wr.row_q), wr.rhs, 0.0)
        }
        BcKind::Reflection => {
            // l_in . (U - U0) = -Rt l_out . (U - U0)
            let u0 = match side {
                Side::Inlet => s.u0_in,
                Side::Outlet => s.u0_out,
            };
            let row = Vector2::new(-lam_c, 1.0) + bc.rt * l_out;
            (row, row.dot(&Vector2::new(u0[0], u0[1])), 0.0)
        }
        BcKind::Junction => unreachable!("boundary_system of a junction end"),
    };
    let theta = Matrix2::new(row[0], row[1], l_out[0], l_out[1]);
    let t = Vector2::new(rhs, l_out.dot(&e));
    Ok(BoundarySystem {
        theta,
        t,
        datum,
        wts,
    })
}

/// The Windkessel row `row_a A^{n+1} + row_q Q^{n+1} = rhs` at the outlet node b (docs/model.md §8,
/// backward Euler, wall law linearized about `A^n`), with `s = psi'(A^n)`, `P^n = Pext + psi(A^n)`:
/// `row_a = -(1/R2 + C/dt) s`, `row_q = 1 + R1/R2 + C R1/dt`,
/// `rhs = (P^n - Pout)/R2 - (1/R2 + C/dt) s A^n + (C R1/dt) Q^n`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct WindkesselRow {
    pub row_a: f64,
    pub row_q: f64,
    pub rhs: f64,
    /// psi'(A^n)
    pub s: f64,
    /// P^n
    pub p: f64,
    /// r^beta1 at A^n
    pub pw: f64,
}

#[inline]
pub(crate) fn windkessel_row(s: &Setup, b: usize, a: f64, q: f64, wk: &[f64; 4]) -> WindkesselRow {
    let [r1, c, r2, p_out] = *wk;
    let b1 = s.sc.beta1;
    let pw = wall_law::pow_b1(a / s.a0[b], b1);
    let sl = s.b0[b] * b1 * pw / a;
    let p = s.pext + s.b0[b] * (pw - 1.0);
    let g1 = 1.0 / r2 + c / s.dt;
    WindkesselRow {
        row_a: -g1 * sl,
        row_q: 1.0 + r1 / r2 + c * r1 / s.dt,
        rhs: (p - p_out) / r2 - g1 * sl * a + (c * r1 / s.dt) * q,
        s: sl,
        p,
        pw,
    }
}

/// Jacobian of [`windkessel_row`]: rows `(row_a, row_q, rhs)`, columns
/// `(A^n, Q^n, A0_b, beta0_b, beta1, R1, C, R2)`.
pub(crate) fn windkessel_row_jac(
    s: &Setup,
    b: usize,
    a: f64,
    q: f64,
    wk: &[f64; 4],
) -> (WindkesselRow, [[f64; 8]; 3]) {
    let w = windkessel_row(s, b, a, q, wk);
    let [r1, c, r2, p_out] = *wk;
    let (a0, b0, b1, dt) = (s.a0[b], s.b0[b], s.sc.beta1, s.dt);
    let (sl, pw, p) = (w.s, w.pw, w.p);
    let lr = (a / a0).ln();
    let g1 = 1.0 / r2 + c / dt;
    // derivatives of s and P with respect to (A, A0, beta0, beta1)
    let ds = [
        sl * (b1 - 1.0) / a,
        -b1 * sl / a0,
        sl / b0,
        sl * (1.0 / b1 + lr),
    ];
    let dp = [sl, -b0 * b1 * pw / a0, pw - 1.0, b0 * pw * lr];
    let mut j = [[0.0; 8]; 3];
    // row_a = -g1 s
    j[0][0] = -g1 * ds[0];
    j[0][2] = -g1 * ds[1];
    j[0][3] = -g1 * ds[2];
    j[0][4] = -g1 * ds[3];
    j[0][6] = -sl / dt;
    j[0][7] = sl / (r2 * r2);
    // row_q = 1 + R1/R2 + C R1/dt
    j[1][5] = 1.0 / r2 + c / dt;
    j[1][6] = r1 / dt;
    j[1][7] = -r1 / (r2 * r2);
    // rhs = (P - Pout)/R2 - g1 s A + (C R1/dt) Q
    j[2][0] = dp[0] / r2 - g1 * (sl + a * ds[0]);
    j[2][1] = c * r1 / dt;
    j[2][2] = dp[1] / r2 - g1 * a * ds[1];
    j[2][3] = dp[2] / r2 - g1 * a * ds[2];
    j[2][4] = dp[3] / r2 - g1 * a * ds[3];
    j[2][5] = c * q / dt;
    j[2][6] = -sl * a / dt + r1 * q / dt;
    j[2][7] = -(p - p_out) / (r2 * r2) + sl * a / (r2 * r2);
    (w, j)
}

/// Solve a 2x2 system by Cramer's rule (the determinant is `lambda1 - lambda2` or a single
/// eigenvalue for the conditions of docs/model.md §4: never 0 for subcritical flow).
#[inline]
pub(crate) fn solve2x2(m: &Matrix2<f64>, r: &Vector2<f64>) -> Vector2<f64> {
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    Vector2::new(
        (r[0] * m[(1, 1)] - m[(0, 1)] * r[1]) / det,
        (m[(0, 0)] * r[1] - m[(1, 0)] * r[0]) / det,
    )
}

/// `m^{-T} r`.
#[inline]
pub(crate) fn solve2x2_transpose(m: &Matrix2<f64>, r: &Vector2<f64>) -> Vector2<f64> {
    solve2x2(&m.transpose(), r)
}
