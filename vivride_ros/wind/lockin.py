"""Lock-in windows: per bridge mode, the wind-speed band and direction sector where VIV has
occurred, configured (``lockin_file``) or learned from catalogue events (``vivride lockin-map``).

The file (written by :func:`dump_lockin_yaml`, read by :func:`load_lockin_file`)::

    # deck_axis_azimuth_deg: the bridge axis the incidences were computed with (or null)
    deck_axis_azimuth_deg: 8.0
    windows:
      - mode: V8                 # a mode name of the bridge file
        speed_min_mps: 7.1       # mean wind speed band, m/s (estimator-window means)
        speed_max_mps: 8.7
        sector_start_deg: 262    # direction sector (from, clockwise from north): clockwise
        sector_end_deg: 294      #   from start to end (it may wrap through north)
        turbulence_intensity_max: 0.12   # optional: above it, not a lock-in wind
        # the counts behind a learned window (optional in a configured one)
        events: 6
        updates: 812
        viv_hours: 1.13
        peak_amplitude_m: 0.071

A window holds the wind when its mean speed lies in the band, its direction in the sector and
(when given) its turbulence intensity at most the maximum.

**Learning** (:func:`learn_windows`): the events of each mode with a wind are grouped by their
mean direction (a new group where consecutive directions, in circular order, lie more than
``sector_gap_deg`` apart) and within a group by their speed (more than ``speed_gap_mps``
between the speed ranges); each group of at least ``min_events`` events is a window: the
envelope of the wind its events saw while VIV (the band from their least to their largest
estimator-window mean speed, the sector from their directions' least to largest offset about
the group's mean direction), with the counts. A group of fewer events makes no window; events
without a wind or a mode are counted and left out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import (ConfigError, check_unknown_keys, get_list, get_number, get_str, load_yaml,
                      require_mapping)
from ..untrusted import quote
from .stats import WindStats, angle_offset_deg

#: Most windows in one file.
MAX_WINDOWS = 256
#: Narrowest sector a learned window gets, deg (one event, or events from one direction).
MIN_SECTOR_DEG = 2.0

_WINDOW_KEYS = ("mode", "speed_min_mps", "speed_max_mps", "sector_start_deg", "sector_end_deg",
                "turbulence_intensity_max", "events", "updates", "viv_hours", "peak_amplitude_m")


@dataclass(frozen=True)
class LockinWindow:
    """One mode's lock-in window (see the module docstring); ``mode_index`` into the bridge
    file's modes. The counts are those behind a learned window (0 / NaN when configured)."""

    mode: str
    mode_index: int
    speed_min_mps: float
    speed_max_mps: float
    sector_start_deg: float
    sector_end_deg: float
    turbulence_intensity_max: float = math.inf
    events: int = 0
    updates: int = 0
    viv_hours: float = 0.0
    peak_amplitude_m: float = math.nan

    @property
    def sector_width_deg(self) -> float:
        """Width of the sector, clockwise from its start to its end, deg (0, 360]."""
        w = (self.sector_end_deg - self.sector_start_deg) % 360.0
        return 360.0 if w == 0.0 else w

    def in_sector(self, direction_deg: float) -> bool:
        return math.isfinite(direction_deg) and \
            (direction_deg - self.sector_start_deg) % 360.0 <= self.sector_width_deg

    def contains(self, wind: WindStats) -> bool:
        """Whether the wind (valid, not calm) lies in the window."""
        return (wind.valid and self.speed_min_mps <= wind.speed_mps <= self.speed_max_mps
                and self.in_sector(wind.direction_deg)
                and not wind.turbulence_intensity > self.turbulence_intensity_max)

    def describe(self) -> str:
        """``V8: 7.1-8.7 m/s from 262-294 deg``."""
        return (f"{self.mode}: {self.speed_min_mps:.1f}-{self.speed_max_mps:.1f} m/s from "
                f"{self.sector_start_deg:.0f}-{self.sector_end_deg:.0f} deg")


@dataclass(frozen=True)
class LockinMap:
    """The lock-in windows of a bridge (any number per mode); ``deck_axis_azimuth_deg`` the
    axis the learned incidences were computed with (None: unknown)."""

    windows: tuple[LockinWindow, ...] = ()
    deck_axis_azimuth_deg: float | None = None

    def holding(self, wind: WindStats) -> tuple[LockinWindow, ...]:
        """The windows that hold ``wind``."""
        return tuple(w for w in self.windows if w.contains(wind))


def lockin_from_mapping(data: Any, ctx: str, mode_names: Sequence[str]) -> LockinMap:
    """Validate a lock-in file's mapping; errors name ``ctx`` and the key."""
    d = require_mapping(data, ctx)
    check_unknown_keys(d, ("windows", "deck_axis_azimuth_deg", "learned_from"), ctx)
    axis = None
    if d.get("deck_axis_azimuth_deg") is not None:
        axis = get_number(d, "deck_axis_azimuth_deg", ctx, ge=0.0, lt=360.0)
    items = get_list(d, "windows", ctx)
    if len(items) > MAX_WINDOWS:
        raise ConfigError(f"{ctx}: windows: lists {len(items)}, at most {MAX_WINDOWS} allowed")
    out = []
    for i, item in enumerate(items):
        where = f"{ctx}: windows[{i}]"
        w = require_mapping(item, where)
        check_unknown_keys(w, _WINDOW_KEYS, where)
        mode = get_str(w, "mode", where)
        if mode not in mode_names:
            raise ConfigError(f"{where}.mode: {quote(mode)} is not a mode of the bridge file "
                              f"(its modes: {', '.join(mode_names)})")
        lo = get_number(w, "speed_min_mps", where, ge=0.0, le=100.0)
        hi = get_number(w, "speed_max_mps", where, ge=0.0, le=100.0)
        if not hi > lo:
            raise ConfigError(f"{where}.speed_max_mps: must be > speed_min_mps ({lo:g}), "
                              f"got {hi:g}")
        start = get_number(w, "sector_start_deg", where, ge=0.0, lt=360.0)
        end = get_number(w, "sector_end_deg", where, ge=0.0, le=360.0)
        ti = math.inf
        if w.get("turbulence_intensity_max") is not None:
            ti = get_number(w, "turbulence_intensity_max", where, gt=0.0, le=2.0)
        counts: dict[str, Any] = {}
        for key in ("events", "updates"):
            if key in w:
                v = get_number(w, key, where, ge=0.0)
                if v != int(v):
                    raise ConfigError(f"{where}.{key}: must be a whole number, got {v:g}")
                counts[key] = int(v)
        if "viv_hours" in w:
            counts["viv_hours"] = get_number(w, "viv_hours", where, ge=0.0)
        if w.get("peak_amplitude_m") is not None:
            counts["peak_amplitude_m"] = get_number(w, "peak_amplitude_m", where, ge=0.0)
        out.append(LockinWindow(mode, list(mode_names).index(mode), lo, hi, start, end % 360.0,
                                ti, **counts))
    return LockinMap(tuple(out), axis)


def load_lockin_file(path: str | Path, mode_names: Sequence[str]) -> LockinMap:
    """Read and validate a lock-in file; errors name the file and the key."""
    p = Path(path)
    return lockin_from_mapping(load_yaml(p), str(p), mode_names)


def _num(x: float, digits: int) -> float | None:
    return None if not math.isfinite(x) else round(float(x), digits)


def dump_lockin_yaml(lmap: LockinMap, header: str = "", learned_from: Sequence[str] = ()) -> str:
    """The lock-in file of ``lmap`` (what :func:`load_lockin_file` reads back), with ``header``
    as comment lines."""
    import yaml

    doc: dict[str, Any] = {"deck_axis_azimuth_deg": (None if lmap.deck_axis_azimuth_deg is None
                                                     else float(lmap.deck_axis_azimuth_deg))}
    if learned_from:
        doc["learned_from"] = [str(p) for p in learned_from]
    doc["windows"] = []
    for w in lmap.windows:
        item: dict[str, Any] = {"mode": w.mode, "speed_min_mps": _num(w.speed_min_mps, 2),
                                "speed_max_mps": _num(w.speed_max_mps, 2),
                                "sector_start_deg": _num(w.sector_start_deg, 1),
                                "sector_end_deg": _num(w.sector_end_deg, 1)}
        if math.isfinite(w.turbulence_intensity_max):
            item["turbulence_intensity_max"] = _num(w.turbulence_intensity_max, 3)
        item.update(events=int(w.events), updates=int(w.updates),
                    viv_hours=_num(w.viv_hours, 3), peak_amplitude_m=_num(w.peak_amplitude_m, 4))
        doc["windows"].append(item)
    head = "".join(f"# {line}\n" for line in header.splitlines())
    return head + yaml.safe_dump(doc, sort_keys=False)


# -- learning ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LearnedMap:
    """:func:`learn_windows`'s result: the map, and the events behind it."""

    lockin: LockinMap
    events: int  # events read
    with_wind: int  # events with a mode and a wind
    per_mode: dict[str, int]  # events with a wind, by mode name
    left_out: dict[str, int]  # events of a group too small for a window, by mode name


def _f(e: Mapping[str, Any], key: str, fallback: str | None = None) -> float:
    v = e.get(key)
    if v is None and fallback is not None:
        v = e.get(fallback)
    try:
        v = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan
    return v if math.isfinite(v) else math.nan


def _split_circular(directions: np.ndarray, gap_deg: float) -> list[np.ndarray]:
    """Indices of ``directions`` grouped where consecutive ones (in circular order) lie at most
    ``gap_deg`` apart."""
    order = np.argsort(directions % 360.0, kind="stable")
    d = directions[order] % 360.0
    if d.size <= 1:
        return [order]
    gaps = np.diff(np.append(d, d[0] + 360.0))
    cuts = np.flatnonzero(gaps > gap_deg)
    if not cuts.size:
        return [order]
    start = int(cuts[-1]) + 1  # the group after the largest-index cut wraps through north
    rolled = np.roll(order, -start)
    bounds = ((cuts - start) % d.size) + 1
    groups, lo = [], 0
    for b in sorted(bounds.tolist()):
        if b > lo:
            groups.append(rolled[lo:b])
            lo = b
    if lo < d.size:
        groups.append(rolled[lo:])
    return groups


def learn_windows(events: Sequence[Mapping[str, Any]], mode_names: Sequence[str], *,
                  min_events: int = 2, sector_gap_deg: float = 45.0, speed_gap_mps: float = 2.0,
                  deck_axis_azimuth_deg: float | None = None) -> LearnedMap:
    """Windows from catalogue events (rows of ``events.parquet``; see the module docstring).

    Per event: ``bridge_mode_index``, ``wind_speed_mps``, ``wind_direction_deg`` and, when
    present, ``wind_speed_min_mps``/``wind_speed_max_mps`` and ``wind_direction_min_deg``/
    ``wind_direction_max_deg`` (the range of the estimator-window means over the event; without
    them its mean alone), ``updates``, ``duration_s``, ``peak_amplitude_m``.
    """
    names = list(mode_names)
    per_mode: dict[str, int] = {}
    left: dict[str, int] = {}
    usable: dict[int, list[Mapping[str, Any]]] = {}
    for e in events:
        i = int(_f(e, "bridge_mode_index")) if math.isfinite(_f(e, "bridge_mode_index")) else -1
        if not 0 <= i < len(names) or not (math.isfinite(_f(e, "wind_speed_mps"))
                                           and math.isfinite(_f(e, "wind_direction_deg"))):
            continue
        usable.setdefault(i, []).append(e)
        per_mode[names[i]] = per_mode.get(names[i], 0) + 1
    windows: list[LockinWindow] = []
    for i in sorted(usable):
        evs = usable[i]
        dirs = np.array([_f(e, "wind_direction_deg") for e in evs])
        for g in _split_circular(dirs, sector_gap_deg):
            sel = [evs[k] for k in g.tolist()]
            lo = np.array([_f(e, "wind_speed_min_mps", "wind_speed_mps") for e in sel])
            hi = np.array([_f(e, "wind_speed_max_mps", "wind_speed_mps") for e in sel])
            lo, hi = np.where(np.isfinite(lo), lo, hi), np.where(np.isfinite(hi), hi, lo)
            order = np.argsort(lo, kind="stable")
            groups, cur, top = [], [int(order[0])], hi[order[0]]
            for k in order[1:].tolist():
                if lo[k] - top > speed_gap_mps:
                    groups.append(cur)
                    cur, top = [], -math.inf
                cur.append(k)
                top = max(top, hi[k])
            groups.append(cur)
            for grp in groups:
                members = [sel[k] for k in grp]
                if len(members) < min_events:
                    left[names[i]] = left.get(names[i], 0) + len(members)
                    continue
                windows.append(_window(names[i], i, members, lo[grp], hi[grp]))
    lmap = LockinMap(tuple(windows), deck_axis_azimuth_deg)
    return LearnedMap(lmap, len(events), sum(per_mode.values()), per_mode, left)


def _window(name: str, index: int, members: Sequence[Mapping[str, Any]], lo: np.ndarray,
            hi: np.ndarray) -> LockinWindow:
    """The envelope window of a group of events (see :func:`learn_windows`)."""
    mean = np.array([_f(e, "wind_direction_deg") for e in members])
    speeds = np.array([_f(e, "wind_speed_mps") for e in members])
    weights = np.where(np.isfinite(speeds), speeds, 1.0)
    rad = np.radians(mean)
    center = math.degrees(math.atan2(float((weights * np.sin(rad)).sum()),
                                     float((weights * np.cos(rad)).sum()))) % 360.0
    d_lo = np.array([_f(e, "wind_direction_min_deg", "wind_direction_deg") for e in members])
    d_hi = np.array([_f(e, "wind_direction_max_deg", "wind_direction_deg") for e in members])
    d_lo = np.where(np.isfinite(d_lo), d_lo, mean)
    d_hi = np.where(np.isfinite(d_hi), d_hi, mean)
    off_lo = float(np.min(angle_offset_deg(np.concatenate([d_lo, mean]), center)))
    off_hi = float(np.max(angle_offset_deg(np.concatenate([d_hi, mean]), center)))
    if off_hi - off_lo < MIN_SECTOR_DEG:
        mid = 0.5 * (off_lo + off_hi)
        off_lo, off_hi = mid - MIN_SECTOR_DEG / 2, mid + MIN_SECTOR_DEG / 2
    ups = sum(int(_f(e, "updates")) for e in members if math.isfinite(_f(e, "updates")))
    dur = sum(_f(e, "duration_s") for e in members if math.isfinite(_f(e, "duration_s")))
    peaks = [p for p in (_f(e, "peak_amplitude_m") for e in members) if math.isfinite(p)]
    return LockinWindow(name, index, float(np.min(lo)), float(np.max(hi)),
                        (center + off_lo) % 360.0, (center + off_hi) % 360.0,
                        events=len(members), updates=ups, viv_hours=dur / 3600.0,
                        peak_amplitude_m=max(peaks) if peaks else math.nan)
