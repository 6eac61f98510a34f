#!/usr/bin/env bash
# The main job. Until the browser demo lands (it needs the trained models), this
# builds the `skyloc` CLI and runs it on the default region: the Brighton Beach
# orthophoto and photos (or any folder of the same shape via SKYLOC_DATA), showing
# what the pipeline reads — georeferenced tiles, each photo's EXIF GNSS placed on
# them, the camera model from EXIF — and the other bundled reference regions.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
DATA="${SKYLOC_DATA:-$(cd .. && pwd)/shared/data}"

cargo build --quiet --bin skyloc
SKYLOC="$CARGO_TARGET_DIR/debug/skyloc"

echo "== Brighton Beach (default region)"
"$SKYLOC" region "$DATA/brighton-beach/reference" --photos "$DATA"/brighton-beach/images/*.JPG
"$SKYLOC" photo "$DATA/brighton-beach/images/DJI_0024.JPG"
echo
echo "== other reference regions"
"$SKYLOC" region "$DATA/aero-vloc-sample/map"
"$SKYLOC" region "$DATA/wildnav-turku/map"
"$SKYLOC" region "$DATA/ortholoc-demo/reference" --crs LOCAL
