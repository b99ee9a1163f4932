"""The growth a buffeting envelope shows by chance (vivride_ros/buffeting.py, issue 21).

Oracles: a Monte Carlo of the narrow-band process itself (the complex envelope of a lightly
damped mode under white forcing is an Ornstein-Uhlenbeck process, exact discretisation; its
modulus is the envelope), the random walk's closed form for a short window, and the buffeting
growth stretches of the issue's bench (0.4 mm/s for 30 s at 10 mm rms per mode).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.buffeting import chance_slope_std_m_s, growth_beyond_chance


def _monte_carlo_slope_std(rms_m: float, f_hz: float, zeta: float, window_s: float,
                           n: int = 4000, dt: float = 0.5, seed: int = 5) -> float:
    """sd of the least-squares slope of |z| over ``window_s``, z the stationary complex OU
    envelope (correlation exp(-2 pi f zeta |tau|)) with E|z|^2 = rms^2."""
    rng = np.random.default_rng(seed)
    lam = 2.0 * math.pi * f_hz * zeta
    rho = math.exp(-lam * dt)
    s = rms_m / math.sqrt(2.0)  # each quadrature's sd
    m = int(round(window_s / dt)) + 1
    z = np.empty((n, m), dtype=complex)
    z[:, 0] = s * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    k = s * math.sqrt(1.0 - rho * rho)
    for i in range(1, m):
        z[:, i] = rho * z[:, i - 1] + k * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    a = np.abs(z)
    t = np.arange(m) * dt
    tc = t - t.mean()
    slopes = (a - a.mean(axis=1, keepdims=True)) @ tc / float(tc @ tc)
    return float(np.std(slopes))


@pytest.mark.parametrize("f_hz", [0.557, 0.082])
def test_the_chance_slope_matches_a_monte_carlo_of_the_narrow_band_envelope(f_hz: float) -> None:
    """At 0.5 % damping over the growth rate's 50 s window, 0.557 Hz (2 lambda W = 1.75) and
    0.082 Hz (0.26): within 10 % of 4000 draws of the process (the Monte Carlo's own spread is
    1.1 %; the rest is the envelope covariance's first term, 92 % of it)."""
    mc = _monte_carlo_slope_std(0.014, f_hz, 0.005, 50.0)
    assert chance_slope_std_m_s(0.014, f_hz, 0.005, 50.0) == pytest.approx(mc, rel=0.10)


def test_a_short_window_gives_the_random_walk_slope() -> None:
    """2 lambda W << 1: the envelope is a random walk of diffusion D = 2 (2 lambda) sd^2, whose
    least-squares slope over W has variance 6 D / (5 W) (from the slope's weights and
    min(s, t)); sd = 0.463 rms."""
    rms, f, zeta, w = 0.02, 0.1, 0.0005, 5.0
    sd = math.sqrt((4.0 - math.pi) / 4.0) * rms
    d = 2.0 * (2.0 * 2.0 * math.pi * f * zeta) * sd * sd
    assert chance_slope_std_m_s(rms, f, zeta, w) == pytest.approx(math.sqrt(1.2 * d / w), rel=0.03)


def test_a_buffeting_growth_stretch_is_chance_and_a_lock_in_growth_is_not() -> None:
    """The bench's unfounded restrictions of a 'growing 0.4 mm/s for 30 s' component at 10 mm
    rms per mode (level sqrt(2) x 10 mm): within chance at 3 sigma, though significant by its
    own fit (1-sigma 0.1 mm/s). The 2 min ramp's lock-in (2.1 mm/s) from a 3 mm deck: beyond."""
    assert not growth_beyond_chance(4e-4, 1e-4, 0.0141, 0.557, 0.005, 50.0, 3.0)
    assert growth_beyond_chance(2.1e-3, 2e-4, 0.003, 0.328, 0.005, 50.0, 3.0)
    assert not growth_beyond_chance(math.nan, 1e-4, 0.0, 0.328, 0.005, 50.0, 3.0)
    # no level known (NaN): the fit's own test
    assert growth_beyond_chance(4e-4, 1e-4, math.nan, 0.557, 0.005, 50.0, 3.0)
