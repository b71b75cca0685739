//! The interior block of the P1 mass matrix, factored once (symmetric tridiagonal, Thomas),
//! and solved with the two recurrences of the Thomas algorithm unrolled four steps deep.
//!
//! The Thomas sweeps `y_j = d_j r_j + a_j y_{j-1}` and `x_j = y_j + b_j x_{j+1}` are one
//! dependent chain each: one fused multiply-add per unknown on the critical path, so the
//! solve runs at the latency of that instruction and leaves the vector units idle (it was 30 %
//! of a forward step). Substituting the recurrence into itself three times,
//!
//! `y_j = w0_j r_j + w1_j r_{j-1} + w2_j r_{j-2} + w3_j r_{j-3} + c4_j y_{j-4}`,
//!
//! with `w0 = d_j`, `w1 = a_j d_{j-1}`, `w2 = a_j a_{j-1} d_{j-2}`, `w3 = a_j a_{j-1} a_{j-2} d_{j-3}`,
//! `c4 = a_j a_{j-1} a_{j-2} a_{j-3}` (and the same for the back substitution): the four-term
//! sums do not depend on each other (they vectorize), and the remaining chain links unknowns
//! four apart, so four consecutive unknowns advance together in one vector register. The
//! products of the `|a_j| < 1/2`, `|b_j| < 1/2` (M is strictly diagonally dominant) only shrink:
//! the unrolled solve is as accurate as the plain one (tested below against it and against the
//! residual).

use crate::cpu::{dispatch, Level};
use crate::simd::{blocks, fmadd, F64x4, MulAdd, Real};

/// Factored `M_II` for interior nodes `1..N-1`.
#[derive(Clone, Debug)]
pub struct MassFactor {
    /// forward sweep: `w0..w3` and `c4` (see the module documentation)
    w0: Vec<f64>,
    w1: Vec<f64>,
    w2: Vec<f64>,
    w3: Vec<f64>,
    c4: Vec<f64>,
    /// back substitution: `x_j = t_j + e4_j x_{j+4}`, `t_j = y_j + v1_j y_{j+1} + v2_j y_{j+2} + v3_j y_{j+3}`
    v1: Vec<f64>,
    v2: Vec<f64>,
    v3: Vec<f64>,
    e4: Vec<f64>,
}

impl MassFactor {
    /// Factor the interior mass block for element sizes `h` (N elements, N-1 unknowns).
    pub fn new(h: &[f64]) -> MassFactor {
        let m = h.len() - 1;
        let diag: Vec<f64> = (0..m).map(|j| (h[j] + h[j + 1]) / 3.0).collect();
        let off: Vec<f64> = (0..m.saturating_sub(1)).map(|j| h[j + 1] / 6.0).collect();
        // Thomas: den_j = diag_j - off_{j-1} cp_{j-1}, cp_j = off_j / den_j,
        // y_j = (r_j - off_{j-1} y_{j-1}) / den_j, x_j = y_j - cp_j x_{j+1}
        let mut cp = vec![0.0; m];
        let mut d = vec![0.0; m];
        let mut a = vec![0.0; m];
        let mut prev_cp = 0.0;
        for j in 0..m {
            let den = if j == 0 {
                diag[0]
            } else {
                diag[j] - off[j - 1] * prev_cp
            };
            d[j] = 1.0 / den;
            if j > 0 {
                a[j] = -off[j - 1] * d[j];
            }
            if j + 1 < m {
                cp[j] = off[j] * d[j];
            }
            prev_cp = cp[j];
        }
        let b: Vec<f64> = cp.iter().map(|c| -c).collect();
        // a_j for j < 0 and b_j for j >= m are zero
        let at = |j: isize| if j < 0 { 0.0 } else { a[j as usize] };
        let dt = |j: isize| if j < 0 { 0.0 } else { d[j as usize] };
        let bt = |j: usize| if j < m { b[j] } else { 0.0 };
        let mut f = MassFactor {
            w0: d.clone(),
            w1: vec![0.0; m],
            w2: vec![0.0; m],
            w3: vec![0.0; m],
            c4: vec![0.0; m],
            v1: vec![0.0; m],
            v2: vec![0.0; m],
            v3: vec![0.0; m],
            e4: vec![0.0; m],
        };
        for j in 0..m {
            let i = j as isize;
            let p1 = at(i);
            let p2 = p1 * at(i - 1);
            let p3 = p2 * at(i - 2);
            f.w1[j] = p1 * dt(i - 1);
            f.w2[j] = p2 * dt(i - 2);
            f.w3[j] = p3 * dt(i - 3);
            f.c4[j] = p3 * at(i - 3);
            let q1 = bt(j);
            let q2 = q1 * bt(j + 1);
            let q3 = q2 * bt(j + 2);
            f.v1[j] = q1;
            f.v2[j] = q2;
            f.v3[j] = q3;
            f.e4[j] = q3 * bt(j + 3);
        }
        f
    }

    /// Number of unknowns.
    fn len(&self) -> usize {
        self.w0.len()
    }

    /// The four-term sum of the forward sweep at unknown j (j >= 3) from `r`.
    #[inline(always)]
    fn fwd_sum<L: Level, T: MulAdd<L>>(w: &[&[f64]; 4], r: &[f64], j: usize) -> T {
        let ld = T::load;
        ld(w[3], j).mul_add(
            ld(r, j - 3),
            ld(w[2], j).mul_add(
                ld(r, j - 2),
                ld(w[1], j).mul_add(ld(r, j - 1), ld(w[0], j) * ld(r, j)),
            ),
        )
    }

    /// The same sum for j < 3 (the terms that reach below unknown 0 dropped).
    #[inline(always)]
    fn fwd_sum_head<L: Level>(&self, r: &[f64], j: usize) -> f64 {
        let mut s = self.w0[j] * r[j];
        if j >= 1 {
            s = fmadd::<L>(self.w1[j], r[j - 1], s);
        }
        if j >= 2 {
            s = fmadd::<L>(self.w2[j], r[j - 2], s);
        }
        s
    }

    /// The four-term sum of the back substitution at unknown j (j + 3 < m) from `y`.
    #[inline(always)]
    fn bwd_sum<L: Level, T: MulAdd<L>>(v: &[&[f64]; 3], y: &[f64], j: usize) -> T {
        let ld = T::load;
        ld(v[2], j).mul_add(
            ld(y, j + 3),
            ld(v[1], j).mul_add(ld(y, j + 2), ld(v[0], j).mul_add(ld(y, j + 1), ld(y, j))),
        )
    }

    /// The coefficient slices, cut to the number of unknowns.
    #[inline(always)]
    fn coeffs(&self) -> ([&[f64]; 4], [&[f64]; 3]) {
        let m = self.len();
        (
            [&self.w0[..m], &self.w1[..m], &self.w2[..m], &self.w3[..m]],
            [&self.v1[..m], &self.v2[..m], &self.v3[..m]],
        )
    }

    /// The same sum for the top three unknowns.
    #[inline(always)]
    fn bwd_sum_top<L: Level>(&self, y: &[f64], j: usize) -> f64 {
        let m = self.len();
        let mut s = y[j];
        if j + 1 < m {
            s = fmadd::<L>(self.v1[j], y[j + 1], s);
        }
        if j + 2 < m {
            s = fmadd::<L>(self.v2[j], y[j + 2], s);
        }
        s
    }

    /// Solve `M_II x = r` for two right-hand sides: `x1`, `x2` receive the solutions of `r1`, `r2`
    /// (at the CPU feature level of the process, see [`crate::cpu`]).
    #[inline]
    pub fn solve2_into(&self, r1: &[f64], r2: &[f64], x1: &mut [f64], x2: &mut [f64]) {
        solve2_into_at_level(self, r1, r2, x1, x2)
    }

    /// [`MassFactor::solve2_into`] at level `L`.
    #[inline(always)]
    fn solve2_into_at<L: Level>(&self, r1: &[f64], r2: &[f64], x1: &mut [f64], x2: &mut [f64]) {
        let m = self.len();
        let (r1, r2, x1, x2) = (&r1[..m], &r2[..m], &mut x1[..m], &mut x2[..m]);
        let (w, v) = self.coeffs();
        // forward sweep: the sums, then the chain four unknowns apart
        for j in 0..m.min(3) {
            x1[j] = self.fwd_sum_head::<L>(r1, j);
            x2[j] = self.fwd_sum_head::<L>(r2, j);
        }
        if m > 3 {
            blocks!(m - 3, |i, T| {
                Self::fwd_sum::<L, T>(&w, r1, i + 3).store(x1, i + 3);
                Self::fwd_sum::<L, T>(&w, r2, i + 3).store(x2, i + 3);
            });
        }
        self.chain_up::<L>(x1, x2);
        // back substitution: the sums (in increasing order, in place: t_j reads y_{j+1..j+3},
        // not yet overwritten), then the chain downwards
        let top = m.saturating_sub(3);
        blocks!(top, |i, T| {
            let (s1, s2) = (
                Self::bwd_sum::<L, T>(&v, x1, i),
                Self::bwd_sum::<L, T>(&v, x2, i),
            );
            s1.store(x1, i);
            s2.store(x2, i);
        });
        for j in top..m {
            x1[j] = self.bwd_sum_top::<L>(x1, j);
            x2[j] = self.bwd_sum_top::<L>(x2, j);
        }
        self.chain_down::<L>(x1, x2);
    }

    /// `y_j = s_j + c4_j y_{j-4}` in place, four unknowns per register.
    #[inline(always)]
    fn chain_up<L: Level>(&self, x1: &mut [f64], x2: &mut [f64]) {
        let m = self.len();
        let full = m - m % 4;
        let c4 = &self.c4[..m];
        let (mut p1, mut p2) = (F64x4::splat(0.0), F64x4::splat(0.0));
        let mut j = 0;
        while j < full {
            let c = F64x4::load(c4, j);
            p1 = MulAdd::<L>::mul_add(c, p1, F64x4::load(x1, j));
            p2 = MulAdd::<L>::mul_add(c, p2, F64x4::load(x2, j));
            p1.store(x1, j);
            p2.store(x2, j);
            j += 4;
        }
        // (below unknown 4, c4 = 0: nothing to add)
        for j in full.max(4)..m {
            x1[j] = fmadd::<L>(c4[j], x1[j - 4], x1[j]);
            x2[j] = fmadd::<L>(c4[j], x2[j - 4], x2[j]);
        }
    }

    /// `x_j = t_j + e4_j x_{j+4}` in place, from the top, four unknowns per register.
    #[inline(always)]
    fn chain_down<L: Level>(&self, x1: &mut [f64], x2: &mut [f64]) {
        let m = self.len();
        let e4 = &self.e4[..m];
        let (mut p1, mut p2) = (F64x4::splat(0.0), F64x4::splat(0.0));
        let mut j = m;
        while j >= 4 {
            j -= 4;
            let c = F64x4::load(e4, j);
            p1 = MulAdd::<L>::mul_add(c, p1, F64x4::load(x1, j));
            p2 = MulAdd::<L>::mul_add(c, p2, F64x4::load(x2, j));
            p1.store(x1, j);
            p2.store(x2, j);
        }
        // (within 4 of the top, e4 = 0: nothing to add)
        for j in (0..j.min(m.saturating_sub(4))).rev() {
            x1[j] = fmadd::<L>(e4[j], x1[j + 4], x1[j]);
            x2[j] = fmadd::<L>(e4[j], x2[j + 4], x2[j]);
        }
    }

    /// [`MassFactor::solve2_into`] in place (bitwise the same result).
    pub fn solve2(&self, r1: &mut [f64], r2: &mut [f64]) {
        solve2_at_level(self, r1, r2)
    }

    /// [`MassFactor::solve2`] at level `L`.
    #[inline(always)]
    fn solve2_at<L: Level>(&self, r1: &mut [f64], r2: &mut [f64]) {
        let m = self.len();
        let (r1, r2) = (&mut r1[..m], &mut r2[..m]);
        let (w, v) = self.coeffs();
        // the forward sums from the top down, so that each reads unchanged r values
        for j in (3..m).rev() {
            r1[j] = Self::fwd_sum::<L, f64>(&w, r1, j);
            r2[j] = Self::fwd_sum::<L, f64>(&w, r2, j);
        }
        for j in (0..m.min(3)).rev() {
            r1[j] = self.fwd_sum_head::<L>(r1, j);
            r2[j] = self.fwd_sum_head::<L>(r2, j);
        }
        self.chain_up::<L>(r1, r2);
        let top = m.saturating_sub(3);
        for j in 0..top {
            r1[j] = Self::bwd_sum::<L, f64>(&v, r1, j);
            r2[j] = Self::bwd_sum::<L, f64>(&v, r2, j);
        }
        for j in top..m {
            r1[j] = self.bwd_sum_top::<L>(r1, j);
            r2[j] = self.bwd_sum_top::<L>(r2, j);
        }
        self.chain_down::<L>(r1, r2);
    }
}

dispatch! {
    /// [`MassFactor::solve2_into`] at the level of the process.
    fn solve2_into_at_level(f: &MassFactor, r1: &[f64], r2: &[f64], x1: &mut [f64], x2: &mut [f64])
        => MassFactor::solve2_into_at
}

dispatch! {
    /// [`MassFactor::solve2`] at the level of the process.
    fn solve2_at_level(f: &MassFactor, r1: &mut [f64], r2: &mut [f64]) => MassFactor::solve2_at
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::{Baseline, X86V3};

    /// `M_II x` for element sizes h.
    fn apply(h: &[f64], x: &[f64]) -> Vec<f64> {
        let m = x.len();
        (0..m)
            .map(|j| {
                let mut r = (h[j] + h[j + 1]) / 3.0 * x[j];
                if j > 0 {
                    r += h[j] / 6.0 * x[j - 1];
                }
                if j + 1 < m {
                    r += h[j + 1] / 6.0 * x[j + 1];
                }
                r
            })
            .collect()
    }

    /// The textbook Thomas algorithm, for comparison.
    fn thomas(h: &[f64], r: &[f64]) -> Vec<f64> {
        let m = r.len();
        let diag: Vec<f64> = (0..m).map(|j| (h[j] + h[j + 1]) / 3.0).collect();
        let off: Vec<f64> = (0..m.saturating_sub(1)).map(|j| h[j + 1] / 6.0).collect();
        let (mut cp, mut y) = (vec![0.0; m], vec![0.0; m]);
        for j in 0..m {
            let (den, rr) = if j == 0 {
                (diag[0], r[0])
            } else {
                (
                    diag[j] - off[j - 1] * cp[j - 1],
                    r[j] - off[j - 1] * y[j - 1],
                )
            };
            if j + 1 < m {
                cp[j] = off[j] / den;
            }
            y[j] = rr / den;
        }
        for j in (0..m.saturating_sub(1)).rev() {
            y[j] -= cp[j] * y[j + 1];
        }
        y
    }

    #[test]
    fn solves_the_mass_system_for_every_size() {
        // every remainder modulo 4 of the unrolled sweeps, uniform and graded meshes
        for m in 1..=23 {
            for graded in [false, true] {
                let h: Vec<f64> = (0..=m)
                    .map(|k| {
                        if graded {
                            0.05 + 0.3 * ((k * 7919) % 13) as f64 / 13.0
                        } else {
                            0.1
                        }
                    })
                    .collect();
                let x: Vec<f64> = (0..m).map(|j| ((j * 37 + 11) % 17) as f64 - 8.5).collect();
                let r = apply(&h, &x);
                let r2: Vec<f64> = r.iter().map(|v| -2.0 * v + 1.0).collect();
                let f = MassFactor::new(&h);
                let (mut x1, mut x2) = (vec![0.0; m], vec![0.0; m]);
                f.solve2_into(&r, &r2, &mut x1, &mut x2);
                let reference = thomas(&h, &r);
                let scale = x.iter().fold(0.0f64, |s, v| s.max(v.abs()));
                for j in 0..m {
                    assert!(
                        (x1[j] - x[j]).abs() <= 1e-14 * scale,
                        "m {m} j {j}: {} vs {}",
                        x1[j],
                        x[j]
                    );
                    assert!((x1[j] - reference[j]).abs() <= 1e-14 * scale, "m {m} j {j}");
                }
                let x2_expect = thomas(&h, &r2);
                for j in 0..m {
                    assert!((x2[j] - x2_expect[j]).abs() <= 1e-14 * (2.0 * scale + 1.0));
                }
                // in place: bitwise the same
                let (mut i1, mut i2) = (r.clone(), r2.clone());
                f.solve2(&mut i1, &mut i2);
                assert_eq!(i1, x1, "m {m}");
                assert_eq!(i2, x2, "m {m}");
                // each CPU feature level (docs/performance.md, "CPU feature levels"), whatever
                // the process runs: as accurate, and in place bitwise the same
                let (mut b1, mut b2) = (vec![0.0; m], vec![0.0; m]);
                f.solve2_into_at::<Baseline>(&r, &r2, &mut b1, &mut b2);
                let (mut v1, mut v2) = (vec![0.0; m], vec![0.0; m]);
                f.solve2_into_at::<X86V3>(&r, &r2, &mut v1, &mut v2);
                for j in 0..m {
                    assert!((b1[j] - reference[j]).abs() <= 1e-14 * scale, "m {m} j {j}");
                    assert!((v1[j] - reference[j]).abs() <= 1e-14 * scale, "m {m} j {j}");
                }
                let (mut i1, mut i2) = (r.clone(), r2.clone());
                f.solve2_at::<Baseline>(&mut i1, &mut i2);
                assert!(i1 == b1 && i2 == b2, "m {m}");
                let (mut i1, mut i2) = (r.clone(), r2.clone());
                f.solve2_at::<X86V3>(&mut i1, &mut i2);
                assert!(i1 == v1 && i2 == v2, "m {m}");
            }
        }
    }
}
