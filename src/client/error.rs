//! What can go wrong reading an archive from its source, and this module's
//! result type.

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
