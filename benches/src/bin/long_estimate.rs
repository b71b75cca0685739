//! An estimation of beta on a long run (a tube of N = 128 over 100 000 steps, the length of a
//! cardiac cycle at dt = 1e-5: 200 MiB of snapshots), timed against one forward run: what an
//! evaluation (forward sweep, snapshots kept) and a gradient cost inside `estimate`.
//! `cargo run --release -p tg1d-benches --bin long_estimate [-- STEPS]`
use std::time::Instant;
use tg1d_benches::{tube, tube_obs};
use tg1d_core::adjoint::misfit;
use tg1d_core::optim::{estimate, Bounds, EstimateOptions, GlobalSearch};
use tg1d_core::params::Param;
use tg1d_core::reference::BETA_TRUE;

fn main() {
    let steps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let p = tube(128, steps);
    let o = tube_obs(&p);
    let mut tf = f64::INFINITY;
    for _ in 0..3 {
        let t0 = Instant::now();
        std::hint::black_box(misfit(&p, &o).unwrap());
        tf = tf.min(t0.elapsed().as_secs_f64());
    }
    let start_vessel =
        tg1d_core::model::Vessel::builder(p.vessel().mesh().clone(), p.vessel().a0().to_vec())
            .beta(BETA_TRUE * 1.3)
            .alpha(p.vessel().alpha())
            .friction(p.vessel().kr())
            .density(p.vessel().rho())
            .external_pressure(p.vessel().pext())
            .build()
            .unwrap();
    let start = p.clone().with_vessel(start_vessel).unwrap();
    let opts = EstimateOptions {
        max_iter: 6,
        global_search: GlobalSearch::Off,
        ..EstimateOptions::default()
    };
    let bounds = [Bounds {
        param: Param::Beta,
        lo: vec![1e4],
        hi: vec![2e6],
    }];
    let t0 = Instant::now();
    let r = estimate(&start, &o, &bounds, None, &opts, None).unwrap();
    let te = t0.elapsed().as_secs_f64();
    println!(
        "N = 128, {steps} steps: forward {:.1} ms; estimate {:.3} s for {} evaluations and {} gradients = {:.2} forwards per (evaluation + gradient)",
        tf * 1e3,
        te,
        r.nfev,
        r.njev,
        te / tf / r.nfev.max(r.njev) as f64
    );
}
