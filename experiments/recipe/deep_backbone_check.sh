#!/usr/bin/env bash
# What a ResNet-34-like tiny-3d needs to learn from scratch (docs/RESULTS.md, "Backbone
# depth"): the first 1,160 iterations (4 epochs) of the recipe's run (ablations.sh's flags)
# with the backbone's residual init (kaiming, zero) crossed with its learning-rate factor
# (1, the recipe's; 0.1, DETR's), then the runs' detection loss and validation mAP@0.5
# side by side with the recipe's tiny-3d, and tiny-3d with ResNet-18-like blocks (if RUNS
# holds them), into results/table4/deep-backbone.md. The runs are deterministic, so runs
# trained further (or resumed) give the same table. Four runs of 1,160 ResNet-34-like
# iterations, two at a time at one thread each: about 25 minutes a pair on the 2-core dev
# machine. Resumable: a run that has its 1,160 iterations is left alone. With LONG=1 the
# recipe-settings run (kaiming, 1) then goes on to 16,820 iterations (about 3 hours more),
# for results/table4/kaiming-long.md: it still had not learnt.
# Usage (repository root, after train.sh): [LONG=1] experiments/recipe/deep_backbone_check.sh [RUNS]
set -euo pipefail
runs=${1:-runs/recipe}
here=$(cd "$(dirname "$0")" && pwd)
X=target/release/xtask
steps=1160
cargo build --release -p xtask
# ablations.sh's flags but the learning-rate factor (here per run).
flags="--preset tiny-3d --backbone 34 --backbone-width 20 --size-scale 0.5 --queries 30 \
  --lr 5e-4 --aux-loss --background-weight 0.1 --batch-size 4 --val-views 40 --seed 0 \
  --checkpoint-every 100 --query-source selected-with-content --box-size-init 0.05 \
  --id-classes sequence --lr-steps 21600,28800 --data data/synth-train --real data/real-train \
  --real-repeat 1 --epochs 125"
# shellcheck source=lib.sh
source "$here/lib.sh"
out=$runs/deep-backbone
mkdir -p "$out"
# probe INIT FACTOR [STEPS]: trains (or resumes) r34-INIT-bbFACTOR to STEPS iterations.
probe() {
  local dir=$out/r34-$1-bb$2 n=${3:-$steps}
  if [ "$(done_steps "$dir")" -ge "$n" ]; then return; fi
  if [ -f "$dir/run.json" ]; then
    RAYON_NUM_THREADS=1 $X train --out "$dir" --resume --stop-after "$n"
  else
    # shellcheck disable=SC2086 # a word list
    RAYON_NUM_THREADS=1 $X train --out "$dir" --stop-after $steps $flags \
      --residual-init "$1" --backbone-lr-factor "$2"
  fi
}
probe kaiming 1 > "$out/kaiming-1.log" 2>&1 &
probe zero 1 > "$out/zero-1.log" 2>&1 &
wait
probe kaiming 0.1 > "$out/kaiming-0.1.log" 2>&1 &
probe zero 0.1 > "$out/zero-0.1.log" 2>&1 &
wait
refs=()
for r in tiny-3d tiny-3d-r18; do [ -f "$runs/$r/epochs.csv" ] && refs+=("$runs/$r"); done
mkdir -p "$here/results/table4"
python3 "$here/training_curves.py" 580,870,$steps "${refs[@]}" \
  "$out/r34-kaiming-bb1" "$out/r34-zero-bb1" "$out/r34-kaiming-bb0.1" "$out/r34-zero-bb0.1" \
  > "$here/results/table4/deep-backbone.md"
cat "$here/results/table4/deep-backbone.md"
if [ "${LONG:-0}" = 1 ]; then
  probe kaiming 1 16820 > "$out/kaiming-1-long.log" 2>&1
  python3 "$here/training_curves.py" 2900,8700,16820 "${refs[@]}" "$out/r34-kaiming-bb1" \
    > "$here/results/table4/kaiming-long.md"
  cat "$here/results/table4/kaiming-long.md"
fi
