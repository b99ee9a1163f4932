"""A real sensor stack end to end over DDS, in separate processes on loopback.

A publisher with 3 sensor_msgs/Imu topics and 1 geometry_msgs/AccelStamped topic at 50 Hz,
best effort as IMU drivers offer them (frame_ids unlike the sensor ids; `vivride play` of a
recording written by the independent rosbags library, with /clock) -> the node with the topic
mapping (use_sim_time, its input log on) -> `vivride watch`. Oracle: `vivride replay` of the
node's input log (what it received) must give the advisory sequence the node published (as
`vivride record` took it), and `watch` must have seen it. The same
publisher is also recorded by `vivride record` (with the node's advisory), and the replay of that
recording must show the stream's physics (closure within the lag goal, then a speed limit, then
NORMAL).

The recording is a second pass of the publisher: a recorder taking 1600 messages/s beside the
node on these 2 shared cores starves the node's depth-limited best-effort queues (the issue's
"the reliable recorder got every message"). For the same reason the estimator tolerates short
gaps and half-filled windows here (gap_limit_s 8, min_fill 0.5), besides its short windows (20 s,
1 s updates) that make 95 s of data, played at 4x, take about 24 s. The node's load is what it
was at 100 Hz and 2x: 800 messages/s (its per-message work: decoding, gravity and clock checks);
the estimation itself is a small part (the offline replay of the 95 s takes about 1 s).
50 Hz is 150 samples per period of the 0.328 Hz mode and 25x its band's top.

Also: `vivride play` of a `replay --out` file delivers its advisories to `watch`, and the
operator override round trip through `vivride override`.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from _sensor_stack import FAST_NODE_YAML, SENSORS_YAML, STACK, write_stack
from conftest import interrupt, run, vivride_cmd
from vivride_ros.bag import storage as st
from vivride_ros.bag.qos import parse_profiles
from vivride_ros.replay import replay
from vivride_ros.settings import load_node_yaml

FAST = FAST_NODE_YAML + "    stamp_past_tolerance_s: 3600.0\n"
# The data are stamped from a few minutes ago: the second pass is recorded with log times of
# now (receive times), and offline replay refuses stamps further than stamp_past_tolerance_s
# behind their log time (hostile input, issue 13). 95 s of data played at 16x arrive up to
# about 95 s after their stamps' start, so the tolerance is an hour here.
T0 = float(int(time.time()) - 300)


#: Messages the publisher sends: 4 topics x 50 Hz x 95 s.
SENT = 19_000
#: Fewest of them a recorder pass may keep (best effort: only a gross loss fails): 99.5 %, the
#: fraction the 100 Hz stack's floor (39 800 of 40 000) allowed.
RECORD_FLOOR = 18_905


def _collapse(levels: list[str]) -> list[str]:
    return [lv for i, lv in enumerate(levels) if i == 0 or levels[i - 1] != lv]


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(vivride_cmd(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _stop(p: subprocess.Popen[str], timeout: float = 30) -> tuple[str, str]:
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        return p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.communicate(timeout=10)


def _stderr_lines(p: subprocess.Popen[str]) -> tuple[list[str], threading.Thread]:
    """``p``'s stderr lines as they come, read on a thread (and the thread)."""
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(p.stderr), daemon=True)  # type: ignore[arg-type]
    reader.start()
    return lines, reader


def _stop_read(p: subprocess.Popen[str], lines: list[str], reader: threading.Thread,
               timeout: float = 30) -> tuple[str, str]:
    """:func:`_stop` for a process whose stderr a thread reads (:func:`_stderr_lines`)."""
    interrupt(p, timeout)
    out = p.stdout.read() if p.stdout else ""
    reader.join(timeout=10)
    return out, "".join(lines)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from vivride_ros.scenarios.library import scenario_from_mapping

    d = tmp_path_factory.mktemp("e2e_stack")
    # 0.328 Hz VIV: 0.2 m (beyond the closure amplitude 0.122 m), then 0.105 m for half a
    # minute (a speed limit), then quiet; 95 s at 50 Hz. The course depends on where T0 falls
    # in the estimator's schedule: offline, over the 12 phases of T0 that it repeats, CLOSURE
    # comes 27-29 s into the data (the goal: by 32.4 s) and the last NORMAL 84-85 s (the
    # 100 Hz stack of 100 s: 27-29 s too). (An earlier ramp, at 16-20 s, closed at 23-29 s: 1
    # phase in 12 missed the goal.)
    res = scenario_from_mapping({
        "name": "stack_e2e", "duration_s": 95, "fs_hz": 50, "seed": 3,
        "message_type": "sensor_msgs/msg/Imu",
        "viv": [{"frequency_hz": 0.328, "amplitude_breakpoints": [
            [20, 0.0], [24, 0.2], [36, 0.2], [39, 0.105], [72, 0.105], [76, 0.0]]}]})
    sent = write_stack(d / "stack", res.t_s + T0, res.accel_ms2 + 9.80665, "mcap", reliable=False)
    assert sent == SENT, sent
    (d / "sensors.yaml").write_text(SENSORS_YAML)
    (d / "fast.yaml").write_text(FAST)
    return {"dir": d, "bag": d / "stack", "sensors": d / "sensors.yaml", "params": d / "fast.yaml"}


@pytest.fixture(scope="module")
def live(files: dict[str, Path]) -> dict:
    d = files["dir"]
    node = _start("node", "--ros-args", "--params-file", str(files["params"]),
                  "-p", f"sensors_file:={files['sensors']}", "-p", "use_sim_time:=true",
                  "-p", f"input_record_file:={d / 'node_input.mcap'}")
    watch = _start("watch", "--json", "--duration", "180")
    adv_rec = _start("record", str(d / "advisory.mcap"), "--topics", "/vivride/advisory")
    adv_lines, adv_reader = _stderr_lines(adv_rec)
    try:
        # Until the advisory recorder subscribed (it says so when the node's advisory topic
        # appears: the node is up), not a fixed 2 s: on a loaded machine (load 11) a node not yet
        # up after 2 s was still not subscribed when play's 10 s wait ended.
        deadline = time.monotonic() + 60
        while (time.monotonic() < deadline and adv_rec.poll() is None
               and not any("recording /vivride/advisory " in ln for ln in adv_lines)):
            time.sleep(0.1)
        time.sleep(0.5)  # the watch started beside it
        # 4x of 50 Hz: 800 messages/s, so that the node keeps up on 2 shared cores with its
        # per-message checks (gravity, clocks); at 1600/s (100 Hz at 4x) it ran at its limit
        # and one clean-clone run in two gave a live course the replay of its input log did
        # not reproduce
        play = run(vivride_cmd("play", str(files["bag"]), "--clock", "20", "--rate", "4", "--quiet"),
                   timeout=150)
        time.sleep(1.0)
    finally:
        a_out, a_err = _stop_read(adv_rec, adv_lines, adv_reader)
        w_out, w_err = _stop(watch)
        n_out, n_err = _stop(node)
    # The same publisher again, recorded (the node is gone: its input ended with the first pass).
    # Best effort on loopback can lose a burst while the recorder is descheduled (a clean-clone
    # run once recorded 39 439 of 40 000 messages of the 100 Hz stack; the same tree recorded all
    # of them in the next four runs): a pass that lost more than RECORD_FLOOR is recorded once
    # more, in a new file, and the test judges the last pass (both counts in its message).
    # 16x of 50 Hz: 3200 messages/s, the rate of the 100 Hz stack's 8x.
    passes: list[str] = []
    for attempt in range(2):
        recording = d / ("rec.mcap" if attempt == 0 else f"rec{attempt}.mcap")
        rec = _start("record", str(recording), "--topics", *[t for _s, t, *_ in STACK])
        try:
            again = run(vivride_cmd("play", str(files["bag"]), "--rate", "16", "--quiet"),
                        timeout=150)
            time.sleep(1.0)
        finally:
            r_out, r_err = _stop(rec)
        passes.append(r_out)
        m = re.search(r"recorded (\d+) messages", r_out)
        if m is None or int(m.group(1)) >= RECORD_FLOOR or again.returncode != 0:
            break
    return {"play": play, "again": again, "rec": (rec.returncode, r_out, r_err), "passes": passes,
            "adv_rec": (adv_rec.returncode, a_out, a_err), "node": (node.returncode, n_out + n_err),
            "watch": [json.loads(x) for x in w_out.splitlines() if x.startswith("{")],
            "recording": recording, "advisories": d / "advisory.mcap",
            "node_input": d / "node_input.mcap"}


def _recorded_levels(path: Path) -> list[str]:
    """The advisory levels `vivride record` took from the node (reliable, a deep queue: every
    message the node published), collapsed."""
    from rclpy.serialization import deserialize_message
    from vivride_msgs.msg import Advisory

    from vivride_ros.bag.mcap_io import read_messages

    return _collapse([deserialize_message(m.data, Advisory).level_name
                      for m in read_messages(path, topics=["/vivride/advisory"])])


def _check_course(changes: list, t0: float) -> None:
    """The physics of the stream: NORMAL first; CLOSURE by 10 s (the decision-lag goal) after the
    true amplitude passes the closure amplitude 0.122 m (at 22.4 s: the ramp 0 -> 0.2 m over
    20-24 s), only SPEED_LIMIT on the way there (a short-window amplitude of the ramp may pass
    the speed-limit range first); the 0.105 m half minute ends SPEED_LIMIT (it is within 15 % of
    the closure amplitude, so the safety path's conservative amplitude of now may close again
    while it holds), and the quiet end NORMAL."""
    levels = _collapse([c.level for c in changes])
    assert levels[0] == "NORMAL" and levels[-2:] == ["SPEED_LIMIT", "NORMAL"], levels
    first_closure = next(c for c in changes if c.level == "CLOSURE")
    assert first_closure.t - t0 <= 22.4 + 10.0, (first_closure, levels)
    before = _collapse([c.level for c in changes if c.t < first_closure.t])
    assert before in (["NORMAL"], ["NORMAL", "SPEED_LIMIT"]), levels


def test_live_sensor_stack_advisories_equal_the_replay_of_its_recording(live: dict, files: dict) -> None:
    assert live["play"].returncode == 0 and live["again"].returncode == 0, live["play"].stderr
    assert "no subscriber" not in live["play"].stderr  # play waited for the node by default
    assert live["rec"][0] == 0 and live["node"][0] == 0, live["node"][1][-3000:]
    settings = load_node_yaml(files["params"], {"sensors_file": str(files["sensors"])})
    # Oracle: the node's input log (input_record_file, every message as it received it) replays
    # to the advisories `watch` saw live. A recorder beside it is no oracle for that: best-effort
    # input drops messages at other moments in each process (CI once lost a burst in the
    # recording, and a 0.5 s gap 14-22 s into the stream changes the path to CLOSURE).
    offline_live = replay(live["node_input"], settings)
    assert sorted(offline_live.input_topics) == sorted(t for _s, t, *_ in STACK)
    levels = _collapse([c.level for c in offline_live.changes])
    assert _recorded_levels(live["advisories"]) == levels, live["node"][1][-3000:]
    # `watch` keeps the latest advisory (depth 1, as a traffic-control client would): a change
    # followed within a moment by the next may be overwritten before it is taken on a loaded
    # machine, so what it printed is the published sequence with at most such skips.
    seen = _collapse([m["level"] for m in live["watch"]])
    it = iter(levels)
    assert all(lv in it for lv in seen) and seen[-1] == levels[-1], (seen, levels)
    assert all(m["source"] == "AUTOMATIC" for m in live["watch"])
    _check_course(offline_live.changes, T0)
    # The recorder's pass: `vivride record` of the stack gives a replayable recording of the
    # same physics. Best effort (as IMU drivers offer) may drop a message or two on a loaded
    # machine (CI once recorded 39999 of the 100 Hz stack's 40 000): only a gross loss fails.
    m = re.search(r"recorded (\d+) messages", live["rec"][1])
    assert m and RECORD_FLOOR <= int(m.group(1)) <= SENT, (live["rec"], live["passes"])
    offline = replay(live["recording"], settings)
    assert sorted(offline.input_topics) == sorted(t for _s, t, *_ in STACK)
    _check_course(offline.changes, T0)


def test_record_stores_the_advisory_qos_the_node_offers(live: dict) -> None:
    assert live["adv_rec"][0] == 0, live["adv_rec"]
    chans = {c.topic: c for c in st.list_channels(live["advisories"])}
    (offer,) = parse_profiles(chans["/vivride/advisory"].qos)
    # Reliable, transient local (the graph does not carry the depth: rosbag2 stores 0 too).
    assert (offer.reliability, offer.durability) == (1, 1)


def test_play_of_a_replay_output_delivers_its_advisories_to_watch(files: dict, tmp_path: Path) -> None:
    """Regression: --out stored the advisory reliable/volatile; watch got 0 advisories."""
    out = tmp_path / "out.mcap"
    cli = run(vivride_cmd("replay", str(files["bag"]), "--params", str(files["params"]),
                          "--sensors", str(files["sensors"]), "--json", "--out", str(out)), timeout=120)
    assert cli.returncode == 0, cli.stderr
    expected = _collapse([json.loads(x)["level"] for x in cli.stdout.splitlines()])
    chans = {c.topic: c for c in st.list_channels(out)}
    (offer,) = parse_profiles(chans["/vivride/advisory"].qos)
    assert (offer.reliability, offer.durability, offer.depth) == (1, 1, 1)
    assert parse_profiles(chans["/deck_1/imu"].qos)[0].depth == 100  # the input's, as recorded
    watch = _start("watch", "--json", "--duration", "40")
    try:
        time.sleep(1.0)
        play = run(vivride_cmd("play", str(out), "--topics", "/vivride/advisory", "--rate", "20", "--quiet"),
                   timeout=60)
        assert play.returncode == 0, play.stderr
        time.sleep(1.0)
    finally:
        w_out, w_err = _stop(watch)
    got = [json.loads(x) for x in w_out.splitlines() if x.startswith("{")]
    assert _collapse([m["level"] for m in got]) == expected, w_err
    assert all(m["bridge"] for m in got)


def test_operator_override_through_the_cli_survives_a_restart(tmp_path: Path) -> None:
    state = tmp_path / "state.json"
    ns = "/bridge_ov"
    node = _start("node", "--ros-args", "-p", f"state_file:={state}", "-r", f"__ns:={ns}")
    try:
        bad = run(vivride_cmd("override", "--ns", ns, "--level", "CLOSURE", "--reason", "inspection",
                              "--duration", "0"), timeout=60)
        assert bad.returncode == 2 and "--duration" in bad.stderr
        res = run(vivride_cmd("override", "--ns", ns, "--level", "CLOSURE", "--reason", "deck inspection",
                              "--duration", "600", "--operator", "alice"), timeout=60)
        assert res.returncode == 0, res.stderr + res.stdout
        assert "CLOSURE" in res.stdout and "MANUAL: alice" in res.stdout
    finally:
        _stop(node)
    assert json.loads(state.read_text())["override"]["reason"] == "deck inspection"
    node = _start("node", "--ros-args", "-p", f"state_file:={state}", "-r", f"__ns:={ns}")
    try:
        late = run(vivride_cmd("watch", "--ns", ns, "--json", "--count", "1", "--duration", "20"), timeout=40)
        (msg,) = [json.loads(x) for x in late.stdout.splitlines()]
        assert (msg["level"], msg["source"], msg["operator"], msg["reason"]) == (
            "CLOSURE", "MANUAL", "alice", "deck inspection")
        assert msg["override_expires"] > time.time() + 500
        cleared = run(vivride_cmd("override", "--ns", ns, "--clear"), timeout=60)
        assert cleared.returncode == 0 and "cleared the override CLOSURE by alice" in cleared.stdout
    finally:
        n_out, n_err = _stop(node)
    assert "operator override ended: cleared by request" in n_out + n_err
    assert json.loads(state.read_text())["override"] is None
    gone = run(vivride_cmd("override", "--ns", "/nobody_here", "--clear", "--timeout", "2"), timeout=60)
    assert gone.returncode == 1 and "no vivride node answers on /nobody_here/vivride/set_override" in gone.stderr
