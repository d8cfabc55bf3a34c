//! Property tests of the input readers (issue #7, section 4): PLY meshes and scene files.
//!
//! Every malformed input must be rejected with one line that names the problem and where it
//! is (the file, and the line, element or run), and no input may make a reader panic. The
//! inputs are valid files with one defect each, drawn by proptest: truncation, wrong counts,
//! NaN coordinates, faces referring to missing vertices, non-manifold meshes, unknown scene keys
//! and impossible parameters.

use pollen::aperture::ApertureSpec;
use pollen::mesh::ply::{self, PlyFormat};
use pollen::mesh::{sphere, Mesh};
use pollen::study::{rest_mesh, MeshInput};
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A small valid sphere mesh (72 and 218 vertices), built once.
fn meshes() -> &'static [Mesh; 2] {
    static M: OnceLock<[Mesh; 2]> = OnceLock::new();
    M.get_or_init(|| {
        [
            sphere::build(5.0, 1.0, 1).expect("mesh"),
            sphere::build(15.0, 1.0, 2).expect("mesh"),
        ]
    })
}

fn format_of(binary: bool) -> PlyFormat {
    if binary {
        PlyFormat::BinaryLittleEndian
    } else {
        PlyFormat::Ascii
    }
}

/// The test's scratch directory (one per test binary run).
fn scratch() -> &'static Path {
    static D: OnceLock<PathBuf> = OnceLock::new();
    D.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("pollen-readers-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("scratch dir");
        d
    })
}

/// A one-line error naming `path` and (at least one of) `places`, and no panic.
fn assert_located(
    err: &str,
    path: &Path,
    places: &[&str],
) -> std::result::Result<(), TestCaseError> {
    prop_assert!(!err.contains('\n'), "multi-line error: {err:?}");
    prop_assert!(
        err.contains(&path.display().to_string()),
        "error does not name the file {}: {err}",
        path.display()
    );
    prop_assert!(
        places.iter().any(|p| err.contains(p)),
        "error names none of {places:?}: {err}"
    );
    Ok(())
}

fn read_err(bytes: &[u8], path: &Path) -> Option<String> {
    ply::read_bytes(bytes, path).err().map(|e| e.to_string())
}

/// Byte range of the header (up to and including "end_header\n").
fn header_len(bytes: &[u8]) -> usize {
    let key = b"end_header\n";
    bytes
        .windows(key.len())
        .position(|w| w == key)
        .expect("header")
        + key.len()
}

/// Every cut inside the header (both formats), not a random sample: a cut mid-word once gave
/// "unknown format 'binary_little_end'", an error that named neither the truncation nor a line.
#[test]
fn every_header_cut_is_named_as_truncated() {
    let path = Path::new("cut.ply");
    for binary in [false, true] {
        let bytes = ply::to_bytes(&meshes()[0], format_of(binary));
        for at in 0..header_len(&bytes) {
            let err = read_err(&bytes[..at], path)
                .unwrap_or_else(|| panic!("a header cut at {at} was accepted"));
            assert!(!err.contains('\n') && err.contains("cut.ply"), "{err}");
            assert!(
                ["truncated", "no end_header", "not a PLY file"]
                    .iter()
                    .any(|k| err.contains(k)),
                "cut at {at} (binary {binary}): {err}"
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn truncated_ply_files_are_rejected(which in 0usize..2, binary: bool, cut in 0.0f64..1.0) {
        let m = &meshes()[which];
        let bytes = ply::to_bytes(m, format_of(binary));
        let at = ((bytes.len() - 1) as f64 * cut) as usize;
        let path = Path::new("cut.ply");
        let err = read_err(&bytes[..at], path);
        // Only the final newline may go without the file becoming invalid.
        prop_assert!(err.is_some(), "a file cut at {at} of {} bytes was accepted", bytes.len());
        assert_located(
            &err.unwrap_or_default(),
            path,
            &["truncated", "line ", "header", "not a PLY file", "vertex", "face"],
        )?;
    }

    #[test]
    fn wrong_counts_are_rejected(which in 0usize..2, binary: bool, face: bool, delta in -3i64..=3) {
        prop_assume!(delta != 0);
        let m = &meshes()[which];
        let bytes = ply::to_bytes(m, format_of(binary));
        let h = header_len(&bytes);
        let header = String::from_utf8(bytes[..h].to_vec()).expect("text header");
        let (key, n) = if face {
            ("element face ", m.faces.len())
        } else {
            ("element vertex ", m.positions.len())
        };
        let wrong = (n as i64 + delta).max(0) as usize;
        let new_header = header.replacen(&format!("{key}{n}\n"), &format!("{key}{wrong}\n"), 1);
        let mut mutated = new_header.into_bytes();
        mutated.extend_from_slice(&bytes[h..]);
        let path = Path::new("counts.ply");
        let err = read_err(&mutated, path);
        prop_assert!(err.is_some(), "{key}{wrong} instead of {n} was accepted");
        assert_located(
            &err.unwrap_or_default(),
            path,
            &["truncated", "data after the last element", "line ", "vertex", "face"],
        )?;
    }

    #[test]
    fn non_finite_coordinates_name_the_vertex(
        which in 0usize..2,
        binary: bool,
        pick in 0.0f64..1.0,
        axis in 0usize..3,
        kind in 0usize..3,
    ) {
        let mut m = meshes()[which].clone();
        let v = ((m.positions.len() - 1) as f64 * pick) as usize;
        m.positions[v][axis] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][kind];
        let path = Path::new("nan.ply");
        let err = read_err(&ply::to_bytes(&m, format_of(binary)), path);
        prop_assert!(err.is_some(), "a non-finite coordinate at vertex {v} was accepted");
        let err = err.unwrap_or_default();
        assert_located(&err, path, &[&format!("vertex {v}")])?;
        prop_assert!(err.contains("non-finite"), "{err}");
    }

    #[test]
    fn faces_referring_to_missing_vertices_name_the_face(
        which in 0usize..2,
        binary: bool,
        pick in 0.0f64..1.0,
        corner in 0usize..3,
        beyond in 0u32..1000,
    ) {
        let mut m = meshes()[which].clone();
        let f = ((m.faces.len() - 1) as f64 * pick) as usize;
        let nv = m.positions.len() as u32;
        m.faces[f][corner] = nv + beyond;
        let path = Path::new("missing.ply");
        let err = read_err(&ply::to_bytes(&m, format_of(binary)), path);
        prop_assert!(err.is_some(), "face {f} referring to vertex {} was accepted", nv + beyond);
        let err = err.unwrap_or_default();
        assert_located(&err, path, &[&format!("face {f}")])?;
        prop_assert!(err.contains(&format!("vertex {}", nv + beyond)), "{err}");
    }

    #[test]
    fn non_manifold_meshes_are_rejected_naming_file_and_element(
        which in 0usize..2,
        binary: bool,
        defect in 0usize..5,
        pick in 0.0f64..1.0,
        seq in 0u64..u64::MAX,
    ) {
        let mut m = meshes()[which].clone();
        let f = ((m.faces.len() - 1) as f64 * pick) as usize;
        match defect {
            // A duplicated face: three directed edges used twice.
            0 => {
                let d = m.faces[f];
                m.faces.push(d);
            }
            // A flipped face: inconsistent orientation.
            1 => m.faces[f].swap(0, 1),
            // A missing face: a hole.
            2 => {
                m.faces.remove(f);
            }
            // Two vertices of a face merged into one: a degenerate face.
            3 => m.faces[f][1] = m.faces[f][0],
            // An extra triangle on three new vertices: a second component (a vertex or edge
            // with no opposite face).
            _ => {
                let nv = m.positions.len() as u32;
                m.positions.extend([[2.0, 0.0, 0.0], [3.0, 0.0, 0.0], [2.0, 1.0, 0.0]]);
                m.faces.push([nv, nv + 1, nv + 2]);
            }
        }
        let path = scratch().join(format!("nonmanifold-{seq}.ply"));
        std::fs::write(&path, ply::to_bytes(&m, format_of(binary))).expect("write");
        let err = rest_mesh(&MeshInput::File(path.clone()), &ApertureSpec::None)
            .err()
            .map(|e| e.to_string());
        let _ = std::fs::remove_file(&path);
        prop_assert!(err.is_some(), "defect {defect} at face {f} was accepted");
        assert_located(&err.unwrap_or_default(), &path, &["face ", "vertex ", "edge "])?;
    }

    #[test]
    fn corrupted_ply_bytes_never_panic(which in 0usize..2, binary: bool, edits in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 1..8)) {
        let mut bytes = ply::to_bytes(&meshes()[which], format_of(binary));
        for (at, b) in edits {
            let i = ((bytes.len() - 1) as f64 * at) as usize;
            bytes[i] = b;
        }
        let path = Path::new("corrupt.ply");
        if let Some(err) = read_err(&bytes, path) {
            prop_assert!(!err.contains('\n'), "multi-line error: {err:?}");
            prop_assert!(err.contains("corrupt.ply"), "{err}");
        }
    }
}

// --------------------------------------------------------------------------------------------
// Scene files
// --------------------------------------------------------------------------------------------

const FOLD_SCENE: &str = r#"name = "t"
description = "a valid scene"

[mesh]
r2 = 20.0
seed = 1

[quick]
r2 = 10.0
dv = "0:0.1:0.05"

[defaults]
n = 3
dv = "0:0.2:0.05"

[[run]]
name = "a"
gamma = 1000
f = 0.1

[[run]]
name = "b"
gamma = 7000
f = 0.01
psi = 2
"#;

const STABILITY_SCENE: &str = r#"name = "s"

[mesh]
r2 = 20.0

[quick]
r2 = 10.0
cases = ["a"]

[defaults]
gamma = 7000
f = 0.01

[[case]]
name = "a"
dv = "0:0.1:0.05"

[buckling]
r2 = 30.0
gamma = [1000, 3000]
"#;

const PHASE_SCENE: &str = r#"name = "p"

[mesh]
r2 = 20.0

[phase]
n = 3
dv = 0.1
dv_step = 0.05

[grid]
f = [0.01, 0.1]
gamma = [1000]

[branch]
overshoot = 0.05
jitter_span = 0.05
symmetric_from = 0.05
"#;

/// Which reader: 0 fold scene, 1 stability scene, 2 phase scene.
fn read_scene(kind: usize, path: &Path) -> Option<String> {
    match kind {
        0 => pollen::scene::Scene::read(path)
            .err()
            .map(|e| e.to_string()),
        1 => pollen::stability::StabilityScene::read(path)
            .err()
            .map(|e| e.to_string()),
        _ => pollen::phase::PhaseScene::read(path)
            .err()
            .map(|e| e.to_string()),
    }
}

fn scene_text(kind: usize) -> &'static str {
    [FOLD_SCENE, STABILITY_SCENE, PHASE_SCENE][kind]
}

fn write_scene(text: &str, tag: &str) -> PathBuf {
    let p = scratch().join(format!("{tag}.toml"));
    std::fs::write(&p, text).expect("write scene");
    p
}

#[test]
fn the_base_scenes_are_valid() {
    for kind in 0..3 {
        let p = write_scene(scene_text(kind), &format!("base{kind}"));
        assert_eq!(read_scene(kind, &p), None, "scene kind {kind}");
    }
    // And so are the committed ones.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipeline");
    assert_eq!(read_scene(1, &root.join("stability.toml")), None);
    assert_eq!(read_scene(0, &root.join("tricolpate.toml")), None);
    assert_eq!(read_scene(0, &root.join("convergence.toml")), None);
    assert_eq!(read_scene(0, &root.join("convergence_lbfgs.toml")), None);
    assert_eq!(read_scene(2, &root.join("phase_n3.toml")), None);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn unknown_scene_keys_are_named_with_their_line(
        kind in 0usize..3,
        pick in 0.0f64..1.0,
        key in "[a-z][a-z_]{2,12}",
        seq in 0u64..u64::MAX,
    ) {
        let known = [
            "name", "description", "mesh", "r2", "seed", "quick", "dv", "defaults", "n", "run",
            "gamma", "f", "psi", "case", "cases", "buckling", "phase", "dv_step", "grid",
            "branch", "overshoot", "jitter_span", "symmetric_from", "area", "save", "save_last",
            "backward", "jitter", "solver", "kkt_tol", "vol_tol", "seed_shape", "contact",
            "to_min_volume", "what", "min_step", "max_dv", "squeeze", "expect", "coarse", "fine",
            "buckling_r2", "buckling_gamma", "jitter_seeds", "symmetric", "energy_tol",
            "min_volume",
        ];
        prop_assume!(!known.contains(&key.as_str()));
        let text = scene_text(kind);
        // Insert `key = 1` after a random line that ends a key-value pair or opens a table.
        let lines: Vec<&str> = text.lines().collect();
        let slots: Vec<usize> = lines
            .iter()
            .enumerate()
            .filter(|(_, l)| l.contains('=') || l.starts_with('['))
            .map(|(i, _)| i)
            .collect();
        let at = slots[((slots.len() - 1) as f64 * pick) as usize];
        let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        out.insert(at + 1, format!("{key} = 1"));
        let path = write_scene(&(out.join("\n") + "\n"), &format!("unknown-{seq}"));
        let err = read_scene(kind, &path);
        let _ = std::fs::remove_file(&path);
        prop_assert!(err.is_some(), "unknown key {key} at line {} accepted", at + 2);
        let err = err.unwrap_or_default();
        assert_located(&err, &path, &[&format!("line {}", at + 2)])?;
        prop_assert!(err.contains(&key), "{err}");
    }

}

/// Every impossible parameter of [`BAD`] (all of them, not a sample) is refused with one line
/// naming the file and the parameter.
#[test]
fn impossible_parameters_are_named() {
    for (k, (kind, from, to, name)) in BAD.iter().enumerate() {
        let text = scene_text(*kind);
        assert!(text.contains(from), "{from} not in scene {kind}");
        let path = write_scene(&text.replacen(from, to, 1), &format!("bad-{k}"));
        let err = read_scene(*kind, &path);
        let _ = std::fs::remove_file(&path);
        let err = err.unwrap_or_else(|| panic!("{to:?} was accepted"));
        assert!(!err.contains('\n'), "multi-line error: {err:?}");
        assert!(err.contains(&path.display().to_string()), "{err}");
        assert!(
            err.contains(name),
            "{to:?}: error does not name {name:?}: {err}"
        );
    }
}

/// (scene kind, text to replace, impossible replacement, what the error must name).
const BAD: &[(usize, &str, &str, &str)] = &[
    (0, "gamma = 1000", "gamma = 0", "gamma"),
    (0, "gamma = 1000", "gamma = -5", "gamma"),
    (0, "gamma = 1000", "gamma = nan", "gamma"),
    (0, "gamma = 1000", "gamma = inf", "gamma"),
    (0, "f = 0.1", "f = 0", "f = 0"),
    (0, "f = 0.1", "f = 1.5", "f = 1.5"),
    (0, "f = 0.1", "f = nan", "f = NaN"),
    (0, "n = 3", "n = 13", "n = 13"),
    (0, "psi = 2", "psi = -1", "run 'b'"),
    (0, "psi = 2", "psi = \"round\"", "run 'b'"),
    (
        0,
        "dv = \"0:0.2:0.05\"",
        "dv = \"0:1.2:0.05\"",
        "Delta V/V0",
    ),
    (0, "dv = \"0:0.2:0.05\"", "dv = \"0.2,0.1\"", "increase"),
    (0, "dv = \"0:0.2:0.05\"", "dv = \"0:x:0.05\"", "bad number"),
    (0, "r2 = 20.0", "r2 = 1.0", "r2"),
    (0, "r2 = 20.0", "r2 = nan", "r2"),
    (0, "f = 0.1", "f = 0.1\nkkt_tol = 0", "kkt_tol"),
    (0, "f = 0.1", "f = 0.1\nkkt_tol = nan", "kkt_tol"),
    (0, "f = 0.1", "f = 0.1\nvol_tol = -1e-10", "vol_tol"),
    (0, "f = 0.1", "f = 0.1\njitter = 2", "jitter"),
    (
        0,
        "f = 0.1",
        "f = 0.1\nsolver = \"magic\"",
        "unknown solver",
    ),
    (
        0,
        "f = 0.1",
        "f = 0.1\ncontact = false\nto_min_volume = true",
        "to_min_volume",
    ),
    (0, "f = 0.1", "f = 0.1\narea = 1.5", "run 'a'"),
    (0, "name = \"b\"", "name = \"a\"", "two runs"),
    (0, "gamma = 1000", "gamma = \"big\"", "line "),
    (1, "gamma = 7000", "gamma = -1", "gamma"),
    (1, "f = 0.01", "f = 2", "f = 2"),
    (1, "dv = \"0:0.1:0.05\"", "dv = \"0:0.1:-1\"", "step > 0"),
    (1, "gamma = [1000, 3000]", "gamma = [1000]", "at least two"),
    (
        1,
        "gamma = [1000, 3000]",
        "gamma = [1, 3000]",
        "buckling.gamma",
    ),
    (1, "r2 = 30.0", "r2 = 0.5", "buckling.r2"),
    (1, "cases = [\"a\"]", "cases = [\"zz\"]", "zz"),
    (
        1,
        "dv = \"0:0.1:0.05\"",
        "dv = \"0:0.1:0.05\"\nsqueeze = 9",
        "squeeze",
    ),
    (2, "dv = 0.1", "dv = 0.12", "dv_step"),
    (2, "dv = 0.1", "dv = 0.1\nkkt_tol = 0", "kkt_tol"),
    (2, "f = [0.01, 0.1]", "f = [0.01, 0.01]", "repeats"),
    (2, "gamma = [1000]", "gamma = [-1000]", "gamma"),
    (2, "r2 = 20.0", "r2 = 3", "r2"),
];
