//! The command line: outputs a user or another tool reads, and one-line errors for bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn pollen(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pollen"))
        .args(args)
        .output()
        .expect("run pollen")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pollen-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// A failed command must exit non-zero with one line naming the problem, and no panic.
fn assert_one_line_error(o: &Output, needle: &str) {
    let err = stderr(o);
    assert!(
        !o.status.success(),
        "expected failure, got success; stderr: {err}"
    );
    assert!(
        !err.contains("panicked"),
        "panic instead of an error: {err}"
    );
    assert_eq!(
        err.trim().lines().count(),
        1,
        "error is not one line: {err}"
    );
    assert!(
        err.contains(needle),
        "error '{}' does not name '{needle}'",
        err.trim()
    );
}

#[test]
fn mesh_json_has_the_documented_keys_and_a_closed_sphere() {
    let dir = scratch("mesh");
    let out = dir.join("m.ply");
    let o = pollen(&[
        "mesh",
        "--r2",
        "30",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "vertices",
        "edges",
        "faces",
        "euler",
        "coordination",
        "edge_min",
        "edge_max",
        "r0_over_a",
    ] {
        assert!(v.get(k).is_some(), "missing key {k} in {v}");
    }
    assert_eq!(v["euler"], 2);
    let faces = v["faces"].as_f64().unwrap();
    let expect = 16.0 * std::f64::consts::PI * 30.0 / 3f64.sqrt();
    assert!(
        (faces / expect - 1.0).abs() < 0.03,
        "faces {faces} vs {expect}"
    );
    assert!(out.exists());
}

#[test]
fn fold_writes_a_complete_run_directory_and_energy_agrees() {
    let dir = scratch("fold");
    let run = dir.join("run");
    let o = pollen(&[
        "--quiet",
        "fold",
        "--gamma",
        "1000",
        "--f",
        "0.1",
        "--r2",
        "20",
        "--dv",
        "0:0.1:0.05",
        "--save",
        "0.1",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "run.json",
        "rest.ply",
        "pathway.csv",
        "shapes/forward_0.1.ply",
    ] {
        assert!(run.join(f).exists(), "missing {f}");
    }
    let csv = std::fs::read_to_string(run.join("pathway.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with(
        "direction,dv,energy,e_stretch,e_bend,vol_err,kkt,converged,iterations,seconds,eq_size,z_size,elongation"
    ));
    assert_eq!(csv.lines().count(), 4, "header + 3 volumes");
    assert!(!csv.contains("NaN") && !csv.contains("inf"));
    let last = csv.lines().last().unwrap();
    let cols: Vec<&str> = last.split(',').collect();
    let energy: f64 = cols[2].parse().unwrap();
    assert_eq!(cols[7], "true", "last step converged: {last}");
    // The energy command recomputes the same energy from the saved shape.
    let e = pollen(&[
        "energy",
        "--rest",
        run.join("rest.ply").to_str().unwrap(),
        "--shape",
        run.join("shapes/forward_0.1.ply").to_str().unwrap(),
        "--gamma",
        "1000",
        "--f",
        "0.1",
        "--json",
    ]);
    assert!(e.status.success(), "{}", stderr(&e));
    let v: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
    let e2 = v["energy"].as_f64().unwrap();
    assert!((e2 - energy).abs() <= 1e-9 * energy, "{e2} vs {energy}");
    assert!((v["v_over_v0"].as_f64().unwrap() - 0.9).abs() < 1e-8);
    // No temporary directory is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");
}

#[test]
fn bad_parameters_give_one_line_errors() {
    let dir = scratch("bad");
    let out = dir.join("r");
    let o = out.to_str().unwrap();
    assert_one_line_error(
        &pollen(&[
            "fold", "--gamma", "7000", "--f", "0", "--r2", "20", "--out", o,
        ]),
        "f",
    );
    assert_one_line_error(
        &pollen(&["fold", "--gamma=-1", "--f", "0.1", "--r2", "20", "--out", o]),
        "gamma",
    );
    assert_one_line_error(
        &pollen(&[
            "fold", "--gamma", "7000", "--f", "0.1", "--area", "1.2", "--r2", "20", "--out", o,
        ]),
        "area",
    );
    assert_one_line_error(
        &pollen(&[
            "fold", "--gamma", "7000", "--f", "0.1", "--n", "12", "--r2", "20", "--out", o,
        ]),
        "n = 12",
    );
    assert!(
        !out.exists(),
        "a failed run must not leave an output directory"
    );
}

#[test]
fn broken_meshes_give_one_line_errors() {
    let dir = scratch("broken");
    let good = dir.join("good.ply");
    assert!(
        pollen(&["mesh", "--r2", "15", "--out", good.to_str().unwrap()])
            .status
            .success()
    );
    let bytes = std::fs::read(&good).unwrap();
    let truncated = dir.join("truncated.ply");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let garbage = dir.join("garbage.ply");
    std::fs::write(&garbage, b"this is not a ply file\n").unwrap();
    let run = |mesh: &Path| {
        pollen(&[
            "fold",
            "--gamma",
            "100",
            "--f",
            "0.5",
            "--mesh",
            mesh.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
        ])
    };
    assert_one_line_error(&run(&truncated), "truncated");
    assert_one_line_error(&run(&garbage), "garbage.ply");
    assert_one_line_error(&run(&dir.join("missing.ply")), "missing.ply");
    // An open mesh (one face removed) is not a closed sphere.
    let mut m = pollen::mesh::ply::read(&good).unwrap();
    m.faces.pop();
    let open = dir.join("open.ply");
    pollen::mesh::ply::write(&open, &m, pollen::mesh::ply::PlyFormat::Ascii).unwrap();
    assert_one_line_error(&run(&open), "not closed");
}

#[test]
fn fold_reports_contact_min_volume_and_regimes() {
    let dir = scratch("contact");
    let out = dir.join("run");
    let o = pollen(&[
        "--quiet",
        "fold",
        "--gamma",
        "7000",
        "--f",
        "0.1",
        "--r2",
        "30",
        "--dv",
        "0:0.1:0.05",
        "--to-min-volume",
        "--min-step",
        "0.05",
        "--max-dv",
        "0.2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(stdout.contains("minimum volume: dv = 0.2"), "{stdout}");
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(info["min_volume"]["dv_min"], 0.2, "{}", info["min_volume"]);
    assert_eq!(info["min_volume"]["stopped_by"], "max_dv");
    assert!(info["contact"]["dhat"].as_f64().unwrap() > 0.0);
    assert!(info["pathway"]["contact"].is_object());
    let csv = std::fs::read_to_string(out.join("pathway.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "e_contact",
        "contact_pairs",
        "contact_min_distance_a",
        "intersections",
    ] {
        assert!(
            header.split(',').any(|c| c == col),
            "no column {col}: {header}"
        );
    }
    assert_eq!(
        csv.lines().count(),
        1 + 5,
        "3 requested and 2 extra volumes"
    );
    assert!(
        out.join("shapes/forward_0.2.ply").exists(),
        "minimum-volume shape"
    );
    // The analysis keeps the columns.
    let o = pollen(&["analyze", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let again = std::fs::read_to_string(out.join("pathway.csv")).unwrap();
    assert_eq!(again.lines().next().unwrap(), header);
    // Regimes: printed, and a wrong expectation fails with one line.
    let o = pollen(&["regime", "--dv", "0.1", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let line = String::from_utf8_lossy(&o.stdout).to_string();
    let regime = ["closed", "open", "asymmetric"]
        .into_iter()
        .find(|r| line.contains(&format!(": {r} ")))
        .unwrap_or_else(|| panic!("no regime in {line}"));
    let other = if regime == "closed" { "open" } else { "closed" };
    let o = pollen(&[
        "regime",
        "--dv",
        "0.1",
        &format!("{}={other}", out.display()),
    ]);
    assert_one_line_error(&o, "differ");
    // Without contact: no contact summary.
    let off = dir.join("off");
    let o = pollen(&[
        "--quiet",
        "fold",
        "--gamma",
        "7000",
        "--f",
        "0.1",
        "--r2",
        "30",
        "--dv",
        "0:0.05:0.05",
        "--no-contact",
        "--out",
        off.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(off.join("run.json")).unwrap()).unwrap();
    assert!(info["contact"].is_null() && info["pathway"]["contact"].is_null());
}

#[test]
fn a_failed_stage_leaves_nothing_that_looks_complete_and_a_rerun_starts_clean() {
    let dir = scratch("stage");
    let data = dir.join("data");
    // A seed shape of another topology: the stage's second run cannot start.
    let other = dir.join("other.ply");
    assert!(
        pollen(&["mesh", "--r2", "15", "--out", other.to_str().unwrap()])
            .status
            .success()
    );
    let scene = |seed: &str| {
        format!(
            "name = \"st\"\n[mesh]\nr2 = 20.0\n[defaults]\ndv = \"0:0.05:0.05\"\n\
             [[run]]\nname = \"a\"\ngamma = 1000\nf = 0.1\n\
             [[run]]\nname = \"b\"\ngamma = 1000\nf = 0.2\n{seed}\n"
        )
    };
    let path = dir.join("st.toml");
    std::fs::write(
        &path,
        scene(&format!("seed_shape = \"{}\"", other.display())),
    )
    .unwrap();
    // What an interrupted earlier run of b left behind.
    let stage = data.join("st");
    std::fs::create_dir_all(stage.join(".b.partial-4242/shapes")).unwrap();
    std::fs::write(stage.join(".b.partial-4242/run.json"), "{").unwrap();
    let run = || {
        pollen(&[
            "--quiet",
            "run",
            path.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
        ])
    };
    let o = run();
    // Progress lines of the runs before it, then the error: one line naming the run.
    let err = stderr(&o);
    assert!(!o.status.success() && !err.contains("panicked"), "{err}");
    let last = err.trim().lines().last().unwrap_or_default();
    assert!(
        last.starts_with("error: ") && last.contains("run b"),
        "{err}"
    );
    assert!(!stage.join(".done").exists(), "a failed stage is not done");
    assert!(!stage.join("b").exists(), "the failed run left a directory");
    assert!(stage.join("a/run.json").exists() && stage.join("a/stamp").exists());
    // Fixed and re-run: a is kept, b is computed, the leftovers are gone.
    std::fs::write(&path, scene("")).unwrap();
    let o = run();
    assert!(o.status.success(), "{}", stderr(&o));
    let done = std::fs::read_to_string(stage.join(".done")).unwrap();
    assert!(done.contains("a ") && done.contains("cached"), "{done}");
    assert!(stage.join("b/run.json").exists());
    let leftovers: Vec<String> = std::fs::read_dir(&stage)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".partial-") || n.contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}
