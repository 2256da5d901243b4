//! The web viewer (`web/`), compiled into the binary so that `lfm-serve DIR`
//! needs nothing beside it: the page at `/`, its modules beside it.

use super::error::ApiError;
use axum::extract::Path as UrlPath;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};

const JS: &str = "text/javascript; charset=utf-8";

/// (path under `web/`, content type, bytes).
const ASSETS: &[(&str, &str, &str)] = &[
    (
        "index.html",
        "text/html; charset=utf-8",
        include_str!("../../web/index.html"),
    ),
    ("main.js", JS, include_str!("../../web/main.js")),
    ("archive.js", JS, include_str!("../../web/archive.js")),
    ("controls.js", JS, include_str!("../../web/controls.js")),
    ("hud.js", JS, include_str!("../../web/hud.js")),
    ("lfm-viewer.js", JS, include_str!("../../web/lfm-viewer.js")),
    ("pool.js", JS, include_str!("../../web/pool.js")),
    ("viewer.js", JS, include_str!("../../web/viewer.js")),
    ("decoder.js", JS, include_str!("../../web/decoder.js")),
    ("model.js", JS, include_str!("../../web/model.js")),
    ("renderer.js", JS, include_str!("../../web/renderer.js")),
    ("routes.js", JS, include_str!("../../web/routes.js")),
    ("session.js", JS, include_str!("../../web/session.js")),
    ("source.js", JS, include_str!("../../web/source.js")),
    ("worker.js", JS, include_str!("../../web/worker.js")),
    (
        "examples/embed.html",
        "text/html; charset=utf-8",
        include_str!("../../web/examples/embed.html"),
    ),
    (
        "vendor/zstd/fzstd.js",
        JS,
        include_str!("../../web/vendor/zstd/fzstd.js"),
    ),
    (
        "vendor/zstd/LICENSE",
        "text/plain; charset=utf-8",
        include_str!("../../web/vendor/zstd/LICENSE"),
    ),
    (
        "vendor/zstd/VERSION",
        "text/plain; charset=utf-8",
        include_str!("../../web/vendor/zstd/VERSION"),
    ),
];

fn asset(path: &str) -> Result<Response, ApiError> {
    let (_, mime, body) = ASSETS
        .iter()
        .find(|(p, _, _)| *p == path)
        .ok_or_else(|| ApiError::not_found("no such route"))?;
    let mut res = (*body).into_response();
    let h = res.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(mime));
    // The page and its modules change with the binary: revalidate.
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(res)
}

pub(super) async fn index() -> Result<Response, ApiError> {
    asset("index.html")
}

pub(super) async fn file(UrlPath(file): UrlPath<String>) -> Result<Response, ApiError> {
    asset(&file)
}

pub(super) async fn example(UrlPath(file): UrlPath<String>) -> Result<Response, ApiError> {
    asset(&format!("examples/{file}"))
}

pub(super) async fn vendored(UrlPath(file): UrlPath<String>) -> Result<Response, ApiError> {
    asset(&format!("vendor/zstd/{file}"))
}
