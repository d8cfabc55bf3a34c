//! Quasi-uniform triangulations of the sphere at a requested (R0/a)^2.
//!
//! # Method
//!
//! This is not the paper's marching method (Hartmann 1998, started from a pentagon). It is
//! a relaxed point set triangulated by its convex hull:
//!
//! 1. **Start.** A Fibonacci (golden-angle spiral) lattice of V points on the unit sphere. Each
//!    point is jittered tangentially by up to 0.05 d0 (d0 = the spacing of a triangular lattice
//!    of V points), and the whole set is turned by a uniformly random rotation. Both come from
//!    the seeded [`Rng`].
//! 2. **Repulsion.** 400 gradient steps of the soft potential (rc - r)^2 with cutoff
//!    rc = 2 d0, then 600 steps with rc = 1.1 d0 (nearest neighbours only). The points are
//!    projected back onto the sphere after each step. Pairs come from a Verlet list (a grid
//!    with a skin of rc/4), rebuilt when a point has moved more than half the skin. The long
//!    stage anneals away the spiral's defect lines; the short stage evens out the spacing.
//! 3. **Triangulation.** The spherical Delaunay triangulation, which is the 3D convex hull. It
//!    is built by incremental insertion in Morton (Z-curve) order, with a visibility walk and
//!    Lawson flips. Predicates are exact: coordinates are snapped to a 2^-30 grid, and the sign
//!    is taken from floating point when the error bound allows, from 128-bit integers
//!    otherwise.
//! 4. **Equalizing springs.** 40 steps of edge springs whose rest length is the current mean
//!    edge. After each step the mesh is re-flipped to Delaunay (rebuilt if a triangle turned
//!    over).
//! 5. **Point-defect repair.** Gradient descent cannot anneal two defects away. A vertex with
//!    8 or more neighbours is a vacancy (long edges all round); it is split in two along its
//!    longest edge. A vertex with 4 or fewer is an interstitial; it is removed. Then steps 2
//!    (short stage, 200 steps) and 3-4 are redone, for at most 3 rounds. This changes V by a
//!    few at most and leaves only 5-, 6- and 7-fold vertices.
//! 6. **Vertex count.** V starts at [`vertex_count_for`] (N_f = 16 pi r2 / sqrt 3,
//!    V = N_f / 2 + 2). If the measured (R0/a)^2 misses the request by more than 0.1 %, the
//!    count is corrected once, V - 2 scaled by r2 / r2_measured, and steps 1-5 are rerun from
//!    the same seed.
//! 7. **Check and output.** The final triangulation is checked to be the convex hull:
//!    2V - 4 triangles, all cones positively oriented, every edge locally convex, every point a
//!    vertex. The vertices are then scaled onto radius r0 exactly (p r0 / |p|) and renumbered
//!    along the Morton curve, and the faces are sorted.
//!
//! # Why
//!
//! * **Robustness.** The marching method has to handle colliding fronts and seams. An exact
//!   convex hull has no special cases: the output is always closed, consistently oriented and
//!   convex, so every rest hinge is convex.
//! * **Uniformity.** The edge range is narrower than the paper's: about 0.74..1.25 a against
//!   its 0.58..1.73 a, with an edge-length spread of 4-4.5 %.
//! * **No symmetry.** No icosahedron is used. The spiral start, random rotation and jitter
//!   leave no point group. The exception is the tiniest meshes: at r2 = 5 (72 vertices) the
//!   relaxation finds the nearly icosahedral Thomson-like minimum (12 fives, 60 sixes), as any
//!   good relaxation must. By r2 = 15 (218 vertices: 17 fives, 5 sevens) that is gone.
//! * **Symmetry on request.** [`build_symmetric`] makes the same kind of mesh k-fold symmetric
//!   about z (a wedge of the start and its rotations, kept exact through every step), for the
//!   symmetry-restricted branch of the convergence study. Seed 1, k = 3, from `pollen mesh
//!   --symmetry 3 --r2 R --json`: 6174 / 7749 / 8625 / 15225 vertices at 422.3 / 532.3 / 592.4
//!   / 1044.6 (measured (R0/a)^2 423.8 / 531.8 / 592.0 / 1044.5: the count correction works on
//!   whole orbits, so it can miss by up to 0.35 %), edges 0.78 - 1.23 a, only 5-, 6- and 7-fold
//!   vertices (330 / 7977 / 318 at 592.4).
//!
//! # Conventions
//!
//! * R0 = `r0` is the radius on which every vertex sits (|p| = r0 to rounding; also
//!   [`Mesh::mean_radius`]).
//! * a is the mean edge (chord) length, and the measured (R0/a)^2 is
//!   [`super::MeshStats::r2`].
//! * The rest volume V0 is the polyhedral [`Mesh::volume`]. It lies below 4/3 pi R0^3 by a
//!   fraction of about 0.38 / r2: V0 / (4/3 pi R0^3) = 0.99911, 0.99929, 0.99936 and 0.99964
//!   at the four paper sizes, and 0.975 at r2 = 15.
//!
//! # Measured
//!
//! Seed 1, from `cargo test --lib mesh::sphere -- --include-ignored --nocapture`.
//!
//! | r2 requested | V | E | F | F / (16 pi r2 / sqrt 3) | r2 measured | 5 / 6 / 7 neighbours | edge min / a | edge max / a | build |
//! |---|---|---|---|---|---|---|---|---|---|
//! | 422.3  | 6151  | 18447 | 12298 | 1.0035 | 422.24  | 238 / 5687 / 226  | 0.781 | 1.245 | 0.6-0.9 s |
//! | 532.3  | 7753  | 23253 | 15502 | 1.0035 | 532.52  | 261 / 7243 / 249  | 0.735 | 1.207 | 0.8-1.2 s |
//! | 592.4  | 8626  | 25872 | 17248 | 1.0033 | 592.35  | 282 / 8074 / 270  | 0.744 | 1.245 | 1.0-1.5 s |
//! | 1044.6 | 15223 | 45663 | 30442 | 1.0042 | 1045.25 | 550 / 14135 / 538 | 0.736 | 1.244 | 2.3-2.6 s |
//!
//! Over seeds 1-6 at 592.4 and 1044.6: F / formula is 1.0033-1.0046, edge min / a is
//! 0.73-0.81, edge max / a is 1.21-1.25, and there are never 4-, 8- or 9-fold vertices.
//!
//! **Coordination against the paper.** The paper's mesh at 592.4 has V = 8597, E = 25785,
//! F = 17190, and 1146 / 6314 / 1134 vertices with 5 / 6 / 7 neighbours: 26.5 % defects.
//! This mesh has 6.4 %, lying in grain-boundary scars. As a result, 70-74 % of its vertices
//! are 6-fold with only 6-fold neighbours: large crystalline patches. The paper chose its
//! pentagon start precisely to avoid "patches consisting of predominantly
//! hexagonally-coordinated vertices", so on this point the mesh does not reproduce the
//! paper. The two goals pull against each other here. Less annealing gives more defects, but
//! also a wider edge range and a larger F excess. In trials, 15-20 % defects came with
//! F / formula = 1.008-1.011.
//!
//! **Mesh size.** At a fixed face count, any real mesh has a mean edge longer than the
//! equilateral one; here the excess comes mostly from the triangles around 5s and 7s. So F at
//! the requested (R0/a)^2 sits 0.3-0.4 % above 16 pi r2 / sqrt 3, which is the size of the
//! step-6 correction. Coarse meshes go the other way, because chords are shorter than arcs:
//! F = 140 against the formula's 145 at r2 = 5, and 432 against 435 at r2 = 15. The paper's
//! counts fit its formula to 0.02 %.
//!
//! **Build times.** Single-threaded, optimized dev profile, on a shared 2-core machine. That
//! makes them noisy: the table gives the range over three runs. All four paper sizes need
//! the step-6 rebuild, so each is built twice; one pass at 1044.6 takes about 1.2 s. Time
//! grows linearly with V. Meshes up to r2 = 60 build in under 0.05 s. Threads did not seem
//! worth it.
//!
//! **Determinism.** There are no hash maps and no threads, so the same seed gives the same
//! bytes on the same platform. Only `sin`, `cos` and `sqrt` come from the platform's libm.

use super::symmetry::{turn, turns};
use super::{add, dot, norm, scale, sub, Mesh};
use crate::error::{Error, Result};
use crate::rng::Rng;
use std::f64::consts::PI;

/// Smallest accepted (R0/a)^2 (about 72 vertices).
pub const MIN_R2: f64 = 5.0;
/// Largest accepted (R0/a)^2 (about 1.45 million vertices, a few minutes).
pub const MAX_R2: f64 = 1.0e5;

/// Relative miss of the measured (R0/a)^2 above which the vertex count is corrected once.
const R2_TOLERANCE: f64 = 1e-3;

/// Tangential jitter of the Fibonacci start, in units of the lattice spacing d0.
const JITTER: f64 = 0.05;
/// First repulsion stage: iterations and cutoff (units of d0).
const LONG_ITERS: usize = 400;
const LONG_RC: f64 = 2.0;
/// Second repulsion stage: iterations and cutoff (units of d0).
const SHORT_ITERS: usize = 600;
const SHORT_RC: f64 = 1.1;
/// Equalizing spring steps on the triangulation.
const SPRING_ITERS: usize = 40;
/// Rounds of point-defect repair, and the short-range repulsion steps after each.
const FIX_ROUNDS: usize = 3;
const FIX_ITERS: usize = 200;
/// Largest rotational symmetry order of [`build_symmetric`]. From k = 4 on, the orbit nearest
/// a pole is a regular k-gon, cocircular, so its Delaunay triangulation is degenerate and breaks
/// the symmetry; it would need a vertex on the axis (k-fold coordinated), not implemented.
pub const MAX_SYMMETRY: u32 = 3;

/// The vertex count for a requested (R0/a)^2 = `r2` (dimensionless): the paper's face count
/// of a near-equilateral mesh, N_f = 16 pi r2 / sqrt(3), and V = N_f / 2 + 2 (Euler).
/// This is the count [`build`] starts from; it may correct it once (see the module docs).
/// For r2 = 592.4 this gives 8598 (the paper's mesh has 8597).
pub fn vertex_count_for(r2: f64) -> usize {
    let nf = 16.0 * PI * r2 / 3f64.sqrt();
    if !nf.is_finite() {
        return 4;
    }
    (nf / 2.0).round().max(2.0) as usize + 2
}

/// Build a quasi-uniform triangulated sphere of radius `r0` (mesh units) whose mean edge
/// length a gives (R0/a)^2 close to `r2`.
///
/// Every vertex lies on the sphere |p| = r0 (to rounding), centred at the origin. Faces are
/// counter-clockwise seen from outside, so `(b - a) x (c - a)` points outward. The mesh is the
/// convex hull of its vertices: closed, manifold, V - E + F = 2, with no region labels. The
/// output is deterministic for a given `seed`.
///
/// Errors: [`Error::Parameter`] if `r2` is not finite or outside [[`MIN_R2`], [`MAX_R2`]], or if
/// `r0` is not finite and positive. [`Error::Numerical`] if the triangulation check fails,
/// which should never happen.
pub fn build(r2: f64, r0: f64, seed: u64) -> Result<Mesh> {
    build_symmetric(r2, r0, seed, 1)
}

/// [`build`] with a k-fold rotational symmetry about the z axis: the relaxed point set is made
/// of orbits of k points (a point and its rotations by multiples of 2 pi / k), kept exact
/// after every relaxation step, and the point-defect repair splits or removes whole orbits.
/// The Delaunay triangulation of a symmetric point set in general position is symmetric; this is
/// checked, and [`super::symmetry::Rotation::detect`] finds the vertex map of the output. The
/// apertures of [`crate::aperture`] (n colpi or pores spaced by 2 pi / n in azimuth) have the
/// same symmetry when k divides n, so the labelled rest shape is then C_k symmetric too.
/// `k = 1` is [`build`] exactly (same bytes). Near the axis an orbit is a small k-gon; no vertex
/// lies on the axis (which is why k is at most [`MAX_SYMMETRY`] = 3).
///
/// Errors: as [`build`], and [`Error::Parameter`] if k is 0 or above [`MAX_SYMMETRY`];
/// [`Error::Numerical`] if the triangulation came out not symmetric (a near-degenerate quad
/// decided differently in two images; another seed avoids it).
pub fn build_symmetric(r2: f64, r0: f64, seed: u64, k: u32) -> Result<Mesh> {
    if k == 0 || k > MAX_SYMMETRY {
        return Err(Error::param(
            "symmetry",
            k as f64,
            format!(
                "the rotational symmetry order must be an integer in 1..={MAX_SYMMETRY} (from 4 \
                 on the polar orbit is degenerate: it needs a vertex on the axis, not implemented)"
            ),
        ));
    }
    if !r2.is_finite() || r2 < MIN_R2 {
        return Err(Error::param(
            "r2",
            r2,
            format!("(R0/a)^2 must be a finite number >= {MIN_R2}"),
        ));
    }
    if r2 > MAX_R2 {
        return Err(Error::param(
            "r2",
            r2,
            format!("(R0/a)^2 above {MAX_R2} would need more than 1.45 million vertices"),
        ));
    }
    if !r0.is_finite() || r0 <= 0.0 {
        return Err(Error::param(
            "r0",
            r0,
            "the sphere radius must be finite and > 0",
        ));
    }
    let n0 = vertex_count_for(r2);
    let (mut pts, mut tri) = relaxed_sphere(n0, seed, k as usize)?;
    let measured = unit_r2(&pts, &tri);
    if (measured / r2 - 1.0).abs() > R2_TOLERANCE {
        let n1 = (((n0 - 2) as f64 * r2 / measured).round() as usize).max(4) + 2;
        if n1 != n0 {
            (pts, tri) = relaxed_sphere(n1, seed, k as usize)?;
        }
    }
    Ok(assemble(&pts, &tri, r0))
}

/// The relaxed points on the unit sphere and their Delaunay triangulation. With `k > 1` the
/// points are orbits of the k-fold rotation about z (index o k + j is the rep of orbit o turned
/// by j 2 pi / k), kept symmetric throughout.
fn relaxed_sphere(n: usize, seed: u64, k: usize) -> Result<(Vec<[f64; 3]>, Triangulation)> {
    let mut rng = Rng::new(seed);
    let start = fibonacci_start(n, JITTER, &mut rng);
    let mut pts: Vec<[f64; 3]> = if k == 1 {
        // Memory order along a space-filling curve: neighbours in space are neighbours in memory.
        let mut keyed: Vec<(u64, u32)> = (0..n).map(|i| (morton(start[i]), i as u32)).collect();
        keyed.sort_unstable();
        keyed.iter().map(|&(_, i)| start[i as usize]).collect()
    } else {
        // One wedge of azimuths [0, 2 pi / k) of the start, and its rotations.
        let wedge = 2.0 * PI / k as f64;
        let reps: Vec<[f64; 3]> = start
            .into_iter()
            .filter(|p| p[1].atan2(p[0]).rem_euclid(2.0 * PI) < wedge)
            .collect();
        orbits(&reps, k)
    };
    let d0 = lattice_spacing(pts.len());
    repulse(&mut pts, LONG_RC * d0, LONG_ITERS, k);
    repulse(&mut pts, SHORT_RC * d0, SHORT_ITERS, k);
    let mut tri = springs(&mut pts, k)?;
    for _ in 0..FIX_ROUNDS {
        let changed = if k == 1 {
            fix_point_defects(&mut pts, &tri)
        } else {
            check_symmetric(&tri, k)?;
            fix_point_defect_orbits(&mut pts, &tri, k)
        };
        if !changed {
            break;
        }
        let rc = SHORT_RC * lattice_spacing(pts.len());
        repulse(&mut pts, rc, FIX_ITERS, k);
        tri = springs(&mut pts, k)?;
    }
    tri.validate(&snap_all(&pts))?;
    if k > 1 {
        check_symmetric(&tri, k)?;
    }
    Ok((pts, tri))
}

/// The orbits of `reps` under the k-fold rotation, in the layout of [`relaxed_sphere`].
fn orbits(reps: &[[f64; 3]], k: usize) -> Vec<[f64; 3]> {
    let t = turns(k);
    reps.iter()
        .flat_map(|&p| t.iter().map(move |&cs| turn(p, cs)))
        .collect()
}

/// Make the orbits exact again: each orbit's rep becomes the normalized mean of its k points
/// turned back, and the others its rotations. A no-op for k = 1.
fn symmetrize(pts: &mut [[f64; 3]], k: usize) {
    if k == 1 {
        return;
    }
    let t = turns(k);
    for orbit in pts.chunks_mut(k) {
        let mut a = [0.0; 3];
        for (p, &(c, s)) in orbit.iter().zip(&t) {
            a = add(a, turn(*p, (c, -s)));
        }
        let a = normalize(a);
        for (p, &cs) in orbit.iter_mut().zip(&t) {
            *p = turn(a, cs);
        }
    }
}

/// Check that the triangulation of orbit-ordered points is invariant under the rotation
/// (vertex o k + j -> o k + (j + 1) mod k).
fn check_symmetric(tri: &Triangulation, k: usize) -> Result<()> {
    let canon = |f: [u32; 3]| {
        let m = (0..3).min_by_key(|&i| f[i]).unwrap_or(0);
        [f[m], f[(m + 1) % 3], f[(m + 2) % 3]]
    };
    let mut all: Vec<[u32; 3]> = tri.tri.iter().map(|&f| canon(f)).collect();
    all.sort_unstable();
    let k = k as u32;
    let image = |v: u32| v / k * k + (v % k + 1) % k;
    for f in &all {
        let g = canon(f.map(image));
        if all.binary_search(&g).is_err() {
            return Err(Error::Numerical(format!(
                "symmetric sphere: the triangulation is not {k}-fold symmetric (triangle \
                 {f:?} has no rotated image; a near-degenerate quad was decided differently in \
                 two copies: try another mesh seed)"
            )));
        }
    }
    Ok(())
}

/// [`fix_point_defects`] on whole orbits of a symmetric triangulation: an orbit whose rep has
/// 8 or more neighbours is split into two orbits, one with 4 or fewer is removed.
fn fix_point_defect_orbits(pts: &mut Vec<[f64; 3]>, tri: &Triangulation, k: usize) -> bool {
    let n = pts.len();
    let (degree, far) = degrees(pts, tri);
    let mut reps = Vec::with_capacity(n / k + 8);
    let mut changed = false;
    for v in (0..n).step_by(k) {
        if degree[v] >= 8 {
            let (p, q) = split(pts, v, far[v]);
            reps.push(p);
            reps.push(q);
            changed = true;
        } else if degree[v] <= 4 {
            changed = true;
        } else {
            reps.push(pts[v]);
        }
    }
    *pts = orbits(&reps, k);
    changed
}

/// Delaunay triangulation, then equalizing spring steps re-flipped to Delaunay after each.
fn springs(pts: &mut [[f64; 3]], k: usize) -> Result<Triangulation> {
    let mut tri = Triangulation::delaunay(pts)?;
    for _ in 0..SPRING_ITERS {
        spring_step(pts, &tri);
        symmetrize(pts, k);
        tri.update(pts)?;
    }
    Ok(tri)
}

/// Repair the point defects that gradient descent cannot anneal away: a vertex with 8 or more
/// neighbours sits in a vacancy (a hole with long edges all round) and is split in two along
/// its longest edge; a vertex with 4 or fewer is squeezed in (an interstitial) and is removed.
/// Returns whether anything changed (the vertex count may change by a few).
fn fix_point_defects(pts: &mut Vec<[f64; 3]>, tri: &Triangulation) -> bool {
    let n = pts.len();
    let (degree, far) = degrees(pts, tri);
    let mut extra = Vec::new();
    for v in 0..n {
        if degree[v] >= 8 {
            let (p, q) = split(pts, v, far[v]);
            pts[v] = p;
            extra.push(q);
        }
    }
    let before = pts.len();
    let mut v = 0;
    pts.retain(|_| {
        v += 1;
        degree[v - 1] > 4
    });
    let changed = !extra.is_empty() || pts.len() != before;
    pts.extend(extra);
    changed
}

/// Coordination of every point, and its longest edge (length, other end).
fn degrees(pts: &[[f64; 3]], tri: &Triangulation) -> (Vec<usize>, Vec<(f64, u32)>) {
    let n = pts.len();
    let mut degree = vec![0usize; n];
    let mut far = vec![(0.0f64, 0u32); n];
    for [a, b] in tri.edges() {
        let l = norm(sub(pts[a as usize], pts[b as usize]));
        for (v, w) in [(a, b), (b, a)] {
            degree[v as usize] += 1;
            if l > far[v as usize].0 {
                far[v as usize] = (l, w);
            }
        }
    }
    (degree, far)
}

/// The two points a vacancy at `v` is split into: a quarter of its longest edge `(l, w)` each
/// way along the edge's tangent direction (the first moved away from w, the second towards it).
fn split(pts: &[[f64; 3]], v: usize, (l, w): (f64, u32)) -> ([f64; 3], [f64; 3]) {
    let d = sub(pts[w as usize], pts[v]);
    let e = scale(normalize(sub(d, scale(pts[v], dot(d, pts[v])))), 0.25 * l);
    (normalize(sub(pts[v], e)), normalize(add(pts[v], e)))
}

/// (R0/a)^2 of a triangulation of points on the unit sphere.
fn unit_r2(pts: &[[f64; 3]], tri: &Triangulation) -> f64 {
    let edges = tri.edges();
    let mean = edges
        .iter()
        .map(|e| norm(sub(pts[e[0] as usize], pts[e[1] as usize])))
        .sum::<f64>()
        / edges.len() as f64;
    1.0 / (mean * mean)
}

/// Spacing of a triangular lattice with `n` points on the unit sphere.
fn lattice_spacing(n: usize) -> f64 {
    (8.0 * PI / (3f64.sqrt() * n as f64)).sqrt()
}

fn normalize(p: [f64; 3]) -> [f64; 3] {
    scale(p, 1.0 / norm(p))
}

/// Fibonacci lattice of `n` points, jittered tangentially and turned by a random rotation.
fn fibonacci_start(n: usize, jitter: f64, rng: &mut Rng) -> Vec<[f64; 3]> {
    let golden = PI * (3.0 - 5f64.sqrt());
    let amp = jitter * lattice_spacing(n);
    let rot = random_rotation(rng);
    (0..n)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            let p = [r * phi.cos(), r * phi.sin(), z];
            let j = [
                amp * rng.range(-1.0, 1.0),
                amp * rng.range(-1.0, 1.0),
                amp * rng.range(-1.0, 1.0),
            ];
            let p = normalize(add(p, sub(j, scale(p, dot(j, p)))));
            mat_vec(&rot, p)
        })
        .collect()
}

/// Uniformly distributed rotation matrix (from a normalized Gaussian quaternion).
fn random_rotation(rng: &mut Rng) -> [[f64; 3]; 3] {
    let mut q = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
    let l = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if l.is_nan() || l < 1e-12 {
        q = [1.0, 0.0, 0.0, 0.0];
    } else {
        for x in &mut q {
            *x /= l;
        }
    }
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn mat_vec(m: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    [dot(m[0], p), dot(m[1], p), dot(m[2], p)]
}

/// Bucket grid over the cube [-1, 1]^3: a counting sort of points into cells of side >= `h`.
struct Grid {
    m: usize,
    inv_h: f64,
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    fn new(pts: &[[f64; 3]], h: f64) -> Grid {
        let m = ((2.0 / h).floor() as usize).clamp(1, 256);
        let mut g = Grid {
            m,
            inv_h: m as f64 / 2.0,
            start: vec![0; m * m * m + 1],
            items: vec![0; pts.len()],
        };
        let cells: Vec<usize> = pts.iter().map(|&p| g.cell_of(p)).collect();
        for &c in &cells {
            g.start[c + 1] += 1;
        }
        for c in 0..m * m * m {
            g.start[c + 1] += g.start[c];
        }
        let mut fill = g.start.clone();
        for (i, &c) in cells.iter().enumerate() {
            g.items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        g
    }

    fn coord(&self, x: f64) -> usize {
        (((x + 1.0) * self.inv_h).floor().max(0.0) as usize).min(self.m - 1)
    }

    fn cell_of(&self, p: [f64; 3]) -> usize {
        (self.coord(p[0]) * self.m + self.coord(p[1])) * self.m + self.coord(p[2])
    }

    /// Call `f(j)` for every point in the 27 cells around `p`.
    fn for_near(&self, p: [f64; 3], mut f: impl FnMut(usize)) {
        let c = [self.coord(p[0]), self.coord(p[1]), self.coord(p[2])];
        let lo = c.map(|x| x.saturating_sub(1));
        let hi = c.map(|x| (x + 1).min(self.m - 1));
        for x in lo[0]..=hi[0] {
            for y in lo[1]..=hi[1] {
                let base = (x * self.m + y) * self.m;
                let s = self.start[base + lo[2]] as usize;
                let e = self.start[base + hi[2] + 1] as usize;
                for &j in &self.items[s..e] {
                    f(j as usize);
                }
            }
        }
    }
}

/// Soft short-range repulsion: harmonic overlap (rc - r)^2 / 2 of disks of diameter `rc`.
/// The points stay on the unit sphere. Pairs come from a Verlet list with a skin of rc / 4,
/// rebuilt on a grid whenever some point has moved by more than half the skin since the last
/// build.
fn repulse(pts: &mut [[f64; 3]], rc: f64, iters: usize, k: usize) {
    let eta = 0.15;
    let skin = 0.25 * rc;
    let reach = rc + skin;
    let mut force = vec![[0.0; 3]; pts.len()];
    let mut pairs: Vec<[u32; 2]> = Vec::new();
    let mut anchor: Vec<[f64; 3]> = Vec::new();
    for it in 0..iters {
        let stale = it == 0
            || pts
                .iter()
                .zip(&anchor)
                .any(|(p, q)| dot(sub(*p, *q), sub(*p, *q)) > 0.25 * skin * skin);
        if stale {
            let grid = Grid::new(pts, reach);
            pairs.clear();
            for (i, &p) in pts.iter().enumerate() {
                grid.for_near(p, |j| {
                    let d = sub(p, pts[j]);
                    if j > i && dot(d, d) < reach * reach {
                        pairs.push([i as u32, j as u32]);
                    }
                });
            }
            anchor = pts.to_vec();
        }
        force.fill([0.0; 3]);
        for &[i, j] in &pairs {
            let (i, j) = (i as usize, j as usize);
            let d = sub(pts[i], pts[j]);
            let r2 = dot(d, d);
            if r2 < rc * rc && r2 > 0.0 {
                let r = r2.sqrt();
                let f = scale(d, (rc - r) / (r * rc));
                force[i] = add(force[i], f);
                force[j] = sub(force[j], f);
            }
        }
        for (p, f) in pts.iter_mut().zip(&force) {
            *p = normalize(add(*p, scale(*f, eta * rc)));
        }
        symmetrize(pts, k);
    }
}

/// One explicit step of edge springs whose rest length is the current mean edge length, with
/// the points projected back onto the unit sphere.
fn spring_step(pts: &mut [[f64; 3]], tri: &Triangulation) {
    let eta = 0.15;
    let edges = tri.edges();
    let lens: Vec<f64> = edges
        .iter()
        .map(|e| norm(sub(pts[e[0] as usize], pts[e[1] as usize])))
        .collect();
    let mean = lens.iter().sum::<f64>() / lens.len() as f64;
    let mut force = vec![[0.0; 3]; pts.len()];
    for (e, &l) in edges.iter().zip(&lens) {
        let (a, b) = (e[0] as usize, e[1] as usize);
        let d = scale(sub(pts[a], pts[b]), (mean - l) / (mean * l));
        force[a] = add(force[a], d);
        force[b] = sub(force[b], d);
    }
    for (p, f) in pts.iter_mut().zip(&force) {
        *p = normalize(add(*p, scale(*f, eta * mean)));
    }
}

/// Integer scale of the snapped coordinates used by the exact predicates.
const SNAP: f64 = (1u64 << 30) as f64;

fn snap_all(pts: &[[f64; 3]]) -> Vec<[i64; 3]> {
    pts.iter()
        .map(|p| p.map(|x| (x * SNAP).round() as i64))
        .collect()
}

/// Sign of a . (b x c) for snapped points, exact: floating point decides when its error bound
/// allows, 128-bit integers otherwise (|coordinates| <= 2^31, so no overflow).
fn triple_i(a: [i64; 3], b: [i64; 3], c: [i64; 3]) -> i32 {
    let [a0, a1, a2] = a.map(|x| x as f64);
    let [b0, b1, b2] = b.map(|x| x as f64);
    let [c0, c1, c2] = c.map(|x| x as f64);
    let det = a0 * (b1 * c2 - b2 * c1) + a1 * (b2 * c0 - b0 * c2) + a2 * (b0 * c1 - b1 * c0);
    let perm = a0.abs() * ((b1 * c2).abs() + (b2 * c1).abs())
        + a1.abs() * ((b2 * c0).abs() + (b0 * c2).abs())
        + a2.abs() * ((b0 * c1).abs() + (b1 * c0).abs());
    // The rounding error of `det` is below ~4 ulp of `perm`; 1e-12 is a wide margin.
    if det.abs() > 1e-12 * perm {
        return if det > 0.0 { 1 } else { -1 };
    }
    let [a0, a1, a2] = a.map(|x| x as i128);
    let [b0, b1, b2] = b.map(|x| x as i128);
    let [c0, c1, c2] = c.map(|x| x as i128);
    let det = a0 * (b1 * c2 - b2 * c1) + a1 * (b2 * c0 - b0 * c2) + a2 * (b0 * c1 - b1 * c0);
    det.signum() as i32
}

/// Sign of (b - a) x (c - a) . (d - a), exact: > 0 when d is on the outer side of the plane
/// of the counter-clockwise triangle (a, b, c), i.e. inside its circumcircle on the sphere.
fn orient_i(a: [i64; 3], b: [i64; 3], c: [i64; 3], d: [i64; 3]) -> i32 {
    let s = |x: [i64; 3]| [x[0] - a[0], x[1] - a[1], x[2] - a[2]];
    triple_i(s(d), s(b), s(c))
}

const NONE: u32 = u32::MAX;

/// A triangulation of points on the unit sphere: triangles `tri[t]` counter-clockwise from
/// outside, `nbr[t][k]` the triangle across the edge opposite corner `tri[t][k]`.
struct Triangulation {
    tri: Vec<[u32; 3]>,
    nbr: Vec<[u32; 3]>,
    /// Work stack of (triangle, corner) edges to check.
    stack: Vec<(u32, u8)>,
}

impl Triangulation {
    /// Delaunay triangulation (= convex hull) of points on the unit sphere, by incremental
    /// insertion in Morton order with Lawson flips, on exact predicates.
    fn delaunay(pts: &[[f64; 3]]) -> Result<Triangulation> {
        let n = pts.len();
        if n < 4 {
            return Err(Error::Numerical(format!("{n} points cannot span a sphere")));
        }
        let q = snap_all(pts);
        // Starting tetrahedron: the points nearest the four directions of a regular one.
        let dirs = [
            [1.0, 1.0, 1.0],
            [1.0, -1.0, -1.0],
            [-1.0, 1.0, -1.0],
            [-1.0, -1.0, 1.0],
        ];
        let mut corners = [0usize; 4];
        for (s, d) in corners.iter_mut().zip(dirs) {
            let mut best = (f64::NEG_INFINITY, 0);
            for (i, p) in pts.iter().enumerate() {
                let v = dot(*p, d);
                if v > best.0 {
                    best = (v, i);
                }
            }
            *s = best.1;
        }
        let [a, mut b, mut c, d] = corners;
        if orient_i(q[a], q[b], q[c], q[d]) > 0 {
            std::mem::swap(&mut b, &mut c);
        }
        let faces = [[a, b, c], [a, c, d], [a, d, b], [b, d, c]].map(|f| f.map(|x| x as u32));
        let mut t = Triangulation {
            tri: Vec::with_capacity(2 * n),
            nbr: Vec::with_capacity(2 * n),
            stack: Vec::new(),
        };
        for f in faces {
            if triple_i(q[f[0] as usize], q[f[1] as usize], q[f[2] as usize]) <= 0 {
                return Err(Error::Numerical(
                    "sphere triangulation: the starting tetrahedron does not contain the centre"
                        .into(),
                ));
            }
            t.tri.push(f);
            t.nbr.push([NONE; 3]);
        }
        for i in 0..4 {
            for k in 0..3 {
                let (u, v) = (faces[i][(k + 1) % 3], faces[i][(k + 2) % 3]);
                if let Some(j) = (0..4).find(|&j| {
                    j != i && (0..3).any(|m| faces[j][m] == v && faces[j][(m + 1) % 3] == u)
                }) {
                    t.nbr[i][k] = j as u32;
                }
            }
        }
        let mut order: Vec<(u64, u32)> = (0..n)
            .filter(|i| !corners.contains(i))
            .map(|i| (morton(pts[i]), i as u32))
            .collect();
        order.sort_unstable();
        let mut last = 0usize;
        for &(_, p) in &order {
            let loc = t.locate(&q, q[p as usize], last);
            t.insert(p, loc, &q)?;
            last = loc;
        }
        t.validate(&q)?;
        Ok(t)
    }

    /// A triangle whose cone from the centre contains direction `p`: visibility walk from
    /// `start`, falling back to a scan (the caller's validation catches a miss).
    fn locate(&self, q: &[[i64; 3]], p: [i64; 3], start: usize) -> usize {
        let mut t = start;
        let max_steps = 4 * self.tri.len() + 16;
        'walk: for step in 0..max_steps {
            let v = self.tri[t];
            for kk in 0..3 {
                let k = (kk + step) % 3;
                let (a, b) = (v[(k + 1) % 3] as usize, v[(k + 2) % 3] as usize);
                if triple_i(q[a], q[b], p) < 0 {
                    t = self.nbr[t][k] as usize;
                    continue 'walk;
                }
            }
            return t;
        }
        (0..self.tri.len())
            .find(|&t| {
                let v = self.tri[t].map(|x| q[x as usize]);
                triple_i(v[0], v[1], p) >= 0
                    && triple_i(v[1], v[2], p) >= 0
                    && triple_i(v[2], v[0], p) >= 0
            })
            .unwrap_or(start)
    }

    fn replace_nbr(&mut self, t: u32, old: u32, new: u32) {
        if t == NONE {
            return;
        }
        for x in &mut self.nbr[t as usize] {
            if *x == old {
                *x = new;
                return;
            }
        }
    }

    /// Split triangle `t` at point `p` and restore the Delaunay property.
    fn insert(&mut self, p: u32, t: usize, q: &[[i64; 3]]) -> Result<()> {
        let [a, b, c] = self.tri[t];
        let [na, nb, nc] = self.nbr[t];
        let t0 = t as u32;
        let t1 = self.tri.len() as u32;
        let t2 = t1 + 1;
        self.tri[t] = [p, b, c];
        self.nbr[t] = [na, t1, t2];
        self.tri.push([p, c, a]);
        self.nbr.push([nb, t2, t0]);
        self.tri.push([p, a, b]);
        self.nbr.push([nc, t0, t1]);
        self.replace_nbr(nb, t0, t1);
        self.replace_nbr(nc, t0, t2);
        self.stack.clear();
        self.stack.extend([(t0, 0), (t1, 0), (t2, 0)]);
        self.flip_stack(q)
    }

    /// Is the edge opposite corner `k` of triangle `t` non-Delaunay (locally non-convex), and
    /// would both flipped triangles be positively oriented?
    fn should_flip(&self, t: usize, k: usize, q: &[[i64; 3]]) -> bool {
        let u = self.nbr[t][k] as usize;
        let v = self.tri[t];
        let (p, a, b) = (
            v[k] as usize,
            v[(k + 1) % 3] as usize,
            v[(k + 2) % 3] as usize,
        );
        let Some(j) = (0..3).find(|&j| self.nbr[u][j] == t as u32) else {
            return false;
        };
        let d = self.tri[u][j] as usize;
        orient_i(q[p], q[a], q[b], q[d]) > 0
            && triple_i(q[p], q[a], q[d]) > 0
            && triple_i(q[p], q[d], q[b]) > 0
    }

    /// Flip the edge (a, b) opposite corner p = `tri[t][k]`, whose other triangle has the
    /// corner d: `t` becomes (p, a, d) and the other (p, d, b). Returns (t, other).
    fn flip(&mut self, t: usize, k: usize) -> (u32, u32) {
        let u = self.nbr[t][k] as usize;
        let v = self.tri[t];
        let (p, a, b) = (v[k], v[(k + 1) % 3], v[(k + 2) % 3]);
        let t_na = self.nbr[t][(k + 1) % 3];
        let t_nb = self.nbr[t][(k + 2) % 3];
        let j = (0..3).find(|&j| self.nbr[u][j] == t as u32).unwrap_or(0);
        let d = self.tri[u][j];
        let u_nb = self.nbr[u][(j + 1) % 3];
        let u_na = self.nbr[u][(j + 2) % 3];
        let (tt, uu) = (t as u32, u as u32);
        self.tri[t] = [p, a, d];
        self.nbr[t] = [u_nb, uu, t_nb];
        self.tri[u] = [p, d, b];
        self.nbr[u] = [u_na, t_na, tt];
        self.replace_nbr(u_nb, uu, tt);
        self.replace_nbr(t_na, tt, uu);
        (tt, uu)
    }

    /// Work through the stack, flipping non-Delaunay edges and queueing the four outer edges
    /// of each flipped quad. Flips only grow the enclosed volume, so this terminates; the cap
    /// guards against a logic error.
    fn flip_stack(&mut self, q: &[[i64; 3]]) -> Result<()> {
        let mut budget = 64 * self.tri.len() + 1024;
        while let Some((t, k)) = self.stack.pop() {
            let (t, k) = (t as usize, k as usize);
            if self.should_flip(t, k, q) {
                if budget == 0 {
                    return Err(Error::Numerical(
                        "sphere triangulation: edge flips do not terminate".into(),
                    ));
                }
                budget -= 1;
                let (x, y) = self.flip(t, k);
                // (a, d) and (p, a) of x = (p, a, d); (d, b) and (b, p) of y = (p, d, b).
                self.stack.extend([(x, 0), (x, 2), (y, 0), (y, 1)]);
            }
        }
        Ok(())
    }

    /// After the points moved: flip back to Delaunay, or rebuild if a triangle turned over.
    fn update(&mut self, pts: &[[f64; 3]]) -> Result<()> {
        let q = snap_all(pts);
        let inverted = self
            .tri
            .iter()
            .any(|f| triple_i(q[f[0] as usize], q[f[1] as usize], q[f[2] as usize]) <= 0);
        if inverted {
            *self = Triangulation::delaunay(pts)?;
            return Ok(());
        }
        self.stack.clear();
        for t in 0..self.tri.len() as u32 {
            self.stack.extend([(t, 0), (t, 1), (t, 2)]);
        }
        self.flip_stack(&q)
    }

    /// Undirected edges, each once, as `[a, b]` with a < b.
    fn edges(&self) -> Vec<[u32; 2]> {
        let mut e = Vec::with_capacity(self.tri.len() * 3 / 2);
        for f in &self.tri {
            for k in 0..3 {
                let (a, b) = (f[(k + 1) % 3], f[(k + 2) % 3]);
                if a < b {
                    e.push([a, b]);
                }
            }
        }
        e
    }

    /// Check: 2V - 4 triangles, every vertex used, symmetric neighbour links, every cone
    /// positively oriented, every edge locally convex. Together: the convex hull.
    fn validate(&self, q: &[[i64; 3]]) -> Result<()> {
        let n = q.len();
        if self.tri.len() != 2 * n - 4 {
            return Err(Error::Numerical(format!(
                "sphere triangulation has {} triangles for {n} points, not 2V - 4",
                self.tri.len()
            )));
        }
        let mut used = vec![false; n];
        for (t, f) in self.tri.iter().enumerate() {
            if triple_i(q[f[0] as usize], q[f[1] as usize], q[f[2] as usize]) <= 0 {
                return Err(Error::Numerical(format!(
                    "sphere triangulation: triangle {t} is inverted"
                )));
            }
            for k in 0..3 {
                used[f[k] as usize] = true;
                let u = self.nbr[t][k];
                let back = if u == NONE {
                    None
                } else {
                    (0..3).find(|&j| self.nbr[u as usize][j] == t as u32)
                };
                let Some(j) = back else {
                    return Err(Error::Numerical(format!(
                        "sphere triangulation: triangle {t} has a broken neighbour link"
                    )));
                };
                let d = self.tri[u as usize][j] as usize;
                let (a, b, c) = (
                    f[k] as usize,
                    f[(k + 1) % 3] as usize,
                    f[(k + 2) % 3] as usize,
                );
                if orient_i(q[a], q[b], q[c], q[d]) > 0 {
                    return Err(Error::Numerical(format!(
                        "sphere triangulation is not convex at triangle {t}"
                    )));
                }
            }
        }
        if let Some(v) = used.iter().position(|&u| !u) {
            return Err(Error::Numerical(format!(
                "sphere triangulation: point {v} is not a vertex"
            )));
        }
        Ok(())
    }
}

/// 3 x 10-bit Morton (Z-order) key of a point in [-1, 1]^3.
fn morton(p: [f64; 3]) -> u64 {
    let spread = |x: f64| -> u64 {
        let mut v = ((x + 1.0) * 511.5).floor().clamp(0.0, 1023.0) as u64;
        let mut out = 0u64;
        for bit in 0..10 {
            out |= (v & 1) << (3 * bit);
            v >>= 1;
        }
        out
    };
    spread(p[0]) | (spread(p[1]) << 1) | (spread(p[2]) << 2)
}

/// Scale onto radius `r0`, renumber the vertices along the Morton curve, and sort the faces
/// (each rotated to start at its smallest index, which keeps its orientation).
fn assemble(pts: &[[f64; 3]], tri: &Triangulation, r0: f64) -> Mesh {
    let n = pts.len();
    let mut order: Vec<(u64, u32)> = (0..n).map(|i| (morton(pts[i]), i as u32)).collect();
    order.sort_unstable();
    let mut new_index = vec![0u32; n];
    for (new, &(_, old)) in order.iter().enumerate() {
        new_index[old as usize] = new as u32;
    }
    let positions: Vec<[f64; 3]> = order
        .iter()
        .map(|&(_, old)| {
            let p = pts[old as usize];
            scale(p, r0 / norm(p))
        })
        .collect();
    let mut faces: Vec<[u32; 3]> = tri
        .tri
        .iter()
        .map(|f| {
            let g = f.map(|v| new_index[v as usize]);
            let m = (0..3).min_by_key(|&k| g[k]).unwrap_or(0);
            [g[m], g[(m + 1) % 3], g[(m + 2) % 3]]
        })
        .collect();
    faces.sort_unstable();
    Mesh {
        positions,
        faces,
        ..Default::default()
    }
}

/// A unit sphere made by subdividing an octahedron `levels` times (each triangle into four,
/// new vertices projected onto the sphere): 8 * 4^levels faces, outward oriented; the six
/// octahedron vertices have coordination 4, all others 6. Exactly reproducible and cheap, so the
/// tests use it; it is not the study's mesh ([`build`]). Regions are left empty.
pub fn octasphere(levels: u32) -> Mesh {
    let mut positions = vec![
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    for _ in 0..levels {
        let mut midpoint = std::collections::HashMap::new();
        let mut mid = |a: u32, b: u32, positions: &mut Vec<[f64; 3]>| -> u32 {
            *midpoint.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let m = add(positions[a as usize], positions[b as usize]);
                let n = norm(m);
                positions.push([m[0] / n, m[1] / n, m[2] / n]);
                (positions.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let ab = mid(a, b, &mut positions);
            let bc = mid(b, c, &mut positions);
            let ca = mid(c, a, &mut positions);
            next.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        faces = next;
    }
    Mesh {
        positions,
        faces,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{cross, dist, MeshStats, Topology};

    fn stats(m: &Mesh) -> (Topology, MeshStats) {
        let t = Topology::new(m).expect("closed manifold");
        let s = m.stats(&t);
        (t, s)
    }

    fn formula_faces(r2: f64) -> f64 {
        16.0 * PI * r2 / 3f64.sqrt()
    }

    /// Closed, oriented, convex, on the sphere, with the right counts; the polyhedral volume
    /// is below the ball's by a relative deficit of order 1 / r2 (about 0.4 / r2).
    fn check_sphere(m: &Mesh, r0: f64, r2: f64) {
        let (t, s) = stats(m);
        assert_eq!(s.euler, 2);
        assert_eq!(s.faces, 2 * s.vertices - 4);
        assert_eq!(s.edges, 3 * s.vertices - 6);
        for p in &m.positions {
            assert!((norm(*p) - r0).abs() <= 1e-13 * r0, "|p| = {}", norm(*p));
        }
        for f in 0..m.faces.len() {
            let [a, b, c] = m.faces[f].map(|i| m.positions[i as usize]);
            let n = cross(sub(b, a), sub(c, a));
            assert!(dot(n, m.face_centroid(f)) > 0.0, "face {f} points inward");
        }
        // Convex hull: the far vertex of every hinge lies below the plane of face A.
        for h in &t.hinges {
            let [i, j] = h.edge.map(|v| m.positions[v as usize]);
            let [k, l] = h.opposite.map(|v| m.positions[v as usize]);
            let n = cross(sub(j, i), sub(k, i));
            assert!(
                dot(n, sub(l, i)) <= 1e-12 * r0.powi(3),
                "reflex edge {:?}",
                h.edge
            );
        }
        let ball = 4.0 / 3.0 * PI * r0.powi(3);
        let v = m.volume();
        assert!(
            v < ball && v > (1.0 - 0.6 / r2) * ball,
            "volume {v} vs {ball}"
        );
    }

    #[test]
    fn rejects_bad_input() {
        for r2 in [f64::NAN, f64::INFINITY, -1.0, 0.0, 4.9, 2.0e5] {
            let e = build(r2, 1.0, 0).unwrap_err().to_string();
            assert!(e.contains("r2"), "{e}");
        }
        for r0 in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = build(20.0, r0, 0).unwrap_err().to_string();
            assert!(e.contains("r0"), "{e}");
        }
        assert!(matches!(
            build(f64::NAN, 1.0, 0),
            Err(Error::Parameter { name: "r2", .. })
        ));
    }

    #[test]
    fn small_meshes_are_closed_oriented_convex_spheres() {
        for (r2, r0, seed) in [(5.0, 1.0, 3), (15.0, 2.5, 1), (40.0, 0.01, 9)] {
            let m = build(r2, r0, seed).expect("build");
            check_sphere(&m, r0, r2);
            let (_, s) = stats(&m);
            assert!((s.r2 / r2 - 1.0).abs() < 0.03, "r2 {} vs {r2}", s.r2);
            // The flat-triangle formula is off by a few percent this coarse (F = 140 vs 145
            // at r2 = 5: chords are shorter than arcs).
            let nf = formula_faces(r2);
            assert!(
                (s.faces as f64 / nf - 1.0).abs() < 0.05,
                "F {} vs {nf}",
                s.faces
            );
            assert!(s.edge_min > 0.6 && s.edge_max < 1.5, "{s:?}");
            assert!(m.vertex_region.is_empty() && m.face_region.is_empty());
        }
    }

    #[test]
    fn symmetric_meshes_are_as_good_as_plain_ones() {
        for (r2, seed, k) in [(15.0, 1, 3), (60.0, 2, 3), (100.0, 3, 2)] {
            let m = build_symmetric(r2, 1.0, seed, k).expect("build");
            check_sphere(&m, 1.0, r2);
            let (topo, s) = stats(&m);
            assert!((s.r2 / r2 - 1.0).abs() < 0.03, "r2 {} vs {r2}", s.r2);
            assert!(s.edge_min > 0.6 && s.edge_max < 1.5, "{s:?}");
            // Point defects repaired on whole orbits: no 4- or 8-fold vertices.
            assert!(
                (0..m.n_vertices()).all(|v| (5..=7).contains(&topo.degree(v))),
                "{s:?}"
            );
            let rot = crate::mesh::symmetry::Rotation::detect(&m, k as usize).expect("symmetric");
            assert!(rot.asymmetry(m.flat()) < 1e-12);
        }
        assert!(build_symmetric(30.0, 1.0, 1, 0).is_err());
        assert!(build_symmetric(30.0, 1.0, 1, MAX_SYMMETRY + 1).is_err());
        // k = 1 is the plain mesh, bit for bit.
        let a = build(30.0, 1.0, 7).expect("build");
        let b = build_symmetric(30.0, 1.0, 7, 1).expect("build");
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.faces, b.faces);
    }

    #[test]
    fn same_seed_same_bytes_other_seed_other_mesh() {
        let a = build(30.0, 1.0, 7).expect("build");
        let b = build(30.0, 1.0, 7).expect("build");
        let c = build(30.0, 1.0, 8).expect("build");
        let bits = |m: &Mesh| -> Vec<u64> { m.flat().iter().map(|x| x.to_bits()).collect() };
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(a.faces, b.faces);
        assert_ne!(bits(&a), bits(&c));
    }

    #[test]
    fn vertex_count_matches_the_paper() {
        // The paper: F = 12254, 15446, 17190, 30312 at these sizes; V = F / 2 + 2.
        for (r2, f) in [
            (422.3, 12254),
            (532.3, 15446),
            (592.4, 17190),
            (1044.6, 30312),
        ] {
            let v = vertex_count_for(r2) as f64;
            let paper = (f / 2 + 2) as f64;
            assert!((v / paper - 1.0).abs() < 1e-3, "{v} vs {paper}");
        }
        assert_eq!(vertex_count_for(592.4), 8598);
    }

    fn check_paper_size(r2: f64) -> (MeshStats, f64) {
        let t0 = std::time::Instant::now();
        let m = build(r2, 1.0, 1).expect("build");
        let secs = t0.elapsed().as_secs_f64();
        check_sphere(&m, 1.0, r2);
        let (_, s) = stats(&m);
        let nf = formula_faces(r2);
        assert!(
            (s.faces as f64 / nf - 1.0).abs() < 0.01,
            "F {} vs {nf}",
            s.faces
        );
        assert!((s.r2 / r2 - 1.0).abs() < 2e-3, "r2 {} vs {r2}", s.r2);
        assert!(s.edge_min > 0.58 && s.edge_max < 1.73, "{s:?}");
        assert!(s.edge_min > 0.68 && s.edge_max < 1.35, "{s:?}");
        let topo = Topology::new(&m).expect("topology");
        // Share of 6-fold vertices whose neighbours are all 6-fold (crystalline patches).
        let bulk6 = (0..m.n_vertices())
            .filter(|&v| {
                topo.degree(v) == 6
                    && topo
                        .neighbors_of(v)
                        .iter()
                        .all(|&w| topo.degree(w as usize) == 6)
            })
            .count() as f64
            / m.n_vertices() as f64;
        let lens: Vec<f64> = topo
            .edges
            .iter()
            .map(|e| dist(m.positions[e[0] as usize], m.positions[e[1] as usize]))
            .collect();
        let sd = (lens
            .iter()
            .map(|l| (l / s.edge_mean - 1.0).powi(2))
            .sum::<f64>()
            / lens.len() as f64)
            .sqrt();
        println!(
            "| {r2} | {} | {} | {} | {:.4} | {:.2} | {:?} | {:.3} | {:.3} | sd {:.4} | V0/ball {:.5} | bulk6 {bulk6:.3} | {secs:.2} s |",
            s.vertices,
            s.edges,
            s.faces,
            s.faces as f64 / nf,
            s.r2,
            s.coordination,
            s.edge_min,
            s.edge_max,
            sd,
            m.volume() / (4.0 / 3.0 * PI),
        );
        (s, secs)
    }

    #[test]
    fn paper_mesh_592_statistics() {
        let (s, _) = check_paper_size(592.4);
        // Coordination: only 4..=8, mostly 6, defects balanced to 12 net disclinations.
        let deg = |k| s.coordination.get(&k).copied().unwrap_or(0) as i64;
        assert!(s.coordination.keys().all(|&k| (4..=8).contains(&k)));
        assert!(deg(6) as f64 > 0.8 * s.vertices as f64);
        assert_eq!(2 * deg(4) + deg(5) - deg(7) - 2 * deg(8), 12);
    }

    /// The other three paper sizes (about 5 s together): `cargo test -- --ignored`.
    #[test]
    #[ignore]
    fn paper_meshes_other_sizes() {
        for r2 in [422.3, 532.3, 1044.6] {
            let (_, secs) = check_paper_size(r2);
            assert!(secs < 10.0, "{r2}: {secs} s");
        }
    }
}
