#!/usr/bin/env bash
# Table 4's depth series on a schedule one call of this script can finish on the 2-core dev
# machine (docs/RESULTS.md, "Backbone depth"): tiny-3d with ResNet-10-like (the preset's, one
# block a stage), ResNet-18-like (2, 2, 2, 2) and ResNet-34-like (3, 4, 6, 3) blocks at the
# tiny width (20), every depth with the zero residual init and DETR's backbone learning-rate
# factor 0.1 (without both the ResNet-34-like run does not learn: deep_backbone_check.sh),
# otherwise ablations.sh's flags, for STEPS iterations (default 5,000) with the learning rate
# halved at 60 % and 80 % of them (the recipe's 36,000-iteration schedule, shortened: at the
# pace below its ResNet-34-like run alone needs about 11 hours). Two runs at a time
# at one thread each, longest first: the ResNet-34-like run on one core (about 1.1 s a step
# on the 2-core dev machine beside a second run, validation included) while the
# ResNet-18-like run (about 0.8 s) and then the ResNet-10-like run share the other, so
# 5,000 iterations take about 100 minutes. Resumable: a run that has its
# STEPS iterations is left alone, an interrupted one is resumed (`--resume`), and the table is
# scored once all three are done: the robot-grid test plants at the paper's evaluation
# settings, 5 repetitions of 100-view sequences, seed 0, into results/table4/depth-STEPS/,
# with the runs' validation curves beside it (curves.md).
# Usage (repository root):
#   experiments/recipe/depth_series.sh [RUNS] [STEPS]
set -euo pipefail
runs=${1:-runs/recipe}
steps=${2:-5000}
here=$(cd "$(dirname "$0")" && pwd)
X=target/release/xtask
cargo build --release -p xtask
# The recipe's training sets (docs/RECIPE.md, section 1) and evaluate.sh's robot-grid test
# plants, generated when missing (robot grids in the plant frame, as every recipe run).
gen() { [ -f "data/$1/dataset.json" ] || $X generate --out "data/$1" --width 480 --height 270 \
  --no-pcd "${@:2}"; }
gen synth-train --plants 40 --views 25 --seed 1 --camera random --test-plants 0 --val-fraction 0.1
gen real-train --plants 8 --views 40 --seed 2 --camera robot --test-plants 0 --val-fraction 0.125 \
  --frame plant
gen real-test --plants 4 --views 600 --seed 102 --camera robot --test-plants 4 --frame plant
first=$(( steps * 6 / 10 )) second=$(( steps * 8 / 10 ))
flags="--residual-init zero --backbone-lr-factor 0.1 --size-scale 0.5 --queries 30 --lr 5e-4 \
  --aux-loss --background-weight 0.1 --batch-size 4 --val-views 40 --seed 0 \
  --checkpoint-every 100 --query-source selected-with-content --box-size-init 0.05 \
  --id-classes sequence --lr-steps $first,$second \
  --data data/synth-train --real data/real-train --real-repeat 1 --epochs 125"
# shellcheck source=lib.sh
source "$here/lib.sh"
out=$runs/depth-$steps
mkdir -p "$out"
# train NAME FLAGS...: starts the run, resumes it, or leaves it when it has its iterations.
train() {
  local dir=$out/$1; shift
  if [ "$(done_steps "$dir")" -ge "$steps" ]; then return; fi
  if [ -f "$dir/run.json" ]; then
    RAYON_NUM_THREADS=1 $X train --out "$dir" --resume --stop-after "$steps"
  else
    # shellcheck disable=SC2086 # word lists
    RAYON_NUM_THREADS=1 $X train --out "$dir" --stop-after "$steps" "$@" $flags
  fi
}
train tiny-3d-r34-zero-bb0.1 --preset tiny-3d --backbone 34 --backbone-width 20 > "$out/tiny-3d-r34-zero-bb0.1.log" 2>&1 &
(
  train tiny-3d-r18-zero-bb0.1 --preset tiny-3d --backbone 18 --backbone-width 20 > "$out/tiny-3d-r18-zero-bb0.1.log" 2>&1
  train tiny-3d-zero-bb0.1 --preset tiny-3d > "$out/tiny-3d-zero-bb0.1.log" 2>&1
) &
wait
names=(tiny-3d-zero-bb0.1 tiny-3d-r18-zero-bb0.1 tiny-3d-r34-zero-bb0.1)
for r in "${names[@]}"; do
  n=$(done_steps "$out/$r")
  if [ "$n" -lt "$steps" ]; then
    echo "$r has $n of $steps iterations (see $out/$r.log); run this script again to continue"
    exit 1
  fi
done
table=$here/results/table4/depth-$steps
[ -f "$out/table/table.csv" ] || $X eval --model "$out/${names[0]},$out/${names[1]},$out/${names[2]}" \
  --data data/real-test --experiment all --reps 5 --len 100 --seed 0 --out "$out/table" \
  > "$out/eval.log" 2>&1
mkdir -p "$table"
cp "$out/table/table.md" "$out/table/table.csv" "$out/table/eval.json" "$table/"
# Validation runs once an epoch, so the last mark is the last epoch's end (the iterations
# after it, short of an epoch, were not validated; the runs share their epochs).
last=$(tail -n 1 "$out/${names[0]}/epochs.csv" | cut -d, -f2)
python3 "$here/training_curves.py" "$(( steps / 4 )),$(( steps / 2 )),$last" \
  "$out/${names[0]}" "$out/${names[1]}" "$out/${names[2]}" > "$table/curves.md"
cat "$table/table.md" "$table/curves.md"
