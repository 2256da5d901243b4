//! The model assembler: decoder events in, a [`Model`] out, holding after
//! each complete term exactly the terms complete so far (spec: *Assembling
//! the model*).

use super::chunks::{GeometryChunk, TermChunk};
use super::decode::Event;
use super::format::*;
use super::{ArchiveError, Manifest, Result};
use crate::model::{ElementMaps, Geometry, Model, Term};

/// How far a read got.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Status {
    /// Terms complete (every group decoded).
    pub complete_terms: usize,
    /// Terms the archive declares.
    pub declared_terms: usize,
    /// Bytes of the complete prefix: the end of the last chunk read.
    pub prefix_bytes: u64,
    /// Bytes the archive declares.
    pub declared_bytes: u64,
    /// Why reading stopped early, if it did.
    pub stopped: Option<String>,
}

/// Builds a [`Model`] from decoder events; after each complete term the
/// model holds that many terms.
#[derive(Default)]
pub struct Assembler {
    manifest: Option<Manifest>,
    header: Option<Header>,
    toc: Vec<TocEntry>,
    geometry: Option<Geometry>,
    groups: Vec<Vec<u32>>,
    group_elements: Vec<Vec<u32>>,
    maps: Vec<ElementMaps>,
    /// Terms each element has per channel (presence bits set so far); a
    /// list in `maps` is longer where a channel skipped a term.
    present: Vec<[u32; 3]>,
    coarse: Vec<[f32; 3]>,
    /// Term under assembly: per element and channel, surface values and presence.
    pending: Vec<[Option<Term>; 3]>,
    pending_groups: usize,
    complete_terms: usize,
}

impl Assembler {
    /// The header, once read.
    pub fn header(&self) -> Option<&Header> {
        self.header.as_ref()
    }

    /// The manifest, once read.
    pub fn manifest(&self) -> Option<&Manifest> {
        self.manifest.as_ref()
    }

    /// The table of contents, once read.
    pub fn toc(&self) -> &[TocEntry] {
        &self.toc
    }

    /// Terms complete (every group of them decoded).
    pub fn complete_terms(&self) -> usize {
        self.complete_terms
    }

    /// Applies one event.
    pub fn apply(&mut self, ev: Event) -> Result<()> {
        match ev {
            Event::Toc(h, toc) => {
                self.header = Some(h);
                self.toc = toc;
            }
            Event::Manifest(m) => {
                if colour_space_from_name(&m.colour_space).is_none() {
                    return Err(ArchiveError::corrupt(
                        "manifest chunk",
                        format!("unknown colour space {:?}", m.colour_space),
                    ));
                }
                self.manifest = Some(*m);
            }
            Event::Geometry(chunk) => {
                let GeometryChunk {
                    geometry: mut g,
                    places,
                    views,
                } = *chunk;
                let layout = super::layout::Layout::new(&g);
                // The stored places repeat what the layout rules give (spec:
                // *Atlas*, *View groups*); a reader that trusts them must find them so.
                if let Some(t) = (0..places.len()).find(|&t| places[t] != layout.places[t]) {
                    return Err(ArchiveError::corrupt(
                        "geometry chunk",
                        format!(
                            "triangle {t}: atlas place {:?}, the layout rules give {:?}",
                            places[t], layout.places[t]
                        ),
                    ));
                }
                if let Some(e) = (0..views.len()).find(|&e| views[e].group != layout.views[e].group)
                {
                    return Err(ArchiveError::corrupt(
                        "geometry chunk",
                        format!(
                            "element {e}: view group {}, but its largest triangle's class is {}",
                            views[e].group, layout.views[e].group
                        ),
                    ));
                }
                let mut groups = vec![Vec::new(); g.size_classes.len()];
                for (t, &c) in g.triangle_class.iter().enumerate() {
                    groups[c as usize].push(t as u32);
                }
                let mut ge = vec![Vec::new(); g.size_classes.len()];
                for (e, v) in views.iter().enumerate() {
                    ge[v.group as usize].push(e as u32);
                }
                for (e, v) in views.iter().enumerate() {
                    if ge[v.group as usize].get(v.rank as usize) != Some(&(e as u32)) {
                        return Err(ArchiveError::corrupt(
                            "geometry chunk",
                            format!(
                                "element {e}: view rank {} is not its place in group {}",
                                v.rank, v.group
                            ),
                        ));
                    }
                }
                self.maps = vec![ElementMaps::default(); g.elements.len()];
                self.present = vec![[0; 3]; g.elements.len()];
                self.pending = vec![Default::default(); g.elements.len()];
                self.groups = groups;
                self.group_elements = ge;
                // The manifest comes first in every archive; it names the channels.
                g.colour = self
                    .manifest
                    .as_ref()
                    .and_then(|m| colour_space_from_name(&m.colour_space))
                    .unwrap_or_default();
                self.geometry = Some(g);
            }
            Event::Term(tc) => self.apply_term(*tc)?,
            Event::Coarse(c) => self.coarse = c,
            Event::Skipped(_) | Event::End => {}
        }
        Ok(())
    }

    fn apply_term(&mut self, tc: TermChunk) -> Result<()> {
        let Some(g) = &self.geometry else {
            return Err(ArchiveError::corrupt(
                "term chunk",
                "arrived before the geometry",
            ));
        };
        let name = || format!("term {} group {} chunk", tc.term, tc.group);
        if tc.term as usize != self.complete_terms + 1 {
            return Err(ArchiveError::corrupt(
                name(),
                format!("expected term {}", self.complete_terms + 1),
            ));
        }
        let n2 = (g.view_res * g.view_res) as usize;
        let group = tc.group as usize;
        for (k, (mask, maps)) in tc.views.into_iter().enumerate() {
            let e = self.group_elements[group][k] as usize;
            for (ch, view) in maps.into_iter().enumerate() {
                if mask & (1 << ch) != 0 {
                    let rows = g.elements[e].rows as usize;
                    let slot = &mut self.pending[e][ch];
                    match slot {
                        Some(t) => t.view = view,
                        None => {
                            *slot = Some(Term {
                                surface: vec![0.0; rows],
                                view,
                            })
                        }
                    }
                }
            }
            debug_assert!(n2 > 0);
        }
        for (rank, patch) in tc.patches.into_iter().enumerate() {
            let t = self.groups[group][rank] as usize;
            for (slot, chans) in patch.into_iter().enumerate() {
                let e = g.triangle_elements[t][slot];
                // A degenerate triangle names an element in two slots; its
                // rows come from the lowest slot's patch, the one the
                // renderers evaluate (spec: *Assembling the model*).
                if e == u32::MAX || g.triangle_elements[t][..slot].contains(&e) {
                    continue;
                }
                let el = &g.elements[e as usize];
                let off = el.texel_offsets[g.triangle_slots[t][slot] as usize] as usize;
                for (ch, vals) in chans.into_iter().enumerate() {
                    let rows = el.rows as usize;
                    let p = &mut self.pending[e as usize][ch];
                    let term = p.get_or_insert_with(|| Term {
                        surface: vec![0.0; rows],
                        view: Vec::new(),
                    });
                    term.surface[off..off + vals.len()].copy_from_slice(&vals);
                }
            }
        }
        self.pending_groups += 1;
        if self.pending_groups == g.size_classes.len() {
            // The term is complete: keep the channels whose view maps were
            // present. Term numbers are global (spec: *Assembling the
            // model*): a channel that skipped earlier terms gets zero maps
            // in their places, so that list position k − 1 is term k.
            let k = self.complete_terms + 1;
            for (e, pend) in self.pending.iter_mut().enumerate() {
                for ch in 0..3 {
                    if let Some(t) = pend[ch].take() {
                        if t.view.len() == n2 {
                            let list = &mut self.maps[e].channels[ch];
                            let rows = g.elements[e].rows as usize;
                            while list.len() + 1 < k {
                                list.push(Term {
                                    surface: vec![0.0; rows],
                                    view: vec![0.0; n2],
                                });
                            }
                            list.push(t);
                            self.present[e][ch] += 1;
                        }
                    }
                }
            }
            self.pending_groups = 0;
            self.complete_terms += 1;
        }
        Ok(())
    }

    /// The geometry, once read (its colour space set by the manifest).
    pub fn geometry(&self) -> Option<&Geometry> {
        self.geometry.as_ref()
    }

    /// The coarse level's colour per vertex (empty until its chunk, or without one).
    pub fn coarse(&self) -> &[[f32; 3]] {
        &self.coarse
    }

    /// Each element's complete terms so far, indexed like the geometry's
    /// elements: position k − 1 of a channel's list is term k (zero maps
    /// where the channel lacks term k but has a later one).
    pub fn maps(&self) -> &[ElementMaps] {
        &self.maps
    }

    /// Terms each element has so far per channel (its presence bits set):
    /// what the manifest's `terms_per_element` counts.
    pub fn present_counts(&self) -> &[[u32; 3]] {
        &self.present
    }

    /// The model with the complete terms so far (`None` before the geometry).
    pub fn model(&self) -> Option<Model> {
        Some(Model {
            geometry: self.geometry.clone()?,
            maps: self.maps.clone(),
            coarse: self.coarse.clone(),
        })
    }

    /// Consumes the assembler into its model.
    pub fn into_model(self) -> Option<Model> {
        Some(Model {
            geometry: self.geometry?,
            maps: self.maps,
            coarse: self.coarse,
        })
    }
}
