#!/usr/bin/env bash
# The project's whole test suite — what CI runs (`.ci/run`) and what the README names.
#   1. installs missing tools (scripts/setup-tests.sh, idempotent)
#   2. native unit + integration tests (cargo test), including real-data tests on ../shared/data
#   3. the library for wasm32-unknown-unknown
#   4. wasm-bindgen-test in headless Debian Chromium (native vs wasm parity)
#   5. Python oracle tests: OpenCV / pyproj against our answers on the same inputs
set -euo pipefail
cd "$(dirname "$0")/.."

# One shared target folder outside the clone lets a fresh clone reuse compiled dependencies.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
export SKYLOC_DATA="${SKYLOC_DATA:-$(cd .. && pwd)/shared/data}"
VENV="${SKYLOC_TEST_VENV:-$HOME/.cache/skyloc/venv-tests}"

step() { printf '\n==> %s\n' "$*"; }

step "setup"
bash scripts/setup-tests.sh

step "native tests (cargo test)"
cargo test --all-features

step "wasm32 library build"
cargo build --lib --target wasm32-unknown-unknown

step "wasm-bindgen-test in headless Chromium"
wasm-pack test --headless --chrome --chromedriver /usr/bin/chromedriver -- --test wasm_parity -- --nocapture

step "Python oracle tests (OpenCV, pyproj)"
"$VENV/bin/python" -m pytest -q tests/oracle
