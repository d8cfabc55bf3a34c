//! The run directory of a `fold` run, the file set other tools read (DESIGN.md):
//! `run.json` (every parameter, provenance, mesh statistics, wall time, unconverged steps),
//! `rest.ply`, `pathway.csv` (one row per solved volume) and `shapes/<direction>_<dv>.ply`.
//!
//! The directory is written under a temporary name and renamed when complete, so an interrupted
//! run never leaves a directory that looks finished. Numbers are written with round-trip f64
//! precision. No NaN reaches a file: a non-finite value is an error.

use crate::aperture::{ApertureSpec, LabelReport};
use crate::error::{Error, Result};
use crate::mesh::{ply, Mesh, MeshStats};
use crate::model::{Material, Model};
use crate::pathway::{dv_label, Pathway, PathwayOptions};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Git revision of the running binary (with "-dirty" if built from a modified tree).
pub const GIT_REV: &str = env!("POLLEN_GIT_REV");

/// How the rest mesh was obtained.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum MeshSource {
    /// Built by `mesh::sphere::build`.
    Sphere { r2: f64, seed: u64 },
    /// Read from a file.
    File { path: PathBuf },
}

/// Contents of run.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunInfo {
    pub pollen_version: String,
    pub git_revision: String,
    pub apertures: ApertureSpec,
    pub material: Material,
    pub r0: f64,
    pub v0: f64,
    pub eps_ex: f64,
    pub rho_ex: f64,
    pub mesh: MeshSource,
    pub mesh_stats: MeshStats,
    pub labels: LabelReport,
    pub pathway: PathwayOptions,
    pub seed_shape: Option<PathBuf>,
    pub wall_seconds: f64,
    /// Steps that did not converge, as "direction dv stop" strings (empty if all converged).
    pub unconverged: Vec<String>,
    pub all_converged: bool,
}

/// One row of pathway.csv.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Row {
    pub direction: String,
    pub dv: f64,
    pub energy: f64,
    pub e_stretch: f64,
    pub e_bend: f64,
    pub vol_err: f64,
    pub kkt: f64,
    pub converged: bool,
    pub iterations: usize,
    pub seconds: f64,
    pub eq_size: f64,
    pub z_size: f64,
    pub elongation: f64,
    pub mu: f64,
    pub penalty: f64,
    pub evaluations: usize,
    pub factorizations: usize,
    pub cg_iterations: usize,
    pub stop: String,
    pub on_pathway: bool,
    pub hysteresis: f64,
    pub time_factor: f64,
    pub time_solve: f64,
    pub time_gradient: f64,
}

/// Axis-aligned bounding-box sizes (u_x, u_y, u_z) of a flat shape (SI: fixed axes).
pub fn bbox(x: &[f64]) -> [f64; 3] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in x.chunks(3) {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]]
}

/// Rows of pathway.csv for a computed pathway (`shapes[i]` = positions of step i).
pub fn rows(model: &Model, path: &Pathway, shapes: &[Vec<f64>]) -> Vec<Row> {
    path.steps
        .iter()
        .zip(shapes)
        .map(|(s, x)| {
            let [ux, uy, uz] = bbox(x);
            let r = &s.report;
            Row {
                direction: s.direction.name().into(),
                dv: s.dv,
                energy: r.energy.total(),
                e_stretch: r.energy.stretch,
                e_bend: r.energy.bend,
                vol_err: r.vol_err,
                kkt: r.kkt,
                converged: r.converged,
                iterations: r.iterations,
                seconds: r.seconds,
                eq_size: (ux + uy) / (4.0 * model.r0),
                z_size: uz / (2.0 * model.r0),
                elongation: 2.0 * uz / (ux + uy),
                mu: r.mu,
                penalty: r.penalty,
                evaluations: r.evaluations,
                factorizations: r.factorizations,
                cg_iterations: r.cg_iterations,
                stop: format!("{:?}", r.stop).to_lowercase(),
                on_pathway: s.on_pathway,
                hysteresis: s.hysteresis,
                time_factor: r.time_factor,
                time_solve: r.time_solve,
                time_gradient: r.time_gradient,
            }
        })
        .collect()
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::io(path, e)
}

/// Write a CSV of serializable rows, refusing non-finite numbers.
pub fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).map_err(|e| Error::io(path, std::io::Error::other(e)))?;
    for r in rows {
        let v = serde_json::to_value(r)
            .map_err(|e| Error::Numerical(format!("{}: {e}", path.display())))?;
        if has_non_finite(&v) {
            return Err(Error::Numerical(format!(
                "{}: refusing to write a NaN or infinite value",
                path.display()
            )));
        }
        w.serialize(r)
            .map_err(|e| Error::io(path, std::io::Error::other(e)))?;
    }
    w.flush().map_err(io(path))
}

/// serde_json turns NaN into null: detect that (and real nulls in numeric slots) before writing.
fn has_non_finite(v: &serde_json::Value) -> bool {
    match v {
        serde_json::Value::Null => true,
        serde_json::Value::Array(a) => a.iter().any(has_non_finite),
        serde_json::Value::Object(o) => o.values().any(has_non_finite),
        _ => false,
    }
}

/// Write a JSON file (pretty, full precision).
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let s = serde_json::to_string_pretty(value)
        .map_err(|e| Error::Numerical(format!("{}: {e}", path.display())))?;
    std::fs::write(path, s + "\n").map_err(io(path))
}

/// Everything a run directory holds.
pub struct RunOutput<'a> {
    pub info: &'a RunInfo,
    pub rest: &'a Mesh,
    pub model: &'a Model,
    pub path: &'a Pathway,
}

/// Write the run directory `dir` atomically (temporary sibling, then rename).
pub fn write(dir: &Path, out: &RunOutput) -> Result<()> {
    let parent = dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(io(parent))?;
    let name = dir
        .file_name()
        .ok_or_else(|| Error::param("out", dir.display(), "not a directory name"))?
        .to_string_lossy()
        .to_string();
    let tmp = parent.join(format!(".{name}.partial-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(tmp.join("shapes")).map_err(io(&tmp))?;
    ply::write(
        &tmp.join("rest.ply"),
        out.rest,
        ply::PlyFormat::BinaryLittleEndian,
    )?;
    let shapes = &out.path.all_shapes;
    write_csv(&tmp.join("pathway.csv"), &rows(out.model, out.path, shapes))?;
    for (d, dv, x) in &out.path.shapes {
        let mut m = out.rest.clone();
        m.set_flat(x);
        ply::write(
            &tmp.join("shapes")
                .join(format!("{}_{}.ply", d.name(), dv_label(*dv))),
            &m,
            ply::PlyFormat::BinaryLittleEndian,
        )?;
    }
    write_json(&tmp.join("run.json"), out.info)?;
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(io(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io(dir))
}
