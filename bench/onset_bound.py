#!/usr/bin/env python3
"""onset_bound.py [V0 AMAX]: a lower bound on the tracking error that a delayed camera forces at
the onset of Fig. 5(b)'s motion (docs/results.md, "Real cameras").

At t = 5 s the object's velocity steps from 0 to V0: Fig. 5(b)'s amplitudes (0.08, 0.06, 0.04) m
at 0.1 Hz give 2*pi*0.1*|(0.08, 0.06, 0.04)| = 0.0676 m/s (session 15; before, the x axis's
0.0503 m/s alone was taken, which understated the bound by 1.7-1.9x: the error is the 3-D
norm, and the hand's acceleration limit is on the norm too, so the time-optimal return runs
along the velocity's direction with the whole 2 m/s^2). The feature error per metre of relative
position is about 1 here (the ideal camera's trace: the feature's speed just after the onset
is 0.0677 /s).
No causal controller can react before a frame showing the motion arrives, `delay` seconds later;
until then the relative error e grows at V0. From then on, the best any controller can do with
the acceleration limit AMAX (2 m/s^2) is the time-optimal (bang-bang) return of the double
integrator e'' = -a, |a| <= AMAX, to e = e' = 0. This integrates the onset's int e^2 dt for
several delays and prints the RMS over the scenario's 25 s metric window and its ratio to the
ideal camera's (1 ms cycle + half a 100 Hz frame interval ~ 6 ms). Units: metres at the object;
the feature error is this over the depth (about 1 m in the scenarios).
"""
import math
import sys

V0 = float(sys.argv[1]) if len(sys.argv) > 1 else math.hypot(0.08, 0.06, 0.04) * 2 * math.pi * 0.1
AMAX = float(sys.argv[2]) if len(sys.argv) > 2 else 2.0
WINDOW_S = 25.0
DT = 1e-5


def onset_integral(delay):
    e, r, t, acc = 0.0, V0, 0.0, 0.0
    while t < delay:
        e += r * DT
        acc += e * e * DT
        t += DT
    t_end = t + 5.0
    while t < t_end:
        # Switching curve of the time-optimal controller: decelerate e' while e + e'|e'|/2a > 0.
        a = AMAX if e + r * abs(r) / (2 * AMAX) > 0 else -AMAX
        r -= a * DT
        e += r * DT
        acc += e * e * DT
        t += DT
        if abs(e) < 1e-7 and abs(r) < 1e-4:
            break
    return acc


ideal = onset_integral(0.006)
print(f"V0 {V0:.4f} m/s, AMAX {AMAX} m/s^2, RMS over {WINDOW_S} s")
print(f"{'delay [ms]':>10} {'RMS [m]':>10} {'x ideal':>8}")
for delay_ms, what in [
    (6, "ideal camera: 1 ms cycle + 5 ms (half of 100 Hz)"),
    (56, "30 Hz, 40 ms: 40 + 16.7 (half a frame) ms"),
    (40, "30 Hz, 40 ms, best phase: a frame captured at the onset"),
    (73, "30 Hz, 40 ms, worst phase: 40 + 33.3 ms"),
    (74, "5b-30hz-40ms as committed: first moving frame captured at 5.034 s, seen 40 ms later"),
    (108, "60 Hz, 100 ms: 100 + 8.3 ms"),
    (133, "15 Hz, 100 ms: 100 + 33.3 ms"),
]:
    i = onset_integral(delay_ms * 1e-3)
    print(f"{delay_ms:>10} {math.sqrt(i / WINDOW_S):>10.3e} {math.sqrt(i / ideal):>8.2f}  {what}")
