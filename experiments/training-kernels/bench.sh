#!/usr/bin/env bash
# Training-step speed, interleaved: for each of ROUNDS rounds and each thread count, the
# flex training kernels, Burn's own ops on flex (`--flex-kernels false`) and the PyTorch peer
# (crates/model/peers/torch_train.py, same networks, losses and targets) time paper-3d
# (batch 2, 256 x 256), tiny-3d and tiny-2d (the recipe: batch 4, 480 x 270), median and
# fastest of RUNS after 2 warm-ups; summary.py prints the table of medians over the rounds.
# Usage (repository root, quiet machine): PYTHON=$VENV/bin/python experiments/training-kernels/bench.sh [ROUNDS] [RUNS]
set -euo pipefail
rounds=${1:-3}
runs=${2:-5}
python=${PYTHON:-python3}
cargo build --release -p xtask
xtask=target/release/xtask
out=${OUT:-target/bench-training}
mkdir -p "$out"
log="$out/raw.txt"
: >"$log"
for round in $(seq "$rounds"); do
    for threads in 1 2; do
        for kernels in true false; do
            RAYON_NUM_THREADS=$threads $xtask bench-model --no-forward --runs "$runs" --warmup 2 \
                --flex-kernels $kernels | sed "s/^/round $round threads $threads /" | tee -a "$log"
        done
        $python crates/model/peers/torch_train.py --threads "$threads" --runs "$runs" --warmup 2 \
            | sed "s/^/round $round threads $threads /" | tee -a "$log"
    done
done
python3 experiments/training-kernels/summary.py "$log"
