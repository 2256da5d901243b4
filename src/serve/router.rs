//! The router: routes, the layer every request passes ([`super::front`]:
//! request ids, CORS, logging, the deadline, JSON error bodies) and the
//! handlers' shared state.

use super::Config;
use super::error::{ApiError, ServeError};
use super::front::FrontLayer;
use super::handlers::{healthz, list, manifest, raw, stream};
use super::library::Library;
use super::web;
use axum::Router;
use axum::http::StatusCode;
use axum::routing::get;
use std::path::Path;
use std::sync::Arc;

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    pub(super) library: Arc<Library>,
}

/// The router for `dir`, with the default request timeout.
pub fn app(dir: &Path) -> Result<Router, ServeError> {
    router(dir, &Config::default())
}

/// The router for `dir` with `config`'s timeouts.
pub fn router(dir: &Path, config: &Config) -> Result<Router, ServeError> {
    let library = Library::new(dir, config.cache_bytes).map_err(|source| ServeError::Dir {
        path: dir.to_path_buf(),
        source,
    })?;
    let state = AppState {
        library: Arc::new(library),
    };
    Ok(Router::new()
        .route("/", get(web::index))
        .route("/{file}", get(web::file))
        .route("/vendor/zstd/{file}", get(web::vendored))
        .route("/healthz", get(healthz))
        .route("/api/archives", get(list))
        .route("/api/archives/{name}", get(manifest))
        .route("/api/archives/{name}/stream", get(stream))
        .route("/archives/{file}", get(raw))
        .fallback(fallback)
        .method_not_allowed_fallback(method_not_allowed)
        .with_state(state)
        .layer(FrontLayer::new(config.request_timeout)))
}

pub(super) async fn fallback() -> ApiError {
    ApiError::not_found("no such route")
}

pub(super) async fn method_not_allowed() -> ApiError {
    ApiError::new(StatusCode::METHOD_NOT_ALLOWED, "method not allowed")
}
