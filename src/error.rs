//! The library's error type: every variant names the thing that is wrong.

use std::path::PathBuf;

/// Errors raised by the pollen library. Each carries enough context (file, element, parameter)
/// for a one-line message that tells the user what to fix.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A physical or numerical parameter is outside its allowed range.
    #[error("invalid parameter {name} = {value}: {reason}")]
    Parameter {
        name: &'static str,
        value: String,
        reason: String,
    },
    /// A mesh is not a closed, consistently oriented, manifold triangulation of a sphere.
    #[error("invalid mesh: {0}")]
    Mesh(String),
    /// A PLY file could not be parsed.
    #[error("{path}: {reason}")]
    Ply { path: PathBuf, reason: String },
    /// Two meshes that should share a topology do not.
    #[error("mesh mismatch: {0}")]
    Mismatch(String),
    /// A scene file is malformed or asks for something impossible.
    #[error("scene {path}: {reason}")]
    Scene { path: PathBuf, reason: String },
    /// A numerical failure (non-finite value, singular system) that the caller must not ignore.
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// A sweep directory (`pollen plan`, `run-task`, `collect`) is inconsistent: a plan made by
    /// another version, a task index outside the plan, a result that does not belong to it.
    #[error("sweep {dir}: {reason}")]
    Sweep { dir: PathBuf, reason: String },
    /// An input/output failure, with the path it concerns. The cause is part of the message
    /// and deliberately not exposed as `source()`, so that error-chain printers (anyhow's
    /// `{:#}`) do not repeat it.
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
}

/// Result alias for the library.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Shorthand for a [`Error::Parameter`].
    pub fn param(name: &'static str, value: impl ToString, reason: impl Into<String>) -> Self {
        Error::Parameter {
            name,
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// Shorthand for an [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            cause: source,
        }
    }
}
