//! Factoring an element's matrix into terms u_k v_kᵀ (paper §3.2) by power
//! iteration with deflation (Camahort), no mean subtraction, so term 1 is the
//! positive "average" term.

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
    fn push_term(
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

/// Removes `su vfᵀ` from the row-major matrix `a` and returns the
/// residual's energy, in one pass (compiled also for AVX2, chosen at run
/// time: the same operations in the same order, so the same bits).
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn deflate(a: &mut [f32], cols: usize, su: &[f32], vf: &[f32]) -> f64 {
    let mut sums = SumSquares::default();
    for (row, &ur) in a.chunks_mut(cols).zip(su) {
        remove_row(row, ur, vf);
        sums.add(row);
    }
    sums.total()
}

/// Replaces the entries of the row-major `a` (`cols` wide) whose `observed`
/// weight is 0 with the best rank-one fit to the others (weight 1): `sweeps`
/// rounds of alternating least squares from the row means, masked by
/// multiplication so the loops vectorise. Returns whether any entry was
/// replaced.
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub(super) fn fill_unobserved(a: &mut [f32], cols: usize, observed: &[f32], sweeps: usize) -> bool {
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
pub(super) fn scale_columns(a: &mut [f32], cols: usize, scale: &[f32]) {
    for row in a.chunks_mut(cols) {
        for (x, &s) in row.iter_mut().zip(scale) {
            *x *= s;
        }
    }
}

/// Turns factors of a column-scaled matrix into factors of the matrix
/// itself: each view map's entry c divided by `scale[c]` (a column fitted
/// at a small weight gets the basis's least-squares match).
pub(super) fn unscale_views(f: &mut Factors, scale: &[f32]) {
    for v in f.view.iter_mut() {
        for (x, &s) in v.iter_mut().zip(scale) {
            *x /= s;
        }
    }
}

/// Removes `su vfᵀ` from the row-major matrix `a` (the error rows' replay
/// of terms the factoring found), the same operations as [`deflate`].
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub(super) fn remove_term(a: &mut [f32], cols: usize, su: &[f32], vf: &[f32]) {
    for (row, &ur) in a.chunks_mut(cols).zip(su) {
        remove_row(row, ur, vf);
    }
}

#[inline(always)]
fn remove_row(row: &mut [f32], ur: f32, vf: &[f32]) {
    for (x, &vc) in row.iter_mut().zip(vf) {
        *x -= ur * vc;
    }
}

/// Flips a singular pair so that the view vector sums positive: term 1 is
/// then the positive "average" term.
fn positive_view(u: &mut [f64], v: &mut [f64]) {
    if v.iter().sum::<f64>() < 0.0 {
        u.iter_mut().for_each(|x| *x = -*x);
        v.iter_mut().for_each(|x| *x = -*x);
    }
}

/// Knuth's MMIX linear congruential generator: fixed pseudo-random starts,
/// so that the same matrix always gives the same terms.
pub(super) struct Lcg(pub(super) u64);

impl Lcg {
    /// The next 53 high bits.
    pub(super) fn next_53(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 11
    }
}

/// Σx² in f64 over sixteen interleaved partial sums (four 256-bit
/// registers): one running sum is a chain of dependent adds, and with four
/// lanes that chain still held the deflation (half its time in `perf`).
/// Only the residual energies (the PSNR rule's stop and the report) use
/// these sums; the deflated matrix is the same either way.
#[derive(Default)]
pub(super) struct SumSquares([f64; 16]);

impl SumSquares {
    #[inline(always)]
    pub(super) fn add(&mut self, xs: &[f32]) {
        add_squares(&mut self.0, xs);
    }

    pub(super) fn total(&self) -> f64 {
        let mut s = self.0;
        let mut n = 16;
        while n > 1 {
            n /= 2;
            for i in 0..n {
                s[i] += s[i + n];
            }
        }
        s[0]
    }
}

/// [`SumSquares::add`], a function of its own (compiled also for AVX2):
/// inlined into the deflation, the compiler packed the lanes into
/// half-width registers with shuffles.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn add_squares(acc: &mut [f64; 16], xs: &[f32]) {
    let mut blocks = xs.chunks_exact(16);
    for q in &mut blocks {
        for i in 0..16 {
            acc[i] += (q[i] as f64) * (q[i] as f64);
        }
    }
    for (i, &x) in blocks.remainder().iter().enumerate() {
        acc[i] += (x as f64) * (x as f64);
    }
}

fn energy(a: &[f32]) -> f64 {
    let mut s = SumSquares::default();
    s.add(a);
    s.total()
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

fn normalise(x: &mut [f64]) -> f64 {
    let n = x.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n > 0.0 && n.is_finite() {
        x.iter_mut().for_each(|v| *v /= n);
        n
    } else {
        x.iter_mut().for_each(|v| *v = 0.0);
        0.0
    }
}

/// u = A v (row-major `a`, `cols` wide) and, in the same pass, acc = Aᵀu.
/// Compiled also for AVX2, chosen at run time, with the same operations in
/// the same order (no FMA), so the same bits: each row's dot product is
/// eight lanes of f32 partial sums ([`dot8`]) summed in f64 with the tail,
/// and each `acc` entry adds its rows' products in row order.
///
/// Rows go four at a time. Written a row at a time, the compiler vectorised
/// the eight lanes together with the f64 sum that follows them (half-width
/// registers, lane shuffles); with the dot products apart from their sums
/// each is one 256-bit register, the four rows' chains of dependent adds
/// are independent of each other, and `acc` is loaded and stored once per
/// four rows.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn mat_vec_t(a: &[f32], cols: usize, v: &[f64], u: &mut [f64], acc: &mut [f32]) {
    let vf: Vec<f32> = v.iter().map(|&x| x as f32).collect();
    acc.iter_mut().for_each(|x| *x = 0.0);
    if cols == 0 {
        return;
    }
    let mut quads = a.chunks_exact(4 * cols).zip(u.chunks_exact_mut(4));
    for (block, u4) in &mut quads {
        let (r0, rest) = block.split_at(cols);
        let (r1, rest) = rest.split_at(cols);
        let (r2, r3) = rest.split_at(cols);
        let parts = dot8x4([r0, r1, r2, r3], &vf);
        for (k, row) in [r0, r1, r2, r3].into_iter().enumerate() {
            u4[k] = lanes_sum(&parts[k]) + rows_tail(row, &vf);
        }
        let f = [u4[0] as f32, u4[1] as f32, u4[2] as f32, u4[3] as f32];
        for ((((o, &x0), &x1), &x2), &x3) in acc.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
            let mut s = *o;
            s += f[0] * x0;
            s += f[1] * x1;
            s += f[2] * x2;
            s += f[3] * x3;
            *o = s;
        }
    }
    let done = a.len() / (4 * cols) * 4;
    for (row, ur) in a[done * cols..].chunks_exact(cols).zip(&mut u[done..]) {
        *ur = lanes_sum(&dot8(row, &vf)) + rows_tail(row, &vf);
        let uf = *ur as f32;
        for (o, &x) in acc.iter_mut().zip(row) {
            *o += uf * x;
        }
    }
}

/// A row's dot product with `vf` as eight lanes of partial sums: lane i adds
/// the products of columns i, i + 8, … in order (the tail is left out).
#[inline(always)]
fn dot8(row: &[f32], vf: &[f32]) -> [f32; 8] {
    let mut part = [0f32; 8];
    for (x, y) in row.chunks_exact(8).zip(vf.chunks_exact(8)) {
        madd8(&mut part, x, y);
    }
    part
}

/// [`dot8`] of four rows in one loop: four independent chains of adds.
/// A function of its own (compiled also for AVX2): inlined into
/// [`mat_vec_t`], the compiler packed lanes across the rows again.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn dot8x4(r: [&[f32]; 4], vf: &[f32]) -> [[f32; 8]; 4] {
    let (mut p0, mut p1, mut p2, mut p3) = ([0f32; 8], [0f32; 8], [0f32; 8], [0f32; 8]);
    for ((((x0, x1), x2), x3), y) in r[0]
        .chunks_exact(8)
        .zip(r[1].chunks_exact(8))
        .zip(r[2].chunks_exact(8))
        .zip(r[3].chunks_exact(8))
        .zip(vf.chunks_exact(8))
    {
        madd8(&mut p0, x0, y);
        madd8(&mut p1, x1, y);
        madd8(&mut p2, x2, y);
        madd8(&mut p3, x3, y);
    }
    [p0, p1, p2, p3]
}

#[inline(always)]
fn madd8(p: &mut [f32; 8], x: &[f32], y: &[f32]) {
    for i in 0..8 {
        p[i] += x[i] * y[i];
    }
}

/// Eight f32 lanes summed pairwise, lane i with lane i + 4 first.
#[inline(always)]
pub(super) fn lanes_total(p: &[f32; 8]) -> f32 {
    ((p[0] + p[4]) + (p[1] + p[5])) + ((p[2] + p[6]) + (p[3] + p[7]))
}

/// The eight lanes in f64, in lane order.
#[inline(always)]
fn lanes_sum(part: &[f32; 8]) -> f64 {
    part.iter().map(|&x| x as f64).sum::<f64>()
}

fn rows_tail(row: &[f32], v: &[f32]) -> f64 {
    let n = row.len() / 8 * 8;
    row[n..]
        .iter()
        .zip(&v[n..])
        .map(|(&x, &y)| x as f64 * y as f64)
        .sum()
}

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

#[cfg(test)]
mod tests {
    #[test]
    fn the_four_row_kernel_gives_the_one_row_kernels_bits() {
        // Rows not a multiple of four and a column tail exercise every path;
        // the reference is the kernel's formula a row at a time, written out.
        for &(rows, cols) in &[(13usize, 29usize), (8, 16), (3, 7), (5, 8)] {
            let mut rng = Lcg(7);
            let mut next = || (rng.next_53() as f64 / (1u64 << 53) as f64) as f32 - 0.3;
            let a: Vec<f32> = (0..rows * cols).map(|_| next()).collect();
            let v: Vec<f64> = (0..cols).map(|_| next() as f64).collect();
            let (mut u, mut acc) = (vec![0f64; rows], vec![0f32; cols]);
            mat_vec_t(&a, cols, &v, &mut u, &mut acc);
            let vf: Vec<f32> = v.iter().map(|&x| x as f32).collect();
            let mut acc2 = vec![0f32; cols];
            for (r, row) in a.chunks_exact(cols).enumerate() {
                let mut part = [0f32; 8];
                for c in 0..cols / 8 * 8 {
                    part[c % 8] += row[c] * vf[c];
                }
                let mut ur = 0f64;
                for p in part {
                    ur += p as f64;
                }
                let mut tail = 0f64;
                for c in cols / 8 * 8..cols {
                    tail += row[c] as f64 * vf[c] as f64;
                }
                ur += tail;
                assert_eq!(u[r].to_bits(), ur.to_bits(), "{rows}x{cols}: u[{r}]");
                for c in 0..cols {
                    acc2[c] += ur as f32 * row[c];
                }
                // And A v itself to f32 rounding.
                let exact: f64 = row.iter().zip(&v).map(|(&x, &y)| x as f64 * y).sum();
                assert!((u[r] - exact).abs() < 1e-5, "{rows}x{cols}: row {r}");
            }
            let bits = |x: &[f32]| x.iter().map(|y| y.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&acc), bits(&acc2), "{rows}x{cols}: acc");
        }
    }

    use super::*;

    /// A rank-one matrix with a quarter of its entries hidden (overwritten
    /// with junk) gets them back from the observed ones; a fully observed
    /// matrix is left alone; a row with nothing observed becomes zero.
    #[test]
    fn unobserved_entries_get_the_observed_rank_one_fit() {
        let (rows, cols) = (7, 9);
        let u = [0.5f32, 1.0, 2.0, -1.0, 0.25, 3.0, 1.5];
        let v = [1.0f32, 0.8, 1.2, 0.5, 2.0, 1.1, 0.9, 1.4, 0.7];
        let truth: Vec<f32> = (0..rows * cols)
            .map(|i| u[i / cols] * v[i % cols])
            .collect();
        let observed: Vec<f32> = (0..rows * cols)
            .map(|i| if i % 4 == 1 { 0.0 } else { 1.0 })
            .collect();
        let hidden: Vec<f32> = truth
            .iter()
            .zip(&observed)
            .map(|(&t, &o)| if o > 0.0 { t } else { 9.0 })
            .collect();
        // Four sweeps (the encoder's) to 1 %, more to f32 rounding.
        for (sweeps, tol) in [(4, 1e-2), (40, 1e-4)] {
            let mut a = hidden.clone();
            assert!(fill_unobserved(&mut a, cols, &observed, sweeps));
            for (i, (&x, &t)) in a.iter().zip(&truth).enumerate() {
                let ok = (x - t).abs() < tol * t.abs().max(1.0);
                assert!(ok, "{sweeps} sweeps, entry {i}: {x} against {t}");
            }
        }
        let mut b = truth.clone();
        assert!(!fill_unobserved(&mut b, cols, &vec![1.0; rows * cols], 4));
        assert_eq!(b, truth);
        let mut c = truth.clone();
        let mut obs = vec![1.0; rows * cols];
        obs[..cols].iter_mut().for_each(|o| *o = 0.0);
        fill_unobserved(&mut c, cols, &obs, 4);
        assert!(c[..cols].iter().all(|&x| x == 0.0));
        assert_eq!(c[cols..], truth[cols..]);
    }

    /// Five "inside" columns hold one pattern, three "outside" columns a
    /// different, five times stronger one. Unweighted, one term fits the
    /// outside pattern and misses the inside (over half its energy left);
    /// with the outside columns at weight 0.01 it fits the inside to under
    /// 1 % (0.3 % here: what the light outside pull still bends), and each
    /// outside column's view entry is that column's least-squares match to
    /// the surface map.
    #[test]
    fn column_weights_choose_what_one_term_fits() {
        let (rows, cols) = (6, 8);
        let u1 = [1.0f32, 2.0, -1.0, 0.5, 3.0, -2.0];
        let u2 = [2.0f32, -1.0, 1.0, 3.0, -0.5, 1.0];
        let m: Vec<f32> = (0..rows * cols)
            .map(|i| {
                let (r, c) = (i / cols, i % cols);
                if c < 5 {
                    u1[r] * (1.0 + c as f32 * 0.25)
                } else {
                    5.0 * u2[r] * (c as f32 - 4.0)
                }
            })
            .collect();
        let inside_error = |f: &Factors| {
            let (s, v) = (&f.surface[0], &f.view[0]);
            let mut e = 0.0f64;
            let mut norm = 0.0f64;
            for r in 0..rows {
                for c in 0..5 {
                    let d = m[r * cols + c] - s[r] * v[c];
                    e += (d * d) as f64;
                    norm += (m[r * cols + c] * m[r * cols + c]) as f64;
                }
            }
            e / norm
        };
        let opts = PowerOptions::default();
        let plain = power_iteration(&mut m.clone(), rows, cols, 1, &opts, |_, _| false);
        assert!(inside_error(&plain) > 0.5, "{}", inside_error(&plain));

        let scale: Vec<f32> = (0..cols).map(|c| if c < 5 { 1.0 } else { 0.1 }).collect();
        let mut a = m.clone();
        scale_columns(&mut a, cols, &scale);
        let mut f = power_iteration(&mut a, rows, cols, 1, &opts, |_, _| false);
        unscale_views(&mut f, &scale);
        assert!(inside_error(&f) < 0.01, "{}", inside_error(&f));
        let s = &f.surface[0];
        let ss: f32 = s.iter().map(|x| x * x).sum();
        for c in 5..cols {
            let proj: f32 = (0..rows).map(|r| m[r * cols + c] * s[r]).sum::<f32>() / ss;
            assert!(
                (f.view[0][c] - proj).abs() < 1e-4 * proj.abs().max(1.0),
                "column {c}"
            );
        }
    }
}
