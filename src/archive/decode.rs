//! The push decoder.
//!
//! [`Decoder::push`] takes bytes in any slicing; [`Decoder::next_event`]
//! yields the header and TOC, then each chunk as soon as its bytes are in,
//! checksum-verified and decoded. Declared sizes are checked against limits
//! and the declared file length before anything is allocated. The decoder
//! buffers at most one chunk.

use super::chunks::{GeometryChunk, TermChunk};
use super::format::*;
use super::parse::{parse_coarse, parse_geometry, parse_term};
use super::{ArchiveError, Manifest, Result};

/// What the decoder yields.
#[derive(Debug, Clone)]
pub enum Event {
    /// Header and table of contents.
    Toc(Header, Vec<TocEntry>),
    /// The manifest.
    Manifest(Box<Manifest>),
    /// The geometry, with each triangle's atlas place and each element's view place.
    Geometry(Box<GeometryChunk>),
    /// A term chunk.
    Term(Box<TermChunk>),
    /// The coarse level: linear RGB per vertex.
    Coarse(Vec<[f32; 3]>),
    /// A chunk of a kind this reader does not know, skipped.
    Skipped(u16),
    /// Every chunk has been read.
    End,
}

enum State {
    Header,
    Toc(Header),
    Chunks(usize),
    Done,
}

/// The push decoder.
pub struct Decoder {
    buf: Vec<u8>,
    /// File offset of `buf[0]`.
    base: u64,
    state: State,
    header: Option<Header>,
    toc: Vec<TocEntry>,
    /// Geometry facts needed to decode term chunks.
    view_res: u32,
    vertices: usize,
    classes: Vec<u32>,
    group_sizes: Vec<(usize, usize)>,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// A decoder at the start of an archive.
    pub fn new() -> Decoder {
        Decoder {
            buf: Vec::new(),
            base: 0,
            state: State::Header,
            header: None,
            toc: Vec::new(),
            view_res: 0,
            vertices: 0,
            classes: Vec::new(),
            group_sizes: Vec::new(),
        }
    }

    /// Feeds more bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes consumed so far (the offset of the next byte the decoder needs).
    pub fn position(&self) -> u64 {
        self.base
    }

    /// The header, once read.
    pub fn header(&self) -> Option<&Header> {
        self.header.as_ref()
    }

    /// The TOC, once read.
    pub fn toc(&self) -> &[TocEntry] {
        &self.toc
    }

    /// Index of the next chunk to complete (None before the TOC or after the end).
    pub fn next_chunk(&self) -> Option<usize> {
        match self.state {
            State::Chunks(i) => Some(i),
            _ => None,
        }
    }

    fn take(&mut self, n: usize) -> Vec<u8> {
        let rest = self.buf.split_off(n);
        let head = std::mem::replace(&mut self.buf, rest);
        self.base += n as u64;
        head
    }

    /// The next event, `Ok(None)` when more bytes are needed.
    pub fn next_event(&mut self) -> Result<Option<Event>> {
        match &self.state {
            State::Header => {
                if self.buf.len() < HEADER_LEN {
                    // A wrong magic is reported as soon as 8 bytes are in.
                    if self.buf.len() >= 8 && self.buf[..8] != MAGIC {
                        return Err(ArchiveError::BadMagic);
                    }
                    return Ok(None);
                }
                let h = Header::parse(&self.buf[..HEADER_LEN])?;
                self.take(HEADER_LEN);
                self.header = Some(h);
                self.state = State::Toc(h);
                self.next_event()
            }
            State::Toc(h) => {
                let h = *h;
                let len = TOC_ENTRY_LEN * h.chunks as usize;
                if self.buf.len() < len {
                    return Ok(None);
                }
                let bytes = self.take(len);
                if crc32c::crc32c(&bytes) != h.toc_crc {
                    return Err(ArchiveError::corrupt(
                        "table of contents",
                        "checksum mismatch",
                    ));
                }
                let toc: Vec<TocEntry> = bytes
                    .chunks_exact(TOC_ENTRY_LEN)
                    .map(TocEntry::parse)
                    .collect();
                // Sizes are checked against limits and the declared length up front.
                let mut expect = h.body_start();
                for (i, e) in toc.iter().enumerate() {
                    if e.offset != expect || e.end() > h.file_len || e.end() < e.offset {
                        return Err(ArchiveError::corrupt(
                            "table of contents",
                            format!(
                                "entry {i} ({}) spans {}..{}, expected to start at {expect} within {} bytes",
                                e.name(),
                                e.offset,
                                e.end(),
                                h.file_len
                            ),
                        ));
                    }
                    if e.raw_len > MAX_CHUNK_LEN || e.stored_len > MAX_CHUNK_LEN {
                        return Err(ArchiveError::TooLarge {
                            what: e.name(),
                            size: e.raw_len.max(e.stored_len),
                            limit: MAX_CHUNK_LEN,
                        });
                    }
                    expect = e.end();
                }
                // The assembler counts on the spec's chunk order.
                chunk_order(&h, &toc)
                    .map_err(|why| ArchiveError::corrupt("table of contents", why))?;
                self.toc = toc.clone();
                self.state = State::Chunks(0);
                Ok(Some(Event::Toc(h, toc)))
            }
            State::Chunks(i) => {
                let i = *i;
                if i >= self.toc.len() {
                    self.state = State::Done;
                    return Ok(Some(Event::End));
                }
                let e = self.toc[i];
                let n = e.stored_len as usize;
                if self.buf.len() < n {
                    return Ok(None);
                }
                let stored = self.take(n);
                self.state = State::Chunks(i + 1);
                if crc32c::crc32c(&stored) != e.crc {
                    return Err(ArchiveError::corrupt(e.name(), "checksum mismatch"));
                }
                let raw = match e.codec {
                    CODEC_STORED => stored,
                    CODEC_ZSTD => {
                        // Streamed, so memory grows with what really decodes,
                        // not with a (possibly corrupt) declared length.
                        use std::io::Read;
                        let mut out = Vec::new();
                        zstd::stream::read::Decoder::new(&stored[..])
                            .and_then(|d| d.take(e.raw_len + 1).read_to_end(&mut out))
                            .map_err(|err| {
                                ArchiveError::corrupt(e.name(), format!("zstd: {err}"))
                            })?;
                        if out.len() as u64 != e.raw_len {
                            return Err(ArchiveError::corrupt(
                                e.name(),
                                format!("decoded to {} bytes, TOC says {}", out.len(), e.raw_len),
                            ));
                        }
                        out
                    }
                    c => {
                        return Err(ArchiveError::corrupt(
                            e.name(),
                            format!("unknown codec {c}"),
                        ));
                    }
                };
                self.decode_chunk(&e, &raw).map(Some)
            }
            State::Done => Ok(None),
        }
    }

    fn decode_chunk(&mut self, e: &TocEntry, raw: &[u8]) -> Result<Event> {
        match e.kind {
            KIND_MANIFEST => {
                let m: Manifest = serde_json::from_slice(raw)
                    .map_err(|err| ArchiveError::corrupt(e.name(), format!("bad JSON: {err}")))?;
                Ok(Event::Manifest(Box::new(m)))
            }
            KIND_GEOMETRY => {
                let chunk =
                    parse_geometry(raw).map_err(|why| ArchiveError::corrupt(e.name(), why))?;
                let g = &chunk.geometry;
                let groups = self.header.map(|h| h.groups as usize).unwrap_or(0);
                if g.size_classes.len() != groups {
                    return Err(ArchiveError::corrupt(
                        e.name(),
                        format!(
                            "{} size classes, the header declares {groups} groups",
                            g.size_classes.len()
                        ),
                    ));
                }
                self.view_res = g.view_res;
                self.vertices = g.positions.len();
                self.classes = g.size_classes.clone();
                let mut sizes = vec![(0usize, 0usize); g.size_classes.len()];
                for &c in &g.triangle_class {
                    sizes[c as usize].0 += 1;
                }
                for v in &chunk.views {
                    if let Some(s) = sizes.get_mut(v.group as usize) {
                        s.1 += 1;
                    }
                }
                self.group_sizes = sizes;
                Ok(Event::Geometry(Box::new(chunk)))
            }
            KIND_TERM => {
                if self.classes.is_empty() {
                    return Err(ArchiveError::corrupt(
                        e.name(),
                        "a term chunk before the geometry",
                    ));
                }
                let disc = self.header.as_ref().is_some_and(|h| h.major >= 2);
                let t = parse_term(
                    raw,
                    e,
                    &self.classes,
                    self.view_res,
                    disc,
                    &self.group_sizes,
                )
                .map_err(|why| ArchiveError::corrupt(e.name(), why))?;
                Ok(Event::Term(Box::new(t)))
            }
            // Kind 4 is the coarse level in 2.x; 1.x skips it as an unknown kind.
            KIND_COARSE if self.header.is_some_and(|h| h.major >= 2) => {
                if self.classes.is_empty() {
                    return Err(ArchiveError::corrupt(
                        e.name(),
                        "a coarse chunk before the geometry",
                    ));
                }
                parse_coarse(raw, self.vertices)
                    .map(Event::Coarse)
                    .map_err(|why| ArchiveError::corrupt(e.name(), why))
            }
            k => Ok(Event::Skipped(k)),
        }
    }
}
