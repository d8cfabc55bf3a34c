//! Per-edge strain (l - l0)/l0.

use super::{Analyzer, EdgeKind, EdgeSite, Strain, POLE_CAP_DEG};
use crate::mesh;

fn site(an: &Analyzer, e: usize, strain: f64) -> EdgeSite {
    let pole_angle_deg = an.edge_pole_deg.get(e).copied().unwrap_or(90.0);
    EdgeSite {
        edge: e,
        strain,
        kind: an.edge_kind.get(e).copied().unwrap_or(EdgeKind::Exine),
        near_pole: pole_angle_deg < POLE_CAP_DEG,
        pole_angle_deg,
    }
}

/// Extremes of an iterator of values (None if empty).
fn extremes(it: impl Iterator<Item = f64>) -> (Option<f64>, Option<f64>) {
    it.fold((None, None), |(lo, hi), s| {
        (
            Some(lo.map_or(s, |l: f64| l.min(s))),
            Some(hi.map_or(s, |h: f64| h.max(s))),
        )
    })
}

pub(super) fn strain(an: &Analyzer, x: &[[f64; 3]]) -> Strain {
    // Rest lengths are checked positive in Analyzer::new, so every value is finite.
    let values: Vec<f64> = an
        .edges
        .iter()
        .zip(&an.rest_len)
        .map(|(e, &l0)| mesh::dist(x[e[0] as usize], x[e[1] as usize]) / l0 - 1.0)
        .collect();
    let (mut imin, mut imax) = (0, 0);
    for (i, &s) in values.iter().enumerate() {
        if s < values[imin] {
            imin = i;
        }
        if s > values[imax] {
            imax = i;
        }
    }
    let smin = values.get(imin).copied().unwrap_or(0.0);
    let smax = values.get(imax).copied().unwrap_or(0.0);
    let rms = (values.iter().map(|s| s * s).sum::<f64>() / values.len().max(1) as f64).sqrt();
    let of = |kind: EdgeKind| {
        extremes(
            values
                .iter()
                .zip(&an.edge_kind)
                .filter(move |(_, &k)| k == kind)
                .map(|(&s, _)| s),
        )
    };
    let (aperture_min, aperture_max) = of(EdgeKind::Aperture);
    let (exine_min, exine_max) = of(EdgeKind::Exine);
    let (mixed_min, mixed_max) = of(EdgeKind::Mixed);
    Strain {
        min: site(an, imin, smin),
        max: site(an, imax, smax),
        values,
        rms,
        aperture_min,
        aperture_max,
        exine_min,
        exine_max,
        mixed_min,
        mixed_max,
    }
}
