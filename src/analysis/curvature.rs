//! Discrete mean curvature: cotangent formula with mixed Voronoi areas (see [`Curvature`]).

use super::{Analyzer, Curvature, DEGENERATE_REL, EXINE_CONCAVE_H_R0};
use crate::mesh::{add, cross, dot, norm, scale, sub};

/// Mean curvature per vertex times R0, mixed areas and counts of what was skipped.
pub(super) fn mean_curvature(
    faces: &[[u32; 3]],
    x: &[[f64; 3]],
    r0: f64,
) -> (Vec<f64>, Vec<f64>, usize, usize) {
    let nv = x.len();
    // k[i] = sum_j (cot a_ij + cot b_ij)(x_i - x_j) = 4 A_i H_i n_i
    let mut k = vec![[0.0; 3]; nv];
    let mut nrm = vec![[0.0; 3]; nv];
    let mut area = vec![0.0; nv];
    let mut degenerate_faces = 0;
    for f in faces {
        let idx = f.map(|i| i as usize);
        let p = idx.map(|i| x[i]);
        // Edge vectors: e[c] is the edge opposite corner c, from corner c+1 to corner c+2.
        let e = [sub(p[2], p[1]), sub(p[0], p[2]), sub(p[1], p[0])];
        let l2 = e.map(|v| dot(v, v));
        let cr = cross(e[2], sub(p[2], p[0]));
        let dbl = norm(cr);
        let lmax = l2[0].max(l2[1]).max(l2[2]);
        let usable = dbl.is_finite() && dbl > DEGENERATE_REL * lmax;
        if !usable {
            degenerate_faces += 1;
            continue;
        }
        // Cotangent at corner c: between the edges to the other two corners.
        let cot = |c: usize| {
            let u = sub(p[(c + 1) % 3], p[c]);
            let w = sub(p[(c + 2) % 3], p[c]);
            dot(u, w) / dbl
        };
        let ct = [cot(0), cot(1), cot(2)];
        for c in 0..3 {
            // Edge opposite c joins a = c+1 and b = c+2, with weight cot at c.
            let (a, b) = ((c + 1) % 3, (c + 2) % 3);
            let d = scale(sub(p[a], p[b]), ct[c]);
            k[idx[a]] = add(k[idx[a]], d);
            k[idx[b]] = sub(k[idx[b]], d);
            nrm[idx[c]] = add(nrm[idx[c]], cr);
        }
        let tri = 0.5 * dbl;
        let obtuse = (0..3).find(|&c| ct[c] < 0.0);
        match obtuse {
            Some(o) => {
                for c in 0..3 {
                    area[idx[c]] += if c == o { 0.5 * tri } else { 0.25 * tri };
                }
            }
            None => {
                for c in 0..3 {
                    // Voronoi area of corner c: (|c c+2|^2 cot(c+1) + |c c+1|^2 cot(c+2)) / 8.
                    let (a, b) = ((c + 1) % 3, (c + 2) % 3);
                    // |c b|^2 is the edge opposite a; |c a|^2 the edge opposite b.
                    area[idx[c]] += (l2[a] * ct[a] + l2[b] * ct[b]) / 8.0;
                }
            }
        }
    }
    let mut degenerate_vertices = 0;
    let amin = 1e-300_f64;
    let h: Vec<f64> = (0..nv)
        .map(|i| {
            let val = if area[i] > amin {
                let mag = norm(k[i]) / (4.0 * area[i]);
                let s = if dot(k[i], nrm[i]) < 0.0 { -1.0 } else { 1.0 };
                s * mag * r0
            } else {
                f64::NAN
            };
            if val.is_finite() {
                val
            } else {
                degenerate_vertices += 1;
                0.0
            }
        })
        .collect();
    (h, area, degenerate_faces, degenerate_vertices)
}

pub(super) fn curvature(an: &Analyzer, x: &[[f64; 3]]) -> Curvature {
    let (h_r0, area, degenerate_faces, degenerate_vertices) = mean_curvature(&an.faces, x, an.r0);
    let (mut imin, mut imax) = (0, 0);
    for (i, &h) in h_r0.iter().enumerate() {
        if h < h_r0[imin] {
            imin = i;
        }
        if h > h_r0[imax] {
            imax = i;
        }
    }
    let atot: f64 = area.iter().sum();
    let mean = if atot > 0.0 {
        h_r0.iter().zip(&area).map(|(h, a)| h * a).sum::<f64>() / atot
    } else {
        0.0
    };
    let (mut a_in, mut a_concave) = (0.0, 0.0);
    for v in 0..h_r0.len() {
        if an.exine_interior[v] {
            a_in += area[v];
            if h_r0[v] < EXINE_CONCAVE_H_R0 {
                a_concave += area[v];
            }
        }
    }
    let exine_concave_fraction = if a_in > 0.0 { a_concave / a_in } else { 0.0 };
    Curvature {
        min: h_r0.get(imin).copied().unwrap_or(0.0),
        max: h_r0.get(imax).copied().unwrap_or(0.0),
        min_vertex: imin,
        max_vertex: imax,
        h_r0,
        mean,
        degenerate_faces,
        degenerate_vertices,
        exine_concave_fraction,
    }
}
