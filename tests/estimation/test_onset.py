"""A tone growing out of rest inside the safety path's support (estimation/onset.py).

Oracles: the closed form of a least-squares line over a hinged envelope (``max(0, s (t -
t_h))`` on a support whose fraction ``L`` is ramp: the line ends at ``L^2 (2 - L)`` of the
truth), and noise-free tones of known envelope.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.estimation.nowcast import design_matrix
from vivride_ros.estimation.onset import (
    onset_fit,
    young_tone_amplitude_std_m,
    young_tone_frequency_std_hz,
)

FSD, T, F = 10.0, 20.0, 0.328
N = int(T * FSD)
W = 2 * math.pi * F
TAU = (np.arange(N) - (N - 1)) / FSD  # 0 at the newest sample


def _tone(env: np.ndarray, phase: float) -> np.ndarray:
    return env * np.cos(W * TAU + phase)


def _line_end(x: np.ndarray, d: np.ndarray) -> float:
    beta = np.linalg.lstsq(d, x, rcond=None)[0]
    return float(np.hypot(beta[0], beta[1]))


@pytest.mark.parametrize("ramp", [0.8, 0.6])
def test_the_hinge_is_found_and_its_end_is_the_truth_where_the_line_reads_low(ramp):
    d = design_matrix(N, FSD, (W,), T)
    t_h = -ramp * T
    rng = np.random.default_rng(1)
    x = np.stack([_tone(0.004 * np.maximum(TAU - t_h, 0.0), p) + 1e-4 * rng.standard_normal(N)
                  for p in (0.3, 2.0)])
    true_end = 0.004 * ramp * T
    line = _line_end(x[0], d) / true_end
    assert line == pytest.approx(ramp * (2 - ramp), abs=0.01)  # the closed form: -(1 - L)^2
    got = onset_fit(d, x)
    assert got is not None and got.u_h == pytest.approx(-ramp)
    assert np.hypot(got.beta[:, 0], got.beta[:, 1]) == pytest.approx(true_end, rel=0.005)
    # the trend (per unit u) is the ramp's slope over the support
    rate = np.hypot(got.beta[:, 2], got.beta[:, 3]) / T
    assert rate == pytest.approx(0.004, rel=0.02)
    assert np.all(got.var_ratio[:2] > 1.0)  # a shorter ramp: a noisier end


def test_a_linear_envelope_keeps_the_line():
    """Noise alone lowers some hinge's residuals a little (gains of 0.1-6 residual variances
    in 14 of 20 draws here): the line stays."""
    d = design_matrix(N, FSD, (W,), T)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        x = np.stack([_tone(0.05 + 0.0005 * (TAU + T), p) + 1e-2 * rng.standard_normal(N)
                      for p in (0.3, 2.0)])
        assert onset_fit(d, x) is None, seed


def test_the_young_tone_frequency_sigma_falls_with_its_age():
    assert young_tone_frequency_std_hz(15.0) == pytest.approx(0.01)
    assert young_tone_frequency_std_hz(math.inf) == 0.0 and young_tone_frequency_std_hz(-1.0) == 0.0


def test_the_young_tone_sigma_goes_through_the_displacement_conversion():
    """``/ w^2`` turns a frequency 1-sigma into ``2 A sigma_f / f`` of amplitude (closed form):
    0.1 m over the slowest growth the rate allows, 2 - 3 x 0.2 = 1.4 mm/s, is 71.4 s old; a hinge's onset overrides that age; no
    significant growth, no term; a track's larger frequency 1-sigma, no term."""
    age = 0.1 / (0.002 - 3 * 0.0002)
    term = 2 * 0.1 * (0.15 / age) / 0.33  # (YOUNG_TONE_CYCLES = 0.15 over the age)
    got = young_tone_amplitude_std_m(0.1, 0.001, 0.33, 0.0, 0.002, 0.0002)
    assert got == pytest.approx(math.hypot(0.001, term))
    got = young_tone_amplitude_std_m(0.1, 0.001, 0.33, 0.0, 0.002, 0.0002, onset_age_s=15.0)
    assert got == pytest.approx(math.hypot(0.001, 2 * 0.1 * 0.01 / 0.33))
    assert young_tone_amplitude_std_m(0.1, 0.001, 0.33, 0.0, 0.002, 0.001) == 0.001
    assert young_tone_amplitude_std_m(0.1, 0.001, 0.33, 0.01, 0.002, 0.0002) == 0.001
