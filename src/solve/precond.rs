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

use crate::error::{Error, Result};
use crate::model::SparseSym;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::Side;
use serde::{Deserialize, Serialize};

/// Floating-point precision of the stored factor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// f32 factor and triangular solves (half the memory traffic; the default).
    Single,
    /// f64 throughout.
    Double,
}

enum Factor {
    Single(Llt<u32, f32>),
    Double(Llt<u32, f64>),
}

/// Symbolic structure of the lower triangle of a [`SparseSym`] pattern, and its analysis.
pub struct Cholesky {
    symbolic_mat: SymbolicSparseColMat<u32>,
    /// For each stored lower-triangle value, its index in `SparseSym::values`.
    lower_map: Vec<usize>,
    lower_values: Vec<f64>,
    lower_single: Vec<f32>,
    symbolic: SymbolicLlt<u32>,
    numeric: Option<Factor>,
    precision: Precision,
    /// Single-precision right-hand side (reused).
    rhs_single: std::cell::RefCell<Vec<f32>>,
}

impl Cholesky {
    /// Analyse the pattern of `a` (its values are not read).
    pub fn new(a: &SparseSym, precision: Precision) -> Result<Cholesky> {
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
        let symbolic = SymbolicLlt::try_new(symbolic_mat.as_ref(), Side::Lower)
            .map_err(|e| Error::Numerical(format!("symbolic Cholesky analysis failed: {e:?}")))?;
        let lower_values = vec![0.0; lower_map.len()];
        let lower_single = match precision {
            Precision::Single => vec![0.0; lower_map.len()],
            Precision::Double => Vec::new(),
        };
        Ok(Cholesky {
            symbolic_mat,
            lower_map,
            lower_values,
            lower_single,
            symbolic,
            numeric: None,
            precision,
            rhs_single: std::cell::RefCell::new(vec![0.0; n]),
        })
    }

    /// Precision of the factor of the last successful [`Cholesky::factorize`].
    pub fn factor_precision(&self) -> Option<Precision> {
        match self.numeric {
            Some(Factor::Single(_)) => Some(Precision::Single),
            Some(Factor::Double(_)) => Some(Precision::Double),
            None => None,
        }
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
            if let Ok(llt) = Llt::try_new_with_symbolic(self.symbolic.clone(), mat, Side::Lower) {
                self.numeric = Some(Factor::Single(llt));
                return Ok(());
            }
        }
        let mat = SparseColMatRef::new(self.symbolic_mat.as_ref(), &self.lower_values);
        let llt = Llt::try_new_with_symbolic(self.symbolic.clone(), mat, Side::Lower)
            .map_err(|e| Error::Numerical(format!("Cholesky factorization failed: {e:?}")))?;
        self.numeric = Some(Factor::Double(llt));
        Ok(())
    }

    /// True once a numeric factorization exists.
    pub fn is_factorized(&self) -> bool {
        self.numeric.is_some()
    }

    /// Solve A z = r in place (r is overwritten by z).
    pub fn solve_in_place(&self, r: &mut [f64]) {
        let n = r.len();
        match self.numeric.as_ref().expect("factorize before solving") {
            Factor::Double(llt) => {
                llt.solve_in_place(faer::MatMut::from_column_major_slice_mut(r, n, 1));
            }
            Factor::Single(llt) => {
                let mut buf = self.rhs_single.borrow_mut();
                for (d, s) in buf.iter_mut().zip(r.iter()) {
                    *d = *s as f32;
                }
                llt.solve_in_place(faer::MatMut::from_column_major_slice_mut(&mut buf, n, 1));
                for (d, s) in r.iter_mut().zip(buf.iter()) {
                    *d = *s as f64;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::testutil::{perturbed, sphere_with_topology};
    use crate::model::{HessianKind, Material, Model};

    #[test]
    fn cholesky_solves_the_shifted_psd_hessian() {
        let (m, t) = sphere_with_topology(2);
        let model = Model::new(
            &m,
            &t,
            Material {
                gamma: 300.0,
                f: 0.1,
            },
        )
        .unwrap();
        let x = perturbed(m.flat(), 0.02, 1);
        let mut h = model.hessian_pattern();
        model.assemble_hessian(&x, HessianKind::Psd, &mut h);
        h.add_diagonal(1e-3 * h.max_diagonal());
        let b = perturbed(&vec![0.0; model.dim()], 1.0, 3);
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
