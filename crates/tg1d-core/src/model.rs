//! Model inputs: the vessel (mesh, fields, scalars), boundary conditions, the problem.

use crate::error::{Result, Tg1dError};
use crate::mesh::Mesh;
use crate::wall_law::Scalars;
use serde::{Deserialize, Serialize};

fn check_positive(name: &str, v: f64) -> Result<()> {
    if !(v > 0.0) || !v.is_finite() {
        return Err(Tg1dError::input(
            name,
            format!("must be a finite number > 0 (got {v})"),
        ));
    }
    Ok(())
}

/// The Kelvin–Voigt coefficient: empty (an elastic wall), or finite and >= 0 at every node.
fn check_wall_viscosity(f: &[f64], n: usize) -> Result<()> {
    if f.is_empty() {
        return Ok(());
    }
    if f.len() != n {
        return Err(Tg1dError::input(
            "wall_viscosity",
            format!(
                "has {} values but the mesh has {n} nodes -- give one value per node or a scalar",
                f.len()
            ),
        ));
    }
    if let Some(i) = f.iter().position(|v| !(*v >= 0.0) || !v.is_finite()) {
        return Err(Tg1dError::input(
            "wall_viscosity",
            format!(
                "must be finite and >= 0 at every node (a wall cannot feed energy to the flow); node {i} has {}",
                f[i]
            ),
        ));
    }
    Ok(())
}

fn check_field_positive(name: &str, f: &[f64], n: usize) -> Result<()> {
    if f.len() != n {
        return Err(Tg1dError::input(
            name,
            format!(
                "has {} values but the mesh has {} nodes -- give one value per node or a scalar",
                f.len(),
                n
            ),
        ));
    }
    if let Some(i) = f.iter().position(|v| !(*v > 0.0) || !v.is_finite()) {
        return Err(Tg1dError::input(
            name,
            format!(
                "must be finite and > 0 at every node; node {i} has {}",
                f[i]
            ),
        ));
    }
    Ok(())
}

/// The vessel: mesh, nodal fields `A0`, `beta0`, and the scalar coefficients (docs/model.md §1).
/// Valid by construction: made by [`Vessel::builder`] and the `with_*` / `set_*` methods, or
/// deserialized, all of which validate; the fields are read through the
/// accessors of the same names.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "VesselData")]
pub struct Vessel {
    /// the mesh
    pub(crate) mesh: Mesh,
    /// rest area at every node
    pub(crate) a0: Vec<f64>,
    /// wall coefficient at every node
    pub(crate) beta0: Vec<f64>,
    /// wall-law power
    pub(crate) beta1: f64,
    /// Coriolis coefficient
    pub(crate) alpha: f64,
    /// friction coefficient Kr
    pub(crate) kr: f64,
    /// density
    pub(crate) rho: f64,
    /// external pressure
    pub(crate) pext: f64,
    /// the paper's `beta` (eq. 6) when the vessel was built from it: `beta0 = 2 rho A0 beta`
    /// is then kept tied to `A0` by every parameterization, and `beta1 = 1/2`
    #[serde(default)]
    pub(crate) beta: Option<f64>,
    /// the Kelvin–Voigt wall coefficient `Gamma` at every node (g/s; docs/model.md §14), or
    /// empty for an elastic wall (no viscous step at all)
    #[serde(default)]
    pub(crate) wall_viscosity: Vec<f64>,
}

/// The default friction coefficient `K_R = 8 pi nu` with `nu = 0.03` cm^2/s (docs/model.md §7).
pub const DEFAULT_FRICTION: f64 = 8.0 * std::f64::consts::PI * 0.03;

/// Builds a [`Vessel`] ([`Vessel::builder`]): the mesh and the rest area, the wall (`beta0`
/// or `beta`), and optional scalars with these defaults: `beta1 = 1/2`, `alpha = 1`,
/// friction [`DEFAULT_FRICTION`], density 1, external pressure 0, an elastic wall.
/// [`VesselBuilder::build`] validates everything and names what it refuses.
#[derive(Clone, Debug)]
#[must_use = "a builder does nothing until `build` is called"]
pub struct VesselBuilder {
    mesh: Mesh,
    a0: Vec<f64>,
    /// `beta0` at every node (with `beta1`)
    beta0: Option<Vec<f64>>,
    /// the paper's scalar `beta`: `beta0 = 2 rho A0 beta`, `beta1 = 1/2`
    beta: Option<f64>,
    beta1: Option<f64>,
    alpha: f64,
    kr: f64,
    rho: f64,
    pext: f64,
    wall_viscosity: Vec<f64>,
}

impl VesselBuilder {
    /// The wall coefficient `beta0` at every node (docs/model.md §2).
    pub fn beta0(mut self, beta0: Vec<f64>) -> Self {
        self.beta0 = Some(beta0);
        self
    }

    /// The paper's scalar stiffness `beta` (eq. 6): `beta0 = 2 rho A0 beta` at every node, kept
    /// tied to `A0` by every parameterization, and `beta1 = 1/2`.
    pub fn beta(mut self, beta: f64) -> Self {
        self.beta = Some(beta);
        self
    }

    /// The wall-law power `beta1` (default 1/2; a vessel built from `beta` has 1/2).
    pub fn beta1(mut self, beta1: f64) -> Self {
        self.beta1 = Some(beta1);
        self
    }

    /// The Coriolis coefficient `alpha` (default 1).
    pub fn alpha(mut self, alpha: f64) -> Self {
        self.alpha = alpha;
        self
    }

    /// The friction coefficient `K_R` (default [`DEFAULT_FRICTION`]).
    pub fn friction(mut self, kr: f64) -> Self {
        self.kr = kr;
        self
    }

    /// The blood density `rho` (default 1).
    pub fn density(mut self, rho: f64) -> Self {
        self.rho = rho;
        self
    }

    /// The external pressure `P_ext` (default 0).
    pub fn external_pressure(mut self, pext: f64) -> Self {
        self.pext = pext;
        self
    }

    /// The Kelvin–Voigt coefficient `Gamma` at every node (docs/model.md §14; default empty:
    /// an elastic wall).
    pub fn wall_viscosity(mut self, gamma: Vec<f64>) -> Self {
        self.wall_viscosity = gamma;
        self
    }

    /// Validate and build.
    pub fn build(self) -> Result<Vessel> {
        let VesselBuilder {
            mesh,
            a0,
            beta0,
            beta,
            beta1,
            alpha,
            kr,
            rho,
            pext,
            wall_viscosity,
        } = self;
        const EITHER: &str = "give exactly one: beta (the paper's eq. 6, beta0 = 2 rho A0 beta, beta1 = 0.5) or beta0 (a float or one value per node)";
        let (beta0, beta) = match (beta0, beta) {
            (Some(_), Some(_)) => {
                return Err(Tg1dError::input(
                    "beta, beta0",
                    format!("both were given -- {EITHER}"),
                ))
            }
            (None, None) => {
                return Err(Tg1dError::input(
                    "beta, beta0",
                    format!("neither was given -- {EITHER}"),
                ))
            }
            (Some(b0), None) => (b0, None),
            (None, Some(beta)) => {
                if let Some(b1) = beta1.filter(|&b| b != 0.5) {
                    return Err(Tg1dError::input(
                        "beta1",
                        format!(
                            "is {b1} but a vessel built from beta has beta1 = 0.5 (eq. 6) -- drop beta1, \
                             or give beta0 = 2 * density * area0 * beta together with beta1"
                        ),
                    ));
                }
                check_positive("beta", beta)?;
                check_positive("density", rho)?;
                check_field_positive("area0", &a0, mesh.n_nodes())?;
                let b0 = Vessel::beta0_from_beta(&a0, rho, beta);
                if let Some(i) = b0.iter().position(|b| !(b.is_finite() && *b > 0.0)) {
                    return Err(Tg1dError::input(
                        "beta",
                        format!("beta0 = 2 rho A0 beta = {:e} at node {i} is out of range (rho = {rho}, A0 = {}, beta = {beta}) -- check the units", b0[i], a0[i]),
                    ));
                }
                (b0, Some(beta))
            }
        };
        let v = Vessel {
            mesh,
            a0,
            beta0,
            beta1: beta1.unwrap_or(0.5),
            alpha,
            kr,
            rho,
            pext,
            beta,
            wall_viscosity,
        };
        v.validate()?;
        Ok(v)
    }
}

/// The serialized form of a [`Vessel`], validated into one on deserialization.
#[derive(Deserialize)]
struct VesselData {
    mesh: Mesh,
    a0: Vec<f64>,
    beta0: Vec<f64>,
    beta1: f64,
    alpha: f64,
    kr: f64,
    rho: f64,
    pext: f64,
    #[serde(default)]
    beta: Option<f64>,
    #[serde(default)]
    wall_viscosity: Vec<f64>,
}

impl TryFrom<VesselData> for Vessel {
    type Error = Tg1dError;
    fn try_from(d: VesselData) -> Result<Vessel> {
        let v = Vessel {
            mesh: d.mesh,
            a0: d.a0,
            beta0: d.beta0,
            beta1: d.beta1,
            alpha: d.alpha,
            kr: d.kr,
            rho: d.rho,
            pext: d.pext,
            beta: d.beta,
            wall_viscosity: d.wall_viscosity,
        };
        v.validate().map_err(crate::error::refused)?;
        Ok(v)
    }
}

impl Vessel {
    /// The mesh.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// Rest area at every node.
    pub fn a0(&self) -> &[f64] {
        &self.a0
    }

    /// Wall coefficient at every node.
    pub fn beta0(&self) -> &[f64] {
        &self.beta0
    }

    /// Wall-law power.
    pub fn beta1(&self) -> f64 {
        self.beta1
    }

    /// Coriolis coefficient.
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// Friction coefficient `K_R`.
    pub fn kr(&self) -> f64 {
        self.kr
    }

    /// Density.
    pub fn rho(&self) -> f64 {
        self.rho
    }

    /// External pressure.
    pub fn pext(&self) -> f64 {
        self.pext
    }

    /// The paper's `beta` when the vessel was built from it.
    pub fn beta(&self) -> Option<f64> {
        self.beta
    }

    /// The Kelvin–Voigt coefficient at every node (empty: an elastic wall).
    pub fn wall_viscosity(&self) -> &[f64] {
        &self.wall_viscosity
    }

    /// Start building a vessel on `mesh` with rest area `area0` at every node; give its wall
    /// by [`VesselBuilder::beta0`] or [`VesselBuilder::beta`], then
    /// [`VesselBuilder::build`] (which validates).
    ///
    /// ```
    /// use tg1d_core::{Mesh, Vessel};
    /// let mesh = Mesh::uniform(0.0, 10.0, 50).unwrap();
    /// let v = Vessel::builder(mesh, vec![0.8; 51])
    ///     .beta(2e5)
    ///     .friction(0.5)
    ///     .build()
    ///     .unwrap();
    /// assert_eq!(v.beta1(), 0.5);
    /// assert_eq!(v.alpha(), 1.0);
    /// ```
    pub fn builder(mesh: Mesh, area0: Vec<f64>) -> VesselBuilder {
        VesselBuilder {
            mesh,
            a0: area0,
            beta0: None,
            beta: None,
            beta1: None,
            alpha: 1.0,
            kr: DEFAULT_FRICTION,
            rho: 1.0,
            pext: 0.0,
            wall_viscosity: Vec::new(),
        }
    }

    /// Check every field (every constructor and deserialization call it).
    pub fn validate(&self) -> Result<()> {
        self.mesh.validate()?;
        let n = self.mesh.n_nodes();
        check_field_positive("area0", &self.a0, n)?;
        check_field_positive("beta0", &self.beta0, n)?;
        check_positive("beta1", self.beta1)?;
        check_positive("alpha", self.alpha)?;
        check_positive("density", self.rho)?;
        if !(self.kr >= 0.0) || !self.kr.is_finite() {
            return Err(Tg1dError::input(
                "friction",
                format!("must be finite and >= 0 (got {})", self.kr),
            ));
        }
        if !self.pext.is_finite() {
            return Err(Tg1dError::input(
                "external_pressure",
                format!("must be finite (got {})", self.pext),
            ));
        }
        check_wall_viscosity(&self.wall_viscosity, n)?;
        if let Some(beta) = self.beta {
            check_positive("beta", beta)?;
            if self.beta1 != 0.5 {
                return Err(Tg1dError::input("beta", "a vessel built from beta has beta1 = 1/2 -- build it with beta0 to use another beta1"));
            }
            let b0 = Vessel::beta0_from_beta(&self.a0, self.rho, beta);
            if let Some(i) = (0..n).find(|&i| b0[i].to_bits() != self.beta0[i].to_bits()) {
                return Err(Tg1dError::input(
                    "beta0",
                    format!("is {:e} at node {i}, but a vessel built from beta = {beta} has beta0 = 2 rho A0 beta = {:e} there -- give beta0 without beta, or beta alone", self.beta0[i], b0[i]),
                ));
            }
        }
        Ok(())
    }

    /// This vessel with a visco-elastic (Kelvin–Voigt) wall of coefficient `gamma` per node
    /// (docs/model.md §14; zeros are allowed: the viscous step then runs and changes nothing,
    /// and the gradient with respect to the coefficient is defined). An empty `gamma` makes
    /// the wall elastic again.
    pub fn with_wall_viscosity(mut self, gamma: Vec<f64>) -> Result<Vessel> {
        check_wall_viscosity(&gamma, self.mesh.n_nodes())?;
        self.wall_viscosity = gamma;
        Ok(self)
    }

    /// This vessel with the friction coefficient `kr` (finite, >= 0).
    pub fn with_friction(mut self, kr: f64) -> Result<Vessel> {
        self.kr = kr;
        self.validate()?;
        Ok(self)
    }

    /// Is the wall visco-elastic (a coefficient given, zero or not)?
    pub fn is_viscous(&self) -> bool {
        !self.wall_viscosity.is_empty()
    }

    /// Set the rest area, keeping `beta0 = 2 rho A0 beta` for a vessel built from `beta`.
    pub fn set_area0(&mut self, a0: Vec<f64>) -> Result<()> {
        check_field_positive("area0", &a0, self.mesh.n_nodes())?;
        if let Some(beta) = self.beta {
            let b0 = Vessel::beta0_from_beta(&a0, self.rho, beta);
            if let Some(i) = b0.iter().position(|b| !(b.is_finite() && *b > 0.0)) {
                return Err(Tg1dError::input(
                    "area0",
                    format!("beta0 = 2 rho A0 beta = {:e} at node {i} is out of range (A0 = {:e}) -- check the units", b0[i], a0[i]),
                ));
            }
            self.beta0 = b0;
        }
        self.a0 = a0;
        Ok(())
    }

    /// The paper's parameterization (eq. 6): `beta0_i = 2 rho A0_i beta`, `beta1 = 1/2`.
    pub fn beta0_from_beta(a0: &[f64], rho: f64, beta: f64) -> Vec<f64> {
        a0.iter().map(|a| 2.0 * rho * a * beta).collect()
    }

    /// The scalar coefficients.
    pub fn scalars(&self) -> Scalars {
        Scalars {
            alpha: self.alpha,
            beta1: self.beta1,
            kr: self.kr,
            rho: self.rho,
        }
    }

    /// Pressure `Pext + psi(A)` at every node for the areas `a`.
    pub fn pressure(&self, a: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; a.len()];
        self.pressure_into(a, &mut out);
        out
    }

    /// The pressure of every row of `area` (row-major, rows of one value per node), in one
    /// vector of the same shape: bitwise [`Vessel::pressure`] of each row. Every area must be
    /// finite and > 0 (the wall law's domain): else an `Input` error on `area` naming the
    /// first bad entry.
    pub fn pressure_rows(&self, area: &[f64]) -> Result<Vec<f64>> {
        if let Some(k) = area.iter().position(|a| !(a.is_finite() && *a > 0.0)) {
            return Err(Tg1dError::input(
                "area",
                format!(
                    "must be finite and > 0 at every entry (the wall law psi(A) is defined for A > 0); entry {k} is {}",
                    area[k]
                ),
            ));
        }
        let mut out = crate::error::try_vec(
            area.len(),
            "the pressures of the trajectory",
            crate::forward::TRAJECTORY_FIX,
        )?;
        crate::history::pages::advise_huge_pages(&mut out);
        out.resize(area.len(), 0.0);
        let n = self.a0.len();
        for (row, o) in area.chunks(n).zip(out.chunks_mut(n)) {
            self.pressure_into(row, o);
        }
        Ok(out)
    }

    /// [`Vessel::pressure`] into `out` (the power chosen once, not per node: see
    /// `wall_law::pow_b1`; the square-root loop vectorizes).
    fn pressure_into(&self, a: &[f64], out: &mut [f64]) {
        let n = a.len().min(out.len()).min(self.a0.len());
        let (a, out, a0, b0) = (&a[..n], &mut out[..n], &self.a0[..n], &self.beta0[..n]);
        let pext = self.pext;
        if self.beta1 == 0.5 {
            for i in 0..n {
                out[i] = pext + b0[i] * ((a[i] / a0[i]).sqrt() - 1.0);
            }
        } else {
            for i in 0..n {
                out[i] = pext + crate::wall_law::psi(a[i], a0[i], b0[i], self.beta1);
            }
        }
    }
}

/// Time samples of a boundary datum, interpolated linearly onto `t^{n+1}`. Valid by
/// construction: made by [`Series::new`] (or [`Series::with_values`]) or deserialized, both of
/// which validate; the fields are read through [`Series::t`], [`Series::v`],
/// [`Series::periodic`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SeriesData")]
pub struct Series {
    /// sample times, strictly increasing
    pub(crate) t: Vec<f64>,
    /// sample values
    pub(crate) v: Vec<f64>,
    /// wrap time into `[t_0, t_last)` (the samples span one period; the value at `t_last`
    /// should equal the one at `t_0`)
    pub(crate) periodic: bool,
}

/// The serialized form of a [`Series`], validated into one on deserialization.
#[derive(Deserialize)]
struct SeriesData {
    t: Vec<f64>,
    v: Vec<f64>,
    periodic: bool,
}

impl TryFrom<SeriesData> for Series {
    type Error = Tg1dError;
    fn try_from(d: SeriesData) -> Result<Series> {
        Series::new("boundary samples", d.t, d.v, d.periodic).map_err(crate::error::refused)
    }
}

impl Series {
    /// Validated samples.
    pub fn new(name: &str, t: Vec<f64>, v: Vec<f64>, periodic: bool) -> Result<Series> {
        let s = Series { t, v, periodic };
        s.validate(name)?;
        Ok(s)
    }

    /// The sample times (strictly increasing).
    pub fn t(&self) -> &[f64] {
        &self.t
    }

    /// The sample values.
    pub fn v(&self) -> &[f64] {
        &self.v
    }

    /// Whether time wraps into `[t_0, t_last)`.
    pub fn periodic(&self) -> bool {
        self.periodic
    }

    /// These samples, periodic or not (validated like [`Series::new`]).
    pub fn with_periodic(&self, name: &str, periodic: bool) -> Result<Series> {
        Series::new(name, self.t.clone(), self.v.clone(), periodic)
    }

    /// These samples with the values `v` (validated like [`Series::new`]; `name` names the
    /// datum in errors).
    pub fn with_values(&self, name: &str, v: Vec<f64>) -> Result<Series> {
        Series::new(name, self.t.clone(), v, self.periodic)
    }

    /// Check the samples (at construction and deserialization).
    fn validate(&self, name: &str) -> Result<()> {
        let (t, v) = (&self.t, &self.v);
        if t.len() != v.len() {
            return Err(Tg1dError::data(
                name,
                format!(
                    "{} sample times but {} values -- give one value per time",
                    t.len(),
                    v.len()
                ),
            ));
        }
        if t.len() < 2 {
            return Err(Tg1dError::data(
                name,
                format!("needs at least 2 samples (got {})", t.len()),
            ));
        }
        if let Some(i) = t.iter().position(|x| !x.is_finite()) {
            return Err(Tg1dError::data(
                name,
                format!("sample time {i} is {} -- times must be finite", t[i]),
            ));
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Tg1dError::data(
                name,
                format!(
                    "sample value {i} (t = {}) is {} -- values must be finite",
                    t[i], v[i]
                ),
            ));
        }
        if let Some(i) = (1..t.len()).find(|&i| !(t[i] > t[i - 1])) {
            return Err(Tg1dError::data(
                name,
                format!(
                    "sample times must be strictly increasing: t[{}] = {} then t[{}] = {} -- sort the samples",
                    i - 1,
                    t[i - 1],
                    i,
                    t[i]
                ),
            ));
        }
        if !(t[t.len() - 1] - t[0]).is_finite() {
            return Err(Tg1dError::data(
                name,
                "the span of the sample times overflows -- use times of moderate size",
            ));
        }
        Ok(())
    }

    /// Interpolation weights at time `tq`: `value = (1 - w) v[k] + w v[k+1]`.
    /// `None` when `tq` lies outside the samples of a non-periodic series.
    pub fn weights(&self, tq: f64) -> Option<(usize, f64)> {
        let n = self.t.len();
        let (t0, t1) = (self.t[0], self.t[n - 1]);
        let tol = 1e-9 * (t1 - t0);
        let mut tt = tq;
        if self.periodic {
            let period = t1 - t0;
            tt = t0 + (tq - t0).rem_euclid(period);
        } else if tq < t0 - tol || tq > t1 + tol {
            return None;
        }
        let tt = tt.clamp(t0, t1);
        let k = last_at_or_before(&self.t, tt).min(n - 2);
        let w = ((tt - self.t[k]) / (self.t[k + 1] - self.t[k])).clamp(0.0, 1.0);
        Some((k, w))
    }
}

/// The last index `k` with `t[k] <= tt`, for sorted `t` and `t[0] <= tt <= t[n-1]`: the same
/// index as `partition_point(|x| x <= tt) - 1`. Guessed by linear interpolation first and
/// corrected by a short walk (one or two comparisons for evenly spaced samples, as the
/// stepper asks once per step), with the binary search as the fallback.
#[inline]
fn last_at_or_before(t: &[f64], tt: f64) -> usize {
    let n = t.len();
    let (t0, t1) = (t[0], t[n - 1]);
    let guess = ((tt - t0) / (t1 - t0) * (n - 1) as f64).floor();
    // NaN or out of range (t1 == t0 cannot happen: the times increase) -> the fallback
    if guess >= 0.0 && guess < n as f64 {
        let mut g = guess as usize;
        for _ in 0..8 {
            if t[g] > tt {
                g -= 1; // t[0] <= tt, so g > 0 here
            } else if g + 1 < n && t[g + 1] <= tt {
                g += 1;
            } else {
                return g;
            }
        }
    }
    t.partition_point(|&x| x <= tt).max(1) - 1
}

/// A physical boundary condition (docs/model.md §4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Condition {
    /// prescribed flux `q(t)`
    Flux(Series),
    /// prescribed pressure `p(t)`
    Pressure(Series),
    /// prescribed area `a(t)`
    Area(Series),
    /// incoming characteristic frozen at its initial value
    NonReflecting,
    /// three-element Windkessel (outlet only, docs/model.md §8)
    Windkessel(Windkessel),
    /// reflection (openBF's `Rt`, docs/model.md §9): the incoming characteristic is `-Rt`
    /// times the outgoing one, both measured from the initial state; `Rt = 0` is
    /// [`Condition::NonReflecting`]
    Reflection(f64),
}

/// Three-element (RCR) Windkessel at the outlet (docs/model.md §8):
/// `Q (1 + R1/R2) + C R1 dQ/dt = (P - Pout)/R2 + C dP/dt`.
///
/// Discretized by backward Euler, with the wall law linearized about the outlet state of step
/// n (`P^{n+1} = P^n + psi'(A^n) (A^{n+1} - A^n)`), so that the outlet is still one 2x2 linear
/// system with the outgoing characteristic.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Windkessel {
    /// proximal resistance (>= 0)
    pub r1: f64,
    /// compliance (> 0)
    pub c: f64,
    /// distal resistance (> 0)
    pub r2: f64,
    /// venous pressure
    pub p_out: f64,
}

impl Windkessel {
    /// Validated Windkessel values.
    pub fn new(r1: f64, c: f64, r2: f64, p_out: f64) -> Result<Windkessel> {
        if !(r1 >= 0.0) || !r1.is_finite() {
            return Err(Tg1dError::input(
                "windkessel r1",
                format!("must be finite and >= 0 (got {r1})"),
            ));
        }
        check_positive("windkessel c", c)?;
        check_positive("windkessel r2", r2)?;
        if !p_out.is_finite() {
            return Err(Tg1dError::input(
                "windkessel p_out",
                format!("must be finite (got {p_out})"),
            ));
        }
        Ok(Windkessel { r1, c, r2, p_out })
    }
}

impl Condition {
    /// The sampled data, if any.
    pub fn series(&self) -> Option<&Series> {
        match self {
            Condition::Flux(s) | Condition::Pressure(s) | Condition::Area(s) => Some(s),
            Condition::NonReflecting | Condition::Windkessel(_) | Condition::Reflection(_) => None,
        }
    }

    /// A short name.
    pub fn kind(&self) -> &'static str {
        match self {
            Condition::Flux(_) => "flux",
            Condition::Pressure(_) => "pressure",
            Condition::Area(_) => "area",
            Condition::NonReflecting => "non-reflecting",
            Condition::Windkessel(_) => "windkessel",
            Condition::Reflection(_) => "reflection",
        }
    }

    /// Check this condition's values at `place` ("inlet", "outlet", or "vessel 'v' start");
    /// `start`: the condition sits at z = 0 of its vessel (no Windkessel there).
    pub fn validate_values(&self, place: &str, start: bool) -> Result<()> {
        match self {
            Condition::Windkessel(_) if start => Err(Tg1dError::input(
                place,
                "a Windkessel is an outlet condition -- use it at the end (z = L) of a vessel",
            )),
            Condition::Windkessel(w) => Windkessel::new(w.r1, w.c, w.r2, w.p_out).map(|_| ()),
            Condition::Reflection(rt) if !(rt.abs() <= 1.0) => Err(Tg1dError::input(
                format!("{place} reflection rt"),
                format!("must be in [-1, 1] (got {rt}) -- 0 is non-reflecting, 1 a closed end"),
            )),
            _ => Ok(()),
        }
    }

    /// Check that this condition's samples at `place` cover `[dt, n_steps dt]`.
    pub fn validate_samples(&self, place: &str, dt: f64, n_steps: usize) -> Result<()> {
        let t_end = dt * n_steps as f64;
        if let Some(s) = self.series() {
            // (the samples themselves are valid: a Series is validated when it is made)
            if !s.periodic {
                let (t0, t1) = (s.t[0], s.t[s.t.len() - 1]);
                let tol = 1e-9 * (t1 - t0);
                if t0 > dt + tol || t1 < t_end - tol {
                    return Err(Tg1dError::data(
                        format!("{place} {}", self.kind()),
                        format!(
                            "samples cover t in [{t0:e}, {t1:e}] but the run needs values for t in [{dt:e}, {t_end:e}] \
                             (n_steps * dt) -- give samples over the whole run, mark them periodic, or shorten the run"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The fewest steps a run has.
pub const MIN_STEPS: usize = 1;

/// Check `dt` and `n_steps` of a run.
pub(crate) fn validate_time(dt: f64, n_steps: usize) -> Result<()> {
    check_positive("dt", dt)?;
    if n_steps < MIN_STEPS {
        return Err(Tg1dError::input(
            "n_steps",
            format!("must be at least {MIN_STEPS}"),
        ));
    }
    if n_steps > MAX_STEPS {
        return Err(Tg1dError::input(
            "n_steps",
            format!("{n_steps} steps is more than the {MAX_STEPS} tg1d runs in one problem -- split the run (forward::periodic runs cycle by cycle) or take a larger dt"),
        ));
    }
    let t_end = dt * n_steps as f64;
    if !t_end.is_finite() {
        return Err(Tg1dError::input(
            "dt / n_steps",
            format!("the end time dt * n_steps = {t_end} overflows"),
        ));
    }
    Ok(())
}

/// Check an initial state `(area, flux)` for a vessel of `n` nodes (`what` names it in messages).
pub(crate) fn validate_initial(what: &str, a: &[f64], q: &[f64], n: usize) -> Result<()> {
    for (name, v) in [("area", a), ("flux", q)] {
        if v.len() != n {
            return Err(Tg1dError::input(
                format!("{what}initial {name}"),
                format!(
                    "has {} values; the mesh has {n} nodes -- give one value per node",
                    v.len()
                ),
            ));
        }
    }
    if let Some(i) = a.iter().position(|v| !(*v > 0.0) || !v.is_finite()) {
        return Err(Tg1dError::input(
            format!("{what}initial area"),
            format!("must be finite and > 0; node {i} has {}", a[i]),
        ));
    }
    if let Some(i) = q.iter().position(|v| !v.is_finite()) {
        return Err(Tg1dError::input(
            format!("{what}initial flux"),
            format!("must be finite; node {i} has {}", q[i]),
        ));
    }
    Ok(())
}

/// The largest number of time steps of one problem.
pub const MAX_STEPS: usize = 1_000_000_000;

/// A complete forward problem: a vessel, its two conditions, the time step, the step count
/// and the initial state. Valid by construction: [`Problem::new`], the `with_*` methods and
/// deserialization all check it, so its fields are private and read through accessors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ProblemData")]
pub struct Problem {
    /// the vessel
    pub(crate) vessel: Vessel,
    /// condition at z = z_0
    pub(crate) inlet: Condition,
    /// condition at z = z_N
    pub(crate) outlet: Condition,
    /// time step
    pub(crate) dt: f64,
    /// number of steps
    pub(crate) n_steps: usize,
    /// initial areas (None: A0)
    pub(crate) initial_area: Option<Vec<f64>>,
    /// initial fluxes (None: 0)
    pub(crate) initial_flux: Option<Vec<f64>>,
}

/// The serialized form of a [`Problem`], validated into one on deserialization.
#[derive(Deserialize)]
struct ProblemData {
    vessel: Vessel,
    inlet: Condition,
    outlet: Condition,
    dt: f64,
    n_steps: usize,
    #[serde(default)]
    initial_area: Option<Vec<f64>>,
    #[serde(default)]
    initial_flux: Option<Vec<f64>>,
}

impl TryFrom<ProblemData> for Problem {
    type Error = Tg1dError;
    fn try_from(d: ProblemData) -> Result<Problem> {
        let p = Problem {
            vessel: d.vessel,
            inlet: d.inlet,
            outlet: d.outlet,
            dt: d.dt,
            n_steps: d.n_steps,
            initial_area: d.initial_area,
            initial_flux: d.initial_flux,
        };
        p.validate().map_err(crate::error::refused)?;
        Ok(p)
    }
}

impl Problem {
    /// Build and validate a problem.
    pub fn new(
        vessel: Vessel,
        inlet: Condition,
        outlet: Condition,
        dt: f64,
        n_steps: usize,
        initial: Option<(Vec<f64>, Vec<f64>)>,
    ) -> Result<Problem> {
        let (initial_area, initial_flux) = match initial {
            None => (None, None),
            Some((a, q)) => (Some(a), Some(q)),
        };
        let p = Problem {
            vessel,
            inlet,
            outlet,
            dt,
            n_steps,
            initial_area,
            initial_flux,
        };
        p.validate()?;
        Ok(p)
    }

    /// The vessel.
    pub fn vessel(&self) -> &Vessel {
        &self.vessel
    }

    /// The condition at `z = z_0`.
    pub fn inlet(&self) -> &Condition {
        &self.inlet
    }

    /// The condition at `z = z_N`.
    pub fn outlet(&self) -> &Condition {
        &self.outlet
    }

    /// The time step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The number of steps.
    pub fn n_steps(&self) -> usize {
        self.n_steps
    }

    /// The initial areas (None: `A0`).
    pub fn initial_area(&self) -> Option<&[f64]> {
        self.initial_area.as_deref()
    }

    /// The initial fluxes (None: 0).
    pub fn initial_flux(&self) -> Option<&[f64]> {
        self.initial_flux.as_deref()
    }

    /// This problem with another vessel (validated against the rest: the initial state's
    /// length).
    pub fn with_vessel(mut self, vessel: Vessel) -> Result<Problem> {
        self.vessel = vessel;
        self.validate()?;
        Ok(self)
    }

    /// This problem with other conditions.
    pub fn with_conditions(mut self, inlet: Condition, outlet: Condition) -> Result<Problem> {
        self.inlet = inlet;
        self.outlet = outlet;
        self.validate()?;
        Ok(self)
    }

    /// This problem with another time step and step count (the samples must cover the run).
    pub fn with_time(mut self, dt: f64, n_steps: usize) -> Result<Problem> {
        self.dt = dt;
        self.n_steps = n_steps;
        self.validate()?;
        Ok(self)
    }

    /// This problem with `n_steps` steps (the samples must cover the run).
    pub fn with_n_steps(self, n_steps: usize) -> Result<Problem> {
        let dt = self.dt;
        self.with_time(dt, n_steps)
    }

    /// This problem from another initial state `(A^0, Q^0)` (None: rest).
    pub fn with_initial(mut self, initial: Option<(Vec<f64>, Vec<f64>)>) -> Result<Problem> {
        (self.initial_area, self.initial_flux) = match initial {
            None => (None, None),
            Some((a, q)) => (Some(a), Some(q)),
        };
        self.validate()?;
        Ok(self)
    }

    /// Check what the parts do not check alone: both conditions and their coverage of the
    /// run, the time step and step count, the initial state (the vessel and the samples are
    /// valid by construction). Every way of making a problem calls it, so the entry points
    /// do not.
    pub(crate) fn validate(&self) -> Result<()> {
        validate_time(self.dt, self.n_steps)?;
        if matches!(self.inlet, Condition::Windkessel(_)) {
            return Err(Tg1dError::input(
                "inlet",
                "a Windkessel is an outlet condition -- use it as the outlet",
            ));
        }
        self.outlet.validate_values("outlet", false)?;
        self.inlet.validate_values("inlet", true)?;
        self.inlet
            .validate_samples("inlet", self.dt, self.n_steps)?;
        self.outlet
            .validate_samples("outlet", self.dt, self.n_steps)?;
        let n = self.vessel.mesh.n_nodes();
        match (&self.initial_area, &self.initial_flux) {
            (None, None) => {}
            (Some(a), Some(q)) => validate_initial("", a, q, n)?,
            _ => {
                return Err(Tg1dError::input(
                    "initial",
                    "give both the initial area and the initial flux, or neither",
                ));
            }
        }
        Ok(())
    }

    /// The initial state `(A^0, Q^0)`.
    pub fn initial_state(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.vessel.mesh.n_nodes();
        (
            self.initial_area
                .clone()
                .unwrap_or_else(|| self.vessel.a0.clone()),
            self.initial_flux.clone().unwrap_or_else(|| vec![0.0; n]),
        )
    }

    /// Time of step `n`.
    pub fn time(&self, n: usize) -> f64 {
        n as f64 * self.dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolated_search_is_the_binary_search() {
        // evenly spaced, clustered and geometric samples; queries on, between and at the ends
        let mut grids: Vec<Vec<f64>> = vec![
            (0..50).map(|k| 0.1 * k as f64).collect(),
            vec![0.0, 1e-9, 2e-9, 0.5, 0.50001, 0.9, 1.0],
            (0..40).map(|k| 1.3f64.powi(k) - 1.0).collect(),
            vec![-2.0, 3.0],
        ];
        grids.push((0..1000).map(|k| (k as f64).powi(3)).collect());
        for t in &grids {
            let (t0, t1) = (t[0], t[t.len() - 1]);
            let mut qs: Vec<f64> = t.clone();
            qs.extend((0..=997).map(|j| t0 + (t1 - t0) * j as f64 / 997.0));
            qs.extend(t.windows(2).map(|w| 0.5 * (w[0] + w[1])));
            for &tt in &qs {
                let expect = t.partition_point(|&x| x <= tt) - 1;
                assert_eq!(last_at_or_before(t, tt), expect, "tt = {tt:e}");
            }
        }
    }
}
