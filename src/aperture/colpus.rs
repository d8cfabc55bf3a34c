//! The SI's aperture model: n equatorial apertures, from pole-to-pole colpi (Psi = inf) to
//! near-circular pores (Psi = 1).
//!
//! With alpha = 2 pi/n, phi~ = phi - floor(phi/alpha) alpha and
//! theta_Psi(phi~) = Psi sqrt((phi_c/2)^2 - (phi~ - phi_c/2)^2), a direction (polar angle
//! theta in [0, pi], azimuth phi) lies in aperture k = floor(phi/alpha) if phi~ < phi_c and
//! |theta - pi/2| < theta_Psi. Aperture k therefore spans azimuths [k alpha, k alpha + phi_c),
//! centred at k alpha + phi_c/2 (the SI's placement, MODEL-NOTES 2: not centred on an axis).
//! Readings of the SI text that we fixed (MODEL-NOTES 2): the polar angle runs over [0, pi]; the
//! polar span is min(Psi phi_c, pi). phi_c = 2 pi (A_ap/A0)/n is exact for Psi = inf only: for
//! finite Psi the area is smaller, and `area_fraction` reports the true value.

use super::{check_count, spherical, ApertureGeometry};
use crate::error::{Error, Result};
use std::f64::consts::PI;

/// n apertures of the SI formula.
#[derive(Clone, Debug)]
pub struct Colpi {
    n: usize,
    phi_c: f64,
    psi: f64,
}

impl Colpi {
    /// No apertures.
    pub fn none() -> Colpi {
        Colpi {
            n: 0,
            phi_c: 0.0,
            psi: 0.0,
        }
    }

    /// n apertures with requested area fraction `area` (sets phi_c) and shape `psi`.
    pub fn new(n: usize, area: f64, psi: f64) -> Result<Colpi> {
        check_count(n)?;
        if n == 0 {
            return Ok(Colpi::none());
        }
        if !(area > 0.0 && area < 1.0) {
            return Err(Error::param(
                "area",
                area,
                "A_ap/A0 must lie in (0, 1): at 1 or more neighbouring apertures overlap",
            ));
        }
        if !(psi > 0.0) || psi.is_nan() {
            return Err(Error::param(
                "psi",
                psi,
                "the aperture shape parameter must be > 0 (or inf)",
            ));
        }
        Ok(Colpi {
            n,
            phi_c: 2.0 * PI * area / n as f64,
            psi,
        })
    }

    /// Equatorial angular width phi_c of one aperture (rad).
    pub fn phi_c(&self) -> f64 {
        self.phi_c
    }

    /// Polar half-span theta_Psi at reduced azimuth `t` (rad), capped at pi/2.
    fn half_span(&self, t: f64) -> f64 {
        let h = self.phi_c / 2.0;
        let w = (h * h - (t - h) * (t - h)).max(0.0).sqrt();
        if w == 0.0 {
            0.0
        } else if self.psi.is_infinite() {
            PI / 2.0
        } else {
            (self.psi * w).min(PI / 2.0)
        }
    }
}

impl ApertureGeometry for Colpi {
    fn count(&self) -> usize {
        self.n
    }

    fn locate(&self, p: [f64; 3]) -> Option<usize> {
        if self.n == 0 {
            return None;
        }
        let (theta, phi) = spherical(p);
        let alpha = 2.0 * PI / self.n as f64;
        let k = ((phi / alpha).floor() as usize).min(self.n - 1);
        let t = phi - k as f64 * alpha;
        if t < self.phi_c && (theta - PI / 2.0).abs() < self.half_span(t) {
            Some(k)
        } else {
            None
        }
    }

    fn area_fraction(&self) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        if self.psi.is_infinite() {
            return self.n as f64 * self.phi_c / (2.0 * PI);
        }
        // Area of one aperture: int_0^phi_c 2 sin(theta_Psi(t)) dt (band |theta - pi/2| < span).
        let m = 4000;
        let h = self.phi_c / m as f64;
        let f = |t: f64| 2.0 * self.half_span(t).sin();
        let simpson: f64 = (0..=m)
            .map(|i| {
                let w = if i == 0 || i == m {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                w * f(i as f64 * h)
            })
            .sum::<f64>()
            * h
            / 3.0;
        self.n as f64 * simpson / (4.0 * PI)
    }

    fn equatorial_span(&self) -> f64 {
        self.n as f64 * self.phi_c
    }

    fn centre_azimuth(&self, k: usize) -> f64 {
        k as f64 * 2.0 * PI / self.n.max(1) as f64 + self.phi_c / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aperture::label;
    use crate::model::testutil::sphere;

    #[test]
    fn colpus_area_is_exact_and_pores_smaller() {
        let c = Colpi::new(3, 1.0 / 3.0, f64::INFINITY).unwrap();
        assert!((c.area_fraction() - 1.0 / 3.0).abs() < 1e-9);
        // MODEL-NOTES 2: Psi = 1, 2, 4 give about 0.27, 0.52, 0.85 of the colpus area.
        for (psi, ratio) in [(1.0, 0.27), (2.0, 0.52), (4.0, 0.85)] {
            let r = Colpi::new(3, 1.0 / 3.0, psi).unwrap().area_fraction() / (1.0 / 3.0);
            assert!((r - ratio).abs() < 0.015, "psi {psi}: ratio {r}");
        }
    }

    #[test]
    fn placement_follows_the_si_formula() {
        let c = Colpi::new(3, 1.0 / 3.0, f64::INFINITY).unwrap();
        let dir = |phi: f64, theta: f64| {
            [
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            ]
        };
        let alpha = 2.0 * PI / 3.0;
        for k in 0..3 {
            let centre = c.centre_azimuth(k);
            assert_eq!(c.locate(dir(centre, PI / 2.0)), Some(k));
            assert_eq!(
                c.locate(dir(centre, 0.05)),
                Some(k),
                "colpi reach the poles"
            );
            assert_eq!(
                c.locate(dir(k as f64 * alpha + c.phi_c() + 0.01, PI / 2.0)),
                None
            );
        }
        let pore = Colpi::new(3, 1.0 / 3.0, 1.0).unwrap();
        assert_eq!(
            pore.locate(dir(pore.centre_azimuth(0), 0.3)),
            None,
            "pores stay near the equator"
        );
    }

    #[test]
    fn labelled_mesh_fraction_is_close_to_the_geometry() {
        let mut m = sphere(4);
        let c = Colpi::new(3, 1.0 / 3.0, f64::INFINITY).unwrap();
        let r = label(&mut m, &c);
        assert_eq!(r.faces_per_aperture.len(), 3);
        assert!((r.area_fraction_mesh - 1.0 / 3.0).abs() < 0.03, "{r:?}");
    }

    #[test]
    fn bad_parameters_are_named() {
        assert!(Colpi::new(3, 1.0, f64::INFINITY)
            .unwrap_err()
            .to_string()
            .contains("area"));
        assert!(Colpi::new(3, 0.0, f64::INFINITY).is_err());
        assert!(Colpi::new(9, 0.3, f64::INFINITY)
            .unwrap_err()
            .to_string()
            .contains("n = 9"));
        assert!(Colpi::new(3, 0.3, -1.0)
            .unwrap_err()
            .to_string()
            .contains("psi"));
    }
}
