#!/usr/bin/env bash
# A candidate model through the whole Rust pipeline, as `scripts/eval-all.sh` runs the shipped one:
#
#   bash training/eval_pipeline.sh CANDIDATE.onnx OUT_DIR
#
# Builds the 258-tile default bundle and the Brighton-only bundle with the candidate (under
# OUT_DIR), then writes OUT_DIR/{brighton,brighton_only,aero_vloc,elsewhere}.json (`skyloc eval`)
# and OUT_DIR/ortholoc.json (`skyloc locate --pose-gt`), and prints a one-screen summary
# (training/summarize_pipeline.py). This is the deciding measurement when a model is a candidate
# for `models/skyloc.onnx`: the held-out crops and pairs did not predict it (ship_v9, ship_v11).
# The query photos are evaluation data only; nothing here trains on them.
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL="$(realpath "$1")"
OUT="$(mkdir -p "$2" && realpath "$2")"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
DATA="${SKYLOC_DATA:-$(cd .. && pwd)/shared/data}"
S="$CARGO_TARGET_DIR/debug/skyloc"
SKYLOC_MODEL="$MODEL" SKYLOC_BUNDLE="$OUT/default.skyb" bash scripts/build-bundle.sh > /dev/null
"$S" bundle "$DATA/brighton-beach/reference" --model "$MODEL" --out "$OUT/brighton-only.skyb" --tile-side-m 40 --max-keypoints 512 > /dev/null
BR=(--queries "$DATA/brighton-beach/ground_truth.csv")
AQ=(--queries "$DATA/aero-vloc-sample/queries/queries.csv" --images "$DATA/aero-vloc-sample/queries")
"$S" eval "${BR[@]}" --model "$MODEL" --bundle "$OUT/default.skyb" --json > "$OUT/brighton.json"
"$S" eval "${BR[@]}" --model "$MODEL" --bundle "$OUT/brighton-only.skyb" --json > "$OUT/brighton_only.json"
"$S" eval "${AQ[@]}" --model "$MODEL" --bundle "$OUT/default.skyb" --json > "$OUT/aero_vloc.json"
"$S" eval "${AQ[@]}" --model "$MODEL" --bundle "$OUT/brighton-only.skyb" --json > "$OUT/elsewhere.json"
OL="$DATA/ortholoc-demo"
"$S" locate "$OL/query/urban_residential.jpg" --model "$MODEL" --bundle "$OUT/default.skyb" \
  --intrinsics "$OL/gt/urban_residential_intrinsics.json" --pose-gt "$OL/gt/urban_residential_extrinsics.json" \
  --json > "$OUT/ortholoc.json"
python3 training/summarize_pipeline.py "$OUT"
