#![allow(
    clippy::needless_range_loop,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::type_complexity,
    clippy::nonminimal_bool
)] // test code mirrors the formulas
//! Whole-run checks of the forward model (docs/model.md §1–4 and §7). Every test prints what it
//! measured (`cargo test -p tg1d-tests --test forward -- --nocapture`):
//!
//! 1. well balancing: a tapered, stenosed, variably stiff vessel stays at rest to round-off
//!    (and the same instrument does see a perturbation of 1e-9);
//! 2. mass: the exact discrete balance of the interior equations, and the convergence of the
//!    balance written with the boundary-node fluxes;
//! 3. self-convergence: the interior order (no boundary influence) and the global order
//!    (first-order compatibility conditions);
//! 4. the non-reflecting outlet against a longer tube (and a reflecting outlet as a control);
//! 5. the docs/model.md §7 truth: wave speed, and no signal at z = 4.5 by t = 0.0099;
//! 6. the CFL limit 1/sqrt(3), measured on the amplification of the 2h mode;
//! 7. every error path of the forward model, with its message.

use std::f64::consts::PI;

use tg1d_core::forward::{simulate, step, Setup, Trajectory, Workspace, CFL_LIMIT};
use tg1d_core::model::{Condition, Problem, Series, Vessel};
use tg1d_core::reference::{self, TruthOptions};
use tg1d_core::wall_law::{characteristics, kernel, NodeInput, Scalars};
use tg1d_core::{Mesh, Tg1dError};
use tg1d_tests::Rng;

const RHO: f64 = 1.0;
/// the paper's beta (docs/model.md §7), `beta0 = 2 rho A0 beta`
const BETA: f64 = 1.87e5;
/// rest area of the reference tube, `pi 0.5^2`
const A_REF: f64 = PI * 0.25;
/// friction `8 pi nu`, nu = 0.03
const KR: f64 = 8.0 * PI * 0.03;

// ---------------------------------------------------------------------------------------------
// fixtures

/// Nodes on `[0, length]`: uniform, or the smooth map `z = L (x + 0.04 sin(2 pi x))`
/// (element sizes vary by a factor 1.67; refining `n_el` by 2 keeps every coarse node).
fn nodes(length: f64, n_el: usize, nonuniform: bool) -> Vec<f64> {
    (0..=n_el)
        .map(|i| {
            let x = i as f64 / n_el as f64;
            if nonuniform && i > 0 && i < n_el {
                length * (x + 0.04 * (2.0 * PI * x).sin())
            } else {
                length * x
            }
        })
        .collect()
}

/// Gaussian profile of the stenosis, centred at z = 1.6, width 0.3.
fn stenosis(z: f64) -> f64 {
    (-((z - 1.6) / 0.3).powi(2)).exp()
}

/// A vessel of length 4: radius tapered from 0.5 to 0.45, a 30 % area stenosis at z = 1.6,
/// beta0 rising by 50 % along the vessel and by 40 % more in the stenosis.
fn stenosed_vessel(
    n_el: usize,
    nonuniform: bool,
    beta1: f64,
    alpha: f64,
    kr: f64,
    pext: f64,
) -> Vessel {
    let l = 4.0;
    let z = nodes(l, n_el, nonuniform);
    let a0: Vec<f64> = z
        .iter()
        .map(|&z| A_REF * (1.0 - 0.1 * z / l).powi(2) * (1.0 - 0.3 * stenosis(z)))
        .collect();
    let b0: Vec<f64> = z
        .iter()
        .zip(&a0)
        .map(|(&z, &a)| 2.0 * RHO * a * BETA * (1.0 + 0.5 * z / l) * (1.0 + 0.4 * stenosis(z)))
        .collect();
    Vessel::builder(Mesh::from_nodes(z).unwrap(), a0)
        .beta0(b0)
        .beta1(beta1)
        .alpha(alpha)
        .friction(kr)
        .density(RHO)
        .external_pressure(pext)
        .build()
        .unwrap()
}

/// A straight tube on `[0, length]`, uniform mesh, `beta0 = 2 rho A0 beta`, beta1 = 1/2.
fn tube(length: f64, n_el: usize, beta: f64, kr: f64) -> Vessel {
    let mesh = Mesh::uniform(0.0, length, n_el).unwrap();
    let n = mesh.n_nodes();
    let a0 = vec![A_REF; n];
    let b0 = Vessel::beta0_from_beta(&a0, RHO, beta);
    Vessel::builder(mesh, a0)
        .beta0(b0)
        .friction(kr)
        .density(RHO)
        .build()
        .unwrap()
}

/// Wave speed at rest at every node, `c = sqrt(beta0 beta1 / rho)`.
fn rest_speed(v: &Vessel) -> Vec<f64> {
    v.beta0()
        .iter()
        .map(|b| (b * v.beta1() / v.rho()).sqrt())
        .collect()
}

/// The time step at which the largest nodal CFL number at rest, `c_i dt / min(h_l, h_r)`, is `nu`.
fn dt_for_cfl(v: &Vessel, nu: f64) -> f64 {
    let h = v.mesh().h();
    let c = rest_speed(v);
    let n = c.len();
    (0..n)
        .map(|i| {
            let hl = if i > 0 { h[i - 1] } else { f64::INFINITY };
            let hr = if i < n - 1 { h[i] } else { f64::INFINITY };
            hl.min(hr) / c[i]
        })
        .fold(f64::INFINITY, f64::min)
        * nu
}

/// Samples of `f` at every step time `k dt`, k = 0..=n_steps (linear interpolation onto
/// `t^{n+1}` is then exact).
fn sampled(name: &str, dt: f64, n_steps: usize, f: impl Fn(f64) -> f64) -> Series {
    let t: Vec<f64> = (0..=n_steps).map(|k| k as f64 * dt).collect();
    let v: Vec<f64> = t.iter().map(|&t| f(t)).collect();
    Series::new(name, t, v, false).unwrap()
}

/// A constant datum over `[0, t_end]`.
fn constant(name: &str, value: f64, t_end: f64) -> Series {
    Series::new(name, vec![0.0, t_end], vec![value, value], false).unwrap()
}

/// `sin^2(pi t / tau)` for `0 <= t < tau`, 0 otherwise.
fn sin2_pulse(t: f64, tau: f64) -> f64 {
    if (0.0..tau).contains(&t) {
        (PI * t / tau).sin().powi(2)
    } else {
        0.0
    }
}

fn area(tr: &Trajectory, k: usize, i: usize) -> f64 {
    tr.area[k * tr.n_nodes + i]
}

fn flux(tr: &Trajectory, k: usize, i: usize) -> f64 {
    tr.flux[k * tr.n_nodes + i]
}

fn node_at(v: &Vessel, z: f64) -> usize {
    let zs = v.mesh().z();
    let i = zs.partition_point(|&x| x < z - 1e-9);
    assert!((zs[i] - z).abs() < 1e-9, "z = {z} is not a node");
    i
}

fn fmt_e(v: &[f64]) -> String {
    let s: Vec<String> = v.iter().map(|x| format!("{x:.3e}")).collect();
    format!("[{}]", s.join(", "))
}

fn log2_ratios(e: &[f64]) -> Vec<f64> {
    e.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

// ---------------------------------------------------------------------------------------------
// 1. well balancing

/// Largest departure from the state `(a_ref, q_ref)` over a trajectory, relative: `|A - a_ref| / A0`
/// and `|Q - q_ref| / (A0 c)`.
fn departure(v: &Vessel, tr: &Trajectory, a_ref: &[f64], q_ref: &[f64]) -> (f64, f64) {
    let c = rest_speed(v);
    let (mut da, mut dq) = (0.0f64, 0.0f64);
    for k in 0..tr.t.len() {
        for i in 0..tr.n_nodes {
            da = da.max((area(tr, k, i) - a_ref[i]).abs() / v.a0()[i]);
            dq = dq.max((flux(tr, k, i) - q_ref[i]).abs() / (v.a0()[i] * c[i]));
        }
    }
    (da, dq)
}

#[test]
fn rest_state_of_a_stenosed_tapered_vessel_is_kept_to_round_off() {
    let n_steps = 500;
    let pext = 1333.0;
    let mut worst = 0.0f64;
    for nonuniform in [false, true] {
        for beta1 in [0.5, 0.6] {
            for ends in 0..4 {
                let v = stenosed_vessel(48, nonuniform, beta1, 1.1, KR, pext);
                let dt = dt_for_cfl(&v, 0.9 * CFL_LIMIT);
                let t_end = dt * n_steps as f64;
                let (name, inlet, outlet) = match ends {
                    0 => (
                        "flux q=0 / pressure Pext",
                        Condition::Flux(constant("q", 0.0, t_end)),
                        Condition::Pressure(constant("p", pext, t_end)),
                    ),
                    1 => (
                        "non-reflecting / non-reflecting",
                        Condition::NonReflecting,
                        Condition::NonReflecting,
                    ),
                    2 => (
                        "pressure Pext / flux q=0",
                        Condition::Pressure(constant("p", pext, t_end)),
                        Condition::Flux(constant("q", 0.0, t_end)),
                    ),
                    _ => (
                        "area A0 / non-reflecting",
                        Condition::Area(constant("a", v.a0()[0], t_end)),
                        Condition::NonReflecting,
                    ),
                };
                let p = Problem::new(v.clone(), inlet, outlet, dt, n_steps, None).unwrap();
                let tr = simulate(&p, 1).unwrap();
                let zeros = vec![0.0; v.a0().len()];
                let (da, dq) = departure(&v, &tr, v.a0(), &zeros);
                println!(
                    "rest, {} mesh, beta1 = {beta1}, {name:32}: max |A-A0|/A0 = {da:.2e}, max |Q|/(A0 c) = {dq:.2e} \
                     over {n_steps} steps",
                    if nonuniform { "non-uniform" } else { "uniform" }
                );
                assert!(
                    da <= 1e-12 && dq <= 1e-12,
                    "{name}: rest not kept: {da:e} {dq:e}"
                );
                worst = worst.max(da).max(dq);
            }
        }
    }
    println!("rest: worst relative departure {worst:.2e}");

    // Sanity: the same instrument on the same vessel sees a rest state perturbed by 1e-9.
    let v = stenosed_vessel(48, true, 0.5, 1.1, KR, pext);
    let dt = dt_for_cfl(&v, 0.9 * CFL_LIMIT);
    let t_end = dt * n_steps as f64;
    let z = v.mesh().z().to_vec();
    let a_init: Vec<f64> = (0..z.len())
        .map(|i| v.a0()[i] * (1.0 + 1e-9 * (-((z[i] - 2.8) / 0.3).powi(2)).exp()))
        .collect();
    let q_init = vec![0.0; z.len()];
    let p = Problem::new(
        v.clone(),
        Condition::Flux(constant("q", 0.0, t_end)),
        Condition::Pressure(constant("p", pext, t_end)),
        dt,
        n_steps,
        Some((a_init.clone(), q_init.clone())),
    )
    .unwrap();
    let tr = simulate(&p, 1).unwrap();
    let (da, dq) = departure(&v, &tr, &a_init, &q_init);
    println!("rest + 1e-9 bump: max |A-A^0|/A0 = {da:.2e}, max |Q-Q^0|/(A0 c) = {dq:.2e} (must be >> 1e-12)");
    assert!(
        da > 1e-10 && dq > 1e-10,
        "the instrument does not see a perturbation of 1e-9: {da:e} {dq:e}"
    );
}

// ---------------------------------------------------------------------------------------------
// 2. mass balance

/// `sum_{i=1}^{N-1} (M A)_i`: the interior rows of the P1 mass matrix applied to A.
fn interior_mass(h: &[f64], a: &[f64]) -> f64 {
    let n = a.len();
    (1..n - 1)
        .map(|i| h[i - 1] / 6.0 * a[i - 1] + (h[i - 1] + h[i]) / 3.0 * a[i] + h[i] / 6.0 * a[i + 1])
        .sum()
}

/// `int A dz` of the P1 interpolant (= sum of all rows of `M A`): the trapezoid sum.
fn volume(h: &[f64], a: &[f64]) -> f64 {
    h.iter()
        .enumerate()
        .map(|(e, he)| 0.5 * he * (a[e] + a[e + 1]))
        .sum()
}

/// What the interior equations of docs/model.md §3 let through element e in one step, from the state
/// at step n: `dt (Q_a + Q_b)/2 - dt^2/2 ((B2_a + B2_b)/2 + (F2_b - F2_a)/h_e)`, i.e.
/// `dt Q + dt^2/2 dQ/dt` at the element midpoint (a Taylor quadrature of `int Q dt`).
fn element_flux(
    v: &Vessel,
    da0: &[f64],
    db0: &[f64],
    dt: f64,
    e: usize,
    a: &[f64],
    q: &[f64],
) -> f64 {
    let sc: Scalars = v.scalars();
    let k = |i: usize| {
        kernel(
            &NodeInput {
                a: a[i],
                q: q[i],
                a0: v.a0()[i],
                b0: v.beta0()[i],
                da0: da0[i],
                db0: db0[i],
            },
            &sc,
        )
    };
    let (ka, kb) = (k(e), k(e + 1));
    let h = v.mesh().h()[e];
    0.5 * dt * (q[e] + q[e + 1]) - 0.5 * dt * dt * (0.5 * (ka.b2 + kb.b2) + (kb.f2 - ka.f2) / h)
}

struct MassBalance {
    /// largest |interior-row balance residual| over the run, relative to the volume
    exact_residual: f64,
    /// the same, relative to the volume that went through the two end elements
    exact_residual_moved: f64,
    /// the residual of the same balance with `dt Q` only (no `dt^2/2 dQ/dt`), relative to the volume
    first_order_residual: f64,
    /// `[V(T) - V(0)] - int (Q_0 - Q_N) dt` (trapezoid in time), relative to `int |Q_0| dt`
    boundary_discrepancy: f64,
}

fn mass_balance(n_el: usize, time_refine: usize) -> MassBalance {
    let v = stenosed_vessel(n_el, true, 0.5, 1.1, KR, 0.0);
    let t_end = 0.012;
    // fixed CFL 0.4 on the N = 40 mesh, dt halved with h
    let v40 = stenosed_vessel(40, true, 0.5, 1.1, KR, 0.0);
    let n40 = (t_end / dt_for_cfl(&v40, 0.4)).ceil() as usize;
    let n_steps = n40 * (n_el / 40) * time_refine;
    let dt = t_end / n_steps as f64;
    let inlet = sampled("q", dt, n_steps, |t| 10.0 * sin2_pulse(t, 0.006));
    let outlet = sampled("p", dt, n_steps, |t| 2000.0 * sin2_pulse(t - 0.002, 0.006));
    let p = Problem::new(
        v.clone(),
        Condition::Flux(inlet),
        Condition::Pressure(outlet),
        dt,
        n_steps,
        None,
    )
    .unwrap();
    let tr = simulate(&p, 1).unwrap();
    let h = v.mesh().h();
    let n = tr.n_nodes;
    let da0 = v.mesh().derivative(v.a0());
    let db0 = v.mesh().derivative(v.beta0());
    let row = |k: usize| (&tr.area[k * n..(k + 1) * n], &tr.flux[k * n..(k + 1) * n]);
    let (a_first, _) = row(0);
    let (vi0, v0) = (interior_mass(h, a_first), volume(h, a_first));
    let (mut through, mut moved, mut exact_residual) = (0.0, 0.0, 0.0f64);
    let (mut trap, mut inflow) = (0.0, 0.0);
    let (mut through1, mut first_order_residual) = (0.0, 0.0f64);
    for k in 0..n_steps {
        let (a, q) = row(k);
        let (an, qn) = row(k + 1);
        let phi_in = element_flux(&v, &da0, &db0, dt, 0, a, q);
        let phi_out = element_flux(&v, &da0, &db0, dt, n - 2, a, q);
        through += phi_in - phi_out;
        moved += phi_in.abs() + phi_out.abs();
        exact_residual = exact_residual.max((interior_mass(h, an) - vi0 - through).abs());
        through1 += 0.5 * dt * ((q[0] + q[1]) - (q[n - 2] + q[n - 1]));
        first_order_residual =
            first_order_residual.max((interior_mass(h, an) - vi0 - through1).abs());
        trap += 0.5 * dt * ((q[0] + qn[0]) - (q[n - 1] + qn[n - 1]));
        inflow += 0.5 * dt * (q[0].abs() + qn[0].abs());
    }
    let (a_last, _) = row(n_steps);
    let boundary_discrepancy = (volume(h, a_last) - v0 - trap) / inflow;
    MassBalance {
        exact_residual: exact_residual / v0,
        exact_residual_moved: exact_residual / moved,
        first_order_residual: first_order_residual / v0,
        boundary_discrepancy,
    }
}

#[test]
fn mass_balance_exact_for_interior_rows_and_convergent_at_the_boundary() {
    let ns = [40, 80, 160, 320, 640];
    let mut disc = Vec::new();
    for &n in &ns {
        let m = mass_balance(n, 1);
        println!(
            "mass N = {n:4}: interior-row balance residual / volume = {:.2e} (/ volume moved {:.2e}); \
             trapezoid volume vs boundary-node fluxes (trapezoid in t): discrepancy / inflow = {:+.3e}",
            m.exact_residual, m.exact_residual_moved, m.boundary_discrepancy
        );
        println!(
            "    (the same balance without the dt^2/2 dQ/dt term: residual / volume = {:.2e})",
            m.first_order_residual
        );
        assert!(
            m.first_order_residual > 1e3 * m.exact_residual.max(1e-16),
            "the dt^2 term is not seen"
        );
        assert!(
            m.exact_residual <= 1e-12,
            "interior-row balance not exact: {:e}",
            m.exact_residual
        );
        disc.push(m.boundary_discrepancy.abs());
    }
    let orders = log2_ratios(&disc);
    println!("mass: observed orders of the boundary discrepancy (dt ~ h): {orders:.3?}");
    // at fixed h, dt -> 0: the discrepancy tends to its spatial part
    let d_t: Vec<f64> = [1, 2, 4, 8]
        .iter()
        .map(|&r| mass_balance(160, r).boundary_discrepancy)
        .collect();
    let steps: Vec<f64> = d_t.windows(2).map(|w| (w[0] - w[1]).abs()).collect();
    println!(
        "mass N = 160, dt / 1, 2, 4, 8: discrepancy / inflow = {}; orders of its time part {:.3?}",
        fmt_e(&d_t),
        log2_ratios(&steps)
    );
    assert!(
        steps[1] < steps[0] && steps[2] < steps[1],
        "no convergence in dt at fixed h: {d_t:?}"
    );
    for o in &orders {
        assert!(
            *o > 1.8,
            "boundary mass discrepancy does not fall like h^2: orders {orders:?}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 3. self-convergence

/// A run sampled at `n_samples` equally spaced physical instants (rows 1..=n_samples).
/// A window of a self-convergence study: name, node range `lo..=hi` for N elements, last
/// sampled instant.
type Window = (&'static str, fn(usize) -> (usize, usize), usize);

fn sampled_run(p: &Problem, n_samples: usize) -> Trajectory {
    assert_eq!(p.n_steps() % n_samples, 0);
    simulate(p, p.n_steps() / n_samples).unwrap()
}

/// Largest difference between a run on N elements and one on 2N, injected onto the coarse
/// nodes `lo..=hi`, over the sampled instants `1..=k_max`: `max(|dA| / max|A - A0|, |dQ| / max|Q|)`
/// (the scales taken from the fine run over the whole vessel and run).
fn self_error(
    coarse: &Trajectory,
    fine: &Trajectory,
    fine_a0: &[f64],
    lo: usize,
    hi: usize,
    k_max: usize,
) -> f64 {
    assert_eq!(coarse.t.len(), fine.t.len());
    assert_eq!(2 * (coarse.n_nodes - 1), fine.n_nodes - 1);
    let (mut ea, mut eq, mut sa, mut sq) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for k in 1..fine.t.len() {
        assert!((coarse.t[k] - fine.t[k]).abs() <= 1e-12 * fine.t[k]);
        for (i, a0) in fine_a0.iter().enumerate() {
            sa = sa.max((area(fine, k, i) - a0).abs());
            sq = sq.max(flux(fine, k, i).abs());
        }
        if k > k_max {
            continue;
        }
        for i in lo..=hi {
            ea = ea.max((area(coarse, k, i) - area(fine, k, 2 * i)).abs());
            eq = eq.max((flux(coarse, k, i) - flux(fine, k, 2 * i)).abs());
        }
    }
    (ea / sa).max(eq / sq)
}

/// Self-convergence on meshes `ns` (each twice the previous): for every `(name, lo(N), hi(N),
/// k_max)` the errors `|U_N - U_2N|` and the observed orders `log2(e_N / e_2N)`.
fn convergence(
    what: &str,
    ns: &[usize],
    n_samples: usize,
    make: impl Fn(usize) -> Problem,
    windows: &[Window],
) -> Vec<Vec<f64>> {
    let problems: Vec<Problem> = ns.iter().map(|&n| make(n)).collect();
    let runs: Vec<Trajectory> = problems.iter().map(|p| sampled_run(p, n_samples)).collect();
    let mut all = Vec::new();
    for (name, range, k_max) in windows {
        let e: Vec<f64> = (0..ns.len() - 1)
            .map(|j| {
                let (lo, hi) = range(ns[j]);
                self_error(
                    &runs[j],
                    &runs[j + 1],
                    problems[j + 1].vessel().a0(),
                    lo,
                    hi,
                    *k_max,
                )
            })
            .collect();
        let o = log2_ratios(&e);
        println!(
            "{what}, {name}: N = {ns:?}\n    |U_N - U_2N| = {}\n    observed orders = {o:.3?}",
            fmt_e(&e)
        );
        all.push(o);
    }
    all
}

/// An initial bump of 2 % at rest in the middle of a tube of length 12 with non-reflecting
/// ends, `A0 (1 + 0.02 cos^pw(pi s / 2))` for `|s| = |z - 6|/2 < 1` (C^5 for pw = 6; W^{2,inf}
/// only for pw = 2), run for 5 ms: its two halves travel 1.9 cm and stay 2 cm away from the
/// ends, so the boundaries have no influence. Fixed CFL 0.4.
fn bump_problem(n_el: usize, pw: i32) -> Problem {
    let l = 12.0;
    let v = tube(l, n_el, BETA, KR);
    let c = rest_speed(&v)[0];
    let t_end = 0.005;
    let n40 = 10 * ((t_end / (0.4 * l / 40.0 / c)) / 10.0).ceil() as usize;
    let n_steps = n40 * n_el / 40;
    let dt = t_end / n_steps as f64;
    let a: Vec<f64> = v
        .mesh()
        .z()
        .iter()
        .map(|&z| {
            let s = (z - 6.0) / 2.0;
            A_REF
                * (1.0
                    + if s.abs() < 1.0 {
                        0.02 * (0.5 * PI * s).cos().powi(pw)
                    } else {
                        0.0
                    })
        })
        .collect();
    let q = vec![0.0; a.len()];
    Problem::new(
        v,
        Condition::NonReflecting,
        Condition::NonReflecting,
        dt,
        n_steps,
        Some((a, q)),
    )
    .unwrap()
}

/// A 2 mmHg `sin^pw` pressure pulse of 3 ms into a straight tube of length 5 with a
/// non-reflecting outlet, run for 16 ms (the pulse has passed the outlet by then). Fixed CFL 0.4.
fn tube_pulse_problem(n_el: usize, pw: i32) -> Problem {
    let l = 5.0;
    let v = tube(l, n_el, BETA, KR);
    let c = rest_speed(&v)[0];
    let t_end = 0.016;
    let n40 = 16 * ((t_end / (0.4 * l / 40.0 / c)) / 16.0).ceil() as usize;
    let n_steps = n40 * n_el / 40;
    let dt = t_end / n_steps as f64;
    let inlet = sampled("p", dt, n_steps, |t| {
        2666.0 * sin2_pulse(t, 0.003).powi(pw / 2)
    });
    Problem::new(
        v,
        Condition::Pressure(inlet),
        Condition::NonReflecting,
        dt,
        n_steps,
        None,
    )
    .unwrap()
}

/// The stenosed vessel on the non-uniform mesh, inlet flux `5 sin^4` (3 ms), outlet pressure
/// `1000 sin^4` (3 ms from t = 4 ms), 16 ms: waves leave through both compatibility
/// conditions. (A 20 cm^3/s pulse would break into a shock near z = 3.8 by t = 10 ms.)
fn stenosed_pulse_problem(n_el: usize) -> Problem {
    let v = stenosed_vessel(n_el, true, 0.5, 1.1, KR, 0.0);
    let t_end = 0.016;
    let v40 = stenosed_vessel(40, true, 0.5, 1.1, KR, 0.0);
    let n40 = 16 * ((t_end / dt_for_cfl(&v40, 0.4)) / 16.0).ceil() as usize;
    let n_steps = n40 * n_el / 40;
    let dt = t_end / n_steps as f64;
    let inlet = sampled("q", dt, n_steps, |t| 5.0 * sin2_pulse(t, 0.003).powi(2));
    let outlet = sampled("p", dt, n_steps, |t| {
        1000.0 * sin2_pulse(t - 0.004, 0.003).powi(2)
    });
    Problem::new(
        v,
        Condition::Flux(inlet),
        Condition::Pressure(outlet),
        dt,
        n_steps,
        None,
    )
    .unwrap()
}

#[test]
fn self_convergence_interior_order_two_and_global_order() {
    let ns = [40, 80, 160, 320, 640, 1280];
    // (a) the interior scheme alone, window z in [1, 11]
    let interior: &[Window] = &[("z in [1, 11]", |n| (n / 12, 11 * n / 12), 99)];
    let o_int = convergence(
        "(a) interior, C^5 bump",
        &ns,
        10,
        |n| bump_problem(n, 6),
        interior,
    );
    let o_kink = convergence(
        "(a') interior, W^2,inf bump (cos^2)",
        &ns,
        10,
        |n| bump_problem(n, 2),
        interior,
    );

    // (b) the whole vessel, boundary nodes included
    let ns = [40, 80, 160, 320, 640, 1280, 2560];
    let windows: &[Window] = &[
        ("all nodes, t <= 16 ms", |n| (0, n), 99),
        ("inlet node", |_| (0, 0), 99),
        ("outlet node", |n| (n, n), 99),
        (
            "z in [1, 3], t <= 9 ms (before the outlet)",
            |n| (n / 5, 3 * n / 5),
            9,
        ),
    ];
    let o_sin2 = convergence(
        "(b) tube, sin^2 pressure pulse, NR outlet",
        &ns,
        16,
        |n| tube_pulse_problem(n, 2),
        windows,
    );
    let o_sin4 = convergence(
        "(b) tube, sin^4 pressure pulse, NR outlet",
        &ns,
        16,
        |n| tube_pulse_problem(n, 4),
        windows,
    );
    let windows: &[Window] = &[
        ("all nodes, t <= 16 ms", |n| (0, n), 99),
        ("inlet node", |_| (0, 0), 99),
        ("outlet node", |n| (n, n), 99),
    ];
    let o_sten = convergence(
        "(b) stenosed non-uniform, sin^4 flux in / pressure out",
        &ns,
        16,
        stenosed_pulse_problem,
        windows,
    );

    let fin = |o: &Vec<f64>| o[o.len() - 1];
    println!(
        "self-convergence, finest pairs: interior {:.3} (C^5 data), {:.3} (W^2,inf data); global {:.3} (sin^2), \
         {:.3} (sin^4), {:.3} (stenosed, sin^4)",
        fin(&o_int[0]),
        fin(&o_kink[0]),
        fin(&o_sin2[0]),
        fin(&o_sin4[0]),
        fin(&o_sten[0])
    );
    assert!(fin(&o_int[0]) > 1.8, "interior order {:?}", o_int[0]);
    assert!(
        fin(&o_sin2[0]) > 0.8,
        "global order, sin^2 pulse {:?}",
        o_sin2[0]
    );
    // With smooth data the first-order compatibility conditions do not lower the global order
    // at these resolutions: the boundary node is a damped upwind update whose local error is
    // O(dt h). (The NR outlet node alone shows a small O(h) part: 1.98, 1.85, 1.81 for
    // N = 640..10240 in a separate run; the sin^2 pulse loses order in the interior too, like
    // the cos^2 bump (a') that never meets a boundary: that is the data, not the boundary.)
    assert!(
        fin(&o_sin4[0]) > 1.8 && fin(&o_sten[0]) > 1.8,
        "global order with smooth data {o_sin4:?} {o_sten:?}"
    );
    // the boundary nodes themselves: at least first order
    for o in [
        &o_sin2[1], &o_sin2[2], &o_sin4[1], &o_sin4[2], &o_sten[1], &o_sten[2],
    ] {
        assert!(fin(o) > 0.8, "boundary-node order {o:?}");
    }
}

// ---------------------------------------------------------------------------------------------
// 4. non-reflecting outlet

/// An inlet pressure `p(t)`.
type Pulse = fn(f64) -> f64;

/// An inlet pressure pulse into a straight tube of length `l` (h = 1/32, dt = 1e-5), 25 ms.
fn tube_run(l: f64, pulse: Pulse, outlet: Condition) -> (Problem, Trajectory) {
    let n_steps = 2500;
    let dt = 1e-5;
    let v = tube(l, (32.0 * l) as usize, BETA, KR);
    let inlet = sampled("p", dt, n_steps, pulse);
    let p = Problem::new(v, Condition::Pressure(inlet), outlet, dt, n_steps, None).unwrap();
    let tr = simulate(&p, 1).unwrap();
    (p, tr)
}

/// `max_t |A_1 - A_2|(z) / max_t |A_2 - A0|(z)`, and `max_t |A_2 - A0|(z)`.
fn relative_difference_at(
    z: f64,
    (p1, t1): &(Problem, Trajectory),
    (p2, t2): &(Problem, Trajectory),
) -> (f64, f64) {
    let (i1, i2) = (node_at(p1.vessel(), z), node_at(p2.vessel(), z));
    let (mut d, mut peak) = (0.0f64, 0.0f64);
    for k in 0..t2.t.len() {
        d = d.max((area(t1, k, i1) - area(t2, k, i2)).abs());
        peak = peak.max((area(t2, k, i2) - A_REF).abs());
    }
    (d / peak, peak)
}

#[test]
fn non_reflecting_outlet_reflects_a_few_percent_at_most() {
    let pulses: [(&str, Pulse); 2] = [
        (
            "SPEC §7 pulse (10 mmHg sin, 3 ms)",
            reference::inlet_pressure,
        ),
        ("2 mmHg sin^2 pulse (3 ms)", |t| {
            2666.0 * sin2_pulse(t, 0.003)
        }),
    ];
    for (name, pulse) in pulses {
        let long = tube_run(10.0, pulse, Condition::NonReflecting);
        let short = tube_run(5.0, pulse, Condition::NonReflecting);
        let (rel, peak) = relative_difference_at(4.5, &short, &long);
        // control: a reflecting outlet (pressure = Pext, A = A0 at z = 5), same measure
        let closed = tube_run(5.0, pulse, Condition::Pressure(constant("p", 0.0, 0.025)));
        let (rel_closed, _) = relative_difference_at(4.5, &closed, &long);
        println!(
            "{name}: non-reflecting outlet at z = 5 vs a tube of length 10, at z = 4.5 over 25 ms: \
             max |dA| / max |A - A0| = {:.3} % (peak A - A0 = {peak:.3e}); control, outlet pressure = Pext: {:.1} %",
            100.0 * rel,
            100.0 * rel_closed
        );
        assert!(
            rel <= 0.05,
            "non-reflecting outlet reflects {:.2} %",
            100.0 * rel
        );
        assert!(
            rel_closed > 0.5,
            "the measure does not see a reflecting outlet ({rel_closed})"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 5. the docs/model.md §7 truth

/// First time the series `y` (sampled every `dt`) reaches `level`, by linear interpolation.
fn crossing_time(y: &[f64], level: f64, dt: f64) -> f64 {
    let k = y
        .iter()
        .position(|&v| v >= level)
        .expect("level never reached");
    assert!(k > 0);
    (k - 1) as f64 * dt + dt * (level - y[k - 1]) / (y[k] - y[k - 1])
}

/// Time of the maximum of `y`, by a parabola through the three samples around it.
fn peak_time(y: &[f64], dt: f64) -> f64 {
    let k = (0..y.len()).max_by(|&a, &b| y[a].total_cmp(&y[b])).unwrap();
    assert!(k > 0 && k + 1 < y.len());
    let (ym, y0, yp) = (y[k - 1], y[k], y[k + 1]);
    dt * (k as f64 + 0.5 * (ym - yp) / (ym - 2.0 * y0 + yp))
}

#[test]
fn reference_pulse_travels_at_the_wave_speed_and_does_not_reach_the_outlet() {
    let p = reference::truth_problem(&TruthOptions::default()).unwrap();
    let tr = simulate(&p, 1).unwrap();
    let v = &p.vessel();
    let dt = p.dt();
    let c0 = rest_speed(v)[0];
    let sc: Scalars = v.scalars();
    let lambda1 = |i: usize, t: f64| {
        // the state at section i at time t (linear in time), and lambda1 there
        let k = (t / dt).floor() as usize;
        let w = t / dt - k as f64;
        let a = (1.0 - w) * area(&tr, k, i) + w * area(&tr, k + 1, i);
        let q = (1.0 - w) * flux(&tr, k, i) + w * flux(&tr, k + 1, i);
        characteristics(
            &NodeInput {
                a,
                q,
                a0: v.a0()[i],
                b0: v.beta0()[i],
                da0: 0.0,
                db0: 0.0,
            },
            &sc,
        )
        .lambda1
    };
    let (z1, z2) = (1.0, 2.5);
    let (i1, i2) = (node_at(v, z1), node_at(v, z2));
    let da = |i: usize| -> Vec<f64> {
        (0..tr.t.len())
            .map(|k| area(&tr, k, i) - v.a0()[i])
            .collect()
    };
    let (y1, y2) = (da(i1), da(i2));
    let (m1, m2) = (
        y1.iter().cloned().fold(0.0, f64::max),
        y2.iter().cloned().fold(0.0, f64::max),
    );
    println!("truth: c = sqrt(beta0 beta1 / rho) = {c0:.2} cm/s; peak A - A0 = {m1:.4e} at z = 1, {m2:.4e} at z = 2.5");
    for (name, frac) in [
        ("foot (10 % of the peak)", 0.1),
        ("half maximum", 0.5),
        ("peak", 1.0),
    ] {
        let (t1, t2) = if frac < 1.0 {
            (
                crossing_time(&y1, frac * m1, dt),
                crossing_time(&y2, frac * m2, dt),
            )
        } else {
            (peak_time(&y1, dt), peak_time(&y2, dt))
        };
        let speed = (z2 - z1) / (t2 - t1);
        let lam = 0.5 * (lambda1(i1, t1) + lambda1(i2, t2));
        println!(
            "truth, {name:24}: t = {t1:.5e} at z = 1, {t2:.5e} at z = 2.5; speed {speed:.2} cm/s = c (1 {:+.2} %); \
             lambda1 = u + c(A) there {lam:.2} (speed - lambda1: {:+.2} %)",
            100.0 * (speed / c0 - 1.0),
            100.0 * (speed / lam - 1.0)
        );
        // a simple wave: each level travels at lambda1 of its own state
        assert!(
            (speed / lam - 1.0).abs() < 0.03,
            "{name}: speed {speed} vs lambda1 {lam}"
        );
        if frac <= 0.1 {
            assert!(
                (speed / c0 - 1.0).abs() < 0.03,
                "{name}: speed {speed} vs c {c0}"
            );
        }
    }
    let i45 = node_at(v, 4.5);
    let far = (0..tr.t.len())
        .map(|k| (area(&tr, k, i45) - v.a0()[i45]).abs())
        .fold(0.0, f64::max);
    let far_q = (0..tr.t.len())
        .map(|k| flux(&tr, k, i45).abs())
        .fold(0.0, f64::max);
    println!(
        "truth: max |A - A0| at z = 4.5 for t <= {:.4} = {far:.3e} (|Q| {far_q:.3e})",
        tr.t[tr.t.len() - 1]
    );
    assert!((tr.t[tr.t.len() - 1] - 0.0099).abs() < 1e-12);
    assert!(far < 1e-10, "the pulse reached z = 4.5: {far:e}");
}

#[test]
fn reference_front_steepens_into_a_shock_before_the_end_of_the_run() {
    // The docs/model.md §7 pulse starts with a finite slope (sin, not sin^2); simple-wave theory puts the
    // breaking of that front at t_b = 1 / (dlambda1/dA * dA/dz) ~ 8.5 ms. A shock shows as a
    // largest gradient that grows like 1/h under refinement.
    let mut grads = Vec::new();
    for r in [1usize, 2, 4] {
        let p = reference::truth_problem(&TruthOptions {
            beta1: 0.5,
            refine: r,
        })
        .unwrap();
        let tr = simulate(&p, r).unwrap(); // every 1e-5 s
        let h = p.vessel().mesh().h()[0];
        let g: Vec<f64> = [0.002, 0.006, 0.0099]
            .iter()
            .map(|&t| {
                let k = (t / 1e-5f64).round() as usize;
                (0..tr.n_nodes - 1)
                    .map(|i| (area(&tr, k, i + 1) - area(&tr, k, i)).abs() / h)
                    .fold(0.0, f64::max)
            })
            .collect();
        let undershoot = (0..tr.n_nodes)
            .map(|i| area(&tr, 990, i) - A_REF)
            .fold(0.0, f64::min);
        println!(
            "truth, N = {:4}: max |dA/dz| at t = 2, 6, 9.9 ms: {g:.3?}; min (A - A0) at 9.9 ms {undershoot:.2e}",
            160 * r
        );
        grads.push(g);
    }
    let ratio = |j: usize| (grads[1][j] / grads[0][j], grads[2][j] / grads[1][j]);
    println!(
        "truth: gradient ratios under refinement: t = 2 ms {:.3?}, t = 9.9 ms {:.3?}",
        ratio(0),
        ratio(2)
    );
    assert!(ratio(0).1 < 1.1, "the front is not smooth at 2 ms");
    assert!(ratio(2).1 > 1.6, "no shock at 9.9 ms");
}

// ---------------------------------------------------------------------------------------------
// 6. the CFL limit

/// A frictionless straight tube of length 2 (N = 200), at rest plus `pert`, non-reflecting ends,
/// at CFL number `nu` (= c dt / h).
fn cfl_problem(nu: f64, n_steps: usize, pert_a: &[f64], pert_q: &[f64]) -> Problem {
    let v = tube(2.0, 200, BETA, 0.0);
    let c = rest_speed(&v)[0];
    let dt = nu * v.mesh().h()[0] / c;
    let a: Vec<f64> = pert_a.iter().map(|d| A_REF * (1.0 + d)).collect();
    let q: Vec<f64> = pert_q.iter().map(|d| A_REF * c * d).collect();
    Problem::new(
        v,
        Condition::NonReflecting,
        Condition::NonReflecting,
        dt,
        n_steps,
        Some((a, q)),
    )
    .unwrap()
}

#[test]
fn cfl_limit_is_one_over_sqrt3() {
    let n = 201;
    let zeros = vec![0.0; n];
    // (i) where the stepper's check sits: bisect on dt for accept / reject of one step at rest
    let accepts = |nu: f64| {
        let p = cfl_problem(nu, 1, &zeros, &zeros);
        let s = Setup::new(&p).unwrap();
        let mut ws = Workspace::new(n);
        let (a, q) = p.initial_state();
        let (mut an, mut qn) = (vec![0.0; n], vec![0.0; n]);
        match step(&s, &mut ws, 0, &a, &q, &mut an, &mut qn) {
            Ok(()) => true,
            Err(Tg1dError::Cfl { .. }) => false,
            Err(e) => panic!("unexpected {e}"),
        }
    };
    let (mut lo, mut hi) = (0.3, 1.0);
    assert!(accepts(lo) && !accepts(hi));
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if accepts(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    println!("CFL: the stepper accepts c dt / h <= {lo:.12} (CFL_LIMIT = {CFL_LIMIT:.12})");
    assert!((lo / CFL_LIMIT - 1.0).abs() < 1e-9);

    // (ii) the scheme's own threshold, from the amplification of its worst mode. The check
    // cannot be bypassed, so the growth above the limit cannot be observed; but at rest,
    // frictionless and uniform, the 2h (sawtooth) mode is an eigenmode of the linearized
    // interior scheme with a real amplification g(nu) = 1 - k nu^2 (consistent-mass TG2: k = 6),
    // and |g| = 1 at nu* = sqrt(2 / k). Measure g below the limit and extrapolate nu*.
    let saw: Vec<f64> = (0..n)
        .map(|i| if i % 2 == 0 { 1e-7 } else { -1e-7 })
        .collect();
    let mid = n / 2;
    for frac in [0.3, 0.6, 0.9, 0.99] {
        let nu = frac * CFL_LIMIT;
        let tr = simulate(&cfl_problem(nu, 4, &saw, &zeros), 1).unwrap();
        let d: Vec<f64> = (0..5).map(|k| area(&tr, k, mid) - A_REF).collect();
        let g: Vec<f64> = d.windows(2).map(|w| w[1] / w[0]).collect();
        let g_mean = g.iter().sum::<f64>() / g.len() as f64;
        let spread = g.iter().map(|x| (x - g_mean).abs()).fold(0.0, f64::max);
        let k = (1.0 - g_mean) / (nu * nu);
        let nu_star = nu * (2.0 / (1.0 - g_mean)).sqrt();
        println!(
            "CFL: nu = {frac:.2} x limit = {nu:.4}: sawtooth amplification g = {g_mean:.8} (spread {spread:.1e}, \
             von Neumann 1 - 6 nu^2 = {:.8}), k = {k:.6}, extrapolated threshold nu* = {nu_star:.6} ({:+.2e} of 1/sqrt(3))",
            1.0 - 6.0 * nu * nu,
            nu_star / CFL_LIMIT - 1.0
        );
        assert!(spread < 1e-6, "the sawtooth is not an eigenmode: {g:?}");
        assert!(
            (nu_star / CFL_LIMIT - 1.0).abs() < 0.05,
            "threshold {nu_star} vs {CFL_LIMIT}"
        );
    }

    // (iii) below the limit a long run from white noise stays bounded
    let mut rng = Rng::new(3);
    let (na, nq) = (
        rng.vec(n).iter().map(|x| 1e-6 * x).collect::<Vec<_>>(),
        rng.vec(n).iter().map(|x| 1e-6 * x).collect::<Vec<_>>(),
    );
    for frac in [0.95, 0.999] {
        let p = cfl_problem(frac * CFL_LIMIT, 20_000, &na, &nq);
        let tr = simulate(&p, 100).unwrap();
        let amp = |k: usize| {
            (0..n)
                .map(|i| (area(&tr, k, i) - A_REF).abs() / A_REF)
                .fold(0.0, f64::max)
        };
        let a0 = amp(0);
        let worst = (0..tr.t.len()).map(amp).fold(0.0, f64::max);
        let last = amp(tr.t.len() - 1);
        println!(
            "CFL: white noise at {frac} limit, 20000 steps: max |A-A0|/A0 initially {a0:.2e}, over the run {worst:.2e}, \
             at the end {last:.2e}"
        );
        assert!(
            worst <= 2.0 * a0,
            "growth below the limit: {worst:e} vs {a0:e}"
        );
    }

    // (iv) just above the limit the stepper refuses, at step 0
    let e = simulate(&cfl_problem(1.001 * CFL_LIMIT, 10, &zeros, &zeros), 1).unwrap_err();
    println!("CFL: at 1.001 limit: {e}");
    assert!(matches!(e, Tg1dError::Cfl { step: 0, .. }), "{e}");
}

// ---------------------------------------------------------------------------------------------
// 7. error paths

/// The error of `r`, printed; panics on `Ok`.
fn error_of<T: std::fmt::Debug>(r: Result<T, Tg1dError>) -> Tg1dError {
    match r {
        Ok(v) => panic!("expected an error, got {v:?}"),
        Err(e) => {
            println!("error: {e}");
            e
        }
    }
}

/// Assert the message of `e` contains every one of `parts`.
fn assert_says(e: &Tg1dError, parts: &[&str]) {
    let s = e.to_string();
    for p in parts {
        assert!(s.contains(p), "message {s:?} does not say {p:?}");
    }
}

/// A straight tube of length 2, N = 100, rest, at CFL 0.5 (of the rest wave speed).
fn small_tube(beta: f64) -> (Vessel, f64, f64) {
    let v = tube(2.0, 100, beta, KR);
    let c = rest_speed(&v)[0];
    let dt = dt_for_cfl(&v, 0.5);
    (v, c, dt)
}

#[test]
fn bad_initial_states_are_reported_with_node_and_step() {
    let (v, c, dt) = small_tube(BETA);
    let n = v.mesh().n_nodes();
    let nr = || Condition::NonReflecting;
    let rest = || (vec![A_REF; n], vec![0.0; n]);
    // through Problem::new: invalid input, naming the node
    let (mut a, q) = rest();
    a[7] = -0.1;
    let e = error_of(Problem::new(v.clone(), nr(), nr(), dt, 10, Some((a, q))));
    assert!(matches!(e, Tg1dError::Input { .. }));
    assert_says(
        &e,
        &["initial area", "node 7", "-0.1", "must be finite and > 0"],
    );
    let (mut a, q) = rest();
    a[3] = f64::NAN;
    let e = error_of(Problem::new(v.clone(), nr(), nr(), dt, 10, Some((a, q))));
    assert_says(&e, &["initial area", "node 3", "NaN"]);
    let (a, mut q) = rest();
    q[5] = f64::INFINITY;
    let e = error_of(Problem::new(v.clone(), nr(), nr(), dt, 10, Some((a, q))));
    assert_says(&e, &["initial flux", "node 5", "inf", "must be finite"]);
    let (a, _) = rest();
    let e = error_of(Problem::new(
        v.clone(),
        nr(),
        nr(),
        dt,
        10,
        Some((a, vec![0.0; n - 1])),
    ));
    assert_says(
        &e,
        &[
            "initial flux",
            "has 100 values",
            &format!("mesh has {n} nodes"),
        ],
    );

    // an initial state out of its domain given to a problem is refused (by `with_initial`), as
    // an input error naming the field and the node; one the state checks refuse, by the run
    let base = Problem::new(v.clone(), nr(), nr(), dt, 10, None).unwrap();
    let with = |a: Vec<f64>, q: Vec<f64>| {
        let p = base.clone().with_initial(Some((a, q)))?;
        simulate(&p, 1)
    };
    for (node, val, name) in [
        (7usize, -0.1, "initial area"),
        (0, 0.0, "initial area"),
        (9, f64::NAN, "initial area"),
    ] {
        let (mut a, q) = rest();
        a[node] = val;
        let e = error_of(with(a, q));
        assert!(
            matches!(&e, Tg1dError::Input { name: n, .. } if n == name),
            "{e:?}"
        );
        assert_says(&e, &[&format!("node {node}"), "must be finite and > 0"]);
    }
    let (a, mut q) = rest();
    q[4] = f64::NAN;
    let e = error_of(with(a, q));
    assert!(
        matches!(&e, Tg1dError::Input { name, .. } if name == "initial flux"),
        "{e:?}"
    );
    assert_says(&e, &["node 4", "must be finite"]);
    // supercritical initial state: u = 1.5 c at node 6
    let (a, mut q) = rest();
    q[6] = 1.5 * c * A_REF;
    let e = error_of(with(a, q));
    assert!(
        matches!(
            e,
            Tg1dError::Supercritical {
                node: 6,
                step: 0,
                ..
            }
        ),
        "{e:?}"
    );
    assert_says(
        &e,
        &[
            "supercritical",
            "node 6",
            "step 0",
            "lambda2 < 0 < lambda1",
            "reduce the inflow or increase the wall stiffness",
        ],
    );
    assert!(e.is_unstable_state());
}

#[test]
fn inflow_that_empties_the_vessel_is_negative_area_or_supercritical_at_node_and_step() {
    let (v, c, dt) = small_tube(BETA);
    let n_steps = 200;
    let t_end = dt * n_steps as f64;
    let out = || Condition::Pressure(constant("p", 0.0, t_end));
    // a sudden withdrawal of 3 A0 c: the inlet compatibility condition gives A_0 = A0 + q/c < 0
    // at step 1 (the state U^1 is checked when step 1 starts)
    let q = sampled("q", dt, n_steps, |t| {
        if t > 0.5 * dt {
            -3.0 * A_REF * c
        } else {
            0.0
        }
    });
    let p = Problem::new(v.clone(), Condition::Flux(q), out(), dt, n_steps, None).unwrap();
    let e = error_of(simulate(&p, 1));
    match e {
        Tg1dError::NegativeArea {
            node, step, value, ..
        } => {
            assert_eq!((node, step), (0, 1));
            assert!(
                (value / A_REF + 2.0).abs() < 1e-6,
                "A_0 = {value}, expected A0 - 3 A0"
            );
        }
        _ => panic!("expected NegativeArea, got {e:?}"),
    }
    assert_says(
        &e,
        &[
            "node 0",
            "z = 0",
            "step 1",
            "the inflow empties the vessel",
            "reduce the inflow",
        ],
    );
    // a withdrawal ramped over 2 ms: the flow at the inlet becomes supercritical before the area
    // reaches 0 (|u| = c long before A = 0 for a simple wave)
    // (at CFL 0.1, so that the CFL check, |lambda2| = |u| + c, does not come first)
    let dt = dt_for_cfl(&v, 0.1);
    let n_steps = 1000;
    let t_end = dt * n_steps as f64;
    let q = sampled("q", dt, n_steps, |t| {
        -2.0 * A_REF * c * (t / 0.002).min(1.0)
    });
    let out = Condition::Pressure(constant("p", 0.0, t_end));
    let p = Problem::new(v.clone(), Condition::Flux(q), out, dt, n_steps, None).unwrap();
    let e = error_of(simulate(&p, 1));
    let Tg1dError::Supercritical {
        node,
        step,
        speed,
        lambda1,
        lambda2,
        ..
    } = e
    else {
        panic!("expected Supercritical, got {e:?}")
    };
    // simple-wave theory (beta1 = 1/2, no friction): u - 4c = -4 c0 at the inlet, lambda1 = 0
    // when c = 0.8 c0, i.e. Q = -0.8^5 A0 c0
    let q_crit = 2.0 * (step as f64 * dt / 0.002).min(1.0);
    println!(
        "  withdrawal ramp: supercritical at node {node}, step {step}: |u| {speed:.1}, lambda {lambda1:.1} {lambda2:.1}; \
         -q / (A0 c0) = {q_crit:.4} there (simple wave: 0.8^5 = {:.4})",
        0.8f64.powi(5)
    );
    assert!(node == 0 && step > 1 && (lambda2 >= 0.0 || lambda1 <= 0.0));
    assert!((q_crit / 0.8f64.powi(5) - 1.0).abs() < 0.05);
    assert_says(&e, &[&format!("node {node} "), &format!("step {step} ")]);
}

#[test]
fn huge_inflow_on_a_soft_vessel_is_reported_with_node_and_step() {
    // soft vessel: beta = 1e4 (c = 89 cm/s); an inflow ramped to 10 A0 c over 2 ms, at CFL 0.1
    let v = tube(2.0, 100, 1e4, KR);
    let c = rest_speed(&v)[0];
    let dt = dt_for_cfl(&v, 0.1);
    let n_steps = 4000;
    let t_end = dt * n_steps as f64;
    let q = sampled("q", dt, n_steps, |t| {
        10.0 * A_REF * c * (t / 0.002).min(1.0)
    });
    let p = Problem::new(
        v,
        Condition::Flux(q),
        Condition::Pressure(constant("p", 0.0, t_end)),
        dt,
        n_steps,
        None,
    )
    .unwrap();
    let e = error_of(simulate(&p, 1));
    let (node, step) = match e {
        Tg1dError::Supercritical { node, step, .. } | Tg1dError::Cfl { node, step, .. } => {
            (node, step)
        }
        _ => panic!("expected Supercritical or Cfl, got {e:?}"),
    };
    // simple-wave theory: u - 4c = -4 c0 at the inlet, u = c when c = 4/3 c0: Q = (4/3)^5 A0 c0
    let q_crit = 10.0 * (step as f64 * dt / 0.002).min(1.0);
    let kind = if matches!(e, Tg1dError::Cfl { .. }) {
        "Cfl"
    } else {
        "Supercritical"
    };
    println!(
        "  huge inflow: {kind} at node {node}, step {step}; q / (A0 c0) = {q_crit:.4} there (simple wave: (4/3)^5 = {:.4})",
        (4.0f64 / 3.0).powi(5)
    );
    assert!(
        matches!(e, Tg1dError::Supercritical { node: 0, .. }),
        "{e:?}"
    );
    assert!((q_crit / (4.0f64 / 3.0).powi(5) - 1.0).abs() < 0.05);
    assert_says(&e, &[&format!("node {node} "), &format!("step {step} ")]);
}

#[test]
fn dt_over_the_cfl_limit_is_refused_with_a_dt_that_passes() {
    let (v, _, _) = small_tube(BETA);
    let n_steps = 300;
    let dt = dt_for_cfl(&v, 1.2 * CFL_LIMIT);
    let t_end = dt * n_steps as f64;
    let make = |dt: f64| {
        let n_steps = (t_end / dt).ceil() as usize;
        let p = sampled("p", dt, n_steps, |t| 1333.0 * sin2_pulse(t, 0.003));
        Problem::new(
            v.clone(),
            Condition::Pressure(p),
            Condition::NonReflecting,
            dt,
            n_steps,
            None,
        )
        .unwrap()
    };
    let e = error_of(simulate(&make(dt), 1));
    let Tg1dError::Cfl {
        cfl,
        limit,
        node,
        step,
        dt: dt_used,
        dt_max,
    } = e
    else {
        panic!("expected Cfl, got {e:?}")
    };
    assert_eq!((node, step), (0, 0));
    assert!((cfl / (1.2 * CFL_LIMIT) - 1.0).abs() < 1e-12 && limit == CFL_LIMIT && dt_used == dt);
    assert!(
        (dt_max / (dt * 0.9 / 1.2) - 1.0).abs() < 1e-12,
        "dt_max {dt_max}"
    );
    assert_says(
        &e,
        &[
            "CFL number 0.6928",
            "node 0",
            "step 0",
            "limit 0.5774",
            &format!("use dt <= {dt_max:e}"),
        ],
    );
    let tr = simulate(&make(dt_max), 1).unwrap();
    println!(
        "  with the suggested dt = {dt_max:e}: {} steps run",
        tr.t.len() - 1
    );
}

/// The Cfl error promises a `dt_max` "that would pass at that state"; the stepper reports the
/// first node over the limit (forward/mod.rs, `check_state` and `kernel_pass_impl`) and
/// `Setup::diagnose` computes `dt_max` from that node alone, so on a non-uniform mesh (or with a
/// non-uniform wave speed) the suggested dt can fail again further along the vessel.
#[test]
fn cfl_suggested_dt_passes_on_a_non_uniform_mesh() {
    // h = 0.02 on [0, 1], h = 0.01 on [1, 1.5]: the first node over the limit (node 0) is not the
    // worst one (the fine part, twice its CFL number)
    let z: Vec<f64> = (0..=50)
        .map(|i| 0.02 * i as f64)
        .chain((1..=50).map(|i| 1.0 + 0.01 * i as f64))
        .collect();
    let mesh = Mesh::from_nodes(z).unwrap();
    let n = mesh.n_nodes();
    let a0 = vec![A_REF; n];
    let b0 = Vessel::beta0_from_beta(&a0, RHO, BETA);
    let v = Vessel::builder(mesh, a0)
        .beta0(b0)
        .friction(KR)
        .density(RHO)
        .build()
        .unwrap();
    let c = rest_speed(&v)[0];
    let make = |dt: f64| {
        Problem::new(
            v.clone(),
            Condition::NonReflecting,
            Condition::NonReflecting,
            dt,
            5,
            None,
        )
        .unwrap()
    };
    let dt = 0.6 * 0.02 / c; // CFL 0.6 on the coarse part, 1.2 on the fine part
    let e = error_of(simulate(&make(dt), 1));
    let Tg1dError::Cfl { dt_max, .. } = e else {
        panic!("expected Cfl, got {e:?}")
    };
    println!(
        "  suggested dt_max = {dt_max:e}; the largest dt that passes is {:e}",
        CFL_LIMIT * 0.01 / c
    );
    let r = simulate(&make(dt_max), 1);
    if let Err(e2) = &r {
        println!("  with the suggested dt: {e2}");
    }
    assert!(
        r.is_ok(),
        "the dt suggested by the Cfl error does not pass at the same state"
    );
}

#[test]
fn pressure_below_minus_beta0_is_a_wall_law_error_at_the_right_end_and_step() {
    let (v, _, dt) = small_tube(BETA);
    let b0 = v.beta0()[0];
    let n_steps = 20;
    // outlet: the samples at t = k dt, bad from k = 5 on; step n uses t^{n+1}, so the first
    // bad datum is that of the step to t^5
    let bad_from = |k0: usize, value: f64| {
        move |t: f64| {
            if t > (k0 as f64 - 0.5) * dt {
                value
            } else {
                0.0
            }
        }
    };
    let out = sampled("p", dt, n_steps, bad_from(5, -2.0 * b0));
    let p = Problem::new(
        v.clone(),
        Condition::NonReflecting,
        Condition::Pressure(out),
        dt,
        n_steps,
        None,
    )
    .unwrap();
    let e = error_of(simulate(&p, 1));
    assert!(
        matches!(
            e,
            Tg1dError::WallLaw {
                place: "outlet",
                step: 5,
                ..
            }
        ),
        "{e:?}"
    );
    assert_says(
        &e,
        &[
            "pressure -5.8",
            "at outlet",
            "step 5",
            "wall law undefined",
            "<= 0",
            "beta0 = 2.9",
            "Pext - beta0",
            "check the units",
        ],
    );
    // inlet, exactly Pext - beta0 (base 0)
    let inl = sampled("p", dt, n_steps, bad_from(3, -b0));
    let p = Problem::new(
        v.clone(),
        Condition::Pressure(inl),
        Condition::NonReflecting,
        dt,
        n_steps,
        None,
    )
    .unwrap();
    let e = error_of(simulate(&p, 1));
    assert!(
        matches!(e, Tg1dError::WallLaw { place: "inlet", step: 3, base, .. } if base == 0.0),
        "{e:?}"
    );
    assert_says(&e, &["at inlet", "step 3"]);
    assert!(e.is_unstable_state());
}

#[test]
fn bad_boundary_samples_are_data_errors() {
    let e = error_of(Series::new(
        "inlet flux",
        vec![0.0, 2.0, 1.0],
        vec![0.0; 3],
        false,
    ));
    assert!(matches!(e, Tg1dError::Data { .. }));
    assert_says(
        &e,
        &[
            "inlet flux",
            "strictly increasing",
            "t[1] = 2 then t[2] = 1",
            "sort the samples",
        ],
    );
    let e = error_of(Series::new("q", vec![0.0, 1.0, 1.0], vec![0.0; 3], false));
    assert_says(&e, &["t[1] = 1 then t[2] = 1"]);
    let e = error_of(Series::new(
        "q",
        vec![0.0, 1.0, 2.0],
        vec![0.0, 1.0, f64::NAN],
        false,
    ));
    assert_says(
        &e,
        &["sample value 2", "t = 2", "NaN", "values must be finite"],
    );
    let e = error_of(Series::new(
        "q",
        vec![0.0, f64::NAN, 2.0],
        vec![0.0; 3],
        false,
    ));
    assert_says(&e, &["sample time 1", "NaN", "times must be finite"]);
    let e = error_of(Series::new("q", vec![0.0, 1.0, 2.0], vec![0.0; 2], false));
    assert_says(&e, &["3 sample times but 2 values", "one value per time"]);
    let e = error_of(Series::new("q", vec![0.0], vec![0.0], false));
    assert_says(&e, &["at least 2 samples", "got 1"]);

    // samples that do not cover the run
    let (v, _, dt) = small_tube(BETA);
    let n_steps = 100;
    let t_end = dt * n_steps as f64;
    let short = Series::new("q", vec![0.0, 0.5 * t_end], vec![0.0, 0.0], false).unwrap();
    let e = error_of(Problem::new(
        v.clone(),
        Condition::Flux(short.clone()),
        Condition::NonReflecting,
        dt,
        n_steps,
        None,
    ));
    assert!(matches!(e, Tg1dError::Data { .. }));
    assert_says(
        &e,
        &[
            "inlet flux",
            "samples cover t in",
            "the run needs values for t in",
            "shorten the run",
        ],
    );
    let late = Series::new("p", vec![3.0 * dt, t_end], vec![0.0, 0.0], false).unwrap();
    let e = error_of(Problem::new(
        v.clone(),
        Condition::NonReflecting,
        Condition::Pressure(late),
        dt,
        n_steps,
        None,
    ));
    assert_says(&e, &["outlet pressure", "samples cover t in"]);
    // the same short samples marked periodic are fine
    let periodic = short.with_periodic("inlet flux", true).unwrap();
    let p = Problem::new(
        v.clone(),
        Condition::Flux(periodic),
        Condition::NonReflecting,
        dt,
        n_steps,
        None,
    )
    .unwrap();
    simulate(&p, 10).unwrap();
    // a non-finite sample cannot get into a Series: its values are private and every way to
    // make one validates (new, with_values, deserialization), naming the sample
    let s = sampled("q", dt, n_steps, |_| 0.0);
    let mut v = s.v().to_vec();
    v[4] = f64::NAN;
    let e = error_of(s.with_values("inlet flux", v));
    assert!(
        matches!(&e, Tg1dError::Data { name, .. } if name == "inlet flux"),
        "{e:?}"
    );
    assert_says(&e, &["sample value 4", "NaN", "values must be finite"]);
}

#[test]
fn bad_meshes_vessels_and_problems_are_input_errors() {
    let input = |e: &Tg1dError| assert!(matches!(e, Tg1dError::Input { .. }), "{e:?}");
    // meshes
    let e = error_of(Mesh::uniform(0.0, -1.0, 10));
    input(&e);
    assert_says(&e, &["length", "must be a finite number > 0", "-1"]);
    let e = error_of(Mesh::uniform(0.0, 1.0, 1));
    assert_says(&e, &["n_elements", "at least 2 elements", "got 1"]);
    let e = error_of(Mesh::uniform(f64::NAN, 1.0, 10));
    assert_says(&e, &["start", "must be finite"]);
    let e = error_of(Mesh::from_nodes(vec![0.0, 0.5, 0.4, 1.0]));
    assert_says(
        &e,
        &[
            "nodes",
            "strictly increasing",
            "z[1] = 0.5 and z[2] = 0.4",
            "sort them",
        ],
    );
    let e = error_of(Mesh::from_nodes(vec![0.0, f64::INFINITY, 1.0]));
    assert_says(&e, &["node 1", "inf", "give finite coordinates"]);
    let e = error_of(Mesh::from_nodes(vec![0.0, 1.0]));
    assert_says(&e, &["at least 3 nodes", "got 2"]);

    // vessels
    let mesh = Mesh::uniform(0.0, 1.0, 10).unwrap();
    let a0 = vec![A_REF; 11];
    let b0 = Vessel::beta0_from_beta(&a0, RHO, BETA);
    let vessel =
        |a0: Vec<f64>, b0: Vec<f64>, beta1: f64, alpha: f64, kr: f64, rho: f64, pext: f64| {
            Vessel::builder(mesh.clone(), a0)
                .beta0(b0)
                .beta1(beta1)
                .alpha(alpha)
                .friction(kr)
                .density(rho)
                .external_pressure(pext)
                .build()
        };
    let e = error_of(vessel(vec![A_REF; 10], b0.clone(), 0.5, 1.0, KR, RHO, 0.0));
    input(&e);
    assert_says(
        &e,
        &[
            "area0",
            "has 10 values but the mesh has 11 nodes",
            "one value per node",
        ],
    );
    let e = error_of(vessel(a0.clone(), vec![1e5; 12], 0.5, 1.0, KR, RHO, 0.0));
    assert_says(&e, &["beta0", "has 12 values"]);
    let mut bad = b0.clone();
    bad[3] = -1.0;
    let e = error_of(vessel(a0.clone(), bad, 0.5, 1.0, KR, RHO, 0.0));
    assert_says(&e, &["beta0", "node 3", "must be finite and > 0"]);
    let mut bad = a0.clone();
    bad[2] = f64::NAN;
    let e = error_of(vessel(bad, b0.clone(), 0.5, 1.0, KR, RHO, 0.0));
    assert_says(&e, &["area0", "node 2", "NaN"]);
    for beta1 in [0.0, -0.5, f64::NAN] {
        let e = error_of(vessel(a0.clone(), b0.clone(), beta1, 1.0, KR, RHO, 0.0));
        assert_says(&e, &["beta1", "must be a finite number > 0"]);
    }
    let e = error_of(vessel(a0.clone(), b0.clone(), 0.5, 1.0, -0.1, RHO, 0.0));
    assert_says(&e, &["friction", "must be finite and >= 0", "-0.1"]);
    let e = error_of(vessel(a0.clone(), b0.clone(), 0.5, 0.0, KR, RHO, 0.0));
    assert_says(&e, &["alpha", "> 0"]);
    let e = error_of(vessel(a0.clone(), b0.clone(), 0.5, 1.0, KR, 0.0, 0.0));
    assert_says(&e, &["density", "> 0"]);
    let e = error_of(vessel(a0.clone(), b0.clone(), 0.5, 1.0, KR, RHO, f64::NAN));
    assert_says(&e, &["external_pressure", "must be finite"]);

    // problems
    let v = vessel(a0, b0, 0.5, 1.0, KR, RHO, 0.0).unwrap();
    let nr = || Condition::NonReflecting;
    for dt in [0.0, -1e-5, f64::NAN, f64::INFINITY] {
        let e = error_of(Problem::new(v.clone(), nr(), nr(), dt, 10, None));
        input(&e);
        assert_says(&e, &["`dt`", "must be a finite number > 0"]);
    }
    let e = error_of(Problem::new(v.clone(), nr(), nr(), 1e-6, 0, None));
    assert_says(&e, &["n_steps", "must be at least 1"]);
    let e = error_of(Problem::new(
        v.clone(),
        nr(),
        nr(),
        1e-6,
        10,
        Some((vec![A_REF; 3], vec![0.0; 11])),
    ));
    assert_says(
        &e,
        &["initial area", "has 3 values", "the mesh has 11 nodes"],
    );
    let p = Problem::new(v, nr(), nr(), 1e-6, 10, None).unwrap();
    let e = error_of(simulate(&p, 0));
    assert_says(&e, &["every", "at least 1"]);
}
