//! The archive writer: deterministic (same model, same bytes), atomic
//! (temporary file, then rename) and streaming (one chunk in memory at a time).

use super::format::*;
use super::layout::Layout;
use super::quantise::{Floors, TermFloors, quantise};
use super::{CaptureSummary, Manifest, Quantisation, Result};
use crate::model::{CHUNK_ZSTD_LEVEL as ZSTD_LEVEL, MapSource, ModelSource, TermMaps, TermRef};
use crate::model::{Geometry, Model, Partition, texel_count};
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;

/// What the writer needs beyond the model: what the manifest says of its
/// source, and how coarsely maps may be quantised.
#[derive(Debug, Clone, Default)]
pub struct WriteInfo {
    /// The coarsest quantisation step a map may take, as the error it makes
    /// in the displayed image (sRGB units, 1/255 = one 8-bit level; see
    /// `archive::quantise`). 0: every map at its range / 255 (what `Default`
    /// gives, so fixtures keep their bytes).
    pub quantum: f32,
    /// How terms were chosen (`uniform`, `brightness`, `psnr=DB`).
    pub terms_rule: String,
    /// The source capture.
    pub capture: CaptureSummary,
    /// Σ width × height × 3 over the training photos.
    pub photo_bytes: u64,
    /// The capture's up direction (`None`: the manifest says nothing).
    pub up: Option<[f32; 3]>,
    /// Where viewers open (`None`: the manifest says nothing).
    pub default_view: Option<super::DefaultView>,
    /// A picture of the model for viewers to show first (`None`: none).
    pub poster: Option<super::Poster>,
}

/// Writes `model` to `path` atomically; returns the TOC written.
pub fn write(path: &Path, model: &Model, info: &WriteInfo) -> Result<Vec<TocEntry>> {
    write_source(path, &ModelSource::new(model), info)
}

/// Writes the maps `src` gives, term by term, to `path` atomically;
/// returns the TOC written.
pub fn write_source(path: &Path, src: &dyn MapSource, info: &WriteInfo) -> Result<Vec<TocEntry>> {
    // Refused before the temporary file exists, with the reason as it is.
    let scan = match Scan::new(src, info.quantum) {
        Ok(s) => s,
        Err(Refusal::NotWritable(why)) => {
            return Err(super::ArchiveError::NotWritable {
                path: path.to_path_buf(),
                why,
            });
        }
        Err(Refusal::Io(e)) => {
            return Err(super::ArchiveError::NotWritable {
                path: path.to_path_buf(),
                why: format!("cannot read the maps back: {e}"),
            });
        }
    };
    let mut toc = Vec::new();
    crate::fsio::write_atomic_file(path, |f| {
        let mut w = std::io::BufWriter::new(f);
        toc = write_scanned(&mut w, src, &scan, info)?;
        w.flush()
    })?;
    Ok(toc)
}

fn put_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn put_f32(b: &mut Vec<u8>, v: f32) {
    b.extend_from_slice(&v.to_le_bytes());
}

/// Which terms each element stores per channel: `[e][c][k]`. A term whose
/// maps are all zero adds nothing to any pixel, so it is stored as absent
/// (its presence bit clear); term numbers are global (spec: *Assembling the
/// model*), so a reader puts zero maps in its place and renders the same.
struct Stored(Vec<[Vec<bool>; 3]>);

impl Stored {
    /// Element `e`'s term `k` (0-based) in channel `ch`, when it is stored.
    fn get<'m>(&self, maps: &TermMaps<'m>, e: usize, ch: usize, k: usize) -> Option<TermRef<'m>> {
        let stored = self.0.get(e)?[ch].get(k).copied().unwrap_or(false);
        if stored { maps.get(e)?[ch] } else { None }
    }

    /// Terms stored per element in luma: the manifest's histogram.
    fn luma_counts(&self) -> impl Iterator<Item = usize> + '_ {
        self.0.iter().map(|c| c[0].iter().filter(|&&b| b).count())
    }
}

/// Why maps cannot be written.
enum Refusal {
    NotWritable(String),
    Io(std::io::Error),
}

impl From<Refusal> for std::io::Error {
    fn from(r: Refusal) -> std::io::Error {
        match r {
            Refusal::NotWritable(why) => std::io::Error::new(std::io::ErrorKind::InvalidInput, why),
            Refusal::Io(e) => e,
        }
    }
}

/// What the writer learns from a first pass over the terms, before it
/// writes anything: what is stored, how finely each map may be rounded.
struct Scan {
    stored: Stored,
    floors: Floors,
    terms: usize,
}

impl Scan {
    fn new(src: &dyn MapSource, quantum: f32) -> std::result::Result<Scan, Refusal> {
        let counts = src.counts();
        let g = src.geometry();
        let terms = counts
            .iter()
            .flat_map(|c| c.iter().copied())
            .max()
            .unwrap_or(0);
        let zero = |v: &[f32]| v.iter().all(|&x| x == 0.0);
        let mut stored = Stored(counts.iter().map(|c| c.map(Vec::with_capacity)).collect());
        let mut bad: Option<(usize, usize, usize)> = None;
        let mut floors = None;
        for k in 0..terms {
            src.with_term(k, &mut |maps| {
                use rayon::prelude::*;
                let found: Vec<([Option<bool>; 3], bool)> = maps
                    .par_iter()
                    .map(|m| {
                        let finite = m
                            .iter()
                            .flatten()
                            .all(|t| t.surface.iter().chain(t.view).all(|v| v.is_finite()));
                        (
                            m.map(|t| t.map(|t| !(zero(t.surface) && zero(t.view)))),
                            finite,
                        )
                    })
                    .collect();
                for (e, (present, finite)) in found.into_iter().enumerate() {
                    if !finite {
                        let c = (0..3)
                            .find(|&c| {
                                maps[e][c].is_some_and(|t| {
                                    t.surface.iter().chain(t.view).any(|v| !v.is_finite())
                                })
                            })
                            .unwrap_or(0);
                        let at = (e, c, k);
                        bad = Some(bad.map_or(at, |b| b.min(at)));
                    }
                    for (c, p) in present.into_iter().enumerate() {
                        if let (Some(p), Some(s)) = (p, stored.0.get_mut(e)) {
                            s[c].push(p);
                        }
                    }
                }
                if k == 0 {
                    floors = Some(Floors::new(g, counts, maps, quantum));
                }
                Ok(())
            })
            .map_err(Refusal::Io)?;
        }
        if let Some((e, c, k)) = bad {
            return Err(Refusal::NotWritable(format!(
                "element {e}, channel {c}, term {}: a map holds a NaN or infinite value",
                k + 1
            )));
        }
        check_geometry(g, terms).map_err(Refusal::NotWritable)?;
        let floors = floors.unwrap_or_else(|| Floors::new(g, counts, &[], quantum));
        Ok(Scan {
            stored,
            floors,
            terms,
        })
    }
}

/// What the spec allows of the geometry with `terms` terms.
fn check_geometry(g: &Geometry, terms: usize) -> std::result::Result<(), String> {
    let finite = |v: &glam::Vec3| v.is_finite();
    if let Some(i) = g.positions.iter().position(|p| !finite(p)) {
        return Err(format!("vertex {i}: non-finite position"));
    }
    if let Some(i) = g.normals.iter().position(|p| !finite(p)) {
        return Err(format!("vertex {i}: non-finite normal"));
    }
    if let Some(i) = g
        .elements
        .iter()
        .position(|el| !(el.frame.iter().all(finite) && el.centre.is_finite()))
    {
        return Err(format!("element {i}: non-finite frame or centre"));
    }
    if let Some(s) = g
        .size_classes
        .iter()
        .find(|&&s| !(1..=MAX_SIZE_CLASS).contains(&s))
    {
        return Err(format!("size class {s} outside 1..={MAX_SIZE_CLASS}"));
    }
    let groups = g.size_classes.len();
    if terms > u16::MAX as usize
        || groups > u16::MAX as usize
        || 2 + terms * groups > MAX_CHUNKS as usize
    {
        return Err(format!(
            "{terms} terms × {groups} size groups: more chunks than an archive holds ({MAX_CHUNKS})"
        ));
    }
    if !(1..=MAX_VIEW_RES).contains(&g.view_res) {
        return Err(format!(
            "view resolution {} outside 1..={MAX_VIEW_RES}",
            g.view_res
        ));
    }
    Ok(())
}

/// Streams the archive into `w`, seeking back at the end to write the header and TOC.
pub fn write_to<W: Write + Seek>(
    w: &mut W,
    model: &Model,
    info: &WriteInfo,
) -> std::io::Result<Vec<TocEntry>> {
    let src = ModelSource::new(model);
    let scan = Scan::new(&src, info.quantum)?;
    write_scanned(w, &src, &scan, info)
}

fn write_scanned<W: Write + Seek>(
    w: &mut W,
    src: &dyn MapSource,
    scan: &Scan,
    info: &WriteInfo,
) -> std::io::Result<Vec<TocEntry>> {
    let g = src.geometry();
    let layout = Layout::new(g);
    let terms = scan.terms;
    let groups = g.size_classes.len();
    let coarse = src.coarse();
    let n_chunks = 2 + usize::from(!coarse.is_empty()) + terms * groups;
    let start = (HEADER_LEN + TOC_ENTRY_LEN * n_chunks) as u64;
    w.seek(SeekFrom::Start(0))?;
    w.write_all(&vec![0u8; start as usize])?;
    let mut toc = Vec::with_capacity(n_chunks);
    let mut offset = start;
    // Chunks are compressed in parallel, as many at a time as the pool has
    // threads (of the head, then of each term's groups), and written in
    // TOC order: the same bytes as one at a time, with at most one chunk
    // per thread in memory, raw and compressed.
    // A term chunk is encoded (quantised) inside the parallel map as well:
    // an entry without its bytes gets them from `raw(its index)`.
    let mut emit = |w: &mut W,
                    batch: Vec<(u16, u16, u16, Option<Vec<u8>>)>,
                    raw: &(dyn Fn(usize) -> Vec<u8> + Sync)|
     -> std::io::Result<()> {
        use rayon::prelude::*;
        type Packed = (u16, u16, u16, u64, u16, Vec<u8>);
        let width = rayon::current_num_threads().max(1);
        let mut entries = batch.into_iter().enumerate();
        loop {
            let window: Vec<_> = entries.by_ref().take(width).collect();
            if window.is_empty() {
                return Ok(());
            }
            let packed: Vec<std::io::Result<Packed>> = window
                .into_par_iter()
                .map(|(i, (kind, term, group, bytes))| {
                    let raw = bytes.unwrap_or_else(|| raw(i));
                    let stored = zstd::bulk::compress(&raw, ZSTD_LEVEL)?;
                    let raw_len = raw.len() as u64;
                    Ok(if stored.len() < raw.len() {
                        (kind, term, group, raw_len, CODEC_ZSTD, stored)
                    } else {
                        (kind, term, group, raw_len, CODEC_STORED, raw)
                    })
                })
                .collect();
            for p in packed {
                let (kind, term, group, raw_len, codec, bytes) = p?;
                w.write_all(&bytes)?;
                toc.push(TocEntry {
                    kind,
                    codec,
                    term,
                    group,
                    offset,
                    stored_len: bytes.len() as u64,
                    raw_len,
                    crc: crc32c::crc32c(&bytes),
                    reserved_zero: true,
                });
                offset += bytes.len() as u64;
            }
        }
    };
    let manifest = manifest(g, &scan.stored, info, terms);
    let json = serde_json::to_vec(&manifest).map_err(std::io::Error::other)?;
    let mut head = vec![
        (KIND_MANIFEST, 0, 0, Some(json)),
        (KIND_GEOMETRY, 0, 0, Some(encode_geometry(g, &layout))),
    ];
    if !coarse.is_empty() {
        let mut b = Vec::with_capacity(4 + 3 * coarse.len());
        b.extend_from_slice(&(coarse.len() as u32).to_le_bytes());
        for c in coarse {
            for v in c {
                let q = crate::model::linear_to_srgb(v.clamp(0.0, 1.0)) * 255.0;
                b.push(q.round().clamp(0.0, 255.0) as u8);
            }
        }
        head.push((KIND_COARSE, 0, 0, Some(b)));
    }
    emit(w, head, &|_| Vec::new())?;
    for k in 0..terms {
        src.with_term(k, &mut |maps| {
            let tf = scan.floors.term(g, maps);
            let batch = (0..groups)
                .map(|grp| (KIND_TERM, (k + 1) as u16, grp as u16, None))
                .collect();
            emit(w, batch, &|grp| {
                encode_term(g, maps, &scan.stored, &layout, &scan.floors, &tf, k, grp)
            })
        })?;
    }
    let mut toc_bytes = Vec::with_capacity(TOC_ENTRY_LEN * toc.len());
    for e in &toc {
        toc_bytes.extend_from_slice(&e.to_bytes());
    }
    let header = Header {
        major: MAJOR,
        // The oldest minor that holds what was written: 2.0 without a coarse chunk.
        minor: if coarse.is_empty() { 0 } else { MINOR },
        flags: 0,
        chunks: toc.len() as u32,
        toc_crc: crc32c::crc32c(&toc_bytes),
        file_len: offset,
        terms: terms as u16,
        groups: groups as u16,
    };
    w.seek(SeekFrom::Start(0))?;
    w.write_all(&header.to_bytes())?;
    w.write_all(&toc_bytes)?;
    w.seek(SeekFrom::Start(offset))?;
    Ok(toc)
}

fn manifest(g: &Geometry, stored: &Stored, info: &WriteInfo, terms: usize) -> Manifest {
    let mut hist = std::collections::BTreeMap::new();
    for n in stored.luma_counts() {
        *hist.entry(n.to_string()).or_insert(0u64) += 1;
    }
    Manifest {
        generator: format!("lfm {}", env!("CARGO_PKG_VERSION")),
        partition: g.partition,
        colour_space: colour_space_name(g.colour).into(),
        view_res: g.view_res,
        size_classes: g.size_classes.clone(),
        terms: terms as u32,
        terms_rule: info.terms_rule.clone(),
        terms_per_element: hist,
        quantisation: Quantisation {
            surface: "u8-affine-per-patch".into(),
            view: "u8-affine-per-map".into(),
        },
        // The geometry is the capture's mesh as it is (spec 1.1 requires the two to agree).
        capture: CaptureSummary {
            triangles: g.triangles.len() as u64,
            vertices: g.positions.len() as u64,
            ..info.capture.clone()
        },
        raw_resampled_bytes: g.raw_resampled_bytes(),
        photo_bytes: info.photo_bytes,
        up: info.up,
        default_view: info.default_view.clone(),
        poster: info.poster.clone(),
    }
}

fn encode_geometry(g: &Geometry, layout: &Layout) -> Vec<u8> {
    let mut b = Vec::new();
    for v in [
        g.positions.len() as u32,
        g.triangles.len() as u32,
        g.elements.len() as u32,
        match g.partition {
            Partition::Edge => 0,
            Partition::Vertex => 1,
        },
        g.view_res,
        g.size_classes.len() as u32,
    ] {
        put_u32(&mut b, v);
    }
    for &s in &g.size_classes {
        put_u32(&mut b, s);
    }
    for p in g.positions.iter().chain(&g.normals) {
        for c in p.to_array() {
            put_f32(&mut b, c);
        }
    }
    for t in &g.triangles {
        t.iter().for_each(|&v| put_u32(&mut b, v));
    }
    b.extend_from_slice(&g.triangle_class);
    while b.len() % 4 != 0 {
        b.push(0);
    }
    for t in g.triangle_elements.iter().chain(&g.triangle_slots) {
        t.iter().for_each(|&v| put_u32(&mut b, v));
    }
    for p in &layout.places {
        [p.page, p.x, p.y, p.rank]
            .iter()
            .for_each(|&v| put_u32(&mut b, v));
    }
    for (e, el) in g.elements.iter().enumerate() {
        put_u32(&mut b, el.triangles.len() as u32);
        put_u32(&mut b, el.rows);
        for axis in el.frame.iter().chain([&el.centre]) {
            for c in axis.to_array() {
                put_f32(&mut b, c);
            }
        }
        put_u32(&mut b, layout.views[e].group);
        put_u32(&mut b, layout.views[e].rank);
        el.triangles.iter().for_each(|&t| put_u32(&mut b, t));
        el.texel_offsets.iter().for_each(|&o| put_u32(&mut b, o));
    }
    b
}

#[allow(clippy::too_many_arguments)]
fn encode_term(
    g: &Geometry,
    maps: &TermMaps<'_>,
    stored: &Stored,
    layout: &Layout,
    floors: &Floors,
    tf: &TermFloors,
    k: usize,
    group: usize,
) -> Vec<u8> {
    let grp = &layout.groups[group];
    let s = grp.s;
    let n_t = grp.triangles.len();
    let page = (grp.width * grp.height) as usize;
    let mut b = Vec::new();
    for v in [
        n_t as u32,
        grp.elements.len() as u32,
        s,
        grp.width,
        grp.height,
        grp.pages,
    ] {
        put_u32(&mut b, v);
    }
    let tex = texel_count(s) as usize;
    let mut atlas = vec![0u8; 3 * grp.pages as usize * page];
    let mut params = Vec::with_capacity(n_t * 9 * 8);
    for (rank, &t) in grp.triangles.iter().enumerate() {
        let (p, x, y) = grp.place(rank as u32);
        for slot in 0..3 {
            let e = g.triangle_elements[t as usize][slot];
            for ch in 0..3 {
                let term = (e != u32::MAX)
                    .then(|| {
                        let el = &g.elements[e as usize];
                        let off =
                            el.texel_offsets[g.triangle_slots[t as usize][slot] as usize] as usize;
                        stored
                            .get(maps, e as usize, ch, k)
                            .map(|term| &term.surface[off..off + tex])
                    })
                    .flatten();
                let (q, scale, bias) = match term {
                    Some(vals) => quantise(
                        vals.iter().copied(),
                        floors.surface(tf, t as usize, e as usize, ch),
                    ),
                    None => (Vec::new(), 0.0, 0.0),
                };
                put_f32(&mut params, scale);
                put_f32(&mut params, bias);
                let base = (ch * grp.pages as usize + p as usize) * page;
                let mut idx = 0;
                for j in 0..s {
                    for i in 0..s - j {
                        if let Some(&v) = q.get(idx) {
                            let (px, py) = (x + slot as u32 * s + i, y + j);
                            atlas[base + (py * grp.width + px) as usize] = v;
                        }
                        idx += 1;
                    }
                }
            }
        }
    }
    b.extend_from_slice(&atlas);
    b.extend_from_slice(&params);
    // Version 2: only the disc cells of each view map.
    let disc = crate::model::disc_cells(g.view_res);
    let n2 = disc.len();
    let mut presence = Vec::with_capacity(grp.elements.len());
    let mut views = Vec::with_capacity(grp.elements.len() * 3 * n2);
    let mut vparams = Vec::with_capacity(grp.elements.len() * 3 * 8);
    for &e in &grp.elements {
        let mut mask = 0u8;
        for ch in 0..3 {
            match stored.get(maps, e as usize, ch, k) {
                Some(term) => {
                    mask |= 1 << ch;
                    let (q, scale, bias) = quantise(
                        disc.iter()
                            .map(|&c| term.view.get(c as usize).copied().unwrap_or(0.0)),
                        floors.view(tf, g, term, e as usize, ch),
                    );
                    views.extend_from_slice(&q);
                    put_f32(&mut vparams, scale);
                    put_f32(&mut vparams, bias);
                }
                None => {
                    views.extend(std::iter::repeat_n(0u8, n2));
                    put_f32(&mut vparams, 0.0);
                    put_f32(&mut vparams, 0.0);
                }
            }
        }
        presence.push(mask);
    }
    b.extend_from_slice(&presence);
    while b.len() % 4 != 0 {
        b.push(0);
    }
    b.extend_from_slice(&views);
    b.extend_from_slice(&vparams);
    debug_assert_eq!(
        b.len() as u64,
        crate::model::term_chunk_len(s, n_t as u32, grp.elements.len() as u32, n2 as u32),
        "term chunk {k} group {group}: the length model::term_chunk_len gives"
    );
    b
}
