// The progressive load: the head (header, TOC, manifest), then the geometry
// and coarse level, then term by term, each as one byte range (or the whole
// prefix as lfm-serve's stream), cut into chunks by the push decoder and
// handed on in TOC order. The head is cached by URL and ETag; a changed
// ETag or a 416 restarts from the head, once. A stream or range that fails
// mid-way is resumed by a range request from the last complete chunk.

import { KIND, PushDecoder, termRanges } from './decoder.js';
import { EtagMismatch, FetchError } from './source.js';

// The spec's prefetch budget: header, TOC and manifest for up to ~300 chunks.
export const HEAD_BYTES = 16384;
const RETRIES = 4;

// key|etag → the head's bytes. Kept for the page's life: reopening an
// archive (another term count, back from the list) starts at the geometry.
const heads = new Map();
export function cachedHead(key) {
  for (const [k, v] of heads) if (k.startsWith(`${key}|`)) return v;
  return null;
}
export function invalidateHead(key) {
  for (const k of [...heads.keys()]) if (k.startsWith(`${key}|`)) heads.delete(k);
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/**
 * Whether the load may go on past the head: an embedded viewer scrolled out
 * of view closes its gate, and the loader waits there (after the piece in
 * flight) until it opens again.
 */
export class Gate {
  constructor(open = true) {
    this.open = open;
    this.waiters = [];
  }
  set(open) {
    this.open = open;
    if (open) for (const w of this.waiters.splice(0)) w();
  }
  wait(signal) {
    if (this.open) return Promise.resolve();
    return new Promise((resolve, reject) => {
      this.waiters.push(resolve);
      signal?.addEventListener('abort', () => reject(new DOMException('stopped', 'AbortError')), { once: true });
    });
  }
}

export class Loader {
  /**
   * `source`: a byte source (source.js). `stream`: optional URL of
   * lfm-serve's stream route for the same archive. `on`: callbacks
   * { header(h, toc), chunk(entry, stored), progress(bytes, total), note(text) }.
   * `gate`: optional Gate; the head is read regardless, the rest while it is open.
   */
  constructor(source, { stream = null, on = {}, terms = Infinity, gate = null } = {}) {
    this.gate = gate;
    this.source = source;
    this.streamUrl = stream;
    this.on = on;
    this.maxTerms = terms;
    this.decoder = new PushDecoder();
    this.received = 0;
    this.total = null;
    this.abort = new AbortController();
    this.restarted = false;
  }

  stop() {
    this.abort.abort();
  }

  feed(bytes) {
    for (const ev of this.decoder.push(bytes)) {
      if (ev.type === 'toc') {
        this.total = this.decoder.header.fileLength;
        this.on.header?.(this.decoder.header, ev.toc);
      } else if (ev.type === 'chunk') {
        this.on.chunk?.(ev.entry, ev.stored);
      } else if (ev.type === 'note') {
        this.on.note?.(ev.note);
      }
    }
    this.on.progress?.(this.decoder.offset + this.decoder.pendingLen, this.total);
  }

  /** The end of the next piece to read: the head, then geometry (+ coarse), then a term. */
  nextEnd() {
    const d = this.decoder;
    if (!d.header) return HEAD_BYTES;
    if (!d.toc) return d.header.bodyStart;
    if (d.done) return null;
    const toc = d.toc;
    const e = toc[d.next];
    if (e.kind === KIND.term) {
      if (e.term > this.maxTerms) return null;
      return termRanges(toc)[e.term - 1].end;
    }
    if (e.kind === KIND.geometry && this.decoder.header.major >= 2 && toc[2] && toc[2].kind === KIND.coarse) return toc[2].end;
    return e.end;
  }

  /** The whole load. Resolves when done (or at `terms`); rejects with the error that stopped it. */
  async run() {
    const key = this.source.getKey();
    const head = cachedHead(key);
    if (head && !this.restarted) {
      this.source.expect?.(head.etag);
      this.feed(head.bytes);
    }
    try {
      if (this.streamUrl && !this.decoder.header) {
        await this.gate?.wait(this.abort.signal);
        await this.runStream();
      }
      await this.runRanges();
    } catch (err) {
      if (err instanceof EtagMismatch && !this.restarted) {
        // Once: the archive changed; forget the head and start over.
        invalidateHead(key);
        this.restarted = true;
        this.decoder.reset();
        this.on.restart?.(err.message);
        this.source.expect?.(null);
        return this.run();
      }
      throw err;
    }
  }

  rememberHead(etag) {
    const d = this.decoder;
    if (!d.toc || !etag) return;
    const manifest = d.toc[0];
    if (d.offset < manifest.end) return;
    const key = `${this.source.getKey()}|${etag}`;
    if (heads.has(key) || this.headBytes === undefined) return;
    heads.set(key, { etag, bytes: this.headBytes.subarray(0, manifest.end) });
  }

  /** Whether the head (header, TOC, manifest) has been read. */
  pastHead() {
    const d = this.decoder;
    return !!d.toc && d.next > 0;
  }

  async runRanges() {
    let failures = 0;
    for (;;) {
      let end = this.nextEnd();
      if (end === null) return;
      if (this.total !== null) end = Math.min(end, this.total);
      // Resume at the last complete piece (a partial one is fetched again).
      this.decoder.dropPartial();
      const start = this.decoder.resumeAt;
      if (end <= start) return;
      if (this.pastHead() && this.gate && !this.gate.open) {
        await this.gate.wait(this.abort.signal);
        continue;
      }
      let got;
      try {
        got = await this.source.getBytes(start, end - start, this.abort.signal);
        failures = 0;
      } catch (err) {
        if (err instanceof FetchError && err.retry && failures < RETRIES) {
          failures++;
          this.on.note?.(`${err.message}; retrying from byte ${start} (${failures} of ${RETRIES})`);
          await sleep(250 * 2 ** failures);
          continue;
        }
        throw err;
      }
      if (start === 0) this.headBytes = got.data;
      this.feed(got.data);
      this.rememberHead(got.etag);
      if (got.data.length < end - start) {
        if (this.decoder.header && start + got.data.length >= this.decoder.header.fileLength) return;
        throw new FetchError(`${this.source.getKey()}: ${got.data.length} of ${end - start} bytes at ${start}: the file is shorter than its header says`, false);
      }
    }
  }

  /** lfm-serve's stream route: one response, fed as it arrives. Errors leave the rest to ranges. */
  async runStream() {
    let res;
    try {
      res = await fetch(this.streamUrl, { signal: this.abort.signal });
    } catch (err) {
      if (err.name === 'AbortError') throw err;
      this.on.note?.(`stream failed (${err.message}); reading by ranges`);
      return;
    }
    if (!res.ok || !res.body) {
      this.on.note?.(`stream: HTTP ${res.status}; reading by ranges`);
      return;
    }
    const etag = res.headers.get('ETag');
    if (etag && !etag.startsWith('W/')) this.source.expect?.(etag);
    const reader = res.body.getReader();
    let head = [];
    let headLen = 0;
    try {
      for (;;) {
        const { done, value } = await reader.read();
        if (done) break;
        if (!this.decoder.toc || this.decoder.next === 0) {
          head.push(value);
          headLen += value.length;
        }
        this.feed(value);
        if (head && this.decoder.toc && this.decoder.next > 0) {
          const all = new Uint8Array(headLen);
          let o = 0;
          for (const p of head) {
            all.set(p, o);
            o += p.length;
          }
          this.headBytes = all;
          this.rememberHead(etag);
          head = null;
        }
        if (this.gate && !this.gate.open && this.pastHead()) {
          // Out of view: the rest by ranges once back in view.
          reader.cancel().catch(() => {});
          this.on.note?.(`paused at byte ${this.decoder.resumeAt} (out of view)`);
          break;
        }
      }
    } catch (err) {
      if (err.name === 'AbortError') throw err;
      if (err.name === 'FormatError') throw err;
      this.on.note?.(`stream cut at byte ${this.decoder.offset + this.decoder.pendingLen} (${err.message}); resuming by range from byte ${this.decoder.resumeAt}`);
    }
  }
}
