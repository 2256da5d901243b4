//! `lfm-serve`: a folder of archives over HTTP (axum on tokio).
//!
//! Routes: `GET /api/archives` (listing), `GET /api/archives/{name}` (the
//! manifest), `GET /api/archives/{name}/stream?terms=K&rate=B` (a valid
//! archive prefix through term K, one chunk per flush, optionally throttled),
//! `GET|HEAD /archives/{name}.lfm` (the raw file with validators and byte
//! ranges, which is all a static host offers, so clients that use only it
//! work from nginx or a CDN too), `GET /` (the viewer) and `GET /healthz`.
//! Errors are JSON `{"error": "..."}` and never carry paths or internals.

mod body;
mod cache;
mod config;
mod conn;
mod disk;
mod error;
mod front;
mod handlers;
mod library;
pub mod ranges;
mod router;
mod runtime;
mod sendfile;
mod state;
mod web;

pub use config::{ARCHIVE_TYPE, Config, MIN_RATE};
pub use error::ServeError;
pub use front::Front;
pub use router::{App, Dispatch, app, router};
pub use runtime::{init_tracing, run, serve};
