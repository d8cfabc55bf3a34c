//! Mesh convergence (the SI's convergence study, issue #7): the table of the convergence
//! scene's runs and the continuum limit of the energy at Delta V/V0 = 0.35.
//!
//! The scene (`pipeline/convergence.toml`) folds the gamma = 7000, f = 0.1 tricolpate grain on
//! several meshes; per mesh a run directory `r<r2>` (the forward pathway), and optionally its
//! siblings `r<r2>_seed` (f = 0.01 to 0.2, the C3-symmetric seed) and `r<r2>_c3` (f = 0.1 from
//! that seed, the C3-symmetric branch past the transition). [`read_table`] turns them into one
//! [`MeshRow`] per mesh, [`extrapolate`] estimates the continuum limit, and [`write_outputs`]
//! writes `convergence.csv`, `convergence.json` (the extrapolation with its assumptions) and
//! `convergence.md` (the report's table).
//!
//! **Which energy.** `energy_035` is the lowest energy at 0.35 among the branches found (the
//! forward pathway and the C3 branch) whose step there converged and does not pass through
//! itself: an unconverged or self-intersecting step is never taken as a minimum. It is kept
//! in its branch's column and flagged (`converged_035_*`, `note`), and a mesh without a usable
//! branch has an empty `energy_035` and is left out of the fit.
//!
//! **Continuum limit.** The assumed model is E(a) = E_inf + C a^2 with a the mean edge length
//! in units of R0, so a^2 = 1/(R0/a)^2, i.e. first order in 1/N_f (N_f = 16 pi (R0/a)^2 /
//! sqrt 3 faces): the error of a smooth shell energy on a regular triangulation with linear
//! elements. It is fitted by unweighted least squares on every usable mesh ([`fit_a2`]). The
//! order is also measured, not only assumed: from the three finest meshes, E = E_inf + C a^p
//! is solved for p ([`observed_order`]); where the differences change sign (non-monotone
//! energies) or no p in (0, [`MAX_ORDER`]] fits, the order is reported as undefined, with the
//! reason. Each mesh's error is its `energy_035` minus the least-squares E_inf.
//!
//! No NaN reaches a file: an absent value is an empty CSV field or a JSON null in a field
//! documented as optional.

use crate::error::{Error, Result};
use crate::mesh::MeshStats;
use crate::pathway::Direction;
use crate::rundir::{self, MeshSource, Row, RunInfo};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The volume of the comparison (the paper's).
pub const CONVERGENCE_DV: f64 = 0.35;

/// The paper's energies E/rho_ex at Delta V/V0 = 0.35 (SI, convergence), `((R0/a)^2, energy)`.
pub const PAPER_ENERGY_035: [(f64, f64); 4] =
    [(422.3, 28.8), (532.3, 28.3), (592.4, 28.2), (1044.6, 28.0)];

/// The paper's symmetry-breaking volume ("about 0.25, only very slightly dependent on the
/// mesh size"; 0.253 in the main text at 592.4).
pub const PAPER_TRANSITION_DV: f64 = 0.25;

/// Suffix of the sibling run directory holding a run's C3-symmetric branch.
pub const C3_SUFFIX: &str = "_c3";

/// Suffix of the sibling run directory holding the C3 branch's seed pathway (f = 0.01).
pub const SEED_SUFFIX: &str = "_seed";

/// Suffix of the sibling run directory holding the C3-restricted branch: a pathway on a
/// C3-symmetric mesh of the same size whose solves are restricted to C3-symmetric shapes
/// (`mesh_symmetry = 3`, `symmetric = true`), the SI's dashed branch past the transition. Its
/// mesh is not the forward run's, so it is reported beside the table's branches, never taken as
/// the lowest one.
pub const SYM_SUFFIX: &str = "_sym";

/// The largest order p the three-mesh estimate looks for.
pub const MAX_ORDER: f64 = 20.0;

/// Two branches whose energies differ by less than this (relative) are the same branch.
pub const SAME_ENERGY: f64 = 1e-6;

/// Columns of [`MeshRow`] that may be empty.
const NULLABLE: &[&str] = &[
    "energy_035",
    "branch",
    "energy_035_forward",
    "converged_035_forward",
    "energy_035_c3",
    "converged_035_c3",
    "cn_035_forward",
    "cn_035_c3",
    "transition_dv",
    "c3_transition_dv",
    "transition_dv_min",
    "paper_energy_035",
    "seconds_seed",
    "seconds_c3",
    "energy_035_sym",
    "converged_035_sym",
    "cn_035_sym",
    "r2_mesh_sym",
    "sym_crossing_dv",
    "seconds_sym",
    "error_vs_limit",
    "rel_error",
];

/// `dir` with `suffix` appended to its last component (`r422.3` -> `r422.3_c3`).
pub fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let mut name = dir.file_name().unwrap_or_default().to_os_string();
    name.push(suffix);
    dir.with_file_name(name)
}

/// One mesh of the study: the columns of `convergence.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeshRow {
    /// The forward run's directory name (`r422.3`: the paper's mesh it stands for).
    pub run: String,
    /// Solver and tolerances of the forward run (run.json `pathway`).
    pub solver: String,
    pub kkt_tol: f64,
    pub vol_tol: f64,
    /// (R0/a)^2 the run asked for (scaled in quick mode) and that of the mesh built.
    pub r2: f64,
    pub r2_mesh: f64,
    pub vertices: usize,
    pub faces: usize,
    /// Mean edge length over R0.
    pub a: f64,
    /// E/rho_ex at 0.35 on the lowest usable branch (see the module documentation).
    pub energy_035: Option<f64>,
    /// Which branch that is: `forward` or `c3`.
    pub branch: Option<String>,
    /// E/rho_ex at 0.35 on the forward pathway, and whether that step converged (empty: the
    /// pathway has no row at 0.35).
    pub energy_035_forward: Option<f64>,
    pub converged_035_forward: Option<bool>,
    /// The same on the C3 branch (empty: no `_c3` run, or no row at 0.35).
    pub energy_035_c3: Option<f64>,
    pub converged_035_c3: Option<bool>,
    /// C_n symmetry measure at 0.35 of either branch (R0 units, 0 = symmetric).
    pub cn_035_forward: Option<f64>,
    pub cn_035_c3: Option<f64>,
    /// The C3-restricted branch at 0.35 ([`SYM_SUFFIX`]; empty: no such run): its energy,
    /// whether the step converged, its C_n measure (rounding level: the restriction holds) and
    /// the (R0/a)^2 of its own (symmetric) mesh. Not a candidate for `energy_035`.
    #[serde(default)]
    pub energy_035_sym: Option<f64>,
    #[serde(default)]
    pub converged_035_sym: Option<bool>,
    #[serde(default)]
    pub cn_035_sym: Option<f64>,
    #[serde(default)]
    pub r2_mesh_sym: Option<f64>,
    /// Where the C3-restricted branch stops being the lowest branch for good ([`sym_crossing`];
    /// empty: no such run, or no crossing).
    #[serde(default)]
    pub sym_crossing_dv: Option<f64>,
    /// Where the forward pathway loses C3 symmetry (run.json `symmetry_breaking_dv`; empty:
    /// it stays symmetric).
    pub transition_dv: Option<f64>,
    /// Where the C3 branch itself loses it, measured against the forward run's noise floor
    /// (empty: it stays symmetric, or no `_c3` run). Not the `_c3` run's own
    /// `symmetry_breaking_dv`: a run seeded at 0.2 has no early steps to set its floor, so its
    /// floor is the rest sphere's and it "breaks" at its first step.
    pub c3_transition_dv: Option<f64>,
    /// Where the minimum-energy pathway (the lower of the forward pathway and the C3 branch
    /// at each volume) loses C3 symmetry: the SI's transition, "after which the solutions with
    /// C3 symmetry no longer represent the minimum energy branch" ([`min_pathway_transition`]).
    /// Without a C3 run, `transition_dv`; empty if the minimum stays symmetric.
    pub transition_dv_min: Option<f64>,
    /// The paper's energy at 0.35 for this mesh (matched by the requested r2; empty in quick
    /// mode, whose meshes are not the paper's).
    pub paper_energy_035: Option<f64>,
    /// Wall time of the forward pathway (run.json `wall_seconds`).
    pub seconds: f64,
    /// Wall times of the seed and C3 runs, and of all three.
    pub seconds_seed: Option<f64>,
    pub seconds_c3: Option<f64>,
    pub seconds_total: f64,
    /// Wall time of the C3-restricted run (not in `seconds_total`).
    #[serde(default)]
    pub seconds_sym: Option<f64>,
    /// `energy_035` minus the least-squares continuum limit, and that over the limit.
    pub error_vs_limit: Option<f64>,
    pub rel_error: Option<f64>,
    /// Why a value is missing or not used (unconverged, self-intersecting, not reached, no C3
    /// run); empty if nothing is.
    pub note: String,
}

/// A run directory read back: run.json and pathway.csv.
#[derive(Clone, Debug)]
struct Run {
    info: RunInfo,
    rows: Vec<Row>,
}

fn bad(path: &Path, msg: impl Into<String>) -> Error {
    Error::io(
        path,
        std::io::Error::new(std::io::ErrorKind::InvalidData, msg.into()),
    )
}

fn read_run(dir: &Path) -> Result<Run> {
    let info_path = dir.join("run.json");
    if !info_path.is_file() {
        return Err(bad(
            &info_path,
            "missing: the convergence stage has not written this run (`pollen run \
             pipeline/convergence.toml`, or `make convergence`)",
        ));
    }
    let text = std::fs::read_to_string(&info_path).map_err(|e| Error::io(&info_path, e))?;
    let info: RunInfo = serde_json::from_str(&text).map_err(|e| bad(&info_path, e.to_string()))?;
    let csv_path = dir.join("pathway.csv");
    let mut reader =
        csv::Reader::from_path(&csv_path).map_err(|e| bad(&csv_path, e.to_string()))?;
    let rows = reader
        .deserialize::<Row>()
        .enumerate()
        .map(|(i, r)| r.map_err(|e| bad(&csv_path, format!("row {}: {e}", i + 1))))
        .collect::<Result<Vec<Row>>>()?;
    if rows.is_empty() {
        return Err(bad(&csv_path, "no pathway rows"));
    }
    Ok(Run { info, rows })
}

/// The forward row of `run` at `dv`.
fn row_at(run: &Run, dv: f64) -> Option<&Row> {
    run.rows.iter().find(|r| r.is(Direction::Forward, dv))
}

fn rho(info: &RunInfo) -> f64 {
    if info.rho_ex > 0.0 {
        info.rho_ex
    } else {
        1.0
    }
}

/// Why a branch's step at 0.35 cannot be a minimum (`None`: it can).
fn unusable(row: &Row) -> Option<String> {
    if !row.converged {
        return Some(format!("unconverged ({}, kkt {:.1e})", row.stop, row.kkt));
    }
    match row.intersections {
        Some(n) if n > 0 => Some(format!("self-intersecting ({n} face pairs)")),
        _ => None,
    }
}

/// Where the C3-restricted branch `sym` stops being the lowest for good: on its converged
/// forward volumes, compared with the lowest converged energy of `others` at the same volume,
/// the last volume where it is at or below that energy, and the zero of the linearly
/// interpolated difference between there and the next volume. None if it is never at or below
/// (at a volume > 0), or still is at its last volume. "For good" because the meshes differ (the
/// restricted branch has its own symmetric mesh): at the first few volumes, where energies are
/// small, two meshes' energies differ by a few per cent either way, which says nothing about
/// the branches (at 592.4 they differ by -0.5 to +0.4 % up to 0.25, then by +4 % at 0.26).
pub fn sym_crossing(sym: &[Row], others: &[&[Row]]) -> Option<f64> {
    let mut pts: Vec<(f64, f64)> = sym
        .iter()
        .filter(|r| r.direction == Direction::Forward.name() && r.converged && r.dv > 0.0)
        .filter_map(|r| {
            let low = others
                .iter()
                .flat_map(|rows| rows.iter())
                .filter(|o| o.converged && (o.dv - r.dv).abs() < 1e-9)
                .map(|o| o.energy)
                .reduce(f64::min)?;
            Some((r.dv, r.energy - low))
        })
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let last = pts.iter().rposition(|p| p.1 <= 0.0)?;
    let (v0, d0) = pts[last];
    let &(v1, d1) = pts.get(last + 1)?;
    Some(v0 + (v1 - v0) * (-d0) / (d1 - d0))
}

/// The paper's energy for a requested mesh size.
pub fn paper_energy(r2: f64) -> Option<f64> {
    PAPER_ENERGY_035
        .iter()
        .find(|p| (p.0 - r2).abs() < 0.05)
        .map(|p| p.1)
}

/// Where the minimum-energy pathway of the forward run `fwd` and the C3 branch `c3` leaves
/// C3 symmetry, `c3_transition` being where the C3 branch itself does.
///
/// On the common converged volumes, in order, while the C3 branch is still symmetric (below
/// `c3_transition`): the first volume where it lies above the forward pathway (by more than
/// [`SAME_ENERGY`] relative) marks the transition, placed at the zero of the linearly
/// interpolated energy difference from the previous volume. (If it is already above at the
/// first common volume, the forward pathway was the minimum before the C3 run starts, and its
/// own transition is taken, at most that volume.) If the C3 branch is never above while
/// symmetric, the minimum stays symmetric until the C3 branch breaks: `c3_transition`.
pub fn min_pathway_transition(
    common: &[(f64, f64, f64)],
    forward_transition: Option<f64>,
    c3_transition: Option<f64>,
) -> Option<f64> {
    let symmetric_until = c3_transition.unwrap_or(f64::INFINITY);
    let gap = |&(_, ef, ec): &(f64, f64, f64)| ec - ef;
    for (k, p) in common.iter().enumerate() {
        if p.0 >= symmetric_until - 1e-12 {
            break;
        }
        if gap(p) > SAME_ENERGY * p.1.abs() {
            return Some(match k {
                0 => forward_transition.map_or(p.0, |t| t.min(p.0)),
                _ => {
                    let q = &common[k - 1];
                    let (g0, g1) = (gap(q), gap(p));
                    q.0 + (-g0).max(0.0) / (g1 - g0) * (p.0 - q.0)
                }
            });
        }
    }
    c3_transition
}

/// The lowest of the usable branches `(energy, name)`, forward first: a later branch is taken
/// only if it is lower by more than [`SAME_ENERGY`] (relative), so two branches that reached the
/// same state (equal to solver noise, 1e-11 on the finest mesh) keep the first one's name on
/// every re-solve instead of swapping it with the last digits.
fn lowest_branch<'n>(candidates: &[(f64, &'n str)]) -> Option<(f64, &'n str)> {
    candidates.iter().copied().reduce(|a, b| {
        if b.0 < a.0 - SAME_ENERGY * a.0.abs() {
            b
        } else {
            a
        }
    })
}

/// `(dv, E_forward, E_c3)` at the volumes both runs solved and converged, in order.
fn common_volumes(fwd: &Run, c3: &Run) -> Vec<(f64, f64, f64)> {
    let mut common: Vec<(f64, f64, f64)> = c3
        .rows
        .iter()
        .filter(|r| r.direction == Direction::Forward.name() && r.converged)
        .filter_map(|r| {
            row_at(fwd, r.dv)
                .filter(|f| f.converged)
                .map(|f| (r.dv, f.energy, r.energy))
        })
        .collect();
    common.sort_by(|a, b| a.0.total_cmp(&b.0));
    common
}

/// Read one mesh: the forward run `dir` (required) and its `_seed` and `_c3` siblings (used
/// when present). The error columns are left empty ([`fill_errors`] sets them).
pub fn read_mesh(dir: &Path) -> Result<MeshRow> {
    let fwd = read_run(dir)?;
    let run_name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let read_sibling = |suffix: &str| -> Result<Option<Run>> {
        let d = sibling(dir, suffix);
        if d.join("run.json").is_file() {
            read_run(&d).map(Some)
        } else {
            Ok(None)
        }
    };
    let seed = read_sibling(SEED_SUFFIX)?;
    let c3 = read_sibling(C3_SUFFIX)?;
    let sym = read_sibling(SYM_SUFFIX)?;
    let stats: &MeshStats = &fwd.info.mesh_stats;
    let r2 = match &fwd.info.mesh {
        MeshSource::Sphere { r2, .. } => *r2,
        MeshSource::File { .. } => stats.r2,
    };
    if let Some(c) = &c3 {
        if c.info.mesh_stats.vertices != stats.vertices || c.info.mesh_stats.faces != stats.faces {
            return Err(Error::Mismatch(format!(
                "{}: {} vertices, {} faces, but its C3 run has {} and {}",
                dir.display(),
                stats.vertices,
                stats.faces,
                c.info.mesh_stats.vertices,
                c.info.mesh_stats.faces
            )));
        }
    }
    let mut notes: Vec<String> = Vec::new();
    let mut candidates: Vec<(f64, &str)> = Vec::new();
    let mut branch = |run: &Run, name: &'static str, notes: &mut Vec<String>| match row_at(
        run,
        CONVERGENCE_DV,
    ) {
        None => {
            notes.push(format!("{name}: no step at {CONVERGENCE_DV}"));
            (None, None, None)
        }
        Some(r) => {
            let e = r.energy / rho(&run.info);
            match unusable(r) {
                Some(why) => notes.push(format!("{name} at {CONVERGENCE_DV}: {why}")),
                None => candidates.push((e, name)),
            }
            (Some(e), Some(r.converged), r.cn)
        }
    };
    let (e_fwd, conv_fwd, cn_fwd) = branch(&fwd, "forward", &mut notes);
    let (e_c3, conv_c3, cn_c3) = match &c3 {
        Some(c) => branch(c, "c3", &mut notes),
        None => {
            notes.push("no C3 run".into());
            (None, None, None)
        }
    };
    let (e_sym, conv_sym, cn_sym) = match sym
        .as_ref()
        .and_then(|s| row_at(s, CONVERGENCE_DV).map(|r| (s, r)))
    {
        Some((s, r)) => (Some(r.energy / rho(&s.info)), Some(r.converged), r.cn),
        None => (None, None, None),
    };
    let best = lowest_branch(&candidates);
    let c3_transition_dv = c3.as_ref().and_then(|c| {
        let floor = fwd
            .info
            .symmetry_floor
            .or(c.info.symmetry_floor)
            .unwrap_or(0.0);
        crate::analyze::symmetry_breaking_dv(
            c.rows
                .iter()
                .filter(|r| r.direction == Direction::Forward.name())
                .map(|r| (Direction::Forward, r.dv, r.cn.unwrap_or(f64::NAN))),
            floor,
        )
    });
    let wall = |r: &Option<Run>| r.as_ref().map(|r| r.info.wall_seconds);
    let (seconds_seed, seconds_c3) = (wall(&seed), wall(&c3));
    Ok(MeshRow {
        run: run_name,
        solver: crate::accuracy::solver_name(fwd.info.pathway.solver).into(),
        kkt_tol: fwd.info.pathway.tolerances.kkt,
        vol_tol: fwd.info.pathway.tolerances.volume,
        r2,
        r2_mesh: stats.r2,
        vertices: stats.vertices,
        faces: stats.faces,
        a: stats.edge_mean / fwd.info.r0,
        energy_035: best.map(|b| b.0),
        branch: best.map(|b| b.1.to_string()),
        energy_035_forward: e_fwd,
        converged_035_forward: conv_fwd,
        energy_035_c3: e_c3,
        converged_035_c3: conv_c3,
        cn_035_forward: cn_fwd,
        cn_035_c3: cn_c3,
        energy_035_sym: e_sym,
        converged_035_sym: conv_sym,
        cn_035_sym: cn_sym,
        r2_mesh_sym: sym.as_ref().map(|s| s.info.mesh_stats.r2),
        sym_crossing_dv: sym.as_ref().and_then(|s| {
            let mut others: Vec<&[Row]> = vec![&fwd.rows];
            if let Some(c) = &c3 {
                others.push(&c.rows);
            }
            sym_crossing(&s.rows, &others)
        }),
        transition_dv: fwd.info.symmetry_breaking_dv,
        c3_transition_dv,
        transition_dv_min: match &c3 {
            Some(c) => min_pathway_transition(
                &common_volumes(&fwd, c),
                fwd.info.symmetry_breaking_dv,
                c3_transition_dv,
            ),
            None => fwd.info.symmetry_breaking_dv,
        },
        paper_energy_035: paper_energy(r2),
        seconds: fwd.info.wall_seconds,
        seconds_seed,
        seconds_c3,
        seconds_total: fwd.info.wall_seconds
            + seconds_seed.unwrap_or(0.0)
            + seconds_c3.unwrap_or(0.0),
        seconds_sym: wall(&sym),
        error_vs_limit: None,
        rel_error: None,
        note: notes.join("; "),
    })
}

/// The forward run directories of a convergence stage directory: every `r<number>`
/// subdirectory (not the `_seed` / `_c3` siblings), coarsest mesh first.
pub fn mesh_dirs(stage: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(stage).map_err(|e| Error::io(stage, e))?;
    let mut dirs: Vec<(f64, PathBuf)> = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(stage, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(r2) = name.strip_prefix('r').and_then(|s| s.parse::<f64>().ok()) else {
            continue;
        };
        if entry.path().is_dir() {
            dirs.push((r2, entry.path()));
        }
    }
    if dirs.is_empty() {
        return Err(bad(
            stage,
            "no run directories r<r2> (run the convergence stage first: `make convergence`)",
        ));
    }
    dirs.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(dirs.into_iter().map(|d| d.1).collect())
}

/// Read every mesh of `dirs` (coarsest first) and fill the error columns from the
/// least-squares limit of the lowest energies. Errors if a forward run is missing or
/// unreadable; a mesh without a usable energy at 0.35 stays in the table, marked.
pub fn read_table(dirs: &[PathBuf]) -> Result<(Vec<MeshRow>, Extrapolation)> {
    let mut rows = dirs
        .iter()
        .map(|d| read_mesh(d))
        .collect::<Result<Vec<MeshRow>>>()?;
    rows.sort_by(|a, b| b.a.total_cmp(&a.a));
    let ex = extrapolate(&rows)?;
    fill_errors(&mut rows, ex.lowest.as_ref().map(|f| f.e_inf));
    Ok((rows, ex))
}

/// Set `error_vs_limit` and `rel_error` of every row with an energy against `e_inf`.
pub fn fill_errors(rows: &mut [MeshRow], e_inf: Option<f64>) {
    for r in rows {
        let err = r.energy_035.zip(e_inf).map(|(e, l)| e - l);
        r.error_vs_limit = err;
        r.rel_error = err
            .zip(e_inf)
            .and_then(|(d, l)| (l != 0.0).then_some(d / l));
    }
}

/// A least-squares fit E = E_inf + C a^2.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// Which energies: `lowest`, `forward`, `c3` (ours) or `paper`.
    pub series: String,
    /// The meshes fitted (run names, or the paper's (R0/a)^2).
    pub meshes: Vec<String>,
    pub e_inf: f64,
    /// The slope C in E/rho_ex per (a/R0)^2.
    pub c: f64,
    /// Standard error of E_inf from the residuals (null with two meshes: no residual).
    pub e_inf_stderr: Option<f64>,
    /// Root-mean-square residual of the fit.
    pub residual_rms: f64,
}

/// Least squares E = E_inf + C a^2 on the points `(a, E)` (a over R0). Needs at least two
/// distinct a.
pub fn fit_a2(series: &str, names: &[String], points: &[(f64, f64)]) -> Result<Fit> {
    let n = points.len();
    let h: Vec<f64> = points.iter().map(|p| p.0 * p.0).collect();
    let hm = h.iter().sum::<f64>() / n.max(1) as f64;
    let em = points.iter().map(|p| p.1).sum::<f64>() / n.max(1) as f64;
    let sxx: f64 = h.iter().map(|x| (x - hm) * (x - hm)).sum();
    if n < 2 || !(sxx > 0.0) || points.iter().any(|p| !(p.0.is_finite() && p.1.is_finite())) {
        return Err(Error::param(
            "convergence fit",
            format!("{n} meshes"),
            "needs at least two meshes of different size with finite energies",
        ));
    }
    let sxy: f64 = h
        .iter()
        .zip(points)
        .map(|(x, p)| (x - hm) * (p.1 - em))
        .sum();
    let c = sxy / sxx;
    let e_inf = em - c * hm;
    let ssr: f64 = h
        .iter()
        .zip(points)
        .map(|(x, p)| (p.1 - e_inf - c * x).powi(2))
        .sum();
    let e_inf_stderr = (n > 2).then(|| {
        let s2 = ssr / (n - 2) as f64;
        (s2 * h.iter().map(|x| x * x).sum::<f64>() / (n as f64 * sxx)).sqrt()
    });
    Ok(Fit {
        series: series.into(),
        meshes: names.to_vec(),
        e_inf,
        c,
        e_inf_stderr,
        residual_rms: (ssr / n as f64).sqrt(),
    })
}

/// The order p of E = E_inf + C a^p through three meshes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObservedOrder {
    /// The meshes used, coarsest first.
    pub meshes: Vec<String>,
    /// The order in a (2 = the assumed one), null when undefined.
    pub p: Option<f64>,
    /// The limit with that order (Richardson), null when undefined.
    pub e_inf: Option<f64>,
    /// `ok`, or why the order is undefined.
    pub status: String,
}

/// The order p and limit of E = E_inf + C a^p through three points `(a, E)`, coarsest
/// first (a strictly decreasing). Undefined, with the reason, if the energy differences change
/// sign (non-monotone convergence), vanish, or no p in (0, [`MAX_ORDER`]] fits their ratio.
pub fn observed_order(names: &[String], pts: [(f64, f64); 3]) -> ObservedOrder {
    let undefined = |status: String| ObservedOrder {
        meshes: names.to_vec(),
        p: None,
        e_inf: None,
        status,
    };
    let [(a1, e1), (a2, e2), (a3, e3)] = pts;
    if !(a1 > a2 && a2 > a3 && a3 > 0.0) {
        return undefined("mesh sizes not strictly decreasing".into());
    }
    let (d12, d23) = (e1 - e2, e2 - e3);
    if d12 == 0.0 || d23 == 0.0 {
        return undefined("two meshes give the same energy".into());
    }
    if d12.signum() != d23.signum() {
        return undefined(format!(
            "non-monotone: E changes by {d12:+.4} then {d23:+.4} as the mesh is refined"
        ));
    }
    let ratio = d12 / d23;
    // g(p) = (a1^p - a2^p) / (a2^p - a3^p) increases with p, from ln(a1/a2)/ln(a2/a3) at 0.
    let g = |p: f64| (a1.powf(p) - a2.powf(p)) / (a2.powf(p) - a3.powf(p));
    let g0 = (a1 / a2).ln() / (a2 / a3).ln();
    if ratio <= g0 {
        return undefined(format!(
            "difference ratio {ratio:.4} <= {g0:.4}: convergence slower than any positive order"
        ));
    }
    if ratio >= g(MAX_ORDER) {
        return undefined(format!(
            "difference ratio {ratio:.4}: order above {MAX_ORDER}"
        ));
    }
    let (mut lo, mut hi) = (0.0, MAX_ORDER);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if g(mid) < ratio {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let p = 0.5 * (lo + hi);
    let c = d23 / (a2.powf(p) - a3.powf(p));
    ObservedOrder {
        meshes: names.to_vec(),
        p: Some(p),
        e_inf: Some(e3 - c * a3.powf(p)),
        status: "ok".into(),
    }
}

/// The continuum-limit estimate written to `convergence.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Extrapolation {
    /// Delta V/V0 of the energies.
    pub dv: f64,
    /// The assumed model, in words.
    pub model: String,
    /// Least squares on the lowest usable energies (null: fewer than two usable meshes).
    pub lowest: Option<Fit>,
    /// The same on each branch alone (null where fewer than two meshes have it converged).
    pub forward: Option<Fit>,
    pub c3: Option<Fit>,
    /// The paper's four energies with the same model, (a/R0)^2 = 1/(R0/a)^2 (they are given
    /// to 0.1, which limits what the fit can say).
    pub paper: Fit,
    /// Observed order from the three finest meshes with a lowest energy (null: fewer than
    /// three), and the same for the paper's three finest.
    pub observed_order: Option<ObservedOrder>,
    pub paper_observed_order: ObservedOrder,
    /// Meshes left out of the fit, with the reason.
    pub excluded: Vec<String>,
}

/// The model statement of [`Extrapolation::model`].
pub const MODEL: &str = "E(a) = E_inf + C a^2, a = mean edge length / R0 (a^2 = 1/(R0/a)^2, \
                         first order in 1/N_f), unweighted least squares on every usable mesh";

/// Fit the lowest, forward and C3 energies of `rows` and the paper's, and measure the order
/// from the three finest meshes. Errors only if the paper's fit fails (it cannot).
pub fn extrapolate(rows: &[MeshRow]) -> Result<Extrapolation> {
    let mut sorted: Vec<&MeshRow> = rows.iter().collect();
    sorted.sort_by(|a, b| b.a.total_cmp(&a.a));
    let series = |pick: &dyn Fn(&MeshRow) -> Option<f64>, name: &str| -> Option<Fit> {
        let (names, pts): (Vec<String>, Vec<(f64, f64)>) = sorted
            .iter()
            .filter_map(|r| pick(r).map(|e| (r.run.clone(), (r.a, e))))
            .unzip();
        fit_a2(name, &names, &pts).ok()
    };
    let usable_fwd = |r: &MeshRow| {
        r.energy_035_forward
            .filter(|_| r.converged_035_forward == Some(true))
    };
    let usable_c3 = |r: &MeshRow| r.energy_035_c3.filter(|_| r.converged_035_c3 == Some(true));
    let paper_names: Vec<String> = PAPER_ENERGY_035
        .iter()
        .map(|p| format!("{}", p.0))
        .collect();
    let paper_pts: Vec<(f64, f64)> = PAPER_ENERGY_035
        .iter()
        .map(|p| (1.0 / p.0.sqrt(), p.1))
        .collect();
    let paper = fit_a2("paper", &paper_names, &paper_pts)?;
    let order = |names: &[String], pts: &[(f64, f64)]| -> Option<ObservedOrder> {
        let n = pts.len();
        (n >= 3).then(|| observed_order(&names[n - 3..], [pts[n - 3], pts[n - 2], pts[n - 1]]))
    };
    let (low_names, low_pts): (Vec<String>, Vec<(f64, f64)>) = sorted
        .iter()
        .filter_map(|r| r.energy_035.map(|e| (r.run.clone(), (r.a, e))))
        .unzip();
    let excluded = sorted
        .iter()
        .filter(|r| r.energy_035.is_none())
        .map(|r| format!("{}: {}", r.run, r.note))
        .collect();
    Ok(Extrapolation {
        dv: CONVERGENCE_DV,
        model: MODEL.into(),
        lowest: fit_a2("lowest", &low_names, &low_pts).ok(),
        forward: series(&usable_fwd, "forward"),
        c3: series(&usable_c3, "c3"),
        paper_observed_order: order(&paper_names, &paper_pts)
            .ok_or_else(|| Error::Numerical("paper table has fewer than 3 meshes".into()))?,
        paper,
        observed_order: order(&low_names, &low_pts),
        excluded,
    })
}

/// `convergence.json`: provenance, the inputs and the extrapolation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TableRecord {
    pub pollen_version: String,
    pub git_revision: String,
    /// The forward run directories read.
    pub runs: Vec<String>,
    pub extrapolation: Extrapolation,
}

/// Keys of `convergence.json` that may be null.
const JSON_NULLABLE: &[&str] = &[
    "lowest",
    "forward",
    "c3",
    "e_inf_stderr",
    "observed_order",
    "p",
    "e_inf",
];

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// The markdown table of the report (and `convergence.md`): one line per mesh, then the
/// limit estimates.
pub fn markdown(rows: &[MeshRow], ex: &Extrapolation) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| mesh | (R0/a)^2 built | faces | E/rho_ex at {dv} (branch) | paper | forward | C3-seeded branch | \
         C3-restricted branch (own C3 mesh) | \
         C3 lost at: forward / C3-seeded / minimum | error vs limit | wall time forward / all runs |",
        dv = ex.dv
    );
    let _ = writeln!(
        s,
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for r in rows {
        let flag = |e: Option<f64>, c: Option<bool>| match (e, c) {
            (Some(e), Some(false)) => format!("{e:.3} (unconverged)"),
            (e, _) => opt(e, 3),
        };
        let _ = writeln!(
            s,
            "| {} | {:.1} | {} | {} | {} | {} | {} | {} | {} / {} / {} | {} | {:.1} s / {:.1} s |",
            r.run,
            r.r2_mesh,
            r.faces,
            match (&r.energy_035, &r.branch) {
                (Some(e), Some(b)) => format!("{e:.3} ({b})"),
                _ => "none usable".into(),
            },
            opt(r.paper_energy_035, 1),
            flag(r.energy_035_forward, r.converged_035_forward),
            flag(r.energy_035_c3, r.converged_035_c3),
            match (r.energy_035_sym, r.r2_mesh_sym) {
                (Some(e), Some(m)) => format!(
                    "{} (mesh {m:.1}, {:.0} s; lowest until {})",
                    flag(Some(e), r.converged_035_sym),
                    r.seconds_sym.unwrap_or(0.0),
                    opt(r.sym_crossing_dv, 3)
                ),
                _ => "-".into(),
            },
            opt(r.transition_dv, 3),
            opt(r.c3_transition_dv, 3),
            opt(r.transition_dv_min, 3),
            match (r.error_vs_limit, r.rel_error) {
                (Some(d), Some(q)) => format!("{d:+.3} ({:+.2} %)", 100.0 * q),
                _ => "-".into(),
            },
            r.seconds,
            r.seconds_total
        );
    }
    let fit = |f: &Option<Fit>| match f {
        Some(f) => format!(
            "{:.3}{} (C = {:.1}, rms residual {:.3}, {} meshes)",
            f.e_inf,
            f.e_inf_stderr
                .map_or(String::new(), |e| format!(" +- {e:.3}")),
            f.c,
            f.residual_rms,
            f.meshes.len()
        ),
        None => "not enough usable meshes".into(),
    };
    let _ = writeln!(s);
    let _ = writeln!(s, "Continuum limit, assumed model {}:", ex.model);
    let _ = writeln!(s, "- lowest branch: E_inf = {}", fit(&ex.lowest));
    let _ = writeln!(s, "- forward pathway alone: E_inf = {}", fit(&ex.forward));
    let _ = writeln!(s, "- C3-seeded branch alone: E_inf = {}", fit(&ex.c3));
    let _ = writeln!(
        s,
        "- the paper's energies (given to 0.1): E_inf = {}",
        fit(&Some(ex.paper.clone()))
    );
    let order = |o: &ObservedOrder| match (o.p, o.e_inf) {
        (Some(p), Some(e)) => format!("p = {p:.2} (E_inf = {e:.3}) from {}", o.meshes.join(", ")),
        _ => format!("undefined ({}) from {}", o.status, o.meshes.join(", ")),
    };
    let _ = writeln!(
        s,
        "- observed order in a (E = E_inf + C a^p, three finest meshes): {}; paper's: {}",
        ex.observed_order
            .as_ref()
            .map_or("fewer than three usable meshes".into(), order),
        order(&ex.paper_observed_order)
    );
    for e in &ex.excluded {
        let _ = writeln!(s, "- not fitted: {e}");
    }
    s
}

/// Markers of the generated block in the report.
pub const REPORT_BEGIN: &str =
    "<!-- convergence-table: begin (generated by `pollen convergence-table --report`) -->";
pub const REPORT_END: &str = "<!-- convergence-table: end -->";

/// `text` with the block between [`REPORT_BEGIN`] and [`REPORT_END`] replaced by `table`.
pub fn splice(text: &str, table: &str) -> std::result::Result<String, String> {
    let b = text
        .find(REPORT_BEGIN)
        .ok_or_else(|| format!("no line {REPORT_BEGIN}"))?;
    let after = b + REPORT_BEGIN.len();
    let e = text[after..]
        .find(REPORT_END)
        .map(|e| after + e)
        .ok_or_else(|| format!("no line {REPORT_END} after the begin marker"))?;
    // Blank lines around the table: a markdown table must not continue an HTML block.
    Ok(format!(
        "{}\n\n{}\n\n{}",
        &text[..after],
        table.trim_matches('\n'),
        &text[e..]
    ))
}

/// What [`write_outputs`] wrote.
#[derive(Clone, Debug)]
pub struct Written {
    pub csv: PathBuf,
    pub json: PathBuf,
    pub markdown: PathBuf,
}

/// The CSV bytes of the rows (empty fields for absent values, no NaN).
pub fn csv_bytes(path: &Path, rows: &[MeshRow]) -> Result<Vec<u8>> {
    rundir::csv_bytes_nullable(path, rows, NULLABLE)
}

/// Read `convergence.csv` back.
pub fn read_csv(path: &Path) -> Result<Vec<MeshRow>> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| bad(path, e.to_string()))?;
    let rows = reader
        .deserialize::<MeshRow>()
        .enumerate()
        .map(|(i, r)| r.map_err(|e| bad(path, format!("row {}: {e}", i + 1))))
        .collect::<Result<Vec<MeshRow>>>()?;
    if rows.is_empty() {
        return Err(bad(path, "no meshes"));
    }
    Ok(rows)
}

/// Write `csv` and, beside it, the same stem with `.json` and `.md` (all three atomically,
/// together).
pub fn write_outputs(
    csv: &Path,
    runs: &[PathBuf],
    rows: &[MeshRow],
    ex: &Extrapolation,
) -> Result<Written> {
    if let Some(dir) = csv.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let json = csv.with_extension("json");
    let md = csv.with_extension("md");
    let record = TableRecord {
        pollen_version: env!("CARGO_PKG_VERSION").into(),
        git_revision: rundir::GIT_REV.into(),
        runs: runs.iter().map(|p| p.display().to_string()).collect(),
        extrapolation: ex.clone(),
    };
    rundir::write_all_atomic(&[
        (csv.to_path_buf(), csv_bytes(csv, rows)?),
        (
            json.clone(),
            rundir::json_bytes_finite(&json, &record, JSON_NULLABLE)?,
        ),
        (md.clone(), markdown(rows, ex).into_bytes()),
    ])?;
    Ok(Written {
        csv: csv.to_path_buf(),
        json,
        markdown: md,
    })
}

/// `pollen convergence-table`: read the convergence stage `stage`, write `out` (CSV) with its
/// `.json` and `.md` siblings, and with `report` splice the markdown table into that file
/// between [`REPORT_BEGIN`] and [`REPORT_END`]. Returns what was written and the markdown.
pub fn run_table(stage: &Path, out: &Path, report: Option<&Path>) -> Result<(Written, String)> {
    let dirs = mesh_dirs(stage)?;
    let (rows, ex) = read_table(&dirs)?;
    let written = write_outputs(out, &dirs, &rows, &ex)?;
    let md = markdown(&rows, &ex);
    if let Some(path) = report {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let spliced = splice(&text, &md).map_err(|e| bad(path, e))?;
        rundir::write_atomic(path, spliced.as_bytes())?;
    }
    Ok((written, md))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::fixtures::fixture;

    fn names(n: usize) -> Vec<String> {
        (0..n).map(|k| format!("m{k}")).collect()
    }

    /// Exact data of E = E_inf + C a^p on the paper's four mesh sizes.
    fn exact(p: f64) -> Vec<(f64, f64)> {
        PAPER_ENERGY_035
            .iter()
            .map(|m| {
                let a = 1.0 / m.0.sqrt();
                (a, 27.9 + 800.0 * a.powf(p))
            })
            .collect()
    }

    #[test]
    fn least_squares_recovers_an_exact_a2_limit() {
        let pts = exact(2.0);
        let f = fit_a2("t", &names(4), &pts).expect("fit");
        assert!((f.e_inf - 27.9).abs() < 1e-10, "{f:?}");
        assert!((f.c - 800.0).abs() < 1e-6, "{f:?}");
        assert!(f.residual_rms < 1e-10 && f.e_inf_stderr.expect("4 meshes") < 1e-9);
        // Two meshes: exact, no residual, no standard error.
        let two = fit_a2("t", &names(2), &pts[..2]).expect("fit");
        assert!((two.e_inf - 27.9).abs() < 1e-9 && two.e_inf_stderr.is_none());
        // One mesh, or one size twice, cannot be fitted.
        assert!(fit_a2("t", &names(1), &pts[..1]).is_err());
        assert!(fit_a2("t", &names(2), &[pts[0], pts[0]]).is_err());
        assert!(fit_a2("t", &names(2), &[pts[0], (pts[1].0, f64::NAN)]).is_err());
    }

    #[test]
    fn observed_order_of_power_law_data() {
        for p in [1.0, 2.0, 3.0] {
            let pts = exact(p);
            let o = observed_order(&names(3), [pts[1], pts[2], pts[3]]);
            assert_eq!(o.status, "ok");
            assert!((o.p.expect("order") - p).abs() < 1e-9, "{o:?}");
            assert!((o.e_inf.expect("limit") - 27.9).abs() < 1e-9, "{o:?}");
        }
        // The differences change sign: no order.
        let mut pts = exact(2.0);
        pts[2].1 = pts[3].1 - 0.1;
        let o = observed_order(&names(3), [pts[1], pts[2], pts[3]]);
        assert!(o.p.is_none() && o.e_inf.is_none());
        assert!(o.status.starts_with("non-monotone"), "{o:?}");
        // Equal energies, unordered meshes: no order either.
        let flat = observed_order(&names(3), [(0.3, 1.0), (0.2, 1.0), (0.1, 0.5)]);
        assert!(flat.p.is_none() && flat.status.contains("same energy"));
        let unordered = observed_order(&names(3), [(0.1, 3.0), (0.2, 2.0), (0.3, 1.0)]);
        assert!(unordered.p.is_none());
        // Slower than any positive order (the middle difference is too small).
        let slow = observed_order(&names(3), [(0.3, 3.0), (0.2, 2.99), (0.1, 1.0)]);
        assert!(
            slow.p.is_none() && slow.status.contains("slower"),
            "{slow:?}"
        );
    }

    #[test]
    fn paper_energies_extrapolate_below_the_finest_mesh() {
        let ex = extrapolate(&[]).expect("paper fit");
        assert!(ex.lowest.is_none() && ex.observed_order.is_none());
        assert!(
            ex.paper.e_inf < 28.0 && ex.paper.e_inf > 27.0,
            "{:?}",
            ex.paper
        );
        assert_eq!(ex.paper.meshes.len(), 4);
    }

    fn copy_run(from: &Path, to: &Path) {
        std::fs::create_dir_all(to).expect("dir");
        for f in ["run.json", "pathway.csv"] {
            std::fs::copy(from.join(f), to.join(f)).expect("copy");
        }
    }

    fn edit_rows(dir: &Path, f: impl Fn(&mut Row)) {
        let path = dir.join("pathway.csv");
        let mut rows: Vec<Row> = csv::Reader::from_path(&path)
            .expect("csv")
            .deserialize()
            .collect::<std::result::Result<_, _>>()
            .expect("rows");
        rows.iter_mut().for_each(f);
        rundir::write_csv(&path, &rows).expect("write");
    }

    fn temp(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("pollen-convergence-{name}-{}", std::process::id()));
        if d.exists() {
            std::fs::remove_dir_all(&d).expect("clear");
        }
        std::fs::create_dir_all(&d).expect("temp");
        d
    }

    #[test]
    fn table_of_the_fixture_runs() {
        let stage = crate::render::fixtures::fixtures_root().join("convergence");
        let dirs = mesh_dirs(&stage).expect("dirs");
        let runs: Vec<String> = dirs
            .iter()
            .map(|d| d.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(runs, ["r422.3", "r532.3", "r592.4", "r1044.6"]);
        let (rows, ex) = read_table(&dirs).expect("table");
        for w in rows.windows(2) {
            assert!(w[1].a < w[0].a && w[1].faces > w[0].faces, "{rows:?}");
        }
        for r in &rows {
            assert_eq!(r.branch.as_deref(), Some("forward"), "{r:?}");
            assert_eq!(r.energy_035, r.energy_035_forward);
            assert_eq!(r.converged_035_forward, Some(true));
            assert!(r.energy_035_c3.is_none() && r.note == "no C3 run", "{r:?}");
            assert_eq!(r.seconds_total, r.seconds);
            assert_eq!(r.solver, "newton");
            // Quick meshes are not the paper's: no paper energy is claimed for them.
            assert!(r.paper_energy_035.is_none());
            let l = ex.lowest.as_ref().expect("fit").e_inf;
            assert!((r.error_vs_limit.expect("error") - (r.energy_035.unwrap() - l)).abs() < 1e-12);
        }
        assert_eq!(ex.lowest.as_ref().unwrap().meshes.len(), 4);
        assert!(ex.observed_order.is_some() && ex.excluded.is_empty());
        // The committed table fixture is this table (`make fixtures` rewrites it).
        let committed = std::fs::read(stage.join("convergence.csv")).expect("fixture csv");
        let now = csv_bytes(&stage.join("convergence.csv"), &rows).expect("csv");
        assert!(
            committed == now,
            "tests/fixtures/convergence/convergence.csv is stale: run `make fixtures`"
        );
    }

    /// Branches equal to within `SAME_ENERGY` keep the forward name; a lower one wins.
    #[test]
    fn the_lowest_branch_keeps_the_forward_name_when_another_ties_to_noise() {
        let tie = [(27.842855051, "forward"), (27.842855050, "c3")];
        assert_eq!(lowest_branch(&tie), Some((27.842855051, "forward")));
        let lower = [(28.389, "forward"), (27.838, "c3")];
        assert_eq!(lowest_branch(&lower), Some((27.838, "c3")));
        let only = [(27.8, "c3")];
        assert_eq!(lowest_branch(&only), Some((27.8, "c3")));
        assert_eq!(lowest_branch(&[]), None);
    }

    #[test]
    fn the_restricted_branch_stops_being_lowest_where_it_rises_for_good() {
        let row = |dv: f64, energy: f64, converged: bool| Row {
            direction: "forward".into(),
            dv,
            energy,
            converged,
            ..Default::default()
        };
        // Above at 0.1 (mesh noise), below at 0.2 and 0.3, above from 0.4 on; the free run's
        // unconverged step at 0.3 is not compared against, the other branch's is.
        let sym = [
            row(0.0, 0.0, true),
            row(0.1, 1.1, true),
            row(0.2, 1.9, true),
            row(0.3, 2.8, true),
            row(0.4, 4.3, true),
            row(0.5, 5.5, true),
        ];
        let fwd = [
            row(0.0, 0.0, true),
            row(0.1, 1.0, true),
            row(0.2, 2.0, true),
            row(0.3, 2.0, false),
            row(0.4, 4.2, true),
            row(0.5, 5.0, true),
        ];
        let other = [row(0.3, 3.0, true), row(0.4, 4.1, true)];
        let x = sym_crossing(&sym, &[&fwd, &other]).expect("crossing");
        // Last at or below at 0.3 (2.8 - 3.0 = -0.2), above at 0.4 (4.3 - 4.1 = +0.2).
        assert!((x - 0.35).abs() < 1e-12, "{x}");
        // Still lowest at its last volume, or never lowest: no crossing.
        assert_eq!(sym_crossing(&sym[..4], &[&fwd, &other]), None);
        let high: Vec<Row> = sym
            .iter()
            .map(|r| row(r.dv, r.energy + 9.0, true))
            .collect();
        assert_eq!(sym_crossing(&high, &[&fwd, &other]), None);
    }

    /// The C3 sibling is read; a lower C3 branch is the answer; an unconverged step is marked
    /// and never the answer; a missing forward run is refused.
    #[test]
    fn branches_unconverged_steps_and_missing_runs() {
        let tmp = temp("branches");
        let src = fixture("convergence", "r422.3");
        let run = tmp.join("r422.3");
        copy_run(&src, &run);
        let c3 = sibling(&run, C3_SUFFIX);
        copy_run(&src, &c3);
        let base = read_mesh(&run).expect("mesh");
        let e_fwd = base.energy_035_forward.expect("forward energy");

        // Same energies: the same branch, forward kept; C3 never above; the same transition
        // (the C3 rows measured against the forward run's floor).
        assert_eq!(base.branch.as_deref(), Some("forward"));
        let t = base.transition_dv.expect("fixture pathways break C3");
        assert!((base.c3_transition_dv.expect("c3 transition") - t).abs() < 1e-12);
        assert_eq!(base.transition_dv_min, Some(t));
        assert_eq!(base.energy_035_c3, Some(e_fwd));

        // The C3 branch below the forward pathway up to 0.125, above it from 0.15 (while still
        // symmetric): the minimum-energy pathway breaks where the energies cross, 0.1375.
        assert!(t > 0.15, "{t}");
        edit_rows(&c3, |r| r.energy += if r.dv < 0.14 { -0.1 } else { 0.1 });
        let m = read_mesh(&run).expect("mesh");
        assert_eq!(m.branch.as_deref(), Some("forward"));
        let x = m.transition_dv_min.expect("crossing");
        assert!((x - 0.1375).abs() < 1e-9, "{m:?}");
        // Above already at the first common volume: the forward pathway's own transition.
        assert_eq!(
            min_pathway_transition(&[(0.2, 1.0, 2.0)], Some(0.18), Some(0.25)),
            Some(0.18)
        );
        assert_eq!(
            min_pathway_transition(&[(0.2, 1.0, 2.0)], None, None),
            Some(0.2)
        );
        // Never above while symmetric (it rises only after breaking): the C3 branch's break.
        let c = [(0.2, 1.0, 0.9), (0.3, 1.0, 1.5)];
        assert_eq!(
            min_pathway_transition(&c, Some(0.18), Some(0.25)),
            Some(0.25)
        );
        assert_eq!(
            min_pathway_transition(&c, Some(0.18), None),
            Some(0.2 + 0.1 / 0.6 * 0.1)
        );

        // C3 lower at 0.35: the C3 branch is the answer.
        edit_rows(&c3, |r| r.energy -= 2.0);
        let m = read_mesh(&run).expect("mesh");
        assert_eq!(m.branch.as_deref(), Some("c3"));
        assert_eq!(m.transition_dv_min, m.c3_transition_dv);
        assert!(
            (m.energy_035.unwrap() - (e_fwd - 1.9)).abs() < 1e-9,
            "{m:?}"
        );

        // The C3 step at 0.35 unconverged: marked, not used; forward is the answer.
        edit_rows(&c3, |r| {
            if (r.dv - CONVERGENCE_DV).abs() < 1e-9 {
                r.converged = false;
            }
        });
        let m = read_mesh(&run).expect("mesh");
        assert_eq!(m.branch.as_deref(), Some("forward"));
        assert_eq!(m.converged_035_c3, Some(false));
        assert!(m.note.contains("c3 at 0.35: unconverged"), "{}", m.note);

        // Both unconverged: no energy, excluded from the fit with the reason.
        edit_rows(&run, |r| {
            if (r.dv - CONVERGENCE_DV).abs() < 1e-9 {
                r.converged = false;
            }
        });
        let m = read_mesh(&run).expect("mesh");
        assert!(m.energy_035.is_none() && m.branch.is_none());
        assert_eq!(m.energy_035_forward, Some(e_fwd), "kept, flagged");
        assert!(
            m.note.contains("forward at 0.35: unconverged"),
            "{}",
            m.note
        );
        let ex = extrapolate(std::slice::from_ref(&m)).expect("ex");
        assert!(ex.lowest.is_none());
        assert!(ex.excluded[0].contains("unconverged"), "{:?}", ex.excluded);

        // No NaN and empty fields for absent values; the CSV reads back equal.
        let mut rows = vec![m, base];
        fill_errors(&mut rows, Some(28.0));
        let csv = tmp.join("convergence.csv");
        let w = write_outputs(&csv, std::slice::from_ref(&run), &rows, &ex).expect("written");
        let text = std::fs::read_to_string(&w.csv).expect("csv");
        assert!(!text.to_lowercase().contains("nan"), "{text}");
        assert_eq!(read_csv(&w.csv).expect("read back"), rows);
        let json = std::fs::read_to_string(&w.json).expect("json");
        assert!(json.contains("\"lowest\": null") && json.contains("E(a) = E_inf + C a^2"));
        let md = std::fs::read_to_string(&w.markdown).expect("md");
        assert!(
            md.contains("none usable") && md.contains("(unconverged)"),
            "{md}"
        );

        // A missing forward run is an error that says what to run.
        let e = read_mesh(&tmp.join("r532.3")).expect_err("missing");
        let msg = e.to_string();
        assert!(
            msg.contains("run.json") && msg.contains("convergence"),
            "{msg}"
        );
        assert!(mesh_dirs(&tmp.join("nothing")).is_err());
        std::fs::remove_dir_all(&tmp).ok();
    }

    #[test]
    fn report_block_is_replaced() {
        let text = format!("# R\n\nbefore\n{REPORT_BEGIN}\nold\nlines\n{REPORT_END}\nafter\n");
        let out = splice(&text, "| new |\n").expect("spliced");
        assert_eq!(
            out,
            format!("# R\n\nbefore\n{REPORT_BEGIN}\n\n| new |\n\n{REPORT_END}\nafter\n")
        );
        assert_eq!(splice(&out, "| new |").expect("again"), out);
        assert!(splice("no markers", "x").is_err());
        assert!(splice(&format!("{REPORT_BEGIN}\n"), "x").is_err());
    }
}
