//! Line and bar panels for the study's plots, and grids of panels.
//!
//! Drawing order (and legend order): bars, series, marker lines.
//!
//! A [`Panel`] is plain data (labels, series, marker lines, bars, notes) drawn by
//! [`Panel::draw`] into any drawing area, so a figure is assembled by splitting an area and
//! drawing one panel per cell ([`draw_grid`]). Series are solid, dashed or dotted (plotters'
//! `DashedLineSeries`, whose dash pattern runs on across the points of a curve); non-finite
//! points break a curve into separate runs instead of failing. Ranges default to the data with
//! a small pad; colours default to the Okabe-Ito palette in series order.

use super::colormap::categorical;
use super::drawing_error;
use super::font::{ensure_font, FONT};
use crate::error::{Error, Result};
use plotters::chart::SeriesLabelPosition;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Line pattern.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Dash {
    #[default]
    Solid,
    Dashed,
    Dotted,
}

/// A corner of the plotting area, for the legend and the notes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Corner {
    UpperLeft,
    UpperRight,
    LowerLeft,
    LowerRight,
}

/// How tick values are printed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TickFormat {
    /// plotters' default (precision chosen from the tick spacing).
    #[default]
    Auto,
    /// Rounded to whole numbers (counts).
    Integer,
    /// A fixed number of decimals.
    Fixed(usize),
    /// The axis holds log10 of the quantity: a tick at v is labelled 10^v in short scientific
    /// notation ("1e-6" at whole decades, "3.2e-7" between), so log-scaled data can be drawn
    /// on the linear axes.
    Log10,
}

impl TickFormat {
    fn format(self, v: f64) -> String {
        match self {
            // Not used for Auto (plotters formats those itself).
            TickFormat::Auto => format!("{v}"),
            TickFormat::Integer => format!("{}", v.round() as i64),
            TickFormat::Fixed(d) => format!("{v:.d$}"),
            TickFormat::Log10 if (v - v.round()).abs() < 1e-9 => format!("1e{}", v.round()),
            TickFormat::Log10 => format!("{:.1e}", 10f64.powf(v)),
        }
    }
}

/// A named curve.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend entry; empty for none.
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// `None`: the next colour of the categorical palette.
    pub color: Option<RGBColor>,
    pub dash: Dash,
    /// Stroke width in pixels.
    pub width: u32,
    /// Also draw a dot at every point.
    pub markers: bool,
    /// Per point: draw its marker hollow (a ring over the line) instead of filled; points
    /// beyond the end of the list are filled. Only used with `markers`.
    pub hollow: Vec<bool>,
}

impl Series {
    /// A solid, 2 px series in the palette colour of its position in the panel.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            name: name.into(),
            points,
            color: None,
            dash: Dash::Solid,
            width: 2,
            markers: false,
            hollow: Vec::new(),
        }
    }

    pub fn color(mut self, color: RGBColor) -> Self {
        self.color = Some(color);
        self
    }

    pub fn dash(mut self, dash: Dash) -> Self {
        self.dash = dash;
        self
    }

    pub fn width(mut self, width: u32) -> Self {
        self.width = width.max(1);
        self
    }

    pub fn markers(mut self, on: bool) -> Self {
        self.markers = on;
        self
    }

    /// Per-point hollow markers (see [`Series::hollow`]); also turns markers on.
    pub fn hollow(mut self, hollow: Vec<bool>) -> Self {
        self.markers = true;
        self.hollow = hollow;
        self
    }
}

/// A vertical line across the plot at `x` (a threshold, a transition, a reference value).
/// Lines sharing a label share one legend entry.
#[derive(Clone, Debug, PartialEq)]
pub struct VLine {
    pub x: f64,
    pub label: Option<String>,
    pub color: RGBColor,
    pub dash: Dash,
    pub width: u32,
}

impl VLine {
    /// A 1 px dashed grey line without a legend entry.
    pub fn new(x: f64) -> Self {
        VLine {
            x,
            label: None,
            color: RGBColor(110, 110, 110),
            dash: Dash::Dashed,
            width: 1,
        }
    }

    pub fn label(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }

    pub fn color(mut self, color: RGBColor) -> Self {
        self.color = color;
        self
    }

    pub fn dash(mut self, dash: Dash) -> Self {
        self.dash = dash;
        self
    }

    pub fn width(mut self, width: u32) -> Self {
        self.width = width.max(1);
        self
    }
}

/// Bars between consecutive `edges` with the given `heights` (a histogram).
#[derive(Clone, Debug, PartialEq)]
pub struct Bars {
    /// Legend entry; empty for none.
    pub name: String,
    /// Bin edges, increasing; one more than `heights`.
    pub edges: Vec<f64>,
    pub heights: Vec<f64>,
    pub color: RGBColor,
}

impl Bars {
    /// Count `values` into `bins` equal bins over `[lo, hi)`; values outside are dropped
    /// (mark the extremes with [`VLine`]s if they matter). Non-finite values are ignored.
    pub fn histogram(values: &[f64], lo: f64, hi: f64, bins: usize) -> Result<Bars> {
        if bins == 0 || !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return Err(Error::param(
                "histogram range",
                format!("[{lo}, {hi}) in {bins} bins"),
                "need lo < hi, both finite, and at least one bin",
            ));
        }
        let width = (hi - lo) / bins as f64;
        let mut heights = vec![0.0; bins];
        for &v in values {
            if v.is_finite() && v >= lo && v < hi {
                let k = (((v - lo) / width) as usize).min(bins - 1);
                heights[k] += 1.0;
            }
        }
        let edges = (0..=bins).map(|k| lo + k as f64 * width).collect();
        Ok(Bars {
            name: String::new(),
            edges,
            heights,
            color: RGBColor(0x56, 0xB4, 0xE9),
        })
    }

    pub fn name(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    pub fn color(mut self, color: RGBColor) -> Self {
        self.color = color;
        self
    }
}

/// One plot: axes with labels, curves, bars, marker lines, a legend and notes.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// Caption above the plot.
    pub title: Option<String>,
    /// Panel letter drawn bold in the top-left corner, e.g. `"a"` (drawn as "(a)").
    pub letter: Option<String>,
    pub x_label: String,
    pub y_label: String,
    /// Axis ranges; `None`: fitted to the data with a 4 % pad.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    pub series: Vec<Series>,
    pub vlines: Vec<VLine>,
    pub bars: Vec<Bars>,
    /// Where the legend goes; `None`: no legend.
    pub legend: Option<Corner>,
    /// Lines of text in a corner of the plotting area (e.g. parameters, counts).
    pub notes: Vec<String>,
    pub notes_corner: Corner,
    /// Font size of tick labels in pixels; axis labels are 2 px larger.
    pub font_size: u32,
    pub x_ticks: TickFormat,
    pub y_ticks: TickFormat,
}

impl Panel {
    /// An empty panel with axis labels, a legend in the upper right and notes in the upper left.
    pub fn new(x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Panel {
            title: None,
            letter: None,
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_range: None,
            y_range: None,
            series: Vec::new(),
            vlines: Vec::new(),
            bars: Vec::new(),
            legend: Some(Corner::UpperRight),
            notes: Vec::new(),
            notes_corner: Corner::UpperLeft,
            font_size: 13,
            x_ticks: TickFormat::Auto,
            y_ticks: TickFormat::Auto,
        }
    }

    pub fn title(mut self, title: impl Into<String>) -> Self {
        self.title = Some(title.into());
        self
    }

    pub fn letter(mut self, letter: impl Into<String>) -> Self {
        self.letter = Some(letter.into());
        self
    }

    pub fn x_range(mut self, lo: f64, hi: f64) -> Self {
        self.x_range = Some((lo, hi));
        self
    }

    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }

    pub fn series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    pub fn vline(mut self, line: VLine) -> Self {
        self.vlines.push(line);
        self
    }

    pub fn bars(mut self, bars: Bars) -> Self {
        self.bars.push(bars);
        self
    }

    pub fn legend(mut self, corner: Option<Corner>) -> Self {
        self.legend = corner;
        self
    }

    pub fn note(mut self, line: impl Into<String>) -> Self {
        self.notes.push(line.into());
        self
    }

    pub fn ticks(mut self, x: TickFormat, y: TickFormat) -> Self {
        self.x_ticks = x;
        self.y_ticks = y;
        self
    }

    pub fn notes_corner(mut self, corner: Corner) -> Self {
        self.notes_corner = corner;
        self
    }

    /// The axis ranges that will be used: the given ones, or the data's with a pad.
    pub fn ranges(&self) -> Result<((f64, f64), (f64, f64))> {
        let mut xs: Vec<f64> = Vec::new();
        let mut ys: Vec<f64> = Vec::new();
        for s in &self.series {
            for &(x, y) in s
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
            {
                xs.push(x);
                ys.push(y);
            }
        }
        xs.extend(self.vlines.iter().map(|l| l.x).filter(|x| x.is_finite()));
        let mut y_floor_zero = false;
        for b in &self.bars {
            if b.edges.len() != b.heights.len() + 1 {
                return Err(Error::Mismatch(format!(
                    "bars '{}': {} edges for {} heights",
                    b.name,
                    b.edges.len(),
                    b.heights.len()
                )));
            }
            xs.extend(b.edges.iter().copied().filter(|x| x.is_finite()));
            ys.extend(b.heights.iter().copied().filter(|y| y.is_finite()));
            ys.push(0.0);
            y_floor_zero = true;
        }
        let x = match self.x_range {
            Some(r) => checked_range("x range", r)?,
            None => padded(&xs, false),
        };
        let y = match self.y_range {
            Some(r) => checked_range("y range", r)?,
            None => padded(&ys, y_floor_zero),
        };
        Ok((x, y))
    }

    /// Draw the panel into `area`.
    pub fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure_font();
        let ((x0, x1), (y0, y1)) = self.ranges()?;
        let fs = self.font_size;
        let err = drawing_error("plot panel");
        let mut builder = ChartBuilder::on(area);
        builder
            .margin(8)
            .margin_right(14)
            .x_label_area_size(2 * fs + 16)
            .y_label_area_size(4 * fs + 16);
        if let Some(title) = &self.title {
            builder.caption(title, (FONT, fs + 3));
        } else if self.letter.is_some() {
            builder.margin_top(fs + 10);
        }
        let mut chart = builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(drawing_error("plot axes"))?;
        let (xf, yf) = (self.x_ticks, self.y_ticks);
        let x_fmt = move |v: &f64| xf.format(*v);
        let y_fmt = move |v: &f64| yf.format(*v);
        let mut mesh = chart.configure_mesh();
        if xf != TickFormat::Auto {
            mesh.x_label_formatter(&x_fmt);
        }
        if yf != TickFormat::Auto {
            mesh.y_label_formatter(&y_fmt);
        }
        mesh.x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FONT, fs))
            .axis_desc_style((FONT, fs + 2))
            .bold_line_style(RGBColor(228, 228, 228))
            .light_line_style(RGBColor(246, 246, 246))
            .x_labels(7)
            .y_labels(6)
            .draw()
            .map_err(drawing_error("plot grid"))?;

        let mut labelled = false;
        for b in &self.bars {
            let outline = RGBColor(b.color.0 / 2, b.color.1 / 2, b.color.2 / 2);
            let rects = b
                .edges
                .windows(2)
                .zip(&b.heights)
                .filter(|(_, h)| h.is_finite() && **h > 0.0);
            let anno = chart
                .draw_series(
                    rects
                        .clone()
                        .map(|(e, &h)| Rectangle::new([(e[0], 0.0), (e[1], h)], b.color.filled())),
                )
                .map_err(drawing_error("bars"))?;
            if !b.name.is_empty() {
                let color = b.color;
                anno.label(b.name.as_str()).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 16, y + 5)], color.filled())
                });
                labelled = true;
            }
            chart
                .draw_series(rects.map(|(e, &h)| {
                    Rectangle::new([(e[0], 0.0), (e[1], h)], outline.stroke_width(1))
                }))
                .map_err(drawing_error("bar outlines"))?;
        }

        for (i, s) in self.series.iter().enumerate() {
            let color = s.color.unwrap_or_else(|| categorical(i));
            let style = color.stroke_width(s.width);
            let mut named = !s.name.is_empty();
            let hollow = |k: &usize| s.hollow.get(*k).copied().unwrap_or(false);
            for run in finite_run_indices(&s.points) {
                let label = if named { Some(s.name.as_str()) } else { None };
                let r = s.width + 2;
                if s.markers {
                    chart
                        .draw_series(
                            run.iter()
                                .filter(|k| !hollow(k))
                                .map(|&k| Circle::new(s.points[k], r, color.filled())),
                        )
                        .map_err(drawing_error("series markers"))?;
                }
                let pts: Vec<(f64, f64)> = run.iter().map(|&k| s.points[k]).collect();
                draw_run(&mut chart, pts, style, s.dash, label, "series")?;
                if s.markers && run.iter().any(hollow) {
                    // Rings drawn over the line, on a white disc so the line does not cross them.
                    let rings: Vec<(f64, f64)> = run
                        .iter()
                        .filter(|k| hollow(k))
                        .map(|&k| s.points[k])
                        .collect();
                    chart
                        .draw_series(rings.iter().map(|&p| Circle::new(p, r + 1, WHITE.filled())))
                        .map_err(drawing_error("hollow markers"))?;
                    chart
                        .draw_series(
                            rings
                                .iter()
                                .map(|&p| Circle::new(p, r + 1, color.stroke_width(2))),
                        )
                        .map_err(drawing_error("hollow markers"))?;
                }
                labelled |= named;
                named = false;
            }
        }

        let mut seen_labels: Vec<&str> = Vec::new();
        for line in &self.vlines {
            if !line.x.is_finite() {
                continue;
            }
            let style = line.color.stroke_width(line.width);
            let pts = vec![(line.x, y0), (line.x, y1)];
            let label = line.label.as_deref().filter(|l| !seen_labels.contains(l));
            draw_run(&mut chart, pts, style, line.dash, label, "marker line")?;
            if let Some(l) = label {
                seen_labels.push(l);
                labelled = true;
            }
        }

        if labelled {
            if let Some(corner) = self.legend {
                chart
                    .configure_series_labels()
                    .position(match corner {
                        Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
                        Corner::UpperRight => SeriesLabelPosition::UpperRight,
                        Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
                        Corner::LowerRight => SeriesLabelPosition::LowerRight,
                    })
                    .margin(8)
                    .legend_area_size(28)
                    .background_style(WHITE.mix(0.88))
                    .border_style(RGBColor(170, 170, 170))
                    .label_font((FONT, fs))
                    .draw()
                    .map_err(drawing_error("legend"))?;
            }
        }

        if !self.notes.is_empty() {
            let plot_area = chart.plotting_area().strip_coord_spec();
            draw_notes(&plot_area, &self.notes, self.notes_corner, fs)?;
        }
        if let Some(letter) = &self.letter {
            let style =
                TextStyle::from((FONT, fs + 5).into_font().style(FontStyle::Bold)).color(&BLACK);
            area.draw(&Text::new(format!("({letter})"), (4, 4), style))
                .map_err(err)?;
        }
        Ok(())
    }
}

/// Draw `panels` into a grid with `cols` columns (rows as needed), left to right, top to
/// bottom. With `letters`, panels without a letter get a, b, c, ... by position.
pub fn draw_grid<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    cols: usize,
    panels: &[Panel],
    letters: bool,
) -> Result<()> {
    if cols == 0 {
        return Err(Error::param("grid columns", cols, "must be at least 1"));
    }
    let rows = panels.len().div_ceil(cols).max(1);
    for (k, (cell, panel)) in area
        .split_evenly((rows, cols))
        .iter()
        .zip(panels)
        .enumerate()
    {
        if letters && panel.letter.is_none() {
            let mut p = panel.clone();
            p.letter = Some(letter_for(k));
            p.draw(cell)?;
        } else {
            panel.draw(cell)?;
        }
    }
    Ok(())
}

/// Lines of text in a corner of `area` on a translucent white box.
pub fn draw_notes<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lines: &[String],
    corner: Corner,
    font_size: u32,
) -> Result<()> {
    ensure_font();
    let err = drawing_error("notes");
    let font = TextStyle::from((FONT, font_size).into_font()).color(&BLACK);
    let (w, h) = area.dim_in_pixel();
    let line_h = (font_size as f64 * 1.3).ceil() as i32;
    let mut text_w = 0i32;
    for l in lines {
        let (tw, _) = area
            .estimate_text_size(l, &font)
            .map_err(drawing_error("notes layout"))?;
        text_w = text_w.max(tw as i32);
    }
    let (pad, inset) = (4, 8);
    let box_w = text_w + 2 * pad;
    let box_h = line_h * lines.len() as i32 + 2 * pad;
    let left = match corner {
        Corner::UpperLeft | Corner::LowerLeft => inset,
        Corner::UpperRight | Corner::LowerRight => w as i32 - inset - box_w,
    };
    let top = match corner {
        Corner::UpperLeft | Corner::UpperRight => inset,
        Corner::LowerLeft | Corner::LowerRight => h as i32 - inset - box_h,
    };
    area.draw(&Rectangle::new(
        [(left, top), (left + box_w, top + box_h)],
        WHITE.mix(0.85).filled(),
    ))
    .map_err(err)?;
    for (i, l) in lines.iter().enumerate() {
        let style = font.pos(Pos::new(HPos::Left, VPos::Top));
        area.draw(&Text::new(
            l.as_str(),
            (left + pad, top + pad + i as i32 * line_h),
            style,
        ))
        .map_err(drawing_error("notes text"))?;
    }
    Ok(())
}

/// "a", "b", ..., "z", "aa", "ab", ...
fn letter_for(k: usize) -> String {
    let mut k = k;
    let mut s = Vec::new();
    loop {
        s.push(b'a' + (k % 26) as u8);
        if k < 26 {
            break;
        }
        k = k / 26 - 1;
    }
    s.reverse();
    String::from_utf8_lossy(&s).into_owned()
}

/// Draw one polyline in chart coordinates with a dash pattern, optionally as a legend entry.
fn draw_run<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
    dash: Dash,
    label: Option<&str>,
    what: &'static str,
) -> Result<()> {
    let w = style.stroke_width;
    let anno = match dash {
        Dash::Solid => chart.draw_series(LineSeries::new(pts, style)),
        Dash::Dashed => chart.draw_series(DashedLineSeries::new(pts, 4 * w + 3, 2 * w + 3, style)),
        Dash::Dotted => chart.draw_series(DashedLineSeries::new(pts, w.max(2), 2 * w + 2, style)),
    }
    .map_err(drawing_error(what))?;
    if let Some(label) = label {
        // A 20 px sample of the pattern, as four pieces so every pattern has one element type.
        let pieces: [(i32, i32); 4] = match dash {
            Dash::Solid => [(0, 5), (5, 10), (10, 15), (15, 20)],
            Dash::Dashed => [(0, 4), (4, 8), (12, 16), (16, 20)],
            Dash::Dotted => [(0, 2), (6, 8), (12, 14), (18, 20)],
        };
        anno.label(label).legend(move |(x, y)| {
            let piece = |(a, b): (i32, i32)| PathElement::new(vec![(a, 0), (b, 0)], style);
            EmptyElement::at((x, y))
                + piece(pieces[0])
                + piece(pieces[1])
                + piece(pieces[2])
                + piece(pieces[3])
        });
    }
    Ok(())
}

/// Indices of the maximal runs of consecutive finite points.
fn finite_run_indices(points: &[(f64, f64)]) -> Vec<Vec<usize>> {
    let mut runs = Vec::new();
    let mut run = Vec::new();
    for (k, p) in points.iter().enumerate() {
        if p.0.is_finite() && p.1.is_finite() {
            run.push(k);
        } else if !run.is_empty() {
            runs.push(std::mem::take(&mut run));
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

fn checked_range(name: &'static str, (lo, hi): (f64, f64)) -> Result<(f64, f64)> {
    if lo.is_finite() && hi.is_finite() && hi > lo {
        Ok((lo, hi))
    } else {
        Err(Error::param(
            name,
            format!("({lo}, {hi})"),
            "must be finite with lo < hi",
        ))
    }
}

/// Range of `v` padded by 4 % each side (from zero if `floor_zero` and all values are >= 0);
/// a unit range around the value if all values are equal, (0, 1) if there are none.
fn padded(v: &[f64], floor_zero: bool) -> (f64, f64) {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi == lo {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        return (lo - d, hi + d);
    }
    let pad = 0.04 * (hi - lo);
    let lo = if floor_zero && lo >= 0.0 {
        lo
    } else {
        lo - pad
    };
    (lo, hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::figure::{fnv1a64, render_rgb, render_svg, Draw};

    /// A panel with fixed data exercising every element: three dash styles, markers, a gap,
    /// marker lines with a shared label, a legend and notes.
    pub(crate) fn sample_panel() -> Panel {
        let xs: Vec<f64> = (0..=20).map(|i| i as f64 / 20.0).collect();
        Panel::new("V / V0", "energy")
            .title("sample panel")
            .series(Series::new("bending", xs.iter().map(|&x| (x, x * x)).collect()).markers(true))
            .series(
                Series::new("stretching", xs.iter().map(|&x| (x, 0.5 * x)).collect())
                    .dash(Dash::Dashed),
            )
            .series(
                Series::new(
                    "total",
                    xs.iter()
                        .map(|&x| {
                            (
                                x,
                                if (0.4..0.5).contains(&x) {
                                    f64::NAN
                                } else {
                                    1.0 - x
                                },
                            )
                        })
                        .collect(),
                )
                .dash(Dash::Dotted),
            )
            .vline(VLine::new(0.3).label("transition"))
            .vline(VLine::new(0.7).label("transition"))
            .note("k = 1, kb = 0.01")
            .note("N = 42")
    }

    struct Grid(Vec<Panel>);

    impl Draw for Grid {
        fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
            draw_grid(area, 2, &self.0, true)
        }
    }

    impl Draw for Panel {
        fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
            Panel::draw(self, area)
        }
    }

    /// Example panels for looking at by eye: `cargo test --lib render::plot -- --ignored`;
    /// writes `plot_*.{svg,png}` to `$POLLEN_RENDER_OUT` or the temp directory.
    #[test]
    #[ignore = "writes files for visual inspection"]
    fn gallery() {
        let dir = std::env::var_os("POLLEN_RENDER_OUT")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(std::env::temp_dir);
        crate::render::write_figure(&dir.join("plot_panel"), (480, 320), &sample_panel())
            .expect("panel");
        let grid = Grid(vec![
            sample_panel(),
            sample_panel().legend(Some(Corner::LowerLeft)),
            Panel::new("x", "y"),
            sample_panel(),
        ]);
        crate::render::write_figure(&dir.join("plot_grid"), (900, 600), &grid).expect("grid");
    }

    #[test]
    fn ranges_follow_data_and_validate() {
        let p = sample_panel();
        let ((x0, x1), (y0, y1)) = p.ranges().expect("ranges");
        assert!((x0 + 0.04).abs() < 1e-12 && (x1 - 1.04).abs() < 1e-12);
        assert!(y0 < 0.0 && y1 > 1.0);
        let bars = Bars::histogram(&[0.5, 1.0, 1.0, 9.0, f64::NAN], 0.0, 2.0, 4).expect("bars");
        assert_eq!(bars.heights, vec![0.0, 1.0, 2.0, 0.0]);
        let ((_, _), (y0, _)) = Panel::new("x", "n").bars(bars).ranges().expect("ranges");
        assert_eq!(y0, 0.0, "bars start at zero");
        assert!(Panel::new("x", "y").x_range(1.0, 1.0).ranges().is_err());
        assert!(Bars::histogram(&[], 1.0, 0.0, 3).is_err());
        assert_eq!(
            finite_run_indices(&[(0.0, 1.0), (f64::NAN, 0.0), (1.0, 1.0), (2.0, 2.0)]),
            vec![vec![0], vec![2, 3]]
        );
        assert_eq!(letter_for(0), "a");
        assert_eq!(letter_for(27), "ab");
    }

    #[test]
    fn line_panel_svg_snapshot() {
        let p = sample_panel();
        let svg = render_svg(&p, (360, 240)).expect("svg");
        assert_eq!(
            svg,
            render_svg(&p, (360, 240)).expect("svg"),
            "byte-identical across calls"
        );
        insta::assert_snapshot!("line_panel_svg", svg);
        let rgb = render_rgb(&p, (360, 240)).expect("raster");
        insta::assert_snapshot!("line_panel_rgb_hash", format!("{:016x}", fnv1a64(&rgb)));
    }

    #[test]
    fn grid_draws_every_panel() {
        let grid = Grid(vec![
            sample_panel(),
            sample_panel().legend(None),
            Panel::new("x", "y"),
        ]);
        let svg = render_svg(&grid, (600, 400)).expect("svg");
        assert_eq!(svg.matches("sample panel").count(), 2);
        assert!(svg.contains("(c)"));
    }
}
