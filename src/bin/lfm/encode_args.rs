//! `lfm encode`'s options, one flag per library setting, each defaulting to
//! [`lfm::encode::Options::default`] so the two cannot drift apart.

use clap::Args;
use lfm::encode::{Factoring, Options, TermsRule, TexelRule, visibility::SampleRule};
use lfm::model::Partition;

/// The library's defaults, which every flag's default is taken from (the
/// unfilled booleans are off by default, as are the library's).
fn defaults() -> Options {
    Options::default()
}

#[derive(Args, Clone)]
pub(crate) struct EncodeOptions {
    /// K: terms for luma (chroma gets ceil(K/2)); the mean K under --terms-rule brightness.
    #[arg(long, default_value_t = defaults().terms.k)]
    pub(crate) terms: usize,
    /// uniform, brightness (the paper's rule) or psnr=DB (stop when the luma residual meets DB).
    #[arg(long, default_value_t = defaults().terms.rule)]
    pub(crate) terms_rule: TermsRule,
    /// How the light field is split.
    #[arg(long, value_enum, default_value_t = defaults().partition.into())]
    partition: PartitionArg,
    /// View maps are N x N.
    #[arg(long, default_value_t = defaults().views.res)]
    view_res: u32,
    /// Full-visible threshold on K (visible / projected area).
    #[arg(long, default_value_t = defaults().views.k_full)]
    k_full: f32,
    /// Part-visible threshold on K.
    #[arg(long, default_value_t = defaults().sample.k_part)]
    k_part: f32,
    /// Eq. 5 threshold (mean absolute linear error) for adding a part-visible view.
    #[arg(long, default_value_t = defaults().views.part_threshold)]
    part_threshold: f32,
    /// Texels per pixel of a triangle's projected size as --texel-rule measures it
    /// (the default: a texel every 1.5 pixels).
    #[arg(long, default_value_t = defaults().sample.texel_density)]
    texel_density: f32,
    /// How element matrices are factored.
    #[arg(long, value_enum, default_value_t = defaults().factor.method.into())]
    factor: FactorArg,
    /// Which photo samples of a texel are valid.
    #[arg(long, value_enum, default_value_t = defaults().sample.rule.into())]
    sampling: SamplingArg,
    /// Fill a view's invalid texels from the views valid there (per texel, by
    /// Delaunay interpolation) instead of leaving them out of its cells' blends.
    #[arg(long)]
    fill: bool,
    /// Weight in the factoring's fit of the view cells outside the hull of an
    /// element's views (they repeat its border views), against 1 inside; 1 weighs
    /// all cells alike
    #[arg(long, default_value_t = defaults().factor.outside_weight)]
    outside_weight: f32,
    /// Start the factoring with the entries no view observes at the texel's mean
    /// instead of the best rank-one fit to the observed ones
    #[arg(long)]
    mean_unobserved: bool,
    /// Leave open surfaces one-sided: no back side for the triangles that photos
    /// see from behind (they show their front's light field from behind).
    #[arg(long)]
    one_sided: bool,
    /// Take the photos' exposure as it is: no per-photo gain and white balance
    /// estimated where the photos overlap and divided out.
    #[arg(long)]
    no_exposure: bool,
    /// Take the training poses as they are: no refinement of each camera against
    /// its photo's alpha mask.
    #[arg(long)]
    no_refine_poses: bool,
    /// Take the mesh as it is: no fitting of an approximate mesh (one whose
    /// outline lies off the photos' masks) to the masks.
    #[arg(long)]
    no_fit_mesh: bool,
    /// Which projected size sets a triangle's texels: sharpest (longest side in the
    /// closest view, rounded up) or median (mean side in the median view, rounded).
    #[arg(long, value_enum, default_value_t = defaults().sample.texel_rule.into())]
    texel_rule: TexelRuleArg,
    /// Share luma view maps among elements: codewords per term (0: each element its own).
    #[arg(long, default_value_t = defaults().store.luma_codebook)]
    luma_codebook: usize,
    /// Share chroma view maps among elements: codewords per term and channel (0: each its own).
    #[arg(long, default_value_t = defaults().store.chroma_codebook)]
    chroma_codebook: usize,
    /// The coarsest quantisation step of a map, as the error it makes in the displayed
    /// image, all of a pixel's maps together, in 8-bit levels (0: every map at its
    /// range / 255).
    #[arg(long, default_value_t = defaults().store.quant_step)]
    quant_step: f32,
    /// Fit the surface maps through the renderer to the training photos:
    /// conjugate-gradient iterations per term (0: the factored maps as they are).
    #[arg(long, default_value_t = defaults().refit.iterations)]
    refit: usize,
    /// The fit's pull toward the factored maps, in units of the median texel's evidence.
    #[arg(long, default_value_t = defaults().refit.ridge)]
    refit_ridge: f32,
    /// Texels per side of each size class, increasing (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = defaults().sample.size_classes)]
    size_classes: Vec<u32>,
}

/// The flag's names for the library's enums, both ways.
macro_rules! arg_enum {
    ($arg:ident, $lib:ty, $($(#[$doc:meta])* $v:ident),+) => {
        #[derive(Clone, Copy, clap::ValueEnum)]
        pub(crate) enum $arg {
            $($(#[$doc])* $v),+
        }
        impl From<$lib> for $arg {
            fn from(x: $lib) -> Self {
                match x {
                    $(<$lib>::$v => $arg::$v),+
                }
            }
        }
        impl From<$arg> for $lib {
            fn from(x: $arg) -> Self {
                match x {
                    $($arg::$v => <$lib>::$v),+
                }
            }
        }
    };
}

arg_enum!(
    TexelRuleArg,
    TexelRule,
    /// Longest side in the sharpest view, rounded up.
    Sharpest,
    /// Mean side in the median view, rounded.
    Median
);
arg_enum!(
    SamplingArg,
    SampleRule,
    /// All four bilinear taps on the texel's surface and fully covered.
    Strict,
    /// Taps on the texel's surface or the background, weighted by the photo's alpha.
    Coverage
);
arg_enum!(
    PartitionArg,
    Partition,
    /// The paper's: one element per edge (its bi-triangle).
    Edge,
    /// Chen et al.'s: one element per vertex (its ring).
    Vertex
);
arg_enum!(
    FactorArg,
    Factoring,
    /// Power iteration with deflation (the paper's).
    Power,
    /// The exact truncated SVD (the slow reference).
    Svd,
    /// Lee-Seung NMF on R, G, B (uniform terms; one report row).
    Nmf
);

impl EncodeOptions {
    pub(crate) fn to_options(&self) -> Options {
        let mut o = defaults();
        o.partition = self.partition.into();
        o.sample.k_part = self.k_part;
        o.sample.texel_density = self.texel_density;
        o.sample.texel_rule = self.texel_rule.into();
        o.sample.size_classes = self.size_classes.clone();
        o.sample.rule = self.sampling.into();
        o.sample.fill = self.fill;
        o.sample.two_sided = !self.one_sided;
        o.sample.exposure = !self.no_exposure;
        o.sample.refine_poses = !self.no_refine_poses;
        o.sample.fit_mesh = !self.no_fit_mesh;
        o.views.k_full = self.k_full;
        o.views.res = self.view_res;
        o.views.part_threshold = self.part_threshold;
        o.factor.method = self.factor.into();
        o.factor.outside_weight = self.outside_weight;
        o.factor.fit_unobserved = !self.mean_unobserved;
        o.refit.iterations = self.refit;
        o.refit.ridge = self.refit_ridge;
        o.terms.k = self.terms;
        o.terms.rule = self.terms_rule;
        o.store.luma_codebook = self.luma_codebook;
        o.store.chroma_codebook = self.chroma_codebook;
        o.store.quant_step = self.quant_step;
        o.progress = true;
        o
    }
}
