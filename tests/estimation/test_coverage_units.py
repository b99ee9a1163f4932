"""Issue 20 part C in closed form: a clipped tone recovered from its unclipped samples, the
guard band's peak rule, the 1-sigma of an amplitude without a mode shape, the comfort rule
beyond the comfort model's frequencies and the startup check.

Oracles: the amplitudes and phases the signals were made with, closed forms (the clip-duty of a
clipped sine, the order statistics of sensor phases along a wave, checked by Monte Carlo), and
the configuration's own numbers (mode frequencies, rates)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.comfort.beyond import BEYOND_EXPONENT, BEYOND_FACTOR, BeyondRange
from vivride_ros.estimation import SensorConfig, VivTracker
from vivride_ros.estimation.guard import (
    GUARD_ENVELOPE_CV_MAX,
    coverage_warnings,
    guard_key,
    guard_peaks,
    steady_envelope,
)
from vivride_ros.estimation.modeshape import ShapeCandidate, modal_fit, unshaped_ratio, unshaped_sigma_m
from vivride_ros.estimation.nowcast import design_matrix
from vivride_ros.estimation.saturation import (
    find_clipping,
    fit_tones,
    harmonic_order,
    masked_fit,
)
from vivride_ros.estimation.spectrum import windowed_rows

G = 9.80665
FSD = 20.0


def _clipped(amplitude: float, limit: float = 0.4, f: float = 0.328, n: int = 1800,
             seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """An Imu-like record (gravity on it): a tone, a weaker one at 0.55 Hz, noise; clipped to
    g +- limit. Returns (clipped, unclipped)."""
    t = np.arange(n) / FSD
    rng = np.random.default_rng(seed)
    x = (G + amplitude * np.sin(2 * np.pi * f * t + 0.4) + 0.02 * np.sin(2 * np.pi * 0.55 * t)
         + 2e-3 * rng.standard_normal(n))
    return np.clip(x, G - limit, G + limit), x


@pytest.mark.parametrize("amplitude", [0.5, 0.75, 1.0, 1.5])
def test_a_clipped_tone_is_recovered_from_its_unclipped_samples(amplitude):
    """Clipped at 0.4 m/s^2 about gravity, 41-83 % of the window at the limits: the windowed
    DTFT reads the fundamental of the clipped wave (at most 4/pi of the limit, the describing
    function's saturation), the fit of the unclipped samples reads the tone."""
    x, _ = _clipped(amplitude)
    t = np.arange(len(x)) / FSD
    clip = find_clipping(x, factor=1)
    u = 2 / math.pi * math.asin(0.4 / amplitude)  # the closed-form fraction inside the limits
    assert clip is not None and not clip.beyond_use
    assert clip.fraction_clipped == pytest.approx(1 - u, abs=0.02)
    assert clip.high_ms2 == pytest.approx(G + 0.4) and clip.low_ms2 == pytest.approx(G - 0.4)
    rows, scale = windowed_rows(x[None, :])
    dtft = abs(rows[0] @ np.exp(-2j * np.pi * 0.328 * t) * scale)
    assert dtft < min(4 / math.pi * 0.4 + 0.01, 0.92 * amplitude)  # biased low: a lower bound
    c, infl, sigma = fit_tones(x, clip.usable, FSD, [0.328, 0.55], clip)
    assert abs(c[0]) == pytest.approx(amplitude, rel=0.005)
    assert np.angle(c[0] * np.exp(-1j * (0.4 - math.pi / 2))) == pytest.approx(0.0, abs=0.01)
    assert infl[0] > 1.5 and sigma[0] > 0  # noisier than the unclipped window's DTFT
    # without clipping the same fit is the DTFT's estimate
    _, clean = _clipped(amplitude)
    full = fit_tones(clean, np.ones(len(clean), dtype=bool), FSD, [0.328, 0.55])
    assert abs(full[0][0]) == pytest.approx(amplitude, rel=1e-3)
    assert full[1][0] == pytest.approx(1.0, abs=0.05)


def test_a_tone_clipped_deeply_is_saturated_beyond_use_and_named_on_the_sensor():
    """Fewer than 10 % of the samples inside the limits: the amplitude is only a lower bound;
    the sensor's health says so (ERROR), which the observability of issue 20 reads."""
    x, _ = _clipped(4.0)
    clip = find_clipping(x)
    assert clip is not None and clip.beyond_use and clip.fraction_clipped > 0.9
    tr = VivTracker([SensorConfig("s", 330.0, ("z",), FSD)])
    tr.add_block("s", 0.0, FSD, x)
    h = tr.update(len(x) / FSD).sensor_health[0]
    assert h.saturated_beyond_use and h.status.name == "ERROR"
    assert "saturated beyond use" in h.message and h.clipped_fraction > 0.9
    mild = VivTracker([SensorConfig("s", 330.0, ("z",), FSD)])
    mild.add_block("s", 0.0, FSD, _clipped(0.75)[0])
    h = mild.update(len(x) / FSD).sensor_health[0]
    assert not h.saturated_beyond_use and h.status.name == "WARN"
    assert "amplitude fitted to the unclipped samples" in h.message


def test_harmonics_of_a_clipped_tone_are_no_neighbours_of_its_fit():
    """On the samples near a tone's zero crossings its harmonics are nearly proportional to it
    (sin 3x ~ 3 sin x): fitted together, the tone's amplitude is lost; harmonic_order names
    them so the tracker and the safety path leave them out."""
    x, _ = _clipped(1.0)
    clip = find_clipping(x)
    alone = fit_tones(x, clip.usable, FSD, [0.328, 0.55], clip)
    spoilt = fit_tones(x, clip.usable, FSD, [0.328, 0.984, 1.64], clip)
    assert abs(alone[0][0]) == pytest.approx(1.0, rel=0.01) and alone[1][0] < 10
    assert spoilt[1][0] > 10 * alone[1][0]
    assert harmonic_order(0.984, 0.328, 0.02) == 3 and harmonic_order(1.64, 0.328, 0.02) == 5
    assert harmonic_order(0.55, 0.328, 0.02) == 0 and harmonic_order(0.328, 0.984, 0.02) == 0


def test_the_safety_paths_fit_of_a_growing_clipped_tone_is_unbiased_at_the_newest_sample():
    """The short support's tone-with-trend design over the unclipped samples: the amplitude at
    the newest sample and its growth rate of a tone growing 0.8 -> 1.0 m/s^2 over 20 s."""
    n, support = 400, 20.0
    tau = (np.arange(n) - (n - 1)) / FSD
    amp = 1.0 + 0.01 * tau  # 1.0 at tau = 0, growing 0.01 m/s^2 per s
    w = 2 * np.pi * 0.328
    x = G + amp * np.cos(w * tau + 0.7) + 1e-3 * np.random.default_rng(3).standard_normal(n)
    xc = np.clip(x, G - 0.4, G + 0.4)
    clip = find_clipping(xc)
    d = design_matrix(n, FSD, (w,), support)
    b, ratio, var = masked_fit(d, xc, clip.usable, 4, clip)
    c0 = b[0] - 1j * b[1]
    c1 = (b[2] - 1j * b[3]) / support
    assert abs(c0) == pytest.approx(1.0, rel=0.01)
    assert np.angle(c0) == pytest.approx(0.7, abs=0.02)
    assert (c1 / c0).real == pytest.approx(0.01, rel=0.1)
    assert np.all(ratio > 1) and np.all(var > 0)


def test_the_clipped_fits_second_pass_removes_the_truncation_bias():
    """masked_fit's second selection pass: a 1.0 m/s^2 tone at 0.328 Hz with 0.05 m/s^2 noise,
    clipped at 0.4 m/s^2 about gravity (74 % of the samples). A sample near a clip level is
    usable only when its noise pulls it inward (a truncated regression), so a fit over the
    samples the clip leaves reads the tone low (about 0.95); the second pass keeps the samples
    where the *fitted* tone stays SELECT_MARGIN_SIGMA inside the levels, whose noise is not
    selected. Oracle: the tone the record was made with (amplitude 1, phase 0.7 rad)."""
    n, w = 2400, 2 * np.pi * 0.328
    t = np.arange(n) / FSD
    d = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones(n)])
    got, first = [], []
    for seed in range(6):
        x = G + np.cos(w * t + 0.7) + 0.05 * np.random.default_rng(seed).standard_normal(n)
        xc = np.clip(x, G - 0.4, G + 0.4)
        clip = find_clipping(xc)
        assert clip is not None and clip.fraction_clipped == pytest.approx(0.74, abs=0.02)
        b, _ratio, var = masked_fit(d, xc, clip.usable, 2, clip)
        c = complex(b[0], -b[1])
        assert abs(c) == pytest.approx(1.0, abs=4.0 * math.sqrt(var[0]))
        assert np.angle(c) == pytest.approx(0.7, abs=0.03)
        got.append(abs(c))
        first.append(abs(complex(*masked_fit(d, xc, clip.usable, 2)[0] * (1, -1))))
    assert np.mean(got) == pytest.approx(1.0, abs=0.015)
    assert np.mean(first) < 0.97  # (the one pass: the bias the second removes)


def test_the_largest_sensor_amplitude_without_a_shape_gets_the_one_sigma_phases_allow():
    """n sensors at independent uniform phases along a wave of unknown shape: the antinode over
    the largest sensor amplitude exceeds unshaped_ratio(n) with probability 1 - 0.977 (Monte
    Carlo), and a floor without a shape gets the 1-sigma that makes floor + 2 sigma that
    bound; with a configured mode near the frequency nothing changes."""
    rng = np.random.default_rng(0)
    for n in (2, 3, 4, 8):
        ratio = 1 / np.abs(np.sin(rng.uniform(0, np.pi, (50_000, n)))).max(axis=1)
        assert np.mean(ratio > unshaped_ratio(n)) == pytest.approx(0.023, abs=0.002)
    assert unshaped_ratio(4) == pytest.approx(1.74, abs=0.01)
    c = np.array([0.02, 0.05, -0.03, 0.01]) * np.exp(0.3j)
    sig = np.full(4, 1e-4)
    plain = modal_fit(c, sig, [], -1)
    wide = modal_fit(c, sig, [], -1, unshaped=True)
    assert wide.amplitude_m == plain.amplitude_m == pytest.approx(0.05)
    assert wide.amplitude_m + 2 * wide.amplitude_std_m == pytest.approx(
        0.05 * unshaped_ratio(4), rel=1e-3)
    assert unshaped_sigma_m(0.05, 4) == pytest.approx(0.05 * (unshaped_ratio(4) - 1) / 2)
    psi = np.array([0.4, 1.0, -0.6, 0.2])
    shaped = modal_fit(0.05 * psi * np.exp(0.3j), sig, [ShapeCandidate(0, psi)], 0, unshaped=True)
    assert shaped.basis == "shape" and shaped.amplitude_std_m < 1e-3


def _spectrum(x: np.ndarray) -> np.ndarray:
    rows, scale = windowed_rows(np.atleast_2d(x))
    spec = np.fft.rfft(rows, axis=1) * scale
    return (spec.real ** 2 + spec.imag ** 2).sum(axis=0)


def test_the_guard_band_finds_a_tone_beyond_the_band_but_not_traffic():
    """Traffic-like noise band-limited to 1-5 Hz (0.01 m/s^2 rms, the scenarios') on one sensor:
    no guard-band peak in 40 independent windows (the 20 dB rule); a 0.05 m/s^2 tone at 1.2 Hz,
    and a tone on the band's edge (1.03 Hz), are found; a peak the band already holds is not
    found twice."""
    n, df = 1800, FSD / 1800
    rng = np.random.default_rng(7)
    t = np.arange(n) / FSD
    gain = ((np.fft.rfftfreq(n, 1 / FSD) >= 1.0) & (np.fft.rfftfreq(n, 1 / FSD) <= 5.0))
    found = 0
    for _ in range(40):
        y = np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * gain, n)
        y *= 0.01 / y.std()
        found += len(guard_peaks(_spectrum(y), df, 1.0, 8.0, FSD, []))
        if _ == 0:
            k12 = guard_peaks(_spectrum(y + 0.05 * np.sin(2 * np.pi * 1.2 * t)), df, 1.0, 8.0,
                              FSD, [])
            k103 = guard_peaks(_spectrum(y + 0.05 * np.sin(2 * np.pi * 1.03 * t)), df, 1.0,
                               8.0, FSD, [])
            held = guard_peaks(_spectrum(y + 0.05 * np.sin(2 * np.pi * 1.03 * t)), df, 1.0, 8.0,
                               FSD, [round(1.03 / df)])
    assert found == 0
    assert [round(k * df, 2) for k in k12] == [1.2]
    assert [round(k * df, 2) for k in k103] == [1.03] and held == []
    assert guard_peaks(_spectrum(y), df, 1.0, 1.0, FSD, []) == []  # off
    assert guard_key(1.2) == guard_key(1.2004) != guard_key(1.23)


def test_a_heavy_vehicles_burst_is_no_steady_tone():
    """The scenarios' burst (peak at tau = 0.8 s, 3 Hz carrier) against a steady and a growing
    tone at the same frequency, over a 90 s window."""
    t = np.arange(1800) / FSD
    d = np.maximum(t - 40.0, 0.0)
    burst = 0.08 * (d / 0.8) * np.exp(1 - d / 0.8) * np.sin(2 * np.pi * 3.0 * d)
    noise = 1e-4 * np.random.default_rng(2).standard_normal(len(t))
    assert not steady_envelope([burst + noise], FSD, 3.0)
    assert steady_envelope([0.05 * np.sin(2 * np.pi * 3.0 * t) + noise], FSD, 3.0)
    assert steady_envelope([0.05 * t / 90 * np.sin(2 * np.pi * 3.0 * t) + noise], FSD, 3.0)
    assert GUARD_ENVELOPE_CV_MAX >= 0.52  # a random narrow-band response (Rayleigh) still counts


def test_comfort_beyond_the_model_is_judged_at_its_top_with_the_documented_amplitude():
    calls = []

    def model(vehicle, speeds, f, amp):  # noqa: ANN001, ANN202
        calls.append((f, amp))
        return f

    beyond = BeyondRange(model, 1.0)
    assert beyond("bus", np.array([40.0]), 0.5, 0.01) == 0.5
    assert beyond("bus", np.array([40.0]), 4.0, 0.001) == 1.0
    assert calls[-1][1] == pytest.approx(BEYOND_FACTOR * 0.001 * 4.0 ** BEYOND_EXPONENT)
    assert beyond("bus", np.array([40.0]), 4.0, 0.0) == 4.0  # no motion: the road alone


def test_the_startup_check_names_what_the_configuration_leaves_uncovered():
    modes = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
    shipped = coverage_warnings((0.06, 1.0), 8.0, modes, 0.15, [None] * 4)
    assert [lv for lv, _ in shipped] == ["INFO"]
    assert f"{0.557 * 1.15:.3g}-2 Hz" in shipped[0][1]  # above the highest mode, no shape
    off = dict(coverage_warnings((0.06, 1.0), 0.0, modes, 0.15))
    assert "guard band is off" in off["WARN"]
    high = coverage_warnings((0.06, 0.5), 8.0, modes, 0.15, [4.0, 100.0])
    text = " ".join(t for lv, t in high if lv == "WARN")
    assert "0.557 Hz lie above estimator.band_hi_hz 0.5" in text
    assert "fs_hz 4 Hz" in text and "100" not in text.split("fs_hz")[1]
