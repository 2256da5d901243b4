//! A capture's summary, as `lfm capture info` prints it.

use super::Photo;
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
    /// Share of the mesh's area (triangle centroids, weighted by area) that
    /// projects onto a foreground pixel (alpha > 0.5, or any pixel of a photo
    /// without alpha) in at least one training photo; `None` until
    /// [`CaptureInfo::with_coverage`] has read the photos. Near 0 means empty
    /// masks or a mesh registered elsewhere than the photos show it.
    pub mask_coverage: Option<f64>,
    /// Training photos that carry an alpha mask (counted with `mask_coverage`).
    pub masked_photos: Option<usize>,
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
            mask_coverage: None,
            masked_photos: None,
        }
    }

    /// Also reads every training photo (one at a time per thread) to measure
    /// how much of the mesh its masks cover.
    pub fn with_coverage(c: &Capture) -> super::Result<CaptureInfo> {
        use rayon::prelude::*;
        let mut info = CaptureInfo::new(c);
        let mesh = &c.mesh;
        let tris: Vec<(glam::DVec3, f64)> = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, p] = t.map(|v| mesh.positions[v as usize].as_dvec3());
                ((a + b + p) / 3.0, 0.5 * (b - a).cross(p - a).length())
            })
            .collect();
        let per_photo: Vec<(Vec<bool>, bool)> = c
            .train
            .par_iter()
            .map(|cam| {
                let img = cam.load_image()?;
                let hit = tris
                    .iter()
                    .map(|(centre, _)| {
                        cam.project(*centre).is_some_and(|p| {
                            cam.in_image(p)
                                && img.get(
                                    (p.x as u32).min(img.width - 1),
                                    (p.y as u32).min(img.height - 1),
                                )[3] > 0.5
                        })
                    })
                    .collect();
                Ok((hit, img.has_alpha))
            })
            .collect::<super::Result<_>>()?;
        let total: f64 = tris.iter().map(|t| t.1).sum();
        let covered: f64 = tris
            .iter()
            .enumerate()
            .filter(|(t, _)| per_photo.iter().any(|(hit, _)| hit[*t]))
            .map(|(_, t)| t.1)
            .fold(0.0, |a, b| a + b); // not sum(): an empty f64 sum is -0.0
        info.mask_coverage = Some(if total > 0.0 { covered / total } else { 0.0 });
        info.masked_photos = Some(per_photo.iter().filter(|p| p.1).count());
        Ok(info)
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
        )?;
        if let (Some(cov), Some(masked)) = (self.mask_coverage, self.masked_photos) {
            write!(
                f,
                "\nmask coverage    {:.1}% of the surface lies on foreground in some training photo ({masked} of {} photos have alpha masks)",
                100.0 * cov,
                self.train_cameras
            )?;
        }
        Ok(())
    }
}
