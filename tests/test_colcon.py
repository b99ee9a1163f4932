"""Both packages are normal ROS 2 packages: colcon builds them, and the installed `vivride_node`
(what `ros2 run vivride_ros vivride_node` starts) runs from the colcon install alone.

The PyPI ROS wheels in .venv stand in for /opt/ros/jazzy (there is no system ROS 2 here): the
build sees them through AMENT_PREFIX_PATH/CMAKE_PREFIX_PATH, as a sourced system install would.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from conftest import ROOT, run

VENV = Path(sys.prefix)


def test_colcon_builds_both_packages_and_the_installed_node_runs(tmp_path: Path) -> None:
    ws = tmp_path / "ws"
    (ws / "src").mkdir(parents=True)
    (ws / "src" / "vivride_msgs").symlink_to(ROOT / "msg_defs" / "vivride_msgs")
    (ws / "src" / "vivride_ros").symlink_to(ROOT)
    env = {**os.environ, "AMENT_PREFIX_PATH": str(VENV), "CMAKE_PREFIX_PATH": str(VENV)}
    build = run([str(VENV / "bin" / "colcon"), "build", "--cmake-args", f"-DPython3_EXECUTABLE={VENV / 'bin' / 'python'}",
                 "-DBUILD_TESTING=OFF"], cwd=ws, env=env, timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    install = ws / "install"
    assert (install / "vivride_ros" / "share" / "ament_index" / "resource_index" / "packages" / "vivride_ros").exists()
    assert (install / "vivride_msgs" / "share" / "vivride_msgs" / "msg" / "Advisory.msg").exists()
    node = install / "vivride_ros" / "lib" / "vivride_ros" / "vivride_node"
    script = (f"export AMENT_PREFIX_PATH={VENV}\nCOLCON_CURRENT_PREFIX={install} . {install}/setup.sh\n"
              f"{node} --list-parameters | head -1\n"
              f"{install}/vivride_ros/lib/vivride_ros/vivride demo --every 600 | tail -2\n"
              f"{VENV}/bin/python -c 'import vivride_ros, vivride_msgs, vivride_ros.config as c;"
              f" print(vivride_ros.__file__); print(vivride_msgs.__file__); print(c.CONFIG_DIR)'\n")
    res = run(["bash", "-c", script], cwd=tmp_path, env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    lines = res.stdout.splitlines()
    assert lines[0].startswith("bridge_name = ")
    assert "advisories: NORMAL" in res.stdout and "CLOSURE" in res.stdout
    # The colcon install is what ran, not the source tree: code, messages and config.
    assert lines[-3].startswith(str(install / "vivride_ros"))
    assert lines[-2].startswith(str(install / "vivride_msgs"))
    assert lines[-1] == str(install / "vivride_ros" / "share" / "vivride_ros" / "config")
