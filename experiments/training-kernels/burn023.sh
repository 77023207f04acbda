#!/usr/bin/env bash
# burn 0.22 against burn 0.23.0-pre.1 on the same training steps, interleaved: for each of
# ROUNDS rounds and each thread count, this checkout's `bench-model --no-forward` (burn 0.22)
# and the same command built with burn 0.23.0-pre.1, both with the training kernels and with
# Burn's own ops (`--flex-kernels false`); prints the table of medians over the rounds.
# The 0.23 build is made in a git worktree with three edits (burn 0.23.0-pre.1 has no ndarray
# backend: burn-ndarray is deprecated at 0.22.1 and has no 0.23 release):
#   git worktree add ../motdetr-burn023 HEAD && cd ../motdetr-burn023
#   sed -i 's/burn = { version = "0.22"/burn = { version = "=0.23.0-pre.1"/' Cargo.toml
#   sed -i 's/burn-flex = { version = "0.22"/burn-flex = { version = "=0.23.0-pre.1"/;
#           s/burn-autodiff = "0.22"/burn-autodiff = "=0.23.0-pre.1"/;
#           s/"flex", "ndarray", "pytorch"/"flex", "pytorch"/' crates/model/Cargo.toml
#   # crates/model/src/backend.rs: `Backend::NdArray` returns an error instead of Device::ndarray()
#   cargo build --release -p xtask
# Usage (repository root, quiet machine):
#   XTASK_023=../motdetr-burn023/target/release/xtask experiments/training-kernels/burn023.sh [ROUNDS] [RUNS]
set -euo pipefail
rounds=${1:-2}
runs=${2:-5}
new=${XTASK_023:?set XTASK_023 to the xtask binary built with burn 0.23.0-pre.1}
cargo build --release -p xtask
old=target/release/xtask
out=${OUT:-target/bench-burn023}
mkdir -p "$out"
log="$out/raw.txt"
: >"$log"
for round in $(seq "$rounds"); do
    for threads in 1 2; do
        for kernels in true false; do
            for version in 0.22 0.23; do
                bin=$old; [ "$version" = 0.23 ] && bin=$new
                RAYON_NUM_THREADS=$threads $bin bench-model --no-forward --runs "$runs" --warmup 2 \
                    --flex-kernels $kernels \
                    | sed "s/^/round $round threads $threads burn $version /" | tee -a "$log"
            done
        done
    done
done
python3 - "$log" <<'EOF'
import collections, re, statistics, sys
line = re.compile(r"round (\d+) threads (\d+) burn (\S+) flex (kernels|burn-ops) (\S+) train step .*?: "
                  r"([\d.]+) ms \(min ([\d.]+) ms\)")
med = collections.defaultdict(list)
for text in open(sys.argv[1]):
    m = line.search(text)
    if m:
        _, t, v, impl, case, median, _ = m.groups()
        med[(case, int(t), impl, v)].append(float(median))
print("| case | threads | path | burn 0.22 ms | burn 0.23.0-pre.1 ms | 0.23 / 0.22 | rounds |")
print("|---|---:|---|---:|---:|---:|---:|")
for case, t, impl in sorted({k[:3] for k in med}, key=lambda k: (k[0] != "paper-3d", k[0], k[1], k[2])):
    a = statistics.median(med[(case, t, impl, "0.22")])
    b = statistics.median(med[(case, t, impl, "0.23")])
    print(f"| {case} | {t} | {impl} | {a:.0f} | {b:.0f} | {b / a:.2f} | {len(med[(case, t, impl, '0.22')])} |")
EOF
