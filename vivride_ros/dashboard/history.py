"""The dashboard's trend history: bounded in memory, full resolution recently, decimated before.

One row per VIV-state update of a bridge (every ``update_period_s``, 5 s by default)::

    {"t": s, "seq": n, "n": rows merged, "lv": advisory level in force (-1: none),
     "viv": bool, "stale": bool, "ok": sensors with fresh data, "ac": advisory closure amplitude, m,
     "modes": {"<key>": {"a": amplitude_m, "s": amplitude_std_m, "f": frequency_hz,
                         "c": closure_amplitude_m, "cn": closure from the node (else 0.04/f),
                         "k": comfort_amplitude_m, "an": amplitude_now_m,
                         "tc": time_to_closure_s, "tk": time_to_comfort_limit_s, "st": state,
                         "lb": label ("V8 0.328 Hz"), "hot": the mode matters (VIV, near a limit)}}}

Keys are bridge modes (``b<bridge_mode_index>``; the tracks of one bridge mode are merged as
below) and, for tracks without a bridge mode, ``t<track_id>`` (:func:`.model.mode_key_label`).

Rows newer than ``full_res_s`` before the newest row are kept as they came (at most
``max_full_rows`` of them); older rows are merged into buckets of ``bucket_s`` and rows older than
``span_s`` are dropped. So a history holds at most ``max_full_rows + span_s / bucket_s + 1`` rows
whatever the data rate and however long it runs (24 h at 5 s updates: 720 + 1380 rows instead of
17 280).

Merging is an envelope, never an average, so decimation cannot hide an event: per mode the
largest amplitude (with its own frequency and σ, a consistent pair), the smallest limits (closure
and comfort amplitude), the most urgent forecasts, the most severe VIV state, and ``hot`` when
either point was; per row the most restrictive advisory level, and ``stale`` if any merged row
was stale.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from typing import Any

from .views import STATE_SEVERITY

Row = dict[str, Any]


def _min(a: float | None, b: float | None) -> float | None:
    if a is None:
        return b
    if b is None:
        return a
    return min(a, b)


def _max(a: float | None, b: float | None) -> float | None:
    if a is None:
        return b
    if b is None:
        return a
    return max(a, b)


def merge_points(p: dict[str, Any], q: dict[str, Any]) -> dict[str, Any]:
    """Envelope of two points of one track (see the module docstring)."""
    big, small = (p, q) if (p.get("a") or 0.0) >= (q.get("a") or 0.0) else (q, p)
    out = dict(big)
    out["an"] = _max(p.get("an"), q.get("an"))
    for key in ("c", "k", "tc", "tk"):
        out[key] = _min(p.get(key), q.get(key))
    out["cn"] = bool(p.get("cn")) and bool(q.get("cn"))
    out["hot"] = bool(p.get("hot")) or bool(q.get("hot"))
    out["st"] = max(p.get("st", 0), q.get("st", 0), key=lambda s: STATE_SEVERITY.get(s, 0))
    if out.get("a") is None:
        out["a"] = small.get("a")
    return out


def merge_rows(r: Row, s: Row) -> Row:
    """Envelope of two consecutive rows; keeps the earlier row's time."""
    modes = dict(r["modes"])
    for tid, q in s["modes"].items():
        modes[tid] = merge_points(modes[tid], q) if tid in modes else q
    return {"t": r["t"], "seq": max(r["seq"], s["seq"]), "n": r.get("n", 1) + s.get("n", 1),
            "lv": max(r["lv"], s["lv"]), "viv": r["viv"] or s["viv"], "stale": r["stale"] or s["stale"],
            "ok": min(r["ok"], s["ok"]), "ac": _min(r["ac"], s["ac"]), "modes": modes}


class TrendHistory:
    """Bounded, decimated rows in time order (see the module docstring for the bound)."""

    def __init__(self, full_res_s: float = 3600.0, bucket_s: float = 60.0, span_s: float = 86400.0,
                 max_full_rows: int = 2000) -> None:
        if not (full_res_s >= 0 and bucket_s > 0 and span_s > 0 and max_full_rows >= 1):
            raise ValueError("TrendHistory: full_res_s >= 0, bucket_s > 0, span_s > 0, max_full_rows >= 1")
        self.full_res_s = float(full_res_s)
        self.bucket_s = float(bucket_s)
        self.span_s = float(span_s)
        self.max_full_rows = int(max_full_rows)
        self._full: deque[Row] = deque()
        self._coarse: deque[Row] = deque()
        self._seq = 0
        self.epoch = 0  # incremented by clear(): a client holding rows of an old epoch refetches

    @property
    def max_rows(self) -> int:
        """The most rows this history ever holds."""
        if math.isinf(self.span_s):
            return self.max_full_rows  # unbounded span: only the full-resolution cap applies
        return self.max_full_rows + int(math.ceil(self.span_s / self.bucket_s)) + 1

    def __len__(self) -> int:
        return len(self._full) + len(self._coarse)

    def clear(self) -> None:
        self._full.clear()
        self._coarse.clear()
        self.epoch += 1

    @property
    def last_t(self) -> float | None:
        return self._full[-1]["t"] if self._full else (self._coarse[-1]["t"] if self._coarse else None)

    @property
    def first_t(self) -> float | None:
        return self._coarse[0]["t"] if self._coarse else (self._full[0]["t"] if self._full else None)

    def append(self, row: Row) -> Row:
        """Add ``row`` (its ``t`` must not be older than the newest row: it is raised to it)."""
        last = self.last_t
        if last is not None and row["t"] < last:
            row = dict(row, t=last)
        self._seq += 1
        row = dict(row, seq=self._seq, n=row.get("n", 1))
        self._full.append(row)
        newest = row["t"]
        full, coarse = self._full, self._coarse
        if math.isinf(self.span_s):  # review of a whole recording: hard cap only
            while len(full) > self.max_full_rows:
                self._to_coarse(full.popleft())
            while len(coarse) + len(full) > self.max_full_rows and coarse:
                coarse.popleft()
            return row
        while full and (full[0]["t"] < newest - self.full_res_s or len(full) > self.max_full_rows):
            self._to_coarse(full.popleft())
        while coarse and coarse[0]["t"] < newest - self.span_s:
            coarse.popleft()
        return row

    def _to_coarse(self, row: Row) -> None:
        coarse = self._coarse
        if coarse and math.floor(coarse[-1]["t"] / self.bucket_s) == math.floor(row["t"] / self.bucket_s):
            coarse[-1] = merge_rows(coarse[-1], row)
        else:
            coarse.append(row)

    def rows(self, until_t: float | None = None) -> list[Row]:
        """Every row, oldest first (only those at or before ``until_t`` when given)."""
        out = list(self._coarse) + list(self._full)
        if until_t is not None:
            out = [r for r in out if r["t"] <= until_t]
        return out

    def rows_since(self, seq: int) -> list[Row] | None:
        """Full-resolution rows with a sequence number above ``seq``; None when some of them were
        merged away meanwhile (the caller must refetch :meth:`rows`)."""
        full = self._full
        if not full:
            return [] if seq >= self._seq else None
        if seq >= full[-1]["seq"]:
            return []
        if seq < full[0]["seq"] - 1:
            return None
        return [r for r in full if r["seq"] > seq]

    def at(self, t: float) -> Row | None:
        """The newest row at or before ``t``."""
        best = None
        for part in (self._coarse, self._full):
            for r in part:
                if r["t"] <= t:
                    best = r
                else:
                    return best
        return best

    def extend(self, rows: Iterable[Row]) -> None:
        for r in rows:
            self.append(r)
