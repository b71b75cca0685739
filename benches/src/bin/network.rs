//! Networks against one vessel of the same total size, measured in one process (interleaved
//! runs, the minimum of each kept: robust to the other jobs of a shared machine):
//!
//! - forward node-steps per second of the aortic bifurcation (three vessels, 1 mm elements) and
//!   of a 20-vessel binary tree, each against one vessel with as many nodes;
//! - gradient / forward (J and dJ with respect to every input of every vessel, and every input
//!   but `beta1`, whose adjoint costs a logarithm per node and step) on the bifurcation.
//!
//!     cargo run --release -p tg1d-benches --bin network [-- REPS]

use std::hint::black_box;
use std::io::Write;
use std::time::Instant;
use tg1d_benches::{net_bifurcation, net_node_steps, net_obs, net_single, net_tree};
use tg1d_core::adjoint::{gradient_network_beta1, misfit_network};
use tg1d_core::network::NetProblem;

fn time(f: &dyn Fn()) -> f64 {
    let t0 = Instant::now();
    f();
    t0.elapsed().as_secs_f64()
}

/// Minimum forward times of a network and of one vessel of the same size, interleaved.
fn versus(name: &str, net: &NetProblem, one: &NetProblem, reps: usize) {
    let (on, oo) = (net_obs(net), net_obs(one));
    let on: Vec<_> = on.iter().map(|(v, o)| (*v, o)).collect();
    let oo: Vec<_> = oo.iter().map(|(v, o)| (*v, o)).collect();
    let (mut tn, mut to) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..reps {
        tn = tn.min(time(&|| {
            black_box(misfit_network(net, &on).unwrap());
        }));
        to = to.min(time(&|| {
            black_box(misfit_network(one, &oo).unwrap());
        }));
    }
    let (rn, ro) = (
        net_node_steps(net) / tn * 1e-6,
        net_node_steps(one) / to * 1e-6,
    );
    let _ = writeln!(
        std::io::stdout(),
        "{name:<34} network {rn:6.1} M node-steps/s, one vessel of {:5} nodes {ro:6.1} M: network / vessel = {:.3}",
        net_node_steps(one) as usize / one.n_steps(),
        rn / ro
    );
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    let steps = 2000;
    let b = net_bifurcation(steps);
    versus(
        "bifurcation (3 vessels, 259 nodes)",
        &b,
        &net_single(258, steps),
        reps,
    );
    let t = net_tree(49, steps);
    versus(
        "binary tree (20 vessels, 1000 nodes)",
        &t,
        &net_single(999, steps),
        reps.div_ceil(3),
    );
    if std::env::var("SIZES").is_ok() {
        for n_el in [19usize, 99, 149] {
            let t = net_tree(n_el, steps);
            let n = 20 * (n_el + 1);
            versus(
                &format!("binary tree (20 x {} nodes)", n_el + 1),
                &t,
                &net_single(n - 1, steps),
                reps.div_ceil(3),
            );
        }
    }
    // gradient / forward on the bifurcation, and on one vessel of its size
    ratio("bifurcation gradient (every input)", &b, reps, true);
    ratio("bifurcation gradient (all but beta1)", &b, reps, false);
    ratio(
        "one vessel of 259 nodes, gradient",
        &net_single(258, steps),
        reps,
        true,
    );
    ratio(
        "one vessel of 259 nodes (all but beta1)",
        &net_single(258, steps),
        reps,
        false,
    );
}

/// Gradient / forward; `beta1`: with the beta1 adjoints (a logarithm per node and step).
fn ratio(name: &str, p: &NetProblem, reps: usize, beta1: bool) {
    let mask = vec![beta1; p.network().len()];
    let o = net_obs(p);
    let o: Vec<_> = o.iter().map(|(v, o)| (*v, o)).collect();
    let (mut tf, mut tg) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..reps {
        tf = tf.min(time(&|| {
            black_box(misfit_network(p, &o).unwrap());
        }));
        tg = tg.min(time(&|| {
            black_box(gradient_network_beta1(p, &o, None, &mask).unwrap());
        }));
    }
    let _ = writeln!(
        std::io::stdout(),
        "{name:<36} forward {:7.3} ms, gradient {:7.3} ms = {:.2} forwards",
        tf * 1e3,
        tg * 1e3,
        tg / tf
    );
}
