// End-to-end checks of the Regions panel with the real engine (called by ./run.mjs): a region
// built in the page from the Brighton GeoTIFF survives a reload and localizes a Brighton photo;
// a `.skyb` made by the CLI gives the CLI's fix; bad files and a full storage give messages and
// keep the stored regions. Each context of the browser has its own, empty, Origin Private File
// System, so the checks start from no stored region.
import fs from 'node:fs';
import path from 'node:path';

/** The page's fix and the CLI's for the same photo and bundle agree within this (metres). */
const MAX_NATIVE_GAP_M = 0.5;

/**
 * Runs the checks. `h`: {browser, origin, openPage, waitReady, waitFix, nextJobId, dropFiles,
 * photo, check, note, haversineM, gt, brighton, maxFixErrorM, timeoutMs, cliBundle, cliFix}.
 */
export async function regionChecks(h) {
  const { context, page, rec } = await h.openPage(h.browser, h.origin);
  try {
    await steps(h, page, rec);
  } catch (e) {
    h.check('the regions test ran to the end', false, String(e.message || e).split('\n')[0]);
    console.log(`console (last 20):\n    ${rec.console.slice(-20).join('\n    ')}`);
  }
  h.check('regions: no request left the origin', rec.offOrigin.length === 0, rec.offOrigin.join(', ') || 'none');
  await context.close();
  if (h.cliBundle) await withoutStorage(h);
}

/** A window without an Origin Private File System (as some private modes are): the panel says
 * regions last for the session, and an opened bundle still localizes. */
async function withoutStorage(h) {
  const { context, page } = await h.openPage(h.browser, h.origin);
  try {
    await page.addInitScript(() => {
      navigator.storage.getDirectory = () => Promise.reject(new DOMException('The operation is insecure.', 'SecurityError'));
    });
    await page.goto(`${h.origin}/`, { waitUntil: 'load' });
    await h.waitReady(page);
    const warn = await regionNote(page);
    await page.uncheck('#region-default-active');
    await page.setInputFiles('#region-file', h.cliBundle);
    await page.waitForFunction(() => (window.__skyloc.storedRegions || []).length === 1 && window.__skyloc.tiles.size > 0, null, { timeout: h.timeoutMs });
    const meta = await page.evaluate(() => document.querySelector('#region-list li:not([data-id="default"]) .region-meta').textContent);
    const p = h.photo('DJI_0033.JPG');
    const id = await h.nextJobId(page);
    await h.dropFiles(page, [p]);
    const fix = await h.waitFix(page, id);
    h.check('regions: without browser storage, an opened bundle works until the page is closed and the panel says so', /last until this page is closed/.test(warn) && /not stored/.test(meta) && fix.status === 'localized', `${warn} — ${meta} — ${fix.status}`);
  } catch (e) {
    h.check('regions: the no-storage check ran to the end', false, String(e.message || e).split('\n')[0]);
  } finally {
    await context.close();
  }
}

const stored = (page) => page.evaluate(() => window.__skyloc.storedRegions || []);
const regionNote = (page) => page.evaluate(() => document.getElementById('region-note').textContent);

async function waitActive(page, h, pred, arg) {
  await page.waitForFunction(pred, arg, { timeout: h.timeoutMs });
}

async function steps(h, page, rec) {
  await page.goto(`${h.origin}/`, { waitUntil: 'load' });
  const ready = await h.waitReady(page);
  if (!h.check('regions: the page starts with no stored region', ready.worker === 'ready' && (await stored(page)).length === 0, ready.text)) return;

  // The built-in region off: every fix below comes from the user's own regions.
  await page.uncheck('#region-default-active');
  await waitActive(page, h, () => window.__skyloc.tiles.size === 0);

  // 1. build from the GeoTIFF alone: plan (no photos yet: several sides), then build.
  const tif = path.join(h.brighton, 'reference', 'orthophoto.tif');
  await page.setInputFiles('#region-file', tif);
  await page.waitForSelector('#region-plan:not([hidden])', { timeout: h.timeoutMs });
  const plan = await page.evaluate(() => document.getElementById('region-plan-text').innerText);
  h.check('regions: the plan shows tiles, storage and build time before building', /Up to 30 tiles/.test(plan) && /MiB of storage/.test(plan) && /to build here/.test(plan), plan.replace(/\n/g, ' '));
  const t0 = Date.now();
  await page.click('#region-build');
  await page.waitForFunction(() => (window.__skyloc.storedRegions || []).length === 1 && window.__skyloc.tiles.size > 0, null, { timeout: h.timeoutMs });
  const build = await page.evaluate(() => window.__skyloc.lastBuild);
  h.note('regions: build in the page', `${build.tiles} tiles, ${(build.bytes / 1048576).toFixed(2)} MiB in ${build.seconds.toFixed(1)} s (${(build.tiles / build.seconds).toFixed(2)} tiles/s; wall ${((Date.now() - t0) / 1000).toFixed(1)} s)`);
  h.check('regions: the built region is stored with its tiles', build.tiles === 30, `${build.tiles} tiles`);

  // 2. reload: still there, active, and it localizes a photo within 10 m.
  await page.reload({ waitUntil: 'load' });
  await h.waitReady(page);
  const after = await stored(page);
  const tiles = await page.evaluate(() => window.__skyloc.tiles.size);
  const opfs = await page.evaluate(async () => {
    const out = [];
    const dir = await (await navigator.storage.getDirectory()).getDirectoryHandle('regions', { create: true });
    for await (const [name, hd] of dir.entries()) out.push(`${name}:${(await hd.getFile()).size}`);
    return out.join(', ');
  });
  if (!h.check('regions: the built region survives a reload, active', after.length === 1 && after[0].active && tiles === 30, `${after.length} stored, ${tiles} active tiles; storage: ${opfs}`)) {
    console.log(`console (last 10):\n    ${rec.console.slice(-10).join('\n    ')}`);
  }
  // A record cut short (a reload during its write): the region is kept, its record made again.
  await page.evaluate(async (rid) => {
    const dir = await (await navigator.storage.getDirectory()).getDirectoryHandle('regions');
    const w = await (await dir.getFileHandle(`${rid}.json`)).createWritable();
    await w.close();
  }, after[0].id);
  await page.reload({ waitUntil: 'load' });
  await h.waitReady(page);
  await page.waitForFunction(() => (window.__skyloc.storedRegions || []).some((r) => r.tiles === 30), null, { timeout: h.timeoutMs });
  const rec2 = await stored(page);
  h.check('regions: a region whose record was cut short is kept and its record rebuilt', rec2.length === 1 && rec2[0].id === after[0].id && rec2[0].tiles === 30 && rec2[0].active, rec2.map((r) => `${r.name}: ${r.tiles} tiles, active ${r.active}`).join('; '));
  const p = h.photo('DJI_0033.JPG');
  let id = await h.nextJobId(page);
  await h.dropFiles(page, [p]);
  const fix = await h.waitFix(page, id);
  const g = h.gt.get(p.name);
  const err = fix.report && Number.isFinite(fix.report.lat) ? h.haversineM({ lat: fix.report.lat, lon: fix.report.lon }, g) : NaN;
  h.check(`regions: ${p.name} is localized against the built region within ${h.maxFixErrorM} m`, fix.status === 'localized' && err <= h.maxFixErrorM, `${fix.status}, ${err.toFixed(2)} m`);

  // 2b. a folder with an aero-vloc map_metadata.txt and its images, cut at a side typed in the
  // plan (250 m: the plan is made again, then built): two regions active at once.
  await page.setInputFiles('#region-folder', path.join(path.dirname(h.brighton), 'aero-vloc-sample', 'map'));
  await page.waitForSelector('#region-plan:not([hidden])', { timeout: h.timeoutMs });
  await page.fill('#region-sides', '250');
  await page.click('#region-build');
  await page.waitForFunction(() => /tiles of 250 m/.test(document.getElementById('region-plan-text').innerText), null, { timeout: h.timeoutMs });
  const replanned = await page.evaluate(() => document.getElementById('region-plan-text').innerText);
  await page.click('#region-build');
  await page.waitForFunction(() => (window.__skyloc.storedRegions || []).length === 2, null, { timeout: h.timeoutMs });
  await page.waitForFunction(() => window.__skyloc.tiles.size > 30, null, { timeout: h.timeoutMs });
  const two = await page.evaluate(() => ({ tiles: window.__skyloc.tiles.size, regions: window.__skyloc.storedRegions.map((r) => `${r.name}:${r.tiles}:${r.active}`) }));
  const aero = (await stored(page)).find((r) => r.id !== after[0].id);
  h.check('regions: a map_metadata.txt folder builds at a typed side, and both regions are searched', /tiles of 250 m/.test(replanned) && aero && aero.active && two.tiles === 30 + aero.tiles, `${two.regions.join(', ')}; ${two.tiles} active tiles`);
  page.once('dialog', (d) => d.accept());
  await page.click(`li[data-id="${aero.id}"] button[aria-label^="Delete"]`);
  await page.waitForFunction(() => (window.__skyloc.storedRegions || []).length === 1 && window.__skyloc.tiles.size === 30, null, { timeout: h.timeoutMs });

  // 3. bad files: a message each, the stored region kept.
  const junk = { name: 'junk.skyb', mimeType: 'application/octet-stream', buffer: Buffer.from('not a bundle at all, just some bytes'.repeat(10)) };
  await page.setInputFiles('#region-file', junk);
  await page.waitForFunction(() => document.getElementById('region-note').dataset.kind === 'error', null, { timeout: h.timeoutMs });
  const junkNote = await regionNote(page);
  h.check('regions: a file that is not a bundle is refused with a message', /not a skyloc region bundle/.test(junkNote) && (await stored(page)).length === 1, junkNote);
  await page.evaluate(() => {
    document.getElementById('region-note').dataset.kind = '';
  });
  await page.setInputFiles('#region-file', { name: 'holiday.png', mimeType: 'image/png', buffer: fs.readFileSync(path.join(h.brighton, 'reference', 'orthophoto.png')) });
  await page.waitForFunction(() => document.getElementById('region-note').dataset.kind === 'error', null, { timeout: h.timeoutMs });
  const noGeo = await regionNote(page);
  h.check('regions: an image without a georeference is refused with what was looked for', /no georeferenced image found/.test(noGeo) && (await stored(page)).length === 1, noGeo);

  // 4. a full storage (Chromium's quota for this origin lowered by CDP; `estimate()` does not
  // show it, so the build starts and its first write is refused): a message, nothing lost.
  const cdp = await page.context().newCDPSession(page);
  const files = () => page.evaluate(async () => {
    const out = [];
    const dir = await (await navigator.storage.getDirectory()).getDirectoryHandle('regions');
    for await (const [name] of dir.entries()) out.push(name);
    return out.sort();
  });
  const before = await files();
  const usage = await page.evaluate(async () => (await navigator.storage.estimate()).usage);
  await cdp.send('Storage.overrideQuotaForOrigin', { origin: h.origin, quotaSize: usage + 4096 });
  await page.evaluate(() => {
    document.getElementById('region-note').dataset.kind = '';
  });
  await page.setInputFiles('#region-file', tif);
  await page.waitForSelector('#region-plan:not([hidden])', { timeout: h.timeoutMs });
  // A photo with its recorded altitude has run on this page: its footprint chose the side.
  const planFromPhoto = await page.evaluate(() => document.getElementById('region-plan-text').innerText);
  h.check('regions: after a photo, the tile side comes from its footprint (40 m for a 40 m flight)', /tiles of 40 m \(from 1 photo/.test(planFromPhoto) && /Up to 25 tiles/.test(planFromPhoto), planFromPhoto.replace(/\n/g, ' '));
  await page.click('#region-build');
  await page.waitForFunction(() => document.getElementById('region-note').dataset.kind === 'error', null, { timeout: h.timeoutMs });
  const fullNote = await regionNote(page);
  await page.waitForTimeout(500);
  const afterFull = await files();
  const fullOk = h.check('regions: a full storage stops a build with a message and loses nothing stored', /storage is full/.test(fullNote) && (await stored(page)).length === 1 && afterFull.join() === before.join(), `${fullNote} — files before ${before.join(', ')}, after ${afterFull.join(', ')}`);
  if (!fullOk) console.log(`console (last 10):\n    ${rec.console.slice(-10).join('\n    ')}`);
  await cdp.send('Storage.overrideQuotaForOrigin', { origin: h.origin });

  // 5. a bundle made by the CLI gives the CLI's fix (the built region switched off: one region).
  if (!h.cliBundle || !h.cliFix) {
    h.check('regions: a CLI bundle and its native fix were given (--cli-bundle, --cli-fix)', false);
    return;
  }
  await page.uncheck(`#region-on-${after[0].id}`);
  await waitActive(page, h, () => window.__skyloc.tiles.size === 0);
  await page.setInputFiles('#region-file', h.cliBundle);
  await page.waitForFunction(() => (window.__skyloc.storedRegions || []).length === 2 && window.__skyloc.tiles.size > 0, null, { timeout: h.timeoutMs });
  id = await h.nextJobId(page);
  await h.dropFiles(page, [p]);
  const web = await h.waitFix(page, id);
  const native = JSON.parse(fs.readFileSync(h.cliFix, 'utf8'));
  const gap = web.report && native.lat ? h.haversineM({ lat: web.report.lat, lon: web.report.lon }, { lat: native.lat, lon: native.lon }) : NaN;
  h.check('regions: a .skyb made by the CLI gives the CLI’s fix in the page', web.status === native.status && gap <= MAX_NATIVE_GAP_M, `page ${web.status}, native ${native.status}, ${gap.toFixed(3)} m apart`);

  // 5b. download it: the same bytes as the file opened; rename it: the name is kept.
  const cliId = (await stored(page)).find((r) => r.id !== after[0].id).id;
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 10000 }), page.click(`li[data-id="${cliId}"] button[aria-label^="Download"]`)]);
  const same = fs.readFileSync(await dl.path()).equals(fs.readFileSync(h.cliBundle));
  h.check('regions: Download gives the stored bundle, byte for byte', same && /\.skyb$/.test(dl.suggestedFilename()), dl.suggestedFilename());
  page.once('dialog', (d) => d.accept('Brighton from the CLI'));
  await page.click(`li[data-id="${cliId}"] button[aria-label^="Rename"]`);
  await page.waitForFunction((rid) => (window.__skyloc.storedRegions || []).some((r) => r.id === rid && r.name === 'Brighton from the CLI'), cliId, { timeout: h.timeoutMs });
  await page.reload({ waitUntil: 'load' });
  await h.waitReady(page);
  const renamed = (await stored(page)).find((r) => r.id === cliId);
  h.check('regions: a new name is kept across a reload', renamed && renamed.name === 'Brighton from the CLI', renamed ? renamed.name : 'gone');

  // 5c. a build cancelled half way: nothing stored, no file left behind.
  const beforeCancel = await files();
  await page.setInputFiles('#region-file', tif);
  await page.waitForSelector('#region-plan:not([hidden])', { timeout: h.timeoutMs });
  await page.click('#region-build');
  await page.waitForFunction(() => Number(document.getElementById('region-bar').value) >= 3, null, { timeout: h.timeoutMs });
  await page.click('#region-cancel');
  for (let k = 0; k < 40 && (await files()).join() !== beforeCancel.join(); k++) await page.waitForTimeout(250);
  const afterCancel = await files();
  h.check('regions: Cancel stops a build and leaves nothing behind', afterCancel.join() === beforeCancel.join() && (await stored(page)).length === 2, `files before ${beforeCancel.join(', ')}, after ${afterCancel.join(', ')}`);

  // 6. delete it: gone, also after a reload; the built region kept.
  page.once('dialog', (d) => d.accept());
  await page.click(`li[data-id="${cliId}"] button[aria-label^="Delete"]`);
  await page.waitForFunction(() => (window.__skyloc.storedRegions || []).length === 1, null, { timeout: h.timeoutMs });
  await page.reload({ waitUntil: 'load' });
  await h.waitReady(page);
  const left = await stored(page);
  h.check('regions: a deleted region stays deleted after a reload, the other kept', left.length === 1 && left[0].id === after[0].id, left.map((r) => r.name).join(', '));
}
