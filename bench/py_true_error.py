#!/usr/bin/env python3
"""An observer of the Python plant's ground truth: the true feature error of a run, in real time.

Subscribes to ``<prefix>ground_truth`` (one sample a camera frame), projects each state with the
Python plant's own geometry (``examples/python-plant/geometry.py``, the mount given here, which
must be the plant's) and measures the distance of the feature from the target, normalised
units. Prints one JSON object: RMS and max over the whole window, RMS after the object starts
moving, the final mean, the frames with the object out of view, and the time the error first
fell below 2 % of its first value. For `bench/python_plant_unseen_mount.sh` (issue 13).
"""

import argparse
import ctypes
import json
import math
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "examples", "python-plant"))

import contract  # noqa: E402
import geometry  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--prefix", required=True)
    p.add_argument("--iox-root", default="")
    p.add_argument("--roll", type=float, required=True)
    p.add_argument("--pitch", type=float, required=True)
    p.add_argument("--yaw", type=float, required=True)
    p.add_argument("--target", nargs=3, type=float, default=[0.0, 0.0, 0.1])
    p.add_argument("--duration", type=float, required=True, help="seconds to observe")
    p.add_argument("--final-window", type=float, default=3.0, help="seconds at the end for the final mean")
    a = p.parse_args()

    cam = geometry.Camera(roll_deg=a.roll, pitch_deg=a.pitch, yaw_deg=a.yaw)
    node = contract.create_node(contract.iceoryx2_config(a.iox_root), "py_true_error")
    sub = contract.subscriber(contract.open_stream(node, a.prefix, contract.GROUND_TRUTH, contract.GroundTruth))
    g = contract.GroundTruth()
    size = ctypes.sizeof(g)
    rows = []  # (time_ns, error or None, object moved)
    first_obj = None
    end = time.monotonic() + a.duration
    while time.monotonic() < end:
        got = False
        while True:
            s = sub.receive()
            if s is None:
                break
            ctypes.memmove(ctypes.byref(g), s.payload_ptr, size)
            s.delete()
            got = True
            hand = tuple(g.hand_pos)
            obj = tuple(g.object_pos)
            if first_obj is None:
                first_obj = obj
            moved = max(abs(obj[i] - first_obj[i]) for i in range(3)) > 1e-9
            valid, f = cam.measure(hand, obj)
            err = math.dist(f, a.target) if valid else None
            rows.append((g.time_ns, err, moved))
        if not got:
            time.sleep(0.002)
    if len(rows) < 10:
        print(json.dumps({"error": f"only {len(rows)} ground-truth samples"}))
        return 1
    t0 = rows[0][0]
    errs = [e for _, e, _ in rows if e is not None]
    moving = [e for _, e, m in rows if m and e is not None]
    t_end = rows[-1][0]
    final = [e for t, e, _ in rows if e is not None and t >= t_end - a.final_window * 1e9]
    e0 = next(e for _, e, _ in rows if e is not None)
    settle = None
    for t, e, _ in rows:
        if e is not None and e < 0.02 * e0:
            settle = (t - t0) * 1e-9
            break
    rms = lambda v: math.sqrt(sum(x * x for x in v) / len(v)) if v else None  # noqa: E731
    out = {
        "frames": len(rows),
        "span_s": round((t_end - t0) * 1e-9, 3),
        "out_of_view": sum(1 for _, e, _ in rows if e is None),
        "initial_error": e0,
        "rms": rms(errs),
        "max": max(errs) if errs else None,
        "rms_moving": rms(moving),
        "moving_frames": len(moving),
        "final_mean": (sum(final) / len(final)) if final else None,
        "below_2pct_s": settle,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
