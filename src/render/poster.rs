//! The archive's poster: a small JPEG of the model from the manifest's
//! default view (or the overview camera where it has none), for viewers to
//! show before the geometry arrives and for link previews. Drawn by the CPU
//! renderer a term at a time from the maps the writer reads
//! ([`MapSource`]), so a bounded encode draws it in its bound, from the same
//! values it stores (before their 8-bit rounding, which a thumbnail does
//! not show).

use super::cpu::GBuffer;
use crate::archive::{DefaultView, POSTER_MAX_BYTES, Poster};
use crate::model::{
    Camera, ColourSpace, Geometry, MapSource, TermMaps, linear_to_srgb, texel_taps, view_taps,
    ycrcb_to_rgb,
};
use crate::raycast::Bvh;

/// The poster's longer side in pixels: a thumbnail in a list, a placeholder
/// in a page, a link preview; at JPEG quality [`QUALITY`] a capture's
/// poster is 4–8 KB, inside the head's 16 KiB prefetch.
pub const SIDE: u32 = 256;

/// JPEG quality: artefacts a thumbnail does not show, half the bytes of 95.
pub const QUALITY: u8 = 80;

/// The viewers' background (web and native): the poster's, so that it
/// gives way to the model without a flash.
pub const BACKGROUND: [u8; 3] = [20, 20, 24];

/// Why there is no poster.
#[derive(Debug, thiserror::Error)]
pub enum PosterError {
    /// Reading the maps back failed.
    #[error("reading the maps for the poster: {0}")]
    Io(#[from] std::io::Error),
    /// The encoder refused the image.
    #[error("encoding the poster: {0}")]
    Encode(String),
}

/// The camera a poster is drawn from: the default view at the capture's
/// aspect (`image`: its photo size; 4:3 where unknown), `side` pixels on
/// the longer side; the overview camera without a default view.
pub fn camera(g: &Geometry, view: Option<&DefaultView>, image: (u32, u32), side: u32) -> Camera {
    let (iw, ih) = if image.0 > 0 && image.1 > 0 {
        image
    } else {
        (4, 3)
    };
    let scale = side as f64 / iw.max(ih) as f64;
    let (w, h) = (
        ((iw as f64 * scale).round() as u32).max(1),
        ((ih as f64 * scale).round() as u32).max(1),
    );
    let Some(v) = view else {
        return super::cpu::overview_camera(g, w, h);
    };
    let eye = glam::Vec3::from(v.eye).as_dvec3();
    let forward = glam::Vec3::from(v.forward).as_dvec3();
    let up = glam::Vec3::from(v.up).as_dvec3();
    // fov_deg spans the narrower side; look_at takes the horizontal one.
    let narrow = v.fov_deg.to_radians() as f64;
    let fov_x = if w >= h {
        2.0 * ((0.5 * narrow).tan() * w as f64 / h as f64).atan()
    } else {
        narrow
    };
    Camera::look_at(
        v.camera.clone(),
        std::path::PathBuf::new(),
        eye,
        eye + forward * v.target_distance as f64,
        up,
        fov_x,
        w,
        h,
    )
}

/// One term's part of Eq. 8 at every fragment, added into `sums` (the
/// colour space's channels, which are linear in the terms).
fn add_term(g: &Geometry, gb: &GBuffer, maps: &TermMaps<'_>, sums: &mut [[f32; 3]]) {
    for (f, sum) in gb.fragments.iter().zip(sums.iter_mut()) {
        let t = f.triangle as usize;
        let taps = texel_taps(g.texels_per_side(t), f.b.0, f.b.1);
        for k in 0..3 {
            let e = g.triangle_elements[t][k];
            if e == u32::MAX || (0..k).any(|j| g.triangle_elements[t][j] == e) {
                continue;
            }
            let slot = g.triangle_slots[t][k] as usize;
            let Some(&off) = g.elements[e as usize].texel_offsets.get(slot) else {
                continue;
            };
            let Some(terms) = maps.get(e as usize) else {
                continue;
            };
            let vt = view_taps(g.view_res, f.view[k].0, f.view[k].1);
            for (c, term) in terms.iter().enumerate() {
                let Some(term) = term else { continue };
                let s: f32 = taps
                    .iter()
                    .map(|&(i, w)| {
                        w * term
                            .surface
                            .get(off as usize + i as usize)
                            .copied()
                            .unwrap_or(0.0)
                    })
                    .sum();
                let v: f32 = vt
                    .iter()
                    .map(|&(i, w)| w * term.view.get(i as usize).copied().unwrap_or(0.0))
                    .sum();
                sum[c] += s * v;
            }
        }
    }
}

/// Draws `src` from `cam` with every term: sRGB bytes, the background where
/// no surface is; and the terms drawn.
pub fn draw(src: &dyn MapSource, cam: &Camera) -> Result<(Vec<u8>, u32), PosterError> {
    let g = src.geometry();
    let bvh = Bvh::new(&g.positions, &g.triangles);
    let gb = GBuffer::new(g, &bvh, cam);
    let terms = src.counts().iter().flatten().copied().max().unwrap_or(0);
    let mut sums = vec![[0f32; 3]; gb.fragments.len()];
    for k in 0..terms {
        src.with_term(k, &mut |maps| {
            add_term(g, &gb, maps, &mut sums);
            Ok(())
        })?;
    }
    let mut rgb: Vec<u8> = BACKGROUND
        .iter()
        .copied()
        .cycle()
        .take(3 * (cam.width * cam.height) as usize)
        .collect();
    for (f, s) in gb.fragments.iter().zip(&sums) {
        let lin = match g.colour {
            ColourSpace::YCrCb => ycrcb_to_rgb(*s),
            ColourSpace::Rgb => *s,
        };
        let at = 3 * f.pixel as usize;
        for c in 0..3 {
            rgb[at + c] = (linear_to_srgb(lin[c].clamp(0.0, 1.0)) * 255.0).round() as u8;
        }
    }
    Ok((rgb, terms as u32))
}

/// The poster of `src`: drawn from [`camera`], encoded as JPEG; smaller
/// sides where a detailed model's JPEG would pass [`POSTER_MAX_BYTES`].
pub fn poster(
    src: &dyn MapSource,
    view: Option<&DefaultView>,
    image: (u32, u32),
) -> Result<Poster, PosterError> {
    let mut side = SIDE;
    loop {
        let cam = camera(src.geometry(), view, image, side);
        let (rgb, terms) = draw(src, &cam)?;
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, QUALITY)
            .encode(&rgb, cam.width, cam.height, image::ExtendedColorType::Rgb8)
            .map_err(|e| PosterError::Encode(e.to_string()))?;
        if jpeg.len() <= POSTER_MAX_BYTES || side <= 32 {
            return Ok(Poster::new(
                "image/jpeg",
                cam.width,
                cam.height,
                &cam.name,
                terms,
                &jpeg,
            ));
        }
        side = side * 3 / 4;
    }
}
