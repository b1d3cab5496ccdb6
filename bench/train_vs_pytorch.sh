#!/usr/bin/env bash
# Trainer benchmark: handeyectl train against PyTorch L-BFGS on CPU, same samples, sizes,
# optimizer and iteration budget, in the same run. Installs torch into a private venv from PyPI.
#   bench/train_vs_pytorch.sh [SAMPLES.csv] [HIDDEN] [ITERATIONS]
# Prints wall and CPU times (median of REPEATS runs each, default 3) and the speed ratios by
# both. On a loaded machine compare the CPU-time ratio: a single-threaded process's CPU time
# is what it used, whatever share of the core it got; its wall time also counts the waiting.
# TARGET_DIR (default: target) is the cargo target directory the trainer is built into and run
# from; the venv defaults to $TARGET_DIR/bench-venv. THREADS (default "1 2"): PyTorch thread
# counts to run; OUR_THREADS (default "1 2"): handeyectl train --threads counts. HANDEYE_SIMD
# (default auto) forces the trainer's code path, e.g. avx2 on an AVX-512 CPU.
# After the ratios it prints the trainer's FLOP rate against the limit: the FLOP of its
# loss-and-gradient passes (evaluations x FLOP per pass, as handeyectl train reports them)
# over its median wall time, as a fraction of one core's peak for the vector width it used,
# measured by bench/peak_flops.c (independent FMA chains, best of 60 short runs).
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
BENCH_MACHINE_ONLY=1 . bench/lib.sh
bench_machine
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
declare -A ours_med ours_cpu_med gflop
simd_path=""
for threads in ${OUR_THREADS:-1 2}; do
  ours=()
  ours_cpu=()
  for _ in $(seq "$REPEATS"); do
    # --weight-decay 0: the PyTorch side fits the plain MSE (the trainer defaults to 1e-3).
    /usr/bin/time -f '%e %U %S' -o "$TARGET_DIR/bench-train.time" \
      "$TARGET_DIR/release/handeyectl" train --samples "$SAMPLES" --out "$TARGET_DIR/bench-train.json" \
        --hidden "$HIDDEN" --iterations "$ITERS" --seed 1 --weight-decay 0 --threads "$threads" \
        --quiet > "$TARGET_DIR/bench-train.txt"
    read -r wall user sys < "$TARGET_DIR/bench-train.time"
    ours+=("$wall")
    ours_cpu+=("$(echo "$user + $sys" | bc -l)")
    echo "  handeye run, $threads thread(s): wall ${ours[-1]} s, CPU ${ours_cpu[-1]} s"
  done
  ours_med[$threads]=$(printf '%s\n' "${ours[@]}" | median)
  ours_cpu_med[$threads]=$(printf '%s\n' "${ours_cpu[@]}" | median)
  echo "handeye (L-BFGS, $threads thread(s)): median wall ${ours_med[$threads]} s, CPU ${ours_cpu_med[$threads]} s"
  cat "$TARGET_DIR/bench-train.txt"
  # "passes:         N loss-and-gradient evaluations of M MFLOP each, PATH path"
  read -r evals mflop path < <(awk '/^passes:/ {print $2, $6, $9}' "$TARGET_DIR/bench-train.txt")
  gflop[$threads]=$(echo "$evals * $mflop / 1000" | bc -l)
  simd_path=$path
done
declare -A torch_med torch_cpu_med
for threads in ${THREADS:-1 2}; do
  walls=()
  cpus=()
  for _ in $(seq "$REPEATS"); do
    line=$("$VENV/bin/python" bench/train_vs_pytorch.py "$SAMPLES" "$HIDDEN" "$ITERS" "$threads")
    echo "  $line"
    walls+=("$(echo "$line" | "$VENV/bin/python" -c 'import json,sys; print(json.load(sys.stdin)["wall_s"])')")
    cpus+=("$(echo "$line" | "$VENV/bin/python" -c 'import json,sys; print(json.load(sys.stdin)["cpu_s"])')")
  done
  torch_med[$threads]=$(printf '%s\n' "${walls[@]}" | median)
  torch_cpu_med[$threads]=$(printf '%s\n' "${cpus[@]}" | median)
  echo "pytorch $threads thread(s): median wall ${torch_med[$threads]} s, CPU ${torch_cpu_med[$threads]} s"
done
best() { printf '%s\n' "$@" | sort -g | head -n 1; }
for threads in "${!torch_med[@]}"; do
  if [ -n "${ours_med[$threads]:-}" ]; then
    printf 'ratio at %s thread(s): wall pytorch %.2f s / handeye %.2f s = %.2fx; CPU %.2f s / %.2f s = %.2fx\n' "$threads" \
      "${torch_med[$threads]}" "${ours_med[$threads]}" "$(echo "${torch_med[$threads]} / ${ours_med[$threads]}" | bc -l)" \
      "${torch_cpu_med[$threads]}" "${ours_cpu_med[$threads]}" "$(echo "${torch_cpu_med[$threads]} / ${ours_cpu_med[$threads]}" | bc -l)"
  fi
done
bt=$(best "${torch_med[@]}"); bo=$(best "${ours_med[@]}")
printf 'best against best: pytorch %.2f s / handeye %.2f s = %.2fx (goal >= 5x)\n' "$bt" "$bo" "$(echo "$bt / $bo" | bc -l)"
btc=$(best "${torch_cpu_med[@]}"); boc=$(best "${ours_cpu_med[@]}")
printf 'best against best, CPU time: pytorch %.2f s / handeye %.2f s = %.2fx (goal >= 5x)\n' "$btc" "$boc" "$(echo "$btc / $boc" | bc -l)"
# The FLOP limit (single-threaded runs only: the peak is one core's).
if [ -n "${ours_med[1]:-}" ] && command -v gcc >/dev/null; then
  gcc -O2 -o "$TARGET_DIR/peak_flops" bench/peak_flops.c
  peak=$("$TARGET_DIR/peak_flops" | awk -v p="$simd_path" '$1 == p {print $3}')
  if [ -n "$peak" ]; then
    rate=$(echo "${gflop[1]} / ${ours_cpu_med[1]}" | bc -l)
    printf 'FLOP limit, 1 thread, %s path: %.1f GFLOP in %.2f s of CPU time = %.2f GFLOP/s of a measured peak %.1f GFLOP/s (%.0f %%); at the peak it would take %.2f s\n' \
      "$simd_path" "${gflop[1]}" "${ours_cpu_med[1]}" "$rate" "$peak" "$(echo "100 * $rate / $peak" | bc -l)" \
      "$(echo "${gflop[1]} / $peak" | bc -l)"
  else
    echo "FLOP limit: no measured peak for the $simd_path path (bench/peak_flops.c measures avx512 and avx2)"
  fi
fi
