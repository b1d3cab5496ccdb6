"""The handeye wire contract (docs/ipc.md), as far as a plant needs it, for iceoryx2's Python bindings.

This module is written from docs/ipc.md alone. It holds:

- the payloads a plant exchanges (and the optional HandState of section 3.12), as ``ctypes.Structure`` types whose ``type_name()`` is the
  Rust ``#[type_name]`` (sections 3.1-3.3), with their sizes checked at import;
- the enumerations a plant reads or writes (section 3.8);
- the iceoryx2 instance: a config built in code with ``global.prefix`` and the root path
  (section 1), and a node with iceoryx2's signal handling disabled;
- the publish-subscribe QoS every handeye process opens its streams with (section 2.1), and
  that of the frame event (section 2.4), so that whichever process comes first creates the
  service with properties the others accept;
- latest-value reading (section 2.2): drain the subscriber and keep the newest sample.
"""

import ctypes
import re

import iceoryx2 as iox2

#: iceoryx2 version the contract requires on every side (the version is part of the names of
#: iceoryx2's shared-memory segments: another version silently sees nothing).
ICEORYX2_VERSION = "0.10"

#: ``Status.contract_version`` of the contract this module implements. (Version 2 added the
#: daemon's real-time status fields and the frame_event, plant_latency and report services;
#: version 3 added the cycle's inputs (regime, input_seq, target) to Command, the lockstep
#: services, and a 64-sample subscriber buffer on every latest-value stream; version 4 added
#: ``late_wakeups`` to the daemon's latency reports, a service this plant does not use; version 5
#: appended the feature estimator's fields to Status, which a plant does not read; version 6 added
#: the optional hand_state service (HandState, section 3.12), which this plant publishes; version
#: 7 reused Status's reserved6 as extrapolating, appended the adaptive mapping's fields and the
#: instance's iceoryx2 file counts to Status and added the ResetAdaptation request, none of which
#: a plant uses; version 8 named Command's reserved last field hand_seq, a replay aid a plant
#: ignores, with no layout change; version 9 named FeatureSample's reserved last field
#: link_latency_ns, which a plant writes 0 (only handeye-bridge sets it), with no layout change,
#: and added a sixth histogram to the daemon's latency reports, a service this plant does not
#: use; version 10 named Status's reserved7 loop_speedup_milli, which a plant does not read,
#: with no layout change; version 11 appended the arm's measured lag and the ring guard's cap to
#: Status, which a plant does not read.)
CONTRACT_VERSION = 11


# --- payloads (docs/ipc.md section 3) ---------------------------------------------------------

Vec3 = ctypes.c_double * 3


class FeatureSample(ctypes.Structure):
    """plant -> daemon on ``<prefix>features``; 48 bytes, alignment 8."""

    _fields_ = [
        ("seq", ctypes.c_uint64),  # frame counter: 1, 2, ... (valid or not)
        ("capture_time_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC exposure instant
        ("feature", Vec3),  # [x, y, z], normalised image units
        ("valid", ctypes.c_uint32),  # VALID / INVALID
        ("link_latency_ns", ctypes.c_uint32),  # 0: a plant's samples crossed no bridge
    ]

    @staticmethod
    def type_name() -> str:
        return "handeye::FeatureSample"


class Command(ctypes.Structure):
    """daemon -> plant on ``<prefix>commands``; 104 bytes, alignment 8."""

    _fields_ = [
        ("seq", ctypes.c_uint64),  # command counter of the daemon run
        ("feature_seq", ctypes.c_uint64),  # newest accepted FeatureSample.seq (0: none)
        ("feature_capture_time_ns", ctypes.c_uint64),  # its capture time (0: none)
        ("send_time_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC instant of the cycle
        ("accel", Vec3),  # hand acceleration, m/s^2, base frame
        ("mode", ctypes.c_uint32),  # CMD_REST / CMD_TRACK / CMD_COLLECT
        ("regime", ctypes.c_uint32),  # velocity-generator regime 0..3
        ("input_seq", ctypes.c_uint64),  # FeatureSample.seq read this cycle (0: none)
        ("target", Vec3),  # target feature in force
        ("target_set", ctypes.c_uint32),  # 1 when a target is set
        ("hand_seq", ctypes.c_uint32),  # HandState.seq read this cycle (0: none; contract 8)
    ]

    @staticmethod
    def type_name() -> str:
        return "handeye::Command"


class GroundTruth(ctypes.Structure):
    """plant -> observers on ``<prefix>ground_truth``; 104 bytes, alignment 8. Never read by the
    controller."""

    _fields_ = [
        ("step", ctypes.c_uint64),  # physics step index of this state (first step: 0)
        ("time_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC instant (= capture time of the frame)
        ("hand_pos", Vec3),  # m, base frame
        ("hand_vel", Vec3),  # m/s, base frame
        ("object_pos", Vec3),  # feature point, m, base frame
        ("last_command_seq", ctypes.c_uint64),  # seq of the last applied command (0: none)
        ("resting", ctypes.c_uint32),  # 1 while no acceleration is applied
        ("reserved", ctypes.c_uint32),  # 0
    ]

    @staticmethod
    def type_name() -> str:
        return "handeye::GroundTruth"


class HandState(ctypes.Structure):
    """plant -> daemon on ``<prefix>hand_state`` (optional, contract 6); 80 bytes, alignment 8."""

    _fields_ = [
        ("seq", ctypes.c_uint64),  # 1, 2, ... per published state
        ("vel_time_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC instant the velocity was measured
        ("pos_time_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC instant the position was measured
        ("vel", Vec3),  # hand velocity, m/s, base frame
        ("pos", Vec3),  # hand position, m, base frame
        ("valid", ctypes.c_uint32),  # HAND_VELOCITY | HAND_POSITION bits
        ("reserved", ctypes.c_uint32),  # 0
    ]

    @staticmethod
    def type_name() -> str:
        return "handeye::HandState"


def _check_layout(t, size, offsets):
    assert ctypes.sizeof(t) == size, (t.__name__, ctypes.sizeof(t))
    assert ctypes.alignment(t) == 8, (t.__name__, ctypes.alignment(t))
    for name, offset in offsets.items():
        assert getattr(t, name).offset == offset, (t.__name__, name)


_check_layout(FeatureSample, 48, {"capture_time_ns": 8, "feature": 16, "valid": 40, "link_latency_ns": 44})
_check_layout(
    Command,
    104,
    {"feature_seq": 8, "send_time_ns": 24, "accel": 32, "mode": 56, "regime": 60,
     "input_seq": 64, "target": 72, "target_set": 96, "hand_seq": 100},
)
_check_layout(
    GroundTruth,
    104,
    {"time_ns": 8, "hand_pos": 16, "hand_vel": 40, "object_pos": 64,
     "last_command_seq": 88, "resting": 96, "reserved": 100},
)


_check_layout(
    HandState,
    80,
    {"vel_time_ns": 8, "pos_time_ns": 16, "vel": 24, "pos": 48, "valid": 72, "reserved": 76},
)


# --- enumerations (docs/ipc.md section 3.8) ---------------------------------------------------

#: HandState.valid bits
HAND_VELOCITY = 1
HAND_POSITION = 2

INVALID = 0
VALID = 1

CMD_REST = 0
CMD_TRACK = 1
CMD_COLLECT = 2


# --- services and QoS (docs/ipc.md section 2) -------------------------------------------------

FEATURES = "features"
COMMANDS = "commands"
GROUND_TRUTH = "ground_truth"
#: Event (no payload) notified right after each FeatureSample (section 2.4); optional for a
#: plant, it wakes a daemon running with servo.trigger = "frame", frame_wait = "event".
FRAME_EVENT = "frame_event"
#: The arm's measured state (section 3.12, optional): without it the daemon dead-reckons.
HAND_STATE = "hand_state"

#: Subscriber buffer of the latest-value streams (features, commands, ground_truth, status).
LATEST_BUFFER = 4
#: the service's subscriber_max_buffer_size on every latest-value stream (observers use 64)
STREAM_MAX_BUFFER = 64
MAX_SUBSCRIBERS = 16
MAX_PUBLISHERS = 4
MAX_NODES = 32
MAX_NOTIFIERS = 4
MAX_LISTENERS = 16

_PREFIX_CHARS = re.compile(r"^[A-Za-z0-9_.\-/]*$")


class ContractError(Exception):
    """A setting the contract does not allow (bad prefix or root path)."""


def check_service_prefix(prefix: str) -> str:
    """The prefix is used verbatim (no '/' inserted); only letters, digits, _ - . / allowed."""
    if not _PREFIX_CHARS.match(prefix):
        raise ContractError(
            f"service prefix {prefix!r} may contain only letters, digits, '_', '-', '.' and '/'"
        )
    return prefix


def iceoryx2_config(root: str, global_prefix: str = "iox2_"):
    """The iceoryx2 config of a handeye instance, built in code (never read from a file):
    iceoryx2's defaults with ``global.prefix`` and, if ``root`` is not empty, the root path
    (absolute, with a trailing '/')."""
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(global_prefix)
    if root:
        if not root.startswith("/"):
            raise ContractError(f"iceoryx2 root {root!r} must be an absolute path or empty")
        if not root.endswith("/"):
            root += "/"
        cfg.global_cfg.root_path = iox2.Path.new(root)
    return cfg


def create_node(cfg, name: str):
    """An inter-process node with iceoryx2's own SIGINT/SIGTERM handling disabled (the plant
    installs its own handlers)."""
    return (
        iox2.NodeBuilder.new()
        .config(cfg)
        .name(iox2.NodeName.new(name))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def open_stream(node, prefix: str, suffix: str, payload):
    """Opens, or creates, the latest-value stream ``<prefix><suffix>`` with the contract's QoS."""
    name = iox2.ServiceName.new(prefix + suffix)
    return (
        node.service_builder(name)
        .publish_subscribe(payload)
        .enable_safe_overflow(True)
        .subscriber_max_buffer_size(STREAM_MAX_BUFFER)
        .history_size(0)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_publishers(MAX_PUBLISHERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
    )


def open_frame_event(node, prefix: str):
    """Opens, or creates, the event ``<prefix>frame_event`` with the contract's QoS (4
    notifiers, 16 listeners, 32 nodes, iceoryx2's defaults otherwise)."""
    return (
        node.service_builder(iox2.ServiceName.new(prefix + FRAME_EVENT))
        .event()
        .max_notifiers(MAX_NOTIFIERS)
        .max_listeners(MAX_LISTENERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
    )


def subscriber(service):
    """A subscriber with the latest-value buffer."""
    return service.subscriber_builder().buffer_size(LATEST_BUFFER).create()


def take_newest(sub, into) -> bool:
    """Receives every queued sample and copies the newest into the ctypes structure ``into``.
    Returns False when nothing was queued (``into`` is then unchanged)."""
    got = False
    size = ctypes.sizeof(into)
    while True:
        sample = sub.receive()
        if sample is None:
            return got
        ctypes.memmove(ctypes.byref(into), sample.payload_ptr, size)
        sample.delete()
        got = True
