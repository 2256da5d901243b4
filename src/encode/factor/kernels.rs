//! The loops every factoring method runs, compiled also for AVX2 and chosen
//! at run time: the same operations in the same order, so the same bits.

/// Removes `su vfᵀ` from the row-major matrix `a` and returns the
/// residual's energy, in one pass (compiled also for AVX2, chosen at run
/// time: the same operations in the same order, so the same bits).
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub(super) fn deflate(a: &mut [f32], cols: usize, su: &[f32], vf: &[f32]) -> f64 {
    let mut sums = SumSquares::default();
    for (row, &ur) in a.chunks_mut(cols).zip(su) {
        remove_row(row, ur, vf);
        sums.add(row);
    }
    sums.total()
}

/// Removes `su vfᵀ` from the row-major matrix `a` (the error rows' replay
/// of terms the factoring found), the same operations as [`deflate`].
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub(crate) fn remove_term(a: &mut [f32], cols: usize, su: &[f32], vf: &[f32]) {
    for (row, &ur) in a.chunks_mut(cols).zip(su) {
        remove_row(row, ur, vf);
    }
}

#[inline(always)]
pub(super) fn remove_row(row: &mut [f32], ur: f32, vf: &[f32]) {
    for (x, &vc) in row.iter_mut().zip(vf) {
        *x -= ur * vc;
    }
}

/// Σx² in f64 over sixteen interleaved partial sums (four 256-bit
/// registers): one running sum is a chain of dependent adds, and with four
/// lanes that chain still held the deflation (half its time in `perf`).
/// Only the residual energies (the PSNR rule's stop and the report) use
/// these sums; the deflated matrix is the same either way.
#[derive(Default)]
pub(crate) struct SumSquares([f64; 16]);

impl SumSquares {
    #[inline(always)]
    pub(crate) fn add(&mut self, xs: &[f32]) {
        add_squares(&mut self.0, xs);
    }

    pub(crate) fn total(&self) -> f64 {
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

pub(super) fn energy(a: &[f32]) -> f64 {
    let mut s = SumSquares::default();
    s.add(a);
    s.total()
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
pub(super) fn mat_vec_t(a: &[f32], cols: usize, v: &[f64], u: &mut [f64], acc: &mut [f32]) {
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
pub(crate) fn lanes_total(p: &[f32; 8]) -> f32 {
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
