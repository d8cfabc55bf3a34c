use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::Side;
use pollen::aperture::{ApertureSpec, Psi};
use pollen::model::{HessianKind, Material, Model};
use pollen::study;
use std::time::Instant;
fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    let spec = ApertureSpec::Colpi {
        n: 3,
        area: 1.0 / 3.0,
        psi: Psi(f64::INFINITY),
    };
    let (rest, topo, _, _) = study::rest_mesh(
        &study::MeshInput::Sphere {
            r2: 592.4,
            seed: study::MESH_SEED,
        },
        &spec,
    )
    .unwrap();
    let model = Model::new(
        &rest,
        &topo,
        Material {
            gamma: 7000.0,
            f: 0.01,
        },
    )
    .unwrap();
    let x = rest.flat().to_vec();
    let mut a = model.hessian_pattern();
    model.assemble_hessian(&x, HessianKind::Psd, &mut a);
    a.add_diagonal(1e-3 * a.max_diagonal());
    let n = a.n;
    let mut col_ptr = vec![0u32];
    let mut row_idx = vec![];
    let mut vals = vec![];
    for c in 0..n {
        for k in a.col_ptr[c] as usize..a.col_ptr[c + 1] as usize {
            if a.row_idx[k] as usize >= c {
                row_idx.push(a.row_idx[k]);
                vals.push(a.values[k]);
            }
        }
        col_ptr.push(row_idx.len() as u32);
    }
    let sm = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
    let sym = SymbolicLlt::try_new(sm.as_ref(), Side::Lower).unwrap();
    let v32: Vec<f32> = vals.iter().map(|&v| v as f32).collect();
    let t = Instant::now();
    let l64 = Llt::try_new_with_symbolic(
        sym.clone(),
        SparseColMatRef::new(sm.as_ref(), &vals),
        Side::Lower,
    )
    .unwrap();
    println!("f64 factor {:.3}", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let l32 = Llt::try_new_with_symbolic(
        sym.clone(),
        SparseColMatRef::new(sm.as_ref(), &v32),
        Side::Lower,
    )
    .unwrap();
    println!("f32 factor {:.3}", t.elapsed().as_secs_f64());
    let b: Vec<f64> = (0..n)
        .map(|i| ((i * 7919) % 1000) as f64 / 1000.0 - 0.5)
        .collect();
    let mut r = b.clone();
    let t = Instant::now();
    for _ in 0..50 {
        r.copy_from_slice(&b);
        l64.solve_in_place(faer::MatMut::from_column_major_slice_mut(&mut r, n, 1));
    }
    println!("f64 solve {:.2} ms", t.elapsed().as_secs_f64() / 50.0 * 1e3);
    let mut r32 = vec![0f32; n];
    let mut z = vec![0f64; n];
    let t = Instant::now();
    for _ in 0..50 {
        for (d, s) in r32.iter_mut().zip(&b) {
            *d = *s as f32;
        }
        l32.solve_in_place(faer::MatMut::from_column_major_slice_mut(&mut r32, n, 1));
        for (d, s) in z.iter_mut().zip(&r32) {
            *d = *s as f64;
        }
    }
    println!("f32 solve {:.2} ms", t.elapsed().as_secs_f64() / 50.0 * 1e3);
    let err: f64 = z
        .iter()
        .zip(&r)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt()
        / r.iter().map(|a| a * a).sum::<f64>().sqrt();
    println!("rel diff f32 vs f64 {err:.2e}; nnz L = {}", 0);
}
