//! A tube's gradient (or forward) in a loop, for a profiler:
//! `cargo run --release -p tg1d-benches --bin prof1024 -- [gradient|forward] REPS [N STEPS]`
//! (default N = 1024, 2000 steps).
use tg1d_benches::{tube, tube_obs};
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let what = args.first().cloned().unwrap_or_else(|| "gradient".into());
    let num = |i: usize, d: usize| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (reps, n, steps) = (num(1, 20), num(2, 1024), num(3, 2000));
    let p = tube(n, steps);
    let o = tube_obs(&p);
    for _ in 0..reps {
        if what == "forward" {
            std::hint::black_box(tg1d_core::adjoint::misfit(&p, &o).unwrap());
        } else {
            std::hint::black_box(tg1d_core::adjoint::gradient(&p, &o, None).unwrap());
        }
    }
}
