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
