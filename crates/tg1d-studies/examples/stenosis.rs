//! Locating a stenosis and a stiff segment: `area0` and `beta0` estimated at every node from
//! noisy area/flux measurements, with smoothness regularization whose weight is chosen by the
//! discrepancy principle; then the identifiability of what the data determine.
//!
//! `cargo run --release -p tg1d-studies --example stenosis` (about 2 minutes on 2 cores), then
//! `.venv/bin/python scripts/plot_stenosis.py` for the figures. CSVs go to `out/stenosis/`.
//! Results and their meaning: docs/identifiability.md.
//!
//! Set `STENOSIS_QUICK=1` to skip the L-curve run and the 3-section discrepancy search.
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::time::Instant;
use tg1d_core::adjoint::{tangent, InputVector};
use tg1d_core::identify::{identifiability, sensitivity_maps, Identifiability, Noise};
use tg1d_core::model::{Condition, Problem, Series, Vessel};
use tg1d_core::observe::Observations;
use tg1d_core::optim::regularization::{choose_gamma, GammaChoice, GridOptions, Method};
use tg1d_core::optim::{Bounds, EstimateOptions, EstimateResult, GlobalSearch, Regularization};
use tg1d_core::params::Param;
use tg1d_core::Mesh;
use tg1d_studies::study::add_noise;

// ---------------------------------------------------------------- the vessel and the truth

/// rest area of the healthy vessel (radius 0.5)
const A0_REF: f64 = PI * 0.25;
/// the paper's beta: background beta0 = 2 rho A0_REF beta
const BETA: f64 = 1.87e5;
const RHO: f64 = 1.0;
const KR: f64 = 8.0 * PI * 0.03;
const DT: f64 = 1e-5;
/// 20 ms: the pulse crosses the 4 cm vessel (c ~ 3.8 m/s) and the reflections of the stiff
/// segment come back to the inlet
const N_STEPS: usize = 2000;
/// a measurement every 20 steps (2e-4 s): 100 instants t = 0 .. 0.0198
const EVERY: usize = 20;
/// stenosis: 30 % area reduction at its centre, cos^2 profile 0.5 cm wide
const STEN_CENTRE: f64 = 1.8;
const STEN_WIDTH: f64 = 0.5;
const STEN_DEPTH: f64 = 0.3;
/// stiff segment: beta0 + 50 % on [2.9, 3.9] (half-height), cos ramps 0.3 cm wide
const STIFF_LO: f64 = 2.9;
const STIFF_HI: f64 = 3.9;
const STIFF_RAMP: f64 = 0.3;
const STIFF_GAIN: f64 = 0.5;
/// inlet flux pulse: 27 cm^3/s half-sine over 3 ms (about docs/model.md §7's 10 mmHg pulse)
const Q_AMPLITUDE: f64 = 27.0;
const Q_DURATION: f64 = 0.003;

fn beta0_ref() -> f64 {
    2.0 * RHO * A0_REF * BETA
}

/// cos^2 bump of width `w` centred at `c` (1 at the centre, 0 outside).
fn bump(z: f64, c: f64, w: f64) -> f64 {
    let x = (z - c) / w;
    if x.abs() < 0.5 {
        (PI * x).cos().powi(2)
    } else {
        0.0
    }
}

/// 1 on [a, b] with cosine ramps of width e centred at a and b.
fn plateau(z: f64, a: f64, b: f64, e: f64) -> f64 {
    let s = |x: f64| {
        if x <= 0.0 {
            0.0
        } else if x >= 1.0 {
            1.0
        } else {
            0.5 - 0.5 * (PI * x).cos()
        }
    };
    s((z - a + e / 2.0) / e).min(s((b + e / 2.0 - z) / e))
}

fn mesh() -> Mesh {
    Mesh::uniform(0.5, 4.0, 128).expect("mesh")
}

fn true_fields(z: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let a0 = z
        .iter()
        .map(|&z| A0_REF * (1.0 - STEN_DEPTH * bump(z, STEN_CENTRE, STEN_WIDTH)))
        .collect();
    let b0 = z
        .iter()
        .map(|&z| beta0_ref() * (1.0 + STIFF_GAIN * plateau(z, STIFF_LO, STIFF_HI, STIFF_RAMP)))
        .collect();
    (a0, b0)
}

fn problem(a0: Vec<f64>, b0: Vec<f64>) -> Problem {
    let v = Vessel::builder(mesh(), a0)
        .beta0(b0)
        .friction(KR)
        .density(RHO)
        .build()
        .expect("vessel");
    let t: Vec<f64> = (0..=N_STEPS).map(|k| k as f64 * DT).collect();
    let q: Vec<f64> = t
        .iter()
        .map(|&t| {
            if t < Q_DURATION {
                Q_AMPLITUDE * (PI * t / Q_DURATION).sin()
            } else {
                0.0
            }
        })
        .collect();
    let inlet = Condition::Flux(Series::new("inlet flux", t, q, false).expect("series"));
    Problem::new(v, inlet, Condition::NonReflecting, DT, N_STEPS, None).expect("problem")
}

/// Area and flux of `p` at the 33 sections `0.5 + j/8` (nodes 4j) and 100 instants (100 x 33).
fn sample(p: &Problem) -> (Vec<f64>, Vec<f64>) {
    let tr = tg1d_core::forward::simulate(p, EVERY).expect("simulate");
    let n = tr.n_nodes;
    let (mut a, mut q) = (Vec::new(), Vec::new());
    for k in 0..100 {
        for j in 0..33 {
            a.push(tr.area[k * n + 4 * j]);
            q.push(tr.flux[k * n + 4 * j]);
        }
    }
    (a, q)
}

fn observations(sections: &[usize], area: &[f64], flux: &[f64]) -> Observations {
    let (mut a, mut q) = (Vec::new(), Vec::new());
    for k in 0..100 {
        for &j in sections {
            a.push(area[k * 33 + j]);
            q.push(flux[k * 33 + j]);
        }
    }
    Observations::new(
        sections.iter().map(|&j| 0.5 + j as f64 / 8.0).collect(),
        (0..100).map(|k| (k * EVERY) as f64 * DT).collect(),
        a,
        q,
        vec![1.0],
        vec![0.1],
    )
    .expect("observations")
}

fn range(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - v.iter().cloned().fold(f64::INFINITY, f64::min)
}

// ---------------------------------------------------------------- what the estimate says

/// Stenosis found in an area profile: centre (parabola through the minimum and its neighbours),
/// depth `1 - min / A0_REF`, width at half depth.
struct Found {
    centre: f64,
    depth: f64,
    width: f64,
}

fn find_stenosis(z: &[f64], a0: &[f64]) -> Found {
    let h = z[1] - z[0];
    let i = (1..a0.len() - 1)
        .min_by(|&a, &b| a0[a].total_cmp(&a0[b]))
        .unwrap_or(1);
    let (fm, f0, fp) = (a0[i - 1], a0[i], a0[i + 1]);
    let den = fm - 2.0 * f0 + fp;
    let s = if den > 0.0 {
        (0.5 * (fm - fp) / den).clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let amin = f0 - 0.25 * (fm - fp) * s;
    let depth = 1.0 - amin / A0_REF;
    let half = A0_REF * (1.0 - depth / 2.0);
    let cross = |range: &mut dyn Iterator<Item = usize>| -> f64 {
        for k in range {
            let (a, b) = (k, if k > i { k - 1 } else { k + 1 });
            if a0[a] >= half && a0[b] < half {
                return z[a] + (z[b] - z[a]) * (a0[a] - half) / (a0[a] - a0[b]);
            }
        }
        f64::NAN
    };
    let left = cross(&mut (0..i).rev());
    let right = cross(&mut (i + 1..a0.len()));
    Found {
        centre: z[i] + s * h,
        depth,
        width: right - left,
    }
}

/// Stiff segment found in a beta0 profile: the half-height crossings around the maximum and the
/// mean gain over the central half.
struct Stiff {
    lo: f64,
    hi: f64,
    /// mean of `beta0 / beta0_REF - 1` over the central half of the found segment
    gain: f64,
    /// the same over the true plateau (where the truth is +50 %)
    gain_on_truth: f64,
    peak: f64,
}

fn find_stiff(z: &[f64], b0: &[f64]) -> Stiff {
    let i = (0..b0.len())
        .max_by(|&a, &b| b0[a].total_cmp(&b0[b]))
        .unwrap_or(0);
    let peak = b0[i] / beta0_ref() - 1.0;
    // half height between the background and the plateau: the median gain over the upper part
    let half = beta0_ref() * (1.0 + 0.5 * peak);
    let cross = |it: &mut dyn Iterator<Item = usize>, toward_lower: bool| -> f64 {
        for k in it {
            let b = if toward_lower { k - 1 } else { k + 1 };
            if b0[k] >= half && b0[b] < half {
                return z[k] + (z[b] - z[k]) * (b0[k] - half) / (b0[k] - b0[b]);
            }
        }
        f64::NAN
    };
    let lo = cross(&mut (1..=i).rev(), true);
    let hi = cross(&mut (i..b0.len() - 1), false);
    let (c, w) = (0.5 * (lo + hi), 0.25 * (hi - lo));
    let inner: Vec<f64> = z
        .iter()
        .zip(b0)
        .filter(|(z, _)| (**z - c).abs() <= w)
        .map(|(_, b)| b / beta0_ref() - 1.0)
        .collect();
    let gain = if inner.is_empty() {
        f64::NAN
    } else {
        inner.iter().sum::<f64>() / inner.len() as f64
    };
    let (pa, pb) = (STIFF_LO + STIFF_RAMP / 2.0, STIFF_HI - STIFF_RAMP / 2.0);
    let on: Vec<f64> = z
        .iter()
        .zip(b0)
        .filter(|(z, _)| **z >= pa && **z <= pb)
        .map(|(_, b)| b / beta0_ref() - 1.0)
        .collect();
    let gain_on_truth = on.iter().sum::<f64>() / on.len().max(1) as f64;
    Stiff {
        lo,
        hi,
        gain,
        gain_on_truth,
        peak,
    }
}

// ---------------------------------------------------------------- identifiability of a coarse basis

/// Gauss–Newton analysis of arbitrary directions in the input space (a coarse piecewise-linear
/// basis, scale factors, or the nodal fields in relative units): columns from the tangent-linear
/// model, then the algebra of [`identifiability`]: `H = S^T W S`, covariance
/// `H^+ (S^T W Sigma W S) H^+`. With `reg` (the Hessian of the Tikhonov term in the same
/// coordinates) also the covariance of the regularized estimate, `(H + reg)^-1 G (H + reg)^-1`
/// (noise propagation only; the smoothing bias is not in it).
struct Analysis {
    names: Vec<String>,
    eigenvalues: Vec<f64>,
    std_errors: Vec<f64>,
    correlations: Vec<f64>,
    std_errors_reg: Vec<f64>,
}

fn analyze_directions(
    p: &Problem,
    obs: &Observations,
    noise: &Noise,
    dirs: &[(String, InputVector)],
    reg: Option<&nalgebra::DMatrix<f64>>,
) -> Analysis {
    use nalgebra::{DMatrix, SymmetricEigen};
    let m = obs.nt() * obs.nz();
    let mut w = Vec::with_capacity(2 * m);
    let mut s = Vec::with_capacity(2 * m);
    for k in 0..m {
        w.push(if obs.area()[k].is_finite() {
            obs.weight_area()[k]
        } else {
            0.0
        });
        s.push(noise.area);
    }
    for k in 0..m {
        w.push(if obs.flux()[k].is_finite() {
            obs.weight_flux()[k]
        } else {
            0.0
        });
        s.push(noise.flux);
    }
    let np = dirs.len();
    let rows = w.len();
    // weighted sensitivities W^(1/2) S (rows x np), and W Sigma^(1/2) S
    let mut ws = DMatrix::<f64>::zeros(rows, np);
    let mut wss = DMatrix::<f64>::zeros(rows, np);
    for (c, (_, d)) in dirs.iter().enumerate() {
        let t = tangent(p, obs, d).expect("tangent");
        for (k, v) in t.d_area.iter().chain(&t.d_flux).enumerate() {
            ws[(k, c)] = w[k] * v;
            wss[(k, c)] = w[k] * w[k] * s[k] * v;
        }
    }
    let h = ws.transpose() * &ws;
    let g = wss.transpose() * &wss;
    let eig = SymmetricEigen::new(h.clone());
    let mut ev: Vec<f64> = eig.eigenvalues.iter().cloned().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    let hinv = h
        .clone()
        .pseudo_inverse(ev[0].abs() * 1e-14 * np as f64)
        .expect("pinv");
    let cov = &hinv * &g * &hinv;
    let se: Vec<f64> = (0..np).map(|i| cov[(i, i)].max(0.0).sqrt()).collect();
    let mut corr = vec![0.0; np * np];
    for a in 0..np {
        for b in 0..np {
            corr[a * np + b] = cov[(a, b)] / (se[a] * se[b]).max(f64::MIN_POSITIVE);
        }
    }
    let std_errors_reg = match reg {
        Some(r) => {
            let hr = (&h + r)
                .try_inverse()
                .expect("H + regularization is invertible");
            let c = &hr * &g * &hr;
            (0..np).map(|i| c[(i, i)].max(0.0).sqrt()).collect()
        }
        None => Vec::new(),
    };
    Analysis {
        names: dirs.iter().map(|d| d.0.clone()).collect(),
        eigenvalues: ev,
        std_errors: se,
        correlations: corr,
        std_errors_reg,
    }
}

/// The nodal fields in relative units: directions `A0_REF e_i` (the rest initial state tied to
/// A0) and `beta0_REF e_i`.
fn nodal_basis(p: &Problem) -> Vec<(String, InputVector)> {
    let n = p.vessel().mesh().n_nodes();
    let mut dirs = Vec::with_capacity(2 * n);
    for i in 0..n {
        let mut d = InputVector::zeros_for(p);
        d.a0[i] = A0_REF;
        d.initial_area[i] = A0_REF;
        dirs.push((format!("A0[{i}]"), d));
    }
    for i in 0..n {
        let mut d = InputVector::zeros_for(p);
        d.beta0[i] = beta0_ref();
        dirs.push((format!("beta0[{i}]"), d));
    }
    dirs
}

/// Hessian of `gamma/2 sum_blocks ||D c_b||^2` for the nodal relative coefficients (the Tikhonov
/// term of `estimate`, whose scale `s` is A0_REF / beta0_REF for the uniform prior).
fn smoothness_hessian(n: usize, gamma: f64) -> nalgebra::DMatrix<f64> {
    let mut r = nalgebra::DMatrix::<f64>::zeros(2 * n, 2 * n);
    for b in 0..2 {
        for i in 0..n - 1 {
            let (p, q) = (b * n + i, b * n + i + 1);
            r[(p, p)] += gamma;
            r[(q, q)] += gamma;
            r[(p, q)] -= gamma;
            r[(q, p)] -= gamma;
        }
    }
    r
}

/// Hat functions on `k + 1` equally spaced knots over the vessel, for A0 (with the rest initial
/// state tied to it) and for beta0: directions `d input / d c_m` of `A0 = sum c_m phi_m`.
fn coarse_basis(p: &Problem, k: usize) -> Vec<(String, InputVector)> {
    let z = p.vessel().mesh().z();
    let (z0, len) = (z[0], p.vessel().mesh().length());
    let hat = |m: usize, zz: f64| -> f64 {
        (1.0 - ((zz - z0) / len * k as f64 - m as f64).abs()).max(0.0)
    };
    let mut dirs = Vec::new();
    for (field, is_area) in [("A0", true), ("beta0", false)] {
        for m in 0..=k {
            let mut d = InputVector::zeros_for(p);
            for (i, &zz) in z.iter().enumerate() {
                let v = hat(m, zz);
                if is_area {
                    d.a0[i] = v * A0_REF;
                    d.initial_area[i] = v * A0_REF;
                } else {
                    d.beta0[i] = v * beta0_ref();
                }
            }
            dirs.push((format!("{field}@{:.2}", z0 + len * m as f64 / k as f64), d));
        }
    }
    dirs
}

// ---------------------------------------------------------------- the run

struct Case {
    label: &'static str,
    sections: Vec<usize>,
}

/// discrepancy safety factor
const TAU: f64 = 1.0;

fn estimate_opts() -> EstimateOptions {
    EstimateOptions {
        max_iter: 400,
        gtol: 1e-9,
        ftol: 1e-12,
        maxcor: 20,
        global_search: GlobalSearch::Off,
        regularization: Regularization::Smooth(1.0),
        ..Default::default()
    }
}

fn bounds() -> Vec<Bounds> {
    vec![
        Bounds {
            param: Param::Area0,
            lo: vec![0.3 * A0_REF],
            hi: vec![1.5 * A0_REF],
        },
        Bounds {
            param: Param::Beta0,
            lo: vec![0.3 * beta0_ref()],
            hi: vec![3.0 * beta0_ref()],
        },
    ]
}

fn write(path: &str, s: &str) {
    std::fs::write(path, s).unwrap_or_else(|e| panic!("writing {path}: {e}"));
}

fn print_identifiability(title: &str, id: &Identifiability) {
    println!(
        "{title}: eigenvalues of the Gauss-Newton matrix {:?}, condition {:.3e}",
        id.eigenvalues
            .iter()
            .map(|v| format!("{v:.3e}"))
            .collect::<Vec<_>>(),
        id.condition
    );
    let p = id.theta.len();
    for i in 0..p {
        let corr: Vec<String> = (0..p)
            .map(|j| format!("{:+.3}", id.correlations[i * p + j]))
            .collect();
        println!(
            "  {:9} = {:.5e}  std error {:.3e} ({:.2e} relative)  correlations [{}]",
            id.names[i],
            id.theta[i],
            id.std_errors[i],
            id.std_errors[i] / id.theta[i].abs(),
            corr.join(", ")
        );
    }
}

fn main() {
    let quick = std::env::var("STENOSIS_QUICK").is_ok();
    let out = "out/stenosis";
    std::fs::create_dir_all(out).expect("out dir");
    let z = mesh().z().to_vec();
    let n = z.len();
    let h = z[1] - z[0];
    let (a_true, b_true) = true_fields(&z);
    let truth = problem(a_true.clone(), b_true.clone());
    let t0 = Instant::now();
    let (area, flux) = sample(&truth);
    println!(
        "truth: {} nodes, {} steps, run in {:.1} ms",
        n,
        N_STEPS,
        t0.elapsed().as_secs_f64() * 1e3
    );
    let (sd_a, sd_q) = (0.01 * range(&area), 0.01 * range(&flux));
    let na = add_noise(&area, 0.01, 1);
    let nq = add_noise(&flux, 0.01, 2);
    let noise = Noise {
        area: sd_a,
        flux: sd_q,
        pressure: 0.0,
        split: 0.0,
    };
    println!("noise: sd(A) = {sd_a:.4e} cm^2, sd(Q) = {sd_q:.4e} cm^3/s (1 % of the ranges over the 33 x 100 data)");
    let base = problem(vec![A0_REF; n], vec![beta0_ref(); n]);
    let bounds = bounds();
    let opts = estimate_opts();
    let ft = find_stenosis(&z, &a_true);
    let st = find_stiff(&z, &b_true);

    let cases = [
        Case {
            label: "33",
            sections: (0..33).collect(),
        },
        Case {
            label: "3",
            sections: vec![0, 16, 32],
        },
    ];
    let mut summary = String::new();
    // per case: A0, beta0 estimates, their standard errors (regularized, then least squares)
    let mut profiles: Vec<[Vec<f64>; 6]> = Vec::new();
    for case in &cases {
        let obs = observations(&case.sections, &na, &nq);
        println!("\n=== {} sections x 100 instants ===", case.label);
        let m = Method::Discrepancy {
            tau: TAU,
            grid: GridOptions {
                factor: 10.0,
                ..Default::default()
            },
            max_bisections: 4,
            rtol: 0.2,
        };
        let c: GammaChoice =
            choose_gamma(&base, &obs, &bounds, &noise, &opts, &m).expect("choose_gamma");
        println!("{}", c.message);
        println!(
            "E = sum w^2 sigma^2 = {:.4e}, target 2J <= tau E = {:.4e} (tau = {TAU})",
            c.noise_level, c.target
        );
        println!("| gamma | 2J / E | R | passes | centre | depth | stiff gain (true plateau) | iterations | evaluations | time (s) |");
        println!("|---:|---:|---:|:---:|---:|---:|---:|---:|---:|---:|");
        let mut csv = String::from(
            "gamma,J,J_rel,R,2J_over_E,passes,centre,depth,stiff_gain,nit,nfev,seconds\n",
        );
        for p in &c.path {
            let f = find_stenosis(&z, &p.x[..n]);
            let s = find_stiff(&z, &p.x[n..]);
            println!(
                "| {:.3e} | {:.4} | {:.3e} | {} | {:.4} | {:.1} % | {:+.1} % | {} | {} | {:.1} |",
                p.gamma,
                2.0 * p.j / c.noise_level,
                p.r,
                if p.passes { "yes" } else { "no" },
                f.centre,
                100.0 * f.depth,
                100.0 * s.gain_on_truth,
                p.summary.nit,
                p.summary.nfev,
                p.summary.seconds
            );
            let _ = writeln!(
                csv,
                "{:e},{:e},{:e},{:e},{:e},{},{:.5},{:.5},{:.5},{},{},{:.3}",
                p.gamma,
                p.j,
                p.j_rel,
                p.r,
                2.0 * p.j / c.noise_level,
                p.passes as u8,
                f.centre,
                f.depth,
                s.gain_on_truth,
                p.summary.nit,
                p.summary.nfev,
                p.summary.seconds
            );
        }
        write(&format!("{out}/path_{}.csv", case.label), &csv);
        let r: &EstimateResult = &c.result;
        let (a_est, b_est) = (&r.x[..n], &r.x[n..]);
        let f = find_stenosis(&z, a_est);
        let s = find_stiff(&z, b_est);
        println!(
            "stenosis: centre {:.4} cm (truth {:.4}, error {:+.4} cm = {:+.2} elements), depth {:.2} % (truth {:.2} %, relative error {:+.1} %), width at half depth {:.3} cm (truth {:.3})",
            f.centre, ft.centre, f.centre - ft.centre, (f.centre - ft.centre) / h, 100.0 * f.depth, 100.0 * ft.depth,
            100.0 * (f.depth / ft.depth - 1.0), f.width, ft.width
        );
        println!(
            "stiff segment: half-height edges [{:.3}, {:.3}] cm (truth [{:.3}, {:.3}]; NaN: no edge), mean gain over its central half {:+.1} %, over the true plateau {:+.1} %, peak {:+.1} % (truth {:+.1} %)",
            s.lo, s.hi, st.lo, st.hi, 100.0 * s.gain, 100.0 * s.gain_on_truth, 100.0 * s.peak, 100.0 * st.gain
        );
        let total_it: u64 = c.path.iter().map(|p| p.summary.nit).sum();
        println!(
            "gamma = {:.4e} ({} estimations): {} iterations / {} evaluations at the chosen gamma ({:.1} s), {} iterations in all; search {:.1} s",
            c.gamma, c.path.len(), r.nit, r.nfev, c.path[c.chosen].summary.seconds, total_it, c.seconds
        );
        let _ = writeln!(
            summary,
            "{},{:e},{:e},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{},{},{},{:.2},{:.2}",
            case.label, c.gamma, c.noise_level, f.centre, ft.centre, f.depth, ft.depth, s.lo, s.hi, s.gain, s.gain_on_truth, st.gain, 2.0 * r.misfit.j / c.noise_level,
            r.nit, total_it, c.path.len(), c.path[c.chosen].summary.seconds, c.seconds
        );

        // ---- identifiability at the estimate
        let est = &r.problem;
        let id_s = identifiability(
            est,
            &obs,
            &[Param::Beta1, Param::Alpha, Param::Friction],
            &noise,
        )
        .expect("identifiability");
        print_identifiability("scalars at the estimate (fields fixed)", &id_s);
        // the same with a stiffness scale factor (beta0 -> (1 + s) beta0), relative coefficients
        let mut dirs = Vec::new();
        for name in ["stiffness", "beta1", "alpha", "friction"] {
            let mut d = InputVector::zeros_for(est);
            match name {
                "stiffness" => d.beta0 = est.vessel().beta0().to_vec(),
                "beta1" => d.beta1 = est.vessel().beta1(),
                "alpha" => d.alpha = est.vessel().alpha(),
                _ => d.kr = est.vessel().kr(),
            }
            dirs.push((name.to_string(), d));
        }
        let sc = analyze_directions(est, &obs, &noise, &dirs, None);
        println!(
            "with a stiffness scale (relative coefficients): eigenvalues {:?}",
            sc.eigenvalues
                .iter()
                .map(|v| format!("{v:.3e}"))
                .collect::<Vec<_>>()
        );
        for i in 0..4 {
            let corr: Vec<String> = (0..4)
                .map(|j| format!("{:+.3}", sc.correlations[i * 4 + j]))
                .collect();
            println!(
                "  {:9}  relative std error {:.3e}  correlations [{}]",
                sc.names[i],
                sc.std_errors[i],
                corr.join(", ")
            );
        }
        let mut icsv = String::from("set,name,value,std_error_relative\n");
        for i in 0..3 {
            let _ = writeln!(
                icsv,
                "core,{},{:e},{:e}",
                id_s.names[i],
                id_s.theta[i],
                id_s.std_errors[i] / id_s.theta[i].abs()
            );
        }
        for i in 0..4 {
            let _ = writeln!(
                icsv,
                "with_stiffness,{},NaN,{:e}",
                sc.names[i], sc.std_errors[i]
            );
        }
        write(&format!("{out}/scalars_{}.csv", case.label), &icsv);
        // the core's identifiability on the nodal fields works in absolute units (A0 ~ 1,
        // beta0 ~ 3e5): its pseudo-inverse tolerance then treats the whole beta0 subspace as null.
        // The nodal analysis below uses relative units instead.
        let t1 = Instant::now();
        let an = analyze_directions(
            est,
            &obs,
            &noise,
            &nodal_basis(est),
            Some(&smoothness_hessian(n, c.gamma)),
        );
        let ev = &an.eigenvalues;
        let big = ev[0];
        let count = |r: f64| ev.iter().filter(|&&v| v > r * big).count();
        println!(
            "nodal area0 + beta0, relative units ({} components, {:.1} s): eigenvalues {:.3e} .. {:.3e} (condition {:.2e}); above 1e-2, 1e-4, 1e-6, 1e-8 of the largest: {}, {}, {}, {}",
            ev.len(), t1.elapsed().as_secs_f64(), big, ev[ev.len() - 1], big / ev[ev.len() - 1], count(1e-2), count(1e-4), count(1e-6), count(1e-8)
        );
        let se_a = an.std_errors[..n].to_vec();
        let se_b = an.std_errors[n..].to_vec();
        let median = |v: &[f64]| {
            let mut w = v.to_vec();
            w.sort_by(|a, b| a.total_cmp(b));
            w[w.len() / 2]
        };
        let mm = |v: &[f64]| {
            (
                v.iter().cloned().fold(f64::INFINITY, f64::min),
                v.iter().cloned().fold(0.0, f64::max),
            )
        };
        let (a_lo, a_hi) = mm(&se_a);
        let (b_lo, b_hi) = mm(&se_b);
        println!("nodal standard errors, unregularized least squares (relative): A0 median {:.2e} [{a_lo:.2e}, {a_hi:.2e}], beta0 median {:.2e} [{b_lo:.2e}, {b_hi:.2e}]", median(&se_a), median(&se_b));
        let ser_a = an.std_errors_reg[..n].to_vec();
        let ser_b = an.std_errors_reg[n..].to_vec();
        let (a_lo, a_hi) = mm(&ser_a);
        let (b_lo, b_hi) = mm(&ser_b);
        println!("nodal standard errors of the regularized estimate (noise only): A0 median {:.2e} [{a_lo:.2e}, {a_hi:.2e}], beta0 median {:.2e} [{b_lo:.2e}, {b_hi:.2e}]", median(&ser_a), median(&ser_b));
        let mut ecsv = String::from("k,eigenvalue\n");
        for (k, v) in ev.iter().enumerate() {
            let _ = writeln!(ecsv, "{k},{v:e}");
        }
        write(&format!("{out}/eigenvalues_{}.csv", case.label), &ecsv);
        // coarse piecewise-linear representation: 9 knots each for A0 and beta0
        let dirs = coarse_basis(est, 8);
        let co = analyze_directions(est, &obs, &noise, &dirs, None);
        let k = co.names.len() / 2;
        println!("coarse hats (9 knots, coefficients relative to A0_REF / beta0_REF): standard error of each coefficient, correlation A0-beta0 at the same knot");
        println!("| knot z | se A0 | se beta0 | corr(A0, beta0) |");
        println!("|---:|---:|---:|---:|");
        let mut ccsv = String::from("z,se_a0,se_beta0,corr\n");
        for m in 0..k {
            let zk = z[0] + (z[n - 1] - z[0]) * m as f64 / (k - 1) as f64;
            let c = co.correlations[m * 2 * k + (m + k)];
            println!(
                "| {:.2} | {:.2e} | {:.2e} | {:+.3} |",
                zk,
                co.std_errors[m],
                co.std_errors[m + k],
                c
            );
            let _ = writeln!(
                ccsv,
                "{zk},{:e},{:e},{c}",
                co.std_errors[m],
                co.std_errors[m + k]
            );
        }
        println!(
            "coarse eigenvalues {:.2e} .. {:.2e} (condition {:.2e})",
            co.eigenvalues[0],
            co.eigenvalues[co.eigenvalues.len() - 1],
            co.eigenvalues[0] / co.eigenvalues[co.eigenvalues.len() - 1]
        );
        write(&format!("{out}/coarse_{}.csv", case.label), &ccsv);
        // sensitivity maps, at the uniform start and at the estimate
        let (sa0, sb0) = sensitivity_maps(&base, &obs).expect("sensitivity");
        let (ea0, eb0) = sensitivity_maps(est, &obs).expect("sensitivity");
        let mut scsv =
            String::from("z,dJ_dA0_start,dJ_dbeta0_start,dJ_dA0_estimate,dJ_dbeta0_estimate\n");
        for i in 0..n {
            let _ = writeln!(
                scsv,
                "{},{:e},{:e},{:e},{:e}",
                z[i], sa0[i], sb0[i], ea0[i], eb0[i]
            );
        }
        write(&format!("{out}/sensitivity_{}.csv", case.label), &scsv);
        // interior nodes (the two end nodes carry the boundary conditions)
        let inner = 2..n - 2;
        let ia = inner
            .clone()
            .max_by(|&a, &b| sa0[a].total_cmp(&sa0[b]))
            .unwrap_or(0);
        let ib = inner
            .min_by(|&a, &b| sb0[a].total_cmp(&sb0[b]))
            .unwrap_or(0);
        println!(
            "sensitivity maps at the uniform start: -dJ/dA0 most negative (J falls fastest by narrowing) at z = {:.3}; -dJ/dbeta0 most positive (by stiffening) at z = {:.3}",
            z[ia], z[ib]
        );
        profiles.push([a_est.to_vec(), b_est.to_vec(), ser_a, ser_b, se_a, se_b]);

        // fitted traces at a few sections
        let tr_e = tg1d_core::forward::simulate(est, EVERY).expect("simulate");
        let tr_0 = tg1d_core::forward::simulate(&base, EVERY).expect("simulate");
        let mut dcsv = String::from("t");
        let secs = [0usize, 10, 16];
        for &j in &secs {
            let zz = 0.5 + j as f64 / 8.0;
            let _ = write!(dcsv, ",A_true_{zz},A_noisy_{zz},A_fit_{zz},A_start_{zz}");
        }
        dcsv.push('\n');
        for kk in 0..100 {
            let _ = write!(dcsv, "{:e}", (kk * EVERY) as f64 * DT);
            for &j in &secs {
                let i = 4 * j;
                let _ = write!(
                    dcsv,
                    ",{:e},{:e},{:e},{:e}",
                    area[kk * 33 + j],
                    na[kk * 33 + j],
                    tr_e.area[kk * n + i],
                    tr_0.area[kk * n + i]
                );
            }
            dcsv.push('\n');
        }
        write(&format!("{out}/traces_{}.csv", case.label), &dcsv);

        // the L-curve (every grid point estimated), 33 sections only
        if case.label == "33" && !quick {
            let lm = Method::LCurve {
                grid: GridOptions {
                    gamma_max: Some(1e3),
                    gamma_min: Some(1e-1),
                    factor: 10f64.sqrt(),
                    warm_start: false,
                },
            };
            let lc = choose_gamma(&base, &obs, &bounds, &noise, &opts, &lm).expect("L-curve");
            println!("{} ({:.1} s)", lc.message, lc.seconds);
            let mut lcsv = String::from("gamma,J,R,curvature,2J_over_E,centre,depth\n");
            println!("| gamma | J | R | curvature | 2J / E | depth |");
            println!("|---:|---:|---:|---:|---:|---:|");
            for p in &lc.path {
                let f = find_stenosis(&z, &p.x[..n]);
                println!(
                    "| {:.3e} | {:.4e} | {:.4e} | {:.3} | {:.4} | {:.1} % |",
                    p.gamma,
                    p.j,
                    p.r,
                    p.curvature,
                    2.0 * p.j / lc.noise_level,
                    100.0 * f.depth
                );
                let _ = writeln!(
                    lcsv,
                    "{:e},{:e},{:e},{:e},{:e},{:.5},{:.5}",
                    p.gamma,
                    p.j,
                    p.r,
                    p.curvature,
                    2.0 * p.j / lc.noise_level,
                    f.centre,
                    f.depth
                );
            }
            write(&format!("{out}/lcurve_33.csv",), &lcsv);
            let f = find_stenosis(&z, &lc.result.x[..n]);
            println!(
                "at the L-curve corner: centre {:.4}, depth {:.2} %",
                f.centre,
                100.0 * f.depth
            );
        }
    }
    write(
        &format!("{out}/summary.csv"),
        &format!("sections,gamma,E,centre,centre_true,depth,depth_true,stiff_lo,stiff_hi,stiff_gain,stiff_gain_on_true_plateau,stiff_gain_true,2J_over_E,nit,nit_total,n_estimations,seconds_chosen,seconds_search\n{summary}"),
    );
    let mut pcsv = String::from("z,a0_true,beta0_true");
    for c in &cases {
        let l = c.label;
        let _ = write!(
            pcsv,
            ",a0_est_{l},beta0_est_{l},a0_se_reg_{l},beta0_se_reg_{l},a0_se_ls_{l},beta0_se_ls_{l}"
        );
    }
    pcsv.push('\n');
    for i in 0..n {
        let _ = write!(pcsv, "{},{:e},{:e}", z[i], a_true[i], b_true[i]);
        for p in &profiles {
            for v in p {
                let _ = write!(pcsv, ",{:e}", v[i]);
            }
        }
        pcsv.push('\n');
    }
    write(&format!("{out}/profiles.csv"), &pcsv);
    println!("\nCSVs in {out}/; figures: .venv/bin/python scripts/plot_stenosis.py");
}
