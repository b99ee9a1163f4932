"""Hostile input at the pipeline (issue 13, items 1-5 and 8): rates, stamps, bad messages,
log times decades off and state files. Oracles: the truth sidecars of the scenario
recordings and the clean replay of the same recording."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import craft
from conftest import ROOT, run, vivride_cmd
from vivride_ros.advisory import AdvisoryHold, Decision, Level
from vivride_ros.bag import mcap_io as mi
from vivride_ros.estimation import SensorConfig, TrackerParams, VivTracker
from vivride_ros.pipeline import ComfortArrays, Pipeline, PipelineConfig, StepSchedule
from vivride_ros.replay import replay
from vivride_ros.settings import load_node_yaml
from vivride_ros.state_file import MAX_STATE_BYTES, load_state, save_state, state_text

BAGS = ROOT / "bags"
SENSORS = [SensorConfig(f"deck_{i}", x) for i, x in enumerate((330.0, 825.0, 1155.0, 1361.25), 1)]


def calm(vehicle: str, speeds: np.ndarray, f: float, amp: float) -> ComfortArrays:
    z = np.zeros_like(speeds)
    return ComfortArrays(z + 0.1, z, z, 1650 / (speeds / 3.6), tuple("not uncomfortable" for _ in speeds))


def _levels(res) -> list[str]:  # noqa: ANN001
    out = [c.level for c in res.changes]
    return [lv for i, lv in enumerate(out) if i == 0 or out[i - 1] != lv]


@pytest.fixture(scope="module")
def settings():
    return load_node_yaml()


@pytest.fixture(scope="module")
def clean(settings):
    return {name: replay(BAGS / f"{name}.mcap", settings)
            for name in ("single_mode_lockin", "imu_single_mode")}


# -- 1. absurd rates -----------------------------------------------------------------------------
def test_absurd_sample_rates_are_refused_without_allocating(settings) -> None:
    p = Pipeline(SENSORS, calm, PipelineConfig())
    for fs in (1e9, 1e7, 1e6, 2001.0):  # from configured sensors that have not sent data yet
        for s in SENSORS:
            p.add_block(s.id, 1_767_225_600.0, fs, np.zeros(100), ["z"])
    out = p.step(1_767_225_610.0)
    ring = sum(b.sums.nbytes + b.covered.nbytes for b in p.tracker._buffers.values()
               if b.fs_hz is not None)
    assert ring == 0  # the 1e9 Hz block asked for a 93 GiB ring; 1e6 Hz for 100 MB per sensor
    for h in out.sensor_health:
        assert h.values["rate_mismatch"] >= 1 and h.level == "ERROR"
        assert "above the 2000 Hz limit" in h.message


# -- 2. the first block does not fix the rate --------------------------------------------------
def test_a_50_5_hz_first_block_does_not_hide_the_closure(tmp_path: Path, settings, clean) -> None:
    from vivride_ros.bag.cdr_fast import decode_acceleration_block

    seen: set[str] = set()

    def edit(m):  # noqa: ANN001, ANN202
        b = decode_acceleration_block(m.data)
        if b.frame_id in seen:
            return [(m.log_time_ns, m.data)]
        seen.add(b.frame_id)  # one first block per sensor declares 50.5 Hz
        return [(m.log_time_ns, craft.block_cdr(b.frame_id, b.stamp_ns, 50.5,
                                                b.samples.ravel().tolist(), b.axis_names,
                                                b.sequence))]

    bag = tmp_path / "first_block_50_5.mcap"
    craft.rewrite(BAGS / "single_mode_lockin.mcap", bag, edit)
    res = replay(bag, settings)
    assert "CLOSURE" in _levels(res)  # the truth sidecar's CLOSURE (it was: no advisory at all)
    assert _levels(res) == _levels(clean["single_mode_lockin"])
    health = {h.sensor_id: h for h in res.outputs[-1].sensor_health}
    assert all(h.values["rate_mismatch"] == 1 and h.values["fs_hz"] == "50" for h in health.values())


def test_a_sensor_rate_change_is_adopted_and_reported() -> None:
    tr = VivTracker(SENSORS[:1], params=TrackerParams())
    t = 0.0
    for _ in range(40):  # 20 s at 50 Hz
        tr.add_block("deck_1", t, 50.0, np.sin(np.arange(25) * 0.1))
        t += 0.5
    first = tr.update(t)
    assert first.sensor_health[0].fs_hz == 50.0
    for _ in range(240):  # then 120 s at 100 Hz
        tr.add_block("deck_1", t, 100.0, np.sin(np.arange(50) * 0.05))
        t += 0.5
    h = tr.update(t).sensor_health[0]
    assert h.fs_hz == 100.0 and h.rate_changes == 1
    assert h.window_fill > 0.9  # the new rate's data fills the window again
    configured = VivTracker([SensorConfig("deck_1", 330.0, fs_hz=50.0)])
    configured.add_block("deck_1", 0.0, 100.0, np.zeros(50))  # fs_hz given: the file decides
    hc = configured.update(1.0).sensor_health[0]
    assert hc.fs_hz == 50.0 and hc.rate_mismatch == 1


def test_imu_rate_is_inferred_over_many_stamps_and_batching_does_not_matter() -> None:
    rng = np.random.default_rng(4)
    t = 100.0 + np.arange(0, 60, 1 / 20) + rng.normal(0, 2e-4, 1200)  # 20 Hz, jittered
    v = np.sin(t)
    a, b = VivTracker(SENSORS[:1]), VivTracker(SENSORS[:1])
    a.add_samples("deck_1", t, v)
    for i in range(0, len(t), 7):  # 7 samples at a time: the runs are counted in sample order
        b.add_samples("deck_1", t[i: i + 7], v[i: i + 7])
    ha, hb = a.update(160.0).sensor_health[0], b.update(160.0).sensor_health[0]
    assert ha.fs_hz == hb.fs_hz == 20.0 and ha.samples == hb.samples == 1200
    t2 = 160.0 + np.arange(0, 30, 1 / 50)  # the sensor now samples at 50 Hz
    for tr in (a, b):
        for i in range(0, len(t2), 13 if tr is b else len(t2)):
            tr.add_samples("deck_1", t2[i: i + 13 if tr is b else None], np.sin(t2[i: i + 13 if tr is b else None]))
    ha, hb = a.update(190.0).sensor_health[0], b.update(190.0).sensor_health[0]
    assert ha.fs_hz == hb.fs_hz == 50.0 and ha.rate_changes == hb.rate_changes == 1
    (xa, ta, fa), (xb, tb, fb) = (tr._buffers["deck_1"].window() for tr in (a, b))
    assert np.array_equal(xa, xb) and ta == tb and fa == fb > 0.3  # the same window either way


# -- 3. one bad Imu message is one message ------------------------------------------------------
def test_a_bad_imu_message_costs_one_message_offline_as_live(tmp_path: Path, settings, clean) -> None:
    last = [None]

    def edit(m):  # noqa: ANN001, ANN202
        out = [(m.log_time_ns, m.data)]
        if last[0] is None or m.log_time_ns - last[0] >= 60 * 10**9:
            last[0] = m.log_time_ns
            out.append((m.log_time_ns, b"\x00\x01\x00\x00" + b"\x00" * 8))  # a 12-byte Imu
        return out

    bag = tmp_path / "bad_imu.mcap"
    craft.rewrite(BAGS / "imu_single_mode.mcap", bag, edit)
    res = replay(bag, settings)
    ref = clean["imu_single_mode"]
    inserted = res.messages - ref.messages
    assert inserted >= 5 and res.decode_errors == inserted  # each bad message counted once
    assert _levels(res) == _levels(ref) and "CLOSURE" in _levels(res)
    assert ([h.values["samples"] for h in res.outputs[-1].sensor_health]
            == [h.values["samples"] for h in ref.outputs[-1].sensor_health])
    # Live, the node feeds each message through the same call; it counts the same errors.
    p = Pipeline(SENSORS, calm, PipelineConfig())
    for m in mi.read_messages(bag):
        p.add_serialized_imu(m.data, received_s=m.log_time_ns * 1e-9)
    assert p.counters["decode_errors"] == inserted


def test_empty_axis_names_are_refused_alike_offline_and_live() -> None:
    data = craft.block_cdr("deck_1", craft.T0_NS, 50.0, [0.1] * 25, axes=())
    p = Pipeline(SENSORS, calm, PipelineConfig())
    assert p.add_serialized_block(data) is None
    assert p.counters["decode_errors"] == 1  # the same bytes, the same call, live and offline
    assert p.add_block("deck_1", 0.0, 50.0, np.zeros(25), []) is None
    assert p.counters["malformed_messages"] == 1


# -- 5. log times far off -------------------------------------------------------------------------
class _TooManySteps(Exception):
    pass


def _bounded_replay(bag: Path, settings, limit: int = 2000):  # noqa: ANN001
    steps = [0]

    def on_step(_out):  # noqa: ANN001, ANN202
        steps[0] += 1
        if steps[0] > limit:
            raise _TooManySteps(steps[0])

    return replay(bag, settings, on_step=on_step), steps[0]


@pytest.mark.parametrize("where", ["1970", "30 days late"])
def test_one_wild_log_time_costs_a_few_steps_and_is_reported(tmp_path: Path, settings, clean,
                                                             where: str) -> None:
    state = {"n": 0}

    def edit(m):  # noqa: ANN001, ANN202
        state["n"] += 1
        if state["n"] == 5000:
            log = 123_456_789 if where == "1970" else m.log_time_ns + 30 * 86400 * 10**9
            return [(log, m.data)]
        return [(m.log_time_ns, m.data)]

    bag = tmp_path / "wild.mcap"
    craft.rewrite(BAGS / "single_mode_lockin.mcap", bag, edit)
    res, steps = _bounded_replay(bag, settings)  # 3.5e8 empty steps (1970) used to hang replay
    ref = clean["single_mode_lockin"]
    assert steps <= len(ref.outputs) + 10
    # replay steps on the data's stamps (as the node): the wild log time makes the message's
    # stamp implausible, so it is refused and named, and the schedule never sees the jump
    assert res.rejected == {"messages stamped outside the plausible window around their log time": 1}
    assert res.schedule.gap_count == 0
    assert _levels(res) == _levels(ref)


def test_step_schedule_skips_an_empty_stretch_in_constant_time() -> None:
    s = StepSchedule(5.0, max_catch_up=3)
    s.advance(0.0)
    assert s.advance(12.0) == [5.0, 10.0]
    due = s.advance(1e15)  # 2e14 periods ahead
    assert due == [15.0, 20.0, 25.0] and s.gap_count == 1
    assert s.next_s > 1e15 and (s.next_s / 5.0) == pytest.approx(round(s.next_s / 5.0))
    assert s.skipped_steps == pytest.approx(2e14, rel=1e-6)
    assert s.advance(float("nan")) == [] and s.advance(-1e300) == []


def test_stamps_far_from_the_receive_time_are_refused_and_named() -> None:
    p = Pipeline(SENSORS, calm, PipelineConfig())
    now = 1_767_225_600.0
    assert p.add_block("deck_1", now - 1.0, 50.0, np.zeros(25), ["z"], received_s=now) is not None
    assert p.add_block("deck_2", now + 30 * 86400, 50.0, np.zeros(25), ["z"], received_s=now) is None
    assert p.add_block("ghost", now - 1e9, 50.0, np.zeros(25), ["z"], received_s=now) is None
    assert not p.add_imu("deck_3", float("nan"), 9.8, received_s=now)
    out = p.step(now + 5)
    # the ghost is not a configured sensor: counted as such before its stamp is judged
    assert out.estimator_values["unknown_id_messages"] == 1
    assert out.estimator_values["stamp_rejected"] == 2
    assert out.estimator_values["stamp_rejected_ids"] == "deck_2,deck_3"
    assert "ghost" in out.estimator_values["unknown_sensor_ids"]
    assert "stamped outside -60..+5 s" in out.estimator_message


# -- 8. a replay in which everything is rejected ------------------------------------------------
def test_a_replay_that_rejects_every_message_exits_1_naming_why(tmp_path: Path) -> None:
    msgs = craft.block_stream(40, sensors=("deck_1", "deck_2"), rate_of=lambda k, j: 0.0)
    bag = tmp_path / "all_bad.mcap"
    bag.write_bytes(craft.mcap_file(craft.chunked(msgs, 20), craft.block_tables()))
    res = run(vivride_cmd("replay", str(bag), "--quiet"), timeout=60)
    assert res.returncode == 1, res.stderr
    assert "every one of the 80 input message(s) was rejected" in res.stderr
    assert "80 blocks at a wrong or implausible sampling rate" in res.stderr


# -- 4. the state file ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(craft.corrupt_states()))
def test_a_corrupt_state_file_is_moved_aside_and_salvaged(tmp_path: Path, name: str) -> None:
    text = craft.corrupt_states()[name]
    path = tmp_path / "state.json"
    path.write_bytes(text.encode("utf-8", "surrogateescape"))
    loaded = load_state(path, 300.0, 40.0, 80.0)
    assert loaded is not None and not loaded.valid and loaded.problem
    assert not path.exists() and loaded.moved_to is not None
    assert loaded.moved_to.name.startswith("state.json.corrupt-")
    assert loaded.moved_to.read_bytes() == text.encode("utf-8", "surrogateescape")
    level = None if loaded.hold is None else loaded.hold.current.level
    want = {"a string level": Level.CLOSURE, "NaN amplitude": Level.CLOSURE,
            "cut JSON": Level.CLOSURE}.get(name)  # a SPEED_LIMIT whose band is cut: closed
    assert level == want


def test_state_is_written_as_strict_json_and_read_back(tmp_path: Path) -> None:
    hold = AdvisoryHold(hold_s=300.0)
    hold.step(Decision(Level.CLOSURE, math.nan, math.nan, "VIV 0.3 Hz", frequency_hz=0.3,
                       amplitude_m=0.2, closure_amplitude_m=0.13), 100.0)
    path = tmp_path / "state.json"
    save_state(path, hold)

    def no_constants(c: str) -> None:
        raise ValueError(f"{c} is not JSON")

    json.loads(path.read_text(), parse_constant=no_constants)  # strict: no NaN
    back = load_state(path, 300.0, 40.0, 80.0)
    assert back.valid and back.hold.current == hold.current and back.hold.since_s == 100.0
    # a state written by the old node (NaN for the CLOSURE band) still restores
    path.write_text(json.dumps(hold.to_json()))
    assert load_state(path, 300.0, 40.0, 80.0).valid
    assert len(state_text(hold)) < MAX_STATE_BYTES


def test_a_failing_state_write_leaves_no_temporary_file(tmp_path: Path) -> None:
    """A full disk, for real: the write runs with RLIMIT_FSIZE below the file's size."""
    path = tmp_path / "state.json"
    path.write_text("old")
    code = f"""
import math, resource, signal, sys
from pathlib import Path
from vivride_ros.advisory import AdvisoryHold, Decision, Level
from vivride_ros.state_file import save_state
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (64, 64))
hold = AdvisoryHold(hold_s=300.0, current=Decision(Level.CLOSURE, math.nan, math.nan, "x" * 500))
try:
    save_state(Path({str(path)!r}), hold)
except OSError as exc:
    print("OSError", exc.errno)
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "OSError" in res.stdout, res.stderr
    assert sorted(os.listdir(tmp_path)) == ["state.json"] and path.read_text() == "old"


def test_the_state_file_keeps_its_owners_extra_keys_and_refuses_unknown_ones(tmp_path: Path) -> None:
    hold = AdvisoryHold(hold_s=300.0, current=Decision(Level.NORMAL, 40.0, 80.0, "quiet"))
    path = tmp_path / "state.json"
    save_state(path, hold, {"override": {"level": "CLOSURE", "t": math.nan}})
    back = load_state(path, 300.0, 40.0, 80.0, extra_keys=("override",))
    assert back.valid and back.extras == {"override": {"level": "CLOSURE", "t": None}}
    assert not load_state(path, 300.0, 40.0, 80.0).valid  # a key nobody owns: invalid
