//! The photo behind a camera: reading it and checking its size, for the
//! capture readers and every stage that samples photos.

use super::{CaptureError, LinearImage, Result};
use crate::model::Camera;

/// Reading a camera's photo.
pub trait Photo {
    /// Reads only the photo's header and checks its size against the camera.
    fn check_image_header(&self) -> Result<()>;
    /// Checks a decoded size against the camera's.
    fn check_size(&self, w: u32, h: u32) -> Result<()>;
    /// Decodes the photo to linear colour, checking its size.
    fn load_image(&self) -> Result<LinearImage>;
}

impl Photo for Camera {
    fn check_image_header(&self) -> Result<()> {
        let reader = ::image::ImageReader::open(&self.image_path)
            .map_err(|e| CaptureError::io(&self.image_path, e))?
            .with_guessed_format()
            .map_err(|e| CaptureError::io(&self.image_path, e))?;
        let (w, h) = reader
            .into_dimensions()
            .map_err(|source| CaptureError::Image {
                path: self.image_path.clone(),
                source,
            })?;
        self.check_size(w, h)
    }

    fn check_size(&self, w: u32, h: u32) -> Result<()> {
        if (w, h) != (self.width, self.height) {
            return Err(CaptureError::ImageSize {
                path: self.image_path.clone(),
                found_w: w,
                found_h: h,
                want_w: self.width,
                want_h: self.height,
            });
        }
        Ok(())
    }

    fn load_image(&self) -> Result<LinearImage> {
        let img = LinearImage::read(&self.image_path)?;
        self.check_size(img.width, img.height)?;
        Ok(img)
    }
}
