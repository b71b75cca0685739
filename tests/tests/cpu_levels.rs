//! The CPU feature levels (docs/performance.md, "CPU feature levels"): the same problems at the
//! baseline level (forced by `TG1D_CPU=baseline`) and at the detected one, each in a child
//! process (the level is chosen once per process): each level is bitwise deterministic, the
//! two agree to rounding, and on a processor with AVX2 and FMA they are different computations.

use std::process::Command;
use tg1d_core::adjoint::{gradient, InputVector};
use tg1d_core::cpu::{self, CpuLevel};
use tg1d_core::forward::simulate;
use tg1d_tests::{small_observations, small_problem_n, Ends};

/// The results the child prints, in blocks of numbers of one scale: the misfit, the gradient's
/// blocks and the final state of a plain-kernel problem and a general-`beta1` one (both with
/// remainders of the four-node blocks).
fn results() -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for (beta1, ends, n_el) in [
        (0.5, Ends::FluxPressure, 27),
        (0.55, Ends::FluxWindkessel, 30),
    ] {
        let p = small_problem_n(beta1, ends, 300, n_el);
        let o = small_observations(&p);
        let (m, g, _) = gradient(&p, &o, None).expect("gradient runs");
        out.push(vec![m.j]);
        let InputVector {
            a0,
            beta0,
            beta1,
            alpha,
            kr,
            inlet,
            outlet,
            initial_area,
            initial_flux,
            windkessel,
            ..
        } = g;
        out.extend([a0, beta0, inlet, outlet, initial_area, initial_flux]);
        // (r1, c, r2: three units, each its own scale)
        out.extend(windkessel.into_iter().map(|w| vec![w]));
        out.extend([vec![beta1], vec![alpha], vec![kr]]);
        let tr = simulate(&p, p.n_steps()).expect("simulation runs");
        out.extend([tr.area, tr.flux]);
    }
    out
}

const TAG: &str = "TG1D_LEVEL_RESULTS";

/// Run by [`levels_are_deterministic_and_agree`] in a child process: prints the level and the
/// bits of [`results`].
#[test]
#[ignore = "a child of levels_are_deterministic_and_agree (run with --ignored)"]
fn child_prints_results() {
    let bits: Vec<String> = results()
        .concat()
        .iter()
        .map(|x| format!("{:x}", x.to_bits()))
        .collect();
    println!("{TAG} {} {}", cpu::level().name(), bits.join(" "));
}

/// The level and the results of a child process with `TG1D_CPU` set to `request`.
fn child(request: &str) -> (String, Vec<f64>) {
    let exe = std::env::current_exe().expect("the test executable");
    let out = Command::new(exe)
        .args([
            "child_prints_results",
            "--exact",
            "--ignored",
            "--nocapture",
        ])
        .env(cpu::ENV_VAR, request)
        .output()
        .expect("the child runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "child failed: {stdout}");
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix(TAG))
        .unwrap_or_else(|| panic!("no results in the child's output: {stdout}"));
    let mut words = line.split_whitespace();
    let level = words.next().expect("a level").to_string();
    let values = words
        .map(|w| f64::from_bits(u64::from_str_radix(w, 16).expect("hex bits")))
        .collect();
    (level, values)
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[test]
fn levels_are_deterministic_and_agree() {
    let (lb, base) = child("baseline");
    let (lb2, base2) = child("baseline");
    let (ld, det) = child("auto");
    assert_eq!(lb, "baseline");
    assert_eq!(lb2, "baseline");
    assert_eq!(ld, cpu::detected().name());
    assert!(base.len() > 600, "{} numbers", base.len());
    assert!(base.iter().all(|x| x.is_finite()));
    // each level: the same bits on every run (and this process's, at the detected level
    // unless TG1D_CPU says otherwise, those of its child)
    assert!(same_bits(&base, &base2), "baseline not deterministic");
    let mine = results();
    if cpu::level() == cpu::detected() {
        assert!(
            same_bits(&mine.concat(), &det),
            "detected level: not the child's bits"
        );
    }
    // the levels agree to rounding, relative to the largest entry of each block (a misfit, a
    // gradient block, a state: very different scales)
    assert_eq!(base.len(), det.len());
    let mut at = 0;
    let mut by_block: Vec<(f64, usize)> = Vec::new();
    for (k, block) in mine.iter().enumerate() {
        let (b, d) = (&base[at..at + block.len()], &det[at..at + block.len()]);
        at += block.len();
        let scale = d.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
        let w = b
            .iter()
            .zip(d)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs() / scale));
        by_block.push((w, k));
    }
    assert_eq!(at, base.len());
    by_block.sort_by(|a, b| b.0.total_cmp(&a.0));
    eprintln!(
        "baseline against {ld}: largest differences of a block's scale (difference, block): {:?}",
        &by_block[..3]
    );
    let worst = by_block[0].0;
    // (measured: 4.7e-12, the Windkessel capacitance's adjoint, a sum with cancellation over
    // the run; every other block within 1e-12)
    assert!(worst <= 1e-11, "levels differ by {worst:e} (relative)");
    // with AVX2 and FMA, the x86-64-v3 level fuses: some last bits differ
    if cpu::detected() == CpuLevel::X86V3 {
        assert!(
            !same_bits(&base, &det),
            "baseline and x86-64-v3 gave the same bits"
        );
    }
}
