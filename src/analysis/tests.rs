//! Tests on synthetic shapes: subdivided icosahedra on the sphere (regular, and jittered +
//! rotated so the mesh has no symmetry), labelled by the lune rule, deformed analytically.

use super::*;
use crate::mesh::{add, cross, dot, norm, scale, sub};
use crate::rng::Rng;
use std::collections::HashMap;

/// Subdivided icosahedron projected on the sphere of radius r: 10 4^level + 2 vertices.
fn icosphere(level: u32, r: f64) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut pos: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for p in pos.iter_mut() {
        *p = scale(*p, 1.0 / norm(*p));
    }
    for _ in 0..level {
        let mut cache: HashMap<(u32, u32), u32> = HashMap::new();
        let mut mid = |a: u32, b: u32, pos: &mut Vec<[f64; 3]>| -> u32 {
            let key = (a.min(b), a.max(b));
            *cache.entry(key).or_insert_with(|| {
                let m = add(pos[a as usize], pos[b as usize]);
                pos.push(scale(m, 1.0 / norm(m)));
                (pos.len() - 1) as u32
            })
        };
        let mut nf = Vec::with_capacity(faces.len() * 4);
        for f in &faces {
            let ab = mid(f[0], f[1], &mut pos);
            let bc = mid(f[1], f[2], &mut pos);
            let ca = mid(f[2], f[0], &mut pos);
            nf.push([f[0], ab, ca]);
            nf.push([f[1], bc, ab]);
            nf.push([f[2], ca, bc]);
            nf.push([ab, bc, ca]);
        }
        faces = nf;
    }
    // Orient outward.
    for f in faces.iter_mut() {
        let [a, b, c] = f.map(|i| pos[i as usize]);
        if dot(cross(sub(b, a), sub(c, a)), add(add(a, b), c)) < 0.0 {
            f.swap(1, 2);
        }
    }
    Mesh {
        positions: pos.iter().map(|p| scale(*p, r)).collect(),
        faces,
        ..Default::default()
    }
}

/// Rotation of p about the unit axis u by angle t (Rodrigues).
fn rotate(p: [f64; 3], u: [f64; 3], t: f64) -> [f64; 3] {
    let (s, c) = t.sin_cos();
    add(
        add(scale(p, c), scale(cross(u, p), s)),
        scale(u, dot(u, p) * (1.0 - c)),
    )
}

/// Jitter every vertex tangentially by up to `amp` mean edge lengths, project back on the
/// sphere, and rotate by a generic rotation: a mesh with no symmetry at all.
fn irregular(level: u32, r: f64, amp: f64, seed: u64) -> Mesh {
    let mut m = icosphere(level, r);
    let topo = Topology::new(&m).unwrap();
    let a = topo
        .edges
        .iter()
        .map(|e| mesh::dist(m.positions[e[0] as usize], m.positions[e[1] as usize]))
        .sum::<f64>()
        / topo.edges.len() as f64;
    let mut rng = Rng::new(seed);
    let axis = scale([1.0, 2.0, 3.0], 1.0 / 14f64.sqrt());
    for p in m.positions.iter_mut() {
        let d = [
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        ];
        let q = add(*p, scale(d, amp * a));
        let q = scale(q, r / norm(q));
        *p = rotate(q, axis, 0.7);
    }
    m
}

/// Lune rule: aperture where the azimuth within its sector is below phi_c (vertices by
/// position, faces by centroid).
fn label(m: &mut Mesh, layout: &ApertureLayout) {
    let inside = |p: [f64; 3]| {
        let ph = azimuth(p);
        ph - (ph / layout.alpha()).floor() * layout.alpha() < layout.phi_c
    };
    m.vertex_region = m
        .positions
        .iter()
        .map(|&p| {
            if inside(p) {
                Region::Aperture
            } else {
                Region::Exine
            }
        })
        .collect();
    m.face_region = (0..m.faces.len())
        .map(|f| {
            if inside(m.face_centroid(f)) {
                Region::Aperture
            } else {
                Region::Exine
            }
        })
        .collect();
}

fn tricolpate() -> ApertureLayout {
    ApertureLayout::colpi(3, 1.0 / 3.0).unwrap()
}

struct Case {
    mesh: Mesh,
    topo: Topology,
    an: Analyzer,
}

fn case(mesh: Mesh, layout: ApertureLayout) -> Case {
    let mut mesh = mesh;
    label(&mut mesh, &layout);
    let topo = Topology::new(&mesh).unwrap();
    let an = Analyzer::new(&mesh, &topo, layout).unwrap();
    Case { mesh, topo, an }
}

impl Case {
    fn deform(&self, f: impl Fn([f64; 3]) -> [f64; 3]) -> Vec<[f64; 3]> {
        self.mesh.positions.iter().map(|&p| f(p)).collect()
    }
    fn describe(&self, f: impl Fn([f64; 3]) -> [f64; 3]) -> Descriptors {
        self.an.describe(&self.deform(f)).unwrap()
    }
}

/// Point with the same direction as p at radius rho.
fn at_radius(p: [f64; 3], rho: f64) -> [f64; 3] {
    scale(p, rho / norm(p))
}

/// Inward Gaussian dent of depth `depth` R0 and angular width `sigma` around direction `u`.
fn dent(p: [f64; 3], r0: f64, u: [f64; 3], depth: f64, sigma: f64) -> [f64; 3] {
    let psi = (dot(p, u) / norm(p)).clamp(-1.0, 1.0).acos();
    at_radius(p, r0 * (1.0 - depth * (-(psi / sigma).powi(2)).exp()))
}

/// Unit vector at polar angle th, azimuth ph.
fn dir(th: f64, ph: f64) -> [f64; 3] {
    [th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()]
}

/// C_n-symmetric, mirror-symmetric wobble r = R0 (1 + eps sin^2 theta cos(n (phi - phi1))).
fn wobble(p: [f64; 3], r0: f64, n: usize, eps: f64, phi1: f64, twist: f64) -> [f64; 3] {
    let th = polar(p);
    let ph = azimuth(p);
    let arg = n as f64 * (ph - phi1) + twist * th.cos();
    at_radius(p, r0 * (1.0 + eps * th.sin().powi(2) * arg.cos()))
}

/// Fold the apertures in: azimuth u from the nearest aperture centre line is squeezed by
/// `squeeze` inside the half-width w = phi_c/2 + margin (the exine stretched to compensate, so
/// the map is continuous and C_n symmetric if applied to all apertures), and the squeezed region
/// is pushed in by depth (1 - (u/w)^2) sin^2 theta R0. `which` selects the apertures.
fn fold(
    p: [f64; 3],
    r0: f64,
    layout: &ApertureLayout,
    margin: f64,
    squeeze: f64,
    depth: f64,
    which: &[usize],
) -> [f64; 3] {
    let n = layout.n;
    let alpha = layout.alpha();
    let ph = azimuth(p);
    let th = polar(p);
    let kf = ((ph - 0.5 * layout.phi_c) / alpha).round();
    let k = (kf.rem_euclid(n as f64)) as usize % n;
    if !which.contains(&k) {
        return p;
    }
    let c = layout.centre(k);
    let u = wrap_pi(ph - c);
    let w = 0.5 * layout.phi_c + margin;
    let half = 0.5 * alpha;
    let (u2, push) = if u.abs() < w {
        (
            squeeze * u,
            depth * (1.0 - (u / w).powi(2)) * th.sin().powi(2),
        )
    } else {
        let sgn = u.signum();
        let a = u.abs();
        (
            sgn * (squeeze * w + (a - w) * (half - squeeze * w) / (half - w)),
            0.0,
        )
    };
    let rho = r0 * (1.0 - push);
    let ph2 = c + u2;
    let s = th.sin();
    [rho * s * ph2.cos(), rho * s * ph2.sin(), rho * th.cos()]
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// Every number the descriptors report is finite.
fn assert_all_finite(d: &Descriptors) {
    for (k, v) in d.flat() {
        if let Ok(x) = v.parse::<f64>() {
            assert!(x.is_finite(), "{k} = {v}");
        }
    }
    assert!(d.strain.values.iter().all(|x| x.is_finite()));
    assert!(d.curvature.h_r0.iter().all(|x| x.is_finite()));
    for l in &d.section.loops {
        assert!(l
            .points
            .iter()
            .all(|p| p[0].is_finite() && p[1].is_finite()));
    }
    for p in &d.band.points {
        assert!(p.x.is_finite() && p.y.is_finite() && p.dz.is_finite());
    }
    let s = serde_json::to_string(d).unwrap();
    assert!(!s.contains("NaN") && !s.contains("inf"));
}

// ------------------------------------------------------------------------------------------

#[test]
fn layout_sectors_and_centres() {
    let l = tricolpate();
    assert!(close(l.phi_c, 2.0 * PI / 9.0, 1e-15));
    assert!(close(l.phi_ap(), 2.0 * PI / 3.0, 1e-14));
    assert_eq!(l.sector([1.0, 0.0, 0.0]), 0);
    assert_eq!(l.sector(dir(1.0, 2.2)), 1);
    assert_eq!(l.sector(dir(1.0, -0.1)), 2);
    assert!(close(l.centre(1), 2.0 * PI / 3.0 + PI / 9.0, 1e-15));
    assert!(ApertureLayout::new(0, 1.0).is_err());
    assert!(ApertureLayout::new(3, 2.5).is_err());
    assert!(ApertureLayout::colpi(3, 1.5).is_err());
    let s = serde_json::to_string(&l).unwrap();
    assert_eq!(serde_json::from_str::<ApertureLayout>(&s).unwrap(), l);
    assert_eq!(
        serde_json::to_string(&Regime::Asymmetric).unwrap(),
        "\"asymmetric\""
    );
    assert_eq!(
        serde_json::from_str::<Regime>("\"closed\"").unwrap(),
        Regime::Closed
    );
}

#[test]
fn bbox_sphere_ellipsoid_and_drift() {
    let c = case(icosphere(4, 2.0), tricolpate());
    let d = c.an.describe(&c.mesh.positions).unwrap();
    let r0 = d.r0;
    assert!(close(r0, 2.0, 1e-12));
    for u in [d.bbox.u_x, d.bbox.u_y, d.bbox.u_z] {
        assert!(close(u / (2.0 * r0), 1.0, 0.005), "{u}");
    }
    assert!(close(d.bbox.eq_size, 1.0, 0.005) && close(d.bbox.z_size, 1.0, 0.005));
    assert!(close(d.bbox.elongation, 1.0, 0.01));
    assert!(d.dv_over_v0.abs() < 1e-14);
    let e = c.describe(|p| [0.8 * p[0], 0.9 * p[1], 1.3 * p[2]]);
    assert!(close(e.bbox.u_x / d.bbox.u_x, 0.8, 1e-12));
    assert!(close(e.bbox.u_y / d.bbox.u_y, 0.9, 1e-12));
    assert!(close(e.bbox.u_z / d.bbox.u_z, 1.3, 1e-12));
    assert!(close(e.bbox.elongation, 2.0 * 1.3 / 1.7, 0.01));
    assert!(close(e.dv_over_v0, 1.0 - 0.8 * 0.9 * 1.3, 1e-12));
    // A drifted copy: sizes, sections and symmetry unchanged.
    let t = [0.3, -0.2, 0.45];
    let f = c.describe(|p| add([0.8 * p[0], 0.9 * p[1], 1.3 * p[2]], t));
    assert!(close(f.bbox.u_x, e.bbox.u_x, 1e-12) && close(f.bbox.u_z, e.bbox.u_z, 1e-12));
    assert!(close(f.section.length, e.section.length, 1e-9));
    assert!(close(f.symmetry.cn, e.symmetry.cn, 1e-9));
    assert!(close(
        f.closure.apertures[1].min_gap_a.unwrap(),
        e.closure.apertures[1].min_gap_a.unwrap(),
        1e-9
    ));
    assert_eq!(f.band.points.len(), e.band.points.len());
}

#[test]
fn section_of_the_sphere() {
    let l = tricolpate();
    let c = case(irregular(4, 1.0, 0.25, 7), l);
    let d = c.an.describe(&c.mesh.positions).unwrap();
    let s = &d.section;
    assert_eq!(s.loops.len(), 1);
    let lp = &s.loops[0];
    assert!(lp.closed);
    assert_eq!(lp.points.first(), lp.points.last());
    assert_eq!(lp.points.len(), lp.region.len() + 1);
    // Polygonal section of an inscribed polyhedron: a little shorter than 2 pi R0.
    assert!(
        s.length_scaled < 1.0 && s.length_scaled > 0.99,
        "{}",
        s.length_scaled
    );
    // CCW seen from +z (positive shoelace area ~ pi R0^2).
    let area: f64 = lp
        .points
        .windows(2)
        .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
        .sum::<f64>()
        / 2.0;
    assert!(close(area / (PI * d.r0 * d.r0), 1.0, 0.02), "{area}");
    let frac = s.length_aperture / s.length;
    assert!(
        close(frac, l.phi_ap() / (2.0 * PI), 0.03),
        "aperture fraction {frac}"
    );
    assert!(
        close(s.aperture_length_scaled, 1.0, 0.1),
        "{}",
        s.aperture_length_scaled
    );
    assert!(close(
        s.aperture_length_scaled,
        s.aperture_length_scaled_rest,
        1e-12
    ));
    for (k, &lk) in s.aperture_lengths_scaled.iter().enumerate() {
        assert!(close(lk, 1.0, 0.25), "aperture {k}: {lk}");
    }
    let total: f64 = s.aperture_lengths.iter().sum();
    assert!(close(total, s.length_aperture, 1e-12));
    assert!(close(s.length_exine + s.length_aperture, s.length, 1e-12));
    // The paper's band: about 4 % of the vertices, both labels present.
    let b = &d.band;
    let fr = b.points.len() as f64 / c.mesh.positions.len() as f64;
    assert!(fr > 0.02 && fr < 0.07, "{fr}");
    assert!(b.n_aperture > 0 && b.n_exine > b.n_aperture);
    assert!(b.points.iter().all(|p| p.dz.abs() < 0.04 * d.r0));
    assert!(b
        .points
        .iter()
        .all(|p| (p.region == Region::Aperture) == p.aperture.is_some()));
}

#[test]
fn section_of_a_cup_has_an_outer_and_an_inner_loop() {
    // Push the upper hemisphere down through the centre into a bowl nested in the lower one:
    // the plane z = c_z (about -0.47 R0) cuts the outer wall and the bowl.
    let c = case(icosphere(4, 1.0), tricolpate());
    let d = c.describe(|p| {
        if p[2] <= 0.0 {
            p
        } else {
            let t = (p[2] / 0.2).min(1.0);
            let s = 1.0 - 0.1 * t * t * (3.0 - 2.0 * t);
            [s * p[0], s * p[1], -0.9 * p[2]]
        }
    });
    let loops = &d.section.loops;
    assert_eq!(loops.len(), 2);
    assert!(loops.iter().all(|l| l.closed));
    let signed = |l: &SectionLoop| {
        l.points
            .windows(2)
            .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
            .sum::<f64>()
            / 2.0
    };
    let mut areas: Vec<f64> = loops.iter().map(signed).collect();
    areas.sort_by(f64::total_cmp);
    // Outer wall counter-clockwise, the bowl (normals facing the axis) clockwise.
    assert!(
        areas[0] < 0.0 && areas[1] > 0.0 && areas[1] > -areas[0],
        "{areas:?}"
    );
    assert!(d.symmetry.multi_hit_fraction > 0.3);
}

#[test]
fn strain_at_rest_and_under_scaling() {
    let c = case(irregular(3, 1.0, 0.25, 3), tricolpate());
    let d = c.an.describe(&c.mesh.positions).unwrap();
    assert_eq!(d.strain.values.len(), c.topo.edges.len());
    assert!(d.strain.values.iter().all(|s| s.abs() < 1e-14));
    let s = 0.93;
    let e = c.describe(|p| scale(p, s));
    assert!(e.strain.values.iter().all(|x| close(*x, s - 1.0, 1e-12)));
    assert!(
        close(e.strain.min.strain, s - 1.0, 1e-12) && close(e.strain.max.strain, s - 1.0, 1e-12)
    );
    assert!(close(e.strain.rms, 1.0 - s, 1e-12));
    // Stretch along z only: the extreme edges are the most vertical ones, which sit far from
    // the poles; the least stretched ones (horizontal) near the equator or the poles.
    let f = c.describe(|p| [p[0], p[1], 1.2 * p[2]]);
    assert!(f.strain.max.strain > 0.15 && f.strain.max.strain <= 0.2 + 1e-12);
    assert!(!f.strain.max.near_pole);
    assert!(f.strain.min.strain >= -1e-12 && f.strain.min.strain < 0.02);
    assert!(
        f.strain.aperture_max.is_some()
            && f.strain.exine_max.is_some()
            && f.strain.mixed_max.is_some()
    );
    assert_eq!(f.strain.max.kind, c.an.edge_kind[f.strain.max.edge]);
}

#[test]
fn curvature_of_the_sphere_and_of_a_dent() {
    let c = case(icosphere(4, 1.5), tricolpate());
    let d = c.an.describe(&c.mesh.positions).unwrap();
    let h = &d.curvature;
    assert_eq!(h.degenerate_faces + h.degenerate_vertices, 0);
    assert!(
        h.h_r0.iter().all(|&x| close(x, 1.0, 0.03)),
        "min {} max {}",
        h.min,
        h.max
    );
    assert!(close(h.mean, 1.0, 0.01), "{}", h.mean);
    assert!(h.exine_concave_fraction == 0.0);
    // Irregular mesh: pointwise noisier, mean still close.
    let ci = case(irregular(4, 1.0, 0.25, 11), tricolpate());
    let di = ci.an.describe(&ci.mesh.positions).unwrap();
    assert!(close(di.curvature.mean, 1.0, 0.02), "{}", di.curvature.mean);
    assert!(
        di.curvature.min > 0.7 && di.curvature.max < 1.3,
        "{} {}",
        di.curvature.min,
        di.curvature.max
    );
    // Scaling by s gives 1/s.
    let e = c.describe(|p| scale(p, 2.0));
    assert!(close(e.curvature.mean, 0.5, 0.005));
    // Inward dent: negative at its centre, positive far away.
    let u = dir(1.2, 0.4);
    let f = c.describe(|p| dent(p, 1.5, u, 0.25, 0.3));
    let centre = (0..c.mesh.positions.len())
        .max_by(|&i, &j| dot(c.mesh.positions[i], u).total_cmp(&dot(c.mesh.positions[j], u)))
        .unwrap();
    assert!(
        f.curvature.h_r0[centre] < -2.0,
        "{}",
        f.curvature.h_r0[centre]
    );
    assert!(f.curvature.min < -2.0);
    let far = (0..c.mesh.positions.len())
        .min_by(|&i, &j| dot(c.mesh.positions[i], u).total_cmp(&dot(c.mesh.positions[j], u)))
        .unwrap();
    assert!(close(f.curvature.h_r0[far], 1.0, 0.05));
}

#[test]
fn symmetry_floor_symmetric_deformations_and_a_dent() {
    let l = tricolpate();
    let c = case(irregular(4, 1.0, 0.3, 5), l);
    let rest = c.an.describe(&c.mesh.positions).unwrap();
    let floor = rest.symmetry.cn;
    let floor_m = rest.symmetry.mirror;
    eprintln!(
        "noise floor (level 4 jittered, (R0/a)^2 = {:.0}): cn {:.2e} (outer {:.2e} inner {:.2e}) mirror {:.2e} cn_section {:.2e}",
        (1.0 / c.an.a()).powi(2),
        floor,
        rest.symmetry.cn_outer,
        rest.symmetry.cn_inner,
        floor_m,
        rest.symmetry.cn_section
    );
    assert!(floor > 0.0 && floor < 2e-3, "{floor}");
    assert_eq!(rest.symmetry.rays_missed, 0);
    assert_eq!(rest.symmetry.multi_hit_fraction, 0.0);
    // C3-symmetric wobble with mirror planes through the aperture centres.
    let w = c.describe(|p| wobble(p, 1.0, 3, 0.12, l.centre(0), 0.0));
    // The same wobble twisted: still C3, no mirror plane.
    let t = c.describe(|p| wobble(p, 1.0, 3, 0.12, l.centre(0), 2.0));
    // Symmetric infolding of all apertures and a z stretch.
    let f = c.describe(|p| {
        let q = fold(p, 1.0, &l, 0.05, 0.6, 0.3, &[0, 1, 2]);
        [q[0], q[1], 1.2 * q[2]]
    });
    // A dent breaking the symmetry, and a C2 wobble.
    let dn = c.describe(|p| dent(p, 1.0, dir(1.3, 1.1), 0.1, 0.3));
    let c2 = c.describe(|p| wobble(p, 1.0, 2, 0.05, 0.0, 0.0));
    for (name, d) in [
        ("wobble", &w),
        ("twisted", &t),
        ("fold", &f),
        ("dent", &dn),
        ("c2", &c2),
    ] {
        eprintln!(
            "{name:8}: cn {:.2e} ({:.1}x floor) mirror {:.2e} at {:.3} rad, cn_section {:.2e}, multi-hit {:.3}",
            d.symmetry.cn,
            d.symmetry.cn / floor,
            d.symmetry.mirror,
            d.symmetry.mirror_angle,
            d.symmetry.cn_section,
            d.symmetry.multi_hit_fraction
        );
    }
    // Smooth symmetric deformations stay at the floor.
    for d in [&w, &t] {
        assert!(d.symmetry.cn < 2.0 * floor, "{}", d.symmetry.cn);
        assert!(d.symmetry.cn_section < 2.0 * rest.symmetry.cn_section);
    }
    assert!(w.symmetry.mirror < 2.0 * floor_m);
    // The fold has kinks at the rims, polygonised differently in each aperture: its level is
    // a few times the rest floor (the floor of folded shapes), still far below a real break.
    assert!(f.symmetry.cn < 10.0 * floor, "{}", f.symmetry.cn);
    assert!(f.symmetry.mirror < 10.0 * floor_m);
    assert!(f.symmetry.cn < 0.2 * CN_NEARLY_SYMMETRIC);
    assert!(t.symmetry.mirror > 10.0 * floor_m, "{}", t.symmetry.mirror);
    // The best plane of the aligned wobble runs through an aperture centre or between two.
    let period = PI / 3.0;
    let off = (w.symmetry.mirror_angle - l.centre(0)).rem_euclid(period);
    assert!(off.min(period - off) < 0.01, "{}", w.symmetry.mirror_angle);
    // A dent of 0.1 R0 on one side is clearly above the floor, and above the fold's level.
    assert!(dn.symmetry.cn > 10.0 * floor, "{}", dn.symmetry.cn);
    assert!(dn.symmetry.cn > 3.0 * f.symmetry.cn);
    assert!(dn.symmetry.cn_section > 5.0 * rest.symmetry.cn_section);
    assert!(c2.symmetry.cn > 10.0 * floor);
    assert!(c2.symmetry.mirror < 2.0 * floor_m);
    // A pathway through these shapes, with the floor taken from the symmetric folded shape:
    // broken between the fold and the deep dent.
    let deep = c.describe(|p| dent(p, 1.0, dir(1.3, 1.1), 0.3, 0.3));
    let dv = [0.0, 0.1, 0.2, 0.3];
    let cn = [floor, w.symmetry.cn, f.symmetry.cn, deep.symmetry.cn];
    let b = symmetry_breaking(&dv, &cn, f.symmetry.cn).unwrap();
    assert!(b > 0.2 && b < 0.3, "{b}");
    // With the rest floor alone, the fold itself would count as broken.
    let b = symmetry_breaking(&dv, &cn, floor).unwrap();
    assert!(b > 0.1 && b <= 0.2, "{b}");
}

#[test]
fn symmetry_breaking_interpolates() {
    let dv = [0.0, 0.1, 0.2, 0.3, 0.4];
    let cn = [1e-3, 1.2e-3, 2e-3, 7e-3, 0.05];
    // threshold 5e-3: between 0.2 (2e-3) and 0.3 (7e-3) at 0.2 + 0.1 * 3/5.
    let b = symmetry_breaking(&dv, &cn, 1e-3).unwrap();
    assert!(close(b, 0.26, 1e-12), "{b}");
    assert_eq!(symmetry_breaking(&dv, &cn, 0.02), None);
    assert_eq!(symmetry_breaking(&dv, &[0.1; 5], 1e-3), Some(0.0));
    // A tiny or invalid floor is raised to MIN_NOISE_FLOOR.
    let b = symmetry_breaking(&[0.0, 1.0], &[0.0, 1e-3], 0.0).unwrap();
    assert!(close(
        b,
        SYMMETRY_BREAK_FACTOR * MIN_NOISE_FLOOR / 1e-3,
        1e-12
    ));
    assert!(symmetry_breaking(&[0.0, 1.0], &[f64::NAN, 1.0], f64::NAN).is_some());
    assert_eq!(symmetry_breaking(&[], &[], 1e-3), None);
}

#[test]
fn closure_open_sphere_and_pinched_apertures() {
    let l = tricolpate();
    let c = case(irregular(4, 1.0, 0.25, 9), l);
    let a = c.an.a();
    let rest = c.an.describe(&c.mesh.positions).unwrap();
    for ap in &rest.closure.apertures {
        // Rims a mouth R0 phi_c apart (minus the jagged labels).
        let g = ap.min_gap_a.unwrap();
        assert!(g > 0.7 * l.phi_c / a && g < 1.1 * l.phi_c / a, "{g}");
        assert!(!ap.closed && !ap.crossed && ap.zipped_fraction == 0.0);
        assert!(ap.band_left >= 3 && ap.band_right >= 3, "{ap:?}");
        assert!(ap.rim_left > ap.band_left && ap.rim_right > ap.band_right);
    }
    assert_eq!(rest.closure.n_closed, 0);
    let margin = 1.5 * a;
    let pinched =
        |which: &'static [usize]| c.describe(move |p| fold(p, 1.0, &l, margin, 0.02, 0.3, which));
    let all = pinched(&[0, 1, 2]);
    for ap in &all.closure.apertures {
        let g = ap.min_gap_a.unwrap();
        eprintln!(
            "pinched aperture {}: gap {g:.3} a, zipped {:.2}",
            ap.k, ap.zipped_fraction
        );
        assert!(g < 0.8, "{g}");
        assert!(ap.closed && !ap.crossed);
        assert!(ap.zipped_fraction > 0.8);
    }
    assert!(all.closure.all_closed);
    let one = pinched(&[1]);
    assert_eq!(one.closure.n_closed, 1);
    assert!(one.closure.apertures[1].closed && !one.closure.apertures[0].closed);
    // Rims pushed past each other (negative squeeze): crossed counts as closed.
    let through = c.describe(|p| fold(p, 1.0, &l, margin, -0.3, 0.3, &[2]));
    let ap = &through.closure.apertures[2];
    assert!(ap.crossed && ap.closed);
}

#[test]
fn classification_of_synthetic_shapes() {
    let l = tricolpate();
    let c = case(irregular(4, 1.0, 0.25, 13), l);
    let a = c.an.a();
    let rest = c.an.describe(&c.mesh.positions).unwrap();
    let floor = rest.symmetry.cn;
    let margin = 1.5 * a;
    let closed = c.describe(|p| fold(p, 1.0, &l, margin, 0.02, 0.3, &[0, 1, 2]));
    let open = c.describe(|p| fold(p, 1.0, &l, margin, 0.7, 0.3, &[0, 1, 2]));
    let one = c.describe(|p| fold(p, 1.0, &l, margin, 0.02, 0.3, &[0]));
    let dent1 = c.describe(|p| dent(p, 1.0, dir(1.4, l.centre(0) + PI / 3.0), 0.3, 0.3));
    // Three symmetric exine dents: C3 kept, but the exine sinks.
    let dents3 = c.describe(|p| {
        let mut q = p;
        for k in 0..3 {
            q = dent(q, norm(q), dir(PI / 2.0, l.centre(k) + PI / 3.0), 0.3, 0.3);
        }
        q
    });
    for (name, d) in [
        ("rest", &rest),
        ("closed", &closed),
        ("open", &open),
        ("one", &one),
        ("dent1", &dent1),
        ("dents3", &dents3),
    ] {
        eprintln!(
            "{name:7}: cn {:.2e} mirror {:.2e} closed {} exine concave {:.3} -> {}",
            d.symmetry.cn,
            d.symmetry.mirror,
            d.closure.n_closed,
            d.curvature.exine_concave_fraction,
            classify(d, floor)
        );
    }
    assert_eq!(classify(&rest, floor), Regime::Open);
    assert_eq!(classify(&open, floor), Regime::Open);
    assert_eq!(classify(&closed, floor), Regime::Closed);
    assert_eq!(classify(&one, floor), Regime::Asymmetric);
    assert_eq!(classify(&dent1, floor), Regime::Asymmetric);
    let why = classify_explained(&dent1, floor);
    assert!(why.exine_deformed && !why.symmetric && why.n_closed == 0);
    let why = classify_explained(&one, floor);
    assert!(why.symmetric && !why.exine_deformed && why.n_closed == 1 && why.n == 3);
    assert!(dents3.symmetry.cn < CN_NEARLY_SYMMETRIC);
    assert!(dents3.curvature.exine_concave_fraction > EXINE_CONCAVE_MAX_FRACTION);
    assert_eq!(classify(&dents3, floor), Regime::Asymmetric);
    assert!(open.curvature.exine_concave_fraction < 0.01);
    assert!(closed.curvature.exine_concave_fraction < 0.01);
}

#[test]
fn degenerate_shapes_give_finite_numbers() {
    let c = case(irregular(3, 1.0, 0.25, 2), tricolpate());
    // Collapse an edge (two faces of zero area) and put a vertex on its opposite edge.
    let mut x = c.mesh.positions.clone();
    let [i, j, _] = c.mesh.faces[0];
    x[j as usize] = x[i as usize];
    let [p, q, r] = c.mesh.faces[40];
    x[r as usize] = scale(add(x[p as usize], x[q as usize]), 0.5);
    let d = c.an.describe(&x).unwrap();
    assert!(
        d.curvature.degenerate_faces >= 3,
        "{}",
        d.curvature.degenerate_faces
    );
    assert!(close(d.strain.min.strain, -1.0, 1e-12));
    assert_all_finite(&d);
    // Flattened onto the equatorial plane: zero volume, every face doubled over.
    let flat = c.describe(|p| [p[0], p[1], 0.0]);
    assert!(close(flat.dv_over_v0, 1.0, 1e-12));
    assert_all_finite(&flat);
    // Everything on one point.
    let point = c.describe(|_| [0.1, 0.2, 0.3]);
    assert_all_finite(&point);
    // Inside out.
    let inv = c.describe(|p| scale(p, -1.0));
    assert_all_finite(&inv);
    // Errors, not panics, for bad input.
    assert!(c.an.describe(&x[1..]).is_err());
    let mut bad = x.clone();
    bad[3][1] = f64::NAN;
    assert!(c.an.describe(&bad).is_err());
}

#[test]
fn flat_form_and_json() {
    let c = case(icosphere(3, 1.0), tricolpate());
    let d = c.an.describe(&c.mesh.positions).unwrap();
    let h = d.csv_header();
    let r = d.csv_record();
    assert_eq!(h.len(), r.len());
    for col in [
        "dv_over_v0",
        "eq_size",
        "z_size",
        "elongation",
        "cn",
        "ap2_gap_a",
        "aperture_length_scaled",
    ] {
        assert!(h.iter().any(|x| x == col), "{col}");
    }
    let mut w = csv::Writer::from_writer(vec![]);
    w.write_record(&h).unwrap();
    w.write_record(&r).unwrap();
    let bytes = w.into_inner().unwrap();
    assert!(String::from_utf8(bytes).unwrap().lines().count() == 2);
    // Round-trip precision.
    let i = h.iter().position(|x| x == "eq_size").unwrap();
    assert_eq!(r[i].parse::<f64>().unwrap(), d.bbox.eq_size);
    // JSON: written in shortest round-trip form; serde_json's default parser may be 1 ulp off
    // (its exact parser needs the float_roundtrip feature), so compare with a tolerance.
    let s = serde_json::to_string(&d).unwrap();
    let back: Descriptors = serde_json::from_str(&s).unwrap();
    assert_eq!(back.strain.values.len(), d.strain.values.len());
    assert_eq!(back.section.loops.len(), d.section.loops.len());
    assert_eq!(back.closure.apertures.len(), d.closure.apertures.len());
    assert_eq!(
        back.closure.apertures[1].closest,
        d.closure.apertures[1].closest
    );
    assert!(close(back.bbox.eq_size, d.bbox.eq_size, 1e-15));
    assert!(close(back.symmetry.cn, d.symmetry.cn, 1e-18));
    let v: serde_json::Value = serde_json::from_str(&s).unwrap();
    let kind = v["strain"]["min"]["kind"].as_str().unwrap();
    assert!(["exine", "aperture", "mixed"].contains(&kind), "{kind}");
    assert_eq!(
        v["band"]["points"][0]["region"]
            .as_str()
            .map(|s| s.len() > 4),
        Some(true)
    );
    assert!(v["closure"]["apertures"][0]["min_gap_a"].is_number());
    // A mesh without face labels falls back to vertex majorities.
    let mut m = c.mesh.clone();
    m.face_region.clear();
    let an = Analyzer::new(&m, &c.topo, tricolpate()).unwrap();
    let d2 = an.describe(&m.positions).unwrap();
    assert!(close(
        d2.section.aperture_length_scaled,
        d.section.aperture_length_scaled,
        0.3
    ));
}

#[test]
fn timing_at_paper_resolution() {
    // Level 5: 10242 vertices (the paper's mesh has 8597).
    let l = tricolpate();
    let c = case(irregular(5, 1.0, 0.25, 21), l);
    let x = c.deform(|p| fold(p, 1.0, &l, 0.05, 0.5, 0.3, &[0, 1, 2]));
    let t0 = std::time::Instant::now();
    let reps = 3;
    for _ in 0..reps {
        let d = c.an.describe(&x).unwrap();
        assert!(d.symmetry.cn.is_finite());
    }
    let per = t0.elapsed().as_secs_f64() / reps as f64;
    let rest = c.an.describe(&c.mesh.positions).unwrap();
    eprintln!(
        "noise floor at (R0/a)^2 = {:.0}: cn {:.2e}, mirror {:.2e}, cn_section {:.2e}",
        (1.0 / c.an.a()).powi(2),
        rest.symmetry.cn,
        rest.symmetry.mirror,
        rest.symmetry.cn_section
    );
    let t1 = std::time::Instant::now();
    let _ = Analyzer::new(&c.mesh, &c.topo, l).unwrap();
    let setup = t1.elapsed().as_secs_f64();
    eprintln!(
        "describe: {:.1} ms per shape at {} vertices (analyzer setup {:.1} ms)",
        per * 1e3,
        c.mesh.positions.len(),
        setup * 1e3
    );
    let time = |f: &dyn Fn()| {
        let t = std::time::Instant::now();
        for _ in 0..reps {
            f();
        }
        t.elapsed().as_secs_f64() * 1e3 / reps as f64
    };
    let cen = centroid(&x);
    let sec = section::plane_section(&c.an, &x, cen);
    eprintln!(
        "  parts (ms): section {:.2}, strain {:.2}, curvature {:.2}, symmetry {:.2}, closure {:.2}",
        time(&|| {
            std::hint::black_box(section::plane_section(&c.an, &x, cen));
        }),
        time(&|| {
            std::hint::black_box(strain::strain(&c.an, &x));
        }),
        time(&|| {
            std::hint::black_box(curvature::curvature(&c.an, &x));
        }),
        time(&|| {
            std::hint::black_box(symmetry::symmetry(&c.an, &x, cen, &sec));
        }),
        time(&|| {
            std::hint::black_box(closure::closure(&c.an, &x, cen));
        }),
    );
    let mut d = c.an.describe(&x).unwrap();
    let full = serde_json::to_string(&d).unwrap().len();
    d.drop_per_element_data();
    let small = serde_json::to_string(&d).unwrap().len();
    eprintln!("JSON: {full} bytes, {small} without per-element data");
    assert!(small < full / 20);
    assert!(per < 1.0, "{per} s");
}

#[test]
fn a_rigidly_turned_shape_is_described_as_the_shape_itself() {
    // A rigid rotation costs no energy, so a solver may hand back a folded shell turned by
    // several degrees (a jittered restart did, by 10.6 degrees); the descriptors must not see it.
    let l = tricolpate();
    let c = case(irregular(4, 1.0, 0.25, 13), l);
    let margin = 1.5 * c.an.a();
    // Folded and stretched along z, so that a tilt shows in the bounding box.
    let folded = |p| {
        let q = fold(p, 1.0, &l, margin, 0.7, 0.3, &[0, 1, 2]);
        [q[0], q[1], 1.3 * q[2]]
    };
    let straight = c.describe(folded);
    let axis = scale([0.87, -0.49, 0.01], 1.0 / norm([0.87, -0.49, 0.01]));
    let turned = c.describe(|p| {
        add(
            rotate(folded(p), axis, 10.6_f64.to_radians()),
            [0.2, -0.1, 0.3],
        )
    });
    for (name, a, b) in [
        ("u_x", straight.bbox.u_x, turned.bbox.u_x),
        ("u_y", straight.bbox.u_y, turned.bbox.u_y),
        ("u_z", straight.bbox.u_z, turned.bbox.u_z),
        (
            "section length",
            straight.section.length,
            turned.section.length,
        ),
        (
            "aperture length",
            straight.section.aperture_length_scaled,
            turned.section.aperture_length_scaled,
        ),
        ("cn", straight.symmetry.cn, turned.symmetry.cn),
        ("mirror", straight.symmetry.mirror, turned.symmetry.mirror),
        (
            "band points",
            straight.band.points.len() as f64,
            turned.band.points.len() as f64,
        ),
    ] {
        assert!(
            (a - b).abs() <= 1e-9 * a.abs().max(1e-3),
            "{name}: {a} turned {b}"
        );
    }
    let floor = c.an.describe(&c.mesh.positions).unwrap().symmetry.cn;
    assert_eq!(classify(&straight, floor), classify(&turned, floor));
    // The frame is the rest mesh's: the turned shape comes back onto the straight one (each
    // keeps its own centroid, so they are compared about their centroids).
    let back =
        c.an.to_rest_frame(&c.deform(|p| rotate(folded(p), axis, 0.3)));
    let direct = c.an.to_rest_frame(&c.deform(folded));
    let (cb, cd) = (centroid(&back), centroid(&direct));
    let worst = back
        .iter()
        .zip(&direct)
        .map(|(p, q)| norm(sub(sub(*p, cb), sub(*q, cd))))
        .fold(0.0, f64::max);
    assert!(worst < 1e-12, "turned back to within {worst}");
    // Without the fit the tilt would move the measures: the test has teeth.
    let tilted: Vec<[f64; 3]> = c.deform(|p| rotate(folded(p), axis, 10.6_f64.to_radians()));
    let raw = bounding_box(&tilted, c.an.r0());
    assert!((raw.u_z - straight.bbox.u_z).abs() > 1e-3 * straight.bbox.u_z);
}
