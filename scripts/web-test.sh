#!/usr/bin/env bash
# The browser demo's whole check, for scripts/test.sh / CI: tools, a fresh build of www/dist
# (WASM package, bundle, page), then the end-to-end test in headless Chromium.
#   SKYLOC_E2E_REQUIRE_FIX=0  only require a status, not a fix within 10 m (see www/README.md)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/web-setup.sh --browser
bash scripts/web-build.sh
node tests/e2e/run.mjs "$@"
