"""Wind in the catalogue's tables (pure; the catalogue calls these, it computes no wind itself).

* :func:`update_columns` -- an ``updates.parquet`` row's wind: the deck wind over the estimator
  window at the step (:data:`UPDATE_COLUMNS`);
* :func:`event_columns` -- an ``events.parquet`` row's wind: the mean of its full updates'
  deck winds (:func:`~vivride_ros.wind.stats.mean_wind`) and their range (:data:`EVENT_COLUMNS`);
* :class:`WindSamples` -- the anemometers' raw samples of a slice, for the 10-minute statistics
  beside the 10-minute rule in ``baseline.parquet`` (:data:`BASELINE_COLUMNS`).

Every column is NaN without anemometers (or without wind data at that time).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..bag.cdr_fast import decode_stamped_vector_many
from .ingest import MAX_WIND_COMPONENT_MPS
from .stats import WindStats, angle_offset_deg, earth_components, mean_wind, wind_statistics

#: updates.parquet: name -> pyarrow type name
UPDATE_COLUMNS = {"wind_speed_mps": "float64", "wind_direction_deg": "float64",
                  "wind_incidence_deg": "float64", "turbulence_intensity": "float64",
                  "wind_attack_deg": "float64", "lockin_watch": "string"}
#: events.parquet
EVENT_COLUMNS = {"wind_speed_mps": "float64", "wind_direction_deg": "float64",
                 "wind_incidence_deg": "float64", "turbulence_intensity": "float64",
                 "wind_attack_deg": "float64", "wind_speed_min_mps": "float64",
                 "wind_speed_max_mps": "float64", "wind_direction_min_deg": "float64",
                 "wind_direction_max_deg": "float64", "lockin_watch_updates": "int64"}
#: baseline.parquet
BASELINE_COLUMNS = {"wind_speed_mps": "float64", "wind_direction_deg": "float64",
                    "wind_incidence_deg": "float64", "turbulence_intensity": "float64",
                    "wind_attack_deg": "float64", "wind_coverage": "float64"}


def _stats_columns(s: WindStats | None) -> dict[str, float]:
    nan = math.nan
    if s is None or not s.valid:
        return {"wind_speed_mps": nan, "wind_direction_deg": nan, "wind_incidence_deg": nan,
                "turbulence_intensity": nan, "wind_attack_deg": nan}
    return {"wind_speed_mps": float(s.speed_mps), "wind_direction_deg": float(s.direction_deg),
            "wind_incidence_deg": float(s.incidence_deg),
            "turbulence_intensity": float(s.turbulence_intensity),
            "wind_attack_deg": float(s.attack_deg)}


def update_columns(report: Any) -> dict[str, Any]:
    """The wind columns of an update row from the step's
    :class:`~vivride_ros.wind.monitor.WindReport` (None: no anemometers)."""
    out: dict[str, Any] = _stats_columns(None if report is None else report.deck)
    out["lockin_watch"] = "" if report is None else ",".join(w.window.mode for w in report.watches)
    return out


def deck_axis_of(rows: Sequence[Mapping[str, Any]]) -> float | None:
    """The deck axis the rows' incidences were computed with: ``direction - incidence - 90``
    (mod 180) of the first row with both (None: no row has an incidence)."""
    for r in rows:
        d, i = r.get("wind_direction_deg"), r.get("wind_incidence_deg")
        if d is not None and i is not None and math.isfinite(d) and math.isfinite(i):
            return (float(d) - float(i) - 90.0) % 180.0
    return None


#: An event's wind range is taken over its updates at this share of its peak amplitude or more.
LOCKIN_SHARE_OF_PEAK = 0.5


def _row_stats(rows: Sequence[Mapping[str, Any]], averaging_s: float) -> list[WindStats]:
    return [WindStats(averaging_s, 1, 1.0, float(r["wind_speed_mps"]),
                      float(r["wind_direction_deg"]), float(r["wind_incidence_deg"]),
                      float(r["turbulence_intensity"]), math.nan, float(r["wind_attack_deg"]))
            for r in rows if r.get("wind_speed_mps") is not None
            and math.isfinite(r["wind_speed_mps"])]


def event_columns(run: Sequence[Mapping[str, Any]], averaging_s: float = 90.0) -> dict[str, Any]:
    """The wind columns of an event from its full-update rows (:func:`update_columns`' columns
    and ``amplitude_m``): the mean wind over them; the least and largest mean speed, and the
    directions furthest either side of the mean direction, over the updates at
    :data:`LOCKIN_SHARE_OF_PEAK` of the event's peak amplitude or more (the lock-in proper: its
    growth and decay lag the wind by the estimator window, as the window's mean wind does, so
    the two lags cancel there); ``lockin_watch_updates`` how many of its updates had a watch."""
    axis = deck_axis_of(run)
    mean = mean_wind(_row_stats(run, averaging_s), axis, averaging_s)
    out: dict[str, Any] = _stats_columns(mean)
    amps = [float(r.get("amplitude_m", math.nan)) for r in run]
    peak = max((a for a in amps if math.isfinite(a)), default=math.nan)
    core = [r for r, a in zip(run, amps) if a >= LOCKIN_SHARE_OF_PEAK * peak] or list(run)
    stats = _row_stats(core, averaging_s)
    speeds = [s.speed_mps for s in stats]
    dirs = np.array([s.direction_deg for s in stats if math.isfinite(s.direction_deg)])
    out["wind_speed_min_mps"] = min(speeds) if speeds else math.nan
    out["wind_speed_max_mps"] = max(speeds) if speeds else math.nan
    if dirs.size and math.isfinite(mean.direction_deg):
        off = angle_offset_deg(dirs, mean.direction_deg)
        out["wind_direction_min_deg"] = float((mean.direction_deg + np.min(off)) % 360.0)
        out["wind_direction_max_deg"] = float((mean.direction_deg + np.max(off)) % 360.0)
    else:
        out["wind_direction_min_deg"] = out["wind_direction_max_deg"] = math.nan
    out["lockin_watch_updates"] = sum(1 for r in run if r.get("lockin_watch"))
    return out


class WindSamples:
    """The anemometers' samples of the messages seen (``monitor``: the pipeline's
    :class:`~vivride_ros.wind.monitor.WindMonitor`, whose topics, frames and deck axis are
    used; None: none), for statistics over any stretch (:meth:`columns`). Messages that do not
    decode, implausible components and repeated stamps are left out (the pipeline counts
    them)."""

    def __init__(self, monitor: Any) -> None:
        self.monitor = monitor
        self._parts: dict[str, list[np.ndarray]] = {}  # id -> [(n, 4) t, east, north, up]
        self._joined: set[str] = set()  # ids whose parts are one array in stamp order
        self._pending: dict[str, tuple[str, list[Any]]] = {}  # id -> (type, messages to decode)

    def take(self, topic: str, type_name: str, datas: Sequence[bytes] | np.ndarray) -> bool:
        """The messages ``datas`` of ``topic`` (a list of bytes or a chunk's rows), decoded
        together later; whether the topic is an anemometer's (else nothing is taken)."""
        if self.monitor is None:
            return False
        a = self.monitor.input.by_topic.get(topic)
        if a is None:
            return False
        pend = self._pending.setdefault(a.config.id, (type_name, []))[1]
        if isinstance(datas, np.ndarray):
            pend.append(datas)
        else:
            pend.extend(datas)
        if len(pend) >= 4096:
            self._decode(a.config.id)
        return True

    def _decode(self, aid: str) -> None:
        """The pending messages of anemometer ``aid`` as samples."""
        type_name, pend = self._pending.pop(aid, ("", []))
        if not pend:
            return
        a = self.monitor.input.anemometers[aid]
        rows = [d for d in pend if isinstance(d, np.ndarray)]
        singles = [d for d in pend if not isinstance(d, np.ndarray)]
        for datas in [*rows, singles] if singles else rows:
            try:
                batch, _ = decode_stamped_vector_many(datas, type_name.rsplit("/", 1)[-1])
            except ValueError:
                continue
            v = batch.accel
            ok = np.isfinite(v).all(axis=1) & (np.abs(v) <= MAX_WIND_COMPONENT_MPS).all(axis=1)
            t = batch.stamp_ns[ok].astype(np.float64) * 1e-9
            e, n, u = earth_components(v[ok, 0], v[ok, 1], v[ok, 2], a.config.azimuth_deg)
            self._parts.setdefault(aid, []).append(np.column_stack([t, e, n, u]))
            self._joined.discard(aid)

    def columns(self, t0_s: float, t1_s: float) -> dict[str, float]:
        """The deck wind over the samples stamped in [t0_s, t1_s) (:data:`BASELINE_COLUMNS`)."""
        per = []
        axis = self.monitor.deck_axis_azimuth_deg if self.monitor is not None else None
        for aid in list(self._pending):
            self._decode(aid)
        for aid, parts in self._parts.items():
            if aid not in self._joined:
                x = np.concatenate(parts)
                if x.shape[0] > 1 and not (np.diff(x[:, 0]) > 0).all():  # stamp order, once each
                    _, idx = np.unique(x[:, 0], return_index=True)
                    x = x[idx]
                parts[:] = [x]
                self._joined.add(aid)
            x = parts[0]
            lo, hi = np.searchsorted(x[:, 0], [t0_s, t1_s], side="left")
            if hi > lo:
                per.append(wind_statistics(x[lo:hi, 0], x[lo:hi, 1], x[lo:hi, 2], x[lo:hi, 3],
                                           t1_s - t0_s, axis))
        deck = mean_wind(per, axis, t1_s - t0_s)
        out = _stats_columns(deck)
        out["wind_coverage"] = float(deck.coverage) if per else 0.0
        return out
