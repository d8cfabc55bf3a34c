//! Area barrier: an energy term that keeps every triangle away from collapse (MODEL-NOTES 6).
//!
//! # Why
//! Eq. 1 of the paper has no term that resists in-plane collapse of a triangle other than its
//! three springs, and in a very soft, strongly compressed aperture (small f gamma) a triangle can
//! be squeezed until one vertex lies on the opposite edge. There the face normal is undefined and
//! the hinge gradient grows like 1/area (`dtheta/dx_k = -|e| N_A / |N_A|^2`), so the energy is not
//! smooth at the configuration the minimizer is heading for: Newton's method stalls with a
//! stationarity residual of order one (measured: gamma 300, f 0.07, (R0/a)^2 = 200, Delta V/V0 =
//! 0.15, the smallest face at 2e-5 of its rest area). No minimum of the discrete model exists
//! there, so the paper's Eq. 1 alone cannot say what the shell does.
//!
//! # What
//! With s = A/A0 a face's area over its rest area and s_hat the barrier's threshold,
//! `E_b = sum_faces kappa_f b(s_f)` with `b(s) = (s_hat/s - 1)^3` for s < s_hat and 0 otherwise.
//! b is C2 at s_hat (b = b' = b'' = 0 there), so the term contributes exactly nothing to any
//! shape whose faces all keep more than s_hat of their rest area, and it diverges like s^-3 as a
//! face collapses, which beats the 1/s growth of the hinge forces (a logarithmic barrier, whose
//! force also grows like 1/s, would not). The face constant is the face's own energy scale,
//! `kappa_f = f_face (eps_ex A0_f + rho_ex)` with f_face = f on aperture faces and 1 elsewhere, so
//! it is as soft as the material it protects.
//!
//! The term is on by default with s_hat = [`DEFAULT_AREA_BARRIER`]; `s_hat = None` gives the
//! paper's bare Eq. 1. Its energy is reported separately ([`EnergyParts::barrier`]), never mixed
//! into the elastic energy the paper's numbers are compared with.
//!
//! [`EnergyParts::barrier`]: super::EnergyParts::barrier

use crate::mesh::{cross, dot, norm, scale, sub};
use num_dual::DualNum;

/// Default threshold s_hat of the area barrier (fraction of a face's rest area below which it
/// acts). Every converged paper-resolution shape we have checked keeps its smallest face above
/// 0.5 of its rest area (module docs of `pollen::model::barrier`), so 0.1 is far from them.
pub const DEFAULT_AREA_BARRIER: f64 = 0.1;

/// The barrier profile b(s) = (s_hat/s - 1)^3 on 0 < s < s_hat and its first two derivatives in
/// s; (0, 0, 0) above s_hat, infinite energy at s <= 0.
#[inline(always)]
pub(crate) fn profile(s: f64, s_hat: f64) -> (f64, f64, f64) {
    if s >= s_hat {
        return (0.0, 0.0, 0.0);
    }
    if !(s > 0.0) {
        return (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
    }
    let r = s_hat / s;
    let u = r - 1.0;
    let b = u * u * u;
    // d r / d s = -r / s.
    let db = -3.0 * u * u * r / s;
    let d2b = 6.0 * u * r * r / (s * s) + 6.0 * u * u * r / (s * s);
    (b, db, d2b)
}

/// Area ratio s = |N| / (2 A0) of the face with corners `p` and the gradient of |N| with respect
/// to the three corners (d|N|/dx_j = e2 x n, d|N|/dx_k = n x e1, d|N|/dx_i = -(sum)), with
/// e1 = x_j - x_i, e2 = x_k - x_i, N = e1 x e2, n = N/|N|.
#[inline(always)]
pub(crate) fn area_ratio_grad(p: [[f64; 3]; 3], a0: f64) -> (f64, [[f64; 3]; 3]) {
    let e1 = sub(p[1], p[0]);
    let e2 = sub(p[2], p[0]);
    let nn = cross(e1, e2);
    let len = norm(nn);
    let s = 0.5 * len / a0;
    if !(len > 0.0) {
        return (s, [[0.0; 3]; 3]);
    }
    let n = scale(nn, 1.0 / len);
    let gj = cross(e2, n);
    let gk = cross(n, e1);
    let gi = [-(gj[0] + gk[0]), -(gj[1] + gk[1]), -(gj[2] + gk[2])];
    let c = 0.5 / a0;
    (s, [scale(gi, c), scale(gj, c), scale(gk, c)])
}

/// Area ratio of a face (no gradient).
#[inline(always)]
pub(crate) fn area_ratio(p: [[f64; 3]; 3], a0: f64) -> f64 {
    let nn = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    0.5 * dot(nn, nn).sqrt() / a0
}

/// Barrier energy of one face and its gradient with respect to the three corners.
#[inline(always)]
pub(crate) fn face_kernel(
    p: [[f64; 3]; 3],
    a0: f64,
    s_hat: f64,
    kappa: f64,
) -> (f64, [[f64; 3]; 3]) {
    let s = area_ratio(p, a0);
    if s >= s_hat {
        return (0.0, [[0.0; 3]; 3]);
    }
    let (s, ds) = area_ratio_grad(p, a0);
    let (b, db, _) = profile(s, s_hat);
    (kappa * b, ds.map(|g| scale(g, kappa * db)))
}

/// The same energy on generic dual numbers (for the exact 9x9 Hessian by forward-mode AD).
pub(crate) fn face_energy_generic<D: DualNum<Primitive = f64>>(
    x: &[D; 9],
    a0: f64,
    s_hat: f64,
    kappa: f64,
) -> D {
    let p = |k: usize| [x[3 * k].clone(), x[3 * k + 1].clone(), x[3 * k + 2].clone()];
    let (xi, xj, xk) = (p(0), p(1), p(2));
    let e1: [D; 3] = std::array::from_fn(|d| xj[d].clone() - &xi[d]);
    let e2: [D; 3] = std::array::from_fn(|d| xk[d].clone() - &xi[d]);
    let n = [
        e1[1].clone() * &e2[2] - e1[2].clone() * &e2[1],
        e1[2].clone() * &e2[0] - e1[0].clone() * &e2[2],
        e1[0].clone() * &e2[1] - e1[1].clone() * &e2[0],
    ];
    let len = (n[0].clone() * &n[0] + n[1].clone() * &n[1] + n[2].clone() * &n[2]).sqrt();
    let s = len * (0.5 / a0);
    let u = s.recip() * s_hat - 1.0;
    u.powi(3) * kappa
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_is_c2_at_threshold_and_diverges() {
        let sh = 0.1;
        let (b, db, d2b) = profile(sh * (1.0 - 1e-9), sh);
        assert!(b.abs() < 1e-24 && db.abs() < 1e-14 && d2b.abs() < 1e-5);
        assert_eq!(profile(0.5, sh), (0.0, 0.0, 0.0));
        let (b1, db1, _) = profile(1e-3, sh);
        assert!(b1 > 9.0e5 && db1 < -2.9e9, "{b1} {db1}");
        assert!(profile(0.0, sh).0.is_infinite());
        // Derivatives against central differences.
        for s in [0.02, 0.05, 0.09] {
            let h = 1e-7;
            let (_, db, d2b) = profile(s, sh);
            let fd1 = (profile(s + h, sh).0 - profile(s - h, sh).0) / (2.0 * h);
            let fd2 = (profile(s + h, sh).1 - profile(s - h, sh).1) / (2.0 * h);
            assert!((fd1 - db).abs() <= 1e-6 * db.abs(), "{s}: {fd1} vs {db}");
            assert!((fd2 - d2b).abs() <= 1e-6 * d2b.abs(), "{s}: {fd2} vs {d2b}");
        }
    }

    #[test]
    fn face_gradient_matches_central_differences() {
        // A nearly collapsed triangle: vertex k close to the edge i-j.
        let p = [[0.0, 0.0, 0.0], [1.0, 0.1, 0.0], [0.4, 0.08, 0.03]];
        let a0 = 0.43;
        let (e, g) = face_kernel(p, a0, 0.1, 2.0);
        assert!(e > 0.0);
        let h = 1e-8;
        for v in 0..3 {
            for d in 0..3 {
                let mut pp = p;
                let mut pm = p;
                pp[v][d] += h;
                pm[v][d] -= h;
                let fd =
                    (face_kernel(pp, a0, 0.1, 2.0).0 - face_kernel(pm, a0, 0.1, 2.0).0) / (2.0 * h);
                assert!(
                    (fd - g[v][d]).abs() <= 1e-5 * (1.0 + g[v][d].abs()),
                    "corner {v} coord {d}: fd {fd} analytic {}",
                    g[v][d]
                );
            }
        }
        // The generic (AD) energy is the same function.
        let flat: [f64; 9] = std::array::from_fn(|k| p[k / 3][k % 3]);
        let ad = face_energy_generic(&flat, a0, 0.1, 2.0);
        assert!((ad - e).abs() <= 1e-12 * e);
    }
}
