//! `pollen plan`, `run-task` and `collect` as a cluster runs them: exit codes, the failure
//! report, and the merged CSV against `pollen run` on the same scene (a tiny 2 x 2 diagram).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const TINY: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/sweep/phase_tiny.toml"
));

fn pollen(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pollen"));
    c.args(args).env_remove("POLLEN_TEST_FAIL_POINT");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run pollen")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).to_string()
}

fn scratch() -> PathBuf {
    let d = std::env::temp_dir().join(format!("pollen-sweep-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The CSV's lines without the `seconds` column.
fn without_seconds(path: &Path) -> Vec<String> {
    let t = std::fs::read_to_string(path).unwrap();
    let header: Vec<&str> = t.lines().next().unwrap().split(',').collect();
    let c = header.iter().position(|h| *h == "seconds").unwrap();
    t.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(c);
            f.join(",")
        })
        .collect()
}

#[test]
fn a_sweep_reports_a_failed_task_and_then_merges_into_the_local_csv() {
    let d = scratch();
    let scene = d.join("tiny.toml");
    std::fs::write(&scene, TINY).unwrap();
    let (scene, sweep, local) = (scene.to_str().unwrap(), d.join("sweep"), d.join("local"));
    let sw = sweep.to_str().unwrap();
    let o = pollen(
        &["plan", scene, "--out", sw, "--chunk", "2", "--threads", "2"],
        &[],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("4 points in 2 array tasks"),
        "{}",
        text(&o.stderr)
    );
    let script = std::fs::read_to_string(sweep.join("sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-1\n"), "{script}");

    // Task 1 (the larger f) with one point made to fail: non-zero exit, the other point done.
    let fail = [("POLLEN_TEST_FAIL_POINT", "f0.5_g3000")];
    let o = pollen(&["run-task", sw, "--index", "1"], &fail);
    assert!(!o.status.success());
    let err = text(&o.stderr);
    assert!(
        err.contains("f0.5_g3000 (") && err.contains("FAILED"),
        "{err}"
    );
    assert!(
        err.contains("error: task 1: 1 point(s) failed: f0.5_g3000"),
        "{err}"
    );
    let o = pollen(&["collect", sw], &[]);
    assert!(!o.status.success(), "collect must fail with a gap");
    let out = text(&o.stdout);
    assert!(out.contains("failed  task 1  f0.5_g3000"), "{out}");
    assert!(out.contains("deliberate failure"), "{out}");
    assert!(text(&o.stderr).contains("1 point(s) failed and 0 missing"));
    let o = pollen(&["run-task", sw, "--index", "7"], &[]);
    assert!(!o.status.success() && text(&o.stderr).contains("outside the plan"));

    // Resubmitted: task 0's points were computed as seeds, so only the failed point runs.
    for t in ["0", "1"] {
        let o = pollen(&["run-task", sw, "--index", t], &[]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        assert!(
            text(&o.stderr).contains(if t == "0" {
                "0 computed, 2 skipped"
            } else {
                "1 computed, 1 skipped"
            }),
            "{}",
            text(&o.stderr)
        );
    }
    let o = pollen(&["collect", sw], &[]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let o2 = pollen(
        &["--quiet", "run", scene, "--data", local.to_str().unwrap()],
        &[("RAYON_NUM_THREADS", "2")],
    );
    assert!(o2.status.success(), "{}", text(&o2.stderr));
    assert_eq!(
        without_seconds(&sweep.join("phase_tiny.csv")),
        without_seconds(&local.join("phase_tiny.csv"))
    );
    let _ = std::fs::remove_dir_all(&d);
}
