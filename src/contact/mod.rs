//! Self-contact of the shell: a short-range barrier between surface elements that are not
//! topological neighbours, an exact self-intersection test, and a line-search safeguard.
//!
//! Eq. 1 of the paper has no contact term (MODEL-NOTES 5): past aperture closure the rims of a
//! colpus touch and, without one, the shell passes through itself. This module adds one in the
//! spirit of IPC (Li et al., *Incremental Potential Contact*, ACM Trans. Graph. 39 (2020)).
//!
//! # The term
//!
//! ```text
//! E_c = kappa * [ sum_PT b(d_PT / dhat) + sum_EE m(c_EE) b(d_EE / dhat) ],
//! b(t) = -(t - 1)^2 ln t   for 0 < t < 1,   b = 0 for t >= 1,
//! ```
//!
//! over point-triangle pairs (a vertex and a face) and edge-edge pairs (two edges) whose
//! Euclidean distance d is below dhat. b is positive, convex, C2 at t = 1 (b = b' = b'' = 0)
//! and +inf at contact, so E_c is exactly zero while every pair is at least dhat apart and
//! non-finite at d = 0 (solvers treat that as a failed trial point). It is the IPC barrier written
//! in the reduced distance t = d/dhat, i.e. IPC's -kappa_IPC (d - dhat)^2 ln(d/dhat) with
//! kappa_IPC = kappa / dhat^2.
//!
//! Distances are unsigned closest-point distances. Both pair types are needed: point-triangle
//! pairs alone let two edges cross when two creases or rims meet at an angle, with every vertex
//! still far from the other sheet. Near-parallel edge pairs, whose distance is not
//! differentiable, are switched off smoothly by IPC's mollifier m(c) (c = |e1 x e2|^2,
//! threshold eps_x = 1e-3 |e1_0|^2 |e2_0|^2 with rest lengths, i.e. below ~1.8 degrees);
//! parallel contact is carried by the point-triangle pairs of the same elements. Gradients are
//! exact (Danskin's theorem on the closest-point problems, see `contact/geometry.rs`) and checked against
//! central differences. No Hessian is provided (the Newton solver takes Hessian-vector products
//! by differences of gradients); [`Contact::add_hessian_diagonal`] gives the positive
//! semidefinite Gauss-Newton diagonal blocks for a preconditioner.
//!
//! # Range: dhat = 0.2 a (default)
//!
//! a is the mean rest edge length (0.041 at the paper's resolution). On a rest mesh, triangles
//! that share no vertex are as close as ~0.57 a, and while the gamma = 7000, f = 0.01 shell
//! folds that gap shrinks to ~0.35 a before the first real crossing (MODEL-NOTES 8). A range
//! reaching these distances would act long before contact; dhat = 0.2 a stays clear of both
//! while it still resolves contact on the scale of the mesh. Measured here (distance of the
//! closest non-excluded pair, over a): 1.38 with k = 1 and 0.64 with k = 0 on the rest mesh at
//! the paper's resolution; with k = 1 on the Fig. 2 shell at (R0/a)^2 = 60, 1.49, 0.98, 0.70,
//! 0.63 at Delta V/V0 = 0, 0.1, 0.15, 0.2 (test `exactly_zero_early_in_a_pathway`).
//! [`Contact::new`] refuses a configuration in which the term would not vanish on the rest
//! mesh.
//!
//! # Exclusions: k = 1 ring (default)
//!
//! A pair is excluded when its elements are within `exclude_rings` = k rings of each other:
//! a point-triangle pair (v, f) when some vertex of f is within k edges of v (graph distance),
//! an edge-edge pair when some endpoint of one is within k edges of an endpoint of the other.
//! k = 0 excludes only pairs that share a vertex (their distance is zero by construction). The
//! default k = 1 also excludes a vertex against the faces of its neighbours, in particular the
//! vertex opposite an edge against the face across that edge: that pair's distance is the height
//! of the triangle between them, so with k = 0 the term would fire whenever a soft aperture
//! triangle becomes very obtuse (MODEL-NOTES 6), which is a mesh-quality event and not contact.
//! With k = 1 no face of a vertex shares a vertex with a face it is paired with. What is given
//! up: two elements one ring apart are not kept apart, i.e. a hinge folded completely flat onto
//! its neighbour (a fold by ~pi within one ring) is not detected by the barrier
//! ([`self_intersections`] still reports the resulting crossings of faces sharing no vertex).
//!
//! # Stiffness: kappa = 0.1 rho_ex (default)
//!
//! kappa is the energy scale of one pair in units of rho_ex (= 1, the exine bending constant):
//! a pair at d = dhat/2 costs 0.17 kappa, at d = dhat/10 1.9 kappa. The barrier's stiffness
//! kappa b''(t)/dhat^2 at t = 1/2 is 6.4 kappa/dhat^2, about 1e4 at the paper's resolution for
//! kappa = 0.1, comparable to the in-plane spring constant eps_ex = 7000 of gamma = 7000 and far
//! above the bending stiffness rho_ex/a^2 ~ 600 that resists the surface being pushed: contact
//! forces are balanced well inside the range, without the barrier dominating the conditioning
//! of the Hessian. Since b -> +inf at contact, any kappa > 0 prevents crossing (given safe
//! steps); kappa sets the gap at which forces balance.
//!
//! # Broad phase, candidate list and cost
//!
//! A uniform grid (`contact/grid.rs`; dense cell array, hashed for degenerate extents) rebuilt from
//! scratch: faces are registered with their boxes inflated by the search range and every vertex
//! looks up the one cell containing it; edges are registered inflated by half the range and
//! queried with the same boxes; the two searches run in parallel. The grid search is not done at
//! every evaluation: it fills a Verlet list of the non-excluded pairs within dhat + skin
//! (`skin_over_a`, default 0.5), and an evaluation only checks that no vertex has moved more than
//! skin/2 since the list was built (then no pair outside it can be within dhat) and evaluates
//! the listed pairs. Gradient evaluations at nearby points, such as the Newton solver's
//! difference Hessian-vector products, thus cost almost nothing.
//!
//! Measured at the paper's resolution (8626 vertices, `sphere::build(592.4, 1.0, 1)`, nothing
//! near contact; process CPU time over two runs on a shared, loaded 2-core machine, test
//! `timing_at_paper_resolution`; the grid search runs on two threads when a core is free):
//!
//! | operation | ms |
//! |---|---|
//! | elastic `Model::energy_grad`, serial (for comparison) | 0.7 - 1.2 |
//! | `energy_grad` with a valid list | 0.017 - 0.031 |
//! | list rebuild (grid search within dhat + skin = 0.7 a) | 23 - 31 (wall 18 - 23) |
//! | grid search within dhat alone (the cost without a list) | 14 - 19 (wall 11 - 15) |
//! | `max_safe_step`, step within skin/2 (list) | 0.07 - 0.09 |
//! | `max_safe_step`, step of 1.7 a (swept-box grid) | 85 - 90 |
//! | [`self_intersections`] | 12 - 13 |
//! | [`Contact::new`] (with the rest check), wall | 125 |
//!
//! The grid search is dominated by visiting the ~1.5 million edge registrations of nearby
//! (mostly excluded) edges; the list makes it an occasional cost.
//!
//! # Line-search safeguard
//!
//! [`Contact::max_safe_step`] is a conservative continuous collision check (additive CCD after
//! Li et al. 2021, *Codimensional IPC*): along x + alpha d, the distance of a pair can shrink at
//! most by alpha times the largest relative displacement of its vertices (a Lipschitz bound), so
//! advancing by (current gap - target)/bound never overshoots. Per candidate pair this is
//! iterated until the gap would fall below `min_gap_fraction` (default 0.1) of its value at
//! alpha = 0; the result is the smallest such alpha, at most 1 and at most
//! `max_sweep_over_a` * a / max|d_v| (default 2 a). Candidates are the listed pairs when the
//! step keeps every vertex within skin/2 of the list's reference; otherwise the list is rebuilt
//! at the step's start with a skin covering the step when no vertex moves more than
//! [`MAX_STEP_SKIN_OVER_A`] a (so the trial points along it need no rebuild), and for longer
//! steps the candidates are the pairs whose swept boxes (inflated by dhat/2) overlap. A solver that never steps beyond it cannot step through the
//! barrier. [`Guarded`] wraps any [`crate::solve::Objective`] so that the CG and L-BFGS line
//! searches get this guarantee without changes: a trial point not reachable from the previous
//! finite trial point by a safe straight step is reported as +inf (outside the domain).
//!
//! # Intersections
//!
//! [`self_intersections`] reports pairs of faces that share no vertex and intersect, exactly
//! (orientation predicates with exact fallbacks, `contact/intersect.rs`). Its contract is independent of
//! the barrier's exclusions: it certifies a shape.

mod geometry;
mod grid;
mod intersect;
mod predicates;
#[cfg(test)]
mod tests;

pub use intersect::{self_intersections, triangles_intersect};

use crate::error::{Error, Result};
use crate::mesh::{dist, dot, scale, sub, Mesh, Topology};
use crate::model::{Model, SparseSym};
use crate::solve::Objective;
use geometry::{barrier, cross_norm2, edge_edge, mollifier, point_triangle};
use grid::{bounding_box, Aabb, Grid};
use serde::{Deserialize, Serialize};

/// Parameters of the contact term (see the module docs for the reasons behind the defaults).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ContactOptions {
    /// Barrier range dhat in units of the mean rest edge length a (default 0.2).
    pub dhat_over_a: f64,
    /// Energy scale of one pair, in units of rho_ex (default 0.1).
    pub kappa: f64,
    /// Pairs within this many rings of each other are excluded (default 1; 0 = only pairs that
    /// share a vertex).
    pub exclude_rings: usize,
    /// Include edge-edge pairs (default true).
    pub edge_edge: bool,
    /// Verlet skin in units of a (default 0.5): the candidate pair list holds the pairs within
    /// dhat + skin and is rebuilt only when some vertex has moved more than skin/2 since; 0
    /// rebuilds at every evaluation.
    pub skin_over_a: f64,
    /// [`Contact::max_safe_step`]: no pair's gap may shrink below this fraction of its current
    /// value within a step (default 0.1).
    pub min_gap_fraction: f64,
    /// [`Contact::max_safe_step`]: no vertex moves farther than this many a in one step
    /// (default 2), which keeps the swept boxes of the collision check local.
    pub max_sweep_over_a: f64,
}

impl Default for ContactOptions {
    fn default() -> Self {
        ContactOptions {
            dhat_over_a: 0.2,
            kappa: 0.1,
            exclude_rings: 1,
            edge_edge: true,
            skin_over_a: 0.5,
            min_gap_fraction: 0.1,
            max_sweep_over_a: 2.0,
        }
    }
}

impl ContactOptions {
    /// Check the ranges.
    pub fn validate(&self) -> Result<()> {
        if !(self.dhat_over_a > 0.0 && self.dhat_over_a <= 1.0) {
            return Err(Error::param(
                "dhat_over_a",
                self.dhat_over_a,
                "the contact range must lie in (0, 1] edge lengths",
            ));
        }
        if !(self.kappa > 0.0 && self.kappa.is_finite()) {
            return Err(Error::param(
                "kappa",
                self.kappa,
                "the contact stiffness must be finite and > 0",
            ));
        }
        if self.exclude_rings > 8 {
            return Err(Error::param(
                "exclude_rings",
                self.exclude_rings,
                "at most 8 rings can be excluded",
            ));
        }
        if !(self.skin_over_a >= 0.0 && self.skin_over_a <= 4.0) {
            return Err(Error::param(
                "skin_over_a",
                self.skin_over_a,
                "the Verlet skin must lie in [0, 4] edge lengths",
            ));
        }
        if !(self.min_gap_fraction > 0.0 && self.min_gap_fraction < 1.0) {
            return Err(Error::param(
                "min_gap_fraction",
                self.min_gap_fraction,
                "must lie in (0, 1)",
            ));
        }
        if !(self.max_sweep_over_a > 0.0 && self.max_sweep_over_a.is_finite()) {
            return Err(Error::param(
                "max_sweep_over_a",
                self.max_sweep_over_a,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// The kind of a contact pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PairKind {
    /// `vertices = [v, f0, f1, f2]`: vertex v and face (f0, f1, f2).
    PointTriangle,
    /// `vertices = [a0, a1, b0, b1]`: edges a0-a1 and b0-b1.
    EdgeEdge,
}

/// A non-excluded pair closer than the range it was searched with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactPair {
    /// Point-triangle or edge-edge.
    pub kind: PairKind,
    /// The four vertices, ordered as documented for [`PairKind`].
    pub vertices: [u32; 4],
    /// For edge-edge pairs, indices of the two edges in the edge list; for point-triangle
    /// pairs, the vertex and the face.
    pub elements: [u32; 2],
    /// Distance in mesh units.
    pub distance: f64,
}

/// What the last evaluation saw.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactStats {
    /// Point-triangle pairs closer than dhat.
    pub point_triangle: usize,
    /// Edge-edge pairs closer than dhat (including mollified ones).
    pub edge_edge: usize,
    /// Contact energy (units of rho_ex).
    pub energy: f64,
    /// Smallest distance of a pair closer than dhat, over a (infinity if there is none).
    pub min_distance_over_a: f64,
    /// Pairs in the candidate (Verlet) list the evaluation used.
    pub candidates: usize,
    /// Whether the list was rebuilt for this evaluation.
    pub rebuilt: bool,
}

impl Default for ContactStats {
    fn default() -> Self {
        ContactStats {
            point_triangle: 0,
            edge_edge: 0,
            energy: 0.0,
            min_distance_over_a: f64::INFINITY,
            candidates: 0,
            rebuilt: false,
        }
    }
}

/// The self-contact term of one mesh topology. Holds the grids and pair buffers, so evaluations
/// take `&mut self` and reuse their memory.
#[derive(Clone, Debug)]
pub struct Contact {
    opts: ContactOptions,
    /// Mean rest edge length a.
    a: f64,
    /// Barrier range dhat = dhat_over_a * a.
    dhat: f64,
    n_vertices: usize,
    faces: Vec<[u32; 3]>,
    edges: Vec<[u32; 2]>,
    /// Squared rest lengths of the edges (mollifier thresholds).
    edge_len2: Vec<f64>,
    /// Vertices within k rings of v (v included), sorted: `ring[ring_ptr[v]..ring_ptr[v + 1]]`.
    ring_ptr: Vec<u32>,
    ring: Vec<u32>,
    /// Smallest distance of a non-excluded pair on the rest mesh (searched up to 2 a), over a.
    rest_clearance_over_a: f64,
    face_grid: Grid,
    edge_grid: Grid,
    swept: Vec<Aabb>,
    /// Pairs within dhat at the last evaluation (or the last direct search).
    pairs: Vec<ContactPair>,
    /// The Verlet list: non-excluded pairs within dhat + skin at `x_ref`.
    list: Vec<ContactPair>,
    x_ref: Vec<f64>,
    has_list: bool,
    /// Skin of the current list (mesh units): `skin_over_a` a, or more when the list was built
    /// for a collision check of a longer step.
    list_skin: f64,
    rebuilds: usize,
    /// Collision checks that needed the swept-box grid (steps beyond the list's reach).
    swept_checks: usize,
    /// Grid cell edge over a + 2 range (see [`CELL_FACTOR`]).
    pub(crate) cell_factor: f64,
    marks: Marks,
    marks_ee: Marks,
    scratch: Vec<f64>,
    pairs_ee: Vec<ContactPair>,
    stats: ContactStats,
}

/// Cell edge of the grids relative to a + 2 range, the size of an inflated face box
/// (measured at the paper's resolution, see the timing test).
const CELL_FACTOR: f64 = 1.0;
/// [`Contact::max_safe_step`] of a step that leaves the list's reach: a step moving no vertex
/// farther than this many a rebuilds the list at its start with a skin of
/// [`STEP_SKIN_MARGIN`] times twice the step, so that the check and the line search's trial
/// points along the step all use that list; longer steps search the swept boxes instead.
/// Reason: the Newton solver's steps are capped at 0.5 a (`NewtonOptions::max_step`), more
/// than the default list's reach of skin/2 = 0.25 a; a list built for the step costs one grid
/// search where the swept-box check plus a rebuild at the trial point cost about three.
pub const MAX_STEP_SKIN_OVER_A: f64 = 0.75;
/// Safety factor of the step-covering skin (the step's end must lie strictly inside).
const STEP_SKIN_MARGIN: f64 = 1.05;
/// Conservative-advancement iterations per pair in [`Contact::max_safe_step`].
const MAX_ADVANCE: usize = 64;
/// IPC's mollifier threshold relative to the product of the squared rest edge lengths.
const MOLLIFIER_REL: f64 = 1e-3;

#[inline(always)]
fn load(x: &[f64], i: u32) -> [f64; 3] {
    let i = 3 * i as usize;
    [x[i], x[i + 1], x[i + 2]]
}

#[inline(always)]
fn accumulate(g: &mut [f64], i: u32, v: [f64; 3]) {
    let i = 3 * i as usize;
    g[i] += v[0];
    g[i + 1] += v[1];
    g[i + 2] += v[2];
}

impl Contact {
    /// The contact term of a rest mesh. Errors: invalid options, a mesh/topology mismatch, or a
    /// range so large that non-excluded pairs of the rest mesh are already within it.
    pub fn new(rest: &Mesh, topo: &Topology, opts: ContactOptions) -> Result<Contact> {
        let nv = rest.n_vertices();
        if topo.offsets.len() != nv + 1 {
            return Err(Error::Mismatch(format!(
                "topology has {} vertices, the mesh {nv}",
                topo.offsets.len().saturating_sub(1)
            )));
        }
        Contact::build(rest.flat(), &rest.faces, &topo.edges, opts)
    }

    /// The contact term of a model, with `rest_x` its rest positions (flat, length 3 V).
    pub fn from_model(model: &Model, rest_x: &[f64], opts: ContactOptions) -> Result<Contact> {
        model.check_shape(rest_x)?;
        Contact::build(rest_x, &model.faces, &model.edges, opts)
    }

    fn build(
        x: &[f64],
        faces: &[[u32; 3]],
        edges: &[[u32; 2]],
        opts: ContactOptions,
    ) -> Result<Contact> {
        opts.validate()?;
        let nv = x.len() / 3;
        if x.len() != 3 * nv || x.iter().any(|c| !c.is_finite()) {
            return Err(Error::Mesh(
                "rest coordinates must be finite and a multiple of 3 in number".into(),
            ));
        }
        if edges.is_empty() || faces.is_empty() {
            return Err(Error::Mesh("no edges or faces".into()));
        }
        if let Some(e) = edges
            .iter()
            .flatten()
            .chain(faces.iter().flatten())
            .find(|&&v| v as usize >= nv)
        {
            return Err(Error::Mesh(format!(
                "element refers to vertex {e}, but there are only {nv}"
            )));
        }
        let edge_len2: Vec<f64> = edges
            .iter()
            .map(|e| {
                let l = dist(load(x, e[0]), load(x, e[1]));
                l * l
            })
            .collect();
        let a = edge_len2.iter().map(|l2| l2.sqrt()).sum::<f64>() / edges.len() as f64;
        if !(a > 0.0) {
            return Err(Error::Mesh("the mean edge length is zero".into()));
        }
        let (ring_ptr, ring) = rings(nv, edges, opts.exclude_rings);
        let mut c = Contact {
            opts,
            a,
            dhat: opts.dhat_over_a * a,
            n_vertices: nv,
            faces: faces.to_vec(),
            edges: edges.to_vec(),
            edge_len2,
            ring_ptr,
            ring,
            rest_clearance_over_a: f64::INFINITY,
            face_grid: Grid::default(),
            edge_grid: Grid::default(),
            swept: Vec::new(),
            pairs: Vec::new(),
            list: Vec::new(),
            x_ref: Vec::new(),
            has_list: false,
            list_skin: 0.0,
            rebuilds: 0,
            swept_checks: 0,
            cell_factor: CELL_FACTOR,
            marks: Marks::default(),
            marks_ee: Marks::default(),
            pairs_ee: Vec::new(),
            scratch: Vec::new(),
            stats: ContactStats::default(),
        };
        let clearance = c.min_distance(x, 2.0 * a);
        c.rest_clearance_over_a = clearance / a;
        if clearance < c.dhat {
            return Err(Error::param(
                "dhat_over_a",
                opts.dhat_over_a,
                format!(
                    "non-excluded elements of the rest mesh are {:.3} a apart, closer than the \
                     contact range: lower dhat_over_a or raise exclude_rings",
                    clearance / a
                ),
            ));
        }
        Ok(c)
    }

    /// The options this term was built with.
    pub fn options(&self) -> &ContactOptions {
        &self.opts
    }

    /// Mean rest edge length a.
    pub fn a(&self) -> f64 {
        self.a
    }

    /// Barrier range dhat in mesh units.
    pub fn dhat(&self) -> f64 {
        self.dhat
    }

    /// Smallest distance between non-excluded elements of the rest mesh, over a (searched up to
    /// 2 a; infinity if none is that close).
    pub fn rest_clearance_over_a(&self) -> f64 {
        self.rest_clearance_over_a
    }

    /// Statistics of the last evaluation.
    pub fn stats(&self) -> ContactStats {
        self.stats
    }

    /// Number of pairs within dhat at the last evaluation.
    pub fn active_pairs(&self) -> usize {
        self.stats.point_triangle + self.stats.edge_edge
    }

    /// The pairs found by the last evaluation (or [`Contact::min_distance`] search).
    pub fn pairs(&self) -> &[ContactPair] {
        &self.pairs
    }

    #[inline(always)]
    fn ring_of(&self, v: u32) -> &[u32] {
        &self.ring[self.ring_ptr[v as usize] as usize..self.ring_ptr[v as usize + 1] as usize]
    }

    #[inline(always)]
    fn excluded_pt(&self, v: u32, f: [u32; 3]) -> bool {
        let r = self.ring_of(v);
        f.iter().any(|u| r.binary_search(u).is_ok())
    }

    #[inline(always)]
    fn excluded_ee(&self, e: [u32; 2], o: [u32; 2]) -> bool {
        let (r0, r1) = (self.ring_of(e[0]), self.ring_of(e[1]));
        o.iter()
            .any(|u| r0.binary_search(u).is_ok() || r1.binary_search(u).is_ok())
    }

    /// Grid cell edge for a search range: proportional to the size of an inflated face box.
    fn cell_size(&self, range: f64) -> f64 {
        self.cell_factor * (self.a + 2.0 * range)
    }

    /// Collect into `self.pairs` every non-excluded pair closer than `range`. `x` must be
    /// finite. The point-triangle and edge-edge searches run in parallel (rayon::join).
    fn scan(&mut self, x: &[f64], range: f64) {
        let h = self.cell_size(range);
        let mut fg = std::mem::take(&mut self.face_grid);
        let mut eg = std::mem::take(&mut self.edge_grid);
        let mut m1 = std::mem::take(&mut self.marks);
        let mut m2 = std::mem::take(&mut self.marks_ee);
        let mut p1 = std::mem::take(&mut self.pairs);
        let mut p2 = std::mem::take(&mut self.pairs_ee);
        p1.clear();
        p2.clear();
        let this = &*self;
        rayon::join(
            || this.scan_pt(x, range, h, &mut fg, &mut m1, &mut p1),
            || {
                if this.opts.edge_edge {
                    this.scan_ee(x, range, h, &mut eg, &mut m2, &mut p2)
                }
            },
        );
        p1.append(&mut p2);
        self.face_grid = fg;
        self.edge_grid = eg;
        self.marks = m1;
        self.marks_ee = m2;
        self.pairs = p1;
        self.pairs_ee = p2;
    }

    /// Point-triangle pairs closer than `range`: faces registered with boxes inflated by
    /// `range`, each vertex looks up the one cell that contains it.
    fn scan_pt(
        &self,
        x: &[f64],
        range: f64,
        h: f64,
        fg: &mut Grid,
        marks: &mut Marks,
        pairs: &mut Vec<ContactPair>,
    ) {
        let r2 = range * range;
        fg.boxes.clear();
        fg.boxes.extend(
            self.faces
                .iter()
                .map(|f| bounding_box(f.map(|v| load(x, v)), range)),
        );
        fg.build(h);
        for v in 0..self.n_vertices as u32 {
            let p = load(x, v);
            marks.begin(self.n_vertices);
            marks.mark(self.ring_of(v));
            fg.for_each_containing(p, |f| {
                let fv = self.faces[f as usize];
                if fv.iter().any(|&u| marks.has(u)) {
                    return;
                }
                let (d2, _, _) = point_triangle(p, fv.map(|u| load(x, u)));
                if d2 < r2 {
                    pairs.push(ContactPair {
                        kind: PairKind::PointTriangle,
                        vertices: [v, fv[0], fv[1], fv[2]],
                        elements: [v, f],
                        distance: d2.sqrt(),
                    });
                }
            });
        }
    }

    /// Edge-edge pairs closer than `range`: edges registered with boxes inflated by range/2
    /// and queried with the same boxes (each pair once, from its lower index).
    fn scan_ee(
        &self,
        x: &[f64],
        range: f64,
        h: f64,
        eg: &mut Grid,
        marks: &mut Marks,
        pairs: &mut Vec<ContactPair>,
    ) {
        let r2 = range * range;
        eg.boxes.clear();
        eg.boxes.extend(
            self.edges
                .iter()
                .map(|e| bounding_box(e.map(|v| load(x, v)), 0.5 * range)),
        );
        eg.build(h);
        for (i, &e) in (0u32..).zip(&self.edges) {
            let (a0, a1) = (load(x, e[0]), load(x, e[1]));
            marks.begin(self.n_vertices);
            marks.mark(self.ring_of(e[0]));
            marks.mark(self.ring_of(e[1]));
            let marks = &*marks;
            let keep = |j: u32| {
                let o = self.edges[j as usize];
                !(marks.has(o[0]) || marks.has(o[1]))
            };
            eg.for_each_overlap_where(&eg.boxes[i as usize], Some(i), keep, |j| {
                let o = self.edges[j as usize];
                let (d2, _, _, _) = edge_edge(a0, a1, load(x, o[0]), load(x, o[1]));
                if d2 < r2 {
                    pairs.push(ContactPair {
                        kind: PairKind::EdgeEdge,
                        vertices: [e[0], e[1], o[0], o[1]],
                        elements: [i, j],
                        distance: d2.sqrt(),
                    });
                }
            });
        }
    }

    /// Is the Verlet list valid at `x`: built, and no vertex farther than skin/2 from its
    /// position at the build (skin = the one the list was built with)?
    fn list_valid(&self, x: &[f64]) -> bool {
        let half = 0.5 * self.list_skin;
        self.has_list
            && x.chunks_exact(3)
                .zip(self.x_ref.chunks_exact(3))
                .all(|(p, q)| {
                    let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
                    dot(d, d) < half * half
                })
    }

    /// Rebuild the Verlet list at `x` if it is not valid there; returns whether it was rebuilt.
    /// A pair missing from a valid list is farther than dhat at `x`: its distance at the build
    /// was at least dhat + skin and can have shrunk by at most the sum of two displacements,
    /// each below skin/2.
    fn refresh_list(&mut self, x: &[f64]) -> bool {
        if self.list_valid(x) {
            return false;
        }
        self.build_list(x, self.opts.skin_over_a * self.a);
        true
    }

    /// Build the Verlet list at `x` with skin `skin` (mesh units).
    fn build_list(&mut self, x: &[f64], skin: f64) {
        self.list_skin = skin;
        self.scan(x, self.dhat + skin);
        std::mem::swap(&mut self.list, &mut self.pairs);
        self.pairs.clear();
        self.x_ref.clear();
        self.x_ref.extend_from_slice(x);
        self.has_list = true;
        self.rebuilds += 1;
    }

    /// Number of times the candidate list was rebuilt.
    pub fn rebuilds(&self) -> usize {
        self.rebuilds
    }

    /// Number of collision checks that searched the boxes swept by the step (steps longer than
    /// [`MAX_STEP_SKIN_OVER_A`] a).
    pub fn swept_checks(&self) -> usize {
        self.swept_checks
    }

    fn check_input(&self, x: &[f64]) -> bool {
        x.len() == 3 * self.n_vertices && x.iter().all(|c| c.is_finite())
    }

    /// Contact energy at `x` (flat, length 3 V), with its gradient ADDED into `g` if given.
    /// Non-finite (NaN) for a wrong length or a non-finite coordinate, +inf (or NaN) at contact.
    fn evaluate(&mut self, x: &[f64], mut g: Option<&mut [f64]>) -> f64 {
        if !self.check_input(x) {
            self.stats = ContactStats {
                energy: f64::NAN,
                ..ContactStats::default()
            };
            return f64::NAN;
        }
        let rebuilt = self.refresh_list(x);
        let (kappa, dhat) = (self.opts.kappa, self.dhat);
        let mut stats = ContactStats {
            candidates: self.list.len(),
            rebuilt,
            ..ContactStats::default()
        };
        self.pairs.clear();
        for pair in &self.list {
            let [i, j, k, l] = pair.vertices;
            let d2 = match pair.kind {
                PairKind::PointTriangle => {
                    point_triangle(load(x, i), [load(x, j), load(x, k), load(x, l)]).0
                }
                PairKind::EdgeEdge => edge_edge(load(x, i), load(x, j), load(x, k), load(x, l)).0,
            };
            if d2 < dhat * dhat {
                self.pairs.push(ContactPair {
                    distance: d2.sqrt(),
                    ..*pair
                });
            }
        }
        let mut energy = 0.0;
        for pair in &self.pairs {
            let [i, j, k, l] = pair.vertices;
            let t = pair.distance / dhat;
            let (b, db, _) = barrier(t);
            stats.min_distance_over_a = stats.min_distance_over_a.min(pair.distance / self.a);
            match pair.kind {
                PairKind::PointTriangle => {
                    stats.point_triangle += 1;
                    energy += kappa * b;
                    if let Some(g) = g.as_deref_mut() {
                        let tri = [load(x, j), load(x, k), load(x, l)];
                        let (_, w, r) = point_triangle(load(x, i), tri);
                        // dE/dp = kappa b'(t)/dhat * r/d; dE/dt_i = -w_i of that.
                        let gp = scale(r, kappa * db / (dhat * pair.distance));
                        accumulate(g, i, gp);
                        accumulate(g, j, scale(gp, -w[0]));
                        accumulate(g, k, scale(gp, -w[1]));
                        accumulate(g, l, scale(gp, -w[2]));
                    }
                }
                PairKind::EdgeEdge => {
                    stats.edge_edge += 1;
                    let (a0, a1, b0, b1) = (load(x, i), load(x, j), load(x, k), load(x, l));
                    let [ea, eb] = pair.elements.map(|e| self.edge_len2[e as usize]);
                    let (c, dcu, dcw) = cross_norm2(sub(a1, a0), sub(b1, b0));
                    let (m, dm) = mollifier(c, MOLLIFIER_REL * ea * eb);
                    energy += kappa * m * b;
                    if let Some(g) = g.as_deref_mut() {
                        let (_, s, tt, r) = edge_edge(a0, a1, b0, b1);
                        let gr = scale(r, kappa * m * db / (dhat * pair.distance));
                        let gm = kappa * b * dm;
                        accumulate(g, i, sub(scale(gr, 1.0 - s), scale(dcu, gm)));
                        accumulate(g, j, add3(scale(gr, s), scale(dcu, gm)));
                        accumulate(g, k, sub(scale(gr, tt - 1.0), scale(dcw, gm)));
                        accumulate(g, l, add3(scale(gr, -tt), scale(dcw, gm)));
                    }
                }
            }
        }
        stats.energy = energy;
        self.stats = stats;
        energy
    }

    /// Contact energy at `x`, with its gradient ADDED into `g` (so it composes with the elastic
    /// gradient). Exactly 0 (and g untouched) when no non-excluded pair is closer than dhat;
    /// +inf or NaN at contact; NaN if `x` has the wrong length or a non-finite coordinate.
    pub fn energy_grad(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
        if g.len() != x.len() {
            return f64::NAN;
        }
        self.evaluate(x, Some(g))
    }

    /// Contact energy at `x` (see [`Contact::energy_grad`]).
    pub fn energy(&mut self, x: &[f64]) -> f64 {
        self.evaluate(x, None)
    }

    /// Smallest distance between non-excluded elements at `x` among those closer than
    /// `range` (mesh units); infinity if none, NaN for invalid input. Leaves the pairs found in
    /// [`Contact::pairs`] (does not change [`Contact::stats`]).
    pub fn min_distance(&mut self, x: &[f64], range: f64) -> f64 {
        if !self.check_input(x) || !(range > 0.0) {
            return f64::NAN;
        }
        self.scan(x, range);
        self.pairs
            .iter()
            .map(|p| p.distance)
            .fold(f64::INFINITY, f64::min)
    }

    /// Add the positive semidefinite Gauss-Newton approximation of the contact Hessian's
    /// diagonal vertex blocks at `x` into `h` (a preconditioner for the Newton solver: the
    /// off-diagonal blocks couple non-neighbouring vertices, which the Hessian pattern lacks).
    /// Per pair, w grad_u d grad_u d^T with w = kappa m b''(d/dhat)/dhat^2 >= 0.
    pub fn add_hessian_diagonal(&mut self, x: &[f64], h: &mut SparseSym) {
        if !self.check_input(x) || h.n != x.len() {
            return;
        }
        self.evaluate(x, None);
        let (kappa, dhat) = (self.opts.kappa, self.dhat);
        for pair in &self.pairs {
            let [i, j, k, l] = pair.vertices;
            let d = pair.distance;
            let (_, _, d2b) = barrier(d / dhat);
            let mut wgt = kappa * d2b / (dhat * dhat);
            let grads: [[f64; 3]; 4] = match pair.kind {
                PairKind::PointTriangle => {
                    let (_, w, r) =
                        point_triangle(load(x, i), [load(x, j), load(x, k), load(x, l)]);
                    let u = scale(r, 1.0 / d);
                    [u, scale(u, -w[0]), scale(u, -w[1]), scale(u, -w[2])]
                }
                PairKind::EdgeEdge => {
                    let (a0, a1, b0, b1) = (load(x, i), load(x, j), load(x, k), load(x, l));
                    let [ea, eb] = pair.elements.map(|e| self.edge_len2[e as usize]);
                    let (c, _, _) = cross_norm2(sub(a1, a0), sub(b1, b0));
                    wgt *= mollifier(c, MOLLIFIER_REL * ea * eb).0;
                    let (_, s, t, r) = edge_edge(a0, a1, b0, b1);
                    let u = scale(r, 1.0 / d);
                    [
                        scale(u, 1.0 - s),
                        scale(u, s),
                        scale(u, t - 1.0),
                        scale(u, -t),
                    ]
                }
            };
            if !(wgt.is_finite() && wgt > 0.0) {
                continue;
            }
            for (v, gv) in pair.vertices.iter().zip(grads) {
                let m: [[f64; 3]; 3] =
                    std::array::from_fn(|r| std::array::from_fn(|c| wgt * gv[r] * gv[c]));
                h.add_block(*v, *v, m);
            }
        }
    }

    /// The largest step alpha in [0, 1] along `d` from `x` that the conservative collision
    /// check certifies: no non-excluded pair's distance falls below `min_gap_fraction` of its
    /// value at `x` anywhere on [x, x + alpha d], and no vertex moves farther than
    /// `max_sweep_over_a` a. 0 for invalid input or a pair already at distance 0.
    ///
    /// Pairs are taken from the Verlet list when every vertex stays within skin/2 of the list's
    /// reference along the whole step (pairs not in the list then stay farther than dhat);
    /// otherwise the list is rebuilt at `x`, with a skin of twice the step (times 1.05) if no
    /// vertex moves more than [`MAX_STEP_SKIN_OVER_A`] a, and if the step still leaves the
    /// list's reach the pairs come from a grid of the boxes swept by the step.
    pub fn max_safe_step(&mut self, x: &[f64], d: &[f64]) -> f64 {
        if !self.check_input(x) || d.len() != x.len() || d.iter().any(|c| !c.is_finite()) {
            return 0.0;
        }
        let dmax = d
            .chunks_exact(3)
            .map(|v| dot([v[0], v[1], v[2]], [v[0], v[1], v[2]]))
            .fold(0.0, f64::max)
            .sqrt();
        if dmax == 0.0 {
            return 1.0;
        }
        let cap = (self.opts.max_sweep_over_a * self.a / dmax).min(1.0);
        let eta = self.opts.min_gap_fraction;
        let mut end = std::mem::take(&mut self.scratch);
        end.clear();
        end.extend(x.iter().zip(d).map(|(p, q)| p + cap * q));
        if !(self.list_valid(x) && self.list_valid(&end)) {
            // Rebuild at x with a skin that covers the whole step when it is moderate (then the
            // trial points along it evaluate from the same list), else the default one.
            let reach = cap * dmax;
            let skin = self.opts.skin_over_a * self.a;
            let skin = if reach <= MAX_STEP_SKIN_OVER_A * self.a {
                skin.max(2.0 * STEP_SKIN_MARGIN * reach)
            } else {
                skin
            };
            self.build_list(x, skin);
        }
        let use_list = self.list_valid(&end);
        self.scratch = end;
        let mut alpha: f64 = 1.0;
        if use_list {
            for pair in &self.list {
                alpha = alpha.min(self.pair_step(pair.kind, pair.vertices, x, d, cap, eta));
                if alpha == 0.0 {
                    break;
                }
            }
            return alpha * cap;
        }
        self.swept_checks += 1;
        self.swept_step(x, d, cap, eta) * cap
    }

    /// The largest fraction alpha in [0, 1] of the straight move from `x` to `x + d` that the
    /// collision check certifies, for moves of any length: the move is cut into equal parts
    /// that each move no vertex farther than `max_sweep_over_a` a and checked part after
    /// part with [`Contact::max_safe_step`]. 1 when the whole move is certified (then
    /// `x + d` itself is safe: the parts lie on the same segment). 0 for invalid input.
    ///
    /// Unlike [`Contact::max_safe_step`], whose locality cap shortens long steps even far
    /// from any contact, this is 1 for every move that brings no pair closer than
    /// `min_gap_fraction` of its gap: a pathway's predictor and a line search's long trial
    /// steps are left untouched while nothing is near contact.
    pub fn max_safe_fraction(&mut self, x: &[f64], d: &[f64]) -> f64 {
        if !self.check_input(x) || d.len() != x.len() || d.iter().any(|c| !c.is_finite()) {
            return 0.0;
        }
        let dmax = d
            .chunks_exact(3)
            .map(|v| dot([v[0], v[1], v[2]], [v[0], v[1], v[2]]))
            .fold(0.0, f64::max)
            .sqrt();
        let reach = 0.99 * self.opts.max_sweep_over_a * self.a;
        if dmax <= reach {
            return self.max_safe_step(x, d);
        }
        let parts = (dmax / reach).ceil().min(1e6) as usize;
        let part: Vec<f64> = d.iter().map(|c| c / parts as f64).collect();
        let mut y = x.to_vec();
        for k in 0..parts {
            let alpha = self.max_safe_step(&y, &part);
            if alpha < 1.0 {
                return (k as f64 + alpha) / parts as f64;
            }
            for (yi, pi) in y.iter_mut().zip(&part) {
                *yi += pi;
            }
        }
        1.0
    }

    /// Conservative advancement of one pair along x + s cap d, s in [0, 1].
    #[inline]
    fn pair_step(
        &self,
        kind: PairKind,
        v: [u32; 4],
        x: &[f64],
        d: &[f64],
        cap: f64,
        eta: f64,
    ) -> f64 {
        let p: [[f64; 3]; 4] = v.map(|i| load(x, i));
        let dp: [[f64; 3]; 4] = v.map(|i| scale(load(d, i), cap));
        let at = |s: f64| -> [[f64; 3]; 4] { std::array::from_fn(|m| add3(p[m], scale(dp[m], s))) };
        match kind {
            PairKind::PointTriangle => {
                // Largest relative displacement of the point and a triangle vertex.
                let lip = (1..4).map(|m| dist(dp[0], dp[m])).fold(0.0, f64::max);
                let d0 = point_triangle(p[0], [p[1], p[2], p[3]]).0.sqrt();
                advance(d0, lip, eta, |s| {
                    let q = at(s);
                    point_triangle(q[0], [q[1], q[2], q[3]]).0.sqrt()
                })
            }
            PairKind::EdgeEdge => {
                let mut lip: f64 = 0.0;
                for a in 0..2 {
                    for b in 2..4 {
                        lip = lip.max(dist(dp[a], dp[b]));
                    }
                }
                let d0 = edge_edge(p[0], p[1], p[2], p[3]).0.sqrt();
                advance(d0, lip, eta, |s| {
                    let q = at(s);
                    edge_edge(q[0], q[1], q[2], q[3]).0.sqrt()
                })
            }
        }
    }

    /// [`Contact::max_safe_step`] for long steps: candidate pairs from the boxes swept over
    /// [x, x + cap d], inflated by dhat/2 each (a pair whose swept boxes are farther apart stays
    /// farther than dhat). Returns s in [0, 1] (in units of the capped step).
    fn swept_step(&mut self, x: &[f64], d: &[f64], cap: f64, eta: f64) -> f64 {
        let h = self.cell_size(self.dhat);
        let pad = 0.5 * self.dhat;
        let mut swept = std::mem::take(&mut self.swept);
        swept.clear();
        swept.extend((0..self.n_vertices as u32).map(|v| {
            let p = load(x, v);
            bounding_box([p, add3(p, scale(load(d, v), cap))], pad)
        }));
        let union = |vs: &[u32]| {
            let mut b = swept[vs[0] as usize];
            for &v in &vs[1..] {
                let o = &swept[v as usize];
                for k in 0..3 {
                    b[0][k] = b[0][k].min(o[0][k]);
                    b[1][k] = b[1][k].max(o[1][k]);
                }
            }
            b
        };
        let mut alpha: f64 = 1.0;
        let mut fg = std::mem::take(&mut self.face_grid);
        fg.boxes.clear();
        fg.boxes.extend(self.faces.iter().map(|f| union(f)));
        fg.build(h);
        for v in 0..self.n_vertices as u32 {
            fg.for_each_overlap(&swept[v as usize], |f| {
                let fv = self.faces[f as usize];
                if !self.excluded_pt(v, fv) {
                    let verts = [v, fv[0], fv[1], fv[2]];
                    alpha =
                        alpha.min(self.pair_step(PairKind::PointTriangle, verts, x, d, cap, eta));
                }
            });
        }
        self.face_grid = fg;
        if self.opts.edge_edge {
            let mut eg = std::mem::take(&mut self.edge_grid);
            eg.boxes.clear();
            eg.boxes.extend(self.edges.iter().map(|e| union(e)));
            eg.build(h);
            for (i, &e) in self.edges.iter().enumerate() {
                eg.for_each_overlap_after(&eg.boxes[i], Some(i as u32), |j| {
                    let o = self.edges[j as usize];
                    if !self.excluded_ee(e, o) {
                        let verts = [e[0], e[1], o[0], o[1]];
                        alpha =
                            alpha.min(self.pair_step(PairKind::EdgeEdge, verts, x, d, cap, eta));
                    }
                });
            }
            self.edge_grid = eg;
        }
        self.swept = swept;
        alpha
    }
}

/// Vertex marks for O(1) exclusion tests: the ring of the current query is stamped with a
/// generation number, so no clearing is needed between queries.
#[derive(Clone, Debug, Default)]
struct Marks {
    stamp: Vec<u32>,
    generation: u32,
}

impl Marks {
    /// Start a new query (clears all marks).
    #[inline(always)]
    fn begin(&mut self, n: usize) {
        if self.stamp.len() != n {
            self.stamp = vec![0; n];
            self.generation = 0;
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.fill(0);
            self.generation = 1;
        }
    }

    #[inline(always)]
    fn mark(&mut self, vs: &[u32]) {
        for &v in vs {
            self.stamp[v as usize] = self.generation;
        }
    }

    #[inline(always)]
    fn has(&self, v: u32) -> bool {
        self.stamp[v as usize] == self.generation
    }
}

#[inline(always)]
fn add3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    crate::mesh::add(a, b)
}

/// Conservative advancement of one pair along s in [0, 1]: `d0` is its distance at s = 0, `lip`
/// a bound on |d(s) - d(s')| / |s - s'|, `dist_at(s)` its distance at s. Returns the largest s
/// found (1 if the whole interval is safe) such that d stays >= eta d0 on [0, s].
fn advance(d0: f64, lip: f64, eta: f64, mut dist_at: impl FnMut(f64) -> f64) -> f64 {
    if !(d0 > 0.0) {
        return 0.0;
    }
    if !(lip > 0.0) {
        return 1.0;
    }
    let target = eta * d0;
    let (mut s, mut d) = (0.0, d0);
    for _ in 0..MAX_ADVANCE {
        let ds = (d - target) / lip;
        if s + ds >= 1.0 {
            return 1.0;
        }
        s += ds;
        d = dist_at(s);
        if !(d - target > 1e-2 * (d0 - target)) {
            break;
        }
    }
    s
}

/// Vertices within `k` edges of each vertex (itself included), sorted, in CSR form.
fn rings(nv: usize, edges: &[[u32; 2]], k: usize) -> (Vec<u32>, Vec<u32>) {
    let mut deg = vec![0u32; nv + 1];
    for e in edges {
        deg[e[0] as usize + 1] += 1;
        deg[e[1] as usize + 1] += 1;
    }
    for v in 0..nv {
        deg[v + 1] += deg[v];
    }
    let mut fill = deg.clone();
    let mut adj = vec![0u32; deg[nv] as usize];
    for e in edges {
        for (a, b) in [(e[0], e[1]), (e[1], e[0])] {
            adj[fill[a as usize] as usize] = b;
            fill[a as usize] += 1;
        }
    }
    let mut ptr = Vec::with_capacity(nv + 1);
    let mut ring = Vec::new();
    ptr.push(0u32);
    let mut mark = vec![usize::MAX; nv];
    let mut frontier = Vec::new();
    let mut next = Vec::new();
    for v in 0..nv {
        let start = ring.len();
        ring.push(v as u32);
        mark[v] = v;
        frontier.clear();
        frontier.push(v as u32);
        for _ in 0..k {
            next.clear();
            for &u in &frontier {
                for &w in &adj[deg[u as usize] as usize..deg[u as usize + 1] as usize] {
                    if mark[w as usize] != v {
                        mark[w as usize] = v;
                        next.push(w);
                        ring.push(w);
                    }
                }
            }
            std::mem::swap(&mut frontier, &mut next);
        }
        ring[start..].sort_unstable();
        ptr.push(ring.len() as u32);
    }
    (ptr, ring)
}

/// An objective plus the contact term, with the collision check built into the evaluation: a
/// point that cannot be reached from the previous finite evaluation by a step that
/// [`Contact::max_safe_fraction`] certifies is reported as +inf (NaN gradient), which the
/// line searches of [`crate::solve::cg_descent`] and [`crate::solve::lbfgs`] treat as outside
/// the domain (they shrink the step). Every point with a finite value is thus joined to the
/// first by a chain of certified straight steps, so a minimization from an intersection-free
/// shape cannot pass non-excluded elements through each other.
pub struct Guarded<'c, O> {
    /// The wrapped objective (e.g. elastic energy plus a volume penalty).
    pub inner: O,
    contact: &'c mut Contact,
    anchor: Vec<f64>,
    has_anchor: bool,
    step: Vec<f64>,
    /// Trial points rejected by the collision check.
    pub rejected: usize,
}

impl<'c, O: Objective> Guarded<'c, O> {
    /// Wrap `inner` with `contact`.
    pub fn new(inner: O, contact: &'c mut Contact) -> Self {
        Guarded {
            inner,
            contact,
            anchor: Vec::new(),
            has_anchor: false,
            step: Vec::new(),
            rejected: 0,
        }
    }

    /// Forget the previous point (call after changing x outside the solver, e.g. a jitter).
    pub fn reset(&mut self) {
        self.has_anchor = false;
    }

    /// The contact term.
    pub fn contact(&mut self) -> &mut Contact {
        self.contact
    }
}

impl<O: Objective> Objective for Guarded<'_, O> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn value_grad(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        if self.has_anchor {
            self.step.clear();
            self.step
                .extend(x.iter().zip(&self.anchor).map(|(a, b)| a - b));
            if self.contact.max_safe_fraction(&self.anchor, &self.step) < 1.0 {
                self.rejected += 1;
                grad.fill(f64::NAN);
                return f64::INFINITY;
            }
        }
        let v = self.inner.value_grad(x, grad) + self.contact.energy_grad(x, grad);
        if v.is_finite() {
            self.anchor.clear();
            self.anchor.extend_from_slice(x);
            self.has_anchor = true;
        }
        v
    }
}
