//! Rotational symmetry of a mesh about the z axis, and the projection of shapes and
//! displacements onto the symmetric ones.
//!
//! A mesh is C_k symmetric when turning it by 2 pi / k about z maps every vertex onto a vertex
//! (the map sigma), every face onto a face with its orientation, and every region label onto the
//! same label. A shape x (or a displacement field u) is then symmetric when
//! u_sigma(v) = R u_v for every vertex, R the rotation by 2 pi / k. The projection
//! (P u)_v = 1/k sum_j R^-j u_sigma^j(v) is the orthogonal projector onto those fields (sigma is
//! a permutation and R orthogonal). A symmetric energy has a symmetric gradient at a symmetric
//! shape, and its Hessian there commutes with P, so a Newton step computed in the range of P
//! stays in it: this is what restricts a solve to the C_k-symmetric shapes
//! ([`crate::model::Model::with_symmetry`]), the way the SI follows its symmetric branch past
//! the transition.

use super::Mesh;
use crate::error::{Error, Result};
use std::f64::consts::PI;

/// Relative distance (units of the mesh's mean radius) within which a turned vertex must land
/// on another vertex.
const MATCH_TOL: f64 = 1e-9;

/// The vertex map of a k-fold rotation about z that leaves a mesh invariant.
#[derive(Clone, Debug, PartialEq)]
pub struct Rotation {
    k: usize,
    /// `image[v]`: the vertex at R p_v.
    image: Vec<u32>,
    /// One vertex of every orbit (the smallest index), so that a projection visits each once.
    starts: Vec<u32>,
    /// cos and sin of j 2 pi / k, j = 0..k.
    turns: Vec<(f64, f64)>,
}

impl Rotation {
    /// Find the k-fold rotation of `mesh` about z, and check it maps faces (with orientation)
    /// and region labels onto themselves.
    ///
    /// Errors: [`Error::Parameter`] for k = 0; [`Error::Mesh`] naming the first vertex without
    /// an image within 1e-9 of the mean radius, two vertices with the same image, a face whose
    /// image is not a face, or a vertex whose image has another region label.
    pub fn detect(mesh: &Mesh, k: usize) -> Result<Rotation> {
        if k == 0 {
            return Err(Error::param(
                "symmetry",
                0.0,
                "the rotational symmetry order must be at least 1",
            ));
        }
        let n = mesh.positions.len();
        let turns = turns(k);
        let tol = MATCH_TOL * mesh.mean_radius().max(f64::MIN_POSITIVE);
        let cs = turns.get(1).copied().unwrap_or((1.0, 0.0));
        // Vertices sorted by z: an image has the same z, so only a short run is searched.
        let mut by_z: Vec<u32> = (0..n as u32).collect();
        by_z.sort_by(|&a, &b| {
            mesh.positions[a as usize][2].total_cmp(&mesh.positions[b as usize][2])
        });
        let mut image = vec![u32::MAX; n];
        let mut taken = vec![false; n];
        for (v, slot) in image.iter_mut().enumerate() {
            let q = turn(mesh.positions[v], cs);
            let lo = by_z.partition_point(|&w| mesh.positions[w as usize][2] < q[2] - tol);
            let hit = by_z[lo..]
                .iter()
                .take_while(|&&w| mesh.positions[w as usize][2] <= q[2] + tol)
                .copied()
                .find(|&w| {
                    let p = mesh.positions[w as usize];
                    (p[0] - q[0]).hypot(p[1] - q[1]).hypot(p[2] - q[2]) <= tol
                });
            let Some(w) = hit else {
                return Err(Error::Mesh(format!(
                    "not {k}-fold symmetric about z: vertex {v} turned by 360/{k} degrees lands on \
                     no vertex (build the sphere k-fold symmetric: scene key `mesh_symmetry`, `--mesh-symmetry`)"
                )));
            };
            if std::mem::replace(&mut taken[w as usize], true) {
                return Err(Error::Mesh(format!(
                    "not {k}-fold symmetric about z: vertex {w} is the image of two vertices"
                )));
            }
            *slot = w;
        }
        let canon = |f: [u32; 3]| {
            let m = (0..3).min_by_key(|&i| f[i]).unwrap_or(0);
            [f[m], f[(m + 1) % 3], f[(m + 2) % 3]]
        };
        let mut faces: Vec<[u32; 3]> = mesh.faces.iter().map(|&f| canon(f)).collect();
        faces.sort_unstable();
        for (i, f) in mesh.faces.iter().enumerate() {
            if faces
                .binary_search(&canon(f.map(|v| image[v as usize])))
                .is_err()
            {
                return Err(Error::Mesh(format!(
                    "not {k}-fold symmetric about z: face {i} {f:?} turned is not a face"
                )));
            }
        }
        if let Some(v) = (0..n).find(|&v| {
            !mesh.vertex_region.is_empty()
                && mesh.vertex_region[v] != mesh.vertex_region[image[v] as usize]
        }) {
            return Err(Error::Mesh(format!(
                "not {k}-fold symmetric about z: vertex {v} and its image {} have different \
                 region labels (the apertures must repeat every 360/{k} degrees)",
                image[v]
            )));
        }
        let mut seen = vec![false; n];
        let mut starts = Vec::new();
        for v in 0..n {
            if !seen[v] {
                starts.push(v as u32);
                let mut w = v;
                while !seen[w] {
                    seen[w] = true;
                    w = image[w] as usize;
                }
            }
        }
        Ok(Rotation {
            k,
            image,
            starts,
            turns,
        })
    }

    /// Order k of the rotation.
    pub fn order(&self) -> usize {
        self.k
    }

    /// Number of vertices the map is for.
    pub fn n_vertices(&self) -> usize {
        self.image.len()
    }

    /// Replace the field `u` (3 components per vertex, positions or displacements) by its
    /// orthogonal projection onto the symmetric fields (module docs). Vertices on the axis
    /// (orbits shorter than k) keep only their z component.
    pub fn project(&self, u: &mut [f64]) {
        let get = |u: &[f64], v: usize| [u[3 * v], u[3 * v + 1], u[3 * v + 2]];
        for &s in &self.starts {
            let mut a = [0.0; 3];
            let mut v = s as usize;
            for &(c, sn) in &self.turns {
                let t = turn(get(u, v), (c, -sn));
                for d in 0..3 {
                    a[d] += t[d] / self.k as f64;
                }
                v = self.image[v] as usize;
            }
            let mut v = s as usize;
            for &cs in &self.turns {
                u[3 * v..3 * v + 3].copy_from_slice(&turn(a, cs));
                v = self.image[v] as usize;
            }
        }
    }

    /// Largest |u_sigma(v) - R u_v| over the vertices: 0 for a symmetric field.
    pub fn asymmetry(&self, u: &[f64]) -> f64 {
        let cs = self.turns.get(1).copied().unwrap_or((1.0, 0.0));
        (0..self.image.len())
            .map(|v| {
                let w = self.image[v] as usize;
                let r = turn([u[3 * v], u[3 * v + 1], u[3 * v + 2]], cs);
                (u[3 * w] - r[0])
                    .hypot(u[3 * w + 1] - r[1])
                    .hypot(u[3 * w + 2] - r[2])
            })
            .fold(0.0, f64::max)
    }
}

/// cos and sin of j 2 pi / k for j = 0..k (exactly 1 and 0 for j = 0).
pub(crate) fn turns(k: usize) -> Vec<(f64, f64)> {
    (0..k)
        .map(|j| {
            if j == 0 {
                (1.0, 0.0)
            } else {
                let t = 2.0 * PI * j as f64 / k as f64;
                (t.cos(), t.sin())
            }
        })
        .collect()
}

/// Rotate `p` about z by the angle whose (cos, sin) is `cs`.
pub(crate) fn turn(p: [f64; 3], (c, s): (f64, f64)) -> [f64; 3] {
    [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aperture::{label, ApertureSpec, Psi};
    use crate::mesh::sphere;

    fn tricolpate(mesh: &mut Mesh) {
        let spec = ApertureSpec::Colpi {
            n: 3,
            area: 1.0 / 3.0,
            psi: Psi(f64::INFINITY),
        };
        label(mesh, spec.build().unwrap().as_ref());
    }

    #[test]
    fn a_symmetric_sphere_has_its_rotation_and_a_plain_one_does_not() {
        let mut m = sphere::build_symmetric(40.0, 1.0, 1, 3).unwrap();
        tricolpate(&mut m);
        let r = Rotation::detect(&m, 3).unwrap();
        assert_eq!(r.n_vertices(), m.positions.len());
        assert_eq!(r.order(), 3);
        // Three-vertex orbits only: nothing sits on the axis.
        assert_eq!(r.starts.len() * 3, m.positions.len());
        assert!(r.asymmetry(m.flat()) < 1e-12);
        let err = Rotation::detect(&m, 2).unwrap_err().to_string();
        assert!(err.contains("not 2-fold symmetric"), "{err}");
        let plain = sphere::build(40.0, 1.0, 1).unwrap();
        let err = Rotation::detect(&plain, 3).unwrap_err().to_string();
        assert!(err.contains("lands on no vertex"), "{err}");
    }

    #[test]
    fn labels_that_do_not_repeat_are_rejected() {
        let mut m = sphere::build_symmetric(40.0, 1.0, 1, 3).unwrap();
        // Two colpi are 180 degrees apart: not a 3-fold pattern.
        let spec = ApertureSpec::Colpi {
            n: 2,
            area: 1.0 / 3.0,
            psi: Psi(f64::INFINITY),
        };
        label(&mut m, spec.build().unwrap().as_ref());
        let err = Rotation::detect(&m, 3).unwrap_err().to_string();
        assert!(err.contains("different region labels"), "{err}");
    }

    #[test]
    fn the_projection_is_an_orthogonal_projector_onto_symmetric_fields() {
        let m = sphere::build_symmetric(30.0, 1.0, 2, 3).unwrap();
        let r = Rotation::detect(&m, 3).unwrap();
        let n = 3 * m.positions.len();
        let mut rng = crate::rng::Rng::new(7);
        let u: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
        let w: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
        let mut pu = u.clone();
        r.project(&mut pu);
        assert!(r.asymmetry(&u) > 0.1);
        assert!(r.asymmetry(&pu) < 1e-12);
        // Idempotent.
        let mut ppu = pu.clone();
        r.project(&mut ppu);
        let diff = ppu
            .iter()
            .zip(&pu)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-14, "{diff}");
        // Self-adjoint: <P u, w> = <u, P w>.
        let mut pw = w.clone();
        r.project(&mut pw);
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        assert!((dot(&pu, &w) - dot(&u, &pw)).abs() < 1e-10);
        // A symmetric field is left alone (the positions themselves).
        let mut x = m.flat().to_vec();
        r.project(&mut x);
        let diff = x
            .iter()
            .zip(m.flat())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-12, "{diff}");
    }
}
