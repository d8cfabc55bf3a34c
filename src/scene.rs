//! Scene files (`pipeline/*.toml`): what a pipeline stage computes, and nothing more.
//!
//! A scene names a mesh and a list of folds (written out, or expanded from an (f, gamma) grid),
//! each with exactly the volumes whose shapes its figures need. A `[quick]` table overrides the
//! mesh size and volume step for `make quick` and CI. `pollen run SCENE` folds every run into
//! `<data>/<scene>/<run>/` and skips a run whose stamp (a hash of the run's resolved spec, the
//! mesh and the package version) is unchanged, so a second `make figures` does nothing and
//! editing one scene recomputes that scene only.
//!
//! ```toml
//! name = "fig2"
//! [mesh]
//! r2 = 592.4
//! seed = 1
//! [quick]
//! r2 = 60.0
//! dv = "0:0.35:0.05"
//! [[run]]
//! name = "g7000_f0.01"
//! gamma = 7000
//! f = 0.01
//! dv = "0:0.35:0.01"
//! save = [0.05, 0.16, 0.25, 0.35]
//! ```

use crate::aperture::{parse_fraction, ApertureSpec, Psi};
use crate::error::{Error, Result};
use crate::model::Material;
use crate::pathway::{parse_volumes, round12, PathwayOptions};
use crate::solve::{SolverKind, Tolerances};
use crate::study::{FoldSpec, MeshInput};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A number or a string such as "1/3" or "inf".
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum NumOrStr {
    Num(f64),
    Str(String),
}

impl NumOrStr {
    pub(crate) fn fraction(&self) -> std::result::Result<f64, String> {
        match self {
            NumOrStr::Num(v) => Ok(*v),
            NumOrStr::Str(s) => parse_fraction(s),
        }
    }
    pub(crate) fn psi(&self) -> std::result::Result<Psi, String> {
        match self {
            NumOrStr::Num(v) => Ok(Psi(*v)),
            NumOrStr::Str(s) => s.parse(),
        }
    }
}

/// The mesh of a scene.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneMesh {
    /// (R0/a)^2 of the sphere.
    pub r2: f64,
    #[serde(default = "default_seed")]
    pub seed: u64,
}

/// The volumes of `coarse` within the range of `own` (in `own`'s direction), with `own`'s first
/// and last volumes included.
fn clip_volumes(coarse: &[f64], own: &[f64]) -> Vec<f64> {
    let (Some(&first), Some(&last)) = (own.first(), own.last()) else {
        return coarse.to_vec();
    };
    let (lo, hi) = (first.min(last), first.max(last));
    let mut v: Vec<f64> = coarse
        .iter()
        .copied()
        .filter(|x| *x >= lo - 1e-9 && *x <= hi + 1e-9)
        .collect();
    for e in [first, last] {
        if !v.iter().any(|x| (x - e).abs() < 1e-9) {
            v.push(e);
        }
    }
    v.sort_by(|a, b| a.total_cmp(b));
    if last < first {
        v.reverse();
    }
    v
}

fn default_seed() -> u64 {
    crate::study::MESH_SEED
}

/// Overrides for quick mode.
#[derive(Clone, Debug, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Quick {
    pub r2: Option<f64>,
    /// Volume list for every run (start:stop:step or a list).
    pub dv: Option<String>,
    /// Only these grid values (phase scenes).
    pub f: Option<Vec<f64>>,
    pub gamma: Option<Vec<f64>>,
}

/// One fold of a scene. Unset fields take the scene's `[defaults]`, then the built-in defaults
/// (n = 3, area = 1/3, psi = inf, newton, kkt 1e-6, volume 1e-10).
#[derive(Clone, Debug, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub name: Option<String>,
    /// Mesh size of this run, overriding the scene's (convergence studies). In quick mode it is
    /// scaled by quick.r2 / mesh.r2.
    pub r2: Option<f64>,
    pub n: Option<usize>,
    pub area: Option<NumOrStr>,
    pub psi: Option<NumOrStr>,
    pub gamma: Option<f64>,
    pub f: Option<f64>,
    pub dv: Option<String>,
    pub save: Option<Vec<f64>>,
    /// Save the shape at the last volume (phase diagrams).
    pub save_last: Option<bool>,
    pub backward: Option<bool>,
    pub jitter: Option<f64>,
    pub seed: Option<u64>,
    pub solver: Option<String>,
    pub kkt_tol: Option<f64>,
    pub vol_tol: Option<f64>,
    /// Start from a shape file (relative to the data directory).
    pub seed_shape: Option<PathBuf>,
    /// Self-contact term (default true; false folds with the paper's Eq. 1 alone).
    pub contact: Option<bool>,
    /// Continue past the last volume to the minimum achievable one
    /// ([`crate::pathway::MinVolumeOptions`] defaults).
    pub to_min_volume: Option<bool>,
    /// Area-barrier threshold s_hat ([`crate::model::barrier`]; default
    /// [`crate::model::barrier::DEFAULT_AREA_BARRIER`], 0 switches the barrier off).
    pub area_barrier: Option<f64>,
    /// Build this run's sphere k-fold symmetric about z ([`crate::mesh::sphere::build_symmetric`]).
    pub mesh_symmetry: Option<u32>,
    /// Restrict every solve to shapes with the mesh's symmetry ([`crate::model::Model::with_symmetry`]):
    /// the symmetric branch, followed even where it is unstable. Needs `mesh_symmetry` and the
    /// newton solver.
    pub symmetric: Option<bool>,
}

/// An (f, gamma) grid: one run per pair, named `f<f>_g<gamma>`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    pub f: Vec<f64>,
    pub gamma: Vec<f64>,
}

/// A scene file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub mesh: SceneMesh,
    #[serde(default)]
    pub quick: Quick,
    #[serde(default)]
    pub defaults: RunSpec,
    #[serde(default)]
    pub grid: Option<Grid>,
    #[serde(default)]
    pub run: Vec<RunSpec>,
}

impl Scene {
    /// Read and validate a scene file.
    pub fn read(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let scene: Scene = from_toml(&text).map_err(|reason| Error::Scene {
            path: path.into(),
            reason,
        })?;
        if scene.run.is_empty() && scene.grid.is_none() {
            return Err(Error::Scene {
                path: path.into(),
                reason: "no [[run]] and no [grid]: nothing to compute".into(),
            });
        }
        // Resolve once so that errors surface before anything runs.
        scene.resolve(path, false, Path::new("data"))?;
        scene.resolve(path, true, Path::new("data"))?;
        Ok(scene)
    }

    /// The folds of this scene, fully resolved, with their output directories under `data`.
    pub fn resolve(
        &self,
        path: &Path,
        quick: bool,
        data: &Path,
    ) -> Result<Vec<(String, FoldSpec)>> {
        let err = |reason: String| Error::Scene {
            path: path.into(),
            reason,
        };
        let mut runs: Vec<RunSpec> = self.run.clone();
        if let Some(g) = &self.grid {
            let fs = if quick {
                self.quick.f.clone().unwrap_or(g.f.clone())
            } else {
                g.f.clone()
            };
            let gs = if quick {
                self.quick.gamma.clone().unwrap_or(g.gamma.clone())
            } else {
                g.gamma.clone()
            };
            for &f in &fs {
                for &gamma in &gs {
                    runs.push(RunSpec {
                        name: Some(format!("f{f}_g{gamma}")),
                        f: Some(f),
                        gamma: Some(gamma),
                        ..Default::default()
                    });
                }
            }
        }
        let r2 = if quick {
            self.quick.r2.unwrap_or(self.mesh.r2)
        } else {
            self.mesh.r2
        };
        let d = &self.defaults;
        let mut out = Vec::new();
        let mut names = std::collections::BTreeSet::new();
        for (i, r) in runs.iter().enumerate() {
            let name = r
                .name
                .clone()
                .or(d.name.clone())
                .unwrap_or(format!("run{i}"));
            if !names.insert(name.clone()) {
                return Err(err(format!("two runs are named '{name}'")));
            }
            let pick = |a: &Option<f64>, b: &Option<f64>| a.or(*b);
            let n = r.n.or(d.n).unwrap_or(3);
            let area = r
                .area
                .clone()
                .or(d.area.clone())
                .unwrap_or(NumOrStr::Str("1/3".into()));
            let area = area
                .fraction()
                .map_err(|e| err(format!("run '{name}': {e}")))?;
            let psi = r
                .psi
                .clone()
                .or(d.psi.clone())
                .unwrap_or(NumOrStr::Str("inf".into()));
            let psi = psi.psi().map_err(|e| err(format!("run '{name}': {e}")))?;
            let gamma = pick(&r.gamma, &d.gamma)
                .ok_or_else(|| err(format!("run '{name}' has no gamma")))?;
            let f = pick(&r.f, &d.f).ok_or_else(|| err(format!("run '{name}' has no f")))?;
            let own_text =
                r.dv.clone()
                    .or(d.dv.clone())
                    .unwrap_or("0:0.35:0.01".into());
            let own = parse_volumes(&own_text).map_err(|e| err(format!("run '{name}': {e}")))?;
            // Quick mode's coarse list, kept within the run's own range (a run seeded from a
            // saved shape starts where its own list starts), with the run's end points.
            let dv = match (quick, &self.quick.dv) {
                (true, Some(q)) => {
                    let q = parse_volumes(q).map_err(|e| err(format!("quick.dv: {e}")))?;
                    clip_volumes(&q, &own)
                }
                _ => own,
            };
            crate::pathway::check_volumes(&dv).map_err(|e| err(format!("run '{name}': {e}")))?;
            let mut save: Vec<f64> = r.save.clone().or(d.save.clone()).unwrap_or_default();
            if r.save_last.or(d.save_last).unwrap_or(false) {
                if let Some(&last) = dv.last() {
                    save.push(last);
                }
            }
            // In quick mode keep only the saved volumes that the coarse sweep visits.
            save.retain(|s| dv.iter().any(|v| (v - s).abs() < 1e-9));
            let save: Vec<f64> = save.into_iter().map(round12).collect();
            let solver: SolverKind = r
                .solver
                .clone()
                .or(d.solver.clone())
                .unwrap_or("newton".into())
                .parse()
                .map_err(|e: String| err(format!("run '{name}': {e}")))?;
            let material = Material { gamma, f };
            material
                .validate()
                .map_err(|e| err(format!("run '{name}': {e}")))?;
            let apertures = if n == 0 {
                ApertureSpec::None
            } else {
                ApertureSpec::Colpi { n, area, psi }
            };
            apertures
                .build()
                .map_err(|e| err(format!("run '{name}': {e}")))?;
            // A run's own mesh size (convergence studies), scaled like the scene's in quick mode.
            let run_r2 = match r.r2.or(d.r2) {
                Some(x) => {
                    check_r2("r2", x).map_err(|e| err(format!("run '{name}': {e}")))?;
                    x * r2 / self.mesh.r2
                }
                None => r2,
            };
            check_r2("r2", run_r2).map_err(|e| err(format!("run '{name}': {e}")))?;
            let tolerances = Tolerances {
                kkt: pick(&r.kkt_tol, &d.kkt_tol).unwrap_or(1e-6),
                volume: pick(&r.vol_tol, &d.vol_tol).unwrap_or(1e-10),
            };
            check_tolerances(&tolerances).map_err(|e| err(format!("run '{name}': {e}")))?;
            let jitter = pick(&r.jitter, &d.jitter).unwrap_or(0.0);
            if !(jitter.is_finite() && (0.0..1.0).contains(&jitter)) {
                return Err(err(format!(
                    "run '{name}': jitter = {jitter} must lie in [0, 1) edge lengths"
                )));
            }
            let seed_shape = r
                .seed_shape
                .clone()
                .or(d.seed_shape.clone())
                .map(|p| data.join(p));
            let to_min_volume = r.to_min_volume.or(d.to_min_volume).unwrap_or(false);
            let contact = r.contact.or(d.contact).unwrap_or(true);
            if to_min_volume && !contact {
                return Err(err(format!(
                    "run '{name}': to_min_volume needs contact = true (without self-contact the \
                     shell passes through itself instead of stopping)"
                )));
            }
            let mesh_symmetry = r.mesh_symmetry.or(d.mesh_symmetry);
            let symmetric = r.symmetric.or(d.symmetric).unwrap_or(false);
            if symmetric && mesh_symmetry.is_none() {
                return Err(err(format!(
                    "run '{name}': symmetric = true needs mesh_symmetry = k (the order of the \
                     rotation to keep)"
                )));
            }
            if symmetric && solver != SolverKind::Newton {
                return Err(err(format!(
                    "run '{name}': symmetric = true needs solver = \"newton\""
                )));
            }
            let spec = FoldSpec {
                apertures,
                material,
                mesh: MeshInput::Sphere {
                    r2: run_r2,
                    seed: self.mesh.seed,
                    symmetry: mesh_symmetry,
                },
                pathway: PathwayOptions {
                    dv,
                    backward: r.backward.or(d.backward).unwrap_or(false),
                    jitter,
                    seed: r.seed.or(d.seed).unwrap_or(1),
                    solver,
                    tolerances,
                    save,
                    contact: contact.then(crate::contact::ContactOptions::default),
                    to_min_volume: to_min_volume.then(crate::pathway::MinVolumeOptions::default),
                    area_barrier: match pick(&r.area_barrier, &d.area_barrier) {
                        Some(0.0) => None,
                        Some(t) => Some(t),
                        None => Some(crate::model::barrier::DEFAULT_AREA_BARRIER),
                    },
                    symmetry: symmetric.then_some(mesh_symmetry).flatten(),
                    ..Default::default()
                },
                seed_shape,
                out: data.join(&self.name).join(&name),
            };
            out.push((name, spec));
        }
        Ok(out)
    }
}

/// Parse a scene's TOML text into `T`; the error is one line naming the line and column and
/// what is wrong ("line 7, column 1: unknown field `bogus`, expected one of ..."), without
/// the source excerpt the TOML parser adds.
pub(crate) fn from_toml<T: serde::de::DeserializeOwned>(
    text: &str,
) -> std::result::Result<T, String> {
    toml::from_str(text).map_err(|e: toml::de::Error| {
        let what = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
        match e.span() {
            Some(span) => {
                let before = &text[..span.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
                format!("line {line}, column {column}: {what}")
            }
            None => what,
        }
    })
}

/// Check a mesh size (R0/a)^2 named `name` against the sphere builder's range; the error is
/// the reason, for the caller to place.
pub(crate) fn check_r2(name: &str, r2: f64) -> std::result::Result<(), String> {
    use crate::mesh::sphere::{MAX_R2, MIN_R2};
    if !(r2.is_finite() && (MIN_R2..=MAX_R2).contains(&r2)) {
        return Err(format!("{name} = {r2} must lie in [{MIN_R2}, {MAX_R2}]"));
    }
    Ok(())
}

/// Check solver tolerances: finite, positive (a residual of exactly 0 is below rounding) and
/// kkt below 1 (the residual is relative, so 1 accepts anything).
pub(crate) fn check_tolerances(t: &Tolerances) -> std::result::Result<(), String> {
    if !(t.kkt.is_finite() && t.kkt > 0.0 && t.kkt < 1.0) {
        return Err(format!("kkt_tol = {} must lie in (0, 1)", t.kkt));
    }
    if !(t.volume.is_finite() && t.volume > 0.0 && t.volume < 1.0) {
        return Err(format!("vol_tol = {} must lie in (0, 1)", t.volume));
    }
    Ok(())
}

/// Stamp of a resolved fold: a hash of its spec and the package version (hex).
pub fn stamp(spec: &FoldSpec) -> String {
    stamp_of(&serde_json::to_string(spec).unwrap_or_default())
}

/// FNV-1a (64 bits, hex) of `json` followed by the package version: the stamp of a resolved
/// spec, shared by fold runs and phase-diagram points.
pub(crate) fn stamp_of(json: &str) -> String {
    let bytes: Vec<u8> = json
        .bytes()
        .chain(env!("CARGO_PKG_VERSION").bytes())
        .collect();
    format!("{:016x}", crate::render::fnv1a64(&bytes))
}

/// True if `spec.out` holds a complete run whose stamp equals `stamp`, with every shape file the
/// spec asks for (a checkout carries the small CSV/JSON results but not the shapes, which are
/// then recomputed).
pub fn up_to_date(spec: &FoldSpec, stamp: &str) -> bool {
    let dir = &spec.out;
    // A sweep that gave up (repeated unconverged steps) never reaches its last volumes: only the
    // shapes up to the furthest forward volume it solved can exist.
    let reached = furthest_forward_dv(&dir.join("pathway.csv")).unwrap_or(f64::INFINITY);
    let shapes_present = spec
        .pathway
        .save
        .iter()
        .filter(|&&dv| dv <= reached + 1e-9)
        .all(|&dv| {
            dir.join("shapes")
                .join(format!("forward_{}.ply", crate::pathway::dv_label(dv)))
                .exists()
        });
    std::fs::read_to_string(dir.join("stamp"))
        .map(|s| s.trim() == stamp)
        .unwrap_or(false)
        && dir.join("run.json").exists()
        && shapes_present
}

/// Largest forward `dv` in a pathway.csv (None if unreadable).
fn furthest_forward_dv(path: &Path) -> Option<f64> {
    let mut r = csv::Reader::from_path(path).ok()?;
    let h = r.headers().ok()?.clone();
    let di = h.iter().position(|c| c == "direction")?;
    let vi = h.iter().position(|c| c == "dv")?;
    let mut best: Option<f64> = None;
    for rec in r.records() {
        let rec = rec.ok()?;
        if rec.get(di) == Some("forward") {
            let v: f64 = rec.get(vi)?.parse().ok()?;
            best = Some(best.map_or(v, |b: f64| b.max(v)));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quick_volumes_keep_a_seeded_runs_range() {
        let coarse = parse_volumes("0:0.35:0.025").unwrap();
        let own = parse_volumes("0.2:0.35:0.01").unwrap();
        let v = clip_volumes(&coarse, &own);
        assert_eq!(v.first().copied(), Some(0.2));
        assert!((v.last().unwrap() - 0.35).abs() < 1e-12);
        assert!(v.windows(2).all(|w| w[1] > w[0]));
        let own = parse_volumes("0:0.2:0.01").unwrap();
        let v = clip_volumes(&coarse, &own);
        assert!(v[0] == 0.0 && (v.last().unwrap() - 0.2).abs() < 1e-12 && v.len() == 9);
        let down = vec![0.38, 0.37, 0.36, 0.35];
        let v = clip_volumes(&coarse, &down);
        assert_eq!(v.first().copied(), Some(0.38));
        assert!(v.windows(2).all(|w| w[1] < w[0]));
    }

    #[test]
    fn scenes_resolve_with_defaults_quick_mode_and_grid() {
        let text = r#"
name = "t"
[mesh]
r2 = 592.4
[quick]
r2 = 20.0
dv = "0:0.35:0.05"
[defaults]
dv = "0:0.35:0.01"
save = [0.16, 0.35]
[grid]
f = [0.01, 0.1]
gamma = [1000.0]
[[run]]
name = "a"
gamma = 7000
f = 0.01
psi = 1
area = 0.25
"#;
        let scene: Scene = toml::from_str(text).unwrap();
        let full = scene
            .resolve(Path::new("t.toml"), false, Path::new("d"))
            .unwrap();
        assert_eq!(full.len(), 3);
        let (name, a) = &full[0];
        assert_eq!(name, "a");
        assert_eq!(a.pathway.dv.len(), 36);
        assert_eq!(a.pathway.save, vec![0.16, 0.35]);
        assert_eq!(a.out, Path::new("d/t/a"));
        let quick = scene
            .resolve(Path::new("t.toml"), true, Path::new("d"))
            .unwrap();
        assert_eq!(quick[0].1.pathway.dv.len(), 8);
        assert_eq!(
            quick[0].1.pathway.save,
            vec![0.35],
            "0.16 is not on the coarse sweep"
        );
        assert!(matches!(quick[0].1.mesh, MeshInput::Sphere { r2, .. } if r2 == 20.0));
        assert_eq!(full[1].0, "f0.01_g1000");
        // A run's own r2 is used, and scaled by quick.r2 / mesh.r2 in quick mode.
        let sized: Scene =
            toml::from_str(&text.replace("name = \"a\"", "name = \"a\"\nr2 = 1044.6")).unwrap();
        let f = sized
            .resolve(Path::new("t.toml"), false, Path::new("d"))
            .unwrap();
        assert!(matches!(f[0].1.mesh, MeshInput::Sphere { r2, .. } if r2 == 1044.6));
        assert!(matches!(f[1].1.mesh, MeshInput::Sphere { r2, .. } if r2 == 592.4));
        let q = sized
            .resolve(Path::new("t.toml"), true, Path::new("d"))
            .unwrap();
        assert!(
            matches!(q[0].1.mesh, MeshInput::Sphere { r2, .. } if (r2 - 1044.6 * 20.0 / 592.4).abs() < 1e-9)
        );
        assert_ne!(stamp(&full[0].1), stamp(&quick[0].1));
        assert_eq!(stamp(&full[0].1), stamp(&full[0].1));
    }

    #[test]
    fn bad_scenes_are_named() {
        let bad = |t: &str| {
            let s: std::result::Result<Scene, _> = toml::from_str(t);
            match s {
                Err(e) => e.to_string(),
                Ok(s) => s
                    .resolve(Path::new("x.toml"), false, Path::new("d"))
                    .unwrap_err()
                    .to_string(),
            }
        };
        assert!(bad("name='x'\n[mesh]\nr2=20\n[[run]]\nf=0.1\n").contains("no gamma"));
        assert!(bad("name='x'\n[mesh]\nr2=20\n[[run]]\nf=2\ngamma=3\n").contains("f = 2"));
        assert!(
            bad("name='x'\n[mesh]\nr2=20\n[[run]]\nf=0.1\ngamma=3\nbogus=1\n").contains("bogus")
        );
        assert!(bad("name='x'\n[mesh]\nr2=20\n[[run]]\nname='a'\nf=0.1\ngamma=3\n[[run]]\nname='a'\nf=0.1\ngamma=3\n")
            .contains("two runs"));
        assert!(
            bad("name='x'\n[mesh]\nr2=20\n[[run]]\nf=0.1\ngamma=3\nsymmetric=true\n")
                .contains("needs mesh_symmetry")
        );
        assert!(bad(
            "name='x'\n[mesh]\nr2=20\n[[run]]\nf=0.1\ngamma=3\nmesh_symmetry=3\nsymmetric=true\nsolver='cg-penalty'\n"
        )
        .contains("needs solver"));
    }
}
