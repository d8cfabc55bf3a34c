//! The run directory of a `fold` run, the file set other tools read (DESIGN.md):
//! `run.json` (every parameter, provenance, mesh statistics, wall time, unconverged steps, the
//! symmetry-breaking volume), `rest.ply` and its descriptors `rest.json`, `pathway.csv` (one row
//! per solved volume, with shape descriptors), `shapes/<direction>_<dv>.ply` with their
//! descriptors `shapes/<direction>_<dv>.json`, and `analysis.csv` (one row of flat descriptors
//! per saved shape, the rest shape first). [`crate::analyze`] computes the descriptors and
//! recomputes them for an existing directory. [`crate::vtk`] adds `shapes/*.vtp`, `rest.vtp`
//! and `pathway.pvd` for ParaView (`pollen export-vtk` rewrites them).
//!
//! The directory is written under a temporary name and renamed when complete, so an interrupted
//! run never leaves a directory that looks finished; single files are written to a temporary
//! sibling and renamed ([`write_atomic`]). Numbers are written with round-trip f64 precision. No
//! NaN reaches a file: a non-finite value is an error.

use crate::analysis::{EdgeKind, Regime};
use crate::analyze::{RunAnalysis, ShapeAnalysis};
use crate::aperture::{ApertureSpec, LabelReport};
use crate::error::{Error, Result};
use crate::mesh::{ply, Mesh, MeshStats};
use crate::model::{Material, Model};
use crate::pathway::{
    dv_label, ContactSummary, Direction, MinVolumeReport, Pathway, PathwayOptions,
};
use serde::{Deserialize, Serialize, Serializer};
use std::path::{Path, PathBuf};

/// Git revision of the running binary (with "-dirty" if built from a modified tree).
pub const GIT_REV: &str = env!("POLLEN_GIT_REV");

/// How the rest mesh was obtained.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum MeshSource {
    /// Built by `mesh::sphere::build` (or `build_symmetric` with a k-fold `symmetry`).
    Sphere {
        r2: f64,
        seed: u64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        symmetry: Option<u32>,
    },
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
    /// First Delta V/V0 of the forward sweep where the C_n measure leaves its noise floor
    /// ([`crate::analysis::symmetry_breaking`] with the floor [`RunInfo::symmetry_floor`]);
    /// null if the sweep stays C_n symmetric (or for a directory written before the analysis).
    #[serde(default)]
    pub symmetry_breaking_dv: Option<f64>,
    /// The noise floor of the symmetry measures used for `symmetry_breaking_dv` and the regimes,
    /// R0 units (see [`crate::analyze::noise_floor`]).
    #[serde(default)]
    pub symmetry_floor: Option<f64>,
    /// The noise floor inherited from the seed shape's run ([`crate::analyze::seed_floor`]),
    /// R0 units: `symmetry_floor` is at least this. Null for a fold from the rest shape, or a
    /// seed shape without an analysis beside it (then the rest shape's floor is used).
    #[serde(default)]
    pub seed_symmetry_floor: Option<f64>,
}

/// Results of a fold that run.json holds next to the [`RunInfo`] keys (the two are written
/// flattened into one object; each reads its own keys back and ignores the other's). Every
/// field is null in a directory written before it existed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunResults {
    /// Self-contact over the pathway (null without contact).
    #[serde(default)]
    pub contact: Option<ContactSummary>,
    /// The minimum-volume search (`fold --to-min-volume`; null otherwise).
    #[serde(default)]
    pub min_volume: Option<MinVolumeReport>,
    /// First forward Delta V/V0 at which the analysis finds every aperture closed
    /// ([`crate::analysis::Closure::all_closed`]); null if it never does.
    #[serde(default)]
    pub closure_dv: Option<f64>,
}

/// run.json: [`RunInfo`] and [`RunResults`] as one object.
#[derive(Serialize)]
struct RunJson<'a> {
    #[serde(flatten)]
    info: &'a RunInfo,
    #[serde(flatten)]
    results: &'a RunResults,
}

/// Read the [`RunResults`] keys of a run.json.
pub fn read_results(path: &Path) -> Result<RunResults> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| {
        Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()),
        )
    })
}

/// One row of pathway.csv.
///
/// The columns up to `hysteresis` are the solver's; the descriptor columns after them
/// (`regime` ... `min_gap_a`, see [`crate::analyze`]) are the shape analysis of the step. A
/// descriptor column is empty where there is no value (a directory written before the analysis
/// existed, or `min_gap_a` when no aperture has rim vertices in the equatorial band).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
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
    /// Self-contact energy E_c/rho_ex at the solution (not part of `energy`, which is elastic:
    /// the minimized objective is `energy + e_contact`); 0 without contact.
    #[serde(default)]
    pub e_contact: f64,
    /// Pairs of non-adjacent elements within the barrier range at the solution.
    #[serde(default)]
    pub contact_pairs: usize,
    /// Smallest distance of such a pair over a (empty if there is none).
    #[serde(default, serialize_with = "empty_if_none")]
    pub contact_min_distance_a: Option<f64>,
    /// Seconds in the contact term (part of `seconds`; Newton only).
    #[serde(default)]
    pub time_contact: f64,
    /// Trial steps shortened by the collision check.
    #[serde(default)]
    pub safe_step_cuts: usize,
    /// Verlet-list rebuilds and swept-box collision checks of the contact term (its work).
    #[serde(default)]
    pub contact_rebuilds: usize,
    #[serde(default)]
    pub contact_swept_checks: usize,
    /// Area-barrier energy E_b/rho_ex at the solution ([`crate::model::barrier`]; not part of
    /// `energy`, which stays elastic: the minimized objective is `energy + e_barrier +
    /// e_contact`). 0 unless a face has shrunk below the barrier's threshold.
    #[serde(default)]
    pub e_barrier: f64,
    /// Faces inside the area barrier's range at the solution (0 = the barrier does not act and
    /// the shape is a minimum of the paper's Eq. 1 alone, contact aside).
    #[serde(default)]
    pub barrier_faces: usize,
    /// Smallest face area over its rest area at the solution.
    #[serde(default, serialize_with = "empty_if_none")]
    pub area_ratio_min: Option<f64>,
    /// Folding regime ([`crate::analysis::classify`]): closed, open or asymmetric.
    #[serde(default, serialize_with = "empty_if_none")]
    pub regime: Option<Regime>,
    /// Total equatorial aperture length over its hydrated value R0 phi_ap (paper Fig. 5c).
    #[serde(default, serialize_with = "empty_if_none")]
    pub aperture_length: Option<f64>,
    /// Smallest edge strain (l - l0)/l0, where it sits (aperture/exine/mixed) and whether its
    /// rest midpoint is within [`crate::analysis::POLE_CAP_DEG`] of a pole.
    #[serde(default, serialize_with = "empty_if_none")]
    pub strain_min: Option<f64>,
    #[serde(default, serialize_with = "empty_if_none")]
    pub strain_min_kind: Option<EdgeKind>,
    #[serde(default, serialize_with = "empty_if_none")]
    pub strain_min_near_pole: Option<bool>,
    /// Largest edge strain, where it sits, near a pole.
    #[serde(default, serialize_with = "empty_if_none")]
    pub strain_max: Option<f64>,
    #[serde(default, serialize_with = "empty_if_none")]
    pub strain_max_kind: Option<EdgeKind>,
    #[serde(default, serialize_with = "empty_if_none")]
    pub strain_max_near_pole: Option<bool>,
    /// Extremes of the vertex mean curvature H R0.
    #[serde(default, serialize_with = "empty_if_none")]
    pub h_min: Option<f64>,
    #[serde(default, serialize_with = "empty_if_none")]
    pub h_max: Option<f64>,
    /// C_n and mirror symmetry measures (R0 units, 0 = symmetric).
    #[serde(default, serialize_with = "empty_if_none")]
    pub cn: Option<f64>,
    #[serde(default, serialize_with = "empty_if_none")]
    pub mirror: Option<f64>,
    /// Fraction of the interior exine area that is concave (the classifier's "exine deformed").
    #[serde(default, serialize_with = "empty_if_none")]
    pub exine_concave_fraction: Option<f64>,
    /// Number of closed apertures.
    #[serde(default, serialize_with = "empty_if_none")]
    pub n_closed: Option<usize>,
    /// Smallest rim-to-rim gap over the apertures, in mean edge lengths a.
    #[serde(default, serialize_with = "empty_if_none")]
    pub min_gap_a: Option<f64>,
    /// Pairs of faces sharing no vertex that intersect (exact test,
    /// [`crate::contact::self_intersections`]): 0 for a physical shape.
    #[serde(default, serialize_with = "empty_if_none")]
    pub intersections: Option<usize>,
    /// Those of `intersections` whose faces are one ring apart (inside the neighbourhood the
    /// contact term excludes, [`crate::analysis::Descriptors::intersections_one_ring`]).
    #[serde(default, serialize_with = "empty_if_none")]
    pub intersections_one_ring: Option<usize>,
}

/// CSV form of an optional value: the value, or an empty field.
fn empty_if_none<T: Serialize, S: Serializer>(
    v: &Option<T>,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    match v {
        Some(x) => x.serialize(s),
        None => s.serialize_str(""),
    }
}

impl Row {
    /// Set the descriptor columns from the analysis of this row's shape.
    pub fn set_descriptors(&mut self, a: &ShapeAnalysis) {
        let d = &a.descriptors;
        // The sizes of the shape in the rest frame (the analysis turns the shape into it), in
        // place of those of the solver's raw positions, which may carry a rigid rotation.
        self.eq_size = d.bbox.eq_size;
        self.z_size = d.bbox.z_size;
        self.elongation = d.bbox.elongation;
        self.regime = Some(a.classification.regime);
        self.aperture_length = Some(d.section.aperture_length_scaled);
        self.strain_min = Some(d.strain.min.strain);
        self.strain_min_kind = Some(d.strain.min.kind);
        self.strain_min_near_pole = Some(d.strain.min.near_pole);
        self.strain_max = Some(d.strain.max.strain);
        self.strain_max_kind = Some(d.strain.max.kind);
        self.strain_max_near_pole = Some(d.strain.max.near_pole);
        self.h_min = Some(d.curvature.min);
        self.h_max = Some(d.curvature.max);
        self.cn = Some(d.symmetry.cn);
        self.mirror = Some(d.symmetry.mirror);
        self.exine_concave_fraction = Some(d.curvature.exine_concave_fraction);
        self.n_closed = Some(d.closure.n_closed);
        self.min_gap_a = d
            .closure
            .apertures
            .iter()
            .filter_map(|c| c.min_gap_a)
            .reduce(f64::min);
        self.intersections = Some(d.intersections);
        self.intersections_one_ring = Some(d.intersections_one_ring);
    }

    /// The row's direction and target volume match (within 1e-9, the pathway's save rule).
    pub fn is(&self, direction: Direction, dv: f64) -> bool {
        self.direction == direction.name() && (self.dv - dv).abs() < 1e-9
    }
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

/// Rows of pathway.csv for a computed pathway (`shapes[i]` = positions of step i), without the
/// descriptor columns (set them with [`Row::set_descriptors`], which also replaces the sizes
/// read here off the raw positions by those in the rest frame).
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
                energy: r.energy.elastic(),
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
                e_contact: r.e_contact,
                contact_pairs: r.contact_pairs,
                contact_min_distance_a: s.contact_min_distance_a,
                time_contact: r.time_contact,
                safe_step_cuts: r.safe_step_cuts,
                contact_rebuilds: r.contact_rebuilds,
                contact_swept_checks: r.contact_swept_checks,
                e_barrier: r.energy.barrier,
                barrier_faces: model.barrier_active_faces(x),
                area_ratio_min: Some(model.min_area_ratio(x).0),
                regime: None,
                aperture_length: None,
                strain_min: None,
                strain_min_kind: None,
                strain_min_near_pole: None,
                strain_max: None,
                strain_max_kind: None,
                strain_max_near_pole: None,
                h_min: None,
                h_max: None,
                cn: None,
                mirror: None,
                exine_concave_fraction: None,
                n_closed: None,
                min_gap_a: None,
                intersections: None,
                intersections_one_ring: None,
            }
        })
        .collect()
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::io(path, e)
}

/// The bytes of a CSV of serializable rows (header from the field names), refusing non-finite
/// numbers. `path` only names the file in errors.
pub fn csv_bytes<T: Serialize>(path: &Path, rows: &[T]) -> Result<Vec<u8>> {
    csv_bytes_nullable(path, rows, &[])
}

/// [`csv_bytes`] where the columns named in `nullable` are optional (written empty when
/// absent); a NaN or infinity anywhere is still refused.
pub fn csv_bytes_nullable<T: Serialize>(
    path: &Path,
    rows: &[T],
    nullable: &[&str],
) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        let v = serde_json::to_value(r)
            .map_err(|e| Error::Numerical(format!("{}: {e}", path.display())))?;
        let bad = if nullable.is_empty() {
            has_non_finite(&v).then(String::new)
        } else {
            unexpected_null(&v, nullable)
        };
        if let Some(at) = bad {
            return Err(Error::Numerical(format!(
                "{}: refusing to write a NaN or infinite value{}",
                path.display(),
                if at.is_empty() {
                    String::new()
                } else {
                    format!(" ({at})")
                }
            )));
        }
        w.serialize(r)
            .map_err(|e| Error::io(path, std::io::Error::other(e)))?;
    }
    w.into_inner()
        .map_err(|e| Error::io(path, std::io::Error::other(e.to_string())))
}

/// Write a CSV of serializable rows atomically, refusing non-finite numbers.
pub fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    write_atomic(path, &csv_bytes(path, rows)?)
}

/// The bytes of a CSV with an explicit header and string records, refusing a field that reads
/// as a non-finite number (`NaN`, `inf`) and records whose length differs from the header's.
pub fn records_bytes(path: &Path, header: &[String], records: &[Vec<String>]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| Error::io(path, std::io::Error::other(e));
    w.write_record(header).map_err(err)?;
    for r in records {
        if r.len() != header.len() {
            return Err(Error::Mismatch(format!(
                "{}: a record has {} fields, the header {}",
                path.display(),
                r.len(),
                header.len()
            )));
        }
        if let Some((k, v)) = header
            .iter()
            .zip(r)
            .find(|(_, v)| v.parse::<f64>().is_ok_and(|x| !x.is_finite()))
        {
            return Err(Error::Numerical(format!(
                "{}: refusing to write the non-finite value {v} in column {k}",
                path.display()
            )));
        }
        w.write_record(r).map_err(err)?;
    }
    w.into_inner()
        .map_err(|e| Error::io(path, std::io::Error::other(e.to_string())))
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

/// The first null in `v` whose nearest object key is not in `nullable`, as a dotted path.
/// serde_json writes NaN and infinities as null, so outside the optional fields a null is a
/// non-finite number.
pub fn unexpected_null(v: &serde_json::Value, nullable: &[&str]) -> Option<String> {
    fn walk(v: &serde_json::Value, key: &str, at: &str, nullable: &[&str]) -> Option<String> {
        match v {
            serde_json::Value::Null if !nullable.contains(&key) => Some(at.to_string()),
            serde_json::Value::Array(a) => a
                .iter()
                .enumerate()
                .find_map(|(i, x)| walk(x, key, &format!("{at}[{i}]"), nullable)),
            serde_json::Value::Object(o) => o.iter().find_map(|(k, x)| {
                let p = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                walk(x, k, &p, nullable)
            }),
            _ => None,
        }
    }
    walk(v, "", "", nullable)
}

/// The bytes of a JSON file (pretty, full precision, final newline).
pub fn json_bytes<T: Serialize>(path: &Path, value: &T) -> Result<Vec<u8>> {
    let s = serde_json::to_string_pretty(value)
        .map_err(|e| Error::Numerical(format!("{}: {e}", path.display())))?;
    Ok((s + "\n").into_bytes())
}

/// The bytes of a JSON file, refusing a null outside the fields named in `nullable` (a NaN or
/// an infinity, see [`unexpected_null`]).
pub fn json_bytes_finite<T: Serialize>(
    path: &Path,
    value: &T,
    nullable: &[&str],
) -> Result<Vec<u8>> {
    let v = serde_json::to_value(value)
        .map_err(|e| Error::Numerical(format!("{}: {e}", path.display())))?;
    if let Some(at) = unexpected_null(&v, nullable) {
        return Err(Error::Numerical(format!(
            "{}: refusing to write a NaN or infinite value at {at}",
            path.display()
        )));
    }
    json_bytes(path, &v)
}

/// Write `value` as the JSON file `path` atomically, creating its directory first, refusing a
/// null outside the fields named in `nullable` ([`json_bytes_finite`]). For records that are
/// written as work finishes (checkpoints), whose directory may not exist yet.
pub fn write_json_finite<T: Serialize>(path: &Path, value: &T, nullable: &[&str]) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    write_atomic(path, &json_bytes_finite(path, value, nullable)?)
}

/// A JSON record read back, or None if it is missing or does not parse as a whole `T`. For
/// checkpoints, where an unreadable record only means that the work it saved is done again.
pub fn read_json_record<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    serde_json::from_slice(&std::fs::read(path).ok()?).ok()
}

/// Remove the directory `d` and everything in it; a directory that is not there is fine.
pub fn remove_dir_if_present(d: &Path) -> Result<()> {
    match std::fs::remove_dir_all(d) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(Error::io(d, e)),
    }
}

/// Write a JSON file atomically (pretty, full precision).
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    write_atomic(path, &json_bytes(path, value)?)
}

/// Set top-level keys of a JSON object to the given JSON texts, changing nothing else.
///
/// On a file in this crate's pretty form (`{`, one `  "key": value` line per top-level key,
/// `}`), the line of an existing scalar key is rewritten and a missing key is appended, so every
/// other byte is kept (rewriting a parsed file could move numbers by an ulp: serde_json's
/// default float parser is not exactly round-trip). Other layouts are parsed and rewritten in
/// the pretty form. Errors if the text is not a JSON object or a value is not valid JSON.
pub fn patch_json_fields(
    text: &str,
    fields: &[(&str, String)],
) -> std::result::Result<String, String> {
    for (k, v) in fields {
        serde_json::from_str::<serde_json::Value>(v).map_err(|e| format!("value of {k}: {e}"))?;
    }
    if let Some(s) = patch_pretty(text, fields) {
        if serde_json::from_str::<serde_json::Value>(&s).is_ok() {
            return Ok(s);
        }
    }
    let mut v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let o = v.as_object_mut().ok_or("not a JSON object")?;
    for (k, val) in fields {
        o.insert(
            k.to_string(),
            serde_json::from_str(val).map_err(|e| e.to_string())?,
        );
    }
    serde_json::to_string_pretty(&v)
        .map(|s| s + "\n")
        .map_err(|e| e.to_string())
}

/// [`patch_json_fields`] on the pretty form; None if the text is not in it.
fn patch_pretty(text: &str, fields: &[(&str, String)]) -> Option<String> {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    if lines.first().map(String::as_str) != Some("{") {
        return None;
    }
    for (k, v) in fields {
        let prefix = format!("  \"{k}\": ");
        if let Some(i) = lines.iter().position(|l| l.starts_with(&prefix)) {
            let rest = lines[i][prefix.len()..].trim_end_matches(',');
            if rest.starts_with('{') || rest.starts_with('[') {
                return None;
            }
            let comma = if lines[i].ends_with(',') { "," } else { "" };
            lines[i] = format!("{prefix}{v}{comma}");
        } else {
            let last = lines.iter().rposition(|l| !l.trim().is_empty())?;
            if last == 0 || lines[last] != "}" {
                return None;
            }
            let prev = last - 1;
            if lines[prev] != "{" && !lines[prev].ends_with(',') {
                lines[prev].push(',');
            }
            lines.insert(last, format!("{prefix}{v}"));
        }
    }
    Some(lines.join("\n") + "\n")
}

/// The temporary sibling a file is written to before the rename.
fn temp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Write `bytes` to a temporary sibling of `path`, flush it to disk and rename it over `path`:
/// a reader (or a crash) sees the old file or the new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = stage(path, bytes)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// Write and sync the temporary sibling of `path`; returns its name.
fn stage(path: &Path, bytes: &[u8]) -> Result<PathBuf> {
    use std::io::Write;
    let tmp = temp_sibling(path);
    let result = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(&tmp, e));
    }
    Ok(tmp)
}

/// Replace several files: every new content is first written to a temporary sibling, and only
/// when all of them are on disk are they renamed over the originals. A failure before the
/// renames leaves every original untouched (and removes the temporaries); each rename is atomic.
pub fn write_all_atomic(files: &[(PathBuf, Vec<u8>)]) -> Result<()> {
    let mut staged: Vec<(PathBuf, &Path)> = Vec::with_capacity(files.len());
    for (path, bytes) in files {
        match stage(path, bytes) {
            Ok(tmp) => staged.push((tmp, path)),
            Err(e) => {
                for (tmp, _) in &staged {
                    let _ = std::fs::remove_file(tmp);
                }
                return Err(e);
            }
        }
    }
    for (i, (tmp, path)) in staged.iter().enumerate() {
        if let Err(e) = std::fs::rename(tmp, path) {
            for (t, _) in &staged[i..] {
                let _ = std::fs::remove_file(t);
            }
            return Err(Error::io(*path, e));
        }
    }
    Ok(())
}

/// Keys of run.json that may be null (absent values); a null elsewhere would be a NaN.
const RUN_JSON_NULLABLE: &[&str] = &[
    "seed_shape",
    "symmetry_breaking_dv",
    "symmetry_floor",
    "seed_symmetry_floor",
    "contact",
    "to_min_volume",
    "area_barrier",
    "min_volume",
    "closure_dv",
    "first_contact_dv",
    "min_distance_a",
    "rest_clearance_a",
    "path",
];

/// File name stem of a saved shape: `<direction>_<dv>`.
pub fn shape_stem(direction: Direction, dv: f64) -> String {
    format!("{}_{}", direction.name(), dv_label(dv))
}

/// Everything a run directory holds.
pub struct RunOutput<'a> {
    pub info: &'a RunInfo,
    pub results: &'a RunResults,
    pub rest: &'a Mesh,
    pub model: &'a Model,
    pub path: &'a Pathway,
    /// Descriptors of the rest shape and of every step ([`crate::analyze::analyze_pathway`]).
    pub analysis: &'a RunAnalysis,
}

/// The analysis files of a run directory `dir` (paths inside `dir`, contents): `rest.json`,
/// `shapes/<stem>.json` for every saved shape (`saved` = the analyses of the saved steps, in
/// pathway order) and `analysis.csv`.
pub fn analysis_files(
    dir: &Path,
    rest: &ShapeAnalysis,
    saved: &[&ShapeAnalysis],
) -> Result<Vec<(PathBuf, Vec<u8>)>> {
    let mut files = Vec::with_capacity(saved.len() + 2);
    let p = dir.join("rest.json");
    files.push((p.clone(), rest.json_bytes(&p)?));
    for a in saved {
        let p = dir.join("shapes").join(format!("{}.json", a.shape));
        files.push((p.clone(), a.json_bytes(&p)?));
    }
    let p = dir.join("analysis.csv");
    let all: Vec<&ShapeAnalysis> = std::iter::once(rest).chain(saved.iter().copied()).collect();
    files.push((p.clone(), crate::analyze::analysis_csv_bytes(&p, &all)?));
    Ok(files)
}

/// Remove the temporary directories `.<name>.partial-<pid>` that earlier runs writing `name`
/// under `parent` left behind when they were killed, so a re-run after a failure starts clean.
pub fn remove_partials(parent: &Path, name: &str) -> Result<()> {
    let prefix = format!(".{name}.partial-");
    let entries = match std::fs::read_dir(parent) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(Error::io(parent, e)),
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name();
        let Some(rest) = file_name.to_str().and_then(|n| n.strip_prefix(&prefix)) else {
            continue;
        };
        if !rest.is_empty() && rest.bytes().all(|b| b.is_ascii_digit()) {
            let p = entry.path();
            std::fs::remove_dir_all(&p).map_err(io(&p))?;
        }
    }
    Ok(())
}

/// Write the run directory `dir` atomically (temporary sibling, then rename). Temporary
/// directories of earlier, interrupted writes of the same directory are removed first.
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
    remove_partials(parent, &name)?;
    std::fs::create_dir_all(tmp.join("shapes")).map_err(io(&tmp))?;
    ply::write(
        &tmp.join("rest.ply"),
        out.rest,
        ply::PlyFormat::BinaryLittleEndian,
    )?;
    let steps = &out.analysis.steps;
    if steps.len() != out.path.steps.len() {
        return Err(Error::Mismatch(format!(
            "{} analysed shapes for {} pathway steps",
            steps.len(),
            out.path.steps.len()
        )));
    }
    let mut rows = rows(out.model, out.path, &out.path.all_shapes);
    for (r, a) in rows.iter_mut().zip(steps) {
        r.set_descriptors(a);
    }
    write_csv(&tmp.join("pathway.csv"), &rows)?;
    let mut saved = Vec::with_capacity(out.path.shapes.len());
    for (d, dv, x) in &out.path.shapes {
        let mut m = out.rest.clone();
        m.set_flat(x);
        let stem = shape_stem(*d, *dv);
        ply::write(
            &tmp.join("shapes").join(format!("{stem}.ply")),
            &m,
            ply::PlyFormat::BinaryLittleEndian,
        )?;
        let a = steps
            .iter()
            .find(|a| a.shape == stem)
            .ok_or_else(|| Error::Mismatch(format!("saved shape {stem} is not a pathway step")))?;
        saved.push(a);
    }
    for (p, bytes) in analysis_files(&tmp, &out.analysis.rest, &saved)? {
        write_atomic(&p, &bytes)?;
    }
    let run_json = tmp.join("run.json");
    write_atomic(
        &run_json,
        &json_bytes_finite(
            &run_json,
            &RunJson {
                info: out.info,
                results: out.results,
            },
            RUN_JSON_NULLABLE,
        )?,
    )?;
    // ParaView files (shapes/*.vtp, rest.vtp, pathway.pvd), from the files just written.
    crate::vtk::export_dir(&tmp)?;
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(io(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io(dir))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_fields_are_patched_in_place() {
        let text = "{\n  \"a\": 0.1,\n  \"b\": {\n    \"c\": null\n  },\n  \"d\": null\n}\n";
        let fields = [
            ("d", "0.30000000000000004".to_string()),
            ("e", "null".to_string()),
        ];
        let out = patch_json_fields(text, &fields).unwrap();
        assert_eq!(
            out,
            "{\n  \"a\": 0.1,\n  \"b\": {\n    \"c\": null\n  },\n  \"d\": 0.30000000000000004,\n  \"e\": null\n}\n"
        );
        // Unchanged values give the same text back.
        assert_eq!(
            patch_json_fields(&out, &[("a", "0.1".into())]).unwrap(),
            out
        );
        // A nested value is not a line to patch: the file is rewritten instead.
        let v: serde_json::Value =
            serde_json::from_str(&patch_json_fields(&out, &[("b", "1".into())]).unwrap()).unwrap();
        assert_eq!(v["b"], 1);
        // Other layouts are rewritten; non-objects and bad values are refused.
        let v: serde_json::Value =
            serde_json::from_str(&patch_json_fields("{\"a\":1}", &fields).unwrap()).unwrap();
        assert_eq!((v["a"].as_i64(), v["e"].is_null()), (Some(1), true));
        assert!(patch_json_fields("[1]", &fields).is_err());
        assert!(patch_json_fields(text, &[("a", "nan".into())]).is_err());
    }

    #[test]
    fn nulls_outside_optional_fields_are_found() {
        let v = serde_json::json!({"x": {"min_gap_a": null, "y": [1.0, null]}});
        assert_eq!(
            unexpected_null(&v, &["min_gap_a"]).as_deref(),
            Some("x.y[1]")
        );
        assert_eq!(unexpected_null(&v, &["min_gap_a", "y"]), None);
    }
}
