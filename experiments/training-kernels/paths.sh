#!/usr/bin/env bash
# The CPU recipe's tiny-3d (docs/RECIPE.md, section 2) trained through the three training
# paths for the first ITERS iterations, then their losses compared (compare_losses.py):
#   kernels  flex with the training kernels (the default)
#   burn-ops flex with Burn's own ops (`--flex-kernels false`, the reference path)
#   ndarray  Burn's ndarray backend (ND_ITERS iterations only: about 38 s a step here)
# Usage: experiments/training-kernels/paths.sh [ITERS] [ND_ITERS]   (from the repository root)
# Writes runs/paths/{kernels,burn-ops,ndarray}/ (log.csv) and prints the comparison.
set -euo pipefail
iters=${1:-300}
nd_iters=${2:-0}
cargo build --release -p xtask
xtask=target/release/xtask
[ -d data/synth-train ] || $xtask generate --plants 40 --views 25 --out data/synth-train --seed 1 \
    --camera random --width 480 --height 270 --test-plants 0 --val-fraction 0.1 --no-pcd
[ -d data/real-train ] || $xtask generate --plants 8 --views 40 --out data/real-train --seed 2 \
    --camera robot --width 480 --height 270 --test-plants 0 --val-fraction 0.125 --no-pcd --frame plant
common="--preset tiny-3d --data data/synth-train --real data/real-train --real-repeat 1 \
  --size-scale 0.5 --queries 30 --lr 5e-4 --backbone-lr-factor 1 --aux-loss \
  --background-weight 0.1 --epochs 100 --batch-size 4 --val-views 40 --seed 0 \
  --checkpoint-every 100 --query-source selected-with-content --box-size-init 0.05 \
  --id-classes sequence --lr-steps 5500,7000"
rm -rf runs/paths
mkdir -p runs/paths
# Two runs side by side at one thread each, as the recipe trains.
RAYON_NUM_THREADS=1 $xtask train $common --out runs/paths/kernels --stop-after "$iters" >runs/paths/kernels.out 2>&1 &
RAYON_NUM_THREADS=1 $xtask train $common --out runs/paths/burn-ops --flex-kernels false --stop-after "$iters" >runs/paths/burn-ops.out 2>&1 &
wait
if [ "$nd_iters" -gt 0 ]; then
    RAYON_NUM_THREADS=2 $xtask train $common --out runs/paths/ndarray --backend ndarray --stop-after "$nd_iters" >runs/paths/ndarray.out 2>&1
fi
python3 experiments/training-kernels/compare_losses.py runs/paths
