#!/usr/bin/env bash
# A 60 s `handeyectl collect` run against one plant of this folder (the scenario format has no
# collect runs):
#   scenarios/real-arm/collect/run.sh [--lockstep] NAME [OUT_DIR]
# starts handeyed (--weights none, this folder's handeyed.toml: a ±0.15 m collect box) and
# sim-plant (NAME.plant.toml) on a private prefix and iceoryx2 root, collects 3000 samples
# (60 s of simulated time at one per 20 ms) with exploration seed 1, then prints how far the
# hand really went from its start: the plant's ground truth in the run's raw recording
# (client/examples/collect_drift.rs; build it with
# `cargo build --release -p handeyectl --example collect_drift`).
#
# Real time by default: the plant runs against the wall clock, and on a loaded machine its late
# steps lose commands (a caught-up step takes only the newest), so even the ideal arm drifts.
# --lockstep: the daemon with servo.trigger = "lockstep" and `sim-plant --lockstep --free`, so
# that every command is applied (at the plant's own rules) whatever the load: the arm model's
# effect alone, about 1 s of wall time. Binaries from target/release (or $BIN).
# $PLANT_EXTRA / $DAEMON_EXTRA: TOML text appended to the plant's / the daemon's config (both
# copied to OUT_DIR), e.g. PLANT_EXTRA=$'[hand_state]\npublish = false' (no hand state) or
# DAEMON_EXTRA=$'[hand_state]\nstop_collect_on_drift = true'.
# Results: docs/results.md, "Real arms".
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../../.."
lockstep=0
if [[ "${1:-}" == "--lockstep" ]]; then
    lockstep=1
    shift
fi
name="${1:?usage: run.sh [--lockstep] NAME [OUT_DIR]  (NAME.plant.toml in $here)}"
mode=$([[ $lockstep == 1 ]] && echo lockstep || echo real-time)
out="${2:-$root/results/real-arm/collect/$mode/$name}"
bin="${BIN:-$root/target/release}"
mkdir -p "$out"
iox="$(mktemp -d /tmp/handeye-collect-XXXXXX)"
prefix="handeye-collect-$name-$$/"
common=(--prefix "$prefix" --iox-root "$iox")
dconf="$here/handeyed.toml"
pconf="$here/$name.plant.toml"
pargs=()
if [[ $lockstep == 1 || -n "${DAEMON_EXTRA:-}" ]]; then
    dconf="$out/handeyed-$mode.toml"
    { cat "$here/handeyed.toml"
      if [[ $lockstep == 1 ]]; then
          printf '\n[servo]\ntrigger = "lockstep"\n\n[rt]\npriority = 0\ncpu = -1\ncpu_dma_latency = false\n'
      fi
      if [[ -n "${DAEMON_EXTRA:-}" ]]; then printf '\n%s\n' "$DAEMON_EXTRA"; fi
    } >"$dconf"
fi
if [[ $lockstep == 1 ]]; then
    pargs=(--lockstep --free)
fi
if [[ -n "${PLANT_EXTRA:-}" ]]; then
    pconf="$out/$name.plant.toml"
    { cat "$here/$name.plant.toml"; printf '\n%s\n' "$PLANT_EXTRA"; } >"$pconf"
fi
"$bin/handeyed" "${common[@]}" --config "$dconf" --weights none >"$out/handeyed.log" 2>&1 &
daemon=$!
sleep 1
"$bin/sim-plant" "${common[@]}" --config "$pconf" "${pargs[@]}" \
    >"$out/sim-plant.log" 2>&1 &
plant=$!
trap 'kill $plant $daemon 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$iox"' EXIT
sleep 2
status=0
"$bin/handeyectl" "${common[@]}" collect --samples 3000 --out "$out/samples.csv" --seed 1 \
    --labels causal >"$out/collect.log" 2>&1 || status=$?
echo "collect ($mode) exit status $status; last line of its output:"
tail -n 1 "$out/collect.log"
"$bin/handeyectl" "${common[@]}" status >"$out/status.txt" 2>&1 || true
grep -E "^(mode|collected) " "$out/status.txt" || true
kill $plant 2>/dev/null || true
wait $plant 2>/dev/null || true
tail -n 1 "$out/sim-plant.log"
"$bin/examples/collect_drift" "$out/samples.csv.raw" 0.15
