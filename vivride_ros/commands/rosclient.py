"""A short-lived ROS client for the commands that talk to a running node (`vivride param`,
`vivride lifecycle`): rclpy up, one node of ours, service calls with a deadline, and every
failure as a line and an exit status instead of a traceback."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any


class ClientFault(Exception):
    """A command cannot go on: ``code`` is its exit status (1: the node refused or did not
    answer; 2: bad arguments), the message says why."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


def target_node(ns: str, node: str) -> str:
    """The absolute name of the node ``node`` in namespace ``ns`` (``/bridge_a/vivride``)."""
    ns = "/" + ns.strip("/") if ns.strip("/") else ""
    return f"{ns}/{node}"


class Session:
    """A node of ours and an executor of its own that spins it while we wait."""

    def __init__(self, node: Any) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.node = node
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)

    def wait(self, future: Any, timeout_s: float, what: str) -> Any:
        """The result of ``future`` within ``timeout_s``; no answer is a :class:`ClientFault`
        naming ``what`` was asked."""
        self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            raise ClientFault(f"{what}: no answer within {timeout_s:g} s")
        return future.result()

    def spin_until(self, done: Any, timeout_s: float) -> bool:
        """Spin until ``done()`` or ``timeout_s`` passed; ``done()``."""
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return bool(done())

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown()


@contextmanager
def session(name: str, ros_args: Sequence[str] = ()) -> Iterator[Session]:
    """rclpy initialised and a :class:`Session` of a node of ours (``name`` and the process id,
    so two clients at once do not share a name); everything shut down afterwards. Bad
    ``--ros-args`` are a :class:`ClientFault` of status 2."""
    from ..ros.env import ensure_ros_environment

    ensure_ros_environment()
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError

    try:
        rclpy.init(args=[name, *ros_args])
    except RCLError as exc:
        raise ClientFault(f"--ros-args: {' '.join(str(exc).split())[:300]}", 2) from None
    try:
        node = rclpy.create_node(f"{name}_{os.getpid()}")
        s = Session(node)
        try:
            yield s
        finally:
            s.close()
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


def check_node_name(ns: str, node: str) -> None:
    """Refuse a namespace or node name that ROS would not accept (status 2)."""
    from rclpy.validate_namespace import validate_namespace
    from rclpy.validate_node_name import validate_node_name

    for what, value, check in (("--ns", "/" + ns.strip("/"), validate_namespace),
                               ("--node", node, validate_node_name)):
        try:
            check(value)
        except Exception as exc:  # rclpy's Invalid*Exception
            raise ClientFault(f"{what} {value!r}: {' '.join(str(exc).split())[:200]}", 2) from None
