//! Format constants and fixed-size records of the archive
//! (`format-spec/v2/spec.md`; version 1 is read too), with their byte encodings.

use super::{ArchiveError, Result};

/// `\x89LFM\r\n\x1a\n`: the high byte and the line endings catch text-mode transfers.
pub const MAGIC: [u8; 8] = [0x89, b'L', b'F', b'M', 0x0D, 0x0A, 0x1A, 0x0A];
/// Major version written: 2 stores only view-map cells inside the unit disc.
pub const MAJOR: u16 = 2;
/// Minor version written: 2.1 adds the coarse chunk, which 2.0 readers skip.
pub const MINOR: u16 = 1;
/// Oldest major version read (1.x files stay readable).
pub const MIN_MAJOR: u16 = 1;
/// Header size.
pub const HEADER_LEN: usize = 64;
/// TOC entry size.
pub const TOC_ENTRY_LEN: usize = 48;
/// Most chunks an archive may declare.
pub const MAX_CHUNKS: u32 = 65_536;
/// Largest uncompressed chunk.
pub const MAX_CHUNK_LEN: u64 = 1 << 30;
/// The prefetch budget: header, TOC and manifest fit in this many bytes for
/// archives of up to about 300 chunks (spec: *Prefetch budget*).
pub const PREFETCH: usize = 16 * 1024;

/// Largest size class (texels per triangle side): a 3s-wide block must fit a
/// 4096-texel page row, and 1024 keeps a page's texel count within u32.
pub const MAX_SIZE_CLASS: u32 = 1024;
/// Largest view-map resolution.
pub const MAX_VIEW_RES: u32 = 1024;

/// The manifest's name of a colour space (spec: *Manifest chunk*).
pub fn colour_space_name(c: crate::model::ColourSpace) -> &'static str {
    match c {
        crate::model::ColourSpace::YCrCb => "linear-ycrcb-bt601",
        crate::model::ColourSpace::Rgb => "linear-rgb",
    }
}

/// The colour space a manifest names; `None` for a name this reader does not know.
pub fn colour_space_from_name(s: &str) -> Option<crate::model::ColourSpace> {
    match s {
        "linear-ycrcb-bt601" => Some(crate::model::ColourSpace::YCrCb),
        "linear-rgb" => Some(crate::model::ColourSpace::Rgb),
        _ => None,
    }
}

/// Chunk kinds.
pub const KIND_MANIFEST: u16 = 1;
/// Geometry chunk.
pub const KIND_GEOMETRY: u16 = 2;
/// Term chunk.
pub const KIND_TERM: u16 = 3;
/// Coarse chunk (2.1): a colour per vertex, between the geometry and term 1.
pub const KIND_COARSE: u16 = 4;
/// Stored as is.
pub const CODEC_STORED: u16 = 0;
/// zstd.
pub const CODEC_ZSTD: u16 = 1;

/// The fixed header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Header {
    /// Major version.
    pub major: u16,
    /// Minor version.
    pub minor: u16,
    /// Flags (0 in 1.0).
    pub flags: u32,
    /// Chunks in the TOC.
    pub chunks: u32,
    /// CRC-32C of the TOC bytes.
    pub toc_crc: u32,
    /// Length of the complete archive.
    pub file_len: u64,
    /// Terms stored.
    pub terms: u16,
    /// Size groups.
    pub groups: u16,
}

impl Header {
    /// Where the first chunk starts.
    pub fn body_start(&self) -> u64 {
        (HEADER_LEN + TOC_ENTRY_LEN * self.chunks as usize) as u64
    }

    /// Encodes the 64 bytes, computing the header checksum.
    pub fn to_bytes(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[..8].copy_from_slice(&MAGIC);
        b[8..10].copy_from_slice(&self.major.to_le_bytes());
        b[10..12].copy_from_slice(&self.minor.to_le_bytes());
        b[12..16].copy_from_slice(&self.flags.to_le_bytes());
        b[16..20].copy_from_slice(&self.chunks.to_le_bytes());
        b[20..24].copy_from_slice(&self.toc_crc.to_le_bytes());
        b[24..32].copy_from_slice(&self.file_len.to_le_bytes());
        b[32..34].copy_from_slice(&self.terms.to_le_bytes());
        b[34..36].copy_from_slice(&self.groups.to_le_bytes());
        let crc = crc32c::crc32c(&b[..60]);
        b[60..64].copy_from_slice(&crc.to_le_bytes());
        b
    }

    /// Decodes and checks the header: magic, checksum, major version, limits.
    /// Reserved bytes and flags are reported by `validate`, not refused here,
    /// so that newer minor versions stay readable.
    pub fn parse(b: &[u8]) -> Result<Header> {
        if b.len() < HEADER_LEN {
            return Err(ArchiveError::Truncated {
                what: "header".into(),
                have: b.len() as u64,
                need: HEADER_LEN as u64,
            });
        }
        if b[..8] != MAGIC {
            return Err(ArchiveError::BadMagic);
        }
        // Every major version keeps the magic, the version at 8..12 and the
        // header checksum at 60..64 (spec: *Header*), so the checksum is
        // checked first: a flipped version byte reads as corruption, not
        // as a version this reader does not know.
        let major = u16_at(b, 8);
        let crc = u32_at(b, 60);
        if crc32c::crc32c(&b[..60]) != crc {
            return Err(ArchiveError::Corrupt {
                what: "header".into(),
                why: format!(
                    "header checksum mismatch (bytes 0..60 give {:#010x}, byte 60 says {crc:#010x})",
                    crc32c::crc32c(&b[..60])
                ),
            });
        }
        if !(MIN_MAJOR..=MAJOR).contains(&major) {
            return Err(ArchiveError::UnsupportedVersion {
                major,
                minor: u16_at(b, 10),
            });
        }
        let h = Header {
            major,
            minor: u16_at(b, 10),
            flags: u32_at(b, 12),
            chunks: u32_at(b, 16),
            toc_crc: u32_at(b, 20),
            file_len: u64_at(b, 24),
            terms: u16_at(b, 32),
            groups: u16_at(b, 34),
        };
        if h.chunks < 2 || h.chunks > MAX_CHUNKS {
            return Err(ArchiveError::Corrupt {
                what: "header".into(),
                why: format!("chunk count {} outside 2..={MAX_CHUNKS}", h.chunks),
            });
        }
        if h.file_len < h.body_start() {
            return Err(ArchiveError::Corrupt {
                what: "header".into(),
                why: format!("file length {} is shorter than header and TOC", h.file_len),
            });
        }
        Ok(h)
    }

    /// Whether the reserved bytes of raw header bytes are zero.
    pub fn reserved_zero(b: &[u8]) -> bool {
        b.len() >= HEADER_LEN && b[36..60].iter().all(|&x| x == 0)
    }
}

/// One TOC entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct TocEntry {
    /// Chunk kind.
    pub kind: u16,
    /// Codec.
    pub codec: u16,
    /// Term (1-based) for term chunks, else 0.
    pub term: u16,
    /// Size group for term chunks, else 0.
    pub group: u16,
    /// Offset of the stored bytes.
    pub offset: u64,
    /// Stored length.
    pub stored_len: u64,
    /// Length after decoding.
    pub raw_len: u64,
    /// CRC-32C of the stored bytes.
    pub crc: u32,
    /// Whether the reserved bytes were zero (always true when written by us).
    #[serde(skip)]
    pub reserved_zero: bool,
}

impl TocEntry {
    /// Encodes the 48 bytes.
    pub fn to_bytes(&self) -> [u8; TOC_ENTRY_LEN] {
        let mut b = [0u8; TOC_ENTRY_LEN];
        b[0..2].copy_from_slice(&self.kind.to_le_bytes());
        b[2..4].copy_from_slice(&self.codec.to_le_bytes());
        b[4..6].copy_from_slice(&self.term.to_le_bytes());
        b[6..8].copy_from_slice(&self.group.to_le_bytes());
        b[8..16].copy_from_slice(&self.offset.to_le_bytes());
        b[16..24].copy_from_slice(&self.stored_len.to_le_bytes());
        b[24..32].copy_from_slice(&self.raw_len.to_le_bytes());
        b[32..36].copy_from_slice(&self.crc.to_le_bytes());
        b
    }

    /// Decodes one entry (48 bytes).
    pub fn parse(b: &[u8]) -> TocEntry {
        TocEntry {
            kind: u16_at(b, 0),
            codec: u16_at(b, 2),
            term: u16_at(b, 4),
            group: u16_at(b, 6),
            offset: u64_at(b, 8),
            stored_len: u64_at(b, 16),
            raw_len: u64_at(b, 24),
            crc: u32_at(b, 32),
            reserved_zero: b[36..48].iter().all(|&x| x == 0),
        }
    }

    /// End offset of the stored bytes.
    pub fn end(&self) -> u64 {
        self.offset.saturating_add(self.stored_len)
    }

    /// A short name for messages: `manifest`, `geometry`, `term 2 group 3`, `kind 9`.
    pub fn name(&self) -> String {
        match self.kind {
            KIND_MANIFEST => "manifest chunk".into(),
            KIND_GEOMETRY => "geometry chunk".into(),
            KIND_TERM => format!("term {} group {} chunk", self.term, self.group),
            KIND_COARSE => "coarse chunk".into(),
            k => format!("chunk of unknown kind {k}"),
        }
    }
}

fn u16_at(b: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([b[o], b[o + 1]])
}
fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}
fn u64_at(b: &[u8], o: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[o..o + 8]);
    u64::from_le_bytes(a)
}

/// Where the bytes that the first `max_terms` terms need end: the header,
/// TOC, manifest and geometry included (all: the file's length).
pub fn prefix_end(h: &Header, toc: &[TocEntry], max_terms: Option<usize>) -> u64 {
    match max_terms {
        None => h.file_len,
        Some(k) => toc
            .iter()
            .filter(|e| e.kind != KIND_TERM || (e.term as usize) <= k)
            .map(TocEntry::end)
            .max()
            .unwrap_or(h.body_start())
            .min(h.file_len),
    }
}

/// The spec's chunk order, the first rule broken: manifest, geometry, then
/// T × G term chunks in (term, group) order, no second manifest or
/// geometry (chunks of unknown kinds may sit anywhere after the geometry).
/// The decoder refuses a TOC that breaks it; `validate` reports it.
pub fn chunk_order(h: &Header, toc: &[TocEntry]) -> std::result::Result<(), String> {
    if toc.len() < 2 || toc[0].kind != KIND_MANIFEST || toc[1].kind != KIND_GEOMETRY {
        return Err("the first two chunks must be the manifest and the geometry".into());
    }
    let groups = h.groups as usize;
    let mut pos = 0usize;
    for (i, e) in toc.iter().enumerate().skip(2) {
        match e.kind {
            KIND_MANIFEST | KIND_GEOMETRY => {
                return Err(format!("entry {i}: a second manifest or geometry chunk"));
            }
            // Kind 4 is the coarse level in 2.x; to 1.x it is an unknown kind.
            KIND_COARSE if h.major >= 2 && i != 2 => {
                return Err(format!(
                    "entry {i}: a coarse chunk must come right after the geometry"
                ));
            }
            KIND_TERM => {
                let want = (pos / groups.max(1) + 1, pos % groups.max(1));
                if groups == 0 || (e.term as usize, e.group as usize) != want {
                    return Err(format!(
                        "entry {i} is term {} group {}, expected term {} group {}",
                        e.term, e.group, want.0, want.1
                    ));
                }
                pos += 1;
            }
            _ => {}
        }
    }
    if pos != h.terms as usize * groups {
        return Err(format!(
            "{pos} term chunks, but the header declares {} terms × {groups} groups",
            h.terms
        ));
    }
    Ok(())
}

/// Checks a TOC against the header and the spec's rules; returns one
/// message per violation (empty when all hold).
pub fn toc_violations(h: &Header, toc: &[TocEntry]) -> Vec<String> {
    let mut v = Vec::new();
    let mut expect_off = h.body_start();
    for (i, e) in toc.iter().enumerate() {
        let name = format!("TOC entry {i} ({})", e.name());
        if e.offset != expect_off {
            v.push(format!(
                "{name}: offset {} but the previous chunk ends at {expect_off}",
                e.offset
            ));
        }
        expect_off = e.end();
        if !e.reserved_zero {
            v.push(format!("{name}: reserved bytes are not zero"));
        }
        if e.codec != CODEC_STORED && e.codec != CODEC_ZSTD {
            v.push(format!("{name}: unknown codec {}", e.codec));
        }
        if e.codec == CODEC_STORED && e.raw_len != e.stored_len {
            v.push(format!(
                "{name}: stored chunk with uncompressed length {} != stored {}",
                e.raw_len, e.stored_len
            ));
        }
        if e.raw_len > MAX_CHUNK_LEN {
            v.push(format!(
                "{name}: uncompressed length {} exceeds 1 GiB",
                e.raw_len
            ));
        }
        if e.kind != KIND_TERM && (e.term != 0 || e.group != 0) {
            v.push(format!("{name}: term and group must be 0"));
        }
    }
    if expect_off != h.file_len {
        v.push(format!(
            "the last chunk ends at {expect_off} but the header says the file is {} bytes",
            h.file_len
        ));
    }
    if let Err(why) = chunk_order(h, toc) {
        v.push(format!("table of contents: {why}"));
    }
    v
}
