//! Exact orientation predicates for the triangle-triangle intersection test.
//!
//! `orient2d` and `orient3d` return the *exact* sign of the determinants
//! det[a - c; b - c] and det[a - d; b - d; c - d] of the given `f64` coordinates: a floating
//! point evaluation is accepted when it exceeds Shewchuk's a-priori error bound (the
//! "errboundA" filters of J. R. Shewchuk, *Adaptive precision floating-point arithmetic and fast
//! robust geometric predicates*, Discrete Comput. Geom. 18 (1997) 305-363), and otherwise the
//! determinant is recomputed exactly with floating-point expansions (Two-Sum, Two-Product via
//! the fused multiply-add, Grow-Expansion and Scale-Expansion with zero elimination; same
//! paper). Overflow and underflow are not handled (coordinates here are O(1)).

const EPS: f64 = f64::EPSILON * 0.5;
const O2D_BOUND: f64 = (3.0 + 16.0 * EPS) * EPS;
const O3D_BOUND: f64 = (7.0 + 56.0 * EPS) * EPS;

#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let x = a + b;
    let bv = x - a;
    let av = x - bv;
    (x, (a - av) + (b - bv))
}

#[inline]
fn two_diff(a: f64, b: f64) -> (f64, f64) {
    let x = a - b;
    let bv = a - x;
    let av = x + bv;
    (x, (a - av) + (bv - b))
}

/// |a| >= |b| (or a == 0) required.
#[inline]
fn fast_two_sum(a: f64, b: f64) -> (f64, f64) {
    let x = a + b;
    (x, b - (x - a))
}

#[inline]
fn two_product(a: f64, b: f64) -> (f64, f64) {
    let x = a * b;
    (x, a.mul_add(b, -x))
}

/// A nonoverlapping expansion, components in increasing magnitude, zeros removed.
type Expansion = Vec<f64>;

fn diff(a: f64, b: f64) -> Expansion {
    let (x, y) = two_diff(a, b);
    [y, x].into_iter().filter(|v| *v != 0.0).collect()
}

/// e + b (Shewchuk's Grow-Expansion with zero elimination).
fn grow(e: &[f64], b: f64) -> Expansion {
    let mut h = Vec::with_capacity(e.len() + 1);
    let mut q = b;
    for &ei in e {
        let (s, err) = two_sum(q, ei);
        if err != 0.0 {
            h.push(err);
        }
        q = s;
    }
    if q != 0.0 {
        h.push(q);
    }
    h
}

/// e + f.
fn sum(e: &[f64], f: &[f64]) -> Expansion {
    let mut out = e.to_vec();
    for &fi in f {
        out = grow(&out, fi);
    }
    out
}

/// -e.
fn neg(e: &[f64]) -> Expansion {
    e.iter().map(|v| -v).collect()
}

/// e * b (Shewchuk's Scale-Expansion with zero elimination).
fn scale(e: &[f64], b: f64) -> Expansion {
    let mut h = Vec::with_capacity(2 * e.len());
    let Some((&e0, rest)) = e.split_first() else {
        return h;
    };
    let (mut q, hh) = two_product(e0, b);
    if hh != 0.0 {
        h.push(hh);
    }
    for &ei in rest {
        let (p1, p0) = two_product(ei, b);
        let (s, hh) = two_sum(q, p0);
        if hh != 0.0 {
            h.push(hh);
        }
        let (nq, hh) = fast_two_sum(p1, s);
        if hh != 0.0 {
            h.push(hh);
        }
        q = nq;
    }
    if q != 0.0 {
        h.push(q);
    }
    h
}

/// e * f.
fn mul(e: &[f64], f: &[f64]) -> Expansion {
    let mut out = Vec::new();
    for &fi in f {
        out = sum(&out, &scale(e, fi));
    }
    out
}

/// Sign of an expansion: that of its largest (last) component.
fn sign_of(e: &[f64]) -> i8 {
    match e.last() {
        Some(v) if *v > 0.0 => 1,
        Some(v) if *v < 0.0 => -1,
        _ => 0,
    }
}

#[inline]
fn sign(v: f64) -> i8 {
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

/// Exact sign of det[a - c; b - c] = (ax - cx)(by - cy) - (ay - cy)(bx - cx): positive when
/// a, b, c are counter-clockwise.
pub(crate) fn orient2d(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> i8 {
    let left = (a[0] - c[0]) * (b[1] - c[1]);
    let right = (a[1] - c[1]) * (b[0] - c[0]);
    let det = left - right;
    let bound = O2D_BOUND * (left.abs() + right.abs());
    if det > bound || -det > bound {
        return sign(det);
    }
    orient2d_exact(a, b, c)
}

fn orient2d_exact(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> i8 {
    let acx = diff(a[0], c[0]);
    let acy = diff(a[1], c[1]);
    let bcx = diff(b[0], c[0]);
    let bcy = diff(b[1], c[1]);
    let det = sum(&mul(&acx, &bcy), &neg(&mul(&acy, &bcx)));
    sign_of(&det)
}

/// Exact sign of det[a - d; b - d; c - d]. Nonzero iff the four points are not coplanar; its
/// sign says on which side of the plane (a, b, c) the point d lies (only sign comparisons are
/// used by the callers).
pub(crate) fn orient3d(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> i8 {
    let (adx, ady, adz) = (a[0] - d[0], a[1] - d[1], a[2] - d[2]);
    let (bdx, bdy, bdz) = (b[0] - d[0], b[1] - d[1], b[2] - d[2]);
    let (cdx, cdy, cdz) = (c[0] - d[0], c[1] - d[1], c[2] - d[2]);
    let bdxcdy = bdx * cdy;
    let cdxbdy = cdx * bdy;
    let cdxady = cdx * ady;
    let adxcdy = adx * cdy;
    let adxbdy = adx * bdy;
    let bdxady = bdx * ady;
    let det = adz * (bdxcdy - cdxbdy) + bdz * (cdxady - adxcdy) + cdz * (adxbdy - bdxady);
    let permanent = (bdxcdy.abs() + cdxbdy.abs()) * adz.abs()
        + (cdxady.abs() + adxcdy.abs()) * bdz.abs()
        + (adxbdy.abs() + bdxady.abs()) * cdz.abs();
    let bound = O3D_BOUND * permanent;
    if det > bound || -det > bound {
        return sign(det);
    }
    orient3d_exact(a, b, c, d)
}

fn orient3d_exact(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> i8 {
    let ad: [Expansion; 3] = std::array::from_fn(|i| diff(a[i], d[i]));
    let bd: [Expansion; 3] = std::array::from_fn(|i| diff(b[i], d[i]));
    let cd: [Expansion; 3] = std::array::from_fn(|i| diff(c[i], d[i]));
    // minor(u, v) = u_x v_y - v_x u_y
    let minor =
        |u: &[Expansion; 3], v: &[Expansion; 3]| sum(&mul(&u[0], &v[1]), &neg(&mul(&v[0], &u[1])));
    let t1 = mul(&ad[2], &minor(&bd, &cd));
    let t2 = mul(&bd[2], &minor(&cd, &ad));
    let t3 = mul(&cd[2], &minor(&ad, &bd));
    sign_of(&sum(&sum(&t1, &t2), &t3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orient2d_is_exact_near_a_line() {
        // For b = (12, 12), c = (24, 24): det[p - c; b - c] = 12 (py - px) exactly, so the sign
        // is that of py - px (itself exact by Sterbenz's lemma for p near (0.5, 0.5)).
        let b = [12.0, 12.0];
        let c = [24.0, 24.0];
        let ulp = f64::EPSILON * 0.5;
        let mut naive_wrong = 0;
        for i in 0..64 {
            for j in 0..64 {
                let p = [0.5 + i as f64 * ulp, 0.5 + j as f64 * ulp];
                let expect = sign(p[1] - p[0]);
                let got = orient2d(p, b, c);
                assert_eq!(got, expect, "p = {p:?}");
                let naive = sign((p[0] - c[0]) * (b[1] - c[1]) - (p[1] - c[1]) * (b[0] - c[0]));
                if naive != got {
                    naive_wrong += 1;
                }
            }
        }
        // The test is meaningful: plain floating point gets many of these wrong.
        assert!(naive_wrong > 100, "{naive_wrong}");
    }

    #[test]
    fn orient3d_is_exact_near_a_plane() {
        // The plane z = x through three exactly representable points; the query point
        // (u, v, u + k ulp) lies above it for k > 0, on it for k = 0, below for k < 0.
        let a = [0.1, 0.0, 0.1];
        let b = [3.0, 1.0, 3.0];
        let c = [-1.0, 7.0, -1.0];
        let above = orient3d(a, b, c, [0.0, 0.0, 1.0]);
        assert_ne!(above, 0);
        let mut naive_wrong = 0;
        for i in 0..200 {
            let u = 0.3 + i as f64 * 1e-3;
            let ulp = u * f64::EPSILON;
            for k in -3i32..=3 {
                let z = u + k as f64 * ulp;
                let expect = above * sign(z - u);
                let d = [u, 0.7 + i as f64 * 0.01, z];
                let got = orient3d(a, b, c, d);
                assert_eq!(got, expect, "u = {u}, k = {k}");
                let (adx, ady, adz) = (a[0] - d[0], a[1] - d[1], a[2] - d[2]);
                let (bdx, bdy, bdz) = (b[0] - d[0], b[1] - d[1], b[2] - d[2]);
                let (cdx, cdy, cdz) = (c[0] - d[0], c[1] - d[1], c[2] - d[2]);
                let naive = adz * (bdx * cdy - cdx * bdy)
                    + bdz * (cdx * ady - adx * cdy)
                    + cdz * (adx * bdy - bdx * ady);
                if sign(naive) != got {
                    naive_wrong += 1;
                }
            }
        }
        assert!(naive_wrong > 50, "{naive_wrong}");
    }

    #[test]
    fn exact_paths_agree_with_the_filter_on_easy_cases() {
        let mut rng = crate::rng::Rng::new(3);
        for _ in 0..2000 {
            let p: [[f64; 3]; 4] =
                std::array::from_fn(|_| std::array::from_fn(|_| rng.range(-1.0, 1.0)));
            assert_eq!(
                orient3d(p[0], p[1], p[2], p[3]),
                orient3d_exact(p[0], p[1], p[2], p[3])
            );
            let q = |v: [f64; 3]| [v[0], v[1]];
            assert_eq!(
                orient2d(q(p[0]), q(p[1]), q(p[2])),
                orient2d_exact(q(p[0]), q(p[1]), q(p[2]))
            );
        }
    }
}
