//! Insets of folded shapes, as the paper draws them next to its pathway plots: the 3D shape in
//! its bounding box coloured by mean curvature (with a small colour key), and the equatorial
//! cross-section (the ring of vertices within 0.04 R0 of the equatorial plane, apertures red,
//! exine black, optionally with the exact section loops).

use super::colormap::{normalize, sequential};
use super::drawing_error;
use super::font::{ensure_font, FONT};
use super::section::Section;
use super::shade::{draw_mesh, Camera, Edges, Fill, Lighting, Style, View};
use crate::analysis::{BoundingBox, Descriptors};
use crate::error::Result;
use crate::mesh::Mesh;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Colour of the bounding-box edges.
const BOX_COLOR: RGBColor = RGBColor(120, 120, 120);

/// Per-vertex mean-curvature colours of a shape on the sequential map, stretched over the
/// shape's own range (darkest blue = its smallest `H R0`, brightest yellow = its largest, as in
/// the paper's Fig. 2). Returns the colours and the range `(min, max)`.
pub fn curvature_colors(h_r0: &[f64]) -> (Vec<RGBColor>, (f64, f64)) {
    let finite = h_r0.iter().copied().filter(|h| h.is_finite());
    let lo = finite.clone().fold(f64::INFINITY, f64::min);
    let hi = finite.fold(f64::NEG_INFINITY, f64::max);
    let colors = h_r0
        .iter()
        .map(|&h| sequential(normalize(h, lo, hi)))
        .collect();
    (colors, (lo, hi))
}

/// A 3D inset: the shape seen through `view` (fix its radius to draw several shapes at one
/// scale), faces coloured by the mean of their vertices' curvature colours, with the
/// axis-aligned bounding box drawn as a wire frame (hidden edges first, so the shape covers
/// them; visible edges last).
#[derive(Clone, Copy, Debug)]
pub struct ShapeInset<'a> {
    pub mesh: &'a Mesh,
    /// One colour per vertex (see [`curvature_colors`]).
    pub vertex_colors: &'a [RGBColor],
    pub bbox: Option<&'a BoundingBox>,
    pub view: View,
}

impl ShapeInset<'_> {
    /// Draw into `area`.
    pub fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        let cam = self
            .view
            .camera(&self.mesh.positions, area.dim_in_pixel())?;
        let edges = self.bbox.map(|b| box_edges(b, &cam)).unwrap_or_default();
        for (a, b, visible) in &edges {
            if !visible {
                line(area, *a, *b, BOX_COLOR.mix(0.6), 1)?;
            }
        }
        let face_colors = face_means(self.mesh, self.vertex_colors);
        let style = Style {
            fill: Fill::Faces(&face_colors),
            edges: Edges::None,
            lighting: Lighting {
                ambient: 0.55,
                ..Lighting::default()
            },
            seal_seams: true,
            dots: None,
        };
        draw_mesh(area, self.mesh, &self.view, &style)?;
        for (a, b, visible) in &edges {
            if *visible {
                line(area, *a, *b, BOX_COLOR.to_rgba(), 1)?;
            }
        }
        Ok(())
    }
}

/// Mean of the three vertex colours of every face (for [`Fill::Faces`], which keeps the SVG of
/// a fine mesh at one polygon per face).
fn face_means(mesh: &Mesh, colors: &[RGBColor]) -> Vec<RGBColor> {
    mesh.faces
        .iter()
        .map(|f| {
            let c = f.map(|v| colors.get(v as usize).copied().unwrap_or(BLACK));
            let mean = |k: fn(&RGBColor) -> u8| {
                ((c.iter().map(|x| u32::from(k(x))).sum::<u32>() + 1) / 3) as u8
            };
            RGBColor(mean(|c| c.0), mean(|c| c.1), mean(|c| c.2))
        })
        .collect()
}

/// A projected bounding-box edge: its ends in pixels and whether it is visible.
type BoxEdge = ((f64, f64), (f64, f64), bool);

/// The 12 edges of the box projected by `cam`, with whether each is visible: an edge is hidden
/// when both box faces meeting at it face away from the camera.
fn box_edges(b: &BoundingBox, cam: &Camera) -> Vec<BoxEdge> {
    let corner = |i: usize| {
        [
            if i & 1 == 0 { b.min[0] } else { b.max[0] },
            if i & 2 == 0 { b.min[1] } else { b.max[1] },
            if i & 4 == 0 { b.min[2] } else { b.max[2] },
        ]
    };
    let center = [
        0.5 * (b.min[0] + b.max[0]),
        0.5 * (b.min[1] + b.max[1]),
        0.5 * (b.min[2] + b.max[2]),
    ];
    // Face of the box on axis `axis` at side `hi`: does it face the camera?
    let facing = |axis: usize, hi: bool| {
        let mut n = [0.0; 3];
        n[axis] = if hi { 1.0 } else { -1.0 };
        let mut p = center;
        p[axis] = if hi { b.max[axis] } else { b.min[axis] };
        cam.sees_outside(n, p)
    };
    let mut out = Vec::with_capacity(12);
    for i in 0..8usize {
        for axis in 0..3 {
            let bit = 1 << axis;
            if i & bit != 0 {
                continue;
            }
            let j = i | bit;
            // The two faces containing edge i-j: the other two axes at i's sides.
            let others: Vec<usize> = (0..3).filter(|&a| a != axis).collect();
            let visible = others.iter().any(|&a| facing(a, i & (1 << a) != 0));
            let (pa, pb) = (cam.project(corner(i)), cam.project(corner(j)));
            out.push(((pa.0, pa.1), (pb.0, pb.1), visible));
        }
    }
    out
}

fn line<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    a: (f64, f64),
    b: (f64, f64),
    color: RGBAColor,
    width: u32,
) -> Result<()> {
    let px = |p: (f64, f64)| (p.0.round() as i32, p.1.round() as i32);
    area.draw(&PathElement::new(
        vec![px(a), px(b)],
        color.stroke_width(width),
    ))
    .map_err(drawing_error("bounding box"))
}

/// A horizontal colour key for a per-shape range: `label`, the low value, a gradient strip of
/// the sequential map and the high value, centred in `area` (one text line high).
pub fn draw_range_key<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    label: &str,
    (lo, hi): (f64, f64),
    font_size: u32,
) -> Result<()> {
    ensure_font();
    let err = || drawing_error("colour key");
    let font = TextStyle::from((FONT, font_size).into_font()).color(&BLACK);
    let (w, h) = area.dim_in_pixel();
    let texts = [
        label.to_string(),
        key_value(lo, hi - lo),
        key_value(hi, hi - lo),
    ];
    let mut widths = [0i32; 3];
    for (k, t) in texts.iter().enumerate() {
        widths[k] = area.estimate_text_size(t, &font).map_err(err())?.0 as i32;
    }
    let gap = (font_size as i32 / 2).max(3);
    let strip_w = (w as i32 - widths.iter().sum::<i32>() - 4 * gap).clamp(8, 8 * font_size as i32);
    let total = widths.iter().sum::<i32>() + strip_w + 3 * gap;
    let mut x = ((w as i32 - total) / 2).max(0);
    let y = h as i32 / 2;
    let centred = font.pos(Pos::new(HPos::Left, VPos::Center));
    let text = |x: i32, t: &str| {
        area.draw(&Text::new(t.to_string(), (x, y), centred.clone()))
            .map_err(err())
    };
    text(x, &texts[0])?;
    x += widths[0] + gap;
    text(x, &texts[1])?;
    x += widths[1] + gap;
    let half = (font_size as i32 * 2 / 5).max(3);
    let steps = strip_w.max(1);
    for s in 0..steps {
        let c = sequential((f64::from(s) + 0.5) / f64::from(steps));
        area.draw(&Rectangle::new(
            [(x + s, y - half), (x + s + 1, y + half)],
            c.filled(),
        ))
        .map_err(err())?;
    }
    area.draw(&Rectangle::new(
        [(x, y - half), (x + strip_w, y + half)],
        RGBColor(90, 90, 90).stroke_width(1),
    ))
    .map_err(err())?;
    x += strip_w + gap;
    text(x, &texts[2])?;
    Ok(())
}

/// A key value with as many decimals as the key's `span` needs (3 below 0.1, 2 below 1, 1
/// below 10, none above) and a true minus sign.
fn key_value(v: f64, span: f64) -> String {
    if !v.is_finite() {
        return "–".to_string();
    }
    let decimals = match span.abs() {
        s if s < 0.1 => 3,
        s if s < 1.0 => 2,
        s if s < 10.0 => 1,
        _ => 0,
    };
    let s = format!("{v:.decimals$}");
    // No "-0.0": a value that rounds to zero is printed unsigned.
    let s = if s
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    };
    s.replace('-', "\u{2212}")
}

/// The paper's equatorial cross-section of a shape: the band vertices (apertures red, exine
/// black), and with `loops` also the exact plane section as thin lines underneath. Points are
/// relative to the shape's vertex centroid, in mesh units.
pub fn band_section(d: &Descriptors, loops: bool) -> Section {
    let mut s = Section::new();
    if loops {
        for l in &d.section.loops {
            // Segment i lies in region[i]; label point i + 1 by it so each drawn segment takes
            // the colour of its face (a segment is red if either end is aperture).
            let pts: Vec<([f64; 2], crate::mesh::Region)> = l
                .points
                .iter()
                .enumerate()
                .map(|(i, &p)| {
                    let r = l
                        .region
                        .get(i.saturating_sub(1).min(l.region.len().saturating_sub(1)))
                        .copied()
                        .unwrap_or_default();
                    (p, r)
                })
                .collect();
            s = s.polyline(pts, false);
        }
        s.line_width = 1;
    }
    s.points(
        d.band
            .points
            .iter()
            .map(|p| ([p.x, p.y], p.region))
            .collect(),
    )
}

/// Largest |x| or |y| of the band points and section loops of `d`, for a common window.
pub fn section_extent(d: &Descriptors) -> f64 {
    let band = d.band.points.iter().map(|p| p.x.abs().max(p.y.abs()));
    let loops = d
        .section
        .loops
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p[0].abs().max(p[1].abs())));
    band.chain(loops)
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
}

/// One 3D inset of a row of shapes: the label over it (and its colour), the shape, and the
/// view (fix its centre and radius to draw a row at one scale).
pub struct RowInset<'a> {
    pub label: String,
    pub label_color: RGBColor,
    pub shape: &'a crate::render::run_data::ShapeData,
    pub view: View,
}

/// A row of 3D insets coloured by mean curvature (each over its own range, with its colour
/// key under it), in equal columns of `area`, bounding boxes drawn.
pub fn draw_curvature_row<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    insets: &[RowInset],
    font_size: u32,
) -> Result<()> {
    ensure_font();
    let fs = font_size;
    let label_h = fs + 8;
    let key_h = fs + 8;
    for (cell, inset) in area
        .split_evenly((1, insets.len().max(1)))
        .iter()
        .zip(insets)
    {
        let (cw, ch) = cell.dim_in_pixel();
        let style = TextStyle::from((FONT, fs).into_font())
            .color(&inset.label_color)
            .pos(Pos::new(HPos::Center, VPos::Top));
        cell.draw(&Text::new(inset.label.clone(), (cw as i32 / 2, 2), style))
            .map_err(drawing_error("inset label"))?;
        let (_, rest) = cell.split_vertically(label_h);
        let (shape_area, key_area) = rest.split_vertically(ch.saturating_sub(label_h + key_h));
        let d = &inset.shape.descriptors;
        let (colors, range) = curvature_colors(&d.curvature.h_r0);
        ShapeInset {
            mesh: &inset.shape.mesh,
            vertex_colors: &colors,
            bbox: Some(&d.bbox),
            view: inset.view,
        }
        .draw(&shape_area)?;
        draw_range_key(&key_area, "H R₀", range, fs.saturating_sub(2).max(8))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curvature_range_and_key_text() {
        let (c, (lo, hi)) = curvature_colors(&[-1.0, 0.5, 2.0, f64::NAN]);
        assert_eq!((lo, hi), (-1.0, 2.0));
        assert_eq!(c[0], sequential(0.0));
        assert_eq!(c[2], sequential(1.0));
        assert_eq!(key_value(-0.26, 5.0), "\u{2212}0.3");
        assert_eq!(key_value(12.4, 30.0), "12");
        assert_eq!(key_value(0.9981, 0.004), "0.998");
        assert_eq!(key_value(-0.01, 5.0), "0.0");
    }
}
