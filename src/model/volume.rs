//! Enclosed volume V(x) = sum_faces x_a . (x_b x x_c) / 6 and its exact derivatives.
//! Positive for outward (counter-clockwise) faces; translation invariant for a closed surface.

use super::energy::load;
use super::{Model, SparseSym};
use crate::mesh::{cross, dot};

/// Cross-product matrix [c]_x (so that [c]_x v = c x v), scaled by s.
fn skew(c: [f64; 3], s: f64) -> [[f64; 3]; 3] {
    [
        [0.0, -c[2] * s, c[1] * s],
        [c[2] * s, 0.0, -c[0] * s],
        [-c[1] * s, c[0] * s, 0.0],
    ]
}

impl Model {
    /// Enclosed volume of the shape `x`.
    pub fn volume(&self, x: &[f64]) -> f64 {
        self.faces
            .iter()
            .map(|f| dot(load(x, f[0]), cross(load(x, f[1]), load(x, f[2]))))
            .sum::<f64>()
            / 6.0
    }

    /// Volume with its gradient written into `g` (overwritten).
    pub fn volume_grad(&self, x: &[f64], g: &mut [f64]) -> f64 {
        g.fill(0.0);
        let mut v = 0.0;
        for f in &self.faces {
            let [a, b, c] = [load(x, f[0]), load(x, f[1]), load(x, f[2])];
            let bc = cross(b, c);
            v += dot(a, bc);
            for (vi, gv) in [(f[0], bc), (f[1], cross(c, a)), (f[2], cross(a, b))] {
                let i = 3 * vi as usize;
                for d in 0..3 {
                    g[i + d] += gv[d] / 6.0;
                }
            }
        }
        v / 6.0
    }

    /// Add `scale` times the volume Hessian at `x` into `h`.
    /// For face (a, b, c): d2V/dx_a dx_b = -[x_c]_x / 6, and cyclically; diagonal blocks vanish.
    pub fn add_volume_hessian(&self, x: &[f64], scale: f64, h: &mut SparseSym) {
        for f in &self.faces {
            let p = [load(x, f[0]), load(x, f[1]), load(x, f[2])];
            for k in 0..3 {
                let (u, v, w) = (f[k], f[(k + 1) % 3], p[(k + 2) % 3]);
                h.add_block(u, v, skew(w, -scale / 6.0));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::model::testutil::{perturbed, sphere_with_topology};
    use crate::model::{HessianKind, Material, Model};

    #[test]
    fn volume_gradient_and_hessian_match_differences() {
        let (m, t) = sphere_with_topology(2);
        let model = Model::new(
            &m,
            &t,
            Material {
                gamma: 100.0,
                f: 0.5,
            },
        )
        .unwrap();
        let x = perturbed(m.flat(), 0.05, 3);
        let mut g = vec![0.0; x.len()];
        model.volume_grad(&x, &mut g);
        let h = 1e-5;
        let mut hs = model.hessian_pattern();
        model.add_volume_hessian(&x, 1.0, &mut hs);
        let dense = hs.to_dense();
        let n = x.len();
        let mut worst_g: f64 = 0.0;
        let mut worst_h: f64 = 0.0;
        for i in 0..n {
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[i] += h;
            xm[i] -= h;
            worst_g =
                worst_g.max(((model.volume(&xp) - model.volume(&xm)) / (2.0 * h) - g[i]).abs());
            let mut gp = vec![0.0; n];
            let mut gm = vec![0.0; n];
            model.volume_grad(&xp, &mut gp);
            model.volume_grad(&xm, &mut gm);
            for j in 0..n {
                worst_h = worst_h.max(((gp[j] - gm[j]) / (2.0 * h) - dense[i * n + j]).abs());
            }
        }
        let gscale = g.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(worst_g / gscale < 1e-8, "volume gradient error {worst_g}");
        assert!(worst_h < 1e-8, "volume Hessian error {worst_h}");
        let _ = HessianKind::Exact;
    }

    #[test]
    fn rest_volume_below_sphere_by_polyhedral_deficit() {
        let (m, t) = sphere_with_topology(4);
        let model = Model::new(
            &m,
            &t,
            Material {
                gamma: 100.0,
                f: 0.5,
            },
        )
        .unwrap();
        let sphere = 4.0 / 3.0 * std::f64::consts::PI;
        let deficit = 1.0 - model.v0 / sphere;
        // Inscribed polyhedron: the deficit is positive and of order (a/R0)^2.
        let a2 = model.a * model.a;
        assert!(
            deficit > 0.0 && deficit < a2,
            "deficit {deficit}, (a/R0)^2 {a2}"
        );
        assert!((model.volume(m.flat()) - model.v0).abs() < 1e-15);
    }
}
