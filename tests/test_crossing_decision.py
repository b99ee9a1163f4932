"""Comfort as a vehicle feels it (issue 21), end to end through `vivride replay`'s path.

Oracles from outside the estimator and the policy: the truth sidecars (every component's true
amplitude), the comfort model's own evaluation of the TRUE tones (the deterministic model; the
table's parts only to place a crossing in time), 0.04/f at the true frequency, and the TRUE modal
envelopes of the buffeting stream (:class:`~vivride_ros.scenarios.truth.CrossingOracle`).
Recordings at 10 Hz (the band ends at 1 Hz; the estimator decimates to it anyway).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vivride_ros.commands.synth import level_rule_for
from vivride_ros.estimation.nowcast import SUPPORT_GRID_S
from vivride_ros.replay import replay
from vivride_ros.runtime import build_pipeline
from vivride_ros.scenarios.library import make_scenario
from vivride_ros.scenarios.truth import (
    CrossingOracle,
    comfort_restriction_amplitude_m,
    component_amplitudes,
    equivalent_envelope_m,
    joint_crossing_scale,
    restricts_jointly,
)
from vivride_ros.scenarios.writer import write_scenario
from vivride_ros.settings import load_node_yaml

T0 = 1_767_225_600.0
FS_HZ = 10.0


@pytest.fixture(scope="module")
def settings():
    return load_node_yaml()


@pytest.fixture(scope="module")
def rt(settings):
    return build_pipeline(settings)


def _replay(tmp: Path, settings, name: str, **params):  # noqa: ANN001, ANN202
    sc = make_scenario(name, level_rule=level_rule_for(settings), fs_hz=FS_HZ, **params)
    bag = tmp / f"{name}_{abs(hash(tuple(sorted(map(str, params.items())))))}.mcap"
    write_scenario(sc, bag, start_unix_s=T0)
    return sc, replay(bag, settings)


def _comfort_amplitude(rt, f: float) -> float:  # noqa: ANN001
    cfg = rt.pipeline.config.advisory
    return comfort_restriction_amplitude_m(rt.pipeline.comfort, f, cfg.vehicles, cfg.speeds_kmh(),
                                           cfg.ovtv_limit, cfg.msi_limit_percent)


def _restrictions(res) -> list:  # noqa: ANN001
    return [c for c in res.changes if c.level != "NORMAL"]


@pytest.mark.parametrize(("freqs", "fraction"), [((0.276, 0.381), 0.8),
                                                 ((0.197, 0.276, 0.381), 0.62)])
def test_steady_modes_each_under_its_limit_restrict_together_and_not_alone(
        tmp_path: Path, rt, freqs, fraction) -> None:
    """Two (three) modes, each ramped in over 60 s to ``fraction`` of its own comfort amplitude
    (below its closure amplitude) and steady then: alone none restricts, together they do (the
    model's own deterministic evaluation of the true tones), and the advisory restricts within
    30 s of the true joint crossing (not before 90 % of it), naming them; never CLOSURE. (The
    issue's case said NORMAL throughout. The closure forecast is off here: a ramp that stops
    at 0.5-0.75 of the closure amplitude is forecast on, which its own tests cover; started
    inside the motion, the short support cannot yet tell the modes apart, issue 21 part B.)"""
    settings = load_node_yaml(None, {"forecast_persist_s": 600.0})
    amps = tuple(fraction * _comfort_amplitude(rt, x) for x in freqs)
    tones = list(zip(freqs, amps))
    cfg = rt.pipeline.config.advisory
    assert restricts_jointly(tones, cfg) and not any(restricts_jointly([t], cfg) for t in tones)
    quiet, ramp = 100.0, 60.0
    common = dict(quiet_s=quiet, ramp_s=ramp, duration_s=300.0)
    for tone in tones:
        _, alone = _replay(tmp_path, settings, "steady_modes", frequencies_hz=(tone[0],),
                           amplitudes_m=(tone[1],), **common)
        assert not _restrictions(alone), [(c.t - T0, c.level, c.reason) for c in alone.changes]
    _, res = _replay(tmp_path, settings, "steady_modes", frequencies_hz=freqs, amplitudes_m=amps,
                     **common)
    scale = joint_crossing_scale(rt.pipeline.comfort, cfg, tones)
    t_joint, t_founded = quiet + ramp * scale, quiet + ramp * 0.9 * scale
    first = _restrictions(res)[0]
    assert t_founded - 5.0 <= first.t - T0 <= t_joint + 30.0, (first.t - T0, t_joint, first.reason)
    assert first.level == "SPEED_LIMIT" and "together" in first.reason
    assert all(f"{x:.3f} Hz" in first.reason for x in freqs[-2:]), first.reason
    assert all(c.level != "CLOSURE" for c in res.changes)
    assert res.changes[-1].level == "SPEED_LIMIT"


@pytest.mark.parametrize(("params", "speed_kmh", "closes"), [
    (dict(), 40.0, True),
    (dict(frequency_hz=0.557, low_m=0.02, high_m=0.06, quiet_s=200.0, duration_s=600.0), 80.0, False),
])
def test_an_amplitude_modulated_lockin_gets_what_its_mean_square_founds_and_closes_at_every_peak(
        tmp_path: Path, settings, rt, params, speed_kmh, closes) -> None:
    """A lock-in whose envelope beats with a 90 s period: 0.328 Hz between 0.05 and 0.2 m (its
    equivalent over any crossing, 0.136 m, is above the comfort amplitude 0.103 m; its peaks
    pass 0.04/f = 0.122 m), and 0.557 Hz between 0.02 and 0.06 m (equivalent 0.042 m over the
    74 s crossing at 80 km/h, against 0.0365 m; peaks below 0.072 m). The advisory in force
    restricts ``speed_kmh`` at every step at which the true envelope's mean square over that
    speed's crossing founds it (issue 21's rule), and the fresh decision is CLOSURE within 10 s
    of every true passing of 0.04/f, and only where there is one."""
    sc, res = _replay(tmp_path, settings, "beating_lockin", **params)
    t = np.arange(0.0, sc.truth["duration_s"], 0.1)
    (f0,), (a,) = component_amplitudes(sc.truth, t)
    close = 0.04 / f0
    cfg = rt.pipeline.config.advisory
    i = int(np.flatnonzero(cfg.speeds_kmh() == speed_kmh)[0])
    eq = equivalent_envelope_m(a, 0.1, cfg.crossing_times_s()[i])
    a_c = comfort_restriction_amplitude_m(rt.pipeline.comfort, f0, cfg.vehicles,
                                          np.array([speed_kmh]), cfg.ovtv_limit,
                                          cfg.msi_limit_percent)
    judged = 0
    for o in res.outputs:
        tt = o.time_s - T0
        if o.advisory is not None and eq[min(int(tt * 10), a.size - 1)] >= a_c / 0.9:
            judged += 1
            adv = o.advisory
            assert adv.level.name != "NORMAL" and not (adv.min_speed_kmh <= speed_kmh <= adv.max_speed_kmh), \
                (tt, adv.reason)
    assert judged > 30  # (full updates, every 5 s, and the safety steps that decided)
    fresh = [(o.time_s - T0, o.decision) for o in res.outputs if o.decision is not None]
    ups = t[1:][(a[1:] > close) & (a[:-1] <= close)]
    assert len(ups) >= 4 if closes else not len(ups)
    for tc in ups:
        assert any(tc <= tt <= tc + 10.0 and d.level.name == "CLOSURE" for tt, d in fresh), tc
    if not closes:
        assert not any("exceeds the closure amplitude" in d.reason for _, d in fresh)


FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]


def _buffeting(settings, seed: int, n: int, rms_m: float):  # noqa: ANN001, ANN202
    """The estimator tests' stream (``n`` samples at 10 Hz drawn, ``rms_m`` per mode, 2 sensors
    at 425 and 850 m of 1700 m): (its truth oracle, ``outputs(n_run)``: the whole pipeline fed
    the first ``n_run`` samples block by block, a generator of (step time s, output or None),
    the pipeline; ``first``: the first sample fed, a start inside the stream)."""
    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.estimation import SensorConfig
    from vivride_ros.estimation.simulate import deck_ambient_truth, sine_modes
    from vivride_ros.pipeline import Pipeline, PipelineConfig, StepSchedule
    from vivride_ros.runtime import make_comfort_evaluator

    fs, xs = 10.0, [425.0, 850.0]
    sig, env = deck_ambient_truth(np.random.default_rng(seed), n, fs, xs, 1700.0, FREQS, rms_m)
    cfg = settings.advisory_config(1650.0)
    sensors = [SensorConfig(f"s{i}", x, ("z",), fs) for i, x in enumerate(xs)]
    comfort = make_comfort_evaluator("table", "A", load_bridge(), None, tuple(settings["vehicles"]))
    pipe = Pipeline(sensors, comfort, PipelineConfig(advisory=cfg),
                    tracker_params=settings.tracker, modes=sine_modes(FREQS, 1700.0))
    sched = StepSchedule(settings["safety_period_s"])
    oracle = CrossingOracle(env, fs, FREQS, comfort, cfg)

    def outputs(n_run: int = n, first: int = 0):  # noqa: ANN202
        for i in range(first, n_run, int(fs)):
            for s, a in zip(sensors, sig):
                pipe.add_block(s.id, i / fs, fs, a[i:i + int(fs)])
            for ts in sched.advance(i / fs + 0.9):
                yield ts, pipe.tick(ts)

    return oracle, outputs, pipe


def test_a_quiet_track_at_15_mm_does_not_close_on_another_mode_its_hinged_fit_reads(settings) -> None:
    """15 mm rms per mode (seed 11), entered at 3620 s: at 3738 s a quiet 0.383 Hz track's
    motion grows at its antinode sensor, where the 0.557 Hz mode (left to the 0.499 Hz
    neighbour's regressor, a cycle from it) also grows. The closure's hinged fit held no
    regressor for it and read 0.086 m, A + 2 sigma 0.110 m against 0.105 m (CLOSURE), for a
    true envelope of 0.42 of 0.04/f. Oracle: the true modal envelopes (no CLOSURE the truth
    does not found, :class:`CrossingOracle`); the 2 h streams in bench/bench_decision.py."""
    oracle, outputs, _ = _buffeting(settings, 11, int(2.0 * 3600 * 10.0), 0.015)
    closed = [ts for ts, out in outputs(int(3745 * 10.0), first=int(3620 * 10.0))
              if out is not None and out.advisory is not None
              and out.advisory.level.name == "CLOSURE"]
    assert not [ts for ts in closed if not oracle.closure_founded(ts)], closed


def test_two_hours_of_buffeting_traffic_and_faults_restrict_only_where_the_truth_founds_it(settings) -> None:
    """The estimator tests' stream (11 modes, 0.5 % damping, traffic, heavy vehicles, spikes,
    drift; 2 sensors at 10 Hz) at 10 mm rms per mode, through the whole pipeline: no false VIV,
    no restriction the true envelopes do not found (issue 21's rule, :class:`CrossingOracle`:
    each mode's equivalent amplitude over the crossing window at 90 % of its comfort amplitude
    for that speed, or the modes together by the model; 90 % of 0.04/f for a closure), and the
    components were there and judged. (The amplitude of now of buffeting peaks passes the
    comfort amplitude at 0.557 Hz, 36.5 mm, several times in these 2 h; issue 9's notes counted
    16 restrictions, 9 unfounded, on this stream at 10 mm.) bench/bench_decision.py runs 24 h
    at 8-15 mm and three seeds."""
    oracle, outputs, pipe = _buffeting(settings, 11, int(2.0 * 3600 * 10.0), 0.010)
    viv, judged, posted, peaks_above = 0, 0, [], 0
    a_c557 = oracle.comfort_m[-1].min()
    # the crossing's mean square of the two close modes, unclassified, against the truth's
    # (the 80 km/h crossing; after the first crossing time)
    window_s = float(settings.advisory_config(1650.0).crossing_times_s().min())
    true_eq = equivalent_envelope_m(oracle.envelope_m, oracle.step_s, window_s)
    ratios: dict[float, list[float]] = {0.496: [], 0.557: []}
    for ts, out in outputs():
        if out is None:
            continue
        viv += out.is_viv
        judged += len(out.components)
        peaks_above += any(abs(c.now.frequency_hz - 0.557) < 0.01 and c.conservative_m > a_c557
                           for c in out.components)
        for c in out.components:
            f = min(ratios, key=lambda g: abs(g - c.now.frequency_hz))
            if abs(f - c.now.frequency_hz) < 0.01 and not c.classified and ts > 200.0:
                eq = pipe.exposure.equivalent(c.now, np.array([window_s]))[0][0]
                k = min(int(ts / oracle.step_s) - 1, true_eq.shape[1] - 1)
                ratios[f].append((eq / true_eq[FREQS.index(f), k]) ** 2)
        a = out.advisory
        if out.advisory_changed and a is not None and a.level.name != "NORMAL":
            posted.append((ts, a.level.name, oracle.judge(a.level.name, a.min_speed_kmh,
                                                          a.max_speed_kmh, ts)))
    assert viv == 0 and judged > 1000
    assert peaks_above > 0  # the amplitude of now alone would have restricted
    # measured from the band power (estimation/meansquare.py): the median ratio of the
    # crossing's mean square to the truth's is 0.97 (0.496 Hz) and 0.98 (0.557 Hz) here (the
    # bins hold 0.92 of a 0.5 %-damped envelope's mean square at 0.557 Hz over 42.5 s, the
    # noise in them adds); the mean of squared amplitudes of now read 1.26 at 0.496 Hz (the
    # endpoint's extrapolation, 1.125, and its error variance)
    for f, r in ratios.items():
        assert len(r) > 500 and 0.85 < float(np.median(r)) < 1.05, (f, len(r), np.median(r))
    assert all(founded for _, _, (founded, _) in posted), posted
    assert all(oracle.closure_founded(t) for t, level, _ in posted if level == "CLOSURE")


@pytest.mark.parametrize("seed", [2, 8, 13])
def test_a_start_inside_buffeting_posts_no_comfort_restriction_on_unresolved_modes(settings, seed) -> None:
    """Started inside the buffeting stream (12 mm rms per mode, 2 min drawn, the first 40 s
    run): the first fits (15 s: 0.496 and 0.557 Hz 0.9 cycles apart) read the two modes' sum,
    and main restricted on it (these seeds: SPEED_LIMIT at 16.9-21.9 s, unfounded); comfort now
    waits for a support or the full window that resolves them, and nothing posted is unfounded
    by the true envelopes (:class:`CrossingOracle`). (bench/bench_decision.py --starts 40:
    unfounded restrictions of 40 starts at 10 / 12 mm: 2 / 13, main 11 / 25.)"""
    oracle, outputs, pipe = _buffeting(settings, seed, 1200, 0.012)
    posted, waited = [], 0
    window_s = float(settings.advisory_config(1650.0).crossing_times_s().min())
    k_sigma = settings.advisory_config(1650.0).uncertainty_sigma
    true_eq = equivalent_envelope_m(oracle.envelope_m, oracle.step_s, window_s)
    ratios, outside = [], []
    for ts, out in outputs(400):
        if out is None:
            continue
        waited += any(c.now.unresolved_modes_hz or c.now.joint_hz for c in out.components)
        for c in (st.now for st in out.components if out.full_update and not st.classified):
            if not (0 <= c.mode_index < len(FREQS) and math.isfinite(c.band_amplitude_m)):
                continue
            # before the full window the band holds all the data since the start (not only the
            # fit's support: the time before it has a fit too), and the crossing equivalent is
            # the truth's over what there is, as the oracle takes it; main read 1.11 x it in the
            # median here, up to 1.28 x (seed 13, 22 s: 24.9 +- 1.9 mm for a true 19.4 mm)
            assert c.band_support_s >= ts - SUPPORT_GRID_S - 1.0, (ts, c)
            eq, eq_sd, _ = pipe.exposure.equivalent(c, np.array([window_s]))
            truth = true_eq[c.mode_index, min(int(ts / oracle.step_s) - 1, true_eq.shape[1] - 1)]
            ratios.append(eq[0] / truth)
            if abs(eq[0] - truth) > k_sigma * eq_sd[0]:
                outside.append((ts, c.frequency_hz, eq[0], eq_sd[0], truth))
        a = out.advisory
        if out.advisory_changed and a is not None and a.level.name != "NORMAL":
            posted.append((ts, a.reason, oracle.judge(a.level.name, a.min_speed_kmh,
                                                      a.max_speed_kmh, ts)))
    assert waited  # (the premise: a fit that cannot resolve a configured mode)
    assert all(founded for _, _, (founded, _) in posted), posted
    assert len(ratios) >= 4 and 0.9 <= float(np.median(ratios)) <= 1.1, ratios
    assert not outside, outside
