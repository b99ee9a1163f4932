"""Offline replay of the scenario recordings: the advisory sequence follows the truth sidecars.

Oracles: the truth sidecars (true VIV amplitude over time, the closure amplitude 0.04/f of the
design code, and the paper's Table 6 amplitude for MSI = 1 % — see `vivride synth`), not our
comfort model; ANY segments (transitions, +-10 % around a threshold) are not checked.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import ROOT, SHARED_DATA, levels_against_truth, run, vivride_cmd
from vivride_ros.replay import NoAccelerometerData, replay
from vivride_ros.settings import load_node_yaml

BAGS = ROOT / "bags"
SCENARIOS = ["buffeting_traffic", "single_mode_lockin", "mode_switch", "sensor_faults", "imu_single_mode"]


def _truth(name: str) -> dict:
    return json.loads((BAGS / f"{name}.truth.json").read_text())


@pytest.fixture(scope="module")
def settings():
    return load_node_yaml()


@pytest.fixture(scope="module")
def replays(settings):
    return {name: replay(BAGS / f"{name}.mcap", settings) for name in SCENARIOS}


@pytest.mark.parametrize("name", SCENARIOS)
def test_advisory_follows_the_truth(name: str, replays) -> None:
    res, truth = replays[name], _truth(name)
    rows = levels_against_truth(res.outputs, truth)
    for t_rel, advisory, expected in rows:
        assert advisory.level.name == expected, (name, t_rel, advisory.reason)
    assert len(rows) >= 0.3 * len(res.outputs), f"{name}: too few steps outside ANY ({len(rows)})"


def test_no_viv_scenario_never_leaves_normal(replays) -> None:
    res = replays["buffeting_traffic"]
    assert [c.level for c in res.changes] == ["NORMAL"]
    assert not any(o.is_viv for o in res.outputs)


def test_lockin_goes_through_every_level_and_closes_at_the_closure_amplitude(replays) -> None:
    """The amplitude of now acts at the crossing: CLOSURE within 10 s of the true amplitude
    reaching 0.04/f (truth timeline; the old 90 s window reported it ~45 s late)."""
    res, truth = replays["single_mode_lockin"], _truth("single_mode_lockin")
    levels = [c.level for c in res.changes]
    collapsed = [lv for i, lv in enumerate(levels) if i == 0 or levels[i - 1] != lv]
    assert collapsed == ["NORMAL", "SPEED_LIMIT", "CLOSURE", "SPEED_LIMIT", "NORMAL"]
    t0 = truth["start_unix_s"]
    crossing = next(p["t_s"] for p in truth["viv"]["timeline"]
                    if p["frequency_hz"] and p["amplitude_m"] > 0.04 / p["frequency_hz"])
    closed = next(c.t - t0 for c in res.changes if c.level == "CLOSURE")
    assert crossing - 10.0 < closed <= crossing + 10.0, (closed, crossing)


def test_lockin_frequency_and_amplitude_match_the_truth(replays) -> None:
    res, truth = replays["single_mode_lockin"], _truth("single_mode_lockin")
    t0 = truth["start_unix_s"]
    timeline = truth["viv"]["timeline"]
    tt = np.array([p["t_s"] for p in timeline])
    aa = np.array([p["amplitude_m"] for p in timeline])
    errs = []
    for out in res.outputs:
        t = out.time_s - t0
        hold = (aa[(tt > t - 120) & (tt <= t)] if t > 120 else np.array([0.0]))
        if out.dominant_index < 0 or hold.size == 0 or hold.min() < 0.29:
            continue  # only where the true amplitude held at 0.3 m over the whole window
        tr = out.tracks[out.dominant_index]
        assert tr.state_name == "locked"
        assert tr.frequency_hz == pytest.approx(0.328, abs=0.002)
        errs.append(tr.amplitude_m / 0.3 - 1)
    assert len(errs) > 10
    assert max(abs(e) for e in errs) < 0.05  # antinode amplitude from 4 sensors within 5 %


def test_shape_check_raises_nothing_on_the_shipped_scenarios(replays) -> None:
    """No regression (issue 15): with the right bridge model every checked active track fits its
    mode with MAC > 0.95, and nothing about the shape or a sensor's configuration is flagged."""
    for name, res in replays.items():
        active = [t for o in res.outputs for t in o.tracks if t.state_name != "quiet"]
        checked = [t.shape_mac for t in active if math.isfinite(t.shape_mac)]
        if name in ("single_mode_lockin", "mode_switch", "sensor_faults"):
            assert len(checked) > 50, name
        assert all(m > 0.95 for m in checked), (name, min(checked))
        assert all(t.shape_ok for t in active), name
        for out in res.outputs:
            assert out.estimator_level != "ERROR" and "measured shape" not in out.estimator_message
            assert not any("inverted" in h.message or "scaled by" in h.message
                           for h in out.sensor_health), name


def test_mode_switch_is_tracked(replays) -> None:
    res = replays["mode_switch"]
    locked = [(o.time_s, o.tracks[o.dominant_index].frequency_hz) for o in res.outputs
              if o.dominant_index >= 0 and o.tracks[o.dominant_index].state_name == "locked"]
    freqs = np.array([f for _, f in locked])
    assert np.any(np.abs(freqs - 0.276) < 0.003) and np.any(np.abs(freqs - 0.381) < 0.003)
    first_381 = next(t for t, f in locked if abs(f - 0.381) < 0.003)
    assert all(abs(f - 0.276) < 0.003 for t, f in locked if t < first_381)


def test_sensor_faults_are_reported_and_the_advisory_holds(replays) -> None:
    res = replays["sensor_faults"]
    levels = {h.sensor_id: set() for h in res.outputs[-1].sensor_health}
    for out in res.outputs:
        for h in out.sensor_health:
            levels[h.sensor_id].add(h.level)
    assert "STALE" in levels["deck_3"] or "ERROR" in levels["deck_3"]  # drops out 300-480 s
    assert any(o.advisory is not None and o.advisory.level.name == "CLOSURE" for o in res.outputs)


def test_live_and_offline_share_the_pipeline_and_are_deterministic(settings) -> None:
    a = replay(BAGS / "sensor_faults.mcap", settings)
    b = replay(BAGS / "sensor_faults.mcap", settings)
    assert [c.to_json() for c in a.changes] == [c.to_json() for c in b.changes]


def test_truncated_recording_is_processed_up_to_the_cut(tmp_path: Path, settings, replays) -> None:
    data = (BAGS / "single_mode_lockin.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    res = replay(cut, settings)
    assert res.report.truncated and res.report.error
    full = replays["single_mode_lockin"]
    assert res.messages > 0.4 * full.messages
    # Everything before the cut gives the same advisories as the full recording.
    n = sum(1 for c in res.changes if c.t < res.end_s - 60.0)
    assert n >= 2
    assert [c.to_json() for c in res.changes[:n]] == [c.to_json() for c in full.changes[:n]]
    cli = run(vivride_cmd("replay", str(cut), "--json"), timeout=120)
    assert cli.returncode == 1 and "truncated" in cli.stderr.lower()
    assert "Traceback" not in cli.stderr
    assert len(cli.stdout.splitlines()) == len(res.changes)


@pytest.mark.parametrize("bag", sorted((SHARED_DATA / "rosbag2").glob("*.mcap")), ids=lambda p: p.name[:40])
def test_foreign_rosbag2_files_say_plainly_they_hold_no_accelerometer_data(bag: Path) -> None:
    with pytest.raises(NoAccelerometerData, match="no accelerometer channel"):
        replay(bag, load_node_yaml())
    cli = run(vivride_cmd("replay", str(bag)), timeout=120)
    assert cli.returncode == 2
    assert "no accelerometer channel" in cli.stderr and "Traceback" not in cli.stderr


def test_replay_json_and_out_mcap(tmp_path: Path, replays) -> None:
    out = tmp_path / "out.mcap"
    cli = run(vivride_cmd("replay", str(BAGS / "sensor_faults.mcap"), "--json", "--out", str(out)), timeout=180)
    assert cli.returncode == 0, cli.stderr
    lines = [json.loads(x) for x in cli.stdout.splitlines()]
    from datetime import datetime, timezone

    for line in lines:  # the ISO 8601 string a person reads beside the number (issue 23)
        assert line.pop("t_iso") == datetime.fromtimestamp(int(line["t"]), timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    assert lines == [c.to_json() for c in replays["sensor_faults"].changes]
    assert set(lines[0]) == {"t", "level", "min_speed_kmh", "max_speed_kmh", "frequency_hz", "amplitude_m", "reason"}
    # The output MCAP holds inputs and outputs; decode with an independent decoder (mcap_ros2).
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts: dict[str, int] = {}
    levels = []
    bridges: set[str] = set()
    statuses: set[str] = set()
    with open(out, "rb") as fh:
        for _schema, channel, _message, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/vivride/advisory":
                levels.append(msg.level_name)
            if channel.topic.startswith("/vivride/") and hasattr(msg, "bridge"):
                bridges.add(msg.bridge)
            if channel.topic == "/diagnostics":
                statuses.update(st.name for st in msg.status)
    assert counts["/vivride/acceleration"] == replays["sensor_faults"].messages
    assert counts["/vivride/viv_state"] == len(replays["sensor_faults"].outputs)
    assert counts["/diagnostics"] == sum(o.full_update for o in replays["sensor_faults"].outputs)
    assert "CLOSURE" in levels
    # With bridge_name empty (the default), the bridge file's own name, as the live node gives
    # it (tests/ros/test_node_e2e.py), in every message and /diagnostics status name.
    name = yaml.safe_load((ROOT / "config" / "bridge.yaml").read_text())["name"]
    assert bridges == {name}
    assert statuses and all(st.startswith(f"vivride/{name}/") for st in statuses), sorted(statuses)[:3]


def test_real_ambient_bridge_recording_stays_normal(tmp_path: Path, shared_data: Path) -> None:
    """Bergsøysund (real wind/wave/traffic, no VIV, a dead sensor pair) as an MCAP: NORMAL only."""
    from vivride_ros.scenarios.synth import load_bergsoysund
    from vivride_ros.scenarios.writer import write_scenario

    res = load_bergsoysund(shared_data / "bergsoysund_2014-11-16_ambient_10hz.npz")
    bag = tmp_path / "bergsoysund.mcap"
    write_scenario(res, bag, block_s=1.0)
    sensors = tmp_path / "sensors.yaml"
    sensors.write_text("sensors:\n" + "".join(
        f"  - {{id: '{s}', x_m: {x:.2f}, axes: [z]}}\n" for s, x in zip(res.sensor_ids, res.x_m)))
    settings = load_node_yaml(None, {"sensors_file": str(sensors)})
    out = replay(bag, settings)
    assert out.changes and {c.level for c in out.changes} == {"NORMAL"}
    assert not any(o.is_viv for o in out.outputs)
    # no shape check or configuration fault is raised on real ambient motion (issue 15)
    assert not any("measured shape" in o.estimator_message or any(
        "inverted" in h.message or "scaled by" in h.message for h in o.sensor_health)
        for o in out.outputs)
    dead = {h.sensor_id: h.level for h in out.outputs[-1].sensor_health}
    assert dead["6S"] != "OK" and dead["6N"] != "OK"  # the dead pair is reported, not silent
    # ... and out of the evidence, but the other eight observe every mode (issue 20): never
    # blind once the first window is full, so nothing holds a restriction there
    evidence = {h.sensor_id: h.values["evidence"] for h in out.outputs[-1].sensor_health}
    assert evidence["6S"] == evidence["6N"] == "stale"
    assert not any(o.blind for o in out.outputs if o.evidence)


def test_unknown_schema_channel_is_reported_and_the_rest_processed(tmp_path: Path) -> None:
    """A recording with a channel of an unknown encoding: named on stderr, the accelerometer data used."""
    from mcap.writer import Writer

    from vivride_ros.bag.mcap_io import read_messages

    bag = tmp_path / "mixed.mcap"
    src = list(read_messages(BAGS / "sensor_faults.mcap"))
    with open(bag, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="test")
        from vivride_ros.bag.mcap_io import schema_text

        sid = w.register_schema("vivride_msgs/msg/AccelerationBlock", "ros2msg",
                                schema_text("vivride_msgs/msg/AccelerationBlock").encode())
        cid = w.register_channel("/vivride/acceleration", "cdr", sid)
        pid = w.register_schema("acme.Weather", "protobuf", b"\x00\x01")
        pch = w.register_channel("/weather", "protobuf", pid)
        for i, m in enumerate(src):
            w.add_message(cid, m.log_time_ns, m.data, m.publish_time_ns)
            if i % 100 == 0:
                w.add_message(pch, m.log_time_ns, b"\x08\x01", m.log_time_ns)
        w.finish()
    cli = run(vivride_cmd("replay", str(bag), "--json"), timeout=120)
    assert cli.returncode == 0, cli.stderr
    assert "/weather" in cli.stderr and "skipped" in cli.stderr
    levels = [json.loads(x)["level"] for x in cli.stdout.splitlines()]
    assert "CLOSURE" in levels


def test_chunks_as_arrays_replay_as_message_by_message(tmp_path: Path, settings, replays) -> None:
    """Replay reads uniform chunks as arrays (``read_batches``); a callback per message reads
    them one by one: both must give the same outputs, bit for bit, with the same counters. Also
    for an Imu recording whose chunks are partly not uniform (messages of another sensor, of
    another length; messages without a CDR header) so that rows and single messages meet in
    one batch of pending messages."""
    import sys

    sys.path.insert(0, str(ROOT / "tests" / "hostile"))
    import craft

    from vivride_ros.bag.cdr_fast import decode_imu

    seen = [0]

    def edit(m):  # noqa: ANN001, ANN202
        seen[0] += 1
        if seen[0] in (5000, 5001, 5003):  # another sensor's message, of another length
            f = decode_imu(m.data)
            return [(m.log_time_ns, craft.imu_cdr("no_such_sensor", f.stamp_ns, f.az))]
        if seen[0] in (5002, 20000):
            return [(m.log_time_ns, b"\x00\x05" + m.data[2:])]  # no CDR encoding: not decodable
        return [(m.log_time_ns, m.data)]

    mixed = craft.rewrite(BAGS / "imu_single_mode.mcap", tmp_path / "mixed.mcap", edit)
    from vivride_ros.bag.storage import MessageBatch, read_batches

    kinds = [type(m) is MessageBatch for m in read_batches(mixed)]
    assert sum(kinds) >= 2 and not all(kinds)  # chunks as arrays, and messages one by one
    cases = [(BAGS / "single_mode_lockin.mcap", replays["single_mode_lockin"]), (mixed, None)]
    for bag, batched in cases:
        batched = batched or replay(bag, settings)
        one_by_one = replay(bag, settings, on_message=lambda m: None)
        assert repr(batched.outputs) == repr(one_by_one.outputs), bag
        assert batched.changes == one_by_one.changes and batched.messages == one_by_one.messages
        assert (batched.start_s, batched.end_s, batched.rejected, batched.decode_errors) == (
            one_by_one.start_s, one_by_one.end_s, one_by_one.rejected, one_by_one.decode_errors)
    assert one_by_one.decode_errors > 0 and one_by_one.outputs[-1].estimator_values[
        "unmatched_messages"] > 0


def test_mapping_summary_counts_every_sample_of_the_shipped_bags(replays) -> None:
    """Oracle: the truth sidecars' ``n_samples`` per sensor, less sensor_faults' 180 s dropout
    of deck_3 at its rate; no fault is named on a correct mapping."""
    for name, res in replays.items():
        t = _truth(name)
        want = {s["id"]: t["n_samples"] for s in t["sensors"]}
        for f in t["faults"]:
            if f["type"] == "Dropout":
                want[f["sensor_id"]] -= round((f["t_end_s"] - f["t_start_s"]) * t["fs_hz"])
        assert dict(res.mapping.counts.samples) == want, name
        assert not res.mapping.faults, (name, res.mapping.faults)


def test_replay_names_mapping_faults_on_stderr_and_strict_exits_1(tmp_path: Path, capsys, replays) -> None:
    """Regression: a wrong frame_id and a topic typo gave exit 0 and nothing on stdout or
    stderr. imu_single_mode has one Imu message per sample (truth: 8400 per sensor) on
    /vivride/imu with frame_id = sensor id."""
    from vivride_ros.cli import main

    sensors = tmp_path / "sensors.yaml"
    sensors.write_text("sensors:\n"
                       "  - {id: deck_1, x_m: 330.0, axes: [z]}\n"
                       "  - {id: deck_2, x_m: 825.0, axes: [z], frame_id: deck_2_link}\n"
                       "  - {id: deck_3, x_m: 1155.0, axes: [z], topic: /vivride/imu_3}\n"
                       "  - {id: deck_4, x_m: 1361.25, axes: [z]}\n")
    bag = str(BAGS / "imu_single_mode.mcap")
    n = _truth("imu_single_mode")["n_samples"]
    assert main(["replay", bag, "--sensors", str(sensors), "--json", "--strict"]) == 1
    out, err = capsys.readouterr()
    assert [json.loads(x)["level"] for x in out.splitlines()]  # stdout stays JSON lines
    assert f"samples used per sensor: deck_1 {n}, deck_2 0, deck_3 0, deck_4 {n}" in err
    for text in (f"{n} message(s) on '/vivride/imu' with frame_id 'deck_2' matched no sensor",
                 f"{n} message(s) on '/vivride/imu' with frame_id 'deck_3' matched no sensor",
                 "sensor 'deck_2' got no data", "`frame_id`", "'deck_2_link'",
                 "sensor 'deck_3' got no data: messages with its frame_id 'deck_3' are on "
                 "'/vivride/imu'", "`topic`", "--strict"):
        assert text in err, (text, err)
    assert main(["replay", bag, "--sensors", str(sensors), "--quiet"]) == 0  # loud, not fatal
    _out, err = capsys.readouterr()
    assert "sensor 'deck_2' got no data" in err and "Traceback" not in err
    right = replays["imu_single_mode"].mapping  # the right mapping: --quiet prints nothing
    assert right.lines(quiet=True) == [] and len(right.lines()) == 1
