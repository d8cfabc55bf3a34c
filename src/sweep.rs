//! Sweeps beyond one machine: a phase diagram ([`crate::phase`]) as a Slurm job array, without
//! a line of physics of its own.
//!
//! Three steps, each a `pollen` subcommand:
//! - `pollen plan SCENE --out DIR` ([`SweepPlan::from_scene`], [`SweepPlan::write`]): the
//!   scene's points, each with its id, grouped into array tasks, and an `sbatch` script for the
//!   array;
//! - `pollen run-task DIR --index $SLURM_ARRAY_TASK_ID` ([`run_task`]): that task's points, each
//!   result written atomically under `DIR/results/<id>/`; a point already done is skipped, so a
//!   resubmission fills only the gaps;
//! - `pollen collect DIR` ([`collect`]): the diagram's CSVs, or the list of points that are
//!   missing or failed (with their errors).
//!
//! # The same numbers as `pollen run`
//! The local run ([`crate::phase::run`], rayon over points) and this path share every piece
//! that decides a value: the points come from the same [`PhaseScene::plan`], a point's id *is*
//! its stamp ([`phase::stamp`]: a hash of the context, (f, gamma) and the package version), every
//! point is solved by the same [`Sweep::solve_resumable`] and written by the same
//! [`phase::write_point_file`], and the CSVs come from the same [`phase::write_outputs`]. So the
//! merged CSV equals the local one value for value; only the `seconds` column (each point's
//! wall time) and the provenance JSON's timings differ. Four things had to be carried over:
//! - **Seeds.** Where a point's forward shape is not C_n symmetric, its symmetric branch starts
//!   from the smallest-f point's forward shape at the same gamma. The plan therefore puts the
//!   smallest-f points in wave 0 and the others in wave 1 (`submit.sh` submits wave 1 after
//!   wave 0), and the seed travels in `results/<id>/seed.ply` (binary doubles: exact). A wave-1
//!   task whose seed point has not run yet computes and records it itself, so the answer never
//!   depends on the order in which tasks ran, only the cost does. A lost `seed.ply` of a done
//!   seed point is redone alone (the forward sweep to the seed volume, [`phase::Sweep::seed`]).
//! - **Threads.** The energy gradient was once summed in one chunk per rayon thread, and on the
//!   coarse quick meshes a chaotic branch search turned those last bits into different answers
//!   (quick n = 3: 1 thread against 2 changed all 9 rows). The gradient now uses a fixed number
//!   of chunks summed in a fixed order ([`crate::model::GRADIENT_CHUNKS`]), so results
//!   are bit-identical on any thread count. The plan still records a count (`threads`,
//!   default 2) and runs every task in a pool of that size: it sets the CPUs a task asks for.
//! - **Checkpoints.** A point in progress keeps its finished branches in
//!   `results/<id>/partial/` ([`Sweep::solve_resumable`], read back only with the point's
//!   stamp, which is its id), so a task killed by its time limit resumes the point from its
//!   last finished branch, bit for bit, when resubmitted; they are removed once the point's
//!   result is written.
//! - **Refinement.** A local `pollen run` ends with the neighbour continuation
//!   ([`crate::refine`]); `collect` runs the same [`crate::refine::refine_dirs`] on the results
//!   directories once every point is done (each point's `answer.ply` travels beside its
//!   point.json), before writing the CSVs.
//!
//! # Files of a sweep directory
//! `plan.json` (the [`SweepPlan`]: what `run-task` and `collect` read), `tasks.tsv` (one line per
//! point: task, wave, id, point, f, gamma), `sweep.sbatch` (the array job), `submit.sh` (both
//! waves in order), `logs/<job>_<task>.out` (Slurm's output), `results/<id>/status.json`
//! ([`PointStatus`]: done or failed with its error; written last, so it marks a complete
//! result), `results/<id>/point.json` (the [`PointResult`], as `data/<scene>/<point>/point.json`
//! of a local run), `results/<id>/seed.ply` (smallest-f points), `results/<id>/partial/`
//! (the branch checkpoints of a point not finished), and from `collect` `<scene>.csv`,
//! `<scene>_sections.csv` and `<scene>.json`, the same files as a local run's.

use crate::error::{Error, Result};
use crate::phase::{self, PhaseContext, PhasePlan, PhaseScene, PointResult, PointSpec, Sweep};
use crate::rundir;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Version of the `plan.json` layout.
pub const PLAN_FORMAT: u32 = 1;
/// The environment variable that makes points fail on purpose (test only, see
/// [`FailPoint::parse_list`]).
pub const FAIL_ENV: &str = "POLLEN_TEST_FAIL_POINT";

const PLAN_FILE: &str = "plan.json";
const TASKS_FILE: &str = "tasks.tsv";
const SCRIPT_FILE: &str = "sweep.sbatch";
const SUBMIT_FILE: &str = "submit.sh";
const RESULTS_DIR: &str = "results";
const LOGS_DIR: &str = "logs";
const STATUS_FILE: &str = "status.json";

/// What a cluster user chooses about the array job (`pollen plan` options). Only `threads`
/// affects the numbers; the rest is passed to Slurm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepOptions {
    /// Points per array task (>= 1): a task runs its points one after another.
    pub chunk: usize,
    /// Array tasks running at once (sbatch's `--array=...%N`), None for no limit.
    pub max_running: Option<usize>,
    /// Rayon threads of every task (>= 1): the CPUs it uses (results do not depend on it;
    /// module docs).
    pub threads: usize,
    /// CPUs requested per task (default: `threads`).
    pub cpus_per_task: Option<usize>,
    /// Wall-time limit per task, in Slurm's format (`MM`, `HH:MM:SS`, `D-HH:MM`, ...).
    pub time: String,
    /// Memory per task (Slurm's `--mem`: a number with an optional K/M/G/T suffix).
    pub mem: String,
    pub partition: Option<String>,
    pub account: Option<String>,
    /// Job name (default `pollen-<scene>`).
    pub job_name: Option<String>,
    /// Further sbatch options, one per line of the script (e.g. `--qos=short`).
    pub extra: Vec<String>,
    /// The `pollen` binary the tasks run (as the compute nodes see it).
    pub pollen: PathBuf,
}

impl Default for SweepOptions {
    fn default() -> Self {
        SweepOptions {
            chunk: 1,
            max_running: None,
            threads: 2,
            cpus_per_task: None,
            time: "01:00:00".into(),
            mem: "2G".into(),
            partition: None,
            account: None,
            job_name: None,
            extra: Vec::new(),
            pollen: PathBuf::from("pollen"),
        }
    }
}

/// One point of a sweep, as listed in `tasks.tsv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedPoint {
    /// The point's stamp ([`phase::stamp`]): its directory under `results/`.
    pub id: String,
    /// `f<f>_g<gamma>`, as the local run's directory.
    pub name: String,
    pub f: f64,
    pub gamma: f64,
    /// 0 for the points that seed others (the smallest f), 1 for the rest.
    pub wave: usize,
    /// The array task that runs it.
    pub task: usize,
}

impl PlannedPoint {
    /// The phase module's view of the point.
    pub fn spec(&self) -> PointSpec {
        PointSpec {
            f: self.f,
            gamma: self.gamma,
        }
    }
}

/// One array task: the points it runs (indices into [`SweepPlan::points`]), all of one wave.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    pub index: usize,
    pub wave: usize,
    pub points: Vec<usize>,
}

/// A planned sweep (`plan.json`): everything `run-task` and `collect` need, so neither reads
/// the scene file again (an edited scene does not change a running sweep).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepPlan {
    pub format: u32,
    pub scene: String,
    /// The scene file as given to `pollen plan` (recorded in the diagram's provenance).
    pub scene_file: PathBuf,
    pub quick: bool,
    pub pollen_version: String,
    pub git_revision: String,
    /// Rayon threads of every task (a copy of `slurm.threads`, where it matters).
    pub threads: usize,
    pub context: PhaseContext,
    /// In the phase plan's order (smallest f first), which is the CSV's row order.
    pub points: Vec<PlannedPoint>,
    /// Rounds of neighbour continuation `collect` runs once every point is done (the scene's
    /// `[refine] rounds`, [`crate::refine`]), as a local `pollen run` does; 0 in a plan
    /// written before it existed.
    #[serde(default)]
    pub refine_rounds: usize,
    pub tasks: Vec<Task>,
    pub slurm: SweepOptions,
}

impl SweepPlan {
    /// Plan the sweep of a phase scene (`quick`: its `[quick]` overrides).
    pub fn from_scene(scene_file: &Path, quick: bool, opts: SweepOptions) -> Result<SweepPlan> {
        let scene = PhaseScene::read(scene_file)?;
        // The data directory of a local run does not enter the plan (outputs go to the sweep).
        let plan = scene.plan(scene_file, quick, Path::new("data"))?;
        let mut sweep = SweepPlan::new(&plan, scene_file, quick, opts)?;
        sweep.refine_rounds = scene.refine.rounds;
        Ok(sweep)
    }

    /// Group a resolved phase plan into waves and array tasks of `opts.chunk` points.
    pub fn new(
        plan: &PhasePlan,
        scene_file: &Path,
        quick: bool,
        opts: SweepOptions,
    ) -> Result<SweepPlan> {
        check_options(&opts)?;
        let ctx = &plan.ctx;
        // Wave 0 seeds wave 1 only when the symmetric branch is searched and there is a larger f.
        let seeded = ctx.branch.symmetric && plan.points.iter().any(|p| p.f != ctx.f_seed);
        let wave_of = |p: &PointSpec| usize::from(seeded && p.f != ctx.f_seed);
        let mut points: Vec<PlannedPoint> = plan
            .points
            .iter()
            .map(|p| PlannedPoint {
                id: phase::stamp(ctx, p),
                name: p.name(),
                f: p.f,
                gamma: p.gamma,
                wave: wave_of(p),
                task: 0,
            })
            .collect();
        let mut tasks: Vec<Task> = Vec::new();
        for wave in 0..2 {
            let members: Vec<usize> = (0..points.len())
                .filter(|&i| points[i].wave == wave)
                .collect();
            for chunk in members.chunks(opts.chunk) {
                let index = tasks.len();
                for &i in chunk {
                    points[i].task = index;
                }
                tasks.push(Task {
                    index,
                    wave,
                    points: chunk.to_vec(),
                });
            }
        }
        let mut slurm = opts;
        slurm
            .job_name
            .get_or_insert_with(|| format!("pollen-{}", ctx.scene));
        Ok(SweepPlan {
            format: PLAN_FORMAT,
            scene: ctx.scene.clone(),
            scene_file: scene_file.to_path_buf(),
            quick,
            pollen_version: env!("CARGO_PKG_VERSION").into(),
            git_revision: rundir::GIT_REV.into(),
            threads: slurm.threads,
            context: ctx.clone(),
            points,
            refine_rounds: 0,
            tasks,
            slurm,
        })
    }

    /// The phase module's plan of this sweep, with outputs in the sweep directory `dir`.
    pub fn phase_plan(&self, dir: &Path) -> PhasePlan {
        PhasePlan {
            ctx: self.context.clone(),
            points: self.points.iter().map(PlannedPoint::spec).collect(),
            out: dir.join(RESULTS_DIR),
            data: dir.to_path_buf(),
        }
    }

    /// Array-task index ranges of the waves (first..=last), in submission order.
    pub fn wave_ranges(&self) -> Vec<(usize, usize)> {
        let mut out: Vec<(usize, usize)> = Vec::new();
        for t in &self.tasks {
            match out.get_mut(t.wave) {
                Some(r) => r.1 = t.index,
                None => out.push((t.index, t.index)),
            }
        }
        out
    }

    /// Write the plan, the task list and both scripts into `dir` (created, with `results/` and
    /// `logs/`). Results already there are kept: those of points in this plan count as done.
    pub fn write(&self, dir: &Path) -> Result<()> {
        for d in [dir.to_path_buf(), dir.join(RESULTS_DIR), dir.join(LOGS_DIR)] {
            std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
        }
        let abs = dir.canonicalize().map_err(|e| Error::io(dir, e))?;
        let script = self.sbatch_script(&abs)?;
        let submit = self.submit_script(&abs);
        let files = [
            (
                abs.join(PLAN_FILE),
                rundir::json_bytes(&abs.join(PLAN_FILE), self)?,
            ),
            (abs.join(TASKS_FILE), self.tasks_tsv().into_bytes()),
            (abs.join(SCRIPT_FILE), script.into_bytes()),
            (abs.join(SUBMIT_FILE), submit.into_bytes()),
        ];
        rundir::write_all_atomic(&files)?;
        for f in [SCRIPT_FILE, SUBMIT_FILE] {
            set_executable(&abs.join(f))?;
        }
        Ok(())
    }

    /// Read `dir/plan.json` and check that this binary gives every point the id in the plan (a
    /// plan made by another pollen version, whose stamps differ, is refused: plan again).
    pub fn read(dir: &Path) -> Result<SweepPlan> {
        let path = dir.join(PLAN_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        let plan: SweepPlan = serde_json::from_str(&text).map_err(|e| Error::Sweep {
            dir: dir.into(),
            reason: format!("{PLAN_FILE}: {e}"),
        })?;
        let bad = |reason: String| Error::Sweep {
            dir: dir.into(),
            reason,
        };
        if plan.format != PLAN_FORMAT {
            return Err(bad(format!(
                "{PLAN_FILE} has format {}, this pollen reads {PLAN_FORMAT}",
                plan.format
            )));
        }
        for p in &plan.points {
            let id = phase::stamp(&plan.context, &p.spec());
            if id != p.id {
                return Err(bad(format!(
                    "point {} has id {} in the plan but {id} for this pollen {}: the plan was \
                     made by pollen {}; plan the sweep again",
                    p.name,
                    p.id,
                    env!("CARGO_PKG_VERSION"),
                    plan.pollen_version
                )));
            }
        }
        let listed: Vec<usize> = plan.tasks.iter().flat_map(|t| t.points.clone()).collect();
        let mut sorted = listed.clone();
        sorted.sort_unstable();
        if sorted != (0..plan.points.len()).collect::<Vec<_>>()
            || plan.tasks.iter().enumerate().any(|(i, t)| t.index != i)
        {
            return Err(bad(
                "the tasks do not list every point exactly once in order".into(),
            ));
        }
        Ok(plan)
    }

    /// `tasks.tsv`: a header, then one line per point.
    pub fn tasks_tsv(&self) -> String {
        let mut s = String::from("task\twave\tid\tpoint\tf\tgamma\n");
        for p in &self.points {
            s += &format!(
                "{}\t{}\t{}\t{}\t{}\t{}\n",
                p.task, p.wave, p.id, p.name, p.f, p.gamma
            );
        }
        s
    }

    fn array_spec(&self, first: usize, last: usize) -> String {
        let range = if first == last {
            first.to_string()
        } else {
            format!("{first}-{last}")
        };
        match self.slurm.max_running {
            Some(m) => format!("{range}%{m}"),
            None => range,
        }
    }

    /// The array job script for the sweep directory `dir` (absolute): every task of the plan,
    /// each running `pollen run-task dir --index $SLURM_ARRAY_TASK_ID`.
    pub fn sbatch_script(&self, dir: &Path) -> Result<String> {
        let o = &self.slurm;
        let dir_s = dir.to_string_lossy();
        if dir_s
            .chars()
            .any(|c| c.is_whitespace() || "'\"\\$`".contains(c))
        {
            return Err(Error::Sweep {
                dir: dir.into(),
                reason: "the sweep directory's path must not contain blanks, quotes, \\, $ or ` \
                         (it goes into #SBATCH lines)"
                    .into(),
            });
        }
        let n_tasks = self.tasks.len();
        let mut s = String::from("#!/bin/bash\n");
        s += &format!(
            "# Slurm array job of the pollen sweep {} ({} mode): {} points in {} array tasks \
             (at most {} per task).\n",
            self.scene,
            if self.quick { "quick" } else { "full" },
            self.points.len(),
            n_tasks,
            o.chunk
        );
        s += &format!(
            "# Written by `pollen plan` (pollen {}, {}); the plan is {}/{PLAN_FILE}.\n",
            self.pollen_version, self.git_revision, dir_s
        );
        s += &format!(
            "# Submit with {dir_s}/{SUBMIT_FILE} (the smallest-f points first: they seed the \
             others),\n# or all at once with `sbatch {dir_s}/{SCRIPT_FILE}` (a task whose seed \
             point is not done computes it).\n# Done points are skipped: resubmitting fills the \
             gaps.\n"
        );
        let mut directive = |k: &str, v: &str| s += &format!("#SBATCH --{k}={v}\n");
        directive("job-name", o.job_name.as_deref().unwrap_or("pollen"));
        directive("array", &self.array_spec(0, n_tasks.saturating_sub(1)));
        directive("ntasks", "1");
        directive(
            "cpus-per-task",
            &o.cpus_per_task.unwrap_or(o.threads).to_string(),
        );
        directive("time", &o.time);
        directive("mem", &o.mem);
        if let Some(p) = &o.partition {
            directive("partition", p);
        }
        if let Some(a) = &o.account {
            directive("account", a);
        }
        directive("output", &format!("{dir_s}/{LOGS_DIR}/%A_%a.out"));
        for e in &o.extra {
            s += &format!("#SBATCH {e}\n");
        }
        s += "set -euo pipefail\n";
        s += "# Threads per task (the plan's count; results do not depend on it).\n";
        s += &format!("export RAYON_NUM_THREADS={}\n", self.threads);
        s += &format!(
            "exec {} run-task {} --index \"${{SLURM_ARRAY_TASK_ID:?not a Slurm array task}}\"\n",
            sh_quote(&o.pollen.to_string_lossy()),
            sh_quote(&dir_s)
        );
        Ok(s)
    }

    /// `submit.sh` for the sweep directory `dir` (absolute): the waves in order, each wave
    /// after the previous one has ended (`afterany`: a failed seed point fails its dependants
    /// with a message rather than leaving them pending forever). Its arguments go to every
    /// sbatch call; it prints the job ids, one a line.
    pub fn submit_script(&self, dir: &Path) -> String {
        let dir_s = dir.to_string_lossy();
        let waves = self.wave_ranges();
        let mut s = String::from("#!/bin/bash\n");
        s += &format!(
            "# Submit the pollen sweep {}: {}. Arguments go to every sbatch call.\n",
            self.scene,
            waves
                .iter()
                .enumerate()
                .map(|(w, (a, b))| format!(
                    "wave {w} = tasks {a}-{b}{}",
                    if w == 0 && waves.len() > 1 {
                        " (smallest f: seeds of the symmetric branches)"
                    } else {
                        ""
                    }
                ))
                .collect::<Vec<_>>()
                .join(", then ")
        );
        s += "# Prints the job ids. Done points are skipped, so running it again fills only the \
              gaps.\nset -euo pipefail\n";
        s += &format!("script={}\n", sh_quote(&format!("{dir_s}/{SCRIPT_FILE}")));
        for (w, (a, b)) in waves.iter().enumerate() {
            let dep = if w == 0 {
                String::new()
            } else {
                format!(" --dependency=afterany:\"$j{}\"", w - 1)
            };
            s += &format!(
                "j{w}=$(sbatch --parsable --array={}{dep} \"$@\" \"$script\")\nj{w}=${{j{w}%%;*}}\n\
                 echo \"$j{w}\"\n",
                self.array_spec(*a, *b)
            );
        }
        s
    }
}

/// Single-quote `s` for the shell.
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn set_executable(path: &Path) -> Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755))
            .map_err(|e| Error::io(path, e))?;
    }
    #[cfg(not(unix))]
    let _ = path;
    Ok(())
}

/// Refuse options that Slurm would reject late (at submission) or that would break the script.
fn check_options(o: &SweepOptions) -> Result<()> {
    if o.chunk == 0 {
        return Err(Error::param(
            "chunk",
            o.chunk,
            "a task runs at least one point",
        ));
    }
    if o.threads == 0 {
        return Err(Error::param("threads", o.threads, "at least one thread"));
    }
    if o.max_running == Some(0) {
        return Err(Error::param(
            "max_running",
            0,
            "at least one task at a time",
        ));
    }
    if o.cpus_per_task == Some(0) {
        return Err(Error::param("cpus_per_task", 0, "at least one CPU"));
    }
    let digits_and = |v: &str, extra: &str| {
        !v.is_empty()
            && v.starts_with(|c: char| c.is_ascii_digit())
            && v.chars().all(|c| c.is_ascii_digit() || extra.contains(c))
    };
    if !digits_and(&o.time, ":-") {
        return Err(Error::param(
            "time",
            &o.time,
            "Slurm's time format: digits with : and - (e.g. 30, 01:00:00, 1-12:00)",
        ));
    }
    let mem_ok = {
        let v = o.mem.trim_end_matches(['K', 'M', 'G', 'T']);
        v.len() + 1 >= o.mem.len() && digits_and(v, "")
    };
    if !mem_ok {
        return Err(Error::param(
            "mem",
            &o.mem,
            "a number with an optional K, M, G or T (e.g. 2G)",
        ));
    }
    let name_ok = |v: &str| {
        !v.is_empty()
            && v.chars()
                .all(|c| c.is_ascii_alphanumeric() || "_.,+-".contains(c))
    };
    for (name, v) in [
        ("partition", &o.partition),
        ("account", &o.account),
        ("job_name", &o.job_name),
    ] {
        if let Some(v) = v.as_deref().filter(|v| !name_ok(v)) {
            return Err(Error::param(name, v, "letters, digits and _ . , + - only"));
        }
    }
    for e in &o.extra {
        if !e.starts_with('-') || e.contains(['\n', '\r']) {
            return Err(Error::param(
                "extra",
                e,
                "one sbatch option on one line, e.g. --qos=short",
            ));
        }
    }
    Ok(())
}

/// How a point ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Solved; `point.json` holds the result.
    Done,
    /// The solve returned an error, panicked, or its result could not be written.
    Failed,
}

/// `results/<id>/status.json`: how and where a point ran. Written last, after `point.json` and
/// `seed.ply`, so a status `done` means the result is complete.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointStatus {
    pub id: String,
    pub point: String,
    pub f: f64,
    pub gamma: f64,
    pub outcome: Outcome,
    /// The error of a failed point (a panic as `panicked: <message>`).
    pub error: Option<String>,
    /// A seed shape `seed.ply` was written beside (smallest-f points whose forward sweep
    /// reached `symmetric_from`).
    pub seed: bool,
    /// The array task that ran it, and Slurm's `<job>_<task>` when run by Slurm.
    pub task: usize,
    pub slurm_job: Option<String>,
    pub host: String,
    /// Start (seconds since the Unix epoch) and wall time of the point.
    pub started_unix: f64,
    pub seconds: f64,
    pub pollen_version: String,
    pub git_revision: String,
}

/// A point made to fail on purpose (for the tests of the failure path only).
#[derive(Clone, Debug, PartialEq)]
pub struct FailPoint {
    /// Point name (`f0.05_g300`) or id.
    pub point: String,
    /// Panic instead of returning an error (tests that a panic is caught and recorded).
    pub panic: bool,
}

impl FailPoint {
    /// Parse the test-only [`FAIL_ENV`] value: comma-separated point names or ids, each
    /// optionally prefixed with `panic:`.
    pub fn parse_list(s: &str) -> Vec<FailPoint> {
        s.split(',')
            .map(str::trim)
            .filter(|v| !v.is_empty())
            .map(|v| match v.strip_prefix("panic:") {
                Some(p) => FailPoint {
                    point: p.into(),
                    panic: true,
                },
                None => FailPoint {
                    point: v.into(),
                    panic: false,
                },
            })
            .collect()
    }
}

/// What [`run_task`] reports as it goes.
#[derive(Clone, Copy, Debug)]
pub enum TaskEvent<'a> {
    /// One branch of a point's search has ended (the point goes on), as in a local run.
    Branch {
        /// The point's name and id.
        point: &'a str,
        id: &'a str,
        branch: &'a phase::BranchDone,
    },
    /// A point is done or failed: its status, as written to `status.json`.
    Point(&'a PointStatus),
}

/// Options of [`run_task`] beyond the plan.
#[derive(Clone, Debug, Default)]
pub struct TaskOptions {
    /// Points that fail on purpose (test only; the binary reads them from [`FAIL_ENV`]).
    pub fail: Vec<FailPoint>,
}

/// What one [`run_task`] did, by point name.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TaskReport {
    pub index: usize,
    /// Solved here (a wave-1 point's missing seed point included).
    pub computed: Vec<String>,
    /// Already done, not recomputed.
    pub skipped: Vec<String>,
    /// Failed, with the error.
    pub failed: Vec<(String, String)>,
    pub seconds: f64,
}

fn result_dir(dir: &Path, id: &str) -> PathBuf {
    dir.join(RESULTS_DIR).join(id)
}

fn read_status(rdir: &Path) -> Option<PointStatus> {
    crate::rundir::read_json_record(&rdir.join(STATUS_FILE))
}

/// The point's status if it is done with a readable result of its id.
fn done(dir: &Path, p: &PlannedPoint) -> Option<(PointStatus, PointResult)> {
    let rdir = result_dir(dir, &p.id);
    let st = read_status(&rdir).filter(|s| s.outcome == Outcome::Done && s.id == p.id)?;
    let r = phase::read_point_file(&rdir, &p.id)?;
    Some((st, r))
}

fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .or_else(|_| std::env::var("HOSTNAME"))
        .unwrap_or_default()
}

fn slurm_job() -> Option<String> {
    let var = |k: &str| std::env::var(k).ok();
    match (var("SLURM_ARRAY_JOB_ID"), var("SLURM_ARRAY_TASK_ID")) {
        (Some(j), Some(t)) => Some(format!("{j}_{t}")),
        _ => var("SLURM_JOB_ID"),
    }
}

/// Run `f`, turning an error or a panic into its message.
fn catch<T>(f: impl FnOnce() -> Result<T>) -> std::result::Result<T, String> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(e.to_string()),
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".into());
            Err(format!("panicked: {msg}"))
        }
    }
}

/// Run array task `index` of the sweep in `dir`: every point of the task that is not done yet,
/// in a rayon pool of the plan's thread count. A point that fails is recorded with its error
/// and the task goes on to its next point; the report lists it (the binary then exits
/// non-zero, so Slurm marks the task failed).
/// `progress` sees each branch of a point as it ends and every point's status as soon as it
/// is written.
pub fn run_task(
    dir: &Path,
    index: usize,
    opts: &TaskOptions,
    progress: &(dyn Fn(TaskEvent) + Sync),
) -> Result<TaskReport> {
    let start = Instant::now();
    let plan = SweepPlan::read(dir)?;
    let task = plan.tasks.get(index).ok_or_else(|| Error::Sweep {
        dir: dir.into(),
        reason: format!(
            "task index {index} is outside the plan's tasks 0..={}",
            plan.tasks.len().saturating_sub(1)
        ),
    })?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(plan.threads)
        .build()
        .map_err(|e| Error::Sweep {
            dir: dir.into(),
            reason: format!("cannot start {} rayon threads: {e}", plan.threads),
        })?;
    let run = Run {
        dir,
        plan: &plan,
        opts,
        progress,
    };
    let mut report = pool.install(|| run.task_points(task))?;
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

/// One run of an array task: where, what, and whom to tell.
struct Run<'a> {
    dir: &'a Path,
    plan: &'a SweepPlan,
    opts: &'a TaskOptions,
    progress: &'a (dyn Fn(TaskEvent) + Sync),
}

impl Run<'_> {
    fn task_points(&self, task: &Task) -> Result<TaskReport> {
        let mut report = TaskReport {
            index: task.index,
            ..Default::default()
        };
        let mut todo: Vec<&PlannedPoint> = Vec::new();
        for &i in &task.points {
            let p = &self.plan.points[i];
            if done(self.dir, p).is_some() {
                report.skipped.push(p.name.clone());
            } else {
                todo.push(p);
            }
        }
        if todo.is_empty() {
            return Ok(report);
        }
        // The rest mesh and analyzer, shared by the task's points. If they cannot be built,
        // every point of the task fails with that error.
        let sweep = match catch(|| Sweep::new(&self.plan.context)) {
            Ok(s) => s,
            Err(e) => {
                let msg = format!("setting up the sweep: {e}");
                for p in todo {
                    self.write_status(p, task.index, unix_now(), 0.0, false, Some(&msg))?;
                    report.failed.push((p.name.clone(), msg.clone()));
                }
                return Ok(report);
            }
        };
        for p in todo {
            self.point(&sweep, p, task.index, &mut report)?;
        }
        Ok(report)
    }

    /// Solve one point and record it (`seed.ply`, `point.json`, then `status.json`). Errors
    /// only if the status itself cannot be written; a failed solve is recorded and reported.
    fn point(
        &self,
        sweep: &Sweep,
        p: &PlannedPoint,
        task: usize,
        report: &mut TaskReport,
    ) -> Result<()> {
        let rdir = result_dir(self.dir, &p.id);
        // The clock starts after the seed, which may be another point computed first.
        let seed = self.seed_for(sweep, p, task, report);
        let started = unix_now();
        let t = Instant::now();
        let solved = seed.and_then(|seed| {
            catch(|| {
                let fail = |f: &&FailPoint| f.point == p.name || f.point == p.id;
                if let Some(fp) = self.opts.fail.iter().find(fail) {
                    let msg = format!("deliberate failure ({FAIL_ENV}, test only)");
                    if fp.panic {
                        panic!("{msg}");
                    }
                    return Err(Error::Numerical(msg));
                }
                let phase::Solved {
                    result: r,
                    seed: s,
                    answer,
                } = sweep.solve_reporting(&p.spec(), seed.as_deref(), Some(&rdir), &|b| {
                    (self.progress)(TaskEvent::Branch {
                        point: &p.name,
                        id: &p.id,
                        branch: &b,
                    })
                })?;
                phase::write_shape_file(sweep, &rdir, phase::ANSWER_FILE, &answer)?;
                // The local run keeps the seeds of the smallest-f points only; so does this.
                let seed = match s.filter(|_| p.f == self.plan.context.f_seed) {
                    Some(x) => {
                        phase::write_seed_file(sweep, &rdir, &x)?;
                        true
                    }
                    None => false,
                };
                phase::write_point_file(&rdir, &r)?;
                phase::remove_checkpoints(&rdir)?;
                Ok(seed)
            })
        });
        let seconds = t.elapsed().as_secs_f64();
        match solved {
            Ok(seed) => {
                self.write_status(p, task, started, seconds, seed, None)?;
                report.computed.push(p.name.clone());
            }
            Err(e) => {
                self.write_status(p, task, started, seconds, false, Some(&e))?;
                report.failed.push((p.name.clone(), e));
            }
        }
        Ok(())
    }

    /// The seed of a wave-1 point: the smallest-f point's forward shape at the same gamma
    /// (None where the local run would pass none). A seed point not run yet is run here
    /// first; a failed one fails this point too (its own task's rerun retries it).
    fn seed_for(
        &self,
        sweep: &Sweep,
        p: &PlannedPoint,
        task: usize,
        report: &mut TaskReport,
    ) -> std::result::Result<Option<Vec<f64>>, String> {
        let ctx = &self.plan.context;
        if !ctx.branch.symmetric || p.f == ctx.f_seed {
            return Ok(None);
        }
        let Some(sp) = self
            .plan
            .points
            .iter()
            .find(|q| q.f == ctx.f_seed && q.gamma == p.gamma)
        else {
            return Ok(None);
        };
        let sdir = result_dir(self.dir, &sp.id);
        let from_disk = || -> Option<Option<Vec<f64>>> {
            let (st, _) = done(self.dir, sp)?;
            if !st.seed {
                return Some(None);
            }
            phase::read_seed_file(sweep, &sdir).map(Some)
        };
        if done(self.dir, sp).is_some_and(|(st, _)| st.seed) {
            if let Some(x) = phase::read_seed_file(sweep, &sdir) {
                return Ok(Some(x));
            }
            // A done seed point whose seed.ply is gone: only the forward sweep to the seed
            // volume is redone, as in the local run ([`phase::Sweep::seed`]), not the point.
            let why = |e: crate::error::Error| format!("the seed of {} ({}): {e}", sp.name, sp.id);
            let x = sweep.seed(&sp.spec()).map_err(why)?;
            if let Some(x) = &x {
                phase::write_seed_file(sweep, &sdir, x).map_err(why)?;
            }
            return Ok(x);
        }
        let failed = |why: Option<String>| {
            format!(
                "its seed point {} ({}) failed: {}",
                sp.name,
                sp.id,
                why.unwrap_or_else(|| "no result".into())
            )
        };
        if let Some(seed) = from_disk() {
            return Ok(seed);
        }
        if let Some(st) = read_status(&sdir).filter(|s| s.outcome == Outcome::Failed) {
            return Err(failed(st.error));
        }
        self.point(sweep, sp, task, report)
            .map_err(|e| failed(Some(e.to_string())))?;
        from_disk().ok_or_else(|| failed(read_status(&sdir).and_then(|s| s.error)))
    }

    /// Write a point's `status.json` (atomically) and show it to `progress`.
    fn write_status(
        &self,
        p: &PlannedPoint,
        task: usize,
        started_unix: f64,
        seconds: f64,
        seed: bool,
        error: Option<&str>,
    ) -> Result<()> {
        let rdir = result_dir(self.dir, &p.id);
        std::fs::create_dir_all(&rdir).map_err(|e| Error::io(&rdir, e))?;
        let st = PointStatus {
            id: p.id.clone(),
            point: p.name.clone(),
            f: p.f,
            gamma: p.gamma,
            outcome: if error.is_none() {
                Outcome::Done
            } else {
                Outcome::Failed
            },
            error: error.map(str::to_string),
            seed,
            task,
            slurm_job: slurm_job(),
            host: host_name(),
            started_unix,
            seconds,
            pollen_version: env!("CARGO_PKG_VERSION").into(),
            git_revision: rundir::GIT_REV.into(),
        };
        let path = rdir.join(STATUS_FILE);
        rundir::write_atomic(&path, &rundir::json_bytes(&path, &st)?)?;
        (self.progress)(TaskEvent::Point(&st));
        Ok(())
    }
}

/// A point without a result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Gap {
    pub task: usize,
    pub point: String,
    pub id: String,
    /// The error of a failed point; None for a point that never ran (or whose task died).
    pub error: Option<String>,
}

/// What [`collect`] found.
#[derive(Clone, Debug, Serialize)]
pub struct CollectReport {
    pub scene: String,
    pub points: usize,
    pub done: usize,
    /// Missing and failed points, in plan order.
    pub gaps: Vec<Gap>,
    /// The diagram's CSV (written only when every point is done).
    pub csv: Option<PathBuf>,
    /// From the first point's start to the last point's end, and the sum of the points' wall
    /// times (s), over the points done.
    pub sweep_seconds: f64,
    pub point_seconds: f64,
    /// The neighbour continuation run on the complete results (None: not complete, or the
    /// plan's `refine_rounds` is 0).
    pub refined: Option<crate::refine::RefineReport>,
}

impl CollectReport {
    /// Every point is done and the CSVs are written.
    pub fn complete(&self) -> bool {
        self.gaps.is_empty()
    }

    /// Array tasks holding a gap (ascending, each once).
    pub fn gap_tasks(&self) -> Vec<usize> {
        let mut t: Vec<usize> = self.gaps.iter().map(|g| g.task).collect();
        t.sort_unstable();
        t.dedup();
        t
    }
}

/// Merge the results of the sweep in `dir`: with every point done, write `<scene>.csv`,
/// `<scene>_sections.csv` and `<scene>.json` into `dir` with the local run's writer
/// ([`phase::write_outputs`]); otherwise write nothing and report the gaps.
pub fn collect(dir: &Path) -> Result<CollectReport> {
    let plan = SweepPlan::read(dir)?;
    let mut results = Vec::new();
    let mut gaps = Vec::new();
    let (mut first, mut last, mut point_seconds) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for p in &plan.points {
        match done(dir, p) {
            Some((st, r)) => {
                first = first.min(st.started_unix);
                last = last.max(st.started_unix + st.seconds);
                point_seconds += st.seconds;
                results.push(r);
            }
            None => {
                let st = read_status(&result_dir(dir, &p.id));
                let error = match st {
                    Some(s) if s.outcome == Outcome::Failed => {
                        Some(s.error.unwrap_or_else(|| "failed (no message)".into()))
                    }
                    Some(_) => Some("status done but point.json is missing or stale".into()),
                    None => None,
                };
                gaps.push(Gap {
                    task: p.task,
                    point: p.name.clone(),
                    id: p.id.clone(),
                    error,
                });
            }
        }
    }
    let sweep_seconds = if last >= first { last - first } else { 0.0 };
    let mut refined = None;
    if gaps.is_empty() && plan.refine_rounds > 0 {
        // The neighbour continuation of a local run, on the results directories (its stamp,
        // refine.json, in the sweep directory).
        let specs: Vec<PointSpec> = plan.points.iter().map(PlannedPoint::spec).collect();
        let dirs: Vec<PathBuf> = plan.points.iter().map(|p| result_dir(dir, &p.id)).collect();
        let (rep, refined_results) = crate::refine::refine_dirs(
            &plan.context,
            &specs,
            &dirs,
            dir,
            plan.refine_rounds,
            |_| {},
        )?;
        results = refined_results.into_iter().flatten().collect();
        point_seconds += rep.seconds;
        refined = Some(rep);
    }
    let csv = if gaps.is_empty() {
        let pp = plan.phase_plan(dir);
        Some(phase::write_outputs(
            &plan.scene_file,
            &pp,
            &pp.ctx.scene,
            &results,
            &[],
            sweep_seconds,
        )?)
    } else {
        None
    };
    Ok(CollectReport {
        scene: plan.scene.clone(),
        points: plan.points.len(),
        done: results.len(),
        refined,
        gaps,
        csv,
        sweep_seconds,
        point_seconds,
    })
}

#[cfg(test)]
mod tests;
