//! Photos decoded to linear colour. 8- and 16-bit files are sRGB-encoded and
//! are linearised; EXR files are already linear. Alpha, where the file has it,
//! is the foreground mask.

use super::{CaptureError, Result};
use crate::model::srgb_to_linear;
use ::image::{DynamicImage, ImageReader};
use std::path::Path;

/// A decoded photo: linear RGB plus alpha (1 where the file has no alpha).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major pixels, top row first: linear R, G, B, then alpha.
    pub pixels: Vec<[f32; 4]>,
    /// Whether the file carried an alpha channel (a foreground mask).
    pub has_alpha: bool,
}

impl LinearImage {
    /// Decodes a PNG, JPEG or EXR file, chosen by its content.
    pub fn read(path: &Path) -> Result<LinearImage> {
        let img = ImageReader::open(path)
            .map_err(|e| CaptureError::io(path, e))?
            .with_guessed_format()
            .map_err(|e| CaptureError::io(path, e))?
            .decode()
            .map_err(|source| CaptureError::Image {
                path: path.to_path_buf(),
                source,
            })?;
        let out = Self::from_dynamic(&img);
        if let Some((i, channel, value)) = out.first_non_finite() {
            return Err(CaptureError::NonFinitePixel {
                path: path.to_path_buf(),
                x: (i % out.width.max(1) as usize) as u32,
                y: (i / out.width.max(1) as usize) as u32,
                channel,
                value,
            });
        }
        Ok(out)
    }

    /// The first non-finite value: (pixel index, channel, value). Only float
    /// files can hold one; integer ones are always finite.
    pub fn first_non_finite(&self) -> Option<(usize, usize, f32)> {
        self.pixels
            .iter()
            .enumerate()
            .find_map(|(i, p)| p.iter().position(|v| !v.is_finite()).map(|c| (i, c, p[c])))
    }

    /// Converts a decoded image; integer formats are treated as sRGB-encoded.
    pub fn from_dynamic(img: &DynamicImage) -> LinearImage {
        let has_alpha = img.color().has_alpha();
        let is_float = matches!(
            img,
            DynamicImage::ImageRgb32F(_) | DynamicImage::ImageRgba32F(_)
        );
        let (width, height) = (img.width(), img.height());
        let pixels = match img {
            // 8-bit: a table, exact and cheap.
            DynamicImage::ImageLuma8(_)
            | DynamicImage::ImageLumaA8(_)
            | DynamicImage::ImageRgb8(_)
            | DynamicImage::ImageRgba8(_) => {
                let lut = srgb8_table();
                img.to_rgba8()
                    .pixels()
                    .map(|p| {
                        [
                            lut[p[0] as usize],
                            lut[p[1] as usize],
                            lut[p[2] as usize],
                            p[3] as f32 / 255.0,
                        ]
                    })
                    .collect()
            }
            _ => img
                .to_rgba32f()
                .pixels()
                .map(|p| {
                    if is_float {
                        [p[0], p[1], p[2], p[3]]
                    } else {
                        [
                            srgb_to_linear(p[0]),
                            srgb_to_linear(p[1]),
                            srgb_to_linear(p[2]),
                            p[3],
                        ]
                    }
                })
                .collect(),
        };
        LinearImage {
            width,
            height,
            pixels,
            has_alpha,
        }
    }

    /// The pixel at integer coordinates.
    pub fn get(&self, x: u32, y: u32) -> [f32; 4] {
        self.pixels[(y as usize) * (self.width as usize) + x as usize]
    }
}

fn srgb8_table() -> [f32; 256] {
    std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0))
}
