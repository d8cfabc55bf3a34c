//! Shape analysis of folding pathways and run directories: the glue between [`crate::analysis`]
//! (descriptors of one shape, the regime classifier) and the run directory ([`crate::rundir`]).
//!
//! # What a run directory gets
//! - `pathway.csv`: after the solver's columns, the descriptor columns of every solved step
//!   ([`crate::rundir::Row`]): `regime` (closed/open/asymmetric, [`analysis::classify`]),
//!   `aperture_length` (total equatorial aperture length over R0 phi_ap), `strain_min`,
//!   `strain_min_kind` (aperture/exine/mixed), `strain_min_near_pole`, the same three for
//!   `strain_max`, `h_min`, `h_max` (mean curvature times R0), `cn`, `mirror` (symmetry measures,
//!   R0 units), `exine_concave_fraction`, `n_closed`, `min_gap_a` (smallest rim-to-rim gap over
//!   the apertures, in mean edge lengths; empty if no aperture has rim vertices in the band).
//! - `rest.json` and `shapes/<direction>_<dv>.json`: one [`ShapeAnalysis`] per saved shape (the
//!   [`Descriptors`] without per-element arrays, flattened, plus the shape's name, the noise
//!   floor and the [`Classification`]).
//! - `analysis.csv`: one row per analysed shape (the rest shape first, then the saved shapes in
//!   pathway order): `shape,direction,dv,regime` and the flat form
//!   [`Descriptors::csv_header`] / [`Descriptors::csv_record`].
//! - `run.json`: `symmetry_breaking_dv` and `symmetry_floor`.
//!
//! # Noise floor
//! The symmetry measures of an irregular mesh are never 0. [`noise_floor`] is the level passed to
//! [`analysis::classify`] and [`analysis::symmetry_breaking`]: the largest C_n measure of the rest
//! shape and of the early (Delta V/V0 <= [`FLOOR_DV_MAX`]), converged, nearly symmetric forward
//! steps. One floor per run, recorded in run.json (`symmetry_floor`) and in every shape JSON.
//! A fold seeded from a saved shape has no early steps; it inherits the floor of the seed's run
//! ([`seed_floor`], recorded as `seed_symmetry_floor` in run.json) as the base instead.
//!
//! # Re-analysis
//! [`analyze_dir`] (`pollen analyze DIR`) recomputes every descriptor from the files of an
//! existing run directory without solving anything: the rest shape and the saved shapes get new
//! JSON files and `analysis.csv`; in `pathway.csv` the descriptor columns of the rows that have a
//! saved shape are recomputed, and ROWS WITHOUT A SAVED SHAPE KEEP THEIR VALUES (their shapes are
//! not on disk). `symmetry_breaking_dv` is recomputed from the `cn` column when every forward row
//! has one. A corrupt or incomplete directory is refused before anything is written, and every
//! file is replaced atomically ([`rundir::write_all_atomic`]).

use crate::analysis::{self, Analyzer, ApertureLayout, Classification, Descriptors, Regime};
use crate::aperture::ApertureSpec;
use crate::error::{Error, Result};
use crate::mesh::{ply, Mesh, Topology};
use crate::pathway::{Direction, Pathway};
use crate::rundir::{self, Row, RunInfo};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Fields of a [`ShapeAnalysis`] JSON that may legitimately be null (absent values); a null
/// anywhere else would be a NaN or an infinity and is refused.
const NULLABLE: &[&str] = &[
    "aperture_min",
    "aperture_max",
    "exine_min",
    "exine_max",
    "mixed_min",
    "mixed_max",
    "min_gap_a",
    "opening_a",
    "closest",
    "aperture",
];

/// Upper end of the early part of a pathway whose shapes set the noise floor ([`noise_floor`]).
///
/// Reason: the SI seeds its C_3-symmetric branches "at a small value of Delta V/V0 (typically
/// Delta V/V0 ~ 0.1)" (SI, mesh convergence), and the paper's symmetry-breaking transitions sit
/// at Delta V/V0 ~ 0.25 (Fig. 5: 0.253 for gamma = 7000, f = 0.1), well after it. On our meshes
/// (gamma = 7000, (R0/a)^2 = 165, steps of 0.025) the C_3 measure of the folds up to 0.1 is
/// 3e-3 to 1.6e-2 R0 for f = 0.01 and 0.1, 17-85x the rest floor: with the rest floor alone the
/// "breaking" is the first folded step (Delta V/V0 = 0.006), with this window it is 0.249 for
/// f = 0.1 (paper: 0.253) and 0.254 for f = 0.01.
pub const FLOOR_DV_MAX: f64 = 0.1;

/// The aperture layout the analysis uses for a run's apertures.
///
/// - Colpi and pores (the SI formula): n apertures of equatorial width
///   `phi_c = 2 pi (A_ap/A0)/n` (exact layout).
/// - No apertures: one formal "aperture" spanning the whole equator (n = 1, phi_c = 2 pi). The
///   mesh has no aperture labels, so the aperture length is 0, no aperture can close
///   (`n_closed` = 0, `min_gap_a` empty) and the C_1 measure is 0: the regime follows from the
///   mirror measure and the exine curvature.
/// - Caps: approximate. n = number of caps, phi_c = equatorial span / n (or the area-based width
///   if no cap meets the equator), at most 2 pi/n; the analysis assigns aperture identity by
///   equal azimuth sectors, which matches caps only when they are evenly spaced in azimuth.
pub fn layout(spec: &ApertureSpec) -> Result<ApertureLayout> {
    match spec {
        ApertureSpec::None => ApertureLayout::new(1, 2.0 * PI),
        ApertureSpec::Colpi { n, area, .. } => ApertureLayout::colpi(*n, *area),
        ApertureSpec::Caps { .. } => {
            let g = spec.build()?;
            let n = g.count().max(1);
            let alpha = 2.0 * PI / n as f64;
            let span = g.equatorial_span();
            let phi_c = if span > 0.0 {
                span / n as f64
            } else {
                2.0 * PI * g.area_fraction() / n as f64
            };
            ApertureLayout::new(n, phi_c.min(alpha))
        }
    }
}

/// The noise floor of the symmetry measures for a run (R0 units): the largest C_n measure among
/// the rest shape (`rest_cn`) and the forward steps with Delta V/V0 <= [`FLOOR_DV_MAX`] that
/// converged and are nearly symmetric (`cn` <= [`analysis::CN_NEARLY_SYMMETRIC`]). `steps` are
/// `(direction, dv, converged, cn)`; non-finite values are skipped. [`analysis::classify`] and
/// [`analysis::symmetry_breaking`] raise the floor to at least [`analysis::MIN_NOISE_FLOOR`].
///
/// Choice: [`analysis::symmetry_breaking`] documents that the rest shape's `cn` is the lowest
/// possible floor and that symmetric FOLDED shapes score higher ("the cn of the symmetric
/// branch, or the largest cn over the early part of the pathway, is the safer choice"); with the
/// rest floor, real pathways "break" at their first folded step (see [`FLOOR_DV_MAX`]). The
/// early steps are taken as the symmetric branch; a step already above the classifier's
/// absolute tolerance ([`analysis::CN_NEARLY_SYMMETRIC`]) is not symmetric by the classifier's own
/// criterion and is left out, so a shell that buckles asymmetrically before [`FLOOR_DV_MAX`]
/// keeps a low floor and its breaking is still found. Unconverged steps are left out (their shape
/// is not an equilibrium). Without early steps (a sweep starting beyond [`FLOOR_DV_MAX`]) the
/// floor is the rest floor. The floor depends only on the rest shape and the `cn` column of
/// pathway.csv, so `pollen analyze` recomputes it.
pub fn noise_floor(
    rest_cn: f64,
    steps: impl IntoIterator<Item = (Direction, f64, bool, f64)>,
) -> f64 {
    let early = steps
        .into_iter()
        .filter(|&(d, dv, converged, cn)| {
            d == Direction::Forward
                && converged
                && dv <= FLOOR_DV_MAX + 1e-9
                && cn.is_finite()
                && cn <= analysis::CN_NEARLY_SYMMETRIC
        })
        .map(|p| p.3)
        .fold(f64::NEG_INFINITY, f64::max);
    let rest = if rest_cn.is_finite() { rest_cn } else { 0.0 };
    rest.max(early)
}

/// The base of a run's noise floor: the rest shape's C_n measure, raised to the floor of the
/// run the seed shape came from (if the fold was seeded and that floor is known).
fn with_seed_floor(rest_cn: f64, seed_floor: Option<f64>) -> f64 {
    match seed_floor {
        Some(s) if s.is_finite() => rest_cn.max(s),
        _ => rest_cn,
    }
}

/// The noise floor a fold seeded from the shape file `shape` inherits: the `noise_floor` of the
/// shape JSON written beside it (`<stem>.json`, as every run directory's `shapes/` holds), or
/// `None` if there is no such file or it has no finite floor. Not an error: a seed shape from
/// elsewhere (a hand-made PLY) is allowed, and its fold falls back to the rest floor, as
/// run.json then records (`seed_symmetry_floor: null`).
///
/// Reason: the floor is set by a run's early forward steps ([`noise_floor`]), and a seeded fold
/// (e.g. continued from Delta V/V0 = 0.35) has none; with the rest floor alone (8e-5 R0 at
/// (R0/a)^2 = 592.4, against ~8e-3 R0 for the folds up to 0.1) every seeded step classifies as
/// asymmetric. The seed's run measured the floor of this very pathway, so it is the right one.
pub fn seed_floor(shape: &Path) -> Option<f64> {
    let bytes = std::fs::read(shape.with_extension("json")).ok()?;
    let v: serde_json::Value = serde_json::from_slice(&bytes).ok()?;
    v.get("noise_floor")?.as_f64().filter(|f| f.is_finite())
}

/// First forward Delta V/V0 where the C_n measure leaves the noise floor: `(direction, dv, cn)`
/// triples in pathway order, backward steps ignored ([`analysis::symmetry_breaking`]).
pub fn symmetry_breaking_dv(
    points: impl IntoIterator<Item = (Direction, f64, f64)>,
    floor: f64,
) -> Option<f64> {
    let (dv, cn): (Vec<f64>, Vec<f64>) = points
        .into_iter()
        .filter(|p| p.0 == Direction::Forward)
        .map(|p| (p.1, p.2))
        .unzip();
    analysis::symmetry_breaking(&dv, &cn, floor)
}

/// The analysis of one shape: what a per-shape JSON file holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapeAnalysis {
    /// `rest` or the file stem `<direction>_<dv>` of the shape.
    pub shape: String,
    /// `rest`, `forward` or `backward`.
    pub direction: String,
    /// Target Delta V/V0 of the step (0 for the rest shape; the achieved value is
    /// `dv_over_v0`).
    pub dv: f64,
    /// Noise floor passed to the classifier (R0 units, [`noise_floor`]).
    pub noise_floor: f64,
    /// Regime and the criteria behind it.
    pub classification: Classification,
    /// All scalar descriptors ([`Descriptors::drop_per_element_data`] applied).
    #[serde(flatten)]
    pub descriptors: Descriptors,
}

impl ShapeAnalysis {
    /// A classified shape: `descriptors` (per-element data are dropped) with the regime for
    /// the noise floor `floor`.
    pub fn new(
        shape: String,
        direction: &str,
        dv: f64,
        mut descriptors: Descriptors,
        floor: f64,
    ) -> ShapeAnalysis {
        descriptors.drop_per_element_data();
        ShapeAnalysis {
            classification: analysis::classify_explained(&descriptors, floor),
            shape,
            direction: direction.to_string(),
            dv,
            noise_floor: floor,
            descriptors,
        }
    }

    /// The regime.
    pub fn regime(&self) -> Regime {
        self.classification.regime
    }

    /// The JSON file contents, refusing a NaN or infinity (`path` names the file in errors).
    pub fn json_bytes(&self, path: &Path) -> Result<Vec<u8>> {
        rundir::json_bytes_finite(path, self, NULLABLE)
    }
}

/// Descriptors of the shape with flat vertex positions `x` (3 per vertex); `shape` names it in
/// errors. Per-element data are dropped.
pub fn describe(an: &Analyzer, shape: &str, x: &[f64]) -> Result<Descriptors> {
    if x.len() % 3 != 0 {
        return Err(Error::Mismatch(format!(
            "{shape}: {} coordinates is not 3 per vertex",
            x.len()
        )));
    }
    let p: Vec<[f64; 3]> = x.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let mut d = an.describe(&p).map_err(|e| match e {
        Error::Mismatch(s) => Error::Mismatch(format!("{shape}: {s}")),
        Error::Numerical(s) => Error::Numerical(format!("{shape}: {s}")),
        e => e,
    })?;
    d.drop_per_element_data();
    Ok(d)
}

/// analysis.csv: `shape,direction,dv,regime` and the flat descriptors, one row per shape.
pub fn analysis_csv_bytes(path: &Path, shapes: &[&ShapeAnalysis]) -> Result<Vec<u8>> {
    let mut header: Vec<String> = ["shape", "direction", "dv", "regime"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let flat_header = shapes
        .first()
        .map(|s| s.descriptors.csv_header())
        .unwrap_or_default();
    header.extend(flat_header.iter().cloned());
    let mut records = Vec::with_capacity(shapes.len());
    for s in shapes {
        if s.descriptors.csv_header() != flat_header {
            return Err(Error::Mismatch(format!(
                "{}: shape {} has other descriptor columns than {}",
                path.display(),
                s.shape,
                shapes.first().map(|f| f.shape.as_str()).unwrap_or("")
            )));
        }
        let mut r = vec![
            s.shape.clone(),
            s.direction.clone(),
            format!("{}", s.dv),
            s.regime().as_str().to_string(),
        ];
        r.extend(s.descriptors.csv_record());
        records.push(r);
    }
    rundir::records_bytes(path, &header, &records)
}

/// Descriptors of the rest shape and of every step of a pathway.
#[derive(Clone, Debug, PartialEq)]
pub struct RunAnalysis {
    /// [`noise_floor`] of the run (R0 units).
    pub noise_floor: f64,
    pub rest: ShapeAnalysis,
    /// One per pathway step, in the order of `Pathway::steps`.
    pub steps: Vec<ShapeAnalysis>,
    /// [`symmetry_breaking_dv`] over the forward steps.
    pub symmetry_breaking_dv: Option<f64>,
}

/// Analyse a computed pathway: the rest shape, then every step (`Pathway::all_shapes`, in
/// parallel over steps). `seed_floor` is the noise floor of the run a seed shape came from
/// ([`seed_floor`]; `None` for a fold from the rest shape): it raises the floor, because a fold
/// started past [`FLOOR_DV_MAX`] has no early steps of its own to set it.
pub fn analyze_pathway(
    rest: &Mesh,
    topo: &Topology,
    apertures: &ApertureSpec,
    path: &Pathway,
    seed_floor: Option<f64>,
) -> Result<RunAnalysis> {
    if path.all_shapes.len() != path.steps.len() {
        return Err(Error::Mismatch(format!(
            "the pathway kept {} shapes for {} steps (run it with keep_all)",
            path.all_shapes.len(),
            path.steps.len()
        )));
    }
    let an = Analyzer::new(rest, topo, layout(apertures)?)?;
    let rest_d = describe(&an, "rest shape", rest.flat())?;
    let described: Vec<Descriptors> = path
        .steps
        .par_iter()
        .zip(&path.all_shapes)
        .map(|(s, x)| describe(&an, &rundir::shape_stem(s.direction, s.dv), x))
        .collect::<Result<_>>()?;
    let floor = noise_floor(
        with_seed_floor(rest_d.symmetry.cn, seed_floor),
        path.steps
            .iter()
            .zip(&described)
            .map(|(s, d)| (s.direction, s.dv, s.report.converged, d.symmetry.cn)),
    );
    check_floor(floor)?;
    let symmetry_breaking_dv = symmetry_breaking_dv(
        path.steps
            .iter()
            .zip(&described)
            .map(|(s, d)| (s.direction, s.dv, d.symmetry.cn)),
        floor,
    );
    let steps = path
        .steps
        .iter()
        .zip(described)
        .map(|(s, d)| {
            ShapeAnalysis::new(
                rundir::shape_stem(s.direction, s.dv),
                s.direction.name(),
                s.dv,
                d,
                floor,
            )
        })
        .collect();
    Ok(RunAnalysis {
        noise_floor: floor,
        rest: rest_analysis(rest_d, floor),
        steps,
        symmetry_breaking_dv,
    })
}

/// A finite floor, or an error (it goes into run.json).
fn check_floor(floor: f64) -> Result<()> {
    if floor.is_finite() {
        Ok(())
    } else {
        Err(Error::Numerical(format!(
            "non-finite symmetry noise floor {floor}"
        )))
    }
}

/// The rest shape's analysis.
fn rest_analysis(d: Descriptors, floor: f64) -> ShapeAnalysis {
    ShapeAnalysis::new("rest".into(), "rest", 0.0, d, floor)
}

/// What [`analyze_dir`] did.
#[derive(Clone, Debug, Serialize)]
pub struct AnalyzeReport {
    pub dir: PathBuf,
    /// (shape, regime) of the rest shape and every saved shape.
    pub shapes: Vec<(String, Regime)>,
    /// pathway.csv rows whose descriptor columns were recomputed.
    pub rows_updated: usize,
    pub rows: usize,
    pub symmetry_floor: f64,
    pub symmetry_breaking_dv: Option<f64>,
    /// Whether run.json was rewritten (its symmetry fields changed).
    pub run_json_updated: bool,
    pub files_written: usize,
    pub seconds: f64,
}

impl AnalyzeReport {
    /// A few human-readable lines.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{}: {} shapes analysed, {}/{} pathway rows updated, {} files written ({:.2} s)\n",
            self.dir.display(),
            self.shapes.len(),
            self.rows_updated,
            self.rows,
            self.files_written,
            self.seconds
        );
        for (name, r) in &self.shapes {
            s += &format!("  {name}: {r}\n");
        }
        s += &match self.symmetry_breaking_dv {
            Some(v) => format!(
                "symmetry breaking at dv = {v} (floor {:.3e} R0)",
                self.symmetry_floor
            ),
            None => format!(
                "no symmetry breaking (floor {:.3e} R0)",
                self.symmetry_floor
            ),
        };
        s
    }
}

/// An error about a file of a run directory that is missing, unreadable or malformed.
fn bad_file(path: &Path, kind: std::io::ErrorKind, reason: impl std::fmt::Display) -> Error {
    Error::io(path, std::io::Error::new(kind, reason.to_string()))
}

/// Read a file of the run directory, naming a missing one as such.
fn read_required(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            bad_file(
                path,
                e.kind(),
                "missing: not a complete run directory (run `pollen fold` again)",
            )
        } else {
            Error::io(path, e)
        }
    })
}

/// Parse `<direction>_<dv>` (a shape file stem).
fn parse_stem(stem: &str) -> Option<(Direction, f64)> {
    let (d, v) = stem.split_once('_')?;
    let d = match d {
        "forward" => Direction::Forward,
        "backward" => Direction::Backward,
        _ => return None,
    };
    let v: f64 = v.parse().ok()?;
    v.is_finite().then_some((d, v))
}

/// A saved shape found on disk.
struct SavedShape {
    stem: String,
    direction: Direction,
    dv: f64,
    row: usize,
    mesh: Mesh,
}

/// Recompute every descriptor of the run directory `dir` from its files, without solving (see
/// the module doc). Refuses, with a one-line error naming the problem and before writing
/// anything: a missing or unparsable `run.json`, `rest.ply` or `pathway.csv`; a rest mesh that
/// is not a closed labelled mesh or disagrees with run.json's mesh statistics; a shape whose
/// vertex count or faces differ from the rest mesh's, whose name is not `<direction>_<dv>.ply`
/// or that has no pathway.csv row; a row of a saved volume (run.json `pathway.save`) whose shape
/// file is missing.
pub fn analyze_dir(dir: &Path) -> Result<AnalyzeReport> {
    let start = Instant::now();
    if !dir.is_dir() {
        return Err(bad_file(
            dir,
            std::io::ErrorKind::NotFound,
            "not a run directory",
        ));
    }
    // run.json
    let info_path = dir.join("run.json");
    let info_bytes = read_required(&info_path)?;
    let info: RunInfo = serde_json::from_slice(&info_bytes).map_err(|e| {
        bad_file(
            &info_path,
            std::io::ErrorKind::InvalidData,
            format!("not a valid run.json: {e}"),
        )
    })?;

    // rest.ply
    let rest_path = dir.join("rest.ply");
    let rest = ply::read_bytes(&read_required(&rest_path)?, &rest_path)?;
    let in_rest = |e: Error| match e {
        Error::Mesh(s) => Error::Mesh(format!("{}: {s}", rest_path.display())),
        e => e,
    };
    rest.check_finite().map_err(in_rest)?;
    let topo = Topology::new(&rest).map_err(in_rest)?;
    let (nv, nf) = (rest.n_vertices(), rest.faces.len());
    if nv != info.mesh_stats.vertices || nf != info.mesh_stats.faces {
        return Err(Error::Mismatch(format!(
            "{} has {nv} vertices and {nf} faces, run.json records {} and {}",
            rest_path.display(),
            info.mesh_stats.vertices,
            info.mesh_stats.faces
        )));
    }
    if rest.vertex_region.len() != nv || rest.face_region.len() != nf {
        return Err(Error::Mesh(format!(
            "{}: no region labels (fold writes vertex and face regions)",
            rest_path.display()
        )));
    }

    // pathway.csv
    let csv_path = dir.join("pathway.csv");
    let mut rows = read_pathway_rows(&csv_path)?;
    if rows.is_empty() {
        return Err(bad_file(
            &csv_path,
            std::io::ErrorKind::InvalidData,
            "no rows",
        ));
    }

    // shapes/
    let shapes_dir = dir.join("shapes");
    let mut saved: Vec<SavedShape> = Vec::new();
    let entries = match std::fs::read_dir(&shapes_dir) {
        Ok(rd) => rd
            .collect::<std::io::Result<Vec<_>>>()
            .map_err(|e| Error::io(&shapes_dir, e))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(Error::io(&shapes_dir, e)),
    };
    let mut names: Vec<String> = entries
        .iter()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| !n.starts_with('.') && n.ends_with(".ply"))
        .collect();
    names.sort();
    for name in names {
        let path = shapes_dir.join(&name);
        let stem = name.trim_end_matches(".ply").to_string();
        let (direction, dv) = parse_stem(&stem).ok_or_else(|| {
            bad_file(
                &path,
                std::io::ErrorKind::InvalidData,
                "not named <direction>_<dv>.ply",
            )
        })?;
        let row = rows
            .iter()
            .position(|r| r.is(direction, dv))
            .ok_or_else(|| {
                bad_file(
                    &path,
                    std::io::ErrorKind::InvalidData,
                    "no pathway.csv row for this shape",
                )
            })?;
        let mesh = ply::read(&path)?;
        if mesh.n_vertices() != nv || mesh.faces != rest.faces {
            return Err(Error::Mismatch(format!(
                "{} has {} vertices and {} faces, {} has {nv} and {nf}{}",
                path.display(),
                mesh.n_vertices(),
                mesh.faces.len(),
                rest_path.display(),
                if mesh.n_vertices() == nv && mesh.faces.len() == nf {
                    " but other faces"
                } else {
                    ""
                }
            )));
        }
        saved.push(SavedShape {
            stem,
            direction,
            dv,
            row,
            mesh,
        });
    }
    for r in &rows {
        let is_saved = info.pathway.save.iter().any(|s| (s - r.dv).abs() < 1e-9);
        if is_saved && !saved.iter().any(|s| rows_match(r, s)) {
            let stem = format!("{}_{}", r.direction, crate::pathway::dv_label(r.dv));
            return Err(bad_file(
                &shapes_dir.join(format!("{stem}.ply")),
                std::io::ErrorKind::NotFound,
                format!(
                    "missing: run.json saves dv = {} and pathway.csv has the row",
                    r.dv
                ),
            ));
        }
    }
    saved.sort_by_key(|s| s.row);

    // Descriptors, then the floor (rest shape and early forward rows), then the regimes.
    let an = Analyzer::new(&rest, &topo, layout(&info.apertures)?)?;
    let rest_d = describe(&an, &rest_path.display().to_string(), rest.flat())?;
    let described: Vec<Descriptors> = saved
        .par_iter()
        .map(|s| describe(&an, &s.stem, s.mesh.flat()))
        .collect::<Result<_>>()?;
    for (s, d) in saved.iter().zip(&described) {
        rows[s.row].cn = Some(d.symmetry.cn);
    }
    let direction_of = |r: &Row| {
        if r.direction == Direction::Forward.name() {
            Direction::Forward
        } else {
            Direction::Backward
        }
    };
    let floor = noise_floor(
        with_seed_floor(rest_d.symmetry.cn, info.seed_symmetry_floor),
        rows.iter()
            .map(|r| (direction_of(r), r.dv, r.converged, r.cn.unwrap_or(f64::NAN))),
    );
    check_floor(floor)?;
    let rest_a = rest_analysis(rest_d, floor);
    let analyses: Vec<ShapeAnalysis> = saved
        .iter()
        .zip(described)
        .map(|(s, d)| ShapeAnalysis::new(s.stem.clone(), s.direction.name(), s.dv, d, floor))
        .collect();
    for (s, a) in saved.iter().zip(&analyses) {
        rows[s.row].set_descriptors(a);
    }

    // Run-level symmetry breaking, from the cn column when every forward row has one.
    let forward: Vec<&Row> = rows
        .iter()
        .filter(|r| r.direction == Direction::Forward.name())
        .collect();
    let recomputed = forward.iter().all(|r| r.cn.is_some()).then(|| {
        symmetry_breaking_dv(
            forward
                .iter()
                .map(|r| (Direction::Forward, r.dv, r.cn.unwrap_or(f64::NAN))),
            floor,
        )
    });
    let breaking = recomputed.unwrap_or(info.symmetry_breaking_dv);
    // Run-level closure, from the n_closed column when every forward row has one.
    let n_apertures = match info.apertures {
        crate::aperture::ApertureSpec::None => 0,
        _ => an.layout().n,
    };
    let closure = forward
        .iter()
        .all(|r| r.n_closed.is_some())
        .then(|| closure_dv(forward.iter().map(|r| (r.dv, r.n_closed)), n_apertures));
    // run.json is patched in place (only these keys change, every other byte is kept: parsing
    // and rewriting the whole file could move other numbers by an ulp).
    let json = |v: Option<f64>| serde_json::to_string(&v).unwrap_or_else(|_| "null".into());
    let mut fields = vec![("symmetry_floor", json(Some(floor)))];
    if let Some(b) = recomputed {
        fields.push(("symmetry_breaking_dv", json(b)));
    }
    if let Some(c) = closure {
        if info_text_has_key(&info_bytes, "closure_dv") {
            fields.push(("closure_dv", json(c)));
        }
    }
    let info_text = String::from_utf8_lossy(&info_bytes);
    let patched = rundir::patch_json_fields(&info_text, &fields).map_err(|e| {
        bad_file(
            &info_path,
            std::io::ErrorKind::InvalidData,
            format!("cannot update: {e}"),
        )
    })?;
    let run_json_updated = patched != info_text;

    // Stage every file, then replace them.
    let refs: Vec<&ShapeAnalysis> = analyses.iter().collect();
    let mut files = rundir::analysis_files(dir, &rest_a, &refs)?;
    files.push((csv_path.clone(), rundir::csv_bytes(&csv_path, &rows)?));
    if run_json_updated {
        files.push((info_path.clone(), patched.into_bytes()));
    }
    rundir::write_all_atomic(&files)?;

    let mut shapes = vec![(rest_a.shape.clone(), rest_a.regime())];
    shapes.extend(analyses.iter().map(|a| (a.shape.clone(), a.regime())));
    Ok(AnalyzeReport {
        dir: dir.to_path_buf(),
        shapes,
        rows_updated: saved.len(),
        rows: rows.len(),
        symmetry_floor: floor,
        symmetry_breaking_dv: breaking,
        run_json_updated,
        files_written: files.len(),
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// First forward Delta V/V0 (rows in sweep order) at which all `n_apertures` apertures are
/// closed; None if none is, or the grain has no apertures. The rule of [`crate::study::fold`]'s
/// `closure_dv` (every aperture closed), read from the `n_closed` column.
pub fn closure_dv(
    rows: impl Iterator<Item = (f64, Option<usize>)>,
    n_apertures: usize,
) -> Option<f64> {
    if n_apertures == 0 {
        return None;
    }
    rows.into_iter()
        .find(|(_, n)| *n == Some(n_apertures))
        .map(|(dv, _)| dv)
}

/// Whether run.json (raw bytes) has a top-level-looking `"key":` (a run directory written
/// before the key existed is left without it rather than patched).
fn info_text_has_key(bytes: &[u8], key: &str) -> bool {
    String::from_utf8_lossy(bytes).contains(&format!("\"{key}\":"))
}

/// Every row of a pathway.csv; an unreadable or unparsable file is a one-line error naming it.
fn read_pathway_rows(csv_path: &Path) -> Result<Vec<Row>> {
    let bytes = read_required(csv_path)?;
    csv::Reader::from_reader(bytes.as_slice())
        .deserialize()
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| {
            bad_file(
                csv_path,
                std::io::ErrorKind::InvalidData,
                format!("unparsable CSV: {e}"),
            )
        })
}

/// The forward pathway.csv row of the run directory `dir` at Delta V/V0 = `dv` (within 1e-9),
/// with its regime and the descriptors behind it. Errors if the directory has no such row or
/// the row has no regime (a directory written before the analysis existed).
pub fn forward_row(dir: &Path, dv: f64) -> Result<Row> {
    let csv_path = dir.join("pathway.csv");
    let rows = read_pathway_rows(&csv_path)?;
    let row = rows
        .into_iter()
        .find(|r| r.is(Direction::Forward, dv))
        .ok_or_else(|| {
            bad_file(
                &csv_path,
                std::io::ErrorKind::InvalidData,
                format!("no forward row at dv = {dv}"),
            )
        })?;
    if row.regime.is_none() {
        return Err(bad_file(
            &csv_path,
            std::io::ErrorKind::InvalidData,
            format!("the row at dv = {dv} has no regime (run `pollen analyze` on it)"),
        ));
    }
    Ok(row)
}

/// A pathway.csv row and a saved shape are the same step.
fn rows_match(r: &Row, s: &SavedShape) -> bool {
    r.is(s.direction, s.dv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aperture::Psi;
    use crate::model::Material;
    use crate::pathway::PathwayOptions;
    use crate::study::{self, FoldSpec, MeshInput};
    use std::collections::BTreeMap;
    use std::sync::OnceLock;

    fn tricolpate() -> ApertureSpec {
        ApertureSpec::Colpi {
            n: 3,
            area: 1.0 / 3.0,
            psi: Psi(f64::INFINITY),
        }
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pollen-analyze-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// A coarse tricolpate fold (gamma 7000, f 0.01, (R0/a)^2 = 30) into the scratch directory
    /// `name`, over the volumes `dv`, saving `save`, optionally from a seed shape.
    fn coarse_fold(
        name: &str,
        dv: Vec<f64>,
        save: Vec<f64>,
        seed_shape: Option<PathBuf>,
    ) -> PathBuf {
        let out = scratch(name);
        let spec = FoldSpec {
            apertures: tricolpate(),
            material: Material {
                gamma: 7000.0,
                f: 0.01,
            },
            mesh: MeshInput::Sphere {
                r2: 30.0,
                seed: 1,
                symmetry: None,
            },
            pathway: PathwayOptions {
                dv,
                save,
                ..Default::default()
            },
            seed_shape,
            out: out.clone(),
        };
        study::fold(&spec, |_, _, _| {}).expect("fold");
        out
    }

    /// One coarse fold shared by the tests (never modified: tests work on copies).
    fn base_run() -> &'static Path {
        static RUN: OnceLock<PathBuf> = OnceLock::new();
        RUN.get_or_init(|| coarse_fold("base", vec![0.0, 0.1, 0.2], vec![0.0, 0.2], None))
    }

    fn copy_dir(from: &Path, to: &Path) {
        std::fs::create_dir_all(to.join("shapes")).unwrap();
        for sub in ["", "shapes"] {
            for e in std::fs::read_dir(from.join(sub)).unwrap() {
                let e = e.unwrap();
                if e.file_type().unwrap().is_file() {
                    std::fs::copy(e.path(), to.join(sub).join(e.file_name())).unwrap();
                }
            }
        }
    }

    fn run_copy(name: &str) -> PathBuf {
        let d = scratch(name);
        copy_dir(base_run(), &d);
        d
    }

    /// Every file of a run directory (relative path -> bytes).
    fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
        let mut m = BTreeMap::new();
        for sub in ["", "shapes"] {
            let Ok(rd) = std::fs::read_dir(dir.join(sub)) else {
                continue;
            };
            for e in rd {
                let e = e.unwrap();
                if e.file_type().unwrap().is_file() {
                    let k = format!("{sub}/{}", e.file_name().to_string_lossy());
                    m.insert(k, std::fs::read(e.path()).unwrap());
                }
            }
        }
        m
    }

    fn read_rows(dir: &Path) -> (Vec<String>, Vec<Row>) {
        let mut r = csv::Reader::from_path(dir.join("pathway.csv")).unwrap();
        let header = r.headers().unwrap().iter().map(String::from).collect();
        let rows = r
            .deserialize()
            .collect::<std::result::Result<_, _>>()
            .unwrap();
        (header, rows)
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
    }

    fn same_descriptors(a: &Row, b: &Row) -> bool {
        let f = |r: &Row| {
            [
                r.aperture_length,
                r.strain_min,
                r.strain_max,
                r.h_min,
                r.h_max,
                r.cn,
                r.mirror,
                r.exine_concave_fraction,
                r.min_gap_a,
            ]
        };
        let nums = f(a).iter().zip(f(b)).all(|(x, y)| match (x, y) {
            (Some(x), Some(y)) => close(*x, y),
            (None, None) => true,
            _ => false,
        });
        nums && a.regime == b.regime
            && a.n_closed == b.n_closed
            && a.strain_min_kind == b.strain_min_kind
            && a.strain_max_kind == b.strain_max_kind
            && a.strain_min_near_pole == b.strain_min_near_pole
            && a.strain_max_near_pole == b.strain_max_near_pole
    }

    #[test]
    fn fold_writes_descriptor_columns_and_files() {
        let dir = base_run();
        let (header, rows) = read_rows(dir);
        let old = "direction,dv,energy,e_stretch,e_bend,vol_err,kkt,converged,iterations,seconds,\
                   eq_size,z_size,elongation";
        assert!(header.join(",").starts_with(old), "{header:?}");
        for c in [
            "regime",
            "aperture_length",
            "strain_min",
            "strain_min_kind",
            "strain_min_near_pole",
            "strain_max",
            "strain_max_kind",
            "strain_max_near_pole",
            "h_min",
            "h_max",
            "cn",
            "mirror",
            "n_closed",
            "min_gap_a",
        ] {
            assert!(header.iter().any(|h| h == c), "column {c} missing");
        }
        assert_eq!(rows.len(), 3);
        for r in &rows {
            assert!(r.regime.is_some() && r.cn.is_some_and(|c| c.is_finite() && c >= 0.0));
            assert!(
                r.aperture_length.is_some_and(|l| l > 0.5 && l < 1.5),
                "{r:?}"
            );
            assert!(r.n_closed.is_some_and(|n| n <= 3));
            assert!(r.min_gap_a.is_some_and(|g| g > 0.0));
        }
        let rest = &rows[0];
        assert_eq!(rest.dv, 0.0);
        assert_eq!(rest.regime, Some(Regime::Open));
        assert!(rest.strain_min.is_some_and(|s| s.abs() < 1e-9), "{rest:?}");
        assert!(rest.strain_max.is_some_and(|s| s.abs() < 1e-9), "{rest:?}");
        assert!(rest.h_min.is_some_and(|h| h > 0.5) && rest.h_max.is_some_and(|h| h < 1.5));
        assert_eq!(rest.n_closed, Some(0));
        // Folding compresses the apertures and lowers their equatorial length.
        assert!(
            rows[2].strain_min.is_some_and(|s| s < -0.01),
            "{:?}",
            rows[2]
        );
        assert!(rows[2].aperture_length < rest.aperture_length);

        // Per-shape JSONs next to the shapes, without per-element data.
        for stem in ["forward_0", "forward_0.2"] {
            assert!(dir.join("shapes").join(format!("{stem}.ply")).is_file());
            let s =
                std::fs::read_to_string(dir.join("shapes").join(format!("{stem}.json"))).unwrap();
            let a: ShapeAnalysis = serde_json::from_str(&s).unwrap();
            assert_eq!(a.shape, stem);
            assert!(a.descriptors.strain.values.is_empty());
            assert!(a.descriptors.curvature.h_r0.is_empty());
            // The JSON is also a plain Descriptors file.
            let d: Descriptors = serde_json::from_str(&s).unwrap();
            assert_eq!(d, a.descriptors);
        }
        let rest_json: ShapeAnalysis =
            serde_json::from_slice(&std::fs::read(dir.join("rest.json")).unwrap()).unwrap();
        assert_eq!(rest_json.regime(), Regime::Open);
        let info: RunInfo =
            serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap();
        let floor = noise_floor(
            rest_json.descriptors.symmetry.cn,
            rows.iter()
                .map(|r| (Direction::Forward, r.dv, r.converged, r.cn.unwrap())),
        );
        assert!(floor >= rest_json.descriptors.symmetry.cn);
        assert_eq!(info.symmetry_floor, Some(floor));
        assert_eq!(rest_json.noise_floor, floor);
        if let Some(b) = info.symmetry_breaking_dv {
            assert!((0.0..=0.2).contains(&b), "{b}");
        }

        // analysis.csv: rest, then the saved shapes in pathway order, flat descriptor columns.
        let mut r = csv::Reader::from_path(dir.join("analysis.csv")).unwrap();
        let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        assert_eq!(&h[..4], ["shape", "direction", "dv", "regime"]);
        assert_eq!(h[4..], rest_json.descriptors.csv_header()[..]);
        let recs: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
        let names: Vec<&str> = recs.iter().map(|x| &x[0]).collect();
        assert_eq!(names, ["rest", "forward_0", "forward_0.2"]);
        let cn = h.iter().position(|c| c == "cn").unwrap();
        let cn_02: f64 = recs[2][cn].parse().unwrap();
        assert_eq!(Some(cn_02), rows[2].cn);
    }

    /// A fold seeded from a saved shape inherits the seed run's floor (it has no early steps of
    /// its own), records it, and `pollen analyze` reproduces that floor; a seed PLY without a
    /// shape JSON beside it falls back to the rest floor.
    #[test]
    fn seeded_fold_inherits_the_seed_runs_noise_floor() {
        let base = base_run();
        let base_info: RunInfo =
            serde_json::from_slice(&std::fs::read(base.join("run.json")).unwrap()).unwrap();
        let base_floor = base_info.symmetry_floor.unwrap();
        let seed = base.join("shapes").join("forward_0.2.ply");
        assert_eq!(seed_floor(&seed), Some(base_floor));
        let fold_from = |name: &str, seed: PathBuf| {
            let out = coarse_fold(name, vec![0.2, 0.25], vec![0.25], Some(seed));
            let info: RunInfo =
                serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
            (out, info)
        };

        let (dir, info) = fold_from("seeded", seed.clone());
        assert_eq!(info.seed_symmetry_floor, Some(base_floor));
        let floor = info.symmetry_floor.unwrap();
        assert!(floor >= base_floor, "{floor} < {base_floor}");
        let shape: ShapeAnalysis = serde_json::from_slice(
            &std::fs::read(dir.join("shapes").join("forward_0.25.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(shape.noise_floor, floor);
        let rep = analyze_dir(&dir).unwrap();
        assert!(!rep.run_json_updated, "{rep:?}");

        // The same shape without its JSON: no inherited floor, the rest shape's is the base.
        let bare_dir = scratch("bare-seed");
        std::fs::create_dir_all(&bare_dir).unwrap();
        let bare = bare_dir.join("seed.ply");
        std::fs::copy(&seed, &bare).unwrap();
        assert_eq!(seed_floor(&bare), None);
        let (dir2, info2) = fold_from("seeded-bare", bare);
        assert_eq!(info2.seed_symmetry_floor, None);
        let rest: ShapeAnalysis =
            serde_json::from_slice(&std::fs::read(dir2.join("rest.json")).unwrap()).unwrap();
        assert_eq!(info2.symmetry_floor, Some(rest.descriptors.symmetry.cn));
        for d in [dir, dir2, bare_dir] {
            std::fs::remove_dir_all(d).unwrap();
        }
    }

    #[test]
    fn analyze_reproduces_a_finished_run() {
        let dir = run_copy("reproduce");
        let before = snapshot(&dir);
        let (_, rows0) = read_rows(&dir);
        let rep = analyze_dir(&dir).unwrap();
        assert_eq!(rep.rows_updated, 2);
        assert_eq!(rep.rows, 3);
        assert_eq!(rep.shapes.len(), 3);
        let info: RunInfo =
            serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap();
        assert!(
            !rep.run_json_updated,
            "{rep:?} {:?} {:?}",
            info.symmetry_floor, info.symmetry_breaking_dv
        );
        let (_, rows1) = read_rows(&dir);
        for (a, b) in rows0.iter().zip(&rows1) {
            assert!(same_descriptors(a, b), "{a:?}\n{b:?}");
        }
        // Deterministic: every file comes back byte for byte, and nothing else appears.
        assert_eq!(snapshot(&dir), before);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn analyze_recomputes_saved_rows_and_keeps_the_others() {
        let dir = run_copy("recompute");
        let (_, rows0) = read_rows(&dir);
        let mut rows = rows0.clone();
        // Saved rows (dv 0 and 0.2): every descriptor wrong. The dv = 0.1 row (no shape on
        // disk): wrong regime, curvature and gap, its cn kept (it enters the floor).
        for i in [0, 2] {
            rows[i].cn = Some(0.5);
            rows[i].h_max = Some(-3.0);
        }
        for r in &mut rows {
            r.regime = Some(Regime::Closed);
            r.min_gap_a = None;
            r.h_max = Some(-3.0);
        }
        rundir::write_csv(&dir.join("pathway.csv"), &rows).unwrap();
        std::fs::remove_file(dir.join("rest.json")).unwrap();
        std::fs::remove_file(dir.join("analysis.csv")).unwrap();
        std::fs::remove_file(dir.join("shapes/forward_0.2.json")).unwrap();
        let info_path = dir.join("run.json");
        let text = std::fs::read_to_string(&info_path).unwrap();
        let stripped: String = text
            .lines()
            .filter(|l| !l.contains("\"symmetry_"))
            .map(|l| format!("{l}\n"))
            .collect::<String>()
            .replace(",\n}", "\n}");
        assert!(serde_json::from_str::<RunInfo>(&stripped)
            .is_ok_and(|i| i.symmetry_floor.is_none() && i.symmetry_breaking_dv.is_none()));
        std::fs::write(&info_path, &stripped).unwrap();

        let rep = analyze_dir(&dir).unwrap();
        assert!(rep.run_json_updated);
        let (_, rows1) = read_rows(&dir);
        assert!(same_descriptors(&rows1[0], &rows0[0]), "{:?}", rows1[0]);
        assert!(same_descriptors(&rows1[2], &rows0[2]), "{:?}", rows1[2]);
        assert_eq!(rows1[1].cn, rows0[1].cn);
        assert_eq!(rows1[1].regime, Some(Regime::Closed));
        assert_eq!(rows1[1].h_max, Some(-3.0));
        assert_eq!(rows1[1].min_gap_a, None);
        // The solver's columns are untouched.
        for (a, b) in rows0.iter().zip(&rows1) {
            assert_eq!(
                (a.energy, a.kkt, a.iterations),
                (b.energy, b.kkt, b.iterations)
            );
        }
        // The analysis files and run.json (appended keys, same values) are back.
        let base = snapshot(base_run());
        let now = snapshot(&dir);
        for f in ["/rest.json", "/analysis.csv", "shapes/forward_0.2.json"] {
            assert_eq!(now.get(f), base.get(f), "{f}");
        }
        let info: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&info_path).unwrap()).unwrap();
        let base_info: serde_json::Value =
            serde_json::from_slice(&std::fs::read(base_run().join("run.json")).unwrap()).unwrap();
        assert_eq!(info, base_info);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Corrupt a copy of the base run, expect a one-line error mentioning `needle`, and no file
    /// changed, added or removed.
    fn refused(name: &str, needle: &str, corrupt: impl FnOnce(&Path)) -> String {
        let dir = run_copy(name);
        corrupt(&dir);
        let before = snapshot(&dir);
        let e = analyze_dir(&dir).expect_err("a corrupt directory must be refused");
        let msg = e.to_string();
        assert!(!msg.contains('\n'), "{msg}");
        assert!(msg.contains(needle), "{msg}");
        assert_eq!(snapshot(&dir), before, "{name}: files changed");
        let _ = std::fs::remove_dir_all(&dir);
        msg
    }

    #[test]
    fn analyze_refuses_corrupt_directories() {
        let m = refused("no-run-json", "run.json", |d| {
            std::fs::remove_file(d.join("run.json")).unwrap()
        });
        assert!(m.contains("missing"), "{m}");
        refused("bad-run-json", "not a valid run.json", |d| {
            std::fs::write(d.join("run.json"), "{\"pollen_version\": 1").unwrap()
        });
        refused("truncated-rest", "rest.ply", |d| {
            let p = d.join("rest.ply");
            let b = std::fs::read(&p).unwrap();
            std::fs::write(&p, &b[..b.len() / 2]).unwrap();
        });
        let m = refused("wrong-count", "forward_0.2.ply", |d| {
            let other = crate::mesh::sphere::build(15.0, 1.0, 1).unwrap();
            ply::write(
                &d.join("shapes/forward_0.2.ply"),
                &other,
                ply::PlyFormat::BinaryLittleEndian,
            )
            .unwrap();
        });
        assert!(m.contains("vertices") && m.contains("rest.ply"), "{m}");
        let m = refused("bad-csv", "pathway.csv", |d| {
            let p = d.join("pathway.csv");
            let mut s = std::fs::read_to_string(&p).unwrap();
            s.push_str("forward,zero,1\n");
            std::fs::write(&p, s).unwrap();
        });
        assert!(m.contains("unparsable CSV"), "{m}");
        refused("empty-csv", "pathway.csv", |d| {
            std::fs::write(d.join("pathway.csv"), "").unwrap()
        });
        let m = refused("missing-shape", "forward_0.2.ply", |d| {
            std::fs::remove_file(d.join("shapes/forward_0.2.ply")).unwrap()
        });
        assert!(m.contains("missing"), "{m}");
        refused("stray-shape", "forward_0.15.ply", |d| {
            std::fs::copy(
                d.join("shapes/forward_0.2.ply"),
                d.join("shapes/forward_0.15.ply"),
            )
            .unwrap();
        });
        refused("no-dir", "not a run directory", |d| {
            std::fs::remove_dir_all(d).unwrap()
        });
    }

    #[test]
    fn non_finite_values_never_reach_a_file() {
        let dir = base_run();
        let a: ShapeAnalysis =
            serde_json::from_slice(&std::fs::read(dir.join("shapes/forward_0.2.json")).unwrap())
                .unwrap();
        let p = Path::new("x.json");
        assert!(a.json_bytes(p).is_ok());
        let mut bad = a.clone();
        bad.descriptors.symmetry.cn = f64::NAN;
        let e = bad.json_bytes(p).unwrap_err().to_string();
        assert!(e.contains("symmetry.cn"), "{e}");
        assert!(analysis_csv_bytes(p, &[&a, &bad]).is_err());
        let mut bad = a.clone();
        bad.descriptors.bbox.max[1] = f64::INFINITY;
        assert!(bad.json_bytes(p).is_err());
        let (_, mut rows) = read_rows(dir);
        assert!(rundir::csv_bytes(p, &rows).is_ok());
        rows[1].h_max = Some(f64::NAN);
        assert!(rundir::csv_bytes(p, &rows).is_err());
    }

    #[test]
    fn closure_is_the_first_row_with_every_aperture_closed() {
        let rows = [
            (0.3, Some(1)),
            (0.31, Some(3)),
            (0.32, Some(2)),
            (0.33, Some(3)),
        ];
        assert_eq!(closure_dv(rows.iter().copied(), 3), Some(0.31));
        assert_eq!(closure_dv(rows.iter().copied(), 4), None);
        assert_eq!(closure_dv(rows.iter().copied(), 0), None);
        assert_eq!(closure_dv([(0.1, None)].into_iter(), 3), None);
    }

    #[test]
    fn layouts_of_every_aperture_type() {
        let l = layout(&tricolpate()).unwrap();
        assert_eq!(l.n, 3);
        assert!((l.phi_ap() - 2.0 * PI / 3.0).abs() < 1e-12);
        let pores = ApertureSpec::Colpi {
            n: 4,
            area: 0.1,
            psi: Psi(1.0),
        };
        assert!((layout(&pores).unwrap().phi_c - 2.0 * PI * 0.1 / 4.0).abs() < 1e-12);
        let none = layout(&ApertureSpec::None).unwrap();
        assert_eq!((none.n, none.phi_c), (1, 2.0 * PI));
        let caps = ApertureSpec::Caps {
            centres_deg: vec![[90.0, 0.0], [30.0, 120.0]],
            radius_deg: 20.0,
        };
        let c = layout(&caps).unwrap();
        assert_eq!(c.n, 2);
        assert!((c.phi_c - 20f64.to_radians()).abs() < 1e-12);

        // A homogeneous shell analyses to finite numbers and the open regime at rest.
        let (rest, topo, _, _) = study::rest_mesh(
            &MeshInput::Sphere {
                r2: 15.0,
                seed: 1,
                symmetry: None,
            },
            &ApertureSpec::None,
        )
        .unwrap();
        let an = Analyzer::new(&rest, &topo, none).unwrap();
        let d = describe(&an, "rest", rest.flat()).unwrap();
        let a = rest_analysis(d, 0.0);
        assert_eq!(a.regime(), Regime::Open);
        assert_eq!(a.descriptors.section.aperture_length_scaled, 0.0);
        assert!(a.json_bytes(Path::new("rest.json")).is_ok());
        assert!(analysis_csv_bytes(Path::new("a.csv"), &[&a]).is_ok());
    }

    #[test]
    fn atomic_writes_leave_originals_on_failure() {
        let d = scratch("atomic");
        std::fs::create_dir_all(&d).unwrap();
        let keep = d.join("keep.txt");
        std::fs::write(&keep, "old").unwrap();
        let files = vec![
            (keep.clone(), b"new".to_vec()),
            (d.join("no-such-dir").join("x.txt"), b"x".to_vec()),
        ];
        assert!(rundir::write_all_atomic(&files).is_err());
        assert_eq!(std::fs::read_to_string(&keep).unwrap(), "old");
        assert_eq!(
            std::fs::read_dir(&d).unwrap().count(),
            1,
            "temporaries left"
        );
        rundir::write_all_atomic(&files[..1]).unwrap();
        assert_eq!(std::fs::read_to_string(&keep).unwrap(), "new");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn noise_floor_from_the_early_symmetric_steps() {
        let f = Direction::Forward;
        let b = Direction::Backward;
        let steps = [
            (f, 0.0, true, 1e-4),
            (f, 0.05, true, 4e-3),
            (f, 0.1, true, 3e-3),
            (f, 0.15, true, 9e-3), // beyond FLOOR_DV_MAX
            (b, 0.05, true, 8e-3), // backward
        ];
        assert_eq!(noise_floor(2e-4, steps), 4e-3);
        // Unconverged, non-finite and clearly asymmetric early steps are left out.
        let steps = [
            (f, 0.05, false, 5e-3),
            (f, 0.075, true, f64::NAN),
            (f, 0.1, true, 0.05),
        ];
        assert_eq!(noise_floor(2e-4, steps), 2e-4);
        assert_eq!(noise_floor(3e-4, []), 3e-4);
        assert_eq!(noise_floor(f64::NAN, []), 0.0);
    }

    #[test]
    fn shape_stems_parse() {
        assert_eq!(parse_stem("forward_0.35"), Some((Direction::Forward, 0.35)));
        assert_eq!(parse_stem("backward_0"), Some((Direction::Backward, 0.0)));
        assert_eq!(parse_stem("sideways_0.1"), None);
        assert_eq!(parse_stem("forward_x"), None);
        assert_eq!(parse_stem("forward_NaN"), None);
    }
}
