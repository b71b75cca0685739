#![allow(clippy::needless_range_loop)] // index loops mirror the per-node definitions

//! The periodic-state driver (docs/model.md §9, "The periodic state"): a bifurcation with
//! Windkessels converges; its state restarted for one more cycle changes by less than the
//! tolerance and is bitwise the cycle the driver would run next; the per-vessel diagnostics are
//! those computed by hand; a single vessel gives bitwise the results of the former
//! single-vessel driver; every misuse is a typed error.

use tg1d_core::forward::net::{simulate_network, NetTrajectory};
use tg1d_core::forward::periodic::{
    cycle_of, run_network_to_periodic, run_network_to_periodic_with, run_to_periodic,
    PeriodicOptions, PeriodicStatus, MMHG,
};
use tg1d_core::forward::simulate;
use tg1d_core::model::{Condition, Problem, Series, Vessel, Windkessel};
use tg1d_core::network::{Junction, JunctionPressure, NetProblem, Network};
use tg1d_core::{Mesh, Tg1dError};

const T: f64 = 0.8;
const DT: f64 = 1e-4;

fn vessel(len: f64, n_el: usize, a0: f64, b0: f64) -> Vessel {
    let z: Vec<f64> = (0..=n_el).map(|i| len * i as f64 / n_el as f64).collect();
    let n = z.len();
    let a: Vec<f64> = z.iter().map(|&x| a0 * (1.0 - 0.1 * x / len)).collect();
    Vessel::builder(Mesh::from_nodes(z).unwrap(), a)
        .beta0(vec![b0; n])
        .friction(0.8)
        .build()
        .unwrap()
}

/// One cycle of inflow, periodic: a systolic pulse over a mean flow (cm³/s).
fn inflow(period: f64, scale: f64) -> Condition {
    let t: Vec<f64> = (0..=80).map(|k| k as f64 * period / 80.0).collect();
    let q = t
        .iter()
        .map(|&t| {
            let s = if t < 0.3 * period / T {
                (std::f64::consts::PI * t / (0.3 * period / T)).sin()
            } else {
                0.0
            };
            scale * (5.0 + 20.0 * s * s)
        })
        .collect();
    Condition::Flux(Series::new("q", t, q, true).unwrap())
}

fn wk(r1: f64, c: f64, r2: f64) -> Condition {
    Condition::Windkessel(Windkessel::new(r1, c, r2, 0.0).unwrap())
}

/// A parent and two children with RCR outlets, from rest.
fn bifurcation() -> NetProblem {
    let s = |x: &str| x.to_string();
    let net = Network::new(
        vec![
            (s("p"), vessel(10.0, 20, 0.8, 1.5e6)),
            (s("c1"), vessel(8.0, 16, 0.45, 1.8e6)),
            (s("c2"), vessel(7.0, 15, 0.4, 2.0e6)),
        ],
        vec![Junction::new(
            &["p"],
            &["c1", "c2"],
            JunctionPressure::Total,
        )],
        vec![(s("p"), inflow(T, 1.0))],
        vec![
            (s("c1"), wk(2000.0, 3e-5, 3.0e4)),
            (s("c2"), wk(2200.0, 2.5e-5, 3.5e4)),
        ],
    )
    .unwrap();
    NetProblem::new(net, DT, 3 * 8000, None).unwrap()
}

fn opts(tol_mmhg: f64, max_cycles: usize) -> PeriodicOptions {
    PeriodicOptions {
        tol_mmhg: Some(tol_mmhg),
        max_cycles,
        ..PeriodicOptions::default()
    }
}

/// max over kept instants and nodes of |P_a - P_b| per vessel, by hand.
fn dp_max(p: &NetProblem, a: &NetTrajectory, b: &NetTrajectory) -> Vec<f64> {
    (0..p.network().len())
        .map(|v| {
            let ves = p.network().vessel(v);
            let (pa, pb) = (
                ves.pressure_rows(&a.area[v]).unwrap(),
                ves.pressure_rows(&b.area[v]).unwrap(),
            );
            pa.iter()
                .zip(&pb)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        })
        .collect()
}

#[test]
fn a_bifurcation_with_windkessels_reaches_the_periodic_state() {
    let p = bifurcation();
    assert_eq!(cycle_of(&p).unwrap(), (T, 8000));
    let mut seen = Vec::new();
    let run = run_network_to_periodic_with(&p, &opts(0.5, 40), &mut |c| {
        seen.push((c.cycle, c.dp_max_mmhg, c.converged));
        true
    })
    .unwrap();
    let r = &run.report;
    println!("{}", r.table(None));
    assert_eq!(r.status, PeriodicStatus::Converged);
    assert!(r.cycles >= 3 && r.cycles < 40, "{} cycles", r.cycles);
    assert_eq!(r.steps_per_cycle, 8000);
    assert_eq!(r.every, 80);
    assert_eq!(run.last.t.len(), 101);
    // one progress call per cycle, the last one converged
    assert_eq!(seen.len(), r.cycles);
    assert!(seen.iter().enumerate().all(|(k, s)| s.0 == k + 1));
    assert!(seen[0].1.is_nan() && seen.last().unwrap().2);
    // the changes contract from cycle to cycle (past the first two)
    for v in &r.vessels {
        let d: Vec<f64> = v.history.iter().map(|h| h.dp_max).collect();
        for w in d[1..].windows(2) {
            assert!(w[1] < w[0], "{}: {d:?}", v.name);
        }
        assert!(v.met_at.is_some() && v.last().dp_max < 0.5 * MMHG);
        assert!(v.last().dp_rms_mid <= v.last().dp_max);
        assert!(v.rate.unwrap() < 1.0);
    }
    // the mean pressure of the periodic state is about Q_mean R (R2 of both outlets in parallel)
    let pr = p
        .network()
        .vessel(0)
        .pressure_rows(&run.last.area[0])
        .unwrap();
    let n = run.last.n_nodes[0];
    let mean: f64 =
        (0..run.last.t.len() - 1).map(|k| pr[k * n]).sum::<f64>() / (run.last.t.len() - 1) as f64;
    // mean inflow 5 + 20 (0.3 / 2) / 0.8, the outlets' R1 + R2 in parallel
    let q_mean = 5.0 + 20.0 * 0.15 / T;
    let want = q_mean / (1.0 / 32000.0 + 1.0 / 37200.0);
    assert!(
        (mean - want).abs() < 0.15 * want,
        "mean inlet pressure {mean} against {want}"
    );
}

#[test]
fn the_periodic_state_restarted_changes_by_less_than_the_tolerance() {
    let p = bifurcation();
    let tol = 0.5;
    let run = run_network_to_periodic(&p, &opts(tol, 40)).unwrap();
    assert!(run.report.converged());
    let next = run.next_problem();
    assert_eq!(next.n_steps(), 8000);
    let tr = simulate_network(&next, run.report.every).unwrap();
    let d = dp_max(&p, &tr, &run.last);
    for (v, d) in d.iter().enumerate() {
        assert!(*d < tol * MMHG, "vessel {v}: {} mmHg", d / MMHG);
    }
    // and it is bitwise the cycle the driver runs next
    let more = run_network_to_periodic(
        &p,
        &PeriodicOptions {
            tol_mmhg: Some(1e-9),
            max_cycles: run.report.cycles + 1,
            ..PeriodicOptions::default()
        },
    )
    .unwrap();
    assert_eq!(more.report.status, PeriodicStatus::MaxCycles);
    for v in 0..3 {
        assert_eq!(more.last.area[v], tr.area[v]);
        assert_eq!(more.last.flux[v], tr.flux[v]);
    }
}

/// Two separate vessels in one network (a network may have several parts, each with its
/// conditions): "fast" drains into a Windkessel of a short time constant, "slow" into one of
/// ten cycles; a third, "still", has no inflow at all. The diagnostics must say that "slow"
/// converges last, and every number must be the one computed by hand from the cycles.
#[test]
fn per_vessel_diagnostics_are_those_computed_by_hand() {
    let s = |x: &str| x.to_string();
    let net = Network::new(
        vec![
            (s("fast"), vessel(6.0, 12, 0.5, 1.5e6)),
            (s("slow"), vessel(6.0, 12, 0.5, 1.5e6)),
            (s("still"), vessel(5.0, 10, 0.4, 1.5e6)),
        ],
        vec![],
        vec![
            (s("fast"), inflow(T, 0.5)),
            (s("slow"), inflow(T, 0.5)),
            (s("still"), inflow(T, 0.0)),
        ],
        vec![
            (s("fast"), wk(1500.0, 2e-6, 3e4)),
            (s("slow"), wk(1500.0, 2.7e-4, 3e4)),
            (s("still"), wk(1500.0, 1e-5, 3e4)),
        ],
    )
    .unwrap();
    let p = NetProblem::new(net, DT, 8000, None).unwrap();
    let o = PeriodicOptions {
        tol_mmhg: Some(2.0),
        rtol: None,
        max_cycles: 4,
        every: Some(100),
        require_converged: false,
        anderson: 0,
    };
    let run = run_network_to_periodic(&p, &o).unwrap();
    let r = &run.report;
    assert_eq!(r.status, PeriodicStatus::MaxCycles);
    assert_eq!(r.cycles, 4);
    // the cycles by hand
    let mut q = p.clone();
    let mut trs = Vec::new();
    for _ in 0..4 {
        let tr = simulate_network(&q, 100).unwrap();
        let k = tr.t.len() - 1;
        q = q
            .with_initial(Some(
                (0..3)
                    .map(|v| {
                        let n = tr.n_nodes[v];
                        (tr.area[v][k * n..].to_vec(), tr.flux[v][k * n..].to_vec())
                    })
                    .collect(),
            ))
            .unwrap();
        trs.push(tr);
    }
    for c in 1..4 {
        let d = dp_max(&p, &trs[c], &trs[c - 1]);
        for v in 0..3 {
            let h = &r.vessels[v].history[c];
            assert_eq!(h.dp_max, d[v], "cycle {} vessel {v}", c + 1);
            assert_eq!(h.ratio, d[v] / (2.0 * MMHG));
            // the place of the maximum holds it
            let ves = p.network().vessel(v);
            let n = ves.mesh().n_nodes();
            let row = trs[c].t.iter().position(|&t| t == h.dp_t).unwrap();
            let pa = ves.pressure_rows(&trs[c].area[v]).unwrap();
            let pb = ves.pressure_rows(&trs[c - 1].area[v]).unwrap();
            let i = row * n + h.dp_node;
            assert_eq!((pa[i] - pb[i]).abs(), h.dp_max);
            assert_eq!(h.dp_z, ves.mesh().z()[h.dp_node]);
            // openBF's measure at the middle node
            let m = n / 2;
            let rows = trs[c].t.len();
            let s2: f64 = (0..rows)
                .map(|k| (pa[k * n + m] - pb[k * n + m]).powi(2))
                .sum();
            assert_eq!(h.dp_rms_mid, (s2 / rows as f64).sqrt());
        }
    }
    assert!(r.vessels.iter().all(|v| v.history[0].dp_max.is_nan()));
    let names = |i: usize| r.vessels[i].name.as_str();
    // "still" never moves: it passes from the second cycle on, exactly
    assert_eq!(r.vessels[2].met_at, Some(2));
    assert!(r.vessels[2].last().dp_max < 1e-9 * MMHG);
    assert_eq!(r.vessels[2].cycles_to_go, Some(0));
    // "fast" has converged, "slow" has not and is the limiting, the slowest vessel
    assert!(r.vessels[0].met_at.is_some(), "{}", r.table(None));
    assert_eq!(r.vessels[1].met_at, None);
    assert_eq!(names(r.limiting()), "slow");
    assert_eq!(names(r.slowest()), "slow");
    let slow = &r.vessels[1];
    let rate = slow.rate.unwrap();
    assert_eq!(rate, slow.history[3].ratio / slow.history[2].ratio);
    assert!(rate > 0.5 && rate < 1.0, "{rate}");
    let togo = slow.cycles_to_go.unwrap();
    assert!(slow.last().ratio * rate.powi(togo as i32) < 1.0);
    assert!(slow.last().ratio * rate.powi(togo as i32 - 1) >= 1.0);
    // the table: worst first, every vessel, and a limit
    let t = r.table(None);
    let (a, b, c) = (
        t.find("\nslow").unwrap(),
        t.find("\nfast").unwrap(),
        t.find("\nstill").unwrap(),
    );
    assert!(a < b && b < c, "{t}");
    assert!(r.table(Some(1)).contains("... 2 more vessels"));
    assert!(r.message().contains("'slow'"), "{}", r.message());
    // the same run asked to converge is a typed error naming that vessel
    let e = run_network_to_periodic(
        &p,
        &PeriodicOptions {
            require_converged: true,
            ..o
        },
    )
    .unwrap_err();
    match &e {
        Tg1dError::NotPeriodic {
            cycles,
            vessel,
            change,
            tol,
            ..
        } => {
            assert_eq!((*cycles, vessel.as_str(), *tol), (4, "slow", 2.0));
            assert_eq!(*change, slow.last().dp_max / MMHG);
        }
        e => panic!("{e}"),
    }
    assert!(!e.is_unstable_state());
    let msg = e.to_string();
    assert!(
        msg.contains("max_cycles") && msg.contains("more cycles"),
        "{msg}"
    );
}

/// The single-vessel driver as it was before networks (a copy of its loop): the results of the
/// network driver on the network of one vessel must be bitwise these.
fn old_driver(
    problem: &Problem,
    tol: f64,
    max_cycles: usize,
    every: usize,
) -> (usize, Vec<f64>, bool, Vec<f64>, Vec<f64>, Problem) {
    let mut p = problem.clone();
    let n = p.vessel().mesh().n_nodes();
    let mut changes = Vec::new();
    for cycle in 1..=max_cycles {
        let tr = simulate(&p, every).unwrap();
        let k = tr.t.len() - 1;
        let (a1, q1) = (&tr.area[k * n..(k + 1) * n], &tr.flux[k * n..(k + 1) * n]);
        let (a0, q0) = p.initial_state();
        let qmax = tr
            .flux
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(1e-300);
        let mut ch = 0.0f64;
        for i in 0..n {
            ch = ch
                .max((a1[i] - a0[i]).abs() / p.vessel().a0()[i])
                .max((q1[i] - q0[i]).abs() / qmax);
        }
        changes.push(ch);
        if ch < tol || cycle == max_cycles {
            return (cycle, changes, ch < tol, tr.area, tr.flux, p);
        }
        p = p.with_initial(Some((a1.to_vec(), q1.to_vec()))).unwrap();
    }
    unreachable!()
}

fn single(n_steps: usize) -> Problem {
    let dt = T / n_steps as f64;
    let v = vessel(12.0, 30, 0.7, 1.5e6);
    let Condition::Flux(s) = inflow(T, 1.0) else {
        unreachable!()
    };
    // the samples on the steps, as the Boileau cases have them
    let t: Vec<f64> = (0..=n_steps).map(|k| k as f64 * dt).collect();
    let mut q: Vec<f64> = t
        .iter()
        .map(|&x| {
            let (k, w) = s.weights(x).unwrap();
            (1.0 - w) * s.v()[k] + w * s.v()[k + 1]
        })
        .collect();
    q[n_steps] = q[0];
    let inlet = Condition::Flux(Series::new("inflow", t, q, true).unwrap());
    Problem::new(v, inlet, wk(2000.0, 4e-5, 2.5e4), dt, n_steps, None).unwrap()
}

#[test]
fn a_single_vessel_gives_bitwise_the_former_driver() {
    let p = single(8000);
    for (tol, every) in [(1e-3, 80), (1e-4, 8000), (1e-2, 1)] {
        let (cycles, changes, conv, area, flux, last_p) = old_driver(&p, tol, 30, every);
        let run = run_to_periodic(
            &p,
            &PeriodicOptions {
                tol_mmhg: None,
                rtol: Some(tol),
                max_cycles: 30,
                every: Some(every),
                require_converged: false,
                anderson: 0,
            },
        )
        .unwrap();
        assert!(conv, "tol {tol}: {changes:?}");
        assert_eq!(run.cycles, cycles);
        assert_eq!(run.converged, conv);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&run.changes), bits(&changes));
        assert_eq!(bits(&run.last.area), bits(&area));
        assert_eq!(bits(&run.last.flux), bits(&flux));
        assert_eq!(run.problem, last_p);
        assert_eq!(run.report.vessels.len(), 1);
        assert_eq!(run.report.vessels[0].name, "vessel");
    }
}

#[test]
fn a_restart_from_the_returned_state_is_the_next_cycle_for_every_kind_of_end() {
    // non-reflecting and reflection ends measure from the problem's initial state: the state the
    // driver returns must reproduce its next cycle all the same
    for outlet in [
        Condition::NonReflecting,
        Condition::Reflection(0.4),
        wk(2000.0, 4e-5, 2.5e4),
    ] {
        let p = single(4000);
        let p = p
            .clone()
            .with_conditions(p.inlet().clone(), outlet.clone())
            .unwrap();
        let o = |m| PeriodicOptions {
            tol_mmhg: Some(1e-12),
            max_cycles: m,
            every: Some(40),
            ..PeriodicOptions::default()
        };
        let three = run_network_to_periodic(&NetProblem::from_problem(&p).unwrap(), &o(3)).unwrap();
        let four = run_to_periodic(&p, &o(4)).unwrap();
        let tr = simulate_network(&three.next_problem(), 40).unwrap();
        assert_eq!(four.last.area, tr.area[0], "{outlet:?}");
        assert_eq!(four.last.flux, tr.flux[0], "{outlet:?}");
    }
}

#[test]
fn a_callback_can_stop_the_run() {
    let p = bifurcation();
    let mut calls = 0;
    let run = run_network_to_periodic_with(&p, &opts(0.01, 40), &mut |c| {
        calls += 1;
        c.cycle < 2
    })
    .unwrap();
    assert_eq!((calls, run.report.cycles), (2, 2));
    assert_eq!(run.report.status, PeriodicStatus::Stopped);
    assert!(run.report.message().contains("stopped"));
}

fn says(e: Tg1dError, words: &[&str]) {
    let m = e.to_string();
    for w in words {
        assert!(m.contains(w), "{m:?} lacks {w:?}");
    }
}

#[test]
fn misuse_and_failures_are_typed_errors() {
    let p = bifurcation();
    let run = |p: &NetProblem, o: &PeriodicOptions| run_network_to_periodic(p, o).unwrap_err();
    let o = PeriodicOptions::default();
    says(
        run(&p, &PeriodicOptions { max_cycles: 0, ..o }),
        &["max_cycles", "at least 1"],
    );
    says(
        run(
            &p,
            &PeriodicOptions {
                tol_mmhg: None,
                rtol: None,
                ..o
            },
        ),
        &["tol_mmhg, rtol", "both None"],
    );
    says(
        run(
            &p,
            &PeriodicOptions {
                tol_mmhg: Some(-1.0),
                ..o
            },
        ),
        &["tol_mmhg", "> 0"],
    );
    says(
        run(
            &p,
            &PeriodicOptions {
                rtol: Some(f64::NAN),
                ..o
            },
        ),
        &["rtol", "> 0"],
    );
    says(
        run(
            &p,
            &PeriodicOptions {
                every: Some(0),
                ..o
            },
        ),
        &["every", "at least 1"],
    );
    // a non-periodic inlet
    let mut q = p.clone();
    let spec = q.network().spec().clone();
    let np = |spec: tg1d_core::network::NetworkSpec, dt: f64| {
        NetProblem::new(
            Network::new(spec.vessels, spec.junctions, spec.inlets, spec.outlets).unwrap(),
            dt,
            100,
            None,
        )
        .unwrap()
    };
    let mut s2 = spec.clone();
    let Condition::Flux(series) = s2.inlets[0].1.clone() else {
        unreachable!()
    };
    let series = series.with_periodic("inlet", false).unwrap();
    s2.inlets[0].1 = Condition::Flux(series.clone());
    q = np(s2, DT);
    says(
        run(&q, &o),
        &[
            "vessel 'p' start (z = 0) flux",
            "not periodic",
            "periodic=True",
        ],
    );
    // two periodic conditions of different periods
    let mut s3 = spec.clone();
    s3.outlets[1].1 = Condition::Pressure(
        Series::new("p", vec![0.0, 0.5, 1.0], vec![0.0, 100.0, 0.0], true).unwrap(),
    );
    says(
        run(&np(s3, DT), &o),
        &["vessel 'c2' end (z = L) pressure", "period 1 s", "0.8 s"],
    );
    // nothing sets the cycle
    let mut s4 = spec.clone();
    s4.inlets = vec![("p".into(), Condition::NonReflecting)];
    says(run(&np(s4, DT), &o), &["no periodic samples"]);
    // a cycle that is no whole number of steps
    says(
        run(&np(spec.clone(), 3e-4), &o),
        &["dt", "not a whole number", "T/2667"],
    );
    // a state error inside a cycle names the cycle (and its own place), and stays a state error
    let mut s5 = spec;
    s5.inlets[0].1 = inflow(T, 200.0);
    let mut done = 0;
    let e = run_network_to_periodic_with(&np(s5, DT), &o, &mut |_| {
        done += 1;
        true
    })
    .unwrap_err();
    assert!(e.is_unstable_state(), "{e}");
    match &e {
        Tg1dError::InCycle { cycle, source } => {
            // the cycle that failed: the one after the last completed
            assert_eq!(*cycle, done + 1);
            assert!(
                matches!(
                    **source,
                    Tg1dError::InVessel { .. } | Tg1dError::Junction { .. }
                ),
                "{source}"
            );
        }
        e => panic!("{e}"),
    }
    says(
        e,
        &[
            &format!("cycle {} of the run to the periodic state", done + 1),
            "step",
        ],
    );
    // a single vessel names its ends as the single-vessel problem does
    let mut sp = single(800);
    let Condition::Flux(s) = sp.inlet().clone() else {
        unreachable!()
    };
    let s = s.with_periodic("inlet", false).unwrap();
    sp = sp
        .clone()
        .with_conditions(Condition::Flux(s), sp.outlet().clone())
        .unwrap();
    says(
        run_to_periodic(&sp, &o).unwrap_err(),
        &["invalid input `inlet flux`", "not periodic"],
    );
}

// ---------------------------------------------------------------------------------------------
// the periodic restart of the network estimator (`EstimateOptions::restart_every`)

/// Data from the periodic state (the truth's cycle after it settled), two Windkessel R2 from
/// 1.3 times the truth, a model started from rest. Without restarts the estimate is biased by
/// the start's transient. Restarted every iteration (each run starts from the end of the last
/// accepted run), with the misfit on the last of two cycles, the start follows the periodic
/// state of the current parameters and the estimate comes back near the truth; with one
/// cycle per run the coupled iteration of start and estimate is slower (docs/model.md §9,
/// "Estimation from the periodic state").
#[test]
fn the_periodic_restart_removes_the_bias_of_a_start_from_rest() {
    use tg1d_core::observe::Observations;
    use tg1d_core::optim::{estimate_network, EstimateOptions, NetBounds};
    use tg1d_core::params::{NetParam, NetParamSet};
    let spc = 8000;
    let cycle = bifurcation().with_n_steps(spc).unwrap();
    let net = cycle.network();
    let params: Vec<NetParam> = ["c1.r2", "c2.r2"]
        .iter()
        .map(|n| NetParam::parse(net, n).unwrap())
        .collect();
    let set = NetParamSet::new(&cycle, &params).unwrap();
    let truth_x = set.get(&cycle).unwrap();
    // the truth's periodic cycle
    let settled = run_network_to_periodic(&cycle, &opts(1e-4, 200)).unwrap();
    assert!(settled.report.converged());
    let every = 80;
    let tr = simulate_network(&settled.next_problem(), every).unwrap();
    // flux at two nodes of every vessel over the cycle, at times shifted by `shift` periods
    let data = |shift: usize| -> Vec<(usize, Observations)> {
        (0..net.len())
            .map(|v| {
                let m = net.vessel(v).mesh();
                let nodes = [m.n_nodes() / 3, 2 * m.n_nodes() / 3];
                let zs = nodes.iter().map(|&i| m.z()[i]).collect();
                let n = tr.n_nodes[v];
                let t: Vec<f64> = tr.t[1..].iter().map(|t| t + shift as f64 * T).collect();
                let fl = &tr.flux[v];
                let flux: Vec<f64> = (1..tr.t.len())
                    .flat_map(|k| nodes.iter().map(move |&i| fl[k * n + i]))
                    .collect();
                let m2 = flux.len();
                let o = Observations::new(
                    zs,
                    t,
                    vec![f64::NAN; m2],
                    flux,
                    vec![0.0; m2],
                    vec![1.0; m2],
                )
                .unwrap();
                (v, o)
            })
            .collect()
    };
    let bounds: Vec<NetBounds> = params
        .iter()
        .zip(&truth_x)
        .map(|(q, t)| NetBounds {
            param: q.clone(),
            lo: vec![0.3 * t],
            hi: vec![3.0 * t],
        })
        .collect();
    let x0: Vec<f64> = truth_x.iter().map(|t| 1.3 * t).collect();
    let err = |x: &[f64]| {
        x.iter()
            .zip(&truth_x)
            .map(|(a, b)| ((a - b) / b).abs())
            .fold(0.0f64, f64::max)
    };
    let run = |cycles: usize, restart_every: usize, start: Option<Vec<(Vec<f64>, Vec<f64>)>>| {
        let d = data(cycles - 1);
        let o: Vec<(usize, &Observations)> = d.iter().map(|(v, o)| (*v, o)).collect();
        let p = cycle
            .clone()
            .with_n_steps(cycles * spc)
            .unwrap()
            .with_initial(start.clone())
            .unwrap();
        let opts = EstimateOptions {
            max_iter: 100,
            restart_every,
            ..EstimateOptions::default()
        };
        let r = estimate_network(&p, &o, &bounds, Some(x0.clone()), &opts, None).unwrap();
        println!(
            "{cycles} cycles, restart every {restart_every}, from a given start {}: x {:?}, error {:.2e}, J {:.2e}, {} iterations, {} restarts, {} runs, {}",
            start.is_some(),
            r.x,
            err(&r.x),
            r.fun,
            r.nit,
            r.restarts,
            r.nfev,
            r.message
        );
        let j = tg1d_core::adjoint::misfit_network(&r.problem, &o)
            .unwrap()
            .j;
        (r, j)
    };
    let (plain, _) = run(2, 0, None);
    let (one, _) = run(1, 1, None);
    let (restarted, j) = run(2, 1, None);
    assert_eq!(plain.restarts, 0);
    assert!(plain.problem.initial().is_none());
    assert!(restarted.restarts > 50, "{}", restarted.restarts);
    // the estimate's problem carries the start its last runs used: J is reproduced
    assert!(restarted.problem.initial().is_some());
    assert_eq!(j.to_bits(), restarted.fun.to_bits());
    // the restarts remove the start's bias but for its last hundredth (measured: 0.60 without,
    // 3.2e-3 with, stopped by gtol after 100 iterations; docs/model.md §9)
    assert!(
        err(&restarted.x) < err(&plain.x) / 100.0,
        "restarted {:?}, plain {:?}",
        restarted.x,
        plain.x
    );
    // one cycle per run: the coupled iteration of start and estimate is slower (8.0e-2 after
    // 100 iterations, 3.0e-2 after 200)
    assert!(err(&one.x) > 5.0 * err(&restarted.x));
    // estimation on the periodic state (EstimateOptions::periodic): one cycle per run from the
    // periodic state of its own parameters, the gradient through it. The data's own state is
    // periodic to 1e-4 mmHg only: that is the floor of the error
    let d = data(0);
    let o: Vec<(usize, &Observations)> = d.iter().map(|(v, o)| (*v, o)).collect();
    let per = estimate_network(
        &cycle,
        &o,
        &bounds,
        Some(x0.clone()),
        &EstimateOptions {
            periodic: true,
            ..EstimateOptions::default()
        },
        None,
    )
    .unwrap();
    println!(
        "periodic: x {:?}, error {:.2e}, J {:.2e}, {} iterations, {} runs, {} gradients, {} cycles, {} sweeps, {}",
        per.x,
        err(&per.x),
        per.fun,
        per.nit,
        per.nfev,
        per.njev,
        per.periodic_cycles,
        per.periodic_sweeps,
        per.message
    );
    assert!(per.success, "{}", per.message);
    assert!(err(&per.x) < err(&restarted.x) / 100.0);
}

/// Anderson acceleration (docs/model.md §9, "Anderson acceleration"): to a tight tolerance the
/// bifurcation's periodic state comes in far fewer cycles; it is the plain iteration's periodic
/// state (within what the tolerances allow) and restarted it changes by less than the
/// tolerance; a mixed cycle is flagged and never ends the run (the last cycle continues the one
/// before); the run is deterministic; too large a memory is refused by name.
#[test]
fn anderson_reaches_the_same_periodic_state_in_fewer_cycles() {
    let p = bifurcation();
    let tol = 1e-5; // mmHg
    let o = |m| PeriodicOptions {
        tol_mmhg: Some(tol),
        max_cycles: 200,
        every: Some(100),
        anderson: m,
        ..PeriodicOptions::default()
    };
    let plain = run_network_to_periodic(&p, &o(0)).unwrap();
    let fast = run_network_to_periodic(&p, &o(3)).unwrap();
    assert!(plain.report.converged() && fast.report.converged());
    let (cp, ca) = (plain.report.cycles, fast.report.cycles);
    assert!(
        2 * ca <= cp,
        "Anderson {ca} cycles against {cp} plain: not the acceleration expected"
    );
    assert_eq!(fast.report.fallbacks, 0);
    // the last cycle continues the one before, an earlier one was mixed
    let h = &fast.report.vessels[0].history;
    assert!(!h[h.len() - 1].accelerated);
    assert!(h.iter().any(|c| c.accelerated));
    // one periodic state: the two runs' waveforms differ by about the tolerances at most
    let d = dp_max(&p, &plain.last, &fast.last);
    for (v, d) in d.iter().enumerate() {
        assert!(
            *d < 10.0 * tol * MMHG,
            "vessel {v}: {} mmHg apart",
            d / MMHG
        );
    }
    // restarted: one more cycle changes by less than the tolerance
    let tr = simulate_network(&fast.next_problem(), 100).unwrap();
    for (v, d) in dp_max(&p, &tr, &fast.last).iter().enumerate() {
        assert!(*d < tol * MMHG, "vessel {v}: {} mmHg", d / MMHG);
    }
    // deterministic
    let again = run_network_to_periodic(&p, &o(3)).unwrap();
    assert_eq!(again.report.cycles, ca);
    for v in 0..3 {
        assert_eq!(again.last.area[v], fast.last.area[v]);
        assert_eq!(again.last.flux[v], fast.last.flux[v]);
    }
    // anderson = 0 is the plain driver, bitwise
    let default = run_network_to_periodic(
        &p,
        &PeriodicOptions {
            tol_mmhg: Some(tol),
            max_cycles: 200,
            every: Some(100),
            ..PeriodicOptions::default()
        },
    )
    .unwrap();
    assert_eq!(default.report.cycles, cp);
    assert_eq!(default.last.area[1], plain.last.area[1]);
    let e = run_network_to_periodic(&p, &o(21)).unwrap_err();
    says(e, &["anderson", "at most 20"]);
}

// ---------------------------------------------------------------------------------------------
// the gradient through the periodic state (docs/model.md §9)

use tg1d_core::adjoint::periodic::{gradient_network_periodic, PeriodicGradientOptions};
use tg1d_core::adjoint::{gradient_network, misfit_network};
use tg1d_core::params::{NetParam, NetParamSet};
use tg1d_tests::builders::net_obs;
use tg1d_tests::perturb::refs;

/// The bifurcation's cycle and the parameters of the tests through the periodic state: one
/// outlet's R2, the other's C, a stiffness factor of all three vessels.
fn windkessel_params() -> (NetProblem, Vec<NetParam>, NetParamSet) {
    let base = bifurcation().with_n_steps(8000).unwrap();
    let net = base.network().clone();
    let named = |n: &str| NetParam::parse(&net, n).unwrap();
    let params = vec![
        named("c1.r2"),
        named("c2.c"),
        NetParam::factor(&net, "stiffness", &["p.beta0", "c1.beta0", "c2.beta0"]).unwrap(),
    ];
    let set = NetParamSet::new(&base, &params).unwrap();
    (base, params, set)
}

/// One cycle from the periodic state of `p`'s parameters, near round-off (start-state change
/// below 1e-11 relative; the iteration stalls at about 1e-12).
fn periodic_cycle(p: &NetProblem) -> NetProblem {
    let run = run_network_to_periodic(
        p,
        &PeriodicOptions {
            tol_mmhg: None,
            rtol: Some(1e-11),
            max_cycles: 300,
            every: Some(8000),
            anderson: 5,
            ..PeriodicOptions::default()
        },
    )
    .unwrap();
    assert!(run.report.converged(), "{}", run.report.message());
    run.next_problem()
}

/// `J(theta)` of one cycle from the periodic state of theta, differentiated through that state
/// (implicit function theorem, Anderson-mixed adjoint sweeps) against fourth-order central
/// differences of the same function, each difference point with its own periodic state; the
/// one-cycle gradient (the start state held fixed) is measurably wrong, which is why the
/// periodic one exists; plain sweeps converge to the same gradient, in more sweeps.
#[test]
fn the_gradient_through_the_periodic_state_matches_central_differences() {
    let (base, _, set) = windkessel_params();
    let p = periodic_cycle(&base);
    let obs = net_obs(&p);
    let o = refs(&obs);
    let x0 = set.get(&p).unwrap();
    let opts = PeriodicGradientOptions {
        rtol: 1e-12,
        ..PeriodicGradientOptions::default()
    };
    let pg = gradient_network_periodic(&p, &o, None, None, &opts).unwrap();
    assert!(pg.converged, "residuals {:?}", pg.residuals);
    let g = set.pullback(&p, &pg.grads).unwrap();
    let (_, g1, _) = gradient_network(&p, &o, None).unwrap();
    let g_one = set.pullback(&p, &g1).unwrap();
    let jp = |x: &[f64]| {
        let q = periodic_cycle(&set.apply(&p, x).unwrap());
        misfit_network(&q, &o).unwrap().j
    };
    let mut one_cycle_worst = 0.0f64;
    for j in 0..x0.len() {
        let h = 1e-3 * x0[j].abs();
        let at = |s: f64| {
            let mut x = x0.clone();
            x[j] += s * h;
            jp(&x)
        };
        let fd = (8.0 * (at(1.0) - at(-1.0)) - (at(2.0) - at(-2.0))) / (12.0 * h);
        let rel = (g[j] - fd).abs() / fd.abs();
        let rel1 = (g_one[j] - fd).abs() / fd.abs();
        println!(
            "theta[{j}]: periodic {:+.9e}, central differences {fd:+.9e} (rel {rel:.1e}); one cycle {:+.6e} (rel {rel1:.1e})",
            g[j], g_one[j]
        );
        assert!(rel <= 1e-6, "theta[{j}]: {} against {fd}", g[j]);
        one_cycle_worst = one_cycle_worst.max(rel1);
    }
    assert!(
        one_cycle_worst > 1e-2,
        "the start state's dependence changes the gradient by {one_cycle_worst:.1e} only"
    );
    // plain sweeps: the same gradient, in more sweeps
    let plain = gradient_network_periodic(
        &p,
        &o,
        None,
        None,
        &PeriodicGradientOptions {
            anderson: 0,
            max_sweeps: 300,
            ..opts
        },
    )
    .unwrap();
    assert!(plain.converged);
    let gp = set.pullback(&p, &plain.grads).unwrap();
    for j in 0..x0.len() {
        assert!((gp[j] - g[j]).abs() <= 1e-9 * g[j].abs(), "theta[{j}]");
    }
    println!("sweeps: Anderson {}, plain {}", pg.sweeps, plain.sweeps);
    assert!(
        2 * pg.sweeps <= plain.sweeps,
        "{} against {}",
        pg.sweeps,
        plain.sweeps
    );
}

/// Estimation on the periodic state (`EstimateOptions::periodic`): a twin whose data are a cycle
/// of the truth's periodic state (flux at five sites of every vessel, noise-free) comes back to
/// 1e-6 from a start 20–40 % off, every run from the periodic state of its own parameters, with
/// the gradient through it, by L-BFGS and, in fewer iterations, by Gauss–Newton (its Jacobian
/// through the periodic state); the counts are reported; the misuses are refused by name.
#[test]
fn estimation_on_the_periodic_state_recovers_a_windkessel_twin() {
    use tg1d_core::optim::{estimate_network, EstimateOptions, Method, NetBounds};
    use tg1d_tests::builders::flux_data;
    let (base, params, set) = windkessel_params();
    let truth_x = set.get(&base).unwrap();
    let truth = periodic_cycle(&base);
    let data = flux_data(&truth, &net_obs(&truth));
    let o = refs(&data);
    let start: Vec<f64> = truth_x
        .iter()
        .zip([1.3, 0.7, 1.2])
        .map(|(x, f)| x * f)
        .collect();
    let bounds: Vec<NetBounds> = params
        .iter()
        .zip(&truth_x)
        .map(|(q, x)| NetBounds {
            param: q.clone(),
            lo: vec![0.3 * x],
            hi: vec![3.0 * x],
        })
        .collect();
    // the estimation starts from rest at the start's parameters
    let p0 = set.apply(&base, &start).unwrap();
    let opts = EstimateOptions {
        periodic: true,
        log_scale: true,
        ..EstimateOptions::default()
    };
    let res = estimate_network(&p0, &o, &bounds, None, &opts, None).unwrap();
    // (the factor multiplies the start problem's stiffness: the truth is 1 / 1.2 of it)
    let truth_x = [truth_x[0], truth_x[1], 1.0 / 1.2];
    println!(
        "periodic twin: x/truth - 1 = {:?}, J {:.2e} -> {:.2e}, {} iterations, {} runs, {} gradients, {} cycles, {} sweeps, {}",
        res.x.iter().zip(&truth_x).map(|(x, t)| x / t - 1.0).collect::<Vec<_>>(),
        res.history[0],
        res.fun,
        res.nit,
        res.nfev,
        res.njev,
        res.periodic_cycles,
        res.periodic_sweeps,
        res.message
    );
    assert!(res.success, "{}", res.message);
    for (x, t) in res.x.iter().zip(&truth_x) {
        assert!(
            (x / t - 1.0).abs() < 1e-6,
            "{:?} against {truth_x:?}",
            res.x
        );
    }
    assert!(res.periodic_cycles >= res.nfev && res.periodic_sweeps >= res.njev);
    // Gauss–Newton on the periodic state: the Jacobian's columns through the periodic state too
    let gn = estimate_network(
        &p0,
        &o,
        &bounds,
        None,
        &EstimateOptions {
            method: Method::GaussNewton,
            ..opts.clone()
        },
        None,
    )
    .unwrap();
    println!(
        "periodic twin, Gauss-Newton: x/truth - 1 = {:?}, J {:.2e}, {} iterations, {} runs, {} cycles, {} sweeps, {}",
        gn.x.iter().zip(&truth_x).map(|(x, t)| x / t - 1.0).collect::<Vec<_>>(),
        gn.fun,
        gn.nit,
        gn.nfev,
        gn.periodic_cycles,
        gn.periodic_sweeps,
        gn.message
    );
    assert!(gn.success, "{}", gn.message);
    for (x, t) in gn.x.iter().zip(&truth_x) {
        assert!((x / t - 1.0).abs() < 1e-6, "{:?} against {truth_x:?}", gn.x);
    }
    assert!(gn.nit < res.nit, "{} against {}", gn.nit, res.nit);
    // the problem returned is the cycle from the estimate's periodic state
    let back = periodic_cycle(&res.problem);
    let d = dp_max(
        &back,
        &simulate_network(&back, 100).unwrap(),
        &simulate_network(&res.problem, 100).unwrap(),
    );
    assert!(d.iter().all(|d| *d < 1e-4 * MMHG), "{d:?}");
    // misuses
    let say = |opt: EstimateOptions, words: &[&str]| {
        says(
            estimate_network(&p0, &o, &bounds, None, &opt, None).unwrap_err(),
            words,
        )
    };
    say(
        EstimateOptions {
            restart_every: 2,
            ..opts.clone()
        },
        &["restart_every", "periodic"],
    );
    say(
        EstimateOptions {
            periodic_rtol: 0.5,
            ..opts.clone()
        },
        &["periodic_rtol"],
    );
    let long = set.apply(&bifurcation(), &start).unwrap();
    says(
        estimate_network(&long, &o, &bounds, None, &opts, None).unwrap_err(),
        &["n_steps", "8000"],
    );
}

/// The tangents through the periodic state (`tangent_network_periodic_many`): along each
/// parameter direction the tangent of dJ equals the gradient through the periodic state
/// (tangent against adjoint of the periodic problem), and the tangent of the model fluxes at
/// the observations matches central differences of the fluxes of the cycles from each point's
/// own periodic state.
#[test]
fn tangents_through_the_periodic_state_match_the_adjoint_and_central_differences() {
    use tg1d_core::adjoint::periodic::tangent_network_periodic_many;
    use tg1d_tests::builders::model_values;
    let (base, _, set) = windkessel_params();
    let p = periodic_cycle(&base);
    let obs = net_obs(&p);
    let o = refs(&obs);
    let opts = PeriodicGradientOptions {
        rtol: 1e-12,
        ..PeriodicGradientOptions::default()
    };
    let ds: Vec<_> = (0..set.len())
        .map(|j| set.pushforward(&p, j).unwrap())
        .collect();
    let pt = tangent_network_periodic_many(&p, &o, &ds, &opts).unwrap();
    assert!(pt.converged, "{:?}", pt.residuals);
    let pg = gradient_network_periodic(&p, &o, None, None, &opts).unwrap();
    let g = set.pullback(&p, &pg.grads).unwrap();
    let x0 = set.get(&p).unwrap();
    for j in 0..set.len() {
        let dj = pt.runs[j].dj;
        let rel = (dj - g[j]).abs() / g[j].abs();
        println!(
            "theta[{j}]: tangent {dj:+.12e}, adjoint {:+.12e} (rel {rel:.1e}), {} tangent runs",
            g[j], pt.sweeps[j]
        );
        assert!(rel <= 1e-9, "theta[{j}]");
        // the fluxes at the observations, by central differences of the periodic cycles
        let h = 1e-4 * x0[j].abs();
        let flux_at = |s: f64| -> Vec<f64> {
            let mut x = x0.clone();
            x[j] += s * h;
            let q = periodic_cycle(&set.apply(&p, &x).unwrap());
            model_values(&q, &obs)
                .into_iter()
                .flat_map(|(_, f)| f)
                .collect()
        };
        let (fp, fm) = (flux_at(1.0), flux_at(-1.0));
        let fd: Vec<f64> = fp
            .iter()
            .zip(&fm)
            .map(|(a, b)| (a - b) / (2.0 * h))
            .collect();
        let d = &pt.runs[j].d_flux;
        assert_eq!(d.len(), fd.len());
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (a, b) in d.iter().zip(&fd) {
            if a.is_finite() && b.is_finite() {
                num += (a - b) * (a - b);
                den += b * b;
            }
        }
        let rel = (num / den).sqrt();
        println!("  flux tangent against central differences: {rel:.1e} (relative 2-norm)");
        assert!(rel <= 1e-6, "theta[{j}]: {rel}");
    }
}
