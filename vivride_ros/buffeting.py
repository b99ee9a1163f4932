"""What a buffeting envelope does by chance, pure (no ROS): the growth a random narrow-band
envelope shows without any lock-in (issue 21, comfort over a crossing).

A lightly damped mode (damping ratio ``zeta``, frequency ``f``) under broadband turbulence is
a narrow-band Gaussian process: its complex envelope is correlated as ``exp(-lambda |tau|)``
with ``lambda = 2 pi f zeta`` (half-power bandwidth ``2 zeta f``; Crandall & Mark, *Random
Vibration in Mechanical Systems*, 1963, ch. 2; :func:`~vivride_ros.estimation.evidence.
correlation_time_s` is ``1 / lambda``). Its envelope ``A`` is Rayleigh distributed: with
``sqrt(mean A^2)`` = ``a_eq`` (the equivalent amplitude over a crossing), ``sd A =
sqrt((4 - pi) / 4) a_eq`` = 0.463 ``a_eq``, and its fluctuations are correlated as the squared
correlation of the process, ``exp(-2 lambda |tau|)`` (Rice, *Mathematical analysis of random
noise*, 1945, §3.7: the envelope's covariance is ``(pi/2) sigma^2 (rho^2/4 + rho^4/64 + ...)``,
whose first term is 92 % of its variance ``(2 - pi/2) sigma^2``; the rest decays faster). An envelope that wanders like that rises for tens of seconds a few times an
hour: at 0.557 Hz and 0.5 % damping ``1 / (2 lambda)`` is 29 s.

So a growth rate fitted to the amplitudes of now over ``window_s`` (the least-squares slope,
:class:`~vivride_ros.safety.GrowthHistory`) has, under buffeting alone, the chance spread
:func:`chance_slope_std_m_s`; a growth is beyond chance (:func:`growth_beyond_chance`) when it
passes ``sigma`` of that spread and of its own fit's 1-sigma together (independent errors).
"""

from __future__ import annotations

import math

import numpy as np

#: sd of a Rayleigh envelope over its root-mean-square, ``sqrt((4 - pi) / 4)``.
RAYLEIGH_SD_PER_RMS = math.sqrt((4.0 - math.pi) / 4.0)
#: Quadrature points of the slope's variance (the double integral below): the relative error
#: is under 1e-3 for ``2 lambda window_s`` up to 20.
_POINTS = 48


def chance_slope_std_m_s(equivalent_m: float, frequency_hz: float, damping_ratio: float,
                         window_s: float) -> float:
    """1-sigma, m/s, of the least-squares slope over ``window_s`` (s) of a buffeting envelope
    (module doc) whose root-mean-square is ``equivalent_m`` (m), at ``frequency_hz`` with
    ``damping_ratio``: ``sqrt(w' C w)`` with ``w`` the slope's weights ``(t - W/2) / sum (t -
    W/2)^2`` at ``_POINTS`` uniform times and ``C = (0.463 a_eq)^2 exp(-2 lambda |t_i - t_j|)``
    (for ``2 lambda W << 1`` the random walk's ``sqrt(1.2 D / W)``, ``D = 4 lambda sd^2``).
    NaN for a non-finite or non-positive input; 0 for an amplitude of 0."""
    vals = (equivalent_m, frequency_hz, damping_ratio, window_s)
    if not all(math.isfinite(v) for v in vals) or min(frequency_hz, damping_ratio, window_s) <= 0:
        return math.nan
    if equivalent_m <= 0.0:
        return 0.0
    rate = 2.0 * (2.0 * math.pi * frequency_hz * damping_ratio)  # the envelope's decay, 1/s
    t = np.linspace(0.0, window_s, _POINTS)
    tc = t - 0.5 * window_s
    w = tc / float(np.dot(tc, tc))
    corr = np.exp(-rate * np.abs(t[:, None] - t[None, :]))
    return RAYLEIGH_SD_PER_RMS * equivalent_m * math.sqrt(max(float(w @ corr @ w), 0.0))


def growth_beyond_chance(growth_rate_m_s: float, growth_rate_std_m_s: float, equivalent_m: float,
                         frequency_hz: float, damping_ratio: float, window_s: float,
                         sigma: float) -> bool:
    """Is a growth rate (m/s, its fit's 1-sigma) beyond what buffeting of root-mean-square
    ``equivalent_m`` (m) shows by chance over ``window_s``: more than ``sigma`` of
    ``hypot(fit 1-sigma, chance_slope_std_m_s(...))``? A non-finite chance spread (no level
    known) leaves the fit's own test; a non-finite rate is no growth."""
    if not math.isfinite(growth_rate_m_s) or growth_rate_m_s <= 0.0:
        return False
    own = growth_rate_std_m_s if math.isfinite(growth_rate_std_m_s) else 0.0
    chance = chance_slope_std_m_s(equivalent_m, frequency_hz, damping_ratio, window_s)
    spread = math.hypot(max(own, 0.0), chance if math.isfinite(chance) else 0.0)
    return growth_rate_m_s > sigma * spread
