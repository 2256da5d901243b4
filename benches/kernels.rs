//! Hot kernels: power iteration against the exact SVD on an element-sized
//! matrix, the partition table, texel sampling against an ID/depth buffer,
//! and the CPU renderer. Inputs shrink under debug assertions, so that
//! `cargo test --benches` stays quick; figures come from `cargo bench`.

#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::{DVec3, Vec3};
use lfm::capture::LinearImage;
use lfm::encode::factor::{PowerOptions, exact_svd, power_iteration};
use lfm::encode::partition::weight_table;
use lfm::encode::visibility::{DepthBuffer, SampleRule, sample_triangle};
use lfm::model::Camera;
use lfm::model::{Partition, texel_barycentrics};
use lfm::raycast::Bvh;
use std::hint::black_box;
use std::path::PathBuf;

const SMALL: bool = cfg!(debug_assertions);

/// An element-like matrix: 272 texel rows × 208 view cells (a demo bi-triangle
/// with R = 16: the disc cells an archive 2.x stores),
/// a positive average term plus smaller view-dependent ones.
fn element_matrix() -> (Vec<f32>, usize, usize) {
    let (r, c) = if SMALL { (34, 32) } else { (272, 208) };
    let a = (0..r * c)
        .map(|i| {
            let (x, y) = ((i / c) as f32, (i % c) as f32);
            0.4 + 0.1 * (x * 0.07).sin() * (y * 0.05).cos()
                + 0.03 * (x * 0.3 + y * 0.11).sin()
                + 0.01 * ((x * y) * 0.013).cos()
        })
        .collect();
    (a, r, c)
}

fn factoring(cr: &mut Criterion) {
    let (a, r, c) = element_matrix();
    // The floating-point work of one call, to read criterion's throughput as
    // flop/s: per iteration one pass over A for A v and Aᵀu (4 flops an
    // entry), per term one for the deflation and its energy (4 an entry).
    let f = power_iteration(&mut a.clone(), r, c, 4, &PowerOptions::default(), |_, _| {
        false
    });
    let per_entry: u64 = f.iterations.iter().map(|&i| 4 * i as u64 + 4).sum();
    let flops = per_entry * (r * c) as u64;
    let mut g = cr.benchmark_group("factor 272x208, 4 terms");
    g.throughput(Throughput::Elements(flops));
    g.bench_function("power iteration (elements = flops)", |b| {
        b.iter(|| {
            let mut m = a.clone();
            black_box(power_iteration(
                &mut m,
                r,
                c,
                4,
                &PowerOptions::default(),
                |_, _| false,
            ))
        })
    });
    g.sample_size(10);
    g.throughput(Throughput::Elements(flops));
    g.bench_function("exact SVD (nalgebra)", |b| {
        b.iter(|| {
            let mut m = a.clone();
            black_box(exact_svd(&mut m, r, c, 4).expect("the bench matrix converges"))
        })
    });
    g.finish();
}

/// The memory rate the factoring's matrix passes are bounded by once a
/// matrix leaves the caches: STREAM's triad, a = b + s·c, over arrays far
/// larger than the last-level cache, and the same over an element-sized
/// (cache-resident) working set.
fn bandwidth(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("memory triad");
    for (name, n) in [
        ("64 MiB per array", if SMALL { 1 << 16 } else { 16 << 20 }),
        ("element-sized, 226 KiB per array", 272 * 208),
    ] {
        let b = vec![1.0f32; n];
        let c = vec![2.0f32; n];
        let mut a = vec![0.0f32; n];
        g.throughput(Throughput::Bytes(3 * 4 * n as u64));
        g.bench_function(name, |bench| {
            bench.iter(|| {
                for ((x, &y), &z) in a.iter_mut().zip(&b).zip(&c) {
                    *x = y + 0.5 * z;
                }
                black_box(&a);
            })
        });
    }
    g.finish();
}

fn partition(cr: &mut Criterion) {
    let s = if SMALL { 8 } else { 32 };
    cr.bench_function("edge partition table, 32 texels per side", |b| {
        b.iter(|| black_box(weight_table(Partition::Edge, black_box(s))))
    });
}

fn resampling(cr: &mut Criterion) {
    // One large triangle facing a camera, sampled at 16 texels per side.
    let n = if SMALL { 64 } else { 512 };
    let pos = [
        Vec3::new(-0.8, -0.8, 0.0),
        Vec3::new(0.8, -0.8, 0.0),
        Vec3::new(0.0, 0.9, 0.0),
    ];
    let bvh = Bvh::new(&pos, &[[0, 1, 2]]);
    let cam = Camera::look_at(
        "c".into(),
        PathBuf::new(),
        DVec3::new(0.3, 0.2, 3.0),
        DVec3::ZERO,
        DVec3::Y,
        0.8,
        n,
        n,
    );
    let img = LinearImage {
        width: n,
        height: n,
        pixels: vec![[0.5, 0.4, 0.3, 1.0]; (n * n) as usize],
        has_alpha: true,
    };
    let buf = DepthBuffer::render(&cam, &bvh);
    let points: Vec<Vec3> = texel_barycentrics(16)
        .iter()
        .map(|w| pos[0] * w[0] + pos[1] * w[1] + pos[2] * w[2])
        .collect();
    cr.bench_function("sample 136 texels in one photo", |b| {
        b.iter(|| {
            black_box(sample_triangle(
                &cam,
                0,
                &img,
                &buf,
                Vec3::Z,
                black_box(&points),
                SampleRule::Coverage,
            ))
        })
    });
    cr.bench_function("ID/depth buffer, one photo", |b| {
        b.iter(|| black_box(DepthBuffer::render(&cam, &bvh)))
    });
    // The demo's blob (3380 triangles) seen as a training photo sees it:
    // a ray per pixel through the BVH against the encoder's rasteriser.
    let (bp, bt) = lfm::simulate::shapes::blob(1.0, if SMALL { 4 } else { 13 }, 0.35);
    let blob_bvh = Bvh::new(&bp, &bt);
    let eye = DVec3::new(1.9, -1.6, 1.9);
    let cam = Camera::look_at(
        "d".into(),
        PathBuf::new(),
        eye,
        DVec3::ZERO,
        DVec3::Z,
        0.75,
        n,
        n,
    );
    let mut g = cr.benchmark_group("depth buffer, demo blob, one photo");
    g.sample_size(20);
    g.bench_function("ray cast (BVH)", |b| {
        b.iter(|| black_box(DepthBuffer::render(&cam, &blob_bvh)))
    });
    g.bench_function("rasterised", |b| {
        b.iter(|| black_box(DepthBuffer::rasterize(&cam, &bp, &bt)))
    });
    g.finish();
}

fn renderer(cr: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let (w, views) = if SMALL { (32, 8) } else { (128, 40) };
    let scene = lfm::simulate::DEMO_SCENE
        .replace("train = 200", &format!("train = {views}"))
        .replace("test = 20", "test = 1")
        .replace("width = 512", &format!("width = {w}"))
        .replace("height = 512", &format!("height = {w}"))
        .replace("detail = 13", "detail = 6");
    let parsed = lfm::simulate::Scene::parse("bench.toml".as_ref(), &scene).unwrap();
    let out = dir.path().join("cap");
    lfm::simulate::simulate(&parsed, &scene, dir.path(), &out, &Default::default()).unwrap();
    let cap = lfm::capture::Capture::open(&out).unwrap();
    let opts = lfm::encode::Options {
        terms: lfm::encode::TermOptions::with_k(3),
        ..Default::default()
    };
    let enc = lfm::encode::encode(&cap, &opts).unwrap();
    let geom = &enc.model.geometry;
    let bvh = Bvh::new(&geom.positions, &geom.triangles);
    let terms = vec![[3, 2, 2]; geom.elements.len()];
    let field = lfm::model::Truncated {
        model: &enc.model,
        terms: &terms,
    };
    let cam = &cap.test[0];
    let gb = lfm::render::GBuffer::new(geom, &bvh, cam);
    cr.bench_function("CPU render: shade one view, K = 3", |b| {
        b.iter(|| black_box(gb.shade(geom, &field)))
    });
    cr.bench_function("CPU render: ray-cast G-buffer, one view", |b| {
        b.iter(|| black_box(lfm::render::GBuffer::new(geom, &bvh, cam)))
    });
}

criterion_group!(
    benches, factoring, bandwidth, partition, resampling, renderer
);
criterion_main!(benches);
