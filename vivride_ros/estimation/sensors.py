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
        topic: /deck_l4/imu  # optional: the sensor's own input topic (default: the node's
                             #   block_topic / imu_topic, shared by the sensors without one)
        frame_id: deck_l4_imu_link  # optional: header.frame_id of its messages (default: the id;
                             #   on a topic of its own without frame_id, any frame_id matches)
        type: sensor_msgs/msg/Imu  # optional: sensor_msgs/msg/Imu, geometry_msgs/msg/AccelStamped
                             #   or vivride_msgs/msg/AccelerationBlock (default: from the graph
                             #   or the recording)
        vertical_axis: z     # optional: the axis that points up (x, y or z; default z)
        vertical_sign: 1     # optional: -1 for a sensor mounted upside down (default 1)
        gravity: true        # optional: whether its messages carry gravity, so that the vertical
                             #   axis is checked against it (default: yes for sensor_msgs/Imu and
                             #   AccelStamped, no for AccelerationBlock; false for a driver that
                             #   removes gravity). See vivride_ros.estimation.gravity.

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

_ALLOWED_KEYS = ("id", "x_m", "axes", "fs_hz", "scale", "offset", "mode_shape", "topic",
                 "frame_id", "type", "vertical_axis", "vertical_sign", "gravity")
_AXES = ("x", "y", "z")
#: Input message types a sensor can deliver (``type``).
ACCELERATION_BLOCK = "vivride_msgs/msg/AccelerationBlock"
IMU = "sensor_msgs/msg/Imu"
ACCEL_STAMPED = "geometry_msgs/msg/AccelStamped"
INPUT_TYPES = (ACCELERATION_BLOCK, IMU, ACCEL_STAMPED)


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
        topic: the sensor's own input topic, or ``None`` (the node's default input topics).
        frame_id: ``header.frame_id`` of its messages as configured, or ``None`` (see
            :attr:`match_frame_id`).
        type: its message type (one of :data:`INPUT_TYPES`), or ``None`` (from the graph/bag).
        vertical_axis: the axis that points up, ``x``, ``y`` or ``z``.
        vertical_sign: +1, or -1 for a sensor mounted upside down (applied by :meth:`to_ms2`).
        gravity: its messages carry gravity (the vertical axis is checked against it,
            :mod:`vivride_ros.estimation.gravity`): True, False, or ``None`` (by message type:
            sensor_msgs/Imu and AccelStamped yes, AccelerationBlock no).
    """

    id: str
    x_m: float
    axes: tuple[str, ...] = ("z",)
    fs_hz: float | None = None
    scale: float = 1.0
    offset: float = 0.0
    mode_shape: float | None = None
    topic: str | None = None
    frame_id: str | None = None
    type: str | None = None
    vertical_axis: str = "z"
    vertical_sign: float = 1.0
    gravity: bool | None = None

    def checks_gravity(self, vector: bool) -> bool:
        """Whether its messages are checked against gravity: ``vector`` messages (Imu,
        AccelStamped) unless ``gravity: false``, blocks only with ``gravity: true``."""
        return self.gravity is not False if vector else self.gravity is True

    @property
    def match_frame_id(self) -> str:
        """The frame_id its messages carry: ``frame_id`` if configured, else the id."""
        return self.frame_id if self.frame_id is not None else self.id

    def to_ms2(self, raw: Any) -> Any:
        """Raw vertical-axis samples -> upward acceleration, m/s^2: ``(raw - offset) * scale * sign``."""
        return (raw - self.offset) * (self.scale * self.vertical_sign)


def parse_sensors(data: Mapping[str, Any], ctx: str = "sensors.yaml") -> list[SensorConfig]:
    """Validate the mapping of a sensors file and return the sensors in file order."""
    require_mapping(data, ctx)
    # (``anemometers``, beside them, is the wind room's: vivride_ros.wind.config)
    check_unknown_keys(data, ("sensors", "anemometers"), ctx)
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
        routing = _routing_keys(item, where, tuple(axes))
        out.append(SensorConfig(sid, x_m, tuple(axes), fs, scale, offset, ms, **routing))
    return out


def _routing_keys(item: Mapping[str, Any], where: str, axes: tuple[str, ...]) -> dict[str, Any]:
    """``topic``, ``frame_id``, ``type``, ``vertical_axis``, ``vertical_sign`` of one sensor, checked."""
    out: dict[str, Any] = {}
    for key in ("topic", "frame_id"):
        if key in item:
            value = get_str(item, key, where)
            if not value.strip() or value != value.strip() or any(c.isspace() for c in value):
                raise ConfigError(f"{where}.{key}: must be a non-empty name without spaces, got {value!r}")
            out[key] = value
    if "type" in item:
        raw = get_str(item, "type", where)
        parts = raw.strip().split("/")
        name = "/".join([parts[0], "msg", parts[1]]) if len(parts) == 2 else raw.strip()
        if name not in INPUT_TYPES:
            raise ConfigError(f"{where}.type: must be one of {', '.join(INPUT_TYPES)}, got {raw!r}")
        if name == ACCEL_STAMPED and "topic" not in item:
            raise ConfigError(f"{where}.type: {ACCEL_STAMPED} needs the sensor's own `topic` "
                              "(the node's default input topics carry AccelerationBlock and Imu)")
        out["type"] = name
    axis = get_str(item, "vertical_axis", where, default="z", choices=_AXES)
    if axis not in axes:
        raise ConfigError(f"{where}.vertical_axis: {axis!r} is not among the sensor's axes "
                          f"{list(axes)}")
    out["vertical_axis"] = axis
    sign = get_number(item, "vertical_sign", where, default=1.0)
    if sign not in (1.0, -1.0):
        raise ConfigError(f"{where}.vertical_sign: must be 1 or -1, got {sign:g}")
    out["vertical_sign"] = sign
    if "gravity" in item:
        g = item["gravity"]
        if not isinstance(g, bool):
            raise ConfigError(f"{where}.gravity: must be true or false, got {quote(g)}")
        out["gravity"] = g
    return out


def load_sensors(path: str | Path | None = None) -> list[SensorConfig]:
    """Load and validate a sensors file (default: the shipped ``config/sensors.yaml``)."""
    p = Path(path) if path is not None else DEFAULT_SENSORS_PATH
    return parse_sensors(load_yaml(p), str(p))


def sensors_by_id(sensors: Sequence[SensorConfig]) -> dict[str, SensorConfig]:
    """Index sensors by id (ids are unique after :func:`parse_sensors`)."""
    return {s.id: s for s in sensors}
