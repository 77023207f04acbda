#!/usr/bin/env bash
# Checks, from a clone, that the committed checkpoints (assets/tiny-3d, assets/tiny-2d: the
# recipe's runs behind RESULTS.md) and the seeded test plants reproduce a committed table to
# the printed digit: Table 3 at the chosen settings on Synthetic-Random and on the robot grid
# (experiments/recipe/results/synthetic-tuned/table.md, real-tuned/table.md; the robot-grid
# plants in the plant frame, as the checkpoints were trained). Exit 0 and "reproduced" when
# both tables are identical, the diffs and exit 1 otherwise. About 5 minutes on 2 cores
# (generating the 4,400 test views is most of it).
# Usage (repository root): experiments/recipe/check_reproduction.sh [OUT]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-runs/check-reproduction}
X=target/release/xtask
cargo build --release -p xtask
[ -f data/synth-test/dataset.json ] || $X generate --plants 4 --views 500 --out data/synth-test \
  --seed 101 --camera random --width 480 --height 270 --test-plants 4 --no-pcd
[ -f data/real-test/dataset.json ] || $X generate --plants 4 --views 600 --out data/real-test \
  --seed 102 --camera robot --width 480 --height 270 --test-plants 4 --no-pcd --frame plant
rm -rf "$out" "$out-real"
# shellcheck disable=SC2046 # the flags files are one line of separate eval flags
$X eval --model assets/tiny-3d,assets/tiny-2d --data data/synth-test \
  --experiment synthetic-random --reps 5 --len 100 --seed 0 --out "$out" \
  $(cat "$here/results/chosen-synthetic.flags") > "$out.log"
# shellcheck disable=SC2046
$X eval --model assets/tiny-3d,assets/tiny-2d --data data/real-test \
  --experiment all --reps 5 --len 100 --seed 0 --out "$out-real" \
  $(cat "$here/results/chosen-real.flags") > "$out-real.log"
status=0
for pair in "synthetic-tuned:$out" "real-tuned:$out-real"; do
  committed=$here/results/${pair%%:*}/table.md run=${pair#*:}/table.md
  if diff "$committed" "$run"; then
    echo "reproduced: $run equals ${committed#"$here/"}"
  else
    echo "NOT reproduced: the diff above is the committed table (<) against this run (>)"
    status=1
  fi
done
exit $status
