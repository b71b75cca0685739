//! Small problems the integration tests share: tapered vessels on non-uniform meshes, data
//! series, pulses, observation sets.

use crate::Rng;
use tg1d_core::model::{Condition, Series, Vessel, Windkessel};
use tg1d_core::network::{Junction, JunctionPressure, NetProblem, Network};
use tg1d_core::observe::Observations;
use tg1d_core::Mesh;
use tg1d_core::Tg1dError;

/// The external pressure of these problems.
pub const PEXT: f64 = 50.0;

/// A tapered vessel with varying stiffness on a slightly non-uniform mesh.
#[allow(clippy::too_many_arguments)]
pub fn tapered(
    len: f64,
    n_el: usize,
    a0: (f64, f64),
    b0: (f64, f64),
    beta1: f64,
    pext: f64,
) -> Vessel {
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
        .beta1(beta1)
        .alpha(1.05)
        .friction(0.8)
        .external_pressure(pext)
        .build()
        .unwrap()
}

pub fn series(t_end: f64, f: impl Fn(f64) -> f64) -> Series {
    let ts: Vec<f64> = (0..=80).map(|k| k as f64 * t_end / 80.0 * 1.0001).collect();
    let v = ts.iter().map(|&t| f(t)).collect();
    Series::new("s", ts, v, false).unwrap()
}

pub fn pulse(t: f64, width: f64) -> f64 {
    if t > 0.0 && t < width {
        let s = (std::f64::consts::PI * t / width).sin();
        s * s
    } else {
        0.0
    }
}

/// Observations at five sites between `z0` and `z1` and nine instants before `t_end` (one flux
/// missing), with pressure if asked.
pub fn obs_on(z0: f64, z1: f64, t_end: f64, seed: u64, pressure: bool) -> Observations {
    let zs: Vec<f64> = (0..5)
        .map(|j| z0 + (z1 - z0) * (0.05 + 0.9 * j as f64 / 4.0))
        .collect();
    let ts: Vec<f64> = (0..9)
        .map(|k| t_end * (0.1 + 0.89 * k as f64 / 8.0))
        .collect();
    let mut rng = Rng::new(seed);
    let m = zs.len() * ts.len();
    let area: Vec<f64> = (0..m).map(|_| 0.5 + 0.1 * rng.sym()).collect();
    let flux: Vec<f64> = (0..m)
        .map(|k| if k == 3 { f64::NAN } else { 5.0 * rng.sym() })
        .collect();
    let o = Observations::new(zs, ts, area, flux, vec![1.0], vec![0.1]).unwrap();
    if pressure {
        let pres: Vec<f64> = (0..m).map(|_| PEXT + 1500.0 * (1.0 + rng.sym())).collect();
        o.with_pressure(pres, vec![2e-4]).unwrap()
    } else {
        o
    }
}

/// Observation sets on every vessel of `p` ([`obs_on`] over the whole vessel; pressure on the
/// first).
pub fn net_obs(p: &NetProblem) -> Vec<(usize, Observations)> {
    let t_end = p.dt() * p.n_steps() as f64;
    (0..p.network().len())
        .map(|v| {
            let z = p.network().vessel(v).mesh().z();
            (
                v,
                obs_on(z[0], z[z.len() - 1], t_end, 11 + v as u64, v == 0),
            )
        })
        .collect()
}

/// `truth`'s own model values at the sites and instants of `template`: per set, the areas and
/// the fluxes (the forward sweep of a gradient run, the values the misfit compares with).
pub fn model_values(
    truth: &NetProblem,
    template: &[(usize, Observations)],
) -> Vec<(Vec<f64>, Vec<f64>)> {
    let o: Vec<(usize, &Observations)> = template.iter().map(|(v, o)| (*v, o)).collect();
    let mut run = tg1d_core::adjoint::GradientRun::new_network(truth, &o, None).unwrap();
    run.forward().unwrap();
    run.model_values_all()
        .into_iter()
        .map(|(a, q)| (a.to_vec(), q.to_vec()))
        .collect()
}

/// Noise-free twin data: `template`'s sites and instants with `truth`'s fluxes as data (weight
/// 1, no area).
pub fn flux_data(
    truth: &NetProblem,
    template: &[(usize, Observations)],
) -> Vec<(usize, Observations)> {
    template
        .iter()
        .zip(model_values(truth, template))
        .map(|((v, t), (_, mq))| {
            let m = mq.len();
            let o = Observations::new(
                t.z().to_vec(),
                t.t().to_vec(),
                vec![f64::NAN; m],
                mq,
                vec![1.0],
                vec![1.0],
            );
            (*v, o.unwrap())
        })
        .collect()
}

/// A random tree of `n` vessels (seeded): random meshes, tapers, stiffness, a third of them
/// visco-elastic, random junction pressures and outlet conditions, a flux pulse at the inlet,
/// 200 steps of `dt`; every vessel with `beta1` if given (else a random one).
pub fn random_network_with(
    seed: u64,
    n: usize,
    dt: f64,
    beta1_all: Option<f64>,
) -> std::result::Result<NetProblem, Tg1dError> {
    let mut rng = Rng::new(seed);
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
    for v in 1..n {
        let mut parent = (rng.uniform() * v as f64) as usize;
        while children[parent].len() >= 3 {
            parent = (parent + 1) % v;
        }
        children[parent].push(v);
    }
    let names: Vec<String> = (0..n).map(|v| format!("v{v}")).collect();
    let vessels: Vec<(String, Vessel)> = (0..n)
        .map(|v| {
            let a = 0.2 + 0.8 * rng.uniform();
            let b = 2e5 + 6e5 * rng.uniform();
            let beta1 = if rng.uniform() < 0.5 {
                0.5
            } else {
                0.4 + 0.3 * rng.uniform()
            };
            let beta1 = beta1_all.unwrap_or(beta1);
            let ves = tapered(
                0.3 + rng.uniform(),
                3 + (rng.uniform() * 10.0) as usize,
                (a, a * (0.8 + 0.3 * rng.uniform())),
                (b, b * (0.8 + 0.4 * rng.uniform())),
                beta1,
                PEXT,
            );
            // a third of the vessels visco-elastic (docs/model.md §14)
            let ves = if rng.uniform() < 0.35 {
                let n = ves.mesh().n_nodes();
                ves.with_wall_viscosity(vec![50.0 * rng.uniform(); n])
                    .unwrap()
            } else {
                ves
            };
            (names[v].clone(), ves)
        })
        .collect();
    let t_end = dt * 200.0;
    let pressure = |r: f64| {
        if r < 0.5 {
            JunctionPressure::Total
        } else {
            JunctionPressure::Static
        }
    };
    let junctions: Vec<Junction> = (0..n)
        .filter(|&v| !children[v].is_empty())
        .map(|v| Junction {
            parents: vec![names[v].clone()],
            children: children[v].iter().map(|&c| names[c].clone()).collect(),
            pressure: pressure(rng.uniform()),
        })
        .collect();
    let amp = 50.0 * rng.uniform();
    let inlets = vec![(
        names[0].clone(),
        Condition::Flux(series(t_end, |t| amp * pulse(t, 0.5 * t_end))),
    )];
    let outlets: Vec<(String, Condition)> = (0..n)
        .filter(|&v| children[v].is_empty())
        .map(|v| {
            let r = rng.uniform();
            let c = if r < 0.25 {
                Condition::NonReflecting
            } else if r < 0.5 {
                Condition::Reflection(2.0 * rng.uniform() - 1.0)
            } else if r < 0.75 {
                Condition::Windkessel(
                    Windkessel::new(
                        1e3 * rng.uniform(),
                        1e-5 + 1e-4 * rng.uniform(),
                        1e3 + 3e4 * rng.uniform(),
                        PEXT,
                    )
                    .unwrap(),
                )
            } else {
                Condition::Pressure(series(t_end, |t| PEXT + 500.0 * pulse(t, t_end)))
            };
            (names[v].clone(), c)
        })
        .collect();
    let net = Network::new(vessels, junctions, inlets, outlets)?;
    NetProblem::new(net, dt, 200, None)
}

/// The bits of a network trajectory (every 7th state) stepped with the scratch `nw`, or the
/// error's text.
pub fn trajectory_bits(
    s: &tg1d_core::forward::net::NetSetup,
    nw: &mut tg1d_core::forward::net::NetWorkspace,
) -> std::result::Result<Vec<u64>, String> {
    let tr =
        tg1d_core::forward::net::simulate_net_setup_with(s, nw, 7).map_err(|e| e.to_string())?;
    Ok(tr
        .area
        .iter()
        .chain(&tr.flux)
        .flat_map(|x| x.iter().map(|y| y.to_bits()))
        .collect())
}
