//! Cross-sections: 2D points and polylines coloured by region (aperture red, exine
//! near-black, as in the paper), drawn with equal aspect ratio into a sub-area, with an
//! optional label. Used for inset profiles and for the cells of phase diagrams.

use super::colormap::region_color;
use super::drawing_error;
use super::font::{ensure_font, FONT};
use crate::error::{Error, Result};
use crate::mesh::Region;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// A polyline through region-labelled points. A segment is drawn in the aperture colour if
/// either end is aperture (so a one-vertex-wide aperture still shows), otherwise exine.
#[derive(Clone, Debug, PartialEq)]
pub struct Polyline {
    pub points: Vec<([f64; 2], Region)>,
    /// Join the last point back to the first (a section through a closed shell).
    pub closed: bool,
}

/// What to draw in one cross-section cell.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    pub polylines: Vec<Polyline>,
    /// Isolated dots.
    pub points: Vec<([f64; 2], Region)>,
    /// Text in the top-left corner of the cell (space is reserved for it).
    pub label: Option<String>,
    /// `(center, half_extent)` of the square region of the plane shown; `None`: fitted to
    /// the data. Fix it to draw several sections at one scale (a phase diagram).
    pub window: Option<([f64; 2], f64)>,
    pub line_width: u32,
    pub point_radius: u32,
    /// Draw a thin grey frame around the cell.
    pub frame: bool,
    pub font_size: u32,
}

impl Default for Section {
    fn default() -> Self {
        Section {
            polylines: Vec::new(),
            points: Vec::new(),
            label: None,
            window: None,
            line_width: 2,
            point_radius: 2,
            frame: false,
            font_size: 12,
        }
    }
}

impl Section {
    pub fn new() -> Self {
        Section::default()
    }

    pub fn polyline(mut self, points: Vec<([f64; 2], Region)>, closed: bool) -> Self {
        self.polylines.push(Polyline { points, closed });
        self
    }

    pub fn points(mut self, points: Vec<([f64; 2], Region)>) -> Self {
        self.points.extend(points);
        self
    }

    pub fn label(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }

    pub fn window(mut self, center: [f64; 2], half_extent: f64) -> Self {
        self.window = Some((center, half_extent));
        self
    }

    pub fn frame(mut self, on: bool) -> Self {
        self.frame = on;
        self
    }

    /// The `(center, half_extent)` used: the given window or the data's bounding square.
    fn resolved_window(&self) -> Result<([f64; 2], f64)> {
        if let Some((c, h)) = self.window {
            if !(h.is_finite() && h > 0.0 && c.iter().all(|v| v.is_finite())) {
                return Err(Error::param(
                    "section window",
                    format!("{c:?} ± {h}"),
                    "must be finite with a positive extent",
                ));
            }
            return Ok((c, h));
        }
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        let all = self
            .polylines
            .iter()
            .flat_map(|l| l.points.iter())
            .chain(self.points.iter());
        for (p, _) in all.filter(|(p, _)| p[0].is_finite() && p[1].is_finite()) {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if !lo[0].is_finite() {
            return Ok(([0.0, 0.0], 1.0));
        }
        let half = 0.5 * (hi[0] - lo[0]).max(hi[1] - lo[1]);
        let half = if half > 0.0 { half } else { 1.0 };
        Ok(([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])], half))
    }
}

/// Draw `section` into `area`: equal scale on both axes, the window centred in the area
/// (below the label, if any) with a small margin; nothing outside the area is drawn.
pub fn draw_section<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    section: &Section,
) -> Result<()> {
    ensure_font();
    let (w, h) = area.dim_in_pixel();
    let label_h = if section.label.is_some() {
        section.font_size + 6
    } else {
        0
    };
    if section.frame {
        area.draw(&Rectangle::new(
            [(0, 0), (w as i32 - 1, h as i32 - 1)],
            RGBColor(190, 190, 190).stroke_width(1),
        ))
        .map_err(drawing_error("section frame"))?;
    }
    if let Some(label) = &section.label {
        let style = TextStyle::from((FONT, section.font_size).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Top));
        area.draw(&Text::new(label.as_str(), (4, 3), style))
            .map_err(drawing_error("section label"))?;
    }
    let (center, half) = section.resolved_window()?;
    let body_h = h.saturating_sub(label_h);
    let pad = 0.06 * f64::from(w.min(body_h)) + f64::from(section.line_width);
    let side = (f64::from(w.min(body_h)) - 2.0 * pad).max(1.0);
    let scale = 0.5 * side / half;
    let (ox, oy) = (
        0.5 * f64::from(w),
        f64::from(label_h) + 0.5 * f64::from(body_h),
    );
    let px = |p: [f64; 2]| {
        (
            (ox + scale * (p[0] - center[0])).round() as i32,
            (oy - scale * (p[1] - center[1])).round() as i32,
        )
    };
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();

    for line in &section.polylines {
        let n = line.points.len();
        let segments = if line.closed && n > 2 {
            n
        } else {
            n.saturating_sub(1)
        };
        // Consecutive segments of one colour become one path.
        let mut run: Vec<(i32, i32)> = Vec::new();
        let mut run_region = Region::Exine;
        for s in 0..segments {
            let (a, ra) = line.points[s];
            let (b, rb) = line.points[(s + 1) % n];
            if !(finite(&a) && finite(&b)) {
                flush(area, &mut run, run_region, section.line_width)?;
                continue;
            }
            let region = if ra == Region::Aperture || rb == Region::Aperture {
                Region::Aperture
            } else {
                Region::Exine
            };
            if region != run_region || run.is_empty() {
                flush(area, &mut run, run_region, section.line_width)?;
                run_region = region;
                run.push(px(a));
            }
            run.push(px(b));
        }
        flush(area, &mut run, run_region, section.line_width)?;
    }
    for (p, region) in section.points.iter().filter(|(p, _)| finite(p)) {
        area.draw(&Circle::new(
            px(*p),
            section.point_radius,
            region_color(*region).filled(),
        ))
        .map_err(drawing_error("section point"))?;
    }
    Ok(())
}

fn flush<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &mut Vec<(i32, i32)>,
    region: Region,
    width: u32,
) -> Result<()> {
    if run.len() > 1 {
        area.draw(&PathElement::new(
            std::mem::take(run),
            region_color(region).stroke_width(width),
        ))
        .map_err(drawing_error("section line"))?;
    }
    run.clear();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::colormap::{APERTURE, EXINE};
    use crate::render::figure::{fnv1a64, render_rgb, render_svg, Draw};

    /// A circle of radius `r` with an aperture on the arc near +x: a sphere's section.
    pub(crate) fn ring(r: f64, n: usize) -> Vec<([f64; 2], Region)> {
        (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                let region = if t.cos() > 0.8 {
                    Region::Aperture
                } else {
                    Region::Exine
                };
                ([r * t.cos(), 0.6 * r * t.sin()], region)
            })
            .collect()
    }

    struct Cells(Vec<Section>);

    impl Draw for Cells {
        fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
            for (cell, s) in area.split_evenly((1, self.0.len())).iter().zip(&self.0) {
                draw_section(cell, s)?;
            }
            Ok(())
        }
    }

    /// Example cells for looking at by eye: `cargo test --lib render::section -- --ignored`;
    /// writes `section_cells.{svg,png}` to `$POLLEN_RENDER_OUT` or the temp directory.
    #[test]
    #[ignore = "writes files for visual inspection"]
    fn gallery() {
        struct Sheet;
        impl Draw for Sheet {
            fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
                let (cells, bar) = area.split_horizontally(area.dim_in_pixel().0 - 90);
                for (k, cell) in cells.split_evenly((2, 3)).iter().enumerate() {
                    let squash = 1.0 - 0.15 * k as f64;
                    let pts: Vec<_> = ring(1.0, 64)
                        .into_iter()
                        .map(|(p, r)| {
                            (
                                [
                                    p[0],
                                    p[1] * squash / 0.6 * if p[0] > 0.3 { 0.4 } else { 1.0 },
                                ],
                                r,
                            )
                        })
                        .collect();
                    let s = Section::new()
                        .polyline(pts, true)
                        .window([0.0, 0.0], 1.1)
                        .frame(true)
                        .label(format!("V/V0 = {:.2}", squash));
                    draw_section(cell, &s)?;
                }
                crate::render::colorbar::draw_colorbar(
                    &bar,
                    crate::render::colormap::diverging,
                    -0.2,
                    0.2,
                    "strain",
                    12,
                )
            }
        }
        let dir = std::env::var_os("POLLEN_RENDER_OUT")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(std::env::temp_dir);
        crate::render::write_figure(&dir.join("section_cells"), (540, 300), &Sheet).expect("cells");
    }

    #[test]
    fn equal_aspect_and_region_colours() {
        let s = Section::new()
            .polyline(ring(1.0, 48), true)
            .label("V/V0 = 0.8")
            .frame(true);
        let cells = Cells(vec![
            s.clone(),
            Section::new().points(ring(1.0, 12)).window([0.0, 0.0], 2.0),
        ]);
        let svg = render_svg(&cells, (240, 120)).expect("svg");
        let hex = |c: RGBColor| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
        assert!(svg.contains(&hex(APERTURE)) && svg.contains(&hex(EXINE)));
        assert!(svg.contains("V/V0 = 0.8"));
        // The ellipse is 2 wide and 1.2 tall: equal scale means the drawn width is 1/0.6 of
        // the drawn height.
        let rgb = render_rgb(
            &Cells(vec![Section::new().polyline(ring(1.0, 96), true)]),
            (200, 200),
        )
        .expect("raster");
        let (mut x0, mut x1, mut y0, mut y1) = (200, 0, 200, 0);
        for y in 0..200 {
            for x in 0..200 {
                if rgb[3 * (y * 200 + x) + 1] < 160 {
                    (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
                }
            }
        }
        let ratio = (x1 - x0) as f64 / (y1 - y0) as f64;
        assert!((ratio - 1.0 / 0.6).abs() < 0.08, "aspect {ratio}");
        assert_eq!(
            fnv1a64(&rgb),
            fnv1a64(
                &render_rgb(
                    &Cells(vec![Section::new().polyline(ring(1.0, 96), true)]),
                    (200, 200)
                )
                .expect("raster")
            )
        );
    }

    #[test]
    fn bad_window_is_rejected() {
        let s = Section::new()
            .polyline(ring(1.0, 8), true)
            .window([0.0, 0.0], 0.0);
        assert!(render_svg(&Cells(vec![s]), (50, 50)).is_err());
        // Empty sections draw nothing and do not fail.
        assert!(render_svg(&Cells(vec![Section::new()]), (50, 50)).is_ok());
    }
}
