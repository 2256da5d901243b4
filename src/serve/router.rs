//! The router: routes, the layer every request passes ([`super::front`]:
//! request ids, CORS, logging, the deadline, JSON error bodies) and the
//! handlers' shared state.

use super::Config;
use super::error::{ApiError, ServeError};
use super::front::{Front, FrontLayer};
use super::handlers::{healthz, list, manifest, raw, stream};
use super::library::Library;
use super::web;
use axum::Router;
use axum::http::StatusCode;
use axum::routing::get;
use std::path::Path;
use std::sync::Arc;
use tower::Layer;

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    pub(super) library: Arc<Library>,
}

/// The server's service: the router inside the layer every request passes.
pub type App = Front<Router>;

/// The app for `dir`, with the default request timeout.
pub fn app(dir: &Path) -> Result<App, ServeError> {
    router(dir, &Config::default())
}

/// The app for `dir` with `config`'s timeouts. The front layer wraps the
/// whole router once, not each route (`Router::layer` would wrap every
/// route's boxed service and clone it per request: three boxes and three
/// clones more per request, measured with a malloc probe).
pub fn router(dir: &Path, config: &Config) -> Result<App, ServeError> {
    let library = Library::new(dir, config.cache_bytes).map_err(|source| ServeError::Dir {
        path: dir.to_path_buf(),
        source,
    })?;
    let state = AppState {
        library: Arc::new(library),
    };
    let routes = Router::new()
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
        .with_state(state);
    Ok(FrontLayer::new(config.request_timeout).layer(routes))
}

pub(super) async fn fallback() -> ApiError {
    ApiError::not_found("no such route")
}

pub(super) async fn method_not_allowed() -> ApiError {
    ApiError::new(StatusCode::METHOD_NOT_ALLOWED, "method not allowed")
}
