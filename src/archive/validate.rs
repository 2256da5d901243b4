//! `lfm validate` (every MUST of the spec, one line per violation) and
//! `lfm inspect` (header, manifest summary, chunk table, bytes per term).

use super::decode::{Assembler, Decoder, Event};
use super::format::*;
use super::{Manifest, Result};
use serde::Serialize;

/// Checks every MUST of the spec on the bytes of a whole archive (a
/// truncated one fails the length rule, and its complete chunks are still
/// checked). Returns the violations; empty means valid.
pub fn validate_bytes(bytes: &[u8]) -> Vec<String> {
    let mut v = Vec::new();
    if bytes.len() < HEADER_LEN {
        v.push(format!(
            "the file has {} bytes, fewer than the 64-byte header",
            bytes.len()
        ));
        return v;
    }
    let h = match Header::parse(&bytes[..HEADER_LEN]) {
        Ok(h) => h,
        Err(e) => {
            v.push(format!("header: {e}"));
            return v;
        }
    };
    if h.flags != 0 {
        v.push(format!("header: flags are {:#x}, must be 0", h.flags));
    }
    if !Header::reserved_zero(bytes) {
        v.push("header: reserved bytes 36..60 are not zero".into());
    }
    let toc_end = h.body_start() as usize;
    if bytes.len() < toc_end {
        v.push(format!(
            "truncated: the table of contents ends at byte {toc_end}, the file has {}",
            bytes.len()
        ));
        return v;
    }
    let toc_bytes = &bytes[HEADER_LEN..toc_end];
    if crc32c::crc32c(toc_bytes) != h.toc_crc {
        v.push("table of contents: checksum mismatch".into());
        return v;
    }
    let toc: Vec<TocEntry> = toc_bytes
        .chunks_exact(TOC_ENTRY_LEN)
        .map(TocEntry::parse)
        .collect();
    v.extend(toc_violations(&h, &toc));
    if (bytes.len() as u64) != h.file_len {
        v.push(format!(
            "the file has {} bytes, the header declares {}",
            bytes.len(),
            h.file_len
        ));
    }
    // Decode every chunk that is present.
    let mut d = Decoder::new();
    d.push(bytes);
    let mut a = Assembler::default();
    loop {
        match d.next_event() {
            Ok(Some(Event::End)) | Ok(None) => break,
            Ok(Some(Event::Skipped(k))) => {
                v.push(format!("note: skipped a chunk of unknown kind {k}"))
            }
            Ok(Some(ev)) => {
                if let Err(e) = a.apply(ev) {
                    v.push(e.to_string());
                    break;
                }
            }
            Err(e) => {
                v.push(e.to_string());
                break;
            }
        }
    }
    if let (Some(m), Some(model)) = (&a.manifest, a.model()) {
        let g = &model.geometry;
        if m.view_res != g.view_res
            || m.size_classes != g.size_classes
            || m.partition != g.partition
        {
            v.push(
                "manifest: view_res, size_classes or partition disagree with the geometry".into(),
            );
        }
        if m.terms != h.terms as u32 {
            v.push(format!(
                "manifest: terms {} but the header says {}",
                m.terms, h.terms
            ));
        }
        if g.size_classes.len() != h.groups as usize {
            v.push(format!(
                "header: {} groups but the geometry has {} size classes",
                h.groups,
                g.size_classes.len()
            ));
        }
    }
    v
}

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
    /// Complete terms in the bytes present.
    pub complete_terms: usize,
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

/// Inspects the bytes of an archive (a prefix is enough: header, TOC and manifest).
pub fn inspect_bytes(bytes: &[u8]) -> Result<Inspection> {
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
                t.bytes += e.stored_len;
                t.cumulative = e.end();
            }
            _ => terms.push(TermBytes {
                term: e.term,
                bytes: e.stored_len,
                cumulative: e.end(),
            }),
        }
    }
    let complete_terms = terms
        .iter()
        .take_while(|t| t.cumulative <= bytes.len() as u64)
        .count();
    Ok(Inspection {
        header: h,
        manifest,
        chunks: toc,
        terms,
        bytes_present: bytes.len() as u64,
        complete_terms,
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
                "truncated: {} of {} bytes present, {} complete terms",
                self.bytes_present, h.file_len, self.complete_terms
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

/// Reads the leading bytes that hold the header, the TOC and the manifest
/// through `read_at(offset, len)`, which may return fewer bytes at the end of
/// the data: two or three small reads, whatever the archive's size (one
/// [`PREFETCH`] read for archives of up to 64 terms and 8 groups).
pub fn read_head(
    mut read_at: impl FnMut(u64, u64) -> std::io::Result<Vec<u8>>,
    what: &str,
) -> Result<Vec<u8>> {
    let io = |source| super::ArchiveError::Io {
        path: what.into(),
        source,
    };
    let mut bytes = read_at(0, PREFETCH as u64).map_err(io)?;
    let mut extend = |bytes: &mut Vec<u8>, to: u64| -> Result<()> {
        let have = bytes.len() as u64;
        if to > have {
            let more = read_at(have, to - have).map_err(io)?;
            bytes.extend_from_slice(&more);
        }
        Ok(())
    };
    let h = Header::parse(&bytes)?;
    extend(&mut bytes, h.body_start())?;
    if let Some(first) = bytes
        .get(HEADER_LEN..HEADER_LEN + TOC_ENTRY_LEN)
        .map(TocEntry::parse)
    {
        // The manifest is the first chunk; a corrupt TOC is the decoder's to report.
        if first.kind == KIND_MANIFEST && first.stored_len <= MAX_CHUNK_LEN {
            extend(&mut bytes, first.end())?;
        }
    }
    Ok(bytes)
}
