//! The train/test split of captures that do not name one.

use crate::model::Camera;

/// Hold-out rule for captures without an explicit split (COLMAP, a single
/// `transforms.json`): every 8th image, sorted by name, is a test view. This is
/// the LLFF / mip-NeRF 360 convention, so figures compare with published ones.
pub const HOLDOUT_EVERY: usize = 8;

/// Splits a name-sorted list by [`HOLDOUT_EVERY`]: (train, test).
pub(crate) fn holdout_split(cams: Vec<Camera>) -> (Vec<Camera>, Vec<Camera>) {
    let mut train = Vec::new();
    let mut test = Vec::new();
    for (i, c) in cams.into_iter().enumerate() {
        if i % HOLDOUT_EVERY == 0 {
            test.push(c);
        } else {
            train.push(c);
        }
    }
    (train, test)
}
