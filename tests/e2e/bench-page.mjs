// `npm run bench` (node tests/e2e/run.mjs --bench N): the page's speed in one run, on the built
// page (www/dist) and this machine. Prints one table and writes bench-wasm-latest.json:
//   - cold start: navigation → worker ready, median of 3 fresh browser contexts, with the worker's
//     own timings and the bytes the page fetched before it was ready (as sent: compressed), the
//     default bundle read by Range and, from a server without Range support, downloaded whole;
//   - end to end per photo, median of N after a warm-up: DJI_0033 (yaw tag right), DJI_0024 (its
//     yaw tag 180° off: both views) and DJI_0018 (ends "not localized"), in the worker (the
//     locate call) and in the page (file chosen → result shown), with the engine's stages; on a
//     page whose locate worker is alone (`?helpers=0`) and on the page as served (a helper worker
//     per further core), runs alternating between the two;
//   - every Brighton photo once on the page as served: the median localized photo against the
//     slowest one that ends not localized;
//   - one 224² network pass, tract in this WASM against onnxruntime-web, one thread each;
//   - the same photos with the native CLI (`skyloc locate`, the engine's total, model loading
//     excluded as in the page), on one thread and on every core.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { median, nativeBin } from './bench-common.mjs';

const PHOTOS = ['DJI_0033.JPG', 'DJI_0024.JPG', 'DJI_0018.JPG'];
const COLD_RUNS = 3;
const STAGES = ['decode', 'features', 'global', 'rerank', 'pnp', 'total'];

const ms = (x) => (Number.isFinite(x) ? `${Math.round(x)} ms` : '—');
const mb = (b) => `${(b / 1e6).toFixed(2)} MB`;

/** Bytes of the GET responses so far, as the server sent them (Content-Length). */
function bytesFetched(rec) {
  return rec.responses
    .filter((r) => r.request().method() === 'GET')
    .reduce((sum, r) => sum + Number(r.headers()['content-length'] || 0), 0);
}

async function coldStarts(h, origin = h.origin) {
  const runs = [];
  for (let i = 0; i < COLD_RUNS; i++) {
    const { context, page, rec } = await h.openPage(h.browser, origin);
    await page.goto(`${origin}/`);
    const r = await h.waitReady(page);
    if (r.worker !== 'ready') throw new Error(`engine failed: ${r.text}`);
    runs.push({ ms: r.info.cold_start_ms, bytes: bytesFetched(rec), timings: { ...r.info.timings, page_before_spawn: r.info.cold_start_ms - r.info.spawn_to_ready_ms } });
    await context.close();
  }
  const keys = Object.keys(runs[0].timings);
  return {
    median_ms: median(runs.map((r) => r.ms)),
    runs_ms: runs.map((r) => Math.round(r.ms)),
    bytes_before_ready: median(runs.map((r) => r.bytes)),
    worker_timings_ms: Object.fromEntries(keys.map((k) => [k, median(runs.map((r) => r.timings[k]))])),
  };
}

/** The page's helper workers once `want` are ready (or what is ready after 60 s): {ready, ms}. */
async function waitHelpers(page, want) {
  const t0 = Date.now();
  for (;;) {
    const got = await page.evaluate(() => window.__skyloc.helpers);
    if ((got && got.ready >= want) || Date.now() - t0 > 60000) return got || { ready: 0, ms: null };
    await new Promise((r) => setTimeout(r, 100));
  }
}

/** What must agree between the page and the CLI: status, position, inliers, views. */
function fixOf(report) {
  if (!report) return null;
  return { status: report.status, lat: report.lat, lon: report.lon, inliers: report.inliers, views: report.views?.length };
}

/** One drop of photo `p` on `page`, timed. */
async function photoRun(h, page, p) {
  const id = await h.nextJobId(page);
  await page.setInputFiles('#file', p.path);
  const fx = await h.waitFix(page, id);
  return { status: fx.status, wall_ms: fx.wall_ms, page_ms: fx.page_ms, timings: fx.report?.timings_ms || {}, fix: fixOf(fx.report) };
}

/** n timed drops of `name` (after one warm-up) on each of `pages`, alternating between them. */
async function photoRuns(h, pages, name, n) {
  const p = h.photo(name);
  const runs = pages.map(() => []);
  for (let i = 0; i <= n; i++) {
    for (const [k, page] of pages.entries()) {
      const r = await photoRun(h, page, p);
      if (i > 0) runs[k].push(r);
    }
  }
  return runs.map(summary);
}

function summary(runs) {
  return {
    statuses: [...new Set(runs.map((r) => r.status))],
    fix: runs[0]?.fix,
    wall_ms: median(runs.map((r) => r.wall_ms)),
    page_ms: median(runs.map((r) => r.page_ms)),
    stages_ms: Object.fromEntries(STAGES.map((s) => [s, median(runs.map((r) => r.timings[s]))])),
  };
}

/** `skyloc locate` of `name` n times on `threads` threads: median engine total and the fix. */
function nativeRuns(h, bin, name, n, threads) {
  const bundle = path.join(h.dist, 'bundle', 'default.skyb');
  const photo = path.join(h.brighton, 'images', name);
  const totals = [];
  let fix = null;
  for (let i = 0; i < n; i++) {
    const r = spawnSync(bin, ['locate', photo, '--bundle', bundle, '--threads', String(threads), '--json'], {
      cwd: h.repo,
      encoding: 'utf8',
      maxBuffer: 64 << 20,
    });
    if (r.status !== 0) throw new Error(`skyloc locate ${name}: ${r.stderr}`);
    const report = JSON.parse(r.stdout);
    totals.push(report.timings_ms?.total);
    fix = fixOf(report);
  }
  return { fix, total_ms: median(totals) };
}

/** Every Brighton photo once on `page`: the median localized photo and the slowest not localized. */
async function everyPhoto(h, page) {
  const names = fs.readdirSync(path.join(h.brighton, 'images')).filter((f) => /\.jpe?g$/i.test(f)).sort();
  const runs = [];
  for (const name of names) runs.push({ name, ...(await photoRun(h, page, h.photo(name))) });
  const localized = runs.filter((r) => r.status === 'localized').map((r) => r.page_ms);
  const refused = runs.filter((r) => r.status !== 'localized').sort((a, b) => b.page_ms - a.page_ms);
  const slowest = refused[0] ? { name: refused[0].name, page_ms: refused[0].page_ms } : null;
  const medianLocalized = localized.length ? median(localized) : null;
  return {
    photos: runs.map((r) => ({ name: r.name, status: r.status, page_ms: Math.round(r.page_ms) })),
    localized: localized.length,
    median_localized_ms: medianLocalized,
    slowest_not_localized: slowest,
    ratio: slowest && medianLocalized ? slowest.page_ms / medianLocalized : null,
  };
}

/** The same status, inliers and views, and a position within a centimetre (1e-7°). */
function sameFix(a, b) {
  if (!a || !b) return false;
  const near = (x, y) => (x == null && y == null) || Math.abs(x - y) < 1e-7;
  return a.status === b.status && a.inliers === b.inliers && a.views === b.views && near(a.lat, b.lat) && near(a.lon, b.lon);
}

function print(out) {
  const c = out.cold_start;
  console.log(`\npage benchmark, ${out.machine.cpu} × ${out.machine.cpus}, load ${out.machine.loadavg.join(' ')} (${out.when})`);
  console.log(`  cold start → ready: ${ms(c.median_ms)} (runs ${c.runs_ms.join(', ')} ms); fetched before ready: ${mb(c.bytes_before_ready)}`);
  const w = out.cold_start_whole_bundle;
  console.log(`  the same page downloading the bundle whole: ${ms(w.median_ms)}, ${mb(w.bytes_before_ready)} before ready`);
  console.log(`    worker: ${Object.entries(c.worker_timings_ms).map(([k, v]) => `${k} ${ms(v)}`).join(', ')}`);
  console.log(`  helper workers on the page as served: ${out.helpers.ready}, ready ${ms(out.helpers.ms)} after the engine`);
  const hdr = `${STAGES.slice(0, -1).join(' | ')} | native 1 thread | native ${out.machine.cpus} threads`;
  console.log(`  | photo | status | page, 1 worker | page, ${1 + out.helpers.ready} workers | ratio | worker | ${hdr} | WASM 1 worker / native 1 thread | same fix |`);
  for (const [name, p] of Object.entries(out.photos)) {
    const nat = out.native[name];
    const one = out.photos_one_worker[name];
    const ratio = one.stages_ms.total && nat.one.total_ms ? (one.stages_ms.total / nat.one.total_ms).toFixed(2) : '—';
    const speedup = p.page_ms && one.page_ms ? (one.page_ms / p.page_ms).toFixed(2) : '—';
    const fixes = [p.fix, one.fix, nat.one.fix, nat.all.fix];
    const same = fixes.every((f) => sameFix(f, p.fix)) ? 'yes' : `no: ${JSON.stringify(fixes)}`;
    console.log(
      `  | ${name} | ${p.statuses.join('/')} | ${ms(one.page_ms)} | ${ms(p.page_ms)} | ${speedup} | ${ms(p.wall_ms)} | ${STAGES.slice(0, -1).map((s) => ms(p.stages_ms[s])).join(' | ')} | ` +
        `${ms(nat.one.total_ms)} | ${ms(nat.all.total_ms)} | ${ratio} | ${same} |`,
    );
  }
  const b = out.brighton;
  const slow = b.slowest_not_localized;
  console.log(`  every Brighton photo once: ${b.localized} of ${b.photos.length} localized, median ${ms(b.median_localized_ms)}; slowest not localized: ${slow ? `${slow.name} ${ms(slow.page_ms)}, ${b.ratio.toFixed(2)} × the median` : 'none'}`);
  const o = out.inference;
  const e = o.engines || {};
  console.log(`  one ${o.size}² pass, 1 thread: tract ${ms(e.tract?.median_ms)}, onnxruntime-web ${ms(e.ort?.median_ms)}, tract / ort = ${o.ratio_tract_over_ort ? o.ratio_tract_over_ort.toFixed(2) : '—'}`);
}

/**
 * Cold starts with the default bundle read by `Range` (the page as served) and downloaded whole
 * (the same page from a server without Range support), alternating, in one run.
 */
export async function benchColdStart(h) {
  const { server, url } = await h.startServer({ root: h.dist, port: 0, ranges: false });
  try {
    const whole = url.replace(/\/$/, '');
    const out = { lazy: await coldStarts(h), whole: await coldStarts(h, whole) };
    const line = (k, c) => `  ${k}: ready ${ms(c.median_ms)} (runs ${c.runs_ms.join(', ')} ms), fetched before ready ${mb(c.bytes_before_ready)}`;
    console.log(`
cold start, default bundle read by Range against downloaded whole (medians of ${COLD_RUNS}):`);
    console.log(line('by Range', out.lazy));
    console.log(line('whole', out.whole));
    return out;
  } finally {
    server.close();
  }
}

/**
 * h: {browser, origin, openPage, waitReady, waitFix, nextJobId, photo, benchOrt, startServer,
 * brighton, dist, repo, out}. n: timed runs per photo.
 */
export async function benchPage(h, n) {
  const out = {
    when: new Date().toISOString(),
    engine: 'wasm',
    runs: n,
    machine: { cpus: os.cpus().length, cpu: os.cpus()[0]?.model, loadavg: os.loadavg().map((x) => x.toFixed(2)) },
  };
  const cold = await benchColdStart(h);
  out.cold_start = cold.lazy;
  out.cold_start_whole_bundle = cold.whole;
  const alone = await h.openPage(h.browser, h.origin);
  await alone.page.goto(`${h.origin}/?helpers=0`);
  await h.waitReady(alone.page);
  const { context, page } = await h.openPage(h.browser, h.origin);
  await page.goto(`${h.origin}/`);
  await h.waitReady(page);
  out.helpers = await waitHelpers(page, out.machine.cpus - 1);
  out.photos = {};
  out.photos_one_worker = {};
  for (const name of PHOTOS) {
    [out.photos[name], out.photos_one_worker[name]] = await photoRuns(h, [page, alone.page], name, n);
    process.stdout.write(`  ${name}: ${out.photos[name].statuses.join('/')}, ${ms(out.photos[name].wall_ms)} in the worker with its helpers, ${ms(out.photos_one_worker[name].wall_ms)} alone\n`);
  }
  out.brighton = await everyPhoto(h, page);
  out.max_main_thread_stall_ms = await page.evaluate(() => window.__skyloc.maxStallMs);
  await context.close();
  await alone.context.close();
  out.inference = await h.benchOrt(h.browser, h.origin, Math.max(n, 5));
  const bin = nativeBin(h.repo);
  out.native = {};
  for (const name of PHOTOS) {
    out.native[name] = { one: nativeRuns(h, bin, name, n, 1), all: nativeRuns(h, bin, name, n, out.machine.cpus) };
  }
  print(out);
  fs.mkdirSync(h.out, { recursive: true });
  const file = path.join(h.out, 'bench-wasm-latest.json');
  fs.writeFileSync(file, JSON.stringify(out, null, 2) + '\n');
  console.log(`  written: ${file}`);
  return out;
}
