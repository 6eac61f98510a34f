// The Regions panel: the regions this page localizes against. The built-in demo region, and the
// user's own, opened from a `.skyb` bundle or built here from georeferenced imagery (GeoTIFF;
// PNG/JPEG with a world file or `.json` sidecar; a wildnav `map.csv` or aero-vloc
// `map_metadata.txt` with its images). Each is stored in the Origin Private File System
// (./region-store.js) and survives a reload, works offline, can be switched on and off (the
// active ones are searched together), renamed (the name shown here; the bundle is unchanged),
// deleted and downloaded as `.skyb`.
//
// A build runs in its own worker (./build-worker.js): plan first (tiles, storage, time, the
// files it cannot use), then the build with progress and Cancel. A failure at any step leaves
// the stored regions as they were.

import { $, el, fmt, mib } from './dom.js';
import { app } from './state.js';
import { drawBundle, drawStoredRegions, fitTo } from './map.js';
import { dropItems, folderInputItems, isHidden } from './folder.js';
import {
  bundleFile, importBundle, isQuotaError, listRegions, newRegionId, openStore, removeRegion, saveRecord, storageEstimate,
} from './region-store.js';

/** Id of the built-in region in the locate worker. */
export const DEFAULT_ID = 'default';

/** The estimated build time is tiles × one tile's network pass × this (cropping, JPEG, writing). */
const BUILD_OVERHEAD = 1.4;

/** Extensions that make a drop region imagery rather than photos. */
const REGION_EXT = /\.(skyb|tiff?|json|pgw|pngw|jgw|jpgw|tfw|wld|prj|csv|txt|msk)$/i;

/** Bundles larger than this are refused before they are copied (bytes): the bundle reader's limit. */
const MAX_BUNDLE_BYTES = 64 * 1024 ** 3;

const DEFAULT_ACTIVE_KEY = 'skyloc.defaultActive';

const state = {
  store: null,
  /** [{record, file}] stored (or, without OPFS, session-only) regions. */
  regions: [],
  defaultActive: true,
  /** Ids opened in the worker but not yet recorded: id → {name, origin, file}. */
  pending: new Map(),
  build: null,
};

/** Whether a drop of `paths` is a region (bundle or imagery) rather than photos. */
export function isRegionDrop(paths) {
  return paths.some((p) => REGION_EXT.test(p));
}

/** Largest PNG / JPEG reference image, bytes (decoded whole; the engine's own limit). */
const MAX_DECODED_IMAGE_BYTES = 1024 ** 3;
/** Largest GeoTIFF, bytes: read by window, through slices of the file. */
const MAX_TIFF_BYTES = 64 * 1024 ** 3;

function note(text, kind = 'info') {
  const n = $('region-note');
  n.textContent = text;
  n.dataset.kind = kind;
}

/** Opens the store and lists the stored regions; call before the locate worker starts. */
export async function initRegions() {
  try {
    state.defaultActive = localStorage.getItem(DEFAULT_ACTIVE_KEY) !== '0';
  } catch {
    state.defaultActive = true;
  }
  state.store = await openStore();
  if (state.store.dir) {
    try {
      state.regions = await listRegions(state.store.dir);
    } catch (e) {
      note(`The stored regions could not be listed: ${e.message}`, 'error');
    }
  } else {
    note(`Regions you open or build last until this page is closed: ${state.store.why}.`, 'warn');
  }
  wireInputs();
  render();
}

/** What the locate worker reopens at start (and after a restart). */
export function workerRegions() {
  return {
    regions: state.regions.map((r) => ({ id: r.record.id, file: r.file })),
    active: [...(state.defaultActive ? [DEFAULT_ID] : []), ...state.regions.filter((r) => r.record.active).map((r) => r.record.id)],
  };
}

/** The locate worker is ready: marks regions it could not reopen. */
export function onReady(m) {
  for (const o of m.opened || []) {
    const r = state.regions.find((x) => x.record.id === o.id);
    if (r) r.error = o.error || null;
    if (o.error) note(`${r ? r.record.name : 'A region'} could not be opened: ${o.error}`, 'error');
    if (r && o.info && r.record.recovered) {
      // Its record was lost (a write cut short): made again from the bundle.
      Object.assign(r.record, recordFields(o.info), { recovered: false });
      persist(r).catch(() => {});
    }
  }
  if (m.active) syncActive(m.active);
  render();
}

/** The active set changed in the worker: new tile ids, redraw. */
export function onActive(m) {
  app.tiles = new Map(m.tiles.map((t) => [t.id, t]));
  app.regions = m.regions;
  drawBundle(m.tiles, m.regions, []);
  syncActive(m.active);
  render();
}

export function onActiveError(m) {
  note(`The regions could not be switched: ${m.message}`, 'error');
}

/** Records the worker's active set; a stored region's switch follows it (a region refused
 * activation, e.g. a twin of an active one, is stored as off). */
function syncActive(active) {
  state.activeNow = active;
  for (const r of state.regions) {
    const on = active.includes(r.record.id);
    if (r.record.active !== on) {
      r.record.active = on;
      persist(r).catch(() => {});
    }
  }
}

function isActive(id) {
  return (state.activeNow || []).includes(id);
}

/** The record fields a bundle's `info` (from the worker) gives. */
function recordFields(info) {
  return {
    tiles: info.tiles,
    bounds: unionBounds(info.regions.map((x) => x.bounds).filter(Boolean)),
    regions: info.regions.map((x) => x.name),
  };
}

/** Writes region `r`'s record; writes of one region are queued (the store has no locking). */
function persist(r) {
  if (!state.store.dir) return Promise.resolve();
  r.saving = (r.saving || Promise.resolve()).catch(() => {}).then(() => saveRecord(state.store.dir, r.record));
  return r.saving;
}

/** A bundle opened in the worker: it becomes a stored region (its record written last). */
export async function onRegionAdded(m) {
  app.lastRegionOpen = { id: m.id, open_ms: m.open_ms, wasm_bytes: m.wasm_bytes };
  if (Number.isFinite(m.wasm_bytes)) app.wasmBytes = m.wasm_bytes;
  const p = state.pending.get(m.id);
  if (!p) return;
  state.pending.delete(m.id);
  const fields = recordFields(m.info);
  const bounds = fields.bounds;
  const record = {
    id: m.id, name: p.name, created: new Date().toISOString(), bytes: p.file.size, ...fields,
    active: true, origin: p.origin, sides_m: p.sides_m || null,
  };
  const r = { record, file: p.file };
  // Listed at once (the worker's active set may arrive meanwhile); shown once its record is stored.
  state.regions.push(r);
  try {
    await persist(r);
  } catch (e) {
    note(isQuotaError(e) ? 'The browser’s storage is full: the region could not be stored. Delete a region and try again.' : `The region could not be stored: ${e.message}`, 'error');
    state.regions = state.regions.filter((x) => x !== r);
    app.worker.postMessage({ type: 'remove-region', id: m.id });
    await removeRegion(state.store.dir, m.id);
    render();
    return;
  }
  render();
  note(`${p.name}: ${m.info.tiles} tiles, ${mib(p.file.size)} MiB — ${state.store.dir ? 'stored' : 'open until the page is closed'}.`, 'ok');
  if (bounds) fitTo(bounds);
}

export async function onRegionError(m) {
  const p = state.pending.get(m.id);
  state.pending.delete(m.id);
  if (state.store.dir) await removeRegion(state.store.dir, m.id);
  note(`${p ? p.name : 'The region'} cannot be used: ${m.message}`, 'error');
}

function unionBounds(list) {
  if (!list.length) return null;
  const b = [[90, 180], [-90, -180]];
  for (const [[s, w], [n, e]] of list) {
    b[0][0] = Math.min(b[0][0], s);
    b[0][1] = Math.min(b[0][1], w);
    b[1][0] = Math.max(b[1][0], n);
    b[1][1] = Math.max(b[1][1], e);
  }
  return b;
}

// ---- intake --------------------------------------------------------------------------------

function wireInputs() {
  const drop = $('region-drop');
  const input = $('region-file');
  const folder = $('region-folder');
  drop.addEventListener('click', (e) => {
    if (e.target.closest('button')) return;
    input.click();
  });
  drop.addEventListener('keydown', (e) => {
    if (e.key === 'Enter' || e.key === ' ') {
      e.preventDefault();
      input.click();
    }
  });
  $('region-folder-button').addEventListener('click', (e) => {
    e.stopPropagation();
    folder.click();
  });
  input.addEventListener('change', () => {
    openRegionItems([...input.files].map((f) => ({ file: f, path: f.name })));
    input.value = '';
  });
  folder.addEventListener('change', () => {
    openRegionItems(folderInputItems([...folder.files], (p) => !isHidden(p)).items);
    folder.value = '';
  });
  for (const ev of ['dragenter', 'dragover']) {
    drop.addEventListener(ev, (e) => {
      e.preventDefault();
      drop.classList.add('over');
    });
  }
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    e.stopPropagation();
    drop.classList.remove('over');
    const got = dropItems(e.dataTransfer, (p) => !isHidden(p));
    Promise.resolve(got).then((g) => openRegionItems(g.items));
  });
}

/**
 * Opens what was dropped or picked for a region: `.skyb` bundles are copied into the store and
 * opened; other files are imagery, planned and then built. Items: [{file, path}].
 */
export function openRegionItems(items) {
  if (!items.length) return;
  if (app.engine !== 'wasm') {
    note('Regions need the real engine (this page runs the mock engine).', 'error');
    return;
  }
  const bundles = items.filter((i) => /\.skyb$/i.test(i.path));
  for (const b of bundles) openBundle(b.file, b.path);
  const rest = items.filter((i) => !/\.skyb$/i.test(i.path));
  if (rest.length) planBuild(rest);
}

function stemOf(path) {
  return path.split('/').pop().replace(/\.[^.]*$/, '') || 'region';
}

async function openBundle(file, path) {
  const name = stemOf(path);
  if (file.size > MAX_BUNDLE_BYTES) {
    note(`${name}: ${mib(file.size)} MiB is larger than a bundle may be.`, 'error');
    return;
  }
  const id = newRegionId();
  let stored = file;
  if (state.store.dir) {
    const est = await storageEstimate();
    if (est && est.quota && est.quota - est.usage < file.size) {
      note(`${name}: ${mib(file.size)} MiB does not fit in the browser’s storage (${mib(est.quota - est.usage)} MiB free). Delete a region, or free disk space.`, 'error');
      return;
    }
    note(`Copying ${name} (${mib(file.size)} MiB) into the browser’s storage…`);
    try {
      stored = await importBundle(state.store.dir, id, file, (done, total) => note(`Copying ${name}: ${Math.round((100 * done) / total)} %`));
    } catch (e) {
      note(isQuotaError(e) ? `${name} does not fit in the browser’s storage: delete a region, or free disk space. Nothing stored was changed.` : `${name} could not be copied: ${e.message}`, 'error');
      return;
    }
  }
  state.pending.set(id, { name, origin: 'opened', file: stored });
  note(`Opening ${name}…`);
  app.worker.postMessage({ type: 'add-region', id, file: stored, activate: true });
}

// ---- build ---------------------------------------------------------------------------------

/** Photos still queued (their files are read for their metadata) and the footprints of those
 * already located (`job.footprintM`, from their reports): they choose the tile side. */
function photoFiles() {
  const waiting = app.jobs.filter((j) => j.status === 'queued' || j.status === 'running');
  return waiting.map((j) => j.file).filter((f) => f && /\.(jpe?g)$/i.test(f.name || '')).slice(0, 200);
}

function photoFootprints() {
  return app.jobs.map((j) => j.footprintM).filter((m) => Number.isFinite(m) && m > 0);
}

function startBuildWorker() {
  const w = new Worker(new URL('./build-worker.js', import.meta.url), { type: 'module', name: 'skyloc-build' });
  return new Promise((resolve, reject) => {
    w.onmessage = (e) => {
      if (e.data.type === 'ready') resolve({ w, tileMs: e.data.tile_ms });
      else if (e.data.type === 'error') reject(new Error(e.data.message));
    };
    w.onerror = (e) => {
      e.preventDefault();
      reject(new Error(e.message || 'the build worker stopped'));
    };
    const model = app.cache.model ? app.cache.model.slice(0) : null;
    if (!model || !app.cache.wasm_module) {
      reject(new Error('the engine has not finished loading'));
      return;
    }
    w.postMessage({ type: 'init', base: new URL('.', location.href).href, wasm: app.cache.wasm_module, model }, [model]);
  });
}

function endBuild() {
  if (state.build && state.build.w) state.build.w.terminate();
  state.build = null;
  $('region-plan').hidden = true;
  $('region-progress').hidden = true;
}

async function planBuild(items) {
  endBuild();
  // One dropped folder: names relative to it (as `skyloc bundle FOLDER` sees them).
  const top = items[0].path.includes('/') ? items[0].path.split('/')[0] : null;
  const inOne = top !== null && items.every((i) => i.path.startsWith(`${top}/`));
  const names = items.map((i) => (inOne ? i.path.slice(top.length + 1) : i.path));
  const files = items.map((i) => i.file);
  // A GeoTIFF is read by window (one row of tiles at a time), so only its size on disk is bounded;
  // other images are decoded whole.
  const limit = (i) => (/\.tiff?$/i.test(i.path) ? MAX_TIFF_BYTES : MAX_DECODED_IMAGE_BYTES);
  const big = items.find((i) => i.file.size > limit(i));
  if (big) {
    note(`${big.path}: ${mib(big.file.size)} MiB is more than the ${mib(limit(big))} MiB a reference image may be; cut it into several files (e.g. gdal_retile.py).`, 'error');
    return;
  }
  const generic = /^(map|reference|tiles|ortho)$/i;
  const folder = inOne && !generic.test(top) ? top : null;
  const name = folder || stemOf(items.find((i) => /\.(tiff?|png|jpe?g)$/i.test(i.path))?.path || items[0].path);
  note(`Reading ${items.length} file${items.length === 1 ? '' : 's'}…`);
  let w;
  try {
    const started = await startBuildWorker();
    w = started.w;
    state.build = { w, tileMs: started.tileMs, names, files, name };
  } catch (e) {
    note(`The region build could not start: ${e.message}`, 'error');
    return;
  }
  const options = { name };
  w.onmessage = (e) => onBuildMessage(e.data);
  w.onerror = (e) => {
    e.preventDefault();
    note(`The region build stopped: ${e.message || 'the worker died'}. Nothing stored was changed.`, 'error');
    abortBuild();
  };
  w.postMessage({ type: 'plan', names, files, options, photos: photoFiles(), footprints: photoFootprints() });
}

function parseSides(text) {
  if (!text || /^\s*auto\s*$/i.test(text)) return null;
  const v = text.split(',').map((x) => Number(x.trim()));
  return v.every((x) => Number.isFinite(x) && x > 0) ? v : null;
}

function sidesWhy(sides) {
  if (!sides) return '';
  if (sides.basis === 'photos') return sides.photos === 1 ? ' (from 1 photo’s footprint)' : ` (from ${sides.photos} photos’ footprints)`;
  return ' (no photos with a recorded altitude yet: several sides, for flights from about 30 m to 300 m up)';
}

async function showPlan({ plan, sides, options }) {
  const b = state.build;
  b.options = options;
  b.plan = plan;
  const secs = (plan.tiles * b.tileMs * BUILD_OVERHEAD) / 1000;
  const est = await storageEstimate();
  const free = est && est.quota ? est.quota - est.usage : null;
  const fits = free === null || free > plan.estimated_bytes;
  $('region-name').value = options.name;
  $('region-sides').value = options.sides_m.join(', ');
  const lines = [
    `${plan.images.length} image${plan.images.length === 1 ? '' : 's'}, tiles of ${options.sides_m.map((s) => `${s} m`).join(', ')}${sidesWhy(sides)}.`,
    `Up to ${plan.tiles} tiles · about ${mib(plan.estimated_bytes)} MiB of storage${free === null ? '' : ` (${mib(free)} MiB free)`} · about ${fmtDuration(secs)} to build here.`,
  ];
  if (!state.store.dir) lines.push('This window cannot store it: the region lasts until the page is closed (download it to keep it).');
  if (!fits) lines.push('It does not fit in the browser’s storage: delete a region, or free disk space, first.');
  $('region-plan-text').replaceChildren(...lines.map((t) => el('p', {}, t)));
  $('region-skipped').replaceChildren(...plan.skipped.map((s) => el('li', {}, `${s.file}: ${s.reason}`)));
  $('region-skipped').hidden = !plan.skipped.length;
  $('region-build').disabled = !fits;
  $('region-plan').hidden = false;
  note('');
}

function fmtDuration(secs) {
  if (!Number.isFinite(secs)) return '?';
  if (secs < 90) return `${Math.max(1, Math.round(secs))} s`;
  return `${Math.round(secs / 60)} min`;
}

function onBuildMessage(m) {
  const b = state.build;
  if (!b) return;
  if (m.type === 'plan') showPlan(m);
  else if (m.type === 'progress') showProgress(m.ev);
  else if (m.type === 'built') finishBuild(m);
  else if (m.type === 'error') {
    const why = isQuotaError(m.message) ? 'the browser’s storage is full: delete a region, or free disk space' : m.message;
    note(`${m.stage === 'plan' ? 'These files cannot make a region' : 'The build failed'}: ${why}. Nothing stored was changed.`, 'error');
    abortBuild();
  }
}

function startBuild() {
  const b = state.build;
  if (!b || !b.plan) return;
  const name = $('region-name').value.trim() || b.options.name;
  const sides = parseSides($('region-sides').value);
  if (sides && sides.join() !== b.options.sides_m.join()) {
    // New sides: plan again (tile count, storage and time change), then build.
    b.w.postMessage({ type: 'plan', names: b.names, files: b.files, options: { ...b.options, name, sides_m: sides }, photos: [], footprints: [] });
    return;
  }
  b.options = { ...b.options, name };
  b.id = newRegionId();
  b.t0 = performance.now();
  $('region-plan').hidden = true;
  $('region-progress').hidden = false;
  $('region-bar').max = b.plan.tiles || 1;
  $('region-bar').value = 0;
  $('region-progress-text').textContent = `Building ${name}…`;
  b.w.postMessage({ type: 'build', names: b.names, files: b.files, options: b.options, id: b.id, memory: !state.store.dir });
}

function showProgress(ev) {
  const b = state.build;
  const secs = (performance.now() - b.t0) / 1000;
  const eta = ev.done ? (secs / ev.done) * (ev.total - ev.done) : NaN;
  $('region-bar').max = ev.total || 1;
  $('region-bar').value = ev.done;
  $('region-progress-text').textContent = `tiles ${ev.done} / ${ev.total} · ${fmt(ev.done / Math.max(secs, 1e-3), 1)} tiles/s · about ${fmtDuration(eta)} left · ${ev.image}`;
}

async function finishBuild(m) {
  const b = state.build;
  state.build = null;
  b.w.terminate();
  $('region-progress').hidden = true;
  let file;
  try {
    file = m.bytes ? new File([m.bytes], `${b.options.name}.skyb`) : await bundleFile(state.store.dir, b.id);
  } catch (e) {
    note(`The built region could not be read back: ${e.message}`, 'error');
    return;
  }
  state.pending.set(b.id, { name: b.options.name, origin: 'built', file, sides_m: b.options.sides_m });
  app.lastBuild = { id: b.id, tiles: m.info.tiles, bytes: file.size, seconds: (performance.now() - b.t0) / 1000 };
  note(`Built ${b.options.name} in ${fmtDuration(app.lastBuild.seconds)}; opening it…`);
  app.worker.postMessage({ type: 'add-region', id: b.id, file, activate: true });
}

async function abortBuild() {
  const b = state.build;
  endBuild();
  if (b && b.id && state.store.dir) {
    // The terminated worker's access handle is released asynchronously: retry the removal for
    // a while (a file still left is an unrecorded bundle, removed when the store next opens).
    for (let k = 0; k < 40; k++) {
      try {
        await state.store.dir.removeEntry(`${b.id}.skyb`);
        break;
      } catch (e) {
        if (e.name === 'NotFoundError') break;
        await new Promise((r) => setTimeout(r, 250));
      }
    }
  }
}

// ---- the list ------------------------------------------------------------------------------

function setActive() {
  const ids = [
    ...($('region-default-active')?.checked ? [DEFAULT_ID] : []),
    ...state.regions.filter((r) => r.record.active && !r.error).map((r) => r.record.id),
  ];
  app.worker.postMessage({ type: 'set-active', ids });
}

function toggle(r, on) {
  r.record.active = on;
  persist(r).catch(() => {});
  setActive();
}

async function rename(r) {
  const name = window.prompt('Region name', r.record.name);
  if (!name || !name.trim()) return;
  r.record.name = name.trim();
  try {
    await persist(r);
  } catch (e) {
    note(`The new name could not be stored: ${e.message}`, 'error');
  }
  render();
}

async function remove(r) {
  if (!window.confirm(`Delete the region “${r.record.name}” from this browser?`)) return;
  app.worker.postMessage({ type: 'remove-region', id: r.record.id });
  if (state.store.dir) await removeRegion(state.store.dir, r.record.id);
  state.regions = state.regions.filter((x) => x !== r);
  note(`${r.record.name} deleted.`);
  render();
}

function download(file, name) {
  const a = el('a', { href: URL.createObjectURL(file), download: `${name.replace(/[^\w.-]+/g, '_')}.skyb` });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 10_000);
}

function regionRow(r) {
  const id = r.record.id;
  const box = el('input', { type: 'checkbox', id: `region-on-${id}`, 'aria-label': `Search ${r.record.name}` });
  box.checked = !!r.record.active && !r.error;
  box.disabled = !!r.error;
  box.addEventListener('change', () => toggle(r, box.checked));
  const meta = [`${r.record.tiles} tiles`, `${mib(r.record.bytes || r.file.size)} MiB`, r.record.origin === 'built' ? 'built here' : 'opened', state.store.dir ? 'stored' : 'not stored'];
  const li = el('li', { class: 'region', 'data-id': id, 'data-active': String(isActive(id)) },
    box,
    el('label', { for: `region-on-${id}`, class: 'region-name' }, r.record.name),
    el('span', { class: 'muted region-meta' }, r.error ? `cannot be opened: ${r.error}` : meta.join(' · ')),
    el('span', { class: 'region-actions' },
      button('Zoom', `Show ${r.record.name} on the map`, () => r.record.bounds && fitTo(r.record.bounds), !r.record.bounds),
      button('Rename', `Rename ${r.record.name}`, () => rename(r)),
      button('Download', `Download ${r.record.name} as .skyb`, () => download(r.file, r.record.name)),
      button('Delete', `Delete ${r.record.name}`, () => remove(r))));
  return li;
}

function button(text, label, onClick, disabled) {
  const b = el('button', { type: 'button', 'aria-label': label }, text);
  b.disabled = !!disabled;
  b.addEventListener('click', onClick);
  return b;
}

function defaultRow() {
  const box = el('input', { type: 'checkbox', id: 'region-default-active', 'aria-label': 'Search the built-in demo region' });
  box.checked = state.defaultActive;
  box.addEventListener('change', () => {
    state.defaultActive = box.checked;
    try {
      localStorage.setItem(DEFAULT_ACTIVE_KEY, box.checked ? '1' : '0');
    } catch {
      /* not remembered */
    }
    setActive();
  });
  const names = (app.regions || []).filter((r) => r.bundle === DEFAULT_ID).map((r) => r.name);
  return el('li', { class: 'region', 'data-id': DEFAULT_ID, 'data-active': String(isActive(DEFAULT_ID)) },
    box,
    el('label', { for: 'region-default-active', class: 'region-name' }, 'Built-in demo region'),
    el('span', { class: 'muted region-meta' }, names.length ? names.join(', ') : 'Brighton Beach, Turku, aero-vloc, OrthoLoC'),
    el('span', { class: 'region-actions' },
      button('Download', 'Download the built-in region as .skyb', () => {
        const a = el('a', { href: 'bundle/default.skyb', download: 'default.skyb' });
        document.body.append(a);
        a.click();
        a.remove();
      })));
}

function render() {
  const list = $('region-list');
  list.replaceChildren(defaultRow(), ...state.regions.map(regionRow));
  drawStoredRegions(state.regions.filter((r) => r.record.bounds).map((r) => ({ name: r.record.name, bounds: r.record.bounds, active: isActive(r.record.id) })));
  app.storedRegions = state.regions.map((r) => ({ ...r.record, error: r.error || null }));
}

/** Wires the plan card's buttons. */
export function initRegionButtons() {
  $('region-build').addEventListener('click', startBuild);
  $('region-cancel-plan').addEventListener('click', () => {
    endBuild();
    note('Build cancelled.');
  });
  $('region-cancel').addEventListener('click', () => {
    abortBuild();
    note('Build cancelled; nothing was stored.');
  });
}
