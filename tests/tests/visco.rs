#![allow(clippy::needless_range_loop)] // index loops mirror the per-node sums

//! Visco-elastic (Kelvin–Voigt) walls (docs/model.md §14): a zero coefficient changes no value;
//! the gradient through the viscous step is exact (dot product against the tangent model,
//! Taylor remainders of order 2, central differences of the coefficient as a parameter, with a
//! checkpointed sweep); the damping of a harmonic wave follows the dispersion relation of the
//! linearized visco-elastic tube; a huge coefficient stays stable at the elastic time step; a
//! noise-free twin recovers the coefficient (and a stiffness) from flux and pressure at two sites.

use nalgebra::Complex;
use tg1d_core::adjoint::{
    gradient, gradient_network, misfit, misfit_network, tangent, tangent_network, InputVector,
};
use tg1d_core::forward::net::simulate_network;
use tg1d_core::model::{Condition, Problem, Series, Vessel, Windkessel};
use tg1d_core::network::{Junction, JunctionPressure, NetProblem, Network};
use tg1d_core::params::{NetParam, NetParamSet};
use tg1d_core::wall_law::psi;
use tg1d_core::Mesh;
use tg1d_tests::builders::{model_values, net_obs, obs_on, pulse, series, tapered, PEXT};
use tg1d_tests::perturb::{
    net_direction as direction, net_dot, net_perturbed, perturbed, refs, taylor_rates,
};
use tg1d_tests::Rng;

const DT: f64 = 2e-5;

/// `v` with a coefficient that varies along it around `gamma` (g/s).
fn viscous(v: Vessel, gamma: f64) -> Vessel {
    let g = v
        .mesh()
        .z()
        .iter()
        .map(|z| gamma * (1.0 + 0.3 * (2.0 * z).sin()))
        .collect();
    v.with_wall_viscosity(g).unwrap()
}

/// A bifurcation (Windkessel and reflection outlets) whose walls have coefficient `gamma`
/// (`None`: elastic walls); the second child stays elastic when `mixed`.
fn bifurcation(gamma: Option<f64>, mixed: bool, n_steps: usize) -> NetProblem {
    let t_end = DT * n_steps as f64;
    let inflow = Condition::Flux(series(t_end, |t| 15.0 * pulse(t, 0.5 * t_end)));
    let wk = Condition::Windkessel(Windkessel::new(1500.0, 3e-5, 2.0e4, PEXT).unwrap());
    let w = |v: Vessel, on: bool| match gamma {
        Some(g) if on => viscous(v, g),
        _ => v,
    };
    let s = |x: &str| x.to_string();
    let net = Network::new(
        vec![
            (
                s("p"),
                w(
                    tapered(1.0, 14, (0.8, 0.72), (3.2e5, 3.4e5), 0.5, PEXT),
                    true,
                ),
            ),
            (
                s("c1"),
                w(
                    tapered(0.8, 11, (0.45, 0.4), (4.0e5, 4.6e5), 0.57, PEXT),
                    true,
                ),
            ),
            (
                s("c2"),
                w(
                    tapered(0.7, 9, (0.35, 0.33), (4.5e5, 4.8e5), 0.5, PEXT),
                    !mixed,
                ),
            ),
        ],
        vec![Junction::new(
            &["p"],
            &["c1", "c2"],
            JunctionPressure::Total,
        )],
        vec![(s("p"), inflow)],
        vec![(s("c1"), wk), (s("c2"), Condition::Reflection(0.3))],
    )
    .unwrap();
    NetProblem::new(net, DT, n_steps, None).unwrap()
}

fn single(gamma: f64) -> Problem {
    let v = viscous(tapered(1.5, 20, (0.8, 0.6), (3.2e5, 4e5), 0.5, PEXT), gamma);
    let t_end = DT * 300.0;
    let inflow = Condition::Flux(series(t_end, |t| 15.0 * pulse(t, 0.5 * t_end)));
    let wk = Condition::Windkessel(Windkessel::new(1500.0, 3e-5, 2.0e4, PEXT).unwrap());
    Problem::new(v, inflow, wk, DT, 300, None).unwrap()
}

#[test]
fn a_zero_coefficient_changes_no_value_and_an_elastic_wall_has_no_coefficient() {
    let elastic = bifurcation(None, false, 400);
    let zero = bifurcation(Some(0.0), false, 400);
    let (te, tz) = (
        simulate_network(&elastic, 50).unwrap(),
        simulate_network(&zero, 50).unwrap(),
    );
    for v in 0..3 {
        assert!(
            te.area[v] == tz.area[v] && te.flux[v] == tz.flux[v],
            "vessel {v}"
        );
    }
    let obs = net_obs(&elastic);
    let (me, ge, _) = gradient_network(&elastic, &refs(&obs), None).unwrap();
    let (mz, gz, _) = gradient_network(&zero, &refs(&obs), None).unwrap();
    assert_eq!(me.j, mz.j);
    for v in 0..3 {
        assert!(ge[v].wall_viscosity.is_empty());
        assert_eq!(
            gz[v].wall_viscosity.len(),
            zero.network().vessel(v).a0().len()
        );
        // the derivative at zero is not zero: the coefficient acts
        assert!(gz[v].wall_viscosity.iter().any(|g| *g != 0.0));
        let mut g = gz[v].clone();
        g.wall_viscosity.clear();
        assert!(g == ge[v], "vessel {v}: the other entries differ");
    }
    // and the viscous step did act at a non-zero coefficient
    let tv = simulate_network(&bifurcation(Some(3.0), false, 400), 50).unwrap();
    let dq = (0..te.flux[0].len())
        .map(|k| (te.flux[0][k] - tv.flux[0][k]).abs())
        .fold(0.0, f64::max);
    assert!(dq > 1e-3, "{dq}");
}

#[test]
fn dot_product_tangent_against_adjoint_with_viscous_walls() {
    for mixed in [false, true] {
        let p = bifurcation(Some(3.0), mixed, 400);
        let obs = net_obs(&p);
        let o = refs(&obs);
        // full history, and a checkpointed sweep (bitwise the same gradient)
        let (_, full, _) = gradient_network(&p, &o, None).unwrap();
        let (_, ck, st) = gradient_network(&p, &o, Some(45_000)).unwrap();
        assert!(st.recomputed_steps > 0 && st.bytes_held <= 45_000, "{st:?}");
        assert!(full == ck, "the checkpointed gradient differs");
        {
            let g = full;
            let budget = "any";
            for seed in [1u64, 2] {
                let d = direction(&p, seed);
                let tl = tangent_network(&p, &o, &d).unwrap().dj;
                let ad = net_dot(&g, &d);
                let rel = (tl - ad).abs() / tl.abs().max(ad.abs());
                println!("mixed {mixed} budget {budget}: tangent {tl:+.6e}, adjoint {ad:+.6e}, rel {rel:.1e}");
                assert!(rel <= 1e-12, "mixed {mixed}: {tl} vs {ad} ({rel:e})");
            }
        }
    }
    // several directions in one tangent run: each bitwise its own run (the viscous step's
    // matrix is shared by the directions)
    let p = bifurcation(Some(3.0), true, 300);
    let obs = net_obs(&p);
    let o = refs(&obs);
    let ds: Vec<Vec<InputVector>> = (4..=5).map(|seed| direction(&p, seed)).collect();
    let many = tg1d_core::adjoint::tangent_network_many(&p, &o, &ds).unwrap();
    for (d, t) in ds.iter().zip(&many) {
        let one = tangent_network(&p, &o, d).unwrap();
        assert_eq!(one.dj.to_bits(), t.dj.to_bits());
        assert!(one.d_flux == t.d_flux && one.d_area == t.d_area && one.d_pressure == t.d_pressure);
    }
    // flux data only (no pressure source needs the final state: the viscous reverse does)
    let p = bifurcation(Some(3.0), false, 300);
    let t_end = p.dt() * p.n_steps() as f64;
    let obs: Vec<_> = (0..3)
        .map(|v| {
            let z = p.network().vessel(v).mesh().z();
            (v, obs_on(z[0], z[z.len() - 1], t_end, 5 + v as u64, false))
        })
        .collect();
    let o = refs(&obs);
    let (_, g, _) = gradient_network(&p, &o, None).unwrap();
    let d = direction(&p, 3);
    let (tl, ad) = (tangent_network(&p, &o, &d).unwrap().dj, net_dot(&g, &d));
    assert!(
        (tl - ad).abs() <= 1e-12 * tl.abs().max(ad.abs()),
        "flux only: {tl} vs {ad}"
    );
    // one vessel
    let p = single(3.0);
    let z = p.vessel().mesh().z();
    let o = obs_on(z[0], z[z.len() - 1], DT * 300.0, 3, true);
    let (_, g, _) = gradient(&p, &o, None).unwrap();
    let mut d = InputVector::zeros_for(&p);
    let mut rng = Rng::new(9);
    d.wall_viscosity = p
        .vessel()
        .wall_viscosity()
        .iter()
        .map(|g| 0.1 * g * rng.sym())
        .collect();
    d.beta0 = p
        .vessel()
        .beta0()
        .iter()
        .map(|b| 1e-3 * b * rng.sym())
        .collect();
    let tl = tangent(&p, &o, &d).unwrap().dj;
    let ad = g.dot(&d);
    let rel = (tl - ad).abs() / tl.abs().max(ad.abs());
    println!("one vessel: tangent {tl:+.6e}, adjoint {ad:+.6e}, rel {rel:.1e}");
    assert!(rel <= 1e-12, "{tl} vs {ad}");
}

#[test]
fn taylor_remainder_with_viscous_walls_falls_with_order_two() {
    let p = bifurcation(Some(3.0), true, 400);
    let obs = net_obs(&p);
    let o = refs(&obs);
    let (m, g, _) = gradient_network(&p, &o, None).unwrap();
    let d = direction(&p, 5);
    let (rem, rates) = taylor_rates(m.j, net_dot(&g, &d), |eps| {
        misfit_network(&net_perturbed(&p, &d, eps), &o).unwrap().j
    });
    println!("Taylor remainders {rem:?}, rates {rates:.3?}");
    for r in &rates {
        assert!((r - 2.0).abs() < 0.1, "rates {rates:?}");
    }
    // one vessel, along the coefficient alone
    let p1 = single(3.0);
    let z = p1.vessel().mesh().z();
    let o1 = obs_on(z[0], z[z.len() - 1], DT * 300.0, 3, true);
    let (m1, g1, _) = gradient(&p1, &o1, None).unwrap();
    let mut d1 = InputVector::zeros_for(&p1);
    d1.wall_viscosity = p1
        .vessel()
        .wall_viscosity()
        .iter()
        .map(|g| 0.5 * g)
        .collect();
    let (rem1, rates1) = taylor_rates(m1.j, g1.dot(&d1), |eps| {
        misfit(&perturbed(&p1, &d1, eps), &o1).unwrap().j
    });
    println!("one vessel, coefficient: remainders {rem1:?}, rates {rates1:.3?}");
    for r in &rates1 {
        assert!((r - 2.0).abs() < 0.1, "rates {rates1:?}");
    }
}

#[test]
fn wall_viscosity_gradients_match_central_differences() {
    let p = bifurcation(Some(3.0), false, 400);
    let net = &p.network();
    let obs = net_obs(&p);
    let o = refs(&obs);
    let set = NetParamSet::new(
        &p,
        &[
            NetParam::parse(net, "p.wall_viscosity").unwrap(),
            NetParam::factor(
                net,
                "children viscosity",
                &["c1.wall_viscosity", "c2.wall_viscosity"],
            )
            .unwrap(),
        ],
    )
    .unwrap();
    let (_, g, _) = gradient_network(&p, &o, None).unwrap();
    let pb = set.pullback(&p, &g).unwrap();
    let x0 = set.get(&p).unwrap();
    for j in [0usize, 7, 14, 15] {
        let h = 1e-3 * x0[j].abs().max(1e-3);
        let jj = |s: f64| {
            let mut x = x0.clone();
            x[j] += s * h;
            misfit_network(&set.apply(&p, &x).unwrap(), &o).unwrap().j
        };
        let fd = (8.0 * (jj(1.0) - jj(-1.0)) - (jj(2.0) - jj(-2.0))) / (12.0 * h);
        let rel = (fd - pb[j]).abs() / fd.abs().max(pb[j].abs());
        println!(
            "theta[{j}]: adjoint {:+.9e}, central differences {fd:+.9e}, rel {rel:.1e}",
            pb[j]
        );
        assert!(rel <= 1e-6, "theta[{j}]: {} vs {fd}", pb[j]);
    }
    // an elastic vessel has no coefficient to estimate: the error says how to get one
    let e = NetParamSet::new(
        &bifurcation(None, false, 10),
        &[NetParam::parse(net, "c1.wall_viscosity").unwrap()],
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("elastic") && e.contains("wall_viscosity="),
        "{e}"
    );
}

/// A uniform tube of 80 cm, 1 cm^2, `c0 = sqrt(beta0 beta1 / rho) = 316 cm/s`, no friction, a
/// small harmonic inflow at `f` Hz (ramped in over 0.1 s), a non-reflecting outlet; returns the
/// complex amplitude of the flux, its projection on `exp(i w t)` over the last 10 periods of
/// `t_end`, at `sites` (cm), and the largest |Q| of the run.
fn harmonic_tube(
    gamma: f64,
    f: f64,
    sites: &[f64],
    t_end: f64,
    dt: f64,
    h: f64,
) -> (Vec<Complex<f64>>, f64) {
    let (len, a0, b0, rho) = (80.0, 1.0, 2e5, 1.0);
    let n_el = (len / h).round() as usize;
    let mesh = Mesh::uniform(0.0, len, n_el).unwrap();
    let n = n_el + 1;
    let v = Vessel::builder(mesh, vec![a0; n])
        .beta0(vec![b0; n])
        .friction(0.0)
        .density(rho)
        .build()
        .unwrap()
        .with_wall_viscosity(vec![gamma; n])
        .unwrap();
    let w = 2.0 * std::f64::consts::PI * f;
    let m = (t_end / 1e-3).round() as usize;
    let ts: Vec<f64> = (0..=m).map(|k| k as f64 * 1e-3).collect();
    let q: Vec<f64> = ts
        .iter()
        .map(|&t| (t / 0.1).min(1.0) * (w * t).sin())
        .collect();
    let inflow = Condition::Flux(Series::new("q", ts, q, false).unwrap());
    let n_steps = (t_end / dt).round() as usize;
    let p = Problem::new(v, inflow, Condition::NonReflecting, dt, n_steps, None).unwrap();
    let tr = tg1d_core::forward::simulate(&p, 1).unwrap();
    let k0 = ((t_end - 10.0 / f) / dt).round() as usize;
    let amp = sites
        .iter()
        .map(|&z| {
            let i = (z / h).round() as usize;
            let s: Complex<f64> = (k0..n_steps)
                .map(|k| Complex::from_polar(tr.flux[k * n + i], w * tr.t[k]))
                .sum();
            s * (2.0 / (n_steps - k0) as f64)
        })
        .collect();
    (amp, tr.flux.iter().fold(0.0f64, |m, x| m.max(x.abs())))
}

/// The wavenumber from amplitudes `x` at sites `d` apart: any `a exp(i k z) + b exp(-i k z)` (the
/// wave and its reflection from the outlet) has `x_{j+1} + x_{j-1} = 2 cos(k d) x_j`; least
/// squares for `cos(k d)`, the root with `Re k > 0`.
fn wavenumber(x: &[Complex<f64>], d: f64) -> Complex<f64> {
    let (mut num, mut den) = (Complex::new(0.0, 0.0), 0.0);
    for j in 1..x.len() - 1 {
        num += x[j].conj() * (x[j + 1] + x[j - 1]);
        den += 2.0 * x[j].norm_sqr();
    }
    let k = (num / den).acos() / d;
    if k.re > 0.0 {
        k
    } else {
        -k
    }
}

#[test]
fn a_harmonic_wave_is_damped_and_carried_as_the_linear_dispersion_relation_says() {
    // linearized: q_tt = c0^2 q_zz + nu q_zzt, nu = Gamma / (rho sqrt(A0)); for q ~ exp(i(kz -
    // w t)): k^2 (c0^2 - i w nu) = w^2 (docs/model.md §14; scripts/visco_dispersion.py runs
    // more frequencies and the refinement, docs/validation-visco.md)
    let (f, c0) = (20.0, (2e5f64 * 0.5).sqrt());
    let w = 2.0 * std::f64::consts::PI * f;
    let sites: Vec<f64> = (0..31).map(|j| 10.0 + 2.0 * j as f64).collect();
    let (dt, h, t_end) = (1e-4, 0.2, 1.1);
    let k_el = wavenumber(&harmonic_tube(0.0, f, &sites, t_end, dt, h).0, 2.0);
    for gamma in [10.0, 30.0] {
        let nu = gamma; // rho = 1, A0 = 1
        let k_th = w / Complex::new(c0 * c0, -w * nu).sqrt();
        let k = wavenumber(&harmonic_tube(gamma, f, &sites, t_end, dt, h).0, 2.0);
        let decay = (k.im - k_el.im) * 40.0;
        let rel = (decay - k_th.im * 40.0).abs() / (k_th.im * 40.0);
        let rel_c = (w / k.re - w / k_th.re).abs() / (w / k_th.re);
        println!(
            "Gamma {gamma}: decay over 40 cm {decay:.5} (theory {:.5}, rel {rel:.2e}); speed {:.3} (theory {:.3}, rel {rel_c:.1e}); elastic decay {:.1e}",
            k_th.im * 40.0,
            w / k.re,
            w / k_th.re,
            k_el.im * 40.0
        );
        // (measured 5e-4 and 1.5e-3: the splitting is first order in dt, docs/validation-visco.md)
        assert!(rel < 3e-3, "Gamma {gamma}: {decay} vs {}", k_th.im * 40.0);
        assert!(
            rel_c < 1e-4,
            "Gamma {gamma}: speed {} vs {}",
            w / k.re,
            w / k_th.re
        );
    }
    // a coefficient 1e4 times larger at the same (elastic) time step stays bounded: the
    // viscous step is unconditionally stable
    let (_, qmax) = harmonic_tube(1e5, f, &sites, 0.6, dt, h);
    assert!(qmax.is_finite() && qmax <= 1.0 + 1e-9, "{qmax}");
}

/// Flux and pressure at the midpoint nodes of the parent and the first child, every 20 steps:
/// `truth`'s own model values (sites at nodes and instants at steps, so that the pressure of
/// the interpolated state is the interpolated nodal pressure).
fn two_site_data(truth: &NetProblem) -> Vec<(usize, tg1d_core::observe::Observations)> {
    use tg1d_core::observe::Observations;
    let ts: Vec<f64> = (1..=truth.n_steps() / 20)
        .map(|k| (20 * k) as f64 * truth.dt())
        .collect();
    let template: Vec<(usize, Observations)> = [0usize, 1]
        .iter()
        .map(|&v| {
            let z = truth.network().vessel(v).mesh().z();
            let zs = vec![z[z.len() / 2]];
            let m = ts.len();
            (
                v,
                Observations::new(
                    zs,
                    ts.clone(),
                    vec![f64::NAN; m],
                    vec![1.0; m],
                    vec![1.0],
                    vec![1.0],
                )
                .unwrap(),
            )
        })
        .collect();
    template
        .iter()
        .zip(model_values(truth, &template))
        .map(|((v, t), (ma, mq))| {
            // the nodal pressure of the site's node (wall law, docs/model.md §1)
            let ves = truth.network().vessel(*v);
            let i = ves.mesh().n_nodes() / 2;
            let p = ma
                .iter()
                .map(|a| ves.pext() + psi(*a, ves.a0()[i], ves.beta0()[i], ves.beta1()))
                .collect();
            let o = Observations::new(
                t.z().to_vec(),
                t.t().to_vec(),
                vec![f64::NAN; mq.len()],
                mq,
                vec![1.0],
                vec![1.0],
            )
            .unwrap()
            .with_pressure(p, vec![1e-6])
            .unwrap();
            (*v, o)
        })
        .collect()
}

#[test]
fn a_twin_recovers_the_wall_viscosity_and_a_stiffness_from_flux_and_pressure_at_two_sites() {
    use tg1d_core::optim::{estimate_network, EstimateOptions, NetBounds};
    let p = bifurcation(Some(3.0), false, 800);
    let net = &p.network();
    let params = vec![
        NetParam::factor(
            net,
            "wall viscosity",
            &["p.wall_viscosity", "c1.wall_viscosity", "c2.wall_viscosity"],
        )
        .unwrap(),
        NetParam::factor(net, "stiffness", &["p.beta0", "c1.beta0", "c2.beta0"]).unwrap(),
    ];
    let truth_x = [1.6, 1.08];
    let truth = NetParamSet::new(&p, &params)
        .unwrap()
        .apply(&p, &truth_x)
        .unwrap();
    let data = two_site_data(&truth);
    let o = refs(&data);
    let j_truth = misfit_network(&truth, &o).unwrap();
    println!("J at the truth {:e} (J_rel {:e})", j_truth.j, j_truth.j_rel);
    // noise-free: the truth's own values
    assert!(j_truth.j_rel < 1e-25, "{j_truth:?}");
    let bounds: Vec<NetBounds> = params
        .iter()
        .zip([(0.1, 10.0), (0.5, 2.0)])
        .map(|(q, (lo, hi))| NetBounds {
            param: q.clone(),
            lo: vec![lo],
            hi: vec![hi],
        })
        .collect();
    let res = estimate_network(&p, &o, &bounds, None, &EstimateOptions::default(), None).unwrap();
    println!(
        "twin: x = {:?} (truth {truth_x:?}), J {:.2e} -> {:.2e}, {} iterations, {} forward runs, {} gradients, {}",
        res.x, res.history[0], res.fun, res.nit, res.nfev, res.njev, res.message
    );
    assert!(res.success, "{}", res.message);
    for (x, t) in res.x.iter().zip(truth_x) {
        assert!((x / t - 1.0).abs() < 1e-6, "{:?} vs {truth_x:?}", res.x);
    }
}
