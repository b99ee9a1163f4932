"""Which input message belongs to which deck sensor: the topic / frame_id mapping (pure, no ROS).

The live node and ``vivride replay`` build one :class:`InputMap` from the sensors file and the
node's default input topics, and route every message through :meth:`InputMap.route`, so both read
the same topics and attribute the same messages to the same sensors.

Rules (``config/sensors.yaml``, README "Configuration files"):

* A sensor with its own ``topic`` is read from that topic only; one without is read from the
  default input topics (``block_topic`` for AccelerationBlock, ``imu_topic`` for Imu), as
  before these keys existed.
* On a topic shared by several sensors (the default topics, or a ``topic`` named by several),
  ``header.frame_id`` selects the sensor: its ``frame_id`` key, else its id.
* On a topic that belongs to one sensor alone and whose ``frame_id`` is not configured, every
  message is that sensor's, whatever its frame_id (a driver's ``deck_a_imu_link``).
* A topic's message type comes from the sensors' ``type`` key, the default topic's type, or else
  from the graph (live) or the recording (offline).

Messages that match no sensor are counted per topic and frame_id; :meth:`InputMap.unmatched_text`
names them and the configured ids, for the replay's error and the node's /diagnostics.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from .config import ConfigError
from .estimation.sensors import ACCEL_STAMPED, ACCELERATION_BLOCK, IMU, INPUT_TYPES, SensorConfig

__all__ = ["ACCELERATION_BLOCK", "IMU", "ACCEL_STAMPED", "INPUT_TYPES", "InputTopic", "InputMap",
           "resolve_topic", "normalize_input_type"]

#: Distinct unmatched (topic, frame_id) pairs remembered (all are counted).
MAX_UNMATCHED_NAMES = 16


def resolve_topic(name: str, namespace: str = "/") -> str:
    """The absolute name of ``name`` in ``namespace``, as rcl resolves it (``~`` not supported)."""
    if name.startswith("/"):
        return name
    ns = namespace if namespace.startswith("/") else "/" + namespace
    return ns.rstrip("/") + "/" + name


def normalize_input_type(name: str) -> str:
    """``pkg/Type`` -> ``pkg/msg/Type`` (legacy names in old recordings and graphs)."""
    parts = name.strip().split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name.strip()


@dataclass
class InputTopic:
    """One input topic: its message type (None: not known yet) and the sensors it carries."""

    topic: str
    type_name: str | None
    sensors: list[SensorConfig] = field(default_factory=list)
    by_frame_id: dict[str, SensorConfig] = field(default_factory=dict)
    #: The one sensor of a topic of its own without a configured frame_id: takes any frame_id.
    sole: SensorConfig | None = None


class InputMap:
    """The node's input topics and the (topic, frame_id) -> sensor mapping.

    ``default_topics`` maps the default input topics (those of the sensors without ``topic``) to
    their type (None: any input type, taken from the graph or the recording); ``resolve`` turns a
    configured name into the absolute one (the node's namespace). Raises :class:`ConfigError`
    when two sensors claim the same topic and frame_id or a topic gets two types.
    """

    def __init__(self, sensors: Sequence[SensorConfig], default_topics: Mapping[str, str | None],
                 resolve: Callable[[str], str] = resolve_topic) -> None:
        self.sensor_ids = [s.id for s in sensors]
        self.topics: dict[str, InputTopic] = {}
        defaults = {resolve(t): ty for t, ty in default_topics.items()}
        for s in sensors:
            if s.topic is not None:
                self._add(resolve(s.topic), s.type, s)
            else:
                for topic, ty in defaults.items():
                    if s.type is not None and ty is not None and s.type != ty:
                        continue  # e.g. an Imu sensor is not looked for on the block topic
                    self._add(topic, s.type or ty, s)
        for entry in self.topics.values():
            if len(entry.sensors) == 1 and entry.sensors[0].frame_id is None and \
                    entry.sensors[0].topic is not None:
                entry.sole = entry.sensors[0]
        self.matched_messages = 0
        self.matched_samples = 0
        self.unmatched_messages = 0
        self.unmatched_samples = 0
        self.unmatched: dict[tuple[str, str], int] = {}
        #: sensor id -> samples routed to it (before the ingest checks)
        self.routed: dict[str, int] = dict.fromkeys(self.sensor_ids, 0)

    def _add(self, topic: str, type_name: str | None, s: SensorConfig) -> None:
        entry = self.topics.get(topic)
        if entry is None:
            entry = self.topics[topic] = InputTopic(topic, type_name)
        elif type_name is not None:
            if entry.type_name is not None and entry.type_name != type_name:
                raise ConfigError(f"sensors: topic {topic} is given two types, {entry.type_name} "
                                  f"and {type_name} (sensor {s.id!r})")
            entry.type_name = type_name
        other = entry.by_frame_id.get(s.match_frame_id)
        if other is not None:
            raise ConfigError(f"sensors: sensors {other.id!r} and {s.id!r} both read topic {topic} "
                              f"with frame_id {s.match_frame_id!r}; give them a `frame_id` each")
        entry.by_frame_id[s.match_frame_id] = s
        entry.sensors.append(s)

    # -- routing --------------------------------------------------------------------------------
    def set_type(self, topic: str, type_name: str) -> None:
        """Record the type found for a topic whose type was not configured (graph or recording)."""
        entry = self.topics[topic]
        if entry.type_name is None:
            entry.type_name = type_name

    def route(self, topic: str, frame_id: str, samples: int = 1, messages: int = 1,
              ) -> SensorConfig | None:
        """The sensor that ``messages`` messages (``samples`` samples) on ``topic`` with
        ``frame_id`` belong to, or None; both outcomes are counted."""
        entry = self.topics.get(topic)
        s = None
        if entry is not None:
            s = entry.sole or entry.by_frame_id.get(frame_id)
        if s is None:
            self.unmatched_messages += messages
            self.unmatched_samples += samples
            key = (topic, frame_id)
            if key in self.unmatched or len(self.unmatched) < MAX_UNMATCHED_NAMES:
                self.unmatched[key] = self.unmatched.get(key, 0) + messages
            return None
        self.matched_messages += messages
        self.matched_samples += samples
        self.routed[s.id] += samples
        return s

    # -- reporting ------------------------------------------------------------------------------
    def counters(self) -> dict[str, int]:
        """Input counters in messages and samples (for /diagnostics)."""
        return {"input_messages": self.matched_messages, "input_samples": self.matched_samples,
                "unmatched_messages": self.unmatched_messages,
                "unmatched_samples": self.unmatched_samples}

    def describe_topics(self) -> str:
        """``/t (type) -> ids`` for every input topic (the node's start-up log)."""
        parts = []
        for entry in self.topics.values():
            ids = ", ".join(s.id for s in entry.sensors)
            parts.append(f"{entry.topic} ({entry.type_name or 'type from the graph'}): {ids}")
        return "; ".join(parts)

    def unmatched_text(self, extra_topics: Sequence[str] = ()) -> str:
        """What was seen and matched no sensor, the ids configured, and which keys map them.

        ``extra_topics``: accelerometer topics present (in the recording or the graph) that no
        sensor reads, named too.
        """
        seen: dict[str, list[str]] = {}
        for (topic, frame), _n in self.unmatched.items():
            seen.setdefault(topic, []).append(frame)
        parts = []
        if seen:
            named = "; ".join(f"{t}: frame_id {', '.join(repr(f) for f in fr)}"
                              for t, fr in seen.items())
            parts.append(f"{self.unmatched_messages} message(s) ({self.unmatched_samples} "
                         f"sample(s)) matched no configured sensor ({named})")
        if extra_topics:
            parts.append(f"accelerometer topic(s) no sensor reads: {', '.join(extra_topics)}")
        parts.append(f"configured sensor ids: {', '.join(self.sensor_ids)}, read from "
                     f"{', '.join(self.topics) or 'no topic'}")
        parts.append("map the data to the sensors with the `topic` and `frame_id` keys of the "
                     "sensors file (README: Configuration files, sensors.yaml)")
        return "; ".join(parts)
