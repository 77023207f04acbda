#!/usr/bin/env bash
# Runs the Rust association/assignment benchmark, then times SciPy on the same
# matrices and prints one table. Needs a Python with numpy and scipy, e.g. a venv in any
# folder outside the repository:
#   python3 -m venv "$VENV" && "$VENV/bin/pip" install numpy scipy
# usage: VENV=... crates/track/benches/peers/run.sh   (without VENV: python3 on PATH)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../../../.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$repo/target}"
export TRACK_BENCH_OUT="${TRACK_BENCH_OUT:-$CARGO_TARGET_DIR/track-bench}"
if [ -n "${VENV:-}" ]; then python="$VENV/bin/python"; else python=python3; fi
cd "$repo"
cargo bench -p motdetr-track --bench association
"$python" "$here/compare.py" "$TRACK_BENCH_OUT/matrices.json" "$CARGO_TARGET_DIR/criterion"
