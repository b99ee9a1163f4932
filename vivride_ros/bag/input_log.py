"""The node's input log (``input_record_file``): every input message as the node received it.

The raw CDR bytes go into an MCAP file with the node clock at receipt as log time, in the order
they arrived, so ``vivride replay`` of the file feeds the pipeline the same messages in the same
order with the same receive times (the stamp plausibility check and the clock offsets use them)
and steps at the same data times: it reproduces the node's advisories. Its channels say so
(:data:`~vivride_ros.bag.mcap_io.ARRIVAL_ORDER_KEY`): a replay reads it in the order written,
not by log time, so where the node's clock went back (a re-play with ``--clock``) the replay
sees it go back too. This is the node's black box: what a
separate recorder beside it takes is a different sample when best-effort input drops messages
(its queues and the node's overflow at different moments).

The node also steps on its own clock when no data-driven step came for two update periods (a
gap in the data: the step reports them stale): each such step is a record of its own on the
reserved channel :data:`CLOCK_STEP_TOPIC` (``builtin_interfaces/msg/Time``, the step time; log
time the same), in arrival order among the messages, so a replay takes the step at the same
point of the stream and time (:func:`~vivride_ros.replay.replay`). Other tools ignore that
channel (``vivride play`` does not publish it; it is no sensor's input); a log without it
replays as before.

A write fault (disk full, file removed) never stops the node: the log stops, the fault is kept
for /diagnostics, and what was written before stays readable (the open chunk is finished at
least every ``flush_period_s``). Memory is bounded by the MCAP chunk size.
"""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Callable
from pathlib import Path

from .cdr_fast import header_stamp_s
from .mcap_io import ARRIVAL_ORDER_KEY, BagWriter
from .qos import StoredQos

#: Finish the open chunk at least this often, s (what a node killed outright can lose).
FLUSH_PERIOD_S = 5.0
#: The reserved channel of the node's steps on its own clock (a hidden ROS name: no node
#: publishes it), and its type: the step time.
CLOCK_STEP_TOPIC = "/_vivride/input_log/clock_step"
CLOCK_STEP_TYPE = "builtin_interfaces/msg/Time"


def clock_step_bytes(t_s: float) -> bytes:
    """The CDR of a ``builtin_interfaces/msg/Time`` of ``t_s`` (s; little-endian CDR: its
    4-byte header, int32 sec, uint32 nanosec)."""
    ns = max(int(round(t_s * 1e9)), 0)
    return b"\x00\x01\x00\x00" + struct.pack("<iI", ns // 10**9, ns % 10**9)


def clock_step_time_s(data: bytes) -> float | None:
    """The step time of a :data:`CLOCK_STEP_TOPIC` record, s (None: not one). A Time's CDR is
    the first field of a Header's, so this is :func:`~vivride_ros.bag.cdr_fast.header_stamp_s`."""
    return header_stamp_s(data)


class InputLogError(Exception):
    """The input log cannot be created (the message names the file and the reason)."""


class InputLog:
    """Write received input messages to ``path`` (an ``.mcap`` file, replaced if it exists)."""

    def __init__(self, path: str | os.PathLike[str], flush_period_s: float = FLUSH_PERIOD_S) -> None:
        self.path = Path(path)
        if self.path.suffix != ".mcap":
            raise InputLogError(f"input_record_file {self.path}: must be an .mcap file")
        try:
            self._writer: BagWriter | None = BagWriter(self.path)
        except OSError as exc:
            raise InputLogError(f"input_record_file {self.path}: cannot be created "
                                f"({exc.strerror or exc})") from None
        self.flush_period_s = flush_period_s
        self._last_flush = time.monotonic()
        self.messages = 0
        self._clock_steps = 0
        #: The write fault that stopped the log ("" while it runs).
        self.fault = ""

    @property
    def running(self) -> bool:
        return self._writer is not None

    def add_topic(self, topic: str, type_name: str, qos: StoredQos) -> None:
        """Declare an input topic (its type, and the QoS the node subscribed with)."""
        if self._writer is not None:  # (in arrival order: a replay reads it as written)
            self._guard(lambda w: w.add_topic(topic, type_name, [qos],
                                              {ARRIVAL_ORDER_KEY: "arrival"}))

    def write(self, topic: str, data: bytes, received_s: float | None) -> None:
        """One message received on ``topic`` at ``received_s`` (node clock, s; None: the node
        clock has not started, as with sim time before /clock: the wall clock is the log time
        and the publish time is 0, which a replay of the log reads as "no receive time", as the
        node had none)."""
        w = self._writer
        if w is None:
            return
        t_ns = max(int(round((received_s if received_s is not None else time.time()) * 1e9)), 0)
        self._guard(lambda w: w.write(topic, data, t_ns, t_ns if received_s is not None else 0))
        if self._writer is None:
            return
        self.messages += 1
        now = time.monotonic()
        if now - self._last_flush >= self.flush_period_s:
            self._last_flush = now
            self._guard(lambda w: w.flush())

    def write_clock_step(self, t_s: float) -> None:
        """The node stepped on its own clock at ``t_s`` (node clock, s): a record on
        :data:`CLOCK_STEP_TOPIC` (declared at the first), log time ``t_s``."""
        if self._writer is None:
            return
        if not self._clock_steps:
            self._guard(lambda w: w.add_topic(CLOCK_STEP_TOPIC, CLOCK_STEP_TYPE, None,
                                              {ARRIVAL_ORDER_KEY: "arrival"}))
            if self._writer is None:
                return
        t_ns = max(int(round(t_s * 1e9)), 0)
        self._guard(lambda w: w.write(CLOCK_STEP_TOPIC, clock_step_bytes(t_s), t_ns, t_ns))
        self._clock_steps += 1

    def close(self) -> None:
        """Finish the file (idempotent; a fault while finishing is kept in ``fault``)."""
        w, self._writer = self._writer, None
        if w is not None:
            try:
                w.close()
            except (OSError, ValueError) as exc:
                self.fault = self.fault or f"finishing failed ({exc})"

    def _guard(self, op: Callable[[BagWriter], object]) -> None:
        assert self._writer is not None
        try:
            op(self._writer)
        except (OSError, ValueError, LookupError) as exc:  # (LookupError: a type without schema)
            self.fault = f"writing failed ({getattr(exc, 'strerror', None) or exc}); input log stopped"
            w, self._writer = self._writer, None
            try:
                w.close()
            except (OSError, ValueError):
                pass
