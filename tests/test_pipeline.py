"""The pipeline (shared by node and replay) under bad input: counted, reported, never raised."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.estimation import SensorConfig
from vivride_ros.pipeline import ComfortArrays, Pipeline, PipelineConfig

SENSORS = [SensorConfig("a", 330.0), SensorConfig("b", 1155.0)]


def calm(vehicle: str, speeds: np.ndarray, f: float, amp: float) -> ComfortArrays:
    z = np.zeros_like(speeds)
    return ComfortArrays(z + 0.1, z, z, 1650 / (speeds / 3.6), tuple("not uncomfortable" for _ in speeds))


def _feed(p: Pipeline, t_end: float, fs: float = 50.0, amp_ms2: float = 1e-3, t_start: float = 0.0) -> None:
    rng = np.random.default_rng(0)
    for t0 in np.arange(t_start, t_end, 1.0):
        for s in SENSORS:
            p.add_block(s.id, float(t0), fs, amp_ms2 * rng.standard_normal(int(fs)), ["z"])


def test_bad_blocks_are_counted_and_reported_not_raised() -> None:
    p = Pipeline(SENSORS, calm, PipelineConfig())
    _feed(p, 120.0)
    p.add_block("ghost", 10.0, 50.0, np.zeros(50), ["z"])                # unknown sensor
    p.add_block("a", 121.0, 50.0, np.full(50, np.nan), ["z"])           # NaN samples
    p.add_block("a", 122.0, 0.0, np.zeros(50), ["z"])                   # zero sample rate
    p.add_block("b", 5.0, 50.0, np.zeros(50), ["z"])                    # far in the past
    p.add_block("a", 123.0, 50.0, np.zeros(49), ["x", "z"])             # 49 values, 2 axes
    p.add_block("a", 124.0, 50.0, np.zeros(50), ["x", "y"])             # no vertical axis
    out = p.step(125.0)
    assert out.estimator_level == "WARN"
    values = out.estimator_values
    assert "ghost" in out.estimator_message and values["unknown_id_messages"] == 1
    assert values["malformed_messages"] == 1 and values["no_vertical_axis_messages"] == 1
    # Counters say messages and samples: 120 s x 2 sensors of 1 s blocks + the 6 above.
    assert values["block_messages"] == 240 + 6 and values["samples"] == 240 * 50 + 50 + 50 + 50
    a = next(h for h in out.sensor_health if h.sensor_id == "a")
    b = next(h for h in out.sensor_health if h.sensor_id == "b")
    assert a.values["nan_dropped"] == 50 and a.values["rate_mismatch"] >= 1
    assert a.level in ("WARN", "ERROR")
    assert b.values["late_dropped"] + b.values["duplicates"] + b.values["out_of_order"] >= 1
    assert out.advisory is not None and out.advisory.level.name == "NORMAL"


def test_stale_data_holds_the_advisory_and_says_so() -> None:
    p = Pipeline(SENSORS, calm, PipelineConfig())
    _feed(p, 120.0)
    first = p.step(120.0)
    assert first.advisory is not None and not first.stale
    later = p.step(400.0)  # no data for 280 s
    assert later.stale and later.decision is None
    assert later.advisory == first.advisory and not later.advisory_changed
    assert later.estimator_level == "STALE"
    assert all(h.level == "STALE" for h in later.sensor_health)


def test_imu_samples_and_blocks_give_the_same_estimate() -> None:
    fs, f, amp = 50.0, 0.328, 0.2
    t = np.arange(0, 150, 1 / fs)
    acc = -((2 * math.pi * f) ** 2) * amp * np.sin(2 * math.pi * f * t)
    p_blocks = Pipeline(SENSORS, calm, PipelineConfig(), modes=[(f, lambda x: np.sin(8 * np.pi * np.asarray(x) / 1650))])
    p_imu = Pipeline(SENSORS, calm, PipelineConfig(), modes=[(f, lambda x: np.sin(8 * np.pi * np.asarray(x) / 1650))])
    psi = {s.id: math.sin(8 * math.pi * s.x_m / 1650) for s in SENSORS}
    for i in range(0, t.size, 50):
        for s in SENSORS:
            p_blocks.add_block(s.id, float(t[i]), fs, acc[i:i + 50] * psi[s.id], ["z"])
    for s in SENSORS:
        for k in range(t.size):  # one message per sample, gravity included
            p_imu.add_imu(s.id, float(t[k]), 9.80665 + acc[k] * psi[s.id])
    a, b = p_blocks.step(150.0), p_imu.step(150.0)
    ta, tb = a.tracks[a.dominant_index], b.tracks[b.dominant_index]
    assert ta.frequency_hz == pytest.approx(f, abs=1e-3) and tb.frequency_hz == pytest.approx(f, abs=1e-3)
    assert tb.amplitude_m == pytest.approx(ta.amplitude_m, rel=1e-3)
    assert ta.amplitude_m == pytest.approx(amp, rel=0.03)


def test_step_schedule_steps_on_the_data_grid_and_bounds_a_jump() -> None:
    from vivride_ros.pipeline import StepSchedule

    s = StepSchedule(5.0, max_catch_up=3)
    assert s.advance(100.0) == []          # the first data time fixes the grid 105, 110, ...
    assert s.advance(104.9) == []
    assert s.advance(111.0) == [105.0, 110.0]
    assert s.advance(1000.0) == [115.0, 120.0, 125.0]  # bounded; then realigned on the data
    assert s.next_s == 1005.0
    unbounded = StepSchedule(5.0)
    unbounded.advance(0.0)
    assert len(unbounded.advance(100.0)) == 20


def test_estimator_status_names_the_viv_criteria_of_a_small_lockin() -> None:
    """/diagnostics (estimator) says which VIV criteria hold for a track: a 1 cm lock-in at
    0.52 Hz passes every one-window criterion at once but waits for its persistence (issue 14),
    then every criterion holds and it is declared."""
    f, fs = 0.52, 20.0
    p = Pipeline(SENSORS, calm, PipelineConfig(), modes=[(f, lambda x: 1.0)])
    rng = np.random.default_rng(5)
    seen_waiting = declared = None
    for t0 in np.arange(0.0, 700.0, 1.0):
        t = t0 + np.arange(int(fs)) / fs
        for s in SENSORS:
            a = 0.01 * (2 * np.pi * f) ** 2 * np.sin(2 * np.pi * f * t) + rng.normal(0, 1e-3, len(t))
            p.add_block(s.id, float(t0), fs, a, ["z"])
        if (t0 + 1) % 5 == 0:
            out = p.step(t0 + 1.0)
            keys = [k for k in out.estimator_values if k.endswith("_failing")]
            if out.time_s >= 200 and not out.is_viv and keys and seen_waiting is None:
                seen_waiting = out
            if out.is_viv:
                declared = out
                break
    assert seen_waiting is not None and declared is not None
    key = next(k for k in seen_waiting.estimator_values if k.endswith("_failing"))
    assert seen_waiting.estimator_values[key] == "persistence"
    assert seen_waiting.estimator_values[key.replace("_failing", "_held")] == "gate,dominance,envelope,snr"
    assert "failing: persistence" in seen_waiting.estimator_message
    tid = key.split("_")[1]
    assert declared.estimator_values[f"track_{tid}_failing"] == ""
    assert "all criteria hold" in declared.estimator_message
    assert "coherence" in declared.estimator_values[f"track_{tid}_criteria"]


def test_tick_runs_a_full_update_every_update_period_and_cheap_safety_steps_in_between() -> None:
    """Through the one schedule at safety_period_s: the estimator runs every update_period_s
    (5 s); in between only components near a limit are re-estimated, and a quiet deck gives
    nothing to do (None: no output, no decision)."""
    from vivride_ros.pipeline import StepSchedule

    p = Pipeline(SENSORS, calm, PipelineConfig(safety_period_s=1.0))
    _feed(p, 150.0)
    sched = StepSchedule(1.0)
    sched.advance(100.0)
    outs = {t: p.tick(t) for t in sched.advance(130.0)}
    full = [t for t, o in outs.items() if o is not None and o.full_update]
    assert full == [101.0, 106.0, 111.0, 116.0, 121.0, 126.0]
    assert all(o is None for t, o in outs.items() if t not in full)  # noise only: nothing watched
    assert outs[126.0].advisory is not None and outs[126.0].advisory.level.name == "NORMAL"
    assert outs[126.0].evidence  # a full window: NORMAL is founded


def test_safety_steps_escalate_between_full_updates_and_never_relax() -> None:
    """A tone growing fast from the noise: the safety steps (1 s) re-estimate it and escalate at
    the step after the conservative amplitude of now crosses the closure amplitude, not at the
    next full update."""
    fs, f0 = 20.0, 0.381
    shape = lambda x: np.sin(9 * np.pi * np.asarray(x) / 1650.0)  # noqa: E731
    p = Pipeline(SENSORS, calm, PipelineConfig(), modes=[(f0, shape)])
    from vivride_ros.pipeline import StepSchedule

    sched = StepSchedule(1.0)
    t = np.arange(0, 200.0, 1 / fs)
    # 0 -> 0.2 m from 118 s: the closure amplitude 0.105 m is crossed at 149.5 s, between the
    # full updates at 146.95 and 151.95 s
    amp = np.clip((t - 118.0) / 60.0, 0, 1) * 0.2
    rng = np.random.default_rng(5)
    kinds = []
    for i in range(0, t.size, int(fs)):
        for s in SENSORS:
            a = -((2 * math.pi * f0) ** 2) * amp[i:i + int(fs)] * np.sin(2 * math.pi * f0 * t[i:i + int(fs)])
            p.add_block(s.id, float(t[i]), fs, a * float(shape(s.x_m)) + rng.normal(0, 0.01, int(fs)))
        for ts in sched.advance(float(t[i]) + 1.0 - 1 / fs):
            out = p.tick(ts)
            if out is not None and out.advisory_changed:
                kinds.append((ts, out.full_update, out.advisory.level.name))
    closure = next(k for k in kinds if k[2] == "CLOSURE")
    assert not closure[1], kinds  # decided at a safety step ...
    assert 147.0 <= closure[0] <= 151.0, kinds  # ... within seconds of the true crossing (149.5 s)
    assert [k[2] for k in kinds if k[0] > closure[0]] == []  # and nothing relaxes afterwards


def test_buffeting_at_the_shipped_sensors_restricts_nothing_the_true_motion_does_not_need():
    """One hour of buffeting (the shipped bridge's 11 modes, 8 mm rms each at the antinode, 0.5 %
    damping) + traffic + heavy vehicles + spikes + drift + noise at the four shipped sensors,
    through the pipeline with the shipped table and node.yaml. Oracle: the TRUE modal
    displacement envelopes (the same random draws, Hilbert transform) against each mode's
    smallest limit (comfort model at its frequency, or 0.04/f) stay below 90 % all hour, so no
    restriction is founded and none may be published. Before the nowcast counted overlapping
    peak bins once, a sensor near a node of 0.496 Hz got a zero noise variance and carried the
    fit alone: amplitudes 4x the truth, 16 restrictions in 3 h."""
    from scipy.signal import hilbert

    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.estimation.modeshape import as_mode
    from vivride_ros.estimation.simulate import deck_ambient, sdof_random_accel
    from vivride_ros.pipeline import StepSchedule
    from vivride_ros.runtime import make_comfort_evaluator
    from vivride_ros.scenarios.truth import comfort_restriction_amplitude_m
    from vivride_ros.settings import load_node_yaml

    settings, bridge = load_node_yaml(), load_bridge()
    cfg = settings.advisory_config(bridge.length_m)
    comfort = make_comfort_evaluator("table", "A", bridge, None, tuple(settings["vehicles"]))
    fs, n, sigma, seed = 10.0, 36000, 0.008, 11
    xs = [330.0, 825.0, 1155.0, 1361.25]
    freqs = [m.frequency_hz for m in bridge.modes]
    sig = deck_ambient(np.random.default_rng(seed), n, fs, xs, bridge.length_m, freqs, sigma)
    rng = np.random.default_rng(seed)  # deck_ambient draws the modal responses first
    w = 2 * np.pi * np.fft.rfftfreq(n, 1 / fs)
    w[0] = np.inf
    worst = 0.0
    for f in freqs:
        disp = np.fft.irfft(np.fft.rfft(sdof_random_accel(rng, n, fs, f, 0.005, sigma)) / -(w**2), n)
        c = comfort_restriction_amplitude_m(comfort, f, cfg.vehicles, cfg.speeds_kmh(),
                                            cfg.ovtv_limit, cfg.msi_limit_percent,
                                            upper_m=cfg.closure_coefficient_m_hz / f)
        limit = min(c, cfg.closure_coefficient_m_hz / f) if math.isfinite(c) else \
            cfg.closure_coefficient_m_hz / f
        worst = max(worst, float(np.abs(hilbert(disp)).max()) / limit)
    assert worst < 0.9  # the oracle: nothing in the true motion needs a restriction
    sensors = [SensorConfig(f"deck_{i + 1}", x, ("z",), fs) for i, x in enumerate(xs)]
    pipe = Pipeline(sensors, comfort, PipelineConfig(advisory=cfg), tracker_params=settings.tracker,
                    modes=[as_mode(m) for m in bridge.modes])
    sched = StepSchedule(settings["safety_period_s"])
    levels = set()
    for i in range(0, n, int(fs)):
        for s, a in zip(sensors, sig):
            pipe.add_block(s.id, i / fs, fs, a[i:i + int(fs)])
        for ts in sched.advance((i + fs - 1) / fs):
            out = pipe.tick(ts)
            if out is not None and out.advisory is not None:
                levels.add(out.advisory.level.name)
    assert levels == {"NORMAL"}


def test_serialized_blocks_give_what_their_decoded_fields_give() -> None:
    """The serialized-block path keeps a known layout's raw samples as bytes and decodes each
    coalesced run at once; it must leave exactly what the general decoder's fields fed block by
    block through ``ingest_block`` leave: every counter, the rings, every step's output. The
    stream mixes what can happen to the runs: three axes with the vertical one in the middle, a
    calibrated upside-down sensor, big-endian blocks, a layout change (rate, length) mid-run,
    the axes reordered in a message of the same length,
    stamps out of the plausible window, an unknown frame_id, gaps, and blocks handed to
    ``add_block`` directly in between (the same run in two kinds)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "hostile"))
    import craft

    from vivride_ros.bag.cdr_fast import decode_acceleration_block

    sensors = [SensorConfig("a", 330.0, axes=("x", "y", "z"), vertical_axis="y"),
               SensorConfig("b", 1155.0, scale=0.5, offset=0.01, vertical_sign=-1.0)]
    rng = np.random.default_rng(3)
    fast, ref = (Pipeline(sensors, calm, PipelineConfig()) for _ in range(2))
    TOPIC = "/vivride/acceleration"  # noqa: N806  (the default block topic, resolved)
    t0 = 1_767_225_600.0
    outs: list[tuple[str, str]] = []
    for k in range(600):
        t = t0 + 0.25 * k + (7.0 if k >= 300 else 0.0)  # a 7 s gap half-way
        fs, n = (40.0, 10) if 200 <= k < 260 else (50.0, 12)  # a rate and length change
        if k % 97 == 5:
            n -= 1  # one short block: a jitter, the run is flushed
        order = ("y", "x", "z") if 400 <= k < 450 else ("x", "y", "z")  # same length, other axes
        for sid, axes in (("a", order), ("b", ("z",)), ("ghost", ("z",))):
            samples = rng.standard_normal(n * len(axes)).tolist()
            data = craft.block_cdr(sid, int(round(t * 1e9)), fs, samples, axes=axes, sequence=k,
                                   big_endian=(k // 50) % 3 == 1)
            received = t + (90.0 if k % 131 == 7 else 0.2)  # sometimes stamped far in the past
            if k % 17 == 3:  # in between, the same block as fields on both
                b = decode_acceleration_block(data)
                for p in (fast, ref):
                    p.add_block(sid, b.stamp_ns * 1e-9, b.sample_rate_hz, b.samples.reshape(-1),
                                b.axis_names, b.sequence, received_s=received)
                continue
            fast.add_serialized_block(data, TOPIC, received_s=received)
            b = decode_acceleration_block(data)
            ref.ingest_block(TOPIC, b.frame_id,
                             b.stamp_ns * 1e-9, b.sample_rate_hz, b.samples.reshape(-1),
                             b.axis_names, b.sequence, received_s=received)
        if k % 40 == 39:
            outs.append((repr(fast.step(t + 0.25)), repr(ref.step(t + 0.25))))
    assert fast.counters == ref.counters and fast.inputs.counters() == ref.inputs.counters()
    assert fast.counters["stamp_rejected"] > 0 and fast.inputs.unmatched_messages > 0
    for a, b in outs:
        assert a == b
    for sid in ("a", "b"):
        wa, wb = fast.tracker._buffers[sid], ref.tracker._buffers[sid]
        assert np.array_equal(wa.sums, wb.sums) and np.array_equal(wa.covered, wb.covered)
    assert fast._block_plans  # the known layouts took the planned path
