//! Triangulated closed surfaces: storage, topology (edges and hinges), validation and quality
//! statistics. The sphere generator lives in [`sphere`], file input/output in [`ply`].
//!
//! Conventions: faces are counter-clockwise seen from outside, so `(b - a) x (c - a)` points
//! outward; the rest sphere is centred at the origin with its poles on the z axis.

pub mod ply;
pub mod sphere;
pub mod symmetry;

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Region label of a vertex or a face: exine (the stiff wall) or aperture (the soft region).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[repr(u8)]
pub enum Region {
    #[default]
    Exine = 0,
    Aperture = 1,
}

impl Region {
    /// The label stored in PLY files: 0 exine, anything else aperture.
    pub fn from_code(code: i64) -> Region {
        if code == 0 {
            Region::Exine
        } else {
            Region::Aperture
        }
    }
}

/// A triangle mesh with optional region labels.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Vertex positions in mesh units.
    pub positions: Vec<[f64; 3]>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub faces: Vec<[u32; 3]>,
    /// Per-vertex region labels (empty if unlabelled).
    pub vertex_region: Vec<Region>,
    /// Per-face region labels (empty if unlabelled).
    pub face_region: Vec<Region>,
}

/// An interior edge with its two adjacent faces: the element of the bending energy.
///
/// `edge = [i, j]` is the shared edge, oriented as it appears in face `faces[0]` (i -> j);
/// `opposite = [k, l]`: `k` is the third vertex of `faces[0]`, `l` that of `faces[1]`.
/// So face A = (i, j, k) and face B = (j, i, l) are both counter-clockwise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hinge {
    pub edge: [u32; 2],
    pub opposite: [u32; 2],
    pub faces: [u32; 2],
}

/// Edge and hinge lists of a closed manifold mesh. Edge `e` and hinge `e` are the same edge.
#[derive(Clone, Debug)]
pub struct Topology {
    /// Unique undirected edges, `[i, j]` with the orientation of the hinge's face A.
    pub edges: Vec<[u32; 2]>,
    /// One hinge per edge, in the same order as `edges`.
    pub hinges: Vec<Hinge>,
    /// Vertex-to-vertex adjacency in CSR form: neighbours of v are
    /// `neighbors[offsets[v]..offsets[v + 1]]`.
    pub offsets: Vec<u32>,
    pub neighbors: Vec<u32>,
}

impl Topology {
    /// Build the edge and hinge lists, checking that the mesh is closed, manifold and
    /// consistently oriented (every directed edge appears once, its reverse once).
    pub fn new(mesh: &Mesh) -> Result<Topology> {
        let nv = mesh.positions.len();
        if mesh.faces.is_empty() {
            return Err(Error::Mesh("no faces".into()));
        }
        let mut directed: HashMap<(u32, u32), u32> = HashMap::with_capacity(mesh.faces.len() * 3);
        for (fi, f) in mesh.faces.iter().enumerate() {
            for &v in f {
                if v as usize >= nv {
                    return Err(Error::Mesh(format!(
                        "face {fi} refers to vertex {v}, but there are only {nv} vertices"
                    )));
                }
            }
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                return Err(Error::Mesh(format!("face {fi} is degenerate: {f:?}")));
            }
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                if directed.insert((a, b), fi as u32).is_some() {
                    return Err(Error::Mesh(format!(
                        "directed edge {a}->{b} appears in two faces: the mesh is non-manifold or \
                         inconsistently oriented (face {fi})"
                    )));
                }
            }
        }
        let mut edges = Vec::with_capacity(directed.len() / 2);
        let mut hinges = Vec::with_capacity(directed.len() / 2);
        for (fi, f) in mesh.faces.iter().enumerate() {
            for k in 0..3 {
                let (a, b, c) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
                let Some(&fb) = directed.get(&(b, a)) else {
                    return Err(Error::Mesh(format!(
                        "edge {a}-{b} of face {fi} has no opposite face: the mesh is not closed \
                         or not consistently oriented"
                    )));
                };
                if a < b {
                    let g = mesh.faces[fb as usize];
                    let l = g
                        .iter()
                        .copied()
                        .find(|&v| v != a && v != b)
                        .expect("face has a third vertex");
                    edges.push([a, b]);
                    hinges.push(Hinge {
                        edge: [a, b],
                        opposite: [c, l],
                        faces: [fi as u32, fb],
                    });
                }
            }
        }
        let mut degree = vec![0u32; nv];
        for e in &edges {
            degree[e[0] as usize] += 1;
            degree[e[1] as usize] += 1;
        }
        if let Some(v) = degree.iter().position(|&d| d == 0) {
            return Err(Error::Mesh(format!("vertex {v} belongs to no face")));
        }
        let mut offsets = vec![0u32; nv + 1];
        for v in 0..nv {
            offsets[v + 1] = offsets[v] + degree[v];
        }
        let mut fill = offsets.clone();
        let mut neighbors = vec![0u32; offsets[nv] as usize];
        for e in &edges {
            for (a, b) in [(e[0], e[1]), (e[1], e[0])] {
                neighbors[fill[a as usize] as usize] = b;
                fill[a as usize] += 1;
            }
        }
        for v in 0..nv {
            neighbors[offsets[v] as usize..offsets[v + 1] as usize].sort_unstable();
        }
        let topo = Topology {
            edges,
            hinges,
            offsets,
            neighbors,
        };
        let euler = nv as i64 - topo.edges.len() as i64 + mesh.faces.len() as i64;
        if euler != 2 {
            return Err(Error::Mesh(format!(
                "Euler characteristic V - E + F = {euler}, not 2: the surface is not a sphere"
            )));
        }
        Ok(topo)
    }

    /// Neighbours of vertex `v`, sorted.
    pub fn neighbors_of(&self, v: usize) -> &[u32] {
        &self.neighbors[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }

    /// Number of edges at vertex `v` (its coordination number).
    pub fn degree(&self, v: usize) -> usize {
        (self.offsets[v + 1] - self.offsets[v]) as usize
    }
}

/// Quality statistics of a mesh, as printed by `pollen mesh`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MeshStats {
    pub vertices: usize,
    pub edges: usize,
    pub faces: usize,
    /// V - E + F.
    pub euler: i64,
    /// Coordination histogram: `coordination[k]` = number of vertices with k neighbours,
    /// as a map from k (string key in JSON) to count.
    pub coordination: std::collections::BTreeMap<usize, usize>,
    /// Shortest edge over the mean edge length a.
    pub edge_min: f64,
    /// Longest edge over the mean edge length a.
    pub edge_max: f64,
    /// Mean edge length a.
    pub edge_mean: f64,
    /// Radius: mean distance of the vertices from the origin.
    pub r0: f64,
    /// R0 / a.
    pub r0_over_a: f64,
    /// (R0 / a)^2.
    pub r2: f64,
}

impl Mesh {
    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Positions as one flat slice `[x0, y0, z0, x1, ...]`.
    pub fn flat(&self) -> &[f64] {
        self.positions.as_flattened()
    }

    /// Replace the positions from a flat slice (length 3 V).
    pub fn set_flat(&mut self, x: &[f64]) {
        assert_eq!(x.len(), 3 * self.positions.len());
        self.positions.as_flattened_mut().copy_from_slice(x);
    }

    /// Mean distance of the vertices from the origin.
    pub fn mean_radius(&self) -> f64 {
        self.positions
            .iter()
            .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
            .sum::<f64>()
            / self.positions.len() as f64
    }

    /// Quality statistics (needs the topology).
    pub fn stats(&self, topo: &Topology) -> MeshStats {
        let lengths: Vec<f64> = topo
            .edges
            .iter()
            .map(|e| dist(self.positions[e[0] as usize], self.positions[e[1] as usize]))
            .collect();
        let mean = lengths.iter().sum::<f64>() / lengths.len() as f64;
        let min = lengths.iter().cloned().fold(f64::INFINITY, f64::min);
        let max = lengths.iter().cloned().fold(0.0, f64::max);
        let mut coordination = std::collections::BTreeMap::new();
        for v in 0..self.n_vertices() {
            *coordination.entry(topo.degree(v)).or_insert(0) += 1;
        }
        let r0 = self.mean_radius();
        MeshStats {
            vertices: self.n_vertices(),
            edges: topo.edges.len(),
            faces: self.faces.len(),
            euler: self.n_vertices() as i64 - topo.edges.len() as i64 + self.faces.len() as i64,
            coordination,
            edge_min: min / mean,
            edge_max: max / mean,
            edge_mean: mean,
            r0,
            r0_over_a: r0 / mean,
            r2: (r0 / mean).powi(2),
        }
    }

    /// Enclosed volume (divergence theorem; positive for outward orientation).
    pub fn volume(&self) -> f64 {
        self.faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| self.positions[i as usize]);
                triple(a, b, c) / 6.0
            })
            .sum()
    }

    /// Surface area.
    pub fn area(&self) -> f64 {
        (0..self.faces.len()).map(|f| self.face_area(f)).sum()
    }

    /// Area of face `f`.
    pub fn face_area(&self, f: usize) -> f64 {
        let [a, b, c] = self.faces[f].map(|i| self.positions[i as usize]);
        let n = cross(sub(b, a), sub(c, a));
        0.5 * norm(n)
    }

    /// Centroid of face `f`.
    pub fn face_centroid(&self, f: usize) -> [f64; 3] {
        let [a, b, c] = self.faces[f].map(|i| self.positions[i as usize]);
        [
            (a[0] + b[0] + c[0]) / 3.0,
            (a[1] + b[1] + c[1]) / 3.0,
            (a[2] + b[2] + c[2]) / 3.0,
        ]
    }

    /// Check that region labels, if present, have one entry per vertex and per face.
    pub fn check_labels(&self) -> Result<()> {
        if !self.vertex_region.is_empty() && self.vertex_region.len() != self.positions.len() {
            return Err(Error::Mesh(format!(
                "{} vertex labels for {} vertices",
                self.vertex_region.len(),
                self.positions.len()
            )));
        }
        if !self.face_region.is_empty() && self.face_region.len() != self.faces.len() {
            return Err(Error::Mesh(format!(
                "{} face labels for {} faces",
                self.face_region.len(),
                self.faces.len()
            )));
        }
        Ok(())
    }

    /// Check that every coordinate is finite.
    pub fn check_finite(&self) -> Result<()> {
        if let Some(i) = self
            .positions
            .iter()
            .position(|p| !p.iter().all(|c| c.is_finite()))
        {
            return Err(Error::Mesh(format!(
                "vertex {i} has a non-finite coordinate"
            )));
        }
        Ok(())
    }
}

/// Small fixed-size vector helpers on `[f64; 3]` (kept here so hot loops avoid conversions).
#[inline]
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
pub fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm(sub(a, b))
}
/// a . (b x c)
#[inline]
pub fn triple(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    dot(a, cross(b, c))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A regular octahedron, outward oriented.
    pub(crate) fn octahedron() -> Mesh {
        sphere::octasphere(0)
    }

    #[test]
    fn octahedron_topology_and_volume() {
        let m = octahedron();
        let t = Topology::new(&m).unwrap();
        assert_eq!(t.edges.len(), 12);
        assert_eq!(t.hinges.len(), 12);
        assert!((m.volume() - 4.0 / 3.0).abs() < 1e-14);
        for h in &t.hinges {
            let fa = m.faces[h.faces[0] as usize];
            let fb = m.faces[h.faces[1] as usize];
            assert!(fa.contains(&h.opposite[0]) && fb.contains(&h.opposite[1]));
        }
        assert!(t.neighbors_of(0).len() == 4);
    }

    #[test]
    fn flipped_face_and_open_mesh_are_rejected() {
        let mut m = octahedron();
        m.faces[0] = [0, 4, 2];
        let err = Topology::new(&m).unwrap_err().to_string();
        assert!(
            err.contains("inconsistently oriented") || err.contains("not closed"),
            "{err}"
        );
        let mut m = octahedron();
        m.faces.pop();
        let err = Topology::new(&m).unwrap_err().to_string();
        assert!(err.contains("not closed"), "{err}");
        let mut m = octahedron();
        m.faces[0] = [0, 2, 9];
        assert!(Topology::new(&m)
            .unwrap_err()
            .to_string()
            .contains("vertex 9"));
    }
}
