//! Shared view maps (a codebook per term and channel): after every element
//! is factored on its own, the view maps of term k in channel c are
//! clustered (spherical k-means) into a few codewords, each element's view
//! map becomes its codeword, and its surface map is refitted to that
//! codeword by least squares against the residual its earlier terms leave,
//! so a later term corrects what an earlier codeword missed (the paper's
//! and Chen et al.'s vector quantisation, with the refit done in each
//! element's low-rank factor space rather than on its full matrix).

use super::Result;
use super::rng::Lcg;
use rayon::prelude::*;
use std::borrow::Cow;
use std::ops::Range;

/// One element's factors in one channel: surface maps (σ included) and
/// unit view maps over the disc cells, more terms than are kept, so that
/// a refit sees the matrix beyond the kept terms too.
#[derive(Clone)]
pub(super) struct Basis {
    pub(super) surface: Vec<Vec<f32>>,
    pub(super) view: Vec<Vec<f32>>,
}

/// Where [`share_views`] reads every element's factors from, a piece of
/// elements at a time: held in memory (a whole encode), or set aside in a
/// file by a bounded one (`spill::SetAsideBases`), so that the codebook's
/// passes never hold every element's factors at once.
pub(super) trait BasisSource: Sync {
    /// How many elements.
    fn len(&self) -> usize;
    /// Elements per piece read.
    fn piece_len(&self) -> usize;
    /// Elements `range`'s factors.
    fn piece(&self, range: Range<usize>) -> Result<Cow<'_, [[Basis; 3]]>>;
}

impl BasisSource for Vec<[Basis; 3]> {
    fn len(&self) -> usize {
        Vec::len(self)
    }

    fn piece_len(&self) -> usize {
        Vec::len(self).max(1)
    }

    fn piece(&self, range: Range<usize>) -> Result<Cow<'_, [[Basis; 3]]>> {
        Ok(Cow::Borrowed(&self[range]))
    }
}

/// Runs `f` over the members (ascending element indices) of every piece
/// of `bases`, with each member's place in `members`, its index and its
/// factors, and returns the results in the members' order: the same
/// values however the pieces fall.
fn over_pieces<T: Send>(
    bases: &dyn BasisSource,
    members: &[usize],
    f: impl Fn(usize, usize, &[Basis; 3]) -> T + Sync,
) -> Result<Vec<T>> {
    let mut out = Vec::with_capacity(members.len());
    let step = bases.piece_len().max(1);
    let mut rest = members;
    let mut start = 0;
    while !rest.is_empty() {
        let end = (start + step).min(bases.len());
        let n = rest.partition_point(|&e| e < end);
        if n > 0 {
            let piece = bases.piece(start..end)?;
            let first = out.len();
            out.par_extend(
                rest[..n]
                    .par_iter()
                    .enumerate()
                    .map(|(i, &e)| f(first + i, e, &piece[e - start])),
            );
            rest = &rest[n..];
        }
        start = end;
        if start >= bases.len() {
            break;
        }
    }
    if !rest.is_empty() {
        return Err(super::EncodeError::Input(format!(
            "the codebook has factors for {} elements, not for element {}",
            bases.len(),
            rest[0]
        )));
    }
    Ok(out)
}

/// The shared view maps of one term and channel.
pub struct Codebook {
    /// Unit codewords over the disc cells.
    pub words: Vec<Vec<f32>>,
}

/// Per element: the refitted surface maps and the codeword index of each
/// kept term, per channel.
pub(super) struct Shared {
    pub(super) surface: Vec<Vec<f32>>,
    pub(super) word: Vec<u32>,
}

/// Eight interleaved partial sums: one running sum is a chain of dependent
/// adds, which held the codebook's k-means and refits (0.7 s of the demo's
/// encode); eight vectorise and overlap.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut part = [0f32; 8];
    for (x, y) in a.chunks_exact(8).zip(b.chunks_exact(8)) {
        for i in 0..8 {
            part[i] += x[i] * y[i];
        }
    }
    let tail: f32 = a[n / 8 * 8..]
        .iter()
        .zip(&b[n / 8 * 8..])
        .map(|(x, y)| x * y)
        .sum();
    super::factor::lanes_total(&part) + tail
}

fn normalise(v: &mut [f32]) -> bool {
    let n = dot(v, v).sqrt();
    if n > 0.0 && n.is_finite() {
        v.iter_mut().for_each(|x| *x /= n);
        true
    } else {
        false
    }
}

/// The residual R = Σ_j s_j v_jᵀ − Σ_{i<k} u_i c_iᵀ of one element, kept
/// as its factors.
struct LowRank<'a> {
    basis: &'a Basis,
    fitted: &'a [Vec<f32>],
    words: &'a [&'a [f32]],
}

impl LowRank<'_> {
    /// Rᵀ(R v) without forming R.
    fn normal(&self, v: &[f32]) -> Vec<f32> {
        self.transpose(&self.apply(v))
    }

    /// Rᵀ r.
    fn transpose(&self, r: &[f32]) -> Vec<f32> {
        let cols = self.basis.view.first().map_or(0, |v| v.len());
        let mut out = vec![0f32; cols];
        for (s, b) in self.basis.surface.iter().zip(&self.basis.view) {
            let w = dot(s, r);
            out.iter_mut().zip(b).for_each(|(o, x)| *o += w * x);
        }
        for (u, c) in self.fitted.iter().zip(self.words) {
            let w = dot(u, r);
            out.iter_mut().zip(*c).for_each(|(o, x)| *o -= w * x);
        }
        out
    }

    /// R c: the least-squares surface map for a unit view map c.
    fn apply(&self, c: &[f32]) -> Vec<f32> {
        let rows = self.basis.surface.first().map_or(0, |s| s.len());
        let mut out = vec![0f32; rows];
        for (s, b) in self.basis.surface.iter().zip(&self.basis.view) {
            let w = dot(b, c);
            out.iter_mut().zip(s).for_each(|(o, x)| *o += w * x);
        }
        for (u, w0) in self.fitted.iter().zip(self.words) {
            let w = dot(w0, c);
            out.iter_mut().zip(u).for_each(|(o, x)| *o -= w * x);
        }
        out
    }

    /// The residual's leading right singular vector, by power iteration
    /// from `start`.
    fn leading(&self, start: &[f32]) -> Vec<f32> {
        let mut v = start.to_vec();
        if !normalise(&mut v) {
            return v;
        }
        for _ in 0..30 {
            let mut w = self.normal(&v);
            if !normalise(&mut w) {
                break;
            }
            let moved = v
                .iter()
                .zip(&w)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            v = w;
            if moved < 1e-4 {
                break;
            }
        }
        v
    }
}

/// A uniform draw in [0, 1) from the encoder's one generator.
fn uniform(rng: &mut Lcg) -> f64 {
    rng.next_53() as f64 / (1u64 << 53) as f64
}

/// Spherical k-means of unit vectors: `size` unit codewords (k-means++
/// seeding from a fixed seed) and each vector's codeword.
fn cluster(
    vectors: &[Vec<f32>],
    size: usize,
    iterations: usize,
    seed: u64,
) -> (Vec<Vec<f32>>, Vec<u32>) {
    let n = vectors.len();
    let size = size.min(n).max(1);
    if n == 0 {
        return (Vec::new(), Vec::new());
    }
    let mut rng = Lcg(seed);
    let mut words: Vec<Vec<f32>> =
        vec![vectors[(uniform(&mut rng) * n as f64) as usize % n].clone()];
    // Distance to the nearest chosen word: 1 − cos.
    let mut near: Vec<f32> = vectors.iter().map(|v| 1.0 - dot(v, &words[0])).collect();
    while words.len() < size {
        let total: f64 = near.iter().map(|&d| d.max(0.0) as f64).sum();
        let pick = if total > 0.0 {
            let mut t = uniform(&mut rng) * total;
            let mut i = 0;
            while i + 1 < n {
                t -= near[i].max(0.0) as f64;
                if t <= 0.0 {
                    break;
                }
                i += 1;
            }
            i
        } else {
            break;
        };
        let w = vectors[pick].clone();
        near.iter_mut()
            .zip(vectors)
            .for_each(|(d, v)| *d = d.min(1.0 - dot(v, &w)));
        words.push(w);
    }
    let mut assign = vec![0u32; n];
    for _ in 0..iterations {
        assign = vectors
            .par_iter()
            .map(|v| {
                let mut best = (f32::NEG_INFINITY, 0u32);
                for (k, w) in words.iter().enumerate() {
                    let d = dot(v, w);
                    if d > best.0 {
                        best = (d, k as u32);
                    }
                }
                best.1
            })
            .collect();
        let dim = vectors[0].len();
        let mut sums = vec![vec![0f32; dim]; words.len()];
        for (v, &a) in vectors.iter().zip(&assign) {
            sums[a as usize]
                .iter_mut()
                .zip(v)
                .for_each(|(s, x)| *s += x);
        }
        for (w, mut s) in words.iter_mut().zip(sums) {
            // An empty cluster keeps its word.
            if normalise(&mut s) {
                *w = s;
            }
        }
    }
    (words, assign)
}

/// Marks a term whose view map is the element's own.
pub(super) const NOT_SHARED: u32 = u32::MAX;

/// Per term and channel the codebook; per element and channel the
/// refitted surface maps and codeword indices.
pub(super) type Sharing = (Vec<[Codebook; 3]>, Vec<[Shared; 3]>);

/// Shares the view maps of every (term, channel) among the elements:
/// `bases` gives element e's factors per channel (two passes over it per
/// shared term and channel), `keep[e][c]` its kept terms,
/// `sizes[c]` the codewords of channel c (0: not shared).
/// Returns per term and channel the codebook, and per element and channel
/// the refitted surface maps and codeword indices.
pub(super) fn share_views(
    bases: &dyn BasisSource,
    keep: &[[usize; 3]],
    sizes: [usize; 3],
    iterations: usize,
    seed: u64,
) -> Result<Sharing> {
    let terms = keep
        .iter()
        .flat_map(|k| k.iter())
        .copied()
        .max()
        .unwrap_or(0);
    let mut shared: Vec<[Shared; 3]> = (0..keep.len())
        .map(|_| {
            std::array::from_fn(|_| Shared {
                surface: Vec::new(),
                word: Vec::new(),
            })
        })
        .collect();
    let mut books: Vec<[Codebook; 3]> = Vec::with_capacity(terms);
    for k in 0..terms {
        let mut book: [Codebook; 3] = std::array::from_fn(|_| Codebook { words: Vec::new() });
        for c in 0..3 {
            let members: Vec<usize> = (0..keep.len()).filter(|&e| keep[e][c] > k).collect();
            let size = sizes[c];
            if size == 0 {
                // Not shared: every element keeps its own maps, which stay
                // where they are (callers give no factors for such a
                // channel), so nothing is read.
                for &e in &members {
                    shared[e][c].surface.push(Vec::new());
                    shared[e][c].word.push(NOT_SHARED);
                }
                continue;
            }
            // Each member's target: the leading view direction of what its
            // earlier (shared) terms left, signed to sum positive.
            let targets: Vec<Vec<f32>> = over_pieces(bases, &members, |_, e, b| {
                let b = &b[c];
                let s = &shared[e][c];
                let words = previous(&books, b, &s.word, c);
                let r = LowRank {
                    basis: b,
                    fitted: &s.surface,
                    words: &words,
                };
                let start = b.view.get(k).cloned().unwrap_or_default();
                let mut v = r.leading(&start);
                if v.iter().sum::<f32>() < 0.0 {
                    v.iter_mut().for_each(|x| *x = -*x);
                }
                v
            })?;
            let (words, assign) = cluster(&targets, size, iterations, seed ^ ((k * 3 + c) as u64));
            let fits: Vec<Vec<f32>> = over_pieces(bases, &members, |i, e, b| {
                let b = &b[c];
                let s = &shared[e][c];
                let prev = previous(&books, b, &s.word, c);
                LowRank {
                    basis: b,
                    fitted: &s.surface,
                    words: &prev,
                }
                .apply(&words[assign[i] as usize])
            })?;
            for ((&e, &a), u) in members.iter().zip(&assign).zip(fits) {
                shared[e][c].surface.push(u);
                shared[e][c].word.push(a);
            }
            book[c] = Codebook { words };
        }
        books.push(book);
    }
    Ok((books, shared))
}

/// The view maps of an element's earlier terms: codewords, or its own.
fn previous<'a>(
    books: &'a [[Codebook; 3]],
    b: &'a Basis,
    word: &[u32],
    c: usize,
) -> Vec<&'a [f32]> {
    word.iter()
        .enumerate()
        .map(|(i, &w)| {
            if w == NOT_SHARED {
                b.view[i].as_slice()
            } else {
                books[i][c].words[w as usize].as_slice()
            }
        })
        .collect()
}
