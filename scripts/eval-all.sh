#!/usr/bin/env bash
# Reproduces docs/results.md: `skyloc eval` on every query set with ground truth in the shared
# data, the paper's ablations (ADF × score, RANSAC model), the rotation search, and a photo from
# another region; raw JSON/CSV go to docs/results/, then scripts/eval_report.py writes the tables
# and the error plot.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
DATA="${SKYLOC_DATA:-$(cd .. && pwd)/shared/data}"
OUT=docs/results
mkdir -p "$OUT"
bash scripts/build-bundle.sh
B="${SKYLOC_BUNDLE:-$HOME/.cache/skyloc/bundle/default.skyb}"
S="$CARGO_TARGET_DIR/debug/skyloc"
BR="$DATA/brighton-beach/ground_truth.csv"

"$S" eval --queries "$BR" --bundle "$B" --csv "$OUT/brighton.csv" --json > "$OUT/brighton.json"
for adf in paper legacy off; do
  for score in f_dist f_num; do
    "$S" eval --queries "$BR" --bundle "$B" --adf $adf --score $score --json > "$OUT/ablation_${adf}_${score}.json"
  done
done
for m in similarity projective; do
  "$S" eval --queries "$BR" --bundle "$B" --ransac-model $m --json > "$OUT/ransac_$m.json"
done
for r in 1 4 8 16; do
  "$S" eval --queries "$BR" --bundle "$B" --rotations $r --json > "$OUT/rotations_$r.json"
done
"$S" eval --queries "$BR" --bundle "$B" --rotations 4 --rerank-views global --json > "$OUT/rotations_4_global_view.json"
"$S" eval --queries "$BR" --bundle "$B" --no-scale-prior --json > "$OUT/no_scale_prior.json"
"$S" eval --queries "$BR" --bundle "$B" --no-pose-prior --json > "$OUT/no_pose_prior.json"
"$S" eval --queries "$BR" --bundle "$B" --merge-radius-m 0 --json > "$OUT/no_merge.json"
"$S" eval --queries "$BR" --bundle "$B" --no-pose-prior --merge-radius-m 0 --json > "$OUT/no_pose_prior_no_merge.json"
"$S" eval --queries "$DATA/aero-vloc-sample/queries/queries.csv" --images "$DATA/aero-vloc-sample/queries" --bundle "$B" --json > "$OUT/aero_vloc.json"
# A photo from elsewhere: the aero-vloc query against a Brighton-only bundle.
BB="$HOME/.cache/skyloc/bundle/brighton-only.skyb"
"$S" bundle "$DATA/brighton-beach/reference" --model models/skyloc.onnx --out "$BB" --max-keypoints 512 > /dev/null
"$S" eval --queries "$DATA/aero-vloc-sample/queries/queries.csv" --images "$DATA/aero-vloc-sample/queries" --bundle "$BB" --json > "$OUT/elsewhere.json"
# OrthoLoC: the oblique frame with its calibrated intrinsics, pose compared with its 6-DoF truth.
OL="$DATA/ortholoc-demo"
"$S" locate "$OL/query/urban_residential.jpg" --bundle "$B" --intrinsics "$OL/gt/urban_residential_intrinsics.json" \
  --pose-gt "$OL/gt/urban_residential_extrinsics.json" --json > "$OUT/ortholoc.json"
python3 scripts/eval_report.py "$OUT" > docs/results.md
echo "wrote docs/results.md"
