//! The progressive feed the clients share: the archive loader
//! ([`crate::client::loader`]: a file in pieces, HTTP ranges, or the stream
//! route with range fallback) on one thread, and on another the assembler
//! and the packing of each completed term into a staging buffer. The render
//! thread receives [`Update`]s and only records copies between frames.

use super::upload::{GeometryData, TermUpload, pack_term};
use crate::archive::{Assembler, Event};
use crate::client::loader::{self, LoadStatus, Progress, Source};
use std::sync::mpsc;

/// What the feed sends, in order.
#[derive(Debug)]
pub enum Update {
    /// The header: terms and bytes the archive declares.
    Head {
        /// Terms declared.
        terms: usize,
        /// File length declared.
        bytes: u64,
    },
    /// The geometry has arrived: allocate the model.
    Geometry {
        /// Buffers and layout.
        data: Box<GeometryData>,
        /// Bounding sphere (centre, radius).
        bounds: (glam::DVec3, f64),
        /// Bytes received so far.
        bytes: u64,
        /// What the manifest says of the capture's up direction.
        up: Option<[f32; 3]>,
        /// Where the manifest says to open.
        default_view: Option<crate::archive::DefaultView>,
    },
    /// Term `k` is complete; its slot (k − 1) packed for upload (none when
    /// the load holds fewer slots).
    Term {
        /// The term, 1-based.
        k: usize,
        /// The packed slots.
        uploads: Vec<TermUpload>,
        /// Bytes received so far.
        bytes: u64,
    },
    /// The loader's retries and end, as it reported them (a failure of the
    /// feed's own, such as a model too large for the device, as `Failed`).
    Status(LoadStatus),
}

/// The feed's own failure, reported as the loader's are.
fn failed(why: impl Into<String>) -> Update {
    Update::Status(LoadStatus::Failed(why.into()))
}

/// Starts the feed: up to `max_terms` terms (all with `None`) from `source`,
/// packed for `device` within `limits`. `wake` is called after each update
/// is sent (a window's event-loop proxy, say).
pub fn spawn(
    source: impl Source + 'static,
    max_terms: Option<usize>,
    device: wgpu::Device,
    limits: wgpu::Limits,
    wake: impl Fn() + Send + 'static,
) -> mpsc::Receiver<Update> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let progress = loader::spawn(source, max_terms);
        let send = |u: Update| {
            let ok = tx.send(u).is_ok();
            wake();
            ok
        };
        let mut asm = Assembler::default();
        let mut layout = None;
        let mut packed: Vec<bool> = Vec::new();
        // The geometry waits for the coarse chunk after it.
        let mut held = false;
        for p in progress {
            if held && !matches!(p, Progress::Event(_)) {
                // The coarse chunk never came (the load stopped after the
                // geometry): send the geometry alone.
                held = false;
                if !send_geometry(
                    &asm,
                    false,
                    max_terms,
                    &limits,
                    (&mut packed, &mut layout),
                    &send,
                ) {
                    return;
                }
            }
            let ok = match p {
                Progress::Event(ev) => {
                    let head = match &ev {
                        Event::Toc(h, _) => Some((h.terms as usize, h.file_len)),
                        _ => None,
                    };
                    // The geometry goes out with the coarse level when the
                    // archive has one (the chunk right after it).
                    let coarse_next = asm.header().is_some_and(|h| h.major >= 2)
                        && asm
                            .toc()
                            .get(2)
                            .is_some_and(|e| e.kind == crate::archive::format::KIND_COARSE);
                    let geometry = match &ev {
                        Event::Geometry(_) => !coarse_next,
                        Event::Coarse(_) => true,
                        _ => false,
                    };
                    if matches!(ev, Event::Geometry(_)) && coarse_next {
                        held = true;
                    }
                    if let Err(e) = asm.apply(ev) {
                        send(failed(e.to_string()));
                        return;
                    }
                    if let Some((terms, bytes)) = head
                        && !send(Update::Head { terms, bytes })
                    {
                        return;
                    }
                    if geometry {
                        held = false;
                        if !send_geometry(
                            &asm,
                            true,
                            max_terms,
                            &limits,
                            (&mut packed, &mut layout),
                            &send,
                        ) {
                            return;
                        }
                    }
                    true
                }
                Progress::TermComplete { k, bytes } => {
                    let (Some(l), Some(g)) = (layout.as_ref(), asm.geometry()) else {
                        send(failed(format!("term {k} before the geometry")));
                        return;
                    };
                    // Term k fills slot k − 1 and no other: the assembler
                    // keeps list position k − 1 for term k (zero maps where
                    // a channel skips a term), so no later term reaches back.
                    let mut uploads = Vec::with_capacity(1);
                    if k >= 1 && k - 1 < packed.len() && !packed[k - 1] {
                        match pack_term(&device, l, g, asm.maps(), k - 1) {
                            Ok(u) => uploads.push(u),
                            Err(e) => {
                                send(failed(e.to_string()));
                                return;
                            }
                        }
                        packed[k - 1] = true;
                    }
                    send(Update::Term { k, uploads, bytes })
                }
                Progress::Status(st) => send(Update::Status(st)),
            };
            if !ok {
                return;
            }
        }
    });
    rx
}

/// Sends the geometry's update (with the coarse level when `coarse`) and
/// keeps its layout and an empty slot table in `kept`; false when the feed
/// must stop (the receiver is gone, or the model does not fit the device).
fn send_geometry(
    asm: &Assembler,
    coarse: bool,
    max_terms: Option<usize>,
    limits: &wgpu::Limits,
    kept: (&mut Vec<bool>, &mut Option<super::layout::GpuLayout>),
    send: &impl Fn(Update) -> bool,
) -> bool {
    let Some(g) = asm.geometry() else {
        return true;
    };
    let colours = if coarse { asm.coarse() } else { &[] };
    match geometry_update(asm, g, colours, max_terms, limits) {
        Ok((data, bounds, bytes)) => {
            *kept.0 = vec![false; data.layout.layers as usize];
            *kept.1 = Some(data.layout.clone());
            let m = asm.manifest();
            send(Update::Geometry {
                data: Box::new(data),
                bounds,
                bytes,
                up: m.and_then(|m| m.up),
                default_view: m.and_then(|m| m.default_view.clone()),
            })
        }
        Err(e) => {
            send(failed(e));
            false
        }
    }
}

/// A bounding sphere: centre, radius.
type Sphere = (glam::DVec3, f64);

/// The geometry's buffers for the terms the load will hold, its bounding
/// sphere, and the bytes up to the first picture (geometry and coarse level).
fn geometry_update(
    asm: &Assembler,
    g: &crate::model::Geometry,
    coarse: &[[f32; 3]],
    max_terms: Option<usize>,
    limits: &wgpu::Limits,
) -> Result<(GeometryData, Sphere, u64), String> {
    let declared = asm.header().map_or(0, |h| h.terms as usize);
    let slots = max_terms.map_or(declared, |m| m.min(declared));
    // Version 2 archives store the disc cells only; version 1 every cell.
    let cells = match asm.header() {
        Some(h) if h.major < 2 => super::layout::ViewCells::Full,
        _ => super::layout::ViewCells::Disc,
    };
    let data =
        GeometryData::new(g, coarse, slots as u32, cells, limits).map_err(|e| e.to_string())?;
    let bytes = asm.header().map_or(0, |h| {
        crate::archive::format::prefix_end(h, asm.toc(), Some(0))
    });
    Ok((data, crate::render::bounding_sphere(g), bytes))
}
