//! Tests of the contact term, the intersection test and the collision check.

use super::geometry::{barrier, closest_on_segments, edge_edge, point_triangle};
use super::*;
use crate::mesh::sphere;
use crate::model::{Material, Model};
use crate::rng::Rng;

/// A quasi-uniform (irregular, no mirror symmetry) sphere of radius 1 with its topology.
fn build_sphere(r2: f64) -> (Mesh, Topology) {
    let m = sphere::build(r2, 1.0, 1).expect("coarse sphere");
    let t = Topology::new(&m).expect("sphere topology");
    (m, t)
}

/// The sphere squashed to a pancake: z scaled so that the two poles are `gap` apart. An affine
/// map, so the shape stays free of intersections while top and bottom sheets come close.
fn pancake(x: &[f64], gap: f64) -> Vec<f64> {
    let zmax = x.chunks(3).map(|p| p[2].abs()).fold(0.0, f64::max);
    let s = 0.5 * gap / zmax;
    x.chunks(3).flat_map(|p| [p[0], p[1], s * p[2]]).collect()
}

fn perturbed(x: &[f64], amp: f64, seed: u64) -> Vec<f64> {
    let mut rng = Rng::new(seed);
    x.iter().map(|&c| c + amp * rng.range(-1.0, 1.0)).collect()
}

fn norm2(v: &[f64]) -> f64 {
    v.iter().map(|c| c * c).sum::<f64>().sqrt()
}

#[test]
fn options_are_validated() {
    let (m, t) = build_sphere(20.0);
    for bad in [
        ContactOptions {
            dhat_over_a: 0.0,
            ..Default::default()
        },
        ContactOptions {
            kappa: f64::NAN,
            ..Default::default()
        },
        ContactOptions {
            min_gap_fraction: 1.0,
            ..Default::default()
        },
    ] {
        assert!(Contact::new(&m, &t, bad).is_err(), "{bad:?}");
    }
    // A range reaching the rest distances of non-excluded pairs is refused.
    let err = Contact::new(
        &m,
        &t,
        ContactOptions {
            dhat_over_a: 1.0,
            exclude_rings: 0,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("closer than the contact range"), "{err}");
    // From a model: the same term.
    let model = Model::new(
        &m,
        &t,
        Material {
            gamma: 10.0,
            f: 1.0,
        },
    )
    .unwrap();
    let mut a = Contact::from_model(&model, m.flat(), ContactOptions::default()).unwrap();
    let mut b = Contact::new(&m, &t, ContactOptions::default()).unwrap();
    assert_eq!(a.a(), b.a());
    let x = pancake(m.flat(), 0.5 * a.dhat());
    assert_eq!(a.energy(&x), b.energy(&x));
    assert!(a.energy(&x) > 0.0);
    assert!(Contact::from_model(&model, &m.flat()[3..], ContactOptions::default()).is_err());
    // Options round-trip through TOML with defaults for missing fields.
    let o: ContactOptions = toml::from_str("kappa = 0.5").unwrap();
    assert_eq!(o.kappa, 0.5);
    assert_eq!(o.dhat_over_a, ContactOptions::default().dhat_over_a);
}

#[test]
fn exactly_zero_at_rest_and_under_smooth_deformation() {
    let (mt, tt) = crate::model::testutil::sphere_with_topology(3);
    for (m, t) in [build_sphere(60.0), (mt, tt)] {
        let mut c = Contact::new(&m, &t, ContactOptions::default()).unwrap();
        assert!(
            c.rest_clearance_over_a() > 0.4,
            "{}",
            c.rest_clearance_over_a()
        );
        let x = m.flat().to_vec();
        // Ellipsoid, twist about z, and a smooth bump: moderate deformations.
        let deformed: Vec<f64> = x
            .chunks(3)
            .flat_map(|p| {
                let phi = 0.4 * p[2];
                let (cs, sn) = (phi.cos(), phi.sin());
                let q = [
                    1.2 * p[0],
                    0.85 * p[1],
                    0.9 * p[2] + 0.1 * (3.0 * p[0]).sin(),
                ];
                [cs * q[0] - sn * q[1], sn * q[0] + cs * q[1], q[2]]
            })
            .collect();
        for y in [&x, &deformed] {
            let mut g: Vec<f64> = (0..y.len()).map(|i| i as f64).collect();
            let g0 = g.clone();
            let e = c.energy_grad(y, &mut g);
            assert_eq!(e, 0.0);
            assert_eq!(g, g0, "gradient touched");
            assert_eq!(c.active_pairs(), 0);
            assert_eq!(c.energy(y), 0.0);
            assert!(self_intersections(&m.faces, y).is_empty());
        }
    }
}

#[test]
fn barrier_is_c2_at_the_range_and_infinite_at_contact() {
    let (b, db, d2b) = barrier(1.0);
    assert_eq!((b, db, d2b), (0.0, 0.0, 0.0));
    let (b, db, d2b) = barrier(1.0 - 1e-6);
    assert!(b > 0.0 && b < 1e-17 && db < 0.0 && db.abs() < 1e-11 && d2b.abs() < 1e-5);
    assert_eq!(barrier(0.0).0, f64::INFINITY);
    // Derivatives by differences.
    for t in [0.05, 0.3, 0.7, 0.95] {
        let h = 1e-6;
        let fd1 = (barrier(t + h).0 - barrier(t - h).0) / (2.0 * h);
        let fd2 = (barrier(t + h).1 - barrier(t - h).1) / (2.0 * h);
        let (_, d1, d2) = barrier(t);
        assert!((fd1 - d1).abs() < 1e-7 * (1.0 + d1.abs()), "{t}");
        assert!((fd2 - d2).abs() < 1e-6 * (1.0 + d2.abs()), "{t}");
        assert!(d2 > 0.0);
    }
}

#[test]
fn closest_points_match_brute_force() {
    let mut rng = Rng::new(5);
    let r = |rng: &mut Rng| -> [f64; 3] { std::array::from_fn(|_| rng.range(-1.0, 1.0)) };
    for _ in 0..300 {
        let (p, t) = (r(&mut rng), [r(&mut rng), r(&mut rng), r(&mut rng)]);
        let (d2, w, _) = point_triangle(p, t);
        assert!(w.iter().all(|&c| c >= -1e-12) && (w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let n = 200;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            for j in 0..=(n - i) {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                let q: [f64; 3] =
                    std::array::from_fn(|k| (1.0 - u - v) * t[0][k] + u * t[1][k] + v * t[2][k]);
                best = best.min(crate::mesh::dist(p, q));
            }
        }
        assert!(
            d2.sqrt() <= best + 1e-12 && best - d2.sqrt() < 2e-2,
            "{} {best}",
            d2.sqrt()
        );
        let (a0, a1, b0, b1) = (r(&mut rng), r(&mut rng), r(&mut rng), r(&mut rng));
        let (d2, _, _, _) = edge_edge(a0, a1, b0, b1);
        let (s, t) = closest_on_segments(a0, a1, b0, b1);
        assert!((0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t));
        let mut best = f64::INFINITY;
        for i in 0..=n {
            for j in 0..=n {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                let pa: [f64; 3] = std::array::from_fn(|k| a0[k] + u * (a1[k] - a0[k]));
                let pb: [f64; 3] = std::array::from_fn(|k| b0[k] + v * (b1[k] - b0[k]));
                best = best.min(crate::mesh::dist(pa, pb));
            }
        }
        assert!(d2.sqrt() <= best + 1e-12 && best - d2.sqrt() < 2e-2);
    }
}

/// A configuration with many active pairs of both kinds: the pancake, perturbed.
fn active_configuration() -> (Mesh, Contact, Vec<f64>) {
    let (m, t) = build_sphere(20.0);
    let opts = ContactOptions {
        dhat_over_a: 0.3,
        kappa: 1.0,
        ..Default::default()
    };
    let mut c = Contact::new(&m, &t, opts).unwrap();
    let x = perturbed(&pancake(m.flat(), 0.6 * c.dhat()), 0.03 * c.dhat(), 2);
    c.energy(&x);
    (m, c, x)
}

#[test]
fn gradient_matches_central_differences() {
    let (m, mut c, x) = active_configuration();
    assert!(self_intersections(&m.faces, &x).is_empty());
    let mut g = vec![0.0; x.len()];
    let e = c.energy_grad(&x, &mut g);
    let st = c.stats();
    eprintln!("active configuration: {st:?}");
    assert!(e.is_finite() && e > 0.0);
    assert!(st.point_triangle >= 20 && st.edge_edge >= 20, "{st:?}");
    assert!(st.min_distance_over_a > 0.0);
    let gnorm = norm2(&g);
    let h = 1e-7 * c.a();
    let mut worst: f64 = 0.0;
    for i in 0..x.len() {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[i] += h;
        xm[i] -= h;
        let fd = (c.energy(&xp) - c.energy(&xm)) / (2.0 * h);
        worst = worst.max((fd - g[i]).abs());
    }
    eprintln!("max |fd - g| / |g| = {:.2e}", worst / gnorm);
    assert!(
        worst / gnorm <= 1e-6,
        "max |fd - g| / |g| = {}",
        worst / gnorm
    );
}

#[test]
fn edge_edge_gradient_through_the_mollifier() {
    // An octahedron (vertices 0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z) with k = 0, so that the
    // opposite edges 2-4 and 3-5 form a pair. Edge 2-4 is moved next to 3-5: in the parallel
    // plane x = dhat/2, crossing it at its midpoint at an angle inside (1e-2, 3e-2 rad) and
    // outside (0.2 rad) the mollifier's range (c < eps_x <=> angle < ~0.032 rad here).
    let mut m = crate::model::testutil::sphere(0);
    m.vertex_region.clear();
    m.face_region.clear();
    let t = Topology::new(&m).unwrap();
    let opts = ContactOptions {
        dhat_over_a: 0.2,
        kappa: 1.0,
        exclude_rings: 0,
        ..Default::default()
    };
    let mut c = Contact::new(&m, &t, opts).unwrap();
    let dhat = c.dhat();
    for angle in [1e-2, 3e-2, 0.2] {
        let mut x = m.flat().to_vec();
        let mid = [0.0, -0.5, -0.5];
        let (ca, sa) = (f64::cos(angle), f64::sin(angle));
        let rot = |p: [f64; 3]| {
            let q = sub(p, mid);
            [
                0.5 * dhat,
                ca * q[1] - sa * q[2] + mid[1],
                sa * q[1] + ca * q[2] + mid[2],
            ]
        };
        x[6..9].copy_from_slice(&rot([0.0, -1.0, 0.0]));
        x[12..15].copy_from_slice(&rot([0.0, 0.0, -1.0]));
        let x = perturbed(&x, 1e-3 * dhat, 7);
        let mut g = vec![0.0; x.len()];
        let e = c.energy_grad(&x, &mut g);
        assert!(e.is_finite() && e > 0.0);
        let ee = c
            .pairs()
            .iter()
            .find(|p| {
                let mut v = p.vertices;
                v.sort_unstable();
                p.kind == PairKind::EdgeEdge && v == [2, 3, 4, 5]
            })
            .copied();
        assert!(ee.is_some(), "no 2-4 / 3-5 pair: {:?}", c.pairs());
        let gnorm = norm2(&g);
        let h = 1e-8;
        let mut worst: f64 = 0.0;
        for i in 0..x.len() {
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[i] += h;
            xm[i] -= h;
            let fd = (c.energy(&xp) - c.energy(&xm)) / (2.0 * h);
            worst = worst.max((fd - g[i]).abs());
        }
        assert!(
            worst / gnorm <= 1e-6,
            "angle {angle}: max |fd - g| / |g| = {}",
            worst / gnorm
        );
    }
}

#[test]
fn energy_grows_without_bound_at_contact() {
    let (m, mut c, _) = active_configuration();
    let x = pancake(m.flat(), 0.6 * c.dhat());
    // The top pole vertex and the face below it.
    let top = (0..m.n_vertices())
        .max_by(|&i, &j| x[3 * i + 2].total_cmp(&x[3 * j + 2]))
        .unwrap() as u32;
    c.energy(&x);
    let pair = *c
        .pairs()
        .iter()
        .filter(|p| p.kind == PairKind::PointTriangle && p.vertices[0] == top)
        .min_by(|p, q| p.distance.total_cmp(&q.distance))
        .expect("the pole touches the other sheet");
    let f = [pair.vertices[1], pair.vertices[2], pair.vertices[3]];
    let p0 = load(&x, top);
    let (_, w, _) = point_triangle(p0, f.map(|v| load(&x, v)));
    let q: [f64; 3] =
        std::array::from_fn(|k| (0..3).map(|i| w[i] * x[3 * f[i] as usize + k]).sum::<f64>());
    let mut last = 0.0;
    for lambda in [1.0, 0.5, 0.1, 1e-2, 1e-4, 1e-8, 1e-12] {
        let mut y = x.clone();
        for k in 0..3 {
            y[3 * top as usize + k] = q[k] + lambda * (p0[k] - q[k]);
        }
        let e = c.energy(&y);
        assert!(
            e.is_finite() && e > last,
            "lambda {lambda}: {e} after {last}"
        );
        last = e;
    }
    // Exactly on a vertex of that face: the distance is exactly zero.
    let mut y = x.clone();
    for k in 0..3 {
        y[3 * top as usize + k] = x[3 * f[0] as usize + k];
    }
    let mut g = vec![0.0; y.len()];
    let e = c.energy_grad(&y, &mut g);
    assert!(!e.is_finite(), "{e}");
    assert_eq!(e, f64::INFINITY);
}

#[test]
fn rest_sphere_has_no_self_intersections_and_a_pushed_vertex_has() {
    for (m, _) in [
        build_sphere(60.0),
        crate::model::testutil::sphere_with_topology(3),
    ] {
        assert!(self_intersections(&m.faces, m.flat()).is_empty());
        let mut x = m.flat().to_vec();
        let top = (0..m.n_vertices())
            .max_by(|&i, &j| x[3 * i + 2].total_cmp(&x[3 * j + 2]))
            .unwrap();
        x[3 * top + 2] = -1.3;
        let hits = self_intersections(&m.faces, &x);
        assert!(!hits.is_empty());
        for (f, g) in hits {
            assert!(f < g);
            let (ff, gg) = (m.faces[f as usize], m.faces[g as usize]);
            assert!(!ff.iter().any(|v| gg.contains(v)));
            assert!(ff.contains(&(top as u32)) || gg.contains(&(top as u32)));
        }
    }
}

#[test]
fn hand_made_triangle_pairs() {
    let t1 = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let cases: Vec<(&str, [[f64; 3]; 3], bool)> = vec![
        (
            "crossing",
            [[0.2, 0.2, -1.0], [0.2, 0.2, 1.0], [1.0, 1.0, 0.5]],
            true,
        ),
        (
            "crossing edge through edge",
            [[0.5, -0.5, -0.5], [0.5, 0.5, 0.5], [0.5, -0.5, 0.5]],
            true,
        ),
        (
            "near miss above",
            [[0.2, 0.2, 1e-15], [0.2, 0.2, 1.0], [1.0, 1.0, 0.5]],
            false,
        ),
        (
            "near miss beside",
            [
                [0.5 + 1e-15, 0.5, -1.0],
                [0.5 + 1e-15, 0.5, 1.0],
                [2.0, 2.0, 0.0],
            ],
            false,
        ),
        (
            "vertex on the face",
            [[0.2, 0.2, 0.0], [0.2, 0.2, 1.0], [1.0, 1.0, 0.5]],
            true,
        ),
        (
            "vertex on the edge",
            [[0.5, 0.5, 0.0], [0.5, 0.5, 1.0], [1.0, 1.0, 0.5]],
            true,
        ),
        (
            "edge in the plane, crossing",
            [[0.2, -0.5, 0.0], [0.2, 0.5, 0.0], [0.2, 0.0, 1.0]],
            true,
        ),
        (
            "edge in the plane, outside",
            [[1.2, -0.5, 0.0], [1.2, 0.5, 0.0], [1.2, 0.0, 1.0]],
            false,
        ),
        (
            "coplanar overlapping",
            [[0.1, 0.1, 0.0], [2.0, 0.1, 0.0], [0.1, 2.0, 0.0]],
            true,
        ),
        (
            "coplanar contained",
            [[0.1, 0.1, 0.0], [0.2, 0.1, 0.0], [0.1, 0.2, 0.0]],
            true,
        ),
        (
            "coplanar touching at a vertex",
            [[0.5, 0.5, 0.0], [2.0, 0.5, 0.0], [0.5, 2.0, 0.0]],
            true,
        ),
        (
            "coplanar touching along an edge",
            [[0.25, 0.75, 0.0], [0.75, 0.25, 0.0], [1.0, 1.0, 0.0]],
            true,
        ),
        (
            "coplanar, a hair apart",
            [
                [0.5 + 1e-15, 0.5 + 1e-15, 0.0],
                [2.0, 0.5 + 1e-15, 0.0],
                [0.5 + 1e-15, 2.0, 0.0],
            ],
            false,
        ),
        (
            "parallel planes",
            [[0.0, 0.0, 1e-300], [1.0, 0.0, 1e-300], [0.0, 1.0, 1e-300]],
            false,
        ),
    ];
    for (name, t2, expect) in cases {
        assert_eq!(triangles_intersect(t1, t2), expect, "{name}");
        assert_eq!(triangles_intersect(t2, t1), expect, "{name} (swapped)");
        let r = [t2[1], t2[2], t2[0]];
        assert_eq!(triangles_intersect(t1, r), expect, "{name} (rotated)");
    }
    // A zero-area triangle crossing t1 and one beside it.
    let needle = [[0.2, 0.2, -1.0], [0.2, 0.2, 0.0], [0.2, 0.2, 1.0]];
    assert!(triangles_intersect(t1, needle) && triangles_intersect(needle, t1));
    let off = [[2.0, 0.2, -1.0], [2.0, 0.2, 0.0], [2.0, 0.2, 1.0]];
    assert!(!triangles_intersect(t1, off));
}

#[test]
fn intersection_test_agrees_with_distances_on_random_pairs() {
    let mut rng = Rng::new(17);
    let mut hits = 0;
    for _ in 0..3000 {
        let t1: [[f64; 3]; 3] =
            std::array::from_fn(|_| std::array::from_fn(|_| rng.range(-1.0, 1.0)));
        let t2: [[f64; 3]; 3] =
            std::array::from_fn(|_| std::array::from_fn(|_| rng.range(-1.0, 1.0) + 0.5));
        let mut d: f64 = f64::INFINITY;
        for (a, b) in [(&t1, &t2), (&t2, &t1)] {
            for p in a {
                d = d.min(point_triangle(*p, *b).0.sqrt());
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                let e = edge_edge(t1[i], t1[(i + 1) % 3], t2[j], t2[(j + 1) % 3]);
                d = d.min(e.0.sqrt());
            }
        }
        // An edge through the other triangle's interior (floating point, with a margin).
        let crossing = |margin: f64| {
            [(&t1, &t2), (&t2, &t1)]
                .iter()
                .any(|(a, b)| (0..3).any(|i| edge_through(a[i], a[(i + 1) % 3], b, margin)))
        };
        let hit = triangles_intersect(t1, t2);
        // Closest-point distances of vertices and edges do not see an edge passing through a
        // face, so that case is checked separately.
        if hit {
            hits += 1;
            assert!(
                d < 1e-12 || crossing(-1e-9),
                "reported intersection at distance {d}"
            );
        } else {
            assert!(d > 1e-14, "missed an intersection at distance {d}");
            assert!(!crossing(1e-9), "missed an edge through a face");
        }
    }
    assert!(hits > 300, "{hits}");
}

/// Floating-point test: does segment a-b cross the plane of t at a point inside t, with the
/// barycentric coordinates at least `margin` (negative: a tolerance)?
fn edge_through(a: [f64; 3], b: [f64; 3], t: &[[f64; 3]; 3], margin: f64) -> bool {
    let n = crate::mesh::cross(sub(t[1], t[0]), sub(t[2], t[0]));
    let (da, db) = (dot(n, sub(a, t[0])), dot(n, sub(b, t[0])));
    if da * db > 0.0 || da == db {
        return false;
    }
    let s = da / (da - db);
    let p: [f64; 3] = std::array::from_fn(|k| a[k] + s * (b[k] - a[k]));
    let area = dot(n, n);
    let w: Vec<f64> = (0..3)
        .map(|i| {
            let (u, v) = (t[(i + 1) % 3], t[(i + 2) % 3]);
            dot(n, crate::mesh::cross(sub(u, p), sub(v, p))) / area
        })
        .collect();
    w.iter().all(|&c| c >= margin)
}

#[test]
fn max_safe_step_never_allows_crossing() {
    let (m, t) = build_sphere(20.0);
    let mut c = Contact::new(&m, &t, ContactOptions::default()).unwrap();
    let gap = 2.0 * c.dhat();
    let x = pancake(m.flat(), gap);
    assert!(self_intersections(&m.faces, &x).is_empty());
    // Push the middle of the top sheet down by three gaps: the full step makes a dent that
    // crosses the bottom sheet.
    let d: Vec<f64> = x
        .chunks(3)
        .flat_map(|p| {
            let inner = p[2] > 0.0 && p[0] * p[0] + p[1] * p[1] < 0.25;
            [0.0, 0.0, if inner { -3.0 * gap } else { 0.0 }]
        })
        .collect();
    let at = |s: f64| -> Vec<f64> { x.iter().zip(&d).map(|(a, b)| a + s * b).collect() };
    assert!(!self_intersections(&m.faces, &at(1.0)).is_empty());
    let alpha = c.max_safe_step(&x, &d);
    eprintln!("pancake: alpha = {alpha}");
    assert!(alpha > 0.0 && alpha < 1.0 / 3.0, "{alpha}");
    let d0 = c.min_distance(&x, 4.0 * c.a());
    for k in 0..=20 {
        let y = at(alpha * k as f64 / 20.0);
        assert!(
            self_intersections(&m.faces, &y).is_empty(),
            "crossing at {k}/20"
        );
        let dk = c.min_distance(&y, 4.0 * c.a());
        assert!(
            dk >= 0.1 * d0 * 0.999,
            "gap {dk} below the guaranteed fraction of {d0}"
        );
    }
    // The certified step is not needlessly small: it reaches a good part of the way.
    assert!(alpha * 3.0 * gap > 0.5 * d0, "alpha {alpha}");
    // A rigid translation is always safe; a zero step too; and a huge step is capped by the
    // sweep limit (2 a).
    let tr: Vec<f64> = (0..x.len())
        .map(|i| if i % 3 == 0 { 0.5 * c.a() } else { 0.0 })
        .collect();
    assert_eq!(c.max_safe_step(&x, &tr), 1.0);
    assert_eq!(c.max_safe_step(&x, &vec![0.0; x.len()]), 1.0);
    let big: Vec<f64> = tr.iter().map(|v| v * 100.0).collect();
    assert!((c.max_safe_step(&x, &big) - 2.0 / 50.0).abs() < 1e-12);
    // Invalid input.
    assert_eq!(c.max_safe_step(&x, &d[1..]), 0.0);

    // A short step (0.2 a, inside the Verlet skin, so the candidate list is used) through a
    // thinner pancake.
    let gap = 0.5 * c.dhat();
    let x = pancake(m.flat(), gap);
    let d: Vec<f64> = x
        .chunks(3)
        .flat_map(|p| {
            let inner = p[2] > 0.0 && p[0] * p[0] + p[1] * p[1] < 0.25;
            [0.0, 0.0, if inner { -0.2 * c.a() } else { 0.0 }]
        })
        .collect();
    let at = |s: f64| -> Vec<f64> { x.iter().zip(&d).map(|(a, b)| a + s * b).collect() };
    assert!(!self_intersections(&m.faces, &at(1.0)).is_empty());
    let mut c = Contact::new(&m, &t, ContactOptions::default()).unwrap();
    c.energy(&x);
    let rebuilds = c.rebuilds();
    let alpha = c.max_safe_step(&x, &d);
    assert_eq!(c.rebuilds(), rebuilds, "the list should have been used");
    eprintln!("thin pancake, short step: alpha = {alpha}");
    assert!(alpha > 0.0 && alpha < 1.0, "{alpha}");
    let d0 = c.min_distance(&x, 4.0 * c.a());
    for k in 0..=20 {
        let y = at(alpha * k as f64 / 20.0);
        assert!(
            self_intersections(&m.faces, &y).is_empty(),
            "crossing at {k}/20"
        );
        assert!(c.min_distance(&y, 4.0 * c.a()) >= 0.1 * d0 * 0.999);
    }
}

#[test]
fn advance_reaches_the_gap_target() {
    // d(s) = 1 - 2 s: the gap 0.1 is reached at s = 0.45.
    let s = advance(1.0, 2.0, 0.1, |s| 1.0 - 2.0 * s);
    assert!((s - 0.45).abs() < 1e-12, "{s}");
    // A loose Lipschitz bound still converges from below.
    let s = advance(1.0, 20.0, 0.1, |s| (1.0 - 2.0 * s).abs());
    assert!(s <= 0.45 && s > 0.44, "{s}");
    assert_eq!(advance(1.0, 0.5, 0.1, |s| 1.0 - 0.5 * s), 1.0);
    assert_eq!(advance(0.0, 1.0, 0.1, |_| 0.0), 0.0);
}

#[test]
fn gauss_newton_diagonal_is_positive() {
    let (_, mut c, x) = active_configuration();
    let (mut m, _) = build_sphere(20.0);
    m.set_flat(&x);
    let t = Topology::new(&m).unwrap();
    let model = Model::new(
        &m,
        &t,
        Material {
            gamma: 10.0,
            f: 1.0,
        },
    )
    .unwrap();
    let mut h = model.hessian_pattern();
    h.clear();
    c.add_hessian_diagonal(&x, &mut h);
    let dense = h.to_dense();
    let n = h.n;
    let mut positive = 0;
    for i in 0..n {
        assert!(dense[i * n + i] >= 0.0);
        if dense[i * n + i] > 0.0 {
            positive += 1;
        }
        for j in 0..n {
            assert!(
                (dense[i * n + j] - dense[j * n + i]).abs()
                    <= 1e-12 * (1.0 + dense[i * n + j].abs())
            );
        }
    }
    assert!(positive > 20, "{positive}");
}

/// CPU time of this process (all threads) in seconds, from /proc/self/stat (Linux; NaN
/// elsewhere). Wall-clock time is distorted by other processes on a shared machine.
fn process_cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the parenthesised command name: utime and stime are fields 14 and 15.
    let rest = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<f64> = rest
        .split_whitespace()
        .skip(11)
        .take(2)
        .filter_map(|v| v.parse().ok())
        .collect();
    if f.len() == 2 {
        (f[0] + f[1]) / 100.0
    } else {
        f64::NAN
    }
}

/// (process CPU, wall) time per call of `f` in ms: calls are repeated for at least 0.3 s of
/// wall time and 20 calls (CPU time advances in 10 ms ticks); best of 3 such batches.
fn time_ms(mut f: impl FnMut()) -> (f64, f64) {
    let mut best = (f64::INFINITY, f64::INFINITY);
    for _ in 0..3 {
        let c0 = process_cpu_seconds();
        let w0 = std::time::Instant::now();
        let mut n = 0usize;
        while n < 20 || w0.elapsed().as_secs_f64() < 0.3 {
            f();
            n += 1;
        }
        let wall = w0.elapsed().as_secs_f64() * 1e3 / n as f64;
        let cpu = (process_cpu_seconds() - c0) * 1e3 / n as f64;
        best = (best.0.min(cpu), best.1.min(wall));
    }
    best
}

#[test]
#[ignore = "timing at the paper's resolution; run with --ignored --nocapture"]
fn timing_at_paper_resolution() {
    let (m, t) = build_sphere(592.4);
    let t0 = std::time::Instant::now();
    let mut c = Contact::new(&m, &t, ContactOptions::default()).unwrap();
    eprintln!(
        "{} vertices, a = {:.5}, build (incl. rest check) {:.1} ms wall, rest clearance {:.3} a",
        m.n_vertices(),
        c.a(),
        t0.elapsed().as_secs_f64() * 1e3,
        c.rest_clearance_over_a()
    );
    for k in [0, 1, 2] {
        let opts = ContactOptions {
            exclude_rings: k,
            dhat_over_a: 0.01,
            ..Default::default()
        };
        let ck = Contact::new(&m, &t, opts).unwrap();
        eprintln!(
            "  k = {k}: rest clearance {:.3} a",
            ck.rest_clearance_over_a()
        );
    }
    let x = perturbed(m.flat(), 0.05 * c.a(), 3);
    let mut g = vec![0.0; x.len()];
    // Elastic energy for comparison (serial).
    let model = Model::new(
        &m,
        &t,
        Material {
            gamma: 7000.0,
            f: 1.0,
        },
    )
    .unwrap();
    let mut ws = crate::model::Workspace::with_chunks(&model, 1);
    let el = time_ms(|| {
        model.energy_grad(&x, &mut g, &mut ws);
    });
    let eg = time_ms(|| {
        c.energy_grad(&x, &mut g);
    });
    let st = c.stats();
    for cell in [0.5, 0.75, 1.0, 1.5] {
        c.cell_factor = cell;
        let y = x.clone();
        let sc = time_ms(|| c.scan(&y, c.dhat()));
        let rb = time_ms(|| c.scan(&y, c.dhat() + 0.5 * c.a()));
        let rb1 = time_ms(|| c.scan(&y, c.dhat() + 1.0 * c.a()));
        eprintln!(
            "  cell {cell} (a + 2 range): scan within dhat {sc:.2?} ms, list rebuild with \
             skin 0.5 a {rb:.2?} ms, skin 1 a {rb1:.2?} ms (cpu, wall)"
        );
    }
    c.cell_factor = CELL_FACTOR;
    let d = perturbed(&vec![0.0; x.len()], 0.1 * c.a(), 4);
    let mut alpha = 0.0;
    let ss = time_ms(|| {
        alpha = c.max_safe_step(&x, &d);
    });
    let dl: Vec<f64> = d.iter().map(|v| v * 10.0).collect();
    let mut alpha_l = 0.0;
    let sl = time_ms(|| {
        alpha_l = c.max_safe_step(&x, &dl);
    });
    let si = time_ms(|| {
        assert!(self_intersections(&m.faces, &x).is_empty());
    });
    eprintln!(
        "(cpu, wall) ms: elastic energy_grad (serial) {el:.2?}; contact energy_grad {eg:.3?} \
         ({} candidates, {} active, {} rebuilds); max_safe_step |d| <= 0.17 a: {ss:.3?} \
         (alpha {alpha}), |d| <= 1.7 a (swept grid): {sl:.2?} (alpha {alpha_l}); \
         self_intersections {si:.2?}",
        st.candidates,
        st.point_triangle + st.edge_edge,
        c.rebuilds()
    );
}

/// Elastic energy plus springs pulling the north pole to (0, 0, -target) and the south pole to
/// (0, 0, +target), and springs holding the equatorial band (|z| < 0.2) at its rest positions
/// (no rigid flip): the poles are pulled through each other on the same axis, so without contact
/// the two dents cross.
struct PolePull<'m> {
    model: &'m Model,
    ws: crate::model::Workspace,
    poles: [usize; 2],
    k: f64,
    target: f64,
    anchors: Vec<(usize, [f64; 3])>,
}

impl crate::solve::Objective for PolePull<'_> {
    fn dim(&self) -> usize {
        self.model.dim()
    }

    fn value_grad(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
        let e = self.model.energy_grad(x, g, &mut self.ws).total();
        let mut pen = 0.0;
        for (p, goal) in self.poles.iter().zip([-self.target, self.target]) {
            for (c, goal) in [(0, 0.0), (1, 0.0), (2, goal)] {
                let d = x[3 * p + c] - goal;
                pen += 0.5 * self.k * d * d;
                g[3 * p + c] += self.k * d;
            }
        }
        for (v, rest) in &self.anchors {
            for c in 0..3 {
                let d = x[3 * v + c] - rest[c];
                pen += 0.5 * self.k * d * d;
                g[3 * v + c] += self.k * d;
            }
        }
        e + pen
    }
}

#[test]
fn minimization_with_contact_stays_free_of_intersections() {
    use crate::solve::cg_descent::cg_descent;
    use crate::solve::cg_descent::Options;
    let (m, t) = build_sphere(30.0);
    let model = Model::new(
        &m,
        &t,
        Material {
            gamma: 20.0,
            f: 1.0,
        },
    )
    .unwrap();
    let z = |i: usize| m.positions[i][2];
    let north = (0..m.n_vertices())
        .max_by(|&i, &j| z(i).total_cmp(&z(j)))
        .unwrap();
    let south = (0..m.n_vertices())
        .min_by(|&i, &j| z(i).total_cmp(&z(j)))
        .unwrap();
    let pull = || PolePull {
        model: &model,
        ws: crate::model::Workspace::with_chunks(&model, 1),
        poles: [north, south],
        k: 50.0,
        target: 0.5,
        anchors: (0..m.n_vertices())
            .filter(|&v| z(v).abs() < 0.2)
            .map(|v| (v, m.positions[v]))
            .collect(),
    };
    let opts = Options {
        max_iterations: 4000,
        gtol: 1e-6,
        ..Default::default()
    };
    // Without contact: the poles end up past each other and the shell intersects itself.
    let mut x_free = m.flat().to_vec();
    let rep = cg_descent(&mut pull(), &mut x_free, &opts);
    let hits = self_intersections(&m.faces, &x_free);
    eprintln!(
        "without contact: {:?} after {} iterations, poles at z = {:.3}, {:.3}; {} intersecting pairs",
        rep.stop,
        rep.iterations,
        x_free[3 * north + 2],
        x_free[3 * south + 2],
        hits.len()
    );
    assert!(
        x_free[3 * north + 2] < x_free[3 * south + 2],
        "the poles did not pass"
    );
    assert!(
        !hits.is_empty(),
        "expected self-intersections without contact"
    );
    // With contact (and the collision check in the line search): none.
    let mut contact = Contact::new(&m, &t, ContactOptions::default()).unwrap();
    let mut guarded = Guarded::new(pull(), &mut contact);
    let mut x = m.flat().to_vec();
    let rep = cg_descent(&mut guarded, &mut x, &opts);
    let rejected = guarded.rejected;
    let e_c = contact.energy(&x);
    let st = contact.stats();
    let hits = self_intersections(&m.faces, &x);
    eprintln!(
        "with contact: {:?} after {} iterations ({} evaluations, {} rejected by the check), \
         poles at z = {:.3}, {:.3}; contact energy {e_c:.3e}, {st:?}; {} intersecting pairs, \
         {} list rebuilds",
        rep.stop,
        rep.iterations,
        rep.evaluations,
        rejected,
        x[3 * north + 2],
        x[3 * south + 2],
        hits.len(),
        contact.rebuilds()
    );
    assert!(hits.is_empty(), "intersections with contact: {hits:?}");
    assert!(e_c.is_finite() && e_c > 0.0, "contact never engaged");
    assert!(
        x[3 * north + 2] < 0.5 && x[3 * south + 2] > -0.5,
        "the poles barely moved"
    );
}

#[test]
fn exactly_zero_early_in_a_pathway() {
    // The paper's Fig. 2 shell (tricolpate, A_ap/A0 = 1/3, Psi = inf, gamma = 7000, f = 0.01)
    // on a coarse mesh, dried to Delta V/V0 = 0.2 with the default solver: the contact term
    // must not act (MODEL-NOTES 8; at ~3000 vertices the first crossing is near 0.28-0.32).
    let (mut m, t) = build_sphere(60.0);
    let geometry = crate::aperture::colpus::Colpi::new(3, 1.0 / 3.0, f64::INFINITY).unwrap();
    crate::aperture::label(&mut m, &geometry);
    let model = Model::new(
        &m,
        &t,
        Material {
            gamma: 7000.0,
            f: 0.01,
        },
    )
    .unwrap();
    let opts = crate::pathway::PathwayOptions {
        dv: vec![0.0, 0.05, 0.1, 0.15, 0.2],
        ..Default::default()
    };
    let path = crate::pathway::run(&model, m.flat(), &opts, true, |_, _, _| {}).unwrap();
    let mut c = Contact::new(&m, &t, ContactOptions::default()).unwrap();
    for (step, x) in path.steps.iter().zip(&path.all_shapes) {
        let mut g = vec![0.0; x.len()];
        let e = c.energy_grad(x, &mut g);
        let clearance = c.min_distance(x, 3.0 * c.a()) / c.a();
        eprintln!(
            "dV/V0 = {:.2}: converged {}, contact energy {e}, clearance {clearance:.3} a",
            step.dv, step.report.converged
        );
        assert_eq!(e, 0.0, "dV/V0 = {}", step.dv);
        assert!(g.iter().all(|&v| v == 0.0));
        assert!(clearance > c.options().dhat_over_a);
        assert!(self_intersections(&m.faces, x).is_empty());
    }
    assert_eq!(path.all_shapes.len(), 5);
}
