//! `tg1d.CuffPressure`, `tg1d.MeanFlow`, `tg1d.FlowSplit`: clinical data (docs/model.md §5.1),
//! accepted in the observation lists of `misfit`, `gradient` and `estimate` next to
//! `tg1d.Observations`. Glue only: the core's `clinical` module holds the rules.

use crate::convert::{float, float_or, text, type_name};
use crate::errors::{input_err, type_err, Result};
use crate::observations::PyObservations;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use tg1d_core::clinical::{Clinical, CuffPressure, FlowSplit, MeanFlow, DEFAULT_SHARPNESS};
use tg1d_core::observe::Observations;

fn opt_text(obj: Option<&Bound<'_, PyAny>>, name: &str) -> Result<Option<String>> {
    match obj.filter(|v| !v.is_none()) {
        Some(v) => Ok(Some(text(v, name)?)),
        None => Ok(None),
    }
}

fn window_of(obj: &Bound<'_, PyAny>) -> Result<(f64, f64)> {
    let items: Vec<Bound<'_, PyAny>> = obj
        .try_iter()
        .map_err(|_| {
            input_err(
                "t_window",
                format!("must be a pair (t0, t1); got a {}", type_name(obj)),
            )
        })?
        .collect::<PyResult<Vec<_>>>()?;
    if items.len() != 2 {
        return Err(input_err(
            "t_window",
            format!("must be a pair (t0, t1); got {} values", items.len()),
        ));
    }
    Ok((
        float(&items[0], "t_window[0]")?,
        float(&items[1], "t_window[1]")?,
    ))
}

fn fl(py: Python<'_>, x: f64) -> Py<PyAny> {
    pyo3::types::PyFloat::new(py, x).into_any().unbind()
}

fn opt(py: Python<'_>, v: Option<&str>) -> Py<PyAny> {
    match v {
        Some(s) => pyo3::types::PyString::new(py, s).into_any().unbind(),
        None => py.None(),
    }
}

/// Cuff systolic and diastolic pressure (dyn/cm²) at section `z` of a vessel over the time
/// window `t_window = (t0, t1)` (one cardiac cycle, say). The model values are a soft maximum
/// and a soft minimum of the site's pressure over the steps of the window,
/// `(1/k) log(mean_n exp(k P_n))` with `k = sharpness` (`-sharpness` for the minimum), which
/// sit inside the true extremes by about `log(...)/k`: with the default `10/mmHg` (7.5e-3
/// cm²/dyn) 0.4 mmHg below the systolic and 0.7 mmHg above the diastolic pressure of a
/// 50/16 mmHg pulse (docs/model.md §5.1). NaN = not measured.
///
/// >>> c = tg1d.CuffPressure(z=1.0, t_window=(2.0, 3.0), systolic=120 * 1333.22,
/// ...                       diastolic=80 * 1333.22, weight_systolic=1e-3, vessel="aorta")
/// >>> c.vessel, c.t_window
/// ('aorta', (2.0, 3.0))
#[pyclass(module = "tg1d._tg1d", name = "CuffPressure", frozen)]
#[derive(Clone)]
pub struct PyCuffPressure {
    c: CuffPressure,
    vessel: Option<String>,
}

#[pymethods]
impl PyCuffPressure {
    #[new]
    #[pyo3(signature = (z, t_window, systolic=None, diastolic=None, weight_systolic=None,
                        weight_diastolic=None, sharpness=None, vessel=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        z: &Bound<'_, PyAny>,
        t_window: &Bound<'_, PyAny>,
        systolic: Option<&Bound<'_, PyAny>>,
        diastolic: Option<&Bound<'_, PyAny>>,
        weight_systolic: Option<&Bound<'_, PyAny>>,
        weight_diastolic: Option<&Bound<'_, PyAny>>,
        sharpness: Option<&Bound<'_, PyAny>>,
        vessel: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let c = CuffPressure {
            z: float(z, "z")?,
            window: window_of(t_window)?,
            systolic: float_or(systolic, "systolic", f64::NAN)?,
            diastolic: float_or(diastolic, "diastolic", f64::NAN)?,
            weight_systolic: float_or(weight_systolic, "weight_systolic", 1.0)?,
            weight_diastolic: float_or(weight_diastolic, "weight_diastolic", 1.0)?,
            sharpness: float_or(sharpness, "sharpness", DEFAULT_SHARPNESS)?,
        };
        Clinical::Cuff(c.clone()).validate(0)?;
        Ok(PyCuffPressure {
            c,
            vessel: opt_text(vessel, "vessel")?,
        })
    }
    /// section
    #[getter]
    fn z(&self) -> f64 {
        self.c.z
    }
    /// the window (t0, t1)
    #[getter]
    fn t_window(&self) -> (f64, f64) {
        self.c.window
    }
    /// systolic pressure, NaN = not measured
    #[getter]
    fn systolic(&self) -> f64 {
        self.c.systolic
    }
    /// diastolic pressure, NaN = not measured
    #[getter]
    fn diastolic(&self) -> f64 {
        self.c.diastolic
    }
    /// weight of the systolic value
    #[getter]
    fn weight_systolic(&self) -> f64 {
        self.c.weight_systolic
    }
    /// weight of the diastolic value
    #[getter]
    fn weight_diastolic(&self) -> f64 {
        self.c.weight_diastolic
    }
    /// k of the soft maximum (cm²/dyn)
    #[getter]
    fn sharpness(&self) -> f64 {
        self.c.sharpness
    }
    /// the vessel (networks), or None
    #[getter]
    fn vessel(&self) -> Option<String> {
        self.vessel.clone()
    }
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> Result<(Bound<'py, pyo3::types::PyType>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let c = &slf.get().c;
        let args: Vec<Py<PyAny>> = vec![
            fl(py, c.z),
            PyTuple::new(py, [c.window.0, c.window.1])?
                .into_any()
                .unbind(),
            fl(py, c.systolic),
            fl(py, c.diastolic),
            fl(py, c.weight_systolic),
            fl(py, c.weight_diastolic),
            fl(py, c.sharpness),
            opt(py, slf.get().vessel.as_deref()),
        ];
        Ok((slf.get_type(), PyTuple::new(py, args)?))
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<PyCuffPressure>().is_ok_and(|o| {
            let o = o.get();
            o.vessel == self.vessel && same_bits(&Clinical::Cuff(o.c.clone()), &self.item())
        })
    }
    fn __repr__(&self) -> String {
        let c = &self.c;
        format!(
            "CuffPressure(z={}, t_window=({}, {}), systolic={}, diastolic={}, weight_systolic={}, weight_diastolic={}, sharpness={}, vessel={:?})",
            c.z, c.window.0, c.window.1, c.systolic, c.diastolic, c.weight_systolic,
            c.weight_diastolic, c.sharpness, self.vessel
        )
    }
}

impl PyCuffPressure {
    fn item(&self) -> Clinical {
        Clinical::Cuff(self.c.clone())
    }
}

/// Mean flow (cm³/s) at section `z` of a vessel over `t_window = (t0, t1)`: the trapezoid time
/// average of `Q` over the steps of the window (its ends rounded inward to steps). NaN = not
/// measured.
///
/// >>> tg1d.MeanFlow(z=0.5, t_window=(2.0, 3.0), value=85.0, weight=0.1).value
/// 85.0
#[pyclass(module = "tg1d._tg1d", name = "MeanFlow", frozen)]
#[derive(Clone)]
pub struct PyMeanFlow {
    m: MeanFlow,
    vessel: Option<String>,
}

#[pymethods]
impl PyMeanFlow {
    #[new]
    #[pyo3(signature = (z, t_window, value, weight=None, vessel=None))]
    fn new(
        z: &Bound<'_, PyAny>,
        t_window: &Bound<'_, PyAny>,
        value: &Bound<'_, PyAny>,
        weight: Option<&Bound<'_, PyAny>>,
        vessel: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let m = MeanFlow {
            z: float(z, "z")?,
            window: window_of(t_window)?,
            value: float(value, "value")?,
            weight: float_or(weight, "weight", 1.0)?,
        };
        Clinical::MeanFlow(m.clone()).validate(0)?;
        Ok(PyMeanFlow {
            m,
            vessel: opt_text(vessel, "vessel")?,
        })
    }
    /// section
    #[getter]
    fn z(&self) -> f64 {
        self.m.z
    }
    /// the window (t0, t1)
    #[getter]
    fn t_window(&self) -> (f64, f64) {
        self.m.window
    }
    /// the mean flow, NaN = not measured
    #[getter]
    fn value(&self) -> f64 {
        self.m.value
    }
    /// weight
    #[getter]
    fn weight(&self) -> f64 {
        self.m.weight
    }
    /// the vessel (networks), or None
    #[getter]
    fn vessel(&self) -> Option<String> {
        self.vessel.clone()
    }
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> Result<(Bound<'py, pyo3::types::PyType>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let m = &slf.get().m;
        let args: Vec<Py<PyAny>> = vec![
            fl(py, m.z),
            PyTuple::new(py, [m.window.0, m.window.1])?
                .into_any()
                .unbind(),
            fl(py, m.value),
            fl(py, m.weight),
            opt(py, slf.get().vessel.as_deref()),
        ];
        Ok((slf.get_type(), PyTuple::new(py, args)?))
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<PyMeanFlow>().is_ok_and(|o| {
            let o = o.get();
            o.vessel == self.vessel
                && same_bits(
                    &Clinical::MeanFlow(o.m.clone()),
                    &Clinical::MeanFlow(self.m.clone()),
                )
        })
    }
    fn __repr__(&self) -> String {
        let m = &self.m;
        format!(
            "MeanFlow(z={}, t_window=({}, {}), value={}, weight={}, vessel={:?})",
            m.z, m.window.0, m.window.1, m.value, m.weight, self.vessel
        )
    }
}

/// Flow split: the mean flow at section `z` of `vessel` divided by the mean flow at
/// `reference_z` of `reference_vessel` (None: the same vessel), both over `t_window`; e.g. the
/// fraction of the aortic flow a daughter carries. NaN = not measured.
///
/// >>> s = tg1d.FlowSplit(z=0.5, reference_z=1.0, t_window=(2.0, 3.0), fraction=0.45,
/// ...                    vessel="iliac_L", reference_vessel="aorta")
/// >>> s.fraction, s.reference_vessel
/// (0.45, 'aorta')
#[pyclass(module = "tg1d._tg1d", name = "FlowSplit", frozen)]
#[derive(Clone)]
pub struct PyFlowSplit {
    f: FlowSplit,
    vessel: Option<String>,
}

#[pymethods]
impl PyFlowSplit {
    #[new]
    #[pyo3(signature = (z, reference_z, t_window, fraction, weight=None, vessel=None,
                        reference_vessel=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        z: &Bound<'_, PyAny>,
        reference_z: &Bound<'_, PyAny>,
        t_window: &Bound<'_, PyAny>,
        fraction: &Bound<'_, PyAny>,
        weight: Option<&Bound<'_, PyAny>>,
        vessel: Option<&Bound<'_, PyAny>>,
        reference_vessel: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let f = FlowSplit {
            z: float(z, "z")?,
            reference_vessel: opt_text(reference_vessel, "reference_vessel")?,
            reference_z: float(reference_z, "reference_z")?,
            window: window_of(t_window)?,
            fraction: float(fraction, "fraction")?,
            weight: float_or(weight, "weight", 1.0)?,
        };
        Clinical::FlowSplit(f.clone()).validate(0)?;
        Ok(PyFlowSplit {
            f,
            vessel: opt_text(vessel, "vessel")?,
        })
    }
    /// section
    #[getter]
    fn z(&self) -> f64 {
        self.f.z
    }
    /// the reference site's section
    #[getter]
    fn reference_z(&self) -> f64 {
        self.f.reference_z
    }
    /// the window (t0, t1)
    #[getter]
    fn t_window(&self) -> (f64, f64) {
        self.f.window
    }
    /// the measured fraction, NaN = not measured
    #[getter]
    fn fraction(&self) -> f64 {
        self.f.fraction
    }
    /// weight
    #[getter]
    fn weight(&self) -> f64 {
        self.f.weight
    }
    /// the vessel (networks), or None
    #[getter]
    fn vessel(&self) -> Option<String> {
        self.vessel.clone()
    }
    /// the reference site's vessel (None: the same vessel)
    #[getter]
    fn reference_vessel(&self) -> Option<String> {
        self.f.reference_vessel.clone()
    }
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> Result<(Bound<'py, pyo3::types::PyType>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let f = &slf.get().f;
        let args: Vec<Py<PyAny>> = vec![
            fl(py, f.z),
            fl(py, f.reference_z),
            PyTuple::new(py, [f.window.0, f.window.1])?
                .into_any()
                .unbind(),
            fl(py, f.fraction),
            fl(py, f.weight),
            opt(py, slf.get().vessel.as_deref()),
            opt(py, f.reference_vessel.as_deref()),
        ];
        Ok((slf.get_type(), PyTuple::new(py, args)?))
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<PyFlowSplit>().is_ok_and(|o| {
            let o = o.get();
            o.vessel == self.vessel
                && same_bits(
                    &Clinical::FlowSplit(o.f.clone()),
                    &Clinical::FlowSplit(self.f.clone()),
                )
        })
    }
    fn __repr__(&self) -> String {
        let f = &self.f;
        format!(
            "FlowSplit(z={}, reference_z={}, t_window=({}, {}), fraction={}, weight={}, vessel={:?}, reference_vessel={:?})",
            f.z, f.reference_z, f.window.0, f.window.1, f.fraction, f.weight, self.vessel,
            f.reference_vessel
        )
    }
}

/// Equal field by field, NaN equal to NaN (a datum not measured equals itself).
fn same_bits(a: &Clinical, b: &Clinical) -> bool {
    let eq = |x: &[f64], y: &[f64]| {
        x.iter()
            .zip(y)
            .all(|(u, v)| u == v || (u.is_nan() && v.is_nan()))
    };
    match (a, b) {
        (Clinical::Cuff(x), Clinical::Cuff(y)) => eq(
            &[
                x.z,
                x.window.0,
                x.window.1,
                x.systolic,
                x.diastolic,
                x.weight_systolic,
                x.weight_diastolic,
                x.sharpness,
            ],
            &[
                y.z,
                y.window.0,
                y.window.1,
                y.systolic,
                y.diastolic,
                y.weight_systolic,
                y.weight_diastolic,
                y.sharpness,
            ],
        ),
        (Clinical::MeanFlow(x), Clinical::MeanFlow(y)) => eq(
            &[x.z, x.window.0, x.window.1, x.value, x.weight],
            &[y.z, y.window.0, y.window.1, y.value, y.weight],
        ),
        (Clinical::FlowSplit(x), Clinical::FlowSplit(y)) => {
            x.reference_vessel == y.reference_vessel
                && eq(
                    &[
                        x.z,
                        x.reference_z,
                        x.window.0,
                        x.window.1,
                        x.fraction,
                        x.weight,
                    ],
                    &[
                        y.z,
                        y.reference_z,
                        y.window.0,
                        y.window.1,
                        y.fraction,
                        y.weight,
                    ],
                )
        }
        _ => false,
    }
}

/// A clinical object's vessel and core datum; None for anything else.
pub(crate) fn clinical_of(obj: &Bound<'_, PyAny>) -> Option<(Option<String>, Clinical)> {
    if let Ok(c) = obj.cast::<PyCuffPressure>() {
        let c = c.get();
        return Some((c.vessel.clone(), c.item()));
    }
    if let Ok(m) = obj.cast::<PyMeanFlow>() {
        let m = m.get();
        return Some((m.vessel.clone(), Clinical::MeanFlow(m.m.clone())));
    }
    if let Ok(f) = obj.cast::<PyFlowSplit>() {
        let f = f.get();
        return Some((f.vessel.clone(), Clinical::FlowSplit(f.f.clone())));
    }
    None
}

/// Is `obj` an observation item (`tg1d.Observations` or a clinical datum)?
pub(crate) fn is_item(obj: &Bound<'_, PyAny>) -> bool {
    obj.cast::<PyObservations>().is_ok() || clinical_of(obj).is_some()
}

/// The observations of a single-vessel problem: one `tg1d.Observations`, one clinical datum,
/// or a list of them with at most one `tg1d.Observations` (the clinical data join it).
pub(crate) fn single_obs_of(obj: &Bound<'_, PyAny>) -> Result<Observations> {
    let items: Vec<Bound<'_, PyAny>> = if is_item(obj) {
        vec![obj.clone()]
    } else {
        obj.try_iter()
            .map_err(|_| {
                type_err(
                    "obs",
                    format!(
                        "must be a tg1d.Observations, a clinical datum (tg1d.CuffPressure, tg1d.MeanFlow, tg1d.FlowSplit) or a list of them; got a {}",
                        type_name(obj)
                    ),
                )
            })?
            .collect::<PyResult<Vec<_>>>()?
    };
    let mut wave: Option<Observations> = None;
    let mut clinical = Vec::new();
    for (k, o) in items.iter().enumerate() {
        if let Ok(w) = o.cast::<PyObservations>() {
            if wave.is_some() {
                return Err(input_err(
                    format!("obs[{k}]"),
                    "is a second tg1d.Observations -- a single vessel takes one (put every section and instant in it) plus any clinical data",
                ));
            }
            wave = Some(w.get().inner.clone());
        } else if let Some((_, c)) = clinical_of(o) {
            clinical.push(c);
        } else {
            return Err(type_err(
                format!("obs[{k}]"),
                format!(
                    "must be a tg1d.Observations or a clinical datum; got a {}",
                    type_name(o)
                ),
            ));
        }
    }
    Ok(match wave {
        Some(w) if clinical.is_empty() => w,
        Some(w) => w.with_clinical(clinical)?,
        None if clinical.is_empty() => {
            return Err(input_err(
                "obs",
                "is an empty list -- give a tg1d.Observations or clinical data",
            ))
        }
        None => Observations::clinical_only(clinical)?,
    })
}
