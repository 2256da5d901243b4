//! The encoder's pseudo-random numbers: fixed seeds, so the same capture
//! always gives the same archive.

/// Knuth's MMIX linear congruential generator: fixed pseudo-random starts,
/// so that the same matrix always gives the same terms.
pub(crate) struct Lcg(pub(crate) u64);

impl Lcg {
    /// The next 53 high bits.
    pub(crate) fn next_53(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 11
    }
}
