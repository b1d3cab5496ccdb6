#!/usr/bin/env bash
# Weight decay against closed-loop convergence (docs/method.md §6, "Weight decay"): for each
# sample file, train a network at each weight decay and run it on a static object in lockstep
# (`handeyectl scenario run --lockstep`, the object [0.04, -0.03, 0.03] m off target, 30 s);
# print the training MSEs and the scenario's one-line result (settling, overshoot, steady state).
# With PAPER=1 also retrain the paper-scale network (config/weights/default-samples.csv, H = 40,
# 20000 iterations) at weight decay 0 and 1e-3 and run scenarios/paper/{5a,5b,5c,5c-cv} with each,
# and the rough network of 5d (config/weights/rough-samples.csv, H = 16, 1000 iterations) on 5d.
#
#   bench/weight_decay.sh [SAMPLES.csv ...]
#
# Default samples: bench/data/python-plant-samples/set{1..4}.csv, four sets collected by
# tests/tests/it/python_plant.rs from the Python plant in real time (set1: 600 rows, from the CI
# run of 2026-12-14 whose network never converged; sets 2-4: 300 rows, from earlier runs).
# Environment (defaults): LAMBDAS ("0 1e-4 1e-3"), HIDDEN (16), ITERATIONS (2000), PAPER (0),
# TARGET_DIR (target), NO_BUILD.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
BENCH_MACHINE_ONLY=1 . bench/lib.sh
bench_machine
LAMBDAS=${LAMBDAS:-0 1e-4 1e-3}
HIDDEN=${HIDDEN:-16}
ITERATIONS=${ITERATIONS:-2000}
TARGET_DIR=${TARGET_DIR:-target}
[ -n "${NO_BUILD:-}" ] || CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release -q --workspace
ctl="$TARGET_DIR/release/handeyectl"
work="$(mktemp -d /tmp/handeye-wd.XXXXXX)"
trap 'rm -rf "$work"' EXIT
[ $# -gt 0 ] || set -- bench/data/python-plant-samples/set{1,2,3,4}.csv

scenario() { # weights -> scenario file on stdout
    cat <<TOML
[scenario]
name = "static-offset"
duration_s = 30.0
[[targets]]
time_s = 0.0
feature = [0.0, 0.0, 0.1]
[plant.camera]
rate_hz = 100.0
[plant.object]
initial_offset = [0.04, -0.03, 0.03]
motion = "static"
[daemon.mapping]
controller = "network"
weights = "$1"
TOML
}
result() { # scenario file -> the scenario's one-line result
    "$ctl" scenario run "$1" --lockstep --out "$work/out" 2>&1 | grep -o "settling.*RMS [^,]*" || echo "(run failed)"
}

for csv in "$@"; do
    for l in $LAMBDAS; do
        w="$work/w.json"
        mse=$("$ctl" train --samples "$csv" --out "$w" --hidden "$HIDDEN" --iterations "$ITERATIONS" \
            --seed 1 --weight-decay "$l" --quiet | grep "final MSE" | sed 's/final MSE: *//')
        scenario "$w" >"$work/s.toml"
        printf '%s  weight decay %-5s  %s\n    %s\n' "$(basename "$csv")" "$l" "$mse" "$(result "$work/s.toml")"
    done
done

paper_run() { # samples hidden iterations scenarios...
    local csv=$1 h=$2 it=$3 l w s
    shift 3
    for l in 0 1e-3; do
        w="$work/paper-$l.json"
        "$ctl" train --samples "$csv" --out "$w" --hidden "$h" --iterations "$it" --weight-decay "$l" \
            --quiet >/dev/null
        for s in "$@"; do
            cp "scenarios/paper/$s.toml" "$work/p.toml"
            if grep -q '^weights = ' "$work/p.toml"; then
                sed -i "s|^weights = .*|weights = \"$w\"|" "$work/p.toml"
            elif grep -q '^\[daemon.mapping\]' "$work/p.toml"; then
                sed -i "/^\[daemon.mapping\]/a weights = \"$w\"" "$work/p.toml"
            else
                printf '\n[daemon.mapping]\nweights = "%s"\n' "$w" >>"$work/p.toml"
            fi
            printf 'paper %-6s weight decay %-5s %s\n' "$s" "$l" "$(result "$work/p.toml")"
        done
    done
}
if [ "${PAPER:-0}" = 1 ]; then
    paper_run config/weights/default-samples.csv 40 20000 5a 5b 5c 5c-cv
    paper_run config/weights/rough-samples.csv 16 1000 5d
fi
