//! `tg1d.Vessel`: mesh, rest area, wall law and the other constants of one vessel.

use crate::convert::{arr1, count_from, opt_float, owned, scalar_or_nodes, shaped, vec1};
use crate::errors::{input_err, Result};
use crate::pickling::{json_err, restorer};
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use tg1d_core::mesh::Mesh;
use tg1d_core::model::Vessel;

pub use tg1d_core::model::DEFAULT_FRICTION;

/// A compliant vessel: mesh, rest area `area0`, wall law (`beta`, or `beta0` and `beta1`),
/// Coriolis coefficient, friction, density and external pressure (CGS units).
#[pyclass(module = "tg1d._tg1d", name = "Vessel", frozen)]
#[derive(Clone)]
pub struct PyVessel {
    /// the core vessel
    pub inner: Vessel,
}

pub(crate) fn build_mesh(
    length: Option<f64>,
    n_elements: Option<&Bound<'_, PyAny>>,
    start: Option<f64>,
    nodes: Option<&Bound<'_, PyAny>>,
) -> Result<Mesh> {
    let nodes = nodes.filter(|n| !n.is_none());
    let n_elements = n_elements.filter(|n| !n.is_none());
    match nodes {
        Some(nd) => {
            if length.is_some() || n_elements.is_some() || start.is_some() {
                return Err(input_err(
                    "nodes",
                    "give either nodes=... or (length, n_elements, start), not both",
                ));
            }
            Ok(Mesh::from_nodes(vec1(nd, "nodes")?)?)
        }
        None => {
            let length = length.ok_or_else(|| {
                input_err(
                    "length",
                    "is missing -- give length and n_elements (uniform mesh) or nodes=array",
                )
            })?;
            let ne = n_elements.ok_or_else(|| {
                input_err(
                    "n_elements",
                    "is missing -- give length and n_elements (uniform mesh) or nodes=array",
                )
            })?;
            let ne = count_from(ne, "n_elements", tg1d_core::mesh::MIN_ELEMENTS)?;
            Ok(Mesh::uniform(start.unwrap_or(0.0), length, ne)?)
        }
    }
}

#[pymethods]
impl PyVessel {
    #[new]
    #[pyo3(signature = (length=None, n_elements=None, start=None, nodes=None, area0=None, beta=None,
                        beta0=None, beta1=None, alpha=None, friction=None, density=None,
                        external_pressure=None, wall_viscosity=None),
           text_signature = "(length=None, n_elements=None, start=None, nodes=None, area0=None, beta=None, \
                              beta0=None, beta1=0.5, alpha=1.0, friction=0.7539822368615503, density=1.0, \
                              external_pressure=0.0, wall_viscosity=None)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        length: Option<&Bound<'_, PyAny>>,
        n_elements: Option<&Bound<'_, PyAny>>,
        start: Option<&Bound<'_, PyAny>>,
        nodes: Option<&Bound<'_, PyAny>>,
        area0: Option<&Bound<'_, PyAny>>,
        beta: Option<&Bound<'_, PyAny>>,
        beta0: Option<&Bound<'_, PyAny>>,
        beta1: Option<&Bound<'_, PyAny>>,
        alpha: Option<&Bound<'_, PyAny>>,
        friction: Option<&Bound<'_, PyAny>>,
        density: Option<&Bound<'_, PyAny>>,
        external_pressure: Option<&Bound<'_, PyAny>>,
        wall_viscosity: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let length = opt_float(length, "length")?;
        let start = opt_float(start, "start")?;
        let mesh = build_mesh(length, n_elements, start, nodes)?;
        let n = mesh.n_nodes();
        let area0 = area0.filter(|a| !a.is_none()).ok_or_else(|| {
            input_err(
                "area0",
                format!("is missing -- give the rest area: a float or an array of shape ({n},)"),
            )
        })?;
        // (conversion only: the defaults and the rules are the core's `VesselBuilder`)
        let mut b = Vessel::builder(mesh, scalar_or_nodes(area0, "area0", n)?);
        if let Some(x) = opt_float(beta, "beta")? {
            b = b.beta(x);
        }
        if let Some(b0) = beta0.filter(|b| !b.is_none()) {
            b = b.beta0(scalar_or_nodes(b0, "beta0", n)?);
        }
        if let Some(x) = opt_float(beta1, "beta1")? {
            b = b.beta1(x);
        }
        if let Some(x) = opt_float(alpha, "alpha")? {
            b = b.alpha(x);
        }
        if let Some(x) = opt_float(friction, "friction")? {
            b = b.friction(x);
        }
        if let Some(x) = opt_float(density, "density")? {
            b = b.density(x);
        }
        if let Some(x) = opt_float(external_pressure, "external_pressure")? {
            b = b.external_pressure(x);
        }
        if let Some(g) = wall_viscosity.filter(|g| !g.is_none()) {
            b = b.wall_viscosity(scalar_or_nodes(g, "wall_viscosity", n)?);
        }
        let inner = b.build()?;
        Ok(PyVessel { inner })
    }

    /// Node coordinates `(N+1,)`.
    #[getter]
    fn z<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr1(py, self.inner.mesh().z().to_vec())
    }
    /// Same as `z`.
    #[getter]
    fn nodes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        self.z(py)
    }
    /// Element sizes `(N,)`.
    #[getter]
    fn h<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr1(py, self.inner.mesh().h().to_vec())
    }
    /// Rest area at every node `(N+1,)`.
    #[getter]
    fn area0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr1(py, self.inner.a0().to_vec())
    }
    /// The Kelvin–Voigt wall coefficient `Gamma` at every node `(N+1,)` (g/s), or `None` for
    /// an elastic wall.
    #[getter]
    fn wall_viscosity<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArrayDyn<f64>>> {
        self.inner
            .is_viscous()
            .then(|| arr1(py, self.inner.wall_viscosity().to_vec()))
    }
    /// The wall-law coefficient actually used at every node `(N+1,)`.
    #[getter]
    fn beta0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        arr1(py, self.inner.beta0().to_vec())
    }
    /// The paper's beta when the vessel was built from it, else None.
    #[getter]
    fn beta(&self) -> Option<f64> {
        self.inner.beta()
    }
    #[getter]
    fn beta1(&self) -> f64 {
        self.inner.beta1()
    }
    #[getter]
    fn alpha(&self) -> f64 {
        self.inner.alpha()
    }
    #[getter]
    fn friction(&self) -> f64 {
        self.inner.kr()
    }
    #[getter]
    fn density(&self) -> f64 {
        self.inner.rho()
    }
    #[getter]
    fn external_pressure(&self) -> f64 {
        self.inner.pext()
    }
    /// Number of elements N.
    #[getter]
    fn n_elements(&self) -> usize {
        self.inner.mesh().n_elements()
    }
    /// Number of nodes N + 1.
    #[getter]
    fn n_nodes(&self) -> usize {
        self.inner.mesh().n_nodes()
    }
    #[getter]
    fn length(&self) -> f64 {
        self.inner.mesh().length()
    }
    #[getter]
    fn start(&self) -> f64 {
        self.inner.mesh().z()[0]
    }

    /// Pressure `Pext + psi(A)` for areas `area` of shape `(N+1,)` or `(k, N+1)`.
    fn pressure<'py>(
        &self,
        py: Python<'py>,
        area: &Bound<'py, PyAny>,
    ) -> Result<Bound<'py, PyArrayDyn<f64>>> {
        let a = owned(area, "area")?;
        let n = self.inner.mesh().n_nodes();
        if a.shape.last() != Some(&n) || a.shape.len() > 2 {
            return Err(input_err(
                "area",
                format!("must have shape ({n},) or (k, {n}); got {:?}", a.shape),
            ));
        }
        let p = self.inner.pressure_rows(&a.v)?;
        Ok(shaped(py, p, &a.shape))
    }

    /// The vessel as JSON (the core's serialization).
    fn to_json(&self) -> Result<String> {
        serde_json::to_string(&self.inner).map_err(|e| json_err("Vessel", e))
    }
    /// A vessel from [`Vessel.to_json`].
    #[staticmethod]
    pub(crate) fn from_json(s: &str) -> Result<Self> {
        let v: Vessel = serde_json::from_str(s).map_err(|e| json_err("Vessel", e))?;
        Ok(PyVessel { inner: v })
    }
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> Result<(Bound<'py, PyAny>, (&'static str, String))> {
        Ok((restorer(py)?, ("Vessel", self.to_json()?)))
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyVessel>()
            .map(|o| o.get().inner == self.inner)
            .unwrap_or(false)
    }
    pub(crate) fn __repr__(&self) -> String {
        let v = &self.inner;
        let wall = match v.beta() {
            Some(b) => format!("beta={b:e}"),
            None => {
                let (mn, mx) = minmax(v.beta0());
                if mn == mx {
                    format!("beta0={mn:e}, beta1={}", v.beta1())
                } else {
                    format!("beta0=[{mn:e} .. {mx:e}], beta1={}", v.beta1())
                }
            }
        };
        let (amn, amx) = minmax(v.a0());
        let area = if amn == amx {
            format!("{amn}")
        } else {
            format!("[{amn} .. {amx}]")
        };
        let visc = if v.is_viscous() {
            let (gmn, gmx) = minmax(v.wall_viscosity());
            if gmn == gmx {
                format!(", wall_viscosity={gmn}")
            } else {
                format!(", wall_viscosity=[{gmn} .. {gmx}]")
            }
        } else {
            String::new()
        };
        format!(
            "Vessel(z=[{}, {}], n_elements={}, area0={area}, {wall}, alpha={}, friction={}, density={}, external_pressure={}{visc})",
            v.mesh().z()[0],
            v.mesh().z()[v.mesh().n_nodes() - 1],
            v.mesh().n_elements(),
            v.alpha(),
            v.kr(),
            v.rho(),
            v.pext()
        )
    }
}

pub(crate) fn minmax(v: &[f64]) -> (f64, f64) {
    v.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        })
}
