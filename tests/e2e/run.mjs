#!/usr/bin/env node
// End-to-end test (and benchmark) of the built browser demo (www/dist) in headless Chromium,
// driven by playwright-core against Debian's /usr/bin/chromium. No extra dependencies.
//
//   node tests/e2e/run.mjs              the e2e test (exit code 0 = pass)
//   node tests/e2e/run.mjs --bench N    benchmark: cold starts, three photos N times, tract vs ORT, native (bench-page.mjs)
//   node tests/e2e/run.mjs --bench-cold  cold starts only: the bundle by Range against downloaded whole
//   node tests/e2e/run.mjs --bench-ort N bench.html: tract (WASM) vs onnxruntime-web, same ONNX, N runs
//   node tests/e2e/run.mjs --bench-build N  a region built in the page vs `skyloc bundle`, N runs each
//   node tests/e2e/run.mjs --bench-retrieval N  the global top-50 in WASM at 10³–10⁵ tiles, N runs
//   node tests/e2e/run.mjs --bench-open DIR  each DIR/scale-N.skyb opened in the page: time, memory
//   node tests/e2e/run.mjs --soak N   N real photos in one page (a long day): errors, restarts, same
//                                     fixes, memory growth
//   options: --mock (page ?mock=1 with the test double ./mock-localizer.js; needs a
//            SKYLOC_WEB_MOCK=1 build), --photo NAME, --headed,
//            --dist DIR, --chromium PATH, --cli-bundle B --cli-fix J (a Brighton bundle made by
//            `skyloc bundle` and `skyloc locate --json` of DJI_0033 against it: the Regions checks),
//            --flight (also run the flight test with the real engine: 12 photos + a folder; the
//            mock runs it always, with a 200-job memory check), --flight-only (only that test),
//            --hostile DIR (the hostile table's photo and bundle cases, exported to DIR by
//            `SKYLOC_HOSTILE_EXPORT=DIR cargo test --test hostile`), --hostile-only,
//            --helpers-only (only the helper workers' checks, tests/e2e/helpers.mjs)
// Environment:
//   SKYLOC_DATA                 real data (default <repo>/../shared/data, else /work/shared/data)
//   SKYLOC_E2E_REQUIRE_FIX=0    do not require a localized fix within 10 m (still reported)
//   SKYLOC_E2E_TIMEOUT_S        per-wait timeout, default 300
//   SKYLOC_E2E_OUT              screenshots and bench JSON (default ~/.cache/skyloc/e2e)
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { startServer } from '../../scripts/web-serve.mjs';
import { helperChecks } from './helpers.mjs';
import { hostileChecks } from './hostile.mjs';
import { regionChecks } from './regions.mjs';
import { benchBuild } from './bench-build.mjs';
import { benchOpen } from './bench-open.mjs';
import { median } from './bench-common.mjs';
import { benchColdStart, benchPage } from './bench-page.mjs';
import { benchRetrieval } from './bench-retrieval.mjs';
import { soak } from './soak.mjs';

const REPO = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
/** A localized fix must be this close to the photo's EXIF GNSS position (metres; issue 5). */
const MAX_FIX_ERROR_M = 10;
/** The page refuses files above this (bytes); the test checks the boundary message. */
const PAGE_MAX_BYTES = 64 * 1024 * 1024;

const args = parseArgs(process.argv.slice(2));
const TIMEOUT_MS = Number(process.env.SKYLOC_E2E_TIMEOUT_S || 300) * 1000;
const REQUIRE_FIX = process.env.SKYLOC_E2E_REQUIRE_FIX !== '0';
const OUT = process.env.SKYLOC_E2E_OUT || path.join(os.homedir(), '.cache', 'skyloc', 'e2e');
const DATA = resolveData();
const BRIGHTON = path.join(DATA, 'brighton-beach');

function parseArgs(argv) {
  const a = { bench: 0, benchOrt: 0, mock: false, photo: 'DJI_0033.JPG', photo2: 'DJI_0024.JPG', headed: false, dist: path.join(REPO, 'www', 'dist'), chromium: '/usr/bin/chromium' };
  for (let i = 0; i < argv.length; i++) {
    const k = argv[i];
    if (k === '--bench') a.bench = Number(argv[++i] || 5);
    else if (k === '--bench-ort') a.benchOrt = Number(argv[++i] || 10);
    else if (k === '--bench-cold') a.benchCold = true;
    else if (k === '--bench-build') a.benchBuild = Number(argv[++i] || 3);
    else if (k === '--bench-retrieval') a.benchRetrieval = Number(argv[++i] || 5);
    else if (k === '--bench-open') a.benchOpen = argv[++i];
    else if (k === '--mock') a.mock = true;
    else if (k === '--flight') a.flight = true;
    else if (k === '--flight-only') a.flightOnly = true;
    else if (k === '--regions-only') a.regionsOnly = true;
    else if (k === '--helpers-only') a.helpersOnly = true;
    else if (k === '--soak') a.soak = Number(argv[++i] || 200);
    else if (k === '--photo') a.photo = argv[++i];
    else if (k === '--lens-photo') a.lensPhoto = argv[++i];
    else if (k === '--cli-bundle') a.cliBundle = argv[++i];
    else if (k === '--hostile') a.hostile = argv[++i];
    else if (k === '--hostile-only') a.hostileOnly = true;
    else if (k === '--cli-fix') a.cliFix = argv[++i];
    else if (k === '--headed') a.headed = true;
    else if (k === '--dist') a.dist = path.resolve(argv[++i]);
    else if (k === '--chromium') a.chromium = argv[++i];
    else {
      console.error(`unknown argument ${k}`);
      process.exit(2);
    }
  }
  return a;
}

function resolveData() {
  const cands = [process.env.SKYLOC_DATA, path.join(REPO, '..', 'shared', 'data'), '/work/shared/data'].filter(Boolean);
  return cands.find((p) => fs.existsSync(path.join(p, 'brighton-beach'))) || cands[0];
}

function groundTruth() {
  const lines = fs.readFileSync(path.join(BRIGHTON, 'ground_truth.csv'), 'utf8').trim().split(/\r?\n/);
  const head = lines[0].split(',');
  const out = new Map();
  for (const l of lines.slice(1)) {
    const v = l.split(',');
    const row = Object.fromEntries(head.map((h, i) => [h, v[i]]));
    out.set(row.filename, { lat: Number(row.latitude), lon: Number(row.longitude) });
  }
  return out;
}

function haversineM(a, b) {
  const R = 6371008.8;
  const d = Math.PI / 180;
  const h = Math.sin(((b.lat - a.lat) * d) / 2) ** 2 + Math.cos(a.lat * d) * Math.cos(b.lat * d) * Math.sin(((b.lon - a.lon) * d) / 2) ** 2;
  return 2 * R * Math.asin(Math.min(1, Math.sqrt(h)));
}


// ---------- checks bookkeeping ----------
const results = [];
function check(name, ok, detail = '') {
  results.push({ name, ok: !!ok, detail });
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${name}${detail ? ` — ${detail}` : ''}`);
  return !!ok;
}
function note(name, detail) {
  console.log(`info ${name} — ${detail}`);
}

// ---------- browser plumbing ----------
async function launch() {
  return chromium.launch({
    executablePath: args.chromium,
    headless: !args.headed,
    args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage', '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run', '--disable-quic'],
  });
}

/** A fresh context whose every request is recorded; requests off the origin are recorded and blocked. */
async function openPage(browser, origin) {
  const context = await browser.newContext({ viewport: { width: 1400, height: 900 }, acceptDownloads: true });
  const rec = { requests: [], responses: [], offOrigin: [], console: [], pageErrors: [], workers: 0 };
  const sameOrigin = (u) => {
    if (u.startsWith('blob:')) return u.startsWith(`blob:${origin}`);
    if (u.startsWith('data:')) return true;
    try {
      return new URL(u).origin === origin;
    } catch {
      return false;
    }
  };
  await context.route('**/*', (route) => {
    const u = route.request().url();
    if (sameOrigin(u)) return route.continue();
    rec.offOrigin.push(u);
    return route.abort('blockedbyclient');
  });
  context.on('response', (r) => rec.responses.push(r));
  context.on('request', (r) => {
    rec.requests.push(r.url());
    if (!sameOrigin(r.url()) && !rec.offOrigin.includes(r.url())) rec.offOrigin.push(r.url());
  });
  const page = await context.newPage();
  page.on('console', (m) => rec.console.push(`[${m.type()}] ${m.text()}`));
  page.on('pageerror', (e) => rec.pageErrors.push(String(e)));
  page.on('worker', (w) => {
    rec.workers++;
    w.on('console', (m) => rec.console.push(`[worker ${m.type()}] ${m.text()}`));
  });
  await page.addInitScript(() => {
    window.__csp = [];
    document.addEventListener('securitypolicyviolation', (e) => window.__csp.push(`${e.violatedDirective} ${e.blockedURI}`));
  });
  return { context, page, rec };
}

/**
 * Body bytes the server sent so far (its Content-Length of each GET response: a 206 counts its
 * range), in all and for the bundle, in words. The server does not compress.
 */
async function bytesSoFar(rec) {
  let all = 0;
  let bundle = 0;
  let bundleRequests = 0;
  for (const r of rec.responses.slice()) {
    if (r.request().method() !== 'GET') continue;
    const n = Number(r.headers()['content-length'] || 0);
    all += n;
    if (/default\.skyb/.test(r.url())) {
      bundle += n;
      bundleRequests++;
    }
  }
  const mib = (b) => (b / 1048576).toFixed(2);
  return `${mib(all)} MiB in ${rec.responses.length} responses, of which the bundle ${mib(bundle)} MiB in ${bundleRequests}`;
}

async function waitReady(page) {
  await page.waitForSelector('body[data-worker="ready"], body[data-worker="error"]', { timeout: TIMEOUT_MS });
  const state = await page.evaluate(() => ({
    worker: document.body.dataset.worker,
    engine: document.body.dataset.engine || null,
    text: document.getElementById('engine-text').textContent,
    info: window.__skyloc.readyInfo,
    tiles: window.__skyloc.tiles.size,
    regions: window.__skyloc.regions,
  }));
  return state;
}

/** Drops files onto the drop zone the way a browser does (DataTransfer + drop event). */
async function dropFiles(page, files) {
  const payload = files.map((f) => ({ name: f.name, type: f.type, b64: f.bytes.toString('base64') }));
  await page.evaluate((list) => {
    const dt = new DataTransfer();
    for (const f of list) {
      const bin = atob(f.b64);
      const u = new Uint8Array(bin.length);
      for (let i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);
      dt.items.add(new File([u], f.name, { type: f.type }));
    }
    const zone = document.getElementById('drop');
    zone.dispatchEvent(new DragEvent('dragenter', { dataTransfer: dt, bubbles: true, cancelable: true }));
    zone.dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
  }, payload);
}

/** Pastes a file the way a browser does (ClipboardEvent with clipboardData). */
async function pasteFile(page, f) {
  await page.evaluate((x) => {
    const bin = atob(x.b64);
    const u = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);
    const dt = new DataTransfer();
    dt.items.add(new File([u], x.name, { type: x.type }));
    window.dispatchEvent(new ClipboardEvent('paste', { clipboardData: dt, bubbles: true, cancelable: true }));
  }, { name: f.name, type: f.type, b64: f.bytes.toString('base64') });
}

async function nextJobId(page) {
  return page.evaluate(() => window.__skyloc.nextId);
}

/** Waits until #fix shows job `id` with a status; returns its data attributes and panel text. */
async function waitFix(page, id) {
  await page.waitForSelector(`#fix[data-job="${id}"][data-status]`, { timeout: TIMEOUT_MS, state: 'attached' });
  return page.evaluate((jid) => {
    const fix = document.getElementById('fix');
    const job = window.__skyloc.jobs.find((j) => j.id === jid);
    return {
      ...fix.dataset,
      panel: document.getElementById('result-body').innerText,
      report: job && job.report ? job.report : null,
      wall_ms: job ? job.wall_ms : null,
      page_ms: job ? job.page_ms : null,
      helpers: job ? job.helpers : null,
      worker: document.body.dataset.worker,
      respawns: window.__skyloc.respawns,
    };
  }, id);
}

async function waitWorkerReady(page) {
  await page.waitForFunction(() => document.body.dataset.worker === 'ready' && window.__skyloc.workerReady, null, { timeout: TIMEOUT_MS });
}

// A Brighton photo by file name, or any photo by path (e.g. the aero-vloc query, which has no
// DJI yaw and so times the page's rotation search).
function photo(name) {
  const p = name.includes('/') ? path.resolve(name) : path.join(BRIGHTON, 'images', name);
  return { name: path.basename(p), type: 'image/jpeg', bytes: fs.readFileSync(p), path: p };
}

/** `f` with its XMP RelativeAltitude rewritten to `alt` (same length), or null. */
function withRelativeAltitude(f, alt) {
  const key = Buffer.from('RelativeAltitude="');
  const at = f.bytes.indexOf(key);
  if (at < 0) return null;
  const start = at + key.length;
  const end = f.bytes.indexOf('"', start);
  if (end - start !== alt.length) return null;
  const bytes = Buffer.from(f.bytes);
  bytes.write(alt, start, 'latin1');
  return { name: f.name.replace(/\.[^.]+$/, '') + '-alt28.jpg', type: f.type, bytes };
}

function checkFix(label, fix, gt) {
  const status = fix.status;
  if (status === 'localized') {
    const err = haversineM({ lat: Number(fix.lat), lon: Number(fix.lon) }, gt);
    const r = fix.report || {};
    const detail = `fix ${Number(fix.lat).toFixed(7)}, ${Number(fix.lon).toFixed(7)}; EXIF GNSS ${gt.lat}, ${gt.lon}; error ${err.toFixed(2)} m; inliers ${r.inliers}; engine total ${r.timings_ms ? r.timings_ms.total?.toFixed(0) : '?'} ms`;
    check(`${label}: localized within ${MAX_FIX_ERROR_M} m of EXIF GNSS`, err <= MAX_FIX_ERROR_M, detail);
    return err;
  }
  const detail = `status ${status}${fix.reason ? ` (reason: ${fix.reason})` : ''}${fix.message ? ` (message: ${fix.message})` : ''}`;
  if (REQUIRE_FIX) check(`${label}: localized within ${MAX_FIX_ERROR_M} m of EXIF GNSS`, false, detail);
  else {
    check(`${label}: a status is shown (localization not required: SKYLOC_E2E_REQUIRE_FIX=0)`, status === 'not_localized' || status === 'localized', detail);
  }
  return null;
}

// ---------- bad inputs (made on the fly in a temp dir, never committed) ----------
function makeBadInputs(good) {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'skyloc-e2e-'));
  const out = [];
  const write = (name, type, bytes, expect, what) => {
    fs.writeFileSync(path.join(dir, name), bytes);
    out.push({ name, type, bytes, expect, what, path: path.join(dir, name) });
  };
  write('notes.txt', 'text/plain', Buffer.from('This is not a photo.\n'.repeat(50)), /^(bad_input|unsupported)\b/, 'a text file');
  write('DJI_truncated.jpg', 'image/jpeg', good.bytes.subarray(0, Math.floor(good.bytes.length * 0.4)), /^(bad_input|unsupported)\b/, 'a truncated JPEG');
  // The same JPEG claiming 12 000 × 9 000 px (108 MP) in its frame header.
  const huge = Buffer.from(good.bytes);
  const sof = findSof(huge);
  if (sof >= 0) {
    huge.writeUInt16BE(9000, sof + 5);
    huge.writeUInt16BE(12000, sof + 7);
    write('huge_108MP.jpg', 'image/jpeg', huge, /^(limits|bad_input|unsupported)\b/, 'a 108-megapixel JPEG');
  }
  write('bomb.png', 'image/png', pngBomb(), /^(limits|bad_input|unsupported)\b/, 'a PNG bomb (20 000 × 20 000 px in 40 KB)');
  return { dir, files: out };
}

function findSof(b) {
  let i = 2;
  while (i + 9 < b.length && b[i] === 0xff) {
    const m = b[i + 1];
    const len = b.readUInt16BE(i + 2);
    if (m >= 0xc0 && m <= 0xcf && m !== 0xc4 && m !== 0xc8 && m !== 0xcc) return i;
    if (m === 0xda) return -1;
    i += 2 + len;
  }
  return -1;
}

function crc32(buf) {
  let c = ~0;
  for (const x of buf) {
    c ^= x;
    for (let k = 0; k < 8; k++) c = c & 1 ? (c >>> 1) ^ 0xedb88320 : c >>> 1;
  }
  return ~c >>> 0;
}

function pngChunk(type, data) {
  const len = Buffer.alloc(4);
  len.writeUInt32BE(data.length);
  const td = Buffer.concat([Buffer.from(type, 'ascii'), data]);
  const crc = Buffer.alloc(4);
  crc.writeUInt32BE(crc32(td));
  return Buffer.concat([len, td, crc]);
}

/** 20 000 × 20 000 grey PNG whose IDAT holds the first 40 MB of zero rows, deflated to ~40 KB. */
function pngBomb() {
  const w = 20000;
  const h = 20000;
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(w, 0);
  ihdr.writeUInt32BE(h, 4);
  ihdr[8] = 8;
  ihdr[9] = 0;
  const rows = Buffer.alloc((w + 1) * 2000);
  const idat = zlib.deflateSync(rows, { level: 9 });
  return Buffer.concat([Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]), pngChunk('IHDR', ihdr), pngChunk('IDAT', idat), pngChunk('IEND', Buffer.alloc(0))]);
}

// ---------- the e2e test ----------
async function e2e(browser, origin) {
  const { context, page, rec } = await openPage(browser, origin);
  try {
    await e2eSteps(page, context, rec, origin);
  } catch (e) {
    check('the test ran to the end', false, String(e.message || e).split('\n')[0]);
    console.log(`console (last 30):\n    ${rec.console.slice(-30).join('\n    ')}`);
    try {
      fs.mkdirSync(OUT, { recursive: true });
      await page.screenshot({ path: path.join(OUT, `failure${args.mock ? '-mock' : ''}.png`) });
    } catch {
      /* the page may be gone */
    }
  }
}

async function e2eSteps(page, context, rec, origin) {
  const gt = groundTruth();
  const url = origin + '/' + (args.mock ? '?mock=1' : '');
  const tNav = Date.now();
  await page.goto(url, { waitUntil: 'load' });
  const ready = await waitReady(page);
  const expectEngine = args.mock ? 'mock' : 'wasm';
  if (!check('page loads and the worker gets ready', ready.worker === 'ready', ready.text)) {
    await finish(page, context, rec, 'load-failed');
    return;
  }
  check(`engine is ${expectEngine}`, ready.engine === expectEngine, `engine ${ready.engine}`);
  note('cold start', `${(ready.info.cold_start_ms / 1000).toFixed(2)} s to worker-ready (wall ${((Date.now() - tNav) / 1000).toFixed(2)} s); worker timings ${JSON.stringify(roundAll(ready.info.timings))}; ${ready.tiles} tiles in ${ready.regions.length} region(s)`);
  check('the bundle has tiles', ready.tiles > 0, `${ready.tiles} tiles`);
  note('bytes before ready', await bytesSoFar(rec));
  // The map's tile images arrive after 'ready', in batches read from the bundle.
  await page
    .waitForFunction((n) => document.querySelectorAll('img.leaflet-image-layer').length >= n, ready.tiles, { timeout: TIMEOUT_MS })
    .catch(() => {});
  const overlays = await page.evaluate(() => document.querySelectorAll('img.leaflet-image-layer').length);
  check('every tile is drawn as an image overlay (the basemap)', overlays === ready.tiles, `${overlays} overlays of ${ready.tiles} tiles`);
  note('bytes once the map is drawn', await bytesSoFar(rec));

  // 1. a real photo, dropped
  const p1 = photo(args.photo);
  let id = await nextJobId(page);
  await dropFiles(page, [p1]);
  const sawStage = page.waitForSelector('#stages li.active', { timeout: TIMEOUT_MS }).then(() => true, () => false);
  const fix1 = await waitFix(page, id);
  check('stages were reported while running', await sawStage);
  note(`${p1.name}`, `status ${fix1.status}${fix1.reason ? `, reason ${fix1.reason}` : ''}${fix1.message ? `, message ${fix1.message}` : ''}; wall ${fix1.wall_ms?.toFixed(0)} ms`);
  check(`${p1.name}: a status is shown`, ['localized', 'not_localized'].includes(fix1.status), `data-status=${fix1.status}`);
  const err1 = checkFix(p1.name, fix1, gt.get(p1.name));
  if (fix1.report) {
    const t = fix1.report.timings_ms || {};
    note('timings', `engine ${JSON.stringify(roundAll(t))}`);
    check('report has the contract fields', ['status', 'top5', 'global_top50', 'timings_ms'].every((k) => k in fix1.report), Object.keys(fix1.report).join(','));
    const markers = await page.evaluate(() => document.querySelectorAll('.leaflet-overlay-pane path').length);
    note('map', `${markers} vector shapes drawn (top-50 markers, top-5 tiles, ellipse, footprint)`);
  }
  if (fix1.status === 'localized') await photoOverlayChecks(page, fix1);
  if (fix1.report) await matchesChecks(page, fix1, p1.name);
  fs.mkdirSync(OUT, { recursive: true });
  const shot = path.join(OUT, `brighton-${p1.name.replace(/\.[^.]+$/, '')}${args.mock ? '-mock' : ''}.png`);
  await page.screenshot({ path: shot, fullPage: false });
  note('screenshot', shot);

  // 2. downloads
  if (fix1.report) {
    for (const label of ['Download JSON', 'Download GeoJSON']) {
      const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 10000 }), page.getByRole('button', { name: label }).click()]);
      const p = await dl.path();
      let ok = false;
      try {
        const j = JSON.parse(fs.readFileSync(p, 'utf8'));
        ok = label.includes('Geo') ? j.type === 'FeatureCollection' && j.features.length > 0 : j.report && j.report.status === fix1.status;
      } catch {
        ok = false;
      }
      check(`${label} gives valid JSON`, ok, dl.suggestedFilename());
    }
  }

  // 2b. (mock) a refused photo: the card says which step failed and what to try; its matches
  if (args.mock) {
    const refused = photo('DJI_0030.JPG');
    id = await nextJobId(page);
    await dropFiles(page, [refused]);
    const fr = await waitFix(page, id);
    const adv = await adviceShown(page);
    check(`${refused.name} (refused by the mock for too few inliers): "What failed" names the pose check, "You can try" lists a sharper photo`, fr.status === 'not_localized' && /^What failed: checking the pose \(trust\)\. The best camera pose agreed with only 9 matched points; at least 12/.test(adv.step) && adv.tries.some((t) => /sharper/.test(t)), `"${adv.step}"; tries: ${adv.tries.join(' | ')}`);
    check(`${refused.name}: no photo is drawn on the map for a photo that was not localized`, adv.overlays === 0 && adv.photo === 'none', `overlays ${adv.overlays}, data-photo ${adv.photo}`);
    if (fr.report) await matchesChecks(page, fr, refused.name);
  }

  // 3. bad inputs: a clear message each, the worker survives
  const bad = makeBadInputs(p1);
  const respawns0 = await page.evaluate(() => window.__skyloc.respawns);
  for (const [i, f] of bad.files.entries()) {
    id = await nextJobId(page);
    if (i === 0) await pasteFile(page, f);
    else if (i === 1) {
      // keyboard: focus the drop zone, press Enter, answer the file chooser
      const [chooser] = await Promise.all([page.waitForEvent('filechooser', { timeout: 10000 }), page.focus('#drop').then(() => page.keyboard.press('Enter'))]);
      await chooser.setFiles(f.path);
    } else await page.setInputFiles('#file', f.path);
    const fx = await waitFix(page, id);
    check(`${f.what} (${['pasted', 'keyboard file picker', 'file input', 'file input'][i] || 'file input'}): clear error message`, fx.status === 'error' && f.expect.test(fx.message || ''), `data-status=${fx.status}; message "${fx.message}"; panel "${fx.panel.split('\n').filter(Boolean).slice(1, 3).join(' / ')}"`);
  }
  await waitWorkerReady(page);
  const respawns1 = await page.evaluate(() => window.__skyloc.respawns);
  check('the worker survived the bad inputs (no restart needed)', respawns1 === respawns0, `restarts ${respawns1 - respawns0}`);
  fs.rmSync(bad.dir, { recursive: true, force: true });

  // 4. the page's own size limit
  const tooBig = await page.evaluate((n) => {
    const f = new File([new Uint8Array(n)], 'big.jpg', { type: 'image/jpeg' });
    const id = window.__skyloc.nextId;
    const dt = new DataTransfer();
    dt.items.add(f);
    document.getElementById('drop').dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
    const fix = document.getElementById('fix');
    return { id, status: fix.dataset.status, message: fix.dataset.message, job: fix.dataset.job };
  }, PAGE_MAX_BYTES + 1);
  check('files over 64 MiB are refused in the page', tooBig.status === 'error' && /^limits\b/.test(tooBig.message || '') && tooBig.job === String(tooBig.id), tooBig.message);

  // 5. cancel mid-run: the worker is replaced, earlier results stay
  const finishedBefore = await page.evaluate(() => window.__skyloc.jobs.filter((j) => !['queued', 'running'].includes(j.status)).length);
  id = await nextJobId(page);
  await dropFiles(page, [p1]);
  await page.waitForSelector('#stages li.active', { timeout: TIMEOUT_MS });
  await page.click('#cancel');
  const fc = await waitFix(page, id);
  check('Cancel stops the run', fc.status === 'cancelled', `data-status=${fc.status}`);
  const tRespawn = Date.now();
  await waitWorkerReady(page);
  note('respawn after cancel', `${((Date.now() - tRespawn) / 1000).toFixed(2)} s to ready again (from cached bytes)`);
  const kept = await page.evaluate(() => [...document.querySelectorAll('#history li[data-job]')].filter((li) => !/queued|running/.test(li.textContent)).length);
  check('earlier results are kept in the list', kept === finishedBefore + 1, `${kept} finished entries in the list (${finishedBefore} before the cancel, + the cancelled one)`);

  // 5b. (mock only) a WASM trap: the page restarts the worker and keeps the results
  if (args.mock) {
    const r0 = await page.evaluate(() => window.__skyloc.respawns);
    id = await nextJobId(page);
    await dropFiles(page, [{ name: 'trap.jpg', type: 'image/jpeg', bytes: Buffer.concat([Buffer.from([0xff, 0xd8, 0xff]), Buffer.from('SKYLOC_MOCK_TRAP')]) }]);
    const ft = await waitFix(page, id);
    await waitWorkerReady(page);
    const r1 = await page.evaluate(() => window.__skyloc.respawns);
    check('a trapped engine is reported and restarted', ft.status === 'error' && /^internal:/.test(ft.message || '') && r1 === r0 + 1, `message "${ft.message}", restarts ${r1 - r0}`);
  }

  // 6. a following good photo still works
  const p2 = photo(args.photo2);
  id = await nextJobId(page);
  await page.setInputFiles('#file', p2.path);
  const fix2 = await waitFix(page, id);
  check(`${p2.name} after the bad inputs and the cancel: a status is shown`, ['localized', 'not_localized'].includes(fix2.status), `data-status=${fix2.status}${fix2.message ? ` (${fix2.message})` : ''}`);
  checkFix(p2.name, fix2, gt.get(p2.name));
  const histItems = await page.evaluate(() => document.querySelectorAll('#history li[data-job]').length);
  check('every photo is in the history list', histItems === (await nextJobId(page)) - 1, `${histItems} entries`);

  // 7. (real engine) a recorded altitude off the ground's height: refused unless the page's
  // switch says the take-off was not at the photographed ground's level
  if (!args.mock) {
    const off = withRelativeAltitude(p1, '+28.00');
    if (off) {
      id = await nextJobId(page);
      await dropFiles(page, [off]);
      const vetoed = await waitFix(page, id);
      check(`${off.name} (altitude tag 28 m for a 40 m flight): refused for its height`, vetoed.status === 'not_localized' && /take-off/.test(vetoed.reason || ''), `data-status=${vetoed.status}; reason "${vetoed.reason}"`);
      const adv = await adviceShown(page);
      check(`${off.name}: "What failed" names the pose check, "You can try" the take-off switch`, /^What failed: checking the pose \(trust\)\. The pose puts the camera \d+ m above the ground, but the photo records 28 m/.test(adv.step) && adv.tries.some((t) => /take-off was not at the photographed ground/.test(t)), `"${adv.step}"; tries: ${adv.tries.join(' | ')}`);
      await page.check('#off-ground');
      id = await nextJobId(page);
      await dropFiles(page, [off]);
      const freed = await waitFix(page, id);
      await page.uncheck('#off-ground');
      checkFix(`${off.name} with the take-off switch`, freed, gt.get(p1.name));
    } else note('altitude switch', `${p1.name} has no XMP relative altitude of the expected form; step skipped`);
  }

  // 7b. (real engine, --lens-photo) DJI_0033 through a barrel lens, its coefficients in the XMP
  // (tests/oracle/lens_photo.py): dewarped by them in the worker, localized, and said so
  if (!args.mock && args.lensPhoto) {
    const lens = photo(args.lensPhoto);
    id = await nextJobId(page);
    await dropFiles(page, [lens]);
    const fl = await waitFix(page, id);
    checkFix(`${lens.name} (barrel lens, DewarpData in its XMP)`, fl, gt.get('DJI_0033.JPG'));
    const r = fl.report || {};
    check(`${lens.name}: dewarped by its DJI calibration, and the panel says so`, r.intrinsics === 'dji_dewarp_data' && r.distortion && /dewarped/.test(fl.panel || ''), `intrinsics ${r.intrinsics}; k1 ${r.distortion?.k1}; ${r.inliers} inliers, height ${r.height_m?.toFixed(2)} m`);
  }

  const stall = await page.evaluate(() => window.__skyloc.maxStallMs);
  check('the page never froze (longest main-thread stall < 2 s while running)', stall < 2000, `${stall.toFixed(0)} ms`);
  const csp = await page.evaluate(() => window.__csp);
  check('no Content-Security-Policy violations', csp.length === 0, csp.join('; '));
  check('no uncaught page errors', rec.pageErrors.length === 0, rec.pageErrors.join('; '));
  await page.screenshot({ path: path.join(OUT, `brighton-final${args.mock ? '-mock' : ''}.png`) });

  // 8. the take-off switch is remembered across a reload, off and on
  const offAfterReload = async () => {
    await page.reload({ waitUntil: 'load' });
    return page.evaluate(() => document.getElementById('off-ground').checked);
  };
  await page.check('#off-ground');
  const keptOn = await offAfterReload();
  await page.uncheck('#off-ground');
  const keptOff = await offAfterReload();
  check('the take-off switch is remembered across reloads', keptOn === true && keptOff === false, `after a reload: checked ${keptOn}, then unchecked ${keptOff}`);
  await finish(page, context, rec, null, err1);
}

async function finish(page, context, rec, _why) {
  const workerAssets = rec.requests.filter((u) => /skyloc\.onnx|default\.skyb|skyloc_bg\.wasm/.test(u));
  check('no request left the origin', rec.offOrigin.length === 0, `${rec.requests.length} requests recorded (${workerAssets.length} of them the worker's asset fetches), off-origin: ${rec.offOrigin.join(', ') || 'none'}`);
  if (results.some((r) => !r.ok)) {
    const tail = rec.console.slice(-30).join('\n    ');
    if (tail) console.log(`console (last 30):\n    ${tail}`);
  }
  await context.close();
}

/** The shown result's advice: its "What failed" line, "You can try" items, and the photo overlay's state. */
function adviceShown(page) {
  return page.evaluate(() => ({
    step: document.querySelector('#result-body .advice-step')?.textContent || '',
    tries: [...document.querySelectorAll('#result-body .advice-tries li')].map((li) => li.textContent),
    overlays: document.querySelectorAll('canvas.photo-overlay').length,
    photo: document.getElementById('fix').dataset.photo,
  }));
}

/**
 * The photo overlay now: its element's transform, opacity, size, its on-screen box and the box of
 * the footprint's four corners projected by the map (client pixels), the layer control's entries.
 */
function overlayState(page) {
  return page.evaluate(() => {
    const c = document.querySelector('.leaflet-photo-pane canvas.photo-overlay');
    const map = window.__skyloc.map;
    const job = window.__skyloc.shown;
    const fp = job && job.report && job.report.footprint;
    const rect = map.getContainer().getBoundingClientRect();
    const pts = (fp || []).map((p) => map.latLngToContainerPoint(p)).map((p) => [p.x + rect.left, p.y + rect.top]);
    const box = (xs, ys) => [Math.min(...xs), Math.min(...ys), Math.max(...xs), Math.max(...ys)];
    const b = c && c.getBoundingClientRect();
    return {
      present: !!c,
      transform: c ? c.style.transform : '',
      opacity: c ? c.style.opacity : '',
      size: c ? [c.width, c.height] : null,
      box: b ? [b.left, b.top, b.right, b.bottom] : null,
      expect: pts.length ? box(pts.map((p) => p[0]), pts.map((p) => p[1])) : null,
      zoom: map.getZoom(),
      control: [...document.querySelectorAll('.leaflet-control-layers-overlays label')].map((l) => ({ text: l.textContent.trim(), on: l.querySelector('input').checked })),
      photo: document.getElementById('fix').dataset.photo,
    };
  });
}

const boxError = (s) => (s.box && s.expect ? Math.max(...s.box.map((v, i) => Math.abs(v - s.expect[i]))) : Infinity);

/** The photo drawn onto its footprint: transform, moves with the map, opacity slider, show/hide, layer control. */
async function photoOverlayChecks(page, fix) {
  await page.waitForFunction(() => ['shown', 'none'].includes(document.getElementById('fix').dataset.photo), null, { timeout: 30000 }).catch(() => {});
  const s0 = await overlayState(page);
  const entry = s0.control.find((x) => /Photo at its fix/.test(x.text));
  check(`${fix.name}: the photo is drawn at its fix (a canvas ≤ 1024 px with a CSS matrix3d transform onto the footprint)`, s0.present && /^matrix3d\(/.test(s0.transform) && Math.max(...s0.size) <= 1024 && boxError(s0) < 1.5, `data-photo ${s0.photo}; ${s0.size && s0.size.join(' × ')} px; box ${s0.box && s0.box.map((v) => v.toFixed(1)).join(',')} vs footprint ${s0.expect && s0.expect.map((v) => v.toFixed(1)).join(',')} (${boxError(s0).toFixed(2)} px)`);
  check('the photo overlay has its entry in the layer control', entry && entry.on, JSON.stringify(entry || s0.control.map((x) => x.text)));
  if (!s0.present) return;
  // A zoom and a pan: the overlay follows the map.
  await page.evaluate(() => new Promise((ok) => {
    const map = window.__skyloc.map;
    map.once('zoomend', () => requestAnimationFrame(() => ok()));
    map.zoomIn(1);
  }));
  // Leaflet's zoom animation is a CSS transition of the overlay's transform: let it end.
  await page.waitForFunction(() => {
    const c = document.querySelector('canvas.photo-overlay');
    return !c || getComputedStyle(c).transform === c.style.transform;
  }, null, { timeout: 5000 }).catch(() => {});
  const s1 = await overlayState(page);
  await page.evaluate(() => new Promise((ok) => {
    const map = window.__skyloc.map;
    map.once('moveend', () => requestAnimationFrame(() => ok()));
    map.panBy([120, -60], { animate: false });
  }));
  const s2 = await overlayState(page);
  check('the photo overlay moves with the map (a zoom in, then a pan)', s1.zoom === s0.zoom + 1 && s1.transform !== s0.transform && boxError(s1) < 1.5 && boxError(s2) < 1.5 && Math.abs(s2.box[0] - s1.box[0] + 120) < 1.5, `zoom ${s0.zoom} → ${s1.zoom}; width on screen ${(s0.box[2] - s0.box[0]).toFixed(0)} → ${(s1.box[2] - s1.box[0]).toFixed(0)} px; box error after the zoom ${boxError(s1).toFixed(2)} px, after the pan ${boxError(s2).toFixed(2)} px`);
  // The opacity slider.
  await page.fill('#photo-opacity', '30');
  const s3 = await overlayState(page);
  const label = await page.evaluate(() => ({ out: document.getElementById('photo-opacity-value').textContent, label: document.querySelector('label[for="photo-opacity"]')?.textContent }));
  check('the opacity slider sets the overlay\'s opacity', s3.opacity === '0.3' && label.out === '30 %' && /Opacity/.test(label.label || ''), `opacity ${s0.opacity} → ${s3.opacity}; shows "${label.out}"; label "${label.label}"`);
  // Show/hide: the card's switch and the layer control agree.
  await page.uncheck('#photo-show');
  const s4 = await overlayState(page);
  await page.check('#photo-show');
  const s5 = await overlayState(page);
  const on = (st) => st.control.find((x) => /Photo at its fix/.test(x.text))?.on;
  check('the show/hide switch removes and restores the overlay (and the layer control follows)', !s4.present && on(s4) === false && s5.present && on(s5) === true && s5.opacity === '0.3', `hidden: overlay ${s4.present}, control ${on(s4)}; shown: overlay ${s5.present}, control ${on(s5)}`);
  await page.fill('#photo-opacity', '80');
}

/** "Show matches": the dialog draws a line per inlier pair (≤ 300) and says how many, with which tile. */
async function matchesChecks(page, fix, name) {
  const m = fix.report.best_tile_matches;
  const button = await page.$('#show-matches');
  if (!m || !m.pairs || !m.pairs.length) {
    check(`${name}: no "Show matches" button without inlier matches in the report`, !button, button ? 'button present' : `best_tile_matches ${JSON.stringify(m)}`);
    return;
  }
  if (!check(`${name}: a "Show matches" button for the report's ${m.pairs.length} inlier matches`, !!button)) return;
  // The tile's map image arrives after 'ready', in batches.
  await page.waitForFunction((t) => window.__skyloc.tileImageUrls && window.__skyloc.tileImageUrls.has(t), m.tile_id, { timeout: 60000 }).catch(() => {});
  await button.click();
  await page.waitForSelector('#matches-canvas[data-lines]', { timeout: 30000, state: 'attached' }).catch(() => {});
  const got = await page.evaluate(() => {
    const cv = document.getElementById('matches-canvas');
    const g = cv.getContext('2d');
    // Pixels of the tile half that are not the placeholder's grey: the tile image was drawn.
    const d = g.getImageData(Math.floor(cv.width * 0.6), 0, Math.floor(cv.width * 0.4), cv.height).data;
    let other = 0;
    for (let i = 0; i < d.length; i += 4 * 97) if (!(d[i] === 0xd6 && d[i + 1] === 0xdb && d[i + 2] === 0xe1)) other++;
    return { open: document.getElementById('matches-dialog').open, lines: Number(cv.dataset.lines), total: Number(cv.dataset.total), legend: document.getElementById('matches-legend').textContent, size: [cv.width, cv.height], other };
  });
  const want = Math.min(300, m.pairs.length);
  const tileName = m.name || '';
  check(`${name}: the matches panel opens and draws ${want} lines, "N inlier matches with TILE"`, got.open && got.lines === want && got.total === m.pairs.length && got.legend === `${m.pairs.length} inlier matches with ${tileName}` && got.other > 20, `${got.lines} lines of ${got.total}; "${got.legend}"; canvas ${got.size.join(' × ')}`);
  await page.screenshot({ path: path.join(OUT, `matches-${name.replace(/\.[^.]+$/, '')}${args.mock ? '-mock' : ''}.png`) }).catch(() => {});
  await page.click('#matches-close');
  const closed = await page.evaluate(() => !document.getElementById('matches-dialog').open);
  check('the matches panel closes', closed);
}

function roundAll(o) {
  if (!o) return o;
  return Object.fromEntries(Object.entries(o).map(([k, v]) => [k, typeof v === 'number' ? Math.round(v * 10) / 10 : v]));
}

// ---------- flight: many photos, the table, the track, the exports, memory ----------
/** The memory check's bound, fixed before measuring: heap growth from 20 to 200 finished batch jobs. */
const MAX_HEAP_GROWTH_BYTES = 20 * 1024 * 1024;
/** Batch jobs in the memory check (the 12 Brighton photos queued again and again). */
const MEMORY_JOBS = 200;
const CSV_HEADER = 'photo,captured,status,latitude_deg,longitude_deg,height_m,heading_deg,sigma_east_m,sigma_north_m,inliers,gnss_latitude_deg,gnss_longitude_deg,error_to_gnss_m,reason';
const KML_NS = 'http://www.opengis.net/kml/2.2';
const GPX_NS = 'http://www.topografix.com/GPX/1/1';

/** RFC 4180 rows of `text` (quoted fields, doubled quotes; `\n` line ends only). */
function parseCsv(text) {
  const rows = [];
  let row = [];
  let f = '';
  let quoted = false;
  for (let i = 0; i < text.length; i++) {
    const c = text[i];
    if (quoted) {
      if (c !== '"') f += c;
      else if (text[i + 1] === '"') {
        f += '"';
        i++;
      } else quoted = false;
    } else if (c === '"' && f === '') quoted = true;
    else if (c === ',') {
      row.push(f);
      f = '';
    } else if (c === '\n') {
      row.push(f);
      rows.push(row);
      row = [];
      f = '';
    } else if (c === '\r') throw new Error('a CR in the CSV (line ends must be \\n)');
    else f += c;
  }
  if (f !== '' || row.length) {
    row.push(f);
    rows.push(row);
  }
  return rows;
}

/** "2016:06:23 16:31:59" (ground_truth.csv) → "2016-06-23T16:31:59". */
const isoOfExif = (s) => s.replace(/^(\d{4}):(\d{2}):(\d{2}) /, '$1-$2-$3T');

function groundTruthRows() {
  const lines = fs.readFileSync(path.join(BRIGHTON, 'ground_truth.csv'), 'utf8').trim().split(/\r?\n/);
  const head = lines[0].split(',');
  return new Map(lines.slice(1).map((l) => {
    const v = l.split(',');
    const row = Object.fromEntries(head.map((h, i) => [h, v[i]]));
    return [row.filename, row];
  }));
}

/** Node-side checks of the homography behind the photo overlay. */
async function homographyChecks() {
  const hm = await import('../../www/src/homography.js');
  const cases = [
    { name: 'a 1024 × 576 photo onto a skewed quad', src: [[0, 0], [1024, 0], [1024, 576], [0, 576]], dst: [[123.4, 56.7], [900.1, 12.3], [1000.5, 700.2], [80.9, 650.4]] },
    { name: 'onto a rotated footprint far from the origin (map pixels)', src: [[0, 0], [768, 0], [768, 1024], [0, 1024]], dst: [[31204.25, -8812.5], [33010.75, -7001.0], [31250.0, -5194.5], [29443.5, -7006.0]] },
    { name: 'a general quad onto another', src: [[3, 7], [410, -20], [380, 300], [-12, 280]], dst: [[-50, 10], [60, 4], [70, 90], [-40, 100]] },
  ];
  const meet = ([p1, p2], [p3, p4]) => {
    // Intersection of the lines p1p2 and p3p4.
    const d = (p1[0] - p2[0]) * (p3[1] - p4[1]) - (p1[1] - p2[1]) * (p3[0] - p4[0]);
    const a = p1[0] * p2[1] - p1[1] * p2[0];
    const b = p3[0] * p4[1] - p3[1] * p4[0];
    return [(a * (p3[0] - p4[0]) - (p1[0] - p2[0]) * b) / d, (a * (p3[1] - p4[1]) - (p1[1] - p2[1]) * b) / d];
  };
  for (const c of cases) {
    const H = hm.homography(c.src, c.dst);
    const corner = Math.max(...c.src.map((p, i) => Math.hypot(...hm.applyHomography(H, p).map((v, k) => v - c.dst[i][k]))));
    // A homography keeps incidence: the source's diagonal crossing lands on the target's.
    const centre = Math.hypot(...hm.applyHomography(H, meet([c.src[0], c.src[2]], [c.src[1], c.src[3]])).map((v, k) => v - meet([c.dst[0], c.dst[2]], [c.dst[1], c.dst[3]])[k]));
    // The CSS string read back as a column-major 4 × 4 matrix maps the corners too.
    const css = hm.cssMatrix3d(H);
    const m = /^matrix3d\((.*)\)$/.exec(css)[1].split(',').map(Number);
    const viaCss = Math.max(...c.src.map(([x, y], i) => {
      const w = m[3] * x + m[7] * y + m[15];
      return Math.hypot((m[0] * x + m[4] * y + m[12]) / w - c.dst[i][0], (m[1] * x + m[5] * y + m[13]) / w - c.dst[i][1]);
    }));
    check(`homography (unit): ${c.name}: corners within 1e-9, the centre consistent, the matrix3d string agrees`, corner < 1e-9 && centre < 1e-9 && viaCss < 1e-9 && m.length === 16 && m[15] === 1, `corners ${corner.toExponential(1)}, centre ${centre.toExponential(1)}, via CSS ${viaCss.toExponential(1)}`);
  }
  let threw = false;
  try {
    hm.homography([[0, 0], [1, 1], [2, 2], [0, 1]], [[0, 0], [1, 0], [1, 1], [0, 1]]);
  } catch {
    threw = true;
  }
  check('homography (unit): three collinear points are refused', threw);
}

/** Node-side checks of the advice after a failed locate, on each of the engine's reasons. */
async function adviceChecks() {
  const { advise } = await import('../../www/src/advice.js');
  const regions = [{ name: 'Brighton', bundle: 'r1', bounds: [[46.8415, -91.9955], [46.8437, -91.9925]] }];
  const stored = [{ id: 'r1', name: 'Brighton', bounds: regions[0].bounds, sides_m: [150], active: true }];
  const inside = { lat: 46.8425, lon: -91.994 };
  const base = { status: 'not_localized', photo_gps: inside, photo_gsd_m: 0.0171, camera: { fx: 2340, fy: 2340, cx: 1999.5, cy: 1124.5, width: 4000, height: 2250 } };
  const ctx = { regions, storedRegions: stored };
  const T = 'the camera pose is not trustworthy: ';
  const cases = [
    ['no consistent matches', { ...base, reason: 'no reference tile shares enough consistent matches with the photo' }, ctx,
      (a) => a.step === 'rerank' && a.label === 'matching points with tiles (rerank)' && a.tries.some((t) => /sharper/.test(t)) && a.tries.some((t) => /tile side near this photo's footprint \(about 38 m; its tiles are 150 m\)/.test(t))],
    ['too few inliers', { ...base, reason: `${T}too few inliers: needed 12, got 9` }, ctx,
      (a) => a.step === 'trust' && a.label === 'checking the pose (trust)' && /only 9 matched points; at least 12/.test(a.text) && a.tries.some((t) => /sharper/.test(t))],
    ['too few confirming tiles', { ...base, reason: `${T}too few reference tiles confirm it: needed 2, got 1 (one tile alone can agree by chance or by repeated structure)` }, ctx,
      (a) => a.step === 'trust' && /Only 1 reference tile confirmed the pose; 2 are needed/.test(a.text) && a.tries.some((t) => /about 38 m/.test(t))],
    ['height veto', { ...base, reason: `${T}its height 39 m disagrees with the photo's recorded 28 m above take-off (if the ground here lies above or below the take-off point, turn the height veto off)` }, ctx,
      (a) => a.step === 'trust' && /39 m above the ground, but the photo records 28 m/.test(a.text) && a.tries.length === 1 && /take-off was not at the photographed ground/.test(a.tries[0])],
    ['no active region (an error)', null, { ...ctx, error: 'bad_input: bad input: regions: none is active: open, build or switch on a region' },
      (a) => a.step === 'global' && a.label === 'finding similar tiles (global search)' && a.tries.some((t) => /Open, build or switch on a region/.test(t))],
    ['photo outside every region', { ...base, photo_gps: { lat: 46.9, lon: -91.9 }, reason: 'no reference tile shares enough consistent matches with the photo' }, ctx,
      (a) => a.step === 'global' && a.tries.some((t) => /Open or build a region that covers the photo: its own GPS lies 9\.4 km outside every active region/.test(t))],
    ['a tile side near the footprint: no side advice', { ...base, reason: 'no reference tile shares enough consistent matches with the photo' }, { regions, storedRegions: [{ ...stored[0], sides_m: [50] }] },
      (a) => a.step === 'rerank' && !a.tries.some((t) => /tile side/.test(t))],
    ['the photo size from the page when the report has no camera', { ...base, camera: undefined, reason: `${T}too few inliers: needed 12, got 3` }, { ...ctx, photoSize: [4000, 3000] },
      (a) => a.tries.some((t) => /about 51 m/.test(t))],
    ['a file that is not a photo (an error)', null, { error: 'bad_input: bad input: photo: not a JPEG or PNG image' },
      (a) => a.step === 'decode' && a.label === 'decoding the photo'],
  ];
  for (const [name, report, opts, ok] of cases) {
    const a = advise(report, opts);
    check(`advice (unit): ${name}`, a && ok(a), a ? `${a.step}: ${a.text} | ${a.tries.join(' | ')}` : 'null');
  }
  check('advice (unit): none for a fix', advise({ status: 'localized' }) === null);
}

/** Node-side checks of the matches panel's data helpers. */
async function matchesUnitChecks() {
  const mm = await import('../../www/src/matches.js');
  const pairs = Array.from({ length: 1000 }, (_, i) => [i, i + 0.5, 2 * i, 3 * i]);
  const packed = mm.packMatches({ tile_id: 4, name: 't', pairs });
  const p = mm.matchPairs(packed);
  const back = mm.unpackMatches(packed);
  check('matches (unit): a batch job keeps at most 300 pairs, spread over all, packed and unpacked', p.total === 1000 && p.count === 300 && p.pair(0).join() === '0,0.5,0,0' && p.pair(299)[0] === Math.floor((299 * 1000) / 300) && back.pairs.length === 300 && back.pairs_total === 1000, `${p.count} of ${p.total}`);
  const size = mm.tilePixelSize({ width_px: 512, height_px: 512 }, { pairs }, [128, 128]);
  const fallback = mm.tilePixelSize({}, { pairs: [[0, 0, 400, 100]] }, [128, 128]);
  check('matches (unit): tile pixels scale by the image width over the tile\'s width_px (fallback: the matches\' extent)', size.join() === '512,512' && fallback[0] === 400 && fallback[1] === 400, `${size} / ${fallback}`);
}

/** Node-side checks of the pure modules: export formats, folder walking, the EXIF capture time. */
/** The bundled server's choice of a precompressed copy by Accept-Encoding (q-values honoured). */
async function serverChecks() {
  const { precompressed } = await import('../../scripts/web-serve.mjs');
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'skyloc-serve-'));
  const f = path.join(dir, 'a.js');
  for (const [p, b] of [[f, 'raw'], [`${f}.br`, 'b'], [`${f}.gz`, 'gz']]) fs.writeFileSync(p, b);
  const enc = (h) => precompressed(f, h)?.encoding ?? null;
  const got = ['gzip, deflate, br', 'gzip', 'br;q=0, gzip', '', 'identity', 'br;q=0.5'].map(enc);
  fs.rmSync(dir, { recursive: true, force: true });
  check('server (unit): precompressed copies by Accept-Encoding', JSON.stringify(got) === JSON.stringify(['br', 'gzip', 'gzip', null, null, 'br']), JSON.stringify(got));
}

async function unitChecks() {
  await serverChecks();
  await homographyChecks();
  await adviceChecks();
  await matchesUnitChecks();
  const fx = await import('../../www/src/flight-export.js');
  const folder = await import('../../www/src/folder.js');
  const info = await import('../../www/src/image-info.js');
  const odd = { photo: 'a,b "c"\nd.jpg', captured: null, status: 'error', lat: null, lon: null, height_m: null, heading_deg: null, covariance_m2: null, inliers: null, photo_gps: null, gps_error_m: null, reason: 'bad_input: x, "y"' };
  const fix = { photo: 'z.jpg', captured: '2016-06-23T16:31:59', status: 'localized', lat: 46.123456789, lon: -91.5, height_m: 40, heading_deg: 45.678, covariance_m2: [[4, 1], [1, 9]], inliers: 120, photo_gps: { lat: 46.1234, lon: -91.5001 }, gps_error_m: 1.23456, reason: '' };
  const csv = fx.toCsv([fix, odd]);
  const rows = parseCsv(csv);
  check('CSV (unit): header, RFC 4180 quoting, row order and number formats', fx.CSV_COLUMNS.join(',') === CSV_HEADER && rows.length === 3 && rows[1][0] === 'z.jpg' && rows[2][0] === odd.photo && rows[2][13] === odd.reason && rows[1].slice(3, 13).join(',') === '46.12345679,-91.50000000,40.000,45.68,2.000,3.000,120,46.12340000,-91.50010000,1.235' && csv.endsWith('\n'), JSON.stringify(rows[1]));
  const kml = fx.toKml([{ ...fix, photo: `<odd & "name">'s.jpg` }]);
  check('KML (unit): names are XML-escaped', kml.includes('&lt;odd &amp; &quot;name&quot;&gt;&apos;s.jpg') && !kml.includes('<odd'), '');

  // A dropped folder as FileSystemEntry objects: readEntries answers two entries at a time.
  const fe = (fullPath, kids) => {
    const name = fullPath.split('/').pop();
    if (!kids) return { isFile: true, isDirectory: false, name, fullPath, file: (ok) => setTimeout(() => ok({ name, size: 1 }), 0) };
    return {
      isFile: false, isDirectory: true, name, fullPath,
      createReader() {
        let i = 0;
        return { readEntries: (ok) => setTimeout(() => ok(kids.slice(i, (i += 2))), 0) };
      },
    };
  };
  const tree = fe('/flight', [fe('/flight/b.JPG'), fe('/flight/notes.txt'), fe('/flight/sub', [fe('/flight/sub/c.jpeg'), fe('/flight/sub/._c.jpeg'), fe('/flight/sub/d.PNG')]), fe('/flight/a.jpg'), fe('/flight/e.tif'), fe('/flight/.thumbs', [fe('/flight/.thumbs/a.jpg')])]);
  const walked = await folder.walkEntries([tree]);
  const got = walked.items.map((x) => x.path).join(' ');
  check('folder walk (unit): JPEG/PNG only, recursive, in path order', got === 'flight/a.jpg flight/b.JPG flight/sub/c.jpeg flight/sub/d.PNG' && walked.skipped === 2, `${got}; left out ${walked.skipped} (hidden files are not counted)`);

  const gt = groundTruthRows();
  const bad = [];
  for (const [name, row] of gt) {
    const b = new Uint8Array(fs.readFileSync(path.join(BRIGHTON, 'images', name)));
    const c = info.readExifCaptured(b.subarray(0, 4 << 20));
    if (c !== isoOfExif(row.datetime_original)) bad.push(`${name}: ${c}`);
  }
  check('EXIF capture time read on the page matches ground_truth.csv', bad.length === 0, bad.join('; ') || `${gt.size} photos`);
}

/** CDP heap use after a full GC (bytes), with the DOM counters and performance.memory. */
async function heapAfterGc(cdp, page) {
  await cdp.send('HeapProfiler.collectGarbage');
  await cdp.send('HeapProfiler.collectGarbage');
  const { usedSize } = await cdp.send('Runtime.getHeapUsage');
  const dom = await cdp.send('Memory.getDOMCounters').catch(() => ({}));
  const perf = await page.evaluate(() => (performance.memory ? performance.memory.usedJSHeapSize : null));
  return { used: usedSize, perf, nodes: dom.nodes, listeners: dom.jsEventListeners };
}

async function flightE2E(browser, origin) {
  const { context, page, rec } = await openPage(browser, origin);
  try {
    await flightSteps(page, context, rec, origin);
  } catch (e) {
    check('the flight test ran to the end', false, String(e.message || e).split('\n')[0]);
    console.log(`console (last 30):\n    ${rec.console.slice(-30).join('\n    ')}`);
    try {
      fs.mkdirSync(OUT, { recursive: true });
      await page.screenshot({ path: path.join(OUT, `flight-failure${args.mock ? '-mock' : ''}.png`) });
    } catch {
      /* the page may be gone */
    }
    await context.close();
  }
}

/** Waits until `n` jobs have finished (the Flight card's data-final). */
async function waitFinal(page, n) {
  await page.waitForFunction((k) => Number(document.getElementById('flight').dataset.final) >= k && !window.__skyloc.current && !window.__skyloc.queue.length, n, { timeout: TIMEOUT_MS, polling: 200 });
}

/** Clicks a Flight export button and returns the downloaded text and file name. */
async function flightDownload(page, format) {
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 10000 }), page.click(`#flight-actions button[data-format="${format}"]`)]);
  return { name: dl.suggestedFilename(), text: fs.readFileSync(await dl.path(), 'utf8') };
}

/** Drops the page's copies of the Brighton photos (window.__flight, the first `n`, reversed). */
async function dropBrighton(page, n) {
  await page.evaluate((k) => {
    const dt = new DataTransfer();
    for (const f of window.__flight.slice(0, k).reverse()) dt.items.add(f);
    document.getElementById('drop').dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
  }, n);
}

async function flightSteps(page, context, rec, origin) {
  const gt = groundTruthRows();
  const names = [...gt.keys()].sort();
  // The photos reach the page from disk through a same-origin test route (nothing is copied).
  await page.route('**/__e2e/photos/*', (route) => route.fulfill({ path: path.join(BRIGHTON, 'images', path.basename(new URL(route.request().url()).pathname)), contentType: 'image/jpeg' }));
  await page.goto(`${origin}/?${args.mock ? 'mock=1&mockscale=0.05' : ''}`, { waitUntil: 'load' });
  const ready = await waitReady(page);
  if (!check('flight: the page gets ready', ready.worker === 'ready', ready.text)) return finish(page, context, rec);
  await page.evaluate(async (list) => {
    window.__flight = await Promise.all(list.map(async (n) => new File([await (await fetch(`__e2e/photos/${n}`)).blob()], n, { type: 'image/jpeg' })));
  }, names);

  // 1. the 12 photos dropped at once (in reverse name order): a row each, run one after another
  const t0 = Date.now();
  await dropBrighton(page, names.length);
  await waitFinal(page, names.length);
  const table = await page.evaluate(() => ({
    rows: [...document.querySelectorAll('#flight-rows tr')].map((tr) => ({ id: Number(tr.dataset.job), status: tr.dataset.status, cells: [...tr.children].map((c) => c.textContent), time: tr.querySelector('time')?.getAttribute('datetime'), title: tr.querySelector('.reason-cell')?.title || '' })),
    summary: document.getElementById('flight-summary').textContent,
    hidden: document.getElementById('flight').hidden,
    localized: Number(document.getElementById('flight').dataset.localized),
    reports: window.__skyloc.jobs.map((j) => (j.report ? Object.keys(j.report) : null)),
    track: document.querySelectorAll('path.flight-track').length,
    gnss: document.querySelectorAll('path.flight-gnss').length,
    markers: document.querySelectorAll('path.flight-fix').length,
    ellipses: document.querySelectorAll('path.flight-ellipse').length,
  }));
  const final = ['localized', 'not_localized', 'error'];
  const nLoc = table.rows.filter((r) => r.status === 'localized').length;
  note('flight batch', `${names.length} photos in ${((Date.now() - t0) / 1000).toFixed(1)} s; ${table.summary}`);
  check('flight: the table has a row per photo, each with a final status, in name order', !table.hidden && table.rows.length === names.length && table.rows.every((r) => final.includes(r.status)) && table.rows.map((r) => r.cells[0]).join() === names.join(), table.rows.map((r) => `${r.cells[0]} ${r.status}`).join(', '));
  check('flight: the capture time column shows EXIF DateTimeOriginal', table.rows.every((r) => r.time === isoOfExif(gt.get(r.cells[0]).datetime_original) && r.cells[1] === r.time.slice(11)), table.rows.map((r) => r.time).slice(0, 3).join(', '));
  check('flight: the counts line says how many were localized', table.summary.startsWith(`${nLoc} of ${names.length} localized`) && table.localized === nLoc && (!args.mock || (nLoc > 0 && nLoc < names.length)), table.summary);
  check('flight: batch jobs keep a summary of their report (no global top-50, views)', table.reports.every((k) => !k || (k.includes('summary') && !k.includes('global_top50') && !k.includes('views'))), `${table.reports.filter(Boolean).length} reports`);
  const failedRows = table.rows.filter((r) => r.status === 'not_localized' || r.status === 'error');
  check('flight: a failed row keeps the engine\'s reason; its tooltip adds what failed and what to try', failedRows.every((r) => r.cells[4] && r.title.startsWith(r.cells[4]) && /\n\nWhat failed: .+/.test(r.title)) && (!args.mock || failedRows.length > 0), failedRows.map((r) => `${r.cells[0]}: ${JSON.stringify(r.title.slice(r.cells[4].length, r.cells[4].length + 90))}…`).join('; ') || 'no failed rows');
  check('flight: the map draws the track, a marker and a 95 % ellipse per fix, and the GNSS track', (nLoc < 2 || table.track === 1) && table.markers === nLoc && table.ellipses === nLoc && table.gnss === 1, `track ${table.track}, markers ${table.markers}, ellipses ${table.ellipses}, GNSS track ${table.gnss}`);

  fs.mkdirSync(OUT, { recursive: true });
  await page.screenshot({ path: path.join(OUT, `flight-batch${args.mock ? '-mock' : ''}.png`) });
  await page.locator('#flight').screenshot({ path: path.join(OUT, `flight-table${args.mock ? '-mock' : ''}.png`) });

  // 2. a row shows its result
  const pickRow = table.rows[2];
  await page.click(`#flight-rows tr[data-job="${pickRow.id}"] th button`);
  const shown = await page.evaluate(() => ({ job: document.getElementById('fix').dataset.job, current: document.querySelector('#flight-rows tr[aria-current="true"]')?.dataset.job, title: document.querySelector('#result-body h2')?.textContent }));
  check('flight: choosing a row shows that photo\'s result', shown.job === String(pickRow.id) && shown.current === String(pickRow.id) && shown.title === pickRow.cells[0], `${pickRow.cells[0]} → #fix job ${shown.job}`);

  // 3. the exports
  const csv = await flightDownload(page, 'csv');
  const rows = parseCsv(csv.text);
  const head = rows[0] ? rows[0].join(',') : '';
  const body = rows.slice(1);
  const problems = [];
  const fixesCsv = [];
  for (const r of body) {
    const c = Object.fromEntries(CSV_HEADER.split(',').map((h, i) => [h, r[i]]));
    const g = gt.get(c.photo);
    if (r.length !== 14) problems.push(`${c.photo}: ${r.length} fields`);
    if (!g) {
      problems.push(`unknown photo ${c.photo}`);
      continue;
    }
    if (!final.includes(c.status)) problems.push(`${c.photo}: status ${c.status}`);
    if (c.captured !== isoOfExif(g.datetime_original)) problems.push(`${c.photo}: captured ${c.captured}`);
    if (Math.abs(Number(c.gnss_latitude_deg) - Number(g.latitude)) > 1e-6 || Math.abs(Number(c.gnss_longitude_deg) - Number(g.longitude)) > 1e-6) problems.push(`${c.photo}: GNSS ${c.gnss_latitude_deg}, ${c.gnss_longitude_deg}`);
    if (c.status === 'localized') {
      const fmtOk = /^-?\d+\.\d{8}$/.test(c.latitude_deg) && /^-?\d+\.\d{8}$/.test(c.longitude_deg) && /^-?\d+\.\d{3}$/.test(c.height_m) && /^-?\d+\.\d{2}$/.test(c.heading_deg) && /^\d+\.\d{3}$/.test(c.sigma_east_m) && /^\d+\.\d{3}$/.test(c.sigma_north_m) && /^\d+$/.test(c.inliers) && /^\d+\.\d{3}$/.test(c.error_to_gnss_m);
      if (!fmtOk) problems.push(`${c.photo}: number formats ${r.slice(3, 13).join(',')}`);
      const d = haversineM({ lat: Number(c.latitude_deg), lon: Number(c.longitude_deg) }, { lat: Number(c.gnss_latitude_deg), lon: Number(c.gnss_longitude_deg) });
      // The engine measures on the ellipsoid, the test by haversine: 0.5 % apart at most.
      if (Math.abs(d - Number(c.error_to_gnss_m)) > Math.max(0.01, 0.005 * d)) problems.push(`${c.photo}: error_to_gnss_m ${c.error_to_gnss_m} but the distance is ${d.toFixed(3)}`);
      fixesCsv.push(c);
    } else if (c.latitude_deg || c.longitude_deg || !c.reason) problems.push(`${c.photo}: ${c.status} with a position or without a reason`);
  }
  const order = body.map((r) => r[1]);
  check('CSV export: exact header, a row per photo in capture-time order, numbers parse', head === CSV_HEADER && body.length === names.length && order.join() === [...order].sort().join() && fixesCsv.length === nLoc && problems.length === 0 && csv.text.endsWith('\n'), `${csv.name}: ${body.length} rows, ${fixesCsv.length} localized${problems.length ? `; ${problems.slice(0, 4).join('; ')}` : ''}`);
  const medCsv = median(fixesCsv.map((c) => Number(c.error_to_gnss_m)));
  if (medCsv !== null) check('flight: the counts line gives the median error to GNSS', table.summary.includes(`median error to GNSS ${medCsv.toFixed(1)} m`), `CSV median ${medCsv.toFixed(2)} m; "${table.summary}"`);

  const gj = await flightDownload(page, 'geojson');
  let gjOk = false;
  let gjDetail = gj.name;
  try {
    const j = JSON.parse(gj.text);
    const pts = j.features.filter((f) => f.geometry && f.geometry.type === 'Point');
    const line = j.features.find((f) => f.geometry && f.geometry.type === 'LineString');
    const same = pts.every((f, i) => f.properties.photo === fixesCsv[i].photo && Math.abs(f.geometry.coordinates[0] - Number(fixesCsv[i].longitude_deg)) < 1e-8 && Math.abs(f.geometry.coordinates[1] - Number(fixesCsv[i].latitude_deg)) < 1e-8);
    gjOk = j.type === 'FeatureCollection' && pts.length === nLoc && same && (nLoc < 2 || (line && line.geometry.coordinates.length === nLoc)) && j.features.filter((f) => !f.geometry).length === names.length - nLoc;
    gjDetail += `: ${j.features.length} features, ${pts.length} points ([lon, lat], the CSV's positions), track of ${line ? line.geometry.coordinates.length : 0}`;
  } catch (e) {
    gjDetail += `: ${e.message}`;
  }
  check('GeoJSON export: a FeatureCollection of the fixes and the track', gjOk, gjDetail);

  const kml = await flightDownload(page, 'kml');
  const gpx = await flightDownload(page, 'gpx');
  const oddKml = (await import('../../www/src/flight-export.js')).toKml([{ photo: `<odd & "name">'s.jpg`, status: 'localized', lat: 1, lon: 2, captured: null }]);
  const xml = await page.evaluate(({ kmlText, gpxText, oddText, KML, GPX }) => {
    const parse = (t) => {
      const d = new DOMParser().parseFromString(t, 'application/xml');
      return d.getElementsByTagName('parsererror').length ? null : d;
    };
    const k = parse(kmlText);
    const g = parse(gpxText);
    const o = parse(oddText);
    return {
      kml: k && {
        root: k.documentElement.namespaceURI,
        points: [...k.getElementsByTagNameNS(KML, 'Placemark')].filter((p) => p.getElementsByTagNameNS(KML, 'Point').length).map((p) => p.getElementsByTagNameNS(KML, 'name')[0].textContent),
        line: [...k.getElementsByTagNameNS(KML, 'LineString')].map((l) => l.getElementsByTagNameNS(KML, 'coordinates')[0].textContent.trim().split(/\s+/).length),
      },
      gpx: g && {
        root: g.documentElement.namespaceURI + ' ' + g.documentElement.getAttribute('version'),
        trkpts: g.getElementsByTagNameNS(GPX, 'trkpt').length,
        wpts: [...g.getElementsByTagNameNS(GPX, 'wpt')].map((w) => w.getElementsByTagNameNS(GPX, 'name')[0].textContent),
        times: g.getElementsByTagNameNS(GPX, 'time').length,
        latlon: [...g.getElementsByTagNameNS(GPX, 'trkpt')].every((p) => Number.isFinite(Number(p.getAttribute('lat'))) && Number.isFinite(Number(p.getAttribute('lon')))),
      },
      odd: o && o.getElementsByTagNameNS(KML, 'name')[1]?.textContent,
    };
  }, { kmlText: kml.text, gpxText: gpx.text, oddText: oddKml, KML: KML_NS, GPX: GPX_NS });
  const names95 = fixesCsv.map((c) => c.photo).join();
  check('KML export: parses as XML, a Placemark per fix and the track', xml.kml && xml.kml.root === KML_NS && xml.kml.points.join() === names95 && (nLoc < 2 || xml.kml.line[0] === nLoc), xml.kml ? `${kml.name}: ${xml.kml.points.length} fix placemarks, track of ${xml.kml.line[0] || 0}` : 'XML parse error');
  check('GPX export: parses as XML (GPX 1.1), a trkpt and a wpt per fix, no zone-less <time>', xml.gpx && xml.gpx.root === `${GPX_NS} 1.1` && xml.gpx.trkpts === nLoc && xml.gpx.wpts.join() === names95 && xml.gpx.times === 0 && xml.gpx.latlon, xml.gpx ? `${gpx.name}: ${xml.gpx.trkpts} trkpts, ${xml.gpx.wpts.length} wpts` : 'XML parse error');
  check('KML: an odd photo name survives XML escaping', xml.odd === `<odd & "name">'s.jpg`, String(xml.odd));

  // 4. a folder chosen with the folder picker: its JPEG/PNG photos, recursively, in path order
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'skyloc-flight-'));
  const top = path.join(dir, 'flight');
  fs.mkdirSync(path.join(top, 'sub'), { recursive: true });
  // The file picker does not follow symbolic links: hard links where the data's file system
  // allows, else copies in the temporary folder (removed below; nothing enters the repository).
  const link = (from, to) => {
    try {
      fs.linkSync(from, to);
    } catch {
      fs.copyFileSync(from, to);
    }
  };
  link(path.join(BRIGHTON, 'images', names[1]), path.join(top, 'sub', names[1]));
  link(path.join(BRIGHTON, 'images', names[0]), path.join(top, names[0]));
  fs.writeFileSync(path.join(top, 'notes.txt'), 'not a photo\n');
  fs.writeFileSync(path.join(top, '._' + names[0]), 'AppleDouble\n');
  const before = await page.evaluate(() => window.__skyloc.jobs.length);
  await page.setInputFiles('#folder', top);
  if ((await page.evaluate(() => window.__skyloc.jobs.length)) > before) await waitFinal(page, before + 2);
  const fold = await page.evaluate((n) => ({ names: window.__skyloc.jobs.slice(n).map((j) => `${j.name} ${j.status}`), note: document.getElementById('intake-note').textContent }), before);
  fs.rmSync(dir, { recursive: true, force: true });
  check('flight: a chosen folder queues its photos (recursively, JPEG/PNG only, in path order)', fold.names.map((x) => x.split(' ')[0]).join() === `flight/${names[0]},flight/sub/${names[1]}` && fold.names.every((s) => final.some((f) => s.endsWith(f))) && /left out 1 file/.test(fold.note), `${fold.names.join(', ')}; "${fold.note}"`);

  // 5. memory (mock engine): 200 batch jobs, heap after 20 and after 200
  if (args.mock) {
    const cdp = await context.newCDPSession(page);
    let queued = 0;
    const queue = async (n) => {
      for (let left = n; left > 0; left -= names.length) await dropBrighton(page, Math.min(left, names.length));
      queued += n;
    };
    const base = await page.evaluate(() => window.__skyloc.jobs.length);
    const tm = Date.now();
    await queue(20);
    await waitFinal(page, base + queued);
    const h20 = await heapAfterGc(cdp, page);
    await queue(MEMORY_JOBS - 20);
    await waitFinal(page, base + queued);
    const h200 = await heapAfterGc(cdp, page);
    const mb = (b) => (b / 1048576).toFixed(2);
    const growth = h200.used - h20.used;
    note('memory', `JS heap after GC (CDP Runtime.getHeapUsage): ${mb(h20.used)} MiB after 20 batch jobs, ${mb(h200.used)} MiB after ${MEMORY_JOBS} (${(growth / 180 / 1024).toFixed(1)} KiB per job); performance.memory.usedJSHeapSize ${mb(h20.perf)} → ${mb(h200.perf)} MiB; DOM nodes ${h20.nodes} → ${h200.nodes}; ${((Date.now() - tm) / 1000).toFixed(1)} s for ${MEMORY_JOBS} jobs`);
    check(`flight: memory stays flat (heap growth from 20 to ${MEMORY_JOBS} jobs < ${mb(MAX_HEAP_GROWTH_BYTES)} MiB)`, growth < MAX_HEAP_GROWTH_BYTES, `${mb(growth)} MiB`);
    const rowsNow = await page.evaluate(() => document.querySelectorAll('#flight-rows tr').length);
    check(`flight: the table holds every photo (${base + queued})`, rowsNow === base + queued, `${rowsNow} rows`);
    const photos = await page.evaluate(() => ({ overlays: document.querySelectorAll('canvas.photo-overlay').length, canvases: document.querySelectorAll('canvas').length }));
    check(`flight: after ${MEMORY_JOBS} jobs only the shown result has its photo on the map`, photos.overlays <= 1, `${photos.overlays} photo overlay(s), ${photos.canvases} canvases in the page`);
    await page.click('#flight-clear');
    await page.waitForFunction(() => document.getElementById('flight').hidden, null, { timeout: 5000 }).catch(() => {});
    const hClear = await heapAfterGc(cdp, page);
    const cleared = await page.evaluate(() => ({ rows: document.querySelectorAll('#flight-rows tr').length, jobs: window.__skyloc.jobs.length, track: document.querySelectorAll('path.flight-fix').length }));
    check('flight: Clear empties the table, the list and the track', cleared.rows === 0 && cleared.jobs === 0 && cleared.track === 0, `${JSON.stringify(cleared)}; heap after GC ${mb(hClear.used)} MiB`);
  }
  const stall = await page.evaluate(() => window.__skyloc.maxStallMs);
  check('flight: the page never froze during the batches (longest stall < 2 s)', stall < 2000, `${stall.toFixed(0)} ms`);
  const csp = await page.evaluate(() => window.__csp);
  check('flight: no Content-Security-Policy violations', csp.length === 0, csp.join('; '));
  check('flight: no uncaught page errors', rec.pageErrors.length === 0, rec.pageErrors.join('; '));
  await page.screenshot({ path: path.join(OUT, `flight${args.mock ? '-mock' : ''}.png`) }).catch(() => {});
  await finish(page, context, rec);
}

// ---------- benchmark ----------
async function benchOrt(browser, origin, n) {
  const { context, page, rec } = await openPage(browser, origin);
  const size = Number(process.env.SKYLOC_BENCH_SIZE || 224);
  await page.goto(`${origin}/bench.html?auto=1&runs=${n}&size=${size}`);
  await page.waitForSelector('#bench-result[data-json]', { timeout: TIMEOUT_MS, state: 'attached' });
  const r = JSON.parse(await page.evaluate(() => document.getElementById('bench-result').dataset.json));
  r.when = new Date().toISOString();
  r.machine = { cpus: os.cpus().length, cpu: os.cpus()[0]?.model, loadavg: os.loadavg().map((x) => x.toFixed(2)) };
  r.off_origin_requests = rec.offOrigin;
  await context.close();
  console.log(`\ninference benchmark, ${r.size}² input, ${n} runs (median / min / load):`);
  for (const [k, v] of Object.entries(r.engines || {})) {
    if (v.median_ms) console.log(`  ${k}: ${fmtMs(v.median_ms)} / ${fmtMs(v.min_ms)} / ${fmtMs(v.load_ms)}`);
    else console.log(`  ${k}: ${v.missing || v.error}`);
  }
  if (r.ratio_tract_over_ort) console.log(`  tract / onnxruntime-web = ${r.ratio_tract_over_ort.toFixed(2)}`);
  if (r.max_abs_diff) console.log(`  max |tract − ort| per output: ${JSON.stringify(r.max_abs_diff)}`);
  const prof = r.engines?.tract?.profile;
  if (prof) {
    const total = prof.ops.reduce((a, o) => a + o.ms, 0);
    console.log(`  tract per operator (${prof.runs} profiled passes, ${fmtMs(total)} a pass with the clock reads):`);
    for (const o of prof.ops.slice(0, 12)) console.log(`    ${o.op.padEnd(28)} ${String(o.nodes).padStart(4)} nodes ${fmtMs(o.ms).padStart(9)} ${(100 * o.ms / total).toFixed(1).padStart(5)} %`);
  }
  if (r.error) console.log(`  error: ${r.error}`);
  fs.mkdirSync(OUT, { recursive: true });
  fs.writeFileSync(path.join(OUT, 'bench-ort-latest.json'), JSON.stringify(r, null, 2) + '\n');
  console.log(`  written: ${path.join(OUT, 'bench-ort-latest.json')}`);
  return r;
}

function fmtMs(x) {
  return Number.isFinite(x) ? `${x.toFixed(0)} ms` : '—';
}

// ---------- main ----------
async function main() {
  if (!fs.existsSync(path.join(args.dist, 'index.html'))) {
    console.error(`no built page in ${args.dist}: run \`npm run build\` first`);
    process.exit(1);
  }
  if (!fs.existsSync(path.join(BRIGHTON, 'ground_truth.csv'))) {
    console.error(`no Brighton data under ${DATA} (set SKYLOC_DATA)`);
    process.exit(1);
  }
  const { server, url } = await startServer({ root: args.dist, port: 0 });
  const origin = url.replace(/\/$/, '');
  console.log(`serving ${args.dist} at ${origin}; data ${DATA}; ${args.mock ? 'MOCK engine' : 'real WASM engine'}; require fix: ${REQUIRE_FIX}`);
  const browser = await launch();
  try {
    if (args.benchOrt) await benchOrt(browser, origin, args.benchOrt);
    else if (args.soak) await soak({ browser, origin, openPage, waitReady, check, note, brighton: BRIGHTON, timeoutMs: TIMEOUT_MS }, args.soak);
    else if (args.benchRetrieval) await benchRetrieval({ browser, origin, openPage, out: OUT }, args.benchRetrieval);
    else if (args.benchOpen) await benchOpen({ browser, origin, openPage, waitReady, waitFix, nextJobId, dropFiles, photo, out: OUT, timeoutMs: TIMEOUT_MS }, args.benchOpen);
    else if (args.benchBuild) await benchBuild({ browser, origin, openPage, waitReady, brighton: BRIGHTON, repo: REPO, out: OUT, timeoutMs: TIMEOUT_MS }, args.benchBuild);
    else if (args.bench || args.benchCold) {
      const h = { browser, origin, openPage, waitReady, waitFix, nextJobId, photo, benchOrt, startServer, brighton: BRIGHTON, dist: args.dist, repo: REPO, out: OUT };
      if (args.bench) await benchPage(h, args.bench);
      else await benchColdStart(h);
    }
    else {
      await unitChecks();
      const only = args.flightOnly || args.regionsOnly || args.hostileOnly || args.helpersOnly;
      const helpers = {
        browser, origin, openPage, waitReady, waitFix, nextJobId, dropFiles, photo, check, note, haversineM,
        gt: groundTruth(), brighton: BRIGHTON, maxFixErrorM: MAX_FIX_ERROR_M, timeoutMs: TIMEOUT_MS,
        cliBundle: args.cliBundle, cliFix: args.cliFix, hostileDir: args.hostile,
      };
      if (!only) await e2e(browser, origin);
      if (!args.mock && (!only || args.helpersOnly)) await helperChecks(helpers);
      if (!args.hostileOnly && (args.mock || args.flight || args.flightOnly)) await flightE2E(browser, origin);
      if (!args.mock && (!only || args.regionsOnly)) await regionChecks(helpers);
      if (!args.mock && args.hostile && (!only || args.hostileOnly)) await hostileChecks(helpers);
    }
  } finally {
    await browser.close();
    server.close();
  }
  if (!args.bench && !args.benchCold && !args.benchOrt && !args.benchBuild && !args.benchRetrieval && !args.benchOpen) {
    // --soak reports its checks as the e2e test does.
    const failed = results.filter((r) => !r.ok);
    console.log(`\n${results.length - failed.length}/${results.length} checks passed${failed.length ? `; FAILED: ${failed.map((f) => f.name).join('; ')}` : ''}`);
    process.exit(failed.length ? 1 : 0);
  }
}

main().catch((e) => {
  console.error(e);
  process.exit(1);
});
