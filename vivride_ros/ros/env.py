"""Environment the PyPI ROS 2 Jazzy wheels and the generated vivride_msgs need at run time.

The wheels' ``ros_wheels_bootstrapper`` (a ``.pth`` file) re-executes the interpreter once at
start with ``LD_LIBRARY_PATH`` including ``<venv>/lib``, where ``scripts/setup.sh`` installs the
vivride_msgs libraries. What remains is ``AMENT_PREFIX_PATH``: rclpy (through the ament index)
finds message type support there, and it must include the venv. With a system ROS 2 install that
was sourced, the variables are already set and are left alone (the venv is appended, never put
first).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


class RosEnvironmentError(RuntimeError):
    """The ROS 2 runtime or the generated messages are not available."""


def _prefix_has_ament_index(prefix: str) -> bool:
    return (Path(prefix) / "share" / "ament_index" / "resource_index").is_dir()


def ensure_ros_environment() -> None:
    """Make rclpy and vivride_msgs usable from a fresh shell, without sourcing anything.

    Idempotent. Raises :class:`RosEnvironmentError` with the fix when the messages are not built.
    """
    prefix = sys.prefix
    paths = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if prefix not in paths and _prefix_has_ament_index(prefix):
        paths.append(prefix)
        os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join(paths)
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    try:
        import vivride_msgs.msg  # noqa: F401
    except ImportError as exc:
        raise RosEnvironmentError(
            f"the vivride_msgs messages are not importable ({exc}); build them with "
            "`bash scripts/setup.sh` (or `make setup`) from the project root"
        ) from None
