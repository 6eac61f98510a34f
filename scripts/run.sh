#!/usr/bin/env bash
# The main job: the browser demo on the default region bundle and the committed model.
# Installs what it needs (Rust wasm target, wasm-bindgen-cli, Node/npm packages), builds the CLI, the
# default bundle (scripts/build-bundle.sh: Brighton Beach, aero-vloc-sample, wildnav-turku from
# ../shared/data or $SKYLOC_DATA), the WASM package and the page, then serves www/dist on
# http://127.0.0.1:${PORT:-8080}. Drop a UAV photo (e.g. ../shared/data/brighton-beach/images/*.JPG).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
export SKYLOC_DATA="${SKYLOC_DATA:-$(cd .. && pwd)/shared/data}"
bash scripts/setup-tests.sh
bash scripts/web-build.sh
exec bash scripts/web-serve.sh
