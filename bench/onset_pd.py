#!/usr/bin/env python3
"""onset_pd.py [V0 AMAX DELAY_MS]: the onset of Fig. 5(b)'s motion under a one-axis model of the
loop (docs/method.md section 3, "Session 15: what the onset of Fig. 5(b) is").

At t = 0 the object's velocity steps from 0 to V0 (0.0676 m/s, the norm of Fig. 5(b)'s three
axes; `bench/onset_bound.py`). The hand, DELAY_MS behind the object (6 ms: the ideal camera's
1 ms cycle and half a 100 Hz frame interval), is driven by a PD law at the loop's natural
frequency wn = 10*alpha with damping 1 (the PI law of eq. (6) at the paper's gains, sped up by
alpha), saturated at AMAX (2 m/s^2). Prints the RMS of the error over the scenarios' 25 s metric
window for several alpha, to compare with the measured 1.10e-4 of 5b at the default alpha of
about 1.6, and the time-optimal bound of `bench/onset_bound.py`.
"""
import math
import sys

V0 = float(sys.argv[1]) if len(sys.argv) > 1 else math.hypot(0.08, 0.06, 0.04) * 2 * math.pi * 0.1
AMAX = float(sys.argv[2]) if len(sys.argv) > 2 else 2.0
DELAY = (float(sys.argv[3]) if len(sys.argv) > 3 else 6.0) * 1e-3
WINDOW_S = 25.0
DT = 1e-4


def onset_rms(wn, zeta=1.0, t_end=3.0):
    e, de, t, acc = 0.0, V0, 0.0, 0.0  # e = object - hand, de its rate
    n = int(round(DELAY / DT))
    seen = [(0.0, 0.0)] * n
    while t < t_end:
        seen.append((e, de))
        eo, deo = seen.pop(0)
        a = max(-AMAX, min(AMAX, wn * wn * eo + 2 * zeta * wn * deo))
        de -= a * DT
        e += de * DT
        acc += e * e * DT
        t += DT
    return math.sqrt(acc / WINDOW_S)


print(f"V0 {V0:.4f} m/s, AMAX {AMAX} m/s^2, delay {DELAY * 1e3:.0f} ms, RMS over {WINDOW_S} s")
for alpha in [1.0, 1.6, 1.7, 1.8, 1.9, 2.0]:
    print(f"alpha {alpha:.1f} (wn {10 * alpha:.0f} rad/s): RMS {onset_rms(10 * alpha):.3e}")
