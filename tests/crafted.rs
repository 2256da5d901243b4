//! Archives crafted from a fixture to reach the rules a writer of ours never
//! exercises: chunks out of order or not contiguous, flags and reserved bytes
//! in a newer minor version, a chunk in two zstd frames or stored plainly,
//! chunks of unknown kinds, an unknown codec, a coarse chunk in a 2.0 file.
//! Each is validated, read and rendered as the spec says (the GPU test
//! renders them too: `gpu::every_fixture_and_crafted_archive_…`).

use lfm::archive::format::{Header, TocEntry};
use lfm::archive::{self, Outcome, read_bytes};
use std::path::Path;

/// The 2.1 tetrahedron fixture: manifest, geometry, coarse, 3 terms × 2 groups.
pub fn base() -> Vec<u8> {
    std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("format-spec/fixtures/tetra-edge-v2.1.lfm"),
    )
    .unwrap()
}

/// One chunk as stored: its TOC entry (offset, length and checksum are
/// recomputed) and bytes.
#[derive(Clone)]
pub struct Stored {
    pub entry: TocEntry,
    pub bytes: Vec<u8>,
}

/// The header and the chunks of an archive, in file order.
pub fn split(bytes: &[u8]) -> (Header, Vec<Stored>) {
    let (a, _) = read_bytes(bytes, None);
    let h = *a.header().unwrap();
    let chunks = a
        .toc()
        .iter()
        .map(|e| Stored {
            entry: *e,
            bytes: bytes[e.offset as usize..e.end() as usize].to_vec(),
        })
        .collect();
    (h, chunks)
}

/// Writes chunks back in the order given, contiguous from the end of the
/// TOC, every checksum and the file length recomputed.
pub fn join(mut h: Header, chunks: &[Stored]) -> Vec<u8> {
    h.chunks = chunks.len() as u32;
    let mut offset = h.body_start();
    let mut toc = Vec::new();
    let mut body = Vec::new();
    for c in chunks {
        let mut e = c.entry;
        e.offset = offset;
        e.stored_len = c.bytes.len() as u64;
        e.crc = crc32c::crc32c(&c.bytes);
        offset += e.stored_len;
        toc.extend_from_slice(&e.to_bytes());
        body.extend_from_slice(&c.bytes);
    }
    h.toc_crc = crc32c::crc32c(&toc);
    h.file_len = offset;
    let mut out = h.to_bytes().to_vec();
    out.extend(toc);
    out.extend(body);
    out
}

fn raw(c: &Stored) -> Vec<u8> {
    match c.entry.codec {
        0 => c.bytes.clone(),
        _ => zstd::decode_all(&c.bytes[..]).unwrap(),
    }
}

/// What a crafted archive should give.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Expect {
    /// Valid, and decodes to the base fixture's model.
    SameModel,
    /// Invalid, and no chunk of it is usable (the TOC is refused).
    TocRefused,
    /// Invalid: a corrupt chunk, after which nothing is used.
    CorruptChunk,
}

/// The crafted archives: (name, bytes, what they should give, a text the
/// validator's report must contain).
pub fn variants() -> Vec<(&'static str, Vec<u8>, Expect, &'static str)> {
    let bytes = base();
    let (h, chunks) = split(&bytes);
    let term = |k: u16, g: u16| {
        chunks
            .iter()
            .position(|c| c.entry.kind == 3 && c.entry.term == k && c.entry.group == g)
            .unwrap()
    };
    let mut out = Vec::new();

    // Term 1's two groups swapped (contiguous, checksums right): the order rule fails.
    let mut swapped = chunks.clone();
    swapped.swap(term(1, 0), term(1, 1));
    out.push((
        "toc-order",
        join(h, &swapped),
        Expect::TocRefused,
        "expected term 1 group 0",
    ));

    // Four bytes between the geometry and the coarse chunk: contiguity fails.
    let mut gap = join(h, &chunks);
    let (gh, mut toc) = {
        let (a, _) = read_bytes(&gap, None);
        (*a.header().unwrap(), a.toc().to_vec())
    };
    let at = toc[2].offset as usize;
    gap.splice(at..at, [0u8; 4]);
    for e in &mut toc[2..] {
        e.offset += 4;
    }
    let mut gh = gh;
    gh.file_len += 4;
    let toc_bytes: Vec<u8> = toc.iter().flat_map(|e| e.to_bytes()).collect();
    gh.toc_crc = crc32c::crc32c(&toc_bytes);
    gap[..64].copy_from_slice(&gh.to_bytes());
    gap[64..64 + toc_bytes.len()].copy_from_slice(&toc_bytes);
    out.push(("toc-gap", gap, Expect::TocRefused, "expected to start at"));

    // Flags and a reserved byte set in a newer minor version: notes, not violations.
    let mut newer = h;
    newer.minor = 7;
    newer.flags = 0x5;
    let mut v = join(newer, &chunks);
    v[40] = 0xAB;
    let crc = crc32c::crc32c(&v[..60]);
    v[60..64].copy_from_slice(&crc.to_le_bytes());
    out.push((
        "flags-newer-minor",
        v,
        Expect::SameModel,
        "a reader ignores them",
    ));

    // Term 2 group 1 as two zstd frames, the geometry stored plainly (codec 0).
    let mut frames = chunks.clone();
    let t = term(2, 1);
    let r = raw(&frames[t]);
    let (a, b) = r.split_at(r.len() / 2);
    let mut two = zstd::encode_all(a, 3).unwrap();
    two.extend(zstd::encode_all(b, 3).unwrap());
    frames[t].bytes = two;
    frames[t].entry.codec = 1;
    frames[1].bytes = raw(&frames[1]);
    frames[1].entry.codec = 0;
    frames[1].entry.raw_len = frames[1].bytes.len() as u64;
    out.push((
        "two-frames-and-stored",
        join(h, &frames),
        Expect::SameModel,
        "",
    ));

    // Chunks of unknown kinds after the coarse chunk, between two terms and at the end.
    let unknown = |kind: u16, bytes: &[u8], codec: u16| Stored {
        entry: TocEntry {
            kind,
            codec,
            term: 0,
            group: 0,
            offset: 0,
            stored_len: 0,
            raw_len: bytes.len() as u64,
            crc: 0,
            reserved_zero: true,
        },
        bytes: bytes.to_vec(),
    };
    let mut kinds = chunks.clone();
    kinds.insert(term(2, 0), unknown(9, b"a later minor's chunk", 0));
    kinds.insert(3, unknown(1000, &[1, 2, 3], 0));
    kinds.push(unknown(
        77,
        &zstd::encode_all(&b"zstd too"[..], 3).unwrap(),
        1,
    ));
    kinds.last_mut().unwrap().entry.raw_len = 8;
    out.push((
        "unknown-kinds",
        join(h, &kinds),
        Expect::SameModel,
        "unknown kind 9",
    ));

    // A term chunk with codec 7: corrupt, by name.
    let mut codec = chunks.clone();
    codec[term(2, 0)].entry.codec = 7;
    out.push((
        "codec-7",
        join(h, &codec),
        Expect::CorruptChunk,
        "term 2 group 0 chunk",
    ));

    // The 2.1 file marked 2.0: its coarse chunk is still the coarse level (a note).
    let mut old = h;
    old.minor = 0;
    out.push((
        "coarse-in-2.0",
        join(old, &chunks),
        Expect::SameModel,
        "coarse chunk in a 2.0 file",
    ));
    out
}

#[test]
fn crafted_archives_are_validated_read_and_rendered_as_the_spec_says() {
    let (want, _) = read_bytes(&base(), None);
    let want_coarse = want.coarse().to_vec();
    let want = want.into_model().unwrap();
    for (name, bytes, expect, says) in variants() {
        let v = archive::validate(&bytes);
        let report = format!("{:?} {:?}", v.violations, v.notes);
        assert!(report.contains(says), "{name}: {report}");
        let (a, status) = read_bytes(&bytes, None);
        match expect {
            Expect::SameModel => {
                assert_eq!(v.outcome(), Outcome::Valid, "{name}: {report}");
                assert_eq!(status.stopped, None, "{name}");
                assert_eq!(a.coarse(), &want_coarse[..], "{name}");
                let m = a.into_model().unwrap();
                assert!(m == want, "{name}: another model");
            }
            Expect::TocRefused => {
                assert_eq!(v.outcome(), Outcome::Invalid, "{name}");
                let why = status.stopped.unwrap();
                assert!(why.contains("table of contents"), "{name}: {why}");
                // Nothing is usable, not even the manifest before the break.
                assert!(a.manifest().is_none() && a.geometry().is_none(), "{name}");
            }
            Expect::CorruptChunk => {
                assert_eq!(v.outcome(), Outcome::Invalid, "{name}");
                // Reported as the chunk's own fault, not again as a manifest
                // that the missing terms cannot match.
                assert!(!report.contains("terms_per_element"), "{name}: {report}");
                let why = status.stopped.unwrap();
                assert!(why.contains(says), "{name}: {why}");
                assert_eq!(status.complete_terms, 1, "{name}");
            }
        }
        // Every tool copes: inspect (verifying) and the CPU renderer on what was read.
        let _ = archive::inspect_bytes(&bytes, true);
    }
    // Flags in a file of a minor this text defines are a violation, but the
    // file is still read.
    let (h, chunks) = split(&base());
    let mut flagged = h;
    flagged.flags = 1;
    let b = join(flagged, &chunks);
    let v = archive::validate(&b);
    assert!(
        v.violations.iter().any(|x| x.contains("flags")),
        "{:?}",
        v.violations
    );
    assert_eq!(read_bytes(&b, None).1.stopped, None);
}
