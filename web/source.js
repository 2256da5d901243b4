// Byte sources: the one interface every reader path shares (PMTiles' shape).
//   getBytes(offset, length, signal) → Promise<{ data: Uint8Array, etag }>
//   getKey() → a string naming the bytes (the URL, the file's name)
// `data` may be shorter than asked at the end of the file.

/** The archive changed under us: a new ETag, or a 416 for a range that used to exist. */
export class EtagMismatch extends Error {
  constructor(message) {
    super(message);
    this.name = 'EtagMismatch';
  }
}

/** A request failed: HTTP status or network; `retry` says whether trying again can help. */
export class FetchError extends Error {
  constructor(message, retry) {
    super(message);
    this.name = 'FetchError';
    this.retry = retry;
  }
}

const strong = (etag) => (etag && !etag.startsWith('W/') ? etag : null);

/** HTTP byte ranges (any static host, or lfm-serve's /archives/NAME.lfm). */
export class FetchSource {
  constructor(url, { fetchImpl } = {}) {
    this.url = url;
    this.fetch = fetchImpl || ((...a) => fetch(...a));
    this.etag = null; // the first strong ETag seen; every later one must match
    this.mustReload = false;
    this.requests = 0;
  }
  getKey() {
    return this.url;
  }
  /** Expect this ETag (from a cached head): a different one is a mismatch. */
  expect(etag) {
    this.etag = etag;
  }
  async getBytes(offset, length, signal) {
    this.requests++;
    let res;
    try {
      res = await this.fetch(this.url, {
        headers: { Range: `bytes=${offset}-${offset + length - 1}` },
        signal,
        cache: this.mustReload ? 'reload' : 'default',
      });
    } catch (err) {
      if (err && err.name === 'AbortError') throw err;
      throw new FetchError(`${this.url}: ${err && err.message ? err.message : err}`, true);
    }
    if (res.status === 416) {
      // A range past the end: the file shrank (or changed) since its head was read.
      this.mustReload = true;
      throw new EtagMismatch(`${this.url}: range ${offset}+${length} no longer exists (416)`);
    }
    if (!res.ok) {
      throw new FetchError(`${this.url}: HTTP ${res.status} ${res.statusText}`.trim(), res.status >= 500 || res.status === 429);
    }
    const etag = strong(res.headers.get('ETag'));
    if (etag && this.etag && etag !== this.etag) {
      this.mustReload = true;
      this.etag = etag;
      throw new EtagMismatch(`${this.url} changed (ETag ${etag})`);
    }
    if (etag) this.etag = etag;
    if (res.status === 200) {
      // The host ignores ranges: read only up to what we asked for, then stop.
      const len = Number(res.headers.get('Content-Length'));
      if (offset > 0 && !(len > 0)) throw new FetchError(`${this.url}: the host does not serve byte ranges`, false);
      return { data: await readUpTo(res, offset, length), etag };
    }
    // A 206 must hold the range asked for: a cache or CDN that answers with
    // another one would feed the decoder bytes from the wrong place. The
    // header is readable cross-origin only when the host exposes it (lfm-serve
    // does); without it the bytes are taken as asked.
    const range = parseContentRange(res.headers.get('Content-Range'));
    if (range && range.start !== offset) {
      this.mustReload = true;
      throw new FetchError(`${this.url}: asked for bytes ${offset}-${offset + length - 1}, the host answered ${res.headers.get('Content-Range')}`, true);
    }
    const data = new Uint8Array(await res.arrayBuffer());
    if (range && data.length !== range.end - range.start + 1) {
      throw new FetchError(`${this.url}: Content-Range ${res.headers.get('Content-Range')} but ${data.length} bytes came`, true);
    }
    return { data: data.subarray(0, length), etag };
  }
}

/** `bytes START-END/TOTAL` (TOTAL may be `*`) as numbers; null when absent or another form. */
export function parseContentRange(value) {
  const m = /^\s*bytes\s+(\d+)-(\d+)\/(\d+|\*)\s*$/i.exec(value || '');
  if (!m) return null;
  return { start: Number(m[1]), end: Number(m[2]), total: m[3] === '*' ? null : Number(m[3]) };
}

// The bytes [offset, offset + length) of a whole-file 200 response, then abort.
async function readUpTo(res, offset, length) {
  const reader = res.body.getReader();
  const out = new Uint8Array(length);
  let pos = 0;
  let got = 0;
  while (got < length) {
    const { done, value } = await reader.read();
    if (done) break;
    const a = Math.max(offset - pos, 0);
    const b = Math.min(value.length, offset + length - pos);
    if (b > a) {
      out.set(value.subarray(a, b), got);
      got += b - a;
    }
    pos += value.length;
  }
  reader.cancel().catch(() => {});
  return out.subarray(0, got);
}

/** A local file (drag and drop, or a file input). */
export class FileSource {
  constructor(file) {
    this.file = file;
  }
  getKey() {
    return this.file.name;
  }
  async getBytes(offset, length) {
    const buf = await this.file.slice(offset, offset + length).arrayBuffer();
    return { data: new Uint8Array(buf), etag: null };
  }
}

/** Bytes in memory (tests). */
export class MemorySource {
  constructor(bytes, key = 'memory') {
    this.bytes = bytes;
    this.key = key;
    this.requests = 0;
  }
  getKey() {
    return this.key;
  }
  async getBytes(offset, length) {
    this.requests++;
    return { data: this.bytes.slice(offset, offset + length), etag: null };
  }
}
