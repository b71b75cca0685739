//! Many independent estimations (patients, noise seeds, samplings) in parallel on all cores.
//! Each estimation is deterministic and independent of the others, so the results are
//! bit-identical to the serial ones, whatever the number of threads.
//!
//! Single-vessel items ([`BatchItem`], [`estimate_batch`]) and network items ([`NetBatchItem`],
//! [`estimate_network_batch`]) may be mixed in one batch ([`Job`], [`estimate_jobs`]): each item
//! is the estimation [`estimate`] or [`estimate_network`] would run on it alone.

use super::estimate::{estimate, Bounds, EstimateOptions, EstimateResult};
use super::network::{estimate_network, NetBounds, NetEstimateResult};
use crate::error::{Result, Tg1dError};
use crate::model::Problem;
use crate::network::NetProblem;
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

/// One estimation of a network batch: the arguments of [`estimate_network`], owned.
#[derive(Clone, Debug)]
pub struct NetBatchItem {
    /// the network problem (with the start values, unless `x0`)
    pub problem: NetProblem,
    /// its data: observation sets, each with the index of its vessel in the network
    pub obs: Vec<(usize, Observations)>,
    /// parameters (`"<vessel>.<name>"` or shared factors) and bounds
    pub bounds: Vec<NetBounds>,
    /// start (None: the values in `problem`)
    pub x0: Option<Vec<f64>>,
}

impl NetBatchItem {
    /// The observation sets as [`estimate_network`] takes them.
    pub fn obs_refs(&self) -> Vec<(usize, &Observations)> {
        self.obs.iter().map(|(v, o)| (*v, o)).collect()
    }
}

/// One item of a mixed batch.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Job {
    /// a single-vessel estimation
    Single(BatchItem),
    /// a network estimation
    Network(NetBatchItem),
}

/// The result of a [`Job`], of the same kind.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum JobResult {
    /// of a [`Job::Single`]
    Single(EstimateResult),
    /// of a [`Job::Network`]
    Network(NetEstimateResult),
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
    run_all(items, &|k, it| run_single(it, opts(k)), threads)
}

/// [`estimate_batch`] for network problems: every item is the estimation
/// [`estimate_network`] runs on it alone, bitwise, whatever `threads`.
///
/// # Errors
///
/// As [`estimate_batch`].
pub fn estimate_network_batch(
    items: &[NetBatchItem],
    opts: &EstimateOptions,
    threads: Option<usize>,
) -> Result<Vec<Result<NetEstimateResult>>> {
    run_all(items, &|_, it| run_network(it, opts), threads)
}

/// A mixed batch of single-vessel and network items, `opts(k)` the options of item `k`; the
/// results in order, each of its item's kind.
///
/// # Errors
///
/// As [`estimate_batch`].
pub fn estimate_jobs<'a>(
    jobs: &[Job],
    opts: &(dyn Fn(usize) -> &'a EstimateOptions + Sync),
    threads: Option<usize>,
) -> Result<Vec<Result<JobResult>>> {
    estimate_jobs_with_progress(jobs, opts, threads, &|_, _, _| {})
}

/// [`estimate_jobs`], calling `done(k, result, seconds)` as soon as item `k` has finished, on
/// the thread that ran it (items finish in any order when `threads` is not 1; `seconds`: the
/// wall time of that item). The results are those of [`estimate_jobs`], bitwise.
///
/// # Errors
///
/// As [`estimate_batch`].
pub fn estimate_jobs_with_progress<'a>(
    jobs: &[Job],
    opts: &(dyn Fn(usize) -> &'a EstimateOptions + Sync),
    threads: Option<usize>,
    done: &(dyn Fn(usize, &Result<JobResult>, f64) + Sync),
) -> Result<Vec<Result<JobResult>>> {
    run_all(
        jobs,
        &|k, job| {
            let t0 = std::time::Instant::now();
            let r = match job {
                Job::Single(it) => run_single(it, opts(k)).map(JobResult::Single),
                Job::Network(it) => run_network(it, opts(k)).map(JobResult::Network),
            };
            done(k, &r, t0.elapsed().as_secs_f64());
            r
        },
        threads,
    )
}

fn run_single(it: &BatchItem, opts: &EstimateOptions) -> Result<EstimateResult> {
    crate::interrupt::check()?;
    estimate(&it.problem, &it.obs, &it.bounds, it.x0.clone(), opts, None)
}

fn run_network(it: &NetBatchItem, opts: &EstimateOptions) -> Result<NetEstimateResult> {
    crate::interrupt::check()?;
    estimate_network(
        &it.problem,
        &it.obs_refs(),
        &it.bounds,
        it.x0.clone(),
        opts,
        None,
    )
}

/// `run(k, item)` for every item, in order, on `threads` threads (see [`estimate_batch`]).
fn run_all<T: Sync, R: Send>(
    items: &[T],
    run: &(dyn Fn(usize, &T) -> R + Sync),
    threads: Option<usize>,
) -> Result<Vec<R>> {
    check_threads(threads)?;
    // the caller's interrupt hook on every worker (run_single and run_network check it first:
    // after a stop, the items not started yet do not start)
    let hook = crate::interrupt::current();
    let run = crate::interrupt::handed_on(&hook, |(k, it): (usize, &T)| run(k, it));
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
        let e = estimate_network_batch(&[], &EstimateOptions::default(), Some(0)).unwrap_err();
        assert!(e.to_string().contains("threads"), "{e}");
        let opts = EstimateOptions::default();
        assert!(estimate_jobs(&[], &|_| &opts, Some(2)).unwrap().is_empty());
    }

    #[test]
    fn progress_reports_every_item_once_with_its_result() {
        use crate::params::Param;
        use crate::reference::{estimation_problem, truth_data, TruthOptions};
        use std::sync::Mutex;
        let truth = truth_data(&TruthOptions::default()).unwrap();
        let problem = estimation_problem(&truth, 2.5e5).unwrap();
        let js = [0, 16, 32];
        let at =
            |v: &[f64]| -> Vec<f64> { (0..100).flat_map(|k| js.map(|j| v[k * 33 + j])).collect() };
        let obs = Observations::new(
            js.iter().map(|&j| truth.z_sections[j]).collect(),
            truth.t_instants.clone(),
            at(&truth.area),
            at(&truth.flux),
            vec![1.0],
            vec![0.1],
        )
        .unwrap();
        let item = |lo: f64| {
            Job::Single(BatchItem {
                problem: problem.clone(),
                obs: obs.clone(),
                bounds: vec![Bounds {
                    param: Param::Beta,
                    lo: vec![lo],
                    hi: vec![2e6],
                }],
                x0: None,
            })
        };
        // the second item fails (its start lies outside its bounds)
        let jobs = [item(1e4), item(3e5), item(2e4)];
        let opts = EstimateOptions {
            max_iter: 3,
            global_search: crate::optim::GlobalSearch::Off,
            ..EstimateOptions::default()
        };
        let seen = Mutex::new(Vec::new());
        let r = estimate_jobs_with_progress(&jobs, &|_| &opts, Some(2), &|k, r, secs| {
            let fun = match r {
                Ok(JobResult::Single(e)) => Some(e.fun),
                _ => None,
            };
            seen.lock().unwrap().push((k, fun, secs));
        })
        .unwrap();
        let mut seen = seen.into_inner().unwrap();
        seen.sort_by_key(|s| s.0);
        assert_eq!(seen.iter().map(|s| s.0).collect::<Vec<_>>(), [0, 1, 2]);
        for (k, fun, secs) in &seen {
            assert!(*secs >= 0.0);
            match &r[*k] {
                Ok(JobResult::Single(e)) => assert_eq!(Some(e.fun), *fun, "item {k}"),
                _ => assert_eq!(*fun, None, "item {k}"),
            }
        }
        assert!(r[0].is_ok() && r[1].is_err() && r[2].is_ok());
    }
}
