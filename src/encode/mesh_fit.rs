//! Mesh fitting: an approximate mesh (a photogrammetry mesh, a decimated
//! one) moved, and subdivided where it is too coarse to follow them, until
//! its outline lies on the photos' masks.
//!
//! A mesh that is not the object's costs more than any other flaw of a real
//! capture: where its outline misses the mask a test view shows background
//! on the object or the object on the background, and texels off the
//! surface blend photos that saw different points. The masks place the
//! outline in every photo; a mesh error is the same in all of them, where a
//! pose error differs per photo, so the fit averages over all photos and
//! pose refinement runs after it, against the fitted mesh. Per pass: each
//! photo's outline points (as pose refinement finds them), the signed
//! distance of each to its mask's contour, and per vertex a Gauss–Newton
//! step along its normal (Huber weights), solved with a smoothness term
//! between neighbours so that vertices no outline reaches (concavities)
//! follow their neighbours. Whether to fit, and whether to keep a fit, go by
//! the outline's distance with each photo's own image shift taken out (what
//! pose refinement repairs). A mesh whose outline already lies within the
//! masks' own precision is left as it is, so a right mesh encodes to the
//! same bytes.

use super::poses::{Contour, outline_points};
use super::visibility::DepthBuffer;
use super::{Options, Result};
use crate::capture::{Capture, EdgeTable, Mesh, Photo, area_weighted_normals};
use crate::model::Camera;
use glam::DVec2;
use rayon::prelude::*;

/// Outline RMS (pixels, over [`CHECKED_PHOTOS`] photos, each photo's own
/// image shift taken out) at or below which the mesh is
/// left alone without a fit: the masks place their contour to about this
/// (an exact mesh measured 0.22–0.23 px on the teapot, `teapottex` and the
/// demo), so a fit from there has next to nothing to find. Only an early
/// way out: [`MIN_GAIN`] decides.
pub const FIT_ABOVE_PX: f64 = 0.25;
/// A fit is kept only if it removes at least this share of the outline's
/// RMS distance. An exact mesh's fit removes what is noise in the masks
/// (8–19 % measured, for −0.02 to −0.03 dB), and a pose error, which
/// differs per photo, is not a mesh move's to undo (pose refinement runs
/// after the fit); a mesh off by a fraction of a pixel already gains a
/// third.
const MIN_GAIN: f64 = 0.25;
/// Photos whose masks decide whether to fit at all: the outline's RMS is a
/// mean over some hundred points per photo, so four dozen spread photos
/// place it within a few per cent, at a quarter of a pass over 200.
const CHECKED_PHOTOS: usize = 48;
/// Passes over the photos per subdivision level.
const ITERATIONS: usize = 12;
/// A pass that lowers the outline's mean Huber cost by less than this share
/// is the last at its level.
const CONVERGED: f64 = 0.02;
/// Residuals beyond this (pixels) weigh as Huber's rule says, as in pose
/// refinement: a mask's shadow or a part the mesh lacks pulls no harder.
const HUBER_PX: f64 = 1.0;
/// No vertex moves more than this (pixels at the object) in one pass, so
/// that each step stays where the outline's linearisation holds.
const MAX_STEP_PX: f64 = 1.5;
/// Smoothness weight between neighbours' moves, relative to the median
/// vertex's data weight: a vertex with outline points follows them, one
/// without follows its neighbours. A twentieth: at a quarter the fit
/// converged to a smoother, farther mesh (the quarter-mesh teapot 25.70
/// against 25.77 dB).
const SMOOTHNESS: f64 = 0.05;
/// At most this many subdivisions (each splits every triangle into four).
const MAX_SUBDIVISIONS: u32 = 2;
/// The fitted outline's RMS above which the mesh is subdivided: its
/// triangles are then too coarse for their chords to follow the masks'
/// curves (a chord's sagitta grows with its length squared).
const SUBDIVIDE_ABOVE_PX: f64 = 0.35;
/// A mesh whose median edge is shorter than this in the photos (pixels) is
/// not subdivided: with a texel every 1.5 pixels such triangles hold a few
/// texels each, and splitting them adds elements, not detail.
const MIN_EDGE_PX: f64 = 8.0;
/// The masks' signed distances are held for at most this many bytes; a
/// capture with more photo pixels fits on an even subset of its photos
/// (a few dozen spread views already see every part of the outline).
const CONTOUR_BYTES: usize = 512 << 20;

/// What the fit did.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshFit {
    /// The fitted mesh.
    pub mesh: Mesh,
    /// Triangles of the capture's mesh.
    pub triangles_before: usize,
    /// How many times every triangle was split into four.
    pub subdivisions: u32,
    /// RMS distance of the outline to the masks before, pixels.
    pub before_px: f64,
    /// And after.
    pub after_px: f64,
    /// RMS of the vertices' moves (against the given mesh, subdivided as
    /// the fitted one was), as a share of the mesh's bounding radius.
    pub moved: f64,
    /// Photos used.
    pub photos: usize,
}

/// The outline's distance to the masks of the photos held.
struct Masks {
    cams: Vec<Camera>,
    contours: Vec<Contour>,
}

impl Masks {
    /// The masks of the photos `picked`; `None` when none carries one.
    fn load(capture: &Capture, picked: &[usize]) -> Result<Option<Masks>> {
        let cams = &capture.train;
        let loaded: Vec<Result<Option<(Camera, Contour)>>> = picked
            .par_iter()
            .map(|&i| {
                let img = cams[i].load_image()?;
                Ok(img.has_alpha.then(|| (cams[i].clone(), Contour::new(&img))))
            })
            .collect();
        let mut out = Masks {
            cams: Vec::new(),
            contours: Vec::new(),
        };
        for r in loaded {
            if let Some((c, k)) = r? {
                out.cams.push(c);
                out.contours.push(k);
            }
        }
        Ok((!out.cams.is_empty()).then_some(out))
    }
}

/// The photos a fit holds the masks of: every photo, or an even subset
/// when their signed distances would pass [`CONTOUR_BYTES`].
fn held_photos(capture: &Capture) -> Vec<usize> {
    let cams = &capture.train;
    let per = cams
        .iter()
        .map(|c| 4 * c.width as usize * c.height as usize)
        .max()
        .unwrap_or(1)
        .max(1);
    let keep = (CONTOUR_BYTES / per).clamp(1, cams.len());
    (0..keep).map(|i| i * cams.len() / keep).collect()
}

/// The outline's RMS distance to the masks of [`CHECKED_PHOTOS`] photos
/// spread over the capture, a few in memory at a time; `None` without
/// masks or outline.
fn outline_rms(
    capture: &Capture,
    mesh: &Mesh,
    edges: &EdgeTable,
    unit: f64,
) -> Result<Option<f64>> {
    let n = capture.train.len();
    let k = n.min(CHECKED_PHOTOS);
    let all: Vec<usize> = (0..k).map(|i| i * n / k).collect();
    let (mut ss, mut count) = (0.0, 0usize);
    for group in all.chunks(2 * rayon::current_num_threads().max(1)) {
        if let Some(masks) = Masks::load(capture, group)? {
            if let Some(p) = pass(mesh, edges, &masks, unit) {
                ss += p.rms * p.rms * p.points as f64;
                count += p.points;
            }
        }
    }
    Ok((count > 0).then(|| (ss / count as f64).sqrt()))
}

/// One pass: the Gauss–Newton terms of a step along each vertex's normal
/// (in pixels at the object) — per vertex `a` and `b`, per edge the cross
/// term `c` of the two vertices an outline point between them depends on —
/// and the outline's RMS distance.
struct Pass {
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    /// The outline's RMS distance with each photo's own image shift taken
    /// out.
    rms: f64,
    /// Outline points.
    points: usize,
    /// The mean Huber cost, which the steps lower.
    cost: f64,
}

/// One outline point's terms: its edge, the derivatives of its residual by
/// its two vertices' steps, its weight and residual.
type Term = (u32, f64, f64, f64, f64);

fn pass(mesh: &Mesh, edges: &EdgeTable, masks: &Masks, unit: f64) -> Option<Pass> {
    let n = mesh.positions.len();
    let per_photo: Vec<(Vec<Term>, f64, f64, usize)> = masks
        .cams
        .par_iter()
        .zip(&masks.contours)
        .map(|(cam, contour)| {
            let buf = DepthBuffer::rasterize(cam, &mesh.positions, &mesh.triangles);
            // Each point: edge, derivatives by its vertices' steps, residual
            // and the contour's gradient.
            let mut points = Vec::new();
            for o in outline_points(cam, mesh, edges, &buf) {
                let Some(q) = cam.project(o.point) else {
                    continue;
                };
                let Some((r, grad)) = contour.at(q) else {
                    continue;
                };
                let [va, vb] = edges.vertices[o.edge as usize];
                let mut j = [0.0; 2];
                for (k, (v, share)) in [(va, 1.0 - o.s), (vb, o.s)].into_iter().enumerate() {
                    let normal = mesh.normals[v as usize].as_dvec3();
                    let eps = 1e-3;
                    if let Some(q1) = cam.project(o.point + normal * (share * unit * eps)) {
                        j[k] = grad.dot(q1 - q) / eps;
                    }
                }
                points.push((o.edge, j, r, grad));
            }
            // The outline's distance with the photo's own shift in the
            // image taken out, which the decisions to fit and to keep a fit
            // go by: a pose error moves a photo's whole outline, and pose
            // refinement (after the fit) undoes it; a mesh error moves the
            // outline differently in every photo. The steps go by the
            // plain residuals (a pose error averages out over the photos).
            let shift = image_shift(&points);
            let mut terms = Vec::with_capacity(points.len());
            let (mut ss, mut hub) = (0.0, 0.0);
            for &(e, j, r, grad) in &points {
                let rs = r + grad.dot(shift);
                ss += rs * rs;
                hub += huber(r);
                let w = huber_weight(r);
                terms.push((e, j[0], j[1], w, r));
            }
            (terms, ss, hub, points.len())
        })
        .collect();
    let (mut a, mut b, mut c) = (vec![0.0; n], vec![0.0; n], vec![0.0; edges.len()]);
    let (mut ss, mut hub, mut count) = (0.0, 0.0, 0usize);
    // Summed in photo order, so the fit does not depend on the threads.
    for (terms, s, h, k) in per_photo {
        for (e, ja, jb, w, r) in terms {
            let [va, vb] = edges.vertices[e as usize];
            a[va as usize] += w * ja * ja;
            a[vb as usize] += w * jb * jb;
            b[va as usize] += w * ja * r;
            b[vb as usize] += w * jb * r;
            c[e as usize] += w * ja * jb;
        }
        ss += s;
        hub += h;
        count += k;
    }
    (count > 0).then(|| Pass {
        a,
        b,
        c,
        rms: (ss / count as f64).sqrt(),
        points: count,
        cost: hub / count as f64,
    })
}

/// The image shift `s` that minimises the Huber-weighted `Σ (r + g·s)²`
/// over a photo's outline points (residual `r`, contour gradient `g`); zero
/// when the outline does not fix it (fewer than a few points, or all along
/// one direction).
fn image_shift(points: &[(u32, [f64; 2], f64, DVec2)]) -> DVec2 {
    let (mut m, mut v) = ([[0.0f64; 2]; 2], DVec2::ZERO);
    for &(_, _, r, g) in points {
        let w = huber_weight(r);
        m[0][0] += w * g.x * g.x;
        m[0][1] += w * g.x * g.y;
        m[1][1] += w * g.y * g.y;
        v -= w * r * g;
    }
    let det = m[0][0] * m[1][1] - m[0][1] * m[0][1];
    let trace = m[0][0] + m[1][1];
    if points.len() < 8 || det.is_nan() || det <= 1e-6 * trace * trace {
        return DVec2::ZERO;
    }
    DVec2::new(
        (m[1][1] * v.x - m[0][1] * v.y) / det,
        (m[0][0] * v.y - m[0][1] * v.x) / det,
    )
}

/// The weight Huber's rule gives a residual (pixels) in least squares.
fn huber_weight(r: f64) -> f64 {
    if r.abs() <= HUBER_PX {
        1.0
    } else {
        HUBER_PX / r.abs()
    }
}

/// Huber's loss of a residual (pixels).
fn huber(r: f64) -> f64 {
    let a = r.abs();
    if a <= HUBER_PX {
        0.5 * a * a
    } else {
        HUBER_PX * (a - 0.5 * HUBER_PX)
    }
}

/// The step along each normal (pixels at the object) that minimises the
/// linearised Huber cost plus a smoothness term between neighbours,
/// `Σ (δ_u − δ_v)²` weighted by λ, and a little damping μ: a sparse
/// symmetric positive definite system, by conjugate gradients.
fn step(p: &Pass, edges: &EdgeTable) -> Vec<f64> {
    let n = p.a.len();
    let mut seen: Vec<f64> = p.a.iter().copied().filter(|&a| a > 0.0).collect();
    if seen.is_empty() {
        return vec![0.0; n];
    }
    let mid = seen.len() / 2;
    let median = *seen.select_nth_unstable_by(mid, f64::total_cmp).1;
    let lambda = SMOOTHNESS * median;
    let mu = 1e-3 * median;
    let mut diag: Vec<f64> = p.a.iter().map(|a| a + mu).collect();
    for &[u, v] in &edges.vertices {
        diag[u as usize] += lambda;
        diag[v as usize] += lambda;
    }
    let apply = |x: &[f64], out: &mut [f64]| {
        for v in 0..n {
            out[v] = diag[v] * x[v];
        }
        for (e, &[u, v]) in edges.vertices.iter().enumerate() {
            let off = p.c[e] - lambda;
            out[u as usize] += off * x[v as usize];
            out[v as usize] += off * x[u as usize];
        }
    };
    let rhs: Vec<f64> = p.b.iter().map(|b| -b).collect();
    let mut x = vec![0.0; n];
    let mut r = rhs;
    let mut d = r.clone();
    let mut ad = vec![0.0; n];
    let mut rr: f64 = r.iter().map(|v| v * v).sum();
    let tol = 1e-12 * rr;
    for _ in 0..500 {
        if rr <= tol || rr == 0.0 {
            break;
        }
        apply(&d, &mut ad);
        let dad: f64 = d.iter().zip(&ad).map(|(a, b)| a * b).sum();
        if dad <= 0.0 {
            break;
        }
        let alpha = rr / dad;
        for v in 0..n {
            x[v] += alpha * d[v];
            r[v] -= alpha * ad[v];
        }
        let next: f64 = r.iter().map(|v| v * v).sum();
        let beta = next / rr;
        rr = next;
        for v in 0..n {
            d[v] = r[v] + beta * d[v];
        }
    }
    x.iter()
        .map(|s| s.clamp(-MAX_STEP_PX, MAX_STEP_PX))
        .collect()
}

/// Every triangle split into four at its edges' midpoints (orientation
/// kept).
fn subdivide(mesh: &Mesh) -> Mesh {
    let edges = mesh.edge_table();
    let n = mesh.positions.len() as u32;
    let mut positions = mesh.positions.clone();
    for &[a, b] in &edges.vertices {
        positions.push(0.5 * (mesh.positions[a as usize] + mesh.positions[b as usize]));
    }
    let mut triangles = Vec::with_capacity(mesh.triangles.len() * 4);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let [e0, e1, e2] = edges.triangle_edges[t].map(|e| n + e);
        // Side k joins corners k and k + 1.
        let [a, b, c] = *tri;
        triangles.push([a, e0, e2]);
        triangles.push([e0, b, e1]);
        triangles.push([e2, e1, c]);
        triangles.push([e0, e1, e2]);
    }
    let normals = area_weighted_normals(&positions, &triangles);
    Mesh {
        positions,
        normals,
        triangles,
    }
}

/// Whether a step turned some triangle over (its normal against the one it
/// had): a fold the masks cannot see, which the step must not make.
fn flips(before: &Mesh, after: &Mesh) -> bool {
    (0..before.triangles.len()).any(|t| {
        let n = |m: &Mesh| {
            let [a, b, c] = m.corners(t);
            (b - a).cross(c - a)
        };
        n(before).dot(n(after)) <= 0.0 && n(before).length_squared() > 0.0
    })
}

/// The median edge's length in pixels, over the photos held.
fn median_edge_px(mesh: &Mesh, edges: &EdgeTable, masks: &Masks) -> f64 {
    let centre = mesh.bounds().center().as_dvec3();
    let per_px: Vec<f64> = masks
        .cams
        .iter()
        .map(|c| 0.5 * (c.fx + c.fy) / c.to_camera(centre).z.abs().max(1e-9))
        .collect();
    let px = per_px.iter().sum::<f64>() / per_px.len().max(1) as f64;
    let mut len: Vec<f64> = edges
        .vertices
        .iter()
        .map(|&[a, b]| {
            (mesh.positions[a as usize].as_dvec3() - mesh.positions[b as usize].as_dvec3()).length()
                * px
        })
        .collect();
    if len.is_empty() {
        return 0.0;
    }
    let mid = len.len() / 2;
    *len.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// Fits the capture's mesh to its photos' masks. `None` when the photos
/// carry no masks, when the mesh already lies on them within
/// [`FIT_ABOVE_PX`], or when the fit would not remove [`MIN_GAIN`] of the
/// outline's distance.
pub fn fit_mesh(capture: &Capture, opts: &Options) -> Result<Option<MeshFit>> {
    if !opts.sample.fit_mesh || capture.train.is_empty() {
        return Ok(None);
    }
    let mut mesh = capture.mesh.clone();
    let centre = mesh.bounds().center().as_dvec3();
    // World length of a pixel at the object, in the mean photo.
    let unit = capture
        .train
        .iter()
        .map(|c| c.to_camera(centre).z.abs() / (0.5 * (c.fx + c.fy)))
        .sum::<f64>()
        / capture.train.len() as f64;
    if !(unit.is_finite() && unit > 0.0) {
        // A camera at the mesh's centre: no scale to step in.
        return Ok(None);
    }
    let mut edges = mesh.edge_table();
    // A few photos checked, none held: most meshes stop here.
    let Some(before_all) = outline_rms(capture, &mesh, &edges, unit)? else {
        return Ok(None);
    };
    if before_all <= FIT_ABOVE_PX {
        return Ok(None);
    }
    let Some(masks) = Masks::load(capture, &held_photos(capture))? else {
        return Ok(None);
    };
    let Some(first) = pass(&mesh, &edges, &masks, unit) else {
        return Ok(None);
    };
    let before = first.rms;
    let mut subdivisions = 0;
    let mut now = first;
    // The mesh as given, subdivided along with the fitted one: what the
    // vertices moved from.
    let mut start = mesh.clone();
    loop {
        for _ in 0..ITERATIONS {
            let d = step(&now, &edges);
            // The Gauss–Newton step, or a half or a quarter of it where the
            // outline's linearisation overshoots.
            let mut taken = None;
            for shrink in [1.0, 0.5, 0.25] {
                let mut next = mesh.clone();
                for (v, s) in d.iter().enumerate() {
                    next.positions[v] +=
                        (mesh.normals[v].as_dvec3() * (shrink * s * unit)).as_vec3();
                }
                next.normals = area_weighted_normals(&next.positions, &next.triangles);
                if flips(&mesh, &next) {
                    continue;
                }
                let Some(p) = pass(&next, &edges, &masks, unit) else {
                    break;
                };
                if p.cost < now.cost {
                    taken = Some((next, p));
                    break;
                }
            }
            let Some((next, p)) = taken else {
                break;
            };
            let gain = 1.0 - p.cost / now.cost;
            mesh = next;
            now = p;
            if gain < CONVERGED {
                break;
            }
        }
        if now.rms <= SUBDIVIDE_ABOVE_PX
            || subdivisions >= MAX_SUBDIVISIONS
            || median_edge_px(&mesh, &edges, &masks) < 2.0 * MIN_EDGE_PX
        {
            break;
        }
        let finer = subdivide(&mesh);
        let finer_edges = finer.edge_table();
        let Some(p) = pass(&finer, &finer_edges, &masks, unit) else {
            break;
        };
        subdivisions += 1;
        start = subdivide(&start);
        mesh = finer;
        edges = finer_edges;
        now = p;
    }
    if now.rms > before * (1.0 - MIN_GAIN) {
        return Ok(None);
    }
    let radius = capture.mesh.radius().max(f32::MIN_POSITIVE) as f64;
    let moved = (mesh
        .positions
        .iter()
        .zip(&start.positions)
        .map(|(a, b)| (*a - *b).length_squared() as f64)
        .sum::<f64>()
        / mesh.positions.len().max(1) as f64)
        .sqrt()
        / radius;
    Ok(Some(MeshFit {
        triangles_before: capture.mesh.triangles.len(),
        subdivisions,
        before_px: before,
        after_px: now.rms,
        moved,
        photos: masks.cams.len(),
        mesh,
    }))
}

/// The capture with its mesh fitted to the masks (see [`fit_mesh`]), and
/// what the fit did; the capture as it is when there was nothing to fit.
pub fn with_fitted_mesh(capture: Capture, opts: &Options) -> Result<(Capture, Option<MeshFit>)> {
    match fit_mesh(&capture, opts)? {
        Some(fit) => {
            let capture = Capture {
                mesh: fit.mesh.clone(),
                ..capture
            };
            Ok((capture, Some(fit)))
        }
        None => Ok((capture, None)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn tetrahedron() -> Mesh {
        let positions = vec![
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(1.0, -1.0, -1.0),
            Vec3::new(-1.0, 1.0, -1.0),
            Vec3::new(-1.0, -1.0, 1.0),
        ];
        let triangles = vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]];
        Mesh {
            normals: area_weighted_normals(&positions, &triangles),
            positions,
            triangles,
        }
    }

    fn face_normal(m: &Mesh, t: usize) -> glam::DVec3 {
        let [a, b, c] = m.corners(t);
        (b - a).cross(c - a)
    }

    #[test]
    fn subdividing_keeps_the_surface_and_its_orientation() {
        let m = tetrahedron();
        let s = subdivide(&m);
        assert_eq!(s.triangles.len(), 16);
        // Four corners and six edge midpoints, each midpoint shared.
        assert_eq!(s.positions.len(), 10);
        assert_eq!(s.edge_table().boundary_count(), 0);
        let area = |m: &Mesh| {
            (0..m.triangles.len())
                .map(|t| m.triangle_area(t))
                .sum::<f64>()
        };
        assert!((area(&s) - area(&m)).abs() < 1e-9 * area(&m));
        for t in 0..s.triangles.len() {
            let parent = face_normal(&m, t / 4).normalize();
            let child = face_normal(&s, t).normalize();
            assert!(child.dot(parent) > 1.0 - 1e-9, "triangle {t}");
        }
    }

    #[test]
    fn the_step_solves_the_smoothed_normal_equations() {
        // A path of four vertices; data on the two ends only.
        let mesh = Mesh {
            positions: vec![Vec3::ZERO; 4],
            normals: vec![Vec3::Z; 4],
            triangles: vec![[0, 1, 2], [1, 3, 2]],
        };
        let edges = mesh.edge_table();
        let p = Pass {
            a: vec![4.0, 0.0, 0.0, 2.0],
            b: vec![-2.0, 0.0, 0.0, 1.0],
            c: vec![0.0; edges.len()],
            rms: 1.0,
            points: 4,
            cost: 1.0,
        };
        let d = step(&p, &edges);
        // The same system, dense.
        let median = 4.0;
        let (lambda, mu) = (SMOOTHNESS * median, 1e-3 * median);
        let mut m = nalgebra::DMatrix::<f64>::zeros(4, 4);
        for v in 0..4 {
            m[(v, v)] = p.a[v] + mu;
        }
        for &[u, v] in &edges.vertices {
            let (u, v) = (u as usize, v as usize);
            m[(u, u)] += lambda;
            m[(v, v)] += lambda;
            m[(u, v)] -= lambda;
            m[(v, u)] -= lambda;
        }
        let rhs = nalgebra::DVector::from_iterator(4, p.b.iter().map(|b| -b));
        let want = m.lu().solve(&rhs).expect("the system is positive definite");
        for v in 0..4 {
            let w = want[v].clamp(-MAX_STEP_PX, MAX_STEP_PX);
            assert!((d[v] - w).abs() < 1e-9, "vertex {v}: {} vs {w}", d[v]);
        }
        // The undetermined middle follows its neighbours.
        assert!(d[0] > 0.0 && d[3] < 0.0);
    }
}
