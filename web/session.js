// One archive's decoding, chunk by chunk in TOC order: verify, decompress,
// parse, assemble. Its output is messages the renderer applies (the worker
// posts them; tests read them directly).

import { FormatError, KIND, chunkName, openChunk, parseCoarse, parseGeometry, parseManifest, parseTerm } from './decoder.js';
import { TermAssembler, checkLimits, coarseVertices, layoutModel } from './model.js';
import { decompress as fzstd } from './vendor/zstd/fzstd.js';

/** zstd: the browser's own DecompressionStream where it knows zstd, else fzstd. */
export async function decompress(bytes, rawLength) {
  if (nativeZstd()) {
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream('zstd'));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }
  try {
    // One frame (what lfm writes) decodes straight into a buffer of the
    // declared length.
    return fzstd(bytes, new Uint8Array(rawLength));
  } catch (err) {
    // fzstd writes every frame from the start of a given buffer, so a chunk
    // of several frames (the spec allows them) is decoded into fresh ones;
    // openChunk then checks the length.
    try {
      return fzstd(bytes);
    } catch {
      throw err;
    }
  }
}

let native;
export function nativeZstd() {
  if (native === undefined) {
    try {
      native = typeof DecompressionStream !== 'undefined' && !!new DecompressionStream('zstd');
    } catch {
      native = false;
    }
  }
  return native;
}

export class DecodeSession {
  /** `limits`: {maxTextureSize, maxLayers}; `decomp` the zstd hook. */
  constructor(header, limits, decomp = decompress) {
    this.header = header;
    this.limits = limits;
    this.decompress = decomp;
    this.manifest = null;
    this.geometry = null;
    this.layout = null;
    this.assembler = null;
    this.termsDone = 0;
  }

  /** One chunk's stored bytes; returns the messages it makes. Throws FormatError. */
  async chunk(entry, stored) {
    const raw = await openChunk(entry, stored, this.decompress);
    const out = [];
    switch (entry.kind) {
      case KIND.manifest:
        this.manifest = parseManifest(raw);
        out.push({ type: 'manifest', manifest: this.manifest });
        break;
      case KIND.geometry: {
        const g = parseGeometry(raw, this.header);
        g.declaredTerms = this.header.terms;
        const check = this.manifest;
        if (check.view_res !== undefined && check.view_res !== g.viewRes) throw new FormatError(`manifest view_res ${check.view_res}, geometry ${g.viewRes}`, 'geometry chunk');
        // Term slots: all T where the layer limit allows (layer = page · slots + slot).
        const pages = Math.max(1, ...g.groups.map((x) => x.atlas.pages));
        const slots = Math.max(1, Math.min(this.header.terms, Math.floor(this.limits.maxLayers / pages)));
        this.layout = layoutModel(g, this.manifest, slots);
        if (this.layout.view.pages * slots > this.limits.maxLayers) {
          this.layout = layoutModel(g, this.manifest, Math.max(1, Math.floor(this.limits.maxLayers / this.layout.view.pages)));
        }
        checkLimits(this.layout, this.limits);
        this.geometry = g;
        this.assembler = new TermAssembler(g, this.layout);
        out.push({ type: 'geometry', layout: this.layout });
        break;
      }
      // Kind 4 is the coarse level from 2.1 on (any 2.x file); 1.x knows no such kind and skips it.
      case this.header.major >= 2 ? KIND.coarse : -1: {
        if (!this.geometry) throw new FormatError('before the geometry', chunkName(entry));
        const colours = parseCoarse(raw, this.geometry);
        out.push({ type: 'coarse', groups: coarseVertices(this.geometry, colours) });
        break;
      }
      case KIND.term: {
        const chunk = parseTerm(raw, entry, this.geometry);
        const done = this.assembler.add(chunk);
        if (done) {
          this.termsDone = done.term;
          if (done.term === this.header.terms) this.assembler.release();
          out.push({ type: 'term', term: done.term, uploads: done.uploads, info: { bytes: done.bytes, chromaSlot: done.chromaSlot, chromaSlots: done.chromaSlots, chromaCells: done.chromaCells } });
        }
        break;
      }
      default:
        out.push({ type: 'note', note: `skipped ${chunkName(entry)}` });
    }
    return out;
  }
}

/** Typed-array buffers a message can hand over instead of copying. */
export function transferables(msg) {
  const list = [];
  // The geometry's layout is copied: the assembler goes on reading it.
  if (msg.type === 'coarse') {
    for (const g of msg.groups) list.push(g.buffer);
  } else if (msg.type === 'term') {
    for (const u of msg.uploads) {
      if (u.data) list.push(u.data.buffer);
      if (u.surface) list.push(u.surface.buffer, u.view.buffer);
    }
  }
  return list;
}
