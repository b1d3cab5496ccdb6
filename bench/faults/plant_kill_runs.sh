#!/usr/bin/env bash
# Issue 15: the 50-kill plant loop (faults_loop::kills::plant_killed_fifty_times) run R times
# in a row, each bounded by `timeout`; reports how many passed and keeps each failing run's
# output (which names the files that grew) under $OUT (default /tmp/plant_kill_runs).
#
#   bench/faults/plant_kill_runs.sh [R] [N]      # R runs (default 20) of N kills (default 50)
set -uo pipefail
cd "$(dirname "$0")/../.."
runs="${1:-20}"
n="${2:-50}"
out="${OUT:-/tmp/plant_kill_runs}"
mkdir -p "$out"
cargo build --release --workspace --quiet || exit 1
exe=$(cargo test --release -p handeye-tests --test it --no-run 2>&1 |
    sed -n 's/.*Executable .*(\(.*\)).*/\1/p' | tail -1)
[ -x "$exe" ] || { echo "test binary not found"; exit 1; }
# Run a snapshot of the binaries, so that building meanwhile does not change what is tested
# (the tests find the binaries next to their own directory).
rm -rf "$out/bin" && mkdir -p "$out/bin/deps"
cp target/release/handeyed target/release/sim-plant target/release/handeyectl "$out/bin/"
cp "$exe" "$out/bin/deps/it"
pass=0
for r in $(seq 1 "$runs"); do
    start=$(date +%s)
    if HANDEYE_FAULT_LOOPS="$n" timeout 1800 "$out/bin/deps/it" --include-ignored --exact \
        --test-threads=1 faults_loop::kills::plant_killed_fifty_times >"$out/run-$r.log" 2>&1; then
        pass=$((pass + 1))
        echo "run $r: pass ($(($(date +%s) - start)) s)"
        rm -f "$out/run-$r.log"
    else
        echo "run $r: FAIL ($(($(date +%s) - start)) s): $out/run-$r.log"
        grep -m3 -E "panicked|grow|hang guard" "$out/run-$r.log" || true
    fi
done
echo "plant kill runs: $pass/$runs passed ($n kills each)"
[ "$pass" = "$runs" ]
