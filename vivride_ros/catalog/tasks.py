"""The catalogue's tasks, as they run on a Dask worker: scan one file, replay one slice.

Every task is a plain function of picklable arguments that reads the files by path (a cluster
needs a shared file system) and returns plain data (lists, dicts, numpy arrays), so a task lost
with its worker is simply run again elsewhere with the same result.
"""

from __future__ import annotations

import hashlib
import heapq
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from ..bag.storage import (BagMessage, BagReadError, MessageBatch, ReadReport, list_channels,
                           read_batches, read_messages)
from ..ingest import ACCELERATION_BLOCK, INPUT_TYPES, InputMap, resolve_topic
from ..mapping import MappingCounts, mapping_counts
from ..pipeline import MINOR_CRITICALITY, PipelineOutput
from ..replay import NoAccelerometerData, input_channels, replay, wind_channels
from ..runtime import Runtime, build_pipeline, default_input_topics
from ..settings import Settings, load_node_yaml
from .stamps import Sketcher, StreamSketch
from .steps import EventTracks, StepRecorder, exact_time, row_of  # noqa: F401 (row_of: API)
from ..wind.tables import WindSamples


@dataclass(frozen=True)
class SettingsSpec:
    """How a worker loads the node settings: the ``--params`` file and the overrides (file
    paths made absolute by the caller; the files must be on the shared file system)."""

    params: str | None = None
    overrides: tuple[tuple[str, Any], ...] = ()

    def load(self) -> Settings:
        return load_node_yaml(self.params, dict(self.overrides))


_SETTINGS: dict[SettingsSpec, Settings] = {}


def settings_of(spec: SettingsSpec) -> Settings:
    """The settings of ``spec``, loaded once per worker process."""
    if spec not in _SETTINGS:
        _SETTINGS[spec] = spec.load()
    return _SETTINGS[spec]


def fresh_runtime(spec: SettingsSpec) -> Runtime:
    """A new pipeline (fresh state) built from ``spec``."""
    return build_pipeline(settings_of(spec))


_SENSORS: dict[SettingsSpec, list[Any]] = {}


def sensors_of(spec: SettingsSpec) -> list[Any]:
    """The configured sensors of ``spec``, loaded once per worker process."""
    if spec not in _SENSORS:
        _SENSORS[spec] = fresh_runtime(spec).sensors
    return _SENSORS[spec]


_WIND: dict[SettingsSpec, Any] = {}


def wind_of(spec: SettingsSpec) -> Any:
    """The wind branch of ``spec``'s pipeline (None: no anemometers), built once per worker
    process: its anemometer topics and frames (nothing of its state is used)."""
    if spec not in _WIND:
        _WIND[spec] = fresh_runtime(spec).pipeline.wind
    return _WIND[spec]


# -- scanning ------------------------------------------------------------------------------------
@dataclass
class FileScan:
    """What one file holds: its input messages' log-time range and a digest of them, or why it
    cannot be used (``status``: ok, damaged (truncated or damaged: its readable part is used),
    truncated (nothing readable before the cut), foreign (no input channel), empty,
    unreadable)."""

    path: str
    status: str
    reason: str = ""
    first_ns: int = 0
    last_ns: int = 0
    messages: int = 0
    digest: str = ""
    topics: dict[str, int] = field(default_factory=dict)
    channels: list[Any] = field(default_factory=list)  # ChannelInfo of the input channels
    #: each sensor's messages on the stamp clock (catalog.stamps: the conflict rule's input)
    sketch: dict[tuple[str, str], StreamSketch] = field(default_factory=dict)

    @property
    def usable(self) -> bool:
        return self.status in ("ok", "damaged")


def scan_file(path: str, spec: SettingsSpec) -> FileScan:
    """Scan ``path``: its input channels (the node's topics and types), the log-time range of
    their messages, a digest of them (topic, log time, bytes) and, in the same pass, each
    sensor's sketch on the stamp clock (:mod:`.stamps`). Never raises for a bad file."""
    try:
        settings = settings_of(spec)
        inputs = InputMap(sensors_of(spec), default_input_topics(settings), resolve_topic)
        report = ReadReport()
        channels = list_channels(path, report=report)
        used, wrong = input_channels(channels, inputs)
        if used:  # the anemometers' channels go with the deck data (never alone: foreign)
            used += wind_channels(channels, wind_of(spec))[0]
        if not used and (report.truncated or report.error):
            return FileScan(path, "truncated" if report.truncated else "unreadable",
                            f"{report.error or 'truncated'}; nothing usable in it")
        if not used:
            held = ", ".join(f"{c.topic} ({c.type_name})" for c in channels[:8]) or "no channels"
            why = "; ".join(f"{t}: {w}" for t, w in wrong.items())
            return FileScan(path, "foreign", "no input channel of the configured sensors"
                            f"{' (' + why + ')' if why else ''}; it holds: {held}")
        h = hashlib.blake2b(digest_size=16)
        first = last = 0
        n = 0
        topics: dict[str, int] = {}
        sketcher = Sketcher()
        for msg in read_messages(path, topics=[c.topic for c in used], report=report):
            sketcher.add(msg.topic, msg.data, msg.log_time_ns)
            if n == 0:
                first = msg.log_time_ns
            last = max(last, msg.log_time_ns)
            n += 1
            topics[msg.topic] = topics.get(msg.topic, 0) + 1
            h.update(len(msg.topic).to_bytes(4, "little"))
            h.update(msg.topic.encode())
            h.update(msg.log_time_ns.to_bytes(8, "little", signed=True))
            h.update(len(msg.data).to_bytes(4, "little"))
            h.update(msg.data)  # (all bytes: a checksum's collision must not make a duplicate)
        if n == 0:
            return FileScan(path, "empty", "no input message", channels=used)
        status, reason = "ok", ""
        if report.truncated or report.error:
            status, reason = "damaged", f"{report.error or 'truncated'} (its readable part is used)"
        return FileScan(path, status, reason, first, last, n, h.hexdigest(), topics, used,
                        sketcher.sketches())
    except (BagReadError, NoAccelerometerData, OSError, ValueError) as exc:
        return FileScan(path, "unreadable", str(exc)[:500])
    except Exception as exc:  # noqa: BLE001 - a crafted file must not stop the archive
        return FileScan(path, "unreadable", f"{type(exc).__name__}: {str(exc)[:400]}")


def sketch_of(scan: FileScan) -> dict[tuple[str, str], StreamSketch]:
    """A scan's sketches (a task: they stay on the cluster for the conflict check)."""
    return scan.sketch


def without_sketch(scan: FileScan) -> FileScan:
    """A scan without its sketches (what the client gathers: its memory does not grow with
    the archive's sketches)."""
    return replace(scan, sketch={})


# -- the merged message stream -------------------------------------------------------------------
#: Log-time spans of files left out of the stream: (path, from_ns, to_ns), both ends included.
Drops = tuple[tuple[str, int, int], ...]


def _dropped_spans(drops: Drops, path: str) -> list[tuple[int, int]]:
    return [(a, b) for p, a, b in drops if p == path]


def merged_messages(paths: Sequence[str], topics: Iterable[str], start_ns: int | None,
                    end_ns: int | None, drops: Drops = ()) -> Iterator[BagMessage]:
    """The messages of ``topics`` of the files ``paths`` as one stream in log-time order, with
    ``start_ns <= log_time < end_ns`` (None: open), each message once: a message repeated in
    overlapping files (same topic, log time and bytes, compared in full) is passed on only the
    first time. A file's messages logged within one of its ``drops`` spans are left out."""
    wanted = list(topics)

    def one(p: str) -> Iterator[tuple[int, int, BagMessage]]:
        spans = _dropped_spans(drops, p)
        for m in read_messages(p, topics=wanted, report=ReadReport()):
            if start_ns is not None and m.log_time_ns < start_ns:
                continue
            if end_ns is not None and m.log_time_ns >= end_ns:
                break
            if any(a <= m.log_time_ns <= b for a, b in spans):
                continue
            yield m.log_time_ns, 0, m

    streams = [((t, i, m) for t, _, m in one(p)) for i, p in enumerate(paths)]
    seen_t: int | None = None
    seen: set[tuple[str, bytes]] = set()  # (the messages of one log time: bounded)
    for t, _, m in heapq.merge(*streams, key=lambda x: (x[0], x[1])):
        if t != seen_t:
            seen_t, seen = t, set()
        key = (m.topic, bytes(m.data))  # the bytes themselves: no checksum collision drops one
        if key in seen:
            continue  # the same message from an overlapping file
        seen.add(key)
        yield m


def _bounded(p: str, wanted: list[str], start_ns: int | None,
             end_ns: int | None, drops: Drops = ()) -> Iterator[BagMessage | MessageBatch]:
    """``read_batches`` of one file with :func:`merged_messages`' bounds: messages logged before
    ``start_ns`` left out, the file's stream ended at its first message logged at or after
    ``end_ns``, messages logged in one of the file's ``drops`` spans left out."""
    spans = _dropped_spans(drops, p)
    for item in read_batches(p, topics=wanted, report=ReadReport()):
        if type(item) is not MessageBatch:
            if start_ns is not None and item.log_time_ns < start_ns:
                continue
            if end_ns is not None and item.log_time_ns >= end_ns:
                return
            if any(a <= item.log_time_ns <= b for a, b in spans):
                continue
            yield item
            continue
        t = item.log_time_ns
        stop = len(t)
        if end_ns is not None:
            over = t >= end_ns
            if over.any():
                stop = int(np.argmax(over))
        keep: Any = slice(0, stop) if start_ns is None else np.flatnonzero(t[:stop] >= start_ns)
        whole = start_ns is None and stop == len(t)
        if spans:
            idx = np.arange(stop)[keep]
            out = np.zeros(len(idx), dtype=bool)
            for a, b in spans:
                out |= (t[idx] >= a) & (t[idx] <= b)
            if out.any():
                keep, whole = idx[~out], False
        b = item if whole else _rows_of(item, keep)
        if len(b.log_time_ns):
            yield b
        if stop < len(t):
            return


def _rows_of(b: MessageBatch, sel: Any) -> MessageBatch:
    return MessageBatch(b.topic, b.type_name, b.log_time_ns[sel], b.publish_time_ns[sel],
                        b.data[sel])


class _Head:
    """One file's stream in :func:`merged_batches`: its current item and the position in it."""

    __slots__ = ("items", "index", "item", "pos")

    def __init__(self, items: Iterator[Any], index: int) -> None:
        self.items, self.index, self.item, self.pos = items, index, None, 0
        self.next()

    def next(self) -> None:
        self.item, self.pos = next(self.items, None), 0

    def time(self) -> int:
        it = self.item
        return it.log_time_ns if type(it) is not MessageBatch else int(it.log_time_ns[self.pos])


def merged_batches(paths: Sequence[str], topics: Iterable[str], start_ns: int | None,
                   end_ns: int | None, drops: Drops = ()) -> Iterator[BagMessage | MessageBatch]:
    """:func:`merged_messages` with MCAP chunks of uniform messages as
    :class:`~vivride_ros.bag.storage.MessageBatch` arrays (the replay's fast path): the same
    messages in the same order (the merge takes from the stream whose next message has the
    smallest (log time, file index), as far as that stays the smallest), each once (the
    duplicates of one log time found by their bytes, all of a batch's rows at once)."""
    wanted = list(topics)
    heads = [h for h in (_Head(_bounded(p, wanted, start_ns, end_ns, drops), i)
                         for i, p in enumerate(paths)) if h.item is not None]
    seen_t: int | None = None
    seen: set[tuple[str, bytes]] = set()
    while heads:
        h = min(heads, key=lambda x: (x.time(), x.index))
        others = [(x.time(), x.index) for x in heads if x is not h]
        bound = min(others) if others else None
        it = h.item
        if type(it) is not MessageBatch:
            piece: Any = it
            h.next()
        else:
            t = it.log_time_ns[h.pos:]
            n = len(t)
            if bound is not None:
                after = (t > bound[0]) | ((t == bound[0]) & (h.index > bound[1]))
                if after.any():
                    n = max(1, int(np.argmax(after)))
            piece = it if (h.pos == 0 and n == len(it.log_time_ns)) else _rows_of(
                it, slice(h.pos, h.pos + n))
            h.pos += n
            if h.pos >= len(it.log_time_ns):
                h.next()
        if h.item is None:
            heads.remove(h)
        # each message once per log time (the bytes themselves)
        if type(piece) is not MessageBatch:
            if piece.log_time_ns != seen_t:
                seen_t, seen = piece.log_time_ns, set()
            key = (piece.topic, bytes(piece.data))
            if key not in seen:
                seen.add(key)
                yield piece
            continue
        tt = piece.log_time_ns
        prev = np.empty(len(tt), dtype=bool)
        prev[0] = seen_t is not None and int(tt[0]) == seen_t
        prev[1:] = tt[1:] == tt[:-1]
        if prev.any():
            keep = np.ones(len(tt), dtype=bool)
            run = np.cumsum(~prev)  # a run of one log time, numbered from 0 (continued) or 1
            rows = np.ascontiguousarray(piece.data)
            both = np.empty((len(tt), 8 + rows.shape[1]), dtype=np.uint8)
            both[:, :8] = run.astype(">u8").view(np.uint8).reshape(-1, 8)
            both[:, 8:] = rows
            _, first = np.unique(both.view(np.dtype((np.void, both.shape[1]))).ravel(),
                                 return_index=True)
            if len(first) < len(tt):  # a message repeated within a run of one log time
                keep[:] = False
                keep[first] = True
            for i in np.flatnonzero(run == 0):  # continuing the last log time emitted
                if (piece.topic, rows[i].tobytes()) in seen:
                    keep[i] = False
            # what stays seen: the last run's messages (and those before the piece if it
            # continued them)
            last = np.flatnonzero((run == run[-1]) & keep)
            if run[-1] != 0 or int(tt[-1]) != seen_t:
                seen = set()
            seen_t = int(tt[-1])
            seen.update((piece.topic, rows[i].tobytes()) for i in last)
            if not keep.all():
                piece = _rows_of(piece, np.flatnonzero(keep))
                if not len(piece.log_time_ns):
                    continue
        else:
            seen_t = int(tt[-1])
            seen = {(piece.topic, piece.data[-1].tobytes())}
        yield piece


# -- one slice -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class SliceSpec:
    """One task: replay ``files`` from ``read_start_ns`` to ``read_end_ns`` (log time) and keep
    the steps with ``keep_start_s <= time < keep_end_s``; ``first_full_s`` + k * ``full_every_s``
    are the sequential replay's full-update times where the slice begins (None: the archive's
    start, where the natural schedule is the sequential one). The signatures of the steps in
    [keep_start_s, head_end_s) and [keep_end_s, tail_end_s) are returned for the stitch."""

    index: int
    files: tuple[str, ...]
    read_start_ns: int | None
    read_end_ns: int | None
    keep_start_s: float
    keep_end_s: float
    head_end_s: float
    tail_end_s: float
    first_full_s: float | None
    full_every_s: float
    baseline_t0_s: float
    warmup_s: float
    #: (path, from_ns, to_ns): log-time spans of files left out (``--on-conflict first``)
    drops: tuple[tuple[str, int, int], ...] = ()


@dataclass
class SliceResult:
    """A slice's kept update rows and event rows and the signatures of its head and tail
    steps."""

    index: int
    rows: list[dict[str, Any]]
    head: list[StepSignature]  # signatures of the steps in [keep_start_s, head_end_s)
    tail: list[StepSignature]  # signatures of the steps in [keep_end_s, tail_end_s)
    sensor_ok_steps: dict[str, int]
    full_steps: int
    warmup_s: float
    pid: int = 0
    elapsed_s: float = 0.0  # the task's wall time on its worker
    data_s: float = 0.0  # data time replayed (warm-up included)
    event_rows: list[dict[str, Any]] = field(default_factory=list)  # kept (steps.EventTracks)
    cpu_s: float = 0.0  # the task's CPU time on its worker (a shared machine's wall time is not)
    #: the earliest time its kept steps may read track history from that the slice's replay may
    #: not hold (steps.EventTracks.history_from_s; None: none)
    history_from_s: float | None = None
    #: the mapping counters of the kept stretch (between the full updates before keep_start_s
    #: and before keep_end_s: the slices' add up to the sequential replay's)
    mapping: MappingCounts = field(default_factory=MappingCounts)


def _key(d: Any) -> tuple[Any, ...] | None:
    """A decision's level and band (what the hold compares)."""
    if d is None:
        return None
    return (int(d.level), float(d.min_speed_kmh), float(d.max_speed_kmh))


def _content(d: Any) -> tuple[Any, ...] | None:
    """A decision's level, band and the estimate behind it."""
    if d is None:
        return None
    return (*_key(d), float(d.frequency_hz), float(d.amplitude_m),  # type: ignore[misc]
            float(d.time_to_closure_s), float(d.time_to_comfort_limit_s))


class StepSignature(NamedTuple):
    """One step's :func:`signature`, by name (a tuple: :func:`same_signatures` compares it
    field by field, floats within :data:`SIGNATURE_REL_TOL`, everything else exactly; times are
    integer µs). Fields that hold several values are tuples in a fixed order."""

    #: the step's time, s (compared exactly) and kind
    time_s: float
    full_update: bool
    is_viv: bool
    stale: bool
    evidence: bool
    #: whether the node is blind (it cannot relax the advisory), and since when (µs) under a
    #: precautionary ``blind_policy`` (None with ``hold``)
    blind: bool
    blind_since_us: int | None
    #: the step's decision and the advisory in force (:func:`_content`: level, band, frequency,
    #: amplitude, forecasts; None: none)
    decision: tuple[Any, ...] | None
    advisory: tuple[Any, ...] | None
    #: per track, sorted: (state, onset µs, frequency Hz, amplitude m, mode index, the
    #: catalogue's :meth:`~vivride_ros.catalog.steps.EventTracks.state_of`)
    tracks: tuple[tuple[Any, ...], ...]
    #: the advisory hold's memory (:meth:`~vivride_ros.advisory.AdvisoryHold.memory`): whether
    #: the next fresh decision restarts it, the oldest decision that still decides something,
    #: and the later ones as (time µs, decision)
    hold_resume: bool
    hold_first: tuple[Any, ...] | None
    hold_recent: tuple[tuple[int, tuple[Any, ...] | None], ...]
    #: the components that could restrict traffic (criticality >= MINOR_CRITICALITY), sorted:
    #: (frequency Hz, amplitude of now m, its 1-sigma m, growth m/s, time µs, growing for s)
    components: tuple[tuple[Any, ...], ...]
    #: the nowcast's choices (:meth:`~vivride_ros.estimation.nowcast.Nowcaster.choices`)
    nowcast: tuple[Any, ...]
    #: the sensors' clock corrections (:meth:`~vivride_ros.clock.ClockOffsets.memory`)
    clocks: tuple[Any, ...]


def signature(out: PipelineOutput, rt: Runtime, events: EventTracks | None = None) -> StepSignature:
    """Everything of a step that later steps depend on and that a warm-up could get wrong:
    step time and kind, decision and advisory (level, band, estimate), VIV state, every track's
    state, onset time, frequency, amplitude and mode (not its id, which counts from the start)
    and, with ``events`` (fed this step already), the catalogue's gate run and open event of
    the track (:meth:`~vivride_ros.catalog.steps.EventTracks.state_of`), the components that
    could restrict traffic, whether the node is blind (and since when, for a precautionary
    ``blind_policy``), the advisory hold's memory (not ``since``, which only dates the
    advisory) and the nowcast's choices (:meth:`~vivride_ros.estimation.nowcast.Nowcaster.
    choices`: components, fits, hysteresis, cadence phase) and the sensors' clock corrections
    (:meth:`~vivride_ros.clock.ClockOffsets.memory`). Times are integer µs (compared
    exactly, not within the float tolerance). Two runs whose signatures agree
    (:func:`same_signatures`) over the comparison stretch have converged."""
    resume, held = rt.pipeline.hold.memory()
    recent = list(held)
    # a head entry followed by one of the same level and band decides nothing the second does
    # not (it only dates a run of equal decisions): drop it, so that equal states compare equal
    while len(recent) > 1 and _key(recent[0][1]) == _key(recent[1][1]):
        recent.pop(0)
    tracks = tuple(sorted((int(t.state), exact_time(t.event_start_s), float(t.frequency_hz),
                           float(t.amplitude_m), int(t.bridge_mode_index),
                           events.state_of(t, float(out.time_s)) if events is not None else ())
                          for t in out.tracks))
    # the components that could restrict traffic (the decision reads them). The minor ones'
    # amplitudes of now follow the nowcast's choices (compared below), but also the tracks'
    # hints and 1-sigma, whose Kalman memory a warm-up reproduces only to ~1e-4 at 100 Hz:
    # compared, they would make nearly every quiet slice run on.
    comps = tuple(sorted((float(c.now.frequency_hz), float(c.now.amplitude_m),
                          float(c.now.amplitude_std_m), float(c.now.growth_rate_m_s),
                          exact_time(c.now.time_s), float(c.growing_for_s))
                         for c in out.components if c.criticality >= MINOR_CRITICALITY))
    # blind: the advisory cannot relax (and, with a precautionary blind_policy, since when)
    blind = (out.blind, exact_time(out.blind_since_s) if rt.settings["blind_policy"] != "hold"
             else None)
    # the sensors' clock corrections (clock.ClockOffsets.memory): a correction is kept while
    # the offset stays within the bound of it, so a replay begun after a clock moved by less
    # corrects by another amount and aligns the samples otherwise; the changes the estimator
    # window's samples may still be looked up against
    p = rt.pipeline.tracker.params
    clocks = rt.pipeline.clocks.memory(float(out.time_s) - p.window_s - 2 * p.update_period_s)
    return StepSignature(
        time_s=float(out.time_s), full_update=out.full_update, is_viv=out.is_viv,
        stale=out.stale, evidence=out.evidence, blind=blind[0], blind_since_us=blind[1],
        decision=_content(out.decision), advisory=_content(out.advisory), tracks=tracks,
        hold_resume=resume, hold_first=_content(recent[0][1]) if recent else None,
        hold_recent=tuple((exact_time(t), _content(d)) for t, d in recent[1:]),
        components=comps, nowcast=rt.pipeline.nowcast.choices(), clocks=clocks)


def held_from_before(head: Sequence[StepSignature]) -> bool:
    """A slice's first kept step (its :func:`signature`) is blind with no advisory in force: a
    blind node cannot relax, so the sequential replay may still hold a restriction decided
    before this slice's replay began (issue 22: the bench archive, blind throughout, holds the
    CLOSURE of a lock-in to its end, and 3 of its 8 slices ran on for it). Only a scheduling
    hint (:func:`~vivride_ros.catalog.engine.run_catalog` runs such a slice on at once, beside
    its predecessor's run-on): a run-on is exact whatever the hint says."""
    return bool(head) and bool(head[0].blind) and head[0].advisory is None


#: Relative tolerance of the stitch's float comparison: the estimator's sums are not
#: bit-identical after a warm-up at every rate (a last-digit difference, 1e-16 relative, was seen
#: at 100 Hz), so floats agree when within this of each other; times are compared exactly.
SIGNATURE_REL_TOL = 1e-6


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b or math.isclose(a, b, rel_tol=SIGNATURE_REL_TOL, abs_tol=1e-300)
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def same_signatures(a: Sequence[StepSignature], b: Sequence[StepSignature]) -> bool:
    """Two runs' signatures agree: the same steps at the same times (exactly), the same states,
    levels and bands, floats within :data:`SIGNATURE_REL_TOL`."""
    return len(a) == len(b) and all(x.time_s == y.time_s and _same(x, y) for x, y in zip(a, b))


#: Block layouts :meth:`_BaselineSamples.batch` looks up per batch (more: one by one).
_BASELINE_LAYOUTS = 64


class _BaselineSamples:
    """The vertical acceleration of each sensor, for the 10-minute rule (message -> sensor as
    the node maps it, through an InputMap of its own so the pipeline's counters stay as they
    are)."""

    def __init__(self, rt: Runtime) -> None:
        self.inputs = InputMap(rt.sensors, default_input_topics(rt.settings), resolve_topic)
        self.t: dict[str, list[np.ndarray]] = {}
        self.x: dict[str, list[np.ndarray]] = {}
        self.fs: dict[str, float] = {}
        self._route: dict[tuple[str, str], Any] = {}  # (topic, frame_id) -> sensor or None
        #: the anemometers' samples, for the 10-minute wind beside the rule (issue 25)
        self.wind = WindSamples(rt.pipeline.wind)

    def _sensor(self, topic: str, frame_id: str) -> Any:
        key = (topic, frame_id)
        if key not in self._route:
            if len(self._route) > 4096:
                self._route.clear()
            self._route[key] = self.inputs.route(topic, frame_id)
        return self._route[key]

    def message(self, msg: BagMessage) -> None:
        from ..bag.cdr_fast import CdrError, decode_acceleration_block, decode_imu, decode_accel_stamped

        try:
            if msg.type_name == ACCELERATION_BLOCK:
                b = decode_acceleration_block(msg.data)
                s = self._sensor(msg.topic, b.frame_id)
                if s is None or s.vertical_axis not in b.axis_names or b.sample_rate_hz <= 0:
                    return
                col = b.samples[:, b.axis_names.index(s.vertical_axis)]
                fs = float(b.sample_rate_hz)
                self.fs.setdefault(s.id, fs)
                self.t.setdefault(s.id, []).append(b.stamp_ns * 1e-9 + np.arange(col.size) / fs)
                self.x.setdefault(s.id, []).append(s.to_ms2(col.astype(float)))
            elif msg.type_name in INPUT_TYPES:
                dec = decode_imu if msg.type_name.endswith("Imu") else decode_accel_stamped
                f = dec(msg.data)
                s = self._sensor(msg.topic, f.frame_id)
                if s is None:
                    return
                a = {"x": f.ax, "y": f.ay, "z": f.az}[s.vertical_axis]
                self.t.setdefault(s.id, []).append(np.array([f.stamp_ns * 1e-9]))
                self.x.setdefault(s.id, []).append(s.to_ms2(np.array([a], dtype=float)))
        except (CdrError, ValueError, IndexError):
            return  # the pipeline counts it

    def item(self, item: BagMessage | MessageBatch) -> None:
        """One message, or a batch of them (:meth:`batch`)."""
        if self.wind.take(item.topic, item.type_name,
                          item.data if type(item) is MessageBatch else [item.data]):
            return
        if type(item) is MessageBatch:
            self.batch(item)
        else:
            self.message(item)

    def batch(self, b: MessageBatch) -> None:
        """The messages of a batch, with the samples :meth:`message` takes from each in turn:
        the rows of one learned block layout, or a chunk of good vector messages, at once
        (the same floating-point operations on the same values); a sensor with rows of two
        layouts in the batch, and every row not judged at once, one by one."""
        from ..bag.cdr_fast import BlockLayoutCache, CdrError, decode_vector_rows

        rows = b.data
        n = len(rows)
        one = np.ones(n, dtype=bool)  # rows still to take one by one
        groups: list[tuple[int, Any, Any, np.ndarray, np.ndarray]] = []  # rows of one sensor
        if b.type_name == ACCELERATION_BLOCK and rows.shape[1] >= 16:
            cache = BlockLayoutCache()
            left = np.ones(n, dtype=bool)  # rows no layout was looked up for yet
            for _ in range(_BASELINE_LAYOUTS):
                todo = np.flatnonzero(left)
                if not todo.size:
                    break
                head = rows[todo[0]].tobytes()
                try:
                    cache.decode(head)
                except (CdrError, ValueError, IndexError):
                    left[todo[0]] = False  # (one by one: message() skips it)
                    continue
                lay = cache.match(head)
                same = todo[lay.rows_match(rows[todo])]
                left[same] = False
                one[same] = False
                s = self._sensor(b.topic, lay.frame_id)
                if s is None or s.vertical_axis not in lay.axes or lay.rate <= 0:
                    continue  # (message() takes nothing from them)
                stamp_ns, samples = lay.rows_fields(rows[same])
                col = samples[..., list(lay.axes).index(s.vertical_axis)]
                fs = float(lay.rate)
                t = (stamp_ns.astype(np.float64) * 1e-9)[:, None] + np.arange(col.shape[1]) / fs
                groups.append((int(same[0]), s, fs, same, (t, col.astype(float))))
            if left.any():  # more layouts than looked up: the whole batch one by one
                groups, one = [], np.ones(n, dtype=bool)
        elif b.type_name in INPUT_TYPES:
            coded = decode_vector_rows(rows, "Imu" if b.type_name.endswith("Imu") else "AccelStamped")
            if coded is not None:
                for k, name in enumerate(coded.names):
                    sel = np.flatnonzero(coded.codes == k)
                    s = self._sensor(b.topic, name)
                    one[sel] = False
                    if s is not None:
                        a = coded.accel[sel, "xyz".index(s.vertical_axis)]
                        t = (coded.stamp_ns[sel].astype(np.float64) * 1e-9)[:, None]
                        groups.append((int(sel[0]), s, None, sel, (t, a.astype(float)[:, None])))
        by_sensor: dict[str, int] = {}
        for g in groups:
            by_sensor[g[1].id] = by_sensor.get(g[1].id, 0) + 1
        for _first, s, fs, sel, tx in sorted(groups, key=lambda g: g[0]):
            if by_sensor[s.id] > 1:  # two layouts of one sensor: their rows in turn
                one[sel] = True
                continue
            t, x = tx
            if fs is not None:
                self.fs.setdefault(s.id, fs)
            ts, xs = self.t.setdefault(s.id, []), self.x.setdefault(s.id, [])
            ts.extend(t)  # (one array per message, as message() appends them)
            xs.extend(s.to_ms2(x))
        for i in np.flatnonzero(one):
            self.message(BagMessage(b.topic, b.type_name, int(b.log_time_ns[i]),
                                    int(b.publish_time_ns[i]), rows[i].tobytes()))

    def windows(self, t0_s: float, keep_start_s: float, keep_end_s: float,
                window_s: float) -> list[dict[str, Any]]:
        """The 10-minute rule's rows for every window of the grid ``t0_s + k * window_s`` that
        starts in [keep_start_s, keep_end_s) and ends before the last sample read (a window
        with more than a tenth of its samples missing is a row with ``valid`` false)."""
        from ..estimation.baseline import ten_minute_rule

        out: list[dict[str, Any]] = []
        for sid in sorted(self.t):
            t = np.concatenate(self.t[sid])
            x = np.concatenate(self.x[sid])
            order = np.argsort(t, kind="stable")
            t, x = t[order], x[order]
            fs = self.fs.get(sid) or _rate(t)
            if not (fs and math.isfinite(fs)):
                continue
            n = int(round(window_s * fs))
            k = math.floor((t[0] - t0_s) / window_s + 1e-9)
            if not math.isinf(keep_start_s):
                k = max(k, math.ceil((keep_start_s - t0_s) / window_s - 1e-9))
            while True:
                ws = t0_s + k * window_s
                k += 1
                if ws < t[0] - window_s:
                    continue
                if ws >= keep_end_s or ws + window_s > t[-1] + 1.0 / fs:
                    break
                lo, hi = np.searchsorted(t, [ws - 0.5 / fs, ws + window_s - 0.5 / fs])
                if hi <= lo:
                    continue
                grid = np.full(n, np.nan)
                idx = np.round((t[lo:hi] - ws) * fs).astype(int)
                ok = (idx >= 0) & (idx < n)
                grid[idx[ok]] = x[lo:hi][ok]
                r = ten_minute_rule(grid, fs, t0_s=ws, window_s=window_s)
                if r.start_s.size == 0:
                    continue
                out.append({"start_unix_s": float(ws), "end_unix_s": float(ws + window_s),
                            "sensor_id": sid, "rms_ms2": float(r.rms_ms2[0, 0]),
                            "peak_hz": float(r.peak_hz[0, 0]),
                            "peak_ratio": float(r.peak_ratio[0, 0]),
                            "valid": bool(r.valid[0, 0]), "sensor_viv": bool(r.sensor_viv[0, 0]),
                            **self.wind.columns(float(ws), float(ws + window_s))})
        return out


def _rate(t: np.ndarray) -> float:
    d = np.diff(t)
    d = d[d > 0]
    return float(1.0 / np.median(d)) if d.size else math.nan


class FirstDataTime(Exception):
    """Raised by :func:`first_data_time`'s hook to stop the replay at the first data time."""

    def __init__(self, t: float) -> None:
        super().__init__(t)
        self.t = t


def first_data_time(files: Sequence[str], start_ns: int | None, spec: SettingsSpec,
                    channels: list[Any], drops: Drops = ()) -> float | None:
    """The data time at which a sequential replay of the stream would fix its step grid (the
    first plausible data time, exactly as :func:`~vivride_ros.replay.replay` takes it)."""

    def hook(t: float) -> float:
        raise FirstDataTime(t)

    try:
        replay(files[0], settings_of(spec), runtime=fresh_runtime(spec), channels=channels,
               messages=lambda topics, rep: merged_batches(files, topics, start_ns, None, drops),
               first_step_s=hook)
    except FirstDataTime as got:
        return got.t
    return None


def run_slice(spec: SliceSpec, settings: SettingsSpec, channels: list[Any]) -> SliceResult:
    """Replay one slice through the one pipeline and return its kept rows and signatures."""
    import os

    import time

    t_start, cpu_start = time.perf_counter(), time.process_time()
    rt = fresh_runtime(settings)
    rec = StepRecorder(rt.pipeline.tracker.params, tuple(rt.settings["vehicles"]),
                       spec.keep_start_s, spec.keep_end_s)
    sigs: list[StepSignature] = []
    tail: list[StepSignature] = []
    ok_steps: dict[str, int] = {}
    full = 0
    first = spec.first_full_s
    every = spec.full_every_s

    def first_step(t: float) -> float:  # the first full-update time after the data time t
        assert first is not None
        return first + (math.floor((t - first) / every) + 1) * every

    counts = {"before": MappingCounts(), "last": MappingCounts()}

    def on_step(out: PipelineOutput) -> None:
        nonlocal full
        t = out.time_s
        if out.full_update and t < spec.keep_end_s:
            counts["before" if t < spec.keep_start_s else "last"] = mapping_counts(
                rt.pipeline.inputs, out.sensor_health)
        rec.step(out)
        if spec.keep_start_s <= t < spec.keep_end_s:
            if out.full_update:
                full += 1
                for h in out.sensor_health:
                    ok_steps[h.sensor_id] = ok_steps.get(h.sensor_id, 0) + (h.level == "OK")
            if t < spec.head_end_s:
                sigs.append(signature(out, rt, rec.events))
        if spec.keep_end_s <= t < spec.tail_end_s:
            tail.append(signature(out, rt, rec.events))

    res = replay(spec.files[0], rt.settings, runtime=rt, channels=channels,
                 messages=lambda topics, rep: merged_batches(
                     spec.files, topics, spec.read_start_ns, spec.read_end_ns, spec.drops),
                 on_step=on_step, first_step_s=None if first is None else first_step)
    data_s = res.end_s - res.start_s if res.messages else 0.0
    mapping = counts["last"] - counts["before"] if counts["last"].samples else MappingCounts()
    return SliceResult(spec.index, rec.rows, sigs, tail, ok_steps, full, spec.warmup_s,
                       os.getpid(), time.perf_counter() - t_start, data_s,
                       event_rows=rec.event_rows, cpu_s=time.process_time() - cpu_start,
                       history_from_s=rec.events.history_from_s, mapping=mapping)


def timed_baseline(spec: SliceSpec, settings: SettingsSpec,
                   channels: list[Any]) -> tuple[list[dict[str, Any]], float, float]:
    """:func:`run_baseline` and its wall and CPU time on its worker, s (``CatalogRun.tasks``)."""
    import time

    t_start, cpu_start = time.perf_counter(), time.process_time()
    got = run_baseline(spec, settings, channels)
    return got, time.perf_counter() - t_start, time.process_time() - cpu_start


def run_baseline(spec: SliceSpec, settings: SettingsSpec, channels: list[Any],
                 window_s: float = 600.0) -> list[dict[str, Any]]:
    """The 10-minute rule over the windows of the archive's grid (from its first data time)
    that start in the slice's keep range: raw samples only, no pipeline."""
    rt = fresh_runtime(settings)
    base = _BaselineSamples(rt)
    t0 = spec.baseline_t0_s
    start_ns = None if math.isinf(spec.keep_start_s) else int(
        (t0 + math.ceil((spec.keep_start_s - t0) / window_s - 1e-9) * window_s - 1.0) * 1e9)
    end_ns = None if math.isinf(spec.keep_end_s) else int((spec.keep_end_s + window_s + 1.0) * 1e9)
    for m in merged_batches(spec.files, [c.topic for c in channels], start_ns, end_ns, spec.drops):
        base.item(m)
    return base.windows(t0, spec.keep_start_s, spec.keep_end_s, window_s)
