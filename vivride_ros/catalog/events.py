"""Events from the update rows and the event rows: one row per VIV event of one component (pure;
shared by the catalogue and its tests' and bench's sequential reference).

An event is one track's stretch around a declaration (:mod:`.steps`): its ``start_unix_s`` and
``end_unix_s`` are when the component's amplitude first and last stood above the VIV gate, with
hindsight; ``declared_unix_s`` and ``released_unix_s`` when the live classifier declared it and
released it. A switch from one mode to another is two events. The traffic restriction (every
SPEED_LIMIT and CLOSURE step) is split between the events, never shared: each restricted step
goes to one event (below), so the sums over the events are the catalogue's restricted time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..wind.tables import event_columns

_RESTRICTED = ("SPEED_LIMIT", "CLOSURE")
_LEVEL_RANK = {"NONE": -1, "NORMAL": 0, "SPEED_LIMIT": 1, "CLOSURE": 2}


def step_durations_s(times_s: np.ndarray, update_s: float) -> np.ndarray:
    """How long each step's advisory lasts: until the next step, at most one update period (a
    gap in the data is not time under any level); the last step 0."""
    if not len(times_s):
        return np.zeros(0)
    return np.minimum(np.diff(times_s, append=times_s[-1]), update_s)


def restricted_time_s(rows: Sequence[dict[str, Any]], update_s: float) -> dict[str, float]:
    """The time under SPEED_LIMIT and under CLOSURE over all steps, s (the README's DuckDB
    query's sum)."""
    times = np.array([r["time_unix_s"] for r in rows], dtype=float)
    dur = step_durations_s(times, update_s)
    return {lvl: float(sum(d for d, r in zip(dur, rows) if r["level"] == lvl))
            for lvl in _RESTRICTED}


def _events_of(event_rows: Sequence[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    """The event rows grouped by event (key: first declaration, rank), in time order."""
    by_key: dict[tuple[float, int], list[dict[str, Any]]] = {}
    for r in event_rows:
        by_key.setdefault((r["declared_unix_s"], r["rank"]), []).append(r)
    return [sorted(v, key=lambda r: r["time_unix_s"]) for v in by_key.values()]


def extract_events(rows: Sequence[dict[str, Any]], event_rows: Sequence[dict[str, Any]],
                   vehicles: Sequence[str], update_s: float, window_s: float = 90.0,
                   match_hz: float = 0.012,
                   files: Sequence[tuple[str, float, float]] = ()) -> list[dict[str, Any]]:
    """Events from time-ordered update rows (:func:`~vivride_ros.catalog.steps.row_of`) and
    event rows (:class:`~vivride_ros.catalog.steps.EventTracks`), ordered by start.

    Times: an estimate at an update is of the estimator window before it (``window_s``), so an
    update's gate judgement is dated at the window's centre, the update time - ``window_s``/2:
    ``start_unix_s`` for the first update above the gate, ``end_unix_s`` for the last one (on
    the step grid). ``declared_unix_s`` is the update at which the track left QUIET (the live
    event's start), ``released_unix_s`` the first full update after its last VIV update (NaN
    while it is still VIV when the data ends). ``frequency_hz`` is the median of the track's
    over its rows, the peak its largest amplitude (mode, and OVTV and MSI per vehicle of the
    update row at that time); ``updates`` counts the full updates classified VIV.

    Restriction: every stretch of SPEED_LIMIT/CLOSURE steps that overlaps events' spans
    [start, end] (the safety path may restrict before the classification, the hold after it) is
    split between them step by step: a step goes to the event whose frequency is within
    ``match_hz`` of the advisory's (the component the advisory is about), then to one whose span
    holds the step, then to the nearest in time, then to the earlier. A step lasts until the
    next step, at most one update period. ``overlap_s`` is how long the event's span ran at the
    same time as another's. ``files``: (path, first, last unix s) spans of data (one file may
    have several); an event's sources are the files holding data of its first to its last
    window above the gate. Its wind is the mean of the deck winds of the full updates of its
    rows, the lock-in's range over those at half its peak amplitude or more (the track's
    amplitudes: :func:`~vivride_ros.wind.tables.event_columns`; NaN without anemometers).
    """
    half = 0.5 * window_s
    groups = _events_of(event_rows)
    full_times = np.array([r["time_unix_s"] for r in rows if r["full_update"]], dtype=float)
    by_time = {r["time_unix_s"]: r for r in rows if r["full_update"]}
    spans: list[dict[str, Any]] = []
    for g in groups:
        above = [r for r in g if r["above_gate"]]
        viv = [r for r in g if r["is_viv"]]
        start = g[0]["gate_since_unix_s"] - half
        end = (above[-1]["time_unix_s"] if above else g[0]["declared_unix_s"]) - half
        released = math.nan
        if viv:
            k = int(np.searchsorted(full_times, viv[-1]["time_unix_s"], side="right"))
            if k < len(full_times):
                released = float(full_times[k])
        span = [r for r in g if r["time_unix_s"] - half <= end]  # declaration .. last above
        amps = np.array([r["amplitude_m"] for r in span], dtype=float)
        peak = span[int(np.nanargmax(amps))] if np.isfinite(amps).any() else span[0]
        spans.append({"start": float(start), "end": float(end), "rows": span, "peak": peak,
                      "declared": float(g[0]["declared_unix_s"]), "released": released,
                      "rank": g[0]["rank"], "updates": len(viv),
                      "frequency": float(np.nanmedian([r["frequency_hz"] for r in g]))})
    spans.sort(key=lambda s: (s["start"], s["declared"], s["rank"]))
    owner = _split_restriction(rows, spans, update_s, match_hz)
    times = np.array([r["time_unix_s"] for r in rows], dtype=float)
    dur = step_durations_s(times, update_s)
    events = []
    for k, s in enumerate(spans):
        mine = np.flatnonzero(owner == k)
        levels = [rows[i]["level"] for i in mine]
        bands = [(rows[i]["max_speed_kmh"] - rows[i]["min_speed_kmh"], rows[i]["min_speed_kmh"],
                  rows[i]["max_speed_kmh"]) for i in mine if rows[i]["level"] == "SPEED_LIMIT"]
        tight = min(bands) if bands else (math.nan, math.nan, math.nan)
        peak = s["peak"]
        amps = [r["amplitude_m"] for r in s["rows"]]
        ev: dict[str, Any] = {
            "event_id": k + 1,
            "start_unix_s": s["start"],
            "end_unix_s": s["end"],
            "duration_s": s["end"] - s["start"],
            "declared_unix_s": s["declared"],
            "released_unix_s": s["released"],
            "frequency_hz": s["frequency"],
            "bridge_mode_index": int(peak["bridge_mode_index"]),
            "peak_time_unix_s": float(peak["time_unix_s"]),
            "peak_amplitude_m": float(peak["amplitude_m"]),
            "mean_amplitude_m": float(np.nanmean(amps)),
            "updates": s["updates"],
            "max_level": max(levels + ["NORMAL"], key=_LEVEL_RANK.__getitem__),
            "speed_limit_s": float(sum(dur[i] for i in mine if rows[i]["level"] == "SPEED_LIMIT")),
            "closure_s": float(sum(dur[i] for i in mine if rows[i]["level"] == "CLOSURE")),
            "overlap_s": _overlap_s(k, spans),
            "tightest_min_speed_kmh": float(tight[1]),
            "tightest_max_speed_kmh": float(tight[2]),
        }
        at_peak = by_time.get(peak["time_unix_s"], {})
        # the mean wind over the event (NaN: no anemometers): the update rows' deck winds at
        # the event's rows, with the event's own (track) amplitudes
        ev.update(event_columns([{**by_time.get(r["time_unix_s"], {}),
                                  "amplitude_m": r["amplitude_m"]} for r in s["rows"]]))
        for v in vehicles:
            ev[f"{v}_ovtv_at_peak"] = float(at_peak.get(f"{v}_ovtv", math.nan))
            ev[f"{v}_msi_percent_at_peak"] = float(at_peak.get(f"{v}_msi_percent", math.nan))
        lo, hi = s["start"] - half, s["end"] + half
        ev["source_files"] = list(dict.fromkeys(p for p, a, b in files if b >= lo and a <= hi))
        events.append(ev)
    return events


def _split_restriction(rows: Sequence[dict[str, Any]], spans: Sequence[dict[str, Any]],
                       update_s: float, match_hz: float) -> np.ndarray:
    """For each step, the index of the event its restriction goes to (-1: none; see
    :func:`extract_events`)."""
    n = len(rows)
    owner = np.full(n, -1, dtype=int)
    if not spans:
        return owner
    restricted = np.array([r["level"] in _RESTRICTED for r in rows], dtype=bool)
    times = np.array([r["time_unix_s"] for r in rows], dtype=float)
    i = 0
    while i < n:
        if not restricted[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and restricted[j + 1]:
            j += 1
        lo, hi = times[i], times[j]
        cands = [k for k, s in enumerate(spans) if s["start"] <= hi and s["end"] >= lo]
        for m in range(i, j + 1):
            t, f = times[m], rows[m]["advisory_frequency_hz"]
            if not cands:
                break
            owner[m] = min(cands, key=lambda k: (
                not (abs(f - spans[k]["frequency"]) <= match_hz),
                not (spans[k]["start"] <= t <= spans[k]["end"]),
                max(spans[k]["start"] - t, t - spans[k]["end"], 0.0), k))
        i = j + 1
    return owner


def _overlap_s(k: int, spans: Sequence[dict[str, Any]]) -> float:
    """How long span ``k`` ran at the same time as any other (the length of its intersection
    with the union of the others), s."""
    a, b = spans[k]["start"], spans[k]["end"]
    parts = sorted((max(a, s["start"]), min(b, s["end"])) for j, s in enumerate(spans)
                   if j != k and s["start"] < b and s["end"] > a)
    total, cur = 0.0, -math.inf
    for lo, hi in parts:
        lo = max(lo, cur)
        if hi > lo:
            total += hi - lo
            cur = hi
    return total
