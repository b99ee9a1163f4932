"""The published 10-minute rule (vivride_ros.estimation.baseline) against closed forms: the RMS
of a sinusoid (A / sqrt 2), the PSD ratio of two tones on bin centres ((A1 / A2)^2), Parseval for
white noise; and the real Bergsoysund ambient alone and with an injected lock-in."""

from __future__ import annotations

import math
import numpy as np
import pytest

from vivride_ros.estimation import ten_minute_rule, viv_events
from vivride_ros.estimation.baseline import BASELINE_NAME, psd_peaks

FS = 10.0
F1, F2 = 40 / 120, 60 / 120  # bin centres of the 120 s Welch segments: no scalloping


def _t(seconds: float) -> np.ndarray:
    return np.arange(int(seconds * FS)) / FS


@pytest.mark.parametrize(("rms", "viv"), [(0.029, False), (0.031, True)])
def test_rms_criterion_is_the_sinusoids_closed_form(rms, viv):
    t = _t(1800)
    x = rms * math.sqrt(2) * np.sin(2 * np.pi * F1 * t) + 9.81  # gravity offset allowed
    x = x + np.random.default_rng(0).normal(0, 1e-4, len(t))
    r = ten_minute_rule(x, FS)
    assert r.start_s.tolist() == [0.0, 600.0, 1200.0] and r.window_s == 600.0
    np.testing.assert_allclose(r.rms_ms2[:, 0], rms, rtol=2e-3)
    np.testing.assert_allclose(r.peak_hz[:, 0], F1)
    assert r.is_viv.tolist() == [viv] * 3
    assert viv_events(r) == ([(0.0, 1800.0)] if viv else [])


@pytest.mark.parametrize(("power_ratio", "viv"), [(9.5, False), (10.5, True)])
def test_peak_ratio_criterion_is_the_two_tones_power_ratio(power_ratio, viv):
    t = _t(600)
    a1 = 0.06
    x = a1 * np.sin(2 * np.pi * F1 * t) + a1 / math.sqrt(power_ratio) * np.sin(2 * np.pi * F2 * t)
    x = x + np.random.default_rng(1).normal(0, 1e-5, len(t))
    r = ten_minute_rule(x, FS)
    assert r.peak_ratio[0, 0] == pytest.approx(power_ratio, rel=1e-3)
    assert bool(r.is_viv[0]) is viv


def test_rms_is_parseval_over_the_band_and_the_whole_signal_without_one():
    rng = np.random.default_rng(2)
    x = rng.normal(0, 0.05, int(600 * FS))  # white: variance 0.05^2 spread over 0..5 Hz
    whole = ten_minute_rule(x, FS, band_hz=None)
    assert whole.rms_ms2[0, 0] == pytest.approx(np.std(x), rel=0.02)
    band = ten_minute_rule(x, FS, band_hz=(0.06, 1.0))
    assert band.rms_ms2[0, 0] == pytest.approx(0.05 * math.sqrt(0.94 / 5.0), rel=0.06)


def test_several_sensors_any_of_them_and_bad_samples():
    t = _t(1200)
    viv = 0.05 * np.sin(2 * np.pi * F1 * t)
    rng = np.random.default_rng(3)
    quiet = rng.normal(0, 0.002, len(t))
    dead = np.full(len(t), np.nan)
    holes = viv.copy()
    holes[::50] = np.nan  # 2 % missing: interpolated
    r = ten_minute_rule(np.column_stack([quiet, holes, dead]), FS, t0_s=1000.0)
    assert r.start_s.tolist() == [1000.0, 1600.0]
    assert r.valid.tolist() == [[True, True, False]] * 2
    assert r.sensor_viv.tolist() == [[False, True, False]] * 2 and r.is_viv.all()
    assert np.isnan(r.rms_ms2[:, 2]).all()
    assert viv_events(r) == [(1000.0, 2200.0)]


def test_events_merge_consecutive_windows_only():
    t = _t(3000)
    a = np.where((t >= 600) & (t < 1200) | (t >= 1800), 0.05, 0.0)
    x = a * np.sin(2 * np.pi * F1 * t) + np.random.default_rng(4).normal(0, 0.002, len(t))
    r = ten_minute_rule(x, FS)
    assert r.is_viv.tolist() == [False, True, False, True, True]
    assert viv_events(r) == [(600.0, 1200.0), (1800.0, 3000.0)]


def test_psd_peaks_are_strict_local_maxima_inside_the_band():
    f = np.arange(10) * 0.1
    p = np.array([9.0, 1, 5, 1, 2, 2, 1, 3, 1, 9])
    # bins 0 and 9 are edges (not peaks); the plateau at 4-5 is not a strict maximum
    assert psd_peaks(f, p, None) == (pytest.approx(0.2), 5.0, 3.0)
    assert psd_peaks(f, p, (0.5, 0.8)) == (pytest.approx(0.7), 3.0, 0.0)
    fp, largest, second = psd_peaks(f, np.ones(10), None)
    assert math.isnan(fp) and math.isnan(largest)


def test_bad_arguments_are_refused_by_name():
    with pytest.raises(ValueError, match="accel_ms2"):
        ten_minute_rule(np.zeros((2, 2, 2)), FS)
    with pytest.raises(ValueError, match="segment_s"):
        ten_minute_rule(np.zeros(100), FS, segment_s=900.0)
    with pytest.raises(ValueError, match="band_hz"):
        ten_minute_rule(np.zeros(100), FS, band_hz=(0.1, 8.0))
    assert BASELINE_NAME == "10-minute rule"


@pytest.fixture(scope="module")
def ambient(bergsoysund):
    return bergsoysund[2]


def test_real_ambient_alone_is_not_viv_and_the_published_level_is(ambient):
    """The real record (8 live sensors, 2 full windows each; the dead pair is not evaluated)
    is not VIV; a lock-in at 1.05x the published 3 cm/s^2 in one sensor is, 0.95x is not."""
    r = ten_minute_rule(ambient, FS)
    assert len(r.start_s) == 2 and not r.is_viv.any()
    assert r.valid[:, :8].all() and not r.valid[:, 8:].any()
    assert np.nanmax(r.rms_ms2) < 0.006
    t = _t(ambient.shape[0] / FS)
    for k, viv in ((1.05, True), (0.95, False)):
        x = ambient[:, 4] + k * 0.03 * math.sqrt(2) * np.sin(2 * np.pi * 0.33 * t + 0.4)
        assert ten_minute_rule(x, FS).is_viv.tolist() == [viv, viv]
