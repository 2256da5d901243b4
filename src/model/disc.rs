//! The view map's grid: the cells inside the view disc, how a reader fills
//! the others, and the bilinear taps of a direction.

use glam::Vec3;

/// The cells of an `n × n` view map whose centre lies inside the unit disc
/// (x, y) = ((u + ½)/n, (v + ½)/n) with (2x − 1)² + (2y − 1)² ≤ 1, in
/// row-major order: the cells archives of version 2 store. A unit eye
/// direction always maps inside the disc (Eq. 4), so the corners beyond it
/// are reached only by a bilinear tap next to the horizon.
pub fn disc_cells(n: u32) -> Vec<u32> {
    let inside = |u: u32, v: u32| {
        // Integer test: (2u + 1 − n)² + (2v + 1 − n)² ≤ n².
        let (a, b) = (2 * u as i64 + 1 - n as i64, 2 * v as i64 + 1 - n as i64);
        a * a + b * b <= (n as i64) * (n as i64)
    };
    (0..n * n).filter(|&c| inside(c % n, c / n)).collect()
}

/// For every cell of an `n × n` view map, the position in [`disc_cells`] of
/// the stored cell whose value it takes: itself inside the disc, else the
/// nearest disc cell of its own row (every row has one: its middle cells).
/// Row-wise, so that a reader fills a map in one pass at any resolution.
pub fn disc_sources(n: u32) -> Vec<u32> {
    let mut out = Vec::with_capacity((n * n) as usize);
    let mut base = 0u32;
    for v in 0..n {
        let b = 2 * v as i64 + 1 - n as i64;
        let row: Vec<u32> = (0..n)
            .filter(|&u| {
                let a = 2 * u as i64 + 1 - n as i64;
                a * a + b * b <= (n as i64) * (n as i64)
            })
            .collect();
        let (lo, hi) = (row[0], row[row.len() - 1]);
        for u in 0..n {
            out.push(base + u.clamp(lo, hi) - lo);
        }
        base += row.len() as u32;
    }
    out
}

/// A full `n × n` view map from its disc cells' values (see [`disc_sources`]).
pub fn expand_disc(sources: &[u32], stored: &[f32]) -> Vec<f32> {
    sources
        .iter()
        .map(|&k| stored.get(k as usize).copied().unwrap_or(0.0))
        .collect()
}

/// Bilinear taps (cell index, weight) into an `n × n` view map at
/// view-map coordinates (x, y) ∈ [0, 1]², clamped at the border.
pub fn view_taps(n: u32, x: f32, y: f32) -> [(u32, f32); 4] {
    let fx = (x * n as f32 - 0.5).clamp(0.0, (n - 1) as f32);
    let fy = (y * n as f32 - 0.5).clamp(0.0, (n - 1) as f32);
    let (i0, j0) = (fx.floor() as u32, fy.floor() as u32);
    let (i1, j1) = ((i0 + 1).min(n - 1), (j0 + 1).min(n - 1));
    let (ax, ay) = (fx - i0 as f32, fy - j0 as f32);
    [
        (j0 * n + i0, (1.0 - ax) * (1.0 - ay)),
        (j0 * n + i1, ax * (1.0 - ay)),
        (j1 * n + i0, (1.0 - ax) * ay),
        (j1 * n + i1, ax * ay),
    ]
}

/// View-map coordinates of a unit direction `d` in a frame (paper Eq. 4).
pub fn view_coords(frame: &[Vec3; 3], d: Vec3) -> (f32, f32) {
    ((d.dot(frame[0]) + 1.0) * 0.5, (d.dot(frame[1]) + 1.0) * 0.5)
}
