#!/usr/bin/env bash
# Frame-mode end-to-end latency (issue 4), with handeyed in `servo.trigger = "frame"`, for
# frame_wait "event" and "poll", measured at the plant two ways in the same run:
# - publication -> answer: sim-plant --answer-probe spins after publishing each frame until the
#   command answering it arrives (sim-plant/src/answer_probe.rs), exactly as the raw ping waits
#   for its pong: the like-for-like measure, on which the goal is judged;
# - capture -> plant step: the `e2e` histogram of `handeyectl report` (capture stamp to the
#   command's receipt), which adds the plant's own wake-up delay before it publishes.
# Both against a raw iceoryx2 ping-pong of the same payloads (FeatureSample out, Command back:
# daemon/examples/iox_pingpong.rs) in the same run, waiting the same way. Goal: p99 <= 2x the
# raw round trip's p99.
#
#   bench/frame_e2e.sh
#
# Environment (defaults): REPEATS (3); DURATION (20) s per run; MODES ("event poll");
# CAMERA_HZ (1000) frames per second; PHYSICS_HZ (20000) plant steps per second; CPU (1) for
# the servo thread / pong; PLANT_CPU (0) for sim-plant / ping; PRIORITY_EVENT (80) and
# PRIORITY_POLL (80) SCHED_FIFO priority of the servo thread and of pong; PLANT_PRIORITY (70),
# SCHED_FIFO of sim-plant and of ping (0: SCHED_OTHER); TARGET_DIR, NO_BUILD.
#
# Why these settings:
# - sim-plant takes commands once per physics step, so its e2e includes the wait for the next
#   step after the command arrives (up to 1 / PHYSICS_HZ); 20 kHz (its maximum) keeps that at
#   <= 50 us. The raw ping busy-polls for the answer, so it has no such wait: the comparison
#   shows what the plant's step structure adds, and the script prints that bound.
# - The daemon runs at servo.rate_hz = CAMERA_HZ / 2: in frame mode the period is only the
#   watchdog (a cycle runs when no frame came for one period), so it stays out of the way.
# - "poll" spins. At SCHED_FIFO the kernel takes up to 50 ms of every second from a spinning
#   real-time task when ordinary tasks wait on its CPU (sched_rt_runtime_us; on 6.12+ kernels
#   the fair server): that shows in the tail (max), for the daemon and pong alike. At
#   SCHED_OTHER (PRIORITY_POLL=0) the spinner shares its CPU with whatever else runs there, which
#   on this shared VM made p99 worse (1.0 ms daemon, 8 ms raw in a trial run), so FIFO it is.
# - sim-plant and ping run pinned to PLANT_CPU at PLANT_PRIORITY, so that the plant's own
#   wake-up latency is as small as the VM allows and the same on both sides.
set -euo pipefail
cd "$(dirname "$0")/.."
REPEATS=${REPEATS:-3}
DURATION=${DURATION:-20}
MODES=${MODES:-event poll}
CAMERA_HZ=${CAMERA_HZ:-1000}
PHYSICS_HZ=${PHYSICS_HZ:-20000}
CPU=${CPU:-1}
PLANT_CPU=${PLANT_CPU:-0}
PRIORITY_EVENT=${PRIORITY_EVENT:-80}
PRIORITY_POLL=${PRIORITY_POLL:-80}
PLANT_PRIORITY=${PLANT_PRIORITY:-70}
# shellcheck source=bench/lib.sh
. bench/lib.sh
bench_machine
bench_need taskset chrt python3
bench_build
results="$bench_work/results.jsonl"
: >"$results"
servo_hz=$(python3 -c "print($CAMERA_HZ / 2)")
interval_us=$(python3 -c "print(1e6 / $CAMERA_HZ)")
printf '[physics]\nrate_hz = %s\n[camera]\nrate_hz = %s\n[object]\nmotion = "sinusoidal"\namplitude = [0.03, 0.02, 0.01]\nfrequency_hz = 0.2\n' \
    "$PHYSICS_HZ" "$CAMERA_HZ" >"$bench_work/plant.toml"
plant_cmd=(taskset -c "$PLANT_CPU")
[ "$PLANT_PRIORITY" -gt 0 ] && plant_cmd=(chrt -f "$PLANT_PRIORITY" taskset -c "$PLANT_CPU")

prio_of() { if [ "$1" = event ]; then echo "$PRIORITY_EVENT"; else echo "$PRIORITY_POLL"; fi; }

run_daemon() { # mode repeat
    local prio cfg="$bench_work/handeyed-$1.toml"
    prio=$(prio_of "$1")
    printf '[servo]\nrate_hz = %s\ntrigger = "frame"\nframe_wait = "%s"\n[rt]\npriority = %s\ncpu = %s\n' \
        "$servo_hz" "$1" "$prio" "$CPU" >"$cfg"
    run_dir="$(mktemp -d "$bench_work/run.XXXXXX")"
    run_prefix="bench-$$-$(basename "$run_dir")/"
    mkdir -p "$run_dir/iox"
    "$BIN/handeyed" --config "$cfg" --prefix "$run_prefix" --iox-root "$run_dir/iox" 2>"$run_dir/handeyed.log" &
    daemon_pid=$!
    bench_pids+=("$daemon_pid")
    for _ in $(seq 1 100); do bench_ctl status >/dev/null 2>&1 && break; sleep 0.2; done
    "${plant_cmd[@]}" "$BIN/sim-plant" --config "$bench_work/plant.toml" --prefix "$run_prefix" \
        --iox-root "$run_dir/iox" --answer-probe 2>"$run_dir/sim-plant.log" &
    plant_pid=$!
    bench_pids+=("$plant_pid")
    bench_ctl target 0 0 0.1 >/dev/null
    sleep 3
    bench_ctl report --reset >/dev/null
    sleep "$DURATION"
    # The plant publishes its e2e histogram once a second: let the last one arrive.
    sleep 1.2
    bench_ctl report --json >"$run_dir/report.json"
    bench_stop
    python3 - "$1" "$2" "$run_dir/report.json" "$run_dir/sim-plant.log" "$run_dir/handeyed.log" >>"$results" <<'EOF'
import json, re, sys
mode, rep, path, plog, dlog = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
r = json.load(open(path))["since_start"]
h = r["histograms"]
e = h["e2e"]
plant = " ".join(l.strip() for l in open(plog) if "deadline misses" in l)
rt = next((l.strip() for l in open(dlog) if "servo thread" in l), "")
probe = next(l for l in open(plog) if "answer probe:" in l)
m = re.search(r"(\d+) frames answered, (\d+) not within .* frames\) p50 ([\d.]+) p99 ([\d.]+) p99\.99 ([\d.]+) max ([\d.]+) us", probe)
pr = dict(zip(["answered", "unanswered", "p50", "p99", "p99_99", "max"], map(float, m.groups())))
print(json.dumps({"tool": "handeyed", "mode": mode, "repeat": rep, "count": e["count"],
    "p50": e["p50"], "p99": e["p99"], "p99_99": e["p99_99"], "max": e["max"],
    "probe": {k: (v if k in ("answered", "unanswered") else v * 1e3) for k, v in pr.items()},
    "frame_cycles": r["frame_cycles"], "cycles": r["cycles"],
    "feature_age_p99": h["feature_age"]["p99"], "compute_p99": h["compute"]["p99"],
    "plant": plant, "rt": rt}))
EOF
}

run_pingpong() { # mode repeat
    local prio out="$bench_work/pp-$1-$2.json"
    prio=$(prio_of "$1")
    "$BIN/examples/iox_pingpong" --mode "$1" --samples $((DURATION * CAMERA_HZ)) \
        --interval-us "$interval_us" --cpu "$CPU" --priority "$prio" --ping-cpu "$PLANT_CPU" \
        --ping-priority "$PLANT_PRIORITY" --iox-root "$bench_work/pp-iox" >"$out"
    python3 - "$1" "$2" "$out" >>"$results" <<'EOF'
import json, sys
mode, rep, path = sys.argv[1], int(sys.argv[2]), sys.argv[3]
d = json.load(open(path))
print(json.dumps({"tool": "iox_pingpong", "mode": mode, "repeat": rep, "count": d["count"],
    "lost": d["lost"], "p50": d["p50"], "p99": d["p99"], "p99_99": d["p99_99"], "max": d["max"]}))
EOF
}

show='
import json, sys
for l in sys.stdin:
    d = json.loads(l)
    f = lambda v: "%.1f" % (v / 1000)
    print("  %-5s #%d %-12s n=%6d p50 %7s p99 %8s p99.99 %8s max %8s us" % (d["mode"], d["repeat"],
        d["tool"], d["count"], f(d["p50"]), f(d["p99"]), f(d["p99_99"]), f(d["max"])))
    if "probe" in d:
        p = d["probe"]
        print("  %-5s #%d %-12s n=%6d p50 %7s p99 %8s p99.99 %8s max %8s us (%d unanswered)" % (d["mode"],
            d["repeat"], "probe", p["answered"], f(p["p50"]), f(p["p99"]), f(p["p99_99"]), f(p["max"]),
            p["unanswered"]))
'
echo "frame_e2e.sh: ${REPEATS} x ${DURATION} s per mode (${MODES}); camera ${CAMERA_HZ} Hz, physics ${PHYSICS_HZ} Hz, servo watchdog ${servo_hz} Hz; servo/pong CPU ${CPU} (FIFO ${PRIORITY_EVENT} event, ${PRIORITY_POLL} poll), plant/ping CPU ${PLANT_CPU} (FIFO ${PLANT_PRIORITY})"
for mode in $MODES; do
    for r in $(seq 1 "$REPEATS"); do
        if [ $((r % 2)) = 1 ]; then run_daemon "$mode" "$r"; run_pingpong "$mode" "$r"
        else run_pingpong "$mode" "$r"; run_daemon "$mode" "$r"; fi
        tail -n 2 "$results" | python3 -c "$show"
    done
done
grep '"handeyed"' "$results" | python3 -c '
import json, sys
for l in sys.stdin:
    d = json.loads(l)
    print("  %s #%d daemon: %d cycles, %d started by a frame; feature_age p99 %.1f us, compute p99 %.1f us; %s" % (
        d["mode"], d["repeat"], d["cycles"], d["frame_cycles"], d["feature_age_p99"] / 1e3, d["compute_p99"] / 1e3, d["plant"]))
'
python3 - "$results" "$PHYSICS_HZ" <<'EOF'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
step_us = 1e6 / float(sys.argv[2])
def med(tool, mode, key, sub=None):
    v = [(r[sub] if sub else r)[key] for r in rows if r["tool"] == tool and r["mode"] == mode]
    return statistics.median(v) if v else None
print("--- medians (us) ---")
print(f"{'mode':6} {'measure':8} {'capture->plant step':>20} {'publication->answer':>20} {'raw round trip':>15} {'ratio':>7}")
for mode in dict.fromkeys(r["mode"] for r in rows):
    for key in ["p50", "p99", "p99_99", "max"]:
        a, p, b = med("handeyed", mode, key), med("handeyed", mode, key, "probe"), med("iox_pingpong", mode, key)
        print(f"{mode:6} {key:8} {a/1e3:20.1f} {p/1e3:20.1f} {b/1e3:15.1f} {p/b:7.2f}")
    p, b = med("handeyed", mode, "p99", "probe"), med("iox_pingpong", mode, "p99")
    un = statistics.median(r["probe"]["unanswered"] / (r["probe"]["unanswered"] + r["probe"]["answered"])
                           for r in rows if r["tool"] == "handeyed" and r["mode"] == mode)
    print(f"{mode}: publication->answer p99 (answered frames) / raw p99 = {p/b:.2f} -> goal (<= 2x) "
          f"{'met' if p <= 2 * b else 'MISSED'}; {100 * un:.2f} % of frames (median) not answered within"
          f" one camera period (stalls of the daemon; the raw ping-pong counts one long round trip per"
          f" stall instead); the capture-stamped e2e adds the plant's wake-up and its step structure,"
          f" up to {step_us:.0f} us")
EOF
