//! The progressive loader the clients share: any byte source (a file read
//! in pieces, an HTTP host by ranges) through the push decoder on a thread of
//! its own, the decoder's events sent as they complete, with a mark after
//! each complete term. The head comes first (one small read), then one read
//! per term, so a client that stops at term k has fetched only what k terms
//! need. A read that fails is retried from the first byte not yet received
//! (the decoder keeps what it has), after a growing pause, a few times in a
//! row before the loader gives up;
//! whatever was sent before stays valid.

use super::{ClientError, Result};
use crate::archive::ArchiveError;
use crate::archive::format::{KIND_COARSE, KIND_GEOMETRY, KIND_TERM, TocEntry};
use crate::archive::read_head;
use crate::archive::{Decoder, Event};
use std::path::{Path, PathBuf};
use std::sync::mpsc;

/// Where archive bytes come from.
pub trait Source: Send {
    /// Bytes `offset..offset + len`, fewer at the end of the data.
    fn read_at(&mut self, offset: u64, len: u64) -> Result<Vec<u8>>;
}

impl Source for Box<dyn Source> {
    fn read_at(&mut self, offset: u64, len: u64) -> Result<Vec<u8>> {
        (**self).read_at(offset, len)
    }
}

/// A source read no faster than `rate` bytes per second (a slow link, for
/// watching a client refine; the stream route throttles on the server instead).
pub struct Throttled<S> {
    inner: S,
    rate: u64,
}

impl<S: Source> Throttled<S> {
    /// Wraps `inner` at `rate` bytes per second (0: unthrottled).
    pub fn new(inner: S, rate: u64) -> Throttled<S> {
        Throttled { inner, rate }
    }
}

impl<S: Source> Source for Throttled<S> {
    fn read_at(&mut self, offset: u64, len: u64) -> Result<Vec<u8>> {
        if self.rate == 0 {
            return self.inner.read_at(offset, len);
        }
        // Pieces of a tenth of a second each, so progress is seen as it goes.
        let piece = (self.rate / 10).max(1);
        let mut out = Vec::new();
        while (out.len() as u64) < len {
            let start = std::time::Instant::now();
            let want = piece.min(len - out.len() as u64);
            let b = self.inner.read_at(offset + out.len() as u64, want)?;
            let n = b.len() as u64;
            out.extend(b);
            let due = std::time::Duration::from_secs_f64(n as f64 / self.rate as f64);
            if let Some(rest) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(rest);
            }
            if n < want {
                break;
            }
        }
        Ok(out)
    }
}

/// The stream route of an `lfm-serve` archive URL
/// (`…/archives/NAME.lfm` → `…/api/archives/NAME/stream`, with `rate=`
/// bytes per second when given), or `None` for a URL of another shape.
pub fn stream_url(file_url: &str, rate: Option<u64>) -> Option<String> {
    let (base, name) = crate::routes::split_file_url(file_url)?;
    let mut url = format!("{base}{}", crate::routes::stream(name));
    if let Some(r) = rate {
        url.push_str(&format!("?rate={r}"));
    }
    Some(url)
}

/// Opens an archive given as a path or an http:// URL: a file read in
/// pieces, HTTP ranges, or with `stream` the stream route (falling back to
/// ranges). `rate` throttles to that many bytes per second (on the server
/// for the stream, here otherwise).
pub fn open(archive: &str, stream: bool, rate: Option<u64>) -> Result<Box<dyn Source>> {
    let is_url = super::http::is_url(archive);
    if stream {
        if !is_url {
            return Err(ClientError::Http {
                url: archive.to_string(),
                why: "--stream needs an lfm-serve URL (http://HOST/archives/NAME.lfm)".into(),
            });
        }
        let Some(s) = stream_url(archive, rate) else {
            return Err(ClientError::Http {
                url: archive.to_string(),
                why: "--stream needs an lfm-serve URL of the form http://HOST/archives/NAME.lfm"
                    .into(),
            });
        };
        return Ok(Box::new(StreamSource::new(&s, archive)?));
    }
    let inner: Box<dyn Source> = if is_url {
        Box::new(super::http::Remote::new(archive)?)
    } else {
        Box::new(FileSource::open(Path::new(archive))?)
    };
    Ok(match rate {
        Some(r) => Box::new(Throttled::new(inner, r)),
        None => inner,
    })
}

/// A local file, read by positioned reads.
pub struct FileSource {
    file: std::fs::File,
    path: PathBuf,
}

impl FileSource {
    /// Opens `path`.
    pub fn open(path: &Path) -> Result<FileSource> {
        let file = std::fs::File::open(path).map_err(|source| ArchiveError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(FileSource {
            file,
            path: path.to_path_buf(),
        })
    }
}

impl Source for FileSource {
    fn read_at(&mut self, offset: u64, len: u64) -> Result<Vec<u8>> {
        use std::io::{Read, Seek, SeekFrom};
        let io = |source| ArchiveError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.seek(SeekFrom::Start(offset)).map_err(io)?;
        let mut out = Vec::new();
        (&mut self.file)
            .take(len)
            .read_to_end(&mut out)
            .map_err(io)?;
        Ok(out)
    }
}

impl Source for super::http::Remote {
    fn read_at(&mut self, offset: u64, len: u64) -> Result<Vec<u8>> {
        super::http::Remote::read_at(self, offset, len)
    }
}

/// `lfm-serve`'s progressive stream (`/api/archives/NAME/stream?…`), read
/// front to back as it arrives; when it breaks (or when the loader asks for
/// bytes out of order), reads fall back to byte ranges of the archive file,
/// so a server that drops the stream is resumed from the first byte missing.
pub struct StreamSource {
    stream_url: String,
    stream: Option<Box<dyn std::io::Read + Send>>,
    /// Offset of the stream's next byte; `None` once it has broken.
    pos: Option<u64>,
    ranges: super::http::Remote,
}

impl StreamSource {
    /// Reads `stream_url`, falling back to ranges of `file_url`.
    pub fn new(stream_url: &str, file_url: &str) -> Result<StreamSource> {
        super::http::check_url(stream_url)?;
        Ok(StreamSource {
            stream_url: stream_url.to_string(),
            stream: None,
            pos: Some(0),
            ranges: super::http::Remote::new(file_url)?,
        })
    }
}

impl Source for StreamSource {
    fn read_at(&mut self, offset: u64, len: u64) -> Result<Vec<u8>> {
        if self.pos != Some(offset) {
            return self.ranges.read_at(offset, len);
        }
        if self.stream.is_none() {
            let (start, body) = super::http::Remote::new(&self.stream_url)?.range(0, None)?;
            if start != 0 {
                self.pos = None;
                return self.ranges.read_at(offset, len);
            }
            self.stream = Some(body);
        }
        let Some(stream) = self.stream.as_mut() else {
            return self.ranges.read_at(offset, len);
        };
        let mut out = Vec::new();
        match std::io::Read::read_to_end(&mut std::io::Read::take(stream, len), &mut out) {
            Ok(_) => {
                self.pos = Some(offset + out.len() as u64);
                if (out.len() as u64) < len {
                    // The stream ended (it stops after the terms it was asked
                    // for): the rest comes by ranges.
                    self.pos = None;
                    self.stream = None;
                }
                Ok(out)
            }
            Err(e) => {
                self.pos = None;
                self.stream = None;
                Err(ClientError::Http {
                    url: self.stream_url.clone(),
                    why: format!("stream broke at byte {offset}+: {e}"),
                })
            }
        }
    }
}

/// What the loader sends.
#[derive(Debug)]
pub enum Progress {
    /// A decoder event (TOC, manifest, geometry, a term chunk, a skipped chunk).
    Event(Event),
    /// Every group of term `k` has been sent; `bytes` received so far.
    TermComplete {
        /// The term, 1-based.
        k: usize,
        /// Bytes received from the source.
        bytes: u64,
    },
    /// A retry, or the end of the load.
    Status(LoadStatus),
}

/// How a load goes on or ends, beside the data: what the loader reports
/// and the clients' feeds pass on as they are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LoadStatus {
    /// A read failed and was retried from byte `from`.
    Resumed {
        /// Where the retry started.
        from: u64,
        /// What failed.
        why: String,
    },
    /// Loading stopped on an error; what was sent before stays valid.
    Failed(String),
    /// Everything asked for has been sent.
    Done {
        /// Bytes received from the source.
        bytes: u64,
    },
}

/// Failed reads in a row before the loader gives up; a read that delivers
/// bytes ends the streak. With [`backoff`]'s waits the four span 7.5 s,
/// enough for a server restart or a brief outage (the web loader's rule).
pub const RETRIES: u32 = 4;

/// The wait before retry `n` (1-based) of a streak: 0.5, 1, 2, 4 s.
pub fn backoff(n: u32) -> std::time::Duration {
    std::time::Duration::from_millis(250 << n.min(8))
}

/// Loads up to `max_terms` terms (all with `None`) from `source` on a new
/// thread; the receiver gets [`Progress`] in order and ends after `Done` or
/// `Failed` (or early, if the receiver is dropped).
pub fn spawn(
    mut source: impl Source + 'static,
    max_terms: Option<usize>,
) -> mpsc::Receiver<Progress> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let last = match load(&mut source, max_terms, &tx, backoff) {
            Ok(bytes) => Progress::Status(LoadStatus::Done { bytes }),
            Err(e) => Progress::Status(LoadStatus::Failed(e.to_string())),
        };
        let _ = tx.send(last);
    });
    rx
}

/// The loader's body: returns the bytes received.
/// `wait(n)` is the pause before retry `n` of a streak ([`backoff`] in
/// [`spawn`]).
pub fn load(
    source: &mut dyn Source,
    max_terms: Option<usize>,
    tx: &mpsc::Sender<Progress>,
    wait: impl Fn(u32) -> std::time::Duration,
) -> Result<u64> {
    let head = read_head(|at, n| source.read_at(at, n))?;
    let mut d = Decoder::new();
    let mut fed = head.len() as u64;
    d.push(&head);
    // Drains the decoder; false once the receiver is gone or the end is reached.
    let drain = |d: &mut Decoder, fed: u64| -> Result<bool> {
        while let Some(ev) = d.next_event()? {
            let end = matches!(ev, Event::End);
            let term = match &ev {
                Event::Term(t) => Some((t.term as usize, t.group as usize)),
                _ => None,
            };
            // The end, or a term beyond those asked for (a head read may
            // hold a small file whole): nothing more is sent.
            if end || term.is_some_and(|(k, _)| max_terms.is_some_and(|m| k > m)) {
                return Ok(false);
            }
            if tx.send(Progress::Event(ev)).is_err() {
                return Ok(false);
            }
            let groups = d.header().map_or(0, |h| h.groups as usize);
            if let Some((k, g)) = term
                && g + 1 == groups
                && tx.send(Progress::TermComplete { k, bytes: fed }).is_err()
            {
                return Ok(false);
            }
        }
        Ok(true)
    };
    if !drain(&mut d, fed)? {
        return Ok(fed);
    }
    let (Some(h), toc) = (d.header().copied(), d.toc().to_vec()) else {
        return Err(ArchiveError::Corrupt {
            what: "header".into(),
            why: "no header in the head".into(),
        }
        .into());
    };
    let want = max_terms.unwrap_or(h.terms as usize).min(h.terms as usize);
    // One read per term: through its last chunk (and any chunk of an
    // unknown kind before the next term).
    let mut ends: Vec<u64> = Vec::new();
    // A load of no terms needs the geometry (and the coarse level) only.
    if want == 0
        && max_terms.is_some()
        && let Some(g) = toc.iter().find(|e| e.kind == KIND_GEOMETRY)
    {
        ends.push(g.end());
    }
    // The coarse level (2.1) in a read of its own, so a client shows it
    // before term 1's bytes arrive.
    if let Some(c) = toc.iter().find(|e| e.kind == KIND_COARSE) {
        ends.push(c.end());
    }
    ends.extend((1..=want).map(|k| term_end(&toc, k)));
    if max_terms.is_none() {
        ends.push(h.file_len);
    }
    // Failed reads in a row: a read that delivers bytes ends the streak.
    let mut tries = 0;
    for end in ends {
        while fed < end {
            match source.read_at(fed, end - fed) {
                // The data ends at a chunk boundary: a valid prefix (spec:
                // *Validation*), which ends the load with the terms it holds.
                Ok(b) if b.is_empty() && d.position() == fed => return Ok(fed),
                Ok(b) if b.is_empty() => {
                    return Err(ClientError::from(ArchiveError::Truncated {
                        what: "archive".into(),
                        have: fed,
                        need: end,
                    }));
                }
                Ok(b) => {
                    tries = 0;
                    fed += b.len() as u64;
                    d.push(&b);
                    if !drain(&mut d, fed)? {
                        return Ok(fed);
                    }
                }
                Err(e) if tries < RETRIES => {
                    tries += 1;
                    let _ = tx.send(Progress::Status(LoadStatus::Resumed {
                        from: fed,
                        why: e.to_string(),
                    }));
                    std::thread::sleep(wait(tries));
                }
                Err(e) => return Err(e),
            }
        }
    }
    Ok(fed)
}

/// Where term `k`'s last chunk ends.
fn term_end(toc: &[TocEntry], k: usize) -> u64 {
    toc.iter()
        .filter(|e| e.kind == KIND_TERM && e.term as usize == k)
        .map(TocEntry::end)
        .max()
        .unwrap_or(0)
}
