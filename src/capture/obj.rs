//! Wavefront OBJ: `v`, `vn` and `f` records; polygons are fan-triangulated,
//! texture coordinates, groups and materials are ignored.

use super::{CaptureError, Mesh, Result};
use glam::Vec3;
use std::fmt::Write as _;
use std::path::Path;

pub(crate) fn parse(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    let text = std::str::from_utf8(bytes)
        .map_err(|e| CaptureError::parse(path, 0, format!("not UTF-8 text: {e}")))?;
    let mut positions = Vec::new();
    let mut file_normals = Vec::new();
    let mut triangles = Vec::new();
    // Normal index per position, taken from the faces; `None` once a face corner lacks one.
    let mut corner_normals: Vec<Option<u32>> = Vec::new();
    let mut all_corners_have_normals = true;
    let mut poly: Vec<(u32, Option<u32>)> = Vec::new();
    for (lineno, line) in text.lines().enumerate() {
        let lineno = lineno + 1;
        let err = |msg: String| CaptureError::parse(path, lineno, msg);
        let line = line.split('#').next().unwrap_or("").trim();
        let mut tok = line.split_ascii_whitespace();
        match tok.next() {
            Some("v") => {
                positions.push(read_vec3(&mut tok).map_err(err)?);
                corner_normals.push(None);
            }
            Some("vn") => file_normals.push(read_vec3(&mut tok).map_err(err)?),
            Some("f") => {
                poly.clear();
                for t in tok {
                    let mut parts = t.split('/');
                    let v = resolve(parts.next().unwrap_or(""), positions.len()).map_err(&err)?;
                    let n = match parts.nth(1) {
                        Some(s) if !s.is_empty() => {
                            Some(resolve(s, file_normals.len()).map_err(&err)?)
                        }
                        _ => None,
                    };
                    poly.push((v, n));
                }
                if poly.len() < 3 {
                    return Err(err(format!(
                        "a face needs at least 3 vertices, found {}",
                        poly.len()
                    )));
                }
                for &(v, n) in &poly {
                    match n {
                        Some(n) => corner_normals[v as usize] = Some(n),
                        None => all_corners_have_normals = false,
                    }
                }
                for k in 1..poly.len() - 1 {
                    triangles.push([poly[0].0, poly[k].0, poly[k + 1].0]);
                }
            }
            _ => {}
        }
    }
    let normals = (all_corners_have_normals && !file_normals.is_empty())
        .then(|| {
            corner_normals
                .iter()
                .map(|n| n.map(|i| file_normals[i as usize]))
                .collect::<Option<Vec<Vec3>>>()
        })
        .flatten();
    Mesh::new(path, positions, normals, triangles)
}

fn read_vec3<'a>(tok: &mut impl Iterator<Item = &'a str>) -> std::result::Result<Vec3, String> {
    let mut v = [0f32; 3];
    for (i, c) in v.iter_mut().enumerate() {
        let s = tok
            .next()
            .ok_or_else(|| format!("expected 3 coordinates, found {i}"))?;
        *c = s.parse().map_err(|_| format!("not a number: {s:?}"))?;
    }
    Ok(Vec3::from(v))
}

/// OBJ indices are 1-based; negative ones count back from the latest entry.
fn resolve(s: &str, count: usize) -> std::result::Result<u32, String> {
    let i: i64 = s.parse().map_err(|_| format!("bad index {s:?}"))?;
    let idx = match i {
        0 => return Err("index 0 is not valid (OBJ indices start at 1)".into()),
        i if i > 0 => i - 1,
        i => count as i64 + i,
    };
    if idx < 0 || idx >= count as i64 {
        return Err(format!("index {i} is out of range: {count} defined so far"));
    }
    Ok(idx as u32)
}

/// Writes a mesh as OBJ text with per-vertex normals (shortest round-trip
/// float formatting, so the same mesh always gives the same bytes).
pub fn write_obj(mesh: &Mesh) -> String {
    let mut s = String::with_capacity(mesh.positions.len() * 64 + mesh.triangles.len() * 32);
    s.push_str("# written by lfm\n");
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    for n in &mesh.normals {
        let _ = writeln!(s, "vn {} {} {}", n.x, n.y, n.z);
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|v| v + 1);
        let _ = writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}");
    }
    s
}
