//! Power iteration with deflation, the paper's factoring.

use super::Factors;
use super::kernels::{energy, mat_vec_t};
use crate::encode::rng::Lcg;

/// Power-iteration settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PowerOptions {
    /// Stop iterating a term when the view vector moves by less than
    /// √tolerance: σ, a Rayleigh quotient, is then right to about `tolerance`
    /// relatively (its error is quadratic in the vector's). A test on σ's own
    /// change would stop early when neighbouring σ are close and σ creeps.
    pub tolerance: f64,
    /// Iteration cap per term.
    pub max_iterations: u32,
    /// Seed of the starting vectors.
    pub seed: u64,
}

impl Default for PowerOptions {
    fn default() -> Self {
        // 1e-6 relative: σ to about six digits, far below 8-bit quantisation
        // (1/255 ≈ 4e-3); 300 iterations bound the rare nearly-repeated σ
        // pair, whose subspace is found even when the vector is not.
        PowerOptions {
            tolerance: 1e-6,
            max_iterations: 300,
            seed: 0x5eed_1f00,
        }
    }
}

/// Factors the row-major `rows × cols` matrix `a` (deflated in place) into at
/// most `max_terms` terms; `stop(k, residual)` ends early after term k. A term
/// with σ = 0 (the rest of the matrix is zero) ends the factorisation.
pub fn power_iteration(
    a: &mut [f32],
    rows: usize,
    cols: usize,
    max_terms: usize,
    opts: &PowerOptions,
    mut stop: impl FnMut(usize, f64) -> bool,
) -> Factors {
    debug_assert_eq!(a.len(), rows * cols);
    let mut out = Factors {
        energy: energy(a),
        ..Default::default()
    };
    if rows == 0 || cols == 0 {
        return out;
    }
    let mut rng = Lcg(opts.seed);
    let mut u = vec![0f64; rows];
    let mut v = vec![0f64; cols];
    let mut acc = vec![0f32; cols];
    for k in 0..max_terms {
        let started = std::time::Instant::now();
        // A fixed pseudo-random start: the same matrix always gives the same terms.
        for x in v.iter_mut() {
            *x = 0.5 + (rng.next_53() as f64 / (1u64 << 53) as f64);
        }
        normalise(&mut v);
        let mut sigma = 0.0;
        let mut iters = 0;
        let mut prev = v.clone();
        for it in 0..opts.max_iterations {
            iters = it + 1;
            // u = A v and Aᵀu in one pass over A (it is the loop's cost);
            // Aᵀu is scaled by 1/|u| after, not u before.
            mat_vec_t(a, cols, &v, &mut u, &mut acc);
            let nu = normalise(&mut u);
            if nu == 0.0 {
                sigma = 0.0;
                break;
            }
            for (o, &x) in v.iter_mut().zip(&acc) {
                *o = x as f64 / nu;
            }
            sigma = normalise(&mut v);
            let moved: f64 = v.iter().zip(&prev).map(|(a, b)| (a - b) * (a - b)).sum();
            if sigma == 0.0 || moved <= opts.tolerance {
                break;
            }
            prev.copy_from_slice(&v);
        }
        if !(sigma > 0.0 && sigma.is_finite()) {
            break;
        }
        positive_view(&mut u, &mut v);
        let su: Vec<f32> = u.iter().map(|&x| (x * sigma) as f32).collect();
        let vf: Vec<f32> = v.iter().map(|&x| x as f32).collect();
        let res = out.push_term(
            a,
            cols,
            (su, vf, sigma),
            iters,
            started.elapsed().as_secs_f64(),
        );
        if stop(k + 1, res) {
            break;
        }
    }
    out
}

pub(super) fn normalise(x: &mut [f64]) -> f64 {
    let n = x.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n > 0.0 && n.is_finite() {
        x.iter_mut().for_each(|v| *v /= n);
        n
    } else {
        x.iter_mut().for_each(|v| *v = 0.0);
        0.0
    }
}

/// Flips a singular pair so that the view vector sums positive: term 1 is
/// then the positive "average" term.
pub(super) fn positive_view(u: &mut [f64], v: &mut [f64]) {
    if v.iter().sum::<f64>() < 0.0 {
        u.iter_mut().for_each(|x| *x = -*x);
        v.iter_mut().for_each(|x| *x = -*x);
    }
}
