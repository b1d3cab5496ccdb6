#!/usr/bin/env python3
"""Summary of a bench/tail_latency.sh run (issue 14); also its cyclictest histogram reader.

    bench/tail_summary.py OUT [HDR_STATS] [INTERVAL_US]
        The table of a run (also of one still going): per condition and arm the blocks, the
        wake-ups, the median over blocks and the pooled value (all blocks' histograms added) of
        p99, p99.9, p99.99 and max, the late wake-ups (> one period), the ratios daemon /
        cyclictest, the load average and the servo CPU's interrupts per block; and, when
        OUT/trace.jsonl exists, what the trace says about the wake-ups beyond its threshold.
        HDR_STATS is the path of the hdr_stats example (default target/release/examples/hdr_stats).

    bench/tail_summary.py --cyclictest CT.txt OUT.json INTERVAL_US
        Reads the output of `cyclictest -h` (1 us buckets; each taken at its upper edge, the
        convention of HdrHistogram's percentiles), keeps its non-empty buckets in OUT.json and
        prints the same JSON statistics as hdr_stats.
"""
import json
import math
import os
import re
import statistics
import subprocess
import sys


def parse_cyclictest(path):
    buckets, total, overflows, mx = {}, 0, 0, 0
    for line in open(path):
        m = re.match(r"^(\d{6,}) (\d+)\s*$", line)
        if m:
            if int(m.group(2)):
                buckets[int(m.group(1))] = int(m.group(2))
        elif line.startswith("# Total:"):
            total = int(line.split()[2])
        elif line.startswith("# Histogram Overflows:"):
            overflows = int(line.split()[3])
        elif line.startswith("# Max Latencies:"):
            mx = int(line.split()[3])
    return {"buckets_us": {str(k): v for k, v in sorted(buckets.items())}, "total": total,
            "overflows": overflows, "max_us": mx}


def ct_stats(h, interval_us):
    """Statistics of a cyclictest histogram (dict as parse_cyclictest returns), in ns."""
    buckets = {int(k): v for k, v in h["buckets_us"].items()}
    total, overflows, mx = h["total"], h["overflows"], h["max_us"]

    def q(p):
        need, acc = max(1, math.ceil(p * total)), 0
        for k in sorted(buckets):
            acc += buckets[k]
            if acc >= need:
                return (k + 1) * 1000
        return mx * 1000  # in the overflow: at most the maximum

    late = sum(c for k, c in buckets.items() if k >= interval_us) + overflows
    skipped = sum(c * ((k + 1) // interval_us) for k, c in buckets.items() if k >= interval_us)
    skipped += overflows * (mx // interval_us)
    return {"count": total, "p50": q(0.5), "p99": q(0.99), "p99_9": q(0.999),
            "p99_99": q(0.9999), "max": mx * 1000, "above_period": late,
            "periods_skipped": skipped, "overflows": overflows}


def pooled_cyclictest(files, interval_us):
    acc = {"buckets_us": {}, "total": 0, "overflows": 0, "max_us": 0}
    for f in files:
        h = json.load(open(f))
        for k, v in h["buckets_us"].items():
            acc["buckets_us"][k] = acc["buckets_us"].get(k, 0) + v
        acc["total"] += h["total"]
        acc["overflows"] += h["overflows"]
        acc["max_us"] = max(acc["max_us"], h["max_us"])
    return ct_stats(acc, interval_us)


def pooled_daemon(files, hdr_stats, interval_us):
    out = subprocess.run([hdr_stats, *files, "--tag", "wakeup", "--period-ns",
                          str(interval_us * 1000)], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def norm(comm):
    """Task name without per-instance digits ('opt cgu.15' -> 'opt cgu', 'kworker/1:0' ->
    'kworker')."""
    comm = comm.split(" (")[0]
    comm = re.sub(r"[/:.]?\d+(:\d+)?H?$", "", comm)
    return re.sub(r"\s*cgu.*$", " cgu", comm).split("/")[0]


def summary(out_dir, hdr_stats, interval_us):
    rows = [json.loads(l) for l in open(os.path.join(out_dir, "blocks.jsonl"))]
    machine = os.path.join(out_dir, "machine.txt")
    if os.path.exists(machine):
        print(open(machine).read().rstrip())
    conds = list(dict.fromkeys(r["cond"] for r in rows))
    arms = list(dict.fromkeys(r["arm"] for r in rows))
    keys = ["p99", "p99_9", "p99_99", "max"]
    pooled = {}
    print("--- wake-up latency, us: median over blocks | pooled over all blocks ---")
    print("%-7s %-10s %6s %8s " % ("cond", "arm", "blocks", "wake-ups")
          + " ".join("%15s" % k for k in keys) + " %11s" % "late")
    for cond in conds:
        for arm in arms:
            rs = [r for r in rows if r["cond"] == cond and r["arm"] == arm]
            if not rs:
                continue
            if arm == "cyclictest":
                files = [os.path.join(out_dir, "ct", "%s-%s-%d.json" % (cond, arm, r["block"])) for r in rs]
                p = pooled_cyclictest(files, interval_us)
            else:
                files = [os.path.join(out_dir, "hdr", "%s-%s-%d.hdr" % (cond, arm, r["block"])) for r in rs]
                p = pooled_daemon(files, hdr_stats, interval_us)
            med = {k: statistics.median(r[k] for r in rs) for k in keys + ["late"]}
            pooled[(cond, arm)] = (med, p)
            print("%-7s %-10s %6d %8d " % (cond, arm, len(rs), p["count"])
                  + " ".join("%6.0f | %6.0f" % (med[k] / 1e3, p[k] / 1e3) for k in keys)
                  + " %4g | %4d" % (med["late"], p["above_period"]))
    print("--- spread over blocks: min-max of each block's value (us; late: count) ---")
    for cond in conds:
        for arm in arms:
            rs = [r for r in rows if r["cond"] == cond and r["arm"] == arm]
            if rs:
                print("%-7s %-10s " % (cond, arm) + "  ".join(
                    "%s %.0f-%.0f" % (k, min(r[k] for r in rs) / (1 if k == "late" else 1e3),
                                      max(r[k] for r in rs) / (1 if k == "late" else 1e3))
                    for k in keys + ["late"]))
    base = "cyclictest"
    print("--- ratios arm / cyclictest: median over blocks | pooled ---")
    for cond in conds:
        if (cond, base) not in pooled:
            continue
        mb, pb = pooled[(cond, base)]
        for arm in arms:
            if arm == base or (cond, arm) not in pooled:
                continue
            ma, pa = pooled[(cond, arm)]
            late_ratio = pa["above_period"] / pa["count"] / max(pb["above_period"] / pb["count"], 1e-12)
            print("%-7s %-10s " % (cond, arm)
                  + " ".join("%s %5.2f | %5.2f" % (k, ma[k] / mb[k], pa[k] / pb[k]) for k in keys)
                  + "; late per wake-up %.2f" % late_ratio)
    print("--- per block: load average (1 min, start..end: median, min-max); servo-CPU interrupts"
          " per s (TLB shootdowns, function calls, reschedules), steal ticks; median over blocks ---")
    for cond in conds:
        for arm in arms:
            rs = [r for r in rows if r["cond"] == cond and r["arm"] == arm]
            if not rs:
                continue
            loads = [r["load1_start"] for r in rs] + [r["load1_end"] for r in rs]
            dur = lambda r: max(1e-6, (r["t_end_us"] - r["t_start_us"]) / 1e6)
            per_s = lambda k: statistics.median(r[k] / dur(r) for r in rs)
            print("%-7s %-10s load %.2f (%.2f-%.2f); TLB %.1f/s CAL %.1f/s RES %.1f/s; steal %g" % (
                cond, arm, statistics.median(loads), min(loads), max(loads), per_s("tlb"),
                per_s("cal"), per_s("res"), statistics.median(r["steal_ticks"] for r in rs)))
    trace = os.path.join(out_dir, "trace.jsonl")
    if os.path.exists(trace):
        trace_summary(trace, rows, conds, arms, interval_us)


def trace_summary(path, rows, conds, arms, interval_us):
    recs, seen = [], None
    for line in open(path):
        try:
            d = json.loads(line)
        except ValueError:
            continue  # a line being written
        if "seen" in d:
            seen = d["seen"]
        else:
            recs.append(d)
    print("--- trace of CPU wake-ups (bench/tail_trace.py); per condition and arm: traced wake-ups"
          " beyond the threshold and beyond one period, which delay dominates, what held the CPU ---")
    if seen is not None:
        print("wake-ups seen by the tracer per thread name: %s" % seen)
    for cond in conds:
        for arm in arms:
            rs = [r for r in rows if r["cond"] == cond and r["arm"] == arm]
            if not rs:
                continue
            # The measured thread by its id (other engineers' daemons also have `servo` threads);
            # a block without one (cyclictest -h prints no thread id) by its name.
            def mine(t, r):
                if r.get("tid"):
                    return r["tid"] == t["pid"]
                return t["comm"] == ("servo" if arm == "daemon" else arm)
            sel = [t for t in recs if any(mine(t, r) and r["t_start_us"] <= t["t_us"] <= r["t_end_us"]
                                          for r in rs)]
            late = [t for t in sel if t["total_us"] > interval_us]
            for label, group in (("beyond threshold", sel), ("late (> 1 period)", late)):
                if not group:
                    print("%-7s %-10s %s: 0" % (cond, arm, label))
                    continue
                timer = sum(1 for t in group if t["timer_delay_us"] >= t["sched_delay_us"])
                silent = sum(1 for t in group if (t["gap_before_us"] or 0) > 4000)
                with_tlb = sum(1 for t in group if any(k.startswith("tlb_flush") for k in t["events"]))
                with_cal = sum(1 for t in group if any(k.startswith("call_function") for k in t["events"]))
                held = {}
                for t in group:
                    name = norm(t["switched_out"] if t["sched_delay_us"] > t["timer_delay_us"] else t["interrupted"])
                    held[name] = held.get(name, 0) + 1
                top = ", ".join("%s %d" % kv for kv in sorted(held.items(), key=lambda kv: -kv[1])[:6])
                print("%-7s %-10s %s: %d; timer delay dominant %d, scheduling delay dominant %d;"
                      " CPU silent > 4 ms before the timer interrupt %d; with TLB flush %d, with"
                      " function-call IPI %d; median timer / scheduling delay %.0f / %.0f us;"
                      " held by: %s" % (
                          cond, arm, label, len(group), timer, len(group) - timer, silent, with_tlb,
                          with_cal, statistics.median(t["timer_delay_us"] for t in group),
                          statistics.median(t["sched_delay_us"] for t in group), top))


def main():
    if sys.argv[1] == "--cyclictest":
        ct_txt, out_json, interval_us = sys.argv[2], sys.argv[3], int(sys.argv[4])
        h = parse_cyclictest(ct_txt)
        json.dump(h, open(out_json, "w"))
        print(json.dumps(ct_stats(h, interval_us)))
        return
    out_dir = sys.argv[1]
    hdr_stats = sys.argv[2] if len(sys.argv) > 2 else "target/release/examples/hdr_stats"
    interval_us = int(sys.argv[3]) if len(sys.argv) > 3 else 1000
    summary(out_dir, hdr_stats, interval_us)


if __name__ == "__main__":
    main()
