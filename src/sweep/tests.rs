//! Plans (ids, chunking, scripts), run-task's skip and seed logic, collect's gaps, and the
//! cluster path's CSV against the local run's, on a 20-vertex-scale mesh (a point in under a
//! second).

use super::*;

/// A 2 x 2 diagram on the coarsest mesh whose larger-f points search the symmetric branch.
const TINY: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/sweep/phase_tiny.toml"
));

/// 3 x 3 points, never solved (plans and scripts only).
const GRID: &str = r#"
name = "phase_grid"
[mesh]
r2 = 592.4
[quick]
r2 = 60.0
dv_step = 0.05
[phase]
n = 3
dv = 0.35
[grid]
f = [0.01, 0.05, 0.2]
gamma = [300, 3000, 20000]
"#;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pollen-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn phase_plan(text: &str, quick: bool, data: &Path) -> PhasePlan {
    let s: PhaseScene = toml::from_str(text).unwrap();
    s.plan(Path::new("scene.toml"), quick, data).unwrap()
}

fn sweep_plan(text: &str, quick: bool, opts: SweepOptions) -> SweepPlan {
    SweepPlan::new(
        &phase_plan(text, quick, Path::new("d")),
        Path::new("scene.toml"),
        quick,
        opts,
    )
    .unwrap()
}

fn chunked(chunk: usize) -> SweepOptions {
    SweepOptions {
        chunk,
        ..Default::default()
    }
}

#[test]
fn ids_are_the_points_stamps_and_survive_a_round_trip() {
    let a = sweep_plan(GRID, true, chunked(1));
    let b = sweep_plan(GRID, true, chunked(4));
    let full = sweep_plan(GRID, false, chunked(1));
    let ids: Vec<&str> = a.points.iter().map(|p| p.id.as_str()).collect();
    assert_eq!(
        ids,
        b.points.iter().map(|p| p.id.as_str()).collect::<Vec<_>>()
    );
    for (p, q) in a.points.iter().zip(&full.points) {
        assert_eq!(p.id, phase::stamp(&a.context, &p.spec()));
        assert_eq!(p.id.len(), 16);
        assert_ne!(p.id, q.id, "quick and full points are different points");
    }
    let mut unique = ids.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), 9);
    // Written and read back, every id is recomputed from the stored context and agrees.
    let dir = scratch("roundtrip");
    a.write(&dir).unwrap();
    let back = SweepPlan::read(&dir).unwrap();
    assert_eq!(back.points, a.points);
    assert_eq!(back.tasks, a.tasks);
    // A plan whose ids this binary does not give (another version) is refused.
    let text = std::fs::read_to_string(dir.join(PLAN_FILE)).unwrap();
    let forged = text.replacen(&a.points[3].id, "0123456789abcdef", 1);
    std::fs::write(dir.join(PLAN_FILE), forged).unwrap();
    let err = SweepPlan::read(&dir).unwrap_err().to_string();
    assert!(err.contains("plan the sweep again"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn chunks_split_each_wave_and_cover_every_point_once() {
    // Wave 0: the three f = 0.01 points; wave 1: the six others.
    let p = sweep_plan(GRID, true, chunked(2));
    let waves: Vec<usize> = p.points.iter().map(|q| q.wave).collect();
    assert_eq!(waves, [0, 0, 0, 1, 1, 1, 1, 1, 1]);
    let sizes: Vec<usize> = p.tasks.iter().map(|t| t.points.len()).collect();
    assert_eq!(sizes, [2, 1, 2, 2, 2], "ceil(3/2) + ceil(6/2) tasks");
    assert_eq!(p.wave_ranges(), [(0, 1), (2, 4)]);
    for t in &p.tasks {
        for &i in &t.points {
            assert_eq!((p.points[i].task, p.points[i].wave), (t.index, t.wave));
        }
    }
    assert_eq!(
        sweep_plan(GRID, true, chunked(4)).wave_ranges(),
        [(0, 0), (1, 2)]
    );
    assert_eq!(sweep_plan(GRID, true, chunked(100)).tasks.len(), 2);
    assert_eq!(sweep_plan(GRID, true, chunked(1)).tasks.len(), 9);
    // Without the symmetric branch no point needs another: one wave.
    let flat = GRID.to_string() + "[branch]\nsymmetric = false\n";
    let q = sweep_plan(&flat, true, chunked(4));
    assert_eq!(q.wave_ranges(), [(0, 2)]);
    let sizes: Vec<usize> = q.tasks.iter().map(|t| t.points.len()).collect();
    assert_eq!(sizes, [4, 4, 1]);
    // tasks.tsv: a header and one line per point.
    let tsv = p.tasks_tsv();
    assert_eq!(tsv.lines().count(), 10);
    assert!(tsv.starts_with("task\twave\tid\tpoint\tf\tgamma\n"));
    assert!(tsv.contains(&format!("\t{}\tf0.05_g300\t0.05\t300\n", p.points[3].id)));
}

#[test]
fn scripts_carry_the_cluster_options() {
    let opts = SweepOptions {
        chunk: 2,
        max_running: Some(3),
        threads: 4,
        cpus_per_task: None,
        time: "02:30:00".into(),
        mem: "3G".into(),
        partition: Some("short".into()),
        account: Some("proj-42".into()),
        job_name: None,
        extra: vec!["--qos=normal".into()],
        pollen: PathBuf::from("/opt/pollen/bin/pollen"),
    };
    let p = sweep_plan(GRID, true, opts);
    let dir = Path::new("/scratch/me/sweep");
    let s = p.sbatch_script(dir).unwrap();
    for line in [
        "#!/bin/bash\n",
        "\n#SBATCH --job-name=pollen-phase_grid\n",
        "\n#SBATCH --array=0-4%3\n",
        "\n#SBATCH --cpus-per-task=4\n",
        "\n#SBATCH --time=02:30:00\n",
        "\n#SBATCH --mem=3G\n",
        "\n#SBATCH --partition=short\n",
        "\n#SBATCH --account=proj-42\n",
        "\n#SBATCH --output=/scratch/me/sweep/logs/%A_%a.out\n",
        "\n#SBATCH --qos=normal\n",
        "\nexport RAYON_NUM_THREADS=4\n",
        "\nexec '/opt/pollen/bin/pollen' run-task '/scratch/me/sweep' --index \
         \"${SLURM_ARRAY_TASK_ID:?not a Slurm array task}\"\n",
    ] {
        assert!(s.contains(line), "missing {line:?} in\n{s}");
    }
    // Every directive comes before the first command (sbatch stops reading at it).
    let first_cmd = s.find("\nset -euo").unwrap();
    assert!(s.rfind("#SBATCH").unwrap() < first_cmd);
    let sub = p.submit_script(dir);
    assert!(
        sub.contains("j0=$(sbatch --parsable --array=0-1%3 \"$@\" \"$script\")"),
        "{sub}"
    );
    assert!(
        sub.contains(
            "j1=$(sbatch --parsable --array=2-4%3 --dependency=afterany:\"$j0\" \"$@\" \"$script\")"
        ),
        "{sub}"
    );
    assert!(sub.contains("script='/scratch/me/sweep/sweep.sbatch'"));
    // Both are valid bash.
    for text in [&s, &sub] {
        let out = std::process::Command::new("bash")
            .args(["-n", "-c", text])
            .output()
            .expect("bash");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // No partition or account unless asked; one wave, one sbatch; CPUs as asked.
    let flat = GRID.to_string() + "[branch]\nsymmetric = false\n";
    let q = sweep_plan(
        &flat,
        true,
        SweepOptions {
            cpus_per_task: Some(1),
            ..Default::default()
        },
    );
    let s = q.sbatch_script(dir).unwrap();
    assert!(!s.contains("--partition") && !s.contains("--account"));
    assert!(s.contains("\n#SBATCH --array=0-8\n") && s.contains("--cpus-per-task=1\n"));
    assert_eq!(q.submit_script(dir).matches("sbatch --parsable").count(), 1);
    assert!(
        q.sbatch_script(Path::new("/a b")).is_err(),
        "a blank in #SBATCH paths"
    );
}

#[test]
fn bad_cluster_options_are_named() {
    let plan = phase_plan(GRID, true, Path::new("d"));
    let err = |o: SweepOptions| {
        SweepPlan::new(&plan, Path::new("s.toml"), true, o)
            .unwrap_err()
            .to_string()
    };
    let d = SweepOptions::default;
    assert!(err(SweepOptions { chunk: 0, ..d() }).contains("chunk"));
    assert!(err(SweepOptions { threads: 0, ..d() }).contains("threads"));
    assert!(err(SweepOptions {
        max_running: Some(0),
        ..d()
    })
    .contains("max_running"));
    assert!(err(SweepOptions {
        time: "1h".into(),
        ..d()
    })
    .contains("time"));
    assert!(err(SweepOptions {
        mem: "2GB".into(),
        ..d()
    })
    .contains("mem"));
    assert!(err(SweepOptions {
        mem: "G".into(),
        ..d()
    })
    .contains("mem"));
    let p = SweepOptions {
        partition: Some("a b".into()),
        ..d()
    };
    assert!(err(p).contains("partition"));
    let e = SweepOptions {
        extra: vec!["qos=x".into()],
        ..d()
    };
    assert!(err(e).contains("extra"));
    for ok in ["30", "1-12:00", "01:00:00"] {
        let o = SweepOptions {
            time: ok.into(),
            ..d()
        };
        assert!(
            SweepPlan::new(&plan, Path::new("s.toml"), true, o).is_ok(),
            "{ok}"
        );
    }
    assert_eq!(
        FailPoint::parse_list("f0.1_g300, panic:abc,"),
        [
            FailPoint {
                point: "f0.1_g300".into(),
                panic: false
            },
            FailPoint {
                point: "abc".into(),
                panic: true
            }
        ]
    );
}

/// Rows of a CSV without the named columns, with the header first.
fn rows_without(path: &Path, drop: &[&str]) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().clone();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !drop.contains(&&header[i]))
        .collect();
    let pick = |rec: &csv::StringRecord| keep.iter().map(|&i| rec[i].to_string()).collect();
    let mut out = vec![pick(&header)];
    out.extend(r.records().map(|rec| pick(&rec.unwrap())));
    out
}

/// Compare two CSVs row by row, printing both sides of the first difference.
fn assert_same_rows(a: &Path, b: &Path, drop: &[&str]) {
    let (ra, rb) = (rows_without(a, drop), rows_without(b, drop));
    assert_eq!(
        ra.len(),
        rb.len(),
        "{} vs {}: row counts",
        a.display(),
        b.display()
    );
    for (k, (x, y)) in ra.iter().zip(&rb).enumerate() {
        assert!(
            x == y,
            "row {k} differs\n  {}: {}\n  {}: {}",
            a.display(),
            x.join(","),
            b.display(),
            y.join(",")
        );
    }
}

/// The cluster path, tasks run out of order (a wave-1 task first, so it computes its seed
/// point), skips what is done and merges into the local run's CSV, value for value.
#[test]
fn tasks_skip_done_points_and_collect_equals_the_local_run() {
    let dir = scratch("equal");
    let local = scratch("equal-local");
    let opts = SweepOptions {
        chunk: 1,
        // The local run below uses the global pool: the same count gives the same bits.
        threads: rayon::current_num_threads(),
        ..Default::default()
    };
    let plan = SweepPlan::new(
        &phase_plan(TINY, false, &local),
        Path::new("tiny.toml"),
        false,
        opts,
    )
    .unwrap();
    plan.write(&dir).unwrap();
    let names = |t: usize| -> Vec<String> {
        plan.tasks[t]
            .points
            .iter()
            .map(|&i| plan.points[i].name.clone())
            .collect()
    };
    assert_eq!(plan.wave_ranges(), [(0, 1), (2, 3)]);
    let empty = collect(&dir).unwrap();
    assert!(!empty.complete() && empty.csv.is_none());
    assert_eq!(empty.gaps.len(), 4);
    assert!(
        empty.gaps.iter().all(|g| g.error.is_none()),
        "never ran: missing"
    );
    assert_eq!(empty.gap_tasks(), [0, 1, 2, 3]);

    let no = TaskOptions::default();
    // Task 2 (f = 0.5, gamma = 1000) needs the seed of task 0's point, not run yet.
    let r2 = run_task(&dir, 2, &no, &|_| {}).unwrap();
    assert_eq!(
        r2.computed,
        [names(0), names(2)].concat(),
        "seed point first"
    );
    assert!(r2.failed.is_empty(), "{:?}", r2.failed);
    let r0 = run_task(&dir, 0, &no, &|_| {}).unwrap();
    assert_eq!((r0.computed.len(), r0.skipped.clone()), (0, names(0)));
    let partial = collect(&dir).unwrap();
    assert_eq!((partial.done, partial.gap_tasks()), (2, vec![1, 3]));
    for t in [1, 3] {
        assert_eq!(run_task(&dir, t, &no, &|_| {}).unwrap().computed, names(t));
    }
    assert_eq!(
        run_task(&dir, 3, &no, &|_| {}).unwrap().skipped,
        names(3),
        "resubmitted: skipped"
    );
    // Task 0's seed.ply lost and task 2's result with it: rerunning task 2 redoes only the
    // seed (the forward sweep to its volume), bit for bit, not task 0's point.
    let id = |t: usize| plan.points[plan.tasks[t].points[0]].id.clone();
    let seed_ply = result_dir(&dir, &id(0)).join("seed.ply");
    let seed_before = std::fs::read(&seed_ply).unwrap();
    std::fs::remove_file(&seed_ply).unwrap();
    std::fs::remove_dir_all(result_dir(&dir, &id(2))).unwrap();
    assert_eq!(run_task(&dir, 2, &no, &|_| {}).unwrap().computed, names(2));
    assert_eq!(std::fs::read(&seed_ply).unwrap(), seed_before);
    // Task 1's point killed after its branches were checkpointed, before its result was
    // written (its directory holds only `partial/`): the rerun reads every branch back, solves
    // none again, removes the checkpoints, and the merged CSV below still equals the local one.
    let p1 = &plan.points[plan.tasks[1].points[0]];
    let r1 = result_dir(&dir, &p1.id);
    let (_, before) = done(&dir, p1).unwrap();
    std::fs::remove_dir_all(&r1).unwrap();
    let killed = Sweep::new(&plan.context).unwrap();
    killed.solve_resumable(&p1.spec(), None, Some(&r1)).unwrap();
    assert!(r1.join(phase::PARTIAL_DIR).is_dir() && !r1.join("point.json").exists());
    let events = std::sync::Mutex::new(Vec::new());
    let rerun = run_task(&dir, 1, &no, &|e| {
        let line = match e {
            TaskEvent::Branch { point, id, branch } => {
                format!("{point} {id} {} {}", branch.name, branch.resumed)
            }
            TaskEvent::Point(st) => format!("{} {} {:?}", st.point, st.id, st.outcome),
        };
        events.lock().unwrap().push(line);
    })
    .unwrap();
    assert_eq!(rerun.computed, names(1));
    let (_, after) = done(&dir, p1).unwrap();
    let kinds: Vec<&str> = after
        .resumed
        .iter()
        .map(|r| r.split(' ').next().unwrap())
        .collect();
    let branches: Vec<&str> = before.branches.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(kinds, branches, "every branch read back, none solved again");
    // The task says so as it goes: each branch read back, in order, then the point done.
    let said: Vec<String> = branches
        .iter()
        .map(|b| format!("{} {} {b} true", p1.name, p1.id))
        .chain([format!("{} {} Done", p1.name, p1.id)])
        .collect();
    assert_eq!(events.into_inner().unwrap(), said);
    assert!(!r1.join(phase::PARTIAL_DIR).exists(), "checkpoints removed");
    let err = run_task(&dir, 4, &no, &|_| {}).unwrap_err().to_string();
    assert!(err.contains("outside the plan"), "{err}");

    let rep = collect(&dir).unwrap();
    assert!(rep.complete(), "{:?}", rep.gaps);
    let csv = rep.csv.unwrap();
    assert_eq!(csv, dir.join("phase_tiny.csv"));
    assert!(rep.sweep_seconds > 0.0 && rep.point_seconds > 0.0);

    // The local run of the same plan.
    let lp = phase_plan(TINY, false, &local);
    let lrep = phase::run(Path::new("tiny.toml"), &lp, |_, _, _, _| {}).unwrap();
    assert_same_rows(&lrep.csv, &csv, &["seconds"]);
    let sections = |d: &Path| std::fs::read(d.join("phase_tiny_sections.csv")).unwrap();
    assert!(sections(&local) == sections(&dir), "sections differ");
    // The seeds were used: some larger-f point followed the symmetric branch.
    let rows = phase::read_csv(&csv).unwrap();
    assert!(
        rows.iter().any(|r| r.f == 0.5 && r.e_symmetric.is_some()),
        "no symmetric branch at f = 0.5: the seed path was not exercised"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&local);
}

/// Failed points (an error, a panic, a failed seed point) are recorded with their error, listed
/// by collect with the missing ones, and retried by the next run of their task.
#[test]
fn failures_are_recorded_listed_and_retried() {
    let dir = scratch("fail");
    let plan = SweepPlan::new(
        &phase_plan(TINY, false, Path::new("unused")),
        Path::new("tiny.toml"),
        false,
        chunked(1),
    )
    .unwrap();
    plan.write(&dir).unwrap();
    let name = |t: usize| plan.points[plan.tasks[t].points[0]].name.clone();
    let fail = TaskOptions {
        fail: vec![
            FailPoint {
                point: name(0),
                panic: true,
            },
            FailPoint {
                point: plan.points[plan.tasks[3].points[0]].id.clone(),
                panic: false,
            },
        ],
    };
    let r0 = run_task(&dir, 0, &fail, &|_| {}).unwrap();
    assert_eq!(r0.failed.len(), 1);
    assert!(
        r0.failed[0].1.starts_with("panicked: deliberate failure"),
        "{:?}",
        r0.failed
    );
    // Task 2's seed point failed: task 2 fails without recomputing it.
    let r2 = run_task(&dir, 2, &TaskOptions::default(), &|_| {}).unwrap();
    assert!(r2.computed.is_empty());
    assert!(
        r2.failed[0].1.contains(&format!("seed point {} ", name(0))),
        "{:?}",
        r2.failed
    );
    let r3 = run_task(&dir, 3, &fail, &|_| {}).unwrap();
    assert!(r3.failed[0].1.contains("deliberate failure"));
    // Task 3 computed its seed point (task 1's) first; lose that result: a missing point.
    let id1 = &plan.points[plan.tasks[1].points[0]].id;
    assert!(done(&dir, &plan.points[plan.tasks[1].points[0]]).is_some());
    std::fs::remove_dir_all(result_dir(&dir, id1)).unwrap();
    let rep = collect(&dir).unwrap();
    assert!(!rep.complete() && rep.csv.is_none());
    assert!(!dir.join("phase_tiny.csv").exists());
    let gaps: Vec<(usize, bool)> = rep
        .gaps
        .iter()
        .map(|g| (g.task, g.error.is_some()))
        .collect();
    assert_eq!(gaps, [(0, true), (1, false), (2, true), (3, true)]);
    assert_eq!(rep.gap_tasks(), [0, 1, 2, 3]);
    let st = read_status(&result_dir(&dir, &plan.points[plan.tasks[0].points[0]].id)).unwrap();
    assert_eq!((st.outcome, st.task), (Outcome::Failed, 0));
    // The resubmission retries the failed points and fills the gap.
    let no = TaskOptions::default();
    for t in 0..4 {
        let r = run_task(&dir, t, &no, &|_| {}).unwrap();
        assert!(
            r.failed.is_empty() && r.computed == [name(t)],
            "task {t}: {r:?}"
        );
    }
    let rep = collect(&dir).unwrap();
    assert!(rep.complete() && rep.csv.is_some(), "{:?}", rep.gaps);
    let _ = std::fs::remove_dir_all(&dir);
}
