// Benchmark: building a region in the page against `skyloc bundle` natively, same imagery (the
// Brighton GeoTIFF alone), same sides (auto without photos: 40, 100 and 250 m, 30 tiles), in one
// run, alternating page and native. Called by ./run.mjs (`--bench-build N`).
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { median, nativeBin } from './bench-common.mjs';


/** `h`: {browser, origin, openPage, waitReady, brighton, repo, out, timeoutMs}. */
export async function benchBuild(h, n) {
  const bin = nativeBin(h.repo);
  const tif = path.join(h.brighton, 'reference', 'orthophoto.tif');
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'skyloc-bench-build-'));
  fs.symlinkSync(tif, path.join(dir, 'orthophoto.tif'));
  const page = [];
  const native = [];
  try {
    for (let i = 0; i < n; i++) {
      page.push(await pageBuild(h, tif));
      native.push(nativeBuild(h, bin, dir));
      console.log(`  run ${i + 1}: page ${page[i].seconds.toFixed(2)} s (${page[i].tiles} tiles), native ${native[i].seconds.toFixed(2)} s (${native[i].tiles} tiles)`);
    }
  } finally {
    fs.rmSync(dir, { recursive: true, force: true });
  }
  const out = {
    when: new Date().toISOString(),
    imagery: 'brighton-beach/reference/orthophoto.tif (212 × 212 px, 0.5 m), sides 40, 100, 250 m',
    scope: 'page: Build pressed → region built (model loaded in the build worker at plan time); native: the whole process, model load included',
    runs: n,
    native_binary: bin,
    machine: { cpus: os.cpus().length, cpu: os.cpus()[0]?.model, loadavg: os.loadavg().map((x) => x.toFixed(2)) },
    page_s: { median: median(page.map((r) => r.seconds)), runs: page.map((r) => r.seconds) },
    native_s: { median: median(native.map((r) => r.seconds)), runs: native.map((r) => r.seconds) },
    tiles: { page: page[0]?.tiles, native: native[0]?.tiles },
  };
  out.ratio_page_over_native = out.page_s.median / out.native_s.median;
  console.log(`\nregion build (medians of ${n}): page ${out.page_s.median.toFixed(2)} s, native ${out.native_s.median.toFixed(2)} s, page / native = ${out.ratio_page_over_native.toFixed(2)}`);
  fs.mkdirSync(h.out, { recursive: true });
  fs.writeFileSync(path.join(h.out, 'bench-build-latest.json'), JSON.stringify(out, null, 2) + '\n');
  console.log(`  written: ${path.join(h.out, 'bench-build-latest.json')}`);
}

/** One build in a fresh context (empty storage): seconds from Build to the stored region. */
async function pageBuild(h, tif) {
  const { context, page } = await h.openPage(h.browser, h.origin);
  try {
    await page.goto(`${h.origin}/`, { waitUntil: 'load' });
    await h.waitReady(page);
    await page.setInputFiles('#region-file', tif);
    await page.waitForSelector('#region-plan:not([hidden])', { timeout: h.timeoutMs });
    await page.click('#region-build');
    await page.waitForFunction(() => (window.__skyloc.storedRegions || []).length === 1, null, { timeout: h.timeoutMs });
    const b = await page.evaluate(() => window.__skyloc.lastBuild);
    return { seconds: b.seconds, tiles: b.tiles };
  } finally {
    await context.close();
  }
}

/** One `skyloc bundle` of the same file and sides, timed around the process. */
function nativeBuild(h, bin, dir) {
  const out = `${dir}-native.skyb`;
  const t0 = process.hrtime.bigint();
  const r = spawnSync(bin, ['bundle', dir, '--tile-side-m', '40,100,250', '--max-keypoints', '512', '--model', path.join(h.repo, 'models', 'skyloc.onnx'), '--out', out, '--json'], { encoding: 'utf8' });
  const seconds = Number(process.hrtime.bigint() - t0) / 1e9;
  fs.rmSync(out, { force: true });
  if (r.status !== 0) throw new Error(`skyloc bundle failed: ${r.stderr || r.stdout}`);
  return { seconds, tiles: JSON.parse(r.stdout).tiles };
}
