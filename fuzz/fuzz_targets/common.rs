#![allow(dead_code)] // each target uses a part
//! What the fuzz targets share with `tests/trust.rs`, which replays every
//! input the fuzzers once crashed on (`tests/fuzz-crashes/`).

use lfm::archive::format::{HEADER_LEN, TOC_ENTRY_LEN};

/// Rewrites every checksum (chunks, TOC, header) so that mutations reach the
/// chunk parsers and everything after them instead of stopping at a CRC.
pub fn reseal(data: &[u8]) -> Vec<u8> {
    let mut b = data.to_vec();
    if b.len() >= HEADER_LEN {
        let n = u32::from_le_bytes([b[16], b[17], b[18], b[19]]) as usize;
        let toc_end = HEADER_LEN + TOC_ENTRY_LEN * n.min(4096);
        if n <= 4096 && b.len() >= toc_end {
            for i in 0..n {
                let e = HEADER_LEN + TOC_ENTRY_LEN * i;
                let off = u64::from_le_bytes(b[e + 8..e + 16].try_into().unwrap_or([0; 8]));
                let len = u64::from_le_bytes(b[e + 16..e + 24].try_into().unwrap_or([0; 8]));
                let chunk = usize::try_from(off)
                    .ok()
                    .zip(usize::try_from(len).ok())
                    .and_then(|(o, l)| b.get(o..o.checked_add(l)?));
                if let Some(chunk) = chunk {
                    let crc = crc32c::crc32c(chunk);
                    b[e + 32..e + 36].copy_from_slice(&crc.to_le_bytes());
                }
            }
            let crc = crc32c::crc32c(&b[HEADER_LEN..toc_end]);
            b[20..24].copy_from_slice(&crc.to_le_bytes());
        }
        let crc = crc32c::crc32c(&b[..60]);
        b[60..64].copy_from_slice(&crc.to_le_bytes());
    }
    b
}

/// Everything a tool does with an archive, past decoding: validate, inspect
/// (verifying), decode, assemble the model, build its BVH and render one small
/// view on the CPU at every term count, as `lfm eval` does, and pack every term
/// slot for the GPU renderer.
pub fn exercise(b: &[u8]) {
    let _ = lfm::archive::validate(b);
    let _ = lfm::archive::inspect_bytes(b, true);
    let _ = lfm::archive::inspect_bytes(b, false);
    let (asm, _status) = lfm::archive::read_bytes(b, None);
    let Some(model) = asm.into_model() else {
        return;
    };
    let g = &model.geometry;
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    let cam = lfm::render::overview_camera(g, 12, 9);
    let kmax = model
        .maps
        .iter()
        .flat_map(|m| m.channels.iter().map(Vec::len))
        .max()
        .unwrap_or(0);
    let gb = lfm::render::GBuffer::new(g, &bvh, &cam);
    for k in 0..=kmax {
        let terms = vec![[k; 3]; g.elements.len()];
        let field = lfm::model::Truncated {
            model: &model,
            terms: &terms,
        };
        let _ = gb.shade(g, &field);
    }
    gpu_packing(&model, kmax);
}

/// The GPU renderer's path without a device: its texture layout at WebGPU's
/// default limits and every term slot packed at 8 bits with its scales, as
/// the feed packs them for upload. Term k sits in slot k − 1 for every
/// element that has it (list position k − 1 of the model), zero for the
/// others.
fn gpu_packing(model: &lfm::model::Model, kmax: usize) {
    use lfm::render::atlas::{GpuLayout, ViewCells, pack_slot};
    let g = &model.geometry;
    let cells = ViewCells::of(g, &model.maps);
    let Ok(layout) = GpuLayout::new(g, kmax as u32, cells, &Default::default()) else {
        return;
    };
    // Inputs of a few KiB can declare atlases of hundreds of MB.
    if layout.texture_bytes(kmax as u32, layout.view_size().1) > 256 << 20 {
        return;
    }
    let (vw, vh) = layout.view_size();
    let first = layout.stored_cells()[0] as usize;
    for slot in 0..kmax {
        let p = pack_slot(&layout, g, &model.maps, slot);
        assert_eq!(p.scales.len(), g.elements.len());
        // Every element's chroma view cell lies inside the copied pages.
        if let Some(cells) = p.chroma {
            let h = layout.chroma_view_height(cells);
            let pages = p
                .copies
                .iter()
                .filter(|c| c.plane.group.is_none() && c.plane.chroma)
                .count() as u32;
            for r in &p.scales {
                let [xy, page, ..] = r.chroma_cell;
                let n = layout.view_res;
                let strip = layout.view_strip;
                assert!(page < pages && (xy >> 16) + strip <= h && (xy & 0xffff) + n <= vw);
            }
        }
        // Each element's first stored view cell, luma, is its term slot +
        // 1's, within half a step of its map's 8-bit grid.
        for (e, m) in model.maps.iter().enumerate() {
            let (page, x, y) = layout.view_cell(e as u32);
            let c = p
                .copies
                .iter()
                .filter(|c| c.plane.group.is_none() && !c.plane.chroma)
                .nth(page as usize)
                .unwrap();
            assert_eq!((c.width, c.height), (vw, vh));
            let at = (c.offset + y as u64 * c.bytes_per_row as u64 + x as u64) as usize;
            let [_, _, scale, bias] = p.scales[e].channel[0];
            let got = bias + scale * p.bytes[at] as f32 / 255.0;
            let term = m.channels[0].get(slot);
            let want = term.and_then(|t| t.view.get(first)).copied().unwrap_or(0.0);
            // A map whose decoded values overflow (a finite bias plus a
            // finite scale can exceed f32's range) has no 8-bit grid.
            let finite = term.is_none_or(|t| t.view.iter().all(|v| v.is_finite()));
            if finite && scale.is_finite() && bias.is_finite() {
                let tol = scale / 510.0 * 1.001 + want.abs() * 1e-6 + 1e-30;
                assert!(
                    (got - want).abs() <= tol,
                    "element {e} slot {slot}: packed {got}, the model {want}"
                );
            }
        }
    }
}
