//! The maps of a bounded encode, set aside term by term as the parts join
//! and read back by the writer one term at a time (the archive's chunks
//! are term-major), so that no step holds every map: a temporary file per
//! term for the channels that keep their own view maps; the channels that
//! share view maps keep their refitted surface maps and the codebook's
//! words in memory, which the codebook's refit needed anyway.

use super::codebook;
use super::{EncodeError, EncodeReport, Result};
use crate::model::{ElementMaps, Geometry, MapSource, Model, Term, TermMaps, TermRef};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};

/// An encode whose maps are set aside: its report, and the maps for the
/// archive writer (`archive::write_source`).
pub struct Streamed {
    /// How the encode went (no unfactored field: parts keep no samples).
    pub report: EncodeReport,
    /// The maps, term by term.
    pub maps: SpilledMaps,
}

impl Streamed {
    /// The model the maps make, read back whole (for tests and tools that
    /// need it in memory).
    pub fn into_model(self) -> Result<Model> {
        self.maps.into_model()
    }
}

fn spill_err(e: std::io::Error) -> EncodeError {
    EncodeError::Input(format!(
        "cannot set the maps aside in the temporary folder: {e}"
    ))
}

/// The join's side of the set-aside maps: files filled part by part.
pub(super) struct Spill {
    /// Channels whose view maps are shared (not set aside: the codebook's
    /// words and refitted surface maps stand for them).
    shared: [bool; 3],
    /// Per term, the file of its own-channel maps, element by element.
    files: Vec<BufWriter<File>>,
    counts: Vec<[usize; 3]>,
    buf: Vec<u8>,
}

impl Spill {
    pub(super) fn new(shared: [bool; 3]) -> Spill {
        Spill {
            shared,
            files: Vec::new(),
            counts: Vec::new(),
            buf: Vec::new(),
        }
    }

    /// The terms each element appended so far holds per channel.
    pub(super) fn counts(&self) -> &[[usize; 3]] {
        &self.counts
    }

    /// Sets the next elements' maps aside (in element order).
    pub(super) fn append(&mut self, maps: &[ElementMaps]) -> Result<()> {
        for m in maps {
            self.counts.push(m.channels.each_ref().map(Vec::len));
            for (c, terms) in m.channels.iter().enumerate() {
                if self.shared[c] {
                    continue;
                }
                for (k, t) in terms.iter().enumerate() {
                    while self.files.len() <= k {
                        self.files
                            .push(BufWriter::new(tempfile::tempfile().map_err(spill_err)?));
                    }
                    self.buf.clear();
                    for v in [&t.surface, &t.view] {
                        self.buf.extend_from_slice(&(v.len() as u32).to_le_bytes());
                        for x in v.iter() {
                            self.buf.extend_from_slice(&x.to_le_bytes());
                        }
                    }
                    self.files[k].write_all(&self.buf).map_err(spill_err)?;
                }
            }
        }
        Ok(())
    }

    /// The maps for the writer: `words[k][c]` the codewords of term k in
    /// shared channel c on the full view grid, `sh[e][c]` each element's
    /// refitted surface maps and codeword indices.
    pub(super) fn finish(
        self,
        geometry: Geometry,
        coarse: Vec<[f32; 3]>,
        words: Vec<[Vec<Vec<f32>>; 3]>,
        sh: Vec<[codebook::Shared; 3]>,
    ) -> Result<SpilledMaps> {
        let files = self
            .files
            .into_iter()
            .map(|w| w.into_inner().map_err(|e| spill_err(e.into_error())))
            .collect::<Result<Vec<File>>>()?;
        if self.counts.len() != geometry.elements.len()
            || (self.shared.contains(&true) && sh.len() != self.counts.len())
        {
            return Err(EncodeError::Input(
                "the maps set aside do not cover the capture's elements".into(),
            ));
        }
        Ok(SpilledMaps {
            geometry,
            coarse,
            counts: self.counts,
            shared: self.shared,
            files,
            words,
            sh,
        })
    }
}

/// Maps set aside by a bounded encode, a [`MapSource`] for the writer.
pub struct SpilledMaps {
    geometry: Geometry,
    coarse: Vec<[f32; 3]>,
    counts: Vec<[usize; 3]>,
    shared: [bool; 3],
    files: Vec<File>,
    words: Vec<[Vec<Vec<f32>>; 3]>,
    sh: Vec<[codebook::Shared; 3]>,
}

impl SpilledMaps {
    /// Term `k` of the channels set aside: the values, and per element and
    /// channel the ranges of its surface and view maps in them.
    #[allow(clippy::type_complexity)]
    fn read_own(
        &self,
        k: usize,
    ) -> std::io::Result<(Vec<f32>, Vec<[Option<(usize, usize, usize)>; 3]>)> {
        let mut vals = Vec::new();
        let mut at = Vec::with_capacity(self.counts.len());
        let Some(mut f) = self.files.get(k) else {
            return Ok((vals, vec![[None; 3]; self.counts.len()]));
        };
        f.seek(SeekFrom::Start(0))?;
        let mut r = BufReader::with_capacity(1 << 20, f);
        let mut bytes = Vec::new();
        let mut read_vec = |vals: &mut Vec<f32>| -> std::io::Result<usize> {
            let mut n = [0u8; 4];
            r.read_exact(&mut n)?;
            let n = u32::from_le_bytes(n) as usize;
            bytes.resize(4 * n, 0);
            r.read_exact(&mut bytes)?;
            vals.extend(
                bytes
                    .chunks_exact(4)
                    .map(|x| f32::from_le_bytes([x[0], x[1], x[2], x[3]])),
            );
            Ok(n)
        };
        for counts in &self.counts {
            let mut here = [None; 3];
            for c in 0..3 {
                if self.shared[c] || k >= counts[c] {
                    continue;
                }
                let start = vals.len();
                let surface = read_vec(&mut vals)?;
                let view = read_vec(&mut vals)?;
                here[c] = Some((start, surface, view));
            }
            at.push(here);
        }
        Ok((vals, at))
    }

    fn into_model(self) -> Result<Model> {
        let terms = self
            .counts
            .iter()
            .flat_map(|c| c.iter().copied())
            .max()
            .unwrap_or(0);
        let mut maps = vec![ElementMaps::default(); self.counts.len()];
        for k in 0..terms {
            self.with_term(k, &mut |term| {
                for (m, t) in maps.iter_mut().zip(term) {
                    for c in 0..3 {
                        if let Some(t) = t[c] {
                            m.channels[c].push(Term {
                                surface: t.surface.to_vec(),
                                view: t.view.to_vec(),
                            });
                        }
                    }
                }
                Ok(())
            })
            .map_err(spill_err)?;
        }
        Ok(Model {
            geometry: self.geometry,
            maps,
            coarse: self.coarse,
        })
    }
}

impl MapSource for SpilledMaps {
    fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    fn coarse(&self) -> &[[f32; 3]] {
        &self.coarse
    }

    fn counts(&self) -> &[[usize; 3]] {
        &self.counts
    }

    fn with_term(
        &self,
        k: usize,
        f: &mut dyn FnMut(&TermMaps<'_>) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        let (vals, at) = self.read_own(k)?;
        let broken = || std::io::Error::other("a shared map names a codeword the codebook lacks");
        let mut term: Vec<[Option<TermRef>; 3]> = Vec::with_capacity(self.counts.len());
        for (e, here) in at.iter().enumerate() {
            let mut refs = [None; 3];
            for c in 0..3 {
                if k >= self.counts[e][c] {
                    continue;
                }
                refs[c] = Some(if self.shared[c] {
                    let s = &self.sh[e][c];
                    let word = *s.word.get(k).ok_or_else(broken)?;
                    TermRef {
                        surface: s.surface.get(k).ok_or_else(broken)?,
                        view: self
                            .words
                            .get(k)
                            .and_then(|w| w[c].get(word as usize))
                            .ok_or_else(broken)?,
                    }
                } else {
                    let (start, ns, nv) = here[c].ok_or_else(broken)?;
                    TermRef {
                        surface: &vals[start..start + ns],
                        view: &vals[start + ns..start + ns + nv],
                    }
                });
            }
            term.push(refs);
        }
        f(&term)
    }
}
