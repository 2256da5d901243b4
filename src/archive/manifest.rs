//! The manifest chunk's JSON (spec: *Manifest chunk*).

/// The manifest (a JSON object; unknown members are ignored on reading).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    /// What wrote the archive.
    pub generator: String,
    /// `edge` or `vertex`.
    pub partition: crate::model::Partition,
    /// Colour space of the maps.
    pub colour_space: String,
    /// View maps are view_res × view_res.
    pub view_res: u32,
    /// Texels per side of each group.
    pub size_classes: Vec<u32>,
    /// Terms stored.
    pub terms: u32,
    /// How terms were chosen.
    pub terms_rule: String,
    /// Histogram: luma terms → elements.
    pub terms_per_element: std::collections::BTreeMap<String, u64>,
    /// Quantisation of surface and view maps.
    pub quantisation: Quantisation,
    /// The source capture.
    pub capture: CaptureSummary,
    /// Σ rows × view_res² × 3: the resampled light field at 8-bit RGB.
    pub raw_resampled_bytes: u64,
    /// Σ width × height × 3 over the training photos.
    pub photo_bytes: u64,
    /// The capture's up direction, a unit vector (the mean of its training
    /// cameras' up vectors); absent in older archives and in those
    /// written without a capture at hand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up: Option<[f32; 3]>,
    /// Where viewers open: one of the capture's cameras.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub default_view: Option<DefaultView>,
    /// A small picture of the model to show before its geometry arrives.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poster: Option<Poster>,
}

/// The media types a poster may have: what every browser decodes.
pub const POSTER_TYPES: [&str; 4] = ["image/jpeg", "image/png", "image/webp", "image/avif"];

/// Largest poster image the spec allows, decoded: it travels in the head,
/// whose prefetch is 16 KiB.
pub const POSTER_MAX_BYTES: usize = 12 * 1024;

/// A picture of the model (spec: *Manifest chunk*): an image file, base64
/// in the JSON, so that it arrives with the head and a reader that does not
/// know it skips it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Poster {
    /// Its media type, one of [`POSTER_TYPES`].
    #[serde(rename = "type")]
    pub media_type: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The camera it was drawn from (the default view's, or `overview`).
    pub camera: String,
    /// Terms it was drawn with.
    pub terms: u32,
    /// The image file, base64 (RFC 4648, padded).
    pub data: String,
}

impl Poster {
    /// A poster of image file `bytes`.
    pub fn new(
        media_type: &str,
        width: u32,
        height: u32,
        camera: &str,
        terms: u32,
        bytes: &[u8],
    ) -> Poster {
        use base64::Engine;
        Poster {
            media_type: media_type.to_string(),
            width,
            height,
            camera: camera.to_string(),
            terms,
            data: base64::engine::general_purpose::STANDARD.encode(bytes),
        }
    }

    /// The image file, or why `data` is not one of the type it says.
    pub fn bytes(&self) -> Result<Vec<u8>, String> {
        use base64::Engine;
        let b = base64::engine::general_purpose::STANDARD
            .decode(&self.data)
            .map_err(|e| format!("data is not base64 ({e})"))?;
        let magic_ok = match self.media_type.as_str() {
            "image/jpeg" => b.starts_with(&[0xff, 0xd8, 0xff]),
            "image/png" => b.starts_with(b"\x89PNG\r\n\x1a\n"),
            "image/webp" => b.len() >= 12 && &b[..4] == b"RIFF" && &b[8..12] == b"WEBP",
            "image/avif" => {
                b.len() >= 12
                    && &b[4..8] == b"ftyp"
                    && (&b[8..12] == b"avif" || &b[8..12] == b"avis")
            }
            other => return Err(format!("type {other:?} is not one of {POSTER_TYPES:?}")),
        };
        if !magic_ok {
            return Err(format!("data is not a {} file", self.media_type));
        }
        Ok(b)
    }
}

/// A camera to open at (spec: *Manifest chunk*): a pinhole at `eye`
/// looking along `forward` with `up` towards the top of the image.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DefaultView {
    /// The capture camera's name (its photo's file stem).
    pub camera: String,
    /// The camera's centre, world units.
    pub eye: [f32; 3],
    /// Unit viewing direction.
    pub forward: [f32; 3],
    /// Unit up direction of the image (perpendicular to `forward`).
    pub up: [f32; 3],
    /// Field of view across the image's narrower side, degrees.
    pub fov_deg: f32,
    /// The distance along `forward` to the point the view turns about
    /// (the point of the ray nearest the mesh's bounding-box centre).
    pub target_distance: f32,
}

/// How maps are quantised.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quantisation {
    /// Surface maps.
    pub surface: String,
    /// View maps.
    pub view: String,
}

/// A summary of the capture an archive was made from.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct CaptureSummary {
    /// Triangles.
    pub triangles: u64,
    /// Vertices.
    pub vertices: u64,
    /// Training photos.
    pub train_views: u64,
    /// Test photos.
    pub test_views: u64,
    /// Photo width.
    pub image_width: u32,
    /// Photo height.
    pub image_height: u32,
}

impl DefaultView {
    /// `cam` as a view that turns about the point of its viewing ray
    /// nearest `centre`.
    pub fn of(cam: &crate::model::Camera, centre: glam::DVec3) -> DefaultView {
        let r = cam.rotation.transpose();
        let (forward, up) = (r * glam::DVec3::Z, r * glam::DVec3::NEG_Y);
        let eye = cam.center();
        let f = |v: glam::DVec3| v.as_vec3().to_array();
        let (w, h) = (cam.width as f64, cam.height as f64);
        // Across the narrower side, as the viewers' own fields of view are.
        let fov = if w <= h {
            2.0 * (0.5 * w / cam.fx).atan()
        } else {
            2.0 * (0.5 * h / cam.fy).atan()
        };
        DefaultView {
            camera: cam.name.clone(),
            eye: f(eye),
            forward: f(forward),
            up: f(up),
            fov_deg: fov.to_degrees() as f32,
            target_distance: (centre - eye).dot(forward).max(1e-3) as f32,
        }
    }
}
