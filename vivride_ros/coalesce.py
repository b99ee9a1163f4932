"""Samples held by the pipeline between two steps, per sensor, before the tracker gets them
(pure, no ROS): a run of blocks that continue each other, and the timestamped samples of
per-sample messages (sensor_msgs/Imu, geometry_msgs/AccelStamped).

The tracker gets one call per sensor and step instead of one per message (issue 11); the
samples and their order are those of the messages, so what the tracker sees does not depend on
how they were batched (live one message at a time, offline a chunk at a time).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["BlockRun", "ImuRun", "decode_raw_samples", "COALESCE_MAX"]

#: Most samples coalesced per sensor before they are handed to the tracker.
COALESCE_MAX = 1 << 16


def decode_raw_samples(raw: bytes, kind: tuple[Any, int, int]) -> np.ndarray:
    """The vertical samples of serialized blocks' raw sample bytes; ``kind`` = (dtype, axes,
    vertical index) of their layout."""
    dtype, n_axes, vi = kind
    x = np.frombuffer(raw, dtype=dtype)
    if n_axes > 1:
        x = x.reshape(-1, n_axes)[:, vi]
    return np.ascontiguousarray(x, dtype=np.float64)


@dataclass
class BlockRun:
    """Blocks of one sensor that continue each other exactly (same rate, each starting where
    the last ended): ``n`` samples from ``t0_s`` at ``fs_hz``. ``parts``: arrays of samples
    (``kind`` None) or serialized blocks' raw sample bytes of one layout (``kind``: see
    :func:`decode_raw_samples`), decoded once for the whole run."""

    t0_s: float
    fs_hz: float
    parts: list[Any]
    n: int
    kind: tuple[Any, int, int] | None

    def extend(self, t0_s: float, fs_hz: float, part: Any, n: int,
               kind: tuple[Any, int, int] | None) -> bool:
        """Add a block of ``n`` samples from ``t0_s`` at ``fs_hz`` (``part`` of ``kind``) when
        it continues the run: its first sample within half a sample period of the run's next,
        at the same rate, the run below :data:`COALESCE_MAX`. False (nothing added) when it
        does not. A run of two kinds (two layouts, or arrays and bytes) holds arrays from
        then on. (One call per block: the hot path of block ingest.)"""
        fs = self.fs_hz
        if not (fs == fs_hz and abs(t0_s - (self.t0_s + self.n / fs)) <= 0.5 / fs_hz
                and self.n < COALESCE_MAX):
            return False
        if self.kind != kind:
            if self.kind is not None:
                self.parts, self.kind = [self.samples()], None
            if kind is not None:
                part = decode_raw_samples(part, kind)
        self.parts.append(part)
        self.n += n
        return True

    def samples(self) -> np.ndarray:
        """The run's vertical samples: the arrays concatenated, or the raw parts decoded at
        once (the same values as decoding each block)."""
        parts = self.parts
        if self.kind is None:
            return parts[0] if len(parts) == 1 else np.concatenate(parts)
        return decode_raw_samples(parts[0] if len(parts) == 1 else b"".join(parts), self.kind)


@dataclass
class ImuRun:
    """Timestamped samples of one sensor in arrival order: arrays of many (a batch of
    messages) and single ones (one message), kept apart until :meth:`take` so that neither is
    converted sample by sample."""

    t_parts: list[np.ndarray] = field(default_factory=list)
    v_parts: list[np.ndarray] = field(default_factory=list)
    t_one: list[float] = field(default_factory=list)
    v_one: list[float] = field(default_factory=list)

    def add_one(self, t_s: float, value: float) -> None:
        """One sample (stamp, s; value)."""
        self.t_one.append(t_s)
        self.v_one.append(value)

    def add_many(self, t_s: np.ndarray, values: np.ndarray) -> None:
        """Samples (float arrays of equal length), after those held."""
        if self.t_one:
            self._close_ones()
        if t_s.size:  # (copies: the caller's arrays may change after the call)
            self.t_parts.append(np.array(t_s, dtype=float))
            self.v_parts.append(np.array(values, dtype=float))

    def _close_ones(self) -> None:
        self.t_parts.append(np.asarray(self.t_one, dtype=float))
        self.v_parts.append(np.asarray(self.v_one, dtype=float))
        self.t_one, self.v_one = [], []

    def take(self) -> tuple[np.ndarray, np.ndarray] | None:
        """All samples held as (stamps, values) float arrays in arrival order (None: none);
        the run is empty afterwards."""
        if self.t_one:
            self._close_ones()
        if not self.t_parts:
            return None
        tp, vp = self.t_parts, self.v_parts
        self.t_parts, self.v_parts = [], []
        if len(tp) == 1:
            return tp[0], vp[0]
        return np.concatenate(tp), np.concatenate(vp)
