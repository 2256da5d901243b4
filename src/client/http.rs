//! Reading an archive from an `http://` URL by byte ranges, from `lfm-serve`
//! or any static host: the head (header, TOC, manifest) in one small range,
//! then one range for exactly the bytes the wanted terms need, streamed
//! through the push decoder. Servers that ignore `Range` (200 with the whole
//! file) still work; only more bytes travel.

use super::{ClientError, Result};
use crate::archive::format::prefix_end;
use crate::archive::read_stream;
use crate::archive::{Assembler, Status};
use crate::archive::{Inspection, inspect_bytes, read_head};
use std::io::Read;
use std::time::Duration;

/// Whether `s` names an HTTP(S) URL rather than a file.
pub fn is_url(s: &str) -> bool {
    let l = s.to_ascii_lowercase();
    l.starts_with("http://") || l.starts_with("https://")
}

/// An archive at a URL; counts the body bytes fetched.
pub struct Remote {
    agent: ureq::Agent,
    url: String,
    fetched: u64,
    len: Option<u64>,
}

/// Refuses at once what this client cannot fetch: it is built without TLS
/// (a TLS stack is most of an HTTP client's build time, and lfm-serve and
/// local hosts speak plain HTTP), so an `https://` URL would fail only after
/// the connection, with a TLS error that does not say why.
pub fn check_url(url: &str) -> Result<()> {
    if url.to_ascii_lowercase().starts_with("https://") {
        return Err(ClientError::Http {
            url: url.to_string(),
            why: "https:// is not supported: this lfm is built without TLS; fetch the file first \
                  (curl -O URL) and open it as a file, or reach the host over http://"
                .into(),
        });
    }
    Ok(())
}

impl Remote {
    /// A reader for `url` (nothing is fetched yet); an `https://` URL is
    /// refused (see [`check_url`]).
    pub fn new(url: &str) -> Result<Remote> {
        check_url(url)?;
        let config = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_connect(Some(Duration::from_secs(10)))
            // A stalled server fails the read instead of hanging it.
            .timeout_recv_response(Some(Duration::from_secs(30)))
            .build();
        Ok(Remote {
            agent: ureq::Agent::new_with_config(config),
            url: url.to_string(),
            fetched: 0,
            len: None,
        })
    }

    /// Body bytes received so far.
    pub fn fetched(&self) -> u64 {
        self.fetched
    }

    /// The complete length, once a response has told it.
    pub fn total_len(&self) -> Option<u64> {
        self.len
    }

    fn err(&self, why: impl Into<String>) -> ClientError {
        ClientError::Http {
            url: self.url.clone(),
            why: why.into(),
        }
    }

    /// GETs bytes `start..start+len` (`len` None: to the end). Returns the
    /// body reader and the offset its first byte has: `start` after a 206, 0
    /// when the server ignored the range and sent the whole file.
    pub fn range(&mut self, start: u64, len: Option<u64>) -> Result<(u64, Box<dyn Read + Send>)> {
        let spec = match len {
            Some(n) => format!("bytes={start}-{}", start + n.max(1) - 1),
            None => format!("bytes={start}-"),
        };
        let resp = self
            .agent
            .get(&self.url)
            .header("Range", &spec)
            .call()
            .map_err(|e| self.err(e.to_string()))?;
        let status = resp.status().as_u16();
        let header = |name: &str| {
            resp.headers()
                .get(name)
                .and_then(|v| v.to_str().ok())
                .map(str::to_string)
        };
        let (offset, total) = match status {
            206 => {
                // Content-Range: bytes a-b/total
                let cr = header("content-range").unwrap_or_default();
                let parsed = cr.strip_prefix("bytes ").and_then(|r| {
                    let (span, total) = r.split_once('/')?;
                    let (a, _) = span.split_once('-')?;
                    Some((a.parse::<u64>().ok()?, total.parse::<u64>().ok()))
                });
                match parsed {
                    Some((a, t)) if a == start => (a, t),
                    _ => return Err(self.err(format!("206 with unusable Content-Range {cr:?}"))),
                }
            }
            200 => (0, header("content-length").and_then(|v| v.parse().ok())),
            416 => return Err(self.err(format!("range {spec} not satisfiable (416)"))),
            s => return Err(self.err(format!("HTTP status {s} for {spec}"))),
        };
        if total.is_some() {
            self.len = total;
        }
        let body = resp.into_body().into_reader();
        Ok((offset, Box::new(body)))
    }

    /// A reader of `len` bytes from `start`, whether the server sent the
    /// range or the whole file (then the bytes before `start` are skipped
    /// and counted as fetched).
    fn reader_at(&mut self, start: u64, len: u64) -> Result<std::io::Take<Box<dyn Read + Send>>> {
        let (offset, mut r) = self.range(start, Some(len))?;
        if offset < start {
            std::io::copy(&mut (&mut r).take(start - offset), &mut std::io::sink())
                .map_err(|e| self.err(e.to_string()))?;
            self.fetched += start - offset;
        }
        Ok(r.take(len))
    }

    /// Reads `len` bytes at `start` (fewer at the end of the file).
    pub fn read_at(&mut self, start: u64, len: u64) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        self.reader_at(start, len)?
            .read_to_end(&mut out)
            .map_err(|e| self.err(e.to_string()))?;
        self.fetched += out.len() as u64;
        Ok(out)
    }

    /// The header, TOC and manifest (see [`read_head`]).
    pub fn head(&mut self) -> Result<Vec<u8>> {
        read_head(|at, n| self.read_at(at, n))
    }

    /// The whole file.
    pub fn all(&mut self) -> Result<Vec<u8>> {
        let (_, r) = self.range(0, None)?;
        let mut out = Vec::new();
        let url = self.url.clone();
        Counting(r, &mut self.fetched)
            .read_to_end(&mut out)
            .map_err(|e| ClientError::Http {
                url,
                why: e.to_string(),
            })?;
        Ok(out)
    }
}

/// Counts the bytes that pass.
struct Counting<'a, R>(R, &'a mut u64);

impl<R: Read> Read for Counting<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.0.read(buf)?;
        *self.1 += n as u64;
        Ok(n)
    }
}

/// Decodes the archive at `url` up to `max_terms` terms, fetching only the
/// head and the bytes those terms need. Returns what [`crate::archive::read_file`]
/// does and the body bytes fetched.
pub fn read_url(url: &str, max_terms: Option<usize>) -> Result<(Assembler, Status, u64)> {
    let mut remote = Remote::new(url)?;
    let head = remote.head()?;
    let insp = inspect_bytes(&head, false)?;
    let end = prefix_end(&insp.header, &insp.chunks, max_terms);
    let have = head.len() as u64;
    let rest: Box<dyn Read + Send> = if end > have {
        Box::new(remote.reader_at(have, end - have)?)
    } else {
        Box::new(std::io::empty())
    };
    let mut fetched = remote.fetched;
    let mut reader = std::io::Cursor::new(head).chain(Counting(rest, &mut fetched));
    let (asm, status) = read_stream(&mut reader, max_terms).map_err(|e| ClientError::Http {
        url: url.to_string(),
        why: e.to_string(),
    })?;
    drop(reader);
    Ok((asm, status, fetched))
}

/// `lfm inspect` on a URL. With `verify`, the whole file is fetched and
/// every chunk checked; without, only the head, with the file's length from
/// the server.
pub fn inspect_url(url: &str, verify: bool) -> Result<Inspection> {
    let mut remote = Remote::new(url)?;
    if verify {
        let all = remote.all()?;
        return Ok(inspect_bytes(&all, true)?);
    }
    let head = remote.head()?;
    let mut insp = inspect_bytes(&head, false)?;
    let len = remote.len.unwrap_or(head.len() as u64);
    insp.bytes_present = len;
    insp.complete_terms = insp
        .terms
        .iter()
        .take_while(|t| t.cumulative <= len)
        .count();
    Ok(insp)
}

/// The whole archive at `url` (for `lfm validate`, which checks every byte).
pub fn fetch_url(url: &str) -> Result<Vec<u8>> {
    Remote::new(url)?.all()
}
