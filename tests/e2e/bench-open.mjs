// Benchmark: a large bundle opened in the page. For each `scale-N.skyb` in DIR (written by
// `SKYLOC_SCALE_KEEP=DIR cargo bench --bench scale`: synthetic tiles with the shipped model's
// identity, for timing only), in a fresh page with the built-in region off: the file is given to
// the Regions panel (copied into the Origin Private File System, then opened: its index read and
// checked), then DJI_0033 is dropped (it ends not localized: the tiles are synthetic). Reports the
// worker's open time, the copy + open wall time, and the worker's WebAssembly memory after the
// open and after the photo. Called by ./run.mjs (`--bench-open DIR`).
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

/** `h`: {browser, origin, openPage, waitReady, waitFix, nextJobId, dropFiles, photo, out, timeoutMs}. */
export async function benchOpen(h, dir) {
  const files = fs.readdirSync(dir).filter((f) => /^scale-\d+\.skyb$/.test(f)).sort((a, b) => Number(a.match(/\d+/)[0]) - Number(b.match(/\d+/)[0]));
  const rows = [];
  for (const f of files) {
    const { context, page } = await h.openPage(h.browser, h.origin);
    try {
      await page.goto(`${h.origin}/`, { waitUntil: 'load' });
      await h.waitReady(page);
      await page.uncheck('#region-default-active');
      await page.waitForFunction(() => window.__skyloc.tiles.size === 0, null, { timeout: h.timeoutMs });
      const t0 = Date.now();
      await page.setInputFiles('#region-file', path.join(dir, f));
      await page.waitForFunction(() => (window.__skyloc.storedRegions || []).length === 1 && window.__skyloc.tiles.size > 0, null, { timeout: h.timeoutMs * 4 });
      const wall = (Date.now() - t0) / 1000;
      const open = await page.evaluate(() => ({ ...window.__skyloc.lastRegionOpen, tiles: window.__skyloc.tiles.size }));
      const id = await h.nextJobId(page);
      await h.dropFiles(page, [h.photo('DJI_0033.JPG')]);
      const fx = await h.waitFix(page, id);
      const after = await page.evaluate(() => window.__skyloc.wasmBytes);
      const row = { file: f, bytes: fs.statSync(path.join(dir, f)).size, tiles: open.tiles, open_ms: open.open_ms, copy_and_open_s: wall, wasm_mib_open: open.wasm_bytes / 1048576, wasm_mib_after_photo: after / 1048576, photo_status: fx.status, photo_ms: fx.wall_ms };
      rows.push(row);
      console.log(`  ${f}: ${row.tiles} tiles, ${(row.bytes / 1048576).toFixed(0)} MiB; worker open ${row.open_ms.toFixed(0)} ms (copy into storage + open ${wall.toFixed(1)} s); WASM memory ${row.wasm_mib_open.toFixed(0)} MiB open, ${row.wasm_mib_after_photo.toFixed(0)} MiB after a photo (${fx.status}, ${Number(fx.wall_ms).toFixed(0)} ms)`);
    } finally {
      await context.close();
    }
  }
  const out = { when: new Date().toISOString(), machine: { cpus: os.cpus().length, cpu: os.cpus()[0]?.model, loadavg: os.loadavg().map((x) => x.toFixed(2)) }, rows };
  fs.mkdirSync(h.out, { recursive: true });
  fs.writeFileSync(path.join(h.out, 'bench-open-latest.json'), JSON.stringify(out, null, 2) + '\n');
  console.log(`  written: ${path.join(h.out, 'bench-open-latest.json')}`);
  return out;
}
