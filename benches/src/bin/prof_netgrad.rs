//! A profiler driver: `REPS` gradients (every input) of the aortic bifurcation, 2000 steps:
//! `perf record target/release/prof_netgrad REPS [forward | nobeta1]` (`nobeta1`: every input
//! but the beta1 adjoints).
use tg1d_benches::{net_bifurcation, net_obs};
use tg1d_core::adjoint::{gradient_network_beta1, misfit_network};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let reps: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let p = net_bifurcation(2000);
    let o = net_obs(&p);
    let o: Vec<_> = o.iter().map(|(v, o)| (*v, o)).collect();
    let forward_only = a.get(2).map(String::as_str) == Some("forward");
    let mask = vec![a.get(2).map(String::as_str) != Some("nobeta1"); p.network().len()];
    for _ in 0..reps {
        if forward_only {
            std::hint::black_box(misfit_network(&p, &o).unwrap());
        } else {
            std::hint::black_box(gradient_network_beta1(&p, &o, None, &mask).unwrap());
        }
    }
}
