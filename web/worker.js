// Decoding off the page's thread: chunks in (stored bytes, transferred),
// messages out (layer data transferred). One session at a time; `begin`
// starts another (a restart from the head drops the old one).

import { DecodeSession, transferables } from './session.js';

let session = null;
let queue = Promise.resolve();
let generation = 0;

self.onmessage = (ev) => {
  const msg = ev.data;
  if (msg.type === 'begin') {
    generation = msg.generation;
    session = new DecodeSession(msg.header, msg.limits);
    return;
  }
  if (msg.type !== 'chunk') return;
  const gen = msg.generation;
  // In order, one chunk at a time.
  queue = queue.then(async () => {
    if (gen !== generation || !session) return;
    try {
      for (const out of await session.chunk(msg.entry, msg.stored)) {
        out.generation = gen;
        self.postMessage(out, transferables(out));
      }
    } catch (err) {
      session = null;
      self.postMessage({ type: 'error', generation: gen, message: err && err.message ? err.message : String(err), where: err && err.where });
    }
  });
};
