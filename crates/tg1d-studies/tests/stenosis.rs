#![allow(
    clippy::needless_range_loop,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::type_complexity,
    clippy::nonminimal_bool
)] // test code mirrors the formulas
//! Issue 9: `area0` and `beta0` estimated at every node locate a stenosis and a stiff segment
//! from noisy measurements at 33 sections; the discrepancy principle picks a Tikhonov weight
//! whose fit is at the noise level.
//!
//! The configuration is the demo's (`crates/tg1d-studies/examples/stenosis.rs`, results in
//! docs/identifiability.md): vessel [0.5, 4.5], N = 128, dt = 1e-5, 2000 steps, inlet flux pulse,
//! non-reflecting outlet; truth with a 30 % stenosis (cos^2, 0.5 cm, centre 1.8) and beta0 +50 %
//! on [2.9, 3.9]; 33 sections x 100 instants, 1 % Gaussian noise (seeds 1, 2).
//!
//! `cargo test -p tg1d-studies --test stenosis -- --nocapture`

use std::f64::consts::PI;
use tg1d_core::identify::Noise;
use tg1d_core::model::{Condition, Problem, Series, Vessel};
use tg1d_core::observe::Observations;
use tg1d_core::optim::regularization::{choose_gamma, GridOptions, Method};
use tg1d_core::optim::{estimate, Bounds, EstimateOptions, GlobalSearch, Regularization};
use tg1d_core::params::Param;
use tg1d_core::Mesh;
use tg1d_studies::study::add_noise;

const A0_REF: f64 = PI * 0.25;
const BETA0_REF: f64 = 2.0 * A0_REF * 1.87e5;
const N_STEPS: usize = 2000;
const EVERY: usize = 20;
const H: f64 = 4.0 / 128.0;
/// the weight the discrepancy principle (tau = 1) chose in the demo for 33 sections
const GAMMA_33: f64 = 7.64;

fn problem(a0: Vec<f64>, b0: Vec<f64>) -> Problem {
    let v = Vessel::builder(Mesh::uniform(0.5, 4.0, 128).unwrap(), a0)
        .beta0(b0)
        .friction(8.0 * PI * 0.03)
        .build()
        .unwrap();
    let t: Vec<f64> = (0..=N_STEPS).map(|k| k as f64 * 1e-5).collect();
    let q: Vec<f64> = t
        .iter()
        .map(|&t| {
            if t < 0.003 {
                27.0 * (PI * t / 0.003).sin()
            } else {
                0.0
            }
        })
        .collect();
    let inlet = Condition::Flux(Series::new("inlet flux", t, q, false).unwrap());
    Problem::new(v, inlet, Condition::NonReflecting, 1e-5, N_STEPS, None).unwrap()
}

fn true_fields(z: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let bump = |z: f64| {
        let x = (z - 1.8) / 0.5;
        if x.abs() < 0.5 {
            (PI * x).cos().powi(2)
        } else {
            0.0
        }
    };
    let ramp = |x: f64| {
        if x <= 0.0 {
            0.0
        } else if x >= 1.0 {
            1.0
        } else {
            0.5 - 0.5 * (PI * x).cos()
        }
    };
    let plateau = |z: f64| ramp((z - 2.9 + 0.15) / 0.3).min(ramp((3.9 + 0.15 - z) / 0.3));
    (
        z.iter().map(|&z| A0_REF * (1.0 - 0.3 * bump(z))).collect(),
        z.iter()
            .map(|&z| BETA0_REF * (1.0 + 0.5 * plateau(z)))
            .collect(),
    )
}

struct Setup {
    z: Vec<f64>,
    a_true: Vec<f64>,
    base: Problem,
    obs: Observations,
    noise: Noise,
}

fn setup() -> Setup {
    let z = Mesh::uniform(0.5, 4.0, 128).unwrap().z().to_vec();
    let n = z.len();
    let (a_true, b_true) = true_fields(&z);
    let tr = tg1d_core::forward::simulate(&problem(a_true.clone(), b_true), EVERY).unwrap();
    let (mut area, mut flux) = (Vec::new(), Vec::new());
    for k in 0..100 {
        for j in 0..33 {
            area.push(tr.area[k * n + 4 * j]);
            flux.push(tr.flux[k * n + 4 * j]);
        }
    }
    let range = |v: &[f64]| {
        v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - v.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    let noise = Noise {
        area: 0.01 * range(&area),
        flux: 0.01 * range(&flux),
        pressure: 0.0,
        split: 0.0,
    };
    let obs = Observations::new(
        (0..33).map(|j| 0.5 + j as f64 / 8.0).collect(),
        (0..100).map(|k| (k * EVERY) as f64 * 1e-5).collect(),
        add_noise(&area, 0.01, 1),
        add_noise(&flux, 0.01, 2),
        vec![1.0],
        vec![0.1],
    )
    .unwrap();
    Setup {
        z,
        a_true,
        base: problem(vec![A0_REF; n], vec![BETA0_REF; n]),
        obs,
        noise,
    }
}

fn bounds() -> Vec<Bounds> {
    vec![
        Bounds {
            param: Param::Area0,
            lo: vec![0.3 * A0_REF],
            hi: vec![1.5 * A0_REF],
        },
        Bounds {
            param: Param::Beta0,
            lo: vec![0.3 * BETA0_REF],
            hi: vec![3.0 * BETA0_REF],
        },
    ]
}

fn opts(gamma: f64) -> EstimateOptions {
    EstimateOptions {
        max_iter: 400,
        gtol: 1e-9,
        ftol: 1e-12,
        maxcor: 20,
        global_search: GlobalSearch::Off,
        regularization: Regularization::Smooth(gamma),
        ..Default::default()
    }
}

/// Centre (parabola through the minimum and its neighbours) and depth `1 - min/A0_REF`.
fn stenosis(z: &[f64], a0: &[f64]) -> (f64, f64) {
    let i = (1..a0.len() - 1)
        .min_by(|&a, &b| a0[a].total_cmp(&a0[b]))
        .unwrap();
    let (fm, f0, fp) = (a0[i - 1], a0[i], a0[i + 1]);
    let den = fm - 2.0 * f0 + fp;
    let s = if den > 0.0 {
        (0.5 * (fm - fp) / den).clamp(-1.0, 1.0)
    } else {
        0.0
    };
    (
        z[i] + s * (z[1] - z[0]),
        1.0 - (f0 - 0.25 * (fm - fp) * s) / A0_REF,
    )
}

#[test]
fn the_stenosis_is_located_from_33_noisy_sections() {
    let s = setup();
    let n = s.z.len();
    let t0 = std::time::Instant::now();
    let r = estimate(&s.base, &s.obs, &bounds(), None, &opts(GAMMA_33), None).unwrap();
    let (c, d) = stenosis(&s.z, &r.x[..n]);
    let (ct, dt) = stenosis(&s.z, &s.a_true);
    // the stiff segment: mean gain over the true plateau [3.05, 3.75]
    let on: Vec<f64> = (0..n)
        .filter(|&i| s.z[i] >= 3.05 && s.z[i] <= 3.75)
        .map(|i| r.x[n + i] / BETA0_REF - 1.0)
        .collect();
    let gain = on.iter().sum::<f64>() / on.len() as f64;
    let e2 = 2.0 * r.misfit.j / tg1d_core::optim::regularization::noise_level(&s.obs, &s.noise);
    println!(
        "gamma {GAMMA_33}: centre {c:.4} (truth {ct:.4}, {:+.2} elements), depth {:.2} % (truth {:.2} %, {:+.1} %), stiff gain {:+.1} %, 2J/E {e2:.4}, {} iterations, {:.1} s, {}",
        (c - ct) / H, 100.0 * d, 100.0 * dt, 100.0 * (d / dt - 1.0), 100.0 * gain, r.nit, t0.elapsed().as_secs_f64(), r.message
    );
    assert!(
        (c - ct).abs() <= 2.0 * H,
        "centre {c} vs {ct}: more than two elements"
    );
    assert!(
        (d / dt - 1.0).abs() <= 0.1,
        "depth {d} vs {dt}: more than 10 %"
    );
    assert!(
        (gain - 0.5).abs() <= 0.05,
        "stiff-segment gain {gain} vs 0.5"
    );
    assert!(
        e2 > 0.95 && e2 < 1.05,
        "2J/E = {e2}: the fit is not at the noise level"
    );
    assert_eq!(r.n_outside_bounds, 0);
}

#[test]
fn the_discrepancy_principle_picks_a_weight_at_the_noise_level() {
    // a short search: a coarse grid 100, 10, 1 and two bisections
    let s = setup();
    let n = s.z.len();
    let m = Method::Discrepancy {
        tau: 1.0,
        grid: GridOptions {
            gamma_max: Some(100.0),
            gamma_min: Some(0.1),
            factor: 10.0,
            warm_start: false,
        },
        max_bisections: 2,
        rtol: 0.2,
    };
    let c = choose_gamma(&s.base, &s.obs, &bounds(), &s.noise, &opts(1.0), &m).unwrap();
    for p in &c.path {
        println!(
            "gamma {:.4e}: 2J/E {:.4}, R {:.4e}, passes {}, {} iterations, {:.1} s",
            p.gamma,
            2.0 * p.j / c.noise_level,
            p.r,
            p.passes,
            p.summary.nit,
            p.summary.seconds
        );
    }
    println!("{} ({:.1} s)", c.message, c.seconds);
    assert!(c.found, "{}", c.message);
    let p = &c.path[c.chosen];
    let ratio = 2.0 * p.j / c.noise_level;
    // at the noise level: reached, and not overfitted (the fit of ~100 effective parameters to
    // 6600 data can go only ~2 % below E)
    assert!(ratio <= 1.0 && ratio > 0.97, "2J/E = {ratio}");
    // the nearest larger weight tried does not reach it
    let above = c
        .path
        .iter()
        .filter(|q| q.gamma > c.gamma)
        .min_by(|a, b| a.gamma.total_cmp(&b.gamma))
        .unwrap();
    assert!(
        2.0 * above.j > c.target,
        "gamma {} above the choice passes too",
        above.gamma
    );
    assert!(
        above.gamma / c.gamma < 10f64.powf(0.25) * 1.0001,
        "bracket [{}, {}] not bisected",
        c.gamma,
        above.gamma
    );
    // J alone: the misfit at the estimate, fun = J + gamma R
    let j = tg1d_core::adjoint::misfit(&c.result.problem, &s.obs)
        .unwrap()
        .j;
    assert!((j - p.j).abs() <= 1e-12 * j);
    assert!(
        (c.result.fun - (j + c.gamma * p.r)).abs() <= 1e-9 * c.result.fun,
        "fun {} vs J + gamma R {}",
        c.result.fun,
        j + c.gamma * p.r
    );
    // and the weight it picks locates the stenosis too
    let (cz, d) = stenosis(&s.z, &c.result.x[..n]);
    let (ct, dt) = stenosis(&s.z, &s.a_true);
    assert!(
        (cz - ct).abs() <= 2.0 * H && (d / dt - 1.0).abs() <= 0.1,
        "centre {cz}, depth {d}"
    );
}
