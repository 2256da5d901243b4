//! Stanford PLY, ASCII and binary little-endian. The `vertex` element gives
//! `x y z` (and `nx ny nz` when present), the `face` element a list property
//! `vertex_indices` (or `vertex_index`); other elements and properties are skipped.

use super::{CaptureError, Mesh, Result};
use glam::Vec3;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Format {
    Ascii,
    BinaryLe,
}

/// Reads values one at a time from the body, ASCII or binary.
struct Body<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    pos: usize,
    format: Format,
}

impl Body<'_> {
    fn truncated(&self, what: &str) -> CaptureError {
        CaptureError::parse(
            self.path,
            0,
            format!(
                "truncated: the file ends inside the {what} data (at byte {})",
                self.pos
            ),
        )
    }

    fn read(&mut self, ty: Scalar, what: &str) -> Result<f64> {
        match self.format {
            Format::Ascii => {
                while self.pos < self.bytes.len() && self.bytes[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                let start = self.pos;
                while self.pos < self.bytes.len() && !self.bytes[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                if start == self.pos {
                    return Err(self.truncated(what));
                }
                let tok = std::str::from_utf8(&self.bytes[start..self.pos]).unwrap_or("?");
                tok.parse::<f64>().map_err(|_| {
                    CaptureError::parse(
                        self.path,
                        0,
                        format!("{what} data: not a number: {tok:?} (at byte {start})"),
                    )
                })
            }
            Format::BinaryLe => {
                let n = ty.size();
                let Some(b) = self.bytes.get(self.pos..self.pos + n) else {
                    return Err(self.truncated(what));
                };
                self.pos += n;
                let arr = |k: usize| -> [u8; 8] {
                    let mut a = [0u8; 8];
                    a[..k].copy_from_slice(&b[..k]);
                    a
                };
                let a = arr(n);
                Ok(match ty {
                    Scalar::I8 => a[0] as i8 as f64,
                    Scalar::U8 => a[0] as f64,
                    Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
                    Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
                    Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::F64 => f64::from_le_bytes(a),
                })
            }
        }
    }
}

pub(crate) fn parse(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    let perr = |line: usize, msg: String| CaptureError::parse(path, line, msg);
    let end_marker = b"end_header";
    let header_end = bytes
        .windows(end_marker.len())
        .position(|w| w == end_marker)
        .ok_or_else(|| {
            perr(
                0,
                "not a PLY file: no end_header line (truncated or garbage)".into(),
            )
        })?;
    let mut body_start = header_end + end_marker.len();
    // The header ends at the first newline after end_header (\n or \r\n).
    while body_start < bytes.len() && bytes[body_start] != b'\n' {
        body_start += 1;
    }
    body_start += 1;
    let header = std::str::from_utf8(&bytes[..header_end])
        .map_err(|_| perr(0, "the PLY header is not ASCII text".into()))?;
    let mut lines = header.lines().enumerate();
    match lines.next() {
        Some((_, l)) if l.trim() == "ply" => {}
        _ => {
            return Err(perr(
                1,
                "not a PLY file: the first line must be \"ply\"".into(),
            ));
        }
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (i, line) in lines {
        let ln = i + 1;
        let tok: Vec<&str> = line.split_ascii_whitespace().collect();
        match tok.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, _version] => {
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::BinaryLe,
                    other => {
                        return Err(perr(
                            ln,
                            format!(
                                "PLY format {other:?} is not supported (use ascii or binary_little_endian)"
                            ),
                        ));
                    }
                })
            }
            ["element", name, count] => {
                let count = count
                    .parse::<usize>()
                    .map_err(|_| perr(ln, format!("bad element count {count:?}")))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            ["property", "list", cty, ity, name] => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| perr(ln, "property before any element".into()))?;
                let c =
                    Scalar::parse(cty).ok_or_else(|| perr(ln, format!("unknown type {cty:?}")))?;
                let t =
                    Scalar::parse(ity).ok_or_else(|| perr(ln, format!("unknown type {ity:?}")))?;
                el.props.push(Property::List(name.to_string(), c, t));
            }
            ["property", ty, name] => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| perr(ln, "property before any element".into()))?;
                let t =
                    Scalar::parse(ty).ok_or_else(|| perr(ln, format!("unknown type {ty:?}")))?;
                el.props.push(Property::Scalar(name.to_string(), t));
            }
            _ => return Err(perr(ln, format!("unrecognised header line {line:?}"))),
        }
    }
    let format = format.ok_or_else(|| perr(0, "the PLY header has no format line".into()))?;
    let body = bytes.get(body_start..).unwrap_or(&[]);
    // Check declared counts against the bytes present before allocating:
    // every value takes at least one byte (binary) or two (a digit and a separator).
    let min_value_bytes = if format == Format::Ascii { 2 } else { 1 };
    let mut min_total: u128 = 0;
    for el in &elements {
        let per: u128 = el
            .props
            .iter()
            .map(|p| match p {
                Property::Scalar(_, t) => t.size() as u128,
                Property::List(_, c, _) => c.size() as u128,
            })
            .sum::<u128>()
            .max(1);
        let per = if format == Format::Ascii {
            el.props.len().max(1) as u128 * min_value_bytes
        } else {
            per
        };
        min_total += per * el.count as u128;
    }
    if min_total > body.len() as u128 {
        return Err(perr(
            0,
            format!(
                "truncated: the header declares at least {min_total} bytes of data, the file has {}",
                body.len()
            ),
        ));
    }
    let mut rd = Body {
        path,
        bytes: body,
        pos: 0,
        format,
    };
    let mut positions = Vec::new();
    let mut normals: Vec<Vec3> = Vec::new();
    let mut triangles = Vec::new();
    let mut have_normals = false;
    for el in &elements {
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        if is_vertex {
            let has = |n: &str| {
                el.props
                    .iter()
                    .any(|p| matches!(p, Property::Scalar(m, _) if m == n))
            };
            for c in ["x", "y", "z"] {
                if !has(c) {
                    return Err(perr(0, format!("the vertex element has no {c:?} property")));
                }
            }
            have_normals = has("nx") && has("ny") && has("nz");
            positions.reserve(el.count);
        }
        let face_list = is_face.then(|| {
            el.props.iter().position(
                |p| matches!(p, Property::List(n, _, _) if n == "vertex_indices" || n == "vertex_index"),
            )
        });
        if is_face && face_list.flatten().is_none() {
            return Err(perr(
                0,
                "the face element has no vertex_indices list".into(),
            ));
        }
        let mut poly = Vec::new();
        for _ in 0..el.count {
            let mut p = [0f32; 3];
            let mut n = [0f32; 3];
            for (pi, prop) in el.props.iter().enumerate() {
                match prop {
                    Property::Scalar(name, ty) => {
                        let v = rd.read(*ty, &el.name)?;
                        if is_vertex {
                            match name.as_str() {
                                "x" => p[0] = v as f32,
                                "y" => p[1] = v as f32,
                                "z" => p[2] = v as f32,
                                "nx" => n[0] = v as f32,
                                "ny" => n[1] = v as f32,
                                "nz" => n[2] = v as f32,
                                _ => {}
                            }
                        }
                    }
                    Property::List(_, cty, ity) => {
                        let len = rd.read(*cty, &el.name)?;
                        if !(0.0..=1e6).contains(&len) || len.fract() != 0.0 {
                            return Err(perr(
                                0,
                                format!("{} data: bad list length {len}", el.name),
                            ));
                        }
                        let is_indices = face_list.flatten() == Some(pi);
                        if is_indices {
                            poly.clear();
                        }
                        for _ in 0..len as usize {
                            let v = rd.read(*ity, &el.name)?;
                            if is_indices {
                                if v < 0.0 || v.fract() != 0.0 || v > u32::MAX as f64 {
                                    return Err(perr(
                                        0,
                                        format!("face data: bad vertex index {v}"),
                                    ));
                                }
                                poly.push(v as u32);
                            }
                        }
                        if is_indices {
                            if poly.len() < 3 {
                                return Err(perr(
                                    0,
                                    format!(
                                        "a face needs at least 3 vertices, found {}",
                                        poly.len()
                                    ),
                                ));
                            }
                            for k in 1..poly.len() - 1 {
                                triangles.push([poly[0], poly[k], poly[k + 1]]);
                            }
                        }
                    }
                }
            }
            if is_vertex {
                positions.push(Vec3::from(p));
                if have_normals {
                    normals.push(Vec3::from(n));
                }
            }
        }
    }
    Mesh::new(path, positions, have_normals.then_some(normals), triangles)
}
