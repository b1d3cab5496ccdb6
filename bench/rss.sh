#!/usr/bin/env bash
# Resident memory of handeyed (issue 4 goal: <= 20 MiB with memory locked), with a breakdown of
# its largest mappings from /proc/PID/smaps. Starts handeyed and sim-plant on a private prefix
# and iceoryx2 root, sets a target, asks for one summary report and one interval log (so the
# reporting paths have run), waits SETTLE seconds and reads VmRSS.
#
#   bench/rss.sh [--unlocked] [--settle S]
#
# --unlocked runs with rt.lock_memory = false: the RSS of each thread stack is then the part
# that was actually touched (the stack high-water mark), which is how the stack sizes in
# daemon/src/rt.rs were chosen. RSS_CONFIG (TOML lines) is added to the daemon's config, e.g.
# RSS_CONFIG=$'[rt]\nretain_heap = false' (with --unlocked, give [rt] keys as lines only). Binaries come from $TARGET_DIR/release (default: target;
# built with cargo unless NO_BUILD=1). Needs root or CAP_IPC_LOCK for the locked figure.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
BENCH_MACHINE_ONLY=1 . bench/lib.sh
bench_machine
TARGET_DIR=${TARGET_DIR:-target}
settle=3
unlocked=0
while [ $# -gt 0 ]; do
    case "$1" in
    --unlocked) unlocked=1; shift ;;
    --settle) settle="$2"; shift 2 ;;
    *) echo "usage: $0 [--unlocked] [--settle S]" >&2; exit 2 ;;
    esac
done
[ -n "${NO_BUILD:-}" ] || CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release --quiet -p handeyed -p sim-plant -p handeyectl
bin="$TARGET_DIR/release"
work="$(mktemp -d /tmp/handeye-rss.XXXXXX)"
prefix="rss-$$/"
root="$work/iox"
mkdir -p "$root"
if [ "$unlocked" = 1 ]; then printf '[rt]\nlock_memory = false\n' >"$work/handeyed.toml"; else : >"$work/handeyed.toml"; fi
[ -z "${RSS_CONFIG:-}" ] || printf '%s\n' "$RSS_CONFIG" >>"$work/handeyed.toml"
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
    rm -rf "$work"
}
trap cleanup EXIT
"$bin/handeyed" --config "$work/handeyed.toml" --prefix "$prefix" --iox-root "$root" 2>"$work/handeyed.log" &
daemon=$!
pids+=($daemon)
"$bin/sim-plant" --prefix "$prefix" --iox-root "$root" 2>"$work/sim-plant.log" &
pids+=($!)
ctl() { timeout 20 "$bin/handeyectl" --prefix "$prefix" --iox-root "$root" "$@"; }
for _ in $(seq 1 100); do ctl status >/dev/null 2>&1 && break; sleep 0.2; done
ctl target 0 0 0.1 >/dev/null
sleep 2
ctl report >/dev/null
ctl report --hdr-log "$work/lat.hdr" >/dev/null
sleep "$settle"
grep -m1 'servo thread' "$work/handeyed.log" || true
grep -E '^(VmRSS|VmLck|RssAnon|RssFile|RssShmem|Threads):' "/proc/$daemon/status"
python3 - "$daemon" <<'EOF'
import re, sys
pid = sys.argv[1]
rows, cur = [], None
for line in open(f"/proc/{pid}/smaps"):
    m = re.match(r'^([0-9a-f]+)-([0-9a-f]+) \S+ \S+ \S+ \S+\s*(.*)$', line)
    if m:
        cur = [int(m.group(2), 16) - int(m.group(1), 16), m.group(3) or '[anon]', 0]
        rows.append(cur)
    elif line.startswith('Rss:'):
        cur[2] = int(line.split()[1])
print("largest mappings (KiB resident / KiB mapped):")
for size, name, rss in sorted(rows, key=lambda r: -r[2])[:14]:
    print(f"  {rss:7d} / {size // 1024:7d}  {name[-70:]}")
EOF
rss=$(awk '/^VmRSS:/ { print $2 }' "/proc/$daemon/status")
echo "daemon VmRSS ${rss} KiB = $(python3 -c "print(f'{$rss/1024:.2f}')") MiB (goal <= 20 MiB = 20480 KiB)"
