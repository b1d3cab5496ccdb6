#!/usr/bin/env bash
# Trainer benchmark: handeyectl train against PyTorch L-BFGS on CPU, same samples, sizes,
# optimizer and iteration budget, in the same run. Installs torch into a private venv from PyPI.
#   bench/train_vs_pytorch.sh [SAMPLES.csv] [HIDDEN] [ITERATIONS]
# Prints wall times (median of REPEATS runs each, default 3) and the speed ratio.
# TARGET_DIR (default: target) is the cargo target directory the trainer is built into and run
# from; the venv defaults to $TARGET_DIR/bench-venv. THREADS (default "1 2"): PyTorch thread
# counts to run.
set -euo pipefail
cd "$(dirname "$0")/.."
SAMPLES=${1:-config/weights/default-samples.csv}
HIDDEN=${2:-40}
ITERS=${3:-20000}
REPEATS=${REPEATS:-3}
TARGET_DIR=${TARGET_DIR:-target}
VENV=${VENV:-$TARGET_DIR/bench-venv}
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q --upgrade pip setuptools
  "$VENV/bin/pip" install -q numpy torch
fi
[ -n "${NO_BUILD:-}" ] || CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release -q -p handeyectl
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
ours=()
for _ in $(seq "$REPEATS"); do
  t0=$(date +%s.%N)
  "$TARGET_DIR/release/handeyectl" train --samples "$SAMPLES" --out "$TARGET_DIR/bench-train.json" \
      --hidden "$HIDDEN" --iterations "$ITERS" --seed 1 --quiet > "$TARGET_DIR/bench-train.txt"
  t1=$(date +%s.%N)
  ours+=("$(echo "$t1 - $t0" | bc -l)")
  echo "  handeye run: ${ours[-1]} s"
done
ours_med=$(printf '%s\n' "${ours[@]}" | median)
echo "handeye (L-BFGS, 1 thread):"
cat "$TARGET_DIR/bench-train.txt"
for threads in ${THREADS:-1 2}; do
  walls=()
  for _ in $(seq "$REPEATS"); do
    line=$("$VENV/bin/python" bench/train_vs_pytorch.py "$SAMPLES" "$HIDDEN" "$ITERS" "$threads")
    echo "  $line"
    walls+=("$(echo "$line" | "$VENV/bin/python" -c 'import json,sys; print(json.load(sys.stdin)["wall_s"])')")
  done
  med=$(printf '%s\n' "${walls[@]}" | median)
  printf 'pytorch %s thread(s): median %.2f s; handeye median %.2f s; ratio %.2fx\n' \
    "$threads" "$med" "$ours_med" "$(echo "$med / $ours_med" | bc -l)"
done
