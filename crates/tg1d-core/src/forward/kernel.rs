//! The kernel pass (docs/model.md §3): F, B, H and B_U at every node of `U^n` on the fast
//! per-node constants, four nodes at a time, with the checks of every step.

use super::{GeneralPow, KernelConsts, PowB1, Setup, SqrtPow, Workspace};
use crate::cpu::{dispatch, Level};
use crate::error::Result;
use crate::simd::{blocks, Real};

/// Kernel pass: F, B, H, B_U at every node of `U^n`, with the checks of every step.
#[inline]
pub(crate) fn kernel_pass(
    s: &Setup,
    ws: &mut Workspace,
    step: usize,
    a: &[f64],
    q: &[f64],
) -> Result<()> {
    if !kernel_pass_checked(&s.kernel_consts(), ws, a, q, s.n) {
        for i in 0..s.n {
            if !s.kernel_ok(i, a[i], q[i], ws.h21[i]) {
                return Err(s.diagnose_state(step, i, a, q));
            }
        }
    }
    Ok(())
}

dispatch! {
    /// The kernel pass of the `n` nodes of `(a, q)` with constants `kc` into `ws`; whether
    /// every node passed the checks (the caller diagnoses a failure). At the CPU feature level
    /// of the process ([`crate::cpu`]).
    pub(crate) fn kernel_pass_checked(
        kc: &KernelConsts,
        ws: &mut Workspace,
        a: &[f64],
        q: &[f64],
        n: usize,
    ) -> bool => kernel_pass_checked_at
}

/// [`kernel_pass_checked`] at level `L`.
#[inline(always)]
fn kernel_pass_checked_at<L: Level>(
    kc: &KernelConsts,
    ws: &mut Workspace,
    a: &[f64],
    q: &[f64],
    n: usize,
) -> bool {
    let out = KernelOut {
        k: [
            &mut ws.f2,
            &mut ws.b2,
            &mut ws.h21,
            &mut ws.h22,
            &mut ws.bu21,
            &mut ws.bu22,
        ],
        keep: None,
    };
    if kc.beta1 == 0.5 {
        kernel_pass_with::<SqrtPow, false>(kc, out, a, q, 0..n)
    } else {
        kernel_pass_with::<GeneralPow, false>(kc, out, a, q, 0..n)
    }
}

dispatch! {
    /// [`kernel_pass`] on nodes `i0..i1` only, node `i0 + j`'s values at index j of `out`
    /// (bitwise the values of the whole pass), also keeping `1/A` and `r^beta1` (`out.keep`
    /// must be given), for the adjoint (its chunks); no checks: it runs on states the forward
    /// sweep checked (recomputed ones are bitwise the same). At the level of the process.
    pub(crate) fn kernel_pass_range(
        s: &Setup,
        out: KernelOut<'_>,
        a: &[f64],
        q: &[f64],
        i0: usize,
        i1: usize,
    ) => kernel_pass_range_at
}

/// [`kernel_pass_range`] at level `L`.
#[inline(always)]
fn kernel_pass_range_at<L: Level>(
    s: &Setup,
    out: KernelOut<'_>,
    a: &[f64],
    q: &[f64],
    i0: usize,
    i1: usize,
) {
    let kc = s.kernel_consts();
    if s.sc.beta1 == 0.5 {
        kernel_pass_with::<SqrtPow, true>(&kc, out, a, q, i0..i1);
    } else {
        kernel_pass_with::<GeneralPow, true>(&kc, out, a, q, i0..i1);
    }
}

/// Where a kernel pass writes, node `i0 + j` at index j: `f2, b2, h21, h22, bu21, bu22`, and
/// `1/A, r^beta1` when it keeps them.
pub(crate) struct KernelOut<'a> {
    pub k: [&'a mut [f64]; 6],
    pub keep: Option<[&'a mut [f64]; 2]>,
}

#[inline(always)]
fn kernel_pass_with<P: PowB1, const KEEP: bool>(
    kc: &KernelConsts,
    out: KernelOut<'_>,
    a: &[f64],
    q: &[f64],
    r: std::ops::Range<usize>,
) -> bool {
    let n = r.len();
    let (al, kr, b1) = (kc.alpha, kc.kr, kc.beta1);
    let c = kc.nc;
    let mut ok = true;
    let (a, q) = (&a[r.clone()], &q[r.clone()]);
    let (c_inv_a0, c_k, c_g, c_ca, c_cb, c_e1) = (
        &c.inv_a0[r.clone()],
        &c.k[r.clone()],
        &c.g[r.clone()],
        &c.ca[r.clone()],
        &c.cb[r.clone()],
        &c.e1[r.clone()],
    );
    let lim = &kc.lim[r];
    let [f2, b2, h21s, h22, bu21, bu22] = out.k;
    let (f2, b2, h21s, h22, bu21, bu22) = (
        &mut f2[..n],
        &mut b2[..n],
        &mut h21s[..n],
        &mut h22[..n],
        &mut bu21[..n],
        &mut bu22[..n],
    );
    // (written only when KEEP, which the adjoint's calls give with `keep`)
    let (kia, kp): (&mut [f64], &mut [f64]) = match out.keep {
        Some([kia, kp]) => (&mut kia[..n], &mut kp[..n]),
        None => {
            assert!(
                !KEEP,
                "kernel_pass_with: KEEP without the arrays to keep in"
            );
            (&mut [], &mut [])
        }
    };
    // four nodes at a time (explicit lanes: a short vessel's nodes would otherwise mostly fall
    // in the scalar remainder of the compiler's vector loop, each waiting on a division and a
    // square root); every lane is the scalar formula, operation for operation
    blocks!(n, |i, T| {
        let ld = T::load;
        let (ai, qi) = (ld(a, i), ld(q, i));
        let ia = T::splat(1.0) / ai;
        let u = qi * ia;
        let r = ai * ld(c_inv_a0, i);
        let p = P::pow(r, b1);
        let one = T::splat(1.0);
        let rp1 = r * p - one;
        let pm1 = p - one;
        let h21 = ld(c_g, i) * p - T::splat(al) * u * u;
        (T::splat(al) * qi * u + ld(c_k, i) * rp1).store(f2, i);
        (T::splat(kr) * u + rp1 * ld(c_ca, i) + ai * pm1 * ld(c_e1, i)).store(b2, i);
        h21.store(h21s, i);
        (T::splat(2.0 * al) * u).store(h22, i);
        (T::splat(-kr) * u * ia + p * ld(c_cb, i) + pm1 * ld(c_e1, i)).store(bu21, i);
        (T::splat(kr) * ia).store(bu22, i);
        if KEEP {
            ia.store(kia, i);
            p.store(kp, i);
        }
    });
    if !KEEP {
        // `h22 = 2 alpha u` exactly (scaling by 2 is exact): `|h22| / 2 = alpha |u|` bitwise
        for i in 0..n {
            ok &= state_ok_k(lim[i], a[i], q[i], h21s[i], h22[i]);
        }
    }
    ok
}

/// [`state_ok`] from the kernel values `h21` and `h22 = 2 alpha u`.
#[inline(always)]
fn state_ok_k(lim: f64, a: f64, q: f64, h21: f64, h22: f64) -> bool {
    let au = 0.5 * h22.abs();
    let s = lim - au;
    a > 0.0 && q.is_finite() && a.is_finite() && h21 > 0.0 && s > 0.0 && s * s >= h21 + au * au
}
