//! The validations without a test elsewhere (docs/validation.md lists every one).

use tg1d_core::adjoint::{gradient, misfit, tangent, InputVector};
use tg1d_core::model::{Condition, Problem, Vessel, Windkessel};
use tg1d_core::observe::Observations;
use tg1d_core::optim::{estimate, Bounds, EstimateOptions, GlobalSearch, Regularization};
use tg1d_core::params::{Param, ParamSet};
use tg1d_core::{Mesh, Tg1dError};
use tg1d_tests::hardening::*;

/// The error of `r`, printed with its label; panics on `Ok` or on a panic.
fn refusal<T>(label: &str, r: impl FnOnce() -> Result<T, Tg1dError>) -> Tg1dError {
    match catch(r) {
        Err(p) => panic!("{label}: panics: {p}"),
        Ok(Ok(_)) => panic!("{label}: expected an error, got Ok"),
        Ok(Err(e)) => {
            println!("validation [{label}] {}: {e}", variant(&e));
            e
        }
    }
}

fn is_input(e: &Tg1dError, name: &str) -> bool {
    matches!(e, Tg1dError::Input { name: n, .. } if n == name)
}

fn base_vessel(n_el: usize) -> (Mesh, Vec<f64>) {
    (Mesh::uniform(0.0, 2.0, n_el).unwrap(), vec![0.8; n_el + 1])
}

#[test]
fn validation_of_vessels_built_from_beta_and_of_set_area0() {
    let (m, a0) = base_vessel(10);
    for beta in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = refusal("with_beta beta", || {
            Vessel::builder(m.clone(), a0.clone())
                .beta(beta)
                .friction(0.0)
                .build()
        });
        assert!(is_input(&e, "beta"), "{e:?}");
        says(&e, &["`beta`", "must be a finite number > 0"]);
    }
    let e = refusal("with_beta density", || {
        Vessel::builder(m.clone(), a0.clone())
            .beta(2e5)
            .friction(0.0)
            .density(-1.0)
            .build()
    });
    assert!(is_input(&e, "density"));
    let e = refusal("with_beta area0", || {
        Vessel::builder(m.clone(), vec![0.8; 3])
            .beta(2e5)
            .friction(0.0)
            .build()
    });
    assert!(is_input(&e, "area0"));
    says(&e, &["has 3 values but the mesh has 11 nodes"]);
    let mut v = Vessel::builder(m.clone(), a0.clone())
        .beta(2e5)
        .friction(0.0)
        .build()
        .unwrap();
    let e = refusal("set_area0 length", || v.clone().set_area0(vec![0.8; 12]));
    assert!(is_input(&e, "area0"));
    let mut bad = a0.clone();
    bad[4] = -0.1;
    let e = refusal("set_area0 value", || v.set_area0(bad.clone()));
    says(&e, &["area0", "node 4", "-0.1"]);
    // a valid set_area0 keeps beta0 = 2 rho A0 beta
    v.set_area0(vec![0.5; 11]).unwrap();
    assert_eq!(v.beta0(), Vessel::beta0_from_beta(&[0.5; 11], 1.0, 2e5));
}

#[test]
fn validation_of_windkessels() {
    for (r1, c, r2, p_out, name) in [
        (-1.0, 1e-5, 1e4, 0.0, "windkessel r1"),
        (f64::NAN, 1e-5, 1e4, 0.0, "windkessel r1"),
        (1e3, 0.0, 1e4, 0.0, "windkessel c"),
        (1e3, 1e-5, -1e4, 0.0, "windkessel r2"),
        (1e3, 1e-5, 1e4, f64::INFINITY, "windkessel p_out"),
    ] {
        let e = refusal(name, || Windkessel::new(r1, c, r2, p_out));
        assert!(is_input(&e, name), "{e:?}");
    }
    // r1 = 0 (no proximal resistance) is allowed
    Windkessel::new(0.0, 1e-5, 1e4, 0.0).unwrap();
    // through Problem::new: a hand-built Windkessel is validated, and only an outlet may be one
    let (m, a0) = base_vessel(10);
    let v = Vessel::builder(m, a0)
        .beta(2e5)
        .friction(0.0)
        .build()
        .unwrap();
    let w = Windkessel {
        r1: 1e3,
        c: -1e-5,
        r2: 1e4,
        p_out: 0.0,
    };
    let e = refusal("Problem::new Windkessel", || {
        Problem::new(
            v.clone(),
            Condition::NonReflecting,
            Condition::Windkessel(w),
            1e-5,
            10,
            None,
        )
    });
    assert!(is_input(&e, "windkessel c"));
    let w = Windkessel::new(1e3, 1e-5, 1e4, 0.0).unwrap();
    let e = refusal("Problem::new Windkessel inlet", || {
        Problem::new(
            v,
            Condition::Windkessel(w),
            Condition::NonReflecting,
            1e-5,
            10,
            None,
        )
    });
    assert!(is_input(&e, "inlet"));
    says(&e, &["outlet condition", "use it as the outlet"]);
}

#[test]
fn validation_of_problems_changed_after_they_were_made() {
    // (a problem's fields are private: each `with_*` change is checked against the rest)
    let p = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::FluxPressure, 40);
    let n = p.vessel().mesh().n_nodes();
    type Change = Box<dyn Fn(Problem) -> tg1d_core::Result<Problem>>;
    let ok_q = vec![0.0; n];
    let ok_a = p.vessel().a0().to_vec();
    let cases: Vec<(&str, &str, Change)> = vec![
        (
            "initial area length",
            "initial area",
            Box::new(move |q: Problem| q.with_initial(Some((vec![0.8; 2], ok_q.clone())))),
        ),
        (
            "initial flux length",
            "initial flux",
            Box::new(move |q: Problem| q.with_initial(Some((ok_a.clone(), vec![0.0; 2])))),
        ),
        ("dt", "dt", Box::new(|q: Problem| q.with_time(-1.0, 40))),
        (
            "n_steps",
            "n_steps",
            Box::new(|q: Problem| q.with_n_steps(0)),
        ),
    ];
    for (label, name, f) in cases {
        let e = refusal(label, || f(p.clone()));
        assert!(is_input(&e, name), "{label}: {e:?}");
        if name.contains("area") || name.contains("beta0") || name.contains("flux") {
            says(&e, &[&format!("mesh has {n} nodes")]);
        }
    }
    // more steps than the samples cover: a Data error naming the end, the time and the step
    let e = refusal("BcData coverage", || {
        p.clone().with_n_steps(3 * p.n_steps())
    });
    assert!(
        matches!(&e, Tg1dError::Data { name, .. } if name == "inlet flux"),
        "{e:?}"
    );
    says(
        &e,
        &[
            "samples cover t in",
            "the run needs values for t in",
            "give samples over the whole run",
        ],
    );
}

#[test]
fn validation_of_observations() {
    let ok = || {
        (
            vec![0.5, 1.0],
            vec![0.0, 1e-4, 2e-4],
            vec![0.8; 6],
            vec![0.0; 6],
            vec![1.0],
            vec![1.0],
        )
    };
    let cases: Vec<(
        &str,
        &str,
        &[&str],
        Box<dyn Fn() -> Result<Observations, Tg1dError>>,
    )> = vec![
        (
            "no section",
            "observations",
            &["at least one section"],
            Box::new(|| Observations::new(vec![], vec![0.0], vec![], vec![], vec![1.0], vec![1.0])),
        ),
        (
            "no instant",
            "observations",
            &["0 instants"],
            Box::new(|| Observations::new(vec![0.5], vec![], vec![], vec![], vec![1.0], vec![1.0])),
        ),
        (
            "section NaN",
            "observations z",
            &["section 1 is NaN"],
            Box::new(move || {
                let (mut z, t, a, q, wa, wq) = ok();
                z[1] = f64::NAN;
                Observations::new(z, t, a, q, wa, wq)
            }),
        ),
        (
            "instant inf",
            "observations t",
            &["instant 2 is inf"],
            Box::new(move || {
                let (z, mut t, a, q, wa, wq) = ok();
                t[2] = f64::INFINITY;
                Observations::new(z, t, a, q, wa, wq)
            }),
        ),
        (
            "area shape",
            "observations area",
            &["has 5 values", "(nt, nz) = (3, 2)"],
            Box::new(move || {
                let (z, t, mut a, q, wa, wq) = ok();
                a.pop();
                Observations::new(z, t, a, q, wa, wq)
            }),
        ),
        (
            "flux infinite",
            "observations flux",
            &[
                "instant 1, section 1 is infinite",
                "use NaN for a missing value",
            ],
            Box::new(move || {
                let (z, t, a, mut q, wa, wq) = ok();
                q[3] = f64::NEG_INFINITY;
                Observations::new(z, t, a, q, wa, wq)
            }),
        ),
        (
            "weight shape",
            "weight_area",
            &["has 2 values", "give a scalar or an (nt, nz)"],
            Box::new(move || {
                let (z, t, a, q, _, wq) = ok();
                Observations::new(z, t, a, q, vec![1.0, 1.0], wq)
            }),
        ),
        (
            "weight negative",
            "weight_flux",
            &["finite and >= 0", "instant 2, section 0 has -1"],
            Box::new(move || {
                let (z, t, a, q, wa, _) = ok();
                let mut w = vec![1.0; 6];
                w[4] = -1.0;
                Observations::new(z, t, a, q, wa, w)
            }),
        ),
        (
            "weight NaN",
            "weight_area",
            &["finite and >= 0"],
            Box::new(move || {
                let (z, t, a, q, _, wq) = ok();
                Observations::new(z, t, a, q, vec![f64::NAN], wq)
            }),
        ),
    ];
    for (label, name, parts, f) in cases {
        let e = refusal(label, f);
        assert!(is_input(&e, name), "{label}: {e:?}");
        says(&e, parts);
    }
    // pressure measurements
    let o = || {
        Observations::new(
            vec![0.5, 1.0],
            vec![0.0, 1e-4, 2e-4],
            vec![0.8; 6],
            vec![0.0; 6],
            vec![1.0],
            vec![1.0],
        )
        .unwrap()
    };
    let e = refusal("pressure shape", || {
        o().with_pressure(vec![0.0; 5], vec![1.0])
    });
    assert!(is_input(&e, "observations pressure"));
    says(&e, &["has 5 values; expected (nt, nz) = (3, 2) = 6 values"]);
    let e = refusal("pressure infinite", || {
        o().with_pressure(vec![0.0, 0.0, f64::INFINITY, 0.0, 0.0, 0.0], vec![1.0])
    });
    says(&e, &["instant 1, section 0 is infinite", "use NaN"]);
    let e = refusal("pressure weight shape", || {
        o().with_pressure(vec![0.0; 6], vec![1.0; 2])
    });
    assert!(is_input(&e, "weight_pressure"));
    let e = refusal("pressure weight negative", || {
        o().with_pressure(vec![0.0; 6], vec![-1e-3])
    });
    assert!(is_input(&e, "weight_pressure"));
    says(&e, &["finite and >= 0"]);
    // bound to a run: outside the vessel, outside the run
    let p = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::FluxPressure, 40);
    let t_end = p.dt() * p.n_steps() as f64;
    let o = Observations::new(
        vec![0.5, 2.5],
        vec![0.0],
        vec![0.8; 2],
        vec![0.0; 2],
        vec![1.0],
        vec![1.0],
    )
    .unwrap();
    let e = refusal("section outside the vessel", || misfit(&p, &o));
    assert!(is_input(&e, "observations z"));
    says(
        &e,
        &[
            "section 1 at z = 2.5 lies outside the vessel [0, 2]",
            "measure inside the mesh",
        ],
    );
    let o = Observations::new(
        vec![0.5],
        vec![0.0, 2.0 * t_end],
        vec![0.8; 2],
        vec![0.0; 2],
        vec![1.0],
        vec![1.0],
    )
    .unwrap();
    let e = refusal("instant after the run", || gradient(&p, &o, None));
    assert!(is_input(&e, "observations t"));
    says(&e, &["instant 1", "lies outside the run", "lengthen it"]);
    let o = Observations::new(
        vec![0.5],
        vec![-1e-3],
        vec![0.8],
        vec![0.0],
        vec![1.0],
        vec![1.0],
    )
    .unwrap();
    let e = refusal("instant before the run", || {
        tangent(&p, &o, &InputVector::zeros_for(&p))
    });
    assert!(is_input(&e, "observations t"));
}

/// NaN data are measurements not taken: the same J and gradient as weight 0 there, bit for bit.
#[test]
fn validation_nan_data_are_missing_measurements() {
    let p = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::FluxPressure, 60);
    let t_end = p.dt() * p.n_steps() as f64;
    let z = vec![0.3, 1.1, 1.7];
    let t: Vec<f64> = (0..5).map(|k| k as f64 * t_end / 4.0).collect();
    let a: Vec<f64> = (0..15).map(|k| 0.7 + 0.01 * k as f64).collect();
    let q: Vec<f64> = (0..15).map(|k| 0.1 * k as f64).collect();
    let (mut a_nan, mut q_nan) = (a.clone(), q.clone());
    a_nan[4] = f64::NAN;
    q_nan[9] = f64::NAN;
    let (mut wa, mut wq) = (vec![1.0; 15], vec![0.1; 15]);
    wa[4] = 0.0;
    wq[9] = 0.0;
    let with_nan =
        Observations::new(z.clone(), t.clone(), a_nan, q_nan, vec![1.0], vec![0.1]).unwrap();
    let with_zero = Observations::new(z, t, a, q, wa, wq).unwrap();
    let (m1, g1, _) = gradient(&p, &with_nan, None).unwrap();
    let (m2, g2, _) = gradient(&p, &with_zero, None).unwrap();
    println!("J with NaN {:e}, with weight 0 {:e}", m1.j, m2.j);
    assert!(m1.j.is_finite() && m1.j.to_bits() == m2.j.to_bits());
    assert_eq!(input_vector_bits(&g1), input_vector_bits(&g2));
}

#[test]
fn validation_of_memory_budgets_and_tangent_directions() {
    let p = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::FluxPressure, 50);
    let o = tg1d_tests::small_observations(&p);
    let e = refusal("memory_budget", || gradient(&p, &o, Some(0)));
    assert!(is_input(&e, "memory_budget"), "{e:?}");
    let lo = asked_budget(&e).expect("the error says how many bytes to give");
    for b in [1, lo - 1] {
        let e = refusal("memory_budget", || gradient(&p, &o, Some(b)));
        assert!(is_input(&e, "memory_budget"), "{e:?}");
        says(&e, &[&format!("give at least {lo} bytes")]);
    }
    // the amount the message asks for passes, and gives the full-history result
    let (m, g, st) = gradient(&p, &o, Some(lo)).unwrap();
    let (m0, g0, _) = gradient(&p, &o, None).unwrap();
    assert!(st.bytes_held <= lo && st.slots >= 1);
    assert!(m.j.to_bits() == m0.j.to_bits() && input_vector_bits(&g) == input_vector_bits(&g0));
    let e = refusal("estimate memory_budget", || {
        let b = [Bounds {
            param: Param::Alpha,
            lo: vec![1.0],
            hi: vec![1.2],
        }];
        estimate(
            &p,
            &o,
            &b,
            None,
            &EstimateOptions {
                memory_budget: Some(10),
                global_search: GlobalSearch::Off,
                max_iter: 1,
                ..Default::default()
            },
            None,
        )
    });
    assert!(is_input(&e, "memory_budget"));
    // directions shaped unlike the problem
    for (label, f) in [
        (
            "direction a0",
            Box::new(|d: &mut InputVector| d.a0.pop().map(|_| ()).unwrap())
                as Box<dyn Fn(&mut InputVector)>,
        ),
        (
            "direction beta0",
            Box::new(|d: &mut InputVector| d.beta0.push(0.0)),
        ),
        (
            "direction initial_area",
            Box::new(|d: &mut InputVector| d.initial_area.clear()),
        ),
        (
            "direction initial_flux",
            Box::new(|d: &mut InputVector| d.initial_flux.push(0.0)),
        ),
        (
            "direction inlet",
            Box::new(|d: &mut InputVector| d.inlet.push(0.0)),
        ),
        (
            "direction outlet",
            Box::new(|d: &mut InputVector| d.outlet.clear()),
        ),
    ] {
        let mut d = InputVector::zeros_for(&p);
        f(&mut d);
        let e = refusal(label, || tangent(&p, &o, &d));
        assert!(is_input(&e, label), "{e:?}");
        says(&e, &["entries, expected"]);
    }
}

#[test]
fn validation_of_parameter_names_and_values() {
    let e = refusal("Param::parse", || Param::parse("stiffness"));
    assert!(is_input(&e, "parameter name"));
    says(
        &e,
        &[
            "unknown parameter \"stiffness\"",
            "known names: beta, beta0, area0",
        ],
    );
    let pb = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::PressureNonReflecting, 20);
    let with_beta = {
        let m = pb.vessel().mesh().clone();
        let n = m.n_nodes();
        let v = Vessel::builder(m, vec![0.8; n])
            .beta(2e5)
            .alpha(1.05)
            .friction(0.8)
            .build()
            .unwrap();
        pb.clone()
            .with_initial(None)
            .unwrap()
            .with_vessel(v)
            .unwrap()
    };
    let cases: [(&str, &Problem, Param, &[&str]); 7] = [
        (
            "beta on a beta0 vessel",
            &pb,
            Param::Beta,
            &["built with beta0, not beta", "ask for \"beta0\""],
        ),
        (
            "beta0 on a beta vessel",
            &with_beta,
            Param::Beta0,
            &["built with beta", "ask for \"beta\""],
        ),
        (
            "beta1 on a beta vessel",
            &with_beta,
            Param::Beta1,
            &["fixes beta1 = 1/2"],
        ),
        (
            "outlet on a non-reflecting outlet",
            &pb,
            Param::Outlet,
            &["outlet condition is non-reflecting", "no data to estimate"],
        ),
        (
            "r1 without a Windkessel",
            &pb,
            Param::R1,
            &["not a Windkessel"],
        ),
        (
            "c without a Windkessel",
            &pb,
            Param::C,
            &["not a Windkessel"],
        ),
        (
            "r2 without a Windkessel",
            &pb,
            Param::R2,
            &["not a Windkessel"],
        ),
    ];
    for (label, p, par, parts) in cases {
        let e = refusal(label, || ParamSet::new(p, &[par]));
        assert!(is_input(&e, par.name()), "{label}: {e:?}");
        says(&e, parts);
    }
    let nr_in = pb
        .clone()
        .with_conditions(Condition::NonReflecting, pb.outlet().clone())
        .unwrap();
    let e = refusal("inlet on a non-reflecting inlet", || {
        ParamSet::new(&nr_in, &[Param::Inlet])
    });
    assert!(is_input(&e, "inlet"));
    let e = refusal("named twice", || {
        ParamSet::new(&pb, &[Param::Alpha, Param::Friction, Param::Alpha])
    });
    says(&e, &["\"alpha\" is named twice"]);
    let e = refusal("no parameter", || ParamSet::new(&pb, &[]));
    says(&e, &["name at least one parameter"]);
    // values out of the model's domain, and wrong lengths
    let set = ParamSet::new(&pb, &[Param::Alpha, Param::Friction, Param::Beta0]).unwrap();
    let n = pb.vessel().mesh().n_nodes();
    let e = refusal("theta length", || set.apply(&pb, &[1.0, 0.0]));
    says(&e, &["theta", &format!("has 2 values, expected {}", 2 + n)]);
    let mut th = set.get(&pb).unwrap();
    th[0] = 0.0;
    let e = refusal("alpha value", || set.apply(&pb, &th));
    assert!(is_input(&e, "alpha"));
    let mut th = set.get(&pb).unwrap();
    th[1] = -1.0;
    let e = refusal("friction value", || set.apply(&pb, &th));
    assert!(is_input(&e, "friction"));
    let mut th = set.get(&pb).unwrap();
    th[5] = f64::NAN;
    let e = refusal("beta0 value", || set.apply(&pb, &th));
    says(&e, &["beta0", "node 3 has NaN"]);
    let e = refusal("Param::set length", || {
        Param::Inlet.set(&mut pb.clone(), &[1.0])
    });
    assert!(is_input(&e, "inlet"));
    let e = refusal("inlet sample value", || {
        let k = Param::Inlet.get(&pb).unwrap().len();
        Param::Inlet.set(&mut pb.clone(), &vec![f64::INFINITY; k])
    });
    says(&e, &["sample 0 is inf"]);
}

#[test]
fn validation_of_estimation_bounds_starts_and_options() {
    let p = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::FluxPressure, 60);
    let o = tg1d_tests::small_observations(&p);
    let n = p.vessel().mesh().n_nodes();
    let run = |b: Vec<Bounds>, x0: Option<Vec<f64>>, opts: EstimateOptions| {
        estimate(&p, &o, &b, x0, &opts, None)
    };
    let off = || EstimateOptions {
        global_search: GlobalSearch::Off,
        max_iter: 1,
        ..Default::default()
    };
    let alpha = |lo: Vec<f64>, hi: Vec<f64>| {
        vec![Bounds {
            param: Param::Alpha,
            lo,
            hi,
        }]
    };
    let e = refusal("bounds length", || {
        run(
            vec![Bounds {
                param: Param::Area0,
                lo: vec![0.1; 3],
                hi: vec![2.0],
            }],
            None,
            off(),
        )
    });
    assert!(is_input(&e, "bounds of area0"));
    says(
        &e,
        &[
            "lower bound has 3 values",
            &format!("give one value or {n}"),
        ],
    );
    let e = refusal("bounds NaN", || {
        run(alpha(vec![f64::NAN], vec![2.0]), None, off())
    });
    assert!(is_input(&e, "bounds of alpha"));
    says(&e, &["component 0: lo = NaN"]);
    let e = refusal("bounds crossed", || {
        run(alpha(vec![2.0], vec![1.0]), None, off())
    });
    says(&e, &["lo = 2 > hi = 1", "give lo <= hi"]);
    let e = refusal("x0 length", || {
        run(alpha(vec![1.0], vec![2.0]), Some(vec![1.0, 1.0]), off())
    });
    assert!(is_input(&e, "x0"));
    says(&e, &["has 2 values, expected 1"]);
    let e = refusal("x0 NaN", || {
        run(alpha(vec![1.0], vec![2.0]), Some(vec![f64::NAN]), off())
    });
    assert!(is_input(&e, "start of alpha"));
    let e = refusal("x0 outside", || {
        run(alpha(vec![1.0], vec![2.0]), Some(vec![3.0]), off())
    });
    says(
        &e,
        &[
            "component 0 = 3 lies outside its bounds [1, 2]",
            "widen them",
        ],
    );
    let area = || {
        vec![Bounds {
            param: Param::Area0,
            lo: vec![0.1],
            hi: vec![5.0],
        }]
    };
    for g in [-1.0, f64::NAN, f64::INFINITY] {
        let e = refusal("regularization weight", || {
            run(
                area(),
                None,
                EstimateOptions {
                    regularization: Regularization::Smooth(g),
                    ..off()
                },
            )
        });
        assert!(is_input(&e, "regularization"));
        says(&e, &["weight must be finite and >= 0"]);
    }
    let e = refusal("global_search components", || {
        run(
            area(),
            None,
            EstimateOptions {
                global_search: GlobalSearch::Scan(4),
                regularization: Regularization::None,
                ..off()
            },
        )
    });
    assert!(is_input(&e, "global_search"));
    says(
        &e,
        &[
            "at most 2 parameter components with finite bounds",
            "GlobalSearch::Off",
        ],
    );
    let e = refusal("global_search infinite bounds", || {
        run(
            alpha(vec![1.0], vec![f64::INFINITY]),
            None,
            EstimateOptions {
                global_search: GlobalSearch::Scan(4),
                ..off()
            },
        )
    });
    assert!(is_input(&e, "global_search"));
    for (label, opts, part) in [
        (
            "maxcor 0",
            EstimateOptions { maxcor: 0, ..off() },
            "maxcor must be at least 1",
        ),
        (
            "maxls 0",
            EstimateOptions { maxls: 0, ..off() },
            "maxls must be at least 1",
        ),
        (
            "gtol NaN",
            EstimateOptions {
                gtol: f64::NAN,
                ..off()
            },
            "gtol = NaN is invalid",
        ),
        (
            "ftol negative",
            EstimateOptions {
                ftol: -1.0,
                ..off()
            },
            "ftol = -1 is invalid",
        ),
    ] {
        let e = refusal(label, || run(alpha(vec![1.0], vec![2.0]), None, opts));
        assert!(matches!(e, Tg1dError::Estimation(_)), "{e:?}");
        says(&e, &[part]);
    }
}
