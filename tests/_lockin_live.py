"""One live run of bags/single_mode_lockin.mcap through a node, for the tests that judge one (a
helper module, not a test): `vivride play --clock --rate 40` (the 23 min event in about 35 s)
-> a sim-time node namespaced /bridge_a, its input log on -> `vivride watch --ns /bridge_a`.

tests/dashboard/test_browser.py runs it with a dashboard and a browser watching, and
tests/ros/test_node_e2e.py judges the node's advisories; in one test session (`make test`'s
second phase runs both files in one process) the play is run once and both judge the same run,
which saves one 40 s run. Run alone, each file makes its own run.
"""

from __future__ import annotations

import json
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from conftest import ROOT, interrupt, run, stop, vivride_cmd

BAG = ROOT / "bags" / "single_mode_lockin.mcap"
#: The node of the run: on sim time from the player's /clock (a node on the wall clock refuses
#: the recording's stamps, months off its clock), one bridge of several (namespaced), the
#: sensor stack publishing on a global topic.
NODE = ["node", "--ros-args", "-p", "use_sim_time:=true", "-p", "block_topic:=/vivride/acceleration",
        "-r", "__ns:=/bridge_a"]
PLAY = ["play", str(BAG), "--clock", "--rate", "40", "--wait-subscribers", "20", "--quiet"]


class Lines:
    """Reads a process's stdout lines on a thread, each with the wall time it arrived."""

    def __init__(self, p: subprocess.Popen[str]) -> None:
        self.lines: list[tuple[float, str]] = []
        self._t = threading.Thread(target=self._run, args=(p,), daemon=True)
        self._t.start()

    def _run(self, p: subprocess.Popen[str]) -> None:
        assert p.stdout is not None
        for line in p.stdout:
            self.lines.append((time.time(), line))

    def join(self, timeout: float = 10.0) -> None:
        """Wait until the process's stdout ended (every line read)."""
        self._t.join(timeout)


class LiveRun:
    """The node and its watch while they run (what :meth:`LockinLive.running` yields)."""

    def __init__(self, node: subprocess.Popen[str], watch: subprocess.Popen[str],
                 state: Path, node_input: Path) -> None:
        self.node, self.watch, self.state, self.node_input = node, watch, state, node_input
        self.watched = Lines(watch)
        self.late: subprocess.CompletedProcess[str] | None = None
        self.late_s = float("nan")

    def late_subscriber(self) -> None:
        """A subscriber that joins after the play: it must get the advisory in force at once
        (transient local); its output and the seconds it took are kept."""
        t0 = time.monotonic()
        self.late = run(vivride_cmd("watch", "--ns", "/bridge_a", "--json", "--count", "1",
                                    "--duration", "20"), timeout=40)
        self.late_s = time.monotonic() - t0


class LockinLive:
    """The session's live run (the ``lockin_live`` fixture of tests/conftest.py)."""

    def __init__(self, tmp_path_factory: pytest.TempPathFactory) -> None:
        self._tmp = tmp_path_factory
        #: What the last complete run gave (None until one ended without an error).
        self.result: dict[str, Any] | None = None

    @contextmanager
    def running(self) -> Iterator[LiveRun]:
        """Start the node and the watch; the caller plays PLAY and calls
        :meth:`LiveRun.late_subscriber` after it; both are stopped (SIGINT) when the block ends,
        and :attr:`result` is set if it ended without an error."""
        state = self._tmp.mktemp("state") / "advisory_state.json"
        node_input = self._tmp.mktemp("input") / "node_input.mcap"
        node = subprocess.Popen(vivride_cmd(*NODE, "-p", f"state_file:={state}",
                                            "-p", f"input_record_file:={node_input}"),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        watch = subprocess.Popen(vivride_cmd("watch", "--ns", "/bridge_a", "--json", "--duration", "300"),
                                 stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, bufsize=1)
        live = LiveRun(node, watch, state, node_input)
        completed = False
        try:
            yield live
            completed = True
        finally:
            interrupt(watch)  # (its stdout is the reader thread's)
            live.watched.join()
            n_log = stop(node)
        if completed and live.late is not None:
            self.result = {
                "watch": [json.loads(x) for _t, x in live.watched.lines if x.startswith("{")],
                "late": live.late, "late_s": live.late_s, "node_rc": node.returncode,
                "node_err": n_log, "state": state, "node_input": node_input}

    def get(self) -> dict[str, Any]:
        """The session's run, made now (without a browser) if none was made yet."""
        if self.result is None:
            with self.running() as live:
                time.sleep(2.0)  # the watch matched before the first advisory
                play = run(vivride_cmd(*PLAY), timeout=150)
                assert play.returncode == 0, play.stderr
                time.sleep(3.0)
                live.late_subscriber()
        assert self.result is not None
        return self.result
