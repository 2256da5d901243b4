//! The handlers: listing, manifest, progressive stream, raw file with
//! ranges and validators, index and health.

use super::body::{self, Segment};
use super::error::{ApiError, ApiResult};
use super::library::{self, Meta};
use super::ranges::{self, Plan};
use super::state::AppState;
use super::{ARCHIVE_TYPE, MIN_RATE};
use axum::extract::{Path as UrlPath, Query, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Response};
use bytes::Bytes;
use std::sync::Arc;

pub(super) async fn healthz() -> axum::Json<serde_json::Value> {
    axum::Json(serde_json::json!({"status": "ok"}))
}

/// Runs blocking filesystem work off the async threads.
pub(super) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> ApiResult<T> + Send + 'static,
) -> ApiResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(ApiError::internal)?
}

pub(super) async fn list(State(st): State<AppState>) -> ApiResult<Response> {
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
                "url": crate::routes::file(&m.name),
                "stream": crate::routes::stream(&m.name),
                "poster": m.manifest.as_ref().and_then(|x| x.poster.as_ref()).map(|_| crate::routes::poster(&m.name)),
            })
        })
        .collect();
    let mut res = axum::Json(serde_json::json!({ "archives": items })).into_response();
    res.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(res)
}

pub(super) async fn open(st: &AppState, name: String) -> ApiResult<library::Opened> {
    let lib = Arc::clone(&st.library);
    blocking(move || lib.open(&name)).await
}

/// The poster in an archive's manifest, as the image file it is: for the
/// list page's thumbnails and link previews.
pub(super) async fn poster(
    State(st): State<AppState>,
    UrlPath(name): UrlPath<String>,
) -> ApiResult<Response> {
    let o = open(&st, name.clone()).await?;
    let m = &o.meta;
    let Some(p) = m.manifest.as_ref().and_then(|x| x.poster.as_ref()) else {
        return Err(ApiError::not_found("this archive has no poster"));
    };
    let bytes = p.bytes().map_err(|why| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!("the archive's poster: {why}"),
        )
    })?;
    let mut res = Bytes::from(bytes).into_response();
    let h = res.headers_mut();
    if let Ok(v) = HeaderValue::from_str(&p.media_type) {
        h.insert(header::CONTENT_TYPE, v);
    }
    add_validators(h, m);
    Ok(res)
}

pub(super) async fn manifest(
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
    add_validators(res.headers_mut(), m);
    Ok(res)
}

pub(super) fn add_validators(h: &mut HeaderMap, m: &Meta) {
    h.insert(header::ETAG, m.validators.etag_value.clone());
    h.insert(header::LAST_MODIFIED, m.validators.last_modified.clone());
}

/// `?terms=K&rate=BYTES_PER_SEC`.
#[derive(Debug, serde::Deserialize)]
pub(super) struct StreamQuery {
    terms: Option<usize>,
    rate: Option<u64>,
}

pub(super) async fn stream(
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
        body::Source::of(&o),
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
    add_validators(h, &m);
    Ok(res)
}

pub(super) async fn raw(
    State(st): State<AppState>,
    UrlPath(file): UrlPath<String>,
    // The request itself, not the `HeaderMap` extractor, which clones it.
    req: axum::extract::Request,
) -> ApiResult<Response> {
    let name = archive_name(&file)?;
    let is_head = req.method() == Method::HEAD;
    // What `raw_now` left before routing (an archive not opened yet or
    // changed, a small range not in the block cache, a percent-encoded
    // name) takes one trip to the blocking pool to open, decide and read.
    let lib = Arc::clone(&st.library);
    let (name, hdrs) = (name.to_string(), req.headers().clone());
    let (o, plan, small) = blocking(move || {
        let o = lib.open(&name)?;
        let plan = plan_for(&hdrs, &o.meta);
        let small = match small_range(&plan, is_head) {
            Some((start, n)) => Some(
                o.cache
                    .fill(o.id, &o.file, o.meta.len, start, n)
                    .map_err(ApiError::internal)?,
            ),
            None => None,
        };
        Ok((o, plan, small))
    })
    .await?;
    Ok(raw_reply(&o, &plan, small, is_head))
}

/// The raw-file route's answer when it takes no waiting: the archive's
/// version cached and, for a small range, its blocks in the block cache;
/// `None` leaves the request to the router and [`raw`]. Called for
/// `/archives/FILE` before routing: the router's matching, its path
/// parameters (a map and a boxed extension), the extractors and two boxed
/// futures were about a sixth of the user-space instructions of a cached
/// 64 KiB range (callgrind).
pub(super) fn raw_now(
    st: &AppState,
    file: &str,
    method: &Method,
    headers: &HeaderMap,
) -> Option<ApiResult<Response>> {
    let name = match archive_name(file) {
        Ok(n) => n,
        Err(e) => return Some(Err(e)),
    };
    let o = st.library.open_cached(name)?;
    let is_head = method == Method::HEAD;
    let plan = plan_for(headers, &o.meta);
    let small = match small_range(&plan, is_head) {
        Some((start, n)) => Some(o.cache.get(o.id, start, n)?),
        None => None,
    };
    Some(Ok(raw_reply(&o, &plan, small, is_head)))
}

fn archive_name(file: &str) -> ApiResult<&str> {
    file.strip_suffix(".lfm")
        .ok_or_else(|| ApiError::not_found(format!("no archive file {file:?}")))
}

/// The response to a raw-file request: `small` is the range already read
/// when it is one small range.
fn raw_reply(
    o: &library::Opened,
    plan: &Plan,
    small: Option<Vec<Bytes>>,
    is_head: bool,
) -> Response {
    let m = &o.meta;
    let reply = RawReply::new(plan, m);
    let body = if let Some(b) = small {
        match <[Bytes; 1]>::try_from(b) {
            Ok([one]) => axum::body::Body::from(one),
            Err(parts) => axum::body::Body::from_stream(futures_util::stream::iter(
                parts.into_iter().map(Ok::<Bytes, std::io::Error>),
            )),
        }
    } else if is_head || reply.segments.is_empty() {
        axum::body::Body::empty()
    } else {
        body::body(body::Source::of(o), reply.segments, None, vec![])
    };
    let mut res = Response::new(body);
    *res.status_mut() = reply.status;
    let h = res.headers_mut();
    // Room for these and the four the front layer adds: one allocation,
    // not three as the map grows.
    h.reserve(12);
    h.insert(header::ACCEPT_RANGES, HeaderValue::from_static("bytes"));
    add_validators(h, m);
    if let Some(c) = reply.content_type {
        h.insert(header::CONTENT_TYPE, c);
    }
    if let Some(n) = reply.content_length {
        h.insert(header::CONTENT_LENGTH, HeaderValue::from(n));
    }
    if let Some(r) = reply.content_range {
        h.insert(header::CONTENT_RANGE, r);
    }
    res
}

/// The range plan of a raw-file request.
fn plan_for(headers: &HeaderMap, m: &Meta) -> Plan {
    ranges::plan(headers, &m.validators.etag, m.modified, m.len)
}

/// A single range small enough to answer in one piece: (start, length).
fn small_range(plan: &Plan, is_head: bool) -> Option<(u64, u64)> {
    match plan {
        Plan::Partial(r) if !is_head && r.end() - r.start() < super::disk::PIECE => {
            Some((*r.start(), r.end() - r.start() + 1))
        }
        _ => None,
    }
}

/// `bytes FIRST-LAST/LEN`, written without the formatting machinery (a
/// fifth of the instructions that build a cached range's response).
fn content_range(first: u64, last: u64, len: u64) -> HeaderValue {
    let mut v = Vec::with_capacity(6 + 3 * 20);
    let mut num = itoa::Buffer::new();
    v.extend_from_slice(b"bytes ");
    v.extend_from_slice(num.format(first).as_bytes());
    v.push(b'-');
    v.extend_from_slice(num.format(last).as_bytes());
    v.push(b'/');
    v.extend_from_slice(num.format(len).as_bytes());
    // Digits, a space, '-' and '/': always a valid value.
    HeaderValue::try_from(v).unwrap_or_else(|_| HeaderValue::from_static("bytes */0"))
}

/// What a raw-file request is answered with, decided from its range plan:
/// the status, the body's segments (file ranges and multipart framing) and
/// the headers that depend on the plan.
pub(super) struct RawReply {
    status: StatusCode,
    segments: Vec<Segment>,
    content_length: Option<u64>,
    content_type: Option<HeaderValue>,
    content_range: Option<HeaderValue>,
}

impl RawReply {
    fn new(plan: &Plan, m: &Meta) -> RawReply {
        let file = |start: u64, len: u64| Segment::File { start, len };
        // Built from the String itself: no second copy, no second check.
        let value = |s: String| HeaderValue::try_from(s).ok();
        let reply =
            |status, segments, content_length, content_type: Option<HeaderValue>, content_range| {
                RawReply {
                    status,
                    segments,
                    content_length,
                    content_type,
                    content_range,
                }
            };
        match plan {
            Plan::NotModified => reply(StatusCode::NOT_MODIFIED, vec![], None, None, None),
            Plan::Unsatisfiable => reply(
                StatusCode::RANGE_NOT_SATISFIABLE,
                vec![],
                Some(0),
                None,
                value(format!("bytes */{}", m.len)),
            ),
            Plan::Full => reply(
                StatusCode::OK,
                vec![file(0, m.len)],
                Some(m.len),
                Some(HeaderValue::from_static(ARCHIVE_TYPE)),
                None,
            ),
            Plan::Partial(r) => reply(
                StatusCode::PARTIAL_CONTENT,
                vec![file(*r.start(), r.end() - r.start() + 1)],
                Some(r.end() - r.start() + 1),
                Some(HeaderValue::from_static(ARCHIVE_TYPE)),
                Some(content_range(*r.start(), *r.end(), m.len)),
            ),
            Plan::Multi(rs) => {
                let boundary = format!("lfm-{}", m.etag.trim_matches('"'));
                let mut segs = Vec::new();
                for r in rs {
                    let part = format!(
                        "\r\n--{boundary}\r\nContent-Type: {ARCHIVE_TYPE}\r\nContent-Range: bytes {}-{}/{}\r\n\r\n",
                        r.start(),
                        r.end(),
                        m.len
                    );
                    segs.push(Segment::Bytes(Bytes::from(part)));
                    segs.push(file(*r.start(), r.end() - r.start() + 1));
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
                reply(
                    StatusCode::PARTIAL_CONTENT,
                    segs,
                    Some(len),
                    value(format!("multipart/byteranges; boundary={boundary}")),
                    None,
                )
            }
        }
    }
}
