//! A colour bar: the colour map drawn as a strip with a value axis and a label, so that a
//! strain or curvature map can be read quantitatively.

use super::drawing_error;
use super::font::{ensure_font, FONT};
use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Draw a vertical colour bar into `area`: `map(t)` for t from 0 (bottom, value `lo`) to 1
/// (top, value `hi`), ticks and `label` on the right.
pub fn draw_colorbar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    map: impl Fn(f64) -> RGBColor,
    lo: f64,
    hi: f64,
    label: &str,
    font_size: u32,
) -> Result<()> {
    ensure_font();
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err(Error::param(
            "colour bar range",
            format!("({lo}, {hi})"),
            "must be finite with lo < hi",
        ));
    }
    // Layout from the left: 6 px margin, the strip (up to 20 px), the tick labels and the
    // rotated label, 6 px margin.
    let (w, _) = area.dim_in_pixel();
    let bar_w = w.saturating_sub(12 + 4 * font_size).clamp(4, 20);
    let label_w = w.saturating_sub(12 + bar_w).max(1);
    let mut chart = ChartBuilder::on(area)
        .margin(6)
        .set_label_area_size(LabelAreaPosition::Right, label_w)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(drawing_error("colour bar axes"))?;
    let (_, ys) = chart.plotting_area().get_pixel_range();
    let steps = (ys.end - ys.start).max(2) as usize;
    let dv = (hi - lo) / steps as f64;
    chart
        .draw_series((0..steps).map(|k| {
            let v0 = lo + k as f64 * dv;
            Rectangle::new(
                [(0.0, v0), (1.0, v0 + dv)],
                map((k as f64 + 0.5) / steps as f64).filled(),
            )
        }))
        .map_err(drawing_error("colour bar"))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .y_labels(5)
        .label_style((FONT, font_size))
        .axis_desc_style((FONT, font_size))
        .draw()
        .map_err(drawing_error("colour bar ticks"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::colormap::{diverging, symmetric};
    use crate::render::figure::{render_svg, Draw};

    struct Bar;

    impl Draw for Bar {
        fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
            draw_colorbar(area, diverging, -0.1, 0.1, "strain", 12)
        }
    }

    #[test]
    fn colour_bar_draws_a_gradient_with_ticks() {
        let svg = render_svg(&Bar, (90, 200)).expect("svg");
        assert!(svg.contains("strain") && svg.contains("0.1"));
        let fills: std::collections::BTreeSet<&str> = svg
            .split("fill=\"")
            .skip(1)
            .filter_map(|s| s.get(..7))
            .collect();
        assert!(
            fills.len() > 50,
            "a smooth gradient, got {} colours",
            fills.len()
        );
        let hex = |c: RGBColor| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
        assert!(fills.contains(hex(diverging(symmetric(0.0, 1.0))).as_str()) || fills.len() > 100);
        assert!(draw_colorbar_rejects_empty_range());
    }

    fn draw_colorbar_rejects_empty_range() -> bool {
        struct Empty;
        impl Draw for Empty {
            fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
                draw_colorbar(area, diverging, 1.0, 1.0, "", 12)
            }
        }
        render_svg(&Empty, (40, 40)).is_err()
    }
}
