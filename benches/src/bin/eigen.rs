//! The identifiability analysis's dense symmetric eigen-decomposition (nalgebra) at 100-300
//! components, against the tangent runs the analysis needs (one per component): is the
//! decomposition worth a faster library?
//!
//!     cargo run --release -p tg1d-benches --bin eigen
use nalgebra::{DMatrix, SymmetricEigen};
use std::time::Instant;

fn main() {
    for p in [100usize, 200, 300] {
        // a symmetric positive semi-definite matrix of rank p/2 plus a small ridge
        let s = DMatrix::<f64>::from_fn(p, p / 2, |i, j| {
            ((i * 31 + j * 17) % 97) as f64 / 97.0 - 0.5
        });
        let h = &s * s.transpose() + DMatrix::<f64>::identity(p, p) * 1e-9;
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let t0 = Instant::now();
            let e = SymmetricEigen::new(h.clone());
            std::hint::black_box(e.eigenvalues[0]);
            best = best.min(t0.elapsed().as_secs_f64());
        }
        println!("p = {p}: nalgebra SymmetricEigen {:.1} ms", best * 1e3);
    }
}
