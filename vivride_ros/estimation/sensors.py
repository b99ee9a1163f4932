"""Deck accelerometer configuration (``config/sensors.yaml``).

Accepted form (only ``sensors``, ``id``, ``x_m`` and ``axes`` are required)::

    sensors:
      - id: deck_l4          # frame_id of the sensor's messages
        x_m: 425.0           # chainage along the deck, m (0 .. bridge length)
        axes: [z]            # axes delivered; z (vertical, positive up) is required for VIV
        fs_hz: 100.0         # optional: nominal sampling rate, Hz (20..200 typical, at most
                             #   2000); blocks at another rate are reported as a rate mismatch
        scale: 1.0           # optional: calibration factor, raw unit -> m/s^2 (e.g. 9.80665 for g)
        offset: 0.0          # optional: raw offset subtracted before scaling (raw unit)
        mode_shape: 0.707    # optional: value of the governing mode shape at the sensor
                             #   (overrides the bridge model's shape for this sensor)

Every key is checked; errors name the file and the key (:class:`vivride_ros.config.ConfigError`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vivride_ros.config import (
    CONFIG_DIR,
    ConfigError,
    check_unknown_keys,
    get_list,
    get_number,
    get_str,
    load_yaml,
    require_mapping,
)
from vivride_ros.estimation.buffer import MAX_SAMPLE_RATE_HZ
from vivride_ros.untrusted import quote

#: The shipped default sensor layout.
DEFAULT_SENSORS_PATH = CONFIG_DIR / "sensors.yaml"
#: Most sensors in one file (one node per bridge; bounds buffers and work per update).
MAX_SENSORS = 256
#: Longest sensor id, characters (it is a frame_id and a /diagnostics name).
MAX_SENSOR_ID_CHARS = 128

_ALLOWED_KEYS = ("id", "x_m", "axes", "fs_hz", "scale", "offset", "mode_shape")
_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class SensorConfig:
    """One deck accelerometer.

    Attributes:
        id: sensor id, equal to the ``frame_id`` of its messages.
        x_m: chainage along the deck, m.
        axes: axis names delivered, subset of ``x, y, z``.
        fs_hz: nominal sampling rate, Hz, or ``None`` (a running estimate from the data:
            :class:`vivride_ros.estimation.tracker.VivTracker.add_block`).
        scale: calibration factor raw unit -> m/s^2 (applied by the node's ingest).
        offset: raw offset subtracted before scaling.
        mode_shape: governing-mode shape value at the sensor, or ``None`` (use the bridge model).
    """

    id: str
    x_m: float
    axes: tuple[str, ...] = ("z",)
    fs_hz: float | None = None
    scale: float = 1.0
    offset: float = 0.0
    mode_shape: float | None = None

    def to_ms2(self, raw: Any) -> Any:
        """Convert raw samples to m/s^2: ``(raw - offset) * scale``."""
        return (raw - self.offset) * self.scale


def parse_sensors(data: Mapping[str, Any], ctx: str = "sensors.yaml") -> list[SensorConfig]:
    """Validate the mapping of a sensors file and return the sensors in file order."""
    require_mapping(data, ctx)
    check_unknown_keys(data, ("sensors",), ctx)
    items = get_list(data, "sensors", ctx)
    if not items:
        raise ConfigError(f"{ctx}: sensors: must list at least one sensor")
    if len(items) > MAX_SENSORS:
        raise ConfigError(f"{ctx}: sensors: lists {len(items)} sensors, at most {MAX_SENSORS} "
                          "are allowed (run one node per bridge)")
    out: list[SensorConfig] = []
    seen: set[str] = set()
    for i, item in enumerate(items):
        where = f"{ctx}: sensors[{i}]"
        require_mapping(item, where)
        check_unknown_keys(item, _ALLOWED_KEYS, where)
        sid = get_str(item, "id", where)
        if not sid.strip():
            raise ConfigError(f"{where}.id: must be a non-empty string")
        if len(sid) > MAX_SENSOR_ID_CHARS:
            raise ConfigError(f"{where}.id: longer than {MAX_SENSOR_ID_CHARS} characters "
                              f"({quote(sid)})")
        if sid in seen:
            raise ConfigError(f"{where}.id: duplicate sensor id {quote(sid)}")
        seen.add(sid)
        x_m = get_number(item, "x_m", where, ge=0.0)
        axes_raw = get_list(item, "axes", where)
        if not axes_raw:
            raise ConfigError(f"{where}.axes: must list at least one axis of x, y, z")
        axes: list[str] = []
        for a in axes_raw:
            if not isinstance(a, str) or a not in _AXES:
                raise ConfigError(f"{where}.axes: each axis must be one of x, y, z, got {quote(a)}")
            if a in axes:
                raise ConfigError(f"{where}.axes: axis {quote(a)} listed twice")
            axes.append(a)
        fs = None
        if "fs_hz" in item:
            fs = get_number(item, "fs_hz", where, gt=0.0, le=MAX_SAMPLE_RATE_HZ)
        scale = get_number(item, "scale", where, default=1.0)
        if scale == 0.0:
            raise ConfigError(f"{where}.scale: must be non-zero, got 0")
        offset = get_number(item, "offset", where, default=0.0)
        ms = None
        if "mode_shape" in item:
            ms = get_number(item, "mode_shape", where, ge=-10.0, le=10.0)
        out.append(SensorConfig(sid, x_m, tuple(axes), fs, scale, offset, ms))
    return out


def load_sensors(path: str | Path | None = None) -> list[SensorConfig]:
    """Load and validate a sensors file (default: the shipped ``config/sensors.yaml``)."""
    p = Path(path) if path is not None else DEFAULT_SENSORS_PATH
    return parse_sensors(load_yaml(p), str(p))


def sensors_by_id(sensors: Sequence[SensorConfig]) -> dict[str, SensorConfig]:
    """Index sensors by id (ids are unique after :func:`parse_sensors`)."""
    return {s.id: s for s in sensors}
