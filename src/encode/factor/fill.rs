//! Preparing a matrix whose entries are not all observed or not all weighed
//! alike: the masked rank-one fill, and the column weights of the fit.

use super::Factors;
use super::kernels::lanes_total;

/// Replaces the entries of the row-major `a` (`cols` wide) whose `observed`
/// weight is 0 with the best rank-one fit to the others (weight 1): `sweeps`
/// rounds of alternating least squares from the row means, masked by
/// multiplication so the loops vectorise. Returns whether any entry was
/// replaced.
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub(crate) fn fill_unobserved(a: &mut [f32], cols: usize, observed: &[f32], sweeps: usize) -> bool {
    if cols == 0 || observed.iter().all(|&o| o > 0.0) {
        return false;
    }
    let rows = a.len() / cols;
    let row_dot = |r: usize, w: &[f32]| -> (f32, f32) {
        let (x, m) = (
            &a[r * cols..(r + 1) * cols],
            &observed[r * cols..(r + 1) * cols],
        );
        // Eight lanes each: a single running sum is a chain of dependent
        // adds (this pass was the fill's cost); lanes vectorise and overlap.
        let (mut num, mut den) = ([0f32; 8], [0f32; 8]);
        let n8 = x.len() / 8 * 8;
        for ((x, m), w) in x[..n8]
            .chunks_exact(8)
            .zip(m[..n8].chunks_exact(8))
            .zip(w[..n8].chunks_exact(8))
        {
            for i in 0..8 {
                num[i] += x[i] * m[i] * w[i];
                den[i] += m[i] * w[i] * w[i];
            }
        }
        for (i, ((&x, &m), &w)) in x[n8..].iter().zip(&m[n8..]).zip(&w[n8..]).enumerate() {
            num[i] += x * m * w;
            den[i] += m * w * w;
        }
        (lanes_total(&num), lanes_total(&den))
    };
    let ones = vec![1f32; cols];
    // Row means of the observed entries (v = 1).
    let mut u: Vec<f32> = (0..rows)
        .map(|r| {
            let (num, den) = row_dot(r, &ones);
            if den > 0.0 { num / den } else { 0.0 }
        })
        .collect();
    let mut v = ones.clone();
    for _ in 0..sweeps {
        let (mut num, mut den) = (vec![0f32; cols], vec![0f32; cols]);
        for (r, &ur) in u.iter().enumerate() {
            let (x, m) = (
                &a[r * cols..(r + 1) * cols],
                &observed[r * cols..(r + 1) * cols],
            );
            for (((n, d), &x), &m) in num.iter_mut().zip(den.iter_mut()).zip(x).zip(m) {
                *n += x * m * ur;
                *d += m * ur * ur;
            }
        }
        for ((vc, n), d) in v.iter_mut().zip(&num).zip(&den) {
            *vc = if *d > 0.0 { n / d } else { 0.0 };
        }
        for (r, ur) in u.iter_mut().enumerate() {
            let (num, den) = row_dot(r, &v);
            *ur = if den > 0.0 { num / den } else { 0.0 };
        }
    }
    for (r, &ur) in u.iter().enumerate() {
        let row = &mut a[r * cols..(r + 1) * cols];
        let m = &observed[r * cols..(r + 1) * cols];
        for ((x, &m), &vc) in row.iter_mut().zip(m).zip(&v) {
            if m == 0.0 {
                *x = ur * vc;
            }
        }
    }
    true
}

/// Multiplies column c of the row-major `a` (`cols` wide) by `scale[c]`:
/// fitting the scaled matrix weighs column c's squared error by scale[c]².
pub(crate) fn scale_columns(a: &mut [f32], cols: usize, scale: &[f32]) {
    for row in a.chunks_mut(cols) {
        for (x, &s) in row.iter_mut().zip(scale) {
            *x *= s;
        }
    }
}

/// Turns factors of a column-scaled matrix into factors of the matrix
/// itself: each view map's entry c divided by `scale[c]` (a column fitted
/// at a small weight gets the basis's least-squares match).
pub(crate) fn unscale_views(f: &mut Factors, scale: &[f32]) {
    for v in f.view.iter_mut() {
        for (x, &s) in v.iter_mut().zip(scale) {
            *x /= s;
        }
    }
}
