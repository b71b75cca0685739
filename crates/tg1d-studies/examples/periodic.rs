//! An openBF model to its periodic state, with a progress line per cycle and the per-vessel
//! table at the end (docs/validation-networks.md):
//!
//! ```text
//! cargo run --release -p tg1d-studies --example periodic -- MODEL.yaml [TOL_MMHG] [MAX_CYCLES]
//! ```

use std::path::Path;
use tg1d_core::forward::periodic::{run_network_to_periodic_with, PeriodicOptions};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: periodic MODEL.yaml [TOL_MMHG] [MAX_CYCLES]");
        std::process::exit(2);
    };
    let tol: f64 = args.get(2).map_or(1.0, |s| s.parse().expect("TOL_MMHG"));
    let max_cycles: usize = args.get(3).map_or(50, |s| s.parse().expect("MAX_CYCLES"));
    let m = match tg1d_core::openbf::load_model(Path::new(path), None, Some(1)) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let p = &m.problem;
    let nodes: usize = (0..p.network().len())
        .map(|v| p.network().vessel(v).mesh().n_nodes())
        .sum();
    eprintln!(
        "{path}: {} vessels, {nodes} nodes, dt = {:.3e} s, {} steps per cycle of {} s",
        p.network().len(),
        p.dt(),
        m.steps_per_cycle,
        m.period
    );
    let opts = PeriodicOptions {
        tol_mmhg: Some(tol),
        max_cycles,
        ..PeriodicOptions::default()
    };
    let run = run_network_to_periodic_with(p, &opts, &mut |c| {
        eprintln!(
            "cycle {}/{}: max |dP| {:.4} mmHg at '{}' ({:.2} x tol), {:.2} s ({:.1} M node-steps/s)",
            c.cycle,
            c.max_cycles,
            c.dp_max_mmhg,
            c.vessel,
            c.ratio,
            c.seconds,
            (nodes * m.steps_per_cycle) as f64 / c.seconds / 1e6
        );
        true
    });
    match run {
        Ok(run) => {
            let total: f64 = run.report.cycle_seconds.iter().sum();
            println!("{}", run.report.table(Some(15)));
            println!(
                "{} cycles in {total:.1} s ({:.2} s per cycle)",
                run.report.cycles,
                total / run.report.cycles as f64
            );
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
