//! The junction equations of a network (docs/model.md §9), as pure functions of the ends'
//! data: the Newton solve of the forward step, the multipliers of its adjoint and its
//! tangent (both through the converged root, by the implicit function theorem).
//!
//! For the ends `m = 1..k` of a junction, with `s_m = +1` for a vessel that ends there (its
//! z = L) and `-1` for one that starts there, the unknowns are the end states
//! `x_m = (A_m, Q_m)` at `t^{n+1}` and the equations
//!
//! - compatibility `Q_m = w_m + mu_m A_m` (the end's outgoing characteristic from `U^n`),
//! - mass `sum_m s_m Q_m = 0`,
//! - pressure `Pi_m(A_m, Q_m) = Pi_1(A_1, Q_1)`, `Pi = Pext + psi(A) [+ rho/2 (Q/A)^2]`.
//!
//! With `D_m = dPi_m/dA_m` along the compatibility line (`pa + mu pq`), every Newton step,
//! tangent and adjoint is an O(k) closed form around a common pressure (see each function).
//! For subcritical flow `s_m mu_m < 0` and `D_m > 0`, so the denominators never vanish.

use crate::wall_law;

/// Tolerance on `max_m |dA_m| / A0_m` of the Newton iteration.
pub const NEWTON_TOL: f64 = 1e-14;
/// The root is also accepted when the next correction, predicted from the quadratic
/// convergence observed (`r_{k+1} ~ (r_k / r_{k-1}^2) r_k^2`), is below this fraction of
/// [`NEWTON_TOL`]: the iteration that would only confirm a converged root is skipped.
pub const NEWTON_PREDICTED_FRACTION: f64 = 1e-2;
/// Newton iterations allowed.
pub const NEWTON_MAX_ITER: usize = 50;

/// One end's data for the junction equations of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct EndEq {
    /// `s_m`: +1 if the vessel ends at the junction, -1 if it starts there
    pub sign: f64,
    /// compatibility slope (the end's `lam_o`)
    pub mu: f64,
    /// compatibility intercept: `Q = w + mu A`
    pub w: f64,
    /// wall law at the end node
    pub a0: f64,
    pub b0: f64,
    pub b1: f64,
    /// external pressure of the end's vessel, relative to a reference common to the junction's
    /// ends (the first end's): the pressures compared then carry no round-off of a large
    /// common Pext (only differences of pressure enter the equations)
    pub pext: f64,
}

/// `Pi` of one end at `(A, Q)` and its partial derivatives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct EndPi {
    /// `Pext + psi(A) [+ rho/2 (Q/A)^2]`
    pub pi: f64,
    /// `dPi/dA` at fixed Q
    pub pa: f64,
    /// `dPi/dQ` at fixed A (0 for static pressure)
    pub pq: f64,
    /// `dPi/dA` along `Q = w + mu A`: `pa + mu pq`
    pub d: f64,
    /// `(A/A0)^beta1`
    pub pw: f64,
}

/// [`EndPi`] of end `e` at `(a, q)`; `total` adds the dynamic pressure.
#[inline]
pub(crate) fn end_pi(e: &EndEq, a: f64, q: f64, rho: f64, total: bool) -> EndPi {
    // one reciprocal for the three divisions by A (they were a chain of dependent divisions)
    let ia = 1.0 / a;
    let pw = wall_law::pow_b1(a / e.a0, e.b1);
    let psi = e.b0 * (pw - 1.0);
    let dpsi = e.b0 * e.b1 * pw * ia;
    let (pi, pa, pq) = if total {
        let u = q * ia;
        (
            e.pext + psi + 0.5 * rho * u * u,
            dpsi - rho * u * u * ia,
            rho * u * ia,
        )
    } else {
        (e.pext + psi, dpsi, 0.0)
    };
    EndPi {
        pi,
        pa,
        pq,
        d: pa + e.mu * pq,
        pw,
    }
}

/// `dPi/d(A0, beta0, beta1)` of an end at area `a` (the wall law's parameters).
#[inline]
pub(crate) fn pi_param_grad(e: &EndEq, a: f64, pw: f64) -> [f64; 3] {
    [
        -e.b0 * e.b1 * pw / e.a0,
        pw - 1.0,
        e.b0 * pw * (a / e.a0).ln(),
    ]
}

/// Why a junction solve failed: iterations made, the last residual, what went wrong.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct NewtonFailure {
    pub iterations: usize,
    pub residual: f64,
    pub reason: &'static str,
}

/// Solve the junction equations by Newton's method from the areas in `a` (on entry `A^n` of
/// each end; on return the root), writing the fluxes to `q`. `pi`, `dpi` are scratch of the
/// ends' count. Returns the iterations made.
///
/// Each iteration linearizes `Pi_m(A_m) ~ Pi_m + D_m dA_m` along the compatibility lines and
/// asks all of them to equal a common `P*` with mass conserved:
/// `P* - Pi_1 = [sum_m c_m (Pi_m - Pi_1) - sum_m s_m Q_m] / sum_m c_m`, `c_m = s_m mu_m / D_m`,
/// `dA_m = (P* - Pi_m) / D_m` (Newton on the system, O(k)); the step is halved until every
/// area stays positive.
pub(crate) fn newton(
    eqs: &[EndEq],
    rho: f64,
    total: bool,
    a: &mut [f64],
    q: &mut [f64],
    pi: &mut [f64],
    dpi: &mut [f64],
) -> Result<usize, NewtonFailure> {
    let k = eqs.len();
    let mut residual = f64::INFINITY;
    let mut previous = f64::INFINITY;
    for it in 1..=NEWTON_MAX_ITER {
        let (mut num, mut den) = (0.0, 0.0);
        for m in 0..k {
            let e = &eqs[m];
            q[m] = e.w + e.mu * a[m];
            let p = end_pi(e, a[m], q[m], rho, total);
            if !(p.d > 0.0) || !p.pi.is_finite() {
                return Err(NewtonFailure {
                    iterations: it,
                    residual,
                    reason: "the pressure stops growing with the area (supercritical or non-finite state at an end)",
                });
            }
            pi[m] = p.pi;
            // (kept as 1/D: one division per end and iteration)
            dpi[m] = 1.0 / p.d;
        }
        for m in 0..k {
            let e = &eqs[m];
            let c = e.sign * e.mu * dpi[m];
            num += c * (pi[m] - pi[0]) - e.sign * q[m];
            den += c;
        }
        let p_star = num / den;
        // the Newton update, halved until every area stays positive
        let mut t = 1.0;
        let mut halvings = 0;
        loop {
            let ok = (0..k).all(|m| a[m] + t * (p_star - (pi[m] - pi[0])) * dpi[m] > 0.0);
            if ok {
                break;
            }
            t *= 0.5;
            halvings += 1;
            if halvings > 60 {
                return Err(NewtonFailure {
                    iterations: it,
                    residual,
                    reason: "no step along the Newton direction keeps every area positive",
                });
            }
        }
        residual = 0.0;
        for m in 0..k {
            let da = t * (p_star - (pi[m] - pi[0])) * dpi[m];
            a[m] += da;
            residual = f64::max(residual, (da / eqs[m].a0).abs());
        }
        if !residual.is_finite() {
            return Err(NewtonFailure {
                iterations: it,
                residual,
                reason: "the iteration produced a non-finite area",
            });
        }
        // converged, or the next correction predicted from the rate observed is negligible
        // (after two full steps, the residual falling; for a linear rate c the prediction is
        // c r_k, also the right one)
        let predicted = residual * residual * (residual / (previous * previous));
        if residual <= NEWTON_TOL
            || (it >= 2
                && halvings == 0
                && previous.is_finite()
                && residual < previous
                && predicted <= NEWTON_PREDICTED_FRACTION * NEWTON_TOL)
        {
            for m in 0..k {
                q[m] = eqs[m].w + eqs[m].mu * a[m];
            }
            return Ok(it);
        }
        // (a halved step says nothing about the rate)
        previous = if halvings == 0 {
            residual
        } else {
            f64::INFINITY
        };
    }
    Err(NewtonFailure {
        iterations: NEWTON_MAX_ITER,
        residual,
        reason: "no convergence within the iterations allowed",
    })
}

/// The adjoint of the junction equations at the root `(a, q)`: given the adjoint
/// `(abar, qbar)` of the root, the multipliers `lc[m]` of the ends' compatibility rows and
/// `lp[m]` of their pressures `Pi_m` (a parameter `p` of end m then gets `-lp[m] dPi_m/dp`).
///
/// From `G_x^T lambda = xbar` (unknowns `A_m`, `Q_m`; multipliers `lc_m`, the mass row's `lM`,
/// and `lp_m` with `sum_m lp_m = 0` for the pressure differences):
/// `-mu_m lc_m + pa_m lp_m = abar_m`, `lc_m + s_m lM + pq_m lp_m = qbar_m`, so
/// `lp_m = (abar_m + mu_m qbar_m - mu_m s_m lM) / D_m`,
/// `lM = sum_m (abar_m + mu_m qbar_m)/D_m / sum_m s_m mu_m / D_m`, `lc_m = qbar_m - s_m lM - pq_m lp_m`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn adjoint(
    eqs: &[EndEq],
    rho: f64,
    total: bool,
    a: &[f64],
    q: &[f64],
    abar: &[f64],
    qbar: &[f64],
    lc: &mut [f64],
    lp: &mut [f64],
) {
    let k = eqs.len();
    let (mut num, mut den) = (0.0, 0.0);
    for m in 0..k {
        let e = &eqs[m];
        let p = end_pi(e, a[m], q[m], rho, total);
        num += (abar[m] + e.mu * qbar[m]) / p.d;
        den += e.sign * e.mu / p.d;
        // keep D_m and pq_m in the outputs until lM is known
        lp[m] = p.d;
        lc[m] = p.pq;
    }
    let lm = num / den;
    for m in 0..k {
        let e = &eqs[m];
        let (d, pq) = (lp[m], lc[m]);
        let l = (abar[m] + e.mu * qbar[m] - e.mu * e.sign * lm) / d;
        lp[m] = l;
        lc[m] = qbar[m] - e.sign * lm - pq * l;
    }
}

/// The tangent of the root `(a, q)`: `rc[m]` the tangent of end m's compatibility row
/// (`-mu dA + dQ = rc`: the row's right-hand side tangent minus its coefficients' tangent
/// times the root), `dp[m]` the tangent of `Pi_m` through its parameters. Writes `(da, dq)`.
///
/// With a common pressure tangent `dP`: `dA_m = (dP - pq_m rc_m - dp_m) / D_m`,
/// `dQ_m = rc_m + mu_m dA_m`, and mass gives
/// `dP = [sum_m c_m (pq_m rc_m + dp_m) - sum_m s_m rc_m] / sum_m c_m`, `c_m = s_m mu_m / D_m`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn tangent(
    eqs: &[EndEq],
    rho: f64,
    total: bool,
    a: &[f64],
    q: &[f64],
    rc: &[f64],
    dp: &[f64],
    da: &mut [f64],
    dq: &mut [f64],
) {
    let k = eqs.len();
    let (mut num, mut den) = (0.0, 0.0);
    for m in 0..k {
        let e = &eqs[m];
        let p = end_pi(e, a[m], q[m], rho, total);
        let c = e.sign * e.mu / p.d;
        num += c * (p.pq * rc[m] + dp[m]) - e.sign * rc[m];
        den += c;
        da[m] = p.d;
        dq[m] = p.pq;
    }
    let dpc = num / den;
    for m in 0..k {
        let (d, pq) = (da[m], dq[m]);
        da[m] = (dpc - pq * rc[m] - dp[m]) / d;
        dq[m] = rc[m] + eqs[m].mu * da[m];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bifurcation-like junction: one parent (s = +1, mu < 0), two children (s = -1, mu > 0),
    /// a merge variant, and k = 4.
    fn cases() -> Vec<Vec<EndEq>> {
        let e = |sign: f64, mu: f64, w: f64, a0: f64, b0: f64, b1: f64, pext: f64| EndEq {
            sign,
            mu,
            w,
            a0,
            b0,
            b1,
            pext,
        };
        vec![
            vec![
                e(1.0, -520.0, 1400.0, 2.3, 8e5, 0.5, 9.4e4),
                e(-1.0, 610.0, -620.0, 1.13, 1.12e6, 0.5, 9.4e4),
                e(-1.0, 590.0, -580.0, 1.1, 1.1e6, 0.5, 9.4e4),
            ],
            vec![
                e(1.0, -300.0, 500.0, 1.0, 4e5, 0.6, 0.0),
                e(1.0, -350.0, 420.0, 0.8, 5e5, 0.55, 10.0),
                e(-1.0, 330.0, -300.0, 1.5, 4.5e5, 0.5, -20.0),
            ],
            vec![
                e(1.0, -400.0, 900.0, 1.4, 6e5, 0.5, 0.0),
                e(-1.0, 410.0, -380.0, 0.6, 7e5, 0.5, 0.0),
                e(-1.0, 420.0, -300.0, 0.5, 6.5e5, 0.5, 0.0),
                e(-1.0, 450.0, -250.0, 0.3, 9e5, 0.5, 0.0),
            ],
            vec![
                e(1.0, -500.0, 700.0, 1.2, 6e5, 0.5, 0.0),
                e(-1.0, 480.0, -650.0, 1.0, 7e5, 0.5, 0.0),
            ],
        ]
    }

    fn solve(eqs: &[EndEq], total: bool) -> (Vec<f64>, Vec<f64>) {
        let k = eqs.len();
        let mut a: Vec<f64> = eqs.iter().map(|e| e.a0).collect();
        let mut q = vec![0.0; k];
        let (mut p, mut d) = (vec![0.0; k], vec![0.0; k]);
        newton(eqs, 1.06, total, &mut a, &mut q, &mut p, &mut d).unwrap();
        (a, q)
    }

    /// The stop on the predicted correction leaves a root that more iterations do not move:
    /// restarted from it, Newton's first update is round-off (<= 1e-15 of A0), and from the
    /// usual start (within 1e-5 of the root, as `A^n` is on the benchmarks) it takes two
    /// iterations where the plain test on the update takes three.
    #[test]
    fn the_predicted_stop_leaves_a_converged_root() {
        for total in [true, false] {
            for eqs in cases() {
                let (root, _) = solve(&eqs, total);
                let k = eqs.len();
                let (mut p, mut d, mut q) = (vec![0.0; k], vec![0.0; k], vec![0.0; k]);
                // near the root, as A^n is
                let mut a: Vec<f64> = root
                    .iter()
                    .enumerate()
                    .map(|(m, r)| r * (1.0 + 1e-5 * (m as f64 - 0.7)))
                    .collect();
                let it = newton(&eqs, 1.06, total, &mut a, &mut q, &mut p, &mut d).unwrap();
                assert!(it <= 2, "{it} iterations from 1e-5 away");
                let mut b = a.clone();
                newton(&eqs, 1.06, total, &mut b, &mut q, &mut p, &mut d).unwrap();
                for m in 0..k {
                    assert!(
                        (b[m] - a[m]).abs() <= 1e-15 * eqs[m].a0,
                        "{} vs {}",
                        b[m],
                        a[m]
                    );
                }
            }
        }
    }

    #[test]
    fn newton_root_satisfies_every_equation() {
        for total in [true, false] {
            for eqs in cases() {
                let (a, q) = solve(&eqs, total);
                let mass: f64 = eqs.iter().zip(&q).map(|(e, q)| e.sign * q).sum();
                let qmax = q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                assert!(mass.abs() <= 1e-12 * qmax, "mass {mass}");
                let p: Vec<f64> = (0..eqs.len())
                    .map(|m| end_pi(&eqs[m], a[m], q[m], 1.06, total).pi)
                    .collect();
                for m in 1..eqs.len() {
                    assert!((p[m] - p[0]).abs() <= 1e-9 * p[0].abs().max(1e3), "{p:?}");
                }
                for m in 0..eqs.len() {
                    assert_eq!(q[m], eqs[m].w + eqs[m].mu * a[m]);
                }
            }
        }
    }

    #[test]
    fn newton_root_does_not_depend_on_the_order_of_the_ends() {
        for total in [true, false] {
            for eqs in cases() {
                let (a, q) = solve(&eqs, total);
                let mut rev = eqs.clone();
                rev.reverse();
                let (ar, qr) = solve(&rev, total);
                let k = eqs.len();
                for m in 0..k {
                    assert!((a[m] - ar[k - 1 - m]).abs() <= 4.0 * f64::EPSILON * a[m]);
                    assert!((q[m] - qr[k - 1 - m]).abs() <= 1e-12 * q[m].abs().max(1.0));
                }
            }
        }
    }

    /// A root as a function of every end datum (w, mu, a0, b0, b1), for differences.
    fn root_of(eqs: &[EndEq], total: bool) -> Vec<f64> {
        let (a, q) = solve(eqs, total);
        a.into_iter().chain(q).collect()
    }

    /// The tangent of the root (rc from dw and dmu, dp from the wall-law parameters) against
    /// central differences of the Newton root, and the adjoint against the tangent (dot product).
    #[test]
    fn tangent_matches_differences_and_adjoint_matches_tangent() {
        for total in [true, false] {
            for eqs in cases() {
                let k = eqs.len();
                let (a, q) = solve(&eqs, total);
                // directions in (w, mu, a0, b0, b1) of every end
                let dir: Vec<[f64; 5]> = (0..k)
                    .map(|m| {
                        let f = (m as f64 + 1.0) * 0.37;
                        [
                            30.0 * f.sin(),
                            7.0 * f.cos(),
                            0.01 * (2.0 * f).sin(),
                            2e3 * (3.0 * f).cos(),
                            0.01 * f,
                        ]
                    })
                    .collect();
                let mut rc = vec![0.0; k];
                let mut dp = vec![0.0; k];
                for m in 0..k {
                    // Q - mu A - w = 0: rc = dw + dmu A
                    rc[m] = dir[m][0] + dir[m][1] * a[m];
                    let p = end_pi(&eqs[m], a[m], q[m], 1.06, total);
                    let g = pi_param_grad(&eqs[m], a[m], p.pw);
                    dp[m] = g[0] * dir[m][2] + g[1] * dir[m][3] + g[2] * dir[m][4];
                }
                let (mut da, mut dq) = (vec![0.0; k], vec![0.0; k]);
                tangent(&eqs, 1.06, total, &a, &q, &rc, &dp, &mut da, &mut dq);
                let shifted = |h: f64| {
                    let e: Vec<EndEq> = eqs
                        .iter()
                        .zip(&dir)
                        .map(|(e, d)| EndEq {
                            w: e.w + h * d[0],
                            mu: e.mu + h * d[1],
                            a0: e.a0 + h * d[2],
                            b0: e.b0 + h * d[3],
                            b1: e.b1 + h * d[4],
                            ..*e
                        })
                        .collect();
                    root_of(&e, total)
                };
                let h = 1e-5;
                let (xp, xm) = (shifted(h), shifted(-h));
                let tan: Vec<f64> = da.iter().chain(&dq).copied().collect();
                for j in 0..2 * k {
                    let fd = (xp[j] - xm[j]) / (2.0 * h);
                    let scale = fd.abs().max(tan[j].abs()).max(1e-8);
                    assert!(
                        (fd - tan[j]).abs() <= 1e-6 * scale,
                        "total {total} k {k} entry {j}: tangent {} vs differences {fd}",
                        tan[j]
                    );
                }
                // adjoint: <xbar, dx> = sum_m lc_m rc_m - lp_m dp_m... with the sign convention
                // of `adjoint`: a parameter p of the compatibility row gets lc (dRow/dp), of
                // Pi_m gets -lp_m dPi_m/dp
                let abar: Vec<f64> = (0..k).map(|m| 0.3 + 0.1 * m as f64).collect();
                let qbar: Vec<f64> = (0..k).map(|m| -0.2 + 0.07 * m as f64).collect();
                let (mut lc, mut lp) = (vec![0.0; k], vec![0.0; k]);
                adjoint(&eqs, 1.06, total, &a, &q, &abar, &qbar, &mut lc, &mut lp);
                let lhs: f64 = (0..k).map(|m| abar[m] * da[m] + qbar[m] * dq[m]).sum();
                let rhs: f64 = (0..k).map(|m| lc[m] * rc[m] - lp[m] * dp[m]).sum();
                assert!(
                    (lhs - rhs).abs() <= 1e-12 * lhs.abs().max(rhs.abs()),
                    "dot product {lhs} vs {rhs}"
                );
            }
        }
    }

    #[test]
    fn a_failing_solve_says_why() {
        let mut eqs = cases()[0].clone();
        // a child whose compatibility line slopes the wrong way: D < 0 is impossible to keep
        eqs[1].b0 = -1e6;
        let k = eqs.len();
        let mut a: Vec<f64> = eqs.iter().map(|e| e.a0).collect();
        let mut q = vec![0.0; k];
        let (mut p, mut d) = (vec![0.0; k], vec![0.0; k]);
        let e = newton(&eqs, 1.06, false, &mut a, &mut q, &mut p, &mut d).unwrap_err();
        assert!(e.reason.contains("pressure stops growing"), "{e:?}");
    }
}
