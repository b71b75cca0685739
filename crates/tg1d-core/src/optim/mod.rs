//! Optimization: the projected L-BFGS solver (an argmin `Solver`) and the estimation driver.

pub mod projected_lbfgs;

pub mod batch;
pub mod estimate;
mod gauss_newton;
pub mod network;
pub mod regularization;
pub mod scan_report;

pub use estimate::{
    estimate, split_blocks, Bounds, EstimateOptions, EstimateResult, GlobalSearch, IterInfo,
    Method, Regularization, MAX_SCAN_POINTS,
};
pub use network::{estimate_network, NetBounds, NetEstimateResult};
pub use projected_lbfgs::{ProjectedLbfgs, Termination};
