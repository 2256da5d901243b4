//! Encoder settings: the options, the terms rules, the factorings, and the
//! constants whose reasons they state.

use super::factor::PowerOptions;
use super::visibility::SampleRule;
use super::{EncodeError, Result};
use crate::model::Partition;

/// How many terms each element gets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TermsRule {
    /// K terms for Y everywhere.
    Uniform,
    /// The paper's rule: more terms where the bi-triangle's average Y marks a
    /// highlight or a shadow (see [`HIGHLIGHT_SHARE`]), fewer where it is most
    /// ordinary, K on average.
    Brightness,
    /// Add terms until the Y residual meets this PSNR (dB), up to `max_terms`.
    Psnr(f64),
}

impl std::fmt::Display for TermsRule {
    /// The names `lfm encode --terms-rule` takes and the archive's notes record.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TermsRule::Uniform => f.write_str("uniform"),
            TermsRule::Brightness => f.write_str("brightness"),
            TermsRule::Psnr(db) => write!(f, "psnr={db}"),
        }
    }
}

impl std::str::FromStr for TermsRule {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "uniform" => Ok(TermsRule::Uniform),
            "brightness" => Ok(TermsRule::Brightness),
            _ => match s.strip_prefix("psnr=").map(str::parse::<f64>) {
                Some(Ok(db)) => Ok(TermsRule::Psnr(db)),
                _ => Err(format!("{s:?}: expected uniform, brightness or psnr=DB")),
            },
        }
    }
}

/// How a triangle's texels per side follow from its projected size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TexelRule {
    /// Its longest side in the photo that shows it largest, rounded up
    /// (sized for the closest view).
    Sharpest,
    /// The median over the photos that show it of its mean side, rounded:
    /// sized for the typical view, which is what the renders are compared
    /// against; the sharpest view alone oversizes triangles seen obliquely
    /// or from one close camera.
    Median,
}

/// How element matrices are factored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Factoring {
    /// Power iteration with deflation (the paper's choice, after Camahort).
    Power,
    /// The exact truncated SVD: the reference, much slower on large matrices.
    Svd,
    /// Non-negative matrix factorisation (Lee–Seung multiplicative updates)
    /// of the R, G and B matrices, uniform terms (as in the paper).
    Nmf,
}

/// The share of elements, by deviation of their mean Y from the median, that
/// count as highlight/shadow (and the same share, least deviating, that gets
/// a term fewer under the brightness rule). A quarter keeps the mean K exact
/// and matches the paper's two-group split in spirit: the groups are chosen
/// from the data's own brightness distribution, not a fixed level.
pub const HIGHLIGHT_SHARE: f64 = 0.25;

/// Terms of a back side's element. A back side is seen from few photos,
/// each through whatever gap shows it, so its view dependence is sampled
/// too sparsely for more terms to fit anything but noise: on the teapot,
/// one term gives 29.22 dB at K = 3 where two give 29.21 and three 29.23,
/// for 0.6 MB (19 %) fewer bytes.
pub const BACK_SIDE_TERMS: usize = 1;

/// Encoder settings, one group per stage; `Default` gives the values
/// `docs/encoder.md` states.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Options {
    /// Edge (paper) or vertex (Chen et al.) partition.
    pub partition: Partition,
    /// Visibility and surface resampling ([`super::sample`]); the samples
    /// carry these, so an encode can reuse them.
    pub sample: SampleOptions,
    /// View resampling: the view grid and which views an element keeps.
    pub views: ViewOptions,
    /// How element matrices are factored.
    pub factor: FactorOptions,
    /// How many terms each element gets.
    pub terms: TermOptions,
    /// The surface maps fitted through the renderer to the photos.
    pub refit: RefitOptions,
    /// What the archive stores: shared view maps, the coarse level, the
    /// quantisation step.
    pub store: StoreOptions,
    /// Progress bars on stderr.
    pub progress: bool,
}

/// Visibility and surface resampling: which photo samples count, and how
/// many texels a triangle gets.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleOptions {
    /// K above this: a view is kept for the triangle at all, part-visible
    /// up to `ViewOptions::k_full` (paper: 0.3; default 0.1).
    pub k_part: f32,
    /// Texels per pixel of a triangle's projected size, as `texel_rule` measures it.
    pub texel_density: f32,
    /// Which projected size of a triangle sets its texels per side.
    pub texel_rule: TexelRule,
    /// Available texels-per-side classes, increasing.
    pub size_classes: Vec<u32>,
    /// Which photo samples of a texel are valid.
    pub rule: SampleRule,
    /// Fill a view's invalid texels from the views valid there (see
    /// `encode::sample`), rather than leaving them out of its cells' blends.
    pub fill: bool,
    /// Give the triangles that photos see from behind a back side of their
    /// own (see `encode::sides`), instead of showing their front's light
    /// field from behind.
    pub two_sided: bool,
    /// Estimate each training photo's exposure and white balance from where
    /// the photos overlap, and divide it out of its samples (see
    /// `encode::exposure`).
    pub exposure: bool,
    /// Refine each training camera's pose so that the mesh's outline lies
    /// on its photo's mask (see `encode::poses`).
    pub refine_poses: bool,
    /// Fit an approximate mesh to the photos' masks before anything else
    /// (see `encode::mesh_fit`); a mesh that already lies on them is kept.
    pub fit_mesh: bool,
}

impl Default for SampleOptions {
    fn default() -> Self {
        SampleOptions {
            k_part: 0.1,
            // A texel every 1.5 pixels of the typical view: the photo is
            // sampled bilinearly and the render interpolates texels again,
            // so detail finer than that is already gone (measured: doubling
            // the density gains < 0.05 dB for 1.6x the bytes).
            texel_density: 1.0 / 1.5,
            texel_rule: TexelRule::Median,
            // Every size from 2 to 16: rounding up to powers of two stores up
            // to 4x the texels a triangle needs. Not 1: its only texel sits
            // on an edge's midpoint, shared with the neighbour, and makes K
            // all or nothing. Past 16 a triangle is big enough in the photos
            // for the bilinear taps to stay smooth.
            size_classes: (2..=16).collect(),
            rule: SampleRule::Coverage,
            fill: false,
            two_sided: true,
            // Both remedies cost at most 0.03 dB where nothing is wrong
            // (teapot, teapottex, the demo) and recover nearly all of a
            // 15 % exposure spread or a pixel's pose error (docs/captures.md).
            exposure: true,
            refine_poses: true,
            fit_mesh: true,
        }
    }
}

/// View resampling.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewOptions {
    /// K above this: full-visible (paper: 0.9; default 0.3: with the
    /// coverage rule a view's valid texels are measurements wherever the
    /// rest of the triangle is hidden, and the views that see a triangle
    /// only in part are the grazing ones, which hold the view-dependent
    /// colour near silhouettes that test views show; measured +0.2 dB).
    pub k_full: f32,
    /// View maps are `res × res`. 20: 16 beat 8 by about 1.5 dB on glossy
    /// data, and 20 beats 16 by 0.2 dB at K = 4 on the teapot, teapottex
    /// and the demo alike (the grid then resolves the Delaunay blend of
    /// cameras some 14° apart more finely); with the quantisation floor a
    /// cell costs less, and 24 adds ≤ 0.02 dB on the teapots for 15 % more
    /// bytes and a fifth more factoring time.
    pub res: u32,
    /// Eq. 5 threshold: a part-visible view whose valid texels the current
    /// views mispredict by more than this mean absolute linear difference is
    /// added. 0.02 is about five 8-bit levels in mid-tones: above photo noise
    /// and quantisation, below the change a highlight makes.
    pub part_threshold: f32,
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions {
            k_full: 0.3,
            res: 20,
            part_threshold: 0.02,
        }
    }
}

/// Factoring element matrices.
#[derive(Debug, Clone, PartialEq)]
pub struct FactorOptions {
    /// Power iteration, the exact SVD, or NMF.
    pub method: Factoring,
    /// Power iteration.
    pub power: PowerOptions,
    /// Weight in the fit of the view cells outside the hull of an element's
    /// views, against 1 for the cells inside (see `encode::element`): those
    /// cells only repeat the border views, so at full weight the fit spends
    /// its terms on copies of the most grazing views. 1 weighs every cell
    /// alike.
    pub outside_weight: f32,
    /// Give the luma entries that no view observes (a view cell whose views
    /// all miss a texel) the best rank-one fit to the observed entries before
    /// factoring, instead of the texel's mean.
    pub fit_unobserved: bool,
    /// Measure the approximation error per report row (the report's
    /// approximation PSNR). Off, `EncodeReport::row_error` stays zero and
    /// the encode skips a pass over every matrix per row (the demo: 1.6 s
    /// of 10 s); `lfm encode` turns it off unless `--report` asks.
    pub approximation_errors: bool,
}

impl Default for FactorOptions {
    fn default() -> Self {
        FactorOptions {
            method: Factoring::Power,
            power: PowerOptions::default(),
            // Small enough that the result is within 0.01 dB of leaving the
            // cells out of the fit (1e-4 gives the same on the teapot), large
            // enough to keep their view-map values the fitted basis's best
            // match without dividing by a vanishing scale.
            outside_weight: 0.01,
            fit_unobserved: true,
            approximation_errors: true,
        }
    }
}

/// Terms per element.
#[derive(Debug, Clone, PartialEq)]
pub struct TermOptions {
    /// K: uniform terms, or the mean under the brightness rule; also the
    /// largest K the report shows.
    pub k: usize,
    /// How K varies per element.
    pub rule: TermsRule,
    /// Cap for the PSNR rule.
    pub max: usize,
}

impl Default for TermOptions {
    fn default() -> Self {
        TermOptions {
            k: 4,
            rule: TermsRule::Uniform,
            max: 8,
        }
    }
}

/// Fitting the surface maps through the renderer (see `encode::refit`).
#[derive(Debug, Clone, PartialEq)]
pub struct RefitOptions {
    /// Conjugate-gradient iterations per term (0: the factored maps as they are).
    pub iterations: usize,
    /// The pull toward the factored maps, in units of the median texel's
    /// photo evidence (see `encode::refit`).
    pub ridge: f32,
}

impl Default for RefitOptions {
    fn default() -> Self {
        RefitOptions {
            iterations: 0,
            // Of 1 and 10 on the teapot, 10 generalised (1 lost 0.3 dB on
            // the test views where 10 gained 0.08).
            ridge: 10.0,
        }
    }
}

impl TermOptions {
    /// K terms under the default rule and cap.
    pub fn with_k(k: usize) -> TermOptions {
        TermOptions {
            k,
            ..Default::default()
        }
    }
}

/// What the archive stores beyond the factored maps, and at what precision.
#[derive(Debug, Clone, PartialEq)]
pub struct StoreOptions {
    /// Store the coarse level (a colour per vertex, shown before term 1).
    pub coarse: bool,
    /// Codewords per term of the shared luma view maps (0: every element
    /// keeps its own; see `encode::codebook`).
    pub luma_codebook: usize,
    /// Codewords per term and chroma channel of the shared chroma view maps
    /// (0: every element keeps its own). 16 by default: a dielectric's
    /// chroma changes with the view only where a white highlight
    /// desaturates it, so its view maps take few shapes (measured: 16, 64
    /// and 256 codewords within 0.02 dB on the teapot, the demo within
    /// 0.04 dB of unshared at 76 % of the bytes).
    pub chroma_codebook: usize,
    /// The coarsest step the archive's 8-bit maps may take, in levels of
    /// the 8-bit display it makes in the image (see `archive::quantise`;
    /// 0: every map at its range / 255). The budget
    /// is for all the roundings that meet at a pixel together: at 2 levels
    /// their noise has an RMS of 0.58 levels (53 dB alone), which costs
    /// 0.02 dB at 29 dB, predicted and measured (teapot K = 4); 1 level
    /// costs 16 % more bytes for 0.01 dB back, 3 levels saves 10 % for
    /// 0.02 dB more.
    pub quant_step: f32,
}

impl Default for StoreOptions {
    fn default() -> Self {
        StoreOptions {
            coarse: true,
            luma_codebook: 0,
            chroma_codebook: 16,
            quant_step: 2.0,
        }
    }
}

impl StoreOptions {
    /// The writer's quantum: `quant_step` in sRGB units.
    pub fn quantum(&self) -> f32 {
        self.quant_step / 255.0
    }
}

impl Options {
    /// The writer's quantum: `store.quant_step` in sRGB units.
    pub fn quantum(&self) -> f32 {
        self.store.quantum()
    }

    /// Codewords per channel (Y, Cr, Cb); none under NMF, whose RGB terms
    /// are not ordered and are not refitted.
    pub(super) fn codebook_sizes(&self) -> [usize; 3] {
        if self.factor.method == Factoring::Nmf {
            return [0; 3];
        }
        let s = &self.store;
        [s.luma_codebook, s.chroma_codebook, s.chroma_codebook]
    }

    pub(super) fn check(&self) -> Result<()> {
        let bad = |m: &str| Err(EncodeError::Options(m.to_string()));
        let (sample, views, terms) = (&self.sample, &self.views, &self.terms);
        if !(0.0..1.0).contains(&sample.k_part) || !(sample.k_part..=1.0).contains(&views.k_full) {
            return bad("visibility thresholds need 0 <= k_part < 1 and k_part <= k_full <= 1");
        }
        if !(self.store.quant_step.is_finite() && self.store.quant_step >= 0.0) {
            return bad("the quantisation step must be a finite number of levels >= 0");
        }
        if !(2..=128).contains(&views.res) {
            return bad("view resolution must be in 2..=128");
        }
        if terms.k == 0 || terms.k > 64 || terms.max == 0 || terms.max > 64 {
            return bad("terms must be in 1..=64");
        }
        if sample.size_classes.is_empty()
            || sample.size_classes.windows(2).any(|w| w[0] >= w[1])
            || sample.size_classes[0] == 0
        {
            return bad("size classes must be positive and increasing");
        }
        if !(sample.texel_density > 0.0 && sample.texel_density.is_finite()) {
            return bad("texel density must be positive");
        }
        if !(self.factor.outside_weight > 0.0 && self.factor.outside_weight <= 1.0) {
            return bad("the outside-hull weight must be in (0, 1]");
        }
        if self.factor.method == Factoring::Nmf && terms.rule != TermsRule::Uniform {
            return bad("NMF takes uniform terms (its factors are not ordered by energy)");
        }
        if let TermsRule::Psnr(db) = terms.rule {
            if !(db.is_finite() && db > 0.0) {
                return bad("the PSNR target must be a positive number of dB");
            }
        }
        Ok(())
    }

    /// Terms [Y, Cr, Cb] for an element of `class` under the terms rule with mean `k`.
    pub fn terms_for(&self, k: usize, class: ElementClass, psnr_terms: usize) -> [usize; 3] {
        if class == ElementClass::BackSide {
            let y = k.clamp(1, BACK_SIDE_TERMS);
            return [y; 3];
        }
        let y = match self.terms.rule {
            TermsRule::Uniform => k,
            TermsRule::Brightness => match class {
                ElementClass::HighlightOrShadow => k + 1,
                ElementClass::LeastDeviating => k.saturating_sub(1).max(1),
                ElementClass::Normal | ElementClass::BackSide => k,
            },
            TermsRule::Psnr(_) => psnr_terms,
        };
        // NMF factors R, G and B alike; YCrCb chroma gets half the terms.
        if self.factor.method == Factoring::Nmf {
            return [y, y, y];
        }
        let c = y.div_ceil(2);
        [y, c, c]
    }
}

/// Where an element's mean Y lies among all elements' (the paper's
/// brightness split, see [`HIGHLIGHT_SHARE`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementClass {
    /// Among the share farthest from the median: a highlight or a shadow,
    /// a term more under the brightness rule.
    HighlightOrShadow,
    /// Neither (also every element that no view sees).
    Normal,
    /// The back side of an open surface (see `encode::sides`): at most
    /// [`BACK_SIDE_TERMS`] terms, under every rule.
    BackSide,
    /// Among the share nearest the median: a term fewer under the brightness rule.
    LeastDeviating,
}

/// Below this share of the surface seen, `lfm encode` warns: a capture
/// around an object misses little more than its underside, so seeing less
/// than half of it points at wrong masks or a misregistered mesh.
pub const SEEN_SHARE_WARNING: f64 = 0.5;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn back_sides_get_one_term_under_every_rule() {
        for rule in [
            TermsRule::Uniform,
            TermsRule::Brightness,
            TermsRule::Psnr(40.0),
        ] {
            let o = Options {
                terms: TermOptions {
                    rule,
                    ..Default::default()
                },
                ..Default::default()
            };
            assert_eq!(o.terms_for(4, ElementClass::BackSide, 6), [1, 1, 1]);
            assert!(o.terms_for(4, ElementClass::Normal, 6)[0] > 1);
        }
    }
}
