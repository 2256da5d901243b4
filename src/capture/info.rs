//! A capture's summary, as `lfm capture info` prints it.

use super::{CameraFormat, Capture};
use serde::Serialize;

/// What `lfm capture info` reports.
#[derive(Debug, Clone, Serialize)]
pub struct CaptureInfo {
    /// The capture folder.
    pub root: String,
    /// The mesh file.
    pub mesh: String,
    /// Camera convention.
    pub format: CameraFormat,
    /// Triangle count.
    pub triangles: usize,
    /// Vertex count.
    pub vertices: usize,
    /// Undirected edges.
    pub edges: usize,
    /// Edges with one triangle.
    pub boundary_edges: usize,
    /// Edges with three or more triangles.
    pub non_manifold_edges: usize,
    /// Zero-area triangles or ones with a repeated vertex.
    pub degenerate_triangles: usize,
    /// Train cameras.
    pub train_cameras: usize,
    /// Test cameras.
    pub test_cameras: usize,
    /// Image sizes found, as `WxH` strings, most common first.
    pub image_sizes: Vec<String>,
    /// Bounding box minimum corner.
    pub bbox_min: [f32; 3],
    /// Bounding box maximum corner.
    pub bbox_max: [f32; 3],
    /// Share of all cameras whose image contains the projected bbox centre;
    /// far below 1 means the camera convention is probably misread.
    pub centre_in_view: f64,
}

impl CaptureInfo {
    /// Summarises a capture (reads no images).
    pub fn new(c: &Capture) -> CaptureInfo {
        let edges = c.mesh.edge_table();
        let bb = c.mesh.bounds();
        let centre = bb.center().as_dvec3();
        let total = c.train.len() + c.test.len();
        let inside = c
            .cameras()
            .filter(|cam| cam.project(centre).is_some_and(|p| cam.in_image(p)))
            .count();
        let mut sizes: Vec<((u32, u32), usize)> = Vec::new();
        for cam in c.cameras() {
            match sizes
                .iter_mut()
                .find(|(s, _)| *s == (cam.width, cam.height))
            {
                Some((_, n)) => *n += 1,
                None => sizes.push(((cam.width, cam.height), 1)),
            }
        }
        sizes.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        CaptureInfo {
            root: c.root.display().to_string(),
            mesh: c.mesh_path.display().to_string(),
            format: c.format,
            triangles: c.mesh.triangles.len(),
            vertices: c.mesh.positions.len(),
            edges: edges.len(),
            boundary_edges: edges.boundary_count(),
            non_manifold_edges: edges.non_manifold_count(),
            degenerate_triangles: c.mesh.degenerate_count(),
            train_cameras: c.train.len(),
            test_cameras: c.test.len(),
            image_sizes: sizes.iter().map(|((w, h), _)| format!("{w}x{h}")).collect(),
            bbox_min: bb.min.to_array(),
            bbox_max: bb.max.to_array(),
            centre_in_view: if total == 0 {
                0.0
            } else {
                inside as f64 / total as f64
            },
        }
    }
}

impl std::fmt::Display for CaptureInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v3 = |v: [f32; 3]| format!("({:.4}, {:.4}, {:.4})", v[0], v[1], v[2]);
        writeln!(f, "capture          {}", self.root)?;
        writeln!(f, "mesh             {}", self.mesh)?;
        writeln!(f, "cameras format   {:?}", self.format)?;
        writeln!(f, "triangles        {}", self.triangles)?;
        writeln!(f, "vertices         {}", self.vertices)?;
        writeln!(
            f,
            "edges            {} ({} boundary, {} non-manifold)",
            self.edges, self.boundary_edges, self.non_manifold_edges
        )?;
        writeln!(f, "degenerate tris  {}", self.degenerate_triangles)?;
        writeln!(
            f,
            "cameras          {} train, {} test",
            self.train_cameras, self.test_cameras
        )?;
        writeln!(f, "image size       {}", self.image_sizes.join(", "))?;
        writeln!(
            f,
            "bounding box     {} .. {}",
            v3(self.bbox_min),
            v3(self.bbox_max)
        )?;
        write!(
            f,
            "centre in view   {:.1}% of cameras",
            100.0 * self.centre_in_view
        )
    }
}
