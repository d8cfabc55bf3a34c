//! Shaded 3D views of triangle meshes: orthographic or perspective projection, painter's
//! algorithm, Lambert + ambient lighting of caller-supplied base colours, optional edges.
//!
//! Faces are not culled: every face is drawn, sorted back to front by the depth of its
//! centroid, so infolded shells (whose inner walls face the camera through a fold) read
//! correctly; faces seen from their inside are lit with the flipped normal and darkened by
//! [`Lighting::inside`]. Sorting is stable with ties broken by face index, so output is
//! deterministic. Edges are drawn right after the face they bound, so a face nearer the
//! camera covers the edges behind it.

use super::colormap::{region_surface_color, scaled};
use super::drawing_error;
use crate::error::{Error, Result};
use crate::mesh::{cross, dot, norm, sub, Mesh, Region, Topology};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Projection of the view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Parallel projection: sizes do not depend on depth.
    Orthographic,
    /// Central projection from an eye at `distance` bounding radii from the view centre
    /// (must exceed 1; 4-6 looks natural).
    Perspective { distance: f64 },
}

/// Camera placement. The camera looks at the centre from direction
/// `(cos el cos az, cos el sin az, sin el)`; the mesh's z axis (the poles) points up on screen
/// at elevation 0. The picture is fitted to the drawing area using a bounding sphere, so
/// turning the camera never changes the scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Azimuth of the camera about the z axis, degrees.
    pub azimuth_deg: f64,
    /// Elevation of the camera above the xy plane, degrees.
    pub elevation_deg: f64,
    pub projection: Projection,
    /// Centre of the view; `None`: the centre of the mesh's bounding box.
    pub center: Option<[f64; 3]>,
    /// Radius fitted to the area; `None`: the largest distance of a vertex from the centre.
    /// Fix it to draw several shapes (e.g. a drying sequence) at one scale.
    pub radius: Option<f64>,
    /// Blank border, as a fraction of the smaller side of the area.
    pub margin: f64,
}

impl Default for View {
    fn default() -> Self {
        View {
            azimuth_deg: -60.0,
            elevation_deg: 20.0,
            projection: Projection::Orthographic,
            center: None,
            radius: None,
            margin: 0.04,
        }
    }
}

impl View {
    /// An orthographic view from the given azimuth and elevation (degrees).
    pub fn new(azimuth_deg: f64, elevation_deg: f64) -> Self {
        View {
            azimuth_deg,
            elevation_deg,
            ..View::default()
        }
    }

    /// Switch to a perspective projection with the eye `distance` bounding radii away.
    pub fn perspective(mut self, distance: f64) -> Self {
        self.projection = Projection::Perspective { distance };
        self
    }

    /// Fix the centre and the fitted radius (same scale across several pictures).
    pub fn fixed(mut self, center: [f64; 3], radius: f64) -> Self {
        self.center = Some(center);
        self.radius = Some(radius);
        self
    }

    /// The camera for `positions` drawn into an area of `size` pixels.
    pub fn camera(&self, positions: &[[f64; 3]], size: (u32, u32)) -> Result<Camera> {
        let center = match self.center {
            Some(c) => c,
            None => bbox_center(positions),
        };
        let radius = match self.radius {
            Some(r) => r,
            None => positions
                .iter()
                .map(|&p| norm(sub(p, center)))
                .fold(0.0, f64::max),
        };
        let valid = radius.is_finite() && radius > 0.0 && center.iter().all(|c| c.is_finite());
        if !valid {
            return Err(Error::param(
                "view radius",
                radius,
                "must be finite and positive (is the mesh empty or degenerate?)",
            ));
        }
        if !(0.0..0.5).contains(&self.margin) {
            return Err(Error::param(
                "view margin",
                self.margin,
                "must be in [0, 0.5)",
            ));
        }
        let (az, el) = (
            self.azimuth_deg.to_radians(),
            self.elevation_deg.to_radians(),
        );
        let dir = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
        let right = [-az.sin(), az.cos(), 0.0];
        let up = [-el.sin() * az.cos(), -el.sin() * az.sin(), el.cos()];
        let eye = match self.projection {
            Projection::Orthographic => None,
            Projection::Perspective { distance } => {
                if !(distance.is_finite() && distance > 1.0) {
                    return Err(Error::param(
                        "perspective distance",
                        distance,
                        "must exceed 1 bounding radius",
                    ));
                }
                Some(distance * radius)
            }
        };
        // The bounding sphere's silhouette: radius R orthographically, R D / sqrt(D^2 - R^2)
        // seen from an eye at distance D.
        let projected_radius = match eye {
            None => radius,
            Some(d) => radius * d / (d * d - radius * radius).sqrt(),
        };
        let (w, h) = (f64::from(size.0), f64::from(size.1));
        let usable = w.min(h) * (1.0 - 2.0 * self.margin);
        Ok(Camera {
            center,
            right,
            up,
            dir,
            eye,
            scale: 0.5 * usable / projected_radius,
            origin: (0.5 * w, 0.5 * h),
        })
    }
}

/// A resolved view: maps mesh coordinates to pixels of one drawing area.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    center: [f64; 3],
    right: [f64; 3],
    up: [f64; 3],
    /// Unit vector from the centre towards the camera.
    dir: [f64; 3],
    /// Eye distance from the centre (perspective) or `None` (orthographic).
    eye: Option<f64>,
    /// Pixels per mesh unit at the centre's depth.
    scale: f64,
    origin: (f64, f64),
}

impl Camera {
    /// Pixel position and depth of `p`; larger depth is nearer the camera.
    pub fn project(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let q = sub(p, self.center);
        let (x, y, z) = (dot(q, self.right), dot(q, self.up), dot(q, self.dir));
        let f = match self.eye {
            None => 1.0,
            // Points at or behind the eye cannot be drawn; keep them finite and far away.
            Some(d) => d / (d - z).max(1e-9 * d),
        };
        (
            self.origin.0 + self.scale * f * x,
            self.origin.1 - self.scale * f * y,
            z,
        )
    }

    /// Pixels per mesh unit at the depth of the view centre.
    pub fn pixels_per_unit(&self) -> f64 {
        self.scale
    }

    /// Whether a face with outward normal `n` at point `p` shows its outside to the camera.
    pub fn sees_outside(&self, n: [f64; 3], p: [f64; 3]) -> bool {
        match self.eye {
            None => dot(n, self.dir) > 0.0,
            Some(d) => {
                let eye = [
                    self.center[0] + d * self.dir[0],
                    self.center[1] + d * self.dir[1],
                    self.center[2] + d * self.dir[2],
                ];
                dot(n, sub(eye, p)) > 0.0
            }
        }
    }

    /// `v` in view coordinates (right, up, towards the camera).
    fn view_coords(&self, v: [f64; 3]) -> [f64; 3] {
        [dot(v, self.right), dot(v, self.up), dot(v, self.dir)]
    }
}

/// Lambert + ambient lighting with one directional light fixed to the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    /// Brightness of a face turned away from the light, in [0, 1].
    pub ambient: f64,
    /// Direction towards the light in view coordinates (right, up, towards the camera);
    /// need not be normalized.
    pub light: [f64; 3],
    /// Extra factor for faces seen from inside (through folds or openings), in [0, 1]:
    /// below 1 so that inner walls read as inner.
    pub inside: f64,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            ambient: 0.35,
            light: [-0.4, 0.6, 0.7],
            inside: 0.8,
        }
    }
}

impl Lighting {
    /// No shading: every face shows its base colour (for categorical maps).
    pub fn flat() -> Self {
        Lighting {
            ambient: 1.0,
            light: [0.0, 0.0, 1.0],
            inside: 1.0,
        }
    }
}

/// How faces are filled.
#[derive(Clone, Copy, Debug)]
pub enum Fill<'a> {
    /// Faces are not drawn (edges only: a see-through wireframe sorted by depth).
    None,
    /// One base colour for every face.
    Uniform(RGBColor),
    /// One base colour per face.
    Faces(&'a [RGBColor]),
    /// One base colour per vertex, shown on the vertex's barycentric dual cell (each face is
    /// split into three quadrilaterals, one per corner). Shows per-vertex data, such as the
    /// coordination number, without averaging it away.
    Vertices(&'a [RGBColor]),
}

/// Which edges are drawn, and how.
#[derive(Clone, Copy, Debug)]
pub enum Edges<'a> {
    None,
    /// Every face's outline in one colour.
    Uniform {
        color: RGBColor,
        width: u32,
    },
    /// Every face's outline in the face's own shaded colour times `factor` (< 1: darker),
    /// so edges stay visible on dark and light faces alike. Needs a face fill (with
    /// [`Fill::None`] nothing is drawn).
    Shaded {
        factor: f64,
        width: u32,
    },
    /// Each edge of `topo` in its own colour (`colors[e]` for `topo.edges[e]`), e.g. a strain
    /// map. With a face fill, edges are drawn after the faces they bound (occluded
    /// correctly); with [`Fill::None`], all edges sorted by the depth of their midpoints.
    PerEdge {
        topo: &'a Topology,
        colors: &'a [RGBColor],
        width: u32,
    },
}

/// Dots on selected vertices (e.g. the coordination defects of a fine mesh, whose dual cells
/// are too small to see), depth-sorted together with the faces so that hidden ones stay
/// hidden.
#[derive(Clone, Copy, Debug)]
pub struct Dots<'a> {
    /// `colors[v]`: the dot colour of vertex `v`, or `None` for no dot.
    pub colors: &'a [Option<RGBColor>],
    /// Radius in pixels.
    pub radius: u32,
}

/// Everything that says how a mesh is drawn, apart from the view.
#[derive(Clone, Copy, Debug)]
pub struct Style<'a> {
    pub fill: Fill<'a>,
    pub edges: Edges<'a>,
    pub lighting: Lighting,
    /// Also stroke each filled polygon's outline in its own colour, 1 px wide, which hides
    /// the hairline seams that anti-aliased SVG viewers show between adjacent polygons.
    pub seal_seams: bool,
    /// Optional vertex dots (drawn only with a face fill).
    pub dots: Option<Dots<'a>>,
}

impl Default for Style<'_> {
    fn default() -> Self {
        Style {
            fill: Fill::Uniform(region_surface_color(Region::Exine)),
            edges: Edges::None,
            lighting: Lighting::default(),
            seal_seams: true,
            dots: None,
        }
    }
}

/// Draw `mesh` seen through `view` into `area`, styled by `style`. Checks that the per-face,
/// per-vertex and per-edge colour slices have the right lengths.
pub fn draw_mesh<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    mesh: &Mesh,
    view: &View,
    style: &Style,
) -> Result<()> {
    check_lengths(mesh, style)?;
    mesh.check_finite()?;
    let cam = view.camera(&mesh.positions, area.dim_in_pixel())?;
    let projected: Vec<(f64, f64, f64)> = mesh.positions.iter().map(|&p| cam.project(p)).collect();
    let px = |v: u32| {
        let (x, y, _) = projected[v as usize];
        (x, y)
    };

    if let (
        Fill::None,
        Edges::PerEdge {
            topo,
            colors,
            width,
        },
    ) = (style.fill, style.edges)
    {
        return draw_edges_only(area, &topo.edges, colors, width, &projected);
    }
    if matches!(style.fill, Fill::None) {
        if let Edges::Uniform { color, width } = style.edges {
            let edges = unique_edges(mesh);
            let colors = vec![color; edges.len()];
            return draw_edges_only(area, &edges, &colors, width, &projected);
        }
        return Ok(());
    }

    let face_edges = match style.edges {
        Edges::PerEdge { topo, .. } => Some(face_edge_table(mesh, topo)?),
        _ => None,
    };
    let light = unit(style.lighting.light);
    // Faces at their centroid depth, dots at their vertex depth; items numbered faces first,
    // then dots, so equal depths resolve deterministically (a face before a dot).
    let nf = mesh.faces.len();
    let dot_vertices: Vec<usize> = match style.dots {
        Some(d) => (0..mesh.positions.len())
            .filter(|&v| d.colors[v].is_some())
            .collect(),
        None => Vec::new(),
    };
    let order = depth_order(
        mesh.faces
            .iter()
            .map(|f| {
                (projected[f[0] as usize].2
                    + projected[f[1] as usize].2
                    + projected[f[2] as usize].2)
                    / 3.0
            })
            .chain(dot_vertices.iter().map(|&v| projected[v].2)),
    );

    for &item in &order {
        if item >= nf {
            let v = dot_vertices[item - nf];
            if let Some(Dots { colors, radius }) = style.dots {
                if let Some(color) = colors[v] {
                    let (x, y) = px(v as u32);
                    let c = to_px((x, y));
                    area.draw(&Circle::new(c, radius, color.filled()))
                        .map_err(drawing_error("vertex dot"))?;
                    area.draw(&Circle::new(
                        c,
                        radius,
                        RGBColor(40, 40, 40).stroke_width(1),
                    ))
                    .map_err(drawing_error("vertex dot"))?;
                }
            }
            continue;
        }
        let fi = item;
        let f = mesh.faces[fi];
        let [a, b, c] = f.map(|v| mesh.positions[v as usize]);
        let n = cross(sub(b, a), sub(c, a));
        let centroid = mesh.face_centroid(fi);
        let outside = cam.sees_outside(n, centroid);
        let nv = unit(cam.view_coords(n));
        let facing = if outside {
            nv
        } else {
            [-nv[0], -nv[1], -nv[2]]
        };
        let lit =
            style.lighting.ambient + (1.0 - style.lighting.ambient) * dot(facing, light).max(0.0);
        let shade = if outside {
            lit
        } else {
            lit * style.lighting.inside
        };
        let corners = [px(f[0]), px(f[1]), px(f[2])];

        // The face's shaded colour (for Vertices: of its mean base colour), for shaded edges.
        let face_color = match style.fill {
            Fill::Uniform(color) => scaled(color, shade),
            Fill::Faces(colors) => scaled(colors[fi], shade),
            Fill::Vertices(colors) => {
                let mean = |k: fn(&RGBColor) -> u8| {
                    (f.iter()
                        .map(|&v| u32::from(k(&colors[v as usize])))
                        .sum::<u32>()
                        / 3) as u8
                };
                scaled(RGBColor(mean(|c| c.0), mean(|c| c.1), mean(|c| c.2)), shade)
            }
            Fill::None => RGBColor(0, 0, 0),
        };
        match style.fill {
            Fill::Uniform(_) | Fill::Faces(_) => {
                fill(area, &corners, face_color, style.seal_seams)?
            }
            Fill::Vertices(colors) => {
                let mid = |i: usize, j: usize| {
                    (
                        (corners[i].0 + corners[j].0) / 2.0,
                        (corners[i].1 + corners[j].1) / 2.0,
                    )
                };
                let g = (
                    (corners[0].0 + corners[1].0 + corners[2].0) / 3.0,
                    (corners[0].1 + corners[1].1 + corners[2].1) / 3.0,
                );
                for k in 0..3 {
                    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                    let cell = [corners[k], mid(k, i), g, mid(k, j)];
                    fill(
                        area,
                        &cell,
                        scaled(colors[f[k] as usize], shade),
                        style.seal_seams,
                    )?;
                }
            }
            Fill::None => {}
        }
        match style.edges {
            Edges::None => {}
            Edges::Uniform { color, width } => {
                let ring = [corners[0], corners[1], corners[2], corners[0]];
                stroke(area, &ring, color, width)?;
            }
            Edges::Shaded { factor, width } => {
                let ring = [corners[0], corners[1], corners[2], corners[0]];
                stroke(area, &ring, scaled(face_color, factor), width)?;
            }
            Edges::PerEdge { colors, width, .. } => {
                if let Some(table) = &face_edges {
                    for k in 0..3 {
                        let e = table[fi][k] as usize;
                        stroke(area, &[corners[k], corners[(k + 1) % 3]], colors[e], width)?;
                    }
                }
            }
        }
    }
    Ok(())
}

/// Base colour of every face from its region label: aperture red, exine light grey. Uses the
/// face labels, or else the vertex labels (a face touching an aperture vertex counts as
/// aperture), or else exine everywhere.
pub fn region_face_colors(mesh: &Mesh) -> Vec<RGBColor> {
    (0..mesh.faces.len())
        .map(|fi| {
            let region = if mesh.face_region.len() == mesh.faces.len() {
                mesh.face_region[fi]
            } else if mesh.vertex_region.len() == mesh.positions.len()
                && mesh.faces[fi]
                    .iter()
                    .any(|&v| mesh.vertex_region[v as usize] == Region::Aperture)
            {
                Region::Aperture
            } else {
                Region::Exine
            };
            region_surface_color(region)
        })
        .collect()
}

/// Per-face colours from a per-vertex scalar: the mean of the face's three values, through
/// `map` (e.g. `|v| sequential(normalize(v, lo, hi))`). Errors if `values` has the wrong length.
pub fn vertex_values_to_face_colors(
    mesh: &Mesh,
    values: &[f64],
    map: impl Fn(f64) -> RGBColor,
) -> Result<Vec<RGBColor>> {
    if values.len() != mesh.positions.len() {
        return Err(Error::Mismatch(format!(
            "{} vertex values for {} vertices",
            values.len(),
            mesh.positions.len()
        )));
    }
    Ok(mesh
        .faces
        .iter()
        .map(|f| map(f.iter().map(|&v| values[v as usize]).sum::<f64>() / 3.0))
        .collect())
}

/// Indices `0..n` sorted by ascending depth (farthest first); stable, NaN-safe.
fn depth_order(depths: impl Iterator<Item = f64>) -> Vec<usize> {
    let depths: Vec<f64> = depths.collect();
    let mut order: Vec<usize> = (0..depths.len()).collect();
    order.sort_by(|&i, &j| depths[i].total_cmp(&depths[j]));
    order
}

/// For each face and each of its edges `(f[k], f[k+1])`, the index of that edge in `topo`.
fn face_edge_table(mesh: &Mesh, topo: &Topology) -> Result<Vec<[u32; 3]>> {
    const UNSET: u32 = u32::MAX;
    let mut table = vec![[UNSET; 3]; mesh.faces.len()];
    for (e, h) in topo.hinges.iter().enumerate() {
        for &fi in &h.faces {
            let f = mesh.faces.get(fi as usize).ok_or_else(|| {
                Error::Mismatch(format!(
                    "topology refers to face {fi}, the mesh has {}",
                    mesh.faces.len()
                ))
            })?;
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                if (a, b) == (h.edge[0], h.edge[1]) || (b, a) == (h.edge[0], h.edge[1]) {
                    table[fi as usize][k] = e as u32;
                }
            }
        }
    }
    if table.iter().any(|t| t.contains(&UNSET)) {
        return Err(Error::Mismatch(
            "topology does not belong to this mesh".into(),
        ));
    }
    Ok(table)
}

/// Draw `edges` (vertex pairs) in `colors`, farthest first by midpoint depth.
fn draw_edges_only<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    edges: &[[u32; 2]],
    colors: &[RGBColor],
    width: u32,
    projected: &[(f64, f64, f64)],
) -> Result<()> {
    let order = depth_order(
        edges
            .iter()
            .map(|e| 0.5 * (projected[e[0] as usize].2 + projected[e[1] as usize].2)),
    );
    for &e in &order {
        let [i, j] = edges[e];
        let (a, b) = (projected[i as usize], projected[j as usize]);
        stroke(area, &[(a.0, a.1), (b.0, b.1)], colors[e], width)?;
    }
    Ok(())
}

/// The distinct undirected edges of the faces, sorted (works for open meshes too).
fn unique_edges(mesh: &Mesh) -> Vec<[u32; 2]> {
    let mut edges: Vec<[u32; 2]> = mesh
        .faces
        .iter()
        .flat_map(|f| (0..3).map(move |k| [f[k].min(f[(k + 1) % 3]), f[k].max(f[(k + 1) % 3])]))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    edges
}

fn check_lengths(mesh: &Mesh, style: &Style) -> Result<()> {
    let (nv, nf) = (mesh.positions.len(), mesh.faces.len());
    match style.fill {
        Fill::Faces(c) if c.len() != nf => {
            return Err(Error::Mismatch(format!(
                "{} face colours for {nf} faces",
                c.len()
            )));
        }
        Fill::Vertices(c) if c.len() != nv => {
            return Err(Error::Mismatch(format!(
                "{} vertex colours for {nv} vertices",
                c.len()
            )));
        }
        _ => {}
    }
    if let Some(d) = style.dots {
        if d.colors.len() != nv {
            return Err(Error::Mismatch(format!(
                "{} dot colours for {nv} vertices",
                d.colors.len()
            )));
        }
    }
    if let Edges::PerEdge { topo, colors, .. } = style.edges {
        if colors.len() != topo.edges.len() {
            return Err(Error::Mismatch(format!(
                "{} edge colours for {} edges",
                colors.len(),
                topo.edges.len()
            )));
        }
        if topo.offsets.len() != nv + 1 {
            return Err(Error::Mismatch(format!(
                "topology has {} vertices, the mesh {nv}",
                topo.offsets.len().saturating_sub(1)
            )));
        }
    }
    Ok(())
}

fn to_px(p: (f64, f64)) -> (i32, i32) {
    (p.0.round() as i32, p.1.round() as i32)
}

fn fill<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    pts: &[(f64, f64)],
    color: RGBColor,
    seal: bool,
) -> Result<()> {
    let pix: Vec<(i32, i32)> = pts.iter().map(|&p| to_px(p)).collect();
    if seal {
        let mut ring = pix.clone();
        ring.push(pix[0]);
        area.draw(&PathElement::new(ring, color.stroke_width(1)))
            .map_err(drawing_error("mesh face outline"))?;
    }
    area.draw(&Polygon::new(pix, color.filled()))
        .map_err(drawing_error("mesh face"))
}

fn stroke<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    pts: &[(f64, f64)],
    color: RGBColor,
    width: u32,
) -> Result<()> {
    let pix: Vec<(i32, i32)> = pts.iter().map(|&p| to_px(p)).collect();
    area.draw(&PathElement::new(pix, color.stroke_width(width)))
        .map_err(drawing_error("mesh edge"))
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = norm(v);
    if n > 0.0 {
        [v[0] / n, v[1] / n, v[2] / n]
    } else {
        [0.0, 0.0, 1.0]
    }
}

fn bbox_center(positions: &[[f64; 3]]) -> [f64; 3] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    [
        0.5 * (lo[0] + hi[0]),
        0.5 * (lo[1] + hi[1]),
        0.5 * (lo[2] + hi[2]),
    ]
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::render::colormap::{diverging, sequential, symmetric};
    use crate::render::figure::{fnv1a64, render_rgb, render_svg, Draw};

    pub(crate) use crate::mesh::sphere::octasphere;

    /// The sphere with its lower half pushed up into the upper half: a deep infold whose inner
    /// wall faces the camera from above. Tests that drawing all faces sorted reads correctly.
    pub(crate) fn infolded(levels: u32) -> Mesh {
        let mut m = octasphere(levels);
        for p in &mut m.positions {
            if p[2] < 0.0 {
                p[2] *= -0.6;
            }
        }
        m
    }

    struct Picture<'a> {
        mesh: &'a Mesh,
        view: View,
        style: Style<'a>,
    }

    impl Draw for Picture<'_> {
        fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
            draw_mesh(area, self.mesh, &self.view, &self.style)
        }
    }

    /// Timing of the painter's algorithm on a ~33k-face mesh (octasphere level 6, with an
    /// infold), written to PNG. Run with `cargo test --lib render::shade -- --ignored
    /// --nocapture`; writes to `$POLLEN_RENDER_OUT` or the temp directory.
    #[test]
    #[ignore = "timing; writes files"]
    fn large_mesh_render_timing() {
        let m = infolded(6);
        let colors = region_face_colors(&m);
        let pic = Picture {
            mesh: &m,
            view: View::new(-50.0, 35.0),
            style: Style {
                fill: Fill::Faces(&colors),
                ..Style::default()
            },
        };
        let dir = std::env::var_os("POLLEN_RENDER_OUT")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(std::env::temp_dir);
        let t = std::time::Instant::now();
        let rgb = render_rgb(&pic, (1200, 1200)).expect("raster");
        let raster = t.elapsed();
        let out = crate::render::write_figure(&dir.join("shade_large"), (1200, 1200), &pic)
            .expect("figure");
        let total = t.elapsed();
        println!(
            "{} faces: raster {:.0} ms; raster+svg+png write {:.0} ms; svg {} bytes; {}",
            m.faces.len(),
            raster.as_secs_f64() * 1e3,
            (total - raster).as_secs_f64() * 1e3,
            out.svg.len(),
            out.png_path.display()
        );
        assert_eq!(fnv1a64(&rgb), out.rgb_hash);

        let sphere = octasphere(6);
        let topo = Topology::new(&sphere).expect("topology");
        let t = std::time::Instant::now();
        let out = crate::render::mesh_figure(&sphere, &topo, &dir.join("mesh_figure_large"))
            .expect("mesh figure");
        println!(
            "mesh figure of {} faces (dual cells, 3 polygons a face): {:.0} ms for SVG + PNG; {}",
            sphere.faces.len(),
            t.elapsed().as_secs_f64() * 1e3,
            out.png_path.display()
        );
    }

    /// Example pictures of every mode for looking at by eye: `cargo test --lib
    /// render::shade -- --ignored`; writes `shade_*.{svg,png}` to `$POLLEN_RENDER_OUT` or the
    /// temp directory.
    #[test]
    #[ignore = "writes files for visual inspection"]
    fn gallery() {
        let dir = std::env::var_os("POLLEN_RENDER_OUT")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(std::env::temp_dir);
        let mut m = infolded(4);
        m.vertex_region = octasphere(4)
            .positions
            .iter()
            .map(|p| {
                if p[2] < -0.3 {
                    Region::Aperture
                } else {
                    Region::Exine
                }
            })
            .collect();
        let regions = region_face_colors(&m);
        let topo = Topology::new(&m).expect("topology");
        let strain: Vec<f64> = topo
            .edges
            .iter()
            .map(|e| {
                let (p, q) = (m.positions[e[0] as usize], m.positions[e[1] as usize]);
                crate::mesh::dist(p, q)
            })
            .collect();
        let mean = strain.iter().sum::<f64>() / strain.len() as f64;
        let max_dev = strain
            .iter()
            .map(|l| (l / mean - 1.0).abs())
            .fold(0.0, f64::max);
        let edge_colors: Vec<RGBColor> = strain
            .iter()
            .map(|l| diverging(symmetric(l / mean - 1.0, max_dev)))
            .collect();
        let heights: Vec<f64> = m.positions.iter().map(|p| p[2]).collect();
        let height_colors =
            vertex_values_to_face_colors(&m, &heights, |z| sequential(0.5 + z)).expect("colours");
        let pictures = [
            (
                "regions_below",
                View::new(-50.0, -40.0),
                Style {
                    fill: Fill::Faces(&regions),
                    ..Style::default()
                },
            ),
            (
                "regions_edges_side",
                View::new(10.0, -5.0).perspective(4.0),
                Style {
                    fill: Fill::Faces(&regions),
                    edges: Edges::Uniform {
                        color: RGBColor(90, 90, 90),
                        width: 1,
                    },
                    ..Style::default()
                },
            ),
            (
                "strain_filled",
                View::new(-50.0, -40.0),
                Style {
                    fill: Fill::Uniform(RGBColor(245, 245, 245)),
                    edges: Edges::PerEdge {
                        topo: &topo,
                        colors: &edge_colors,
                        width: 2,
                    },
                    ..Style::default()
                },
            ),
            (
                "strain_wire",
                View::new(-50.0, -40.0),
                Style {
                    fill: Fill::None,
                    edges: Edges::PerEdge {
                        topo: &topo,
                        colors: &edge_colors,
                        width: 1,
                    },
                    ..Style::default()
                },
            ),
            (
                "height",
                View::new(-50.0, 25.0),
                Style {
                    fill: Fill::Faces(&height_colors),
                    ..Style::default()
                },
            ),
        ];
        for (name, view, style) in pictures {
            let pic = Picture {
                mesh: &m,
                view,
                style,
            };
            crate::render::write_figure(&dir.join(format!("shade_{name}")), (400, 400), &pic)
                .expect("figure");
        }
    }

    #[test]
    fn camera_fits_the_bounding_sphere_and_orients_z_up() {
        let m = octasphere(1);
        let cam = View::new(0.0, 0.0)
            .camera(&m.positions, (200, 100))
            .expect("camera");
        // Height is the smaller side: radius 1 maps to 0.5 * 100 * (1 - 0.08) = 46 px.
        let (x, y, _) = cam.project([0.0, 0.0, 1.0]);
        assert!(
            (x - 100.0).abs() < 1e-9 && (y - 4.0).abs() < 1e-9,
            "({x}, {y})"
        );
        // Azimuth 0: camera on +x, so +y is to the right, and +x is nearest.
        let (x, _, _) = cam.project([0.0, 1.0, 0.0]);
        assert!(x > 100.0);
        assert!(cam.project([1.0, 0.0, 0.0]).2 > cam.project([-1.0, 0.0, 0.0]).2);
        // Perspective: the silhouette still fits.
        let cam = View::new(30.0, 20.0)
            .perspective(3.0)
            .camera(&m.positions, (100, 100))
            .expect("camera");
        for &p in &m.positions {
            let (x, y, _) = cam.project(p);
            assert!((0.0..=100.0).contains(&x) && (0.0..=100.0).contains(&y));
        }
        assert!(View::new(0.0, 0.0)
            .perspective(0.5)
            .camera(&m.positions, (10, 10))
            .is_err());
    }

    #[test]
    fn face_edge_table_matches_edges() {
        let m = octasphere(2);
        let topo = Topology::new(&m).expect("topology");
        let table = face_edge_table(&m, &topo).expect("table");
        for (fi, f) in m.faces.iter().enumerate() {
            for k in 0..3 {
                let e = topo.edges[table[fi][k] as usize];
                let (a, b) = (f[k], f[(k + 1) % 3]);
                assert!(e == [a, b] || e == [b, a]);
            }
        }
    }

    #[test]
    fn colour_slices_are_checked() {
        let m = octasphere(1);
        let too_few = vec![RGBColor(0, 0, 0); 3];
        let style = Style {
            fill: Fill::Faces(&too_few),
            ..Style::default()
        };
        let pic = Picture {
            mesh: &m,
            view: View::default(),
            style,
        };
        let err = render_rgb(&pic, (40, 40)).expect_err("length mismatch");
        assert!(
            err.to_string().contains("3 face colours for 32 faces"),
            "{err}"
        );
        assert!(vertex_values_to_face_colors(&m, &[1.0], sequential).is_err());
    }

    #[test]
    fn shaded_sphere_is_deterministic_and_lit_from_the_upper_left() {
        let m = octasphere(3);
        let pic = Picture {
            mesh: &m,
            view: View::new(20.0, 15.0),
            style: Style::default(),
        };
        let a = render_rgb(&pic, (96, 96)).expect("raster");
        let b = render_rgb(&pic, (96, 96)).expect("raster");
        assert_eq!(fnv1a64(&a), fnv1a64(&b));
        let luma = |x: usize, y: usize| {
            let i = 3 * (y * 96 + x);
            u32::from(a[i]) + u32::from(a[i + 1]) + u32::from(a[i + 2])
        };
        assert!(
            luma(30, 30) > luma(66, 66),
            "upper-left brighter than lower-right"
        );
        assert_eq!(luma(1, 1), 3 * 255, "corner is background");
        assert_eq!(
            render_svg(&pic, (96, 96)).expect("svg"),
            render_svg(&pic, (96, 96)).expect("svg")
        );
    }

    #[test]
    fn per_edge_and_per_vertex_modes_draw() {
        let m = infolded(3);
        let topo = Topology::new(&m).expect("topology");
        let edge_colors: Vec<RGBColor> = (0..topo.edges.len())
            .map(|e| {
                diverging(symmetric(
                    e as f64 - topo.edges.len() as f64 / 2.0,
                    topo.edges.len() as f64 / 2.0,
                ))
            })
            .collect();
        let vertex_colors: Vec<RGBColor> = (0..m.positions.len())
            .map(|v| sequential(v as f64 / 300.0))
            .collect();
        let dots: Vec<Option<RGBColor>> = (0..m.positions.len())
            .map(|v| (v % 7 == 0).then_some(RGBColor(0, 114, 178)))
            .collect();
        for style in [
            Style {
                fill: Fill::Uniform(RGBColor(240, 240, 240)),
                edges: Edges::PerEdge {
                    topo: &topo,
                    colors: &edge_colors,
                    width: 1,
                },
                ..Style::default()
            },
            Style {
                fill: Fill::None,
                edges: Edges::PerEdge {
                    topo: &topo,
                    colors: &edge_colors,
                    width: 1,
                },
                ..Style::default()
            },
            Style {
                fill: Fill::Vertices(&vertex_colors),
                edges: Edges::Uniform {
                    color: RGBColor(60, 60, 60),
                    width: 1,
                },
                ..Style::default()
            },
            Style {
                fill: Fill::None,
                edges: Edges::Uniform {
                    color: RGBColor(0, 0, 0),
                    width: 1,
                },
                ..Style::default()
            },
            Style {
                edges: Edges::Shaded {
                    factor: 0.5,
                    width: 1,
                },
                dots: Some(Dots {
                    colors: &dots,
                    radius: 3,
                }),
                ..Style::default()
            },
        ] {
            let pic = Picture {
                mesh: &m,
                view: View::new(-30.0, 50.0).perspective(5.0),
                style,
            };
            let rgb = render_rgb(&pic, (64, 64)).expect("raster");
            assert!(rgb.iter().any(|&c| c < 200), "something was drawn");
        }
    }
}
