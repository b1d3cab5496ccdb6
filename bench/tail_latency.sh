#!/usr/bin/env bash
# Like-for-like tail latency of handeyed's servo loop against cyclictest (issue 14).
#
#   OUT=bench/data/tail-latency nohup bench/tail_latency.sh >tail.log 2>&1 &
#   bench/tail_summary.py OUT            # the summary again (also of a run still going)
#
# Two turns ("arms"), run in short alternating blocks across the whole run, so that both see the
# same background load on this shared machine:
#   daemon:     handeyed as deployed: servo thread SCHED_FIFO $PRIORITY pinned to CPU $CPU, its
#               other threads (control, report) kept off that CPU (on $HOUSE_CPU, rt.cpu's rule),
#               sim-plant on $PLANT_CPU tracking a moving object. Measured: the daemon's `wakeup`
#               histogram (report --reset at the start of the block, --hdr-log at its end).
#   cyclictest: the SAME processes, started the same way and tracking the same object, but with
#               the servo thread not real-time (rt.priority = 0, rt.cpu = -1) and the whole
#               daemon on $HOUSE_CPU (taskset), so its servo work runs beside its other threads
#               there; cyclictest runs on CPU $CPU at SCHED_FIFO $PRIORITY, memory locked, same
#               interval. So CPU $CPU has the same neighbours in both turns (plant, the daemon's
#               non-real-time threads, stress-ng, everyone else's work) and only the measured
#               thread differs. What cannot be the same: in cyclictest's turn no thread on CPU
#               $CPU shares an address space with the daemon's other threads.
# Per condition the order alternates per round (round 1: daemon, cyclictest; round 2:
# cyclictest, daemon; ...), and the conditions alternate inside each round (idle blocks, then
# stress blocks), so no arm always follows a stress block.
#
# Per block it records (OUT/blocks.jsonl): the load average at start and end, the servo CPU's
# TLB-shootdown, function-call, rescheduling and local-timer interrupts (/proc/interrupts) and
# its steal time (/proc/stat) over the block, and the wake-up latency percentiles. With TRACE=1
# (default when tracefs is writable) bench/tail_trace.py traces CPU $CPU for the whole run and
# writes every wake-up later than THRESH_US, split into timer delay and scheduling delay with the
# task that held the CPU, to OUT/trace.jsonl. bench/tail_summary.py pools the blocks.
#
# Environment (defaults): BLOCKS (10) blocks per arm and condition; BLOCK_S (100) seconds per
# block, so 10 x 100 s x 1 kHz = 10^6 wake-ups per arm and condition; CONDITIONS ("idle
# stress"); ARMS ("daemon cyclictest"); INTERVAL_US (1000); PRIORITY (80); CPU (1): the servo
# CPU; HOUSE_CPU (0): CPU of the daemon's other threads; PLANT_CPU (= HOUSE_CPU; empty: not
# pinned); STRESS ("--cpu 2 --cpu-method all --vm 1 --vm-bytes 64M"); TRACE (1 if root);
# THRESH_US (300); OUT (a new directory under /tmp; kept); TARGET_DIR (target), NO_BUILD.
# Duration: about BLOCKS x len(ARMS) x len(CONDITIONS) x (BLOCK_S + 7) s.
set -euo pipefail
cd "$(dirname "$0")/.."
BLOCKS=${BLOCKS:-10}
BLOCK_S=${BLOCK_S:-100}
CONDITIONS=${CONDITIONS:-idle stress}
ARMS=${ARMS:-daemon cyclictest}
INTERVAL_US=${INTERVAL_US:-1000}
PRIORITY=${PRIORITY:-80}
CPU=${CPU:-1}
HOUSE_CPU=${HOUSE_CPU:-0}
PLANT_CPU=${PLANT_CPU-$HOUSE_CPU}
STRESS=${STRESS:---cpu 2 --cpu-method all --vm 1 --vm-bytes 64M}
THRESH_US=${THRESH_US:-300}
if [ -z "${TRACE+x}" ]; then
    if [ -w /sys/kernel/tracing/instances ]; then TRACE=1; else TRACE=0; fi
fi
HMAX_US=100000
# shellcheck source=bench/lib.sh
. bench/lib.sh
bench_machine
bench_need cyclictest stress-ng taskset python3
bench_build
OUT=${OUT:-$(mktemp -d /tmp/handeye-tail.XXXXXX)}
mkdir -p "$OUT/hdr" "$OUT/ct"
OUT=$(cd "$OUT" && pwd)
bench_machine >"$OUT/machine.txt"
blocks="$OUT/blocks.jsonl"
rate=$(python3 -c "print(1e6 / $INTERVAL_US)")
printf '[servo]\nrate_hz = %s\n[rt]\npriority = %s\ncpu = %s\nlock_memory = true\n' \
    "$rate" "$PRIORITY" "$CPU" >"$bench_work/daemon-rt.toml"
printf '[servo]\nrate_hz = %s\n[rt]\npriority = 0\ncpu = -1\nlock_memory = true\n' \
    "$rate" >"$bench_work/daemon-not-rt.toml"
printf '[object]\nmotion = "sinusoidal"\namplitude = [0.03, 0.02, 0.01]\nfrequency_hz = 0.2\n' \
    >"$bench_work/plant.toml"
{
    echo "tail_latency.sh: BLOCKS=$BLOCKS BLOCK_S=$BLOCK_S CONDITIONS='$CONDITIONS' ARMS='$ARMS'"
    echo "  INTERVAL_US=$INTERVAL_US PRIORITY=$PRIORITY CPU=$CPU HOUSE_CPU=$HOUSE_CPU PLANT_CPU=${PLANT_CPU:-any}"
    echo "  STRESS='$STRESS' TRACE=$TRACE THRESH_US=$THRESH_US commit $(git rev-parse --short HEAD 2>/dev/null || echo '?')"
} | tee "$OUT/params.txt"
echo "results in $OUT"

tracer_pid=""
if [ "$TRACE" = 1 ]; then
    # On the other CPU, like the daemon's other threads; it runs in both arms alike.
    taskset -c "$HOUSE_CPU" python3 bench/tail_trace.py "$CPU" "$THRESH_US" "$OUT/trace.jsonl" &
    tracer_pid=$!
    bench_pids+=("$tracer_pid")
    sleep 1
fi

mono_us() { python3 -c 'import time; print(time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000)'; }
# name of an /proc/interrupts line -> count on CPU $CPU
irq() { awk -v k="$1:" -v c=$((CPU + 2)) '$1 == k {print $c}' /proc/interrupts; }
steal() { awk -v k="cpu$CPU" '$1 == k {print $9}' /proc/stat; }
load1() { cut -d' ' -f1 /proc/loadavg; }
counters() { echo "$(irq TLB) $(irq CAL) $(irq RES) $(irq LOC) $(steal) $(load1) $(mono_us)"; }

block() { # arm condition block
    local arm="$1" cond="$2" b="$3" c0 c1 tid tag="$2-$1-$3"
    if [ "$arm" = daemon ]; then
        bench_start "$bench_work/daemon-rt.toml" "$bench_work/plant.toml" "$PLANT_CPU"
    else
        bench_start "$bench_work/daemon-not-rt.toml" "$bench_work/plant.toml" "$PLANT_CPU" "$HOUSE_CPU"
    fi
    bench_ctl target 0 0 0.1 >/dev/null
    sleep 2
    if [ "$cond" = stress ]; then bench_stress $((BLOCK_S + 4)); fi
    sleep 1
    if [ "$arm" = daemon ]; then
        bench_ctl report --reset >/dev/null
        c0=$(counters)
        sleep "$BLOCK_S"
        tid=$(grep -l '^servo$' /proc/"$daemon_pid"/task/*/comm 2>/dev/null | head -n 1 | cut -d/ -f5)
        # The log holds the intervals completed since the reset, up to the request, so the
        # window (and the counters) end when it has been written.
        bench_ctl report --hdr-log "$OUT/hdr/$tag.hdr" >/dev/null
        c1=$(counters)
        "$BIN/examples/hdr_stats" "$OUT/hdr/$tag.hdr" --tag wakeup --period-ns $((INTERVAL_US * 1000)) >"$run_dir/stats.json"
    else
        c0=$(counters)
        cyclictest -q -m -p "$PRIORITY" -a "$CPU" -t 1 -i "$INTERVAL_US" -D "${BLOCK_S}s" -h "$HMAX_US" >"$run_dir/ct.txt" 2>&1 &
        local ct_pid=$!
        sleep 1
        # The measuring thread: the one at a real-time priority (with -h cyclictest prints no
        # thread id).
        tid=$(for t in /proc/"$ct_pid"/task/*; do
            [ "$(awk '{print $18}' "$t/stat" 2>/dev/null)" -lt 0 ] 2>/dev/null && basename "$t"
        done | head -n 1)
        wait "$ct_pid"
        c1=$(counters)
        python3 bench/tail_summary.py --cyclictest "$run_dir/ct.txt" "$OUT/ct/$tag.json" "$INTERVAL_US" >"$run_dir/stats.json"
    fi
    bench_stress_stop
    local rtline
    rtline=$(grep -m1 'servo thread' "$run_dir/handeyed.log" || true)
    bench_stop
    python3 - "$arm" "$cond" "$b" "$c0" "$c1" "$run_dir/stats.json" "$rtline" "${tid:-0}" >>"$blocks" <<'EOF'
import json, sys
arm, cond, b, c0, c1, stats, rtline, tid = sys.argv[1:9]
c0, c1 = c0.split(), c1.split()
d = lambda i: int(c1[i]) - int(c0[i])
s = json.load(open(stats))
print(json.dumps({"arm": arm, "cond": cond, "block": int(b), "tid": int(tid or 0),
    "t_start_us": int(c0[6]), "t_end_us": int(c1[6]),
    "load1_start": float(c0[5]), "load1_end": float(c1[5]),
    "tlb": d(0), "cal": d(1), "res": d(2), "loc": d(3), "steal_ticks": d(4),
    "count": s["count"], "p50": s["p50"], "p99": s["p99"], "p99_9": s["p99_9"],
    "p99_99": s["p99_99"], "max": s["max"], "late": s["above_period"],
    "skipped": s["periods_skipped"], "daemon_rt": rtline}))
EOF
    tail -n 1 "$blocks" | python3 -c '
import json, sys
d = json.loads(sys.stdin.read())
print("  %-6s %-10s #%-2d n=%6d p99 %6.0f p99.9 %6.0f p99.99 %6.0f max %6.0f us late %3d; TLB %d CAL %d steal %d; load %.2f-%.2f" % (
    d["cond"], d["arm"], d["block"], d["count"], d["p99"] / 1e3, d["p99_9"] / 1e3, d["p99_99"] / 1e3,
    d["max"] / 1e3, d["late"], d["tlb"], d["cal"], d["steal_ticks"], d["load1_start"], d["load1_end"]))'
}

read -r -a arms <<<"$ARMS"
for b in $(seq 1 "$BLOCKS"); do
    for cond in $CONDITIONS; do
        if [ $((b % 2)) = 1 ]; then order=("${arms[@]}"); else
            order=(); for ((i = ${#arms[@]} - 1; i >= 0; i--)); do order+=("${arms[i]}"); done
        fi
        for arm in "${order[@]}"; do block "$arm" "$cond" "$b"; done
    done
done
if [ -n "$tracer_pid" ]; then kill -TERM "$tracer_pid" 2>/dev/null || true; wait "$tracer_pid" 2>/dev/null || true; fi
bench_machine | sed 's/^# machine/# machine at the end/' | tee -a "$OUT/machine.txt"
python3 bench/tail_summary.py "$OUT" "$BIN/examples/hdr_stats" "$INTERVAL_US" | tee "$OUT/summary.txt"
