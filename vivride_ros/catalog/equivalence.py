"""The catalogue's equivalence rule (issue 22): when a catalogue computed in slices counts as
the catalogue of one sequential replay of the whole archive. Used by the tests and
``bench/bench_catalog.py``.

The tracks' Kalman filters forget their start only geometrically, so after a warm-up the
slices' estimates agree with the sequential replay's to about 1e-7 relative, not to the bit
(README: the archive catalogue). The rule:

- **events** identical: the same number, the same boundaries to the step (``start_unix_s``,
  ``end_unix_s``, ``declared_unix_s``, ``released_unix_s``, ``peak_time_unix_s``: equal), the same
  levels, bands, modes, update counts, restriction and overlap times and source files; peak
  amplitude and frequency within :data:`PEAK_REL_TOL` relative; the other floats (mean
  amplitude, OVTV and MSI at the peak) within the rows' tolerance;
- every **update row**: the same step (time, kind) and the same level, state, mode and flags;
  every float within :data:`ROW_REL_TOL` relative, or :data:`ROW_ABS_TOL` absolute near zero;
- ``--slice-s inf`` (one task from the archive's start) is exact, bit for bit
  (:attr:`Comparison.exact`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

ROW_REL_TOL = 1e-6
ROW_ABS_TOL = 1e-12
PEAK_REL_TOL = 1e-9

#: Event fields compared exactly (times on the step grid, levels, bands, counts, sums of steps).
EVENT_EXACT = ("start_unix_s", "end_unix_s", "duration_s", "declared_unix_s", "released_unix_s",
               "peak_time_unix_s", "bridge_mode_index", "updates", "max_level", "speed_limit_s",
               "closure_s", "overlap_s", "tightest_min_speed_kmh", "tightest_max_speed_kmh",
               "source_files", "event_id")
#: Event fields within :data:`PEAK_REL_TOL`.
EVENT_PEAK = ("peak_amplitude_m", "frequency_hz")


def _rel(a: float, b: float) -> float:
    """|a - b| relative to the larger magnitude (0 when equal, NaN equal to NaN; inf when only
    one is NaN)."""
    if math.isnan(a) or math.isnan(b):
        return 0.0 if math.isnan(a) and math.isnan(b) else math.inf
    if a == b:
        return 0.0
    return abs(a - b) / max(abs(a), abs(b))


def _close(a: float, b: float, rel: float, abs_tol: float = 0.0) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return a == b or abs(a - b) <= max(rel * max(abs(a), abs(b)), abs_tol)


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


@dataclass
class Comparison:
    """How a catalogue's rows and events compare with a sequential replay's."""

    rows_ref: int = 0
    rows: int = 0
    exact_rows: int = 0  # rows equal bit for bit
    worst_row_rel: float = 0.0  # largest relative float difference over the rows
    events_ref: int = 0
    events: int = 0
    exact_events: int = 0
    worst_peak_rel: float = 0.0  # largest relative difference of peak amplitude and frequency
    failures: list[str] = field(default_factory=list)  # where the rule does not hold (first 10)

    @property
    def ok(self) -> bool:
        """The equivalence rule holds."""
        return not self.failures

    @property
    def exact(self) -> bool:
        """Every row and every event bit for bit (``--slice-s inf``)."""
        return (self.ok and self.exact_rows == self.rows_ref == self.rows
                and self.exact_events == self.events_ref == self.events)

    def describe(self) -> str:
        return (f"rule {'holds' if self.ok else 'FAILS'}: {self.exact_rows} of {self.rows_ref} "
                f"rows bit for bit (largest relative difference {self.worst_row_rel:.1e}), "
                f"{self.events} events against {self.events_ref} ({self.exact_events} bit for "
                f"bit, peaks within {self.worst_peak_rel:.1e})"
                + ("" if self.ok else "; " + "; ".join(self.failures)))


def compare(ref_rows: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]],
            ref_events: Sequence[dict[str, Any]], events: Sequence[dict[str, Any]]) -> Comparison:
    """Check the equivalence rule of a catalogue (``rows``, ``events``) against one sequential
    replay's (``ref_rows``, ``ref_events``)."""
    c = Comparison(len(ref_rows), len(rows), events_ref=len(ref_events), events=len(events))

    def fail(what: str) -> None:
        if len(c.failures) < 10:
            c.failures.append(what)

    if len(rows) != len(ref_rows):
        fail(f"{len(rows)} update rows against {len(ref_rows)}")
    for a, b in zip(ref_rows, rows):
        exact = True
        for k, x in a.items():
            y = b.get(k)
            if isinstance(x, float) and isinstance(y, float) and k != "time_unix_s":
                d = _rel(x, y)
                if d:
                    exact = False
                    c.worst_row_rel = max(c.worst_row_rel, d)
                    if not _close(x, y, ROW_REL_TOL, ROW_ABS_TOL):
                        fail(f"row {a['time_unix_s']:.1f}: {k} {x!r} against {y!r}")
            elif not _equal(x, y):
                exact = False
                fail(f"row {a['time_unix_s']:.1f}: {k} {x!r} against {y!r}")
        c.exact_rows += exact
    if len(events) != len(ref_events):
        fail(f"{len(events)} events against {len(ref_events)}")
    for a, b in zip(ref_events, events):
        exact = True
        for k, x in a.items():
            y = b.get(k)
            if k in EVENT_EXACT or not isinstance(x, float):
                ok = _equal(x, y)
            elif k in EVENT_PEAK:
                d = _rel(x, y)
                c.worst_peak_rel = max(c.worst_peak_rel, d)
                ok = d <= PEAK_REL_TOL
            else:
                ok = _close(x, y, ROW_REL_TOL, ROW_ABS_TOL)
            if not ok:
                fail(f"event {a['event_id']}: {k} {x!r} against {y!r}")
            exact = exact and _equal(x, y)
        c.exact_events += exact
    return c
