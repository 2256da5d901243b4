//! What a factoring finds: the terms, their σ, the residual after each.

use super::kernels::deflate;

/// The terms found, and the residual energy (sum of squares) after each.
#[derive(Debug, Clone, Default)]
pub struct Factors {
    /// Surface maps u_k·σ_k (length rows).
    pub surface: Vec<Vec<f32>>,
    /// View maps v_k, unit length (length cols).
    pub view: Vec<Vec<f32>>,
    /// σ_k.
    pub sigma: Vec<f64>,
    /// ‖A‖² before any term.
    pub energy: f64,
    /// ‖A − Σ_{i≤k} u_i v_iᵀ‖² after term k.
    pub residual: Vec<f64>,
    /// Iterations spent per term.
    pub iterations: Vec<u32>,
    /// Seconds of this thread's time spent finding each term. Methods that
    /// find all terms at once (SVD, NMF) put it all on the first.
    pub seconds: Vec<f64>,
}

impl Factors {
    /// Keeps the first `k` terms.
    pub fn truncate(&mut self, k: usize) {
        self.surface.truncate(k);
        self.view.truncate(k);
        self.sigma.truncate(k);
        self.residual.truncate(k);
        self.iterations.truncate(k);
        self.seconds.truncate(k);
    }
}

impl Factors {
    /// Records the term `su vfᵀ` (surface map with σ in it, unit view map),
    /// removes it from the row-major matrix `a` and returns the residual
    /// energy: the one deflation step every factoring method ends a term with.
    pub(super) fn push_term(
        &mut self,
        a: &mut [f32],
        cols: usize,
        (su, vf, sigma): (Vec<f32>, Vec<f32>, f64),
        iterations: u32,
        seconds: f64,
    ) -> f64 {
        let res = deflate(a, cols, &su, &vf);
        self.surface.push(su);
        self.view.push(vf);
        self.sigma.push(sigma);
        self.residual.push(res);
        self.iterations.push(iterations);
        self.seconds.push(seconds);
        res
    }
}
