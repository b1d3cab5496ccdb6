#!/usr/bin/env python3
"""Where late wake-ups come from (bench/tail_latency.sh, TRACE=1): a tracefs reader.

    bench/tail_trace.py CPU THRESHOLD_US OUT.jsonl

Sets up a private tracefs instance (instances/handeye_tail) that records only CPU `CPU`, with
the events that make up one wake-up of a real-time thread sleeping in clock_nanosleep:

    hrtimer_start (function=hrtimer_wakeup, expires=E)   the thread arms its deadline E
    hrtimer_expire_entry (now=N)                         the timer interrupt runs: N - E is the
                                                         *timer delay* (interrupts off on the CPU,
                                                         or the virtual CPU not running)
    sched_switch (next_pid = the thread) at time S       it gets the CPU: S - N is the
                                                         *scheduling delay* (the task that was
                                                         running has to reach a preemption point)

and in between, every interrupt, IPI, TLB flush and softirq on that CPU (and switches to other
real-time tasks: switches to ordinary tasks are filtered out in the kernel to keep the volume
down). It follows every thread
with a real-time priority (the daemon's `servo` thread and cyclictest's measuring thread) and
writes one JSON line per wake-up whose total S - E exceeds THRESHOLD_US, with the two delays, the
task the timer interrupt found running and the task switched out, the events in between, and the
gap before the timer interrupt (time from the CPU's previous event of any kind to the entry of the
interrupt that ran the timer: a gap as long as the timer delay means the CPU recorded nothing at
all meanwhile, i.e. the virtual CPU was not running or had interrupts off; a short one, that
it ran and took other events). (Until 2026-12-17 21:30 the gap was measured to the timer's
expiry, so it was the short time from that interrupt's entry.) Every 10 s it also writes the number of wake-ups seen per thread (name/id), so that
the trace can be checked against the benchmark's own counts. Runs until SIGTERM or SIGINT and
removes the instance on exit. Needs root (tracefs). Timestamps are CLOCK_MONOTONIC (trace_clock
mono), the same clock as the hrtimers', in microseconds.
"""
import json
import os
import re
import signal
import sys
import time

TRACEFS = "/sys/kernel/tracing"
INST = os.path.join(TRACEFS, "instances", "handeye_tail")
# In-kernel filters keep the volume (and the reader's CPU time) down on a busy machine: only the
# sleep timers of tasks, and only switches to a real-time task.
FILTERS = {
    "timer/hrtimer_start": "function.function == hrtimer_wakeup",
    "timer/hrtimer_expire_entry": "function.function == hrtimer_wakeup",
    "sched/sched_switch": "next_prio < 100",
}
EVENTS = [
    "timer/hrtimer_start",
    "timer/hrtimer_expire_entry",
    "sched/sched_switch",
    "irq_vectors/local_timer_entry",
    "irq_vectors/call_function_entry",
    "irq_vectors/call_function_single_entry",
    "irq_vectors/reschedule_entry",
    "irq_vectors/irq_work_entry",
    "tlb/tlb_flush",
    "irq/irq_handler_entry",
    "irq/softirq_entry",
]
LINE = re.compile(r"^\s*(.*?)-(\d+)\s+\[(\d+)\]\s+\S+\s+(\d+)\.(\d+): (\w+): (.*)$")
KV = re.compile(r"(\w+)=(\S+)")
LOST = re.compile(r"LOST (\d+) EVENTS")


def write(path, value):
    with open(path, "w") as f:
        f.write(value)


def setup(cpu):
    os.makedirs(INST, exist_ok=True)
    write(os.path.join(INST, "tracing_on"), "0")
    write(os.path.join(INST, "trace_clock"), "mono")
    write(os.path.join(INST, "buffer_size_kb"), "8192")
    write(os.path.join(INST, "tracing_cpumask"), "%x" % (1 << cpu))
    for e in EVENTS:
        p = os.path.join(INST, "events", e, "enable")
        if os.path.exists(p):
            if e in FILTERS:
                write(os.path.join(INST, "events", e, "filter"), FILTERS[e])
            write(p, "1")
    write(os.path.join(INST, "trace"), "")
    write(os.path.join(INST, "tracing_on"), "1")


def teardown():
    try:
        write(os.path.join(INST, "tracing_on"), "0")
        for e in EVENTS:
            p = os.path.join(INST, "events", e, "enable")
            if os.path.exists(p):
                write(p, "0")
        os.rmdir(INST)
    except OSError:
        pass


def main():
    cpu, thresh_us, out_path = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
    thresh_ns = int(thresh_us * 1000)
    stop = []

    def on_signal(*_):
        stop.append(1)
        raise KeyboardInterrupt  # leaves a blocking readline

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    setup(cpu)
    out = open(out_path, "a", buffering=1)
    timers = {}  # hrtimer address -> (pid, expires ns)
    pending = {}  # pid -> dict for a wake-up between the timer interrupt and the switch-in
    seen = {}  # comm -> wake-ups seen
    last_ev = None  # (ts ns, event, comm) of the CPU's previous event
    last_gap = 0  # ns between the event before last_ev and last_ev
    lost_events = 0
    next_tick = time.monotonic() + 10
    pipe = open(os.path.join(INST, "trace_pipe"), "r", errors="replace")
    try:
        while not stop:
            line = pipe.readline()
            if not line:
                if stop:
                    break
                continue
            m = LINE.match(line)
            if not m:
                lost = LOST.search(line)
                if lost:
                    # The reader fell behind and the ring buffer overwrote events: any wake-up
                    # in progress is unknown now.
                    lost_events += int(lost.group(1))
                    timers.clear()
                    pending.clear()
                continue
            comm, pid, _, sec, usec, ev, rest = m.groups()
            ts = int(sec) * 1_000_000_000 + int(usec.ljust(6, "0")[:6]) * 1000
            pid = int(pid)
            if ev == "hrtimer_start":
                f = dict(KV.findall(rest))
                if f.get("function") == "hrtimer_wakeup":
                    timers[f["hrtimer"]] = (pid, int(f["expires"]))
            elif ev == "hrtimer_expire_entry":
                f = dict(KV.findall(rest))
                t = timers.pop(f.get("hrtimer"), None)
                if t is not None and f.get("function", "").startswith("hrtimer_wakeup"):
                    owner, expires = t
                    now = int(f["now"])
                    if now < expires or now - expires > 10_000_000_000:
                        continue  # not this timer's expiry: events were lost
                    pending[owner] = {
                        "expires": expires,
                        "now": now,
                        "ts_irq": ts,
                        "interrupted": comm,
                        # Time the CPU recorded nothing before the interrupt that ran the
                        # timer (from the entry of that interrupt when it is the event before).
                        "gap_before_us": None if last_ev is None else (
                            last_gap if last_ev[1] == "local_timer_entry" else ts - last_ev[0]) / 1000,
                        "event_before": None if last_ev is None else "%s/%s" % (last_ev[1], last_ev[2]),
                        "events": {},
                    }
            elif ev == "sched_switch":
                f = dict(KV.findall(rest.replace(" ==> ", " ")))
                nxt = int(f.get("next_pid", -1))
                p = pending.pop(nxt, None)
                if p is not None and int(f.get("next_prio", 120)) < 100:
                    name = f.get("next_comm", "?")
                    key = "%s/%d" % (name, nxt)
                    seen[key] = seen.get(key, 0) + 1
                    total = p["now"] - p["expires"] + (ts - p["ts_irq"])
                    if total > thresh_ns:
                        out.write(json.dumps({
                            "t_us": p["expires"] // 1000, "comm": name, "pid": nxt,
                            "total_us": total / 1000,
                            "timer_delay_us": (p["now"] - p["expires"]) / 1000,
                            "sched_delay_us": (ts - p["ts_irq"]) / 1000,
                            "interrupted": p["interrupted"],
                            "switched_out": "%s (%s)" % (f.get("prev_comm", "?"), f.get("prev_state", "?")),
                            "gap_before_us": p["gap_before_us"],
                            "event_before": p["event_before"],
                            "events": p["events"],
                        }) + "\n")
                else:
                    for q in pending.values():
                        q["events"]["rt_switch"] = q["events"].get("rt_switch", 0) + 1
            else:
                key = ev
                if ev == "irq_handler_entry" or ev == "softirq_entry":
                    f = dict(KV.findall(rest))
                    key = "%s:%s" % (ev, f.get("name", f.get("action", "?")).strip("[]"))
                elif ev == "tlb_flush":
                    key = "tlb_flush:" + rest.split("reason:")[-1].strip()
                for q in pending.values():
                    q["events"][key] = q["events"].get(key, 0) + 1
            last_gap = 0 if last_ev is None else ts - last_ev[0]
            last_ev = (ts, ev, comm)
            if time.monotonic() >= next_tick:
                next_tick += 10
                out.write(json.dumps({"t_us": ts // 1000, "seen": seen, "lost_events": lost_events}) + "\n")
                if len(timers) > 10000:
                    timers.clear()
    except KeyboardInterrupt:
        pass
    finally:
        overrun = None
        try:
            for l in open(os.path.join(INST, "per_cpu", "cpu%d" % cpu, "stats")):
                if l.startswith("overrun:"):
                    overrun = int(l.split()[1])
        except OSError:
            pass
        out.write(json.dumps({"t_us": None, "seen": seen, "lost_events": lost_events,
                              "overrun": overrun, "end": True}) + "\n")
        out.close()
        pipe.close()
        teardown()


if __name__ == "__main__":
    main()
