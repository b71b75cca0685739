//! Inputs moved along a direction, for the finite-difference and Taylor tests of the gradient
//! (single vessels and networks), and small helpers of those tests.

use tg1d_core::adjoint::InputVector;
use tg1d_core::model::{Condition, Problem, Series, Vessel, Windkessel};
use tg1d_core::network::{NetProblem, Network};
use tg1d_core::observe::Observations;

/// `p` moved by `eps d` in every input of a single-vessel problem.
pub fn perturbed(p: &Problem, d: &InputVector, eps: f64) -> Problem {
    let mut q = p.clone();
    let v = &mut q.vessel;
    for i in 0..v.a0.len() {
        v.a0[i] += eps * d.a0[i];
        v.beta0[i] += eps * d.beta0[i];
    }
    for (g, dg) in v.wall_viscosity.iter_mut().zip(&d.wall_viscosity) {
        *g += eps * dg;
    }
    v.beta1 += eps * d.beta1;
    v.alpha += eps * d.alpha;
    v.kr += eps * d.kr;
    let bump = |c: &mut Condition, dv: &[f64]| {
        if let Condition::Flux(s) | Condition::Pressure(s) | Condition::Area(s) = c {
            for (x, y) in s.v.iter_mut().zip(dv) {
                *x += eps * y;
            }
        }
    };
    bump(&mut q.inlet, &d.inlet);
    bump(&mut q.outlet, &d.outlet);
    if let Condition::Windkessel(w) = &mut q.outlet {
        w.r1 += eps * d.windkessel[0];
        w.c += eps * d.windkessel[1];
        w.r2 += eps * d.windkessel[2];
    }
    let (mut a, mut f) = p.initial_state();
    for i in 0..a.len() {
        a[i] += eps * d.initial_area[i];
        f[i] += eps * d.initial_flux[i];
    }
    q.initial_area = Some(a);
    q.initial_flux = Some(f);
    q
}

/// `p` moved by `eps d` in every input.
pub fn net_perturbed(p: &NetProblem, d: &[InputVector], eps: f64) -> NetProblem {
    use tg1d_core::forward::Side;
    let net = &p.network;
    let mut spec = net.spec().clone();
    let add =
        |x: &[f64], y: &[f64]| -> Vec<f64> { x.iter().zip(y).map(|(a, b)| a + eps * b).collect() };
    let mut initial = Vec::new();
    for v in 0..net.len() {
        let (ves, dv) = (net.vessel(v), &d[v]);
        spec.vessels[v].1 = Vessel::new(
            ves.mesh.clone(),
            add(&ves.a0, &dv.a0),
            add(&ves.beta0, &dv.beta0),
            ves.beta1 + eps * dv.beta1,
            ves.alpha + eps * dv.alpha,
            ves.kr + eps * dv.kr,
            ves.rho,
            ves.pext,
        )
        .unwrap()
        .with_wall_viscosity(if ves.is_viscous() {
            add(&ves.wall_viscosity, &dv.wall_viscosity)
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
                        Series::new("q", s.t.clone(), add(&s.v, dsamp), s.periodic).unwrap(),
                    ),
                    Condition::Pressure(s) => Condition::Pressure(
                        Series::new("p", s.t.clone(), add(&s.v, dsamp), s.periodic).unwrap(),
                    ),
                    Condition::Area(s) => Condition::Area(
                        Series::new("a", s.t.clone(), add(&s.v, dsamp), s.periodic).unwrap(),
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
        p.dt,
        p.n_steps,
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
