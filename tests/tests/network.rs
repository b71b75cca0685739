#![allow(clippy::needless_range_loop)] // index loops mirror the per-vessel, per-component sums

//! Networks (docs/model.md §9): the junction keeps rest and conserves mass, results do not
//! depend on the order of the listing, a one-vessel network is the single-vessel problem
//! bitwise, a tube cut by a junction converges to the uncut tube, and the gradient through
//! junctions is exact (dot product against the tangent model, Taylor remainders of order 2).

use proptest::prelude::*;
use tg1d_core::adjoint::{
    gradient, gradient_network, misfit_network, tangent_network, InputVector,
};
use tg1d_core::forward::net::simulate_network;
use tg1d_core::forward::simulate;
use tg1d_core::model::{Condition, Problem, Series, Vessel, Windkessel};
use tg1d_core::network::{Junction, JunctionPressure, NetProblem, Network, NetworkSpec};
use tg1d_core::observe::Observations;
use tg1d_core::{Mesh, Tg1dError};
use tg1d_tests::builders::{
    flux_data, net_obs, obs_on, pulse, random_network_with, series, tapered, PEXT,
};
use tg1d_tests::perturb::{
    net_direction as direction, net_dot as dot, net_perturbed as perturbed, refs, taylor_rates,
};
use tg1d_tests::Rng;

const DT: f64 = 2e-5;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Topo {
    /// a -> b (k = 2)
    Two,
    /// p -> c1, c2
    Bif,
    /// p -> c1, c2, c3 (k = 4)
    Trif,
    /// p1, p2 -> c (two inlets merging)
    Merge,
}

/// A network of tapered vessels. `rest`: every datum at rest (zero inflow, pressures at Pext).
fn network(
    topo: Topo,
    pressure: JunctionPressure,
    beta1: f64,
    n_steps: usize,
    rest: bool,
) -> NetProblem {
    network_refined(topo, pressure, beta1, n_steps, rest, 1)
}

/// [`network`] with every mesh refined `r` times and `dt / r` (`r n_steps` steps).
fn network_refined(
    topo: Topo,
    pressure: JunctionPressure,
    beta1: f64,
    n_steps: usize,
    rest: bool,
    r: usize,
) -> NetProblem {
    let t_end = DT * n_steps as f64;
    let amp = if rest { 0.0 } else { 1.0 };
    let inflow = Condition::Flux(series(t_end, |t| amp * 15.0 * pulse(t, 0.5 * t_end)));
    let pin = Condition::Pressure(series(t_end, |t| {
        PEXT + amp * 2500.0 * pulse(t - 0.1 * t_end, 0.4 * t_end)
    }));
    let pout = Condition::Pressure(series(t_end, |t| {
        PEXT + amp * 300.0 * pulse(t - 0.3 * t_end, 0.5 * t_end)
    }));
    let wk = Condition::Windkessel(Windkessel::new(1500.0, 3e-5, 2.0e4, PEXT).unwrap());
    let v =
        |len: f64, n: usize, a: (f64, f64), b: (f64, f64)| tapered(len, n * r, a, b, beta1, PEXT);
    let jn = |p: &[&str], c: &[&str]| Junction::new(p, c, pressure);
    let s = |x: &str| x.to_string();
    let (vessels, junctions, inlets, outlets) = match topo {
        Topo::Two => (
            vec![
                (s("a"), v(1.0, 13, (0.8, 0.7), (3.2e5, 3.5e5))),
                (s("b"), v(0.9, 11, (0.6, 0.55), (4e5, 4.4e5))),
            ],
            vec![jn(&["a"], &["b"])],
            vec![(s("a"), inflow)],
            vec![(s("b"), pout)],
        ),
        Topo::Bif => (
            vec![
                (s("p"), v(1.0, 14, (0.8, 0.72), (3.2e5, 3.4e5))),
                (s("c1"), v(0.8, 11, (0.45, 0.4), (4.0e5, 4.6e5))),
                (s("c2"), v(0.7, 9, (0.35, 0.33), (4.5e5, 4.8e5))),
            ],
            vec![jn(&["p"], &["c1", "c2"])],
            vec![(s("p"), inflow)],
            vec![(s("c1"), wk), (s("c2"), Condition::Reflection(0.3))],
        ),
        Topo::Trif => (
            vec![
                (s("p"), v(1.0, 13, (0.9, 0.8), (3.0e5, 3.3e5))),
                (s("c1"), v(0.6, 9, (0.4, 0.38), (4.0e5, 4.3e5))),
                (s("c2"), v(0.7, 10, (0.3, 0.27), (4.6e5, 4.9e5))),
                (s("c3"), v(0.5, 7, (0.2, 0.19), (5.0e5, 5.5e5))),
            ],
            vec![jn(&["p"], &["c1", "c2", "c3"])],
            vec![(s("p"), inflow)],
            vec![
                (s("c1"), wk),
                (s("c2"), Condition::Reflection(-0.2)),
                (s("c3"), pout),
            ],
        ),
        Topo::Merge => (
            vec![
                (s("p1"), v(0.8, 11, (0.5, 0.45), (3.6e5, 3.8e5))),
                (s("p2"), v(0.7, 10, (0.4, 0.38), (4.0e5, 4.2e5))),
                (s("c"), v(1.0, 14, (0.8, 0.75), (3.2e5, 3.3e5))),
            ],
            vec![jn(&["p1", "p2"], &["c"])],
            vec![(s("p1"), inflow), (s("p2"), pin)],
            vec![(s("c"), Condition::NonReflecting)],
        ),
    };
    let net = Network::new(vessels, junctions, inlets, outlets).unwrap();
    NetProblem::new(net, DT / r as f64, n_steps * r, None).unwrap()
}

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / b.iter().fold(0.0f64, |m, y| m.max(y.abs())).max(1e-300)
}

const TOPOS: [Topo; 4] = [Topo::Two, Topo::Bif, Topo::Trif, Topo::Merge];
const PRESSURES: [JunctionPressure; 2] = [JunctionPressure::Total, JunctionPressure::Static];

#[test]
fn a_tapered_network_at_rest_stays_at_rest() {
    for topo in TOPOS {
        for pr in PRESSURES {
            let p = network(topo, pr, 0.5, 300, true);
            let tr = simulate_network(&p, 300).unwrap();
            let mut worst = (0.0f64, 0.0f64);
            for v in 0..p.network().len() {
                let a0 = &p.network().vessel(v).a0();
                let n = a0.len();
                let last = tr.t.len() - 1;
                let a = &tr.area[v][last * n..];
                let q = &tr.flux[v][last * n..];
                for i in 0..n {
                    worst.0 = worst.0.max((a[i] / a0[i] - 1.0).abs());
                    worst.1 = worst.1.max(q[i].abs());
                }
            }
            println!(
                "{topo:?} {pr:?}: after 300 steps max |A/A0 - 1| = {:.1e}, max |Q| = {:.1e}",
                worst.0, worst.1
            );
            assert!(
                worst.0 <= 1e-13 && worst.1 <= 1e-11,
                "{topo:?} {pr:?}: {worst:?}"
            );
        }
    }
}

/// Junction j's largest `abs(sum_m s_m Q_m)` over the kept steps of `tr`, and the largest flux
/// through any of its ends.
fn junction_imbalance(
    net: &Network,
    tr: &tg1d_core::forward::net::NetTrajectory,
    j: usize,
) -> (f64, f64) {
    let (mut worst, mut scale) = (0.0f64, 0.0f64);
    for k in 0..tr.t.len() {
        let mut sum = 0.0;
        for &(v, side) in net.junction_ends(j) {
            let n = tr.n_nodes[v];
            let (i, s) = match side {
                tg1d_core::forward::Side::Outlet => (n - 1, 1.0),
                tg1d_core::forward::Side::Inlet => (0, -1.0),
            };
            let q = tr.flux[v][k * n + i];
            sum += s * q;
            scale = scale.max(q.abs());
        }
        worst = worst.max(sum.abs());
    }
    (worst, scale)
}

/// `sum_m s_m Q_m` at every junction and every step, relative to the largest flux there; and
/// the network's volume (trapezoid) against the time integral (trapezoid) of its boundary fluxes.
fn junction_and_volume_balance(p: &NetProblem) -> (f64, f64) {
    let tr = simulate_network(p, 1).unwrap();
    let net = &p.network();
    let nk = tr.t.len();
    let mut worst: f64 = 0.0;
    for j in 0..net.junctions().len() {
        // relative to the largest flux through the junction over the run (before the wave
        // arrives the fluxes there are round-off, and so is their sum)
        let (imbalance, scale) = junction_imbalance(net, &tr, j);
        worst = worst.max(imbalance / scale);
    }
    let volume = |k: usize| -> f64 {
        (0..net.len())
            .map(|v| {
                let n = tr.n_nodes[v];
                let h = net.vessel(v).mesh().h();
                let a = &tr.area[v][k * n..(k + 1) * n];
                (0..n - 1)
                    .map(|e| 0.5 * h[e] * (a[e] + a[e + 1]))
                    .sum::<f64>()
            })
            .sum()
    };
    let (mut through, mut moved) = (0.0, 0.0);
    for &(v, side, _) in net.conditions() {
        let n = tr.n_nodes[v];
        let (i, s) = match side {
            tg1d_core::forward::Side::Inlet => (0, 1.0),
            tg1d_core::forward::Side::Outlet => (n - 1, -1.0),
        };
        for k in 0..nk - 1 {
            let (q0, q1) = (tr.flux[v][k * n + i], tr.flux[v][(k + 1) * n + i]);
            through += s * 0.5 * p.dt() * (q0 + q1);
            moved += 0.5 * p.dt() * (q0.abs() + q1.abs());
        }
    }
    (worst, (volume(nk - 1) - volume(0) - through) / moved)
}

#[test]
fn junctions_conserve_mass() {
    for topo in TOPOS {
        for pr in PRESSURES {
            let p = network(topo, pr, 0.5, 400, false);
            let (junction, volume) = junction_and_volume_balance(&p);
            println!(
                "{topo:?} {pr:?}: junction |sum s Q| / max |Q| = {junction:.1e}; network volume vs boundary fluxes: {volume:+.2e} of the volume moved"
            );
            assert!(junction <= 1e-12, "{topo:?} {pr:?}: {junction:e}");
            // the balance of the trapezoid volume converges with the mesh (see below); on this
            // mesh it is the quadrature error, below one part in a thousand
            assert!(volume.abs() <= 2e-3, "{topo:?} {pr:?}: {volume:e}");
        }
    }
}

#[test]
fn network_volume_balance_converges_with_the_mesh() {
    // the bifurcation on meshes refined by 2 and 4 (dt with h): the volume discrepancy of the
    // trapezoid balance falls, as for one vessel (forward.rs, mass balance)
    let mut d = Vec::new();
    for r in [1usize, 2, 4] {
        let p = network_refined(Topo::Bif, JunctionPressure::Total, 0.5, 400, false, r);
        let (_, vol) = junction_and_volume_balance(&p);
        d.push(vol.abs());
    }
    println!("network volume discrepancy / volume moved, h / 1, 2, 4: {d:?}");
    assert!(d[1] < 0.7 * d[0] && d[2] < 0.7 * d[1], "{d:?}");
}

#[test]
fn the_order_of_the_listing_changes_nothing() {
    for pr in PRESSURES {
        let p = network(Topo::Trif, pr, 0.55, 400, false);
        let tr = simulate_network(&p, 50).unwrap();
        // vessels reversed, children listed in another order, conditions reversed
        let mut spec: NetworkSpec = p.network().spec().clone();
        spec.vessels.reverse();
        spec.junctions[0].children = vec!["c3".into(), "c1".into(), "c2".into()];
        spec.outlets.reverse();
        let p2 =
            NetProblem::new(Network::try_from(spec).unwrap(), p.dt(), p.n_steps(), None).unwrap();
        let tr2 = simulate_network(&p2, 50).unwrap();
        for (v, name) in p.network().names().enumerate() {
            let v2 = p2.network().index(name).unwrap();
            let (da, dq) = (
                max_rel(&tr2.area[v2], &tr.area[v]),
                max_rel(&tr2.flux[v2], &tr.flux[v]),
            );
            println!(
                "{pr:?} vessel {name}: reordered vs original, max rel diff A {da:.1e}, Q {dq:.1e}"
            );
            assert!(da <= 1e-13 && dq <= 1e-11, "{name}: {da:e} {dq:e}");
        }
    }
}

fn single_problem(outlet: Condition) -> Problem {
    let v = tapered(1.5, 20, (0.8, 0.6), (3.2e5, 4e5), 0.5, PEXT);
    let t_end = DT * 300.0;
    let inflow = Condition::Flux(series(t_end, |t| 15.0 * pulse(t, 0.5 * t_end)));
    Problem::new(v, inflow, outlet, DT, 300, None).unwrap()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn grad_bits(g: &InputVector) -> Vec<u64> {
    let mut b = Vec::new();
    for v in [
        &g.a0,
        &g.beta0,
        &g.inlet,
        &g.outlet,
        &g.initial_area,
        &g.initial_flux,
        &g.windkessel,
    ] {
        b.extend(bits(v));
    }
    b.extend(bits(&[g.alpha, g.beta1, g.kr, g.rt[0], g.rt[1]]));
    b
}

#[test]
fn a_one_vessel_network_is_the_single_vessel_problem_bitwise() {
    let wk = Condition::Windkessel(Windkessel::new(1500.0, 3e-5, 2.0e4, PEXT).unwrap());
    for outlet in [Condition::NonReflecting, wk, Condition::Reflection(0.4)] {
        let p = single_problem(outlet);
        let np = NetProblem::from_problem(&p).unwrap();
        let (t1, t2) = (simulate(&p, 7).unwrap(), simulate_network(&np, 7).unwrap());
        assert_eq!(bits(&t1.area), bits(&t2.area[0]));
        assert_eq!(bits(&t1.flux), bits(&t2.flux[0]));
        let o = obs_on(0.0, 1.5, DT * 300.0, 3, true);
        let (m1, g1, _) = gradient(&p, &o, None).unwrap();
        let (m2, g2, _) = gradient_network(&np, &[(0, &o)], None).unwrap();
        assert_eq!(m1.j.to_bits(), m2.j.to_bits());
        assert_eq!(grad_bits(&g1), grad_bits(&g2[0]));
    }
}

/// A uniform tube on [0, 2] of n elements, or the same cut at z = 1 into two vessels joined by a
/// k = 2 junction (total pressure).
fn tube(n: usize, cut: bool) -> NetProblem {
    let dt = 2e-5 * 40.0 / n as f64;
    let n_steps = (0.006 / dt).round() as usize;
    let vessel = |start: f64, len: f64, n_el: usize| {
        Vessel::builder(
            Mesh::uniform(start, len, n_el).unwrap(),
            vec![0.7; n_el + 1],
        )
        .beta0(vec![3.5e5; n_el + 1])
        .friction(0.8)
        .build()
        .unwrap()
    };
    let t_end = dt * n_steps as f64;
    let ts: Vec<f64> = (0..=4000)
        .map(|k| k as f64 * t_end / 4000.0 * 1.0001)
        .collect();
    let q: Vec<f64> = ts.iter().map(|&t| 10.0 * pulse(t, 0.003)).collect();
    let inflow = Condition::Flux(Series::new("q", ts, q, false).unwrap());
    let net = if cut {
        Network::new(
            vec![
                ("a".into(), vessel(0.0, 1.0, n / 2)),
                ("b".into(), vessel(1.0, 1.0, n / 2)),
            ],
            vec![Junction::new(&["a"], &["b"], JunctionPressure::Total)],
            vec![("a".into(), inflow)],
            vec![("b".into(), Condition::NonReflecting)],
        )
    } else {
        Network::single("a", vessel(0.0, 2.0, n), inflow, Condition::NonReflecting)
    }
    .unwrap();
    NetProblem::new(net, dt, n_steps, None).unwrap()
}

/// A cuff at `z_cuff` (systolic and diastolic values that the test networks do not fit) and a
/// mean flow at `z_mean`, over `[0, t_end]`.
fn cuff_and_mean_flow(z_cuff: f64, z_mean: f64, t_end: f64) -> Vec<tg1d_core::clinical::Clinical> {
    use tg1d_core::clinical::{Clinical, CuffPressure, MeanFlow, DEFAULT_SHARPNESS};
    vec![
        Clinical::Cuff(CuffPressure {
            z: z_cuff,
            window: (0.0, t_end),
            systolic: PEXT + 3.0e3,
            diastolic: PEXT - 1.0e3,
            weight_systolic: 1e-3,
            weight_diastolic: 1e-3,
            sharpness: DEFAULT_SHARPNESS,
        }),
        Clinical::MeanFlow(MeanFlow {
            z: z_mean,
            window: (0.0, t_end),
            value: 0.5,
            weight: 2.0,
        }),
    ]
}

/// Tangents along several directions in one run (`tangent_network_many`: one forward step and
/// one kernel Jacobian per node and step for all of them) are the runs along each direction
/// alone, bit for bit: every topology, both junction pressures, waveform pressure rows and
/// clinical rows (a cuff and a mean flow).
#[test]
fn tangents_along_several_directions_at_once_are_the_runs_along_each_bitwise() {
    use tg1d_core::adjoint::{tangent_network_many, TangentRun};
    let bits = |t: &TangentRun| -> Vec<u64> {
        let mut v = vec![t.dj.to_bits(), t.misfit.j.to_bits()];
        for x in [
            &t.d_area,
            &t.d_flux,
            &t.d_pressure,
            &t.d_clinical,
            &t.pressure,
            &t.clinical_values,
        ] {
            v.extend(x.iter().map(|y| y.to_bits()));
        }
        v
    };
    for topo in TOPOS {
        for pr in PRESSURES {
            let p = network(topo, pr, 0.57, 300, false);
            let t_end = p.dt() * p.n_steps() as f64;
            let mut obs = net_obs(&p);
            let (v1, o1) = obs[1].clone();
            let o1 = o1
                .with_clinical(cuff_and_mean_flow(0.3, 0.2, t_end))
                .unwrap();
            obs[1] = (v1, o1);
            let o = refs(&obs);
            let ds: Vec<Vec<InputVector>> = (1..=3).map(|seed| direction(&p, seed)).collect();
            let many = tangent_network_many(&p, &o, &ds).unwrap();
            assert_eq!(many.len(), 3);
            for (d, t) in ds.iter().zip(&many) {
                let one = tangent_network(&p, &o, d).unwrap();
                assert!(!one.d_clinical.is_empty() && !one.d_pressure.is_empty());
                assert!(bits(&one) == bits(t), "{topo:?} {pr:?}");
            }
        }
    }
    let p = network(Topo::Bif, JunctionPressure::Total, 0.5, 50, false);
    let e = tangent_network_many(&p, &refs(&net_obs(&p)), &[]).unwrap_err();
    assert!(e.to_string().contains("at least one direction"), "{e}");
}

#[test]
fn a_tube_cut_by_a_junction_converges_to_the_uncut_tube() {
    let mut diffs = Vec::new();
    for n in [40usize, 80, 160, 320] {
        let (whole, cut) = (tube(n, false), tube(n, true));
        let (tw, tc) = (
            simulate_network(&whole, 1).unwrap(),
            simulate_network(&cut, 1).unwrap(),
        );
        // the cut tube's nodes are the uncut tube's nodes (the cut node twice)
        let h = n / 2;
        let (mut worst, mut amp) = (0.0f64, 0.0f64);
        for k in 0..tw.t.len() {
            let w = &tw.area[0][k * (n + 1)..(k + 1) * (n + 1)];
            let a = &tc.area[0][k * (h + 1)..(k + 1) * (h + 1)];
            let b = &tc.area[1][k * (h + 1)..(k + 1) * (h + 1)];
            for i in 0..=h {
                worst = worst.max((a[i] - w[i]).abs()).max((b[i] - w[h + i]).abs());
            }
            amp = amp.max(w.iter().map(|x| x - 0.7).fold(0.0, f64::max));
        }
        diffs.push(worst / amp);
    }
    let orders: Vec<f64> = diffs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("cut vs uncut tube, max |dA| / pulse amplitude, N = 40..320: {diffs:?}; orders {orders:.2?}");
    assert!(diffs[0] < 0.05, "{diffs:?}");
    for o in &orders {
        assert!(*o > 0.8, "the cut does not converge: {diffs:?}");
    }
}

#[test]
fn dot_product_tangent_against_adjoint_through_junctions() {
    for topo in TOPOS {
        for pr in PRESSURES {
            for beta1 in [0.5, 0.57] {
                let p = network(topo, pr, beta1, 400, false);
                let obs = net_obs(&p);
                let o = refs(&obs);
                let (_, g, _) = gradient_network(&p, &o, None).unwrap();
                for seed in [1u64, 2] {
                    let d = direction(&p, seed);
                    let tl = tangent_network(&p, &o, &d).unwrap().dj;
                    let ad = dot(&g, &d);
                    let rel = (tl - ad).abs() / tl.abs().max(ad.abs());
                    println!("{topo:?} {pr:?} beta1 {beta1}: tangent {tl:+.6e}, adjoint {ad:+.6e}, rel {rel:.1e}");
                    assert!(
                        rel <= 1e-12,
                        "{topo:?} {pr:?} beta1 {beta1}: {tl} vs {ad} ({rel:e})"
                    );
                }
            }
        }
    }
}

#[test]
fn taylor_remainder_through_junctions_falls_with_order_two() {
    for (topo, pr) in [
        (Topo::Bif, JunctionPressure::Total),
        (Topo::Trif, JunctionPressure::Static),
        (Topo::Merge, JunctionPressure::Total),
        (Topo::Two, JunctionPressure::Static),
    ] {
        let p = network(topo, pr, 0.57, 400, false);
        let obs = net_obs(&p);
        let o = refs(&obs);
        let (m, g, _) = gradient_network(&p, &o, None).unwrap();
        let d = direction(&p, 5);
        let (rem, rates) = taylor_rates(m.j, dot(&g, &d), |eps| {
            misfit_network(&perturbed(&p, &d, eps), &o).unwrap().j
        });
        println!("{topo:?} {pr:?}: Taylor remainders {rem:?}, rates {rates:.3?}");
        for r in &rates {
            assert!((r - 2.0).abs() < 0.1, "{topo:?} {pr:?}: rates {rates:?}");
        }
    }
}

#[test]
fn a_junction_that_cannot_converge_is_a_typed_error_naming_it() {
    // an inflow far beyond what the vessels carry: the flow turns supercritical at the
    // junction or in a vessel; either way a typed error naming the place, never a panic
    let p = network(Topo::Bif, JunctionPressure::Total, 0.5, 400, false);
    let mut spec = p.network().spec().clone();
    let t_end = DT * 400.0;
    spec.inlets[0].1 = Condition::Flux(series(t_end, |t| 4e3 * pulse(t, 0.5 * t_end)));
    let p2 = NetProblem::new(Network::try_from(spec).unwrap(), DT, 400, None).unwrap();
    let e = simulate_network(&p2, 10).unwrap_err();
    println!("{e}");
    assert!(e.is_unstable_state(), "{e:?}");
    match &e {
        Tg1dError::Junction { junction, step, .. } => {
            assert!(junction.contains("parents p") && *step > 0, "{e}")
        }
        Tg1dError::InVessel { vessel, .. } => {
            assert!(["p", "c1", "c2"].contains(&vessel.as_str()), "{e}")
        }
        _ => panic!("not a junction or vessel error: {e:?}"),
    }
}

/// A random tree of up to 20 vessels: each new vessel starts at the end of a random earlier one
/// that has fewer than three children; random conditions at the free ends; random parameters,
/// about a third of the vessels with a visco-elastic wall.
fn random_network(seed: u64, n: usize, dt: f64) -> std::result::Result<NetProblem, Tg1dError> {
    random_network_with(seed, n, dt, None)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
    /// Random networks (random trees of up to 20 vessels, conditions, parameters, time steps on
    /// both sides of the CFL limit): a value without NaN or a typed error, never a panic.
    #[test]
    fn random_networks_give_a_value_or_a_typed_error(seed in 0u64..1_000_000, n in 1usize..=20, dt_exp in -6.0f64..-3.5) {
        let dt = 10f64.powf(dt_exp);
        match random_network(seed, n, dt).and_then(|p| simulate_network(&p, 50)) {
            Ok(tr) => {
                for v in 0..tr.area.len() {
                    prop_assert!(tr.area[v].iter().chain(&tr.flux[v]).all(|x| x.is_finite()));
                }
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(!msg.is_empty());
            }
        }
    }
}

/// Leaving a vessel's beta1 adjoint out changes no other entry of the gradient (bitwise) and
/// marks its beta1 entry NaN; asked for, it is the full gradient's.
#[test]
fn the_beta1_adjoint_left_out_changes_nothing_else() {
    use tg1d_core::adjoint::gradient_network_beta1;
    let p = network(Topo::Bif, JunctionPressure::Total, 0.6, 300, false);
    let o = net_obs(&p);
    let (m, g, _) = gradient_network(&p, &refs(&o), None).unwrap();
    let mask = [true, false, false];
    let (m2, g2, _) = gradient_network_beta1(&p, &refs(&o), None, &mask).unwrap();
    assert_eq!(m.j.to_bits(), m2.j.to_bits());
    for v in 0..3 {
        assert!(g[v].beta1.is_finite() && g[v].beta1 != 0.0);
        if mask[v] {
            assert_eq!(g2[v].beta1.to_bits(), g[v].beta1.to_bits());
        } else {
            assert!(g2[v].beta1.is_nan());
        }
        let (mut a, mut b) = (g[v].clone(), g2[v].clone());
        a.beta1 = 0.0;
        b.beta1 = 0.0;
        assert_eq!(grad_bits(&a), grad_bits(&b), "vessel {v}");
    }
    assert!(gradient_network_beta1(&p, &refs(&o), None, &[true]).is_err());
}

/// A trajectory's bits, or the error's text.
fn run_bits(s: tg1d_core::forward::net::NetSetup) -> std::result::Result<Vec<u64>, String> {
    let mut nw = tg1d_core::forward::net::NetWorkspace::for_forward(&s);
    tg1d_tests::builders::trajectory_bits(&s, &mut nw)
}

/// The fused passes (one kernel pass and one assembly over every node of a network whose
/// vessels share alpha, K_R, beta1) give bitwise the vessel-by-vessel result, on every topology,
/// both junction pressures, beta1 = 1/2 (square root) and 0.6 (general power).
#[test]
fn fused_passes_are_the_vessel_by_vessel_step_bitwise() {
    use tg1d_core::forward::net::NetSetup;
    for topo in [Topo::Two, Topo::Bif, Topo::Trif, Topo::Merge] {
        for pressure in [JunctionPressure::Total, JunctionPressure::Static] {
            for beta1 in [0.5, 0.6] {
                let p = network(topo, pressure, beta1, 300, false);
                let s = NetSetup::new(&p).unwrap();
                assert!(s.fused(), "{topo:?}: the vessels share their scalars");
                let fused = run_bits(s.clone()).unwrap();
                let plain = run_bits(s.without_fused_passes()).unwrap();
                assert!(fused == plain, "{topo:?} {pressure:?} beta1 {beta1}");
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]
    /// Random networks with a common beta1, time steps on both sides of the CFL limit: the fused
    /// and the vessel-by-vessel steps give the same bits, or the same error.
    #[test]
    fn fused_passes_agree_on_random_networks(seed in 0u64..1_000_000, n in 2usize..=20, dt_exp in -6.0f64..-3.5) {
        use tg1d_core::forward::net::NetSetup;
        let dt = 10f64.powf(dt_exp);
        if let Ok(p) = random_network_with(seed, n, dt, Some(0.5)) {
            if let Ok(s) = NetSetup::new(&p) {
                prop_assert!(s.fused());
                prop_assert_eq!(run_bits(s.clone()), run_bits(s.without_fused_passes()));
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// network parameters: "<vessel>.<name>" and shared factors

use tg1d_core::optim::batch::NetBatchItem;
use tg1d_core::params::{NetParam, NetParamSet, Param};

fn param_set(p: &NetProblem) -> NetParamSet {
    let net = &p.network();
    let named = |n: &str| NetParam::parse(net, n).unwrap();
    let params = vec![
        named("p.beta0"),
        named("c1.r1"),
        named("c2.rt"),
        named("p.inlet"),
        named("c1.friction"),
        named("c2.area0"),
        NetParam::factor(net, "children stiffness", &["c1.beta0", "c2.beta0"]).unwrap(),
        NetParam::factor(net, "wk scale", &["c1.r2", "c1.c"]).unwrap(),
    ];
    NetParamSet::new(p, &params).unwrap()
}

#[test]
fn network_parameters_pull_back_the_gradient_their_pushforward_gives() {
    let p = network(Topo::Bif, JunctionPressure::Total, 0.5, 400, false);
    let obs = net_obs(&p);
    let o = refs(&obs);
    let set = param_set(&p);
    let (_, g, _) = gradient_network(&p, &o, None).unwrap();
    let pb = set.pullback(&p, &g).unwrap();
    assert_eq!(pb.len(), set.len());
    for j in 0..set.len() {
        let d = set.pushforward(&p, j).unwrap();
        let via = dot(&g, &d);
        assert!(
            (via - pb[j]).abs() <= 1e-12 * via.abs().max(pb[j].abs()).max(1e-300),
            "component {j}: {via} vs {}",
            pb[j]
        );
    }
    // theta of the base problem: the values, and 1 for the factors
    let x = set.get(&p).unwrap();
    let (o6, _) = set.range(6);
    assert_eq!(x[o6], 1.0);
    assert_eq!(x[o6 + 1], 1.0);
    let again = set.apply(&p, &x).unwrap();
    assert_eq!(again, p);
}

#[test]
fn network_parameter_gradients_match_central_differences() {
    let p = network(Topo::Bif, JunctionPressure::Static, 0.5, 400, false);
    let obs = net_obs(&p);
    let o = refs(&obs);
    let set = param_set(&p);
    let (_, g, _) = gradient_network(&p, &o, None).unwrap();
    let pb = set.pullback(&p, &g).unwrap();
    let x0 = set.get(&p).unwrap();
    // one component of each parameter: a node of p.beta0, c1.r2, c2.rt, a sample of p.inlet,
    // c1.friction, a node of c2.area0, the two factors
    let comps: Vec<usize> = (0..set.params.len())
        .map(|k| {
            let (o, n) = set.range(k);
            o + n / 2
        })
        .collect();
    for j in comps {
        // fourth-order central differences (truncation O(h^4)) with h = 1e-3 of the value:
        // below it the round-off of J (1e-14 of it) dominates these small sensitivities
        let k = (0..set.params.len())
            .rev()
            .find(|k| set.range(*k).0 <= j)
            .unwrap();
        let (off, n) = set.range(k);
        // (the scale of the parameter: a sample of a pulse may be 0)
        let h = 1e-3 * x0[off..off + n].iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let jj = |s: f64| {
            let mut x = x0.clone();
            x[j] += s * h;
            misfit_network(&set.apply(&p, &x).unwrap(), &o).unwrap().j
        };
        let fd = (8.0 * (jj(1.0) - jj(-1.0)) - (jj(2.0) - jj(-2.0))) / (12.0 * h);
        let rel = (fd - pb[j]).abs() / fd.abs().max(pb[j].abs());
        println!(
            "theta[{j}] ({}): adjoint {:+.9e}, central differences {fd:+.9e}, rel {rel:.1e}",
            set.names(p.network())[k],
            pb[j]
        );
        assert!(rel <= 1e-6, "theta[{j}]: {} vs {fd}", pb[j]);
    }
}

#[test]
fn network_parameter_names_are_checked() {
    let p = network(Topo::Bif, JunctionPressure::Total, 0.5, 10, false);
    let net = &p.network();
    for (name, words) in [
        ("beta0", vec!["<vessel>.<name>"]),
        ("x.beta0", vec!["'x' is no vessel"]),
        ("p.nope", vec!["p.parameter name", "unknown parameter"]),
        ("=p.beta0", vec!["with a label before the '='"]),
        ("f=p.beta0+", vec!["<vessel>.<name>"]),
        ("f=p.beta0+g=c1.beta0", vec!["is itself a factor"]),
        ("f=p.beta0+x.r2", vec!["'x' is no vessel"]),
    ] {
        let e = NetParam::parse(net, name).unwrap_err().to_string();
        for w in words {
            assert!(e.contains(w), "{name}: {e}");
        }
    }
    // an input of a junction end, a condition the vessel does not have, a duplicate
    let e = NetParamSet::new(&p, &[NetParam::parse(net, "c1.inlet").unwrap()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("c1.inlet") && e.contains("a junction"), "{e}");
    let e = NetParamSet::new(&p, &[NetParam::parse(net, "c2.r1").unwrap()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("c2.r1") && e.contains("reflection"), "{e}");
    let dup = [
        NetParam::parse(net, "c1.beta0").unwrap(),
        NetParam::factor(net, "f", &["c1.beta0", "c2.beta0"]).unwrap(),
    ];
    let e = NetParamSet::new(&p, &dup).unwrap_err().to_string();
    assert!(e.contains("named twice"), "{e}");
    // a factor written as text is the factor built in code
    assert_eq!(
        NetParam::parse(net, " f = c1.beta0 + c2.beta0").unwrap(),
        NetParam::factor(net, "f", &["c1.beta0", "c2.beta0"]).unwrap()
    );
}

/// The aortic bifurcation of Boileau et al. 2015 (benchmark test 4; data/reference README):
/// aorta 8.6 cm, R 0.86 cm, beta0 = (4/3) E h / R = 8e5; iliacs 8.5 cm, R 0.6 cm, 1.12e6;
/// Pext = Pd = 94666.67; Windkessels R1 681.23, C 3.6664e-5, R2 31013; rho 1.06, mu 0.04
/// (Kr = 22 pi nu); 1 mm elements; the first 40 ms of a smooth systolic inflow.
fn boileau_bifurcation(n_steps: usize) -> NetProblem {
    let nu = 0.04 / 1.06;
    let kr = 22.0 * std::f64::consts::PI * nu;
    let pd = 94666.67;
    let vessel = |len: f64, r: f64, b0: f64| {
        let n = (len / 0.1).round() as usize;
        let a0 = std::f64::consts::PI * r * r;
        Vessel::builder(Mesh::uniform(0.0, len, n).unwrap(), vec![a0; n + 1])
            .beta0(vec![b0; n + 1])
            .friction(kr)
            .density(1.06)
            .external_pressure(pd)
            .build()
            .unwrap()
    };
    let dt = 5e-5;
    let t_end = dt * n_steps as f64;
    let inflow = Condition::Flux(series(t_end, |t| 80.0 * pulse(t, 0.3)));
    let wk = || Condition::Windkessel(Windkessel::new(681.23, 3.6664e-5, 31013.0, 0.0).unwrap());
    let net = Network::new(
        vec![
            ("aorta".into(), vessel(8.6, 0.86, 8e5)),
            ("iliac_L".into(), vessel(8.5, 0.6, 1.12e6)),
            ("iliac_R".into(), vessel(8.5, 0.6, 1.12e6)),
        ],
        vec![Junction::new(
            &["aorta"],
            &["iliac_L", "iliac_R"],
            JunctionPressure::Static,
        )],
        vec![("aorta".into(), inflow)],
        vec![("iliac_L".into(), wk()), ("iliac_R".into(), wk())],
    )
    .unwrap();
    // start at the Windkessels' steady state would need a periodic run; rest at Pd is the
    // benchmark's start
    NetProblem::new(net, dt, n_steps, None).unwrap()
}

#[test]
fn boileau_bifurcation_gradient_matches_central_differences_to_8_digits() {
    // 60 ms: the pulse reaches the Windkessels (17 cm at about 6 m/s) and comes back
    let p = boileau_bifurcation(1200);
    let t_end = p.dt() * p.n_steps() as f64;
    // flux at the aorta's midpoint and the iliacs' midpoints, pressure at the junction
    let ts: Vec<f64> = (1..=60).map(|k| t_end * k as f64 / 60.0).collect();
    let nt = ts.len();
    let mk = |z: f64, q: f64, pressure: Option<f64>| {
        let o = Observations::new(
            vec![z],
            ts.clone(),
            vec![f64::NAN; nt],
            vec![q; nt],
            vec![1.0],
            vec![1.0],
        )
        .unwrap();
        match pressure {
            Some(pv) => o.with_pressure(vec![pv; nt], vec![1e-3]).unwrap(),
            None => o,
        }
    };
    let obs = vec![
        (0usize, mk(4.3, 30.0, None)),
        (0, mk(8.6, 20.0, Some(94666.67 + 5000.0))),
        (1, mk(4.25, 12.0, None)),
        (2, mk(4.25, 9.0, None)),
    ];
    let o = refs(&obs);
    let net = &p.network();
    let f = |label: &str, m: &[&str]| NetParam::factor(net, label, m).unwrap();
    let params = vec![
        f("aorta stiffness", &["aorta.beta0"]),
        f("left iliac stiffness", &["iliac_L.beta0"]),
        f("right iliac stiffness", &["iliac_R.beta0"]),
        NetParam::parse(net, "iliac_L.r1").unwrap(),
        NetParam::parse(net, "iliac_R.r1").unwrap(),
        f("peripheral compliance", &["iliac_L.c", "iliac_R.c"]),
    ];
    let set = NetParamSet::new(&p, &params).unwrap();
    let (_, g, _) = gradient_network(&p, &o, None).unwrap();
    let pb = set.pullback(&p, &g).unwrap();
    let x0 = set.get(&p).unwrap();
    for j in 0..set.len() {
        // fourth-order central differences: truncation O(h^4), h = 1e-3 of the value
        let h = 1e-3 * x0[j].abs();
        let jj = |s: f64| {
            let mut x = x0.clone();
            x[j] += s * h;
            misfit_network(&set.apply(&p, &x).unwrap(), &o).unwrap().j
        };
        let fd = (8.0 * (jj(1.0) - jj(-1.0)) - (jj(2.0) - jj(-2.0))) / (12.0 * h);
        let rel = (fd - pb[j]).abs() / fd.abs().max(pb[j].abs());
        println!(
            "Boileau bifurcation {}: adjoint {:+.12e}, differences {fd:+.12e}, rel {rel:.1e}",
            set.names(net)[j],
            pb[j]
        );
        assert!(
            rel <= 1e-8,
            "{}: {} vs {fd} ({rel:e})",
            set.names(net)[j],
            pb[j]
        );
    }
}

#[test]
fn checkpointed_network_gradient_is_bitwise_the_full_history_one() {
    let p = network(Topo::Trif, JunctionPressure::Total, 0.57, 400, false);
    let obs = net_obs(&p);
    let o = refs(&obs);
    let (m, g, full) = gradient_network(&p, &o, None).unwrap();
    for budget in [45_000usize, 60_000, 150_000] {
        let (mc, gc, st) = gradient_network(&p, &o, Some(budget)).unwrap();
        assert!(st.bytes_held <= budget && st.recomputed_steps > 0, "{st:?}");
        assert_eq!(m.j.to_bits(), mc.j.to_bits());
        for (a, b) in g.iter().zip(&gc) {
            assert_eq!(grad_bits(a), grad_bits(b));
        }
        println!(
            "budget {budget}: held {} bytes, recomputed {} steps (full history {} bytes)",
            st.bytes_held, st.recomputed_steps, full.bytes_held
        );
    }
}

#[test]
fn junction_newton_converges_when_pext_dwarfs_the_stiffness() {
    // Pext = 1e6 against beta0 = 1e4: the round-off of Pext + psi alone (1e-10) would be a
    // Newton step of 1e-14 A0; the junction works with pressures relative to a common Pext
    let t_end = 1e-4 * 200.0;
    let v = |n: usize| tapered(1.0, n, (0.8, 0.75), (1.2e4, 1.3e4), 0.5, 1e6);
    let net = Network::new(
        vec![
            ("p".into(), v(10)),
            ("c1".into(), v(8)),
            ("c2".into(), v(9)),
        ],
        vec![Junction::new(
            &["p"],
            &["c1", "c2"],
            JunctionPressure::Total,
        )],
        vec![(
            "p".into(),
            Condition::Flux(series(t_end, |t| 2.0 * pulse(t, 0.5 * t_end))),
        )],
        vec![
            ("c1".into(), Condition::NonReflecting),
            ("c2".into(), Condition::Reflection(0.5)),
        ],
    )
    .unwrap();
    let p = NetProblem::new(net, 1e-4, 200, None).unwrap();
    let tr = simulate_network(&p, 200).unwrap();
    assert!(
        tr.flux[1].iter().any(|q| q.abs() > 1e-3),
        "the pulse crossed the junction"
    );
}

/// The bifurcation twin: two stiffness factors (parent, children) and the reflection
/// coefficient of c2, truth (1.15, 0.9, 0.45); flux at four sections of every vessel, every 20
/// steps (the truth's own model values); the factors' bounds `factor_bounds`, Rt's (-0.9, 0.9).
#[allow(clippy::type_complexity)]
fn bifurcation_twin(
    factor_bounds: [(f64, f64); 2],
) -> (
    NetProblem,
    Vec<NetParam>,
    [f64; 3],
    Vec<(usize, Observations)>,
    Vec<tg1d_core::optim::NetBounds>,
) {
    let p = network(Topo::Bif, JunctionPressure::Total, 0.5, 400, false);
    let net = &p.network();
    let params = vec![
        NetParam::factor(net, "parent stiffness", &["p.beta0"]).unwrap(),
        NetParam::factor(net, "children stiffness", &["c1.beta0", "c2.beta0"]).unwrap(),
        NetParam::parse(net, "c2.rt").unwrap(),
    ];
    let truth_x = [1.15, 0.9, 0.45];
    let truth = NetParamSet::new(&p, &params)
        .unwrap()
        .apply(&p, &truth_x)
        .unwrap();
    let data = twin_data(&truth);
    let bounds = params
        .iter()
        .zip([factor_bounds[0], factor_bounds[1], (-0.9, 0.9)])
        .map(|(q, (lo, hi))| tg1d_core::optim::NetBounds {
            param: q.clone(),
            lo: vec![lo],
            hi: vec![hi],
        })
        .collect();
    (p, params, truth_x, data, bounds)
}

#[test]
fn a_bifurcation_twin_recovers_two_stiffness_factors_and_a_resistance() {
    use tg1d_core::optim::{estimate_network, EstimateOptions};
    let (p, params, truth_x, data, bounds) = bifurcation_twin([(0.5, 2.0), (0.5, 2.0)]);
    let net = &p.network();
    let o = refs(&data);
    let res = estimate_network(&p, &o, &bounds, None, &EstimateOptions::default(), None).unwrap();
    println!(
        "twin: x = {:?} (truth {truth_x:?}), J {:.2e} -> {:.2e}, {} iterations, {} forward runs, {} gradients, {}",
        res.x, res.history[0], res.fun, res.nit, res.nfev, res.njev, res.message
    );
    assert!(res.success, "{}", res.message);
    for (x, t) in res.x.iter().zip(truth_x) {
        assert!((x / t - 1.0).abs() < 1e-4, "{:?} vs {truth_x:?}", res.x);
    }
    // a factor's name is what NetParam::parse reads back
    assert_eq!(
        res.names,
        vec![
            "parent stiffness=p.beta0",
            "children stiffness=c1.beta0+c2.beta0",
            "c2.rt"
        ]
    );
    for (n, q) in res.names.iter().zip(&params) {
        assert_eq!(&NetParam::parse(net, n).unwrap(), q);
    }
    assert!(res.nfev >= res.njev && res.history.len() == res.nit as usize + 1);
}

/// The logarithmic scaling (`EstimateOptions::log_scale`): the twin above comes back, from
/// the same start, with its positive parameters scaled in their logarithm (the reflection
/// coefficient, with a negative lower bound, stays linear); the reported gradient is the
/// gradient of J in the parameters' own units (the chain rule through `exp`), against the
/// adjoint at the estimate; and a single vessel refuses the option.
#[test]
fn the_log_scaled_twin_recovers_the_truth_and_reports_the_gradient_in_own_units() {
    use tg1d_core::adjoint::gradient_network;
    use tg1d_core::optim::{estimate, estimate_network, Bounds, EstimateOptions};
    let (p, params, truth_x, data, bounds) = bifurcation_twin([(0.2, 5.0), (0.2, 5.0)]);
    let set = NetParamSet::new(&p, &params).unwrap();
    let o = refs(&data);
    let run = |log_scale: bool| {
        let opts = EstimateOptions {
            log_scale,
            ..EstimateOptions::default()
        };
        estimate_network(&p, &o, &bounds, None, &opts, None).unwrap()
    };
    let (lin, log) = (run(false), run(true));
    println!(
        "linear: x {:?}, {} iterations, {} runs; log: x {:?}, {} iterations, {} runs",
        lin.x, lin.nit, lin.nfev, log.x, log.nit, log.nfev
    );
    assert!(log.success, "{}", log.message);
    for (x, t) in log.x.iter().zip(truth_x) {
        assert!((x / t - 1.0).abs() < 1e-4, "{:?} vs {truth_x:?}", log.x);
    }
    // the reported jac is dJ/dtheta at the estimate
    let (_, g, _) = gradient_network(&log.problem, &o, None).unwrap();
    let gt = set.pullback(&log.problem, &g).unwrap();
    let scale = gt.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    for (a, b) in log.jac.iter().zip(&gt) {
        assert!(
            (a - b).abs() <= 1e-9 * scale,
            "jac {:?} vs dJ/dtheta {gt:?}",
            log.jac
        );
    }
    // the two scalings search differently
    assert_ne!(lin.nfev, 0);
    assert!(lin.x != log.x || lin.nit != log.nit);
    // a single vessel refuses it, naming the option
    let sp = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::FluxWindkessel, 60);
    let so = tg1d_tests::small_observations(&sp);
    let b = [Bounds {
        param: tg1d_core::params::Param::R2,
        lo: vec![1e3],
        hi: vec![1e6],
    }];
    let opts = EstimateOptions {
        log_scale: true,
        ..EstimateOptions::default()
    };
    let e = estimate(&sp, &so, &b, None, &opts, None).unwrap_err();
    assert!(
        e.to_string().contains("log_scale") && e.to_string().contains("one-vessel network"),
        "{e}"
    );
}

/// Damped Gauss–Newton (`Method::GaussNewton`, docs/model.md §6): (1) its gradient `S^T r`
/// is the adjoint gradient, with waveform flux and pressure rows and clinical rows (a cuff, a
/// mean flow, a flow split) that do not fit, so every kind of residual counts; (2) it brings the
/// noise-free bifurcation twin back to 1e-8 in a few iterations, fewer than L-BFGS takes to
/// 1e-4, with the bounds kept at every trial; (3) it refuses the periodic restart, and a single
/// vessel refuses the method, naming the option.
#[test]
fn gauss_newton_has_the_adjoint_gradient_and_recovers_the_twin_in_few_iterations() {
    use tg1d_core::adjoint::gradient_network;
    use tg1d_core::clinical::{Clinical, FlowSplit};
    use tg1d_core::optim::{estimate, estimate_network, Bounds, EstimateOptions, Method};
    let (p, params, truth_x, data, bounds) = bifurcation_twin([(0.5, 2.0), (0.5, 2.0)]);
    let set = NetParamSet::new(&p, &params).unwrap();
    let gn = EstimateOptions {
        method: Method::GaussNewton,
        ..EstimateOptions::default()
    };
    // (1) every kind of row, none of them fitting
    let t_end = p.dt() * p.n_steps() as f64;
    let mut mixed = data.clone();
    let (v1, o1) = mixed[1].clone();
    let m = o1.nt() * o1.nz();
    let pressure: Vec<f64> = (0..m)
        .map(|k| PEXT + 2.0e3 + 10.0 * (k % 7) as f64)
        .collect();
    let o1 = o1.with_pressure(pressure, vec![1e-3; m]).unwrap();
    mixed[1] = (v1, o1);
    let (v0, o0) = mixed[0].clone();
    let o0 = o0
        .with_clinical(cuff_and_mean_flow(0.5, 0.3, t_end))
        .unwrap();
    mixed[0] = (v0, o0);
    let (v2, o2) = mixed[2].clone();
    let o2 = o2
        .with_clinical(vec![Clinical::FlowSplit(FlowSplit {
            z: 0.4,
            window: (0.0, t_end),
            reference_vessel: Some("p".into()),
            reference_z: 0.5,
            fraction: 0.3,
            weight: 5.0,
        })])
        .unwrap();
    mixed[2] = (v2, o2);
    let om = refs(&mixed);
    let at_start = EstimateOptions {
        max_iter: 0,
        ..gn.clone()
    };
    let r0 = estimate_network(&p, &om, &bounds, None, &at_start, None).unwrap();
    let (m0, g, _) = gradient_network(&p, &om, None).unwrap();
    let gt = set.pullback(&p, &g).unwrap();
    // (the tangent runs' J sums the same terms as the forward run's, not in the same order)
    assert!(
        (r0.fun - m0.j).abs() <= 1e-12 * m0.j,
        "J from the tangent runs {} vs the forward run's {}",
        r0.fun,
        m0.j
    );
    for (a, b) in r0.jac.iter().zip(&gt) {
        assert!(
            (a - b).abs() <= 1e-9 * b.abs(),
            "S^T r {:?} vs the adjoint {gt:?}",
            r0.jac
        );
    }
    // (2) the noise-free twin
    let o = refs(&data);
    let checked = std::sync::Arc::new(std::sync::Mutex::new(true));
    let ok = checked.clone();
    let (lo, hi): (Vec<f64>, Vec<f64>) = bounds.iter().map(|b| (b.lo[0], b.hi[0])).unzip();
    let cb: tg1d_core::optim::estimate::Callback = Box::new(move |info| {
        let inside = info
            .x
            .iter()
            .zip(lo.iter().zip(&hi))
            .all(|(x, (l, h))| l <= x && x <= h);
        *ok.lock().unwrap() &= inside;
        true
    });
    let res = estimate_network(&p, &o, &bounds, None, &gn, Some(cb)).unwrap();
    let lb = estimate_network(&p, &o, &bounds, None, &EstimateOptions::default(), None).unwrap();
    println!(
        "Gauss-Newton: x {:?}, {} iterations, {} forward runs, {} tangent runs, {}; L-BFGS: {} iterations, {} forward runs, {} gradients",
        res.x, res.nit, res.nfev, res.njev, res.message, lb.nit, lb.nfev, lb.njev
    );
    assert!(res.success, "{}", res.message);
    assert!(*checked.lock().unwrap(), "an iterate left the bounds");
    for (x, t) in res.x.iter().zip(truth_x) {
        assert!((x / t - 1.0).abs() < 1e-8, "{:?} vs {truth_x:?}", res.x);
    }
    assert!(
        res.nit <= 10 && res.nit < lb.nit,
        "{} vs {}",
        res.nit,
        lb.nit
    );
    // a Jacobian (three tangent runs) per iteration, and the accepted point's adjoint gradient
    assert_eq!(res.njev, 4 * res.nit);
    assert_eq!(res.history.len(), res.nit as usize + 1);
    // (3) what it refuses
    let e = estimate_network(
        &p,
        &o,
        &bounds,
        None,
        &EstimateOptions {
            restart_every: 1,
            ..gn.clone()
        },
        None,
    )
    .unwrap_err();
    assert!(e.to_string().contains("restart_every"), "{e}");
    let sp = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::FluxWindkessel, 60);
    let so = tg1d_tests::small_observations(&sp);
    let b = [Bounds {
        param: tg1d_core::params::Param::R2,
        lo: vec![1e3],
        hi: vec![1e6],
    }];
    let e = estimate(&sp, &so, &b, None, &gn, None).unwrap_err();
    assert!(
        e.to_string().contains("method") && e.to_string().contains("one-vessel network"),
        "{e}"
    );
}

/// Flux at four sections of every vessel, every 20 steps: `truth`'s own model values.
fn twin_data(truth: &NetProblem) -> Vec<(usize, Observations)> {
    flux_data(truth, &net_obs(truth))
}

#[test]
fn a_network_batch_is_bitwise_the_estimations_one_by_one_whatever_the_threads() {
    use tg1d_core::optim::batch::{estimate_jobs, estimate_network_batch, Job, JobResult};
    use tg1d_core::optim::{estimate_network, EstimateOptions, NetBounds};
    let mut items = Vec::new();
    for (k, topo) in [Topo::Bif, Topo::Two, Topo::Merge, Topo::Bif]
        .into_iter()
        .enumerate()
    {
        let p = network(topo, JunctionPressure::Total, 0.5, 300, false);
        let net = &p.network();
        let last = net.name(net.len() - 1).to_string();
        let params = vec![
            NetParam::factor(net, "stiffness", &[&format!("{}.beta0", net.name(0))]).unwrap(),
            NetParam::parse(net, &format!("{last}.friction")).unwrap(),
        ];
        let truth = NetParamSet::new(&p, &params)
            .unwrap()
            .apply(&p, &[1.0 + 0.05 * k as f64, 1.2])
            .unwrap();
        let bounds: Vec<NetBounds> = params
            .iter()
            .zip([(0.5, 2.0), (0.1, 5.0)])
            .map(|(q, (lo, hi))| NetBounds {
                param: q.clone(),
                lo: vec![lo],
                hi: vec![hi],
            })
            .collect();
        items.push(NetBatchItem {
            obs: twin_data(&truth),
            problem: p,
            bounds,
            x0: None,
        });
    }
    // an item that fails (lo > hi) fails alone, at its place
    let mut bad = items[1].clone();
    bad.bounds[1].lo = vec![6.0];
    items.insert(2, bad);
    let opts = EstimateOptions {
        max_iter: 8,
        ..EstimateOptions::default()
    };
    let one_by_one: Vec<_> = items
        .iter()
        .map(|it| estimate_network(&it.problem, &it.obs_refs(), &it.bounds, None, &opts, None))
        .collect();
    let serial = estimate_network_batch(&items, &opts, Some(1)).unwrap();
    let parallel = estimate_network_batch(&items, &opts, Some(2)).unwrap();
    let mixed = estimate_jobs(
        &items.iter().cloned().map(Job::Network).collect::<Vec<_>>(),
        &|_| &opts,
        None,
    )
    .unwrap();
    assert_eq!(serial.len(), 5);
    for (k, one) in one_by_one.iter().enumerate() {
        let m = match &mixed[k] {
            Ok(JobResult::Network(r)) => Ok(r),
            Ok(JobResult::Single(_)) => panic!("item {k}: a single-vessel result"),
            Err(e) => Err(e),
        };
        let runs = [serial[k].as_ref(), parallel[k].as_ref(), m];
        match one {
            Err(e) => {
                assert_eq!(k, 2);
                assert!(e.to_string().contains("lo = 6"), "{e}");
                for r in runs {
                    assert_eq!(r.unwrap_err().to_string(), e.to_string());
                }
            }
            Ok(one) => {
                assert!(one.nit > 0 && one.fun < one.history[0], "item {k}");
                for r in runs {
                    let r = r.unwrap();
                    assert_eq!(bits(&r.x), bits(&one.x), "item {k}");
                    assert_eq!(bits(&r.jac), bits(&one.jac), "item {k}");
                    assert_eq!(bits(&r.history), bits(&one.history), "item {k}");
                    assert_eq!((r.nit, r.nfev, r.njev), (one.nit, one.nfev, one.njev));
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// ADAN56 (77 segments, 46 junctions, 31 Windkessels; openBF's mesh), over a short horizon

/// ADAN56 from openBF's file, its first `n_steps` steps.
fn adan56(n_steps: usize) -> NetProblem {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/openbf/adan56.yaml");
    let p = tg1d_core::openbf::load(&path, None, Some(1)).unwrap();
    p.with_n_steps(n_steps).unwrap()
}

/// Flux at the midpoint of ten segments (every 10th step), pressure at two.
fn adan56_obs(p: &NetProblem) -> Vec<(usize, Observations)> {
    let t_end = p.dt() * p.n_steps() as f64;
    let ts: Vec<f64> = (1..=p.n_steps() / 10)
        .map(|k| (10 * k) as f64 * p.dt())
        .collect();
    let mut rng = Rng::new(56);
    (0..10)
        .map(|k| {
            let v = k * 7 % p.network().len();
            let z = p.network().vessel(v).mesh().z();
            let zs = vec![0.5 * (z[0] + z[z.len() - 1])];
            let m = ts.len();
            let flux: Vec<f64> = (0..m).map(|_| 2.0 * rng.sym()).collect();
            let o = Observations::new(
                zs,
                ts.clone(),
                vec![f64::NAN; m],
                flux,
                vec![1.0],
                vec![1.0],
            )
            .unwrap();
            let o = if k < 2 {
                let pres: Vec<f64> = (0..m).map(|_| 1.0e5 * (1.0 + 0.1 * rng.sym())).collect();
                o.with_pressure(pres, vec![1e-6]).unwrap()
            } else {
                o
            };
            assert!(t_end > 0.0);
            (v, o)
        })
        .collect()
}

/// A direction in every segment's stiffness field and every outlet's R1, C, R2 (zero elsewhere).
fn stiffness_and_windkessel_direction(p: &NetProblem, seed: u64) -> Vec<InputVector> {
    let mut rng = Rng::new(seed);
    let mut d = InputVector::zeros_for_network(p.network());
    for (v, dv) in d.iter_mut().enumerate() {
        let ves = p.network().vessel(v);
        dv.beta0 = ves.beta0().iter().map(|b| 1e-2 * b * rng.sym()).collect();
        if let Some(Condition::Windkessel(w)) =
            p.network().condition(v, tg1d_core::forward::Side::Outlet)
        {
            dv.windkessel = vec![
                1e-2 * w.r1 * rng.sym(),
                1e-2 * w.c * rng.sym(),
                1e-2 * w.r2 * rng.sym(),
            ];
        }
    }
    d
}

/// ADAN56's 46 junctions conserve mass to round-off at every kept step of the first 1500 steps
/// (72 ms: the pulse has crossed the arch's and the thoracic aorta's junctions); openBF reports
/// up to about 1 % imbalance at its ADAN56 junctions. Round-off here is that of the
/// compatibility lines `Q = w + mu A`, whose terms are of the order of `A c` (c the wave speed)
/// and cancel to the flux: the imbalance is measured against `max_m A0_m c0_m` of the junction,
/// and, where the pulse has fully arrived (`max |Q| >= 1 cm^3/s`), also against `max |Q|`.
#[test]
fn adan56_junctions_conserve_mass_to_round_off() {
    let p = adan56(1500);
    let tr = simulate_network(&p, 10).unwrap();
    let net = &p.network();
    let (mut worst_ac, mut worst_q): (f64, f64) = (0.0, 0.0);
    let mut crossed = 0;
    for j in 0..net.junctions().len() {
        let mut ac = 0.0f64;
        for &(v, side) in net.junction_ends(j) {
            let ves = net.vessel(v);
            let b = match side {
                tg1d_core::forward::Side::Outlet => ves.a0().len() - 1,
                tg1d_core::forward::Side::Inlet => 0,
            };
            let c0 = (ves.beta0()[b] * ves.beta1() / ves.rho()).sqrt();
            ac = ac.max(ves.a0()[b] * c0);
        }
        let (imb, scale) = junction_imbalance(net, &tr, j);
        worst_ac = worst_ac.max(imb / ac);
        if scale >= 1.0 {
            crossed += 1;
            worst_q = worst_q.max(imb / scale);
        }
    }
    println!(
        "ADAN56: worst |sum s Q| / max A0 c0 = {worst_ac:.1e}; over the {crossed} junctions the pulse \
         has reached, / max |Q| = {worst_q:.1e}"
    );
    assert!(crossed >= 5, "the pulse reached {crossed} junctions only");
    assert!(
        worst_ac <= 2e-15,
        "junction mass imbalance {worst_ac:e} of A0 c0"
    );
    assert!(
        worst_q <= 5e-13,
        "junction mass imbalance {worst_q:e} of max |Q|"
    );
}

/// The gradient of a misfit on ADAN56 (flux at ten segments, pressure at two) with respect to
/// every segment's stiffness field and every outlet's R1, C, R2, checkpointed inside 16 MiB (a
/// tenth of the history): the dot-product test against the tangent (every input, not only those)
/// and central differences in two directions.
#[test]
fn adan56_gradient_passes_the_dot_product_test_and_central_differences() {
    let p = adan56(300);
    let obs = adan56_obs(&p);
    let o = refs(&obs);
    let (m, g, stats) = gradient_network(&p, &o, Some(16 << 20)).unwrap();
    println!("ADAN56 gradient, 300 steps: {stats:?}");
    let (_, g_full, _) = gradient_network(&p, &o, None).unwrap();
    for v in 0..g.len() {
        assert_eq!(
            grad_bits(&g[v]),
            grad_bits(&g_full[v]),
            "checkpointed = full history, vessel {v}"
        );
    }
    let d_all = direction(&p, 3);
    let tl = tangent_network(&p, &o, &d_all).unwrap().dj;
    let ad = dot(&g, &d_all);
    let rel = (tl - ad).abs() / tl.abs().max(ad.abs());
    println!("ADAN56 dot product: tangent {tl:+.12e} adjoint {ad:+.12e} rel {rel:.1e}");
    assert!(rel <= 1e-12, "{tl} vs {ad} ({rel:e})");
    for seed in [7u64, 8] {
        let d = stiffness_and_windkessel_direction(&p, seed);
        let eps = 1e-3;
        let jp = misfit_network(&perturbed(&p, &d, eps), &o).unwrap().j;
        let jm = misfit_network(&perturbed(&p, &d, -eps), &o).unwrap().j;
        let fd = (jp - jm) / (2.0 * eps);
        let ad = dot(&g, &d);
        let rel = (fd - ad).abs() / ad.abs();
        println!("ADAN56 central difference {seed}: {fd:+.10e} adjoint {ad:+.10e} rel {rel:.1e} (J {:.6e})", m.j);
        assert!(rel <= 1e-6, "{fd} vs {ad} ({rel:e})");
    }
}

// ---------------------------------------------------------------------------------------------
// identifiability on networks

use tg1d_core::identify::{identifiability, identifiability_network, Noise};

const NOISE: Noise = Noise {
    area: 0.01,
    flux: 0.1,
    pressure: 50.0,
    split: 0.0,
};

/// The network analysis of a one-vessel network is the single-vessel analysis, bitwise.
#[test]
fn identifiability_of_a_one_vessel_network_is_the_single_vessel_one() {
    let wk = Condition::Windkessel(Windkessel::new(1500.0, 3e-5, 2.0e4, PEXT).unwrap());
    let sp = single_problem(wk);
    let o = obs_on(0.0, 1.5, DT * 300.0, 4, true);
    let params = [Param::Beta0, Param::R1, Param::C];
    let id = identifiability(&sp, &o, &params, &NOISE).unwrap();
    let np = NetProblem::from_problem(&sp).unwrap();
    let nparams: Vec<NetParam> = params
        .iter()
        .map(|q| NetParam::Vessel {
            vessel: 0,
            param: *q,
        })
        .collect();
    let (idn, sites) = identifiability_network(&np, &[(0, &o)], &nparams, &NOISE).unwrap();
    assert_eq!(bits(&id.gauss_newton), bits(&idn.gauss_newton));
    assert_eq!(bits(&id.covariance), bits(&idn.covariance));
    assert_eq!(bits(&id.std_errors), bits(&idn.std_errors));
    assert_eq!(idn.names, ["vessel.beta0", "vessel.r1", "vessel.c"]);
    // five sections, each with area, flux and pressure data
    assert_eq!(sites.len(), 15);
    assert!(sites.iter().all(|s| s.values.len() == idn.theta.len()));
}

/// The Gauss–Newton matrix of a bifurcation (a field, a shared factor, Windkessel and reflection
/// values) against the one built from central differences of the model values.
#[test]
fn network_gauss_newton_matrix_matches_central_differences_of_the_model_values() {
    let p = network(Topo::Bif, JunctionPressure::Static, 0.5, 400, false);
    let t_end = DT * 400.0;
    let obs: Vec<(usize, Observations)> = (0..3)
        .map(|v| {
            let z = p.network().vessel(v).mesh().z();
            (v, obs_on(z[0], z[z.len() - 1], t_end, 30 + v as u64, false))
        })
        .collect();
    let o = refs(&obs);
    let net = &p.network();
    let params = vec![
        NetParam::factor(net, "children stiffness", &["c1.beta0", "c2.beta0"]).unwrap(),
        NetParam::parse(net, "c1.r1").unwrap(),
        NetParam::parse(net, "c1.c").unwrap(),
        NetParam::parse(net, "c2.rt").unwrap(),
    ];
    let (id, sites) = identifiability_network(&p, &o, &params, &NOISE).unwrap();
    let set = NetParamSet::new(&p, &params).unwrap();
    let theta = set.get(&p).unwrap();
    let zeros = InputVector::zeros_for_network(net);
    let values = |th: &[f64]| -> Vec<f64> {
        let t = tangent_network(&set.apply(&p, th).unwrap(), &o, &zeros).unwrap();
        t.area.iter().chain(&t.flux).cloned().collect()
    };
    let mut w = Vec::new();
    for q in [0, 1] {
        for (_, ob) in &obs {
            let (d, wt) = if q == 0 {
                (ob.area(), ob.weight_area())
            } else {
                (ob.flux(), ob.weight_flux())
            };
            w.extend(
                d.iter()
                    .zip(wt)
                    .map(|(d, w)| if d.is_finite() { *w } else { 0.0 }),
            );
        }
    }
    let cols: Vec<Vec<f64>> = (0..theta.len())
        .map(|j| {
            let eps = 1e-4 * if theta[j] != 0.0 { theta[j].abs() } else { 1.0 };
            let (mut tp, mut tm) = (theta.clone(), theta.clone());
            tp[j] += eps;
            tm[j] -= eps;
            let (vp, vm) = (values(&tp), values(&tm));
            vp.iter()
                .zip(&vm)
                .map(|(a, b)| (a - b) / (2.0 * eps))
                .collect()
        })
        .collect();
    let n = theta.len();
    for a in 0..n {
        for b in 0..n {
            let h: f64 = (0..w.len())
                .map(|k| w[k] * w[k] * cols[a][k] * cols[b][k])
                .sum();
            let g = id.gauss_newton[a * n + b];
            let scale = (id.gauss_newton[a * n + a] * id.gauss_newton[b * n + b]).sqrt();
            assert!(
                (h - g).abs() <= 1e-6 * scale,
                "H[{a},{b}]: differences {h:e}, tangent {g:e}"
            );
        }
    }
    assert!(id.std_errors.iter().all(|s| s.is_finite() && *s > 0.0));
    assert_eq!(sites.len(), 30);
    println!(
        "bifurcation: std errors {:?}, condition {:.3e}",
        id.std_errors, id.condition
    );
}

/// Before the pulse reaches the junction nothing downstream can be determined: the analysis
/// reports those parameters' directions as null (infinite standard errors), the others finite.
#[test]
fn parameters_the_data_cannot_see_have_null_directions_and_infinite_standard_errors() {
    let p = network(Topo::Bif, JunctionPressure::Total, 0.5, 60, false);
    let z = p.network().vessel(0).mesh().z();
    let obs = [(
        0usize,
        obs_on(z[0], 0.3 * z[z.len() - 1], DT * 60.0, 8, false),
    )];
    let o = refs(&obs);
    let net = &p.network();
    let params = vec![
        NetParam::parse(net, "p.friction").unwrap(),
        NetParam::parse(net, "c1.r1").unwrap(),
        NetParam::parse(net, "c1.c").unwrap(),
    ];
    let (id, _) = identifiability_network(&p, &o, &params, &NOISE).unwrap();
    println!(
        "null directions {}, std errors {:?}",
        id.null_directions, id.std_errors
    );
    assert_eq!(id.null_directions, 2);
    assert!(id.std_errors[0].is_finite());
    assert!(id.std_errors[1].is_infinite() && id.std_errors[2].is_infinite());
}
