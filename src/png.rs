//! Image output, shared by the simulator, `eval` and `bench`: 8-bit RGBA PNG
//! encoding, and rendered linear colour to sRGB PNG.

use crate::model::linear_to_srgb;

/// Encodes 8-bit RGBA as PNG bytes (deterministic: same pixels, same bytes).
pub fn write_png_rgba8(
    width: u32,
    height: u32,
    rgba: &[u8],
) -> Result<Vec<u8>, ::image::ImageError> {
    use ::image::ImageEncoder;
    let mut out = Vec::new();
    ::image::codecs::png::PngEncoder::new(&mut out).write_image(
        rgba,
        width,
        height,
        ::image::ExtendedColorType::Rgba8,
    )?;
    Ok(out)
}

/// Encodes a rendered view as 8-bit sRGB RGBA PNG bytes (alpha 0 where empty).
pub fn rendered_png(
    width: u32,
    height: u32,
    img: &[Option<[f32; 3]>],
) -> Result<Vec<u8>, image::ImageError> {
    let mut rgba = Vec::with_capacity(img.len() * 4);
    for p in img {
        match p {
            Some(c) => {
                rgba.extend(c.map(|v| (linear_to_srgb(v) * 255.0).round() as u8));
                rgba.push(255);
            }
            None => rgba.extend([0, 0, 0, 0]),
        }
    }
    write_png_rgba8(width, height, &rgba)
}
