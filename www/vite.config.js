// Vite config for the skyloc page. `npm run build` (scripts/web-build.sh) runs it and then copies
// the WASM package (pkg/), the model (models/) and the region bundle (bundle/) next to the page;
// those are loaded at run time by the worker, not bundled.
import { defineConfig } from 'vite';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const mock = process.env.SKYLOC_WEB_MOCK === '1';

/** `vite dev`: serve the run-time assets from where the build script takes them. */
function devAssets() {
  const roots = {
    '/pkg/': path.join(here, 'pkg'),
    '/models/': path.join(here, '..', 'models'),
    '/bundle/': process.env.SKYLOC_BUNDLE_DIR || path.join(process.env.HOME || '', '.cache', 'skyloc', 'bundle'),
  };
  return {
    name: 'skyloc-dev-assets',
    apply: 'serve',
    configureServer(server) {
      server.middlewares.use((req, res, next) => {
        for (const [prefix, dir] of Object.entries(roots)) {
          if (!req.url.startsWith(prefix)) continue;
          let name = path.basename(decodeURIComponent(req.url.slice(prefix.length).split('?')[0]));
          if (prefix === '/models/' && name === 'skyloc.onnx' && !fs.existsSync(path.join(dir, name))) {
            const any = fs.readdirSync(dir).filter((f) => f.endsWith('.onnx')).sort();
            if (any.length) name = any[0];
          }
          const file = path.join(dir, name);
          if (!fs.existsSync(file)) break;
          res.setHeader('Content-Type', file.endsWith('.wasm') ? 'application/wasm' : file.endsWith('.js') ? 'text/javascript' : 'application/octet-stream');
          res.setHeader('Content-Length', fs.statSync(file).size);
          fs.createReadStream(file).pipe(res);
          return;
        }
        next();
      });
    },
    // Vite's dev client injects inline styles, which the page's CSP forbids; the built page keeps it.
    transformIndexHtml(html) {
      return html.replace(/<meta http-equiv="Content-Security-Policy"[^>]*>/, '');
    },
  };
}

export default defineConfig({
  root: here,
  base: './',
  publicDir: path.join(here, 'public'),
  define: { __SKYLOC_MOCK__: JSON.stringify(mock || process.env.NODE_ENV === 'development') },
  plugins: [devAssets()],
  worker: { format: 'es' },
  build: {
    outDir: path.join(here, 'dist'),
    emptyOutDir: true,
    target: 'es2022',
    // No data: URLs (the CSP allows images from the origin and blob: only).
    assetsInlineLimit: 0,
    modulePreload: { polyfill: false },
    sourcemap: false,
    chunkSizeWarningLimit: 2000,
    rollupOptions: { input: { main: path.join(here, 'index.html'), bench: path.join(here, 'bench.html') } },
  },
  server: { host: '127.0.0.1', port: 5173, strictPort: false },
});
