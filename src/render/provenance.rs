//! The provenance sidecar `<stem>.json` of a figure: which code (git revision), which input
//! files (size and content hash) and which parameters produced it. Kept out of the picture
//! itself so that figure snapshots stay stable when only the provenance changes.

use super::figure::{fnv1a64, with_suffix, write_atomic, FigureOutput};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One input file of a figure.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputFile {
    /// The path as given by the caller.
    pub path: String,
    pub bytes: u64,
    /// FNV-1a 64-bit hash of the content, 16 hex digits.
    pub fnv1a64: String,
}

/// Everything recorded about how a figure was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// Figure name (e.g. "fig3_pathways").
    pub figure: String,
    /// `git rev-parse HEAD` in the working directory, or "unknown".
    pub git_revision: String,
    /// Whether the work tree had uncommitted changes outside `figures/` (`None` if git was
    /// unavailable).
    pub git_dirty: Option<bool>,
    /// The crate version that drew the figure.
    pub pollen_version: String,
    pub inputs: Vec<InputFile>,
    /// Free-form parameters (scene values, sweep settings, ...).
    pub parameters: serde_json::Value,
    /// FNV-1a hash of the figure's RGB raster, 16 hex digits, if recorded.
    pub rgb_fnv1a64: Option<String>,
}

impl Provenance {
    /// A record for figure `figure`, with the git revision of the current directory.
    pub fn new(figure: impl Into<String>) -> Self {
        let (git_revision, git_dirty) = git_state();
        Provenance {
            figure: figure.into(),
            git_revision,
            git_dirty,
            pollen_version: env!("CARGO_PKG_VERSION").to_string(),
            inputs: Vec::new(),
            parameters: serde_json::Value::Null,
            rgb_fnv1a64: None,
        }
    }

    /// Record an input file: reads it to measure and hash it.
    pub fn input(mut self, path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let content = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        self.inputs.push(InputFile {
            path: path.display().to_string(),
            bytes: content.len() as u64,
            fnv1a64: format!("{:016x}", fnv1a64(&content)),
        });
        Ok(self)
    }

    /// Set the free-form parameters.
    pub fn parameters(mut self, parameters: serde_json::Value) -> Self {
        self.parameters = parameters;
        self
    }

    /// Record the raster hash of what [`write_figure`](super::write_figure) wrote.
    pub fn output(mut self, out: &FigureOutput) -> Self {
        self.rgb_fnv1a64 = Some(format!("{:016x}", out.rgb_hash));
        self
    }

    /// Write `<stem>.json` (pretty-printed, atomically) and return its path.
    pub fn write(&self, stem: &Path) -> Result<PathBuf> {
        let path = with_suffix(stem, ".json");
        let mut text = serde_json::to_string_pretty(self)
            .map_err(|e| Error::Numerical(format!("provenance of {}: {e}", self.figure)))?;
        text.push('\n');
        write_atomic(&path, text.as_bytes())?;
        Ok(path)
    }
}

/// `(revision, dirty)` from git, or `("unknown", None)` if git or the repository is missing.
fn git_state() -> (String, Option<bool>) {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .stderr(std::process::Stdio::null())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match run(&["rev-parse", "HEAD"]) {
        Some(rev) if !rev.is_empty() => {
            // Changes under `figures/` (drawn figures and their sidecars, this stage's own
            // outputs) do not make the drawing code or its data dirty: without the exclusion,
            // redrawing one committed figure would mark every figure drawn after it.
            let dirty = run(&[
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ":(top)",
                ":(top,exclude)figures",
            ])
            .map(|s| !s.is_empty());
            (rev, dirty)
        }
        _ => ("unknown".to_string(), None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sidecar_records_inputs_and_parameters() {
        let dir =
            std::env::temp_dir().join(format!("pollen-render-provenance-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let input = dir.join("data.csv");
        std::fs::write(&input, b"foobar").expect("input");
        let stem = dir.join("fig.v1");
        let p = Provenance::new("test figure")
            .input(&input)
            .expect("input read")
            .parameters(serde_json::json!({"kb": 0.01, "levels": 3}));
        let path = p.write(&stem).expect("written");
        assert_eq!(path, dir.join("fig.v1.json"));
        let back: Provenance =
            serde_json::from_str(&std::fs::read_to_string(&path).expect("read")).expect("parse");
        assert_eq!(back, p);
        assert_eq!(back.inputs[0].bytes, 6);
        assert_eq!(back.inputs[0].fnv1a64, "85944171f73967e8");
        assert!(!back.git_revision.is_empty());
        assert!(Provenance::new("x").input(dir.join("missing")).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
