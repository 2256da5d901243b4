//! One element at a time: its YCrCb matrices assembled from the samples,
//! factored, and the approximation error of every report row measured; and
//! the brightness classes of the paper's non-uniform rule.

use super::codebook::Basis;
use super::factor::{self, Factors, power_iteration};
use super::{
    BACK_SIDE_TERMS, ElementClass, EncodeError, Factoring, HIGHLIGHT_SHARE, Options, RawField,
    Result, RowError, TermsRule,
};
use crate::model::{
    Element, ElementMaps, Term, disc_cells, disc_sources, expand_disc, rgb_to_ycrcb, texel_count,
    ycrcb_to_rgb,
};
use std::time::Instant;

/// Alternating least-squares sweeps of the rank-one fit that fills the
/// entries no view observes (see `factor_element`): on the teapot one sweep
/// is 0.02 dB short of four, and 16 give the same as four.
const UNOBSERVED_SWEEPS: usize = 4;

/// One element's factoring: every term found per channel (surface maps
/// with σ, unit view maps over the disc cells; more than the model keeps
/// where a codebook's refit needs them), the PSNR rule's term count, the
/// error per report row, and the thread time it took.
pub(crate) struct FactoredElement {
    pub(super) factors: [Basis; 3],
    pub(super) psnr_terms: usize,
    pub(super) errors: Vec<RowError>,
    /// Thread seconds for the whole element (the error rows included).
    pub(super) seconds: f64,
    /// Thread seconds a model truncated at each row needs: assembly plus its terms.
    pub(super) row_seconds: Vec<f64>,
}

/// Assembles element `e`'s YCrCb (or RGB, for NMF) matrices from the
/// samples, factors them with the rule's terms, and measures the
/// approximation error of every report row.
pub(super) fn factor_element(
    e: usize,
    el: &Element,
    raw: &RawField,
    class: ElementClass,
    opts: &Options,
    row_k: &[usize],
) -> Result<FactoredElement> {
    let started = Instant::now();
    let kmax = row_k.iter().copied().max().unwrap_or(1);
    // Columns: the view map's disc cells, the ones an archive stores.
    let disc = disc_cells(opts.views.res);
    let n2 = disc.len();
    let rows = el.rows as usize;
    let mut mats = [
        vec![0f32; rows * n2],
        vec![0f32; rows * n2],
        vec![0f32; rows * n2],
    ];
    let mut valid = vec![false; rows * n2];
    // Each (triangle, camera) sample set decoded once to f32, and each cell's
    // blend resolved to those sets, so the inner loop runs over texels.
    for (slot, &t) in el.triangles.iter().enumerate() {
        let t = t as usize;
        let off = el.texel_offsets[slot] as usize;
        let list = &raw.samples[t];
        let texels = texel_count(raw_tps(raw, t, opts)) as usize;
        // Per sample set: colours zeroed where unusable and a 0/1 mask, so
        // the blend below is branch-free (adding w·0 leaves a sum as it is:
        // the same values as skipping those texels). Channels apart (one
        // array each), so every per-texel loop below vectorises.
        let decoded: Vec<Planes> = list
            .iter()
            .map(|s| {
                let mask: Vec<f32> = (0..texels).map(|i| s.usable(i) as u8 as f32).collect();
                let rgb = s.colour_f32();
                let channel = |ch: usize| -> Vec<f32> {
                    rgb.chunks_exact(3)
                        .zip(&mask)
                        .map(|(c, &m)| if m > 0.0 { c[ch] } else { 0.0 })
                        .collect()
                };
                Planes {
                    col: [channel(0), channel(1), channel(2)],
                    mask,
                }
            })
            .collect();
        let fallback = &raw.fallback[t];
        let fallback: [Vec<f32>; 3] =
            std::array::from_fn(|ch| fallback.iter().map(|c| c[ch]).collect());
        let weights: Vec<f32> = (0..texels).map(|i| raw.weight(e, t, i)).collect();
        let mut sums = Planes {
            col: std::array::from_fn(|_| vec![0f32; texels]),
            mask: vec![0f32; texels],
        };
        let mut out: [Vec<f32>; 3] = std::array::from_fn(|_| vec![0f32; texels]);
        let mut ok = vec![false; texels];
        let ycc = opts.factor.method != Factoring::Nmf;
        // The triangle's sample set per camera, looked up once per blend
        // entry (a search per entry was a third of the assembly's time).
        let cameras = list
            .iter()
            .map(|s| s.camera as usize + 1)
            .max()
            .unwrap_or(0);
        let mut set_of = vec![u32::MAX; cameras];
        for (k, smp) in list.iter().enumerate() {
            if let Some(slot) = set_of.get_mut(smp.camera as usize) {
                *slot = k as u32;
            }
        }
        for (c, &cell) in disc.iter().enumerate() {
            sums.col.iter_mut().for_each(|x| x.fill(0.0));
            sums.mask.fill(0.0);
            for &(cam, w) in &raw.blends[e][cell as usize] {
                let Some(set) = set_of
                    .get(cam as usize)
                    .and_then(|&k| decoded.get(k as usize))
                else {
                    continue;
                };
                blend_into(&mut sums, set, w);
            }
            resolve(&sums, &fallback, &weights, ycc, &mut out, &mut ok);
            // Column c of the element's rows off..off + texels.
            let rows = off * n2..(off + texels) * n2;
            for (m, o) in mats.iter_mut().zip(&out) {
                for (row, &y) in m[rows.clone()].chunks_exact_mut(n2).zip(o) {
                    row[c] = y;
                }
            }
            for (row, &y) in valid[rows].chunks_exact_mut(n2).zip(&ok) {
                row[c] = y;
            }
        }
    }
    // The report's approximation errors need the matrices as assembled.
    let originals = opts.factor.approximation_errors.then(|| mats.clone());
    // The fit weighs the cells outside the hull of the element's views by
    // `outside_weight`: they repeat the border views (the blend takes the
    // nearest hull point there), so at full weight the most grazing views
    // count many times over. Their view-map values stay the basis's best
    // match, so a lookup there still extends the border.
    let col_scale: Vec<f32> = raw.hull[e]
        .iter()
        .map(|&inside| {
            if inside {
                1.0
            } else {
                opts.factor.outside_weight.sqrt()
            }
        })
        .collect();
    // All cells alike (weight 1, or every cell on one side of the hull):
    // the plain fit.
    let hull = &raw.hull[e];
    let weighted =
        opts.factor.outside_weight != 1.0 && hull.contains(&true) && hull.contains(&false);
    if weighted {
        for m in mats.iter_mut() {
            factor::scale_columns(m, n2, &col_scale);
        }
    }
    // Entries no view observes (every view of a cell's blend misses the
    // texel) hold the texel's mean; as the fit's input they make the matrix
    // look view-independent there, and the terms spend rank reproducing that.
    // The best rank-one fit to the observed entries continues the texel's
    // view dependence instead. Luma only: filling the chroma matrices too
    // changed no image PSNR by 0.01 dB on the teapot. NMF's matrices are R,
    // G and B, alike, so all three.
    if opts.factor.fit_unobserved {
        let observed: Vec<f32> = valid.iter().map(|&ok| ok as u8 as f32).collect();
        let filled = if opts.factor.method == Factoring::Nmf {
            3
        } else {
            1
        };
        for m in mats.iter_mut().take(filled) {
            factor::fill_unobserved(m, n2, &observed, UNOBSERVED_SWEEPS);
        }
    }
    let assembly = started.elapsed().as_secs_f64();
    // Terms needed: the most any report row (or the rule) asks for.
    // A back side keeps its one term whatever the rule: factor no more.
    let back = class == ElementClass::BackSide;
    let need_y = match opts.terms.rule {
        _ if back => BACK_SIDE_TERMS,
        TermsRule::Uniform => kmax,
        TermsRule::Brightness => kmax + 1,
        TermsRule::Psnr(_) => opts.terms.max,
    };
    let target = match opts.terms.rule {
        TermsRule::Psnr(db) => Some(10f64.powf(-db / 10.0) * (rows * n2) as f64),
        _ => None,
    };
    let [my, mcr, mcb] = &mut mats;
    let run = |m: &mut [f32], k: usize, stop: &dyn Fn(f64) -> bool| -> Result<Factors> {
        Ok(match opts.factor.method {
            Factoring::Power => {
                power_iteration(m, rows, n2, k, &opts.factor.power, |_, res| stop(res))
            }
            Factoring::Nmf => factor::nmf(m, rows, n2, k, opts.factor.power.seed),
            Factoring::Svd => {
                let mut f = factor::exact_svd(m, rows, n2, k)
                    .map_err(|why| EncodeError::Input(format!("element {e}: {why}")))?;
                // The same early stop as power iteration's, applied afterwards.
                if let Some(i) = f.residual.iter().position(|&r| stop(r)) {
                    f.truncate(i + 1);
                }
                f
            }
        })
    };
    // A codebook's refit needs the matrix beyond the kept terms: two more
    // luma terms and one more chroma term hold most of what is left. Only
    // the channels that share need them (by default chroma alone).
    let sizes = opts.codebook_sizes();
    let extra_y = if sizes[0] > 0 { 2 } else { 0 };
    let extra_c = if sizes[1] > 0 || sizes[2] > 0 { 1 } else { 0 };
    let fy = run(my, need_y + extra_y, &|res| {
        target.is_some_and(|t| res <= t)
    })?;
    let psnr_terms = fy.sigma.len().max(1);
    let need_c = match (opts.factor.method, opts.terms.rule) {
        _ if back => BACK_SIDE_TERMS,
        (Factoring::Nmf, _) => need_y,
        (_, TermsRule::Psnr(_)) => psnr_terms.div_ceil(2),
        _ => need_y.div_ceil(2),
    };
    let fcr = run(mcr, need_c + extra_c, &|_| false)?;
    let fcb = run(mcb, need_c + extra_c, &|_| false)?;
    let mut factors = [fy, fcr, fcb];
    if weighted {
        for f in factors.iter_mut() {
            factor::unscale_views(f, &col_scale);
        }
    }
    let row_seconds: Vec<f64> = row_k
        .iter()
        .map(|&k| {
            let want = opts.terms_for(k, class, psnr_terms);
            assembly
                + (0..3)
                    .map(|ch| {
                        factors[ch]
                            .seconds
                            .iter()
                            .take(want[ch].max(1))
                            .sum::<f64>()
                    })
                    .sum::<f64>()
        })
        .collect();

    // Approximation error per report row, in linear RGB over valid entries
    // (zero where no report asks for them).
    let mut errors = vec![RowError::default(); row_k.len()];
    if let Some(resid) = originals {
        errors = approximation_errors(resid, &factors, &valid, row_k, class, psnr_terms, opts);
    }

    // Every term found, untruncated: which the model keeps depends on the
    // element's class, known only once every element is resampled.
    Ok(FactoredElement {
        factors: factors.map(|f| Basis {
            surface: f.surface,
            view: f.view,
        }),
        psnr_terms,
        errors,
        seconds: started.elapsed().as_secs_f64(),
        row_seconds,
    })
}

impl FactoredElement {
    /// The model's maps: the rule's terms for `class` at K = opts.terms.k,
    /// view maps expanded to the full grid as a reader expands them; and,
    /// for the channels that share view maps (`shared`), every term found,
    /// for the codebook's refit. The other channels' factors move into the
    /// maps, so an encode holds each term once.
    pub(super) fn into_maps(
        self,
        class: ElementClass,
        opts: &Options,
        shared: [bool; 3],
    ) -> (ElementMaps, [Basis; 3]) {
        let keep = opts.terms_for(opts.terms.k, class, self.psnr_terms);
        let sources = disc_sources(opts.views.res);
        let mut maps = ElementMaps::default();
        let mut kept: [Basis; 3] = std::array::from_fn(|_| Basis {
            surface: Vec::new(),
            view: Vec::new(),
        });
        for (ch, f) in self.factors.into_iter().enumerate() {
            maps.channels[ch] = f
                .surface
                .iter()
                .zip(&f.view)
                .take(keep[ch])
                .map(|(surface, view)| Term {
                    surface: if shared[ch] {
                        surface.clone()
                    } else {
                        Vec::new()
                    },
                    view: expand_disc(&sources, view),
                })
                .collect();
            if shared[ch] {
                kept[ch] = f;
            } else {
                for (t, s) in maps.channels[ch].iter_mut().zip(f.surface) {
                    t.surface = s;
                }
            }
        }
        (maps, kept)
    }
}

/// Per-texel colour planes and a weight plane: one sample set's masked
/// colours and 0/1 mask, or a cell's blended sums and total weight.
struct Planes {
    col: [Vec<f32>; 3],
    mask: Vec<f32>,
}

/// Adds one camera's masked colours, weighted by `w`, to a cell's sums
/// (AVX2 where the CPU has it: the same operations, so the same bits).
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn blend_into(sums: &mut Planes, set: &Planes, w: f32) {
    for (a, cv) in sums.col.iter_mut().zip(&set.col) {
        for (a, &x) in a.iter_mut().zip(cv) {
            *a += w * x;
        }
    }
    for (ws, &m) in sums.mask.iter_mut().zip(&set.mask) {
        *ws += w * m;
    }
}

/// A cell's value per texel: its blend (the sums over their weight) where
/// some view observes the texel, else the texel's fallback colour; times
/// the texel's partition weight; as YCrCb unless `ycc` is false (NMF's
/// RGB). `ok` says which texels were observed. Written without branches
/// so that it vectorises (both sides are computed, one kept: the same
/// values as choosing first).
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn resolve(
    sums: &Planes,
    fallback: &[Vec<f32>; 3],
    weights: &[f32],
    ycc: bool,
    out: &mut [Vec<f32>; 3],
    ok: &mut [bool],
) {
    let [o0, o1, o2] = out;
    let n = weights.len();
    let (s0, s1, s2, ws) = (
        &sums.col[0][..n],
        &sums.col[1][..n],
        &sums.col[2][..n],
        &sums.mask[..n],
    );
    let (f0, f1, f2) = (&fallback[0][..n], &fallback[1][..n], &fallback[2][..n]);
    let (o0, o1, o2, ok) = (&mut o0[..n], &mut o1[..n], &mut o2[..n], &mut ok[..n]);
    for i in 0..n {
        let seen = ws[i] > 1e-6;
        let pick = |s: f32, f: f32| if seen { s / ws[i] } else { f };
        let w = weights[i];
        let v = [
            pick(s0[i], f0[i]) * w,
            pick(s1[i], f1[i]) * w,
            pick(s2[i], f2[i]) * w,
        ];
        let v = if ycc { rgb_to_ycrcb(v) } else { v };
        o0[i] = v[0];
        o1[i] = v[1];
        o2[i] = v[2];
        ok[i] = seen;
    }
}

pub(super) fn raw_tps(raw: &RawField, t: usize, opts: &Options) -> u32 {
    opts.sample.size_classes[raw.triangle_class[t] as usize]
}

/// Splits elements by how far their mean Y lies from the median: the top
/// [`HIGHLIGHT_SHARE`] are highlight/shadow (+1), the bottom share least
/// deviating (−1). Elements no view sees (mean Y NaN) are left out of the
/// median and the ranking and stay normal: a 0 there would lie far from the
/// median and take highlight terms from elements that have a highlight.
pub(crate) fn classify(mean_y: &[f32]) -> Vec<ElementClass> {
    let mut ys: Vec<f32> = mean_y.iter().copied().filter(|y| y.is_finite()).collect();
    ys.sort_by(f32::total_cmp);
    let median = if ys.is_empty() { 0.0 } else { ys[ys.len() / 2] };
    let dev: Vec<f32> = mean_y.iter().map(|y| (y - median).abs()).collect();
    let mut order: Vec<usize> = (0..dev.len()).filter(|&e| dev[e].is_finite()).collect();
    order.sort_by(|&a, &b| dev[b].total_cmp(&dev[a]).then(a.cmp(&b)));
    let share = ((order.len() as f64) * HIGHLIGHT_SHARE).round() as usize;
    let mut class = vec![ElementClass::Normal; dev.len()];
    for &e in order.iter().take(share) {
        class[e] = ElementClass::HighlightOrShadow;
    }
    for &e in order.iter().rev().take(share) {
        if class[e] == ElementClass::Normal {
            class[e] = ElementClass::LeastDeviating;
        }
    }
    class
}

/// Approximation error per report row (K in `row_k`), in linear RGB over
/// the valid entries: the assembled matrices `resid` less each row's terms.
fn approximation_errors(
    mut resid: [Vec<f32>; 3],
    factors: &[Factors; 3],
    valid: &[bool],
    row_k: &[usize],
    class: ElementClass,
    psnr_terms: usize,
    opts: &Options,
) -> Vec<RowError> {
    let n2 = disc_cells(opts.views.res).len();
    let mut applied = [0usize; 3];
    let mut errors = Vec::with_capacity(row_k.len());
    for &k in row_k {
        let want = opts.terms_for(k, class, psnr_terms);
        for ch in 0..3 {
            let f = &factors[ch];
            while applied[ch] < want[ch].min(f.sigma.len()) {
                let (u, v) = (&f.surface[applied[ch]], &f.view[applied[ch]]);
                factor::remove_term(&mut resid[ch], n2, u, v);
                applied[ch] += 1;
            }
        }
        let [r0, r1, r2] = &resid;
        let nmf = opts.factor.method == Factoring::Nmf;
        // Zipped slices, not indices: no bounds checks in the hot loop; four
        // partial sums, each entry's by its index mod 4, so the f64 adds do
        // not wait on each other; invalid entries add zero.
        let mut part = [0f64; 4];
        for (i, (((&a, &b), &c), &ok)) in r0.iter().zip(r1).zip(r2).zip(valid).enumerate() {
            let r = [a, b, c];
            let rgb = if nmf { r } else { ycrcb_to_rgb(r) };
            let d2: f64 = rgb.iter().map(|&d| (d as f64) * (d as f64)).sum();
            part[i % 4] += if ok { d2 } else { 0.0 };
        }
        let sse = (part[0] + part[1]) + (part[2] + part[3]);
        let cnt = 3 * valid.iter().filter(|&&ok| ok).count() as u64;
        let mut r = RowError::default();
        if class == ElementClass::HighlightOrShadow {
            r.sse_highlight = sse;
            r.n_highlight = cnt;
        } else {
            r.sse_normal = sse;
            r.n_normal = cnt;
        }
        errors.push(r);
    }
    errors
}

#[cfg(test)]
mod tests {
    use super::classify;
    use crate::encode::ElementClass;

    #[test]
    pub(super) fn unseen_elements_are_not_ranked_as_highlights() {
        // Eight seen elements, one brighter (a highlight), and four that no
        // camera sees. Read as Y = 0, those four would lie farther from the
        // median than the highlight and take the top quarter.
        let mut y = vec![0.30, 0.31, 0.29, 0.32, 0.30, 0.28, 0.31, 0.45];
        y.extend([f32::NAN; 4]);
        let class = classify(&y);
        assert_eq!(
            class[7],
            ElementClass::HighlightOrShadow,
            "the highlight: {class:?}"
        );
        assert!(
            class[8..].iter().all(|&c| c == ElementClass::Normal),
            "unseen: {class:?}"
        );
        // A quarter of the eight seen elements: two highlights, two fewer.
        let count = |k| class.iter().filter(|&&c| c == k).count();
        assert_eq!(count(ElementClass::HighlightOrShadow), 2);
        assert_eq!(count(ElementClass::LeastDeviating), 2);
        // The old reading (unseen as 0) does rank them first: the test can fail.
        let zeros: Vec<f32> = y
            .iter()
            .map(|v| if v.is_nan() { 0.0 } else { *v })
            .collect();
        assert_ne!(classify(&zeros)[7], ElementClass::HighlightOrShadow);
    }
}
