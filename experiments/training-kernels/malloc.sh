#!/usr/bin/env bash
# Does glibc's allocator cost the training step its fresh pages? glibc hands allocations
# above its mmap threshold to the kernel and trims freed heap memory, so a step that frees
# and re-allocates the same large buffers may fault zeroed pages back in every iteration.
# Two arms, glibc's defaults and TUNED (GLIBC_TUNABLES: the mmap threshold at glibc's
# 64-bit maximum, 32 MiB, and no trimming), at one thread (the recipe's runs):
# 1. `bench-model --no-forward` under `perf stat` with N1 and N2 timed steps: the
#    difference over N2 - N1 steps gives the page faults (a count, whatever the load) and
#    the CPU time (task-clock) of one step of tiny-3d, tiny-2d and paper-3d;
# 2. `train` with Table 4's ResNet-34-like tiny-3d (experiments/recipe/ablations.sh) for
#    ITERS iterations on the recipe's data, the arms' order turning each round: the sum of
#    the logged step seconds after the first 8 iterations.
# Usage (repository root, after train.sh's data; quiet machine; needs perf):
#   experiments/training-kernels/malloc.sh [ROUNDS] [N1] [N2] [ITERS]
set -euo pipefail
rounds=${1:-2}
n1=${2:-2}
n2=${3:-12}
iters=${4:-40}
tuned=${TUNED:-glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=2147483647}
cargo build --release -p xtask
X=target/release/xtask
# arm ARM CMD...: runs CMD with the arm's allocator settings.
arm() {
  local which=$1; shift
  if [ "$which" = tuned ]; then GLIBC_TUNABLES=$tuned "$@"; else env -u GLIBC_TUNABLES "$@"; fi
}
# faults ARM NET RUNS: "faults msec" of one bench-model call.
faults() {
  RAYON_NUM_THREADS=1 arm "$1" perf stat -x, -e page-faults,task-clock \
    $X bench-model --no-forward --runs "$3" --warmup 1 --train "$2" 2>&1 >/dev/null \
    | awk -F, '$3 == "page-faults" { f = $1 } $3 == "task-clock" { t = $1 } END { print f, t }'
}
echo "| round | network | arm | page faults a step | CPU ms a step |"
echo "|---|---|---|---:|---:|"
for round in $(seq "$rounds"); do
  for net in tiny-3d tiny-2d paper-3d; do
    for which in default tuned; do
      read -r f1 t1 < <(faults "$which" "$net" "$n1")
      read -r f2 t2 < <(faults "$which" "$net" "$n2")
      awk -v r="$round" -v n="$net" -v a="$which" -v f1="$f1" -v f2="$f2" -v t1="$t1" \
        -v t2="$t2" -v k=$((n2 - n1)) \
        'BEGIN { printf "| %s | %s | %s | %.0f | %.1f |\n", r, n, a, (f2 - f1) / k, (t2 - t1) / k }'
    done
  done
done
echo
echo "| round | arm | train: seconds of iterations 9-$iters (sum) |"
echo "|---|---|---:|"
args="--preset tiny-3d --backbone 34 --backbone-width 20 --size-scale 0.5 --queries 30 --lr 5e-4 \
  --backbone-lr-factor 1 --aux-loss --background-weight 0.1 --batch-size 4 --val-views 0 --seed 0 \
  --checkpoint-every 0 --query-source selected-with-content --box-size-init 0.05 \
  --id-classes sequence --lr-steps 21600,28800 --data data/synth-train --real data/real-train \
  --real-repeat 1 --epochs 125 --stop-after $iters"
out=${OUT:-target/malloc-bench}
for round in $(seq "$rounds"); do
  order="default tuned"; [ $((round % 2)) = 0 ] && order="tuned default"
  for which in $order; do
    rm -rf "$out/$which"
    # shellcheck disable=SC2086 # a word list
    RAYON_NUM_THREADS=1 arm "$which" $X train --out "$out/$which" $args > /dev/null 2>&1
    python3 - "$out/$which/log.csv" "$round" "$which" <<'EOF'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print(f"| {sys.argv[2]} | {sys.argv[3]} | {sum(float(r['seconds']) for r in rows[8:]):.1f} |")
EOF
  done
done
