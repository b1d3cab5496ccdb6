#!/usr/bin/env bash
# Soak (issue 5): handeyed and sim-plant tracking a moving object for a bounded time, sampled
# every --every seconds. Reports resident memory of both processes, cycles and deadline misses,
# and the number of iceoryx2 files of the instance, and checks at the end that
#   - resident memory is flat (growth after the warm-up <= --rss-slack-kb),
#   - every period of the daemon's run is accounted for (cycles + misses ~ elapsed x rate),
#   - the iceoryx2 files do not grow,
#   - the latency histograms count every cycle: in each report sample, the since-start
#     compute and wake-up histograms hold exactly as many values as the report's cycle count.
#
#   [BIN=DIR] bench/soak.sh [--duration S] [--every S] [--warmup S] [--rss-slack-kb K]
#
# Defaults: 3600 s, a sample every 10 s, the first 60 s as warm-up, 1024 KiB slack. The daemon
# keeps a bounded ring of latency-report intervals (`report.log_intervals`, 600 by default: ten
# minutes to fill); the soak sets it to 30 so that the ring is full before the warm-up ends and
# any growth after it is real.
#
# Runs on a private service prefix and iceoryx2 root; stops both processes on exit.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
BENCH_MACHINE_ONLY=1 . bench/lib.sh
bench_machine
duration=3600
every=10
slack_kb=1024
warmup=60
while [ $# -gt 0 ]; do
    case "$1" in
    --duration) duration="$2"; shift 2 ;;
    --every) every="$2"; shift 2 ;;
    --rss-slack-kb) slack_kb="$2"; shift 2 ;;
    --warmup) warmup="$2"; shift 2 ;;
    *) echo "usage: $0 [--duration S] [--every S] [--warmup S] [--rss-slack-kb K]" >&2; exit 2 ;;
    esac
done
# BIN=DIR runs prebuilt binaries (e.g. a copy, so that rebuilding the tree during a long soak
# does not matter); otherwise the workspace is built first.
if [ -n "${BIN:-}" ]; then
    bin="$BIN"
else
    cargo build --release --workspace --quiet
    bin=target/release
fi
work="$(mktemp -d /tmp/handeye-soak.XXXXXX)"
prefix="soak-$$/"
root="$work/iox"
mkdir -p "$root"
cat >"$work/plant.toml" <<'TOML'
[object]
motion = "sinusoidal"
amplitude = [0.03, 0.02, 0.01]
frequency_hz = 0.1
TOML
printf '[report]\nlog_intervals = 30\n' >"$work/handeyed.toml"
if ! "$bin/handeyed" --config "$work/handeyed.toml" --check >/dev/null 2>&1; then
    : >"$work/handeyed.toml" # a build without [report]
fi
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
    rm -rf "$work"
}
trap cleanup EXIT
"$bin/handeyed" --config "$work/handeyed.toml" --prefix "$prefix" --iox-root "$root" 2>"$work/handeyed.log" &
pids+=($!)
daemon=$!
"$bin/sim-plant" --config "$work/plant.toml" --prefix "$prefix" --iox-root "$root" 2>"$work/sim-plant.log" &
pids+=($!)
plant=$!
ctl() { "$bin/handeyectl" --prefix "$prefix" --iox-root "$root" "$@"; }
for _ in $(seq 1 100); do ctl status >/dev/null 2>&1 && break; sleep 0.2; done
ctl target 0 0 0.1
rss() { awk '/^VmRSS:/ { print $2 }' "/proc/$1/status"; }
field() { python3 -c "import json,sys; print(json.load(sys.stdin)['$1'])"; }
# iceoryx2 files of this instance: everything under its root, and the /dev/shm entries whose
# names carry an id (service hash, node or port id) named by a file or directory under its root.
# iox_list prints their paths (so that growth can be named), iox_files counts them.
iox_list() {
    local ids="$work/ids"
    { find "$root" -type f -printf '%f\n' | sed -E 's/^iox2_//; s/\.[a-z_]+$//'
      find "$root/nodes" -mindepth 1 -maxdepth 1 -type d -printf '%f\n' 2>/dev/null; } |
        grep -E '^[0-9a-f]{16,}$' | sort -u >"$ids"
    find "$root" -type f
    if [ -s "$ids" ]; then
        ls /dev/shm | grep -F -f "$ids" | sed 's|^|/dev/shm/|' || true
    fi
}
iox_files() { iox_list | wc -l; }
printf '%8s %10s %10s %12s %10s %8s\n' "t [s]" "daemon KB" "plant KB" "cycles" "misses" "iox"
start=$(date +%s)
first_d="" first_p="" first_f="" first_c="" first_m="" first_t=""
max_d=0 max_p=0 max_f=0 hist_checks=0 hist_fail=0 unanswered=0
while :; do
    now=$(( $(date +%s) - start ))
    kill -0 "$daemon" && kill -0 "$plant" || { echo "soak: a process died" >&2; exit 1; }
    # A loaded machine can delay an answer past the client's timeout: retry, and count samples
    # the daemon did not answer at all (any is a failure, reported at the end).
    st=""
    for _ in 1 2 3; do st=$(ctl status --timeout-ms 5000 --json 2>/dev/null) && break; st=""; done
    if [ -z "$st" ]; then unanswered=$((unanswered + 1)); sleep "$every"; continue; fi
    c=$(echo "$st" | field cycles)
    m=$(echo "$st" | field deadline_misses)
    d=$(rss "$daemon") p=$(rss "$plant") f=$(iox_files)
    # One report: its cycle count and its histogram counts come from the same snapshot.
    rep=""
    for _ in 1 2 3; do rep=$(ctl report --timeout-ms 5000 --json 2>/dev/null) && break; rep=""; done
    if [ -z "$rep" ]; then unanswered=$((unanswered + 1)); sleep "$every"; continue; fi
    hist_bad=$(echo "$rep" | python3 -c "
import json, sys
s = json.load(sys.stdin)['since_start']
h = s['histograms']
print(0 if h['compute']['count'] == s['cycles'] == h['wakeup']['count'] else 1)")
    if [ "$hist_bad" != 0 ]; then hist_fail=$((hist_fail + 1)); fi
    hist_checks=$((hist_checks + 1))
    printf '%8d %10d %10d %12d %10d %8d\n' "$now" "$d" "$p" "$c" "$m" "$f"
    if [ -z "$first_d" ] && [ "$now" -ge "$warmup" ]; then
        first_d=$d first_p=$p first_f=$f first_c=$c first_m=$m first_t=$now
        iox_list | sort >"$work/iox-first"
    fi
    if [ -n "$first_d" ]; then
        [ "$d" -gt "$max_d" ] && max_d=$d
        [ "$p" -gt "$max_p" ] && max_p=$p
        [ "$f" -gt "$max_f" ] && max_f=$f
    fi
    [ "$now" -ge "$duration" ] && break
    sleep "$every"
done
[ -n "$first_d" ] || { echo "soak: --duration must exceed --warmup" >&2; exit 2; }
elapsed=$((now - first_t))
periods=$(( (c - first_c) + (m - first_m) ))
echo "--- soak summary over ${elapsed} s after a ${warmup} s warm-up ---"
echo "daemon RSS ${first_d} -> ${d} KB (max ${max_d}); plant RSS ${first_p} -> ${p} KB (max ${max_p})"
if [ "$elapsed" -gt 0 ]; then
    echo "RSS growth rate: daemon $(( (d - first_d) * 3600 / elapsed )) KB/h, plant $(( (p - first_p) * 3600 / elapsed )) KB/h"
fi
echo "cycles $((c - first_c)), deadline misses $((m - first_m)), periods accounted ${periods} of ~$((elapsed * 1000))"
echo "iceoryx2 files ${first_f} -> ${f} (max ${max_f})"
echo "histogram counts equal to cycles in $((hist_checks - hist_fail)) of ${hist_checks} reports"
ok=1
[ $((max_d - first_d)) -le "$slack_kb" ] || { echo "FAIL: daemon RSS grew by $((max_d - first_d)) KB"; ok=0; }
[ $((max_p - first_p)) -le "$slack_kb" ] || { echo "FAIL: plant RSS grew by $((max_p - first_p)) KB"; ok=0; }
if [ "$max_f" -gt "$first_f" ]; then
    echo "FAIL: iceoryx2 files grew from ${first_f} to ${max_f}; new since the warm-up:"
    iox_list | sort | comm -13 "$work/iox-first" - | sed 's/^/  /'
    ok=0
fi
[ "$unanswered" = 0 ] || { echo "FAIL: the daemon left ${unanswered} samples unanswered (3 tries of 5 s)"; ok=0; }
[ "$hist_fail" = 0 ] || { echo "FAIL: histogram counts differed from cycles in ${hist_fail} reports"; ok=0; }
if [ "$elapsed" -gt 0 ]; then
    # Coarse: the wall clock here is sampled by this script, one status call apart.
    lo=$(( elapsed * 1000 * 95 / 100 - 2000 ))
    [ "$periods" -ge "$lo" ] || { echo "FAIL: only ${periods} periods accounted for"; ok=0; }
fi
[ "$ok" = 1 ] && echo "result: PASS" || { echo "result: FAIL"; exit 1; }
