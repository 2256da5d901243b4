//! The client side of an archive: where its bytes come from (a file read in
//! pieces, an HTTP host by byte ranges, lfm-serve's stream with ranges as
//! the fallback) and the progressive load policy that reads the head, then
//! one range per term, retrying what fails. `lfm render`, `lfm view`,
//! `eval URL` and `inspect URL` use it; the format itself is
//! [`crate::archive`], the URL scheme [`crate::routes`].

mod error;
pub mod http;
pub mod loader;

pub use error::{ClientError, Result};
pub use loader::{FileSource, LoadStatus, Progress, Source, StreamSource, Throttled};
