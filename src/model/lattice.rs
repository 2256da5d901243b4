//! A triangle's texel grid: which texels it has, where they sit, and the
//! bilinear taps between them.

/// Texels of a triangle with `s` texels per side: texel `(i, j)` for
/// `i + j ≤ s − 1`, centred at barycentrics `b1 = (i + ½)/s`, `b2 = (j + ½)/s`,
/// the lower-left half of an `s × s` square (so a GPU atlas can filter it
/// bilinearly). No centre sits on a vertex; the diagonal ones sit on side (1, 2).
pub fn texel_count(s: u32) -> u32 {
    s * (s + 1) / 2
}

/// Largest atlas page side, in texels: a safe texture size on every GPU.
pub const PAGE_MAX: u32 = 4096;

/// The atlas of `n` triangles of class `s` (spec: *Atlas*): blocks per page
/// row, block rows per page and pages — as many blocks per row and rows
/// per page as fit in [`PAGE_MAX`] texels, shrunk to what `n` needs.
pub fn atlas_grid(s: u32, n: u32) -> (u32, u32, u32) {
    let s = s.max(1);
    let cols = (PAGE_MAX / (3 * s)).max(1).min(n.max(1));
    let rows = (PAGE_MAX / s).max(1).min(n.div_ceil(cols).max(1));
    (cols, rows, n.div_ceil(cols * rows))
}

/// The raw bytes of a term chunk (spec: *Term chunk*) of a group of
/// `triangles` triangles of class `s` whose view group holds `elements`
/// elements, `disc` cells a view map: six counts, the atlas pages in three
/// channels, a scale and bias per triangle, slot and channel, a presence
/// byte per element padded to 4, and per element and channel its disc
/// cells and a scale and bias. The writer's chunks are this long (it
/// checks), and an encode under a memory budget sizes the writer by it.
pub fn term_chunk_len(s: u32, triangles: u32, elements: u32, disc: u32) -> u64 {
    let (cols, rows, pages) = atlas_grid(s, triangles);
    let atlas = 3 * pages as u64 * (3 * s.max(1) * cols) as u64 * (s.max(1) * rows) as u64;
    let before_views = 24 + atlas + 72 * triangles as u64 + elements as u64;
    before_views.next_multiple_of(4) + elements as u64 * (3 * disc as u64 + 24)
}

/// Index of texel `(i, j)`: rows of constant `j`, each `s − j` long.
pub fn texel_index(s: u32, i: u32, j: u32) -> u32 {
    // Σ_{j' < j} (s − j') = j·s − j(j − 1)/2
    j * s - j * j.saturating_sub(1) / 2 + i
}

/// Barycentrics (b0, b1, b2) of every texel centre of a size class, in index order.
pub fn texel_barycentrics(s: u32) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(texel_count(s) as usize);
    for j in 0..s {
        for i in 0..s - j {
            let b1 = (i as f32 + 0.5) / s as f32;
            let b2 = (j as f32 + 0.5) / s as f32;
            out.push([(1.0 - b1 - b2).max(0.0), b1, b2]);
        }
    }
    out
}

/// The spec's surface tap (i, j) clamped to i, j ≤ s − 1 and stepped back
/// onto an `s`-texel triangle (while i + j > s − 1, the larger index steps
/// back, i on a tie), in closed form, as the web viewer's shader takes it:
/// the e = i + j − (s − 1) steps all go to i while it stays the larger,
/// all to j while j stays larger, and otherwise they end balanced at
/// i = ⌊(s − 1) / 2⌋.
pub fn step_back(s: u32, i: u32, j: u32) -> (u32, u32) {
    let top = s - 1;
    let (i, j) = (i.min(top), j.min(top));
    if i + j <= top {
        return (i, j);
    }
    let e = i + j - top;
    if i + 1 >= j + e {
        (i - e, j)
    } else if j >= i + e {
        (i, j - e)
    } else {
        (top / 2, top - top / 2)
    }
}

/// Bilinear taps (texel index, weight) for barycentrics (b1, b2), clamped to
/// the texels that exist.
pub fn texel_taps(s: u32, b1: f32, b2: f32) -> [(u32, f32); 4] {
    let x = (b1 * s as f32 - 0.5).clamp(0.0, (s - 1) as f32);
    let y = (b2 * s as f32 - 0.5).clamp(0.0, (s - 1) as f32);
    let (i0, j0) = (x.floor() as u32, y.floor() as u32);
    let (fx, fy) = (x - i0 as f32, y - j0 as f32);
    let tap = |i: u32, j: u32| {
        let (i, j) = step_back(s, i, j);
        texel_index(s, i, j)
    };
    [
        (tap(i0, j0), (1.0 - fx) * (1.0 - fy)),
        (tap(i0 + 1, j0), fx * (1.0 - fy)),
        (tap(i0, j0 + 1), (1.0 - fx) * fy),
        (tap(i0 + 1, j0 + 1), fx * fy),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texel_indices_are_dense_and_ordered() {
        for s in [1, 2, 3, 4, 8, 16] {
            let mut k = 0;
            for j in 0..s {
                for i in 0..s - j {
                    assert_eq!(texel_index(s, i, j), k, "s={s} i={i} j={j}");
                    k += 1;
                }
            }
            assert_eq!(k, texel_count(s));
            assert_eq!(texel_barycentrics(s).len() as u32, k);
        }
    }

    #[test]
    fn the_closed_form_step_back_is_the_spec_loop() {
        for s in 1..=24u32 {
            for i in 0..s + 3 {
                for j in 0..s + 3 {
                    let (mut a, mut b) = (i.min(s - 1), j.min(s - 1));
                    while a + b > s - 1 {
                        if a >= b { a -= 1 } else { b -= 1 }
                    }
                    assert_eq!(step_back(s, i, j), (a, b), "s {s}, tap ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn texel_taps_reproduce_texel_centres() {
        let s = 8;
        for (k, b) in texel_barycentrics(s).iter().enumerate() {
            let taps = texel_taps(s, b[1], b[2]);
            let w: f32 = taps.iter().filter(|t| t.0 == k as u32).map(|t| t.1).sum();
            assert!((w - 1.0).abs() < 1e-5, "texel {k}: {taps:?}");
        }
    }
}
