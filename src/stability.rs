//! The stability suite (issue #7, section 3): stiff and extreme folds that every part of the
//! pipeline must survive, each checked independently of the solver's own verdict, and the
//! buckling of the homogeneous shell against the classical thin-shell estimate.
//!
//! # Cases
//! A stability scene (`pipeline/stability.toml`, [`StabilityScene`]) lists folds at the edges of
//! the parameter space: very soft and stiff-as-the-exine apertures (f = 1e-4 ... 1), FvK numbers
//! from 10 to 1e6, round pores, no apertures and eight, a fold to the smallest reachable volume
//! with self-contact, volume steps from 1e-4 to 0.05, and a mesh with very uneven edges (a
//! Möbius squeeze of the sphere mesh, [`uneven_sphere`]). Every case runs the ordinary pathway
//! ([`crate::pathway::run`]) and then, independently of the solver:
//! - **residuals**: kkt and |V - V_t|/V0 of every step are recomputed from the returned shape
//!   (with the contact gradient where the barrier acts); a step the solver marked converged
//!   whose recomputed residuals miss the tolerances (by more than rounding) is a violation;
//! - **minimality**: for every converged step without active contact pairs, the lowest
//!   eigenvalue of the Hessian of the Lagrangian on the tangent space of the volume constraint
//!   (rigid motions removed), [`lowest_tangent_eigenvalue`]. A Rayleigh quotient is an upper
//!   bound of that eigenvalue, so a clearly negative one proves the "minimum" is a saddle: a
//!   violation;
//! - **outputs**: the pathway.csv rows and the shape descriptors are serialized the way a run
//!   directory writes them, and refused if any number is NaN or infinite (a violation);
//! - **panics** are caught and reported as such (a bug, never expected).
//!
//! A case then has one status: `converged` (every step met its tolerances; residual,
//! iterations and time in the table), `stopped` (a step did not converge: the message says at
//! which volume, how the solver stopped, what the shape looked like and what to try),
//! `error` (the library refused the input, with its one-line message), or `violation` /
//! `panic` (a bug in the code: a non-converged or saddle result marked as a minimum, a NaN in
//! an output, a panic). Expectations (`expect = ["dimple"]`) turn a missing physical outcome
//! into a failed case as well.
//!
//! # Buckling of the homogeneous shell
//! For f = 1 the shell is a uniform triangulated sphere. Its continuum constants (Seung and
//! Nelson 1988, for a network of springs eps/2 (l - l0)^2 and hinges
//! rho (1 - cos(theta - theta0)) ~ rho/2 (theta - theta0)^2):
//!     Y = 2 eps / sqrt 3 (2D Young modulus), nu = 1/3, kappa = sqrt(3) rho / 2,
//! so with eps = gamma rho / R0^2 the continuum FvK number is
//!     gamma_c = Y R0^2 / kappa = (4/3) gamma.
//! Linear theory of the pressurized sphere: the uniformly compressed state becomes unstable at
//! p_c = 4 sqrt(kappa Y) / R^2. Under pressure p the membrane stress is sigma = p R / 2 in
//! every direction, so the equibiaxial strain is eps_u = sigma (1 - nu) / Y = p R (1 - nu)/(2 Y)
//! (the area strain is 2 eps_u = sigma / B with the 2D bulk modulus B = Y / (2 (1 - nu))), and
//! the volume change is Delta V / V0 = 3 eps_u. At p_c:
//!     Delta V_c / V0 = 6 (1 - nu) sqrt(kappa / Y) / R = 6 (1 - nu) / sqrt(gamma_c)
//!                    = 4 / sqrt(gamma_c) = 2 sqrt(3) / sqrt(gamma) ~ 3.46 gamma^(-1/2).
//! In a volume-controlled sweep without noise the sphere is followed until this instability
//! (the buckling modes keep the volume to first order, so the constrained Hessian loses
//! positivity at the same point) and then jumps into a dimple. The critical mode has
//! l_c (l_c + 1) = sqrt(gamma_c), so a dimple is about pi R0 / l_c across: at
//! (R0/a)^2 = 200 that is 7.4 edges for gamma = 1000 and 3.1 for gamma = 30000.
//!
//! [`buckling_study`] measures the first buckled volume for several gamma: a coarse sweep in
//! steps of a tenth of the prediction finds the bracket, a fine sweep (steps of `fine` times
//! the prediction) from the last spherical shape finds the jump. "Buckled" is the test
//! [`buckled`]: the RMS distance from the best-fit sphere ([`asphericity`]) above
//! [`BUCKLED_ASPHERICITY`] and more than [`BUCKLED_JUMP`] times that of the previous step (the
//! spherical branch grows smoothly to a few 1e-3 at coarse resolution; the jump into a dimple
//! goes to several 1e-2). A step that does not converge right after a converged sphere counts
//! as the jump too (the solve into the dimple failed there; the dimple is taken from the next
//! converged step). The exponent of
//! Delta V_c against gamma is fitted by least squares in log-log.

use crate::analyze;
use crate::aperture::{self, ApertureSpec};
use crate::contact::{Contact, ContactOptions};
use crate::error::{Error, Result};
use crate::mesh::{self, sphere, Mesh, Topology};
use crate::model::{HessianKind, Material, Model, Workspace};
use crate::pathway::{self, Direction, MinVolumeOptions, Pathway, PathwayOptions};
use crate::rng::Rng;
use crate::rundir;
use crate::scene::{NumOrStr, SceneMesh};
use crate::solve::constrained::{dot, kkt_residual};
use crate::solve::precond::{Cholesky, Precision};
use crate::solve::{SolverKind, Stop, Tolerances};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A step counts as buckled when its [`asphericity`] exceeds this and has grown by more than
/// [`BUCKLED_JUMP`] times since the previous step. On the spherical branch the mesh's
/// irregularity grows like an imperfection as the instability nears (2e-3 at 3/4 of the
/// buckling volume at (R0/a)^2 = 60, gamma = 7000) but changes smoothly; the jump into a
/// dimple multiplies it by 10-20 in one step.
pub const BUCKLED_ASPHERICITY: f64 = 5e-3;

/// See [`BUCKLED_ASPHERICITY`].
pub const BUCKLED_JUMP: f64 = 3.0;

/// The buckling test of [`BUCKLED_ASPHERICITY`] for consecutive steps.
pub fn buckled(previous: f64, current: f64) -> bool {
    current > BUCKLED_ASPHERICITY && current > BUCKLED_JUMP * previous
}

/// Lowest tangent eigenvalue, relative to the largest Hessian diagonal entry, below which a
/// converged step is a saddle. Rounding in the Hessian-vector products is ~1e-14 of the scale;
/// the softest physical modes (f = 1e-4 apertures at gamma = 1e6) are above 1e-12 of it.
pub const SADDLE_TOL: f64 = 1e-10;

/// Recomputed residuals may exceed the tolerance by this factor (rounding between the
/// solver's evaluation and the recheck) before a "converged" step counts as a violation.
const RECHECK_SLACK: f64 = 1.5;

// ------------------------------------------------------------------------------------------
// Scene
// ------------------------------------------------------------------------------------------

/// A stability scene (`pipeline/stability.toml`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StabilityScene {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Mesh of every case (a case's `r2` overrides the size).
    pub mesh: SceneMesh,
    #[serde(default)]
    pub quick: StabilityQuick,
    /// Values every case takes unless it sets its own.
    #[serde(default)]
    pub defaults: CaseSpec,
    #[serde(default)]
    pub case: Vec<CaseSpec>,
    /// The buckling study of the homogeneous shell (module docs).
    #[serde(default)]
    pub buckling: Option<BucklingSpec>,
}

/// Quick-mode overrides (`pollen stability --quick`, the subset `make test` runs).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StabilityQuick {
    /// Mesh size of every case (case sizes are scaled by quick.r2 / mesh.r2).
    pub r2: Option<f64>,
    /// Only these cases (by name).
    pub cases: Option<Vec<String>>,
    /// Mesh size and gamma values of the buckling study.
    pub buckling_r2: Option<f64>,
    pub buckling_gamma: Option<Vec<f64>>,
}

/// One case. Unset fields take `[defaults]`, then n = 3, A_ap/A0 = 1/3, Psi = inf,
/// gamma = 7000, f = 0.01, dv = "0:0.35:0.05", contact on.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSpec {
    pub name: Option<String>,
    /// What the case tests (one line, for the table).
    pub what: Option<String>,
    pub n: Option<usize>,
    pub area: Option<NumOrStr>,
    pub psi: Option<NumOrStr>,
    pub gamma: Option<f64>,
    pub f: Option<f64>,
    /// Target volumes: start:stop:step or a comma list of Delta V/V0.
    pub dv: Option<String>,
    pub contact: Option<bool>,
    /// Go on to the smallest reachable volume ([`MinVolumeOptions`]).
    pub to_min_volume: Option<bool>,
    pub min_step: Option<f64>,
    pub max_dv: Option<f64>,
    /// Mesh size (R0/a)^2 of this case.
    pub r2: Option<f64>,
    /// Möbius squeeze factor s > 1 of an uneven mesh ([`uneven_sphere`]); 1 or unset: the
    /// ordinary sphere mesh.
    pub squeeze: Option<f64>,
    /// Outcomes the case must show besides running cleanly.
    pub expect: Option<Vec<Expect>>,
}

/// A physical outcome a case must show.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Expect {
    /// The shell buckles (asphericity above [`BUCKLED_ASPHERICITY`]) and its last converged
    /// shape has exactly one inverted region ([`inverted_regions`]).
    Dimple,
    /// Every step converges.
    AllConverged,
}

/// The buckling study (module docs).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BucklingSpec {
    /// Mesh size (R0/a)^2.
    pub r2: f64,
    /// FvK numbers gamma.
    pub gamma: Vec<f64>,
    /// Coarse sweep step in units of the predicted Delta V_c/V0 (default 0.1).
    #[serde(default = "default_coarse")]
    pub coarse: f64,
    /// Fine sweep step in units of the prediction (default 0.005).
    #[serde(default = "default_fine")]
    pub fine: f64,
}

fn default_coarse() -> f64 {
    0.1
}
fn default_fine() -> f64 {
    0.005
}

/// The mesh of a case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseMesh {
    pub r2: f64,
    pub seed: u64,
    /// Möbius squeeze (1: the sphere mesh as built).
    pub squeeze: f64,
}

/// A resolved case.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Case {
    pub name: String,
    pub what: String,
    pub apertures: ApertureSpec,
    pub material: Material,
    pub mesh: CaseMesh,
    /// The volume list as written in the scene (for the table).
    pub dv_text: String,
    pub pathway: PathwayOptions,
    pub expect: Vec<Expect>,
}

/// The resolved buckling study.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BucklingPlan {
    pub r2: f64,
    pub seed: u64,
    pub gamma: Vec<f64>,
    pub coarse: f64,
    pub fine: f64,
}

impl StabilityScene {
    /// Read and validate a stability scene (both modes are resolved, so errors surface first).
    pub fn read(path: &Path) -> Result<StabilityScene> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let scene: StabilityScene =
            crate::scene::from_toml(&text).map_err(|reason| Error::Scene {
                path: path.into(),
                reason,
            })?;
        scene.resolve(path, false)?;
        scene.resolve(path, true)?;
        Ok(scene)
    }

    /// The cases and the buckling plan of this scene in full or quick mode.
    pub fn resolve(&self, path: &Path, quick: bool) -> Result<(Vec<Case>, Option<BucklingPlan>)> {
        let err = |reason: String| Error::Scene {
            path: path.into(),
            reason,
        };
        if self.case.is_empty() && self.buckling.is_none() {
            return Err(err("no [[case]] and no [buckling]: nothing to run".into()));
        }
        crate::scene::check_r2("mesh.r2", self.mesh.r2).map_err(err)?;
        let scale = match (quick, self.quick.r2) {
            (true, Some(q)) => {
                crate::scene::check_r2("quick.r2", q).map_err(err)?;
                q / self.mesh.r2
            }
            _ => 1.0,
        };
        let d = &self.defaults;
        let mut names = std::collections::BTreeSet::new();
        let mut cases = Vec::new();
        for (i, c) in self.case.iter().enumerate() {
            let name = c.name.clone().unwrap_or(format!("case{i}"));
            if !names.insert(name.clone()) {
                return Err(err(format!("two cases are named '{name}'")));
            }
            let e = |m: String| err(format!("case '{name}': {m}"));
            let n = c.n.or(d.n).unwrap_or(3);
            let area = c
                .area
                .clone()
                .or(d.area.clone())
                .unwrap_or(NumOrStr::Str("1/3".into()))
                .fraction()
                .map_err(e)?;
            let psi = c
                .psi
                .clone()
                .or(d.psi.clone())
                .unwrap_or(NumOrStr::Str("inf".into()))
                .psi()
                .map_err(e)?;
            let material = Material {
                gamma: c.gamma.or(d.gamma).unwrap_or(7000.0),
                f: c.f.or(d.f).unwrap_or(0.01),
            };
            material.validate().map_err(|x| e(x.to_string()))?;
            let apertures = if n == 0 {
                ApertureSpec::None
            } else {
                ApertureSpec::Colpi { n, area, psi }
            };
            apertures.build().map_err(|x| e(x.to_string()))?;
            let dv_text =
                c.dv.clone()
                    .or(d.dv.clone())
                    .unwrap_or("0:0.35:0.05".into());
            let dv = pathway::parse_volumes(&dv_text).map_err(e)?;
            pathway::check_volumes(&dv).map_err(|x| e(x.to_string()))?;
            let r2 = c.r2.or(d.r2).unwrap_or(self.mesh.r2);
            crate::scene::check_r2("r2", r2).map_err(e)?;
            let r2 = r2 * scale;
            crate::scene::check_r2("r2 (quick)", r2).map_err(e)?;
            let squeeze = c.squeeze.or(d.squeeze).unwrap_or(1.0);
            if !(squeeze.is_finite() && (1.0..=4.0).contains(&squeeze)) {
                return Err(e(format!("squeeze = {squeeze} must lie in [1, 4]")));
            }
            let contact = c.contact.or(d.contact).unwrap_or(true);
            let to_min_volume = if c.to_min_volume.or(d.to_min_volume).unwrap_or(false) {
                let m = MinVolumeOptions {
                    min_step: c.min_step.or(d.min_step).unwrap_or(0.01),
                    max_dv: c.max_dv.or(d.max_dv).unwrap_or(0.9),
                    ..Default::default()
                };
                m.validate().map_err(|x| e(x.to_string()))?;
                if !contact {
                    return Err(e(
                        "to_min_volume needs contact = true: without self-contact \
                                  the shell passes through itself instead of stopping"
                            .into(),
                    ));
                }
                Some(m)
            } else {
                None
            };
            let pathway = PathwayOptions {
                dv,
                solver: SolverKind::Newton,
                tolerances: Tolerances::default(),
                contact: contact.then(ContactOptions::default),
                to_min_volume,
                ..Default::default()
            };
            cases.push(Case {
                what: c.what.clone().unwrap_or_default(),
                apertures,
                material,
                mesh: CaseMesh {
                    r2,
                    seed: self.mesh.seed,
                    squeeze,
                },
                dv_text,
                pathway,
                expect: c.expect.clone().or(d.expect.clone()).unwrap_or_default(),
                name,
            });
        }
        if quick {
            if let Some(only) = &self.quick.cases {
                if let Some(missing) = only.iter().find(|o| !names.contains(*o)) {
                    return Err(err(format!(
                        "quick.cases names '{missing}', which is no case"
                    )));
                }
                cases.retain(|c| only.contains(&c.name));
            }
        }
        let plan = match &self.buckling {
            None => None,
            Some(b) => {
                let r2 = if quick {
                    self.quick.buckling_r2.unwrap_or(b.r2)
                } else {
                    b.r2
                };
                crate::scene::check_r2("buckling.r2", r2).map_err(err)?;
                let gamma = if quick {
                    self.quick.buckling_gamma.clone().unwrap_or(b.gamma.clone())
                } else {
                    b.gamma.clone()
                };
                if gamma.len() < 2 {
                    return Err(err(
                        "buckling.gamma needs at least two values to fit an exponent".into(),
                    ));
                }
                if let Some(g) = gamma.iter().find(|g| !(g.is_finite() && **g >= 10.0)) {
                    return Err(err(format!(
                        "buckling.gamma = {g}: must be >= 10 (below, the predicted buckling \
                         volume 3.46/sqrt(gamma) is not small)"
                    )));
                }
                if !(b.coarse > 0.0 && b.coarse <= 0.5) {
                    return Err(err(format!(
                        "buckling.coarse = {} must lie in (0, 0.5]",
                        b.coarse
                    )));
                }
                if !(b.fine > 0.0 && b.fine < b.coarse) {
                    return Err(err(format!(
                        "buckling.fine = {} must lie in (0, coarse = {})",
                        b.fine, b.coarse
                    )));
                }
                Some(BucklingPlan {
                    r2,
                    seed: self.mesh.seed,
                    gamma,
                    coarse: b.coarse,
                    fine: b.fine,
                })
            }
        };
        Ok((cases, plan))
    }
}

// ------------------------------------------------------------------------------------------
// Meshes and shape measures
// ------------------------------------------------------------------------------------------

/// The sphere mesh of (R0/a)^2 = `r2` (radius 1) squeezed by the Möbius map that scales the
/// stereographic plane (projection from the south pole) by `s`: points move towards the south
/// pole, edges near the north pole grow by about s and those near the south pole shrink by
/// 1/s, so the longest/shortest edge ratio grows by about s^2 (s = 2: from 1.7 to 5-6). The map
/// sends circles to circles, so the triangulation stays Delaunay (the convex hull, every rest
/// hinge convex) and no triangle turns over.
pub fn uneven_sphere(r2: f64, seed: u64, s: f64) -> Result<Mesh> {
    if !(s.is_finite() && s >= 1.0) {
        return Err(Error::param("squeeze", s, "must be a finite number >= 1"));
    }
    let mut m = sphere::build(r2, 1.0, seed)?;
    for p in &mut m.positions {
        let r = mesh::norm(*p);
        let [x, y, z] = [p[0] / r, p[1] / r, p[2] / r];
        // Stereographic coordinates from the south pole; the south pole itself (z = -1) stays.
        let den = 1.0 + z;
        if den < 1e-12 {
            continue;
        }
        let (u, v) = (s * x / den, s * y / den);
        let q = u * u + v * v;
        *p = [
            2.0 * u / (1.0 + q),
            2.0 * v / (1.0 + q),
            (1.0 - q) / (1.0 + q),
        ];
    }
    Ok(m)
}

/// Vertex weights: a third of the area of every face at the vertex (so that measures do not
/// depend on how unevenly the vertices are spread).
fn area_weights(faces: &[[u32; 3]], x: &[f64]) -> Vec<f64> {
    let mut w = vec![0.0; x.len() / 3];
    for f in faces {
        let a = 0.5
            * mesh::norm(mesh::cross(
                mesh::sub(vertex(x, f[1]), vertex(x, f[0])),
                mesh::sub(vertex(x, f[2]), vertex(x, f[0])),
            ));
        for &v in f {
            w[v as usize] += a / 3.0;
        }
    }
    w
}

fn vertex(x: &[f64], i: u32) -> [f64; 3] {
    let k = 3 * i as usize;
    [x[k], x[k + 1], x[k + 2]]
}

/// Area-weighted RMS distance of the vertices from their best-fit sphere, over its radius
/// (dimensionless; 0 for vertices on a sphere, however unevenly spread). The sphere is the
/// algebraic least-squares fit |x|^2 = 2 c . x + k (weights: vertex areas), exact for points on
/// a sphere.
pub fn asphericity(faces: &[[u32; 3]], x: &[f64]) -> f64 {
    let w = area_weights(faces, x);
    let mut a = nalgebra::Matrix4::<f64>::zeros();
    let mut b = nalgebra::Vector4::<f64>::zeros();
    for (p, wi) in x.chunks_exact(3).zip(&w) {
        let row = nalgebra::Vector4::new(2.0 * p[0], 2.0 * p[1], 2.0 * p[2], 1.0);
        let rhs = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
        a += *wi * row * row.transpose();
        b += *wi * rhs * row;
    }
    let Some(sol) = a.lu().solve(&b) else {
        return f64::INFINITY;
    };
    let c = [sol[0], sol[1], sol[2]];
    let total: f64 = w.iter().sum();
    let r: Vec<f64> = x
        .chunks_exact(3)
        .map(|p| mesh::norm([p[0] - c[0], p[1] - c[1], p[2] - c[2]]))
        .collect();
    let mean = r.iter().zip(&w).map(|(r, w)| r * w).sum::<f64>() / total;
    let var = r
        .iter()
        .zip(&w)
        .map(|(r, w)| w * (r - mean) * (r - mean))
        .sum::<f64>()
        / total;
    var.sqrt() / mean
}

/// Smallest number of vertices of a concave region that [`inverted_regions`] counts (single
/// concave vertices are mesh-scale wrinkles, not dimples).
pub const MIN_REGION: usize = 3;

/// Number of concave regions of a shape: connected sets (through mesh edges) of at least
/// [`MIN_REGION`] vertices whose neighbours lie, on average, outside the vertex's tangent
/// plane (the umbrella vector sum_j (x_j - x_i) has a positive component along the
/// area-weighted vertex normal, i.e. negative mean curvature). A dimple is one such region; a
/// convex shape, however compressed, has none.
pub fn inverted_regions(faces: &[[u32; 3]], edges: &[[u32; 2]], x: &[f64]) -> usize {
    let nv = x.len() / 3;
    let mut normal = vec![[0.0; 3]; nv];
    for f in faces {
        let n = mesh::cross(
            mesh::sub(vertex(x, f[1]), vertex(x, f[0])),
            mesh::sub(vertex(x, f[2]), vertex(x, f[0])),
        );
        for &v in f {
            normal[v as usize] = mesh::add(normal[v as usize], n);
        }
    }
    let mut umbrella = vec![0.0; nv];
    for e in edges {
        let (a, b) = (e[0], e[1]);
        let d = mesh::sub(vertex(x, b), vertex(x, a));
        umbrella[a as usize] += mesh::dot(normal[a as usize], d);
        umbrella[b as usize] -= mesh::dot(normal[b as usize], d);
    }
    let concave: Vec<bool> = umbrella.iter().map(|u| *u > 0.0).collect();
    // Union-find over edges joining two concave vertices.
    let mut parent: Vec<usize> = (0..nv).collect();
    fn root(parent: &mut [usize], mut v: usize) -> usize {
        while parent[v] != v {
            parent[v] = parent[parent[v]];
            v = parent[v];
        }
        v
    }
    for e in edges {
        let (a, b) = (e[0] as usize, e[1] as usize);
        if concave[a] && concave[b] {
            let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
            parent[ra] = rb;
        }
    }
    let mut size = vec![0usize; nv];
    for v in (0..nv).filter(|&v| concave[v]) {
        let r = root(&mut parent, v);
        size[r] += 1;
    }
    size.iter().filter(|&&s| s >= MIN_REGION).count()
}

/// Smallest face area over its rest area (collapsing triangles, MODEL-NOTES 6).
fn min_area_ratio(model: &Model, x: &[f64]) -> f64 {
    let area = |x: &[f64], f: &[u32; 3]| {
        let p = |i: u32| {
            let k = 3 * i as usize;
            [x[k], x[k + 1], x[k + 2]]
        };
        0.5 * mesh::norm(mesh::cross(
            mesh::sub(p(f[1]), p(f[0])),
            mesh::sub(p(f[2]), p(f[0])),
        ))
    };
    model
        .faces
        .iter()
        .map(|f| area(x, f) / area(&model.x_rest, f))
        .fold(f64::INFINITY, f64::min)
}

/// Extreme edge strains (l - l0)/l0 of a shape: (min, max).
fn strain_range(model: &Model, x: &[f64]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (e, l0) in model.edges.iter().zip(&model.l0) {
        let (a, b) = (3 * e[0] as usize, 3 * e[1] as usize);
        let l = mesh::norm([x[a] - x[b], x[a + 1] - x[b + 1], x[a + 2] - x[b + 2]]);
        let s = (l - l0) / l0;
        lo = lo.min(s);
        hi = hi.max(s);
    }
    (lo, hi)
}

// ------------------------------------------------------------------------------------------
// Second-order check
// ------------------------------------------------------------------------------------------

/// The lowest eigenvalue of the constrained problem at a shape.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SecondOrder {
    /// Rayleigh-quotient estimate of the lowest eigenvalue (an upper bound of it) of
    /// H_L = hess E - mu hess V on the tangent space {d : grad V . d = 0} with the six rigid
    /// motions removed (units rho_ex / length^2).
    pub lambda_min: f64,
    /// Largest diagonal entry of H_L: the scale `lambda_min` is compared with.
    pub scale: f64,
    /// Preconditioned LOBPCG iterations.
    pub iterations: usize,
    /// Residual |A v - lambda v| / scale at the end.
    pub residual: f64,
}

impl SecondOrder {
    /// lambda_min / scale.
    pub fn relative(&self) -> f64 {
        self.lambda_min / self.scale
    }

    /// True if the estimate proves a negative tangent eigenvalue (a saddle).
    pub fn is_saddle(&self) -> bool {
        self.relative() < -SADDLE_TOL
    }
}

/// [`SecondOrder`] at the shape `x` with multiplier `mu` (the report's, grad E = mu grad V at a
/// solution): preconditioned LOBPCG (block size 1; the preconditioner is the Cholesky factor of
/// the positive semidefinite Gauss-Newton Hessian plus 1e-8 of its scale) on the exact
/// Hessian projected onto the tangent space. Every iterate stays in that space, so the
/// Rayleigh quotient bounds the lowest eigenvalue there from above; the iteration stops when
/// the residual is below 1e-9 of the scale, when the quotient is clearly negative (a saddle is
/// proven), or after 400 iterations. Deterministic (seeded start vector).
pub fn lowest_tangent_eigenvalue(model: &Model, x: &[f64], mu: f64) -> Result<SecondOrder> {
    model.check_shape(x)?;
    let n = model.dim();
    let mut h = model.hessian_pattern();
    model.assemble_hessian(x, HessianKind::Exact, &mut h);
    model.add_volume_hessian(x, -mu, &mut h);
    let scale = h.max_diagonal();
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::Numerical(format!(
            "Hessian scale {scale} at the shape is not a positive number"
        )));
    }
    // Constraint directions: grad V and the rigid motions.
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(7);
    let mut gv = vec![0.0; n];
    model.volume_grad(x, &mut gv);
    basis.push(gv);
    // Rotations about the vertex mean (any centre spans the same space with the translations).
    let mut c = [0.0; 3];
    for p in x.chunks_exact(3) {
        for d in 0..3 {
            c[d] += 3.0 * p[d] / n as f64;
        }
    }
    for d in 0..3 {
        let mut t = vec![0.0; n];
        for k in 0..n / 3 {
            t[3 * k + d] = 1.0;
        }
        basis.push(t);
    }
    for d in 0..3 {
        let mut axis = [0.0; 3];
        axis[d] = 1.0;
        let mut r = vec![0.0; n];
        for (k, p) in x.chunks_exact(3).enumerate() {
            let w = mesh::cross(axis, [p[0] - c[0], p[1] - c[1], p[2] - c[2]]);
            r[3 * k..3 * k + 3].copy_from_slice(&w);
        }
        basis.push(r);
    }
    let constraint = orthonormalize(basis);
    let project = |v: &mut [f64]| {
        for _ in 0..2 {
            for q in &constraint {
                let s = dot(q, v);
                axpy(-s, q, v);
            }
        }
    };
    let mut psd = model.hessian_pattern();
    model.assemble_hessian(x, HessianKind::Psd, &mut psd);
    psd.add_diagonal(1e-8 * scale);
    let mut chol = Cholesky::new(&psd, Precision::Double)?;
    chol.factorize(&psd)?;
    let apply = |v: &[f64], out: &mut [f64]| {
        let mut t = v.to_vec();
        project(&mut t);
        h.mul_vec(&t, out);
        project(out);
    };
    let mut rng = Rng::new(0x5eed);
    let mut v: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
    project(&mut v);
    normalize(&mut v);
    let mut p: Option<Vec<f64>> = None;
    let mut av = vec![0.0; n];
    let (mut lambda, mut residual, mut iterations) = (f64::INFINITY, f64::INFINITY, 0);
    for it in 0..400 {
        iterations = it;
        apply(&v, &mut av);
        lambda = dot(&v, &av);
        let mut r: Vec<f64> = av.iter().zip(&v).map(|(a, b)| a - lambda * b).collect();
        residual = dot(&r, &r).sqrt() / scale;
        if residual < 1e-9 || lambda / scale < -10.0 * SADDLE_TOL {
            break;
        }
        chol.solve_in_place(&mut r);
        project(&mut r);
        let mut span = vec![v.clone(), r];
        if let Some(p) = &p {
            span.push(p.clone());
        }
        let s = orthonormalize(span);
        let k = s.len();
        let mut a_s = vec![vec![0.0; n]; k];
        for (q, out) in s.iter().zip(a_s.iter_mut()) {
            apply(q, out);
        }
        let g = nalgebra::DMatrix::from_fn(k, k, |i, j| {
            0.5 * (dot(&s[i], &a_s[j]) + dot(&s[j], &a_s[i]))
        });
        let eig = nalgebra::SymmetricEigen::new(g);
        let (imin, _) =
            eig.eigenvalues
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |b, (i, &e)| if e < b.1 { (i, e) } else { b },
                );
        let coef = eig.eigenvectors.column(imin);
        let mut next = vec![0.0; n];
        let mut dir = vec![0.0; n];
        for (j, q) in s.iter().enumerate() {
            axpy(coef[j], q, &mut next);
            if j > 0 {
                axpy(coef[j], q, &mut dir);
            }
        }
        project(&mut next);
        if !normalize(&mut next) {
            break;
        }
        v = next;
        p = normalize(&mut dir).then_some(dir);
    }
    if !lambda.is_finite() {
        return Err(Error::Numerical(
            "the lowest tangent eigenvalue is not finite".into(),
        ));
    }
    Ok(SecondOrder {
        lambda_min: lambda,
        scale,
        iterations,
        residual,
    })
}

fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// Scale to unit length; false (unchanged) if the vector is (nearly) zero or not finite.
fn normalize(v: &mut [f64]) -> bool {
    let n = dot(v, v).sqrt();
    if !(n.is_finite() && n > 1e-300) {
        return false;
    }
    v.iter_mut().for_each(|c| *c /= n);
    true
}

/// Modified Gram-Schmidt (twice), dropping vectors that are dependent on the previous ones.
fn orthonormalize(vs: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = Vec::with_capacity(vs.len());
    for mut v in vs {
        let before = dot(&v, &v).sqrt();
        for _ in 0..2 {
            for q in &out {
                let s = dot(q, &v);
                axpy(-s, q, &mut v);
            }
        }
        let after = dot(&v, &v).sqrt();
        if after > 1e-10 * before && normalize(&mut v) {
            out.push(v);
        }
    }
    out
}

// ------------------------------------------------------------------------------------------
// Running a case
// ------------------------------------------------------------------------------------------

/// What the independent checks found at one step.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepCheck {
    pub case: String,
    pub direction: String,
    pub dv: f64,
    pub converged: bool,
    pub stop: String,
    pub iterations: usize,
    pub seconds: f64,
    /// The solver's residuals and the recomputed ones.
    pub kkt: f64,
    pub kkt_recheck: f64,
    pub vol_err: f64,
    pub vol_err_recheck: f64,
    /// lambda_min / scale of [`lowest_tangent_eigenvalue`] (empty: not checked, because the
    /// step did not converge or contact pairs were active).
    pub lambda_rel: Option<f64>,
    pub asphericity: f64,
    pub inverted_regions: usize,
    pub contact_pairs: usize,
    pub strain_min: f64,
    pub strain_max: f64,
    pub min_area_ratio: f64,
    /// Face pairs more than one ring apart that intersect, and those one ring apart.
    pub intersections: usize,
    pub intersections_one_ring: usize,
}

/// One row of the suite's table.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CaseRow {
    pub case: String,
    pub what: String,
    pub n: usize,
    pub psi: String,
    pub gamma: f64,
    pub f: f64,
    /// Measured (R0/a)^2, vertices and longest/shortest edge of the rest mesh.
    pub r2: f64,
    pub vertices: usize,
    pub edge_ratio: f64,
    pub dv: String,
    pub contact: bool,
    /// converged, stopped, error, violation or panic (module docs).
    pub status: String,
    pub steps: usize,
    pub steps_converged: usize,
    /// Largest converged forward Delta V/V0.
    pub dv_reached: f64,
    /// Largest kkt and vol_err over the converged steps.
    pub max_kkt: f64,
    pub max_vol_err: f64,
    /// Newton iterations over all steps.
    pub iterations: usize,
    /// Wall time of the pathway (s) and of the checks (s).
    pub seconds: f64,
    pub check_seconds: f64,
    /// Smallest lambda_min / scale over the checked steps, and their number.
    pub lambda_rel_min: Option<f64>,
    pub checked_steps: usize,
    pub saddles: usize,
    /// Largest crossings counts over the converged steps (beyond one ring, within one ring).
    pub intersections: usize,
    pub intersections_one_ring: usize,
    pub message: String,
}

/// A case's result: its table row and the per-step checks.
#[derive(Clone, Debug)]
pub struct CaseResult {
    pub row: CaseRow,
    pub steps: Vec<StepCheck>,
}

impl CaseResult {
    /// True for the statuses that mean a bug or a failed expectation.
    pub fn failed(&self) -> bool {
        matches!(
            self.row.status.as_str(),
            "violation" | "panic" | "expectation"
        )
    }
}

/// Rest mesh, topology and model of a case.
fn build_case(case: &Case) -> Result<(Mesh, Topology, Model)> {
    let mut rest = if case.mesh.squeeze > 1.0 {
        uneven_sphere(case.mesh.r2, case.mesh.seed, case.mesh.squeeze)?
    } else {
        sphere::build(case.mesh.r2, 1.0, case.mesh.seed)?
    };
    let topo = Topology::new(&rest)?;
    let geometry = case.apertures.build()?;
    aperture::label(&mut rest, geometry.as_ref());
    let model = Model::new(&rest, &topo, case.material)?;
    Ok((rest, topo, model))
}

/// Run one case with every check (module docs). Never panics: a panic inside is caught and
/// becomes the `panic` status.
pub fn run_case(case: &Case) -> CaseResult {
    let mut row = CaseRow {
        case: case.name.clone(),
        what: case.what.clone(),
        n: match case.apertures {
            ApertureSpec::Colpi { n, .. } => n,
            _ => 0,
        },
        psi: match case.apertures {
            ApertureSpec::Colpi { psi, .. } => psi.to_string(),
            _ => "-".into(),
        },
        gamma: case.material.gamma,
        f: case.material.f,
        r2: case.mesh.r2,
        vertices: 0,
        edge_ratio: 0.0,
        dv: case.dv_text.clone(),
        contact: case.pathway.contact.is_some(),
        status: String::new(),
        steps: 0,
        steps_converged: 0,
        dv_reached: 0.0,
        max_kkt: 0.0,
        max_vol_err: 0.0,
        iterations: 0,
        seconds: 0.0,
        check_seconds: 0.0,
        lambda_rel_min: None,
        checked_steps: 0,
        saddles: 0,
        intersections: 0,
        intersections_one_ring: 0,
        message: String::new(),
    };
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut row = row.clone();
        let r = run_checked(case, &mut row);
        (row, r)
    }));
    match outcome {
        Ok((r, Ok(steps))) => CaseResult { row: r, steps },
        Ok((mut r, Err(e))) => {
            r.status = "error".into();
            r.message = one_line(&e.to_string());
            CaseResult {
                row: r,
                steps: Vec::new(),
            }
        }
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            row.status = "panic".into();
            row.message = one_line(&format!("panicked: {what} (a bug: please report)"));
            CaseResult {
                row,
                steps: Vec::new(),
            }
        }
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The body of [`run_case`]: fills `row`, returns the step checks.
fn run_checked(case: &Case, row: &mut CaseRow) -> Result<Vec<StepCheck>> {
    let (rest, topo, model) = build_case(case)?;
    let stats = rest.stats(&topo);
    row.r2 = stats.r2;
    row.vertices = stats.vertices;
    row.edge_ratio = stats.edge_max / stats.edge_min;
    let t = Instant::now();
    let path = pathway::run(&model, rest.flat(), &case.pathway, true, |_, _, _| {})?;
    row.seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let analysis = analyze::analyze_pathway(&rest, &topo, &case.apertures, &path, None)?;
    let mut violations: Vec<String> = Vec::new();
    // Outputs as a run directory writes them: no NaN may reach them.
    let mut rows = rundir::rows(&model, &path, &path.all_shapes);
    for (r, a) in rows.iter_mut().zip(&analysis.steps) {
        r.set_descriptors(a);
    }
    if let Err(e) = rundir::csv_bytes(Path::new("pathway.csv"), &rows) {
        violations.push(format!("pathway.csv: {e}"));
    }
    for a in std::iter::once(&analysis.rest).chain(&analysis.steps) {
        if let Err(e) = a.json_bytes(Path::new(&format!("{}.json", a.shape))) {
            violations.push(e.to_string());
            break;
        }
    }
    let mut contact = match &case.pathway.contact {
        Some(o) => Some(Contact::from_model(&model, &model.x_rest, *o)?),
        None => None,
    };
    let tol = case.pathway.tolerances;
    let mut ws = Workspace::new(&model);
    let mut checks = Vec::with_capacity(path.steps.len());
    for ((s, x), a) in path.steps.iter().zip(&path.all_shapes).zip(&analysis.steps) {
        let r = &s.report;
        let v_target = model.v0 * (1.0 - s.dv);
        let mut g = vec![0.0; model.dim()];
        let mut gv = vec![0.0; model.dim()];
        model.energy_grad(x, &mut g, &mut ws);
        if let Some(c) = contact.as_mut() {
            c.energy_grad(x, &mut g);
        }
        let v = model.volume_grad(x, &mut gv);
        let (kkt_recheck, _) = kkt_residual(&model, &g, &gv, v);
        let vol_err_recheck = (v - v_target).abs() / model.v0;
        let lambda = if r.converged && r.contact_pairs == 0 {
            let so = lowest_tangent_eigenvalue(&model, x, r.mu)?;
            Some(so)
        } else {
            None
        };
        let (strain_min, strain_max) = strain_range(&model, x);
        let check = StepCheck {
            case: case.name.clone(),
            direction: s.direction.name().into(),
            dv: s.dv,
            converged: r.converged,
            stop: format!("{:?}", r.stop).to_lowercase(),
            iterations: r.iterations,
            seconds: r.seconds,
            kkt: r.kkt,
            kkt_recheck,
            vol_err: r.vol_err,
            vol_err_recheck,
            lambda_rel: lambda.map(|l| l.relative()),
            asphericity: asphericity(&model.faces, x),
            inverted_regions: inverted_regions(&model.faces, &model.edges, x),
            contact_pairs: r.contact_pairs,
            strain_min,
            strain_max,
            min_area_ratio: min_area_ratio(&model, x),
            intersections: a.descriptors.intersections - a.descriptors.intersections_one_ring,
            intersections_one_ring: a.descriptors.intersections_one_ring,
        };
        if r.converged {
            let kkt_ok = kkt_recheck <= RECHECK_SLACK * tol.kkt;
            let vol_ok = vol_err_recheck <= RECHECK_SLACK * tol.volume + 1e-15;
            if !(kkt_ok && vol_ok) {
                violations.push(format!(
                    "dv {} is marked converged but its recomputed residuals are kkt {:.2e}, \
                     vol_err {:.2e} (tolerances {:.0e}, {:.0e})",
                    s.dv, kkt_recheck, vol_err_recheck, tol.kkt, tol.volume
                ));
            }
            if let Some(l) = lambda.filter(|l| l.is_saddle()) {
                violations.push(format!(
                    "dv {} is marked converged but is a saddle: lowest tangent eigenvalue \
                     {:.2e} of the scale {:.2e}",
                    s.dv,
                    l.relative(),
                    l.scale
                ));
            }
        }
        let finite = [
            r.kkt,
            r.vol_err,
            r.mu,
            r.energy.total(),
            r.e_contact,
            kkt_recheck,
            vol_err_recheck,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite {
            violations.push(format!("dv {}: a non-finite residual or energy", s.dv));
        }
        checks.push(check);
    }
    row.check_seconds = t.elapsed().as_secs_f64();
    summarize(case, &path, &checks, &model, row, violations);
    Ok(checks)
}

/// Fill the status, totals and message of a row from the step checks.
fn summarize(
    case: &Case,
    path: &Pathway,
    checks: &[StepCheck],
    model: &Model,
    row: &mut CaseRow,
    violations: Vec<String>,
) {
    let conv: Vec<&StepCheck> = checks.iter().filter(|c| c.converged).collect();
    row.steps = checks.len();
    row.steps_converged = conv.len();
    row.dv_reached = conv
        .iter()
        .filter(|c| c.direction == Direction::Forward.name())
        .map(|c| c.dv)
        .fold(0.0, f64::max);
    row.max_kkt = conv.iter().map(|c| c.kkt).fold(0.0, f64::max);
    row.max_vol_err = conv.iter().map(|c| c.vol_err).fold(0.0, f64::max);
    row.iterations = checks.iter().map(|c| c.iterations).sum();
    let lambdas: Vec<f64> = checks.iter().filter_map(|c| c.lambda_rel).collect();
    row.checked_steps = lambdas.len();
    row.lambda_rel_min = lambdas.iter().copied().reduce(f64::min);
    row.saddles = lambdas.iter().filter(|l| **l < -SADDLE_TOL).count();
    row.intersections = conv.iter().map(|c| c.intersections).max().unwrap_or(0);
    row.intersections_one_ring = conv
        .iter()
        .map(|c| c.intersections_one_ring)
        .max()
        .unwrap_or(0);
    let mut notes: Vec<String> = Vec::new();
    if let Some(m) = &path.min_volume {
        notes.push(format!(
            "smallest volume reached: Delta V/V0 = {} ({} extra steps, stopped by {:?}: {})",
            m.dv_min,
            m.extra_steps,
            m.stopped_by,
            m.why_stopped()
        ));
    }
    let buckled_at = checks
        .windows(2)
        .find(|w| w[0].converged && w[1].converged && buckled(w[0].asphericity, w[1].asphericity))
        .map(|w| &w[1]);
    let homogeneous = case.material.f == 1.0 || matches!(case.apertures, ApertureSpec::None);
    if let (Some(b), true) = (buckled_at, homogeneous) {
        let last = conv.last().map(|c| c.inverted_regions).unwrap_or(0);
        notes.push(format!(
            "buckled by dv {} (asphericity {:.1e}); {} inverted region(s) at the last \
             converged step",
            b.dv, b.asphericity, last
        ));
    }
    if row.intersections_one_ring > 0 || row.intersections > 0 {
        notes.push(format!(
            "converged shapes cross themselves: up to {} face pairs within one ring (excluded \
             by the barrier) and {} beyond",
            row.intersections_one_ring, row.intersections
        ));
    }
    let mut failed_expect: Vec<String> = Vec::new();
    for e in &case.expect {
        match e {
            Expect::Dimple => {
                let last = conv.last().map(|c| c.inverted_regions).unwrap_or(0);
                if buckled_at.is_none() || last != 1 {
                    failed_expect.push(format!(
                        "expected a dimple: buckled {}, {} inverted region(s) at the last \
                         converged step",
                        buckled_at.is_some(),
                        last
                    ));
                }
            }
            Expect::AllConverged => {
                if conv.len() != checks.len() {
                    failed_expect.push("expected every step to converge".into());
                }
            }
        }
    }
    let first_failure = path
        .steps
        .iter()
        .zip(checks)
        .find(|(s, _)| !s.report.converged);
    if !violations.is_empty() {
        row.status = "violation".into();
        row.message = one_line(&format!("BUG: {}", violations.join("; ")));
    } else if !failed_expect.is_empty() {
        row.status = "expectation".into();
        row.message = one_line(&failed_expect.join("; "));
    } else if let Some((s, c)) = first_failure {
        row.status = "stopped".into();
        let unconverged = checks.len() - conv.len();
        let msg = format!(
            "{}; {} of {} steps unconverged{}{}",
            diagnose(model, s, c, path, case.pathway.tolerances.kkt),
            unconverged,
            checks.len(),
            if notes.is_empty() { "" } else { "; " },
            notes.join("; ")
        );
        row.message = one_line(&msg);
    } else {
        row.status = "converged".into();
        row.message = one_line(&notes.join("; "));
    }
}

/// What failed at an unconverged step and what to try (one line).
fn diagnose(
    model: &Model,
    s: &pathway::Step,
    c: &StepCheck,
    path: &Pathway,
    kkt_tol: f64,
) -> String {
    let r = &s.report;
    let how = match r.stop {
        Stop::Stalled => "the Newton solver stalled (no further decrease)",
        Stop::MaxIterations => "the Newton solver hit its iteration cap",
        Stop::NonFinite => "the energy became non-finite (a collapsed or inverted triangle)",
        Stop::Converged => "the step met the solver's test but not both tolerances",
    };
    let step = path
        .steps
        .iter()
        .filter(|t| t.direction == s.direction && t.dv < s.dv)
        .map(|t| s.dv - t.dv)
        .fold(f64::INFINITY, f64::min);
    let mut what = format!(
        "stopped at {} Delta V/V0 = {}: {} at kkt {:.2e} (tolerance {:.0e}), vol_err {:.1e}, \
         after {} iterations; edge strain {:+.0} % .. {:+.0} %, smallest triangle at {:.0} % of \
         its rest area",
        s.direction.name(),
        s.dv,
        how,
        r.kkt,
        kkt_tol,
        r.vol_err,
        r.iterations,
        100.0 * c.strain_min,
        100.0 * c.strain_max,
        100.0 * c.min_area_ratio
    );
    if r.contact_pairs > 0 {
        what.push_str(&format!(", {} contact pairs active", r.contact_pairs));
    }
    let energy = r.energy.total();
    let hint = if c.min_area_ratio < 0.15 || c.strain_min < -0.4 {
        "smaller volume steps before this volume, a finer mesh, or stiffer apertures (larger f): \
         triangles are nearly collapsed (MODEL-NOTES 6)"
            .to_string()
    } else if step.is_finite() && step < 1e-3 && energy < 1e-3 * model.material.gamma.sqrt() {
        format!(
            "a step of {step:.0e} from a nearly stress-free shape: the energy change is at the \
             rounding floor of the line search, so the relative kkt tolerance cannot be met; \
             a first step of 1e-3 or more, or a looser kkt tolerance (1e-5)"
        )
    } else if r.contact_pairs > 0 {
        "smaller volume steps here (the barrier is active); past this volume the shell may \
         have no room left to fold"
            .to_string()
    } else {
        "smaller volume steps near this volume (halve the step), or seed from the last \
         converged shape with jitter"
            .to_string()
    };
    format!("{what}. Try {hint}")
}

// ------------------------------------------------------------------------------------------
// Buckling study
// ------------------------------------------------------------------------------------------

/// Mapping of the network constants to the continuum (module docs).
pub mod classical {
    /// Poisson ratio of the triangular spring network.
    pub const NU: f64 = 1.0 / 3.0;

    /// Continuum FvK number Y R0^2 / kappa = (4/3) gamma (Y = 2 eps/sqrt 3,
    /// kappa = sqrt(3) rho / 2, eps = gamma rho / R0^2).
    pub fn gamma_continuum(gamma: f64) -> f64 {
        4.0 / 3.0 * gamma
    }

    /// Predicted Delta V/V0 at the buckling of the uniformly compressed sphere:
    /// 6 (1 - nu) / sqrt(gamma_c) = 2 sqrt(3) / sqrt(gamma).
    pub fn buckling_dv(gamma: f64) -> f64 {
        6.0 * (1.0 - NU) / gamma_continuum(gamma).sqrt()
    }

    /// Critical spherical-harmonic degree: l (l + 1) = sqrt(gamma_c).
    pub fn critical_degree(gamma: f64) -> f64 {
        0.5 * ((1.0 + 4.0 * gamma_continuum(gamma).sqrt()).sqrt() - 1.0)
    }
}

/// One gamma of the buckling study.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BucklingRow {
    pub gamma: f64,
    pub gamma_continuum: f64,
    pub r2: f64,
    pub vertices: usize,
    /// Predicted Delta V_c/V0 (classical, module docs).
    pub dv_predicted: f64,
    /// First volume of the fine sweep off the sphere (buckled, or unconverged: the jump
    /// failed there), and the last spherical one before it.
    pub dv_buckled: f64,
    pub dv_last_spherical: f64,
    /// Whether the solve at `dv_buckled` converged (into the dimple), and the first volume
    /// with a converged dimple (`dv_buckled` itself when it converged).
    pub jump_converged: bool,
    pub dv_dimple: f64,
    /// dv_buckled / dv_predicted.
    pub ratio: f64,
    /// Lowest tangent eigenvalue (relative) at the last spherical shape: positive, so the
    /// sphere was a minimum up to the jump.
    pub lambda_rel_last_spherical: f64,
    /// Energy E/rho_ex at the last sphere and at the first converged dimple.
    pub energy_before: f64,
    pub energy_after: f64,
    /// energy_before over the affine energy of a uniformly compressed continuum sphere,
    /// 4 pi R0^2 Y/(1 - nu) (Delta V/3V0)^2 = 4 pi gamma/(3 sqrt 3) (Delta V/V0)^2: checks the
    /// membrane half of the mapping (Y, nu).
    pub membrane_ratio: f64,
    pub asphericity_after: f64,
    pub inverted_regions_after: usize,
    /// Critical degree l_c and edges across a dimple, pi R0 / (l_c a).
    pub critical_degree: f64,
    pub edges_per_dimple: f64,
    pub steps: usize,
    pub all_converged: bool,
    pub seconds: f64,
}

/// The fitted scaling.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BucklingFit {
    /// Least-squares slope of ln dv_buckled against ln gamma (classical: -1/2).
    pub exponent: f64,
    /// Prefactor C of dv = C gamma^(-1/2) (least squares with the exponent fixed; classical
    /// 2 sqrt 3 = 3.46).
    pub prefactor: f64,
    pub prefactor_predicted: f64,
}

/// Run the buckling study (module docs). `progress` gets one line per gamma.
pub fn buckling_study(
    plan: &BucklingPlan,
    mut progress: impl FnMut(&str),
) -> Result<(Vec<BucklingRow>, BucklingFit)> {
    let mut rest = sphere::build(plan.r2, 1.0, plan.seed)?;
    let topo = Topology::new(&rest)?;
    aperture::label(&mut rest, ApertureSpec::None.build()?.as_ref());
    let stats = rest.stats(&topo);
    let mut rows = Vec::new();
    for &gamma in &plan.gamma {
        let t = Instant::now();
        let model = Model::new(&rest, &topo, Material { gamma, f: 1.0 })?;
        let pred = classical::buckling_dv(gamma);
        let options = |dv: Vec<f64>, stop_after_failures| PathwayOptions {
            dv,
            contact: None,
            stop_after_failures,
            ..Default::default()
        };
        // Coarse sweep in chunks until the shell has buckled (at most 3x the prediction).
        let h = plan.coarse * pred;
        let mut x = rest.flat().to_vec();
        let mut dv0 = 0.0;
        let mut bracket: Option<(f64, Vec<f64>, f64)> = None;
        let mut steps = 0;
        let mut all_converged = true;
        while bracket.is_none() && dv0 < 3.0 * pred {
            let list: Vec<f64> = (0..=5)
                .map(|k| pathway::round12(dv0 + k as f64 * h))
                .filter(|v| *v < 1.0)
                .collect();
            let p = pathway::run(&model, &x, &options(list, 1), true, |_, _, _| {})?;
            steps += p.steps.len();
            let mut last = (dv0, x.clone());
            let mut prev_asph = asphericity(&model.faces, &x);
            for (s, y) in p.steps.iter().zip(&p.all_shapes) {
                // A step that does not converge past a converged sphere is where the sphere
                // stopped being a minimum as well: the jump into the dimple failed there.
                let a = asphericity(&model.faces, y);
                if !s.report.converged || buckled(prev_asph, a) {
                    bracket = Some((last.0, last.1.clone(), s.dv));
                    break;
                }
                prev_asph = a;
                last = (s.dv, y.clone());
            }
            dv0 = last.0;
            x = last.1;
        }
        let Some((lo, x_lo, hi)) = bracket else {
            return Err(Error::Numerical(format!(
                "buckling study, gamma = {gamma}: no buckling up to Delta V/V0 = {:.3} (3x the \
                 prediction {pred:.4}); the mesh may be too coarse to resolve the dimple",
                3.0 * pred
            )));
        };
        // Fine sweep from the last spherical shape across the bracket.
        let hf = plan.fine * pred;
        let nf = ((hi - lo) / hf).ceil() as usize;
        let list: Vec<f64> = (0..=nf)
            .map(|k| pathway::round12((lo + k as f64 * hf).min(hi)))
            .collect::<Vec<_>>();
        let mut list = list;
        // A few steps past the bracket, for the dimple to converge if the jump step does not.
        for k in 1..=3 {
            list.push(pathway::round12(hi + k as f64 * hf));
        }
        list.dedup();
        let p = pathway::run(&model, &x_lo, &options(list, 3), true, |_, _, _| {})?;
        steps += p.steps.len();
        let asph: Vec<f64> = p
            .all_shapes
            .iter()
            .map(|y| asphericity(&model.faces, y))
            .collect();
        // The first step off the sphere (unconverged or buckled), and the first converged
        // buckled shape from there.
        let first = (1..p.steps.len()).find(|&k| {
            p.steps[k - 1].report.converged
                && (!p.steps[k].report.converged || buckled(asph[k - 1], asph[k]))
        });
        let dimple = first.and_then(|f| {
            (f..p.steps.len())
                .find(|&k| p.steps[k].report.converged && asph[k] > BUCKLED_ASPHERICITY)
        });
        let (Some(k), Some(kd)) = (first, dimple) else {
            return Err(Error::Numerical(format!(
                "buckling study, gamma = {gamma}: the fine sweep from {lo} to {hi} reached no \
                 converged dimple; try a smaller fine step or a finer mesh"
            )));
        };
        all_converged &= p.steps[..=kd].iter().all(|s| s.report.converged);
        let (before, jump, after) = (&p.steps[k - 1], &p.steps[k], &p.steps[kd]);
        let lambda = lowest_tangent_eigenvalue(&model, &p.all_shapes[k - 1], before.report.mu)?;
        let lc = classical::critical_degree(gamma);
        let row = BucklingRow {
            gamma,
            gamma_continuum: classical::gamma_continuum(gamma),
            r2: stats.r2,
            vertices: stats.vertices,
            dv_predicted: pred,
            dv_buckled: jump.dv,
            dv_last_spherical: before.dv,
            jump_converged: jump.report.converged,
            dv_dimple: after.dv,
            ratio: jump.dv / pred,
            lambda_rel_last_spherical: lambda.relative(),
            energy_before: before.report.energy.total(),
            energy_after: after.report.energy.total(),
            membrane_ratio: before.report.energy.total()
                / (4.0 * std::f64::consts::PI * gamma / (3.0 * 3f64.sqrt())
                    * before.dv
                    * before.dv),
            asphericity_after: asph[kd],
            inverted_regions_after: inverted_regions(&model.faces, &model.edges, &p.all_shapes[kd]),
            critical_degree: lc,
            edges_per_dimple: std::f64::consts::PI * stats.r0_over_a / lc,
            steps,
            all_converged,
            seconds: t.elapsed().as_secs_f64(),
        };
        progress(&format!(
            "buckling gamma {gamma}: predicted {:.4}, buckled at {} (ratio {:.3}), {:.1} s",
            pred, row.dv_buckled, row.ratio, row.seconds
        ));
        rows.push(row);
    }
    let fit = fit_scaling(&rows);
    Ok((rows, fit))
}

/// Least-squares exponent and prefactor of dv_buckled against gamma.
fn fit_scaling(rows: &[BucklingRow]) -> BucklingFit {
    let pts: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.gamma.ln(), r.dv_buckled.ln()))
        .collect();
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    // dv = C g^(-1/2): least squares in C of sum (dv - C g^-1/2)^2.
    let num: f64 = rows.iter().map(|r| r.dv_buckled / r.gamma.sqrt()).sum();
    let den: f64 = rows.iter().map(|r| 1.0 / r.gamma).sum();
    BucklingFit {
        exponent: sxy / sxx,
        prefactor: num / den,
        prefactor_predicted: 2.0 * 3f64.sqrt(),
    }
}

// ------------------------------------------------------------------------------------------
// The suite and its files
// ------------------------------------------------------------------------------------------

/// Everything a suite run produced.
#[derive(Clone, Debug)]
pub struct SuiteReport {
    pub cases: Vec<CaseResult>,
    pub buckling: Option<(Vec<BucklingRow>, BucklingFit)>,
    pub seconds: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
}

impl SuiteReport {
    /// Cases that failed (violations, panics, failed expectations).
    pub fn failures(&self) -> Vec<&CaseRow> {
        self.cases
            .iter()
            .filter(|c| c.failed())
            .map(|c| &c.row)
            .collect()
    }
}

/// Provenance of a suite run (`stability.json`).
#[derive(Serialize)]
struct Provenance<'a> {
    scene: &'a Path,
    quick: bool,
    git_revision: &'a str,
    pollen_version: &'a str,
    seconds: f64,
    cases: &'a [Case],
    buckling: Option<&'a BucklingPlan>,
    fit: Option<&'a BucklingFit>,
}

/// Run the suite of `scene` (read from `path`) and write `cases.csv`, `steps.csv`,
/// `buckling.csv`, `table.md` and `stability.json` into `out`, all at once at the end (each
/// to a temporary name first, renamed when all are written). `only` restricts the cases by
/// name. `progress` gets one line per case.
pub fn run_suite(
    scene: &StabilityScene,
    path: &Path,
    quick: bool,
    only: &[String],
    out: &Path,
    mut progress: impl FnMut(&str),
) -> Result<SuiteReport> {
    let start = Instant::now();
    let (mut cases, plan) = scene.resolve(path, quick)?;
    let with_buckling = only.is_empty() || only.iter().any(|o| o == "buckling");
    if !only.is_empty() {
        if let Some(m) = only
            .iter()
            .find(|o| *o != "buckling" && !cases.iter().any(|c| &c.name == *o))
        {
            return Err(Error::param(
                "only",
                m,
                "no case of this name in the scene (or 'buckling')",
            ));
        }
        cases.retain(|c| only.contains(&c.name));
    }
    let mut results = Vec::with_capacity(cases.len());
    for (i, c) in cases.iter().enumerate() {
        let r = run_case(c);
        progress(&format!(
            "[{}/{}] {}: {} ({:.1} s) {}",
            i + 1,
            cases.len(),
            c.name,
            r.row.status,
            r.row.seconds + r.row.check_seconds,
            r.row.message
        ));
        results.push(r);
    }
    let buckling = match (&plan, with_buckling) {
        (Some(p), true) => Some(buckling_study(p, &mut progress)?),
        _ => None,
    };
    let seconds = start.elapsed().as_secs_f64();
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let rows: Vec<&CaseRow> = results.iter().map(|r| &r.row).collect();
    let steps: Vec<&StepCheck> = results.iter().flat_map(|r| &r.steps).collect();
    let mut files: Vec<(PathBuf, Vec<u8>)> = Vec::new();
    let p = out.join("cases.csv");
    files.push((
        p.clone(),
        rundir::csv_bytes_nullable(&p, &rows, &["lambda_rel_min"])?,
    ));
    let p = out.join("steps.csv");
    files.push((
        p.clone(),
        rundir::csv_bytes_nullable(&p, &steps, &["lambda_rel"])?,
    ));
    if let Some((b, _)) = &buckling {
        let p = out.join("buckling.csv");
        files.push((p.clone(), rundir::csv_bytes(&p, b)?));
    }
    let p = out.join("table.md");
    files.push((
        p,
        markdown(scene, quick, &rows, buckling.as_ref(), seconds).into_bytes(),
    ));
    let p = out.join("stability.json");
    let prov = Provenance {
        scene: path,
        quick,
        git_revision: rundir::GIT_REV,
        pollen_version: env!("CARGO_PKG_VERSION"),
        seconds,
        cases: &cases,
        buckling: plan.as_ref(),
        fit: buckling.as_ref().map(|b| &b.1),
    };
    files.push((p.clone(), rundir::json_bytes(&p, &prov)?));
    rundir::write_all_atomic(&files)?;
    Ok(SuiteReport {
        cases: results,
        buckling,
        seconds,
        files: files.into_iter().map(|f| f.0).collect(),
    })
}

/// The suite's tables as markdown (what the report quotes).
fn markdown(
    scene: &StabilityScene,
    quick: bool,
    rows: &[&CaseRow],
    buckling: Option<&(Vec<BucklingRow>, BucklingFit)>,
    seconds: f64,
) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "Stability suite `{}`{} at git {} ({:.0} s). Tolerances kkt 1e-6, vol_err 1e-10; \
         lambda = lowest tangent eigenvalue / Hessian scale over the converged steps without \
         active contact (negative: a saddle).\n\n",
        scene.name,
        if quick { " (quick)" } else { "" },
        rundir::GIT_REV,
        seconds
    ));
    s.push_str(
        "| case | what | n | Psi | gamma | f | (R0/a)^2, V, edge max/min | dv | status | steps \
         conv./all | dv reached | max kkt | max vol_err | Newton it. | time (s) | lambda min | \
         saddles | crossings (1-ring / beyond) | message |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {:.0}, {}, {:.2} | {} | **{}** | {}/{} | {} | \
             {:.1e} | {:.1e} | {} | {:.1} | {} | {} | {} / {} | {} |\n",
            r.case,
            r.what,
            r.n,
            r.psi,
            r.gamma,
            r.f,
            r.r2,
            r.vertices,
            r.edge_ratio,
            r.dv,
            r.status,
            r.steps_converged,
            r.steps,
            r.dv_reached,
            r.max_kkt,
            r.max_vol_err,
            r.iterations,
            r.seconds,
            r.lambda_rel_min.map_or("-".into(), |l| format!("{l:.1e}")),
            r.saddles,
            r.intersections_one_ring,
            r.intersections,
            r.message.replace('|', "/")
        ));
    }
    if let Some((b, fit)) = buckling {
        s.push_str(&format!(
            "\nBuckling of the homogeneous shell (n = 0, f = 1, no contact, (R0/a)^2 = {:.0}, V = \
             {}): predicted Delta V_c/V0 = 2 sqrt(3)/sqrt(gamma) (Y = 2 eps/sqrt 3, kappa = \
             sqrt(3) rho/2, nu = 1/3).\n\n",
            b.first().map_or(0.0, |r| r.r2),
            b.first().map_or(0, |r| r.vertices)
        ));
        s.push_str(
            "| gamma | gamma_c = 4 gamma/3 | predicted | buckled at | last spherical | \
             measured/predicted | lambda at last sphere | E sphere / affine | E before -> after \
             | inverted regions | l_c | edges per dimple | steps | time (s) |\n",
        );
        s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for r in b {
            s.push_str(&format!(
                "| {} | {:.0} | {:.4} | {:.4}{} | {:.4} | {:.3} | {:.1e} | {:.3} | {:.3} -> {:.3} | \
                 {} | {:.1} | {:.1} | {} | {:.1} |\n",
                r.gamma,
                r.gamma_continuum,
                r.dv_predicted,
                r.dv_buckled,
                if r.jump_converged {
                    String::new()
                } else {
                    format!(" (jump unconverged; dimple at {:.4})", r.dv_dimple)
                },
                r.dv_last_spherical,
                r.ratio,
                r.lambda_rel_last_spherical,
                r.membrane_ratio,
                r.energy_before,
                r.energy_after,
                r.inverted_regions_after,
                r.critical_degree,
                r.edges_per_dimple,
                r.steps,
                r.seconds
            ));
        }
        s.push_str(&format!(
            "\nFitted exponent of Delta V_c/V0 against gamma: {:.3} (classical -0.5); prefactor \
             with the exponent fixed at -1/2: {:.3} (classical {:.3}, ratio {:.3}).\n",
            fit.exponent,
            fit.prefactor,
            fit.prefactor_predicted,
            fit.prefactor / fit.prefactor_predicted
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A homogeneous sphere model at (R0/a)^2 = r2.
    fn homogeneous(r2: f64, gamma: f64) -> (Mesh, Topology, Model) {
        let rest = sphere::build(r2, 1.0, 1).unwrap();
        let topo = Topology::new(&rest).unwrap();
        let model = Model::new(&rest, &topo, Material { gamma, f: 1.0 }).unwrap();
        (rest, topo, model)
    }

    #[test]
    fn the_classical_estimate_is_two_sqrt_three_over_sqrt_gamma() {
        for g in [1000.0, 3000.0, 1e4] {
            let dv = classical::buckling_dv(g);
            assert!((dv - 2.0 * 3f64.sqrt() / g.sqrt()).abs() < 1e-12 * dv);
            let l = classical::critical_degree(g);
            assert!((l * (l + 1.0) - classical::gamma_continuum(g).sqrt()).abs() < 1e-9);
        }
    }

    #[test]
    fn the_uneven_mesh_is_a_valid_convex_sphere_with_edge_ratio_above_three() {
        let m = uneven_sphere(30.0, 1, 2.0).unwrap();
        let topo = Topology::new(&m).unwrap();
        let st = m.stats(&topo);
        assert!(st.edge_max / st.edge_min > 3.0, "{st:?}");
        assert!(m.volume() > 0.0);
        let model = Model::new(
            &m,
            &topo,
            Material {
                gamma: 100.0,
                f: 1.0,
            },
        )
        .unwrap();
        assert!(
            model.theta0.iter().all(|t| *t > 0.0),
            "every rest hinge convex"
        );
        assert!(
            asphericity(&m.faces, m.flat()) < 1e-12,
            "vertices on a sphere"
        );
        assert_eq!(inverted_regions(&m.faces, &topo.edges, m.flat()), 0);
        let plain = sphere::build(30.0, 1.0, 1).unwrap();
        let pt = Topology::new(&plain).unwrap();
        let ps = plain.stats(&pt);
        assert!(ps.edge_max / ps.edge_min < 2.0, "{ps:?}");
    }

    #[test]
    fn a_pushed_in_cap_is_one_inverted_region() {
        let (rest, topo, _) = homogeneous(60.0, 1000.0);
        let mut x = rest.flat().to_vec();
        // Mirror the cap z > 0.8 in the plane z = 0.8: a dimple.
        for p in x.chunks_exact_mut(3) {
            if p[2] > 0.8 {
                p[2] = 1.6 - p[2];
            }
        }
        assert_eq!(inverted_regions(&rest.faces, &topo.edges, &x), 1);
        assert!(asphericity(&rest.faces, &x) > 0.02);
        // Two caps, two regions.
        for p in x.chunks_exact_mut(3) {
            if p[2] < -0.8 {
                p[2] = -1.6 - p[2];
            }
        }
        assert_eq!(inverted_regions(&rest.faces, &topo.edges, &x), 2);
    }

    #[test]
    fn the_second_order_check_sees_the_buckling_instability() {
        // A uniformly compressed homogeneous sphere is a minimum well before the classical
        // buckling volume and a saddle well past it (the rescaled sphere stays stationary up
        // to the mesh's irregularity; the check does not need stationarity).
        let gamma = 1000.0;
        let (rest, _, model) = homogeneous(30.0, gamma);
        let dv_c = classical::buckling_dv(gamma);
        let at = |dv: f64| {
            let s = (1.0 - dv).cbrt();
            let x: Vec<f64> = rest.flat().iter().map(|c| c * s).collect();
            let mut g = vec![0.0; model.dim()];
            let mut gv = vec![0.0; model.dim()];
            model.energy_grad(&x, &mut g, &mut Workspace::new(&model));
            let v = model.volume_grad(&x, &mut gv);
            let (_, mu) = kkt_residual(&model, &g, &gv, v);
            lowest_tangent_eigenvalue(&model, &x, mu).unwrap()
        };
        let before = at(0.3 * dv_c);
        let after = at(2.0 * dv_c);
        eprintln!("before {before:?}, after {after:?}");
        assert!(!before.is_saddle() && before.relative() > 0.0, "{before:?}");
        assert!(after.is_saddle(), "{after:?}");
        // At rest the six rigid motions are removed: the lowest mode is a bending one.
        let rest_check = at(0.0);
        assert!(rest_check.relative() > 1e-6, "{rest_check:?}");
    }

    #[test]
    fn the_quick_suite_runs_clean() {
        // The [quick] subset of pipeline/stability.toml (make test): coarse meshes, seconds.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipeline/stability.toml");
        let scene = StabilityScene::read(&path).unwrap();
        let out = std::env::temp_dir().join(format!("pollen-stability-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let report = run_suite(&scene, &path, true, &[], &out, |l| eprintln!("{l}")).unwrap();
        for c in &report.cases {
            let r = &c.row;
            assert!(
                r.status == "converged" || r.status == "stopped",
                "{}: {} {}",
                r.case,
                r.status,
                r.message
            );
            assert!(!r.message.contains('\n'));
            if r.status == "stopped" {
                assert!(r.message.contains("Try "), "{}: {}", r.case, r.message);
            }
            assert!(r.max_kkt <= 1e-6 && r.max_vol_err <= 1e-10, "{r:?}");
            assert_eq!(r.saddles, 0, "{r:?}");
        }
        let f1 = report
            .cases
            .iter()
            .find(|c| c.row.case == "f1_dimple")
            .unwrap();
        assert_eq!(f1.row.status, "converged", "{:?}", f1.row);
        let (rows, fit) = report.buckling.as_ref().expect("buckling study");
        assert_eq!(rows.len(), 2);
        for r in rows {
            assert!(r.lambda_rel_last_spherical > 0.0, "{r:?}");
            assert!(r.ratio > 0.5 && r.ratio < 1.3, "{r:?}");
            assert_eq!(r.inverted_regions_after, 1, "{r:?}");
        }
        assert!((fit.exponent + 0.5).abs() < 0.15, "{fit:?}");
        // No non-finite number in the CSVs (psi is a label: "inf" is the colpus).
        for f in ["cases.csv", "steps.csv", "buckling.csv"] {
            let mut r = csv::Reader::from_path(out.join(f)).unwrap();
            let header = r.headers().unwrap().clone();
            for rec in r.records() {
                for (h, v) in header.iter().zip(rec.unwrap().iter()) {
                    let bad = h != "psi" && v.parse::<f64>().is_ok_and(|x| !x.is_finite());
                    assert!(!bad, "{f}: {h} = {v}");
                }
            }
        }
        for f in ["table.md", "stability.json"] {
            assert!(!std::fs::read_to_string(out.join(f))
                .unwrap()
                .contains("NaN"));
        }
        std::fs::remove_dir_all(&out).unwrap();
    }
}
