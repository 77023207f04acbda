#!/usr/bin/env bash
# Table 2 of the paper for the recipe's checkpoints: parameters (CNN / transformer / total),
# inference speed (CPU, batch 1, at the recipe's 480 x 270 and the paper's 960 x 540) and
# detection accuracy (pycocotools' numbers on the synthetic and the robot-grid test plants).
# Usage (repository root): experiments/recipe/table2.sh [MODELS] [OUT]
#   MODELS: a folder holding tiny-3d/ and tiny-2d/ checkpoints (default assets, the shipped
#   ones); OUT: default runs/table2. Time the speed rows on an otherwise quiet machine.
# Writes OUT/{params-*.json,speed.txt,<set>/<model>.coco.json,table2.md}; for the shipped
# checkpoints also copies them to experiments/recipe/results/table2/.
set -euo pipefail
models=${1:-assets}
out=${2:-runs/table2}
here=$(cd "$(dirname "$0")" && pwd)
X=target/release/xtask
cargo build --release -p xtask
mkdir -p "$out"
# The test plants of the recipe (evaluate.sh generates the same ones: seeds 101 and 102).
gen() { [ -f "data/$1/dataset.json" ] || nice -n 5 $X generate --plants 4 --views "$2" \
  --out "data/$1" --seed "$3" --camera "$4" --width 480 --height 270 --test-plants 4 --no-pcd \
  --frame plant; }
gen synth-test 500 101 random; gen real-test 600 102 robot
for pair in synth-test:synthetic-random real-test:real-random; do
    set_=${pair%%:*} experiment=${pair#*:}
    # The detections of every test view of the experiment (one short repetition of tracking
    # comes with them and is not used here). `eval` reuses a detections file only when it
    # records the same weights (SHA-256) and dataset, so a file of earlier checkpoints is
    # never scored.
    $X eval --model "$models/tiny-3d,$models/tiny-2d" \
        --data "data/$set_" --experiment "$experiment" --reps 1 --len 100 --seed 0 \
        --out "$out/$set_" --overwrite > "$out/$set_.log"
    for m in tiny-3d tiny-2d; do
        $X cocoeval --data "data/$set_" --detections "$out/$set_/detections/$m.json" --split test \
            > "$out/$set_/$m.coco.json"
    done
done
for m in tiny-3d tiny-2d; do
    $X params --config "$models/$m/config.json" --json > "$out/params-$m.json"
done
RAYON_NUM_THREADS=2 $X bench-model --no-train --preset "$models/tiny-3d/config.json" \
    --preset "$models/tiny-2d/config.json" --runs 20 --warmup 3 > "$out/speed.txt"
python3 "$here/table2.py" "$out" "$models" | tee "$out/table2.md"
# The small files a reader needs, committed beside the other tables.
if [ "$models" = assets ]; then
    keep=experiments/recipe/results/table2
    mkdir -p "$keep/synth-test" "$keep/real-test"
    cp "$out"/table2.md "$out"/speed.txt "$out"/params-*.json "$keep/"
    for s in synth-test real-test; do cp "$out/$s"/*.coco.json "$keep/$s/"; done
fi
