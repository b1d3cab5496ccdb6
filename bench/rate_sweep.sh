#!/usr/bin/env bash
# Rate sweep (issue 4): handeyed's fixed-rate loop at 1, 2, 5 and 10 kHz, SCHED_FIFO on a
# pinned CPU with memory locked, with sim-plant tracking a moving object at a physics rate of
# max(1 kHz, loop rate) (so that each command can be taken before the next one). Reports at
# each rate, over DURATION s after a warm-up (`handeyectl report --reset`):
#   missed = deadline_misses / (cycles + deadline_misses): the fraction of the periods the loop
#            skipped (its skip policy counts a wake-up more than one period late as the periods
#            skipped), from the report's since-start counters;
#   late   = wake-ups more than one period late, as a fraction of the wake-ups (from the
#            `wakeup` histogram of the interval log, daemon/examples/hdr_stats.rs);
#   wake-up p99 / p99.99 and compute p99.
#
#   bench/rate_sweep.sh
#
# Environment (defaults): RATES ("1000 2000 5000 10000"); REPEATS (3, medians); DURATION (20);
# PRIORITY (80); CPU (1); STRESS (empty: idle; else stress-ng arguments, e.g. "--cpu 2");
# TARGET_DIR, NO_BUILD. About len(RATES) x REPEATS x (DURATION + 6) s.
set -euo pipefail
cd "$(dirname "$0")/.."
RATES=${RATES:-1000 2000 5000 10000}
REPEATS=${REPEATS:-3}
DURATION=${DURATION:-20}
PRIORITY=${PRIORITY:-80}
CPU=${CPU:-1}
STRESS=${STRESS:-}
# shellcheck source=bench/lib.sh
. bench/lib.sh
bench_machine
bench_need python3
[ -z "$STRESS" ] || bench_need stress-ng
bench_build
results="$bench_work/results.jsonl"
: >"$results"
echo "rate_sweep.sh: rates ${RATES} Hz, ${REPEATS} x ${DURATION} s each, SCHED_FIFO ${PRIORITY}, CPU ${CPU}, load: ${STRESS:-idle}"
for rate in $RATES; do
    physics=$(( rate > 1000 ? rate : 1000 ))
    period_ns=$(( 1000000000 / rate ))
    printf '[servo]\nrate_hz = %s\n[rt]\npriority = %s\ncpu = %s\n' "$rate" "$PRIORITY" "$CPU" >"$bench_work/handeyed-$rate.toml"
    printf '[physics]\nrate_hz = %s\n[object]\nmotion = "sinusoidal"\namplitude = [0.03, 0.02, 0.01]\nfrequency_hz = 0.2\n' \
        "$physics" >"$bench_work/plant-$rate.toml"
    for r in $(seq 1 "$REPEATS"); do
        bench_start "$bench_work/handeyed-$rate.toml" "$bench_work/plant-$rate.toml"
        bench_ctl target 0 0 0.1 >/dev/null
        sleep 2
        if [ -n "$STRESS" ]; then bench_stress $((DURATION + 3)); fi
        sleep 1
        bench_ctl report --reset >/dev/null
        sleep "$DURATION"
        bench_ctl report --json >"$run_dir/report.json"
        bench_ctl report --hdr-log "$run_dir/lat.hdr" >/dev/null
        bench_stress_stop
        bench_stop
        "$BIN/examples/hdr_stats" "$run_dir/lat.hdr" --tag wakeup --period-ns "$period_ns" >"$run_dir/wakeup.json"
        python3 - "$rate" "$r" "$run_dir/report.json" "$run_dir/wakeup.json" "$run_dir/sim-plant.log" >>"$results" <<'PY'
import json, sys
rate, rep, rp, wp, plog = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
s = json.load(open(rp))["since_start"]
w = json.load(open(wp))
h = s["histograms"]
plant = " ".join(l.strip() for l in open(plog) if "deadline misses" in l)
slots = s["cycles"] + s["deadline_misses"]
d = {"rate": rate, "repeat": rep, "cycles": s["cycles"], "misses": s["deadline_misses"],
     "missed": s["deadline_misses"] / max(1, slots), "late": w["above_period"] / max(1, w["count"]),
     "late_n": w["above_period"], "wake_p99": h["wakeup"]["p99"], "wake_p99_99": h["wakeup"]["p99_99"],
     "wake_max": h["wakeup"]["max"], "compute_p99": h["compute"]["p99"], "plant": plant}
print(json.dumps(d))
print("  %5d Hz #%d: %d cycles, %d misses (%.4f %%), %d late wake-ups (%.4f %%); wake-up p99 %.1f p99.99 %.1f max %.1f us; compute p99 %.1f us" % (
    rate, rep, d["cycles"], d["misses"], 100 * d["missed"], d["late_n"], 100 * d["late"],
    d["wake_p99"] / 1e3, d["wake_p99_99"] / 1e3, d["wake_max"] / 1e3, d["compute_p99"] / 1e3), file=sys.stderr)
PY
    done
done
python3 - "$results" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
print("--- medians ---")
print(f"{'rate [Hz]':>9} {'missed %':>9} {'late %':>8} {'wake p99 [us]':>14} {'wake p99.99':>12} {'compute p99':>12}")
for rate in dict.fromkeys(r["rate"] for r in rows):
    m = lambda k: statistics.median(r[k] for r in rows if r["rate"] == rate)
    print(f"{rate:9d} {100*m('missed'):9.4f} {100*m('late'):8.4f} {m('wake_p99')/1e3:14.1f} {m('wake_p99_99')/1e3:12.1f} {m('compute_p99')/1e3:12.1f}")
PY
