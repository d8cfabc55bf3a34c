//! The SI strain map (figure `s-strain`): the mesh edges of saved shapes coloured by their
//! relative extension `(l - l0)/l0`, on a diverging colour map centred at zero (reversed
//! ColorBrewer RdBu: compression blue, extension red, zero light grey), each shape from two
//! viewpoints so that the whole aperture shows: from the equator, looking at the centre line
//! of the first aperture, and from high above the same aperture, where the compressed corners
//! of the colpus near the poles face the camera.
//!
//! The paper draws the tricolpate grain with gamma = 10000, f = 0.01 at Delta V/V0 = 0.16 and
//! quotes the extremes there and at 0.35 (full infolding); [`StrainFig::read`] takes the
//! volumes to draw and uses the nearest saved shape of each (a quick run may not have saved
//! 0.16), saying so in the label and in the summary. Each row has its own colour limit (the
//! largest |strain| of that shape, so neither end is clipped) and its own colour bar: the
//! strains at 0.35 are about twice those at 0.16, and one shared limit left the 0.16 row
//! nearly white. Faces are filled with the colour of the mean strain of their three edges
//! (lightly shaded, for depth), so the map reads on a dense mesh where 1-pixel edges alone
//! are too thin to carry it.

use super::colorbar::draw_colorbar;
use super::colormap::{diverging, symmetric};
use super::figure::{write_figure, Draw, FigureOutput};
use super::font::ensure_font;
use super::pathway_figs::{
    apertures_text, run_summary, text, write_provenance, RunSummary, DV_LABEL, WARN,
};
use super::run_data::{RunData, ShapeData};
use super::shade::{draw_mesh, Edges, Fill, Lighting, Style, View};
use crate::analysis::EdgeKind;
use crate::error::{Error, Result};
use crate::mesh::Topology;
use crate::rundir::Row;
use crate::vtk::face_strains;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Default size of the strain figure in pixels.
pub const STRAIN_FIG_SIZE: (u32, u32) = (1300, 1240);

/// The paper's volumes (SI, "Elastic strains in the infolding shell").
pub const PAPER_STRAIN_DV: [f64; 2] = [0.16, 0.35];

/// The extremes the paper quotes, `(dv, min, max)` of `(l - l0)/l0`.
pub const PAPER_STRAIN_EXTREMES: [(f64, f64, f64); 2] = [(0.16, -0.10, 0.04), (0.35, -0.19, 0.08)];

/// A saved shape farther than this from a requested volume is not used for it.
const MAX_DV_GAP: f64 = 0.05;

/// Elevation of the two viewpoints above the equatorial plane, degrees.
const VIEW_ELEVATIONS: [f64; 2] = [8.0, 62.0];

/// The strain numbers of one drawn shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StrainShape {
    /// The volume asked for, and the saved shape's target volume used for it.
    pub requested_dv: f64,
    pub dv: f64,
    /// (V0 - V)/V0 of the shape itself.
    pub dv_measured: f64,
    /// Whether its pathway row converged (`None`: no row).
    pub converged: Option<bool>,
    /// Extremes and root mean square of `(l - l0)/l0` over all edges.
    pub min: f64,
    pub max: f64,
    pub rms: f64,
    /// Where the extremes sit (`exine`, `aperture`, `mixed`) and whether within the polar caps.
    pub min_kind: EdgeKind,
    pub min_near_pole: bool,
    pub max_kind: EdgeKind,
    pub max_near_pole: bool,
    /// Extremes over exine, aperture and rim (mixed) edges.
    pub exine: Option<[f64; 2]>,
    pub aperture: Option<[f64; 2]>,
    pub mixed: Option<[f64; 2]>,
    /// The paper's quoted extremes at this volume, if it quotes any.
    pub paper: Option<[f64; 2]>,
    /// This row's colour map spans `[-color_limit, +color_limit]`.
    pub color_limit: f64,
}

/// The numbers of the strain figure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StrainSummary {
    pub figure: String,
    pub run: RunSummary,
    /// Elevations of the two viewpoints, degrees; azimuth: the first aperture's centre line.
    pub view_elevations_deg: [f64; 2],
    pub view_azimuth_deg: f64,
    pub shapes: Vec<StrainShape>,
}

/// The strain figure read from a run directory.
#[derive(Clone, Debug)]
pub struct StrainFig {
    pub run: RunData,
    pub topo: Topology,
    /// The shapes drawn, one row each, with their edge strains (topology edge order).
    pub shapes: Vec<ShapeData>,
    pub summary: StrainSummary,
    pub font_size: u32,
}

/// The paper's extremes at `dv`, if it quotes any.
fn paper_extremes(dv: f64) -> Option<[f64; 2]> {
    PAPER_STRAIN_EXTREMES
        .iter()
        .find(|p| (p.0 - dv).abs() < 1e-9)
        .map(|p| [p.1, p.2])
}

fn pair(lo: Option<f64>, hi: Option<f64>) -> Option<[f64; 2]> {
    Some([lo?, hi?])
}

/// `x` as a signed percentage with one decimal and a true minus sign ("−7.9 %").
pub(crate) fn percent(x: f64) -> String {
    let s = format!("{:+.1} %", 100.0 * x);
    s.replace('-', "\u{2212}")
}

impl StrainFig {
    /// Read the run directory and, for every volume of `dvs`, the nearest saved shape (within
    /// 0.05 of it). Errors if there is no such shape, or `dvs` is empty or not finite.
    pub fn read(run_dir: &Path, dvs: &[f64]) -> Result<StrainFig> {
        if dvs.is_empty() || dvs.iter().any(|d| !d.is_finite()) {
            return Err(Error::param(
                "strain figure volumes",
                format!("{dvs:?}"),
                "need at least one finite Delta V/V0",
            ));
        }
        let run = RunData::read(run_dir)?;
        let saved = run.saved_shapes()?;
        let mut picked = Vec::with_capacity(dvs.len());
        for &want in dvs {
            let best = saved
                .iter()
                .min_by(|a, b| (a.dv - want).abs().total_cmp(&(b.dv - want).abs()))
                .filter(|s| (s.dv - want).abs() <= MAX_DV_GAP)
                .ok_or_else(|| {
                    Error::Mismatch(format!(
                        "{}: no saved shape within {MAX_DV_GAP} of Delta V/V0 = {want} (saved: {:?})",
                        run_dir.display(),
                        saved.iter().map(|s| s.dv).collect::<Vec<_>>()
                    ))
                })?;
            picked.push(best.clone());
        }
        let shapes = run.shapes(&picked)?;
        let (_, topo, _) = run.analyzer()?;
        let rows: Vec<Row> = run.pathway().into_iter().cloned().collect();
        let summary_shapes: Vec<StrainShape> = shapes
            .iter()
            .zip(dvs)
            .map(|(s, &want)| {
                let st = &s.descriptors.strain;
                StrainShape {
                    requested_dv: want,
                    dv: s.saved.dv,
                    dv_measured: s.descriptors.dv_over_v0,
                    converged: s.saved.converged,
                    min: st.min.strain,
                    max: st.max.strain,
                    rms: st.rms,
                    min_kind: st.min.kind,
                    min_near_pole: st.min.near_pole,
                    max_kind: st.max.kind,
                    max_near_pole: st.max.near_pole,
                    exine: pair(st.exine_min, st.exine_max),
                    aperture: pair(st.aperture_min, st.aperture_max),
                    mixed: pair(st.mixed_min, st.mixed_max),
                    paper: paper_extremes(want),
                    // A shell at rest has no strain: keep the map's range non-empty.
                    color_limit: Some(st.min.strain.abs().max(st.max.strain.abs()))
                        .filter(|&l| l > 0.0)
                        .unwrap_or(0.01),
                }
            })
            .collect();
        let view_azimuth_deg = match run.layout()? {
            Some(l) => l.centre(0).to_degrees(),
            None => 0.0,
        };
        let summary = StrainSummary {
            figure: "s-strain".into(),
            run: run_summary(&run, &run.label(), &rows)?,
            view_elevations_deg: VIEW_ELEVATIONS,
            view_azimuth_deg,
            shapes: summary_shapes,
        };
        Ok(StrainFig {
            run,
            topo,
            shapes,
            summary,
            font_size: 15,
        })
    }

    fn header(&self) -> String {
        let i = &self.run.info;
        format!(
            "edge strain (l − l₀)/l₀: {}, {}; mesh (R₀/a)² = {:.1}, {} vertices",
            self.run.label(),
            apertures_text(&i.apertures),
            i.mesh_stats.r2,
            i.mesh_stats.vertices
        )
    }

    /// The label of row `k`: the volume (and the requested one if it differs), the extremes.
    fn row_label(&self, k: usize) -> (String, RGBColor) {
        let s = &self.summary.shapes[k];
        let mut label = format!("{DV_LABEL} = {:.2}", s.dv);
        if (s.dv - s.requested_dv).abs() > 1e-9 {
            label.push_str(&format!(" (nearest saved shape to {:.2})", s.requested_dv));
        }
        label.push_str(&format!(
            ": strain {} to {}",
            percent(s.min),
            percent(s.max)
        ));
        if let Some([lo, hi]) = s.paper {
            label.push_str(&format!("; paper {} to {}", percent(lo), percent(hi)));
        }
        match s.converged {
            Some(false) => (format!("{label} (not converged)"), WARN),
            _ => (label, BLACK),
        }
    }
}

impl Draw for StrainFig {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure_font();
        let fs = self.font_size;
        let (w, _) = area.dim_in_pixel();
        text(
            area,
            &self.header(),
            (w as i32 / 2, 6),
            fs + 2,
            BLACK,
            false,
        )?;
        let body = area.margin(fs as i32 + 16, 6, 6, 6);
        let (bw, _) = body.dim_in_pixel();
        let bar_w = (9 * fs).min(bw / 4);
        let edge_width = if self.topo.edges.len() > 9000 { 1 } else { 2 };
        let az = self.summary.view_azimuth_deg;
        let rows = body.split_evenly((self.shapes.len(), 1));
        for (k, (row, s)) in rows.iter().zip(&self.shapes).enumerate() {
            let (rw, _) = row.dim_in_pixel();
            let (label, color) = self.row_label(k);
            text(row, &label, (rw as i32 / 2, 2), fs + 1, color, true)?;
            let row = row.margin(fs as i32 + 10, 0, 0, 0);
            let (views, bar) = row.split_horizontally(rw.saturating_sub(bar_w));
            let limit = self.summary.shapes[k].color_limit;
            let (_, bh) = bar.dim_in_pixel();
            let bar = bar.margin((bh / 8) as i32, (bh / 8) as i32, 0, 0);
            draw_colorbar(&bar, diverging, -limit, limit, "(l − l₀) / l₀", fs)?;
            let strain = &s.descriptors.strain.values;
            if strain.len() != self.topo.edges.len() {
                return Err(Error::Mismatch(format!(
                    "{}: {} edge strains for {} edges",
                    s.saved.path.display(),
                    strain.len(),
                    self.topo.edges.len()
                )));
            }
            let color_of = |e: f64| diverging(symmetric(e, limit));
            let edge_colors: Vec<RGBColor> = strain.iter().map(|&e| color_of(e)).collect();
            let (face_mean, _) = face_strains(&self.topo, s.mesh.faces.len(), strain)?;
            let face_colors: Vec<RGBColor> = face_mean.into_iter().map(color_of).collect();
            let style = Style {
                fill: Fill::Faces(&face_colors),
                edges: Edges::PerEdge {
                    topo: &self.topo,
                    colors: &edge_colors,
                    width: edge_width,
                },
                lighting: Lighting {
                    ambient: 0.6,
                    ..Lighting::default()
                },
                seal_seams: true,
                dots: None,
            };
            for (cell, &el) in views.split_evenly((1, 2)).iter().zip(&VIEW_ELEVATIONS) {
                let (cw, _) = cell.dim_in_pixel();
                let caption = if el < 30.0 {
                    "seen from the equator, facing an aperture".to_string()
                } else {
                    format!("seen from {el:.0}° above the equator")
                };
                text(cell, &caption, (cw as i32 / 2, 0), fs, BLACK, false)?;
                let view = View::new(az, el);
                draw_mesh(&cell.margin(fs as i32 + 4, 0, 0, 0), &s.mesh, &view, &style)?;
            }
        }
        Ok(())
    }
}

/// Draw the strain figure of `run_dir` at the volumes `dvs` ([`StrainFig`] at
/// [`STRAIN_FIG_SIZE`]) and write `<out_stem>.svg`, `.png` and the sidecar `.json` (inputs:
/// run.json, pathway.csv, rest.ply, the shapes drawn; parameters: the [`StrainSummary`]).
pub fn strain_figure(run_dir: &Path, dvs: &[f64], out_stem: &Path) -> Result<FigureOutput> {
    let fig = StrainFig::read(run_dir, dvs)?;
    let out = write_figure(out_stem, STRAIN_FIG_SIZE, &fig)?;
    let mut inputs: Vec<PathBuf> = vec![
        run_dir.join("run.json"),
        run_dir.join("pathway.csv"),
        run_dir.join("rest.ply"),
    ];
    inputs.extend(fig.shapes.iter().map(|s| s.saved.path.clone()));
    write_provenance("s-strain", &inputs, &fig.summary, &out, out_stem)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::fixtures::{fixture, snapshot};

    #[test]
    fn strain_figure_of_the_fixture_run() {
        let run = fixture("tricolpate", "g10000_f0.01");
        let mut fig = StrainFig::read(&run, &PAPER_STRAIN_DV).expect("strain figure");
        fig.font_size = 10;
        let s = &fig.summary;
        // The quick sweep has no 0.16: the nearest saved shape (0.15) stands in, and says so.
        assert_eq!(s.shapes[0].dv, 0.15);
        assert_eq!(s.shapes[0].requested_dv, 0.16);
        assert_eq!(s.shapes[1].dv, 0.35);
        assert_eq!(s.shapes[1].paper, Some([-0.19, 0.08]));
        for sh in &s.shapes {
            assert!(sh.min < 0.0 && sh.max > 0.0, "{sh:?}");
            assert!(sh.color_limit >= sh.min.abs().max(sh.max));
            // The apertures carry the largest strains, not the exine.
            let ap = sh.aperture.expect("aperture edges");
            let ex = sh.exine.expect("exine edges");
            assert!(ap[0] < ex[0] && ap[1] > ex[1], "{sh:?}");
        }
        // Compression grows with drying.
        assert!(s.shapes[1].min < s.shapes[0].min);
        let svg = snapshot("s_strain", &fig, (650, 620), s);
        assert!(svg.contains("(nearest saved shape to 0.16)"));
        assert!(svg.contains("paper −19.0 % to +8.0 %"));
    }

    #[test]
    fn volumes_without_a_shape_are_refused() {
        let run = fixture("tricolpate", "g10000_f0.01");
        assert!(StrainFig::read(&run, &[0.6]).is_err());
        assert!(StrainFig::read(&run, &[]).is_err());
        assert!(StrainFig::read(&run, &[f64::NAN]).is_err());
        assert_eq!(percent(-0.0789), "−7.9 %");
    }
}
