"""The real Bergsoysund ambient record (../shared/data): no VIV on its own; injected VIV of
known frequency and amplitude is found, within the accuracies verified on white noise."""

from __future__ import annotations

import math
import numpy as np
import pytest
from scipy.signal import welch

from vivride_ros.estimation import SensorConfig, TrackState, VivTracker, estimate_viv
from vivride_ros.estimation.simulate import viv_accel
from vivride_ros.estimation.spectrum import crb_frequency_std_hz

FS_HZ = 10.0


@pytest.fixture(scope="module")
def ambient(bergsoysund):
    return bergsoysund


def _windows(n, length):
    return [(i, i + length) for i in range(0, n - length + 1, length // 2)]


def test_ambient_alone_never_reads_as_viv(ambient):
    names, _, acc = ambient
    live = [i for i in range(acc.shape[1]) if np.isfinite(acc[:, i]).any()]
    assert len(live) == 8  # 6S/6N are dead in this record
    largest = 0.0
    for i in live:
        for a, b in _windows(acc.shape[0], 1200):
            e = estimate_viv(acc[a:b, i], FS_HZ)
            assert not e.is_viv, (names[i], a, e)
            largest = max(largest, e.amplitude_m)
    # the ambient response is more than an order of magnitude below the 3 cm gate
    assert largest < 0.003


@pytest.mark.parametrize(("f0", "amp_m"), [(0.33, 0.05), (0.33, 0.2), (0.121, 0.1), (0.496, 0.04)])
def test_injected_viv_is_found_with_crb_level_frequency_and_3pct_amplitude(ambient, f0, amp_m):
    _, _, acc = ambient
    n = acc.shape[0]
    t = np.arange(n) / FS_HZ
    viv = viv_accel(t, f0, np.full(n, amp_m), phase_rad=0.7)
    f_err, a_err, crbs = [], [], []
    for i in range(8):
        noise = acc[:, i]
        # independent noise level: Welch PSD of the ambient record at f0 -> equivalent white sigma
        fw, pw = welch(noise, FS_HZ, nperseg=1024)
        sigma = math.sqrt(float(np.interp(f0, fw, pw)) * FS_HZ / 2)
        for a, b in _windows(n, 1200):
            e = estimate_viv(noise[a:b] + viv[a:b], FS_HZ)
            assert e.is_viv, e
            f_err.append(e.frequency_hz - f0)
            a_err.append(e.amplitude_m / amp_m - 1)
            crbs.append(crb_frequency_std_hz(amp_m * (2 * np.pi * f0) ** 2, sigma, b - a, FS_HZ))
    rmse = math.sqrt(np.mean(np.square(f_err)))
    assert rmse < 2.0 * math.sqrt(np.mean(np.square(crbs))), (rmse, np.mean(crbs))
    assert np.max(np.abs(a_err)) < 0.03


def test_tracker_stays_quiet_on_the_whole_record_and_flags_the_dead_sensors(ambient):
    names, pos, acc = ambient
    sensors = [SensorConfig(nm, float(pos[i, 0] + 300.0), ("z",), FS_HZ)
               for i, nm in enumerate(names)]
    tr = VivTracker(sensors)
    n = acc.shape[0]
    result = None
    for start in range(0, n, 10):
        for i, nm in enumerate(names):
            tr.add_block(nm, start / FS_HZ, FS_HZ, acc[start : start + 10, i])
        if start % 50 == 40:
            result = tr.update((start + 10) / FS_HZ)
            assert not result.is_viv
            assert all(t.state == TrackState.QUIET for t in result.tracks)
    result = tr.update(n / FS_HZ)
    assert result is not None and not result.stale and result.sensors_ok == 8
    health = {h.sensor_id: h for h in result.sensor_health}
    for dead in ("6S", "6N"):
        assert health[dead].status.name == "STALE"
        assert health[dead].nan_dropped == n and health[dead].samples == 0
    assert all(health[nm].status.name == "OK" for nm in names[:8]), [health[nm] for nm in names]
    assert all(health[nm].samples == n and health[nm].nan_dropped == 0 for nm in names[:8])
