#!/usr/bin/env bash
# The paper's Tables 4 and 5 at this machine's scale (docs/RECIPE.md, "Ablations"), each run
# on the recipe's schedule (experiments/recipe/train.sh: 36,000 iterations, the learning
# rate halved at 21,600 and 28,800), at most two runs at a time at one thread each:
# * Table 4 at the recipe's settings (Kaiming init, backbone learning-rate factor 1):
#   tiny-3d with ResNet-18-like (2, 2, 2, 2) blocks at the tiny width (20), against the
#   recipe's tiny-3d (ResNet-10-like, one block a stage). At these settings a ResNet-34-like
#   run does not learn (deep_backbone_check.sh; docs/RESULTS.md, "Backbone depth"); the
#   depth series with all three depths, on the zero residual init and DETR's factor 0.1, is
#   depth_series.sh (`depth_series.sh RUNS 36000` for this schedule);
# * Table 5, training data: tiny-3d and tiny-2d on the robot grid only, against the recipe's
#   runs on synthetic + robot grid.
# The call stops its runs MINUTES (default 120) after it started, each with a checkpoint,
# and the next call resumes them (`--resume --stop-after 36000`); a run that has done its
# 36,000 iterations is left alone. When a slot frees, the next run in the list starts.
# When a table's runs are done, it is scored on the robot-grid test plants with the
# paper's evaluation settings (the ablations' own; the recipe's chosen settings were tuned
# on the baseline runs) and copied to experiments/recipe/results/table4-recipe/ and table5/.
# Usage (repository root, after train.sh): experiments/recipe/ablations.sh [RUNS] [MINUTES]
set -euo pipefail
runs=${1:-runs/recipe}
minutes=${2:-120}
here=$(cd "$(dirname "$0")" && pwd)
X=target/release/xtask
steps=36000
deadline=$(( $(date +%s) + minutes * 60 ))
cargo build --release -p xtask
common="--size-scale 0.5 --queries 30 --lr 5e-4 --aux-loss \
  --background-weight 0.1 --batch-size 4 --val-views 40 --seed 0 --checkpoint-every 100 \
  --query-source selected-with-content --box-size-init 0.05 --id-classes sequence \
  --lr-steps 21600,28800"
both="--data data/synth-train --real data/real-train --real-repeat 1 --epochs 125"
# The robot grid alone holds 280 training views (70 batches an epoch).
grid="--real data/real-train --real-repeat 1 --epochs 520"

# shellcheck source=lib.sh
source "$here/lib.sh"
# train NAME FLAGS...: starts the run, resumes it, or leaves it when its schedule is done;
# it stops at the call's deadline.
train() {
  local name=$1 dir=$runs/$1; shift
  local n left; n=$(done_steps "$dir")
  if [ "$n" -ge "$steps" ]; then echo "$name: done ($n iterations)"; return; fi
  left=$(( (deadline - $(date +%s)) / 60 ))
  if [ "$left" -lt 5 ]; then echo "$name: $n of $steps iterations; no time left in this call"; return; fi
  if [ -f "$dir/run.json" ]; then
    RAYON_NUM_THREADS=1 $X train --out "$dir" --resume --stop-after $steps --max-minutes "$left"
  else
    RAYON_NUM_THREADS=1 $X train --out "$dir" --stop-after $steps --max-minutes "$left" "$@"
  fi
}
rt="--data data/real-test --experiment all --reps 5 --len 100 --seed 0"
out=$runs/ablations
mkdir -p "$out"
# score TABLE RUN...: scores the table once every run in it has done its schedule.
score() {
  local table=$1 r n models=""; shift
  for r in "$@"; do
    n=$(done_steps "$runs/$r")
    if [ "$n" -lt "$steps" ]; then
      echo "$table: $r has $n of $steps iterations; run this script again to continue"; return
    fi
    models=${models:+$models,}$runs/$r
  done
  [ -f "$out/$table/table.csv" ] || $X eval --model "$models" $rt --out "$out/$table" > "$out/$table.log"
  mkdir -p "$here/results/$table"
  cp "$out/$table/table.md" "$out/$table/table.csv" "$out/$table/eval.json" "$here/results/$table/"
  echo "$table: done, results/$table"
}
# The runs, longest first among the unfinished ones, two at a time: NAME then its flags.
recipe="--backbone-lr-factor 1"
r18="--preset tiny-3d --backbone 18 --backbone-width 20"
queue=(
  "tiny-3d-grid --preset tiny-3d $recipe $common $grid"
  "tiny-2d-grid --preset tiny-2d $recipe $common $grid"
  "tiny-3d-r18 $r18 $recipe $common $both"
)
for spec in "${queue[@]}"; do
  # `wait -n` returns at once (127) for jobs that ended before it; `jobs -r` counts the
  # ones still running.
  while [ "$(jobs -rp | wc -l)" -ge 2 ]; do wait -n || true; done
  # shellcheck disable=SC2086 # the flag lists are word lists
  train $spec >> "$runs/${spec%% *}.log" 2>&1 &
done
wait
score table5 tiny-3d tiny-3d-grid tiny-2d tiny-2d-grid
# Depth at the recipe's settings (its ResNet-34-like run does not learn, so it has 10 and 18).
score table4-recipe tiny-3d tiny-3d-r18
