"""The lock-in map: VIV events in the wind speed-incidence plane, by mode, with the lock-in
windows drawn (``vivride lockin-map`` and the catalogue's ``events.png``). Matplotlib only."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .lockin import LockinMap
from .stats import incidence_deg


def _finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _sector_spans(w: Any, axis: float | None) -> list[tuple[float, float]]:
    """A window's sector as spans on the figure's y axis: incidence (with a deck axis; a sector
    that crosses +-90 deg of incidence is two spans) or direction (without one; a sector through
    north is two spans)."""
    width = w.sector_width_deg
    if axis is None:
        start = w.sector_start_deg
        end = start + width
        return [(start, min(end, 360.0))] + ([(0.0, end - 360.0)] if end > 360.0 else [])
    lo = incidence_deg(w.sector_start_deg, axis)
    hi = lo + width
    if width >= 180.0:
        return [(-90.0, 90.0)]
    return [(lo, min(hi, 90.0))] + ([(-90.0, hi - 180.0)] if hi > 90.0 else [])


def plot_lockin_map(ax: Any, events: Sequence[Mapping[str, Any]], lockin: LockinMap,
                    mode_names: Sequence[str]) -> None:
    """Draw the lock-in map on ``ax``: each event with a wind as a point (mean speed, incidence;
    direction when the deck axis is unknown), coloured by mode, and each window as a rectangle
    (its speed band x its sector) in its mode's colour, labelled with its event count."""
    from matplotlib.patches import Rectangle

    axis = lockin.deck_axis_azimuth_deg
    with_wind = [e for e in events if _finite(e.get("wind_speed_mps"))
                 and _finite(e.get("wind_direction_deg"))]
    y_key = "wind_incidence_deg" if axis is not None else "wind_direction_deg"
    modes = sorted({int(e["bridge_mode_index"]) for e in with_wind}
                   | {w.mode_index for w in lockin.windows})
    cmap = {i: f"C{k % 10}" for k, i in enumerate(modes)}
    for i in modes:
        sel = [e for e in with_wind if int(e["bridge_mode_index"]) == i]
        label = mode_names[i] if 0 <= i < len(mode_names) else "unassigned"
        if sel:
            ax.scatter([float(e["wind_speed_mps"]) for e in sel],
                       [float(e[y_key]) if _finite(e.get(y_key)) else math.nan for e in sel],
                       color=cmap[i], label=f"{label} ({len(sel)} events)", zorder=3)
    for w in lockin.windows:
        c = cmap.get(w.mode_index, "tab:gray")
        for y0, y1 in _sector_spans(w, axis):
            ax.add_patch(Rectangle((w.speed_min_mps, y0), w.speed_max_mps - w.speed_min_mps,
                                   y1 - y0, fill=False, edgecolor=c, lw=1.5, ls="--", zorder=2))
        y_text = _sector_spans(w, axis)[0][1]
        ax.text(w.speed_min_mps, y_text, f" {w.mode}: {w.events} ev", color=c, fontsize=7,
                va="bottom")
    if not with_wind and not lockin.windows:
        ax.text(0.5, 0.5, "no event with wind data", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_xlabel("mean wind speed wind_speed_mps [m/s]")
    ax.set_ylabel("incidence from the deck normal [deg]" if axis is not None
                  else "wind direction (from) [deg]")
    if axis is not None:
        ax.set_ylim(-90, 90)
    ax.set_title(f"lock-in map: {len(lockin.windows)} window(s)")
    if with_wind:
        ax.legend(loc="best", fontsize=7)


def write_lockin_figure(path: Path, events: Sequence[Mapping[str, Any]], lockin: LockinMap,
                        mode_names: Sequence[str]) -> None:
    """:func:`plot_lockin_map` as a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    plot_lockin_map(ax, events, lockin, mode_names)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
