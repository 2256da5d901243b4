//! The chunk parsers: the geometry chunk and term chunks, bytes to values,
//! every count checked against the bytes present before anything is allocated.

use super::chunks::{AtlasPlace, GeometryChunk, TermChunk, ViewPlace};
use super::format::*;
use crate::model::{
    Element, Geometry, Partition, disc_cells, disc_sources, expand_disc, texel_count,
};
use glam::Vec3;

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

pub(super) fn parse_geometry(raw: &[u8]) -> std::result::Result<GeometryChunk, String> {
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
    let places: Vec<AtlasPlace> = (0..nt)
        .map(|_| {
            Ok(AtlasPlace {
                page: c.u32()?,
                x: c.u32()?,
                y: c.u32()?,
                rank: c.u32()?,
            })
        })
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
        views.push(ViewPlace {
            group: vg,
            rank: vr,
        });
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
    Ok(GeometryChunk {
        geometry,
        places,
        views,
    })
}

pub(super) fn parse_term(
    raw: &[u8],
    e: &TocEntry,
    classes: &[u32],
    view_res: u32,
    disc: bool,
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
    // Version 2 stores a map's disc cells only; the rest repeat their
    // nearest disc cell.
    let sources = if disc {
        disc_sources(view_res)
    } else {
        (0..view_res * view_res).collect()
    };
    let n2 = if disc {
        disc_cells(view_res).len()
    } else {
        (view_res * view_res) as usize
    };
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
            let stored: Vec<f32> = q.iter().map(|&b| bias + scale * b as f32 / 255.0).collect();
            *m = expand_disc(&sources, &stored);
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

/// The coarse chunk (2.1): u32 V (the geometry's vertex count), then per
/// vertex three sRGB-encoded bytes of its linear RGB colour.
pub(super) fn parse_coarse(
    raw: &[u8],
    vertices: usize,
) -> std::result::Result<Vec<[f32; 3]>, String> {
    let mut c = Cursor { b: raw, pos: 0 };
    let v = c.u32()? as usize;
    if v != vertices {
        return Err(format!(
            "{v} vertex colours, the geometry has {vertices} vertices"
        ));
    }
    let bytes = c.bytes(3 * v)?;
    if c.pos != raw.len() {
        return Err(format!("{} bytes left over", raw.len() - c.pos));
    }
    Ok(bytes
        .chunks_exact(3)
        .map(|p| [0, 1, 2].map(|k| crate::model::srgb_to_linear(p[k] as f32 / 255.0)))
        .collect())
}
