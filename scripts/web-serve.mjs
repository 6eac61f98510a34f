#!/usr/bin/env node
// A tiny static file server for the built demo (www/dist): 127.0.0.1 only, no dependencies.
// Any static server that answers HTTP Range requests works for the demo (see www/README.md); this
// one does, and also sends the page's Content-Security-Policy as a header, so the Web Worker
// (which a <meta> CSP does not cover) runs under the same policy.
//
//   node scripts/web-serve.mjs [--root www/dist] [--port 8080] [--host 127.0.0.1]
//
// Also importable: `startServer({root, port, host}) -> Promise<{server, url}>` (the e2e test uses it).
import http from 'node:http';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

/** The policy the page declares in its <meta> tag, repeated as a header for the worker. */
export const CSP = [
  "default-src 'self'",
  "script-src 'self' 'wasm-unsafe-eval'",
  "worker-src 'self' blob:",
  "connect-src 'self'",
  "img-src 'self' blob:",
  "style-src 'self'",
  "font-src 'self'",
  "object-src 'none'",
  "base-uri 'self'",
  "form-action 'none'",
  "frame-ancestors 'none'",
].join('; ');

const MIME = {
  '.html': 'text/html; charset=utf-8',
  '.js': 'text/javascript; charset=utf-8',
  '.mjs': 'text/javascript; charset=utf-8',
  '.css': 'text/css; charset=utf-8',
  '.json': 'application/json; charset=utf-8',
  '.md': 'text/markdown; charset=utf-8',
  '.txt': 'text/plain; charset=utf-8',
  '.wasm': 'application/wasm',
  '.png': 'image/png',
  '.jpg': 'image/jpeg',
  '.jpeg': 'image/jpeg',
  '.svg': 'image/svg+xml',
  '.ico': 'image/x-icon',
  '.onnx': 'application/octet-stream',
  '.skyb': 'application/octet-stream',
};

function resolveInside(root, urlPath) {
  let rel;
  try {
    rel = decodeURIComponent(urlPath.split('?')[0].split('#')[0]);
  } catch {
    return null;
  }
  if (rel.includes('\0')) return null;
  const full = path.resolve(root, '.' + path.posix.normalize('/' + rel));
  if (full !== root && !full.startsWith(root + path.sep)) return null;
  return full;
}

/**
 * The one byte range `[start, end]` (inclusive) a `Range: bytes=…` header asks of a `size`-byte
 * file, `'unsatisfiable'` when it lies past the end, or `null` to send the whole file (another
 * unit, several ranges or a malformed header: RFC 9110 lets a server ignore those).
 */
export function byteRange(header, size) {
  const m = /^bytes=(\d*)-(\d*)$/.exec(String(header).trim());
  if (!m || (m[1] === '' && m[2] === '')) return null;
  let start;
  let end;
  if (m[1] === '') {
    const suffix = Number(m[2]);
    if (suffix === 0) return 'unsatisfiable';
    start = Math.max(0, size - suffix);
    end = size - 1;
  } else {
    start = Number(m[1]);
    if (!Number.isSafeInteger(start) || start >= size) return 'unsatisfiable';
    end = m[2] === '' ? size - 1 : Math.min(Number(m[2]), size - 1);
    if (end < start) return null;
  }
  return [start, end];
}

/**
 * The precompressed copy of `file` (`FILE.br`, else `FILE.gz`, made by scripts/precompress.mjs)
 * that an `Accept-Encoding` header admits: `{path, encoding, size}`, or null. A range request
 * always gets the raw bytes (ranges are of the decoded file).
 */
export function precompressed(file, acceptEncoding) {
  const accepts = (enc) =>
    String(acceptEncoding || '')
      .split(',')
      .map((part) => part.trim().split(/\s*;\s*/))
      .some(([token, ...params]) => {
        const q = params.find((p) => p.startsWith('q='));
        return token.toLowerCase() === enc && (q === undefined || Number(q.slice(2)) > 0);
      });
  for (const [ext, encoding] of [['.br', 'br'], ['.gz', 'gzip']]) {
    if (!accepts(encoding)) continue;
    try {
      const st = fs.statSync(file + ext);
      if (st.isFile()) return { path: file + ext, encoding, size: st.size };
    } catch {
      /* no such copy */
    }
  }
  return null;
}

/**
 * Starts serving `root`; resolves once listening. `port: 0` picks a free port. `ranges: false`
 * answers as a static server without Range support (`Accept-Ranges: none`, whole files): the page
 * then downloads its bundle whole (how the benchmark measures what lazy reading saves).
 */
export function startServer({ root, port = 8080, host = '127.0.0.1', log = false, ranges = true } = {}) {
  const absRoot = path.resolve(root);
  const server = http.createServer((req, res) => {
    if (req.method !== 'GET' && req.method !== 'HEAD') {
      res.writeHead(405, { Allow: 'GET, HEAD' }).end();
      return;
    }
    let file = resolveInside(absRoot, req.url || '/');
    if (file === null) {
      res.writeHead(400).end('bad path');
      return;
    }
    fs.stat(file, (err, st) => {
      if (!err && st.isDirectory()) {
        file = path.join(file, 'index.html');
        st = fs.existsSync(file) ? fs.statSync(file) : null;
      }
      if (err || !st || !st.isFile()) {
        if (log) console.log(`404 ${req.url}`);
        res.writeHead(404, { 'Content-Type': 'text/plain; charset=utf-8' }).end('not found');
        return;
      }
      const type = MIME[path.extname(file).toLowerCase()] || 'application/octet-stream';
      const headers = {
        'Content-Type': type,
        'Accept-Ranges': ranges ? 'bytes' : 'none',
        'Content-Security-Policy': CSP,
        'X-Content-Type-Options': 'nosniff',
        'Cross-Origin-Resource-Policy': 'same-origin',
        'Cache-Control': 'no-cache',
      };
      const rangeHeader = ranges ? req.headers.range : undefined;
      const encoded = rangeHeader === undefined ? precompressed(file, req.headers['accept-encoding']) : null;
      if (encoded) {
        res.writeHead(200, {
          ...headers,
          'Content-Encoding': encoded.encoding,
          'Content-Length': encoded.size,
          'X-Decoded-Length': st.size,
          Vary: 'Accept-Encoding',
        });
        if (log) console.log(`200 ${req.url} ${encoded.encoding} ${encoded.size} of ${st.size}`);
        if (req.method === 'HEAD') res.end();
        else fs.createReadStream(encoded.path).pipe(res);
        return;
      }
      const range = rangeHeader === undefined ? null : byteRange(rangeHeader, st.size);
      if (range === 'unsatisfiable') {
        res.writeHead(416, { ...headers, 'Content-Range': `bytes */${st.size}` }).end();
        return;
      }
      const [start, end] = range || [0, st.size - 1];
      res.writeHead(range ? 206 : 200, {
        ...headers,
        'Content-Length': st.size === 0 ? 0 : end - start + 1,
        ...(range ? { 'Content-Range': `bytes ${start}-${end}/${st.size}` } : {}),
      });
      if (log) console.log(`${range ? 206 : 200} ${req.url} ${range ? `${start}-${end}` : st.size}`);
      if (req.method === 'HEAD' || st.size === 0) {
        res.end();
        return;
      }
      fs.createReadStream(file, { start, end }).pipe(res);
    });
  });
  return new Promise((resolve, reject) => {
    server.once('error', reject);
    server.listen(port, host, () => {
      const addr = server.address();
      resolve({ server, url: `http://${host}:${addr.port}/` });
    });
  });
}

function parseArgs(argv) {
  const here = path.dirname(fileURLToPath(import.meta.url));
  const out = {
    root: path.join(here, '..', 'www', 'dist'),
    port: Number(process.env.PORT || 8080),
    host: process.env.HOST || '127.0.0.1',
  };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === '--root') out.root = argv[++i];
    else if (a === '--port') out.port = Number(argv[++i]);
    else if (a === '--host') out.host = argv[++i];
    else throw new Error(`unknown argument ${a}`);
  }
  return out;
}

if (process.argv[1] && path.resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  const args = parseArgs(process.argv.slice(2));
  if (!fs.existsSync(path.join(args.root, 'index.html'))) {
    console.error(`no index.html in ${args.root}: run \`npm run build\` first`);
    process.exit(1);
  }
  const { url } = await startServer({ ...args, log: !!process.env.SKYLOC_SERVE_LOG });
  console.log(`skyloc demo: ${url}  (serving ${path.resolve(args.root)}; Ctrl-C stops)`);
}
