//! Figure s-accuracy: error against wall time of the constrained solvers, log-log, drawn from
//! the accuracy study's CSVs only (`step.csv`, `pathway.csv` of [`crate::accuracy`]).
//!
//! One row of three panels per CSV present: stationarity residual kkt, volume error
//! |V - Vt|/V0, and energy error |E - E_ref|/E_ref, each against wall time. One line per solver
//! connects its tolerance levels from loose to tight; markers are filled for converged solves
//! (pathways: every step converged) and hollow for the others. For pathways the solid line is
//! the worst step and the dashed one the median step (kkt, vol_err), and the energy error is
//! the one at the last volume solved. The accuracy target is a dotted grey line. Both axes hold
//! log10 values labelled as powers of ten ([`TickFormat::Log10`]); errors below
//! [`FLOOR`] are drawn at the floor (and the axis label says so).

use super::colormap::categorical;
use super::figure::{write_figure, Draw, FigureOutput};
use super::plot::{draw_grid, Corner, Dash, Panel, Series, TickFormat};
use super::Provenance;
use crate::accuracy::{read_rows, solver_name, Target, SOLVERS};
use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Smallest error drawn (values below are drawn here: rounding level).
pub const FLOOR: f64 = 1e-16;

/// Figure size in pixels.
pub const SIZE: (u32, u32) = (1500, 940);

/// The columns the figure reads from either CSV (others are ignored).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct PlotRow {
    pub solver: String,
    pub kkt_tol: f64,
    pub vol_tol: f64,
    pub seconds: f64,
    pub kkt: f64,
    pub vol_err: f64,
    pub energy_rel_err: f64,
    pub converged: bool,
    /// Pathway rows only.
    #[serde(default)]
    pub kkt_median: Option<f64>,
    #[serde(default)]
    pub vol_err_median: Option<f64>,
    #[serde(default)]
    pub r2: Option<f64>,
    #[serde(default)]
    pub last_dv: Option<f64>,
    /// Step rows only: the step's start and target Delta V/V0.
    #[serde(default)]
    pub dv_from: Option<f64>,
    #[serde(default)]
    pub dv_to: Option<f64>,
}

/// The figure's data: the step rows and the pathway rows (either may be empty, not both).
#[derive(Clone, Debug)]
pub struct AccuracyFigure {
    pub step: Vec<PlotRow>,
    pub pathway: Vec<PlotRow>,
    pub target: Target,
}

impl AccuracyFigure {
    /// Read `step.csv` and `pathway.csv` from `dir` (a missing file gives no panels; both
    /// missing is an error). Returns the figure and the files read.
    pub fn from_dir(dir: &Path) -> Result<(AccuracyFigure, Vec<PathBuf>)> {
        let mut inputs = Vec::new();
        let mut read = |name: &str| -> Result<Vec<PlotRow>> {
            let p = dir.join(name);
            if p.exists() {
                let rows = read_rows(&p)?;
                inputs.push(p);
                Ok(rows)
            } else {
                Ok(Vec::new())
            }
        };
        let step = read("step.csv")?;
        let pathway = read("pathway.csv")?;
        if step.is_empty() && pathway.is_empty() {
            return Err(Error::Mismatch(format!(
                "{}: no rows in step.csv or pathway.csv (run `pollen accuracy` first)",
                dir.display()
            )));
        }
        Ok((
            AccuracyFigure {
                step,
                pathway,
                target: Target::default(),
            },
            inputs,
        ))
    }

    /// The panels, row by row: step (kkt, vol_err, energy), then pathway (same).
    pub fn panels(&self) -> Vec<Panel> {
        let mut panels = Vec::new();
        if !self.step.is_empty() {
            let r2 = self.step.iter().find_map(|r| r.r2);
            let step = |r: &PlotRow| r.dv_from.zip(r.dv_to);
            let head = match self.step.iter().find_map(step) {
                Some((a, b)) => format!("one step {a} \u{2192} {b}{}", r2_label(r2)),
                None => format!("one step{}", r2_label(r2)),
            };
            panels.extend(self.row_panels(&self.step, &head, false));
        }
        if !self.pathway.is_empty() {
            let r2 = self.pathway.iter().find_map(|r| r.r2);
            let last = self
                .pathway
                .iter()
                .filter_map(|r| r.last_dv)
                .fold(0.0, f64::max);
            let head = format!("pathway 0 \u{2192} {last}{}", r2_label(r2));
            panels.extend(self.row_panels(&self.pathway, &head, true));
        }
        panels
    }

    fn row_panels(&self, rows: &[PlotRow], head: &str, pathway: bool) -> Vec<Panel> {
        let xs: Vec<f64> = rows.iter().map(|r| log10_floor(r.seconds)).collect();
        let (xlo, xhi) = (
            xs.iter().copied().fold(f64::INFINITY, f64::min),
            xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        let x_label = if pathway {
            "total wall time (s); hollow: not converged"
        } else {
            "wall time (s); hollow: not converged"
        };
        let measures = [
            Measure {
                what: if pathway {
                    "kkt (worst / median step)"
                } else {
                    "kkt"
                },
                y_label: "stationarity residual kkt",
                value: |r| r.kkt,
                median: Some(|r| r.kkt_median),
                target: Some(self.target.kkt),
            },
            Measure {
                what: if pathway {
                    "volume error (worst / median step)"
                } else {
                    "volume error"
                },
                y_label: "|V \u{2212} Vt| / V0",
                value: |r| r.vol_err,
                median: Some(|r| r.vol_err_median),
                target: Some(self.target.vol_err),
            },
            Measure {
                what: if pathway {
                    "energy error at the last volume"
                } else {
                    "energy error"
                },
                y_label: "|E \u{2212} E_ref| / E_ref",
                value: |r| r.energy_rel_err,
                median: None,
                target: None,
            },
        ];
        let mut panels = Vec::new();
        for (k, m) in measures.into_iter().enumerate() {
            let Measure {
                what,
                y_label,
                value: pick,
                median,
                target,
            } = m;
            let mut panel = Panel::new(x_label, y_label)
                .title(format!("{head}: {what}"))
                .ticks(TickFormat::Log10, TickFormat::Log10)
                .legend((k == 0).then_some(Corner::LowerRight));
            let mut floored = false;
            let mut ys: Vec<f64> = Vec::new();
            for (i, kind) in SOLVERS.iter().enumerate() {
                let name = solver_name(*kind);
                let mut mine: Vec<&PlotRow> = rows.iter().filter(|r| r.solver == name).collect();
                if mine.is_empty() {
                    continue;
                }
                // Loose to tight.
                mine.sort_by(|a, b| {
                    b.kkt_tol
                        .total_cmp(&a.kkt_tol)
                        .then(b.vol_tol.total_cmp(&a.vol_tol))
                });
                let color = categorical(i);
                let pts: Vec<(f64, f64)> = mine
                    .iter()
                    .map(|r| {
                        floored |= pick(r) < FLOOR;
                        (log10_floor(r.seconds), log10_floor(pick(r)))
                    })
                    .collect();
                // Lines as separate two-point segments: plotters draws wide polylines with mitre
                // joins, which spike across the panel where a line turns back on itself (a
                // tighter level that happened to be faster).
                for w in pts.windows(2) {
                    panel = panel.series(Series::new("", w.to_vec()).color(color));
                }
                if let (true, Some(m)) = (pathway, median) {
                    let med: Option<Vec<(f64, f64)>> = mine
                        .iter()
                        .map(|r| m(r).map(|v| (log10_floor(r.seconds), log10_floor(v))))
                        .collect();
                    for w in med.unwrap_or_default().windows(2) {
                        ys.extend([w[0].1, w[1].1]);
                        panel = panel.series(
                            Series::new("", w.to_vec())
                                .color(color)
                                .dash(Dash::Dashed)
                                .width(1),
                        );
                    }
                }
                for (j, (p, r)) in pts.iter().zip(&mine).enumerate() {
                    ys.push(p.1);
                    panel = panel.series(
                        Series::new(if j == 0 { name } else { "" }, vec![*p])
                            .color(color)
                            .hollow(vec![!r.converged]),
                    );
                }
            }
            if let (Some(t), true) = (target, xlo.is_finite() && xhi.is_finite()) {
                let (a, b) = if xhi > xlo {
                    (xlo, xhi)
                } else {
                    (xlo - 0.5, xhi + 0.5)
                };
                ys.push(t.log10());
                panel = panel.series(
                    Series::new(
                        if k == 0 { "target" } else { "" },
                        vec![(a, t.log10()), (b, t.log10())],
                    )
                    .color(RGBColor(120, 120, 120))
                    .dash(Dash::Dotted)
                    .width(1),
                );
            }
            let (x0, x1) = log_range(&xs);
            let (y0, y1) = log_range(&ys);
            panel = panel.x_range(x0, x1).y_range(y0, y1);
            if floored {
                panel.y_label = format!("{y_label} (floored at {FLOOR:.0e})");
            }
            panels.push(panel);
        }
        panels
    }
}

/// One error measure: panel title, axis label, the column (and its median column), target.
struct Measure {
    what: &'static str,
    y_label: &'static str,
    value: fn(&PlotRow) -> f64,
    median: Option<fn(&PlotRow) -> Option<f64>>,
    target: Option<f64>,
}

fn r2_label(r2: Option<f64>) -> String {
    r2.map(|v| format!(", (R0/a)\u{b2} = {v}"))
        .unwrap_or_default()
}

/// An axis range (in decades) around the finite `values`: padded by a quarter decade and
/// at least one decade wide, so that tick labels stay distinct.
pub(crate) fn log_range(values: &[f64]) -> (f64, f64) {
    let lo = values
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    let hi = values
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    if !(lo.is_finite() && hi.is_finite()) {
        return (-1.0, 0.0);
    }
    let (lo, hi) = (lo - 0.25, hi + 0.25);
    let short = (1.0 - (hi - lo)).max(0.0) / 2.0;
    (lo - short, hi + short)
}

/// log10 of `v` floored at [`FLOOR`] (non-finite stays non-finite: a gap in the line).
fn log10_floor(v: f64) -> f64 {
    if v.is_nan() {
        v
    } else {
        v.max(FLOOR).log10()
    }
}

impl Draw for AccuracyFigure {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        draw_grid(area, 3, &self.panels(), true)
    }
}

/// Read the CSVs in `data`, write `<out>.svg`, `<out>.png` and the provenance sidecar
/// `<out>.json`.
pub fn write_accuracy_figure(data: &Path, out: &Path) -> Result<FigureOutput> {
    let (fig, inputs) = AccuracyFigure::from_dir(data)?;
    let rows = u32::from(!fig.step.is_empty()) + u32::from(!fig.pathway.is_empty());
    let size = (SIZE.0, SIZE.1 / 2 * rows);
    let written = write_figure(out, size, &fig)?;
    let mut prov = Provenance::new("s-accuracy");
    for p in &inputs {
        prov = prov.input(p)?;
    }
    prov.parameters(serde_json::json!({
        "data": data.display().to_string(),
        "target_kkt": fig.target.kkt,
        "target_vol_err": fig.target.vol_err,
        "floor": FLOOR,
    }))
    .output(&written)
    .write(out)?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::figure::{fnv1a64, render_rgb, render_svg};

    const STEP: &str = "\
solver,kkt_tol,vol_tol,seconds,kkt,vol_err,energy,energy_rel_err,converged,stop,target_met,iterations,evaluations,r2,dv_from,dv_to
newton,0.01,0.0001,0.5,0.008,1e-9,5.5,1e-4,true,converged,false,3,40,592.4,0.29,0.3
newton,0.0001,0.000001,0.9,8e-5,1e-12,5.5,1e-8,true,converged,false,5,70,592.4,0.29,0.3
newton,0.000001,0.00000001,1.3,7e-7,0,5.5,1e-13,true,converged,true,7,100,592.4,0.29,0.3
cg_penalty,0.01,0.001,20,0.009,9e-4,5.4,2e-3,true,converged,false,9000,18000,592.4,0.29,0.3
cg_penalty,0.0001,0.00001,90,0.002,5e-6,5.5,4e-5,false,max_iterations,false,40000,80000,592.4,0.29,0.3
";
    const PATHWAY: &str = "\
solver,kkt_tol,vol_tol,seconds,kkt,vol_err,kkt_median,vol_err_median,energy_rel_err,energy_rel_err_worst,energy_rel_err_median,converged,target_met,steps,steps_converged,last_dv,iterations,evaluations,r2
newton,0.0001,0.000001,10,9e-5,1e-13,1e-6,1e-15,1e-7,1e-3,1e-8,true,false,31,31,0.3,300,6000,200
newton,0.000001,0.00000001,15,9e-7,1e-14,1e-8,1e-16,1e-11,1e-10,1e-12,true,true,31,31,0.3,400,8000,200
lbfgs_augmented,0.001,0.00001,100,2e-3,1e-5,4e-4,1e-6,1e-3,1e-2,1e-4,false,false,31,27,0.3,90000,190000,200
lbfgs_augmented,0.00001,0.0000001,400,1e-4,1e-6,1e-5,1e-7,1e-4,1e-3,1e-5,false,false,12,2,0.11,300000,600000,200
";

    fn write_fixture(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("pollen-accuracy-fig-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        std::fs::write(dir.join("step.csv"), STEP).expect("step.csv");
        std::fs::write(dir.join("pathway.csv"), PATHWAY).expect("pathway.csv");
        dir
    }

    #[test]
    fn figure_from_fixed_csv_snapshot() {
        let dir = write_fixture("snap");
        let (fig, inputs) = AccuracyFigure::from_dir(&dir).expect("read");
        assert_eq!(inputs.len(), 2);
        assert_eq!(fig.step.len(), 5);
        assert_eq!(fig.pathway[3].kkt_median, Some(1e-5));
        let panels = fig.panels();
        assert_eq!(panels.len(), 6);
        // Hollow markers exactly where the CSV says "not converged" (loose to tight order).
        let cg: Vec<&Series> = panels[0]
            .series
            .iter()
            .filter(|s| s.color == Some(categorical(1)) && s.points.len() == 1)
            .collect();
        assert_eq!(cg[0].name, "cg_penalty");
        assert_eq!(
            cg.iter().flat_map(|s| s.hollow.clone()).collect::<Vec<_>>(),
            vec![false, true]
        );
        assert!((cg[0].points[0].0 - 20f64.log10()).abs() < 1e-12);
        // The zero volume error is drawn at the floor, and the panel says so.
        assert!(panels[1]
            .series
            .iter()
            .any(|s| s.points.iter().any(|p| p.1 == FLOOR.log10())));
        assert!(panels[1].y_label.contains("floored at 1e-16"));
        let svg = render_svg(&fig, (900, 560)).expect("svg");
        insta::assert_snapshot!("accuracy_figure_svg", svg);
        let rgb = render_rgb(&fig, (900, 560)).expect("raster");
        insta::assert_snapshot!(
            "accuracy_figure_rgb_hash",
            format!("{:016x}", fnv1a64(&rgb))
        );

        let out = dir.join("s-accuracy");
        let written = write_accuracy_figure(&dir, &out).expect("written");
        assert!(written.png_path.exists() && written.svg_path.exists());
        let prov = std::fs::read_to_string(dir.join("s-accuracy.json")).expect("provenance");
        assert!(prov.contains("step.csv") && prov.contains("pathway.csv"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn missing_data_is_an_error() {
        let dir = std::env::temp_dir().join(format!("pollen-accuracy-none-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        assert!(AccuracyFigure::from_dir(&dir).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
