// The engine's life cycle: the Web Worker (./worker.js) that runs the pipeline, its messages,
// download progress, and a respawn from the cached bytes and compiled module when it is cancelled,
// dies or traps. The message protocol is described at the top of worker.js.

import { $, fmt, mib } from './dom.js';
import { app } from './state.js';
import { drawBundle, drawTileImages } from './map.js';
import { setFixError } from './panel.js';
import { finishJob, onProgress, pump } from './jobs.js';
import { onActive, onActiveError, onReady, onRegionAdded, onRegionError, workerRegions } from './regions.js';

const params = new URLSearchParams(location.search);
/** `?mock=1`: the page asks the worker for the mock engine (a SKYLOC_WEB_MOCK=1 build only). */
export const MOCK = params.get('mock') === '1';
const BASE = new URL('.', location.href).href;
/** `?helpers=N`: that many helper workers (0: the locate worker alone); default one per further core. */
const HELPERS = params.has('helpers') ? Number(params.get('helpers')) : undefined;

/** Shows the engine's state (`document.body.dataset.worker`: loading / ready / error) and a line of text. */
export function setEngine(state, text) {
  document.body.dataset.worker = state;
  $('engine-text').textContent = text;
}

const loadState = {};
function showLoad() {
  let loaded = 0;
  let total = 0;
  for (const v of Object.values(loadState)) {
    loaded += v.loaded;
    total += v.total || v.loaded;
  }
  const bar = $('load-bar');
  bar.max = total || 1;
  bar.value = loaded;
  const pct = total ? Math.round((100 * loaded) / total) : 0;
  $('load-text').textContent = `${mib(loaded)} / ${mib(total)} MiB (${pct} %) — ${Object.entries(loadState)
    .map(([k, v]) => `${k} ${v.total ? Math.round((100 * v.loaded) / v.total) : '?'} %`)
    .join(', ')}`;
}

/**
 * Starts a worker (terminating the current one), handing it the bytes and module already
 * downloaded. With nothing downloaded yet it starts fetching them at once, and gets the stored
 * regions to reopen when `regionsReady` settles.
 */
export function spawnWorker(reason, regionsReady = Promise.resolve()) {
  if (app.worker) app.worker.terminate();
  app.workerReady = false;
  app.helpers = null;
  app.spawnT0 = performance.now();
  const w = new Worker(new URL('./worker.js', import.meta.url), { type: 'module', name: 'skyloc' });
  app.worker = w;
  setEngine('loading', reason ? `Restarting the engine (${reason})…` : 'Loading the engine…');
  const cached = {};
  if (app.cache.wasm_module) cached.wasm = app.cache.wasm_module;
  else if (app.cache.wasm) cached.wasm = app.cache.wasm;
  if (app.cache.model) cached.model = app.cache.model;
  if (app.cache.bundle) cached.bundle = app.cache.bundle;
  $('load-bar').hidden = Object.keys(cached).length === 3;
  w.onmessage = (e) => onWorkerMessage(w, e.data);
  w.onerror = (e) => {
    e.preventDefault();
    onWorkerDied(w, e.message || 'the worker stopped');
  };
  w.onmessageerror = () => onWorkerDied(w, 'a message could not be read');
  if (!MOCK && !cached.wasm && !cached.model) w.postMessage({ type: 'prefetch', base: BASE });
  regionsReady.finally(() => {
    if (app.worker !== w) return;
    const regions = MOCK ? {} : workerRegions();
    w.postMessage({ type: 'init', base: BASE, mock: MOCK, cached, mockScale: Number(params.get('mockscale') || 1), helpers: HELPERS, ...regions });
  });
}

function onWorkerDied(w, why) {
  if (w !== app.worker) return;
  const job = app.current;
  if (job) {
    app.current = null;
    finishJob(job, { error: `internal: the engine stopped while working (${why}); it was restarted, earlier results are kept` });
  }
  app.respawns++;
  if (app.everReady) spawnWorker('it stopped');
  else setEngine('error', `The engine failed to start: ${why}`);
}

function onWorkerMessage(w, m) {
  if (w !== app.worker) return;
  switch (m.type) {
    case 'load':
      loadState[m.asset] = { loaded: m.loaded, total: m.total };
      showLoad();
      break;
    case 'assets':
      for (const k of ['wasm', 'model', 'bundle', 'wasm_module']) if (m[k]) app.cache[k] = m[k];
      break;
    case 'images':
      drawTileImages(m.images);
      break;
    case 'helpers':
      app.helpers = { ready: m.ready, ms: m.ms };
      break;
    case 'ready': {
      app.workerReady = true;
      app.engine = m.engine;
      document.body.dataset.engine = m.engine;
      const now = performance.now();
      const info = { engine: m.engine, timings: m.timings, sizes: m.sizes, spawn_to_ready_ms: now - app.spawnT0 };
      if (!app.everReady) {
        info.cold_start_ms = now;
        app.readyInfo = info;
      } else {
        app.lastRespawn = info;
      }
      app.tiles = new Map(m.tiles.map((t) => [t.id, t]));
      app.regions = m.regions;
      drawBundle(m.tiles, m.regions, m.images);
      onReady(m);
      app.everReady = true;
      $('load-bar').hidden = true;
      const nt = m.tiles.length;
      setEngine(
        'ready',
        `${m.engine === 'mock' ? 'MOCK engine (not the real pipeline)' : 'Engine ready'} — ${m.regions.map((r) => r.name).join(', ') || 'no region'}, ${nt} tiles · ready in ${fmt(info.spawn_to_ready_ms / 1000, 1)} s`,
      );
      pump();
      break;
    }
    case 'init-error':
      setEngine('error', `The engine could not start: ${m.message}`);
      $('load-bar').hidden = true;
      setFixError(null, m.message);
      break;
    case 'progress':
      if (app.current && app.current.id === m.job) onProgress(app.current, m.ev);
      break;
    case 'result':
      if (app.current && app.current.id === m.job) {
        const job = app.current;
        app.current = null;
        job.tiles = app.tiles;
        job.footprintM = footprintOf(m.report);
        app.wasmBytes = m.wasm_bytes;
        finishJob(job, { report: m.report, wall_ms: m.wall_ms, helpers: m.helpers });
      }
      pump();
      break;
    case 'error':
      if (app.current && app.current.id === m.job) {
        const job = app.current;
        app.current = null;
        finishJob(job, { error: m.message });
      }
      if (m.fatal) {
        app.respawns++;
        spawnWorker('the last photo crashed it');
      } else pump();
      break;
    case 'region-added':
      onRegionAdded(m);
      break;
    case 'region-error':
      onRegionError(m);
      break;
    case 'active':
      onActive(m);
      break;
    case 'active-error':
      onActiveError(m);
      break;
    default:
      break;
  }
}

/** The short side of a located photo's ground footprint (m), from its scale prior; or null. */
function footprintOf(r) {
  const c = r && r.camera;
  const m = r && c ? r.photo_gsd_m * Math.min(c.width, c.height) : NaN;
  return Number.isFinite(m) && m > 0 ? m : null;
}

/** Stops the running photo: the worker is terminated (synchronous WASM cannot be interrupted) and a fresh one started. */
export function cancel() {
  const job = app.current;
  if (!job) return;
  app.current = null;
  finishJob(job, { cancelled: true });
  spawnWorker('cancelled');
}
