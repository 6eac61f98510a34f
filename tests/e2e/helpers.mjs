// The helper workers (www/src/helper-pool.js) in the e2e test: a page with two helpers and a page
// with none give the very same fix for a photo with two views (DJI_0024), and the helpers took
// part (whatever the machine's core count).

/** The page's helper workers once `want` are ready (null after 120 s). */
async function helpersReady(page, want) {
  try {
    await page.waitForFunction((n) => (window.__skyloc.helpers?.ready || 0) >= n, want, { timeout: 120000 });
    return await page.evaluate(() => window.__skyloc.helpers);
  } catch {
    return null;
  }
}

async function locateOn(h, origin, query, name) {
  const { context, page } = await h.openPage(h.browser, origin);
  try {
    await page.goto(`${origin}/${query}`);
    const ready = await h.waitReady(page);
    if (ready.worker !== 'ready') return { error: ready.text };
    const want = /helpers=(\d+)/.exec(query);
    const helpers = want && Number(want[1]) > 0 ? await helpersReady(page, Number(want[1])) : null;
    const id = await h.nextJobId(page);
    await page.setInputFiles('#file', h.photo(name).path);
    const fx = await h.waitFix(page, id);
    return { fx, helpers, used: fx.helpers };
  } finally {
    await context.close();
  }
}

const fixOf = (r) => r && { status: r.status, lat: r.lat, lon: r.lon, inliers: r.inliers, height_m: r.height_m, top5: r.top5?.map((t) => t.tile_id) };

/** h: the e2e harness (browser, origin, openPage, waitReady, waitFix, nextJobId, photo, check). */
export async function helperChecks(h) {
  const name = 'DJI_0024.JPG';
  const alone = await locateOn(h, h.origin, '?helpers=0', name);
  const shared = await locateOn(h, h.origin, '?helpers=2', name);
  const a = fixOf(alone.fx?.report);
  const b = fixOf(shared.fx?.report);
  h.check(
    `${name}: two helper workers get ready and take part`,
    shared.helpers?.ready === 2 && shared.used?.ready === 2 && shared.used?.batches > 0 && alone.used?.batches === 0,
    `ready ${shared.helpers?.ready} after ${Math.round(shared.helpers?.ms)} ms; the run: ${JSON.stringify(shared.used)}; alone: ${JSON.stringify(alone.used)}`,
  );
  h.check(
    `${name}: the fix with two helper workers is the fix of the worker alone, bit for bit`,
    a && b && a.status === 'localized' && JSON.stringify(a) === JSON.stringify(b),
    JSON.stringify({ alone: a, shared: b, ms: [alone.fx?.wall_ms, shared.fx?.wall_ms].map(Math.round) }),
  );
}
