"""The amplitude of now (issue 9): at the newest sample, not at the 90 s window's centre.

Oracles: injected signals of known amplitude envelope; the empirical scatter over noise
realisations for the reported 1-sigma.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.estimation import SensorConfig, VivTracker
from vivride_ros.estimation.nowcast import Nowcaster
from vivride_ros.estimation.simulate import sine_modes, viv_accel

L_M = 1700.0
FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
MODES = sine_modes(FREQS, L_M)
FS = 20.0
XS = [425.0, 850.0, 1275.0]
SENSORS = [SensorConfig(f"s{i}", x, ("z",), FS) for i, x in enumerate(XS)]


def _signals(t: np.ndarray, amp: np.ndarray, noise: float, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [viv_accel(t, 0.276, amp * math.sin(7 * math.pi * x / L_M), phase_rad=0.4)
            + rng.normal(0, noise, t.size) for x in XS]


def _run(t: np.ndarray, sig: list[np.ndarray], update_s: float = 5.0):
    """Feed 1 s blocks; a full update every ``update_s``; the amplitude of now every second."""
    tr = VivTracker(SENSORS, MODES)
    nc = Nowcaster(tr)
    out = []
    nb = int(FS)
    for i in range(0, t.size, nb):
        for s, a in zip(SENSORS, sig):
            tr.add_block(s.id, float(t[i]), FS, a[i:i + nb])
        now = float(t[i]) + 1.0
        if round(now) % update_s == 0:
            r = tr.update(now)
            nc.refresh(r.tracks, now, r.stale)
            out.append((now, r, nc.estimate(now)))
    return out


def _mode7(estimates):
    return next((e for e in estimates if abs(e.frequency_hz - 0.276) < 0.01), None)


def test_amplitude_of_now_follows_a_linear_ramp_while_the_window_lags_half_a_window():
    t = np.arange(int(330 * FS)) / FS
    amp = np.clip((t - 150.0) / 120.0, 0.0, 1.0) * 0.25  # 0 -> 0.25 m over 120 s
    res = _run(t, _signals(t, amp, 0.02, 1))
    checked = 0
    for now, r, est in res:
        e = _mode7(est)
        if not 200.0 <= now <= 265.0 or e is None:
            continue
        true_now = float(np.interp(e.time_s, t, amp))
        assert e.amplitude_m == pytest.approx(true_now, abs=max(3 * e.amplitude_std_m, 0.004)), now
        assert e.growth_rate_m_s == pytest.approx(0.25 / 120.0, rel=0.25)
        tr = next(k for k in r.tracks if abs(k.frequency_hz - 0.276) < 0.01)
        # the 90 s Hann window's amplitude belongs to its centre, ~45 s back on the ramp
        assert tr.amplitude_m < float(np.interp(now - 30.0, t, amp))
        checked += 1
    assert checked >= 10


def test_reported_sigma_matches_the_scatter_and_reflects_the_short_support():
    t = np.arange(int(100 * FS)) / FS
    amp = np.full(t.size, 0.05)
    now_amps, now_sig, long_sig = [], [], []
    for seed in range(30):
        (now, r, est), = _run(t, _signals(t, amp, 0.05, 100 + seed), update_s=100.0)
        e = _mode7(est)
        now_amps.append(e.amplitude_m)
        now_sig.append(e.amplitude_std_m)
        long_sig.append(next(k for k in r.tracks if abs(k.frequency_hz - 0.276) < 0.01).amplitude_std_m)
    scatter = float(np.std(now_amps, ddof=1))
    reported = float(np.mean(now_sig))
    assert 0.7 < reported / scatter < 1.4, (reported, scatter)
    assert abs(np.mean(now_amps) - 0.05) < 3 * scatter / math.sqrt(len(now_amps)) + 0.001
    # ~22 s of support with an amplitude trend vs the 90 s window's mean: ~4x the sigma
    assert reported > 2.5 * float(np.mean(long_sig))


def test_a_fast_onset_after_quiet_is_not_clipped_and_a_spike_is():
    """Spikes are clipped on the support's own scale: a VIV growing out of quiet data is never
    clipped by the quieter scale of an older window."""
    t = np.arange(int(130 * FS)) / FS
    amp = np.clip((t - 100.0) / 30.0, 0.0, 1.0) * 0.15  # quiet, then 0 -> 0.15 m in the last 30 s
    sig = _signals(t, amp, 0.01, 7)
    sig[0][int(127 * FS)] += 40.0  # a 40 m/s^2 spike on one sensor, 3 s before the end
    (now, r, est), = _run(t, sig, update_s=130.0)
    e = max(est, key=lambda c: c.amplitude_m)
    assert abs(e.frequency_hz - 0.276) < 0.01
    assert e.amplitude_m == pytest.approx(0.15, rel=0.08)


#: A flat noise background b with one peak over bins 44-49 on a 900-sample, 10 Hz window, seen as
#: two components (a tracked mode and a short-window peak of the same motion).
N_NOISE, FS_NOISE, B_NOISE = 900, 10.0, 2e-6
DF_NOISE = FS_NOISE / N_NOISE


def _peaked_noise():  # noqa: ANN202
    from vivride_ros.estimation.nowcast import _SensorNoise

    raw = np.full(N_NOISE // 2 + 1, B_NOISE)
    raw[44:50] += 50 * B_NOISE
    return _SensorNoise(raw.copy(), N_NOISE, FS_NOISE, (-1e9, 1e9), raw=raw)


def _background_only(noise) -> None:  # noqa: ANN001
    """An estimator of a tone at the peak that fits both components sees only the background
    as noise: closed form ``var = 2 df sum_k b |H_k|^2``."""
    from vivride_ros.estimation.nowcast import estimator_variance, response_power

    t = np.arange(N_NOISE) / FS_NOISE
    w = 2 * math.pi * 46.0 * DF_NOISE
    rows = np.stack([np.cos(w * t), np.sin(w * t)]) * (2.0 / N_NOISE)
    h2 = response_power(rows, N_NOISE)
    var = estimator_variance(h2, noise, [1, -1])
    assert var == pytest.approx(2.0 * DF_NOISE * (h2 @ np.full(h2.shape[1], B_NOISE)), rel=1e-9)


def test_overlapping_peaks_handled_together_leave_the_background_as_noise():
    """Two components whose peak bins overlap, both fitted by one estimator: its noise is the
    background under them, each bin counted once. Subtracting the shared bins' excess twice
    drove the variance to 0, i.e. an infinite weight for that sensor: on the shipped layout one
    sensor near a node of 0.496 Hz then carried the fit alone and the amplitude came out 4x too
    large (16 unfounded restrictions in 3 h of buffeting)."""
    noise = _peaked_noise()
    noise.exclude({1: 45.2 * DF_NOISE, -1: 47.6 * DF_NOISE})
    _background_only(noise)


def test_a_peak_that_moves_leaves_no_excess_in_the_noise_where_another_overlaps_it():
    """Components excluded one after another (a new one, then one whose peak moved) must leave
    the same spectrum as all excluded at once: the background under the peak. Excluding them
    incrementally put the moved peak's excess back into bins the other had re-interpolated:
    the VIV peak itself became noise (a 1-sigma 8x too large at a noise refresh)."""
    noise = _peaked_noise()
    noise.exclude({1: 45.2 * DF_NOISE})
    noise.exclude({1: 45.2 * DF_NOISE, -1: 47.6 * DF_NOISE})
    noise.exclude({1: 46.3 * DF_NOISE, -1: 47.6 * DF_NOISE})  # the tracked peak moved
    assert noise.psd[40:53] == pytest.approx(np.full(13, B_NOISE), rel=1e-12)
    _background_only(noise)
