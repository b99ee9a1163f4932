"""Never NORMAL on what the node cannot see (issue 20, part A): dead, stuck and misread sensors
out of the evidence, the blind flag and policy, the gravity check, the startup layout check.

Recordings: a lock-in of the 0.328 Hz mode (V8: 8 half-waves, a node at 0.5 L) to 0.20 m (1.6x
its closure amplitude 0.04/f = 0.122 m) on the shipped bridge, synthesised with truth at 10 Hz
and fed through the pipeline the node and `vivride replay` share. Oracles: the truth sidecar's
amplitude timeline and the closed-form sine shapes (which sensors sit at nodes)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vivride_ros.comfort.bridge import load_bridge
from vivride_ros.estimation import SensorConfig
from vivride_ros.estimation.modeshape import as_mode
from vivride_ros.pipeline import Pipeline, PipelineConfig
from vivride_ros.runtime import build_pipeline, make_comfort_evaluator
from vivride_ros.scenarios.library import lockin_envelope
from vivride_ros.scenarios.synth import (ACCEL_STAMPED, IMU, Dropout, Sideways, Stuck, VivComponent,
                                         mode_for_frequency, synthesize)
from vivride_ros.scenarios.truth import first_crossing_s, timeline
from vivride_ros.settings import load_node_yaml

BRIDGE = load_bridge()
L = BRIDGE.length_m
F0, PEAK_M = 0.328, 0.20
CLOSURE_M = 0.04 / F0
FS = 10.0
#: quiet 40 s, grow 60 s, hold 200 s, decay 40 s, quiet 140 s
ENVELOPE = lockin_envelope(PEAK_M, 40.0, 60.0, 200.0, 40.0)
DURATION_S = 480.0
SHIPPED = (["deck_1", "deck_2", "deck_3", "deck_4"], [0.2 * L, 0.5 * L, 0.7 * L, 0.825 * L])
#: another layout: V8 seen only by s2 (0.3 L, |psi| 0.95) and s5 (0.9 L, 0.59); 0.125, 0.5 and
#: 0.75 L are its nodes, and every other mode is seen by them
OTHER = (["s1", "s2", "s3", "s4", "s5"], [0.125 * L, 0.3 * L, 0.5 * L, 0.75 * L, 0.9 * L])
V8 = "V8 0.328 Hz"


def _synth(layout, faults=(), message_type="vivride_msgs/msg/AccelerationBlock",
           duration_s=DURATION_S, envelope=ENVELOPE):
    ids, x = layout
    comp = VivComponent(mode_for_frequency(BRIDGE.modes, F0), envelope, [(0.0, F0)])
    return synthesize(name="blind", duration_s=duration_s, sensor_ids=ids, x_m=x, fs_hz=FS,
                      span_m=L, modes=BRIDGE.modes, viv=[comp], faults=list(faults), seed=20,
                      message_type=message_type, include_gravity=message_type != "vivride_msgs/msg/AccelerationBlock")


@pytest.fixture(scope="module")
def comfort():
    settings = load_node_yaml()
    return make_comfort_evaluator("table", "A", BRIDGE, None, tuple(settings["vehicles"]))


def _pipeline(comfort, sensors, **overrides):
    s = load_node_yaml(None, overrides)
    cfg = PipelineConfig(advisory=s.advisory_config(L), blind=s.blind_policy())
    return Pipeline(sensors, comfort, cfg, tracker_params=s.tracker,
                    modes=[as_mode(m) for m in BRIDGE.modes])


def _run(pipe, res, vectors=False):
    """Feed ``res`` in 1 s chunks as the node gets it (blocks, or 3-axis messages through the
    vector ingest), tick on the step schedule; the full updates' outputs, times from 0."""
    sched = pipe.new_schedule()
    n = int(FS)
    outs = []
    topic = next(t for t in pipe.inputs.topics if "imu" in t) if vectors else None
    for i in range(0, res.t_s.size, n):
        sl = slice(i, i + n)
        t = res.t_s[sl]
        for j, sid in enumerate(res.sensor_ids):
            a = res.accel_ms2[sl, j]
            ok = np.isfinite(a)
            if not ok.any():
                continue
            if vectors:
                axes = res.axes_ms2[sid][sl] if res.axes_ms2 and sid in res.axes_ms2 else \
                    np.column_stack([np.zeros(n), np.zeros(n), a])
                pipe.ingest_vector_batch(topic, [sid] * int(ok.sum()), t[ok], axes[ok])
            else:
                pipe.add_block(sid, float(t[0]), FS, a)
        for ts in sched.advance(float(t[-1])):
            out = pipe.tick(ts)
            if out is not None and out.full_update:
                outs.append(out)
    return outs


def _truth(res):
    tt, _, amp = timeline(res.truth)
    return tt, amp, first_crossing_s(tt, amp, CLOSURE_M)


def _over(res, t):
    tt, amp, _ = _truth(res)
    return amp[min(int(t), amp.size - 1)] > CLOSURE_M


def test_the_observers_dying_one_by_one_leave_the_closure_in_force_and_say_blind(comfort) -> None:
    """The three sensors that see V8 stop one by one during the lock-in; mid-span (its node)
    stays. CLOSURE before, and from 30 s after the last observer died every update is blind,
    names V8 and the sensors that would restore it, and holds the CLOSURE to the end, through
    the decay the node cannot see (the issue's run published NORMAL at +595 s)."""
    ids = SHIPPED[0]
    deaths = {"deck_1": 130.0, "deck_3": 150.0, "deck_4": 170.0}
    res = _synth(SHIPPED, [Dropout(s, t, DURATION_S) for s, t in deaths.items()])
    sensors = [SensorConfig(s, x, ("z",), FS) for s, x in zip(*SHIPPED)]
    outs = _run(_pipeline(comfort, sensors), res)
    _, _, t_cross = _truth(res)
    first_closure = next(o.time_s for o in outs if o.advisory and o.advisory.level.name == "CLOSURE")
    assert first_closure <= t_cross + 30.0
    assert not any(o.advisory.level.name == "NORMAL" for o in outs if o.time_s >= first_closure)
    blind = [o for o in outs if o.time_s >= max(deaths.values()) + 30.0]
    assert blind and all(o.blind and V8 in o.unobserved_modes for o in blind)
    for o in blind:
        assert o.restoring_sensors[o.unobserved_modes.index(V8)] == "deck_1,deck_3,deck_4"
        assert o.advisory.level.name == "CLOSURE" and o.decision is None  # held, stale
        assert o.advisory.reason.startswith(f"blind to ") and V8 in o.advisory.reason
        assert o.estimator_level == "ERROR" and V8 in o.estimator_message
    assert not _over(res, blind[-1].time_s)  # the deck is quiet by now: the node cannot know
    assert blind[-1].estimator_values["unobserved_modes"].split(",")[:1] == ["V1 0.082 Hz"]
    health = {h.sensor_id: h for h in blind[-1].sensor_health}
    assert all(health[s].values["evidence"] == "stale" for s in deaths) and health["deck_2"].level == "OK"
    # the dead sensors' deaths before the last one are observable: no blind for V8 yet
    assert not any(V8 in o.unobserved_modes for o in outs if 100.0 <= o.time_s < 170.0)
    assert ids[1] not in deaths


@pytest.fixture(scope="module")
def stuck_recording():
    """deck_1, deck_3, deck_4 stuck at their last reading from 20 s on, still publishing."""
    return _synth(SHIPPED, [Stuck(s, 20.0) for s in ("deck_1", "deck_3", "deck_4")])


def test_sensors_stuck_before_the_event_never_let_the_node_say_normal(comfort, stuck_recording) -> None:
    res = stuck_recording
    sensors = [SensorConfig(s, x, ("z",), FS) for s, x in zip(*SHIPPED)]
    outs = _run(_pipeline(comfort, sensors), res)
    # blind policy hold: nothing founded a NORMAL, nothing to hold: no advisory at all
    assert all(o.advisory is None for o in outs)
    later = [o for o in outs if o.time_s >= 60.0]
    assert all(o.blind and V8 in o.unobserved_modes for o in later)
    health = {h.sensor_id: h for h in later[-1].sensor_health}
    for s in ("deck_1", "deck_3", "deck_4"):
        assert health[s].level == "ERROR" and health[s].values["evidence"] in ("stuck", "constant")
        assert "constant" in health[s].message
    # within the first window of the fault the newest 10 s already say stuck (not yet the whole)
    early = next(o for o in outs if o.time_s >= 35.0)
    assert {h.sensor_id: h.values["evidence"] for h in early.sensor_health}["deck_1"] == "stuck"


def test_the_closure_policy_closes_after_blind_after_s(comfort, stuck_recording) -> None:
    res = stuck_recording
    sensors = [SensorConfig(s, x, ("z",), FS) for s, x in zip(*SHIPPED)]
    outs = _run(_pipeline(comfort, sensors, blind_policy="closure", blind_after_s=60.0), res)
    since = next(o.blind_since_s for o in outs if o.blind and math.isfinite(o.blind_since_s))
    first = next(o for o in outs if o.advisory is not None)
    assert first.advisory.level.name == "CLOSURE" and first.advisory.reason.startswith("blind for")
    assert since + 60.0 <= first.time_s <= since + 60.0 + 5.0
    assert all(o.advisory.level.name == "CLOSURE" for o in outs if o.time_s >= first.time_s)
    # speed_limit: the lowest posted speed only
    outs = _run(_pipeline(comfort, sensors, blind_policy="speed_limit", blind_after_s=60.0), res)
    first = next(o for o in outs if o.advisory is not None)
    assert first.advisory.level.name == "SPEED_LIMIT"
    assert first.advisory.min_speed_kmh == first.advisory.max_speed_kmh == 40.0


def test_a_sensor_that_recovers_restores_the_evidence_and_normal_comes_only_from_the_data(comfort) -> None:
    """The three observers silent from 20 to 150 s (blind), back during the lock-in: CLOSURE on
    their data, held through the decay, NORMAL only once the truth is quiet (hold_s 60)."""
    res = _synth(SHIPPED, [Dropout(s, 20.0, 150.0) for s in ("deck_1", "deck_3", "deck_4")])
    sensors = [SensorConfig(s, x, ("z",), FS) for s, x in zip(*SHIPPED)]
    outs = _run(_pipeline(comfort, sensors, hold_s=60.0), res)
    assert all(o.advisory is None for o in outs if o.time_s < 150.0)
    assert all(o.blind for o in outs if 60.0 <= o.time_s < 150.0)
    closure = next(o.time_s for o in outs if o.advisory and o.advisory.level.name == "CLOSURE")
    assert 150.0 < closure <= 150.0 + 60.0
    back = next(o.time_s for o in outs if o.time_s > 150.0 and not o.blind)
    assert back <= 150.0 + 0.9 * 90.0 + 10.0  # the returning windows full again
    normal = [o.time_s for o in outs if o.advisory and o.advisory.level.name == "NORMAL"]
    assert normal, "NORMAL once the data found it"
    tt, amp, _ = _truth(res)
    quiet_from = tt[np.flatnonzero(amp > 1e-3)[-1]]
    assert min(normal) >= quiet_from  # never NORMAL while the deck still moved
    assert not any(o.blind for o in outs if o.time_s >= back)


def test_the_other_layout_goes_blind_when_its_last_observer_of_v8_dies(comfort) -> None:
    res = _synth(OTHER, [Dropout("s2", 130.0, 300.0), Dropout("s5", 160.0, 300.0)],
                 duration_s=300.0)
    sensors = [SensorConfig(s, x, ("z",), FS) for s, x in zip(*OTHER)]
    outs = _run(_pipeline(comfort, sensors), res)
    assert not any(o.blind for o in outs if 100.0 <= o.time_s < 160.0)
    late = [o for o in outs if o.time_s >= 190.0]
    assert late and all(o.unobserved_modes == (V8,) and o.restoring_sensors == ("s2,s5",) for o in late)
    assert all(o.advisory.level.name == "CLOSURE" for o in late)


@pytest.fixture(scope="module")
def sideways():
    """Every sensor mounted on its side (up = x): gravity and the vertical motion on x."""
    return _synth(SHIPPED, [Sideways(s, "x") for s in SHIPPED[0]], IMU, duration_s=240.0)


def test_sideways_imu_sensors_with_the_default_vertical_axis_are_misread_and_never_say_normal(
        comfort, sideways) -> None:
    sensors = [SensorConfig(s, x, ("x", "y", "z")) for s, x in zip(*SHIPPED)]
    outs = _run(_pipeline(comfort, sensors), sideways, vectors=True)
    assert all(o.advisory is None for o in outs)  # never NORMAL "no VIV" on z's lateral noise
    last = outs[-1]
    assert last.blind and len(last.unobserved_modes) == 11
    for h in last.sensor_health:
        assert h.level == "ERROR" and h.values["evidence"] == "misread"
        assert f"sensor {h.sensor_id}: gravity is on axis x" in h.message
        assert "`vertical_axis: x`" in h.message
    # the control: the same data with the key fixed close the bridge within 30 s of the crossing
    fixed = [SensorConfig(s, x, ("x", "y", "z"), vertical_axis="x") for s, x in zip(*SHIPPED)]
    outs = _run(_pipeline(comfort, fixed), sideways, vectors=True)
    _, _, t_cross = _truth(sideways)
    first = next(o.time_s for o in outs if o.advisory and o.advisory.level.name == "CLOSURE")
    assert first <= t_cross + 30.0 and not any(o.blind for o in outs if o.time_s >= 90.0)


def test_sideways_accelstamped_sensors_replayed_from_a_recording_are_misread(tmp_path: Path) -> None:
    """The writer's AccelStamped output (one topic per sensor), its sensors file (no
    vertical_axis), `vivride replay`'s code and the outputs' Advisory/VivState messages."""
    from vivride_ros.replay import replay
    from vivride_ros.ros import convert
    from vivride_ros.scenarios.writer import write_scenario, write_sensors_file

    res = _synth(SHIPPED, [Sideways(s, "x") for s in SHIPPED[0]], ACCEL_STAMPED, duration_s=150.0,
                 envelope=[(0.0, PEAK_M), (150.0, PEAK_M)])
    bag = tmp_path / "sideways.mcap"
    write_scenario(res, bag, block_s=1.0)
    sensors = write_sensors_file(res, tmp_path / "sensors.yaml")
    assert "geometry_msgs/msg/AccelStamped" in sensors.read_text()
    out = replay(bag, load_node_yaml(None, {"sensors_file": str(sensors),
                                            "blind_policy": "closure", "blind_after_s": 30.0}))
    last = out.outputs[-1]
    assert {h.values["evidence"] for h in last.sensor_health} == {"misread"}
    assert all("gravity is on axis x" in h.message for h in last.sensor_health)
    assert [c.level for c in out.changes] == ["CLOSURE"] and out.changes[0].reason.startswith("blind for")
    msg = convert.advisory_msg(last.advisory, "b", last.time_s, last.advisory_since_s, True,
                               blind=last.blind, unobserved_modes=last.unobserved_modes)
    assert msg.blind and V8 in list(msg.unobserved_modes)
    state = convert.viv_state_msg(last, "b")
    assert state.blind and len(state.restoring_sensors) == len(state.unobserved_modes) == 11


def test_the_startup_check_warns_of_a_layout_that_cannot_see_a_mode(tmp_path: Path) -> None:
    f = tmp_path / "sensors.yaml"
    f.write_text("sensors:\n" + "".join(f"  - {{id: q{i}, x_m: {x * L}, axes: [z]}}\n"
                                        for i, x in enumerate((0.25, 0.5, 0.75))))
    rt = build_pipeline(load_node_yaml(None, {"sensors_file": str(f)}))
    # 0.25, 0.5, 0.75 L are nodes of every mode with a multiple of 4 half-waves: V4, V8, V11
    assert [w.split("observes ")[1].split(" above")[0] for w in rt.warnings] == [
        "V4 0.178 Hz", "V8 0.328 Hz", "V11 0.557 Hz"]
    assert build_pipeline(load_node_yaml()).warnings == ()


def test_after_a_gap_the_reason_names_the_measured_frequency_and_amplitude(comfort) -> None:
    """Every sensor silent for 20 s during the lock-in: the decisions from the partial data
    after it name the lock-in's frequency and amplitude (truth), not a neighbouring mode's
    track that absorbed it at a short support (before: "0.284 Hz, 0.419 m" for 0.328 Hz, 0.20 m)."""
    res = _synth(SHIPPED, [Dropout(s, 150.0, 170.0) for s in SHIPPED[0]], duration_s=230.0)
    sensors = [SensorConfig(s, x, ("z",), FS) for s, x in zip(*SHIPPED)]
    outs = _run(_pipeline(comfort, sensors), res)
    after = [o for o in outs if o.time_s > 170.0 and o.decision is not None]
    assert after and not after[0].evidence  # decided from partial data
    for o in after:
        assert abs(o.decision.frequency_hz - F0) < 0.005, o.decision.reason
        assert o.decision.amplitude_m == pytest.approx(PEAK_M, rel=0.1), o.decision.reason
        assert f"{F0:.3f} Hz" in o.decision.reason
