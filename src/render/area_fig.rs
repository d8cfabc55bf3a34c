//! The SI aperture-area figure (`s-area`): tricolpate grains with gamma = 7000, f = 0.01 and
//! different aperture areas (the SI draws A_ap/A0 = 0.25 and 0.41; the 1/3 pathway of Fig. 2
//! can be passed as a third run), with the SI's ellipsoid estimate of the closed grain
//! ([`crate::ellipsoid`]) drawn beside the simulated values.
//!
//! Panels: (a) the elastic energy along each pathway (the SI's top panel), with each run's
//! estimated closure volume `Delta V_in/V0` as a dashed vertical line in its colour; (b) the
//! closure volume against A_ap/A0: the estimate (line), the estimate with the apertures' own
//! volume subtracted (dotted), the paper's simulated values (hollow black markers) and ours
//! (filled markers, where the shape analysis found every aperture closed); (c) the bounding
//! box of the closed grain against A_ap/A0: estimates `1 - phi` and `1 + phi` and ours (at
//! closure, or at the last volume of a run that did not close, which the notes say); (d) the
//! smallest rim-to-rim aperture gap along each pathway, in mean edge lengths, which shows how
//! far from closing a run is. Under the panels, one row per run of its saved shapes coloured
//! by mean curvature (the SI's middle and bottom rows).

use super::figure::{write_figure, Draw, FigureOutput};
use super::font::ensure_font;
use super::insets::{draw_curvature_row, RowInset};
use super::pathway_figs::{
    common_radius, draw_key, inset_label, inset_view, pathway_series, run_summary, style_of, text,
    write_provenance, Curve, KeyItem, RunSummary, DV_LABEL,
};
use super::plot::{draw_grid, Corner, Dash, Panel, Series, TickFormat, VLine};
use super::run_data::{spread, RunData, ShapeData};
use crate::aperture::ApertureSpec;
use crate::ellipsoid::{closed_grain, ClosedGrain};
use crate::error::{Error, Result};
use crate::rundir::Row;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Default size of the figure in pixels.
pub const AREA_FIG_SIZE: (u32, u32) = (1500, 1560);

/// At most this many shapes per run under the panels.
pub const AREA_MAX_INSETS: usize = 5;

/// The paper's simulated closure volumes for n = 3 (SI text: 0.27, 0.35 and 0.5 for
/// A_ap/A0 = 0.25, 0.33 and 0.41), as `(A_ap/A0, Delta V_in/V0)`.
pub const PAPER_CLOSURE_DV: [(f64, f64); 3] = [(0.25, 0.27), (1.0 / 3.0, 0.35), (0.41, 0.5)];

/// The paper's simulated bounding box of the closed A_ap/A0 = 1/3 grain (SI, from its Fig. 2):
/// `(A_ap/A0, (u_x + u_y)/4R0, u_z/2R0)`.
pub const PAPER_CLOSED_BOX: (f64, f64, f64) = (1.0 / 3.0, 0.75, 1.25);

/// One run as drawn and summarised.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AreaRunSummary {
    pub run: RunSummary,
    /// Requested A_ap/A0 (= phi_ap / 2 pi) and the number of apertures.
    pub area_fraction: f64,
    pub n: usize,
    pub estimate: ClosedGrain,
    /// First pathway volume where the shape analysis finds all `n` apertures closed.
    pub closure_dv: Option<f64>,
    /// The bounding box at closure, or at the last volume if the run did not close.
    pub box_dv: f64,
    pub box_eq_size: f64,
    pub box_z_size: f64,
    /// Smallest rim-to-rim gap (mean edge lengths) at the last volume, if measured.
    pub last_min_gap_a: Option<f64>,
    /// The paper's simulated closure volume for this area, if it quotes one.
    pub paper_closure_dv: Option<f64>,
    /// Volumes of the shapes drawn under the panels.
    pub inset_dv: Vec<f64>,
}

/// The numbers of the figure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AreaSummary {
    pub figure: String,
    pub runs: Vec<AreaRunSummary>,
}

/// One run with everything drawn from it.
#[derive(Clone, Debug)]
pub struct AreaRun {
    pub label: String,
    pub run: RunData,
    pub rows: Vec<Row>,
    pub shapes: Vec<ShapeData>,
}

/// The figure read from run directories.
#[derive(Clone, Debug)]
pub struct AreaFig {
    pub runs: Vec<AreaRun>,
    pub summary: AreaSummary,
    pub font_size: u32,
}

/// The paper's simulated closure volume for `phi`, if it quotes one (within 0.005).
fn paper_closure(phi: f64) -> Option<f64> {
    PAPER_CLOSURE_DV
        .iter()
        .find(|p| (p.0 - phi).abs() < 0.005)
        .map(|p| p.1)
}

/// Points as separate one-point runs (a NaN after each): markers without a line through them.
fn isolated(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    points
        .iter()
        .flat_map(|&p| [p, (f64::NAN, f64::NAN)])
        .collect()
}

/// "A_ap/A₀ = 0.25" (two decimals, or 1/3).
fn area_label(phi: f64) -> String {
    if (phi - 1.0 / 3.0).abs() < 1e-9 {
        "A_ap/A₀ = 1/3".to_string()
    } else {
        format!("A_ap/A₀ = {phi:.2}")
    }
}

impl AreaFig {
    /// Read the runs (colpi with Psi = inf: the estimate is for lunes), in the order given.
    pub fn read(run_dirs: &[&Path]) -> Result<AreaFig> {
        if run_dirs.is_empty() {
            return Err(Error::param(
                "s-area runs",
                0,
                "need at least one run directory",
            ));
        }
        let mut runs = Vec::with_capacity(run_dirs.len());
        let mut summaries = Vec::with_capacity(run_dirs.len());
        for dir in run_dirs {
            let run = RunData::read(dir)?;
            let (n, phi) = match &run.info.apertures {
                ApertureSpec::Colpi { n, area, .. } => (*n, *area),
                other => {
                    return Err(Error::Mismatch(format!(
                        "{}: the ellipsoid estimate needs colpi, the run has {other:?}",
                        dir.display()
                    )))
                }
            };
            let estimate = closed_grain(phi, n)?;
            let rows: Vec<Row> = run.pathway().into_iter().cloned().collect();
            let closed = rows
                .iter()
                .find(|r| r.direction == "forward" && r.n_closed.is_some_and(|c| c >= n));
            let last = rows
                .last()
                .ok_or_else(|| Error::Mismatch(format!("{}: no pathway rows", dir.display())))?;
            let at = closed.unwrap_or(last);
            let saved = spread(&run.saved_shapes()?, AREA_MAX_INSETS);
            let shapes = run.shapes(&saved)?;
            let label = format!("{}, {}", area_label(phi), run.label());
            summaries.push(AreaRunSummary {
                run: run_summary(&run, &label, &rows)?,
                area_fraction: phi,
                n,
                estimate,
                closure_dv: closed.map(|r| r.dv),
                box_dv: at.dv,
                box_eq_size: at.eq_size,
                box_z_size: at.z_size,
                last_min_gap_a: last.min_gap_a,
                paper_closure_dv: paper_closure(phi),
                inset_dv: shapes.iter().map(|s| s.saved.dv).collect(),
            });
            runs.push(AreaRun {
                label,
                run,
                rows,
                shapes,
            });
        }
        Ok(AreaFig {
            runs,
            summary: AreaSummary {
                figure: "s-area".into(),
                runs: summaries,
            },
            font_size: 15,
        })
    }

    /// The range of A_ap/A0 of panels (b) and (c): the runs' and the paper's, padded.
    fn phi_range(&self) -> (f64, f64) {
        let phis = self
            .summary
            .runs
            .iter()
            .map(|r| r.area_fraction)
            .chain(PAPER_CLOSURE_DV.iter().map(|p| p.0));
        let (lo, hi) = phis.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p), b.max(p))
        });
        ((lo - 0.05).max(0.01), (hi + 0.05).min(0.99))
    }

    /// The four panels (a)-(d).
    pub fn panels(&self) -> Result<Vec<Panel>> {
        let fs = self.font_size;
        let mut energy = Panel::new(DV_LABEL, "E / ρ_ex")
            .title("elastic energy")
            .legend(None);
        let mut gap = Panel::new(DV_LABEL, "smallest rim gap / a")
            .title("aperture rim-to-rim gap (equatorial band)")
            .legend(None);
        for (i, (r, s)) in self.runs.iter().zip(&self.summary.runs).enumerate() {
            let style = style_of(i);
            let rho = if r.run.info.rho_ex > 0.0 {
                r.run.info.rho_ex
            } else {
                1.0
            };
            let e: Curve = r
                .rows
                .iter()
                .map(|row| (row.dv, row.energy / rho, row.converged))
                .collect();
            for series in pathway_series(&r.label, &e, style, false) {
                energy = energy.series(series);
            }
            let g: Curve = r
                .rows
                .iter()
                .filter_map(|row| row.min_gap_a.map(|v| (row.dv, v, row.converged)))
                .collect();
            for series in pathway_series("", &g, style, false) {
                gap = gap.series(series);
            }
            for p in [&mut energy, &mut gap] {
                *p = p.clone().vline(
                    VLine::new(s.estimate.dv_in)
                        .color(style.0)
                        .dash(Dash::Dashed)
                        .width(1),
                );
            }
        }
        let (lo, hi) = self.phi_range();
        let grid: Vec<f64> = (0..=60)
            .map(|k| lo + (hi - lo) * f64::from(k) / 60.0)
            .collect();
        let estimates: Vec<ClosedGrain> = grid
            .iter()
            .map(|&p| closed_grain(p, 3))
            .collect::<Result<_>>()?;
        // The estimates and the paper's values in greys, apart from the runs' colours (the
        // first run is black).
        let black = RGBColor(95, 95, 95);
        let grey = RGBColor(150, 150, 150);
        let mut closure = Panel::new("A_ap / A₀", "ΔV_in / V₀")
            .title("volume at closure")
            .x_range(lo, hi)
            .legend(Some(Corner::UpperLeft))
            .series(
                Series::new(
                    "estimate φ + φ² − φ³",
                    grid.iter()
                        .zip(&estimates)
                        .map(|(&p, e)| (p, e.dv_in))
                        .collect(),
                )
                .color(black),
            )
            .series(
                Series::new(
                    "minus the apertures' volume (n = 3)",
                    grid.iter()
                        .zip(&estimates)
                        .map(|(&p, e)| (p, e.dv_in_corrected))
                        .collect(),
                )
                .color(grey)
                .dash(Dash::Dotted),
            )
            .series(
                Series::new("paper, simulated", isolated(&PAPER_CLOSURE_DV))
                    .color(black)
                    .hollow(vec![true; 2 * PAPER_CLOSURE_DV.len()]),
            );
        let mut boxes = Panel::new("A_ap / A₀", "bounding box of the closed grain")
            .title("size at closure")
            .x_range(lo, hi)
            .legend(Some(Corner::UpperLeft))
            .series(
                Series::new(
                    "estimate u_z/2R₀ = 1 + φ",
                    grid.iter()
                        .zip(&estimates)
                        .map(|(&p, e)| (p, e.z_size))
                        .collect(),
                )
                .color(black),
            )
            .series(
                Series::new(
                    "estimate (u_x+u_y)/4R₀ = 1 − φ",
                    grid.iter()
                        .zip(&estimates)
                        .map(|(&p, e)| (p, e.eq_size))
                        .collect(),
                )
                .color(black)
                .dash(Dash::Dashed),
            )
            .series(
                Series::new(
                    "paper, simulated (φ = 1/3)",
                    isolated(&[
                        (PAPER_CLOSED_BOX.0, PAPER_CLOSED_BOX.2),
                        (PAPER_CLOSED_BOX.0, PAPER_CLOSED_BOX.1),
                    ]),
                )
                .color(black)
                .hollow(vec![true; 4]),
            );
        for (i, s) in self.summary.runs.iter().enumerate() {
            let (color, _, _) = style_of(i);
            if let Some(dv) = s.closure_dv {
                closure = closure.series(
                    Series::new("", vec![(s.area_fraction, dv)])
                        .color(color)
                        .width(3)
                        .markers(true),
                );
            } else {
                closure = closure.note(format!(
                    "{}: not closed by ΔV/V₀ = {:.2}{}",
                    area_label(s.area_fraction),
                    s.box_dv,
                    s.last_min_gap_a
                        .map(|g| format!(" (gap {g:.1}a)"))
                        .unwrap_or_default()
                ));
                boxes = boxes.note(format!(
                    "{}: at ΔV/V₀ = {:.2}, not closed",
                    area_label(s.area_fraction),
                    s.box_dv
                ));
            }
            boxes = boxes.series(
                Series::new(
                    "",
                    isolated(&[
                        (s.area_fraction, s.box_z_size),
                        (s.area_fraction, s.box_eq_size),
                    ]),
                )
                .color(color)
                .width(3)
                .markers(true),
            );
        }
        closure = closure.notes_corner(Corner::LowerRight);
        boxes = boxes.notes_corner(Corner::LowerRight);
        let mut panels = vec![energy, closure, boxes, gap];
        for p in &mut panels {
            p.font_size = fs;
        }
        panels[0].x_ticks = TickFormat::Fixed(2);
        panels[3].x_ticks = TickFormat::Fixed(2);
        panels[1].x_ticks = TickFormat::Fixed(2);
        panels[2].x_ticks = TickFormat::Fixed(2);
        Ok(panels)
    }

    fn key(&self) -> Vec<KeyItem> {
        let mut items: Vec<KeyItem> = self
            .runs
            .iter()
            .enumerate()
            .map(|(i, r)| KeyItem::Line(style_of(i), r.label.clone()))
            .collect();
        items.push(KeyItem::Text(
            "dashed vertical lines in (a), (d): each run's estimated closure volume; \
             filled markers in (b), (c): these runs; grey: the SI's estimate and its simulated values (closure: every aperture closed in the shape analysis)"
                .into(),
        ));
        items
    }
}

impl Draw for AreaFig {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure_font();
        let fs = self.font_size;
        let (w, _) = area.dim_in_pixel();
        let first = &self.runs[0].run.info;
        let header = format!(
            "aperture area series: n = 3 colpi; mesh (R₀/a)² = {:.1}, {} vertices; \
             ellipsoid estimate of the closed grain (SI) beside the simulations",
            first.mesh_stats.r2, first.mesh_stats.vertices
        );
        text(area, &header, (w as i32 / 2, 6), fs + 2, BLACK, false)?;
        let body = area.margin(fs as i32 + 14, 4, 6, 6);
        let (_, bh) = body.dim_in_pixel();
        let (plots, rest) = body.split_vertically(bh * 50 / 100);
        draw_grid(&plots, 2, &self.panels()?, true)?;
        let used = draw_key(&rest, &self.key(), fs)?;
        let rest = rest.margin(used as i32 + 4, 0, 0, 0);
        let all: Vec<ShapeData> = self.runs.iter().flat_map(|r| r.shapes.clone()).collect();
        if all.is_empty() {
            let (rw, _) = rest.dim_in_pixel();
            return text(
                &rest,
                "no saved shapes in the run directories: shape rows omitted",
                (rw as i32 / 2, 2),
                fs,
                super::pathway_figs::WARN,
                false,
            );
        }
        let radius = common_radius(&all);
        let rows = rest.split_evenly((self.runs.len(), 1));
        for (i, (row, r)) in rows.iter().zip(&self.runs).enumerate() {
            let (rw, _) = row.dim_in_pixel();
            let (color, _, _) = style_of(i);
            text(row, &r.label, (rw as i32 / 2, 0), fs, color, true)?;
            let insets: Vec<RowInset> = r
                .shapes
                .iter()
                .map(|s| {
                    let b = &s.descriptors.bbox;
                    let center = [
                        0.5 * (b.min[0] + b.max[0]),
                        0.5 * (b.min[1] + b.max[1]),
                        0.5 * (b.min[2] + b.max[2]),
                    ];
                    let (label, label_color) = inset_label(s);
                    RowInset {
                        label,
                        label_color,
                        shape: s,
                        view: inset_view(&r.run, center, radius),
                    }
                })
                .collect();
            draw_curvature_row(&row.margin(fs as i32 + 6, 0, 0, 0), &insets, fs - 2)?;
        }
        Ok(())
    }
}

/// Draw the figure from `run_dirs` at [`AREA_FIG_SIZE`] and write `<out_stem>.svg`, `.png`
/// and the sidecar `.json` (parameters: the [`AreaSummary`]).
pub fn area_figure(run_dirs: &[&Path], out_stem: &Path) -> Result<FigureOutput> {
    let fig = AreaFig::read(run_dirs)?;
    let out = write_figure(out_stem, AREA_FIG_SIZE, &fig)?;
    let mut inputs: Vec<PathBuf> = Vec::new();
    for (r, dir) in fig.runs.iter().zip(run_dirs) {
        inputs.push(dir.join("run.json"));
        inputs.push(dir.join("pathway.csv"));
        if !r.shapes.is_empty() {
            inputs.push(dir.join("rest.ply"));
            inputs.extend(r.shapes.iter().map(|s| s.saved.path.clone()));
        }
    }
    write_provenance("s-area", &inputs, &fig.summary, &out, out_stem)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::fixtures::{fixture, snapshot};

    #[test]
    fn area_figure_of_the_fixture_runs() {
        let dirs = [
            fixture("area", "a0.25"),
            fixture("tricolpate", "g7000_f0.01"),
            fixture("area", "a0.41"),
        ];
        let runs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
        let mut fig = AreaFig::read(&runs).expect("area figure");
        fig.font_size = 10;
        let s = &fig.summary;
        let phis: Vec<f64> = s.runs.iter().map(|r| r.area_fraction).collect();
        assert_eq!(phis, vec![0.25, 1.0 / 3.0, 0.41]);
        for r in &s.runs {
            assert_eq!(
                r.estimate,
                closed_grain(r.area_fraction, 3).expect("estimate")
            );
            assert!(r.paper_closure_dv.is_some());
            // The box is measured where the run closed, or at its end.
            assert!(r.closure_dv.is_none_or(|c| c == r.box_dv));
            assert!(r.box_eq_size < 1.0 && r.box_z_size > 1.0, "{r:?}");
        }
        // Larger apertures: the estimate closes later.
        assert!(s.runs[0].estimate.dv_in < s.runs[2].estimate.dv_in);
        let svg = snapshot("s_area", &fig, (750, 780), s);
        assert!(svg.contains("estimate φ + φ² − φ³"));
        assert!(AreaFig::read(&[]).is_err());
    }
}
