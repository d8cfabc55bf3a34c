//! The SI convergence figure (`s-convergence`): the gamma = 7000, f = 0.1 tricolpate pathway on
//! the paper's four meshes ((R0/a)^2 = 422.3, 532.3, 592.4, 1044.6). Top row: the energy of the
//! minimum-energy pathway against Delta V/V0 on each mesh (full line), with the volume where
//! the shape analysis sees C3 symmetry break as a thin vertical line, and the C3-symmetric
//! branch as a dashed grey line where one was computed. Bottom row: the equatorial
//! cross-sections at Delta V/V0 = 0.35 (apertures red, exine black) with their energies and the
//! paper's (28.8, 28.3, 28.2, 28.0).
//!
//! The C3 branch of a run directory `D` is looked for in its sibling `D_c3` (a pathway seeded
//! with the symmetric f = 0.01 shape, see the SI's "Convergence" section). A missing branch is
//! not an error: the panel says so and the summary records it, so the figure can be drawn
//! before the seeded runs exist. The C3-restricted branch (solves kept C3-symmetric on a C3
//! mesh of the same size, [`crate::model::Model::with_symmetry`]) is looked for in `D_sym` and
//! drawn dotted: it is the SI's dashed branch continued past the transition.

use super::figure::{write_figure, Draw, FigureOutput};
use super::font::ensure_font;
use super::insets::band_section;
use super::pathway_figs::{
    common_half_window, draw_key, inset_label, marker_key, pathway_series, run_summary, text,
    write_provenance, Curve, KeyItem, RunSummary, DV_LABEL, WARN,
};
use super::plot::{draw_grid, Dash, Panel, TickFormat, VLine};
use super::run_data::{RunData, ShapeData};
use super::section::draw_section;
use crate::error::{Error, Result};
use crate::rundir::{MeshSource, Row};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Default size of the figure in pixels.
pub const CONVERGENCE_FIG_SIZE: (u32, u32) = (1700, 900);

/// The volume of the bottom row (the paper's).
pub const SECTION_DV: f64 = 0.35;

/// The paper's energies at 0.35 and the suffix of a run's C3-branch sibling (one definition,
/// in the convergence table's module).
pub use crate::convergence::{C3_SUFFIX, PAPER_ENERGY_035, SYM_SUFFIX};

/// Colour of the C3-symmetric branch (the paper's dashed grey).
const C3_COLOR: RGBColor = RGBColor(140, 140, 140);

/// Colour of the C3-restricted branch.
const SYM_COLOR: RGBColor = RGBColor(0x00, 0x72, 0xB2);

/// Colour of the minimum-energy pathways.
const PATH_COLOR: RGBColor = RGBColor(0xD5, 0x5E, 0x00);

/// The C3 branch of one mesh, or why there is none.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct C3Branch {
    /// The directory looked for (last component).
    pub run: String,
    pub present: bool,
    /// Its energy at 0.35 (if present and solved there).
    pub energy_035: Option<f64>,
    pub steps: usize,
}

/// One mesh as summarised.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConvergenceMesh {
    pub run: RunSummary,
    /// The (R0/a)^2 the run asked for and the mesh's own, and its faces.
    pub r2_requested: Option<f64>,
    pub faces: usize,
    /// E/rho_ex on the pathway at 0.35 (`None`: the run did not reach it).
    pub energy_035: Option<f64>,
    /// The paper's energy at 0.35 for this mesh (matched by the requested r2).
    pub paper_energy_035: Option<f64>,
    /// Where C3 symmetry breaks on the forward sweep (run.json; `None`: it does not).
    pub symmetry_breaking_dv: Option<f64>,
    pub c3: C3Branch,
    /// The C3-restricted branch (sibling `_sym`; absent from the JSON when there is none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sym: Option<C3Branch>,
    /// The section drawn: its saved shape's volume, band vertices (aperture, exine).
    pub section_dv: Option<f64>,
    pub band_aperture: Option<usize>,
    pub band_exine: Option<usize>,
}

/// The numbers of the figure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConvergenceSummary {
    pub figure: String,
    pub meshes: Vec<ConvergenceMesh>,
}

/// One mesh with what is drawn from it.
#[derive(Clone, Debug)]
pub struct ConvergenceColumn {
    pub run: RunData,
    pub rows: Vec<Row>,
    pub c3_rows: Option<Vec<Row>>,
    pub sym_rows: Option<Vec<Row>>,
    pub section: Option<ShapeData>,
}

/// The figure read from run directories.
#[derive(Clone, Debug)]
pub struct ConvergenceFig {
    pub columns: Vec<ConvergenceColumn>,
    pub summary: ConvergenceSummary,
    pub font_size: u32,
}

fn energy_at(rows: &[Row], dv: f64, rho: f64) -> Option<f64> {
    rows.iter()
        .find(|r| (r.dv - dv).abs() < 1e-9)
        .map(|r| r.energy / rho)
}

/// `dir` with [`C3_SUFFIX`] appended to its last component.
pub fn c3_dir(dir: &Path) -> PathBuf {
    crate::convergence::sibling(dir, C3_SUFFIX)
}

impl ConvergenceFig {
    /// Read the runs (coarsest mesh first), their C3 siblings where present, and the saved
    /// shape nearest 0.35 of each (within 0.01).
    pub fn read(run_dirs: &[&Path]) -> Result<ConvergenceFig> {
        if run_dirs.is_empty() {
            return Err(Error::param(
                "s-convergence runs",
                0,
                "need at least one run directory",
            ));
        }
        let mut columns = Vec::new();
        let mut meshes = Vec::new();
        for dir in run_dirs {
            let run = RunData::read(dir)?;
            let rho = if run.info.rho_ex > 0.0 {
                run.info.rho_ex
            } else {
                1.0
            };
            let rows: Vec<Row> = run.pathway().into_iter().cloned().collect();
            let c3_path = c3_dir(dir);
            let sibling_rows = |path: &Path| -> Result<Option<Vec<Row>>> {
                if path.join("run.json").is_file() {
                    let c = RunData::read(path)?;
                    Ok(Some(c.pathway().into_iter().cloned().collect()))
                } else {
                    Ok(None)
                }
            };
            let c3 = sibling_rows(&c3_path)?;
            let sym_path = crate::convergence::sibling(dir, SYM_SUFFIX);
            let sym = sibling_rows(&sym_path)?;
            let dir_name = |p: &Path| {
                p.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default()
            };
            let saved = run.saved_shapes()?;
            let near = saved
                .iter()
                .filter(|s| (s.dv - SECTION_DV).abs() <= 0.01 + 1e-9)
                .min_by(|a, b| {
                    (a.dv - SECTION_DV)
                        .abs()
                        .total_cmp(&(b.dv - SECTION_DV).abs())
                })
                .cloned();
            let section = match near {
                Some(s) => run.shapes(&[s])?.pop(),
                None => None,
            };
            let r2_requested = match &run.info.mesh {
                MeshSource::Sphere { r2, .. } => Some(*r2),
                MeshSource::File { .. } => None,
            };
            let paper = r2_requested.and_then(|r2| {
                PAPER_ENERGY_035
                    .iter()
                    .find(|p| (p.0 - r2).abs() < 0.05)
                    .map(|p| p.1)
            });
            let label = format!("(R₀/a)² = {:.1}", run.info.mesh_stats.r2);
            meshes.push(ConvergenceMesh {
                run: run_summary(&run, &label, &rows)?,
                r2_requested,
                faces: run.info.mesh_stats.faces,
                energy_035: energy_at(&rows, SECTION_DV, rho),
                paper_energy_035: paper,
                symmetry_breaking_dv: run.info.symmetry_breaking_dv,
                c3: C3Branch {
                    run: dir_name(&c3_path),
                    present: c3.is_some(),
                    energy_035: c3.as_ref().and_then(|r| energy_at(r, SECTION_DV, rho)),
                    steps: c3.as_ref().map_or(0, Vec::len),
                },
                sym: sym.as_ref().map(|r| C3Branch {
                    run: dir_name(&sym_path),
                    present: true,
                    energy_035: energy_at(r, SECTION_DV, rho),
                    steps: r.len(),
                }),
                section_dv: section.as_ref().map(|s| s.saved.dv),
                band_aperture: section.as_ref().map(|s| s.descriptors.band.n_aperture),
                band_exine: section.as_ref().map(|s| s.descriptors.band.n_exine),
            });
            columns.push(ConvergenceColumn {
                run,
                rows,
                c3_rows: c3,
                sym_rows: sym,
                section,
            });
        }
        Ok(ConvergenceFig {
            columns,
            summary: ConvergenceSummary {
                figure: "s-convergence".into(),
                meshes,
            },
            font_size: 15,
        })
    }

    /// One energy panel per mesh, on a common energy axis.
    pub fn panels(&self) -> Vec<Panel> {
        let mut panels: Vec<Panel> = self
            .columns
            .iter()
            .zip(&self.summary.meshes)
            .map(|(c, m)| {
                let rho = if c.run.info.rho_ex > 0.0 {
                    c.run.info.rho_ex
                } else {
                    1.0
                };
                let curve = |rows: &[Row]| -> Curve {
                    rows.iter()
                        .map(|r| (r.dv, r.energy / rho, r.converged))
                        .collect()
                };
                let mut p = Panel::new(DV_LABEL, "E / ρ_ex")
                    .title(m.run.label.clone())
                    .legend(None);
                if let Some(c3) = &c.c3_rows {
                    for s in pathway_series("", &curve(c3), (C3_COLOR, Dash::Dashed, 2), false) {
                        p = p.series(s);
                    }
                } else {
                    p = p.note("no C3-symmetric branch computed");
                }
                if let Some(sym) = &c.sym_rows {
                    for s in pathway_series("", &curve(sym), (SYM_COLOR, Dash::Dotted, 2), false) {
                        p = p.series(s);
                    }
                }
                for s in pathway_series("", &curve(&c.rows), (PATH_COLOR, Dash::Solid, 2), false) {
                    p = p.series(s);
                }
                if let Some(dv) = m.symmetry_breaking_dv {
                    p = p.vline(
                        VLine::new(dv)
                            .color(RGBColor(60, 60, 60))
                            .dash(Dash::Solid)
                            .width(1),
                    );
                    p = p.note(format!("C3 breaks at ΔV/V₀ = {dv:.3}"));
                }
                p.font_size = self.font_size;
                p.x_ticks = TickFormat::Fixed(2);
                p
            })
            .collect();
        // One energy range for every panel, so the curves compare across meshes.
        let ranges: Vec<(f64, f64)> = panels
            .iter()
            .filter_map(|p| p.ranges().ok().map(|r| r.1))
            .collect();
        if let (Some(lo), Some(hi)) = (
            ranges.iter().map(|r| r.0).reduce(f64::min),
            ranges.iter().map(|r| r.1).reduce(f64::max),
        ) {
            for p in &mut panels {
                p.y_range = Some((lo, hi));
            }
        }
        panels
    }

    fn key(&self) -> Vec<KeyItem> {
        let steps: usize = self.columns.iter().map(|c| c.rows.len()).sum();
        let unconverged: usize = self
            .columns
            .iter()
            .map(|c| c.rows.iter().filter(|r| !r.converged).count())
            .sum();
        let mut items = vec![
            KeyItem::Line((PATH_COLOR, Dash::Solid, 2), "forward sweep".into()),
            KeyItem::Line(
                (C3_COLOR, Dash::Dashed, 2),
                "C3-seeded branch (from the f = 0.01 shape at 0.2)".into(),
            ),
        ];
        if self.columns.iter().any(|c| c.sym_rows.is_some()) {
            items.push(KeyItem::Line(
                (SYM_COLOR, Dash::Dotted, 2),
                "C3-restricted branch (solves kept C3-symmetric, own C3 mesh)".into(),
            ));
        }
        // No filled markers on these curves: only the unconverged steps are marked (hollow).
        items.extend(
            marker_key(PATH_COLOR, unconverged, steps)
                .into_iter()
                .skip(1),
        );
        items.push(KeyItem::Text(
            "thin vertical line: where the shape analysis sees C3 symmetry break".into(),
        ));
        items
    }
}

fn section_label(m: &ConvergenceMesh) -> String {
    let ours = m
        .energy_035
        .map(|e| format!("E/ρ_ex = {e:.1}"))
        .unwrap_or_else(|| "not reached".into());
    match m.paper_energy_035 {
        Some(p) => format!("{ours} (paper {p:.1})"),
        None => ours,
    }
}

impl Draw for ConvergenceFig {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure_font();
        let fs = self.font_size;
        let (w, _) = area.dim_in_pixel();
        let header = format!(
            "mesh convergence: {}, n = 3 colpi, A_ap/A₀ = 1/3; energies and sections at \
             ΔV/V₀ = {SECTION_DV:.2} on {} meshes",
            self.columns[0].run.label(),
            self.columns.len()
        );
        text(area, &header, (w as i32 / 2, 6), fs + 2, BLACK, false)?;
        let body = area.margin(fs as i32 + 14, 4, 6, 6);
        let (_, bh) = body.dim_in_pixel();
        let (plots, rest) = body.split_vertically(bh * 52 / 100);
        let n = self.columns.len();
        draw_grid(&plots, n, &self.panels(), true)?;
        let used = draw_key(&rest, &self.key(), fs)?;
        let rest = rest.margin(used as i32 + 4, 0, 0, 0);
        let shapes: Vec<ShapeData> = self
            .columns
            .iter()
            .filter_map(|c| c.section.clone())
            .collect();
        let half = common_half_window(&shapes);
        for ((cell, c), m) in rest
            .split_evenly((1, n))
            .iter()
            .zip(&self.columns)
            .zip(&self.summary.meshes)
        {
            let (cw, _) = cell.dim_in_pixel();
            let Some(s) = &c.section else {
                text(
                    cell,
                    &format!("{}: no saved shape at ΔV/V₀ = {SECTION_DV:.2}", m.run.label),
                    (cw as i32 / 2, 2),
                    fs,
                    WARN,
                    false,
                )?;
                continue;
            };
            let (label, color) = inset_label(s);
            text(
                cell,
                &format!("{}: {label}", m.run.label),
                (cw as i32 / 2, 0),
                fs,
                color,
                true,
            )?;
            text(
                cell,
                &section_label(m),
                (cw as i32 / 2, fs as i32 + 6),
                fs,
                BLACK,
                false,
            )?;
            let mut sec = band_section(&s.descriptors, true).window([0.0, 0.0], half);
            sec.font_size = fs;
            draw_section(&cell.margin(2 * fs as i32 + 12, 0, 0, 0), &sec)?;
        }
        Ok(())
    }
}

/// Draw the figure from `run_dirs` (coarsest mesh first) at [`CONVERGENCE_FIG_SIZE`] and write
/// `<out_stem>.svg`, `.png` and the sidecar `.json` (parameters: the
/// [`ConvergenceSummary`], including which C3 branches were missing).
pub fn convergence_figure(run_dirs: &[&Path], out_stem: &Path) -> Result<FigureOutput> {
    let fig = ConvergenceFig::read(run_dirs)?;
    let out = write_figure(out_stem, CONVERGENCE_FIG_SIZE, &fig)?;
    let mut inputs: Vec<PathBuf> = Vec::new();
    // The files of one run directory that the figure reads.
    let run_files = |d: &Path| [d.join("run.json"), d.join("pathway.csv")];
    for (c, dir) in fig.columns.iter().zip(run_dirs) {
        inputs.extend(run_files(dir));
        if c.c3_rows.is_some() {
            inputs.extend(run_files(&c3_dir(dir)));
        }
        if c.sym_rows.is_some() {
            inputs.extend(run_files(&crate::convergence::sibling(dir, SYM_SUFFIX)));
        }
        if let Some(s) = &c.section {
            inputs.push(dir.join("rest.ply"));
            inputs.push(s.saved.path.clone());
        }
    }
    write_provenance("s-convergence", &inputs, &fig.summary, &out, out_stem)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::fixtures::{fixture, snapshot};

    fn dirs() -> Vec<PathBuf> {
        ["r422.3", "r532.3", "r592.4", "r1044.6"]
            .iter()
            .map(|r| fixture("convergence", r))
            .collect()
    }

    #[test]
    fn convergence_figure_of_the_fixture_runs() {
        let dirs = dirs();
        let runs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
        let mut fig = ConvergenceFig::read(&runs).expect("convergence figure");
        fig.font_size = 10;
        let s = &fig.summary;
        // Four different meshes, finer to the right.
        for w in s.meshes.windows(2) {
            assert!(w[1].faces > w[0].faces, "{:?}", s.meshes);
        }
        for m in &s.meshes {
            assert!(!m.c3.present && m.c3.run.ends_with("_c3"));
            assert!(m.energy_035.is_some_and(|e| e > 0.0));
            assert_eq!(m.section_dv, Some(0.35));
            // Quick meshes are not the paper's: no paper energy is claimed for them.
            assert_eq!(m.paper_energy_035, None);
        }
        let svg = snapshot("s_convergence", &fig, (850, 460), s);
        assert!(svg.contains("no C3-symmetric branch computed"));
    }

    /// A sibling `<run>_c3` is drawn as the dashed branch and recorded.
    #[test]
    fn c3_branch_is_read_from_the_sibling_directory() {
        let tmp = crate::render::pathway_figs::tests::temp_dir("c3");
        let copy = |from: &Path, to: &Path| {
            std::fs::create_dir_all(to).expect("dir");
            for f in ["run.json", "pathway.csv"] {
                std::fs::copy(from.join(f), to.join(f)).expect("copy");
            }
        };
        let src = &dirs()[0];
        let run = tmp.join("r422.3");
        copy(src, &run);
        copy(src, &c3_dir(&run));
        let fig = ConvergenceFig::read(&[run.as_path()]).expect("figure");
        let m = &fig.summary.meshes[0];
        assert!(m.c3.present);
        assert_eq!(m.c3.run, "r422.3_c3");
        assert_eq!(m.c3.energy_035, m.energy_035);
        assert_eq!(m.section_dv, None, "no shapes were copied");
        let svg = crate::render::figure::render_svg(&fig, (500, 400)).expect("svg");
        assert!(!svg.contains("no C3-symmetric branch computed"));
        assert!(svg.contains("no saved shape at ΔV/V₀ = 0.35"));
        std::fs::remove_dir_all(&tmp).ok();
    }
}
