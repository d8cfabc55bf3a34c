//! C_n and mirror symmetry measures (see [`Symmetry`] for the definitions).
//!
//! The radial function is sampled by casting rays from the centroid through a uniform grid of
//! cells (Amanatides-Woo traversal) holding the triangles whose bounding boxes overlap them; each
//! triangle is tested once per ray (mailbox stamps). Cell size: twice the mean deformed edge
//! length, at most 128 cells along an axis.

use super::{Analyzer, Section, Symmetry};
use crate::mesh::{cross, dist, dot, sub};
use std::f64::consts::PI;

/// Uniform grid of triangle references in CSR form.
pub(super) struct TriGrid {
    lo: [f64; 3],
    h: f64,
    dims: [usize; 3],
    offsets: Vec<u32>,
    items: Vec<u32>,
}

impl TriGrid {
    pub(super) fn new(x: &[[f64; 3]], faces: &[[u32; 3]], cell: f64) -> TriGrid {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in x {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
        let mut h = if cell > 0.0 && cell.is_finite() {
            cell
        } else {
            1.0
        };
        h = h.max(extent / 128.0);
        if h.is_nan() || h <= 0.0 {
            h = 1.0;
        }
        let pad = 1e-9 * h;
        let mut dims = [1usize; 3];
        for k in 0..3 {
            lo[k] -= pad;
            dims[k] = (((hi[k] + pad - lo[k]) / h).ceil() as usize).clamp(1, 129);
        }
        let ncell = dims[0] * dims[1] * dims[2];
        let range = |p: f64, k: usize, dims: &[usize; 3]| -> usize {
            let c = ((p - lo[k]) / h).floor();
            if c > 0.0 {
                (c as usize).min(dims[k] - 1)
            } else {
                0
            }
        };
        let cells_of = |f: &[u32; 3]| {
            let mut a = [0usize; 3];
            let mut b = [0usize; 3];
            for k in 0..3 {
                let vals = f.map(|i| x[i as usize][k]);
                let mn = vals[0].min(vals[1]).min(vals[2]);
                let mx = vals[0].max(vals[1]).max(vals[2]);
                a[k] = range(mn, k, &dims);
                b[k] = range(mx, k, &dims);
            }
            (a, b)
        };
        let mut count = vec![0u32; ncell + 1];
        for f in faces {
            let (a, b) = cells_of(f);
            for i in a[0]..=b[0] {
                for j in a[1]..=b[1] {
                    for k in a[2]..=b[2] {
                        count[(i * dims[1] + j) * dims[2] + k + 1] += 1;
                    }
                }
            }
        }
        for c in 0..ncell {
            count[c + 1] += count[c];
        }
        let offsets = count;
        let mut fill = offsets.clone();
        let mut items = vec![0u32; offsets[ncell] as usize];
        for (fi, f) in faces.iter().enumerate() {
            let (a, b) = cells_of(f);
            for i in a[0]..=b[0] {
                for j in a[1]..=b[1] {
                    for k in a[2]..=b[2] {
                        let c = (i * dims[1] + j) * dims[2] + k;
                        items[fill[c] as usize] = fi as u32;
                        fill[c] += 1;
                    }
                }
            }
        }
        TriGrid {
            lo,
            h,
            dims,
            offsets,
            items,
        }
    }

    /// Smallest and largest positive ray parameter of the hits of the ray o + t d (|d| = 1),
    /// (0, 0) if none; `stamp` must have one entry per face, `id` must differ between calls.
    pub(super) fn cast(
        &self,
        x: &[[f64; 3]],
        faces: &[[u32; 3]],
        o: [f64; 3],
        d: [f64; 3],
        stamp: &mut [u32],
        id: u32,
    ) -> Option<(f64, f64)> {
        let mut cell = [0i64; 3];
        let mut step = [0i64; 3];
        let mut tmax = [f64::INFINITY; 3];
        let mut tdelta = [f64::INFINITY; 3];
        for k in 0..3 {
            let c = ((o[k] - self.lo[k]) / self.h).floor();
            let c = if c.is_finite() { c as i64 } else { 0 };
            cell[k] = c.clamp(0, self.dims[k] as i64 - 1);
            if d[k] > 0.0 {
                step[k] = 1;
                let nb = self.lo[k] + (cell[k] + 1) as f64 * self.h;
                tmax[k] = (nb - o[k]) / d[k];
                tdelta[k] = self.h / d[k];
            } else if d[k] < 0.0 {
                step[k] = -1;
                let nb = self.lo[k] + cell[k] as f64 * self.h;
                tmax[k] = (nb - o[k]) / d[k];
                tdelta[k] = -self.h / d[k];
            }
        }
        let mut best: Option<(f64, f64)> = None;
        loop {
            let c = ((cell[0] as usize * self.dims[1]) + cell[1] as usize) * self.dims[2]
                + cell[2] as usize;
            let (s, e) = (self.offsets[c] as usize, self.offsets[c + 1] as usize);
            for &fi in &self.items[s..e] {
                let fi = fi as usize;
                if stamp[fi] == id {
                    continue;
                }
                stamp[fi] = id;
                if let Some(t) = ray_triangle(o, d, faces[fi].map(|i| x[i as usize])) {
                    best = Some(match best {
                        None => (t, t),
                        Some((a, b)) => (a.min(t), b.max(t)),
                    });
                }
            }
            let k = if tmax[0] <= tmax[1] && tmax[0] <= tmax[2] {
                0
            } else if tmax[1] <= tmax[2] {
                1
            } else {
                2
            };
            if !tmax[k].is_finite() {
                break;
            }
            cell[k] += step[k];
            if cell[k] < 0 || cell[k] >= self.dims[k] as i64 {
                break;
            }
            tmax[k] += tdelta[k];
        }
        best
    }
}

/// Moller-Trumbore intersection, slightly inclusive at the triangle's edges so that rays through
/// an edge or a vertex are not lost (a double hit does not matter: only the extremes are kept).
/// Degenerate triangles are skipped.
fn ray_triangle(o: [f64; 3], d: [f64; 3], p: [[f64; 3]; 3]) -> Option<f64> {
    const EPS: f64 = 1e-9;
    let e1 = sub(p[1], p[0]);
    let e2 = sub(p[2], p[0]);
    let pv = cross(d, e2);
    let det = dot(e1, pv);
    let scale = dot(e1, e1).sqrt() * dot(e2, e2).sqrt();
    if det.is_nan() || det.abs() <= 1e-14 * scale {
        return None;
    }
    let inv = 1.0 / det;
    let s = sub(o, p[0]);
    let u = dot(s, pv) * inv;
    if !(-EPS..=1.0 + EPS).contains(&u) {
        return None;
    }
    let q = cross(s, e1);
    let v = dot(d, q) * inv;
    if v < -EPS || u + v > 1.0 + EPS {
        return None;
    }
    let t = dot(e2, q) * inv;
    (t > 0.0 && t.is_finite()).then_some(t)
}

/// Weighted mean square of (r - S r) for the C_n symmetrisation S (grid rows of n_phi values).
fn cn_ms(r: &[f64], w: &[f64], n_phi: usize, n: usize) -> f64 {
    if n <= 1 {
        return 0.0;
    }
    let shift = n_phi / n;
    let mut acc = 0.0;
    for (i, &wi) in w.iter().enumerate() {
        let row = &r[i * n_phi..(i + 1) * n_phi];
        for j in 0..n_phi {
            let sym = (0..n).map(|k| row[(j + k * shift) % n_phi]).sum::<f64>() / n as f64;
            acc += wi * (row[j] - sym).powi(2);
        }
    }
    acc / n_phi as f64
}

/// Weighted mean square of (r - M_m r)/2 for the reflection in plane m (j -> m - j - 1).
fn mirror_ms(r: &[f64], w: &[f64], n_phi: usize, m: usize) -> f64 {
    let mut acc = 0.0;
    for (i, &wi) in w.iter().enumerate() {
        let row = &r[i * n_phi..(i + 1) * n_phi];
        for j in 0..n_phi {
            let jr = (m + 2 * n_phi - j - 1) % n_phi;
            acc += wi * (0.5 * (row[j] - row[jr])).powi(2);
        }
    }
    acc / n_phi as f64
}

/// Distance from point q to segment [a, b] in 2D.
fn seg_dist(q: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let aq = [q[0] - a[0], q[1] - a[1]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if l2 > 0.0 {
        ((aq[0] * ab[0] + aq[1] * ab[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((aq[0] - t * ab[0]).powi(2) + (aq[1] - t * ab[1]).powi(2)).sqrt()
}

/// RMS distance (length-weighted, over segment midpoints) from the section rotated by 2 pi/n to
/// the section, over r0.
pub(super) fn section_cn(section: &Section, n: usize, r0: f64) -> f64 {
    if n <= 1 {
        return 0.0;
    }
    let segs: Vec<([f64; 2], [f64; 2])> = section
        .loops
        .iter()
        .flat_map(|l| l.points.windows(2).map(|w| (w[0], w[1])))
        .collect();
    let (ca, sa) = ((2.0 * PI / n as f64).cos(), (2.0 * PI / n as f64).sin());
    let (mut acc, mut wsum) = (0.0, 0.0);
    for &(a, b) in &segs {
        let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        if l <= 0.0 {
            continue;
        }
        let m = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
        let q = [ca * m[0] - sa * m[1], sa * m[0] + ca * m[1]];
        let d = segs
            .iter()
            .map(|&(u, v)| seg_dist(q, u, v))
            .fold(f64::INFINITY, f64::min);
        if d.is_finite() {
            acc += l * d * d;
            wsum += l;
        }
    }
    if wsum > 0.0 {
        (acc / wsum).sqrt() / r0
    } else {
        0.0
    }
}

pub(super) fn symmetry(an: &Analyzer, x: &[[f64; 3]], c: [f64; 3], section: &Section) -> Symmetry {
    let n = an.layout.n;
    let n_theta = an.opts.n_theta;
    let n_phi = an.n_phi();
    let r0 = an.r0;
    let lbar = an
        .edges
        .iter()
        .map(|e| dist(x[e[0] as usize], x[e[1] as usize]))
        .sum::<f64>()
        / an.edges.len().max(1) as f64;
    let grid = TriGrid::new(x, &an.faces, 2.0 * lbar);
    let mut stamp = vec![u32::MAX; an.faces.len()];
    let phi0 = 0.5 * an.layout.phi_c;
    let dphi = 2.0 * PI / n_phi as f64;
    let mut r_out = vec![0.0; n_theta * n_phi];
    let mut r_in = vec![0.0; n_theta * n_phi];
    let mut w = vec![0.0; n_theta];
    let (mut missed, mut multi) = (0usize, 0usize);
    let mut id = 0u32;
    for i in 0..n_theta {
        let th = (i as f64 + 0.5) * PI / n_theta as f64;
        let (st, ct) = th.sin_cos();
        w[i] = st;
        for j in 0..n_phi {
            let ph = phi0 + (j as f64 + 0.5) * dphi;
            let d = [st * ph.cos(), st * ph.sin(), ct];
            match grid.cast(x, &an.faces, c, d, &mut stamp, id) {
                Some((a, b)) => {
                    r_in[i * n_phi + j] = a;
                    r_out[i * n_phi + j] = b;
                    if b - a > 0.01 * r0 {
                        multi += 1;
                    }
                }
                None => missed += 1,
            }
            id += 1;
        }
    }
    let wsum: f64 = w.iter().sum();
    let norm_ms = |ms: f64| (ms / wsum).max(0.0);
    let ms_out = norm_ms(cn_ms(&r_out, &w, n_phi, n));
    let ms_in = norm_ms(cn_ms(&r_in, &w, n_phi, n));
    let mirror_all: Vec<(f64, f64)> = (0..n_phi)
        .map(|m| {
            (
                norm_ms(mirror_ms(&r_out, &w, n_phi, m)),
                norm_ms(mirror_ms(&r_in, &w, n_phi, m)),
            )
        })
        .collect();
    let comb = |m: usize| 0.5 * (mirror_all[m].0 + mirror_all[m].1);
    let mut best = 0;
    for m in 1..n_phi {
        if comb(m) < comb(best) {
            best = m;
        }
    }
    // Parabola through the neighbouring planes (cyclic: plane m + n_phi is plane m).
    let fm = comb((best + n_phi - 1) % n_phi);
    let f0 = comb(best);
    let fp = comb((best + 1) % n_phi);
    let den = fm - 2.0 * f0 + fp;
    let off = if den > 0.0 {
        (0.5 * (fm - fp) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    // Planes off the grid: cast the reflected rays of the refined plane and keep it if better.
    let (mut mirror_ms_best, mut mo, mut mi) = (f0, mirror_all[best].0, mirror_all[best].1);
    let mut beta = phi0 + best as f64 * 0.5 * dphi;
    if off.abs() > 1e-3 {
        let b2 = phi0 + (best as f64 + off) * 0.5 * dphi;
        let (mut so, mut si) = (0.0, 0.0);
        for (i, &wi) in w.iter().enumerate() {
            let th = (i as f64 + 0.5) * PI / n_theta as f64;
            let (st, ct) = th.sin_cos();
            for j in 0..n_phi {
                let ph = 2.0 * b2 - (phi0 + (j as f64 + 0.5) * dphi);
                let d = [st * ph.cos(), st * ph.sin(), ct];
                let (a, b) = grid
                    .cast(x, &an.faces, c, d, &mut stamp, id)
                    .unwrap_or((0.0, 0.0));
                id += 1;
                let k = i * n_phi + j;
                so += wi * (0.5 * (r_out[k] - b)).powi(2);
                si += wi * (0.5 * (r_in[k] - a)).powi(2);
            }
        }
        let (so, si) = (norm_ms(so / n_phi as f64), norm_ms(si / n_phi as f64));
        if 0.5 * (so + si) < mirror_ms_best {
            mirror_ms_best = 0.5 * (so + si);
            mo = so;
            mi = si;
            beta = b2;
        }
    }
    let angle = beta.rem_euclid(PI);
    Symmetry {
        n,
        n_theta,
        n_phi,
        cn: (0.5 * (ms_out + ms_in)).sqrt() / r0,
        cn_outer: ms_out.sqrt() / r0,
        cn_inner: ms_in.sqrt() / r0,
        mirror: mirror_ms_best.sqrt() / r0,
        mirror_outer: mo.sqrt() / r0,
        mirror_inner: mi.sqrt() / r0,
        mirror_angle: if angle.is_finite() { angle } else { 0.0 },
        cn_section: section_cn(section, n, r0),
        multi_hit_fraction: multi as f64 / (n_theta * n_phi) as f64,
        rays_missed: missed,
    }
}
