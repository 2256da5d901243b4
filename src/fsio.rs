//! Atomic file output shared by every stage that writes files: a reader never
//! sees a half-written file, because data goes to a temporary file in the
//! destination's folder and is renamed into place only once complete.

use std::io::Write;
use std::path::{Path, PathBuf};

/// A failed write, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot write: {source}")]
pub struct WriteError {
    /// The file that could not be written.
    pub path: PathBuf,
    /// What the operating system said.
    #[source]
    pub source: std::io::Error,
}

fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Writes `bytes` to `path` atomically (temporary file in the same folder, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Streams output through `fill` into a temporary file that replaces `path` only on success.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    write_atomic_file(path, |f| {
        let mut buf = std::io::BufWriter::new(f);
        fill(&mut buf)?;
        buf.flush()
    })
}

/// Like [`write_atomic_with`], but hands out the file itself, for writers
/// that seek back to fill in a header once the body is written.
pub fn write_atomic_file(
    path: &Path,
    fill: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    let err = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".lfm-tmp-")
        .tempfile_in(parent_of(path))
        .map_err(err)?;
    fill(tmp.as_file_mut()).map_err(err)?;
    publish(tmp, path).map_err(err)
}

/// Makes the finished temporary file readable by others (tempfile creates it
/// 0600; outputs are meant to be served and shared), syncs and renames it.
fn publish(tmp: tempfile::NamedTempFile, path: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}
