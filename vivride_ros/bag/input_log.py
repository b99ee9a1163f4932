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

A write fault (disk full, file removed) never stops the node: the log stops, the fault is kept
for /diagnostics, and what was written before stays readable (the open chunk is finished at
least every ``flush_period_s``). Memory is bounded by the MCAP chunk size.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

from .mcap_io import ARRIVAL_ORDER_KEY, BagWriter
from .qos import StoredQos

#: Finish the open chunk at least this often, s (what a node killed outright can lose).
FLUSH_PERIOD_S = 5.0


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
