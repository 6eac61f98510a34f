#!/usr/bin/env bash
# Installs every tool the test suite needs, idempotently: a second run with
# everything present takes a few seconds.
#   - Rust target wasm32-unknown-unknown
#   - wasm-bindgen-cli (provides wasm-bindgen-test-runner) and wasm-pack, pinned
#     to the wasm-bindgen crate version in Cargo.toml
#   - Debian chromium + chromium-driver (headless browser tests)
#   - a Python venv with the test oracles (OpenCV, pyproj, numpy, pytest)
set -euo pipefail
cd "$(dirname "$0")/.."

WASM_BINDGEN_VERSION=0.2.130
WASM_PACK_VERSION=0.15.1
VENV="${SKYLOC_TEST_VENV:-$HOME/.cache/skyloc/venv-tests}"

log() { printf '[setup-tests] %s\n' "$*"; }

if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  log "adding rust target wasm32-unknown-unknown"
  rustup target add wasm32-unknown-unknown
fi

if [ "$(wasm-bindgen --version 2>/dev/null | awk '{print $2}')" != "$WASM_BINDGEN_VERSION" ]; then
  log "installing wasm-bindgen-cli $WASM_BINDGEN_VERSION (several minutes)"
  # Without --locked: its lock file names a dependency version the registry no longer serves.
  cargo install wasm-bindgen-cli --version "$WASM_BINDGEN_VERSION" --force
fi

if [ "$(wasm-pack --version 2>/dev/null | awk '{print $2}')" != "$WASM_PACK_VERSION" ]; then
  log "installing wasm-pack $WASM_PACK_VERSION"
  cargo install wasm-pack --version "$WASM_PACK_VERSION" --locked --force
fi

if [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; then
  log "installing Debian chromium + chromium-driver"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq chromium chromium-driver >/dev/null
fi

if [ ! -x "$VENV/bin/python" ]; then
  log "creating Python venv $VENV"
  python3 -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c 'import cv2, pyproj, numpy, pytest' 2>/dev/null; then
  log "installing Python test oracles"
  "$VENV/bin/pip" install -q --disable-pip-version-check -r tests/oracle/requirements.txt
fi
log "ready"
