"""The per-sensor terms of a component's amplitude of now and its growth rate, from the
per-sensor tone-with-trend fits (the safety path, :mod:`~vivride_ros.estimation.nowcast`).

The amplitude of now ``A`` is the plain weighted least squares on the mode shape of the
per-sensor complex displacement amplitudes ``C0`` (:func:`~vivride_ros.estimation.modeshape.
antinode_amplitude`, weights ``1 / sigma0^2``); its rate of change is a central difference of
that combination of ``C0 +- delta C1`` (``C1``: the fitted complex trend, m/s), and its 1-sigma
the same combination's of ``C1`` with weights ``1 / sigma1^2``. Without a shape (no matched
mode, or every sensor near a node), the largest sensor amplitude and its own 1-sigma.

One function for the four numbers: the weighted least squares is
:func:`~vivride_ros.estimation.modeshape.antinode_amplitudes` (its weights computed once for the
three sets of ``C0``), the values those of the four separate combinations (bit for bit:
``tests/estimation/test_growth.py``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vivride_ros.estimation.modeshape import antinode_amplitudes


#: The floors of the two quadratures' mean variances, (acceleration units)^2: the amplitude's,
#: the trend's (per s^2).
_VAR_FLOORS = np.array([[1e-30], [1e-36]])


class SensorTerms(NamedTuple):
    """Per sensor: the complex displacement amplitude at the sensor's newest sample ``c0`` (m)
    and its rate of change ``c1`` (m/s), their 1-sigmas ``s0``, ``s1``."""

    c0: np.ndarray
    c1: np.ndarray
    s0: np.ndarray
    s1: np.ndarray


def sensor_terms(beta: np.ndarray, var: np.ndarray, rot: np.ndarray,
                 gain: np.ndarray) -> SensorTerms:
    """The :class:`SensorTerms` of the tone-with-trend fits ``beta`` (sensors, 4: a0, b0, a1,
    b1 of acceleration, m/s^2 and m/s^3) with their variances ``var`` (same shape), the phase
    rotations ``rot`` (``exp(-i w_fit t_end)`` per sensor) and the gains ``gain`` (per sensor:
    the block mean's gain times ``w^2``, acceleration to displacement): ``C = (a - i b) rot /
    gain``, ``s = sqrt(max((var_a + var_b) / 2, floor)) / gain``. Both pairs in one array pass
    (elementwise, so each value is the separate formulas' bit for bit)."""
    bt, vt = beta.T, var.T
    c = (bt[0::2] - 1j * bt[1::2]) * rot / gain
    s = np.sqrt(np.maximum((vt[0::2] + vt[1::2]) / 2, _VAR_FLOORS)) / gain
    return SensorTerms(c[0], c[1], s[0], s[1])


class GrowthTerms(NamedTuple):
    """The plain combination of ``C0`` (``plain_m``) and of ``C0 +- delta C1`` (``hi_m``,
    ``lo_m``), antinode m, and the 1-sigma of the combination of ``C1`` (``rate_std_m_s``,
    m/s)."""

    plain_m: float
    hi_m: float
    lo_m: float
    rate_std_m_s: float


def growth_terms(c0: np.ndarray, c1: np.ndarray, s0: np.ndarray, s1: np.ndarray,
                 psi: np.ndarray | None, antinode_value: float, delta_s: float) -> GrowthTerms:
    """The :class:`GrowthTerms` of per-sensor complex amplitudes ``c0`` (m) with 1-sigma ``s0``
    and complex trends ``c1`` (m/s) with 1-sigma ``s1``, on the shape ``psi`` at the sensors
    (None: no matched mode; NaN: a sensor not used) with ``max |psi|`` ``antinode_value``;
    ``delta_s``: the central difference's half-step, s. The rate itself is ``(hi_m - lo_m) /
    (2 delta_s)``."""
    cs = (c0, c0 + delta_s * c1, c0 - delta_s * c1)
    if psi is not None:
        plain, hi, lo = antinode_amplitudes(cs, s0, psi, antinode_value)
        rate = antinode_amplitudes((c1,), s1, psi, antinode_value)[0]
        if plain is not None and hi is not None and lo is not None and rate is not None:
            return GrowthTerms(plain.amplitude, hi.amplitude, lo.amplitude, rate.amplitude_std)
    # no matched mode, or every sensor near a node: the largest sensor amplitude, its own 1-sigma
    amps = []
    for c in cs:
        amp = np.abs(c)
        amps.append(float(amp[int(np.argmax(amp))]))
    return GrowthTerms(*amps, float(s1[int(np.argmax(np.abs(c1)))]))
