//! # tg1d-studies
//!
//! The studies made with `tg1d-core`, kept out of the library a user links against:
//!
//! * [`validation`]: the benchmark of Boileau et al. 2015 (common carotid, upper thoracic aorta)
//!   -- readers of `data/reference/`, the benchmark's problems and error measures, the
//!   calibration on the 3-D data (docs/validation-boileau.md; example `validate`);
//! * [`study`]: the paper's numerical study (tables 1-2) on the stand-in data of docs/model.md §7 --
//!   the six samplings, their observations, the estimation of beta, seeded noise
//!   (docs/study.md; example `study`).
//!
//! The stenosis scenario (docs/identifiability.md) is the example `stenosis` and the test
//! `tests/stenosis.rs`; the example `profile` repeats the docs/model.md §7 forward or gradient for a
//! profiler (docs/performance.md).
//!
//! The dependency goes one way: this crate uses `tg1d-core`, never the reverse.

pub mod study;
pub mod validation;
