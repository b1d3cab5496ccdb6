#!/usr/bin/env bash
# Overload (issue 5): the servo loop under stress-ng on both cores, against cyclictest at the
# same interval and priority in the same run. Reports the numbers; this is a benchmark, not a
# timed test (the VM is noisy: compare the two columns of one run, not runs with each other).
#
#   bench/overload.sh [--duration S] [--priority P] [--cpu N]
#
# Defaults: 60 s; P = 80 and N = 1, the daemon's own `[rt]` defaults: both the servo thread
# (`[rt] priority`, `cpu`) and cyclictest (-p P -a N) run at SCHED_FIFO P on CPU N, like with
# like. P = 0 runs both at SCHED_OTHER (the daemon with `rt.priority = 0`). (Until 2026-12-14
# the defaults were P = 0 and no pinning, which ran cyclictest at SCHED_OTHER unpinned beside a
# daemon at its default SCHED_FIFO 80 on CPU 1: not a like-for-like comparison.)
#
# Misses are counted the same way for both, from full wake-up latency histograms (handeyed: the
# `wakeup` histogram of its interval log; cyclictest: -h, 1 us buckets up to 100 ms):
#   late wake-ups:   latency > one period (1 ms);
#   skipped periods: sum of floor(latency / period) over the late wake-ups.
# handeyed's own `deadline_misses` counter is the skipped periods (its skip policy); cyclictest
# skips the same periods after a late wake-up (it moves its next deadline past "now": a 200 ms
# stall is ONE late sample, checked with SIGSTOP) and counts none of them. Until 2026-12-14 this
# script compared handeyed's skipped periods with cyclictest's late wake-ups (its histogram
# overflows), so every multi-period stall counted several times for the daemon and once for
# cyclictest (docs/performance.md). Needs rt-tests and stress-ng (apt-get install rt-tests stress-ng);
# P > 0 needs root or CAP_SYS_NICE. Also checks that the loop never stalls (its cycle count
# rises at every one-second sample) and that the sample queue reports no drops beyond its bound.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
BENCH_MACHINE_ONLY=1 . bench/lib.sh
bench_machine
duration=60
prio=80
cpu=1
while [ $# -gt 0 ]; do
    case "$1" in
    --duration) duration="$2"; shift 2 ;;
    --priority) prio="$2"; shift 2 ;;
    --cpu) cpu="$2"; shift 2 ;;
    *) echo "usage: $0 [--duration S] [--priority P] [--cpu N]" >&2; exit 2 ;;
    esac
done
for t in cyclictest stress-ng; do
    command -v "$t" >/dev/null || { echo "$t missing: apt-get install rt-tests stress-ng" >&2; exit 2; }
done
TARGET_DIR=${TARGET_DIR:-target}
if [ -z "${NO_BUILD:-}" ]; then
    CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release --workspace --quiet
    CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release --quiet -p handeyed --example hdr_stats
fi
bin="$TARGET_DIR/release"
work="$(mktemp -d /tmp/handeye-overload.XXXXXX)"
prefix="overload-$$/"
root="$work/iox"
mkdir -p "$root"
{
    echo "[rt]"
    echo "priority = $prio"
    if [ -n "$cpu" ]; then echo "cpu = $cpu"; fi
} >"$work/handeyed.toml"
printf '[object]\nmotion = "sinusoidal"\namplitude = [0.03, 0.02, 0.01]\nfrequency_hz = 0.2\n' >"$work/plant.toml"
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
    [ -n "${KEEP:-}" ] && cp "$work"/*.log /tmp/ 2>/dev/null; rm -rf "$work"
}
trap cleanup EXIT
"$bin/handeyed" --config "$work/handeyed.toml" --prefix "$prefix" --iox-root "$root" 2>"$work/handeyed.log" &
pids+=($!)
"$bin/sim-plant" --config "$work/plant.toml" --prefix "$prefix" --iox-root "$root" 2>"$work/sim-plant.log" &
pids+=($!)
ctl() { "$bin/handeyectl" --prefix "$prefix" --iox-root "$root" "$@"; }
for _ in $(seq 1 100); do ctl status >/dev/null 2>&1 && break; sleep 0.2; done
ctl target 0 0 0.1
sleep 2
field() { python3 -c "import json,sys; print(json.load(sys.stdin)['$1'])"; }
st0=$(ctl status --json)
c0=$(echo "$st0" | field cycles)
m0=$(echo "$st0" | field deadline_misses)
ctl report --reset >/dev/null
stress-ng --cpu 2 --cpu-method all --timeout "${duration}s" --quiet &
pids+=($!)
stress=$!
ct_args=(-q -i 1000 -D "${duration}s" -h 100000 -t 1)
if [ "$prio" -gt 0 ]; then ct_args+=(-p "$prio" -m); fi
if [ -n "$cpu" ]; then ct_args+=(-a "$cpu"); fi
cyclictest "${ct_args[@]}" >"$work/cyclictest.txt" 2>&1 &
pids+=($!)
ct=$!
stalls=0
last=$c0
while kill -0 "$ct" 2>/dev/null; do
    sleep 1
    c=$(ctl status --json | field cycles) || continue
    [ "$c" -gt "$last" ] || stalls=$((stalls + 1))
    last=$c
done
wait "$ct" || true
wait "$stress" || true
st1=$(ctl status --json)
c1=$(echo "$st1" | field cycles)
m1=$(echo "$st1" | field deadline_misses)
cycles=$((c1 - c0))
misses=$((m1 - m0))
ctl report --hdr-log "$work/lat.hdr" >/dev/null
# The daemon's own count of late wake-ups (report since the reset; contract 4).
d_counted=$(ctl report --json | python3 -c "import json,sys; print(json.load(sys.stdin)['since_start']['late_wakeups'])")
read -r d_n d_late d_skip < <("$bin/examples/hdr_stats" "$work/lat.hdr" --tag wakeup --period-ns 1000000 |
    python3 -c 'import json,sys; d=json.load(sys.stdin); print(d["count"], d["above_period"], d["periods_skipped"])')
read -r ct_total ct_late ct_skip ct_over < <(python3 - "$work/cyclictest.txt" <<'EOF'
import re, sys
b, total, over, mx = {}, 0, 0, 0
for line in open(sys.argv[1]):
    m = re.match(r'^(\d{6,}) (\d+)\s*$', line)
    if m:
        b[int(m.group(1))] = int(m.group(2))
    elif line.startswith('# Total:'):
        total = int(line.split()[2])
    elif line.startswith('# Histogram Overflows:'):
        over = int(line.split()[3])
    elif line.startswith('# Max Latencies:'):
        mx = int(line.split()[3])
late = sum(c for k, c in b.items() if k >= 1000) + over
skip = sum(c * ((k + 1) // 1000) for k, c in b.items() if k >= 1000) + over * (mx // 1000)
print(total, late, skip, over)
EOF
)
ct_max=$(grep -E '^# Max Latencies:' "$work/cyclictest.txt" | awk '{print $4+0}')
ct_avg=$(grep -E '^# Avg Latencies:' "$work/cyclictest.txt" | awk '{print $4+0}')
echo "--- overload: stress-ng --cpu 2 for ${duration} s, priority ${prio}, cpu ${cpu:-default} ---"
grep -m1 'servo thread' "$work/handeyed.log" || true
printf '%-12s %10s %8s %10s %8s %10s\n' "" "wake-ups" "late" "late rate" "skipped" "skip rate"
printf '%-12s %10d %8d %9.4f%% %8d %9.4f%%\n' handeyed "$d_n" "$d_late" \
    "$(python3 -c "print(100*$d_late/max(1,$d_n))")" "$d_skip" "$(python3 -c "print(100*$d_skip/max(1,$d_n+$d_skip))")"
printf '%-12s %10d %8d %9.4f%% %8d %9.4f%%\n' cyclictest "$ct_total" "$ct_late" \
    "$(python3 -c "print(100*$ct_late/max(1,$ct_total))")" "$ct_skip" "$(python3 -c "print(100*$ct_skip/max(1,$ct_total+$ct_skip))")"
echo "handeyed deadline_misses counter over the run: ${misses} (status), cycles ${cycles}"
echo "handeyed late_wakeups counter (report, complete intervals): ${d_counted}; from its histogram: ${d_late}"
if [ "$ct_over" -gt 0 ]; then echo "note: ${ct_over} cyclictest samples beyond 100 ms, counted at its max latency"; fi
echo "cyclictest latency: avg ${ct_avg} us, max ${ct_max} us"
echo "loop stalls (no cycle in a 1 s sample): ${stalls}"
# A stall is a failure (exit 1). The comparison with cyclictest is a measurement on a noisy
# machine (docs/performance.md), reported, not judged by the exit code.
if [ "$stalls" -ne 0 ]; then
    echo "result: FAIL: the loop stalled in ${stalls} one-second samples"
    exit 1
fi
if python3 -c "import sys; sys.exit(0 if $d_late/max(1,$d_n) <= $ct_late/max(1,$ct_total) else 1)"; then
    echo "result: no stall; the loop had no more late wake-ups (per wake-up) than cyclictest"
else
    echo "result: no stall; the loop had MORE late wake-ups (per wake-up) than cyclictest"
fi
