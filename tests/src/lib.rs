//! Shared fixtures of the integration tests, and the harness of the hardening campaigns
//! ([`hardening`], used by `tests/hardening/`).

pub mod builders;
pub mod hardening;
pub mod perturb;

use tg1d_core::model::{Condition, Problem, Series, Vessel};
use tg1d_core::observe::Observations;
use tg1d_core::Mesh;

/// A small deterministic random generator (splitmix64) for test directions.
pub struct Rng(u64);

impl Rng {
    /// Seeded generator.
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [-1, 1).
    pub fn sym(&mut self) -> f64 {
        2.0 * self.uniform() - 1.0
    }
    /// A vector of `n` values in [-1, 1).
    pub fn vec(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.sym()).collect()
    }
}

/// Which conditions the small problem uses.
#[derive(Clone, Copy, Debug)]
pub enum Ends {
    /// inlet flux, outlet pressure (the paper's)
    FluxPressure,
    /// inlet pressure, outlet non-reflecting
    PressureNonReflecting,
    /// inlet area, outlet flux
    AreaFlux,
    /// inlet flux, Windkessel outlet
    FluxWindkessel,
}

/// A small tapered vessel with a stenosis and varying stiffness, non-uniform mesh, and a
/// smooth flux pulse; every term of the scheme is active.
pub fn small_problem(beta1: f64, ends: Ends, n_steps: usize) -> Problem {
    small_problem_n(beta1, ends, n_steps, 24)
}

/// [`small_problem`] on `n_el` elements (the vectorized passes work on blocks of four nodes:
/// other counts exercise their remainders).
pub fn small_problem_n(beta1: f64, ends: Ends, n_steps: usize, n_el: usize) -> Problem {
    small_problem_dt(beta1, ends, n_steps, n_el, 2e-5)
}

/// [`small_problem_n`] with time step `dt` (finer meshes need a smaller one: CFL).
pub fn small_problem_dt(beta1: f64, ends: Ends, n_steps: usize, n_el: usize, dt: f64) -> Problem {
    let z: Vec<f64> = (0..=n_el)
        .map(|i| {
            let x = i as f64 / n_el as f64;
            2.0 * (x + 0.04 * (std::f64::consts::PI * 2.0 * x).sin())
        })
        .collect();
    let mesh = Mesh::from_nodes(z.clone()).unwrap();
    let a0: Vec<f64> = z
        .iter()
        .map(|&z| 0.8 * (1.0 - 0.1 * z / 2.0) * (1.0 - 0.25 * (-((z - 1.1) / 0.2).powi(2)).exp()))
        .collect();
    let b0: Vec<f64> = z
        .iter()
        .zip(&a0)
        .map(|(&z, &a)| 2.0 * a * 2.0e5 * (1.0 + 0.3 * z / 2.0))
        .collect();
    let vessel = Vessel::builder(mesh, a0.clone())
        .beta0(b0.clone())
        .beta1(beta1)
        .alpha(1.05)
        .friction(0.8)
        .external_pressure(50.0)
        .build()
        .unwrap();
    let t_end = dt * n_steps as f64;
    let ts: Vec<f64> = (0..=60).map(|k| k as f64 * t_end / 60.0 * 1.0001).collect();
    let pulse = |t: f64| {
        let s = (std::f64::consts::PI * t / (0.6 * t_end)).sin();
        if t < 0.6 * t_end {
            s * s
        } else {
            0.0
        }
    };
    let q: Vec<f64> = ts.iter().map(|&t| 20.0 * pulse(t)).collect();
    let p: Vec<f64> = ts
        .iter()
        .map(|&t| 50.0 + 3000.0 * pulse(t - 0.2 * t_end))
        .collect();
    let a_in: Vec<f64> = ts
        .iter()
        .map(|&t| a0[0] * (1.0 + 0.03 * pulse(t)))
        .collect();
    let qs = Series::new("q", ts.clone(), q.clone(), false).unwrap();
    let ps = Series::new("p", ts.clone(), p, false).unwrap();
    let as_ = Series::new("a", ts.clone(), a_in, false).unwrap();
    let qo = Series::new("q", ts, q.iter().map(|v| 0.3 * v).collect(), false).unwrap();
    let (inlet, outlet) = match ends {
        Ends::FluxPressure => (Condition::Flux(qs), Condition::Pressure(ps)),
        Ends::PressureNonReflecting => (Condition::Pressure(ps), Condition::NonReflecting),
        Ends::AreaFlux => (Condition::Area(as_), Condition::Flux(qo)),
        Ends::FluxWindkessel => (
            Condition::Flux(qs),
            Condition::Windkessel(tg1d_core::Windkessel::new(1500.0, 3e-5, 2.0e4, 30.0).unwrap()),
        ),
    };
    // a non-rest initial state so the initial-state gradient is exercised
    let n = z.len();
    let a_init: Vec<f64> = (0..n)
        .map(|i| a0[i] * (1.0 + 0.002 * (i as f64).sin()))
        .collect();
    let q_init: Vec<f64> = (0..n).map(|i| 0.05 * (i as f64 * 0.7).cos()).collect();
    Problem::new(vessel, inlet, outlet, dt, n_steps, Some((a_init, q_init))).unwrap()
}

/// Observations at sections between nodes and instants between steps, with some NaN, taken from
/// a perturbed run of the same problem (so residuals are not zero).
pub fn small_observations(problem: &Problem) -> Observations {
    let zs = vec![0.03, 0.5, 1.0, 1.37, 1.9, 2.0];
    let t_end = problem.dt() * problem.n_steps() as f64;
    let ts: Vec<f64> = (0..12)
        // (off the steps by 1e-6, less for very short runs: the last instant stays inside)
        .map(|k| k as f64 * t_end / 11.0 * 0.999 + 1e-6f64.min(9e-4 * t_end))
        .collect();
    let mut rng = Rng::new(7);
    let nz = zs.len();
    let nt = ts.len();
    let area: Vec<f64> = (0..nt * nz)
        .map(|k| {
            if k == 5 {
                f64::NAN
            } else {
                0.75 + 0.05 * rng.sym()
            }
        })
        .collect();
    let flux: Vec<f64> = (0..nt * nz)
        .map(|k| if k == 17 { f64::NAN } else { 3.0 * rng.sym() })
        .collect();
    let wq: Vec<f64> = (0..nt * nz).map(|k| 0.1 + 0.01 * (k % 3) as f64).collect();
    // pressure data too (a nonlinear measurement through the wall law), some missing
    let pres: Vec<f64> = (0..nt * nz)
        .map(|k| {
            if k % 7 == 3 {
                f64::NAN
            } else {
                2000.0 * (1.0 + rng.sym())
            }
        })
        .collect();
    Observations::new(zs, ts, area, flux, vec![1.0], wq)
        .unwrap()
        .with_pressure(pres, vec![3e-4])
        .unwrap()
}
