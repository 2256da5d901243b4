//! Opening a capture folder: its mesh, its camera file, its train/test split.

use super::{CaptureError, Mesh, Photo, Result, colmap, metashape, nerf, realitycapture};
use crate::model::Camera;
use std::path::{Path, PathBuf};

/// Which camera convention a capture was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraFormat {
    /// NeRF/Blender `transforms*.json`.
    Nerf,
    /// COLMAP text model.
    Colmap,
    /// Agisoft Metashape camera XML.
    Metashape,
    /// RealityCapture registration CSV.
    RealityCapture,
}

/// A capture: the mesh, and the train and test cameras with their photos.
///
/// Images are not held in memory; [`Photo::load_image`] decodes one on demand.
#[derive(Debug, Clone)]
pub struct Capture {
    /// The capture's folder.
    pub root: PathBuf,
    /// The mesh file that was read.
    pub mesh_path: PathBuf,
    /// The mesh.
    pub mesh: Mesh,
    /// Cameras whose photos the encoder uses.
    pub train: Vec<Camera>,
    /// Held-back cameras, for measuring novel-view error.
    pub test: Vec<Camera>,
    /// Which camera convention the files use.
    pub format: CameraFormat,
}

impl Capture {
    /// Bytes of the training photos' files as the capture stores them: what
    /// a user would otherwise ship.
    pub fn train_photo_bytes(&self) -> Result<u64> {
        self.train
            .iter()
            .map(|c| {
                std::fs::metadata(&c.image_path)
                    .map(|m| m.len())
                    .map_err(|e| CaptureError::io(&c.image_path, e))
            })
            .sum()
    }

    /// Opens a capture folder: finds the mesh and the camera files, checks that
    /// every photo exists and has the size its camera declares (headers only).
    pub fn open(dir: &Path) -> Result<Capture> {
        let mesh_path = find_mesh(dir)?;
        let mesh = Mesh::read(&mesh_path)?;
        let (train, test, format) = if let Some(cams) = nerf::read_dir(dir)? {
            (cams.0, cams.1, CameraFormat::Nerf)
        } else if let Some(cams) = colmap::read_dir(dir)? {
            (cams.0, cams.1, CameraFormat::Colmap)
        } else if let Some(cams) = metashape::read_dir(dir)? {
            (cams.0, cams.1, CameraFormat::Metashape)
        } else if let Some(cams) = realitycapture::read_dir(dir)? {
            (cams.0, cams.1, CameraFormat::RealityCapture)
        } else {
            return Err(CaptureError::NotACapture {
                dir: dir.to_path_buf(),
            });
        };
        for cam in train.iter().chain(&test) {
            cam.check_image_header()?;
        }
        Ok(Capture {
            root: dir.to_path_buf(),
            mesh_path,
            mesh,
            train,
            test,
            format,
        })
    }

    /// Train cameras followed by test cameras.
    pub fn cameras(&self) -> impl Iterator<Item = &Camera> {
        self.train.iter().chain(&self.test)
    }
}

fn find_mesh(dir: &Path) -> Result<PathBuf> {
    for name in ["mesh.obj", "mesh.ply"] {
        let p = dir.join(name);
        if p.is_file() {
            return Ok(p);
        }
    }
    let entries = std::fs::read_dir(dir).map_err(|e| CaptureError::io(dir, e))?;
    let mut found = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| CaptureError::io(dir, e))?.path();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        if matches!(ext.as_deref(), Some("obj" | "ply")) && path.is_file() {
            found.push(path);
        }
    }
    if found.len() == 1 {
        Ok(found.remove(0))
    } else {
        Err(CaptureError::NoMesh {
            dir: dir.to_path_buf(),
        })
    }
}
