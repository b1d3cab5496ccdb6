#!/usr/bin/env bash
# Which of handeyed's threads make the kernel interrupt the servo CPU with TLB shootdowns, with
# and without `rt.retain_heap` (issue 14), while a client polls it.
#
#   bench/tlb_sources.sh
#
# Runs the daemon as deployed (servo thread SCHED_FIFO 80 on CPU $CPU, the other threads off
# it; sim-plant on $HOUSE_CPU tracking a moving object) and, for $DURATION s, a client that asks
# for `status` and `report --json` POLL_HZ times a second, each a new handeyectl process as a
# shell loop or a dashboard polling with the CLI would do (POLL_HZ=0: no client). Meanwhile a
# tracefs instance records, system-wide, the memory-unmapping system calls (munmap, madvise,
# brk, mremap) and every IPI sent to CPU $CPU with its sender. It prints per daemon thread:
# the calls, and the IPIs it sent to the servo CPU through on_each_cpu_cond_mask (the path of a
# TLB shootdown: flush_tlb_mm_range -> flush_tlb_multi), and the servo CPU's TLB and CAL lines
# of /proc/interrupts over the window (all senders, everyone's work included). The two settings
# alternate, REPEATS times each (rt.retain_heap = false, then true, then false, ...).
#
# Environment (defaults): REPEATS (2), DURATION (20), POLL_HZ (5), CPU (1), HOUSE_CPU (0),
# TARGET_DIR (target), NO_BUILD. Needs root (tracefs, SCHED_FIFO).
set -euo pipefail
cd "$(dirname "$0")/.."
REPEATS=${REPEATS:-2}
DURATION=${DURATION:-20}
POLL_HZ=${POLL_HZ:-5}
CPU=${CPU:-1}
HOUSE_CPU=${HOUSE_CPU:-0}
# shellcheck source=bench/lib.sh
. bench/lib.sh
bench_machine
bench_need taskset python3
bench_build
TI=/sys/kernel/tracing/instances/handeye_tlb
EV="syscalls/sys_enter_munmap syscalls/sys_enter_madvise syscalls/sys_enter_brk syscalls/sys_enter_mremap ipi/ipi_send_cpu ipi/ipi_send_cpumask"
tr_off() {
    [ -d "$TI" ] || return 0
    echo 0 >"$TI/tracing_on"
    for e in $EV; do echo 0 >"$TI/events/$e/enable"; done
    rmdir "$TI" 2>/dev/null || true
}
trap 'tr_off; bench_cleanup' EXIT
irq() { awk -v k="$1:" -v c=$((CPU + 2)) '$1 == k {print $c}' /proc/interrupts; }
printf '[object]\nmotion = "sinusoidal"\namplitude = [0.03, 0.02, 0.01]\nfrequency_hz = 0.2\n' >"$bench_work/plant.toml"
pause=$(python3 -c "print(1 / max($POLL_HZ, 1e-9))")
echo "tlb_sources.sh: ${REPEATS} x ${DURATION} s per setting, client polling ${POLL_HZ} Hz, servo CPU ${CPU}"
for r in $(seq 1 "$REPEATS"); do
    for retain in false true; do
        printf '[rt]\npriority = 80\ncpu = %s\nretain_heap = %s\n' "$CPU" "$retain" >"$bench_work/d.toml"
        bench_start "$bench_work/d.toml" "$bench_work/plant.toml" "$HOUSE_CPU"
        bench_ctl target 0 0 0.1 >/dev/null
        sleep 2
        mkdir -p "$TI"
        echo 0 >"$TI/tracing_on"
        echo 16384 >"$TI/buffer_size_kb"
        echo >"$TI/trace"
        for e in $EV; do echo 1 >"$TI/events/$e/enable"; done
        t0=$(irq TLB); c0=$(irq CAL)
        echo 1 >"$TI/tracing_on"
        end=$((SECONDS + DURATION))
        if [ "$POLL_HZ" = 0 ]; then sleep "$DURATION"; else
            while [ $SECONDS -lt $end ]; do
                bench_ctl status >/dev/null
                bench_ctl report --json >/dev/null
                sleep "$pause"
            done
        fi
        echo 0 >"$TI/tracing_on"
        t1=$(irq TLB); c1=$(irq CAL)
        cat "$TI/trace" >"$run_dir/trace.txt"
        tr_off
        tids=$(for t in /proc/"$daemon_pid"/task/*; do echo "$(basename "$t")=$(cat "$t/comm")"; done | tr '\n' ' ')
        heap=$(grep -c 'heap retained' "$run_dir/handeyed.log" || true)
        bench_stop
        python3 - "$run_dir/trace.txt" "$CPU" "$retain" "$r" "$((t1 - t0))" "$((c1 - c0))" "$heap" "$tids" <<'EOF'
import re, sys
path, cpu, retain, rep, tlb, cal, heap, tids = sys.argv[1:9]
names = dict(t.split("=", 1) for t in tids.split())
calls, ipis = {}, {}
for line in open(path):
    m = re.match(r"^\s*(.*?)-(\d+)\s+\[\d+\]\s+\S+\s+[\d.]+: (\w+)[:(](.*)$", line)
    if not m or m.group(2) not in names:
        continue
    who = names[m.group(2)]
    ev, rest = m.group(3), m.group(4)
    if ev.startswith("sys_"):
        calls.setdefault(who, {}).setdefault(ev[4:], 0)
        calls[who][ev[4:]] += 1
    elif "on_each_cpu_cond_mask" in rest and (
            (ev == "ipi_send_cpu" and re.search(r"cpu=%s\b" % cpu, rest))
            or (ev == "ipi_send_cpumask" and re.search(r"cpumask=\S*\b%s\b" % cpu, rest))):
        ipis[who] = ipis.get(who, 0) + 1
print("retain_heap=%-5s #%s (heap retained: %s): servo CPU over the window: TLB %s, CAL %s" % (
    retain, rep, "yes" if heap != "0" else "no", tlb, cal))
for who in sorted(set(calls) | set(ipis)):
    c = ", ".join("%s %d" % kv for kv in sorted(calls.get(who, {}).items()))
    print("  %-10s calls: %-40s TLB-path IPIs to CPU %s: %d" % (who, c or "-", cpu, ipis.get(who, 0)))
if not calls and not ipis:
    print("  no unmapping call and no IPI to CPU %s from the daemon's threads" % cpu)
EOF
    done
done
