//! # tg1d-core
//!
//! A one-dimensional blood-flow model (area `A` and flux `Q` along a compliant vessel),
//! discretized by the second-order Taylor–Galerkin scheme of Martin, Clément, Decoene and
//! Gerbeau, its exact discrete adjoint, and parameter estimation by a projected L-BFGS.
//! The discrete model is pinned down in `docs/model.md` (sections cited in the docs below).
//!
//! This crate is what a user links against: the model, the forward and periodic-state drivers
//! ([`forward::periodic`]), the adjoint, the estimation and the choice of its regularization
//! weight ([`optim::regularization`]), identifiability ([`identify`]) and the docs/model.md §7
//! reference problem ([`reference`]). The studies made with it (the Boileau et al. benchmark,
//! the paper's tables, the stenosis scenario) live in the crate `tg1d-studies`, which depends
//! on this one.
//!
//! ```
//! use tg1d_core::adjoint::gradient;
//! use tg1d_core::observe::Observations;
//! use tg1d_core::optim::{estimate, Bounds, EstimateOptions};
//! use tg1d_core::params::Param;
//! use tg1d_core::reference::{estimation_problem, truth_data, TruthOptions};
//!
//! // docs/model.md §7: a pressure pulse in a compliant tube, sampled at 3 sections x 100 instants
//! let truth = truth_data(&TruthOptions::default())?;
//! let problem = estimation_problem(&truth, 2.5e5)?; // the 1-D model with a wrong beta
//!
//! // the measurements: area and flux of the truth at its sections 0, 16, 32 (z = 0.5, 2.5,
//! // 4.5) and all 100 instants, (instant, section) row-major; weights wA = 1, wQ = 0.1
//! let js = [0, 16, 32];
//! let at = |v: &[f64]| -> Vec<f64> { (0..100).flat_map(|k| js.map(|j| v[k * 33 + j])).collect() };
//! let obs = Observations::new(
//!     js.iter().map(|&j| truth.z_sections[j]).collect(),
//!     truth.t_instants.clone(),
//!     at(&truth.area),
//!     at(&truth.flux),
//!     vec![1.0],
//!     vec![0.1],
//! )?;
//!
//! // J and dJ/d(every input) in one forward and one backward sweep, within 1 MiB of history
//! let (misfit, grad, stats) = gradient(&problem, &obs, Some(1 << 20))?;
//! assert!(stats.bytes_held <= 1 << 20 && stats.recomputed_steps > 0);
//! let dj_dbeta = Param::Beta.pullback(&problem, &grad)?[0];
//! assert!(misfit.j > 0.0 && dj_dbeta > 0.0); // beta too large: J decreases with beta
//!
//! // the bound-constrained estimation brings beta back to the truth, 1.87e5
//! let bounds = [Bounds { param: Param::Beta, lo: vec![1e4], hi: vec![2e6] }];
//! let res = estimate(&problem, &obs, &bounds, None, &EstimateOptions::default(), None)?;
//! assert!((res.x[0] / 1.87e5 - 1.0).abs() < 1e-3 && res.success);
//! # Ok::<(), tg1d_core::Tg1dError>(())
//! ```

pub mod adjoint;
pub mod clinical;
pub mod cpu;
pub mod error;
pub mod forward;
pub mod history;
pub mod identify;
pub mod interrupt;
pub mod mesh;
pub mod model;
pub mod network;
pub mod observe;
pub mod openbf;
pub mod optim;
pub mod params;
pub mod reference;
pub(crate) mod simd;
pub mod wall_law;

pub use error::{Result, Tg1dError};
pub use mesh::Mesh;
pub use model::{Condition, Problem, Series, Vessel, Windkessel};
pub use network::{Junction, JunctionPressure, NetProblem, Network};
