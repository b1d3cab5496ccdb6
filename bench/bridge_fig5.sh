#!/usr/bin/env bash
# Fig. 5(a) and 5(b) across the bridge, in real time (issue 16; docs/results.md, "Fig. 5 across
# the bridge"): the same scenario file run by `handeyectl scenario run` (real time, the paper's
# network) in three set-ups, alternated within each repetition so that the machine's load hits
# them alike:
#   local    - plant and daemon on one iceoryx2 instance (no bridge);
#   bridged  - `--bridge`: the daemon on an instance of its own, joined to the plant's by two
#              handeye-bridge processes over Zenoh TCP on loopback;
#   delayed  - as bridged, with a delay line each way between the bridges, once per delay of
#              DELAYS_MS (default DELAY_MS, 10 ms; bench/delay_proxy.py; this kernel has no
#              netem for `tc qdisc ... delay`). DELAYS_MS="0 5 20" sweeps the delay; 0 runs the
#              proxy without a delay (its own cost).
# Per run: the tracking RMS from the motion onset (scenario metrics), the daemon's feature age
# and the link's share of it (`handeyectl report`'s feature_age and link histograms, p50/p99),
# the plant's end-to-end latency (e2e), deadline misses, the bridges' one-way clock estimate and
# the 1-minute load average before and after the run.
#
#   bench/bridge_fig5.sh            # REPS=2 CASES="5a 5b" MODES="local bridged delayed"
#
# Environment: REPS, CASES, MODES, DELAY_MS, DELAYS_MS, CONTROLLER (network); TARGET_DIR, NO_BUILD
# (bench/lib.sh). Prints a Markdown table; the runs' outputs stay in OUT (default a temporary
# directory, removed at exit).
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
REPS=${REPS:-2}
CASES=${CASES:-5a 5b}
MODES=${MODES:-local bridged delayed}
DELAY_MS=${DELAY_MS:-10}
DELAYS_MS=${DELAYS_MS:-$DELAY_MS}
CONTROLLER=${CONTROLLER:-network}
OUT=${OUT:-$bench_work/runs}
bench_machine
if [ -z "${NO_BUILD:-}" ]; then
    CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release --quiet -p handeyed -p sim-plant -p handeyectl -p handeye-bridge
fi
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
load1() { cut -d' ' -f1 /proc/loadavg; }
mkdir -p "$OUT"
rows="$OUT/rows.tsv"
: >"$rows"
for rep in $(seq 1 "$REPS"); do
    for case in $CASES; do
        runs=()
        for mode in $MODES; do
            if [ "$mode" = delayed ]; then
                for d in $DELAYS_MS; do runs+=("delayed:$d"); done
            else
                runs+=("$mode:0")
            fi
        done
        for run in "${runs[@]}"; do
            mode=${run%%:*}; delay=${run#*:}
            dir="$OUT/$case-$mode-$delay-$rep"
            args=()
            proxy=""
            case $mode in
                local) ;;
                bridged) args=(--bridge) ;;
                delayed)
                    listen=$(free_port); front=$(free_port)
                    python3 bench/delay_proxy.py "$front" "$listen" "$delay" >"$OUT/proxy.out" 2>&1 &
                    proxy=$!; bench_pids+=("$proxy")
                    for _ in $(seq 1 50); do grep -q ready "$OUT/proxy.out" 2>/dev/null && break; sleep 0.1; done
                    args=(--bridge --bridge-listen-port "$listen" --bridge-connect-port "$front") ;;
                *) echo "unknown mode $mode" >&2; exit 2 ;;
            esac
            l0=$(load1)
            "$BIN/handeyectl" scenario run "scenarios/paper/$case.toml" --controller "$CONTROLLER" \
                --out "$dir" "${args[@]}" >"$dir.log" 2>&1 || { echo "run $case $mode $rep failed:" >&2; tail -5 "$dir.log" >&2; }
            l1=$(load1)
            if [ -n "$proxy" ]; then kill -TERM "$proxy" 2>/dev/null || true; wait "$proxy" 2>/dev/null || true; fi
            printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$case" "$mode" "$rep" "$l0" "$l1" "$dir" "$delay" >>"$rows"
        done
    done
done
python3 - "$rows" <<'PY'
import json, sys
rows = sys.argv[1]
def us(h, k):
    v = h.get(k)
    return "–" if v in (None, 0) and h.get("count", 0) == 0 else f"{v / 1000:.0f}"
print(f"| Case | Set-up | Rep | Load (before → after) | RMS | Deadline misses | feature_age p50 / p99 [µs] | link p50 / p99 [µs] | e2e p50 / p99 [µs] | Bridge one-way (clock) [µs] |")
print("|---|---|---|---|---|---|---|---|---|---|")
for line in open(rows):
    case, mode, rep, l0, l1, d, delay = line.rstrip("\n").split("\t")
    label = {"local": "local (no bridge)", "bridged": "bridged, loopback",
             "delayed": f"bridged, +{delay} ms each way"}[mode]
    try:
        m = json.load(open(f"{d}/metrics.json"))
    except (OSError, ValueError):
        print(f"| {case} | {label} | {rep} | {l0} → {l1} | run failed | | | | | |")
        continue
    h = (m.get("report") or {}).get("since_start", {}).get("histograms", {})
    fa, lk, e2e = h.get("feature_age", {}), h.get("link", {}), h.get("e2e", {})
    ow = [b["clock"]["one_way_ns"] for b in m.get("bridges", []) if b.get("clock", {}).get("synced")]
    ows = " / ".join(f"{o / 1000:.0f}" for o in ow) if ow else "–"
    d_ = m["daemon"]
    print(f"| {case} | {label} | {rep} | {l0} → {l1} | {m['metrics']['rms_error']:.3e} | "
          f"{d_['deadline_misses']} / {d_['cycles']} | {us(fa, 'p50')} / {us(fa, 'p99')} | "
          f"{us(lk, 'p50')} / {us(lk, 'p99')} | {us(e2e, 'p50')} / {us(e2e, 'p99')} | {ows} |")
PY
