// The hostile-input table's photo and bundle cases in the page (called by ./run.mjs with
// --hostile DIR). DIR is what `SKYLOC_HOSTILE_EXPORT=DIR cargo test --test hostile` wrote: the
// Brighton-only bundle the native cases locate against, every photo and bundle case's input, and
// manifest.json with each case's expectation (tests/hostile/cases.json). The page opens that
// bundle as its only region, so a photo meets the same tiles as natively; each photo is dropped
// and each bundle opened in turn, and the worker must live through all of them with every
// earlier result still listed.
import fs from 'node:fs';
import path from 'node:path';

const MIME = { jpg: 'image/jpeg', jpeg: 'image/jpeg', png: 'image/png', gif: 'image/gif', bmp: 'image/bmp', webp: 'image/webp' };

/** Runs the checks; `h` as for regionChecks, plus `hostileDir`. */
export async function hostileChecks(h) {
  const manifest = JSON.parse(fs.readFileSync(path.join(h.hostileDir, 'manifest.json'), 'utf8'));
  const { context, page, rec } = await h.openPage(h.browser, h.origin);
  try {
    await steps(h, page, manifest);
  } catch (e) {
    h.check('hostile (page): the test ran to the end', false, String(e.message || e).split('\n')[0]);
    console.log(`console (last 20):\n    ${rec.console.slice(-20).join('\n    ')}`);
  }
  h.check('hostile (page): no request left the origin', rec.offOrigin.length === 0, rec.offOrigin.join(', ') || 'none');
  await context.close();
}

const stored = (page) => page.evaluate(() => window.__skyloc.storedRegions || []);
const regionNote = (page) => page.evaluate(() => ({ text: document.getElementById('region-note').textContent, kind: document.getElementById('region-note').dataset.kind }));
const respawns = (page) => page.evaluate(() => window.__skyloc.respawns);
const history = (page) => page.evaluate(() => document.querySelectorAll('#history li').length);

function fileOf(dir, rel) {
  const p = path.join(dir, rel);
  const ext = path.extname(p).slice(1).toLowerCase();
  return { name: path.basename(p), type: MIME[ext] || 'application/octet-stream', bytes: fs.readFileSync(p), path: p };
}

/** Whether a page result `fx` meets a case's expectation; `[ok, what happened]`. */
function judge(c, fx, h) {
  const e = c.expect;
  const msg = fx.message || '';
  if (e.exit !== undefined) {
    const kinds = [].concat(e.error_kind || []);
    const kind = msg.split(':')[0];
    const ok = fx.status === 'error' && (kinds.length === 0 || kinds.includes(kind)) && (!e.contains || msg.toLowerCase().includes(e.contains.toLowerCase()));
    return [ok, `${fx.status}: ${msg.slice(0, 110)}`];
  }
  const r = fx.report;
  if (fx.status === 'not_localized') {
    const ok = e.status === 'not_localized' || e.honest !== undefined;
    return [ok, `not_localized: ${(r && r.reason) || ''}`.slice(0, 120)];
  }
  if (fx.status !== 'localized' || !r) return [false, `${fx.status}: ${msg.slice(0, 110)}`];
  if (e.status === 'not_localized') return [false, `localized at ${r.lat}, ${r.lon} (expected not_localized)`];
  const limit = e.honest ?? e.localized_within;
  const d = c.gnss ? h.haversineM({ lat: r.lat, lon: r.lon }, c.gnss) : NaN;
  return [d <= limit, `localized ${d.toFixed(1)} m from the EXIF GNSS (limit ${limit} m)`];
}

async function steps(h, page, manifest) {
  await page.goto(`${h.origin}/`, { waitUntil: 'load' });
  const ready = await h.waitReady(page);
  if (!h.check('hostile (page): the page gets ready', ready.worker === 'ready', ready.text)) return;
  await page.uncheck('#region-default-active');
  await page.waitForFunction(() => window.__skyloc.tiles.size === 0, null, { timeout: h.timeoutMs });
  await page.setInputFiles('#region-file', path.join(h.hostileDir, manifest.bundle));
  await page.waitForFunction(() => (window.__skyloc.storedRegions || []).length === 1 && window.__skyloc.tiles.size > 0, null, { timeout: h.timeoutMs });
  const good = (await stored(page))[0];
  const r0 = await respawns(page);
  let jobs = 0;

  for (const c of manifest.cases.filter((x) => x.kind === 'photo')) {
    const id = await h.nextJobId(page);
    await h.dropFiles(page, [fileOf(h.hostileDir, c.file)]);
    const fx = await h.waitFix(page, id);
    jobs += 1;
    const [ok, got] = judge(c, fx, h);
    h.check(`hostile (page): ${c.id} — ${c.what}`, ok, got);
  }
  const r1 = await respawns(page);
  h.check('hostile (page): the worker lived through every photo case, and every result is listed', r1 === r0 && (await history(page)) === jobs, `restarts ${r1 - r0}; ${await history(page)} entries for ${jobs} photos`);

  // Bundles: the good region off, each bad one opened alone. It is refused with a message, or
  // (a block damaged past an intact index) opened, and then the photo's run names the damage.
  await page.uncheck(`#region-on-${good.id}`);
  await page.waitForFunction(() => window.__skyloc.tiles.size === 0, null, { timeout: h.timeoutMs });
  for (const c of manifest.cases.filter((x) => x.kind === 'bundle')) {
    await page.evaluate(() => {
      document.getElementById('region-note').dataset.kind = '';
    });
    const before = (await stored(page)).length;
    const f = fileOf(h.hostileDir, c.file);
    await page.setInputFiles('#region-file', { name: f.name.replace(/\.[^.]*$/, '') + '.skyb', mimeType: 'application/octet-stream', buffer: f.bytes });
    await page.waitForFunction((n) => document.getElementById('region-note').dataset.kind === 'error' || ((window.__skyloc.storedRegions || []).length > n && window.__skyloc.tiles.size > 0), before, { timeout: h.timeoutMs });
    const n = await regionNote(page);
    const word = (c.expect.contains || '').toLowerCase();
    let ok;
    let got;
    const kinds = [].concat(c.expect.error_kind || []);
    const named = (text) => kinds.length === 0 || kinds.some((k) => text.includes(`${k}:`));
    if (n.kind === 'error') {
      ok = n.text.toLowerCase().includes(word) && named(n.text) && (await stored(page)).length === before;
      got = `refused: ${n.text.slice(0, 120)}`;
    } else {
      const bad = (await stored(page)).find((r) => r.id !== good.id);
      const id = await h.nextJobId(page);
      await h.dropFiles(page, [fileOf(path.dirname(c.photo), path.basename(c.photo))]);
      const fx = await h.waitFix(page, id);
      jobs += 1;
      const msg = fx.message || '';
      ok = fx.status === 'error' && msg.toLowerCase().includes(word) && named(msg);
      got = `opened; the photo's run: ${fx.status}: ${msg.slice(0, 110)}`;
      page.once('dialog', (d) => d.accept());
      await page.click(`li[data-id="${bad.id}"] button[aria-label^="Delete"]`);
      await page.waitForFunction((k) => (window.__skyloc.storedRegions || []).length === k, before, { timeout: h.timeoutMs });
    }
    h.check(`hostile (page): ${c.id} — ${c.what}`, ok, got);
  }

  // The stored region is intact: on again, a real photo localizes as before.
  await page.check(`#region-on-${good.id}`);
  await page.waitForFunction(() => window.__skyloc.tiles.size > 0, null, { timeout: h.timeoutMs });
  const control = manifest.cases.find((x) => x.id === 'photo-control-0021') || manifest.cases.find((x) => x.kind === 'bundle');
  const id = await h.nextJobId(page);
  const p = control.kind === 'photo' ? fileOf(h.hostileDir, control.file) : fileOf(path.dirname(control.photo), path.basename(control.photo));
  await h.dropFiles(page, [p]);
  const fx = await h.waitFix(page, id);
  jobs += 1;
  const gnss = control.kind === 'photo' ? control.gnss : control.photo_gnss;
  const d = fx.report && fx.status === 'localized' ? h.haversineM({ lat: fx.report.lat, lon: fx.report.lon }, gnss) : NaN;
  const r2 = await respawns(page);
  const left = await stored(page);
  h.check('hostile (page): after every bad bundle the stored region is intact and localizes again, the worker never restarted, every result listed', left.length === 1 && left[0].id === good.id && d <= 10 && r2 === r0 && (await history(page)) === jobs, `${left.map((r) => r.name).join(', ')}; ${p.name} ${fx.status} ${Number.isFinite(d) ? d.toFixed(1) + ' m' : ''}; restarts ${r2 - r0}; ${await history(page)} entries for ${jobs} jobs`);
}
