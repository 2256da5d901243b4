//! The GPU renderer (wgpu; lavapipe where there is no GPU) against the CPU
//! reference renderer, and its shaders through naga.

use crate::util;
use lfm::capture::Capture;
use lfm::encode::{Options, encode};
use lfm::render::gpu::Headless;

/// PSNR (dB) between two renders, on 8-bit sRGB as the PNGs hold them;
/// an empty pixel is black, as in `lfm eval`.
pub fn render_psnr(a: &[Option<[f32; 3]>], b: &[Option<[f32; 3]>]) -> f64 {
    let mut acc = lfm::eval::Sse::default();
    for (x, y) in a.iter().zip(b) {
        let x = x.unwrap_or([0.0; 3]);
        let y = y.unwrap_or([0.0; 3]);
        for c in 0..3 {
            let q = |v: f32| (lfm::model::linear_to_srgb(v) * 255.0).round() / 255.0;
            let d = (q(x[c]) - q(y[c])) as f64;
            acc.sum += d * d;
        }
        acc.count += 3;
    }
    acc.psnr()
}

#[test]
fn shaders_validate_with_naga() {
    let mut failures = Vec::new();
    for (name, src) in lfm::render::gpu::shaders::ALL {
        let module = match naga::front::wgsl::parse_str(src) {
            Ok(m) => m,
            Err(e) => {
                failures.push(format!("{name}: {}", e.emit_to_string(src)));
                continue;
            }
        };
        // The capabilities the renderer asks for: none beyond WebGPU's.
        let mut v = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        );
        if let Err(e) = v.validate(&module) {
            failures.push(format!("{name}: {}", e.emit_to_string(src)));
        }
    }
    assert_eq!(lfm::render::gpu::shaders::ALL.len(), 2);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn gpu_matches_cpu_on_a_small_capture() {
    let dir = util::tmp();
    let cap = Capture::open(&util::simulate_into(
        dir.path(),
        &util::torus_scene(r#""diffuse", "glossy", "shadows""#, 96, 80, 24, 2),
    ))
    .unwrap();
    let enc = encode(
        &cap,
        &Options {
            terms: 3,
            ..Default::default()
        },
    )
    .unwrap();
    let model = &enc.model;
    let g = &model.geometry;
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    let mut gpu = Headless::new().unwrap();
    gpu.load(model).unwrap();
    for cam in &cap.test {
        for k in 1..=3 {
            let terms = vec![[k; 3]; g.elements.len()];
            let cpu = lfm::render::render(
                g,
                &bvh,
                &lfm::model::Truncated {
                    model,
                    terms: &terms,
                },
                cam,
            );
            let got = gpu.render(cam, k).unwrap();
            let p = render_psnr(&got, &cpu);
            eprintln!("{} K={k}: {p:.2} dB", cam.name);
            assert!(p >= 45.0, "{} K={k}: {p:.2} dB", cam.name);
        }
    }
}
