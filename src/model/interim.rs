//! The interim model file written by `lfm encode -o` until the progressive
//! archive lands. All numbers little-endian:
//!
//! | bytes | meaning |
//! | --- | --- |
//! | 12 | magic `LFM-INTERIM` followed by a zero byte |
//! | 4 | u32 format version, 0 |
//! | 4 | u32 length L of the JSON summary that follows |
//! | L | UTF-8 JSON: partition, view_res, size_classes, counts |
//! | … | per element, per channel (Y, Cr, Cb): u32 term count, then per term the surface map (rows f32) and the view map (view_res² f32) |
//!
//! Element rows and order follow the partition of the JSON summary; the
//! geometry is the capture's mesh.

use super::Model;
use std::io::Write;

/// Writes a model in the interim layout.
pub fn write(model: &Model, w: &mut dyn Write) -> std::io::Result<()> {
    let g = &model.geometry;
    let summary = serde_json::json!({
        "partition": g.partition,
        "view_res": g.view_res,
        "size_classes": g.size_classes,
        "triangles": g.triangles.len(),
        "elements": g.elements.len(),
        "element_rows": g.elements.iter().map(|e| e.rows).collect::<Vec<_>>(),
        "triangle_class": g.triangle_class,
    })
    .to_string();
    w.write_all(b"LFM-INTERIM\0")?;
    w.write_all(&0u32.to_le_bytes())?;
    w.write_all(&(summary.len() as u32).to_le_bytes())?;
    w.write_all(summary.as_bytes())?;
    for m in &model.maps {
        for terms in &m.channels {
            w.write_all(&(terms.len() as u32).to_le_bytes())?;
            for t in terms {
                for v in t.surface.iter().chain(&t.view) {
                    w.write_all(&v.to_le_bytes())?;
                }
            }
        }
    }
    Ok(())
}
