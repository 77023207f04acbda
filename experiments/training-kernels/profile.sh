#!/usr/bin/env bash
# Where a training step's time goes: `perf record` over `xtask bench-model` (training steps
# only, 1 thread, RUNS timed steps after 2 warm-ups) for each case, with the training kernels
# and with Burn's own ops, then the samples grouped into op classes (classify.py).
# Needs `perf` (Debian: linux-perf). Model set-up (random weights) is in the samples too
# (1-5 % with the kernels: classify.py's random-number class).
# Usage (repository root, quiet machine): experiments/training-kernels/profile.sh [RUNS]
set -euo pipefail
runs=${1:-8}
cargo build --release -p xtask
out=${OUT:-target/profile-training}
mkdir -p "$out"
for case in tiny-3d paper-3d; do
    for kernels in true false; do
        name="$case-$([ $kernels = true ] && echo kernels || echo burn-ops)"
        RAYON_NUM_THREADS=1 perf record -F 999 -o "$out/$name.data" -- target/release/xtask \
            bench-model --no-forward --train "$case" --runs "$runs" --warmup 2 --flex-kernels $kernels \
            2>/dev/null | tail -n 1
        perf report -i "$out/$name.data" --no-children --sort symbol --stdio 2>/dev/null >"$out/$name.txt"
        python3 experiments/training-kernels/classify.py "$name" "$out/$name.txt"
    done
done
