//! Non-negative matrix factorisation (Lee–Seung multiplicative updates).

use super::Factors;
use super::kernels::energy;
use crate::encode::rng::Lcg;

/// NMF iteration cap: multiplicative updates converge slowly; on the demo,
/// 50 iterations give 0.3 dB less approximation PSNR at K = 2 than 200, and
/// most elements still improve by more than the tolerance at 200.
pub const NMF_ITERATIONS: u32 = 200;
/// NMF stops when an iteration improves the residual by less than this share.
pub const NMF_TOLERANCE: f64 = 1e-5;

/// Σ aᵢbᵢ with eight partial sums, so that the compiler can use SIMD lanes
/// (a single running sum fixes the order of the additions and cannot).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Non-negative matrix factorisation by Lee and Seung's multiplicative
/// updates for the Frobenius norm: A ≈ W·H with W (rows × k), H (k × cols)
/// non-negative. Negative entries of `a` (there are none in a light field)
/// are clamped to zero first. Returns the terms with `surface` = W's columns
/// and `view` = H's rows, ordered by the energy of their product; `a` is left
/// holding the residual. Iterates at most [`NMF_ITERATIONS`] times, stopping
/// once an iteration improves the residual by less than [`NMF_TOLERANCE`].
///
/// Single precision with SIMD-friendly loops and a residual test every
/// iteration from products already at hand: 7× faster than the first f64
/// version at the same PSNR on the demo.
pub fn nmf(a: &mut [f32], rows: usize, cols: usize, k: usize, seed: u64) -> Factors {
    let mut out = Factors {
        energy: energy(a),
        ..Default::default()
    };
    if rows == 0 || cols == 0 || k == 0 || out.energy == 0.0 {
        return out;
    }
    let started = std::time::Instant::now();
    let am: Vec<f32> = a.iter().map(|&x| x.max(0.0)).collect();
    let norm_a: f64 = energy(&am);
    let mean = (am.iter().map(|&x| x as f64).sum::<f64>() / am.len() as f64) as f32;
    // Random start at the scale of the data (W·H ≈ mean(A) everywhere). An
    // SVD-based start (NNDSVDa) was tried: it converges to a worse local
    // minimum on light-field matrices (0.05 dB approximation PSNR at K = 2 on
    // the demo, for the same time).
    let mut rng = Lcg(seed);
    let mut next = || 0.5 + rng.next_53() as f32 / (1u64 << 53) as f32;
    let s = (mean / k as f32).sqrt().max(1e-12);
    let mut w: Vec<f32> = (0..rows * k).map(|_| s * next()).collect();
    let mut h: Vec<f32> = (0..k * cols).map(|_| s * next()).collect();
    const EPS: f32 = 1e-12;
    let mut prev = f64::INFINITY;
    let mut iterations = 0u32;
    let mut wta = vec![0f32; k * cols];
    let mut num = vec![0f32; rows * k];
    for _ in 0..NMF_ITERATIONS {
        iterations += 1;
        // H ← H ⊙ (WᵀA) ⊘ (WᵀW H)
        wta.iter_mut().for_each(|x| *x = 0.0);
        for (r, row) in am.chunks_exact(cols).enumerate() {
            for t in 0..k {
                let wr = w[r * k + t];
                for (o, &x) in wta[t * cols..(t + 1) * cols].iter_mut().zip(row) {
                    *o += wr * x;
                }
            }
        }
        let mut wtw = vec![0f64; k * k];
        for wr in w.chunks_exact(k) {
            for i in 0..k {
                for j in 0..k {
                    wtw[i * k + j] += wr[i] as f64 * wr[j] as f64;
                }
            }
        }
        for t in 0..k {
            for c in 0..cols {
                let den: f64 = (0..k)
                    .map(|j| wtw[t * k + j] * h[j * cols + c] as f64)
                    .sum();
                h[t * cols + c] *= wta[t * cols + c] / (den as f32 + EPS);
            }
        }
        // W ← W ⊙ (A Hᵀ) ⊘ (W H Hᵀ)
        let mut hht = vec![0f64; k * k];
        for i in 0..k {
            for j in 0..k {
                hht[i * k + j] =
                    dot(&h[i * cols..(i + 1) * cols], &h[j * cols..(j + 1) * cols]) as f64;
            }
        }
        for (r, row) in am.chunks_exact(cols).enumerate() {
            for t in 0..k {
                num[r * k + t] = dot(row, &h[t * cols..(t + 1) * cols]);
            }
        }
        // ‖A − WH‖² = ‖A‖² − 2⟨W, AHᵀ⟩ + ⟨WᵀW, HHᵀ⟩ from the products at
        // hand, for the current W and the new H: a test every iteration for
        // O(rows·k) instead of a pass over A.
        let cross: f64 = w.iter().zip(&num).map(|(&x, &y)| x as f64 * y as f64).sum();
        let gram: f64 = wtw.iter().zip(&hht).map(|(x, y)| x * y).sum();
        let e = (norm_a - 2.0 * cross + gram).max(0.0);
        for r in 0..rows {
            for t in 0..k {
                let den: f64 = (0..k).map(|j| w[r * k + j] as f64 * hht[j * k + t]).sum();
                w[r * k + t] *= num[r * k + t] / (den as f32 + EPS);
            }
        }
        if prev.is_finite() && (prev - e) <= NMF_TOLERANCE * prev {
            break;
        }
        prev = e;
    }
    let (w, h): (Vec<f64>, Vec<f64>) = (
        w.iter().map(|&x| x as f64).collect(),
        h.iter().map(|&x| x as f64).collect(),
    );
    // Order terms by the energy of their rank-1 products, largest first.
    let mut order: Vec<(f64, usize)> = (0..k)
        .map(|t| {
            let wn: f64 = (0..rows).map(|r| w[r * k + t].powi(2)).sum();
            let hn: f64 = (0..cols).map(|c| h[t * cols + c].powi(2)).sum();
            (wn * hn, t)
        })
        .collect();
    order.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    for (_, t) in order {
        let hn = (0..cols)
            .map(|c| h[t * cols + c].powi(2))
            .sum::<f64>()
            .sqrt();
        if hn.is_nan() || hn <= 0.0 {
            continue;
        }
        // Unit-length view maps, as power iteration gives, the scale in the surface map.
        let su: Vec<f32> = (0..rows).map(|r| (w[r * k + t] * hn) as f32).collect();
        let vf: Vec<f32> = (0..cols).map(|c| (h[t * cols + c] / hn) as f32).collect();
        let sigma = hn * (0..rows).map(|r| w[r * k + t].powi(2)).sum::<f64>().sqrt();
        out.push_term(a, cols, (su, vf, sigma), iterations, 0.0);
    }
    if let Some(s) = out.seconds.first_mut() {
        *s = started.elapsed().as_secs_f64();
    }
    out
}
