#!/usr/bin/env bash
# handeye-bridge on loopback (issue 16; docs/performance.md, "The bridge across hosts"), three
# measurements in one run:
# 1. latency: a raw Zenoh ping-pong (two sessions, TCP on loopback, envelope-sized payloads)
#    against the same ping-pong through two iceoryx2 instances joined by two bridges
#    (FeatureSample out on instance A's features, Command back on instance B's commands:
#    bridge/examples/bridge_pingpong.rs); the difference is what the bridges add;
# 2. throughput: the real loop across the bridges, handeyed at servo.rate_hz (1 kHz) on instance
#    B, sim-plant with a CAMERA_HZ (100 Hz) camera on instance A, for DURATION s after the target
#    is set: the bridges' forwarded, shed, lost and dropped counts from their status files
#    (written every 500 ms, so the rates are good to a few per cent);
# 3. the CPU time each bridge used in that interval (utime + stime from /proc/PID/stat), as a
#    share of one CPU.
#
#   bench/bridge.sh
#
# Environment (defaults): N (2000) round trips per ping-pong; DURATION (20) s; CAMERA_HZ (100);
# TARGET_DIR, NO_BUILD (bench/lib.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
N=${N:-2000}
DURATION=${DURATION:-20}
CAMERA_HZ=${CAMERA_HZ:-100}
bench_machine
if [ -z "${NO_BUILD:-}" ]; then
    CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release --quiet -p handeyed -p sim-plant -p handeyectl -p handeye-bridge
    CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release --quiet -p handeye-bridge --examples
fi
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

bridge_conf() { # name listen|connect port exports imports export_services import_services status_file
    cat <<EOT
[zenoh]
key_prefix = "handeye-bench/$$"
$2 = ["tcp/127.0.0.1:$3"]
[bridge]
name = "$1"
export_streams = [$4]
import_streams = [$5]
export_services = [$6]
import_services = [$7]
status_file = "$8"
status_interval_ms = 500
EOT
}

start_pair() { # tag -> sets A_PREFIX A_ROOT B_PREFIX B_ROOT BA BB
    local tag=$1 port
    port=$(free_port)
    A_PREFIX="bench-$tag-a-$$/"; A_ROOT="$bench_work/$tag-a/iox"
    B_PREFIX="bench-$tag-b-$$/"; B_ROOT="$bench_work/$tag-b/iox"
    mkdir -p "$A_ROOT" "$B_ROOT"
    bridge_conf plant-host listen "$port" '"features", "hand_state", "ground_truth"' '"commands", "status"' '' '"control", "report"' "$bench_work/$tag-a.json" >"$bench_work/$tag-a.toml"
    bridge_conf daemon-host connect "$port" '"commands", "status"' '"features", "hand_state", "ground_truth"' '"control", "report"' '' "$bench_work/$tag-b.json" >"$bench_work/$tag-b.toml"
    "$BIN/handeye-bridge" --config "$bench_work/$tag-a.toml" --prefix "$A_PREFIX" --iox-root "$A_ROOT" 2>"$bench_work/$tag-a.log" &
    BA=$!; bench_pids+=("$BA")
    "$BIN/handeye-bridge" --config "$bench_work/$tag-b.toml" --prefix "$B_PREFIX" --iox-root "$B_ROOT" 2>"$bench_work/$tag-b.log" &
    BB=$!; bench_pids+=("$BB")
}

cpu_ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }

echo "## 1. latency, $N round trips each, one every 5 ms"
"$BIN/examples/bridge_pingpong" zenoh "$(free_port)" "$N"
start_pair lat
"$BIN/examples/bridge_pingpong" bridged "$A_PREFIX" "$A_ROOT" "$B_PREFIX" "$B_ROOT" "$N"
kill -TERM "$BA" "$BB"; wait "$BA" "$BB" 2>/dev/null || true

echo "## 2. the loop across the bridges: handeyed 1 kHz, sim-plant camera $CAMERA_HZ Hz, $DURATION s"
start_pair loop
"$BIN/handeyed" --prefix "$B_PREFIX" --iox-root "$B_ROOT" 2>"$bench_work/daemon.log" &
bench_pids+=("$!")
printf '[camera]\nrate_hz = %s\n[object]\ninitial_offset = [0.04, -0.03, 0.03]\n' "$CAMERA_HZ" >"$bench_work/plant.toml"
"$BIN/sim-plant" --config "$bench_work/plant.toml" --prefix "$A_PREFIX" --iox-root "$A_ROOT" 2>"$bench_work/plant.log" &
bench_pids+=("$!")
ctl() { "$BIN/handeyectl" --prefix "$A_PREFIX" --iox-root "$A_ROOT" "$@"; }
for _ in $(seq 1 100); do
    ctl status --json 2>/dev/null | grep -q '"plant_connected": *true' && break
    sleep 0.2
done
ctl target 0 0 0.1 >/dev/null
sleep 2
hz=$(getconf CLK_TCK)
a0=$(cpu_ticks "$BA"); b0=$(cpu_ticks "$BB")
cp "$bench_work/loop-a.json" "$bench_work/a0.json"; cp "$bench_work/loop-b.json" "$bench_work/b0.json"
t0=$(date +%s.%N)
sleep "$DURATION"
a1=$(cpu_ticks "$BA"); b1=$(cpu_ticks "$BB")
t1=$(date +%s.%N)
sleep 0.6   # one more status write
cp "$bench_work/loop-a.json" "$bench_work/a1.json"; cp "$bench_work/loop-b.json" "$bench_work/b1.json"
python3 - "$bench_work" "$t0" "$t1" "$a0" "$a1" "$b0" "$b1" "$hz" <<'PY'
import json, sys
w, t0, t1, a0, a1, b0, b1, hz = sys.argv[1:]
dt = float(t1) - float(t0)
for side, c0, c1 in (("a", a0, a1), ("b", b0, b1)):
    s0 = json.load(open(f"{w}/{side}0.json")); s1 = json.load(open(f"{w}/{side}1.json"))
    print(f"bridge {s1['name']}: cpu {100 * (int(c1) - int(c0)) / int(hz) / dt:.1f} % of one CPU over {dt:.1f} s")
    for k, f in sorted(s1["flows"].items()):
        d = {x: f[x] - s0["flows"][k][x] for x in ("forwarded", "shed", "lost", "unsynced", "failed")}
        print(f"  {f['direction']:6} {k:13} {d['forwarded'] / dt:8.1f} /s  shed {d['shed']}  lost {d['lost']}  failed {d['failed']}")
    print(f"  dropped {s1['dropped']}; clock offset {s1['clock']['offset_ns']} ns, rtt {s1['clock']['rtt_ns']} ns; link latency {s1['link_latency']}")
PY
ctl status --json | python3 -c 'import json,sys; s=json.load(sys.stdin); print("daemon via the bridges: mode %s, error %.2e" % (s["mode"], s["error"]))'
