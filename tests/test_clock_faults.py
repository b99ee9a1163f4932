"""Sensor clocks off the logging clock, and a recording received twice (issue 20, items 4 and
5), through `vivride replay`'s path (the node's pipeline).

Recordings from `vivride synth`'s scenario loader with the ``clock_offset`` fault: a lock-in of
the 0.328 Hz mode growing to 0.2 m (1.6x its closure amplitude 0.04/f = 0.122 m), the sensors'
stamps shifted against the log times (the receive times), on the shipped layout and on another.
Oracles: the truth sidecars (the true amplitude and frequency over time, the closure amplitude
0.04/f at the true frequency: :mod:`vivride_ros.scenarios.truth`), the offsets the recordings
were made with, and a fresh replay of the same recording for the second pass of a doubled one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vivride_ros.bag.mcap_io import ARRIVAL_ORDER_KEY, BagWriter, list_channels, read_messages
from vivride_ros.replay import ReplayResult, replay
from vivride_ros.scenarios.library import scenario_from_mapping
from vivride_ros.scenarios.truth import first_crossing_s, timeline
from vivride_ros.scenarios.writer import write_scenario, write_sensors_file
from vivride_ros.settings import load_node_yaml

T0 = 1_767_225_600.0  # the recordings' first sample (write_scenario's default)
SHIPPED = ("deck_1", "deck_2", "deck_3", "deck_4")
#: a layout of three sensors of its own (0.328 Hz shape -0.62, -0.95, -0.87 there)
OTHER = [{"id": "a", "x_m": 250.0, "axes": ["z"]}, {"id": "b", "x_m": 700.0, "axes": ["z"]},
         {"id": "c", "x_m": 1100.0, "axes": ["z"]}]


def _offset(sensor: str, offset_s: float = 6.0, t_start_s: float = 0.0) -> dict[str, Any]:
    return {"type": "clock_offset", "sensor_id": sensor, "offset_s": offset_s,
            "t_start_s": t_start_s}


CASES = {
    "all ahead": dict(faults=[_offset(s) for s in SHIPPED]),
    "one ahead, other layout, Imu": dict(faults=[_offset("b")], sensors=OTHER,
                                         message_type="Imu", include_gravity=True),
    "all ahead from mid-run": dict(faults=[_offset(s, t_start_s=70.0) for s in SHIPPED]),
}


def _scenario(name: str, faults: list[dict[str, Any]], **extra: Any):  # noqa: ANN202
    # 450 s: after the decay (250 s) comfort over a crossing remembers the motion for the
    # longest crossing (148.5 s), then hold_s: the run ends NORMAL, as a re-play starts
    return scenario_from_mapping({
        "name": name, "duration_s": 450, "fs_hz": 10, "seed": 11,
        "viv": [{"frequency_hz": 0.328,
                 "amplitude_breakpoints": [[60, 0.0], [160, 0.2], [200, 0.2], [250, 0.0]]}],
        "faults": faults, **extra})


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Any, ReplayResult, Any]]:
    d = tmp_path_factory.mktemp("clocks")
    out = {}
    for k, (name, spec) in enumerate(CASES.items()):
        sc = _scenario(f"clock_{k}", **spec)
        bag = d / f"clock_{k}.mcap"
        write_scenario(sc, bag, start_unix_s=T0)
        settings = load_node_yaml(None, {"hold_s": 30.0, "sensors_file": str(
            write_sensors_file(sc, d / f"sensors_{k}.yaml"))})
        out[name] = (sc, replay(bag, settings), (bag, settings))
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_a_sensor_clock_off_the_logging_clock_still_closes_in_time(runs, case: str) -> None:
    sc, res, _ = runs[case]
    t, f, a = timeline(sc.truth)
    limit = 0.04 / float(np.nanmax(f))
    crossing = first_crossing_s(t, a, limit)
    closed = next(c.t - T0 for c in res.changes if c.level == "CLOSURE")
    assert closed - crossing <= 30.0, (closed, crossing)
    # and not before the deck moved enough to require it (10 % of margin for the estimate)
    assert np.interp(closed, t, a) >= 0.9 * limit, (closed, crossing)
    # never NORMAL, and never silent after the first 30 s, while the deck is over 0.04/f
    over = [o for o in res.outputs if np.interp(o.time_s - T0, t, a) > limit]
    assert over and all(o.advisory is not None and o.advisory.level.name != "NORMAL"
                        for o in over if o.time_s - T0 > 30.0)
    # the offset is reported on each shifted sensor's /diagnostics status (WARN), the others OK
    shifted = {f["sensor_id"] for f in sc.truth["faults"] if f["type"] == "ClockOffset"}
    for h in res.outputs[-1].sensor_health:
        if h.sensor_id in shifted:
            assert h.values["clock_offset_s"] == "6.000" and h.values["clock_correction_s"] == "6.000"
            assert h.level == "WARN" and "6.000 s ahead of the receive clock" in h.message
        else:
            assert h.values["clock_correction_s"] == "0.000" and "clock" not in h.message


def test_a_sensor_with_a_clock_of_its_own_is_aligned_with_the_others(runs) -> None:
    """Its phase against the others, which the mode-shape fit uses, is the deck's: the 0.328 Hz
    shape is of one sign at a, b, c (truth), so the phases agree within the correction's error
    (|2 pi f dt| for dt of a millisecond) and the shape check passes."""
    sc, res, _ = runs["one ahead, other layout, Imu"]
    shape = sc.truth["viv"]["components"][0]["shape_at_sensors"]
    assert all(s < 0 for s in shape)
    plateau = min((o for o in res.outputs if o.full_update), key=lambda o: abs(o.time_s - T0 - 195))
    track = max(plateau.tracks, key=lambda tr: tr.amplitude_m)  # (the lock-in at 0.2 m)
    assert abs(track.frequency_hz - 0.328) < 0.005 and track.shape_ok
    phases = np.angle(np.exp(1j * np.asarray(track.sensor_phase_rad)))
    assert np.abs(phases).max() < 0.1, track.sensor_phase_rad


def test_message_by_message_as_the_node_takes_them_gives_the_same_outputs(runs) -> None:
    _sc, res, (bag, settings) = runs["one ahead, other layout, Imu"]
    one_by_one = replay(bag, settings, on_message=lambda m: None)  # the node's path
    assert repr(one_by_one.outputs) == repr(res.outputs)


def _received_twice(src: Path, dst: Path) -> Path:
    """``src`` written twice over, in arrival order with its log times as receive times (the
    node's input log after a re-play with --clock: the receive clock goes back)."""
    with BagWriter(dst) as w:
        for c in list_channels(src):
            w.add_topic(c.topic, c.type_name, c.qos or None, {ARRIVAL_ORDER_KEY: "arrival"})
        for _pass in range(2):
            for m in read_messages(src):
                w.write(m.topic, m.data, m.log_time_ns)
    return dst


def test_a_recording_received_twice_gives_a_fresh_run_twice(runs, tmp_path: Path) -> None:
    """The second pass (its clocks 6 s ahead found again) gives the advisory sequence of a fresh
    run, time for time: the estimation restarts where the receive clock goes back; meanwhile
    the advisory in force (the NORMAL the first pass ended with) is held with no fresh decision
    (stale), and the estimator is an ERROR naming the jump until it has a full window."""
    _sc, fresh, (bag, settings) = runs["all ahead"]
    assert [c.level for c in fresh.changes][::len(fresh.changes) - 1] == ["NORMAL", "NORMAL"]
    both = replay(_received_twice(bag, tmp_path / "twice.mcap"), settings)
    n = len(fresh.changes)
    assert both.changes[:n] == fresh.changes  # the first pass is the recording's own run
    # a fresh run begins with a NORMAL, which the restarted one holds already
    assert both.changes[n:] == fresh.changes[1:]
    restart = next(i for i, o in enumerate(both.outputs) if o.estimator_level == "ERROR")
    assert both.outputs[restart].time_s < fresh.outputs[1].time_s  # at the start of the pass
    after = [o for o in both.outputs[restart:] if o.full_update]
    warm = after[:next(i for i, o in enumerate(after) if o.evidence)]
    assert len(warm) >= 10
    for o in warm:
        assert o.estimator_level == "ERROR" and "receive clock went back" in o.estimator_message
        assert o.decision is None and o.advisory.level.name == "NORMAL"  # held, stale
    assert after[len(warm)].estimator_level != "ERROR"  # a full window: the restart confirmed
    values = both.outputs[-1].estimator_values
    assert values["clock_jumps"] == 1 and "s back, from" in values["last_clock_jump"]
