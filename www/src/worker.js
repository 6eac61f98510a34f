// The pipeline's Web Worker. It owns the WASM module, the model and the region bundle, and runs
// `Localizer.locateWith`, sharing each photo's network passes and tile reranks with helper workers
// (./helper-pool.js: one per further core, started once this worker is ready; until one is ready,
// or with none, the photo is computed here alone, to the same fix). Messages are handled one at a
// time, in order; the page stays responsive because all of that is here.
//
// Messages in:
//   {type:'prefetch', base}   start fetching the module and the model (and asking whether the
//                             bundle can be read by Range) before 'init', while the page sets up
//   {type:'init', base, mock, cached?: {wasm?: ArrayBuffer|WebAssembly.Module, model, bundle},
//    regions?: [{id, file: Blob}], active?: [id], helpers?: n}   regions: stored or opened ones to
//                                                  reopen; active: ids to search ('default' = the
//                                                  built-in); helpers: how many helper workers
//                                                  (default: the further cores, at most MAX_HELPERS)
//   {type:'locate', job, bytes: ArrayBuffer, name, heightVeto}
//   {type:'add-region', id, file: Blob, activate}  open a bundle file (lazily read) as `id`
//   {type:'remove-region', id}
//   {type:'set-active', ids}
// Messages out:
//   {type:'load', asset, loaded, total}                 download progress (bytes)
//   {type:'assets', wasm, model, bundle}                the downloaded bytes, for a fast respawn
//   {type:'ready', engine, tiles, regions, images: [], timings, sizes}   sizes.bundle_total: a
//                                                        bundle read lazily by Range requests
//   {type:'images', images: [{id, mime, bytes}], done, total}   map images, in batches after ready
//   {type:'init-error', message}
//   {type:'progress', job, ev}                          a pipeline stage reports
//   {type:'result', job, report, wall_ms, wasm_bytes, helpers}   wasm_bytes: the instance's
//                                                        memory; helpers: {ready (at the start),
//                                                        batches (they answered for this photo)}
//   {type:'error', job, message, fatal}                 fatal: the WASM instance is unusable
//   {type:'ready', …, opened: [{id, info}|{id, error}], active}   regions reopened at init
//   {type:'helpers', ready, ms}                          a helper became ready, ms after 'ready'
//   {type:'region-added', id, info, open_ms, wasm_bytes} / {type:'region-error', id, message}
//     open_ms: the bundle's opening (its index read and checked); wasm_bytes as for 'result'
//   {type:'active', active, tiles, regions} / {type:'active-error', message}   after a change;
//                                                        tile ids change with the active set

import { HelperPool } from './helper-pool.js';

/** The assets the worker loads, relative to the page's base URL. */
const ASSETS = {
  wasm: 'pkg/skyloc_bg.wasm',
  model: 'models/skyloc.onnx',
  bundle: 'bundle/default.skyb',
};

/** Helper workers at most: beyond a few, the per-photo batches are too short to share. */
const MAX_HELPERS = 7;

let localizer = null;
let broken = false;
/** The helper workers (./helper-pool.js), or null (the mock engine, one core, `helpers: 0`). */
let pool = null;
/** The WebAssembly instance's memory: its size is reported with each result (it only grows). */
let wasmMemory = null;

function post(msg, transfer) {
  self.postMessage(msg, transfer || []);
}

async function fetchWithProgress(asset, url) {
  const res = await fetch(url, { cache: 'no-cache' });
  if (!res.ok) {
    throw new Error(`${asset}: ${url} answered HTTP ${res.status}${res.status === 404 ? ' (not built? run `npm run build`)' : ''}`);
  }
  // A precompressed response's Content-Length is of the encoded bytes; the bundled server also
  // sends the decoded length, which the streamed (decoded) body is counted against.
  const total = Number(res.headers.get('X-Decoded-Length') || (res.headers.get('Content-Encoding') ? 0 : res.headers.get('Content-Length'))) || 0;
  if (!res.body) {
    const buf = await res.arrayBuffer();
    post({ type: 'load', asset, loaded: buf.byteLength, total: buf.byteLength });
    return buf;
  }
  const reader = res.body.getReader();
  const chunks = [];
  let loaded = 0;
  let lastPost = 0;
  post({ type: 'load', asset, loaded: 0, total });
  for (;;) {
    const { done, value } = await reader.read();
    if (done) break;
    chunks.push(value);
    loaded += value.byteLength;
    const now = performance.now();
    if (now - lastPost > 50) {
      lastPost = now;
      post({ type: 'load', asset, loaded, total });
    }
  }
  post({ type: 'load', asset, loaded, total: total || loaded });
  const out = new Uint8Array(loaded);
  let off = 0;
  for (const c of chunks) {
    out.set(c, off);
    off += c.byteLength;
  }
  return out.buffer;
}

async function loadEngine(base, mock, wasmSource) {
  if (mock) {
    if (!__SKYLOC_MOCK__) throw new Error('this build has no mock engine (build with SKYLOC_WEB_MOCK=1)');
    const m = await import('../../tests/e2e/mock-localizer.js');
    return { engine: 'mock', Localizer: m.MockLocalizer, prepare: m.prepareMock };
  }
  const url = new URL('pkg/skyloc.js', base).href;
  let mod;
  try {
    mod = await import(/* @vite-ignore */ url);
  } catch (e) {
    throw new Error(`wasm package: cannot load ${url} (${e.message}); run \`npm run build\``);
  }
  const exports = await mod.default({ module_or_path: wasmSource });
  wasmMemory = exports && exports.memory ? exports.memory : null;
  if (typeof mod.Localizer !== 'function') throw new Error('wasm package: no Localizer export');
  return { engine: 'wasm', Localizer: mod.Localizer, prepare: null };
}

/**
 * The bundle's length when the server answers Range requests for it (`Accept-Ranges: bytes` on a
 * HEAD): then the worker reads it lazily (its index at start, a photo's candidate tiles after),
 * never whole. `null` otherwise: then it is downloaded whole, as any static server allows.
 */
async function rangeableLength(url) {
  try {
    const res = await fetch(url, { method: 'HEAD', cache: 'no-cache' });
    const len = Number(res.headers.get('Content-Length'));
    return res.ok && res.headers.get('Accept-Ranges') === 'bytes' && len > 0 ? len : null;
  } catch {
    return null;
  }
}

/** Fetches started by 'prefetch': {base, t0, lazy: Promise, fetches: {wasm, model: Promise<{bytes, ms}>}}. */
let early = null;

function prefetch({ base }) {
  const start = (asset) => {
    const t = performance.now();
    const p = fetchWithProgress(asset, new URL(ASSETS[asset], base).href).then((b) => ({ bytes: b, ms: performance.now() - t }));
    p.catch(() => {}); // awaited (and reported) by init
    return p;
  };
  const lazy = rangeableLength(new URL(ASSETS.bundle, base).href);
  early = { base, t0: performance.now(), lazy, fetches: { wasm: start('wasm'), model: start('model') } };
}

async function init({ base, mock, cached, mockScale, regions, active, helpers }) {
  self.__skylocMockScale = mockScale || 1;
  const t0 = performance.now();
  const timings = {};
  const sizes = {};
  const fetched = {};
  const bundleUrl = new URL(ASSETS.bundle, base).href;
  const pre = early && early.base === base && !mock ? early : null;
  early = null;
  if (pre) timings.prefetch_lead = t0 - pre.t0;
  const lazyBundle = mock || (cached && cached.bundle) ? null : await (pre ? pre.lazy : rangeableLength(bundleUrl));
  const need = mock ? ['model', 'bundle'] : lazyBundle ? ['wasm', 'model'] : ['wasm', 'model', 'bundle'];
  const bytes = {};
  await Promise.all(
    need.map(async (asset) => {
      const c = cached && cached[asset];
      if (c) {
        bytes[asset] = c;
      } else if (pre && pre.fetches[asset]) {
        const r = await pre.fetches[asset];
        bytes[asset] = r.bytes;
        timings[`fetch_${asset}`] = r.ms;
        fetched[asset] = r.bytes;
      } else {
        const t = performance.now();
        try {
          bytes[asset] = await fetchWithProgress(asset, new URL(ASSETS[asset], base).href);
        } catch (e) {
          if (mock) {
            bytes[asset] = new ArrayBuffer(0);
            return;
          }
          throw e;
        }
        timings[`fetch_${asset}`] = performance.now() - t;
        fetched[asset] = bytes[asset];
      }
      sizes[asset] = bytes[asset] instanceof ArrayBuffer ? bytes[asset].byteLength : null;
    }),
  );
  timings.fetch_total = performance.now() - t0;
  if (Object.keys(fetched).length) {
    post({ type: 'assets', ...fetched });
  }

  let wasmSource = null;
  if (!mock) {
    const t = performance.now();
    wasmSource = bytes.wasm instanceof WebAssembly.Module ? bytes.wasm : await WebAssembly.compile(bytes.wasm);
    timings.compile = performance.now() - t;
    if (!(bytes.wasm instanceof WebAssembly.Module)) post({ type: 'assets', wasm_module: wasmSource });
  }
  const t1 = performance.now();
  const eng = await loadEngine(base, mock, wasmSource);
  if (eng.prepare) await eng.prepare();
  timings.instantiate = performance.now() - t1;

  const t2 = performance.now();
  try {
    if (lazyBundle) {
      // Two steps, timed apart: the model (parse, optimize) and the bundle's index (Range reads).
      localizer = eng.Localizer.withModel(new Uint8Array(bytes.model));
      timings.model = performance.now() - t2;
      const tb = performance.now();
      localizer.addBundleUrl('default', bundleUrl, lazyBundle);
      localizer.setActive(['default']);
      timings.bundle_open = performance.now() - tb;
      sizes.bundle_total = lazyBundle;
    } else {
      localizer = new eng.Localizer(new Uint8Array(bytes.model), new Uint8Array(bytes.bundle));
    }
  } catch (e) {
    throw new Error(`loading the model and bundle failed: ${errMessage(e)}`);
  }
  timings.localizer = performance.now() - t2;

  const opened = reopen(regions || []);
  if (active) {
    const ok = active.filter((id) => id === 'default' || opened.some((o) => o.id === id && o.info));
    try {
      localizer.setActive(ok);
    } catch (e) {
      opened.push({ id: null, error: `the stored active set could not be restored: ${errMessage(e)}` });
    }
  }
  const tiles = plain(localizer.tiles());
  timings.worker_total = performance.now() - t0;
  post({ type: 'ready', engine: eng.engine, tiles, regions: plain(localizer.regions()), images: [], timings, sizes, opened, active: activeIds() });
  streamImages(tiles);
  if (!mock) startHelpers(helpers, wasmSource, bytes.model, base);
}

/** Starts the helper workers once this one is ready, so they do not slow its start. */
function startHelpers(requested, module, model, base) {
  const cores = Number(self.navigator && navigator.hardwareConcurrency) || 1;
  const count = Number.isInteger(requested) ? Math.max(0, Math.min(requested, MAX_HELPERS)) : Math.min(cores - 1, MAX_HELPERS);
  if (count < 1 || typeof localizer.locateWith !== 'function') return;
  pool = new HelperPool({ count, module, model, base, onReady: (ready, ms) => post({ type: 'helpers', ready, ms }) });
}

/** Opens each of `regions` ({id, file}); one that fails is reported, the others still open. */
function reopen(regions) {
  const out = [];
  for (const r of regions) {
    try {
      out.push({ id: r.id, info: plain(localizer.addBundleFile(r.id, r.file)) });
    } catch (e) {
      out.push({ id: r.id, error: errMessage(e) });
    }
  }
  return out;
}

function activeIds() {
  return typeof localizer.active === 'function' ? [...localizer.active()] : ['default'];
}

/** Posts the active set after a change, and streams the new tiles' images. */
function postActive() {
  const tiles = plain(localizer.tiles());
  post({ type: 'active', active: activeIds(), tiles, regions: plain(localizer.regions()) });
  streamImages(tiles);
}

function addRegion({ id, file, activate }) {
  if (!localizer || broken) {
    post({ type: 'region-error', id, message: 'internal: the engine is not ready' });
    return;
  }
  let info;
  const t0 = performance.now();
  try {
    info = plain(localizer.addBundleFile(id, file));
  } catch (e) {
    post({ type: 'region-error', id, message: errMessage(e) });
    return;
  }
  const wasmBytes = wasmMemory ? wasmMemory.buffer.byteLength : null;
  post({ type: 'region-added', id, info, open_ms: performance.now() - t0, wasm_bytes: wasmBytes });
  if (activate) setActive({ ids: [...new Set([...activeIds(), id])] });
}

function setActive({ ids }) {
  try {
    localizer.setActive(ids);
  } catch (e) {
    post({ type: 'active-error', message: errMessage(e) });
  }
  postActive();
}

function removeRegion({ id }) {
  try {
    localizer.removeBundle(id);
  } catch (e) {
    post({ type: 'active-error', message: errMessage(e) });
  }
  postActive();
}

/** Tile images read and posted per message after 'ready'; photos queued meanwhile run between. */
const IMAGE_BATCH = 16;

let imageStream = 0;

/** Posts the map images of `tiles` in batches ({type:'images'}), one batch per macrotask; a newer
 * call (the active set changed) stops an older stream. */
function streamImages(tiles) {
  let next = 0;
  const stream = ++imageStream;
  const step = () => {
    if (!localizer || broken || stream !== imageStream) return;
    const images = [];
    const transfer = [];
    for (const end = Math.min(next + IMAGE_BATCH, tiles.length); next < end; next++) {
      const t = tiles[next];
      try {
        const copy = localizer.tile_image(t.id).slice();
        images.push({ id: t.id, mime: t.image_mime, bytes: copy.buffer });
        transfer.push(copy.buffer);
      } catch (e) {
        images.push({ id: t.id, mime: t.image_mime, bytes: null, error: errMessage(e) });
      }
    }
    post({ type: 'images', images, done: next, total: tiles.length }, transfer);
    if (next < tiles.length) setTimeout(step, 0);
  };
  setTimeout(step, 0);
}

function errMessage(e) {
  if (e instanceof Error) return e.message;
  if (typeof e === 'string') return e;
  try {
    return JSON.stringify(e);
  } catch {
    return String(e);
  }
}

/** An error the Rust side raised on purpose carries one of these kinds; anything else is a trap. */
const KINDS = /^(bad_input|unsupported|limits|internal|too_few_matches)\b/;

async function locate({ job, bytes, heightVeto }) {
  if (!localizer || broken) {
    post({ type: 'error', job, message: 'internal: the engine is not ready', fatal: true });
    return;
  }
  const t0 = performance.now();
  let lastPost = 0;
  const progress = (ev) => {
    const now = performance.now();
    const final = ev && ev.done >= ev.total;
    if (final || now - lastPost > 30) {
      lastPost = now;
      post({
        type: 'progress',
        job,
        ev: { stage: ev.stage, done: ev.done, total: ev.total, elapsed_ms: ev.elapsed_ms },
      });
    }
  };
  try {
    const photo = new Uint8Array(bytes);
    const veto = heightVeto !== false;
    const ready = pool ? pool.ready() : 0;
    const answered = pool ? pool.answered : 0;
    const report = ready ? await localizer.locateWith(photo, progress, veto, pool) : localizer.locate(photo, progress, veto);
    const helpers = { ready, batches: pool ? pool.answered - answered : 0 };
    post({ type: 'result', job, report: plain(report), wall_ms: performance.now() - t0, wasm_bytes: wasmMemory ? wasmMemory.buffer.byteLength : null, helpers });
  } catch (e) {
    const message = errMessage(e);
    const deliberate = e instanceof Error && !(e instanceof WebAssembly.RuntimeError) && KINDS.test(message);
    if (!deliberate) broken = true;
    post({ type: 'error', job, message: deliberate ? message : `internal: the engine crashed (${message})`, fatal: !deliberate });
  }
}

/** serde-wasm-bindgen may hand back Maps for maps; the page wants plain objects. */
function plain(v) {
  if (v instanceof Map) {
    const o = {};
    for (const [k, x] of v) o[k] = x === undefined ? null : plain(x);
    return o;
  }
  if (Array.isArray(v)) return v.map(plain);
  if (v && typeof v === 'object' && !ArrayBuffer.isView(v)) {
    const o = {};
    for (const k of Object.keys(v)) o[k] = v[k] === undefined ? null : plain(v[k]);
    return o;
  }
  return v;
}

/** Messages are handled one after another: a locate awaiting its helpers finishes first. */
let queue = Promise.resolve();

self.onmessage = (e) => {
  queue = queue.then(() => handle(e.data));
};

async function handle(msg) {
  if (msg.type === 'prefetch') {
    prefetch(msg);
  } else if (msg.type === 'init') {
    try {
      await init(msg);
    } catch (err) {
      post({ type: 'init-error', message: errMessage(err) });
    }
  } else if (msg.type === 'locate') {
    await locate(msg);
  } else if (msg.type === 'add-region') {
    addRegion(msg);
  } else if (msg.type === 'remove-region') {
    removeRegion(msg);
  } else if (msg.type === 'set-active') {
    setActive(msg);
  }
}
