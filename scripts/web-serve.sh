#!/usr/bin/env bash
# Serves the built demo (www/dist) on http://127.0.0.1:${PORT:-8080}. Build first: npm run build.
set -euo pipefail
cd "$(dirname "$0")/.."
exec node scripts/web-serve.mjs --root www/dist --port "${PORT:-8080}" --host "${HOST:-127.0.0.1}"
