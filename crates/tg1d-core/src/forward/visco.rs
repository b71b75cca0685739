//! The visco-elastic (Kelvin–Voigt) wall: an implicit correction of the flux after the elastic
//! step (operator splitting, docs/model.md §14).
//!
//! With the wall law `P = Pext + psi(A) + Gamma / (A0 sqrt(A)) dA/dt` and `dA/dt = -dQ/dz`, the
//! viscous part of the momentum equation is `dQ/dt = (A / rho) d/dz (w dQ/dz)`, `w = Gamma /
//! (A0 sqrt(A))`. After the elastic step has given `(A^{n+1}, Q*)`, every interior node solves
//!
//! ```text
//! d_i (Q_i - Q*_i) + k_{i-1} (Q_i - Q_{i-1}) + k_i (Q_i - Q_{i+1}) = 0,
//! d_i = m_i / (dt A_i),  k_e = (w_e + w_{e+1}) / (2 rho h_e),  w_i = Gamma_i / (A0_i sqrt(A_i)),
//! ```
//!
//! (`m_i = (h_{i-1} + h_i) / 2`, the lumped mass; implicit Euler of the P1 weak form of
//! `(1/A) dQ/dt = (1/rho) d/dz (w dQ/dz)` with `1/A` and `w` at the nodes), the end values
//! `Q_0`, `Q_{N-1}` fixed (they come from the boundary and junction conditions of the elastic
//! step). The matrix `T = D + K` is symmetric, positive definite and diagonally dominant: the
//! solve is unconditionally stable (`sum_i d_i Q_i^2` cannot grow) and needs no pivoting.
//!
//! The code solves for the correction `delta = Q - Q*`, `T delta = -K Q*`, so that a vessel
//! whose coefficient is zero everywhere gets `Q = Q* + 0`. Its tangent and reverse use only the
//! state after the step: `delta = -D^{-1} K Q` there (the equation above, exactly).

/// The state-independent part of a vessel's viscous step.
#[derive(Clone, Debug)]
pub(crate) struct Visco {
    /// `Gamma_i / A0_i`
    pub(crate) g: Vec<f64>,
    /// `1 / A0_i`
    pub(crate) ia0: Vec<f64>,
    /// `m_i / dt` (0 at the two end nodes, which do not solve)
    pub(crate) mdt: Vec<f64>,
    /// `dt / m_i` (0 at the two end nodes)
    pub(crate) imdt: Vec<f64>,
    /// `1 / (2 rho h_e)`, per element
    pub(crate) ihr: Vec<f64>,
    /// the coefficient is zero at every node: the step is the identity, and its tangent and
    /// reverse leave the state's entries bitwise alone (only the coefficient's own derivative
    /// is not zero)
    pub(crate) zero: bool,
}

impl Visco {
    /// The constants for a vessel with coefficient `gamma`, rest area `a0`, element lengths
    /// `h`, density `rho`, step `dt`.
    pub(crate) fn new(gamma: &[f64], a0: &[f64], h: &[f64], rho: f64, dt: f64) -> Visco {
        let n = gamma.len();
        let mut mdt = vec![0.0; n];
        for i in 1..n - 1 {
            mdt[i] = 0.5 * (h[i - 1] + h[i]) / dt;
        }
        let imdt = mdt
            .iter()
            .map(|m| if *m > 0.0 { 1.0 / m } else { 0.0 })
            .collect();
        Visco {
            g: gamma.iter().zip(a0).map(|(g, a)| g / a).collect(),
            ia0: a0.iter().map(|a| 1.0 / a).collect(),
            mdt,
            imdt,
            ihr: h.iter().map(|h| 0.5 / (rho * h)).collect(),
            zero: gamma.iter().all(|g| *g == 0.0),
        }
    }
}

/// The matrix and the correction of one step, from the state after it (for the tangent and the
/// reverse): `w` per node, `k` per element, `d` per node, `delta = -D^{-1} K Q` per interior node.
#[derive(Clone, Debug, Default)]
pub(crate) struct ViscoLin {
    pub(crate) w: Vec<f64>,
    pub(crate) k: Vec<f64>,
    pub(crate) d: Vec<f64>,
    pub(crate) delta: Vec<f64>,
    /// elimination scratch
    c: Vec<f64>,
    r: Vec<f64>,
    /// the reverse's and the tangent's vectors
    x: Vec<f64>,
    y: Vec<f64>,
    /// `1 / A_i` and `1 / sqrt(A_i)`
    ia: Vec<f64>,
    rsa: Vec<f64>,
}

impl ViscoLin {
    /// Fill from the state `(a, q)` after the step.
    pub(crate) fn at(&mut self, v: &Visco, a: &[f64], q: &[f64]) {
        let n = a.len();
        for b in [
            &mut self.w,
            &mut self.d,
            &mut self.delta,
            &mut self.c,
            &mut self.r,
        ] {
            b.resize(n, 0.0);
        }
        for b in [&mut self.x, &mut self.y, &mut self.ia, &mut self.rsa] {
            b.resize(n, 0.0);
        }
        self.k.resize(n - 1, 0.0);
        // (slices of the same length: the loops run without bounds checks, four lanes wide)
        let (a, q, g, mdt, imdt) = (&a[..n], &q[..n], &v.g[..n], &v.mdt[..n], &v.imdt[..n]);
        let (ias, rsas, w, d) = (
            &mut self.ia[..n],
            &mut self.rsa[..n],
            &mut self.w[..n],
            &mut self.d[..n],
        );
        for i in 0..n {
            let ia = 1.0 / a[i];
            let rsa = ia.sqrt();
            ias[i] = ia;
            rsas[i] = rsa;
            w[i] = g[i] * rsa;
            d[i] = mdt[i] * ia;
        }
        let (k, ihr) = (&mut self.k[..n - 1], &v.ihr[..n - 1]);
        for e in 0..n - 1 {
            k[e] = (w[e] + w[e + 1]) * ihr[e];
        }
        let delta = &mut self.delta[..n];
        delta[0] = 0.0;
        delta[n - 1] = 0.0;
        for i in 1..n - 1 {
            let kq = k[i - 1] * (q[i] - q[i - 1]) + k[i] * (q[i] - q[i + 1]);
            delta[i] = -kq * a[i] * imdt[i];
        }
    }

    /// Solve `T x = b` on the interior nodes in place (`b[0]`, `b[n-1]` untouched).
    pub(crate) fn solve(&mut self, b: &mut [f64]) {
        let n = b.len();
        if n < 3 {
            return;
        }
        self.c[..n - 1].copy_from_slice(&self.k);
        self.r.copy_from_slice(&self.d);
        let (m, xm) = eliminate(&mut self.c, &mut self.r, |i, _, _| b[i]);
        back_substitute(&self.c, &self.r, m, xm, |i, x| b[i] = x);
    }
}

/// Forward elimination of `T x = b` (`T_ii = d_i + k_{i-1} + k_i`, `T_{i,i+1} = -k_i`, rows
/// `1..=n-2`) from both ends at once, two independent chains the processor overlaps: rows
/// `1..=m` from the top (`x_i = r_i - c_i x_{i+1}`), rows `m+1..=n-2` from the bottom
/// (`x_j = r_j - c_j x_{j-1}`). On entry `c` holds `k` (per element) and `r` holds `d`; on exit
/// the eliminated off-diagonal and right-hand side. `rhs(i, k_{i-1}, k_i)` is row i's right-hand
/// side. Returns `m` and `x_m`. Each chain costs one multiply-add and one division per row.
#[inline(always)]
fn eliminate(c: &mut [f64], r: &mut [f64], rhs: impl Fn(usize, f64, f64) -> f64) -> (usize, f64) {
    let n = r.len();
    let ni = n - 2;
    let m = ni.div_ceil(2);
    let (mut kt, mut ct, mut rt) = (c[0], 0.0, 0.0); // top: k_{i-1}, c_{i-1}, r_{i-1}
    let (mut kb, mut cb, mut rb) = (c[n - 2], 0.0, 0.0); // bottom: k_j, c_{j+1}, r_{j+1}
    for t in 0..m {
        let i = 1 + t;
        let j = n - 2 - t;
        // (every read before the writes: in the last pass the two rows may be neighbours)
        let (kr, di) = (c[i], r[i]);
        let (kl, dj) = (c[j - 1], r[j]);
        let inv = 1.0 / (di + kt + kr + kt * ct);
        ct = -kr * inv;
        rt = (rhs(i, kt, kr) + kt * rt) * inv;
        if j > m {
            let inv_b = 1.0 / (dj + kl + kb + kb * cb);
            cb = -kl * inv_b;
            rb = (rhs(j, kl, kb) + kb * rb) * inv_b;
            c[j] = cb;
            r[j] = rb;
            kb = kl;
        }
        c[i] = ct;
        r[i] = rt;
        kt = kr;
    }
    // where the halves meet: x_m = r_m - c_m x_{m+1}, x_{m+1} = r_{m+1} - c_{m+1} x_m
    let xm = if m < ni {
        (r[m] - c[m] * r[m + 1]) / (1.0 - c[m] * c[m + 1])
    } else {
        r[m]
    };
    (m, xm)
}

/// Back substitution after [`eliminate`], outward from row `m` (two chains); `out(i, x_i)`
/// receives every interior row's solution.
#[inline(always)]
fn back_substitute(c: &[f64], r: &[f64], m: usize, xm: f64, mut out: impl FnMut(usize, f64)) {
    let ni = r.len() - 2;
    let (mut up, mut down) = (xm, xm);
    out(m, xm);
    for t in 1..m.max(ni - m + 1) {
        if m > t {
            let i = m - t;
            up = r[i] - c[i] * up;
            out(i, up);
        }
        if m + t <= ni {
            let j = m + t;
            down = r[j] - c[j] * down;
            out(j, down);
        }
    }
}

/// The viscous correction of `q` (interior nodes) in place, from the areas `a` after the
/// elastic step; `c` and `r` are scratch of the vessel's length.
///
/// Two passes without a dependency from node to node (`w` then `k` into `c`, `d` into `r`),
/// then [`eliminate`] and [`back_substitute`] of `T delta = -K Q*`, the correction added as it
/// comes.
pub(crate) fn correct(v: &Visco, a: &[f64], q: &mut [f64], c: &mut [f64], r: &mut [f64]) {
    let n = a.len();
    if n < 3 {
        return;
    }
    let (c, r) = (&mut c[..n], &mut r[..n]);
    let (g, mdt, ihr) = (&v.g[..n], &v.mdt[..n], &v.ihr[..n - 1]);
    for i in 0..n {
        c[i] = g[i] / a[i].sqrt();
        r[i] = mdt[i] / a[i];
    }
    for e in 0..n - 1 {
        c[e] = (c[e] + c[e + 1]) * ihr[e];
    }
    let qs: &[f64] = q;
    let (m, xm) = eliminate(c, r, |i, kl, kr| {
        -(kl * (qs[i] - qs[i - 1]) + kr * (qs[i] - qs[i + 1]))
    });
    back_substitute(c, r, m, xm, |i, x| q[i] += x);
}

/// Tangent of [`correct`]: `(a, q)` is the state after the step (`lin` filled from it by
/// [`ViscoLin::at`]); on entry `dq` holds the tangent of `Q*` (all nodes), on exit that of `Q`;
/// `da` is the tangent of `A^{n+1}`, `dgamma` and `da0` those of the coefficient and the rest area.
#[allow(clippy::too_many_arguments)]
pub(crate) fn correct_tangent(
    v: &Visco,
    lin: &mut ViscoLin,
    a: &[f64],
    q: &[f64],
    da: &[f64],
    dq: &mut [f64],
    dgamma: &[f64],
    da0: &[f64],
) {
    let n = a.len();
    if n < 3 {
        return;
    }
    // dw_i = dGamma_i / (A0_i sqrt(A_i)) - w_i dA0_i / A0_i - w_i dA_i / (2 A_i), in y
    let mut dw = std::mem::take(&mut lin.y);
    for i in 0..n {
        let s = v.ia0[i] * lin.rsa[i];
        dw[i] = s * dgamma[i] - lin.w[i] * da0[i] * v.ia0[i] - 0.5 * lin.w[i] * da[i] * lin.ia[i];
    }
    // in correction form, T (dQ - dQ*) = -K dQ* - dD delta - dK Q (K dQ* with the end
    // values' columns; dD_i = -d_i dA_i / A_i), exact where K, dK and delta vanish
    let mut b = std::mem::take(&mut lin.x);
    for i in 1..n - 1 {
        let (dkl, dkr) = (
            (dw[i - 1] + dw[i]) * v.ihr[i - 1],
            (dw[i] + dw[i + 1]) * v.ihr[i],
        );
        let kdq = lin.k[i - 1] * (dq[i] - dq[i - 1]) + lin.k[i] * (dq[i] - dq[i + 1]);
        let dkq = dkl * (q[i] - q[i - 1]) + dkr * (q[i] - q[i + 1]);
        b[i] = -kdq + lin.d[i] * lin.delta[i] * da[i] * lin.ia[i] - dkq;
    }
    lin.solve(&mut b);
    for i in 1..n - 1 {
        dq[i] += b[i];
    }
    lin.x = b;
    lin.y = dw;
}

/// Reverse of [`correct`]: `(a, q)` is the state after the step (`lin` filled from it). On entry
/// `(abar, qbar)` is the adjoint of `(A^{n+1}, Q)`; on exit that of `(A^{n+1}, Q*)`: the
/// adjoints of the coefficient and of the rest area are added to `gbar`, `a0bar`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn correct_vjp(
    v: &Visco,
    lin: &mut ViscoLin,
    a: &[f64],
    q: &[f64],
    abar: &mut [f64],
    qbar: &mut [f64],
    gbar: &mut [f64],
    a0bar: &mut [f64],
) {
    let n = a.len();
    if n < 3 {
        return;
    }
    // mu = T^{-1} qbar_I (T is symmetric), mu = 0 at the end nodes
    let mut mu = std::mem::take(&mut lin.x);
    mu[1..n - 1].copy_from_slice(&qbar[1..n - 1]);
    lin.solve(&mut mu);
    mu[0] = 0.0;
    mu[n - 1] = 0.0;
    let (d, delta, ia, rsa, w) = (
        &lin.d[..n],
        &lin.delta[..n],
        &lin.ia[..n],
        &lin.rsa[..n],
        &lin.w[..n],
    );
    let (abar, qbar, gbar, a0bar, q) = (
        &mut abar[..n],
        &mut qbar[..n],
        &mut gbar[..n],
        &mut a0bar[..n],
        &q[..n],
    );
    if !v.zero {
        // (for a zero coefficient these are exactly qbar and nothing: left alone)
        qbar[0] += lin.k[0] * mu[1];
        qbar[n - 1] += lin.k[n - 2] * mu[n - 2];
        for i in 1..n - 1 {
            qbar[i] = d[i] * mu[i];
            abar[i] += mu[i] * d[i] * delta[i] * ia[i];
        }
    }
    // kbar per element (in y), then wbar_i = kbar_{i-1} + kbar_i (0 beyond the ends)
    let kbar = &mut lin.y[..n];
    let ihr = &v.ihr[..n - 1];
    for e in 0..n - 1 {
        kbar[e] = -(mu[e] - mu[e + 1]) * (q[e] - q[e + 1]) * ihr[e];
    }
    let ia0 = &v.ia0[..n];
    for i in 0..n {
        let wbar = if i == 0 {
            kbar[0]
        } else if i == n - 1 {
            kbar[n - 2]
        } else {
            kbar[i - 1] + kbar[i]
        };
        gbar[i] += wbar * ia0[i] * rsa[i];
        if !v.zero {
            a0bar[i] -= wbar * w[i] * ia0[i];
            abar[i] -= 0.5 * wbar * w[i] * ia[i];
        }
    }
    lin.x = mu;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vessel of 9 nodes on a non-uniform mesh with a varying coefficient and state.
    fn case() -> (Visco, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        case_n(9)
    }

    fn case_n(n: usize) -> (Visco, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let h: Vec<f64> = (0..n - 1).map(|e| 0.3 + 0.05 * (e as f64).sin()).collect();
        let a0: Vec<f64> = (0..n).map(|i| 1.0 + 0.1 * (i as f64 * 0.7).cos()).collect();
        let gamma: Vec<f64> = (0..n)
            .map(|i| 800.0 + 300.0 * (i as f64 * 0.9).sin())
            .collect();
        let v = Visco::new(&gamma, &a0, &h, 1.06, 1e-4);
        let a: Vec<f64> = (0..n)
            .map(|i| a0[i] * (1.05 + 0.03 * (i as f64).cos()))
            .collect();
        let q: Vec<f64> = (0..n)
            .map(|i| 10.0 * (i as f64 * 0.8).sin() + 2.0)
            .collect();
        (v, a0, gamma, a, q)
    }

    fn run(v: &Visco, a: &[f64], q: &[f64]) -> Vec<f64> {
        let n = a.len();
        let (mut c, mut r) = (vec![0.0; n], vec![0.0; n]);
        let mut out = q.to_vec();
        correct(v, a, &mut out, &mut c, &mut r);
        out
    }

    fn residual(v: &Visco, a: &[f64], qs: &[f64], q: &[f64]) -> f64 {
        let mut lin = ViscoLin::default();
        lin.at(v, a, q);
        let n = a.len();
        (1..n - 1)
            .map(|i| {
                let r = lin.d[i] * (q[i] - qs[i])
                    + lin.k[i - 1] * (q[i] - q[i - 1])
                    + lin.k[i] * (q[i] - q[i + 1]);
                r.abs() / (lin.d[i] * q[i].abs().max(1.0))
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_correction_solves_the_implicit_equation_and_keeps_the_ends() {
        // odd and even interior counts (the elimination runs from both ends)
        for n in [3usize, 4, 5, 9, 10, 65] {
            let (v, _, _, a, q) = case_n(n);
            let out = run(&v, &a, &q);
            let res = residual(&v, &a, &q, &out);
            assert!(res < 1e-13, "n {n}: {res}");
            assert_eq!(out[0].to_bits(), q[0].to_bits());
            assert_eq!(out[n - 1].to_bits(), q[n - 1].to_bits());
            // the correction is not nothing (the test could otherwise pass on the identity)
            assert!(
                (1..n - 1).any(|i| (out[i] - q[i]).abs() > 1e-3 * q[i].abs()),
                "n {n}"
            );
        }
    }

    #[test]
    fn a_zero_coefficient_leaves_the_flux_bitwise() {
        let (_, a0, _, a, q) = case();
        let h = vec![0.3; 8];
        let v = Visco::new(&[0.0; 9], &a0, &h, 1.06, 1e-4);
        let out = run(&v, &a, &q);
        for i in 0..9 {
            assert_eq!(out[i].to_bits(), q[i].to_bits(), "node {i}");
        }
    }

    #[test]
    fn the_correction_cannot_grow_the_weighted_energy() {
        // sum d_i Q_i^2 over the interior with the ends at zero: implicit Euler of a
        // symmetric negative semi-definite operator, for any dt (here 1e3 times the usual)
        let (_, a0, gamma, a, mut q) = case();
        q[0] = 0.0;
        q[8] = 0.0;
        let h = vec![0.3; 8];
        for dt in [1e-4, 1e-1, 1e1] {
            let v = Visco::new(&gamma, &a0, &h, 1.06, dt);
            let out = run(&v, &a, &q);
            let e = |x: &[f64]| (1..8).map(|i| v.mdt[i] / a[i] * x[i] * x[i]).sum::<f64>();
            assert!(e(&out) < e(&q), "dt {dt}: {} >= {}", e(&out), e(&q));
        }
    }

    /// The map (a, q*, gamma, a0) -> q, for differences.
    fn map(a: &[f64], qs: &[f64], gamma: &[f64], a0: &[f64]) -> Vec<f64> {
        let n = a.len();
        let h: Vec<f64> = (0..n - 1).map(|e| 0.3 + 0.05 * (e as f64).sin()).collect();
        let v = Visco::new(gamma, a0, &h, 1.06, 1e-4);
        run(&v, a, qs)
    }

    #[test]
    fn tangent_and_reverse_match_central_differences_and_each_other() {
        let (v, a0, gamma, a, qs) = case();
        let n = a.len();
        let q = run(&v, &a, &qs);
        let dir = |s: f64| -> Vec<f64> { (0..n).map(|i| ((i as f64 + s) * 1.3).sin()).collect() };
        let (da, dqs, dg, da0) = (dir(0.1), dir(0.7), dir(1.9), dir(2.3));
        // tangent
        let mut lin = ViscoLin::default();
        lin.at(&v, &a, &q);
        let mut dq = dqs.clone();
        correct_tangent(&v, &mut lin, &a, &q, &da, &mut dq, &dg, &da0);
        // central differences (the scales: a ~ 1, q ~ 10, gamma ~ 1e3)
        let eps = 1e-6;
        let shift = |x: &[f64], d: &[f64], s: f64| -> Vec<f64> {
            x.iter().zip(d).map(|(x, d)| x + s * d).collect()
        };
        let fd_of = |s: f64| {
            map(
                &shift(&a, &da, s),
                &shift(&qs, &dqs, s * 10.0),
                &shift(&gamma, &dg, s * 1e3),
                &shift(&a0, &da0, s),
            )
        };
        let (qp, qm) = (fd_of(eps), fd_of(-eps));
        // the tangent of the scaled direction
        let mut dq_scaled = dqs.iter().map(|x| x * 10.0).collect::<Vec<_>>();
        let dg_scaled: Vec<f64> = dg.iter().map(|x| x * 1e3).collect();
        correct_tangent(&v, &mut lin, &a, &q, &da, &mut dq_scaled, &dg_scaled, &da0);
        for i in 0..n {
            let fd = (qp[i] - qm[i]) / (2.0 * eps);
            assert!(
                (fd - dq_scaled[i]).abs() <= 1e-7 * (1.0 + fd.abs()),
                "node {i}: fd {fd} tangent {}",
                dq_scaled[i]
            );
        }
        // dot-product test: <qbar, dq> = <abar, da> + <qsbar, dqs> + <gbar, dg> + <a0bar, da0>
        let qbar0 = dir(3.1);
        let (mut abar, mut qbar, mut gbar, mut a0bar) =
            (vec![0.0; n], qbar0.clone(), vec![0.0; n], vec![0.0; n]);
        correct_vjp(
            &v, &mut lin, &a, &q, &mut abar, &mut qbar, &mut gbar, &mut a0bar,
        );
        let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(x, y)| x * y).sum::<f64>();
        let lhs = dot(&qbar0, &dq);
        let rhs = dot(&abar, &da) + dot(&qbar, &dqs) + dot(&gbar, &dg) + dot(&a0bar, &da0);
        assert!(
            (lhs - rhs).abs() <= 1e-13 * lhs.abs().max(rhs.abs()),
            "{lhs} vs {rhs}"
        );
    }
}
