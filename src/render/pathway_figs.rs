//! The figures drawn from `fold` run directories: the paper's Fig. 2 (one drying pathway with
//! shape insets) and Fig. 5 (three pathways compared, with the equatorial aperture length).
//!
//! - [`fig2`]: four panels against Delta V/V0 — (a) `(u_x + u_y)/4R0`, (b) `u_z/2R0`,
//!   (c) the elongation `2u_z/(u_x + u_y)`, (d) `E/rho_ex` — from the pathway rows of
//!   `pathway.csv`, and under them one column per saved shape: the 3D shape in its bounding
//!   box (perspective) coloured by mean curvature over the shape's own range, with a colour
//!   key, and the paper's equatorial cross-section (vertices with `|z - z_c| < 0.04 R0`,
//!   apertures red, exine black; the exact plane section as thin lines underneath).
//! - [`fig5`]: three pathways as solid, dotted and dashed lines in colour-blind-safe colours —
//!   (a) `(u_x + u_y)/4R0`, (b) `u_z/2R0`, (c) the total equatorial length of the apertures over
//!   its hydrated value `R0 phi_ap` (computed from the saved shapes, so the run should save
//!   the shape at every volume) — and the cross-sections of the third run at its saved volumes.
//!
//! Unconverged steps are drawn with hollow markers and counted in a note; they are never
//! dropped or drawn as if they were fine. Each figure has a summary ([`Fig2Summary`],
//! [`Fig5Summary`]) of the numbers drawn, written as the parameters of the provenance sidecar
//! `<stem>.json`. The picture holds no paths, dates or other run-time details, so the SVG is
//! a function of the run directories' contents only.

use super::colormap::OKABE_ITO;
use super::drawing_error;
use super::figure::{write_figure, Draw, FigureOutput};
use super::font::{ensure_font, FONT};
use super::insets::{band_section, curvature_colors, draw_range_key, section_extent, ShapeInset};
use super::plot::{draw_grid, Dash, Panel, Series, TickFormat, VLine};
use super::provenance::Provenance;
use super::run_data::{spread, RunData, ShapeData};
use super::section::draw_section;
use super::shade::View;
use crate::aperture::ApertureSpec;
use crate::error::{Error, Result};
use crate::mesh::norm;
use crate::mesh::sub;
use crate::rundir::Row;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Default size of Fig. 2 in pixels.
pub const FIG2_SIZE: (u32, u32) = (1400, 1360);
/// Default size of Fig. 5 in pixels.
pub const FIG5_SIZE: (u32, u32) = (1500, 820);
/// At most this many shape columns under Fig. 2 (evenly spread over the saved shapes).
pub const FIG2_MAX_INSETS: usize = 5;
/// At most this many cross-sections under Fig. 5.
pub const FIG5_MAX_INSETS: usize = 7;
/// A pathway curve: (Delta V/V0, value, converged) per point.
pub type Curve = Vec<(f64, f64, bool)>;

/// Colour of warnings in the picture (unconverged insets, missing shapes): vermillion.
pub(crate) const WARN: RGBColor = OKABE_ITO[1];

/// The x-axis label of every pathway panel.
pub(crate) const DV_LABEL: &str = "ΔV/V₀";

/// Line colour, pattern and width of the i-th pathway of Fig. 5 (the paper's order: full,
/// dotted, dashed): black, blue, vermillion (Okabe-Ito).
pub(crate) fn style_of(i: usize) -> (RGBColor, Dash, u32) {
    match i % 3 {
        0 => (OKABE_ITO[6], Dash::Solid, 2),
        1 => (OKABE_ITO[0], Dash::Dotted, 3),
        _ => (OKABE_ITO[1], Dash::Dashed, 2),
    }
}

// ------------------------------------------------------------------------------------------
// Summaries
// ------------------------------------------------------------------------------------------

/// One pathway row as drawn.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PathwayPoint {
    pub dv: f64,
    pub direction: String,
    pub converged: bool,
    /// (u_x + u_y)/4R0.
    pub eq_size: f64,
    /// u_z/2R0.
    pub z_size: f64,
    /// 2u_z/(u_x + u_y).
    pub elongation: f64,
    /// E/rho_ex.
    pub energy: f64,
}

/// One shape inset as drawn.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InsetSummary {
    /// Target Delta V/V0 (from the file name).
    pub dv: f64,
    pub direction: String,
    /// Whether its pathway row converged (`None`: no row).
    pub converged: Option<bool>,
    /// (V0 - V)/V0 of the shape itself.
    pub dv_measured: f64,
    /// Range of H R0 shown by the colour map (3D insets only).
    pub h_min: f64,
    pub h_max: f64,
    /// Band vertices drawn (aperture, exine).
    pub band_aperture: usize,
    pub band_exine: usize,
    pub eq_size: f64,
    pub z_size: f64,
    /// Equatorial aperture length over R0 phi_ap (`None` without colpi).
    pub aperture_length_scaled: Option<f64>,
}

/// What identifies a run in a summary: no paths (summaries are snapshot-tested), the run
/// directory's last component only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Legend label.
    pub label: String,
    /// Name of the run directory (last path component).
    pub run: String,
    pub gamma: f64,
    pub f: f64,
    pub apertures: String,
    pub mesh_vertices: usize,
    pub r2: f64,
    pub git_revision: String,
    /// Pathway rows drawn, and how many of them come from the backward sweep.
    pub steps: usize,
    pub backward_steps: usize,
    /// Delta V/V0 of the unconverged rows drawn (hollow markers).
    pub unconverged_dv: Vec<f64>,
    pub first: PathwayPoint,
    pub last: PathwayPoint,
}

/// The numbers of Fig. 2.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fig2Summary {
    pub figure: String,
    pub run: RunSummary,
    /// Largest elongation on the pathway and where.
    pub max_elongation: f64,
    pub max_elongation_dv: f64,
    /// Saved shapes in the run directory, and the ones drawn.
    pub saved_shapes: usize,
    pub insets: Vec<InsetSummary>,
}

/// One pathway of Fig. 5.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fig5Run {
    pub run: RunSummary,
    /// (Delta V/V0, aperture length / R0 phi_ap) at every saved shape (panel c).
    pub aperture_length: Vec<[f64; 2]>,
    /// The same ratio for the rest mesh (its polygonal section is a little off 1).
    pub aperture_length_rest: Option<f64>,
}

/// The numbers of Fig. 5.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fig5Summary {
    pub figure: String,
    pub runs: Vec<Fig5Run>,
    /// Delta V/V0 of the vertical dashed line ([`Fig5Options::mark_dv`]).
    pub mark_dv: Option<f64>,
    /// The cross-section insets: run index and their summaries.
    pub inset_run: usize,
    pub insets: Vec<InsetSummary>,
}

pub(crate) fn point(r: &Row, rho_ex: f64) -> PathwayPoint {
    PathwayPoint {
        dv: r.dv,
        direction: r.direction.clone(),
        converged: r.converged,
        eq_size: r.eq_size,
        z_size: r.z_size,
        elongation: r.elongation,
        energy: r.energy / rho_ex,
    }
}

pub(crate) fn run_summary(run: &RunData, label: &str, rows: &[Row]) -> Result<RunSummary> {
    let rho = if run.info.rho_ex > 0.0 {
        run.info.rho_ex
    } else {
        1.0
    };
    let (Some(first), Some(last)) = (rows.first(), rows.last()) else {
        return Err(Error::Mismatch(format!(
            "{}: no pathway rows are marked on_pathway",
            run.dir.display()
        )));
    };
    Ok(RunSummary {
        label: label.to_string(),
        run: run
            .dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        gamma: run.info.material.gamma,
        f: run.info.material.f,
        apertures: apertures_text(&run.info.apertures),
        mesh_vertices: run.info.mesh_stats.vertices,
        r2: run.info.mesh_stats.r2,
        git_revision: run.info.git_revision.clone(),
        steps: rows.len(),
        backward_steps: rows.iter().filter(|r| r.direction != "forward").count(),
        unconverged_dv: rows.iter().filter(|r| !r.converged).map(|r| r.dv).collect(),
        first: point(first, rho),
        last: point(last, rho),
    })
}

pub(crate) fn inset_summary(s: &ShapeData, colpi: bool) -> InsetSummary {
    let d = &s.descriptors;
    let (_, (h_min, h_max)) = curvature_colors(&d.curvature.h_r0);
    InsetSummary {
        dv: s.saved.dv,
        direction: s.saved.direction.clone(),
        converged: s.saved.converged,
        dv_measured: d.dv_over_v0,
        h_min,
        h_max,
        band_aperture: d.band.n_aperture,
        band_exine: d.band.n_exine,
        eq_size: d.bbox.eq_size,
        z_size: d.bbox.z_size,
        aperture_length_scaled: colpi.then_some(d.section.aperture_length_scaled),
    }
}

/// "n = 3 colpi, A_ap/A₀ = 1/3" and the like.
pub(crate) fn apertures_text(spec: &ApertureSpec) -> String {
    match spec {
        ApertureSpec::None => "no apertures".to_string(),
        ApertureSpec::Colpi { n, area, psi } => {
            let kind = if psi.0.is_infinite() {
                if *n == 1 {
                    "colpus".to_string()
                } else {
                    "colpi".to_string()
                }
            } else {
                format!("apertures with Ψ = {}", psi.0)
            };
            format!("n = {n} {kind}, A_ap/A₀ = {}", fraction(*area))
        }
        ApertureSpec::Caps {
            centres_deg,
            radius_deg,
        } => format!("{} caps of radius {radius_deg}°", centres_deg.len()),
    }
}

/// `x` as "p/q" if it is one with q <= 12 (to 1e-9), else with 3 decimals.
fn fraction(x: f64) -> String {
    for q in 1..=12u32 {
        let p = (x * f64::from(q)).round();
        if (p / f64::from(q) - x).abs() < 1e-9 {
            return if q == 1 {
                format!("{p}")
            } else {
                format!("{p}/{q}")
            };
        }
    }
    format!("{x:.3}")
}

pub(crate) fn dv_text(dv: f64) -> String {
    format!("{DV_LABEL} = {dv:.2}")
}

// ------------------------------------------------------------------------------------------
// Series with converged (filled) and unconverged (hollow) markers
// ------------------------------------------------------------------------------------------

/// A pathway curve as plot series: the line through every point, filled markers on the
/// converged points (if `markers`), and hollow markers (a coloured disc with a white centre,
/// drawn last so they stand out) on the unconverged ones. Marker-only series hold isolated
/// points separated by NaN, which [`Panel`] draws as separate one-point runs (dots, no line).
pub(crate) fn pathway_series(
    name: &str,
    points: &[(f64, f64, bool)],
    (color, dash, width): (RGBColor, Dash, u32),
    markers: bool,
) -> Vec<Series> {
    let isolated = |keep: bool| -> Vec<(f64, f64)> {
        points
            .iter()
            .filter(|p| p.2 == keep)
            .flat_map(|p| [(p.0, p.1), (f64::NAN, f64::NAN)])
            .collect()
    };
    let mut out = vec![
        Series::new(name, points.iter().map(|p| (p.0, p.1)).collect())
            .color(color)
            .dash(dash)
            .width(width),
    ];
    if markers {
        out.push(
            Series::new("", isolated(true))
                .color(color)
                .width(1)
                .markers(true),
        );
    }
    let bad = isolated(false);
    if !bad.is_empty() {
        // Radius = width + 2 (see plot.rs): a 5 px disc with a 3 px white centre.
        out.push(
            Series::new("", bad.clone())
                .color(color)
                .width(3)
                .markers(true),
        );
        out.push(Series::new("", bad).color(WHITE).width(1).markers(true));
    }
    out
}

/// One entry of a key row (drawn under the panels, where it cannot hide data).
#[derive(Clone, Debug)]
pub(crate) enum KeyItem {
    /// A 30 px sample of a pathway's line style, and its label.
    Line((RGBColor, Dash, u32), String),
    /// A marker as the panels draw it (filled: converged step; hollow: unconverged).
    Marker {
        color: RGBColor,
        hollow: bool,
        label: String,
    },
    /// Plain text.
    Text(String),
}

/// Length of a key's line sample in pixels.
const KEY_LINE: i32 = 30;

/// The key items that explain the markers: a filled and, if any, a hollow one.
pub(crate) fn marker_key(color: RGBColor, unconverged: usize, steps: usize) -> Vec<KeyItem> {
    let mut items = vec![KeyItem::Marker {
        color,
        hollow: false,
        label: "converged step".into(),
    }];
    if unconverged == 0 {
        items.push(KeyItem::Text(format!("(all {steps} steps converged)")));
    } else {
        items.push(KeyItem::Marker {
            color,
            hollow: true,
            label: format!("not converged ({unconverged} of {steps} steps)"),
        });
    }
    items
}

/// Draw `items` from the top of `area` in rows of `fs + 10` pixels, each row centred, as many
/// items to a row as fit (an item wider than the area gets a row of its own). A new row is
/// also started at every `KeyItem::Text` following a `KeyItem::Line` (line samples form their
/// own row). Returns the height used.
pub(crate) fn draw_key<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    items: &[KeyItem],
    fs: u32,
) -> Result<u32> {
    let err = || drawing_error("key");
    let font = TextStyle::from((FONT, fs).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    let label = |k: &KeyItem| match k {
        KeyItem::Line(_, l) | KeyItem::Text(l) => l.clone(),
        KeyItem::Marker { label, .. } => label.clone(),
    };
    let lead = |k: &KeyItem| match k {
        KeyItem::Line(..) => KEY_LINE + 6,
        KeyItem::Marker { .. } => 16,
        KeyItem::Text(_) => 0,
    };
    let mut widths = Vec::with_capacity(items.len());
    for k in items {
        let (tw, _) = area.estimate_text_size(&label(k), &font).map_err(err())?;
        widths.push(lead(k) + tw as i32);
    }
    let gap = 2 * fs as i32;
    let (w, _) = area.dim_in_pixel();
    // Greedy packing into rows.
    let mut rows: Vec<Vec<usize>> = Vec::new();
    let mut used = 0;
    for (i, k) in items.iter().enumerate() {
        let after_lines =
            i > 0 && matches!(items[i - 1], KeyItem::Line(..)) && !matches!(k, KeyItem::Line(..));
        match rows.last_mut() {
            Some(row) if !after_lines && used + gap + widths[i] <= w as i32 => {
                row.push(i);
                used += gap + widths[i];
            }
            _ => {
                rows.push(vec![i]);
                used = widths[i];
            }
        }
    }
    let row_h = fs + 10;
    for (r, row) in rows.iter().enumerate() {
        let total: i32 = row.iter().map(|&i| widths[i]).sum::<i32>() + gap * (row.len() as i32 - 1);
        let mut x = ((w as i32 - total) / 2).max(0);
        let y = (r as u32 * row_h + row_h / 2) as i32;
        for &i in row {
            let k = &items[i];
            match k {
                KeyItem::Line((color, dash, lw), _) => {
                    let style = color.stroke_width(*lw);
                    let (on, off) = match dash {
                        Dash::Solid => (KEY_LINE, 0),
                        Dash::Dashed => (4 * *lw as i32 + 3, 2 * *lw as i32 + 3),
                        Dash::Dotted => ((*lw as i32).max(2), 2 * *lw as i32 + 2),
                    };
                    let mut a = 0;
                    while a < KEY_LINE {
                        let b = (a + on).min(KEY_LINE);
                        area.draw(&PathElement::new(vec![(x + a, y), (x + b, y)], style))
                            .map_err(err())?;
                        a = b + off.max(1);
                    }
                }
                KeyItem::Marker { color, hollow, .. } => {
                    let c = (x + 6, y);
                    if *hollow {
                        area.draw(&Circle::new(c, 5, color.filled()))
                            .map_err(err())?;
                        area.draw(&Circle::new(c, 3, WHITE.filled()))
                            .map_err(err())?;
                    } else {
                        area.draw(&Circle::new(c, 3, color.filled()))
                            .map_err(err())?;
                    }
                }
                KeyItem::Text(_) => {}
            }
            area.draw(&Text::new(label(k), (x + lead(k), y), font.clone()))
                .map_err(err())?;
            x += widths[i] + gap;
        }
    }
    Ok(rows.len() as u32 * row_h + 4)
}

// ------------------------------------------------------------------------------------------
// Shared drawing helpers
// ------------------------------------------------------------------------------------------

/// Draw one line of text centred horizontally on `x` with its top at `y`.
pub(crate) fn text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &str,
    (x, y): (i32, i32),
    size: u32,
    color: RGBColor,
    bold: bool,
) -> Result<()> {
    let anchor = Pos::new(HPos::Center, VPos::Top);
    let font = if bold {
        (FONT, size).into_font().style(FontStyle::Bold)
    } else {
        (FONT, size).into_font()
    };
    let style = TextStyle::from(font).color(&color).pos(anchor);
    area.draw(&Text::new(s.to_string(), (x, y), style))
        .map_err(drawing_error("figure text"))
}

/// Common scale of 3D insets: the largest distance of a vertex from its shape's bounding-box
/// centre, over all shapes.
pub(crate) fn common_radius(shapes: &[ShapeData]) -> f64 {
    shapes
        .iter()
        .map(|s| {
            let b = &s.descriptors.bbox;
            let c = [
                0.5 * (b.min[0] + b.max[0]),
                0.5 * (b.min[1] + b.max[1]),
                0.5 * (b.min[2] + b.max[2]),
            ];
            s.mesh
                .positions
                .iter()
                .map(|&p| norm(sub(p, c)))
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

/// Common half-width of the section windows: the largest extent over all shapes, plus 5 %.
pub(crate) fn common_half_window(shapes: &[ShapeData]) -> f64 {
    let e = shapes
        .iter()
        .map(|s| section_extent(&s.descriptors))
        .fold(0.0, f64::max);
    if e > 0.0 {
        1.05 * e
    } else {
        1.0
    }
}

/// Label of an inset column: the volume, and "(not converged)" in red if its step did not.
pub(crate) fn inset_label(s: &ShapeData) -> (String, RGBColor) {
    match s.saved.converged {
        Some(false) => (format!("{} (not converged)", dv_text(s.saved.dv)), WARN),
        _ => (dv_text(s.saved.dv), BLACK),
    }
}

/// The view of the 3D insets: from the side of the first aperture's centre line, turned by
/// 30 degrees so that the neighbouring aperture shows too, slightly from above, in perspective.
pub(crate) fn inset_view(run: &RunData, center: [f64; 3], radius: f64) -> View {
    let az = match run.layout() {
        Ok(Some(l)) => l.centre(0).to_degrees() + 30.0,
        _ => -60.0,
    };
    View::new(az, 20.0).perspective(5.0).fixed(center, radius)
}

// ------------------------------------------------------------------------------------------
// Fig. 2
// ------------------------------------------------------------------------------------------

/// Fig. 2 read from a run directory, ready to draw at any size.
#[derive(Clone, Debug)]
pub struct Fig2 {
    pub run: RunData,
    /// The pathway rows drawn (see [`RunData::pathway`]).
    pub rows: Vec<Row>,
    /// The shapes of the inset columns.
    pub shapes: Vec<ShapeData>,
    pub summary: Fig2Summary,
    /// Tick-label font size in pixels (titles and labels scale from it).
    pub font_size: u32,
    /// Also draw the exact plane section under the band vertices.
    pub section_loops: bool,
}

impl Fig2 {
    /// Read the run directory: pathway rows, and the saved shapes (at most
    /// [`FIG2_MAX_INSETS`], evenly spread) with their descriptors.
    pub fn read(run_dir: &Path) -> Result<Fig2> {
        let run = RunData::read(run_dir)?;
        let rows: Vec<Row> = run.pathway().into_iter().cloned().collect();
        let saved = run.saved_shapes()?;
        let shapes = run.shapes(&spread(&saved, FIG2_MAX_INSETS))?;
        let label = run.label();
        let (max_elongation, max_elongation_dv) = rows.iter().map(|r| (r.elongation, r.dv)).fold(
            (f64::NEG_INFINITY, f64::NAN),
            |a, b| {
                if b.0 > a.0 {
                    b
                } else {
                    a
                }
            },
        );
        let colpi = run.layout()?.is_some();
        let summary = Fig2Summary {
            figure: "fig2".to_string(),
            run: run_summary(&run, &label, &rows)?,
            max_elongation,
            max_elongation_dv,
            saved_shapes: saved.len(),
            insets: shapes.iter().map(|s| inset_summary(s, colpi)).collect(),
        };
        Ok(Fig2 {
            run,
            rows,
            shapes,
            summary,
            font_size: 15,
            section_loops: true,
        })
    }

    /// The four pathway panels (a)-(d).
    pub fn panels(&self) -> Vec<Panel> {
        let rho = if self.run.info.rho_ex > 0.0 {
            self.run.info.rho_ex
        } else {
            1.0
        };
        let curve = |f: &dyn Fn(&Row) -> f64| -> Curve {
            self.rows
                .iter()
                .map(|r| (r.dv, f(r), r.converged))
                .collect()
        };
        let style = (OKABE_ITO[0], Dash::Solid, 2);
        let specs: [(&str, &str, Curve); 4] = [
            (
                "equatorial size",
                "(u_x + u_y) / 4R₀",
                curve(&|r| r.eq_size),
            ),
            ("polar size", "u_z / 2R₀", curve(&|r| r.z_size)),
            ("elongation", "2u_z / (u_x + u_y)", curve(&|r| r.elongation)),
            ("elastic energy", "E / ρ_ex", curve(&|r| r.energy / rho)),
        ];
        specs
            .into_iter()
            .map(|(title, y, pts)| {
                let mut p = Panel::new(DV_LABEL, y)
                    .title(title)
                    .legend(None)
                    .ticks(TickFormat::Fixed(2), TickFormat::Auto);
                for s in pathway_series("", &pts, style, true) {
                    p = p.series(s);
                }
                for s in &self.shapes {
                    p = p.vline(
                        VLine::new(s.saved.dv)
                            .color(RGBColor(170, 170, 170))
                            .dash(Dash::Dotted),
                    );
                }
                p.font_size = self.font_size;
                p
            })
            .collect()
    }

    /// The key under the panels.
    fn key(&self) -> Vec<KeyItem> {
        let unconverged = self.rows.iter().filter(|r| !r.converged).count();
        let mut items = marker_key(OKABE_ITO[0], unconverged, self.rows.len());
        if !self.shapes.is_empty() {
            items.push(KeyItem::Text(
                "dotted vertical lines: volumes of the shapes below".into(),
            ));
        }
        items
    }

    fn header(&self) -> String {
        let i = &self.run.info;
        format!(
            "{}, {}; mesh (R₀/a)² = {:.1}, {} vertices",
            self.run.label(),
            apertures_text(&i.apertures),
            i.mesh_stats.r2,
            i.mesh_stats.vertices
        )
    }

    fn draw_insets<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        let fs = self.font_size;
        let (w, h) = area.dim_in_pixel();
        let line_h = fs + 8;
        text(
            area,
            "3D shapes in their bounding boxes, coloured by mean curvature H R₀ \
             (each shape from its own minimum, dark blue, to its maximum, yellow)",
            (w as i32 / 2, 2),
            fs,
            BLACK,
            false,
        )?;
        let body = area.margin(line_h as i32, 0, 0, 0);
        let (_, bh) = body.dim_in_pixel();
        // Column: label, 3D shape, key, caption of the sections, section.
        let label_h = fs + 8;
        let key_h = fs + 10;
        let caption_h = line_h;
        let free = bh.saturating_sub(label_h + key_h + caption_h);
        let shape_h = free / 2;
        let cols = body.split_evenly((1, self.shapes.len().max(1)));
        let radius = common_radius(&self.shapes);
        let half = common_half_window(&self.shapes);
        for (cell, s) in cols.iter().zip(&self.shapes) {
            let (cw, _) = cell.dim_in_pixel();
            let (label, color) = inset_label(s);
            text(cell, &label, (cw as i32 / 2, 2), fs + 1, color, true)?;
            let (_, rest) = cell.split_vertically(label_h);
            let (shape_area, rest) = rest.split_vertically(shape_h);
            let (key_area, rest) = rest.split_vertically(key_h);
            let (_, section_area) = rest.split_vertically(caption_h);
            let d = &s.descriptors;
            let (colors, range) = curvature_colors(&d.curvature.h_r0);
            let b = &d.bbox;
            let center = [
                0.5 * (b.min[0] + b.max[0]),
                0.5 * (b.min[1] + b.max[1]),
                0.5 * (b.min[2] + b.max[2]),
            ];
            ShapeInset {
                mesh: &s.mesh,
                vertex_colors: &colors,
                bbox: Some(b),
                view: inset_view(&self.run, center, radius),
            }
            .draw(&shape_area)?;
            draw_range_key(&key_area, "H R₀", range, fs.saturating_sub(2).max(8))?;
            let mut sec = band_section(d, self.section_loops).window([0.0, 0.0], half);
            sec.font_size = fs;
            draw_section(&section_area, &sec)?;
        }
        let caption = if self.section_loops {
            "equatorial sections: vertices with |z − z_c| < 0.04 R₀ (dots) and the exact \
             plane section z = z_c (lines); apertures red, exine black"
        } else {
            "equatorial sections: vertices with |z − z_c| < 0.04 R₀; apertures red, exine black"
        };
        let caption_y = (line_h + label_h + shape_h + key_h + 2) as i32;
        if h as i32 > caption_y {
            text(area, caption, (w as i32 / 2, caption_y), fs, BLACK, false)?;
        }
        Ok(())
    }
}

impl Draw for Fig2 {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure_font();
        let fs = self.font_size;
        let (w, _) = area.dim_in_pixel();
        let header_h = fs + 14;
        text(
            area,
            &self.header(),
            (w as i32 / 2, 6),
            fs + 2,
            BLACK,
            false,
        )?;
        let body = area.margin(header_h as i32, 4, 6, 6);
        let (_, bh) = body.dim_in_pixel();
        let plots_h = if self.shapes.is_empty() {
            bh.saturating_sub(3 * fs + 32)
        } else {
            bh * 56 / 100
        };
        let (plots, rest) = body.split_vertically(plots_h);
        draw_grid(&plots, 2, &self.panels(), true)?;
        let used = draw_key(&rest, &self.key(), fs)?;
        let rest = rest.margin(used as i32, 0, 0, 0);
        if self.shapes.is_empty() {
            let (sw, _) = rest.dim_in_pixel();
            return text(
                &rest,
                "no saved shapes in the run directory (shapes/): shape insets omitted",
                (sw as i32 / 2, 2),
                fs,
                WARN,
                false,
            );
        }
        self.draw_insets(&rest)
    }
}

/// Draw Fig. 2 of the run directory `run_dir` ([`Fig2`] at [`FIG2_SIZE`]) and write
/// `<out_stem>.svg`, `.png` and the provenance sidecar `.json` (inputs: run.json,
/// pathway.csv, rest.ply and the shapes drawn; parameters: the [`Fig2Summary`]).
pub fn fig2(run_dir: &Path, out_stem: &Path) -> Result<FigureOutput> {
    let fig = Fig2::read(run_dir)?;
    let out = write_figure(out_stem, FIG2_SIZE, &fig)?;
    let mut inputs = vec![run_dir.join("run.json"), run_dir.join("pathway.csv")];
    if !fig.shapes.is_empty() {
        inputs.push(run_dir.join("rest.ply"));
        inputs.extend(fig.shapes.iter().map(|s| s.saved.path.clone()));
    }
    write_provenance("fig2", &inputs, &fig.summary, &out, out_stem)?;
    Ok(out)
}

pub(crate) fn write_provenance<T: Serialize>(
    name: &str,
    inputs: &[PathBuf],
    summary: &T,
    out: &FigureOutput,
    stem: &Path,
) -> Result<()> {
    let mut p = Provenance::new(name);
    for i in inputs {
        p = p.input(i)?;
    }
    let params = serde_json::to_value(summary)
        .map_err(|e| Error::Numerical(format!("summary of {name}: {e}")))?;
    p.parameters(params).output(out).write(stem)?;
    Ok(())
}

// ------------------------------------------------------------------------------------------
// Fig. 5
// ------------------------------------------------------------------------------------------

/// Choices of Fig. 5 beyond the run directories.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Fig5Options {
    /// Draw a vertical dashed line at this Delta V/V0 in every panel (the paper marks 0.18,
    /// where its two f = 0.01 pathways begin to differ markedly). `None`: no line. Where that
    /// happens is a judgement on the curves, so it is the caller's to make, not computed.
    pub mark_dv: Option<f64>,
    /// What the line means, for the key under the panels (may be empty).
    pub mark_label: String,
    /// Index of the run whose cross-sections are drawn; `None`: the third (or the last).
    pub inset_run: Option<usize>,
}

/// One pathway of Fig. 5 with everything drawn from it.
#[derive(Clone, Debug)]
pub struct Fig5Pathway {
    pub label: String,
    pub run: RunData,
    pub rows: Vec<Row>,
    /// Every saved shape's (dv, aperture length / R0 phi_ap, converged).
    pub aperture_length: Curve,
    /// Files read for panel (c).
    pub shape_files: Vec<PathBuf>,
}

/// Fig. 5 read from three (or any number of) run directories.
#[derive(Clone, Debug)]
pub struct Fig5 {
    pub pathways: Vec<Fig5Pathway>,
    /// Cross-section insets (of the last pathway, at most [`FIG5_MAX_INSETS`]).
    pub insets: Vec<ShapeData>,
    pub summary: Fig5Summary,
    pub options: Fig5Options,
    pub font_size: u32,
    pub section_loops: bool,
}

impl Fig5 {
    /// Read the runs (label, directory); an empty label is replaced by the run's material
    /// ("γ = 10000, f = 0.01"). Panel (c) analyses every saved shape of every run; the insets
    /// are the third run's (the last one's, if fewer are given) unless `options` says otherwise.
    pub fn read(runs: &[(&str, &Path)], options: &Fig5Options) -> Result<Fig5> {
        if runs.is_empty() {
            return Err(Error::param(
                "fig5 runs",
                0,
                "need at least one run directory",
            ));
        }
        if let Some(dv) = options.mark_dv {
            if !dv.is_finite() {
                return Err(Error::param("fig5 mark_dv", dv, "must be finite"));
            }
        }
        let mut pathways = Vec::with_capacity(runs.len());
        let mut summaries = Vec::with_capacity(runs.len());
        let inset_run = match options.inset_run {
            Some(k) if k < runs.len() => k,
            Some(k) => {
                return Err(Error::param(
                    "fig5 inset_run",
                    k,
                    format!("there are {} runs", runs.len()),
                ))
            }
            None => runs.len().min(3) - 1,
        };
        let mut insets = Vec::new();
        for (i, (label, dir)) in runs.iter().enumerate() {
            let run = RunData::read(dir)?;
            let label = if label.is_empty() {
                run.label()
            } else {
                label.to_string()
            };
            let rows: Vec<Row> = run.pathway().into_iter().cloned().collect();
            let saved = run.saved_shapes()?;
            let colpi = run.layout()?.is_some();
            let shapes = if colpi || i == inset_run {
                run.shapes(&saved)?
            } else {
                Vec::new()
            };
            // Prefer the per-step column of pathway.csv (written by `fold` for every solved
            // volume); fall back to the saved shapes for older run directories.
            let from_rows: Option<Curve> = rows
                .iter()
                .map(|r| r.aperture_length.map(|v| (r.dv, v, r.converged)))
                .collect();
            let aperture_length: Curve = if let (true, Some(c)) = (colpi, from_rows) {
                c
            } else if colpi {
                shapes
                    .iter()
                    .map(|s| {
                        (
                            s.saved.dv,
                            s.descriptors.section.aperture_length_scaled,
                            s.saved.converged.unwrap_or(false),
                        )
                    })
                    .collect()
            } else {
                Vec::new()
            };
            let rest_ratio = shapes
                .first()
                .filter(|_| colpi)
                .map(|s| s.descriptors.section.aperture_length_scaled_rest);
            summaries.push(Fig5Run {
                run: run_summary(&run, &label, &rows)?,
                aperture_length: aperture_length.iter().map(|p| [p.0, p.1]).collect(),
                aperture_length_rest: rest_ratio,
            });
            let shape_files = shapes.iter().map(|s| s.saved.path.clone()).collect();
            if i == inset_run {
                insets = spread(&shapes, FIG5_MAX_INSETS);
            }
            pathways.push(Fig5Pathway {
                label,
                run,
                rows,
                aperture_length,
                shape_files,
            });
        }
        let colpi = pathways[inset_run].run.layout()?.is_some();
        let summary = Fig5Summary {
            figure: "fig5".to_string(),
            runs: summaries,
            mark_dv: options.mark_dv,
            inset_run,
            insets: insets.iter().map(|s| inset_summary(s, colpi)).collect(),
        };
        Ok(Fig5 {
            pathways,
            insets,
            summary,
            options: options.clone(),
            font_size: 15,
            section_loops: true,
        })
    }

    /// The three panels (a)-(c).
    pub fn panels(&self) -> Vec<Panel> {
        let mut a = Panel::new(DV_LABEL, "(u_x + u_y) / 4R₀")
            .title("equatorial size")
            .legend(None);
        let mut b = Panel::new(DV_LABEL, "u_z / 2R₀")
            .title("polar half-length")
            .legend(None);
        let mut c = Panel::new(DV_LABEL, "aperture length / R₀φ_ap")
            .title("equatorial aperture length")
            .legend(None);
        for (i, p) in self.pathways.iter().enumerate() {
            let style = style_of(i);
            let pts = |f: fn(&Row) -> f64| -> Curve {
                p.rows.iter().map(|r| (r.dv, f(r), r.converged)).collect()
            };
            for s in pathway_series(&p.label, &pts(|r| r.eq_size), style, false) {
                a = a.series(s);
            }
            for s in pathway_series("", &pts(|r| r.z_size), style, false) {
                b = b.series(s);
            }
            for s in pathway_series("", &p.aperture_length, style, true) {
                c = c.series(s);
            }
        }
        if let Some(dv) = self.summary.mark_dv {
            let line = || {
                VLine::new(dv)
                    .color(RGBColor(90, 90, 90))
                    .dash(Dash::Dashed)
            };
            a = a.vline(line());
            b = b.vline(line());
            c = c.vline(line());
        }
        let missing: Vec<&str> = self
            .pathways
            .iter()
            .filter(|p| p.aperture_length.is_empty())
            .map(|p| p.label.as_str())
            .collect();
        if !missing.is_empty() {
            c = c.note(format!("no saved shapes: {}", missing.join("; ")));
        }
        let mut panels = vec![a, b, c];
        for p in &mut panels {
            p.x_ticks = TickFormat::Fixed(2);
            p.font_size = self.font_size;
        }
        panels
    }

    /// The key under the panels: the pathways' line styles, then the markers and the vertical
    /// line.
    fn key(&self) -> Vec<KeyItem> {
        let mut items: Vec<KeyItem> = self
            .pathways
            .iter()
            .enumerate()
            .map(|(i, p)| KeyItem::Line(style_of(i), p.label.clone()))
            .collect();
        let steps: usize = self.pathways.iter().map(|p| p.rows.len()).sum();
        let unconverged: usize = self
            .pathways
            .iter()
            .map(|p| p.rows.iter().filter(|r| !r.converged).count())
            .sum();
        items.extend(marker_key(RGBColor(90, 90, 90), unconverged, steps));
        items.push(KeyItem::Text(
            "(c): computed from the saved shapes (markers)".into(),
        ));
        if let Some(dv) = self.summary.mark_dv {
            let mut part = format!("dashed vertical line: ΔV/V₀ = {dv:.2}");
            if !self.options.mark_label.is_empty() {
                part = format!("{part}, {}", self.options.mark_label);
            }
            items.push(KeyItem::Text(part));
        }
        items
    }

    fn header(&self) -> String {
        let first = &self.pathways[0].run.info;
        let same = self.pathways.iter().all(|p| {
            p.run.info.mesh_stats.vertices == first.mesh_stats.vertices
                && apertures_text(&p.run.info.apertures) == apertures_text(&first.apertures)
        });
        let base = format!(
            "folding pathways: {}; mesh (R₀/a)² = {:.1}, {} vertices",
            apertures_text(&first.apertures),
            first.mesh_stats.r2,
            first.mesh_stats.vertices
        );
        if same {
            base
        } else {
            format!("{base} (first run; the runs differ in apertures or mesh)")
        }
    }
}

impl Draw for Fig5 {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure_font();
        let fs = self.font_size;
        let (w, _) = area.dim_in_pixel();
        let header_h = fs + 14;
        text(
            area,
            &self.header(),
            (w as i32 / 2, 6),
            fs + 2,
            BLACK,
            false,
        )?;
        let body = area.margin(header_h as i32, 4, 6, 6);
        let (_, bh) = body.dim_in_pixel();
        let (plots, strip) = if self.insets.is_empty() {
            body.split_vertically(bh.saturating_sub(4 * fs + 42))
        } else {
            body.split_vertically(bh * 62 / 100)
        };
        draw_grid(&plots, 3, &self.panels(), true)?;
        let (sw, _) = strip.dim_in_pixel();
        let used = draw_key(&strip, &self.key(), fs)?;
        let strip = strip.margin(used as i32, 0, 0, 0);
        let run = &self.pathways[self.summary.inset_run];
        if self.insets.is_empty() {
            return text(
                &strip,
                &format!("{}: no saved shapes, cross-sections omitted", run.label),
                (sw as i32 / 2, 2),
                fs,
                WARN,
                false,
            );
        }
        let (color, _, _) = style_of(self.summary.inset_run);
        let caption = format!(
            "equatorial sections of the {} pathway ({}): vertices with |z − z_c| < 0.04 R₀{}; \
             apertures red, exine black",
            match self.summary.inset_run {
                0 => "full-line",
                1 => "dotted",
                _ => "dashed",
            },
            run.label,
            if self.section_loops {
                " (dots) and the exact section (lines)"
            } else {
                ""
            }
        );
        let strip = strip.margin(8, 0, 0, 0);
        text(&strip, &caption, (sw as i32 / 2, 0), fs, color, false)?;
        let cells = strip.margin((fs + 10) as i32, 0, 0, 0);
        let half = common_half_window(&self.insets);
        for (cell, s) in cells
            .split_evenly((1, self.insets.len()))
            .iter()
            .zip(&self.insets)
        {
            let (label, lcolor) = inset_label(s);
            let (cw, _) = cell.dim_in_pixel();
            text(cell, &label, (cw as i32 / 2, 0), fs, lcolor, false)?;
            let mut sec = band_section(&s.descriptors, self.section_loops).window([0.0, 0.0], half);
            sec.font_size = fs;
            draw_section(&cell.margin((fs + 6) as i32, 0, 0, 0), &sec)?;
        }
        Ok(())
    }
}

/// Draw Fig. 5 from `runs` (legend label, run directory), in the paper's order (full, dotted,
/// dashed line; the insets are the third run's), at [`FIG5_SIZE`], and write `<out_stem>.svg`,
/// `.png` and the provenance sidecar `.json` (parameters: the [`Fig5Summary`]). Panel (c)
/// needs the shapes: each run should save its shape at every volume. No vertical marker: see
/// [`fig5_with`].
pub fn fig5(runs: &[(&str, &Path)], out_stem: &Path) -> Result<FigureOutput> {
    fig5_with(runs, out_stem, &Fig5Options::default())
}

/// [`fig5`] with [`Fig5Options`] (the vertical marker, which run's sections are drawn).
pub fn fig5_with(
    runs: &[(&str, &Path)],
    out_stem: &Path,
    options: &Fig5Options,
) -> Result<FigureOutput> {
    let fig = Fig5::read(runs, options)?;
    let out = write_figure(out_stem, FIG5_SIZE, &fig)?;
    let mut inputs = Vec::new();
    for (p, (_, dir)) in fig.pathways.iter().zip(runs) {
        inputs.push(dir.join("run.json"));
        inputs.push(dir.join("pathway.csv"));
        if !p.shape_files.is_empty() {
            inputs.push(dir.join("rest.ply"));
            inputs.extend(p.shape_files.iter().cloned());
        }
    }
    write_provenance("fig5", &inputs, &fig.summary, &out, out_stem)?;
    Ok(out)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::aperture::Psi;
    use crate::mesh::{ply, Mesh};
    use crate::model::{Material, Model};
    use crate::pathway::{dv_label, PathwayOptions};
    use crate::render::figure::{fnv1a64, render_rgb, render_svg};
    use crate::rundir::{self, MeshSource, RunInfo};
    use crate::study::{self, MeshInput};

    /// A fresh temporary directory for one test.
    pub(crate) fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pollen-figs-{name}-{}", std::process::id()));
        if dir.exists() {
            std::fs::remove_dir_all(&dir).expect("clear temp dir");
        }
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir
    }

    /// A synthetic tricolpate fold of the rest sphere: the apertures pushed in by `depth` (in
    /// R0, largest at their centre lines and at the equator), the shell shrunk across z by
    /// `1 - shrink` and stretched along z by `1 + stretch`. Smooth, C3 symmetric and cheap: a stand-in for solved shapes, so that
    /// the figure snapshots do not change when the solver does.
    fn synthetic_shape(
        rest: &Mesh,
        phi_c: f64,
        depth: f64,
        shrink: f64,
        stretch: f64,
    ) -> Vec<[f64; 3]> {
        let alpha = 2.0 * std::f64::consts::PI / 3.0;
        rest.positions
            .iter()
            .map(|&p| {
                let r = norm(p);
                let (th, ph) = ((p[2] / r).acos(), p[1].atan2(p[0]));
                // Azimuth from the nearest aperture centre line (centres at k alpha + phi_c/2).
                let u = (ph - 0.5 * phi_c).rem_euclid(alpha);
                let u = if u > 0.5 * alpha { u - alpha } else { u };
                let w = 0.5 * phi_c;
                let dent = if u.abs() < w {
                    depth * (1.0 - (u / w).powi(2)) * th.sin().powi(2)
                } else {
                    0.0
                };
                let s = 1.0 - dent / r;
                let q = s * (1.0 - shrink);
                [p[0] * q, p[1] * q, p[2] * s * (1.0 + stretch)]
            })
            .collect()
    }

    /// Write a run directory as `fold` does, with synthetic shapes at `steps` (dv, converged):
    /// run.json, rest.ply, pathway.csv (rows computed from the shapes in the rest frame, the
    /// energy a made-up smooth function) and shapes/forward_<dv>.ply for every step. `softness` scales how far
    /// the apertures fold in. No solver is involved.
    pub(crate) fn synthetic_run(
        dir: &Path,
        material: Material,
        softness: f64,
        steps: &[(f64, bool)],
    ) -> RunInfo {
        let apertures = ApertureSpec::Colpi {
            n: 3,
            area: 1.0 / 3.0,
            psi: Psi(f64::INFINITY),
        };
        let (rest, topo, labels, source) = study::rest_mesh(
            &MeshInput::Sphere {
                r2: 15.0,
                seed: 1,
                symmetry: None,
            },
            &apertures,
        )
        .expect("rest mesh");
        let model = Model::new(&rest, &topo, material).expect("model");
        // Rows carry the sizes in the rest frame, as `rundir::write` records them.
        let layout = crate::analysis::ApertureLayout::colpi(3, 1.0 / 3.0).expect("layout");
        let analyzer = crate::analysis::Analyzer::new(&rest, &topo, layout).expect("analyzer");
        std::fs::create_dir_all(dir.join("shapes")).expect("shapes dir");
        ply::write(
            &dir.join("rest.ply"),
            &rest,
            ply::PlyFormat::BinaryLittleEndian,
        )
        .expect("rest.ply");
        let phi_c = 2.0 * std::f64::consts::PI / 9.0;
        let mut rows = Vec::new();
        for &(dv, converged) in steps {
            let (depth, shrink, stretch) =
                (1.6 * softness * dv, 0.3 * dv * (0.5 + softness), 0.5 * dv);
            let x = synthetic_shape(&rest, phi_c, depth, shrink, stretch);
            let mut shape = rest.clone();
            shape.positions = x;
            let [ux, uy, uz] =
                rundir::bbox(analyzer.to_rest_frame(&shape.positions).as_flattened());
            ply::write(
                &dir.join("shapes")
                    .join(format!("forward_{}.ply", dv_label(dv))),
                &shape,
                ply::PlyFormat::BinaryLittleEndian,
            )
            .expect("shape");
            let energy = 40.0 * dv * dv / softness;
            rows.push(Row {
                direction: "forward".into(),
                dv,
                energy,
                e_stretch: 0.3 * energy,
                e_bend: 0.7 * energy,
                vol_err: 0.0,
                kkt: if converged { 1e-7 } else { 3e-2 },
                converged,
                iterations: 20,
                seconds: 0.1,
                eq_size: (ux + uy) / (4.0 * model.r0),
                z_size: uz / (2.0 * model.r0),
                elongation: 2.0 * uz / (ux + uy),
                mu: -2.0,
                penalty: 0.0,
                evaluations: 40,
                factorizations: 1,
                cg_iterations: 100,
                stop: if converged { "converged" } else { "stalled" }.into(),
                on_pathway: true,
                hysteresis: 0.0,
                ..Default::default()
            });
        }
        rundir::write_csv(&dir.join("pathway.csv"), &rows).expect("pathway.csv");
        let unconverged: Vec<String> = steps
            .iter()
            .filter(|s| !s.1)
            .map(|s| format!("forward {} Stalled", s.0))
            .collect();
        let info = RunInfo {
            pollen_version: "test".into(),
            git_revision: "synthetic".into(),
            apertures,
            material,
            r0: model.r0,
            v0: model.v0,
            eps_ex: model.eps_ex,
            rho_ex: 1.0,
            mesh: match source {
                MeshSource::Sphere { r2, seed, symmetry } => {
                    MeshSource::Sphere { r2, seed, symmetry }
                }
                other => other,
            },
            mesh_stats: rest.stats(&topo),
            labels,
            pathway: PathwayOptions {
                dv: steps.iter().map(|s| s.0).collect(),
                save: steps.iter().map(|s| s.0).collect(),
                ..PathwayOptions::default()
            },
            seed_shape: None,
            wall_seconds: 1.0,
            all_converged: unconverged.is_empty(),
            unconverged,
            symmetry_breaking_dv: None,
            symmetry_floor: None,
            seed_symmetry_floor: None,
        };
        rundir::write_json(&dir.join("run.json"), &info).expect("run.json");
        info
    }

    /// Numbers in a summary rounded to 6 significant digits (and below 1e-12 set to zero), so
    /// snapshots do not depend on the last bits of the platform's floating point.
    pub(crate) fn rounded(v: serde_json::Value) -> serde_json::Value {
        use serde_json::Value;
        match v {
            Value::Number(n) if !(n.is_i64() || n.is_u64()) => {
                let x = n.as_f64().unwrap_or(f64::NAN);
                // Values below 1e-12 are round-off (the energy of the rest shape): zero.
                let x = if x.abs() < 1e-12 { 0.0 } else { x };
                let r: f64 = format!("{x:.5e}").parse().unwrap_or(x);
                serde_json::json!(r)
            }
            Value::Array(a) => Value::Array(a.into_iter().map(rounded).collect()),
            Value::Object(o) => {
                Value::Object(o.into_iter().map(|(k, v)| (k, rounded(v))).collect())
            }
            other => other,
        }
    }

    /// Also write a figure drawn by a test to `$POLLEN_RENDER_OUT`, for looking at.
    pub(crate) fn maybe_write<F: Draw>(name: &str, size: (u32, u32), fig: &F) {
        if let Some(dir) = std::env::var_os("POLLEN_RENDER_OUT") {
            write_figure(&PathBuf::from(dir).join(name), size, fig).expect("figure written");
        }
    }

    pub(crate) fn summary_text<T: Serialize>(s: &T) -> String {
        serde_json::to_string_pretty(&rounded(serde_json::to_value(s).expect("json")))
            .expect("json text")
    }

    const STEPS: [(f64, bool); 5] = [
        (0.0, true),
        (0.1, true),
        (0.2, false),
        (0.25, true),
        (0.3, true),
    ];

    #[test]
    fn fig2_snapshot() {
        let dir = temp_dir("fig2");
        let run = dir.join("run");
        synthetic_run(
            &run,
            Material {
                gamma: 7000.0,
                f: 0.01,
            },
            1.0,
            &STEPS,
        );
        // Fewer saved shapes than steps (and a smaller snapshot): keep 0, 0.2 and 0.3.
        for dv in ["0.1", "0.25"] {
            std::fs::remove_file(run.join(format!("shapes/forward_{dv}.ply"))).expect("remove");
        }
        let mut fig = Fig2::read(&run).expect("fig2 data");
        fig.font_size = 10;
        let s = &fig.summary;
        assert_eq!(s.run.steps, 5);
        assert_eq!(s.run.unconverged_dv, vec![0.2]);
        assert_eq!(s.saved_shapes, 3);
        let dvs: Vec<f64> = s.insets.iter().map(|i| i.dv).collect();
        assert_eq!(dvs, vec![0.0, 0.2, 0.3]);
        assert_eq!(s.insets[1].converged, Some(false));
        // The inset shapes' bounding boxes are the rows' (same shape, same formula).
        assert!((s.insets[2].eq_size - s.run.last.eq_size).abs() < 1e-12);
        assert!(
            s.run.last.eq_size < 0.9 && s.run.last.elongation > 1.3,
            "{:?}",
            s.run.last
        );
        let size = (700, 680);
        maybe_write("fig2_small", size, &fig);
        let svg = render_svg(&fig, size).expect("svg");
        assert_eq!(svg, render_svg(&fig, size).expect("svg"), "deterministic");
        assert!(
            !svg.contains("pollen-figs"),
            "no temporary paths in the picture"
        );
        assert!(svg.contains("ΔV/V₀ = 0.20 (not converged)"));
        assert!(svg.contains("not converged (1 of 5 steps)"));
        // Hollow markers: white discs over coloured ones.
        assert!(svg.contains(r##"<circle cx="##) && svg.contains(r##"fill="#FFFFFF""##));
        insta::assert_snapshot!("fig2_svg", svg);
        let rgb = render_rgb(&fig, size).expect("raster");
        insta::assert_snapshot!("fig2_rgb_hash", format!("{:016x}", fnv1a64(&rgb)));
        insta::assert_snapshot!("fig2_summary", summary_text(&fig.summary));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn fig5_snapshot() {
        let dir = temp_dir("fig5");
        let specs = [
            (10000.0, 0.01, 1.0),
            (1000.0, 0.01, 0.6),
            (7000.0, 0.1, 0.4),
        ];
        let mut dirs = Vec::new();
        for (k, &(gamma, f, softness)) in specs.iter().enumerate() {
            let d = dir.join(format!("run{k}"));
            // The second run keeps only some shapes: panel (c) draws what there is.
            synthetic_run(&d, Material { gamma, f }, softness, &STEPS);
            if k == 1 {
                std::fs::remove_file(d.join("shapes/forward_0.25.ply")).expect("remove");
            }
            dirs.push(d);
        }
        let runs: Vec<(&str, &Path)> = vec![
            ("", dirs[0].as_path()),
            ("γ = 1000, f = 0.01 (thick)", dirs[1].as_path()),
            ("", dirs[2].as_path()),
        ];
        let options = Fig5Options {
            mark_dv: Some(0.18),
            mark_label: "where the f = 0.01 pathways part".into(),
            inset_run: None,
        };
        let mut fig = Fig5::read(&runs, &options).expect("fig5 data");
        fig.font_size = 10;
        let s = &fig.summary;
        assert_eq!(s.runs[0].run.label, "γ = 10000, f = 0.01");
        assert_eq!(s.runs[1].run.label, "γ = 1000, f = 0.01 (thick)");
        assert_eq!(s.runs[0].aperture_length.len(), 5);
        assert_eq!(s.runs[1].aperture_length.len(), 4);
        assert_eq!(s.inset_run, 2);
        assert_eq!(s.insets.len(), 5);
        // Pushing the apertures in lengthens their equatorial section; at rest it is ~1.
        let al = &s.runs[0].aperture_length;
        assert!((al[0][1] - s.runs[0].aperture_length_rest.expect("rest")).abs() < 1e-12);
        assert!(al[4][1] > al[0][1]);
        let size = (750, 420);
        maybe_write("fig5_small", size, &fig);
        let svg = render_svg(&fig, size).expect("svg");
        assert_eq!(svg, render_svg(&fig, size).expect("svg"), "deterministic");
        assert!(
            !svg.contains("pollen-figs"),
            "no temporary paths in the picture"
        );
        assert!(svg.contains("γ = 7000, f = 0.1"));
        assert!(
            svg.contains("dashed vertical line: ΔV/V₀ = 0.18, where the f = 0.01 pathways part")
        );
        insta::assert_snapshot!("fig5_svg", svg);
        let rgb = render_rgb(&fig, size).expect("raster");
        insta::assert_snapshot!("fig5_rgb_hash", format!("{:016x}", fnv1a64(&rgb)));
        insta::assert_snapshot!("fig5_summary", summary_text(&fig.summary));
        std::fs::remove_dir_all(&dir).ok();
    }

    /// The figures of a real (coarse, short) `fold` run: the run directory format as the
    /// library writes it, a backward sweep (so the pathway mixes directions), the files and
    /// the provenance sidecar.
    #[test]
    fn figures_of_a_folded_run() {
        let dir = temp_dir("fold");
        let run = dir.join("run");
        let spec = study::FoldSpec {
            apertures: ApertureSpec::Colpi {
                n: 3,
                area: 1.0 / 3.0,
                psi: Psi(f64::INFINITY),
            },
            material: Material {
                gamma: 7000.0,
                f: 0.01,
            },
            mesh: MeshInput::Sphere {
                r2: 15.0,
                seed: 1,
                symmetry: None,
            },
            pathway: PathwayOptions {
                dv: vec![0.0, 0.05, 0.1],
                save: vec![0.0, 0.05, 0.1],
                backward: true,
                ..PathwayOptions::default()
            },
            seed_shape: None,
            out: run.clone(),
        };
        let t = std::time::Instant::now();
        study::fold(&spec, |_, _, _| {}).expect("fold");
        let fold_s = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let stem = dir.join("out").join("fig2");
        let out = fig2(&run, &stem).expect("fig2");
        assert!(out.png_path.exists() && out.svg_path.exists());
        let side: Provenance = serde_json::from_str(
            &std::fs::read_to_string(dir.join("out/fig2.json")).expect("sidecar"),
        )
        .expect("sidecar json");
        let summary: Fig2Summary =
            serde_json::from_value(side.parameters.clone()).expect("summary in the sidecar");
        let data = RunData::read(&run).expect("run data");
        let path = data.pathway();
        // One row per volume, in order, whichever sweep won it.
        assert_eq!(path.len(), 3);
        assert!(path.windows(2).all(|w| w[0].dv < w[1].dv));
        assert_eq!(summary.run.steps, 3);
        assert_eq!(summary.run.last.eq_size, path[2].eq_size);
        assert_eq!(summary.insets.len(), 3);
        // Inputs: run.json, pathway.csv, rest.ply and the three shapes.
        assert_eq!(side.inputs.len(), 6);
        assert_eq!(side.rgb_fnv1a64, Some(format!("{:016x}", out.rgb_hash)));
        let runs: Vec<(&str, &Path)> = vec![("a", run.as_path()), ("b", run.as_path())];
        let out5 = fig5(&runs, &dir.join("out").join("fig5")).expect("fig5");
        assert!(out5.svg.contains("\nb\n</text>"), "legend labels as given");
        eprintln!(
            "fold {fold_s:.2} s, fig2 + fig5 {:.2} s",
            t.elapsed().as_secs_f64()
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn missing_shapes_and_bad_options_are_reported() {
        let dir = temp_dir("missing");
        let run = dir.join("run");
        synthetic_run(
            &run,
            Material {
                gamma: 1000.0,
                f: 0.01,
            },
            1.0,
            &STEPS[..3],
        );
        std::fs::remove_dir_all(run.join("shapes")).expect("remove shapes");
        let fig = Fig2::read(&run).expect("fig2 without shapes");
        assert!(fig.shapes.is_empty());
        let svg = render_svg(&fig, (500, 400)).expect("svg");
        assert!(svg.contains("shape insets omitted"));
        let runs: Vec<(&str, &Path)> = vec![("", run.as_path())];
        let fig5 = Fig5::read(&runs, &Fig5Options::default()).expect("fig5 without shapes");
        let svg = render_svg(&fig5, (600, 300)).expect("svg");
        assert!(svg.contains("no saved shapes"));
        let bad = Fig5Options {
            inset_run: Some(3),
            ..Fig5Options::default()
        };
        assert!(Fig5::read(&runs, &bad).is_err());
        assert!(Fig5::read(&[], &Fig5Options::default()).is_err());
        assert!(Fig2::read(&dir.join("nowhere")).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Figures of real run directories, for looking at by eye:
    /// `POLLEN_FIG2_RUN=dir POLLEN_FIG5_RUNS=dir1,dir2,dir3 cargo test --lib
    /// render::pathway_figs::tests::gallery -- --ignored`; writes `fig2.*` and `fig5.*` to
    /// `$POLLEN_RENDER_OUT` or the temp directory.
    #[test]
    #[ignore = "needs run directories; writes files for visual inspection"]
    fn gallery() {
        let out = std::env::var_os("POLLEN_RENDER_OUT")
            .map(PathBuf::from)
            .unwrap_or_else(std::env::temp_dir);
        if let Some(dir) = std::env::var_os("POLLEN_FIG2_RUN") {
            let t = std::time::Instant::now();
            let o = fig2(Path::new(&dir), &out.join("fig2")).expect("fig2");
            eprintln!(
                "fig2: {:.1} s, svg {} bytes",
                t.elapsed().as_secs_f64(),
                o.svg.len()
            );
        }
        if let Ok(dirs) = std::env::var("POLLEN_FIG5_RUNS") {
            let dirs: Vec<PathBuf> = dirs.split(',').map(PathBuf::from).collect();
            let runs: Vec<(&str, &Path)> = dirs.iter().map(|d| ("", d.as_path())).collect();
            let t = std::time::Instant::now();
            let mark_dv = std::env::var("POLLEN_FIG5_MARK")
                .ok()
                .and_then(|v| v.parse::<f64>().ok());
            let options = Fig5Options {
                mark_dv,
                ..Fig5Options::default()
            };
            let o = fig5_with(&runs, &out.join("fig5"), &options).expect("fig5");
            eprintln!(
                "fig5: {:.1} s, svg {} bytes",
                t.elapsed().as_secs_f64(),
                o.svg.len()
            );
        }
    }
}
