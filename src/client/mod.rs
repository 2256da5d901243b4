//! The client side of an archive: where its bytes come from (a file read in
//! pieces, an HTTP host by byte ranges, lfm-serve's stream with ranges as
//! the fallback) and the progressive load policy that reads the head, then
//! one range per term, retrying what fails. `lfm render`, `lfm view`,
//! `eval URL` and `inspect URL` use it; the format itself is
//! [`crate::archive`], the URL scheme [`crate::routes`].

pub mod http;
pub mod loader;

pub use loader::{FileSource, LoadStatus, Progress, Source, StreamSource, Throttled};

use crate::archive::ArchiveError;

/// Result alias of this module.
pub type Result<T, E = ClientError> = std::result::Result<T, E>;

/// What can go wrong reading an archive from its source.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    /// The bytes arrived but are not a valid archive, or a file could not be read.
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    /// An HTTP read failed.
    #[error("{url}: {why}")]
    Http {
        /// The URL.
        url: String,
        /// What went wrong (status, connection, a bad Content-Range).
        why: String,
    },
}
