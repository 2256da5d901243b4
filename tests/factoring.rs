//! Power iteration against an exact SVD (nalgebra), and the hard cases:
//! zero, constant, rank-1, rank-deficient and repeated-singular-value
//! matrices terminate without NaN and leave the right residual.

use lfm::encode::factor::{Factors, PowerOptions, power_iteration};
use nalgebra::DMatrix;

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        // Box–Muller.
        let (a, b) = (self.next().max(1e-300), self.next());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

fn factor(m: &DMatrix<f64>, k: usize) -> Factors {
    let (r, c) = m.shape();
    let mut a: Vec<f32> = (0..r)
        .flat_map(|i| (0..c).map(move |j| (i, j)))
        .map(|(i, j)| m[(i, j)] as f32)
        .collect();
    power_iteration(&mut a, r, c, k, &PowerOptions::default(), |_, _| false)
}

fn singular_values(m: &DMatrix<f64>) -> Vec<f64> {
    let mut s: Vec<f64> = m
        .clone()
        .svd(false, false)
        .singular_values
        .iter()
        .copied()
        .collect();
    s.sort_by(|a, b| b.total_cmp(a));
    s
}

/// A matrix with chosen singular values: U diag(s) Vᵀ with random orthonormal U, V.
fn with_spectrum(rows: usize, cols: usize, s: &[f64], rng: &mut Lcg) -> DMatrix<f64> {
    let g = |r, c, rng: &mut Lcg| DMatrix::from_fn(r, c, |_, _| rng.gauss());
    let u = g(rows, s.len(), rng).qr().q();
    let v = g(cols, s.len(), rng).qr().q();
    &u * DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(s)) * v.transpose()
}

fn check_against_svd(m: &DMatrix<f64>, k: usize) {
    let f = factor(m, k);
    let s = singular_values(m);
    let total: f64 = s.iter().map(|x| x * x).sum();
    assert!(
        (f.energy - total).abs() <= 1e-5 * total,
        "energy {} vs {}",
        f.energy,
        total
    );
    assert_eq!(f.sigma.len(), k);
    for i in 0..k {
        let rel = (f.sigma[i] - s[i]).abs() / s[i];
        assert!(
            rel < 1e-4,
            "σ{} = {} vs exact {} (rel {rel:e})",
            i + 1,
            f.sigma[i],
            s[i]
        );
        // Residual energy equals the discarded singular values' energy.
        let discarded: f64 = s[i + 1..].iter().map(|x| x * x).sum();
        assert!(
            (f.residual[i] - discarded).abs() <= 2e-5 * total,
            "after {} terms residual {} vs {}",
            i + 1,
            f.residual[i],
            discarded
        );
    }
    for t in f.surface.iter().chain(&f.view) {
        assert!(t.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn random_matrices_match_the_exact_svd() {
    let mut rng = Lcg(1);
    for (r, c) in [(40, 30), (17, 64), (64, 16)] {
        let m = DMatrix::from_fn(r, c, |_, _| rng.next());
        check_against_svd(&m, 4);
    }
}

#[test]
fn structured_matrices_match_the_exact_svd() {
    let mut rng = Lcg(7);
    // A light-field-like spectrum: one dominant average term, then a fast decay.
    let m = with_spectrum(60, 48, &[40.0, 6.0, 3.0, 1.5, 0.7, 0.3, 0.1], &mut rng);
    check_against_svd(&m, 5);
    // Slowly decaying, gaps of 10%.
    let s: Vec<f64> = (0..12).map(|i| 0.9f64.powi(i)).collect();
    check_against_svd(&with_spectrum(30, 30, &s, &mut rng), 4);
}

#[test]
fn zero_matrix_gives_no_terms() {
    let m = DMatrix::<f64>::zeros(12, 9);
    let f = factor(&m, 3);
    assert!(f.sigma.is_empty());
    assert_eq!(f.energy, 0.0);
}

#[test]
fn constant_and_rank_one_matrices_end_after_one_term() {
    let m = DMatrix::from_element(20, 15, 0.25);
    let f = factor(&m, 3);
    assert!((f.sigma[0] - 0.25 * (300f64).sqrt()).abs() < 1e-5);
    // Term 1 is the positive average: all entries of u and v positive.
    assert!(f.view[0].iter().all(|&x| x > 0.0) && f.surface[0].iter().all(|&x| x > 0.0));
    assert!(f.residual[0] < 1e-9 * f.energy, "{}", f.residual[0]);
    for s in &f.sigma[1..] {
        assert!(*s < 1e-5 * f.sigma[0], "spurious term {s}");
    }
    let mut rng = Lcg(3);
    let u = nalgebra::DVector::from_fn(25, |_, _| rng.next() - 0.3);
    let v = nalgebra::DVector::from_fn(10, |_, _| rng.next() + 0.1);
    let f = factor(&(&u * v.transpose()), 2);
    assert!((f.sigma[0] - u.norm() * v.norm()).abs() < 1e-5 * u.norm() * v.norm());
    assert!(f.residual[0] < 1e-9 * f.energy);
}

#[test]
fn rank_deficient_and_repeated_singular_values() {
    let mut rng = Lcg(11);
    // Rank 3 in a 30 × 20 matrix.
    let m = with_spectrum(30, 20, &[5.0, 2.0, 1.0], &mut rng);
    let f = factor(&m, 5);
    assert!((f.sigma[2] - 1.0).abs() < 1e-4);
    assert!(f.residual[2] < 1e-8 * f.energy);
    assert!(f.sigma.iter().skip(3).all(|&s| s < 1e-4), "{:?}", f.sigma);
    // σ = 2, 2, 1: power iteration lands anywhere in the repeated subspace,
    // but the values and the residual are right.
    let m = with_spectrum(25, 18, &[2.0, 2.0, 1.0], &mut rng);
    let f = factor(&m, 3);
    for (got, want) in f.sigma.iter().zip([2.0, 2.0, 1.0]) {
        assert!((got - want).abs() < 1e-4, "{:?}", f.sigma);
    }
    assert!((f.residual[1] - 1.0).abs() < 1e-4, "{:?}", f.residual);
}

#[test]
fn same_matrix_same_terms() {
    let mut rng = Lcg(5);
    let m = DMatrix::from_fn(20, 16, |_, _| rng.next());
    let (a, b) = (factor(&m, 3), factor(&m, 3));
    assert_eq!(a.surface, b.surface);
    assert_eq!(a.view, b.view);
}

#[test]
fn nmf_factors_are_non_negative_and_reduce_the_residual() {
    use lfm::encode::factor::nmf;
    let mut rng = Lcg(21);
    // A non-negative rank-3 matrix plus a little non-negative noise.
    let (r, c) = (30, 24);
    let u: Vec<[f64; 3]> = (0..r)
        .map(|_| [rng.next(), rng.next(), rng.next()])
        .collect();
    let v: Vec<[f64; 3]> = (0..c)
        .map(|_| [rng.next(), rng.next(), rng.next()])
        .collect();
    let m: Vec<f32> = (0..r * c)
        .map(|i| {
            (0..3).map(|t| u[i / c][t] * v[i % c][t]).sum::<f64>() as f32 + 0.01 * rng.next() as f32
        })
        .collect();
    let mut a = m.clone();
    let f = nmf(&mut a, r, c, 3, 9);
    assert_eq!(f.sigma.len(), 3);
    for t in f.surface.iter().chain(&f.view) {
        assert!(t.iter().all(|&x| x >= 0.0 && x.is_finite()));
    }
    // Terms come largest first and the residual shrinks with each.
    assert!(f.sigma.windows(2).all(|w| w[0] >= w[1]), "{:?}", f.sigma);
    assert!(f.residual.windows(2).all(|w| w[1] <= w[0] + 1e-9));
    // Three terms explain a rank-3 matrix to within its noise.
    assert!(
        f.residual[2] < 1e-3 * f.energy,
        "{} of {}",
        f.residual[2],
        f.energy
    );
    // No rank-3 factorisation beats the truncated SVD (Eckart–Young): a
    // check on the residual bookkeeping. (Multiplicative updates stop at the
    // iteration cap about 3× above it here: they converge slowly.)
    let svd = lfm::encode::factor::exact_svd(&mut m.clone(), r, c, 3).expect("converges");
    assert!(
        f.residual[2] >= svd.residual[2] * (1.0 - 1e-4),
        "nmf {} svd {}",
        f.residual[2],
        svd.residual[2]
    );
    // Zero and empty inputs.
    assert!(nmf(&mut [0.0; 12], 3, 4, 2, 1).sigma.is_empty());
    assert!(nmf(&mut [], 0, 0, 2, 1).sigma.is_empty());
}
