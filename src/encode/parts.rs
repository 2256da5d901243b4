//! Encoding in parts: the elements in contiguous ranges, each range
//! sampled (only its triangles), resampled and factored on its own, then
//! joined by what is global — the brightness classes, the shared view
//! maps, the coarse level — into the model one whole encode gives, bit for
//! bit. In one process the ranges are batches sized to a memory budget
//! ([`encode_bounded`]); across machines they are shards, each written to
//! a part file ([`encode_shard`]) that [`merge`] joins.
//!
//! A part file is self-describing: `LFMPART1`, a little-endian u32 length,
//! a JSON header (format version, the capture's and the options' digests,
//! shard index and count, element range, and whatever the caller adds),
//! then a zstd frame of the part's numbers in a fixed little-endian order.
//! A part is only ever read back by the same version of lfm that wrote it.

use super::element::FactoredElement;
use super::pipeline::{
    ElementMeta, Frame, Global, JOIN_PIECE, Part, factor_range, finish_streamed,
};
use super::sample::{Survey, SurveyData};
use super::spill::Streamed;
use super::{EncodeError, Options, PoseCorrection, Result, RowError, codebook::Basis};
use crate::capture::{Capture, Mesh};
use glam::Vec3;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Duration;

const MAGIC: &[u8; 8] = b"LFMPART1";
const SURVEY_MAGIC: &[u8; 8] = b"LFMSURV1";

/// The survey file's name in a folder of parts.
pub const SURVEY_FILE: &str = "survey.lfmsurvey";
const VERSION: u32 = 1;

/// What a part file says of itself.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PartHeader {
    /// The part format's version.
    pub version: u32,
    /// The crate version that wrote it.
    pub generator: String,
    /// Digest of the capture (mesh bytes, cameras, photo sizes).
    pub capture: String,
    /// Digest of the encode options.
    pub options: String,
    /// This shard's index, from 0.
    pub shard: usize,
    /// How many shards the encode has.
    pub shards: usize,
    /// The elements it factored.
    pub elements: [usize; 2],
    /// Elements in all.
    pub element_count: usize,
    /// CRC-32C of the compressed body, so that a damaged file is named.
    pub body_crc32c: u32,
    /// Anything the caller stores with it (the command line, say).
    pub extra: serde_json::Value,
}

/// One shard's work, ready to be written.
pub struct Shard {
    /// Its header.
    pub header: PartHeader,
    global: Global,
    part: Part,
}

/// A digest of a capture as the encoder reads it: the mesh file's bytes,
/// every camera, and the size of every photo file.
pub fn capture_digest(capture: &Capture) -> Result<String> {
    let mesh = std::fs::read(&capture.mesh_path)
        .map_err(|e| crate::capture::CaptureError::io(&capture.mesh_path, e))?;
    let mut h = crc32c::crc32c(&mesh);
    // Not the paths: the shards and the merge may see the capture mounted
    // at different places.
    for c in capture.cameras() {
        let len = std::fs::metadata(&c.image_path)
            .map_err(|e| crate::capture::CaptureError::io(&c.image_path, e))?
            .len();
        let file = c
            .image_path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned());
        let text = format!(
            "{} {file:?} {len} {}x{} {} {} {} {} {:?} {:?} {:?}",
            c.name,
            c.width,
            c.height,
            c.fx,
            c.fy,
            c.cx,
            c.cy,
            c.rotation,
            c.translation,
            c.distortion
        );
        h = crc32c::crc32c_append(h, text.as_bytes());
    }
    Ok(format!("{h:08x}-{}", capture.train.len()))
}

/// A digest of the options an encode's output depends on (not whether it
/// shows progress).
pub fn options_digest(opts: &Options) -> String {
    let mut o = opts.clone();
    o.progress = false;
    format!("{:08x}", crc32c::crc32c(format!("{o:?}").as_bytes()))
}

/// Contiguous element ranges of about equal factoring work (texel rows ×
/// view cells), one per shard.
fn shard_ranges(frame: &Frame, shards: usize) -> Vec<Range<usize>> {
    let work: Vec<f64> = frame.elements.iter().map(|e| e.rows as f64 + 1.0).collect();
    let total: f64 = work.iter().sum();
    let mut out = Vec::with_capacity(shards);
    let (mut start, mut acc) = (0, 0.0);
    for (e, w) in work.iter().enumerate() {
        acc += w;
        let i = out.len();
        if i + 1 < shards && acc >= total * (i + 1) as f64 / shards as f64 {
            out.push(start..e + 1);
            start = e + 1;
        }
    }
    while out.len() < shards {
        out.push(start..work.len());
        start = work.len();
    }
    out
}

fn check_parts_options(opts: &Options) -> Result<()> {
    if opts.refit.iterations > 0 {
        return Err(EncodeError::Options(
            "the fit through the renderer (--refit) reads every photo against the whole model: it runs in a whole encode only".into(),
        ));
    }
    Ok(())
}

/// Encodes shard `shard` of `shards`: the survey of every photo (read
/// from `survey_dir`'s survey file when [`write_survey`] left one there),
/// the samples of its elements' triangles only, their factoring.
pub fn encode_shard(
    capture: &Capture,
    opts: &Options,
    shard: usize,
    shards: usize,
    survey_dir: Option<&Path>,
    extra: serde_json::Value,
) -> Result<Shard> {
    opts.check()?;
    check_parts_options(opts)?;
    if shards == 0 || shard >= shards {
        return Err(EncodeError::Options(format!(
            "shard {shard} of {shards}: the index must be below the count"
        )));
    }
    let survey = match survey_dir
        .map(|d| d.join(SURVEY_FILE))
        .filter(|p| p.is_file())
    {
        Some(path) => read_survey(&path, capture, opts)?,
        None => Survey::new(capture, opts)?,
    };
    let (mesh, tps, back_sides) = survey.mesh();
    let frame = Frame::from_mesh(mesh, tps, back_sides, opts);
    let range = shard_ranges(&frame, shards)[shard].clone();
    let sampled = survey.sample(capture, opts, &frame.triangles_of(&range))?;
    let global = Global::of(&sampled);
    let part = factor_range(&frame, &sampled, opts, range.clone())?;
    Ok(Shard {
        header: PartHeader {
            version: VERSION,
            generator: format!("lfm {}", env!("CARGO_PKG_VERSION")),
            capture: capture_digest(capture)?,
            options: options_digest(opts),
            shard,
            shards,
            elements: [range.start, range.end],
            element_count: frame.elements.len(),
            body_crc32c: 0,
            extra,
        },
        global,
        part,
    })
}

/// How a bounded encode went: its batches, and the threads each phase
/// ran on (see [`threads_within`]).
#[derive(Debug, Clone, Copy)]
pub struct Bounded {
    /// How many batches of elements it was sampled and factored in.
    pub batches: usize,
    /// The survey's and the sampling's threads, each with a decoded photo.
    pub sample_threads: usize,
    /// The threads the archive writer should compress on, each with a
    /// zstd context.
    pub writer_threads: usize,
}

/// Encodes in batches of elements whose samples fit `budget` bytes beside
/// what every batch keeps (the survey, the factors found so far): the same
/// model as [`super::encode`], with the photos read once per batch more.
/// Returns the encode and how it was bounded; refuses a budget that
/// cannot hold the kept part and one element's samples, naming the size.
pub fn encode_bounded(
    capture: &Capture,
    opts: &Options,
    budget: u64,
) -> Result<(Streamed, Bounded)> {
    opts.check()?;
    check_parts_options(opts)?;
    let cores = rayon::current_num_threads();
    let sample_threads = sampling_threads(capture, budget);
    // The whole encode on those threads: mimalloc returns a block freed
    // by another thread only when its owner allocates again, so a pool
    // that samples and then idles would keep the batches' samples.
    on_threads(sample_threads, || {
        bounded_on(capture, opts, budget, sample_threads, cores)
    })?
}

/// Runs `f` on `n` threads: on the current pool when it has that many,
/// else on a pool of its own.
pub fn on_threads<R: Send>(n: usize, f: impl FnOnce() -> R + Send) -> Result<R> {
    if n == rayon::current_num_threads() {
        return Ok(f());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| EncodeError::Input(format!("cannot start {n} threads: {e}")))?;
    Ok(pool.install(f))
}

/// The threads a bounded encode samples on under `budget`: as many as
/// let each one's decoded photo and heap take a quarter of it (see
/// [`threads_within`]), from the current pool's. A caller that decodes
/// photos before the encode (the mesh fit) runs it on as many.
pub fn sampling_threads(capture: &Capture, budget: u64) -> usize {
    threads_within(
        budget,
        photo_thread_bytes(capture) + THREAD_HEAP_BYTES,
        rayon::current_num_threads(),
    )
}

fn bounded_on(
    capture: &Capture,
    opts: &Options,
    budget: u64,
    sample_threads: usize,
    cores: usize,
) -> Result<(Streamed, Bounded)> {
    let survey = Survey::new(capture, opts)?;
    let (mesh, tps, back_sides) = survey.mesh();
    let frame = Frame::from_mesh(mesh, tps, back_sides, opts);
    let kept = kept_bytes(&frame, opts);
    let element_bytes = &kept.per_element[..];
    let photo = photo_thread_bytes(capture);
    // What every phase keeps, on one thread; each thread more adds its
    // photo and heap (sampling) or its zstd context (writing).
    let base1 =
        PROCESS_BYTES + survey_bytes(&survey, mesh) + frame.elements.len() as u64 * 160 + photo;
    let sample_bytes: Vec<u64> = (0..mesh.triangles.len())
        .map(|t| survey.sets[t] as u64 * triangle_sample_bytes(tps[t]))
        .collect();
    let largest = frame
        .elements
        .iter()
        .zip(element_bytes)
        .map(|(el, &own)| {
            own + el
                .triangles
                .iter()
                .map(|&t| sample_bytes[t as usize])
                .sum::<u64>()
        })
        .max()
        .unwrap_or(0);
    let votes = slack(vote_bytes(&survey, tps) + survey_bytes(&survey, mesh) + photo);
    let context = writer_thread_bytes(&frame, tps, opts);
    // The join and the writer hold no decoded photo.
    let join = ((kept.streamed + base1 - photo) as f64 * JOIN_SLACK) as u64 + context;
    let need = slack(base1 + largest).max(votes).max(join);
    if need > budget {
        return Err(EncodeError::Options(format!(
            "a memory budget of {} is too small for this capture: it needs at least {} ({need} bytes: {} for the largest element's samples and factors, {} for the survey's votes, {} for joining the maps and writing)",
            human(budget),
            human(need),
            human(base1 + largest),
            human(votes),
            human(join)
        )));
    }
    // Threads beyond the first from what the budget has over that need,
    // half for the sampling's and half for the writer's, so that a budget
    // at the need it names is never refused for the threads it would buy.
    let spare = (budget - need) / 2;
    let sample_threads =
        sample_threads.min(1 + (spare / slack(photo + THREAD_HEAP_BYTES)) as usize);
    let writer_threads = threads_within(budget, context, cores).min(1 + (spare / context) as usize);
    let base = base1 + (sample_threads as u64 - 1) * (photo + THREAD_HEAP_BYTES);
    let kept = slack(base);
    let room = budget - kept;
    // Greedy contiguous batches: a batch's triangles counted once.
    let mut batches = Vec::new();
    let mut in_batch = vec![false; mesh.triangles.len()];
    let mut touched: Vec<u32> = Vec::new();
    let (mut start, mut used) = (0usize, 0u64);
    for (e, el) in frame.elements.iter().enumerate() {
        let cost = |in_batch: &[bool]| {
            slack(
                element_bytes[e]
                    + el.triangles
                        .iter()
                        .filter(|&&t| !in_batch[t as usize])
                        .map(|&t| sample_bytes[t as usize])
                        .sum::<u64>(),
            )
        };
        let mut add = cost(&in_batch);
        if used + add > room && e > start {
            batches.push(start..e);
            for &t in &touched {
                in_batch[t as usize] = false;
            }
            touched.clear();
            start = e;
            used = 0;
            add = cost(&in_batch);
        }
        used += add;
        for &t in &el.triangles {
            if !in_batch[t as usize] {
                in_batch[t as usize] = true;
                touched.push(t);
            }
        }
    }
    batches.push(start..frame.elements.len());
    let streamed = on_threads(sample_threads, || {
        run_batches(capture, opts, &survey, &frame, &batches)
    })??;
    Ok((
        streamed,
        Bounded {
            batches: batches.len(),
            sample_threads,
            writer_threads,
        },
    ))
}

/// The threads a bounded phase runs on: the pool's, but no more than let
/// the threads' own buffers (`per_thread` bytes each: a decoded photo, a
/// zstd context) take a quarter of `budget`, and at least one. Otherwise
/// those buffers are a floor under any budget that grows with the cores
/// (on 16 cores writing blob-50k holds 1.5 GiB of zstd contexts; sampling
/// 45 MP photos 16 GiB of decoded photos), where the time they save is a
/// share of one phase. The archive does not depend on the count: every
/// parallel step collects in order.
pub fn threads_within(budget: u64, per_thread: u64, cores: usize) -> usize {
    ((budget / 4 / per_thread.max(1)) as usize).clamp(1, cores.max(1))
}

/// Encodes in `n` batches of about equal factoring work, as
/// [`encode_bounded`] does under a budget: the same model as a whole
/// encode.
pub fn encode_batches(capture: &Capture, opts: &Options, n: usize) -> Result<Streamed> {
    opts.check()?;
    check_parts_options(opts)?;
    let survey = Survey::new(capture, opts)?;
    let (mesh, tps, back_sides) = survey.mesh();
    let frame = Frame::from_mesh(mesh, tps, back_sides, opts);
    let batches = shard_ranges(&frame, n.max(1));
    run_batches(capture, opts, &survey, &frame, &batches)
}

fn run_batches(
    capture: &Capture,
    opts: &Options,
    survey: &Survey,
    frame: &Frame,
    batches: &[Range<usize>],
) -> Result<Streamed> {
    // Each batch's factors go to a temporary file until the join, so that
    // the batches' samples have the budget but for the survey.
    let spill_err = |e: std::io::Error| {
        EncodeError::Input(format!(
            "cannot set a batch's factors aside in the temporary folder: {e}"
        ))
    };
    let mut spill = tempfile::tempfile().map_err(spill_err)?;
    // Per batch, its pieces' places in the file (JOIN_PIECE elements each),
    // so that the join reads one piece at a time.
    let mut offsets: Vec<Vec<(u64, u64, usize)>> = Vec::with_capacity(batches.len());
    let mut parts = Vec::with_capacity(batches.len());
    let mut global = None;
    for range in batches {
        let sampled = survey.sample(capture, opts, &frame.triangles_of(range))?;
        global.get_or_insert_with(|| Global::of(&sampled));
        let mut part = factor_range(frame, &sampled, opts, range.clone())?;
        drop(sampled);
        let mut pieces = Vec::new();
        for piece in part.factored.chunks(JOIN_PIECE) {
            let mut w = Writer::default();
            for f in piece {
                w.element(f);
            }
            use std::io::{Seek, Write};
            let at = spill.stream_position().map_err(spill_err)?;
            spill.write_all(&w.0).map_err(spill_err)?;
            pieces.push((at, w.0.len() as u64, piece.len()));
        }
        offsets.push(pieces);
        part.factored = Vec::new();
        parts.push(part);
    }
    let global = global.expect("at least one batch");
    let rows = super::pipeline::row_count(opts);
    let mut load =
        |i: usize, sink: &mut dyn FnMut(Vec<FactoredElement>) -> Result<()>| -> Result<()> {
            use std::io::{Read as _, Seek, SeekFrom};
            for &(at, len, n) in &offsets[i] {
                let mut bytes = vec![0u8; len as usize];
                spill.seek(SeekFrom::Start(at)).map_err(spill_err)?;
                spill.read_exact(&mut bytes).map_err(spill_err)?;
                let mut r = Reader {
                    bytes: &bytes,
                    at: 0,
                };
                let piece = (0..n)
                    .map(|_| {
                        r.element(rows).map_err(|m| {
                            EncodeError::Input(format!("a batch's factors came back damaged: {m}"))
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                drop(bytes);
                sink(piece)?;
            }
            Ok(())
        };
    finish_streamed(&global, frame, parts, opts, &mut load)
}

/// About what a whole encode's samples and factors take (an upper bound:
/// every photo a triangle faces and falls in counted as sampling it), from
/// the projections alone.
pub fn whole_encode_bytes(capture: &Capture, opts: &Options) -> Result<u64> {
    let (mesh, tps, back_sides, candidates) = super::sample::Setup::plan(capture, opts)?;
    let frame = Frame::from_mesh(&mesh, &tps, back_sides, opts);
    let samples: u64 = candidates
        .iter()
        .zip(&tps)
        .map(|(&n, &s)| n as u64 * triangle_sample_bytes(s))
        .sum();
    let kept = kept_bytes(&frame, opts);
    let sum = samples
        + kept.per_element.iter().sum::<u64>().max(kept.model)
        + rayon::current_num_threads() as u64 * writer_thread_bytes(&frame, &tps, opts);
    Ok((sum as f64 * WHOLE_SLACK) as u64)
}

/// A whole encode's peak RSS over the sum above: blob-50k peaked at 6.27
/// GB where the sum is 4.09 GB (1.53×: the samples' vectors grow by
/// doubling, the allocator's slack, the photos and buffers in flight);
/// blob-200k passed 20 GB on 13.8 GB, so that under-counting sent a
/// whole encode past the machine's memory instead of into batches.
const WHOLE_SLACK: f64 = 1.6;

/// What each thread beyond the first holds that no estimate counts:
/// mimalloc returns a block freed by another thread only when its owner
/// allocates again, and purges freed pages 10 ms later, so each thread's
/// heap keeps some of what it allocated. Measured on the teapot at its
/// floor (134 MiB): 117 MiB peak on one thread, 144–156 MiB on two.
const THREAD_HEAP_BYTES: u64 = 24 << 20;

/// What any encode holds before its data: the program, its threads, the
/// capture's cameras and mesh as read (measured: the teapot's 2-batch
/// encode peaked some 25 MiB above its estimate without it).
const PROCESS_BYTES: u64 = 32 << 20;

/// What the process holds beyond the estimates above, as a factor: the
/// vectors' spare capacity as they grow, and what the allocator keeps of
/// a batch's freed samples when the next one or the join allocates (glibc
/// does not hand fragmented heap back). Measured on `scenes/blob-50k`:
/// peak RSS 1.3–1.4 × the estimate in each phase.
const SLACK: f64 = 1.4;

/// The same for the join and the writer, which allocate the maps of a
/// piece or a term at a time in blocks of known size (no batch's freed
/// samples beneath them): traced at their floors with freed pages purged
/// promptly, their peaks were 1.0–1.1 × the estimate before any slack
/// (teapot 58.7 MiB, demo 88 MiB, blob-50k 491 MiB), so 1.2 leaves a
/// tenth to spare.
const JOIN_SLACK: f64 = 1.2;

fn slack(b: u64) -> u64 {
    (b as f64 * SLACK) as u64
}

/// Bytes one photo's samples of a triangle take: per texel an f16 colour
/// and two flags, and the vectors' bookkeeping.
fn triangle_sample_bytes(tps: u32) -> u64 {
    let texels = crate::model::texel_count(tps) as u64;
    texels * (6 + 2) + 3 * 24 + 16
}

/// What the survey holds while the batches run.
fn survey_bytes(survey: &Survey, mesh: &Mesh) -> u64 {
    (mesh.positions.len() * 24 + mesh.triangles.len() * 64) as u64
        + survey.sets.len() as u64 * 8
        + survey.train.len() as u64 * 256
}

/// What the elements' factors and maps take: per element in its batch,
/// and at the join.
struct Kept {
    /// Per element, while its batch is sampled and factored.
    per_element: Vec<u64>,
    /// A whole encode's join: every kept map (f32, views on the full
    /// grid) beside the factors of the channels that share view maps and
    /// the codebook's refitted surface maps.
    model: u64,
    /// A bounded encode's join: the refitted surface maps of the channels
    /// that share view maps; their factors and every other map are set
    /// aside and read back a piece of elements at a time (the codebook's
    /// passes, with one term's targets for every element) or a term at a
    /// time (the writer: the largest term's, once).
    streamed: u64,
}

/// [`Kept`] for `frame`'s elements under `opts`.
fn kept_bytes(frame: &Frame, opts: &Options) -> Kept {
    let n2 = crate::model::disc_cells(opts.views.res).len() as u64;
    let grid = (opts.views.res * opts.views.res) as u64;
    let sizes = opts.codebook_sizes();
    let k = opts.terms.k as u64;
    // The luma terms factored (the rule's most) and kept, chroma half.
    let found = match opts.terms.rule {
        super::TermsRule::Uniform => k,
        super::TermsRule::Brightness => k + 1,
        super::TermsRule::Psnr(_) => opts.terms.max as u64,
    };
    let y = found + if sizes[0] > 0 { 2 } else { 0 };
    let c = found.div_ceil(2) + u64::from(sizes[1] > 0 || sizes[2] > 0);
    let shared_vectors = [y, c, c]
        .iter()
        .zip(sizes)
        .filter(|(_, s)| *s > 0)
        .map(|(v, _)| *v)
        .sum::<u64>();
    let kept = [found, found.div_ceil(2), found.div_ceil(2)];
    let kept_vectors = kept.iter().sum::<u64>();
    let shared_kept: u64 = kept
        .iter()
        .zip(sizes)
        .filter(|(_, s)| *s > 0)
        .map(|(v, _)| *v)
        .sum();
    // Own-channel maps of one term, read back beside the references to them.
    let own_channels = sizes.iter().filter(|&&s| s == 0).count() as u64;
    // Each vector's heap block and bookkeeping.
    let v = |n: u64, len: u64| n * (4 * len + 48);
    let (mut model, mut streamed, mut own_term) = (0u64, 0u64, 0u64);
    let mut chunk = Vec::with_capacity(frame.elements.len());
    // The codebook's passes: a piece of elements' factors read back (the
    // bytes and the vectors), beside one term's targets for every element.
    let mut piece_factors = Vec::with_capacity(frame.elements.len());
    let targets = frame.elements.len() as u64 * v(1, n2);
    let per_element = frame
        .elements
        .iter()
        .map(|el| {
            let rows = el.rows as u64;
            let factors = v(shared_vectors, rows + n2);
            let refitted = v(shared_kept, rows);
            model += v(kept_vectors, rows + grid) + factors + refitted + 256;
            streamed += refitted + 256;
            piece_factors.push(2 * factors);
            own_term += own_channels * (4 * (rows + grid) + 24) + 3 * 40;
            // In its batch: every term found (views over the disc cells),
            // its cells' blends (a few views each) and its matrices while
            // it is factored.
            let found = v(y + 2 * c, rows + n2);
            // At the join, a piece in flight: its factors as read back
            // (the bytes and the vectors) and its maps.
            chunk.push(2 * found + v(kept_vectors, rows + grid));
            found + n2 * (24 + 4 * 8) + 256
        })
        .collect();
    let in_flight = chunk
        .chunks(JOIN_PIECE)
        .map(|c| c.iter().sum::<u64>())
        .max()
        .unwrap_or(0);
    let codebook = piece_factors
        .chunks(JOIN_PIECE)
        .map(|c| c.iter().sum::<u64>())
        .max()
        .unwrap_or(0)
        + if shared_vectors > 0 { targets } else { 0 };
    Kept {
        per_element,
        model,
        streamed: streamed + own_term + in_flight.max(codebook),
    }
}

/// What each thread holds while it samples a photo: the decoded photo
/// (linear RGBA f32) and its ID and depth buffers.
/// One sampling thread's decoded photo (f32 RGBA) and its buffers.
fn photo_thread_bytes(capture: &Capture) -> u64 {
    let px = capture
        .train
        .iter()
        .map(|c| c.width as u64 * c.height as u64)
        .max()
        .unwrap_or(0);
    px * (16 + 8)
}

/// What each thread of the archive writer holds (spec: *Term chunk* for
/// the chunks' sizes): a zstd context sized for the largest term chunk,
/// with that chunk raw and compressed beside it (the writer compresses as
/// many chunks at a time as it has threads, and writes them before the
/// next).
fn writer_thread_bytes(frame: &Frame, tps: &[u32], opts: &Options) -> u64 {
    let classes = &opts.sample.size_classes;
    let class_of = |s: u32| classes.iter().position(|&c| c == s).unwrap_or(0);
    let d = crate::model::disc_cells(opts.views.res).len() as u32;
    let (mut n_t, mut n_e) = (vec![0u32; classes.len()], vec![0u32; classes.len()]);
    for &s in tps {
        n_t[class_of(s)] += 1;
    }
    // An element's views are stored in the group of its largest triangle
    // (spec: *View groups*).
    for el in &frame.elements {
        let g = el.triangles.iter().map(|&t| class_of(tps[t as usize]));
        n_e[g.max().unwrap_or(0)] += 1;
    }
    let largest = classes
        .iter()
        .zip(n_t.iter().zip(&n_e))
        .map(|(&s, (&nt, &ne))| crate::model::term_chunk_len(s, nt, ne, d))
        .max()
        .unwrap_or(0);
    zstd_context_bytes(largest) + 2 * largest
}

/// What zstd allocates to compress `src` bytes at the writer's level, as
/// zstd itself sizes it: it chooses its window and tables from the size
/// of the input, so a context is asked to start on a pledged input of that
/// size and measured.
fn zstd_context_bytes(src: u64) -> u64 {
    use zstd::zstd_safe::{CCtx, CParameter, InBuffer, OutBuffer};
    let mut cx = CCtx::create();
    let mut out = [0u8; 64];
    let started = cx
        .set_parameter(CParameter::CompressionLevel(crate::model::CHUNK_ZSTD_LEVEL))
        .and_then(|_| cx.set_pledged_src_size(Some(src)))
        .and_then(|_| {
            cx.compress_stream(
                &mut OutBuffer::around(&mut out[..]),
                &mut InBuffer::around(&[]),
            )
        });
    match started {
        Ok(_) => cx.sizeof() as u64,
        // zstd's bound for its largest window at this level, were it ever
        // to refuse.
        Err(_) => 12 * (8 << 20),
    }
}

/// What the survey's votes take: per voting texel an f16 colour, per
/// sample set its photo, in two vectors per voting triangle that grow by
/// push, at most [`exposure::VOTES_PER_PHOTO`](super::exposure::VOTES_PER_PHOTO)
/// per photo (and one set more before the subset thins). Such a vector's
/// capacity reaches up to twice its length, and the blocks it outgrew (as
/// much again, a geometric series) are handed back by the allocator only
/// lazily: three times the payload, which also covers the estimate's
/// residuals (an f32 per vote, a piece of triangles' lists at a time).
/// (Counted once, blob-50k's survey peaked at 797 MiB where its votes were
/// estimated at 304 MiB.)
fn vote_bytes(survey: &Survey, tps: &[u32]) -> u64 {
    use super::exposure::{VOTES_PER_PHOTO, voting_texels};
    const GROWN: u64 = 3;
    let votes = |t: usize| voting_texels(crate::model::texel_count(tps[t]) as usize) as u64;
    let cast: u64 = (0..tps.len())
        .map(|t| survey.sets[t] as u64 * votes(t))
        .sum();
    let one_set = (0..tps.len()).map(votes).max().unwrap_or(0);
    let held = cast.min((VOTES_PER_PHOTO * survey.train.len()) as u64 + one_set);
    let sets: u64 = survey.sets.iter().map(|&n| n as u64).sum();
    GROWN * (6 * held + 4 * sets) + 52 * tps.len() as u64
}

/// A byte count for messages: "1.50 GiB", "12.3 MiB".
fn human(b: u64) -> String {
    if b >= 1 << 30 {
        format!("{:.2} GiB", b as f64 / 1024f64.powi(3))
    } else {
        format!("{:.1} MiB", b as f64 / 1024f64.powi(2))
    }
}

/// Writes a shard's part file atomically (a temporary file renamed into
/// place), named `part-IIII-of-NNNN.lfmpart` in `dir`.
pub fn write_part(dir: &Path, shard: &Shard) -> Result<PathBuf> {
    let mut body = Writer::default();
    body.global(&shard.global);
    body.part(&shard.part);
    let header = serde_json::to_value(&shard.header).expect("a header serialises");
    let name = part_name(shard.header.shard, shard.header.shards);
    write_framed(dir, &name, MAGIC, header, &body.0)
}

/// Writes `magic`, the JSON header's length and bytes (with the
/// compressed body's CRC-32C as `body_crc32c`) and the zstd-compressed
/// body to `dir/name`, atomically: a temporary file renamed into place.
fn write_framed(
    dir: &Path,
    name: &str,
    magic: &[u8; 8],
    mut header: serde_json::Value,
    body: &[u8],
) -> Result<PathBuf> {
    let path = dir.join(name);
    let io = |e: std::io::Error| EncodeError::Part {
        path: path.clone(),
        msg: format!("cannot write: {e}"),
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    let packed = zstd::bulk::compress(body, 3).map_err(io)?;
    header["body_crc32c"] = crc32c::crc32c(&packed).into();
    let header = serde_json::to_vec(&header).expect("a header serialises");
    let mut bytes = Vec::with_capacity(12 + header.len() + packed.len());
    bytes.extend_from_slice(magic);
    bytes.extend_from_slice(&(header.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&header);
    bytes.extend_from_slice(&packed);
    let tmp = dir.join(format!(".{name}.tmp"));
    std::fs::write(&tmp, &bytes).map_err(io)?;
    std::fs::rename(&tmp, &path).map_err(io)?;
    Ok(path)
}

/// The JSON header and the compressed body of a file [`write_framed`]
/// wrote, `what` naming the kind of file in the messages.
fn unframe<'a>(
    path: &Path,
    bytes: &'a [u8],
    magic: &[u8; 8],
    what: &str,
) -> Result<(&'a [u8], &'a [u8])> {
    let bad = |msg: String| EncodeError::Part {
        path: path.to_path_buf(),
        msg,
    };
    if bytes.len() < 12 || &bytes[..8] != magic {
        return Err(bad(format!(
            "not an lfm {what} file (no {} magic)",
            String::from_utf8_lossy(magic)
        )));
    }
    let n = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes")) as usize;
    let head = bytes
        .get(12..12 + n)
        .ok_or_else(|| bad("the header is cut short".into()))?;
    Ok((head, &bytes[12 + n..]))
}

/// Runs the survey of every photo once and writes it to `dir` (as
/// `survey.lfmsurvey`: `LFMSURV1`, a u32 length, a JSON header with the
/// format version and the capture's and options' digests and a CRC-32C of
/// the body, then a zstd frame), so that each shard samples only its own
/// triangles instead of surveying every photo again.
pub fn write_survey(dir: &Path, capture: &Capture, opts: &Options) -> Result<PathBuf> {
    opts.check()?;
    let survey = Survey::new(capture, opts)?;
    let d = survey.export();
    let mut w = Writer::default();
    w.u64(d.poses.len() as u64);
    for (r, t) in &d.poses {
        for v in r.to_cols_array() {
            w.f64(v);
        }
        for v in t.to_array() {
            w.f64(v);
        }
    }
    w.u64(d.pose_fits.len() as u64);
    for p in &d.pose_fits {
        w.f64(p.moved_px);
        w.f64(p.outline_before_px);
        w.f64(p.outline_after_px);
    }
    let gains: Vec<f32> = d.exposure_gains.iter().flatten().copied().collect();
    w.f32s(&gains);
    w.f64(d.seen_area_share);
    w.u32s(&d.sets);
    w.u64(d.view_samples as u64);
    w.f64(d.visibility.as_secs_f64());
    let header = serde_json::json!({
        "version": VERSION,
        "generator": format!("lfm {}", env!("CARGO_PKG_VERSION")),
        "capture": capture_digest(capture)?,
        "options": options_digest(opts),
    });
    write_framed(dir, SURVEY_FILE, SURVEY_MAGIC, header, &w.0)
}

/// Reads a survey file for this capture and these options; one made
/// from another capture or other options is refused by name.
fn read_survey(path: &Path, capture: &Capture, opts: &Options) -> Result<Survey> {
    let bad = |msg: String| EncodeError::Part {
        path: path.to_path_buf(),
        msg,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let (head, packed) = unframe(path, &bytes, SURVEY_MAGIC, "survey")?;
    let header: serde_json::Value =
        serde_json::from_slice(head).map_err(|e| bad(format!("the header is not valid: {e}")))?;
    if header["version"] != VERSION {
        return Err(bad(format!(
            "survey format {} (this lfm reads {VERSION})",
            header["version"]
        )));
    }
    if header["capture"] != capture_digest(capture)? {
        return Err(bad(
            "made from another capture: remove it, or run `lfm encode … --survey` again".into(),
        ));
    }
    if header["options"] != options_digest(opts) {
        return Err(bad("made with other encode options: remove it, or run `lfm encode … --survey` again with these".into()));
    }
    if header["body_crc32c"] != crc32c::crc32c(packed) {
        return Err(bad(
            "the body's checksum does not match: the file is damaged; run the survey again".into(),
        ));
    }
    let body = zstd::stream::decode_all(packed)
        .map_err(|e| bad(format!("the body does not decompress: {e}")))?;
    let mut r = Reader {
        bytes: &body,
        at: 0,
    };
    let read = |r: &mut Reader| -> Read<SurveyData> {
        let n = r.len(96)?;
        let mut poses = Vec::with_capacity(n);
        for _ in 0..n {
            let mut m = [0f64; 9];
            for v in m.iter_mut() {
                *v = r.f64()?;
            }
            let t = glam::DVec3::new(r.f64()?, r.f64()?, r.f64()?);
            poses.push((glam::DMat3::from_cols_array(&m), t));
        }
        let n = r.len(24)?;
        let mut pose_fits = Vec::with_capacity(n);
        for _ in 0..n {
            pose_fits.push(PoseCorrection {
                moved_px: r.f64()?,
                outline_before_px: r.f64()?,
                outline_after_px: r.f64()?,
            });
        }
        let gains = r.f32s()?;
        if gains.len() % 3 != 0 {
            return Err("the gains are not per channel");
        }
        Ok(SurveyData {
            poses,
            pose_fits,
            exposure_gains: gains.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            seen_area_share: r.f64()?,
            sets: r.u32s()?,
            view_samples: r.usize()?,
            visibility: r.secs()?,
        })
    };
    let data = read(&mut r).map_err(|m| bad(m.into()))?;
    if r.at != body.len() {
        return Err(bad("bytes after the survey's end".into()));
    }
    Survey::import(capture, opts, data).map_err(|e| bad(e.to_string()))
}

/// The file name of shard `i` of `n`.
pub fn part_name(i: usize, n: usize) -> String {
    format!("part-{i:04}-of-{n:04}.lfmpart")
}

/// Reads a part file's header only.
pub fn read_header(path: &Path) -> Result<PartHeader> {
    let bytes = std::fs::read(path).map_err(|e| EncodeError::Part {
        path: path.to_path_buf(),
        msg: format!("cannot read: {e}"),
    })?;
    Ok(split(path, &bytes)?.0)
}

fn split<'a>(path: &Path, bytes: &'a [u8]) -> Result<(PartHeader, &'a [u8])> {
    let bad = |msg: String| EncodeError::Part {
        path: path.to_path_buf(),
        msg,
    };
    let (head, packed) = unframe(path, bytes, MAGIC, "part")?;
    let header: PartHeader =
        serde_json::from_slice(head).map_err(|e| bad(format!("the header is not valid: {e}")))?;
    if header.version != VERSION {
        return Err(bad(format!(
            "part format version {} (this lfm reads {VERSION}): merge with the lfm that wrote it",
            header.version
        )));
    }
    Ok((header, packed))
}

/// Reads and checks one part file: made from `capture_digest`'s capture
/// with `options_digest`'s options, its body intact.
fn read_part(
    path: &Path,
    opts: &Options,
    want_capture: &str,
    want_options: &str,
) -> Result<(PartHeader, Global, Part)> {
    let bytes = std::fs::read(path).map_err(|e| EncodeError::Part {
        path: path.to_path_buf(),
        msg: format!("cannot read: {e}"),
    })?;
    let (header, packed) = split(path, &bytes)?;
    let bad = |msg: String| EncodeError::Part {
        path: path.to_path_buf(),
        msg,
    };
    if header.capture != want_capture {
        return Err(bad(format!(
            "made from another capture (digest {}, this one {want_capture})",
            header.capture
        )));
    }
    if header.options != want_options {
        return Err(bad(format!(
            "made with other encode options (digest {}, these {want_options})",
            header.options
        )));
    }
    if crc32c::crc32c(packed) != header.body_crc32c {
        return Err(bad(
            "the body's checksum does not match: the file is damaged; encode this shard again"
                .into(),
        ));
    }
    let body = zstd::stream::decode_all(packed)
        .map_err(|e| bad(format!("the body does not decompress: {e}")))?;
    let mut r = Reader {
        bytes: &body,
        at: 0,
    };
    let global = r.global().map_err(|m| bad(m.into()))?;
    let part = r.part(opts).map_err(|m| bad(m.into()))?;
    if r.at != body.len() {
        return Err(bad("bytes after the part's end".into()));
    }
    if [part.range.start, part.range.end] != header.elements {
        return Err(bad("the header's element range is not the body's".into()));
    }
    Ok((header, global, part))
}

/// Joins the part files of one sharded encode in `dir` into the maps the
/// whole encode gives: every shard present once, all of the same capture
/// and options (which `opts` and `capture` must be too). Each part's
/// factors are read when the join reaches it and set aside term by term
/// ([`Streamed`]), so the merge holds one part's factors at a time.
pub fn merge(capture: &Capture, opts: &Options, dir: &Path) -> Result<Streamed> {
    check_parts_options(opts)?;
    let files = part_files(dir)?;
    let want_capture = capture_digest(capture)?;
    let want_options = options_digest(opts);
    let mut loaded: Vec<(PartHeader, Global, Part, PathBuf)> = Vec::new();
    for path in files {
        let (header, global, mut part) = read_part(&path, opts, &want_capture, &want_options)?;
        part.factored = Vec::new();
        loaded.push((header, global, part, path));
    }
    let Some(first) = loaded.first() else {
        return Err(EncodeError::Part {
            path: dir.to_path_buf(),
            msg: "no part files (part-*-of-*.lfmpart) here".into(),
        });
    };
    let shards = first.0.shards;
    let mut have = vec![None; shards];
    for (i, (h, _, _, path)) in loaded.iter().enumerate() {
        if h.shards != shards || h.element_count != first.0.element_count {
            return Err(EncodeError::Part {
                path: path.clone(),
                msg: format!(
                    "from an encode of {} shards over {} elements, where {} has {shards} over {}",
                    h.shards,
                    h.element_count,
                    first.3.display(),
                    first.0.element_count
                ),
            });
        }
        if let Some(j) = have[h.shard].replace(i) {
            return Err(EncodeError::Part {
                path: path.clone(),
                msg: format!("shard {} is also in {}", h.shard, loaded[j].3.display()),
            });
        }
    }
    let missing: Vec<String> = (0..shards)
        .filter(|&i| have[i].is_none())
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(EncodeError::Part {
            path: dir.to_path_buf(),
            msg: format!(
                "shards {} of {shards} are missing: run `lfm encode … --shard I/{shards}` for each again",
                missing.join(", ")
            ),
        });
    }
    let global = loaded[have[0].expect("present")].1.clone();
    for (h, g, _, path) in &loaded {
        if !g.same_survey(&global) {
            return Err(EncodeError::Part {
                path: path.clone(),
                msg: format!(
                    "shard {}'s survey of the photos differs from shard 0's: the shards did not read the same photos",
                    h.shard
                ),
            });
        }
    }
    let (mesh, tps, back) = (&global.mesh, &global.texels_per_side, global.back_sides);
    let frame = Frame::from_mesh(mesh, tps, back, opts);
    if frame.elements.len() != first.0.element_count {
        return Err(EncodeError::Part {
            path: dir.to_path_buf(),
            msg: "the parts' elements are not this capture's".into(),
        });
    }
    let mut parts: Vec<(usize, Part, PathBuf)> = loaded
        .into_iter()
        .map(|(h, _, p, path)| (h.shard, p, path))
        .collect();
    parts.sort_by_key(|(i, _, _)| *i);
    let paths: Vec<PathBuf> = parts.iter().map(|(_, _, p)| p.clone()).collect();
    let parts: Vec<Part> = parts.into_iter().map(|(_, p, _)| p).collect();
    let mut global = global;
    global.train = None;
    let mut load =
        |i: usize, sink: &mut dyn FnMut(Vec<FactoredElement>) -> Result<()>| -> Result<()> {
            let (_, _, part) = read_part(&paths[i], opts, &want_capture, &want_options)?;
            sink(part.factored)
        };
    finish_streamed(&global, &frame, parts, opts, &mut load)
}

/// The part files in a folder, by name.
fn part_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| EncodeError::Part {
        path: dir.to_path_buf(),
        msg: format!("cannot list: {e}"),
    })?;
    let mut out = Vec::new();
    for entry in entries {
        let p = entry
            .map_err(|e| EncodeError::Part {
                path: dir.to_path_buf(),
                msg: format!("cannot list: {e}"),
            })?
            .path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with("part-") && name.ends_with(".lfmpart") {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

/// Little-endian numbers in a fixed order.
#[derive(Default)]
struct Writer(Vec<u8>);

impl Writer {
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32s(&mut self, v: &[f32]) {
        self.u64(v.len() as u64);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn u32s(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn bytes(&mut self, v: &[u8]) {
        self.u64(v.len() as u64);
        self.0.extend_from_slice(v);
    }
    fn vec3s(&mut self, v: &[Vec3]) {
        let flat: Vec<f32> = v.iter().flat_map(|p| p.to_array()).collect();
        self.f32s(&flat);
    }
    fn global(&mut self, g: &Global) {
        self.vec3s(&g.mesh.positions);
        self.vec3s(&g.mesh.normals);
        let tris: Vec<u32> = g.mesh.triangles.iter().flatten().copied().collect();
        self.u32s(&tris);
        self.u64(g.back_sides as u64);
        self.f64(g.seen_area_share);
        self.bytes(&g.triangle_class);
        self.u32s(&g.texels_per_side);
        let gains: Vec<f32> = g.exposure_gains.iter().flatten().copied().collect();
        self.f32s(&gains);
        self.u64(g.pose_fits.len() as u64);
        for p in &g.pose_fits {
            self.f64(p.moved_px);
            self.f64(p.outline_before_px);
            self.f64(p.outline_after_px);
        }
        self.u64(g.view_samples as u64);
        self.f64(g.setup.as_secs_f64());
        self.f64(g.visibility.as_secs_f64());
    }
    fn element(&mut self, f: &FactoredElement) {
        self.u64(f.psnr_terms as u64);
        self.f64(f.seconds);
        self.u64(f.row_seconds.len() as u64);
        for &s in &f.row_seconds {
            self.f64(s);
        }
        self.u64(f.errors.len() as u64);
        for r in &f.errors {
            self.f64(r.sse_normal);
            self.u64(r.n_normal);
            self.f64(r.sse_highlight);
            self.u64(r.n_highlight);
        }
        for b in &f.factors {
            self.u64(b.surface.len() as u64);
            for (s, v) in b.surface.iter().zip(&b.view) {
                self.f32s(s);
                self.f32s(v);
            }
        }
    }
    fn part(&mut self, p: &Part) {
        self.u64(p.range.start as u64);
        self.u64(p.range.end as u64);
        for f in &p.factored {
            self.element(f);
        }
        self.f32s(&p.mean_y);
        self.u64(p.part_tried as u64);
        self.u64(p.part_added as u64);
        self.u64(p.coarse.len() as u64);
        for (t, median, seen) in &p.coarse {
            self.u64(*t as u64);
            let flat: Vec<f32> = median.iter().flatten().copied().collect();
            self.f32s(&flat);
            let seen: Vec<u8> = seen.iter().map(|&b| b as u8).collect();
            self.bytes(&seen);
        }
        self.f64(p.view_resampling.as_secs_f64());
        self.f64(p.factoring.as_secs_f64());
    }
}

/// Reads what [`Writer`] wrote; every count is checked against the bytes
/// left, so a damaged part is an error, not a panic or a huge allocation.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

type Read<T> = std::result::Result<T, &'static str>;

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Read<&[u8]> {
        let end = self.at.checked_add(n).ok_or("a length overflows")?;
        let s = self
            .bytes
            .get(self.at..end)
            .ok_or("the body is cut short")?;
        self.at = end;
        Ok(s)
    }
    fn u64(&mut self) -> Read<u64> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn usize(&mut self) -> Read<usize> {
        usize::try_from(self.u64()?).map_err(|_| "a count does not fit")
    }
    fn f64(&mut self) -> Read<f64> {
        Ok(f64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn len(&mut self, each: usize) -> Read<usize> {
        let n = self.usize()?;
        if n.saturating_mul(each) > self.bytes.len() - self.at {
            return Err("a count exceeds the bytes left");
        }
        Ok(n)
    }
    fn f32s(&mut self) -> Read<Vec<f32>> {
        let n = self.len(4)?;
        Ok(self
            .take(n * 4)?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect())
    }
    fn u32s(&mut self) -> Read<Vec<u32>> {
        let n = self.len(4)?;
        Ok(self
            .take(n * 4)?
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect())
    }
    fn bytes(&mut self) -> Read<Vec<u8>> {
        let n = self.len(1)?;
        Ok(self.take(n)?.to_vec())
    }
    fn vec3s(&mut self) -> Read<Vec<Vec3>> {
        let f = self.f32s()?;
        if f.len() % 3 != 0 {
            return Err("a point list is not a multiple of 3");
        }
        Ok(f.chunks_exact(3).map(Vec3::from_slice).collect())
    }
    fn secs(&mut self) -> Read<Duration> {
        Duration::try_from_secs_f64(self.f64()?).map_err(|_| "a duration is not valid")
    }
    fn global(&mut self) -> Read<Global> {
        let positions = self.vec3s()?;
        let normals = self.vec3s()?;
        let tris = self.u32s()?;
        if tris.len() % 3 != 0 || normals.len() != positions.len() {
            return Err("the mesh's lists do not match");
        }
        if tris.iter().any(|&v| v as usize >= positions.len()) {
            return Err("a triangle's vertex is out of range");
        }
        let triangles: Vec<[u32; 3]> = tris.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let back_sides = self.usize()?;
        let seen_area_share = self.f64()?;
        let triangle_class = self.bytes()?;
        let texels_per_side = self.u32s()?;
        if triangle_class.len() != triangles.len() || texels_per_side.len() != triangles.len() {
            return Err("the per-triangle lists do not match the mesh");
        }
        if back_sides > triangles.len() {
            return Err("more back sides than triangles");
        }
        let gains = self.f32s()?;
        if gains.len() % 3 != 0 {
            return Err("the gains are not per channel");
        }
        let exposure_gains = gains.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let n = self.len(24)?;
        let mut pose_fits = Vec::with_capacity(n);
        for _ in 0..n {
            pose_fits.push(PoseCorrection {
                moved_px: self.f64()?,
                outline_before_px: self.f64()?,
                outline_after_px: self.f64()?,
            });
        }
        Ok(Global {
            mesh: Mesh {
                positions,
                normals,
                triangles,
            },
            back_sides,
            seen_area_share,
            triangle_class,
            texels_per_side,
            exposure_gains,
            pose_fits,
            view_samples: self.usize()?,
            setup: self.secs()?,
            visibility: self.secs()?,
            train: None,
        })
    }
    fn element(&mut self, rows: usize) -> Read<FactoredElement> {
        let psnr_terms = self.usize()?;
        let seconds = self.f64()?;
        let n = self.len(8)?;
        if n != rows {
            return Err("an element's report rows are not the options'");
        }
        let mut row_seconds = Vec::with_capacity(n);
        for _ in 0..n {
            row_seconds.push(self.f64()?);
        }
        let n = self.len(32)?;
        let mut errors = Vec::with_capacity(n);
        for _ in 0..n {
            errors.push(RowError {
                sse_normal: self.f64()?,
                n_normal: self.u64()?,
                sse_highlight: self.f64()?,
                n_highlight: self.u64()?,
            });
        }
        let mut channel = || -> Read<Basis> {
            let n = self.len(16)?;
            let (mut surface, mut view) = (Vec::with_capacity(n), Vec::with_capacity(n));
            for _ in 0..n {
                surface.push(self.f32s()?);
                view.push(self.f32s()?);
            }
            Ok(Basis { surface, view })
        };
        let factors = [channel()?, channel()?, channel()?];
        Ok(FactoredElement {
            factors,
            psnr_terms,
            errors,
            seconds,
            row_seconds,
        })
    }
    fn part(&mut self, opts: &Options) -> Read<Part> {
        let start = self.usize()?;
        let end = self.usize()?;
        if end < start {
            return Err("the element range is reversed");
        }
        let rows = super::pipeline::row_count(opts);
        let mut factored = Vec::with_capacity((end - start).min(self.bytes.len()));
        for _ in start..end {
            factored.push(self.element(rows)?);
        }
        let mean_y = self.f32s()?;
        if mean_y.len() != end - start {
            return Err("the mean levels are not one per element");
        }
        let part_tried = self.usize()?;
        let part_added = self.usize()?;
        let n = self.len(24)?;
        let mut coarse = Vec::with_capacity(n);
        for _ in 0..n {
            let t = u32::try_from(self.u64()?).map_err(|_| "a triangle index does not fit")?;
            let flat = self.f32s()?;
            let seen: Vec<bool> = self.bytes()?.into_iter().map(|b| b != 0).collect();
            if flat.len() != 3 * seen.len() {
                return Err("a triangle's coarse texels do not match");
            }
            coarse.push((
                t,
                flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
                seen,
            ));
        }
        Ok(Part {
            range: start..end,
            meta: factored.iter().map(ElementMeta::of).collect(),
            factored,
            mean_y,
            part_tried,
            part_added,
            coarse,
            view_resampling: self.secs()?,
            factoring: self.secs()?,
            raw: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threads_are_bounded_by_a_quarter_of_the_budget_and_never_none() {
        let mib = 1u64 << 20;
        // A teapot photo's thread: 1.5 MiB decoded and the heap allowance.
        let per = 3 * mib / 2 + THREAD_HEAP_BYTES;
        assert_eq!(threads_within(100 * mib, per, 16), 1);
        assert_eq!(threads_within(250 * mib, per, 16), 2);
        assert_eq!(threads_within(2048 * mib, per, 16), 16);
        assert_eq!(threads_within(2048 * mib, per, 2), 2);
        // A zstd context at its largest (12 × 8 MiB) under 2 GiB: five.
        assert_eq!(threads_within(2048 * mib, 96 * mib, 16), 5);
        assert_eq!(threads_within(0, 0, 0), 1);
    }

    #[test]
    fn a_zstd_context_is_counted_at_what_compressing_takes() {
        use zstd::zstd_safe::{CCtx, CParameter};
        // The teapot's largest term chunk, noisy bytes as quantised maps are.
        let n = 574_324usize;
        let mut x = 1u32;
        let src: Vec<u8> = (0..n)
            .map(|_| {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (x >> 28) as u8 * 9
            })
            .collect();
        let mut cx = CCtx::create();
        cx.set_parameter(CParameter::CompressionLevel(crate::model::CHUNK_ZSTD_LEVEL))
            .expect("level 9 is a level");
        let mut dst = Vec::with_capacity(zstd::zstd_safe::compress_bound(n));
        cx.compress2(&mut dst, &src).expect("compresses");
        let used = cx.sizeof() as u64;
        let counted = zstd_context_bytes(n as u64);
        // Its tables (some megabytes for half a megabyte), and no less
        // than a real compression of that size holds.
        assert!(used > 1 << 20, "{used}");
        assert!(counted >= used, "{counted} < {used}");
        assert!(counted < used + (1 << 20), "{counted} ≫ {used}");
        // Smaller inputs get smaller tables.
        assert!(zstd_context_bytes(4096) < used / 4);
    }
}
