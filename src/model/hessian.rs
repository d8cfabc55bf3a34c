//! The sparse Hessian of the elastic energy (exact, or a positive semidefinite Gauss-Newton
//! approximation used as a preconditioner), stored on a fixed vertex-block pattern.
//!
//! Pattern: vertex u couples to v if they share an edge or are the two opposite vertices of a
//! hinge; every coupling is a 3x3 block, stored in full (both triangles) in compressed-column
//! form, so the matrix can be multiplied directly and handed to a sparse Cholesky (which reads
//! one triangle).
//!
//! The exact hinge Hessian (12x12) is computed by forward-mode second-order dual numbers
//! (`num-dual`) on the same cos/sin formulation as the energy kernel: exact to rounding and
//! checked against finite differences of the analytic gradient. The stretching block is analytic:
//! eps [ e e^T + (1 - l0/l)(I - e e^T) ] with e the unit edge vector.

use super::energy::load;
use super::{barrier, Model};
use crate::mesh::{cross, dot, sub};
use num_dual::{hessian, Dual2SVec64, DualNum};
use rayon::prelude::*;

/// Which Hessian to assemble.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HessianKind {
    /// The exact second derivatives.
    Exact,
    /// Positive semidefinite approximation: stretching with the compressive geometric term
    /// dropped (1 - l0/l clamped at 0), bending as rho max(cos(theta - theta0), 0) grad theta
    /// grad theta^T (Gauss-Newton). Used to build preconditioners.
    Psd,
    /// Exact stretching (including the compressive geometric term, which carries the buckling
    /// softening) with Gauss-Newton bending: cheap (no 12x12 second derivatives), close to the
    /// exact Hessian, not always positive definite (callers shift it).
    Preconditioner,
}

/// A symmetric sparse matrix on the vertex-block pattern of a model (full storage, CSC).
#[derive(Clone, Debug)]
pub struct SparseSym {
    /// Dimension (3 V).
    pub n: usize,
    /// Column pointers (length n + 1).
    pub col_ptr: Vec<u32>,
    /// Row indices, sorted within each column.
    pub row_idx: Vec<u32>,
    /// Values.
    pub values: Vec<f64>,
    /// Vertex-level pattern: neighbours (including self) of vertex v are
    /// `vnbr[vptr[v]..vptr[v + 1]]`, sorted.
    vptr: Vec<u32>,
    vnbr: Vec<u32>,
}

impl SparseSym {
    /// Build an all-zero matrix on the pattern given by vertex couplings.
    fn from_couplings(nv: usize, pairs: impl Iterator<Item = (u32, u32)>) -> SparseSym {
        let mut adj: Vec<Vec<u32>> = (0..nv as u32).map(|v| vec![v]).collect();
        for (a, b) in pairs {
            adj[a as usize].push(b);
            adj[b as usize].push(a);
        }
        let mut vptr = vec![0u32; nv + 1];
        let mut vnbr = Vec::new();
        for (v, list) in adj.iter_mut().enumerate() {
            list.sort_unstable();
            list.dedup();
            vnbr.extend_from_slice(list);
            vptr[v + 1] = vnbr.len() as u32;
        }
        let n = 3 * nv;
        let mut col_ptr = vec![0u32; n + 1];
        let mut row_idx = Vec::with_capacity(9 * vnbr.len());
        for v in 0..nv {
            let nb = &vnbr[vptr[v] as usize..vptr[v + 1] as usize];
            for a in 0..3 {
                for &u in nb {
                    for b in 0..3 {
                        row_idx.push(3 * u + b);
                    }
                }
                col_ptr[3 * v + a + 1] = row_idx.len() as u32;
            }
        }
        let nnz = row_idx.len();
        SparseSym {
            n,
            col_ptr,
            row_idx,
            values: vec![0.0; nnz],
            vptr,
            vnbr,
        }
    }

    /// The vertex graph of the pattern: the vertices coupled to v (v itself included) are
    /// `nbr[ptr[v]..ptr[v + 1]]`, sorted. Returns `(ptr, nbr)`.
    pub fn vertex_graph(&self) -> (&[u32], &[u32]) {
        (&self.vptr, &self.vnbr)
    }

    /// Set every value to zero, keeping the pattern.
    pub fn clear(&mut self) {
        self.values.fill(0.0);
    }

    /// Index of the first value of block (row vertex u, column vertex v), column 3v.
    #[inline]
    fn block_start(&self, u: u32, v: u32) -> (usize, usize) {
        let nb = &self.vnbr[self.vptr[v as usize] as usize..self.vptr[v as usize + 1] as usize];
        let p = nb
            .binary_search(&u)
            .expect("block outside the Hessian pattern");
        let len = 3 * nb.len();
        (self.col_ptr[3 * v as usize] as usize + 3 * p, len)
    }

    /// Add the 3x3 block `m` at (row vertex u, column vertex v) and its transpose at (v, u).
    /// For u == v the block is added once (it must be symmetric).
    pub fn add_block(&mut self, u: u32, v: u32, m: [[f64; 3]; 3]) {
        let (s, len) = self.block_start(u, v);
        for (a, col) in (0..3).map(|a| (a, s + a * len)) {
            for (b, row) in m.iter().enumerate() {
                self.values[col + b] += row[a];
            }
        }
        if u != v {
            let (s, len) = self.block_start(v, u);
            for (row, col) in m.iter().zip((0..3).map(|a| s + a * len)) {
                for (b, v) in row.iter().enumerate() {
                    self.values[col + b] += v;
                }
            }
        }
    }

    /// Add `s` to every diagonal entry.
    pub fn add_diagonal(&mut self, s: f64) {
        for c in 0..self.n {
            let (lo, hi) = (self.col_ptr[c] as usize, self.col_ptr[c + 1] as usize);
            let k = lo
                + self.row_idx[lo..hi]
                    .binary_search(&(c as u32))
                    .expect("diagonal present");
            self.values[k] += s;
        }
    }

    /// y = A x.
    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        // Symmetric: y_c = sum over column c of A_rc x_r (row form of the same matrix).
        y.par_iter_mut().enumerate().for_each(|(c, yc)| {
            let (lo, hi) = (self.col_ptr[c] as usize, self.col_ptr[c + 1] as usize);
            *yc = self.row_idx[lo..hi]
                .iter()
                .zip(&self.values[lo..hi])
                .map(|(&r, &a)| a * x[r as usize])
                .sum();
        });
    }

    /// Dense row-major copy (tests only; n^2 memory).
    pub fn to_dense(&self) -> Vec<f64> {
        let mut d = vec![0.0; self.n * self.n];
        for c in 0..self.n {
            for k in self.col_ptr[c] as usize..self.col_ptr[c + 1] as usize {
                d[self.row_idx[k] as usize * self.n + c] += self.values[k];
            }
        }
        d
    }

    /// Largest absolute diagonal entry.
    pub fn max_diagonal(&self) -> f64 {
        (0..self.n)
            .map(|c| {
                let (lo, hi) = (self.col_ptr[c] as usize, self.col_ptr[c + 1] as usize);
                let k = lo + self.row_idx[lo..hi].binary_search(&(c as u32)).unwrap_or(0);
                self.values[k].abs()
            })
            .fold(0.0, f64::max)
    }
}

/// Bending energy of one hinge, generic over the scalar (for automatic differentiation).
fn hinge_energy_generic<D: DualNum<Primitive = f64>>(
    x: &[D; 12],
    cos0: f64,
    sin0: f64,
    rho: f64,
) -> D {
    let p = |k: usize| [x[3 * k].clone(), x[3 * k + 1].clone(), x[3 * k + 2].clone()];
    let sub3 = |a: &[D; 3], b: &[D; 3]| {
        [
            a[0].clone() - &b[0],
            a[1].clone() - &b[1],
            a[2].clone() - &b[2],
        ]
    };
    let cross3 = |a: &[D; 3], b: &[D; 3]| {
        [
            a[1].clone() * &b[2] - a[2].clone() * &b[1],
            a[2].clone() * &b[0] - a[0].clone() * &b[2],
            a[0].clone() * &b[1] - a[1].clone() * &b[0],
        ]
    };
    let dot3 =
        |a: &[D; 3], b: &[D; 3]| a[0].clone() * &b[0] + a[1].clone() * &b[1] + a[2].clone() * &b[2];
    let (xi, xj, xk, xl) = (p(0), p(1), p(2), p(3));
    let e = sub3(&xj, &xi);
    let na = cross3(&e, &sub3(&xk, &xi));
    let nb = cross3(&sub3(&xl, &xi), &e);
    let inv = (dot3(&na, &na) * dot3(&nb, &nb)).sqrt().recip();
    let c = dot3(&na, &nb) * &inv;
    let s = dot3(&cross3(&na, &nb), &e) * inv / dot3(&e, &e).sqrt();
    (-(c * cos0 + s * sin0) + 1.0) * rho
}

impl Model {
    /// An all-zero matrix on this model's Hessian pattern.
    pub fn hessian_pattern(&self) -> SparseSym {
        SparseSym::from_couplings(
            self.n_vertices,
            self.edges
                .iter()
                .map(|e| (e[0], e[1]))
                .chain(self.hinges.iter().map(|h| (h[2], h[3]))),
        )
    }

    /// Assemble the elastic Hessian at `x` into `h` (which must come from `hessian_pattern`);
    /// previous values are overwritten.
    pub fn assemble_hessian(&self, x: &[f64], kind: HessianKind, h: &mut SparseSym) {
        h.clear();
        for (e, edge) in self.edges.iter().enumerate() {
            let k = edge_block(
                load(x, edge[0]),
                load(x, edge[1]),
                self.l0[e],
                self.eps[e],
                kind,
            );
            let neg = k.map(|r| r.map(|v| -v));
            h.add_block(edge[0], edge[0], k);
            h.add_block(edge[1], edge[1], k);
            h.add_block(edge[0], edge[1], neg);
        }
        // Hinge blocks are computed in parallel (the costly part), then scattered serially.
        let blocks: Vec<[[f64; 12]; 12]> = (0..self.hinges.len())
            .into_par_iter()
            .map(|hi| self.hinge_hessian(x, hi, kind))
            .collect();
        for (q, b) in self.hinges.iter().zip(&blocks) {
            for (r, &u) in q.iter().enumerate() {
                for (c, &v) in q.iter().enumerate() {
                    if u < v || (u == v && r <= c) {
                        let m = std::array::from_fn(|a| {
                            std::array::from_fn(|bb| b[3 * r + a][3 * c + bb])
                        });
                        if u == v && r == c {
                            h.add_block(u, v, m);
                        } else if u == v {
                            // Two distinct local slots on the same vertex cannot occur in a
                            // hinge (its four vertices are distinct).
                            unreachable!("hinge with a repeated vertex");
                        } else {
                            h.add_block(u, v, m);
                        }
                    }
                }
            }
        }
        self.add_barrier_hessian(x, kind, h);
    }

    /// Add the area barrier's 9x9 face blocks (only faces inside its range contribute). Exact:
    /// forward-mode AD of [`barrier::face_energy_generic`]; Psd and Preconditioner: the
    /// Gauss-Newton part kappa b''(s) grad s grad s^T, positive semidefinite since b'' > 0 below
    /// the threshold.
    fn add_barrier_hessian(&self, x: &[f64], kind: HessianKind, h: &mut SparseSym) {
        let Some(sh) = self.area_barrier else {
            return;
        };
        for (f, fc) in self.faces.iter().enumerate() {
            let p = fc.map(|v| load(x, v));
            let a0 = self.area0[f];
            if barrier::area_ratio(p, a0) >= sh {
                continue;
            }
            let kappa = self.kappa_face[f];
            let m: [[f64; 9]; 9] = match kind {
                HessianKind::Exact => {
                    let local: [f64; 9] = std::array::from_fn(|k| p[k / 3][k % 3]);
                    let xs = nalgebra::SVector::<f64, 9>::from(local);
                    let (_, _, hm) = hessian(
                        |v: nalgebra::SVector<Dual2SVec64<9>, 9>| {
                            let arr: [Dual2SVec64<9>; 9] = std::array::from_fn(|k| v[k]);
                            barrier::face_energy_generic(&arr, a0, sh, kappa)
                        },
                        &xs,
                    );
                    std::array::from_fn(|r| std::array::from_fn(|c| hm[(r, c)]))
                }
                HessianKind::Psd | HessianKind::Preconditioner => {
                    let (s, ds) = barrier::area_ratio_grad(p, a0);
                    let (_, _, d2b) = barrier::profile(s, sh);
                    let g: [f64; 9] = std::array::from_fn(|k| ds[k / 3][k % 3]);
                    let w = kappa * d2b;
                    std::array::from_fn(|r| std::array::from_fn(|c| w * g[r] * g[c]))
                }
            };
            for (r, &u) in fc.iter().enumerate() {
                for (c, &v) in fc.iter().enumerate() {
                    if u < v || (u == v && r == c) {
                        let blk = std::array::from_fn(|a| {
                            std::array::from_fn(|b| m[3 * r + a][3 * c + b])
                        });
                        h.add_block(u, v, blk);
                    }
                }
            }
        }
    }

    /// The 12x12 Hessian of hinge `hi`'s bending energy at `x`.
    fn hinge_hessian(&self, x: &[f64], hi: usize, kind: HessianKind) -> [[f64; 12]; 12] {
        let q = self.hinges[hi];
        let mut local = [0.0; 12];
        for (k, &v) in q.iter().enumerate() {
            local[3 * k..3 * k + 3].copy_from_slice(&load(x, v));
        }
        let (cos0, sin0, rho) = (self.cos0[hi], self.sin0[hi], self.rho[hi]);
        match kind {
            HessianKind::Exact => {
                let xs = nalgebra::SVector::<f64, 12>::from(local);
                let (_, _, hm) = hessian(
                    |v: nalgebra::SVector<Dual2SVec64<12>, 12>| {
                        let arr: [Dual2SVec64<12>; 12] = std::array::from_fn(|k| v[k]);
                        hinge_energy_generic(&arr, cos0, sin0, rho)
                    },
                    &xs,
                );
                std::array::from_fn(|r| std::array::from_fn(|c| hm[(r, c)]))
            }
            HessianKind::Psd | HessianKind::Preconditioner => {
                let (c, s, g) = theta_gradient(&local);
                let w = (rho * (c * cos0 + s * sin0)).max(0.0);
                std::array::from_fn(|r| std::array::from_fn(|cc| w * g[r] * g[cc]))
            }
        }
    }
}

/// cos theta, sin theta and grad theta (12 components) of a hinge given its local coordinates.
fn theta_gradient(p: &[f64; 12]) -> (f64, f64, [f64; 12]) {
    let v = |k: usize| [p[3 * k], p[3 * k + 1], p[3 * k + 2]];
    let (xi, xj, xk, xl) = (v(0), v(1), v(2), v(3));
    let e = sub(xj, xi);
    let a = sub(xk, xi);
    let b = sub(xl, xi);
    let na = cross(e, a);
    let nb = cross(b, e);
    let (na2, nb2, e2) = (dot(na, na), dot(nb, nb), dot(e, e));
    let le = e2.sqrt();
    let inv = 1.0 / (na2 * nb2).sqrt();
    let c = dot(na, nb) * inv;
    let s = dot(cross(na, nb), e) * inv / le;
    let gk = na.map(|t| -t * le / na2);
    let gl = nb.map(|t| -t * le / nb2);
    let (ta, tb) = (dot(a, e) / e2, dot(b, e) / e2);
    let mut g = [0.0; 12];
    for d in 0..3 {
        g[d] = (ta - 1.0) * gk[d] + (tb - 1.0) * gl[d];
        g[3 + d] = -ta * gk[d] - tb * gl[d];
        g[6 + d] = gk[d];
        g[9 + d] = gl[d];
    }
    (c, s, g)
}

/// 3x3 stretching block of one edge (the (i, i) block; (i, j) is its negative).
fn edge_block(xi: [f64; 3], xj: [f64; 3], l0: f64, eps: f64, kind: HessianKind) -> [[f64; 3]; 3] {
    let d = sub(xi, xj);
    let l = dot(d, d).sqrt();
    let u = d.map(|t| t / l);
    let mut geo = 1.0 - l0 / l;
    if kind == HessianKind::Psd {
        geo = geo.max(0.0);
    }
    std::array::from_fn(|r| {
        std::array::from_fn(|c| {
            let id = if r == c { 1.0 } else { 0.0 };
            eps * (u[r] * u[c] + geo * (id - u[r] * u[c]))
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::testutil::{perturbed, sphere_with_topology};
    use crate::model::{Material, Workspace};

    /// The dense exact Hessian at `x`, the largest deviation of central differences of the
    /// analytic gradient (step `step`) from it, and its largest entry.
    fn exact_against_gradient_differences(
        model: &Model,
        x: &[f64],
        step: f64,
    ) -> (Vec<f64>, f64, f64) {
        let mut h = model.hessian_pattern();
        model.assemble_hessian(x, HessianKind::Exact, &mut h);
        let dense = h.to_dense();
        let n = x.len();
        let mut ws = Workspace::with_chunks(model, 1);
        let (mut worst, mut scale) = (0.0f64, 0.0f64);
        for c in 0..n {
            let mut xp = x.to_vec();
            let mut xm = x.to_vec();
            xp[c] += step;
            xm[c] -= step;
            let mut gp = vec![0.0; n];
            let mut gm = vec![0.0; n];
            model.energy_grad(&xp, &mut gp, &mut ws);
            model.energy_grad(&xm, &mut gm, &mut ws);
            for r in 0..n {
                let fd = (gp[r] - gm[r]) / (2.0 * step);
                worst = worst.max((fd - dense[r * n + c]).abs());
                scale = scale.max(dense[r * n + c].abs());
            }
        }
        (dense, worst, scale)
    }

    /// A sphere with one face squeezed to about 5% of its rest area: the area barrier acts,
    /// its gradient matches energy differences and its exact Hessian gradient differences, and
    /// the Psd kind stays positive semidefinite on the barrier's block.
    #[test]
    fn area_barrier_derivatives_on_a_squeezed_face() {
        let (m, t) = sphere_with_topology(1);
        let model = Model::new(
            &m,
            &t,
            Material {
                gamma: 300.0,
                f: 0.2,
            },
        )
        .unwrap();
        let mut x = perturbed(m.flat(), 0.01, 3);
        // Move the third corner of face 0 towards the midpoint of its opposite edge.
        let [i, j, k] = model.faces[0].map(|v| 3 * v as usize);
        for d in 0..3 {
            let mid = 0.5 * (x[i + d] + x[j + d]);
            x[k + d] = mid + 0.05 * (x[k + d] - mid);
        }
        let (s_min, f_min) = model.min_area_ratio(&x);
        assert_eq!(f_min, 0);
        assert!(s_min < 0.08 && s_min > 0.0, "area ratio {s_min}");
        assert_eq!(model.barrier_active_faces(&x), 1);
        let e = model.energy(&x);
        assert!(e.barrier > 0.0 && e.barrier.is_finite(), "{e:?}");
        let off = model.clone().with_area_barrier(None).unwrap();
        assert_eq!(off.energy(&x).barrier, 0.0);
        assert_eq!(off.barrier_active_faces(&x), 0);
        let n = x.len();
        let mut ws = Workspace::with_chunks(&model, 1);
        let mut g = vec![0.0; n];
        let eg = model.energy_grad(&x, &mut g, &mut ws);
        assert!((eg.total() - e.total()).abs() <= 1e-12 * e.total());
        let gnorm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        let step = 1e-7;
        for c in 0..n {
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[c] += step;
            xm[c] -= step;
            let fd = (model.energy(&xp).total() - model.energy(&xm).total()) / (2.0 * step);
            assert!(
                (fd - g[c]).abs() <= 1e-6 * gnorm,
                "coordinate {c}: {fd} vs {}",
                g[c]
            );
        }
        let (_, worst, scale) = exact_against_gradient_differences(&model, &x, 1e-6);
        assert!(
            worst / scale <= 1e-5,
            "relative Hessian error {}",
            worst / scale
        );
        // Psd kind: v^T H v >= 0 for the barrier's own directions (the rest is checked by the
        // existing Psd test); here the full matrix of a shell whose only non-smooth part is the
        // barrier must not be less positive than the barrier-free one.
        let mut hp = model.hessian_pattern();
        let mut hq = model.hessian_pattern();
        model.assemble_hessian(&x, HessianKind::Psd, &mut hp);
        off.assemble_hessian(&x, HessianKind::Psd, &mut hq);
        let v: Vec<f64> = (0..n).map(|c| ((c * 7 + 3) % 11) as f64 - 5.0).collect();
        let (mut yp, mut yq) = (vec![0.0; n], vec![0.0; n]);
        hp.mul_vec(&v, &mut yp);
        hq.mul_vec(&v, &mut yq);
        let quad = |y: &[f64]| y.iter().zip(&v).map(|(a, b)| a * b).sum::<f64>();
        assert!(quad(&yp) >= quad(&yq) - 1e-9 * quad(&yq).abs());
    }

    #[test]
    fn exact_hessian_matches_gradient_differences() {
        let (m, t) = sphere_with_topology(1);
        let model = Model::new(
            &m,
            &t,
            Material {
                gamma: 300.0,
                f: 0.2,
            },
        )
        .unwrap();
        let x = perturbed(m.flat(), 0.08, 11);
        let n = x.len();
        let (dense, worst, scale) = exact_against_gradient_differences(&model, &x, 1e-5);
        assert!(
            worst / scale <= 1e-6,
            "relative Hessian error {}",
            worst / scale
        );
        for i in 0..n {
            for j in 0..n {
                assert!((dense[i * n + j] - dense[j * n + i]).abs() <= 1e-12 * scale);
            }
        }
    }

    #[test]
    fn psd_hessian_has_no_negative_curvature() {
        let (m, t) = sphere_with_topology(1);
        let model = Model::new(
            &m,
            &t,
            Material {
                gamma: 300.0,
                f: 0.2,
            },
        )
        .unwrap();
        let x = perturbed(m.flat(), 0.15, 5);
        let mut h = model.hessian_pattern();
        model.assemble_hessian(&x, HessianKind::Psd, &mut h);
        let n = x.len();
        let dense = nalgebra::DMatrix::from_row_slice(n, n, &h.to_dense());
        let eig = dense.symmetric_eigenvalues();
        let min = eig.iter().cloned().fold(f64::INFINITY, f64::min);
        let max = eig.iter().cloned().fold(0.0, f64::max);
        assert!(min >= -1e-10 * max, "min eigenvalue {min}, max {max}");
    }

    #[test]
    fn matrix_vector_product_matches_dense() {
        let (m, t) = sphere_with_topology(1);
        let model = Model::new(
            &m,
            &t,
            Material {
                gamma: 300.0,
                f: 0.2,
            },
        )
        .unwrap();
        let x = perturbed(m.flat(), 0.05, 2);
        let mut h = model.hessian_pattern();
        model.assemble_hessian(&x, HessianKind::Exact, &mut h);
        let n = x.len();
        let v = perturbed(&vec![0.0; n], 1.0, 8);
        let mut y = vec![0.0; n];
        h.mul_vec(&v, &mut y);
        let d = h.to_dense();
        for i in 0..n {
            let yi: f64 = (0..n).map(|j| d[i * n + j] * v[j]).sum();
            assert!((yi - y[i]).abs() < 1e-10 * (1.0 + yi.abs()));
        }
    }
}
