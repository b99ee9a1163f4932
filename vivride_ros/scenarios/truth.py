"""Reading a truth sidecar: the oracle side of decision-speed checks (tests and bench/).

Everything here comes from the truth record (``BAG.truth.json``) or from the comfort model
evaluated at the *true* frequency, never from the estimator or the advisory policy:

* :func:`timeline` — the true time, frequency and amplitude of the strongest component;
* :func:`first_crossing_s` — when the true amplitude first exceeds a threshold;
* :func:`comfort_restriction_amplitude_m` — the smallest antinode amplitude at which the comfort
  model restricts traffic at a frequency (some vehicle type at some posted speed beyond the OVTV
  or MSI limit), by bisection on the model itself (not :mod:`vivride_ros.advisory`);
* :func:`expected_level_at` — the expected advisory level of the sidecar at a time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

#: comfort(vehicle, speeds_kmh, frequency_hz, amplitude_m) -> object with ``ovtv`` and
#: ``msi_percent`` arrays over the speeds (the pipeline's ComfortEvaluator).
Comfort = Callable[[str, np.ndarray, float, float], Any]


def timeline(truth: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t_s, frequency_hz, amplitude_m)`` of the truth timeline (frequency NaN when no VIV)."""
    tl = truth["viv"]["timeline"]
    t = np.array([p["t_s"] for p in tl], dtype=float)
    f = np.array([math.nan if p["frequency_hz"] is None else p["frequency_hz"] for p in tl])
    a = np.array([p["amplitude_m"] for p in tl], dtype=float)
    return t, f, a


def first_crossing_s(t_s: np.ndarray, amplitude_m: np.ndarray,
                     threshold_m: float | np.ndarray) -> float:
    """First time the amplitude exceeds the threshold, linearly interpolated (NaN: never)."""
    thr = np.broadcast_to(np.asarray(threshold_m, dtype=float), amplitude_m.shape)
    above = np.flatnonzero(amplitude_m > thr)
    if not above.size:
        return math.nan
    k = int(above[0])
    if k == 0:
        return float(t_s[0])
    d0, d1 = amplitude_m[k - 1] - thr[k - 1], amplitude_m[k] - thr[k]
    return float(t_s[k - 1] + (t_s[k] - t_s[k - 1]) * (-d0) / (d1 - d0))


def comfort_restriction_amplitude_m(comfort: Comfort, frequency_hz: float,
                                    vehicles: Sequence[str], speeds_kmh: np.ndarray,
                                    ovtv_limit: float, msi_limit_percent: float,
                                    upper_m: float = 1.0, rel_tol: float = 1e-4) -> float:
    """Smallest amplitude at which some vehicle at some speed breaks OVTV or MSI limits, m.

    Bisection on the comfort model at ``frequency_hz`` (OVTV and MSI grow with the amplitude);
    NaN when nothing up to ``upper_m`` breaks a limit.
    """
    speeds = np.asarray(speeds_kmh, dtype=float)

    def restricted(a: float) -> bool:
        for v in vehicles:
            c = comfort(v, speeds, frequency_hz, a)
            if np.any(np.asarray(c.ovtv) > ovtv_limit) or np.any(np.asarray(c.msi_percent) > msi_limit_percent):
                return True
        return False

    if restricted(0.0):
        return 0.0
    if not restricted(upper_m):
        return math.nan
    lo, hi = 0.0, upper_m
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if restricted(mid) else (mid, hi)
    return hi


def expected_level_at(truth: Mapping[str, Any], t_rel_s: float) -> str:
    """The sidecar's expected level at ``t_rel_s`` s after the first sample (ANY outside)."""
    for seg in truth["expected_levels"]:
        if seg["t_start_s"] <= t_rel_s < seg["t_end_s"]:
            return seg["level"]
    return "ANY"
