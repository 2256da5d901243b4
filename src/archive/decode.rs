//! The push decoder and the model assembler.
//!
//! [`Decoder::push`] takes bytes in any slicing; [`Decoder::next_event`]
//! yields the header and TOC, then each chunk as soon as its bytes are in,
//! checksum-verified and decoded. Declared sizes are checked against limits
//! and the declared file length before anything is allocated. The decoder
//! buffers at most one chunk.

use super::format::*;
use super::{ArchiveError, Manifest, Result};
use crate::model::{Element, ElementMaps, Geometry, Model, Partition, Term, texel_count};
use glam::Vec3;
use std::path::Path;

/// A decoded term chunk: one term of one size group, dequantised.
#[derive(Debug, Clone, PartialEq)]
pub struct TermChunk {
    /// Term, 1-based.
    pub term: u16,
    /// Size group.
    pub group: u16,
    /// Texels per side.
    pub s: u32,
    /// The group's triangles' patches: per triangle (in group order), per
    /// slot, per channel, the texel values (s(s+1)/2 each).
    pub patches: Vec<[[Vec<f32>; 3]; 3]>,
    /// The group's view-attached elements: presence mask and, per channel, the view map.
    pub views: Vec<(u8, [Vec<f32>; 3])>,
}

/// What the decoder yields.
#[derive(Debug, Clone)]
pub enum Event {
    /// Header and table of contents.
    Toc(Header, Vec<TocEntry>),
    /// The manifest.
    Manifest(Box<Manifest>),
    /// The geometry, with each triangle's atlas place and each element's view group and rank.
    Geometry(Box<Geometry>, Vec<[u32; 4]>, Vec<[u32; 2]>),
    /// A term chunk.
    Term(Box<TermChunk>),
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
                if toc.len() < 2 || toc[0].kind != KIND_MANIFEST || toc[1].kind != KIND_GEOMETRY {
                    return Err(ArchiveError::corrupt(
                        "table of contents",
                        "the first two chunks must be the manifest and the geometry",
                    ));
                }
                // Term chunks in (term, group) order, T × G of them, and no
                // second manifest or geometry: the assembler counts on it.
                let groups = h.groups as usize;
                let mut pos = 0usize;
                for (i, e) in toc.iter().enumerate().skip(2) {
                    match e.kind {
                        KIND_MANIFEST | KIND_GEOMETRY => {
                            return Err(ArchiveError::corrupt(
                                "table of contents",
                                format!("entry {i}: a second manifest or geometry chunk"),
                            ));
                        }
                        KIND_TERM => {
                            let want = (pos / groups.max(1) + 1, pos % groups.max(1));
                            if groups == 0 || (e.term as usize, e.group as usize) != want {
                                return Err(ArchiveError::corrupt(
                                    "table of contents",
                                    format!(
                                        "entry {i} is term {} group {}, expected term {} group {}",
                                        e.term, e.group, want.0, want.1
                                    ),
                                ));
                            }
                            pos += 1;
                        }
                        _ => {}
                    }
                }
                if pos != h.terms as usize * groups {
                    return Err(ArchiveError::corrupt(
                        "table of contents",
                        format!(
                            "{pos} term chunks, the header declares {} terms × {groups} groups",
                            h.terms
                        ),
                    ));
                }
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
                let (g, places, views) =
                    parse_geometry(raw).map_err(|why| ArchiveError::corrupt(e.name(), why))?;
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
                self.classes = g.size_classes.clone();
                let mut sizes = vec![(0usize, 0usize); g.size_classes.len()];
                for &c in &g.triangle_class {
                    sizes[c as usize].0 += 1;
                }
                for v in &views {
                    if let Some(s) = sizes.get_mut(v[0] as usize) {
                        s.1 += 1;
                    }
                }
                self.group_sizes = sizes;
                Ok(Event::Geometry(Box::new(g), places, views))
            }
            KIND_TERM => {
                if self.classes.is_empty() {
                    return Err(ArchiveError::corrupt(
                        e.name(),
                        "a term chunk before the geometry",
                    ));
                }
                let t = parse_term(raw, e, &self.classes, self.view_res, &self.group_sizes)
                    .map_err(|why| ArchiveError::corrupt(e.name(), why))?;
                Ok(Event::Term(Box::new(t)))
            }
            k => Ok(Event::Skipped(k)),
        }
    }
}

/// A bounds-checked little-endian reader over a chunk.
struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn bytes(&mut self, n: usize) -> std::result::Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.b.len())
            .ok_or_else(|| {
                format!(
                    "ends at byte {} but {} more are needed at {}",
                    self.b.len(),
                    n,
                    self.pos
                )
            })?;
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u32(&mut self) -> std::result::Result<u32, String> {
        let b = self.bytes(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn f32(&mut self) -> std::result::Result<f32, String> {
        Ok(f32::from_bits(self.u32()?))
    }
    fn vec3(&mut self) -> std::result::Result<Vec3, String> {
        Ok(Vec3::new(self.f32()?, self.f32()?, self.f32()?))
    }
    fn u32x3(&mut self) -> std::result::Result<[u32; 3], String> {
        Ok([self.u32()?, self.u32()?, self.u32()?])
    }
    /// Checks that `count` records of at least `each` bytes can still follow.
    fn fits(&self, count: u64, each: u64, what: &str) -> std::result::Result<(), String> {
        let need = count.saturating_mul(each);
        if need > (self.b.len() - self.pos) as u64 {
            return Err(format!(
                "declares {count} {what}, more than the chunk can hold"
            ));
        }
        Ok(())
    }
}

type GeometryParts = (Geometry, Vec<[u32; 4]>, Vec<[u32; 2]>);

fn parse_geometry(raw: &[u8]) -> std::result::Result<GeometryParts, String> {
    let mut c = Cursor { b: raw, pos: 0 };
    let (nv, nt, ne, part, view_res, nc) =
        (c.u32()?, c.u32()?, c.u32()?, c.u32()?, c.u32()?, c.u32()?);
    let partition = match part {
        0 => Partition::Edge,
        1 => Partition::Vertex,
        p => return Err(format!("unknown partition {p}")),
    };
    if !(1..=MAX_VIEW_RES).contains(&view_res) {
        return Err(format!(
            "view resolution {view_res} outside 1..={MAX_VIEW_RES}"
        ));
    }
    c.fits(nc as u64, 4, "size classes")?;
    let classes: Vec<u32> = (0..nc)
        .map(|_| c.u32())
        .collect::<std::result::Result<_, _>>()?;
    if classes.is_empty() || classes.iter().any(|&s| s == 0 || s > MAX_SIZE_CLASS) {
        return Err(format!(
            "size classes {classes:?}: there must be at least one, each in 1..={MAX_SIZE_CLASS}"
        ));
    }
    if classes.windows(2).any(|w| w[0] >= w[1]) {
        return Err(format!("size classes {classes:?} are not increasing"));
    }
    c.fits(nv as u64, 24, "vertices")?;
    let positions: Vec<Vec3> = (0..nv)
        .map(|_| c.vec3())
        .collect::<std::result::Result<_, _>>()?;
    let normals: Vec<Vec3> = (0..nv)
        .map(|_| c.vec3())
        .collect::<std::result::Result<_, _>>()?;
    // Non-finite geometry would reach the ray caster and the frames as NaN.
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(format!("vertex {i}: non-finite position"));
    }
    if let Some(i) = normals.iter().position(|p| !p.is_finite()) {
        return Err(format!("vertex {i}: non-finite normal"));
    }
    c.fits(nt as u64, 12 + 1 + 24 + 16, "triangles")?;
    let triangles: Vec<[u32; 3]> = (0..nt)
        .map(|_| c.u32x3())
        .collect::<std::result::Result<_, _>>()?;
    if let Some(t) = triangles.iter().position(|t| t.iter().any(|&v| v >= nv)) {
        return Err(format!("triangle {t} refers to a vertex beyond {nv}"));
    }
    let class = c.bytes(nt as usize)?.to_vec();
    if let Some(t) = class.iter().position(|&k| k as u32 >= nc) {
        return Err(format!("triangle {t} has size class {} of {nc}", class[t]));
    }
    c.bytes((4 - nt as usize % 4) % 4)?;
    let tri_elements: Vec<[u32; 3]> = (0..nt)
        .map(|_| c.u32x3())
        .collect::<std::result::Result<_, _>>()?;
    let tri_slots: Vec<[u32; 3]> = (0..nt)
        .map(|_| c.u32x3())
        .collect::<std::result::Result<_, _>>()?;
    let places: Vec<[u32; 4]> = (0..nt)
        .map(|_| Ok([c.u32()?, c.u32()?, c.u32()?, c.u32()?]))
        .collect::<std::result::Result<_, String>>()?;
    c.fits(ne as u64, 8 + 48 + 8, "elements")?;
    let mut elements = Vec::with_capacity(ne as usize);
    let mut views = Vec::with_capacity(ne as usize);
    for e in 0..ne {
        let (n, rows) = (c.u32()?, c.u32()?);
        let frame = [c.vec3()?, c.vec3()?, c.vec3()?];
        let centre = c.vec3()?;
        if !(frame.iter().all(|a| a.is_finite()) && centre.is_finite()) {
            return Err(format!("element {e}: non-finite frame or centre"));
        }
        let (vg, vr) = (c.u32()?, c.u32()?);
        if vg >= nc {
            return Err(format!("element {e} has view group {vg} of {nc}"));
        }
        c.fits(n as u64, 8, "element triangles")?;
        let tris: Vec<u32> = (0..n)
            .map(|_| c.u32())
            .collect::<std::result::Result<_, _>>()?;
        let offs: Vec<u32> = (0..n)
            .map(|_| c.u32())
            .collect::<std::result::Result<_, _>>()?;
        if tris.windows(2).any(|w| w[0] >= w[1]) {
            return Err(format!("element {e}: triangles are not increasing"));
        }
        // Offsets must follow from the triangles' texel counts.
        let mut expect = 0u64;
        for (k, &t) in tris.iter().enumerate() {
            if t >= nt {
                return Err(format!("element {e} lists triangle {t} of {nt}"));
            }
            if offs[k] as u64 != expect {
                return Err(format!(
                    "element {e}: texel offset {} should be {expect}",
                    offs[k]
                ));
            }
            expect += texel_count(classes[class[t as usize] as usize]) as u64;
        }
        if expect != rows as u64 {
            return Err(format!(
                "element {e}: {rows} rows, its triangles have {expect} texels"
            ));
        }
        elements.push(Element {
            triangles: tris,
            texel_offsets: offs,
            rows,
            frame,
            centre,
        });
        views.push([vg, vr]);
    }
    for (t, (els, slots)) in tri_elements.iter().zip(&tri_slots).enumerate() {
        for k in 0..3 {
            if els[k] == u32::MAX {
                continue;
            }
            let el = elements
                .get(els[k] as usize)
                .ok_or_else(|| format!("triangle {t} slot {k}: element {} of {ne}", els[k]))?;
            if el.triangles.get(slots[k] as usize) != Some(&(t as u32)) {
                return Err(format!(
                    "triangle {t} slot {k}: not at position {} of element {}",
                    slots[k], els[k]
                ));
            }
        }
    }
    if c.pos != raw.len() {
        return Err(format!("{} bytes left over", raw.len() - c.pos));
    }
    let geometry = Geometry {
        positions,
        normals,
        triangles,
        partition,
        elements,
        triangle_elements: tri_elements,
        triangle_slots: tri_slots,
        size_classes: classes,
        triangle_class: class,
        view_res,
        colour: Default::default(),
    };
    Ok((geometry, places, views))
}

fn parse_term(
    raw: &[u8],
    e: &TocEntry,
    classes: &[u32],
    view_res: u32,
    sizes: &[(usize, usize)],
) -> std::result::Result<TermChunk, String> {
    let group = e.group as usize;
    let (want_t, want_e) = *sizes
        .get(group)
        .ok_or_else(|| format!("group {group} of {}", classes.len()))?;
    let mut c = Cursor { b: raw, pos: 0 };
    let (n_t, n_e, s, w, h, pages) = (
        c.u32()? as usize,
        c.u32()? as usize,
        c.u32()?,
        c.u32()?,
        c.u32()?,
        c.u32()?,
    );
    if (n_t, n_e, s) != (want_t, want_e, classes[group]) {
        return Err(format!(
            "header says {n_t} triangles, {n_e} elements, class {s}; the geometry says {want_t}, {want_e}, {}",
            classes[group]
        ));
    }
    let expect = super::layout::GroupLayout::new(s, vec![0; n_t], Vec::new());
    if (w, h, pages) != (expect.width, expect.height, expect.pages) {
        return Err(format!(
            "atlas {w}x{h}x{pages}, the spec gives {}x{}x{}",
            expect.width, expect.height, expect.pages
        ));
    }
    let page = (w * h) as usize;
    let atlas = c.bytes(3 * pages as usize * page)?;
    c.fits(n_t as u64, 72, "patch parameters")?;
    let tex = texel_count(s) as usize;
    let mut patches = Vec::with_capacity(n_t);
    for rank in 0..n_t {
        let (p, x, y) = expect.place(rank as u32);
        let mut tri: [[Vec<f32>; 3]; 3] = Default::default();
        for (slot, sl) in tri.iter_mut().enumerate() {
            for (ch, out) in sl.iter_mut().enumerate() {
                let (scale, bias) = (c.f32()?, c.f32()?);
                if !(scale.is_finite() && bias.is_finite()) {
                    return Err(format!(
                        "triangle rank {rank}: non-finite quantisation parameters"
                    ));
                }
                let base = (ch * pages as usize + p as usize) * page;
                let mut v = Vec::with_capacity(tex);
                for j in 0..s {
                    for i in 0..s - j {
                        let q = atlas[base + ((y + j) * w + x + slot as u32 * s + i) as usize];
                        v.push(bias + scale * q as f32 / 255.0);
                    }
                }
                *out = v;
            }
        }
        patches.push(tri);
    }
    let presence = c.bytes(n_e)?.to_vec();
    // Padding brings the offset within the chunk to a multiple of 4 (the
    // atlas before it can have an odd length when s is odd).
    c.bytes((4 - c.pos % 4) % 4)?;
    let n2 = (view_res * view_res) as usize;
    let vbytes = c.bytes(n_e * 3 * n2)?;
    let mut views = Vec::with_capacity(n_e);
    for (k, &mask) in presence.iter().enumerate() {
        let mut maps: [Vec<f32>; 3] = Default::default();
        for (ch, m) in maps.iter_mut().enumerate() {
            let (scale, bias) = (c.f32()?, c.f32()?);
            if !(scale.is_finite() && bias.is_finite()) {
                return Err(format!("view map {k}: non-finite quantisation parameters"));
            }
            let q = &vbytes[(k * 3 + ch) * n2..(k * 3 + ch + 1) * n2];
            *m = q.iter().map(|&b| bias + scale * b as f32 / 255.0).collect();
        }
        views.push((mask, maps));
    }
    if c.pos != raw.len() {
        return Err(format!("{} bytes left over", raw.len() - c.pos));
    }
    Ok(TermChunk {
        term: e.term,
        group: e.group,
        s,
        patches,
        views,
    })
}

/// How far a read got.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Status {
    /// Terms complete (every group decoded).
    pub complete_terms: usize,
    /// Terms the archive declares.
    pub declared_terms: usize,
    /// Bytes of the complete prefix: the end of the last chunk read.
    pub prefix_bytes: u64,
    /// Bytes the archive declares.
    pub declared_bytes: u64,
    /// Why reading stopped early, if it did.
    pub stopped: Option<String>,
}

/// Builds a [`Model`] from decoder events; after each complete term the
/// model holds that many terms.
#[derive(Default)]
pub struct Assembler {
    /// The manifest, once read.
    pub manifest: Option<Manifest>,
    /// The header, once read.
    pub header: Option<Header>,
    /// The TOC, once read.
    pub toc: Vec<TocEntry>,
    geometry: Option<Geometry>,
    views: Vec<[u32; 2]>,
    groups: Vec<Vec<u32>>,
    group_elements: Vec<Vec<u32>>,
    maps: Vec<ElementMaps>,
    /// Term under assembly: per element and channel, surface values and presence.
    pending: Vec<[Option<Term>; 3]>,
    pending_groups: usize,
    /// Terms complete.
    pub complete_terms: usize,
}

impl Assembler {
    /// Applies one event.
    pub fn apply(&mut self, ev: Event) -> Result<()> {
        match ev {
            Event::Toc(h, toc) => {
                self.header = Some(h);
                self.toc = toc;
            }
            Event::Manifest(m) => {
                if colour_space_from_name(&m.colour_space).is_none() {
                    return Err(ArchiveError::corrupt(
                        "manifest chunk",
                        format!("unknown colour space {:?}", m.colour_space),
                    ));
                }
                self.manifest = Some(*m);
            }
            Event::Geometry(g, _places, views) => {
                let mut groups = vec![Vec::new(); g.size_classes.len()];
                for (t, &c) in g.triangle_class.iter().enumerate() {
                    groups[c as usize].push(t as u32);
                }
                let mut ge = vec![Vec::new(); g.size_classes.len()];
                for (e, v) in views.iter().enumerate() {
                    ge[v[0] as usize].push(e as u32);
                }
                for (e, v) in views.iter().enumerate() {
                    if ge[v[0] as usize].get(v[1] as usize) != Some(&(e as u32)) {
                        return Err(ArchiveError::corrupt(
                            "geometry chunk",
                            format!(
                                "element {e}: view rank {} is not its place in group {}",
                                v[1], v[0]
                            ),
                        ));
                    }
                }
                self.maps = vec![ElementMaps::default(); g.elements.len()];
                self.pending = vec![Default::default(); g.elements.len()];
                self.groups = groups;
                self.group_elements = ge;
                self.views = views;
                let mut g = *g;
                // The manifest comes first in every archive; it names the channels.
                g.colour = self
                    .manifest
                    .as_ref()
                    .and_then(|m| colour_space_from_name(&m.colour_space))
                    .unwrap_or_default();
                self.geometry = Some(g);
            }
            Event::Term(tc) => self.apply_term(*tc)?,
            Event::Skipped(_) | Event::End => {}
        }
        Ok(())
    }

    fn apply_term(&mut self, tc: TermChunk) -> Result<()> {
        let Some(g) = &self.geometry else {
            return Err(ArchiveError::corrupt(
                "term chunk",
                "arrived before the geometry",
            ));
        };
        let name = || format!("term {} group {} chunk", tc.term, tc.group);
        if tc.term as usize != self.complete_terms + 1 {
            return Err(ArchiveError::corrupt(
                name(),
                format!("expected term {}", self.complete_terms + 1),
            ));
        }
        let n2 = (g.view_res * g.view_res) as usize;
        let group = tc.group as usize;
        for (k, (mask, maps)) in tc.views.into_iter().enumerate() {
            let e = self.group_elements[group][k] as usize;
            for (ch, view) in maps.into_iter().enumerate() {
                if mask & (1 << ch) != 0 {
                    let rows = g.elements[e].rows as usize;
                    let slot = &mut self.pending[e][ch];
                    match slot {
                        Some(t) => t.view = view,
                        None => {
                            *slot = Some(Term {
                                surface: vec![0.0; rows],
                                view,
                            })
                        }
                    }
                }
            }
            debug_assert!(n2 > 0);
        }
        for (rank, patch) in tc.patches.into_iter().enumerate() {
            let t = self.groups[group][rank] as usize;
            for (slot, chans) in patch.into_iter().enumerate() {
                let e = g.triangle_elements[t][slot];
                if e == u32::MAX {
                    continue;
                }
                let el = &g.elements[e as usize];
                let off = el.texel_offsets[g.triangle_slots[t][slot] as usize] as usize;
                for (ch, vals) in chans.into_iter().enumerate() {
                    let rows = el.rows as usize;
                    let p = &mut self.pending[e as usize][ch];
                    let term = p.get_or_insert_with(|| Term {
                        surface: vec![0.0; rows],
                        view: Vec::new(),
                    });
                    term.surface[off..off + vals.len()].copy_from_slice(&vals);
                }
            }
        }
        self.pending_groups += 1;
        if self.pending_groups == g.size_classes.len() {
            // The term is complete: keep the channels whose view maps were present.
            for (e, pend) in self.pending.iter_mut().enumerate() {
                for ch in 0..3 {
                    if let Some(t) = pend[ch].take() {
                        if t.view.len() == n2 {
                            self.maps[e].channels[ch].push(t);
                        }
                    }
                }
            }
            self.pending_groups = 0;
            self.complete_terms += 1;
        }
        Ok(())
    }

    /// The model with the complete terms so far (`None` before the geometry).
    pub fn model(&self) -> Option<Model> {
        Some(Model {
            geometry: self.geometry.clone()?,
            maps: self.maps.clone(),
        })
    }

    /// Consumes the assembler into its model.
    pub fn into_model(self) -> Option<Model> {
        Some(Model {
            geometry: self.geometry?,
            maps: self.maps,
        })
    }
}

/// Decodes a whole byte buffer (possibly a truncated prefix): the assembled
/// parts and a status saying where reading stopped.
pub fn read_bytes(bytes: &[u8], max_terms: Option<usize>) -> (Assembler, Status) {
    match read_stream(&mut &bytes[..], max_terms) {
        Ok(r) => r,
        // Reading a slice cannot fail; keep the type honest all the same.
        Err(e) => (
            Assembler::default(),
            Status {
                stopped: Some(e.to_string()),
                ..Default::default()
            },
        ),
    }
}

/// Reads an archive file in 64 KiB pieces (up to `max_terms` terms).
pub fn read_file(path: &Path, max_terms: Option<usize>) -> Result<(Assembler, Status)> {
    let io = |source| ArchiveError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    read_stream(&mut f, max_terms).map_err(io)
}

/// The one read loop: pulls 64 KiB at a time from `r` into the push decoder
/// and drains its events before reading more, so memory stays at one chunk.
pub fn read_stream(
    r: &mut impl std::io::Read,
    max_terms: Option<usize>,
) -> std::io::Result<(Assembler, Status)> {
    let mut d = Decoder::new();
    let mut a = Assembler::default();
    let mut status = Status::default();
    let mut buf = vec![0u8; 64 * 1024];
    let mut read = 0u64;
    'outer: loop {
        loop {
            if max_terms.is_some_and(|k| a.complete_terms >= k) {
                break 'outer;
            }
            match d.next_event() {
                Ok(Some(Event::End)) => break 'outer,
                Ok(Some(ev)) => {
                    if let Err(e) = a.apply(ev) {
                        status.stopped = Some(e.to_string());
                        break 'outer;
                    }
                    status.prefix_bytes = d.position();
                }
                Ok(None) => break,
                Err(e) => {
                    status.stopped = Some(e.to_string());
                    break 'outer;
                }
            }
        }
        let n = r.read(&mut buf)?;
        if n == 0 {
            let want = match (d.header(), d.next_chunk()) {
                (Some(h), Some(i)) => d
                    .toc()
                    .get(i)
                    .map(|e| (e.name(), e.end()))
                    .unwrap_or(("end".into(), h.file_len)),
                (Some(h), None) => ("table of contents".into(), h.body_start()),
                _ => ("header".into(), HEADER_LEN as u64),
            };
            status.stopped = Some(format!(
                "truncated at byte {read}: the {} ends at byte {}",
                want.0, want.1
            ));
            break;
        }
        read += n as u64;
        d.push(&buf[..n]);
    }
    status.complete_terms = a.complete_terms;
    if let Some(h) = &a.header {
        status.declared_terms = h.terms as usize;
        status.declared_bytes = h.file_len;
    }
    Ok((a, status))
}
