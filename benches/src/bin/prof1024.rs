//! The N = 1024 tube's gradient in a loop, for a profiler:
//! `cargo run --release -p tg1d-benches --bin prof1024 -- [gradient|forward] REPS`.
use tg1d_benches::{tube, tube_obs};
fn main() {
    let what = std::env::args().nth(1).unwrap_or_else(|| "gradient".into());
    let reps: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let p = tube(1024, 2000);
    let o = tube_obs(&p);
    for _ in 0..reps {
        if what == "forward" {
            std::hint::black_box(tg1d_core::adjoint::misfit(&p, &o).unwrap());
        } else {
            std::hint::black_box(tg1d_core::adjoint::gradient(&p, &o, None).unwrap());
        }
    }
}
