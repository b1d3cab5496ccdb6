#!/usr/bin/env bash
# Wake-up latency of handeyed's servo loop against cyclictest (issue 4), at the same interval,
# SCHED_FIFO priority, pinned CPU and memory locking, idle and under stress-ng, in the same run.
# For the tail (p99.9 and beyond) use bench/tail_latency.sh (issue 14) instead: here cyclictest
# runs alone, without the plant and the daemon's other threads beside it, in a few long runs, so
# its turn and the daemon's do not see the same neighbours nor the same background load
# (docs/performance.md, "Wake-up latency against cyclictest, like for like").
#
#   bench/cyclictest.sh
#
# Environment (defaults): REPEATS (3) runs per tool and condition; DURATION (20) seconds per
# run; INTERVAL_US (1000); PRIORITY (80); CPU (1); CONDITIONS ("idle stress");
# STRESS ("--cpu 2 --cpu-method all --vm 1 --vm-bytes 64M"): stress-ng's load arguments;
# PLANT_CPU (empty: sim-plant unpinned; else the CPU list given to taskset for it, e.g. 0, to
# keep it off the servo CPU as an isolated-CPU deployment would); TARGET_DIR (target), NO_BUILD. About REPEATS x 2 x len(CONDITIONS) x (DURATION + 6) s.
#
# The two tools run ONE AFTER THE OTHER on the same CPU, alternating which goes first in each
# repeat, rather than concurrently: concurrently they would either share the CPU at the same
# priority (each delaying the other whenever both wake together) or run on different CPUs
# (CPU 0 takes the interrupts and housekeeping here, so the CPUs are not alike). The daemon
# runs as in production, with sim-plant tracking a moving object (its threads other than the
# servo loop keep off CPU); cyclictest runs alone.
#
# Measures, for both, from full histograms (handeyed: the `wakeup` histogram of its interval
# log, i.e. `handeyectl report --hdr-log`, whose percentiles equal `report --json`'s;
# cyclictest: its -h histogram of 1 us buckets up to 100 ms, each bucket taken at its upper
# edge, the convention of HdrHistogram's percentiles):
#   p50, p99, p99.99, max of the wake-up latency (actual minus scheduled start);
#   late:    wake-ups later than one period (latency > period);
#   skipped: periods skipped, sum of floor(latency / period) over the late wake-ups. This is
#            what handeyed counts as deadline misses (its skip policy); cyclictest skips the
#            same periods (after a late wake-up it moves its next deadline past "now"), but
#            reports no such count, so it is computed from its histogram the same way.
# The medians over REPEATS are compared: ratio = handeyed / cyclictest (goal: p99 and p99.99
# within 1.1x).
set -euo pipefail
cd "$(dirname "$0")/.."
REPEATS=${REPEATS:-3}
DURATION=${DURATION:-20}
INTERVAL_US=${INTERVAL_US:-1000}
PRIORITY=${PRIORITY:-80}
CPU=${CPU:-1}
CONDITIONS=${CONDITIONS:-idle stress}
STRESS=${STRESS:---cpu 2 --cpu-method all --vm 1 --vm-bytes 64M}
HMAX_US=100000
# shellcheck source=bench/lib.sh
. bench/lib.sh
bench_machine
bench_need cyclictest stress-ng taskset python3
bench_build
results="$bench_work/results.jsonl"
: >"$results"
rate=$(python3 -c "print(1e6 / $INTERVAL_US)")
printf '[servo]\nrate_hz = %s\n[rt]\npriority = %s\ncpu = %s\nlock_memory = true\n' \
    "$rate" "$PRIORITY" "$CPU" >"$bench_work/handeyed.toml"
printf '[object]\nmotion = "sinusoidal"\namplitude = [0.03, 0.02, 0.01]\nfrequency_hz = 0.2\n' \
    >"$bench_work/plant.toml"

run_daemon() { # condition repeat
    bench_start "$bench_work/handeyed.toml" "$bench_work/plant.toml" "${PLANT_CPU:-}"
    bench_ctl target 0 0 0.1 >/dev/null
    sleep 2
    if [ "$1" = stress ]; then bench_stress $((DURATION + 3)); fi
    sleep 1
    bench_ctl report --reset >/dev/null
    sleep "$DURATION"
    bench_ctl report --json >"$run_dir/report.json"
    bench_ctl report --hdr-log "$run_dir/lat.hdr" >/dev/null
    bench_stress_stop
    local rtline
    rtline=$(grep -m1 'servo thread' "$run_dir/handeyed.log" || true)
    bench_stop
    "$BIN/examples/hdr_stats" "$run_dir/lat.hdr" --tag wakeup --period-ns $((INTERVAL_US * 1000)) >"$run_dir/wakeup.json"
    python3 - "$1" "$2" "$run_dir/report.json" "$run_dir/wakeup.json" "$rtline" >>"$results" <<'EOF'
import json, sys
cond, rep, rep_path, wk_path, rtline = sys.argv[1:6]
r = json.load(open(rep_path))["since_start"]
w = json.load(open(wk_path))
j = r["histograms"]["wakeup"]
print(json.dumps({"tool": "handeyed", "cond": cond, "repeat": int(rep),
    "count": w["count"], "p50": j["p50"], "p99": j["p99"], "p99_99": j["p99_99"], "max": j["max"],
    "late": w["above_period"], "skipped": w["periods_skipped"],
    "deadline_misses": r["deadline_misses"], "cycles": r["cycles"], "rt": rtline}))
EOF
}

run_cyclictest() { # condition repeat
    local out="$bench_work/ct-$1-$2.txt"
    if [ "$1" = stress ]; then bench_stress $((DURATION + 3)); fi
    sleep 1
    cyclictest -q -m -p "$PRIORITY" -a "$CPU" -t 1 -i "$INTERVAL_US" -D "${DURATION}s" -h "$HMAX_US" >"$out" 2>&1
    bench_stress_stop
    python3 - "$1" "$2" "$out" "$INTERVAL_US" "$DURATION" >>"$results" <<'EOF'
import json, math, re, sys
cond, rep, path, interval, duration = sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4]), float(sys.argv[5])
buckets, total, overflows, mx = {}, 0, 0, 0
for line in open(path):
    m = re.match(r'^(\d{6,}) (\d+)\s*$', line)
    if m:
        if int(m.group(2)):
            buckets[int(m.group(1))] = int(m.group(2))
    elif line.startswith('# Total:'):
        total = int(line.split()[2])
    elif line.startswith('# Histogram Overflows:'):
        overflows = int(line.split()[3])
    elif line.startswith('# Max Latencies:'):
        mx = int(line.split()[3])
def q(p):  # smallest bucket upper edge with at least ceil(p * total) samples at or below, ns
    need, acc = max(1, math.ceil(p * total)), 0
    for k in sorted(buckets):
        acc += buckets[k]
        if acc >= need:
            return (k + 1) * 1000
    return None  # in the overflow (beyond the histogram)
late = sum(c for k, c in buckets.items() if k >= interval) + overflows
skipped = sum(c * ((k + 1) // interval) for k, c in buckets.items() if k >= interval)
skipped += overflows * (mx // interval) if overflows else 0  # upper bound for overflows
print(json.dumps({"tool": "cyclictest", "cond": cond, "repeat": rep, "count": total,
    "p50": q(0.5), "p99": q(0.99), "p99_99": q(0.9999), "max": mx * 1000,
    "late": late, "skipped": skipped, "overflows": overflows,
    "slots_not_served": round(duration * 1e6 / interval) - total}))
EOF
}

show='
import json, sys
for l in sys.stdin:
    d = json.loads(l)
    f = lambda v: "-" if v is None else "%.1f" % (v / 1000)
    extra = ", daemon deadline_misses %d" % d["deadline_misses"] if "deadline_misses" in d else ""
    print("  %-6s #%d %-10s n=%6d p50 %7s p99 %7s p99.99 %8s max %8s us; late %d, skipped %d%s" % (
        d["cond"], d["repeat"], d["tool"], d["count"], f(d["p50"]), f(d["p99"]), f(d["p99_99"]),
        f(d["max"]), d["late"], d["skipped"], extra))
'
echo "cyclictest.sh: ${REPEATS} x ${DURATION} s per tool and condition (${CONDITIONS}), interval ${INTERVAL_US} us, SCHED_FIFO ${PRIORITY}, CPU ${CPU}; stress-ng ${STRESS}; sim-plant on CPU ${PLANT_CPU:-any}"
for cond in $CONDITIONS; do
    for r in $(seq 1 "$REPEATS"); do
        if [ $((r % 2)) = 1 ]; then run_daemon "$cond" "$r"; run_cyclictest "$cond" "$r"
        else run_cyclictest "$cond" "$r"; run_daemon "$cond" "$r"; fi
        tail -n 2 "$results" | python3 -c "$show"
    done
done
cp "$results" "${RESULTS_OUT:-/dev/null}" 2>/dev/null || true
python3 - "$results" <<'EOF'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
def med(tool, cond, key):
    v = [r[key] for r in rows if r["tool"] == tool and r["cond"] == cond and r[key] is not None]
    return statistics.median(v) if v else None
print("--- medians (latencies in us) ---")
print(f"{'condition':10} {'measure':8} {'handeyed':>10} {'cyclictest':>11} {'ratio':>7}")
for cond in dict.fromkeys(r["cond"] for r in rows):
    for key in ["p50", "p99", "p99_99", "max", "late", "skipped"]:
        a, b = med("handeyed", cond, key), med("cyclictest", cond, key)
        us = key not in ("late", "skipped")
        fa = "-" if a is None else (f"{a/1000:.1f}" if us else f"{a:g}")
        fb = "-" if b is None else (f"{b/1000:.1f}" if us else f"{b:g}")
        ratio = f"{a/b:.2f}" if a is not None and b else "-"
        print(f"{cond:10} {key:8} {fa:>10} {fb:>11} {ratio:>7}")
    for key in ["p99", "p99_99"]:
        a, b = med("handeyed", cond, key), med("cyclictest", cond, key)
        if a is not None and b:
            print(f"{cond}: {key} ratio {a/b:.2f} -> goal (<= 1.1x) {'met' if a/b <= 1.1 else 'MISSED'}")
EOF
