//! Small problems the integration tests share: tapered vessels on non-uniform meshes, data
//! series, pulses, observation sets.

use crate::Rng;
use tg1d_core::model::{Series, Vessel};
use tg1d_core::network::NetProblem;
use tg1d_core::observe::Observations;
use tg1d_core::Mesh;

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
    Vessel::new(
        Mesh::from_nodes(z).unwrap(),
        a,
        b,
        beta1,
        1.05,
        0.8,
        1.0,
        pext,
    )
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
    let t_end = p.dt * p.n_steps as f64;
    (0..p.network.len())
        .map(|v| {
            let z = p.network.vessel(v).mesh.z();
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
                t.z.clone(),
                t.t.clone(),
                vec![f64::NAN; m],
                mq,
                vec![1.0],
                vec![1.0],
            );
            (*v, o.unwrap())
        })
        .collect()
}
