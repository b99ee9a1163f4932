"""`vivride play` and `vivride record` over DDS, in separate processes on loopback."""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from _bags import T0_NS, make_bag
from conftest import run, vivride_cmd
from vivride_ros.bag import mcap_io as mi
from vivride_ros.bag.qos import parse_profiles

TOPICS = ("/deck/accel", "/deck/imu", "/vivride/advisory")


def _popen(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(vivride_cmd(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _stop(proc: subprocess.Popen[str], sig: int, timeout: float = 30) -> tuple[str, str]:
    try:
        proc.send_signal(sig)
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _by_topic(path: Path) -> dict[str, list[bytes]]:
    report = mi.ReadReport()
    out: dict[str, list[bytes]] = {}
    for m in mi.read_messages(path, report=report):
        out.setdefault(m.topic, []).append(m.data)
    assert not report.truncated and report.error is None, report
    return out


def test_record_then_play_loses_no_message(ros_env: None, tmp_path: Path) -> None:
    bag, out = tmp_path / "in.mcap", tmp_path / "out.mcap"
    counts = make_bag(bag, blocks=400, period_s=0.1)
    rec = _popen("record", str(out), "--topics", *TOPICS)
    try:
        started = time.time_ns()
        play = run(vivride_cmd("play", str(bag), "--rate", "0", "--wait-subscribers", "30"),
                   timeout=120)
        assert play.returncode == 0, play.stderr
        assert f"played {sum(counts.values())} messages" in play.stdout
        time.sleep(0.3)
    finally:
        rout, rerr = _stop(rec, signal.SIGINT)
    assert rec.returncode == 0, rerr
    assert "Traceback" not in rerr + play.stderr
    assert f"recorded {sum(counts.values())} messages to {out}" in rout
    assert "stopped by SIGINT" in rout
    played, recorded = _by_topic(bag), _by_topic(out)
    assert {t: len(v) for t, v in recorded.items()} == counts
    for topic in TOPICS:  # same bytes, same order: nothing lost, duplicated or reordered
        assert len(recorded[topic]) == len(played[topic])
        for got, sent in zip(recorded[topic], played[topic]):
            # DDS pads a serialized payload to a multiple of 4 bytes with zeros.
            assert got[:len(sent)] == sent and got[len(sent):] == bytes(-len(sent) % 4), topic
    sent_adv = [mi.deserialize(m) for m in mi.read_messages(bag, topics=["/vivride/advisory"])]
    got_adv = [mi.deserialize(m) for m in mi.read_messages(out, topics=["/vivride/advisory"])]
    assert got_adv == sent_adv and [a.reason for a in got_adv][0] == "k=0"
    chans = {c.topic: c for c in mi.list_channels(out)}
    (offer,) = parse_profiles(chans["/vivride/advisory"].qos)
    assert (offer.reliability, offer.durability) == (1, 1)  # reliable, transient local
    assert parse_profiles(chans["/deck/accel"].qos)[0].reliability == 1
    times = [m.log_time_ns for m in mi.read_messages(out)]
    assert started <= times[0] <= times[-1] <= time.time_ns()
    sample = next(m for m in mi.read_messages(out, topics=["/deck/accel"]))
    assert mi.decode_acceleration_block(sample.data).frame_id == "S0"


def test_play_keeps_timing_and_publishes_clock(ros_context: object, tmp_path: Path) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from vivride_msgs.msg import AccelerationBlock

    bag = tmp_path / "short.mcap"
    make_bag(bag, blocks=20, period_s=0.1, sensors=1)  # 1.9 s of recording
    node = rclpy.create_node("clock_probe", context=ros_context)
    clocks: list[tuple[float, int]] = []
    blocks: list[tuple[float, int]] = []
    node.create_subscription(
        Clock, "/clock", lambda m: clocks.append((time.monotonic(), m.clock.sec * 10**9 + m.clock.nanosec)),
        QoSProfile(depth=100, reliability=QoSReliabilityPolicy.BEST_EFFORT))
    node.create_subscription(AccelerationBlock, "/deck/accel",
                             lambda m: blocks.append((time.monotonic(), m.sequence)), 100)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    player = _popen("play", str(bag), "--rate", "2", "--clock", "--wait-subscribers", "20",
                    "--topics", "/deck/accel")
    try:
        deadline = time.monotonic() + 60
        while player.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        out, err = player.communicate(timeout=10)
    finally:
        if player.poll() is None:
            player.kill()
        executor.shutdown()
        node.destroy_node()
    assert player.returncode == 0, err
    assert [s for _, s in blocks] == list(range(20))
    wall = blocks[-1][0] - blocks[0][0]
    assert 0.8 < wall < 1.5, wall  # 1.9 s of recording at rate 2
    assert "/vivride/advisory" not in out and "/deck/accel" in out
    stamps = [c for _, c in clocks]
    assert stamps == sorted(stamps) and T0_NS <= stamps[0] and stamps[-1] <= T0_NS + 2 * 10**9
    span_s = (stamps[-1] - stamps[0]) / 1e9
    assert span_s > 1.7 and len(stamps) >= 100 * span_s * 0.8, (len(stamps), span_s)


def _stderr_lines(proc: subprocess.Popen[str]) -> tuple[list[str], threading.Thread]:
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    return lines, reader


def test_record_all_stopped_by_sigterm_or_killed_while_play_loops(ros_env: None, tmp_path: Path
                                                                  ) -> None:
    bag, out, killed = tmp_path / "in.mcap", tmp_path / "all.mcap", tmp_path / "killed.mcap"
    make_bag(bag, blocks=10, period_s=0.05)
    rec = _popen("record", str(out), "--all")
    victim = _popen("record", str(killed), "--topics", "/deck/accel", "--flush-interval", "0.3")
    err_lines, reader = _stderr_lines(rec)
    victim_lines, victim_reader = _stderr_lines(victim)
    player = _popen("play", str(bag), "--loop", "--rate", "1", "--wait-subscribers", "30")
    try:
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline and not (all(
                any(f"recording {t} " in line for line in err_lines) for t in TOPICS)
                and any("recording /deck/accel " in line for line in victim_lines)):
            time.sleep(0.1)
        time.sleep(2.0)  # a few passes of the 0.5 s loop
        victim.kill()  # SIGKILL: no chance to finish the file
        rec.send_signal(signal.SIGTERM)
        rec.wait(timeout=30)
        rout = rec.stdout.read()
        reader.join(timeout=10)
    finally:
        for proc in (rec, victim):
            if proc.poll() is None:
                proc.kill()
        pout, perr = _stop(player, signal.SIGINT)
    rerr = "".join(err_lines)
    assert rec.returncode == 0, rerr
    assert player.returncode == 0, perr
    assert "interrupted" in pout and "passes" in pout
    assert "stopped by SIGTERM" in rout
    recorded = _by_topic(out)
    assert set(TOPICS) <= set(recorded), rerr
    for topic, msgs in recorded.items():
        assert f"  {topic}" in rout and f"{len(msgs):>8}" in rout
    assert len(recorded["/deck/accel"]) >= 4 * 10  # at least one pass of the loop
    # The killed recorder's file has no summary; all but its last fraction of a second is there.
    report = mi.ReadReport()
    salvaged = list(mi.read_messages(killed, report=report))
    assert report.truncated and len(salvaged) >= 4 * 10, report
    assert {mi.decode_acceleration_block(m.data).frame_id for m in salvaged} == {
        "S0", "S1", "S2", "S3"}


@pytest.mark.beside  # (judges nothing against the wall clock)
def test_play_says_plainly_when_nothing_can_be_played(shared_data: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    from vivride_ros.cli import main

    res = run(vivride_cmd("play", str(shared_data / "rosbag2" /
                                  "rosbag2_tests_resources_mcap_cdr_test_cdr_test_0.mcap")),
              timeout=60)
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert "no channel that can be played" in res.stderr and "test_msgs" in res.stderr
    (tmp_path / "x.mcap").write_text("not mcap")
    assert main(["play", str(tmp_path / "x.mcap")]) == 1
    assert "x.mcap: not an MCAP file" in capsys.readouterr().err
    assert main(["play", str(tmp_path / "missing.mcap")]) == 1
    assert "missing.mcap: no such file" in capsys.readouterr().err


@pytest.mark.beside  # (judges nothing against the wall clock)
@pytest.mark.parametrize("args, message", [
    (["play", "b.mcap", "--rate", "-1"], "must be >= 0"),
    (["play", "b.mcap", "--clock", "0"], "must be > 0 Hz"),
    (["record", "b.mcap"], "one of the arguments --topics --all is required"),
    (["record", "b.mcap", "--all", "--duration", "soon"], "not a number of seconds"),
])
def test_bad_arguments_are_named(args: list[str], message: str,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    from vivride_ros.cli import main

    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.beside  # (judges nothing against the wall clock)
def test_record_refuses_to_overwrite_and_duration_ends_cleanly(ros_env: None, tmp_path: Path
                                                               ) -> None:
    out = tmp_path / "d.mcap"
    out.write_bytes(b"keep me")
    res = run(vivride_cmd("record", str(out), "--all"), timeout=60)
    assert res.returncode == 1 and "exists (use --overwrite" in res.stderr
    assert out.read_bytes() == b"keep me"
    res = run(vivride_cmd("record", str(out), "--topics", "/nobody", "--duration", "1",
                          "--overwrite"), timeout=60)
    assert res.returncode == 0, res.stderr
    assert "stopped by duration" in res.stdout and "never seen /nobody" in res.stdout
    assert mi.list_channels(out) == [] and list(mi.read_messages(out)) == []


@pytest.mark.beside  # (judges nothing against the wall clock)
def test_play_of_a_cut_recording_plays_what_it_holds_and_warns(ros_env: None, tmp_path: Path
                                                               ) -> None:
    bag = tmp_path / "in.mcap"
    make_bag(bag, blocks=2000, period_s=0.0001)
    data = bag.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    report = mi.ReadReport()
    held = sum(1 for _ in mi.read_messages(cut, report=report))
    assert report.truncated and 0 < held
    res = run(vivride_cmd("play", str(cut), "--rate", "0", "--quiet", "--wait-subscribers", "0"),
              timeout=60)
    assert res.returncode == 0, res.stderr
    assert f"played {held} messages" in res.stdout
    assert "warning: " in res.stderr and "truncated after" in res.stderr


@pytest.mark.beside  # (judges nothing against the wall clock)
def test_play_qos_follows_the_recorded_offers() -> None:
    from vivride_ros.bag.player import PLAY_DEPTH, play_qos
    from vivride_ros.bag.qos import StoredQos

    latched = play_qos([StoredQos(history=1, depth=1, reliability=1, durability=1)])
    assert (latched.reliability, latched.durability, latched.depth) == (1, 1, 1)
    unknown_depth = play_qos([StoredQos(history=3, depth=0, reliability=1, durability=1)])
    assert unknown_depth.depth == 1
    mixed = play_qos([StoredQos(reliability=1), StoredQos(reliability=2)])
    assert (mixed.reliability, mixed.durability, mixed.depth) == (2, 2, PLAY_DEPTH)
    assert play_qos([]).reliability == 1 and play_qos([]).durability == 2


def test_a_recorder_killed_outright_keeps_data_whatever_its_flush_interval(ros_env: None,
                                                                          tmp_path: Path) -> None:
    """`--flush-interval 0` used to mean "only when a chunk is full": killed with SIGKILL, the
    file was 0 bytes. Now 0 is refused, and even the longest interval flushes after 1 s and at
    doubling intervals, so a kill after a few seconds keeps most of what was received."""
    res = run(vivride_cmd("record", str(tmp_path / "x.mcap"), "--all", "--flush-interval", "0"),
              timeout=60)
    assert res.returncode == 2 and "must be > 0" in res.stderr
    bag, killed = tmp_path / "in.mcap", tmp_path / "killed.mcap"
    make_bag(bag, blocks=10, period_s=0.05)
    victim = _popen("record", str(killed), "--topics", "/deck/accel", "--flush-interval", "300")
    lines, reader = _stderr_lines(victim)
    player = _popen("play", str(bag), "--loop", "--rate", "1", "--topics", "/deck/accel",
                    "--wait-subscribers", "30")
    try:
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline and not any("recording /deck/accel " in ln for ln in lines):
            time.sleep(0.1)
        time.sleep(4.0)
        victim.kill()
        victim.wait(timeout=10)
    finally:
        if victim.poll() is None:
            victim.kill()
        _stop(player, signal.SIGINT)
    report = mi.ReadReport()
    salvaged = list(mi.read_messages(killed, report=report))
    assert report.truncated and len(salvaged) >= 4 * 10, (len(salvaged), report)
