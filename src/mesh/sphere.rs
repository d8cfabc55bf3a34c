//! Quasi-uniform triangulations of the sphere at a requested (R0/a)^2.
//! (Stub: to be written.)

use super::Mesh;
use crate::error::Result;

/// Build a triangulated sphere of radius `r0` whose mean edge length a gives
/// (R0/a)^2 close to `r2`. Deterministic for a given `seed`.
pub fn build(r2: f64, r0: f64, seed: u64) -> Result<Mesh> {
    let _ = (r2, r0, seed);
    todo!("sphere::build")
}
