"""Which axes, factors and seat kinematics the comfort numbers use (issue 4).

``paper`` (default, reproduces the paper): OVTV over eight axes -- seat x, y, z, roll (rx),
pitch (ry), backrest x, z and floor z -- with the paper's axis factors (Table 2: rotations
rx 0.20, ry 0.40); MSI over the paper's five axes (seat, floor and backrest vertical, seat roll
and pitch), Wf on each, factor 1, K_m = 1/3; seat kinematics of the paper's eq. 33.

``iso``: ISO 2631-1's own choices: the same eight OVTV axes with ISO's factors (rx 0.63,
ry 0.40) and MSI from the seat vertical axis only (Annex D).

Either can be combined with ``kinematics="seat_point"`` (verticals at the driver's seat point).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .vehicles import KINEMATICS, OUTPUT_AXES

OVTV_AXES = ("seat_x", "seat_y", "seat_z", "seat_rx", "seat_ry", "backrest_x", "backrest_z", "floor_z")
PAPER_MSI_AXES = ("seat_z", "floor_z", "backrest_z", "seat_rx", "seat_ry")
ISO_MSI_AXES = ("seat_z",)


@dataclass(frozen=True)
class Conventions:
    """Evaluation conventions; see module docstring. Hashable (used as a cache key)."""

    factors: str = "paper"
    msi_axes: tuple[str, ...] = PAPER_MSI_AXES
    ovtv_axes: tuple[str, ...] = OVTV_AXES
    kinematics: str = "paper"
    km: float = 1.0 / 3.0

    def __post_init__(self) -> None:
        if self.kinematics not in KINEMATICS:
            raise ValueError(f"kinematics must be one of {', '.join(KINEMATICS)}, got {self.kinematics!r}")
        for ax in (*self.msi_axes, *self.ovtv_axes):
            if ax not in OUTPUT_AXES:
                raise ValueError(f"unknown axis {ax!r}; allowed: {', '.join(OUTPUT_AXES)}")


_W_CACHE: dict[tuple, np.ndarray] = {}
_W_CACHE_MAX_BYTES = 32 * 2**20


def weighting_on_grid(name: str, grid_key: tuple, f: np.ndarray, gain: bool) -> np.ndarray:
    """ISO 2631-1 weighting (complex response or |gain|) on a frequency grid, cached by ``grid_key``."""
    from .iso2631 import weighting_gain, weighting_response

    key = (name, gain, grid_key)
    w = _W_CACHE.get(key)
    if w is None:
        if sum(a.nbytes for a in _W_CACHE.values()) > _W_CACHE_MAX_BYTES:
            _W_CACHE.clear()
        w = weighting_gain(name, f) if gain else weighting_response(name, f)
        _W_CACHE[key] = w
    return w


PAPER = Conventions()
ISO = Conventions(factors="iso", msi_axes=ISO_MSI_AXES)
NAMED = {"paper": PAPER, "iso": ISO}


def get_conventions(conv: str | Conventions | None) -> Conventions:
    """``None``/"paper" -> PAPER, "iso" -> ISO, or a Conventions instance itself."""
    if conv is None:
        return PAPER
    if isinstance(conv, Conventions):
        return conv
    if conv not in NAMED:
        raise ValueError(f"conventions must be one of {', '.join(NAMED)}, got {conv!r}")
    return NAMED[conv]


@dataclass(frozen=True)
class AxisMeanSquares:
    """Weighted mean squares per axis (ISO weighting) and Wf-weighted squared MSDV per axis."""

    ms_weighted: Mapping[str, float]  # (m/s^2)^2 or (rad/s^2)^2
    msdv2: Mapping[str, float]  # m^2/s^3
    exposure_s: float


def combine(parts: AxisMeanSquares, conv: Conventions) -> tuple[float, float, float]:
    """(OVTV m/s^2, MSDV m/s^1.5, MSI %) from per-axis mean squares (ISO 2631-1 eq. 10, D.1, D.2)."""
    from .iso2631 import combine_axes

    ovtv = combine_axes({a: math.sqrt(max(parts.ms_weighted[a], 0.0)) for a in conv.ovtv_axes},
                        factors=conv.factors)
    msdv = math.sqrt(sum(max(parts.msdv2[a], 0.0) for a in conv.msi_axes))
    return ovtv, msdv, conv.km * msdv


def axis_mean_squares_from_timeseries(
    acc: np.ndarray, fs_hz: float, window: np.ndarray, conv: Conventions
) -> AxisMeanSquares:
    """Weight each axis of ``acc`` (12, N; order ``OUTPUT_AXES``) over the whole record with the
    exact analog weighting (``weight(..., causal=False)``), then take the mean square and the
    squared MSDV over the exposure ``window``."""
    from .iso2631 import axis_weighting, weight

    ms: dict[str, float] = {}
    md: dict[str, float] = {}
    exposure = float(np.count_nonzero(window)) / fs_hz
    for ax in sorted(set(conv.ovtv_axes) | set(conv.msi_axes)):
        x = acc[OUTPUT_AXES.index(ax)]
        if ax in conv.ovtv_axes:
            y = weight(x, fs_hz, axis_weighting(ax), causal=False)[window]
            ms[ax] = float(np.mean(y * y))
        if ax in conv.msi_axes:
            y = weight(x, fs_hz, "Wf", causal=False)[window]
            md[ax] = float(np.sum(y * y)) / fs_hz
    return AxisMeanSquares(ms, md, exposure)
