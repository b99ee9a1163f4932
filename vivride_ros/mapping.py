"""What the topic / frame_id mapping did over a run (pure, no ROS): the samples each sensor
used, the input that matched no sensor, and the sensors that got nothing, with the key of the
sensors file to fix.

``vivride replay`` and ``vivride catalog`` print :meth:`MappingSummary.lines` on stderr after the
run and write :meth:`MappingSummary.to_json` (the catalogue: into summary.json); with
``--strict`` any fault (:attr:`MappingSummary.faults`) is exit status 1. The counts come from
the :class:`~vivride_ros.ingest.InputMap` the live node uses too (its /diagnostics carry the same
counters), so a mapping mistake is named the same way live and offline.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .ingest import InputMap
from .untrusted import quote

#: (topic, frame_id) pairs and sensors listed in the text (all are counted).
MAX_LISTED = 16


@dataclass(frozen=True)
class MappingCounts:
    """Mapping counters of a run, or of a stretch of it (differences of two snapshots add up
    over a catalogue's slices to those of one sequential replay)."""

    #: sensor id -> samples that reached its window (after the ingest checks)
    samples: Mapping[str, int] = field(default_factory=dict)
    #: sensor id -> samples the mapping gave it (before the checks)
    routed: Mapping[str, int] = field(default_factory=dict)
    #: (topic, frame_id) -> messages that matched no sensor (the first pairs seen)
    unmatched: Mapping[tuple[str, str], int] = field(default_factory=dict)
    #: every message that matched no sensor (also those beyond the pairs remembered)
    unmatched_messages: int = 0

    def _combine(self, other: MappingCounts, sign: int) -> MappingCounts:
        def merged(a: Mapping[Any, int], b: Mapping[Any, int]) -> dict[Any, int]:
            out = dict(a)
            for k, v in b.items():
                out[k] = out.get(k, 0) + sign * v
            return out
        return MappingCounts(merged(self.samples, other.samples), merged(self.routed, other.routed),
                             {k: v for k, v in merged(self.unmatched, other.unmatched).items() if v},
                             self.unmatched_messages + sign * other.unmatched_messages)

    def __add__(self, other: MappingCounts) -> MappingCounts:
        return self._combine(other, 1)

    def __sub__(self, other: MappingCounts) -> MappingCounts:
        return self._combine(other, -1)


def mapping_counts(inputs: InputMap, sensor_health: Sequence[Any]) -> MappingCounts:
    """The counters now: ``inputs`` (the pipeline's InputMap) and the ``sensor_health`` of its
    latest full update (:class:`~vivride_ros.pipeline.SensorHealthView`: ``values["samples"]``
    counts the samples a sensor took, cumulatively)."""
    used = {h.sensor_id: int(h.values.get("samples", 0)) for h in sensor_health}
    return MappingCounts({sid: used.get(sid, 0) for sid in inputs.sensor_ids}, dict(inputs.routed),
                         dict(inputs.unmatched), inputs.unmatched_messages)


@dataclass(frozen=True)
class MappingSummary:
    """The mapping of a run, judged: ``faults`` are the unmatched input and the sensors
    without data, each with what to fix."""

    counts: MappingCounts
    #: one text per fault: input that matched no sensor, a sensor that got no data
    faults: tuple[str, ...]
    #: sensor id -> why it got no data and the key to fix
    no_data: Mapping[str, str]

    def lines(self, quiet: bool = False) -> list[str]:
        """The text for stderr: the samples used per sensor (left out when ``quiet`` and there
        is no fault), then one ``warning:`` line per fault."""
        out = []
        if self.faults or not quiet:
            used = ", ".join(f"{quote(k, 40)[1:-1]} {v}" for k, v in
                             list(self.counts.samples.items())[:MAX_LISTED * 4])
            out.append(f"mapping: samples used per sensor: {used or 'no sensor'}")
        out += [f"mapping: warning: {f}" for f in self.faults]
        return out

    def to_json(self) -> dict[str, Any]:
        c = self.counts
        return {"samples_per_sensor": dict(c.samples), "routed_samples_per_sensor": dict(c.routed),
                "unmatched": [{"topic": t, "frame_id": f, "messages": n}
                              for (t, f), n in sorted(c.unmatched.items(), key=lambda kv: -kv[1])],
                "unmatched_messages": c.unmatched_messages,
                "sensors_without_data": dict(self.no_data), "faults": list(self.faults)}


def _name(text: str) -> str:
    return quote(text, 80)


def summarize(counts: MappingCounts, inputs: InputMap, present_topics: Collection[str] | None = None,
              unread_topics: Sequence[str] = ()) -> MappingSummary:
    """Judge ``counts`` against the mapping of ``inputs`` (the configured sensors and topics).

    ``present_topics``: the input topics the recording holds (None: not known); ``unread_topics``:
    accelerometer topics in it that no sensor reads (named as a possible typo in ``topic``).
    """
    faults: list[str] = []
    pairs = sorted(counts.unmatched.items(), key=lambda kv: -kv[1])
    for (topic, frame), n in pairs[:MAX_LISTED]:
        faults.append(f"{n} message(s) on {_name(topic)} with frame_id {_name(frame)} matched no "
                      "sensor (the `frame_id` or `topic` of a sensor in the sensors file?)")
    rest = counts.unmatched_messages - sum(n for _k, n in pairs[:MAX_LISTED])
    if rest > 0:
        faults.append(f"{rest} more message(s) matched no sensor (on other topics / frame_ids)")
    seen_frames: dict[str, list[str]] = {}
    for (topic, frame), _n in pairs:
        seen_frames.setdefault(topic, []).append(frame)
    no_data: dict[str, str] = {}
    for sid in inputs.sensor_ids:
        if counts.samples.get(sid, 0) > 0:
            continue
        no_data[sid] = _why_no_data(sid, counts, inputs, present_topics, unread_topics, seen_frames)
    for sid, why in list(no_data.items())[:MAX_LISTED]:
        faults.append(f"sensor {_name(sid)} got no data: {why}")
    if len(no_data) > MAX_LISTED:
        faults.append(f"and {len(no_data) - MAX_LISTED} more sensor(s) without data")
    return MappingSummary(counts, tuple(faults), no_data)


def _why_no_data(sid: str, counts: MappingCounts, inputs: InputMap,
                 present: Collection[str] | None, unread: Sequence[str],
                 seen_frames: Mapping[str, list[str]]) -> str:
    """Why sensor ``sid`` got nothing, and the key to fix."""
    routed = counts.routed.get(sid, 0)
    if routed:
        return (f"{routed} sample(s) reached it, none usable (refused: see the warnings on "
                "input above); not a mapping fault")
    entries = [e for e in inputs.topics.values() if any(s.id == sid for s in e.sensors)]
    sensor = next(s for e in entries for s in e.sensors if s.id == sid) if entries else None
    topics = [e.topic for e in entries]
    own = sensor is not None and sensor.topic is not None
    want = sensor.match_frame_id if sensor is not None else sid
    elsewhere = [t for t, frames in seen_frames.items() if want in frames and t not in topics]
    if elsewhere:
        return (f"messages with its frame_id {_name(want)} are on {_name(elsewhere[0])}, which it "
                f"does not read (fix its `topic` in the sensors file)")
    if present is not None and not any(t in present for t in topics):
        where = f"its topic {_name(topics[0])} is" if own else \
            f"its topics {', '.join(_name(t) for t in topics)} are"
        hint = f"; accelerometer topic(s) no sensor reads: {', '.join(unread)}" if unread else ""
        key = "fix its `topic`" if own else "give it its own `topic`"
        return f"{where} not among the recording's input topics ({key} in the sensors file){hint}"
    if own and any(e.sole is sensor for e in entries):
        return (f"its topic {_name(topics[0])} (any frame_id) gave it no message (check its "
                "`topic` and `type` in the sensors file)")
    frames = sorted({f for t in topics for f in seen_frames.get(t, [])})
    other = f"; frame_id(s) there that matched no sensor: {', '.join(_name(f) for f in frames)}" \
        if frames else ""
    return (f"no message on {', '.join(_name(t) for t in topics)} carries its frame_id "
            f"{_name(want)} (set `frame_id` in the sensors file to the one its messages carry, "
            f"or give it its own `topic`){other}")
