"""The catalogue's files: events.parquet, updates.parquet, baseline.parquet, summary.json,
events.png."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..wind.tables import BASELINE_COLUMNS, EVENT_COLUMNS, UPDATE_COLUMNS
from .engine import CatalogRun
from .events import extract_events, restricted_time_s


def baseline_events(rows: Sequence[dict[str, Any]]) -> tuple[list[dict[str, Any]], int]:
    """Windows VIV by the 10-minute rule (any valid sensor), merged into events as
    :func:`~vivride_ros.estimation.baseline.viv_events` does; and the number of windows."""
    by_start: dict[float, bool] = {}
    for r in rows:
        by_start[r["start_unix_s"]] = by_start.get(r["start_unix_s"], False) or r["sensor_viv"]
    events: list[dict[str, Any]] = []
    for start in sorted(by_start):
        if not by_start[start]:
            continue
        end = start + 600.0
        if events and start <= events[-1]["end_unix_s"] + 1e-6:
            events[-1]["end_unix_s"] = end
        else:
            events.append({"start_unix_s": start, "end_unix_s": end})
    return events, len(by_start)


def write_catalog(run: CatalogRun, out: Path, vehicles: Sequence[str],
                  mode_names: Sequence[str], mapping: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write every output file into ``out``; returns the summary (``mapping``: the mapping
    summary's JSON, :meth:`vivride_ros.mapping.MappingSummary.to_json`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out.mkdir(parents=True, exist_ok=True)
    timing = run.timing
    update_s = timing.update_s if timing is not None else 5.0
    files = [(f.path, f.first_ns * 1e-9, f.last_ns * 1e-9) for f in run.archive.files]
    used = used_spans(files, run.drops)
    events = extract_events(run.rows, run.event_rows, vehicles, update_s, run.window_s,
                            run.match_hz, used) if run.rows else []
    ev_cols = _event_columns(vehicles)
    table = pa.table({c: [e[c] for e in events] for c in ev_cols},
                     schema=_event_schema(vehicles)) if events else pa.table(
        {c: pa.array([], type=t) for c, t in zip(ev_cols, _event_schema(vehicles).types)})
    pq.write_table(table, out / "events.parquet")
    up_cols = _update_columns(vehicles)
    pq.write_table(pa.table({c: [r[c] for r in run.rows] for c in up_cols},
                            schema=_update_schema(vehicles)), out / "updates.parquet")
    base_cols = ["start_unix_s", "end_unix_s", "sensor_id", "rms_ms2", "peak_hz", "peak_ratio",
                 "valid", "sensor_viv", *BASELINE_COLUMNS]
    base = sorted(run.baseline, key=lambda r: (r["start_unix_s"], r["sensor_id"]))
    pq.write_table(pa.table({c: [r.get(c, math.nan) for r in base] for c in base_cols},
                            schema=pa.schema([("start_unix_s", pa.float64()),
                                              ("end_unix_s", pa.float64()),
                                              ("sensor_id", pa.string()),
                                              ("rms_ms2", pa.float64()), ("peak_hz", pa.float64()),
                                              ("peak_ratio", pa.float64()), ("valid", pa.bool_()),
                                              ("sensor_viv", pa.bool_()),
                                              *_wind_fields(BASELINE_COLUMNS)])),
                   out / "baseline.parquet")
    b_events, b_windows = baseline_events(base)
    arch = run.archive
    covered = _covered_s(files)
    per_mode: dict[str, int] = {}
    for e in events:
        i = e["bridge_mode_index"]
        name = mode_names[i] if 0 <= i < len(mode_names) else "unassigned"
        per_mode[name] = per_mode.get(name, 0) + 1
    summary = {
        "files": len(arch.files),
        "hours_processed": covered / 3600.0,
        "start_unix_s": files[0][1] if files else None,
        "end_unix_s": max(b for _, _, b in files) if files else None,
        "coverage_per_sensor": {k: (v / run.full_steps if run.full_steps else 0.0)
                                for k, v in sorted(run.sensor_ok_steps.items())},
        "gaps": arch.gaps,
        "overlaps": arch.overlaps,
        "duplicates": arch.duplicates,
        "skipped_files": arch.skipped + [{"path": p, "status": "missing", "reason": w}
                                         for p, w in run.missing],
        "damaged_files": arch.damaged,
        "conflicts": run.conflict_report,
        "events": len(events),
        "events_per_mode": per_mode,
        "restricted_s": _restricted(run.rows, events, update_s),
        "baseline": {"rule": "10-minute rule: RMS >= 3 cm/s^2 and largest PSD peak >= 10x the "
                             "second", "windows": b_windows, "viv_windows":
                     sum(1 for _ in {r["start_unix_s"] for r in base if r["sensor_viv"]}),
                     "events": len(b_events)},
        "mapping": mapping,
        "update_steps": len(run.rows),
        "slices": run.slices,
        "warmup_extensions": run.reruns,
        "workers": run.workers,
        "wall_s": run.wall_s,
    }
    (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2) + "\n")
    plot_events(events, out / "events.png", mode_names)
    return summary


def used_spans(files: Sequence[tuple[str, float, float]],
               drops: Sequence[tuple[str, int, int]]) -> list[tuple[str, float, float]]:
    """The (path, first, last unix s) spans of the files' data the catalogue used: each file's
    log-time range without the spans ``--on-conflict first`` left out of it."""
    out = []
    for path, a, b in files:
        pieces = [(a, b)]
        for p, lo_ns, hi_ns in drops:
            if p != path:
                continue
            lo, hi = lo_ns * 1e-9, hi_ns * 1e-9
            pieces = [q for x, y in pieces for q in ((x, min(y, lo)), (max(x, hi), y))
                      if q[0] < q[1]]
        out.extend((path, x, y) for x, y in pieces)
    return out


def _restricted(rows: Sequence[dict[str, Any]], events: Sequence[dict[str, Any]],
                update_s: float) -> dict[str, float]:
    """The time under SPEED_LIMIT and CLOSURE over all steps, and the part no event holds
    (restrictions of motion never classified VIV)."""
    total = restricted_time_s(rows, update_s)
    return {"speed_limit_s": total["SPEED_LIMIT"], "closure_s": total["CLOSURE"],
            "speed_limit_s_outside_events": total["SPEED_LIMIT"] - sum(
                e["speed_limit_s"] for e in events),
            "closure_s_outside_events": total["CLOSURE"] - sum(e["closure_s"] for e in events)}


def _covered_s(files: Sequence[tuple[str, float, float]]) -> float:
    total, end = 0.0, -math.inf
    for _, a, b in sorted(files, key=lambda f: f[1]):
        if b <= end:
            continue
        total += b - max(a, end)
        end = b
    return total


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _event_columns(vehicles: Sequence[str]) -> list[str]:
    return [f.name for f in _event_schema(vehicles)]


def _event_schema(vehicles: Sequence[str]) -> Any:
    import pyarrow as pa

    fields = [("event_id", pa.int64()), ("start_unix_s", pa.float64()),
              ("end_unix_s", pa.float64()), ("duration_s", pa.float64()),
              ("declared_unix_s", pa.float64()), ("released_unix_s", pa.float64()),
              ("frequency_hz", pa.float64()), ("bridge_mode_index", pa.int64()),
              ("peak_time_unix_s", pa.float64()), ("peak_amplitude_m", pa.float64()),
              ("mean_amplitude_m", pa.float64()), ("updates", pa.int64()),
              ("max_level", pa.string()), ("speed_limit_s", pa.float64()),
              ("closure_s", pa.float64()), ("overlap_s", pa.float64()),
              ("tightest_min_speed_kmh", pa.float64()), ("tightest_max_speed_kmh", pa.float64())]
    for v in vehicles:
        fields += [(f"{v}_ovtv_at_peak", pa.float64()), (f"{v}_msi_percent_at_peak", pa.float64())]
    fields += _wind_fields(EVENT_COLUMNS)
    fields.append(("source_files", pa.list_(pa.string())))
    return pa.schema(fields)


def _wind_fields(columns: dict[str, str]) -> list[tuple[str, Any]]:
    """pyarrow fields of the wind columns (:mod:`vivride_ros.wind.tables`)."""
    import pyarrow as pa

    return [(name, getattr(pa, kind)()) for name, kind in columns.items()]


def _update_columns(vehicles: Sequence[str]) -> list[str]:
    return [f.name for f in _update_schema(vehicles)]


def _update_schema(vehicles: Sequence[str]) -> Any:
    import pyarrow as pa

    fields = [("time_unix_s", pa.float64()), ("full_update", pa.bool_()),
              ("frequency_hz", pa.float64()), ("amplitude_m", pa.float64()),
              ("state", pa.string()), ("bridge_mode_index", pa.int64()), ("is_viv", pa.bool_()),
              ("stale", pa.bool_()), ("level", pa.string()), ("min_speed_kmh", pa.float64()),
              ("max_speed_kmh", pa.float64()), ("advisory_frequency_hz", pa.float64()),
              ("advisory_amplitude_m", pa.float64())]
    for v in vehicles:
        fields += [(f"{v}_ovtv", pa.float64()), (f"{v}_msi_percent", pa.float64())]
    fields += _wind_fields(UPDATE_COLUMNS)
    return pa.schema(fields)


def plot_events(events: Sequence[dict[str, Any]], path: Path, mode_names: Sequence[str]) -> None:
    """The event timeline (peak amplitude at each event's time, its duration as a bar, coloured
    by level), frequency against peak amplitude per mode, as published catalogues show, and the
    lock-in map (the events' winds and the windows :func:`~vivride_ros.wind.lockin.
    learn_windows` finds in them)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..wind.figure import plot_lockin_map
    from ..wind.lockin import learn_windows
    from ..wind.tables import deck_axis_of

    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(18, 4.5))
    plot_lockin_map(ax3, events, learn_windows(events, mode_names,
                                               deck_axis_azimuth_deg=deck_axis_of(events)).lockin,
                    mode_names)
    colours = {"NORMAL": "tab:green", "SPEED_LIMIT": "tab:orange", "CLOSURE": "tab:red"}
    if events:
        t0 = min(e["start_unix_s"] for e in events)
        for e in events:
            c = colours.get(e["max_level"], "tab:gray")
            x0 = (e["start_unix_s"] - t0) / 86400.0
            x1 = (e["end_unix_s"] - t0) / 86400.0
            ax1.plot([x0, x1], [e["peak_amplitude_m"]] * 2, color=c, lw=4)
            ax1.plot([(e["peak_time_unix_s"] - t0) / 86400.0], [e["peak_amplitude_m"]], "o", color=c)
        for level, c in colours.items():
            ax1.plot([], [], color=c, lw=4, label=level)
        ax1.legend(loc="best", fontsize=8)
        ax1.set_xlabel(f"days since {np.datetime64(int(t0), 's')} UTC")
        modes = sorted({e["bridge_mode_index"] for e in events})
        for i in modes:
            sel = [e for e in events if e["bridge_mode_index"] == i]
            label = mode_names[i] if 0 <= i < len(mode_names) else "unassigned"
            ax2.scatter([e["frequency_hz"] for e in sel], [e["peak_amplitude_m"] for e in sel],
                        label=f"{label} ({len(sel)})")
        ax2.legend(loc="best", fontsize=8)
    else:
        for ax in (ax1, ax2):
            ax.text(0.5, 0.5, "no VIV event", ha="center", va="center", transform=ax.transAxes)
        ax1.set_xlabel("days")
    ax1.set_ylabel("peak amplitude_m [m]")
    ax1.set_title(f"VIV events: {len(events)}")
    ax2.set_xlabel("frequency_hz (median) [Hz]")
    ax2.set_ylabel("peak amplitude_m [m]")
    ax2.set_title("frequency vs peak amplitude per mode")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
