#!/usr/bin/env node
// Writes `FILE.br` (brotli) and `FILE.gz` (gzip -9) beside every asset of the built page that
// compresses (WebAssembly, JS, CSS, HTML, SVG, JSON, the ONNX model), so that the bundled server
// (scripts/web-serve.mjs) sends them with `Content-Encoding` to a browser that accepts it. Region
// bundles are left alone: they are read by byte ranges, and their tile images are JPEG already.
// Brotli runs at its best quality with a 16 MiB window (the WebAssembly module: 2.8 instead of
// 3.25 MB at quality 9; about a minute of CPU), so each result is kept in a cache keyed by the
// SHA-256 of the input ($SKYLOC_PRECOMPRESS_CACHE, default ~/.cache/skyloc/precompress): an
// unchanged model or module is not compressed again.
//   node scripts/precompress.mjs DIR
import crypto from 'node:crypto';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';

const EXT = /\.(wasm|js|mjs|css|html|svg|json|onnx)$/i;
/** Smaller files are sent as they are (the headers would cost more than the bytes saved). */
const MIN_BYTES = 1024;
const BROTLI_QUALITY = 11;
/** log2 of brotli's window: 16 MiB, so that repeats far apart in the large files are found. */
const BROTLI_WINDOW_BITS = 24;
const CACHE = process.env.SKYLOC_PRECOMPRESS_CACHE || path.join(os.homedir(), '.cache', 'skyloc', 'precompress');

/** `compress(bytes)` for `kind`, from the cache when these bytes were compressed before. */
function cached(bytes, kind, compress) {
  const key = crypto.createHash('sha256').update(bytes).digest('hex');
  const file = path.join(CACHE, `${key}.${kind}`);
  if (fs.existsSync(file)) {
    const now = new Date();
    fs.utimesSync(file, now, now);
    return fs.readFileSync(file);
  }
  const out = compress(bytes);
  fs.mkdirSync(CACHE, { recursive: true });
  const tmp = `${file}.${process.pid}.tmp`;
  fs.writeFileSync(tmp, out);
  fs.renameSync(tmp, file);
  return out;
}

const brotli = (bytes) =>
  zlib.brotliCompressSync(bytes, {
    params: {
      [zlib.constants.BROTLI_PARAM_QUALITY]: BROTLI_QUALITY,
      [zlib.constants.BROTLI_PARAM_LGWIN]: BROTLI_WINDOW_BITS,
      [zlib.constants.BROTLI_PARAM_SIZE_HINT]: bytes.length,
    },
  });
const gzip = (bytes) => zlib.gzipSync(bytes, { level: 9 });

/** Cache entries unused for this long are deleted. */
const CACHE_DAYS = 14;

function pruneCache() {
  if (!fs.existsSync(CACHE)) return;
  const oldest = Date.now() - CACHE_DAYS * 86400e3;
  for (const name of fs.readdirSync(CACHE)) {
    const p = path.join(CACHE, name);
    if (fs.statSync(p).mtimeMs < oldest) fs.rmSync(p, { force: true });
  }
}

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
  const b = cached(bytes, 'br', brotli);
  fs.writeFileSync(`${f}.br`, b);
  fs.writeFileSync(`${f}.gz`, cached(bytes, 'gz', gzip));
  raw += bytes.length;
  br += b.length;
}
pruneCache();
console.log(`precompressed ${(raw / 1048576).toFixed(1)} MiB of assets to ${(br / 1048576).toFixed(1)} MiB (brotli)`);
