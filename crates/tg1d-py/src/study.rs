//! The reference problem of docs/model.md §7 (`Truth`, `reference_truth`) and one row of its study
//! (`study_row`; `tg1d.run_study` loops over the samplings in Python, for progress).

use crate::convert::{arr1, arr2, float_or, opt_count, seed, type_name};
use crate::errors::{input_err, type_err, Result};
use crate::estimate::{options_of, result_dict};
use crate::gil::detached;
use crate::observations::PyObservations;
use crate::problem::PyProblem;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use tg1d_core::optim::EstimateResult;
use tg1d_core::reference::{self, TruthData, TruthOptions};
use tg1d_studies::study::{self, Sampling};

/// The truth of docs/model.md §7 and its samples: `t`, `q_in` (flux at z = 0.5), `p_out` (pressure at
/// z = 4.5), `z_sections` (33,), `t_instants` (100,), `area` and `flux` (100, 33).
#[pyclass(module = "tg1d._tg1d", name = "Truth", frozen)]
pub struct PyTruth {
    pub(crate) data: TruthData,
    pub(crate) beta1: f64,
    pub(crate) refine: usize,
}

pub(crate) fn truth_opts(beta1: f64, refine: usize) -> Result<TruthOptions> {
    if !(beta1.is_finite() && beta1 > 0.0) {
        return Err(input_err(
            "beta1",
            format!("must be a finite number > 0 (got {beta1})"),
        ));
    }
    if refine == 0 || refine > 16 {
        return Err(input_err(
            "refine",
            format!("must be in 1..=16 (got {refine})"),
        ));
    }
    Ok(TruthOptions { beta1, refine })
}

/// A seed (absent or None: 0).
fn seed_or(obj: Option<&Bound<'_, PyAny>>) -> Result<u64> {
    match obj.filter(|o| !o.is_none()) {
        Some(o) => seed(o, "seed"),
        None => Ok(0),
    }
}

/// The sampling of the paper's tables (absent or None: 33 sections, 100 instants): the one
/// check of a sampling (the core's `study::observations` takes it as valid).
pub(crate) fn sampling_of(
    sections: Option<&Bound<'_, PyAny>>,
    instants: Option<&Bound<'_, PyAny>>,
) -> Result<Sampling> {
    let sections = opt_count(sections, "sections")?.unwrap_or(33);
    let instants = opt_count(instants, "instants")?.unwrap_or(100);
    if ![33, 3, 2].contains(&sections) {
        return Err(input_err(
            "sections",
            format!("must be 33, 3 or 2 (got {sections})"),
        ));
    }
    if ![100, 10].contains(&instants) {
        return Err(input_err(
            "instants",
            format!("must be 100 or 10 (got {instants})"),
        ));
    }
    Ok(Sampling { sections, instants })
}

impl PyTruth {
    /// Noisy copies of the 100 x 33 data (area with `seed`, flux with `seed + 1`), or None.
    fn noisy(&self, noise: f64, seed: u64) -> Result<Option<(Vec<f64>, Vec<f64>)>> {
        if !(noise.is_finite() && noise >= 0.0) {
            return Err(input_err(
                "noise",
                format!(
                    "must be finite and >= 0 (a fraction of the range, 0.01 = 1 %); got {noise}"
                ),
            ));
        }
        if noise == 0.0 {
            return Ok(None);
        }
        Ok(Some((
            study::add_noise(&self.data.area, noise, seed),
            study::add_noise(&self.data.flux, noise, seed.wrapping_add(1)),
        )))
    }
}

#[pymethods]
impl PyTruth {
    #[getter]
    fn t<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr1(py, self.data.t.clone())
    }
    #[getter]
    fn q_in<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr1(py, self.data.q_in.clone())
    }
    #[getter]
    fn p_out<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr1(py, self.data.p_out.clone())
    }
    #[getter]
    fn z_sections<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr1(py, self.data.z_sections.clone())
    }
    #[getter]
    fn t_instants<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr1(py, self.data.t_instants.clone())
    }
    #[getter]
    fn area<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr2(
            py,
            self.data.area.clone(),
            self.data.t_instants.len(),
            self.data.z_sections.len(),
        )
    }
    #[getter]
    fn flux<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr2(
            py,
            self.data.flux.clone(),
            self.data.t_instants.len(),
            self.data.z_sections.len(),
        )
    }
    #[getter]
    fn beta1(&self) -> f64 {
        self.beta1
    }
    #[getter]
    fn refine(&self) -> usize {
        self.refine
    }
    /// The truth problem (on [0, 5], N = 160 * refine).
    fn problem(&self) -> Result<PyProblem> {
        let p = reference::truth_problem(&truth_opts(self.beta1, self.refine)?)?;
        Ok(PyProblem {
            kind: crate::problem::ProblemKind::Single(p),
            memory_budget: None,
        })
    }
    /// The estimation problem of docs/model.md §7 (on [0.5, 4.5], N = 128) for a value of beta.
    #[pyo3(signature = (beta=None))]
    fn estimation_problem(&self, beta: Option<&Bound<'_, PyAny>>) -> Result<PyProblem> {
        let beta = float_or(beta, "beta", reference::BETA_START)?;
        Ok(PyProblem {
            kind: crate::problem::ProblemKind::Single(reference::estimation_problem(
                &self.data, beta,
            )?),
            memory_budget: None,
        })
    }
    /// The observations of a sampling (sections 33 | 3 | 2, instants 100 | 10), optionally noisy.
    #[pyo3(signature = (sections=None, instants=None, noise=None, seed=None))]
    fn observations(
        &self,
        sections: Option<&Bound<'_, PyAny>>,
        instants: Option<&Bound<'_, PyAny>>,
        noise: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
    ) -> Result<PyObservations> {
        let s = sampling_of(sections, instants)?;
        let noisy = self.noisy(float_or(noise, "noise", 0.0)?, seed_or(seed)?)?;
        let data = noisy.as_ref().map(|(a, q)| (a.as_slice(), q.as_slice()));
        Ok(PyObservations {
            inner: study::observations(&self.data, s, data)?,
            vessel: None,
        })
    }
    fn __repr__(&self) -> String {
        format!(
            "Truth(beta1={}, refine={}, instants={}, sections={})",
            self.beta1,
            self.refine,
            self.data.t_instants.len(),
            self.data.z_sections.len()
        )
    }
}

/// Run the truth of docs/model.md §7 (`beta1` of the truth's wall law; `refine` the mesh factor).
#[pyfunction]
#[pyo3(signature = (beta1=None, refine=None))]
pub fn reference_truth(
    py: Python<'_>,
    beta1: Option<&Bound<'_, PyAny>>,
    refine: Option<&Bound<'_, PyAny>>,
) -> Result<PyTruth> {
    let beta1 = float_or(beta1, "beta1", 0.5)?;
    let refine = opt_count(refine, "refine")?.unwrap_or(1);
    let opts = truth_opts(beta1, refine)?;
    let data = detached(py, |_| reference::truth_data(&opts))?;
    Ok(PyTruth {
        data,
        beta1,
        refine,
    })
}

pub(crate) fn row_dict<'py>(
    py: Python<'py>,
    row: &study::StudyRow,
    res: &EstimateResult,
    start: f64,
) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("sections", row.sections)?;
    d.set_item("instants", row.instants)?;
    d.set_item("beta_estim", row.beta_estim)?;
    d.set_item("J_rel", row.j_rel)?;
    d.set_item("explained", row.explained)?;
    d.set_item("J_fine", row.j_fine)?;
    d.set_item("nit", row.nit)?;
    d.set_item("nfev", row.nfev)?;
    d.set_item("n_scan", row.n_scan)?;
    d.set_item("njev", row.njev)?;
    d.set_item("start", start)?;
    d.set_item("success", res.success)?;
    d.set_item("status", res.status)?;
    d.set_item("message", res.message.clone())?;
    Ok(d)
}

/// Estimate beta for one sampling of the study: `(row, result)` with `row` a dict of the table's
/// columns and `result` the dict of [`estimate`].
#[pyfunction]
#[pyo3(signature = (truth, sections, instants, start=None, noise=None, seed=None, **options))]
#[allow(clippy::too_many_arguments)]
pub fn study_row<'py>(
    py: Python<'py>,
    truth: &Bound<'py, PyAny>,
    sections: &Bound<'py, PyAny>,
    instants: &Bound<'py, PyAny>,
    start: Option<&Bound<'py, PyAny>>,
    noise: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
    options: Option<&Bound<'py, PyDict>>,
) -> Result<Bound<'py, PyTuple>> {
    let truth = truth.cast::<PyTruth>().map_err(|_| {
        type_err(
            "truth",
            format!(
                "must be a tg1d.Truth (from tg1d.reference_truth()); got a {}",
                type_name(truth)
            ),
        )
    })?;
    let s = sampling_of(Some(sections), Some(instants))?;
    let start = float_or(start, "start", reference::BETA_START)?;
    let tr = truth.get();
    let noisy = tr.noisy(float_or(noise, "noise", 0.0)?, seed_or(seed)?)?;
    let (opts, _) = options_of(None, options, "study_row")?;
    let data = &tr.data;
    let (row, res) = detached(py, |_| {
        let d = noisy.as_ref().map(|(a, q)| (a.as_slice(), q.as_slice()));
        study::estimate_beta(data, s, d, start, &opts)
    })?;
    let rd = row_dict(py, &row, &res, start)?;
    let res = result_dict(py, res, None)?;
    Ok(PyTuple::new(py, [rd.into_any(), res.into_any()])?)
}
