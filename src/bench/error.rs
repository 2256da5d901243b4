//! What stops the report or the bench.

use crate::capture::CaptureError;

/// What can stop a report or the bench.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BenchError {
    /// Encoding a variant failed.
    #[error(transparent)]
    Encode(#[from] crate::encode::EncodeError),
    /// A photo could not be read.
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// An image could not be encoded as PNG.
    #[error("{name}: cannot encode the PNG: {source}")]
    Image {
        /// The file it was for.
        name: String,
        /// The encoder's reason.
        #[source]
        source: image::ImageError,
    },
    /// A plot could not be drawn.
    #[error("{name}: cannot draw the plot: {why}")]
    Plot {
        /// The file it was for.
        name: String,
        /// The plotting library's reason.
        why: String,
    },
    /// A photo codec's tool failed or is missing.
    #[error("photo baseline {codec}: {why}")]
    PhotoCodec {
        /// The codec.
        codec: &'static str,
        /// What failed.
        why: String,
    },
    /// The 8-bit variant's model did not survive the archive round trip
    /// (measuring the unquantised model instead would be silent and wrong).
    #[error("8-bit archive round trip: {0}")]
    RoundTrip(String),
}

/// Result alias of this module.
pub type Result<T, E = BenchError> = std::result::Result<T, E>;
