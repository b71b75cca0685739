//! Run the docs/model.md §7 forward (or gradient) many times, for a profiler; `ratio` interleaves the
//! two and prints the minimum of each over the repetitions (robust to a noisy machine).
use tg1d_core::reference::*;
use tg1d_studies::study::*;
fn main() {
    let what = std::env::args().nth(1).unwrap_or_else(|| "forward".into());
    let reps: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let truth = truth_data(&TruthOptions::default()).unwrap();
    let p = estimation_problem(&truth, 2.2e5).unwrap();
    let o = observations(&truth, SAMPLINGS[0], None).unwrap();
    let node_steps = (p.vessel().mesh().n_nodes() * p.n_steps()) as f64;
    let time = |f: &dyn Fn()| {
        let t0 = std::time::Instant::now();
        f();
        t0.elapsed().as_secs_f64()
    };
    let fwd = || {
        std::hint::black_box(tg1d_core::adjoint::misfit(&p, &o).unwrap());
    };
    let grad = || {
        std::hint::black_box(tg1d_core::adjoint::gradient(&p, &o, None).unwrap());
    };
    match what.as_str() {
        "ratio" => {
            let (mut tf, mut tg) = (f64::INFINITY, f64::INFINITY);
            for _ in 0..reps {
                tf = tf.min(time(&fwd));
                tg = tg.min(time(&grad));
            }
            println!(
                "forward {tf:.3e} s ({:.1} M node-steps/s), gradient {tg:.3e} s: {:.2} forwards (minimum of {reps})",
                node_steps / tf * 1e-6,
                tg / tf
            );
        }
        _ => {
            let f: &dyn Fn() = if what == "forward" { &fwd } else { &grad };
            let el = (0..reps).map(|_| time(f)).sum::<f64>() / reps as f64;
            println!(
                "{what}: {el:.3e} s per run, {:.3e} s per node-step",
                el / node_steps
            );
        }
    }
}
