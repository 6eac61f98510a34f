#!/usr/bin/env bash
# The project's whole test suite — what CI runs (`.ci/run`) and what the README names.
#   1. installs missing tools (scripts/setup-tests.sh, idempotent)
#   2. native unit + integration tests (cargo test), including real-data tests on ../shared/data,
#      and the API docs without broken intra-doc links (cargo doc, warnings are errors)
#   3. wasm-bindgen-test in headless Debian Chromium (native vs wasm parity)
#   4. Python oracle tests: OpenCV / pyproj against our answers on the same inputs
#   5. the browser demo end to end (scripts/web-test.sh): page build (WASM + default bundle),
#      Playwright driving headless Chromium, real photo, bad files, a photo to dewarp, a whole
#      flight with its exports, a region built and opened in the page, the hostile table's photo
#      and bundle cases, no off-origin request
# Every wasm32 artifact comes from one compilation (profile `web`, flags in .cargo/config.toml):
# the browser tests build the library, and the page reuses it.
set -euo pipefail
cd "$(dirname "$0")/.."

# One shared target folder outside the clone lets a fresh clone reuse compiled dependencies.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
export SKYLOC_DATA="${SKYLOC_DATA:-$(cd .. && pwd)/shared/data}"
VENV="${SKYLOC_TEST_VENV:-$HOME/.cache/skyloc/venv-tests}"

step() { printf '\n==> %s\n' "$*"; }

step "setup"
SECONDS=0
bash scripts/setup-tests.sh

step "native tests (cargo test)"
# The hostile-input test also keeps its photo and bundle inputs here, for the page's run (step 5).
HOSTILE_DIR="$(mktemp -d)"
LENS_DIR="$(mktemp -d)"
trap 'rm -rf "$HOSTILE_DIR" "$LENS_DIR"' EXIT
SKYLOC_HOSTILE_EXPORT="$HOSTILE_DIR" cargo test --all-features

step "API docs build without broken links (cargo doc)"
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --lib --quiet

step "wasm-bindgen-test in headless Chromium (profile web)"
CHROMEDRIVER=/usr/bin/chromedriver cargo test --profile web --target wasm32-unknown-unknown \
  --test wasm_parity -- --nocapture

step "Python oracle tests (OpenCV, pyproj)"
"$VENV/bin/python" -m pytest -q tests/oracle

step "browser demo end to end (Playwright, headless Chromium)"
# Real Brighton photos must be localized within 10 m of their EXIF GNSS in the page
# (SKYLOC_E2E_REQUIRE_FIX=0 relaxes that to "a status is shown", e.g. while trying a weaker model).
# One of them is also seen through a barrel lens whose coefficients are in its XMP (made by OpenCV
# into a temporary folder, never the repository): the worker must dewarp it.
"$VENV/bin/python" tests/oracle/lens_photo.py "$SKYLOC_DATA/brighton-beach/images/DJI_0033.JPG" "$LENS_DIR/DJI_0033-barrel.jpg"
# A Brighton bundle made by the CLI, and the CLI's fix of DJI_0033 against it: the page must open
# the bundle in its Regions panel and give the same fix.
SKYLOC="$CARGO_TARGET_DIR/debug/skyloc"
"$SKYLOC" bundle "$SKYLOC_DATA/brighton-beach/reference" --tile-side-m 40 --max-keypoints 512 \
  --out "$LENS_DIR/brighton-cli.skyb" --json > /dev/null
"$SKYLOC" locate "$SKYLOC_DATA/brighton-beach/images/DJI_0033.JPG" --bundle "$LENS_DIR/brighton-cli.skyb" \
  --json > "$LENS_DIR/brighton-cli-fix.json"
bash scripts/web-test.sh --flight --lens-photo "$LENS_DIR/DJI_0033-barrel.jpg" \
  --cli-bundle "$LENS_DIR/brighton-cli.skyb" --cli-fix "$LENS_DIR/brighton-cli-fix.json" \
  --hostile "$HOSTILE_DIR"
step "all suites passed in $((SECONDS / 60)) min $((SECONDS % 60)) s"
