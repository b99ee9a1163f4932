"""The wind branch through the one pipeline (issue 25), on `vivride synth` recordings with wind.

Oracles: the truth sidecars (the mean wind the recording was made of, the lock-in band and the
times the wind is in it); the same recordings replayed without anemometers (the classifier as
before) for what the wind must not change (the advisory, which follows the measured motion
alone) and what it may change (when the motion is called VIV). Recordings are short and at low
rates (5 Hz deck, 2 Hz anemometers) and shared by the module.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import ROOT

LOCKIN = dict(quiet_s=60.0, ramp_s=720.0, end_s=120.0, speed_start_mps=6.6, speed_end_mps=9.4,
              peak_amplitude_m=0.02, grow_s=60.0, decay_s=60.0, fs_hz=5.0, wind_fs_hz=2.0,
              extra={"traffic": None})


def _replay(bag: Path, sensors: Path | None, lockin: Path | None = None,
            by_message: bool = False) -> Any:
    from vivride_ros.replay import replay
    from vivride_ros.settings import load_node_yaml

    over: dict[str, Any] = {}
    if sensors is not None:
        over["sensors_file"] = str(sensors)
    if lockin is not None:
        over["lockin_file"] = str(lockin)
    # by_message: every message one by one through a callback (the path that reads no batches
    # and sets nothing aside)
    return replay(bag, load_node_yaml(None, over),
                  on_message=(lambda m: None) if by_message else None)


@pytest.fixture(scope="module")
def lockin_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    from vivride_ros.scenarios.library import make_scenario
    from vivride_ros.scenarios.writer import write_scenario, write_sensors_file

    d = tmp_path_factory.mktemp("wind_lockin")
    res = make_scenario("wind_lockin", **LOCKIN)
    bag = d / "wind_lockin.mcap"
    write_scenario(res, bag, block_s=1.0)
    sensors = write_sensors_file(res, d / "sensors.yaml")
    return {"truth": json.loads(bag.with_suffix(".truth.json").read_text()),
            "sensors": sensors.read_text(), "bag": bag,
            "plain": _replay(bag, None),
            "wind": _replay(bag, sensors),
            "by_message": _replay(bag, sensors, by_message=True),
            "watch": _replay(bag, sensors, ROOT / "config" / "lockin.yaml")}


def _truth_wind(truth: dict[str, Any], t_rel: float, window_s: float = 90.0) -> tuple[float, float]:
    """The true mean wind speed and direction over the window ending ``t_rel`` s after the start."""
    tl = truth["wind"]["timeline"]
    t = np.array([p["t_s"] for p in tl])
    sel = (t > t_rel - window_s) & (t <= t_rel)
    return (float(np.mean([tl[i]["speed_mps"] for i in np.flatnonzero(sel)])),
            float(tl[int(np.flatnonzero(sel)[-1])]["direction_deg"]))


def _changes(res: Any) -> list[tuple[float, str, float, float]]:
    return [(c.t, c.level, c.min_speed_kmh, c.max_speed_kmh) for c in res.changes]


def _first_viv(res: Any, t0_s: float) -> float:
    """When the recording's motion was first called VIV, s from ``t0_s`` (inf: never)."""
    return next((o.time_s for o in res.outputs if o.is_viv), math.inf) - t0_s


def test_truth_and_sensors_file_hold_the_wind(lockin_runs: dict[str, Any]) -> None:
    w = lockin_runs["truth"]["wind"]
    assert [a["id"] for a in w["anemometers"]] == ["anemo_mid", "anemo_east"]
    assert {a["type"] for a in w["anemometers"]} == {"geometry_msgs/msg/Vector3Stamped",
                                                     "geometry_msgs/msg/TwistStamped"}
    lock = w["lockin"]
    assert lock["lockin_speed_mps"] == pytest.approx(0.328 * 3.6 / 0.15)  # U_c = f D / St
    assert lock["band_mps"][0] < lock["lockin_speed_mps"] < lock["band_mps"][1]
    assert len(lock["in_band_s"]) == 1
    assert "anemometers:" in lockin_runs["sensors"] and "azimuth_deg: 30.0" in lockin_runs["sensors"]


def test_deck_wind_follows_the_truth(lockin_runs: dict[str, Any]) -> None:
    res, truth = lockin_runs["wind"], lockin_runs["truth"]
    full = [o for o in res.outputs if o.full_update and o.time_s - res.start_s > 120.0]
    assert full and all(o.wind is not None and o.wind.deck.valid for o in full)
    for o in full:
        u, d = _truth_wind(truth, o.time_s - res.start_s)
        assert o.wind.deck.speed_mps == pytest.approx(u, abs=0.5)
        assert (o.wind.deck.direction_deg - d + 180) % 360 - 180 == pytest.approx(0.0, abs=5.0)
        # from 278 deg, square across the deck (axis 8 deg)
        assert o.wind.deck.incidence_deg == pytest.approx(0.0, abs=5.0)
        assert 0.02 < o.wind.deck.turbulence_intensity < 0.1  # I_u 0.05 (and the ramp's trend)
        assert all(a.level == "OK" for a in o.wind.anemometers)
        assert o.wind.watches == () and o.wind.prior is None  # no lockin_file, low turbulence


def test_anemometers_set_aside_by_the_reader_give_what_each_message_gives(
        lockin_runs: dict[str, Any]) -> None:
    # the replay's reader sets the anemometers' messages aside (no object per message) and the
    # wind branch takes them in runs before each step; message by message, as the node takes
    # them, the wind and everything else are the same
    a, b = lockin_runs["wind"], lockin_runs["by_message"]
    assert (a.messages, a.start_s, a.end_s) == (b.messages, b.start_s, b.end_s)
    assert a.messages == sum(1 for _ in _all_messages(lockin_runs))
    assert len(a.outputs) == len(b.outputs)
    for x, y in zip(a.outputs, b.outputs):
        assert (x.time_s, x.full_update, x.is_viv) == (y.time_s, y.full_update, y.is_viv)
        if x.wind is None:
            assert y.wind is None
            continue
        assert x.wind.deck == y.wind.deck and x.wind.deck_10min == y.wind.deck_10min
        assert [(r.level, r.values, r.window, r.ten_minute) for r in x.wind.anemometers] == \
            [(r.level, r.values, r.window, r.ten_minute) for r in y.wind.anemometers]
    assert sum(int(r.values["samples"]) for r in a.outputs[-1].wind.anemometers) > 2500


def _all_messages(runs: dict[str, Any]) -> Any:
    from vivride_ros.bag.storage import read_messages

    return read_messages(runs["bag"], topics=runs["wind"].input_topics + runs["wind"].wind_topics)


def test_watch_holds_while_the_wind_is_in_the_window(lockin_runs: dict[str, Any]) -> None:
    res, truth = lockin_runs["watch"], lockin_runs["truth"]
    lo, hi = truth["wind"]["lockin"]["band_mps"]  # config/lockin.yaml: the same band
    seen = 0
    for o in (o for o in res.outputs if o.full_update):
        u, _ = _truth_wind(truth, o.time_s - res.start_s)
        watched = [w.window.mode for w in o.wind.watches if not w.held]
        if lo + 0.3 < u < hi - 0.3:
            assert watched == ["V8"], (o.time_s - res.start_s, u)
            seen += 1
        elif not lo - 0.3 < u < hi + 0.3:
            assert watched == [], (o.time_s - res.start_s, u)
    assert seen > 20
    w = next(o.wind.watches[0] for o in res.outputs if o.wind and o.wind.watches)
    assert w.text.startswith("V8 lock-in wind: ") and w.text.endswith("from 278\N{DEGREE SIGN}")


def test_watch_declares_sooner_and_never_changes_the_advisory(lockin_runs: dict[str, Any]) -> None:
    plain, wind, watch = lockin_runs["plain"], lockin_runs["wind"], lockin_runs["watch"]
    # anemometers without a window and at low turbulence: the classifier is the one without
    assert _changes(wind) == _changes(plain)
    assert [(o.time_s, o.is_viv, [t.state for t in o.tracks]) for o in wind.outputs] == \
        [(o.time_s, o.is_viv, [t.state for t in o.tracks]) for o in plain.outputs]
    # a lock-in of 0.02 m (3x the gate: the slow path) under the watch is declared within the
    # band (the wind enters it at in_band_s[0]), sooner than without; the advisory is the same
    enter, leave = lockin_runs["truth"]["wind"]["lockin"]["in_band_s"][0]
    t0 = lockin_runs["truth"]["start_unix_s"]
    assert enter < _first_viv(watch, t0) < leave
    assert _first_viv(watch, t0) < _first_viv(plain, t0) - 60.0
    assert _changes(watch) == _changes(plain)
    levels = lambda r: [(o.time_s, None if o.advisory is None else int(o.advisory.level))  # noqa: E731
                        for o in r.outputs]
    assert levels(watch) == levels(plain)


@pytest.fixture(scope="module")
def storm_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A storm with a lock-in growing through the closure amplitude in it."""
    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    from vivride_ros.scenarios.library import make_scenario
    from vivride_ros.scenarios.synth import VivComponent, default_bridge_modes, inject_viv
    from vivride_ros.scenarios.writer import write_scenario, write_sensors_file

    d = tmp_path_factory.mktemp("wind_storm")
    storm = make_scenario("wind_storm", duration_s=720.0, fs_hz=5.0, wind_fs_hz=2.0,
                          extra={"traffic": None})
    mode = default_bridge_modes()[8]  # V9, 0.381 Hz: closure amplitude 0.105 m
    res = inject_viv(storm, [VivComponent(mode, [(300.0, 0.0), (600.0, 0.2)], [(0.0, 0.381)],
                                          envelope="linear")])
    bag = d / "storm.mcap"
    write_scenario(res, bag, block_s=1.0)
    sensors = write_sensors_file(res, d / "sensors.yaml")
    return {"plain": _replay(bag, None), "wind": _replay(bag, sensors),
            "t0": json.loads(bag.with_suffix(".truth.json").read_text())["start_unix_s"]}


def test_storm_never_delays_a_restriction(storm_runs: dict[str, Any]) -> None:
    # the node has no storm prior (WindParams.storm_persistence_scale 1: at 2 it delayed the
    # classification, and since issue 21 the comfort SPEED_LIMIT of classified motion with it):
    # in the storm the wind changes nothing but the information
    plain, wind = storm_runs["plain"], storm_runs["wind"]
    reports = [o.wind for o in wind.outputs if o.full_update and o.wind and o.wind.deck.valid]
    assert reports and all(r.persistence_scale == 1.0 and r.prior is None for r in reports)
    assert 0.1 < float(np.median([r.deck.turbulence_intensity for r in reports])) < 0.3  # I_u 0.2
    # the true amplitude 0.2 (t - 300) / 300 crosses the closure amplitude 0.04/0.381 at 457 s
    by_t = {o.time_s: o for o in plain.outputs}
    for o in wind.outputs:
        p = by_t.get(o.time_s)
        if p is not None and p.advisory is not None:
            assert o.advisory is not None and int(o.advisory.level) >= int(p.advisory.level)
    t0 = storm_runs["t0"]
    closure = lambda r: next(c.t for c in r.changes if c.level == "CLOSURE") - t0  # noqa: E731
    assert closure(wind) == closure(plain) < 0.04 / 0.381 / 0.2 * 300 + 300 + 30
    assert _changes(wind) == _changes(plain) and _first_viv(wind, t0) == _first_viv(plain, t0)
