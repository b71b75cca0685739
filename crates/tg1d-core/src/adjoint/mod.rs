//! The exact discrete adjoint (backward sweep) and the tangent-linear model (forward mode)
//! of the complete scheme of docs/model.md §3–4: interior Taylor–Galerkin step, boundary and
//! compatibility conditions, boundary-data interpolation, and the measurement operator.
//!
//! Both are derived by hand, map by map (see `ADJOINT.md`): nodal kernels
//! ([`crate::wall_law::kernel_jac`], [`crate::wall_law::characteristics_jac`]), element means,
//! the element-wise assembly of the right-hand side, the 2x2 boundary systems and the
//! tridiagonal mass solve. The memory of the sweep is controlled by a binomial checkpoint
//! schedule ([`crate::history`]).

mod driver;
mod kernel;
pub mod periodic;
mod step;
mod tangent;

pub use driver::{
    gradient, gradient_network, gradient_network_beta1, misfit, misfit_network,
    release_snapshot_buffer, resolve_observations, GradientRun, RunStats,
};
pub use tangent::{tangent, tangent_many, tangent_network, tangent_network_many, TangentRun};

use serde::{Deserialize, Serialize};

/// A vector over every model input: the gradient of J, or a tangent direction.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct InputVector {
    /// per node
    pub a0: Vec<f64>,
    /// per node
    pub beta0: Vec<f64>,
    /// scalar; in a gradient, 0 for a vessel built from beta (which fixes beta1 = 1/2: that
    /// adjoint, a log per node and step, is not computed)
    pub beta1: f64,
    /// scalar
    pub alpha: f64,
    /// scalar
    pub kr: f64,
    /// per sample of the inlet condition's series (empty for a non-reflecting inlet)
    pub inlet: Vec<f64>,
    /// per sample of the outlet condition's series
    pub outlet: Vec<f64>,
    /// initial area per node
    pub initial_area: Vec<f64>,
    /// initial flux per node
    pub initial_flux: Vec<f64>,
    /// Windkessel values `(r1, c, r2)` (empty unless the outlet is a Windkessel)
    #[serde(default)]
    pub windkessel: Vec<f64>,
    /// reflection coefficients at the start and the end (0 where the end is no reflection)
    #[serde(default)]
    pub rt: [f64; 2],
    /// the Kelvin–Voigt coefficient per node (empty for an elastic vessel: the coefficient
    /// does not exist there; docs/model.md §14)
    #[serde(default)]
    pub wall_viscosity: Vec<f64>,
}

impl InputVector {
    /// Zeros shaped for a problem with `n` nodes and the given sample counts.
    pub fn zeros(n: usize, n_inlet: usize, n_outlet: usize) -> InputVector {
        InputVector {
            a0: vec![0.0; n],
            beta0: vec![0.0; n],
            beta1: 0.0,
            alpha: 0.0,
            kr: 0.0,
            inlet: vec![0.0; n_inlet],
            outlet: vec![0.0; n_outlet],
            initial_area: vec![0.0; n],
            initial_flux: vec![0.0; n],
            windkessel: Vec::new(),
            rt: [0.0; 2],
            wall_viscosity: Vec::new(),
        }
    }

    /// Zeros shaped for a vessel of `n` nodes with these conditions at its ends (`None`: a
    /// junction).
    pub fn zeros_for_ends(
        n: usize,
        start: Option<&crate::model::Condition>,
        end: Option<&crate::model::Condition>,
    ) -> InputVector {
        let ns = |c: Option<&crate::model::Condition>| {
            c.and_then(|c| c.series()).map_or(0, |s| s.v.len())
        };
        let mut v = InputVector::zeros(n, ns(start), ns(end));
        if matches!(end, Some(crate::model::Condition::Windkessel(_))) {
            v.windkessel = vec![0.0; 3];
        }
        v
    }

    /// Zeros shaped for every vessel of a network, in its order.
    pub fn zeros_for_network(net: &crate::network::Network) -> Vec<InputVector> {
        use crate::forward::Side;
        (0..net.len())
            .map(|v| {
                let mut d = InputVector::zeros_for_ends(
                    net.vessel(v).mesh.n_nodes(),
                    net.condition(v, Side::Inlet),
                    net.condition(v, Side::Outlet),
                );
                d.wall_viscosity = vec![0.0; net.vessel(v).wall_viscosity.len()];
                d
            })
            .collect()
    }

    /// Zeros shaped for `problem`.
    pub fn zeros_for(problem: &crate::model::Problem) -> InputVector {
        let n = problem.vessel.mesh.n_nodes();
        let ns = |c: &crate::model::Condition| c.series().map_or(0, |s| s.v.len());
        let mut v = InputVector::zeros(n, ns(&problem.inlet), ns(&problem.outlet));
        if matches!(problem.outlet, crate::model::Condition::Windkessel(_)) {
            v.windkessel = vec![0.0; 3];
        }
        v.wall_viscosity = vec![0.0; problem.vessel.wall_viscosity.len()];
        v
    }

    /// `self += a x` (entries of the same shape).
    pub fn axpy(&mut self, a: f64, x: &InputVector) {
        let ax = |y: &mut [f64], x: &[f64]| y.iter_mut().zip(x).for_each(|(y, x)| *y += a * x);
        ax(&mut self.a0, &x.a0);
        ax(&mut self.beta0, &x.beta0);
        self.beta1 += a * x.beta1;
        self.alpha += a * x.alpha;
        self.kr += a * x.kr;
        ax(&mut self.inlet, &x.inlet);
        ax(&mut self.outlet, &x.outlet);
        ax(&mut self.initial_area, &x.initial_area);
        ax(&mut self.initial_flux, &x.initial_flux);
        ax(&mut self.windkessel, &x.windkessel);
        ax(&mut self.rt, &x.rt);
        ax(&mut self.wall_viscosity, &x.wall_viscosity);
    }

    /// Euclidean inner product over all entries.
    pub fn dot(&self, o: &InputVector) -> f64 {
        let d = |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(x, y)| x * y).sum() };
        d(&self.a0, &o.a0)
            + d(&self.beta0, &o.beta0)
            + self.beta1 * o.beta1
            + self.alpha * o.alpha
            + self.kr * o.kr
            + d(&self.inlet, &o.inlet)
            + d(&self.outlet, &o.outlet)
            + d(&self.initial_area, &o.initial_area)
            + d(&self.initial_flux, &o.initial_flux)
            + d(&self.windkessel, &o.windkessel)
            + d(&self.rt, &o.rt)
            + d(&self.wall_viscosity, &o.wall_viscosity)
    }
}
