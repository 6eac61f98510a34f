#!/usr/bin/env bash
# Installs every tool the test suite needs, idempotently: a second run with everything present
# takes a few seconds.
#   - Rust target wasm32-unknown-unknown
#   - wasm-bindgen-cli, pinned to the wasm-bindgen crate version in Cargo.toml: it provides
#     `wasm-bindgen` (the page's JS glue) and `wasm-bindgen-test-runner` (the browser tests).
#     No registry serves a prebuilt binary of it, so it is compiled once (several minutes).
#   - Debian chromium + chromium-driver (headless browser tests)
#   - a Python venv with the test oracles (OpenCV, pyproj, numpy, pytest)
#   - the page's npm packages (scripts/web-setup.sh)
# The downloads (apt, pip, npm) run while wasm-bindgen-cli compiles: they need the network and
# the disk, the compile needs the cores.
set -euo pipefail
cd "$(dirname "$0")/.."

WASM_BINDGEN_VERSION=0.2.130
VENV="${SKYLOC_TEST_VENV:-$HOME/.cache/skyloc/venv-tests}"
LOGS="$(mktemp -d)"
trap 'rm -rf "$LOGS"' EXIT

log() { printf '[setup-tests] %s\n' "$*"; }

browser() {
  if [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; then
    log "installing Debian chromium + chromium-driver"
    local sudo=""
    [ "$(id -u)" = 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium chromium-driver >/dev/null
  fi
}

oracles() {
  if [ ! -x "$VENV/bin/python" ]; then
    log "creating Python venv $VENV"
    python3 -m venv "$VENV"
  fi
  if ! "$VENV/bin/python" -c 'import cv2, pyproj, numpy, pytest' 2>/dev/null; then
    log "installing Python test oracles"
    "$VENV/bin/pip" install -q --disable-pip-version-check -r tests/oracle/requirements.txt
  fi
}

# apt and npm share nothing, but Debian's nodejs (web-setup) and chromium both go through apt,
# whose lock allows one client at a time: they run one after the other.
( browser && bash scripts/web-setup.sh ) >"$LOGS/web" 2>&1 &
web_pid=$!
oracles >"$LOGS/oracles" 2>&1 &
oracles_pid=$!

if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  log "adding rust target wasm32-unknown-unknown"
  rustup target add wasm32-unknown-unknown
fi

if [ "$(wasm-bindgen --version 2>/dev/null | awk '{print $2}')" != "$WASM_BINDGEN_VERSION" ] ||
   ! command -v wasm-bindgen-test-runner >/dev/null; then
  log "compiling wasm-bindgen-cli $WASM_BINDGEN_VERSION (several minutes)"
  # Without --locked: its lock file names a dependency version the registry no longer serves.
  cargo install wasm-bindgen-cli --version "$WASM_BINDGEN_VERSION" --force --quiet
fi

status=0
wait "$web_pid" || { status=1; log "browser / page packages failed:"; }
cat "$LOGS/web"
wait "$oracles_pid" || { status=1; log "Python oracles failed:"; }
cat "$LOGS/oracles"
[ "$status" = 0 ] || exit 1
log "ready"
