// A long day in the page with the real engine (called by ./run.mjs `--soak N`): N files dropped
// one batch after another — the 12 Brighton photos, again and again, and after each twelve one
// bad file in turn (a text file, a JPEG cut at 40 %, an empty file) — and, half way, a region
// built from the Brighton GeoTIFF, cancelled after a few tiles, built again to the end, then
// switched off (the photos keep meeting the built-in region). Written before the run, it passes
// when: every photo ends localized or not_localized and every bad file in an error, the worker
// never restarts; every photo gets the same fix each time it comes back (the engine is
// deterministic); every job is listed in the history; the cancelled build leaves nothing stored
// and the finished one is stored with the tiles it built, also after a reload at the end; the
// WebAssembly memory grows by at most 64 MiB and the page's JS heap (after GC) by at most 20 MiB
// from the end of the first batch to the end.
import fs from 'node:fs';
import path from 'node:path';

const MAX_WASM_GROWTH_MIB = 64;
const MAX_HEAP_GROWTH_MIB = 20;

/** The bad files, one after each twelve photos, in turn. */
function badFiles(brighton) {
  const jpeg = fs.readFileSync(path.join(brighton, 'images', 'DJI_0033.JPG'));
  return [
    { name: 'flight-notes.jpg', mimeType: 'image/jpeg', buffer: Buffer.from('Battery 2 swapped at 16:31.\n'.repeat(40)) },
    { name: 'DJI_cut.jpg', mimeType: 'image/jpeg', buffer: jpeg.subarray(0, Math.floor(jpeg.length * 0.4)) },
    { name: 'empty.jpg', mimeType: 'image/jpeg', buffer: Buffer.alloc(0) },
  ];
}

/** `h`: {browser, origin, openPage, waitReady, check, note, brighton, timeoutMs}. */
export async function soak(h, n) {
  const { context, page } = await h.openPage(h.browser, h.origin);
  const names = ['DJI_0018', 'DJI_0019', 'DJI_0021', 'DJI_0022', 'DJI_0024', 'DJI_0025', 'DJI_0027', 'DJI_0028', 'DJI_0030', 'DJI_0031', 'DJI_0033', 'DJI_0034'];
  const photos = names.map((x) => ({ name: `${x}.JPG`, mimeType: 'image/jpeg', buffer: fs.readFileSync(path.join(h.brighton, 'images', `${x}.JPG`)) }));
  const bad = badFiles(h.brighton);
  const cdp = await context.newCDPSession(page);
  const heapMib = async () => {
    await cdp.send('HeapProfiler.collectGarbage');
    return (await cdp.send('Runtime.getHeapUsage')).usedSize / 1048576;
  };
  const t0 = Date.now();
  try {
    await page.goto(`${h.origin}/`, { waitUntil: 'load' });
    await h.waitReady(page);
    const marks = [];
    let built = null;
    let badCount = 0;
    for (let done = 0; done < n;) {
      const batch = photos.slice(0, Math.min(photos.length, n - done));
      if (done + batch.length < n) batch.push(bad[badCount++ % bad.length]);
      await page.setInputFiles('#file', batch);
      done += batch.length;
      await page.waitForFunction((want) => window.__skyloc.jobs.filter((j) => j.status && ['localized', 'not_localized', 'error', 'cancelled'].includes(j.status)).length >= want, done, { timeout: h.timeoutMs * 4 });
      marks.push({ files: done, wasm: (await page.evaluate(() => window.__skyloc.wasmBytes)) / 1048576, heap: await heapMib() });
      h.note('soak', `${done} files, ${((Date.now() - t0) / 1000).toFixed(0)} s; WASM memory ${marks.at(-1).wasm.toFixed(1)} MiB, page heap ${marks.at(-1).heap.toFixed(1)} MiB`);
      if (!built && done >= n / 2) built = await buildCancelledThenWhole(h, page);
    }
    const jobs = await page.evaluate(() => window.__skyloc.jobs.map((j) => ({ name: j.name, status: j.status, lat: j.report?.lat ?? null, lon: j.report?.lon ?? null, error: j.error || null })));
    const respawns = await page.evaluate(() => window.__skyloc.respawns);
    const badNames = new Set(bad.map((b) => b.name));
    const photoJobs = jobs.filter((j) => !badNames.has(j.name));
    const badJobs = jobs.filter((j) => badNames.has(j.name));
    const failed = photoJobs.filter((j) => !['localized', 'not_localized'].includes(j.status));
    h.check(`soak: ${jobs.length} files (${photoJobs.length} photos, ${badJobs.length} bad files), every photo ended with a fix or an honest "not localized", every bad file in an error, the engine never restarted`, jobs.length === n && !failed.length && badJobs.length === badCount && badJobs.every((j) => j.status === 'error') && respawns === 0, `${failed.length} photos failed${failed[0] ? ` (${failed[0].name}: ${failed[0].status} ${failed[0].error})` : ''}; bad files: ${badJobs.map((j) => j.status).join(', ')}; ${respawns} restarts`);
    const byName = new Map();
    let differs = 0;
    for (const j of photoJobs) {
      const key = `${j.status} ${j.lat} ${j.lon}`;
      if (byName.has(j.name) && byName.get(j.name) !== key) differs++;
      if (!byName.has(j.name)) byName.set(j.name, key);
    }
    h.check('soak: every photo gets the same fix each time', differs === 0, `${differs} differing of ${photoJobs.length}`);
    const listed = await page.evaluate(() => document.querySelectorAll('#history li[data-job]').length);
    h.check('soak: every job is listed in the history', listed === jobs.length, `${listed} entries for ${jobs.length} jobs`);
    const first = marks[0];
    const last = marks.at(-1);
    h.check(`soak: WebAssembly memory grows ≤ ${MAX_WASM_GROWTH_MIB} MiB after the first batch`, last.wasm - first.wasm <= MAX_WASM_GROWTH_MIB, `${first.wasm.toFixed(1)} → ${last.wasm.toFixed(1)} MiB`);
    h.check(`soak: page heap grows ≤ ${MAX_HEAP_GROWTH_MIB} MiB after the first batch`, last.heap - first.heap <= MAX_HEAP_GROWTH_MIB, `${first.heap.toFixed(1)} → ${last.heap.toFixed(1)} MiB`);
    await page.reload({ waitUntil: 'load' });
    await h.waitReady(page);
    const kept = await page.evaluate(() => window.__skyloc.storedRegions || []);
    h.check('soak: after a reload the built region is still stored, with its tiles', built && kept.length === 1 && kept[0].id === built.id && kept[0].tiles === built.tiles, JSON.stringify(kept.map((r) => ({ name: r.name, tiles: r.tiles, active: r.active }))));
  } finally {
    await context.close();
  }
}

/** The built-in region off, a build of the Brighton GeoTIFF cancelled after 3 tiles (nothing
 * stored), then built whole (stored with every tile built), switched off, the built-in region on
 * again. */
async function buildCancelledThenWhole(h, page) {
  const stored = () => page.evaluate(() => window.__skyloc.storedRegions || []);
  const tif = path.join(h.brighton, 'reference', 'orthophoto.tif');
  await page.uncheck('#region-default-active');
  await page.waitForFunction(() => window.__skyloc.tiles.size === 0, null, { timeout: h.timeoutMs });
  await page.setInputFiles('#region-file', tif);
  await page.waitForSelector('#region-plan:not([hidden])', { timeout: h.timeoutMs });
  await page.click('#region-build');
  await page.waitForFunction(() => Number(document.getElementById('region-bar').value) >= 3, null, { timeout: h.timeoutMs });
  await page.click('#region-cancel');
  await page.waitForFunction(() => /cancelled/.test(document.getElementById('region-note').textContent), null, { timeout: h.timeoutMs });
  const afterCancel = (await stored()).length;
  await page.setInputFiles('#region-file', tif);
  await page.waitForSelector('#region-plan:not([hidden])', { timeout: h.timeoutMs });
  await page.click('#region-build');
  await page.waitForFunction(() => (window.__skyloc.storedRegions || []).length === 1 && window.__skyloc.tiles.size > 0, null, { timeout: h.timeoutMs * 2 });
  const region = (await stored())[0];
  const build = await page.evaluate(() => window.__skyloc.lastBuild);
  h.check('soak: a region build cancelled half way stores nothing; built again, it is stored whole', afterCancel === 0 && region.tiles > 0 && region.tiles === build.tiles, `${afterCancel} stored after the cancel; then ${region.name}, ${region.tiles} tiles stored of ${build.tiles} built`);
  await page.uncheck(`#region-on-${region.id}`);
  await page.check('#region-default-active');
  await page.waitForFunction((n) => window.__skyloc.tiles.size > n, region.tiles, { timeout: h.timeoutMs });
  return region;
}
