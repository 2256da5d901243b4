//! The exact truncated SVD: the reference the power iteration is measured against.

use super::Factors;
use super::kernels::energy;
use super::power::positive_view;

/// Why the exact SVD gave no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SvdError {
    /// The matrix holds a NaN or an infinity (Golub–Kahan would never converge on it).
    #[error("exact SVD: the {rows}×{cols} matrix holds a non-finite value")]
    NonFinite {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// The iteration cap was reached.
    #[error("exact SVD: the {rows}×{cols} matrix did not converge within {cap} QR sweeps")]
    NoConvergence {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// The cap.
        cap: usize,
    },
}

/// The exact SVD's iteration cap for an n = min(rows, cols) problem:
/// LAPACK's bidiagonal QR (dbdsqr) allows 6·n² sweeps, and real matrices
/// need about two per singular value; nalgebra's own default is no cap.
pub fn svd_iteration_cap(rows: usize, cols: usize) -> usize {
    let n = rows.min(cols).max(1);
    6 * n * n
}

/// The exact truncated SVD (nalgebra's Golub–Kahan, capped at
/// [`svd_iteration_cap`]), with the same output conventions as
/// [`power_iteration`]: the reference the power iteration is measured
/// against, and a `--factor svd` variant. Deflates `a` likewise.
pub fn exact_svd(
    a: &mut [f32],
    rows: usize,
    cols: usize,
    max_terms: usize,
) -> Result<Factors, SvdError> {
    let mut out = Factors {
        energy: energy(a),
        ..Default::default()
    };
    if rows == 0 || cols == 0 {
        return Ok(out);
    }
    if !out.energy.is_finite() {
        return Err(SvdError::NonFinite { rows, cols });
    }
    let started = std::time::Instant::now();
    let m = nalgebra::DMatrix::<f64>::from_row_iterator(rows, cols, a.iter().map(|&x| x as f64));
    let cap = svd_iteration_cap(rows, cols);
    let svd = m
        .try_svd(true, true, f64::EPSILON, cap)
        .ok_or(SvdError::NoConvergence { rows, cols, cap })?;
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Ok(out);
    };
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
    for &i in order.iter().take(max_terms) {
        let sigma = svd.singular_values[i];
        // The same stopping rule as power iteration: nothing left to take.
        if sigma.is_nan() || sigma <= 1e-12 * out.energy.sqrt().max(1e-300) {
            break;
        }
        let mut uu: Vec<f64> = u.column(i).iter().copied().collect();
        let mut vv: Vec<f64> = vt.row(i).iter().copied().collect();
        positive_view(&mut uu, &mut vv);
        let su: Vec<f32> = uu.iter().map(|&x| (x * sigma) as f32).collect();
        let vf: Vec<f32> = vv.iter().map(|&x| x as f32).collect();
        out.push_term(a, cols, (su, vf, sigma), 0, 0.0);
    }
    if let Some(s) = out.seconds.first_mut() {
        *s = started.elapsed().as_secs_f64();
    }
    Ok(out)
}
