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
