//! The factoring's unit tests: kernels against their formulas, the methods
//! against each other and against known matrices.

use super::kernels::mat_vec_t;
use super::*;
use crate::encode::rng::Lcg;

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
