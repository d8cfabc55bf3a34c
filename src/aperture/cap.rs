//! Circular apertures (spherical caps) at arbitrary positions: a type the paper does not have,
//! for pores that are not on the equator or not evenly spaced.
//!
//! A direction lies in cap k if its angle to the cap centre c_k is below the angular radius r.
//! Area fraction: n (1 - cos r)/2. Caps may not overlap (centres closer than 2 r).

use super::{check_count, ApertureGeometry};
use crate::error::{Error, Result};
use std::f64::consts::PI;

/// Non-overlapping circular caps.
#[derive(Clone, Debug)]
pub struct Caps {
    centres: Vec<[f64; 3]>,
    /// (polar, azimuth) in rad.
    angles: Vec<[f64; 2]>,
    cos_r: f64,
}

impl Caps {
    /// Caps centred at (polar angle, azimuth) in degrees with angular radius `radius_deg`.
    pub fn new(centres_deg: &[[f64; 2]], radius_deg: f64) -> Result<Caps> {
        check_count(centres_deg.len())?;
        if !(radius_deg > 0.0 && radius_deg < 90.0) {
            return Err(Error::param(
                "radius_deg",
                radius_deg,
                "the cap radius must lie in (0, 90) degrees",
            ));
        }
        let radius = radius_deg.to_radians();
        let angles: Vec<[f64; 2]> = centres_deg
            .iter()
            .map(|c| [c[0].to_radians(), c[1].to_radians()])
            .collect();
        let centres: Vec<[f64; 3]> = angles
            .iter()
            .map(|&[t, p]| [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()])
            .collect();
        for i in 0..centres.len() {
            for j in 0..i {
                let d = crate::mesh::dot(centres[i], centres[j])
                    .clamp(-1.0, 1.0)
                    .acos();
                if d < 2.0 * radius {
                    return Err(Error::param(
                        "radius_deg",
                        radius_deg,
                        format!("caps {j} and {i} overlap ({:.1} deg apart)", d.to_degrees()),
                    ));
                }
            }
        }
        Ok(Caps {
            centres,
            angles,
            cos_r: radius.cos(),
        })
    }
}

impl ApertureGeometry for Caps {
    fn count(&self) -> usize {
        self.centres.len()
    }

    fn locate(&self, p: [f64; 3]) -> Option<usize> {
        let r = crate::mesh::norm(p);
        self.centres
            .iter()
            .position(|c| crate::mesh::dot(*c, p) / r > self.cos_r)
    }

    fn area_fraction(&self) -> f64 {
        self.centres.len() as f64 * (1.0 - self.cos_r) / 2.0
    }

    fn equatorial_span(&self) -> f64 {
        // The equator meets cap k over the azimuths where sin(theta_k) cos(dphi) > cos r.
        self.angles
            .iter()
            .map(|&[t, _]| {
                let s = t.sin();
                if s > self.cos_r {
                    2.0 * (self.cos_r / s).acos()
                } else {
                    0.0
                }
            })
            .sum()
    }

    fn centre_azimuth(&self, k: usize) -> f64 {
        self.angles[k][1].rem_euclid(2.0 * PI)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aperture::label;
    use crate::model::testutil::sphere;

    #[test]
    fn caps_label_their_area_and_reject_overlap() {
        let caps = Caps::new(&[[90.0, 0.0], [30.0, 120.0], [150.0, 240.0]], 25.0).unwrap();
        let mut m = sphere(4);
        let r = label(&mut m, &caps);
        assert!(
            (r.area_fraction_mesh - caps.area_fraction()).abs() < 0.02,
            "{r:?}"
        );
        assert!(r.faces_per_aperture.iter().all(|&c| c > 0));
        // Only the equatorial cap meets the equator, over 2 x 25 degrees.
        assert!((caps.equatorial_span() - 50f64.to_radians()).abs() < 1e-12);
        let err = Caps::new(&[[90.0, 0.0], [90.0, 30.0]], 20.0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("overlap"), "{err}");
    }
}
