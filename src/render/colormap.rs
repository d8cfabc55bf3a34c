//! Colour maps and palettes: a perceptually uniform sequential map, a diverging map centred at
//! zero, a colour-blind-safe categorical palette and the region colours of the paper.
//!
//! All maps take `t` in [0, 1] and clamp outside it (NaN maps to the low end), so callers can
//! pass `normalize(value, lo, hi)` without checking. Interpolation is linear in sRGB between
//! tabulated control points; the tables are dense enough that the error against the source
//! tables is below two 8-bit levels.

use crate::mesh::Region;
use plotters::style::RGBColor;

/// Viridis (van der Walt and Smith, matplotlib 1.5+), every 8th entry of the 256-entry table
/// `_viridis_data` in matplotlib's `lib/matplotlib/_cm_listed.py` (plus the last entry):
/// `(table index, [r, g, b])` with components in [0, 1]. Sequential, perceptually uniform in
/// CAM02-UCS, readable with the common colour-vision deficiencies and in greyscale.
const VIRIDIS: [(u8, [f64; 3]); 33] = [
    (0, [0.267004, 0.004874, 0.329415]),
    (8, [0.277018, 0.050344, 0.375715]),
    (16, [0.282327, 0.094955, 0.417331]),
    (24, [0.282884, 0.135920, 0.453427]),
    (32, [0.278826, 0.175490, 0.483397]),
    (40, [0.270595, 0.214069, 0.507052]),
    (48, [0.258965, 0.251537, 0.524736]),
    (56, [0.244972, 0.287675, 0.537260]),
    (64, [0.229739, 0.322361, 0.545706]),
    (72, [0.214298, 0.355619, 0.551184]),
    (80, [0.199430, 0.387607, 0.554642]),
    (88, [0.185556, 0.418570, 0.556753]),
    (96, [0.172719, 0.448791, 0.557885]),
    (104, [0.160665, 0.478540, 0.558115]),
    (112, [0.149039, 0.508051, 0.557250]),
    (120, [0.137770, 0.537492, 0.554906]),
    (128, [0.127568, 0.566949, 0.550556]),
    (136, [0.120565, 0.596422, 0.543611]),
    (144, [0.120638, 0.625828, 0.533488]),
    (152, [0.132268, 0.655014, 0.519661]),
    (160, [0.157851, 0.683765, 0.501686]),
    (168, [0.196571, 0.711827, 0.479221]),
    (176, [0.246070, 0.738910, 0.452024]),
    (184, [0.304148, 0.764704, 0.419943]),
    (192, [0.369214, 0.788888, 0.382914]),
    (200, [0.440137, 0.811138, 0.340967]),
    (208, [0.515992, 0.831158, 0.294279]),
    (216, [0.595839, 0.848717, 0.243329]),
    (224, [0.678489, 0.863742, 0.189503]),
    (232, [0.762373, 0.876424, 0.137064]),
    (240, [0.845561, 0.887322, 0.099702]),
    (248, [0.926106, 0.897330, 0.104071]),
    (255, [0.993248, 0.906157, 0.143936]),
];

/// ColorBrewer RdBu, 11 classes (Cynthia Brewer, colorbrewer2.org, Apache-2.0 licensed
/// scheme), reversed so that negative values (t < 0.5, e.g. compression) are blue and positive
/// values (tension) red, with the neutral light grey #F7F7F7 at t = 0.5. ColorBrewer marks
/// RdBu as colour-blind safe.
const RDBU_REVERSED: [[u8; 3]; 11] = [
    [0x05, 0x30, 0x61],
    [0x21, 0x66, 0xAC],
    [0x43, 0x93, 0xC3],
    [0x92, 0xC5, 0xDE],
    [0xD1, 0xE5, 0xF0],
    [0xF7, 0xF7, 0xF7],
    [0xFD, 0xDB, 0xC7],
    [0xF4, 0xA5, 0x82],
    [0xD6, 0x60, 0x4D],
    [0xB2, 0x18, 0x2B],
    [0x67, 0x00, 0x1F],
];

/// Okabe and Ito's colour-universal-design palette ("Color Universal Design", Okabe & Ito
/// 2008), ordered for lines on a white background: blue, vermillion, bluish green, reddish
/// purple, orange, sky blue, black, yellow (yellow last: it is faint on white).
pub const OKABE_ITO: [RGBColor; 8] = [
    RGBColor(0x00, 0x72, 0xB2),
    RGBColor(0xD5, 0x5E, 0x00),
    RGBColor(0x00, 0x9E, 0x73),
    RGBColor(0xCC, 0x79, 0xA7),
    RGBColor(0xE6, 0x9F, 0x00),
    RGBColor(0x56, 0xB4, 0xE9),
    RGBColor(0x00, 0x00, 0x00),
    RGBColor(0xF0, 0xE4, 0x42),
];

/// Aperture colour in cross-sections and outlines: the paper draws apertures red.
pub const APERTURE: RGBColor = RGBColor(0xD6, 0x1F, 0x1F);
/// Exine colour in cross-sections and outlines: near-black, as in the paper.
pub const EXINE: RGBColor = RGBColor(0x26, 0x26, 0x26);
/// Aperture base colour for shaded surfaces (lit, so a little lighter than [`APERTURE`]).
pub const APERTURE_SURFACE: RGBColor = RGBColor(0xE0, 0x3C, 0x31);
/// Exine base colour for shaded surfaces: a light warm grey, so shading reads (black would not).
pub const EXINE_SURFACE: RGBColor = RGBColor(0xDC, 0xD6, 0xCA);

/// Map `t` in [0, 1] to viridis (dark blue-violet at 0, yellow at 1); clamped.
pub fn sequential(t: f64) -> RGBColor {
    let x = clamp01(t) * 255.0;
    // First control point at or above x (the table starts at 0 and ends at 255).
    let hi = VIRIDIS
        .iter()
        .position(|&(i, _)| f64::from(i) >= x)
        .unwrap_or(VIRIDIS.len() - 1)
        .max(1);
    let (i0, c0) = VIRIDIS[hi - 1];
    let (i1, c1) = VIRIDIS[hi];
    let w = (x - f64::from(i0)) / (f64::from(i1) - f64::from(i0));
    RGBColor(
        unit_to_u8(c0[0] + w * (c1[0] - c0[0])),
        unit_to_u8(c0[1] + w * (c1[1] - c0[1])),
        unit_to_u8(c0[2] + w * (c1[2] - c0[2])),
    )
}

/// Map `t` in [0, 1] to the diverging blue-grey-red map (reversed RdBu); `t = 0.5` is zero
/// and maps to the neutral grey. Clamped. Use [`symmetric`] to turn a signed value into `t`.
pub fn diverging(t: f64) -> RGBColor {
    let x = clamp01(t) * (RDBU_REVERSED.len() - 1) as f64;
    let i = (x.floor() as usize).min(RDBU_REVERSED.len() - 2);
    let w = x - i as f64;
    let (a, b) = (RDBU_REVERSED[i], RDBU_REVERSED[i + 1]);
    let mix = |k: usize| {
        let v = f64::from(a[k]) + w * (f64::from(b[k]) - f64::from(a[k]));
        v.round().clamp(0.0, 255.0) as u8
    };
    RGBColor(mix(0), mix(1), mix(2))
}

/// Colour `i` of the categorical palette [`OKABE_ITO`], cycling after 8.
pub fn categorical(i: usize) -> RGBColor {
    OKABE_ITO[i % OKABE_ITO.len()]
}

/// Line colour of a region in cross-sections: aperture red, exine near-black.
pub fn region_color(region: Region) -> RGBColor {
    match region {
        Region::Aperture => APERTURE,
        Region::Exine => EXINE,
    }
}

/// Base colour of a region on a shaded surface: aperture red, exine light grey.
pub fn region_surface_color(region: Region) -> RGBColor {
    match region {
        Region::Aperture => APERTURE_SURFACE,
        Region::Exine => EXINE_SURFACE,
    }
}

/// `(value - lo) / (hi - lo)`, for the sequential map; 0.5 if the range is empty or not finite.
pub fn normalize(value: f64, lo: f64, hi: f64) -> f64 {
    let span = hi - lo;
    if span.is_finite() && span != 0.0 {
        (value - lo) / span
    } else {
        0.5
    }
}

/// `0.5 + 0.5 value / max_abs`, for the diverging map: zero maps to its centre and
/// `±max_abs` to its ends. 0.5 if `max_abs` is zero or not finite.
pub fn symmetric(value: f64, max_abs: f64) -> f64 {
    if max_abs.is_finite() && max_abs > 0.0 {
        0.5 + 0.5 * value / max_abs
    } else {
        0.5
    }
}

/// Scale a colour's channels by `factor` (>= 0), saturating: used for Lambert shading.
pub fn scaled(color: RGBColor, factor: f64) -> RGBColor {
    let s = |c: u8| (f64::from(c) * factor).round().clamp(0.0, 255.0) as u8;
    RGBColor(s(color.0), s(color.1), s(color.2))
}

fn clamp01(t: f64) -> f64 {
    if t.is_nan() {
        0.0
    } else {
        t.clamp(0.0, 1.0)
    }
}

fn unit_to_u8(v: f64) -> u8 {
    (v * 255.0).round().clamp(0.0, 255.0) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rgb(c: RGBColor) -> (u8, u8, u8) {
        (c.0, c.1, c.2)
    }

    #[test]
    fn sequential_hits_the_viridis_table_and_clamps() {
        assert_eq!(rgb(sequential(0.0)), (68, 1, 84));
        assert_eq!(rgb(sequential(1.0)), (253, 231, 37));
        // Index 128 of the table.
        assert_eq!(rgb(sequential(128.0 / 255.0)), (33, 145, 140));
        assert_eq!(rgb(sequential(-3.0)), rgb(sequential(0.0)));
        assert_eq!(rgb(sequential(7.0)), rgb(sequential(1.0)));
        assert_eq!(rgb(sequential(f64::NAN)), rgb(sequential(0.0)));
    }

    #[test]
    fn sequential_lightness_increases_monotonically() {
        // Viridis is monotone in lightness; a luma proxy must be non-decreasing along t.
        let luma = |c: RGBColor| {
            0.2126 * f64::from(c.0) + 0.7152 * f64::from(c.1) + 0.0722 * f64::from(c.2)
        };
        let mut prev = -1.0;
        for k in 0..=200 {
            let l = luma(sequential(k as f64 / 200.0));
            assert!(l >= prev - 0.5, "luma drops at t = {}", k as f64 / 200.0);
            prev = l;
        }
    }

    #[test]
    fn diverging_is_centred_and_ordered() {
        assert_eq!(rgb(diverging(0.5)), (0xF7, 0xF7, 0xF7));
        assert_eq!(rgb(diverging(0.0)), (0x05, 0x30, 0x61));
        assert_eq!(rgb(diverging(1.0)), (0x67, 0x00, 0x1F));
        let low = diverging(0.2);
        let high = diverging(0.8);
        assert!(low.2 > low.0, "negative side is blue");
        assert!(high.0 > high.2, "positive side is red");
        assert_eq!(rgb(diverging(symmetric(0.0, 3.0))), (0xF7, 0xF7, 0xF7));
        assert_eq!(rgb(diverging(symmetric(-9.0, 3.0))), rgb(diverging(0.0)));
    }

    #[test]
    fn helpers_handle_degenerate_ranges() {
        assert_eq!(normalize(2.0, 1.0, 1.0), 0.5);
        assert_eq!(normalize(2.0, 1.0, 3.0), 0.5);
        assert_eq!(symmetric(1.0, 0.0), 0.5);
        assert_eq!(rgb(scaled(RGBColor(200, 100, 0), 2.0)), (255, 200, 0));
        assert_eq!(rgb(categorical(9)), rgb(OKABE_ITO[1]));
        assert_eq!(rgb(region_color(Region::Aperture)), rgb(APERTURE));
    }
}
