//! What captures that do not name them get: the train/test split and the
//! photo folder.

use crate::model::Camera;
use std::path::{Path, PathBuf};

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

/// Where the photos of a capture without per-photo paths are: `images/`
/// when the folder has one, else the folder itself.
pub(crate) fn image_root(dir: &Path) -> PathBuf {
    let images = dir.join("images");
    if images.is_dir() {
        images
    } else {
        dir.to_path_buf()
    }
}
