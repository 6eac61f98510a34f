#!/usr/bin/env bash
# Reproduces docs/scale.md and results/scale.svg: synthetic version-2 bundles of 10³, 10⁴ and 10⁵
# tiles (benches/scale.rs; about 1 GiB of temporary files) timed natively, then opened in the page
# (tests/e2e/bench-open.mjs, on the www/dist that scripts/web-build.sh makes), then the table and
# the plot (scripts/scale_report.py).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
export SKYLOC_DATA="${SKYLOC_DATA:-$(cd .. && pwd)/shared/data}"
KEEP="$(mktemp -d)"
trap 'rm -rf "$KEEP"' EXIT
mkdir -p results
python3 - > results/scale-meta.json <<EOF
import json, os, platform, subprocess
cpu = next((l.split(':', 1)[1].strip() for l in open('/proc/cpuinfo') if l.startswith('model name')), platform.processor())
commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True).stdout.strip()
print(json.dumps({'when': subprocess.run(['date', '-u', '+%Y-%m-%d %H:%M UTC'], capture_output=True, text=True).stdout.strip(),
                  'machine': f'{cpu}, {os.cpu_count()} cores', 'commit': commit,
                  'loadavg': ' '.join(f'{x:.2f}' for x in os.getloadavg())}))
EOF
SKYLOC_SCALE_KEEP="$KEEP" SKYLOC_SCALE_JSON=results/scale.json cargo bench --profile dev --bench scale
bash scripts/web-build.sh
SKYLOC_E2E_OUT="$KEEP/e2e" node tests/e2e/run.mjs --bench-open "$KEEP"
cp "$KEEP/e2e/bench-open-latest.json" results/scale-page.json
python3 scripts/scale_report.py results > docs/scale.md
echo "wrote docs/scale.md and results/scale.svg"
