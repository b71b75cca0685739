//! Many independent estimations (patients, noise seeds, samplings) in parallel on all cores.
//! Each estimation is deterministic and independent of the others, so the results are
//! bit-identical to the serial ones, whatever the number of threads.

use super::estimate::{estimate, Bounds, EstimateOptions, EstimateResult};
use crate::error::{Result, Tg1dError};
use crate::model::Problem;
use crate::observe::Observations;
use rayon::prelude::*;

/// The most threads a batch may ask for (each runs a whole estimation and holds its state
/// history; more threads than cores only add memory).
pub const MAX_THREADS: usize = 256;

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

/// `threads` checked: at least 1, at most [`MAX_THREADS`] (None: all cores).
pub fn check_threads(threads: Option<usize>) -> Result<()> {
    match threads {
        Some(0) => Err(Tg1dError::input(
            "threads",
            "must be at least 1 (or None for all cores)",
        )),
        Some(t) if t > MAX_THREADS => Err(Tg1dError::input(
            "threads",
            format!(
                "{t} exceeds the limit of {MAX_THREADS} threads -- give at most {MAX_THREADS} (None: one per core)"
            ),
        )),
        _ => Ok(()),
    }
}

/// Run every item, on `threads` threads (None: all cores; 1: serial, in order: the global
/// scan of each estimation, which otherwise runs its forward runs on all cores, too), each with
/// `opts`.
///
/// # Errors
///
/// `threads` is 0 or more than [`MAX_THREADS`] (checked before any thread starts). An item's
/// own failure is its entry in the list.
pub fn estimate_batch(
    items: &[BatchItem],
    opts: &EstimateOptions,
    threads: Option<usize>,
) -> Result<Vec<Result<EstimateResult>>> {
    estimate_batch_with(items, &|_| opts, threads)
}

/// [`estimate_batch`] with options per item: `opts(k)` for item `k` (e.g. the memory budget of
/// each item's problem).
pub fn estimate_batch_with<'a>(
    items: &[BatchItem],
    opts: &(dyn Fn(usize) -> &'a EstimateOptions + Sync),
    threads: Option<usize>,
) -> Result<Vec<Result<EstimateResult>>> {
    check_threads(threads)?;
    let hook = crate::interrupt::current();
    let run = crate::interrupt::handed_on(&hook, |(k, it): (usize, &BatchItem)| {
        // after a stop, the items not started yet do not start
        crate::interrupt::check()?;
        estimate(
            &it.problem,
            &it.obs,
            &it.bounds,
            it.x0.clone(),
            opts(k),
            None,
        )
    });
    Ok(crate::interrupt::parallel(|| match threads {
        Some(1) => match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
            Ok(pool) => pool.install(|| items.iter().enumerate().map(run).collect()),
            Err(_) => items.iter().enumerate().map(run).collect(),
        },
        Some(t) => match rayon::ThreadPoolBuilder::new().num_threads(t).build() {
            Ok(pool) => pool.install(|| items.par_iter().enumerate().map(run).collect()),
            Err(_) => items.iter().enumerate().map(run).collect(),
        },
        None => items.par_iter().enumerate().map(run).collect(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn too_many_threads_is_an_error_naming_the_limit() {
        let e = estimate_batch(&[], &EstimateOptions::default(), Some(100_000)).unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("threads") && m.contains("256") && m.contains("100000"),
            "{m}"
        );
        assert!(estimate_batch(&[], &EstimateOptions::default(), Some(0)).is_err());
        assert!(
            estimate_batch(&[], &EstimateOptions::default(), Some(MAX_THREADS))
                .unwrap()
                .is_empty()
        );
    }
}
