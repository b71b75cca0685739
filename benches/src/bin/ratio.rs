//! Gradient cost in forward runs, measured in one process: forward (J alone) and gradient
//! (J and dJ with respect to every input) run interleaved `reps` times, and the minimum of
//! each is kept (robust to the other jobs of a shared machine). Prints one line per problem.
//!
//!     cargo run --release -p tg1d-benches --bin ratio [-- REPS]

use std::hint::black_box;
use std::io::Write;
use std::time::Instant;
use tg1d_benches::{spec7, truth, tube, tube_obs};
use tg1d_core::adjoint::{gradient, misfit};
use tg1d_core::model::Problem;
use tg1d_core::observe::Observations;

fn time(f: &dyn Fn()) -> f64 {
    let t0 = Instant::now();
    f();
    t0.elapsed().as_secs_f64()
}

fn measure(name: &str, p: &Problem, o: &Observations, reps: usize) {
    let fwd = || {
        black_box(misfit(p, o).unwrap());
    };
    let grad = || {
        black_box(gradient(p, o, None).unwrap());
    };
    let (mut tf, mut tg) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..reps {
        tf = tf.min(time(&fwd));
        tg = tg.min(time(&grad));
    }
    let node_steps = (p.vessel().mesh().n_nodes() * p.n_steps()) as f64;
    // (a closed pipe, as with `| head`, ends the output quietly)
    let _ = writeln!(
        std::io::stdout(),
        "{name:<28} forward {:8.3} ms ({:6.1} M node-steps/s)   gradient {:8.3} ms = {:.2} forwards",
        tf * 1e3,
        node_steps / tf * 1e-6,
        tg * 1e3,
        tg / tf
    );
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let t = truth();
    let (p, o) = spec7(&t);
    measure("SPEC §7 (N = 128, 990)", &p, &o, reps);
    let p = tube(1024, 2000);
    let o = tube_obs(&p);
    measure("tube (N = 1024, 2000)", &p, &o, reps.div_ceil(10).max(5));
}
