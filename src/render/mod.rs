//! Figures: colour maps, shaded meshes, line plots, cross-sections and the figure writer.
//!
//! Everything draws into a plotters [`DrawingArea`](plotters::prelude::DrawingArea) and is
//! generic over the backend, so the same drawing code produces the SVG and the PNG of a figure
//! (see [`figure::write_figure`]). The pieces:
//!
//! - [`font`]: the bundled font, registered once (plotters has no system fonts here).
//! - [`colormap`]: viridis, a diverging map centred at zero, Okabe-Ito, region colours.
//! - [`shade`]: painter's-algorithm projection of a triangle mesh with Lambert shading,
//!   per-face or per-vertex colours, optional edges coloured uniformly or per edge.
//! - [`plot`]: line/bar panels (solid, dashed, dotted series, marker lines, legend) and grids.
//! - [`section`]: 2D cross-sections coloured by region with equal aspect ratio.
//! - [`colorbar`]: a labelled colour bar for a colour map.
//! - [`figure`]: write `<stem>.svg` and `<stem>.png` atomically; hash of the raster.
//! - [`provenance`]: the `<stem>.json` sidecar (git revision, inputs, parameters).
//! - [`accuracy_fig`]: the solver accuracy-against-time figure (s-accuracy).
//! - [`mesh_error_fig`]: the mesh-convergence error against run time (s-mesh-error), from
//!   convergence tables.
//! - [`mod@mesh_figure`]: the mesh-quality figure (coordination and edge-length histogram).
//! - [`run_data`]: a `fold` run directory read back (pathway rows, saved shapes analysed).
//! - [`insets`]: 3D shapes coloured by mean curvature in their bounding boxes, colour keys,
//!   equatorial band sections.
//! - [`phase_figs`]: phase diagrams (Fig. 3, the SI diagrams for n = 2, 4) and the regime
//!   maps of Fig. 4, from the phase CSVs.
//! - [`aperture_shape_fig`]: the SI aperture-shape series (Psi from colpus to pore).
//! - [`convergence_fig`]: the SI mesh-convergence figure (energies, C3 branch, sections).
//! - [`area_fig`]: the SI aperture-area series with the ellipsoid estimate of the closed grain.
//! - [`strain_fig`]: the SI strain map (edges coloured by (l - l0)/l0, two viewpoints).
//! - [`pathway_figs`]: the paper's Fig. 2 (one pathway with shape insets) and Fig. 5 (three
//!   pathways and the equatorial aperture length).
//!
//! Drawing errors from plotters are reported as [`Error::Numerical`] with a message naming
//! what was being drawn (the error type has no rendering variant); file errors as
//! [`Error::Io`].

pub mod accuracy_fig;
pub mod aperture_shape_fig;
pub mod area_fig;
pub mod colorbar;
pub mod colormap;
pub mod convergence_fig;
pub mod figure;
#[cfg(test)]
pub(crate) mod fixtures;
pub mod font;
pub mod insets;
pub mod mesh_error_fig;
pub mod mesh_figure;
pub mod pathway_figs;
pub mod phase_figs;
pub mod plot;
pub mod provenance;
pub mod run_data;
pub mod section;
pub mod shade;
pub mod strain_fig;

pub use figure::{fnv1a64, render_rgb, render_svg, write_figure, Draw, FigureOutput};
pub use font::ensure_font;
pub use mesh_figure::{mesh_figure, MeshFigure};
pub use pathway_figs::{
    fig2, fig5, fig5_with, Fig2, Fig2Summary, Fig5, Fig5Options, Fig5Summary, FIG2_SIZE, FIG5_SIZE,
};
pub use provenance::Provenance;
pub use run_data::RunData;

use crate::error::Error;

/// Map a plotters drawing error to the crate error, naming what was being drawn.
pub(crate) fn drawing_error<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> Error + '_ {
    move |e| Error::Numerical(format!("drawing {what}: {e}"))
}
