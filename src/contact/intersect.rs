//! Exact self-intersection test of a triangle mesh: which pairs of faces that share no vertex
//! have a common point.
//!
//! Triangles are *closed* sets: touching (a vertex on the other face, an edge across an edge,
//! coplanar overlap) counts as intersecting, a gap of one ulp does not. Every decision is an
//! exact sign of an orientation determinant ([`super::predicates`]), so the answer is exact for
//! the given `f64` coordinates.
//!
//! Method (an orientation-predicate formulation in the spirit of Guigue and Devillers, J.
//! Graphics Tools 8 (2003)): if all three vertices of one triangle lie strictly on one side of
//! the other's plane, they are disjoint. If the triangles are coplanar, the test is done in 2D
//! (projection along the dominant normal axis, which preserves incidence): some pair of edges
//! intersects, or a vertex of one lies in the other. Otherwise the intersection, if any, is a
//! segment of the line where the planes meet whose end points lie on edges, so the triangles
//! intersect iff one of the six edges meets the other triangle. An edge a-b meets a triangle
//! (p, q, r) iff a and b are not strictly on the same side of its plane and the line a-b passes
//! through the closed triangle: orient3d(a, b, p, q), orient3d(a, b, q, r), orient3d(a, b, r, p)
//! are all >= 0 or all <= 0; an edge lying in the plane is tested in 2D.
//!
//! A zero-area (collinear) triangle is treated as its three edges; two zero-area triangles are
//! never reported (they have no interior, and the elastic energy is already non-finite there).

use super::grid::{bounding_box, Grid};
use super::predicates::{orient2d, orient3d};
use crate::mesh::{cross, sub};

type P3 = [f64; 3];
type P2 = [f64; 2];

/// Pairs `(f, g)`, `f < g`, of faces that share no vertex and intersect, sorted. `x` holds the
/// flat vertex coordinates (length 3 V). Faces with a vertex index out of range or a
/// non-finite coordinate are skipped (`debug_assert` in debug builds).
///
/// Cost: a hashed grid with cells the size of a mean face box, then the exact test on pairs of
/// overlapping boxes; about linear in the number of faces for a shell.
pub fn self_intersections(faces: &[[u32; 3]], x: &[f64]) -> Vec<(u32, u32)> {
    let nv = x.len() / 3;
    let pos = |i: u32| -> P3 {
        let i = 3 * i as usize;
        [x[i], x[i + 1], x[i + 2]]
    };
    let valid: Vec<bool> = faces
        .iter()
        .map(|f| {
            f.iter()
                .all(|&v| (v as usize) < nv && pos(v).iter().all(|c| c.is_finite()))
        })
        .collect();
    debug_assert!(valid.iter().all(|&v| v), "invalid face or coordinate");
    let mut grid = Grid::default();
    let mut extent = 0.0;
    let mut counted = 0usize;
    for (f, ok) in faces.iter().zip(&valid) {
        let b = if *ok {
            let bb = bounding_box(f.map(pos), 0.0);
            extent += (0..3).map(|k| bb[1][k] - bb[0][k]).fold(0.0, f64::max);
            counted += 1;
            bb
        } else {
            // A point box at the origin; invalid faces are never tested (`valid` is checked).
            [[0.0; 3], [0.0; 3]]
        };
        grid.boxes.push(b);
    }
    if counted == 0 {
        return Vec::new();
    }
    // Cell size: the mean face extent, but not below 1e-9 of the coordinates' magnitude, so a
    // shape collapsed to (nearly) a point still gets cell indices far from integer overflow.
    let magnitude = x
        .iter()
        .filter(|c| c.is_finite())
        .fold(0.0f64, |m, c| m.max(c.abs()));
    let h = (extent / counted as f64).max(1e-9 * magnitude).max(1e-300);
    grid.build(h);
    let mut out = Vec::new();
    for (f, fv) in faces.iter().enumerate() {
        if !valid[f] {
            continue;
        }
        let tf = fv.map(pos);
        grid.for_each_overlap_after(&grid.boxes[f], Some(f as u32), |g| {
            let g = g as usize;
            if !valid[g] {
                return;
            }
            let gv = faces[g];
            if fv.iter().any(|v| gv.contains(v)) {
                return;
            }
            if triangles_intersect(tf, gv.map(pos)) {
                out.push((f as u32, g as u32));
            }
        });
    }
    out.sort_unstable();
    out
}

/// Do the closed triangles `t1` and `t2` have a common point? Exact (see the module docs).
pub fn triangles_intersect(t1: [P3; 3], t2: [P3; 3]) -> bool {
    match (degenerate(&t1), degenerate(&t2)) {
        (true, true) => false,
        (false, true) => edges_meet_triangle(&t2, &t1, None),
        (true, false) => edges_meet_triangle(&t1, &t2, None),
        (false, false) => {
            let s1 = t1.map(|p| orient3d(t2[0], t2[1], t2[2], p));
            if one_side(s1) {
                return false;
            }
            let s2 = t2.map(|p| orient3d(t1[0], t1[1], t1[2], p));
            if one_side(s2) {
                return false;
            }
            if s1 == [0, 0, 0] {
                return coplanar(&t1, &t2);
            }
            edges_meet_triangle(&t1, &t2, Some(s1)) || edges_meet_triangle(&t2, &t1, Some(s2))
        }
    }
}

/// All signs strictly positive or all strictly negative.
fn one_side(s: [i8; 3]) -> bool {
    (s[0] > 0 && s[1] > 0 && s[2] > 0) || (s[0] < 0 && s[1] < 0 && s[2] < 0)
}

/// Are the three points collinear (exactly)? True iff all three coordinate projections of the
/// triangle have zero signed area.
fn degenerate(t: &[P3; 3]) -> bool {
    (0..3).all(|axis| orient2d(drop(t[0], axis), drop(t[1], axis), drop(t[2], axis)) == 0)
}

/// Project by dropping coordinate `axis`.
#[inline]
fn drop(p: P3, axis: usize) -> P2 {
    match axis {
        0 => [p[1], p[2]],
        1 => [p[2], p[0]],
        _ => [p[0], p[1]],
    }
}

/// The projection axis for a non-degenerate triangle: the dominant component of its normal,
/// or failing that (rounding in a needle triangle) any axis with a nonzero projected area.
fn projection_axis(t: &[P3; 3]) -> usize {
    let n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| n[b].abs().total_cmp(&n[a].abs()));
    order
        .into_iter()
        .find(|&axis| orient2d(drop(t[0], axis), drop(t[1], axis), drop(t[2], axis)) != 0)
        .unwrap_or(order[0])
}

/// Does some edge of `e` meet the (non-degenerate) triangle `t`? `signs`, if given, are the
/// orientations of e's vertices with respect to t's plane.
fn edges_meet_triangle(e: &[P3; 3], t: &[P3; 3], signs: Option<[i8; 3]>) -> bool {
    let s = signs.unwrap_or_else(|| e.map(|p| orient3d(t[0], t[1], t[2], p)));
    (0..3).any(|i| {
        let j = (i + 1) % 3;
        segment_meets_triangle(e[i], e[j], s[i], s[j], t)
    })
}

/// Does the closed segment a-b meet the closed, non-degenerate triangle t, given the
/// orientations `sa`, `sb` of a and b with respect to t's plane?
fn segment_meets_triangle(a: P3, b: P3, sa: i8, sb: i8, t: &[P3; 3]) -> bool {
    if sa * sb > 0 {
        return false;
    }
    if sa == 0 && sb == 0 {
        let axis = projection_axis(t);
        let t2 = t.map(|p| drop(p, axis));
        return segment_meets_triangle_2d(drop(a, axis), drop(b, axis), &t2);
    }
    let p = orient3d(a, b, t[0], t[1]);
    let q = orient3d(a, b, t[1], t[2]);
    let r = orient3d(a, b, t[2], t[0]);
    (p >= 0 && q >= 0 && r >= 0) || (p <= 0 && q <= 0 && r <= 0)
}

/// Coplanar, non-degenerate triangles: do they overlap (closed)?
fn coplanar(t1: &[P3; 3], t2: &[P3; 3]) -> bool {
    let axis = projection_axis(t2);
    let a = t1.map(|p| drop(p, axis));
    let b = t2.map(|p| drop(p, axis));
    for i in 0..3 {
        for j in 0..3 {
            if segments_meet_2d(a[i], a[(i + 1) % 3], b[j], b[(j + 1) % 3]) {
                return true;
            }
        }
    }
    point_in_triangle_2d(a[0], &b) || point_in_triangle_2d(b[0], &a)
}

/// Closed segment vs closed triangle in 2D.
fn segment_meets_triangle_2d(a: P2, b: P2, t: &[P2; 3]) -> bool {
    point_in_triangle_2d(a, t)
        || point_in_triangle_2d(b, t)
        || (0..3).any(|j| segments_meet_2d(a, b, t[j], t[(j + 1) % 3]))
}

/// Closed point-in-triangle test in 2D (triangle of nonzero area).
fn point_in_triangle_2d(p: P2, t: &[P2; 3]) -> bool {
    let a = orient2d(t[0], t[1], p);
    let b = orient2d(t[1], t[2], p);
    let c = orient2d(t[2], t[0], p);
    (a >= 0 && b >= 0 && c >= 0) || (a <= 0 && b <= 0 && c <= 0)
}

/// Do the closed segments a-b and c-d meet (2D)?
fn segments_meet_2d(a: P2, b: P2, c: P2, d: P2) -> bool {
    let d1 = orient2d(c, d, a);
    let d2 = orient2d(c, d, b);
    let d3 = orient2d(a, b, c);
    let d4 = orient2d(a, b, d);
    if d1 * d2 < 0 && d3 * d4 < 0 {
        return true;
    }
    (d1 == 0 && within(c, d, a))
        || (d2 == 0 && within(c, d, b))
        || (d3 == 0 && within(a, b, c))
        || (d4 == 0 && within(a, b, d))
}

/// For p collinear with u-v: does p lie on the closed segment?
#[inline]
fn within(u: P2, v: P2, p: P2) -> bool {
    (0..2).all(|k| u[k].min(v[k]) <= p[k] && p[k] <= u[k].max(v[k]))
}
