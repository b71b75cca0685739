//! openBF models as input (docs/model.md §10, `tg1d_core::openbf`): the shipped models load with the
//! right graph and units, both key flavours give one problem, bad files fail with typed errors
//! that name the key, openBF's test models run, and tg1d agrees with openBF's stored results.
//! Files: `tests/data/openbf/` (provenance in its README).

use std::path::{Path, PathBuf};

use tg1d_core::forward::net::simulate_network;
use tg1d_core::forward::CFL_LIMIT;
use tg1d_core::model::{Condition, Windkessel};
use tg1d_core::network::{JunctionPressure, NetProblem};
use tg1d_core::openbf::{self, load, load_model, load_str, mesh_cells, DT_SAFETY};
use tg1d_core::Tg1dError;

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/openbf")
}

fn file(name: &str) -> PathBuf {
    data().join(name)
}

fn read(name: &str) -> String {
    std::fs::read_to_string(file(name)).unwrap()
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-300)
}

/// (k = 2 with total pressure, static junctions by (parents, children)).
fn junction_kinds(p: &NetProblem) -> (usize, Vec<(usize, usize)>) {
    let mut total = 0;
    let mut stat = Vec::new();
    for j in p.network().junctions() {
        match j.pressure {
            JunctionPressure::Total => {
                assert_eq!(
                    (j.parents.len(), j.children.len()),
                    (1, 1),
                    "{}",
                    j.describe()
                );
                total += 1
            }
            JunctionPressure::Static => stat.push((j.parents.len(), j.children.len())),
        }
    }
    stat.sort();
    (total, stat)
}

fn outlet<'a>(p: &'a NetProblem, name: &str) -> &'a Condition {
    let spec = p.network().spec();
    &spec.outlets.iter().find(|(n, _)| n == name).unwrap().1
}

fn inlet_mean(p: &NetProblem, name: &str) -> f64 {
    let spec = p.network().spec();
    let Condition::Flux(s) = &spec.inlets.iter().find(|(n, _)| n == name).unwrap().1 else {
        panic!("not a flux inlet")
    };
    let (t, v) = (&s.t(), &s.v());
    let area: f64 = (1..t.len())
        .map(|i| (t[i] - t[i - 1]) * (v[i] + v[i - 1]) / 2.0)
        .sum();
    area / (t[t.len() - 1] - t[0])
}

#[test]
fn adan56_loads_with_its_graph_and_units() {
    let m = load_model(&file("adan56.yaml"), None, Some(1)).unwrap();
    let p = &m.problem;
    let net = &p.network();
    assert_eq!(net.len(), 77);
    assert_eq!(net.spec().inlets.len(), 1);
    assert_eq!(net.spec().outlets.len(), 31);
    let (total, stat) = junction_kinds(p);
    assert_eq!(total, 16);
    assert_eq!(stat, vec![(1, 2); 30]);
    assert_eq!(m.period, 1.0);
    assert_eq!(m.steps_per_cycle, p.n_steps());
    assert!(close(p.dt() * m.steps_per_cycle as f64, 1.0, 1e-12));

    // aortic_arch_I: L = 0.0744137655 m, M = 74, Rp = 0.01595, Rd = 0.0129524399 m, E = 225 kPa,
    // no h0 (Avolio on the mean radius), gamma_profile 2, Pext = 10 kPa
    let v = net.vessel(net.index("aortic_arch_I").unwrap());
    assert_eq!(v.mesh().n_elements(), 75); // max(5, 74, ceil(74.41))
    assert!(close(v.mesh().length(), 7.44137655, 1e-14));
    let pi = std::f64::consts::PI;
    assert!(close(v.a0()[0], pi * 1.595 * 1.595, 1e-14));
    assert!(close(v.a0()[75], pi * 1.29524399 * 1.29524399, 1e-13));
    assert!(close(
        v.a0()[30],
        pi * (1.595 + (1.29524399 - 1.595) * 0.4f64).powi(2),
        1e-13
    ));
    // h0 = 0.16315637 cm (by hand), beta0 = (4/3) E h0 / R at each end
    assert!(
        close(v.beta0()[0], 306_877.186_172, 1e-9),
        "{}",
        v.beta0()[0]
    );
    assert!(
        close(v.beta0()[75], 377_897.226_873, 1e-9),
        "{}",
        v.beta0()[75]
    );
    assert_eq!((v.beta1(), v.alpha()), (0.5, 1.0));
    assert!(close(v.kr(), 2.0 * 4.0 * pi * 0.04 / 1.06, 1e-14));
    assert_eq!(v.pext(), 1e5);
    assert_eq!(v.rho(), 1.06);

    // vertebral_R: wk3 R1 = 1810426462.5, R2 = 7241705849.9 Pa s/m^3, Cc = 3.128659004e-11 m^3/Pa
    let Condition::Windkessel(w) = outlet(p, "vertebral_R") else {
        panic!()
    };
    assert!(close(w.r1, 18_104.264_625, 1e-12) && close(w.r2, 72_417.058_499, 1e-12));
    assert!(close(w.c, 3.128_659_004e-6, 1e-12) && w.p_out == 0.0);

    // the inflow: trapezoid mean of the file (by hand, 112.90 cm^3/s)
    assert!(close(inlet_mean(p, "aortic_arch_I"), 112.901_338_56, 1e-9));
    // the file's 10 cycles when not told
    assert_eq!(
        load_model(&file("adan56.yaml"), Some(1e-4), None)
            .unwrap()
            .problem
            .n_steps(),
        100_000
    );
}

#[test]
fn invitro_37_loads_with_its_wk2_outlets() {
    let m = load_model(&file("invitro_model.yaml"), None, Some(1)).unwrap();
    let p = &m.problem;
    assert_eq!(p.network().len(), 37);
    assert_eq!(p.network().spec().outlets.len(), 16);
    let (total, stat) = junction_kinds(p);
    assert_eq!((total, stat), (6, vec![(1, 2); 15]));
    // `outlet: wk3` with R1 = 2.67e9 Pa s/m^3 and Cc = 1e-13 m^3/Pa only: a wk2, r1 = 0
    let spec = p.network().spec();
    let (name, c) = &spec.outlets[0];
    let Condition::Windkessel(w) = c else {
        panic!("{name}: {c:?}")
    };
    assert_eq!(w.r1, 0.0);
    assert!(close(w.c, 1e-8, 1e-12));
    let all_r: Vec<f64> = spec
        .outlets
        .iter()
        .map(|(_, c)| match c {
            Condition::Windkessel(w) => w.r2,
            _ => panic!(),
        })
        .collect();
    assert!(all_r.iter().any(|&r| close(r, 2.67e4, 1e-12)), "{all_r:?}");
    // v1: Rp = 0.0144, Rd = 0.013 m, E = 683224.72873 Pa, M = 36, `gamma profile: 9`
    let v = p.network().vessel(0);
    assert_eq!(v.mesh().n_elements(), 36);
    assert!(close(v.a0()[0], std::f64::consts::PI * 1.44 * 1.44, 1e-14));
    let h0 = openbf::avolio_h0(0.5 * (0.0144 + 0.013)) * 100.0;
    assert!(close(
        v.beta0()[0],
        4.0 / 3.0 * 6_832_247.287_3 * h0 / 1.44,
        1e-13
    ));
    assert!(close(
        v.kr(),
        2.0 * 11.0 * std::f64::consts::PI * 0.025 / 1.05,
        1e-14
    ));
    assert_eq!(v.pext(), 0.0);
    assert!(close(m.period, 0.821001, 1e-15));
    assert_eq!(
        m.notes
            .iter()
            .filter(|n| n.contains("without `R2` read as a wk2"))
            .count(),
        16
    );
}

#[test]
fn ibif_loads_as_a_static_bifurcation_of_two_windkessels() {
    let m = load_model(&file("ibif.yaml"), None, None).unwrap();
    let p = &m.problem;
    assert_eq!(p.network().len(), 3);
    assert_eq!(junction_kinds(p), (0, vec![(1, 2)]));
    assert_eq!(m.n_cycles, 10);
    let v = p.network().vessel(0);
    // parent: R0 = 0.7581e-2 m, h0 = 0.9e-3 m, E = 500.0e3 Pa (an exponent without a sign)
    assert!(close(v.beta0()[0], 4.0 / 3.0 * 5e6 * 0.09 / 0.7581, 1e-14));
    assert!(v.beta0().iter().all(|&b| b == v.beta0()[0]));
    assert_eq!(v.mesh().n_elements(), 86);
    let Condition::Windkessel(w) = outlet(p, "d2") else {
        panic!()
    };
    assert_eq!(
        *w,
        Windkessel {
            r1: 6.8123e7 * 1e-5,
            c: 3.6664e-10 * 1e5,
            r2: 3.1013e9 * 1e-5,
            p_out: 0.0
        }
    );
    // dt: 0.7 CFL of the rest state with the peak inflow speed added to the wave speeds,
    // rounded to a whole number of steps per cycle
    let Condition::Flux(s) = &p.network().spec().inlets[0].1 else {
        panic!()
    };
    let q_peak = s.v().iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let m_in = q_peak / v.a0()[0] / (v.beta0()[0] * 0.5 / v.rho()).sqrt();
    assert!(m_in > 0.05 && m_in < 0.2, "{m_in}");
    let mut dt_max = f64::INFINITY;
    for k in 0..3 {
        let v = p.network().vessel(k);
        let c = v
            .beta0()
            .iter()
            .map(|b| (b * 0.5 / v.rho()).sqrt())
            .fold(0.0, f64::max);
        dt_max = dt_max.min(v.mesh().h()[0] / (c * (1.0 + m_in)));
    }
    dt_max *= DT_SAFETY * CFL_LIMIT;
    assert!(p.dt() <= dt_max && p.dt() > dt_max * (1.0 - 1.0 / m.steps_per_cycle as f64) - 1e-15);
    assert!(close(p.dt() * m.steps_per_cycle as f64, 1.1, 1e-12));
    assert_eq!(p.n_steps(), 10 * m.steps_per_cycle);
}

#[test]
fn old_and_new_key_flavours_give_the_same_problem() {
    let new = read("ibif.yaml");
    let old = new
        .replace("project_name: ibif", "project name: ibif")
        .replace("inlet_file: \"ibif_inlet.dat\"\n", "")
        .replace("convergence_tolerance", "convergence tolerance")
        .replace("gamma_profile", "gamma profile")
        .replace(
            "    sn: 1\n",
            "    sn: 1\n    inlet: Q\n    inlet file: ibif_inlet.dat\n    inlet number: 1\n",
        )
        .replace("    R1: 6.8123e7", "    outlet: wk3\n    R1: 6.8123e7")
        .replace("inlet_impedance_matching", "inlet impedance matching");
    assert_ne!(old, new);
    assert!(
        old.contains("inlet file") && old.contains("outlet: wk3") && !old.contains("inlet_file")
    );
    let a = load_str(&new, &data(), None, Some(2)).unwrap();
    let b = load_str(&old, &data(), None, Some(2)).unwrap();
    assert_eq!(a, b);
    // the project name finds the inlet file when none is named
    let c = load_str(
        &new.replace("inlet_file: \"ibif_inlet.dat\"\n", ""),
        &data(),
        None,
        Some(2),
    )
    .unwrap();
    assert_eq!(a, c);
    // a quoted number, as a YAML 1.1 reader would keep `500.0e3`, reads as the number
    let d = load_str(
        &new.replace("E: 500.0e3", "E: \"500.0e3\""),
        &data(),
        None,
        Some(2),
    )
    .unwrap();
    assert_eq!(a, d);
}

fn err(yaml: &str) -> Tg1dError {
    load_str(yaml, &data(), None, Some(1)).unwrap_err()
}

fn input_reason(e: &Tg1dError) -> (String, String) {
    match e {
        Tg1dError::Input { name, reason } => (name.clone(), reason.clone()),
        other => panic!("expected Tg1dError::Input, got {other:?}"),
    }
}

#[test]
fn bad_files_fail_with_errors_that_name_the_key_and_the_vessel() {
    let ibif = read("ibif.yaml");
    // unknown key: listed with the known ones
    let (name, reason) = input_reason(&err(
        &ibif.replace("    h0: 0.9e-3", "    h0: 0.9e-3\n    stiffness: 3")
    ));
    assert!(name.contains("stiffness"), "{name}");
    assert!(
        reason.contains("vessel 'parent'")
            && reason.contains("unknown key")
            && reason.contains("gamma_profile"),
        "{reason}"
    );
    assert!(reason.contains("<string>"), "{reason}");
    // visco-elastic walls (docs/model.md §14): openBF's built-in coefficient, phi, Cv
    let ve = tg1d_core::openbf::load_model_str(
        &ibif.replace("    h0: 0.9e-3", "    h0: 0.9e-3\n    visco-elastic: true"),
        &data(),
        "<string>",
        None,
        Some(1),
    )
    .unwrap();
    let net = &ve.problem.network();
    let parent = (0..net.len()).find(|&v| net.name(v) == "parent").unwrap();
    let pv = net.vessel(parent);
    let r_si = (pv.a0()[0] / std::f64::consts::PI).sqrt() / 100.0;
    let want = (0.6 + 0.0015 * 0.5 / r_si) * 1e3;
    assert!(
        (pv.wall_viscosity()[0] - want).abs() <= 1e-12 * want,
        "{:?}",
        pv.wall_viscosity()
    );
    assert!(
        (0..net.len())
            .filter(|&v| net.vessel(v).is_viscous())
            .count()
            == 1
    );
    assert!(
        ve.notes
            .iter()
            .any(|n| n.contains("built-in wall viscosity")),
        "{:?}",
        ve.notes
    );
    let vp = tg1d_core::openbf::load_model_str(
        &ibif.replace("    h0: 0.68e-3", "    h0: 0.68e-3\n    phi: 3000.0"),
        &data(),
        "<string>",
        None,
        Some(1),
    )
    .unwrap();
    let net = &vp.problem.network();
    let g = (0..net.len())
        .find_map(|v| net.vessel(v).wall_viscosity().first().copied())
        .unwrap();
    let want = 2.0 / 3.0 * std::f64::consts::PI.sqrt() * 3000.0 * 0.68e-3 * 1e3;
    assert!((g - want).abs() <= 1e-12 * want, "{g} vs {want}");
    let (name, reason) = input_reason(&err(&ibif.replace(
        "    h0: 0.68e-3",
        "    h0: 0.68e-3\n    phi: 3000.0\n    Cv: 0.1",
    )));
    assert!(
        name.contains("phi") && reason.contains("one of them"),
        "{name}: {reason}"
    );
    let (name, reason) = input_reason(&err(&ibif.replace(
        "    h0: 0.68e-3",
        "    h0: 0.68e-3\n    phi: 3000.0\n    visco-elastic: false",
    )));
    assert!(
        name.contains("phi") && reason.contains("visco-elastic: false"),
        "{name}: {reason}"
    );
    // a model tg1d does not have
    let (name, reason) = input_reason(&err(
        &ibif.replace("    h0: 0.9e-3", "    h0: 0.9e-3\n    Rc: 0.001")
    ));
    assert!(
        name.contains("Rc")
            && reason.contains("does not model")
            && reason.contains("vessel 'parent'"),
        "{name}: {reason}"
    );
    // ... but the default values ask for nothing
    for k in ["visco-elastic: false", "phi: 0", "Cv: 0.0"] {
        let ok = load_str(
            &ibif.replace("    h0: 0.9e-3", &format!("    h0: 0.9e-3\n    {k}")),
            &data(),
            None,
            Some(1),
        )
        .unwrap();
        let net = &ok.network();
        assert!((0..net.len()).all(|v| !net.vessel(v).is_viscous()), "{k}");
    }
    // a bad number
    let (name, reason) = input_reason(&err(&ibif.replace("E: 700.0e3", "E: 7OO.0e3")));
    assert!(
        name.contains("key E")
            && reason.contains("must be a number")
            && reason.contains("vessel 'd1'"),
        "{name}: {reason}"
    );
    // a node with no vessel (a typo in tn leaves node 4 empty)
    let (name, reason) = input_reason(&err(&ibif.replace("tn: 4", "tn: 5")));
    assert!(
        name.contains("sn") && reason.contains("node 4 has no vessel"),
        "{reason}"
    );
    // an outlet without a condition
    let no_wk: String = ibif
        .lines()
        .filter(|l| !l.contains("R1") && !l.contains("R2") && !l.contains("Cc"))
        .collect::<Vec<_>>()
        .join("\n");
    let (_, reason) = input_reason(&err(&no_wk));
    assert!(
        reason.contains("vessel 'd1'") && reason.contains("no outlet condition"),
        "{reason}"
    );
    // outlet keys on a vessel that ends at a junction
    let (_, reason) = input_reason(&err(
        &ibif.replace("    h0: 0.9e-3", "    h0: 0.9e-3\n    Rt: 0.3")
    ));
    assert!(
        reason.contains("vessel 'parent'") && reason.contains("junction"),
        "{reason}"
    );
    // the same key twice, once with a space
    let (_, reason) = input_reason(&err(
        &ibif.replace("    h0: 0.9e-3", "    h0: 0.9e-3\n    gamma profile: 2")
    ));
    assert!(reason.contains("repeats"), "{reason}");
    // a missing inlet file: a data error naming the file, the key and the vessel
    match err(&ibif.replace("ibif_inlet.dat", "no_such_inlet.dat")) {
        Tg1dError::Data { name, reason } => {
            assert!(name.contains("no_such_inlet.dat"), "{name}");
            assert!(
                reason.contains("inlet_file")
                    && reason.contains("vessel 'parent'")
                    && reason.contains("cannot be read"),
                "{reason}"
            );
        }
        other => panic!("{other:?}"),
    }
    // a missing file
    assert!(matches!(
        load(Path::new("/nonexistent/model.yaml"), None, None),
        Err(Tg1dError::Data { .. })
    ));
    // not YAML
    assert!(matches!(err("network: [a, {b"), Tg1dError::Data { .. }));
}

#[test]
fn inlet_files_that_start_late_or_stop_short() {
    let dir = std::env::temp_dir().join(format!("tg1d_openbf_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let yaml = read("single-artery.yml");
    // starts at 0.1 s: (0, Q_last) is put in front, the period stays the last time
    std::fs::write(
        dir.join("single-artery_inlet.dat"),
        "0.1 1e-6\n0.5 3e-6\n1.0 2e-6\n",
    )
    .unwrap();
    let m = openbf::load_model_str(&yaml, &dir, "late.yml", None, Some(1)).unwrap();
    let Condition::Flux(s) = &m.problem.network().spec().inlets[0].1 else {
        panic!()
    };
    assert_eq!(s.t(), vec![0.0, 0.1, 0.5, 1.0]);
    assert_eq!(s.v(), vec![2.0, 1.0, 3.0, 2.0]);
    assert!(s.periodic() && m.period == 1.0);
    assert!(
        m.notes.len() == 1 && m.notes[0].contains("(0, Q_last) was put in front"),
        "{:?}",
        m.notes
    );
    // samples out of order are sorted (openBF's Circle of Willis inlet has four)
    std::fs::write(
        dir.join("single-artery_inlet.dat"),
        "0 1e-6\n0.6 3e-6\n0.5 2e-6\n1.0 1e-6\n",
    )
    .unwrap();
    let m = openbf::load_model_str(&yaml, &dir, "sorted.yml", None, Some(1)).unwrap();
    let Condition::Flux(s) = &m.problem.network().spec().inlets[0].1 else {
        panic!()
    };
    assert_eq!(
        (s.t().to_vec(), s.v().to_vec()),
        (vec![0.0, 0.5, 0.6, 1.0], vec![1.0, 2.0, 3.0, 1.0])
    );
    assert!(m.notes[0].contains("sorted by time"), "{:?}", m.notes);
    // ... but two values at one time are an error
    std::fs::write(
        dir.join("single-artery_inlet.dat"),
        "0 1e-6\n0.5 3e-6\n0.5 2e-6\n1.0 1e-6\n",
    )
    .unwrap();
    assert!(matches!(
        openbf::load_model_str(&yaml, &dir, "x.yml", None, Some(1)),
        Err(Tg1dError::Data { .. })
    ));
    // three columns: an error naming the line
    std::fs::write(dir.join("single-artery_inlet.dat"), "0 1e-6 3\n1 1e-6 3\n").unwrap();
    match openbf::load_model_str(&yaml, &dir, "x.yml", None, Some(1)).unwrap_err() {
        Tg1dError::Data { reason, .. } => {
            assert!(reason.contains("line 1 has 3 columns"), "{reason}")
        }
        e => panic!("{e:?}"),
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn mesh_rule_is_openbfs() {
    assert_eq!(mesh_cells(0.01, Some(10)), 10);
    assert_eq!(mesh_cells(0.01, None), 10);
    assert_eq!(mesh_cells(0.002, None), 5);
    assert_eq!(mesh_cells(0.0744137655, Some(74)), 75);
    assert_eq!(mesh_cells(0.05, Some(80)), 80);
}

/// openBF's small test models (older and newer flavours): single artery, tapered artery,
/// conjunction (k = 2), bifurcation, two inlets merging (anastomosis), the generic network
/// (all three kinds), cca and ibif: two cycles without error, finite and positive.
#[test]
fn openbf_test_models_run() {
    for (f, nv, nj) in [
        ("single-artery.yml", 1, 0),
        ("tapering.yml", 1, 0),
        ("conjunction.yml", 2, 1),
        ("bifurcation.yml", 3, 1),
        ("aspirator.yml", 3, 1),
        ("network.yaml", 11, 7),
        ("cca.yaml", 1, 0),
        ("ibif.yaml", 3, 1),
    ] {
        let p = load(&file(f), None, Some(2)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(
            (p.network().len(), p.network().junctions().len()),
            (nv, nj),
            "{f}"
        );
        let tr = simulate_network(&p, p.n_steps()).unwrap_or_else(|e| panic!("{f}: {e}"));
        for v in 0..nv {
            assert!(tr.area[v].iter().all(|a| a.is_finite() && *a > 0.0), "{f}");
            assert!(tr.flux[v].iter().all(|q| q.is_finite()), "{f}");
        }
    }
    // the aspirator's two inlets: an anastomosis of two parents, static pressure
    let p = load(&file("aspirator.yml"), None, Some(1)).unwrap();
    let j = &p.network().junctions()[0];
    assert_eq!(
        (j.parents.len(), j.children.len(), j.pressure),
        (2, 1, JunctionPressure::Static)
    );
    assert_eq!(p.network().spec().inlets.len(), 2);
}

/// openBF's stored results of the last cycle at a vessel's middle cell, `(t, P [Pa], Q [m^3/s])`.
fn reference(name: &str) -> Vec<[f64; 3]> {
    read(&format!("ref/{name}"))
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let x: Vec<f64> = l.split_whitespace().map(|s| s.parse().unwrap()).collect();
            [x[0], x[1], x[2]]
        })
        .collect()
}

/// RMS differences (P in % of openBF's pulse pressure, Q in % of its max |Q|) of tg1d at
/// openBF's middle cell against openBF's last cycle, for each named vessel.
pub fn compare(model: &str, yaml: &str, vessels: &[&str]) -> Vec<(String, f64, f64)> {
    compare_model(
        model,
        &load_model(&file(yaml), None, None).unwrap(),
        vessels,
    )
}

fn compare_model(
    model: &str,
    m: &openbf::OpenBfModel,
    vessels: &[&str],
) -> Vec<(String, f64, f64)> {
    let refs: Vec<Vec<[f64; 3]>> = vessels
        .iter()
        .map(|v| reference(&format!("{model}_{v}_mid.csv")))
        .collect();
    // run through the cycle the references come from
    let t_end = refs[0].last().unwrap()[0];
    let cycles = (t_end / m.period).ceil() as usize;
    let p = m
        .problem
        .clone()
        .with_n_steps(cycles * m.steps_per_cycle)
        .unwrap();
    let every = (m.steps_per_cycle / 2000).max(1);
    let tr = simulate_network(&p, every).unwrap();
    let net = &p.network();
    let mut out = Vec::new();
    for (vname, r) in vessels.iter().zip(&refs) {
        let v = net.index(vname).unwrap();
        let vs = net.vessel(v);
        let n = tr.n_nodes[v];
        // openBF's middle cell round(M/2) (Julia rounds half to even), centred at (i - 1/2) L/M
        let cells = vs.mesh().n_elements();
        let i = match cells % 4 {
            1 => cells / 2,     // (4k + 1)/2 = 2k + 1/2 -> 2k
            3 => cells / 2 + 1, // (4k + 3)/2 = 2k + 3/2 -> 2k + 2
            _ => cells / 2,
        };
        let z = (i as f64 - 0.5) / cells as f64 * vs.mesh().length();
        let (e, s) = vs.mesh().locate(z).unwrap();
        let at = |f: &[f64], k: usize| (1.0 - s) * f[k * n + e] + s * f[k * n + e + 1];
        let pres: Vec<f64> = (0..tr.t.len())
            .map(|k| {
                let row = &tr.area[v][k * n..(k + 1) * n];
                let pr = vs.pressure(row);
                (1.0 - s) * pr[e] + s * pr[e + 1]
            })
            .collect();
        let (mut dp, mut dq) = (0.0, 0.0);
        let (mut pmin, mut pmax, mut qmax) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
        for &[t, p_ob, q_ob] in r {
            let k = tr.t.partition_point(|&x| x <= t).clamp(1, tr.t.len() - 1) - 1;
            let w = (t - tr.t[k]) / (tr.t[k + 1] - tr.t[k]);
            let p_tg = ((1.0 - w) * pres[k] + w * pres[k + 1]) / 10.0; // Pa
            let q_tg = ((1.0 - w) * at(&tr.flux[v], k) + w * at(&tr.flux[v], k + 1)) * 1e-6; // m^3/s
            dp += (p_tg - p_ob).powi(2);
            dq += (q_tg - q_ob).powi(2);
            pmin = pmin.min(p_ob);
            pmax = pmax.max(p_ob);
            qmax = qmax.max(q_ob.abs());
        }
        let nr = r.len() as f64;
        out.push((
            vname.to_string(),
            100.0 * (dp / nr).sqrt() / (pmax - pmin),
            100.0 * (dq / nr).sqrt() / qmax,
        ));
    }
    for (v, ep, eq) in &out {
        println!("openBF {model} {v}: RMS dP = {ep:.2} % of the pulse pressure, RMS dQ = {eq:.2} % of max |Q|");
    }
    out
}

/// tg1d against openBF's own stored results (openBF `test/ref_cca.jls`, `test/ref_ibif.jls`):
/// the common carotid artery (one vessel, wk3) and the iliac bifurcation (static junction, two
/// wk3), pressure and flow at the middle of every vessel over openBF's last cycle.
#[test]
fn agrees_with_openbf_results_for_cca_and_ibif() {
    for (v, ep, eq) in compare("cca", "cca.yaml", &["common_carotid_artery"])
        .into_iter()
        .chain(compare("ibif", "ibif.yaml", &["parent", "d1", "d2"]))
    {
        assert!(ep < 3.0 && eq < 6.0, "{v}: {ep} % {eq} %");
    }
}

/// The same against openBF's ADAN56 results (`test/ref_adan56.jls`), six vessels along the
/// aorta and its branches. Long (six cycles of 77 vessels): `cargo test -p tg1d-tests --test
/// openbf -- --ignored --nocapture`.
#[test]
#[ignore]
fn agrees_with_openbf_results_for_adan56() {
    let vessels = [
        "aortic_arch_I",
        "thoracic_aorta_II",
        "abdominal_aorta_V",
        "common_carotid_R",
        "common_iliac_R",
        "radial_R",
    ];
    for (v, ep, eq) in compare("adan56", "adan56.yaml", &vessels) {
        assert!(ep.is_finite() && eq.is_finite(), "{v}");
    }
    // openBF HEAD's vessel.jl tapers the radius by (Rd - Rp) dx only (radius_slope = (Rd - Rp) /
    // (M - 1) times (i - 1) dx): its vessels are practically untapered at Rp. The same file
    // with Rd = Rp isolates that difference.
    let mut rp = String::new();
    let untapered: String = read("adan56.yaml")
        .lines()
        .map(|l| {
            if let Some(x) = l.trim().strip_prefix("Rp:") {
                rp = x.trim().to_string();
            }
            if l.trim().starts_with("Rd:") {
                format!("    Rd: {rp}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let m = openbf::load_model_str(&untapered, &data(), "adan56 (Rd = Rp)", None, None).unwrap();
    println!("with Rd = Rp (openBF's effective geometry):");
    for (v, ep, eq) in compare_model("adan56", &m, &vessels) {
        assert!(ep.is_finite() && eq.is_finite(), "{v}");
    }
}

#[test]
fn circle_of_willis_loads_with_its_loops() {
    // Alastruey et al. 2007 (openBF models/alastruey2007): 33 vessels, the circle closes loops,
    // so some nodes join two parents and one child (static, as openBF's anastomosis)
    let p = load(&file("circle_of_willis.yaml"), None, Some(1)).unwrap();
    assert_eq!(p.network().len(), 33);
    assert_eq!(p.network().spec().outlets.len(), 11);
    let (total, stat) = junction_kinds(&p);
    assert_eq!(total, 0);
    let mut want = vec![(1, 2); 14];
    want.extend([(2, 1); 4]);
    want.sort();
    assert_eq!(stat, want);
}

/// tg1d against openBF's Circle of Willis results (`test/ref_circle_of_willis.jls`, cycle 9).
/// The file as docs/model.md §10 reads it, then as openBF HEAD ran it: HEAD's `vessel.jl` reads
/// `gamma_profile` only (the file's `gamma profile: 9` is ignored: 2), and turns `R1` without
/// `R2` into a wk3 with `R1` kept and `R2 = R1 - rho c0 / A0` (the older code, and docs/model.md §10,
/// keep the resistance `R1` alone). Long: run with `-- --ignored --nocapture`.
#[test]
#[ignore]
fn agrees_with_openbf_results_for_circle_of_willis() {
    use tg1d_core::forward::Side;
    let vessels = [
        "1-Ascendingaorta",
        "6-R-commoncarotid",
        "22-Basilar",
        "24-R-MCA",
        "31-ACoA",
        "20-R-PCoA",
    ];
    for (v, ep, eq) in compare("circle_of_willis", "circle_of_willis.yaml", &vessels) {
        assert!(ep.is_finite() && eq.is_finite(), "{v}");
    }
    let text = read("circle_of_willis.yaml").replace("gamma profile: 9", "gamma_profile: 2");
    let mut m =
        openbf::load_model_str(&text, &data(), "circle_of_willis (openBF HEAD)", None, None)
            .unwrap();
    let mut net = m.problem.network().clone();
    for v in 0..net.len() {
        if let Some(Condition::Windkessel(w)) = net.condition(v, Side::Outlet).cloned() {
            let vs = net.vessel(v);
            let n = vs.a0().len() - 1;
            let z0 = vs.rho() * (vs.beta0()[n] * 0.5 / vs.rho()).sqrt() / vs.a0()[n];
            let wk = Windkessel::new(w.r2, w.c, w.r2 - z0, w.p_out).unwrap();
            net = net
                .with_condition(v, Side::Outlet, Condition::Windkessel(wk))
                .unwrap();
        }
    }
    m.problem = m.problem.clone().with_network(net).unwrap();
    println!("as openBF HEAD runs it (gamma 2, R2 = R1 - Z0):");
    for (v, ep, eq) in compare_model("circle_of_willis", &m, &vessels) {
        assert!(ep.is_finite() && eq.is_finite(), "{v}");
    }
}

/// `MeshRule::Balanced` (docs/model.md §10): every vessel coarsened (never refined) until its
/// CFL number reaches the fastest vessel's margin; the same network, the same `dt`, fewer nodes,
/// every vessel stable at that `dt`; a short run gives values.
#[test]
fn balanced_meshes_keep_the_time_step_and_the_stability_with_fewer_nodes() {
    use openbf::{load_model_with, stable_dt, vessel_dt, LoadOptions, MeshRule};
    let opts = |mesh| LoadOptions {
        dt: None,
        n_cycles: Some(1),
        mesh,
    };
    let a = load_model_with(&file("adan56.yaml"), &opts(MeshRule::OpenBf)).unwrap();
    let b = load_model_with(&file("adan56.yaml"), &opts(MeshRule::Balanced)).unwrap();
    let (na, nb) = (a.problem.network(), b.problem.network());
    assert_eq!(a.problem.dt(), b.problem.dt());
    assert_eq!(na.len(), nb.len());
    let nodes = |n: &tg1d_core::network::Network| -> usize {
        (0..n.len()).map(|v| n.vessel(v).mesh().n_nodes()).sum()
    };
    println!(
        "ADAN56: {} nodes on openBF's meshes, {} balanced (dt {:.4e} s)",
        nodes(na),
        nodes(nb),
        b.problem.dt()
    );
    assert!(nodes(nb) < nodes(na));
    // every vessel: no finer than openBF's, stable at dt, and at the margin unless capped
    for v in 0..na.len() {
        let (va, vb) = (na.vessel(v), nb.vessel(v));
        assert_eq!(na.name(v), nb.name(v));
        assert!(vb.mesh().n_elements() <= va.mesh().n_elements());
        assert!(vb.mesh().n_elements() >= 5.min(va.mesh().n_elements()));
        assert!(
            (vb.mesh().z()[vb.mesh().n_nodes() - 1] - va.mesh().z()[va.mesh().n_nodes() - 1]).abs()
                < 1e-12
        );
    }
    assert!(stable_dt(nb) >= b.problem.dt() * (1.0 - 1e-12));
    let m = 0.0;
    let tight = (0..nb.len())
        .filter(|&v| nb.vessel(v).mesh().n_elements() > 5)
        .map(|v| b.problem.dt() / vessel_dt(nb.vessel(v), m))
        .fold(0.0, f64::max);
    assert!(tight > 0.5, "some vessel is near the margin ({tight})");
    assert!(
        b.notes.iter().any(|n| n.contains("meshes balanced")),
        "{:?}",
        b.notes
    );
    let short = NetProblem::new(nb.clone(), b.problem.dt(), 400, None).unwrap();
    let tr = simulate_network(&short, 100).unwrap();
    assert!(tr.flux.iter().flatten().all(|q| q.is_finite()));
}
