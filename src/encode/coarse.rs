//! The coarse level: a colour per vertex.

use super::Sampled;

/// The coarse level: per vertex, the hat-weighted mean of its triangles'
/// texels' median colours over the photos that see them (the
/// view-independent texture, collapsed onto the vertices). A few bytes per
/// vertex, so a viewer shows the object, shaded as the photos show it on
/// average, before term 1 arrives; vertices no photo sees stay black.
pub(super) fn coarse_colours(
    mesh: &crate::capture::Mesh,
    texels_per_side: &[u32],
    per_triangle: &[(Vec<[f32; 3]>, Vec<bool>)],
) -> Vec<[f32; 3]> {
    let mut acc = vec![([0f64; 3], 0f64); mesh.positions.len()];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let (median, seen) = &per_triangle[t];
        let bary = crate::model::texel_barycentrics(texels_per_side[t]);
        for ((b, m), &ok) in bary.iter().zip(median).zip(seen) {
            if !ok {
                continue;
            }
            for (k, &v) in tri.iter().enumerate() {
                let w = b[k] as f64;
                let a = &mut acc[v as usize];
                for ch in 0..3 {
                    a.0[ch] += w * m[ch] as f64;
                }
                a.1 += w;
            }
        }
    }
    acc.into_iter()
        .map(|(s, w)| {
            if w > 0.0 {
                s.map(|x| (x / w) as f32)
            } else {
                [0.0; 3]
            }
        })
        .collect()
}

/// Triangle t's share of the coarse level: its texels' median colours and
/// which texels a photo saw.
pub(super) fn texel_summary(sampled: &Sampled, t: usize) -> (Vec<[f32; 3]>, Vec<bool>) {
    let median = sampled.texel_median(t);
    let seen = (0..median.len())
        .map(|i| sampled.samples[t].iter().any(|s| s.valid[i]))
        .collect();
    (median, seen)
}
