//! Random inputs of the campaigns: cases (mesh, vessel, boundary data, observations, time
//! step, memory budget, direction) as proptest strategies and the constructors that build them;
//! wild `f64` values (NaN, inf, subnormals, huge).
#![allow(clippy::all)]

use proptest::prelude::*;

use super::*;
use crate::Rng;
use tg1d_core::adjoint::InputVector;
use tg1d_core::forward::CFL_LIMIT;
use tg1d_core::history::state_bytes;
use tg1d_core::model::{Condition, Problem, Series, Vessel, Windkessel};
use tg1d_core::observe::Observations;
use tg1d_core::{Mesh, Tg1dError};

#[derive(Clone, Debug)]
pub struct MeshSpec {
    pub n_el: usize,
    pub length: f64,
    pub start: f64,
    /// 0 uniform, 1 smooth non-uniform, 2 rough non-uniform (size ratio up to 20)
    pub kind: u8,
    pub seed: u64,
}

#[derive(Clone, Debug)]
pub struct VesselSpec {
    pub a_ref: f64,
    pub c_ref: f64,
    /// 0 constant, 1 smooth (taper + stenosis), 2 rough (independent per node)
    pub a_kind: u8,
    pub b_kind: u8,
    pub with_beta: bool,
    pub beta1: f64,
    pub alpha: f64,
    pub kr: f64,
    pub rho: f64,
    pub pext: f64,
    pub seed: u64,
}

#[derive(Clone, Debug)]
pub struct BcSpec {
    /// 0 flux, 1 pressure, 2 area, 3 non-reflecting, 4 Windkessel (outlet only)
    pub kind: u8,
    /// amplitude 10^amp_exp relative to the physical scale of the datum
    pub amp_exp: f64,
    pub negative: bool,
    /// 0 constant, 1 smooth pulse, 2 rough
    pub shape: u8,
    pub n_samples: usize,
    pub periodic: bool,
    /// the samples cover [t_lo, cover * t_end]
    pub cover: f64,
    /// samples start at 3 dt (after the first step: a coverage error unless periodic)
    pub late: bool,
    pub seed: u64,
    /// Windkessel exponents (r1, c, r2) and p_out offset
    pub wk: (f64, f64, f64, f64),
}

#[derive(Clone, Debug)]
pub struct ObsSpec {
    pub nz: usize,
    pub nt: usize,
    pub z_outside: bool,
    pub t_outside: bool,
    pub nan_p: f64,
    pub absurd: bool,
    /// 0-4 ordinary, 5 one negative weight, 6 huge weights
    pub wkind: u8,
    /// pressure measurements too (`Observations::with_pressure`)
    pub pressure: bool,
    pub seed: u64,
}

#[derive(Clone, Debug)]
pub struct Case {
    pub mesh: MeshSpec,
    pub vessel: VesselSpec,
    pub inlet: BcSpec,
    pub outlet: BcSpec,
    /// dt as a multiple of the rest CFL limit
    pub cfl: f64,
    pub n_steps: usize,
    /// (0 rest, 1 perturbed, 2 absurd; amplitude; seed)
    pub initial: (u8, f64, u64),
    pub obs: ObsSpec,
    /// (0 tiny, 1 near the minimum, 2 random, 3 usize::MAX; fraction)
    pub budget: (u8, f64),
    pub every: f64,
    pub dir_seed: u64,
}

pub fn log_uniform(lo: f64, hi: f64) -> impl Strategy<Value = f64> + Clone {
    (lo.ln()..hi.ln()).prop_map(f64::exp)
}

pub fn mesh_spec(max_el: usize) -> impl Strategy<Value = MeshSpec> {
    (
        2..=max_el,
        log_uniform(0.1, 20.0),
        -10.0..10.0f64,
        0u8..3,
        any::<u64>(),
    )
        .prop_map(|(n_el, length, start, kind, seed)| MeshSpec {
            n_el,
            length,
            start,
            kind,
            seed,
        })
}

pub fn vessel_spec() -> impl Strategy<Value = VesselSpec> {
    (
        (
            log_uniform(0.01, 10.0),
            log_uniform(100.0, 3000.0),
            0u8..3,
            0u8..3,
            prop::bool::weighted(0.3),
        ),
        (
            0.3..1.5f64,
            1.0..1.3f64,
            prop_oneof![2 => Just(0.0), 3 => 0.0..10.0f64, 1 => 10.0..1000.0f64],
        ),
        (0.9..1.1f64, -2e4..2e4f64, any::<u64>()),
    )
        .prop_map(
            |((a_ref, c_ref, a_kind, b_kind, with_beta), (beta1, alpha, kr), (rho, pext, seed))| {
                VesselSpec {
                    a_ref,
                    c_ref,
                    a_kind,
                    b_kind,
                    with_beta,
                    beta1,
                    alpha,
                    kr,
                    rho,
                    pext,
                    seed,
                }
            },
        )
}

pub fn amp_exp() -> impl Strategy<Value = f64> {
    prop_oneof![8 => -4.0..0.0f64, 3 => 0.0..3.0f64, 1 => 3.0..12.0f64, 1 => Just(300.0)]
}

pub fn bc_spec(outlet: bool) -> impl Strategy<Value = BcSpec> {
    let kinds = if outlet { 5u8 } else { 4u8 };
    (
        (0u8..kinds, amp_exp(), any::<bool>(), 0u8..3, 2usize..40),
        (
            prop::bool::weighted(0.1),
            prop_oneof![12 => 1.0..2.0f64, 1 => 0.2..1.0f64],
            prop::bool::weighted(0.04),
            any::<u64>(),
        ),
        (-1.0..1.0f64, -1.0..1.0f64, 0.0..2.0f64, -1.0..1.0f64),
    )
        .prop_map(
            |((kind, amp_exp, negative, shape, n_samples), (periodic, cover, late, seed), wk)| {
                BcSpec {
                    kind,
                    amp_exp,
                    negative,
                    shape,
                    n_samples,
                    periodic,
                    cover,
                    late,
                    seed,
                    wk,
                }
            },
        )
}

pub fn obs_spec() -> impl Strategy<Value = ObsSpec> {
    (
        (
            1usize..=5,
            1usize..=8,
            prop::bool::weighted(0.06),
            prop::bool::weighted(0.06),
        ),
        (
            prop_oneof![4 => Just(0.0), 3 => 0.0..0.5f64, 1 => Just(1.0)],
            prop::bool::weighted(0.02),
        ),
        (
            prop_oneof![20 => 0u8..5, 1 => Just(5u8), 1 => Just(6u8)],
            prop::bool::weighted(0.3),
            any::<u64>(),
        ),
    )
        .prop_map(
            |((nz, nt, z_outside, t_outside), (nan_p, absurd), (wkind, pressure, seed))| ObsSpec {
                nz,
                nt,
                z_outside,
                t_outside,
                nan_p,
                absurd,
                wkind,
                pressure,
                seed,
            },
        )
}

pub fn case_strategy(max_el: usize, max_steps: usize) -> impl Strategy<Value = Case> {
    (
        (
            mesh_spec(max_el),
            vessel_spec(),
            bc_spec(false),
            bc_spec(true),
        ),
        (
            prop_oneof![6 => log_uniform(0.02, 1.0), 2 => log_uniform(1.0, 5.0)],
            1..=max_steps,
        ),
        (
            (
                prop_oneof![12 => Just(0u8), 7 => Just(1u8), 1 => Just(2u8)],
                0.0..0.2f64,
                any::<u64>(),
            ),
            obs_spec(),
        ),
        ((0u8..4, 0.0..1.0f64), 0.0..1.0f64, any::<u64>()),
    )
        .prop_map(
            |(
                (mesh, vessel, inlet, outlet),
                (cfl, n_steps),
                (initial, obs),
                (budget, every, dir_seed),
            )| Case {
                mesh,
                vessel,
                inlet,
                outlet,
                cfl,
                n_steps,
                initial,
                obs,
                budget,
                every,
                dir_seed,
            },
        )
}

pub fn build_mesh(s: &MeshSpec) -> Result<Mesh, Tg1dError> {
    let n = s.n_el;
    let mut rng = Rng::new(s.seed);
    let x: Vec<f64> = match s.kind {
        0 => return Mesh::uniform(s.start, s.length, n),
        1 => {
            let a = 0.9 * rng.uniform();
            (0..=n)
                .map(|i| {
                    let x = i as f64 / n as f64;
                    x + a * (2.0 * std::f64::consts::PI * x).sin() / (2.0 * std::f64::consts::PI)
                })
                .collect()
        }
        _ => {
            let sizes: Vec<f64> = (0..n).map(|_| (20f64.ln() * rng.uniform()).exp()).collect();
            let total: f64 = sizes.iter().sum();
            let mut acc = 0.0;
            let mut x = vec![0.0];
            for h in &sizes {
                acc += h;
                x.push(acc / total);
            }
            x
        }
    };
    Mesh::from_nodes(x.iter().map(|x| s.start + s.length * x).collect())
}

pub fn field(kind: u8, n: usize, rng: &mut Rng, z: &[f64]) -> Vec<f64> {
    let (z0, l) = (z[0], z[n - 1] - z[0]);
    match kind {
        0 => vec![1.0; n],
        1 => {
            let (taper, sten, x0, w) = (
                0.5 * rng.uniform(),
                0.7 * rng.uniform(),
                rng.uniform(),
                0.05 + 0.25 * rng.uniform(),
            );
            z.iter()
                .map(|z| {
                    let x = (z - z0) / l;
                    (1.0 - taper * x) * (1.0 - sten * (-((x - x0) / w).powi(2)).exp())
                })
                .collect()
        }
        _ => (0..n).map(|_| 0.5 + rng.uniform()).collect(),
    }
}

pub fn build_vessel(s: &VesselSpec, mesh: Mesh) -> Result<Vessel, Tg1dError> {
    let n = mesh.n_nodes();
    let z = mesh.z().to_vec();
    let mut rng = Rng::new(s.seed);
    let a0: Vec<f64> = field(s.a_kind, n, &mut rng, &z)
        .iter()
        .map(|f| s.a_ref * f)
        .collect();
    if s.with_beta {
        // c^2 = A0 beta at rest
        Vessel::builder(mesh, a0)
            .beta(s.c_ref * s.c_ref / s.a_ref)
            .alpha(s.alpha)
            .friction(s.kr)
            .density(s.rho)
            .external_pressure(s.pext)
            .build()
    } else {
        let b_ref = s.rho * s.c_ref * s.c_ref / s.beta1;
        let b0: Vec<f64> = field(s.b_kind, n, &mut rng, &z)
            .iter()
            .map(|f| b_ref * f)
            .collect();
        Vessel::builder(mesh, a0)
            .beta0(b0)
            .beta1(s.beta1)
            .alpha(s.alpha)
            .friction(s.kr)
            .density(s.rho)
            .external_pressure(s.pext)
            .build()
    }
}

/// The rest wave speed at every node.
pub fn rest_speeds(v: &Vessel) -> Vec<f64> {
    v.beta0()
        .iter()
        .map(|b| (b * v.beta1() / v.rho()).sqrt())
        .collect()
}

pub fn build_condition(
    s: &BcSpec,
    v: &Vessel,
    node: usize,
    dt: f64,
    n_steps: usize,
) -> Result<Condition, Tg1dError> {
    let t_end = dt * n_steps as f64;
    let c = rest_speeds(v)[node];
    let a0 = v.a0()[node];
    let b0 = v.beta0()[node];
    let amp = 10f64.powf(s.amp_exp) * if s.negative { -1.0 } else { 1.0 };
    if s.kind == 3 {
        return Ok(Condition::NonReflecting);
    }
    if s.kind == 4 {
        let z = v.rho() * c / a0; // characteristic impedance
        let w = Windkessel::new(
            z * 10f64.powf(s.wk.0),
            1e-5 * 10f64.powf(2.0 * s.wk.1),
            z * 10f64.powf(s.wk.2),
            v.pext() + 1e4 * s.wk.3,
        )?;
        return Ok(Condition::Windkessel(w));
    }
    let t_lo = if s.late { 3.0 * dt } else { 0.0 };
    let mut t_hi = t_end * s.cover;
    if !(t_hi > t_lo) {
        t_hi = t_lo + dt;
    }
    let m = s.n_samples;
    let ts: Vec<f64> = (0..m)
        .map(|k| t_lo + (t_hi - t_lo) * k as f64 / (m - 1) as f64)
        .collect();
    let mut rng = Rng::new(s.seed);
    let shape: Vec<f64> = ts
        .iter()
        .map(|&t| match s.shape {
            0 => 1.0,
            1 => {
                let tau = 0.6 * t_end;
                if t < tau {
                    (std::f64::consts::PI * t / tau).sin().powi(2)
                } else {
                    0.0
                }
            }
            _ => rng.sym(),
        })
        .collect();
    let (name, vals): (&str, Vec<f64>) = match s.kind {
        0 => ("flux", shape.iter().map(|f| a0 * c * amp * f).collect()),
        1 => (
            "pressure",
            shape.iter().map(|f| v.pext() + b0 * amp * f).collect(),
        ),
        _ => ("area", shape.iter().map(|f| a0 * (1.0 + amp * f)).collect()),
    };
    let series = Series::new(name, ts, vals, s.periodic)?;
    Ok(match s.kind {
        0 => Condition::Flux(series),
        1 => Condition::Pressure(series),
        _ => Condition::Area(series),
    })
}

pub fn build_observations(s: &ObsSpec, p: &Problem) -> Result<Observations, Tg1dError> {
    let v = &p.vessel();
    let z = v.mesh().z();
    let (z0, z1) = (z[0], z[z.len() - 1]);
    let t_end = p.dt() * p.n_steps() as f64;
    let mut rng = Rng::new(s.seed);
    let mut zs: Vec<f64> = (0..s.nz).map(|_| z0 + (z1 - z0) * rng.uniform()).collect();
    if s.nz > 1 {
        zs[1] = z0; // an end node
    }
    if s.z_outside {
        zs[0] = z1 + 0.1 * (z1 - z0);
    }
    let mut ts: Vec<f64> = (0..s.nt).map(|_| t_end * rng.uniform()).collect();
    if s.nt > 1 {
        ts[1] = t_end; // the last step
    }
    if s.t_outside {
        ts[0] = 1.5 * t_end + p.dt();
    }
    let a_ref = v.a0().iter().sum::<f64>() / v.a0().len() as f64;
    let c_ref = rest_speeds(v).iter().fold(0.0f64, |m, c| m.max(*c));
    let nd = s.nz * s.nt;
    let data = |scale: f64, rng: &mut Rng| -> Vec<f64> {
        (0..nd)
            .map(|_| {
                if rng.uniform() < s.nan_p {
                    f64::NAN
                } else if s.absurd && rng.uniform() < 0.3 {
                    1e200 * rng.sym()
                } else {
                    scale * (1.0 + 0.05 * rng.sym())
                }
            })
            .collect()
    };
    let area = data(a_ref, &mut rng);
    let flux = data(1e-2 * a_ref * c_ref, &mut rng);
    let weights = |rng: &mut Rng| -> Vec<f64> {
        match s.wkind {
            0 | 1 => vec![1.0],
            2 => vec![if rng.uniform() < 0.2 {
                0.0
            } else {
                10f64.powf(2.0 * rng.sym())
            }],
            5 => {
                let mut w = vec![1.0; nd];
                w[nd / 2] = -1.0;
                w
            }
            6 => vec![1e160],
            _ => (0..nd)
                .map(|_| {
                    if rng.uniform() < 0.3 {
                        0.0
                    } else {
                        10f64.powf(2.0 * rng.sym())
                    }
                })
                .collect(),
        }
    };
    let wa = weights(&mut rng);
    let wq = weights(&mut rng);
    let o = Observations::new(zs, ts, area, flux, wa, wq)?;
    if s.pressure {
        // pressure data about Pext + (a fraction of) beta0, weighted like 1/beta0
        let b_ref = v.beta0().iter().sum::<f64>() / v.beta0().len() as f64;
        let pd: Vec<f64> = (0..nd)
            .map(|_| {
                if rng.uniform() < s.nan_p {
                    f64::NAN
                } else {
                    v.pext() + 0.01 * b_ref * rng.sym()
                }
            })
            .collect();
        let wp = if s.wkind == 6 {
            vec![1e160]
        } else {
            vec![10.0 / b_ref]
        };
        return o.with_pressure(pd, wp);
    }
    Ok(o)
}

pub fn random_direction(p: &Problem, seed: u64) -> InputVector {
    let mut rng = Rng::new(seed);
    let mut d = InputVector::zeros_for(p);
    let v = &p.vessel();
    let n = v.mesh().n_nodes();
    d.a0 = (0..n).map(|i| 1e-2 * v.a0()[i] * rng.sym()).collect();
    d.beta0 = (0..n).map(|i| 1e-2 * v.beta0()[i] * rng.sym()).collect();
    d.beta1 = 1e-2 * rng.sym();
    d.alpha = 1e-2 * rng.sym();
    d.kr = 1e-2 * rng.sym();
    let scale = |c: &Condition| {
        c.series().map_or(1.0, |s| {
            s.v().iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300)
        })
    };
    let (si, so) = (scale(&p.inlet()), scale(&p.outlet()));
    d.inlet = (0..d.inlet.len()).map(|_| 1e-2 * si * rng.sym()).collect();
    d.outlet = (0..d.outlet.len()).map(|_| 1e-2 * so * rng.sym()).collect();
    let (a, _) = p.initial_state();
    let c = rest_speeds(v);
    d.initial_area = (0..n).map(|i| 1e-3 * a[i] * rng.sym()).collect();
    d.initial_flux = (0..n).map(|i| 1e-3 * a[i] * c[i] * rng.sym()).collect();
    if let Condition::Windkessel(w) = &p.outlet() {
        d.windkessel = vec![
            1e-2 * w.r1 * rng.sym(),
            1e-2 * w.c * rng.sym(),
            1e-2 * w.r2 * rng.sym(),
        ];
    }
    d
}

pub struct Built {
    pub problem: Problem,
    pub obs: Result<Observations, Tg1dError>,
    pub dir: InputVector,
    pub budget: usize,
    pub every: usize,
}

/// Build the problem of a case; `Err((stage, error))` when a constructor refuses it.
pub fn build_case(c: &Case) -> Result<Built, (&'static str, Tg1dError)> {
    let mesh = build_mesh(&c.mesh).map_err(|e| ("mesh", e))?;
    let vessel = build_vessel(&c.vessel, mesh).map_err(|e| ("vessel", e))?;
    let n = vessel.mesh().n_nodes();
    let hmin = vessel
        .mesh()
        .h()
        .iter()
        .fold(f64::INFINITY, |m, h| m.min(*h));
    let cmax = rest_speeds(&vessel).iter().fold(0.0f64, |m, c| m.max(*c));
    let dt = c.cfl * CFL_LIMIT * hmin / cmax;
    let inlet = build_condition(&c.inlet, &vessel, 0, dt, c.n_steps).map_err(|e| ("inlet", e))?;
    let outlet =
        build_condition(&c.outlet, &vessel, n - 1, dt, c.n_steps).map_err(|e| ("outlet", e))?;
    let (kind, amp, seed) = c.initial;
    let initial = match kind {
        0 => None,
        _ => {
            let mut rng = Rng::new(seed);
            let cs = rest_speeds(&vessel);
            let mut a: Vec<f64> = vessel
                .a0()
                .iter()
                .map(|a| a * (1.0 + amp * rng.sym()))
                .collect();
            let mut q: Vec<f64> = (0..n)
                .map(|i| vessel.a0()[i] * cs[i] * amp * rng.sym())
                .collect();
            if kind == 2 {
                let i = (seed % n as u64) as usize;
                q[i] = 1e6 * vessel.a0()[i] * cs[i];
                a[(i + 1) % n] = 1e-12 * vessel.a0()[(i + 1) % n];
            }
            Some((a, q))
        }
    };
    let problem =
        Problem::new(vessel, inlet, outlet, dt, c.n_steps, initial).map_err(|e| ("problem", e))?;
    let obs = build_observations(&c.obs, &problem);
    let dir = random_direction(&problem, c.dir_seed);
    let lo = min_budget(n, c.n_steps);
    let full = lo + (c.n_steps + 4) * state_bytes(n);
    let (bk, f) = c.budget;
    let budget = match bk {
        0 => (f * lo as f64) as usize,
        1 => lo + (f * 2.0 * state_bytes(n) as f64) as usize,
        2 => lo + (f * 1.5 * (full - lo) as f64) as usize,
        _ => usize::MAX,
    };
    let every = 1 + (c.every * c.n_steps as f64) as usize;
    Ok(Built {
        problem,
        obs,
        dir,
        budget,
        every,
    })
}

pub type Caught<T> = Result<Result<T, Tg1dError>, String>;

/// A case that mostly runs: moderate data, dt under the limit, ordinary observations.
pub fn tame(mut c: Case) -> Case {
    c.cfl = c.cfl.min(0.5);
    for b in [&mut c.inlet, &mut c.outlet] {
        b.amp_exp = b.amp_exp.min(-1.0);
        b.cover = b.cover.max(1.0);
        b.late = false;
    }
    c.initial.0 = c.initial.0.min(1);
    c.initial.1 *= 0.1;
    c.obs.z_outside = false;
    c.obs.t_outside = false;
    c.obs.absurd = false;
    c.obs.wkind = c.obs.wkind.min(4);
    c.obs.nan_p = c.obs.nan_p.min(0.5);
    c
}

pub fn special_f64() -> impl Strategy<Value = f64> + Clone {
    prop::sample::select(vec![
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        0.0,
        -0.0,
        f64::MIN_POSITIVE,
        5e-324,
        -5e-324,
        1e-310,
        f64::MAX,
        f64::MIN,
        1e308,
        -1e308,
        1e300,
        -1e300,
        1e155,
        1e-300,
        f64::EPSILON,
        1.0,
        -1.0,
    ])
}

pub fn wild_f64() -> impl Strategy<Value = f64> + Clone {
    prop_oneof![5 => -10.0..10.0f64, 2 => proptest::num::f64::ANY, 3 => special_f64()]
}

pub fn scalar(lo: f64, hi: f64) -> impl Strategy<Value = f64> + Clone {
    prop_oneof![8 => log_uniform(lo, hi), 2 => wild_f64()]
}
