//! Conditional and range requests (RFC 9110 §13, §14) for the raw-file
//! route. Header parsing is the `headers` crate's (validators) and
//! `http-range-header`'s (byte ranges, the parser tower-http uses); this file
//! only orders the checks as §13.2.2 says.

use axum::http::HeaderMap;
use headers::{ETag, HeaderMapExt, IfModifiedSince, IfNoneMatch, IfRange, LastModified};
use http_range_header::{ParsedRanges, StartPosition};
use std::ops::RangeInclusive;
use std::time::SystemTime;

/// Most ranges served as multipart/byteranges; more are answered with the
/// whole file, as RFC 9110 §14.2 lets a server do (many small ranges are a
/// known amplification trick and no client of the format needs them).
pub const MAX_RANGES: usize = 16;

/// What to send.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Plan {
    /// 304: the client's copy is current.
    NotModified,
    /// 200 with the whole file.
    Full,
    /// 206 with one range (inclusive bounds).
    Partial(RangeInclusive<u64>),
    /// 206 multipart/byteranges.
    Multi(Vec<RangeInclusive<u64>>),
    /// 416 with `Content-Range: bytes */len`.
    Unsatisfiable,
}

/// Decides the response to a GET or HEAD of a file of `len` bytes with
/// validators `etag` and `modified`.
pub fn plan(headers: &HeaderMap, etag: &ETag, modified: SystemTime, len: u64) -> Plan {
    // §13.2.2 step 3 and 4: If-None-Match, else If-Modified-Since.
    if headers.contains_key(axum::http::header::IF_NONE_MATCH) {
        if let Some(inm) = headers.typed_get::<IfNoneMatch>()
            && !inm.precondition_passes(etag)
        {
            return Plan::NotModified;
        }
    } else if let Some(ims) = headers.typed_get::<IfModifiedSince>()
        && !ims.is_modified(modified)
    {
        return Plan::NotModified;
    }
    let Some(range) = headers
        .get(axum::http::header::RANGE)
        .and_then(|v| v.to_str().ok())
    else {
        return Plan::Full;
    };
    // A unit other than bytes is ignored (§14.2).
    if !range.trim_start().starts_with("bytes=") {
        return Plan::Full;
    }
    // Step 5: If-Range that does not match means "send it all".
    if headers.contains_key(axum::http::header::IF_RANGE) {
        match headers.typed_get::<IfRange>() {
            Some(ir) if !ir.is_modified(Some(etag), Some(&LastModified::from(modified))) => {}
            _ => return Plan::Full,
        }
    }
    let Ok(parsed) = http_range_header::parse_range_header(range) else {
        return Plan::Unsatisfiable;
    };
    // A suffix longer than the file means the whole file (§14.1.2); the
    // parser's validation would call it unsatisfiable.
    let ranges = parsed
        .ranges
        .into_iter()
        .map(|mut r| {
            if let StartPosition::FromLast(n) = r.start
                && n > len
            {
                r.start = StartPosition::Index(0);
            }
            r
        })
        .collect();
    if len == 0 {
        return Plan::Unsatisfiable;
    }
    match (ParsedRanges { ranges }).validate(len) {
        Err(_) => Plan::Unsatisfiable,
        Ok(mut v) if v.len() == 1 => Plan::Partial(v.remove(0)),
        Ok(v) if v.len() <= MAX_RANGES => Plan::Multi(v),
        Ok(_) => Plan::Full,
    }
}
