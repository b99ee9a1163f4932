"""Events from the update rows: one row per VIV event (pure; shared by the catalogue and its
tests' sequential reference)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..wind.tables import event_columns

_RESTRICTED = ("SPEED_LIMIT", "CLOSURE")
_LEVEL_RANK = {"NONE": -1, "NORMAL": 0, "SPEED_LIMIT": 1, "CLOSURE": 2}


def extract_events(rows: Sequence[dict[str, Any]], vehicles: Sequence[str], update_s: float,
                   files: Sequence[tuple[str, float, float]] = (),
                   window_s: float = 90.0) -> list[dict[str, Any]]:
    """Events from time-ordered update rows (see :func:`~vivride_ros.catalog.tasks.row_of`).

    An event is a maximal run of full updates classified VIV (``is_viv``) less than two update
    periods apart. Its frequency is the median of the dominant track's frequency over the run,
    its peak the largest dominant amplitude (mode, OVTV and MSI per vehicle at that update).
    Its traffic restriction is every stretch of SPEED_LIMIT/CLOSURE steps that overlaps the run
    (the safety path may restrict before the classification, the hold after it); a step lasts
    until the next step, at most one update period. ``files``: (path, first, last unix s); an
    event's sources are the files holding data of [start - window_s, end]. Its wind is the mean
    of the run's deck winds (:func:`~vivride_ros.wind.tables.event_columns`).
    """
    full = [r for r in rows if r["full_update"]]
    runs: list[list[dict[str, Any]]] = []
    prev_viv, prev_t = False, -math.inf
    for r in full:
        t = r["time_unix_s"]
        if r["is_viv"] and prev_viv and t - prev_t < 2 * update_s - 1e-6:
            runs[-1].append(r)
        elif r["is_viv"]:
            runs.append([r])
        prev_viv, prev_t = bool(r["is_viv"]), t
    times = np.array([r["time_unix_s"] for r in rows])
    dur = np.minimum(np.diff(times, append=times[-1] if len(times) else 0.0), update_s) \
        if len(times) else np.zeros(0)
    restricted = np.array([r["level"] in _RESTRICTED for r in rows], dtype=bool)
    events = []
    for k, run in enumerate(runs, start=1):
        start, end = run[0]["time_unix_s"], run[-1]["time_unix_s"]
        i0 = int(np.searchsorted(times, start, side="left"))
        i1 = int(np.searchsorted(times, end, side="right"))
        while i0 > 0 and restricted[i0 - 1]:
            i0 -= 1
        while i1 < len(rows) and restricted[i1]:
            i1 += 1
        span = range(i0, i1)
        levels = [rows[i]["level"] for i in span]
        speed_s = float(sum(dur[i] for i in span if rows[i]["level"] == "SPEED_LIMIT"))
        closure_s = float(sum(dur[i] for i in span if rows[i]["level"] == "CLOSURE"))
        bands = [(rows[i]["max_speed_kmh"] - rows[i]["min_speed_kmh"], rows[i]["min_speed_kmh"],
                  rows[i]["max_speed_kmh"]) for i in span if rows[i]["level"] == "SPEED_LIMIT"]
        tight = min(bands) if bands else (math.nan, math.nan, math.nan)
        amps = np.array([r["amplitude_m"] for r in run])
        peak = run[int(np.nanargmax(amps))] if np.isfinite(amps).any() else run[0]
        ev: dict[str, Any] = {
            "event_id": k,
            "start_unix_s": float(start),
            "end_unix_s": float(end),
            "duration_s": float(end - start),
            "frequency_hz": float(np.nanmedian([r["frequency_hz"] for r in run])),
            "bridge_mode_index": int(peak["bridge_mode_index"]),
            "peak_time_unix_s": float(peak["time_unix_s"]),
            "peak_amplitude_m": float(peak["amplitude_m"]),
            "mean_amplitude_m": float(np.nanmean(amps)),
            "updates": len(run),
            "max_level": max(levels + ["NORMAL"], key=_LEVEL_RANK.__getitem__),
            "speed_limit_s": speed_s,
            "closure_s": closure_s,
            "tightest_min_speed_kmh": float(tight[1]),
            "tightest_max_speed_kmh": float(tight[2]),
        }
        ev.update(event_columns(run))  # the mean wind over the event (NaN: no anemometers)
        for v in vehicles:
            ev[f"{v}_ovtv_at_peak"] = float(peak[f"{v}_ovtv"])
            ev[f"{v}_msi_percent_at_peak"] = float(peak[f"{v}_msi_percent"])
        ev["source_files"] = [p for p, a, b in files if b >= start - window_s and a <= end]
        events.append(ev)
    return events
