#![allow(
    clippy::needless_range_loop,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::type_complexity,
    clippy::nonminimal_bool
)] // test code mirrors the formulas
//! Identifiability: standard errors against the spread of estimates over noise seeds;
//! the pushforward of the parameterizations is the transpose of their pullback.

use tg1d_core::adjoint::gradient;
use tg1d_core::identify::{identifiability, Noise};
use tg1d_core::optim::EstimateOptions;
use tg1d_core::params::{Param, ParamSet};
use tg1d_core::reference::{estimation_problem, truth_data, TruthOptions, BETA_START, BETA_TRUE};
use tg1d_studies::study::{add_noise, estimate_beta, observations, SAMPLINGS};
use tg1d_tests::{small_observations, small_problem, Ends};

fn range(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - v.iter().cloned().fold(f64::INFINITY, f64::min)
}

#[test]
fn standard_error_of_beta_matches_the_spread_over_noise_seeds() {
    let truth = truth_data(&TruthOptions::default()).unwrap();
    let s = SAMPLINGS[1]; // 3 sections x 100 instants
    let sd_a = 0.01 * range(&truth.area);
    let sd_q = 0.01 * range(&truth.flux);
    let p = estimation_problem(&truth, BETA_TRUE).unwrap();
    let obs = observations(&truth, s, None).unwrap();
    let id = identifiability(
        &p,
        &obs,
        &[Param::Beta],
        &Noise {
            area: sd_a,
            flux: sd_q,
            pressure: 0.0,
            split: 0.0,
        },
    )
    .unwrap();
    let se = id.std_errors[0];
    let mut est = Vec::new();
    for seed in 0..20u64 {
        let na = add_noise(&truth.area, 0.01, 100 + 2 * seed);
        let nq = add_noise(&truth.flux, 0.01, 101 + 2 * seed);
        let (row, _) = estimate_beta(
            &truth,
            s,
            Some((&na, &nq)),
            BETA_START,
            &EstimateOptions::default(),
        )
        .unwrap();
        est.push(row.beta_estim);
    }
    let mean = est.iter().sum::<f64>() / est.len() as f64;
    let sd =
        (est.iter().map(|b| (b - mean) * (b - mean)).sum::<f64>() / (est.len() - 1) as f64).sqrt();
    println!(
        "standard error {se:.4e}, spread over 20 seeds {sd:.4e} (ratio {:.3}), mean {mean:.6e}",
        se / sd
    );
    assert!(
        se / sd < 1.5 && sd / se < 1.5,
        "standard error {se:e} vs spread {sd:e}"
    );
}

#[test]
fn pushforward_is_the_transpose_of_pullback() {
    for ends in [Ends::FluxPressure, Ends::FluxWindkessel] {
        let p = small_problem(0.55, ends, 150);
        let obs = small_observations(&p);
        let (_, g, _) = gradient(&p, &obs, None).unwrap();
        let mut params = vec![
            Param::Beta0,
            Param::Area0,
            Param::Beta1,
            Param::Alpha,
            Param::Friction,
            Param::Inlet,
            Param::Outlet,
        ];
        if matches!(ends, Ends::FluxWindkessel) {
            params.pop();
            params.extend([Param::R1, Param::C, Param::R2]);
        }
        let set = ParamSet::new(&p, &params).unwrap();
        let pull = set.pullback(&p, &g).unwrap();
        for j in 0..set.len() {
            let d = set.pushforward(&p, j).unwrap();
            let v = g.dot(&d);
            assert!(
                (v - pull[j]).abs() <= 1e-13 * v.abs().max(pull[j].abs()).max(1e-300),
                "component {j}: {v} vs {}",
                pull[j]
            );
        }
    }
}
