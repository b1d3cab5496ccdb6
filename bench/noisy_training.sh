#!/usr/bin/env bash
# Training on noisy samples (issue 11; docs/method.md, "Training labels"): collect the paper's
# sample count from the default plant with a given camera, once, with the daemon's causal labels
# (`collect --labels causal`, which also keeps the raw stream), relabel the same run offline
# (`samples relabel`, the default smoother), train the paper's network on each (H = 40, 20000
# iterations, seed 1, weight decay 0, as config/weights/default.json), and track Fig. 5(a) and
# 5(b) in lockstep with each (the ideal camera: the tracking side is the daemon's).
#
#   bench/noisy_training.sh [CAMERA ...]
#
# A CAMERA is the body of a [camera] section with ';' for newlines, e.g.
# 'noise_std = 6.25e-4;rate_hz = 50.0;latency_ms = 15.0'. Default: the ideal camera, 0.5 px
# of noise at f = 800 px (6.25e-4) at 100 Hz, and the issue's robot (0.5 px, 50 Hz, 15 ms).
# The committed network (causal labels, ideal camera) is run on 5a and 5b first.
# Each collection runs in real time (about 65 s). Environment (defaults): SAMPLES (3061),
# ITERATIONS (20000), TARGET_DIR (target), NO_BUILD, KEEP (a directory to keep the files in).
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
BENCH_MACHINE_ONLY=1 . bench/lib.sh
bench_machine
SAMPLES=${SAMPLES:-3061}
ITERATIONS=${ITERATIONS:-20000}
TARGET_DIR=${TARGET_DIR:-target}
[ -n "${NO_BUILD:-}" ] || CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release -q --workspace
bin="$TARGET_DIR/release"
work="${KEEP:-$(mktemp -d /tmp/handeye-noisy.XXXXXX)}"
mkdir -p "$work"
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
    [ -n "${KEEP:-}" ] || rm -rf "$work"
}
trap cleanup EXIT
[ $# -gt 0 ] || set -- "" "noise_std = 6.25e-4" "noise_std = 6.25e-4;rate_hz = 50.0;latency_ms = 15.0"

track() { # weights label
    local w=$1 s
    for s in 5a 5b; do
        cp "scenarios/paper/$s.toml" "$work/p.toml"
        printf '\n[daemon.mapping]\nweights = "%s"\n' "$w" >>"$work/p.toml"
        printf '  %-28s %s  %s\n' "$2" "$s" "$("$bin/handeyectl" scenario run "$work/p.toml" --lockstep \
            --out "$work/run" 2>&1 | grep -o "settling.*RMS [^,]*" || echo "(run failed)")"
    done
}

train() { # samples weights -> the trainer's validation line
    "$bin/handeyectl" train --samples "$1" --out "$2" --hidden 40 --iterations "$ITERATIONS" --seed 1 \
        --weight-decay 0 --quiet | grep "validation RMS"
}

echo "committed network (config/weights/default.json: ideal camera, causal labels):"
track config/weights/default.json "default.json"

n=0
for cam in "$@"; do
    n=$((n + 1))
    dir="$work/cam$n"
    mkdir -p "$dir"
    printf '[camera]\n%s\n' "${cam//;/$'\n'}" >"$dir/plant.toml"
    prefix="noisy-$$-$n/"
    "$bin/handeyed" --prefix "$prefix" --weights none --config <(printf '[rt]\npriority = 0\ncpu = -1\n') \
        >"$dir/handeyed.log" 2>&1 &
    pids+=($!)
    "$bin/sim-plant" --prefix "$prefix" --config "$dir/plant.toml" >"$dir/sim-plant.log" 2>&1 &
    pids+=($!)
    sleep 2
    echo "camera [${cam:-ideal}]:"
    "$bin/handeyectl" --prefix "$prefix" collect --samples "$SAMPLES" --out "$dir/causal.csv" --seed 1 \
        --labels causal 2>/dev/null | sed 's/^/  /'
    "$bin/handeyectl" samples relabel "$dir/causal.csv.raw" --out "$dir/smoothed.csv" | sed 's/^/  /'
    kill -TERM "${pids[@]: -2}" 2>/dev/null || true
    for lab in causal smoothed; do
        echo "  $lab labels: $(train "$dir/$lab.csv" "$dir/$lab.json")"
        track "$dir/$lab.json" "$lab"
    done
done
