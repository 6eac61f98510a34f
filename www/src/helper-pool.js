// Helper workers of the locate worker: every core of the machine on one photo.
//
// Each helper (./helper-worker.js) has its own WebAssembly instance and model. The pipeline
// (`Localizer.locateWith`, src/wasm/helpers.rs) calls `ready()` and `submit(kind, context, jobs)`:
// a batch of byte jobs (network passes of a view's crops, reranks of retrieved tiles) spread over
// the ready helpers while the locate worker computes its own share. Plain messages, no
// SharedArrayBuffer, so this works on any static server, cross-origin isolated or not.
//
// A helper that fails a batch rejects it (the locate worker then computes it itself, with the
// same result); a helper whose worker dies or whose instance traps is replaced, up to
// MAX_RESPAWNS times in all.

const MAX_RESPAWNS = 4;

export class HelperPool {
  /**
   * @param {{count: number, module: WebAssembly.Module, model: ArrayBuffer, base: string,
   *          onReady?: (ready: number, ms: number) => void}} opts
   */
  constructor({ count, module, model, base, onReady }) {
    this.init = { module, model, base };
    this.onReady = onReady || (() => {});
    this.t0 = performance.now();
    this.helpers = [];
    this.batches = new Map();
    this.nextBatch = 0;
    this.respawns = 0;
    /** Batches the helpers answered, in all. */
    this.answered = 0;
    for (let i = 0; i < count; i++) this.spawn();
  }

  spawn() {
    const worker = new Worker(new URL('./helper-worker.js', import.meta.url), { type: 'module', name: 'skyloc-helper' });
    const h = { worker, ready: false, dead: false };
    this.helpers.push(h);
    worker.onmessage = (e) => this.onMessage(h, e.data);
    worker.onerror = (e) => {
      e.preventDefault();
      this.retire(h, e.message || 'the helper stopped');
    };
    worker.onmessageerror = () => this.retire(h, 'a message could not be read');
    worker.postMessage({ type: 'init', ...this.init });
  }

  /** Helpers ready to take jobs now. */
  ready() {
    return this.helpers.filter((h) => h.ready).length;
  }

  /**
   * Posts `jobs` (Uint8Arrays, transferred) of `kind` sharing `context` to the ready helpers,
   * job j to helper j mod n; a promise of the results (Uint8Arrays) in the jobs' order.
   */
  submit(kind, context, jobs) {
    const ready = this.helpers.filter((h) => h.ready);
    if (!ready.length) return Promise.reject(new Error('no helper is ready'));
    const batch = ++this.nextBatch;
    return new Promise((resolve, reject) => {
      this.batches.set(batch, { results: new Array(jobs.length), waiting: new Set(ready), resolve, reject });
      ready.forEach((h, k) => {
        const mine = [];
        for (let j = k; j < jobs.length; j += ready.length) mine.push({ index: j, bytes: jobs[j] });
        h.worker.postMessage({ type: 'batch', batch, kind, context, jobs: mine }, mine.map((m) => m.bytes.buffer));
      });
    });
  }

  onMessage(h, m) {
    if (m.type === 'ready') {
      h.ready = true;
      this.onReady(this.ready(), performance.now() - this.t0);
    } else if (m.type === 'init-error') {
      this.retire(h, m.message, false);
    } else if (m.type === 'results' || m.type === 'failed') {
      const b = this.batches.get(m.batch);
      if (!b) return;
      if (m.type === 'failed') {
        this.batches.delete(m.batch);
        b.reject(new Error(m.message));
        if (m.fatal) this.retire(h, m.message);
        return;
      }
      for (const r of m.results) b.results[r.index] = new Uint8Array(r.bytes);
      b.waiting.delete(h);
      if (!b.waiting.size) {
        this.batches.delete(m.batch);
        this.answered++;
        b.resolve(b.results);
      }
    }
  }

  /** Takes `h` out: its batches fail (computed by the locate worker); replaced if `respawn`. */
  retire(h, why, respawn = true) {
    if (h.dead) return;
    h.dead = true;
    h.ready = false;
    h.worker.terminate();
    this.helpers = this.helpers.filter((x) => x !== h);
    for (const [id, b] of this.batches) {
      if (b.waiting.has(h)) {
        this.batches.delete(id);
        b.reject(new Error(`a helper stopped: ${why}`));
      }
    }
    if (respawn && this.respawns < MAX_RESPAWNS) {
      this.respawns++;
      this.spawn();
    }
  }
}
