"""Test-wide isolation for ROS 2: a private DDS domain per test run, localhost-only discovery,
field type checks on, the environment the generated messages need, and one BLAS thread as in
the node (:mod:`vivride_ros.blas`)."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from vivride_ros.blas import single_thread_blas

single_thread_blas()  # as the `vivride` command line does; before numpy loads

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"

# A domain id of our own per test run (0..101 are valid for Fast DDS on Linux); tests running
# at the same time on one machine then do not see each other's topics.
# Under pytest-xdist (scripts/test.sh's first phase) the workers share the controller's process id
# and each takes its own id beside it.
_worker = os.environ.get("PYTEST_XDIST_WORKER", "")
if _worker.startswith("gw") and _worker[2:].isdigit():
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + (os.getppid() % 25) * 4 + int(_worker[2:]) % 4))
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_PYTHON_CHECK_FIELDS"] = "1"
os.environ.setdefault("MPLBACKEND", "Agg")

# Tests that run live nodes, players, browsers or servers and judge them against the wall clock.
# `make test` (scripts/test.sh) runs them after the others, one at a time, so that no other test
# takes the cores they are timed on; every other test may run beside another.
ALONE = ("tests/ros/", "tests/dashboard/test_browser", "tests/dashboard/test_review.py",
         "tests/dashboard/test_server.py",
         "tests/bag/test_play_record.py", "tests/bag/test_input_log.py",
         "tests/hostile/test_node_hostile.py")
# A test in those files that judges nothing against the wall clock (a command or a node that
# refuses its arguments and exits, in-process checks) is marked `beside`: it runs in the first
# phase, beside the others.


# The longest files (minutes each: a clean-clone set-up, a colcon build, the shape check's
# recordings, the catalogue on Dask; then the files of 20-40 s) first, so that the parallel phase
# does not end on one of them (scripts/test.sh keeps this order: --no-loadscope-reorder).
LONGEST_FIRST = ("tests/test_setup.py", "tests/test_shape_check.py", "tests/test_colcon.py",
                 "tests/test_catalog.py", "tests/wind/test_lockin_map.py",
                 "tests/estimation/test_false_alarms.py", "tests/test_crossing_decision.py",
                 "tests/test_coverage.py")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    def rank(item: pytest.Item) -> int:
        rel = item.path.relative_to(ROOT).as_posix()
        return LONGEST_FIRST.index(rel) if rel in LONGEST_FIRST else len(LONGEST_FIRST)

    items.sort(key=rank)  # stable: the order within each file and among the others is kept
    for item in items:
        if (item.path.relative_to(ROOT).as_posix().startswith(ALONE)
                and item.get_closest_marker("beside") is None):
            item.add_marker(pytest.mark.alone)


@pytest.fixture(scope="session")
def ros_env() -> None:
    """rclpy and vivride_msgs importable (skips nothing: a missing build is an error)."""
    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()


@pytest.fixture
def ros_context(ros_env: None) -> Iterator[object]:
    """A private, initialised rclpy Context (rclpy's own tests do this), shut down afterwards."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)


@pytest.fixture(scope="session")
def lockin_live(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    """The session's live run of bags/single_mode_lockin.mcap through a node (tests/_lockin_live.py):
    made once for tests/dashboard/test_browser.py and tests/ros/test_node_e2e.py."""
    from _lockin_live import LockinLive

    return LockinLive(tmp_path_factory)


def vivride_cmd(*args: str) -> list[str]:
    """The console script of this venv, as a user would call it."""
    return [str(Path(sys.executable).parent / "vivride"), *args]


def run(cmd: list[str], timeout: float = 120, **kw: object) -> subprocess.CompletedProcess[str]:
    """Run a subprocess with a hard timeout (a hung rclpy process can ignore SIGTERM), in a
    process group of its own: on a timeout (or an interrupt) the whole group is killed, so that
    no grandchild (a cmake build under `make demo`, a node under a shell) outlives the test and
    loads the tests after it. Raises :class:`subprocess.TimeoutExpired` as subprocess.run does."""
    import signal

    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,  # type: ignore[call-overload]
                          start_new_session=True, **kw) as p:
        try:
            out, err = p.communicate(timeout=timeout)
        except BaseException:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.communicate()
            raise
    return subprocess.CompletedProcess(cmd, p.returncode, out, err)


def interrupt(p: subprocess.Popen[str], timeout: float = 20) -> None:
    """Stop a process by SIGINT (kill it if it hangs) without reading its output (a thread of
    the caller's may be reading it)."""
    import signal

    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        p.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(timeout=10)


def stop(p: subprocess.Popen[str], timeout: float = 20) -> str:
    """Stop a process started with text pipes by SIGINT (kill it if it hangs): its output."""
    import signal

    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate(timeout=10)
    return out + err


@pytest.fixture
def shared_data() -> Path:
    """../shared/data beside the project root (real recordings; never copied into the project)."""
    if not SHARED_DATA.is_dir():
        pytest.fail(f"shared data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def bergsoysund():
    """``(sensor names, positions_m (10, 3), vertical acceleration m/s^2 (13112, 10))`` of the
    real 10 Hz Bergsoysund ambient record in ../shared/data; its 6S/6N pair is all NaN."""
    import numpy as np

    path = SHARED_DATA / "bergsoysund_2014-11-16_ambient_10hz.npz"
    if not path.exists():
        pytest.skip(f"real data not found at {path}")
    d = np.load(path)
    return [str(s) for s in d["sensor_names"]], d["positions_m"], d["accel_g"][:, :, 2] * 9.80665


def expected_level_at(truth: dict, t_rel_s: float) -> str:
    """The truth sidecar's expected advisory level at ``t_rel_s`` s into the recording."""
    for seg in truth["expected_levels"]:
        if seg["t_start_s"] <= t_rel_s < seg["t_end_s"]:
            return seg["level"]
    return "ANY"


def levels_against_truth(outputs: list, truth: dict) -> list[tuple[float, object, str]]:
    """(t_rel_s, advisory in force, expected level) for every pipeline output with an advisory
    at a time the truth sidecar expects a definite level (ANY times are left out)."""
    t0 = truth["start_unix_s"]
    rows = []
    for out in outputs:
        want = expected_level_at(truth, out.time_s - t0)
        if want != "ANY" and out.advisory is not None:
            rows.append((out.time_s - t0, out.advisory, want))
    return rows
