//! Figure s-mesh-error: the discretization error of the convergence study against its cost,
//! drawn from mesh-convergence tables only (`convergence.csv` of [`crate::convergence`]).
//!
//! Three panels:
//! - (a) E/rho_ex at Delta V/V0 = 0.35 against (a/R0)^2 = 1/(R0/a)^2: the forward pathway (solid,
//!   hollow where the step did not converge), the C3-seeded branch (grey dashed: the `_c3` run,
//!   which need not stay symmetric up to 0.35), the
//!   least-squares line E_inf + C a^2 down to a = 0 (dotted), and the paper's four energies
//!   with the same fit (black);
//! - (b) the relative error |E - E_inf| / E_inf of the lowest branch against the forward
//!   pathway's wall time, log-log, one point per mesh and one curve per solver. E_inf is the
//!   least-squares limit of the first table's lowest energies, so every solver is measured
//!   against one reference;
//! - (c) where the minimum-energy pathway, the forward pathway and the C3 branch lose C3
//!   symmetry against (a/R0)^2, with the paper's 0.25.
//!
//! One table per solver: the convergence scene runs Newton only; a table made from a
//! convergence stage run with another solver (scene key `solver`) adds that solver's curve.
//! Solvers without a table are named in the figure's note.

use super::accuracy_fig::log_range;
use super::colormap::categorical;
use super::figure::{write_figure, Draw, FigureOutput};
use super::plot::{draw_grid, Corner, Dash, Panel, Series, TickFormat};
use super::Provenance;
use crate::accuracy::{solver_name, SOLVERS};
use crate::convergence::{
    extrapolate, read_csv, Extrapolation, MeshRow, CONVERGENCE_DV, PAPER_ENERGY_035,
    PAPER_TRANSITION_DV,
};
use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Figure size in pixels.
pub const SIZE: (u32, u32) = (1800, 620);

/// Errors below this are drawn at it (the axis says so).
pub const FLOOR: f64 = 1e-12;

const C3_COLOR: RGBColor = RGBColor(140, 140, 140);
const PAPER_COLOR: RGBColor = RGBColor(0, 0, 0);

/// One mesh of one solver as drawn.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MeshPoint {
    pub run: String,
    pub solver: String,
    pub a2: f64,
    pub seconds: f64,
    pub seconds_total: f64,
    pub energy_035: Option<f64>,
    pub branch: Option<String>,
    /// |energy_035 - E_inf| / E_inf against the figure's reference limit.
    pub rel_error: Option<f64>,
    pub transition_dv: Option<f64>,
    pub c3_transition_dv: Option<f64>,
    pub transition_dv_min: Option<f64>,
}

/// The numbers of the figure (its provenance parameters and snapshot).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MeshErrorSummary {
    pub figure: String,
    pub dv: f64,
    /// The reference limit of panel (b): least squares on the first table's lowest energies.
    pub e_inf: f64,
    pub e_inf_stderr: Option<f64>,
    pub model: String,
    pub paper_e_inf: f64,
    pub observed_order: Option<f64>,
    pub solvers: Vec<String>,
    /// Solvers without a table (no per-mesh pathways).
    pub missing_solvers: Vec<String>,
    pub points: Vec<MeshPoint>,
}

/// The figure: the tables' rows per solver, the first table's extrapolation.
#[derive(Clone, Debug)]
pub struct MeshErrorFig {
    /// (solver, rows coarsest first), in [`SOLVERS`] order.
    pub solvers: Vec<(String, Vec<MeshRow>)>,
    pub extrapolation: Extrapolation,
    pub summary: MeshErrorSummary,
    pub font_size: u32,
}

fn solver_index(name: &str) -> usize {
    SOLVERS
        .iter()
        .position(|k| solver_name(*k) == name)
        .unwrap_or(SOLVERS.len())
}

fn log10_floor(v: f64) -> f64 {
    v.max(FLOOR).log10()
}

impl MeshErrorFig {
    /// The figure of `tables` (rows as read from `convergence.csv`; the first table gives the
    /// reference limit). Rows are grouped by their `solver` column.
    pub fn new(tables: &[Vec<MeshRow>]) -> Result<MeshErrorFig> {
        let first = tables.first().ok_or_else(|| {
            Error::param(
                "s-mesh-error tables",
                0,
                "need at least one convergence table",
            )
        })?;
        let ex = extrapolate(first)?;
        let lowest = ex.lowest.clone().ok_or_else(|| {
            Error::Numerical(
                "s-mesh-error: the first table has fewer than two meshes with a usable energy \
                 at 0.35, so there is no continuum limit to measure errors against"
                    .into(),
            )
        })?;
        let mut by_solver: Vec<(String, Vec<MeshRow>)> = Vec::new();
        for r in tables.iter().flatten() {
            match by_solver.iter_mut().find(|(s, _)| *s == r.solver) {
                Some((_, rows)) => rows.push(r.clone()),
                None => by_solver.push((r.solver.clone(), vec![r.clone()])),
            }
        }
        by_solver.sort_by_key(|(s, _)| solver_index(s));
        for (_, rows) in &mut by_solver {
            rows.sort_by(|a, b| b.a.total_cmp(&a.a));
        }
        let e_inf = lowest.e_inf;
        let points = by_solver
            .iter()
            .flat_map(|(_, rows)| rows.iter())
            .map(|r| MeshPoint {
                run: r.run.clone(),
                solver: r.solver.clone(),
                a2: r.a * r.a,
                seconds: r.seconds,
                seconds_total: r.seconds_total,
                energy_035: r.energy_035,
                branch: r.branch.clone(),
                rel_error: r.energy_035.map(|e| ((e - e_inf) / e_inf).abs()),
                transition_dv: r.transition_dv,
                c3_transition_dv: r.c3_transition_dv,
                transition_dv_min: r.transition_dv_min,
            })
            .collect();
        let solvers: Vec<String> = by_solver.iter().map(|(s, _)| s.clone()).collect();
        let missing_solvers = SOLVERS
            .iter()
            .map(|k| solver_name(*k).to_string())
            .filter(|s| !solvers.contains(s))
            .collect();
        let summary = MeshErrorSummary {
            figure: "s-mesh-error".into(),
            dv: CONVERGENCE_DV,
            e_inf,
            e_inf_stderr: lowest.e_inf_stderr,
            model: ex.model.clone(),
            paper_e_inf: ex.paper.e_inf,
            observed_order: ex.observed_order.as_ref().and_then(|o| o.p),
            solvers,
            missing_solvers,
            points,
        };
        Ok(MeshErrorFig {
            solvers: by_solver,
            extrapolation: ex,
            summary,
            font_size: 14,
        })
    }

    /// Read the tables and build the figure; returns it with the files read.
    pub fn read(paths: &[&Path]) -> Result<MeshErrorFig> {
        let tables = paths
            .iter()
            .map(|p| read_csv(p))
            .collect::<Result<Vec<_>>>()?;
        MeshErrorFig::new(&tables)
    }

    fn color(solver: &str) -> RGBColor {
        categorical(solver_index(solver))
    }

    /// Panel (a): energies against (a/R0)^2 with the fits.
    fn energy_panel(&self) -> Panel {
        let ex = &self.extrapolation;
        let mut p = Panel::new("(a / R₀)² = 1 / (R₀/a)²", "E / ρ_ex")
            .title(format!(
                "E/ρ_ex at ΔV/V₀ = {CONVERGENCE_DV:.2} against the mesh"
            ))
            .legend(Some(Corner::LowerRight));
        let paper_a2_max: f64 = PAPER_ENERGY_035
            .iter()
            .map(|m| 1.0 / m.0)
            .fold(0.0, f64::max);
        let mut ours_a2_max: f64 = 0.0;
        for (solver, rows) in &self.solvers {
            let color = Self::color(solver);
            let fwd: Vec<(f64, f64, bool)> = rows
                .iter()
                .filter_map(|r| {
                    r.energy_035_forward
                        .map(|e| (r.a * r.a, e, r.converged_035_forward == Some(true)))
                })
                .collect();
            ours_a2_max = rows.iter().map(|r| r.a * r.a).fold(ours_a2_max, f64::max);
            p = p.series(
                Series::new(
                    format!("{solver}: forward pathway"),
                    fwd.iter().map(|q| (q.0, q.1)).collect(),
                )
                .color(color)
                .hollow(fwd.iter().map(|q| !q.2).collect()),
            );
            let c3: Vec<(f64, f64, bool)> = rows
                .iter()
                .filter_map(|r| {
                    r.energy_035_c3
                        .map(|e| (r.a * r.a, e, r.converged_035_c3 == Some(true)))
                })
                .collect();
            if !c3.is_empty() {
                p = p.series(
                    Series::new(
                        format!("{solver}: C3-seeded branch"),
                        c3.iter().map(|q| (q.0, q.1)).collect(),
                    )
                    .color(C3_COLOR)
                    .dash(Dash::Dashed)
                    .hollow(c3.iter().map(|q| !q.2).collect()),
                );
            }
        }
        // Each fit line from a = 0 to its own coarsest mesh.
        let line = |e_inf: f64, c: f64, to: f64| vec![(0.0, e_inf), (to, e_inf + c * to)];
        if let Some(f) = &ex.lowest {
            let color = self.solvers.first().map_or(BLACK, |(s, _)| Self::color(s));
            p = p.series(
                Series::new(
                    "fit E∞ + C a² (lowest branch)",
                    line(f.e_inf, f.c, ours_a2_max),
                )
                .color(color)
                .dash(Dash::Dotted)
                .width(1),
            );
            p = p.series(
                Series::new("", vec![(0.0, f.e_inf)])
                    .color(color)
                    .markers(true),
            );
        }
        let paper: Vec<(f64, f64)> = PAPER_ENERGY_035.iter().map(|m| (1.0 / m.0, m.1)).collect();
        p = p.series(
            Series::new("paper (SI)", paper)
                .color(PAPER_COLOR)
                .markers(true)
                .width(1),
        );
        p = p.series(
            Series::new("", line(ex.paper.e_inf, ex.paper.c, paper_a2_max))
                .color(PAPER_COLOR)
                .dash(Dash::Dotted)
                .width(1),
        );
        let s = &self.summary;
        p = p.note(format!(
            "E∞ = {:.3}{} (ours), {:.2} (paper's values)",
            s.e_inf,
            s.e_inf_stderr
                .map_or(String::new(), |e| format!(" ± {e:.3}")),
            s.paper_e_inf
        ));
        p = p.note(match &ex.observed_order {
            Some(o) => match o.p {
                Some(q) => format!("observed order in a (3 finest): {q:.2}"),
                None => format!("observed order: undefined ({})", short(&o.status)),
            },
            None => "observed order: fewer than 3 meshes".into(),
        });
        p.x_range = Some((0.0, ours_a2_max.max(paper_a2_max) * 1.06));
        p.x_ticks = TickFormat::Fixed(4);
        p.font_size = self.font_size;
        p.notes_corner = Corner::UpperLeft;
        p
    }

    /// Panel (b): relative error against wall time, log-log.
    fn error_panel(&self) -> Panel {
        let mut p = Panel::new(
            "wall time of the forward pathway 0 → 0.35 (s)",
            "|E − E∞| / E∞",
        )
        .title("discretization error against run time")
        .ticks(TickFormat::Log10, TickFormat::Log10)
        .legend(Some(Corner::UpperRight));
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        let mut floored = false;
        for (solver, _) in &self.solvers {
            let mut pts: Vec<(f64, f64, &str)> = self
                .summary
                .points
                .iter()
                .filter(|q| q.solver == *solver)
                .filter_map(|q| q.rel_error.map(|e| (q.seconds, e, q.run.as_str())))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            floored |= pts.iter().any(|q| q.1 < FLOOR);
            let logged: Vec<(f64, f64)> = pts
                .iter()
                .map(|q| (log10_floor(q.0), log10_floor(q.1)))
                .collect();
            xs.extend(logged.iter().map(|q| q.0));
            ys.extend(logged.iter().map(|q| q.1));
            p = p.series(
                Series::new(solver.clone(), logged)
                    .color(Self::color(solver))
                    .markers(true),
            );
            for q in &pts {
                p = p.note(format!("{solver} {}: {:.1} s, {:.2e}", q.2, q.0, q.1));
            }
        }
        if !self.summary.missing_solvers.is_empty() {
            p = p.note(format!(
                "no per-mesh runs of {}",
                self.summary.missing_solvers.join(", ")
            ));
            p = p.note("(pathway cost: see s-accuracy)");
        }
        let (x0, x1) = log_range(&xs);
        let (y0, y1) = log_range(&ys);
        // The notes sit in the lower left, one line per point: extend the axis downwards so
        // the data keep the part of the panel above them (about 4.5 % of its height per line).
        let room = (0.05 + 0.045 * p.notes.len() as f64).min(0.7);
        let y0 = y1 - (y1 - y0) / (1.0 - room);
        p = p.x_range(x0, x1).y_range(y0, y1);
        if floored {
            p.y_label = format!("|E − E∞| / E∞ (floored at {FLOOR:.0e})");
        }
        p.font_size = self.font_size;
        p.notes_corner = Corner::LowerLeft;
        p
    }

    /// Panel (c): transition volumes against (a/R0)^2.
    fn transition_panel(&self) -> Panel {
        let mut p = Panel::new("(a / R₀)²", "ΔV / V₀")
            .title("where C3 symmetry is lost")
            .legend(Some(Corner::LowerRight));
        let mut a2_max: f64 = 0.0;
        for (solver, rows) in &self.solvers {
            let color = Self::color(solver);
            a2_max = rows.iter().map(|r| r.a * r.a).fold(a2_max, f64::max);
            let at = |pick: fn(&MeshRow) -> Option<f64>| -> Vec<(f64, f64)> {
                rows.iter()
                    .filter_map(|r| pick(r).map(|d| (r.a * r.a, d)))
                    .collect()
            };
            p = p.series(
                Series::new(
                    format!("{solver}: minimum-energy pathway"),
                    at(|r| r.transition_dv_min),
                )
                .color(color)
                .markers(true),
            );
            p = p.series(
                Series::new(
                    format!("{solver}: forward pathway"),
                    at(|r| r.transition_dv),
                )
                .color(color)
                .dash(Dash::Dotted)
                .width(1)
                .markers(true),
            );
            let c3: Vec<(f64, f64)> = rows
                .iter()
                .filter_map(|r| r.c3_transition_dv.map(|d| (r.a * r.a, d)))
                .collect();
            if !c3.is_empty() {
                p = p.series(
                    Series::new(format!("{solver}: C3 branch"), c3)
                        .color(C3_COLOR)
                        .dash(Dash::Dashed)
                        .markers(true),
                );
            }
        }
        let a2_max = a2_max.max(1.0 / PAPER_ENERGY_035[0].0) * 1.06;
        p = p.series(
            Series::new(
                "paper: about 0.25",
                vec![(0.0, PAPER_TRANSITION_DV), (a2_max, PAPER_TRANSITION_DV)],
            )
            .color(PAPER_COLOR)
            .dash(Dash::Dotted)
            .width(1),
        );
        // Room below the data for the legend.
        let dvs: Vec<f64> = p
            .series
            .iter()
            .flat_map(|x| x.points.iter().map(|q| q.1))
            .filter(|v| v.is_finite())
            .collect();
        let lo = dvs.iter().copied().fold(PAPER_TRANSITION_DV, f64::min);
        let hi = dvs.iter().copied().fold(PAPER_TRANSITION_DV, f64::max);
        p.y_range = Some((
            lo - 0.35 * (hi - lo).max(0.05),
            hi + 0.1 * (hi - lo).max(0.05),
        ));
        p.x_range = Some((0.0, a2_max));
        p.x_ticks = TickFormat::Fixed(4);
        p.y_ticks = TickFormat::Fixed(2);
        p.font_size = self.font_size;
        p
    }

    pub fn panels(&self) -> Vec<Panel> {
        vec![
            self.energy_panel(),
            self.error_panel(),
            self.transition_panel(),
        ]
    }
}

/// The first clause of a status message (the part before a colon).
fn short(s: &str) -> &str {
    s.split(':').next().unwrap_or(s)
}

impl Draw for MeshErrorFig {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        draw_grid(area, 3, &self.panels(), true)
    }
}

/// Read the tables `paths` (first: the reference), write `<out>.svg`, `<out>.png` and the
/// provenance sidecar `<out>.json` (inputs hashed, the [`MeshErrorSummary`] as parameters).
pub fn mesh_error_figure(paths: &[&Path], out: &Path) -> Result<FigureOutput> {
    let fig = MeshErrorFig::read(paths)?;
    let written = write_figure(out, SIZE, &fig)?;
    let mut prov = Provenance::new("s-mesh-error");
    for p in paths {
        prov = prov.input(p)?;
    }
    let params = serde_json::to_value(&fig.summary)
        .map_err(|e| Error::Numerical(format!("summary of s-mesh-error: {e}")))?;
    prov.parameters(params).output(&written).write(out)?;
    Ok(written)
}

/// The table paths as `&Path`s (for the command line).
pub fn as_paths(p: &[PathBuf]) -> Vec<&Path> {
    p.iter().map(PathBuf::as_path).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::fixtures::{fixtures_root, snapshot};

    fn fixture_table() -> PathBuf {
        fixtures_root().join("convergence/convergence.csv")
    }

    #[test]
    fn mesh_error_figure_of_the_fixture_table() {
        let path = fixture_table();
        let mut fig = MeshErrorFig::read(&[path.as_path()]).expect("figure");
        fig.font_size = 10;
        let s = &fig.summary;
        assert_eq!(s.solvers, ["newton"]);
        assert_eq!(
            s.missing_solvers,
            ["cg_penalty", "cg_augmented", "lbfgs_augmented"]
        );
        assert_eq!(s.points.len(), 4);
        for q in &s.points {
            assert!(q.rel_error.is_some_and(|e| e.is_finite()), "{q:?}");
        }
        let panels = fig.panels();
        assert_eq!(panels.len(), 3);
        // Panel (b): one curve, one point per mesh, in log10 of the seconds.
        let curve: Vec<&Series> = panels[1]
            .series
            .iter()
            .filter(|x| x.name == "newton")
            .collect();
        assert_eq!(curve.len(), 1);
        assert_eq!(curve[0].points.len(), 4);
        let svg = snapshot("s_mesh_error", &fig, (1200, 420), s);
        assert!(svg.contains("no per-mesh runs of cg_penalty"));

        let dir = std::env::temp_dir().join(format!("pollen-mesh-error-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let out = dir.join("s-mesh-error");
        let w = mesh_error_figure(&[path.as_path()], &out).expect("written");
        assert!(w.png_path.exists() && w.svg_path.exists());
        let prov = std::fs::read_to_string(dir.join("s-mesh-error.json")).expect("provenance");
        assert!(prov.contains("convergence.csv") && prov.contains("git_revision"));
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A second table with another solver adds a curve measured against the first table's
    /// limit; C3 energies add the dashed branch.
    #[test]
    fn one_curve_per_solver_and_the_c3_branch() {
        let rows = read_csv(&fixture_table()).expect("table");
        let other: Vec<MeshRow> = rows
            .iter()
            .map(|r| MeshRow {
                solver: "lbfgs_augmented".into(),
                seconds: r.seconds * 10.0,
                energy_035: r.energy_035.map(|e| e + 0.01),
                energy_035_c3: r.energy_035.map(|e| e + 0.5),
                converged_035_c3: Some(true),
                c3_transition_dv: Some(0.26),
                ..r.clone()
            })
            .collect();
        let fig = MeshErrorFig::new(&[rows.clone(), other]).expect("figure");
        let s = &fig.summary;
        assert_eq!(s.solvers, ["newton", "lbfgs_augmented"]);
        assert_eq!(s.e_inf, MeshErrorFig::new(&[rows]).unwrap().summary.e_inf);
        let panels = fig.panels();
        assert!(panels[1].series.iter().any(|x| x.name == "lbfgs_augmented"));
        assert!(panels[0]
            .series
            .iter()
            .any(|x| x.name == "lbfgs_augmented: C3-seeded branch" && x.dash == Dash::Dashed));
        assert!(panels[2]
            .series
            .iter()
            .any(|x| x.name == "lbfgs_augmented: C3 branch"));
        assert!(MeshErrorFig::new(&[]).is_err());
    }
}
