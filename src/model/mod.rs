//! The discrete elastic shell: rest state, per-edge constants from the region labels, and the
//! energy of Eq. 1 of the paper with its exact derivatives.
//!
//! E = sum_edges eps_i/2 (l_i - l0_i)^2 + sum_hinges rho_IJ [1 - cos(theta_IJ - theta0_IJ)].
//!
//! Units: lengths in mesh units, rho_ex = 1, eps_ex = gamma / R0^2, so every energy is
//! E / rho_ex. Aperture constants are f times the exine ones; an edge whose endpoints (stretching)
//! or whose two faces (bending) lie in different regions takes the average (SI, "Details of the
//! discrete elastic model").
//!
//! theta is the *signed* dihedral angle between the outward normals of the two faces of a hinge,
//! positive on the convex hinges of the sphere (MODEL-NOTES 1). It is never formed explicitly:
//! cos(theta - theta0) and sin(theta - theta0) are computed from cos/sin of theta (dot and triple
//! products of the face normals) and of theta0, so the energy is smooth and periodic through
//! theta - theta0 = +-pi and needs no atan2 in the hot loop.

pub mod barrier;
mod energy;
mod hessian;
mod volume;

pub use energy::{EnergyParts, Workspace, GRADIENT_CHUNKS};
pub use hessian::{HessianKind, SparseSym};

use crate::error::{Error, Result};
use crate::mesh::symmetry::Rotation;
use crate::mesh::{self, Mesh, Region, Topology};
use serde::{Deserialize, Serialize};

/// Elastic parameters of the shell.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// FvK number gamma = eps_ex R0^2 / rho_ex (dimensionless, > 0).
    pub gamma: f64,
    /// Aperture softness f = eps_ap/eps_ex = rho_ap/rho_ex, in (0, 1].
    pub f: f64,
}

impl Material {
    /// Check the ranges: gamma > 0 and finite, 0 < f <= 1.
    pub fn validate(&self) -> Result<()> {
        if !(self.gamma.is_finite() && self.gamma > 0.0) {
            return Err(Error::param(
                "gamma",
                self.gamma,
                "the FvK number must be finite and > 0",
            ));
        }
        if !(self.f.is_finite() && self.f > 0.0 && self.f <= 1.0) {
            return Err(Error::param(
                "f",
                self.f,
                "the aperture softness must lie in (0, 1]",
            ));
        }
        Ok(())
    }
}

/// The shell model: topology, rest lengths and angles, and per-element constants.
#[derive(Clone, Debug)]
pub struct Model {
    /// Number of vertices (the unknowns are 3 n_vertices coordinates).
    pub n_vertices: usize,
    /// Rest radius R0 (mean distance of the rest vertices from the origin).
    pub r0: f64,
    /// Rest volume V0 (polyhedral volume of the rest mesh).
    pub v0: f64,
    /// Mean rest edge length a.
    pub a: f64,
    /// Exine stretching constant eps_ex = gamma / R0^2 (rho_ex = 1).
    pub eps_ex: f64,
    /// The material this model was built with.
    pub material: Material,
    /// Faces (for the volume), CCW from outside.
    pub faces: Vec<[u32; 3]>,
    /// Edges `[i, j]`.
    pub edges: Vec<[u32; 2]>,
    /// Rest edge lengths l0.
    pub l0: Vec<f64>,
    /// Per-edge stretching constants eps_i.
    pub eps: Vec<f64>,
    /// Hinges `[i, j, k, l]`: shared edge i->j, k opposite in face A = (i, j, k),
    /// l opposite in face B = (j, i, l).
    pub hinges: Vec<[u32; 4]>,
    /// Rest dihedral angles theta0 (rad, signed, positive convex).
    pub theta0: Vec<f64>,
    /// cos(theta0) and sin(theta0), cached for the energy kernel.
    pub cos0: Vec<f64>,
    pub sin0: Vec<f64>,
    /// Per-hinge bending constants rho_IJ.
    pub rho: Vec<f64>,
    /// Rest area A0 of every face (same order as `faces`).
    pub area0: Vec<f64>,
    /// Area-barrier constant kappa_f of every face (rho_ex units, [`barrier`] module docs).
    pub kappa_face: Vec<f64>,
    /// Threshold s_hat of the area barrier ([`barrier`]); None switches the term off (the
    /// paper's bare Eq. 1). [`Model::new`] sets [`barrier::DEFAULT_AREA_BARRIER`].
    pub area_barrier: Option<f64>,
    /// Rest positions, flat (x, y, z per vertex): the reference the contact term's edge length
    /// a and its rest-clearance check are taken from ([`crate::contact::Contact::from_model`]).
    pub x_rest: Vec<f64>,
    /// The k-fold rotation about z every Newton solve is restricted to ([`Model::with_symmetry`]);
    /// None (the default): shapes are free.
    pub symmetry: Option<Rotation>,
}

impl Model {
    /// Build the model from a labelled rest mesh. Unlabelled meshes are treated as all exine
    /// (a homogeneous shell).
    pub fn new(rest: &Mesh, topo: &Topology, material: Material) -> Result<Model> {
        material.validate()?;
        rest.check_labels()?;
        rest.check_finite()?;
        let x = rest.flat();
        let n_vertices = rest.n_vertices();
        let r0 = rest.mean_radius();
        let eps_ex = material.gamma / (r0 * r0);
        let vreg = |v: u32| {
            rest.vertex_region
                .get(v as usize)
                .copied()
                .unwrap_or_default()
        };
        let freg = |f: u32| {
            rest.face_region
                .get(f as usize)
                .copied()
                .unwrap_or_default()
        };
        let soft = |r: Region| {
            if r == Region::Aperture {
                material.f
            } else {
                1.0
            }
        };

        let edges = topo.edges.clone();
        let mut l0 = Vec::with_capacity(edges.len());
        let mut eps = Vec::with_capacity(edges.len());
        for (ei, e) in edges.iter().enumerate() {
            let l = mesh::dist(rest.positions[e[0] as usize], rest.positions[e[1] as usize]);
            if !(l > 0.0) {
                return Err(Error::Mesh(format!(
                    "edge {ei} ({}-{}) has zero rest length",
                    e[0], e[1]
                )));
            }
            l0.push(l);
            eps.push(eps_ex * 0.5 * (soft(vreg(e[0])) + soft(vreg(e[1]))));
        }
        let mut hinges = Vec::with_capacity(topo.hinges.len());
        let mut theta0 = Vec::with_capacity(topo.hinges.len());
        let mut rho = Vec::with_capacity(topo.hinges.len());
        for (hi, h) in topo.hinges.iter().enumerate() {
            let q = [h.edge[0], h.edge[1], h.opposite[0], h.opposite[1]];
            let (c, s) = energy::hinge_cos_sin(x, q);
            if !(c.is_finite() && s.is_finite()) {
                return Err(Error::Mesh(format!(
                    "hinge {hi} has a degenerate rest face"
                )));
            }
            hinges.push(q);
            theta0.push(s.atan2(c));
            rho.push(0.5 * (soft(freg(h.faces[0])) + soft(freg(h.faces[1]))));
        }
        let cos0 = theta0.iter().map(|t| t.cos()).collect();
        let sin0 = theta0.iter().map(|t| t.sin()).collect();
        let a = l0.iter().sum::<f64>() / l0.len() as f64;
        let mut area0 = Vec::with_capacity(rest.faces.len());
        let mut kappa_face = Vec::with_capacity(rest.faces.len());
        for (fi, fc) in rest.faces.iter().enumerate() {
            let p = fc.map(|v| rest.positions[v as usize]);
            let a0 = 0.5 * mesh::norm(mesh::cross(mesh::sub(p[1], p[0]), mesh::sub(p[2], p[0])));
            if !(a0 > 0.0) {
                return Err(Error::Mesh(format!("face {fi} has zero rest area")));
            }
            area0.push(a0);
            kappa_face.push(soft(freg(fi as u32)) * (eps_ex * a0 + 1.0));
        }
        let mut model = Model {
            n_vertices,
            r0,
            v0: 0.0,
            a,
            eps_ex,
            material,
            faces: rest.faces.clone(),
            edges,
            l0,
            eps,
            hinges,
            theta0,
            cos0,
            sin0,
            rho,
            area0,
            kappa_face,
            area_barrier: Some(barrier::DEFAULT_AREA_BARRIER),
            x_rest: x.to_vec(),
            symmetry: None,
        };
        model.v0 = model.volume(x);
        if !(model.v0 > 0.0) {
            return Err(Error::Mesh(format!(
                "rest volume {} is not positive: faces must be counter-clockwise seen from outside",
                model.v0
            )));
        }
        Ok(model)
    }

    /// Set the area barrier's threshold s_hat (None: off, the paper's bare Eq. 1).
    pub fn with_area_barrier(mut self, s_hat: Option<f64>) -> Result<Model> {
        if let Some(t) = s_hat {
            if !(t.is_finite() && t > 0.0 && t < 1.0) {
                return Err(Error::param(
                    "area_barrier",
                    t,
                    "the area-barrier threshold is a fraction of the rest area in (0, 1)",
                ));
            }
        }
        self.area_barrier = s_hat;
        Ok(self)
    }

    /// Restrict the Newton solver to shapes with the rotational symmetry `sym` (found on the
    /// labelled rest mesh by [`Rotation::detect`]): every search direction and iterate is
    /// projected onto the symmetric shapes ([`crate::mesh::symmetry`]), so a solve follows the
    /// symmetric branch even where it is unstable to asymmetric perturbations. Its answer is a
    /// stationary point of the full energy (the gradient of a symmetric energy at a symmetric
    /// shape is symmetric), but past a symmetry-breaking bifurcation a saddle, not a minimum.
    /// None: free shapes.
    ///
    /// Errors: [`Error::Mismatch`] if the map is for another vertex count, or the rest shape
    /// is not symmetric under it.
    pub fn with_symmetry(mut self, sym: Option<Rotation>) -> Result<Model> {
        if let Some(r) = &sym {
            if r.n_vertices() != self.n_vertices {
                return Err(Error::Mismatch(format!(
                    "the symmetry map has {} vertices, the model {}",
                    r.n_vertices(),
                    self.n_vertices
                )));
            }
            let off = r.asymmetry(&self.x_rest);
            if off > 1e-9 * self.r0 {
                return Err(Error::Mismatch(format!(
                    "the rest shape is not {}-fold symmetric (off by {off:.2e} R0)",
                    r.order()
                )));
            }
        }
        self.symmetry = sym;
        Ok(self)
    }

    /// Smallest face area over its rest area at `x` (1 at rest; the area barrier acts below its
    /// threshold), with the face index.
    pub fn min_area_ratio(&self, x: &[f64]) -> (f64, usize) {
        self.faces
            .iter()
            .zip(&self.area0)
            .enumerate()
            .map(|(i, (fc, &a0))| (barrier::area_ratio(fc.map(|v| energy::load(x, v)), a0), i))
            .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a })
    }

    /// Number of faces inside the area barrier's range at `x` (0 when the barrier is off).
    pub fn barrier_active_faces(&self, x: &[f64]) -> usize {
        let Some(sh) = self.area_barrier else {
            return 0;
        };
        self.faces
            .iter()
            .zip(&self.area0)
            .filter(|(fc, &a0)| barrier::area_ratio(fc.map(|v| energy::load(x, v)), a0) < sh)
            .count()
    }

    /// Number of unknowns, 3 n_vertices.
    pub fn dim(&self) -> usize {
        3 * self.n_vertices
    }

    /// sqrt(sum_i (eps_i l0_i)^2): the gradient norm of a uniform unit strain, the natural
    /// force scale of the shell.
    pub fn force_scale(&self) -> f64 {
        self.eps
            .iter()
            .zip(&self.l0)
            .map(|(e, l)| (e * l) * (e * l))
            .sum::<f64>()
            .sqrt()
    }

    /// Volume stiffness of the rest shell under uniform scaling, eps l0^2 / (9 V0^2) summed over
    /// edges: E ~ sigma/2 (dV)^2. A natural scale for volume penalties.
    pub fn volume_stiffness(&self) -> f64 {
        self.eps
            .iter()
            .zip(&self.l0)
            .map(|(e, l)| e * l * l)
            .sum::<f64>()
            / (9.0 * self.v0 * self.v0)
    }

    /// Check that a flat coordinate vector fits this model.
    pub fn check_shape(&self, x: &[f64]) -> Result<()> {
        if x.len() != self.dim() {
            return Err(Error::Mismatch(format!(
                "shape has {} vertices, the rest mesh {}",
                x.len() / 3,
                self.n_vertices
            )));
        }
        if let Some(i) = x.iter().position(|c| !c.is_finite()) {
            return Err(Error::Mismatch(format!(
                "shape vertex {} has a non-finite coordinate",
                i / 3
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod testutil {
    //! Small meshes for the model's tests: a subdivided octahedron on the unit sphere, labelled
    //! by a simple lune rule so that aperture, exine and mixed elements all occur.
    use crate::mesh::{Mesh, Region, Topology};

    pub fn sphere(levels: usize) -> Mesh {
        let mut m = crate::mesh::sphere::octasphere(levels as u32);
        let lune = |p: [f64; 3]| {
            let phi = p[1].atan2(p[0]).rem_euclid(2.0 * std::f64::consts::PI);
            if phi < 1.2 {
                Region::Aperture
            } else {
                Region::Exine
            }
        };
        m.vertex_region = m.positions.iter().map(|&p| lune(p)).collect();
        m.face_region = (0..m.faces.len())
            .map(|f| lune(m.face_centroid(f)))
            .collect();
        m
    }

    pub fn sphere_with_topology(levels: usize) -> (Mesh, Topology) {
        let m = sphere(levels);
        let t = Topology::new(&m).expect("test sphere is a closed manifold");
        (m, t)
    }

    /// Deterministic pseudo-random perturbation of amplitude `amp` of every coordinate.
    pub fn perturbed(x: &[f64], amp: f64, seed: u64) -> Vec<f64> {
        let mut rng = crate::rng::Rng::new(seed);
        x.iter().map(|&c| c + amp * rng.range(-1.0, 1.0)).collect()
    }
}
