"""The arm and the command watchdog: the plant's own safety, whatever the daemon sends.

The arm is a 3-DOF purely translating manipulator driven by hand accelerations (the camera's
acceleration equals the hand's). Per physics step of length dt:

- with an acceleration to apply: clamp its norm to ``max_accel``, integrate the velocity, clamp
  the speed to ``max_speed``, then integrate the position with the new velocity (semi-implicit
  Euler);
- without one: brake. The speed drops by ``max_accel * dt`` along the current direction of
  motion and stops at exactly zero; the arm never coasts and never reverses;
- finally the position is kept inside the workspace box, and a velocity component pointing out
  through a face it touches is removed.

The watchdog (docs/ipc.md section 4.2) decides every step whether an acceleration is applied: only
from a command that is new (its ``seq`` differs from the one held), well formed (Track or Collect,
finite accel) and received no more than ``timeout`` ago by the plant's own clock.
"""

import math

from contract import CMD_COLLECT, CMD_REST, CMD_TRACK

#: The Rust plant's defaults (config/README.md, section [arm]).
DEFAULT_MAX_ACCEL = 3.0  # m/s^2, also the braking rate
DEFAULT_MAX_SPEED = 0.5  # m/s
DEFAULT_WORKSPACE = ((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))  # m, base frame
DEFAULT_COMMAND_TIMEOUT_NS = 50_000_000  # 50 ms

#: Below this speed (m/s) braking sets the velocity to exactly zero, so that rounding cannot
#: leave a crawl that needs one more step.
_STOPPED = 1e-12


def _norm(v):
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _limited(v, limit):
    n = _norm(v)
    if n > limit:
        k = limit / n
        return (v[0] * k, v[1] * k, v[2] * k)
    return v


class Arm:
    """Hand position ``pos`` and velocity ``vel`` (m, m/s, base frame) with the plant's limits."""

    def __init__(
        self,
        start=(0.0, 0.0, 0.0),
        max_accel=DEFAULT_MAX_ACCEL,
        max_speed=DEFAULT_MAX_SPEED,
        workspace=DEFAULT_WORKSPACE,
    ):
        self.pos = tuple(float(c) for c in start)
        self.vel = (0.0, 0.0, 0.0)
        self.max_accel = max_accel
        self.max_speed = max_speed
        self.lower, self.upper = workspace
        if not all(lo <= p <= hi for lo, p, hi in zip(self.lower, self.pos, self.upper)):
            raise ValueError("the start pose lies outside the workspace")

    def at_rest(self) -> bool:
        return self.vel == (0.0, 0.0, 0.0)

    def step(self, dt: float, accel) -> None:
        """Advances ``dt`` seconds with ``accel`` (m/s^2), or braking when ``accel`` is None."""
        v = self.vel
        if accel is not None and all(math.isfinite(a) for a in accel):
            a = _limited(accel, self.max_accel)
            v = _limited((v[0] + a[0] * dt, v[1] + a[1] * dt, v[2] + a[2] * dt), self.max_speed)
        else:
            speed = _norm(v)
            remaining = speed - self.max_accel * dt
            if remaining <= _STOPPED:
                v = (0.0, 0.0, 0.0)
            else:
                k = remaining / speed
                v = (v[0] * k, v[1] * k, v[2] * k)
        p = [self.pos[i] + v[i] * dt for i in range(3)]
        v = list(v)
        for i in range(3):
            if p[i] <= self.lower[i]:
                p[i] = self.lower[i]
                v[i] = max(v[i], 0.0)
            elif p[i] >= self.upper[i]:
                p[i] = self.upper[i]
                v[i] = min(v[i], 0.0)
        self.pos = tuple(p)
        self.vel = tuple(0.0 if c == 0.0 else c for c in v)  # no -0.0


class Watchdog:
    """Holds the newest command and decides, each step, whether its acceleration applies."""

    def __init__(self, timeout_ns: int = DEFAULT_COMMAND_TIMEOUT_NS):
        self.timeout_ns = timeout_ns
        self._seq = None  # seq of the command held (None: nothing received yet)
        self._accel = None  # its acceleration, or None when it means rest
        self._received_ns = 0
        self.last_applied_seq = 0
        self.malformed = 0

    def receive(self, seq: int, mode: int, accel, now_ns: int) -> None:
        """Takes in the newest command received, at ``now_ns`` on the plant's clock. The held
        ``seq`` repeated is ignored (a resent command cannot keep itself fresh); any other
        ``seq``, a lower one too (a restarted daemon), replaces the held command."""
        if seq == self._seq:
            return
        self._seq = seq
        self._received_ns = now_ns
        if mode in (CMD_TRACK, CMD_COLLECT) and all(math.isfinite(a) for a in accel):
            self._accel = tuple(accel)
        else:
            # Rest (its accel is ignored), an unknown mode or a non-finite accel: brake.
            self._accel = None
            if mode != CMD_REST:
                self.malformed += 1

    def decide(self, now_ns: int):
        """The acceleration to apply at ``now_ns``, or None to brake."""
        if self._accel is None or now_ns - self._received_ns > self.timeout_ns:
            return None
        self.last_applied_seq = self._seq
        return self._accel


def _self_test():
    """python3 arm.py"""
    dt = 1e-3
    a = Arm()
    a.step(dt, (30.0, 40.0, 0.0))  # clamped to |a| = 3: (1.8, 2.4, 0)
    assert abs(a.vel[0] - 1.8e-3) < 1e-15 and abs(a.pos[0] - 1.8e-6) < 1e-18
    for _ in range(2000):
        a.step(dt, (3.0, 3.0, 3.0))
        assert _norm(a.vel) <= 0.5 + 1e-12
    a = Arm()
    a.vel = (0.3, -0.2, 0.1)
    steps = 0
    while not a.at_rest():
        before = a.vel
        a.step(dt, None)
        steps += 1
        assert all(n * b >= 0.0 and abs(n) <= abs(b) for n, b in zip(a.vel, before)), "reversed"
    assert steps == math.ceil(_norm((0.3, -0.2, 0.1)) / (3.0 * dt) - 1e-9), steps
    a = Arm()
    a.pos, a.vel, a.max_speed = (0.9995, 0.0, -0.9995), (0.5, 0.1, -0.6), 1.0
    a.step(dt, (0.0, 0.0, 0.0))
    assert a.pos[0] == 1.0 and a.vel[0] == 0.0 and a.pos[2] == -1.0 and a.vel[2] == 0.0
    assert abs(a.vel[1] - 0.1) < 1e-12
    ms = 1_000_000
    w = Watchdog(50 * ms)
    assert w.decide(0) is None
    w.receive(1, CMD_TRACK, (1.0, 0.0, 0.0), 10 * ms)
    assert w.decide(60 * ms) == (1.0, 0.0, 0.0), "applied up to and including the timeout"
    assert w.decide(60 * ms + 1) is None, "stale"
    w.receive(1, CMD_TRACK, (1.0, 0.0, 0.0), 70 * ms)
    assert w.decide(70 * ms) is None, "a resent seq does not refresh"
    w.receive(2, 0, (5.0, 0.0, 0.0), 71 * ms)
    assert w.decide(71 * ms) is None, "rest"
    w.receive(3, 9, (1.0, 0.0, 0.0), 72 * ms)
    assert w.decide(72 * ms) is None, "unknown mode"
    w.receive(4, CMD_COLLECT, (float("nan"), 0.0, 0.0), 73 * ms)
    assert w.decide(73 * ms) is None and w.malformed == 2
    w.receive(1, CMD_COLLECT, (0.5, 0.0, 0.0), 80 * ms)
    assert w.decide(80 * ms) == (0.5, 0.0, 0.0), "a restarted daemon is obeyed"
    assert w.last_applied_seq == 1
    print("arm: ok")


if __name__ == "__main__":
    _self_test()
