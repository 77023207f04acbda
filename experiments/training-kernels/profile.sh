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
# A real training run (the recipe's command, 60 iterations, data pipeline and multi-scale
# sizes included), when the recipe's training data is there (RECIPE.md section 1).
if [ -d data/synth-train ] && [ -d data/real-train ]; then
    rm -rf "$out/train-run"
    RAYON_NUM_THREADS=1 perf record -F 999 -o "$out/train.data" -- target/release/xtask train \
        --preset tiny-3d --data data/synth-train --real data/real-train --real-repeat 1 \
        --size-scale 0.5 --queries 30 --lr 5e-4 --backbone-lr-factor 1 --aux-loss \
        --background-weight 0.1 --epochs 100 --batch-size 4 --val-views 40 --seed 0 \
        --checkpoint-every 100 --query-source selected-with-content --box-size-init 0.05 \
        --id-classes sequence --lr-steps 5500,7000 --out "$out/train-run" --stop-after 60 >/dev/null 2>&1
    perf report -i "$out/train.data" --no-children --sort symbol --stdio 2>/dev/null >"$out/train.txt"
    python3 experiments/training-kernels/classify.py "tiny-3d-kernels, xtask train (60 iterations)" "$out/train.txt"
fi
