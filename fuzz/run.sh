#!/usr/bin/env bash
# Runs every fuzz target for SECONDS each on the stable toolchain, without cargo-fuzz:
# the same instrumentation flags cargo-fuzz passes (SanitizerCoverage through LLVM's
# sancov pass, `--cfg fuzzing`), debug assertions and overflow checks on, no sanitizer.
# Memory is checked as well as panics: any single allocation above MALLOC_MB (libFuzzer's
# -malloc_limit_mb) or a resident size above 2 GB is a failure, so a number in a file
# that allocates in proportion to itself is caught.
# Seeds: the oracle and test files of tests/data (and small hand-made inputs).
# Usage: fuzz/run.sh [SECONDS] [MALLOC_MB]   (from anywhere; exit 1 on the first failure)
#        FUZZ_RUNS=N fuzz/run.sh               (N inputs per target, seed 1: deterministic, CI's)
set -euo pipefail
seconds=${1:-30}
malloc_mb=${2:-256}
cd "$(dirname "$0")"
root=$(cd .. && pwd)
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}/fuzz"
export RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Cdebug-assertions -Coverflow-checks"
# An explicit --target (as cargo-fuzz passes) keeps RUSTFLAGS off the build scripts and
# proc macros, which run on the host and would not link without libFuzzer's symbols.
host=$(rustc -vV | sed -n 's/^host: //p')
start=$(date +%s)
cargo build --release --bins --target "$host"
echo "fuzz: build took $(( $(date +%s) - start )) s"

corpus=$(mktemp -d)
trap 'rm -rf "$corpus"' EXIT
seed() { # target, files...
    local t=$1; shift
    mkdir -p "$corpus/$t"
    for f in "$@"; do [ -f "$f" ] && cp "$f" "$corpus/$t/$(echo "$f" | tr '/' '_')"; done
    return 0
}
shopt -s nullglob globstar
seed coco_gt_reader "$root"/tests/data/**/gt.json
seed coco_dets_reader "$root"/tests/data/**/detections.json "$root"/tests/data/**/dets.json
seed motchallenge_reader "$root"/tests/data/**/*.txt
seed pcd_reader "$root"/tests/data/**/*.pcd "$root"/crates/*/tests/data/**/*.pcd
printf 'FIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3 0\nnan nan nan 16711680\n' \
    >"$corpus/pcd_reader/ascii.pcd"
seed detections_reader "$root"/tests/data/**/*.jsonl "$root"/crates/*/tests/data/**/*.jsonl
printf '{"frame": 1, "bbox": [1, 2, 3, 4], "score": 0.9, "embedding": [1.0, 0.0], "position": [0.1, 0.2, 0.3]}\n{"frame": 3, "bbox": [0, 0, 1, 1], "score": 0.5}\n' \
    >"$corpus/detections_reader/two.jsonl"

for target in coco_gt_reader coco_dets_reader motchallenge_reader pcd_reader detections_reader; do
    mkdir -p "$corpus/$target" "$corpus/artifacts-$target"
    echo "fuzz: $target for ${FUZZ_RUNS:-$seconds s}${FUZZ_RUNS:+ inputs}"
    if [ -n "${FUZZ_RUNS:-}" ]; then limit="-runs=$FUZZ_RUNS -seed=1"; else limit="-max_total_time=$seconds"; fi
    # shellcheck disable=SC2086 # $limit is two options or one
    if ! "$CARGO_TARGET_DIR/$host/release/$target" "$corpus/$target" \
        $limit -malloc_limit_mb="$malloc_mb" -rss_limit_mb=2048 \
        -timeout=10 -print_final_stats=1 -artifact_prefix="$corpus/artifacts-$target/" \
        2>"$corpus/$target.log"; then
        tail -n 40 "$corpus/$target.log"
        for a in "$corpus/artifacts-$target"/*; do
            echo "fuzz: $target failed on $(basename "$a") (base64):"; base64 -w0 "$a"; echo
        done
        exit 1
    fi
    grep -E '^stat::number_of_executed_units|^Done' "$corpus/$target.log" || tail -n 3 "$corpus/$target.log"
done
echo "fuzz: all targets clean, $(( $(date +%s) - start )) s in all"
