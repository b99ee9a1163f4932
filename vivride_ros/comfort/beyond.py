"""Comfort beyond the comfort model's frequencies, judged conservatively.

The comfort model covers VIV frequencies up to the top of its table (1 Hz for the shipped
``comfort_table.npz``, the range of the paper's bridge modes). Deck motion above it (a mode the
bridge file does not list, found by the estimator's guard band) is still felt by vehicles, but
the table holds nothing there, and the direct evaluation of a crossing costs 30-200 ms at
1-3 Hz (its time step follows the frequency), too slow for a 1 s safety step over every
vehicle, speed and frequency.

So beyond ``f_max`` a motion of amplitude ``A`` at ``f`` is evaluated at ``f_max`` with the
amplitude ``A' = BEYOND_FACTOR A (f / f_max)^BEYOND_EXPONENT``. That is conservative where the
comfort model's restriction amplitude at ``f``, ``A_c(f)``, is at least ``A_c(f_max) /
(BEYOND_FACTOR (f / f_max)^BEYOND_EXPONENT)``. On the shipped vehicles, road class A and
bridge, the direct model's ``A_c`` between 1.05 and 8 Hz is 0.27-0.66 of its table value at
1 Hz (2.7 mm): flat in displacement rather than in acceleration (the road alone is near the
OVTV limit at the highest speeds, and above the vehicles' body bounce, 1-1.5 Hz, the suspension
isolates about as fast as the deck acceleration grows), lowest at 1.4-1.5 Hz (0.34) and at
8 Hz (0.27). With ``A_c(f) (f / f_max)^0.5`` at least 0.42 of ``A_c(f_max)`` everywhere measured,
``BEYOND_FACTOR`` 2.5 covers every point (the closest, 1.5 Hz, by 5 %); at 1.2 Hz the rule
restricts at 1.0 mm (0.056 m/s^2) where the direct model does at 1.6 mm, at 3 Hz at 0.62 mm
where it does at 1.5 mm. bench/bench_coverage.py measures the ratio for the configured
vehicles (``--comfort``). The speed band of a restriction is the one at ``f_max`` for that
amplitude. The closure rule (0.04/f at the motion's own frequency) is unaffected.
"""

from __future__ import annotations

import numpy as np

#: Beyond the comfort model's top frequency an amplitude counts this many times ...
BEYOND_FACTOR = 2.5
#: ... and the frequency ratio to this power on top.
BEYOND_EXPONENT = 0.5


def beyond_amplitude_m(frequency_hz: float, amplitude_m: float, f_max_hz: float) -> float:
    """The amplitude at ``f_max_hz`` that stands for ``amplitude_m`` at ``frequency_hz`` above
    it: ``BEYOND_FACTOR amplitude (f / f_max)^BEYOND_EXPONENT``, m."""
    return BEYOND_FACTOR * amplitude_m * (frequency_hz / f_max_hz) ** BEYOND_EXPONENT


class BeyondRange:
    """A comfort evaluator ``(vehicle, speeds_kmh, frequency_hz, amplitude_m) -> arrays`` for
    every frequency: above ``frequency_max_hz`` it answers ``evaluate`` for
    :func:`beyond_amplitude_m` at ``frequency_max_hz``; at and below, ``evaluate`` itself."""

    def __init__(self, evaluate, frequency_max_hz: float) -> None:  # noqa: ANN001
        self.evaluate = evaluate
        self.frequency_max_hz = float(frequency_max_hz)

    def __call__(self, vehicle: str, speeds_kmh: np.ndarray, frequency_hz: float,
                 amplitude_m: float):  # noqa: ANN204
        f_max = self.frequency_max_hz
        if frequency_hz > f_max and amplitude_m > 0:
            return self.evaluate(vehicle, speeds_kmh, f_max,
                                 beyond_amplitude_m(frequency_hz, amplitude_m, f_max))
        return self.evaluate(vehicle, speeds_kmh, frequency_hz, amplitude_m)

    def many(self, vehicles: list[str], speeds_kmh: np.ndarray, frequency_hz: float,
             amplitude_m: float):  # noqa: ANN201
        """``evaluate.many`` (every vehicle at once, :mod:`~vivride_ros.comfort.joint`) within
        the model's frequencies; None beyond them (then each vehicle through :meth:`__call__`)."""
        fn = getattr(self.evaluate, "many", None)
        if fn is None or (frequency_hz > self.frequency_max_hz and amplitude_m > 0):
            return None
        return fn(vehicles, speeds_kmh, frequency_hz, amplitude_m)

    def parts(self, vehicles: list[str], speeds_kmh: np.ndarray, freqs_hz: np.ndarray):  # noqa: ANN201
        """``evaluate.parts`` (the stored road and unit parts) within the model's frequencies;
        None when some frequency is beyond them (then read back through :meth:`__call__`,
        whose amplitude rule is linear in the amplitude, so the unit parts scale by its square)."""
        fn = getattr(self.evaluate, "parts", None)
        if fn is None or np.any(np.asarray(freqs_hz, dtype=float) > self.frequency_max_hz):
            return None
        return fn(vehicles, speeds_kmh, freqs_hz)


def beyond_note(f_max_hz: float) -> str:
    """What the advisory's reason says of a motion above the comfort model's range."""
    return (f"comfort beyond the model's {f_max_hz:g} Hz judged at {f_max_hz:g} Hz, "
            f"conservatively ({BEYOND_FACTOR:g} x the amplitude x (f / {f_max_hz:g} Hz)^"
            f"{BEYOND_EXPONENT:g})")
