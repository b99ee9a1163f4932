"""Frequency and amplitude accuracy of the single-window estimator against outside oracles:
the Cramer-Rao bound (Rife & Boorstyn 1974) for a tone in white noise, closed forms of the Hann
window, the block-mean (boxcar) gain, and injected tones of known frequency and amplitude."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.estimation import estimate_viv
from vivride_ros.estimation.spectrum import (
    accel_to_displacement_m,
    block_mean,
    block_mean_gain,
    crb_frequency_std_hz,
    hann_interpolate,
    hann_spectrum,
)

FS_HZ = 20.0
WINDOW_S = 120.0
N = int(FS_HZ * WINDOW_S)
T_S = np.arange(N) / FS_HZ


def _monte_carlo(f_base: float, snr_db: float, method: str, trials: int, seed: int):
    rng = np.random.default_rng(seed)
    amp = 0.1
    sigma = amp / math.sqrt(2 * 10 ** (snr_db / 10))
    f_err, a_err, f_std = [], [], []
    for _ in range(trials):
        f0 = f_base + rng.uniform(-0.5, 0.5) / WINDOW_S
        x = amp * np.cos(2 * np.pi * f0 * T_S + rng.uniform(0, 2 * np.pi))
        x = x + rng.normal(0, sigma, N)
        e = estimate_viv(x, FS_HZ, method=method)
        f_err.append(e.frequency_hz - f0)
        a_err.append(e.accel_amplitude_ms2 / amp - 1)
        f_std.append(e.frequency_std_hz)
    crb = crb_frequency_std_hz(amp, sigma, N, FS_HZ)
    return math.sqrt(np.mean(np.square(f_err))) / crb, np.abs(a_err), np.mean(f_std) / crb


@pytest.mark.parametrize("f_base", [0.1, 0.33])
@pytest.mark.parametrize("snr_db", [0.0, 10.0, 20.0, 30.0, 40.0])
def test_frequency_error_within_twice_the_cramer_rao_bound(f_base, snr_db):
    seed = int(snr_db * 10 + f_base * 1000)
    ratio, a_err, reported = _monte_carlo(f_base, snr_db, "nls", 40, seed=seed)
    assert ratio < 2.0, f"rmse / CRB = {ratio:.2f}"
    # the reported 1-sigma is honest: within a factor 2 of the observed error
    assert 0.5 < reported / ratio < 2.0
    if snr_db >= 10:
        # "under 3 %" read as a 3-sigma statement: the rms error must stay below 1 %
        # (the amplitude CRB at 10 dB and N = 2400 is 0.65 %; single 4-5 sigma draws happen)
        rms = math.sqrt(np.mean(np.square(a_err)))
        assert rms < 0.01, f"amplitude rms error {rms:.4f}"
        assert np.percentile(a_err, 95) < 0.03


def test_hann3_alone_is_within_three_times_the_bound_near_dc():
    # 12 cycles in the window: the negative-frequency image is 24 bins away
    ratio, a_err, _ = _monte_carlo(0.1, 30.0, "hann3", 40, seed=7)
    assert ratio < 3.0
    assert a_err.max() < 0.01


@pytest.mark.parametrize("delta", [-0.45, -0.2, 0.0, 0.13, 0.37])
def test_hann_interpolation_is_exact_for_a_clean_tone(delta):
    k = 30
    f0 = (k + delta) / WINDOW_S
    x = 0.7 * np.cos(2 * np.pi * f0 * T_S + 0.3)
    s = hann_spectrum(x, FS_HZ)
    mags = np.abs(s.value[k - 1 : k + 2])
    d_hat, a_hat = hann_interpolate(*map(float, mags))
    assert abs(d_hat - delta) < 2e-3
    assert a_hat == pytest.approx(0.7, rel=2e-3)


def test_block_mean_gain_matches_a_direct_measurement():
    fs, m, f = 100.0, 5, 0.9
    t = np.arange(200_000) / fs
    y = block_mean(np.cos(2 * np.pi * f * t), m)
    measured = 2 * np.abs(np.mean(y * np.exp(-2j * np.pi * f * (np.arange(len(y)) * m + 2) / fs)))
    assert float(block_mean_gain(f, fs, m)) == pytest.approx(measured, rel=1e-3)


def test_displacement_is_acceleration_over_omega_squared():
    assert accel_to_displacement_m(1.0, 1.0 / (2 * np.pi)) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="frequency_hz"):
        accel_to_displacement_m(1.0, 0.0)


def test_displacement_amplitude_survives_offset_gravity_and_drift_at_100_hz():
    fs = 100.0
    t = np.arange(int(90 * fs)) / fs
    f0, a_m = 0.2833, 0.12
    accel = -((2 * np.pi * f0) ** 2) * a_m * np.sin(2 * np.pi * f0 * t) + 9.80665 + 1e-4 * t
    e = estimate_viv(accel, fs)
    assert e.frequency_hz == pytest.approx(f0, abs=1e-4)
    assert e.amplitude_m == pytest.approx(a_m, rel=0.01)
    assert e.is_viv


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"accel": np.zeros((10, 2)), "fs_hz": 10.0}, "1-D"),
        ({"accel": np.zeros(2000), "fs_hz": 0.0}, "fs_hz"),
        ({"accel": np.zeros(200), "fs_hz": 10.0}, "cycles"),
        ({"accel": np.zeros(2000), "fs_hz": 10.0, "band_hz": (0.5, 0.1)}, "band_hz"),
        ({"accel": np.zeros(2000), "fs_hz": 10.0, "method": "fft"}, "method"),
        ({"accel": np.full(2000, np.nan), "fs_hz": 10.0}, "NaN"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_value(kwargs, match):
    with pytest.raises(ValueError, match=match):
        estimate_viv(**kwargs)


def test_a_few_nan_samples_are_interpolated_not_propagated():
    t = np.arange(1200) / 10.0
    x = -((2 * np.pi * 0.3) ** 2) * 0.05 * np.sin(2 * np.pi * 0.3 * t)
    x[[5, 300, 301, 900]] = [np.nan, np.inf, -np.inf, np.nan]
    e = estimate_viv(x, 10.0)
    assert math.isfinite(e.amplitude_m) and e.amplitude_m == pytest.approx(0.05, rel=0.01)
