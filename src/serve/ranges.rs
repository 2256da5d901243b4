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
    if let Some(r) = one_range(range, len) {
        return Plan::Partial(r);
    }
    ranges(range, len)
}

/// The common request, `bytes=FIRST-LAST` inside the file, without the
/// general parser (which splits, trims and collects into vectors: half the
/// user time of a cached range's plan). `None` leaves anything else, even
/// spaces or a range past the end, to [`ranges`]; where both answer they
/// agree (a property test).
fn one_range(range: &str, len: u64) -> Option<RangeInclusive<u64>> {
    let (first, last) = range.strip_prefix("bytes=")?.split_once('-')?;
    let num = |s: &str| {
        // At most 19 digits: no overflow; no sign (`parse` takes `+`); no
        // leading zero (the parser calls those unsatisfiable).
        let plain = matches!(s.len(), 1..=19)
            && s.bytes().all(|b| b.is_ascii_digit())
            && (s.len() == 1 || !s.starts_with('0'));
        plain.then(|| s.parse::<u64>().ok()).flatten()
    };
    let (first, last) = (num(first)?, num(last)?);
    (first <= last && last < len).then_some(first..=last)
}

/// Any `bytes=` range set, by `http-range-header`.
fn ranges(range: &str, len: u64) -> Plan {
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The shortcut answers only what the general parser answers the
        /// same way, and answers the plain in-file range.
        #[test]
        fn one_range_agrees_with_the_parser(
            a in 0u64..2000,
            b in 0u64..2000,
            len in 0u64..1500,
            zeros in 0usize..3,
            space in proptest::bool::ANY,
        ) {
            let pad = "0".repeat(zeros);
            let s = if space {
                format!("bytes= {pad}{a}-{b}")
            } else {
                format!("bytes={pad}{a}-{b}")
            };
            if let Some(r) = one_range(&s, len) {
                prop_assert_eq!(ranges(&s, len), Plan::Partial(r));
            }
            if !space && zeros == 0 && a <= b && b < len {
                prop_assert_eq!(one_range(&s, len), Some(a..=b));
            }
        }
    }

    #[test]
    fn one_range_leaves_the_rest_to_the_parser() {
        for s in [
            "bytes=-5",
            "bytes=5-",
            "bytes=0-1,3-4",
            "bytes=+1-2",
            "bytes=1-+2",
            "bytes=99999999999999999999-1",
            "bytes=0-99999999999999999999",
            "bytes=0-10",
            "bytes=9-3",
        ] {
            assert_eq!(one_range(s, 10), None, "{s}");
        }
        assert_eq!(one_range("bytes=0-9", 10), Some(0..=9));
        assert_eq!(one_range("bytes=3-3", 10), Some(3..=3));
    }
}
