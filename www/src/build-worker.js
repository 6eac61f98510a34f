// The region-build Web Worker: the same Rust code as `skyloc bundle` (WASM), cutting the user's
// georeferenced imagery into tiles and describing them into a bundle written straight into the
// Origin Private File System (or into memory where the window has none). It runs beside the
// locate worker, so photos keep being localized during a build. Cancel = the page terminates it.
//
// Messages in:
//   {type:'init', base, wasm: WebAssembly.Module, model: ArrayBuffer}
//   {type:'plan', names, files, options, photos, footprints}   options: {name, sides_m?, crs?,
//                                                  max_keypoints?}; photos: Files, footprints: short
//                                                  sides (m) of located photos: they choose the side
//   {type:'build', names, files, options, id}      writes regions/<id>.skyb (OPFS) …
//   {type:'build', names, files, options, memory: true}   … or returns the bytes
// Messages out:
//   {type:'ready', tile_ms}                        tile_ms: one tile's network pass here
//   {type:'plan', plan, sides}                     sides: {sides_m, basis, …} when chosen here
//   {type:'progress', ev: {done, total, written, image}}
//   {type:'built', info: {tiles, left_out, bytes}, bytes?: ArrayBuffer}
//   {type:'error', stage: 'init'|'plan'|'build', message}

let localizer = null;

function post(msg, transfer) {
  self.postMessage(msg, transfer || []);
}

function errMessage(e) {
  if (e instanceof Error) return e.message;
  if (e && e.name && e.message) return `${e.name}: ${e.message}`;
  return String(e);
}

async function init({ base, wasm, model }) {
  const mod = await import(/* @vite-ignore */ new URL('pkg/skyloc.js', base).href);
  await mod.default({ module_or_path: wasm });
  localizer = mod.Localizer.withModel(new Uint8Array(model));
  post({ type: 'ready', tile_ms: localizer.tileCostMs() });
}

function plan({ names, files, options, photos, footprints }) {
  let sides = null;
  const opts = { ...options };
  if (!opts.sides_m) {
    sides = plainOf(localizer.autoTileSides(photos || [], Float64Array.from(footprints || [])));
    opts.sides_m = sides.sides_m;
  }
  const p = plainOf(localizer.planRegion(names, files, opts));
  post({ type: 'plan', plan: p, sides, options: opts });
}

async function build({ names, files, options, id, memory }) {
  let last = 0;
  const progress = (ev) => {
    const now = performance.now();
    if (now - last > 100 || ev.done >= ev.total) {
      last = now;
      post({ type: 'progress', ev: plainOf(ev) });
    }
  };
  if (memory) {
    const bytes = localizer.buildRegionBytes(names, files, options, progress);
    const info = { tiles: null, left_out: null, bytes: bytes.byteLength };
    post({ type: 'built', info, bytes: bytes.buffer }, [bytes.buffer]);
    return;
  }
  const root = await navigator.storage.getDirectory();
  const dir = await root.getDirectoryHandle('regions', { create: true });
  const fh = await dir.getFileHandle(`${id}.skyb`, { create: true });
  const handle = await fh.createSyncAccessHandle();
  try {
    const info = plainOf(localizer.buildRegion(names, files, options, handle, progress));
    handle.close();
    post({ type: 'built', info });
  } catch (e) {
    handle.close();
    await dir.removeEntry(`${id}.skyb`).catch(() => {});
    throw e;
  }
}

/** serde-wasm-bindgen may hand back Maps; the page wants plain objects. */
function plainOf(v) {
  if (v instanceof Map) return Object.fromEntries([...v].map(([k, x]) => [k, plainOf(x)]));
  if (Array.isArray(v)) return v.map(plainOf);
  if (v && typeof v === 'object' && !ArrayBuffer.isView(v)) {
    return Object.fromEntries(Object.entries(v).map(([k, x]) => [k, plainOf(x)]));
  }
  return v;
}

self.onmessage = async (e) => {
  const m = e.data;
  const stage = m.type;
  try {
    if (m.type === 'init') await init(m);
    else if (m.type === 'plan') plan(m);
    else if (m.type === 'build') await build(m);
  } catch (err) {
    post({ type: 'error', stage, message: errMessage(err) });
  }
};
