//! Helpers shared by the integration tests: temporary folders, small scenes.
#![allow(dead_code)]

use lfm::simulate::{self, Scene};
use std::path::{Path, PathBuf};

/// Runs the `lfm` binary the tests were built with.
pub fn lfm(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_lfm"))
        .args(args)
        .output()
        .expect("run lfm")
}

/// [`lfm`], which must succeed.
pub fn lfm_ok(args: &[&str]) -> std::process::Output {
    let o = lfm(args);
    assert!(o.status.success(), "lfm {args:?}: {}", text(&o));
    o
}

/// A run's stdout and stderr, for messages and assertions.
pub fn text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

pub fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("temporary folder")
}

pub fn write(path: &Path, bytes: impl AsRef<[u8]>) {
    if let Some(p) = path.parent() {
        std::fs::create_dir_all(p).expect("create folder");
    }
    std::fs::write(path, bytes).expect("write file");
}

/// Simulates `scene_text` (relative paths resolve in `dir`) into `dir/out`.
pub fn simulate_into(dir: &Path, scene_text: &str) -> PathBuf {
    let scene = Scene::parse(Path::new("test.toml"), scene_text).expect("scene parses");
    let out = dir.join("out");
    simulate::simulate(&scene, scene_text, dir, &out, &simulate::Options::default())
        .expect("simulation runs");
    out
}

/// A small glossy, shadowed torus with a rig of `train`+`test` views.
pub fn torus_scene(effects: &str, width: u32, height: u32, train: u32, test: u32) -> String {
    format!(
        r#"
effects = [{effects}]
[mesh]
shape = "torus"
segments = 24
rings = 12
[material]
albedo = [0.6, 0.5, 0.4]
pattern = {{ kind = "stripes", scale = 4.0, albedo = [0.2, 0.3, 0.6] }}
glossy = {{ model = "ggx", roughness = 0.3, specular = [0.5, 0.5, 0.5] }}
[[lights]]
type = "point"
position = [2.0, -1.5, 2.5]
intensity = [12.0, 12.0, 12.0]
[[lights]]
type = "directional"
direction = [-1.0, 0.5, 0.3]
irradiance = [0.4, 0.4, 0.5]
[cameras]
train = {train}
test = {test}
radius = 3.5
fov_deg = 45.0
width = {width}
height = {height}
seed = 11
samples = 2
"#
    )
}

/// Path of the outside captures, when the shared folder sits beside the checkout.
pub fn shared_capture(name: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/captures")
        .join(name);
    if p.is_dir() {
        Some(p)
    } else if std::env::var_os("LFM_REQUIRE_SHARED").is_some() {
        panic!("{} is missing and LFM_REQUIRE_SHARED is set", p.display());
    } else {
        eprintln!(
            "note: {} not found; skipping the outside-capture check",
            p.display()
        );
        None
    }
}
