#!/usr/bin/env bash
# Reproduces docs/compact.md: how many bytes a tile's blocks need, measured on the real
# evaluations. Each candidate bundle is evaluated as scripts/eval-all.sh does (Brighton's 12
# photos and the OrthoLoC frame against the default region, the aero-vloc photo against a
# Brighton-only bundle); keypoint counts are real builds, descriptor and global codings are
# written by tools' recode_bundle (encoded, decoded, stored back as i8). The rule that judges a
# candidate is in docs/CHANGELOG.md (2026-12-21) and scripts/compact_report.py. Phase 2 runs the
# combination of the choices that passed phase 1. Raw JSON goes to results/compact/.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
DATA="${SKYLOC_DATA:-$(cd .. && pwd)/shared/data}"
OUT=results/compact
WORK="${SKYLOC_STUDY_DIR:-$HOME/.cache/skyloc/study}"
mkdir -p "$OUT" "$WORK"
bash scripts/build-bundle.sh
cargo build --quiet -p skyloc-tools --bin recode_bundle
S="$CARGO_TARGET_DIR/debug/skyloc"
R="$CARGO_TARGET_DIR/debug/recode_bundle"
BR="$DATA/brighton-beach/ground_truth.csv"
OL="$DATA/ortholoc-demo"
AQ=(--queries "$DATA/aero-vloc-sample/queries/queries.csv" --images "$DATA/aero-vloc-sample/queries")
REGIONS=("$DATA/brighton-beach/reference" "$DATA/aero-vloc-sample/map" "$DATA/wildnav-turku/map"
         "$DATA/ortholoc-demo/reference")

# build K: the default region and the Brighton-only bundle at K keypoints per tile.
build() {
  local k=$1
  [ -f "$WORK/default-k$k.skyb" ] || "$S" bundle "${REGIONS[@]}" --crs "$DATA/ortholoc-demo/reference=LOCAL" \
    --tile-side-m 100 --tile-side-m "$DATA/brighton-beach/reference=40" --model models/skyloc.onnx \
    --out "$WORK/default-k$k.skyb" --max-keypoints "$k" > /dev/null
  [ -f "$WORK/brighton-k$k.skyb" ] || "$S" bundle "$DATA/brighton-beach/reference" --model models/skyloc.onnx \
    --out "$WORK/brighton-k$k.skyb" --tile-side-m 40 --max-keypoints "$k" > /dev/null
}

# candidate NAME K RECODE-ARGS...: recodes both bundles of K keypoints, then evaluates.
candidate() {
  local name=$1 k=$2
  shift 2
  build "$k"
  "$R" "$WORK/default-k$k.skyb" "$WORK/c-default.skyb" "$@" > "$OUT/$name-bytes.json"
  "$R" "$WORK/brighton-k$k.skyb" "$WORK/c-brighton.skyb" "$@" > /dev/null
  "$S" eval --queries "$BR" --bundle "$WORK/c-default.skyb" --json > "$OUT/$name-brighton.json"
  "$S" locate "$OL/query/urban_residential.jpg" --bundle "$WORK/c-default.skyb" \
    --intrinsics "$OL/gt/urban_residential_intrinsics.json" \
    --pose-gt "$OL/gt/urban_residential_extrinsics.json" --json > "$OUT/$name-ortholoc.json"
  "$S" eval "${AQ[@]}" --bundle "$WORK/c-brighton.skyb" --json > "$OUT/$name-elsewhere.json"
  echo "$name: $(python3 scripts/compact_report.py --summary "$OUT" "$name")"
}

rm -f "$OUT"/*.json
candidate baseline 512
candidate k1024 1024
candidate k256 256
for c in q4 pca64 pca32 pq32 pq16; do
  candidate "$c" 512 --descriptors "$c"
done
candidate global-f16 512 --global f16
# The map images: bytes and PSNR only (no fix reads them).
for q in 60 40; do
  "$R" "$WORK/default-k512.skyb" "$WORK/c-default.skyb" --map-quality "$q" > "$OUT/map-q$q-bytes.json"
done
# Phase 2: the passing choices together.
read -r k args < <(python3 scripts/compact_report.py --combination "$OUT")
# shellcheck disable=SC2086
candidate combined "$k" $args
rm -f "$WORK/c-default.skyb" "$WORK/c-brighton.skyb"
python3 scripts/compact_report.py "$OUT" > docs/compact.md
echo "wrote docs/compact.md"
