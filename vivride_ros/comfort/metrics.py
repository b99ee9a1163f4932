"""ISO 2631-1:1997 evaluation quantities: r.m.s., MTVV, VDV, crest factor, OVTV, MSDV, MSI, comfort.

All functions take plain arrays (acceleration in m/s^2, angular acceleration in rad/s^2) sampled
uniformly at ``fs_hz`` and return floats in SI units.  Weighting is done by
:mod:`vivride_ros.comfort.weighting` (causal filters, as the live node uses them).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .weighting import _check_fs, as_signal, weight

__all__ = [
    "AXES",
    "AXIS_FACTOR_SETS",
    "COMFORT_BANDS",
    "CREST_FACTOR_LIMIT",
    "AxisEvaluation",
    "axis_weighting",
    "axis_factor",
    "running_rms",
    "mtvv",
    "vdv",
    "crest_factor",
    "evaluate_axis",
    "combine_axes",
    "ovtv",
    "msdv",
    "msi",
    "comfort_labels",
    "comfort_label",
    "comfort_label_many",
]

#: ISO 2631-1:1997 6.2.1: above this crest factor the basic (r.m.s.) method may underestimate
#: the effect of the vibration and MTVV or VDV should be reported as well.
CREST_FACTOR_LIMIT = 9.0

#: The twelve axes of ISO 2631-1:1997 (Figure 1 and 8.2) -> (weighting, axis
#: multiplying factor k).  The factors of the seat rotations are in m/rad.
AXES: dict[str, tuple[str, float]] = {
    "seat_x": ("Wd", 1.0),
    "seat_y": ("Wd", 1.0),
    "seat_z": ("Wk", 1.0),
    "seat_rx": ("We", 0.63),
    "seat_ry": ("We", 0.40),
    "seat_rz": ("We", 0.20),
    "backrest_x": ("Wc", 0.8),
    "backrest_y": ("Wd", 0.5),
    "backrest_z": ("Wd", 0.4),
    "floor_x": ("Wk", 0.25),
    "floor_y": ("Wk", 0.25),
    "floor_z": ("Wk", 0.4),
}

_PAPER_ROTATION_FACTORS = {"seat_rx": 0.20, "seat_ry": 0.40, "seat_rz": 0.63}

#: Named sets of axis factors: ``"iso"`` (ISO 2631-1:1997 8.2) and ``"paper"`` (the paper's
#: Table 2, which prints the rotational factors in the order rx 0.20, ry 0.40, rz 0.63).
AXIS_FACTOR_SETS: dict[str, dict[str, float]] = {
    "iso": {axis: k for axis, (_, k) in AXES.items()},
    "paper": {axis: _PAPER_ROTATION_FACTORS.get(axis, k) for axis, (_, k) in AXES.items()},
}

#: Comfort reaction bands of ISO 2631-1:1997 C.2.3 (m/s^2, lower bound inclusive, upper bound
#: exclusive).  They overlap on purpose in the standard.
COMFORT_BANDS: tuple[tuple[str, float, float], ...] = (
    ("not uncomfortable", 0.0, 0.315),
    ("a little uncomfortable", 0.315, 0.63),
    ("fairly uncomfortable", 0.5, 1.0),
    ("uncomfortable", 0.8, 1.6),
    ("very uncomfortable", 1.25, 2.5),
    ("extremely uncomfortable", 2.0, math.inf),
)


def _check_axis(axis: str) -> str:
    if not isinstance(axis, str) or axis not in AXES:
        raise ValueError(f"unknown axis {axis!r}; allowed: {', '.join(AXES)}")
    return axis


def axis_weighting(axis: str) -> str:
    """Name of the frequency weighting ISO 2631-1 prescribes for ``axis`` (e.g. ``"Wk"``)."""
    return AXES[_check_axis(axis)][0]


def axis_factor(axis: str, factors: str = "iso") -> float:
    """Axis multiplying factor k of ``axis`` in the factor set ``factors`` ("iso" or "paper")."""
    _check_axis(axis)
    if not isinstance(factors, str) or factors not in AXIS_FACTOR_SETS:
        raise ValueError(
            f"unknown axis factor set {factors!r}; allowed: {', '.join(AXIS_FACTOR_SETS)}"
        )
    return AXIS_FACTOR_SETS[factors][axis]


def _one_d(signal: ArrayLike, what: str) -> NDArray[np.float64]:
    x = as_signal(signal, what)
    if x.ndim != 1:
        raise ValueError(f"{what} must be 1-D, got shape {x.shape}")
    return x


def _window_samples(fs_hz: float, tau_s: float) -> int:
    if isinstance(tau_s, bool) or not isinstance(tau_s, (int, float, np.integer, np.floating)):
        raise ValueError(f"tau_s must be a number of seconds, got {tau_s!r}")
    if not math.isfinite(tau_s) or tau_s <= 0.0:
        raise ValueError(f"tau_s must be a finite integration time > 0 s, got {tau_s!r}")
    return max(1, int(round(tau_s * fs_hz)))


def running_rms(signal: ArrayLike, fs_hz: float, tau_s: float = 1.0) -> NDArray[np.float64]:
    """Running r.m.s. with linear integration over ``tau_s`` (ISO 2631-1:1997 6.3.1).

    ``a_w(t0) = sqrt(1/tau * integral_{t0-tau}^{t0} a_w(t)^2 dt)`` evaluated at every sample
    ``t0`` for which a full window is available: returns ``len(signal) - N + 1`` values with
    ``N = round(tau_s * fs_hz)``.  ``signal`` is used as given (weight it first).
    """
    fs = _check_fs(fs_hz)
    x = _one_d(signal, "signal")
    n_win = _window_samples(fs, tau_s)
    if x.size < n_win:
        raise ValueError(
            f"signal has {x.size} samples, shorter than the integration time "
            f"tau_s = {tau_s:g} s ({n_win} samples at {fs:g} Hz)"
        )
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    ms = (c[n_win:] - c[:-n_win]) / n_win
    return np.sqrt(np.maximum(ms, 0.0))


def mtvv(signal_weighted: ArrayLike, fs_hz: float, tau_s: float = 1.0) -> float:
    """Maximum transient vibration value (ISO 2631-1:1997 6.3.1): max of :func:`running_rms`."""
    return float(np.max(running_rms(signal_weighted, fs_hz, tau_s)))


def vdv(signal_weighted: ArrayLike, fs_hz: float) -> float:
    """Fourth-power vibration dose value (ISO 2631-1:1997 6.3.2), m/s^1.75.

    ``VDV = (integral a_w(t)^4 dt)^(1/4)`` over the whole record (rectangle rule).
    """
    fs = _check_fs(fs_hz)
    x = _one_d(signal_weighted, "signal_weighted")
    return float((np.sum(x**4) / fs) ** 0.25)


def crest_factor(signal_weighted: ArrayLike) -> float:
    """Crest factor: peak |a_w| over r.m.s. a_w (ISO 2631-1:1997 6.2.1), dimensionless."""
    x = _one_d(signal_weighted, "signal_weighted")
    rms = float(np.sqrt(np.mean(x * x)))
    if rms == 0.0:
        raise ValueError("crest factor is undefined for a signal that is identically zero")
    return float(np.max(np.abs(x)) / rms)


@dataclass(frozen=True)
class AxisEvaluation:
    """Basic and additional evaluation of one weighted axis (ISO 2631-1:1997 6.1-6.3).

    ``additional_required`` is the standard's rule (6.2.1): the crest factor exceeds 9, so the
    basic r.m.s. method is not sufficient on its own and MTVV and VDV must be reported too.
    ``mtvv_ratio`` = MTVV / a_w and ``vdv_ratio`` = VDV / (a_w T^1/4) are the 6.3.3 ratios
    (the standard suggests 1.5 and 1.75 as thresholds).
    """

    weighting: str
    rms: float
    mtvv: float
    vdv: float
    crest_factor: float
    mtvv_ratio: float
    vdv_ratio: float
    additional_required: bool


def evaluate_axis(signal: ArrayLike, fs_hz: float, name: str) -> AxisEvaluation:
    """Weight ``signal`` with ``name`` and compute a_w, MTVV (1 s), VDV and the crest factor."""
    fs = _check_fs(fs_hz)
    x = _one_d(signal, "signal")
    y = weight(x, fs, name)
    rms = float(np.sqrt(np.mean(y * y)))
    if rms == 0.0:
        raise ValueError("the weighted signal is identically zero; crest factor undefined")
    m = mtvv(y, fs)  # raises if the record is shorter than the 1 s integration time
    v = vdv(y, fs)
    cf = float(np.max(np.abs(y)) / rms)
    duration_s = y.size / fs
    return AxisEvaluation(
        weighting=name,
        rms=rms,
        mtvv=m,
        vdv=v,
        crest_factor=cf,
        mtvv_ratio=m / rms,
        vdv_ratio=v / (rms * duration_s**0.25),
        additional_required=cf > CREST_FACTOR_LIMIT,
    )


def _axes_arrays(axes: Mapping[str, ArrayLike]) -> dict[str, NDArray[np.float64]]:
    if not isinstance(axes, Mapping):
        raise ValueError(f"axes must be a mapping axis name -> array, got {type(axes).__name__}")
    if len(axes) == 0:
        raise ValueError(f"axes is empty: give at least one of {', '.join(AXES)}")
    out = {}
    for axis, sig in axes.items():
        _check_axis(axis)
        out[axis] = _one_d(sig, f"axis {axis}")
    lengths = {a: x.size for a, x in out.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"all axes must have the same number of samples, got {lengths}")
    return out


def combine_axes(rms_by_axis: Mapping[str, float], *, factors: str = "iso") -> float:
    """Root-sum-of-squares of k_i * a_wi (ISO 2631-1:1997 6.5 and 8.2) from weighted r.m.s.

    For callers that already have the weighted r.m.s. per axis (e.g. from a frequency-domain
    response); ``ovtv`` is this applied to time signals.
    """
    if not isinstance(rms_by_axis, Mapping) or len(rms_by_axis) == 0:
        raise ValueError("rms_by_axis must be a non-empty mapping axis name -> weighted r.m.s.")
    total = 0.0
    for axis, value in rms_by_axis.items():
        k = axis_factor(axis, factors)
        v = float(value)
        if not math.isfinite(v) or v < 0.0:
            raise ValueError(f"weighted r.m.s. of {axis} must be finite and >= 0, got {value!r}")
        total += (k * v) ** 2
    return math.sqrt(total)


def ovtv(axes: Mapping[str, ArrayLike], fs_hz: float, *, factors: str = "iso") -> float:
    """Overall vibration total value (ISO 2631-1:1997 6.5 and 8.2), m/s^2.

    ``OVTV = sqrt(sum_i (k_i a_wi)^2)`` over the axes given, each weighted with its ISO weighting
    (:data:`AXES`) and scaled by its factor from :data:`AXIS_FACTOR_SETS` ``[factors]``.  Rotations
    are in rad/s^2 and their factors in m/rad.  All axes must have the same length.
    """
    fs = _check_fs(fs_hz)
    arrays = _axes_arrays(axes)
    axis_factor(next(iter(arrays)), factors)  # validate the set name early
    rms = {}
    for axis, x in arrays.items():
        y = weight(x, fs, axis_weighting(axis))
        rms[axis] = float(np.sqrt(np.mean(y * y)))
    return combine_axes(rms, factors=factors)


def msdv(axes: Mapping[str, ArrayLike], fs_hz: float) -> float:
    """Total motion sickness dose value, m/s^1.5 (ISO 2631-1:1997 Annex D).

    ``MSDV_i = sqrt(integral a_wf,i(t)^2 dt)`` over the whole record, with Wf on every axis given
    (axis factor 1), and the total is ``sqrt(sum_i MSDV_i^2)``.  ISO evaluates the vertical axis
    only (pass ``{"seat_z": a}``); the paper sums five axes -- the caller chooses by the keys.
    """
    fs = _check_fs(fs_hz)
    arrays = _axes_arrays(axes)
    total = 0.0
    for x in arrays.values():
        y = weight(x, fs, "Wf")
        total += float(np.sum(y * y)) / fs
    return math.sqrt(total)


def msi(axes: Mapping[str, ArrayLike], fs_hz: float, km: float = 1.0 / 3.0) -> float:
    """Motion sickness incidence in percent, ``MSI = K_m * MSDV`` (ISO 2631-1:1997 Annex D).

    ``km`` (percent per m/s^1.5) is 1/3 for a mixed population of adult men and women.
    """
    if isinstance(km, bool) or not isinstance(km, (int, float, np.integer, np.floating)):
        raise ValueError(f"km must be a number, got {km!r}")
    if not math.isfinite(km) or km <= 0.0:
        raise ValueError(f"km must be finite and > 0, got {km!r}")
    return float(km) * msdv(axes, fs_hz)


def _check_level(ovtv_ms2: float) -> float:
    try:
        v = float(ovtv_ms2)
    except (TypeError, ValueError):
        raise ValueError(f"ovtv_ms2 must be a number in m/s^2, got {ovtv_ms2!r}") from None
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"ovtv_ms2 must be finite and >= 0 m/s^2, got {ovtv_ms2!r}")
    return v


def comfort_labels(ovtv_ms2: float) -> tuple[str, ...]:
    """Every ISO 2631-1:1997 C.2.3 comfort reaction whose band contains ``ovtv_ms2`` (m/s^2).

    Bands are half-open ``[lower, upper)``; because the standard's bands overlap, up to two labels
    apply (e.g. 0.7 m/s^2 -> "a little uncomfortable", "fairly uncomfortable"), in order of
    increasing severity.
    """
    v = _check_level(ovtv_ms2)
    return tuple(label for label, lo, hi in COMFORT_BANDS if lo <= v < hi)


def comfort_label(ovtv_ms2: float) -> str:
    """Primary comfort reaction: the most severe band whose lower bound ``ovtv_ms2`` reaches.

    Rule: the last (most severe) of :func:`comfort_labels`, i.e. the highest band with
    ``lower <= ovtv_ms2``.  Conservative for advisories: inside an overlap the worse reaction wins
    (0.55 m/s^2 -> "fairly uncomfortable", 2.2 m/s^2 -> "extremely uncomfortable").
    """
    return comfort_labels(ovtv_ms2)[-1]


_BAND_LOWER = [float(lo) for _, lo, _ in COMFORT_BANDS]  # increasing
_BAND_NAMES = tuple(label for label, _, _ in COMFORT_BANDS)


def comfort_label_many(ovtv_ms2: np.ndarray) -> tuple[str, ...]:
    """:func:`comfort_label` of each value, at once: the band with the highest lower bound
    ``<= ovtv_ms2`` (each band's upper bound is at least the next one's lower bound, so that
    band contains the value and is the last one that does). Values that are not finite and
    >= 0 raise ValueError as :func:`comfort_label` does."""
    v = np.asarray(ovtv_ms2, dtype=float).reshape(-1).tolist()
    if not all(0.0 <= x < math.inf for x in v):  # (NaN fails both)
        return tuple(comfort_label(float(x)) for x in v)  # raises, naming the value
    # (bisect on the Python floats: numpy's searchsorted "right", without its overhead)
    return tuple(_BAND_NAMES[bisect_right(_BAND_LOWER, x) - 1] for x in v)
