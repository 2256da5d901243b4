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
mod error;
pub mod format;
mod head;
mod inspect;
mod layout;
mod manifest;
mod parse;
mod quantise;
mod read;
mod validate;
mod writer;

pub use crate::model::{MapSource, ModelSource, TermMaps, TermRef};
pub use assemble::{Assembler, Status};
pub use chunks::{AtlasPlace, GeometryChunk, TermChunk, ViewPlace};
pub use decode::{Decoder, Event};
pub use error::{ArchiveError, Result};
pub use format::{Header, TocEntry};
pub use head::read_head;
pub use inspect::{Inspection, TermBytes, inspect_bytes};
pub use layout::{GroupLayout, Layout};
pub use manifest::{
    CaptureSummary, DefaultView, Manifest, POSTER_MAX_BYTES, POSTER_TYPES, Poster, Quantisation,
};
pub use read::{read_bytes, read_file, read_stream};
pub use validate::{Outcome, Validation, validate, validate_bytes};
pub use writer::{WriteInfo, write, write_source, write_to};
