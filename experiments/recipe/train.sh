#!/usr/bin/env bash
# The CPU recipe's training (docs/RECIPE.md, section 2) on the schedule the training kernels
# allow: both tiny models side by side at one thread each, one schedule for both (the paper's
# comparison): 36,000 iterations, the learning rate halved at 60 % and 80 % of them (21,600
# and 28,800), inside the 120-minute budget (`--max-minutes 120` only as a safety stop). On
# the 2-core dev machine a tiny-3d step beside the second run takes about 0.13-0.14 s
# (crates/model/README.md, "Training speed": 3.09x the runner before the kernels), plus
# validation once an epoch, so 36,000 steps take about 90 minutes on a quiet machine and
# leave room for other work beside them; tiny-2d is faster and stops at the same count.
# Usage (repository root; data from RECIPE.md section 1): experiments/recipe/train.sh [OUT]
# Resume an interrupted run with: cargo xtask train --out OUT/tiny-3d --resume --max-minutes M
set -euo pipefail
out=${1:-runs}
cargo build --release -p xtask
common="--data data/synth-train --real data/real-train --real-repeat 1 --size-scale 0.5 \
  --queries 30 --lr 5e-4 --backbone-lr-factor 1 --aux-loss --background-weight 0.1 --epochs 125 \
  --batch-size 4 --val-views 40 --seed 0 --max-minutes 120 --checkpoint-every 100 \
  --query-source selected-with-content --box-size-init 0.05 --id-classes sequence \
  --lr-steps 21600,28800 --stop-after 36000"
RAYON_NUM_THREADS=1 target/release/xtask train --preset tiny-3d --out "$out/tiny-3d" $common &
RAYON_NUM_THREADS=1 target/release/xtask train --preset tiny-2d --out "$out/tiny-2d" $common &
wait
