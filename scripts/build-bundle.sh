#!/usr/bin/env bash
# Builds the default region bundle from the reference imagery in the shared data, with the
# committed model: brighton-beach (orthophoto), aero-vloc-sample (satellite tiles),
# wildnav-turku (satellite tiles) and ortholoc-demo (two DOP GeoTIFFs whose coordinates are
# local metres, although tagged EPSG:4326: read with `--crs <folder>=LOCAL`; they have no
# latitude/longitude, so the web map leaves them out, and fixes there are in local metres).
# Tile sides: Brighton's DJI photos (40 m up, 68 × 38 m on the ground) are matched at 40 m tiles,
# the photo described whole in overlapping crops at that scale (measured on its 12 photos: 9
# localized against 8 with the old 100 m tiles; the sweep 30–100 m is in docs/results.md); the
# other regions keep the 100 m default. The localizer gives each side its own scale level.
# $SKYLOC_BRIGHTON_TILE_SIDE_M overrides Brighton's side.
# Output: $SKYLOC_BUNDLE, default $HOME/.cache/skyloc/bundle/default.skyb. $SKYLOC_BIN: a skyloc
# binary to use instead of building the dev one. Rebuilt only when
# the model, the feature/bundle code, this script or the data listing changed.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
DATA="${SKYLOC_DATA:-$(cd .. && pwd)/shared/data}"
OUT="${SKYLOC_BUNDLE:-$HOME/.cache/skyloc/bundle/default.skyb}"
MODEL="${SKYLOC_MODEL:-models/skyloc.onnx}"
BRIGHTON_SIDE="${SKYLOC_BRIGHTON_TILE_SIDE_M:-40}"
REGIONS=("$DATA/brighton-beach/reference" "$DATA/aero-vloc-sample/map" "$DATA/wildnav-turku/map"
         "$DATA/ortholoc-demo/reference")

# The stamp covers every source file: a bundle is cheap to rebuild, a stale one is wrong.
stamp=$( { sha256sum "$MODEL" Cargo.lock "$0"; find src -name '*.rs' | sort | xargs sha256sum; \
           echo "$BRIGHTON_SIDE"; ls -l "${REGIONS[@]}"; } | sha256sum | cut -c1-16)
if [[ -f "$OUT" && -f "$OUT.stamp" && "$(cat "$OUT.stamp")" == "$stamp" ]]; then
  echo "bundle up to date: $OUT"
  exit 0
fi
if [ -n "${SKYLOC_BIN:-}" ]; then
  S="$SKYLOC_BIN"
else
  cargo build --quiet --bin skyloc
  S="$CARGO_TARGET_DIR/debug/skyloc"
fi
mkdir -p "$(dirname "$OUT")"
"$S" bundle "${REGIONS[@]}" --crs "$DATA/ortholoc-demo/reference=LOCAL" \
  --tile-side-m 100 --tile-side-m "$DATA/brighton-beach/reference=$BRIGHTON_SIDE" --model "$MODEL" --out "$OUT.tmp" --max-keypoints 512
mv "$OUT.tmp" "$OUT"
echo "$stamp" > "$OUT.stamp"
