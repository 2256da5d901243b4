//! `lfm validate` (every MUST of the spec, one line per violation) and
//! `lfm inspect` (header, manifest summary, chunk table, bytes per term).

use super::assemble::Assembler;
use super::decode::{Decoder, Event};
use super::format::*;
use super::{Manifest, Result};
use serde::Serialize;

/// What `lfm validate` found.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Validation {
    /// Every MUST that fails, one line each; empty when all hold.
    pub violations: Vec<String>,
    /// Things a reader skips but a writer may want to know (unknown chunk kinds).
    pub notes: Vec<String>,
    /// Bytes given.
    pub bytes: u64,
    /// Bytes the header declares (0 when the header is unreadable).
    pub declared_bytes: u64,
    /// Terms complete in the bytes given.
    pub complete_terms: usize,
    /// Terms the header declares.
    pub declared_terms: usize,
}

/// The three outcomes, each with its exit status (spec: *Validation*).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// A complete archive: every MUST holds. Exit status 0.
    Valid,
    /// A valid prefix: it ends at a chunk boundary before the declared end,
    /// and every MUST that its bytes can be checked against holds. Exit status 3.
    Prefix,
    /// At least one MUST fails. Exit status 1.
    Invalid,
}

impl Outcome {
    /// The exit status `lfm validate` uses.
    pub fn exit_code(self) -> i32 {
        match self {
            Outcome::Valid => 0,
            Outcome::Prefix => 3,
            Outcome::Invalid => 1,
        }
    }
}

impl Validation {
    /// Which of the three outcomes.
    pub fn outcome(&self) -> Outcome {
        if !self.violations.is_empty() {
            Outcome::Invalid
        } else if self.bytes < self.declared_bytes {
            Outcome::Prefix
        } else {
            Outcome::Valid
        }
    }
}

/// The violations and notes of [`validate`] as one list, notes prefixed `note:`.
pub fn validate_bytes(bytes: &[u8]) -> Vec<String> {
    let v = validate(bytes);
    let mut out = v.violations;
    out.extend(v.notes.into_iter().map(|n| format!("note: {n}")));
    out
}

/// Checks every MUST of the spec on the bytes of an archive or of a prefix
/// of one. A prefix that ends at a chunk boundary is checked as far as its
/// bytes go and is not a violation (a prefix ending inside a chunk is).
pub fn validate(bytes: &[u8]) -> Validation {
    let mut r = Validation {
        bytes: bytes.len() as u64,
        ..Default::default()
    };
    let v = &mut r.violations;
    if bytes.len() < HEADER_LEN {
        v.push(format!(
            "the file has {} bytes, fewer than the 64-byte header",
            bytes.len()
        ));
        return r;
    }
    let h = match Header::parse(&bytes[..HEADER_LEN]) {
        Ok(h) => h,
        Err(e) => {
            v.push(format!("header: {e}"));
            return r;
        }
    };
    r.declared_bytes = h.file_len;
    r.declared_terms = h.terms as usize;
    // Flags and reserved bytes MUST be zero up to the minor this validator
    // knows; a newer minor may give them a meaning, so there they are notes
    // (spec: *Header*). No reader refuses a file for them.
    let newer = h.major == MAJOR && h.minor > MINOR;
    let (flags, reserved) = (h.flags != 0, !Header::reserved_zero(bytes));
    let what = |w: &str| format!("header: {w}");
    if flags && newer {
        r.notes.push(what(&format!(
            "flags {:#x} in a {}.{} file (this validator knows 2.{MINOR}; a reader ignores them)",
            h.flags, h.major, h.minor
        )));
    } else if flags {
        v.push(what(&format!("flags are {:#x}, must be 0", h.flags)));
    }
    if reserved && newer {
        r.notes.push(what(&format!(
            "reserved bytes 36..60 are not zero in a {}.{} file (a reader ignores them)",
            h.major, h.minor
        )));
    } else if reserved {
        v.push(what("reserved bytes 36..60 are not zero"));
    }
    let toc_end = h.body_start() as usize;
    if bytes.len() < toc_end {
        v.push(format!(
            "truncated inside the table of contents: it ends at byte {toc_end}, the file has {}",
            bytes.len()
        ));
        return r;
    }
    let toc_bytes = &bytes[HEADER_LEN..toc_end];
    if crc32c::crc32c(toc_bytes) != h.toc_crc {
        v.push("table of contents: checksum mismatch".into());
        return r;
    }
    let toc: Vec<TocEntry> = toc_bytes
        .chunks_exact(TOC_ENTRY_LEN)
        .map(TocEntry::parse)
        .collect();
    v.extend(toc_violations(&h, &toc));
    if (h.major, h.minor) == (2, 0) && toc.iter().any(|e| e.kind == KIND_COARSE) {
        r.notes.push(
            "a coarse chunk in a 2.0 file: 2.1 readers use it, 2.0 readers skip it; \
             a writer marks such a file 2.1"
                .into(),
        );
    }
    let len = bytes.len() as u64;
    if len > h.file_len {
        v.push(format!(
            "{} bytes after the declared end at byte {}",
            len - h.file_len,
            h.file_len
        ));
    } else if len < h.file_len && len != h.body_start() && !toc.iter().any(|e| e.end() == len) {
        // A clean prefix ends where a chunk ends; name the chunk it cuts.
        let cut = toc
            .iter()
            .find(|e| e.offset < len && e.end() > len)
            .map(|e| format!("the {} (bytes {}..{})", e.name(), e.offset, e.end()))
            .unwrap_or_else(|| "a chunk".into());
        v.push(format!(
            "truncated at byte {len} inside {cut}; the header declares {} bytes",
            h.file_len
        ));
    }
    // Decode every chunk that is present.
    let mut d = Decoder::new();
    d.push(bytes);
    let mut a = Assembler::default();
    let mut failed = false;
    loop {
        match d.next_event() {
            Ok(Some(Event::End)) | Ok(None) => break,
            Ok(Some(Event::Skipped(k))) => {
                r.notes.push(format!("skipped a chunk of unknown kind {k}"))
            }
            Ok(Some(ev)) => {
                if let Err(e) = a.apply(ev) {
                    v.push(e.to_string());
                    failed = true;
                    break;
                }
            }
            Err(e) => {
                v.push(e.to_string());
                failed = true;
                break;
            }
        }
    }
    r.complete_terms = a.complete_terms();
    // The decoded terms can be held against the manifest's histogram only
    // when every one of them decoded: a corrupt chunk is reported once, by
    // itself, not again as a histogram that the missing terms cannot match.
    let complete = len == h.file_len && !failed && a.complete_terms() == h.terms as usize;
    let luma: Vec<u32> = a.present_counts().iter().map(|c| c[0]).collect();
    // The manifest is small; the model is taken, not copied.
    let manifest = a.manifest().cloned();
    if let (Some(m), Some(model)) = (manifest, a.into_model()) {
        v.extend(manifest_violations(&h, &m, &model, &luma, complete));
    }
    r
}

/// The manifest's agreement with the header and the geometry (and, for a
/// complete archive, with the decoded terms). Rules marked 1.1 in the spec
/// apply to files of minor version 1 and later; 1.0 writers did not keep them.
fn manifest_violations(
    h: &Header,
    m: &Manifest,
    model: &crate::model::Model,
    luma_terms: &[u32],
    complete: bool,
) -> Vec<String> {
    let mut v = Vec::new();
    let g = &model.geometry;
    if m.view_res != g.view_res {
        v.push(format!(
            "manifest: view_res {} but the geometry's is {}",
            m.view_res, g.view_res
        ));
    }
    if m.size_classes != g.size_classes {
        v.push(format!(
            "manifest: size_classes {:?} but the geometry's are {:?}",
            m.size_classes, g.size_classes
        ));
    }
    if m.partition != g.partition {
        v.push(format!(
            "manifest: partition {:?} but the geometry's is {:?}",
            m.partition, g.partition
        ));
    }
    if m.terms != h.terms as u32 {
        v.push(format!(
            "manifest: terms {} but the header says {}",
            m.terms, h.terms
        ));
    }
    if h.minor < 1 {
        return v;
    }
    let (nv, nt) = (g.positions.len() as u64, g.triangles.len() as u64);
    if (m.capture.triangles, m.capture.vertices) != (nt, nv) {
        v.push(format!(
            "manifest: capture has {} triangles and {} vertices, the geometry {nt} and {nv}",
            m.capture.triangles, m.capture.vertices
        ));
    }
    if m.capture.train_views == 0 && m.photo_bytes != 0 {
        v.push(format!(
            "manifest: photo_bytes {} with no training views",
            m.photo_bytes
        ));
    }
    if m.raw_resampled_bytes != g.raw_resampled_bytes() {
        v.push(format!(
            "manifest: raw_resampled_bytes {} but the geometry gives {}",
            m.raw_resampled_bytes,
            g.raw_resampled_bytes()
        ));
    }
    if complete {
        let mut hist = std::collections::BTreeMap::new();
        for n in luma_terms {
            *hist.entry(n.to_string()).or_insert(0u64) += 1;
        }
        if hist != m.terms_per_element {
            v.push(format!(
                "manifest: terms_per_element {:?} but the terms give {hist:?}",
                m.terms_per_element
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
