// A long day in the page with the real engine (called by ./run.mjs `--soak N`): N photos (the 12
// Brighton photos, again and again, queued 12 at a time) localized one after another. Written
// before the run, it passes when: no photo ends in an error and the worker never restarts; every
// photo gets the same fix each time it comes back (the engine is deterministic); the WebAssembly
// memory grows by at most 64 MiB and the page's JS heap (after GC) by at most 20 MiB from the end
// of the first round to the end.
import path from 'node:path';

const MAX_WASM_GROWTH_MIB = 64;
const MAX_HEAP_GROWTH_MIB = 20;

/** `h`: {browser, origin, openPage, waitReady, check, note, brighton, timeoutMs}. */
export async function soak(h, n) {
  const { context, page } = await h.openPage(h.browser, h.origin);
  const names = ['DJI_0018', 'DJI_0019', 'DJI_0021', 'DJI_0022', 'DJI_0024', 'DJI_0025', 'DJI_0027', 'DJI_0028', 'DJI_0030', 'DJI_0031', 'DJI_0033', 'DJI_0034'];
  const files = names.map((x) => path.join(h.brighton, 'images', `${x}.JPG`));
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
    for (let done = 0; done < n; done += files.length) {
      const batch = files.slice(0, Math.min(files.length, n - done));
      await page.setInputFiles('#file', batch);
      await page.waitForFunction(
        (want) => window.__skyloc.jobs.filter((j) => ['localized', 'not_localized', 'error', 'cancelled'].includes(j.status)).length >= want,
        done + batch.length,
        { timeout: h.timeoutMs * 4 },
      );
      marks.push({ photos: done + batch.length, wasm: (await page.evaluate(() => window.__skyloc.wasmBytes)) / 1048576, heap: await heapMib() });
      h.note('soak', `${done + batch.length} photos, ${((Date.now() - t0) / 1000).toFixed(0)} s; WASM memory ${marks.at(-1).wasm.toFixed(1)} MiB, page heap ${marks.at(-1).heap.toFixed(1)} MiB`);
    }
    const jobs = await page.evaluate(() => window.__skyloc.jobs.map((j) => ({ name: j.name, status: j.status, lat: j.report?.lat ?? null, lon: j.report?.lon ?? null, error: j.error || null })));
    const respawns = await page.evaluate(() => window.__skyloc.respawns);
    const errors = jobs.filter((j) => j.status === 'error' || j.status === 'cancelled');
    h.check(`soak: ${jobs.length} photos, none failed, the engine never restarted`, jobs.length === n && !errors.length && respawns === 0, `${errors.length} errors${errors[0] ? ` (${errors[0].error})` : ''}, ${respawns} restarts`);
    const byName = new Map();
    let differs = 0;
    for (const j of jobs) {
      const key = `${j.status} ${j.lat} ${j.lon}`;
      if (byName.has(j.name) && byName.get(j.name) !== key) differs++;
      if (!byName.has(j.name)) byName.set(j.name, key);
    }
    h.check('soak: every photo gets the same fix each time', differs === 0, `${differs} differing of ${jobs.length}`);
    const first = marks[0];
    const last = marks.at(-1);
    h.check(`soak: WebAssembly memory grows ≤ ${MAX_WASM_GROWTH_MIB} MiB after the first round`, last.wasm - first.wasm <= MAX_WASM_GROWTH_MIB, `${first.wasm.toFixed(1)} → ${last.wasm.toFixed(1)} MiB`);
    h.check(`soak: page heap grows ≤ ${MAX_HEAP_GROWTH_MIB} MiB after the first round`, last.heap - first.heap <= MAX_HEAP_GROWTH_MIB, `${first.heap.toFixed(1)} → ${last.heap.toFixed(1)} MiB`);
  } finally {
    await context.close();
  }
}
