//! The progressive archive (`format-spec/v2/spec.md`; 1.x read too): a header, a table of
//! contents, a manifest, the geometry, then term chunks in term-major order,
//! one per triangle-size group, each compressed on its own and checksummed.
//!
//! [`write()`] streams a [`Model`](crate::model::Model) to a file atomically. [`Decoder`] is the one
//! push decoder: bytes go in, in any slicing, and the manifest, the geometry
//! and each term's chunks come out as they complete; [`read_file`] and the
//! clients ([`crate::client`]: files in pieces, HTTP ranges, the stream) are
//! thin wrappers over it. Nothing here speaks HTTP.

mod assemble;
mod chunks;
mod decode;
pub mod format;
mod head;
mod layout;
mod parse;
mod quantise;
mod read;
mod validate;
mod writer;

pub use assemble::{Assembler, Status};
pub use chunks::{AtlasPlace, GeometryChunk, TermChunk, ViewPlace};
pub use decode::{Decoder, Event};
pub use format::{Header, TocEntry};
pub use head::read_head;
pub use layout::{GroupLayout, Layout};
pub use read::{read_bytes, read_file, read_stream};
pub use validate::{Inspection, Outcome, Validation, inspect_bytes, validate, validate_bytes};
pub use writer::{WriteInfo, write, write_to};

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

/// The manifest (a JSON object; unknown members are ignored on reading).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    /// What wrote the archive.
    pub generator: String,
    /// `edge` or `vertex`.
    pub partition: crate::model::Partition,
    /// Colour space of the maps.
    pub colour_space: String,
    /// View maps are view_res × view_res.
    pub view_res: u32,
    /// Texels per side of each group.
    pub size_classes: Vec<u32>,
    /// Terms stored.
    pub terms: u32,
    /// How terms were chosen.
    pub terms_rule: String,
    /// Histogram: luma terms → elements.
    pub terms_per_element: std::collections::BTreeMap<String, u64>,
    /// Quantisation of surface and view maps.
    pub quantisation: Quantisation,
    /// The source capture.
    pub capture: CaptureSummary,
    /// Σ rows × view_res² × 3: the resampled light field at 8-bit RGB.
    pub raw_resampled_bytes: u64,
    /// Σ width × height × 3 over the training photos.
    pub photo_bytes: u64,
}

/// How maps are quantised.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quantisation {
    /// Surface maps.
    pub surface: String,
    /// View maps.
    pub view: String,
}

/// A summary of the capture an archive was made from.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct CaptureSummary {
    /// Triangles.
    pub triangles: u64,
    /// Vertices.
    pub vertices: u64,
    /// Training photos.
    pub train_views: u64,
    /// Test photos.
    pub test_views: u64,
    /// Photo width.
    pub image_width: u32,
    /// Photo height.
    pub image_height: u32,
}
