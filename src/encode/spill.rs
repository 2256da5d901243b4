//! The maps of a bounded encode, set aside term by term as the parts join
//! and read back by the writer one term at a time (the archive's chunks
//! are term-major), so that no step holds every map: a temporary file per
//! term for the channels that keep their own view maps; the channels that
//! share view maps keep their refitted surface maps and the codebook's
//! words in memory, and their factors go to a file of their own that the
//! codebook's passes read back a piece at a time ([`SetAsideBases`]).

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

/// The factors of the channels that share view maps, set aside element by
/// element as the parts join and read back a piece at a time by each of
/// the codebook's passes ([`codebook::share_views`]): what a bounded
/// encode would otherwise hold for every element at once (0.9 GB on
/// `scenes/blob-50k`).
pub(super) struct SetAsideBases {
    file: std::sync::Mutex<BufReader<File>>,
    writer: Option<BufWriter<File>>,
    /// Byte offset of each element's record, and the end.
    offsets: Vec<u64>,
    piece: usize,
    buf: Vec<u8>,
}

impl SetAsideBases {
    /// An empty file; `piece` elements are read back at a time.
    pub(super) fn new(piece: usize) -> Result<SetAsideBases> {
        let file = tempfile::tempfile().map_err(spill_err)?;
        let reader = file.try_clone().map_err(spill_err)?;
        Ok(SetAsideBases {
            file: std::sync::Mutex::new(BufReader::new(reader)),
            writer: Some(BufWriter::new(file)),
            offsets: vec![0],
            piece: piece.max(1),
            buf: Vec::new(),
        })
    }

    /// Sets the next elements' factors aside (in element order): per
    /// channel the surface and then the view vectors, each a count and
    /// then per vector its length and its values, little-endian.
    pub(super) fn append(&mut self, bases: &[[codebook::Basis; 3]]) -> Result<()> {
        let Some(w) = self.writer.as_mut() else {
            return Err(EncodeError::Input(
                "the codebook's factors were appended to after being read".into(),
            ));
        };
        for b in bases {
            self.buf.clear();
            for ch in b {
                for vs in [&ch.surface, &ch.view] {
                    self.buf.extend_from_slice(&(vs.len() as u32).to_le_bytes());
                    for v in vs {
                        self.buf.extend_from_slice(&(v.len() as u32).to_le_bytes());
                        for x in v {
                            self.buf.extend_from_slice(&x.to_le_bytes());
                        }
                    }
                }
            }
            w.write_all(&self.buf).map_err(spill_err)?;
            let end = self.offsets.last().copied().unwrap_or(0) + self.buf.len() as u64;
            self.offsets.push(end);
        }
        Ok(())
    }

    /// Ends the writing: what follows reads.
    pub(super) fn close(&mut self) -> Result<()> {
        if let Some(mut w) = self.writer.take() {
            w.flush().map_err(spill_err)?;
        }
        self.buf = Vec::new();
        Ok(())
    }
}

impl codebook::BasisSource for SetAsideBases {
    fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    fn piece_len(&self) -> usize {
        self.piece
    }

    fn piece(
        &self,
        range: std::ops::Range<usize>,
    ) -> Result<std::borrow::Cow<'_, [[codebook::Basis; 3]]>> {
        let (from, to) = (self.offsets[range.start], self.offsets[range.end]);
        let mut bytes = vec![0u8; (to - from) as usize];
        {
            let mut f = self
                .file
                .lock()
                .map_err(|_| EncodeError::Input("the codebook's factor file is poisoned".into()))?;
            f.seek(SeekFrom::Start(from)).map_err(spill_err)?;
            f.read_exact(&mut bytes).map_err(spill_err)?;
        }
        let mut at = 0usize;
        let mut word = || -> Result<u32> {
            let b = bytes
                .get(at..at + 4)
                .ok_or_else(|| EncodeError::Input("the codebook's factor file is short".into()))?;
            at += 4;
            Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        };
        let mut out = Vec::with_capacity(range.len());
        for _ in range {
            let mut channel = || -> Result<codebook::Basis> {
                let mut two = [Vec::new(), Vec::new()];
                for vs in &mut two {
                    let n = word()? as usize;
                    *vs = (0..n)
                        .map(|_| {
                            let len = word()? as usize;
                            (0..len).map(|_| word().map(f32::from_bits)).collect()
                        })
                        .collect::<Result<Vec<Vec<f32>>>>()?;
                }
                let [surface, view] = two;
                Ok(codebook::Basis { surface, view })
            };
            out.push([channel()?, channel()?, channel()?]);
        }
        Ok(std::borrow::Cow::Owned(out))
    }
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
        // The file holds the term's values and a length before each map:
        // room for all of them at once, where growing by doubling would
        // hold up to three times the values while it grew.
        vals.reserve_exact(f.metadata()?.len() as usize / 4);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode::codebook::{Basis, BasisSource, share_views};
    use crate::encode::rng::Lcg;

    /// Elements of 5 to 12 rows, 3 factored terms over 16 cells in the two
    /// chroma channels, luma left out (its own view maps).
    fn bases(n: usize) -> Vec<[Basis; 3]> {
        let mut rng = Lcg(7);
        let mut draw = |len: usize| -> Vec<f32> {
            (0..len)
                .map(|_| (rng.next_53() as f64 / (1u64 << 53) as f64 - 0.3) as f32)
                .collect()
        };
        (0..n)
            .map(|e| {
                let rows = 5 + e % 8;
                std::array::from_fn(|c| {
                    if c == 0 {
                        Basis {
                            surface: Vec::new(),
                            view: Vec::new(),
                        }
                    } else {
                        Basis {
                            surface: (0..3).map(|_| draw(rows)).collect(),
                            view: (0..3).map(|_| draw(16)).collect(),
                        }
                    }
                })
            })
            .collect()
    }

    #[test]
    fn the_codebook_from_factors_set_aside_is_the_codebook_from_memory() -> Result<()> {
        let held = bases(23);
        let keep: Vec<[usize; 3]> = (0..23).map(|e| [0, 1 + e % 2, 2]).collect();
        let mut file = SetAsideBases::new(4)?;
        // Appended in uneven pieces, read back in pieces of four.
        file.append(&held[..9])?;
        file.append(&held[9..])?;
        file.close()?;
        assert_eq!(file.len(), 23);
        let back = file.piece(5..11)?;
        for (a, b) in back.iter().zip(&held[5..11]) {
            for c in 0..3 {
                assert_eq!(a[c].surface, b[c].surface);
                assert_eq!(a[c].view, b[c].view);
            }
        }
        let sizes = [0, 3, 2];
        let (books_m, sh_m) = share_views(&held, &keep, sizes, 5, 11)?;
        let (books_f, sh_f) = share_views(&file, &keep, sizes, 5, 11)?;
        assert_eq!(books_m.len(), 2);
        for (a, b) in books_m.iter().zip(&books_f) {
            for c in 0..3 {
                assert_eq!(a[c].words, b[c].words);
            }
        }
        let mut words = 0;
        for (a, b) in sh_m.iter().zip(&sh_f) {
            for c in 0..3 {
                assert_eq!(a[c].word, b[c].word);
                assert_eq!(a[c].surface, b[c].surface);
                words += a[c].word.len();
            }
        }
        // Every kept chroma term of every element got a word.
        assert_eq!(words, keep.iter().map(|k| k[1] + k[2]).sum::<usize>());
        // A file short of elements is an error, not a shorter codebook.
        let mut short = SetAsideBases::new(4)?;
        short.append(&held[..20])?;
        short.close()?;
        assert!(share_views(&short, &keep, sizes, 5, 11).is_err());
        Ok(())
    }
}
