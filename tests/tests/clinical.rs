#![allow(clippy::needless_range_loop)] // index loops mirror the per-vessel sums
//! Clinical data as misfit terms (docs/model.md §5.1): each term's gradient against central
//! differences on a single vessel and on a bifurcation, the dot product of the tangent model
//! against the adjoint with every term, a Taylor test, the soft maximum's bias against the
//! true extremes of a physiological pulse, and the validation of the data.

use tg1d_core::adjoint::{
    gradient, gradient_network, misfit, misfit_network, tangent, tangent_network, GradientRun,
    InputVector,
};
use tg1d_core::clinical::{Clinical, CuffPressure, FlowSplit, MeanFlow, DEFAULT_SHARPNESS, MMHG};
use tg1d_core::forward::simulate;
use tg1d_core::model::{Condition, Problem, Series, Vessel, Windkessel};
use tg1d_core::network::{Junction, JunctionPressure, NetProblem, Network};
use tg1d_core::observe::Observations;
use tg1d_core::{Mesh, Tg1dError};
use tg1d_tests::perturb::{net_dot as dot, net_perturbed, perturbed, refs};
use tg1d_tests::{small_observations, small_problem, Ends, Rng};

const N_STEPS: usize = 300;
const DT: f64 = 2e-5;
const T_END: f64 = DT * N_STEPS as f64;
const WIN: (f64, f64) = (0.1 * T_END, 0.95 * T_END);

fn cuff(z: f64, sys: f64, dia: f64) -> Clinical {
    Clinical::Cuff(CuffPressure {
        z,
        window: WIN,
        systolic: sys,
        diastolic: dia,
        weight_systolic: 1e-3,
        weight_diastolic: 2e-3,
        sharpness: DEFAULT_SHARPNESS,
    })
}

fn mean_flow(z: f64, value: f64) -> Clinical {
    Clinical::MeanFlow(MeanFlow {
        z,
        window: WIN,
        value,
        weight: 0.5,
    })
}

fn split(z: f64, reference: Option<&str>, reference_z: f64, fraction: f64) -> Clinical {
    Clinical::FlowSplit(FlowSplit {
        z,
        reference_vessel: reference.map(str::to_string),
        reference_z,
        window: WIN,
        fraction,
        weight: 3.0,
    })
}

/// The single-vessel problem (tapered, stenosed, Windkessel outlet) and its clinical terms.
fn single() -> Problem {
    small_problem(0.55, Ends::FluxWindkessel, N_STEPS)
}

fn single_terms() -> Vec<(&'static str, Vec<Clinical>)> {
    vec![
        ("systolic", vec![cuff(1.37, 3.0e4, f64::NAN)]),
        ("diastolic", vec![cuff(0.5, f64::NAN, 2.0e4)]),
        ("cuff at a node", vec![cuff(2.0, 3.0e4, 2.0e4)]),
        ("mean flow", vec![mean_flow(0.7, 4.0)]),
        ("split in one vessel", vec![split(1.9, None, 0.03, 0.8)]),
        ("the whole run (steps 0 and Nt in the windows)", whole_run()),
    ]
}

/// A cuff and a mean flow whose windows are the whole run.
fn whole_run() -> Vec<Clinical> {
    let mut c = cuff(1.2, 3.0e4, 2.0e4);
    let mut m = mean_flow(0.2, 4.0);
    for w in [&mut c, &mut m] {
        match w {
            Clinical::Cuff(x) => x.window = (0.0, T_END),
            Clinical::MeanFlow(x) => x.window = (0.0, T_END),
            Clinical::FlowSplit(_) => unreachable!(),
        }
    }
    vec![c, m]
}

fn random_direction(p: &Problem, seed: u64) -> InputVector {
    let mut rng = Rng::new(seed);
    let mut d = InputVector::zeros_for(p);
    let v = &p.vessel();
    let n = v.mesh().n_nodes();
    d.a0 = (0..n).map(|i| 1e-2 * v.a0()[i] * rng.sym()).collect();
    d.beta0 = (0..n).map(|i| 1e-2 * v.beta0()[i] * rng.sym()).collect();
    d.beta1 = 1e-2 * rng.sym();
    d.alpha = 1e-2 * rng.sym();
    d.kr = 1e-2 * rng.sym();
    let si = p
        .inlet()
        .series()
        .map_or(1.0, |s| s.v().iter().fold(0.0f64, |m, x| m.max(x.abs())));
    d.inlet = (0..d.inlet.len()).map(|_| 1e-2 * si * rng.sym()).collect();
    d.initial_area = (0..n).map(|i| 1e-3 * v.a0()[i] * rng.sym()).collect();
    d.initial_flux = (0..n).map(|_| 1e-2 * rng.sym()).collect();
    if let Condition::Windkessel(w) = &p.outlet() {
        d.windkessel = vec![
            1e-2 * w.r1 * rng.sym(),
            1e-2 * w.c * rng.sym(),
            1e-2 * w.r2 * rng.sym(),
        ];
    }
    d
}

/// Central difference of J along `d` (step h and h/2, Richardson-extrapolated).
fn central(j: impl Fn(f64) -> f64, h: f64) -> f64 {
    let c = |h: f64| (j(h) - j(-h)) / (2.0 * h);
    (4.0 * c(h / 2.0) - c(h)) / 3.0
}

#[test]
fn each_term_gradient_matches_central_differences_on_a_single_vessel() {
    let p = single();
    for (name, items) in single_terms() {
        let obs = Observations::clinical_only(items).unwrap();
        let (m, g, _) = gradient(&p, &obs, None).unwrap();
        assert!(m.j > 0.0, "{name}: J = 0, the test would prove nothing");
        for seed in [3u64, 4] {
            let d = random_direction(&p, seed);
            let ad = g.dot(&d);
            let fd = central(|e| misfit(&perturbed(&p, &d, e), &obs).unwrap().j, 0.01);
            let rel = (ad - fd).abs() / fd.abs();
            println!("{name} seed {seed}: J {:.6e} adjoint {ad:+.10e} differences {fd:+.10e} rel {rel:.1e}", m.j);
            assert!(
                rel < 1e-7,
                "{name}: adjoint {ad} vs differences {fd} ({rel:e})"
            );
        }
    }
}

// ---------------------------------------------------------------- the bifurcation

fn tapered(len: f64, n_el: usize, a0: (f64, f64), b0: (f64, f64)) -> Vessel {
    let z: Vec<f64> = (0..=n_el)
        .map(|i| {
            let x = i as f64 / n_el as f64;
            len * (x + 0.03 * (2.0 * std::f64::consts::PI * x).sin())
        })
        .collect();
    let a: Vec<f64> = z.iter().map(|&z| a0.0 + (a0.1 - a0.0) * z / len).collect();
    let b: Vec<f64> = z
        .iter()
        .map(|&z| (b0.0 + (b0.1 - b0.0) * z / len) * (1.0 + 0.05 * (3.0 * z).sin()))
        .collect();
    Vessel::builder(Mesh::from_nodes(z).unwrap(), a)
        .beta0(b)
        .beta1(0.57)
        .alpha(1.05)
        .friction(0.8)
        .external_pressure(50.0)
        .build()
        .unwrap()
}

fn pulse(t: f64, width: f64) -> f64 {
    if t > 0.0 && t < width {
        let s = (std::f64::consts::PI * t / width).sin();
        s * s
    } else {
        0.0
    }
}

/// A parent feeding two daughters through a total-pressure junction, Windkessel outlets.
fn bifurcation() -> NetProblem {
    let ts: Vec<f64> = (0..=80).map(|k| k as f64 * T_END / 80.0 * 1.0001).collect();
    let q = ts
        .iter()
        .map(|&t| 2.0 + 15.0 * pulse(t, 0.5 * T_END))
        .collect();
    let inflow = Condition::Flux(Series::new("q", ts, q, false).unwrap());
    let wk = |r2: f64| Condition::Windkessel(Windkessel::new(1500.0, 3e-5, r2, 50.0).unwrap());
    let s = |x: &str| x.to_string();
    let net = Network::new(
        vec![
            (s("p"), tapered(1.0, 14, (0.8, 0.72), (3.2e5, 3.4e5))),
            (s("c1"), tapered(0.8, 11, (0.45, 0.4), (4.0e5, 4.6e5))),
            (s("c2"), tapered(0.7, 9, (0.35, 0.33), (4.5e5, 4.8e5))),
        ],
        vec![Junction::new(
            &["p"],
            &["c1", "c2"],
            JunctionPressure::Total,
        )],
        vec![(s("p"), inflow)],
        vec![(s("c1"), wk(2.0e4)), (s("c2"), wk(3.0e4))],
    )
    .unwrap();
    // a non-rest initial flux, so that the mean flows are not tiny
    let initial = (0..net.len())
        .map(|v| {
            let a0 = net.vessel(v).a0().to_vec();
            let q = vec![if v == 0 { 2.0 } else { 1.0 }; a0.len()];
            (a0, q)
        })
        .collect();
    NetProblem::new(net, DT, N_STEPS, Some(initial)).unwrap()
}

/// Clinical items per vessel index.
type PerVessel = Vec<(usize, Vec<Clinical>)>;

fn net_terms() -> Vec<(&'static str, PerVessel)> {
    vec![
        (
            "cuff on the parent",
            vec![(0, vec![cuff(0.6, 3.0e4, 2.0e4)])],
        ),
        (
            "cuff on a daughter",
            vec![(2, vec![cuff(0.35, 3.0e4, 2.0e4)])],
        ),
        (
            "mean flow on a daughter",
            vec![(1, vec![mean_flow(0.4, 1.0)])],
        ),
        (
            "split of a daughter over the parent",
            vec![(1, vec![split(0.2, Some("p"), 0.5, 0.7)])],
        ),
        (
            "every term on every vessel",
            vec![
                (0, vec![cuff(0.3, 3.0e4, 2.0e4), mean_flow(0.9, 3.0)]),
                (
                    1,
                    vec![split(0.6, Some("p"), 0.2, 0.7), mean_flow(0.1, 1.0)],
                ),
                (
                    2,
                    vec![cuff(0.7, 3.0e4, f64::NAN), split(0.1, Some("c1"), 0.3, 0.5)],
                ),
            ],
        ),
    ]
}

fn net_sets(items: PerVessel) -> Vec<(usize, Observations)> {
    items
        .into_iter()
        .map(|(v, c)| (v, Observations::clinical_only(c).unwrap()))
        .collect()
}

fn net_direction(p: &NetProblem, seed: u64) -> Vec<InputVector> {
    let mut rng = Rng::new(seed);
    let mut d = InputVector::zeros_for_network(p.network());
    for (v, dv) in d.iter_mut().enumerate() {
        let ves = p.network().vessel(v);
        let n = ves.a0().len();
        dv.a0 = (0..n).map(|i| 1e-3 * ves.a0()[i] * rng.sym()).collect();
        dv.beta0 = (0..n).map(|i| 1e-3 * ves.beta0()[i] * rng.sym()).collect();
        dv.beta1 = 1e-3 * rng.sym();
        dv.alpha = 1e-3 * rng.sym();
        dv.kr = 1e-3 * rng.sym();
        dv.inlet = (0..dv.inlet.len()).map(|_| 1e-2 * rng.sym()).collect();
        if !dv.windkessel.is_empty() {
            dv.windkessel = vec![1.5 * rng.sym(), 3e-8 * rng.sym(), 20.0 * rng.sym()];
        }
        dv.initial_area = (0..n).map(|i| 1e-4 * ves.a0()[i] * rng.sym()).collect();
        dv.initial_flux = (0..n).map(|_| 1e-3 * rng.sym()).collect();
    }
    d
}

#[test]
fn each_term_gradient_matches_central_differences_on_a_bifurcation() {
    let p = bifurcation();
    for (name, items) in net_terms() {
        let obs = net_sets(items);
        let o = refs(&obs);
        let (m, g, _) = gradient_network(&p, &o, None).unwrap();
        assert!(m.j > 0.0, "{name}: J = 0");
        let d = net_direction(&p, 9);
        let ad = dot(&g, &d);
        let fd = central(
            |e| misfit_network(&net_perturbed(&p, &d, e), &o).unwrap().j,
            0.1,
        );
        let rel = (ad - fd).abs() / fd.abs();
        println!(
            "{name}: J {:.6e} adjoint {ad:+.10e} differences {fd:+.10e} rel {rel:.1e}",
            m.j
        );
        assert!(
            rel < 1e-7,
            "{name}: adjoint {ad} vs differences {fd} ({rel:e})"
        );
    }
}

/// Waveform observations and clinical terms together.
fn with_waveforms(p: &Problem) -> Observations {
    let mut items = Vec::new();
    for (_, c) in single_terms() {
        items.extend(c);
    }
    small_observations(p).with_clinical(items).unwrap()
}

#[test]
fn dot_product_tangent_against_adjoint_with_the_clinical_terms() {
    let p = single();
    let obs = with_waveforms(&p);
    let g = gradient(&p, &obs, None).unwrap().1;
    for seed in 1..4 {
        let d = random_direction(&p, seed);
        let tl = tangent(&p, &obs, &d).unwrap().dj;
        let ad = g.dot(&d);
        let rel = (tl - ad).abs() / tl.abs().max(ad.abs());
        println!("single vessel seed {seed}: tangent {tl:+.16e} adjoint {ad:+.16e} rel {rel:.1e}");
        assert!(rel <= 1e-12, "{tl} vs {ad} ({rel:e})");
    }
    let p = bifurcation();
    let (_, items) = net_terms().pop().unwrap();
    let obs = net_sets(items);
    let o = refs(&obs);
    let g = gradient_network(&p, &o, None).unwrap().1;
    for seed in 1..3 {
        let d = net_direction(&p, seed);
        let tl = tangent_network(&p, &o, &d).unwrap().dj;
        let ad = dot(&g, &d);
        let rel = (tl - ad).abs() / tl.abs().max(ad.abs());
        println!("bifurcation seed {seed}: tangent {tl:+.16e} adjoint {ad:+.16e} rel {rel:.1e}");
        assert!(rel <= 1e-12, "{tl} vs {ad} ({rel:e})");
    }
}

#[test]
fn taylor_remainder_with_the_clinical_terms_falls_with_order_two() {
    let p = single();
    let obs = with_waveforms(&p);
    let (m0, g, _) = gradient(&p, &obs, None).unwrap();
    let d = random_direction(&p, 11);
    let gd = g.dot(&d);
    let mut rems = Vec::new();
    for i in 0..5 {
        let eps = 0.25 / 2f64.powi(i);
        let m = misfit(&perturbed(&p, &d, eps), &obs).unwrap();
        rems.push((m.j - m0.j - eps * gd).abs());
    }
    let rates: Vec<f64> = rems.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("Taylor remainders {rems:?}, rates {rates:.3?}");
    for r in &rates {
        assert!((r - 2.0).abs() <= 0.2, "rates {rates:?}");
    }
}

#[test]
fn taylor_remainder_on_the_bifurcation_falls_with_order_two() {
    let p = bifurcation();
    let (_, items) = net_terms().pop().unwrap();
    let obs = net_sets(items);
    let o = refs(&obs);
    let (m0, g, _) = gradient_network(&p, &o, None).unwrap();
    let d = net_direction(&p, 5);
    let gd = dot(&g, &d);
    let mut rems = Vec::new();
    for i in 0..5 {
        let eps = 4.0 / 2f64.powi(i);
        let m = misfit_network(&net_perturbed(&p, &d, eps), &o).unwrap();
        rems.push((m.j - m0.j - eps * gd).abs());
    }
    let rates: Vec<f64> = rems.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("bifurcation: Taylor remainders {rems:?}, rates {rates:.3?}");
    for r in &rates {
        assert!((r - 2.0).abs() <= 0.2, "rates {rates:?}");
    }
}

#[test]
fn checkpointing_and_adding_sets_change_nothing() {
    let p = single();
    let obs = with_waveforms(&p);
    let (m, g, _) = gradient(&p, &obs, None).unwrap();
    let (mc, gc, st) = gradient(&p, &obs, Some(40 * 1024)).unwrap();
    assert!(st.recomputed_steps > 0);
    assert_eq!(m.j.to_bits(), mc.j.to_bits());
    assert_eq!(g, gc, "checkpointed gradient differs");
    // J of waveforms + clinical = J of the waveforms + J of the clinical set
    let jw = misfit(&p, &small_observations(&p)).unwrap().j;
    let mut items = Vec::new();
    for (_, c) in single_terms() {
        items.extend(c);
    }
    let jc = misfit(&p, &Observations::clinical_only(items).unwrap())
        .unwrap()
        .j;
    assert!(
        (m.j - jw - jc).abs() <= 1e-13 * m.j,
        "{} vs {} + {}",
        m.j,
        jw,
        jc
    );
}

// ---------------------------------------------------------------- the soft maximum's bias

/// A 2 cm aortic segment with a physiological inflow (a half-sine systole of 0.35 s peaking
/// at 400 ml/s, 89 ml/s mean, in a 1 s cycle) into an RCR Windkessel (R1 about the
/// characteristic impedance, R1 + R2 = 1 mmHg s/ml, C = 1.3 ml/mmHg); four cycles.
fn physiological(r2: f64) -> Problem {
    let n_el = 8;
    let mesh = Mesh::uniform(0.0, 2.0, n_el).unwrap();
    let a0 = vec![4.0; n_el + 1];
    let b0 = vec![4.0e6; n_el + 1];
    let vessel = Vessel::builder(mesh, a0)
        .beta0(b0)
        .alpha(1.1)
        .friction(8.0 * std::f64::consts::PI * 0.04)
        .density(1.05)
        .build()
        .unwrap();
    let ts: Vec<f64> = (0..=200).map(|k| k as f64 * 0.005).collect();
    let q: Vec<f64> = ts
        .iter()
        .map(|&t| {
            if t < 0.35 {
                100.0 * (std::f64::consts::PI * t / 0.35).sin()
            } else {
                0.0
            }
        })
        .collect();
    let inlet = Condition::Flux(Series::new("q", ts, q, true).unwrap());
    let outlet = Condition::Windkessel(Windkessel::new(360.0, 1.0e-3, r2, 5.0 * MMHG).unwrap());
    Problem::new(vessel, inlet, outlet, 5e-5, 80_000, None).unwrap()
}

/// `(soft max - true max, soft min - true min)` in mmHg over the last cycle at z = 1.
fn bias(p: &Problem, sharpness: f64) -> (f64, f64) {
    let tr = simulate(p, 1).unwrap();
    let n = tr.n_nodes;
    let i = n / 2;
    let (mut hi, mut lo) = (f64::MIN, f64::MAX);
    for (k, &step) in tr.steps.iter().enumerate() {
        if step >= 60_000 {
            let pk = p.vessel().pressure(&tr.area[k * n..(k + 1) * n])[i];
            hi = hi.max(pk);
            lo = lo.min(pk);
        }
    }
    let obs = Observations::clinical_only(vec![Clinical::Cuff(CuffPressure {
        z: 1.0,
        window: (3.0, 4.0),
        systolic: hi,
        diastolic: lo,
        weight_systolic: 1.0,
        weight_diastolic: 1.0,
        sharpness,
    })])
    .unwrap();
    println!(
        "true systolic {:.2} mmHg, diastolic {:.2} mmHg",
        hi / MMHG,
        lo / MMHG
    );
    let mut run = GradientRun::new(p, &obs, None).unwrap();
    run.forward().unwrap();
    let v = run.clinical_values();
    ((v[0] - hi) / MMHG, (v[1] - lo) / MMHG)
}

#[test]
fn the_soft_extremes_sit_inside_the_true_ones_by_a_measured_bias() {
    let p = physiological(1.0e3);
    let mut last = f64::INFINITY;
    for per_mmhg in [1.0, 3.0, 10.0, 30.0, 100.0] {
        let (bs, bd) = bias(&p, per_mmhg / MMHG);
        println!("sharpness {per_mmhg:>5}/mmHg: systolic bias {bs:+.4} mmHg, diastolic bias {bd:+.4} mmHg");
        // the soft maximum is a mean: below the maximum, above the minimum
        assert!(bs < 0.0 && bd > 0.0, "{bs} {bd}");
        assert!(-bs < last, "the bias must fall as the sharpness grows");
        last = -bs;
        if per_mmhg == 10.0 {
            // the default: within 1 mmHg of the extremes
            assert!(-bs < 1.0 && bd < 1.0, "{bs} {bd}");
        }
    }
}

// ---------------------------------------------------------------- validation

fn err_of(p: &Problem, c: Clinical) -> String {
    match Observations::clinical_only(vec![c]).and_then(|o| misfit(p, &o)) {
        Ok(m) => panic!("accepted, J = {}", m.j),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_clinical_data_are_typed_errors_naming_the_quantity_and_the_place() {
    let p = single();
    let c = |f: &dyn Fn(&mut CuffPressure)| {
        let mut x = CuffPressure {
            z: 1.0,
            window: WIN,
            systolic: 3e4,
            diastolic: 2e4,
            weight_systolic: 1.0,
            weight_diastolic: 1.0,
            sharpness: DEFAULT_SHARPNESS,
        };
        f(&mut x);
        Clinical::Cuff(x)
    };
    let cases: Vec<(Clinical, &[&str])> = vec![
        (
            c(&|x| x.sharpness = 0.0),
            &["cuff pressure 0 at z = 1", "sharpness"],
        ),
        (c(&|x| x.sharpness = f64::NAN), &["sharpness"]),
        (c(&|x| x.window = (0.003, 0.001)), &["t_window", "t0 < t1"]),
        (
            c(&|x| x.window = (0.0, 1.0)),
            &["t_window", "inside the run"],
        ),
        (c(&|x| x.window = (1e-4, 1.1e-4)), &["fewer than two steps"]),
        (c(&|x| x.z = 7.0), &["z = 7", "outside the vessel"]),
        (c(&|x| x.z = f64::NAN), &["z is NaN"]),
        (
            c(&|x| x.systolic = f64::INFINITY),
            &["systolic", "NaN for a value not measured"],
        ),
        (
            c(&|x| x.weight_diastolic = -1.0),
            &["weight_diastolic", ">= 0"],
        ),
        (c(&|x| x.systolic = 1e4), &["below diastolic"]),
        (
            c(&|x| {
                x.systolic = f64::NAN;
                x.diastolic = f64::NAN
            }),
            &["nothing is measured"],
        ),
        (
            Clinical::MeanFlow(MeanFlow {
                z: 1.0,
                window: WIN,
                value: 1.0,
                weight: f64::NAN,
            }),
            &["mean flow 0 at z = 1", "weight"],
        ),
        (
            split(1.0, Some("aorta"), 1.0, 0.5),
            &["flow split 0", "'aorta' is no vessel"],
        ),
        (
            split(1.0, None, -3.0, 0.5),
            &["its reference site", "z = -3"],
        ),
    ];
    for (item, want) in cases {
        let e = err_of(&p, item.clone());
        println!("{e}");
        for w in want {
            assert!(e.contains(w), "{item:?}: '{e}' does not say '{w}'");
        }
    }
    // in a network, the vessel is named
    let p = bifurcation();
    let obs = net_sets(vec![(2, vec![cuff(5.0, 3e4, 2e4)])]);
    let e = misfit_network(&p, &refs(&obs)).unwrap_err();
    assert!(
        matches!(e, Tg1dError::InVessel { ref vessel, .. } if vessel == "c2"),
        "{e}"
    );
    let obs = net_sets(vec![(1, vec![split(0.1, Some("p"), 9.0, 0.5)])]);
    let e = misfit_network(&p, &refs(&obs)).unwrap_err().to_string();
    assert!(
        e.contains("reference site in vessel 'p'") && e.contains("z = 9"),
        "{e}"
    );
}

#[test]
fn clinical_data_round_trip_through_serde_and_old_sets_read_unchanged() {
    let p = single();
    // (JSON writes NaN as null, which does not read back as a number: finite data here)
    let items = vec![
        cuff(1.0, 3e4, 2e4),
        mean_flow(0.5, 3.0),
        split(1.0, Some("x"), 0.5, 0.3),
    ];
    let obs = Observations::clinical_only(items).unwrap();
    let s = serde_json::to_string(&obs).unwrap();
    assert!(
        s.contains("\"kind\":\"cuff\"") && s.contains("\"kind\":\"flow_split\""),
        "{s}"
    );
    let back: Observations = serde_json::from_str(&s).unwrap();
    assert_eq!(back, obs);
    // a set without clinical data serializes as before (no new key), and reads back
    let plain = small_observations(&p);
    let s = serde_json::to_string(&plain).unwrap();
    assert!(!s.contains("clinical"), "{s}");
    let old = "{\"z\":[1.0],\"t\":[0.0],\"area\":[0.7],\"flux\":[1.0],\"weight_area\":[1.0],\"weight_flux\":[1.0]}";
    let back: Observations = serde_json::from_str(old).unwrap();
    assert!(back.clinical().is_empty() && back.validate().is_ok());
}

// ---------------------------------------------------------------------------------------------
// clinical values as rows of the identifiability analysis

/// The tangent of every clinical model value (cuff systolic and diastolic, mean flow, flow
/// split) against central differences of the value itself.
#[test]
fn clinical_value_tangents_match_central_differences() {
    let p = bifurcation();
    let (_, items) = net_terms().pop().unwrap();
    let obs = net_sets(items);
    let o = refs(&obs);
    let d = net_direction(&p, 5);
    let t = tangent_network(&p, &o, &d).unwrap();
    // the cuff of vessel c2 has no diastolic value: 7 measured values
    assert_eq!(t.clinical.len(), 7);
    assert_eq!(t.d_clinical.len(), 7);
    let zeros = InputVector::zeros_for_network(p.network());
    let values = |e: f64| {
        tangent_network(&net_perturbed(&p, &d, e), &o, &zeros)
            .unwrap()
            .clinical_values
    };
    for (i, row) in t.clinical.iter().enumerate() {
        let fd = central(|e| values(e)[i], 0.1);
        let rel = (t.d_clinical[i] - fd).abs() / fd.abs();
        println!(
            "{:?} of vessel {} at z = {}: tangent {:+.10e} differences {fd:+.10e} rel {rel:.1e}",
            row.quantity, row.vessel, row.z, t.d_clinical[i]
        );
        assert!(rel < 1e-7, "{row:?}: {} vs {fd}", t.d_clinical[i]);
    }
}

/// Clinical values add one row each to the Gauss–Newton matrix: the matrix with them minus the
/// matrix of the waveforms alone is `sum_i w_i^2 s_i s_i^T` over the clinical rows `s_i`
/// (tangents of the values), and their noise enters the covariance.
#[test]
fn clinical_values_are_rows_of_the_identifiability_analysis() {
    use tg1d_core::clinical::Quantity;
    use tg1d_core::identify::{identifiability_network, Noise};
    use tg1d_core::params::{NetParam, NetParamSet};
    let p = bifurcation();
    let net = p.network();
    let params: Vec<NetParam> = ["p.beta0", "c1.r2", "c2.c", "c1.alpha"]
        .iter()
        .map(|n| NetParam::parse(net, n).unwrap())
        .collect();
    let noise = Noise {
        area: 0.01,
        flux: 0.1,
        pressure: 50.0,
        split: 0.02,
    };
    // waveforms: flux at two sections of each vessel, every 10th step
    let t: Vec<f64> = (1..=N_STEPS / 10).map(|k| 10.0 * k as f64 * DT).collect();
    let nt = t.len();
    let wave = |zs: Vec<f64>| {
        let m = nt * zs.len();
        Observations::new(
            zs,
            t.clone(),
            vec![f64::NAN; m],
            vec![1.0; m],
            vec![0.0; m],
            vec![1.0; m],
        )
        .unwrap()
    };
    let waves = vec![
        (0, wave(vec![0.3, 0.8])),
        (1, wave(vec![0.2])),
        (2, wave(vec![0.5])),
    ];
    let (_, items) = net_terms().pop().unwrap();
    let with: Vec<(usize, Observations)> = waves
        .iter()
        .map(|(v, o)| {
            let c = items
                .iter()
                .find(|(u, _)| u == v)
                .map_or(Vec::new(), |(_, c)| c.clone());
            (*v, o.clone().with_clinical(c).unwrap())
        })
        .collect();
    let (id0, sites0) = identifiability_network(&p, &refs(&waves), &params, &noise).unwrap();
    let (id1, sites1) = identifiability_network(&p, &refs(&with), &params, &noise).unwrap();
    // the clinical rows: tangents of the values along each parameter component
    let set = NetParamSet::new(&p, &params).unwrap();
    let np = set.len();
    let mut cols = Vec::new();
    let mut rows = Vec::new();
    for j in 0..np {
        let d = set.pushforward(&p, j).unwrap();
        let tr = tangent_network(&p, &refs(&with), &d).unwrap();
        rows = tr.clinical.clone();
        cols.push(tr.d_clinical);
    }
    assert_eq!(rows.len(), 7);
    for a in 0..np {
        for b in 0..np {
            let extra: f64 = rows
                .iter()
                .enumerate()
                .map(|(i, r)| r.weight * r.weight * cols[a][i] * cols[b][i])
                .sum();
            let (h0, h1) = (id0.gauss_newton[a * np + b], id1.gauss_newton[a * np + b]);
            let scale = h1
                .abs()
                .max((id1.gauss_newton[a * np + a] * id1.gauss_newton[b * np + b]).sqrt());
            assert!(
                (h1 - h0 - extra).abs() <= 1e-12 * scale,
                "H[{a},{b}]: {h1} - {h0} vs {extra}"
            );
        }
    }
    // more data, no larger standard errors
    for (j, (s0, s1)) in id0.std_errors.iter().zip(&id1.std_errors).enumerate() {
        assert!(s1 <= &(s0 * (1.0 + 1e-9)), "component {j}: {s1} > {s0}");
    }
    // one site per clinical value, after the waveform sites, named by what it is
    assert_eq!(sites1.len(), sites0.len() + 7);
    let names: Vec<&str> = sites1[sites0.len()..]
        .iter()
        .map(|s| s.quantity.as_str())
        .collect();
    assert_eq!(
        names,
        [
            "systolic",
            "diastolic",
            "mean_flow",
            "flow_split",
            "mean_flow",
            "systolic",
            "flow_split"
        ]
    );
    assert_eq!(rows[3].quantity, Quantity::FlowSplit);
    assert_eq!(sites1[sites0.len() + 3].vessel, "c1");
    // the noise of a value enters the covariance: without it, no more uncertainty than none
    let quiet = Noise {
        pressure: 0.0,
        split: 0.0,
        ..noise
    };
    let (id2, _) = identifiability_network(&p, &refs(&with), &params, &quiet).unwrap();
    assert!(id2
        .std_errors
        .iter()
        .zip(&id1.std_errors)
        .all(|(a, b)| a <= b));
    assert!(id2.std_errors != id1.std_errors);
}
