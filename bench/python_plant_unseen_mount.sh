#!/usr/bin/env bash
# Issue 13 in real time: the built-in network (trained at mount roll 30, pitch 20, stick 0.1 m)
# against network-adaptive, with the Python plant (examples/python-plant) on a mount the weights
# were not trained on. Default: the trained mount turned 90 deg about its optical axis (the mount
# of scenarios/generalisation/mount-turn90.toml; the object stays 1 m along the optical axis, so
# the target [0, 0, 0.1] is the trained image). The controllers are alternated, REPS times each.
#
# Each run: handeyed with its defaults (real-time measures as configured, 1 kHz fixed rate) but
# `mapping.controller`; the Python plant with the object offset by (0.05, -0.04, 0.03) m, still
# for START_DELAY s of plant time, then at (0.01, -0.008, 0.005) m/s; the target [0, 0, 0.1] set
# once the daemon sees the plant; bench/py_true_error.py measures the true feature error from the
# plant's ground truth for DUR s from just before the target is set. Prints one line a run, with
# the load average (1 min) before and after it; real-time figures mean little above a load of ~3.
#
# Usage: bench/python_plant_unseen_mount.sh   (env: REPS=3 DUR=30 START_DELAY=12
#        MOUNT="roll pitch yaw" OUT=results/python-plant-unseen-mount HANDEYE_PYTHON=python)
set -euo pipefail
cd "$(dirname "$0")/.."
REPS=${REPS:-3}
DUR=${DUR:-30}
START_DELAY=${START_DELAY:-12}
MOUNT=${MOUNT:-"22.795877 -28.024321 78.829771"}
OUT=${OUT:-results/python-plant-unseen-mount}
PY=${HANDEYE_PYTHON:-target/py/bin/python}
BIN=target/release
read -r ROLL PITCH YAW <<<"$MOUNT"
mkdir -p "$OUT"

load() { cut -d' ' -f1 /proc/loadavg; }

one_run() {
    local ctrl=$1 rep=$2
    local tag="$ctrl-$rep"
    local prefix="pyum_${rep}_${ctrl//-/_}_$$/"
    local root="/tmp/pyum-$$-$rep-$ctrl/"
    local p=(--prefix "$prefix" --iox-root "$root")
    printf '[mapping]\ncontroller = "%s"\n' "$ctrl" >"$OUT/$tag.toml"
    local l0
    l0=$(load)
    "$BIN/handeyed" --config "$OUT/$tag.toml" "${p[@]}" >"$OUT/$tag.daemon.log" 2>&1 &
    local daemon=$!
    "$PY" examples/python-plant/plant.py "${p[@]}" --roll "$ROLL" --pitch "$PITCH" --yaw "$YAW" \
        --object-offset 0.05 -0.04 0.03 --motion constant-velocity --velocity 0.01 -0.008 0.005 \
        --start-delay "$START_DELAY" --duration $((DUR + 20)) >"$OUT/$tag.plant.log" 2>&1 &
    local plant=$!
    local i
    for i in $(seq 1 300); do
        if "$BIN/handeyectl" "${p[@]}" status --json 2>/dev/null | grep -Eq '"plant_connected": *true'; then
            break
        fi
        sleep 0.1
    done
    "$PY" bench/py_true_error.py "${p[@]}" --roll "$ROLL" --pitch "$PITCH" --yaw "$YAW" \
        --duration "$DUR" >"$OUT/$tag.json" &
    local obs=$!
    sleep 0.3
    "$BIN/handeyectl" "${p[@]}" target 0 0 0.1 >/dev/null
    wait "$obs" || true
    "$BIN/handeyectl" "${p[@]}" status --json >"$OUT/$tag.status.json" 2>/dev/null || true
    kill -TERM "$plant" 2>/dev/null || true
    wait "$plant" || true
    kill -TERM "$daemon" 2>/dev/null || true
    wait "$daemon" || true
    rm -rf "$root"
    echo "$tag load_before=$l0 load_after=$(load) $(cat "$OUT/$tag.json")"
}

for rep in $(seq 1 "$REPS"); do
    for ctrl in network network-adaptive; do
        one_run "$ctrl" "$rep"
    done
done
