//! Committed run directories for the figure snapshot tests (`tests/fixtures/<scene>/<run>`).
//!
//! They are the pipeline's own quick-mode runs of the scenes, on a coarser mesh
//! ((R0/a)^2 = 20 instead of the quick 60, every run's size scaled alike) and saving only the
//! shapes the figures draw, and they keep only what the figures read (`run.json`,
//! `pathway.csv`, `rest.ply`, `shapes/*.ply`): about 0.6 MB for all SI figures. Why committed
//! and not folded in the test: the snapshots then test the drawing, not the solver (another
//! solver or contact change would otherwise rewrite every figure snapshot), and the tests read
//! files instead of spending tens of seconds solving. Beside the convergence runs,
//! `convergence/convergence.csv` is their mesh-convergence table ([`crate::convergence`]), the
//! input of the s-mesh-error snapshot. Regenerate them after a change to the
//! run-directory format with `make fixtures` (about 20 s), then review the snapshot diffs.

use crate::error::Result;
use crate::scene::Scene;
use std::path::{Path, PathBuf};

/// (R0/a)^2 of the fixtures' scene mesh (the quick mode's 60 scaled down).
pub const FIXTURE_R2: f64 = 20.0;

/// The fixture runs: (scene file, run name, shapes to save; `None`: the scene's own list).
pub const FIXTURE_RUNS: [(&str, &str, Option<&[f64]>); 12] = [
    ("tricolpate", "g10000_f0.01", Some(&[0.15, 0.35])),
    ("tricolpate", "g7000_f0.01", Some(&[0.05, 0.15, 0.25, 0.35])),
    ("area", "a0.25", None),
    ("area", "a0.41", None),
    ("aperture_shape", "psi_inf", None),
    ("aperture_shape", "psi4", None),
    ("aperture_shape", "psi2", None),
    ("aperture_shape", "psi1", None),
    ("convergence", "r422.3", None),
    ("convergence", "r532.3", None),
    ("convergence", "r592.4", None),
    ("convergence", "r1044.6", None),
];

/// The repository's `tests/fixtures`.
pub fn fixtures_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

/// The fixture run directory of `scene`/`run`.
pub fn fixture(scene: &str, run: &str) -> PathBuf {
    fixtures_root().join(scene).join(run)
}

/// Fold every fixture run into `root/<scene>/<run>` and strip what the figures do not read.
pub fn regenerate(root: &Path) -> Result<()> {
    let pipeline = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pipeline");
    for (scene_name, run_name, save) in FIXTURE_RUNS {
        let path = pipeline.join(format!("{scene_name}.toml"));
        let scene = Scene::read(&path)?;
        let runs = scene.resolve(&path, true, root)?;
        let quick_r2 = scene.quick.r2.unwrap_or(scene.mesh.r2);
        let Some((_, mut spec)) = runs.into_iter().find(|(n, _)| n == run_name) else {
            return Err(crate::error::Error::Mismatch(format!(
                "{}: no run named {run_name}",
                path.display()
            )));
        };
        if let crate::study::MeshInput::Sphere { r2, .. } = &mut spec.mesh {
            *r2 *= FIXTURE_R2 / quick_r2;
        }
        if let Some(save) = save {
            spec.pathway.save = save.to_vec();
        }
        crate::study::fold(&spec, |_, _, _| {})?;
        strip(&spec.out)?;
    }
    // The convergence table of the convergence fixture runs (the s-mesh-error snapshot's input).
    let stage = root.join("convergence");
    let (rows, _) = crate::convergence::read_table(&crate::convergence::mesh_dirs(&stage)?)?;
    let csv = stage.join("convergence.csv");
    crate::rundir::write_atomic(&csv, &crate::convergence::csv_bytes(&csv, &rows)?)?;
    Ok(())
}

/// Remove every file of a run directory but run.json, pathway.csv, rest.ply and shapes/*.ply.
fn strip(dir: &Path) -> Result<()> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |e| crate::error::Error::io(p, e)
    };
    for entry in std::fs::read_dir(dir).map_err(io(dir))? {
        let path = entry.map_err(io(dir))?.path();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if path.is_dir() {
            if name == "shapes" {
                for e in std::fs::read_dir(&path).map_err(io(&path))? {
                    let p = e.map_err(io(&path))?.path();
                    if p.extension().is_none_or(|x| x != "ply") {
                        std::fs::remove_file(&p).map_err(io(&p))?;
                    }
                }
            } else {
                std::fs::remove_dir_all(&path).map_err(io(&path))?;
            }
        } else if !matches!(name.as_str(), "run.json" | "pathway.csv" | "rest.ply") {
            std::fs::remove_file(&path).map_err(io(&path))?;
        }
    }
    Ok(())
}

/// Runs of at least this many consecutive polygon/polyline/rect elements are collapsed in
/// snapshots.
const COMPACT_RUN: usize = 20;

/// The SVG with every run of [`COMPACT_RUN`] or more consecutive `<polygon`/`<polyline`/`<rect`
/// lines (the faces and seams of a shaded mesh, the 1-pixel steps of a colour bar: thousands
/// of them) replaced by one comment
/// holding their count and FNV-1a hash: a snapshot then stays small and its diff readable
/// (text, axes, curves and markers are kept line by line), while any change in a mesh drawing
/// still changes the hash.
pub(crate) fn compact_svg(svg: &str) -> String {
    let mut out = String::with_capacity(svg.len() / 8);
    let mut run: Vec<&str> = Vec::new();
    let flush = |run: &mut Vec<&str>, out: &mut String| {
        if run.len() >= COMPACT_RUN {
            let joined = run.join("\n");
            out.push_str(&format!(
                "<!-- {} polygons/polylines/rects, fnv1a64 {:016x} -->\n",
                run.len(),
                super::figure::fnv1a64(joined.as_bytes())
            ));
        } else {
            for l in run.iter() {
                out.push_str(l);
                out.push('\n');
            }
        }
        run.clear();
    };
    for line in svg.lines() {
        if ["<polygon", "<polyline", "<rect"]
            .iter()
            .any(|p| line.starts_with(p))
        {
            run.push(line);
        } else {
            flush(&mut run, &mut out);
            out.push_str(line);
            out.push('\n');
        }
    }
    flush(&mut run, &mut out);
    out
}

/// Check a figure drawn from fixtures and snapshot its SVG and summary: the SVG is the same
/// when drawn twice, names no fixture path, and the snapshots are `<name>_svg` (the SVG
/// through [`compact_svg`]) and `<name>_summary` (numbers rounded to 6 significant digits).
/// Returns the full SVG.
pub(crate) fn snapshot<F: super::figure::Draw, S: serde::Serialize>(
    name: &str,
    fig: &F,
    size: (u32, u32),
    summary: &S,
) -> String {
    use super::pathway_figs::tests::{maybe_write, summary_text};
    maybe_write(name, size, fig);
    let svg = super::figure::render_svg(fig, size).expect("svg");
    assert_eq!(
        svg,
        super::figure::render_svg(fig, size).expect("svg"),
        "{name}: deterministic"
    );
    assert!(!svg.contains("fixtures"), "{name}: no paths in the picture");
    insta::assert_snapshot!(format!("{name}_svg"), compact_svg(&svg));
    insta::assert_snapshot!(format!("{name}_summary"), summary_text(summary));
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `make fixtures`: rewrite tests/fixtures from the scenes (then review the snapshots).
    #[test]
    #[ignore = "rewrites the committed fixtures; run by `make fixtures`"]
    fn regenerate_fixtures() {
        let t = std::time::Instant::now();
        regenerate(&fixtures_root()).expect("fixtures");
        eprintln!("fixtures in {:.1} s", t.elapsed().as_secs_f64());
    }

    #[test]
    fn long_runs_of_polygons_are_collapsed_and_hashed() {
        let poly = |k: usize| format!("<polygon points=\"{k},0 1,1 0,1 \"/>");
        let mut svg = String::from("<svg>\n<text>a</text>\n");
        for k in 0..COMPACT_RUN {
            svg.push_str(&poly(k));
            svg.push('\n');
        }
        svg.push_str("<polyline points=\"0,0 1,1\"/>\n</svg>\n");
        let c = compact_svg(&svg);
        // The run of polygons went into one comment; the trailing polyline joined the run.
        assert_eq!(c.lines().count(), 4, "{c}");
        assert!(
            c.contains("<text>a</text>") && c.contains(&format!("{} polygons", COMPACT_RUN + 1))
        );
        // A changed face changes the hash; a short run is kept as it is.
        let other = compact_svg(&svg.replace(&poly(3), &poly(99)));
        assert_ne!(c, other);
        let short = "<svg>\n<polygon a/>\n<polygon b/>\n</svg>\n";
        assert_eq!(compact_svg(short), short);
    }

    #[test]
    fn every_fixture_run_is_present() {
        for (scene, run, _) in FIXTURE_RUNS {
            let d = fixture(scene, run);
            for f in ["run.json", "pathway.csv", "rest.ply"] {
                assert!(
                    d.join(f).is_file(),
                    "{} is missing: run `make fixtures`",
                    d.join(f).display()
                );
            }
        }
    }
}
