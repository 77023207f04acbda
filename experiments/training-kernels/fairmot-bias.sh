#!/usr/bin/env bash
# The fairmot-tiny training step before and after its biased convolutions (the neck's and the
# heads' 3x3 convolutions, which have a bias and no batch norm) took the flex training kernel,
# on the recipe's data and settings (experiments/recipe/fairmot.sh), one thread as the recipe
# runs it, the two runners alternating so that both see the same machine.
#   before  the runner at commit 380996d (the last one before), built by you:
#           git worktree add ../before 380996d && (cd ../before && cargo build --release -p xtask)
#   now     this checkout's runner (built here)
# Usage: BEFORE=../before/target/release/xtask experiments/training-kernels/fairmot-bias.sh [ITERS] [ROUNDS]
#        (from the repository root, after experiments/recipe/train.sh made data/, on an
#        otherwise quiet machine). The median step is over all but the first 5 iterations.
# Writes runs/fairmot-bias/ and prints one line per run.
set -euo pipefail
iters=${1:-60}
rounds=${2:-2}
before=${BEFORE:?set BEFORE to the xtask binary built at commit 380996d}
cargo build --release -p xtask
now=target/release/xtask
out=runs/fairmot-bias
mkdir -p "$out"
for round in $(seq "$rounds"); do
  for which in before now; do
    bin=$now; [ "$which" = before ] && bin=$before
    dir=$out/$which-$round
    rm -rf "$dir"
    RAYON_NUM_THREADS=1 "$bin" train --preset fairmot-tiny --out "$dir" \
      --data data/synth-train --real data/real-train --real-repeat 1 --size-scale 0.5 \
      --lr 5e-4 --backbone-lr-factor 1 --epochs 125 --batch-size 4 --val-views 0 --seed 0 \
      --checkpoint-every 0 --lr-steps 21600,28800 --stop-after "$iters" > "$dir.log" 2>&1
    python3 - "$dir" "$which" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1] + "/log.csv")))
s = [float(r["seconds"]) for r in rows[5:]]
print(f"{sys.argv[2]:6s} iterations {len(rows)}: median {statistics.median(s):.3f} s, "
      f"mean {statistics.mean(s):.3f} s a step; loss at the last {float(rows[-1]['total']):.4f}")
PY
  done
done
