#!/usr/bin/env bash
# FairMOT's row of the paper's Table 3 at this machine's scale: fairmot-tiny trained on the
# tiny MOT-DETRs' data and schedule (experiments/recipe/train.sh: synthetic + robot grid,
# 36,000 iterations, the learning rate halved at 21,600 and 28,800; docs/RECIPE.md,
# "FairMOT"), at one thread so that a second run can share the 2-core machine. The run stops
# after MINUTES (default 120) with a checkpoint, and the next call resumes it
# (`--resume --stop-after 36000`); a run that has done its schedule is left alone.
# Usage (repository root, data from RECIPE.md section 1):
#   experiments/recipe/fairmot.sh [RUNS] [MINUTES]
set -euo pipefail
runs=${1:-runs/recipe}
minutes=${2:-120}
X=target/release/xtask
steps=36000
cargo build --release -p xtask
# shellcheck source=lib.sh
source "$(dirname "$0")/lib.sh"
dir=$runs/fairmot-tiny
n=$(done_steps "$dir")
if [ "$n" -ge "$steps" ]; then
  echo "fairmot-tiny: done ($n iterations)"
elif [ -f "$dir/run.json" ]; then
  RAYON_NUM_THREADS=1 $X train --out "$dir" --resume --stop-after $steps --max-minutes "$minutes"
else
  RAYON_NUM_THREADS=1 $X train --preset fairmot-tiny --out "$dir" \
    --data data/synth-train --real data/real-train --real-repeat 1 --size-scale 0.5 \
    --lr 5e-4 --backbone-lr-factor 1 --epochs 125 --batch-size 4 --val-views 40 --seed 0 \
    --checkpoint-every 100 --lr-steps 21600,28800 \
    --stop-after $steps --max-minutes "$minutes"
fi
