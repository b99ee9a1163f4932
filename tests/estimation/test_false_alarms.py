"""No false VIV over a simulated day of buffeting + traffic + sensor faults, while a real VIV
added to the same stream is still found. Processed at 10 Hz (the estimator decimates to
<= 20 Hz anyway) with 10 s blocks and an update every 10 s to keep the day cheap (~15 s)."""

from __future__ import annotations

import numpy as np

from vivride_ros.estimation import HealthStatus, SensorConfig, TrackState, VivTracker
from vivride_ros.estimation.simulate import deck_ambient, sine_modes, viv_accel

L_M = 1700.0
FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
MODES = sine_modes(FREQS, L_M)
FS = 10.0


def test_a_day_of_buffeting_and_traffic_raises_no_viv_but_a_real_viv_is_found():
    hours = 24.0
    n = int(hours * 3600 * FS)
    xs = [425.0, 850.0]
    rng = np.random.default_rng(2026)
    # 6 mm displacement rms per mode: Rayleigh envelopes reach ~2.5 cm over a day
    sig = deck_ambient(rng, n, FS, xs, L_M, FREQS, 0.006)
    t = np.arange(n) / FS
    t_viv = n / FS - 900.0  # the last 15 minutes: VIV of mode 7 (0.276 Hz), 6 cm
    amp = np.where(t >= t_viv, 0.06, 0.0)
    sensors = [SensorConfig(f"s{i}", x, ("z",), FS) for i, x in enumerate(xs)]
    for k, s in enumerate(sensors):
        shape = np.sin(7 * np.pi * s.x_m / L_M)
        sig[k] = sig[k] + viv_accel(t, 0.276, amp * shape)
    tr = VivTracker(sensors, MODES)
    nb = int(10 * FS)
    false_updates, max_amp, found, candidates = 0, 0.0, None, 0
    for i in range(0, n, nb):
        for s, a in zip(sensors, sig):
            tr.add_block(s.id, float(t[i]), FS, a[i : i + nb])
        r = tr.update(float(t[i]) + 10.0)
        if r.time_s < t_viv:
            false_updates += r.is_viv
            max_amp = max([max_amp] + [tk.amplitude_m for tk in r.tracks])
            candidates += any(tk.evidence is not None and tk.evidence.window_ok for tk in r.tracks)
        elif r.is_viv and found is None:
            found = r
    assert false_updates == 0
    # the 3 cm fast path never had a chance; below it, buffeting passed the physical gate and
    # every one-window criterion for hours, and the persistence curve and span evidence refused it
    assert max_amp < tr.params.amplitude_on_m
    assert candidates * 10.0 > 3600.0
    # 6 cm is under the 7.5 cm evidence amplitude: declared after the span evidence of one
    # correlation time (onset_min_s + 1 / (2 pi 0.276 Hz 0.005) = 140 s) within a window
    p = tr.params
    span_s = p.onset_min_s + p.span_min_tau / (2 * np.pi * 0.276 * p.damping_ratio_min)
    assert found is not None and found.time_s - t_viv <= span_s + p.window_s
    d = found.dominant
    assert d.bridge_mode_index == 6 and abs(d.frequency_hz - 0.276) < 2e-3
    # the buffeting response of the same mode (6 mm rms) adds to the VIV: allow 2.5 of its sigma
    assert abs(d.amplitude_m - 0.06) < 0.015


def _one_sensor_run(a, fs=FS):
    sensors = [SensorConfig("s0", 850.0, ("z",), fs)]
    tr = VivTracker(sensors, MODES)
    nb = int(5 * fs)
    res = []
    for i in range(0, len(a), nb):
        tr.add_block("s0", i / fs, fs, a[i : i + nb])
        res.append(tr.update((i + nb) / fs))
    return res


def test_a_single_huge_heavy_vehicle_transient_is_not_viv():
    rng = np.random.default_rng(1)
    n = int(600 * FS)
    a = rng.normal(0, 0.005, n)
    hv = np.zeros(n)
    k = np.arange(400)
    hv[3000 : 3000 + 400] += 3.0 * np.exp(-0.05 * k) * np.sin(2 * np.pi * 2.5 * k / FS)
    res = _one_sensor_run(a + hv)
    assert not any(r.is_viv for r in res)


def test_offset_and_strong_drift_are_not_viv():
    rng = np.random.default_rng(2)
    n = int(600 * FS)
    t = np.arange(n) / FS
    a = 9.80665 + 0.05 * t / 600 + 0.03 * np.sin(2 * np.pi * t / 1800) + rng.normal(0, 0.005, n)
    res = _one_sensor_run(a)
    assert not any(r.is_viv for r in res)
    assert all(tk.state == TrackState.QUIET for tk in res[-1].tracks)


def test_saturated_sensor_is_flagged():
    n = int(300 * FS)
    t = np.arange(n) / FS
    a = np.clip(viv_accel(t, 0.276, np.full(n, 0.1)), -0.2, 0.2)  # +-0.3 m/s^2 clipped at 0.2
    res = _one_sensor_run(a)
    h = res[-1].sensor_health[0]
    assert h.status == HealthStatus.WARN and "saturation" in h.message
