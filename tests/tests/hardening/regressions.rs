//! Minimal reproductions of what the campaigns found, each named for the regression it
//! guards (its former `bug_*` name is in a comment above it); each failed until the core
//! was fixed and passes since.

use tg1d_core::adjoint::{gradient, misfit, tangent, InputVector};
use tg1d_core::forward::simulate;
use tg1d_core::model::{Condition, Problem, Series, Vessel};
use tg1d_core::observe::Observations;
use tg1d_core::optim::{estimate, Bounds, EstimateOptions, GlobalSearch};
use tg1d_core::params::Param;
use tg1d_core::{Mesh, Tg1dError};
use tg1d_tests::hardening::*;

fn tiny() -> (Problem, Observations) {
    let m = Mesh::uniform(0.0, 2.0, 20).unwrap();
    let v = Vessel::builder(m, vec![0.8; 21])
        .beta(2e5)
        .alpha(1.1)
        .friction(0.8)
        .build()
        .unwrap();
    let s = Series::new("q", vec![0.0, 1.0], vec![1.0, 2.0], false).unwrap();
    let p = Problem::new(
        v,
        Condition::Flux(s),
        Condition::NonReflecting,
        1e-5,
        20,
        None,
    )
    .unwrap();
    let o = Observations::new(
        vec![0.5, 1.0],
        vec![0.0, 1e-4],
        vec![0.8; 4],
        vec![0.0; 4],
        vec![1.0],
        vec![1.0],
    )
    .unwrap();
    (p, o)
}

/// Err (not a panic, not Ok) from `f`.
fn must_refuse<T: std::fmt::Debug>(
    label: &str,
    f: impl FnOnce() -> Result<T, Tg1dError>,
) -> Tg1dError {
    match catch(f) {
        Err(p) => panic!("{label}: panics instead of returning an error: {p}"),
        Ok(Ok(v)) => panic!("{label}: returns Ok({}) instead of an error", dbg_short(&v)),
        Ok(Err(e)) => {
            println!("{label}: {e}");
            e
        }
    }
}

// formerly `bug_problem_new_panics_on_a_hand_built_series_without_samples` and
// `bug_problem_new_accepts_a_hand_built_series_that_series_new_refuses_and_the_run_panics`: a
// Series cannot be hand-built any more (private samples); both ways to make one refuse these
#[test]
fn a_series_without_samples_or_with_fewer_values_than_times_cannot_be_made() {
    let e = must_refuse("Series::new without samples", || {
        Series::new("inlet flux", vec![], vec![], false)
    });
    says(&e, &["inlet flux", "at least 2 samples"]);
    let e = must_refuse("Series::new with 3 sample times and 2 values", || {
        Series::new("inlet flux", vec![0.0, 5e-5, 1.0], vec![1.0, 2.0], false)
    });
    says(&e, &["inlet flux", "one value per time"]);
    for json in [
        r#"{"t": [], "v": [], "periodic": false}"#,
        r#"{"t": [0.0, 5e-5, 1.0], "v": [1.0, 2.0], "periodic": false}"#,
    ] {
        let e = serde_json::from_str::<Series>(json)
            .unwrap_err()
            .to_string();
        assert!(e.contains("boundary samples"), "{json}: {e}");
    }
}

// formerly `bug_boundary_samples_edited_after_validation_panic_or_are_silently_misread`: the
// samples of a Series are private now, so the only edits left are those of its serialized
// form, which deserialization validates
#[test]
fn boundary_samples_edited_after_validation_are_refused_by_the_run() {
    let (p, o) = tiny();
    let with = |f: &dyn Fn(&mut serde_json::Value)| -> Result<Problem, String> {
        let mut j = serde_json::to_value(&p).unwrap();
        f(&mut j["inlet"]["Flux"]);
        serde_json::from_value::<Problem>(j).map_err(|e| e.to_string())
    };
    // the untouched form comes back, and runs
    let q = with(&|_| {}).unwrap();
    assert_eq!(q, p);
    simulate(&q, 1).unwrap();
    misfit(&q, &o).unwrap();
    for (label, f, says_what) in [
        (
            "inlet values one fewer than times",
            Box::new(|s: &mut serde_json::Value| {
                s["v"].as_array_mut().unwrap().pop();
            }) as Box<dyn Fn(&mut serde_json::Value)>,
            "one value per time",
        ),
        (
            "inlet samples emptied",
            Box::new(|s: &mut serde_json::Value| {
                s["t"] = serde_json::json!([]);
                s["v"] = serde_json::json!([]);
            }),
            "at least 2 samples",
        ),
        (
            "inlet times [1, 0]",
            Box::new(|s: &mut serde_json::Value| {
                s["t"] = serde_json::json!([1.0, 0.0]);
                s["v"] = serde_json::json!([0.0, 0.0]);
            }),
            "strictly increasing",
        ),
    ] {
        let e = with(&*f).expect_err(label);
        assert!(
            e.contains("boundary samples") && e.contains(says_what),
            "{label}: {e}"
        );
    }
}

// A Problem's and a NetProblem's fields are private (every way to make one validates it): the
// edits left are those of their serialized form, which deserialization validates, naming the
// field; non-finite values (no JSON form) go through the `with_*` changes
#[test]
fn problems_cannot_be_edited_into_an_invalid_state() {
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let p = tg1d_tests::small_problem(0.55, tg1d_tests::Ends::FluxWindkessel, 60);
    let p = p
        .clone()
        .with_initial(Some((
            p.vessel().a0().iter().map(|a| 1.01 * a).collect(),
            vec![0.1; p.vessel().mesh().n_nodes()],
        )))
        .unwrap();
    assert_eq!(json_edited(&p, |_| {}).unwrap(), p);
    let n_steps = p.n_steps();
    let cases: Vec<(&str, Edit, &[&str])> = vec![
        ("dt zero", Box::new(|j| j["dt"] = 0.0.into()), &["dt"]),
        (
            "dt negative",
            Box::new(|j| j["dt"] = (-1e-4).into()),
            &["dt"],
        ),
        (
            "n_steps zero",
            Box::new(|j| j["n_steps"] = 0.into()),
            &["n_steps"],
        ),
        (
            "n_steps beyond the samples",
            Box::new(move |j| j["n_steps"] = (3 * n_steps).into()),
            &["inlet", "samples cover"],
        ),
        (
            "initial area one value short",
            Box::new(|j| {
                j["initial_area"].as_array_mut().unwrap().pop();
            }),
            &["initial area"],
        ),
        (
            "initial flux one value long",
            Box::new(|j| j["initial_flux"].as_array_mut().unwrap().push(0.0.into())),
            &["initial flux"],
        ),
        (
            "initial area negative",
            Box::new(|j| j["initial_area"][3] = (-0.1).into()),
            &["initial area", "node 3"],
        ),
        (
            "initial area without the flux",
            Box::new(|j| j["initial_flux"] = serde_json::Value::Null),
            &["initial", "or neither"],
        ),
        (
            "Windkessel r2 zero",
            Box::new(|j| j["outlet"]["Windkessel"]["r2"] = 0.0.into()),
            &["r2"],
        ),
        (
            "Windkessel compliance negative",
            Box::new(|j| j["outlet"]["Windkessel"]["c"] = (-1e-5).into()),
            &["windkessel c"],
        ),
        (
            "Windkessel r1 negative",
            Box::new(|j| j["outlet"]["Windkessel"]["r1"] = (-100.0).into()),
            &["r1"],
        ),
        (
            "Windkessel moved to the inlet",
            Box::new(|j| j["inlet"] = j["outlet"].clone()),
            &["inlet", "outlet condition"],
        ),
        (
            "vessel area0 negative",
            Box::new(|j| j["vessel"]["a0"][2] = (-0.5).into()),
            &["area0"],
        ),
    ];
    for (label, f, says_what) in cases {
        let e = json_edited(&p, |j| f(j)).expect_err(label);
        for w in says_what {
            assert!(e.contains(w), "{label}: {e}");
        }
    }
    // non-finite values: refused by the changes, naming them
    let a_nan = {
        let mut a = p.vessel().a0().to_vec();
        a[4] = f64::NAN;
        a
    };
    let q0 = vec![0.0; a_nan.len()];
    let wk = |r1: f64, c: f64, r2: f64, p_out: f64| {
        Condition::Windkessel(tg1d_core::model::Windkessel { r1, c, r2, p_out })
    };
    for (label, r, name) in [
        ("dt NaN", p.clone().with_time(f64::NAN, 10), "dt"),
        ("dt infinite", p.clone().with_time(f64::INFINITY, 10), "dt"),
        (
            "initial area NaN",
            p.clone().with_initial(Some((a_nan, q0))),
            "initial area",
        ),
        (
            "Windkessel p_out NaN",
            p.clone()
                .with_conditions(p.inlet().clone(), wk(100.0, 1e-5, 1e3, f64::NAN)),
            "windkessel p_out",
        ),
        (
            "Windkessel r2 infinite",
            p.clone()
                .with_conditions(p.inlet().clone(), wk(100.0, 1e-5, f64::INFINITY, 0.0)),
            "windkessel r2",
        ),
    ] {
        let e = r.expect_err(label);
        assert!(
            matches!(&e, Tg1dError::Input { name: n, .. } if n == name),
            "{label}: {e:?}"
        );
    }
    // a network problem: the same through its JSON, and the network's own values
    let np = tg1d_tests::builders::random_network_with(7, 5, 2e-5, Some(0.5)).unwrap();
    assert_eq!(json_edited(&np, |_| {}).unwrap(), np);
    let nv = np.network().len();
    let wk_outlet = np
        .network()
        .conditions()
        .iter()
        .position(|(_, _, c)| matches!(c, Condition::Windkessel(_)));
    let mut ncases: Vec<(&str, Edit, &[&str])> = vec![
        ("dt zero", Box::new(|j| j["dt"] = 0.0.into()), &["dt"]),
        (
            "n_steps zero",
            Box::new(|j| j["n_steps"] = 0.into()),
            &["n_steps"],
        ),
        (
            "n_steps beyond the samples",
            Box::new(|j| j["n_steps"] = 1_000_000.into()),
            &["vessel 'v0' start", "samples cover"],
        ),
        (
            "one initial state too few",
            Box::new(move |j| {
                j["initial"] =
                    serde_json::to_value(vec![(vec![1.0; 3], vec![0.0; 3]); nv - 1]).unwrap()
            }),
            &["initial", "vessel states"],
        ),
    ];
    if wk_outlet.is_some() {
        ncases.push((
            "a Windkessel's r2 zero",
            Box::new(|j| {
                for o in j["network"]["outlets"].as_array_mut().unwrap() {
                    if let Some(w) = o[1].get_mut("Windkessel") {
                        w["r2"] = 0.0.into();
                        return;
                    }
                }
            }),
            &["r2", "vessel '"],
        ));
    }
    for (label, f, says_what) in ncases {
        let e = json_edited(&np, |j| f(j)).expect_err(label);
        for w in says_what {
            assert!(e.contains(w), "{label}: {e}");
        }
    }
    assert!(
        wk_outlet.is_some(),
        "the random network has a Windkessel outlet"
    );
}

// the vessel edits of `edited_inputs.rs`: the fields of a Vessel are private now, so the only
// edits left are those of its serialized form, which deserialization validates (a non-finite
// number has no JSON form: those go through the constructor)
#[test]
fn vessels_cannot_be_edited_into_an_invalid_state() {
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let (p, _) = tiny();
    let v = p.vessel().clone();
    let back = json_edited(&v, |_| {}).unwrap();
    assert_eq!(back, v);
    let set =
        |k: &'static str, x: serde_json::Value| -> Edit { Box::new(move |j| j[k] = x.clone()) };
    let at = |k: &'static str, i: usize, x: f64| -> Edit { Box::new(move |j| j[k][i] = x.into()) };
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "area0 one value short",
            Box::new(|j| {
                j["a0"].as_array_mut().unwrap().pop();
            }),
            "area0",
        ),
        (
            "beta0 one value long",
            Box::new(|j| j["beta0"].as_array_mut().unwrap().push(1e5.into())),
            "beta0",
        ),
        ("area0 negative", at("a0", 5, -0.5), "area0"),
        ("area0 zero", at("a0", 0, 0.0), "area0"),
        ("beta0 negative", at("beta0", 7, -1e5), "beta0"),
        ("beta1 zero", set("beta1", 0.0.into()), "beta1"),
        ("beta1 negative", set("beta1", (-0.5).into()), "beta1"),
        ("alpha zero", set("alpha", 0.0.into()), "alpha"),
        ("alpha negative", set("alpha", (-1.0).into()), "alpha"),
        ("friction negative", set("kr", (-5.0).into()), "friction"),
        ("density zero", set("rho", 0.0.into()), "density"),
        // (this vessel is built from beta: beta0 and beta1 follow from it)
        (
            "beta0 of a beta vessel edited",
            Box::new(|j| {
                let b = j["beta0"][2].as_f64().unwrap();
                j["beta0"][2] = (1.01 * b).into();
            }),
            "but a vessel built from beta",
        ),
        (
            "beta1 of a beta vessel edited",
            set("beta1", 0.55.into()),
            "a vessel built from beta has beta1 = 1/2",
        ),
        (
            "mesh of another size",
            Box::new(|j| {
                let m =
                    serde_json::to_value(tg1d_core::Mesh::uniform(0.0, 2.0, 10).unwrap()).unwrap();
                j["mesh"] = m;
            }),
            "area0",
        ),
    ];
    for (label, f, says_what) in cases {
        let e = json_edited(&v, |j| f(j)).expect_err(label);
        assert!(e.contains(says_what), "{label}: {e}");
    }
    // non-finite values: refused by the constructor, naming them
    let n = v.mesh().n_nodes();
    let nan_at = |x: &[f64], i: usize, y: f64| {
        let mut x = x.to_vec();
        x[i] = y;
        x
    };
    let build = |a0: Vec<f64>, b0: Vec<f64>, b1: f64, al: f64, kr: f64, rho: f64, pext: f64| {
        Vessel::builder(v.mesh().clone(), a0)
            .beta0(b0)
            .beta1(b1)
            .alpha(al)
            .friction(kr)
            .density(rho)
            .external_pressure(pext)
            .build()
    };
    let (a0, b0) = (v.a0().to_vec(), v.beta0().to_vec());
    let (b1, al, kr, rho, pe) = (v.beta1(), v.alpha(), v.kr(), v.rho(), v.pext());
    for (label, r, name) in [
        (
            "area0 NaN",
            build(
                nan_at(&a0, n / 2, f64::NAN),
                b0.clone(),
                b1,
                al,
                kr,
                rho,
                pe,
            ),
            "area0",
        ),
        (
            "beta0 NaN",
            build(a0.clone(), nan_at(&b0, 7, f64::NAN), b1, al, kr, rho, pe),
            "beta0",
        ),
        (
            "beta0 infinite",
            build(
                a0.clone(),
                nan_at(&b0, 7, f64::INFINITY),
                b1,
                al,
                kr,
                rho,
                pe,
            ),
            "beta0",
        ),
        (
            "beta1 NaN",
            build(a0.clone(), b0.clone(), f64::NAN, al, kr, rho, pe),
            "beta1",
        ),
        (
            "alpha NaN",
            build(a0.clone(), b0.clone(), b1, f64::NAN, kr, rho, pe),
            "alpha",
        ),
        (
            "friction NaN",
            build(a0.clone(), b0.clone(), b1, al, f64::NAN, rho, pe),
            "friction",
        ),
        (
            "friction infinite",
            build(a0.clone(), b0.clone(), b1, al, f64::INFINITY, rho, pe),
            "friction",
        ),
        (
            "density NaN",
            build(a0.clone(), b0.clone(), b1, al, kr, f64::NAN, pe),
            "density",
        ),
        (
            "external pressure NaN",
            build(a0.clone(), b0.clone(), b1, al, kr, rho, f64::NAN),
            "external_pressure",
        ),
    ] {
        let e = must_refuse(&format!("Vessel::new, {label}"), || r.clone());
        says(&e, &[name]);
    }
    assert!(v.clone().with_friction(-1.0).is_err() && v.clone().with_friction(f64::NAN).is_err());
}

// formerly `bug_observations_edited_to_fewer_values_panic` and
// `bug_an_edited_nan_section_gives_j_nan_in_ok_and_a_nan_instant_is_taken_as_t_0`, and the
// observation edits of `edited_inputs.rs`: the fields of Observations are private now, so the
// only edits left are those of the serialized form, which deserialization validates (a
// non-finite number has no JSON form: those go through the constructor)
#[test]
fn observations_cannot_be_edited_into_an_invalid_state() {
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let (p, o) = tiny();
    let n = o.nt() * o.nz();
    let o = o.with_pressure(vec![1.0e5; n], vec![1e-6]).unwrap();
    // the untouched form comes back, and runs
    let back = json_edited(&o, |_| {}).unwrap();
    assert_eq!(back, o);
    misfit(&p, &back).unwrap();
    let pop = |k: &'static str| -> Edit {
        Box::new(move |j| {
            j[k].as_array_mut().unwrap().pop();
        })
    };
    let set =
        |k: &'static str, v: serde_json::Value| -> Edit { Box::new(move |j| j[k] = v.clone()) };
    let at = |k: &'static str, i: usize, v: f64| -> Edit { Box::new(move |j| j[k][i] = v.into()) };
    let cases: Vec<(&str, Edit, &str)> = vec![
        ("area data one short", pop("area"), "observations area"),
        (
            "flux data emptied",
            set("flux", serde_json::json!([])),
            "observations flux",
        ),
        ("area weights one short", pop("weight_area"), "weight_area"),
        (
            "flux weights scalar again",
            set("weight_flux", serde_json::json!([1.0])),
            "weight_flux",
        ),
        (
            "area weight negative",
            at("weight_area", 3, -1.0),
            "weight_area",
        ),
        (
            "pressure data one short",
            pop("pressure"),
            "observations pressure",
        ),
        (
            "pressure weights emptied",
            set("weight_pressure", serde_json::json!([])),
            "weight_pressure",
        ),
        (
            "no section left",
            Box::new(|j| {
                for k in [
                    "z",
                    "area",
                    "flux",
                    "weight_area",
                    "weight_flux",
                    "pressure",
                    "weight_pressure",
                ] {
                    j[k] = serde_json::json!([]);
                }
            }),
            "at least one section",
        ),
    ];
    for (label, f, says_what) in cases {
        let e = json_edited(&o, |j| f(j)).expect_err(label);
        assert!(e.contains(says_what), "{label}: {e}");
    }
    // non-finite sections, instants, data and weights: refused by the constructor, naming them
    let (nz, nt) = (o.nz(), o.nt());
    let with = |i: usize, what: &str, x: f64| {
        let (mut z, mut t) = (o.z().to_vec(), o.t().to_vec());
        let (mut a, mut q) = (o.area().to_vec(), o.flux().to_vec());
        let (mut wa, mut wq) = (o.weight_area().to_vec(), o.weight_flux().to_vec());
        match what {
            "z" => z[i] = x,
            "t" => t[i] = x,
            "area" => a[i] = x,
            "weight_area" => wa[i] = x,
            _ => wq[i] = x,
        }
        Observations::new(z, t, a, std::mem::take(&mut q), wa, wq)
    };
    for (i, what, x, name) in [
        (nz - 1, "z", f64::NAN, "observations z"),
        (0, "z", f64::INFINITY, "observations z"),
        (nt - 1, "t", f64::NAN, "observations t"),
        (1, "t", f64::NEG_INFINITY, "observations t"),
        (3, "area", f64::INFINITY, "observations area"),
        (3, "weight_area", f64::NAN, "weight_area"),
        (3, "weight_flux", f64::INFINITY, "weight_flux"),
    ] {
        let e = must_refuse(&format!("Observations::new, {what}[{i}] = {x}"), || {
            with(i, what, x)
        });
        says(&e, &[name]);
    }
    let e = must_refuse("with_pressure, a datum infinite", || {
        o.with_pressure(vec![f64::INFINITY; nz * nt], vec![1e-6])
    });
    says(&e, &["observations pressure"]);
}

// formerly `bug_finite_data_or_weights_accepted_by_observations_new_make_j_infinite_in_ok`
#[test]
fn huge_finite_data_or_weights_never_give_an_infinite_j_in_ok() {
    let (p, _) = tiny();
    // every value here passes Observations::new (finite data, finite weights >= 0)
    for (label, area, wa) in [
        ("weight 1e200", 0.9, 1e200),
        ("datum 1e200", 1e200, 1.0),
        ("weight 1e155", 0.9, 1e155),
    ] {
        let o = Observations::new(
            vec![0.5],
            vec![0.0],
            vec![area],
            vec![0.0],
            vec![wa],
            vec![1.0],
        )
        .unwrap();
        match catch(|| gradient(&p, &o, None)) {
            Err(pm) => panic!("{label}: panics: {pm}"),
            Ok(Err(e)) => println!("{label}: refused: {e}"),
            Ok(Ok((m, g, _))) => {
                let finite = all_finite(&input_vector_values(&g));
                assert!(
                    misfit_finite(&m) && finite,
                    "{label}: Ok with J = {:?}, every gradient entry finite: {finite}",
                    m
                );
            }
        }
    }
}

// formerly `bug_j_rel_and_explained_are_nan_in_ok_when_nothing_is_measured`
#[test]
fn nothing_measured_is_refused_not_a_nan_j_rel_in_ok() {
    let (p, _) = tiny();
    for (label, o) in [
        (
            "all weights 0",
            Observations::new(
                vec![0.5],
                vec![0.0],
                vec![0.9],
                vec![0.1],
                vec![0.0],
                vec![0.0],
            ),
        ),
        (
            "all data NaN",
            Observations::new(
                vec![0.5],
                vec![0.0],
                vec![f64::NAN],
                vec![f64::NAN],
                vec![1.0],
                vec![1.0],
            ),
        ),
    ] {
        // refused by the constructor (nothing is measured), or else by the misfit
        let o = match o {
            Err(e) => {
                says(&e, &["nothing is measured"]);
                continue;
            }
            Ok(o) => o,
        };
        match catch(|| misfit(&p, &o)) {
            Err(pm) => panic!("{label}: panics: {pm}"),
            Ok(Err(e)) => println!("{label}: refused: {e}"),
            Ok(Ok(m)) => assert!(misfit_finite(&m), "{label}: Ok({m:?})"),
        }
    }
}

// formerly `bug_tangent_accepts_a_non_finite_direction_and_a_windkessel_direction_of_any_length`
#[test]
fn tangent_refuses_a_non_finite_direction_and_a_windkessel_direction_of_the_wrong_length() {
    let (p, o) = tiny();
    let mut d = InputVector::zeros_for(&p);
    d.a0[3] = f64::NAN;
    let e = must_refuse("tangent, direction a0[3] = NaN", || {
        tangent(&p, &o, &d).map(|t| t.dj)
    });
    says(&e, &["direction a0"]);
    let pw = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::FluxWindkessel, 40);
    let ow = tg1d_tests::small_observations(&pw);
    let mut d = InputVector::zeros_for(&pw);
    d.windkessel = vec![1.0, 1.0];
    let e = must_refuse("tangent, direction windkessel with 2 entries", || {
        tangent(&pw, &ow, &d).map(|t| t.dj)
    });
    says(&e, &["direction windkessel"]);
}

// formerly `bug_mesh_from_nodes_accepts_an_element_size_that_overflows`
#[test]
fn mesh_from_nodes_refuses_an_element_size_that_overflows() {
    let e = must_refuse("Mesh::from_nodes([-1e308, 1e308, 1.5e308])", || {
        Mesh::from_nodes(vec![-1e308, 1e308, 1.5e308]).map(|m| m.h().to_vec())
    });
    says(&e, &["nodes"]);
}

// formerly `bug_mesh_uniform_panics_on_a_huge_element_count_and_blames_nodes_for_bad_start_or_length`
#[test]
fn mesh_uniform_refuses_a_huge_element_count_and_never_blames_nodes() {
    let e = must_refuse("Mesh::uniform(0, 1, usize::MAX)", || {
        Mesh::uniform(0.0, 1.0, usize::MAX).map(|m| m.n_nodes())
    });
    says(&e, &["n_elements"]);
    // valid start, length and n_elements whose nodes are not representable: the error speaks of
    // `nodes` ("sort them and remove duplicates"), which the caller never gave
    for (start, length, n) in [(1e10, 1e-9, 1000), (1e308, 1e308, 4)] {
        let e = must_refuse(
            &format!("Mesh::uniform({start:e}, {length:e}, {n})"),
            || Mesh::uniform(start, length, n).map(|m| m.n_nodes()),
        );
        assert!(
            input_name(&e) != Some("nodes"),
            "the error blames `nodes`: {e}"
        );
    }
}

// formerly `bug_vessel_with_beta_reports_an_out_of_range_product_as_beta0`
#[test]
fn vessel_with_beta_blames_beta_for_an_out_of_range_beta0() {
    let m = Mesh::uniform(0.0, 1.0, 4).unwrap();
    let e = must_refuse("Vessel::with_beta(area0 = 1e300, beta = 1e10)", || {
        Vessel::builder(m.clone(), vec![1e300; 5])
            .beta(1e10)
            .friction(0.0)
            .build()
    });
    let msg = e.to_string();
    assert!(
        msg.contains("`beta`") || msg.contains("2 rho A0 beta"),
        "names only an argument the caller did not give: {msg}"
    );
}

/// `f` on another thread; fails the test if it does not return within `secs` (the thread is
/// left to the end of the process).
fn within<T: Send + 'static>(label: &str, secs: u64, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(std::time::Duration::from_secs(secs))
        .unwrap_or_else(|_| {
            panic!("{label}: no answer within {secs} s (does it run all the steps?)")
        })
}

// formerly `bug_a_huge_n_steps_panics_instead_of_an_error`
#[test]
fn a_huge_n_steps_is_refused_promptly_not_a_panic() {
    let (p, _) = tiny();
    // (a problem's fields are private: the step count is checked when the problem is made)
    let q = p
        .clone()
        .with_conditions(Condition::NonReflecting, p.outlet().clone())
        .unwrap();
    within("Problem::with_n_steps", 20, move || {
        must_refuse("Problem::with_n_steps(usize::MAX / 2)", || {
            q.with_n_steps(usize::MAX / 2).map(|_| ())
        })
    });
    // Problem::new accepts the same n_steps with periodic samples
    let s = series_mut(&mut p.inlet().clone())
        .with_periodic("inlet", true)
        .unwrap();
    let q = Problem::new(
        p.vessel().clone(),
        Condition::Flux(s),
        Condition::NonReflecting,
        1e-5,
        usize::MAX / 2,
        None,
    );
    if let Ok(q) = q {
        within("simulate periodic", 20, move || {
            must_refuse("simulate, periodic inlet, n_steps = usize::MAX / 2", || {
                simulate(&q, 1).map(|_| ())
            })
        });
    }
}

// formerly `bug_estimate_with_finite_bounds_wider_than_f64_range_makes_up_a_nan`
#[test]
fn estimate_within_finite_bounds_wider_than_the_f64_range_keeps_x_finite() {
    let (p, o) = tiny();
    let opts = EstimateOptions {
        max_iter: 3,
        global_search: GlobalSearch::Off,
        ..Default::default()
    };
    let b = [Bounds {
        param: Param::Alpha,
        lo: vec![-1e308],
        hi: vec![1e308],
    }];
    match catch(|| estimate(&p, &o, &b, None, &opts, None)) {
        Err(pm) => panic!("panics: {pm}"),
        Ok(Ok(r)) => assert!(all_finite(&r.x), "Ok with x = {:?}", r.x),
        Ok(Err(e)) => panic!("valid bounds [-1e308, 1e308] and start 1.1 give: {e}"),
    }
}

// formerly `bug_estimate_accepts_an_infinite_start_inside_infinite_bounds`
#[test]
fn estimate_refuses_an_infinite_start_inside_infinite_bounds() {
    let (p, o) = tiny();
    let opts = EstimateOptions {
        max_iter: 1,
        global_search: GlobalSearch::Off,
        ..Default::default()
    };
    let b = [Bounds {
        param: Param::Alpha,
        lo: vec![1.0],
        hi: vec![f64::INFINITY],
    }];
    let e = must_refuse("estimate, alpha in [1, inf], x0 = inf", || {
        estimate(&p, &o, &b, Some(vec![f64::INFINITY]), &opts, None).map(|r| r.x)
    });
    says(&e, &["start of alpha"]);
}

// formerly `bug_the_global_scan_evaluates_outside_the_bounds_when_hi_over_lo_overflows`
#[test]
fn the_global_scan_stays_inside_the_bounds_when_hi_over_lo_overflows() {
    let (p, o) = tiny();
    // friction in [1e-309, 10]: the log-spaced grid exp(ln lo + f ln(hi/lo)) overflows
    let b = [Bounds {
        param: Param::Friction,
        lo: vec![1e-309],
        hi: vec![10.0],
    }];
    let q = p
        .clone()
        .with_vessel(p.vessel().clone().with_friction(1.0).unwrap())
        .unwrap();
    let r = estimate(
        &q,
        &o,
        &b,
        None,
        &EstimateOptions {
            max_iter: 1,
            ..Default::default()
        },
        None,
    )
    .unwrap();
    println!(
        "n_scan {}, n_outside_bounds {}",
        r.n_scan, r.n_outside_bounds
    );
    assert_eq!(
        r.n_outside_bounds, 0,
        "the scan asked for evaluations outside the bounds"
    );
}
