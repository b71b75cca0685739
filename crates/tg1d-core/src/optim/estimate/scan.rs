//! The coarse global scan of [`super::estimate`] against cycle skipping (docs/model.md §13:
//! 16 points for one component, 8 x 8 for two, log-spaced for positive bounds), run in
//! parallel on the forward model only, bitwise the same whatever the threads.

use super::*;

/// Points per component of the global scan (0: no scan), checked against
/// [`MAX_SCAN_POINTS`] before anything is allocated.
pub(super) fn scan_points(opts: &EstimateOptions, prep: &Prepared) -> Result<usize> {
    let n = prep.set.len();
    let finite = prep.lo.iter().chain(&prep.hi).all(|v| v.is_finite());
    let points = match opts.global_search {
        GlobalSearch::Off => 0,
        GlobalSearch::Auto if n <= 2 && finite => {
            if n == 1 {
                16
            } else {
                8
            }
        }
        GlobalSearch::Auto => 0,
        GlobalSearch::Scan(k) => {
            if n > 2 || !finite {
                return Err(Tg1dError::input(
                    "global_search",
                    "a scan needs at most 2 parameter components with finite bounds -- turn the scan off (global_search = \"off\"; GlobalSearch::Off in Rust)",
                ));
            }
            k.max(2)
        }
    };
    if points > 0 {
        let total = u32::try_from(n)
            .ok()
            .and_then(|n| points.checked_pow(n))
            .filter(|&t| t <= MAX_SCAN_POINTS);
        if total.is_none() {
            return Err(Tg1dError::input(
                "global_search",
                format!(
                    "{points} points per component over {n} components exceed the limit of {MAX_SCAN_POINTS} forward runs of a scan -- give fewer points (at most {} per component here)",
                    if n == 1 { MAX_SCAN_POINTS } else { (MAX_SCAN_POINTS as f64).sqrt() as usize }
                ),
            ));
        }
    }
    Ok(points)
}

/// Step 3: the coarse scan (forward runs only, on all cores) over `points` per component,
/// the start first; the first of the lowest values wins, in this order (the same choice as one
/// by one). Returns the start of the local search, its objective, and the grid's runs.
pub(super) fn global_scan(obj: &Objective<'_>, points: usize) -> Result<(Vec<f64>, f64, u64)> {
    let prep = obj.prep;
    let y0 = prep.scaling.y(&prep.x0);
    let t0 = std::time::Instant::now();
    let f0 = obj.raw(&y0);
    if points == 0 {
        return Ok((y0, f0?, 0));
    }
    let (lo, hi) = (&prep.lo, &prep.hi);
    let n = prep.set.len();
    let grid = |i: usize| -> Vec<f64> {
        (0..points)
            .map(|k| {
                let f = (k as f64 + 0.5) / points as f64;
                let v = if lo[i] > 0.0 {
                    // in log space without forming hi/lo (it may overflow)
                    (lo[i].ln() + f * (hi[i].ln() - lo[i].ln())).exp()
                } else {
                    lo[i] + f * (hi[i] - lo[i])
                };
                v.clamp(lo[i], hi[i])
            })
            .collect()
    };
    let axes: Vec<Vec<f64>> = (0..n).map(grid).collect();
    let total = axes.iter().map(|a| a.len()).product::<usize>();
    let point = |idx: usize| -> Vec<f64> {
        let mut theta = Vec::with_capacity(n);
        let mut r = idx;
        for a in &axes {
            theta.push(a[r % a.len()]);
            r /= a.len();
        }
        prep.scaling.y(&theta)
    };
    let v = ValueOnly {
        base: obj.base,
        obs: obj.obs,
        set: &prep.set,
        tik: obj.tik.as_ref(),
        lo,
        hi,
    };
    let values: Vec<Result<f64>> = {
        use rayon::prelude::*;
        let hook = crate::interrupt::current();
        crate::interrupt::parallel(|| {
            (0..total)
                .into_par_iter()
                .map(crate::interrupt::handed_on(&hook, |idx| {
                    crate::interrupt::check()?;
                    v.value(&prep.scaling.theta(&point(idx)))
                }))
                .collect()
        })
    };
    obj.runs.fetch_add(total as u64, Ordering::Relaxed);
    // a stop asked for during the scan ends the estimation (its other failures only drop
    // their points)
    if let Some(Err(e)) = values
        .iter()
        .find(|v| matches!(v, Err(Tg1dError::Interrupted)))
    {
        return Err(e.clone());
    }
    let mut best: (f64, Option<usize>) = (f64::INFINITY, None);
    if let Ok(f) = &f0 {
        best.0 = *f;
    }
    let failed = values.iter().filter(|v| v.is_err()).count() as u64;
    let start = f0.as_ref().map_or(f64::NAN, |f| *f);
    for (idx, v) in values.into_iter().enumerate() {
        if let Ok(f) = v {
            if f < best.0 {
                best = (f, Some(idx));
            }
        }
    }
    crate::optim::scan_report::report(&crate::optim::scan_report::ScanReport {
        points: total as u64,
        failed,
        start,
        best: best.0,
        seconds: t0.elapsed().as_secs_f64(),
    });
    match best.1 {
        Some(idx) => Ok((point(idx), best.0, total as u64)),
        None => Ok((y0, f0?, total as u64)),
    }
}
