//! The study's jobs as library functions of plain specs (the CLI and the scene runner both call
//! these): build or read a rest mesh, label it, fold it, analyse the shapes, write the run
//! directory. (`pollen analyze` is [`crate::analyze::analyze_dir`].)

use crate::analyze;
use crate::aperture::{self, ApertureSpec, LabelReport};
use crate::error::{Error, Result};
use crate::mesh::symmetry::Rotation;
use crate::mesh::{ply, sphere, Mesh, Topology};
use crate::model::{Material, Model};
use crate::pathway::{self, PathwayOptions, Step};
use crate::rundir::{self, MeshSource, RunInfo, RunOutput, RunResults};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

/// Default seed of the sphere mesh.
pub const MESH_SEED: u64 = 1;

/// Where the rest mesh comes from.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum MeshInput {
    /// A sphere with (R0/a)^2 = r2, radius 1, built with `seed`; with `symmetry = Some(k)`
    /// made k-fold symmetric about z ([`sphere::build_symmetric`]).
    Sphere {
        r2: f64,
        seed: u64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        symmetry: Option<u32>,
    },
    /// A closed, consistently oriented sphere-like PLY file (labels are recomputed).
    File(PathBuf),
}

/// Build or read the rest mesh, check it, label it. Returns (mesh, topology, label report).
pub fn rest_mesh(
    input: &MeshInput,
    apertures: &ApertureSpec,
) -> Result<(Mesh, Topology, LabelReport, MeshSource)> {
    let (mut mesh, source) = match input {
        MeshInput::Sphere { r2, seed, symmetry } => (
            sphere::build_symmetric(*r2, 1.0, *seed, symmetry.unwrap_or(1))?,
            MeshSource::Sphere {
                r2: *r2,
                seed: *seed,
                symmetry: *symmetry,
            },
        ),
        MeshInput::File(p) => (ply::read(p)?, MeshSource::File { path: p.clone() }),
    };
    // Errors about a mesh read from a file name the file (the element is in the message).
    let place = |e: Error| match input {
        MeshInput::File(p) => Error::Ply {
            path: p.clone(),
            reason: e.to_string(),
        },
        MeshInput::Sphere { .. } => e,
    };
    mesh.check_finite().map_err(place)?;
    let topo = Topology::new(&mesh).map_err(place)?;
    if mesh.volume() <= 0.0 {
        return Err(place(Error::Mesh(
            "enclosed volume is not positive: faces must be counter-clockwise seen from outside"
                .into(),
        )));
    }
    let geometry = apertures.build()?;
    let labels = aperture::label(&mut mesh, geometry.as_ref());
    Ok((mesh, topo, labels, source))
}

/// Everything `pollen fold` needs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FoldSpec {
    pub apertures: ApertureSpec,
    pub material: Material,
    pub mesh: MeshInput,
    pub pathway: PathwayOptions,
    /// Start from this shape (same topology as the rest mesh) instead of the rest shape.
    pub seed_shape: Option<PathBuf>,
    pub out: PathBuf,
}

/// Run a fold and write its run directory. `progress` sees every step. Returns what run.json
/// holds.
pub fn fold(
    spec: &FoldSpec,
    mut progress: impl FnMut(&Step, usize, usize),
) -> Result<(RunInfo, RunResults)> {
    let start = Instant::now();
    spec.material.validate()?;
    pathway::check_volumes(&spec.pathway.dv)?;
    let (rest, topo, labels, source) = rest_mesh(&spec.mesh, &spec.apertures)?;
    let symmetry = match spec.pathway.symmetry {
        Some(k) => Some(Rotation::detect(&rest, k as usize)?),
        None => None,
    };
    let model = Model::new(&rest, &topo, spec.material)?
        .with_area_barrier(spec.pathway.area_barrier)?
        .with_symmetry(symmetry)?;
    let x0 = match &spec.seed_shape {
        Some(p) => {
            let s = ply::read(p)?;
            if s.n_vertices() != rest.n_vertices() || s.faces != rest.faces {
                return Err(Error::Mismatch(format!(
                    "{}: seed shape has {} vertices and {} faces, the rest mesh {} and {} (or a different face list)",
                    p.display(),
                    s.n_vertices(),
                    s.faces.len(),
                    rest.n_vertices(),
                    rest.faces.len()
                )));
            }
            s.flat().to_vec()
        }
        None => rest.flat().to_vec(),
    };
    let path = pathway::run(&model, &x0, &spec.pathway, true, &mut progress)?;
    let seed_floor = spec.seed_shape.as_deref().and_then(analyze::seed_floor);
    let analysis = analyze::analyze_pathway(&rest, &topo, &spec.apertures, &path, seed_floor)?;
    let unconverged: Vec<String> = path
        .unconverged()
        .iter()
        .map(|s| format!("{} {} {:?}", s.direction.name(), s.dv, s.report.stop))
        .collect();
    let info = RunInfo {
        pollen_version: env!("CARGO_PKG_VERSION").into(),
        git_revision: rundir::GIT_REV.into(),
        apertures: spec.apertures.clone(),
        material: spec.material,
        r0: model.r0,
        v0: model.v0,
        eps_ex: model.eps_ex,
        rho_ex: 1.0,
        mesh: source,
        mesh_stats: rest.stats(&topo),
        labels,
        pathway: spec.pathway.clone(),
        seed_shape: spec.seed_shape.clone(),
        wall_seconds: start.elapsed().as_secs_f64(),
        all_converged: unconverged.is_empty(),
        unconverged,
        symmetry_breaking_dv: analysis.symmetry_breaking_dv,
        symmetry_floor: Some(analysis.noise_floor),
        seed_symmetry_floor: seed_floor,
    };
    let results = RunResults {
        contact: path.contact_summary(),
        min_volume: path.min_volume.clone(),
        closure_dv: path
            .steps
            .iter()
            .zip(&analysis.steps)
            .find(|(s, a)| {
                s.direction == pathway::Direction::Forward && a.descriptors.closure.all_closed
            })
            .map(|(s, _)| s.dv),
    };
    rundir::write(
        &spec.out,
        &RunOutput {
            info: &info,
            results: &results,
            rest: &rest,
            model: &model,
            path: &path,
            analysis: &analysis,
        },
    )?;
    Ok((info, results))
}
