#!/usr/bin/env bash
# The network-dependent native tests on a CPU without AVX-512, whatever this machine has: they run
# under Valgrind (`--tool=none`: no checking, only its CPU emulation), whose CPUID reports AVX2 + FMA
# and no AVX-512, so tract picks its AVX2/FMA kernels instead of the AVX-512 ones the recordings
# may have been made with. Slow (tens of minutes): an on-demand check, not part of scripts/test.sh.
#   bash scripts/test-cpu-paths.sh            golden_pipeline and model_parity
#   bash scripts/test-cpu-paths.sh TEST...    those integration tests instead
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/skyloc/target}"
command -v valgrind >/dev/null || {
  [ "$(id -u)" = 0 ] || { echo "valgrind is missing (apt-get install valgrind)" >&2; exit 1; }
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq valgrind >/dev/null
}
tests=("$@")
[ ${#tests[@]} -gt 0 ] || tests=(golden_pipeline model_parity)
for t in "${tests[@]}"; do
  bin="$(cargo test --no-run --message-format=json --test "$t" 2>/dev/null |
    python3 -c 'import json,sys
for l in sys.stdin:
    m=json.loads(l)
    if m.get("reason")=="compiler-artifact" and m.get("executable") and m["target"]["kind"]==["test"]: print(m["executable"])')"
  echo "==> $t under valgrind (CPUID without AVX-512)"
  valgrind --tool=none -q "$bin" --nocapture --test-threads=1
done
