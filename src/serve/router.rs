//! The router: routes, the layer every request passes ([`super::front`]:
//! request ids, CORS, logging, the deadline, JSON error bodies) and the
//! handlers' shared state.

use super::Config;
use super::error::{ApiError, ServeError};
use super::front::{Front, FrontLayer};
use super::handlers::{healthz, list, manifest, poster, raw, raw_now, stream};
use super::library::Library;
use super::state::AppState;
use super::web;
use crate::routes;
use axum::Router;
use axum::http::{Method, Request, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::future::RouteFuture;
use axum::routing::get;
use futures_util::future::Either;
use std::convert::Infallible;
use std::future::Ready;
use std::path::Path;
use std::sync::Arc;
use std::task::{Context, Poll};
use tower::{Layer, Service};

/// The server's service: the router, with the raw-file route's fast path
/// in front of it, inside the layer every request passes.
pub type App = Front<Dispatch>;

/// Answers `GET` and `HEAD /archives/FILE` that need no waiting (the
/// archive and the range cached: [`raw_now`]) without the router; every
/// other request goes through the router, as do raw-file requests that
/// must wait (a first open, a block-cache miss).
#[derive(Clone)]
pub struct Dispatch {
    state: AppState,
    router: Router,
}

impl<B> Service<Request<B>> for Dispatch
where
    B: axum::body::HttpBody<Data = bytes::Bytes> + Send + 'static,
    B::Error: Into<axum::BoxError>,
{
    type Response = Response;
    type Error = Infallible;
    type Future = Either<Ready<Result<Response, Infallible>>, RouteFuture<Infallible>>;

    fn poll_ready(&mut self, _: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        Poll::Ready(Ok(()))
    }

    fn call(&mut self, req: Request<B>) -> Self::Future {
        if let Some(res) = self.now(&req) {
            return Either::Left(std::future::ready(Ok(res)));
        }
        Either::Right(self.router.call(req))
    }
}

impl Dispatch {
    fn now<B>(&self, req: &Request<B>) -> Option<Response> {
        let m = req.method();
        if m != Method::GET && m != Method::HEAD {
            return None;
        }
        // One plain path segment: what the router's `{file}` would match,
        // less percent-encoding (the router decodes it).
        let file = req.uri().path().strip_prefix(crate::routes::FILE_PREFIX)?;
        if file.is_empty() || file.contains(['/', '%']) {
            return None;
        }
        Some(match raw_now(&self.state, file, m, req.headers())? {
            Ok(res) => res,
            Err(e) => e.into_response(),
        })
    }
}

/// The app for `dir`, with the default request timeout.
pub fn app(dir: &Path) -> Result<App, ServeError> {
    router(dir, &Config::default())
}

/// The app for `dir` with `config`'s timeouts. The front layer wraps the
/// whole router once, not each route (`Router::layer` would wrap every
/// route's boxed service and clone it per request: three boxes and three
/// clones more per request, measured with a malloc probe).
pub fn router(dir: &Path, config: &Config) -> Result<App, ServeError> {
    Ok(FrontLayer::new(config.request_timeout).layer(dispatch(dir, config)?))
}

fn dispatch(dir: &Path, config: &Config) -> Result<Dispatch, ServeError> {
    let library = Library::new(dir, config.cache_bytes).map_err(|source| ServeError::Dir {
        path: dir.to_path_buf(),
        source,
    })?;
    let state = AppState {
        library: Arc::new(library),
    };
    let routes: Router = Router::new()
        .route("/", get(web::index))
        .route("/{file}", get(web::file))
        .route("/vendor/zstd/{file}", get(web::vendored))
        .route("/examples/{file}", get(web::example))
        .route(routes::HEALTH, get(healthz))
        .route(routes::LIST, get(list))
        .route(routes::pattern::MANIFEST, get(manifest))
        .route(routes::pattern::STREAM, get(stream))
        .route(routes::pattern::POSTER, get(poster))
        .route(routes::pattern::FILE, get(raw))
        .fallback(fallback)
        .method_not_allowed_fallback(method_not_allowed)
        .with_state(state.clone());
    Ok(Dispatch {
        state,
        router: routes,
    })
}

pub(super) async fn fallback() -> ApiError {
    ApiError::not_found("no such route")
}

pub(super) async fn method_not_allowed() -> ApiError {
    ApiError::new(StatusCode::METHOD_NOT_ALLOWED, "method not allowed")
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::body::Body;
    use tower::ServiceExt;

    async fn parts(res: Response) -> (StatusCode, axum::http::HeaderMap, bytes::Bytes) {
        let (p, body) = res.into_parts();
        let body = axum::body::to_bytes(body, usize::MAX).await.expect("body");
        (p.status, p.headers, body)
    }

    /// Once an archive is cached, the fast path answers its raw-file
    /// requests, byte for byte and header for header what the router's
    /// handler answers; what it must not answer goes on to the router.
    #[tokio::test]
    async fn the_raw_fast_path_answers_as_the_router_does() {
        let dir = tempfile::tempdir().expect("tempdir");
        let fixture =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("format-spec/fixtures/tetra-edge-v1.0.lfm");
        std::fs::copy(&fixture, dir.path().join("t.lfm")).expect("copy");
        let d = dispatch(dir.path(), &Config::default()).expect("dispatch");
        let req = |method: Method, uri: &str, hs: &[(&str, &str)]| {
            let mut b = Request::builder().method(method).uri(uri);
            for (k, v) in hs {
                b = b.header(*k, *v);
            }
            b.body(Body::empty()).expect("request")
        };
        let get = |hs: &[(&str, &str)]| req(Method::GET, "/archives/t.lfm", hs);
        // Not cached yet: left to the router, which opens it.
        assert!(d.now(&get(&[])).is_none());
        let first = parts(
            d.router
                .clone()
                .oneshot(get(&[]))
                .await
                .expect("infallible"),
        )
        .await;
        assert_eq!(first.0, StatusCode::OK);
        let etag = first.1[axum::http::header::ETAG]
            .to_str()
            .expect("etag")
            .to_string();
        type Case<'a> = (Method, &'a str, Vec<(&'a str, &'a str)>);
        let cases: Vec<Case> = vec![
            (Method::GET, "/archives/t.lfm", vec![]),
            (Method::HEAD, "/archives/t.lfm", vec![]),
            (
                Method::GET,
                "/archives/t.lfm",
                vec![("range", "bytes=0-99")],
            ),
            (
                Method::GET,
                "/archives/t.lfm",
                vec![("range", "bytes=-100")],
            ),
            (
                Method::GET,
                "/archives/t.lfm",
                vec![("range", "bytes=2800-")],
            ),
            (
                Method::GET,
                "/archives/t.lfm",
                vec![("range", "bytes=10-5")],
            ),
            (
                Method::GET,
                "/archives/t.lfm",
                vec![("range", "bytes=0-9,100-109")],
            ),
            (
                Method::GET,
                "/archives/t.lfm",
                vec![("if-none-match", etag.as_str())],
            ),
            (
                Method::GET,
                "/archives/t.lfm",
                vec![("range", "bytes=0-9"), ("if-range", "\"other\"")],
            ),
            (Method::GET, "/archives/t.bin", vec![]),
        ];
        for (method, uri, hs) in &cases {
            // The router first: it also fills the block cache for a range.
            let routed = parts(
                d.router
                    .clone()
                    .oneshot(req(method.clone(), uri, hs))
                    .await
                    .expect("infallible"),
            )
            .await;
            let fast = d
                .now(&req(method.clone(), uri, hs))
                .unwrap_or_else(|| panic!("{method} {uri} {hs:?} left to the router"));
            let fast = parts(fast).await;
            let mut routed = routed;
            // The router sets the length of a body whose size it knows
            // (hyper writes the same from the body itself), except on a 304,
            // where the front layer takes it off.
            let len = axum::http::header::CONTENT_LENGTH;
            if !fast.1.contains_key(&len)
                && let Some(v) = routed.1.remove(&len)
            {
                assert_eq!(v, routed.2.len().to_string());
            }
            if routed.0 == StatusCode::NOT_MODIFIED {
                assert!(!fast.1.contains_key(&len));
            }
            assert_eq!(fast, routed, "{method} {uri} {hs:?}");
        }
        // Left to the router: other methods, percent-encoding, a name not cached.
        for r in [
            req(Method::POST, "/archives/t.lfm", &[]),
            req(Method::GET, "/archives/t%2Elfm", &[]),
            req(Method::GET, "/archives/u.lfm", &[]),
            req(Method::GET, "/archives/", &[]),
            req(Method::GET, "/archives/t.lfm/x", &[]),
        ] {
            assert!(d.now(&r).is_none(), "{} {}", r.method(), r.uri());
        }
    }
}
