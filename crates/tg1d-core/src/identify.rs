//! Identifiability: the Gauss–Newton matrix `S^T W S` of the weighted sensitivities of the
//! model values at the observations with respect to the estimated parameters (columns from
//! the tangent-linear model), its eigenvalues, standard errors and correlations under a noise
//! model, and sensitivity maps `dJ/dA0(z)`, `dJ/dbeta0(z)` from one adjoint sweep.

use crate::adjoint::{gradient, tangent_many, tangent_network_many, TangentRun};
use crate::clinical::Quantity;
use crate::error::{Result, Tg1dError};
use crate::model::Problem;
use crate::network::NetProblem;
use crate::observe::Observations;
use crate::params::{NetParam, NetParamSet, Param, ParamSet};
use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// Standard deviation of the measurement noise of each quantity (absolute, in the data's units).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    /// area noise
    pub area: f64,
    /// flux noise
    pub flux: f64,
    /// pressure noise (also of a cuff's systolic and diastolic values)
    pub pressure: f64,
    /// noise of a flow split's fraction (dimensionless; a mean flow's is `flux`)
    #[serde(default)]
    pub split: f64,
}

impl Noise {
    /// The noise of one clinical value.
    fn of_clinical(&self, q: Quantity) -> f64 {
        match q {
            Quantity::Systolic | Quantity::Diastolic => self.pressure,
            Quantity::MeanFlow => self.flux,
            Quantity::FlowSplit => self.split,
        }
    }
}

/// The identifiability analysis at a parameter point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Identifiability {
    /// parameter names and sizes (theta is their concatenation)
    pub names: Vec<String>,
    /// sizes of the blocks
    pub sizes: Vec<usize>,
    /// the parameter values
    pub theta: Vec<f64>,
    /// Gauss–Newton matrix `H = S^T W S` (p x p, row-major), `W = diag(w^2)`, in the parameters'
    /// own units
    pub gauss_newton: Vec<f64>,
    /// the scale of each component (its magnitude `|theta_j|`, or 1 where it is 0): the
    /// eigen-analysis is done in relative units `theta_j / scale_j`, so that fields of very
    /// different magnitudes (area0 ~ 1, beta0 ~ 1e5) are compared fairly
    pub scale: Vec<f64>,
    /// eigenvalues of the relative-unit matrix `D H D` (`D = diag(scale)`), descending
    pub eigenvalues: Vec<f64>,
    /// eigenvectors of `D H D` (columns, p x p row-major), in the order of the eigenvalues
    pub eigenvectors: Vec<f64>,
    /// covariance of the estimate under the noise model (p x p, row-major, own units):
    /// `H^-1 (S^T W Sigma W S) H^-1`, with the pseudo-inverse in relative units
    pub covariance: Vec<f64>,
    /// standard errors `sqrt(diag(covariance))`; `inf` for a component with a part in the
    /// numerically null space of H (not determined by the data)
    pub std_errors: Vec<f64>,
    /// number of numerically null directions of H (eigenvalues below `1e-12 p lambda_max`)
    pub null_directions: usize,
    /// correlations (p x p, row-major)
    pub correlations: Vec<f64>,
    /// condition number of H (largest / smallest eigenvalue)
    pub condition: f64,
}

/// Gauss–Newton matrix, covariance and correlations of `params` at the values in `problem`.
/// Costs one tangent per parameter component (in runs of [`TANGENT_CHUNK`] directions).
pub fn identifiability(
    problem: &Problem,
    obs: &Observations,
    params: &[Param],
    noise: &Noise,
) -> Result<Identifiability> {
    let set = ParamSet::new(problem, params)?;
    let p = set.len();
    check_size(p)?;
    let (mut wv, mut sv) = rows_of(&[obs], noise);
    let mut cols: Vec<Vec<f64>> = Vec::with_capacity(p);
    for chunk in (0..p).collect::<Vec<_>>().chunks(TANGENT_CHUNK) {
        let ds = chunk
            .iter()
            .map(|&j| set.pushforward(problem, j))
            .collect::<Result<Vec<_>>>()?;
        for t in tangent_many(problem, obs, &ds)? {
            if cols.is_empty() {
                clinical_rows(&t, noise, &mut wv, &mut sv);
            }
            cols.push(column(&t));
        }
    }
    analyze(
        &cols,
        &wv,
        &sv,
        set.get(problem)?,
        set.params.iter().map(|x| x.name().to_string()).collect(),
        set.sizes.clone(),
    )
}

/// [`identifiability`] of a network: `params` by their network names (`"<vessel>.<name>"` or
/// shared factors), observation sets bound to vessels. Also returns each observed site's
/// sensitivities (see [`SiteSensitivity`]). One tangent per parameter component (in runs of
/// [`TANGENT_CHUNK`] directions).
pub fn identifiability_network(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    params: &[NetParam],
    noise: &Noise,
) -> Result<(Identifiability, Vec<SiteSensitivity>)> {
    let set = NetParamSet::new(problem, params)?;
    check_size(set.len())?;
    let tangents = net_tangents(problem, obs, &set)?;
    identifiability_of(problem, obs, &set, noise, tangents)
}

/// [`identifiability_network`] of data of the periodic state (docs/model.md §9): `problem` is
/// one cycle; the analysis is made at the cycle from the periodic state of its parameters (found
/// from its initial state by the Anderson-accelerated driver to the relative change `rtol`), with
/// the tangents through that state (`adjoint::periodic::tangent_network_periodic_many`, to the
/// same `rtol`), so that the standard errors are those of an estimation with
/// `EstimateOptions::periodic`. Also returns that cycle's problem.
pub fn identifiability_network_periodic(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    params: &[NetParam],
    noise: &Noise,
    rtol: f64,
) -> Result<(Identifiability, Vec<SiteSensitivity>, NetProblem)> {
    use crate::adjoint::periodic::{tangent_network_periodic_many, PeriodicGradientOptions};
    use crate::forward::periodic::{require_one_cycle, run_network_to_periodic, PeriodicOptions};
    let set = NetParamSet::new(problem, params)?;
    check_size(set.len())?;
    let opts = PeriodicGradientOptions {
        rtol,
        ..PeriodicGradientOptions::default()
    };
    opts.validate()?;
    require_one_cycle(problem)?;
    let run = run_network_to_periodic(problem, &PeriodicOptions::searched(rtol))?;
    let cycle = run.next_problem();
    let ds = (0..set.len())
        .map(|j| set.pushforward(&cycle, j))
        .collect::<Result<Vec<_>>>()?;
    let pt = tangent_network_periodic_many(&cycle, obs, &ds, &opts)?;
    let (id, sites) = identifiability_of(&cycle, obs, &set, noise, pt.runs)?;
    Ok((id, sites, cycle))
}

/// The analysis from the tangent runs along every component of `set`.
fn identifiability_of(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    set: &NetParamSet,
    noise: &Noise,
    tangents: Vec<TangentRun>,
) -> Result<(Identifiability, Vec<SiteSensitivity>)> {
    let p = set.len();
    let sets: Vec<&Observations> = obs.iter().map(|(_, o)| *o).collect();
    let (mut wv, mut sv) = rows_of(&sets, noise);
    let n_waveform = wv.len();
    let mut cols: Vec<Vec<f64>> = Vec::with_capacity(p);
    let mut clinical = Vec::new();
    for t in tangents {
        if cols.is_empty() {
            clinical_rows(&t, noise, &mut wv, &mut sv);
            clinical = t.clinical.clone();
        }
        cols.push(column(&t));
    }
    let mut sites = site_sensitivities(problem, obs, &cols, &wv);
    // one site per measured clinical value, its rows after the waveforms'
    for (i, row) in clinical.iter().enumerate() {
        let r = n_waveform + i;
        sites.push(SiteSensitivity {
            vessel: problem.network.name(row.vessel).to_string(),
            set: row.set,
            z: row.z,
            quantity: row.quantity.name().to_string(),
            values: cols.iter().map(|c| (wv[r] * c[r]).abs()).collect(),
        });
    }
    let id = analyze(
        &cols,
        &wv,
        &sv,
        set.get(problem)?,
        set.names(&problem.network),
        set.sizes.clone(),
    )?;
    Ok((id, sites))
}

/// How strongly one observed site (one section of one observation set, one quantity) informs
/// each parameter component: `sqrt(sum over its instants of (w_k dm_k/dtheta_j)^2)`, in the
/// data's units per unit of the parameter (weights as in the misfit, NaN data left out).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SiteSensitivity {
    /// the vessel's name
    pub vessel: String,
    /// the observation set's index in the list given
    pub set: usize,
    /// the section
    pub z: f64,
    /// "area", "flux" or "pressure"
    pub quantity: String,
    /// one value per parameter component
    pub values: Vec<f64>,
}

/// Directions per tangent run of the analysis. Each adds its state, its tangent and its kernel
/// values' tangents to the step's working set (ADAN56 at 0.5 cm: about 0.2 MB), so a run of
/// many directions leaves the caches: measured on the ADAN56 twin's 41 components
/// (docs/twin-adan56.md), 4.4, 3.9, 4.3 and 6.6 forward runs per component in runs of 4, 8, 16
/// and 41 directions, against 7.7 one by one.
pub(crate) const TANGENT_CHUNK: usize = 8;

/// The tangent runs along every component of `set` at the values in `problem`, in order (runs
/// of [`TANGENT_CHUNK`] directions, each bitwise the run along one).
pub(crate) fn net_tangents(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    set: &NetParamSet,
) -> Result<Vec<TangentRun>> {
    let mut out = Vec::with_capacity(set.len());
    for chunk in (0..set.len()).collect::<Vec<_>>().chunks(TANGENT_CHUNK) {
        let ds = chunk
            .iter()
            .map(|&j| set.pushforward(problem, j))
            .collect::<Result<Vec<_>>>()?;
        out.extend(tangent_network_many(problem, obs, &ds)?);
    }
    Ok(out)
}

/// The largest number of parameter components of the dense analysis.
pub const MAX_COMPONENTS: usize = 2000;

/// The rows clinical data add (docs/model.md §5.1: one per measured value, after the
/// waveform rows, in the misfit's order): their weights and noise.
fn clinical_rows(t: &TangentRun, noise: &Noise, wv: &mut Vec<f64>, sv: &mut Vec<f64>) {
    for row in &t.clinical {
        wv.push(row.weight);
        sv.push(noise.of_clinical(row.quantity));
    }
}

fn check_size(p: usize) -> Result<()> {
    if p > MAX_COMPONENTS {
        return Err(Tg1dError::input(
            "parameters",
            format!("{p} components: the dense analysis is for at most {MAX_COMPONENTS}"),
        ));
    }
    Ok(())
}

/// Weights (0 for NaN data) and noise per row, in the order of [`column`]: every set's area
/// rows, then every set's flux rows, then the pressure rows of the sets that have pressure.
pub(crate) fn rows_of(sets: &[&Observations], noise: &Noise) -> (Vec<f64>, Vec<f64>) {
    let mut wv = Vec::new();
    let mut sv = Vec::new();
    let mut rows = |d: &[f64], w: &[f64], sd: f64| {
        for (dk, wk) in d.iter().zip(w) {
            wv.push(if dk.is_finite() { *wk } else { 0.0 });
            sv.push(sd);
        }
    };
    for o in sets {
        rows(&o.area, &o.weight_area, noise.area);
    }
    for o in sets {
        rows(&o.flux, &o.weight_flux, noise.flux);
    }
    for o in sets {
        if let Some(pd) = &o.pressure {
            rows(pd, &o.weight_pressure, noise.pressure);
        }
    }
    (wv, sv)
}

/// The data in the order of [`rows_of`] (NaN where not measured).
pub(crate) fn data_of(sets: &[&Observations]) -> Vec<f64> {
    let mut d = Vec::new();
    for o in sets {
        d.extend_from_slice(&o.area);
    }
    for o in sets {
        d.extend_from_slice(&o.flux);
    }
    for o in sets {
        if let Some(pd) = &o.pressure {
            d.extend_from_slice(pd);
        }
    }
    d
}

/// A tangent run's model-value sensitivities as one column (the order of [`rows_of`], then
/// the clinical values of [`clinical_rows`]).
pub(crate) fn column(t: &TangentRun) -> Vec<f64> {
    let mut c = Vec::with_capacity(
        t.d_area.len() + t.d_flux.len() + t.d_pressure.len() + t.d_clinical.len(),
    );
    c.extend_from_slice(&t.d_area);
    c.extend_from_slice(&t.d_flux);
    c.extend_from_slice(&t.d_pressure);
    c.extend_from_slice(&t.d_clinical);
    c
}

/// Per observed site (set, section, quantity), the weighted sensitivity norms of every column.
fn site_sensitivities(
    problem: &NetProblem,
    obs: &[(usize, &Observations)],
    cols: &[Vec<f64>],
    wv: &[f64],
) -> Vec<SiteSensitivity> {
    let mut out = Vec::new();
    // row offset of each block: areas of every set, fluxes of every set, pressures
    let mut off = 0;
    for quantity in ["area", "flux", "pressure"] {
        for (k, (v, o)) in obs.iter().enumerate() {
            if quantity == "pressure" && o.pressure.is_none() {
                continue;
            }
            let (nt, nz) = (o.t.len(), o.z.len());
            for (j, &z) in o.z.iter().enumerate() {
                let rows: Vec<usize> = (0..nt).map(|i| off + i * nz + j).collect();
                if rows.iter().all(|&r| wv[r] == 0.0) {
                    continue;
                }
                let values = cols
                    .iter()
                    .map(|c| {
                        rows.iter()
                            .map(|&r| (wv[r] * c[r]).powi(2))
                            .sum::<f64>()
                            .sqrt()
                    })
                    .collect();
                out.push(SiteSensitivity {
                    vessel: problem.network.name(*v).to_string(),
                    set: k,
                    z,
                    quantity: quantity.to_string(),
                    values,
                });
            }
            off += nt * nz;
        }
    }
    out
}

/// The analysis of the weighted sensitivity columns `cols` (rows weighted by `wv`, noise `sv`).
fn analyze(
    cols: &[Vec<f64>],
    wv: &[f64],
    sv: &[f64],
    theta: Vec<f64>,
    names: Vec<String>,
    sizes: Vec<usize>,
) -> Result<Identifiability> {
    let p = cols.len();
    let r = wv.len();
    let mut h = DMatrix::<f64>::zeros(p, p);
    let mut g = DMatrix::<f64>::zeros(p, p);
    for a in 0..p {
        for b in a..p {
            let (mut sh, mut sg) = (0.0, 0.0);
            for k in 0..r {
                let w2 = wv[k] * wv[k];
                let x = cols[a][k] * cols[b][k] * w2;
                sh += x;
                sg += x * w2 * sv[k] * sv[k];
            }
            h[(a, b)] = sh;
            h[(b, a)] = sh;
            g[(a, b)] = sg;
            g[(b, a)] = sg;
        }
    }
    // relative units: D H D, D = diag(|theta|)
    let scale: Vec<f64> = theta
        .iter()
        .map(|t| if *t != 0.0 { t.abs() } else { 1.0 })
        .collect();
    let mut hs = h.clone();
    let mut gs = g.clone();
    for a in 0..p {
        for b in 0..p {
            hs[(a, b)] *= scale[a] * scale[b];
            gs[(a, b)] *= scale[a] * scale[b];
        }
    }
    let eig = SymmetricEigen::new(hs.clone());
    let mut order: Vec<usize> = (0..p).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let lmax = eig.eigenvalues[order[0]].max(0.0);
    let tol = lmax * 1e-12 * p as f64;
    // pseudo-inverse of D H D; the weight of each component on the null space
    let mut hinv = DMatrix::<f64>::zeros(p, p);
    let mut null_weight = vec![0.0; p];
    let mut null_directions = 0;
    for &i in &order {
        let l = eig.eigenvalues[i];
        let v = eig.eigenvectors.column(i);
        if l > tol {
            hinv += (v * v.transpose()) / l;
        } else {
            null_directions += 1;
            for a in 0..p {
                null_weight[a] += v[a] * v[a];
            }
        }
    }
    let cov_s = &hinv * &gs * &hinv;
    let mut cov = cov_s.clone();
    for a in 0..p {
        for b in 0..p {
            cov[(a, b)] *= scale[a] * scale[b];
        }
    }
    let std: Vec<f64> = (0..p)
        .map(|i| {
            if null_weight[i] > 1e-8 {
                f64::INFINITY
            } else {
                cov[(i, i)].max(0.0).sqrt()
            }
        })
        .collect();
    let mut corr = vec![0.0; p * p];
    for a in 0..p {
        for b in 0..p {
            let d = (cov[(a, a)] * cov[(b, b)]).max(0.0).sqrt();
            corr[a * p + b] = if d > 0.0 { cov[(a, b)] / d } else { 0.0 };
        }
    }
    let lmin = eig.eigenvalues[order[p - 1]];
    let rowmajor = |mtx: &DMatrix<f64>| -> Vec<f64> {
        (0..p)
            .flat_map(|a| (0..p).map(move |b| (a, b)))
            .map(|(a, b)| mtx[(a, b)])
            .collect()
    };
    let mut evecs = vec![0.0; p * p];
    for (c, &i) in order.iter().enumerate() {
        for a in 0..p {
            evecs[a * p + c] = eig.eigenvectors[(a, i)];
        }
    }
    Ok(Identifiability {
        names,
        sizes,
        theta,
        gauss_newton: rowmajor(&h),
        scale,
        null_directions,
        eigenvalues: order.iter().map(|&i| eig.eigenvalues[i]).collect(),
        eigenvectors: evecs,
        covariance: rowmajor(&cov),
        std_errors: std,
        correlations: corr,
        condition: if lmin > 0.0 {
            lmax / lmin
        } else {
            f64::INFINITY
        },
    })
}

/// Sensitivity maps along the vessel: `dJ/dA0_i` and `dJ/dbeta0_i` (holding the other
/// constructor arguments fixed, as [`Param::pullback`]), from one adjoint sweep.
pub fn sensitivity_maps(problem: &Problem, obs: &Observations) -> Result<(Vec<f64>, Vec<f64>)> {
    let (_, g, _) = gradient(problem, obs, None)?;
    let da0 = Param::Area0.pullback(problem, &g)?;
    Ok((da0, g.beta0))
}
