"""Anemometers in the sensors file (``anemometers:``, beside ``sensors:``), validated on load.

Accepted form (``id``, ``topic``, ``x_m`` and ``azimuth_deg`` are required)::

    anemometers:
      - id: anemo_mid
        topic: /deck/anemo_mid/wind        # its own input topic
        type: geometry_msgs/msg/Vector3Stamped   # or geometry_msgs/msg/TwistStamped
                                           #   (twist.linear); default: from the graph/recording
        x_m: 825.0                         # chainage along the deck, m (0 .. bridge length)
        height_m: 12.0                     # above the deck, m (informational; default 0)
        azimuth_deg: 0.0                   # bearing of the anemometer's +x axis, clockwise
                                           #   from north, deg

Conventions: the message's vector is the air's velocity in m/s (where it blows *to*) in the
anemometer's frame, right-handed with z up, so with ``azimuth_deg: 0`` x points north and y west.
Every key is checked; an error names the file and the key (:class:`~vivride_ros.config.ConfigError`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import (ConfigError, check_unknown_keys, get_list, get_number, get_str, load_yaml,
                      require_mapping)
from ..ingest import normalize_input_type
from ..untrusted import quote

#: The anemometer message types (the wind velocity vector, m/s).
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
WIND_TYPES = (VECTOR3_STAMPED, TWIST_STAMPED)
#: Most anemometers in one sensors file (bounds rings and work per update).
MAX_ANEMOMETERS = 16
#: Longest anemometer id, characters (a /diagnostics name).
MAX_ANEMOMETER_ID_CHARS = 128
#: Highest anemometer mounting height accepted, m.
MAX_HEIGHT_M = 500.0

_KEYS = ("id", "topic", "type", "x_m", "height_m", "azimuth_deg")


@dataclass(frozen=True)
class AnemometerConfig:
    """One anemometer.

    Attributes:
        id: its name (a /diagnostics status name, distinct from every accelerometer's id).
        topic: its own input topic (every message on it is this anemometer's).
        type: :data:`VECTOR3_STAMPED`, :data:`TWIST_STAMPED`, or ``None`` (from the graph or the
            recording).
        x_m: chainage along the deck, m.
        height_m: mounting height above the deck, m.
        azimuth_deg: bearing of the anemometer's +x axis, degrees clockwise from north.
    """

    id: str
    topic: str
    x_m: float
    azimuth_deg: float
    height_m: float = 0.0
    type: str | None = None

    @property
    def short_type(self) -> str | None:
        """``Vector3Stamped`` / ``TwistStamped`` (the decoders' names), None when not known."""
        return None if self.type is None else self.type.rsplit("/", 1)[-1]


def parse_anemometers(data: Mapping[str, Any], ctx: str = "sensors.yaml",
                      sensor_ids: Sequence[str] = (), length_m: float | None = None
                      ) -> list[AnemometerConfig]:
    """The ``anemometers`` list of a sensors file mapping (empty without the key), validated.

    ``sensor_ids``: the accelerometers' ids, which an anemometer may not reuse (both are
    /diagnostics sensor names); ``length_m``: the bridge span ``x_m`` must lie in.
    """
    require_mapping(data, ctx)
    if "anemometers" not in data or data["anemometers"] is None:
        return []
    items = get_list(data, "anemometers", ctx)
    if len(items) > MAX_ANEMOMETERS:
        raise ConfigError(f"{ctx}: anemometers: lists {len(items)} anemometers, at most "
                          f"{MAX_ANEMOMETERS} are allowed")
    out: list[AnemometerConfig] = []
    ids: set[str] = set()
    topics: dict[str, str] = {}
    for i, item in enumerate(items):
        where = f"{ctx}: anemometers[{i}]"
        require_mapping(item, where)
        check_unknown_keys(item, _KEYS, where)
        aid = get_str(item, "id", where)
        if not aid.strip() or aid != aid.strip() or any(c.isspace() or c == "/" for c in aid):
            raise ConfigError(f"{where}.id: must be a non-empty name without spaces or '/', "
                              f"got {quote(aid)}")
        if len(aid) > MAX_ANEMOMETER_ID_CHARS:
            raise ConfigError(f"{where}.id: longer than {MAX_ANEMOMETER_ID_CHARS} characters")
        if aid in ids:
            raise ConfigError(f"{where}.id: duplicate anemometer id {quote(aid)}")
        if aid in sensor_ids:
            raise ConfigError(f"{where}.id: {quote(aid)} is also an accelerometer's id; give the "
                              "anemometer its own")
        ids.add(aid)
        topic = get_str(item, "topic", where)
        if not topic.strip() or topic != topic.strip() or any(c.isspace() for c in topic):
            raise ConfigError(f"{where}.topic: must be a non-empty name without spaces, "
                              f"got {quote(topic)}")
        if topic in topics:
            raise ConfigError(f"{where}.topic: {topic} is also anemometer {quote(topics[topic])}'s "
                              "topic; each anemometer needs a topic of its own")
        topics[topic] = aid
        type_name = None
        if "type" in item:
            raw = get_str(item, "type", where)
            type_name = normalize_input_type(raw)
            if type_name not in WIND_TYPES:
                raise ConfigError(f"{where}.type: must be one of {', '.join(WIND_TYPES)}, "
                                  f"got {quote(raw)}")
        x_m = get_number(item, "x_m", where, ge=0.0,
                         le=length_m if length_m is not None else None)
        height = get_number(item, "height_m", where, default=0.0, ge=0.0, le=MAX_HEIGHT_M)
        az = get_number(item, "azimuth_deg", where, ge=-360.0, le=360.0)
        out.append(AnemometerConfig(aid, topic, x_m, math.fmod(az + 360.0, 360.0), height,
                                    type_name))
    return out


def load_anemometers(path: str | Path | None, sensor_ids: Sequence[str] = (),
                     length_m: float | None = None) -> list[AnemometerConfig]:
    """The anemometers of a sensors file (None: the shipped one); errors name the file and key."""
    from ..estimation.sensors import DEFAULT_SENSORS_PATH

    p = Path(path) if path is not None else DEFAULT_SENSORS_PATH
    return parse_anemometers(load_yaml(p), str(p), sensor_ids, length_m)
