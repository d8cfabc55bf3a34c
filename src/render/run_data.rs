//! A `fold` run directory read back for plotting: `run.json`, the pathway rows of
//! `pathway.csv`, and the saved shapes of `shapes/` analysed with [`Analyzer`].
//!
//! The pathway of a run is the sequence of rows marked `on_pathway` (the lower-energy branch
//! where a backward sweep solved the same volume), in order of Delta V/V0. Unconverged rows are
//! kept and flagged, never dropped or hidden: figures draw them with hollow markers.
//!
//! Saved shapes are found by listing `shapes/` (`<direction>_<dv>.ply`, see
//! [`crate::pathway::dv_label`]); where both sweeps saved a shape at one volume, the one on the
//! pathway is used. A run directory without saved shapes (or without `shapes/` at all, as for
//! run directories committed without their PLY files) has no shapes: figures then draw their
//! plots without insets and say so.

use crate::analysis::{Analyzer, ApertureLayout, Descriptors};
use crate::aperture::ApertureSpec;
use crate::error::{Error, Result};
use crate::mesh::{ply, Mesh, Topology};
use crate::rundir::{Row, RunInfo};
use std::path::{Path, PathBuf};

/// Two volumes closer than this are the same volume (the pathway matches saves to the sweep
/// within 1e-9 too).
const SAME_DV: f64 = 1e-9;

/// A run directory's metadata and pathway table.
#[derive(Clone, Debug)]
pub struct RunData {
    /// The directory as given.
    pub dir: PathBuf,
    pub info: RunInfo,
    /// Every row of pathway.csv, in file order.
    pub rows: Vec<Row>,
}

/// One saved shape file of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct SavedShape {
    /// `forward` or `backward`.
    pub direction: String,
    /// Target Delta V/V0 from the file name.
    pub dv: f64,
    pub path: PathBuf,
    /// Whether the pathway row of this direction and volume converged (`None`: no such row).
    pub converged: Option<bool>,
}

/// A saved shape with its descriptors.
#[derive(Clone, Debug)]
pub struct ShapeData {
    pub saved: SavedShape,
    /// The deformed mesh (positions of the shape, faces and labels of the rest mesh).
    pub mesh: Mesh,
    pub descriptors: Descriptors,
}

impl RunData {
    /// Read `run.json` and `pathway.csv` of `dir`.
    pub fn read(dir: &Path) -> Result<RunData> {
        let info_path = dir.join("run.json");
        let text = std::fs::read_to_string(&info_path).map_err(|e| Error::io(&info_path, e))?;
        let info: RunInfo = serde_json::from_str(&text).map_err(|e| {
            Error::io(
                &info_path,
                std::io::Error::new(std::io::ErrorKind::InvalidData, e),
            )
        })?;
        let csv_path = dir.join("pathway.csv");
        let mut reader = csv::Reader::from_path(&csv_path)
            .map_err(|e| Error::io(&csv_path, std::io::Error::other(e)))?;
        let mut rows = Vec::new();
        for (i, rec) in reader.deserialize::<Row>().enumerate() {
            let row = rec.map_err(|e| {
                Error::io(
                    &csv_path,
                    std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        format!("row {}: {e}", i + 1),
                    ),
                )
            })?;
            rows.push(row);
        }
        if rows.is_empty() {
            return Err(Error::io(
                &csv_path,
                std::io::Error::new(std::io::ErrorKind::InvalidData, "no pathway rows"),
            ));
        }
        Ok(RunData {
            dir: dir.to_path_buf(),
            info,
            rows,
        })
    }

    /// The pathway: rows with `on_pathway`, sorted by Delta V/V0, one per volume (if two rows
    /// of one volume are both marked, the forward one is kept).
    pub fn pathway(&self) -> Vec<&Row> {
        let mut rows: Vec<&Row> = self.rows.iter().filter(|r| r.on_pathway).collect();
        rows.sort_by(|a, b| {
            a.dv.total_cmp(&b.dv)
                .then_with(|| (a.direction != "forward").cmp(&(b.direction != "forward")))
        });
        rows.dedup_by(|later, earlier| (later.dv - earlier.dv).abs() < SAME_DV);
        rows
    }

    /// The pathway row at volume `dv` (see [`RunData::pathway`]).
    pub fn pathway_row(&self, dv: f64) -> Option<&Row> {
        self.pathway()
            .into_iter()
            .find(|r| (r.dv - dv).abs() < SAME_DV)
    }

    /// "γ = 7000, f = 0.01": the run's material, for legends and headers.
    pub fn label(&self) -> String {
        format!(
            "γ = {}, f = {}",
            self.info.material.gamma, self.info.material.f
        )
    }

    /// The aperture layout of colpi runs (`None` for a homogeneous shell or caps, whose
    /// apertures have no equatorial span `phi_ap`).
    pub fn layout(&self) -> Result<Option<ApertureLayout>> {
        match &self.info.apertures {
            ApertureSpec::Colpi { n, area, .. } => Ok(Some(ApertureLayout::colpi(*n, *area)?)),
            ApertureSpec::None | ApertureSpec::Caps { .. } => Ok(None),
        }
    }

    /// The saved shapes, one per volume (the pathway's direction where both sweeps saved one),
    /// sorted by Delta V/V0. Empty if there is no `shapes/` directory.
    pub fn saved_shapes(&self) -> Result<Vec<SavedShape>> {
        let dir = self.dir.join("shapes");
        if !dir.is_dir() {
            return Ok(Vec::new());
        }
        let mut all = Vec::new();
        for entry in std::fs::read_dir(&dir).map_err(|e| Error::io(&dir, e))? {
            let entry = entry.map_err(|e| Error::io(&dir, e))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(stem) = name.strip_suffix(".ply") else {
                continue;
            };
            let Some((direction, dv)) = stem.split_once('_') else {
                continue;
            };
            let (Ok(dv), true) = (
                dv.parse::<f64>(),
                direction == "forward" || direction == "backward",
            ) else {
                continue;
            };
            let converged = self
                .rows
                .iter()
                .find(|r| r.direction == direction && (r.dv - dv).abs() < SAME_DV)
                .map(|r| r.converged);
            all.push(SavedShape {
                direction: direction.to_string(),
                dv,
                path: entry.path(),
                converged,
            });
        }
        // One per volume: the pathway's direction first, then forward.
        let pathway = self.pathway();
        let preferred = |s: &SavedShape| {
            pathway
                .iter()
                .find(|r| (r.dv - s.dv).abs() < SAME_DV)
                .is_some_and(|r| r.direction == s.direction)
        };
        all.sort_by(|a, b| {
            a.dv.total_cmp(&b.dv)
                .then_with(|| preferred(b).cmp(&preferred(a)))
                .then_with(|| (a.direction != "forward").cmp(&(b.direction != "forward")))
        });
        all.dedup_by(|later, earlier| (later.dv - earlier.dv).abs() < SAME_DV);
        Ok(all)
    }

    /// The rest mesh (`rest.ply`, with labels), its topology and an [`Analyzer`] for it. Runs
    /// without colpi are analysed with one aperture spanning the whole equator: the band,
    /// curvature and bounding box do not depend on the layout, and the aperture length is not
    /// used for them.
    pub fn analyzer(&self) -> Result<(Mesh, Topology, Analyzer)> {
        let path = self.dir.join("rest.ply");
        let rest = ply::read(&path)?;
        let topo = Topology::new(&rest)?;
        let layout = match self.layout()? {
            Some(l) => l,
            None => ApertureLayout::new(1, 2.0 * std::f64::consts::PI)?,
        };
        let analyzer = Analyzer::new(&rest, &topo, layout)?;
        Ok((rest, topo, analyzer))
    }

    /// Read and analyse the saved shapes `which` (from [`RunData::saved_shapes`]).
    pub fn shapes(&self, which: &[SavedShape]) -> Result<Vec<ShapeData>> {
        if which.is_empty() {
            return Ok(Vec::new());
        }
        let (rest, _topo, analyzer) = self.analyzer()?;
        which
            .iter()
            .map(|s| {
                let shape = ply::read(&s.path)?;
                if shape.positions.len() != rest.positions.len() || shape.faces != rest.faces {
                    return Err(Error::Mismatch(format!(
                        "{}: {} vertices and {} faces, the rest mesh has {} and {} (or other faces)",
                        s.path.display(),
                        shape.positions.len(),
                        shape.faces.len(),
                        rest.positions.len(),
                        rest.faces.len()
                    )));
                }
                let descriptors = analyzer.describe(&shape.positions)?;
                let mut mesh = rest.clone();
                mesh.positions = shape.positions;
                Ok(ShapeData {
                    saved: s.clone(),
                    mesh,
                    descriptors,
                })
            })
            .collect()
    }
}

/// At most `max` of `items`, evenly spread over the list and always including the first and
/// the last (all of them if there are no more than `max`).
pub fn spread<T: Clone>(items: &[T], max: usize) -> Vec<T> {
    let n = items.len();
    if n <= max || max == 0 {
        return if max == 0 { Vec::new() } else { items.to_vec() };
    }
    if max == 1 {
        return vec![items[n - 1].clone()];
    }
    let mut picked: Vec<usize> = (0..max)
        .map(|k| ((k * (n - 1)) as f64 / (max - 1) as f64).round() as usize)
        .collect();
    picked.dedup();
    picked.into_iter().map(|i| items[i].clone()).collect()
}

#[cfg(test)]
mod tests {
    use super::spread;

    #[test]
    fn spread_keeps_ends_and_count() {
        let v: Vec<usize> = (0..36).collect();
        assert_eq!(spread(&v, 5), vec![0, 9, 18, 26, 35]);
        assert_eq!(spread(&v[..3], 5), vec![0, 1, 2]);
        assert_eq!(spread(&v, 1), vec![35]);
        assert!(spread(&v, 0).is_empty());
    }
}
