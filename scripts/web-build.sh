#!/usr/bin/env bash
# Builds the browser demo into www/dist (a self-contained static site):
#   1. the WASM package → www/pkg: `cargo build --profile web --target wasm32-unknown-unknown`
#      (+simd128 from .cargo/config.toml; the same compilation the browser tests use), then
#      `wasm-bindgen --target web` for the JS glue
#   2. the page (Vite) → www/dist
#   3. copies next to it: pkg/skyloc.js + pkg/skyloc_bg.wasm, models/skyloc.onnx, bundle/default.skyb
#   4. brotli and gzip copies of the compressible assets (scripts/precompress.mjs), for the bundled
#      server
#
# Environment:
#   SKYLOC_WEB_MOCK=1       also build the mock engine, tests/e2e/mock-localizer.js (page URL ?mock=1);
#                           WASM/model/bundle optional
#   SKYLOC_WEB_SKIP_WASM=1  reuse the existing www/pkg instead of building it
#   SKYLOC_MODEL=path       the ONNX model (default models/skyloc.onnx, else the first models/*.onnx)
#   SKYLOC_BUNDLE=path      the region bundle (default ~/.cache/skyloc/bundle/default.skyb)
#   CARGO_TARGET_DIR        default ~/.cache/skyloc/target (shared with the test suite)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT="$(pwd)"
MOCK="${SKYLOC_WEB_MOCK:-0}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
DIST="$ROOT/www/dist"
say() { printf '==> web-build: %s\n' "$*"; }
warn() { printf '==> web-build: WARNING: %s\n' "$*" >&2; }
die() { printf '==> web-build: ERROR: %s\n' "$*" >&2; exit 1; }

bash scripts/web-setup.sh

# 1. WASM package
if [ "${SKYLOC_WEB_SKIP_WASM:-0}" = 1 ]; then
  say "reusing www/pkg (SKYLOC_WEB_SKIP_WASM=1)"
else
  command -v wasm-bindgen >/dev/null || die "wasm-bindgen is missing: run bash scripts/setup-tests.sh"
  say "cargo build (profile web, wasm32, +simd128) + wasm-bindgen → www/pkg"
  nice cargo build --quiet --lib --profile web --target wasm32-unknown-unknown
  wasm-bindgen --target web --no-typescript --out-dir www/pkg --out-name skyloc \
    "$CARGO_TARGET_DIR/wasm32-unknown-unknown/web/skyloc.wasm"
fi

# 2. model and bundle (located now, copied after Vite empties dist/)
MODEL="${SKYLOC_MODEL:-}"
if [ -z "$MODEL" ]; then
  if [ -f models/skyloc.onnx ]; then
    MODEL=models/skyloc.onnx
  else
    MODEL="$(ls models/*.onnx 2>/dev/null | sort | head -n1 || true)"
    [ -n "$MODEL" ] && warn "models/skyloc.onnx not found; shipping $MODEL as models/skyloc.onnx"
  fi
fi
[ -n "$MODEL" ] && [ -f "$MODEL" ] || { [ "$MOCK" = 1 ] && warn "no model in models/" || die "no ONNX model in models/"; }

if [ -n "${SKYLOC_BUNDLE:-}" ]; then
  BUNDLE="$SKYLOC_BUNDLE"
  [ -f "$BUNDLE" ] || die "SKYLOC_BUNDLE=$BUNDLE does not exist"
else
  BUNDLE="$HOME/.cache/skyloc/bundle/default.skyb"
  if [ -f scripts/build-bundle.sh ]; then
    # Idempotent: rebuilds only when the model, the bundle code or the data changed.
    say "region bundle (scripts/build-bundle.sh)"
    env -u SKYLOC_BUNDLE nice bash scripts/build-bundle.sh
  fi
  [ -f "$BUNDLE" ] || warn "no region bundle at $BUNDLE (and no scripts/build-bundle.sh to make one): the page will say the bundle is missing"
fi

# 3. the page
say "vite build → www/dist"
SKYLOC_WEB_MOCK="$MOCK" nice npx --no-install vite build --config www/vite.config.js --logLevel warn

# 4. run-time assets next to the page
mkdir -p "$DIST/pkg" "$DIST/models" "$DIST/bundle"
if [ -f www/pkg/skyloc.js ] && [ -f www/pkg/skyloc_bg.wasm ]; then
  cp www/pkg/skyloc.js www/pkg/skyloc_bg.wasm "$DIST/pkg/"
elif [ "$MOCK" != 1 ]; then
  die "www/pkg/skyloc.js or skyloc_bg.wasm missing after the wasm build"
fi
[ -n "$MODEL" ] && [ -f "$MODEL" ] && cp "$MODEL" "$DIST/models/skyloc.onnx"
[ -f "$BUNDLE" ] && cp "$BUNDLE" "$DIST/bundle/default.skyb"

node -e '
const fs = require("fs"), path = require("path"), zlib = require("zlib"), cp = require("child_process");
const dist = process.argv[1];
const rev = (() => { try { return cp.execSync("git rev-parse --short HEAD", {encoding: "utf8"}).trim(); } catch { return null; } })();
const sizes = {};
for (const f of ["pkg/skyloc_bg.wasm", "pkg/skyloc.js", "models/skyloc.onnx", "bundle/default.skyb"]) {
  const p = path.join(dist, f);
  if (!fs.existsSync(p)) continue;
  const b = fs.readFileSync(p);
  sizes[f] = { bytes: b.length, gzip: zlib.gzipSync(b, { level: 9 }).length };
}
const info = { commit: rev, built: new Date().toISOString(), mock: process.argv[2] === "1", model_source: process.argv[3] || null, sizes };
fs.writeFileSync(path.join(dist, "build-info.json"), JSON.stringify(info, null, 2) + "\n");
for (const [f, s] of Object.entries(sizes)) console.log(`    ${f}: ${(s.bytes / 1048576).toFixed(2)} MiB (gzip ${(s.gzip / 1048576).toFixed(2)} MiB)`);
' "$DIST" "$MOCK" "$MODEL"
# Precompressed copies for the bundled server (Content-Encoding); any other server sends the raw files.
node scripts/precompress.mjs "$DIST"
say "done: www/dist (serve it with: npm run serve, or any static server — see www/README.md)"
