"""Streaming tracker: detection delay, mode switching, antinode least squares, multi-mode,
and every kind of bad input. Oracles: injected signals with known frequency, amplitude, mode
shape and timing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.estimation import (
    HealthStatus,
    Mode,
    SensorConfig,
    TrackerParams,
    TrackState,
    VivTracker,
)
from vivride_ros.estimation.simulate import sine_modes, viv_accel

L_M = 1700.0
FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
MODES = sine_modes(FREQS, L_M)
FS = 20.0


def _shape(mode_index, x):
    return math.sin((mode_index + 1) * math.pi * x / L_M)


def _sensors(xs, fs=FS):
    return [SensorConfig(f"s{i}", x, ("z",), fs) for i, x in enumerate(xs)]


def _signals(sensors, t, components, noise_ms2, seed):
    """components: list of (mode_index, amplitude_m array at the antinode)."""
    rng = np.random.default_rng(seed)
    out = []
    for s in sensors:
        a = rng.normal(0, noise_ms2, len(t))
        for mi, amp in components:
            a = a + viv_accel(t, FREQS[mi], amp * _shape(mi, s.x_m), phase_rad=0.3 * mi)
        out.append(a)
    return out


def _run(tracker, sensors, t, signals, block_s=1.0, update_s=5.0, fs=FS):
    nb = int(block_s * fs)
    results = []
    for i in range(0, len(t), nb):
        for s, a in zip(sensors, signals):
            tracker.add_block(s.id, float(t[i]), fs, a[i : i + nb])
        end = float(t[min(i + nb, len(t) - 1)])
        if round((i + nb) / fs) % update_s == 0:
            results.append(tracker.update(end))
    return results


def test_detection_within_one_window_after_the_amplitude_crosses_the_evidence_amplitude():
    """The fast path: a lock-in past ``evidence_amplitude_multiple * amplitude_on_m`` (7.5 cm)
    is declared within one window of the true crossing (the one-window criteria for
    ``onset_min_s``, the estimate lagging by about half a window), and not before the 3 cm
    gate (below 7.5 cm it needs a span of one correlation time, 140 s here, past the 3 cm)."""
    sensors = _sensors([425.0, 850.0, 1275.0])
    t = np.arange(int(500 * FS)) / FS
    amp = np.clip((t - 100.0) / 200.0, 0, 1) * 0.1  # 0 -> 0.1 m over 200 s
    sig = _signals(sensors, t, [(6, amp)], 0.01, 1)
    tr = VivTracker(sensors, MODES)
    res = _run(tr, sensors, t, sig)
    p = tr.params
    t_gate = 100.0 + 200.0 * p.amplitude_on_m / 0.1
    t_cross = 100.0 + 200.0 * p.evidence_amplitude_multiple * p.amplitude_on_m / 0.1
    first = next(r.time_s for r in res if r.is_viv)
    assert first > t_gate + p.onset_min_s
    delay = first - t_cross
    assert 0 < delay <= p.window_s, delay
    final = res[-1].dominant
    assert final is not None and final.state == TrackState.LOCKED
    assert final.bridge_mode_index == 6
    assert final.frequency_hz == pytest.approx(0.276, abs=3 * final.frequency_std_hz + 1e-4)
    assert final.amplitude_m == pytest.approx(0.1, rel=0.05)
    assert final.event_start_s == pytest.approx(first)
    # nothing before the crossing
    assert not any(r.is_viv for r in res if r.time_s < t_cross)


@pytest.mark.parametrize("override", [False, True])
def test_antinode_amplitude_from_three_sensors_off_the_antinode(override):
    # mode 5 (0.197 Hz): psi = 0.924, -0.707, 0.924 -- no sensor at the antinode
    xs = [212.5, 425.0, 1487.5]
    sensors = _sensors(xs)
    if override:  # the mode-shape value from sensors.yaml wins over the bridge model
        sensors = [SensorConfig(s.id, s.x_m, ("z",), FS, mode_shape=_shape(4, s.x_m))
                   for s in sensors]
        modes = [Mode(m.frequency_hz, lambda x: 1.0) for m in MODES]
    else:
        modes = MODES
    t = np.arange(int(300 * FS)) / FS
    sig = _signals(sensors, t, [(4, np.full(len(t), 0.08))], 0.02, 2)
    tr = VivTracker(sensors, modes)
    d = _run(tr, sensors, t, sig)[-1].dominant
    assert d is not None and d.bridge_mode_index == 4
    assert d.amplitude_m == pytest.approx(0.08, rel=0.05)
    expected = [0.08 * abs(_shape(4, x)) for x in xs]
    np.testing.assert_allclose(d.sensor_amplitude_m, expected, rtol=0.05)
    assert d.amplitude_std_m < 0.05 * d.amplitude_m
    assert d.state == TrackState.LOCKED


def test_without_modes_the_amplitude_is_the_largest_sensor_amplitude():
    sensors = _sensors([212.5, 425.0])
    t = np.arange(int(200 * FS)) / FS
    sig = _signals(sensors, t, [(4, np.full(len(t), 0.08))], 0.02, 3)
    d = _run(VivTracker(sensors), sensors, t, sig)[-1].dominant
    assert d.bridge_mode_index == -1
    assert d.amplitude_m == pytest.approx(0.08 * _shape(4, 212.5), rel=0.05)


def test_locked_mode_switch_from_0276_to_0381_hz_gets_a_new_track():
    sensors = _sensors([425.0, 850.0, 1275.0])
    t = np.arange(int(900 * FS)) / FS
    a1 = np.interp(t, [0, 60, 400, 460], [0, 0.08, 0.08, 0.0])
    a2 = np.interp(t, [0, 430, 500, 900], [0, 0.0, 0.07, 0.07])
    sig = _signals(sensors, t, [(6, a1), (8, a2)], 0.01, 4)
    tr = VivTracker(sensors, MODES)
    res = _run(tr, sensors, t, sig)
    at = {round(r.time_s): r for r in res}
    d1 = at[350].dominant
    assert d1.state == TrackState.LOCKED and d1.bridge_mode_index == 6
    d2 = at[900].dominant
    assert d2.state == TrackState.LOCKED and d2.bridge_mode_index == 8
    assert d2.track_id != d1.track_id
    assert d2.frequency_hz == pytest.approx(0.381, abs=1e-3)
    assert d2.amplitude_m == pytest.approx(0.07, rel=0.05)
    old = [tk for tk in res[-1].tracks if tk.track_id == d1.track_id]
    assert not old or old[0].state in (TrackState.DECAYING, TrackState.QUIET)
    # the first track went through DECAYING (no jump from LOCKED to QUIET)
    states = [next((tk.state for tk in r.tracks if tk.track_id == d1.track_id), None) for r in res]
    seq = [s for i, s in enumerate(states) if s is not None and (i == 0 or s != states[i - 1])]
    assert seq[:4] == [TrackState.QUIET, TrackState.ONSET, TrackState.LOCKED, TrackState.DECAYING]
    # never flaps: at most one ONSET per track
    assert seq.count(TrackState.ONSET) == 1


def test_two_simultaneous_modes_are_both_locked():
    sensors = _sensors([212.5, 425.0, 850.0, 1275.0])
    t = np.arange(int(300 * FS)) / FS
    sig = _signals(sensors, t, [(6, np.full(len(t), 0.06)), (8, np.full(len(t), 0.05))], 0.01, 5)
    r = _run(VivTracker(sensors, MODES), sensors, t, sig)[-1]
    locked = {tk.bridge_mode_index: tk for tk in r.tracks if tk.state == TrackState.LOCKED}
    assert set(locked) == {6, 8}
    assert locked[6].amplitude_m == pytest.approx(0.06, rel=0.05)
    assert locked[8].amplitude_m == pytest.approx(0.05, rel=0.05)
    assert r.dominant.bridge_mode_index == 6


# ---------------------------------------------------------------------------------------------
# bad input


def _steady(seconds=200.0, fs=100.0, amp=0.06, seed=6):
    sensors = _sensors([850.0], fs)
    t = np.arange(int(seconds * fs)) / fs
    rng = np.random.default_rng(seed)
    a = viv_accel(t, 0.276, np.full(len(t), amp)) + rng.normal(0, 0.01, len(t)) + 9.81
    return sensors, t, a


def _summary(r):
    return [(tk.track_id, tk.state, round(tk.frequency_hz, 9), round(tk.amplitude_m, 9))
            for tk in r.tracks]


def test_nan_and_inf_are_dropped_counted_and_never_propagated():
    sensors, t, a = _steady()
    a = a.copy()
    bad = np.random.default_rng(0).choice(len(a), 300, replace=False)
    a[bad[:150]] = np.nan
    a[bad[150:]] = np.inf
    tr = VivTracker(sensors, MODES)
    for i in range(0, len(t), 100):
        tr.add_block("s0", t[i], 100.0, a[i : i + 100])
    r = tr.update(t[-1])
    h = r.sensor_health[0]
    assert h.nan_dropped == 300 and h.samples == len(t) - 300
    d = r.dominant
    assert math.isfinite(d.amplitude_m) and d.amplitude_m == pytest.approx(0.06, rel=0.03)


def test_out_of_order_and_duplicated_blocks_give_the_in_order_answer():
    sensors, t, a = _steady()
    blocks = [(t[i], a[i : i + 100]) for i in range(0, len(t), 100)]
    ref = VivTracker(sensors, MODES)
    for t0, x in blocks:
        ref.add_block("s0", t0, 100.0, x)
    expected = ref.update(t[-1])
    rng = np.random.default_rng(1)
    order = list(range(len(blocks)))
    for i in range(0, len(order) - 4, 4):  # shuffle within 4-block (4 s) groups
        grp = order[i : i + 4]
        rng.shuffle(grp)
        order[i : i + 4] = grp
    tr = VivTracker(sensors, MODES)
    for k in order:
        tr.add_block("s0", blocks[k][0], 100.0, blocks[k][1], sequence=k)
        if k % 7 == 0:  # re-sent block
            tr.add_block("s0", blocks[k][0], 100.0, blocks[k][1], sequence=k)
    got = tr.update(t[-1])
    h = got.sensor_health[0]
    assert h.out_of_order > 0 and h.duplicates == 100 * len([k for k in order if k % 7 == 0])
    assert h.samples == len(t)
    e, g = expected.dominant, got.dominant
    assert g.frequency_hz == pytest.approx(e.frequency_hz, rel=1e-9)
    assert g.amplitude_m == pytest.approx(e.amplitude_m, rel=1e-9)


def test_blocks_later_than_the_ring_are_dropped_and_counted():
    sensors, t, a = _steady()
    tr = VivTracker(sensors, MODES)
    for i in range(0, len(t), 100):
        tr.add_block("s0", t[i], 100.0, a[i : i + 100])
    tr.add_block("s0", 1.0, 100.0, a[100:200])  # 199 s late
    h = tr.update(t[-1]).sensor_health[0]
    assert h.late_dropped == 100 and h.out_of_order == 1


def test_gap_longer_than_the_limit_resets_the_window_and_marks_stale():
    sensors, t, a = _steady(300.0)
    tr = VivTracker(sensors, MODES, gap_limit_s=2.0)
    for i in range(0, len(t), 100):
        if 150 * 100 <= i < 155 * 100:  # 5 s without data
            continue
        tr.add_block("s0", t[i], 100.0, a[i : i + 100])
    r = tr.update(t[-1])
    h = r.sensor_health[0]
    assert h.gaps == 1 and "gap" in h.message
    # 145 s after the gap the window (90 s) is full again
    assert not r.stale
    r = tr.update(t[-1] + 0.5)
    assert r.sensor_health[0].status == HealthStatus.OK and r.sensor_health[0].gaps == 1
    # directly after a gap: stale
    tr2 = VivTracker(sensors, MODES, gap_limit_s=2.0)
    for i in range(0, 150 * 100, 100):
        tr2.add_block("s0", t[i], 100.0, a[i : i + 100])
    assert not tr2.update(150.0).stale
    for i in range(155 * 100, 175 * 100, 100):
        tr2.add_block("s0", t[i], 100.0, a[i : i + 100])
    r2 = tr2.update(175.0)
    assert r2.stale and r2.sensor_health[0].gaps == 1
    assert r2.sensor_health[0].status == HealthStatus.WARN
    assert "gap" in r2.sensor_health[0].message


def test_short_gaps_are_bridged_without_reset():
    sensors, t, a = _steady()
    tr = VivTracker(sensors, MODES, gap_limit_s=2.0)
    for i in range(0, len(t), 100):
        if i % 2000 == 0 and i:
            continue  # drop a 1 s block every 20 s
        tr.add_block("s0", t[i], 100.0, a[i : i + 100])
    r = tr.update(t[-1])
    assert r.sensor_health[0].gaps == 0 and not r.stale
    assert r.dominant.amplitude_m == pytest.approx(0.06, rel=0.03)


def test_sampling_rate_mismatch_and_invalid_rates_are_reported_not_raised():
    sensors, t, a = _steady()
    tr = VivTracker(sensors, MODES)
    for i in range(0, len(t), 100):
        tr.add_block("s0", t[i], 100.0, a[i : i + 100])
    tr.add_block("s0", t[-1] + 0.01, 50.0, a[:50])
    tr.add_block("s0", t[-1] + 0.01, 0.0, a[:50])
    tr.add_block("s0", t[-1] + 0.01, float("nan"), a[:50])
    r = tr.update(t[-1] + 0.1)
    h = r.sensor_health[0]
    assert h.rate_mismatch == 3 and h.status == HealthStatus.ERROR
    tr.add_block("s0", t[-1], 100.0, a[:50])
    with pytest.raises(ValueError, match="1-D"):
        tr.add_block("s0", 0.0, 100.0, np.zeros((3, 3)))


def test_unknown_sensor_is_counted_and_ignored():
    sensors, t, a = _steady(10.0)
    tr = VivTracker(sensors, MODES)
    tr.add_block("nope", 0.0, 100.0, a[:100])
    r = tr.update(1.0)
    assert r.unknown_sensor_blocks == 1 and r.unknown_sensor_ids == ("nope",)


def test_jittering_timestamps_are_tolerated():
    sensors, t, a = _steady()
    rng = np.random.default_rng(3)
    ref = VivTracker(sensors, MODES)
    tr = VivTracker(sensors, MODES)
    for i in range(0, len(t), 100):
        ref.add_block("s0", t[i], 100.0, a[i : i + 100])
        tr.add_block("s0", t[i] + rng.uniform(-0.003, 0.003), 100.0, a[i : i + 100])
    h = tr.update(t[-1]).sensor_health[0]
    assert (h.samples, h.duplicates, h.gaps, h.out_of_order) == (len(t), 0, 0, 0)
    assert _summary(tr.update(t[-1] + 5)) == _summary(ref.update(t[-1] + 5))


def test_single_samples_with_jittered_stamps_equal_block_feeding():
    sensors, t, a = _steady(120.0, fs=50.0)
    rng = np.random.default_rng(4)
    ref = VivTracker(sensors, MODES)
    tr = VivTracker(sensors, MODES)
    for i in range(0, len(t), 50):
        ref.add_block("s0", t[i], 50.0, a[i : i + 50])
    ts = t + rng.uniform(-0.004, 0.004, len(t))
    for k in range(len(t)):
        tr.add_samples("s0", ts[k : k + 1], a[k : k + 1])
    r, e = tr.update(t[-1]), ref.update(t[-1])
    assert r.sensor_health[0].samples == len(t)
    assert _summary(r) == _summary(e)


def test_silent_sensor_goes_stale_and_dead_sensor_is_an_error():
    sensors = _sensors([425.0, 850.0], 100.0)
    t = np.arange(10000) / 100.0
    tr = VivTracker(sensors, MODES)
    for i in range(0, len(t), 100):
        tr.add_block("s0", t[i], 100.0, np.full(100, 9.81))  # stuck at a constant
        if t[i] < 50:
            tr.add_block("s1", t[i], 100.0, np.random.default_rng(i).normal(0, 0.01, 100))
    r = tr.update(t[-1])
    st = {h.sensor_id: h.status for h in r.sensor_health}
    assert st == {"s0": HealthStatus.ERROR, "s1": HealthStatus.STALE}
    assert r.stale and r.sensors_ok == 0 and not r.is_viv


def test_identical_inputs_give_identical_outputs():
    sensors = _sensors([425.0, 850.0, 1275.0])
    t = np.arange(int(200 * FS)) / FS
    sig = _signals(sensors, t, [(6, np.full(len(t), 0.05))], 0.02, 9)
    r1 = _run(VivTracker(sensors, MODES), sensors, t, sig)
    r2 = _run(VivTracker(sensors, MODES), sensors, t, sig)
    assert repr(r1) == repr(r2)


def test_memory_is_bounded_over_a_long_stream():
    sensors, t, a = _steady(100.0, fs=20.0)
    tr = VivTracker(sensors, MODES)
    buf = tr._buffers["s0"]
    sizes = None
    for rep in range(40):  # 4000 s of data
        for i in range(0, len(t), 20):
            tr.add_block("s0", rep * 100.0 + t[i], 20.0, a[i : i + 20])
        tr.update(rep * 100.0 + 100.0)
        now = (buf.sums.nbytes, buf.counts.nbytes, buf.covered.nbytes)
        sizes = sizes or now
        assert now == sizes
        assert len(tr._tracks) <= 2 * tr.params.max_tracks


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"window_s": 0}, "window_s"),
        ({"window_s": 30.0}, "window_s"),  # < 4 cycles of 0.06 Hz
        ({"amplitude_off_m": 0.05}, "amplitude_off_m"),
        ({"dominance_on": 1.5}, "dominance_on"),
        ({"update_period_s": 200.0}, "update_period_s"),
        ({"max_tracks": 0}, "max_tracks"),
        ({"band_hi_hz": float("nan")}, "band_hi_hz"),
        ({"accel_rms_off_ms2": 0.03}, "accel_rms_off_ms2"),  # above accel_rms_on_ms2
        ({"accel_rms_on_ms2": 0.0}, "accel_rms_on_ms2"),
        ({"damping_ratio_min": 0.0}, "damping_ratio_min"),
        ({"persistence_slow_tau": 50.0}, "persistence_slow_tau"),  # beyond the history
        ({"span_coherence_min": 1.2}, "span_coherence_min"),
        ({"span_coherence_off": 0.99}, "span_coherence_off"),  # above span_coherence_min
    ],
)
def test_invalid_parameters_raise_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TrackerParams(**kwargs)


def test_unknown_override_is_refused():
    with pytest.raises(ValueError, match="windw_s"):
        VivTracker(_sensors([1.0]), windw_s=60.0)


def test_sensors_at_different_rates_combine_with_consistent_phases():
    # 100, 50 and 200 Hz sensors decimate to 20, 25 and 20 Hz: the least squares on the mode
    # shape only works if every sensor's phase is referenced to the same absolute time
    xs, rates = [212.5, 425.0, 1487.5], [100.0, 50.0, 200.0]
    sensors = [SensorConfig(f"s{i}", x, ("z",), fs) for i, (x, fs) in enumerate(zip(xs, rates))]
    tr = VivTracker(sensors, MODES)
    rng = np.random.default_rng(8)
    for s, fs in zip(sensors, rates):
        t = np.arange(int(150 * fs)) / fs + 0.0037  # common clock with an offset
        a = viv_accel(t, FREQS[4], np.full(len(t), 0.08 * _shape(4, s.x_m)))
        a = a + rng.normal(0, 0.02, len(t))
        nb = int(fs)
        for i in range(0, len(t), nb):
            tr.add_block(s.id, float(t[i]), fs, a[i : i + nb])
    d = tr.update(150.0).dominant
    assert d.bridge_mode_index == 4 and d.amplitude_m == pytest.approx(0.08, rel=0.05)
    np.testing.assert_allclose(d.sensor_amplitude_m, [0.08 * abs(_shape(4, x)) for x in xs],
                               rtol=0.05)


def test_unconfigured_rate_is_inferred_from_single_jittered_imu_samples():
    fs = 20.0
    sensors = [SensorConfig("s0", 850.0, ("z",), None)]
    t = np.arange(int(150 * fs)) / fs
    a = viv_accel(t, 0.276, np.full(len(t), 0.06))
    ts = t + np.random.default_rng(2).uniform(-0.004, 0.004, len(t))
    tr = VivTracker(sensors, MODES)
    for k in range(len(t)):
        tr.add_samples("s0", ts[k : k + 1], a[k : k + 1])
    r = tr.update(t[-1])
    h = r.sensor_health[0]
    assert (h.samples, h.rate_mismatch, h.duplicates) == (len(t), 0, 0)
    assert tr._buffers["s0"].fs_hz == 20.0
    assert r.dominant.amplitude_m == pytest.approx(0.06, rel=0.03)


def test_one_block_longer_than_the_ring_equals_the_same_data_in_small_blocks():
    sensors, t, a = _steady(400.0, fs=20.0)
    ref = VivTracker(sensors, MODES)
    for i in range(0, len(t), 20):
        ref.add_block("s0", t[i], 20.0, a[i : i + 20])
    tr = VivTracker(sensors, MODES)
    tr.add_block("s0", 0.0, 20.0, a)
    r, e = tr.update(t[-1]), ref.update(t[-1])
    assert r.sensor_health[0].samples == len(t)
    assert _summary(r) == _summary(e)
