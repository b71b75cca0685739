//! Shared problem builders of the benchmarks.

use tg1d_core::model::{Condition, Problem, Series, Vessel};
use tg1d_core::observe::Observations;
use tg1d_core::reference::{estimation_problem, truth_data, TruthData, TruthOptions, BETA_TRUE};
use tg1d_core::Mesh;
use tg1d_studies::study::{observations, Sampling};

/// The docs/model.md §7 truth data (computed once).
pub fn truth() -> TruthData {
    truth_data(&TruthOptions::default()).expect("truth runs")
}

/// The docs/model.md §7 estimation problem (N = 128, 990 steps) and its 33 x 100 observations.
pub fn spec7(truth: &TruthData) -> (Problem, Observations) {
    let p = estimation_problem(truth, BETA_TRUE * 1.2).expect("problem");
    let o = observations(
        truth,
        Sampling {
            sections: 33,
            instants: 100,
        },
        None,
    )
    .expect("obs");
    (p, o)
}

/// A uniform tube of `n` elements on [0, 4], flux pulse in, pressure out, `n_steps` steps at
/// CFL about 0.2 (the same physical problem at any resolution).
pub fn tube(n: usize, n_steps: usize) -> Problem {
    let mesh = Mesh::uniform(0.0, 4.0, n).expect("mesh");
    let a0 = vec![std::f64::consts::PI * 0.25; n + 1];
    let v = Vessel::builder(mesh, a0)
        .beta(BETA_TRUE)
        .friction(8.0 * std::f64::consts::PI * 0.03)
        .build()
        .expect("vessel");
    let h = 4.0 / n as f64;
    let dt = 0.2 * h / 400.0;
    let t_end = dt * n_steps as f64;
    let ts: Vec<f64> = (0..=200).map(|k| k as f64 * t_end / 200.0).collect();
    let q: Vec<f64> = ts
        .iter()
        .map(|&t| {
            20.0 * (std::f64::consts::PI * t / (0.3 * t_end)).sin().max(0.0)
                * f64::from(t < 0.3 * t_end)
        })
        .collect();
    let p = vec![0.0; ts.len()];
    let inlet = Condition::Flux(Series::new("q", ts.clone(), q, false).expect("q"));
    let outlet = Condition::Pressure(Series::new("p", ts, p, false).expect("p"));
    Problem::new(v, inlet, outlet, dt, n_steps, None).expect("problem")
}

/// Observations at 5 sections, every 10th step, of a problem (data = zeros: only the cost matters).
pub fn tube_obs(p: &Problem) -> Observations {
    let z = p.vessel().mesh().z();
    let (z0, z1) = (z[0], z[z.len() - 1]);
    let zs: Vec<f64> = (0..5).map(|j| z0 + (z1 - z0) * j as f64 / 4.0).collect();
    let ts: Vec<f64> = (0..=p.n_steps() / 10)
        .map(|k| (10 * k) as f64 * p.dt())
        .collect();
    let n = zs.len() * ts.len();
    Observations::new(zs, ts, vec![0.785; n], vec![0.0; n], vec![1.0], vec![0.1]).expect("obs")
}

// ---------------------------------------------------------------------------------------------
// networks

use tg1d_core::model::Windkessel;
use tg1d_core::network::{Junction, JunctionPressure, NetProblem, Network};

/// Time step of the network benchmarks.
pub const NET_DT: f64 = 2e-5;

pub fn net_vessel(len: f64, n_el: usize, r: f64, b0: f64) -> Vessel {
    let a0 = std::f64::consts::PI * r * r;
    let kr = 22.0 * std::f64::consts::PI * 0.04 / 1.06;
    Vessel::builder(Mesh::uniform(0.0, len, n_el).unwrap(), vec![a0; n_el + 1])
        .beta0(vec![b0; n_el + 1])
        .friction(kr)
        .density(1.06)
        .external_pressure(94666.67)
        .build()
        .unwrap()
}

pub fn net_inflow(n_steps: usize) -> Condition {
    net_inflow_dt(n_steps, NET_DT)
}

/// [`net_inflow`] for steps of `dt`.
pub fn net_inflow_dt(n_steps: usize, dt: f64) -> Condition {
    let t_end = dt * n_steps as f64;
    let ts: Vec<f64> = (0..=400)
        .map(|k| k as f64 * t_end / 400.0 * 1.0001)
        .collect();
    let q = ts
        .iter()
        .map(|&t| 80.0 * (std::f64::consts::PI * t / t_end).sin().powi(2))
        .collect();
    Condition::Flux(Series::new("q", ts, q, false).unwrap())
}

pub fn net_wk() -> Condition {
    Condition::Windkessel(Windkessel::new(681.23, 3.6664e-5, 31013.0, 0.0).unwrap())
}

/// The Boileau aortic bifurcation at 1 mm (86 + 85 + 85 elements, 259 nodes).
pub fn net_bifurcation(n_steps: usize) -> NetProblem {
    let net = Network::new(
        vec![
            ("aorta".into(), net_vessel(8.6, 86, 0.86, 8e5)),
            ("iliac_L".into(), net_vessel(8.5, 85, 0.6, 1.12e6)),
            ("iliac_R".into(), net_vessel(8.5, 85, 0.6, 1.12e6)),
        ],
        vec![Junction::new(
            &["aorta"],
            &["iliac_L", "iliac_R"],
            JunctionPressure::Static,
        )],
        vec![("aorta".into(), net_inflow(n_steps))],
        vec![("iliac_L".into(), net_wk()), ("iliac_R".into(), net_wk())],
    )
    .unwrap();
    NetProblem::new(net, NET_DT, n_steps, None).unwrap()
}

/// A binary tree of 20 vessels (root, then two children per vessel breadth first), each of
/// `n_el` elements, radii shrinking by 0.8 per generation.
pub fn net_tree(n_el: usize, n_steps: usize) -> NetProblem {
    let n = 20;
    let gen = |v: usize| ((v + 1) as f64).log2().floor() as i32;
    let names: Vec<String> = (0..n).map(|v| format!("v{v}")).collect();
    let vessels = (0..n)
        .map(|v| {
            (
                names[v].clone(),
                net_vessel(
                    5.0,
                    n_el,
                    0.8 * 0.8f64.powi(gen(v)),
                    8e5 * 1.1f64.powi(gen(v)),
                ),
            )
        })
        .collect();
    let mut junctions = Vec::new();
    let mut outlets = Vec::new();
    for v in 0..n {
        let kids: Vec<&str> = [2 * v + 1, 2 * v + 2]
            .iter()
            .filter(|&&c| c < n)
            .map(|&c| names[c].as_str())
            .collect();
        if kids.is_empty() {
            outlets.push((names[v].clone(), net_wk()));
        } else {
            junctions.push(Junction::new(
                &[names[v].as_str()],
                &kids,
                JunctionPressure::Static,
            ));
        }
    }
    let net = Network::new(
        vessels,
        junctions,
        vec![(names[0].clone(), net_inflow(n_steps))],
        outlets,
    )
    .unwrap();
    NetProblem::new(net, NET_DT, n_steps, None).unwrap()
}

/// One vessel of `n_el` elements (aorta-like) with the bifurcation's conditions.
pub fn net_single(n_el: usize, n_steps: usize) -> NetProblem {
    let net = Network::single(
        "v",
        net_vessel(0.1 * n_el as f64, n_el, 0.86, 8e5),
        net_inflow(n_steps),
        net_wk(),
    )
    .unwrap();
    NetProblem::new(net, NET_DT, n_steps, None).unwrap()
}

/// [`net_single`] with time step `dt`.
pub fn net_single_dt(n_el: usize, n_steps: usize, dt: f64) -> NetProblem {
    let net = Network::single(
        "v",
        net_vessel(0.1 * n_el as f64, n_el, 0.86, 8e5),
        net_inflow_dt(n_steps, dt),
        net_wk(),
    )
    .unwrap();
    NetProblem::new(net, dt, n_steps, None).unwrap()
}

/// Flux at three sections of vessel 0, every 20th step.
pub fn net_obs(p: &NetProblem) -> Vec<(usize, Observations)> {
    let z = p.network().vessel(0).mesh().z();
    let l = z[z.len() - 1];
    let zs = vec![0.25 * l, 0.5 * l, 0.75 * l];
    let ts: Vec<f64> = (0..=p.n_steps() / 20)
        .map(|k| (20 * k) as f64 * p.dt())
        .collect();
    let m = zs.len() * ts.len();
    vec![(
        0,
        Observations::new(
            zs,
            ts,
            vec![f64::NAN; m],
            vec![10.0; m],
            vec![1.0],
            vec![1.0],
        )
        .unwrap(),
    )]
}

/// Node-steps of a run (nodes of every vessel times steps).
pub fn net_node_steps(p: &NetProblem) -> f64 {
    let n: usize = (0..p.network().len())
        .map(|v| p.network().vessel(v).mesh().n_nodes())
        .sum();
    (n * p.n_steps()) as f64
}

/// `p` with a visco-elastic wall of coefficient `gamma` (g/s) at every node of every vessel
/// (docs/model.md §14).
pub fn with_viscous_walls(p: &NetProblem, gamma: f64) -> NetProblem {
    let mut spec = p.network().spec().clone();
    for (_, v) in spec.vessels.iter_mut() {
        let n = v.mesh().n_nodes();
        *v = v.clone().with_wall_viscosity(vec![gamma; n]).unwrap();
    }
    let net = tg1d_core::network::Network::try_from(spec).unwrap();
    NetProblem::new(net, p.dt(), p.n_steps(), None).unwrap()
}
