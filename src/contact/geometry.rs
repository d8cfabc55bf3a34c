//! Narrow phase of the contact term: closest points and squared distances of the two primitive
//! pairs (point-triangle, edge-edge) with their exact gradients, the barrier function and the
//! edge-edge mollifier.
//!
//! Both distances are minima of a quadratic over a *fixed* parameter domain,
//!
//! ```text
//! d^2_PT = min_{w in simplex} |p - (w0 t0 + w1 t1 + w2 t2)|^2,
//! d^2_EE = min_{s, t in [0, 1]} |(a0 + s (a1 - a0)) - (b0 + t (b1 - b0))|^2,
//! ```
//!
//! so by Danskin's theorem the gradient with respect to the positions is the partial gradient at
//! the (unique) minimizer: with r the vector between the two closest points,
//! d(d^2)/dp = 2 r, d(d^2)/dt_i = -2 w_i r (point-triangle), and 2 (1 - s) r, 2 s r,
//! -2 (1 - t) r, -2 t r (edge-edge). This holds across the boundaries between the
//! vertex/edge/face regions of IPC's distance types, so no type-by-type formulas are needed:
//! d^2 is C1 wherever the minimizer is unique, i.e. for a non-degenerate triangle, and for
//! non-parallel edges (the parallel case is what the mollifier removes).

use crate::mesh::{add, cross, dot, scale, sub};

/// Closest point of the triangle (t0, t1, t2) to p as barycentric weights, by the region
/// classification of Ericson, *Real-Time Collision Detection* (2005), 5.1.5. A degenerate
/// (zero-area) triangle falls back to the closest of its three edges.
pub(crate) fn closest_on_triangle(p: [f64; 3], t: [[f64; 3]; 3]) -> [f64; 3] {
    let [a, b, c] = t;
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denom = va + vb + vc;
    let (v, w) = (vb / denom, vc / denom);
    let out = [1.0 - v - w, v, w];
    if out.iter().all(|c| c.is_finite()) {
        return out;
    }
    // Zero-area triangle: the closest of its edges.
    let mut best = ([1.0, 0.0, 0.0], f64::INFINITY);
    for (i, j) in [(0, 1), (1, 2), (2, 0)] {
        let e = sub(t[j], t[i]);
        let ee = dot(e, e);
        let s = if ee > 0.0 {
            (dot(sub(p, t[i]), e) / ee).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = add(t[i], scale(e, s));
        let d = dot(sub(p, q), sub(p, q));
        if d < best.1 {
            let mut w = [0.0; 3];
            w[i] = 1.0 - s;
            w[j] = s;
            best = (w, d);
        }
    }
    best.0
}

/// Point-triangle: squared distance, barycentric weights of the closest point, and
/// r = p - closest point.
#[inline]
pub(crate) fn point_triangle(p: [f64; 3], t: [[f64; 3]; 3]) -> (f64, [f64; 3], [f64; 3]) {
    let w = closest_on_triangle(p, t);
    let q = add(add(scale(t[0], w[0]), scale(t[1], w[1])), scale(t[2], w[2]));
    let r = sub(p, q);
    (dot(r, r), w, r)
}

/// Closest points of the segments a0-a1 and b0-b1 as parameters (s, t) in [0, 1]^2
/// (Ericson 2005, 5.1.9). For parallel segments one of the minimizers is returned.
pub(crate) fn closest_on_segments(
    a0: [f64; 3],
    a1: [f64; 3],
    b0: [f64; 3],
    b1: [f64; 3],
) -> (f64, f64) {
    let d1 = sub(a1, a0);
    let d2 = sub(b1, b0);
    let r = sub(a0, b0);
    let a = dot(d1, d1);
    let e = dot(d2, d2);
    let f = dot(d2, r);
    if a <= 0.0 && e <= 0.0 {
        return (0.0, 0.0);
    }
    if a <= 0.0 {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = dot(d1, r);
    if e <= 0.0 {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = dot(d1, d2);
    let denom = a * e - b * b;
    let mut s = if denom > 0.0 {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// Edge-edge: squared distance, the parameters (s, t) of the closest points and
/// r = (a0 + s (a1 - a0)) - (b0 + t (b1 - b0)).
#[inline]
pub(crate) fn edge_edge(
    a0: [f64; 3],
    a1: [f64; 3],
    b0: [f64; 3],
    b1: [f64; 3],
) -> (f64, f64, f64, [f64; 3]) {
    let (s, t) = closest_on_segments(a0, a1, b0, b1);
    let pa = add(a0, scale(sub(a1, a0), s));
    let pb = add(b0, scale(sub(b1, b0), t));
    let r = sub(pa, pb);
    (dot(r, r), s, t, r)
}

/// The dimensionless barrier b(t) = -(t - 1)^2 ln t for 0 < t < 1 (t = d / dhat), zero for
/// t >= 1, +inf at t = 0. With b' = -2 (t - 1) ln t - (t - 1)^2/t and
/// b'' = -2 ln t - 4 (t - 1)/t + (t - 1)^2/t^2, all three vanish at t = 1, so b is C2 there;
/// on (0, 1) it is positive, decreasing and convex. Returns (b, b', b'').
#[inline]
pub(crate) fn barrier(t: f64) -> (f64, f64, f64) {
    if !(t < 1.0) {
        return (0.0, 0.0, 0.0);
    }
    let l = t.ln();
    let u = t - 1.0;
    (
        -u * u * l,
        -2.0 * u * l - u * u / t,
        -2.0 * l - 4.0 * u / t + u * u / (t * t),
    )
}

/// IPC's edge-edge mollifier m(c) = (2 - c/eps_x) c/eps_x for c < eps_x, 1 above, with
/// c = |(a1 - a0) x (b1 - b0)|^2. Returns (m, dm/dc). m vanishes with its c-derivative times
/// dc/dx (which is 0 at c = 0), so m b is C1 through parallel configurations, where the
/// edge-edge distance itself is not differentiable.
#[inline]
pub(crate) fn mollifier(c: f64, eps_x: f64) -> (f64, f64) {
    if c >= eps_x {
        (1.0, 0.0)
    } else {
        let u = c / eps_x;
        ((2.0 - u) * u, (2.0 - 2.0 * u) / eps_x)
    }
}

/// c = |u x w|^2 for u = a1 - a0, w = b1 - b0, with dc/du = 2 w x n and dc/dw = 2 n x u
/// (n = u x w).
#[inline]
pub(crate) fn cross_norm2(u: [f64; 3], w: [f64; 3]) -> (f64, [f64; 3], [f64; 3]) {
    let n = cross(u, w);
    (dot(n, n), scale(cross(w, n), 2.0), scale(cross(n, u), 2.0))
}
