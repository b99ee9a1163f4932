"""Decisions at the speed of the physics (issue 9), end to end through `vivride replay`'s path.

Oracles from outside the code: the truth sidecars of the synthetic recordings (true amplitude
and frequency over time), the closure amplitude 0.04/f at the TRUE frequency, and the comfort
model's restriction amplitude at the TRUE frequency found by bisection on the model itself
(vivride_ros.scenarios.truth, not the estimator or the policy).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vivride_ros.commands.synth import level_rule_for
from vivride_ros.replay import replay
from vivride_ros.runtime import build_pipeline
from vivride_ros.scenarios.library import make_scenario
from vivride_ros.scenarios.truth import comfort_restriction_amplitude_m, first_crossing_s, timeline
from vivride_ros.scenarios.writer import write_scenario
from vivride_ros.settings import load_node_yaml

T0 = 1_767_225_600.0  # the recordings' first sample


@pytest.fixture(scope="module")
def settings():
    return load_node_yaml()


def _replay(tmp: Path, settings, name: str, **params):  # noqa: ANN001, ANN202
    sc = make_scenario(name, level_rule=level_rule_for(settings), **params)
    bag = tmp / f"{name}.mcap"
    write_scenario(sc, bag, start_unix_s=T0)
    return sc, replay(bag, settings)


def _first(res, levels: set[str]) -> float:  # noqa: ANN001
    return next((c.t - T0 for c in res.changes if c.level in levels), math.nan)


def test_a_two_minute_ramp_restricts_within_10_s_of_each_true_crossing(tmp_path: Path, settings) -> None:
    """0.328 Hz, 0 -> 0.25 m linear over 120 s (the issue's recording: CLOSURE came 46 s late)."""
    sc, res = _replay(tmp_path, settings, "growing_lockin", grow_s=120.0, quiet_s=100.0, hold_s=20.0)
    t, f, a = timeline(sc.truth)
    f0 = float(np.nanmax(f))
    cfg = build_pipeline(settings).pipeline.config.advisory
    comfort = build_pipeline(settings).pipeline.comfort
    a_comfort = comfort_restriction_amplitude_m(comfort, f0, cfg.vehicles, cfg.speeds_kmh(),
                                                cfg.ovtv_limit, cfg.msi_limit_percent)
    t_comfort = first_crossing_s(t, a, a_comfort)
    t_close = first_crossing_s(t, a, 0.04 / f0)
    assert 0.09 < a_comfort < 0.12 and t_comfort < t_close  # the comfort limit comes first here
    restricted = _first(res, {"SPEED_LIMIT", "CLOSURE"})
    closed = _first(res, {"CLOSURE"})
    assert restricted - t_comfort <= 10.0, (restricted, t_comfort)
    assert closed - t_close <= 10.0, (closed, t_close)
    # and not before the deck moved enough to require it (10 % of margin for the estimate)
    assert restricted >= first_crossing_s(t, a, 0.9 * a_comfort) - 5.0


def test_forecast_time_to_closure_on_a_linear_ramp_is_within_20_percent(tmp_path: Path, settings) -> None:
    """Once the amplitude is above half the closure amplitude, the published time_to_closure_s
    of the governing component is within 20 % of the truth's, while the true time is at least
    three update periods (15 s): nearer, 20 % is 1-3 s, less than an update period, and the
    mode's own buffeting (about 1 mm here: real motion, not in the truth's VIV amplitude)
    moves the forecast by more."""
    sc, res = _replay(tmp_path, settings, "growing_lockin", grow_s=300.0, quiet_s=100.0, hold_s=10.0)
    t, f, a = timeline(sc.truth)
    a_close = 0.04 / float(np.nanmax(f))
    g = 0.25 / 300.0
    errors = []
    for out in res.outputs:
        tt = out.data_time_s - T0
        a_true = float(np.interp(tt, t, a))
        ttc = (a_close - a_true) / g
        if not (out.full_update and a_close / 2 < a_true < a_close and ttc >= 15.0):
            continue
        st = max(out.components, key=lambda c: c.now.amplitude_m)
        errors.append(((st.time_to_closure_s - ttc) / ttc, ttc))
    assert len(errors) >= 10
    assert all(abs(e) <= 0.2 for e, _ in errors), " ".join(f"{e:.3f}@{t:.0f}s" for e, t in errors)


def test_cold_start_inside_an_event_closes_within_30_s_and_never_says_normal(tmp_path: Path, settings) -> None:
    """0.20 m at 0.381 Hz from the first sample (closure 0.105 m): the old node said NORMAL at
    85 s, from a classifier that had not decided yet."""
    sc, res = _replay(tmp_path, settings, "cold_start_event", duration_s=100.0)
    assert res.changes, "nothing published"
    first = res.changes[0]
    assert first.level == "CLOSURE" and first.t - T0 <= 30.0, first
    assert "not yet classified as VIV" in first.reason and "0.381 Hz" in first.reason
    assert all(c.level != "NORMAL" for c in res.changes)
    # the advisories before the estimator's first full window are decided from partial data
    assert not res.outputs[0].evidence


def test_after_a_gap_nothing_is_normal_until_a_full_window_and_restrictions_come_early() -> None:
    """Pipeline level: a 0.2 m lock-in, then every sensor silent for 40 s, then data again.
    Until the window has refilled (min_fill x window_s = 81 s) no decision is NORMAL; the held
    CLOSURE is re-confirmed from partial data."""
    from vivride_ros.estimation import SensorConfig
    from vivride_ros.pipeline import Pipeline, PipelineConfig, StepSchedule

    from test_pipeline import calm

    fs, f0 = 20.0, 0.381
    sensors = [SensorConfig("a", 330.0), SensorConfig("b", 1155.0)]
    shape = lambda x: np.sin(9 * np.pi * np.asarray(x) / 1650.0)  # noqa: E731
    pipe = Pipeline(sensors, calm, PipelineConfig(), modes=[(f0, shape)])
    sched = StepSchedule(1.0)
    t = np.arange(0, 260.0, 1 / fs)
    acc = -((2 * math.pi * f0) ** 2) * 0.2 * np.sin(2 * math.pi * f0 * t)
    rng = np.random.default_rng(3)
    gap = (120.0, 160.0)
    outs = []
    for i in range(0, t.size, int(fs)):
        if gap[0] <= t[i] < gap[1]:
            continue
        for s in sensors:
            pipe.add_block(s.id, float(t[i]), fs, acc[i:i + int(fs)] * float(shape(s.x_m))
                           + rng.normal(0, 0.01, int(fs)))
        for ts in sched.advance(float(t[i]) + 1.0 - 1 / fs):
            out = pipe.tick(ts)
            if out is not None:
                outs.append(out)
    after = [o for o in outs if gap[1] <= o.time_s < gap[1] + 80.0]
    assert after and all(not o.evidence for o in after)
    assert all(o.decision is None or o.decision.level.name != "NORMAL" for o in after)
    assert any(o.decision is not None and o.decision.level.name == "CLOSURE" for o in after)
    assert all(o.advisory.level.name == "CLOSURE" for o in outs if o.time_s >= 30.0)


def test_an_hour_of_buffeting_traffic_and_faults_raises_no_event_and_no_restriction() -> None:
    """The estimator tests' stream (11 modes, 0.5 % damping, traffic, heavy vehicles, spikes,
    drift) through the whole pipeline: narrow-band components are judged by their amplitude of
    now, VIV or not, and none comes near a limit. 8 mm rms per mode (the estimator tests use
    6 mm); bench/bench_decision.py runs 24 h at 4-12 mm against the true modal envelopes.

    Its two sensors at 0.25 and 0.5 L are nodes of modes 4 and 8 (sin(4 pi x / L) and
    sin(8 pi x / L) vanish at both): the node is blind to them for good (issue 20), so it founds
    no NORMAL and publishes no advisory at all; no restriction either."""
    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.estimation import SensorConfig
    from vivride_ros.estimation.simulate import deck_ambient, sine_modes
    from vivride_ros.pipeline import Pipeline, PipelineConfig, StepSchedule
    from vivride_ros.runtime import make_comfort_evaluator

    freqs = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
    settings = load_node_yaml()
    fs, hours, rms_m = 10.0, 1.0, 0.008
    n = int(hours * 3600 * fs)
    xs = [425.0, 850.0]
    sig = deck_ambient(np.random.default_rng(2026), n, fs, xs, 1700.0, freqs, rms_m)
    sensors = [SensorConfig(f"s{i}", x, ("z",), fs) for i, x in enumerate(xs)]
    comfort = make_comfort_evaluator("table", "A", load_bridge(), None, tuple(settings["vehicles"]))
    pipe = Pipeline(sensors, comfort, PipelineConfig(advisory=settings.advisory_config(1650.0)),
                    tracker_params=settings.tracker, modes=sine_modes(freqs, 1700.0))
    sched = StepSchedule(settings["safety_period_s"])
    levels, viv, judged, unobserved = set(), 0, 0, set()
    for i in range(0, n, int(fs)):
        for s, a in zip(sensors, sig):
            pipe.add_block(s.id, i / fs, fs, a[i:i + int(fs)])
        for ts in sched.advance(i / fs + 0.9):
            out = pipe.tick(ts)
            if out is not None:
                viv += out.is_viv
                judged += len(out.components)
                if out.evidence:
                    unobserved.add(out.unobserved_modes)
                if out.advisory is not None:
                    levels.add(out.advisory.level.name)
    assert levels == set() and viv == 0  # no restriction (and no NORMAL: blind)
    assert unobserved == {("mode 3 0.178 Hz", "mode 7 0.328 Hz")}  # modes 4 and 8 (0-based 3, 7)
    assert judged > 1000  # the components were there and judged, not skipped
