//! Shape descriptors of folded shells and the folding-regime classifier.
//!
//! Input: the rest (hydrated) mesh with its region labels, its [`Topology`], the
//! [`ApertureLayout`] and a deformed configuration (one position per rest vertex, same faces).
//! Output: one [`Descriptors`] value per shape (serde, written as a per-shape JSON file), with a
//! flat form ([`Descriptors::flat`], [`Descriptors::csv_header`], [`Descriptors::csv_record`]) for
//! one CSV row per shape, and a [`Regime`] from [`classify`].
//!
//! # Conventions
//! - Lengths are in mesh units; `R0` is the mean distance of the rest vertices from the origin
//!   (the radius the rest vertices sit on), `a` the mean rest edge length. Quantities whose name
//!   ends in `_r0` or `_a` are divided by `R0` or `a`.
//! - The rest sphere is centred at the origin with its poles on z. Aperture identity (which of
//!   the n apertures a face or vertex belongs to) and everything "near a pole" or "near the
//!   equator" is decided on REST positions, so it follows material points as the shell folds.
//! - The deformed shell may drift and turn (the solver fixes neither): it is first turned about
//!   its vertex centroid into the rest mesh's frame by the best-fitting rotation
//!   ([`Analyzer::to_rest_frame`]), so that the z axis and the aperture azimuths keep their
//!   meaning; then every descriptor that needs a centre uses the VERTEX CENTROID `c` of the
//!   deformed positions (the mean of the vertex
//!   positions). It always lies inside the convex hull of the shape, so rays cast from it start
//!   inside the bounding box. The "equatorial plane" is `z = c_z` and the symmetry axis is the
//!   line through `c` parallel to z. The bounding box uses the fixed x, y, z axes (as the SI of
//!   the paper does) and is translation invariant.
//! - Region of an edge: from its two adjacent faces ([`EdgeKind`]). Faces without labels take
//!   the majority label of their vertices; vertices without labels the majority label of their
//!   faces (ties go to aperture); a mesh with no labels at all is all exine.
//!
//! # Descriptors
//! - [`BoundingBox`]: u_x, u_y, u_z, `eq_size = (u_x + u_y)/(4 R0)`, `z_size = u_z/(2 R0)`,
//!   `elongation = 2 u_z/(u_x + u_y)` (paper Figs. 2, 3, 5).
//! - [`BandSection`]: the paper's equatorial cross-section, the vertices with
//!   `|z - c_z| < 0.04 R0` (Fig. 2 caption), labelled aperture/exine.
//! - [`Section`]: the exact intersection of the polyhedral surface with the plane `z = c_z`,
//!   chained into closed loops, with the total equatorial length of the apertures scaled by its
//!   hydrated value `R0 phi_ap` (Fig. 5c) and per aperture.
//! - [`Strain`]: per-edge `(l - l0)/l0`, extremes and where they sit.
//! - [`Curvature`]: discrete mean curvature per vertex (cotangent formula, mixed Voronoi area).
//! - [`Symmetry`]: C_n and mirror measures from a ray-cast radial function (see [`Symmetry`] for the measure and its noise floor).
//! - [`Closure`]: per-aperture minimum rim-to-rim gap and the closed flag.
//! - `intersections`: pairs of faces sharing no vertex that intersect (exact test of
//!   [`crate::contact::self_intersections`]).

mod closure;
mod curvature;
mod section;
mod strain;
mod symmetry;
#[cfg(test)]
mod tests;

use crate::error::{Error, Result};
use crate::mesh::{self, Mesh, Region, Topology};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::f64::consts::PI;

// ------------------------------------------------------------------------------------------
// Thresholds and fixed parameters: all in one place, each with its reason.
// ------------------------------------------------------------------------------------------

/// Version of the reading: bumped whenever a change here makes the same shape read differently
/// (a regime, a size, a symmetry measure), so that results computed before it can be told apart
/// and re-read ([`crate::reread`]) without solving their branches again. Results record it
/// (`analysis_version`; files older than the field read as 1).
/// - 1: descriptors of the raw solver positions.
/// - 2: every shape first turned into the rest frame ([`Analyzer::to_rest_frame`]): the solver
///   leaves rigid rotations of a few degrees, which moved the symmetry measures by up to
///   0.02 R0 and so the regimes near their tolerance.
pub const VERSION: u32 = 2;

/// Half-width of the paper's equatorial ring of vertices, in units of R0.
/// Reason: Fig. 2 caption, "z-coordinates between -0.04 R0 and 0.04 R0".
pub const BAND_HALF_WIDTH_R0: f64 = 0.04;

/// Polar cap half-angle in degrees. An edge is "near a pole" when the polar angle of its REST
/// midpoint is within this angle of either pole; rim vertices and exine vertices inside the caps
/// are left out of the closure and exine-concavity tests.
/// Reason: all colpi meet at the poles, where the rims of different apertures and the
/// compression hot spots the SI describes ("two small portions of the aperture separating the
/// apertural depression from the poles") sit; 20 degrees covers that region (cos 20 deg = 0.94,
/// the caps hold 6 % of the area) at every mesh resolution used, while leaving the rims over
/// most of their pole-to-pole length.
pub const POLE_CAP_DEG: f64 = 20.0;

/// Equatorial band of the closure test: rim vertices with `|rest z| < 0.25 R0` (polar angle
/// within ~14.5 degrees of the equator).
/// Reason: the paper judges closure on equatorial cross-sections (Figs. 2-4); a band rather than
/// a ring keeps several rows of rim vertices on each side even on coarse meshes (the band is
/// 0.5 R0 high: ~14 rows of vertices at (R0/a)^2 = 592, ~7 at 165, 3-4 rim vertices per side at
/// 44).
pub const CLOSURE_BAND_Z_R0: f64 = 0.25;

/// A colpus is closed when the minimum distance between a left-rim and a right-rim vertex in the
/// equatorial band is below this many mean rest edge lengths `a`, or when the rims have crossed.
/// Reason: vertices along the two rims are staggered, so even when the rim lines meet the
/// nearest vertex pair is up to ~a/2 apart, and a short-range self-avoidance term keeps touching
/// sheets ~0.3 a apart (MODEL-NOTES 8): touching rims give gaps of 0.3-0.7 a. An open colpus has a
/// mouth of order R0 phi_c (17 a for phi_c = 2 pi/9 at (R0/a)^2 = 592), so 1 a separates the two
/// cases with a margin on both sides.
pub const CLOSED_GAP_A: f64 = 1.0;

/// A face is degenerate for the curvature when `2 A < DEGENERATE_REL * l_max^2` (l_max its
/// longest edge), i.e. its smallest angle is below ~1e-8 rad; it then contributes nothing.
/// Reason: cotangents of such a face exceed 1e8 and carry no geometric information; the value
/// only has to be far below any angle a sane triangle has.
pub const DEGENERATE_REL: f64 = 1e-8;

/// A shape is "nearly C_n / mirror symmetric" when its symmetry measures (in R0) are at most
/// `max(CN_NEARLY_SYMMETRIC, SYMMETRY_BREAK_FACTOR * floor)`.
/// Reason: a C_n-symmetric fold on an irregular mesh is not exactly symmetric (the jagged
/// aperture borders differ by ~a between apertures; an estimate of that effect at
/// (R0/a)^2 = 592 gives an RMS radial difference of order 2e-3 R0), while apertures folding
/// differently move whole aperture regions by 0.1-0.3 R0, an RMS of 0.05-0.15 R0 over the
/// sphere. 0.02 R0 sits an order of magnitude above the first and a factor >2 below the second.
pub const CN_NEARLY_SYMMETRIC: f64 = 0.02;

/// A pathway has left C_n symmetry where the C_n measure first exceeds this factor times the
/// noise floor ([`symmetry_breaking`]).
/// Reason: measured on a jittered (R0/a)^2 = 165 test mesh, smooth C_n-symmetric analytic
/// deformations score 1.2-1.3x the rest floor, a symmetric fold with kinks at the rims ~7x the
/// rest floor (which is why the floor should come from symmetric FOLDED shapes), while a genuine
/// asymmetry grows the measure by one to two orders of magnitude (a 0.1 R0 dent: 26x the rest
/// floor, 3.6x the fold). 5 is clear of the symmetric shapes' scatter around their own floor and
/// reached early in a bifurcation.
pub const SYMMETRY_BREAK_FACTOR: f64 = 5.0;

/// Smallest noise floor [`symmetry_breaking`] and [`classify`] accept, in R0.
/// Reason: about the sagitta-level floor of a paper-resolution rest mesh ((R0/a)^2 = 592 gives
/// a^2/(8 R0) = 2e-4 R0); a zero or garbage floor must not shrink the threshold to nothing.
pub const MIN_NOISE_FLOOR: f64 = 1e-4;

/// An interior exine vertex (at least [`EXINE_INTERIOR_RINGS`] edges from any aperture vertex,
/// outside the polar caps) counts as concave when `H R0 < EXINE_CONCAVE_H_R0`.
/// Reason: the interapertural exine of a regular fold only bends (it stays a convex strip, H > 0),
/// while a sunken exine region has H R0 of order -1; -0.5 is clear of the cotangent-formula noise
/// on irregular meshes (~0.1-0.2 in H R0) around a merely flattened region (H ~ 0).
pub const EXINE_CONCAVE_H_R0: f64 = -0.5;

/// Graph distance (in edges) from the aperture below which exine vertices are not "interior".
/// Reason: the rim of a folding colpus bends sharply on the exine side within ~1-2 edges; 3 edges
/// keeps that hinge zone out while leaving most of the interapertural exine (33 a wide at the
/// equator for n = 3, A_ap/A0 = 1/3, (R0/a)^2 = 592).
pub const EXINE_INTERIOR_RINGS: u32 = 3;

/// The exine is "deformed" (regime asymmetric) when more than this fraction of the interior exine
/// area (mixed vertex areas) is concave.
/// Reason: 0 for regular folds (both synthetic ones in the tests: exactly 0.000); a single sunken
/// exine region of depth 0.3 R0 and angular width 0.3 rad on a tricolpate grain already makes
/// 2.6 %, three of them 8 %; 2 % flags one such region while leaving room for isolated noisy
/// vertices.
pub const EXINE_CONCAVE_MAX_FRACTION: f64 = 0.02;

/// Default number of polar-angle rows of the ray-cast grid.
pub const SYMMETRY_N_THETA: usize = 32;
/// Minimum number of azimuth columns of the ray-cast grid (rounded up to a multiple of n).
pub const SYMMETRY_N_PHI_MIN: usize = 64;

// ------------------------------------------------------------------------------------------
// Aperture layout
// ------------------------------------------------------------------------------------------

/// Placement of the n equatorial apertures (the convention the aperture module follows).
///
/// With `alpha = 2 pi/n`, aperture k occupies the azimuth range `[k alpha, k alpha + phi_c)` at
/// the equator; its centre line is at azimuth `k alpha + phi_c/2`. The aperture identity of a
/// face or vertex is the azimuth sector `k = floor(phi/alpha)` of its REST position
/// (phi in [0, 2 pi); of the face centroid for faces).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ApertureLayout {
    /// Number of apertures, >= 1.
    pub n: usize,
    /// Azimuthal width of each aperture at the equator, radians, in (0, 2 pi/n].
    pub phi_c: f64,
}

impl ApertureLayout {
    /// A checked layout.
    pub fn new(n: usize, phi_c: f64) -> Result<ApertureLayout> {
        let l = ApertureLayout { n, phi_c };
        l.validate()?;
        Ok(l)
    }

    /// Colpi covering `area_fraction` = A_ap/A0 of the sphere (Psi = infinity):
    /// `phi_c = 2 pi (A_ap/A0)/n`.
    pub fn colpi(n: usize, area_fraction: f64) -> Result<ApertureLayout> {
        if !(area_fraction > 0.0 && area_fraction <= 1.0) {
            return Err(Error::param(
                "area_fraction",
                area_fraction,
                "must be in (0, 1]",
            ));
        }
        if n == 0 {
            return Err(Error::param("n", n, "at least one aperture"));
        }
        ApertureLayout::new(n, 2.0 * PI * area_fraction / n as f64)
    }

    /// Check n >= 1 and 0 < phi_c <= 2 pi/n.
    pub fn validate(&self) -> Result<()> {
        if self.n == 0 {
            return Err(Error::param("n", self.n, "at least one aperture"));
        }
        if !(self.phi_c > 0.0 && self.phi_c <= self.alpha() * (1.0 + 1e-12)) {
            return Err(Error::param(
                "phi_c",
                self.phi_c,
                format!("must be in (0, 2 pi/n = {}]", self.alpha()),
            ));
        }
        Ok(())
    }

    /// Angular period between apertures, `alpha = 2 pi/n` (radians).
    pub fn alpha(&self) -> f64 {
        2.0 * PI / self.n as f64
    }

    /// Total equatorial angular span of the apertures, `phi_ap = n phi_c` (radians).
    pub fn phi_ap(&self) -> f64 {
        self.n as f64 * self.phi_c
    }

    /// Azimuth of the centre line of aperture k, `k alpha + phi_c/2` (radians).
    pub fn centre(&self, k: usize) -> f64 {
        k as f64 * self.alpha() + 0.5 * self.phi_c
    }

    /// Azimuth sector `floor(phi/alpha)` of a point (phi in [0, 2 pi)), in 0..n.
    pub fn sector(&self, p: [f64; 3]) -> usize {
        let k = (azimuth(p) / self.alpha()).floor();
        if k.is_finite() && k > 0.0 {
            (k as usize).min(self.n - 1)
        } else {
            0
        }
    }
}

/// Azimuth of a point about the z axis, in [0, 2 pi).
pub(crate) fn azimuth(p: [f64; 3]) -> f64 {
    let a = p[1].atan2(p[0]);
    if a < 0.0 {
        a + 2.0 * PI
    } else {
        a
    }
}

/// An angle wrapped into [-pi, pi].
pub(crate) fn wrap_pi(x: f64) -> f64 {
    x - 2.0 * PI * (x / (2.0 * PI)).round()
}

/// Polar angle of a point measured from +z, in [0, pi] (0 for the origin).
pub(crate) fn polar(p: [f64; 3]) -> f64 {
    let r = mesh::norm(p);
    if r > 0.0 {
        (p[2] / r).clamp(-1.0, 1.0).acos()
    } else {
        0.0
    }
}

// ------------------------------------------------------------------------------------------
// Output types
// ------------------------------------------------------------------------------------------

/// Where an edge sits: both adjacent faces exine, both aperture, or one of each.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EdgeKind {
    Exine,
    Aperture,
    Mixed,
}

impl EdgeKind {
    /// `exine`, `aperture` or `mixed`.
    pub fn as_str(self) -> &'static str {
        match self {
            EdgeKind::Exine => "exine",
            EdgeKind::Aperture => "aperture",
            EdgeKind::Mixed => "mixed",
        }
    }
}

/// Axis-aligned bounding box of the deformed vertices (fixed axes, mesh units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoundingBox {
    pub min: [f64; 3],
    pub max: [f64; 3],
    pub u_x: f64,
    pub u_y: f64,
    pub u_z: f64,
    /// (u_x + u_y)/(4 R0): 1 for the hydrated sphere.
    pub eq_size: f64,
    /// u_z/(2 R0): 1 for the hydrated sphere.
    pub z_size: f64,
    /// 2 u_z/(u_x + u_y) (0 if u_x + u_y = 0).
    pub elongation: f64,
}

/// One vertex of the paper's equatorial ring.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BandPoint {
    pub vertex: u32,
    /// x - c_x, y - c_y (mesh units).
    pub x: f64,
    pub y: f64,
    /// z - c_z (mesh units).
    pub dz: f64,
    pub region: Region,
    /// Aperture index of an aperture vertex (from its rest azimuth), None for exine.
    pub aperture: Option<usize>,
}

/// The paper's equatorial cross-section: vertices with |z - c_z| < half_width (Fig. 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BandSection {
    /// Height of the plane, the vertex centroid's z (mesh units).
    pub z_c: f64,
    /// Half-width of the ring, 0.04 R0 (mesh units).
    pub half_width: f64,
    pub points: Vec<BandPoint>,
    pub n_aperture: usize,
    pub n_exine: usize,
}

/// One chained component of the exact plane section.
///
/// Segment i runs from `points[i]` to `points[i + 1]` and lies in a face of region `region[i]`
/// (aperture index `aperture[i]`). A closed loop repeats its first point at the end. Points are
/// (x - c_x, y - c_y) in mesh units. Loops run counter-clockwise seen from +z where the outward
/// normal points away from the enclosed region (direction z x n), so an outer boundary is CCW.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SectionLoop {
    pub points: Vec<[f64; 2]>,
    pub region: Vec<Region>,
    pub aperture: Vec<Option<usize>>,
    pub closed: bool,
    /// Length of the loop (mesh units).
    pub length: f64,
}

/// Exact intersection of the surface with the plane z = c_z.
///
/// Vertices exactly on the plane count as above it (a symbolic perturbation), so every crossed
/// face holds one segment and, on a closed oriented mesh, the segments always chain into closed
/// loops.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Section {
    pub z_c: f64,
    pub loops: Vec<SectionLoop>,
    /// Total length (mesh units).
    pub length: f64,
    /// Length lying in exine faces.
    pub length_exine: f64,
    /// Length lying in aperture faces.
    pub length_aperture: f64,
    /// Length per aperture k (index = k, mesh units).
    pub aperture_lengths: Vec<f64>,
    /// length/(2 pi R0): ~1 for the hydrated sphere.
    pub length_scaled: f64,
    /// length_aperture/(R0 phi_ap): the paper's Fig. 5c quantity (1 = hydrated value).
    pub aperture_length_scaled: f64,
    /// `aperture_lengths[k] / (R0 phi_c)`.
    pub aperture_lengths_scaled: Vec<f64>,
    /// The same ratio for the rest mesh itself (its polygonal section and jagged labels make it
    /// differ slightly from 1): divide by it to scale by the mesh's own hydrated value instead.
    pub aperture_length_scaled_rest: f64,
}

/// An edge and its strain, with where it sits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EdgeSite {
    pub edge: usize,
    /// (l - l0)/l0.
    pub strain: f64,
    pub kind: EdgeKind,
    /// Rest midpoint within [`POLE_CAP_DEG`] of a pole.
    pub near_pole: bool,
    /// Angle of the rest midpoint from the nearer pole, degrees.
    pub pole_angle_deg: f64,
}

/// Per-edge relative extension (l - l0)/l0, edge order of [`Topology::edges`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Strain {
    pub values: Vec<f64>,
    pub min: EdgeSite,
    pub max: EdgeSite,
    /// Root mean square over all edges.
    pub rms: f64,
    /// Extremes over aperture edges (None if there are none).
    pub aperture_min: Option<f64>,
    pub aperture_max: Option<f64>,
    /// Extremes over exine edges (None if there are none).
    pub exine_min: Option<f64>,
    pub exine_max: Option<f64>,
    /// Extremes over mixed (rim) edges (None if there are none).
    pub mixed_min: Option<f64>,
    pub mixed_max: Option<f64>,
}

/// Discrete mean curvature per vertex, in units of 1/R0 (`h_r0 = H R0`; the hydrated sphere
/// gives ~1).
///
/// Method: cotangent formula for the mean-curvature normal,
/// `H_i = |sum_j (cot a_ij + cot b_ij)(x_i - x_j)| / (4 A_i)`, with `A_i` the MIXED Voronoi area
/// (Meyer, Desbrun, Schroeder & Barr 2003: Voronoi area in non-obtuse triangles, A/2 at an obtuse
/// corner, A/4 at the other corners of an obtuse triangle), signed by the dot product with the
/// area-weighted vertex normal (positive where the surface bulges outward). Degenerate faces
/// (see [`DEGENERATE_REL`]) contribute nothing; a vertex with no area left gets 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curvature {
    pub h_r0: Vec<f64>,
    pub min: f64,
    pub min_vertex: usize,
    pub max: f64,
    pub max_vertex: usize,
    /// Area-weighted mean of h_r0 (mixed areas).
    pub mean: f64,
    /// Faces skipped as degenerate.
    pub degenerate_faces: usize,
    /// Vertices given 0 because no area was left.
    pub degenerate_vertices: usize,
    /// Fraction of the interior exine area with h_r0 < [`EXINE_CONCAVE_H_R0`].
    pub exine_concave_fraction: f64,
}

/// Symmetry measures, in units of R0; 0 = perfectly symmetric.
///
/// The radial function of the shape about the vertex centroid c is sampled by ray casting on a
/// fixed grid `theta_i = (i + 1/2) pi/n_theta`, `phi_j = phi_c/2 + (j + 1/2) 2 pi/n_phi`
/// (n_phi a multiple of n, so rotations by alpha and reflections in the planes through the
/// aperture centre lines map the grid onto itself). Each ray keeps its outermost hit `r_out` and
/// its innermost hit `r_in` (folded shapes are not star-shaped: `r_in` follows the infolded
/// apertures, `r_out` the outer envelope; both are 0 for a ray that hits nothing).
///
/// `cn_outer` / `cn_inner` = RMS over the sphere of directions (weights sin theta) of
/// `r - S r`, where `S r = (1/n) sum_k r(theta, phi + k alpha)` is the C_n-symmetrised map;
/// `cn = sqrt((cn_outer^2 + cn_inner^2)/2)`. The mirror measures use `S r = (r + M_beta r)/2`
/// with `M_beta` the reflection in the vertical plane at azimuth beta, minimised over the
/// n_phi planes beta = phi_c/2 + m pi/n_phi (the planes through the aperture centre lines and
/// midway between them are among them), then refined: a parabola through the best plane and its
/// neighbours gives an off-grid angle, for which the reflected rays are cast afresh (no
/// interpolation), and the better of the two planes is kept (`mirror_angle`).
///
/// `cn_section` is an independent 2D check on the exact equatorial section: RMS
/// (length-weighted) distance from the section rotated by alpha to the section.
///
/// Noise floor (the rest sphere of a jittered, rotated icosphere, so the mesh has no symmetry):
/// `cn` = 3.1e-4 at (R0/a)^2 = 165 and 7.3e-5 at 672, i.e. ~ a^2/(8 R0) (the sagitta of the
/// faces); smooth C_n-symmetric deformations stay within 1.3x of it, a symmetric fold with
/// kinked rims reaches ~7x (see [`SYMMETRY_BREAK_FACTOR`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Symmetry {
    pub n: usize,
    pub n_theta: usize,
    pub n_phi: usize,
    pub cn: f64,
    pub cn_outer: f64,
    pub cn_inner: f64,
    pub mirror: f64,
    pub mirror_outer: f64,
    pub mirror_inner: f64,
    /// Azimuth of the best mirror plane, radians in [0, pi).
    pub mirror_angle: f64,
    pub cn_section: f64,
    /// Fraction of rays with r_out - r_in > 0.01 R0 (a measure of how far from star-shaped).
    pub multi_hit_fraction: f64,
    /// Rays that hit nothing (should be 0; the centroid is outside the shape otherwise).
    pub rays_missed: usize,
}

/// Closure of one aperture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ApertureClosure {
    pub k: usize,
    /// Rim vertices outside the polar caps, left (rest azimuth below the centre line) and right.
    pub rim_left: usize,
    pub rim_right: usize,
    /// Rim vertices of each side inside the equatorial band.
    pub band_left: usize,
    pub band_right: usize,
    /// Minimum left-right rim vertex distance in the band, in units of a (None if a side has no
    /// band vertex).
    pub min_gap_a: Option<f64>,
    /// Azimuthal opening of the band rims over a: (mean azimuth of the right-rim band vertices
    /// minus that of the left-rim ones, about the centroid axis) times their mean distance from
    /// that axis. Positive while the aperture is open, negative once the rims have passed each
    /// other (`crossed`). Unlike `min_gap_a` it falls while the rims slide past each other
    /// (the gap between them grows then, as one goes under the other), so it tells an aperture
    /// closing by overlap from one opening again. None if a side has no band vertex; absent in
    /// descriptor files from before it existed.
    #[serde(default)]
    pub opening_a: Option<f64>,
    /// The closest pair (left vertex, right vertex).
    pub closest: Option<[u32; 2]>,
    /// The rims have passed through each other in the band: the mean azimuth (about the
    /// centroid axis) of the right-rim band vertices is below that of the left-rim ones.
    pub crossed: bool,
    /// min_gap_a < [`CLOSED_GAP_A`] or crossed.
    pub closed: bool,
    /// Fraction of left-rim vertices (outside the caps) with a right-rim vertex within
    /// [`CLOSED_GAP_A`] a: how much of the colpus is zipped.
    pub zipped_fraction: f64,
}

/// Closure of all apertures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Closure {
    pub gap_threshold_a: f64,
    pub band_z_r0: f64,
    pub pole_cap_deg: f64,
    pub apertures: Vec<ApertureClosure>,
    pub n_closed: usize,
    pub all_closed: bool,
}

/// All descriptors of one shape (one per-shape JSON file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Descriptors {
    pub layout: ApertureLayout,
    /// Rest radius R0 (mean distance of the rest vertices from the origin).
    pub r0: f64,
    /// Mean rest edge length a.
    pub a: f64,
    /// Rest (polyhedral) volume V0.
    pub v0: f64,
    /// Volume of the shape.
    pub volume: f64,
    /// (V0 - V)/V0.
    pub dv_over_v0: f64,
    /// Surface area over the rest area.
    pub area_over_a0: f64,
    /// Vertex centroid of the shape (mesh units).
    pub centroid: [f64; 3],
    pub bbox: BoundingBox,
    pub band: BandSection,
    pub section: Section,
    pub strain: Strain,
    pub curvature: Curvature,
    pub symmetry: Symmetry,
    pub closure: Closure,
    /// Pairs of faces sharing no vertex that intersect (exact, [`crate::contact::self_intersections`]):
    /// 0 for a physical shape. Not used by the classifier (a shape that passed through itself
    /// is not a valid fold whatever its regime; the count says so).
    #[serde(default)]
    pub intersections: usize,
    /// Those of `intersections` whose faces are one ring apart (a vertex of one is a neighbour
    /// of a vertex of the other): crossings inside the neighbourhood the contact term excludes
    /// (`ContactOptions::exclude_rings` = 1), i.e. the surface folded over within about two
    /// triangles. `intersections - intersections_one_ring` is what the barrier prevents.
    #[serde(default)]
    pub intersections_one_ring: usize,
}

/// Folding regime of a shape (paper Fig. 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Regime {
    /// All apertures closed, symmetric or nearly so (dark grey).
    Closed,
    /// Apertures infolded symmetrically but open (light blue). The hydrated sphere is here too.
    Open,
    /// Exine deformed, only some apertures closed, or symmetry lower than C_n (red).
    Asymmetric,
}

impl Regime {
    /// `closed`, `open` or `asymmetric`.
    pub fn as_str(self) -> &'static str {
        match self {
            Regime::Closed => "closed",
            Regime::Open => "open",
            Regime::Asymmetric => "asymmetric",
        }
    }
}

impl std::fmt::Display for Regime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Resolution of the symmetry grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnalysisOptions {
    /// Polar rows of the ray-cast grid.
    pub n_theta: usize,
    /// Minimum azimuth columns (rounded up to a multiple of n).
    pub n_phi_min: usize,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        AnalysisOptions {
            n_theta: SYMMETRY_N_THETA,
            n_phi_min: SYMMETRY_N_PHI_MIN,
        }
    }
}

// ------------------------------------------------------------------------------------------
// Analyzer: everything that depends on the rest mesh only, computed once.
// ------------------------------------------------------------------------------------------

/// Rim vertices of one aperture (see [`Closure`]).
#[derive(Clone, Debug, Default)]
pub(crate) struct Rims {
    pub left: Vec<u32>,
    pub right: Vec<u32>,
    pub band_left: Vec<u32>,
    pub band_right: Vec<u32>,
}

/// Precomputed rest-state data; [`Analyzer::describe`] then costs a few milliseconds per shape.
#[derive(Clone, Debug)]
pub struct Analyzer {
    pub(crate) layout: ApertureLayout,
    pub(crate) opts: AnalysisOptions,
    pub(crate) faces: Vec<[u32; 3]>,
    pub(crate) edges: Vec<[u32; 2]>,
    pub(crate) r0: f64,
    pub(crate) a: f64,
    pub(crate) v0: f64,
    pub(crate) area0: f64,
    pub(crate) rest_len: Vec<f64>,
    pub(crate) edge_kind: Vec<EdgeKind>,
    pub(crate) edge_pole_deg: Vec<f64>,
    pub(crate) face_region: Vec<Region>,
    pub(crate) face_aperture: Vec<Option<usize>>,
    pub(crate) vertex_region: Vec<Region>,
    pub(crate) vertex_aperture: Vec<Option<usize>>,
    /// `face_edges[f][k]` = index of the edge (v_k, v_{k+1}) of face f.
    pub(crate) face_edges: Vec<[u32; 3]>,
    pub(crate) rims: Vec<Rims>,
    pub(crate) exine_interior: Vec<bool>,
    pub(crate) aperture_length_scaled_rest: f64,
    /// Sorted neighbours of each vertex (for the ring distance of intersecting faces).
    pub(crate) neighbors: Vec<Vec<u32>>,
    /// Rest positions relative to their centroid (the frame shapes are turned into).
    pub(crate) rest_centered: Vec<[f64; 3]>,
}

impl Analyzer {
    /// Prepare the analysis of shapes of `rest` (positions = rest positions, labels) with
    /// topology `topo` and aperture layout `layout`, at the default symmetry resolution.
    pub fn new(rest: &Mesh, topo: &Topology, layout: ApertureLayout) -> Result<Analyzer> {
        Analyzer::with_options(rest, topo, layout, AnalysisOptions::default())
    }

    /// As [`Analyzer::new`] with a chosen symmetry grid.
    pub fn with_options(
        rest: &Mesh,
        topo: &Topology,
        layout: ApertureLayout,
        opts: AnalysisOptions,
    ) -> Result<Analyzer> {
        layout.validate()?;
        rest.check_labels()?;
        rest.check_finite()?;
        if opts.n_theta < 2 || opts.n_phi_min < 4 {
            return Err(Error::param(
                "symmetry grid",
                format!("{}x{}", opts.n_theta, opts.n_phi_min),
                "need n_theta >= 2 and n_phi >= 4",
            ));
        }
        let nv = rest.positions.len();
        let nf = rest.faces.len();
        if topo.offsets.len() != nv + 1 || topo.edges.len() != topo.hinges.len() {
            return Err(Error::Mismatch(format!(
                "topology has {} vertices and {} edges / {} hinges; mesh has {nv} vertices",
                topo.offsets.len().saturating_sub(1),
                topo.edges.len(),
                topo.hinges.len()
            )));
        }
        if 2 * topo.edges.len() != 3 * nf {
            return Err(Error::Mismatch(format!(
                "{} edges for {nf} faces: a closed triangle mesh has 3F/2",
                topo.edges.len()
            )));
        }
        let bad_edge = topo
            .edges
            .iter()
            .any(|e| e.iter().any(|&v| v as usize >= nv));
        let bad_face = topo
            .hinges
            .iter()
            .any(|h| h.faces.iter().any(|&f| f as usize >= nf));
        if bad_edge || bad_face {
            return Err(Error::Mismatch(
                "topology refers to vertices or faces the mesh does not have".into(),
            ));
        }
        let x = &rest.positions;
        let r0 = rest.mean_radius();
        let rest_len: Vec<f64> = topo
            .edges
            .iter()
            .map(|e| mesh::dist(x[e[0] as usize], x[e[1] as usize]))
            .collect();
        let a = rest_len.iter().sum::<f64>() / rest_len.len() as f64;
        let v0 = rest.volume();
        let area0 = rest.area();
        if !(r0 > 0.0 && a > 0.0 && v0 > 0.0 && area0 > 0.0) {
            return Err(Error::Mesh(format!(
                "rest mesh has R0 = {r0}, a = {a}, V0 = {v0}, A0 = {area0}: all must be positive"
            )));
        }
        if let Some(e) = rest_len.iter().position(|&l| l <= 0.0) {
            return Err(Error::Mesh(format!("rest edge {e} has zero length")));
        }

        // Edge lookup for the section chaining.
        let mut index: HashMap<(u32, u32), u32> = HashMap::with_capacity(topo.edges.len());
        for (i, e) in topo.edges.iter().enumerate() {
            index.insert((e[0].min(e[1]), e[0].max(e[1])), i as u32);
        }
        let mut face_edges = Vec::with_capacity(nf);
        for (fi, f) in rest.faces.iter().enumerate() {
            let mut fe = [0u32; 3];
            for k in 0..3 {
                let (p, q) = (f[k], f[(k + 1) % 3]);
                fe[k] = *index.get(&(p.min(q), p.max(q))).ok_or_else(|| {
                    Error::Mismatch(format!("edge {p}-{q} of face {fi} is not in the topology"))
                })?;
            }
            face_edges.push(fe);
        }

        // Region labels (see the module doc for the fallbacks).
        let (face_region, vertex_region) = labels(rest);
        let face_aperture: Vec<Option<usize>> = (0..nf)
            .map(|f| {
                (face_region[f] == Region::Aperture).then(|| layout.sector(rest.face_centroid(f)))
            })
            .collect();
        let vertex_aperture: Vec<Option<usize>> = (0..nv)
            .map(|v| (vertex_region[v] == Region::Aperture).then(|| layout.sector(x[v])))
            .collect();

        let cap = POLE_CAP_DEG.to_radians();
        let mut edge_kind = Vec::with_capacity(topo.edges.len());
        let mut edge_pole_deg = Vec::with_capacity(topo.edges.len());
        for (e, h) in topo.edges.iter().zip(&topo.hinges) {
            let ra = face_region[h.faces[0] as usize];
            let rb = face_region[h.faces[1] as usize];
            edge_kind.push(match (ra, rb) {
                (Region::Exine, Region::Exine) => EdgeKind::Exine,
                (Region::Aperture, Region::Aperture) => EdgeKind::Aperture,
                _ => EdgeKind::Mixed,
            });
            let mid = mesh::scale(mesh::add(x[e[0] as usize], x[e[1] as usize]), 0.5);
            let th = polar(mid);
            edge_pole_deg.push(th.min(PI - th).to_degrees());
        }

        let rims = closure::rims(rest, topo, &layout, &face_region, &face_aperture, r0);

        // Interior exine: graph distance >= EXINE_INTERIOR_RINGS from any aperture vertex,
        // outside the polar caps.
        let mut depth = vec![u32::MAX; nv];
        let mut queue = std::collections::VecDeque::new();
        for v in 0..nv {
            if vertex_region[v] == Region::Aperture {
                depth[v] = 0;
                queue.push_back(v);
            }
        }
        while let Some(v) = queue.pop_front() {
            let d = depth[v];
            if d >= EXINE_INTERIOR_RINGS {
                continue;
            }
            for &w in topo.neighbors_of(v) {
                let w = w as usize;
                if depth[w] == u32::MAX {
                    depth[w] = d + 1;
                    queue.push_back(w);
                }
            }
        }
        let exine_interior: Vec<bool> = (0..nv)
            .map(|v| {
                let th = polar(x[v]);
                depth[v] >= EXINE_INTERIOR_RINGS && th > cap && th < PI - cap
            })
            .collect();

        let mut an = Analyzer {
            layout,
            opts,
            faces: rest.faces.clone(),
            edges: topo.edges.clone(),
            r0,
            a,
            v0,
            area0,
            rest_len,
            edge_kind,
            edge_pole_deg,
            face_region,
            face_aperture,
            vertex_region,
            vertex_aperture,
            face_edges,
            rims,
            exine_interior,
            aperture_length_scaled_rest: 0.0,
            neighbors: (0..nv)
                .map(|v| {
                    let mut n = topo.neighbors_of(v).to_vec();
                    n.sort_unstable();
                    n
                })
                .collect(),
            rest_centered: {
                let c = centroid(x);
                x.iter().map(|&p| mesh::sub(p, c)).collect()
            },
        };
        let c = centroid(x);
        let rest_section = section::plane_section(&an, x, c);
        an.aperture_length_scaled_rest = rest_section.aperture_length_scaled;
        Ok(an)
    }

    /// Rest radius R0.
    pub fn r0(&self) -> f64 {
        self.r0
    }

    /// Mean rest edge length a.
    pub fn a(&self) -> f64 {
        self.a
    }

    /// The aperture layout.
    pub fn layout(&self) -> ApertureLayout {
        self.layout
    }

    /// Number of azimuth columns of the symmetry grid: the smallest multiple of n that is at
    /// least `n_phi_min`.
    pub fn n_phi(&self) -> usize {
        let n = self.layout.n;
        self.opts.n_phi_min.div_ceil(n) * n
    }

    /// `x` turned about its vertex centroid by the rotation that best fits it to the rest mesh
    /// (the proper rotation R minimising sum_i |R (x_i - c) - (X_i - C)|^2 over corresponding
    /// vertices, from the SVD of their 3 x 3 covariance; Kabsch's method), centroid kept.
    /// The energy and the volume do not see a rigid rotation, so the solver may leave one in a
    /// shape (at 592.4 an n = 1 answer sat 3.7 degrees off the rest frame, a jittered answer of
    /// the same point 6.9 degrees, equal to it to 3.5e-9 R0 RMS otherwise); every
    /// frame-dependent descriptor (bounding box, sections, symmetry about the z axis) is
    /// measured in this fixed frame instead. The identity when the fit is degenerate.
    pub fn to_rest_frame(&self, x: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let c = centroid(x);
        let mut h = nalgebra::Matrix3::<f64>::zeros();
        for (p, q) in x.iter().zip(&self.rest_centered) {
            let d = mesh::sub(*p, c);
            for i in 0..3 {
                for j in 0..3 {
                    h[(i, j)] += d[i] * q[j];
                }
            }
        }
        let rotation = best_rotation(h).unwrap_or_else(nalgebra::Matrix3::identity);
        x.iter()
            .map(|&p| {
                let d = nalgebra::Vector3::from(mesh::sub(p, c));
                let r = rotation * d;
                mesh::add(c, [r[0], r[1], r[2]])
            })
            .collect()
    }

    /// All descriptors of the shape with vertex positions `x` (same vertex order as the rest
    /// mesh), measured in the rest frame ([`Analyzer::to_rest_frame`]). Errors on a length
    /// mismatch or a non-finite coordinate; any other input (collapsed or inverted triangles,
    /// self-intersections) gives finite numbers.
    pub fn describe(&self, x: &[[f64; 3]]) -> Result<Descriptors> {
        let nv = self.vertex_region.len();
        if x.len() != nv {
            return Err(Error::Mismatch(format!(
                "shape has {} vertices, rest mesh has {nv}",
                x.len()
            )));
        }
        if let Some(i) = x.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(Error::Numerical(format!(
                "vertex {i} of the shape has a non-finite coordinate {:?}",
                x[i]
            )));
        }
        let turned = self.to_rest_frame(x);
        let x = &turned[..];
        let c = centroid(x);
        let bbox = bounding_box(x, self.r0);
        let volume: f64 = self
            .faces
            .iter()
            .map(|f| {
                let [p, q, r] = f.map(|i| x[i as usize]);
                mesh::triple(p, q, r) / 6.0
            })
            .sum();
        let area: f64 = self
            .faces
            .iter()
            .map(|f| {
                let [p, q, r] = f.map(|i| x[i as usize]);
                0.5 * mesh::norm(mesh::cross(mesh::sub(q, p), mesh::sub(r, p)))
            })
            .sum();
        let band = section::band(self, x, c);
        let section = section::plane_section(self, x, c);
        let strain = strain::strain(self, x);
        let curvature = curvature::curvature(self, x);
        let symmetry = symmetry::symmetry(self, x, c, &section);
        let closure = closure::closure(self, x, c);
        let hits = crate::contact::self_intersections(&self.faces, x.as_flattened());
        let one_ring = hits
            .iter()
            .filter(|&&(f, g)| {
                let (f, g) = (self.faces[f as usize], self.faces[g as usize]);
                f.iter().any(|&u| {
                    g.iter()
                        .any(|w| self.neighbors[u as usize].binary_search(w).is_ok())
                })
            })
            .count();
        Ok(Descriptors {
            layout: self.layout,
            r0: self.r0,
            a: self.a,
            v0: self.v0,
            volume,
            dv_over_v0: (self.v0 - volume) / self.v0,
            area_over_a0: area / self.area0,
            centroid: c,
            bbox,
            band,
            section,
            strain,
            curvature,
            symmetry,
            closure,
            intersections: hits.len(),
            intersections_one_ring: one_ring,
        })
    }
}

/// Descriptors of one shape without keeping the [`Analyzer`] (which costs a rest-mesh pass:
/// keep one for a pathway).
pub fn describe(
    rest: &Mesh,
    topo: &Topology,
    layout: ApertureLayout,
    x: &[[f64; 3]],
) -> Result<Descriptors> {
    Analyzer::new(rest, topo, layout)?.describe(x)
}

/// Face and vertex labels with the fallbacks of the module doc.
fn labels(rest: &Mesh) -> (Vec<Region>, Vec<Region>) {
    let nv = rest.positions.len();
    let nf = rest.faces.len();
    let has_v = rest.vertex_region.len() == nv;
    let has_f = rest.face_region.len() == nf;
    let face_region: Vec<Region> = if has_f {
        rest.face_region.clone()
    } else if has_v {
        rest.faces
            .iter()
            .map(|f| {
                let n_ap = f
                    .iter()
                    .filter(|&&v| rest.vertex_region[v as usize] == Region::Aperture)
                    .count();
                if n_ap >= 2 {
                    Region::Aperture
                } else {
                    Region::Exine
                }
            })
            .collect()
    } else {
        vec![Region::Exine; nf]
    };
    let vertex_region: Vec<Region> = if has_v {
        rest.vertex_region.clone()
    } else {
        let mut count = vec![(0u32, 0u32); nv];
        for (f, face) in rest.faces.iter().enumerate() {
            for &v in face {
                let c = &mut count[v as usize];
                c.0 += 1;
                if face_region[f] == Region::Aperture {
                    c.1 += 1;
                }
            }
        }
        count
            .iter()
            .map(|&(all, ap)| {
                if ap > 0 && 2 * ap >= all {
                    Region::Aperture
                } else {
                    Region::Exine
                }
            })
            .collect()
    };
    (face_region, vertex_region)
}

/// The proper rotation R with R d_i closest to q_i in least squares (it maximises tr(R h)),
/// for the covariance `h = sum_i d_i q_i^T`: R = V diag(1, 1, s) U^T from h = U S V^T, with
/// s = sign det(V U^T) so that R is no reflection. None if the SVD fails or `h` is not finite.
fn best_rotation(h: nalgebra::Matrix3<f64>) -> Option<nalgebra::Matrix3<f64>> {
    if !h.iter().all(|v| v.is_finite()) || h.norm() == 0.0 {
        return None;
    }
    let svd = h.try_svd(true, true, f64::EPSILON, 0)?;
    let (u, v_t) = (svd.u?, svd.v_t?);
    let v = v_t.transpose();
    let s = (v * u.transpose()).determinant().signum();
    let d = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, s));
    Some(v * d * u.transpose())
}

/// Mean of the positions.
pub(crate) fn centroid(x: &[[f64; 3]]) -> [f64; 3] {
    let mut c = [0.0; 3];
    for p in x {
        c = mesh::add(c, *p);
    }
    mesh::scale(c, 1.0 / x.len().max(1) as f64)
}

/// Axis-aligned bounding box, with sizes scaled by `r0`.
pub fn bounding_box(x: &[[f64; 3]], r0: f64) -> BoundingBox {
    let mut min = [f64::INFINITY; 3];
    let mut max = [f64::NEG_INFINITY; 3];
    for p in x {
        for k in 0..3 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
    }
    if x.is_empty() {
        min = [0.0; 3];
        max = [0.0; 3];
    }
    let (u_x, u_y, u_z) = (max[0] - min[0], max[1] - min[1], max[2] - min[2]);
    let r0 = if r0 > 0.0 { r0 } else { 1.0 };
    BoundingBox {
        min,
        max,
        u_x,
        u_y,
        u_z,
        eq_size: (u_x + u_y) / (4.0 * r0),
        z_size: u_z / (2.0 * r0),
        elongation: if u_x + u_y > 0.0 {
            2.0 * u_z / (u_x + u_y)
        } else {
            0.0
        },
    }
}

impl Descriptors {
    /// Empty the per-element vectors (`strain.values`, `curvature.h_r0`, the band points and the
    /// section loops), keeping every scalar: for per-shape JSON files that need no per-edge or
    /// per-vertex data (at 10^4 vertices they are ~1 MB of the file).
    pub fn drop_per_element_data(&mut self) {
        self.strain.values = Vec::new();
        self.curvature.h_r0 = Vec::new();
        self.band.points = Vec::new();
        for l in &mut self.section.loops {
            l.points = Vec::new();
            l.region = Vec::new();
            l.aperture = Vec::new();
        }
    }
}

// ------------------------------------------------------------------------------------------
// Flat (CSV) form
// ------------------------------------------------------------------------------------------

/// Numbers in full round-trip precision (Rust's shortest representation that parses back).
fn num(x: f64) -> String {
    format!("{x}")
}

fn opt(x: Option<f64>) -> String {
    x.map(num).unwrap_or_default()
}

impl Descriptors {
    /// The scalar descriptors as (column, value) pairs, for one CSV row per shape. Numbers are
    /// written in round-trip precision, flags as `true`/`false`, edge kinds as words, missing
    /// values as empty strings. Per-aperture columns are `ap{k}_...` for k in 0..n.
    pub fn flat(&self) -> Vec<(String, String)> {
        let mut v: Vec<(String, String)> = Vec::with_capacity(64);
        let mut put = |k: &str, s: String| v.push((k.to_string(), s));
        put("n", self.layout.n.to_string());
        put("phi_c", num(self.layout.phi_c));
        put("r0", num(self.r0));
        put("a", num(self.a));
        put("volume", num(self.volume));
        put("dv_over_v0", num(self.dv_over_v0));
        put("area_over_a0", num(self.area_over_a0));
        put("centroid_x", num(self.centroid[0]));
        put("centroid_y", num(self.centroid[1]));
        put("centroid_z", num(self.centroid[2]));
        put("u_x", num(self.bbox.u_x));
        put("u_y", num(self.bbox.u_y));
        put("u_z", num(self.bbox.u_z));
        put("eq_size", num(self.bbox.eq_size));
        put("z_size", num(self.bbox.z_size));
        put("elongation", num(self.bbox.elongation));
        put("band_points", self.band.points.len().to_string());
        put("band_aperture_points", self.band.n_aperture.to_string());
        put("section_loops", self.section.loops.len().to_string());
        put("section_length_scaled", num(self.section.length_scaled));
        put(
            "aperture_length_scaled",
            num(self.section.aperture_length_scaled),
        );
        put(
            "aperture_length_scaled_rest",
            num(self.section.aperture_length_scaled_rest),
        );
        for (k, l) in self.section.aperture_lengths_scaled.iter().enumerate() {
            put(&format!("ap{k}_length_scaled"), num(*l));
        }
        let s = &self.strain;
        put("strain_min", num(s.min.strain));
        put("strain_min_edge", s.min.edge.to_string());
        put("strain_min_kind", s.min.kind.as_str().to_string());
        put("strain_min_near_pole", s.min.near_pole.to_string());
        put("strain_max", num(s.max.strain));
        put("strain_max_edge", s.max.edge.to_string());
        put("strain_max_kind", s.max.kind.as_str().to_string());
        put("strain_max_near_pole", s.max.near_pole.to_string());
        put("strain_rms", num(s.rms));
        put("strain_aperture_min", opt(s.aperture_min));
        put("strain_aperture_max", opt(s.aperture_max));
        put("strain_exine_min", opt(s.exine_min));
        put("strain_exine_max", opt(s.exine_max));
        put("strain_mixed_min", opt(s.mixed_min));
        put("strain_mixed_max", opt(s.mixed_max));
        let h = &self.curvature;
        put("h_r0_min", num(h.min));
        put("h_r0_max", num(h.max));
        put("h_r0_mean", num(h.mean));
        put("degenerate_faces", h.degenerate_faces.to_string());
        put("degenerate_vertices", h.degenerate_vertices.to_string());
        put("exine_concave_fraction", num(h.exine_concave_fraction));
        let y = &self.symmetry;
        put("cn", num(y.cn));
        put("cn_outer", num(y.cn_outer));
        put("cn_inner", num(y.cn_inner));
        put("cn_section", num(y.cn_section));
        put("mirror", num(y.mirror));
        put("mirror_angle", num(y.mirror_angle));
        put("multi_hit_fraction", num(y.multi_hit_fraction));
        put("rays_missed", y.rays_missed.to_string());
        put("intersections", self.intersections.to_string());
        put(
            "intersections_one_ring",
            self.intersections_one_ring.to_string(),
        );
        put("n_closed", self.closure.n_closed.to_string());
        put("all_closed", self.closure.all_closed.to_string());
        for ap in &self.closure.apertures {
            let k = ap.k;
            put(&format!("ap{k}_gap_a"), opt(ap.min_gap_a));
            put(&format!("ap{k}_closed"), ap.closed.to_string());
            put(&format!("ap{k}_crossed"), ap.crossed.to_string());
            put(&format!("ap{k}_zipped_fraction"), num(ap.zipped_fraction));
        }
        v
    }

    /// Column names of [`Descriptors::flat`] (depend on n only).
    pub fn csv_header(&self) -> Vec<String> {
        self.flat().into_iter().map(|(k, _)| k).collect()
    }

    /// Values of [`Descriptors::flat`], in the order of [`Descriptors::csv_header`].
    pub fn csv_record(&self) -> Vec<String> {
        self.flat().into_iter().map(|(_, v)| v).collect()
    }
}

// ------------------------------------------------------------------------------------------
// Classification
// ------------------------------------------------------------------------------------------

/// The symmetry tolerance used by [`classify`]: `max(CN_NEARLY_SYMMETRIC,
/// SYMMETRY_BREAK_FACTOR * max(floor, MIN_NOISE_FLOOR))` (R0 units).
pub fn symmetry_tolerance(floor: f64) -> f64 {
    CN_NEARLY_SYMMETRIC.max(SYMMETRY_BREAK_FACTOR * clean_floor(floor))
}

fn clean_floor(floor: f64) -> f64 {
    if floor.is_finite() {
        floor.max(MIN_NOISE_FLOOR)
    } else {
        MIN_NOISE_FLOOR
    }
}

/// The regime with the criteria that decided it (see [`classify`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Classification {
    pub regime: Regime,
    /// cn and mirror both at most `tolerance`.
    pub symmetric: bool,
    /// exine_concave_fraction > [`EXINE_CONCAVE_MAX_FRACTION`].
    pub exine_deformed: bool,
    pub n_closed: usize,
    pub n: usize,
    /// The symmetry tolerance used, R0 units.
    pub tolerance: f64,
}

/// Folding regime of a shape.
///
/// `floor` is the noise floor of the symmetry measures at this mesh resolution (R0 units, e.g.
/// `cn` of shapes known to be symmetric; pass 0 to use only the absolute tolerance). With
/// `symmetric` = both `cn` and `mirror` at most [`symmetry_tolerance`]`(floor)`, and
/// `exine_deformed` = `exine_concave_fraction > EXINE_CONCAVE_MAX_FRACTION`:
/// - [`Regime::Asymmetric`] if not symmetric, or the exine is deformed, or some but not all
///   apertures are closed;
/// - [`Regime::Closed`] if all apertures are closed;
/// - [`Regime::Open`] otherwise (symmetric, exine intact, no aperture closed).
///
/// For n = 1 the C_n measure is 0 by construction and the mirror measure carries the symmetry.
pub fn classify(d: &Descriptors, floor: f64) -> Regime {
    classify_explained(d, floor).regime
}

/// [`classify`] with the criteria behind the decision.
pub fn classify_explained(d: &Descriptors, floor: f64) -> Classification {
    let tolerance = symmetry_tolerance(floor);
    let symmetric = d.symmetry.cn <= tolerance && d.symmetry.mirror <= tolerance;
    let exine_deformed = d.curvature.exine_concave_fraction > EXINE_CONCAVE_MAX_FRACTION;
    let n = d.closure.apertures.len();
    let n_closed = d.closure.n_closed;
    let regime = if !symmetric || exine_deformed || (n_closed > 0 && n_closed < n) {
        Regime::Asymmetric
    } else if n > 0 && n_closed == n {
        Regime::Closed
    } else {
        Regime::Open
    };
    Classification {
        regime,
        symmetric,
        exine_deformed,
        n_closed,
        n,
        tolerance,
    }
}

/// First Delta V/V0 along a pathway where the C_n measure leaves its noise floor:
/// where `cn` first exceeds `SYMMETRY_BREAK_FACTOR * max(floor, MIN_NOISE_FLOOR)`, linearly
/// interpolated between that point and the previous one (the first point itself if it already
/// exceeds). Points are taken in the given (pathway) order; pairs with a non-finite value are
/// skipped; extra entries of the longer slice are ignored. None if the threshold is never
/// exceeded.
///
/// `floor` should be the level of shapes known to be C_n symmetric at this resolution (the rest
/// shape's `cn` is the lowest possible; a symmetric folded shape of an irregular mesh sits
/// somewhat higher, so the `cn` of the symmetric branch, or the largest `cn` over the early
/// part of the pathway, is the safer choice).
pub fn symmetry_breaking(dv: &[f64], cn: &[f64], floor: f64) -> Option<f64> {
    let thr = SYMMETRY_BREAK_FACTOR * clean_floor(floor);
    let mut prev: Option<(f64, f64)> = None;
    for (&v, &c) in dv.iter().zip(cn) {
        if !(v.is_finite() && c.is_finite()) {
            continue;
        }
        if c > thr {
            return Some(match prev {
                None => v,
                Some((pv, pc)) => pv + (thr - pc) / (c - pc) * (v - pv),
            });
        }
        prev = Some((v, c));
    }
    None
}
