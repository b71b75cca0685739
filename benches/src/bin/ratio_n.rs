//! Gradient / forward ratio of the tube problem for several node counts (min of interleaved
//! runs): `cargo run --release -p tg1d-benches --bin ratio_n -- N1 N2 ...` (`STEPS=k` for k
//! steps instead of 2000).
use std::hint::black_box;
use std::time::Instant;
use tg1d_benches::{tube, tube_obs};
use tg1d_core::adjoint::{gradient, misfit};
fn main() {
    let steps: usize = std::env::var("STEPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    for n in std::env::args()
        .skip(1)
        .filter_map(|s| s.parse::<usize>().ok())
    {
        let p = tube(n, steps);
        let o = tube_obs(&p);
        let (mut tf, mut tg) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..(20000 / n).clamp(5, 60) {
            let t0 = Instant::now();
            black_box(misfit(&p, &o).unwrap());
            tf = tf.min(t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            black_box(gradient(&p, &o, None).unwrap());
            tg = tg.min(t0.elapsed().as_secs_f64());
        }
        println!(
            "N = {n:5}: forward {:7.2} ns/node-step, gradient {:7.2} ns/node-step, {:.2} forwards",
            tf / (steps as f64 * (n + 1) as f64) * 1e9,
            tg / (steps as f64 * (n + 1) as f64) * 1e9,
            tg / tf
        );
    }
}
