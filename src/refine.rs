//! Neighbour continuation of a phase diagram: every grid point restarted from the answers of
//! its grid neighbours.
//!
//! # Why
//! The branch search of [`crate::phase`] starts every point from the sphere (plus restarts near
//! the target volume). Each point is blind to what its neighbours found: at n = 3, f = 0.2 the
//! answer's energy doubles from gamma = 3000 (a cup, E/rho_ex 21.9) to 5000 (elongated, 39.5),
//! which suggests a low branch that the search at gamma = 5000 never reaches. The SI's remedy,
//! done by hand, is to seed a shape from another solution; this is that, for every pair of
//! neighbours and recorded.
//!
//! # What it does
//! For a point P and each grid neighbour Q (same f and the next gamma up or down, or same gamma
//! and the next f), a single constrained solve at the diagram's volume with P's material,
//! started from Q's answer shape (`answer.ply`, written by every point since this existed): the
//! branch `neighbour-<Q>` of P, recorded with the energy of the answer it started from
//! (`seed_energy`). The branch replaces P's answer only if it is admissible (converged, no
//! self-intersection) and lower than the current answer by more than the scene's relative
//! `energy_tol` (or the current answer is not admissible): a branch that merely finds the same
//! minimum again does not flip the answer. Rounds are Jacobi sweeps, so the result does not
//! depend on the order or the thread count: round 1 tries every neighbour pair, round k only the
//! pairs whose source answer changed in round k - 1, until nothing changes or the round limit.
//!
//! # A function of the search results
//! The refinement never edits a point's `point.json` (the branch search's result) or its
//! `answer.ply`: it starts from those every time and writes its outcome beside them, as
//! `refined.json` for every point it changed (the point's result with its `neighbour-*`
//! branches and, where one won, the new answer), then `refine.json` in the diagram's directory
//! with a stamp of its inputs (every done point's stamp and answer energy), the round cap and
//! the list of changed points. So the refined diagram depends only on
//! the set of search results: a diagram solved in pieces, refined in between, ends exactly where
//! a one-shot run ends, and a refinement whose inputs are unchanged is not redone. Collecting a
//! diagram ([`crate::phase::collect_partial`]) uses the refined results only when `refine.json`
//! matches the current search results, else the search results themselves.
//!
//! # Answer shapes
//! A neighbour solve starts from the source's `answer.ply`, which the sweep writes but git does
//! not keep (457 kB a point at the paper's resolution). On a fresh checkout the refinement first
//! recomputes every missing answer of a converged point from its branch alone
//! ([`Sweep::answer`]: the forward sweep as far as that branch starts, then the branch; not the
//! other branches or the minimum-volume continuation), checks that it has the recorded energy,
//! and writes it as `answer.ply`. Only converged answers seed neighbours; a converged point
//! whose answer could not be recovered is reported (`without_answer`) and seeds none. A failed
//! recovery is checkpointed too (keyed by the point's stamp, branch, recorded energy and seed),
//! so an interrupted refinement resumed does not spend the same minutes failing again.
//!
//! # Minimum volume
//! In a scene that follows each point past the diagram's volume (`min_volume`, n = 1), a row's
//! minimum-volume end belongs to its answer: for every answer the refinement changed, the
//! continuation is run again from the new answer once the rounds are done
//! ([`Sweep::min_volume`]; `continued` in the report).
//!
//! # Limits
//! The stamp of a refinement is the search results it started from, not which answer shapes
//! were on disk: a refinement recorded with `without_answer` points stays up to date until the
//! search results change (delete `refine.json` to redo it). A refined point keeps its stamp (the
//! grid point is the same); its `seconds` include the refinement's solves.

use crate::error::{Error, Result};
use crate::phase::{
    self, Branch, PhaseContext, PhasePlan, PointResult, PointSpec, Recomputed, Sweep, ANSWER_FILE,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What [`refine`] reports while it runs.
#[derive(Clone, Copy, Debug)]
pub enum Event<'a> {
    /// A lost answer shape of `point` was recomputed ([`Sweep::answer`]) in `seconds`;
    /// `recovered` is false if it could not be (the point then seeds no neighbour): its
    /// branch reached E/rho_ex `reached` (None: not the diagram's volume) where the point
    /// records `recorded`. `resumed` if that failure was read back from the checkpoint of an
    /// interrupted refinement.
    Answer {
        point: &'a str,
        recovered: bool,
        resumed: bool,
        recorded: f64,
        reached: Option<f64>,
        seconds: f64,
    },
    /// The neighbour solve of `point` from the answer of `from` ended as `branch`; `resumed`
    /// if it was read back from the checkpoint of an interrupted refinement ([`Checkpoints`])
    /// rather than solved now.
    Solve {
        point: &'a str,
        from: &'a str,
        branch: &'a Branch,
        resumed: bool,
    },
}

/// Name of the branch of a point started from the answer of `q`.
pub fn branch_name(q: &PointSpec) -> String {
    format!("neighbour-{}", q.name())
}

/// Grid neighbours of every point of `points` (indices into it): same f and adjacent gamma, or
/// same gamma and adjacent f, adjacency taken over the values present in `points`.
pub fn neighbours(points: &[PointSpec]) -> Vec<Vec<usize>> {
    let sorted = |key: fn(&PointSpec) -> f64| {
        let mut v: Vec<f64> = points.iter().map(key).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let fs = sorted(|p| p.f);
    let gs = sorted(|p| p.gamma);
    let index = |v: &[f64], x: f64| v.iter().position(|&y| y == x);
    let at: Vec<(usize, usize)> = points
        .iter()
        .map(|p| {
            (
                index(&fs, p.f).expect("f listed"),
                index(&gs, p.gamma).expect("gamma listed"),
            )
        })
        .collect();
    at.iter()
        .map(|&(i, j)| {
            (0..points.len())
                .filter(|&k| {
                    let (a, b) = at[k];
                    (a == i && b.abs_diff(j) == 1) || (b == j && a.abs_diff(i) == 1)
                })
                .collect()
        })
        .collect()
}

/// What [`refine`] did.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct RefineReport {
    /// The refinement of exactly these search results was on disk already: nothing solved.
    #[serde(default)]
    pub cached: bool,
    /// Rounds that solved something.
    pub rounds: usize,
    /// Single solves started (one per point and neighbour tried).
    pub solves: usize,
    /// Points whose answer changed: (point, new branch, old E/rho_ex, new E/rho_ex). A
    /// converged answer is replaced only by a lower one; an unconverged answer by any
    /// admissible branch, so the new energy may be higher there ([`RefineReport::changes`]).
    pub improved: Vec<(String, String, f64, f64)>,
    /// Converged points without a usable answer shape (no `answer.ply`, or one whose energy
    /// does not match its point.json) that could not be recomputed either: they are refined but
    /// seed no neighbour.
    pub without_answer: Vec<String>,
    /// Points whose lost answer shape was recomputed ([`Sweep::answer`]) and written.
    #[serde(default)]
    pub recovered: Vec<String>,
    /// The points of `without_answer` whose answer branch was solved again: what it reached
    /// against what the point records (empty in reports written before it was kept).
    #[serde(default)]
    pub unrecovered: Vec<Unrecovered>,
    /// Wall time of recomputing the answer shapes (s), part of `seconds`.
    #[serde(default)]
    pub recover_seconds: f64,
    /// Points whose changed answer was continued to the minimum volume again (scenes with
    /// `min_volume`; see the module docs).
    #[serde(default)]
    pub continued: Vec<String>,
    /// Wall time of the refinement (s).
    pub seconds: f64,
}

impl RefineReport {
    /// The changed answers in words: how many, how many of them lower, and how many higher
    /// (each of those replaced an unconverged answer by a converged one: a converged answer
    /// is replaced only by a lower one).
    pub fn changes(&self) -> String {
        let raised = self.improved.iter().filter(|c| c.3 >= c.2).count();
        let n = self.improved.len();
        let answers = if n == 1 { "answer" } else { "answers" };
        if raised == 0 {
            format!("{n} {answers} lowered")
        } else {
            format!(
                "{n} {answers} changed ({} lowered; {raised} higher, each replacing an \
                 unconverged answer)",
                n - raised
            )
        }
    }
}

/// A lost answer shape the refinement could not recompute: its branch solved again alone
/// ([`Sweep::redo_branch`]) by this binary does not come back to the recorded energy (to a
/// relative 1e-9, [`phase::answer_matches`]), typically because a solver change since the
/// search sent an asymmetric branch elsewhere.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Unrecovered {
    pub point: String,
    /// The answer's branch (`forward`, `backward`, `symmetric`, `jitter-<seed>`).
    pub branch: String,
    /// E/rho_ex the point records for it.
    pub recorded: f64,
    /// E/rho_ex the branch reached now; None where it did not reach the diagram's volume (or
    /// cannot be redone alone).
    pub reached: Option<f64>,
}

/// One neighbour solve's outcome for a point.
struct Tried {
    branch: Branch,
    x: Vec<f64>,
}

/// Refine the finished points of a diagram with their neighbours' answers (see the module
/// docs), at most `rounds` rounds, then collect the diagram ([`phase::collect_partial`]).
/// `progress` gets an [`Event`] after every recomputed answer and every neighbour solve.
pub fn refine(
    scene_path: &Path,
    plan: &PhasePlan,
    rounds: usize,
    progress: impl Fn(Event) + Sync,
) -> Result<(RefineReport, phase::PartialReport)> {
    let dirs: Vec<PathBuf> = plan
        .points
        .iter()
        .map(|p| phase::point_dir(plan, p))
        .collect();
    let (report, _) = refine_dirs(&plan.ctx, &plan.points, &dirs, &plan.out, rounds, progress)?;
    let collected = phase::collect_partial(scene_path, plan)?;
    Ok((report, collected))
}

/// File of a point's refined result, beside its `point.json`.
pub const REFINED_FILE: &str = "refined.json";
/// File of a diagram's refinement stamp, in the diagram's directory.
pub const STAMP_FILE: &str = "refine.json";

/// `refine.json`: what the refined results were computed from.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct RefineStamp {
    /// [`inputs_stamp`] of the search results.
    inputs: String,
    rounds: usize,
    /// Points the refinement changed, each with a `refined.json`; the others' refined result
    /// is their search result.
    refined: Vec<String>,
    report: RefineReport,
}

/// Stamp of a refinement's inputs: every done point's name, stamp, answer energy (exact bits)
/// and answer branch, in point order.
fn inputs_stamp(points: &[PointSpec], results: &[Option<PointResult>]) -> String {
    let keys: Vec<(String, &str, u64, &str)> = points
        .iter()
        .zip(results)
        .filter_map(|(p, r)| {
            let r = r.as_ref()?;
            Some((
                p.name(),
                r.stamp.as_str(),
                r.energy.to_bits(),
                r.branch.as_str(),
            ))
        })
        .collect();
    crate::scene::stamp_of(&serde_json::to_string(&keys).unwrap_or_default())
}

/// The refined results of the points in `dirs` if `out/refine.json` was written for exactly the
/// search results `search` (any round cap), else None. Points without a search result stay None.
pub fn refined_results(
    points: &[PointSpec],
    dirs: &[PathBuf],
    out: &Path,
    search: &[Option<PointResult>],
) -> Option<Vec<Option<PointResult>>> {
    let st = read_stamp(out)?;
    (st.inputs == inputs_stamp(points, search)).then_some(())?;
    points
        .iter()
        .zip(search)
        .zip(dirs)
        .map(|((p, r), d)| match r {
            Some(r) if st.refined.contains(&p.name()) => {
                read_refined(d, &r.stamp).map(|refined| Some(with_search_versions(refined, r)))
            }
            r => Some(r.clone()),
        })
        .collect()
}

/// A refined result whose search branches carry the analysis versions of the search result
/// they were copied from (`refined.json` files written before [`Branch::analysis_version`] lack
/// them, and the refined answer's version says nothing about the search's branches). Branches
/// the search does not have, the neighbour solves, keep their own.
fn with_search_versions(mut refined: PointResult, search: &PointResult) -> PointResult {
    for b in &mut refined.branches {
        if let Some(s) = search.branches.iter().find(|s| s.name == b.name) {
            b.analysis_version = s.analysis_version;
        }
    }
    refined
}

fn read_stamp(out: &Path) -> Option<RefineStamp> {
    crate::rundir::read_json_record(&out.join(STAMP_FILE))
}

fn read_refined(dir: &Path, stamp: &str) -> Option<PointResult> {
    phase::read_stamped_result(&dir.join(REFINED_FILE), stamp)
}

/// [`refine`] on points whose files live in `dirs` (one per point: `point.json` with the
/// point's stamp, `answer.ply`), without collecting; the cluster path ([`crate::sweep`]) keeps
/// its results under other directories than a local run.
pub fn refine_dirs(
    ctx: &PhaseContext,
    points: &[PointSpec],
    dirs: &[PathBuf],
    out: &Path,
    rounds: usize,
    progress: impl Fn(Event) + Sync,
) -> Result<(RefineReport, Vec<Option<PointResult>>)> {
    let start = Instant::now();
    let search: Vec<Option<PointResult>> = points
        .iter()
        .zip(dirs)
        .map(|(p, d)| phase::read_point_file(d, &phase::stamp(ctx, p)))
        .collect();
    let inputs = inputs_stamp(points, &search);
    if let Some(st) = read_stamp(out).filter(|st| st.inputs == inputs && st.rounds == rounds) {
        if let Some(refined) = refined_results(points, dirs, out, &search) {
            let report = RefineReport {
                cached: true,
                ..st.report
            };
            return Ok((report, refined));
        }
    }
    let sweep = Sweep::new(ctx)?;
    let tol = ctx.branch.energy_tol;
    let mut results = search.clone();
    let mut report = RefineReport::default();
    let mut answers: Vec<Option<Vec<f64>>> = Vec::with_capacity(points.len());
    for ((p, r), d) in points.iter().zip(&results).zip(dirs) {
        answers.push(match r {
            Some(r) => usable_answer(&sweep, d, p, r)?,
            None => None,
        });
    }
    recover_answers(
        &sweep,
        points,
        dirs,
        &results,
        &mut answers,
        &mut report,
        &progress,
    )?;
    let nbrs = neighbours(points);
    let mut changed = vec![true; points.len()];
    let mut adopted = vec![false; points.len()];
    for _ in 0..rounds {
        // The pairs to try: P done, Q with an admissible answer that changed last round (every
        // answer counts as changed in round 1; a change is a lower energy or a first converged
        // answer, so no pair is ever tried twice from the same answer).
        let tasks: Vec<(usize, Vec<usize>)> = (0..points.len())
            .filter_map(|i| {
                results[i].as_ref()?;
                let qs: Vec<usize> = nbrs[i]
                    .iter()
                    .copied()
                    .filter(|&j| changed[j] && answers[j].is_some())
                    .filter(|&j| results[j].as_ref().is_some_and(|q| q.converged))
                    .collect();
                (!qs.is_empty()).then_some((i, qs))
            })
            .collect();
        if tasks.is_empty() {
            break;
        }
        report.rounds += 1;
        report.solves += tasks.iter().map(|t| t.1.len()).sum::<usize>();
        // One rayon job per (point, neighbour) pair, each a full solve (see
        // `phase::solve_points`): a point with many slow neighbour solves no longer holds one
        // core while the other idles. The pairs come back in task order, so a round's outcome
        // does not depend on the scheduling.
        let pairs: Vec<(usize, usize)> = tasks
            .iter()
            .flat_map(|(i, qs)| qs.iter().map(move |&j| (*i, j)))
            .collect();
        let solved: Vec<(usize, Option<Tried>, Vec<String>)> = pairs
            .par_iter()
            .with_max_len(1)
            .map(|&(i, j)| -> Result<_> {
                let p = &points[i];
                let r = results[i].as_ref().expect("task has a result");
                let name = branch_name(&points[j]);
                let x0 = answers[j].as_ref().expect("task source has an answer");
                let ck = Checkpoints::new(&sweep, &dirs[i], &r.stamp);
                let key = ck.key(&name, x0, r.symmetry_floor);
                let (tried, skipped, resumed) = match ck.read_solve(&name, &key) {
                    Some((tried, skipped)) => (tried, skipped, true),
                    None => {
                        let model = sweep.model(p)?;
                        let mut skipped = Vec::new();
                        let solved =
                            sweep.solve_from(&name, &model, x0, r.symmetry_floor, &mut skipped)?;
                        let tried = solved.map(|(mut branch, x)| {
                            branch.seed_energy = results[j].as_ref().map(|q| q.energy);
                            Tried { branch, x }
                        });
                        ck.write_solve(&name, &key, tried.as_ref(), &skipped);
                        (tried, skipped, false)
                    }
                };
                if let Some(t) = &tried {
                    progress(Event::Solve {
                        point: &p.name(),
                        from: &points[j].name(),
                        branch: &t.branch,
                        resumed,
                    });
                }
                Ok((i, tried, skipped))
            })
            .collect::<Result<_>>()?;
        let mut outcomes: Vec<(usize, Vec<Tried>, Vec<String>)> = Vec::with_capacity(tasks.len());
        for (i, tried, skipped) in solved {
            if outcomes.last().is_none_or(|o| o.0 != i) {
                outcomes.push((i, Vec::new(), Vec::new()));
            }
            let o = outcomes.last_mut().expect("pushed above");
            o.1.extend(tried);
            o.2.extend(skipped);
        }
        // Apply the round (Jacobi: every solve above started from the answers before it).
        let mut next = vec![false; points.len()];
        for (i, tried, skipped) in outcomes {
            let p = &points[i];
            let model = sweep.model(p)?;
            let r = results[i].as_mut().expect("outcome has a result");
            let old_energy = r.energy;
            let adopt = record_round(r, tried, tol);
            r.skipped.extend(skipped);
            match adopt {
                Some((k, x)) => {
                    sweep.set_answer(r, &model, k, &x)?;
                    report
                        .improved
                        .push((p.name(), r.branch.clone(), old_energy, r.energy));
                    answers[i] = Some(x);
                    next[i] = true;
                    adopted[i] = true;
                }
                None => phase::recount(r, tol),
            }
        }
        changed = next;
    }
    if ctx.min_volume {
        continue_changed(
            &sweep,
            points,
            dirs,
            &mut results,
            &answers,
            &adopted,
            &mut report,
        )?;
    }
    report.seconds = start.elapsed().as_secs_f64();
    // Every refined point first, the stamp last: a refinement killed half-way leaves no stamp,
    // and a stale stamp no longer matches once a file changed.
    // Only points the refinement changed get a file (the others are their search result).
    let _ = std::fs::remove_file(out.join(STAMP_FILE));
    let mut refined = Vec::new();
    for (((p, r), s), d) in points.iter().zip(&results).zip(&search).zip(dirs) {
        let path = d.join(REFINED_FILE);
        match r {
            Some(r) if Some(r) != s.as_ref() => {
                phase::write_result_file(&path, r)?;
                refined.push(p.name());
            }
            _ => {
                if path.exists() {
                    std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
                }
            }
        }
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let st = RefineStamp {
        inputs,
        rounds,
        refined,
        report: report.clone(),
    };
    let path = out.join(STAMP_FILE);
    crate::rundir::write_atomic(
        &path,
        &crate::rundir::json_bytes_finite(&path, &st, &["reached"])?,
    )?;
    for d in dirs {
        remove_checkpoints(d)?;
    }
    Ok((report, results))
}

/// Directory of a point's refinement checkpoints ([`Checkpoints`]), removed once the
/// refinement's stamp is written.
pub const PARTIAL_DIR: &str = "refine-partial";

/// Name of a minimum-volume continuation's checkpoint (and its part of the key).
const MIN_VOLUME_NAME: &str = "min-volume";

/// Name of a failed answer recovery's checkpoint ([`RecoveryFile`]).
const RECOVERY_NAME: &str = "answer-recovery";

/// A failed answer recovery in a checkpoint (`refine-partial/answer-recovery-<key>.json`):
/// the energy its branch reached ([`Unrecovered::reached`]).
#[derive(Serialize, Deserialize)]
struct RecoveryFile {
    key: String,
    git_revision: String,
    reached: Option<f64>,
}

/// A finished neighbour solve in a checkpoint (`refine-partial/<branch>-<key>.json`; the shape
/// in `<branch>-<key>.ply` when the solve gave a branch).
#[derive(Serialize, Deserialize)]
struct SolveFile {
    key: String,
    git_revision: String,
    branch: Option<Branch>,
    skipped: Vec<String>,
}

/// A finished minimum-volume continuation in a checkpoint (`refine-partial/min-volume-<key>.json`).
#[derive(Serialize, Deserialize)]
struct ContinuationFile {
    key: String,
    git_revision: String,
    run: phase::MinVolumeRun,
    skipped: Vec<String>,
    seconds: f64,
}

/// The finished solves of one point's refinement in progress, in `<point>/refine-partial/`.
///
/// A refinement of a paper-resolution diagram takes about an hour and is Jacobi rounds whose
/// results are written only at the end; without these, a refinement stopped half-way starts
/// again from nothing. Every neighbour solve and every minimum-volume continuation is written
/// as it ends, under a key of all it depends on: the point's stamp (scene, mesh, grid point,
/// version), the solve's name, the exact bits of the shape it started from and the noise floor
/// it was read against. A refinement run again on the same search results retraces the same
/// rounds (they do not depend on the order or the thread count), meets the same keys and reads
/// each finished solve back instead of solving it: it ends bit for bit where an uninterrupted
/// one ends. A record of other inputs has another key and is ignored, as is an unreadable one
/// (the solve is then done again). JSON at full precision and binary PLY.
struct Checkpoints<'a> {
    sweep: &'a Sweep<'a>,
    dir: PathBuf,
    stamp: String,
}

impl<'a> Checkpoints<'a> {
    fn new(sweep: &'a Sweep<'a>, point: &Path, stamp: &str) -> Checkpoints<'a> {
        Checkpoints {
            sweep,
            dir: point.join(PARTIAL_DIR),
            stamp: stamp.to_string(),
        }
    }

    /// The key of the solve `name` started from `x0` and read against `floor` (for an answer
    /// recovery: the branch's name, its seed and the recorded energy).
    fn key(&self, name: &str, x0: &[f64], floor: f64) -> String {
        let bytes: Vec<u8> = x0.iter().flat_map(|v| v.to_le_bytes()).collect();
        let shape = crate::render::fnv1a64(&bytes);
        crate::scene::stamp_of(&format!(
            "{}|{name}|{shape:016x}|{:016x}",
            self.stamp,
            floor.to_bits()
        ))
    }

    /// A checkpoint that could not be written costs only that solve's resumption: said on
    /// stderr, and the refinement goes on.
    fn write_json<T: Serialize>(&self, file: &str, v: &T, nullable: &[&str]) {
        let path = self.dir.join(file);
        if let Err(e) = crate::rundir::write_json_finite(&path, v, nullable) {
            eprintln!(
                "warning: {}: refinement checkpoint not written: {e}",
                path.display()
            );
        }
    }

    fn read_json<T: serde::de::DeserializeOwned>(&self, file: &str) -> Option<T> {
        crate::rundir::read_json_record(&self.dir.join(file))
    }

    /// Write a finished neighbour solve (its shape first, the record that names it last).
    fn write_solve(&self, name: &str, key: &str, tried: Option<&Tried>, skipped: &[String]) {
        let file = format!("{name}-{key}");
        if let Some(t) = tried {
            let shape =
                phase::write_shape_file(self.sweep, &self.dir, &format!("{file}.ply"), &t.x);
            if let Err(e) = shape {
                eprintln!(
                    "warning: {}: refinement checkpoint not written: {e}",
                    self.dir.display()
                );
                return;
            }
        }
        let record = SolveFile {
            key: key.into(),
            git_revision: crate::rundir::GIT_REV.into(),
            branch: tried.map(|t| t.branch.clone()),
            skipped: skipped.to_vec(),
        };
        self.write_json(&format!("{file}.json"), &record, &["branch"]);
    }

    /// A finished neighbour solve with this key, if there is a whole record: its outcome
    /// (None: the solve gave no branch) and its skip reasons.
    fn read_solve(&self, name: &str, key: &str) -> Option<(Option<Tried>, Vec<String>)> {
        let file = format!("{name}-{key}");
        let r: SolveFile = self.read_json(&format!("{file}.json"))?;
        (r.key == key).then_some(())?;
        let tried = match r.branch {
            Some(branch) => Some(Tried {
                branch,
                x: phase::read_shape_file(self.sweep, &self.dir, &format!("{file}.ply"))?,
            }),
            None => None,
        };
        Some((tried, r.skipped))
    }

    fn write_continuation(
        &self,
        key: &str,
        run: &phase::MinVolumeRun,
        skipped: &[String],
        seconds: f64,
    ) {
        let record = ContinuationFile {
            key: key.into(),
            git_revision: crate::rundir::GIT_REV.into(),
            run: run.clone(),
            skipped: skipped.to_vec(),
            seconds,
        };
        self.write_json(
            &format!("{MIN_VOLUME_NAME}-{key}.json"),
            &record,
            phase::RESULT_NULLABLE,
        );
    }

    fn write_failed_recovery(&self, key: &str, reached: Option<f64>) {
        let record = RecoveryFile {
            key: key.into(),
            git_revision: crate::rundir::GIT_REV.into(),
            reached,
        };
        self.write_json(
            &format!("{RECOVERY_NAME}-{key}.json"),
            &record,
            &["reached"],
        );
    }

    /// A failed recovery with this key, if one is recorded: the energy its branch reached.
    fn read_failed_recovery(&self, key: &str) -> Option<Option<f64>> {
        let r: RecoveryFile = self.read_json(&format!("{RECOVERY_NAME}-{key}.json"))?;
        (r.key == key).then_some(r.reached)
    }

    fn read_continuation(&self, key: &str) -> Option<ContinuationFile> {
        let r: ContinuationFile = self.read_json(&format!("{MIN_VOLUME_NAME}-{key}.json"))?;
        (r.key == key).then_some(r)
    }
}

/// Remove the refinement checkpoints of the point in `dir`.
fn remove_checkpoints(dir: &Path) -> Result<()> {
    crate::rundir::remove_dir_if_present(&dir.join(PARTIAL_DIR))
}

/// Continue every answer the refinement changed (`adopted`) past the diagram's volume to the
/// minimum volume again ([`Sweep::min_volume`], in parallel over points), so that the row's
/// minimum-volume end is that of its own answer and not of the search's; record the points in
/// `report.continued` and the time in their `seconds`. Each continuation is checkpointed in
/// its point's directory ([`Checkpoints`]), so an interrupted refinement does not run it again.
fn continue_changed(
    sweep: &Sweep,
    points: &[PointSpec],
    dirs: &[PathBuf],
    results: &mut [Option<PointResult>],
    answers: &[Option<Vec<f64>>],
    adopted: &[bool],
    report: &mut RefineReport,
) -> Result<()> {
    let moved: Vec<usize> = (0..points.len()).filter(|&i| adopted[i]).collect();
    let ends: Vec<_> = moved
        .par_iter()
        .with_max_len(1)
        .map(|&i| {
            let t = Instant::now();
            let r = results[i].as_ref().expect("an adopted answer has a result");
            let x = answers[i].as_ref().expect("an adopted answer has a shape");
            let ck = Checkpoints::new(sweep, &dirs[i], &r.stamp);
            let key = ck.key(MIN_VOLUME_NAME, x, r.symmetry_floor);
            if let Some(c) = ck.read_continuation(&key) {
                return Ok((i, c.run, c.skipped, c.seconds));
            }
            let mut skipped = Vec::new();
            let model = sweep.model(&points[i])?;
            let end = sweep.min_volume(&model, x, r.symmetry_floor, &mut skipped)?;
            let seconds = t.elapsed().as_secs_f64();
            ck.write_continuation(&key, &end, &skipped, seconds);
            Ok((i, end, skipped, seconds))
        })
        .collect::<Result<_>>()?;
    for (i, end, skipped, secs) in ends {
        let r = results[i].as_mut().expect("an adopted answer has a result");
        end.record(r);
        r.skipped.extend(skipped);
        r.seconds += secs;
        report.continued.push(points[i].name());
    }
    Ok(())
}

/// Record one round's neighbour branches in `r` and pick the one that replaces the answer,
/// if any: the lowest admissible one that [`replaces`] it. A branch of the same name from an
/// earlier round is replaced by the new one, except the answer's own record when its neighbour
/// was retried (from a changed answer) without gain: that record stays, since the answer fields
/// describe it, and only its `seed_energy` moves to the source just tried, so the same pair is
/// not tried again. Returns the adopted branch's index in `r.branches` (once every branch of the
/// round is in place) and its shape.
fn record_round(r: &mut PointResult, tried: Vec<Tried>, tol: f64) -> Option<(usize, Vec<f64>)> {
    let mut best: Option<usize> = None;
    for (k, t) in tried.iter().enumerate() {
        let current = best.map_or((r.energy, r.converged), |b| (tried[b].branch.energy, true));
        if replaces(current, &t.branch, tol) {
            best = Some(k);
        }
    }
    let answer_name = r.branch.clone();
    let keeps_old = |k: usize, t: &Tried| t.branch.name == answer_name && best != Some(k);
    r.branches.retain(|b| {
        !tried
            .iter()
            .enumerate()
            .any(|(k, t)| t.branch.name == b.name && !keeps_old(k, t))
    });
    let mut adopt = None;
    for (k, t) in tried.into_iter().enumerate() {
        r.seconds += t.branch.seconds;
        if keeps_old(k, &t) {
            if let Some(b) = r.branches.iter_mut().find(|b| b.name == answer_name) {
                b.seed_energy = t.branch.seed_energy;
            }
            continue;
        }
        r.branches.push(t.branch);
        if best == Some(k) {
            adopt = Some((r.branches.len() - 1, t.x));
        }
    }
    adopt
}

/// Whether the branch `b` replaces the current answer `(energy, admissible)`: `b` is admissible
/// and either the answer is not, or `b` is lower by more than the relative tolerance `tol`.
fn replaces(current: (f64, bool), b: &Branch, tol: f64) -> bool {
    let (e, ok) = current;
    phase::admissible(b) && (!ok || e - b.energy > tol * e.abs().max(1e-12))
}

/// The symmetric-branch seed that recomputing the answer of `points[i]` needs, for every i in
/// `which` whose answer in `results` is the symmetric branch: the smallest-f forward shape at
/// the same gamma, the seed point's `seed.ply` or that shape computed again ([`Sweep::seed`];
/// not written, so no two jobs write one file), in parallel over seed points. Indexed like
/// `points`; None where no seed is needed or none could be had.
pub(crate) fn symmetric_seeds(
    sweep: &Sweep,
    points: &[PointSpec],
    dirs: &[PathBuf],
    results: &[Option<PointResult>],
    which: &[usize],
) -> Result<Vec<Option<Vec<f64>>>> {
    let f_seed = sweep.ctx.f_seed;
    let seed_point = |i: usize| {
        (points[i].f != f_seed)
            .then(|| {
                (0..points.len())
                    .find(|&k| points[k].f == f_seed && points[k].gamma == points[i].gamma)
            })
            .flatten()
    };
    let needs: Vec<usize> = which
        .iter()
        .copied()
        .filter(|&i| results[i].as_ref().is_some_and(|r| r.branch == "symmetric"))
        .collect();
    let mut wanted: Vec<usize> = needs.iter().filter_map(|&i| seed_point(i)).collect();
    wanted.sort_unstable();
    wanted.dedup();
    let seeds: Vec<(usize, Option<Vec<f64>>)> = wanted
        .par_iter()
        .with_max_len(1)
        .map(|&k| {
            let x = match phase::read_seed_file(sweep, &dirs[k]) {
                Some(x) => Some(x),
                None => sweep.seed(&points[k])?,
            };
            Ok((k, x))
        })
        .collect::<Result<_>>()?;
    let mut out = vec![None; points.len()];
    for i in needs {
        out[i] = seed_point(i)
            .and_then(|k| seeds.iter().find(|s| s.0 == k))
            .and_then(|s| s.1.clone());
    }
    Ok(out)
}

/// The point's answer shape if `answer.ply` exists and its energy is the one point.json
/// records ([`phase::answer_matches`]; a stale file from another run is not used).
pub(crate) fn usable_answer(
    sweep: &Sweep,
    dir: &Path,
    p: &PointSpec,
    r: &PointResult,
) -> Result<Option<Vec<f64>>> {
    let Some(x) = phase::read_shape_file(sweep, dir, ANSWER_FILE) else {
        return Ok(None);
    };
    Ok(phase::answer_matches(&sweep.model(p)?, &x, r).then_some(x))
}

/// Recompute the missing answer shapes of the converged points (see the module docs), in
/// parallel over points, write each as the point's `answer.ply` and put it in `answers`;
/// record them in `report` (`recovered`, `without_answer`, `recover_seconds`).
fn recover_answers(
    sweep: &Sweep,
    points: &[PointSpec],
    dirs: &[PathBuf],
    results: &[Option<PointResult>],
    answers: &mut [Option<Vec<f64>>],
    report: &mut RefineReport,
    progress: &(impl Fn(Event) + Sync),
) -> Result<()> {
    let start = Instant::now();
    let missing: Vec<usize> = (0..points.len())
        .filter(|&i| answers[i].is_none() && results[i].as_ref().is_some_and(|r| r.converged))
        .collect();
    let seeds = symmetric_seeds(sweep, points, dirs, results, &missing)?;
    // One rayon job per point: each is a forward sweep of minutes at the paper's resolution.
    let recovered: Vec<(usize, Option<Vec<f64>>, Option<f64>)> = missing
        .par_iter()
        .with_max_len(1)
        .map(|&i| {
            let t = Instant::now();
            let r = results[i]
                .as_ref()
                .expect("missing answers are of done points");
            let ck = Checkpoints::new(sweep, &dirs[i], &r.stamp);
            let seed = seeds[i].as_deref();
            let key = ck.key(
                &format!("{RECOVERY_NAME}-{}", r.branch),
                seed.unwrap_or(&[]),
                r.energy,
            );
            // A recovery that failed before, with the same inputs, fails again: the solves
            // are deterministic.
            let failed_before = ck.read_failed_recovery(&key);
            let (x, reached) = match failed_before {
                Some(reached) => (None, reached),
                None => match sweep.answer(&points[i], r, seed)? {
                    Recomputed::Shape(x) => {
                        phase::write_shape_file(sweep, &dirs[i], ANSWER_FILE, &x)?;
                        (Some(x), Some(r.energy))
                    }
                    failed => {
                        let reached = match failed {
                            Recomputed::Elsewhere(e) if e.is_finite() => Some(e),
                            _ => None,
                        };
                        ck.write_failed_recovery(&key, reached);
                        (None, reached)
                    }
                },
            };
            progress(Event::Answer {
                point: &points[i].name(),
                recovered: x.is_some(),
                resumed: failed_before.is_some(),
                recorded: r.energy,
                reached,
                seconds: t.elapsed().as_secs_f64(),
            });
            Ok((i, x, reached))
        })
        .collect::<Result<_>>()?;
    for (i, x, reached) in recovered {
        match x {
            Some(x) => {
                report.recovered.push(points[i].name());
                answers[i] = Some(x);
            }
            None => {
                let r = results[i]
                    .as_ref()
                    .expect("missing answers are of done points");
                report.without_answer.push(points[i].name());
                report.unrecovered.push(Unrecovered {
                    point: points[i].name(),
                    branch: r.branch.clone(),
                    recorded: r.energy,
                    reached,
                });
            }
        }
    }
    report.recover_seconds = start.elapsed().as_secs_f64();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(fs: &[f64], gs: &[f64]) -> Vec<PointSpec> {
        fs.iter()
            .flat_map(|&f| gs.iter().map(move |&gamma| PointSpec { f, gamma }))
            .collect()
    }

    fn branch(energy: f64, converged: bool) -> Branch {
        phase::test_branch("neighbour-f0.1_g300", energy, converged, 1e-8)
    }

    #[test]
    fn a_neighbour_branch_replaces_only_a_clearly_higher_or_unconverged_answer() {
        let tol = 1e-6;
        assert!(replaces((10.0, true), &branch(9.0, true), tol));
        // The same minimum found again (within the tolerance) does not flip the answer.
        assert!(!replaces((10.0, true), &branch(10.0 - 1e-7, true), tol));
        assert!(!replaces((10.0, true), &branch(11.0, true), tol));
        // An unconverged branch never becomes the answer; any admissible one replaces an
        // inadmissible answer, even a higher one.
        assert!(!replaces((10.0, true), &branch(1.0, false), tol));
        assert!(replaces((10.0, false), &branch(11.0, true), tol));
        let mut crossing = branch(1.0, true);
        crossing.intersections = 2;
        assert!(!replaces((10.0, true), &crossing, tol));
    }

    /// The summary does not call a raised answer (an unconverged one replaced) lowered.
    #[test]
    fn the_summary_counts_raised_answers_apart() {
        let change = |e0: f64, e1: f64| ("p".to_string(), "neighbour-q".to_string(), e0, e1);
        let mut r = RefineReport {
            improved: vec![change(10.0, 9.0), change(5.0, 5.5)],
            ..Default::default()
        };
        assert_eq!(
            r.changes(),
            "2 answers changed (1 lowered; 1 higher, each replacing an unconverged answer)"
        );
        r.improved.pop();
        assert_eq!(r.changes(), "1 answer lowered");
        r.improved.push(change(5.0, 5.5));
        r.improved.push(change(8.0, 7.0));
        assert_eq!(
            r.changes(),
            "3 answers changed (2 lowered; 1 higher, each replacing an unconverged answer)"
        );
    }

    /// A round that retries one neighbour and adopts another: the adopted index still points
    /// at the adopted branch once the retried one's old record is replaced (a bug seen at
    /// n = 3, f = 0.2: the answer was named after the wrong neighbour).
    #[test]
    fn a_round_names_the_branch_it_adopts() {
        let mut old_b = branch(41.0, true);
        old_b.name = "neighbour-f0.2_g10000".into();
        let mut r = PointResult {
            branches: vec![phase::test_branch("forward", 41.6, true, 1e-8), old_b],
            energy: 41.6,
            converged: true,
            ..tiny_result()
        };
        let tried = |name: &str, e: f64| {
            let mut b = branch(e, true);
            b.name = name.into();
            Tried {
                branch: b,
                x: vec![e],
            }
        };
        let round = vec![
            tried("neighbour-f0.2_g5000", 25.2),
            tried("neighbour-f0.2_g10000", 41.62),
        ];
        let (k, x) = record_round(&mut r, round, 1e-6).expect("25.2 replaces 41.6");
        assert_eq!(r.branches[k].name, "neighbour-f0.2_g5000");
        assert_eq!(x, [25.2]);
        let names: Vec<&str> = r.branches.iter().map(|b| b.name.as_str()).collect();
        assert_eq!(
            names,
            ["forward", "neighbour-f0.2_g5000", "neighbour-f0.2_g10000"],
            "the retried branch is replaced, not duplicated"
        );
        // The lowest of several clearly lower branches wins, whatever their order.
        let round = vec![tried("neighbour-a", 30.0), tried("neighbour-b", 20.0)];
        let (k, _) = record_round(&mut r, round, 1e-6).unwrap();
        assert_eq!(r.branches[k].name, "neighbour-b");
        let round = vec![tried("neighbour-c", 20.0), tried("neighbour-d", 30.0)];
        let (k, _) = record_round(&mut r, round, 1e-6).unwrap();
        assert_eq!(r.branches[k].name, "neighbour-c");

        // The answer came from neighbour-c; c is retried from a changed answer and finds a
        // higher state: the answer's record stays (with the new source energy), nothing is
        // adopted, and nothing is duplicated.
        r.branch = "neighbour-c".into();
        r.energy = 20.0;
        let mut again = tried("neighbour-c", 26.0);
        again.branch.seed_energy = Some(7.0);
        let n_before = r.branches.len();
        assert!(record_round(&mut r, vec![again], 1e-6).is_none());
        assert_eq!(r.branches.len(), n_before);
        let c = r.branches.iter().find(|b| b.name == "neighbour-c").unwrap();
        assert_eq!((c.energy, c.seed_energy), (20.0, Some(7.0)));
        // Retried with a gain, it is replaced and adopted.
        let (k, _) = record_round(&mut r, vec![tried("neighbour-c", 18.0)], 1e-6).unwrap();
        assert_eq!(
            (r.branches[k].name.as_str(), r.branches[k].energy),
            ("neighbour-c", 18.0)
        );
        assert_eq!(r.branches.len(), n_before);
    }

    /// A refined result takes the analysis versions of the search branches it copied; its
    /// neighbour solves keep their own.
    #[test]
    fn refined_search_branches_keep_the_search_readings_version() {
        let mut search = tiny_result();
        search.branches = vec![phase::test_branch("forward", 9.0, true, 1e-8)];
        search.branches[0].analysis_version = Some(1);
        let mut refined = search.clone();
        refined.branches[0].analysis_version = None;
        refined.branches.push(branch(8.0, true));
        let out = with_search_versions(refined, &search);
        let versions: Vec<Option<u32>> = out.branches.iter().map(|b| b.analysis_version).collect();
        assert_eq!(versions, [Some(1), Some(crate::analysis::VERSION)]);
    }

    /// A point result with nothing in it but its branches' place (for [`record_round`]).
    fn tiny_result() -> PointResult {
        serde_json::from_value(serde_json::json!({
            "stamp": "s", "pollen_version": "t", "git_revision": "t", "n": 3, "f": 0.2,
            "gamma": 7000.0, "dv": 0.35, "regime": "asymmetric", "elongation": 1.0,
            "eq_size": 1.0, "z_size": 1.0, "energy": 1.0, "e_stretch": 0.5, "e_bend": 0.5,
            "branch": "forward", "n_branches": 1, "energy_gap": null,
            "branches_disagree": false, "symmetry_breaking_dv": null, "symmetry_floor": 1e-3,
            "reached_dv": 0.35, "cn": 0.0, "mirror": 0.0, "n_closed": 0, "converged": true,
            "intersections": 0, "seconds": 1.0, "branches": [], "skipped": [], "section": []
        }))
        .expect("a valid point result")
    }

    /// With `min_volume`, an answer the refinement changes is continued again from the new
    /// answer: the refined row's minimum-volume end is the one of its own answer (equal to a
    /// continuation run by hand from the adopted neighbour solve), the others keep the search's.
    #[test]
    fn a_changed_answer_is_continued_to_its_own_minimum_volume() {
        let dir = std::env::temp_dir().join(format!("pollen-refine-mv-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let scene = dir.join("phase_mv.toml");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            &scene,
            r#"
name = "phase_mv"
[mesh]
r2 = 20.0
[phase]
n = 1
dv = 0.1
dv_step = 0.05
min_volume = true
[grid]
f = [0.1, 0.5]
gamma = [1000]
[branch]
overshoot = 0.05
jitter_span = 0.05
jitter_seeds = [1]
symmetric_from = 0.05
"#,
        )
        .unwrap();
        let plan = phase::PhaseScene::read(&scene)
            .unwrap()
            .plan(&scene, false, &dir)
            .unwrap();
        phase::run(&scene, &plan, |_, _, _, _| {}).unwrap();
        let (q, p) = (&plan.points[0], &plan.points[1]);
        let search_q = phase::cached(&plan, q).unwrap();
        assert!(
            search_q.converged && search_q.min_volume_end.is_some(),
            "{search_q:?}"
        );
        // Mark p's search answer unconverged: any admissible neighbour branch then replaces it.
        let mut search_p = phase::cached(&plan, p).unwrap();
        search_p.converged = false;
        phase::write_point(&plan, p, &search_p).unwrap();

        let (rep, _) = refine(&scene, &plan, 3, |_| {}).unwrap();
        assert_eq!(rep.continued, vec![p.name()], "{rep:?}");
        let refined = read_refined(&phase::point_dir(&plan, p), &search_p.stamp).unwrap();
        assert_eq!(refined.branch, branch_name(q));
        // The same continuation by hand: the neighbour solve from q's answer, then on.
        let sweep = Sweep::new(&plan.ctx).unwrap();
        let model = sweep.model(p).unwrap();
        let xq = phase::read_shape_file(&sweep, &phase::point_dir(&plan, q), ANSWER_FILE).unwrap();
        let floor = search_p.symmetry_floor;
        let mut skipped = Vec::new();
        let (b, x) = sweep
            .solve_from(&branch_name(q), &model, &xq, floor, &mut skipped)
            .unwrap()
            .unwrap();
        assert_eq!(b.energy, refined.energy);
        let run = sweep.min_volume(&model, &x, floor, &mut skipped).unwrap();
        let (end, got) = (
            run.end.clone().unwrap(),
            refined.min_volume_end.clone().unwrap(),
        );
        assert_eq!(
            (run.dv, run.stop.clone()),
            (refined.min_volume_dv, refined.min_volume_stop.clone())
        );
        assert_eq!((end.dv, end.energy), (got.dv, got.energy));
        assert!(refined.seconds > search_p.seconds);

        // A continuation checkpointed by an interrupted refinement (here: the one by hand, its
        // stop marked) is read back, keyed on the exact shape it starts from, not run again.
        let ck = Checkpoints::new(&sweep, &phase::point_dir(&plan, p), &search_p.stamp);
        let key = ck.key(MIN_VOLUME_NAME, &x, floor);
        let marked = phase::MinVolumeRun {
            stop: Some("read back".into()),
            end: Some(end.clone()),
            ..run.clone()
        };
        ck.write_continuation(&key, &marked, &[], 7.0);
        std::fs::remove_file(plan.out.join(STAMP_FILE)).unwrap();
        refine(&scene, &plan, 3, |_| {}).unwrap();
        let again = read_refined(&phase::point_dir(&plan, p), &search_p.stamp).unwrap();
        assert_eq!(again.min_volume_stop.as_deref(), Some("read back"));
        assert_eq!(again.min_volume_dv, run.dv);
        assert_eq!(again.min_volume_end, Some(end));
        assert!(!phase::point_dir(&plan, p).join(PARTIAL_DIR).exists());
        // q's answer did not change (p's unconverged answer seeds nothing): its end is the search's.
        assert!(read_refined(&phase::point_dir(&plan, q), &search_q.stamp)
            .is_none_or(|r| r.min_volume_end.map(|e| e.energy)
                == search_q.min_volume_end.as_ref().map(|e| e.energy)));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn neighbours_are_the_adjacent_grid_values() {
        let pts = grid(&[0.01, 0.1, 0.02], &[3000.0, 300.0]);
        let names = |i: usize| -> Vec<String> {
            let mut v: Vec<String> = neighbours(&pts)[i].iter().map(|&k| pts[k].name()).collect();
            v.sort();
            v
        };
        // f sorted: 0.01, 0.02, 0.1; gamma: 300, 3000.
        assert_eq!(pts[0].name(), "f0.01_g3000");
        assert_eq!(names(0), ["f0.01_g300", "f0.02_g3000"]);
        assert_eq!(pts[4].name(), "f0.02_g3000");
        assert_eq!(names(4), ["f0.01_g3000", "f0.02_g300", "f0.1_g3000"]);
        // A subset: the adjacency is over the values present.
        let sub = grid(&[0.01, 0.1], &[300.0]);
        assert_eq!(neighbours(&sub), [vec![1], vec![0]]);
        assert_eq!(branch_name(&sub[1]), "neighbour-f0.1_g300");
    }

    /// The rows of a diagram CSV without their wall times (which the refinement adds to).
    fn rows_without_seconds(csv: &Path) -> Vec<serde_json::Value> {
        phase::read_csv(csv)
            .unwrap()
            .iter()
            .map(|r| {
                let mut v = serde_json::to_value(r).unwrap();
                v.as_object_mut().unwrap().remove("seconds");
                v
            })
            .collect()
    }

    /// The tiny 2 x 2 diagram of the sweep tests, run and refined: every neighbour pair is
    /// tried, the answers never rise, the search results on disk are untouched, an unchanged
    /// diagram is not refined twice, and a diagram refined in pieces (one point missing, then
    /// completed) ends exactly where the one-shot refinement ends.
    #[test]
    fn a_tiny_diagram_refines_the_same_whichever_way_it_was_solved() {
        let dir = std::env::temp_dir().join(format!("pollen-refine-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let scene =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sweep/phase_tiny.toml");
        let sc = phase::PhaseScene::read(&scene).unwrap();
        let plan = sc.plan(&scene, false, &dir).unwrap();
        phase::run(&scene, &plan, |_, _, _, _| {}).unwrap();
        let point_json = |p: &PointSpec| phase::point_dir(&plan, p).join("point.json");
        let search_bytes: Vec<Vec<u8>> = plan
            .points
            .iter()
            .map(|p| std::fs::read(point_json(p)).unwrap())
            .collect();
        let before: Vec<PointResult> = plan
            .points
            .iter()
            .map(|p| phase::cached(&plan, p).unwrap())
            .collect();
        assert!(before.iter().all(|r| r.converged), "tiny points converge");

        let calls = std::sync::atomic::AtomicUsize::new(0);
        let (rep, collected) = refine(&scene, &plan, 3, |e| {
            assert!(
                matches!(e, Event::Solve { .. }),
                "every answer.ply is there: {e:?}"
            );
            calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .unwrap();
        assert!(!rep.cached && rep.without_answer.is_empty(), "{rep:?}");
        assert!(rep.continued.is_empty(), "no min_volume in this scene");
        // 2 x 2 grid: 8 directed neighbour pairs in round 1, then only the pairs whose source
        // answer changed.
        assert!(rep.solves >= 8, "{rep:?}");
        assert_eq!(calls.into_inner(), rep.solves, "every solve started");
        assert_eq!(collected.done, 4);
        let nbrs = neighbours(&plan.points);
        for (i, (p, old)) in plan.points.iter().zip(&before).enumerate() {
            assert_eq!(
                std::fs::read(point_json(p)).unwrap(),
                search_bytes[i],
                "untouched"
            );
            let dir_p = phase::point_dir(&plan, p);
            let r = read_refined(&dir_p, &old.stamp).expect("refined.json");
            let mut tried: Vec<&str> = r
                .branches
                .iter()
                .filter(|b| b.name.starts_with("neighbour-"))
                .map(|b| b.name.as_str())
                .collect();
            tried.sort();
            let mut want: Vec<String> = nbrs[i]
                .iter()
                .map(|&k| branch_name(&plan.points[k]))
                .collect();
            want.sort();
            assert_eq!(tried, want, "{}: each neighbour once", p.name());
            assert!(
                r.energy <= old.energy,
                "{}: {} > {}",
                p.name(),
                r.energy,
                old.energy
            );
            assert!(r.converged);
            for b in r
                .branches
                .iter()
                .filter(|b| b.name.starts_with("neighbour-"))
            {
                assert!(b.seed_energy.is_some_and(f64::is_finite), "{b:?}");
            }
        }
        let full = rows_without_seconds(&collected.csv);
        let rows = phase::read_csv(&collected.csv).unwrap();
        assert!(rows.iter().all(|r| r.e_neighbour.is_some()), "{rows:?}");

        let (again, _) = refine(&scene, &plan, 3, |_| panic!("nothing to solve")).unwrap();
        assert!(again.cached, "{again:?}");
        let partial = |p: &PointSpec| phase::point_dir(&plan, p).join(PARTIAL_DIR);
        assert!(
            plan.points.iter().all(|p| !partial(p).exists()),
            "the checkpoints go once the stamp is written"
        );

        // Killed half-way (a panic at the third finished solve, after its checkpoint): the run
        // again reads back every solve that had finished and ends where the whole one did.
        std::fs::remove_file(plan.out.join(STAMP_FILE)).unwrap();
        let finished = std::sync::atomic::AtomicUsize::new(0);
        let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            refine(&scene, &plan, 3, |e| {
                if let Event::Solve { resumed, .. } = e {
                    assert!(!resumed, "nothing to read back yet");
                    if finished.fetch_add(1, std::sync::atomic::Ordering::SeqCst) == 2 {
                        panic!("killed");
                    }
                }
            })
        }));
        assert!(killed.is_err(), "the refinement was killed");
        assert!(
            !plan.out.join(STAMP_FILE).exists(),
            "no stamp for a killed one"
        );
        let finished = finished.into_inner();
        let resumed = std::sync::atomic::AtomicUsize::new(0);
        let (rerun, collected) = refine(&scene, &plan, 3, |e| {
            if let Event::Solve { resumed: true, .. } = e {
                resumed.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            }
        })
        .unwrap();
        let resumed = resumed.into_inner();
        // Round 1 (at least 8 solves) was under way: the rerun retraces it and meets every solve
        // that ended before the kill (the one that panicked and any others in flight).
        assert!(finished >= 3);
        assert_eq!(resumed, finished, "every finished solve read back");
        assert_eq!((rerun.solves, rerun.rounds), (rep.solves, rep.rounds));
        assert_eq!(rows_without_seconds(&collected.csv), full);
        assert!(plan.points.iter().all(|p| !partial(p).exists()));

        // A fresh checkout: no answer shapes (and no refinement) on disk. The answers are
        // recomputed bit for bit, and the refinement ends where the first one did.
        let answer_bytes: Vec<Vec<u8>> = plan
            .points
            .iter()
            .map(|p| std::fs::read(phase::point_dir(&plan, p).join(ANSWER_FILE)).unwrap())
            .collect();
        for p in &plan.points {
            std::fs::remove_file(phase::point_dir(&plan, p).join(ANSWER_FILE)).unwrap();
        }
        std::fs::remove_file(plan.out.join(STAMP_FILE)).unwrap();
        let answers_seen = std::sync::atomic::AtomicUsize::new(0);
        let (fresh, collected) = refine(&scene, &plan, 3, |e| {
            if let Event::Answer { recovered, .. } = e {
                assert!(recovered, "{e:?}");
                answers_seen.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
        })
        .unwrap();
        assert_eq!(answers_seen.into_inner(), 4);
        assert_eq!(fresh.recovered.len(), 4, "{fresh:?}");
        assert!(fresh.without_answer.is_empty() && fresh.recover_seconds > 0.0);
        for (p, bytes) in plan.points.iter().zip(&answer_bytes) {
            let now = std::fs::read(phase::point_dir(&plan, p).join(ANSWER_FILE)).unwrap();
            assert!(now == *bytes, "{}: the same answer shape", p.name());
        }
        assert_eq!(rows_without_seconds(&collected.csv), full);
        assert_eq!((fresh.solves, fresh.rounds), (rep.solves, rep.rounds));

        // In pieces: drop the last point, refine the three, then solve it again and refine.
        let last = plan.points.last().unwrap();
        for f in ["point.json", ANSWER_FILE, REFINED_FILE] {
            std::fs::remove_file(phase::point_dir(&plan, last).join(f)).unwrap();
        }
        let (part, collected) = refine(&scene, &plan, 3, |_| {}).unwrap();
        assert!(!part.cached && collected.done == 3, "{part:?}");
        phase::run(&scene, &plan, |_, _, _, _| {}).unwrap();
        let (done, collected) = refine(&scene, &plan, 3, |_| {}).unwrap();
        assert!(!done.cached, "new search results: refined again");
        assert_eq!(rows_without_seconds(&collected.csv), full);

        // An answer that cannot be recovered (its recorded energy is not the one its branch
        // reaches): the failure is checkpointed, and a resumed refinement reads it back
        // instead of solving the branch again.
        let first = &plan.points[0];
        let pdir = phase::point_dir(&plan, first);
        let path = pdir.join("point.json");
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let true_energy = v["energy"].as_f64().unwrap();
        v["energy"] = serde_json::json!(true_energy + 1.0);
        std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
        std::fs::remove_file(pdir.join(ANSWER_FILE)).unwrap();
        let answers = std::sync::Mutex::new(Vec::new());
        let record = |e: Event| {
            if let Event::Answer {
                point,
                recovered,
                resumed,
                ..
            } = e
            {
                answers
                    .lock()
                    .unwrap()
                    .push((point.to_string(), recovered, resumed));
            }
        };
        let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            refine(&scene, &plan, 3, |e| {
                record(e);
                if let Event::Solve { .. } = e {
                    panic!("killed");
                }
            })
        }));
        assert!(killed.is_err(), "the refinement was killed");
        let (failed, _) = refine(&scene, &plan, 3, record).unwrap();
        assert_eq!(
            answers.into_inner().unwrap(),
            [(first.name(), false, false), (first.name(), false, true)],
            "solved once, then read back"
        );
        assert_eq!(failed.without_answer, [first.name()], "{failed:?}");
        // The report says what the branch reached: the energy it had before the tampering.
        let [u] = &failed.unrecovered[..] else {
            panic!("{failed:?}")
        };
        assert_eq!((&u.point, u.recorded), (&first.name(), true_energy + 1.0));
        let reached = u.reached.expect("the branch reaches the diagram's volume");
        assert!((reached - true_energy).abs() <= 1e-9 * true_energy, "{u:?}");
        assert!(!pdir.join(ANSWER_FILE).exists());
        assert!(!pdir.join(PARTIAL_DIR).exists(), "removed with the stamp");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
