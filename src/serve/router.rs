//! The router: routes, layers (request ids, tracing, timeouts, JSON error
//! bodies) and the handlers' shared state.

use super::Config;
use super::deadline::DeadlineLayer;
use super::error::{ApiError, ServeError, json_error};
use super::handlers::{healthz, list, manifest, raw, stream};
use super::library::Library;
use super::web;
use axum::Router;
use axum::http::{HeaderValue, Request, StatusCode, header};
use axum::response::Response;
use axum::routing::get;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use tower_http::request_id::{
    MakeRequestId, PropagateRequestIdLayer, RequestId, SetRequestIdLayer,
};
use tower_http::trace::TraceLayer;

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    pub(super) library: Arc<Library>,
}

/// Request ids: a process-wide counter (unique per run, cheap, readable in logs).
#[derive(Clone, Default)]
pub(super) struct Counter(Arc<AtomicU64>);

impl MakeRequestId for Counter {
    fn make_request_id<B>(&mut self, _: &Request<B>) -> Option<RequestId> {
        let n = self.0.fetch_add(1, Ordering::Relaxed) + 1;
        HeaderValue::from_str(&format!("{n:08x}"))
            .ok()
            .map(RequestId::new)
    }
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
    let trace = TraceLayer::new_for_http()
        .make_span_with(|req: &Request<_>| {
            let id = req
                .headers()
                .get("x-request-id")
                .and_then(|v| v.to_str().ok())
                .unwrap_or("-");
            tracing::info_span!("request", id, method = %req.method(), uri = %req.uri())
        })
        // One line per response at info: status and latency, inside the span
        // that carries the request id.
        .on_response(tower_http::trace::DefaultOnResponse::new().level(tracing::Level::INFO));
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
        .layer(axum::middleware::map_response(json_errors))
        .layer(DeadlineLayer::new(config.request_timeout))
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(trace)
        .layer(SetRequestIdLayer::x_request_id(Counter::default()))
        .layer(cors()))
}

/// Any origin may read the archives (a viewer on another host, a CDN in
/// front): GET and HEAD with Range, and the validators and lengths a range
/// reader needs exposed.
fn cors() -> tower_http::cors::CorsLayer {
    use axum::http::Method;
    tower_http::cors::CorsLayer::new()
        .allow_origin(tower_http::cors::Any)
        .allow_methods([Method::GET, Method::HEAD, Method::OPTIONS])
        .allow_headers([
            header::RANGE,
            header::IF_NONE_MATCH,
            header::IF_MODIFIED_SINCE,
            header::IF_RANGE,
        ])
        .expose_headers([
            header::ETAG,
            header::CONTENT_RANGE,
            header::ACCEPT_RANGES,
            header::CONTENT_LENGTH,
            header::LAST_MODIFIED,
        ])
        .max_age(std::time::Duration::from_secs(3600))
}

/// Error responses that did not come from our handlers (extractor
/// rejections, timeouts) get the same JSON shape.
pub(super) async fn json_errors(res: Response) -> Response {
    let s = res.status();
    let is_json = res
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    if (s.is_client_error() || s.is_server_error())
        && !is_json
        && s != StatusCode::RANGE_NOT_SATISFIABLE
    {
        let (parts, body) = res.into_parts();
        let text = axum::body::to_bytes(body, 4096).await.unwrap_or_default();
        let text = String::from_utf8_lossy(&text);
        let msg = if text.trim().is_empty() {
            s.canonical_reason().unwrap_or("error").to_string()
        } else {
            text.trim().to_string()
        };
        let mut out = json_error(s, &msg);
        for (k, v) in parts.headers.iter() {
            if k != header::CONTENT_TYPE && k != header::CONTENT_LENGTH {
                out.headers_mut().insert(k.clone(), v.clone());
            }
        }
        return out;
    }
    res
}

pub(super) async fn fallback() -> ApiError {
    ApiError::not_found("no such route")
}

pub(super) async fn method_not_allowed() -> ApiError {
    ApiError::new(StatusCode::METHOD_NOT_ALLOWED, "method not allowed")
}
