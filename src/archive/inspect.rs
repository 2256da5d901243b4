//! `lfm inspect`: header, manifest summary, chunk table, bytes per term.

use super::decode::{Decoder, Event};
use super::format::*;
use super::{Manifest, Result};
use serde::Serialize;

/// What `lfm inspect` shows.
#[derive(Debug, Clone, Serialize)]
pub struct Inspection {
    /// The header.
    pub header: Header,
    /// The manifest, when its chunk is present and intact.
    pub manifest: Option<Manifest>,
    /// Every chunk.
    pub chunks: Vec<TocEntry>,
    /// Per term: (term, stored bytes, cumulative bytes from the file start).
    pub terms: Vec<TermBytes>,
    /// Bytes present.
    pub bytes_present: u64,
    /// Complete terms in the bytes present: with `verified`, exactly as the
    /// decoder counts them (checksums and chunk contents checked); without,
    /// the terms whose chunks lie inside the bytes present.
    pub complete_terms: usize,
    /// Whether every chunk present was decoded and its checksum checked.
    pub verified: bool,
    /// With `verified`, why decoding stopped before the declared end, if it did.
    pub stopped: Option<String>,
}

/// Bytes of one term.
#[derive(Debug, Clone, Serialize)]
pub struct TermBytes {
    /// Term.
    pub term: u16,
    /// Stored bytes of its chunks.
    pub bytes: u64,
    /// Bytes from the file start through this term.
    pub cumulative: u64,
}

/// Inspects the bytes of an archive or of a prefix of one. With `verify`,
/// every chunk present is decoded (checksums included) and complete terms are
/// counted as the decoder counts them; without, only the header, the TOC and
/// the manifest are read, which is all a server's listing needs.
pub fn inspect_bytes(bytes: &[u8], verify: bool) -> Result<Inspection> {
    let h = Header::parse(bytes)?;
    let toc_end = h.body_start() as usize;
    if bytes.len() < toc_end {
        return Err(super::ArchiveError::Truncated {
            what: "table of contents".into(),
            have: bytes.len() as u64,
            need: toc_end as u64,
        });
    }
    let toc: Vec<TocEntry> = bytes[HEADER_LEN..toc_end]
        .chunks_exact(TOC_ENTRY_LEN)
        .map(TocEntry::parse)
        .collect();
    let mut d = Decoder::new();
    let first = toc
        .first()
        .map(|e| e.end() as usize)
        .unwrap_or(toc_end)
        .min(bytes.len());
    d.push(&bytes[..first]);
    let mut manifest = None;
    while let Ok(Some(ev)) = d.next_event() {
        if let Event::Manifest(m) = ev {
            manifest = Some(*m);
            break;
        }
    }
    let mut terms: Vec<TermBytes> = Vec::new();
    for e in toc.iter().filter(|e| e.kind == KIND_TERM) {
        match terms.last_mut() {
            Some(t) if t.term == e.term => {
                // Saturating: a corrupt TOC may declare any lengths.
                t.bytes = t.bytes.saturating_add(e.stored_len);
                t.cumulative = e.end();
            }
            _ => terms.push(TermBytes {
                term: e.term,
                bytes: e.stored_len,
                cumulative: e.end(),
            }),
        }
    }
    // The TOC's checksum is cheap and every figure below rests on it.
    let (complete_terms, stopped) = if crc32c::crc32c(&bytes[HEADER_LEN..toc_end]) != h.toc_crc {
        (
            0,
            Some("corrupt table of contents: checksum mismatch".to_string()),
        )
    } else if verify {
        let (_, status) = super::read::read_bytes(bytes, None);
        (status.complete_terms, status.stopped)
    } else {
        let n = terms
            .iter()
            .take_while(|t| t.cumulative <= bytes.len() as u64)
            .count();
        (n, None)
    };
    Ok(Inspection {
        header: h,
        manifest,
        chunks: toc,
        terms,
        bytes_present: bytes.len() as u64,
        complete_terms,
        verified: verify,
        stopped,
    })
}

impl std::fmt::Display for Inspection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let h = &self.header;
        writeln!(
            f,
            "lfm archive v{}.{}, {} bytes, {} chunks, {} terms, {} size groups",
            h.major, h.minor, h.file_len, h.chunks, h.terms, h.groups
        )?;
        if self.bytes_present < h.file_len {
            writeln!(
                f,
                "truncated: {} of {} bytes present",
                self.bytes_present, h.file_len
            )?;
        }
        if self.verified {
            writeln!(
                f,
                "verified: {} of {} terms complete{}",
                self.complete_terms,
                h.terms,
                match &self.stopped {
                    Some(why) => format!("; stopped: {why}"),
                    None => String::new(),
                }
            )?;
        } else {
            writeln!(
                f,
                "not verified (--no-verify): {} of {} terms lie in the bytes present",
                self.complete_terms, h.terms
            )?;
        }
        if let Some(m) = &self.manifest {
            writeln!(
                f,
                "generator {}, {:?} partition, {}, view maps {}x{}, size classes {:?}",
                m.generator, m.partition, m.colour_space, m.view_res, m.view_res, m.size_classes
            )?;
            writeln!(
                f,
                "terms rule {}, terms per element {:?}",
                m.terms_rule, m.terms_per_element
            )?;
            writeln!(
                f,
                "capture: {} triangles, {} vertices, {} train + {} test views at {}x{}",
                m.capture.triangles,
                m.capture.vertices,
                m.capture.train_views,
                m.capture.test_views,
                m.capture.image_width,
                m.capture.image_height
            )?;
            if let Some(p) = &m.poster {
                let size = p
                    .bytes()
                    .map(|b| format!("{} bytes", b.len()))
                    .unwrap_or_else(|why| format!("unreadable: {why}"));
                writeln!(
                    f,
                    "poster: {}x{} {}, {size}, drawn from {} with {} terms",
                    p.width, p.height, p.media_type, p.camera, p.terms
                )?;
            }
        }
        writeln!(
            f,
            "{:>5} {:<24} {:>6} {:>12} {:>12} {:>12} {:>10}",
            "chunk", "kind", "codec", "offset", "stored", "raw", "crc32c"
        )?;
        for (i, e) in self.chunks.iter().enumerate() {
            let codec = match e.codec {
                CODEC_STORED => "stored".to_string(),
                CODEC_ZSTD => "zstd".to_string(),
                c => c.to_string(),
            };
            writeln!(
                f,
                "{i:>5} {:<24} {codec:>6} {:>12} {:>12} {:>12} {:>10x}",
                e.name(),
                e.offset,
                e.stored_len,
                e.raw_len,
                e.crc
            )?;
        }
        writeln!(f, "{:>5} {:>12} {:>14}", "term", "bytes", "cumulative")?;
        for t in &self.terms {
            writeln!(f, "{:>5} {:>12} {:>14}", t.term, t.bytes, t.cumulative)?;
        }
        Ok(())
    }
}
