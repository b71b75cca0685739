//! Many independent estimations (patients, noise seeds, samplings) in parallel on all cores.
//! Each estimation is deterministic and independent of the others, so the results are
//! bit-identical to the serial ones, whatever the number of threads.

use super::estimate::{estimate, Bounds, EstimateOptions, EstimateResult};
use crate::error::Result;
use crate::model::Problem;
use crate::observe::Observations;
use rayon::prelude::*;

/// One estimation of a batch.
#[derive(Clone, Debug)]
pub struct BatchItem {
    /// the problem (with the start values, unless `x0`)
    pub problem: Problem,
    /// its data
    pub obs: Observations,
    /// parameters and bounds
    pub bounds: Vec<Bounds>,
    /// start (None: the values in `problem`)
    pub x0: Option<Vec<f64>>,
}

/// Run every item, on `threads` threads (None: all cores; 1: serial, in order: the global
/// scan of each estimation, which otherwise runs its forward runs on all cores, too).
pub fn estimate_batch(
    items: &[BatchItem],
    opts: &EstimateOptions,
    threads: Option<usize>,
) -> Vec<Result<EstimateResult>> {
    let run =
        |it: &BatchItem| estimate(&it.problem, &it.obs, &it.bounds, it.x0.clone(), opts, None);
    match threads {
        Some(1) => match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
            Ok(pool) => pool.install(|| items.iter().map(run).collect()),
            Err(_) => items.iter().map(run).collect(),
        },
        Some(t) => match rayon::ThreadPoolBuilder::new().num_threads(t).build() {
            Ok(pool) => pool.install(|| items.par_iter().map(run).collect()),
            Err(_) => items.iter().map(run).collect(),
        },
        None => items.par_iter().map(run).collect(),
    }
}
