//! Factoring an element's matrix into terms u_k v_kᵀ (paper §3.2) by power
//! iteration with deflation (Camahort), no mean subtraction, so term 1 is the
//! positive "average" term; the exact SVD as its reference, NMF as the
//! alternative, and the masked fill and column weights the encoder applies
//! first.
//!
//! `kernels` holds the SIMD loops every method shares (bit-identical with
//! and without AVX2); `factors` the result type; `power`, `svd` and `nmf`
//! one method each; `fill` the preparation of a matrix with unobserved
//! entries and weighted columns.

mod factors;
mod fill;
mod kernels;
mod nmf;
mod power;
mod svd;

pub use factors::Factors;
pub(crate) use fill::{fill_unobserved, scale_columns, unscale_views};
pub(crate) use kernels::{lanes_total, remove_term};
pub use nmf::{NMF_ITERATIONS, NMF_TOLERANCE, nmf};
pub use power::{PowerOptions, power_iteration};
pub use svd::{SvdError, exact_svd, svd_iteration_cap};

#[cfg(test)]
mod tests;
