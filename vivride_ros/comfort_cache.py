"""The comfort of a VIV input over the candidate speeds, remembered (pure, no ROS).

The comfort limits (:class:`~vivride_ros.safety.ComfortLimits`) ask the comfort model for the
same (vehicle, frequency, amplitude) many times while they search a limit amplitude;
:class:`ComfortCache` answers a repeated question from memory (bounded: cleared beyond
:data:`MAX_ENTRIES`). The values are the model's own: only repeated calls are saved.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["ComfortArrays", "ComfortEvaluator", "ComfortCache", "MAX_ENTRIES"]

#: Entries kept before the cache starts afresh (each a few arrays over the speeds).
MAX_ENTRIES = 4096


@dataclass(frozen=True)
class ComfortArrays:
    """Comfort of one vehicle type over candidate speeds for one VIV input (arrays over speeds)."""

    ovtv: np.ndarray
    msdv: np.ndarray
    msi_percent: np.ndarray
    exposure_s: np.ndarray
    comfort_label: tuple[str, ...]


#: evaluate(vehicle, speeds_kmh, frequency_hz (NaN: no VIV), amplitude_m) -> ComfortArrays
ComfortEvaluator = Callable[[str, np.ndarray, float, float], ComfortArrays]


class ComfortCache:
    """``(vehicle, speeds_kmh, frequency_hz, amplitude_m) -> (ovtv, msi_percent)`` of the
    comfort model ``comfort`` (a :data:`ComfortEvaluator`), remembered by (vehicle, frequency,
    amplitude); the speeds are the policy's, the same at every call of one pipeline."""

    def __init__(self, comfort: ComfortEvaluator) -> None:
        self.comfort = comfort
        self.entries: dict[tuple[str, float, float, float], ComfortArrays] = {}

    def __call__(self, vehicle: str, speeds: np.ndarray, f: float, amp: float
                 ) -> tuple[np.ndarray, np.ndarray]:
        cache = self.entries
        key = (vehicle, float(f), float(amp), math.copysign(1.0, amp))  # (-0.0 is not 0.0)
        c = cache.get(key)
        if c is None:
            if len(cache) > MAX_ENTRIES:
                cache.clear()
            c = cache[key] = self.comfort(vehicle, speeds, f, amp)
        return c.ovtv, c.msi_percent
