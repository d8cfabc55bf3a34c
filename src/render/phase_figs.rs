//! Phase-diagram figures, drawn from the CSVs of [`crate::phase`] only:
//!
//! - [`PhaseGrid`] (Fig. 3 for n = 3, the SI diagrams for n = 2 and n = 4): one cell per
//!   (f, gamma) point, f increasing to the right and gamma upwards, each with the equatorial
//!   cross-section of the point's answer (apertures red) drawn at one common scale, the
//!   elongation 2u_z/(u_x+u_y) as a number, and the cell shaded by its measured regime.
//! - [`RegimeMap`] (Fig. 4): the regimes of n = 1..4 as coloured cells, one panel per n.
//!
//! Markers: a point whose answer did not converge is hatched with a cross and labelled "nc"; a
//! point whose branch search found more than one distinct branch carries a "*" (its answer is
//! the lowest-energy one); a point read by an older shape analysis than this binary's
//! ([`crate::analysis::VERSION`]; `pollen phase-reread` brings it up to date) carries "v<k>"
//! in the grid and a black corner in the maps, and the legend then says so. Regime colours
//! (colour-blind safe, from Okabe-Ito): closed grey, open sky blue, asymmetric vermillion, as
//! light tints behind the sections.

use super::colormap::OKABE_ITO;
use super::drawing_error;
use super::figure::{write_figure, Draw, FigureOutput};
use super::font::{ensure_font, FONT};
use super::provenance::Provenance;
use super::section::{draw_section, Section};
use crate::analysis::Regime;
use crate::error::{Error, Result};
use crate::mesh::Region;
use crate::phase::{self, PointSpec, Row, SectionRow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::BTreeMap;
use std::path::Path;

/// Tint of a regime behind a cell.
pub fn regime_tint(r: Regime) -> RGBColor {
    match r {
        Regime::Closed => RGBColor(0xBE, 0xBE, 0xBE),
        Regime::Open => RGBColor(0xBF, 0xE3, 0xF7),
        Regime::Asymmetric => RGBColor(0xF4, 0xC4, 0xA6),
    }
}

/// Solid colour of a regime (legend, regime maps).
pub fn regime_color(r: Regime) -> RGBColor {
    match r {
        Regime::Closed => RGBColor(0x70, 0x70, 0x70),
        Regime::Open => OKABE_ITO[5],
        Regime::Asymmetric => OKABE_ITO[1],
    }
}

/// Cross-section paths of one point: (region-labelled points, closed).
pub type SectionPaths = Vec<(Vec<([f64; 2], Region)>, bool)>;

/// One diagram read back: rows and the cross-section polylines per point.
#[derive(Clone, Debug)]
pub struct PhaseData {
    pub rows: Vec<Row>,
    /// (f, gamma) bits -> closed/open polylines.
    pub sections: BTreeMap<(u64, u64), SectionPaths>,
    /// Grid points of a partial diagram not computed yet (from the sidecar's `missing`): drawn
    /// as empty grey cells.
    pub missing: Vec<PointSpec>,
}

impl PhaseData {
    /// Read `<stem>.csv` and, if present, `<stem>_sections.csv` (stem = data/phase_n3).
    pub fn read(stem: &Path) -> Result<PhaseData> {
        let csv = stem.with_extension("csv");
        let rows = phase::read_csv(&csv)?;
        if rows.is_empty() {
            return Err(Error::Mismatch(format!("{}: no points", csv.display())));
        }
        let sec = stem.with_file_name(format!(
            "{}_sections.csv",
            stem.file_name().unwrap_or_default().to_string_lossy()
        ));
        let mut sections: BTreeMap<(u64, u64), SectionPaths> = BTreeMap::new();
        if sec.exists() {
            let srows: Vec<SectionRow> = phase::read_sections(&sec)?;
            let mut cur: Option<(u64, u64, usize)> = None;
            for s in srows {
                let key = (s.f.to_bits(), s.gamma.to_bits());
                let region = match s.region.as_str() {
                    "aperture" => Region::Aperture,
                    "exine" => Region::Exine,
                    other => {
                        return Err(Error::Mismatch(format!(
                            "{}: unknown region '{other}'",
                            sec.display()
                        )))
                    }
                };
                let list = sections.entry(key).or_default();
                if cur != Some((key.0, key.1, s.path)) {
                    list.push((Vec::new(), s.closed));
                    cur = Some((key.0, key.1, s.path));
                }
                if let Some(last) = list.last_mut() {
                    last.0.push(([s.x, s.y], region));
                }
            }
        }
        let side = stem.with_extension("json");
        let missing = if side.exists() {
            let text = std::fs::read_to_string(&side).map_err(|e| Error::io(&side, e))?;
            let prov: phase::Provenance = serde_json::from_str(&text)
                .map_err(|e| Error::Mismatch(format!("{}: {e}", side.display())))?;
            prov.missing
        } else {
            Vec::new()
        };
        Ok(PhaseData {
            rows,
            sections,
            missing,
        })
    }

    fn axes(&self) -> (Vec<f64>, Vec<f64>) {
        let mut f: Vec<f64> = self.rows.iter().map(|r| r.f).collect();
        let mut g: Vec<f64> = self.rows.iter().map(|r| r.gamma).collect();
        f.extend(self.missing.iter().map(|p| p.f));
        g.extend(self.missing.iter().map(|p| p.gamma));
        for v in [&mut f, &mut g] {
            v.sort_by(f64::total_cmp);
            v.dedup();
        }
        (f, g)
    }

    /// The diagram the forward branches alone give (the `forward_*` columns): each row's
    /// regime, closed apertures and elongation are its forward branch's, `converged` says
    /// whether that branch is admissible, and the minimum-volume end and the barrier count,
    /// which the forward branch does not record, are dropped (a row of the view keeps the
    /// answer's other fields, which [`RegimeMap`] does not draw; no sections). Points without
    /// a forward reading are listed as `missing`, drawn as empty cells.
    pub fn forward(&self) -> PhaseData {
        let mut missing = self.missing.clone();
        let mut rows = Vec::new();
        for r in &self.rows {
            match (r.forward_regime, r.forward_n_closed, r.forward_elongation) {
                (Some(regime), Some(n_closed), Some(elongation)) => rows.push(Row {
                    regime,
                    n_closed,
                    elongation,
                    converged: r.e_forward.is_some(),
                    min_volume_regime: None,
                    min_volume_closed: None,
                    barrier_faces: 0,
                    analysis_version: r.forward_analysis_version.unwrap_or(1),
                    ..r.clone()
                }),
                _ => missing.push(PointSpec {
                    f: r.f,
                    gamma: r.gamma,
                }),
            }
        }
        PhaseData {
            rows,
            sections: BTreeMap::new(),
            missing,
        }
    }

    fn row(&self, f: f64, gamma: f64) -> Option<&Row> {
        self.rows.iter().find(|r| r.f == f && r.gamma == gamma)
    }

    /// Largest |coordinate| over all sections (the common window).
    fn extent(&self) -> f64 {
        self.sections
            .values()
            .flatten()
            .flat_map(|(pts, _)| pts.iter())
            .map(|(p, _)| p[0].abs().max(p[1].abs()))
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max)
    }
}

fn text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &str,
    at: (i32, i32),
    size: u32,
    pos: Pos,
) -> Result<()> {
    let style = TextStyle::from((FONT, size).into_font())
        .color(&BLACK)
        .pos(pos);
    area.draw(&Text::new(s.to_string(), at, style))
        .map_err(drawing_error("phase label"))
}

fn fmt_num(v: f64) -> String {
    format!("{v}")
}

/// The cross-section grid (Fig. 3 and the SI diagrams).
pub struct PhaseGrid {
    pub data: PhaseData,
    pub title: String,
}

/// Pixel size of a [`PhaseGrid`] with `nf` columns and `ng` rows.
pub fn grid_size(nf: usize, ng: usize) -> (u32, u32) {
    ((110 + 96 * nf as u32).max(600), 146 + 96 * ng as u32)
}

impl Draw for PhaseGrid {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure_font();
        let (fs, gs) = self.data.axes();
        let (left, top, cell) = (80i32, 40i32, 96i32);
        text(
            area,
            &self.title,
            (left, 12),
            15,
            Pos::new(HPos::Left, VPos::Top),
        )?;
        let half = 1.05 * self.data.extent().max(1e-9);
        for (j, &g) in gs.iter().enumerate() {
            // gamma increases upwards.
            let y0 = top + cell * (gs.len() - 1 - j) as i32;
            text(
                area,
                &fmt_num(g),
                (left - 6, y0 + cell / 2),
                12,
                Pos::new(HPos::Right, VPos::Center),
            )?;
            for (i, &f) in fs.iter().enumerate() {
                let x0 = left + cell * i as i32;
                let sub = area.clone().shrink((x0, y0), (cell as u32, cell as u32));
                let Some(r) = self.data.row(f, g) else {
                    if self.data.missing.iter().any(|p| p.f == f && p.gamma == g) {
                        sub.fill(&RGBColor(0xe4, 0xe4, 0xe4))
                            .map_err(drawing_error("missing cell"))?;
                        sub.draw(&Rectangle::new(
                            [(0, 0), (cell - 1, cell - 1)],
                            WHITE.stroke_width(1),
                        ))
                        .map_err(drawing_error("missing cell border"))?;
                        text(
                            &sub,
                            "not computed",
                            (cell / 2, cell / 2),
                            10,
                            Pos::new(HPos::Center, VPos::Center),
                        )?;
                    }
                    continue;
                };
                sub.fill(&regime_tint(r.regime))
                    .map_err(drawing_error("phase cell"))?;
                sub.draw(&Rectangle::new(
                    [(0, 0), (cell - 1, cell - 1)],
                    WHITE.stroke_width(1),
                ))
                .map_err(drawing_error("phase cell border"))?;
                let mut s = Section::new().window([0.0, 0.0], half);
                s.line_width = 1;
                if let Some(lines) = self.data.sections.get(&(f.to_bits(), g.to_bits())) {
                    for (pts, closed) in lines {
                        s = s.polyline(pts.clone(), *closed);
                    }
                }
                draw_section(&sub, &s)?;
                let mut label = format!("{:.2}", r.elongation);
                if r.branches_disagree {
                    label.push('*');
                }
                text(&sub, &label, (3, 2), 11, Pos::new(HPos::Left, VPos::Top))?;
                if stale(r) {
                    text(
                        &sub,
                        &format!("v{}", r.analysis_version),
                        (cell - 4, 2),
                        10,
                        Pos::new(HPos::Right, VPos::Top),
                    )?;
                }
                if r.barrier_faces > 0 {
                    // Barrier-supported: the answer leans on the area barrier (not Eq. 1 alone).
                    text(
                        &sub,
                        &format!("b{}", r.barrier_faces),
                        (4, cell - 3),
                        10,
                        Pos::new(HPos::Left, VPos::Bottom),
                    )?;
                }
                if !r.converged {
                    let c = RGBColor(0x40, 0x40, 0x40);
                    for seg in [
                        [(4, 4), (cell - 5, cell - 5)],
                        [(4, cell - 5), (cell - 5, 4)],
                    ] {
                        sub.draw(&PathElement::new(seg.to_vec(), c.stroke_width(1)))
                            .map_err(drawing_error("unconverged mark"))?;
                    }
                    text(
                        &sub,
                        "nc",
                        (cell - 4, cell - 3),
                        10,
                        Pos::new(HPos::Right, VPos::Bottom),
                    )?;
                }
            }
        }
        let yb = top + cell * gs.len() as i32;
        for (i, &f) in fs.iter().enumerate() {
            text(
                area,
                &fmt_num(f),
                (left + cell * i as i32 + cell / 2, yb + 4),
                12,
                Pos::new(HPos::Center, VPos::Top),
            )?;
        }
        let xr = left + cell * fs.len() as i32;
        text(
            area,
            "f (aperture softness)",
            ((left + xr) / 2, yb + 22),
            13,
            Pos::new(HPos::Center, VPos::Top),
        )?;
        text(
            area,
            "gamma",
            (8, top - 4),
            13,
            Pos::new(HPos::Left, VPos::Bottom),
        )?;
        draw_legend(area, (left, yb + 44))?;
        if self.data.rows.iter().any(stale) {
            text(
                area,
                STALE_NOTE_GRID,
                (left, yb + 92),
                11,
                Pos::new(HPos::Left, VPos::Top),
            )?;
        }
        Ok(())
    }
}

/// The row was read by an older shape analysis than this binary's.
fn stale(r: &Row) -> bool {
    r.analysis_version < crate::analysis::VERSION
}

const STALE_NOTE_GRID: &str =
    "v<k>: read by an older shape analysis (version k; pollen phase-reread updates it)";
const STALE_NOTE_MAP: &str = "black corner: read by an older shape analysis (pollen phase-reread)";
const STALE_NOTE_FORWARD: &str =
    "black corner: read by an older shape analysis (a re-read reads only the answer)";

fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, at: (i32, i32)) -> Result<()> {
    let mut x = at.0;
    for r in [Regime::Closed, Regime::Open, Regime::Asymmetric] {
        area.draw(&Rectangle::new(
            [(x, at.1), (x + 14, at.1 + 14)],
            regime_color(r).filled(),
        ))
        .map_err(drawing_error("legend"))?;
        text(
            area,
            r.as_str(),
            (x + 18, at.1 + 7),
            12,
            Pos::new(HPos::Left, VPos::Center),
        )?;
        x += 100;
    }
    text(
        area,
        "number: elongation;  *: several branches;  x nc: not converged",
        (at.0, at.1 + 22),
        11,
        Pos::new(HPos::Left, VPos::Top),
    )?;
    text(
        area,
        "bN (dot in maps): N faces held by the area barrier",
        (at.0, at.1 + 35),
        11,
        Pos::new(HPos::Left, VPos::Top),
    )
}

/// Which branch a [`RegimeMap`] draws at each point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapView {
    /// The point's answer, the lowest admissible state found (Fig. 4).
    Answer,
    /// The forward branch alone ([`PhaseData::forward`]): the diagram of the pathway dried
    /// from the sphere in one sweep, set beside the answer's to show what the branch search
    /// and the refinement changed.
    Forward,
}

/// Fig. 4: regimes as coloured cells, one panel per diagram (`None`: no data yet). The panels'
/// data are drawn as given; `view` only says in the legend what they are.
pub struct RegimeMap {
    pub panels: Vec<(String, Option<PhaseData>)>,
    pub view: MapView,
}

/// Pixel size of [`RegimeMap`].
pub const REGIME_MAP_SIZE: (u32, u32) = (1100, 432);

impl Draw for RegimeMap {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure_font();
        let h = area.dim_in_pixel().1;
        let (body, legend) = area.split_vertically(h - 62);
        let n = self.panels.len().max(1);
        for (panel, (title, data)) in body.split_evenly((1, n)).iter().zip(&self.panels) {
            text(panel, title, (60, 8), 14, Pos::new(HPos::Left, VPos::Top))?;
            let Some(d) = data else {
                text(
                    panel,
                    "no data",
                    (60, 60),
                    12,
                    Pos::new(HPos::Left, VPos::Top),
                )?;
                continue;
            };
            let (fs, gs) = d.axes();
            let (pw, ph) = panel.dim_in_pixel();
            let (left, top) = (60i32, 34i32);
            let cw = ((pw as i32 - left - 10) / fs.len().max(1) as i32).max(4);
            let chh = ((ph as i32 - top - 48) / gs.len().max(1) as i32).max(4);
            for (j, &g) in gs.iter().enumerate() {
                let y0 = top + chh * (gs.len() - 1 - j) as i32;
                text(
                    panel,
                    &fmt_num(g),
                    (left - 4, y0 + chh / 2),
                    10,
                    Pos::new(HPos::Right, VPos::Center),
                )?;
                for (i, &f) in fs.iter().enumerate() {
                    let x0 = left + cw * i as i32;
                    if d.row(f, g).is_none() && d.missing.iter().any(|p| p.f == f && p.gamma == g) {
                        panel
                            .draw(&Rectangle::new(
                                [(x0, y0), (x0 + cw - 1, y0 + chh - 1)],
                                RGBColor(0xe4, 0xe4, 0xe4).filled(),
                            ))
                            .map_err(drawing_error("missing cell"))?;
                    }
                    if let Some(r) = d.row(f, g) {
                        panel
                            .draw(&Rectangle::new(
                                [(x0, y0), (x0 + cw - 1, y0 + chh - 1)],
                                regime_color(r.fig4_regime()).filled(),
                            ))
                            .map_err(drawing_error("regime cell"))?;
                        if r.min_volume_closed == Some(true) && r.fig4_regime() != Regime::Closed {
                            // Closed at the minimum-volume end, but not regularly (overlap).
                            panel
                                .draw(&Rectangle::new(
                                    [
                                        (x0 + cw / 3, y0 + chh / 3),
                                        (x0 + 2 * cw / 3, y0 + 2 * chh / 3),
                                    ],
                                    regime_color(Regime::Closed).filled(),
                                ))
                                .map_err(drawing_error("closed inset"))?;
                        }
                        if !r.converged {
                            panel
                                .draw(&PathElement::new(
                                    vec![(x0 + 2, y0 + 2), (x0 + cw - 3, y0 + chh - 3)],
                                    WHITE.stroke_width(1),
                                ))
                                .map_err(drawing_error("unconverged mark"))?;
                        }
                        if r.barrier_faces > 0 {
                            panel
                                .draw(&Circle::new((x0 + cw / 2, y0 + chh / 2), 2, WHITE.filled()))
                                .map_err(drawing_error("barrier mark"))?;
                        }
                        if stale(r) {
                            panel
                                .draw(&Polygon::new(
                                    vec![
                                        (x0 + cw - 7, y0),
                                        (x0 + cw - 1, y0),
                                        (x0 + cw - 1, y0 + 6),
                                    ],
                                    BLACK.filled(),
                                ))
                                .map_err(drawing_error("stale mark"))?;
                        }
                    }
                }
            }
            let yb = top + chh * gs.len() as i32;
            for (i, &f) in fs.iter().enumerate() {
                text(
                    panel,
                    &fmt_num(f),
                    (left + cw * i as i32 + cw / 2, yb + 3),
                    10,
                    Pos::new(HPos::Center, VPos::Top),
                )?;
            }
            text(
                panel,
                "f",
                (left + cw * fs.len() as i32 / 2, yb + 18),
                12,
                Pos::new(HPos::Center, VPos::Top),
            )?;
            text(
                panel,
                "gamma",
                (4, top - 4),
                11,
                Pos::new(HPos::Left, VPos::Bottom),
            )?;
        }
        draw_legend(&legend, (60, 4))?;
        let stale_rows = self
            .panels
            .iter()
            .filter_map(|(_, d)| d.as_ref())
            .any(|d| d.rows.iter().any(stale));
        if stale_rows {
            text(
                &legend,
                match self.view {
                    MapView::Answer => STALE_NOTE_MAP,
                    MapView::Forward => STALE_NOTE_FORWARD,
                },
                (560, 26),
                11,
                Pos::new(HPos::Left, VPos::Top),
            )?;
        }
        let note = match self.view {
            MapView::Answer => {
                "inset square: apertures closed at the minimum-volume end, not regularly"
            }
            MapView::Forward => "forward branch at the diagram's volume; grey: none in the CSV",
        };
        text(
            &legend,
            note,
            (560, 39),
            11,
            Pos::new(HPos::Left, VPos::Top),
        )
    }
}

/// Fig. 3 / SI diagram for one stem (data/phase_n3), written to `out` with its provenance.
pub fn phase_grid_figure(stem: &Path, title: &str, name: &str, out: &Path) -> Result<FigureOutput> {
    let data = PhaseData::read(stem)?;
    let (fs, gs) = data.axes();
    let fig = PhaseGrid {
        data,
        title: title.to_string(),
    };
    let o = write_figure(out, grid_size(fs.len(), gs.len()), &fig)?;
    let mut p = Provenance::new(name).input(stem.with_extension("csv"))?;
    let sec = stem.with_file_name(format!(
        "{}_sections.csv",
        stem.file_name().unwrap_or_default().to_string_lossy()
    ));
    if sec.exists() {
        p = p.input(&sec)?;
    }
    let side = stem.with_extension("json");
    if side.exists() {
        p = p.input(&side)?;
    }
    p.parameters(serde_json::json!({ "f": fs, "gamma": gs, "title": title }))
        .output(&o)
        .write(out)?;
    Ok(o)
}

/// Fig. 4 from the stems of n = 1..4 (missing files give an empty panel, named in the sidecar);
/// with [`MapView::Forward`] the same panels drawn from the forward branches. `name` is the
/// figure's name in its provenance.
pub fn regime_map_figure(
    stems: &[(String, &Path)],
    view: MapView,
    name: &str,
    out: &Path,
) -> Result<FigureOutput> {
    let mut panels = Vec::new();
    let mut missing = Vec::new();
    let mut inputs = Vec::new();
    for (title, stem) in stems {
        let csv = stem.with_extension("csv");
        if csv.exists() {
            let data = PhaseData::read(stem)?;
            // Say what a panel's colours mean where it is not the plain diagram: regimes read
            // at the minimum-volume end (n = 1, as in the SI), a partial grid (grey cells).
            let mut title = title.clone();
            match view {
                MapView::Forward => title.push_str(", forward branch"),
                MapView::Answer if data.rows.iter().any(|r| r.min_volume_regime.is_some()) => {
                    title.push_str(", at min. volume")
                }
                MapView::Answer => {}
            }
            if !data.missing.is_empty() {
                let all = data.rows.len() + data.missing.len();
                title.push_str(&format!(" ({} of {all} points)", data.rows.len()));
            }
            let data = match view {
                MapView::Answer => data,
                MapView::Forward => data.forward(),
            };
            panels.push((title, Some(data)));
            inputs.push(csv);
        } else {
            panels.push((title.clone(), None));
            missing.push(csv.display().to_string());
        }
    }
    let o = write_figure(out, REGIME_MAP_SIZE, &RegimeMap { panels, view })?;
    let mut p = Provenance::new(name);
    for i in &inputs {
        p = p.input(i)?;
    }
    let view = match view {
        MapView::Answer => "answer",
        MapView::Forward => "forward",
    };
    p.parameters(serde_json::json!({ "missing": missing, "view": view }))
        .output(&o)
        .write(out)?;
    Ok(o)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::render_svg;

    fn row(f: f64, gamma: f64, regime: Regime, converged: bool) -> Row {
        Row {
            n: 3,
            f,
            gamma,
            dv: 0.35,
            regime,
            elongation: 1.5 + f,
            energy: 10.0,
            n_branches: 1,
            energy_gap: None,
            symmetry_breaking_dv: None,
            converged,
            intersections: 0,
            seconds: 1.0,
            reached_dv: 0.35,
            min_volume_dv: None,
            branch: "forward".into(),
            branches_disagree: !converged,
            eq_size: 0.8,
            z_size: 1.2,
            n_closed: 0,
            cn: 0.0,
            mirror: 0.0,
            e_forward: Some(10.0),
            e_backward: None,
            e_jitter_min: None,
            e_symmetric: None,
            e_barrier: 0.0,
            barrier_faces: 0,
            e_neighbour: None,
            min_volume_regime: None,
            min_volume_gap_a: None,
            min_volume_mirror: None,
            min_volume_opening_a: None,
            min_volume_closed: None,
            analysis_version: crate::analysis::VERSION,
            forward_regime: Some(regime),
            forward_n_closed: Some(0),
            forward_elongation: Some(1.5 + f),
            forward_analysis_version: Some(crate::analysis::VERSION),
        }
    }

    fn data() -> PhaseData {
        let mut sections = BTreeMap::new();
        let ring: Vec<([f64; 2], Region)> = (0..24)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / 24.0;
                let reg = if i % 8 == 0 {
                    Region::Aperture
                } else {
                    Region::Exine
                };
                ([t.cos(), t.sin()], reg)
            })
            .collect();
        sections.insert((0.01f64.to_bits(), 1000f64.to_bits()), vec![(ring, true)]);
        PhaseData {
            rows: vec![
                row(0.01, 1000.0, Regime::Closed, true),
                Row {
                    analysis_version: 1,
                    ..row(0.1, 1000.0, Regime::Asymmetric, true)
                },
                row(0.01, 7000.0, Regime::Open, false),
            ],
            sections,
            missing: vec![PointSpec {
                f: 0.1,
                gamma: 7000.0,
            }],
        }
    }

    #[test]
    fn grid_shows_regimes_sections_and_markers() {
        let fig = PhaseGrid {
            data: data(),
            title: "n = 3".into(),
        };
        let svg = render_svg(&fig, grid_size(2, 2)).unwrap();
        let hex = |c: RGBColor| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
        for r in [Regime::Closed, Regime::Open, Regime::Asymmetric] {
            assert!(svg.contains(&hex(regime_tint(r))), "{r} tint missing");
        }
        assert!(
            svg.contains(&hex(crate::render::colormap::APERTURE)),
            "section drawn"
        );
        assert!(svg.contains("1.51"), "elongation printed");
        assert!(svg.contains("nc"), "unconverged point marked");
        assert!(svg.contains("not computed"), "missing point marked");
        assert!(svg.contains("1.51*") || svg.contains("1.51</text>"));
        let marks = |svg: &str| svg.matches("v1").count();
        let stale_marks = marks(&svg);
        assert!(
            svg.contains("older shape analysis"),
            "the legend says what v1 means"
        );
        let mut current = data();
        current.rows[1].analysis_version = crate::analysis::VERSION;
        let fig = PhaseGrid {
            data: current.clone(),
            title: "n = 3".into(),
        };
        let svg = render_svg(&fig, grid_size(2, 2)).unwrap();
        assert!(!svg.contains("older shape analysis"));
        assert_eq!(
            marks(&svg) + 1,
            stale_marks,
            "the row read by analysis 1 is marked"
        );
        for (d, marked) in [(current, false), (data(), true)] {
            let map = RegimeMap {
                panels: vec![("n = 3".into(), Some(d))],
                view: MapView::Answer,
            };
            let svg = render_svg(&map, REGIME_MAP_SIZE).unwrap();
            assert_eq!(svg.contains("older shape analysis"), marked);
        }
    }

    /// Snapshots of the phase figures from the committed fixture (tests/fixtures/phase: a 2 x 2
    /// grid at (R0/a)^2 = 20 made by `pollen run tests/fixtures/phase/phase_n3.toml --data
    /// tests/fixtures/phase`, keeping the CSVs).
    #[test]
    fn phase_figures_match_their_snapshots() {
        let stem = crate::render::fixtures::fixtures_root().join("phase/phase_n3");
        let data = PhaseData::read(&stem).unwrap();
        assert_eq!(data.rows.len(), 4);
        assert_eq!(data.sections.len(), 4, "every point has its section");
        let summary: Vec<(f64, f64, String, f64, bool)> = data
            .rows
            .iter()
            .map(|r| {
                (
                    r.f,
                    r.gamma,
                    r.regime.to_string(),
                    r.elongation,
                    r.converged,
                )
            })
            .collect();
        let grid = PhaseGrid {
            data: data.clone(),
            title: "n = 3 (fixture)".into(),
        };
        crate::render::fixtures::snapshot("fig3", &grid, grid_size(2, 2), &summary);
        let map = RegimeMap {
            panels: vec![("n = 1".into(), None), ("n = 3".into(), Some(data))],
            view: MapView::Answer,
        };
        crate::render::fixtures::snapshot("fig4", &map, REGIME_MAP_SIZE, &summary);
    }

    #[test]
    fn regime_map_draws_missing_panels_as_no_data() {
        let fig = RegimeMap {
            panels: vec![("n = 1".into(), None), ("n = 3".into(), Some(data()))],
            view: MapView::Answer,
        };
        let svg = render_svg(&fig, REGIME_MAP_SIZE).unwrap();
        assert!(svg.contains("no data"));
        let hex = |c: RGBColor| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
        assert!(svg.contains(&hex(regime_color(Regime::Asymmetric))));
    }

    /// The forward view draws each point's forward branch: its regime (not the answer's), a
    /// cross where that branch is not admissible, an empty cell where no forward branch is
    /// recorded, a black corner where its reading is older than the analysis.
    #[test]
    fn the_forward_view_draws_the_forward_branches() {
        let mut d = data();
        // (0.01, 1000): the answer is closed, the forward branch open and not admissible.
        d.rows[0].forward_regime = Some(Regime::Open);
        d.rows[0].e_forward = None;
        // (0.1, 1000): no forward branch recorded.
        d.rows[1].forward_regime = None;
        // (0.01, 7000): the answer is open, the forward branch asymmetric, read by analysis 1.
        d.rows[2].forward_regime = Some(Regime::Asymmetric);
        d.rows[2].forward_analysis_version = Some(1);
        let fwd = d.forward();
        let cells: Vec<(f64, f64, Regime, bool, u32)> = fwd
            .rows
            .iter()
            .map(|r| (r.f, r.gamma, r.regime, r.converged, r.analysis_version))
            .collect();
        assert_eq!(
            cells,
            [
                (0.01, 1000.0, Regime::Open, false, crate::analysis::VERSION),
                (0.01, 7000.0, Regime::Asymmetric, true, 1),
            ]
        );
        assert!(fwd.missing.iter().any(|p| p.f == 0.1 && p.gamma == 1000.0));
        assert!(fwd.missing.iter().any(|p| p.f == 0.1 && p.gamma == 7000.0));
        let map = RegimeMap {
            panels: vec![("n = 3, forward branch".into(), Some(fwd))],
            view: MapView::Forward,
        };
        let svg = crate::render::fixtures::snapshot("s_forward", &map, REGIME_MAP_SIZE, &cells);
        let hex = |c: RGBColor| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
        let closed = hex(regime_color(Regime::Closed));
        let legend_only = render_svg(
            &RegimeMap {
                panels: vec![("n = 3".into(), None)],
                view: MapView::Forward,
            },
            REGIME_MAP_SIZE,
        )
        .unwrap();
        assert_eq!(
            svg.matches(&closed).count(),
            legend_only.matches(&closed).count(),
            "closed only in the legend: the answer's closed cell is not drawn"
        );
        assert!(svg.contains(&hex(regime_color(Regime::Open))));
        assert!(
            svg.contains("a re-read reads only the answer"),
            "stale note"
        );
        assert!(
            svg.contains("forward branch at the diagram"),
            "what the view is"
        );
    }
}
