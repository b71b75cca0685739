//! The cost of the visco-elastic (Kelvin–Voigt) step (docs/model.md §14): forward and gradient of
//! a problem with a coefficient at every node against the same problem with elastic walls,
//! measured in one process (interleaved runs, the minimum of each kept).
//!
//!     cargo run --release -p tg1d-benches --bin visco [-- REPS]

use std::hint::black_box;
use std::io::Write;
use std::time::Instant;
use tg1d_benches::{net_bifurcation, net_obs, net_single, net_tree, with_viscous_walls};
use tg1d_core::adjoint::{gradient_network_beta1, misfit_network};
use tg1d_core::network::NetProblem;

fn time(f: &dyn Fn()) -> f64 {
    let t0 = Instant::now();
    f();
    t0.elapsed().as_secs_f64()
}

/// Minimum forward and gradient (all inputs but `beta1`) times of `p`.
fn times(p: &NetProblem) -> [f64; 2] {
    let o = net_obs(p);
    let o: Vec<_> = o.iter().map(|(v, o)| (*v, o)).collect();
    let mask = vec![false; p.network().len()];
    [
        time(&|| {
            black_box(misfit_network(p, &o).unwrap());
        }),
        time(&|| {
            black_box(gradient_network_beta1(p, &o, None, &mask).unwrap());
        }),
    ]
}

fn versus(name: &str, elastic: &NetProblem, reps: usize) {
    let viscous = with_viscous_walls(elastic, 500.0);
    let (mut te, mut tv) = ([f64::INFINITY; 2], [f64::INFINITY; 2]);
    for _ in 0..reps {
        let (a, b) = (times(elastic), times(&viscous));
        for k in 0..2 {
            te[k] = te[k].min(a[k]);
            tv[k] = tv[k].min(b[k]);
        }
    }
    let _ = writeln!(
        std::io::stdout(),
        "{name:<36} forward {:7.2} ms elastic, {:7.2} ms visco-elastic = {:.3}; gradient {:7.2} ms, {:7.2} ms = {:.3}",
        te[0] * 1e3,
        tv[0] * 1e3,
        tv[0] / te[0],
        te[1] * 1e3,
        tv[1] * 1e3,
        tv[1] / te[1]
    );
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(15);
    let steps = 2000;
    versus("one vessel of 1024 nodes", &net_single(1023, steps), reps);
    versus(
        "bifurcation (3 vessels, 259 nodes)",
        &net_bifurcation(steps),
        reps,
    );
    versus(
        "binary tree (20 vessels, 1000 nodes)",
        &net_tree(49, steps),
        reps.div_ceil(3),
    );
}
