//! Phase diagrams of the folding regimes: an (f, gamma) grid of grains dried to one target
//! volume, every point solved with a branch search, classified by measurement
//! ([`crate::analysis::classify`]) and collected in one CSV per diagram.
//!
//! # Branch search (what the SI did by hand, automatic and recorded)
//! Every point computes these branches at the target volume `dv`:
//! - `forward`: the drying pathway from the sphere in steps of `dv_step` up to
//!   `dv + overshoot`; its shape at `dv` is the first candidate and its C_n series gives the
//!   point's symmetry-breaking volume.
//! - `backward`: from the forward shape at `dv + overshoot` back to `dv` (the paper's backward
//!   sweep, over the span that can change the answer at `dv`).
//! - `jitter-<seed>`: from the forward shape at `dv - jitter_span`, every step jittered (each
//!   vertex moved uniformly in a cube of edge `jitter` a; the SI used 1/10 a or less), up to `dv`.
//! - `symmetric`: only where the forward shape at `dv` is not C_n symmetric, the pathway seeded
//!   with the smallest-f point's forward shape at the same gamma at `symmetric_from` and
//!   followed to `dv` without noise (the SI's procedure for the C3-symmetric branch). Computing
//!   it where the forward shape is symmetric would repeat the forward branch.
//!
//! The SI also varied the penalty parameter of its penalty method; the default Newton solver
//! holds the volume exactly (no penalty), so the different starts above take that role.
//! The point's answer is the lowest-energy converged branch. Branch energies within
//! `energy_tol` (relative) of each other count as one branch; a point with more than one
//! distinct branch is marked `branches_disagree`, and the gap to the next branch is recorded.
//! A point with no converged branch is written with `converged = false` and its best attempt.
//!
//! After the sweep, `pollen run` restarts every point from its grid neighbours' answers
//! ([`crate::refine`], branches `neighbour-<point>`; scene table `[refine]`), which is where a
//! point learns of a low branch that only its neighbour's search reached.
//!
//! # Files
//! `<data>/<scene>/<point>/point.json` per grid point (with its stamp: a point whose stamp is
//! unchanged is not recomputed, so a killed sweep restarts where it stopped), while a point is
//! in progress the checkpoints of its finished branches in `<point>/partial/` (a point killed
//! half-way resumes from its last finished branch, bit for bit; [`Sweep::solve_resumable`];
//! not committed, removed when the point is done), its answer's shape
//! `answer.ply` (not committed; the refinement's seeds: where one is gone, only the answer's
//! own branch is redone, [`Sweep::answer`]), the smallest-f points' seed shapes `seed.ply` (not committed: where a larger-f point needs one
//! that is gone, only the forward sweep to `symmetric_from` is redone, [`Sweep::seed`]), and, once
//! every point is done, `<data>/<scene>.csv` (one row per point), `<data>/<scene>_sections.csv`
//! (the equatorial cross-section of every answer, for the figures) and `<data>/<scene>.json`
//! (provenance: scene, git revision, mesh, wall times).

use crate::analysis::{Analyzer, Regime};
use crate::analyze;
use crate::aperture::ApertureSpec;
use crate::error::{Error, Result};
use crate::mesh::{ply, Mesh, Region, Topology};
use crate::model::{Material, Model};
use crate::pathway::{self, round12, Pathway, PathwayOptions, Step};
use crate::rundir;
use crate::scene::{NumOrStr, SceneMesh};
use crate::solve::{SolverKind, Tolerances};
use crate::study::{self, MeshInput};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A phase-diagram scene (`pipeline/phase_n<k>.toml`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseScene {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub mesh: SceneMesh,
    #[serde(default)]
    pub quick: PhaseQuick,
    pub phase: PhaseSpec,
    pub grid: PhaseGrid,
    #[serde(default)]
    pub branch: BranchSearch,
    /// Neighbour continuation after the sweep ([`crate::refine`]). Not part of the points'
    /// context: refining never invalidates a point's stamp.
    #[serde(default)]
    pub refine: RefineSpec,
}

/// The `[refine]` table of a phase scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RefineSpec {
    /// Most rounds of [`crate::refine::refine`] after `pollen run` (0: none). Round 1 tries
    /// every neighbour pair, the later ones only the pairs whose source answer changed, and the
    /// refinement stops as soon as a round changes nothing. Default 20: a low branch found at
    /// one point can travel the length of the paper's grid (8 gamma + 7 f values) before the
    /// cap; it is a safety bound, not a tuning knob.
    pub rounds: usize,
}

impl Default for RefineSpec {
    fn default() -> Self {
        RefineSpec { rounds: 20 }
    }
}

/// Quick-mode overrides (coarse mesh, coarse steps, small grid).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseQuick {
    pub r2: Option<f64>,
    pub dv_step: Option<f64>,
    pub f: Option<Vec<f64>>,
    pub gamma: Option<Vec<f64>>,
}

/// The grains of the diagram.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseSpec {
    /// Number of colpi.
    pub n: usize,
    /// A_ap/A0 (default 1/3).
    #[serde(default = "default_area")]
    pub area: NumOrStr,
    /// Aperture shape (default "inf", pole-to-pole colpi).
    #[serde(default = "default_psi")]
    pub psi: NumOrStr,
    /// Target Delta V/V0 of the diagram.
    pub dv: f64,
    /// Volume step of every sweep (default 0.01).
    #[serde(default = "default_step")]
    pub dv_step: f64,
    /// Relative stationarity tolerance (default 1e-6).
    #[serde(default = "default_kkt")]
    pub kkt_tol: f64,
    /// |V - V_target|/V0 tolerance (default 1e-10).
    #[serde(default = "default_vol")]
    pub vol_tol: f64,
    /// Self-contact on (default true).
    #[serde(default = "default_true")]
    pub contact: bool,
    /// Also follow every point's forward pathway past `dv` to the minimum achievable volume
    /// (the SI does this for n = 1; needs contact). Default false.
    #[serde(default)]
    pub min_volume: bool,
    /// Area-barrier threshold s_hat ([`crate::model::barrier`]); default
    /// [`crate::model::barrier::DEFAULT_AREA_BARRIER`], 0 switches the barrier off.
    #[serde(default = "default_area_barrier")]
    pub area_barrier: f64,
}

fn default_area_barrier() -> f64 {
    crate::model::barrier::DEFAULT_AREA_BARRIER
}

fn default_true() -> bool {
    true
}

/// The (f, gamma) grid.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseGrid {
    pub f: Vec<f64>,
    pub gamma: Vec<f64>,
}

/// Which branches every point tries (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BranchSearch {
    /// The forward sweep goes this far past `dv` and comes back (0: no backward branch).
    pub overshoot: f64,
    /// Jitter cube edge in units of a.
    pub jitter: f64,
    /// One jittered branch per seed.
    pub jitter_seeds: Vec<u64>,
    /// The jittered branches start this far before `dv`.
    pub jitter_span: f64,
    /// Follow the symmetric branch seeded from the smallest f (where the forward shape is not
    /// symmetric).
    pub symmetric: bool,
    /// Delta V/V0 at which the symmetric branch is seeded (SI: about 0.1).
    pub symmetric_from: f64,
    /// Relative energy difference below which two branches are the same.
    pub energy_tol: f64,
}

impl Default for BranchSearch {
    fn default() -> Self {
        BranchSearch {
            overshoot: 0.03,
            jitter: 0.1,
            jitter_seeds: vec![1, 2],
            jitter_span: 0.05,
            symmetric: true,
            symmetric_from: 0.1,
            energy_tol: 1e-6,
        }
    }
}

fn default_area() -> NumOrStr {
    NumOrStr::Str("1/3".into())
}
fn default_psi() -> NumOrStr {
    NumOrStr::Str("inf".into())
}
fn default_step() -> f64 {
    0.01
}
fn default_kkt() -> f64 {
    1e-6
}
fn default_vol() -> f64 {
    1e-10
}

/// Everything a point's result depends on besides (f, gamma) (hashed into its stamp).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PhaseContext {
    pub scene: String,
    pub apertures: ApertureSpec,
    pub mesh: MeshInput,
    pub dv: f64,
    pub dv_step: f64,
    pub tolerances: Tolerances,
    pub branch: BranchSearch,
    /// The f whose forward shapes seed the symmetric branch (the grid's smallest).
    pub f_seed: f64,
    /// Self-contact in every sweep (scene key `contact`, default true; see [`crate::contact`]).
    pub contact: bool,
    /// Run the minimum-volume search from the forward pathway's last shape. Not serialized when
    /// false, so that stamps of diagrams without it are those from before the option existed.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub min_volume: bool,
    /// The rule that ends the minimum-volume search ([`MIN_VOLUME_RULE`]) when `min_volume` is
    /// on, so that a change of the rule changes the stamp; absent otherwise (and in stamps from
    /// before the rule existed, whose search ran to its cap).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_volume_rule: Option<String>,
    /// Area-barrier threshold of every sweep (None: off; see [`crate::model::barrier`]).
    #[serde(default)]
    pub area_barrier: Option<f64>,
}

/// One grid point to solve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointSpec {
    pub f: f64,
    pub gamma: f64,
}

impl PointSpec {
    /// Directory name `f<f>_g<gamma>`.
    pub fn name(&self) -> String {
        format!("f{}_g{}", self.f, self.gamma)
    }
}

/// The resolved diagram: context and points (smallest f first).
#[derive(Clone, Debug)]
pub struct PhasePlan {
    pub ctx: PhaseContext,
    pub points: Vec<PointSpec>,
    pub out: PathBuf,
    pub data: PathBuf,
}

impl PhaseScene {
    /// Read a phase scene and check that it resolves in both modes.
    pub fn read(path: &Path) -> Result<PhaseScene> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let scene: PhaseScene = crate::scene::from_toml(&text).map_err(|reason| Error::Scene {
            path: path.into(),
            reason,
        })?;
        scene.plan(path, false, Path::new("data"))?;
        scene.plan(path, true, Path::new("data"))?;
        Ok(scene)
    }

    /// Resolve the scene for a mode, with outputs under `data`.
    pub fn plan(&self, path: &Path, quick: bool, data: &Path) -> Result<PhasePlan> {
        let err = |reason: String| Error::Scene {
            path: path.into(),
            reason,
        };
        let p = &self.phase;
        let q = &self.quick;
        let pick = |o: &Option<Vec<f64>>, d: &Vec<f64>| {
            if quick {
                o.clone().unwrap_or(d.clone())
            } else {
                d.clone()
            }
        };
        let fs = pick(&q.f, &self.grid.f);
        let gs = pick(&q.gamma, &self.grid.gamma);
        if fs.is_empty() || gs.is_empty() {
            return Err(err("the grid has no f or no gamma values".into()));
        }
        let r2 = if quick {
            q.r2.unwrap_or(self.mesh.r2)
        } else {
            self.mesh.r2
        };
        let dv_step = if quick {
            q.dv_step.unwrap_or(p.dv_step)
        } else {
            p.dv_step
        };
        let area = p.area.fraction().map_err(err)?;
        let psi = p.psi.psi().map_err(err)?;
        let apertures = if p.n == 0 {
            ApertureSpec::None
        } else {
            ApertureSpec::Colpi { n: p.n, area, psi }
        };
        apertures.build().map_err(|e| err(e.to_string()))?;
        if !(dv_step > 0.0 && dv_step < 0.5) {
            return Err(err(format!("dv_step = {dv_step} must lie in (0, 0.5)")));
        }
        // Quick mode moves the branch spans to the coarse step (at least one step if set).
        let mut b = self.branch.clone();
        if quick {
            let snap = |v: f64| {
                if v > 0.0 {
                    round12((v / dv_step).round().max(1.0) * dv_step)
                } else {
                    0.0
                }
            };
            b.overshoot = snap(b.overshoot);
            b.jitter_span = snap(b.jitter_span);
            b.symmetric_from = snap(b.symmetric_from);
        }
        let b = &b;
        let on_grid = |name: &str, v: f64| -> Result<()> {
            let k = (v / dv_step).round();
            if (k * dv_step - v).abs() > 1e-9 || v < 0.0 {
                return Err(err(format!(
                    "{name} = {v} is not a non-negative multiple of dv_step = {dv_step}"
                )));
            }
            Ok(())
        };
        on_grid("dv", p.dv)?;
        on_grid("overshoot", b.overshoot)?;
        on_grid("jitter_span", b.jitter_span)?;
        on_grid("symmetric_from", b.symmetric_from)?;
        if !(p.dv > 0.0 && p.dv + b.overshoot < 1.0) {
            return Err(err(format!(
                "dv = {} (plus overshoot {}) must lie in (0, 1)",
                p.dv, b.overshoot
            )));
        }
        if p.min_volume && !p.contact {
            return Err(err(
                "min_volume needs contact: without it a shell can pass through itself".into(),
            ));
        }
        if b.jitter_span > p.dv || b.symmetric_from > p.dv {
            return Err(err(
                "jitter_span and symmetric_from must not exceed dv".into()
            ));
        }
        if !(b.jitter.is_finite() && (0.0..1.0).contains(&b.jitter)) {
            return Err(err(format!("jitter = {} must lie in [0, 1)", b.jitter)));
        }
        if !(b.energy_tol.is_finite() && b.energy_tol >= 0.0) {
            return Err(err(format!("energy_tol = {} must be >= 0", b.energy_tol)));
        }
        crate::scene::check_r2("r2", r2).map_err(err)?;
        crate::scene::check_tolerances(&Tolerances {
            kkt: p.kkt_tol,
            volume: p.vol_tol,
        })
        .map_err(err)?;
        let mut points = Vec::new();
        let mut fs_sorted = fs.clone();
        fs_sorted.sort_by(f64::total_cmp);
        fs_sorted.dedup();
        if fs_sorted.len() != fs.len() {
            return Err(err("the grid repeats an f value".into()));
        }
        for &f in &fs_sorted {
            for &gamma in &gs {
                let material = Material { gamma, f };
                material.validate().map_err(|e| err(e.to_string()))?;
                points.push(PointSpec { f, gamma });
            }
        }
        Ok(PhasePlan {
            ctx: PhaseContext {
                scene: self.name.clone(),
                apertures,
                mesh: MeshInput::Sphere {
                    r2,
                    seed: self.mesh.seed,
                    symmetry: None,
                },
                dv: round12(p.dv),
                dv_step,
                tolerances: Tolerances {
                    kkt: p.kkt_tol,
                    volume: p.vol_tol,
                },
                branch: b.clone(),
                f_seed: fs_sorted[0],
                contact: p.contact,
                min_volume: p.min_volume,
                min_volume_rule: p.min_volume.then(|| MIN_VOLUME_RULE.to_string()),
                area_barrier: match p.area_barrier {
                    0.0 => None,
                    t if t.is_finite() && t > 0.0 && t < 1.0 => Some(t),
                    t => {
                        return Err(err(format!(
                            "[phase] area_barrier = {t}: the threshold is a fraction of the rest \
                             area in (0, 1), or 0 for no barrier"
                        )))
                    }
                },
            },
            points,
            out: data.join(&self.name),
            data: data.to_path_buf(),
        })
    }
}

/// True if the TOML text is a phase scene (has a `[phase]` table).
pub fn is_phase_scene(text: &str) -> bool {
    toml::from_str::<toml::Table>(text)
        .map(|t| t.contains_key("phase"))
        .unwrap_or(false)
}

/// One branch found at a point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Branch {
    /// `forward`, `backward`, `jitter-<seed>` or `symmetric`.
    pub name: String,
    /// E/rho_ex at the target volume (elastic only).
    pub energy: f64,
    pub converged: bool,
    pub kkt: f64,
    pub vol_err: f64,
    pub regime: Regime,
    /// C_n and mirror symmetry measures (R0 units).
    pub cn: f64,
    pub mirror: f64,
    pub n_closed: usize,
    pub elongation: f64,
    /// Pairs of triangles sharing no vertex that intersect (exact test): a branch whose
    /// shell passes through itself is not a physical shape and is never the answer.
    pub intersections: usize,
    /// Volume steps this branch solved and their wall time (s).
    pub steps: usize,
    pub seconds: f64,
    /// A `neighbour-<point>` branch ([`crate::refine`]): the energy E/rho_ex of the neighbour's
    /// answer it started from (at the neighbour's material): which of the neighbour's answers
    /// (it may change over the rounds) seeded this branch. Absent for the other branches.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed_energy: Option<f64>,
    /// [`crate::analysis::VERSION`] that read this branch's shape (regime, symmetry measures,
    /// closed apertures, elongation). A re-read ([`crate::reread`]) reads only the answer's
    /// branch again, so the other branches of a re-read point keep an older reading. Absent in
    /// records written before the field; [`read_point_file`] infers it from the point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub analysis_version: Option<u32>,
}

/// One loop of the equatorial cross-section of a point's answer (mesh units, centred).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SectionPath {
    pub points: Vec<[f64; 2]>,
    /// Region of segment i (from point i to i + 1).
    pub region: Vec<Region>,
    pub closed: bool,
}

/// The result at one grid point (`point.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    pub stamp: String,
    pub pollen_version: String,
    pub git_revision: String,
    /// [`crate::analysis::VERSION`] of the reading of the answer fields (regime, sizes,
    /// symmetry measures, cross-section, minimum-volume end). The stamp does not cover it: a
    /// result read by an older analysis stays cached and is brought up to date by
    /// [`crate::reread`]. Files written before the field read as 1.
    #[serde(default = "first_analysis_version")]
    pub analysis_version: u32,
    /// What a re-read by a newer analysis replaced (absent if the answer was never re-read).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reread: Option<crate::reread::Previous>,
    pub n: usize,
    pub f: f64,
    pub gamma: f64,
    pub dv: f64,
    pub regime: Regime,
    /// 2 u_z/(u_x + u_y), (u_x+u_y)/4R0 and u_z/2R0 of the answer.
    pub elongation: f64,
    pub eq_size: f64,
    pub z_size: f64,
    pub energy: f64,
    pub e_stretch: f64,
    pub e_bend: f64,
    /// Area-barrier energy of the answer (included in `energy`, the minimized objective less
    /// contact) and the faces inside the barrier's range (0: the barrier does not act).
    #[serde(default)]
    pub e_barrier: f64,
    #[serde(default)]
    pub barrier_faces: usize,
    /// Name of the branch that is the answer.
    pub branch: String,
    /// Distinct branches among the converged ones.
    pub n_branches: usize,
    /// Energy of the next distinct branch above the answer, minus the answer's.
    pub energy_gap: Option<f64>,
    pub branches_disagree: bool,
    /// First forward Delta V/V0 where the C_n measure leaves its noise floor.
    pub symmetry_breaking_dv: Option<f64>,
    pub symmetry_floor: f64,
    /// Largest Delta V/V0 at which the forward sweep converged (below `dv` if it gave up).
    pub reached_dv: f64,
    /// Minimum achievable volume as Delta V/V0 (when the scene asks for it), with why the search
    /// stopped.
    #[serde(default)]
    pub min_volume_dv: Option<f64>,
    #[serde(default)]
    pub min_volume_stop: Option<String>,
    /// The shape where the minimum-volume search ended, read like an answer (absent when the
    /// scene does not ask for the search, or it could not run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_volume_end: Option<MinVolumeEnd>,
    pub cn: f64,
    pub mirror: f64,
    pub n_closed: usize,
    /// The answer converged (kkt and volume within tolerance) and does not pass through itself.
    pub converged: bool,
    /// Self-intersecting triangle pairs of the answer (0 unless no branch was admissible).
    pub intersections: usize,
    /// Wall time of the point (s).
    pub seconds: f64,
    pub branches: Vec<Branch>,
    /// Branches that could not be started, with the reason.
    pub skipped: Vec<String>,
    pub section: Vec<SectionPath>,
    /// Branches read from the checkpoints of an interrupted solve of this point instead of
    /// being solved again ([`Sweep::solve_resumable`]), each with the git revision of the
    /// binary that solved it; empty (and absent from the file) for a point solved in one go.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resumed: Vec<String>,
}

/// The analysis version of a result file written before results recorded it.
fn first_analysis_version() -> u32 {
    1
}

/// The end of a point's minimum-volume search ([`PhaseContext::min_volume`]), the shape the
/// SI reads the monocolpate diagram from: the pathway followed "to the point of minimum
/// achievable volume or to the point where it becomes obvious that the apertures do not close".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MinVolumeEnd {
    /// Delta V/V0 of the end shape.
    pub dv: f64,
    /// Why the search ended: `condition` (the rule of [`MIN_VOLUME_RULE`] held), `rejected`
    /// (the next shape crossed itself), `min_step`, `max_dv` or `sweep_failed`
    /// ([`pathway::MinVolumeStop`]).
    pub stop: pathway::MinVolumeStop,
    /// The rule's reason, when it ended the search.
    pub condition: Option<String>,
    /// Regime of the end shape, against the point's noise floor.
    pub regime: Regime,
    pub n_closed: usize,
    /// Rim gap of every aperture in the equatorial band over a (None: no band vertices).
    pub gap_a: Vec<Option<f64>>,
    /// Azimuthal rim opening of every aperture over a (negative: crossed; None: no band
    /// vertices; [`crate::analysis::ApertureClosure::opening_a`]).
    pub opening_a: Vec<Option<f64>>,
    /// Apertures whose rims passed each other (counted closed).
    pub crossed: usize,
    pub cn: f64,
    pub mirror: f64,
    /// The interior exine is sunken (the classifier's `exine_deformed`).
    pub exine_deformed: bool,
    pub elongation: f64,
    /// E/rho_ex of the end shape (elastic and barrier, as `energy`).
    pub energy: f64,
    /// Smallest and largest edge strain (l - l0)/l0 of the end shape, and of the exine alone.
    pub strain_min: f64,
    pub strain_max: f64,
    pub exine_strain_min: Option<f64>,
    pub exine_strain_max: Option<f64>,
    /// Self-intersecting face pairs of the end shape (0 for a physical shape).
    pub intersections: usize,
    /// Converged volume steps past the diagram's volume.
    pub extra_steps: usize,
}

/// The rule that ends the minimum-volume search of a phase diagram, checked on the search's
/// start shape (the point's answer at the diagram's volume) and on every shape it converges to:
/// - every aperture closed ([`crate::analysis::CLOSED_GAP_A`] or crossed rims): the end;
/// - the widest azimuthal rim opening of the open apertures
///   ([`crate::analysis::ApertureClosure::opening_a`]) grew at each of the last
///   [`REOPEN_STEPS`] converged steps, by [`REOPEN_RISE_A`] a or more in all: the aperture has
///   passed its narrowest and is opening again, so it will not close; the end. (The opening,
///   not the rim gap: the gap also grows while rims slide past each other, which is a closure
///   in progress.)
/// - the shape has a self-intersecting face pair (within the one ring the contact term
///   excludes, where nothing stops it): not a physical shell; the end is the shape before.
///
/// The search's own limits (steps halved down to 1e-3, Delta V/V0 at most 0.9) still apply.
/// The string is part of every such point's stamp.
pub const MIN_VOLUME_RULE: &str = "all-closed | opening-rising:3:1a | self-intersection";

/// Converged steps of growing rim opening after which the minimum-volume search ends.
/// Reason: one rising step can be the rims adjusting as they come into contact; three steps
/// (0.03 in Delta V/V0) of steady rise mean the narrowest point has been passed.
pub const REOPEN_STEPS: usize = 3;

/// Total rise (over a) of the widest opening over [`REOPEN_STEPS`] that ends the search.
/// Reason: above the sub-edge wobble of jagged rims, far below a colpus mouth (17 a).
pub const REOPEN_RISE_A: f64 = 1.0;

/// The rule of [`MIN_VOLUME_RULE`], fed one shape at a time.
#[derive(Default)]
struct ClosureWatch {
    /// The widest opening (over a) of every shape seen.
    widest: Vec<f64>,
}

impl ClosureWatch {
    fn verdict(&mut self, d: &crate::analysis::Descriptors) -> pathway::Verdict {
        use pathway::Verdict;
        if d.intersections > 0 {
            return Verdict::Reject(format!(
                "{} self-intersecting face pairs ({} within one ring)",
                d.intersections, d.intersections_one_ring
            ));
        }
        let c = &d.closure;
        if c.all_closed {
            return Verdict::Stop(format!("all {} apertures closed", c.n_closed));
        }
        if let Some(w) = widest(
            c.apertures
                .iter()
                .filter(|a| !a.closed)
                .filter_map(|a| a.opening_a),
        ) {
            self.widest.push(w);
        }
        let w = &self.widest;
        if w.len() > REOPEN_STEPS {
            let tail = &w[w.len() - REOPEN_STEPS - 1..];
            let rising = tail.windows(2).all(|p| p[1] > p[0]);
            let rise = tail[REOPEN_STEPS] - tail[0];
            if rising && rise >= REOPEN_RISE_A {
                return Verdict::Stop(format!(
                    "rim opening rising for {REOPEN_STEPS} steps ({:.2} a -> {:.2} a): the \
                     apertures are opening again",
                    tail[0], tail[REOPEN_STEPS]
                ));
            }
        }
        Verdict::Continue
    }
}

/// The widest of a set of per-aperture measures (rim gaps or openings, in a): the largest
/// finite value, `None` when there is none (every aperture closed or unmeasured).
fn widest(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .reduce(f64::max)
}

/// Stamp of a point: a hash of the context, (f, gamma) and the package version (hex).
pub fn stamp(ctx: &PhaseContext, p: &PointSpec) -> String {
    crate::scene::stamp_of(&serde_json::to_string(&(ctx, p)).unwrap_or_default())
}

/// Volumes from `a` to `b` (inclusive) in steps of `h`, either direction, rounded to 12
/// decimals.
fn volumes(a: f64, b: f64, h: f64) -> Vec<f64> {
    let n = ((b - a).abs() / h).round() as usize;
    let s = if b >= a { h } else { -h };
    (0..=n).map(|k| round12(a + k as f64 * s)).collect()
}

/// The shared, read-only state of a sweep.
pub struct Sweep<'a> {
    pub ctx: &'a PhaseContext,
    pub rest: Mesh,
    pub topo: Topology,
    pub analyzer: Analyzer,
    pub rest_cn: f64,
}

impl<'a> Sweep<'a> {
    /// Build the rest mesh and analyzer of a context.
    pub fn new(ctx: &'a PhaseContext) -> Result<Sweep<'a>> {
        let (rest, topo, _, _) = study::rest_mesh(&ctx.mesh, &ctx.apertures)?;
        let analyzer = Analyzer::new(&rest, &topo, analyze::layout(&ctx.apertures)?)?;
        let rest_cn = analyze::describe(&analyzer, "rest shape", rest.flat())?
            .symmetry
            .cn;
        Ok(Sweep {
            ctx,
            rest,
            topo,
            analyzer,
            rest_cn,
        })
    }

    fn options(&self, dv: Vec<f64>, save: Vec<f64>) -> PathwayOptions {
        let mut o = PathwayOptions {
            dv,
            solver: SolverKind::Newton,
            tolerances: self.ctx.tolerances,
            save,
            ..Default::default()
        };
        if !self.ctx.contact {
            o.contact = None;
        }
        o.area_barrier = self.ctx.area_barrier;
        o
    }

    /// A branch sweep; a sweep that cannot start (e.g. the self-contact term refuses a start
    /// shape that crosses itself) is recorded in `skipped` instead of failing the point.
    fn branch_run(
        &self,
        name: &str,
        model: &Model,
        x0: &[f64],
        o: &PathwayOptions,
        skipped: &mut Vec<String>,
    ) -> Option<Pathway> {
        match pathway::run(model, x0, o, false, |_, _, _| {}) {
            Ok(p) => Some(p),
            Err(e) => {
                skipped.push(format!("{name}: {e}"));
                None
            }
        }
    }

    /// The forward sweep from the rest shape to `to` (every step's shape kept). Each step
    /// depends only on the steps before it, so a shorter sweep is the prefix of a longer one.
    fn forward(&self, model: &Model, to: f64) -> Result<Pathway> {
        let o = self.options(volumes(0.0, to, self.ctx.dv_step), vec![]);
        pathway::run(model, self.rest.flat(), &o, true, |_, _, _| {})
    }

    /// The seed shape a point hands to the larger-f points at its gamma (the forward shape at
    /// `symmetric_from`, as [`Sweep::solve`] returns it in [`Solved::seed`]), computed by the
    /// forward sweep up to that volume only: for a point whose result is kept but whose
    /// `seed.ply` is gone (shapes are not committed), instead of solving the point again.
    pub fn seed(&self, p: &PointSpec) -> Result<Option<Vec<f64>>> {
        let (top, _, s0) = self.search_volumes();
        if s0 > top {
            // [`Sweep::solve`]'s forward sweep stops at the overshoot and hands no seed.
            return Ok(None);
        }
        let fwd = self.forward(&self.model(p)?, s0)?;
        Ok(shape_at(&fwd, s0).cloned())
    }

    /// The volumes of the search ([`Sweep::solve`]): the overshoot's top, where the jittered
    /// restarts start, where the symmetric branch starts (each rounded to 12 decimals).
    fn search_volumes(&self) -> (f64, f64, f64) {
        let (dv, b) = (self.ctx.dv, &self.ctx.branch);
        (
            round12(dv + b.overshoot),
            round12(dv - b.jitter_span),
            round12(b.symmetric_from),
        )
    }

    /// The backward branch: from the forward shape `x_top` at the overshoot's top down to the
    /// diagram's volume.
    fn backward_run(
        &self,
        model: &Model,
        x_top: &[f64],
        skipped: &mut Vec<String>,
    ) -> Option<Pathway> {
        let (top, _, _) = self.search_volumes();
        let dv = self.ctx.dv;
        let o = self.options(volumes(top, dv, self.ctx.dv_step)[1..].to_vec(), vec![dv]);
        self.branch_run("backward", model, x_top, &o, skipped)
    }

    /// The jittered restart with seed `sd`: from the forward shape `x_j` at `dv - jitter_span`
    /// to the diagram's volume, every step's start jittered.
    fn jitter_run(
        &self,
        model: &Model,
        x_j: &[f64],
        sd: u64,
        skipped: &mut Vec<String>,
    ) -> Option<Pathway> {
        let (_, j0, _) = self.search_volumes();
        let dv = self.ctx.dv;
        let mut o = self.options(volumes(j0, dv, self.ctx.dv_step)[1..].to_vec(), vec![dv]);
        o.jitter = self.ctx.branch.jitter;
        o.seed = sd;
        self.branch_run(&jitter_name(sd), model, x_j, &o, skipped)
    }

    /// The symmetric branch: from the smallest-f forward shape `seed` at `symmetric_from` (same
    /// gamma) to the diagram's volume.
    fn symmetric_run(
        &self,
        model: &Model,
        seed: &[f64],
        skipped: &mut Vec<String>,
    ) -> Option<Pathway> {
        let (_, _, s0) = self.search_volumes();
        let dv = self.ctx.dv;
        let o = self.options(volumes(s0, dv, self.ctx.dv_step), vec![dv]);
        self.branch_run("symmetric", model, seed, &o, skipped)
    }

    /// The answer shape of a point's search result `r` computed again, for a point whose result
    /// is kept but whose `answer.ply` is gone (shapes are not committed): only the answer's own
    /// branch is redone (the forward sweep as far as that branch starts, then the branch), not
    /// the search, the other branches or the minimum-volume continuation. Every run is
    /// deterministic, so with the binary that solved the search the shape is the one it kept;
    /// it is returned only if its energy is the answer's ([`answer_matches`]). Otherwise the
    /// energy the branch reached is, or [`Recomputed::NotReached`] for an answer whose branch
    /// cannot be redone alone (`neighbour-*`), a symmetric answer without its `seed` (the
    /// smallest-f forward shape at `symmetric_from` for the same gamma, [`Sweep::seed`]) or a
    /// branch that stops short of the diagram's volume.
    pub fn answer(
        &self,
        p: &PointSpec,
        r: &PointResult,
        seed: Option<&[f64]>,
    ) -> Result<Recomputed> {
        let model = self.model(p)?;
        Ok(match self.redo_branch(p, r, seed)? {
            Some(x) if answer_matches(&model, &x, r) => Recomputed::Shape(x),
            Some(x) => Recomputed::Elsewhere(model.energy(&x).total()),
            None => Recomputed::NotReached,
        })
    }

    /// The shape that branch `r.branch` of point `p` reaches at the diagram's volume when
    /// solved again alone, without checking it against the recorded energy (that is
    /// [`Sweep::answer`]); None where the branch cannot be redone or did not reach the volume.
    pub fn redo_branch(
        &self,
        p: &PointSpec,
        r: &PointResult,
        seed: Option<&[f64]>,
    ) -> Result<Option<Vec<f64>>> {
        let model = self.model(p)?;
        let (top, j0, _) = self.search_volumes();
        let dv = self.ctx.dv;
        let mut skipped = Vec::new();
        let first =
            |path: Option<Pathway>| path.and_then(|p| p.shapes.into_iter().next()).map(|s| s.2);
        let name = r.branch.as_str();
        let x = match name {
            "forward" => shape_at(&self.forward(&model, dv)?, dv).cloned(),
            "backward" => {
                let fwd = self.forward(&model, top)?;
                first(shape_at(&fwd, top).and_then(|x| self.backward_run(&model, x, &mut skipped)))
            }
            "symmetric" => first(seed.and_then(|x| self.symmetric_run(&model, x, &mut skipped))),
            _ => match name
                .strip_prefix("jitter-")
                .and_then(|sd| sd.parse::<u64>().ok())
            {
                Some(sd) => {
                    let fwd = self.forward(&model, j0)?;
                    first(
                        shape_at(&fwd, j0)
                            .and_then(|x| self.jitter_run(&model, x, sd, &mut skipped)),
                    )
                }
                None => None,
            },
        };
        Ok(x)
    }

    /// Solve one point. `seed` is the smallest-f forward shape at `symmetric_from` for the same
    /// gamma (None at the smallest f itself).
    pub fn solve(&self, p: &PointSpec, seed: Option<&[f64]>) -> Result<Solved> {
        self.solve_resumable(p, seed, None)
    }

    /// [`Sweep::solve`] with branch checkpoints in `checkpoint` (a point's directory): every
    /// branch of the search, once finished, is written to `<checkpoint>/partial/`
    /// ([`Checkpoint`]), and a branch found there with this point's stamp is read instead of
    /// solved again. Each branch is its own pathway with a fresh solver, so a point resumed
    /// after a kill has bit for bit the answer of an uninterrupted one; the resumed branches
    /// are named in [`PointResult::resumed`] and their wall time is counted in the point's.
    /// The caller removes the checkpoints once the point's result is written.
    pub fn solve_resumable(
        &self,
        p: &PointSpec,
        seed: Option<&[f64]>,
        checkpoint: Option<&Path>,
    ) -> Result<Solved> {
        self.solve_reporting(p, seed, checkpoint, &|_| {})
    }

    /// [`Sweep::solve_resumable`] that calls `on_branch` as each branch of the search ends
    /// (solved now or read back from a checkpoint), so that a point taking hours can say how
    /// far it is.
    pub fn solve_reporting(
        &self,
        p: &PointSpec,
        seed: Option<&[f64]>,
        checkpoint: Option<&Path>,
        on_branch: &dyn Fn(BranchDone),
    ) -> Result<Solved> {
        let start = Instant::now();
        let ctx = self.ctx;
        let b = &ctx.branch;
        let dv = ctx.dv;
        let (top, j0, s0) = self.search_volumes();
        let model = self.model(p)?;
        let ck = checkpoint.map(|d| Checkpoint::new(self, d, &stamp(ctx, p)));
        let mut resumed: Vec<String> = Vec::new();
        let mut resumed_seconds = 0.0;
        // Forward: every step's shape is described for the C_n series; the shapes the search
        // goes on from are kept.
        let fwd = match ck.as_ref().and_then(Checkpoint::forward) {
            Some((f, rev)) => {
                resumed.push(format!("forward (git {rev})"));
                resumed_seconds += f.seconds;
                f
            }
            None => {
                let t = Instant::now();
                let path = self.forward(&model, top)?;
                let seconds = t.elapsed().as_secs_f64();
                let cns: Vec<(pathway::Direction, f64, bool, f64)> = path
                    .steps
                    .par_iter()
                    .zip(&path.all_shapes)
                    .map(|(s, x)| {
                        let d = analyze::describe(&self.analyzer, "forward step", x)?;
                        Ok((s.direction, s.dv, s.report.converged, d.symmetry.cn))
                    })
                    .collect::<Result<_>>()?;
                let f = Forward::of(&path, cns, &[dv, top, j0, s0], seconds);
                if let Some(c) = &ck {
                    c.write_forward(&f)
                        .unwrap_or_else(|e| c.not_written("forward", &e));
                }
                f
            }
        };
        let fwd_seconds = fwd.seconds;
        let floor = analyze::noise_floor(self.rest_cn, fwd.cns.iter().copied());
        let symmetry_breaking_dv =
            analyze::symmetry_breaking_dv(fwd.cns.iter().map(|c| (c.0, c.1, c.3)), floor);
        let mut candidates: Vec<Candidate> = Vec::new();
        let mut skipped: Vec<String> = Vec::new();
        // The furthest volume the forward sweep solved (it stops after repeated unconverged
        // steps; such a point is reported unconverged with its last shape).
        let reached_dv = fwd
            .steps
            .iter()
            .filter(|s| s.report.converged)
            .map(|s| s.dv)
            .fold(0.0, f64::max);
        match fwd.shape_at(dv) {
            Some(x) => Candidate::push(&mut candidates, "forward", &fwd.steps, x, dv, fwd_seconds),
            None => {
                let (last, x) = fwd
                    .steps
                    .last()
                    .zip(fwd.last.as_ref())
                    .ok_or_else(|| Error::Numerical(format!("{}: empty sweep", p.name())))?;
                candidates.push(Candidate {
                    name: "forward".into(),
                    x: x.clone(),
                    converged: false,
                    kkt: last.report.kkt,
                    vol_err: (last.dv - dv).abs().max(last.report.vol_err),
                    steps: fwd.steps.len(),
                    seconds: fwd_seconds,
                });
            }
        }
        // `resumed` names at most the forward sweep so far.
        let fwd_resumed = !resumed.is_empty();
        on_branch(BranchDone::of(
            "forward",
            candidates.first(),
            fwd_seconds,
            fwd_resumed,
        ));
        // A branch of the search: read from the checkpoint if it is there, else solved by
        // `run` (its pathway, or None if it could not start) and checkpointed.
        let mut branch = |name: &str,
                          candidates: &mut Vec<Candidate>,
                          skipped: &mut Vec<String>,
                          run: &mut dyn FnMut(&mut Vec<String>) -> Option<Pathway>|
         -> Result<()> {
            if let Some((c, sk, rev)) = ck.as_ref().and_then(|c| c.branch(name)) {
                resumed.push(format!("{name} (git {rev})"));
                resumed_seconds += c.as_ref().map_or(0.0, |c| c.seconds);
                let secs = c.as_ref().map_or(0.0, |c| c.seconds);
                on_branch(BranchDone::of(name, c.as_ref(), secs, true));
                skipped.extend(sk);
                candidates.extend(c);
                return Ok(());
            }
            let t = Instant::now();
            let mut sk = Vec::new();
            let path = run(&mut sk);
            let mut found = Vec::new();
            if let Some((path, (_, _, x))) =
                path.as_ref().and_then(|p| Some(p).zip(p.shapes.first()))
            {
                Candidate::push(
                    &mut found,
                    name,
                    &path.steps,
                    x,
                    dv,
                    t.elapsed().as_secs_f64(),
                );
            }
            let c = found.pop();
            if let Some(ck) = &ck {
                ck.write_branch(name, c.as_ref(), &sk)
                    .unwrap_or_else(|e| ck.not_written(name, &e));
            }
            on_branch(BranchDone::of(
                name,
                c.as_ref(),
                t.elapsed().as_secs_f64(),
                false,
            ));
            skipped.extend(sk);
            candidates.extend(c);
            Ok(())
        };
        // Backward from the overshoot.
        if b.overshoot > 0.0 {
            if let Some(x_top) = fwd.shape_at(top) {
                branch("backward", &mut candidates, &mut skipped, &mut |sk| {
                    self.backward_run(&model, x_top, sk)
                })?;
            }
        }
        // Jittered restarts.
        if b.jitter > 0.0 && b.jitter_span > 0.0 {
            if let Some(x_j) = fwd.shape_at(j0) {
                for &sd in &b.jitter_seeds {
                    branch(&jitter_name(sd), &mut candidates, &mut skipped, &mut |sk| {
                        self.jitter_run(&model, x_j, sd, sk)
                    })?;
                }
            }
        }
        // Describe every candidate once.
        let mut described = Vec::new();
        for c in &candidates {
            let d = analyze::describe(&self.analyzer, &c.name, &c.x)?;
            let cl = crate::analysis::classify_explained(&d, floor);
            described.push((d, cl));
        }
        // Symmetric branch, only where the forward answer is not symmetric.
        let forward_symmetric = described[0].1.symmetric;
        if b.symmetric && !forward_symmetric {
            if let Some(seed) = seed {
                let k = candidates.len();
                branch("symmetric", &mut candidates, &mut skipped, &mut |sk| {
                    self.symmetric_run(&model, seed, sk)
                })?;
                for c in &candidates[k..] {
                    let d = analyze::describe(&self.analyzer, "symmetric", &c.x)?;
                    let cl = crate::analysis::classify_explained(&d, floor);
                    described.push((d, cl));
                }
            }
        }
        let branches: Vec<Branch> = candidates
            .iter()
            .zip(&described)
            .map(|(c, (d, cl))| self.branch_of(&model, c, d, cl.regime))
            .collect();
        // The answer: lowest converged energy (lowest kkt if none converged).
        let best = choose(&branches);
        // Minimum achievable volume: from the answer, on past the diagram's volume.
        let mv = if ctx.min_volume && admissible(&branches[best]) {
            self.min_volume(&model, &candidates[best].x, floor, &mut skipped)?
        } else {
            MinVolumeRun::default()
        };
        let x_best = candidates[best].x.clone();
        // The answer fields are filled in by `set_answer` below.
        let mut result = PointResult {
            stamp: stamp(ctx, p),
            pollen_version: env!("CARGO_PKG_VERSION").into(),
            git_revision: rundir::GIT_REV.into(),
            analysis_version: crate::analysis::VERSION,
            reread: None,
            n: 0,
            f: p.f,
            gamma: p.gamma,
            dv,
            regime: Regime::Asymmetric,
            elongation: 0.0,
            eq_size: 0.0,
            z_size: 0.0,
            energy: 0.0,
            e_stretch: 0.0,
            e_bend: 0.0,
            e_barrier: 0.0,
            barrier_faces: 0,
            branch: String::new(),
            n_branches: 0,
            energy_gap: None,
            branches_disagree: false,
            symmetry_breaking_dv,
            symmetry_floor: floor,
            reached_dv,
            min_volume_dv: mv.dv,
            min_volume_stop: mv.stop,
            min_volume_end: mv.end,
            cn: 0.0,
            mirror: 0.0,
            n_closed: 0,
            converged: false,
            intersections: 0,
            seconds: 0.0,
            branches,
            skipped,
            section: Vec::new(),
            resumed: Vec::new(),
        };
        self.set_answer(&mut result, &model, best, &x_best)?;
        result.seconds = start.elapsed().as_secs_f64() + resumed_seconds;
        result.resumed = resumed;
        Ok(Solved {
            seed: fwd.shape_at(s0).cloned(),
            answer: x_best,
            result,
        })
    }

    /// Make branch `best` of `r`, with shape `x`, the answer: the solver's fields of `r`
    /// (branch, convergence, energies, the branch count and gap at the scene's energy
    /// tolerance) and the reading of `x` ([`Sweep::read_answer`]). The minimum-volume end is the
    /// caller's: in a scene with the search it must be run again from `x` ([`Sweep::min_volume`]).
    pub fn set_answer(
        &self,
        r: &mut PointResult,
        model: &Model,
        best: usize,
        x: &[f64],
    ) -> Result<()> {
        let parts = model.energy(x);
        for v in [parts.stretch, parts.bend] {
            if !v.is_finite() {
                return Err(Error::Numerical(format!(
                    "f{}_g{}: non-finite energy in the answer",
                    r.f, r.gamma
                )));
            }
        }
        self.read_answer(r, x)?;
        let b = &r.branches[best];
        r.branch = b.name.clone();
        r.converged = admissible(b);
        r.intersections = b.intersections;
        recount(r, self.ctx.branch.energy_tol);
        r.energy = parts.total();
        r.e_stretch = parts.stretch;
        r.e_bend = parts.bend;
        r.e_barrier = parts.barrier;
        r.barrier_faces = model.barrier_active_faces(x);
        Ok(())
    }

    /// Read branch `b` again from its shape `x` at the diagram's volume with the current
    /// analysis, against the point's noise floor `floor` as the search did: regime, symmetry
    /// measures, closed apertures, elongation, `analysis_version`. What the solver gave
    /// (energy, convergence, steps, self-intersections) stays as recorded.
    pub fn read_branch(&self, b: &mut Branch, x: &[f64], floor: f64) -> Result<()> {
        let d = analyze::describe(&self.analyzer, &b.name, x)?;
        b.regime = crate::analysis::classify_explained(&d, floor).regime;
        b.cn = d.symmetry.cn;
        b.mirror = d.symmetry.mirror;
        b.n_closed = d.closure.n_closed;
        b.elongation = d.bbox.elongation;
        b.analysis_version = Some(crate::analysis::VERSION);
        Ok(())
    }

    /// Read the answer shape `x` of `r` with the current analysis: every field the analysis
    /// gives (regime against the point's noise floor `r.symmetry_floor`, sizes, symmetry
    /// measures, closed apertures, the cross-section; `analysis_version`), and nothing the
    /// solver gives (energies, branches, convergence stay as recorded).
    pub fn read_answer(&self, r: &mut PointResult, x: &[f64]) -> Result<()> {
        let pts: Vec<[f64; 3]> = x.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let d = self.analyzer.describe(&pts)?;
        if !d.bbox.elongation.is_finite() {
            return Err(Error::Numerical(format!(
                "f{}_g{}: non-finite size of the answer",
                r.f, r.gamma
            )));
        }
        let cl = crate::analysis::classify_explained(&d, r.symmetry_floor);
        r.analysis_version = crate::analysis::VERSION;
        r.n = d.layout.n;
        r.regime = cl.regime;
        r.elongation = d.bbox.elongation;
        r.eq_size = d.bbox.eq_size;
        r.z_size = d.bbox.z_size;
        r.cn = d.symmetry.cn;
        r.mirror = d.symmetry.mirror;
        r.n_closed = d.closure.n_closed;
        r.section = d
            .section
            .loops
            .iter()
            .map(|l| SectionPath {
                points: l.points.clone(),
                region: l.region.clone(),
                closed: l.closed,
            })
            .collect();
        Ok(())
    }

    /// The continuation from the answer shape `x` past the diagram's volume towards the
    /// minimum achievable volume (scene `min_volume`, in steps of `dv_step`, ended by
    /// [`MIN_VOLUME_RULE`]): the volume it reached, what stopped it, and its end shape read like
    /// an answer against the noise floor `floor`. Empty if it could not run (the reason goes
    /// to `skipped`). Used by [`Sweep::solve`] and by [`crate::refine`] for an answer it changed.
    pub fn min_volume(
        &self,
        model: &Model,
        x: &[f64],
        floor: f64,
        skipped: &mut Vec<String>,
    ) -> Result<MinVolumeRun> {
        let mut o = self.options(vec![self.ctx.dv], vec![]);
        o.to_min_volume = Some(pathway::MinVolumeOptions {
            step: self.ctx.dv_step,
            ..Default::default()
        });
        let mut watch = ClosureWatch::default();
        let run = pathway::run_until(
            model,
            x,
            &o,
            false,
            |_, _, _| {},
            |v, x| {
                let d = analyze::describe(&self.analyzer, &format!("min-volume {v}"), x)?;
                Ok(watch.verdict(&d))
            },
        );
        match run {
            Ok(path) => match &path.min_volume {
                Some(r) => Ok(MinVolumeRun {
                    dv: Some(r.dv_min),
                    stop: Some(format!("{:?}", r.stopped_by)),
                    end: self.min_volume_end(model, &path, r, floor)?,
                }),
                None => Ok(MinVolumeRun::default()),
            },
            Err(e) => {
                skipped.push(format!("min-volume: {e}"));
                Ok(MinVolumeRun::default())
            }
        }
    }

    /// Read the end shape of a minimum-volume search (None if the search kept no shape).
    fn min_volume_end(
        &self,
        model: &Model,
        path: &Pathway,
        r: &pathway::MinVolumeReport,
        floor: f64,
    ) -> Result<Option<MinVolumeEnd>> {
        let Some((_, _, x)) = path
            .shapes
            .iter()
            .rev()
            .find(|(d, v, _)| *d == pathway::Direction::Forward && (v - r.dv_min).abs() < 1e-9)
        else {
            return Ok(None);
        };
        let d = analyze::describe(&self.analyzer, "min-volume end", x)?;
        let cl = crate::analysis::classify_explained(&d, floor);
        let energy = model.energy(x).total();
        let s = &d.strain;
        for v in [energy, d.bbox.elongation, s.min.strain, s.max.strain] {
            if !v.is_finite() {
                return Err(Error::Numerical(
                    "non-finite energy, size or strain at the minimum-volume end".into(),
                ));
            }
        }
        Ok(Some(MinVolumeEnd {
            dv: r.dv_min,
            stop: r.stopped_by,
            condition: r.condition.clone(),
            regime: cl.regime,
            n_closed: d.closure.n_closed,
            gap_a: d.closure.apertures.iter().map(|a| a.min_gap_a).collect(),
            opening_a: d.closure.apertures.iter().map(|a| a.opening_a).collect(),
            crossed: d.closure.apertures.iter().filter(|a| a.crossed).count(),
            cn: d.symmetry.cn,
            mirror: d.symmetry.mirror,
            exine_deformed: cl.exine_deformed,
            elongation: d.bbox.elongation,
            energy,
            strain_min: s.min.strain,
            strain_max: s.max.strain,
            exine_strain_min: s.exine_min,
            exine_strain_max: s.exine_max,
            intersections: d.intersections,
            extra_steps: r.extra_steps,
        }))
    }

    /// The model of a grid point (the sweep's mesh, the point's material, the scene's barrier).
    pub fn model(&self, p: &PointSpec) -> Result<Model> {
        Model::new(
            &self.rest,
            &self.topo,
            Material {
                gamma: p.gamma,
                f: p.f,
            },
        )?
        .with_area_barrier(self.ctx.area_barrier)
    }

    /// A single constrained solve at the diagram's volume from the shape `x0` with the point's
    /// `model`, classified against the point's noise floor `floor`: the branch `name`
    /// (converged or not), or None (with the reason in `skipped`) if the solve cannot start.
    /// Used by [`crate::refine`] to restart a point from a neighbour's answer.
    pub fn solve_from(
        &self,
        name: &str,
        model: &Model,
        x0: &[f64],
        floor: f64,
        skipped: &mut Vec<String>,
    ) -> Result<Option<(Branch, Vec<f64>)>> {
        let t = Instant::now();
        let dv = self.ctx.dv;
        let o = self.options(vec![dv], vec![dv]);
        let Some(path) = self.branch_run(name, model, x0, &o, skipped) else {
            return Ok(None);
        };
        let Some((_, _, x)) = path.shapes.first() else {
            return Ok(None);
        };
        let mut list = Vec::new();
        Candidate::push(
            &mut list,
            name,
            &path.steps,
            x,
            dv,
            t.elapsed().as_secs_f64(),
        );
        let Some(c) = list.pop() else {
            return Ok(None);
        };
        let d = analyze::describe(&self.analyzer, name, &c.x)?;
        let cl = crate::analysis::classify_explained(&d, floor);
        let branch = self.branch_of(model, &c, &d, cl.regime);
        Ok(Some((branch, c.x)))
    }

    /// The [`Branch`] record of a candidate with its descriptors `d` and regime.
    fn branch_of(
        &self,
        model: &Model,
        c: &Candidate,
        d: &crate::analysis::Descriptors,
        regime: Regime,
    ) -> Branch {
        Branch {
            name: c.name.clone(),
            energy: model.energy(&c.x).total(),
            converged: c.converged,
            kkt: c.kkt,
            vol_err: c.vol_err,
            regime,
            cn: d.symmetry.cn,
            mirror: d.symmetry.mirror,
            n_closed: d.closure.n_closed,
            elongation: d.bbox.elongation,
            intersections: crate::contact::self_intersections(&self.rest.faces, &c.x).len(),
            steps: c.steps,
            seconds: c.seconds,
            seed_energy: None,
            analysis_version: Some(crate::analysis::VERSION),
        }
    }
}

/// What [`Sweep::min_volume`] found: the PointResult fields `min_volume_dv`,
/// `min_volume_stop` and `min_volume_end` (all None where the continuation could not run).
/// Written (in the refinement's checkpoints) under the PointResult names, so the same fields
/// may be null ([`RESULT_NULLABLE`]).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct MinVolumeRun {
    #[serde(rename = "min_volume_dv")]
    pub dv: Option<f64>,
    #[serde(rename = "min_volume_stop")]
    pub stop: Option<String>,
    #[serde(
        rename = "min_volume_end",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub end: Option<MinVolumeEnd>,
}

impl MinVolumeRun {
    /// Put the continuation into the result `r`.
    pub fn record(self, r: &mut PointResult) {
        r.min_volume_dv = self.dv;
        r.min_volume_stop = self.stop;
        r.min_volume_end = self.end;
    }
}

/// What [`Sweep::solve`] returns.
pub struct Solved {
    pub result: PointResult,
    /// This point's forward shape at `symmetric_from` (the symmetric-branch seed for larger f at
    /// the same gamma), if the forward sweep reached it.
    pub seed: Option<Vec<f64>>,
    /// The answer's shape (flat coordinates), written as `answer.ply` so that a later pass can
    /// start the neighbouring points from it.
    pub answer: Vec<f64>,
}

/// Name of the jittered restart with seed `sd`.
fn jitter_name(sd: u64) -> String {
    format!("jitter-{sd}")
}

/// An answer shape computed again ([`Sweep::answer`]).
#[derive(Clone, Debug, PartialEq)]
pub enum Recomputed {
    /// The branch came back to the recorded energy: the answer shape.
    Shape(Vec<f64>),
    /// The branch reached the diagram's volume at another energy (E/rho_ex): a solver change
    /// since the search sent it elsewhere.
    Elsewhere(f64),
    /// The branch cannot be redone alone or did not reach the diagram's volume.
    NotReached,
}

impl Recomputed {
    /// The answer shape, if the branch came back to it.
    pub fn shape(self) -> Option<Vec<f64>> {
        match self {
            Recomputed::Shape(x) => Some(x),
            _ => None,
        }
    }
}

/// Whether the shape `x` has the answer energy of `r` under `model` (relative 1e-9): the check
/// that a stored or recomputed answer shape is the one the result describes.
pub fn answer_matches(model: &Model, x: &[f64], r: &PointResult) -> bool {
    let e = model.energy(x).total();
    (e - r.energy).abs() <= 1e-9 * r.energy.abs().max(1.0)
}

/// The shape a pathway (run with `keep_all`) reached at target `v`.
fn shape_at(path: &Pathway, v: f64) -> Option<&Vec<f64>> {
    path.steps
        .iter()
        .position(|s| (s.dv - v).abs() < 1e-9)
        .and_then(|i| path.all_shapes.get(i))
}

/// A branch's shape at the target volume with its solve report.
struct Candidate {
    name: String,
    x: Vec<f64>,
    converged: bool,
    kkt: f64,
    vol_err: f64,
    steps: usize,
    seconds: f64,
}

impl Candidate {
    /// Add the branch `name` of a pathway with `steps` and shape `x` at target `v` (if the
    /// pathway solved `v`).
    fn push(list: &mut Vec<Candidate>, name: &str, steps: &[Step], x: &[f64], v: f64, secs: f64) {
        if let Some(s) = steps.iter().find(|s| (s.dv - v).abs() < 1e-9) {
            list.push(Candidate {
                name: name.into(),
                x: x.to_vec(),
                converged: s.report.converged,
                kkt: s.report.kkt,
                vol_err: s.report.vol_err,
                steps: steps.len(),
                seconds: secs,
            });
        }
    }
}

/// What the branch search keeps of a point's forward sweep: its steps, the C_n of every step's
/// shape, the shapes at the volumes the search goes on from, and the last shape.
#[derive(Clone, Debug)]
struct Forward {
    steps: Vec<Step>,
    /// (direction, Delta V/V0, converged, C_n) per step.
    cns: Vec<(pathway::Direction, f64, bool, f64)>,
    /// (Delta V/V0, shape) at the kept volumes the sweep solved.
    shapes: Vec<(f64, Vec<f64>)>,
    last: Option<Vec<f64>>,
    seconds: f64,
}

impl Forward {
    /// Keep of `path` the shapes at `keep` (those it solved).
    fn of(
        path: &Pathway,
        cns: Vec<(pathway::Direction, f64, bool, f64)>,
        keep: &[f64],
        seconds: f64,
    ) -> Forward {
        let mut shapes: Vec<(f64, Vec<f64>)> = Vec::new();
        for &v in keep {
            if shapes.iter().all(|(u, _)| (u - v).abs() >= 1e-9) {
                if let Some(x) = shape_at(path, v) {
                    shapes.push((v, x.clone()));
                }
            }
        }
        Forward {
            steps: path.steps.clone(),
            cns,
            shapes,
            last: path.all_shapes.last().cloned(),
            seconds,
        }
    }

    /// The kept shape at `v`, if the sweep solved it.
    fn shape_at(&self, v: f64) -> Option<&Vec<f64>> {
        self.shapes
            .iter()
            .find(|(u, _)| (u - v).abs() < 1e-9)
            .map(|(_, x)| x)
    }
}

/// The forward sweep's record in a checkpoint (`partial/forward.json`; the shapes beside it).
#[derive(Serialize, Deserialize)]
struct ForwardFile {
    stamp: String,
    git_revision: String,
    seconds: f64,
    steps: Vec<Step>,
    cns: Vec<(pathway::Direction, f64, bool, f64)>,
    /// The volumes of `partial/forward-<k>.ply`, k = 0, 1, ...
    shapes: Vec<f64>,
    /// Whether `partial/forward-last.ply` holds the last shape.
    last: bool,
}

/// A finished branch's record in a checkpoint (`partial/<branch>.json`; its shape in
/// `partial/<branch>.ply` when it reached the diagram's volume).
#[derive(Serialize, Deserialize)]
struct BranchFile {
    stamp: String,
    git_revision: String,
    /// (converged, kkt, vol_err, steps, seconds) of the branch at the diagram's volume; None
    /// when it did not get there (or could not start).
    candidate: Option<(bool, f64, f64, usize, f64)>,
    /// Why it could not start, if it could not ([`PointResult::skipped`]).
    skipped: Vec<String>,
}

/// The branch checkpoints of one point in progress, in `<point>/partial/`: written as each
/// branch of [`Sweep::solve_resumable`] finishes, read back only with the point's stamp and
/// the sweep's faces (a checkpoint of another scene, mesh or version is ignored, as is an
/// unreadable one: the branch is then solved again). JSON at full precision and binary PLY,
/// so a resumed branch is bit for bit the one that was written.
struct Checkpoint<'a> {
    sweep: &'a Sweep<'a>,
    dir: PathBuf,
    stamp: String,
}

impl<'a> Checkpoint<'a> {
    fn new(sweep: &'a Sweep<'a>, point: &Path, stamp: &str) -> Checkpoint<'a> {
        Checkpoint {
            sweep,
            dir: point.join(PARTIAL_DIR),
            stamp: stamp.to_string(),
        }
    }

    /// A checkpoint that could not be written (a full disk, a non-finite number in a report)
    /// costs only the resumption of that branch: said on stderr, and the solve goes on.
    fn not_written(&self, branch: &str, e: &Error) {
        eprintln!(
            "warning: {}: checkpoint of the {branch} branch not written: {e}",
            self.dir.display()
        );
    }

    /// Write `v` as `name` atomically; a null is refused (a NaN) outside the optional fields
    /// of the records (a step's contact distance, a branch's candidate).
    fn write_json<T: Serialize>(&self, name: &str, v: &T) -> Result<()> {
        let nullable = ["contact_min_distance_a", "candidate"];
        rundir::write_json_finite(&self.dir.join(name), v, &nullable)
    }

    fn read_json<T: serde::de::DeserializeOwned>(&self, name: &str) -> Option<T> {
        rundir::read_json_record(&self.dir.join(name))
    }

    /// Write the forward record (shapes first, the JSON that names them last).
    fn write_forward(&self, f: &Forward) -> Result<()> {
        for (k, (_, x)) in f.shapes.iter().enumerate() {
            write_shape_file(self.sweep, &self.dir, &format!("forward-{k}.ply"), x)?;
        }
        if let Some(x) = &f.last {
            write_shape_file(self.sweep, &self.dir, "forward-last.ply", x)?;
        }
        self.write_json(
            "forward.json",
            &ForwardFile {
                stamp: self.stamp.clone(),
                git_revision: rundir::GIT_REV.into(),
                seconds: f.seconds,
                steps: f.steps.clone(),
                cns: f.cns.clone(),
                shapes: f.shapes.iter().map(|(v, _)| *v).collect(),
                last: f.last.is_some(),
            },
        )
    }

    /// The forward record and the revision that wrote it, if there is a whole one.
    fn forward(&self) -> Option<(Forward, String)> {
        let r: ForwardFile = self.read_json("forward.json")?;
        if r.stamp != self.stamp {
            return None;
        }
        let mut shapes = Vec::new();
        for (k, &v) in r.shapes.iter().enumerate() {
            shapes.push((
                v,
                read_shape_file(self.sweep, &self.dir, &format!("forward-{k}.ply"))?,
            ));
        }
        let last = match r.last {
            true => Some(read_shape_file(self.sweep, &self.dir, "forward-last.ply")?),
            false => None,
        };
        let f = Forward {
            steps: r.steps,
            cns: r.cns,
            shapes,
            last,
            seconds: r.seconds,
        };
        Some((f, r.git_revision))
    }

    /// Write a finished branch (its shape first).
    fn write_branch(&self, name: &str, c: Option<&Candidate>, skipped: &[String]) -> Result<()> {
        if let Some(c) = c {
            write_shape_file(self.sweep, &self.dir, &format!("{name}.ply"), &c.x)?;
        }
        self.write_json(
            &format!("{name}.json"),
            &BranchFile {
                stamp: self.stamp.clone(),
                git_revision: rundir::GIT_REV.into(),
                candidate: c.map(|c| (c.converged, c.kkt, c.vol_err, c.steps, c.seconds)),
                skipped: skipped.to_vec(),
            },
        )
    }

    /// A finished branch: its candidate (None if it did not reach the diagram's volume), its
    /// skip reasons and the revision that solved it, if there is a whole record.
    fn branch(&self, name: &str) -> Option<(Option<Candidate>, Vec<String>, String)> {
        let r: BranchFile = self.read_json(&format!("{name}.json"))?;
        if r.stamp != self.stamp {
            return None;
        }
        let c = match r.candidate {
            Some((converged, kkt, vol_err, steps, seconds)) => Some(Candidate {
                name: name.into(),
                x: read_shape_file(self.sweep, &self.dir, &format!("{name}.ply"))?,
                converged,
                kkt,
                vol_err,
                steps,
                seconds,
            }),
            None => None,
        };
        Some((c, r.skipped, r.git_revision))
    }
}

/// The directory of a point's branch checkpoints ([`Checkpoint`]), removed once the point's
/// result is written.
pub const PARTIAL_DIR: &str = "partial";

/// Remove the branch checkpoints of the point in `dir` (once its result is written).
pub fn remove_checkpoints(dir: &Path) -> Result<()> {
    rundir::remove_dir_if_present(&dir.join(PARTIAL_DIR))
}

/// Recount the distinct branches of `r` (relative energy tolerance `tol`) and the gap from the
/// lowest to the next, after branches were added.
pub fn recount(r: &mut PointResult, tol: f64) {
    let (n_branches, energy_gap) = distinct(&r.branches, tol);
    r.n_branches = n_branches;
    r.energy_gap = energy_gap;
    r.branches_disagree = n_branches > 1;
}

/// A branch that may be the answer: converged, finite, and not passing through itself.
pub fn admissible(b: &Branch) -> bool {
    b.converged && b.energy.is_finite() && b.intersections == 0
}

/// Index of the answer: the lowest energy among admissible branches, or the lowest kkt if none
/// is admissible.
fn choose(branches: &[Branch]) -> usize {
    let conv: Vec<usize> = (0..branches.len())
        .filter(|&i| admissible(&branches[i]))
        .collect();
    if conv.is_empty() {
        (0..branches.len())
            .min_by(|&a, &b| branches[a].kkt.total_cmp(&branches[b].kkt))
            .unwrap_or(0)
    } else {
        conv.into_iter()
            .min_by(|&a, &b| branches[a].energy.total_cmp(&branches[b].energy))
            .unwrap_or(0)
    }
}

/// Number of distinct admissible branch energies (relative tolerance `tol`) and the gap from
/// the lowest to the next.
fn distinct(branches: &[Branch], tol: f64) -> (usize, Option<f64>) {
    let mut e: Vec<f64> = branches
        .iter()
        .filter(|b| admissible(b))
        .map(|b| b.energy)
        .collect();
    e.sort_by(f64::total_cmp);
    let mut levels: Vec<f64> = Vec::new();
    for v in e {
        match levels.last() {
            Some(&l) if (v - l).abs() <= tol * l.abs().max(1e-12) => {}
            _ => levels.push(v),
        }
    }
    let gap = (levels.len() > 1).then(|| levels[1] - levels[0]);
    (levels.len(), gap)
}

/// What [`run`] did.
#[derive(Clone, Debug, Serialize)]
pub struct SweepReport {
    pub points: usize,
    pub computed: usize,
    pub cached: usize,
    pub seconds: f64,
    pub csv: PathBuf,
    /// Points read by an older analysis ([`stale_analysis`]).
    pub stale: Vec<String>,
}

/// The directory of a grid point's files.
pub fn point_dir(plan: &PhasePlan, p: &PointSpec) -> PathBuf {
    plan.out.join(p.name())
}

/// A cached result whose stamp matches, if any.
pub fn cached(plan: &PhasePlan, p: &PointSpec) -> Option<PointResult> {
    read_point_file(&point_dir(plan, p), &stamp(&plan.ctx, p))
}

fn write_seed(sweep: &Sweep, plan: &PhasePlan, p: &PointSpec, x: &[f64]) -> Result<()> {
    write_seed_file(sweep, &point_dir(plan, p), x)
}

fn read_seed(sweep: &Sweep, plan: &PhasePlan, p: &PointSpec) -> Option<Vec<f64>> {
    read_seed_file(sweep, &point_dir(plan, p))
}

// ---- Point files by directory, shared with the cluster path ([`crate::sweep`]: its results
// ---- live under `<sweep>/results/<id>/` instead of `<data>/<scene>/<point>/`).

/// The `point.json` in `dir` if it is readable and carries `stamp`.
pub fn read_point_file(dir: &Path, stamp: &str) -> Option<PointResult> {
    let mut r = read_stamped_result(&dir.join("point.json"), stamp)?;
    infer_branch_versions(&mut r);
    Some(r)
}

/// Fill in the [`Branch::analysis_version`] of a search result's branches recorded without one:
/// the point's own version, except after a re-read, which read only the answer's branch again
/// and left the others at the version it replaced.
fn infer_branch_versions(r: &mut PointResult) {
    let previous = r.reread.as_ref().map(|p| p.analysis_version);
    for b in &mut r.branches {
        if b.analysis_version.is_none() {
            b.analysis_version = Some(match previous {
                Some(v) if b.name != r.branch => v,
                _ => r.analysis_version,
            });
        }
    }
}

/// A point result file (`point.json`, `refined.json`) if it is readable and carries `stamp`.
pub fn read_stamped_result(path: &Path, stamp: &str) -> Option<PointResult> {
    let r: PointResult = rundir::read_json_record(path)?;
    (r.stamp == stamp).then_some(r)
}

/// Write a point's `point.json` under the plan's data directory.
pub fn write_point(plan: &PhasePlan, p: &PointSpec, r: &PointResult) -> Result<()> {
    write_point_file(&point_dir(plan, p), r)
}

/// Write `dir/point.json` atomically (full precision; NaN refused outside the nullable keys).
pub fn write_point_file(dir: &Path, r: &PointResult) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    write_result_file(&dir.join("point.json"), r)
}

/// The fields of a [`PointResult`] (and of its parts) that may be null in a file.
pub(crate) const RESULT_NULLABLE: &[&str] = &[
    "energy_gap",
    "symmetry_breaking_dv",
    "min_volume_dv",
    "min_volume_stop",
    // Inside `min_volume_end`: no rule reason (the search's own limits ended it), an aperture
    // without band vertices, no exine edge.
    "condition",
    "gap_a",
    "opening_a",
    "exine_strain_min",
    "exine_strain_max",
];

/// Write a [`PointResult`] to `path` atomically (full precision; NaN refused outside the
/// nullable keys): `point.json`, and the refinement's `refined.json`.
pub fn write_result_file(path: &Path, r: &PointResult) -> Result<()> {
    let bytes = rundir::json_bytes_finite(path, r, RESULT_NULLABLE)?;
    rundir::write_atomic(path, &bytes)
}

/// File name of a point's answer shape (not committed: `data/**/*.ply` is ignored).
pub const ANSWER_FILE: &str = "answer.ply";

/// Write a smallest-f point's seed shape `dir/seed.ply` (binary, so the f64 coordinates read
/// back exactly), under a temporary name renamed into place.
pub fn write_seed_file(sweep: &Sweep, dir: &Path, x: &[f64]) -> Result<()> {
    write_shape_file(sweep, dir, "seed.ply", x)
}

/// Write the shape `x` (on the sweep's mesh) as the binary PLY `dir/name`, atomically.
pub fn write_shape_file(sweep: &Sweep, dir: &Path, name: &str, x: &[f64]) -> Result<()> {
    let mut m = sweep.rest.clone();
    for (q, c) in m.positions.iter_mut().zip(x.chunks_exact(3)) {
        *q = [c[0], c[1], c[2]];
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let path = dir.join(name);
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    ply::write(&tmp, &m, ply::PlyFormat::BinaryLittleEndian)?;
    std::fs::rename(&tmp, &path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(&path, e)
    })
}

/// The seed shape `dir/seed.ply`, if it exists and has the sweep's faces.
pub fn read_seed_file(sweep: &Sweep, dir: &Path) -> Option<Vec<f64>> {
    read_shape_file(sweep, dir, "seed.ply")
}

/// The shape `dir/name`, if it exists, reads, and has the sweep's faces.
pub fn read_shape_file(sweep: &Sweep, dir: &Path, name: &str) -> Option<Vec<f64>> {
    let m = ply::read(&dir.join(name)).ok()?;
    (m.faces == sweep.rest.faces).then(|| m.flat().to_vec())
}

// ---- end of the point files shared with crate::sweep.

/// What a diagram run reports about a point ([`run`], [`run_subset`]).
#[derive(Debug)]
pub enum Progress<'a> {
    /// The point was solved now: its result.
    Solved(&'a PointResult),
    /// The point's stored result is up to date: nothing solved.
    UpToDate,
    /// One branch of the point's search has ended (the point goes on).
    Branch(BranchDone),
}

/// A branch of a point's search that has ended ([`Sweep::solve_reporting`]).
#[derive(Clone, Debug, PartialEq)]
pub struct BranchDone {
    /// The branch (`forward`, `backward`, `jitter-<seed>`, `symmetric`).
    pub name: String,
    /// Whether its solve converged at the diagram's volume; None if it has no shape there (it
    /// stopped before, or could not start). Admissibility (no self-intersection) is judged
    /// with the point's result.
    pub converged: Option<bool>,
    /// Its wall time in seconds (for one read back: that of the run that solved it, 0 if that
    /// run left no shape at the volume).
    pub seconds: f64,
    /// Read back from a checkpoint rather than solved now.
    pub resumed: bool,
}

impl BranchDone {
    fn of(name: &str, c: Option<&Candidate>, seconds: f64, resumed: bool) -> BranchDone {
        BranchDone {
            name: name.into(),
            converged: c.map(|c| c.converged),
            seconds,
            resumed,
        }
    }
}

/// The line a run prints for it: `forward branch converged, 10 s`, with `UNCONVERGED` or
/// `without a shape at the volume` instead of `converged`, and `(read back from its
/// checkpoint)` for one not solved now.
impl std::fmt::Display for BranchDone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let state = match self.converged {
            Some(true) => "converged",
            Some(false) => "UNCONVERGED",
            None => "without a shape at the volume",
        };
        write!(f, "{} branch {state}, {:.0} s", self.name, self.seconds)?;
        if self.resumed {
            write!(f, " (read back from its checkpoint)")?;
        }
        Ok(())
    }
}

/// Run a phase diagram: every point not yet done (in parallel over points; the smallest-f
/// points first, since they seed the symmetric branches), then the CSVs and the provenance.
/// `progress` gets (point name, what happened, points done, points in all); a point being
/// solved reports each branch as it ends, then its result.
pub fn run(
    scene_path: &Path,
    plan: &PhasePlan,
    progress: impl Fn(&str, Progress, usize, usize) + Sync,
) -> Result<SweepReport> {
    let start = Instant::now();
    let total = plan.points.len();
    let computed = solve_points(plan, &plan.points, progress)?;
    // Every point is done: collect.
    let results: Vec<PointResult> = plan
        .points
        .iter()
        .map(|p| {
            cached(plan, p).ok_or_else(|| {
                Error::Mismatch(format!(
                    "{}: point result missing after the sweep",
                    p.name()
                ))
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let results: Vec<PointResult> = best_results(plan, results.into_iter().map(Some).collect())
        .into_iter()
        .flatten()
        .collect();
    let csv = write_outputs(
        scene_path,
        plan,
        &plan.ctx.scene,
        &results,
        &[],
        start.elapsed().as_secs_f64(),
    )?;
    Ok(SweepReport {
        points: total,
        computed,
        cached: total - computed.min(total),
        seconds: start.elapsed().as_secs_f64(),
        csv,
        stale: stale_analysis(&results),
    })
}

/// Solve only the grid points with gamma >= `gamma_min` (the cheap part of a diagram first,
/// say), then collect with [`collect_partial`]: the diagram's CSVs if that completed it,
/// otherwise the `<scene>_partial` files. Never writes `<scene>.csv` for a subset.
pub fn run_subset(
    scene_path: &Path,
    plan: &PhasePlan,
    gamma_min: f64,
    progress: impl Fn(&str, Progress, usize, usize) + Sync,
) -> Result<(usize, PartialReport)> {
    let points: Vec<PointSpec> = plan
        .points
        .iter()
        .filter(|p| p.gamma >= gamma_min)
        .cloned()
        .collect();
    if points.is_empty() {
        return Err(Error::Mismatch(format!(
            "{}: no grid point has gamma >= {gamma_min}",
            plan.ctx.scene
        )));
    }
    let computed = solve_points(plan, &points, progress)?;
    Ok((computed, collect_partial(scene_path, plan)?))
}

/// Run `first` and then `rest` with one worker per rayon thread, each item one task: a worker
/// takes the next `first` item if any is left, else the first `rest` item whose key no
/// unreleased `first` item has (waiting while none is ready). A `first` item is released when
/// its task calls the `release` callback it is given (once what its dependents need exists)
/// or, at the latest, when its task ends. So the items of `rest` that depend on a `first` item
/// of their key (the seed of their gamma) start as soon as that one has handed its seed on,
/// not when all of `first` is done. After an error no task is started; the first error is
/// returned once the running tasks are finished.
fn run_keyed<P: Sync>(
    first: &[&P],
    rest: &[&P],
    key: impl Fn(&P) -> u64 + Sync,
    do_first: impl Fn(&P, &dyn Fn()) -> Result<()> + Sync,
    do_rest: impl Fn(&P) -> Result<()> + Sync,
) -> Result<()> {
    struct Queue<'a, P> {
        first: std::collections::VecDeque<&'a P>,
        rest: Vec<&'a P>,
        /// Keys with a `first` item not yet released, with their count.
        pending: std::collections::HashMap<u64, usize>,
        failed: bool,
    }
    let mut pending = std::collections::HashMap::new();
    for p in first {
        *pending.entry(key(p)).or_insert(0) += 1;
    }
    let queue = std::sync::Mutex::new(Queue {
        first: first.iter().copied().collect(),
        rest: rest.to_vec(),
        pending,
        failed: false,
    });
    let ready = std::sync::Condvar::new();
    let error: std::sync::Mutex<Option<Error>> = Default::default();
    // The next task: (item, is it a `first` one), or None when there is nothing left to start.
    let next = || -> Option<(&P, bool)> {
        let mut q = queue.lock().expect("task queue");
        loop {
            if q.failed {
                return None;
            }
            if let Some(p) = q.first.pop_front() {
                return Some((p, true));
            }
            if let Some(i) = q.rest.iter().position(|p| !q.pending.contains_key(&key(p))) {
                return Some((q.rest.remove(i), false));
            }
            if q.rest.is_empty() {
                return None;
            }
            q = ready.wait(q).expect("task queue");
        }
    };
    // Release a `first` item's key (once per task: `released`).
    let release = |p: &P, released: &std::cell::Cell<bool>| {
        if released.replace(true) {
            return;
        }
        let mut q = queue.lock().expect("task queue");
        let k = key(p);
        if let Some(n) = q.pending.get_mut(&k) {
            *n -= 1;
            if *n == 0 {
                q.pending.remove(&k);
            }
        }
        drop(q);
        ready.notify_all();
    };
    let work = || {
        while let Some((p, is_first)) = next() {
            let released = std::cell::Cell::new(false);
            let outcome = if is_first {
                do_first(p, &|| release(p, &released))
            } else {
                do_rest(p)
            };
            // A failure is recorded before the key is released, so that no dependent of a
            // failed item starts.
            if let Err(e) = outcome {
                queue.lock().expect("task queue").failed = true;
                error.lock().expect("task error").get_or_insert(e);
            }
            if is_first {
                release(p, &released);
            }
            ready.notify_all();
        }
    };
    rayon::scope(|s| {
        for _ in 0..rayon::current_num_threads().max(1) {
            s.spawn(|_| work());
        }
    });
    match error.into_inner().expect("task error") {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Solve every point of `points` (a subset of the plan's, smallest f first) that has no
/// up-to-date result: the smallest-f points first, keeping their seed shapes for the symmetric
/// branch of the others at the same gamma. Returns how many points were computed.
fn solve_points(
    plan: &PhasePlan,
    points: &[PointSpec],
    progress: impl Fn(&str, Progress, usize, usize) + Sync,
) -> Result<usize> {
    let total = points.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let sweep = Sweep::new(&plan.ctx)?;
    let f_seed = plan.ctx.f_seed;
    let (first, rest): (Vec<&PointSpec>, Vec<&PointSpec>) =
        points.iter().partition(|p| p.f == f_seed);
    let seeds: std::sync::Mutex<std::collections::HashMap<u64, Vec<f64>>> = Default::default();
    let computed = std::sync::atomic::AtomicUsize::new(0);
    let need_seed = |p: &PointSpec| {
        // The seeds are needed only if some larger-f point at this gamma is not cached.
        rest.iter()
            .any(|q| q.gamma == p.gamma && cached(plan, q).is_none())
    };
    let solve_one = |p: &PointSpec, seed: Option<Vec<f64>>| -> Result<Option<Vec<f64>>> {
        let Solved {
            result: r,
            seed: s,
            answer,
        } = sweep.solve_reporting(p, seed.as_deref(), Some(&point_dir(plan, p)), &|b| {
            progress(
                &p.name(),
                Progress::Branch(b),
                done.load(std::sync::atomic::Ordering::Relaxed),
                total,
            )
        })?;
        write_shape_file(&sweep, &point_dir(plan, p), ANSWER_FILE, &answer)?;
        write_point(plan, p, &r)?;
        remove_checkpoints(&point_dir(plan, p))?;
        computed.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        progress(&p.name(), Progress::Solved(&r), k, total);
        Ok(s)
    };
    // The smallest-f point at a gamma makes the seed of the others at that gamma, so a
    // larger-f point can start once that one has handed its seed on (early in its forward
    // sweep), not only when the whole smallest-f row is: one long seed point (gamma = 300, say)
    // would otherwise leave the other core idle (`run_keyed`; each point one task, as a point
    // costs minutes).
    let gamma_key = |p: &PointSpec| p.gamma.to_bits();
    let first_point = |p: &PointSpec, release: &dyn Fn()| -> Result<()> {
        let cached_point = cached(plan, p).is_some();
        let needs = need_seed(p);
        let reused = match (cached_point, needs) {
            (true, false) => Some(None),
            (true, true) => Some(match read_seed(&sweep, plan, p) {
                Some(x) => Some(x),
                None => {
                    // Done, but its seed shape is gone (shapes are not committed): only the
                    // forward sweep to the seed volume is redone, not the point.
                    let s = sweep.seed(p)?;
                    if let Some(x) = &s {
                        write_seed(&sweep, plan, p, x)?;
                    }
                    s
                }
            }),
            (false, _) => None,
        };
        let s = match reused {
            Some(seed) => {
                let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress(&p.name(), Progress::UpToDate, k, total);
                seed
            }
            None if needs => {
                // The seed is the forward shape at `symmetric_from`, a prefix of the point's
                // own forward sweep ([`Sweep::seed`]): made first and handed on, so that the
                // larger-f points at this gamma run beside the rest of this point's search
                // instead of after it (the gamma = 300 seed point alone takes hours).
                let s = sweep.seed(p)?;
                if let Some(x) = &s {
                    write_seed(&sweep, plan, p, x)?;
                    seeds
                        .lock()
                        .expect("seed map")
                        .insert(gamma_key(p), x.clone());
                }
                release();
                let again = solve_one(p, None)?;
                debug_assert_eq!(again, s, "{}: the seed is a prefix of the sweep", p.name());
                return Ok(());
            }
            None => solve_one(p, None)?,
        };
        if let Some(x) = s {
            seeds.lock().expect("seed map").insert(gamma_key(p), x);
        }
        Ok(())
    };
    let rest_point = |p: &PointSpec| -> Result<()> {
        if cached(plan, p).is_some() {
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(&p.name(), Progress::UpToDate, k, total);
            return Ok(());
        }
        let seed = seeds.lock().expect("seed map").get(&gamma_key(p)).cloned();
        solve_one(p, seed)?;
        Ok(())
    };
    run_keyed(&first, &rest, gamma_key, first_point, rest_point)?;
    Ok(computed.into_inner())
}

/// Columns of [`Row`] that may be empty.
const ROW_NULLABLE: &[&str] = &[
    "energy_gap",
    "min_volume_dv",
    "symmetry_breaking_dv",
    "e_forward",
    "e_backward",
    "e_jitter_min",
    "e_symmetric",
    "e_neighbour",
    "min_volume_regime",
    "min_volume_gap_a",
    "min_volume_mirror",
    "min_volume_opening_a",
    "min_volume_closed",
    "forward_regime",
    "forward_n_closed",
    "forward_elongation",
    "forward_analysis_version",
];

/// One row of `<scene>.csv`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Row {
    pub n: usize,
    pub f: f64,
    pub gamma: f64,
    pub dv: f64,
    pub regime: Regime,
    pub elongation: f64,
    pub energy: f64,
    pub n_branches: usize,
    pub energy_gap: Option<f64>,
    pub symmetry_breaking_dv: Option<f64>,
    pub converged: bool,
    pub intersections: usize,
    pub seconds: f64,
    pub reached_dv: f64,
    #[serde(default)]
    pub min_volume_dv: Option<f64>,
    pub branch: String,
    pub branches_disagree: bool,
    pub eq_size: f64,
    pub z_size: f64,
    pub n_closed: usize,
    pub cn: f64,
    pub mirror: f64,
    pub e_forward: Option<f64>,
    pub e_backward: Option<f64>,
    pub e_jitter_min: Option<f64>,
    pub e_symmetric: Option<f64>,
    /// Area-barrier energy of the answer and its faces in the barrier's range (0: the answer
    /// is a minimum of Eq. 1 alone, contact aside; see [`crate::model::barrier`]).
    #[serde(default)]
    pub e_barrier: f64,
    #[serde(default)]
    pub barrier_faces: usize,
    /// Lowest admissible `neighbour-<point>` branch ([`crate::refine`]); empty if the point was
    /// not refined.
    #[serde(default)]
    pub e_neighbour: Option<f64>,
    /// Regime, widest rim gap (over a) and mirror measure of the minimum-volume end
    /// ([`MinVolumeEnd`]); empty where the scene does not follow the pathway that far. Fig. 4
    /// draws the n = 1 diagram from this regime, as the SI does.
    #[serde(default)]
    pub min_volume_regime: Option<Regime>,
    #[serde(default)]
    pub min_volume_gap_a: Option<f64>,
    #[serde(default)]
    pub min_volume_mirror: Option<f64>,
    /// Widest azimuthal rim opening (over a; negative: crossed) at the minimum-volume end.
    #[serde(default)]
    pub min_volume_opening_a: Option<f64>,
    /// Every aperture closed (rims within 1 a or crossed) at the minimum-volume end, whatever
    /// the regime: a monocolpate colpus that shuts by one rim sliding under the other breaks
    /// the mirror symmetry and is classified asymmetric, yet it is closed.
    #[serde(default)]
    pub min_volume_closed: Option<bool>,
    /// [`crate::analysis::VERSION`] that read this row's shapes (1 in CSVs written before the
    /// column): a row below the current version was classified by an older analysis.
    #[serde(default = "first_analysis_version")]
    pub analysis_version: u32,
    /// The forward branch at the diagram's volume, as read by analysis
    /// `forward_analysis_version`: its regime, closed apertures and elongation. The forward
    /// branch is the pathway dried from the sphere in one sweep, the paper's main procedure, so
    /// these columns are the diagram that procedure alone would give (`e_forward` is its
    /// energy, empty where it is not admissible). Empty where the point has no forward branch
    /// and in CSVs written before the columns.
    #[serde(default)]
    pub forward_regime: Option<Regime>,
    #[serde(default)]
    pub forward_n_closed: Option<usize>,
    #[serde(default)]
    pub forward_elongation: Option<f64>,
    #[serde(default)]
    pub forward_analysis_version: Option<u32>,
}

impl Row {
    /// The regime Fig. 4 draws: at the minimum-volume end where the point has one, else at the
    /// diagram's volume.
    pub fn fig4_regime(&self) -> Regime {
        self.min_volume_regime.unwrap_or(self.regime)
    }
}

impl From<&PointResult> for Row {
    fn from(r: &PointResult) -> Row {
        let e = |pred: &dyn Fn(&str) -> bool| {
            r.branches
                .iter()
                .filter(|b| pred(&b.name) && admissible(b))
                .map(|b| b.energy)
                .reduce(f64::min)
        };
        let forward = r.branches.iter().find(|b| b.name == "forward");
        Row {
            n: r.n,
            f: r.f,
            gamma: r.gamma,
            dv: r.dv,
            regime: r.regime,
            elongation: r.elongation,
            energy: r.energy,
            n_branches: r.n_branches,
            energy_gap: r.energy_gap,
            symmetry_breaking_dv: r.symmetry_breaking_dv,
            converged: r.converged,
            intersections: r.intersections,
            seconds: r.seconds,
            reached_dv: r.reached_dv,
            min_volume_dv: r.min_volume_dv,
            branch: r.branch.clone(),
            branches_disagree: r.branches_disagree,
            eq_size: r.eq_size,
            z_size: r.z_size,
            n_closed: r.n_closed,
            cn: r.cn,
            mirror: r.mirror,
            e_forward: e(&|n| n == "forward"),
            e_backward: e(&|n| n == "backward"),
            e_jitter_min: e(&|n| n.starts_with("jitter")),
            e_symmetric: e(&|n| n == "symmetric"),
            e_barrier: r.e_barrier,
            barrier_faces: r.barrier_faces,
            e_neighbour: e(&|n| branch_kind(n) == "neighbour"),
            min_volume_regime: r.min_volume_end.as_ref().map(|m| m.regime),
            min_volume_gap_a: r
                .min_volume_end
                .as_ref()
                .and_then(|m| widest(m.gap_a.iter().flatten().copied())),
            min_volume_mirror: r.min_volume_end.as_ref().map(|m| m.mirror),
            min_volume_closed: r
                .min_volume_end
                .as_ref()
                .map(|m| m.n_closed == m.gap_a.len() && m.n_closed > 0),
            min_volume_opening_a: r
                .min_volume_end
                .as_ref()
                .and_then(|m| widest(m.opening_a.iter().flatten().copied())),
            analysis_version: r.analysis_version,
            forward_regime: forward.map(|b| b.regime),
            forward_n_closed: forward.map(|b| b.n_closed),
            forward_elongation: forward.map(|b| b.elongation),
            forward_analysis_version: forward.and_then(|b| b.analysis_version),
        }
    }
}

/// One point of a cross-section (`<scene>_sections.csv`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SectionRow {
    pub f: f64,
    pub gamma: f64,
    pub path: usize,
    pub closed: bool,
    pub x: f64,
    pub y: f64,
    /// Region of the segment from this point to the next (`exine`/`aperture`; the last point of
    /// a path repeats the region of its last segment).
    pub region: String,
}

/// Provenance of a diagram (`<scene>.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Provenance {
    pub scene: String,
    pub scene_file: PathBuf,
    pub pollen_version: String,
    pub git_revision: String,
    pub context: PhaseContext,
    pub points: usize,
    /// Sum of the points' wall times (s; they run two at a time) and the sweep's wall time
    /// (for a diagram put together by [`collect_partial`] from several sweeps, which has no
    /// single wall time, the sum of the points' times).
    pub point_seconds: f64,
    pub sweep_seconds: f64,
    pub unconverged: Vec<String>,
    pub branches_disagree: Vec<String>,
    /// Grid points without a result (only in a `<scene>_partial` collection; empty when the
    /// diagram is complete).
    #[serde(default)]
    pub missing: Vec<PointSpec>,
    /// Where the points' time went: wall time (s) summed over the points per branch kind
    /// (`forward`, `backward`, `jitter`, `symmetric`, `min-volume`); the rest of a point's time
    /// is set-up and analysis.
    #[serde(default)]
    pub branch_seconds: std::collections::BTreeMap<String, f64>,
    /// Points whose answers were read by an older analysis than this binary's
    /// ([`crate::analysis::VERSION`]; `pollen phase-reread` brings them up to date).
    #[serde(default)]
    pub stale_analysis: Vec<String>,
}

/// Branch kind of a branch name: `jitter-<seed>` counts as `jitter`, `neighbour-<point>` as
/// `neighbour`.
fn branch_kind(name: &str) -> &str {
    name.split_once('-')
        .filter(|(k, _)| *k == "jitter" || *k == "neighbour")
        .map_or(name, |(k, _)| k)
}

/// Wall time per branch kind summed over `results` (see [`Provenance::branch_seconds`]).
pub fn branch_seconds(results: &[PointResult]) -> std::collections::BTreeMap<String, f64> {
    let mut m = std::collections::BTreeMap::new();
    for b in results.iter().flat_map(|r| &r.branches) {
        *m.entry(branch_kind(&b.name).to_string()).or_insert(0.0) += b.seconds;
    }
    m
}

/// The results a diagram's outputs show: the refined ones ([`crate::refine`]) if a refinement of
/// exactly these search results is on disk, else the search results `search` (in plan order).
fn best_results(plan: &PhasePlan, search: Vec<Option<PointResult>>) -> Vec<Option<PointResult>> {
    let dirs: Vec<PathBuf> = plan.points.iter().map(|p| point_dir(plan, p)).collect();
    crate::refine::refined_results(&plan.points, &dirs, &plan.out, &search).unwrap_or(search)
}

/// What [`collect_partial`] found.
#[derive(Clone, Debug)]
pub struct PartialReport {
    pub points: usize,
    pub done: usize,
    /// Sum of the done points' wall times (s) and its split by branch kind.
    pub point_seconds: f64,
    pub branch_seconds: std::collections::BTreeMap<String, f64>,
    pub missing: Vec<PointSpec>,
    /// The CSV written: `<scene>.csv` when every point is done, else `<scene>_partial.csv`.
    pub csv: PathBuf,
    /// Points read by an older analysis ([`stale_analysis`]).
    pub stale: Vec<String>,
}

/// Collect the finished points of a diagram without solving anything. With every point done
/// this writes the diagram's own outputs (as [`run`] does at its end); otherwise it writes
/// `<scene>_partial.{csv,json}` and `<scene>_partial_sections.csv`, whose provenance names the
/// missing points, so a partial diagram can be drawn and reviewed but is never mistaken for the
/// finished one (the pipeline's targets are the `<scene>.csv` files). A stale partial collection
/// is removed once the diagram is complete. Error if no point is done.
pub fn collect_partial(scene_path: &Path, plan: &PhasePlan) -> Result<PartialReport> {
    let search: Vec<Option<PointResult>> = plan.points.iter().map(|p| cached(plan, p)).collect();
    let missing: Vec<PointSpec> = plan
        .points
        .iter()
        .zip(&search)
        .filter(|(_, r)| r.is_none())
        .map(|(p, _)| p.clone())
        .collect();
    let results: Vec<PointResult> = best_results(plan, search).into_iter().flatten().collect();
    if results.is_empty() {
        return Err(Error::Mismatch(format!(
            "{}: no finished point under {}",
            plan.ctx.scene,
            plan.out.display()
        )));
    }
    let seconds = results.iter().map(|r| r.seconds).sum();
    let partial = format!("{}_partial", plan.ctx.scene);
    let csv = if missing.is_empty() {
        let csv = write_outputs(scene_path, plan, &plan.ctx.scene, &results, &[], seconds)?;
        for f in [
            format!("{partial}.csv"),
            format!("{partial}_sections.csv"),
            format!("{partial}.json"),
        ] {
            let path = plan.data.join(f);
            if path.exists() {
                std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
            }
        }
        csv
    } else {
        write_outputs(scene_path, plan, &partial, &results, &missing, seconds)?
    };
    Ok(PartialReport {
        points: plan.points.len(),
        done: results.len(),
        point_seconds: seconds,
        branch_seconds: branch_seconds(&results),
        missing,
        csv,
        stale: stale_analysis(&results),
    })
}

fn region_name(r: Region) -> &'static str {
    match r {
        Region::Exine => "exine",
        Region::Aperture => "aperture",
    }
}

/// The points of `results` read by an older analysis than this binary's.
pub fn stale_analysis(results: &[PointResult]) -> Vec<String> {
    results
        .iter()
        .filter(|r| r.analysis_version < crate::analysis::VERSION)
        .map(|r| format!("f{}_g{}", r.f, r.gamma))
        .collect()
}

/// Write `<name>.csv`, `<name>_sections.csv` and `<name>.json` into the plan's data directory
/// from `results`. `name` is the scene's name for a finished diagram; [`collect_partial`]
/// writes `<scene>_partial` with the grid points not yet computed listed in `missing`. All
/// three files or none are written (atomically). Returns the CSV path.
pub fn write_outputs(
    scene_path: &Path,
    plan: &PhasePlan,
    name: &str,
    results: &[PointResult],
    missing: &[PointSpec],
    sweep_seconds: f64,
) -> Result<PathBuf> {
    let csv = plan.data.join(format!("{name}.csv"));
    let sec = plan.data.join(format!("{name}_sections.csv"));
    let prov = plan.data.join(format!("{name}.json"));
    let rows: Vec<Row> = results.iter().map(Row::from).collect();
    let mut srows = Vec::new();
    for r in results {
        for (k, l) in r.section.iter().enumerate() {
            for (i, pt) in l.points.iter().enumerate() {
                let reg = l
                    .region
                    .get(i)
                    .or(l.region.last())
                    .copied()
                    .unwrap_or(Region::Exine);
                srows.push(SectionRow {
                    f: r.f,
                    gamma: r.gamma,
                    path: k,
                    closed: l.closed,
                    x: pt[0],
                    y: pt[1],
                    region: region_name(reg).into(),
                });
            }
        }
    }
    let p = Provenance {
        scene: plan.ctx.scene.clone(),
        scene_file: scene_path.to_path_buf(),
        pollen_version: env!("CARGO_PKG_VERSION").into(),
        git_revision: rundir::GIT_REV.into(),
        context: plan.ctx.clone(),
        points: results.len(),
        point_seconds: results.iter().map(|r| r.seconds).sum(),
        sweep_seconds,
        unconverged: results
            .iter()
            .filter(|r| !r.converged)
            .map(|r| format!("f{}_g{}", r.f, r.gamma))
            .collect(),
        branches_disagree: results
            .iter()
            .filter(|r| r.branches_disagree)
            .map(|r| format!("f{}_g{}", r.f, r.gamma))
            .collect(),
        missing: missing.to_vec(),
        branch_seconds: branch_seconds(results),
        stale_analysis: stale_analysis(results),
    };
    let tables = [
        (
            csv.clone(),
            rundir::csv_bytes_nullable(&csv, &rows, ROW_NULLABLE)?,
        ),
        (sec.clone(), rundir::csv_bytes(&sec, &srows)?),
    ];
    if up_to_date_outputs(&tables, &prov, &p) {
        return Ok(csv);
    }
    std::fs::create_dir_all(&plan.data).map_err(|e| Error::io(&plan.data, e))?;
    let [t0, t1] = tables;
    rundir::write_all_atomic(&[t0, t1, (prov.clone(), rundir::json_bytes(&prov, &p)?)])?;
    Ok(csv)
}

/// True if a diagram's outputs on disk are what [`write_outputs`] would write, up to the
/// provenance's `git_revision` and `sweep_seconds`: the two CSVs byte for byte, the sidecar in
/// every other field. Such outputs are left alone, so a run that finds every point done (a
/// second `make figures`) changes no file, and the sidecar keeps naming the binary and the
/// sweep time of the run that last changed the diagram rather than a no-op's.
fn up_to_date_outputs(tables: &[(PathBuf, Vec<u8>)], prov: &Path, p: &Provenance) -> bool {
    let Ok(old_bytes) = std::fs::read(prov) else {
        return false;
    };
    let Ok(old) = serde_json::from_slice::<Provenance>(&old_bytes) else {
        return false;
    };
    let same = Provenance {
        git_revision: old.git_revision,
        sweep_seconds: old.sweep_seconds,
        ..p.clone()
    };
    tables
        .iter()
        .all(|(path, bytes)| std::fs::read(path).is_ok_and(|b| &b == bytes))
        && rundir::json_bytes(prov, &same).is_ok_and(|b| b == old_bytes)
}

/// Read a diagram's CSV.
pub fn read_csv(path: &Path) -> Result<Vec<Row>> {
    read_rows(path)
}

/// Read a diagram's sections CSV.
pub fn read_sections(path: &Path) -> Result<Vec<SectionRow>> {
    read_rows(path)
}

/// Every row of a CSV file, deserialized; errors name the file.
fn read_rows<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let named = |e: csv::Error| Error::Mismatch(format!("{}: {e}", path.display()));
    csv::Reader::from_path(path)
        .map_err(named)?
        .deserialize()
        .map(|row| row.map_err(named))
        .collect()
}

/// A branch record for tests of the answer choice (open, symmetric, no intersections).
#[cfg(test)]
pub(crate) fn test_branch(name: &str, energy: f64, converged: bool, kkt: f64) -> Branch {
    Branch {
        name: name.into(),
        energy,
        converged,
        kkt,
        vol_err: 0.0,
        regime: Regime::Open,
        cn: 0.0,
        mirror: 0.0,
        n_closed: 0,
        elongation: 1.0,
        intersections: 0,
        steps: 1,
        seconds: 0.0,
        seed_energy: None,
        analysis_version: Some(crate::analysis::VERSION),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A branch record written before `analysis_version` takes the point's version, except
    /// after a re-read, which read only the answer's branch again: the others keep the version
    /// it replaced. The CSV row's `forward_*` columns are the forward branch's reading.
    #[test]
    fn branch_readings_carry_the_analysis_that_made_them() {
        let v = crate::analysis::VERSION;
        let old_branch = |name: &str, regime: &str, n_closed: usize| {
            serde_json::json!({
                "name": name, "energy": 5.0, "converged": true, "kkt": 1e-8,
                "vol_err": 0.0, "regime": regime, "cn": 0.0, "mirror": 0.0,
                "n_closed": n_closed, "elongation": 1.6, "intersections": 0, "steps": 3,
                "seconds": 1.0
            })
        };
        let point = |reread: Option<serde_json::Value>| {
            let mut j = serde_json::json!({
                "stamp": "s", "pollen_version": "t", "git_revision": "t",
                "analysis_version": v, "n": 3, "f": 0.01, "gamma": 7000.0, "dv": 0.35,
                "regime": "asymmetric", "elongation": 1.6, "eq_size": 1.0, "z_size": 1.0,
                "energy": 5.0, "e_stretch": 2.5, "e_bend": 2.5, "branch": "backward",
                "n_branches": 2, "energy_gap": null, "branches_disagree": false,
                "symmetry_breaking_dv": null, "symmetry_floor": 1e-3, "reached_dv": 0.35,
                "cn": 0.0, "mirror": 0.0, "n_closed": 1, "converged": true,
                "intersections": 0, "seconds": 1.0,
                "branches": [old_branch("forward", "open", 0),
                             old_branch("backward", "asymmetric", 1)],
                "skipped": [], "section": []
            });
            if let Some(r) = reread {
                j["reread"] = r;
            }
            j
        };
        let dir = std::env::temp_dir().join(format!("pollen-bver-{}", std::process::id()));
        let read = |j: serde_json::Value| -> PointResult {
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(dir.join("point.json"), j.to_string()).unwrap();
            read_point_file(&dir, "s").expect("the point reads back")
        };
        let fresh = read(point(None));
        for b in &fresh.branches {
            assert_eq!(b.analysis_version, Some(v), "{}", b.name);
        }
        let row = Row::from(&fresh);
        assert_eq!(
            (
                row.forward_regime,
                row.forward_n_closed,
                row.forward_analysis_version
            ),
            (Some(Regime::Open), Some(0), Some(v))
        );
        assert_eq!((row.regime, row.n_closed), (Regime::Asymmetric, 1));
        let reread = read(point(Some(serde_json::json!({
            "analysis_version": 1, "git_revision": "t", "regime": "open",
            "elongation": 1.6, "cn": 0.0, "mirror": 0.0, "n_closed": 1, "seconds": 1.0
        }))));
        let version = |name: &str| {
            reread
                .branches
                .iter()
                .find(|b| b.name == name)
                .and_then(|b| b.analysis_version)
        };
        assert_eq!(
            version("backward"),
            Some(v),
            "the answer's branch was read again"
        );
        assert_eq!(version("forward"), Some(1), "the forward branch was not");
        assert_eq!(Row::from(&reread).forward_analysis_version, Some(1));
        let _ = std::fs::remove_dir_all(&dir);
    }
    use crate::phase::test_branch as branch;

    #[test]
    fn the_answer_is_the_lowest_converged_branch() {
        let b = vec![
            branch("forward", 10.0, true, 1e-7),
            branch("backward", 9.0, false, 1e-2),
            branch("jitter-1", 9.5, true, 1e-7),
            branch("jitter-2", 9.5 + 1e-8, true, 1e-7),
        ];
        assert_eq!(choose(&b), 2);
        let (n, gap) = distinct(&b, 1e-6);
        assert_eq!(n, 2, "9.5 and 9.5 + 1e-8 are one branch, 10 another");
        assert!((gap.unwrap() - 0.5).abs() < 1e-12);
        let none = vec![branch("a", 1.0, false, 1e-3), branch("b", 0.5, false, 1e-1)];
        assert_eq!(choose(&none), 0, "lowest kkt when nothing converged");
        assert_eq!(distinct(&none, 1e-6), (0, None));
        let mut crossed = b.clone();
        crossed[2].intersections = 3;
        crossed[3].intersections = 1;
        assert_eq!(
            choose(&crossed),
            0,
            "a self-intersecting branch is never the answer"
        );
        assert_eq!(distinct(&crossed, 1e-6).0, 1);
    }

    #[test]
    fn volume_lists_run_both_ways() {
        assert_eq!(
            volumes(0.3, 0.35, 0.01),
            vec![0.3, 0.31, 0.32, 0.33, 0.34, 0.35]
        );
        assert_eq!(volumes(0.38, 0.35, 0.01), vec![0.38, 0.37, 0.36, 0.35]);
    }

    const SCENE: &str = r#"
name = "phase_t"
[mesh]
r2 = 592.4
[quick]
r2 = 20.0
dv_step = 0.05
f = [0.1, 0.01]
gamma = [300]
[phase]
n = 3
dv = 0.35
[grid]
f = [0.01, 0.1]
gamma = [1000, 7000]
"#;

    #[test]
    fn scenes_plan_points_smallest_f_first() {
        let s: PhaseScene = toml::from_str(SCENE).unwrap();
        let full = s.plan(Path::new("t.toml"), false, Path::new("d")).unwrap();
        assert_eq!(full.points.len(), 4);
        assert_eq!(full.ctx.f_seed, 0.01);
        assert_eq!(full.points[0].name(), "f0.01_g1000");
        assert_eq!(full.out, Path::new("d/phase_t"));
        let quick = s.plan(Path::new("t.toml"), true, Path::new("d")).unwrap();
        assert_eq!(quick.points.len(), 2);
        assert_eq!(quick.points[0].f, 0.01, "sorted by f");
        assert_eq!(quick.ctx.dv_step, 0.05);
        assert_eq!(
            quick.ctx.branch.overshoot, 0.05,
            "0.03 snapped to one coarse step"
        );
        assert_ne!(
            stamp(&full.ctx, &full.points[0]),
            stamp(&quick.ctx, &quick.points[0])
        );
        assert!(is_phase_scene(SCENE));
        assert!(!is_phase_scene("name = 'x'\n[mesh]\nr2 = 1\n"));
    }

    #[test]
    fn bad_phase_scenes_are_named() {
        let plan = |t: &str| {
            let s: PhaseScene = toml::from_str(t).unwrap();
            s.plan(Path::new("x.toml"), false, Path::new("d"))
                .unwrap_err()
                .to_string()
        };
        let off_grid = SCENE.replace("dv = 0.35", "dv = 0.355");
        assert!(plan(&off_grid).contains("not a non-negative multiple"));
        let bad_f = SCENE.replace("f = [0.01, 0.1]", "f = [0.01, 1.5]");
        assert!(plan(&bad_f).contains("1.5"), "{}", plan(&bad_f));
        let repeated = SCENE.replace("f = [0.01, 0.1]", "f = [0.1, 0.1]");
        assert!(plan(&repeated).contains("repeats"));
        let no_contact = SCENE.replace(
            "dv = 0.35\n",
            "dv = 0.35\ncontact = false\nmin_volume = true\n",
        );
        assert!(
            plan(&no_contact).contains("needs contact"),
            "{}",
            plan(&no_contact)
        );
    }

    /// The widest measure keeps signed values (a crossed rim is negative), skips NaN and
    /// infinities, and is absent when nothing is measured.
    #[test]
    fn the_widest_measure_is_the_largest_finite_one() {
        assert_eq!(widest([-0.4, -2.0]), Some(-0.4));
        assert_eq!(widest([f64::NAN, 3.5, f64::INFINITY, 1.0]), Some(3.5));
        assert_eq!(widest([f64::NAN]), None);
        assert_eq!(widest(std::iter::empty()), None);
    }

    /// The closure rule on descriptors of the rest sphere (n = 1, coarse) with its opening and
    /// closure set by hand: closed stops, an opening rising by >= 1 a over 3 steps stops, a smaller
    /// or interrupted rise does not, a self-intersection rejects.
    #[test]
    fn the_closure_watch_follows_its_rule() {
        use pathway::Verdict;
        let s: PhaseScene = toml::from_str(&SCENE.replace("n = 3", "n = 1")).unwrap();
        let plan = s.plan(Path::new("t.toml"), true, Path::new("d")).unwrap();
        let sweep = Sweep::new(&plan.ctx).unwrap();
        let rest = analyze::describe(&sweep.analyzer, "rest", sweep.rest.flat()).unwrap();
        assert_eq!(rest.closure.apertures.len(), 1);
        let at = |gap: f64| {
            let mut d = rest.clone();
            d.closure.apertures[0].opening_a = Some(gap);
            d
        };
        let feed = |gaps: &[f64]| {
            let mut w = ClosureWatch::default();
            gaps.iter().map(|&g| w.verdict(&at(g))).collect::<Vec<_>>()
        };
        let stops = |v: &[Verdict]| v.iter().filter(|v| **v != Verdict::Continue).count();
        // Narrowing, then rising 0.4 a per step for three steps: stops at the third rise only.
        let v = feed(&[9.0, 6.0, 5.0, 5.4, 5.8, 6.2]);
        assert_eq!(stops(&v[..5]), 0, "{v:?}");
        assert!(
            matches!(&v[5], Verdict::Stop(w) if w.contains("rising")),
            "{v:?}"
        );
        // Rising by less than 1 a in all, or with a dip in between: no stop.
        assert_eq!(stops(&feed(&[5.0, 5.2, 5.4, 5.6, 5.8])), 0);
        assert_eq!(stops(&feed(&[5.0, 6.0, 5.9, 7.0, 8.0])), 0);
        // All apertures closed: stop at once.
        let mut closed = at(0.5);
        closed.closure.apertures[0].closed = true;
        closed.closure.n_closed = 1;
        closed.closure.all_closed = true;
        let mut w = ClosureWatch::default();
        assert!(matches!(w.verdict(&closed), Verdict::Stop(m) if m.contains("closed")));
        // A shape that crosses itself is rejected, closed or not.
        closed.intersections = 2;
        assert!(matches!(w.verdict(&closed), Verdict::Reject(_)));
    }

    /// n = 1 with the minimum-volume search: every point's search starts at the answer and
    /// ends by the rule (or its limits), and its end is read, consistent with why it ended.
    #[test]
    fn the_minimum_volume_search_ends_by_its_rule_and_is_read() {
        let dir = std::env::temp_dir().join(format!("pollen-phase-mv-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let text = r#"
name = "phase_mv"
[mesh]
r2 = 40.0
[phase]
n = 1
dv = 0.2
dv_step = 0.05
min_volume = true
[grid]
f = [0.05]
gamma = [3000]
[branch]
overshoot = 0.05
jitter_seeds = []
symmetric = false
"#;
        let s: PhaseScene = toml::from_str(text).unwrap();
        let plan = s.plan(Path::new("mv.toml"), false, &dir).unwrap();
        assert_eq!(plan.ctx.min_volume_rule.as_deref(), Some(MIN_VOLUME_RULE));
        let without = PhaseContext {
            min_volume_rule: None,
            ..plan.ctx.clone()
        };
        assert_ne!(
            stamp(&plan.ctx, &plan.points[0]),
            stamp(&without, &plan.points[0])
        );
        run(Path::new("mv.toml"), &plan, |_, _, _, _| {}).unwrap();
        let r: PointResult = serde_json::from_str(
            &std::fs::read_to_string(dir.join("phase_mv/f0.05_g3000/point.json")).unwrap(),
        )
        .unwrap();
        let m = r.min_volume_end.as_ref().expect("the search was read");
        eprintln!("{m:?}");
        assert!(r.converged);
        assert_eq!(r.min_volume_dv, Some(m.dv));
        assert!(m.dv >= r.dv && m.dv <= 0.9);
        assert_eq!(m.intersections, 0, "the end is a physical shape");
        assert!(
            m.energy >= r.energy,
            "drier than the answer, so more strained"
        );
        use pathway::MinVolumeStop as S;
        match m.stop {
            S::Condition => {
                let why = m.condition.as_deref().unwrap();
                if why.starts_with("all") {
                    assert_eq!(m.n_closed, 1);
                } else {
                    assert!(why.starts_with("rim opening rising"), "{why}");
                    assert_eq!(m.n_closed, 0);
                }
            }
            S::Rejected => {
                assert!(m
                    .condition
                    .as_deref()
                    .unwrap()
                    .contains("self-intersecting"))
            }
            S::MinStep | S::MaxDv => assert!(m.condition.is_none()),
            S::SweepFailed => panic!("the answer converged"),
        }
        // An end without a rule reason or band vertices (a search ended by its limits) is
        // written too, with nulls where the values are absent.
        let mut bare = r.clone();
        let e = bare.min_volume_end.as_mut().unwrap();
        e.condition = None;
        e.gap_a = vec![None];
        e.opening_a = vec![None];
        e.exine_strain_min = None;
        e.exine_strain_max = None;
        let bare_path = dir.join("bare.json");
        write_result_file(&bare_path, &bare).unwrap();
        let back: PointResult =
            serde_json::from_str(&std::fs::read_to_string(&bare_path).unwrap()).unwrap();
        assert_eq!(back.min_volume_end, bare.min_volume_end);
        let rows = read_csv(&dir.join("phase_mv.csv")).unwrap();
        assert_eq!(rows[0].min_volume_regime, Some(m.regime));
        assert_eq!(rows[0].fig4_regime(), m.regime);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Run `run_keyed` on two threads with tasks that log their start and end; a `first`
    /// task runs `body(id, note, release)` in between. Returns the log.
    fn keyed_log(
        pool: &rayon::ThreadPool,
        first: &[&(u64, u64)],
        rest: &[&(u64, u64)],
        body: impl Fn(u64, &dyn Fn(&'static str), &dyn Fn()) + Sync,
    ) -> Vec<(u64, &'static str)> {
        let log = std::sync::Mutex::new(Vec::<(u64, &'static str)>::new());
        let note = |id: u64, what| log.lock().unwrap().push((id, what));
        pool.install(|| {
            run_keyed(
                first,
                rest,
                |p| p.0,
                |p, release| {
                    note(p.1, "start");
                    body(p.1, &|what| note(p.1, what), release);
                    note(p.1, "end");
                    Ok(())
                },
                |p| {
                    note(p.1, "start");
                    note(p.1, "end");
                    Ok(())
                },
            )
        })
        .unwrap();
        log.into_inner().unwrap()
    }

    /// The scheduler of `solve_points`: on two threads a dependent task waits for the first
    /// task of its key and no longer (until it ends, or until it releases its key early); a
    /// task of another key runs meanwhile; an error stops the hand-out of tasks and is
    /// returned.
    #[test]
    fn dependent_points_start_when_their_seed_point_is_done() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        // (key, id): the first items are the seed points, of keys 1 and 2.
        let (slow, quick) = ((1u64, 0u64), (2, 1));
        let dependents = [(1u64, 10u64), (2, 11), (2, 12)];
        let first: Vec<&(u64, u64)> = vec![&slow, &quick];
        let rest: Vec<&(u64, u64)> = dependents.iter().collect();
        let log = keyed_log(&pool, &first, &rest, |id, _, _| {
            if id == slow.1 {
                std::thread::sleep(std::time::Duration::from_millis(300));
            }
        });
        let at = |log: &[(u64, &str)], id: u64, what: &str| {
            log.iter().position(|e| *e == (id, what)).unwrap()
        };
        assert_eq!(log.len(), 10, "every task ran once: {log:?}");
        assert!(
            at(&log, 10, "start") > at(&log, slow.1, "end"),
            "waited for its seed: {log:?}"
        );
        for id in [11, 12] {
            assert!(at(&log, id, "start") > at(&log, quick.1, "end"), "{log:?}");
            assert!(
                at(&log, id, "end") < at(&log, slow.1, "end"),
                "not held up by key 1: {log:?}"
            );
        }

        // A seed task that releases its key early (its seed made, the rest of its work still
        // running): the dependent starts and ends while the seed task is still at work.
        let log = keyed_log(&pool, &[&slow], &[&dependents[0]], |_, note, release| {
            std::thread::sleep(std::time::Duration::from_millis(50));
            note("released");
            release();
            // A second call is a no-op (the key is released once).
            release();
            std::thread::sleep(std::time::Duration::from_millis(300));
        });
        assert_eq!(log.len(), 5, "{log:?}");
        assert!(
            at(&log, 10, "start") > at(&log, slow.1, "released"),
            "{log:?}"
        );
        assert!(at(&log, 10, "end") < at(&log, slow.1, "end"), "{log:?}");

        let ran = std::sync::atomic::AtomicUsize::new(0);
        let failed = pool.install(|| {
            run_keyed(
                &first,
                &rest,
                |p| p.0,
                |p, _| {
                    ran.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    if p.1 == quick.1 {
                        Err(Error::Numerical("deliberate".into()))
                    } else {
                        Ok(())
                    }
                },
                |_| {
                    ran.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    Ok(())
                },
            )
        });
        assert!(matches!(failed, Err(Error::Numerical(_))), "{failed:?}");
        // Key 2's dependents never start once its seed failed.
        assert!(ran.into_inner() <= 3);
    }

    /// A tricolpate scene on a coarse mesh (Delta V/V0 = 0.15 in steps of 0.05, gamma = 1000,
    /// the grid's f values `f`, a TOML array) with the whole branch search.
    fn tiny_scene(name: &str, f: &str) -> PhaseScene {
        let text = format!(
            r#"
name = "{name}"
[mesh]
r2 = 60.0
[phase]
n = 3
dv = 0.15
dv_step = 0.05
[grid]
f = {f}
gamma = [1000]
[branch]
overshoot = 0.05
jitter_span = 0.05
jitter_seeds = [1]
symmetric_from = 0.1
"#
        );
        toml::from_str(&text).unwrap()
    }

    /// `tiny_scene(name, f)` planned as the scene file `file` into the emptied scratch
    /// directory `pollen-<tag>-<pid>`, returned with the plan.
    fn tiny_plan(tag: &str, name: &str, f: &str, file: &str) -> (PathBuf, PhasePlan) {
        let dir = std::env::temp_dir().join(format!("pollen-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let plan = tiny_scene(name, f)
            .plan(Path::new(file), false, &dir)
            .unwrap();
        (dir, plan)
    }

    /// A point interrupted after some of its branches resumes from their checkpoints: with
    /// every branch checkpointed nothing is solved again, with one gone only that one is, and
    /// either way the result (answer shape, branches, energies) is bit for bit that of a solve
    /// in one go; a checkpoint of another stamp is not used; `run` leaves no checkpoint behind.
    #[test]
    fn an_interrupted_point_resumes_from_its_branch_checkpoints() {
        let (dir, plan) = tiny_plan("phase-ck", "phase_ck", "[0.1]", "ck.toml");
        let sweep = Sweep::new(&plan.ctx).unwrap();
        let p = &plan.points[0];
        let pd = point_dir(&plan, p);
        let once = sweep.solve(p, None).unwrap();
        assert!(once.result.resumed.is_empty());
        // What must not differ between a solve in one go and a resumed one.
        let same = |a: &Solved, b: &Solved| {
            assert_eq!(a.answer, b.answer, "answer shape");
            assert_eq!(a.seed, b.seed, "seed shape");
            let names = |r: &PointResult| -> Vec<(String, f64, bool)> {
                r.branches
                    .iter()
                    .map(|b| (b.name.clone(), b.energy, b.converged))
                    .collect()
            };
            assert_eq!(names(&a.result), names(&b.result));
            assert_eq!(
                (a.result.energy, &a.result.branch, a.result.regime),
                (b.result.energy, &b.result.branch, b.result.regime)
            );
            assert_eq!(a.result.symmetry_breaking_dv, b.result.symmetry_breaking_dv);
            assert_eq!(a.result.skipped, b.result.skipped);
        };
        // The branches each solve reports as they end: (name, read back from a checkpoint).
        let logged = |sweep: &Sweep| {
            let events = std::cell::RefCell::new(Vec::new());
            let s = sweep
                .solve_reporting(p, None, Some(&pd), &|b: BranchDone| {
                    events.borrow_mut().push(b);
                })
                .unwrap();
            // What each event says of convergence is what the result records.
            let events = events.into_inner();
            let recorded: Vec<(String, Option<bool>)> = s
                .result
                .branches
                .iter()
                .map(|b| (b.name.clone(), Some(b.converged)))
                .collect();
            let said: Vec<(String, Option<bool>)> = events
                .iter()
                .map(|b| (b.name.clone(), b.converged))
                .collect();
            assert_eq!(said, recorded);
            let events: Vec<(String, bool)> =
                events.into_iter().map(|b| (b.name, b.resumed)).collect();
            (s, events)
        };
        let branches = ["forward", "backward", "jitter-1"];
        let (written, events) = logged(&sweep);
        same(&once, &written);
        assert_eq!(events, branches.map(|b| (b.to_string(), false)));
        assert!(written.result.resumed.is_empty(), "nothing to resume yet");
        let partial = pd.join(PARTIAL_DIR);
        for f in ["forward.json", "backward.json", "jitter-1.json"] {
            assert!(partial.join(f).exists(), "{f} checkpointed");
        }
        // Killed after every branch (before the point's result was written).
        let (all, events) = logged(&sweep);
        same(&once, &all);
        assert_eq!(events, branches.map(|b| (b.to_string(), true)));
        let kinds: Vec<&str> = all
            .result
            .resumed
            .iter()
            .map(|r| r.split(' ').next().unwrap())
            .collect();
        assert_eq!(kinds, ["forward", "backward", "jitter-1"]);
        // Killed during the backward branch: it alone is solved again (and checkpointed).
        std::fs::remove_file(partial.join("backward.json")).unwrap();
        let (some, events) = logged(&sweep);
        same(&once, &some);
        assert_eq!(
            events,
            branches.map(|b| (b.to_string(), b != "backward")),
            "only the backward branch solved again"
        );
        assert_eq!(some.result.resumed.len(), 2, "{:?}", some.result.resumed);
        assert!(partial.join("backward.json").exists());
        // A checkpoint of another stamp (another scene or version) is not used.
        let fwd = partial.join("forward.json");
        let t = std::fs::read_to_string(&fwd).unwrap();
        std::fs::write(&fwd, t.replace(&stamp(&plan.ctx, p), "another-stamp")).unwrap();
        let other = sweep.solve_resumable(p, None, Some(&pd)).unwrap();
        same(&once, &other);
        assert!(other
            .result
            .resumed
            .iter()
            .all(|r| !r.starts_with("forward")));
        // A diagram run removes a finished point's checkpoints.
        run(Path::new("ck.toml"), &plan, |_, _, _, _| {}).unwrap();
        assert!(pd.join("point.json").exists() && !partial.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A whole (tiny) diagram: every point converges, is classified, the CSVs are complete and
    /// finite, and a second run recomputes nothing.
    #[test]
    fn a_tiny_diagram_runs_and_resumes() {
        let (dir, plan) = tiny_plan("phase", "phase_tiny", "[0.1, 0.5]", "tiny.toml");
        let rep = run(Path::new("tiny.toml"), &plan, |_, _, _, _| {}).unwrap();
        assert_eq!((rep.points, rep.computed), (2, 2));
        let rows = read_csv(&rep.csv).unwrap();
        assert_eq!(rows.len(), 2);
        for r in &rows {
            assert!(r.converged && r.intersections == 0, "{r:?}");
            assert!(r.energy > 0.0 && r.elongation > 0.0);
            assert!(r.e_forward.is_some() && r.e_backward.is_some() && r.e_jitter_min.is_some());
            assert!(
                r.energy <= r.e_forward.unwrap() + 1e-12,
                "answer is the lowest branch"
            );
        }
        let secs = read_sections(&dir.join("phase_tiny_sections.csv")).unwrap();
        assert!(secs.iter().any(|s| s.gamma == 1000.0 && s.f == 0.1));
        // The sidecar as an older binary would have left it: a no-op run keeps it (and the
        // CSVs) byte for byte.
        let side = dir.join("phase_tiny.json");
        let text = std::fs::read_to_string(&side).unwrap();
        let rev = format!("\"git_revision\": \"{}\"", crate::rundir::GIT_REV);
        assert!(text.contains(&rev), "{text}");
        let older = text.replace(&rev, "\"git_revision\": \"0123456789ab\"");
        std::fs::write(&side, &older).unwrap();
        let tables = |d: &Path| {
            ["phase_tiny.csv", "phase_tiny_sections.csv"].map(|f| std::fs::read(d.join(f)).unwrap())
        };
        let before = tables(&dir);
        let again = run(Path::new("tiny.toml"), &plan, |_, _, _, _| {}).unwrap();
        assert_eq!(again.computed, 0, "resumed: nothing recomputed");
        assert_eq!(read_csv(&again.csv).unwrap().len(), 2);
        assert_eq!(
            std::fs::read_to_string(&side).unwrap(),
            older,
            "sidecar kept"
        );
        assert_eq!(tables(&dir), before);

        // A fresh checkout: the seed point's result is kept but its seed shape is gone, and a
        // larger-f point needs it. Only the seed is redone (not the seed point), and it is the
        // same shape: the larger-f point solved from it comes out as before.
        let seed_ply = dir.join("phase_tiny/f0.1_g1000/seed.ply");
        let seed_before = std::fs::read(&seed_ply).unwrap();
        let seed_point = std::fs::read(dir.join("phase_tiny/f0.1_g1000/point.json")).unwrap();
        let e_before = rows.iter().find(|r| r.f == 0.5).unwrap().energy;
        std::fs::remove_file(&seed_ply).unwrap();
        std::fs::remove_dir_all(dir.join("phase_tiny/f0.5_g1000")).unwrap();
        let fresh = run(Path::new("tiny.toml"), &plan, |_, _, _, _| {}).unwrap();
        assert_eq!(fresh.computed, 1, "only the larger-f point is solved");
        assert_eq!(std::fs::read(&seed_ply).unwrap(), seed_before);
        assert_eq!(
            std::fs::read(dir.join("phase_tiny/f0.1_g1000/point.json")).unwrap(),
            seed_point,
            "the seed point is not rewritten"
        );
        let e_after = read_csv(&fresh.csv)
            .unwrap()
            .iter()
            .find(|r| r.f == 0.5)
            .unwrap()
            .energy;
        assert_eq!(e_after, e_before);

        // A lost answer shape is recomputed from its branch alone: every branch of each point,
        // taken as the answer, comes back with its energy, the kept answer bit for bit as
        // answer.ply; a wrong energy or a branch that cannot be redone alone gives None.
        let sweep = Sweep::new(&plan.ctx).unwrap();
        let seed = read_seed_file(&sweep, &dir.join("phase_tiny/f0.1_g1000"));
        let mut kinds = std::collections::BTreeSet::new();
        for p in &plan.points {
            let r = cached(&plan, p).unwrap();
            let seed = (p.f != plan.ctx.f_seed)
                .then_some(seed.as_deref())
                .flatten();
            for b in r.branches.iter().filter(|b| b.converged) {
                let as_answer = PointResult {
                    branch: b.name.clone(),
                    energy: b.energy,
                    ..r.clone()
                };
                let x = sweep.answer(p, &as_answer, seed).unwrap().shape();
                let x = x.unwrap_or_else(|| panic!("{}: {} recomputed", p.name(), b.name));
                kinds.insert(branch_kind(&b.name).to_string());
                if b.name == r.branch {
                    let kept = read_shape_file(&sweep, &point_dir(&plan, p), ANSWER_FILE);
                    assert_eq!(kept.as_ref(), Some(&x), "{}: the kept answer", p.name());
                }
            }
            let off = PointResult {
                energy: r.energy * (1.0 + 1e-6),
                ..r.clone()
            };
            // Off by a relative 1e-6: the branch is said to end at the energy it has.
            assert_eq!(
                sweep.answer(p, &off, seed).unwrap(),
                Recomputed::Elsewhere(r.energy),
                "energy checked"
            );
            let other = PointResult {
                branch: "neighbour-f9_g9".into(),
                ..r.clone()
            };
            assert_eq!(
                sweep.answer(p, &other, seed).unwrap(),
                Recomputed::NotReached
            );
        }
        for k in ["backward", "forward", "jitter"] {
            assert!(kinds.contains(k), "{kinds:?}");
        }

        // A partial collection: one point gone, its name in the sidecar, the diagram's own CSV
        // untouched, and the partial figure draws the gap.
        std::fs::remove_dir_all(dir.join("phase_tiny/f0.5_g1000")).unwrap();
        let full_before = std::fs::read(dir.join("phase_tiny.csv")).unwrap();
        let part = collect_partial(Path::new("tiny.toml"), &plan).unwrap();
        assert_eq!((part.points, part.done), (2, 1));
        let kinds: Vec<&str> = part.branch_seconds.keys().map(|k| k.as_str()).collect();
        assert_eq!(
            kinds,
            ["backward", "forward", "jitter"],
            "jitter-1 counts as jitter"
        );
        let branch_sum: f64 = part.branch_seconds.values().sum();
        assert!(branch_sum > 0.0 && branch_sum <= part.point_seconds + 1e-9);
        assert_eq!(part.csv, dir.join("phase_tiny_partial.csv"));
        assert_eq!(read_csv(&part.csv).unwrap().len(), 1);
        let side: Provenance = serde_json::from_str(
            &std::fs::read_to_string(dir.join("phase_tiny_partial.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(
            side.missing,
            vec![PointSpec {
                f: 0.5,
                gamma: 1000.0
            }]
        );
        assert_eq!(
            std::fs::read(dir.join("phase_tiny.csv")).unwrap(),
            full_before
        );
        let fig = crate::render::phase_figs::phase_grid_figure(
            &dir.join("phase_tiny_partial"),
            "partial",
            "fig3",
            &dir.join("fig"),
        )
        .unwrap();
        let svg = std::fs::read_to_string(fig.svg_path).unwrap();
        assert!(
            svg.contains("not computed"),
            "the missing point is drawn as such"
        );

        // Complete again: the diagram's outputs are rewritten and the partial ones removed.
        assert_eq!(
            run(Path::new("tiny.toml"), &plan, |_, _, _, _| {})
                .unwrap()
                .computed,
            1
        );
        let done = collect_partial(Path::new("tiny.toml"), &plan).unwrap();
        assert!(done.missing.is_empty());
        assert_eq!(done.csv, dir.join("phase_tiny.csv"));
        assert!(!dir.join("phase_tiny_partial.csv").exists());
        assert!(!dir.join("phase_tiny_partial.json").exists());

        // Nothing done at all is an error naming the scene.
        std::fs::remove_dir_all(dir.join("phase_tiny")).unwrap();
        let err = collect_partial(Path::new("tiny.toml"), &plan).unwrap_err();
        assert!(err.to_string().contains("phase_tiny"), "{err}");

        // A subset run: an empty subset is refused; one covering the grid completes it.
        let err = run_subset(Path::new("tiny.toml"), &plan, 5000.0, |_, _, _, _| {}).unwrap_err();
        assert!(err.to_string().contains("gamma >= 5000"), "{err}");
        assert!(
            !dir.join("phase_tiny_partial.csv").exists(),
            "nothing written"
        );
        let (computed, rep) =
            run_subset(Path::new("tiny.toml"), &plan, 1000.0, |_, _, _, _| {}).unwrap();
        assert_eq!((computed, rep.done), (2, 2));
        assert_eq!(rep.csv, dir.join("phase_tiny.csv"));
        assert_eq!(read_csv(&rep.csv).unwrap().len(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
