//! The forward step on two cores (`tg1d_core::forward::parallel`, docs/model.md §9 "Two cores")
//! is the serial step bitwise: values, errors, misfits and gradients.
//!
//! The tests that change the process's thread setting are one test function (the setting is
//! global and the harness runs tests concurrently).

use std::path::Path;
use tg1d_core::adjoint::{gradient_network, misfit_network};
use tg1d_core::forward::net::{NetSetup, NetWorkspace};
use tg1d_core::forward::parallel::{set_threads, threads, MIN_NODES};
use tg1d_core::network::NetProblem;
use tg1d_core::openbf;
use tg1d_tests::builders::{net_obs, random_network_with, trajectory_bits};

/// Random trees of 2 to 20 vessels (fused and vessel by vessel, time steps on both sides of the
/// CFL limit), every cut into two groups: the same bits as the serial step, or the same error
/// (the failing step is run again serially). Both outcomes occur, and errors raised in either
/// group, so neither path goes untested.
#[test]
fn two_cores_give_the_serial_bits_or_error_at_every_cut() {
    let (mut oks, mut errs) = (0, 0);
    for seed in 0..24u64 {
        let n = 2 + (seed as usize * 7) % 19;
        let dt = if seed % 3 == 2 { 3e-4 } else { 2e-5 };
        let beta1 = if seed % 2 == 0 { Some(0.5) } else { None };
        let Ok(p) = random_network_with(seed, n, dt, beta1) else {
            continue;
        };
        let Ok(s) = NetSetup::new(&p) else { continue };
        for setup in [s.clone(), s.without_fused_passes()] {
            let serial = trajectory_bits(&setup, &mut NetWorkspace::new(&setup));
            match &serial {
                Ok(_) => oks += 1,
                Err(_) => errs += 1,
            }
            for cut in 1..setup.n_vessels() {
                let mut nw = NetWorkspace::two_cores_at(&setup, cut).unwrap();
                assert!(nw.two_cores());
                let two = trajectory_bits(&setup, &mut nw);
                assert!(
                    two == serial,
                    "seed {seed}, {n} vessels, cut {cut}, fused {}: {:?} against {:?}",
                    setup.fused(),
                    two.as_ref().err(),
                    serial.as_ref().err()
                );
            }
        }
    }
    assert!(oks >= 10 && errs >= 4, "{oks} runs, {errs} errors");
}

/// A cut that leaves a group empty gives no two-core scratch.
#[test]
fn an_empty_group_is_refused() {
    let p = random_network_with(3, 4, 2e-5, Some(0.5)).unwrap();
    let s = NetSetup::new(&p).unwrap();
    assert!(NetWorkspace::two_cores_at(&s, 0).is_none());
    assert!(NetWorkspace::two_cores_at(&s, 4).is_none());
    assert!(NetWorkspace::two_cores_at(&s, 2).is_some());
}

/// ADAN56 (openBF's mesh, 600 steps): with the process set to two threads the forward runs use
/// two cores (the network is large), and the trajectory, J and the gradient with respect to
/// every input, full history and checkpointed, are bitwise those of one thread. Small networks
/// stay serial whatever the setting.
#[test]
fn adan56_on_two_cores_is_one_core_bitwise() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/openbf/adan56.yaml");
    let full = openbf::load(&path, None, Some(1)).unwrap();
    let p = NetProblem::new(full.network().clone(), full.dt(), 600, None).unwrap();
    let obs = net_obs(&p);
    let o: Vec<_> = obs.iter().map(|(v, o)| (*v, o)).collect();
    let s = NetSetup::new(&p).unwrap();
    assert!(s.n_nodes() >= MIN_NODES);
    let small = NetSetup::new(&random_network_with(5, 6, 2e-5, Some(0.5)).unwrap()).unwrap();

    let run = || {
        let m = misfit_network(&p, &o).unwrap();
        let (mg, g, _) = gradient_network(&p, &o, None).unwrap();
        // about a twentieth of the history: the backward sweep recomputes from snapshots
        let (mc, gc, st) = gradient_network(&p, &o, Some(4 << 20)).unwrap();
        assert!(st.recomputed_steps > 0, "{st:?}");
        (
            trajectory_bits(&s, &mut NetWorkspace::for_forward(&s)).unwrap(),
            [m.j, mg.j, mc.j].map(f64::to_bits),
            format!("{g:?}"),
            format!("{gc:?}"),
        )
    };
    set_threads(1).unwrap();
    assert_eq!(threads(), 1);
    assert!(!NetWorkspace::for_forward(&s).two_cores());
    let one = run();
    set_threads(2).unwrap();
    assert_eq!(threads(), 2);
    assert!(NetWorkspace::for_forward(&s).two_cores());
    assert!(!NetWorkspace::for_forward(&small).two_cores());
    let two = run();
    set_threads(0).unwrap();
    assert!(one.0 == two.0, "trajectories differ");
    assert_eq!(one.1, two.1, "J");
    assert!(one.2 == two.2, "full-history gradients differ");
    assert!(one.3 == two.3, "checkpointed gradients differ");
    // the checkpointed gradient is the full-history one (this is the checkpointing's claim, here
    // as a check that the comparison above compares gradients)
    assert!(one.2 == one.3);
}

/// J and the gradient with respect to every input of every vessel (full history and about a
/// tenth of it checkpointed), on random trees cut after the first vessel, in the middle and
/// before the last: the serial bits. The reverse sweep
/// runs each group's interiors on its own core, then the junctions and boundaries on one.
#[test]
fn gradients_on_two_cores_are_the_serial_bits() {
    use tg1d_core::adjoint::GradientRun;
    let mut runs = 0;
    for seed in 0..10u64 {
        let n = 2 + (seed as usize * 5) % 12;
        let Ok(p) = random_network_with(seed, n, 2e-5, None) else {
            continue;
        };
        let obs = net_obs(&p);
        let o: Vec<_> = obs.iter().map(|(v, o)| (*v, o)).collect();
        let state_bytes = NetSetup::new(&p).unwrap().state_len() * 8;
        // (the schedule itself takes about 20 KB of the budget)
        for budget in [None, Some(state_bytes * 20 + (32 << 10))] {
            let grad = |cut: Option<usize>| {
                let mut run = GradientRun::new_network(&p, &o, budget).unwrap();
                if let Some(c) = cut {
                    assert!(run.use_two_cores_at(c));
                }
                let m = run.forward().map_err(|e| e.to_string())?;
                let g = run.backward_network().map_err(|e| e.to_string())?;
                Ok::<_, String>((
                    m.j.to_bits(),
                    format!("{g:?}"),
                    run.stats().recomputed_steps,
                ))
            };
            let serial = grad(None);
            if let Ok((_, _, rec)) = &serial {
                runs += 1;
                assert_eq!(*rec > 0, budget.is_some(), "seed {seed}");
            }
            let mut cuts = vec![1, n / 2, n - 1];
            cuts.dedup();
            for cut in cuts {
                assert!(
                    grad(Some(cut)) == serial,
                    "seed {seed}, {n} vessels, cut {cut}, budget {budget:?}"
                );
            }
        }
    }
    assert!(runs >= 10, "{runs} gradients");
}
