"""The ``vivride`` command line: one entry point, one subcommand per job.

Arguments after ``--ros-args`` are handed to rclpy untouched (``vivride node --ros-args
--params-file config/node.yaml -r __ns:=/bridge_a``). Subcommand modules are imported lazily, so
``vivride --help`` and the pure-numerical commands start fast and do not need ROS.
:func:`main` asks for a single-threaded BLAS before any subcommand loads numpy
(:mod:`vivride_ros.blas`), unless the user set the thread variables.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import __version__
from .blas import single_thread_blas

#: (subcommand module, one-line help). Each module has ``register(subparsers)``.
_COMMAND_MODULES: tuple[str, ...] = (
    "vivride_ros.commands.node",
    "vivride_ros.commands.demo",
    "vivride_ros.commands.replay",
    "vivride_ros.commands.play",
    "vivride_ros.commands.record",
    "vivride_ros.commands.watch",
    "vivride_ros.commands.dashboard",
    "vivride_ros.commands.override",
    "vivride_ros.commands.param",
    "vivride_ros.commands.lifecycle",
    "vivride_ros.commands.synth",
    "vivride_ros.commands.catalog",
    "vivride_ros.commands.lockin",
    "vivride_ros.comfort.commands",
)


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``argv`` at ``--ros-args``: (our arguments, the ROS arguments including the marker)."""
    argv = list(argv)
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        return argv[:i], argv[i:]
    return argv, []


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="vivride",
        description=(
            "Ride comfort and traffic advisories for long-span bridges in vortex-induced "
            "vibration: live ROS 2 node, MCAP replay, comfort model and scenario tools."
        ),
    )
    parser.add_argument("--version", action="version", version=f"vivride {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vivride`` console script; returns the exit status."""
    single_thread_blas()  # before build_parser imports the subcommands (and numpy)
    ours, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(ours)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    args.ros_args = ros_args
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # e.g. `vivride node --list-parameters | head`
        sys.stderr.close()
        return 0


def node_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``vivride_node`` (what ``ros2 run vivride_ros vivride_node`` starts)."""
    rest = list(sys.argv[1:] if argv is None else argv)
    return main(["node", *rest])


if __name__ == "__main__":
    sys.exit(main())
