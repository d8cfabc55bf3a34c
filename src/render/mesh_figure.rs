//! The mesh figure: the triangulated sphere with each vertex's coordination number shown on
//! its dual cell (left), and the histogram of edge lengths over the mean edge length `a`
//! with the mesh's extremes and the paper's range 0.58a..1.73a marked, plus V, E, F and
//! (R0/a)^2 (right). It is the visual check that a generated mesh is the kind the study uses.

use super::colormap::OKABE_ITO;
use super::drawing_error;
use super::figure::{write_figure, Draw, FigureOutput};
use super::font::{ensure_font, FONT};
use super::plot::{Bars, Corner, Dash, Panel, TickFormat, VLine};
use super::shade::{draw_mesh, Dots, Edges, Fill, Lighting, Style, View};
use crate::error::{Error, Result};
use crate::mesh::{dist, Mesh, Topology};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Shortest and longest edge over the mean in the paper's meshes.
pub const PAPER_EDGE_RANGE: (f64, f64) = (0.58, 1.73);

/// Default size of the mesh figure in pixels.
pub const MESH_FIGURE_SIZE: (u32, u32) = (1200, 600);

/// Coordination classes shown, in legend order: 5, 6, 7, anything else.
const CLASSES: [&str; 4] = ["5", "6", "7", "other"];

/// Colour of a vertex with `degree` neighbours: 5 blue, 6 light grey (the regular
/// background), 7 vermillion, other reddish purple (Okabe-Ito, colour-blind safe).
pub fn coordination_color(degree: usize) -> RGBColor {
    match coordination_class(degree) {
        0 => OKABE_ITO[0],
        1 => RGBColor(0xDA, 0xDA, 0xDA),
        2 => OKABE_ITO[1],
        _ => OKABE_ITO[3],
    }
}

fn coordination_class(degree: usize) -> usize {
    match degree {
        5 => 0,
        6 => 1,
        7 => 2,
        _ => 3,
    }
}

/// The mesh figure as a [`Draw`]able, for drawing at any size or into part of a larger figure.
#[derive(Clone, Copy, Debug)]
pub struct MeshFigure<'a> {
    pub mesh: &'a Mesh,
    pub topo: &'a Topology,
    pub view: View,
    /// Tick-label font size in pixels (titles and labels scale from it).
    pub font_size: u32,
}

impl<'a> MeshFigure<'a> {
    /// The figure with the default view and font size.
    pub fn new(mesh: &'a Mesh, topo: &'a Topology) -> Self {
        MeshFigure {
            mesh,
            topo,
            view: View::default(),
            font_size: 15,
        }
    }

    /// The right-hand panel: the edge-length histogram with its markers and counts.
    pub fn histogram_panel(&self) -> Result<Panel> {
        let stats = self.mesh.stats(self.topo);
        let a = stats.edge_mean;
        if !(a.is_finite() && a > 0.0) {
            return Err(Error::Mesh(format!("mean edge length is {a}")));
        }
        let ratios: Vec<f64> = self
            .topo
            .edges
            .iter()
            .map(|e| {
                dist(
                    self.mesh.positions[e[0] as usize],
                    self.mesh.positions[e[1] as usize],
                ) / a
            })
            .collect();
        let lo = (PAPER_EDGE_RANGE.0 - 0.08)
            .min(stats.edge_min - 0.05)
            .max(0.0);
        let hi = (PAPER_EDGE_RANGE.1 + 0.07).max(stats.edge_max + 0.05);
        let bins = ((hi - lo) / 0.02).round().max(1.0) as usize;
        let bars = Bars::histogram(&ratios, lo, hi, bins)?.name("edges");
        let top = bars.heights.iter().copied().fold(0.0, f64::max).max(1.0) * 1.3;
        let extremes = format!(
            "this mesh: {:.3}a .. {:.3}a",
            stats.edge_min, stats.edge_max
        );
        let extreme = |x: f64| {
            VLine::new(x)
                .color(OKABE_ITO[1])
                .dash(Dash::Solid)
                .width(2)
                .label(extremes.as_str())
        };
        let paper = |x: f64| {
            VLine::new(x)
                .color(BLACK)
                .dash(Dash::Dashed)
                .width(2)
                .label("paper: 0.58a .. 1.73a")
        };
        let mut panel = Panel::new("edge length / mean edge length a", "number of edges")
            .x_range(lo, hi)
            .y_range(0.0, top)
            .bars(bars)
            .vline(extreme(stats.edge_min))
            .vline(extreme(stats.edge_max))
            .vline(paper(PAPER_EDGE_RANGE.0))
            .vline(paper(PAPER_EDGE_RANGE.1))
            .legend(Some(Corner::UpperRight))
            .ticks(TickFormat::Fixed(1), TickFormat::Integer);
        panel.font_size = self.font_size;
        Ok(panel)
    }

    /// The one-line summary above the histogram: V, E, F and (R0/a)^2.
    pub fn summary(&self) -> String {
        let st = self.mesh.stats(self.topo);
        format!(
            "V = {}, E = {}, F = {}, (R0/a)\u{b2} = {:.1}",
            st.vertices, st.edges, st.faces, st.r2
        )
    }

    fn draw_histogram<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        let fs = self.font_size;
        let area = area
            .titled("edge lengths", (FONT, fs + 3))
            .map_err(drawing_error("mesh figure title"))?;
        let (w, _) = area.dim_in_pixel();
        let (strip, plot) = area.split_vertically(fs + 8);
        let style = TextStyle::from((FONT, fs + 1).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Top));
        strip
            .draw(&Text::new(self.summary(), (w as i32 / 2, 2), style))
            .map_err(drawing_error("mesh summary"))?;
        self.histogram_panel()?.draw(&plot)
    }

    fn check(&self) -> Result<()> {
        self.mesh.check_finite()?;
        let nv = self.mesh.positions.len();
        if self.topo.offsets.len() != nv + 1 {
            return Err(Error::Mismatch(format!(
                "topology has {} vertices, the mesh {nv}",
                self.topo.offsets.len().saturating_sub(1)
            )));
        }
        Ok(())
    }

    fn draw_sphere<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        let fs = self.font_size;
        let area = area
            .titled("triangulated sphere: coordination number", (FONT, fs + 3))
            .map_err(drawing_error("mesh figure title"))?;
        let (w, h) = area.dim_in_pixel();
        let legend_h = 2 * fs + 8;
        let (picture, strip) = area.split_vertically(h.saturating_sub(legend_h));

        let nv = self.mesh.positions.len();
        let degrees: Vec<usize> = (0..nv).map(|v| self.topo.degree(v)).collect();
        let colors: Vec<RGBColor> = degrees.iter().map(|&d| coordination_color(d)).collect();
        // Edges show the triangulation on coarse meshes; on fine ones they are lightened, and
        // below 6 px they would only paint the picture grey. On fine meshes the dual cells of
        // the defects are specks, so the non-6 vertices also get dots.
        let cam = self
            .view
            .camera(&self.mesh.positions, picture.dim_in_pixel())?;
        let edge_px = self.mesh.stats(self.topo).edge_mean * cam.pixels_per_unit();
        let edges = match edge_px {
            e if e >= 14.0 => Edges::Shaded {
                factor: 0.6,
                width: 1,
            },
            e if e >= 6.0 => Edges::Shaded {
                factor: 0.8,
                width: 1,
            },
            _ => Edges::None,
        };
        let dot_colors: Vec<Option<RGBColor>> = degrees
            .iter()
            .map(|&d| (d != 6).then(|| coordination_color(d)))
            .collect();
        let dots = (edge_px < 14.0).then_some(Dots {
            colors: &dot_colors,
            radius: (fs * 2 / 5).max(4),
        });
        let style = Style {
            fill: Fill::Vertices(&colors),
            edges,
            lighting: Lighting {
                ambient: 0.5,
                ..Lighting::default()
            },
            seal_seams: true,
            dots,
        };
        draw_mesh(&picture, self.mesh, &self.view, &style)?;

        // Legend: a swatch and "class (count)" per class, centred in one row.
        let mut counts = [0usize; 4];
        for &d in &degrees {
            counts[coordination_class(d)] += 1;
        }
        let representative = [5, 6, 7, 0];
        let text = TextStyle::from((FONT, fs).into_font()).color(&BLACK);
        let entries: Vec<String> = CLASSES
            .iter()
            .zip(counts)
            .map(|(c, n)| format!("{c} ({n})"))
            .collect();
        let swatch = fs as i32;
        let gap = fs as i32;
        let mut widths = Vec::with_capacity(entries.len());
        for e in &entries {
            let (tw, _) = strip
                .estimate_text_size(e, &text)
                .map_err(drawing_error("legend layout"))?;
            widths.push(swatch + 6 + tw as i32);
        }
        let label = "coordination:";
        let (lw, _) = strip
            .estimate_text_size(label, &text)
            .map_err(drawing_error("legend layout"))?;
        let total: i32 =
            lw as i32 + gap + widths.iter().sum::<i32>() + gap * (widths.len() as i32 - 1);
        let mut x = (w as i32 - total).max(0) / 2;
        let y = (legend_h / 2) as i32;
        let centred = text.pos(Pos::new(HPos::Left, VPos::Center));
        strip
            .draw(&Text::new(label, (x, y), centred.clone()))
            .map_err(drawing_error("legend"))?;
        x += lw as i32 + gap;
        for ((entry, width), &degree) in entries.iter().zip(&widths).zip(&representative) {
            let color = coordination_color(degree);
            strip
                .draw(&Rectangle::new(
                    [(x, y - swatch / 2), (x + swatch, y + swatch / 2)],
                    color.filled(),
                ))
                .map_err(drawing_error("legend swatch"))?;
            strip
                .draw(&Rectangle::new(
                    [(x, y - swatch / 2), (x + swatch, y + swatch / 2)],
                    RGBColor(90, 90, 90).stroke_width(1),
                ))
                .map_err(drawing_error("legend swatch"))?;
            strip
                .draw(&Text::new(
                    entry.as_str(),
                    (x + swatch + 6, y),
                    centred.clone(),
                ))
                .map_err(drawing_error("legend"))?;
            x += width + gap;
        }
        Ok(())
    }
}

impl Draw for MeshFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure_font();
        self.check()?;
        let (w, _) = area.dim_in_pixel();
        let (left, right) = area.split_horizontally(w / 2);
        self.draw_sphere(&left.margin(6, 6, 6, 6))?;
        self.draw_histogram(&right.margin(6, 6, 6, 10))
    }
}

/// Draw the mesh figure ([`MeshFigure`], [`MESH_FIGURE_SIZE`]) and write `<out_stem>.svg` and
/// `<out_stem>.png`. Writing the provenance sidecar (which mesh file, which parameters) is
/// left to the caller, who knows where the mesh came from.
pub fn mesh_figure(mesh: &Mesh, topo: &Topology, out_stem: &Path) -> Result<FigureOutput> {
    write_figure(out_stem, MESH_FIGURE_SIZE, &MeshFigure::new(mesh, topo))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::figure::{render_rgb, render_svg};
    use crate::render::shade::tests::octasphere;

    #[test]
    fn mesh_figure_snapshot() {
        let mesh = octasphere(2);
        let topo = Topology::new(&mesh).expect("topology");
        let mut fig = MeshFigure::new(&mesh, &topo);
        fig.font_size = 11;
        let svg = render_svg(&fig, (600, 300)).expect("svg");
        assert_eq!(
            svg,
            render_svg(&fig, (600, 300)).expect("svg"),
            "byte-identical across calls"
        );
        assert!(
            svg.contains("V = 66, E = 192, F = 128, (R0/a)"),
            "{}",
            fig.summary()
        );
        assert!(svg.contains("other (6)") && svg.contains("6 (60)"));
        insta::assert_snapshot!("mesh_figure_svg", svg);
        let rgb = render_rgb(&fig, (600, 300)).expect("raster");
        insta::assert_snapshot!(
            "mesh_figure_rgb_hash",
            format!("{:016x}", crate::render::fnv1a64(&rgb))
        );
    }

    #[test]
    fn mesh_figure_writes_files() {
        let mesh = octasphere(3);
        let topo = Topology::new(&mesh).expect("topology");
        let dir = std::env::var_os("POLLEN_RENDER_OUT")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::env::temp_dir().join(format!("pollen-render-mesh-{}", std::process::id()))
            });
        let out = mesh_figure(&mesh, &topo, &dir.join("mesh_figure")).expect("figure");
        assert!(out.png_path.exists() && out.svg_path.exists());
        assert_eq!(out.size, MESH_FIGURE_SIZE);
        if std::env::var_os("POLLEN_RENDER_OUT").is_none() {
            std::fs::remove_dir_all(&dir).ok();
        }
    }

    #[test]
    fn mismatched_topology_is_rejected() {
        let small = octasphere(1);
        let big = octasphere(2);
        let topo = Topology::new(&big).expect("topology");
        assert!(render_svg(&MeshFigure::new(&small, &topo), (200, 100)).is_err());
        assert_eq!(coordination_color(4), coordination_color(8));
    }
}
