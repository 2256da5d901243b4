//! Response bodies read from disk in bounded pieces: at most one piece
//! ([`super::disk::PIECE`], or less when throttled) is in memory per response, whatever
//! the archive's size. Each piece is one positioned read on the blocking
//! pool straight into the buffer hyper sends (no seek, no second copy), so
//! responses can share one handle per archive. A client that stops reading stops the reads (the body is
//! polled only as the socket drains); one that disconnects drops the body
//! and with it the file.

use super::disk::PIECE;
use axum::body::Body;
use bytes::Bytes;
use std::sync::Arc;
use std::time::Duration;
use tokio::time::Instant;

/// One part of a body.
#[derive(Debug, Clone)]
pub enum Segment {
    /// Literal bytes (multipart boundaries).
    Bytes(Bytes),
    /// `len` bytes of the file from `start`.
    File {
        /// First byte.
        start: u64,
        /// Length.
        len: u64,
    },
}

/// Where a body's file bytes come from: the archive's handle and version,
/// through the block cache.
pub struct Source {
    /// The open file.
    pub file: Arc<std::fs::File>,
    /// Its version number in the cache.
    pub id: u64,
    /// Its length.
    pub len: u64,
    /// The cache.
    pub cache: Arc<super::cache::BlockCache>,
}

impl Source {
    /// From an opened archive.
    pub fn of(o: &super::library::Opened) -> Source {
        Source {
            file: Arc::clone(&o.file),
            id: o.id,
            len: o.meta.len,
            cache: Arc::clone(&o.cache),
        }
    }

    /// `[start, start + n)` from the cache, or read into it on the blocking pool.
    pub async fn read(&self, start: u64, n: u64) -> std::io::Result<Vec<Bytes>> {
        if let Some(v) = self.cache.get(self.id, start, n) {
            return Ok(v);
        }
        let (file, cache, id, len) = (
            Arc::clone(&self.file),
            Arc::clone(&self.cache),
            self.id,
            self.len,
        );
        tokio::task::spawn_blocking(move || cache.fill(id, &file, len, start, n))
            .await
            .map_err(std::io::Error::other)?
    }
}

struct State {
    src: Source,
    /// Slices read but not yet sent.
    ready: std::collections::VecDeque<Bytes>,
    segments: std::vec::IntoIter<Segment>,
    /// The file range in progress: (next byte, end).
    current: Option<(u64, u64)>,
    /// Offsets at which a piece must end, ascending: chunk boundaries, so
    /// each archive chunk leaves in its own frames and is flushed whole.
    breaks: Vec<u64>,
    rate: Option<u64>,
    started: Instant,
    sent: u64,
}

/// A body of `segments` read from `file`; `rate` (bytes per second)
/// throttles it; pieces end at every offset in `breaks`.
pub fn body(src: Source, segments: Vec<Segment>, rate: Option<u64>, mut breaks: Vec<u64>) -> Body {
    breaks.sort_unstable();
    let state = State {
        src,
        ready: Default::default(),
        segments: segments.into_iter(),
        current: None,
        breaks,
        rate: rate.filter(|&r| r > 0),
        started: Instant::now(),
        sent: 0,
    };
    let stream = futures_util::stream::unfold(state, |mut s| async move {
        match next_piece(&mut s).await {
            Ok(Some(b)) => Some((Ok::<Bytes, std::io::Error>(b), s)),
            Ok(None) => None,
            Err(e) => {
                tracing::warn!(error = %e, "reading the archive failed mid-response");
                Some((Err(e), s))
            }
        }
    });
    Body::from_stream(stream)
}

async fn next_piece(s: &mut State) -> std::io::Result<Option<Bytes>> {
    loop {
        if let Some(b) = s.ready.pop_front() {
            pace(s, b.len() as u64).await;
            return Ok(Some(b));
        }
        if let Some((pos, end)) = s.current {
            if pos < end {
                let mut n = (end - pos).min(PIECE);
                if let Some(rate) = s.rate {
                    // About sixteen pieces a second, so refinement is smooth.
                    n = n.min((rate / 16).clamp(1024, PIECE));
                }
                if let Some(&b) = s.breaks.iter().find(|&&b| b > pos && b < pos + n) {
                    n = b - pos;
                }
                s.ready.extend(s.src.read(pos, n).await?);
                s.current = Some((pos + n, end));
                continue;
            }
            s.current = None;
        }
        match s.segments.next() {
            None => return Ok(None),
            Some(Segment::Bytes(b)) => {
                pace(s, b.len() as u64).await;
                return Ok(Some(b));
            }
            Some(Segment::File { start, len }) => {
                s.current = Some((start, start + len));
            }
        }
    }
}

/// Sleeps until `sent` bytes are due at the throttled rate.
async fn pace(s: &mut State, n: u64) {
    if let Some(rate) = s.rate {
        let due = s.started + Duration::from_secs_f64(s.sent as f64 / rate as f64);
        tokio::time::sleep_until(due).await;
    }
    s.sent += n;
}
