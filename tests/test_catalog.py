"""`vivride catalog`: the catalogue of a many-file archive is, by the equivalence rule
(`vivride_ros.catalog.equivalence`), the catalogue of one sequential replay of the whole
archive, on a real Dask LocalCluster (1, 2 and 4 workers, a worker killed mid-run); events
dated with hindsight against the truth; a mode switch is two events; conflicting recordings
refused; bad files are reported and skipped; the 10-minute rule on the real Bergsøysund
record; DuckDB."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import ROOT, run, vivride_cmd

SLICE_S = 300.0
VEHICLES = ("sedan", "truck", "van", "bus")


def _events(rows: list[dict[str, Any]], event_rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    from vivride_ros.catalog.events import extract_events

    return extract_events(rows, event_rows, VEHICLES, 5.0, 90.0, 0.012)


def _replay_rows(bag: Path, overrides: dict[str, Any] | None = None,
                 on_step: Any = None) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Update rows and event rows of one `vivride replay` of ``bag``."""
    from vivride_ros.catalog.steps import StepRecorder
    from vivride_ros.replay import replay
    from vivride_ros.runtime import build_pipeline
    from vivride_ros.settings import load_node_yaml

    rt = build_pipeline(load_node_yaml(None, overrides or {}))
    assert tuple(rt.settings["vehicles"]) == VEHICLES
    assert rt.settings["update_period_s"] == 5.0 and rt.pipeline.tracker.params.window_s == 90.0
    rec = StepRecorder(rt.pipeline.tracker.params, VEHICLES)

    def step(o: Any) -> None:
        rec.step(o)
        if on_step is not None:
            on_step(o)

    replay(bag, rt.settings, runtime=rt, on_step=step)
    return rec.rows, rec.event_rows


@pytest.fixture(scope="module")
def archive(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Ten 150 s MCAP files in day folders (two lock-ins crossing file boundaries, 140 s
    without data, a dead sensor), one file duplicated in another folder, and a rosbag2 sqlite3
    directory overlapping two files by 60 s."""
    from vivride_ros.bag.mcap_io import read_messages
    from vivride_ros.bag.storage import open_writer
    from vivride_ros.scenarios.archive import write_archive

    base = tmp_path_factory.mktemp("catalog")
    a = write_archive(base / "archive")
    dup = base / "archive" / "copies" / "part_003_copy.mcap"
    dup.parent.mkdir()
    shutil.copy(a.files[3], dup)
    # messages around the boundary of parts 5 and 6, as a sqlite3 bag (an overlapping split)
    t_cut = min(m.log_time_ns for m in read_messages(a.files[6]))
    over = base / "archive" / "copies" / "overlap_sqlite3"
    w = open_writer(over, "sqlite3")
    for p in (a.files[5], a.files[6]):
        for m in read_messages(p):
            if abs(m.log_time_ns - t_cut) < 60e9:
                if m.topic not in w.topics:
                    w.add_topic(m.topic, m.type_name)
                w.write(m.topic, m.data, m.log_time_ns)
    w.close()
    return a, dup, over


def _statuses(out: Any) -> tuple[tuple[float, ...], ...]:
    """Every component's safety-path status at a step (minor ones included), without the keys
    (track ids count from a replay's start)."""
    return tuple(sorted(tuple(-1e300 if math.isnan(v) else float(v) for v in (
        c.now.frequency_hz, c.now.frequency_std_hz, c.now.amplitude_m, c.now.amplitude_std_m,
        c.now.growth_rate_m_s, c.now.support_s, c.now.time_s, c.criticality, c.growing_for_s))
        for c in out.components))


@pytest.fixture(scope="module")
def sequential(archive: Any) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[float, Any]]:
    """Update rows and events of one `vivride replay` of the whole archive (the reference file
    holds each message of the archive once, in order), and every step's component statuses."""
    statuses: dict[float, Any] = {}

    def on_step(o: Any) -> None:
        statuses[o.time_s] = _statuses(o)

    rows, event_rows = _replay_rows(archive[0].reference, on_step=on_step)
    events = _events(rows, event_rows)
    assert len(events) == 2 and {e["max_level"] for e in events} == {"CLOSURE"}
    return rows, events, statuses


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    from distributed import Client, LocalCluster

    c = LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None,
                     silence_logs=40)
    client = Client(c)
    try:
        yield c, client
    finally:
        client.close()
        c.close()


def _catalog(client: Any, paths: list[str], **kw: Any) -> Any:
    from vivride_ros.catalog.engine import run_catalog
    from vivride_ros.catalog.tasks import SettingsSpec

    return run_catalog(paths, kw.pop("spec", SettingsSpec()), client, progress=None,
                       slice_s=kw.pop("slice_s", SLICE_S), **kw)


def _check_equal(run: Any, sequential: Any, exact: bool = False) -> None:
    """The equivalence rule (bit for bit with ``exact``)."""
    from vivride_ros.catalog.equivalence import compare

    rows, events = sequential[:2]
    got = compare(rows, run.rows, events, _events(run.rows, run.event_rows))
    assert got.ok, got.describe()
    assert not exact or got.exact, got.describe()


@pytest.mark.parametrize("workers", [1, 4])
def test_catalog_equals_one_sequential_replay(archive: Any, sequential: Any, cluster: Any,
                                              workers: int) -> None:
    c, client = cluster
    c.scale(workers)
    deadline = time.time() + 60
    while len(client.scheduler_info()["workers"]) != workers and time.time() < deadline:
        time.sleep(0.1)
    try:
        run = _catalog(client, [str(archive[0].files[0].parent.parent)])
        assert run.workers == workers
        assert run.slices >= 5  # the archive is really cut, across events and the gap
        _check_equal(run, sequential)
        # the duplicate is used once, the overlap without counting a message twice
        assert [{d["path"], d["duplicate_of"]} for d in run.archive.duplicates] == [
            {str(archive[1]), str(archive[0].files[3])}]
        assert any(str(archive[2]) in (o["path"], o["with"]) for o in run.archive.overlaps)
        gaps = run.archive.gaps
        assert len(gaps) == 1 and 135 < gaps[0]["seconds"] < 145
        # the slices' mapping counters add up to the archive's samples, each counted once:
        # (1500 s - the 140 s gap) at 20 Hz per sensor (write_archive), none of the dead deck_4
        assert dict(run.mapping.samples) == {"deck_1": 27200, "deck_2": 27200, "deck_3": 27200,
                                             "deck_4": 0}
        assert run.mapping.unmatched_messages == 0
    finally:
        c.scale(2)


def test_a_worker_killed_mid_run_changes_nothing(archive: Any, sequential: Any,
                                                 cluster: Any) -> None:
    c, client = cluster
    deadline = time.time() + 60
    while len(client.scheduler_info()["workers"]) != 2 and time.time() < deadline:
        time.sleep(0.1)
    pids = client.run(os.getpid)
    killed: list[int] = []

    def kill_one(futures: list[Any]) -> None:
        def later() -> None:
            while not any(f.status == "finished" for f in futures):
                time.sleep(0.02)
            # one slice done, others running: kill the worker process outright
            pid = next(iter(pids.values()))
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
        threading.Thread(target=later, daemon=True).start()

    run = _catalog(client, [str(archive[0].files[0].parent.parent)], on_slices=kill_one)
    assert killed
    assert killed[0] not in client.run(os.getpid).values()  # it really died (the nanny restarted it)
    _check_equal(run, sequential)


def _complete_in_order(monkeypatch: pytest.MonkeyPatch, last_to_first: bool) -> None:
    """The stitch's ``as_completed`` made deterministic: the real cluster's slice futures handed
    over once all are done, in data order or the reverse, then the run-ons in the order they
    were submitted, each once done."""
    import distributed
    from distributed import wait

    class Ordered:
        def __init__(self, futures: list[Any]) -> None:
            self.first, self.added = list(futures), []

        def add(self, future: Any) -> None:
            self.added.append(future)

        def __iter__(self) -> Iterator[Any]:
            wait(self.first)
            yield from (reversed(self.first) if last_to_first else self.first)
            while self.added:
                f = self.added.pop(0)
                wait([f])
                yield f

    monkeypatch.setattr(distributed, "as_completed", Ordered)


def test_slices_completing_last_to_first_stitch_to_the_same_catalogue(
        archive: Any, sequential: Any, cluster: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """Regression: slice 1 finishing before slice 0 gave an AssertionError in the stitch (seen in
    bench_catalog). The real cluster's futures, handed to the stitch in reverse data order once
    all are done (continuations as they come)."""
    _complete_in_order(monkeypatch, last_to_first=True)
    c, client = cluster
    run = _catalog(client, [str(archive[0].files[0].parent.parent)])
    assert run.slices >= 5
    _check_equal(run, sequential)


def test_cli_writes_the_catalogue_reports_bad_files_and_exits_1(
        archive: Any, sequential: Any, tmp_path: Path, shared_data: Path) -> None:
    """The whole command: bad files (a text file named .mcap, a truncated copy, a foreign MCAP,
    a foreign sqlite3 bag, a missing path) are named, the rest is catalogued exactly; the
    outputs and the README's DuckDB query."""
    import duckdb
    import pyarrow.parquet as pq

    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "notes.mcap").write_text("this is not a recording\n")
    data = archive[0].files[2].read_bytes()
    (bad / "cut_early.mcap").write_bytes(data[: len(data) // 2])  # inside its one chunk
    from vivride_ros.bag.mcap_io import BagWriter, read_messages

    small = tmp_path / "small_chunks.mcap"  # a copy of part 2 in small chunks, then cut
    with BagWriter(small, chunk_size=4096) as w:
        for m in read_messages(archive[0].files[2]):
            if m.topic not in w.topics:
                w.add_topic(m.topic, m.type_name)
            w.write(m.topic, m.data, m.log_time_ns)
    data = small.read_bytes()
    (bad / "cut.mcap").write_bytes(data[: int(len(data) * 0.6)])
    shutil.copy(shared_data / "rosbag2" / "rosbag2_py_test_resources_mcap_talker_talker.mcap",
                bad / "talker.mcap")
    shutil.copytree(shared_data / "rosbag2_sqlite3" / "rosbag2_py_test_resources_sqlite3_talker",
                    bad / "talker_sqlite3")
    out = tmp_path / "out"
    proc = run(vivride_cmd("catalog", str(archive[0].files[0].parent.parent), str(bad),
                           str(tmp_path / "missing"), "--out", str(out), "--workers", "2",
                           "--slice-s", str(SLICE_S)), timeout=300)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    status = {Path(s["path"]).name: s["status"] for s in summary["skipped_files"]}
    assert status == {"notes.mcap": "unreadable", "talker.mcap": "foreign",
                      "cut_early.mcap": "truncated",
                      "talker_sqlite3": "foreign", "missing": "missing"}
    assert [Path(d["path"]).name for d in summary["damaged_files"]] == ["cut.mcap"]
    for name in ("notes.mcap", "cut.mcap", "cut_early.mcap", "talker.mcap", "talker_sqlite3"):
        assert name in proc.stderr
    from vivride_ros.catalog.equivalence import compare

    rows, events, _ = sequential
    ev = pq.read_table(out / "events.parquet").to_pylist()
    assert len(ev) == len(events) == summary["events"]
    for b in ev:
        assert b["source_files"] and all(Path(p).suffix == ".mcap" or "sqlite3" in p
                                         for p in b["source_files"])
        b["source_files"] = []  # (the sequential reference has no files)
    up = pq.read_table(out / "updates.parquet").to_pylist()
    got = compare(rows, up, events, ev)  # the written tables, every column
    assert got.ok, got.describe()
    assert summary["coverage_per_sensor"]["deck_4"] == 0.0  # the dead sensor
    assert list(summary["mapping"]["sensors_without_data"]) == ["deck_4"]
    assert summary["mapping"]["samples_per_sensor"]["deck_1"] == 27200  # (1500 - 140) s x 20 Hz
    assert "sensor 'deck_4' got no data" in proc.stderr
    assert min(v for k, v in summary["coverage_per_sensor"].items() if k != "deck_4") > 0.5
    assert len(summary["gaps"]) == 1
    assert pq.read_table(out / "baseline.parquet").num_rows > 0
    assert (out / "events.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the catalogue page's query, run as written there: hours of CLOSURE per month
    readme = (ROOT / "docs" / "catalogue.md").read_text()
    query = re.search(r"<!-- duckdb-query -->\n```sql\n(.*?)```", readme, re.S).group(1)
    os.chdir(out)
    try:
        got = duckdb.sql(query).fetchall()
    finally:
        os.chdir(ROOT)
    t = np.array([r["time_unix_s"] for r in rows])
    dt = np.minimum(np.diff(t, append=t[-1]), 5.0)
    closure_h = sum(d for d, r in zip(dt, rows) if r["level"] == "CLOSURE") / 3600.0
    assert len(got) == 1 and str(got[0][0]).startswith("2026-01")
    assert got[0][1] == pytest.approx(closure_h, rel=1e-9)


def test_real_bergsoysund_gives_no_event_and_its_baseline(tmp_path: Path, shared_data: Path,
                                                           cluster: Any) -> None:
    """Real ambient (no VIV): no event; the 10-minute rule is computed on it and equals the rule
    applied to the npz arrays directly (no MCAP in between), and says no VIV."""
    from vivride_ros.estimation.baseline import ten_minute_rule
    from vivride_ros.scenarios.synth import load_bergsoysund
    from vivride_ros.scenarios.writer import write_scenario

    res = load_bergsoysund(shared_data / "bergsoysund_2014-11-16_ambient_10hz.npz")
    (tmp_path / "arch").mkdir()
    write_scenario(res, tmp_path / "arch" / "bergsoysund.mcap", block_s=1.0)
    (tmp_path / "arch" / "bergsoysund.truth.json").unlink()
    sensors = tmp_path / "sensors.yaml"
    sensors.write_text("sensors:\n" + "".join(
        f"  - {{id: '{s}', x_m: {x:.2f}, axes: [z]}}\n" for s, x in zip(res.sensor_ids, res.x_m)))
    # the command itself, on an existing cluster (--scheduler)
    out = tmp_path / "out"
    proc = run(vivride_cmd("catalog", str(tmp_path / "arch"), "--sensors", str(sensors),
                           "--out", str(out), "--scheduler", cluster[0].scheduler_address,
                           "--slice-s", "3600", "--quiet"), timeout=300)
    assert proc.returncode == 0, proc.stderr
    import pyarrow.parquet as pq

    summary = json.loads((out / "summary.json").read_text())
    assert summary["events"] == 0 and not summary["skipped_files"]
    assert summary["coverage_per_sensor"]["6S"] == 0.0  # the dead pair
    rows = pq.read_table(out / "updates.parquet").to_pylist()
    assert rows and not any(r["is_viv"] for r in rows)
    assert {r["level"] for r in rows} <= {"NORMAL", "NONE"}
    assert pq.read_table(out / "events.parquet").num_rows == 0
    base = pq.read_table(out / "baseline.parquet").to_pylist()
    assert base and not any(b["sensor_viv"] for b in base)
    assert summary["baseline"]["windows"] == 2 and summary["baseline"]["events"] == 0
    direct = ten_minute_rule(res.accel_ms2, res.fs_hz)  # 2 windows of 600 s
    assert {b["start_unix_s"] for b in base} == {1_767_225_600.0 + s for s in direct.start_s}
    for b in base:
        j = res.sensor_ids.index(b["sensor_id"])
        w = int(round((b["start_unix_s"] - 1_767_225_600.0) / 600.0))
        assert b["valid"] == bool(direct.valid[w, j])
        if b["valid"]:
            assert b["rms_ms2"] == pytest.approx(direct.rms_ms2[w, j], rel=1e-9)
            assert b["rms_ms2"] < 0.03
    # the dead pair: no message at all (the writer skips all-NaN blocks), invalid in the rule
    assert not direct.valid[:, [res.sensor_ids.index("6S"), res.sensor_ids.index("6N")]].any()
    assert {b["sensor_id"] for b in base} == set(res.sensor_ids) - {"6S", "6N"}


def test_config_errors_exit_2_naming_the_key(tmp_path: Path) -> None:
    bad = tmp_path / "sensors.yaml"
    bad.write_text("sensors:\n  - {id: a, x_m: -5, axes: [z]}\n")
    proc = run(vivride_cmd("catalog", str(tmp_path), "--out", str(tmp_path / "o"),
                           "--sensors", str(bad)))
    assert proc.returncode == 2
    assert "sensors_file" in proc.stderr and "x_m" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = run(vivride_cmd("catalog", str(tmp_path), "--out", str(tmp_path / "o"),
                           "--workers", "0"))
    assert proc.returncode == 2 and "--workers" in proc.stderr
    # a warm-up shorter than the state the stitch does not compare needs (docs/catalogue.md:
    # 2 x 90 s + the longest crossing 148.5 s + hold_s 300 s = 628.5 s)
    proc = run(vivride_cmd("catalog", str(tmp_path), "--out", str(tmp_path / "o"),
                           "--warmup-s", "628"))
    assert proc.returncode == 2 and "--warmup-s: at least 628.5 s" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "o").exists()


def test_one_task_slice_is_the_sequential_replay(archive: Any, sequential: Any, cluster: Any) -> None:
    """--slice-s inf: the whole archive (with its gap) in one task from its start, the exact mode
    the README offers where a warm-up's hidden state must not matter."""
    _c, client = cluster
    run = _catalog(client, [str(archive[0].files[0].parent.parent)], slice_s=math.inf)
    assert run.slices == 1
    _check_equal(run, sequential, exact=True)


def test_a_warm_up_reproduces_the_nowcast_state_minor_components_included(
        archive: Any, sequential: Any) -> None:
    """A replay started 628.5 s (the default warm-up: two windows, the longest crossing time
    and the hold) before a slice boundary, on the sequential
    step grid, holds from the boundary on the sequential replay's state: every component's
    status at every step, the minor ones (far below every limit) included, bit for bit. Their
    estimates depend on the nowcast's caches (regressor frequencies kept while a component
    stays put, the recent-window search and the noise spectra every few updates, minor
    components re-estimated one update in three): those are keyed on the absolute update index
    and start afresh every NOISE_EVERY-th update, so they do not depend on where a replay
    started. (Before, they counted from the start: no step after the boundary was equal.)"""
    from vivride_ros.catalog.tasks import merged_messages
    from vivride_ros.pipeline import MINOR_CRITICALITY
    from vivride_ros.replay import replay
    from vivride_ros.runtime import build_pipeline
    from vivride_ros.settings import load_node_yaml

    _, _, seq = sequential
    times = sorted(seq)
    first, every = times[0], 5.0  # the sequential replay's first full update; update_period_s
    keep_s = first + 600.0
    files = [str(f) for f in archive[0].files]
    rt = build_pipeline(load_node_yaml(None))
    assert rt.settings["update_period_s"] == every
    got: dict[float, Any] = {}

    def on_step(o: Any) -> None:
        if o.time_s >= keep_s:
            got[o.time_s] = _statuses(o)

    replay(files[0], rt.settings, runtime=rt, on_step=on_step,
           messages=lambda topics, rep: merged_messages(files, topics,
                                                        int((keep_s - 628.5) * 1e9), None),
           first_step_s=lambda t: first + (math.floor((t - first) / every) + 1) * every)
    want = {t: v for t, v in seq.items() if t >= keep_s}
    assert sorted(got) == sorted(want)  # the same steps (safety steps included)
    minor = sum(1 for v in want.values() for c in v if c[7] < MINOR_CRITICALITY)
    assert minor > 100  # the stretch does exercise the minor components
    bad = [t - first for t in sorted(want) if got[t] != want[t]]
    assert not bad, (len(bad), len(want), bad[:5])


def _crc_twin(data: bytes) -> bytes:
    """Another message of ``data``'s length and CRC-32: one byte in the middle changed, the last
    four solved for (CRC-32 is affine over GF(2) in its input bits)."""
    import zlib

    head = bytearray(data[:-4])
    head[len(head) // 2] ^= 0x5A
    head = bytes(head)
    base = zlib.crc32(head + bytes(4))
    basis: list[tuple[int, int]] = []  # (vector, which unit inputs make it), leading bits apart
    for i in range(32):
        v, m = zlib.crc32(head + (1 << i).to_bytes(4, "little")) ^ base, 1 << i
        for bv, bm in basis:
            if v ^ bv < v:
                v, m = v ^ bv, m ^ bm
        if v:
            basis.append((v, m))
            basis.sort(reverse=True)
    t, x = zlib.crc32(data) ^ base, 0
    for bv, bm in basis:
        if t ^ bv < t:
            t, x = t ^ bv, x ^ bm
    assert t == 0
    twin = head + x.to_bytes(4, "little")
    assert twin != data and len(twin) == len(data) and zlib.crc32(twin) == zlib.crc32(data)
    return twin


def test_messages_and_files_are_told_apart_by_their_bytes_not_a_checksum(tmp_path: Path) -> None:
    """Two different blocks with one CRC-32 (crafted): a file holding one and a file holding the
    other are not duplicates (both are catalogued), and at one log time the merged stream passes
    both on. (Before, identity was the CRC-32: one file, or one message, was dropped unseen.)"""
    from vivride_ros.bag.mcap_io import BagWriter, serialize
    from vivride_ros.catalog.tasks import SettingsSpec, merged_messages, scan_file
    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    from vivride_msgs.msg import AccelerationBlock

    m = AccelerationBlock()
    m.header.frame_id, m.sample_rate_hz, m.axis_names = "deck_1", 100.0, ["z"]
    m.samples = [0.01 * i for i in range(10)]
    one = serialize(m)
    two = _crc_twin(one)
    topic, t_ns = "/vivride/acceleration", 1_767_225_600_000_000_000
    paths = []
    for name, data in (("a.mcap", one), ("b.mcap", two)):
        with BagWriter(tmp_path / name) as w:
            w.add_topic(topic, "vivride_msgs/msg/AccelerationBlock")
            w.write(topic, data, t_ns)
        paths.append(str(tmp_path / name))
    scans = [scan_file(p, SettingsSpec()) for p in paths]
    assert [s.status for s in scans] == ["ok", "ok"]
    assert scans[0].digest != scans[1].digest
    got = [msg.data for msg in merged_messages(paths, [topic], None, None)]
    assert got == [one, two]
    # the same message in both files is still passed on once
    assert [msg.data for msg in merged_messages([paths[0], paths[0]], [topic], None, None)] == [one]


def _flat(stream: Any) -> list[tuple[str, int, bytes]]:
    from vivride_ros.bag.storage import MessageBatch

    out = []
    for m in stream:
        if type(m) is MessageBatch:
            out.extend((m.topic, int(t), r.tobytes()) for t, r in zip(m.log_time_ns, m.data))
        else:
            out.append((m.topic, m.log_time_ns, bytes(m.data)))
    return out


def test_merged_batches_are_the_merged_messages_of_any_files(tmp_path: Path) -> None:
    """The catalogue's batched stream (chunks as arrays) against the message-by-message merge
    (heapq.merge by (log time, file), each message once per log time): the same messages in
    the same order, on files with ties, overlaps, repeats within and across files, two topics,
    out-of-order chunks and a sqlite3 bag, for many bounds and spans of files left out (the
    reference drops each message of such a span by its log time, one by one)."""
    from vivride_ros.bag.mcap_io import BagWriter
    from vivride_ros.bag.storage import MessageBatch, open_writer, read_messages
    from vivride_ros.catalog.tasks import merged_batches, merged_messages

    rng = np.random.default_rng(5)
    batches = dropped = left_out = whole = 0
    for case in range(12):
        paths = []
        pool = [b"\x00\x01\x00\x00" + rng.integers(0, 4, 12, dtype=np.uint8).tobytes()
                for _ in range(6)]  # few payloads: repeats are common
        for f in range(int(rng.integers(1, 4))):
            t0 = int(rng.integers(0, 40))
            times = np.sort(t0 + rng.integers(0, 60, int(rng.integers(1, 80))))
            if case % 4 == 3 and len(times) > 4:  # a file not in log-time order
                times[: len(times) // 2] = times[: len(times) // 2][::-1]
            path = tmp_path / f"c{case}f{f}.mcap"
            sqlite = case % 5 == 4 and f == 0
            w = open_writer(tmp_path / f"c{case}f{f}", "sqlite3") if sqlite else BagWriter(
                path, chunk_size=int(rng.integers(64, 600)))
            with w:
                for topic in ("/a", "/b"):
                    w.add_topic(topic, "std_msgs/msg/String")
                for t in times.tolist():
                    topic = "/a" if rng.random() < 0.8 else "/b"
                    data = pool[int(rng.integers(0, len(pool)))]
                    if topic == "/b":
                        data = data + b"\x00\x00\x00\x00"
                    w.write(topic, data, 1_000 + t)
            paths.append(str(tmp_path / f"c{case}f{f}") if sqlite else str(path))
        # spans of files left out (--on-conflict first), ends included
        drops = tuple((p, 1_000 + int(a), 1_000 + int(a + rng.integers(0, 15)))
                      for p in paths[1:] for a in rng.integers(0, 60, 2))
        for start, end, drop in ((None, None, ()), (1_010, None, ()), (None, 1_050, ()),
                                 (1_020, 1_030, ()), (None, None, drops), (1_010, 1_050, drops)):
            want = _flat(merged_messages(paths, ["/a", "/b"], start, end, drop))
            got_items = list(merged_batches(paths, ["/a", "/b"], start, end, drop))
            batches += sum(type(m) is MessageBatch for m in got_items)
            assert _flat(got_items) == want, (case, start, end, drop)
            if start is None and end is None and not drop:
                raw = sum(len(_flat(read_messages(p))) for p in paths)
                dropped += raw - len(want)
                whole = len(want)
            elif start is None and end is None:
                left_out += whole - len(want)
    assert batches > 20  # the batched path was taken
    assert dropped > 20  # and repeats were there to drop
    assert left_out > 20  # and spans left out


# -- events dated with hindsight -------------------------------------------------------------
#: The default bridge's modes nearest 0.1, 0.2, 0.33 and 0.5 Hz.
ONSET_FREQUENCIES_HZ = (0.103, 0.197, 0.328, 0.496)


@pytest.fixture(scope="module")
def onsets(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Two rounds of four simultaneous lock-ins (ONSET_FREQUENCIES_HZ, peak 0.6 of the closure
    amplitude 0.04/f, 100 s hold): first growing in 60 s and decaying in 10 min, then growing
    in 10 min and decaying in 60 s, 250 s apart; 4 sensors at 10 Hz in 10-min files; and one
    sequential replay of it. (bench/bench_catalog.py --onsets N: the same over N seeds.)"""
    from vivride_ros.scenarios.archive import write_archive

    specs, t = [], 100.0
    for g, d in ((60.0, 600.0), (600.0, 60.0)):
        specs += [(f, 0.6 * 0.04 / f, t, g, 100.0, d) for f in ONSET_FREQUENCIES_HZ]
        t += g + 100.0 + d + 250.0
    a = write_archive(tmp_path_factory.mktemp("onsets") / "archive", duration_s=t,
                      file_s=600.0, gap_s=None, fs_hz=10.0, events=specs, dead_sensor=None,
                      seed=3)
    rows, event_rows = _replay_rows(a.reference)
    return a, specs, rows, _events(rows, event_rows)


def _gate_m(f: float) -> float:
    """The tracker's VIV gate at f (README "VIV detection": min(0.03 m, sqrt(2) 0.02 m/s² /
    (2 pi f)²), the defaults accel_rms_on_ms2 and amplitude_on_m)."""
    from vivride_ros.settings import load_node_yaml

    p = load_node_yaml(None).tracker
    assert (p.accel_rms_on_ms2, p.amplitude_on_m) == (0.02, 0.03)
    return min(0.03, math.sqrt(2) * 0.02 / (2 * math.pi * f) ** 2)


def test_events_start_and_end_when_the_motion_passed_the_gate(onsets: Any) -> None:
    """start_unix_s and end_unix_s within 30 s of when the true amplitude (the truth's envelope,
    solved in closed form for the gate) rose through the VIV gate and fell through it, at 0.1 to
    0.5 Hz for growth and decay times of 60 s and 10 min; declared_unix_s and released_unix_s
    are the live classifier's, later (up to minutes for a slow, small growth)."""
    from vivride_ros.scenarios.archive import gate_crossings_s, lockin_breakpoints

    a, specs, _, events = onsets
    assert len(events) == len(specs)
    for spec in specs:
        up, down = gate_crossings_s(lockin_breakpoints(spec), _gate_m(spec[0]))
        up, down = up + a.start_unix_s, down + a.start_unix_s
        mine = [e for e in events if abs(e["frequency_hz"] - spec[0]) < 0.003
                and abs(e["start_unix_s"] - up) < 300.0]
        assert len(mine) == 1, spec
        e = mine[0]
        assert abs(e["start_unix_s"] - up) <= 30.0, (spec, e["start_unix_s"] - up)
        assert abs(e["end_unix_s"] - down) <= 30.0, (spec, e["end_unix_s"] - down)
        assert e["start_unix_s"] < e["declared_unix_s"] < e["released_unix_s"]
        assert e["duration_s"] == e["end_unix_s"] - e["start_unix_s"]
    # the classifier's declaration lags the gate by minutes for a slow, small growth
    late = max(e["declared_unix_s"] - e["start_unix_s"] for e in events)
    assert late > 200.0, late


def test_the_onset_archive_in_slices_is_the_sequential_catalogue(onsets: Any, cluster: Any) -> None:
    """Slice boundaries inside four simultaneous events, whose tracks' decisions read up to
    40 min of their history (the stitch runs such slices on)."""
    a, _, rows, events = onsets
    run = _catalog(cluster[1], [str(a.files[0].parent.parent)], slice_s=600.0)
    assert run.slices >= 3
    _check_equal(run, (rows, events))


# -- a restriction held while blind ------------------------------------------------------------
#: Two sensors at 0.25 and 0.5 of the 1650 m span: nodes of V4, V8 and V11 (sin(k pi x / L) = 0
#: for k = 4, 8, 12... at 0.25 and k even at 0.5), so the node is blind with every sensor healthy.
HELD_SENSORS = (("held_1", "held_2"), (412.5, 825.0))
#: The lock-in (0.276 Hz, V7, seen by both): 0.2 m > the closure amplitude 0.04/f = 0.145 m,
#: from 30 s, growing, holding and decaying in 30 s each: no motion from 120 s on.
HELD_EVENT = (0.276, 0.2, 30.0, 30.0, 30.0, 30.0)
#: hold_s 60 s: the minimum warm-up 2 x 90 s + the longest crossing 148.5 s + 60 s = 388.5 s
#: (engine.min_warmup_s), for a short archive
HELD_OVERRIDES = {"hold_s": 60.0}


@pytest.fixture(scope="module")
def held(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """1200 s at 10 Hz from HELD_SENSORS with HELD_EVENT, its settings (HELD_OVERRIDES and its
    sensors file), the startup layout check's warnings and one sequential replay of it."""
    from vivride_ros.catalog.tasks import SettingsSpec
    from vivride_ros.runtime import build_pipeline
    from vivride_ros.scenarios.archive import write_archive
    from vivride_ros.settings import load_node_yaml

    base = tmp_path_factory.mktemp("held")
    a = write_archive(base / "archive", duration_s=1200.0, file_s=300.0, gap_s=None, fs_hz=10.0,
                      events=(HELD_EVENT,), dead_sensor=None, sensors=HELD_SENSORS, seed=7)
    sensors = base / "sensors.yaml"
    sensors.write_text("sensors:\n" + "".join(f"  - {{id: {i}, x_m: {x}, axes: [z]}}\n"
                                              for i, x in zip(*HELD_SENSORS)))
    overrides = {**HELD_OVERRIDES, "sensors_file": str(sensors)}
    warnings = build_pipeline(load_node_yaml(None, overrides)).warnings
    rows, event_rows = _replay_rows(a.reference, overrides)
    return a, SettingsSpec(None, tuple(overrides.items())), warnings, rows, _events(rows, event_rows)


def test_a_restriction_held_while_blind_is_run_on_at_once_and_exactly(
        held: Any, cluster: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """The held path (engine.run_catalog, tasks.held_from_before). The layout is blind
    (the startup check names V4, V8, V11), so the sequential replay holds the lock-in's CLOSURE
    to the archive's end, long after the motion ended (120 s, the truth's envelope). In 300 s
    slices with a 388.5 s warm-up, slices 0-1 replay from the archive's start; slice 2 (from
    600 s) is the first whose replay begins after the motion ended (211.5 s): blind with nothing
    in force, unlike slice 1's tail, so the stitch runs it on from slice 1 ("state"); slice 3
    (from 900 s) is the same case and, its first pass done, is run on at once beside slice 2's
    run-on ("held": submitted while only slices 0-1 were final, from slice 1), not after it in
    the chain (from slice 2, once 0-2 were final). Every slice then replays from the archive's
    start: the catalogue is the sequential replay's bit for bit. The completion order is made
    deterministic (every first pass handed over in data order once done)."""
    a, spec, warnings, rows, events = held
    assert [re.search(r"observes (V\d+)", w).group(1) for w in warnings] == ["V4", "V8", "V11"]
    t0 = a.start_unix_s
    late = [r["level"] for r in rows if r["time_unix_s"] - t0 > 120.0 + 388.5]
    assert len(late) > 100 and set(late) == {"CLOSURE"}
    assert len(events) == 1 and events[0]["max_level"] == "CLOSURE"
    _complete_in_order(monkeypatch, last_to_first=False)
    run = _catalog(cluster[1], [str(a.files[0].parent.parent)], spec=spec, slice_s=300.0)
    assert run.slices == 4
    got = [(r["slice"], r["reason"], r["from_slice"], r["final_slices"]) for r in run.reruns]
    assert got == [(2, "state", 1, 2), (3, "held", 1, 2)], got
    _check_equal(run, (rows, events), exact=True)


# -- sensor clocks ---------------------------------------------------------------------------
def test_a_slice_that_settles_on_another_clock_correction_is_not_stitched(
        tmp_path: Path) -> None:
    """deck_2's clock runs 0.4 s ahead from 50 s (beyond clock_offset_bound_s 0.25: corrected),
    then 0.6 s from 250 s (0.2 s from its correction: kept, by the clock rule of
    vivride_ros/clock.py). A slice whose replay begins after 250 s corrects by 0.6 s, the
    slice before it (begun before 250 s) by 0.4 s, as the sequential replay: their signatures
    differ in the clock state (truth: the construction) at every compared step, so the stitch
    runs the slice on from its predecessor's start (the engine's rule, tested above).
    (bench/bench_catalog.py --clock-step: the whole catalogue of such an archive against the
    sequential replay.)"""
    from vivride_ros.catalog.engine import timing_of
    from vivride_ros.catalog.plan import assemble, first_full_time, slices
    from vivride_ros.catalog.tasks import (SettingsSpec, first_data_time, run_slice,
                                           same_signatures, scan_file)
    from vivride_ros.scenarios.archive import write_archive
    from vivride_ros.scenarios.synth import ClockOffset

    a = write_archive(tmp_path / "archive", duration_s=700.0, file_s=350.0, gap_s=None,
                      fs_hz=10.0, events=((0.328, 0.1, 350.0),), dead_sensor=None, seed=5,
                      faults=(ClockOffset("deck_2", 0.4, 50.0), ClockOffset("deck_2", 0.2, 250.0)))
    spec = SettingsSpec()
    scans = [scan_file(str(f), spec) for f in a.files]
    t0 = first_data_time([s.path for s in scans], None, spec, scans[0].channels)
    timing, run_gap_s = timing_of(spec, t0, 200.0, 200.0)
    arch = assemble(scans, 8.0, run_gap_s)
    specs = slices(arch, timing, [first_full_time(timing, t0, True)])
    assert len(specs) == 3 and specs[1].read_start_ns * 1e-9 - a.start_unix_s < 250.0 \
        < specs[2].read_start_ns * 1e-9 - a.start_unix_s
    prev, cur = (run_slice(specs[k], spec, scans[0].channels) for k in (1, 2))
    clock = [(sig.clocks, sig2.clocks) for sig, sig2 in zip(prev.tail, cur.head)]
    assert len(clock) == len(prev.tail) == len(cur.head) > 10
    for seq, late in clock:
        got = {k: (c_seq, c_late) for (k, c_seq, _), (_, c_late, _) in zip(seq, late)}
        assert got["deck_2"] == (400_000, 600_000), got
        assert {v for k, v in got.items() if k != "deck_2"} == {(0, 0)}
    assert not same_signatures(cur.head, prev.tail)


# -- one event per mode ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mode_switch() -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Update rows and events of one replay of bags/mode_switch."""
    rows, event_rows = _replay_rows(ROOT / "bags" / "mode_switch.mcap")
    return rows, _events(rows, event_rows)


def test_a_mode_switch_is_two_events_with_the_restriction_split(mode_switch: Any,
                                                               cluster: Any) -> None:
    """bags/mode_switch (0.276 Hz, then 0.381 Hz): two events, V7 then V9 (bridge.yaml), each
    dated by the truth's gate crossings within 30 s, overlapping while one decays and the other
    grows; the 0.381 Hz one at 0.15 m > 0.04/f is CLOSURE; the CLOSURE time over the events
    sums to the sequential replay's (from its update rows, as the README's query sums it), and
    the catalogue in 300 s slices is the sequential one."""
    from vivride_ros.scenarios.archive import gate_crossings_s

    bag = ROOT / "bags" / "mode_switch.mcap"
    truth = json.loads(bag.with_suffix(".truth.json").read_text())
    rows, events = mode_switch
    assert [e["bridge_mode_index"] for e in events] == [6, 8]  # V7 (0.276 Hz), V9 (0.381 Hz)
    t0 = 1_767_225_600.0
    for e, c in zip(events, truth["viv"]["components"]):
        f = c["frequency_breakpoints"][0][1]
        up, down = gate_crossings_s([tuple(p) for p in c["amplitude_breakpoints"]], _gate_m(f))
        assert abs(e["frequency_hz"] - f) < 0.003
        assert abs(e["start_unix_s"] - (t0 + up)) <= 30.0
        assert abs(e["end_unix_s"] - (t0 + down)) <= 30.0
        peak = max(v for _, v in c["amplitude_breakpoints"])
        assert e["peak_amplitude_m"] == pytest.approx(peak, rel=0.1)
    assert events[1]["max_level"] == "CLOSURE" and 0.15 > 0.04 / 0.381
    assert events[0]["max_level"] != "NORMAL"
    # they ran at once while the first decayed and the second grew, each the other's overlap
    over = events[0]["end_unix_s"] - events[1]["start_unix_s"]
    assert over > 0 and events[0]["overlap_s"] == events[1]["overlap_s"] == over
    t = np.array([r["time_unix_s"] for r in rows])
    dt = np.minimum(np.diff(t, append=t[-1]), 5.0)
    for level, key in (("CLOSURE", "closure_s"), ("SPEED_LIMIT", "speed_limit_s")):
        total = float(sum(d for d, r in zip(dt, rows) if r["level"] == level))
        assert sum(e[key] for e in events) == pytest.approx(total, abs=1e-9), level
    assert sum(e["closure_s"] for e in events) > 600.0
    assert all(e["closure_s"] > 100.0 for e in events)  # split, each its own share
    run = _catalog(cluster[1], [str(bag)])
    assert run.slices >= 3
    _check_equal(run, (rows, events))


# -- conflicting recordings ----------------------------------------------------------------------
def test_conflicting_recordings_are_refused_or_resolved(cluster: Any, tmp_path: Path) -> None:
    """The shipped bags all start at 2026-01-01T00:00Z: three of them together are different
    recordings of one time. The command exits 2 naming the files and the time and writes
    nothing; with --on-conflict first it catalogues the first file alone (the first given of
    files that start together; the longest here, so nothing of the others is left) and lists
    the later files' dropped spans (the time both cover: from their first log time, a 0.5 s
    block at 50 Hz logged at its last sample, to their last sample)."""
    import pyarrow.parquet as pq

    from vivride_ros.catalog.equivalence import compare

    bags = [ROOT / "bags" / f"{n}.mcap" for n in ("single_mode_lockin", "mode_switch",
                                                   "buffeting_traffic")]
    addr = cluster[0].scheduler_address
    out = tmp_path / "refused"
    proc = run(vivride_cmd("catalog", *map(str, bags), "--out", str(out), "--scheduler", addr,
                           "--quiet"), timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()
    first_line = proc.stderr.splitlines()[0]
    assert "mode_switch.mcap" in first_line and "single_mode_lockin.mcap" in first_line
    assert "2026-01-01T00:00:00.000Z" in first_line and "deck_1" in first_line
    assert "buffeting_traffic.mcap" in proc.stderr and "--on-conflict" in proc.stderr
    out = tmp_path / "first"
    proc = run(vivride_cmd("catalog", *map(str, bags), "--out", str(out), "--scheduler", addr,
                           "--quiet", "--on-conflict", "first", "--slice-s", "inf"), timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    t0 = 1_767_225_600.0
    ends = {}
    for b in bags:
        tr = json.loads(b.with_suffix(".truth.json").read_text())
        assert tr["fs_hz"] == 50.0
        ends[b.name] = t0 + tr["duration_s"] - 1 / 50.0
    dropped = {(Path(c["path"]).name, Path(c["with"]).name): (c["dropped_from_unix_s"],
                                                             c["dropped_to_unix_s"])
               for c in summary["conflicts"]}
    assert set(dropped) == {("mode_switch.mcap", "single_mode_lockin.mcap"),
                            ("buffeting_traffic.mcap", "single_mode_lockin.mcap"),
                            ("buffeting_traffic.mcap", "mode_switch.mcap")}
    for (later, earlier), (lo, hi) in dropped.items():
        assert lo == pytest.approx(t0 + 24 / 50.0, abs=1e-6)
        assert hi == pytest.approx(min(ends[later], ends[earlier]), abs=1e-6)
    # the catalogue of the first file alone: one replay of it (exact with --slice-s inf)
    rows, event_rows = _replay_rows(bags[0])
    events = _events(rows, event_rows)
    ev = pq.read_table(out / "events.parquet").to_pylist()
    for e in ev:  # (the dropped files hold none of its data)
        assert [Path(p).name for p in e["source_files"]] == ["single_mode_lockin.mcap"]
        e["source_files"] = []
    got = compare(rows, pq.read_table(out / "updates.parquet").to_pylist(), events, ev)
    assert got.exact and got.rows > 0 and got.events >= 1, got.describe()


def test_a_conflict_is_one_message_that_differs_an_overlap_is_not(
        archive: Any, cluster: Any, tmp_path: Path) -> None:
    """first_conflict on real files: the archive's overlapping sqlite3 split (the same bytes)
    and a part against itself agree; a copy of a part with one block's samples changed
    conflicts at that block's stamp and sensor (its header read back with the independent
    rosbags deserializer). The catalogue refuses the pair; skip-later and first both give the
    catalogue of the part alone, and say what they left out."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from vivride_ros.bag.mcap_io import BagWriter, read_messages
    from vivride_ros.catalog.conflicts import first_conflict
    from vivride_ros.catalog.equivalence import compare

    a, _, over = archive
    part5, part6 = str(a.files[5]), str(a.files[6])
    topics = ["/vivride/acceleration"]
    assert first_conflict(part5, str(over), topics) is None
    assert first_conflict(part6, str(over), topics) is None
    part2 = str(a.files[2])  # 300-450 s: the first lock-in
    msgs = list(read_messages(part2))
    k = len(msgs) // 2
    changed = tmp_path / "changed.mcap"
    with BagWriter(changed) as w:
        for i, m in enumerate(msgs):
            if m.topic not in w.topics:
                w.add_topic(m.topic, m.type_name)
            data = m.data if i != k else m.data[:-8] + bytes(8)  # the last sample zeroed
            w.write(m.topic, data, m.log_time_ns)
    assert first_conflict(part2, part2, topics) is None
    got = first_conflict(part2, str(changed), topics)
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(
        (ROOT / "msg_defs/vivride_msgs/msg/AccelerationBlock.msg").read_text(),
        "vivride_msgs/msg/AccelerationBlock"))
    msg = store.deserialize_cdr(msgs[k].data, "vivride_msgs/msg/AccelerationBlock")
    want = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    assert got is not None and got[1:] == ("/vivride/acceleration", msg.header.frame_id)
    assert got[0] == pytest.approx(want, abs=1e-9)
    # the catalogue: refused, or the part alone
    client = cluster[1]
    pair = [part2, str(changed)]
    refused = _catalog(client, pair, slice_s=math.inf)
    assert refused.refused and not refused.rows
    assert [(c.path, c.other) for c in refused.conflicts] == [(str(changed), part2)]
    assert refused.conflicts[0].time_unix_s == pytest.approx(want, abs=1e-9)
    alone = _catalog(client, [part2], slice_s=math.inf)
    ref = (alone.rows, _events(alone.rows, alone.event_rows))
    for policy in ("skip-later", "first"):
        res = _catalog(client, pair, slice_s=math.inf, on_conflict=policy)
        assert [r["path"] for r in res.conflict_report] == [str(changed)]
        assert len(res.archive.files) == (1 if policy == "skip-later" else 2)
        got = compare(*ref[:1], res.rows, ref[1], _events(res.rows, res.event_rows))
        assert got.exact and got.rows > 20 and got.events == 1, (policy, got.describe())


@pytest.fixture(scope="module")
def shifted(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """40 s of the sensor stack at 20 Hz (rosbags-written, tests/_sensor_stack.py) and other
    recordings of the same sensors, each with what it is by construction."""
    from _sensor_stack import SENSORS_YAML, write_stack

    base = tmp_path_factory.mktemp("shifted")
    t0 = 1_767_225_600.0  # (a multiple of the sketches' 10 s buckets: both edge cases below)

    def accel(t: np.ndarray) -> np.ndarray:  # (n, 4) vertical, gravity included
        x = 9.81 + 0.05 * np.sin(2 * np.pi * 0.33 * t)
        return np.stack([x, 1.1 * x, -x, 0.9 * x], axis=1)

    def rec(name: str, t: np.ndarray, x: np.ndarray | None = None) -> str:
        path = base / name
        write_stack(path, t + t0, accel(t) if x is None else x, "mcap")
        return str(path)

    t = np.arange(800) * 0.05  # 0 .. 39.95 s
    ref = rec("ref", t)
    changed = accel(t)
    changed[400, 0] += 0.01  # one sample of deck_1 at 20.0 s, mid-file
    gap = np.r_[t[:200], t[221:]]  # 10.0-11.0 s missing: filled by the reference, not a conflict
    t25 = np.arange(1000) * 0.04  # a re-sampled copy at 25 Hz (0 s sample equal: same bytes)
    # (name, path, the first conflicting stamp with the reference earlier, and later)
    return t0, ref, [
        ("shifted by 3 ms", rec("shift", t + 0.003), (t0 + 0.003, t0 + 0.05)),
        ("another phase (20 ms)", rec("phase", t + 0.02), (t0 + 0.02, t0 + 0.05)),
        ("re-sampled at 25 Hz", rec("resampled", t25), (t0 + 0.04, t0 + 0.05)),
        ("one sample changed", rec("changed", t, changed), (t0 + 20.0, t0 + 20.0)),
        ("a true overlap, then on", rec("overlap", np.arange(20 * 20, 60 * 20) * 0.05), None),
        ("the same with a drop-out", rec("gap", gap), None),
        ("touching: one sample shared", rec("touch", 39.95 + np.arange(200) * 0.05,
                                             accel(np.arange(200.0))), None),
    ], SENSORS_YAML


def test_a_conflict_is_any_other_sampling_of_one_time(shifted: Any, cluster: Any,
                                                      tmp_path: Path) -> None:
    """The conflict rule on the stamp clock (catalog/stamps.py) against recordings built to be,
    or not be, another sampling of the reference's time: shifted by 3 ms, another phase,
    re-sampled at 25 Hz and one changed sample conflict, at the first stamp that samples the
    reference's time differently (the construction's), either way round; a true overlap of the
    same bytes, a copy with a drop-out and a file sharing only one sample do not. The scans'
    sketches settle the shifts without reading a file again; the catalogue's conflict search
    names the shifted pair, the sensor and the time."""
    from _sensor_stack import STACK

    from vivride_ros.catalog.conflicts import first_conflict, needs_read
    from vivride_ros.catalog.engine import find_conflicts
    from vivride_ros.catalog.plan import assemble
    from vivride_ros.catalog.tasks import SettingsSpec, scan_file

    t0, ref, cases, sensors_yaml = shifted
    topics = sorted({topic for _, topic, *_ in STACK})
    for name, path, want in cases:
        for k, (earlier, later) in enumerate(((ref, path), (path, ref))):
            got = first_conflict(earlier, later, topics)
            if want is None:
                assert got is None, (name, k, got)
                continue
            assert got is not None, (name, k)
            assert got[0] == pytest.approx(want[k], abs=1e-6), (name, k, got[0] - t0)
            assert got[1:] == ("/deck_1/imu", "deck_1_imu_link"), (name, k)
    sensors = tmp_path / "sensors.yaml"
    sensors.write_text(sensors_yaml)
    spec = SettingsSpec(None, (("sensors_file", str(sensors)),))
    scans = {p: scan_file(p, spec) for p in [ref] + [c[1] for c in cases]}
    for name, path, _ in cases[:3]:  # (from the scan's one pass alone)
        assert not needs_read(scans[ref].sketch, scans[path].sketch), name
    arch = assemble([scans[ref], scans[cases[0][1]]], 8.0, 10.0)
    got = find_conflicts(cluster[1], arch, topics)
    assert [(c.path, c.other) for c in got] == [(cases[0][1], ref)]
    assert got[0].time_unix_s == pytest.approx(t0 + 0.003, abs=1e-6)
    assert "'deck_1_imu_link' on /deck_1/imu at 2026-01-01T00:00:00.003Z" in got[0].describe()


def test_the_overlap_sweep_finds_every_overlapping_pair() -> None:
    """overlapping_pairs (a sweep over the files by start) against all pairs compared directly,
    on random spans with ties, nesting and touching ends."""
    from vivride_ros.catalog.conflicts import overlapping_pairs

    rng = np.random.default_rng(2)
    pairs = 0
    for _ in range(300):
        n = int(rng.integers(0, 12))
        spans = sorted((int(a), int(a + rng.integers(0, 20))) for a in rng.integers(0, 50, n))
        want = [(i, j, max(spans[i][0], spans[j][0]), min(spans[i][1], spans[j][1]))
                for j in range(n) for i in range(j)
                if max(spans[i][0], spans[j][0]) <= min(spans[i][1], spans[j][1])]
        assert sorted(overlapping_pairs(spans)) == sorted(want), spans
        pairs += len(want)
    assert pairs > 1000


def test_the_equivalence_rule_is_the_issues_rule() -> None:
    """compare() against the rule as issue 22 states it (not against its own constants):
    events identical (boundaries to the step, levels; peak amplitude and frequency within 1e-9
    relative), every row within 1e-6 relative (1e-12 absolute near zero) with the same level,
    bit for bit only when nothing differs."""
    from vivride_ros.catalog.equivalence import compare

    rows = [{"time_unix_s": 1e9 + 5.0 * k, "full_update": True, "amplitude_m": 0.01 * (k + 1),
             "frequency_hz": 0.33, "min_speed_kmh": math.nan, "level": "NORMAL",
             "state": "quiet"} for k in range(4)]
    events = [{"event_id": 1, "start_unix_s": 1e9 + 2.5, "end_unix_s": 1e9 + 12.5,
               "max_level": "SPEED_LIMIT", "closure_s": 0.0, "peak_amplitude_m": 0.04,
               "frequency_hz": 0.33, "mean_amplitude_m": 0.03}]

    def with_row(k: int, **kw: Any) -> list[dict[str, Any]]:
        return [dict(r, **kw) if i == k else r for i, r in enumerate(rows)]

    def with_event(**kw: Any) -> list[dict[str, Any]]:
        return [dict(events[0], **kw)]

    same = compare(rows, [dict(r) for r in rows], events, [dict(e) for e in events])
    assert same.ok and same.exact
    a = rows[2]["amplitude_m"]
    cases = [  # (rows, events, the rule holds)
        (with_row(2, amplitude_m=a * (1 + 5e-7)), events, True),
        (with_row(2, amplitude_m=a * (1 + 2e-6)), events, False),
        (with_row(2, amplitude_m=-a * (1 + 5e-7)), events, False),
        (with_row(0, min_speed_kmh=0.0), events, False),  # NaN against a number
        (with_row(0, amplitude_m=0.0), with_event(), False),
        (with_row(3, level="SPEED_LIMIT"), events, False),
        (with_row(3, state="locked"), events, False),
        (with_row(1, time_unix_s=rows[1]["time_unix_s"] + 1e-6), events, False),
        (rows[:-1], events, False),
        (rows, with_event(start_unix_s=events[0]["start_unix_s"] + 5.0), False),
        (rows, with_event(end_unix_s=events[0]["end_unix_s"] - 1e-6), False),
        (rows, with_event(max_level="CLOSURE"), False),
        (rows, with_event(closure_s=5.0), False),
        (rows, with_event(peak_amplitude_m=0.04 * (1 + 5e-10)), True),
        (rows, with_event(peak_amplitude_m=0.04 * (1 + 2e-9)), False),
        (rows, with_event(frequency_hz=0.33 * (1 - 2e-9)), False),
        (rows, with_event(mean_amplitude_m=0.03 * (1 + 5e-7)), True),
        (rows, [], False),
    ]
    for i, (r, e, holds) in enumerate(cases):
        got = compare(rows, r, events, e)
        assert got.ok == holds, (i, got.describe())
        assert not got.exact, i
    near_zero = [dict(r, amplitude_m=0.0) for r in rows]
    assert compare(near_zero, [dict(r, amplitude_m=5e-13) for r in rows], events, events).ok
    assert not compare(near_zero, [dict(r, amplitude_m=1e-11) for r in rows], events, events).ok


def test_the_catalogue_reads_as_much_history_as_the_span_evidence_needs():
    """A slice's look-back (EventTracks.history_span_s) covers the slowest span the tracker's
    decision reads, also where the span evidence's floor (span_min_tau correlation times) is
    longer than the persistence curve's (persistence_slow_tau): closed form onset_min_s +
    max(taus) / (2 pi f zeta_min) + window_s."""
    from vivride_ros.catalog.steps import EventTracks
    from vivride_ros.estimation.params import TrackerParams

    for slow, floor in ((1.0, 3.0), (3.0, 1.0)):
        p = TrackerParams(persistence_slow_tau=slow, span_min_tau=floor)
        f = 0.33
        want = p.onset_min_s + max(slow, floor) / (2 * math.pi * f * p.damping_ratio_min) + p.window_s
        assert EventTracks(p).history_span_s(f) == pytest.approx(want, rel=1e-12)


def test_the_catalogue_reads_as_much_history_as_the_wind_prior_lengthens():
    """Under a persistence prior that lengthens the persistence (the wind's storm prior, time
    scale 2) the tracker keeps and reads 2 slowest spans plus a window of a track's history, so
    a slice's look-back (EventTracks.history_from_s, from the update's prior for the track's
    mode) reaches as far: closed form t - (2 (onset_min_s + max(taus) / (2 pi f zeta_min)) +
    window_s), also for a track above amplitude_on_m but below the fast amplitude the prior
    scales (2 amplitude_on_m); a prior that shortens it (a watch, 0.25) and none read one span."""
    from types import SimpleNamespace as NS

    from vivride_ros.catalog.steps import EventTracks
    from vivride_ros.estimation.evidence import PersistencePrior, PersistenceScale
    from vivride_ros.estimation.params import TrackerParams
    from vivride_ros.estimation.tracker import TrackState

    p, f, t = TrackerParams(), 0.33, 1.0e6
    span = p.onset_min_s + max(p.persistence_slow_tau, p.span_min_tau) / (
        2 * math.pi * f * p.damping_ratio_min)
    storm = PersistencePrior({0: PersistenceScale(2.0, 2.0)})
    for prior, k, a in ((storm, 2.0, 0.2), (storm, 2.0, 1.5),
                        (PersistencePrior({0: PersistenceScale(0.25)}), 1.0, 0.2), (None, 1.0, 0.2)):
        ev = EventTracks(p)
        tr = NS(track_id=1, last_seen_s=t, amplitude_m=a * p.amplitude_on_m, frequency_hz=f,
                state=TrackState.ONSET, state_name="ONSET", bridge_mode_index=0, evidence=None)
        ev.step(NS(full_update=True, time_s=t, tracks=[tr],
                   wind=None if prior is None else NS(prior=prior)))
        assert ev.history_from_s == pytest.approx(t - (k * span + p.window_s), abs=1e-6)
