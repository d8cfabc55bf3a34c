//! Sparse Cholesky preconditioner: an LL^T factorization (faer, supernodal, with its own
//! fill-reducing ordering) of a positive definite matrix on the model's Hessian pattern.
//!
//! The symbolic analysis depends only on the pattern and is done once per model; each refresh
//! redoes the numeric factorization only (about 0.8 s at the paper's resolution on this machine,
//! see ../shared/CRATES.md, so solvers reuse one factorization over many iterations and steps).

use crate::error::{Error, Result};
use crate::model::SparseSym;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::Side;

/// Symbolic structure of the lower triangle of a [`SparseSym`] pattern, and its analysis.
pub struct Cholesky {
    symbolic_mat: SymbolicSparseColMat<u32>,
    /// For each stored lower-triangle value, its index in `SparseSym::values`.
    lower_map: Vec<usize>,
    lower_values: Vec<f64>,
    symbolic: SymbolicLlt<u32>,
    numeric: Option<Llt<u32, f64>>,
}

impl Cholesky {
    /// Analyse the pattern of `a` (its values are not read).
    pub fn new(a: &SparseSym) -> Result<Cholesky> {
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
        Ok(Cholesky {
            symbolic_mat,
            lower_map,
            lower_values,
            symbolic,
            numeric: None,
        })
    }

    /// Factorize the values of `a` (same pattern as at construction). Fails if `a` is not
    /// numerically positive definite.
    pub fn factorize(&mut self, a: &SparseSym) -> Result<()> {
        for (dst, &k) in self.lower_values.iter_mut().zip(&self.lower_map) {
            *dst = a.values[k];
        }
        let mat = SparseColMatRef::new(self.symbolic_mat.as_ref(), &self.lower_values);
        let llt = Llt::try_new_with_symbolic(self.symbolic.clone(), mat, Side::Lower)
            .map_err(|e| Error::Numerical(format!("Cholesky factorization failed: {e:?}")))?;
        self.numeric = Some(llt);
        Ok(())
    }

    /// True once a numeric factorization exists.
    pub fn is_factorized(&self) -> bool {
        self.numeric.is_some()
    }

    /// Solve A z = r in place (r is overwritten by z).
    pub fn solve_in_place(&self, r: &mut [f64]) {
        let llt = self.numeric.as_ref().expect("factorize before solving");
        let n = r.len();
        let rhs = faer::MatMut::from_column_major_slice_mut(r, n, 1);
        llt.solve_in_place(rhs);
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
        let mut chol = Cholesky::new(&h).unwrap();
        chol.factorize(&h).unwrap();
        let b = perturbed(&vec![0.0; model.dim()], 1.0, 3);
        let mut z = b.clone();
        chol.solve_in_place(&mut z);
        let mut az = vec![0.0; z.len()];
        h.mul_vec(&z, &mut az);
        let err = az
            .iter()
            .zip(&b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-8, "residual {err}");
    }
}
