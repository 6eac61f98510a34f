#!/usr/bin/env node
// Writes `FILE.br` (brotli) and `FILE.gz` (gzip -9) beside every asset of the built page that
// compresses (WebAssembly, JS, CSS, HTML, SVG, JSON, the ONNX model), so that the bundled server
// (scripts/web-serve.mjs) sends them with `Content-Encoding` to a browser that accepts it. Region
// bundles are left alone: they are read by byte ranges, and their tile images are JPEG already.
//   node scripts/precompress.mjs DIR
import fs from 'node:fs';
import path from 'node:path';
import zlib from 'node:zlib';

const EXT = /\.(wasm|js|mjs|css|html|svg|json|onnx)$/i;
/** Smaller files are sent as they are (the headers would cost more than the bytes saved). */
const MIN_BYTES = 1024;

function* files(dir) {
  for (const e of fs.readdirSync(dir, { withFileTypes: true })) {
    const p = path.join(dir, e.name);
    if (e.isDirectory()) yield* files(p);
    else if (e.isFile() && EXT.test(e.name)) yield p;
  }
}

const root = process.argv[2];
if (!root || !fs.existsSync(root)) {
  console.error('usage: node scripts/precompress.mjs DIR');
  process.exit(2);
}
let raw = 0;
let br = 0;
for (const f of files(root)) {
  const bytes = fs.readFileSync(f);
  if (bytes.length < MIN_BYTES) continue;
  const b = zlib.brotliCompressSync(bytes, {
    params: { [zlib.constants.BROTLI_PARAM_QUALITY]: 9, [zlib.constants.BROTLI_PARAM_SIZE_HINT]: bytes.length },
  });
  fs.writeFileSync(`${f}.br`, b);
  fs.writeFileSync(`${f}.gz`, zlib.gzipSync(bytes, { level: 9 }));
  raw += bytes.length;
  br += b.length;
}
console.log(`precompressed ${(raw / 1048576).toFixed(1)} MiB of assets to ${(br / 1048576).toFixed(1)} MiB (brotli)`);
