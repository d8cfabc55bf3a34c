//! Aperture closure from the distance between the two rims of each aperture.
//!
//! The rim of aperture k: the end points of the edges between an aperture face of aperture k and
//! an exine face. Left rim: rest azimuth below the aperture's centre line (near k alpha); right
//! rim: at or above it (near k alpha + phi_c). Vertices within [`POLE_CAP_DEG`] of a pole are
//! dropped; the gap is measured between rim vertices with |rest z| < [`CLOSURE_BAND_Z_R0`] R0.

use super::{
    azimuth, polar, wrap_pi, Analyzer, ApertureClosure, ApertureLayout, Closure, Rims,
    CLOSED_GAP_A, CLOSURE_BAND_Z_R0, POLE_CAP_DEG,
};
use crate::mesh::{dist, Mesh, Region, Topology};
use std::f64::consts::PI;

/// Rim vertex lists of every aperture, from the rest mesh.
pub(super) fn rims(
    rest: &Mesh,
    topo: &Topology,
    layout: &ApertureLayout,
    face_region: &[Region],
    face_aperture: &[Option<usize>],
    r0: f64,
) -> Vec<Rims> {
    let n = layout.n;
    let mut sets: Vec<Vec<u32>> = vec![Vec::new(); n];
    for h in &topo.hinges {
        let [fa, fb] = h.faces.map(|f| f as usize);
        let ap_face = match (face_region[fa], face_region[fb]) {
            (Region::Aperture, Region::Exine) => fa,
            (Region::Exine, Region::Aperture) => fb,
            _ => continue,
        };
        if let Some(k) = face_aperture[ap_face] {
            if k < n {
                sets[k].extend_from_slice(&h.edge);
            }
        }
    }
    let cap = POLE_CAP_DEG.to_radians();
    let band = CLOSURE_BAND_Z_R0 * r0;
    sets.into_iter()
        .enumerate()
        .map(|(k, mut vs)| {
            vs.sort_unstable();
            vs.dedup();
            let mut r = Rims::default();
            for v in vs {
                let p = rest.positions[v as usize];
                let th = polar(p);
                if th < cap || th > PI - cap {
                    continue;
                }
                let left = wrap_pi(azimuth(p) - layout.centre(k)) < 0.0;
                let in_band = p[2].abs() < band;
                match (left, in_band) {
                    (true, true) => {
                        r.left.push(v);
                        r.band_left.push(v);
                    }
                    (true, false) => r.left.push(v),
                    (false, true) => {
                        r.right.push(v);
                        r.band_right.push(v);
                    }
                    (false, false) => r.right.push(v),
                }
            }
            r
        })
        .collect()
}

/// Mean distance of vertices from the z axis through `c`.
fn mean_axis_distance(x: &[[f64; 3]], vs: &[u32], c: [f64; 3]) -> f64 {
    let s: f64 = vs
        .iter()
        .map(|&v| {
            let p = x[v as usize];
            (p[0] - c[0]).hypot(p[1] - c[1])
        })
        .sum();
    s / vs.len().max(1) as f64
}

/// Mean azimuth of vertices about the axis through `c`, relative to `centre` (in (-pi, pi]).
fn mean_rel_azimuth(x: &[[f64; 3]], vs: &[u32], c: [f64; 3], centre: f64) -> f64 {
    let s: f64 = vs
        .iter()
        .map(|&v| {
            let p = x[v as usize];
            wrap_pi((p[1] - c[1]).atan2(p[0] - c[0]) - centre)
        })
        .sum();
    s / vs.len().max(1) as f64
}

pub(super) fn closure(an: &Analyzer, x: &[[f64; 3]], c: [f64; 3]) -> Closure {
    let thr = CLOSED_GAP_A * an.a;
    let apertures: Vec<ApertureClosure> = an
        .rims
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let mut best: Option<(f64, [u32; 2])> = None;
            for &l in &r.band_left {
                for &q in &r.band_right {
                    let d = dist(x[l as usize], x[q as usize]);
                    if best.is_none_or(|(b, _)| d < b) {
                        best = Some((d, [l, q]));
                    }
                }
            }
            let min_gap_a = best.map(|(d, _)| d / an.a);
            let has_band = !r.band_left.is_empty() && !r.band_right.is_empty();
            let dphi = mean_rel_azimuth(x, &r.band_right, c, an.layout.centre(k))
                - mean_rel_azimuth(x, &r.band_left, c, an.layout.centre(k));
            let crossed = has_band && dphi < 0.0;
            let rho = 0.5
                * (mean_axis_distance(x, &r.band_left, c)
                    + mean_axis_distance(x, &r.band_right, c));
            let opening_a = has_band.then_some(dphi * rho / an.a);
            let closed = crossed || min_gap_a.is_some_and(|g| g < CLOSED_GAP_A);
            let zipped = r
                .left
                .iter()
                .filter(|&&l| {
                    r.right
                        .iter()
                        .any(|&q| dist(x[l as usize], x[q as usize]) < thr)
                })
                .count();
            ApertureClosure {
                k,
                rim_left: r.left.len(),
                rim_right: r.right.len(),
                band_left: r.band_left.len(),
                band_right: r.band_right.len(),
                min_gap_a,
                opening_a,
                closest: best.map(|(_, p)| p),
                crossed,
                closed,
                zipped_fraction: zipped as f64 / r.left.len().max(1) as f64,
            }
        })
        .collect();
    let n_closed = apertures.iter().filter(|a| a.closed).count();
    Closure {
        gap_threshold_a: CLOSED_GAP_A,
        band_z_r0: CLOSURE_BAND_Z_R0,
        pole_cap_deg: POLE_CAP_DEG,
        all_closed: n_closed == apertures.len() && !apertures.is_empty(),
        n_closed,
        apertures,
    }
}
