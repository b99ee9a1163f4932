"""A ROS 2 session for the play and record commands: a private rclpy context, one node, one
single-threaded executor, and SIGINT/SIGTERM turned into a stop request instead of a traceback.

rclpy's own signal handling is switched off (``SignalHandlerOptions.NO``): the commands must
finish their work (close the recording, print the summary) when asked to stop, and a second
signal while they do stops the finishing early.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import FrameType
from typing import Any, Callable


@dataclass
class Session:
    """What :func:`ros_session` hands out: the node, its executor and the stop flags."""

    node: Any
    executor: Any
    context: Any
    stop: threading.Event = field(default_factory=threading.Event)
    #: Set by a second signal: give up finishing (the recording is still closed).
    hurry: threading.Event = field(default_factory=threading.Event)
    signal_name: str = ""


@contextmanager
def ros_session(node_name: str, ros_args: Sequence[str] = ()) -> Iterator[Session]:
    """Initialise rclpy with ``ros_args`` (``--ros-args ...``), create ``node_name``; clean up."""
    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.context.Context()
    rclpy.init(args=[sys.argv[0] if sys.argv else "vivride", *ros_args], context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    node = executor = None
    previous: dict[int, Any] = {}
    try:
        node = rclpy.create_node(node_name, context=context, enable_rosout=False,
                                 start_parameter_services=False)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        session = Session(node, executor, context)

        def on_signal(signum: int, _frame: FrameType | None) -> None:
            if session.stop.is_set():
                session.hurry.set()
            session.signal_name = signal.Signals(signum).name
            session.stop.set()

        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, on_signal)
        yield session
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)


def drain(sub: Any, handle: Callable[[Any, Any], None], raw: bool, limit: int) -> None:
    """Take up to ``limit`` messages already queued on subscription ``sub`` and ``handle`` each
    as (message, info), straight from its handle.

    rclpy's executor costs a few hundred microseconds per callback; taking what is queued from
    within a callback keeps a subscriber up with a fast publisher. (Without the handle's
    ``take_message`` the executor delivers them one by one, only slower.)
    """
    take = getattr(getattr(sub, "handle", None), "take_message", None)
    if take is None:
        return
    for _ in range(limit):
        with sub.handle:
            got = take(sub.msg_type, raw)
        if got is None:
            return
        handle(got[0], got[1])
