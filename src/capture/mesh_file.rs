//! Reading a mesh file: OBJ or PLY, by its extension.

use super::{CaptureError, Mesh, Result, obj, ply};
use std::path::Path;

impl Mesh {
    /// Reads an OBJ or PLY file (chosen by extension) and validates it.
    pub fn read(path: &Path) -> Result<Mesh> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let bytes = std::fs::read(path).map_err(|e| CaptureError::io(path, e))?;
        match ext.as_deref() {
            Some("obj") => obj::parse(path, &bytes),
            Some("ply") => ply::parse(path, &bytes),
            _ => Err(CaptureError::parse(
                path,
                0,
                "unknown mesh format: expected a .obj or .ply file",
            )),
        }
    }
}
