//! Re-reading a phase diagram's answers with the current shape analysis.
//!
//! # Why
//! A point's result holds two kinds of numbers: what the solver found (the branches, their
//! energies and convergence, which one is lowest) and what the analysis read off the answer
//! shape (regime, sizes, symmetry measures, closed apertures, the cross-section and, where the
//! scene follows the pathway further, the minimum-volume end). A point's stamp covers the
//! scene, the mesh and the binary's version, not the analysis: after a change to the analysis
//! ([`crate::analysis::VERSION`]) the solved branches still hold but their reading is stale.
//! Solving the diagram again would repeat the whole branch search (hours at the paper's
//! resolution) to change no energy; a re-read repeats at most the answer's own branch.
//!
//! # What it does
//! For every done point whose result the diagram uses was read by an older analysis, in
//! parallel over points (one rayon job each):
//! 1. the answer shape: the point's `answer.ply` if its energy is the recorded one, else
//!    recomputed from the answer's branch alone ([`Sweep::redo_branch`]), checked against the
//!    recorded energy (relative 1e-9) and written as `answer.ply`;
//! 2. the answer fields read again ([`Sweep::read_answer`]; energies, branches and convergence
//!    are left exactly as recorded, so a refinement's stamp stays valid), the answer's branch
//!    entry given the same reading;
//! 3. in a scene with the minimum-volume search, the continuation run again from the answer
//!    ([`Sweep::min_volume`]): its end is read by the analysis and its stop rule watches the
//!    analysis too, so its volume may move;
//! 4. the old reading kept in the result's `reread` ([`Previous`]), the result written back in
//!    place: `point.json`, and `refined.json` where the refinement's result is the one the
//!    diagram uses and its answer is the search's.
//!
//! Then the diagram is collected ([`phase::collect_partial`]). A killed re-read resumes: a
//! written result carries the current version and is not read again.
//!
//! # The forward branches
//! [`reread_forward`] does the same for each point's forward branch (the `forward_*` columns
//! of the diagram's CSV, `figures/s-forward.png`): the forward pathway solved again from the
//! sphere and checked against the recorded forward energy, its end read into the forward
//! branch of `point.json` and of the point's `refined.json`. It costs a forward sweep a point
//! (about 55 % of a point's branch search).
//!
//! # Limits
//! - The other branches keep their old reading (their shapes are not kept); only their
//!   energies decide anything, and those do not change. The forward branch is read again by
//!   [`reread_forward`].
//! - The noise floor and the symmetry-breaking volume come from the forward pathway's C_n series
//!   and are kept: the forward shapes are not all kept, and near the sphere, where the floor is
//!   measured, the rigid drift that the rest-frame fit removes is smallest.
//! - An answer that cannot be recomputed alone is left stale and reported: an unconverged
//!   answer (no state at the diagram's volume to read), a `neighbour-*` answer of the
//!   refinement (it started from a neighbour's answer of some round; delete the diagram's
//!   `refine.json` and refine again), a recomputed shape whose energy is not the recorded one.

use crate::analysis::{self, Regime};
use crate::error::Result;
use crate::phase::{
    self, PartialReport, PhasePlan, PointResult, PointSpec, Recomputed, Sweep, ANSWER_FILE,
};
use crate::refine::{self, REFINED_FILE};
use crate::rundir;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a re-read replaced: the older analysis's reading of a point's answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Previous {
    /// The analysis version of the old reading.
    pub analysis_version: u32,
    /// The binary that read the answer again.
    pub git_revision: String,
    pub regime: Regime,
    pub elongation: f64,
    pub cn: f64,
    pub mirror: f64,
    pub n_closed: usize,
    /// The old minimum-volume end (absent in scenes without the search or where it did not run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_volume_dv: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_volume_regime: Option<Regime>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_volume_mirror: Option<f64>,
    /// Wall time of the re-read (s): recomputing the answer, reading it, the continuation. Not
    /// added to the result's `seconds`, which stay the cost of solving the point.
    pub seconds: f64,
}

impl Previous {
    fn of(r: &PointResult, seconds: f64) -> Previous {
        let end = r.min_volume_end.as_ref();
        Previous {
            analysis_version: r.analysis_version,
            git_revision: rundir::GIT_REV.into(),
            regime: r.regime,
            elongation: r.elongation,
            cn: r.cn,
            mirror: r.mirror,
            n_closed: r.n_closed,
            min_volume_dv: r.min_volume_dv,
            min_volume_regime: end.map(|m| m.regime),
            min_volume_mirror: end.map(|m| m.mirror),
            seconds,
        }
    }
}

/// The outcome for one point.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Read again: the old and new regime at the diagram's volume and at the minimum-volume end;
    /// `recomputed`: the answer shape had to be solved again.
    Reread {
        regime: (Regime, Regime),
        min_volume_regime: (Option<Regime>, Option<Regime>),
        recomputed: bool,
    },
    /// Left stale, with the reason.
    Stale(String),
}

/// What [`reread`] reports while it runs: one event per point it tried, with its wall time (s).
#[derive(Clone, Copy, Debug)]
pub struct Event<'a> {
    pub point: &'a str,
    pub outcome: &'a Outcome,
    pub seconds: f64,
}

/// What [`reread`] did.
#[derive(Clone, Debug)]
pub struct RereadReport {
    /// Done points, and those already read by the current analysis (left alone).
    pub done: usize,
    pub current: usize,
    /// The points tried, in grid order, with their outcome.
    pub points: Vec<(String, Outcome)>,
    pub seconds: f64,
    /// The diagram collected afterwards.
    pub collected: PartialReport,
}

/// Re-read every done point of `plan` whose result (the one the diagram uses) was read by an
/// older analysis (see the module docs), then collect the diagram.
pub fn reread(
    scene_path: &Path,
    plan: &PhasePlan,
    progress: impl Fn(Event) + Sync,
) -> Result<RereadReport> {
    let start = Instant::now();
    let points = &plan.points;
    let dirs: Vec<PathBuf> = points.iter().map(|p| phase::point_dir(plan, p)).collect();
    let search: Vec<Option<PointResult>> = points.iter().map(|p| phase::cached(plan, p)).collect();
    let refined = refined_in_use(plan, &dirs, &search);
    let stale = |r: &PointResult| r.analysis_version < analysis::VERSION;
    let done = search.iter().flatten().count();
    let todo: Vec<usize> = (0..points.len())
        .filter(|&i| {
            search[i].as_ref().is_some_and(stale) || refined[i].as_ref().is_some_and(stale)
        })
        .collect();
    let mut outcomes = Vec::new();
    if !todo.is_empty() {
        let sweep = Sweep::new(&plan.ctx)?;
        let mut on_disk: Vec<Option<Vec<f64>>> = vec![None; points.len()];
        for &i in &todo {
            let s = search[i].as_ref().expect("a stale point is done");
            on_disk[i] = refine::usable_answer(&sweep, &dirs[i], &points[i], s)?;
        }
        let to_solve: Vec<usize> = todo
            .iter()
            .copied()
            .filter(|&i| on_disk[i].is_none())
            .collect();
        let seeds = refine::symmetric_seeds(&sweep, points, &dirs, &search, &to_solve)?;
        // Recomputing an answer is a pathway of minutes at the paper's resolution, and so is
        // a minimum-volume continuation.
        outcomes = each_point(points, &todo, &progress, |i, t| {
            let job = Job {
                sweep: &sweep,
                dir: &dirs[i],
                search: search[i].as_ref().expect("a stale point is done"),
                refined: refined[i].as_ref(),
            };
            job.run(on_disk[i].clone(), seeds[i].as_deref(), t)
        })?;
    }
    finish(scene_path, plan, start, done, todo.len(), outcomes)
}

/// `job(i, start)` for each point `i` of `todo`, in parallel over points (one rayon job each),
/// each reported to `progress` as it ends; the outcomes in `todo`'s order.
fn each_point(
    points: &[PointSpec],
    todo: &[usize],
    progress: &(impl Fn(Event) + Sync),
    job: impl Fn(usize, Instant) -> Result<Outcome> + Sync,
) -> Result<Vec<(String, Outcome)>> {
    todo.par_iter()
        .with_max_len(1)
        .map(|&i| {
            let t = Instant::now();
            let outcome = job(i, t)?;
            let name = points[i].name();
            progress(Event {
                point: &name,
                outcome: &outcome,
                seconds: t.elapsed().as_secs_f64(),
            });
            Ok((name, outcome))
        })
        .collect()
}

/// Collect the diagram after a re-read of `tried` of its `done` points, into the report.
fn finish(
    scene_path: &Path,
    plan: &PhasePlan,
    start: Instant,
    done: usize,
    tried: usize,
    points: Vec<(String, Outcome)>,
) -> Result<RereadReport> {
    let collected = phase::collect_partial(scene_path, plan)?;
    Ok(RereadReport {
        done,
        current: done - tried,
        points,
        seconds: start.elapsed().as_secs_f64(),
        collected,
    })
}

/// The refinement's result of each point where the diagram uses it and it differs from the
/// search's (None elsewhere).
fn refined_in_use(
    plan: &PhasePlan,
    dirs: &[PathBuf],
    search: &[Option<PointResult>],
) -> Vec<Option<PointResult>> {
    match refine::refined_results(&plan.points, dirs, &plan.out, search) {
        Some(v) => v
            .into_iter()
            .zip(search)
            .map(|(r, s)| r.filter(|r| Some(r) != s.as_ref()))
            .collect(),
        None => vec![None; plan.points.len()],
    }
}

/// Name of the forward branch, the pathway dried from the sphere in one sweep.
const FORWARD: &str = "forward";

/// Re-read the forward branch of every done point whose forward branch was read by an older
/// analysis (see the module docs), then collect the diagram. Energies, convergence and the
/// answer stay as recorded, so a refinement's stamp stays valid. A point whose answer (the one
/// the diagram uses) is its forward branch, converged and itself stale is left to [`reread`],
/// which reads both; where that answer is not converged, [`reread`] has no state to read, so
/// only the branch is read, and the two carry their own `analysis_version`.
pub fn reread_forward(
    scene_path: &Path,
    plan: &PhasePlan,
    progress: impl Fn(Event) + Sync,
) -> Result<RereadReport> {
    let start = Instant::now();
    let points = &plan.points;
    let dirs: Vec<PathBuf> = points.iter().map(|p| phase::point_dir(plan, p)).collect();
    let search: Vec<Option<PointResult>> = points.iter().map(|p| phase::cached(plan, p)).collect();
    let refined = refined_in_use(plan, &dirs, &search);
    let stale = |r: &PointResult| {
        r.branches
            .iter()
            .find(|b| b.name == FORWARD)
            .is_some_and(|b| b.analysis_version.unwrap_or(1) < analysis::VERSION)
    };
    let done = search.iter().flatten().count();
    let todo: Vec<usize> = (0..points.len())
        .filter(|&i| search[i].as_ref().is_some_and(stale))
        .collect();
    let mut outcomes = Vec::new();
    if !todo.is_empty() {
        let sweep = Sweep::new(&plan.ctx)?;
        // A forward sweep is minutes at the paper's resolution.
        outcomes = each_point(points, &todo, &progress, |i, _| {
            let s = search[i].as_ref().expect("a stale point is done");
            read_forward(&sweep, &dirs[i], s, refined[i].as_ref().unwrap_or(s))
        })?;
    }
    finish(scene_path, plan, start, done, todo.len(), outcomes)
}

/// Re-read the forward branch of the search result `s` kept in `dir`, whose diagram uses the
/// result `used` ([`reread_forward`]).
fn read_forward(sweep: &Sweep, dir: &Path, s: &PointResult, used: &PointResult) -> Result<Outcome> {
    if used.branch == FORWARD && used.converged && used.analysis_version < analysis::VERSION {
        return Ok(Outcome::Stale(
            "its answer is the forward branch, read by an older analysis: `pollen phase-reread` \
             reads both"
                .into(),
        ));
    }
    let old = s
        .branches
        .iter()
        .find(|b| b.name == FORWARD)
        .expect("a stale forward branch exists");
    let as_answer = PointResult {
        branch: FORWARD.into(),
        energy: old.energy,
        ..s.clone()
    };
    let p = phase::PointSpec {
        f: s.f,
        gamma: s.gamma,
    };
    let x = match sweep.answer(&p, &as_answer, None)? {
        Recomputed::Shape(x) => x,
        Recomputed::Elsewhere(e) => {
            return Ok(Outcome::Stale(format!(
                "the forward pathway, solved again, ends at E/rho_ex {e:.10}, not the recorded \
                 {:.10}",
                old.energy
            )))
        }
        Recomputed::NotReached => {
            return Ok(Outcome::Stale(
                "the forward pathway, solved again, does not reach the diagram's volume".into(),
            ))
        }
    };
    let mut new = old.clone();
    sweep.read_branch(&mut new, &x, s.symmetry_floor)?;
    let with_new = |r: &PointResult| {
        let mut r = r.clone();
        for b in r.branches.iter_mut().filter(|b| b.name == FORWARD) {
            *b = new.clone();
        }
        r
    };
    // The refinement's result carries the search's branches: the same reading there (written
    // first, so that a kill in between leaves the search stale and the point is read again).
    let refined = dir.join(REFINED_FILE);
    if let Some(r) = phase::read_stamped_result(&refined, &s.stamp) {
        phase::write_result_file(&refined, &with_new(&r))?;
    }
    phase::write_point_file(dir, &with_new(s))?;
    Ok(Outcome::Reread {
        regime: (old.regime, new.regime),
        min_volume_regime: (None, None),
        recomputed: true,
    })
}

/// The re-read of one point.
struct Job<'a> {
    sweep: &'a Sweep<'a>,
    dir: &'a Path,
    search: &'a PointResult,
    /// The refinement's result, where the diagram uses it.
    refined: Option<&'a PointResult>,
}

impl Job<'_> {
    fn run(
        &self,
        on_disk: Option<Vec<f64>>,
        seed: Option<&[f64]>,
        start: Instant,
    ) -> Result<Outcome> {
        let s = self.search;
        let p = phase::PointSpec {
            f: s.f,
            gamma: s.gamma,
        };
        let used = self.refined.unwrap_or(s);
        if !used.converged {
            return Ok(Outcome::Stale(
                "not converged: no state at the diagram's volume to read".into(),
            ));
        }
        // A refined answer that is a neighbour solve is not the search's answer shape.
        if used.branch != s.branch || used.energy.to_bits() != s.energy.to_bits() {
            return Ok(Outcome::Stale(format!(
                "answer {} comes from the refinement: refine again to re-read it",
                used.branch
            )));
        }
        let model = self.sweep.model(&p)?;
        let recomputed = on_disk.is_none();
        let x = match on_disk {
            Some(x) => x,
            None => match self.sweep.answer(&p, s, seed)? {
                Recomputed::Shape(x) => {
                    phase::write_shape_file(self.sweep, self.dir, ANSWER_FILE, &x)?;
                    x
                }
                Recomputed::Elsewhere(e) => {
                    return Ok(Outcome::Stale(format!(
                        "the {} branch, solved again, ends at E/rho_ex {e:.10}, not the recorded \
                         {:.10}",
                        s.branch, s.energy
                    )))
                }
                Recomputed::NotReached => {
                    return Ok(Outcome::Stale(format!(
                        "the {} branch could not be solved again to the diagram's volume",
                        s.branch
                    )))
                }
            },
        };
        let min_volume = if self.sweep.ctx.min_volume {
            let mut skipped = Vec::new();
            let run = self
                .sweep
                .min_volume(&model, &x, used.symmetry_floor, &mut skipped)?;
            Some((run, skipped))
        } else {
            None
        };
        let read = |r: &PointResult| -> Result<PointResult> {
            let mut out = r.clone();
            self.sweep.read_answer(&mut out, &x)?;
            if let Some(b) = out.branches.iter_mut().find(|b| b.name == out.branch) {
                b.regime = out.regime;
                b.cn = out.cn;
                b.mirror = out.mirror;
                b.n_closed = out.n_closed;
                b.elongation = out.elongation;
                b.analysis_version = Some(out.analysis_version);
            }
            if let Some((run, skipped)) = &min_volume {
                run.clone().record(&mut out);
                out.skipped.extend(skipped.iter().cloned());
            }
            out.reread = Some(Previous::of(r, start.elapsed().as_secs_f64()));
            Ok(out)
        };
        let new = read(used)?;
        let outcome = Outcome::Reread {
            regime: (used.regime, new.regime),
            min_volume_regime: (
                used.min_volume_end.as_ref().map(|m| m.regime),
                new.min_volume_end.as_ref().map(|m| m.regime),
            ),
            recomputed,
        };
        if self.refined.is_some() {
            // The search's result has the same answer: read it too, so that a refinement done
            // again starts from a current reading.
            phase::write_result_file(&self.dir.join(REFINED_FILE), &new)?;
            if s.analysis_version < analysis::VERSION {
                phase::write_point_file(self.dir, &read(s)?)?;
            }
        } else {
            phase::write_point_file(self.dir, &new)?;
        }
        Ok(outcome)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phase::{PhaseScene, Row};

    fn rows(path: &Path) -> Vec<Row> {
        phase::read_csv(path).unwrap()
    }

    /// A diagram read by an "older analysis" (its files edited as one would have written them)
    /// is read again to exactly what the current analysis says, energies untouched, with the
    /// old reading kept; the answer shape is solved again where it is missing, the
    /// minimum-volume continuation comes back the same, a point whose recorded energy the
    /// solve does not reach is left stale and named, and a second re-read does nothing.
    #[test]
    fn a_stale_diagram_is_read_again_without_changing_what_was_solved() {
        let dir = std::env::temp_dir().join(format!("pollen-reread-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let text = r#"
name = "phase_rr"
[mesh]
r2 = 40.0
[phase]
n = 1
dv = 0.2
dv_step = 0.05
min_volume = true
[grid]
f = [0.05, 0.2]
gamma = [3000]
[branch]
overshoot = 0.05
jitter_seeds = []
symmetric = false
"#;
        let s: PhaseScene = toml::from_str(text).unwrap();
        let scene = Path::new("rr.toml");
        let plan = s.plan(scene, false, &dir).unwrap();
        let rep = phase::run(scene, &plan, |_, _, _, _| {}).unwrap();
        assert!(rep.stale.is_empty());
        let before = rows(&rep.csv);
        assert!(before
            .iter()
            .all(|r| r.converged && r.min_volume_regime.is_some()));
        assert!(before
            .iter()
            .all(|r| r.analysis_version == analysis::VERSION));

        // Make both points look read by version 1, with a reading the analysis would not give.
        let dirs: Vec<PathBuf> = plan
            .points
            .iter()
            .map(|p| phase::point_dir(&plan, p))
            .collect();
        let point_file = |d: &Path| d.join("point.json");
        let read_point = |d: &Path| -> PointResult {
            serde_json::from_str(&std::fs::read_to_string(point_file(d)).unwrap()).unwrap()
        };
        let flip = |g: Regime| match g {
            Regime::Open => Regime::Asymmetric,
            _ => Regime::Open,
        };
        let mut solved = Vec::new();
        for (k, d) in dirs.iter().enumerate() {
            let mut r = read_point(d);
            solved.push(r.clone());
            r.analysis_version = 1;
            r.regime = flip(r.regime);
            r.mirror = 0.5;
            r.elongation = 9.0;
            r.section.clear();
            if let Some(m) = r.min_volume_end.as_mut() {
                m.regime = flip(m.regime);
            }
            if k == 1 {
                // An energy no solve reaches: this point's answer cannot be had again.
                r.energy *= 1.0 + 1e-6;
            }
            phase::write_point_file(d, &r).unwrap();
        }
        // The first point's answer shape is solved again, the second's is missing too.
        for d in &dirs {
            std::fs::remove_file(d.join(ANSWER_FILE)).unwrap();
        }
        let collected = phase::collect_partial(scene, &plan).unwrap();
        assert_eq!(collected.stale.len(), 2);
        assert!(rows(&collected.csv).iter().all(|r| r.analysis_version == 1));

        let rep = reread(scene, &plan, |_| {}).unwrap();
        assert_eq!((rep.done, rep.current, rep.points.len()), (2, 0, 2));
        let (name0, first) = &rep.points[0];
        assert_eq!(name0, &plan.points[0].name());
        match first {
            Outcome::Reread {
                regime, recomputed, ..
            } => {
                assert!(*recomputed);
                assert_eq!(regime.1, before[0].regime);
                assert_eq!(regime.0, flip(before[0].regime));
            }
            o => panic!("{o:?}"),
        }
        match &rep.points[1].1 {
            Outcome::Stale(why) => assert!(why.contains("not the recorded"), "{why}"),
            o => panic!("{o:?}"),
        }
        assert_eq!(rep.collected.stale, vec![plan.points[1].name()]);
        let after = rows(&rep.collected.csv);
        let (a, b) = (&after[0], &before[0]);
        assert_eq!(a.analysis_version, analysis::VERSION);
        assert_eq!(
            a.energy.to_bits(),
            b.energy.to_bits(),
            "energies as recorded"
        );
        assert_eq!((a.regime, a.n_closed), (b.regime, b.n_closed));
        for (x, y) in [
            (a.elongation, b.elongation),
            (a.cn, b.cn),
            (a.mirror, b.mirror),
            (a.eq_size, b.eq_size),
        ] {
            assert!((x - y).abs() <= 1e-9, "{x} vs {y}");
        }
        assert_eq!(a.min_volume_dv, b.min_volume_dv, "the continuation again");
        assert_eq!(a.min_volume_regime, b.min_volume_regime);
        assert_eq!(after[1].analysis_version, 1, "left stale");
        let r = read_point(&dirs[0]);
        let prev = r.reread.as_ref().expect("the old reading is kept");
        assert_eq!((prev.analysis_version, prev.mirror), (1, 0.5));
        assert_eq!(prev.regime, flip(b.regime));
        assert_eq!(r.section, solved[0].section, "the cross-section read again");
        let answer = r.branches.iter().find(|x| x.name == r.branch).unwrap();
        assert_eq!((answer.regime, answer.mirror), (r.regime, r.mirror));
        assert!(
            dirs[0].join(ANSWER_FILE).exists(),
            "the solved answer is kept"
        );

        // A second pass leaves the re-read point alone and names the other again.
        let again = reread(scene, &plan, |_| {}).unwrap();
        assert_eq!(again.current, 1);
        assert!(matches!(again.points[..], [(_, Outcome::Stale(_))]));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The forward branches of a refined diagram, made to look read by an "older analysis",
    /// are read again to exactly the search's reading (the same binary), in `point.json` and
    /// `refined.json`, everything else untouched; a forward energy no solve reaches is left
    /// stale and named; a second pass does nothing.
    #[test]
    fn stale_forward_branches_are_read_again() {
        let dir = std::env::temp_dir().join(format!("pollen-reread-fwd-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let text = r#"
name = "phase_rf"
[mesh]
r2 = 40.0
[phase]
n = 1
dv = 0.2
dv_step = 0.05
[grid]
f = [0.05, 0.2]
gamma = [3000]
[branch]
overshoot = 0.05
jitter_seeds = []
symmetric = false
"#;
        let s: PhaseScene = toml::from_str(text).unwrap();
        let scene = Path::new("rf.toml");
        let plan = s.plan(scene, false, &dir).unwrap();
        phase::run(scene, &plan, |_, _, _, _| {}).unwrap();
        let (_, collected) = refine::refine(scene, &plan, 2, |_| {}).unwrap();
        let before = rows(&collected.csv);
        assert!(before
            .iter()
            .all(|r| r.forward_analysis_version == Some(analysis::VERSION)));
        let as_json = |r: &Row| serde_json::to_value(r).unwrap();

        // Both points' forward branches look read by version 1, with a reading the analysis
        // would not give; the second's recorded forward energy is one no solve reaches.
        let dirs: Vec<PathBuf> = plan
            .points
            .iter()
            .map(|p| phase::point_dir(&plan, p))
            .collect();
        let forward_of = |path: &Path| -> serde_json::Value {
            let v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
            v["branches"]
                .as_array()
                .unwrap()
                .iter()
                .find(|b| b["name"] == FORWARD)
                .unwrap()
                .clone()
        };
        let files = |d: &Path| [d.join("point.json"), d.join(REFINED_FILE)];
        assert!(dirs.iter().all(|d| files(d)[1].exists()), "refined");
        let original = forward_of(&files(&dirs[0])[0]);
        for (k, d) in dirs.iter().enumerate() {
            for path in files(d) {
                let mut v: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
                for b in v["branches"].as_array_mut().unwrap() {
                    if b["name"] == FORWARD {
                        let flipped = if b["regime"] == "open" {
                            "asymmetric"
                        } else {
                            "open"
                        };
                        b["regime"] = flipped.into();
                        b["elongation"] = 9.0.into();
                        b["analysis_version"] = 1.into();
                        if k == 1 {
                            b["energy"] = (b["energy"].as_f64().unwrap() * (1.0 + 1e-6)).into();
                        }
                    }
                }
                std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
            }
        }
        let stale = rows(&phase::collect_partial(scene, &plan).unwrap().csv);
        assert!(stale
            .iter()
            .all(|r| r.forward_analysis_version == Some(1) && r.forward_elongation == Some(9.0)));

        let rep = reread_forward(scene, &plan, |_| {}).unwrap();
        assert_eq!((rep.done, rep.current, rep.points.len()), (2, 0, 2));
        match &rep.points[0].1 {
            Outcome::Reread {
                regime, recomputed, ..
            } => {
                assert!(*recomputed);
                assert_eq!(Some(regime.1), before[0].forward_regime);
                assert_ne!(regime.0, regime.1, "the flipped reading replaced");
            }
            o => panic!("{o:?}"),
        }
        match &rep.points[1].1 {
            Outcome::Stale(why) => assert!(why.contains("not the recorded"), "{why}"),
            o => panic!("{o:?}"),
        }
        let after = rows(&rep.collected.csv);
        assert_eq!(
            as_json(&after[0]),
            as_json(&before[0]),
            "the whole row as solved"
        );
        assert_eq!(after[1].forward_analysis_version, Some(1), "left stale");
        for path in files(&dirs[0]) {
            assert_eq!(forward_of(&path), original, "{}", path.display());
        }

        let again = reread_forward(scene, &plan, |_| {}).unwrap();
        assert_eq!(again.current, 1);
        assert!(matches!(again.points[..], [(_, Outcome::Stale(_))]));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
