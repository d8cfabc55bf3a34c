//! PLY input and output. (Stub: to be written.)

use super::Mesh;
use crate::error::Result;
use std::path::Path;

/// Encoding of a written PLY file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyFormat {
    BinaryLittleEndian,
    Ascii,
}

/// Read a PLY file (ASCII or binary, either endianness).
pub fn read(path: &Path) -> Result<Mesh> {
    let _ = path;
    todo!("ply::read")
}

/// Write a mesh (with region labels if it has them).
pub fn write(path: &Path, mesh: &Mesh, format: PlyFormat) -> Result<()> {
    let _ = (path, mesh, format);
    todo!("ply::write")
}
