#!/usr/bin/env python3
"""python-plant: a simulated eye-in-hand plant for handeyed, written against docs/ipc.md alone.

It shares no code with the Rust ``sim-plant``: a translating arm with its own limits and command
watchdog (arm.py), a camera mounted on the hand at an attitude the controller does not know,
watching a stick (geometry.py), and the wire contract over iceoryx2's Python bindings
(contract.py). Its defaults are sim-plant's defaults (config/README.md).

Timing. Physics runs at ``--physics-rate`` (1 kHz) on absolute CLOCK_MONOTONIC deadlines
(``clock_nanosleep(TIMER_ABSTIME)``, ``next += period``). Each step is stamped with its own
deadline, the simulated instant on the monotonic time line, so a frame's capture time is exact
like a hardware-triggered camera's however late this process wakes; overdue steps are run back
to back to catch up (at most MAX_CATCH_UP at once, beyond that slots are skipped and counted).
Frames are taken at the physics steps where floor(t * camera_rate) changes, from step 0, and are
published at once (no simulated latency), each followed by a ``frame_event`` notification and
one ground-truth sample. Every step first publishes the arm's state on ``hand_state``
(hand_state.py; ``--no-hand-state``: none). (The optional ``plant_latency`` report is not
implemented.)

Exit codes: 0 on SIGTERM/SIGINT or when --duration has elapsed; 1 on a runtime failure (wrong
iceoryx2 version, IPC set-up); 2 on a usage or configuration error.
"""

import argparse
import ctypes
import ctypes.util
import importlib.metadata
import math
import signal
import sys
import time

try:
    import iceoryx2  # noqa: F401  (contract.py uses it; fail here with a clear message)
except ImportError as e:
    sys.exit(f"python-plant: error: cannot import iceoryx2 ({e}); install it with "
             "`pip install -r requirements.txt` (iceoryx2==0.10.0), e.g. in a venv")

import arm as arm_mod
import contract
import geometry
import hand_state

#: Most overdue steps simulated back to back before physics slots are skipped.
MAX_CATCH_UP = 200

NAME = "python-plant"


class UsageError(Exception):
    """A bad option value (exit 2)."""


# --- clock ------------------------------------------------------------------------------------

_libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


_TIMER_ABSTIME = 1


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC in ns (``time.monotonic_ns`` is CLOCK_MONOTONIC on Linux)."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def sleep_until(deadline_ns: int) -> None:
    """Sleeps until the absolute CLOCK_MONOTONIC instant ``deadline_ns``. Returns at once when it
    has passed, and early on a signal (the caller checks its stop flag)."""
    ts = _Timespec(deadline_ns // 1_000_000_000, deadline_ns % 1_000_000_000)
    rc = _libc.clock_nanosleep(time.CLOCK_MONOTONIC, _TIMER_ABSTIME, ctypes.byref(ts), None)
    if rc not in (0, 4):  # 4 = EINTR
        raise OSError(rc, "clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) failed")


# --- the simulated world ----------------------------------------------------------------------


class ObjectMotion:
    """Where the stick's feature point is at simulation time t (s): pure translation."""

    def __init__(self, start, motion: str, velocity, start_delay_s: float):
        self.start = tuple(start)
        self.velocity = tuple(velocity) if motion == "constant-velocity" else (0.0, 0.0, 0.0)
        self.start_delay_s = start_delay_s

    def position(self, t: float):
        moving = max(0.0, t - self.start_delay_s)
        return tuple(s + v * moving for s, v in zip(self.start, self.velocity))


class FrameSchedule:
    """Which physics steps take a frame: step k does when floor(k * camera / physics) is new,
    so frame n is taken at the first step k >= n * physics / camera."""

    def __init__(self, physics_rate_hz: float, camera_rate_hz: float):
        self.steps_per_frame = physics_rate_hz / camera_rate_hz
        self.frames = 0
        self.next_step = 0

    def due(self, step: int) -> bool:
        if step < self.next_step:
            return False
        self.frames += 1
        # 1e-9 so that an integer ratio computed in floating point is not rounded up a step.
        self.next_step = math.ceil(self.frames * self.steps_per_frame - 1e-9)
        return True


class Plant:
    """The arm, the watchdog, the camera and the object, advanced one physics step at a time.
    Free of IPC and sleeping: ``step`` gets the newest command and returns what to publish."""

    def __init__(self, args):
        self.dt = 1.0 / args.physics_rate
        self.arm = arm_mod.Arm()
        self.watchdog = arm_mod.Watchdog(int(round(args.command_timeout_ms * 1e6)))
        self.camera = geometry.Camera(args.roll, args.pitch, args.yaw)
        self.image = geometry.Image(args.units, args.focal_px, args.principal_point, args.noise_px, args.noise_seed)
        home = geometry.default_object_home()
        start = tuple(h + o for h, o in zip(home, args.object_offset))
        self.object = ObjectMotion(start, args.motion, args.velocity, args.start_delay)
        self.frames = FrameSchedule(args.physics_rate, args.camera_rate)
        self.step_index = 0
        self.frame_seq = 0
        ok, f = self.camera.measure(self.arm.pos, self.object.position(0.0))
        if not ok:
            raise UsageError(
                "the object is not in the camera's view at the start pose "
                "(check --object-offset and --roll/--pitch/--yaw)"
            )

    def step(self, now_ns: int, command):
        """One step from the state at t = step * dt, stamped ``now_ns``: takes in ``command``
        (a Command newly received, or None), decides the acceleration, takes a frame if one is
        due (returning ``(feature, truth)`` tuples to publish, else None), then integrates the arm."""
        if command is not None:
            self.watchdog.receive(command.seq, command.mode, tuple(command.accel), now_ns)
        accel = self.watchdog.decide(now_ns)
        k = self.step_index
        out = None
        if self.frames.due(k):
            obj = self.object.position(k * self.dt)
            valid, feature = self.camera.measure(self.arm.pos, obj)
            feature = self.image.output(valid, feature)
            self.frame_seq += 1
            out = (
                (self.frame_seq, now_ns, feature, valid),
                (k, now_ns, self.arm.pos, self.arm.vel, obj, self.watchdog.last_applied_seq, accel is None),
            )
        self.arm.step(self.dt, accel)
        self.step_index += 1
        return out


# --- command line -----------------------------------------------------------------------------


def _range(lo, hi, what):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number")
        if not (math.isfinite(v) and lo <= v <= hi):
            raise argparse.ArgumentTypeError(f"{what} must lie in [{lo}, {hi}], not {text}")
        return v

    return parse


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog=NAME,
        description="Simulated eye-in-hand plant for handeyed over iceoryx2 (Python). "
        "Defaults equal sim-plant's defaults.",
    )
    p.add_argument("--prefix", default="handeye/", help="service prefix, used verbatim (default handeye/)")
    p.add_argument("--iox-root", default="", metavar="DIR",
                   help="iceoryx2 root directory, absolute; empty = iceoryx2's default /tmp/iceoryx2/")
    p.add_argument("--duration", type=_range(1e-9, 1e9, "--duration"), metavar="S",
                   help="stop after S seconds of wall-clock time (default: run until SIGTERM/SIGINT)")
    p.add_argument("--object-offset", nargs=3, type=float, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "Z"),
                   help="offset of the object from its home at t = 0, m, base frame")
    p.add_argument("--motion", choices=["static", "constant-velocity"], default="static")
    p.add_argument("--velocity", nargs=3, type=float, default=[0.02, 0.015, -0.01], metavar=("X", "Y", "Z"),
                   help="object velocity for --motion constant-velocity, m/s (default 0.02 0.015 -0.01)")
    p.add_argument("--start-delay", type=_range(0.0, 1e6, "--start-delay"), default=0.0, metavar="S",
                   help="time before the object starts moving, s")
    p.add_argument("--camera-rate", type=_range(1.0, 20000.0, "--camera-rate"), default=100.0, metavar="HZ",
                   help="frame rate (default 100; above 20 Hz, or handeyed finds frames stale between them)")
    p.add_argument("--physics-rate", type=_range(10.0, 20000.0, "--physics-rate"), default=1000.0, metavar="HZ",
                   help="physics step rate (default 1000)")
    p.add_argument("--roll", type=_range(-360, 360, "--roll"), default=geometry.DEFAULT_ROLL_DEG, metavar="DEG",
                   help="camera mount roll about the camera x axis (default 30)")
    p.add_argument("--pitch", type=_range(-360, 360, "--pitch"), default=geometry.DEFAULT_PITCH_DEG, metavar="DEG",
                   help="mount pitch about y (default 20)")
    p.add_argument("--yaw", type=_range(-360, 360, "--yaw"), default=geometry.DEFAULT_YAW_DEG, metavar="DEG",
                   help="mount yaw about z (default 0); R = Rz(yaw)·Ry(pitch)·Rx(roll), camera -> hand")
    p.add_argument("--command-timeout-ms", type=_range(1e-3, 60000.0, "--command-timeout-ms"),
                   default=arm_mod.DEFAULT_COMMAND_TIMEOUT_NS / 1e6, metavar="MS",
                   help="command watchdog: an older command is not applied (default 50)")
    p.add_argument("--no-hand-state", action="store_true",
                   help="publish no hand_state (a plant of contract 5: the daemon dead-reckons)")
    p.add_argument("--units", choices=["normalised", "pixels"], default="normalised",
                   help="published feature units: normalised (focal length 1, origin on the optical axis) or "
                   "pixels (x = f.x + cx, y = f.y + cy, z = f.z: origin at the image corner, z the stick's "
                   "length in pixels); run handeyed with features.unit_scale = the focal length for pixels")
    p.add_argument("--focal-px", type=_range(1e-3, 1e6, "--focal-px"), default=geometry.DEFAULT_FOCAL_PX,
                   metavar="PX", help="focal length in pixels (default 800)")
    p.add_argument("--principal-point", nargs=2, type=_range(-1e6, 1e6, "--principal-point"),
                   default=list(geometry.DEFAULT_PRINCIPAL_POINT), metavar=("CX", "CY"),
                   help="where the optical axis meets the image, pixels from the corner (default 320 240)")
    p.add_argument("--noise-px", type=_range(0.0, 1e4, "--noise-px"), default=0.0, metavar="PX",
                   help="standard deviation of Gaussian noise on x, y and z, pixels at --focal-px, in either "
                   "units (default 0; 0.5 is a good sub-pixel detector)")
    p.add_argument("--noise-seed", type=int, default=1, metavar="N", help="seed of the noise (default 1)")
    args = p.parse_args(argv)
    if args.camera_rate > args.physics_rate:
        p.error("--camera-rate must not exceed --physics-rate")
    for name in ("object_offset", "velocity"):
        if not all(math.isfinite(v) and abs(v) <= 1000.0 for v in getattr(args, name)):
            p.error(f"--{name.replace('_', '-')} components must be finite and within ±1000")
    return args


# --- the run ----------------------------------------------------------------------------------

_stop = False


def _on_signal(_signum, _frame):
    global _stop
    _stop = True


def run(args) -> int:
    # Handlers first, so that a signal during set-up also ends the run cleanly (exit 0).
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    version = importlib.metadata.version("iceoryx2")
    if not (version == contract.ICEORYX2_VERSION or version.startswith(contract.ICEORYX2_VERSION + ".")):
        print(f"{NAME}: error: iceoryx2 {version} installed, the contract needs {contract.ICEORYX2_VERSION}.x "
              "(pip install -r requirements.txt)", file=sys.stderr)
        return 1
    try:
        prefix = contract.check_service_prefix(args.prefix)
        cfg = contract.iceoryx2_config(args.iox_root)
        plant = Plant(args)
    except (contract.ContractError, UsageError, ValueError) as e:
        print(f"{NAME}: error: {e}", file=sys.stderr)
        return 2

    try:
        node = contract.create_node(cfg, NAME)
        feature_pub = contract.open_stream(node, prefix, contract.FEATURES, contract.FeatureSample) \
            .publisher_builder().create()
        truth_pub = contract.open_stream(node, prefix, contract.GROUND_TRUTH, contract.GroundTruth) \
            .publisher_builder().create()
        command_sub = contract.subscriber(contract.open_stream(node, prefix, contract.COMMANDS, contract.Command))
        frame_notifier = contract.open_frame_event(node, prefix).notifier_builder().create()
        hand_pub = None if args.no_hand_state else hand_state.HandStatePublisher(node, prefix)
    except Exception as e:  # iceoryx2 raises its own exception types
        print(f"{NAME}: error: cannot set up iceoryx2 services under prefix {prefix!r}: {e!r}", file=sys.stderr)
        return 1

    print(f"{NAME}: serving on prefix {prefix} at {args.physics_rate:g} Hz physics, "
          f"{args.camera_rate:g} Hz camera, {args.units} features"
          + (f" (f = {args.focal_px:g} px, principal point {args.principal_point[0]:g} {args.principal_point[1]:g})"
             if args.units == "pixels" else "")
          + (f", {args.noise_px:g} px noise" if args.noise_px > 0 else "")
          + f" (iceoryx2 {version})", file=sys.stderr)

    command = contract.Command()
    feature = contract.FeatureSample()
    truth = contract.GroundTruth()
    period = int(round(1e9 / args.physics_rate))
    start = monotonic_ns()
    end = None if args.duration is None else start + int(args.duration * 1e9)
    deadline = start
    skipped = late = notify_failures = 0
    worst_lag_ns, worst_lag_at = 0, 0.0  # the longest wake-up delay and the simulated time of it
    try:
        while not _stop:
            sleep_until(deadline)
            now = monotonic_ns()
            if _stop or (end is not None and now >= end):
                break
            if now - deadline > worst_lag_ns:
                worst_lag_ns, worst_lag_at = now - deadline, plant.step_index * plant.dt
            overdue = (now - deadline) // period
            if overdue > MAX_CATCH_UP:
                skipped += overdue - MAX_CATCH_UP
                deadline += (overdue - MAX_CATCH_UP) * period
            ran = 0
            while deadline <= now and not _stop:
                got = contract.take_newest(command_sub, command)
                if hand_pub is not None:  # the arm's state at the start of this step
                    hand_pub.publish(deadline, plant.arm.pos, plant.arm.vel)
                out = plant.step(deadline, command if got else None)
                if out is not None:
                    (seq, t, f, valid), (k, _, hand, vel, obj, applied, resting) = out
                    feature.seq, feature.capture_time_ns = seq, t
                    feature.feature[0], feature.feature[1], feature.feature[2] = f
                    feature.valid = contract.VALID if valid else contract.INVALID
                    feature_pub.send_copy(feature)
                    try:
                        frame_notifier.notify()  # wakes a frame-triggered daemon; no-op otherwise
                    except Exception:
                        notify_failures += 1
                    truth.step, truth.time_ns = k, t
                    truth.hand_pos[0], truth.hand_pos[1], truth.hand_pos[2] = hand
                    truth.hand_vel[0], truth.hand_vel[1], truth.hand_vel[2] = vel
                    truth.object_pos[0], truth.object_pos[1], truth.object_pos[2] = obj
                    truth.last_command_seq = applied
                    truth.resting = 1 if resting else 0
                    truth_pub.send_copy(truth)
                deadline += period
                ran += 1
            late += max(0, ran - 1)
    except Exception as e:
        print(f"{NAME}: error: {e!r}", file=sys.stderr)
        return 1
    finally:
        # Release the ports before the node.
        if hand_pub is not None:
            hand_pub.delete()
        frame_notifier.delete()
        command_sub.delete()
        truth_pub.delete()
        feature_pub.delete()
        del node

    print(f"{NAME}: stopped after {plant.step_index} steps ({plant.step_index * plant.dt:.3f} s simulated), "
          f"{plant.frame_seq} frames, {late} late steps caught up, {skipped} physics slots skipped, "
          f"{plant.watchdog.malformed} malformed commands; longest wake-up delay "
          f"{worst_lag_ns / 1e6:.1f} ms at t = {worst_lag_at:.3f} s"
          + (f"; {notify_failures} frame notifications failed" if notify_failures else ""), file=sys.stderr)
    return 0


def main(argv=None) -> int:
    return run(parse_args(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    sys.exit(main())
