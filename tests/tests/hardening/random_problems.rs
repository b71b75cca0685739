//! Random problems: every entry point on random meshes, fields, boundary data, time steps and
//! observations returns finite values or a typed error, never a panic.

use std::time::Instant;

use tg1d_core::adjoint::{gradient, misfit, tangent, InputVector, RunStats, TangentRun};
use tg1d_core::forward::{simulate, Trajectory};
use tg1d_core::model::{Condition, Problem};
use tg1d_core::observe::Misfit;
use tg1d_core::Tg1dError;
use tg1d_tests::hardening::*;

/// Run every entry point on one case and check the contract.
fn check_case(c: &Case, t: &mut Tally) {
    t.cases += 1;
    let start = Instant::now();
    let built = match catch(|| build_case(c)) {
        Err(p) => {
            t.outcome("build", "PANIC");
            t.violation("panic while building a case", || format!("{p}; case {c:?}"));
            return;
        }
        Ok(Err((stage, e))) => {
            t.outcome(&format!("build: {stage}"), variant(&e));
            return;
        }
        Ok(Ok(b)) => b,
    };
    t.outcome("build", "Ok");
    let Built {
        problem: p,
        obs,
        dir,
        budget,
        every,
    } = built;
    let obs = match obs {
        Ok(o) => o,
        Err(e) => {
            t.outcome("build: observations", variant(&e));
            // the problem alone is still exercised
            let r = catch(|| simulate(&p, every));
            check_simulate(c, &p, &r, t);
            return;
        }
    };
    let ex = |what: &str| format!("{what}; case {c:?}");

    let rs: Caught<Trajectory> = catch(|| simulate(&p, every));
    let rm: Caught<Misfit> = catch(|| misfit(&p, &obs));
    let rg: Caught<(Misfit, InputVector, RunStats)> = catch(|| gradient(&p, &obs, None));
    let rb: Caught<(Misfit, InputVector, RunStats)> = catch(|| gradient(&p, &obs, Some(budget)));
    let rt: Caught<TangentRun> = catch(|| tangent(&p, &obs, &dir));
    t.result("simulate", &rs);
    t.result("misfit", &rm);
    t.result("gradient", &rg);
    t.result("gradient (budget)", &rb);
    t.result("tangent", &rt);
    check_simulate(c, &p, &rs, t);
    match &rm {
        Err(pm) => t.violation("misfit panics", || ex(pm)),
        Ok(Ok(m)) => check_misfit("misfit", m, c, t),
        _ => {}
    }
    for (name, r) in [("gradient", &rg), ("gradient (budget)", &rb)] {
        match r {
            Err(pm) => t.violation(&format!("{name} panics"), || ex(pm)),
            Ok(Ok((m, g, _))) => {
                check_misfit(name, m, c, t);
                if !all_finite(&input_vector_values(g)) {
                    // with J finite this is a defect of the backward sweep; with J infinite, a
                    // consequence of the overflow of J
                    let class = if m.j.is_finite() {
                        format!("{name}: non-finite gradient entry in Ok although J is finite")
                    } else {
                        format!("{name}: non-finite gradient entry in Ok (J overflowed)")
                    };
                    t.violation(&class, || ex(&format!("J {m:?}, gradient {g:?}")));
                }
            }
            _ => {}
        }
    }
    match &rt {
        Err(pm) => t.violation("tangent panics", || ex(pm)),
        Ok(Ok(tr)) => {
            check_misfit("tangent", &tr.misfit, c, t);
            if !(tr.dj.is_finite()
                && all_finite(&tr.d_area)
                && all_finite(&tr.d_flux)
                && all_finite(&tr.area)
                && all_finite(&tr.flux))
            {
                let class = if tr.misfit.j.is_finite() {
                    "tangent: non-finite dJ or model tangent in Ok although J is finite"
                } else {
                    "tangent: non-finite dJ in Ok (J overflowed)"
                };
                t.violation(class, || {
                    ex(&format!("misfit {:?} dj {:e}", tr.misfit, tr.dj))
                });
            }
        }
        _ => {}
    }
    // the entry points run the same forward model: the same error, the same J (bitwise)
    if let (Ok(rm), Ok(rs)) = (&rm, &rs) {
        match (rm, rs) {
            // the observations are checked after the problem, before the run
            (Err(e), _)
                if is_obs_error(e)
                    || (!e.is_unstable_state() && matches!(e, Tg1dError::Input { .. }))
                        && rs.is_ok() => {}
            (Err(em), Err(es)) if em != es => t
                .violation("misfit and simulate fail differently", || {
                    ex(&format!("misfit: {em}; simulate: {es}"))
                }),
            (Err(em), Ok(_)) => {
                t.violation("misfit fails where simulate runs", || ex(&em.to_string()))
            }
            (Ok(_), Err(es)) => {
                t.violation("simulate fails where misfit runs", || ex(&es.to_string()))
            }
            _ => {}
        }
    }
    if let (Ok(rm), Ok(rg)) = (&rm, &rg) {
        match (rm, rg) {
            (Ok(m), Ok((mg, _, _))) if m.j.to_bits() != mg.j.to_bits() => t
                .violation("misfit J and gradient J differ (bits)", || {
                    ex(&format!("{} vs {}", m.j, mg.j))
                }),
            (Err(em), Err(eg)) if em != eg => t
                .violation("misfit and gradient fail differently", || {
                    ex(&format!("{em} / {eg}"))
                }),
            (Ok(_), Err(eg)) => {
                t.violation("gradient fails where misfit runs", || ex(&eg.to_string()))
            }
            (Err(em), Ok(_)) => {
                t.violation("misfit fails where gradient runs", || ex(&em.to_string()))
            }
            _ => {}
        }
    }
    if let (Ok(rm), Ok(rt)) = (&rm, &rt) {
        match (rm, rt) {
            (Ok(m), Ok(tr)) if m.j.to_bits() != tr.misfit.j.to_bits() => t
                .violation("misfit J and tangent J differ (bits)", || {
                    ex(&format!("{} vs {}", m.j, tr.misfit.j))
                }),
            (Err(em), Err(et)) if em != et => t
                .violation("misfit and tangent fail differently", || {
                    ex(&format!("{em} / {et}"))
                }),
            (Ok(_), Err(et)) => {
                t.violation("tangent fails where misfit runs", || ex(&et.to_string()))
            }
            (Err(em), Ok(_)) => {
                t.violation("misfit fails where tangent runs", || ex(&em.to_string()))
            }
            _ => {}
        }
    }
    // a memory budget changes the memory, not the result; a refused budget names an amount that
    // is more than it and passes
    if let (Ok(rg), Ok(rb)) = (&rg, &rb) {
        match (rg, rb) {
            (Ok((mg, gg, _)), Ok((mb, gb, st))) => {
                if mg.j.to_bits() != mb.j.to_bits()
                    || input_vector_bits(gg) != input_vector_bits(gb)
                {
                    t.violation(
                        "gradient with a memory budget differs from the full-history one",
                        || ex(&format!("budget {budget}: J {} vs {}", mg.j, mb.j)),
                    );
                }
                if st.bytes_held > budget {
                    t.violation("gradient holds more bytes than its budget", || {
                        ex(&format!("held {} > budget {budget}", st.bytes_held))
                    });
                }
            }
            (Ok((mg, gg, _)), Err(e)) if is_budget_error(e) => {
                t.note("memory_budget refused");
                match asked_budget(e) {
                    Some(k) if k > budget => match catch(|| gradient(&p, &obs, Some(k))) {
                        Ok(Ok((mk, gk, _))) => {
                            if mk.j.to_bits() != mg.j.to_bits()
                                || input_vector_bits(&gk) != input_vector_bits(gg)
                            {
                                t.violation("gradient with the budget a memory_budget error asks for differs from the full-history one", || ex(""));
                            }
                        }
                        other => t.violation(
                            "the budget a memory_budget error asks for is refused too",
                            || ex(&format!("asked {k}: {:?}", other.map(|r| r.map(|_| ())))),
                        ),
                    },
                    other => t.violation(
                        "a memory_budget error does not ask for more than the budget",
                        || ex(&format!("{other:?}: {e}")),
                    ),
                }
            }
            (Ok(_), Err(e)) => t
                .violation("gradient fails with a budget where it runs without", || {
                    ex(&e.to_string())
                }),
            (Err(e1), Err(e2)) if e1 != e2 && !is_budget_error(e2) => t
                .violation("gradient fails differently with a budget", || {
                    ex(&format!("{e1} / {e2}"))
                }),
            (Err(_), Ok(_)) => t
                .violation("gradient runs with a budget where it fails without", || {
                    ex("")
                }),
            _ => {}
        }
    }
    let secs = start.elapsed().as_secs_f64();
    if secs > 30.0 {
        t.violation("a case takes more than 30 s (hang?)", || {
            ex(&format!("{secs:.1} s"))
        });
    }
    t.time(secs, || {
        format!("n_el {} n_steps {}", c.mesh.n_el, c.n_steps)
    });
}

/// The values of a misfit in an `Ok`: J finite and >= 0, J_rel and the explained fraction finite.
fn check_misfit(entry: &str, m: &Misfit, c: &Case, t: &mut Tally) {
    if !m.j.is_finite() || m.j < 0.0 {
        t.violation(
            &format!(
                "{entry}: J = {} in Ok (squares of finite data or weights overflow)",
                if m.j.is_nan() { "NaN" } else { "inf" }
            ),
            || format!("{m:?}; case {c:?}"),
        );
    } else if !m.j_rel.is_finite() || !m.explained.is_finite() {
        t.violation(
            &format!(
                "{entry}: J_rel / explained NaN in Ok (J finite: nothing measured with weight > 0)"
            ),
            || format!("{m:?}; case {c:?}"),
        );
    }
}

/// simulate: finite Ok; a Cfl error suggests a dt that is < dt, > 0, and passes at step 0.
fn check_simulate(c: &Case, p: &Problem, r: &Caught<Trajectory>, t: &mut Tally) {
    let ex = |what: &str| format!("{what}; case {c:?}");
    match r {
        Err(pm) => t.violation("simulate panics", || ex(pm)),
        Ok(Ok(tr)) => {
            if !trajectory_finite(tr) {
                t.violation("simulate: non-finite or non-positive state in Ok", || {
                    ex("")
                });
            }
            let n = p.vessel().mesh().n_nodes();
            if tr.area.len() != tr.steps.len() * n
                || tr.flux.len() != tr.area.len()
                || tr.t.len() != tr.steps.len()
            {
                t.violation("simulate: trajectory shapes disagree", || ex(""));
            }
            if tr.steps.last() != Some(&p.n_steps()) {
                t.violation("simulate: the last step is not kept", || ex(""));
            }
        }
        Ok(Err(Tg1dError::Cfl {
            step,
            dt,
            dt_max,
            node,
            ..
        })) => {
            if !(dt_max.is_finite() && *dt_max > 0.0 && dt_max < dt) {
                t.violation("Cfl error suggests a dt that is not in (0, dt)", || {
                    ex(&format!("dt_max {dt_max:e}, dt {dt:e}"))
                });
            } else if *step == 0 {
                let q = p.clone().with_time(*dt_max, 1).unwrap();
                if let Ok(Err(e @ Tg1dError::Cfl { step: 0, .. })) = catch(|| simulate(&q, 1)) {
                    t.violation(
                        "the dt a Cfl error suggests fails the CFL check at the same state",
                        || ex(&format!("node {node}: suggested {dt_max:e}; then {e}")),
                    );
                }
            }
        }
        Ok(Err(_)) => {}
    }
    // a state error names a node of the mesh and a step of the run; a wall-law error the end
    // that has the pressure condition
    if let Ok(Err(e)) = r {
        let n = p.vessel().mesh().n_nodes();
        let place_ok = match e {
            Tg1dError::NegativeArea { node, step, .. }
            | Tg1dError::NonFinite { node, step, .. }
            | Tg1dError::Supercritical { node, step, .. }
            | Tg1dError::Cfl { node, step, .. } => *node < n && *step <= p.n_steps(),
            Tg1dError::WallLaw { place, step, .. } => {
                let c = if *place == "inlet" {
                    &p.inlet()
                } else {
                    &p.outlet()
                };
                matches!(c, Condition::Pressure(_)) && (1..=p.n_steps()).contains(step)
            }
            _ => true,
        };
        if !place_ok {
            t.violation(
                "a state error names a node, step or end that does not exist",
                || ex(&e.to_string()),
            );
        }
    }
}

/// Random problems: 2..200 elements, every kind of mesh, field, boundary datum, dt (also over
/// the CFL limit), 1..400 steps, observations inside and outside, NaN, zero weights.
#[test]
fn random_problems_never_panic_nor_return_non_finite_values() {
    let t0 = Instant::now();
    let mut r = runner(n_cases(1200), 1);
    let t = campaign(&mut r, &case_strategy(200, 400), |c, t| check_case(&c, t));
    t.report(
        "random problems: simulate, misfit, gradient (with and without budget), tangent",
        t0.elapsed().as_secs_f64(),
    );
    t.assert_clean();
}
