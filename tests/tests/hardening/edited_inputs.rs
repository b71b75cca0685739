//! Problems, observations and directions changed after validation: what stays editable (a
//! tangent direction's public fields) must be refused by the entry points, and the changes
//! the constructors allow must run.

use tg1d_core::adjoint::{gradient, misfit, tangent, InputVector};
use tg1d_core::forward::simulate;
use tg1d_core::history::state_bytes;
use tg1d_core::model::{Condition, Problem};
use tg1d_core::observe::{Misfit, Observations};
use tg1d_core::optim::{estimate, Bounds, EstimateOptions, EstimateResult, GlobalSearch};
use tg1d_core::params::Param;
use tg1d_core::Tg1dError;
use tg1d_tests::hardening::*;

#[derive(Clone, Copy, PartialEq)]
enum Target {
    Problem,
    Obs,
    Dir,
}

struct Edit {
    label: &'static str,
    /// 0: inlet flux, outlet pressure, non-rest initial state; 1: inlet flux, Windkessel outlet;
    /// 2: as 0 from the rest state (initial state None)
    base: u8,
    target: Target,
    apply: Box<dyn Fn(&mut Problem, &mut Observations, &mut InputVector)>,
    /// the edit breaks a documented rule of a constructor: the entry points must refuse it
    refuse: bool,
    /// the refusal must name one of these
    names: &'static [&'static str],
}

fn edit(
    label: &'static str,
    base: u8,
    target: Target,
    refuse: bool,
    names: &'static [&'static str],
    apply: impl Fn(&mut Problem, &mut Observations, &mut InputVector) + 'static,
) -> Edit {
    Edit {
        label,
        base,
        target,
        apply: Box::new(apply),
        refuse,
        names,
    }
}

fn edits() -> Vec<Edit> {
    use Target::*;
    const NAN: f64 = f64::NAN;
    const INF: f64 = f64::INFINITY;
    vec![
        // problems: none. A Problem's fields are private since every way to make one validates
        // it (new, with_vessel, with_conditions, with_time, with_n_steps, with_initial,
        // deserialization), so it cannot be edited into an invalid state (`regressions.rs`
        // `problems_cannot_be_edited_into_an_invalid_state` edits its JSON); nor can its vessel,
        // its boundary samples or (inside it) its Windkessel values.
        // observations: none. Their fields are private since every way to make them validates
        // (new, with_pressure, with_clinical, with_weights_scaled, deserialization),
        // so they cannot be edited into an invalid state (`regressions.rs`
        // `observations_cannot_be_edited_into_an_invalid_state` edits their JSON).
        // directions of the tangent model
        edit(
            "direction a0 NaN",
            0,
            Dir,
            true,
            &["direction a0"],
            |_, _, d| d.a0[4] = NAN,
        ),
        edit(
            "direction alpha infinite",
            0,
            Dir,
            true,
            &["direction alpha"],
            |_, _, d| d.alpha = INF,
        ),
        edit(
            "direction inlet one short",
            0,
            Dir,
            true,
            &["direction inlet"],
            |_, _, d| {
                d.inlet.pop();
            },
        ),
        edit(
            "direction windkessel one short",
            1,
            Dir,
            true,
            &["direction windkessel"],
            |_, _, d| {
                d.windkessel.pop();
            },
        ),
        // edits that stay valid: the entry points must run
        edit("rest initial state", 0, Problem, false, &[], |p, _, _| {
            *p = p.clone().with_initial(None).unwrap();
        }),
        edit(
            "samples made periodic",
            0,
            Problem,
            false,
            &[],
            |p, _, _| {
                let s = series_mut(&mut p.inlet().clone())
                    .with_periodic("inlet", true)
                    .unwrap();
                let outlet = p.outlet().clone();
                *p = p
                    .clone()
                    .with_conditions(Condition::Flux(s), outlet)
                    .unwrap();
            },
        ),
        edit(
            "area and flux weights zero (pressure left)",
            0,
            Obs,
            false,
            &[],
            |_, o, _| {
                // (rebuilt by the constructors: NaN data have no JSON form)
                let n = o.nz() * o.nt();
                let (z, t) = (o.z().to_vec(), o.t().to_vec());
                let (a, q) = (o.area().to_vec(), o.flux().to_vec());
                let mut r = Observations::new(z, t, a, q, vec![0.0; n], vec![0.0; n]).unwrap();
                if let Some(pr) = o.pressure() {
                    r = r
                        .with_pressure(pr.to_vec(), o.weight_pressure().to_vec())
                        .unwrap();
                }
                *o = r;
            },
        ),
        edit(
            "pressure measurements removed",
            0,
            Obs,
            false,
            &[],
            |_, o, _| {
                let (z, t) = (o.z().to_vec(), o.t().to_vec());
                let (a, q) = (o.area().to_vec(), o.flux().to_vec());
                let (wa, wq) = (o.weight_area().to_vec(), o.weight_flux().to_vec());
                *o = Observations::new(z, t, a, q, wa, wq).unwrap();
            },
        ),
    ]
}

/// What an entry point did with an edited input.
#[derive(Clone, Debug)]
enum Outcome {
    Panic(String),
    OkFinite,
    OkNonFinite(String),
    Refused(Tg1dError),
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Outcome::Panic(m) => write!(f, "PANIC {m}"),
            Outcome::OkFinite => write!(f, "Ok"),
            Outcome::OkNonFinite(m) => write!(f, "Ok with {m}"),
            Outcome::Refused(e) => write!(f, "{}: {e}", variant(e)),
        }
    }
}

fn outcome<T>(r: Caught<T>, finite: impl Fn(&T) -> Option<String>) -> Outcome {
    match r {
        Err(p) => Outcome::Panic(p),
        Ok(Err(e)) => Outcome::Refused(e),
        Ok(Ok(v)) => match finite(&v) {
            None => Outcome::OkFinite,
            Some(m) => Outcome::OkNonFinite(m),
        },
    }
}

fn misfit_problem(m: &Misfit) -> Option<String> {
    (!misfit_finite(m)).then(|| format!("{m:?}"))
}

fn estimate_problem(r: &EstimateResult) -> Option<String> {
    let ok = all_finite(&r.x)
        && r.fun.is_finite()
        && all_finite(&r.jac)
        && all_finite(&r.history)
        && misfit_finite(&r.misfit);
    (!ok).then(|| {
        format!(
            "x {:?} fun {} jac {:?} misfit {:?}",
            r.x, r.fun, r.jac, r.misfit
        )
    })
}

fn edit_bases() -> [(Problem, Observations); 3] {
    let p0 = tg1d_tests::small_problem(0.55, tg1d_tests::Ends::FluxPressure, 60);
    let p1 = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::FluxWindkessel, 60);
    let p2 = p0.clone().with_initial(None).unwrap();
    let o = tg1d_tests::small_observations(&p0);
    [(p0, o.clone()), (p1, o.clone()), (p2, o)]
}

/// Every entry point on every edit.
fn run_edits() -> Vec<(
    &'static str,
    bool,
    &'static [&'static str],
    Vec<(&'static str, Outcome)>,
)> {
    let bases = edit_bases();
    let mut out = Vec::new();
    for e in edits() {
        let (p0, o0) = &bases[e.base as usize];
        let (mut p, mut o) = (p0.clone(), o0.clone());
        let mut d = random_direction(p0, 3);
        (e.apply)(&mut p, &mut o, &mut d);
        if e.target != Target::Dir {
            d = catch(|| random_direction(&p, 3)).unwrap_or_else(|_| InputVector::default());
        }
        let mut res: Vec<(&'static str, Outcome)> = Vec::new();
        if e.target == Target::Problem {
            res.push((
                "simulate",
                outcome(catch(|| simulate(&p, 1)), |t| {
                    (!trajectory_finite(t)).then(|| "a non-finite state".into())
                }),
            ));
        }
        if e.target != Target::Dir {
            res.push(("misfit", outcome(catch(|| misfit(&p, &o)), misfit_problem)));
            let n = p.vessel().mesh().n_nodes();
            for (name, b) in [
                ("gradient", None),
                (
                    "gradient (budget)",
                    Some(2 * min_budget(n, p.n_steps()) + 3 * state_bytes(n)),
                ),
            ] {
                res.push((
                    name,
                    outcome(catch(|| gradient(&p, &o, b)), |(m, g, _)| {
                        if !misfit_finite(m) || !all_finite(&input_vector_values(g)) {
                            Some(format!(
                                "J {m:?}, finite gradient: {}",
                                all_finite(&input_vector_values(g))
                            ))
                        } else {
                            None
                        }
                    }),
                ));
            }
        }
        res.push((
            "tangent",
            outcome(catch(|| tangent(&p, &o, &d)), |t| {
                let ok = misfit_finite(&t.misfit)
                    && t.dj.is_finite()
                    && all_finite(&t.d_area)
                    && all_finite(&t.d_flux);
                (!ok).then(|| format!("misfit {:?} dj {}", t.misfit, t.dj))
            }),
        ));
        if e.target != Target::Dir {
            let b = [Bounds {
                param: Param::Alpha,
                lo: vec![0.5],
                hi: vec![2.0],
            }];
            let opts = EstimateOptions {
                max_iter: 2,
                global_search: GlobalSearch::Off,
                ..Default::default()
            };
            res.push((
                "estimate",
                outcome(
                    catch(|| estimate(&p, &o, &b, None, &opts, None)),
                    estimate_problem,
                ),
            ));
        }
        out.push((e.label, e.refuse, e.names, res));
    }
    out
}

/// Failures grouped by (edit, what happened), listing the entry points.
fn group(bad: &[(String, String, String)]) -> Vec<String> {
    let mut m: Vec<((String, String), Vec<String>)> = Vec::new();
    for (label, entry, what) in bad {
        let key = (label.clone(), what.clone());
        match m.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(entry.clone()),
            None => m.push((key, vec![entry.clone()])),
        }
    }
    m.into_iter()
        .map(|((label, what), entries)| format!("{label}: [{}] {what}", entries.join(", ")))
        .collect()
}

fn print_edits(title: &str, runs: &[(&str, bool, &[&str], Vec<(&str, Outcome)>)], bad: &[String]) {
    println!("\n== {title} ==");
    for (label, _, _, res) in runs {
        let mut lines: Vec<(String, Vec<&str>)> = Vec::new();
        for (entry, o) in res {
            let mut s = o.to_string();
            if s.len() > 240 {
                s.truncate(240);
                s.push_str(" ...");
            }
            match lines.iter_mut().find(|(k, _)| *k == s) {
                Some((_, v)) => v.push(entry),
                None => lines.push((s, vec![entry])),
            }
        }
        println!("{label}:");
        for (s, entries) in lines {
            println!("    [{}] {s}", entries.join(", "));
        }
    }
    println!("-- {} failure(s):", bad.len());
    for b in bad {
        println!("  {b}");
    }
}

#[test]
fn edited_inputs_never_panic_nor_return_non_finite_values() {
    let runs = run_edits();
    let mut bad = Vec::new();
    for (label, _, _, res) in &runs {
        for (entry, o) in res {
            match o {
                Outcome::Panic(m) => {
                    bad.push((label.to_string(), entry.to_string(), format!("panics: {m}")))
                }
                Outcome::OkNonFinite(m) => bad.push((
                    label.to_string(),
                    entry.to_string(),
                    format!("returns Ok with {m}"),
                )),
                _ => {}
            }
        }
    }
    let bad = group(&bad);
    print_edits(
        "edited inputs: panics and non-finite values in Ok",
        &runs,
        &bad,
    );
    assert!(
        bad.is_empty(),
        "{} failures:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn edited_inputs_out_of_their_domain_are_refused() {
    let runs = run_edits();
    let mut bad = Vec::new();
    for (label, refuse, _, res) in &runs {
        for (entry, o) in res {
            match (refuse, o) {
                (true, Outcome::OkFinite | Outcome::OkNonFinite(_)) => bad.push((
                    label.to_string(),
                    entry.to_string(),
                    format!("accepts it ({o})"),
                )),
                (false, Outcome::Refused(e)) if !e.is_unstable_state() => bad.push((
                    label.to_string(),
                    entry.to_string(),
                    format!("refuses a valid edit: {e}"),
                )),
                _ => {}
            }
        }
    }
    let bad = group(&bad);
    print_edits("edited inputs out of their domain: refused?", &runs, &bad);
    assert!(
        bad.is_empty(),
        "{} failures:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn refusals_of_edited_inputs_name_the_quantity() {
    let runs = run_edits();
    let mut bad = Vec::new();
    for (label, refuse, names, res) in &runs {
        if !refuse {
            continue;
        }
        for (entry, o) in res {
            if let Outcome::Refused(e) = o {
                let m = e.to_string();
                if !names.iter().any(|n| m.contains(n)) {
                    bad.push((
                        label.to_string(),
                        entry.to_string(),
                        format!("says {m:?}, naming none of {names:?}"),
                    ));
                }
            }
        }
    }
    let bad = group(&bad);
    print_edits(
        "refusals of edited inputs: do they name the quantity?",
        &runs,
        &bad,
    );
    assert!(
        bad.is_empty(),
        "{} failures:\n{}",
        bad.len(),
        bad.join("\n")
    );
}
