// The skyloc page: photo intake, the worker's life cycle, the map and the result panel.
// All computation happens in ./worker.js; this thread only draws.

import L from 'leaflet';
import 'leaflet/dist/leaflet.css';
import './style.css';
import { readImageInfo } from './image-info.js';
import { ellipsePoints, offsetLatLon, distanceM, rankColour, CONFIDENCE } from './geo.js';
import { toGeoJSON } from './export.js';

/** Files above this size are refused before they reach the worker (bytes). */
const MAX_FILE_BYTES = 64 * 1024 * 1024;
/** Photos above this many pixels get no preview (decoding them on the page costs too much memory). */
const MAX_PREVIEW_PIXELS = 50e6;
/** The map fits the result's features within this distance of the fix or best tile (metres). */
const FIT_RADIUS_M = 3000;
const STAGES = [
  ['decode', 'Decode photo'],
  ['features', 'Network (features)'],
  ['global', 'Global retrieval'],
  ['rerank', 'Rerank'],
  ['pnp', 'PnP fix'],
];

const params = new URLSearchParams(location.search);
const MOCK = params.get('mock') === '1';
const BASE = new URL('.', location.href).href;

const $ = (id) => document.getElementById(id);
const el = (tag, attrs = {}, ...kids) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else if (v !== undefined && v !== null && v !== false) e.setAttribute(k, v === true ? '' : v);
  }
  for (const k of kids) if (k !== null && k !== undefined) e.append(k);
  return e;
};

const app = {
  engine: null,
  worker: null,
  workerReady: false,
  everReady: false,
  cache: {},
  tiles: new Map(),
  regions: [],
  jobs: [],
  queue: [],
  current: null,
  shown: null,
  nextId: 1,
  respawns: 0,
  readyInfo: null,
  maxStallMs: 0,
};
/** Test and integration hook: the page's state, read-only by convention. */
window.__skyloc = app;

// The take-off switch is remembered on this device (localStorage, never sent anywhere), so a
// field session flown from a hill keeps it across reloads; the box shows its state. Where storage
// is unavailable (blocked, some private modes) the switch starts off and is not remembered.
const OFF_GROUND_KEY = 'skyloc.offGround';
const offGround = $('off-ground');
try {
  offGround.checked = localStorage.getItem(OFF_GROUND_KEY) === '1';
} catch {
  /* storage unavailable */
}
offGround.addEventListener('change', () => {
  try {
    localStorage.setItem(OFF_GROUND_KEY, offGround.checked ? '1' : '0');
  } catch {
    /* storage unavailable */
  }
});

// ---------- map ----------
const map = L.map('map', { zoomSnap: 0.25, maxZoom: 23, attributionControl: true, preferCanvas: false });
map.attributionControl.setPrefix('Leaflet · basemap: the region bundle’s own tiles');
map.setView([20, 0], 2);
const tileLayer = L.layerGroup().addTo(map);
const regionLayer = L.layerGroup().addTo(map);
const top50Layer = L.layerGroup().addTo(map);
const top5Layer = L.layerGroup().addTo(map);
const fixLayer = L.layerGroup().addTo(map);
L.control
  .layers(null, { 'Bundle tiles': tileLayer, Regions: regionLayer, 'Global top-50': top50Layer, 'Reranked top-5': top5Layer, Fix: fixLayer }, { collapsed: true })
  .addTo(map);
L.control.scale({ imperial: false }).addTo(map);

function cornersBounds(c) {
  const lats = c.map((p) => p[0]);
  const lons = c.map((p) => p[1]);
  return L.latLngBounds([Math.min(...lats), Math.min(...lons)], [Math.max(...lats), Math.max(...lons)]);
}

function drawBundle(tiles, regions, images) {
  tileLayer.clearLayers();
  regionLayer.clearLayers();
  for (const u of app.tileUrls || []) URL.revokeObjectURL(u);
  app.tileUrls = [];
  app.tileOutlines = new Map();
  let all = null;
  for (const t of tiles) {
    const b = cornersBounds(t.corners);
    all = all ? all.extend(b) : L.latLngBounds(b.getSouthWest(), b.getNorthEast());
    const outline = L.polygon(t.corners, { color: '#888', weight: 1, fill: false, dashArray: '2 4', interactive: false });
    app.tileOutlines.set(t.id, outline.addTo(tileLayer));
  }
  drawTileImages(images);
  for (const r of regions) {
    L.rectangle(r.bounds, { color: '#1d6fa5', weight: 2, fill: false, dashArray: '6 6' })
      .bindTooltip(`${r.name} — ${r.tiles} tiles`)
      .addTo(regionLayer);
    all = all ? all.extend(r.bounds) : L.latLngBounds(r.bounds);
  }
  if (all && all.isValid()) {
    app.bundleBounds = all;
    map.fitBounds(all, { padding: [20, 20] });
  }
}

/** Replaces the outlines of the tiles in `images` ({id, mime, bytes}) by their images. */
function drawTileImages(images) {
  for (const img of images) {
    const outline = app.tileOutlines && app.tileOutlines.get(img.id);
    const t = app.tiles && app.tiles.get(img.id);
    if (!outline || !t || !img.bytes) continue;
    const url = URL.createObjectURL(new Blob([img.bytes], { type: img.mime || t.image_mime }));
    app.tileUrls.push(url);
    tileLayer.removeLayer(outline);
    app.tileOutlines.delete(img.id);
    L.imageOverlay(url, cornersBounds(t.corners), { interactive: false, className: 'tile-img' }).addTo(tileLayer);
  }
}

function drawResult(job) {
  top50Layer.clearLayers();
  top5Layer.clearLayers();
  fixLayer.clearLayers();
  const r = job && job.report;
  if (!r) return;
  const g = r.global_top50 || [];
  // The view fits what is near the answer: a bundle can span continents, and far-off
  // candidates would zoom the map out until the tiles vanish.
  const best = (r.top5 || []).find((c) => c.rank === 1) || g[0];
  const anchor =
    r.status === 'localized' && Number.isFinite(r.lat) ? [r.lat, r.lon]
    : Array.isArray(r.approximate) ? r.approximate
    : best && app.tiles.get(best.tile_id) ? app.tiles.get(best.tile_id).centre
    : r.photo_gps ? [r.photo_gps.lat, r.photo_gps.lon]
    : null;
  let bounds = null;
  const grow = (b) => {
    if (anchor && distanceM(anchor, b) > FIT_RADIUS_M) return;
    bounds = bounds ? bounds.extend(b) : L.latLngBounds(b, b);
  };
  for (const c of g) {
    const t = app.tiles.get(c.tile_id);
    if (!t) continue;
    L.circleMarker(t.centre, { radius: 5, color: '#222', weight: 1, fillColor: rankColour(c.rank, 50), fillOpacity: 0.9 })
      .bindTooltip(`global #${c.rank}: ${t.name} (distance ${fmt(c.distance, 3)})`)
      .addTo(top50Layer);
  }
  const top5 = r.top5 || [];
  for (const c of top5) {
    const t = app.tiles.get(c.tile_id);
    if (!t) continue;
    L.polygon(t.corners, { color: '#ff8c00', weight: c.rank === 1 ? 4 : 2, fill: false })
      .bindTooltip(`rerank #${c.rank} (global #${c.global_rank}): ${t.name}, ${c.inliers} inliers, score ${fmt(c.score, 3)}`)
      .addTo(top5Layer);
    L.circleMarker(t.centre, { radius: 9, color: '#ff8c00', weight: 3, fill: false }).addTo(top5Layer);
    grow(t.centre);
    if (c.rank === 1) t.corners.forEach(grow);
  }
  if (r.status === 'localized' && Number.isFinite(r.lat) && Number.isFinite(r.lon)) {
    const fix = [r.lat, r.lon];
    if (Array.isArray(r.footprint) && r.footprint.length >= 3) {
      L.polygon(r.footprint, { color: '#7b2cbf', weight: 2, fillOpacity: 0.08 }).bindTooltip('estimated photo footprint').addTo(fixLayer);
      r.footprint.forEach(grow);
    }
    const ell = ellipsePoints(r.covariance_m2, CONFIDENCE.k95);
    if (ell) {
      const poly = ell.map(([e, n]) => offsetLatLon(r.lat, r.lon, e, n));
      L.polygon(poly, { color: '#d00000', weight: 2, fillOpacity: 0.15 }).bindTooltip('95 % uncertainty ellipse').addTo(fixLayer);
      poly.forEach(grow);
    }
    L.circleMarker(fix, { radius: 6, color: '#fff', weight: 2, fillColor: '#d00000', fillOpacity: 1 })
      .bindTooltip(`fix ${fmt(r.lat, 7)}, ${fmt(r.lon, 7)}`)
      .addTo(fixLayer);
    grow(fix);
    if (r.photo_gps) {
      const gps = [r.photo_gps.lat, r.photo_gps.lon];
      const err = Number.isFinite(r.gps_error_m) ? r.gps_error_m : distanceM(fix, gps);
      L.polyline([fix, gps], { color: '#2b9348', weight: 2, dashArray: '4 4' }).addTo(fixLayer);
      L.circleMarker(gps, { radius: 6, color: '#fff', weight: 2, fillColor: '#2b9348', fillOpacity: 1 })
        .bindTooltip(`photo's own GPS — fix is ${fmt(err, 1)} m away`, { permanent: true, direction: 'right' })
        .addTo(fixLayer);
      grow(gps);
    }
  } else {
    if (Array.isArray(r.approximate) && r.approximate.length === 2) {
      L.circleMarker(r.approximate, { radius: 10, color: '#d00000', weight: 2, dashArray: '3 3', fill: false })
        .bindTooltip('coarse hint: centre of the best-supported tile (not a fix)')
        .addTo(fixLayer);
      grow(r.approximate);
    }
  }
  if (r.status !== 'localized' && r.photo_gps) {
    const gps = [r.photo_gps.lat, r.photo_gps.lon];
    L.circleMarker(gps, { radius: 6, color: '#fff', weight: 2, fillColor: '#2b9348', fillOpacity: 1 })
      .bindTooltip("photo's own GPS", { permanent: true, direction: 'right' })
      .addTo(fixLayer);
    grow(gps);
  }
  if (!bounds) {
    for (const c of g.slice(0, 10)) {
      const t = app.tiles.get(c.tile_id);
      if (t) grow(t.centre);
    }
  }
  if (bounds && bounds.isValid()) map.fitBounds(bounds.pad(0.25), { maxZoom: 21 });
  else if (app.bundleBounds) map.fitBounds(app.bundleBounds);
  showLegend(g.length > 0);
}

function showLegend(on) {
  const lg = $('legend');
  lg.hidden = !on;
  if (!on || lg.childElementCount) return;
  const bar = el('div', { class: 'legend-bar' });
  for (let k = 1; k <= 50; k += 7) bar.append(el('span', { class: 'legend-swatch', 'data-rank': k }));
  lg.append(el('div', { text: 'global rank 1 → 50' }), bar, el('div', { class: 'legend-row' }, el('span', { class: 'key key-top5' }), ' reranked top-5'), el('div', { class: 'legend-row' }, el('span', { class: 'key key-fix' }), ' fix + 95 % ellipse'), el('div', { class: 'legend-row' }, el('span', { class: 'key key-fp' }), ' footprint'), el('div', { class: 'legend-row' }, el('span', { class: 'key key-gps' }), " photo's GPS"));
  // Colours go through the CSSOM: the CSP forbids inline style attributes.
  for (const s of bar.children) s.style.background = rankColour(Number(s.dataset.rank), 50);
}

// ---------- worker ----------
function setEngine(state, text) {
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

function spawnWorker(reason) {
  if (app.worker) app.worker.terminate();
  app.workerReady = false;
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
  w.postMessage({ type: 'init', base: BASE, mock: MOCK, cached, mockScale: Number(params.get('mockscale') || 1) });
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
    case 'ready': {
      app.workerReady = true;
      app.engine = m.engine;
      document.body.dataset.engine = m.engine;
      const now = performance.now();
      const info = { engine: m.engine, timings: m.timings, sizes: m.sizes, spawn_to_ready_ms: now - app.spawnT0 };
      if (!app.everReady) {
        info.cold_start_ms = now;
        app.readyInfo = info;
        app.tiles = new Map(m.tiles.map((t) => [t.id, t]));
        app.regions = m.regions;
        drawBundle(m.tiles, m.regions, m.images);
      } else {
        app.lastRespawn = info;
      }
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
        finishJob(job, { report: m.report, wall_ms: m.wall_ms });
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
    default:
      break;
  }
}

// ---------- jobs ----------
function addFiles(files) {
  for (const f of files) {
    const job = { id: app.nextId++, name: f.name || 'pasted image', size: f.size, file: f, status: 'queued', events: {}, created: performance.now() };
    app.jobs.push(job);
    addHistory(job);
    if (f.size > MAX_FILE_BYTES) {
      finishJob(job, { error: `limits: the file is ${f.size} bytes (${mib(f.size)} MiB), more than the ${MAX_FILE_BYTES / 1048576} MiB the page accepts` });
      continue;
    }
    if (f.size === 0) {
      finishJob(job, { error: 'bad_input: the file is empty' });
      continue;
    }
    app.queue.push(job);
  }
  pump();
}

async function pump() {
  if (app.current || !app.workerReady || !app.queue.length) {
    if (app.queue.length && !app.workerReady) $('job-note').textContent = 'waiting for the engine…';
    return;
  }
  const job = app.queue.shift();
  app.current = job;
  job.status = 'running';
  updateHistory(job);
  startJobUi(job);
  let bytes;
  try {
    bytes = await job.file.arrayBuffer();
  } catch (e) {
    app.current = null;
    finishJob(job, { error: `bad_input: the file could not be read (${e.message})` });
    pump();
    return;
  }
  job.info = readImageInfo(new Uint8Array(bytes, 0, Math.min(bytes.byteLength, 4 << 20)));
  preview(job);
  if (app.current !== job) return;
  job.t0 = performance.now();
  const heightVeto = !offGround.checked;
  app.worker.postMessage({ type: 'locate', job: job.id, bytes, name: job.name, heightVeto }, [bytes]);
}

function startJobUi(job) {
  const fix = $('fix');
  for (const k of Object.keys(fix.dataset)) delete fix.dataset[k];
  fix.dataset.job = String(job.id);
  fix.dataset.name = job.name;
  $('job').hidden = false;
  $('job-name').textContent = `${job.name} · ${mib(job.size)} MiB`;
  $('job-note').textContent = 'running…';
  $('cancel').disabled = false;
  const ol = $('stages');
  ol.replaceChildren();
  for (const [key, label] of STAGES) {
    ol.append(
      el('li', { 'data-stage': key }, el('span', { class: 'st-label', text: label }), el('progress', { max: 1, value: 0 }), el('span', { class: 'st-time mono', text: '' })),
    );
  }
  const cv = $('preview');
  cv.getContext('2d').clearRect(0, 0, cv.width, cv.height);
}

function onProgress(job, ev) {
  job.events[ev.stage] = ev;
  const idx = STAGES.findIndex(([k]) => k === ev.stage);
  const rows = $('stages').children;
  for (let i = 0; i < rows.length; i++) {
    const li = rows[i];
    const bar = li.querySelector('progress');
    if (i < idx) {
      bar.max = 1;
      bar.value = 1;
      li.classList.add('done');
    } else if (i === idx) {
      li.classList.add('active');
      bar.max = ev.total || 1;
      bar.value = ev.done;
      const kk = ev.total > 1 ? `${ev.done}/${ev.total} · ` : '';
      li.querySelector('.st-time').textContent = `${kk}at ${fmt(ev.elapsed_ms, 0)} ms`;
      if (ev.done >= ev.total) li.classList.add('done');
    }
  }
}

async function preview(job) {
  const info = job.info;
  const cv = $('preview');
  const g = cv.getContext('2d');
  if (!info.format) {
    job.previewNote = 'not an image the page recognises';
  } else if (info.width * info.height > MAX_PREVIEW_PIXELS) {
    job.previewNote = `no preview: ${info.width} × ${info.height} px is too large to decode here`;
  } else {
    try {
      const bmp = await createImageBitmap(job.file, {
        imageOrientation: 'from-image',
        resizeWidth: 320,
        resizeQuality: 'medium',
      });
      const s = Math.min(cv.width / bmp.width, cv.height / bmp.height);
      const w = bmp.width * s;
      const h = bmp.height * s;
      if (app.current === job) {
        g.clearRect(0, 0, cv.width, cv.height);
        g.drawImage(bmp, (cv.width - w) / 2, (cv.height - h) / 2, w, h);
      }
      const thumb = new OffscreenCanvas(Math.max(1, Math.round(w / 3)), Math.max(1, Math.round(h / 3)));
      thumb.getContext('2d').drawImage(bmp, 0, 0, thumb.width, thumb.height);
      bmp.close();
      job.thumb = URL.createObjectURL(await thumb.convertToBlob({ type: 'image/jpeg', quality: 0.7 }));
      updateHistory(job);
    } catch {
      job.previewNote = 'no preview: the browser could not decode it';
    }
  }
  if (job.previewNote && app.current === job) $('job-note').textContent = `running… (${job.previewNote})`;
}

function finishJob(job, { report, error, wall_ms, cancelled }) {
  job.end = performance.now();
  job.wall_ms = wall_ms ?? (job.t0 ? job.end - job.t0 : null);
  job.page_ms = job.end - job.created;
  if (cancelled) {
    job.status = 'cancelled';
    job.error = 'cancelled by you';
  } else if (error) {
    job.status = 'error';
    job.error = error;
  } else {
    job.status = report.status;
    job.report = report;
  }
  job.file = null;
  if (report && report.timings_ms && $('fix').dataset.job === String(job.id)) {
    for (const li of $('stages').children) {
      const t = report.timings_ms[li.dataset.stage];
      if (Number.isFinite(t)) {
        li.querySelector('.st-time').textContent = `${fmt(t, 0)} ms`;
        const bar = li.querySelector('progress');
        bar.value = bar.max;
        li.classList.add('done');
      }
    }
  }
  if ($('fix').dataset.job === String(job.id) || !app.current) {
    $('cancel').disabled = true;
    $('job-note').textContent = job.status === 'running' ? '' : `${job.status} after ${fmt((job.wall_ms || 0) / 1000, 2)} s`;
  }
  updateHistory(job);
  show(job);
}

function cancel() {
  const job = app.current;
  if (!job) return;
  app.current = null;
  finishJob(job, { cancelled: true });
  spawnWorker('cancelled');
}

// ---------- result panel ----------
const KIND_TEXT = {
  bad_input: 'This file could not be read as a photo',
  unsupported: 'This kind of photo is not supported',
  limits: 'The photo is too large to process safely',
  internal: 'Something went wrong inside the engine',
  too_few_matches: 'Not enough matching features',
};

function explainError(msg) {
  const m = /^([a-z_]+):\s*(.*)$/s.exec(msg || '');
  if (m && KIND_TEXT[m[1]]) {
    // The engine's own text may repeat the kind ("bad_input: bad input: photo: photo: …").
    let rest = m[2].replace(/^(bad[ _]input|unsupported|limits?( exceeded)?|internal( error)?):\s*/i, '');
    rest = rest.replace(/^(\w[\w ]*): \1: /, '$1: ');
    return { kind: m[1], text: `${KIND_TEXT[m[1]]}: ${rest}` };
  }
  return { kind: 'error', text: msg || 'unknown error' };
}

function setFixError(job, message) {
  const fix = $('fix');
  if (job) {
    fix.dataset.job = String(job.id);
    fix.dataset.name = job.name;
  }
  fix.dataset.status = 'error';
  fix.dataset.message = message;
  delete fix.dataset.lat;
  delete fix.dataset.lon;
  fix.textContent = '';
}

function show(job) {
  app.shown = job;
  for (const li of $('history').children) li.classList.toggle('selected', li.dataset.job === String(job.id));
  const fix = $('fix');
  const body = $('result-body');
  body.replaceChildren();
  body.classList.remove('muted');
  if (job.status === 'error' || job.status === 'cancelled') {
    for (const k of Object.keys(fix.dataset)) delete fix.dataset[k];
    if (job.status === 'cancelled') {
      fix.dataset.job = String(job.id);
      fix.dataset.name = job.name;
      fix.dataset.status = 'cancelled';
    } else setFixError(job, job.error);
    const ex = explainError(job.error);
    body.append(el('h2', { text: job.name }), el('p', { class: `status status-${job.status}`, text: job.status === 'cancelled' ? 'Cancelled' : `Error (${ex.kind})` }), el('p', { class: 'reason', text: job.status === 'cancelled' ? 'The run was stopped; the engine was restarted.' : ex.text }));
    drawResult(null);
    return;
  }
  const r = job.report;
  for (const k of Object.keys(fix.dataset)) delete fix.dataset[k];
  fix.dataset.job = String(job.id);
  fix.dataset.name = job.name;
  fix.dataset.status = r.status;
  if (r.status === 'localized') {
    fix.dataset.lat = String(r.lat);
    fix.dataset.lon = String(r.lon);
  }
  if (Number.isFinite(r.gps_error_m)) fix.dataset.gpsErrorM = String(r.gps_error_m);
  if (r.reason) fix.dataset.reason = r.reason;

  body.append(el('h2', { text: job.name }));
  if (app.engine === 'mock') body.append(el('p', { class: 'warn', text: 'MOCK engine: this is not a real localization.' }));
  if (r.status === 'localized') {
    const ll = `${fmt(r.lat, 7)}, ${fmt(r.lon, 7)}`;
    body.append(
      el('p', { class: 'status status-localized', text: 'Localized' }),
      el(
        'dl',
        { class: 'kv' },
        el('dt', { text: 'Latitude, longitude' }),
        el('dd', {}, el('span', { class: 'mono', id: 'latlon', text: ll }), ' ', el('button', { type: 'button', class: 'small', onclick: () => copyText(ll), text: 'Copy' })),
        el('dt', { text: 'Height above ground' }),
        el('dd', { text: `${fmt(r.height_m, 1)} m` }),
        el('dt', { text: 'Heading' }),
        el('dd', { text: `${fmt(r.heading_deg, 1)}° (clockwise from north)` }),
        ...(Number.isFinite(r.tilt_deg) ? [el('dt', { text: 'Tilt from nadir' }), el('dd', { text: `${fmt(r.tilt_deg, 1)}°` })] : []),
        el('dt', { text: 'Inliers' }),
        el('dd', { text: `${r.inliers ?? '—'}${Number.isFinite(r.correspondences) ? ` of ${r.correspondences} correspondences` : ''}${Number.isFinite(r.rmse_px) ? `, RMSE ${fmt(r.rmse_px, 2)} px` : ''}` }),
        ...(Number.isFinite(r.confirming_tiles) ? [el('dt', { text: 'Confirmed by' }), el('dd', { text: `${r.confirming_tiles} reference tiles${r.rival ? ` (strongest disagreeing tile: ${r.rival.inliers} inliers)` : ''}` })] : []),
        el('dt', { text: 'Uncertainty (95 %)' }),
        el('dd', { text: ellipseText(r.covariance_m2) }),
        ...(r.photo_gps
          ? [el('dt', { text: "Photo's own GPS" }), el('dd', { text: `${fmt(r.photo_gps.lat, 7)}, ${fmt(r.photo_gps.lon, 7)} — fix is ${fmt(r.gps_error_m, 1)} m away` })]
          : []),
      ),
    );
  } else {
    body.append(
      el('p', { class: 'status status-not_localized', text: 'Not localized' }),
      el('p', { class: 'reason', text: plainReason(r.reason) }),
      el(
        'dl',
        { class: 'kv' },
        el('dt', { text: 'Inliers' }),
        el('dd', { text: `${r.inliers ?? '—'}${Number.isFinite(r.correspondences) ? ` of ${r.correspondences} correspondences` : ''}` }),
        ...(Array.isArray(r.approximate) ? [el('dt', { text: 'Coarse hint' }), el('dd', { text: `${fmt(r.approximate[0], 6)}, ${fmt(r.approximate[1], 6)} (best tile's centre, not a fix)` })] : []), ...(r.photo_gps ? [el('dt', { text: "Photo's own GPS" }), el('dd', { text: `${fmt(r.photo_gps.lat, 7)}, ${fmt(r.photo_gps.lon, 7)}` })] : [])),
    );
  }
  if (r.distortion) body.append(el('p', { class: 'lens', text: "The photo was dewarped by the lens calibration in its DJI metadata (DewarpData) before matching." }));
  for (const n of Array.isArray(r.notes) ? r.notes : []) body.append(el('p', { class: 'lens', text: n }));
  const t = r.timings_ms || {};
  body.append(
    el('details', {}, el('summary', { text: `Timings: ${fmt(t.total, 0)} ms in the engine${job.wall_ms ? `, ${fmt(job.wall_ms, 0)} ms wall` : ''}` }), el('table', { class: 'timings' }, ...STAGES.map(([k, label]) => el('tr', {}, el('td', { text: label }), el('td', { class: 'mono', text: `${fmt(t[k], 1)} ms` }))))),
    el(
      'details',
      {},
      el('summary', { text: 'Reranked top-5' }),
      el('ol', {}, ...(r.top5 || []).map((c) => el('li', { text: `${c.name ?? app.tiles.get(c.tile_id)?.name ?? c.tile_id} — ${c.inliers} inliers${Number.isFinite(c.matches) ? ` / ${c.matches} matches` : ''}${Number.isFinite(c.rotation_deg) && c.rotation_deg ? `, view rotated ${fmt(c.rotation_deg, 0)}°` : ''}, score ${fmt(c.score, 3)} (global #${c.global_rank})` }))),
    ),
    el(
      'div',
      { class: 'actions' },
      el('button', { type: 'button', onclick: () => download(job, 'json'), text: 'Download JSON' }),
      el('button', { type: 'button', onclick: () => download(job, 'geojson'), text: 'Download GeoJSON' }),
    ),
  );
  drawResult(job);
}

function plainReason(reason) {
  const base = 'The photo could not be placed on the map';
  if (!reason) return `${base}.`;
  return `${base}: ${reason}. It may show ground outside this region's tiles, or too little texture to match.`;
}

function ellipseText(cov) {
  const ax = ellipsePoints(cov, CONFIDENCE.k95, true);
  if (!ax) return '—';
  return `± ${fmt(ax.major, 1)} m × ${fmt(ax.minor, 1)} m (axis at ${fmt(ax.bearing, 0)}° from north)`;
}

async function copyText(s) {
  try {
    await navigator.clipboard.writeText(s);
    flash('Copied');
  } catch {
    const r = document.createRange();
    r.selectNodeContents($('latlon'));
    getSelection().removeAllRanges();
    getSelection().addRange(r);
    flash('Selected — press Ctrl+C');
  }
}

function flash(text) {
  const f = el('div', { class: 'flash', text });
  document.body.append(f);
  setTimeout(() => f.remove(), 1500);
}

function download(job, kind) {
  const meta = { file: job.name, engine: app.engine, generated: new Date().toISOString(), wall_ms: job.wall_ms };
  const data = kind === 'json' ? { ...meta, report: job.report } : toGeoJSON(job.report, app.tiles, meta);
  const blob = new Blob([JSON.stringify(data, null, 2)], { type: kind === 'json' ? 'application/json' : 'application/geo+json' });
  const url = URL.createObjectURL(blob);
  const a = el('a', { href: url, download: `${job.name.replace(/\.[^.]*$/, '')}.skyloc.${kind}` });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 5000);
}

// ---------- history ----------
function addHistory(job) {
  const ul = $('history');
  if (ul.firstElementChild && ul.firstElementChild.classList.contains('muted')) ul.replaceChildren();
  const li = el('li', { 'data-job': job.id, tabindex: 0, role: 'button' });
  li.addEventListener('click', () => job.status !== 'queued' && job.status !== 'running' && show(job));
  li.addEventListener('keydown', (e) => (e.key === 'Enter' || e.key === ' ') && li.click());
  job.li = li;
  ul.prepend(li);
  updateHistory(job);
}

function updateHistory(job) {
  const li = job.li;
  if (!li) return;
  li.replaceChildren();
  if (job.thumb) li.append(el('img', { src: job.thumb, alt: '', class: 'thumb' }));
  let detail = job.status;
  if (job.report && job.report.status === 'localized') {
    detail = `localized ${fmt(job.report.lat, 5)}, ${fmt(job.report.lon, 5)}`;
    if (Number.isFinite(job.report.gps_error_m)) detail += ` · ${fmt(job.report.gps_error_m, 1)} m from GPS`;
  } else if (job.status === 'error') detail = explainError(job.error).kind;
  li.append(el('span', { class: 'mono', text: job.name }), el('span', { class: `badge status-${job.status}`, text: detail }));
}

// ---------- helpers ----------
function fmt(x, d) {
  return Number.isFinite(x) ? x.toFixed(d) : '—';
}
function mib(n) {
  return (n / 1048576).toFixed(1);
}

// ---------- intake ----------
const drop = $('drop');
const input = $('file');
drop.addEventListener('click', () => input.click());
drop.addEventListener('keydown', (e) => {
  if (e.key === 'Enter' || e.key === ' ') {
    e.preventDefault();
    input.click();
  }
});
input.addEventListener('change', () => {
  addFiles([...input.files]);
  input.value = '';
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
  if (e.dataTransfer && e.dataTransfer.files.length) addFiles([...e.dataTransfer.files]);
});
// A photo dropped anywhere else must not make the browser navigate away.
window.addEventListener('dragover', (e) => e.preventDefault());
window.addEventListener('drop', (e) => {
  e.preventDefault();
  if (e.dataTransfer && e.dataTransfer.files.length) addFiles([...e.dataTransfer.files]);
});
window.addEventListener('paste', (e) => {
  const files = [...(e.clipboardData?.files || [])];
  if (files.length) addFiles(files);
});
$('cancel').addEventListener('click', cancel);

// Responsiveness probe: the longest the main thread was late for a 50 ms timer while a photo ran.
let lastTick = performance.now();
setInterval(() => {
  const now = performance.now();
  if (app.current) app.maxStallMs = Math.max(app.maxStallMs, now - lastTick - 50);
  lastTick = now;
}, 50);

if (MOCK && !__SKYLOC_MOCK__) setEngine('error', 'This build has no mock engine (?mock=1 needs a SKYLOC_WEB_MOCK=1 build).');
else spawnWorker();
