//! Colour transforms: linear RGB and YCrCb, sRGB's transfer function.

/// Linear RGB to YCrCb (BT.601 weights).
#[inline]
pub fn rgb_to_ycrcb(c: [f32; 3]) -> [f32; 3] {
    let y = 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2];
    [y, (c[0] - y) * (0.5 / 0.701), (c[2] - y) * (0.5 / 0.886)]
}

/// Inverse of [`rgb_to_ycrcb`].
pub fn ycrcb_to_rgb(c: [f32; 3]) -> [f32; 3] {
    let r = c[0] + c[1] * (0.701 / 0.5);
    let b = c[0] + c[2] * (0.886 / 0.5);
    let g = (c[0] - 0.299 * r - 0.114 * b) / 0.587;
    [r, g, b]
}

/// sRGB transfer function, encoded value in [0, 1] to linear.
pub fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Inverse of [`srgb_to_linear`]; clamps to [0, 1] first.
pub fn linear_to_srgb(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        v * 12.92
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_transform_round_trips() {
        for c in [
            [0.2, 0.5, 0.9],
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [3.0, 2.0, 1.0],
        ] {
            let back = ycrcb_to_rgb(rgb_to_ycrcb(c));
            for k in 0..3 {
                assert!((back[k] - c[k]).abs() < 1e-5, "{c:?} -> {back:?}");
            }
        }
        assert!((rgb_to_ycrcb([1.0, 1.0, 1.0])[0] - 1.0).abs() < 1e-6);
    }
}
