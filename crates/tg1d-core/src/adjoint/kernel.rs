//! The vector–Jacobian product of the fast nodal kernel of the forward stepper
//! (`forward::kernel_pass`), written against its per-node constants (`forward::NodeConsts`):
//! the per-step work accumulates the adjoints of the constants `K, G, ca, cb, e1, 1/A0`, and
//! [`constants_pullback`] maps them onto `A0, beta0, A0', beta0', beta1` once per sweep.

use crate::cpu::Level;
use crate::forward::NodeConsts;
use crate::simd::{AVec, MulAdd};

/// Adjoints of one node's kernel outputs `(f2, b2, h21, h22, bu21, bu22)` (of four nodes
/// with `T = F64x4`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct KernelBar<T = f64> {
    pub f2: T,
    pub b2: T,
    pub h21: T,
    pub h22: T,
    pub bu21: T,
    pub bu22: T,
}

/// Accumulated adjoints of the per-node constants (and of the scalars used directly).
#[derive(Clone, Debug)]
pub(crate) struct ConstBar {
    pub k: AVec,
    pub g: AVec,
    pub ca: AVec,
    pub cb: AVec,
    pub e1: AVec,
    pub inv_a0: AVec,
    /// per-node parts of the scalars' adjoints (alpha, Kr, the direct beta1 part), summed
    /// once per sweep by [`ConstBar::sum_nodes`] so that the per-step pass has no reduction
    /// and vectorizes
    pub node_alpha: AVec,
    pub node_kr: AVec,
    pub node_beta1: AVec,
    /// direct part of d/dbeta1 through `p = r^beta1`
    pub beta1: f64,
    pub alpha: f64,
    pub kr: f64,
}

impl ConstBar {
    pub fn new(n: usize) -> ConstBar {
        let z = || AVec::zeros(n);
        ConstBar {
            k: z(),
            g: z(),
            ca: z(),
            cb: z(),
            e1: z(),
            inv_a0: z(),
            node_alpha: z(),
            node_kr: z(),
            node_beta1: z(),
            beta1: 0.0,
            alpha: 0.0,
            kr: 0.0,
        }
    }
}

impl ConstBar {
    /// Add the per-node parts of the scalars' adjoints to `alpha`, `kr`, `beta1` (in node
    /// order) and clear them.
    pub fn sum_nodes(&mut self) {
        for (s, v) in [
            (&mut self.alpha, &mut self.node_alpha),
            (&mut self.kr, &mut self.node_kr),
            (&mut self.beta1, &mut self.node_beta1),
        ] {
            *s += v.iter().sum::<f64>();
            v.iter_mut().for_each(|x| *x = 0.0);
        }
    }
}

/// The per-node constants of one node (a copy of `NodeConsts` at index i), or of four.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NodeConst<T = f64> {
    pub a0: T,
    pub inv_a0: T,
    pub k: T,
    pub g: T,
    pub ca: T,
    pub cb: T,
    pub e1: T,
}

/// Adjoints of one node's constants, and of the scalars, from one step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NodeConstBar<T = f64> {
    pub inv_a0: T,
    pub k: T,
    pub g: T,
    pub ca: T,
    pub cb: T,
    pub e1: T,
    pub alpha: T,
    pub kr: T,
    /// zero unless asked for
    pub beta1: T,
}

/// VJP of the fast kernel at one node for state `(a, q)` (with `ia = 1/a` and `p = r^beta1` as
/// the forward kernel computed them): returns `(abar, qbar)` and the constants' adjoints.
/// `with_beta1`: also the direct `beta1` part (needs a log).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn kernel_vjp<L: Level, T: MulAdd<L>>(
    c: &NodeConst<T>,
    a: T,
    q: T,
    ia: T,
    p: T,
    alpha: f64,
    kr: f64,
    beta1: f64,
    kb: &KernelBar<T>,
    with_beta1: bool,
) -> (T, T, NodeConstBar<T>) {
    let one = T::splat(1.0);
    let two = T::splat(2.0);
    let (al, kr) = (T::splat(alpha), T::splat(kr));
    let u = q * ia;
    let r = a * c.inv_a0;
    let rp1 = r.mul_add(p, -one);
    let pm1 = p - one;
    let e1 = c.e1;
    // outputs: f2 = al q u + K rp1; b2 = kr u + rp1 ca + a pm1 e1; h21 = G p - al u^2;
    // h22 = 2 al u; bu21 = -kr u ia + p cb + pm1 e1; bu22 = kr ia.
    // Shared pieces: sa = q f2b - 2u h21b + 2 h22b (the alpha part of ubar),
    // sk = b2b - ia bu21b (its Kr part), ab1 = a b2b + bu21b.
    let sa = (-two * u).mul_add(kb.h21, two.mul_add(kb.h22, q * kb.f2));
    let sk = kb.b2 - ia * kb.bu21;
    let ab1 = a.mul_add(kb.b2, kb.bu21);
    let ubar = al.mul_add(sa, kr * sk);
    let rp1bar = c.k.mul_add(kb.f2, c.ca * kb.b2);
    let pbar =
        c.g.mul_add(kb.h21, c.cb.mul_add(kb.bu21, r.mul_add(rp1bar, e1 * ab1)));
    // p = r^beta1: dp/dr = beta1 p / r, and 1/r = A0/A (no division)
    let rbar = p * (pbar * T::splat(beta1)).mul_add(c.a0 * ia, rp1bar);
    let iabar = kr.mul_add(kb.bu22 - u * kb.bu21, ubar * q);
    let qbar = (al * u).mul_add(kb.f2, ubar * ia);
    let abar = (pm1 * e1).mul_add(kb.b2, rbar.mul_add(c.inv_a0, -(ia * ia) * iabar));
    let out = NodeConstBar {
        // q u f2b - u^2 h21b + 2 u h22b
        alpha: u * u.mul_add(kb.h21, sa),
        // u b2b - u ia bu21b + ia bu22b
        kr: u.mul_add(sk, ia * kb.bu22),
        k: rp1 * kb.f2,
        g: p * kb.h21,
        ca: rp1 * kb.b2,
        cb: p * kb.bu21,
        e1: pm1 * ab1,
        inv_a0: rbar * a,
        beta1: if with_beta1 {
            pbar * p * r.ln()
        } else {
            T::splat(0.0)
        },
    };
    (abar, qbar, out)
}

/// Map the constants' adjoints onto `(A0, beta0, A0', beta0')` (added to the slices) and
/// return the `beta1` adjoint, for `K = beta0 beta1 A0/(rho (beta1+1))`, `G = beta0 beta1/rho`,
/// `ca = -K (A0'/A0 + beta0'/beta0)`, `cb = -G A0'/A0`, `e1 = beta0'/rho`, `inv_a0 = 1/A0`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn constants_pullback(
    c: &NodeConsts,
    bar: &ConstBar,
    a0: &[f64],
    b0: &[f64],
    da0: &[f64],
    db0: &[f64],
    beta1: f64,
    rho: f64,
    a0bar: &mut [f64],
    b0bar: &mut [f64],
    da0bar: &mut [f64],
    db0bar: &mut [f64],
) -> f64 {
    let irho = 1.0 / rho;
    let mut b1bar = bar.beta1;
    for i in 0..a0.len() {
        let (k, g) = (c.k[i], c.g[i]);
        let kt = bar.k[i] - bar.ca[i] * (da0[i] / a0[i] + db0[i] / b0[i]);
        let gt = bar.g[i] - bar.cb[i] * da0[i] / a0[i];
        a0bar[i] += kt * k / a0[i]
            + bar.ca[i] * k * da0[i] / (a0[i] * a0[i])
            + bar.cb[i] * g * da0[i] / (a0[i] * a0[i])
            - bar.inv_a0[i] / (a0[i] * a0[i]);
        b0bar[i] += kt * k / b0[i] + gt * g / b0[i] + bar.ca[i] * k * db0[i] / (b0[i] * b0[i]);
        da0bar[i] += -bar.ca[i] * k / a0[i] - bar.cb[i] * g / a0[i];
        db0bar[i] += -bar.ca[i] * k / b0[i] + bar.e1[i] * irho;
        b1bar += kt * k / (beta1 * (beta1 + 1.0)) + gt * g / beta1;
    }
    b1bar
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::{Baseline, X86V3};
    use crate::forward::{GeneralPow, PowB1, SqrtPow};
    use crate::wall_law::{kernel_jac, NodeInput, Scalars};

    /// The fast VJP must be the transpose of the (independently derived, central-difference
    /// tested) Jacobian `wall_law::kernel_jac`: `<J dx, kb> = <dx, J^T kb>` over all 9 inputs.
    fn check<L: Level, P: PowB1>(beta1: f64) {
        let x = NodeInput {
            a: 0.83,
            q: 7.3,
            a0: 0.78,
            b0: 2.9e5,
            da0: -0.031,
            db0: 1.7e4,
        };
        let s = Scalars {
            alpha: 1.1,
            beta1,
            kr: 0.75,
            rho: 1.05,
        };
        let c = NodeConsts::new(&[x.a0], &[x.b0], &[x.da0], &[x.db0], &s);
        let kb = KernelBar {
            f2: 0.3,
            b2: -1.7,
            h21: 2.1e-3,
            h22: -0.4,
            bu21: 0.9,
            bu22: 1.3,
        };
        let mut out = ConstBar::new(1);
        let p = P::pow(x.a / x.a0, beta1);
        let nc = NodeConst {
            a0: x.a0,
            inv_a0: c.inv_a0[0],
            k: c.k[0],
            g: c.g[0],
            ca: c.ca[0],
            cb: c.cb[0],
            e1: c.e1[0],
        };
        let (abar, qbar, o) =
            kernel_vjp::<L, f64>(&nc, x.a, x.q, 1.0 / x.a, p, s.alpha, s.kr, beta1, &kb, true);
        out.k[0] = o.k;
        out.g[0] = o.g;
        out.ca[0] = o.ca;
        out.cb[0] = o.cb;
        out.e1[0] = o.e1;
        out.inv_a0[0] = o.inv_a0;
        out.alpha = o.alpha;
        out.kr = o.kr;
        out.beta1 = o.beta1;
        let (mut a0b, mut b0b, mut da0b, mut db0b) = ([0.0], [0.0], [0.0], [0.0]);
        let b1b = constants_pullback(
            &c,
            &out,
            &[x.a0],
            &[x.b0],
            &[x.da0],
            &[x.db0],
            beta1,
            s.rho,
            &mut a0b,
            &mut b0b,
            &mut da0b,
            &mut db0b,
        );
        let vjp = [
            abar, qbar, a0b[0], b0b[0], da0b[0], db0b[0], out.alpha, b1b, out.kr,
        ];
        let (_, jac) = kernel_jac(&x, &s);
        let kbv = [kb.f2, kb.b2, kb.h21, kb.h22, kb.bu21, kb.bu22];
        for j in 0..9 {
            let jt: f64 = (0..6).map(|r| jac[r][j] * kbv[r]).sum();
            let scale = jt.abs().max(vjp[j].abs()).max(1e-300);
            assert!(
                (jt - vjp[j]).abs() <= 1e-12 * scale,
                "input {j}: J^T kb = {jt:e}, fast VJP = {:e}",
                vjp[j]
            );
        }
    }

    #[test]
    fn fast_vjp_is_the_transpose_of_the_kernel_jacobian_sqrt_path() {
        // at both CPU feature levels (docs/performance.md, "CPU feature levels")
        check::<Baseline, SqrtPow>(0.5);
        check::<X86V3, SqrtPow>(0.5);
    }

    #[test]
    fn fast_vjp_is_the_transpose_of_the_kernel_jacobian_pow_path() {
        for b1 in [0.55, 1.0] {
            check::<Baseline, GeneralPow>(b1);
            check::<X86V3, GeneralPow>(b1);
        }
    }
}
