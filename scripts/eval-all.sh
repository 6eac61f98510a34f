#!/usr/bin/env bash
# Reproduces docs/results.md: `skyloc eval` on every query set with ground truth in the shared
# data, the paper's ablations (ADF × score, RANSAC model), the rotation search, and a photo from
# another region; raw JSON/CSV go to results/, then scripts/eval_report.py writes the tables
# and the error plot.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
DATA="${SKYLOC_DATA:-$(cd .. && pwd)/shared/data}"
OUT=results
mkdir -p "$OUT"
bash scripts/build-bundle.sh
B="${SKYLOC_BUNDLE:-$HOME/.cache/skyloc/bundle/default.skyb}"
# $SKYLOC_BIN: the skyloc binary to evaluate (default: the dev build that build-bundle.sh makes).
S="${SKYLOC_BIN:-$CARGO_TARGET_DIR/debug/skyloc}"
BR="$DATA/brighton-beach/ground_truth.csv"

"$S" eval --queries "$BR" --bundle "$B" --csv "$OUT/brighton.csv" --json > "$OUT/brighton.json"
python3 scripts/error_along_track.py "$OUT/brighton.json" "$BR" --json > "$OUT/brighton_along_track.json"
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
for r in 4 8; do
  "$S" eval --queries "$BR" --bundle "$B" --rotations $r --rerank-views global --json > "$OUT/rotations_${r}_global_view.json"
done
"$S" eval --queries "$BR" --bundle "$B" --no-scale-prior --json > "$OUT/no_scale_prior.json"
"$S" eval --queries "$BR" --bundle "$B" --no-pose-prior --json > "$OUT/no_pose_prior.json"
"$S" eval --queries "$BR" --bundle "$B" --merge-radius-m 0 --json > "$OUT/no_merge.json"
"$S" eval --queries "$BR" --bundle "$B" --no-pose-prior --merge-radius-m 0 --json > "$OUT/no_pose_prior_no_merge.json"
"$S" eval --queries "$BR" --bundle "$B" --min-confirming-tiles 1 --json > "$OUT/no_confirmation.json"
"$S" eval --queries "$BR" --bundle "$B" --rerank-prior off --json > "$OUT/rerank_prior_off.json"
"$S" eval --queries "$BR" --bundle "$B" --rerank-prior selection --json > "$OUT/rerank_prior_selection.json"
"$S" eval --queries "$BR" --bundle "$B" --rerank-prior selection --min-confirming-tiles 1 --json > "$OUT/rerank_prior_selection_no_confirmation.json"
"$S" eval --queries "$BR" --bundle "$B" --no-height-veto --json > "$OUT/no_height_veto.json"
"$S" eval --queries "$BR" --bundle "$B" --no-footprint-level-first --json > "$OUT/all_levels.json"
"$S" eval --queries "$BR" --bundle "$B" --centre-crop-only --json > "$OUT/centre_crop_only.json"
# The tile side: Brighton cut at 100 m like the other regions.
B100="$HOME/.cache/skyloc/bundle/default-brighton-100m.skyb"
SKYLOC_BRIGHTON_TILE_SIDE_M=100 SKYLOC_BUNDLE="$B100" bash scripts/build-bundle.sh
"$S" eval --queries "$BR" --bundle "$B100" --json > "$OUT/brighton_100m.json"
# The previous rerank defaults (the paper's ADF and F_dist) without the tile confirmation.
"$S" eval --queries "$BR" --bundle "$B" --adf paper --score f_dist --min-confirming-tiles 1 --json > "$OUT/previous_defaults.json"
AQ=(--queries "$DATA/aero-vloc-sample/queries/queries.csv" --images "$DATA/aero-vloc-sample/queries")
"$S" eval "${AQ[@]}" --bundle "$B" --json > "$OUT/aero_vloc.json"
"$S" eval "${AQ[@]}" --bundle "$B" --min-confirming-tiles 1 --json > "$OUT/aero_vloc_no_confirmation.json"
# A photo from elsewhere: the aero-vloc query against a Brighton-only bundle.
BB="$HOME/.cache/skyloc/bundle/brighton-only.skyb"
"$S" bundle "$DATA/brighton-beach/reference" --model models/skyloc.onnx --out "$BB" --tile-side-m 40 --max-keypoints 512 > /dev/null
"$S" eval "${AQ[@]}" --bundle "$BB" --json > "$OUT/elsewhere.json"
"$S" eval "${AQ[@]}" --bundle "$BB" --min-confirming-tiles 1 --json > "$OUT/elsewhere_no_confirmation.json"
# OrthoLoC: the oblique frame with its calibrated intrinsics, pose compared with its 6-DoF truth.
OL="$DATA/ortholoc-demo"
"$S" locate "$OL/query/urban_residential.jpg" --bundle "$B" --intrinsics "$OL/gt/urban_residential_intrinsics.json" \
  --pose-gt "$OL/gt/urban_residential_extrinsics.json" --json > "$OUT/ortholoc.json"
"$S" locate "$OL/query/urban_residential.jpg" --bundle "$B" --intrinsics "$OL/gt/urban_residential_intrinsics.json" \
  --pose-gt "$OL/gt/urban_residential_extrinsics.json" --adf paper --score f_dist --json > "$OUT/ortholoc_paper_f_dist.json"
# The frame against one orthophoto at a time: its own date's (DOP) and the other date's (xDOP).
for which in DOP xDOP; do
  T="$(mktemp -d)"
  ln -s "$OL/reference/urban_residential_$which.tif" "$T/"
  "$S" bundle "$T" --crs "$T=LOCAL" --model models/skyloc.onnx --out "$OUT/../ol.skyb" --tile-side-m 100 --max-keypoints 512 > /dev/null
  "$S" locate "$OL/query/urban_residential.jpg" --bundle "$OUT/../ol.skyb" --intrinsics "$OL/gt/urban_residential_intrinsics.json" \
    --pose-gt "$OL/gt/urban_residential_extrinsics.json" --json > "$OUT/ortholoc_only_$which.json"
  rm -rf "$T" "$OUT/../ol.skyb"
done
# The tile side: Brighton-only bundles cut at each side, the photo described whole and by its
# centre alone.
for side in 30 40 50 60 80 100; do
  "$S" bundle "$DATA/brighton-beach/reference" --model models/skyloc.onnx --out "$OUT/side.skyb" \
    --tile-side-m $side --max-keypoints 512 > /dev/null
  "$S" eval --queries "$BR" --bundle "$OUT/side.skyb" --json > "$OUT/side_${side}m.json"
  "$S" eval --queries "$BR" --bundle "$OUT/side.skyb" --centre-crop-only --json > "$OUT/side_${side}m_centre.json"
done
# The automatic side (the CLI's default): from the photos' footprints, and without photos.
"$S" bundle "$DATA/brighton-beach/reference" --model models/skyloc.onnx --out "$OUT/side.skyb" \
  --photos "$DATA/brighton-beach/images" --max-keypoints 512 > /dev/null
"$S" eval --queries "$BR" --bundle "$OUT/side.skyb" --json > "$OUT/side_auto_photos.json"
"$S" bundle "$DATA/brighton-beach/reference" --model models/skyloc.onnx --out "$OUT/side.skyb" \
  --tile-side-m auto --max-keypoints 512 > /dev/null
"$S" eval --queries "$BR" --bundle "$OUT/side.skyb" --json > "$OUT/side_auto_default.json"
rm -f "$OUT/side.skyb"
python3 scripts/eval_report.py "$OUT" > docs/results.md
echo "wrote docs/results.md"
