#![allow(
    clippy::needless_range_loop,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::type_complexity,
    clippy::nonminimal_bool
)] // test code mirrors the formulas
//! Whole-run checks of the adjoint: dot-product test against the tangent-linear model,
//! Taylor test, checkpointed == full history bitwise.

use tg1d_core::adjoint::{gradient, misfit, tangent, InputVector};
use tg1d_core::model::{Condition, Problem};
use tg1d_tests::perturb::perturbed;
use tg1d_tests::{small_observations, small_problem, small_problem_dt, small_problem_n, Ends, Rng};

fn random_direction(p: &Problem, seed: u64) -> InputVector {
    let mut rng = Rng::new(seed);
    let mut d = InputVector::zeros_for(p);
    let v = &p.vessel();
    let n = v.mesh().n_nodes();
    // scale each block like its input so that all contribute
    d.a0 = (0..n).map(|i| 1e-2 * v.a0()[i] * rng.sym()).collect();
    d.beta0 = (0..n).map(|i| 1e-2 * v.beta0()[i] * rng.sym()).collect();
    d.beta1 = 1e-2 * rng.sym();
    d.alpha = 1e-2 * rng.sym();
    d.kr = 1e-2 * rng.sym();
    let scale = |c: &Condition| {
        c.series()
            .map_or(1.0, |s| s.v().iter().fold(0.0f64, |m, x| m.max(x.abs())))
    };
    let (si, so) = (scale(p.inlet()), scale(p.outlet()));
    d.inlet = (0..d.inlet.len()).map(|_| 1e-2 * si * rng.sym()).collect();
    d.outlet = (0..d.outlet.len()).map(|_| 1e-2 * so * rng.sym()).collect();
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

const CASES: [(f64, Ends); 6] = [
    (0.5, Ends::FluxPressure),
    (0.55, Ends::FluxPressure),
    (0.5, Ends::PressureNonReflecting),
    (0.6, Ends::AreaFlux),
    (0.5, Ends::FluxWindkessel),
    (0.57, Ends::FluxWindkessel),
];

/// `(dJ.d by the tangent-linear model, dJ.d by the adjoint gradient g, their relative
/// difference)` along the random direction of `seed`.
fn tangent_and_adjoint(
    p: &Problem,
    obs: &tg1d_core::observe::Observations,
    g: &InputVector,
    seed: u64,
) -> (f64, f64, f64) {
    let d = random_direction(p, seed);
    let tl = tangent(p, obs, &d).unwrap().dj;
    let ad = g.dot(&d);
    (tl, ad, (tl - ad).abs() / tl.abs().max(ad.abs()))
}

#[test]
fn dot_product_tangent_linear_against_adjoint() {
    for (beta1, ends) in CASES {
        let p = small_problem(beta1, ends, 150);
        let obs = small_observations(&p);
        let g = gradient(&p, &obs, None).unwrap().1;
        for seed in 1..4 {
            let (tl, ad, rel) = tangent_and_adjoint(&p, &obs, &g, seed);
            println!(
                "beta1={beta1} {ends:?} seed {seed}: TL {tl:.16e} adjoint {ad:.16e} rel {rel:.2e}"
            );
            assert!(rel <= 1e-12, "dot-product test failed: rel {rel:e}");
        }
    }
}

/// The same test on meshes of 2, 3, 5, 6, 7, 9 and 26 elements: every remainder of the node,
/// element and unknown counts modulo the four lanes of the vectorized passes, and meshes
/// smaller than one block.
#[test]
fn dot_product_for_every_block_remainder() {
    for n_el in [2, 3, 5, 6, 7, 9, 26] {
        for (beta1, ends) in [(0.5, Ends::FluxPressure), (0.6, Ends::AreaFlux)] {
            let p = small_problem_n(beta1, ends, 60, n_el);
            let obs = small_observations(&p);
            let g = gradient(&p, &obs, None).unwrap().1;
            for seed in 1..3 {
                let (tl, ad, rel) = tangent_and_adjoint(&p, &obs, &g, seed);
                assert!(
                    rel <= 1e-12,
                    "{n_el} elements, beta1={beta1} {ends:?} seed {seed}: TL {tl:e} adjoint {ad:e} rel {rel:e}"
                );
            }
        }
    }
}

/// The backward step works in chunks of 128 elements: meshes of one chunk exactly, of one
/// more element (a last chunk of one), of chunks with every remainder, of several chunks.
#[test]
fn dot_product_across_the_chunks_of_the_backward_step() {
    // (the time step scaled with the mesh, at the CFL number of 24 elements and 2e-5)
    let dt = |n_el: usize| 2e-5 * 24.0 / n_el as f64;
    let cases = [
        (128, 0.5, Ends::FluxPressure),
        (129, 0.5, Ends::FluxPressure),
        (131, 0.5, Ends::FluxPressure),
        (257, 0.5, Ends::FluxPressure),
        (258, 0.6, Ends::AreaFlux),
        (390, 0.5, Ends::FluxPressure),
    ];
    for (n_el, beta1, ends) in cases {
        let p = small_problem_dt(beta1, ends, 120, n_el, dt(n_el));
        let obs = small_observations(&p);
        let g = gradient(&p, &obs, None).unwrap().1;
        let (tl, ad, rel) = tangent_and_adjoint(&p, &obs, &g, 5);
        assert!(
            rel <= 1e-12,
            "{n_el} elements, beta1 {beta1}: TL {tl:e} adjoint {ad:e} rel {rel:e}"
        );
    }
}

#[test]
fn taylor_remainder_falls_with_order_two() {
    for (beta1, ends) in CASES {
        let p = small_problem(beta1, ends, 150);
        let obs = small_observations(&p);
        let (m0, g, _) = gradient(&p, &obs, None).unwrap();
        let d = random_direction(&p, 11);
        let gd = g.dot(&d);
        let mut rems = Vec::new();
        for i in 0..5 {
            let eps = 0.5 / 2f64.powi(i);
            let m = misfit(&perturbed(&p, &d, eps), &obs).unwrap();
            rems.push((eps, (m.j - m0.j - eps * gd).abs()));
        }
        let rates: Vec<f64> = rems.windows(2).map(|w| (w[0].1 / w[1].1).log2()).collect();
        println!(
            "beta1={beta1} {ends:?}: J={:e} dJ.d={gd:e} remainders {rems:?} rates {rates:?}",
            m0.j
        );
        for r in &rates {
            assert!(
                (r - 2.0).abs() <= 0.2,
                "Taylor rate {r} not 2 (remainders {rems:?})"
            );
        }
    }
}

#[test]
fn checkpointed_gradient_is_bitwise_the_full_history_one() {
    let p = small_problem(0.55, Ends::FluxPressure, 300);
    let obs = small_observations(&p);
    let (m_full, g_full, st_full) = gradient(&p, &obs, None).unwrap();
    assert_eq!(st_full.recomputed_steps, 0);
    let state = tg1d_core::history::state_bytes(p.vessel().mesh().n_nodes());
    for slots in [1usize, 2, 3, 7, 40, 299] {
        let budget =
            (slots + 4) * state + 4 * 300 * std::mem::size_of::<tg1d_core::history::Action>();
        let (m, g, st) = gradient(&p, &obs, Some(budget)).unwrap();
        println!(
            "budget {budget} B: slots {} used {} recomputed {} held {} B",
            st.slots, st.slots_used, st.recomputed_steps, st.bytes_held
        );
        assert!(
            st.bytes_held <= budget,
            "held {} > budget {budget}",
            st.bytes_held
        );
        assert_eq!(m.j.to_bits(), m_full.j.to_bits());
        assert_eq!(g, g_full, "gradient differs with {slots} slots");
        if slots < 299 {
            assert!(st.recomputed_steps > 0);
        }
    }
}

/// The snapshot buffer may come back from an earlier gradient of the thread (holding its
/// states) and be written with streaming stores or by the steps: none of it changes a bit of
/// the result, with full history or checkpointing.
#[test]
fn gradient_does_not_depend_on_how_snapshots_are_written_or_what_the_buffer_held() {
    use tg1d_core::adjoint::{release_snapshot_buffer, GradientRun};
    let p = small_problem(0.55, Ends::FluxPressure, 300);
    let obs = small_observations(&p);
    let state = tg1d_core::history::state_bytes(p.vessel().mesh().n_nodes());
    let budget = 13 * state + 4 * 300 * std::mem::size_of::<tg1d_core::history::Action>();
    let run = |budget: Option<usize>, stream: Option<bool>| {
        let mut r = GradientRun::new(&p, &obs, budget).unwrap();
        if let Some(on) = stream {
            r.set_streaming_stores(on);
        }
        let m = r.forward().unwrap();
        (m.j.to_bits(), r.backward().unwrap())
    };
    // the reference: a thread with no spare buffer, fresh zeroed pages
    let reference = std::thread::scope(|s| {
        s.spawn(|| {
            release_snapshot_buffer();
            run(None, Some(false))
        })
        .join()
        .unwrap()
    });
    let other = small_problem(0.5, Ends::FluxPressure, 300);
    let other_obs = small_observations(&other);
    for b in [None, Some(budget)] {
        for stream in [None, Some(false), Some(true)] {
            // fill this thread's spare buffer with another problem's states (same size: a
            // spare is reused only by a run of its size)
            let (_, g_other, _) = gradient(&other, &other_obs, b).unwrap();
            assert_ne!(g_other, reference.1);
            let got = run(b, stream);
            assert_eq!(got.0, reference.0, "J, budget {b:?}, streaming {stream:?}");
            assert!(
                got.1 == reference.1,
                "gradient differs: budget {b:?}, streaming {stream:?}"
            );
        }
    }
    release_snapshot_buffer();
}

/// Central differences on the docs/model.md §7 estimation problem for beta, an A0 direction and an
/// inlet-flux direction: the adjoint matches to at least 7 digits.
#[test]
fn adjoint_matches_central_differences_on_the_reference_problem() {
    use tg1d_core::params::Param;
    use tg1d_core::reference::{estimation_problem, truth_data, TruthOptions};
    use tg1d_studies::study::{observations, SAMPLINGS};
    let truth = truth_data(&TruthOptions::default()).unwrap();
    let p = estimation_problem(&truth, 2.2e5).unwrap();
    let obs = observations(&truth, SAMPLINGS[0], None).unwrap();
    let (_, g, _) = gradient(&p, &obs, None).unwrap();
    let n = p.vessel().mesh().n_nodes();
    // beta (A0 fixed, beta0 = 2 rho A0 beta)
    let dbeta = Param::Beta.pullback(&p, &g).unwrap()[0];
    let h = 1.0; // beta ~ 2e5: relative step 5e-6
    let jb = |b: f64| {
        let mut q = p.clone();
        Param::Beta.set(&mut q, &[b]).unwrap();
        misfit(&q, &obs).unwrap().j
    };
    let fd = (jb(2.2e5 + h) - jb(2.2e5 - h)) / (2.0 * h);
    let rel = ((fd - dbeta) / dbeta).abs();
    println!("beta: adjoint {dbeta:.12e} central {fd:.12e} rel {rel:.1e}");
    assert!(rel < 1e-7, "beta: rel {rel:e}");
    // a smooth A0 direction (beta0 tied to A0 through beta)
    let dir: Vec<f64> = (0..n)
        .map(|i| (std::f64::consts::PI * i as f64 / (n - 1) as f64).sin())
        .collect();
    let ga = Param::Area0.pullback(&p, &g).unwrap();
    let ad: f64 = ga.iter().zip(&dir).map(|(a, b)| a * b).sum();
    let ja = |e: f64| {
        let mut q = p.clone();
        let a0: Vec<f64> = q
            .vessel()
            .a0()
            .iter()
            .zip(&dir)
            .map(|(a, d)| a + e * d)
            .collect();
        Param::Area0.set(&mut q, &a0).unwrap();
        misfit(&q, &obs).unwrap().j
    };
    let e = 1e-6;
    let fd = (ja(e) - ja(-e)) / (2.0 * e);
    let rel = ((fd - ad) / ad).abs();
    println!("area0 direction: adjoint {ad:.12e} central {fd:.12e} rel {rel:.1e}");
    assert!(rel < 1e-7, "area0: rel {rel:e}");
    // an inlet flux direction
    let gi = Param::Inlet.pullback(&p, &g).unwrap();
    let m = gi.len();
    let dir: Vec<f64> = (0..m)
        .map(|k| (-((k as f64 - 150.0) / 60.0).powi(2)).exp())
        .collect();
    let ad: f64 = gi.iter().zip(&dir).map(|(a, b)| a * b).sum();
    let base = Param::Inlet.get(&p).unwrap();
    let ji = |e: f64| {
        let mut q = p.clone();
        let v: Vec<f64> = base.iter().zip(&dir).map(|(a, d)| a + e * d).collect();
        Param::Inlet.set(&mut q, &v).unwrap();
        misfit(&q, &obs).unwrap().j
    };
    let e = 1e-4;
    let fd = (ji(e) - ji(-e)) / (2.0 * e);
    let rel = ((fd - ad) / ad).abs();
    println!("inlet direction: adjoint {ad:.12e} central {fd:.12e} rel {rel:.1e}");
    assert!(rel < 1e-7, "inlet: rel {rel:e}");
}
