//! The web viewer (`web/`), compiled into the binary so that `lfm-serve DIR`
//! needs nothing beside it: the page at `/`, its modules beside it.

use super::error::ApiError;
use super::state::AppState;
use axum::extract::{Path as UrlPath, Query, State};
use axum::http::{HeaderMap, HeaderValue, header};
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
    ("compare.js", JS, include_str!("../../web/compare.js")),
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

/// `/?archive=NAME`.
#[derive(Debug, serde::Deserialize)]
pub(super) struct IndexQuery {
    archive: Option<String>,
}

/// The page; for `?archive=NAME` with a poster, with the Open Graph tags a
/// link preview reads (`og:image` the poster's absolute URL).
pub(super) async fn index(
    State(st): State<AppState>,
    Query(q): Query<IndexQuery>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let Some(name) = q.archive else {
        return asset("index.html");
    };
    let Ok(o) = super::handlers::open(&st, name.clone()).await else {
        // The page reports a missing archive itself.
        return asset("index.html");
    };
    let Some(p) = o.meta.manifest.as_ref().and_then(|m| m.poster.as_ref()) else {
        return asset("index.html");
    };
    let host = headers
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or("localhost");
    // Behind a TLS proxy the request arrives as http; the proxy says so.
    let scheme = match headers
        .get("x-forwarded-proto")
        .and_then(|h| h.to_str().ok())
    {
        Some("https") => "https",
        _ => "http",
    };
    let image = format!("{scheme}://{host}{}", crate::routes::poster(&o.meta.name));
    let tags = format!(
        "<meta property=\"og:title\" content=\"{title}\">\n<meta property=\"og:type\" content=\"website\">\n\
         <meta property=\"og:image\" content=\"{image}\">\n<meta property=\"og:image:type\" content=\"{ty}\">\n\
         <meta property=\"og:image:width\" content=\"{w}\">\n<meta property=\"og:image:height\" content=\"{h}\">\n",
        title = escape(&o.meta.name),
        image = escape(&image),
        ty = escape(&p.media_type),
        w = p.width,
        h = p.height,
    );
    let page =
        include_str!("../../web/index.html").replacen("</head>", &format!("{tags}</head>"), 1);
    let mut res = page.into_response();
    let h = res.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(res)
}

/// Text for an HTML attribute value.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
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
