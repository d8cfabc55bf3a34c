//! The SI aperture-shape figure (`s-aperture-shape`): triaperturate grains with the same
//! equatorial aperture width and aperture shape parameter Psi from the pole-to-pole colpus
//! (Psi = inf) to the pore (Psi = 1), as the SI's Fig. S1 draws them: one column per run with
//! the hydrated grain and its apertures (red) on top, the equatorial cross-section of the last
//! saved shape (apertures red, exine black) in the middle and that shape coloured by mean
//! curvature at the bottom. Above the columns, the energy and the elongation along the four
//! pathways, so that where the smaller apertures stop accommodating the volume loss shows.
//!
//! The column headers give the labelled aperture area fraction of the mesh: the SI keeps
//! phi_c fixed, so the area shrinks with Psi (only Psi = inf has A_ap/A0 = n phi_c / 2 pi).

use super::colormap::OKABE_ITO;
use super::figure::{write_figure, Draw, FigureOutput};
use super::font::ensure_font;
use super::insets::{band_section, draw_curvature_row, section_extent, RowInset};
use super::pathway_figs::{
    common_radius, draw_key, inset_label, inset_view, pathway_series, run_summary, text,
    write_provenance, Curve, KeyItem, RunSummary, DV_LABEL, WARN,
};
use super::plot::{draw_grid, Dash, Panel, TickFormat};
use super::run_data::{RunData, ShapeData};
use super::section::draw_section;
use super::shade::{draw_mesh, region_face_colors, Edges, Fill, Lighting, Style};
use crate::aperture::ApertureSpec;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::rundir::Row;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Default size of the figure in pixels.
pub const APERTURE_SHAPE_FIG_SIZE: (u32, u32) = (1500, 1400);

/// Line style of run `i`: four distinct colour-blind-safe colours and patterns.
fn style(i: usize) -> (RGBColor, Dash, u32) {
    const COLORS: [usize; 4] = [6, 0, 1, 2];
    const DASHES: [Dash; 4] = [Dash::Solid, Dash::Dotted, Dash::Dashed, Dash::Solid];
    let k = i % 4;
    let width = if DASHES[k] == Dash::Dotted { 3 } else { 2 };
    (OKABE_ITO[COLORS[k]], DASHES[k], width)
}

/// One column as summarised.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ApertureShapeRun {
    pub run: RunSummary,
    /// The aperture shape parameter (`None` for Psi = inf, which JSON cannot hold).
    pub psi: Option<f64>,
    /// Requested A_ap/A0 (the Psi = inf value of the same phi_c) and the labelled fraction of
    /// the mesh's area.
    pub area_requested: f64,
    pub area_mesh: f64,
    pub aperture_faces: usize,
    /// The shape drawn: its volume, energy E/rho_ex, elongation and whether it converged.
    pub shape_dv: Option<f64>,
    pub shape_energy: Option<f64>,
    pub shape_elongation: Option<f64>,
    pub shape_converged: Option<bool>,
    /// Band vertices of its section (aperture, exine).
    pub band_aperture: Option<usize>,
    pub band_exine: Option<usize>,
}

/// The numbers of the figure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ApertureShapeSummary {
    pub figure: String,
    pub runs: Vec<ApertureShapeRun>,
}

/// One run with what is drawn from it.
#[derive(Clone, Debug)]
pub struct ApertureShapeColumn {
    pub label: String,
    pub run: RunData,
    pub rows: Vec<Row>,
    /// The labelled rest mesh.
    pub rest: Mesh,
    /// The last saved shape, if any.
    pub shape: Option<ShapeData>,
}

/// The figure read from run directories.
#[derive(Clone, Debug)]
pub struct ApertureShapeFig {
    pub columns: Vec<ApertureShapeColumn>,
    pub summary: ApertureShapeSummary,
    pub font_size: u32,
}

/// "Ψ = ∞ (colpus)", "Ψ = 1 (pore)", "Ψ = 2".
fn psi_label(psi: f64) -> String {
    if psi.is_infinite() {
        "Ψ = ∞ (colpus)".into()
    } else if (psi - 1.0).abs() < 1e-12 {
        "Ψ = 1 (pore)".into()
    } else {
        format!("Ψ = {psi}")
    }
}

impl ApertureShapeFig {
    /// Read the runs in the order given (colpi runs; the last saved shape of each is drawn).
    pub fn read(run_dirs: &[&Path]) -> Result<ApertureShapeFig> {
        if run_dirs.is_empty() {
            return Err(Error::param(
                "s-aperture-shape runs",
                0,
                "need at least one run directory",
            ));
        }
        let mut columns = Vec::new();
        let mut runs = Vec::new();
        for dir in run_dirs {
            let run = RunData::read(dir)?;
            let (psi, area) = match &run.info.apertures {
                ApertureSpec::Colpi { psi, area, .. } => (psi.0, *area),
                other => {
                    return Err(Error::Mismatch(format!(
                        "{}: the aperture-shape figure needs colpi, the run has {other:?}",
                        dir.display()
                    )))
                }
            };
            let rows: Vec<Row> = run.pathway().into_iter().cloned().collect();
            let (rest, _, _) = run.analyzer()?;
            let saved = run.saved_shapes()?;
            let shape = match saved.last() {
                Some(s) => run.shapes(std::slice::from_ref(s))?.pop(),
                None => None,
            };
            let row = shape.as_ref().and_then(|s| run.pathway_row(s.saved.dv));
            let label = psi_label(psi);
            let rho = if run.info.rho_ex > 0.0 {
                run.info.rho_ex
            } else {
                1.0
            };
            runs.push(ApertureShapeRun {
                run: run_summary(&run, &label, &rows)?,
                psi: psi.is_finite().then_some(psi),
                area_requested: area,
                area_mesh: run.info.labels.area_fraction_mesh,
                aperture_faces: run.info.labels.aperture_faces,
                shape_dv: shape.as_ref().map(|s| s.saved.dv),
                shape_energy: row.map(|r| r.energy / rho),
                shape_elongation: shape.as_ref().map(|s| s.descriptors.bbox.elongation),
                shape_converged: shape.as_ref().and_then(|s| s.saved.converged),
                band_aperture: shape.as_ref().map(|s| s.descriptors.band.n_aperture),
                band_exine: shape.as_ref().map(|s| s.descriptors.band.n_exine),
            });
            columns.push(ApertureShapeColumn {
                label,
                run,
                rows,
                rest,
                shape,
            });
        }
        Ok(ApertureShapeFig {
            columns,
            summary: ApertureShapeSummary {
                figure: "s-aperture-shape".into(),
                runs,
            },
            font_size: 15,
        })
    }

    /// The two pathway panels: energy and elongation.
    pub fn panels(&self) -> Vec<Panel> {
        let mut energy = Panel::new(DV_LABEL, "E / ρ_ex")
            .title("elastic energy")
            .legend(None);
        let mut elong = Panel::new(DV_LABEL, "2u_z / (u_x + u_y)")
            .title("elongation")
            .legend(None);
        for (i, c) in self.columns.iter().enumerate() {
            let rho = if c.run.info.rho_ex > 0.0 {
                c.run.info.rho_ex
            } else {
                1.0
            };
            let curve = |f: &dyn Fn(&Row) -> f64| -> Curve {
                c.rows.iter().map(|r| (r.dv, f(r), r.converged)).collect()
            };
            for s in pathway_series(&c.label, &curve(&|r| r.energy / rho), style(i), false) {
                energy = energy.series(s);
            }
            for s in pathway_series("", &curve(&|r| r.elongation), style(i), false) {
                elong = elong.series(s);
            }
        }
        let mut panels = vec![energy, elong];
        for p in &mut panels {
            p.font_size = self.font_size;
            p.x_ticks = TickFormat::Fixed(2);
        }
        panels
    }

    fn column_header(&self, k: usize) -> String {
        let s = &self.summary.runs[k];
        format!(
            "{}: A_ap/A₀ = {:.3} (labelled)",
            self.columns[k].label, s.area_mesh
        )
    }
}

impl Draw for ApertureShapeFig {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure_font();
        let fs = self.font_size;
        let (w, _) = area.dim_in_pixel();
        let first = &self.columns[0].run.info;
        let header = format!(
            "aperture shape series: n = 3, {}; same equatorial width φ_c, Ψ from colpus to pore; \
             mesh (R₀/a)² = {:.1}, {} vertices",
            self.columns[0].run.label(),
            first.mesh_stats.r2,
            first.mesh_stats.vertices
        );
        text(area, &header, (w as i32 / 2, 6), fs + 2, BLACK, false)?;
        let body = area.margin(fs as i32 + 14, 4, 6, 6);
        let (_, bh) = body.dim_in_pixel();
        let (plots, rest) = body.split_vertically(bh * 30 / 100);
        draw_grid(&plots, 2, &self.panels(), true)?;
        let items: Vec<KeyItem> = self
            .columns
            .iter()
            .enumerate()
            .map(|(i, c)| KeyItem::Line(style(i), c.label.clone()))
            .collect();
        let used = draw_key(&rest, &items, fs)?;
        let rest = rest.margin(used as i32 + 4, 0, 0, 0);
        let (_, rh) = rest.dim_in_pixel();
        let head_h = fs + 10;
        let (heads, rest) = rest.split_vertically(head_h);
        let third = (rh - head_h) / 3;
        let (top, rest) = rest.split_vertically(third);
        let (middle, bottom) = rest.split_vertically(third);
        let n = self.columns.len();
        let shapes: Vec<ShapeData> = self
            .columns
            .iter()
            .filter_map(|c| c.shape.clone())
            .collect();
        let radius = if shapes.is_empty() {
            1.0
        } else {
            common_radius(&shapes)
        };
        let half = shapes
            .iter()
            .map(|s| section_extent(&s.descriptors))
            .fold(0.0, f64::max)
            .max(1e-9)
            * 1.05;
        let rest_radius = self
            .columns
            .iter()
            .map(|c| c.run.info.r0)
            .fold(radius, f64::max);
        let bottoms = bottom.split_evenly((1, n));
        for (k, c) in self.columns.iter().enumerate() {
            let hc = &heads.split_evenly((1, n))[k];
            let tc = &top.split_evenly((1, n))[k];
            let mc = &middle.split_evenly((1, n))[k];
            let (cw, _) = hc.dim_in_pixel();
            text(
                hc,
                &self.column_header(k),
                (cw as i32 / 2, 2),
                fs,
                BLACK,
                true,
            )?;
            // Top: the hydrated grain, apertures red, seen like the shapes below.
            let faces = region_face_colors(&c.rest);
            let rest_style = Style {
                fill: Fill::Faces(&faces),
                edges: Edges::None,
                lighting: Lighting::default(),
                seal_seams: true,
                dots: None,
            };
            text(
                tc,
                "hydrated, apertures red",
                (cw as i32 / 2, 0),
                fs - 2,
                BLACK,
                false,
            )?;
            let view = inset_view(&c.run, [0.0; 3], rest_radius);
            draw_mesh(&tc.margin(fs as i32, 0, 0, 0), &c.rest, &view, &rest_style)?;
            let Some(shape) = &c.shape else {
                text(mc, "no saved shape", (cw as i32 / 2, 4), fs, WARN, false)?;
                continue;
            };
            // Middle: the equatorial section of the last shape.
            let (label, color) = inset_label(shape);
            text(mc, &label, (cw as i32 / 2, 0), fs - 2, color, false)?;
            let mut sec = band_section(&shape.descriptors, true).window([0.0, 0.0], half);
            sec.font_size = fs;
            draw_section(&mc.margin(fs as i32, 0, 0, 0), &sec)?;
            // Bottom: the shape coloured by mean curvature.
            let b = &shape.descriptors.bbox;
            let center = [
                0.5 * (b.min[0] + b.max[0]),
                0.5 * (b.min[1] + b.max[1]),
                0.5 * (b.min[2] + b.max[2]),
            ];
            let inset = RowInset {
                label: "mean curvature".into(),
                label_color: BLACK,
                shape,
                view: inset_view(&c.run, center, radius),
            };
            draw_curvature_row(&bottoms[k], std::slice::from_ref(&inset), fs - 2)?;
        }
        Ok(())
    }
}

/// Draw the figure from `run_dirs` (colpus to pore) at [`APERTURE_SHAPE_FIG_SIZE`] and write
/// `<out_stem>.svg`, `.png` and the sidecar `.json` (parameters: the
/// [`ApertureShapeSummary`]).
pub fn aperture_shape_figure(run_dirs: &[&Path], out_stem: &Path) -> Result<FigureOutput> {
    let fig = ApertureShapeFig::read(run_dirs)?;
    let out = write_figure(out_stem, APERTURE_SHAPE_FIG_SIZE, &fig)?;
    let mut inputs: Vec<PathBuf> = Vec::new();
    for (c, dir) in fig.columns.iter().zip(run_dirs) {
        inputs.push(dir.join("run.json"));
        inputs.push(dir.join("pathway.csv"));
        inputs.push(dir.join("rest.ply"));
        if let Some(s) = &c.shape {
            inputs.push(s.saved.path.clone());
        }
    }
    write_provenance("s-aperture-shape", &inputs, &fig.summary, &out, out_stem)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::fixtures::{fixture, snapshot};

    #[test]
    fn aperture_shape_figure_of_the_fixture_runs() {
        let dirs: Vec<PathBuf> = ["psi_inf", "psi4", "psi2", "psi1"]
            .iter()
            .map(|r| fixture("aperture_shape", r))
            .collect();
        let runs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
        let mut fig = ApertureShapeFig::read(&runs).expect("aperture-shape figure");
        fig.font_size = 10;
        let s = &fig.summary;
        assert_eq!(s.runs[0].psi, None);
        assert_eq!(s.runs[3].psi, Some(1.0));
        // Same phi_c, smaller Psi: less aperture area (SI Fig. S1).
        for w in s.runs.windows(2) {
            assert!(w[1].area_mesh < w[0].area_mesh, "{:?}", s.runs);
        }
        assert!(s.runs.iter().all(|r| r.shape_dv == Some(0.35)));
        let svg = snapshot("s_aperture_shape", &fig, (750, 700), s);
        assert!(svg.contains("Ψ = 1 (pore)") && svg.contains("Ψ = ∞ (colpus)"));
    }
}
