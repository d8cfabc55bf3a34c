//! Aperture geometry and the region labels it induces on a mesh.
//!
//! An aperture type is one implementation of [`ApertureGeometry`] (one file: [`colpus`] holds
//! the paper's colpi and pores of the SI formula, [`cap`] circular caps at arbitrary positions)
//! plus one variant of the serializable [`ApertureSpec`] that scenes and command lines use.
//!
//! Labelling follows the SI: a vertex by its own position, a face by its centroid. The
//! per-edge constants that follow from the labels are set in [`crate::model`].

pub mod cap;
pub mod colpus;

use crate::error::{Error, Result};
use crate::mesh::{Mesh, Region};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A family of apertures on the unit sphere. Positions are used through their direction only.
pub trait ApertureGeometry: Send + Sync + std::fmt::Debug {
    /// Number of apertures.
    fn count(&self) -> usize;
    /// Index of the aperture that contains the direction of `p`, if any.
    fn locate(&self, p: [f64; 3]) -> Option<usize>;
    /// Area fraction A_ap/A0 of the continuous geometry (not of a mesh's labels).
    fn area_fraction(&self) -> f64;
    /// Total angular span phi_ap of the apertures along the equator (rad), the normalization of
    /// the equatorial aperture length (paper, Fig. 5c: R0 phi_ap).
    fn equatorial_span(&self) -> f64;
    /// Azimuth (rad) of the centre of aperture k on the equator (for analysis and figures).
    fn centre_azimuth(&self, k: usize) -> f64;
}

/// Psi, the shape parameter of the SI's aperture formula: a number >= 0, or infinity
/// (pole-to-pole colpus), written as the string "inf" in scene and JSON files.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Psi(pub f64);

impl Serialize for Psi {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        if self.0.is_infinite() {
            s.serialize_str("inf")
        } else {
            s.serialize_f64(self.0)
        }
    }
}

impl<'de> Deserialize<'de> for Psi {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Psi, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Num(f64),
            Str(String),
        }
        match Raw::deserialize(d)? {
            Raw::Num(v) => Ok(Psi(v)),
            Raw::Str(s) => s.parse::<Psi>().map_err(serde::de::Error::custom),
        }
    }
}

impl std::str::FromStr for Psi {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Psi, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "inf" | "infinity" | "∞" => Ok(Psi(f64::INFINITY)),
            t => t
                .parse::<f64>()
                .map(Psi)
                .map_err(|_| format!("psi must be a number or 'inf', got '{s}'")),
        }
    }
}

impl std::fmt::Display for Psi {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.is_infinite() {
            write!(f, "inf")
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// Parse an area fraction written as a decimal or a ratio ("1/3").
pub fn parse_fraction(s: &str) -> std::result::Result<f64, String> {
    let s = s.trim();
    let v = if let Some((a, b)) = s.split_once('/') {
        let a: f64 = a
            .trim()
            .parse()
            .map_err(|_| format!("bad numerator in '{s}'"))?;
        let b: f64 = b
            .trim()
            .parse()
            .map_err(|_| format!("bad denominator in '{s}'"))?;
        a / b
    } else {
        s.parse()
            .map_err(|_| format!("'{s}' is not a number or a ratio like 1/3"))?
    };
    Ok(v)
}

/// The apertures of a grain, as written in scenes and run files.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ApertureSpec {
    /// No apertures: a homogeneous shell.
    None,
    /// n equatorial apertures of the SI formula (Psi = inf: colpi; Psi = 1: pores).
    Colpi {
        n: usize,
        /// Requested A_ap/A0; sets phi_c = 2 pi area / n (exact area only for Psi = inf).
        area: f64,
        psi: Psi,
    },
    /// Circular caps at arbitrary positions (a type the paper does not have).
    Caps {
        /// Cap centres as (polar angle, azimuth) in degrees.
        centres_deg: Vec<[f64; 2]>,
        /// Angular radius of every cap in degrees.
        radius_deg: f64,
    },
}

impl ApertureSpec {
    /// Validate the parameters and build the geometry.
    pub fn build(&self) -> Result<Box<dyn ApertureGeometry>> {
        match self {
            ApertureSpec::None => Ok(Box::new(colpus::Colpi::none())),
            ApertureSpec::Colpi { n, area, psi } => {
                Ok(Box::new(colpus::Colpi::new(*n, *area, psi.0)?))
            }
            ApertureSpec::Caps {
                centres_deg,
                radius_deg,
            } => Ok(Box::new(cap::Caps::new(centres_deg, *radius_deg)?)),
        }
    }

    /// Number of apertures.
    pub fn count(&self) -> usize {
        match self {
            ApertureSpec::None => 0,
            ApertureSpec::Colpi { n, .. } => *n,
            ApertureSpec::Caps { centres_deg, .. } => centres_deg.len(),
        }
    }
}

/// What labelling a mesh produced, next to what was asked for.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LabelReport {
    /// Area fraction of the continuous geometry.
    pub area_fraction_geometry: f64,
    /// Area fraction of the labelled faces on the mesh (face areas over total area).
    pub area_fraction_mesh: f64,
    pub aperture_vertices: usize,
    pub aperture_faces: usize,
    /// Labelled faces per aperture.
    pub faces_per_aperture: Vec<usize>,
}

/// Label the vertices (by position) and faces (by centroid) of `mesh` and report the result.
pub fn label(mesh: &mut Mesh, geometry: &dyn ApertureGeometry) -> LabelReport {
    mesh.vertex_region = mesh
        .positions
        .iter()
        .map(|&p| region(geometry.locate(p)))
        .collect();
    let mut per = vec![0usize; geometry.count()];
    let mut area_ap = 0.0;
    let mut area = 0.0;
    mesh.face_region = (0..mesh.faces.len())
        .map(|f| {
            let a = mesh.face_area(f);
            area += a;
            let k = geometry.locate(mesh.face_centroid(f));
            if let Some(k) = k {
                per[k] += 1;
                area_ap += a;
            }
            region(k)
        })
        .collect();
    LabelReport {
        area_fraction_geometry: geometry.area_fraction(),
        area_fraction_mesh: area_ap / area,
        aperture_vertices: mesh
            .vertex_region
            .iter()
            .filter(|r| **r == Region::Aperture)
            .count(),
        aperture_faces: per.iter().sum(),
        faces_per_aperture: per,
    }
}

fn region(k: Option<usize>) -> Region {
    if k.is_some() {
        Region::Aperture
    } else {
        Region::Exine
    }
}

/// Polar angle (0 at +z) and azimuth in [0, 2 pi) of the direction of `p`.
pub fn spherical(p: [f64; 3]) -> (f64, f64) {
    let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    let theta = (p[2] / r).clamp(-1.0, 1.0).acos();
    let phi = p[1].atan2(p[0]).rem_euclid(2.0 * PI);
    (theta, phi)
}

pub(crate) fn check_count(n: usize) -> Result<()> {
    if n > 8 {
        return Err(Error::param(
            "n",
            n,
            "the number of apertures must be 0..=8",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn psi_and_fraction_parse() {
        assert_eq!("inf".parse::<Psi>().unwrap().0, f64::INFINITY);
        assert_eq!("2.5".parse::<Psi>().unwrap().0, 2.5);
        assert!("abc".parse::<Psi>().is_err());
        assert!((parse_fraction("1/3").unwrap() - 1.0 / 3.0).abs() < 1e-15);
        assert_eq!(parse_fraction("0.25").unwrap(), 0.25);
        let spec = ApertureSpec::Colpi {
            n: 3,
            area: 1.0 / 3.0,
            psi: Psi(f64::INFINITY),
        };
        let json = serde_json::to_string(&spec).unwrap();
        assert!(json.contains("\"inf\""), "{json}");
        let back: ApertureSpec = serde_json::from_str(&json).unwrap();
        assert_eq!(back, spec);
    }
}
