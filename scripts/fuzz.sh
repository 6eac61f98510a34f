#!/usr/bin/env bash
# One long libFuzzer run of one fuzz target (fuzz/targets.rs), on nightly Rust:
#
#   bash scripts/fuzz.sh TARGET SECONDS
#   bash scripts/fuzz.sh --merge TARGET     (only the merge below)
#
# Needs `rustup toolchain install nightly` and `cargo install cargo-fuzz`.
# New interesting inputs go to the git-ignored working corpus fuzz/work/TARGET;
# afterwards the ones that add coverage to the committed corpus fuzz/corpus/TARGET
# (libFuzzer's -merge=1) are added to it in the order of their names (SHA-1s of
# their bytes: a sample, neither only the small shallow inputs nor only the big
# ones) while it stays small: each file <= 16 KiB, the folder <= 128 KiB and 256 files. Appends one line
# to fuzz/RUNS.md and copies crash, timeout and out-of-memory inputs to
# tests/fuzz_regressions/TARGET/, which tests/fuzz_short.rs replays.
set -euo pipefail

usage="usage: bash scripts/fuzz.sh TARGET SECONDS | --merge TARGET"
if [ "${1:-}" = --merge ]; then
    target=${2:?$usage}
    seconds=
else
    target=${1:?$usage}
    seconds=${2:?$usage}
fi
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
[ -f "fuzz/fuzz_targets/$target.rs" ] || { echo "no fuzz target $target" >&2; exit 2; }

target_dir=${SKYLOC_FUZZ_TARGET_DIR:-$HOME/.cache/skyloc/fuzz-target}
# The same build flags for the run and the merge, so the merge reuses the build.
fuzz=(cargo +nightly fuzz run --codegen-units 16 --target-dir "$target_dir" "$target")
corpus=$root/fuzz/corpus/$target
work=$root/fuzz/work/$target
artifacts=$root/fuzz/artifacts/$target
regressions=$root/tests/fuzz_regressions/$target
mkdir -p "$corpus" "$work" "$artifacts"
# The working corpus's inputs that add coverage, by name, into the committed one.
merge() {
    [ -n "$(ls -A "$work")" ] || return 0
    local tmp
    tmp=$(mktemp -d)
    cp "$corpus"/* "$tmp"/
    if ! "${fuzz[@]}" "$tmp" "$work" -- -merge=1 -rss_limit_mb=2048 -max_len=65536 -timeout=60 \
        >>"$log" 2>&1; then
        echo "merge failed; see $log" >&2
        rm -rf "$tmp"
        return 0
    fi
    local total count added=0 size name
    total=$(cat "$corpus"/* | wc -c)
    count=$(ls "$corpus" | wc -l)
    while read -r size name; do
        [ -e "$corpus/$name" ] && continue
        [ "$size" -le 16384 ] || continue
        [ "$count" -lt 256 ] || break
        [ $((total + size)) -le 131072 ] || continue
        cp "$tmp/$name" "$corpus/$name"
        total=$((total + size))
        count=$((count + 1))
        added=$((added + 1))
    done < <(cd "$tmp" && stat -c '%s %n' -- * | sort -k 2)
    rm -rf "$tmp"
    echo "$added inputs merged into fuzz/corpus/$target ($count files, $total bytes)"
}

if [ -z "$seconds" ]; then
    log=${TMPDIR:-/tmp}/skyloc-fuzz-$target-merge.log
    merge
    exit 0
fi

stamp=$(date -u +%Y%m%dT%H%M%SZ)
log=${TMPDIR:-/tmp}/skyloc-fuzz-$target-$stamp.log
before=$(ls "$artifacts")

# Build first, so that the hours below are fuzzing hours, not compile time.
cargo +nightly fuzz build --codegen-units 16 --target-dir "$target_dir" "$target" >"$log" 2>&1 ||
    { echo "cargo fuzz build failed; see $log" >&2; exit 1; }
echo "fuzzing $target for $seconds s; log: $log"
start=$(date +%s)
cpu_file=$(mktemp)
set +e
# CPU time as well as wall time: a run that shares the cores with other work fuzzes for less
# than its wall-clock hours.
/usr/bin/time -f '%U %S' -o "$cpu_file" "${fuzz[@]}" "$work" "$corpus" -- \
    -max_total_time="$seconds" -rss_limit_mb=2048 -max_len=65536 -timeout=60 \
    -print_final_stats=1 -artifact_prefix="$artifacts/" >>"$log" 2>&1
status=$?
set -e
elapsed=$(( $(date +%s) - start ))
cpu_hours=$(tail -n 1 "$cpu_file" | awk '{ printf "%.3f", ($1 + $2) / 3600 }' 2>/dev/null || echo "?")
rm -f "$cpu_file"

execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$' || true)
execs=${execs:-$(grep -o '^Done [0-9]* runs' "$log" | tail -1 | grep -o '[0-9]*' || true)}
execs=${execs:-0}

crashes=0
for f in "$artifacts"/*; do
    [ -e "$f" ] || continue
    name=$(basename "$f")
    grep -qxF "$name" <<<"$before" && continue
    case $name in
        crash-* | timeout-* | oom-*)
            mkdir -p "$regressions"
            cp "$f" "$regressions/$name"
            crashes=$((crashes + 1))
            echo "found $name: copied to tests/fuzz_regressions/$target/"
            ;;
    esac
done
if [ "$status" -ne 0 ] && [ "$crashes" -eq 0 ]; then
    echo "cargo fuzz exited $status without an artifact; see $log" >&2
fi

if [ "$crashes" -eq 0 ]; then merge; fi

hours=$(awk -v s="$elapsed" 'BEGIN { printf "%.3f", s / 3600 }')
commit=$(git rev-parse --short HEAD)
git diff --quiet HEAD -- src fuzz/targets.rs || commit="$commit+changes"
runs=$root/fuzz/RUNS.md
[ -f "$runs" ] || printf '%s\n\n%s\n%s\n' "# Fuzz runs (scripts/fuzz.sh)" \
    "| date (UTC) | target | hours | CPU hours | executions | crashes | commit |" \
    "|---|---|---|---|---|---|---|" >"$runs"
printf '| %s | %s | %s | %s | %s | %s | %s |\n' "$(date -u '+%Y-%m-%d %H:%M')" "$target" "$hours" \
    "$cpu_hours" "$execs" "$crashes" "$commit" >>"$runs"
echo "$target: $hours h ($cpu_hours h CPU), $execs executions, $crashes crashes (fuzz/RUNS.md)"
