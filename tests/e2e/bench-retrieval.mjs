// Benchmark: the exact global top-50 in the page's WebAssembly (`bench_retrieval`, synthetic
// seeded unit descriptors) at 10³, 10⁴ and 10⁵ tiles, one and six query views, medians of N.
// Called by ./run.mjs (`--bench-retrieval N`); no bundle of that size is needed.
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { median } from './bench-common.mjs';

/** `h`: {browser, origin, openPage, out}. */
export async function benchRetrieval(h, n) {
  const { context, page } = await h.openPage(h.browser, h.origin);
  const rows = [];
  try {
    await page.goto(`${h.origin}/bench.html`, { waitUntil: 'load' });
    for (const tiles of [1000, 10000, 100000]) {
      for (const views of [1, 6]) {
        const r = await page.evaluate(async ([t, v, runs]) => {
          const mod = await import(new URL('pkg/skyloc.js', location.href).href);
          await mod.default({ module_or_path: new URL('pkg/skyloc_bg.wasm', location.href).href });
          return mod.bench_retrieval(t, 256, v, runs + 1);
        }, [tiles, views, n]);
        const times = [...r.run_ms].slice(1); // the first run warms the memory up
        rows.push({ tiles, views, median_ms: median(times), runs_ms: times });
        console.log(`  ${tiles} tiles × 256, ${views} view(s): median ${median(times).toFixed(1)} ms (${times.map((x) => x.toFixed(1)).join(', ')})`);
      }
    }
  } finally {
    await context.close();
  }
  const out = { when: new Date().toISOString(), machine: { cpus: os.cpus().length, cpu: os.cpus()[0]?.model, loadavg: os.loadavg().map((x) => x.toFixed(2)) }, rows };
  fs.mkdirSync(h.out, { recursive: true });
  fs.writeFileSync(path.join(h.out, 'bench-retrieval-latest.json'), JSON.stringify(out, null, 2) + '\n');
  console.log(`  written: ${path.join(h.out, 'bench-retrieval-latest.json')}`);
}
