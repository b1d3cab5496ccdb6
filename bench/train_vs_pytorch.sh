#!/usr/bin/env bash
# Trainer benchmark: handeyectl train against PyTorch L-BFGS on CPU, same samples, sizes,
# optimizer and iteration budget, in the same run. Installs torch into a private venv from PyPI.
#   bench/train_vs_pytorch.sh [SAMPLES.csv] [HIDDEN] [ITERATIONS]
# Prints wall times (median of REPEATS runs each, default 3) and the speed ratio.
# TARGET_DIR (default: target) is the cargo target directory the trainer is built into and run
# from; the venv defaults to $TARGET_DIR/bench-venv. THREADS (default "1 2"): PyTorch thread
# counts to run; OUR_THREADS (default "1 2"): handeyectl train --threads counts.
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
# Our trainer at each of OUR_THREADS (default "1 2"; the weights are the same for every count),
# PyTorch at each of THREADS; every ratio is PyTorch's median over ours at the same count, and
# the best against the best.
declare -A ours_med
for threads in ${OUR_THREADS:-1 2}; do
  ours=()
  for _ in $(seq "$REPEATS"); do
    t0=$(date +%s.%N)
    # --weight-decay 0: the PyTorch side fits the plain MSE (the trainer defaults to 1e-3).
    "$TARGET_DIR/release/handeyectl" train --samples "$SAMPLES" --out "$TARGET_DIR/bench-train.json" \
        --hidden "$HIDDEN" --iterations "$ITERS" --seed 1 --weight-decay 0 --threads "$threads" \
        --quiet > "$TARGET_DIR/bench-train.txt"
    t1=$(date +%s.%N)
    ours+=("$(echo "$t1 - $t0" | bc -l)")
    echo "  handeye run, $threads thread(s): ${ours[-1]} s"
  done
  ours_med[$threads]=$(printf '%s\n' "${ours[@]}" | median)
  echo "handeye (L-BFGS, $threads thread(s)): median ${ours_med[$threads]} s"
  cat "$TARGET_DIR/bench-train.txt"
done
declare -A torch_med
for threads in ${THREADS:-1 2}; do
  walls=()
  for _ in $(seq "$REPEATS"); do
    line=$("$VENV/bin/python" bench/train_vs_pytorch.py "$SAMPLES" "$HIDDEN" "$ITERS" "$threads")
    echo "  $line"
    walls+=("$(echo "$line" | "$VENV/bin/python" -c 'import json,sys; print(json.load(sys.stdin)["wall_s"])')")
  done
  torch_med[$threads]=$(printf '%s\n' "${walls[@]}" | median)
  echo "pytorch $threads thread(s): median ${torch_med[$threads]} s"
done
best() { printf '%s\n' "$@" | sort -g | head -n 1; }
for threads in "${!torch_med[@]}"; do
  if [ -n "${ours_med[$threads]:-}" ]; then
    printf 'ratio at %s thread(s): pytorch %.2f s / handeye %.2f s = %.2fx\n' "$threads" \
      "${torch_med[$threads]}" "${ours_med[$threads]}" "$(echo "${torch_med[$threads]} / ${ours_med[$threads]}" | bc -l)"
  fi
done
bt=$(best "${torch_med[@]}"); bo=$(best "${ours_med[@]}")
printf 'best against best: pytorch %.2f s / handeye %.2f s = %.2fx (goal >= 5x)\n' "$bt" "$bo" "$(echo "$bt / $bo" | bc -l)"
