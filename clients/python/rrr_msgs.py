#!/usr/bin/env python3
"""ctypes mirror of the trio's messages (common/src/msg.rs), for the official
iceoryx2 Python bindings.

Every class has the fields of its Rust struct in the same order, so ctypes
lays it out as #[repr(C)] does; `type_name()` returns the Rust TYPE_NAME,
which iceoryx2 compares (with size and alignment) when a service is opened.

    python3 rrr_msgs.py --layout-json

prints the layouts as ctypes computes them, in the schema of
`rrr-lab msg-layout --json`; a test checks that the two are equal.
"""

import ctypes
import json
import sys

# Bumped with LAYOUT_VERSION in msg.rs; the type names are built from it.
LAYOUT_VERSION = 4

FLAG_END_OF_RUN = 1 << 0
FLAG_DEADLINE_MISS = 1 << 1
FLAG_SATURATED = 1 << 2
FLAG_NO_SUPERVISOR = 1 << 3
FLAG_MEASURED = 1 << 4
FLAG_ABORTED = 1 << 5
FLAG_BRAKING = 1 << 6
FLAG_SAMPLE_DROPPED = 1 << 7
FLAG_COMMAND_REJECTED = 1 << 8
FLAG_COMMAND_DROPPED = 1 << 9
FLAG_SAFE_STOP = 1 << 10
FLAG_STOP_AT_REST = 1 << 11
FLAG_STOP_TIMEOUT = 1 << 12
FLAG_STOP_ERROR = 1 << 13
FLAG_STOP_RISING = 1 << 14

MODE_TRACKING = 0
MODE_SAFE_STOP = 1

COMMAND_RUN = 0
COMMAND_SAFE_STOP = 1

CONSTANTS = [
    "FLAG_END_OF_RUN",
    "FLAG_DEADLINE_MISS",
    "FLAG_SATURATED",
    "FLAG_NO_SUPERVISOR",
    "FLAG_MEASURED",
    "FLAG_ABORTED",
    "FLAG_BRAKING",
    "FLAG_SAMPLE_DROPPED",
    "FLAG_COMMAND_REJECTED",
    "FLAG_COMMAND_DROPPED",
    "FLAG_SAFE_STOP",
    "FLAG_STOP_AT_REST",
    "FLAG_STOP_TIMEOUT",
    "FLAG_STOP_ERROR",
    "FLAG_STOP_RISING",
    "MODE_TRACKING",
    "MODE_SAFE_STOP",
    "COMMAND_RUN",
    "COMMAND_SAFE_STOP",
]

u8 = ctypes.c_uint8
u32 = ctypes.c_uint32
u64 = ctypes.c_uint64
i64 = ctypes.c_int64
f64 = ctypes.c_double
F3 = f64 * 3


class Message(ctypes.Structure):
    """A payload with an iceoryx2 type name: `rrr::<Class>/v<LAYOUT_VERSION>`."""

    @classmethod
    def type_name(cls):
        return f"rrr::{cls.__name__}/v{LAYOUT_VERSION}"


class EncoderMsg(Message):
    """`<prefix>/encoder`: y(k) from the plant to the controller."""

    _fields_ = [
        ("k", u64),
        ("tick_ns", u64),
        ("publish_ns", u64),
        ("y", F3),
        ("counts", i64 * 3),
        ("resolution", f64),
        ("flags", u32),
        ("_pad", u32),
    ]


class TorqueMsg(Message):
    """`<prefix>/torque`: tau(k) from the controller to the plant."""

    _fields_ = [
        ("k", u64),
        ("recv_ns", u64),
        ("send_ns", u64),
        ("sample_publish_ns", u64),
        ("tau", F3),
        ("compute_ns", u64),
        ("mode", u32),
        ("_pad", u32),
    ]


class PlantTelemetry(Message):
    """`<prefix>/telemetry/plant`: the truth, and what the plant did at tick k."""

    _fields_ = [
        ("seq", u64),
        ("k", u64),
        ("tick_ns", u64),
        ("tick_lateness_ns", i64),
        ("publish_ns", u64),
        ("cmd_recv_ns", u64),
        ("ctrl_recv_ns", u64),
        ("ctrl_send_ns", u64),
        ("ctrl_compute_ns", u64),
        ("y", F3),
        ("q_r", F3),
        ("q", F3),
        ("qd", F3),
        ("tau_cmd", F3),
        ("tau_applied", F3),
        ("saturated", u8 * 3),
        ("_pad0", u8 * 5),
        ("deadline_misses", u64),
        ("late_commands", u64),
        ("dropped_samples", u64),
        ("dropped_commands", u64),
        ("rejected_commands", u64),
        ("brake_k", i64),
        ("loop_allocations", u64),
        ("link_rejected", u64),
        ("heartbeat_echo_ns", u64),
        ("heartbeat_held_ns", u64),
        ("flags", u32),
        ("_pad1", u32),
    ]


class ControlSignals(ctypes.Structure):
    """The controller's signals at sample k, per joint (nested only: no type name)."""

    _fields_ = [
        ("e_bar", F3),
        ("ed_bar", F3),
        ("v_bar", F3),
        ("s", F3),
        ("s_bound", F3),
        ("u_star", F3),
        ("tau", F3),
        ("reconstruction", F3),
        ("q_r", F3),
    ]


class ControllerTelemetry(Message):
    """`<prefix>/telemetry/controller`: the controller's view at sample k."""

    _fields_ = [
        ("seq", u64),
        ("k", u64),
        ("recv_ns", u64),
        ("send_ns", u64),
        ("wake_latency_ns", u64),
        ("compute_ns", u64),
        ("signals", ControlSignals),
        ("safe_stop_k", i64),
        ("gaps", u64),
        ("loop_allocations", u64),
        ("mode", u32),
        ("flags", u32),
    ]


class SupervisorMsg(Message):
    """`<prefix>/supervisor`: command and heartbeat to plant and controller."""

    _fields_ = [
        ("seq", u64),
        ("heartbeat_ns", u64),
        ("ack_plant_k", i64),
        ("ack_controller_k", i64),
        ("stop_k", i64),
        ("command", u32),
        ("joint", u32),
        ("link_rejected", u64),
        ("relay_ns", u64),
    ]


# In the order of `rrr-lab msg-layout`.
MESSAGES = [
    EncoderMsg,
    TorqueMsg,
    PlantTelemetry,
    ControlSignals,
    ControllerTelemetry,
    SupervisorMsg,
]


def _kind(t):
    """The Rust spelling of a ctypes type: u64, f64[3], ControlSignals."""
    if issubclass(t, ctypes.Array):
        return f"{_kind(t._type_)}[{t._length_}]"
    if issubclass(t, ctypes.Structure):
        return t.__name__
    # The scalar's signedness and width, from ctypes itself (c_ulong may
    # alias c_uint64).
    width = ctypes.sizeof(t) * 8
    if t in (ctypes.c_float, ctypes.c_double):
        return f"f{width}"
    signed = t(-1).value < 0
    return f"{'i' if signed else 'u'}{width}"


def layout(cls):
    """One message's layout, from ctypes (sizeof, alignment, field descriptors)."""
    fields = []
    for name, t in cls._fields_:
        d = getattr(cls, name)
        fields.append(
            {"name": name, "offset": d.offset, "size": d.size, "kind": _kind(t)}
        )
    return {
        "name": cls.__name__,
        "type_name": cls.type_name() if hasattr(cls, "type_name") else None,
        "size": ctypes.sizeof(cls),
        "align": ctypes.alignment(cls),
        "fields": fields,
    }


def layouts():
    """What `rrr-lab msg-layout --json` prints, as ctypes sees the mirror."""
    return {
        "layout_version": LAYOUT_VERSION,
        "messages": [layout(m) for m in MESSAGES],
        "constants": {c: globals()[c] for c in sorted(CONSTANTS)},
    }


def main(argv):
    if argv != ["--layout-json"]:
        bad = next((a for a in argv if a != "--layout-json"), "--layout-json")
        rule = "unknown argument" if bad != "--layout-json" else "required, once"
        print(
            f"rrr_msgs.py: {bad}: {rule} (the only argument is --layout-json)",
            file=sys.stderr,
        )
        return 2
    print(json.dumps(layouts(), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
