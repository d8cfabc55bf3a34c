//! Equatorial cross-sections: the paper's ring of vertices and the exact plane section.

use super::{Analyzer, BandPoint, BandSection, Section, SectionLoop, BAND_HALF_WIDTH_R0};
use crate::mesh::Region;

/// The vertices with |z - c_z| < 0.04 R0, relative to the centroid `c`.
pub(super) fn band(an: &Analyzer, x: &[[f64; 3]], c: [f64; 3]) -> BandSection {
    let half_width = BAND_HALF_WIDTH_R0 * an.r0;
    let mut points = Vec::new();
    let (mut n_aperture, mut n_exine) = (0, 0);
    for (v, p) in x.iter().enumerate() {
        let dz = p[2] - c[2];
        if dz.abs() < half_width {
            let region = an.vertex_region[v];
            match region {
                Region::Aperture => n_aperture += 1,
                Region::Exine => n_exine += 1,
            }
            points.push(BandPoint {
                vertex: v as u32,
                x: p[0] - c[0],
                y: p[1] - c[1],
                dz,
                region,
                aperture: an.vertex_aperture[v],
            });
        }
    }
    BandSection {
        z_c: c[2],
        half_width,
        points,
        n_aperture,
        n_exine,
    }
}

/// Exact intersection of the surface with the plane z = c_z, chained into loops.
///
/// A vertex is "above" when z - c_z >= 0 (so a vertex on the plane is perturbed upward): an edge
/// crosses when its ends differ, at the point where z = c_z on it; a face with two crossing edges
/// holds one segment, from its "down" edge (above -> below in the face's CCW order) to its "up"
/// edge. The up edge of one face is the down edge of its neighbour, which chains the segments.
pub(super) fn plane_section(an: &Analyzer, x: &[[f64; 3]], c: [f64; 3]) -> Section {
    let zc = c[2];
    let n_edges = an.edges.len();
    let above = |v: u32| x[v as usize][2] - zc >= 0.0;
    // Crossing point of edge e (relative to the centroid), computed on demand.
    let point = |e: u32| -> [f64; 2] {
        let [i, j] = an.edges[e as usize];
        let (p, q) = (x[i as usize], x[j as usize]);
        let (di, dj) = (p[2] - zc, q[2] - zc);
        // The ends are on opposite sides, so di - dj != 0.
        let t = (di / (di - dj)).clamp(0.0, 1.0);
        [
            p[0] + t * (q[0] - p[0]) - c[0],
            p[1] + t * (q[1] - p[1]) - c[1],
        ]
    };
    // For each crossed face: (down edge, up edge). start_of[e] = face whose down edge is e.
    const NONE: u32 = u32::MAX;
    let mut start_of = vec![NONE; n_edges];
    let mut seg: Vec<(u32, [u32; 2])> = Vec::new();
    for (f, face) in an.faces.iter().enumerate() {
        let s = face.map(above);
        if s[0] == s[1] && s[1] == s[2] {
            continue;
        }
        let (mut down, mut up) = (NONE, NONE);
        for k in 0..3 {
            let (a, b) = (s[k], s[(k + 1) % 3]);
            if a && !b {
                down = an.face_edges[f][k];
            } else if !a && b {
                up = an.face_edges[f][k];
            }
        }
        if down != NONE && up != NONE {
            start_of[down as usize] = seg.len() as u32;
            seg.push((f as u32, [down, up]));
        }
    }
    let mut visited = vec![false; seg.len()];
    let mut loops = Vec::new();
    let nap = an.layout.n;
    let mut aperture_lengths = vec![0.0; nap];
    let (mut length, mut length_exine, mut length_aperture) = (0.0, 0.0, 0.0);
    for s0 in 0..seg.len() {
        if visited[s0] {
            continue;
        }
        let mut points = Vec::new();
        let mut region = Vec::new();
        let mut aperture = Vec::new();
        let mut cur = s0;
        let mut closed = false;
        loop {
            visited[cur] = true;
            let (f, [down, up]) = seg[cur];
            points.push(point(down));
            region.push(an.face_region[f as usize]);
            aperture.push(an.face_aperture[f as usize]);
            let next = start_of[up as usize];
            if next == NONE {
                points.push(point(up));
                break;
            }
            if next as usize == s0 {
                points.push(point(up));
                closed = true;
                break;
            }
            if visited[next as usize] {
                points.push(point(up));
                break;
            }
            cur = next as usize;
        }
        let mut loop_len = 0.0;
        for (i, w) in points.windows(2).enumerate() {
            let l = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
            loop_len += l;
            match region[i] {
                Region::Exine => length_exine += l,
                Region::Aperture => {
                    length_aperture += l;
                    if let Some(k) = aperture[i] {
                        if k < nap {
                            aperture_lengths[k] += l;
                        }
                    }
                }
            }
        }
        length += loop_len;
        loops.push(SectionLoop {
            points,
            region,
            aperture,
            closed,
            length: loop_len,
        });
    }
    let r0 = an.r0;
    let phi_ap = an.layout.phi_ap();
    let phi_c = an.layout.phi_c;
    Section {
        z_c: zc,
        loops,
        length,
        length_exine,
        length_aperture,
        aperture_lengths_scaled: aperture_lengths.iter().map(|l| l / (r0 * phi_c)).collect(),
        aperture_lengths,
        length_scaled: length / (2.0 * std::f64::consts::PI * r0),
        aperture_length_scaled: length_aperture / (r0 * phi_ap),
        aperture_length_scaled_rest: an.aperture_length_scaled_rest,
    }
}
