#!/usr/bin/env bash
# iceoryx2's own Zenoh tunnel against handeye-bridge and raw Zenoh, on loopback, in one run
# (issue 16; docs/operations.md §9.1). Two iceoryx2 instances (own roots, as two hosts), joined
#   - by two `iox2-link-tunnel-zenoh` processes (crate iceoryx2-integrations-zenoh-link-tunnel-cli
#     0.10.0; each started in a directory whose config/iceoryx2.toml names its instance's root,
#     since the CLI reads only iceoryx2's global config), in each wake-up mode of WAKES;
#   - by two handeye-bridge processes (the `bridged` row of bench/bridge.sh);
# and a raw Zenoh ping-pong for reference. Measured with bridge/examples/bridge_pingpong.rs:
#   pub-sub   a FeatureSample on A's features answered by a Command on B's commands (our QoS,
#             the services created by the ping-pong on both instances before the tunnel
#             mirrors them; the tunnel mirrors by name, so both instances use one prefix);
#   events    an event ping-pong (ping_event A -> B, pong_event B -> A, iceoryx2's defaults);
#   rr        a `control` server on A: does the service appear on B, is a client there answered.
#
#   TUNNEL_BIN=/path/to/iox2-link-tunnel-zenoh bench/tunnel.sh
#
# Environment: TUNNEL_BIN (required), N (1000) round trips per ping-pong, WAKES (the tunnel's
# wake-up options, ';'-separated: "default" = none, i.e. its 100 ms poll), TARGET_DIR, NO_BUILD.
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
N=${N:-1000}
WAKES=${WAKES:-default;--reactive --poll 1;--reactive --listener @frame_event}
: "${TUNNEL_BIN:?set TUNNEL_BIN to the iox2-link-tunnel-zenoh binary}"
bench_machine
if [ -z "${NO_BUILD:-}" ]; then
    CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release --quiet -p handeye-bridge --bins --examples
fi
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
PP="$BIN/examples/bridge_pingpong"

echo "## raw Zenoh, $N round trips, one every 5 ms"
"$PP" zenoh "$(free_port)" "$N"

echo "## handeye-bridge, $N round trips"
port=$(free_port)
A_ROOT="$bench_work/br-a/iox"; B_ROOT="$bench_work/br-b/iox"; mkdir -p "$A_ROOT" "$B_ROOT"
conf() { printf '[zenoh]\nkey_prefix = "handeye-bench/%s"\n%s = ["tcp/127.0.0.1:%s"]\n[bridge]\nname = "%s"\nexport_streams = [%s]\nimport_streams = [%s]\n' "$$" "$2" "$port" "$1" "$3" "$4"; }
conf plant-host listen '"features"' '"commands"' >"$bench_work/br-a.toml"
conf daemon-host connect '"commands"' '"features"' >"$bench_work/br-b.toml"
"$BIN/handeye-bridge" --config "$bench_work/br-a.toml" --prefix "br-a-$$/" --iox-root "$A_ROOT" 2>"$bench_work/br-a.log" &
ba=$!; bench_pids+=("$ba")
"$BIN/handeye-bridge" --config "$bench_work/br-b.toml" --prefix "br-b-$$/" --iox-root "$B_ROOT" 2>"$bench_work/br-b.log" &
bb=$!; bench_pids+=("$bb")
"$PP" bridged "br-a-$$/" "$A_ROOT" "br-b-$$/" "$B_ROOT" "$N"
kill -TERM "$ba" "$bb"; wait "$ba" "$bb" 2>/dev/null || true

k=0
IFS=';' read -ra wakes <<<"$WAKES"
for wake in "${wakes[@]}"; do
    k=$((k + 1))
    prefix="tun$k-$$/"
    # `@` in a wake option stands for the service prefix (the --listener's service name).
    opts=${wake//@/$prefix}
    [ "$wake" = default ] && opts=""
    notify=0
    case "$opts" in *--listener*) notify=1 ;; esac
    echo "## iceoryx2 tunnel, wake: ${wake} (options: ${opts:-none}), $N round trips"
    port=$(free_port)
    pids=()
    for side in a b; do
        d="$bench_work/tun$k-$side"
        mkdir -p "$d/config" "$d/iox"
        printf '[global]\nroot-path = "%s/iox/"\n' "$d" >"$d/config/iceoryx2.toml"
        if [ $side = a ]; then ep="listen: { endpoints: [\"tcp/127.0.0.1:$port\"] }"; else ep="connect: { endpoints: [\"tcp/127.0.0.1:$port\"] }"; fi
        printf '{ mode: "peer", %s, scouting: { multicast: { enabled: false } } }\n' "$ep" >"$d/zenoh.json5"
        # shellcheck disable=SC2086
        (cd "$d" && exec "$TUNNEL_BIN" -z zenoh.json5 $opts) >"$d/tunnel.log" 2>&1 &
        pids+=("$!"); bench_pids+=("$!")
    done
    sleep 1
    for p in "${pids[@]}"; do kill -0 "$p" 2>/dev/null || { echo "tunnel $p exited:"; cat "$bench_work"/tun$k-*/tunnel.log; }; done
    PINGPONG_NOTIFY=$notify "$PP" bridged "$prefix" "$bench_work/tun$k-a/iox" "$prefix" "$bench_work/tun$k-b/iox" "$N" || echo "pub-sub ping-pong failed"
    if [ $notify = 1 ] && [[ "$opts" != *--poll* ]]; then
        # Woken only by the listener and the peer: a local event on another service wakes
        # nothing, so every event would wait for the 1 s time-out.
        echo '{"what":"events","skipped":"no poll: a local ping_event does not wake the tunnel"}'
    else
        "$PP" events "$prefix" "$bench_work/tun$k-a/iox" "$bench_work/tun$k-b/iox" "$N" || echo "event ping-pong failed"
    fi
    "$PP" rr "$prefix" "$bench_work/tun$k-a/iox" "$bench_work/tun$k-b/iox" || echo "request-response check failed"
    for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done
    echo "## tunnel logs (last lines)"
    tail -n 5 "$bench_work"/tun$k-*/tunnel.log
done
echo "## load after: $(cut -d' ' -f1-3 /proc/loadavg)"
