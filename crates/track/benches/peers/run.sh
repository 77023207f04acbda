#!/usr/bin/env bash
# Runs the Rust association/assignment benchmark, then times SciPy on the same
# matrices and prints one table. Needs a venv with numpy and scipy:
#   python3 -m venv /work/venvs/track && /work/venvs/track/bin/pip install numpy scipy
# usage: crates/track/benches/peers/run.sh   (VENV=... to use another venv)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../../../.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$repo/target}"
export TRACK_BENCH_OUT="${TRACK_BENCH_OUT:-$CARGO_TARGET_DIR/track-bench}"
venv="${VENV:-/work/venvs/track}"
cd "$repo"
cargo bench -p motdetr-track --bench association
"$venv/bin/python" "$here/compare.py" "$TRACK_BENCH_OUT/matrices.json" "$CARGO_TARGET_DIR/criterion"
