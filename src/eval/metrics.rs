//! The figures of one rendered image against its photo.

use crate::capture::linear_to_srgb;

/// Squared error accumulated over pixels.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sse {
    /// Sum of squared errors.
    pub sum: f64,
    /// Number of values (pixels × 3).
    pub count: u64,
}

impl Sse {
    /// PSNR in dB for a peak of 1 (infinite for a perfect match, NaN when empty).
    pub fn psnr(&self) -> f64 {
        psnr(self.sum, self.count)
    }
}

/// 10·log10(1 / (sum / count)).
pub fn psnr(sum: f64, count: u64) -> f64 {
    if count == 0 {
        return f64::NAN;
    }
    let mse = sum / count as f64;
    if mse <= 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    }
}

/// Adds one rendered view's error against its photo.
pub fn image_sse(
    rendered: &[Option<[f32; 3]>],
    photo: &crate::capture::LinearImage,
    acc: &mut Sse,
) {
    for (r, p) in rendered.iter().zip(&photo.pixels) {
        if photo.has_alpha && p[3] <= 0.5 {
            continue;
        }
        let got = r.unwrap_or([0.0; 3]);
        for ch in 0..3 {
            let d = (linear_to_srgb(got[ch]) - linear_to_srgb(p[ch])) as f64;
            acc.sum += d * d;
        }
        acc.count += 3;
    }
}

/// Adds one view's SSIM (Wang et al. 2004: 11-tap Gaussian window, σ = 1.5,
/// C1 = 0.01², C2 = 0.03², on sRGB values per channel) averaged over the
/// pixels whose ground-truth alpha exceeds 0.5: `acc.sum` gets the SSIM sum,
/// `acc.count` the pixel-channels.
pub fn image_ssim(
    rendered: &[Option<[f32; 3]>],
    photo: &crate::capture::LinearImage,
    acc: &mut Sse,
) {
    let (w, h) = (photo.width as usize, photo.height as usize);
    let kernel: Vec<f32> = {
        let k: Vec<f32> = (-5..=5)
            .map(|i: i32| (-(i * i) as f32 / (2.0 * 1.5 * 1.5)).exp())
            .collect();
        let s: f32 = k.iter().sum();
        k.into_iter().map(|v| v / s).collect()
    };
    // One pass of the separable blur, along x or y, with the weights
    // renormalised at the border.
    let pass = |src: &[f32], along_x: bool| -> Vec<f32> {
        let mut out = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (pos, n) = if along_x { (x, w) } else { (y, h) };
                let (mut a, mut ws) = (0f32, 0f32);
                for (k, &kw) in kernel.iter().enumerate() {
                    let p = pos as i64 + k as i64 - 5;
                    if p >= 0 && (p as usize) < n {
                        let i = if along_x {
                            y * w + p as usize
                        } else {
                            p as usize * w + x
                        };
                        a += kw * src[i];
                        ws += kw;
                    }
                }
                out[y * w + x] = a / ws;
            }
        }
        out
    };
    let blur = |img: &[f32]| pass(&pass(img, true), false);
    let (c1, c2) = (0.01f32 * 0.01, 0.03f32 * 0.03);
    for ch in 0..3 {
        let x: Vec<f32> = rendered
            .iter()
            .map(|p| linear_to_srgb(p.map(|c| c[ch]).unwrap_or(0.0)))
            .collect();
        let y: Vec<f32> = photo.pixels.iter().map(|p| linear_to_srgb(p[ch])).collect();
        let xx: Vec<f32> = x.iter().map(|v| v * v).collect();
        let yy: Vec<f32> = y.iter().map(|v| v * v).collect();
        let xy: Vec<f32> = x.iter().zip(&y).map(|(a, b)| a * b).collect();
        let (mx, my, sxx, syy, sxy) = (blur(&x), blur(&y), blur(&xx), blur(&yy), blur(&xy));
        for i in 0..w * h {
            if photo.has_alpha && photo.pixels[i][3] <= 0.5 {
                continue;
            }
            let (vx, vy, cov) = (
                sxx[i] - mx[i] * mx[i],
                syy[i] - my[i] * my[i],
                sxy[i] - mx[i] * my[i],
            );
            let s = ((2.0 * mx[i] * my[i] + c1) * (2.0 * cov + c2))
                / ((mx[i] * mx[i] + my[i] * my[i] + c1) * (vx + vy + c2));
            acc.sum += s as f64;
            acc.count += 1;
        }
    }
}
