//! The photos as a user would ship them instead of a light field: each
//! training photo through an image codec at a quality, its bytes counted,
//! decoded back for the lumigraph baseline. The codecs are Debian's tools
//! (`libavif-bin`: avifenc/avifdec with libaom; `webp`: cwebp/dwebp;
//! `libjpeg-turbo-progs`: cjpeg/djpeg), run one process per photo: the
//! encoders users reach for, at their own defaults apart from the quality,
//! which the alpha plane takes too where the codec has one: the mask only
//! has to tell the object from the background, and a lossless alpha plane
//! would be half of a small AVIF's bytes (teapot, AVIF 50: 5.2 KB a photo
//! with lossless alpha, 2.9 KB with the colour's quality).

use super::{BenchError, Result};
use crate::capture::{Capture, LinearImage, linear_to_srgb};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// An image codec the bench can ship the photos with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PhotoCodec {
    /// AV1 stills (avifenc: 4:4:4 from PNG, its default), the alpha at
    /// the colour's quality as libavif 1.x's `-q` sets both.
    Avif,
    /// WebP (cwebp), the alpha at the colour's quality (`-alpha_q`).
    Webp,
    /// Baseline JPEG (cjpeg -optimize) for RGB, the alpha as an 8-bit grey PNG beside it.
    Jpeg,
}

impl PhotoCodec {
    /// Every codec.
    pub const ALL: [PhotoCodec; 3] = [PhotoCodec::Avif, PhotoCodec::Webp, PhotoCodec::Jpeg];

    /// The name rows carry.
    pub fn name(self) -> &'static str {
        match self {
            PhotoCodec::Avif => "avif",
            PhotoCodec::Webp => "webp",
            PhotoCodec::Jpeg => "jpeg",
        }
    }

    /// The encoder and decoder it runs.
    fn tools(self) -> [&'static str; 2] {
        match self {
            PhotoCodec::Avif => ["avifenc", "avifdec"],
            PhotoCodec::Webp => ["cwebp", "dwebp"],
            PhotoCodec::Jpeg => ["cjpeg", "djpeg"],
        }
    }

    /// Whether both tools are on `PATH`.
    pub fn available(self) -> bool {
        self.tools().iter().all(|t| on_path(t).is_some())
    }

    /// The qualities the bench sweeps (the anchors among them: AVIF
    /// and WebP at 50, JPEG at 80), or the one anchor in quick mode.
    pub fn qualities(self, quick: bool) -> &'static [u32] {
        match (self, quick) {
            (PhotoCodec::Avif, false) => &[30, 50, 75],
            (PhotoCodec::Webp, false) => &[30, 50, 75],
            (PhotoCodec::Jpeg, false) => &[50, 80, 95],
            (PhotoCodec::Avif | PhotoCodec::Webp, true) => &[50],
            (PhotoCodec::Jpeg, true) => &[80],
        }
    }
}

fn on_path(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(name))
            .find(|p| p.is_file())
    })
}

/// libavif's mapping of a 0–100 quality to AV1's 0–63 quantizer (its
/// `--qcolor`, which Debian's 0.11 avifenc predates): 50 → 32.
pub fn avif_quantizer(quality: u32) -> u32 {
    ((100 - quality.min(100)) * 63 + 50) / 100
}

/// The training photos as the codecs read them, written once for every
/// codec and quality: per photo an RGBA PNG (avifenc, cwebp), an RGB PPM
/// (cjpeg) and, with alpha, the alpha as a grey PNG (JPEG's side file).
pub struct PhotoInputs {
    dir: tempfile::TempDir,
    photos: Vec<Input>,
}

/// One photo's inputs.
struct Input {
    width: u32,
    height: u32,
    /// The 8-bit alpha, for the photos that carry one (JPEG puts it back).
    alpha: Option<Vec<u8>>,
    /// Bytes of the alpha side file (0 without alpha).
    alpha_bytes: u64,
}

impl PhotoInputs {
    /// Decodes each training photo once and writes its inputs.
    pub fn write(capture: &Capture) -> Result<PhotoInputs> {
        let dir = tempfile::tempdir().map_err(|e| BenchError::PhotoCodec {
            codec: "inputs",
            why: format!("a temporary folder: {e}"),
        })?;
        let photos = capture
            .train
            .par_iter()
            .enumerate()
            .map(|(i, cam)| write_input(&LinearImage::read(&cam.image_path)?, &stem(&dir, i)))
            .collect::<Result<_>>()?;
        Ok(PhotoInputs { dir, photos })
    }

    /// Every photo through `codec` at `quality`: the bytes of each encoded
    /// photo (with JPEG's alpha side file), and the photos decoded back, in
    /// `capture.train` order.
    pub fn ship(&self, codec: PhotoCodec, quality: u32) -> Result<(Vec<u64>, Vec<LinearImage>)> {
        let out: Vec<(u64, LinearImage)> = self
            .photos
            .par_iter()
            .enumerate()
            .map(|(i, input)| ship_one(input, codec, quality, &stem(&self.dir, i)))
            .collect::<Result<_>>()?;
        Ok(out.into_iter().unzip())
    }
}

fn stem(dir: &tempfile::TempDir, i: usize) -> PathBuf {
    dir.path().join(format!("{i:05}"))
}

fn tool_error(codec: PhotoCodec, what: &str, e: impl std::fmt::Display) -> BenchError {
    BenchError::PhotoCodec {
        codec: codec.name(),
        why: format!("{what}: {e}"),
    }
}

fn run(codec: PhotoCodec, cmd: &mut Command) -> Result<()> {
    let out = cmd
        .output()
        .map_err(|e| tool_error(codec, &format!("{:?}", cmd.get_program()), e))?;
    if !out.status.success() {
        return Err(tool_error(
            codec,
            &format!("{:?}", cmd.get_program()),
            String::from_utf8_lossy(&out.stderr).trim(),
        ));
    }
    Ok(())
}

fn size(codec: PhotoCodec, p: &Path) -> Result<u64> {
    std::fs::metadata(p)
        .map(|m| m.len())
        .map_err(|e| tool_error(codec, &p.display().to_string(), e))
}

/// Writes one photo's inputs beside `stem`.
fn write_input(photo: &LinearImage, stem: &Path) -> Result<Input> {
    let (w, h) = (photo.width, photo.height);
    let srgb: Vec<[u8; 4]> = photo
        .pixels
        .iter()
        .map(|p| {
            let c = |v: f32| (linear_to_srgb(v) * 255.0).round() as u8;
            [
                c(p[0]),
                c(p[1]),
                c(p[2]),
                (p[3].clamp(0.0, 1.0) * 255.0).round() as u8,
            ]
        })
        .collect();
    let fail = |p: &Path, e: &dyn std::fmt::Display| BenchError::PhotoCodec {
        codec: "inputs",
        why: format!("{}: {e}", p.display()),
    };
    let png = stem.with_extension("png");
    let rgba: Vec<u8> = srgb.iter().flatten().copied().collect();
    image::save_buffer(&png, &rgba, w, h, image::ExtendedColorType::Rgba8)
        .map_err(|e| fail(&png, &e))?;
    let ppm = stem.with_extension("ppm");
    let mut buf = format!("P6\n{w} {h}\n255\n").into_bytes();
    buf.extend(srgb.iter().flat_map(|p| [p[0], p[1], p[2]]));
    std::fs::write(&ppm, &buf).map_err(|e| fail(&ppm, &e))?;
    let (mut alpha, mut alpha_bytes) = (None, 0);
    if photo.has_alpha {
        let a: Vec<u8> = srgb.iter().map(|p| p[3]).collect();
        let side = stem.with_extension("a.png");
        image::save_buffer(&side, &a, w, h, image::ExtendedColorType::L8)
            .map_err(|e| fail(&side, &e))?;
        alpha_bytes = std::fs::metadata(&side).map_err(|e| fail(&side, &e))?.len();
        alpha = Some(a);
    }
    Ok(Input {
        width: w,
        height: h,
        alpha,
        alpha_bytes,
    })
}

/// One photo through the codec: (encoded bytes, decoded photo).
fn ship_one(
    input: &Input,
    codec: PhotoCodec,
    quality: u32,
    stem: &Path,
) -> Result<(u64, LinearImage)> {
    let file = |ext: &str| stem.with_extension(ext);
    let (w, h) = (input.width, input.height);
    let tag = format!("q{quality}");
    let q = quality.to_string();
    let (bytes, decoded) = match codec {
        PhotoCodec::Avif | PhotoCodec::Webp => {
            let input_png = file("png");
            let enc = file(&format!("{tag}.{}", codec.name()));
            let dec = file(&format!("{tag}.{}.png", codec.name()));
            let quant = avif_quantizer(quality).to_string();
            let [encoder, decoder] = codec.tools();
            let (mut e, mut d) = (Command::new(encoder), Command::new(decoder));
            if codec == PhotoCodec::Avif {
                e.args(["--jobs", "1", "--min", &quant, "--max", &quant])
                    .args(["--minalpha", &quant, "--maxalpha", &quant])
                    .arg(&input_png)
                    .arg(&enc);
                d.arg(&enc).arg(&dec);
            } else {
                e.args(["-quiet", "-q", &q, "-alpha_q", &q])
                    .arg(&input_png)
                    .arg("-o")
                    .arg(&enc);
                d.arg(&enc).arg("-o").arg(&dec);
            }
            run(codec, &mut e)?;
            run(codec, &mut d)?;
            (size(codec, &enc)?, LinearImage::read(&dec)?)
        }
        PhotoCodec::Jpeg => {
            let (ppm, jpg, dec) = (
                file("ppm"),
                file(&format!("{tag}.jpg")),
                file(&format!("{tag}.dec.ppm")),
            );
            run(
                codec,
                Command::new("cjpeg")
                    .args(["-quality", &q, "-optimize", "-outfile"])
                    .arg(&jpg)
                    .arg(&ppm),
            )?;
            run(
                codec,
                Command::new("djpeg")
                    .args(["-pnm", "-outfile"])
                    .arg(&dec)
                    .arg(&jpg),
            )?;
            let rgb =
                read_ppm(&dec).map_err(|e| tool_error(codec, &dec.display().to_string(), e))?;
            let lin = |v: u8| crate::capture::srgb_to_linear(v as f32 / 255.0);
            let pixels = rgb
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    let a = input.alpha.as_ref().map_or(1.0, |a| a[i] as f32 / 255.0);
                    [lin(c[0]), lin(c[1]), lin(c[2]), a]
                })
                .collect();
            let out = LinearImage {
                width: w,
                height: h,
                pixels,
                has_alpha: input.alpha.is_some(),
            };
            (size(codec, &jpg)? + input.alpha_bytes, out)
        }
    };
    if (decoded.width, decoded.height) != (w, h) || decoded.pixels.len() != (w * h) as usize {
        return Err(tool_error(
            codec,
            "decoding",
            format!("{}x{} back for {w}x{h}", decoded.width, decoded.height),
        ));
    }
    Ok((bytes, decoded))
}

/// A binary PPM (P6, maxval 255) as RGB triples.
fn read_ppm(path: &Path) -> std::result::Result<Vec<[u8; 3]>, String> {
    let b = std::fs::read(path).map_err(|e| e.to_string())?;
    // Header: magic, width, height, maxval, each after whitespace, then one byte.
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        while i < b.len() && b[i].is_ascii_whitespace() {
            i += 1;
        }
        let start = i;
        while i < b.len() && !b[i].is_ascii_whitespace() {
            i += 1;
        }
        if start == i {
            return Err("short PPM header".into());
        }
        fields.push(String::from_utf8_lossy(&b[start..i]).to_string());
    }
    if fields[0] != "P6" || fields[3] != "255" {
        return Err(format!("not an 8-bit P6 PPM: {fields:?}"));
    }
    let n: usize = fields[1].parse::<usize>().map_err(|e| e.to_string())?
        * fields[2].parse::<usize>().map_err(|e| e.to_string())?;
    let data = b.get(i + 1..i + 1 + 3 * n).ok_or("short PPM data")?;
    Ok(data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quality_maps_to_libavifs_quantizer() {
        assert_eq!(avif_quantizer(100), 0);
        assert_eq!(avif_quantizer(50), 32);
        assert_eq!(avif_quantizer(0), 63);
        assert_eq!(avif_quantizer(75), 16);
    }
}
