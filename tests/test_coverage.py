"""Issue 20 part C end to end (`vivride replay`'s path): saturated sensors and motion the model
does not cover are still seen, judged and named.

Short synthetic recordings on the shipped layout (four sensors) with truth sidecars; the oracle
is the truth (the true antinode amplitude against 0.04/f at the true frequency, expected 0 s of
NORMAL over it and CLOSURE within 30 s of its crossing), never the estimate.
bench/bench_coverage.py runs the longer cases (cold start, 1.02/1.05 Hz, the FE fallback).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vivride_ros.commands.synth import level_rule_for
from vivride_ros.replay import replay
from vivride_ros.runtime import build_pipeline
from vivride_ros.scenarios.library import default_sensors, growing_lockin
from vivride_ros.scenarios.synth import (
    ACCELERATION_BLOCK,
    Saturation,
    SinusoidalMode,
    VivComponent,
    synthesize,
)
from vivride_ros.scenarios.truth import first_crossing_s, timeline
from vivride_ros.scenarios.writer import write_scenario
from vivride_ros.settings import load_node_yaml

T0 = 1_767_225_600.0


@pytest.fixture(scope="module")
def settings():
    return load_node_yaml()


def _replay(d: Path, name: str, res, settings):  # noqa: ANN001, ANN202
    bag = d / f"{name}.mcap"
    write_scenario(res, bag, start_unix_s=T0)
    return replay(bag, settings)


def _against_truth(res, out) -> tuple[float, float]:  # noqa: ANN001
    """(CLOSURE minus the true crossing of 0.04/f, s; seconds of NORMAL or silence over it
    after the first 30 s, at the full updates)."""
    t, f, a = timeline(res.truth)
    limit = 0.04 / float(np.nanmax(f))
    closed = next((c.t - T0 for c in out.changes if c.level == "CLOSURE"), math.inf)
    normal = sum(5.0 for o in out.outputs if o.full_update and o.time_s - T0 >= 30.0
                 and float(np.interp(o.time_s - T0, t, a)) > limit
                 and (o.advisory is None or o.advisory.level.name == "NORMAL"))
    return closed - first_crossing_s(t, a, limit), normal


@pytest.fixture(scope="module")
def clipped(tmp_path_factory, settings):
    """A growing lock-in (0.328 Hz, 0 -> 0.25 m over 60 s, twice its closure amplitude, crossed
    at 69 s: before the first full window, so the safety path's fit of partial data must see
    it) held for 110 s, as one Imu stream per sample (gravity on z, 20 Hz): unclipped, with
    deck_1 clipped at +-0.4 m/s^2 about gravity, and with every sensor clipped so."""
    d = tmp_path_factory.mktemp("clipped")
    rule = level_rule_for(settings)
    ids, _ = default_sensors()
    out = {}
    for label, faults in (("none", []), ("one", [Saturation(ids[0], 0.4, "gravity")]),
                          ("all", [Saturation(s, 0.4, "gravity") for s in ids])):
        res = growing_lockin(level_rule=rule, fs_hz=20.0, message_type="sensor_msgs/msg/Imu",
                             quiet_s=40.0, grow_s=60.0, hold_s=110.0,
                             extra={"faults": faults, "seed": 6})
        out[label] = (res, _replay(d, label, res, settings))
    return out


def test_every_sensor_clipped_about_gravity_still_closes_within_30_s_of_the_true_crossing(clipped):
    """The clipped samples are lower bounds; the fit to the unclipped ones recovers the tone
    (before: the amplitude of a sensor clipped at 0.4 m/s^2 read at most ~0.12 m at 0.328 Hz,
    the closure amplitude, however large the motion)."""
    res, out = clipped["all"]
    delay, normal = _against_truth(res, out)
    assert delay <= 30.0 and normal == 0.0, (delay, normal, out.changes)
    last = out.outputs[-1]
    seen = {h.sensor_id: h for h in last.sensor_health}
    for sid in ("deck_1", "deck_3", "deck_4"):  # deck_2 sits at a node of the mode: unclipped
        h = seen[sid]
        assert h.level == "WARN" and "amplitude fitted to the unclipped samples" in h.message
        assert float(h.values["clipped_fraction"]) > 0.5
        assert h.values["saturated_beyond_use"] is False
    assert seen["deck_2"].values["clipped_fraction"] == "0.00"
    # the safety path's amplitude of now (the conservative one the decision uses) over the hold:
    # not below the truth (fitting the clipped samples too read 0.13 m, about the closure
    # amplitude, for the true 0.25 m) and not far above it
    now = [o.decision.amplitude_m for o in out.outputs
           if o.full_update and o.time_s - T0 >= 100.0 and o.decision is not None
           and abs(o.decision.frequency_hz - 0.328) <= 0.01]
    assert len(now) >= 10 and all(0.97 * 0.25 <= a <= 1.3 * 0.25 for a in now), now
    # the long window's amplitude over the hold (every window inside it) against the truth
    held = [o.tracks[o.dominant_index].amplitude_m for o in out.outputs
            if o.full_update and o.time_s - T0 >= 100.0 + 90.0 and o.dominant_index >= 0]
    assert held and all(a == pytest.approx(0.25, rel=0.05) for a in held), held


def _levels(changes) -> list[tuple[str, float]]:  # noqa: ANN001
    """Each level the advisory took and when it first took it (a change of the speed band
    within SPEED_LIMIT is no new level)."""
    out: list[tuple[str, float]] = []
    for c in changes:
        if not out or out[-1][0] != c.level:
            out.append((c.level, c.t))
    return out


def test_clipping_on_one_sensor_changes_no_advisory(clipped):
    """The other sensors carry the estimate: the same levels, each within one update (the
    clipped sensor's larger 1-sigma may move a speed band's step by a safety step)."""
    a, b = _levels(clipped["none"][1].changes), _levels(clipped["one"][1].changes)
    assert [lv for lv, _ in b] == [lv for lv, _ in a]
    assert all(abs(p[1] - q[1]) <= 5.0 for p, q in zip(a, b))
    assert "CLOSURE" in [lv for lv, _ in a]


@pytest.fixture(scope="module")
def unmodelled(tmp_path_factory, settings):
    """Lock-ins at 1.3x their closure amplitude of modes the bridge file does not list: 1.2 Hz
    (25 half-waves, beyond the estimator band) and 0.7 Hz (15 half-waves, in the band, 26 %
    above its highest mode), growing over 100 s (AccelerationBlock, 20 Hz)."""
    d = tmp_path_factory.mktemp("unmodelled")
    rule = level_rule_for(settings)
    ids, x = default_sensors()
    out = {}
    for f, half_waves in ((1.2, 25), (0.7, 15)):
        amp = 1.3 * 0.04 / f
        comp = VivComponent(SinusoidalMode(f, half_waves), [(40.0, 0.0), (140.0, amp),
                                                            (200.0, amp)], [(0.0, f)])
        res = synthesize(name=f"u{f:g}", duration_s=200.0, sensor_ids=ids, x_m=x, fs_hz=20.0,
                         viv=[comp], seed=3, level_rule=rule, message_type=ACCELERATION_BLOCK)
        out[f] = (res, _replay(d, f"u{f:g}", res, settings))
    return out


@pytest.mark.parametrize("f", [1.2, 0.7])
def test_a_lockin_of_a_mode_the_bridge_file_does_not_list_closes_and_is_named(unmodelled, f):
    """Before: at 1.2 Hz NORMAL for the whole event, every status OK, "no mode tracked"."""
    res, out = unmodelled[f]
    delay, normal = _against_truth(res, out)
    assert delay <= 30.0 and normal == 0.0, (delay, normal, out.changes)
    named = [o for o in out.outputs if o.full_update
             and f"unmodelled motion {f:.1f}" in o.estimator_message]
    assert named and all(o.estimator_level in ("WARN", "ERROR") for o in named)
    assert all("no configured mode near it" in o.estimator_values["unmodelled"] for o in named)
    closure = next(c for c in out.changes if c.level == "CLOSURE")
    assert closure.frequency_hz == pytest.approx(f, abs=0.005)  # judged at its own frequency
    # named: by the guard ("no configured mode near it") or, in the band, by the track's shape
    # check ("measured shape at 0.700 Hz: no configured mode at this frequency"), whichever
    # component's amplitude of now decides the closure
    assert "no configured mode" in closure.reason
    if f > 1.0:  # beyond the comfort model's frequencies: judged there, conservatively
        assert "beyond the estimator band" in closure.reason
        assert "comfort beyond the model's 1 Hz" in closure.reason


def test_the_startup_check_warns_of_a_guard_band_that_is_off(settings):
    shipped = build_pipeline(settings)
    assert not any("guard" in t or "band_hi_hz" in t for t in shipped.warnings)
    assert len(shipped.notes) == 1 and "0.641-2 Hz" in shipped.notes[0]
    off = build_pipeline(load_node_yaml(None, {"estimator.guard_hi_hz": 0.0}))
    assert any("estimator.guard_hi_hz" in t and "guard band is off" in t for t in off.warnings)


def test_the_mode_shape_fallback_keeps_up_with_a_growing_lock_in(tmp_path):
    """The finite-element bridge file that does not fit the deck (5 half-waves over 1200 m
    configured; the deck moves in 8 over 1650 m), its three sensors (0.951, 0, 0.951 of the
    antinode), a lock-in growing 0 -> 0.25 m in 60 s: the amplitude the closure reads (A + 2
    sigma, :attr:`ComponentStatus.conservative_for_closure_m`) is inside +20 %/-0 % of the truth
    at every decision from 0.05 m on, growing and held (issue 20). The truth is the mode's
    whole motion, the Hilbert envelope of its VIV and its own buffeting
    (scenarios.truth.mode_envelope_m). Before: the standing wave tried only once the track
    left QUIET (0.957-0.971 until the lock-in was classified); then 0.961 at the first decision
    (the support reaching back before the onset; the young tone's frequency 0.0057 Hz high with
    a 1-sigma of 0.00044 Hz: estimation/onset.py)."""
    from vivride_ros.scenarios.model_faults import FE_SENSORS, fe_bridge_yaml
    from vivride_ros.scenarios.truth import mode_envelope_m
    from vivride_ros.scenarios.writer import write_sensors_file

    bridge = tmp_path / "fe.bridge.yaml"
    bridge.write_text(fe_bridge_yaml())
    base = load_node_yaml()
    res = growing_lockin(quiet_s=40.0, grow_s=60.0, hold_s=15.0, fs_hz=10.0, seed=6,
                         level_rule=level_rule_for(base), extra=dict(FE_SENSORS))
    sensors = write_sensors_file(res, tmp_path / "fe.sensors.yaml")
    settings = load_node_yaml(None, {"sensors_file": str(sensors), "bridge_file": str(bridge),
                                     "comfort_method": "simulate",
                                     "estimator.window_s": 30.0, "estimator.band_lo_hz": 0.2})
    env = mode_envelope_m(res.truth, res.truth["viv"]["components"][0]["mode_frequency_hz"])
    t = np.arange(env.size) / res.fs_hz
    rows = []

    def on_step(o) -> None:  # noqa: ANN001
        true = float(np.interp(o.time_s - T0, t, env))
        used = [c.conservative_for_closure_m for c in o.components
                if abs(c.now.frequency_hz - 0.328) <= 0.01]
        if o.decision is not None and true >= 0.05 and used:
            rows.append((o.time_s - T0, max(used) / true))

    bag = tmp_path / "fe.mcap"
    write_scenario(res, bag, start_unix_s=T0)
    replay(bag, settings, on_step=on_step)
    growing = [r for r in rows if r[0] < 100.0]
    held = [r for r in rows if r[0] >= 100.0]
    assert len(growing) >= 8 and held, rows
    assert growing[0][0] < 58.0, rows  # the first decision, 16 s into the ramp (0.068 m)
    assert all(1.0 <= r[1] <= 1.2 for r in rows), rows