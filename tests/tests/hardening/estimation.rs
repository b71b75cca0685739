//! Estimation on random small problems: `estimate` validates as documented and returns finite
//! results within the bounds.

use proptest::prelude::*;
use std::time::Instant;

use tg1d_core::history::state_bytes;
use tg1d_core::optim::{Bounds, EstimateOptions, GlobalSearch, IterInfo, Regularization};
use tg1d_core::params::{Param, PARAM_NAMES};
use tg1d_tests::hardening::*;

#[derive(Clone, Debug)]
struct EstSpec {
    /// (any name instead of an applicable one, index)
    picks: Vec<(bool, usize)>,
    /// per block: (kind, one value for all components, u1, u2)
    bounds: Vec<(u8, bool, f64, f64)>,
    /// (0 None, 1 inside, 2 NaN, 3 wrong length, 4 outside; u)
    x0: (u8, f64),
    max_iter: u64,
    /// (0 Off, 1 Auto, 2 Scan(k); k)
    gs: (u8, usize),
    /// (0 None, 1 Auto, 2 Smooth, 3 Identity; gamma)
    reg: (u8, f64),
    maxcor: usize,
    maxls: usize,
    /// 0: gtol NaN, 1: ftol -1, else the defaults
    tol: u8,
    budget: bool,
    stop: bool,
}

fn est_spec() -> impl Strategy<Value = EstSpec> {
    let bound_kind = prop_oneof![
        60 => Just(0u8), 3 => Just(1u8), 4 => Just(2u8), 3 => Just(3u8), 2 => Just(4u8),
        2 => Just(5u8), 2 => Just(6u8), 3 => Just(7u8), 1 => Just(8u8), 1 => Just(9u8)
    ];
    (
        (
            prop_oneof![
                20 => prop::collection::vec((prop::bool::weighted(0.1), 0usize..1000), 1..=3),
                1 => prop::collection::vec((prop::bool::weighted(0.1), 0usize..1000), 0..=1)
            ],
            prop::collection::vec((bound_kind, any::<bool>(), 0.0..1.0f64, 0.0..1.0f64), 3),
            (prop_oneof![20 => Just(0u8), 6 => Just(1u8), 1 => Just(2u8), 1 => Just(3u8), 1 => Just(4u8)], 0.0..1.0f64),
        ),
        (
            0u64..=3,
            (prop_oneof![6 => Just(0u8), 3 => Just(1u8), 1 => Just(2u8)], 2usize..5),
            (0u8..4, prop_oneof![20 => log_uniform(1e-6, 1e2), 1 => Just(f64::NAN), 1 => Just(-1.0), 1 => Just(f64::INFINITY)]),
        ),
        (
            prop_oneof![30 => 1usize..12, 1 => Just(0usize)],
            prop_oneof![30 => 1usize..21, 1 => Just(0usize)],
            0u8..40,
            prop::bool::weighted(0.3),
            prop::bool::weighted(0.1),
        ),
    )
        .prop_map(|((picks, bounds, x0), (max_iter, gs, reg), (maxcor, maxls, tol, budget, stop))| EstSpec {
            picks,
            bounds,
            x0,
            max_iter,
            gs,
            reg,
            maxcor,
            maxls,
            tol,
            budget,
            stop,
        })
}

fn check_estimate_case(c: &Case, s: &EstSpec, t: &mut Tally) {
    t.cases += 1;
    let start = Instant::now();
    let Ok(Ok(b)) = catch(|| build_case(c)) else {
        t.outcome("build", "refused or panicked");
        return;
    };
    let Ok(obs) = b.obs else {
        t.outcome("build", "observations refused");
        return;
    };
    let p = b.problem;
    let ex = |w: &str| format!("{w}; case {c:?}; estimation {s:?}");
    let _ = &start;
    let appl: Vec<&str> = PARAM_NAMES
        .iter()
        .copied()
        .filter(|n| applicable(n, &p))
        .collect();
    let mut names: Vec<String> = Vec::new();
    for &(any, i) in &s.picks {
        if any || appl.is_empty() {
            names.push(PARAM_NAMES[i % PARAM_NAMES.len()].to_string());
        } else if let Some(nm) = (0..appl.len())
            .map(|k| appl[(i + k) % appl.len()])
            .find(|nm| !names.iter().any(|x| x == nm))
        {
            names.push(nm.to_string());
        }
    }
    let mut bounds = Vec::new();
    for (k, nm) in names.iter().enumerate() {
        let (kind, scalar, u1, u2) = s.bounds[k % s.bounds.len()];
        let (lo, hi) = make_bounds(kind, scalar, u1, u2, &block_values(nm, &p));
        bounds.push(Bounds {
            param: Param::parse(nm).unwrap(),
            lo,
            hi,
        });
    }
    let current: Vec<f64> = names.iter().flat_map(|nm| block_values(nm, &p)).collect();
    let x0 = match s.x0.0 {
        0 => None,
        1 => {
            let mut x = Vec::new();
            for (bd, nm) in bounds.iter().zip(&names) {
                let v = block_values(nm, &p);
                let n = v.len();
                let (l, h) = (
                    expand(&bd.lo, n).unwrap_or_else(|| v.clone()),
                    expand(&bd.hi, n).unwrap_or_else(|| v.clone()),
                );
                for i in 0..n {
                    let y = l[i] + s.x0.1 * (h[i] - l[i]);
                    x.push(if y.is_finite() { y } else { v[i] });
                }
            }
            Some(x)
        }
        2 => {
            let mut x = current.clone();
            if !x.is_empty() {
                x[0] = f64::NAN;
            }
            Some(x)
        }
        3 => {
            let mut x = current.clone();
            x.push(1.0);
            Some(x)
        }
        _ => {
            let mut x = current.clone();
            if let (Some(x0), Some(b0)) = (x.first_mut(), bounds.first()) {
                *x0 = b0
                    .hi
                    .iter()
                    .cloned()
                    .fold(f64::NEG_INFINITY, f64::max)
                    .abs()
                    * 2.0
                    + 1.0;
            }
            Some(x)
        }
    };
    let gamma = s.reg.1;
    let opts = EstimateOptions {
        max_iter: s.max_iter,
        gtol: if s.tol == 0 {
            f64::NAN
        } else {
            EstimateOptions::default().gtol
        },
        ftol: if s.tol == 1 {
            -1.0
        } else {
            EstimateOptions::default().ftol
        },
        maxcor: s.maxcor,
        maxls: s.maxls,
        global_search: match s.gs.0 {
            0 => GlobalSearch::Off,
            1 => GlobalSearch::Auto,
            _ => GlobalSearch::Scan(s.gs.1),
        },
        regularization: match s.reg.0 {
            0 => Regularization::None,
            1 => Regularization::Auto,
            2 => Regularization::Smooth(gamma),
            _ => Regularization::Identity(gamma),
        },
        memory_budget: if s.budget {
            let n = p.vessel().mesh().n_nodes();
            Some(min_budget(n, p.n_steps()) + state_bytes(n))
        } else {
            None
        },
        ..Default::default()
    };
    let cb: Option<tg1d_core::optim::estimate::Callback> = if s.stop {
        Some(Box::new(|i: &IterInfo| i.iteration < 1))
    } else {
        None
    };
    let secs = check_estimate(
        &p,
        &obs,
        &names,
        &bounds,
        x0,
        &opts,
        cb,
        s.stop,
        t,
        &|w: &str| ex(w),
    );
    t.time(secs, || {
        format!("{names:?} n_el {} n_steps {}", c.mesh.n_el, c.n_steps)
    });
}

#[test]
fn estimation_on_random_small_problems_never_panics_nor_returns_non_finite_values() {
    let t0 = Instant::now();
    let mut r = runner(n_cases(2000), 4);
    let cases = prop_oneof![7 => case_strategy(30, 80).prop_map(tame), 3 => case_strategy(30, 80)];
    let t = campaign(&mut r, &(cases, est_spec()), |(c, s), t| {
        check_estimate_case(&c, &s, t)
    });
    t.report(
        "estimate (max_iter <= 3) on random small problems",
        t0.elapsed().as_secs_f64(),
    );
    t.assert_clean();
}
