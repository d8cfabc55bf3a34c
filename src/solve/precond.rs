//! Sparse Cholesky preconditioner: an LL^T factorization (faer, supernodal, with its own
//! fill-reducing ordering) of a positive definite matrix on the model's Hessian pattern.
//!
//! The symbolic analysis depends only on the pattern and is done once per model; each refresh
//! redoes the numeric factorization only, so solvers reuse one factorization over many
//! iterations and steps.
//!
//! The factor is kept in single precision by default ([`Precision::Single`]): it is only a
//! preconditioner, so its rounding (relative 1e-6 in the solution at the shifts used) changes CG
//! iteration counts, never the converged minimum, which the solver checks in double precision.
//! Measured at (R0/a)^2 = 592.4 on this machine with faer's sequential kernels: factorization
//! 0.22 s (f32) against 0.26-0.38 s (f64), one solve 6.2 ms against 14-18 ms. faer's rayon
//! kernels were slower than its sequential ones for this matrix (factor 0.37 s, solve 18-24 ms),
//! so the binary runs faer sequentially (`faer::set_global_parallelism(Par::Seq)` in main).
//! A single-precision factorization that fails (not numerically positive definite) is retried
//! in double precision before the caller's shift is raised.
//!
//! The ordering is the one with less fill of faer's AMD and our nested dissection of the
//! vertex graph ([`super::ordering`]), both analysed ([`Ordering::Auto`]). Measured at 592.4
//! (`pollen bench --r2 592.4`): 9.07 M factor values with nested dissection against 10.68 M
//! with AMD, factorization 105 ms against 150 ms (f32), one solve 6.1 ms against 7.4 ms; one
//! n = 1 phase point (`paper/tools/profile_point.toml`) 145 s against 175 s. Nested
//! dissection also filled less at every (R0/a)^2 from 30 to 422.3 measured; AMD fills less on
//! the 258-vertex test sphere (then it is kept).
//! The solves are memory-bound (about 12 GB/s of factor read per solve), so the fill sets
//! their cost; it is dominated by the separators, two mesh rows wide because a hinge couples
//! the tips of its two triangles.
use crate::error::{Error, Result};
use crate::model::SparseSym;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, Side};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

/// Floating-point precision of the stored factor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// f32 factor and triangular solves (half the memory traffic; the default).
    Single,
    /// f64 throughout.
    Double,
}

/// Fill-reducing ordering of the factor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ordering {
    /// faer's approximate minimum degree on the scalar pattern.
    Amd,
    /// Nested dissection of the vertex graph ([`super::ordering::nested_dissection`]), 3 x 3
    /// vertex blocks kept together.
    NestedDissection,
    /// Both analysed (each a few tens of ms at paper resolution), the one with less fill kept:
    /// nested dissection on the study's meshes, AMD on some tiny test meshes.
    Auto,
}

/// Largest piece of the vertex graph that nested dissection numbers without splitting.
const ND_LEAF: usize = 8;

/// Symbolic structure of the lower triangle of a [`SparseSym`] pattern, its analysis, and the
/// last numeric factor.
pub struct Cholesky {
    symbolic_mat: SymbolicSparseColMat<u32>,
    /// For each stored lower-triangle value, its index in `SparseSym::values`.
    lower_map: Vec<usize>,
    lower_values: Vec<f64>,
    lower_single: Vec<f32>,
    symbolic: SymbolicCholesky<u32>,
    /// The ordering analysed (never `Auto`).
    ordering: Ordering,
    factor_single: Vec<f32>,
    factor_double: Vec<f64>,
    /// Precision of the valid factor, if any.
    numeric: Option<Precision>,
    precision: Precision,
    /// Single-precision right-hand side and the solve's scratch memory (reused).
    rhs_single: RefCell<Vec<f32>>,
    scratch: RefCell<MemBuffer>,
}

impl Cholesky {
    /// Analyse the pattern of `a` (its values are not read) with [`Ordering::Auto`].
    pub fn new(a: &SparseSym, precision: Precision) -> Result<Cholesky> {
        Cholesky::with_ordering(a, precision, Ordering::Auto)
    }

    /// Analyse the pattern of `a` with the given fill-reducing ordering.
    pub fn with_ordering(
        a: &SparseSym,
        precision: Precision,
        ordering: Ordering,
    ) -> Result<Cholesky> {
        let n = a.n;
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        let mut lower_map = Vec::new();
        col_ptr.push(0u32);
        for c in 0..n {
            for k in a.col_ptr[c] as usize..a.col_ptr[c + 1] as usize {
                if a.row_idx[k] as usize >= c {
                    row_idx.push(a.row_idx[k]);
                    lower_map.push(k);
                }
            }
            col_ptr.push(row_idx.len() as u32);
        }
        let symbolic_mat = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let analyse = |ordering: Ordering| -> Result<SymbolicCholesky<u32>> {
            let order = match ordering {
                Ordering::NestedDissection => Some(vertex_block_order(a)),
                _ => None,
            };
            let symbolic_ordering = match &order {
                None => SymmetricOrdering::Amd,
                Some((fwd, inv)) => SymmetricOrdering::Custom(PermRef::new_checked(fwd, inv, n)),
            };
            factorize_symbolic_cholesky(
                symbolic_mat.as_ref(),
                Side::Lower,
                symbolic_ordering,
                Default::default(),
            )
            .map_err(|e| Error::Numerical(format!("symbolic Cholesky analysis failed: {e:?}")))
        };
        let (symbolic, ordering) = match ordering {
            Ordering::Auto => {
                let amd = analyse(Ordering::Amd)?;
                let nd = analyse(Ordering::NestedDissection)?;
                if nd.len_val() < amd.len_val() {
                    (nd, Ordering::NestedDissection)
                } else {
                    (amd, Ordering::Amd)
                }
            }
            other => (analyse(other)?, other),
        };
        let lower_values = vec![0.0; lower_map.len()];
        let lower_single = match precision {
            Precision::Single => vec![0.0; lower_map.len()],
            Precision::Double => Vec::new(),
        };
        let par = faer::get_global_parallelism();
        let scratch = MemBuffer::try_new(StackReq::or(
            symbolic.solve_in_place_scratch::<f64>(1, par),
            symbolic.solve_in_place_scratch::<f32>(1, par),
        ))
        .map_err(|_| Error::Numerical("out of memory for the Cholesky solve".into()))?;
        Ok(Cholesky {
            symbolic_mat,
            lower_map,
            lower_values,
            lower_single,
            symbolic,
            ordering,
            factor_single: Vec::new(),
            factor_double: Vec::new(),
            numeric: None,
            precision,
            rhs_single: RefCell::new(vec![0.0; n]),
            scratch: RefCell::new(scratch),
        })
    }

    /// The ordering the factor uses (`Auto` resolved).
    pub fn ordering(&self) -> Ordering {
        self.ordering
    }

    /// Number of stored values of the factor L (its fill).
    pub fn factor_len(&self) -> usize {
        self.symbolic.len_val()
    }

    /// Precision of the factor of the last successful [`Cholesky::factorize`].
    pub fn factor_precision(&self) -> Option<Precision> {
        self.numeric
    }

    /// Factorize the values of `a` (same pattern as at construction). Fails if `a` is not
    /// numerically positive definite.
    pub fn factorize(&mut self, a: &SparseSym) -> Result<()> {
        for (dst, &k) in self.lower_values.iter_mut().zip(&self.lower_map) {
            *dst = a.values[k];
        }
        self.numeric = None;
        if self.precision == Precision::Single {
            for (dst, &v) in self.lower_single.iter_mut().zip(&self.lower_values) {
                *dst = v as f32;
            }
            let mat = SparseColMatRef::new(self.symbolic_mat.as_ref(), &self.lower_single);
            if factorize_into(&self.symbolic, mat, &mut self.factor_single).is_ok() {
                self.numeric = Some(Precision::Single);
                return Ok(());
            }
        }
        let mat = SparseColMatRef::new(self.symbolic_mat.as_ref(), &self.lower_values);
        factorize_into(&self.symbolic, mat, &mut self.factor_double)?;
        self.numeric = Some(Precision::Double);
        Ok(())
    }

    /// True once a numeric factorization exists.
    pub fn is_factorized(&self) -> bool {
        self.numeric.is_some()
    }

    /// Solve A z = r in place (r is overwritten by z).
    pub fn solve_in_place(&self, r: &mut [f64]) {
        let n = r.len();
        let par = faer::get_global_parallelism();
        let mut scratch = self.scratch.borrow_mut();
        let stack = MemStack::new(&mut scratch);
        match self.numeric.expect("factorize before solving") {
            Precision::Double => {
                LltRef::new(&self.symbolic, &self.factor_double).solve_in_place_with_conj(
                    Conj::No,
                    faer::MatMut::from_column_major_slice_mut(r, n, 1),
                    par,
                    stack,
                );
            }
            Precision::Single => {
                let mut buf = self.rhs_single.borrow_mut();
                for (d, s) in buf.iter_mut().zip(r.iter()) {
                    *d = *s as f32;
                }
                LltRef::new(&self.symbolic, &self.factor_single).solve_in_place_with_conj(
                    Conj::No,
                    faer::MatMut::from_column_major_slice_mut(&mut buf, n, 1),
                    par,
                    stack,
                );
                for (d, s) in r.iter_mut().zip(buf.iter()) {
                    *d = *s as f64;
                }
            }
        }
    }
}

/// The scalar permutation (forward: new -> old, and its inverse) that numbers the vertices of
/// `a`'s vertex graph by nested dissection, each vertex's three coordinates together.
fn vertex_block_order(a: &SparseSym) -> (Vec<u32>, Vec<u32>) {
    let (ptr, nbr) = a.vertex_graph();
    let vertices = super::ordering::nested_dissection(ptr, nbr, ND_LEAF);
    let fwd: Vec<u32> = vertices
        .iter()
        .flat_map(|&v| [3 * v, 3 * v + 1, 3 * v + 2])
        .collect();
    let mut inv = vec![0u32; fwd.len()];
    for (i, &p) in fwd.iter().enumerate() {
        inv[p as usize] = i as u32;
    }
    (fwd, inv)
}

/// Numeric LL^T factorization of `mat` on `symbolic` into `values` (resized to the fill).
fn factorize_into<T: faer::traits::ComplexField>(
    symbolic: &SymbolicCholesky<u32>,
    mat: SparseColMatRef<'_, u32, T>,
    values: &mut Vec<T>,
) -> Result<()> {
    let par = faer::get_global_parallelism();
    values.resize(symbolic.len_val(), T::zero_impl());
    let mut mem =
        MemBuffer::try_new(symbolic.factorize_numeric_llt_scratch::<T>(par, Default::default()))
            .map_err(|_| Error::Numerical("out of memory for the Cholesky factorization".into()))?;
    symbolic
        .factorize_numeric_llt(
            values,
            mat,
            Side::Lower,
            Default::default(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .map_err(|e| Error::Numerical(format!("Cholesky factorization failed: {e:?}")))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::testutil::{perturbed, sphere_with_topology};
    use crate::model::{HessianKind, Material, Model};

    /// The Gauss-Newton Hessian of a test sphere (`levels`, material (gamma, f)) at a shape
    /// perturbed by 0.02 (seed `seeds.0`), shifted by `shift` times its largest diagonal entry,
    /// and a right-hand side of unit amplitude (seed `seeds.1`).
    fn shifted_psd_hessian(
        levels: usize,
        (gamma, f): (f64, f64),
        shift: f64,
        seeds: (u64, u64),
    ) -> (SparseSym, Vec<f64>) {
        let (m, t) = sphere_with_topology(levels);
        let model = Model::new(&m, &t, Material { gamma, f }).unwrap();
        let x = perturbed(m.flat(), 0.02, seeds.0);
        let mut h = model.hessian_pattern();
        model.assemble_hessian(&x, HessianKind::Psd, &mut h);
        h.add_diagonal(shift * h.max_diagonal());
        let b = perturbed(&vec![0.0; model.dim()], 1.0, seeds.1);
        (h, b)
    }

    #[test]
    fn cholesky_solves_the_shifted_psd_hessian() {
        let (h, b) = shifted_psd_hessian(2, (300.0, 0.1), 1e-3, (1, 3));
        let bmax = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // Double precision solves to rounding; single precision to its epsilon times the
        // condition number of the shifted matrix (about 1e3 here).
        for (precision, tol) in [(Precision::Double, 1e-8), (Precision::Single, 1e-3)] {
            let mut chol = Cholesky::new(&h, precision).unwrap();
            chol.factorize(&h).unwrap();
            assert_eq!(chol.factor_precision(), Some(precision));
            let mut z = b.clone();
            chol.solve_in_place(&mut z);
            let mut az = vec![0.0; z.len()];
            h.mul_vec(&z, &mut az);
            let err = az
                .iter()
                .zip(&b)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < tol * bmax, "{precision:?}: residual {err}");
        }
    }

    #[test]
    fn every_ordering_solves_alike_and_auto_keeps_the_smaller_fill() {
        let (h, b) = shifted_psd_hessian(3, (3000.0, 0.05), 1e-4, (2, 5));
        let solve = |ordering| {
            let mut chol = Cholesky::with_ordering(&h, Precision::Double, ordering).unwrap();
            chol.factorize(&h).unwrap();
            let mut z = b.clone();
            chol.solve_in_place(&mut z);
            (z, chol.factor_len(), chol.ordering())
        };
        let (amd, amd_len, _) = solve(Ordering::Amd);
        let (nd, nd_len, _) = solve(Ordering::NestedDissection);
        let (auto, auto_len, chosen) = solve(Ordering::Auto);
        let scale = amd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (name, z) in [("dissection", &nd), ("auto", &auto)] {
            let diff = amd
                .iter()
                .zip(z)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                diff <= 1e-10 * scale,
                "{name} differs by {diff} (scale {scale})"
            );
        }
        assert_ne!(nd_len, 0);
        assert_eq!(auto_len, amd_len.min(nd_len));
        assert_eq!(
            chosen,
            if nd_len < amd_len {
                Ordering::NestedDissection
            } else {
                Ordering::Amd
            }
        );
    }

    #[test]
    fn indefinite_matrix_is_refused_in_both_precisions() {
        let (m, t) = sphere_with_topology(1);
        let model = Model::new(
            &m,
            &t,
            Material {
                gamma: 300.0,
                f: 0.1,
            },
        )
        .unwrap();
        let mut h = model.hessian_pattern();
        model.assemble_hessian(m.flat(), HessianKind::Psd, &mut h);
        h.add_diagonal(-1.0);
        let mut chol = Cholesky::new(&h, Precision::Single).unwrap();
        assert!(chol.factorize(&h).is_err());
        assert_eq!(chol.factor_precision(), None);
    }
}
