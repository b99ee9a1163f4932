"""Published numbers of the paper vivride implements, as data (oracles for tests and the study).

"Evaluation of Ride Comfort under Vortex-Induced Vibration of Long-Span Bridge": Table 5 (VIV
amplitude, m, at which OVTV = 0.315 m/s² at 80 km/h on road class A) and Table 6 (VIV amplitude,
m, at which MSI = 1 % at 40 km/h on class A, minimum over the four vehicles).
"""

from __future__ import annotations

import numpy as np

#: Table 5: frequency (Hz) -> {vehicle: amplitude (m)} for OVTV = 0.315 m/s² at 80 km/h, class A.
TABLE5_OVTV_AMPLITUDE_M: dict[float, dict[str, float]] = {
    0.233: {"sedan": 0.79, "truck": 1.45, "van": 0.76, "bus": 1.58},
    0.276: {"sedan": 0.25, "truck": 0.41, "van": 0.25, "bus": 0.45},
    0.328: {"sedan": 0.15, "truck": 0.21, "van": 0.15, "bus": 0.22},
    0.381: {"sedan": 0.12, "truck": 0.15, "van": 0.11, "bus": 0.15},
    0.496: {"sedan": 0.07, "truck": 0.07, "van": 0.07, "bus": 0.06},
    0.557: {"sedan": 0.06, "truck": 0.06, "van": 0.05, "bus": 0.05},
}

#: Table 6: frequency (Hz) -> amplitude (m) for MSI = 1 % at 40 km/h, class A (min over vehicles).
TABLE6_MSI1_AMPLITUDE_M: dict[float, float] = {
    0.082: 2.18, 0.103: 1.22, 0.121: 0.59, 0.178: 0.22, 0.197: 0.22, 0.233: 0.16,
    0.276: 0.12, 0.328: 0.10, 0.381: 0.09, 0.496: 0.09, 0.557: 0.12,
}


def msi1_amplitude_m(frequency_hz: float) -> float:
    """Table 6 amplitude for MSI = 1 % at 40 km/h, log-log interpolated in frequency (m)."""
    f = np.array(sorted(TABLE6_MSI1_AMPLITUDE_M))
    a = np.array([TABLE6_MSI1_AMPLITUDE_M[x] for x in f])
    if not f[0] <= frequency_hz <= f[-1]:
        raise ValueError(f"frequency_hz must be in [{f[0]}, {f[-1]}] Hz for Table 6, got {frequency_hz!r}")
    return float(np.exp(np.interp(np.log(frequency_hz), np.log(f), np.log(a))))
