//! What can be wrong with an archive, and this module's result type.

use std::path::PathBuf;

/// Result alias of this module.
pub type Result<T, E = ArchiveError> = std::result::Result<T, E>;

/// What can be wrong with an archive. Messages name the chunk.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArchiveError {
    /// Not an lfm archive.
    #[error("not an lfm archive (bad magic bytes)")]
    BadMagic,
    /// A major version this reader does not know.
    #[error("unsupported archive version {major}.{minor} (this reader handles 1.x and 2.x)")]
    UnsupportedVersion {
        /// Major version found.
        major: u16,
        /// Minor version found.
        minor: u16,
    },
    /// The data ends before a structure is complete.
    #[error("truncated: the {what} needs {need} bytes, only {have} are present")]
    Truncated {
        /// Which structure.
        what: String,
        /// Bytes present.
        have: u64,
        /// Bytes needed.
        need: u64,
    },
    /// A checksum fails or a structure contradicts the spec.
    #[error("corrupt {what}: {why}")]
    Corrupt {
        /// Which chunk or structure.
        what: String,
        /// What is wrong.
        why: String,
    },
    /// A declared size is beyond what this reader accepts.
    #[error("{what}: declared size {size} exceeds the limit {limit}")]
    TooLarge {
        /// Which structure.
        what: String,
        /// Declared size.
        size: u64,
        /// The limit.
        limit: u64,
    },
    /// Reading the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        #[source]
        source: std::io::Error,
    },
    /// The model cannot be stored as it is (a non-finite value, a size out of range).
    #[error("{path}: not written: {why}")]
    NotWritable {
        /// The archive that was to be written.
        path: PathBuf,
        /// What is wrong with the model.
        why: String,
    },
    /// Writing failed.
    #[error(transparent)]
    Write(#[from] crate::fsio::WriteError),
}

impl ArchiveError {
    pub(crate) fn corrupt(what: impl Into<String>, why: impl Into<String>) -> Self {
        ArchiveError::Corrupt {
            what: what.into(),
            why: why.into(),
        }
    }
}
