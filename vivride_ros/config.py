"""Loading and validating YAML configuration with errors that name the offending key.

Every loader in the project uses these helpers so that a user who mistypes a value in
``config/*.yaml`` gets ``ConfigError: config/vehicles.yaml: vehicles.sedan.m_s: must be > 0, got -3``
instead of a traceback from deep inside the numerics.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from .untrusted import FileRefused, load_yaml_text, quote, read_regular

#: Largest configuration file read, bytes (the shipped ones are < 10 kB).
MAX_CONFIG_BYTES = 1 << 20


def _find_config_dir() -> Path:
    """``config/`` at the project root (source tree, editable install), else the ament share
    directory of an installed package (``<prefix>/share/vivride_ros/config``, colcon install)."""
    here = Path(__file__).resolve().parent.parent / "config"
    if here.is_dir():
        return here
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        cand = Path(prefix) / "share" / "vivride_ros" / "config"
        if prefix and cand.is_dir():
            return cand
    return here


#: The directory holding the shipped configuration (``config/``; see :func:`_find_config_dir`).
CONFIG_DIR = _find_config_dir()


class ConfigError(ValueError):
    """A configuration file or value is invalid; the message names the file and the key."""


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping.

    Raises :class:`ConfigError` naming the file when it is missing, unreadable, not a regular
    file, larger than :data:`MAX_CONFIG_BYTES`, not valid YAML (duplicate keys, nesting and alias
    expansion beyond the limits of :mod:`vivride_ros.untrusted` included) or not a mapping.
    """
    p = Path(path)
    try:
        raw = read_regular(p, MAX_CONFIG_BYTES)
    except FileRefused as exc:
        raise ConfigError(f"cannot read configuration file: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read configuration file: {exc.strerror or exc}") from None
    try:
        data = load_yaml_text(raw, max_bytes=MAX_CONFIG_BYTES)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {_short(exc)}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: top level must be a mapping, got {type(data).__name__}")
    return data


def _short(exc: Exception, limit: int = 300) -> str:
    """An exception's text, cut to ``limit`` characters (a parser may quote a long line)."""
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[:limit] + "..."


def _where(ctx: str, key: str) -> str:
    return f"{ctx}.{key}" if ctx else key


def require_mapping(data: Any, ctx: str) -> Mapping[str, Any]:
    """Return ``data`` if it is a mapping, else raise naming ``ctx``."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{ctx}: must be a mapping, got {type(data).__name__}")
    return data


def get_number(
    data: Mapping[str, Any],
    key: str,
    ctx: str = "",
    *,
    default: float | None = None,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
) -> float:
    """Fetch a finite real number ``data[key]`` and check its range.

    ``ctx`` is the dotted path of ``data`` (e.g. ``"vehicles.sedan"``) used in error messages.
    A missing key returns ``default`` when one is given, else raises.
    """
    where = _where(ctx, key)
    if key not in data:
        if default is None:
            raise ConfigError(f"{where}: required key is missing")
        return float(default)
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: must be a number, got {quote(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{where}: must be finite, got {value!r}")
    if gt is not None and not value > gt:
        raise ConfigError(f"{where}: must be > {gt}, got {value:g}")
    if ge is not None and not value >= ge:
        raise ConfigError(f"{where}: must be >= {ge}, got {value:g}")
    if lt is not None and not value < lt:
        raise ConfigError(f"{where}: must be < {lt}, got {value:g}")
    if le is not None and not value <= le:
        raise ConfigError(f"{where}: must be <= {le}, got {value:g}")
    return value


def get_str(
    data: Mapping[str, Any],
    key: str,
    ctx: str = "",
    *,
    default: str | None = None,
    choices: Sequence[str] | None = None,
) -> str:
    """Fetch a string ``data[key]``, optionally restricted to ``choices``."""
    where = _where(ctx, key)
    if key not in data:
        if default is None:
            raise ConfigError(f"{where}: required key is missing")
        return default
    value = data[key]
    if not isinstance(value, str):
        raise ConfigError(f"{where}: must be a string, got {quote(value)}")
    if choices is not None and value not in choices:
        raise ConfigError(f"{where}: must be one of {', '.join(choices)}, got {quote(value)}")
    return value


def get_list(data: Mapping[str, Any], key: str, ctx: str = "", *, default: list | None = None) -> list:
    """Fetch a list ``data[key]``."""
    where = _where(ctx, key)
    if key not in data:
        if default is None:
            raise ConfigError(f"{where}: required key is missing")
        return list(default)
    value = data[key]
    if not isinstance(value, list):
        raise ConfigError(f"{where}: must be a list, got {type(value).__name__}")
    return value


def check_unknown_keys(data: Mapping[str, Any], allowed: Sequence[str], ctx: str) -> None:
    """Raise if ``data`` holds a key not in ``allowed`` (catches typos such as ``x_mm``)."""
    unknown = sorted((k for k in data if k not in allowed), key=str)
    if unknown:
        names = ", ".join(k if isinstance(k, str) and len(k) <= 40 else quote(k)
                          for k in unknown[:5])
        more = f" (and {len(unknown) - 5} more)" if len(unknown) > 5 else ""
        raise ConfigError(f"{ctx}: unknown key(s) {names}{more}; allowed: {', '.join(allowed)}")
