//! Maps one term at a time: a model in memory, or an encode's maps from
//! wherever it set them aside, so that the archive writer never needs
//! every map at once (its chunks are term-major: term k of every element
//! makes one term's chunks).

use super::{Geometry, Model};

/// The zstd level the archive writer compresses chunks at: 9 compresses
/// the demo's term chunks within 2 % of level 19 at a tenth of the time,
/// and decoding speed does not depend on the level. Here, beside the maps
/// the writer reads, so that an encode under a memory budget can size the
/// writer's contexts.
pub const CHUNK_ZSTD_LEVEL: i32 = 9;

/// One element's term in one channel, as the writer reads it.
#[derive(Debug, Clone, Copy)]
pub struct TermRef<'a> {
    /// The surface map: the element's texel rows.
    pub surface: &'a [f32],
    /// The view map on the full grid (`view_res²` cells), as a reader
    /// expands it.
    pub view: &'a [f32],
}

/// Term k of every element, `[element][channel]`: `None` where the element
/// holds fewer than k + 1 terms in that channel.
pub type TermMaps<'a> = [[Option<TermRef<'a>>; 3]];

/// Maps the writer can read term by term (each term read twice: once to
/// see what is stored and how finely, once to write it).
pub trait MapSource {
    /// The geometry the maps belong to.
    fn geometry(&self) -> &Geometry;
    /// The coarse level (empty: none).
    fn coarse(&self) -> &[[f32; 3]];
    /// Per element, the terms it holds per channel.
    fn counts(&self) -> &[[usize; 3]];
    /// Calls `f` with term `k` (0-based) of every element.
    fn with_term(
        &self,
        k: usize,
        f: &mut dyn FnMut(&TermMaps<'_>) -> std::io::Result<()>,
    ) -> std::io::Result<()>;
}

/// A model in memory as a [`MapSource`].
pub struct ModelSource<'m> {
    model: &'m Model,
    counts: Vec<[usize; 3]>,
}

impl<'m> ModelSource<'m> {
    /// The maps of `model`.
    pub fn new(model: &'m Model) -> ModelSource<'m> {
        ModelSource {
            model,
            counts: model.term_counts(),
        }
    }
}

impl MapSource for ModelSource<'_> {
    fn geometry(&self) -> &Geometry {
        &self.model.geometry
    }

    fn coarse(&self) -> &[[f32; 3]] {
        &self.model.coarse
    }

    fn counts(&self) -> &[[usize; 3]] {
        &self.counts
    }

    fn with_term(
        &self,
        k: usize,
        f: &mut dyn FnMut(&TermMaps<'_>) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        let term: Vec<[Option<TermRef>; 3]> = self
            .model
            .maps
            .iter()
            .map(|m| {
                m.channels.each_ref().map(|ts| {
                    ts.get(k).map(|t| TermRef {
                        surface: &t.surface,
                        view: &t.view,
                    })
                })
            })
            .collect();
        f(&term)
    }
}
