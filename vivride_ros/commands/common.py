"""Helpers shared by the subcommands: settings options and error reporting."""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

from ..config import ConfigError
from ..settings import Settings, load_node_yaml
from ..timefmt import TimeZone, parse_timezone
from ..untrusted import quote


def add_settings_options(p: argparse.ArgumentParser) -> None:
    """--params, --sensors, --bridge, --comfort-method: the node's settings, offline."""
    p.add_argument("--params", metavar="NODE_YAML", default=None,
                   help="node parameters file (default: config/node.yaml), as for --params-file")
    p.add_argument("--sensors", metavar="FILE", default=None,
                   help="sensors YAML (overrides the parameter sensors_file)")
    p.add_argument("--bridge", metavar="FILE", default=None,
                   help="bridge YAML (overrides the parameter bridge_file)")
    p.add_argument("--comfort-method", choices=("table", "simulate"), default=None,
                   help="comfort model (overrides the parameter comfort_method)")


def settings_from_args(args: argparse.Namespace, **extra: Any) -> Settings:
    """Load the node settings with the command-line overrides."""
    overrides: dict[str, Any] = dict(extra)
    if getattr(args, "sensors", None):
        overrides["sensors_file"] = args.sensors
    if getattr(args, "bridge", None):
        overrides["bridge_file"] = args.bridge
    if getattr(args, "comfort_method", None):
        overrides["comfort_method"] = args.comfort_method
    return load_node_yaml(getattr(args, "params", None), overrides)


_NS = re.compile(r"^/?([A-Za-z_][A-Za-z0-9_]*)(/[A-Za-z_][A-Za-z0-9_]*)*/?$")


def ros_namespace(text: str) -> str:
    """argparse type of --ns: a ROS namespace ("" and "/" are the root), else exit 2 naming it
    (rclpy would end in a traceback)."""
    if text.strip() in ("", "/"):
        return "/"
    if not _NS.match(text.strip()):
        raise argparse.ArgumentTypeError(
            f"not a ROS namespace: {quote(text, 60)} (letters, digits and _, separated by /, e.g. /bridge_a)")
    return text.strip()


def _timezone(text: str) -> TimeZone:
    try:
        return parse_timezone(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_time_options(p: argparse.ArgumentParser) -> None:
    """--local / --timezone ZONE: the zone of the times printed for people (default UTC)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--local", action="store_true",
                   help="show times in this machine's time zone (default: UTC)")
    g.add_argument("--timezone", type=_timezone, default=None, metavar="ZONE",
                   help="show times in this IANA time zone, e.g. Europe/Oslo (default: UTC)")


def time_zone_from_args(args: argparse.Namespace) -> TimeZone:
    """The zone chosen by :func:`add_time_options` (ValueError when --local cannot be named)."""
    if getattr(args, "local", False):
        return parse_timezone("local")
    return getattr(args, "timezone", None) or parse_timezone(None)


def fail(prog: str, message: str, code: int = 2) -> int:
    """Print ``prog: error: message`` to stderr and return ``code``."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code


#: Lines printed about skipped channels (a crafted file can name thousands).
MAX_LISTED = 20


def listed(items: dict[str, str]) -> list[tuple[str, str]]:
    """The first :data:`MAX_LISTED` (name, why) pairs, sorted, each cut to a readable length;
    a last pair says how many more there were."""
    out = [(quote(k, 80)[1:-1], quote(v, 300)[1:-1]) for k, v in sorted(items.items())[:MAX_LISTED]]
    if len(items) > MAX_LISTED:
        out.append(("...", f"and {len(items) - MAX_LISTED} more"))
    return out


def config_error(prog: str, exc: ConfigError) -> int:
    return fail(prog, f"invalid configuration: {exc}")
