// Decoding off the page's thread: chunks in (stored bytes, transferred),
// messages out (layer data transferred). A worker of the pool (pool.js)
// decodes for several viewers, each a session named by `id`; `begin`
// (re)starts a session (a restart from the head drops the old one), `end`
// drops it. Each session's chunks are decoded in order, one at a time.

import { DecodeSession, transferables } from './session.js';

const sessions = new Map(); // id → { session, generation, queue }

self.onmessage = (ev) => {
  const msg = ev.data;
  const id = msg.id ?? 0;
  if (msg.type === 'begin') {
    sessions.set(id, { session: new DecodeSession(msg.header, msg.limits), generation: msg.generation, queue: Promise.resolve() });
    return;
  }
  if (msg.type === 'end') {
    sessions.delete(id);
    return;
  }
  if (msg.type !== 'chunk') return;
  const s = sessions.get(id);
  if (!s || s.generation !== msg.generation) return;
  const gen = msg.generation;
  s.queue = s.queue.then(async () => {
    if (sessions.get(id) !== s || !s.session) return;
    try {
      for (const out of await s.session.chunk(msg.entry, msg.stored)) {
        out.generation = gen;
        out.id = id;
        self.postMessage(out, transferables(out));
      }
    } catch (err) {
      s.session = null;
      self.postMessage({ type: 'error', id, generation: gen, message: err && err.message ? err.message : String(err), where: err && err.where });
    }
  });
};
