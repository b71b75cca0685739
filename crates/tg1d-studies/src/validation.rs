//! Validation against the published benchmark of Boileau et al. 2015 (see data/reference/).
//!
//! Two single-vessel cases of the benchmark (E. Boileau et al., Int J Numer Method Biomed Eng
//! 31(10):e02732, 2015): test 2, the common carotid artery (CCA), and test 3, the upper thoracic
//! aorta (UTA). Each has periodic inflow at `z = 0` and a three-element Windkessel at `z = L`.
//! The reference data are the 3-D fluid-structure solution of Xiao, Alastruey and Figueroa
//! (2014) over one cycle and the benchmark's 1-D finite-volume (FV) solution over 9 (CCA) or 21
//! (UTA) cycles, at the midpoint: pressure, flow, radius change, and the inlet-outlet pressure
//! drop. This module
//!
//! * loads a case from a directory laid out as `data/reference/` ([`load_case`]),
//! * builds the tg1d problem with the benchmark's parameters ([`build_problem`]),
//! * runs it to the periodic state and compares it with both references using the benchmark's
//!   error measures ([`run_case`], [`errors`]),
//! * calibrates the wall stiffness and the Windkessel values on the 3-D midpoint data
//!   ([`calibrate`]).
//!
//! Units: the model runs in CGS; the waveforms of this module ([`Cycle`]) are in the units of
//! the data files: s, kPa, ml/s, mm.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tg1d_core::adjoint::misfit;
use tg1d_core::error::{Result, Tg1dError};
use tg1d_core::forward::periodic::{run_to_periodic, PeriodicOptions};
use tg1d_core::forward::Trajectory;
use tg1d_core::mesh::Mesh;
use tg1d_core::model::{Condition, Problem, Series, Vessel, Windkessel};
use tg1d_core::observe::{Misfit, Observations};
use tg1d_core::optim::{estimate, Bounds, EstimateOptions, GlobalSearch, Regularization};
use tg1d_core::params::{Param, ParamSet};

/// dyn/cm^2 per kPa.
pub const DYN_PER_KPA: f64 = 1e4;
/// Sampling interval of the reference data files (s).
pub const DATA_DT: f64 = 1e-3;

/// The two single-vessel cases.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Case {
    /// benchmark test 2: common carotid artery
    Cca,
    /// benchmark test 3: upper thoracic aorta
    Uta,
}

impl Case {
    /// Both cases.
    pub const ALL: [Case; 2] = [Case::Cca, Case::Uta];

    /// Short name ("cca", "uta").
    pub fn name(self) -> &'static str {
        match self {
            Case::Cca => "cca",
            Case::Uta => "uta",
        }
    }

    /// Long name.
    pub fn title(self) -> &'static str {
        match self {
            Case::Cca => "common carotid artery (benchmark test 2)",
            Case::Uta => "upper thoracic aorta (benchmark test 3)",
        }
    }

    /// Folder of the case inside the data directory.
    pub fn folder(self) -> &'static str {
        match self {
            Case::Cca => "boileau2015_cca",
            Case::Uta => "boileau2015_uta",
        }
    }

    fn files(self) -> (&'static str, &'static str, &'static str) {
        match self {
            Case::Cca => (
                "B3D_commoncarotid.txt",
                "FV_carotid.dat",
                "inflow_cca_fourier.json",
            ),
            Case::Uta => ("B3D_aortic.txt", "FV_aortic.dat", "inflow_uta_openBF.dat"),
        }
    }

    /// Key of the case in `fv_vs_3d_errors_computed_here.json`.
    fn json_key(self) -> &'static str {
        match self {
            Case::Cca => "cca_mid",
            Case::Uta => "uta_mid",
        }
    }

    /// Parse "cca" / "uta".
    pub fn parse(s: &str) -> Result<Case> {
        match s.to_ascii_lowercase().as_str() {
            "cca" => Ok(Case::Cca),
            "uta" => Ok(Case::Uta),
            _ => Err(Tg1dError::input(
                "case",
                format!("unknown case {s:?}; known: cca, uta"),
            )),
        }
    }
}

/// Physical parameters of a case, in CGS (from the case's `params.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseParams {
    /// vessel length (cm)
    pub length: f64,
    /// diastolic (reference) radius Rd (cm); the rest area of the model is `pi Rd^2`
    pub radius: f64,
    /// wall coefficient `beta0 = (4/3) E h / Rd` (dyn/cm^2)
    pub beta0: f64,
    /// density (g/cm^3)
    pub rho: f64,
    /// kinematic viscosity (cm^2/s)
    pub nu: f64,
    /// reference (diastolic) pressure Pd (dyn/cm^2), the model's `external_pressure`
    pub pd: f64,
    /// the Windkessel of the outlet (CGS)
    pub windkessel: Windkessel,
    /// period of the inflow (s)
    pub period: f64,
}

impl CaseParams {
    /// Rest area `pi Rd^2`.
    pub fn area0(&self) -> f64 {
        PI * self.radius * self.radius
    }

    /// The paper's `beta` (docs/model.md §1): `beta0 = 2 rho A0 beta`.
    pub fn beta(&self) -> f64 {
        self.beta0 / (2.0 * self.rho * self.area0())
    }

    /// Friction `Kr = 2 (zeta + 2) pi nu` of the velocity profile `zeta`.
    pub fn friction(&self, zeta: f64) -> f64 {
        2.0 * (zeta + 2.0) * PI * self.nu
    }

    /// Wave speed at rest `sqrt(beta0 beta1 / rho)` (beta1 = 1/2).
    pub fn wave_speed(&self) -> f64 {
        (0.5 * self.beta0 / self.rho).sqrt()
    }
}

/// One waveform set on a time grid, in the units of the data files: `t` in s, pressure in
/// kPa, flow in ml/s, radius in mm (up to a constant: the error measures use `r - min r`),
/// pressure drop `P(0) - P(L)` in kPa.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Cycle {
    /// times (s)
    pub t: Vec<f64>,
    /// midpoint pressure (kPa)
    pub p: Vec<f64>,
    /// midpoint flow (ml/s)
    pub q: Vec<f64>,
    /// midpoint radius up to a constant (mm)
    pub r: Vec<f64>,
    /// inlet minus outlet pressure (kPa)
    pub dp: Vec<f64>,
}

impl Cycle {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// No samples?
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// `r - min r` over the samples.
    pub fn dr(&self) -> Vec<f64> {
        let m = self.r.iter().cloned().fold(f64::INFINITY, f64::min);
        self.r.iter().map(|r| r - m).collect()
    }

    /// The rows `k0..k1`.
    pub fn slice(&self, k0: usize, k1: usize) -> Cycle {
        Cycle {
            t: self.t[k0..k1].to_vec(),
            p: self.p[k0..k1].to_vec(),
            q: self.q[k0..k1].to_vec(),
            r: self.r[k0..k1].to_vec(),
            dp: self.dp[k0..k1].to_vec(),
        }
    }

    /// Linear interpolation at the times `tq`; with `period`, `tq` is wrapped into the grid's
    /// span `[t_0, t_0 + period)` first (the grid must then cover one whole period, both ends
    /// included or the last sample one step short of it).
    pub fn sample(&self, tq: &[f64], period: Option<f64>) -> Result<Cycle> {
        let n = self.t.len();
        if n < 2 {
            return Err(Tg1dError::data(
                "waveform",
                "needs at least 2 samples to interpolate",
            ));
        }
        let (t0, t1) = (self.t[0], self.t[n - 1]);
        let tol = 1e-9 * (t1 - t0).abs().max(1e-300);
        let mut out = Cycle::default();
        for &x in tq {
            let mut tt = x;
            if let Some(per) = period {
                tt = t0 + (x - t0).rem_euclid(per);
                // a grid one step short of the period: wrap the gap onto [t_last, t_0 + period]
                if tt > t1 + tol {
                    let w = (tt - t1) / (t0 + per - t1);
                    let lerp = |v: &[f64]| (1.0 - w) * v[n - 1] + w * v[0];
                    out.t.push(x);
                    out.p.push(lerp(&self.p));
                    out.q.push(lerp(&self.q));
                    out.r.push(lerp(&self.r));
                    out.dp.push(lerp(&self.dp));
                    continue;
                }
            } else if tt < t0 - tol || tt > t1 + tol {
                return Err(Tg1dError::data(
                    "waveform",
                    format!(
                        "t = {x} lies outside the samples [{t0}, {t1}] -- sample inside the data"
                    ),
                ));
            }
            let tt = tt.clamp(t0, t1);
            let k = self.t.partition_point(|&v| v <= tt).clamp(1, n - 1) - 1;
            let w = ((tt - self.t[k]) / (self.t[k + 1] - self.t[k])).clamp(0.0, 1.0);
            let lerp = |v: &[f64]| (1.0 - w) * v[k] + w * v[k + 1];
            out.t.push(x);
            out.p.push(lerp(&self.p));
            out.q.push(lerp(&self.q));
            out.r.push(lerp(&self.r));
            out.dp.push(lerp(&self.dp));
        }
        Ok(out)
    }
}

/// The inflow of a case (ml/s).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Inflow {
    /// closed form `a0 + sum_n a_n sin(2 pi n t / T + phi_n)` (CCA)
    Fourier {
        /// period
        period: f64,
        /// mean
        a0: f64,
        /// (n, a_n, phi_n)
        harmonics: Vec<(f64, f64, f64)>,
    },
    /// samples over one period, the last one at `t = T` equal to the first (UTA)
    Samples {
        /// sample times, `0 .. T`
        t: Vec<f64>,
        /// flow (ml/s)
        q: Vec<f64>,
    },
}

/// How sampled inflow is interpolated between its samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum InflowInterp {
    /// piecewise linear
    Linear,
    /// periodic cubic spline
    Spline,
}

impl Inflow {
    /// The period.
    pub fn period(&self) -> f64 {
        match self {
            Inflow::Fourier { period, .. } => *period,
            Inflow::Samples { t, .. } => t[t.len() - 1] - t[0],
        }
    }

    /// The flow at the times `tq` (wrapped into one period).
    pub fn eval(&self, tq: &[f64], interp: InflowInterp) -> Vec<f64> {
        match self {
            Inflow::Fourier {
                period,
                a0,
                harmonics,
            } => tq
                .iter()
                .map(|&t| {
                    a0 + harmonics
                        .iter()
                        .map(|(n, a, phi)| a * (2.0 * PI * n * t / period + phi).sin())
                        .sum::<f64>()
                })
                .collect(),
            Inflow::Samples { t, q } => {
                let n = t.len() - 1; // intervals; q[n] == q[0]
                let per = t[n] - t[0];
                let m2 = match interp {
                    InflowInterp::Linear => vec![0.0; n],
                    InflowInterp::Spline => periodic_spline_m2(t, q),
                };
                tq.iter()
                    .map(|&x| {
                        let tt = t[0] + (x - t[0]).rem_euclid(per);
                        let k = t.partition_point(|&v| v <= tt).clamp(1, n) - 1;
                        let h = t[k + 1] - t[k];
                        let a = (t[k + 1] - tt) / h;
                        let b = (tt - t[k]) / h;
                        let (mk, mk1) = (m2[k % n], m2[(k + 1) % n]);
                        a * q[k]
                            + b * q[k + 1]
                            + ((a * a * a - a) * mk + (b * b * b - b) * mk1) * h * h / 6.0
                    })
                    .collect()
            }
        }
    }
}

/// Second derivatives of the periodic cubic spline through `(t_i, q_i)`, `i = 0..n` with
/// `q_n = q_0` (n unknowns), solved by Gauss-Seidel on the diagonally dominant cyclic system.
fn periodic_spline_m2(t: &[f64], q: &[f64]) -> Vec<f64> {
    let n = t.len() - 1;
    let h: Vec<f64> = (0..n).map(|i| t[i + 1] - t[i]).collect();
    let hm = |i: usize| h[(i + n - 1) % n];
    let rhs: Vec<f64> = (0..n)
        .map(|i| {
            let (ip, im) = ((i + 1) % n, (i + n - 1) % n);
            6.0 * ((q[ip] - q[i]) / h[i] - (q[i] - q[im]) / hm(i))
        })
        .collect();
    let mut m = vec![0.0; n];
    for _ in 0..200 {
        let mut delta = 0.0f64;
        for i in 0..n {
            let (ip, im) = ((i + 1) % n, (i + n - 1) % n);
            let v = (rhs[i] - hm(i) * m[im] - h[i] * m[ip]) / (2.0 * (hm(i) + h[i]));
            delta = delta.max((v - m[i]).abs());
            m[i] = v;
        }
        if delta < 1e-15 * rhs.iter().fold(1e-300f64, |a, b| a.max(b.abs())) {
            break;
        }
    }
    m
}

/// Time alignment of the references: the 3-D time `t` corresponds to the inflow phase
/// `t + lag`, and the FV cycle compared starts at `fv_cycle_start` (a multiple of the period).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// 3-D time + lag = inflow phase (s)
    pub lag: f64,
    /// start of the FV cycle used (s)
    pub fv_cycle_start: f64,
}

/// The benchmark's FV-vs-3-D error measures as recorded in
/// `fv_vs_3d_errors_computed_here.json` (percent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordedErrors {
    /// pressure (rms, max, sys, dia) %
    pub p: [f64; 4],
    /// flow %
    pub q: [f64; 4],
    /// r - min r %
    pub dr: [f64; 4],
    /// pressure drop %
    pub dp: [f64; 4],
}

/// Everything loaded for one case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseData {
    /// which case
    pub case: Case,
    /// physical parameters (CGS)
    pub params: CaseParams,
    /// the inflow (ml/s)
    pub inflow: Inflow,
    /// 3-D midpoint data, one cycle, on the 3-D time axis
    pub ref3d: Cycle,
    /// the whole FV file (from rest)
    pub fv: Cycle,
    /// time alignment
    pub align: Alignment,
    /// FV-vs-3-D measures recorded with the data
    pub recorded_fv_vs_3d: Option<RecordedErrors>,
}

impl CaseData {
    /// The FV cycle compared, on its own time axis `t - fv_cycle_start` (phase).
    pub fn fv_cycle(&self) -> Cycle {
        let (t0, per) = (self.align.fv_cycle_start, self.params.period);
        let tol = 1e-6 * DATA_DT;
        let k0 = self.fv.t.partition_point(|&t| t < t0 - tol);
        let k1 = self.fv.t.partition_point(|&t| t < t0 + per - tol);
        let mut c = self.fv.slice(k0, k1);
        for t in c.t.iter_mut() {
            *t -= t0;
        }
        c
    }

    /// Mean of the inflow over one period (ml/s), from 10,000 samples (trapezoidal rule,
    /// spectrally accurate for a periodic function).
    pub fn inflow_mean(&self, interp: InflowInterp) -> f64 {
        let per = self.params.period;
        let m = 10_000;
        let t: Vec<f64> = (0..m).map(|k| k as f64 * per / m as f64).collect();
        self.inflow.eval(&t, interp).iter().sum::<f64>() / m as f64
    }

    /// Mean midpoint flow of the FV cycle over the mean of the inflow: at the periodic state
    /// mass conservation makes the two equal, so a ratio away from 1 says the benchmark's
    /// inflow differs from the inflow file (UTA: 0.9976).
    pub fn fv_mean_flow_ratio(&self, interp: InflowInterp) -> f64 {
        let c = self.fv_cycle();
        (c.q.iter().sum::<f64>() / c.q.len() as f64) / self.inflow_mean(interp)
    }

    /// The 3-D instants as inflow phases in `[0, T)`: `(t + lag) mod T`.
    pub fn phase_of_3d(&self) -> Vec<f64> {
        let per = self.params.period;
        self.ref3d
            .t
            .iter()
            .map(|t| (t + self.align.lag).rem_euclid(per))
            .collect()
    }
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| {
        Tg1dError::data(
            path.display().to_string(),
            format!("cannot read the file ({e}) -- give the data directory (data/reference)"),
        )
    })
}

fn read_json(path: &Path) -> Result<Value> {
    let s = read_text(path)?;
    serde_json::from_str(&s).map_err(|e| {
        Tg1dError::data(
            path.display().to_string(),
            format!("is not valid JSON ({e})"),
        )
    })
}

fn json_f64(v: &Value, keys: &[&str], file: &Path) -> Result<f64> {
    let mut cur = v;
    for k in keys {
        cur = match k.parse::<usize>() {
            Ok(i) => cur.get(i),
            Err(_) => cur.get(*k),
        }
        .ok_or_else(|| {
            Tg1dError::data(
                file.display().to_string(),
                format!("has no entry {}", keys.join(".")),
            )
        })?;
    }
    cur.as_f64().ok_or_else(|| {
        Tg1dError::data(
            file.display().to_string(),
            format!("entry {} is not a number", keys.join(".")),
        )
    })
}

/// Whitespace-separated numeric columns (no header); every row must have `ncol` numbers.
pub fn read_columns(path: &Path, ncol: usize) -> Result<Vec<Vec<f64>>> {
    let s = read_text(path)?;
    let mut rows = Vec::new();
    for (ln, line) in s.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let vals: std::result::Result<Vec<f64>, _> =
            line.split_whitespace().map(|x| x.parse::<f64>()).collect();
        let vals = vals.map_err(|e| {
            Tg1dError::data(
                path.display().to_string(),
                format!("line {}: not a number ({e})", ln + 1),
            )
        })?;
        if vals.len() != ncol {
            return Err(Tg1dError::data(
                path.display().to_string(),
                format!(
                    "line {} has {} columns, expected {ncol}",
                    ln + 1,
                    vals.len()
                ),
            ));
        }
        rows.push(vals);
    }
    if rows.is_empty() {
        return Err(Tg1dError::data(
            path.display().to_string(),
            "has no data rows",
        ));
    }
    Ok(rows)
}

/// A 5-column reference file `t P Q dr dP` (s, kPa, ml/s, mm, kPa); repeated final rows
/// (padding) are dropped.
pub fn read_waveforms(path: &Path) -> Result<Cycle> {
    let rows = read_columns(path, 5)?;
    let mut c = Cycle::default();
    for r in rows {
        if let Some(&tl) = c.t.last() {
            if r[0] <= tl || r[0].is_nan() {
                // the UTA FV file ends with a duplicated row: padding
                if r[0] == tl {
                    continue;
                }
                return Err(Tg1dError::data(
                    path.display().to_string(),
                    format!("times not increasing at t = {}", r[0]),
                ));
            }
        }
        c.t.push(r[0]);
        c.p.push(r[1]);
        c.q.push(r[2]);
        c.r.push(r[3]);
        c.dp.push(r[4]);
    }
    Ok(c)
}

fn read_params(path: &Path) -> Result<CaseParams> {
    let v = read_json(path)?;
    let g = |k: &[&str]| json_f64(&v, k, path);
    let cgs = ["vessels", "0", "cgs"];
    let at = |k: &str| -> Result<f64> {
        let mut keys = cgs.to_vec();
        keys.push(k);
        g(&keys)
    };
    let wk = |k: &str| g(&["outlet_windkessel", "cgs", k]);
    Ok(CaseParams {
        length: at("L_cm")?,
        radius: at("Rd_cm")?,
        beta0: at("tg1d_beta0_dyn_cm2")?,
        rho: g(&["blood", "cgs", "rho_g_cm3"])?,
        nu: g(&["blood", "cgs", "nu_cm2_s"])?,
        // Pa -> dyn/cm^2
        pd: 10.0 * g(&["Pd_Pa"])?,
        windkessel: Windkessel::new(
            wk("R1_dyn_s_cm5")?,
            wk("C_cm5_dyn")?,
            wk("R2_dyn_s_cm5")?,
            wk("Pout_dyn_cm2")?,
        )?,
        period: g(&["inflow", "period_s"])?,
    })
}

fn read_inflow(case: Case, path: &Path) -> Result<Inflow> {
    match case {
        Case::Cca => {
            let v = read_json(path)?;
            let period = json_f64(&v, &["T_s"], path)?;
            let a0 = json_f64(&v, &["a0_ml_s"], path)?;
            let hs = v
                .get("harmonics")
                .and_then(|h| h.as_array())
                .ok_or_else(|| {
                    Tg1dError::data(path.display().to_string(), "has no harmonics array")
                })?;
            let mut harmonics = Vec::with_capacity(hs.len());
            for h in hs {
                harmonics.push((
                    json_f64(h, &["n"], path)?,
                    json_f64(h, &["a_ml_s"], path)?,
                    json_f64(h, &["phi_rad"], path)?,
                ));
            }
            Ok(Inflow::Fourier {
                period,
                a0,
                harmonics,
            })
        }
        Case::Uta => {
            let rows = read_columns(path, 2)?;
            // m^3/s -> ml/s
            let t: Vec<f64> = rows.iter().map(|r| r[0]).collect();
            let q: Vec<f64> = rows.iter().map(|r| r[1] * 1e6).collect();
            let n = q.len();
            if n < 3
                || (q[n - 1] - q[0]).abs() > 1e-9 * q.iter().fold(0.0f64, |a, b| a.max(b.abs()))
            {
                return Err(Tg1dError::data(
                    path.display().to_string(),
                    "the inflow samples must span one period with the last equal to the first",
                ));
            }
            Series::new("inflow", t.clone(), q.clone(), true)?;
            Ok(Inflow::Samples { t, q })
        }
    }
}

fn read_recorded(path: &Path, case: Case) -> Result<(Alignment, RecordedErrors)> {
    let v = read_json(path)?;
    let key = case.json_key();
    let g = |k: &[&str]| -> Result<f64> {
        let mut keys = vec![key];
        keys.extend_from_slice(k);
        json_f64(&v, &keys, path)
    };
    let block = |q: &str| -> Result<[f64; 4]> {
        Ok([
            g(&[q, "rms_pct"])?,
            g(&[q, "max_pct"])?,
            g(&[q, "sys_pct"])?,
            g(&[q, "dia_pct"])?,
        ])
    };
    Ok((
        Alignment {
            lag: g(&["lag_s"])?,
            fv_cycle_start: g(&["fv_cycle_start_s"])?,
        },
        RecordedErrors {
            p: block("P")?,
            q: block("Q")?,
            dr: block("dr_minus_min")?,
            dp: block("dP")?,
        },
    ))
}

/// Load a case from the data directory (`data/reference`): `<dir>/<case folder>/params.json`,
/// the 3-D and FV files, the inflow, and the time alignment from
/// `<dir>/fv_vs_3d_errors_computed_here.json`.
pub fn load_case(dir: &Path, case: Case) -> Result<CaseData> {
    let folder: PathBuf = dir.join(case.folder());
    let (f3d, ffv, finflow) = case.files();
    let params = read_params(&folder.join("params.json"))?;
    let inflow = read_inflow(case, &folder.join(finflow))?;
    if (inflow.period() - params.period).abs() > 1e-9 {
        return Err(Tg1dError::data(
            case.name(),
            format!(
                "the inflow spans {} s but params.json gives the period {} s",
                inflow.period(),
                params.period
            ),
        ));
    }
    let ref3d = read_waveforms(&folder.join(f3d))?;
    let fv = read_waveforms(&folder.join(ffv))?;
    let (align, recorded) = read_recorded(&dir.join("fv_vs_3d_errors_computed_here.json"), case)?;
    let d = CaseData {
        case,
        params,
        inflow,
        ref3d,
        fv,
        align,
        recorded_fv_vs_3d: Some(recorded),
    };
    let fc = d.fv_cycle();
    let expect = (d.params.period / DATA_DT).round() as usize;
    if fc.len() != expect {
        return Err(Tg1dError::data(
            ffv,
            format!(
                "the FV cycle from t = {} s has {} rows, expected {expect}",
                d.align.fv_cycle_start,
                fc.len()
            ),
        ));
    }
    Ok(d)
}

/// Model choices of a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelOptions {
    /// elements of the uniform mesh (even: the midpoint is a node)
    pub n_elements: usize,
    /// steps per millisecond (`dt = 1 ms / steps_per_ms`, so that the data instants are steps)
    pub steps_per_ms: usize,
    /// velocity profile: friction `Kr = 2 (zeta + 2) pi nu`
    pub zeta: f64,
    /// Coriolis coefficient
    pub alpha: f64,
    /// interpolation of sampled inflow (UTA)
    pub inflow_interp: InflowInterp,
    /// factor on the inflow (1: the file as it is; see [`CaseData::fv_mean_flow_ratio`])
    pub inflow_scale: f64,
    /// periodic-state tolerance (change of the state between cycle starts)
    pub tol: f64,
    /// at most this many cycles
    pub max_cycles: usize,
}

impl ModelOptions {
    /// The choices of the validation tables. Both cases use a uniform mesh of 1 mm
    /// (CCA 126 elements, UTA 240) and `dt = 10 us` -- far finer than needed: the solutions
    /// agree with those of a 3 mm (CCA) or 4 mm (UTA) mesh and `dt = 100 us` to 0.01 %. The
    /// velocity profile is the one the benchmark's FV data match (see docs/validation-boileau.md):
    /// CCA `zeta = 2` (Poiseuille friction 8 pi nu), UTA `zeta = 9` (22 pi nu), `alpha = 1` for
    /// both; the UTA inflow (100 samples) is interpolated by a periodic cubic spline.
    pub fn for_case(case: Case) -> ModelOptions {
        let (n_elements, zeta, inflow_interp) = match case {
            Case::Cca => (126, 2.0, InflowInterp::Linear),
            Case::Uta => (240, 9.0, InflowInterp::Spline),
        };
        ModelOptions {
            n_elements,
            steps_per_ms: 100,
            zeta,
            alpha: 1.0,
            inflow_interp,
            inflow_scale: 1.0,
            tol: 1e-5,
            max_cycles: 40,
        }
    }

    /// The cheaper choices of the calibration and of the tests: CCA 42 elements (3 mm), UTA 60
    /// (4 mm), `dt = 100 us`; the same profile as [`ModelOptions::for_case`]. Their errors
    /// differ from those of [`ModelOptions::for_case`] by less than 0.01 % (absolute, on every
    /// measure).
    pub fn for_calibration(case: Case) -> ModelOptions {
        let n_elements = match case {
            Case::Cca => 42,
            Case::Uta => 60,
        };
        ModelOptions {
            n_elements,
            steps_per_ms: 10,
            ..ModelOptions::for_case(case)
        }
    }

    /// The time step.
    pub fn dt(&self) -> f64 {
        DATA_DT / self.steps_per_ms as f64
    }
}

/// Which wall parameterization the vessel is built with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WallKind {
    /// the paper's scalar `beta` (`VesselBuilder::beta`, parameter [`Param::Beta`])
    Beta,
    /// `beta0` per node (`VesselBuilder::beta0`, parameter [`Param::Beta0`])
    Beta0,
}

/// The problem of one cycle (inflow periodic with the case's period, RCR outlet, rest start
/// `A = Ad, Q = 0`, i.e. `P = Pd`), for the benchmark's parameters.
pub fn build_problem(data: &CaseData, opts: &ModelOptions, wall: WallKind) -> Result<Problem> {
    let p = &data.params;
    if opts.n_elements < 2 || opts.n_elements % 2 != 0 {
        return Err(Tg1dError::input(
            "n_elements",
            format!(
                "must be even (the midpoint must be a node); got {}",
                opts.n_elements
            ),
        ));
    }
    if opts.steps_per_ms == 0 {
        return Err(Tg1dError::input("steps_per_ms", "must be at least 1"));
    }
    let dt = opts.dt();
    let steps_ms = (p.period / DATA_DT).round() as usize;
    if ((steps_ms as f64) * DATA_DT - p.period).abs() > 1e-9 {
        return Err(Tg1dError::input(
            "period",
            format!("{} s is not a whole number of milliseconds", p.period),
        ));
    }
    let n_steps = steps_ms * opts.steps_per_ms;
    let mesh = Mesh::uniform(0.0, p.length, opts.n_elements)?;
    let n = mesh.n_nodes();
    let a0 = vec![p.area0(); n];
    let kr = p.friction(opts.zeta);
    let vessel = match wall {
        WallKind::Beta => Vessel::builder(mesh, a0)
            .beta(p.beta())
            .alpha(opts.alpha)
            .friction(kr)
            .density(p.rho)
            .external_pressure(p.pd)
            .build()?,
        WallKind::Beta0 => Vessel::builder(mesh, a0)
            .beta0(vec![p.beta0; n])
            .alpha(opts.alpha)
            .friction(kr)
            .density(p.rho)
            .external_pressure(p.pd)
            .build()?,
    };
    // inflow sampled at every step of one period (exact at the steps: no interpolation error
    // from the Series)
    let t: Vec<f64> = (0..=n_steps).map(|k| k as f64 * dt).collect();
    if opts.inflow_scale <= 0.0 || !opts.inflow_scale.is_finite() {
        return Err(Tg1dError::input(
            "inflow_scale",
            format!("must be finite and > 0 (got {})", opts.inflow_scale),
        ));
    }
    let mut q: Vec<f64> = data
        .inflow
        .eval(&t, opts.inflow_interp)
        .iter()
        .map(|v| v * opts.inflow_scale)
        .collect();
    q[n_steps] = q[0];
    let inlet = Condition::Flux(Series::new("inflow", t, q, true)?);
    Problem::new(
        vessel,
        inlet,
        Condition::Windkessel(p.windkessel),
        dt,
        n_steps,
        None,
    )
}

/// An estimate of the CFL number `(|u| + c) dt / h` of a run (wave speed at rest + 10 %, plus
/// the peak 3-D flow speed), to compare with the scheme's limit [`tg1d_core::forward::CFL_LIMIT`].
pub fn cfl_estimate(data: &CaseData, opts: &ModelOptions) -> f64 {
    let p = &data.params;
    let h = p.length / opts.n_elements as f64;
    let umax = data.ref3d.q.iter().fold(0.0f64, |a, b| a.max(b.abs())) / p.area0();
    // the wave speed grows with the pressure: c^2 ~ sqrt(A/A0); allow 10 %
    (1.1 * p.wave_speed() + umax) * opts.dt() / h
}

/// The benchmark's error measures of one quantity, as fractions (not percent).
///
/// Pressure: `rms = sqrt(mean(((m - r)/r)^2))`, `max = max |m - r|/r`,
/// `sys = |max m - max r| / max r`, `dia = |min m - min r| / min r`. Flow, `r - min r` and the
/// pressure drop: the same with every difference divided by `max |r|` instead.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Measures {
    /// root mean square
    pub rms: f64,
    /// maximum
    pub max: f64,
    /// systolic (of the maxima)
    pub sys: f64,
    /// diastolic (of the minima)
    pub dia: f64,
}

impl Measures {
    /// Relative measures pointwise (pressure).
    pub fn relative(m: &[f64], r: &[f64]) -> Measures {
        let n = m.len() as f64;
        let rms = (m
            .iter()
            .zip(r)
            .map(|(m, r)| ((m - r) / r).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        let max = m
            .iter()
            .zip(r)
            .map(|(m, r)| ((m - r) / r).abs())
            .fold(0.0, f64::max);
        let (mx, rx) = (fmax(m), fmax(r));
        let (mn, rn) = (fmin(m), fmin(r));
        Measures {
            rms,
            max,
            sys: (mx - rx).abs() / rx,
            dia: (mn - rn).abs() / rn,
        }
    }

    /// Measures normalised by `max |r|` (flow, radius change, pressure drop).
    pub fn scaled(m: &[f64], r: &[f64]) -> Measures {
        let n = m.len() as f64;
        let s = r.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let rms = (m.iter().zip(r).map(|(m, r)| (m - r).powi(2)).sum::<f64>() / n).sqrt() / s;
        let max = m
            .iter()
            .zip(r)
            .map(|(m, r)| (m - r).abs())
            .fold(0.0, f64::max)
            / s;
        Measures {
            rms,
            max,
            sys: (fmax(m) - fmax(r)).abs() / s,
            dia: (fmin(m) - fmin(r)).abs() / s,
        }
    }

    /// As percent `[rms, max, sys, dia]`.
    pub fn pct(&self) -> [f64; 4] {
        [
            100.0 * self.rms,
            100.0 * self.max,
            100.0 * self.sys,
            100.0 * self.dia,
        ]
    }
}

fn fmax(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
}
fn fmin(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::INFINITY, f64::min)
}

/// The error measures of the four compared quantities.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Errors {
    /// midpoint pressure
    pub p: Measures,
    /// midpoint flow
    pub q: Measures,
    /// midpoint `r - min r`
    pub dr: Measures,
    /// `P(0) - P(L)`
    pub dp: Measures,
}

/// The measures of `model` against `reference`, sampled on the same instants.
pub fn errors(model: &Cycle, reference: &Cycle) -> Result<Errors> {
    if model.len() != reference.len() || model.is_empty() {
        return Err(Tg1dError::data(
            "errors",
            format!(
                "{} model samples vs {} reference samples",
                model.len(),
                reference.len()
            ),
        ));
    }
    Ok(Errors {
        p: Measures::relative(&model.p, &reference.p),
        q: Measures::scaled(&model.q, &reference.q),
        dr: Measures::scaled(&model.dr(), &reference.dr()),
        dp: Measures::scaled(&model.dp, &reference.dp),
    })
}

/// The model's last cycle as a [`Cycle`] on the kept steps (phase time `0 .. T`).
pub fn model_cycle(problem: &Problem, tr: &Trajectory) -> Cycle {
    let n = tr.n_nodes;
    let mid = (n - 1) / 2;
    let v = &problem.vessel();
    let pr = |i: usize, a: f64| {
        v.pext() + tg1d_core::wall_law::psi(a, v.a0()[i], v.beta0()[i], v.beta1())
    };
    let mut c = Cycle::default();
    for k in 0..tr.t.len() {
        let a = &tr.area[k * n..(k + 1) * n];
        let q = &tr.flux[k * n..(k + 1) * n];
        c.t.push(tr.t[k]);
        c.p.push(pr(mid, a[mid]) / DYN_PER_KPA);
        c.q.push(q[mid]);
        c.r.push(10.0 * (a[mid] / PI).sqrt());
        c.dp.push((pr(0, a[0]) - pr(n - 1, a[n - 1])) / DYN_PER_KPA);
    }
    c
}

/// Waveforms of the model and of both references on one time grid.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Aligned {
    /// the grid (3-D time, or FV phase time)
    pub t: Vec<f64>,
    /// tg1d
    pub model: Cycle,
    /// the 3-D data (shifted by the lag)
    pub ref3d: Cycle,
    /// the FV data
    pub fv: Cycle,
}

/// The outcome of [`run_case`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    /// the case
    pub case: Case,
    /// model options
    pub options: ModelOptions,
    /// cycles run to the periodic state
    pub cycles: usize,
    /// converged below `options.tol`?
    pub converged: bool,
    /// change of the state between successive cycle starts
    pub changes: Vec<f64>,
    /// tg1d vs 3-D
    pub vs_3d: Errors,
    /// tg1d vs FV
    pub vs_fv: Errors,
    /// FV vs 3-D (recomputed here from the files)
    pub fv_vs_3d: Errors,
    /// waveforms on the 3-D time axis
    pub on_3d: Aligned,
    /// waveforms on the FV cycle's time axis (phase)
    pub on_fv: Aligned,
    /// the model's last cycle at every kept step (1 ms)
    pub model: Cycle,
    /// CFL estimate of the run
    pub cfl: f64,
    /// the state at the end of the last cycle (the periodic state): areas, fluxes
    pub final_state: (Vec<f64>, Vec<f64>),
    /// wall-clock seconds
    pub seconds: f64,
}

/// Compare a model cycle (phase time, 1 ms or finer) with both references.
pub fn compare(
    data: &CaseData,
    model: &Cycle,
) -> Result<(Errors, Errors, Errors, Aligned, Aligned)> {
    let per = data.params.period;
    // 3-D axis: model and FV at the phase t + lag
    let phase = data.phase_of_3d();
    let m3 = model.sample(&phase, Some(per))?;
    let fvc = data.fv_cycle();
    let fv3 = fvc.sample(&phase, Some(per))?;
    let on_3d = Aligned {
        t: data.ref3d.t.clone(),
        model: m3,
        ref3d: data.ref3d.clone(),
        fv: fv3,
    };
    // FV axis
    let mf = model.sample(&fvc.t, Some(per))?;
    let back: Vec<f64> = fvc.t.iter().map(|t| t - data.align.lag).collect();
    let r3f = data.ref3d.sample(&back, Some(per))?;
    let on_fv = Aligned {
        t: fvc.t.clone(),
        model: mf,
        ref3d: r3f,
        fv: fvc,
    };
    let vs_3d = errors(&on_3d.model, &on_3d.ref3d)?;
    let vs_fv = errors(&on_fv.model, &on_fv.fv)?;
    let fv_vs_3d = errors(&on_3d.fv, &on_3d.ref3d)?;
    Ok((vs_3d, vs_fv, fv_vs_3d, on_3d, on_fv))
}

/// Run `problem` (one cycle, built by [`build_problem`] or carrying estimated values) to the
/// periodic state and compare its last cycle with both references.
pub fn run_problem(data: &CaseData, problem: &Problem, opts: &ModelOptions) -> Result<CaseResult> {
    let t0 = Instant::now();
    let popts = PeriodicOptions {
        tol_mmhg: None,
        rtol: Some(opts.tol),
        max_cycles: opts.max_cycles,
        every: Some(opts.steps_per_ms),
        require_converged: false,
        anderson: 0,
    };
    let run = run_to_periodic(problem, &popts)?;
    let model = model_cycle(&run.problem, &run.last);
    let n = run.last.n_nodes;
    let k = run.last.t.len() - 1;
    let final_state = (
        run.last.area[k * n..(k + 1) * n].to_vec(),
        run.last.flux[k * n..(k + 1) * n].to_vec(),
    );
    let (vs_3d, vs_fv, fv_vs_3d, on_3d, on_fv) = compare(data, &model)?;
    Ok(CaseResult {
        case: data.case,
        options: *opts,
        cycles: run.cycles,
        converged: run.converged,
        changes: run.changes,
        vs_3d,
        vs_fv,
        fv_vs_3d,
        on_3d,
        on_fv,
        model,
        cfl: cfl_estimate(data, opts),
        final_state,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Build the case's problem with the benchmark's parameters, run it to the periodic state
/// (each cycle restarting from the previous final state) and compare with both references.
pub fn run_case(data: &CaseData, opts: &ModelOptions) -> Result<CaseResult> {
    let problem = build_problem(data, opts, WallKind::Beta0)?;
    run_problem(data, &problem, opts)
}

/// The periodic state (start of a cycle) of a one-cycle problem.
pub fn periodic_start(
    problem: &Problem,
    opts: &ModelOptions,
) -> Result<(Vec<f64>, Vec<f64>, usize, bool)> {
    // keep only the end of each cycle
    let popts = PeriodicOptions {
        tol_mmhg: None,
        rtol: Some(opts.tol),
        max_cycles: opts.max_cycles,
        every: Some(problem.n_steps()),
        require_converged: false,
        anderson: 0,
    };
    let run = run_to_periodic(problem, &popts)?;
    let n = run.last.n_nodes;
    let k = run.last.t.len() - 1;
    Ok((
        run.last.area[k * n..(k + 1) * n].to_vec(),
        run.last.flux[k * n..(k + 1) * n].to_vec(),
        run.cycles,
        run.converged,
    ))
}

// ---------------------------------------------------------------------------------------------
// Calibration on the 3-D midpoint data

/// Options of [`calibrate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationOptions {
    /// the wall parameter: scalar `beta` or `beta0` per node
    pub wall: WallKind,
    /// also estimate the Windkessel (R1, C, R2)
    pub windkessel: bool,
    /// cycles run before the observed one inside the estimation window (0: the window is the
    /// observed cycle only and its start, the periodic state, is held fixed by the gradient)
    pub warmup_cycles: usize,
    /// outer iterations: after each estimation the periodic state is recomputed for the
    /// estimate and the estimation restarted from it
    pub outer: usize,
    /// keep every k-th 3-D instant (1: every millisecond)
    pub obs_every: usize,
    /// bounds are `[prior / f, prior * f]`
    pub bounds_factor: f64,
    /// smoothing weight of the `beta0` field, relative to the misfit J at the prior: the
    /// first-difference Tikhonov term (docs/model.md §5) gets `gamma = smoothing * J(prior)` (None: the
    /// estimator's automatic choice, `1e-2 J(prior)`)
    pub smoothing: Option<f64>,
    /// the local optimizer's options
    pub estimate: EstimateOptions,
    /// memory the adjoint may keep (bytes)
    pub memory_budget: Option<usize>,
}

impl CalibrationOptions {
    /// Options for a case: two warm-up cycles for the CCA (Windkessel time constant
    /// `R2 C = 0.33 s`: the start's influence decays by `exp(-2.2/0.33) ~ 1e-3`), four for the UTA
    /// (`R2 C = 1.13 s`: `exp(-3.8/1.13) ~ 0.03`), and up to four outer iterations (two for a
    /// `beta0` field, with at most 150 iterations each and the smoothing `100 J(prior)`).
    pub fn for_case(case: Case, wall: WallKind, windkessel: bool) -> CalibrationOptions {
        let warmup_cycles = match case {
            Case::Cca => 2,
            Case::Uta => 4,
        };
        let d = CalibrationOptions::default();
        match wall {
            WallKind::Beta => CalibrationOptions {
                wall,
                windkessel,
                warmup_cycles,
                ..d
            },
            // a field from one section converges slowly: more iterations, fewer outer loops;
            // a smoothing that keeps it from fitting the wall law at the observed node
            WallKind::Beta0 => CalibrationOptions {
                wall,
                windkessel,
                warmup_cycles,
                outer: 2,
                smoothing: Some(100.0),
                estimate: EstimateOptions {
                    max_iter: 150,
                    ..d.estimate.clone()
                },
                ..d
            },
        }
    }
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions {
            wall: WallKind::Beta,
            windkessel: true,
            warmup_cycles: 2,
            outer: 4,
            obs_every: 1,
            bounds_factor: 2.0,
            smoothing: None,
            estimate: EstimateOptions {
                max_iter: 60,
                gtol: 1e-7,
                ftol: 1e-10,
                ..EstimateOptions::default()
            },
            memory_budget: Some(2 << 30),
        }
    }
}

/// One estimated parameter: its prior (the benchmark's value) and the estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimated {
    /// name
    pub name: String,
    /// a-priori value(s)
    pub prior: Vec<f64>,
    /// estimate(s)
    pub value: Vec<f64>,
}

/// Identifiability of scalar parameters at an estimate, from the Gauss-Newton matrix of the
/// weighted misfit in relative parameters (`theta_j d/d theta_j`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScalarIdentifiability {
    /// parameter names
    pub names: Vec<String>,
    /// correlations of the estimate (row-major)
    pub correlations: Vec<f64>,
    /// condition number of the Gauss-Newton matrix
    pub condition: f64,
    /// relative standard errors that white noise at the level of the final residuals would give
    pub rel_std_errors: Vec<f64>,
}

/// One outer iteration of [`calibrate`]: an estimation from the periodic state of the
/// previous estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OuterStep {
    /// J_rel at the end of the estimation (start of the window held fixed)
    pub j_rel: f64,
    /// iterations of the local search
    pub nit: u64,
    /// forward evaluations
    pub nfev: u64,
    /// gradient evaluations
    pub njev: u64,
    /// why it stopped
    pub message: String,
    /// the estimate (theta)
    pub x: Vec<f64>,
}

/// The outcome of [`calibrate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationResult {
    /// the case
    pub case: Case,
    /// options
    pub options: CalibrationOptions,
    /// the estimates
    pub params: Vec<Estimated>,
    /// misfit with the a-priori values (at their periodic state)
    pub prior_misfit: Misfit,
    /// misfit with the estimates (at their periodic state)
    pub post_misfit: Misfit,
    /// tg1d vs 3-D with the a-priori values
    pub prior_vs_3d: Errors,
    /// tg1d vs 3-D after calibration
    pub post_vs_3d: Errors,
    /// tg1d vs FV after calibration
    pub post_vs_fv: Errors,
    /// one entry per outer iteration
    pub outer_log: Vec<OuterStep>,
    /// waveforms after calibration on the 3-D axis
    pub on_3d: Aligned,
    /// identifiability of the scalar parameters at the estimate (None for a `beta0` field)
    pub identifiability: Option<ScalarIdentifiability>,
    /// wall-clock seconds
    pub seconds: f64,
}

/// The 3-D midpoint data as observations of the estimation window: the window starts at
/// inflow phase 0 and runs `warmup + 1` cycles; the 3-D instant `t` is observed at
/// `warmup T + ((t + lag) mod T)`. Pressure (dyn/cm^2) and flow are observed, the area is not
/// (the 3-D radius is known only up to a constant). Weights are one over the range of each
/// quantity, so that both count alike.
pub fn observations_3d(
    data: &CaseData,
    problem: &Problem,
    warmup: usize,
    every: usize,
) -> Result<Observations> {
    let per = data.params.period;
    let mid = problem.vessel().mesh().z()[(problem.vessel().mesh().n_nodes() - 1) / 2];
    let phase = data.phase_of_3d();
    let mut rows: Vec<(f64, f64, f64)> = (0..phase.len())
        .step_by(every.max(1))
        .map(|k| {
            (
                warmup as f64 * per + phase[k],
                data.ref3d.p[k] * DYN_PER_KPA,
                data.ref3d.q[k],
            )
        })
        .collect();
    rows.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
    // snap the instants to the steps (they are whole milliseconds)
    let dt = problem.dt();
    let t: Vec<f64> = rows.iter().map(|r| (r.0 / dt).round() * dt).collect();
    let p: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let q: Vec<f64> = rows.iter().map(|r| r.2).collect();
    let range = |v: &[f64]| fmax(v) - fmin(v);
    let (wp, wq) = (1.0 / range(&p), 1.0 / range(&q));
    let nt = t.len();
    Observations::new(vec![mid], t, vec![f64::NAN; nt], q, vec![0.0], vec![wq])?
        .with_pressure(p, vec![wp])
}

fn params_of(opts: &CalibrationOptions) -> Vec<Param> {
    let mut v = vec![match opts.wall {
        WallKind::Beta => Param::Beta,
        WallKind::Beta0 => Param::Beta0,
    }];
    if opts.windkessel {
        v.extend([Param::R1, Param::C, Param::R2]);
    }
    v
}

/// The estimation window: `warmup + 1` cycles from the given start.
fn window(base: &Problem, start: (Vec<f64>, Vec<f64>), cycles: usize) -> Result<Problem> {
    Problem::new(
        base.vessel().clone(),
        base.inlet().clone(),
        base.outlet().clone(),
        base.dt(),
        base.n_steps() * cycles,
        Some(start),
    )
}

/// Calibrate the wall stiffness (and the Windkessel) on the 3-D midpoint pressure and flow of
/// one cycle, as in the paper's experiment: start from the benchmark's values, fit, and compare
/// the errors before and after.
///
/// The run of the estimation is a window of `warmup_cycles + 1` cycles that starts from the
/// periodic state of the current parameters; the 3-D data are observed in its last cycle. The
/// gradient treats the start as fixed; the warm-up cycles let its influence decay, and the
/// outer iterations recompute the periodic state for the estimate and estimate again, so that
/// the result is consistent with its own periodic state.
pub fn calibrate(
    data: &CaseData,
    model: &ModelOptions,
    opts: &CalibrationOptions,
) -> Result<CalibrationResult> {
    let t0 = Instant::now();
    let base = build_problem(data, model, opts.wall)?;
    let set = ParamSet::new(&base, &params_of(opts))?;
    let prior = set.get(&base)?;
    let f = opts.bounds_factor.max(1.0 + 1e-9);
    let mut bounds = Vec::new();
    for (k, p) in set.params.iter().enumerate() {
        let (off, len) = set.range(k);
        let pr = &prior[off..off + len];
        bounds.push(Bounds {
            param: *p,
            lo: pr.iter().map(|v| v / f).collect(),
            hi: pr.iter().map(|v| v * f).collect(),
        });
    }
    let cycles = opts.warmup_cycles + 1;
    // a priori
    let prior_run = run_problem(data, &base, model)?;
    let win0 = window(&base, prior_run.final_state.clone(), cycles)?;
    let obs = observations_3d(data, &win0, opts.warmup_cycles, opts.obs_every)?;
    let prior_misfit = misfit(&win0, &obs)?;
    let mut x = prior.clone();
    let mut eopts = opts.estimate.clone();
    eopts.memory_budget = opts.memory_budget;
    eopts.regularization = match (opts.wall, opts.smoothing) {
        (WallKind::Beta, _) => Regularization::None,
        (WallKind::Beta0, None) => Regularization::Auto,
        (WallKind::Beta0, Some(g)) => Regularization::Smooth(g * prior_misfit.j),
    };
    if set.len() > 2 {
        eopts.global_search = GlobalSearch::Off;
    }
    let mut outer_log = Vec::new();
    let mut current = base.clone();
    let mut start = prior_run.final_state.clone();
    for it in 0..opts.outer.max(1) {
        if it > 0 {
            let (a, q, _, _) = periodic_start(&current, model)?;
            start = (a, q);
        }
        let win = window(&current, start.clone(), cycles)?;
        if it > 0 {
            // the scan is for the first basin only
            eopts.global_search = GlobalSearch::Off;
        }
        let res = estimate(&win, &obs, &bounds, Some(x.clone()), &eopts, None)?;
        outer_log.push(OuterStep {
            j_rel: res.misfit.j_rel,
            nit: res.nit,
            nfev: res.nfev,
            njev: res.njev,
            message: res.message.clone(),
            x: res.x.clone(),
        });
        let change = x
            .iter()
            .zip(&res.x)
            .map(|(a, b)| ((a - b) / a).abs())
            .fold(0.0, f64::max);
        x = res.x.clone();
        current = set.apply(&base, &x)?;
        if change < 1e-4 && it > 0 {
            break;
        }
    }
    // a posteriori, at the periodic state of the estimate
    let post_run = run_problem(data, &current, model)?;
    let win = window(&current, post_run.final_state.clone(), cycles)?;
    let post_misfit = misfit(&win, &obs)?;
    let identifiability = if opts.wall == WallKind::Beta {
        Some(relative_identifiability(
            &win,
            &obs,
            &set,
            &x,
            &post_misfit,
        )?)
    } else {
        None
    };
    let mut params = Vec::new();
    for (k, p) in set.params.iter().enumerate() {
        let (off, len) = set.range(k);
        params.push(Estimated {
            name: p.name().to_string(),
            prior: prior[off..off + len].to_vec(),
            value: x[off..off + len].to_vec(),
        });
    }
    Ok(CalibrationResult {
        case: data.case,
        options: opts.clone(),
        params,
        prior_misfit,
        post_misfit,
        prior_vs_3d: prior_run.vs_3d,
        post_vs_3d: post_run.vs_3d,
        post_vs_fv: post_run.vs_fv,
        outer_log,
        on_3d: post_run.on_3d,
        identifiability,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Identifiability of scalar parameters ([`tg1d_core::identify::identifiability`], in relative
/// units), for white noise at the level of the final residuals: `sigma^2 = 2 J / n_data` in
/// weighted units, i.e. an absolute noise `sigma / w` for each quantity (the weights are uniform
/// per quantity here). Returns correlations, the condition number and the relative standard
/// errors `std_j / |theta_j|`.
fn relative_identifiability(
    problem: &Problem,
    obs: &Observations,
    set: &ParamSet,
    x: &[f64],
    m: &Misfit,
) -> Result<ScalarIdentifiability> {
    let first_weight = |d: &[f64], w: &[f64]| {
        d.iter()
            .zip(w)
            .find(|(d, w)| d.is_finite() && **w > 0.0)
            .map(|(_, w)| *w)
    };
    let mut n_data = 0usize;
    let mut count = |d: &[f64], w: &[f64]| {
        n_data += d
            .iter()
            .zip(w)
            .filter(|(d, w)| d.is_finite() && **w > 0.0)
            .count()
    };
    count(obs.area(), obs.weight_area());
    count(obs.flux(), obs.weight_flux());
    if let Some(pd) = &obs.pressure() {
        count(pd, obs.weight_pressure());
    }
    let sigma = (2.0 * m.j / n_data.max(1) as f64).sqrt();
    let abs = |w: Option<f64>| w.map_or(0.0, |w| sigma / w);
    let noise = tg1d_core::identify::Noise {
        area: abs(first_weight(obs.area(), obs.weight_area())),
        flux: abs(first_weight(obs.flux(), obs.weight_flux())),
        pressure: obs
            .pressure()
            .as_ref()
            .map_or(0.0, |pd| abs(first_weight(pd, obs.weight_pressure()))),
        split: 0.0,
    };
    let id = tg1d_core::identify::identifiability(problem, obs, &set.params, &noise)?;
    Ok(ScalarIdentifiability {
        names: id.names,
        correlations: id.correlations,
        condition: id.condition,
        rel_std_errors: id
            .std_errors
            .iter()
            .zip(x)
            .map(|(s, x)| s / x.abs())
            .collect(),
    })
}

// ---------------------------------------------------------------------------------------------
// Output

/// A table of the errors (percent): one line per quantity, `rms max sys dia`.
pub fn format_errors(title: &str, e: &Errors) -> String {
    let mut s = format!(
        "{title:<28}   {:>7} {:>7} {:>7} {:>7}\n",
        "RMS%", "MAX%", "SYS%", "DIA%"
    );
    for (name, m) in [
        ("P mid", &e.p),
        ("Q mid", &e.q),
        ("r - min r mid", &e.dr),
        ("P(0) - P(L)", &e.dp),
    ] {
        let p = m.pct();
        s += &format!(
            "  {name:<26} {:>7.3} {:>7.3} {:>7.3} {:>7.3}\n",
            p[0], p[1], p[2], p[3]
        );
    }
    s
}

/// Waveforms of [`Aligned`] as CSV: `t, P_tg1d, P_3d, P_fv, Q_..., dr_..., dP_...`
/// (dr = r - min r of each).
pub fn aligned_csv(a: &Aligned) -> String {
    let (dm, d3, df) = (a.model.dr(), a.ref3d.dr(), a.fv.dr());
    let mut s = String::from(
        "t_s,P_tg1d_kPa,P_3d_kPa,P_fv_kPa,Q_tg1d_mlps,Q_3d_mlps,Q_fv_mlps,dr_tg1d_mm,dr_3d_mm,dr_fv_mm,dP_tg1d_kPa,dP_3d_kPa,dP_fv_kPa\n",
    );
    for k in 0..a.t.len() {
        s += &format!(
            "{:.6},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e}\n",
            a.t[k],
            a.model.p[k],
            a.ref3d.p[k],
            a.fv.p[k],
            a.model.q[k],
            a.ref3d.q[k],
            a.fv.q[k],
            dm[k],
            d3[k],
            df[k],
            a.model.dp[k],
            a.ref3d.dp[k],
            a.fv.dp[k]
        );
    }
    s
}
