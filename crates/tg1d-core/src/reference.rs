//! The reference problem of docs/model.md §7: a pressure pulse in a straight compliant tube
//! (the 1-D stand-in for the paper's 3-D data), and the estimation problem built from it.

use crate::error::Result;
use crate::forward::{simulate, Trajectory};
use crate::mesh::Mesh;
use crate::model::{Condition, Problem, Series, Vessel};

/// beta of the truth (the paper's beta_3d of test case 1).
pub const BETA_TRUE: f64 = 1.87e5;
/// The paper's first starting value.
pub const BETA_START: f64 = 2.5e5;
/// The a-priori value (the paper's second start).
pub const BETA_PRIOR: f64 = 4.96e5;
/// Bounds for beta.
pub const BETA_BOUNDS: (f64, f64) = (1e4, 2e6);
/// Time step.
pub const DT: f64 = 1e-5;
/// Steps of the run (t_end = 0.0099).
pub const N_STEPS: usize = 990;
/// Rest area `pi 0.5^2`.
pub const A0: f64 = std::f64::consts::PI * 0.25;
/// Friction `8 pi nu`, nu = 0.03.
pub const KR: f64 = 8.0 * std::f64::consts::PI * 0.03;
/// Amplitude of the inlet pressure pulse (10 mmHg in dyn/cm^2).
pub const P_AMPLITUDE: f64 = 1.3332e4;
/// Duration of the pulse.
pub const P_DURATION: f64 = 0.003;

/// Options of the truth run.
#[derive(Clone, Debug)]
pub struct TruthOptions {
    /// wall-law power (0.5; 0.55 for the model-error study)
    pub beta1: f64,
    /// mesh refinement factor (1: N = 160; 2: N = 320 with dt halved)
    pub refine: usize,
}

impl Default for TruthOptions {
    fn default() -> Self {
        TruthOptions {
            beta1: 0.5,
            refine: 1,
        }
    }
}

/// The inlet pressure pulse at time t.
pub fn inlet_pressure(t: f64) -> f64 {
    if t < P_DURATION {
        P_AMPLITUDE * (std::f64::consts::PI * t / P_DURATION).sin()
    } else {
        0.0
    }
}

/// The truth problem: `[0, 5]`, N = 160, dt = 1e-5, pressure pulse in, non-reflecting out.
/// With `beta1 != 0.5`, `beta0 = 2 rho A0 beta` is kept (the same wall coefficient).
pub fn truth_problem(opts: &TruthOptions) -> Result<Problem> {
    let r = opts.refine.max(1);
    let mesh = Mesh::uniform(0.0, 5.0, 160 * r)?;
    let n = mesh.n_nodes();
    let a0 = vec![A0; n];
    let b0 = Vessel::beta0_from_beta(&a0, 1.0, BETA_TRUE);
    let mut vessel = Vessel::builder(mesh, a0)
        .beta0(b0)
        .beta1(opts.beta1)
        .friction(KR)
        .build()?;
    if opts.beta1 == 0.5 {
        vessel.beta = Some(BETA_TRUE);
    }
    let dt = DT / r as f64;
    let n_steps = N_STEPS * r;
    // pressure samples at every step (exact at t^{n+1}, so linear interpolation is exact there)
    let t: Vec<f64> = (0..=n_steps).map(|k| k as f64 * dt).collect();
    let p: Vec<f64> = t.iter().map(|&t| inlet_pressure(t)).collect();
    let inlet = Condition::Pressure(Series::new("inlet pressure", t, p, false)?);
    Problem::new(vessel, inlet, Condition::NonReflecting, dt, n_steps, None)
}

/// The truth trajectory and what the estimation needs of it, on the time grid of the
/// estimation (every 1e-5 s, 991 instants).
#[derive(Clone, Debug)]
pub struct TruthData {
    /// times 0, dt, ..., 0.0099
    pub t: Vec<f64>,
    /// flux at z = 0.5 at every step
    pub q_in: Vec<f64>,
    /// pressure at z = 4.5 at every step
    pub p_out: Vec<f64>,
    /// the 33 measurement sections 0.5 + j/8
    pub z_sections: Vec<f64>,
    /// the 100 measurement instants 0, 1e-4, ..., 0.0099
    pub t_instants: Vec<f64>,
    /// area at (instant, section), row-major 100 x 33
    pub area: Vec<f64>,
    /// flux at (instant, section)
    pub flux: Vec<f64>,
}

/// Run the truth and sample it (docs/model.md §7).
pub fn truth_data(opts: &TruthOptions) -> Result<TruthData> {
    let prob = truth_problem(opts)?;
    let r = opts.refine.max(1);
    let tr: Trajectory = simulate(&prob, r)?;
    let n = tr.n_nodes;
    let z = prob.vessel.mesh.z();
    let node_at = |zz: f64| -> usize {
        z.iter()
            .enumerate()
            .min_by(|a, b| (a.1 - zz).abs().total_cmp(&(b.1 - zz).abs()))
            .map(|(i, _)| i)
            .unwrap_or(0)
    };
    let (i_in, i_out) = (node_at(0.5), node_at(4.5));
    let vessel = &prob.vessel;
    let t: Vec<f64> = tr.t.clone();
    let q_in: Vec<f64> = (0..t.len()).map(|k| tr.flux[k * n + i_in]).collect();
    let p_out: Vec<f64> = (0..t.len())
        .map(|k| {
            vessel.pext
                + crate::wall_law::psi(
                    tr.area[k * n + i_out],
                    vessel.a0[i_out],
                    vessel.beta0[i_out],
                    vessel.beta1,
                )
        })
        .collect();
    let z_sections: Vec<f64> = (0..33).map(|j| 0.5 + j as f64 / 8.0).collect();
    let t_instants: Vec<f64> = (0..100).map(|k| k as f64 * 1e-4).collect();
    let mut area = Vec::with_capacity(100 * 33);
    let mut flux = Vec::with_capacity(100 * 33);
    for k in 0..100 {
        let row = k * 10; // 1e-4 / 1e-5
        for &zs in &z_sections {
            let i = node_at(zs);
            area.push(tr.area[row * n + i]);
            flux.push(tr.flux[row * n + i]);
        }
    }
    Ok(TruthData {
        t,
        q_in,
        p_out,
        z_sections,
        t_instants,
        area,
        flux,
    })
}

/// The estimation problem of docs/model.md §7 for a given beta: `[0.5, 4.5]`, N = 128, inlet flux and
/// outlet pressure from the truth.
pub fn estimation_problem(truth: &TruthData, beta: f64) -> Result<Problem> {
    let mesh = Mesh::uniform(0.5, 4.0, 128)?;
    let n = mesh.n_nodes();
    let a0 = vec![A0; n];
    let vessel = Vessel::builder(mesh, a0).beta(beta).friction(KR).build()?;
    let inlet = Condition::Flux(Series::new(
        "inlet flux",
        truth.t.clone(),
        truth.q_in.clone(),
        false,
    )?);
    let outlet = Condition::Pressure(Series::new(
        "outlet pressure",
        truth.t.clone(),
        truth.p_out.clone(),
        false,
    )?);
    Problem::new(vessel, inlet, outlet, DT, N_STEPS, None)
}
