// The decoder workers, shared by every viewer on the page: a page of ten
// archives runs a few workers, not ten. Each viewer opens a `Decoding`
// (a session on the least busy worker); where module workers cannot start,
// it decodes on the page's thread instead, in the same order.

import { DecodeSession } from './session.js';

// Decoding is one core's work per archive at a time; beyond a few workers
// the page's own thread (uploads, drawing) is what waits.
const MAX_WORKERS = 4;

class Pool {
  constructor() {
    this.workers = []; // { worker, sessions: Set<id>, broken }
    this.handlers = new Map(); // id → onMessage
    this.nextId = 1;
    const cores = (typeof navigator !== 'undefined' && navigator.hardwareConcurrency) || 2;
    this.size = Math.max(1, Math.min(MAX_WORKERS, cores - 1));
  }

  /** A worker for a new session, or null where none can start. */
  pick() {
    const live = this.workers.filter((w) => !w.broken);
    const idle = live.find((w) => w.sessions.size === 0);
    if (idle) return idle;
    if (this.workers.length < this.size) {
      let worker;
      try {
        worker = new Worker(new URL('./worker.js', import.meta.url), { type: 'module' });
      } catch {
        worker = null;
      }
      if (worker) {
        const w = { worker, sessions: new Set(), broken: false };
        worker.onmessage = (ev) => this.handlers.get(ev.data.id)?.(ev.data);
        worker.onerror = (ev) => {
          ev.preventDefault();
          w.broken = true;
          for (const id of w.sessions) this.handlers.get(id)?.({ type: 'error', id, generation: null, message: `the decoding worker failed: ${ev.message || 'could not load'}` });
        };
        this.workers.push(w);
        return w;
      }
    }
    if (!live.length) return null;
    return live.reduce((a, b) => (b.sessions.size < a.sessions.size ? b : a));
  }

  open(onMessage, { worker = true } = {}) {
    const id = this.nextId++;
    const w = worker ? this.pick() : null;
    return new Decoding(this, id, w, onMessage);
  }
}

/** One viewer's decoding: `begin` per header, `chunk` in TOC order, `close`. */
export class Decoding {
  constructor(pool, id, w, onMessage) {
    this.pool = pool;
    this.id = id;
    this.w = w;
    this.onMessage = onMessage;
    this.generation = 0;
    this.local = null;
    this.queue = Promise.resolve();
    if (w) {
      w.sessions.add(id);
      pool.handlers.set(id, (m) => {
        if (m.generation === null) m.generation = this.generation;
        if (m.generation === this.generation) onMessage(m);
      });
    }
  }

  /** Where the decoding runs, for the HUD. */
  get where() {
    return this.w ? `worker ${this.pool.workers.indexOf(this.w) + 1} of ${this.pool.workers.length}` : 'page thread';
  }

  begin(header, limits) {
    this.generation++;
    if (this.w) this.w.worker.postMessage({ type: 'begin', id: this.id, generation: this.generation, header, limits });
    else this.local = new DecodeSession(header, limits);
  }

  chunk(entry, stored) {
    if (this.w) {
      this.w.worker.postMessage({ type: 'chunk', id: this.id, generation: this.generation, entry, stored }, [stored.buffer]);
      return;
    }
    const gen = this.generation;
    this.queue = this.queue.then(async () => {
      if (!this.local || gen !== this.generation) return;
      try {
        for (const m of await this.local.chunk(entry, stored)) {
          m.generation = gen;
          this.onMessage(m);
        }
      } catch (err) {
        this.local = null;
        this.onMessage({ type: 'error', generation: gen, message: err.message });
      }
    });
  }

  close() {
    this.generation++;
    this.local = null;
    if (this.w) {
      this.w.worker.postMessage({ type: 'end', id: this.id });
      this.w.sessions.delete(this.id);
      this.pool.handlers.delete(this.id);
      this.w = null;
    }
  }
}

let shared = null;
/** The page's pool (created on first use). */
export function pool() {
  if (!shared) shared = new Pool();
  return shared;
}
