//! Determinism: the same inputs give bitwise the same outputs across runs and memory budgets.

use proptest::prelude::*;
use std::time::Instant;

use tg1d_core::adjoint::{gradient, tangent};
use tg1d_core::forward::simulate;
use tg1d_core::history::state_bytes;
use tg1d_core::optim::{estimate, Bounds, EstimateOptions, EstimateResult, GlobalSearch};
use tg1d_core::params::Param;
use tg1d_tests::hardening::*;

fn estimate_fingerprint(
    r: &EstimateResult,
) -> (Vec<u64>, u64, Vec<u64>, Vec<u64>, u64, u64, u64, i32) {
    (
        bits(&r.x),
        r.fun.to_bits(),
        bits(&r.jac),
        bits(&r.history),
        r.nit,
        r.nfev,
        r.njev,
        r.status,
    )
}

fn check_determinism(c: &Case, t: &mut Tally) {
    t.cases += 1;
    let Ok(Ok(b)) = catch(|| build_case(c)) else {
        t.outcome("build", "refused");
        return;
    };
    let Ok(obs) = b.obs else {
        t.outcome("build", "observations refused");
        return;
    };
    let p = b.problem;
    let n = p.vessel().mesh().n_nodes();
    let ex = |w: &str| format!("{w}; case {c:?}");
    // simulate
    let s1 = catch(|| simulate(&p, 1));
    let s2 = catch(|| simulate(&p, 1));
    match (&s1, &s2) {
        (Ok(Ok(a)), Ok(Ok(b))) => {
            t.outcome("simulate", "compared");
            if bits(&a.area) != bits(&b.area)
                || bits(&a.flux) != bits(&b.flux)
                || bits(&a.t) != bits(&b.t)
            {
                t.violation("simulate twice: states differ", || ex(""));
            }
        }
        (Ok(Err(e1)), Ok(Err(e2))) => {
            t.outcome("simulate", variant(e1));
            if e1 != e2 {
                t.violation("simulate twice: errors differ", || {
                    ex(&format!("{e1} / {e2}"))
                });
            }
        }
        _ => t.violation("simulate twice: different outcomes or a panic", || ex("")),
    }
    // gradient: twice without a budget, then with budgets from the minimum to unlimited
    let g1 = catch(|| gradient(&p, &obs, None));
    let g2 = catch(|| gradient(&p, &obs, None));
    let lo = budget_minimum(&p, &obs).unwrap_or_else(|| min_budget(n, p.n_steps()));
    let budgets = [
        lo,
        lo + 3 * state_bytes(n),
        lo + (p.n_steps() / 2 + 1) * state_bytes(n),
        usize::MAX,
    ];
    match (&g1, &g2) {
        (Ok(Ok((m1, gr1, _))), Ok(Ok((m2, gr2, _)))) => {
            t.outcome("gradient", "compared");
            if m1.j.to_bits() != m2.j.to_bits() || input_vector_bits(gr1) != input_vector_bits(gr2)
            {
                t.violation("gradient twice: results differ", || ex(""));
            }
            for bgt in budgets {
                match catch(|| gradient(&p, &obs, Some(bgt))) {
                    Ok(Ok((mb, gb, st))) => {
                        t.outcome("gradient (budgets)", "compared");
                        if mb.j.to_bits() != m1.j.to_bits()
                            || input_vector_bits(&gb) != input_vector_bits(gr1)
                        {
                            t.violation(
                                "gradient with a budget differs bitwise from the full-history one",
                                || {
                                    ex(&format!(
                                        "budget {bgt} (slots {}, recomputed {})",
                                        st.slots, st.recomputed_steps
                                    ))
                                },
                            );
                        }
                    }
                    other => t
                        .violation("gradient with a budget >= the minimum does not run", || {
                            ex(&format!("budget {bgt}: {:?}", other.map(|r| r.map(|_| ()))))
                        }),
                }
            }
        }
        (Ok(Err(e1)), Ok(Err(e2))) => {
            t.outcome("gradient", variant(e1));
            if e1 != e2 {
                t.violation("gradient twice: errors differ", || ex(""));
            }
        }
        _ => t.violation("gradient twice: different outcomes or a panic", || ex("")),
    }
    // tangent
    let t1 = catch(|| tangent(&p, &obs, &b.dir));
    let t2 = catch(|| tangent(&p, &obs, &b.dir));
    if let (Ok(Ok(a)), Ok(Ok(bb))) = (&t1, &t2) {
        t.outcome("tangent", "compared");
        if a.dj.to_bits() != bb.dj.to_bits()
            || bits(&a.d_area) != bits(&bb.d_area)
            || bits(&a.d_flux) != bits(&bb.d_flux)
        {
            t.violation("tangent twice: results differ", || ex(""));
        }
    }
    // estimate: twice, and with a memory budget (the gradients are bitwise equal, so the whole
    // optimization must be)
    if matches!(g1, Ok(Ok(_))) {
        let bnds = [Bounds {
            param: Param::Alpha,
            lo: vec![1.0],
            hi: vec![1.3],
        }];
        let opts = EstimateOptions {
            max_iter: 2,
            global_search: GlobalSearch::Off,
            ..Default::default()
        };
        let with_budget = EstimateOptions {
            memory_budget: Some(lo + 2 * state_bytes(n)),
            ..opts.clone()
        };
        let e1 = catch(|| estimate(&p, &obs, &bnds, None, &opts, None));
        let e2 = catch(|| estimate(&p, &obs, &bnds, None, &opts, None));
        let e3 = catch(|| estimate(&p, &obs, &bnds, None, &with_budget, None));
        match (&e1, &e2, &e3) {
            (Ok(Ok(a)), Ok(Ok(b2)), Ok(Ok(b3))) => {
                t.outcome("estimate", "compared");
                if estimate_fingerprint(a) != estimate_fingerprint(b2) {
                    t.violation("estimate twice: results differ", || ex(""));
                }
                if estimate_fingerprint(a) != estimate_fingerprint(b3) {
                    t.violation(
                        "estimate with a memory budget differs from the one without",
                        || {
                            ex(&format!(
                                "{:?} vs {:?}",
                                estimate_fingerprint(a),
                                estimate_fingerprint(b3)
                            ))
                        },
                    );
                }
            }
            (Ok(Err(x)), Ok(Err(y)), Ok(Err(z))) => {
                t.outcome("estimate", variant(x));
                if x != y || x != z {
                    t.violation("estimate: errors differ between runs or budgets", || {
                        ex(&format!("{x} / {y} / {z}"))
                    });
                }
            }
            _ => t.violation(
                "estimate: different outcomes between runs or budgets, or a panic",
                || ex(""),
            ),
        }
    }
}

#[test]
fn same_inputs_give_bitwise_the_same_outputs_across_runs_and_memory_budgets() {
    let t0 = Instant::now();
    let mut r = runner(n_cases(100), 3);
    let t = campaign(&mut r, &case_strategy(80, 200).prop_map(tame), |c, t| {
        check_determinism(&c, t)
    });
    t.report(
        "determinism: two runs, four memory budgets",
        t0.elapsed().as_secs_f64(),
    );
    let compared = |e: &str| {
        t.outcomes
            .get(e)
            .and_then(|m| m.get("compared"))
            .copied()
            .unwrap_or(0)
    };
    assert!(
        compared("gradient (budgets)") >= 20 && compared("estimate") >= 5,
        "too few comparisons: the generator is too wild"
    );
    t.assert_clean();
}
