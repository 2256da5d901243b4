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
mod conn;
mod library;
pub mod ranges;

pub use library::{Library, Meta, check_name};

use axum::Router;
use axum::extract::{Path as UrlPath, Query, State};
use axum::http::{HeaderMap, HeaderValue, Method, Request, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use body::Segment;
use bytes::Bytes;
use headers::{ETag, HeaderMapExt, LastModified};
use ranges::Plan;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tower_http::request_id::{
    MakeRequestId, PropagateRequestIdLayer, RequestId, SetRequestIdLayer,
};
use tower_http::trace::TraceLayer;

/// Media type of archives.
pub const ARCHIVE_TYPE: &str = "application/vnd.lfm";
/// Slowest throttle accepted (bytes/s): slower pieces would trip the stall timer.
pub const MIN_RATE: u64 = 1024;

/// Server settings.
#[derive(Debug, Clone)]
pub struct Config {
    /// The folder of archives.
    pub dir: PathBuf,
    /// Listen address (`host:port`; port 0 picks one).
    pub addr: String,
    /// Longest time to produce a response's headers.
    pub request_timeout: Duration,
    /// Longest a connection may wait on a read or write without progress.
    pub stall_timeout: Duration,
    /// How long in-flight responses may go on after SIGTERM or Ctrl-C.
    pub shutdown_grace: Duration,
}

impl Default for Config {
    fn default() -> Self {
        // 30 s to answer covers a cold disk; a minute without progress is a
        // dead client (nginx's send_timeout is 60 s); throttled streams can
        // outlast any grace, so shutdown waits 5 s and then drops them.
        Config {
            dir: PathBuf::from("."),
            addr: "127.0.0.1:8080".into(),
            request_timeout: Duration::from_secs(30),
            stall_timeout: Duration::from_secs(60),
            shutdown_grace: Duration::from_secs(5),
        }
    }
}

/// Errors starting or running the server.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The folder cannot be served.
    #[error("{path}: cannot serve this folder: {source}")]
    Dir {
        /// The folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The address is malformed or taken.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The server failed while running.
    #[error("server: {0}")]
    Io(#[from] std::io::Error),
}

/// An error answered to the client as JSON.
#[derive(Debug, Clone)]
pub struct ApiError {
    /// HTTP status.
    pub status: StatusCode,
    /// Message for the client: names what was asked for, never a path.
    pub message: String,
}

impl ApiError {
    fn new(status: StatusCode, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            message: message.into(),
        }
    }
    /// 400.
    pub fn bad_request(m: impl Into<String>) -> ApiError {
        Self::new(StatusCode::BAD_REQUEST, m)
    }
    /// 404.
    pub fn not_found(m: impl Into<String>) -> ApiError {
        Self::new(StatusCode::NOT_FOUND, m)
    }
    /// 422: the file exists but is not a readable archive.
    pub fn unprocessable(m: impl Into<String>) -> ApiError {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, m)
    }
    /// 503: the archive is incomplete.
    pub fn unavailable(m: impl Into<String>) -> ApiError {
        Self::new(StatusCode::SERVICE_UNAVAILABLE, m)
    }
    /// 500, logged with its cause; the client sees no detail.
    pub fn internal(e: impl std::fmt::Display) -> ApiError {
        tracing::error!(error = %e, "internal error");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal error")
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        json_error(self.status, &self.message)
    }
}

fn json_error(status: StatusCode, message: &str) -> Response {
    let body = serde_json::json!({ "error": message, "status": status.as_u16() });
    (status, axum::Json(body)).into_response()
}

type ApiResult<T> = Result<T, ApiError>;

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    library: Arc<Library>,
}

/// Request ids: a process-wide counter (unique per run, cheap, readable in logs).
#[derive(Clone, Default)]
struct Counter(Arc<AtomicU64>);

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
    let library = Library::new(dir).map_err(|source| ServeError::Dir {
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
        .route("/", get(index))
        .route("/healthz", get(healthz))
        .route("/api/archives", get(list))
        .route("/api/archives/{name}", get(manifest))
        .route("/api/archives/{name}/stream", get(stream))
        .route("/archives/{file}", get(raw))
        .fallback(fallback)
        .method_not_allowed_fallback(method_not_allowed)
        .with_state(state)
        .layer(axum::middleware::map_response(json_errors))
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            config.request_timeout,
        ))
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(trace)
        .layer(SetRequestIdLayer::x_request_id(Counter::default())))
}

/// Error responses that did not come from our handlers (extractor
/// rejections, timeouts) get the same JSON shape.
async fn json_errors(res: Response) -> Response {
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

async fn fallback() -> ApiError {
    ApiError::not_found("no such route")
}

async fn method_not_allowed() -> ApiError {
    ApiError::new(StatusCode::METHOD_NOT_ALLOWED, "method not allowed")
}

async fn index() -> Html<&'static str> {
    Html(include_str!("../../web/index.html"))
}

async fn healthz() -> axum::Json<serde_json::Value> {
    axum::Json(serde_json::json!({"status": "ok"}))
}

/// Runs blocking filesystem work off the async threads.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> ApiResult<T> + Send + 'static,
) -> ApiResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(ApiError::internal)?
}

async fn list(State(st): State<AppState>) -> ApiResult<Response> {
    let lib = Arc::clone(&st.library);
    let metas = blocking(move || lib.list()).await?;
    let items: Vec<serde_json::Value> = metas
        .iter()
        .map(|m| {
            serde_json::json!({
                "name": m.name,
                "bytes": m.len,
                "terms": m.header.terms,
                "triangles": m.manifest.as_ref().map(|x| x.capture.triangles),
                "etag": m.etag,
                "url": format!("/archives/{}.lfm", m.name),
                "stream": format!("/api/archives/{}/stream", m.name),
            })
        })
        .collect();
    let mut res = axum::Json(serde_json::json!({ "archives": items })).into_response();
    res.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(res)
}

async fn open(st: &AppState, name: String) -> ApiResult<library::Opened> {
    let lib = Arc::clone(&st.library);
    blocking(move || lib.open(&name)).await
}

async fn manifest(
    State(st): State<AppState>,
    UrlPath(name): UrlPath<String>,
) -> ApiResult<Response> {
    let o = open(&st, name.clone()).await?;
    let m = &o.meta;
    let terms: Vec<serde_json::Value> = (1..=m.header.terms as usize)
        .map(|k| serde_json::json!({"term": k, "prefix_bytes": m.prefix_end(k)}))
        .collect();
    let body = serde_json::json!({
        "name": m.name,
        "bytes": m.len,
        "etag": m.etag,
        "version": format!("{}.{}", m.header.major, m.header.minor),
        "terms": terms,
        "groups": m.header.groups,
        "chunks": m.toc.len(),
        "manifest": m.manifest,
    });
    let mut res = axum::Json(body).into_response();
    add_validators(res.headers_mut(), m)?;
    Ok(res)
}

fn add_validators(h: &mut HeaderMap, m: &Meta) -> ApiResult<()> {
    let etag: ETag = m.etag.parse().map_err(ApiError::internal)?;
    h.typed_insert(etag);
    h.typed_insert(LastModified::from(m.modified));
    Ok(())
}

/// `?terms=K&rate=BYTES_PER_SEC`.
#[derive(Debug, serde::Deserialize)]
struct StreamQuery {
    terms: Option<usize>,
    rate: Option<u64>,
}

async fn stream(
    State(st): State<AppState>,
    UrlPath(name): UrlPath<String>,
    Query(q): Query<StreamQuery>,
) -> ApiResult<Response> {
    if let Some(r) = q.rate
        && r < MIN_RATE
    {
        return Err(ApiError::bad_request(format!(
            "rate must be at least {MIN_RATE} bytes per second"
        )));
    }
    let o = open(&st, name).await?;
    let m = Arc::clone(&o.meta);
    let stored = m.header.terms as usize;
    let k = q.terms.unwrap_or(stored).min(stored);
    let end = m.prefix_end(k);
    // Frames end at the TOC's end and at every chunk's end.
    let mut breaks: Vec<u64> = vec![m.header.body_start()];
    breaks.extend(m.toc.iter().map(|e| e.end()).filter(|&e| e < end));
    let b = body::body(
        o.file,
        vec![Segment::File { start: 0, len: end }],
        q.rate,
        breaks,
    );
    let mut res = Response::new(b);
    let h = res.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(ARCHIVE_TYPE));
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(end));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    h.insert("x-lfm-terms", HeaderValue::from(k));
    // Proxies must not buffer a stream whose point is to arrive piece by piece.
    h.insert("x-accel-buffering", HeaderValue::from_static("no"));
    add_validators(h, &m)?;
    Ok(res)
}

async fn raw(
    State(st): State<AppState>,
    method: Method,
    headers: HeaderMap,
    UrlPath(file): UrlPath<String>,
) -> ApiResult<Response> {
    let Some(name) = file.strip_suffix(".lfm") else {
        return Err(ApiError::not_found(format!("no archive file {file:?}")));
    };
    let lib = Arc::clone(&st.library);
    let (name, hdrs) = (name.to_string(), headers.clone());
    let is_head = method == Method::HEAD;
    // Open, decide and, for a small range, read in one trip to the blocking
    // pool: per-request overhead is what limits small-range throughput.
    let (o, plan, small) = blocking(move || {
        let o = lib.open(&name)?;
        let etag: ETag = o.meta.etag.parse().map_err(ApiError::internal)?;
        let plan = ranges::plan(&hdrs, &etag, o.meta.modified, o.meta.len);
        let small = match &plan {
            Plan::Partial(r) if !is_head && r.end() - r.start() < body::PIECE => Some(
                body::read_exact_at(&o.file, *r.start(), r.end() - r.start() + 1)
                    .map_err(ApiError::internal)?,
            ),
            _ => None,
        };
        Ok((o, plan, small))
    })
    .await?;
    let m = Arc::clone(&o.meta);
    let file = o.file;
    let boundary = format!("lfm-{}", m.etag.trim_matches('"'));
    let (status, segments, length, ctype, range_hdr) = match &plan {
        Plan::NotModified => (StatusCode::NOT_MODIFIED, vec![], None, None, None),
        Plan::Unsatisfiable => (
            StatusCode::RANGE_NOT_SATISFIABLE,
            vec![],
            Some(0),
            None,
            Some(format!("bytes */{}", m.len)),
        ),
        Plan::Full => (
            StatusCode::OK,
            vec![Segment::File {
                start: 0,
                len: m.len,
            }],
            Some(m.len),
            Some(ARCHIVE_TYPE.to_string()),
            None,
        ),
        Plan::Partial(r) => (
            StatusCode::PARTIAL_CONTENT,
            vec![Segment::File {
                start: *r.start(),
                len: r.end() - r.start() + 1,
            }],
            Some(r.end() - r.start() + 1),
            Some(ARCHIVE_TYPE.to_string()),
            Some(format!("bytes {}-{}/{}", r.start(), r.end(), m.len)),
        ),
        Plan::Multi(rs) => {
            let mut segs = Vec::new();
            for r in rs {
                let part = format!(
                    "\r\n--{boundary}\r\nContent-Type: {ARCHIVE_TYPE}\r\nContent-Range: bytes {}-{}/{}\r\n\r\n",
                    r.start(),
                    r.end(),
                    m.len
                );
                segs.push(Segment::Bytes(Bytes::from(part)));
                segs.push(Segment::File {
                    start: *r.start(),
                    len: r.end() - r.start() + 1,
                });
            }
            segs.push(Segment::Bytes(Bytes::from(format!(
                "\r\n--{boundary}--\r\n"
            ))));
            let len = segs
                .iter()
                .map(|s| match s {
                    Segment::Bytes(b) => b.len() as u64,
                    Segment::File { len, .. } => *len,
                })
                .sum();
            (
                StatusCode::PARTIAL_CONTENT,
                segs,
                Some(len),
                Some(format!("multipart/byteranges; boundary={boundary}")),
                None,
            )
        }
    };
    let body = if let Some(b) = small {
        axum::body::Body::from(b)
    } else if is_head || segments.is_empty() {
        axum::body::Body::empty()
    } else {
        body::body(file, segments, None, vec![])
    };
    let mut res = Response::new(body);
    *res.status_mut() = status;
    let h = res.headers_mut();
    h.insert(header::ACCEPT_RANGES, HeaderValue::from_static("bytes"));
    add_validators(h, &m)?;
    if let Some(c) = ctype {
        h.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_str(&c).map_err(ApiError::internal)?,
        );
    }
    if let Some(n) = length {
        h.insert(header::CONTENT_LENGTH, HeaderValue::from(n));
    }
    if let Some(r) = range_hdr {
        h.insert(
            header::CONTENT_RANGE,
            HeaderValue::from_str(&r).map_err(ApiError::internal)?,
        );
    }
    Ok(res)
}

/// Logs to stderr, filtered by `RUST_LOG` (default `info`).
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
}

/// Binds `config.addr` and serves until SIGTERM or Ctrl-C; `on_ready` gets
/// the base URL once listening.
pub async fn run(config: Config, on_ready: impl FnOnce(&str)) -> Result<(), ServeError> {
    let bind = |source| ServeError::Bind {
        addr: config.addr.clone(),
        source,
    };
    let listener = tokio::net::TcpListener::bind(&config.addr)
        .await
        .map_err(bind)?;
    let addr = listener.local_addr().map_err(bind)?;
    on_ready(&format!("http://{addr}/"));
    tracing::info!(%addr, dir = %config.dir.display(), "listening");
    serve(listener, &config, shutdown_signal()).await
}

/// Serves on `listener` until `shutdown` completes; responses in flight then
/// get `config.shutdown_grace` to finish before they are dropped.
pub async fn serve(
    listener: tokio::net::TcpListener,
    config: &Config,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let app = router(&config.dir, config)?;
    let (tx, mut rx) = tokio::sync::watch::channel(false);
    let signal = async move {
        shutdown.await;
        tracing::info!("shutting down");
        let _ = tx.send(true);
    };
    let server = axum::serve(
        conn::StallListener::new(listener, config.stall_timeout),
        app,
    )
    .with_graceful_shutdown(signal);
    let grace = config.shutdown_grace;
    tokio::select! {
        r = server => r?,
        _ = async move {
            let _ = rx.wait_for(|&v| v).await;
            tokio::time::sleep(grace).await;
        } => tracing::warn!("grace period over; dropping the responses still in flight"),
    }
    Ok(())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}
