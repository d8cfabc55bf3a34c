//! The SI's analytic estimate of the maximally infolded grain ("Analytical approximations for
//! the bounding box dimensions and the volume of the maximally infolded shape").
//!
//! The closed grain is taken to be a prolate spheroid whose exine has not stretched: its
//! equatorial circumference is the hydrated one with the apertures excised, so its equatorial
//! radius is `R0 (1 - phi)` with `phi = phi_ap / 2 pi = A_ap/A0`, and the exine's meridians keep
//! their length, which the SI turns into a polar half-axis `R0 (1 + phi)`. Its volume over the
//! sphere's is `(1 - phi)^2 (1 + phi)`, hence
//!
//! ```text
//! (u_x + u_y)/4R0 = 1 - phi,   u_z/2R0 = 1 + phi,   Delta V_in/V0 = phi + phi^2 - phi^3,
//! ```
//!
//! and, with the volume the infolded apertures themselves take up (the SI's correction, which
//! matters for n = 1 and 2), `Delta V_in/V0 = phi + phi^2 - phi^3 - phi^2 (1 + phi) / (2n)`.
//! The estimate ignores elasticity: it is what the simulated closure volumes are compared with.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// The ellipsoid estimate of a closed grain with `n` apertures of total area fraction `phi`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosedGrain {
    /// A_ap/A0 (equal to phi_ap / 2 pi for colpi).
    pub area_fraction: f64,
    pub n: usize,
    /// (u_x + u_y)/4R0 of the closed grain: `1 - phi`.
    pub eq_size: f64,
    /// u_z/2R0 of the closed grain: `1 + phi`.
    pub z_size: f64,
    /// Delta V_in/V0 = phi + phi^2 - phi^3 (SI Eq. S3, apertures' own volume neglected).
    pub dv_in: f64,
    /// Delta V_in/V0 with the apertures' volume subtracted: `dv_in - phi^2 (1 + phi)/(2n)`.
    pub dv_in_corrected: f64,
}

/// The SI's estimate for `n >= 1` apertures covering the fraction `area_fraction` in (0, 1) of
/// the surface. Errors on values outside those ranges.
pub fn closed_grain(area_fraction: f64, n: usize) -> Result<ClosedGrain> {
    let phi = area_fraction;
    if !(phi.is_finite() && phi > 0.0 && phi < 1.0) {
        return Err(Error::param(
            "aperture area fraction",
            phi,
            "must lie in (0, 1)",
        ));
    }
    if n == 0 {
        return Err(Error::param("aperture number", n, "must be at least 1"));
    }
    let dv_in = phi + phi * phi - phi * phi * phi;
    Ok(ClosedGrain {
        area_fraction: phi,
        n,
        eq_size: 1.0 - phi,
        z_size: 1.0 + phi,
        dv_in,
        dv_in_corrected: dv_in - phi * phi * (1.0 + phi) / (2.0 * n as f64),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_numbers_the_si_prints() {
        // "For phi = 1/3, this gives 2/3 and 4/3."
        let third = closed_grain(1.0 / 3.0, 3).expect("estimate");
        assert!((third.eq_size - 2.0 / 3.0).abs() < 1e-15);
        assert!((third.z_size - 4.0 / 3.0).abs() < 1e-15);
        // "For 0.25, 0.33 and 0.41 the equation predicts 0.30, 0.41 and 0.51" (0.33 is the
        // tricolpate 1/3: 0.33 itself gives 0.403).
        for (phi, printed) in [(0.25, 0.30), (1.0 / 3.0, 0.41), (0.41, 0.51)] {
            let e = closed_grain(phi, 3).expect("estimate");
            assert!(
                (e.dv_in - printed).abs() < 0.005,
                "phi {phi}: {} vs the SI's {printed}",
                e.dv_in
            );
        }
    }

    #[test]
    fn volume_is_the_spheroids_and_the_correction_shrinks_with_n() {
        for phi in [0.1, 0.25, 0.41, 0.6] {
            let e = closed_grain(phi, 3).expect("estimate");
            // V/V0 of a spheroid with semi-axes R0 eq, R0 eq, R0 z.
            let v = e.eq_size * e.eq_size * e.z_size;
            assert!((1.0 - v - e.dv_in).abs() < 1e-14, "phi {phi}");
            let one = closed_grain(phi, 1).expect("n = 1");
            let four = closed_grain(phi, 4).expect("n = 4");
            assert!(one.dv_in_corrected < e.dv_in_corrected);
            assert!(e.dv_in_corrected < four.dv_in_corrected);
            assert!(four.dv_in_corrected < e.dv_in);
            assert!(
                (one.dv_in - one.dv_in_corrected - phi * phi * (1.0 + phi) / 2.0).abs() < 1e-15
            );
        }
    }

    #[test]
    fn bad_input_is_refused() {
        assert!(closed_grain(0.0, 3).is_err());
        assert!(closed_grain(1.0, 3).is_err());
        assert!(closed_grain(f64::NAN, 3).is_err());
        assert!(closed_grain(0.3, 0).is_err());
    }
}
