//! `lfm validate`: every MUST of the spec, one line per violation.

use super::Manifest;
use super::assemble::Assembler;
use super::decode::{Decoder, Event};
use super::format::*;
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
    v.extend(orientation_violations(m));
    v.extend(poster_violations(m));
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

/// The optional `poster` (spec: *Manifest chunk*): an image file of the
/// type it names, within the size the head allows, with a size to show it at.
fn poster_violations(m: &Manifest) -> Vec<String> {
    let Some(p) = &m.poster else {
        return Vec::new();
    };
    let mut v = Vec::new();
    match p.bytes() {
        Ok(b) if b.len() > super::manifest::POSTER_MAX_BYTES => v.push(format!(
            "manifest: poster is {} bytes, more than {}",
            b.len(),
            super::manifest::POSTER_MAX_BYTES
        )),
        Ok(_) => {}
        Err(why) => v.push(format!("manifest: poster {why}")),
    }
    if !(1..=1024).contains(&p.width) || !(1..=1024).contains(&p.height) {
        v.push(format!(
            "manifest: poster is {}x{}; each side must be 1..=1024",
            p.width, p.height
        ));
    }
    v
}

/// The optional `up` and `default_view` members (spec: *Manifest chunk*):
/// unit vectors where the spec says unit (within 10⁻³), `forward` and the
/// view's `up` perpendicular, a field of view and a distance that a camera
/// can have.
fn orientation_violations(m: &Manifest) -> Vec<String> {
    let mut v = Vec::new();
    let len = |a: [f32; 3]| glam::Vec3::from(a).length();
    let unit = |a: [f32; 3]| a.iter().all(|x| x.is_finite()) && (len(a) - 1.0).abs() <= 1e-3;
    if let Some(up) = m.up
        && !unit(up)
    {
        v.push(format!("manifest: up {up:?} is not a unit vector"));
    }
    if let Some(d) = &m.default_view {
        if !d.eye.iter().all(|x| x.is_finite()) {
            v.push(format!(
                "manifest: default_view eye {:?} is not finite",
                d.eye
            ));
        }
        for (what, a) in [("forward", d.forward), ("up", d.up)] {
            if !unit(a) {
                v.push(format!(
                    "manifest: default_view {what} {a:?} is not a unit vector"
                ));
            }
        }
        let dot = glam::Vec3::from(d.forward).dot(glam::Vec3::from(d.up));
        if dot.is_nan() || dot.abs() > 1e-3 {
            v.push(format!(
                "manifest: default_view forward and up are not perpendicular (dot {dot})"
            ));
        }
        if !(d.fov_deg > 0.0 && d.fov_deg < 180.0) {
            v.push(format!(
                "manifest: default_view fov_deg {} outside (0, 180)",
                d.fov_deg
            ));
        }
        if !(d.target_distance > 0.0 && d.target_distance.is_finite()) {
            v.push(format!(
                "manifest: default_view target_distance {} is not positive",
                d.target_distance
            ));
        }
    }
    v
}
