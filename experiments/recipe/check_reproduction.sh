#!/usr/bin/env bash
# Checks, from a clone, that the committed checkpoints (assets/tiny-3d, assets/tiny-2d: the
# recipe's runs behind RESULTS.md) and the seeded test plants reproduce a committed table to
# the printed digit: Table 3 on Synthetic-Random at the chosen settings
# (experiments/recipe/results/synthetic-tuned/table.md). Exit 0 and "reproduced" when the
# table is identical, the diff and exit 1 otherwise. About 5 minutes on 2 cores (generating
# the 2,000 test views is most of it).
# Usage (repository root): experiments/recipe/check_reproduction.sh [OUT]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-runs/check-reproduction}
X=target/release/xtask
cargo build --release -p xtask
[ -f data/synth-test/dataset.json ] || $X generate --plants 4 --views 500 --out data/synth-test \
  --seed 101 --camera random --width 480 --height 270 --test-plants 4 --no-pcd
rm -rf "$out"
# shellcheck disable=SC2046 # the flags file is one line of separate eval flags
$X eval --model assets/tiny-3d,assets/tiny-2d --data data/synth-test \
  --experiment synthetic-random --reps 5 --len 100 --seed 0 --out "$out" \
  $(cat "$here/results/chosen-synthetic.flags") > "$out.log"
if diff "$here/results/synthetic-tuned/table.md" "$out/table.md"; then
  echo "reproduced: $out/table.md equals experiments/recipe/results/synthetic-tuned/table.md"
else
  echo "NOT reproduced: the diff above is committed table (<) against this run (>)"
  exit 1
fi
