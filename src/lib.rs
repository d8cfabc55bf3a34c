//! pollen: the discrete elastic model of pollen-grain infolding (harmomegathy).
//!
//! Data flows one way: scene -> [`mesh`] -> [`aperture`] labels -> [`model`] (rest state, energy)
//! -> [`solve`] (constrained minimization) -> [`pathway`] (volume sweeps) -> [`analysis`]
//! (descriptors, regimes) -> data files -> [`render`] (figures).

// `!(x > 0.0)` is used deliberately throughout: it rejects NaN together with the out-of-range
// values, which `x <= 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod accuracy;
pub mod analysis;
pub mod analyze;
pub mod aperture;
pub mod contact;
pub mod convergence;
pub mod ellipsoid;
pub mod error;
pub mod mesh;
pub mod model;
pub mod pathway;
pub mod phase;
pub mod refine;
pub mod render;
pub mod reread;
pub mod rng;
pub mod rundir;
pub mod scene;
pub mod solve;
pub mod stability;
pub mod study;
pub mod sweep;
pub mod vtk;

pub use error::{Error, Result};
