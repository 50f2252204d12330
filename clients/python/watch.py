#!/usr/bin/env python3
"""Watch a running trio from Python, through the official iceoryx2 bindings.

    watch.py --prefix P [--csv F] [--timeout S] [--buffer N]

Subscribes to <P>/telemetry/plant and <P>/telemetry/controller and wakes on
<P>/telemetry/event. Without --csv it prints e_i = q_i - q_r,i and
|s_i|/s_bound,i per joint at 10 Hz. With --csv F it records every sample
instead: one row per k, the two streams joined as the supervisor joins them,
with the column names of the run's trajectory.csv (t = k*Ts left out), floats
in repr() so they read back bit for bit, then e_1..e_3 and tick_lateness_ns.

It ends on the plant's end-of-run marker or on SIGINT/SIGTERM (exit 0),
exits 1 when --timeout S passes first or iceoryx2 fails, 2 on a bad argument.
Start it before the trio to see the run from k = 0 (the services keep no
history).
"""

import argparse
import ctypes
import math
import os
import signal
import sys
import time
from collections import deque

# No __pycache__ beside the sources in the repository.
sys.dont_write_bytecode = True
import rrr_msgs as msgs  # noqa: E402

PROG = "watch.py"
# The trio's iceoryx2 settings (its root on tmpfs): without them this node
# would look for the services under iceoryx2's default root.
IOX2_CONFIG = os.path.normpath(
    os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "config", "iceoryx2.toml")
)

# What common/src/transport.rs opens every telemetry service with: a
# watcher that starts first creates the services, so the trio must find
# exactly its own settings there (a smaller limit would refuse it).
TELEMETRY_PUBLISHERS = 4
MAX_SUBSCRIBERS = 8
MAX_NODES = 16
EVENT_MAX_NOTIFIERS = 8
EVENT_MAX_LISTENERS = 8
# services.telemetry_buffer of config/default.toml.
DEFAULT_BUFFER = 4096

# The supervisor's join (supervisor/src/lib.rs): a plant sample waits this
# many samples at most for its controller message.
JOIN_LAG = 1000
# After the end-of-run marker, how long the controller's last messages may
# take (the supervisor's DRAIN_NS).
DRAIN_S = 0.2
# Longest sleep between drains: signals and --timeout are looked at this often
# even when no event comes.
MAX_WAIT_S = 0.02
PRINT_PERIOD_S = 0.1

# The per-joint columns of trajectory.csv, in its order (common/src/record.rs).
GROUPS = [
    "q_r", "y", "q", "qd", "e_bar", "ed_bar", "v_bar", "s", "s_bound",
    "u_star", "tau_cmd", "tau_applied", "reconstruction",
]  # fmt: skip
CTRL_GROUPS = {"e_bar", "ed_bar", "v_bar", "s", "s_bound", "u_star", "reconstruction"}
NAN3 = (math.nan,) * 3


def header():
    cols = ["k"]
    cols += [f"{g}_{i}" for g in GROUPS for i in (1, 2, 3)]
    cols += ["sat_1", "sat_2", "sat_3", "deadline_miss", "measured"]
    cols += ["e_1", "e_2", "e_3", "tick_lateness_ns"]
    return ",".join(cols)


class Row:
    """One sample k, joined like TrajectoryRow::from_telemetry."""

    __slots__ = ("k", "groups", "flags", "e", "tick_lateness_ns")

    def __init__(self, p, c):
        s = c.signals if c is not None else None
        g = {
            # The reference in effect: the controller's when it answered k.
            "q_r": tuple(s.q_r) if s is not None else tuple(p.q_r),
            "y": tuple(p.y),
            "q": tuple(p.q),
            "qd": tuple(p.qd),
            "tau_cmd": tuple(p.tau_cmd),
            "tau_applied": tuple(p.tau_applied),
        }
        for name in CTRL_GROUPS:
            g[name] = tuple(getattr(s, name)) if s is not None else NAN3
        self.k = p.k
        self.groups = g
        self.flags = [1 if x != 0 else 0 for x in p.saturated] + [
            1 if p.flags & msgs.FLAG_DEADLINE_MISS else 0,
            1 if c is not None and c.flags & msgs.FLAG_MEASURED else 0,
        ]
        self.e = tuple(q - r for q, r in zip(g["q"], g["q_r"]))
        self.tick_lateness_ns = p.tick_lateness_ns

    def csv(self):
        vals = [str(self.k)]
        for name in GROUPS:
            vals += map(repr, self.groups[name])
        vals += map(str, self.flags)
        vals += map(repr, self.e)
        vals.append(str(self.tick_lateness_ns))
        return ",".join(vals)


class Join:
    """Plant samples wait for the controller message of the same k: each goes
    out once it arrived, once the controller's stream passed its k (lost),
    after JOIN_LAG samples, or at the end (the supervisor's rule, so that the
    rows equal trajectory.csv's)."""

    def __init__(self, emit):
        self.emit = emit
        self.pending = deque()
        self.ctrl = {}
        self.ctrl_ks = deque()
        self.last_ctrl_k = None
        self.last_plant_seq = None
        self.last_ctrl_seq = None
        self.lost_plant = 0
        self.lost_ctrl = 0
        self.plant_samples = 0
        self.ctrl_samples = 0
        self.rows = 0
        self.end = None

    @staticmethod
    def _gap(last, seq):
        return seq - last - 1 if last is not None and seq > last + 1 else 0

    def plant(self, p):
        self.lost_plant += self._gap(self.last_plant_seq, p.seq)
        self.last_plant_seq = max(p.seq, self.last_plant_seq or 0)
        if p.flags & msgs.FLAG_END_OF_RUN:
            # Sent again under the same seq over lossy links: the first counts.
            if self.end is None:
                self.end = p
            return
        self.plant_samples += 1
        self.pending.append(p)
        self.settle(False)

    def controller(self, c):
        self.lost_ctrl += self._gap(self.last_ctrl_seq, c.seq)
        self.last_ctrl_seq = max(c.seq, self.last_ctrl_seq or 0)
        self.ctrl_samples += 1
        self.last_ctrl_k = c.k
        self.ctrl[c.k] = c
        self.ctrl_ks.append(c.k)
        self.settle(False)

    def settle(self, everything):
        while self.pending:
            p = self.pending[0]
            c = self.ctrl.get(p.k)
            passed = self.last_ctrl_k is not None and self.last_ctrl_k > p.k
            if c is None and not passed and not everything and len(self.pending) <= JOIN_LAG:
                break
            self.pending.popleft()
            # Controller messages up to k are of no more use.
            while self.ctrl_ks and self.ctrl_ks[0] <= p.k:
                self.ctrl.pop(self.ctrl_ks.popleft(), None)
            self.rows += 1
            self.emit(Row(p, c))

    def caught_up(self):
        """The controller's stream reached the end of the run."""
        return self.end.k == 0 or (
            self.last_ctrl_k is not None and self.last_ctrl_k + 1 >= self.end.k
        )


class ArgumentParser(argparse.ArgumentParser):
    """Bad input is one line naming the flag, exit 2 (the project's rule)."""

    def error(self, message):
        print(f"{PROG}: {message}", file=sys.stderr)
        sys.exit(2)


def parse_args(argv):
    ap = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--prefix", required=True, help="services.prefix of the run")
    ap.add_argument("--csv", metavar="F", help="record every sample into F")
    ap.add_argument(
        "--timeout", type=float, metavar="S", help="give up (exit 1) after S seconds"
    )
    ap.add_argument(
        "--buffer",
        type=int,
        default=DEFAULT_BUFFER,
        metavar="N",
        help=f"samples per subscriber: the run's services.telemetry_buffer (default {DEFAULT_BUFFER})",
    )
    a = ap.parse_args(argv)
    if not a.prefix:
        ap.error("--prefix: must not be empty")
    if a.timeout is not None and not (a.timeout > 0 and math.isfinite(a.timeout)):
        ap.error(f"--timeout {a.timeout}: must be a finite number of seconds > 0")
    if not 16 <= a.buffer <= 1 << 20:
        ap.error(f"--buffer {a.buffer}: must be in 16..=1048576 (services.telemetry_buffer)")
    if a.csv == "":
        ap.error("--csv: must be a file name")
    return a


class Failure(Exception):
    """A runtime failure: one line, exit 1."""


def retry(what, f):
    """open_or_create races with a peer creating the same service: retry
    briefly, as common/src/transport.rs does."""
    last = None
    for _ in range(200):
        try:
            return f()
        except Exception as e:  # the bindings' error types share no base
            last = e
        time.sleep(0.005)
    raise Failure(f"cannot open iceoryx2 service {what}: {type(last).__name__} {last}")


class Telemetry:
    """The node, the two telemetry subscribers and the event listener."""

    def __init__(self, iox2, prefix, buffer):
        self.iox2 = iox2
        iox2.set_log_level(iox2.LogLevel.Error)
        try:
            config = iox2.config.from_file(iox2.FilePath.new(IOX2_CONFIG))
        except Exception as e:
            raise Failure(f"cannot read {IOX2_CONFIG}: {type(e).__name__} {e}")
        try:
            self.node = (
                iox2.NodeBuilder.new()
                .config(config)
                .name(iox2.NodeName.new(f"{prefix}/watch"))
                # SIGINT/SIGTERM are ours (signal module): the run ends cleanly.
                .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                .create(iox2.ServiceType.Ipc)
            )
        except Exception as e:
            raise Failure(f"cannot create iceoryx2 node {prefix}/watch: {type(e).__name__} {e}")
        self.names = (f"{prefix}/telemetry/plant", f"{prefix}/telemetry/controller")
        self.plant = self._subscriber(self.names[0], msgs.PlantTelemetry, buffer)
        self.controller = self._subscriber(self.names[1], msgs.ControllerTelemetry, buffer)
        ev = f"{prefix}/telemetry/event"
        sn = self._service_name(ev)
        service = retry(
            ev,
            lambda: self.node.service_builder(sn)
            .event()
            .max_nodes(MAX_NODES)
            .max_notifiers(EVENT_MAX_NOTIFIERS)
            .max_listeners(EVENT_MAX_LISTENERS)
            .open_or_create(),
        )
        try:
            self.listener = service.listener_builder().create()
        except Exception as e:
            raise Failure(f"cannot create listener on {ev}: {type(e).__name__} {e}")
        self._event_service = service

    def _service_name(self, name):
        try:
            return self.iox2.ServiceName.new(name)
        except Exception as e:
            raise Failure(f"service name {name!r}: {type(e).__name__} {e}")

    def _subscriber(self, name, t, buffer):
        sn = self._service_name(name)
        service = retry(
            name,
            lambda: self.node.service_builder(sn)
            .publish_subscribe(t)
            .history_size(0)
            .subscriber_max_buffer_size(buffer)
            .enable_safe_overflow(True)
            .max_publishers(TELEMETRY_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create(),
        )
        try:
            sub = service.subscriber_builder().buffer_size(buffer).create()
        except Exception as e:
            raise Failure(f"cannot create subscriber on {name}: {type(e).__name__} {e}")
        # Keep the port factory alive as long as the subscriber.
        setattr(self, f"_svc_{t.__name__}", service)
        return sub, t

    def wait(self, seconds):
        try:
            self.listener.timed_wait(self.iox2.Duration.from_secs_f64(seconds))
        except Exception:
            # Interrupted (a signal) or a wait error: draining polls anyway.
            pass

    @staticmethod
    def drain(port, f):
        """Every queued sample, copied out of shared memory and its slot returned."""
        sub, t = port
        size = ctypes.sizeof(t)
        while True:
            sample = sub.receive()
            if sample is None:
                return
            m = t()
            ctypes.memmove(ctypes.addressof(m), sample.payload_ptr, size)
            sample.delete()
            f(m)


def printer(out):
    """The 10 Hz view: the latest joined row's e and |s|/s_bound."""
    state = {"row": None, "shown": None, "next": time.monotonic()}

    def take(row):
        state["row"] = row

    def show(now, force=False):
        if not force and now < state["next"]:
            return
        state["next"] = max(state["next"] + PRINT_PERIOD_S, now)
        r = state["row"]
        if r is None or r is state["shown"]:
            return
        if state["shown"] is None:
            print(
                f"{'k':>7}  {'e_1':>11} {'e_2':>11} {'e_3':>11}  "
                f"{'|s1|/sb1':>8} {'|s2|/sb2':>8} {'|s3|/sb3':>8}",
                file=out,
            )
        state["shown"] = r
        s, sb = r.groups["s"], r.groups["s_bound"]
        ratio = [abs(a) / b if b else math.nan for a, b in zip(s, sb)]
        print(
            f"{r.k:>7}  " + " ".join(f"{e:>+11.3e}" for e in r.e) + "  "
            + " ".join(f"{x:>8.3f}" for x in ratio),
            file=out,
            flush=True,
        )

    return take, show


def run(a):
    try:
        import iceoryx2 as iox2
    except ImportError as e:
        raise Failure(
            f"cannot import iceoryx2 ({e}): run with ~/.cache/rrr/venv-iceoryx2-0.10.0/bin/python, which scripts/test.sh creates"
        )
    stop = {"signal": None}

    def on_signal(sig, _frame):
        stop["signal"] = sig

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    csv = None
    if a.csv:
        try:
            csv = open(a.csv, "w", buffering=1 << 20)
        except OSError as e:
            raise Failure(f"--csv {a.csv}: cannot create: {e.strerror}")
        csv.write(header() + "\n")
        take, show = (lambda row: csv.write(row.csv() + "\n")), None
    else:
        take, show = printer(sys.stdout)

    tel = Telemetry(iox2, a.prefix, a.buffer)
    join = Join(take)
    print(f"{PROG}: subscribed to {tel.names[0]} and {tel.names[1]}", file=sys.stderr, flush=True)

    start = time.monotonic()
    end_seen = None
    timed_out = False
    while stop["signal"] is None:
        now = time.monotonic()
        if a.timeout is not None and now - start > a.timeout:
            timed_out = True
            break
        tel.wait(MAX_WAIT_S)
        # The controller first: its message of k usually precedes the plant's.
        tel.drain(tel.controller, join.controller)
        tel.drain(tel.plant, join.plant)
        now = time.monotonic()
        if show is not None:
            show(now)
        if join.end is not None:
            end_seen = end_seen or now
            if join.caught_up() or now - end_seen > DRAIN_S:
                break
    join.settle(True)
    if csv is not None:
        try:
            csv.close()
        except OSError as e:
            raise Failure(f"--csv {a.csv}: cannot write: {e.strerror}")
    elif show is not None:
        show(time.monotonic(), force=True)

    why = (
        f"signal {signal.Signals(stop['signal']).name}" if stop["signal"] is not None
        else "timeout" if timed_out
        else "end of run" + (" (the plant aborted)" if join.end.flags & msgs.FLAG_ABORTED else "")
    )
    end_k = join.end.k if join.end is not None else None
    print(
        f"{PROG}: {why}: {join.rows} rows; {join.plant_samples} plant and "
        f"{join.ctrl_samples} controller samples; end k {end_k}; lost telemetry: "
        f"plant {join.lost_plant}, controller {join.lost_ctrl}",
        file=sys.stderr,
    )
    if timed_out:
        raise Failure(f"--timeout {a.timeout}: no end of run within {a.timeout} s")


def main(argv):
    a = parse_args(argv)
    try:
        run(a)
    except Failure as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # The view piped into `head`: the reader is gone, nothing failed.
        return 0
    except Exception as e:  # an iceoryx2 error mid-run: one line, no traceback
        print(f"{PROG}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
