use pollen::aperture::{ApertureSpec, Psi};
use pollen::model::{HessianKind, Material, Model};
use pollen::solve::precond::{Cholesky, Precision};
use pollen::study;
use std::time::Instant;
fn main() {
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
    let mut h = model.hessian_pattern();
    model.assemble_hessian(&x, HessianKind::Psd, &mut h);
    h.add_diagonal(1e-3 * h.max_diagonal());
    let mut chol = Cholesky::new(&h, Precision::Double).unwrap();
    for (name, par) in [("seq", faer::Par::Seq), ("rayon", faer::Par::rayon(2))] {
        faer::set_global_parallelism(par);
        let t = Instant::now();
        chol.factorize(&h).unwrap();
        let tf = t.elapsed().as_secs_f64();
        let mut r = vec![1.0; model.dim()];
        let t = Instant::now();
        for _ in 0..50 {
            chol.solve_in_place(&mut r);
        }
        println!(
            "{name}: factor {:.3} s, solve {:.2} ms",
            tf,
            t.elapsed().as_secs_f64() / 50.0 * 1e3
        );
        let t = Instant::now();
        // A unique borrow moved in: the factor is Send but not Sync.
        let (c, rr) = (&mut chol, &mut r);
        rayon::scope(move |_| {
            for _ in 0..50 {
                c.solve_in_place(rr);
            }
        });
        println!(
            "{name} in pool: solve {:.2} ms",
            t.elapsed().as_secs_f64() / 50.0 * 1e3
        );
    }
}
