//! Inputs moved along a direction, for the finite-difference and Taylor tests of the gradient
//! (single vessels and networks), and small helpers of those tests.

use crate::Rng;
use tg1d_core::adjoint::InputVector;
use tg1d_core::forward::Side;
use tg1d_core::model::{Condition, Problem, Series, Vessel, Windkessel};
use tg1d_core::network::{NetProblem, Network};
use tg1d_core::observe::Observations;

/// `v` moved by `eps d` in its fields and scalars (a vessel built from `beta` comes back built
/// from its moved `beta0`: the direction moves `beta0` node by node).
pub fn moved_vessel(v: &Vessel, d: &InputVector, eps: f64) -> Vessel {
    let mv = |x: &[f64], dx: &[f64]| -> Vec<f64> {
        x.iter().zip(dx).map(|(a, b)| a + eps * b).collect()
    };
    Vessel::builder(v.mesh().clone(), mv(v.a0(), &d.a0))
        .beta0(mv(v.beta0(), &d.beta0))
        .beta1(v.beta1() + eps * d.beta1)
        .alpha(v.alpha() + eps * d.alpha)
        .friction(v.kr() + eps * d.kr)
        .density(v.rho())
        .external_pressure(v.pext())
        .build()
        .unwrap()
        .with_wall_viscosity(mv(v.wall_viscosity(), &d.wall_viscosity))
        .unwrap()
}

/// `p` moved by `eps d` in every input of a single-vessel problem.
pub fn perturbed(p: &Problem, d: &InputVector, eps: f64) -> Problem {
    let vessel = moved_vessel(p.vessel(), d, eps);
    let (mut inlet, mut outlet) = (p.inlet().clone(), p.outlet().clone());
    let bump = |c: &mut Condition, dv: &[f64]| {
        if let Condition::Flux(s) | Condition::Pressure(s) | Condition::Area(s) = c {
            let v = s.v().iter().zip(dv).map(|(x, y)| x + eps * y).collect();
            *s = s.with_values("perturbed boundary data", v).unwrap();
        }
    };
    bump(&mut inlet, &d.inlet);
    bump(&mut outlet, &d.outlet);
    if let Condition::Windkessel(w) = &mut outlet {
        w.r1 += eps * d.windkessel[0];
        w.c += eps * d.windkessel[1];
        w.r2 += eps * d.windkessel[2];
    }
    let (mut a, mut f) = p.initial_state();
    for i in 0..a.len() {
        a[i] += eps * d.initial_area[i];
        f[i] += eps * d.initial_flux[i];
    }
    Problem::new(vessel, inlet, outlet, p.dt(), p.n_steps(), Some((a, f))).unwrap()
}

/// `p` moved by `eps d` in every input.
pub fn net_perturbed(p: &NetProblem, d: &[InputVector], eps: f64) -> NetProblem {
    use tg1d_core::forward::Side;
    let net = &p.network();
    let mut spec = net.spec().clone();
    let add =
        |x: &[f64], y: &[f64]| -> Vec<f64> { x.iter().zip(y).map(|(a, b)| a + eps * b).collect() };
    let mut initial = Vec::new();
    for v in 0..net.len() {
        let (ves, dv) = (net.vessel(v), &d[v]);
        spec.vessels[v].1 = Vessel::builder(ves.mesh().clone(), add(ves.a0(), &dv.a0))
            .beta0(add(ves.beta0(), &dv.beta0))
            .beta1(ves.beta1() + eps * dv.beta1)
            .alpha(ves.alpha() + eps * dv.alpha)
            .friction(ves.kr() + eps * dv.kr)
            .density(ves.rho())
            .external_pressure(ves.pext())
            .build()
            .unwrap()
            .with_wall_viscosity(if ves.is_viscous() {
                add(ves.wall_viscosity(), &dv.wall_viscosity)
            } else {
                Vec::new()
            })
            .unwrap();
        let (a, q) = p.initial_state(v);
        initial.push((add(&a, &dv.initial_area), add(&q, &dv.initial_flux)));
        let name = net.name(v).to_string();
        for (side, list, dsamp) in [
            (Side::Inlet, &mut spec.inlets, &dv.inlet),
            (Side::Outlet, &mut spec.outlets, &dv.outlet),
        ] {
            if let Some((_, c)) = list.iter_mut().find(|(n, _)| *n == name) {
                let rt_ix = if side == Side::Inlet { 0 } else { 1 };
                *c = match c.clone() {
                    Condition::Flux(s) => Condition::Flux(
                        Series::new("q", s.t().to_vec(), add(s.v(), dsamp), s.periodic()).unwrap(),
                    ),
                    Condition::Pressure(s) => Condition::Pressure(
                        Series::new("p", s.t().to_vec(), add(s.v(), dsamp), s.periodic()).unwrap(),
                    ),
                    Condition::Area(s) => Condition::Area(
                        Series::new("a", s.t().to_vec(), add(s.v(), dsamp), s.periodic()).unwrap(),
                    ),
                    Condition::Windkessel(w) => Condition::Windkessel(
                        Windkessel::new(
                            w.r1 + eps * dv.windkessel[0],
                            w.c + eps * dv.windkessel[1],
                            w.r2 + eps * dv.windkessel[2],
                            w.p_out,
                        )
                        .unwrap(),
                    ),
                    Condition::Reflection(rt) => Condition::Reflection(rt + eps * dv.rt[rt_ix]),
                    c => c,
                };
            }
        }
    }
    NetProblem::new(
        Network::try_from(spec).unwrap(),
        p.dt(),
        p.n_steps(),
        Some(initial),
    )
    .unwrap()
}

/// Observation sets by reference, as the core takes them.
pub fn refs(o: &[(usize, Observations)]) -> Vec<(usize, &Observations)> {
    o.iter().map(|(v, o)| (*v, o)).collect()
}

/// `sum over vessels of g_v . d_v`.
pub fn net_dot(g: &[InputVector], d: &[InputVector]) -> f64 {
    g.iter().zip(d).map(|(g, d)| g.dot(d)).sum()
}

/// A random direction over every input of every vessel of `p` (the visco-elastic coefficient
/// of a vessel that has one included), with entries scaled to their values.
pub fn net_direction(p: &NetProblem, seed: u64) -> Vec<InputVector> {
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
        let scale = |c: Option<&Condition>| {
            c.and_then(|c| c.series())
                .map_or(1.0, |s| s.v().iter().fold(1.0f64, |m, x| m.max(x.abs())))
        };
        let (cs, ce) = (
            p.network().condition(v, Side::Inlet),
            p.network().condition(v, Side::Outlet),
        );
        let (ss, se) = (scale(cs), scale(ce));
        dv.inlet = (0..dv.inlet.len()).map(|_| 1e-3 * ss * rng.sym()).collect();
        dv.outlet = (0..dv.outlet.len())
            .map(|_| 1e-3 * se * rng.sym())
            .collect();
        if let Some(Condition::Windkessel(w)) = ce {
            dv.windkessel = vec![
                1e-3 * w.r1 * rng.sym(),
                1e-3 * w.c * rng.sym(),
                1e-3 * w.r2 * rng.sym(),
            ];
        }
        dv.rt = [1e-3 * rng.sym(), 1e-3 * rng.sym()];
        dv.wall_viscosity = ves
            .wall_viscosity()
            .iter()
            .map(|g| 3e-2 * g * rng.sym())
            .collect();
        dv.initial_area = (0..n).map(|i| 1e-4 * ves.a0()[i] * rng.sym()).collect();
        dv.initial_flux = (0..n).map(|_| 1e-3 * rng.sym()).collect();
    }
    d
}

/// The Taylor remainders `|J(x + eps d) - J(x) - eps dJ.d|` for `eps = 1, 1/2, ..., 1/16` (`jp(eps)`
/// the perturbed misfit, `j` and `dj` the value and the directional derivative at `x`) and the
/// rates `log2` of successive ratios (2 for an exact gradient).
pub fn taylor_rates(j: f64, dj: f64, jp: impl Fn(f64) -> f64) -> (Vec<f64>, Vec<f64>) {
    let rem: Vec<f64> = (0..5)
        .map(|k| {
            let eps = 1.0 / (1 << k) as f64;
            (jp(eps) - j - eps * dj).abs()
        })
        .collect();
    let rates = rem.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    (rem, rates)
}
