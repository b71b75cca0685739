//! Anderson acceleration of a fixed-point iteration `x = Phi(x)` (docs/model.md §9, "Anderson
//! acceleration"): from the last pairs `(x_j, f_j = Phi(x_j) - x_j)`, the next iterate
//!
//! ```text
//! x_new = x_k + f_k - sum_j gamma_j (dX_j + dF_j),   dX_j = x_{j+1} - x_j,  dF_j = f_{j+1} - f_j,
//! gamma = argmin || W (f_k - dF gamma) ||_2
//! ```
//!
//! (Anderson's "type II" mixing with unit relaxation; `W` a diagonal weight that puts the
//! components in one unit). On a linear map with a memory that keeps every difference it is
//! GMRES in disguise: exact after as many iterations as the map has distinct eigenvalues, where
//! the plain iteration needs `log(tol) / log(rho)`; a window of a few differences is slower than
//! GMRES but still takes the slow modes out. The least squares are solved by modified Gram–Schmidt
//! with the differences that add no new direction (relative norm below `DROP`) left out, so the
//! step is deterministic and never divides by a vanishing pivot.

use std::collections::VecDeque;

/// A difference whose component orthogonal to the earlier ones is below this fraction of its
/// norm adds no direction: it is left out of the least squares.
const DROP: f64 = 1e-10;

/// The last `m + 1` pairs of a fixed-point iteration and their mixing.
#[derive(Clone, Debug)]
pub(crate) struct Anderson {
    m: usize,
    w: Vec<f64>,
    xs: VecDeque<Vec<f64>>,
    fs: VecDeque<Vec<f64>>,
}

impl Anderson {
    /// Memory `m >= 1` (differences kept), weights `w` (one per component, > 0).
    pub(crate) fn new(m: usize, w: Vec<f64>) -> Anderson {
        Anderson {
            m: m.max(1),
            w,
            xs: VecDeque::new(),
            fs: VecDeque::new(),
        }
    }

    /// Pairs held.
    pub(crate) fn len(&self) -> usize {
        self.xs.len()
    }

    /// Add the pair `(x, f = Phi(x) - x)`, forgetting the oldest beyond `m + 1`.
    pub(crate) fn push(&mut self, x: Vec<f64>, f: Vec<f64>) {
        debug_assert_eq!(x.len(), self.w.len());
        debug_assert_eq!(f.len(), self.w.len());
        self.xs.push_back(x);
        self.fs.push_back(f);
        while self.xs.len() > self.m + 1 {
            self.xs.pop_front();
            self.fs.pop_front();
        }
    }

    /// Forget every pair but the last (a restart after a step that did not help).
    pub(crate) fn keep_last(&mut self) {
        while self.xs.len() > 1 {
            self.xs.pop_front();
            self.fs.pop_front();
        }
    }

    /// The weighted norm `|| W f ||_2` of the last pair's residual (0 without pairs).
    pub(crate) fn last_norm(&self) -> f64 {
        self.fs.back().map_or(0.0, |f| weighted_norm(&self.w, f))
    }

    /// The weighted norm of the residual of the pair before the last (None with fewer than two).
    pub(crate) fn previous_norm(&self) -> Option<f64> {
        let n = self.fs.len();
        (n >= 2).then(|| weighted_norm(&self.w, &self.fs[n - 2]))
    }

    /// The next iterate from the pairs held (with one pair: the plain step `x + f`).
    pub(crate) fn next(&self) -> Vec<f64> {
        let xs: Vec<&[f64]> = self.xs.iter().map(|v| v.as_slice()).collect();
        let fs: Vec<&[f64]> = self.fs.iter().map(|v| v.as_slice()).collect();
        mix(&xs, &fs, &self.w)
    }
}

/// `|| W f ||_2`.
pub(crate) fn weighted_norm(w: &[f64], f: &[f64]) -> f64 {
    w.iter()
        .zip(f)
        .map(|(w, f)| (w * f) * (w * f))
        .sum::<f64>()
        .sqrt()
}

/// The Anderson iterate from the pairs `(xs[j], fs[j])`, oldest first (see the module docs).
/// One pair gives the plain step `x + f`.
pub(crate) fn mix(xs: &[&[f64]], fs: &[&[f64]], w: &[f64]) -> Vec<f64> {
    let k = xs.len() - 1;
    let n = w.len();
    let dx: Vec<Vec<f64>> = (0..k)
        .map(|j| (0..n).map(|i| xs[j + 1][i] - xs[j][i]).collect())
        .collect();
    let df: Vec<Vec<f64>> = (0..k)
        .map(|j| (0..n).map(|i| fs[j + 1][i] - fs[j][i]).collect())
        .collect();
    Differences::new(dx, df, w).mix(xs[k], fs[k])
}

/// Difference pairs `(dX_j, dF_j)` of a fixed-point map and the weighted QR factors of the
/// `dF_j`: the least squares of Anderson's mix. (Pooling the pairs of several right-hand sides
/// of one affine map, `dF = (M - I) dX` for each, was tried for the tangents through the periodic
/// state: on a test map it brought twelve right-hand sides to 7e-10 in 6 sweeps, where each alone
/// took 30 to 1e-10, then diverged
/// once pairs of converged iterates, made of round-off, entered the pool; not used.)
pub(crate) struct Differences {
    dx: Vec<Vec<f64>>,
    df: Vec<Vec<f64>>,
    /// orthonormal columns (modified Gram–Schmidt of `W dF_j` over the kept pairs)
    q: Vec<Vec<f64>>,
    /// `R` (upper triangular, over the kept pairs)
    r: Vec<Vec<f64>>,
    /// the pairs kept (those that add a direction)
    kept: Vec<usize>,
    w: Vec<f64>,
}

impl Differences {
    /// Factor the pairs (weights `w`).
    pub(crate) fn new(dx: Vec<Vec<f64>>, df: Vec<Vec<f64>>, w: &[f64]) -> Differences {
        let k = df.len();
        let n = w.len();
        let mut q: Vec<Vec<f64>> = Vec::with_capacity(k);
        let mut r = vec![vec![0.0; k]; k];
        let mut kept: Vec<usize> = Vec::with_capacity(k);
        for (j, dfj) in df.iter().enumerate() {
            let mut v: Vec<f64> = (0..n).map(|i| w[i] * dfj[i]).collect();
            let norm0 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !(norm0 > 0.0) || !norm0.is_finite() {
                continue;
            }
            let col = kept.len();
            for (c, qc) in q.iter().enumerate() {
                let d = dot(qc, &v);
                r[c][col] = d;
                for (vi, qi) in v.iter_mut().zip(qc) {
                    *vi -= d * qi;
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm <= DROP * norm0 {
                for row in r.iter_mut() {
                    row[col] = 0.0;
                }
                continue;
            }
            r[q.len()][col] = norm;
            for vi in v.iter_mut() {
                *vi /= norm;
            }
            q.push(v);
            kept.push(j);
        }
        Differences {
            dx,
            df,
            q,
            r,
            kept,
            w: w.to_vec(),
        }
    }

    /// The mixed iterate from `(x, f = Phi(x) - x)`: `x + f - sum_j gamma_j (dX_j + dF_j)`,
    /// `gamma = argmin || W (f - dF gamma) ||` (no pair: the plain step).
    pub(crate) fn mix(&self, x: &[f64], f: &[f64]) -> Vec<f64> {
        let n = self.w.len();
        let mut out: Vec<f64> = x.iter().zip(f).map(|(x, f)| x + f).collect();
        let p = self.kept.len();
        if p == 0 {
            return out;
        }
        let wf: Vec<f64> = (0..n).map(|i| self.w[i] * f[i]).collect();
        let mut g: Vec<f64> = self.q.iter().map(|qc| dot(qc, &wf)).collect();
        for c in (0..p).rev() {
            let mut s = g[c];
            for d in c + 1..p {
                s -= self.r[c][d] * g[d];
            }
            g[c] = s / self.r[c][c];
        }
        for (c, &j) in self.kept.iter().enumerate() {
            let gj = g[c];
            for i in 0..n {
                out[i] -= gj * (self.dx[j][i] + self.df[j][i]);
            }
        }
        out
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `x -> M x + b` with `M = V diag(lambda) V^T` for an orthonormal `V` (a Householder
    /// reflection), and the fixed point `x* = (I - M)^{-1} b`.
    struct Linear {
        v: Vec<f64>,
        lam: Vec<f64>,
        b: Vec<f64>,
    }

    impl Linear {
        fn new(lam: Vec<f64>) -> Linear {
            let n = lam.len();
            let mut v: Vec<f64> = (0..n).map(|i| ((i * 7 + 3) % 11) as f64 - 5.0).collect();
            let nv = dot(&v, &v).sqrt();
            v.iter_mut().for_each(|x| *x /= nv);
            let b = (0..n).map(|i| (i as f64 * 0.37).sin() + 0.5).collect();
            Linear { v, lam, b }
        }
        /// H x with H = I - 2 v v^T (orthonormal, its own inverse)
        fn h(&self, x: &[f64]) -> Vec<f64> {
            let d = 2.0 * dot(&self.v, x);
            x.iter().zip(&self.v).map(|(x, v)| x - d * v).collect()
        }
        fn phi(&self, x: &[f64]) -> Vec<f64> {
            let y = self.h(x);
            let y: Vec<f64> = y.iter().zip(&self.lam).map(|(y, l)| y * l).collect();
            self.h(&y).iter().zip(&self.b).map(|(y, b)| y + b).collect()
        }
        fn fixed_point(&self) -> Vec<f64> {
            let y = self.h(&self.b);
            let y: Vec<f64> = y
                .iter()
                .zip(&self.lam)
                .map(|(y, l)| y / (1.0 - l))
                .collect();
            self.h(&y)
        }
    }

    fn err(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    /// Iterations of `phi` from 0 until the error is below `tol` (at most `cap`).
    fn iterations(lin: &Linear, m: Option<usize>, tol: f64, cap: usize) -> usize {
        let n = lin.lam.len();
        let star = lin.fixed_point();
        let mut acc = m.map(|m| Anderson::new(m, vec![1.0; n]));
        let mut x = vec![0.0; n];
        for it in 1..=cap {
            let y = lin.phi(&x);
            let f: Vec<f64> = y.iter().zip(&x).map(|(y, x)| y - x).collect();
            x = match &mut acc {
                None => y,
                Some(a) => {
                    a.push(x, f);
                    a.next()
                }
            };
            if err(&x, &star) < tol {
                return it;
            }
        }
        cap
    }

    #[test]
    fn a_contraction_with_three_slow_modes_is_solved_in_few_iterations() {
        // three eigenvalues near 1 (the slow modes), the rest small
        let n = 40;
        let lam: Vec<f64> = (0..n)
            .map(|i| match i {
                0 => 0.95,
                1 => 0.9,
                2 => 0.8,
                _ => 0.01 * (i % 5) as f64,
            })
            .collect();
        let lin = Linear::new(lam);
        let plain = iterations(&lin, None, 1e-10, 2000);
        // plain: log(1e-10 / |x*|) / log(0.95), about 450
        assert!(plain > 400, "plain {plain}");
        // memory for every difference: GMRES, exact after as many iterations as M has distinct
        // eigenvalues (8 here), one more for the first plain step
        let full = iterations(&lin, Some(20), 1e-10, 2000);
        assert!(
            full <= 9,
            "Anderson with full memory took {full} iterations"
        );
        // a window of 4 differences (measured 22): still more than 15 times fewer than plain
        let and = iterations(&lin, Some(4), 1e-10, 2000);
        assert!(
            15 * and <= plain,
            "Anderson(4) took {and} iterations (plain {plain})"
        );
    }

    #[test]
    fn one_pair_is_the_plain_step_and_a_repeated_difference_is_left_out() {
        let w = vec![1.0, 2.0, 0.5];
        let x0 = [1.0, 2.0, 3.0];
        let f0 = [0.1, -0.2, 0.3];
        assert_eq!(mix(&[&x0], &[&f0], &w), vec![1.1, 1.8, 3.3]);
        // two equal residuals: dF = 0 adds nothing, the step is plain from the last pair
        let x1 = [1.5, 2.5, 3.5];
        assert_eq!(mix(&[&x0, &x1], &[&f0, &f0], &w), vec![1.6, 2.3, 3.8]);
    }

    #[test]
    fn the_coefficients_solve_the_weighted_least_squares() {
        // with two differences in R^5 the mixed residual f_k - dF gamma is W-orthogonal to dF
        let w = [1.0, 3.0, 0.5, 2.0, 1.5];
        let xs: Vec<Vec<f64>> = (0..3)
            .map(|j| (0..5).map(|i| ((i + 2 * j) as f64).cos()).collect())
            .collect();
        let fs: Vec<Vec<f64>> = (0..3)
            .map(|j| (0..5).map(|i| ((3 * i + j) as f64 * 0.7).sin()).collect())
            .collect();
        let xr: Vec<&[f64]> = xs.iter().map(|v| v.as_slice()).collect();
        let fr: Vec<&[f64]> = fs.iter().map(|v| v.as_slice()).collect();
        let out = mix(&xr, &fr, &w);
        // recover gamma from out: out = x2 + f2 - G1 g1 - G2 g2 with G_j = dX_j + dF_j; solve
        // through the residual instead: r = f2 - dF gamma is W^2-orthogonal to each dF_j
        let df = |j: usize| -> Vec<f64> { (0..5).map(|i| fs[j + 1][i] - fs[j][i]).collect() };
        let g = |j: usize| -> Vec<f64> {
            (0..5)
                .map(|i| (xs[j + 1][i] - xs[j][i]) + (fs[j + 1][i] - fs[j][i]))
                .collect()
        };
        // find gamma by least squares on out - (x2 + f2) = -(G gamma) (G has full column rank)
        let d: Vec<f64> = (0..5).map(|i| xs[2][i] + fs[2][i] - out[i]).collect();
        let (g0, g1) = (g(0), g(1));
        let a = [
            [dot(&g0, &g0), dot(&g0, &g1)],
            [dot(&g1, &g0), dot(&g1, &g1)],
        ];
        let rhs = [dot(&g0, &d), dot(&g1, &d)];
        let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        let gam = [
            (rhs[0] * a[1][1] - rhs[1] * a[0][1]) / det,
            (a[0][0] * rhs[1] - a[1][0] * rhs[0]) / det,
        ];
        let (d0, d1) = (df(0), df(1));
        let res: Vec<f64> = (0..5)
            .map(|i| fs[2][i] - gam[0] * d0[i] - gam[1] * d1[i])
            .collect();
        for dj in [&d0, &d1] {
            let o: f64 = (0..5).map(|i| w[i] * w[i] * res[i] * dj[i]).sum();
            assert!(o.abs() < 1e-12, "not orthogonal: {o}");
        }
    }
}
