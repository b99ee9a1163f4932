"""The one place that chains ingest -> estimation -> comfort -> advisory.

Used by the live node and by ``vivride replay`` alike, so both give the same answers: a difference
between live and offline results is a bug by construction. Pure Python (no ROS): the callers
convert messages into the plain calls :meth:`Pipeline.ingest_block` / :meth:`Pipeline.ingest_vector`
(routed to a sensor by topic and frame_id through :class:`~vivride_ros.ingest.InputMap`), or
:meth:`Pipeline.add_block` / :meth:`Pipeline.add_imu` by sensor id, and call :meth:`Pipeline.tick`
at every time of the one :class:`StepSchedule` (every ``safety_period_s`` of data or ROS time): a
full update (estimator, classification, amplitude of now, decision) every ``update_period_s``, and
in between a cheap safety step that re-estimates only the components near a limit (the amplitude
of now and the decision; nothing else).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .advisory import AdvisoryConfig, AdvisoryHold, Decision, Level, decide_crossing, more_restrictive
from .blind import NOT_BLIND, BlindPolicy, BlindStatus, BlindWatch, annotate, gate, with_precaution
from .clock import ClockOffsets, ClockParams, ReceiveClock, with_clock_status
from .comfort.joint import ComfortParts
from .exposure import ExposureHistory, crossing_motion
from .estimation import SensorConfig, TrackerParams, TrackerResult, TrackEstimate, TrackState, VivTracker
from .comfort import comfort_label_many
from .ingest import IMU, InputMap
from .comfort.beyond import beyond_note
from .estimation.guard import unmodelled_note
from .estimation.modeshape import mode_label
from .estimation.nowcast import ComponentNow, Nowcaster, NowcastParams
from .safety import ComfortLimits, ComponentStatus, GrowthHistory, assess, growing
from .bag.cdr_fast import (
    BlockLayoutCache,
    CdrError,
    decode_accel_stamped,
    decode_imu,
)
from .coalesce import BlockRun, ImuRun
from .comfort_cache import ComfortArrays, ComfortCache, ComfortEvaluator  # noqa: F401
from .decode import BlockPlan, DecodedVectors, PlannedBlocks, block_keys, decode_vectors
from .decode import coded
from .estimation.buffer import MAX_BLOCK_SAMPLES, MAX_SAMPLE_RATE_HZ
from .estimation.gravity import GravityCheck
from .estimation.observability import Observability
from .schedule import ScheduleGap, StepSchedule, update_index  # noqa: F401 (re-exported)
from .stamp_window import plausible_many, stamps_plausible
from .wind.monitor import WindMonitor, WindReport

#: Axis used for VIV (vertical) unless a sensor's ``vertical_axis`` says otherwise.
VERTICAL_AXIS = "z"
_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
#: Input topics of the sensors without a ``topic`` key (the node's defaults, relative names).
DEFAULT_BLOCK_TOPIC = "vivride/acceleration"
DEFAULT_IMU_TOPIC = "vivride/imu"


@dataclass(frozen=True)
class ComfortRow:
    """One (vehicle, speed) entry of vivride_msgs/ComfortEstimate."""

    vehicle: str
    speed_kmh: float
    ovtv: float
    comfort_label: str
    msdv: float
    msi_percent: float
    exposure_s: float


@dataclass(frozen=True)
class SensorHealthView:
    """One sensor's /diagnostics status."""

    sensor_id: str
    level: str  # OK, WARN, ERROR, STALE
    message: str
    values: dict[str, Any]


@dataclass(frozen=True)
class PipelineOutput:
    """Everything one step publishes."""

    time_s: float  # the step's time (ROS or recording time), s
    data_time_s: float  # newest sample used, s (time_s when none)
    is_viv: bool
    stale: bool
    window_s: float
    sensors_ok: int
    dominant_index: int
    tracks: tuple[TrackEstimate, ...]  # every tracked mode (maps onto vivride_msgs/VivMode)
    decision: Decision | None  # fresh decision of this step (None when stale / warming up)
    advisory: Decision | None  # advisory in force after the hold logic
    advisory_since_s: float
    advisory_changed: bool
    comfort_rows: tuple[ComfortRow, ...]
    sensor_health: tuple[SensorHealthView, ...]
    estimator_level: str
    estimator_message: str
    estimator_values: dict[str, Any]
    comfort_level: str
    comfort_message: str
    comfort_values: dict[str, Any] = field(default_factory=dict)
    #: every component's amplitude of now, limits and forecast at this step (the safety path);
    #: tracked ones carry the track id as ``key`` (VivMode's issue-9 fields), untracked ones < 0
    components: tuple[ComponentStatus, ...] = ()
    #: True at a full update (estimator ran), False at a safety step between two
    full_update: bool = True
    #: a NORMAL decision is founded (the estimator holds a full window); restrictions are
    #: decided from partial data too
    evidence: bool = True
    #: (name, frequency_hz) of every mode of the bridge configuration, in the order
    #: TrackEstimate.bridge_mode_index counts (VivMode's bridge_mode_name/_frequency_hz; an
    #: unnamed mode is "mode <index>" as in the pipeline's messages)
    bridge_modes: tuple[tuple[str, float], ...] = ()
    #: blind: some bridge mode of the band is observed by no healthy sensor (issue 20; the
    #: advisory cannot relax on the data: :mod:`vivride_ros.blind`), with the unobserved modes
    #: ("V8 0.328 Hz"), per mode the sensors that would restore it (comma-separated ids), and
    #: since when (NaN: not blind)
    blind: bool = False
    unobserved_modes: tuple[str, ...] = ()
    restoring_sensors: tuple[str, ...] = ()
    blind_since_s: float = math.nan
    #: the per-mode observability of this update (None: no bridge modes)
    observability: Observability | None = None
    #: the wind at the last full update (statistics, VIV watches, the classifier's prior); None
    #: without anemometers (:mod:`vivride_ros.wind`)
    wind: WindReport | None = None

    def component(self, key: int) -> ComponentStatus | None:
        """The safety-path status of the component with ``key`` (a track id), if estimated."""
        return next((c for c in self.components if c.key == key), None)


#: Default plausibility window of a sample stamp around its receive time (the node clock live,
#: the log time offline), s: stamps further ahead or behind are refused and counted.
STAMP_FUTURE_TOLERANCE_S = 5.0
STAMP_PAST_TOLERANCE_S = 60.0
#: Sensor ids with refused stamps named on /diagnostics (the count goes on).
MAX_NAMED_IDS = 16


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of the chain (the node's parameters of the same names).

    ``safety_period_s``: the step grid (:class:`StepSchedule`); full updates happen every
    ``update_period_s`` of the tracker (an integer multiple of it), safety steps in between.
    """

    bridge_name: str = "bridge"
    comfort_method: str = "table"
    road_class: str | None = "A"
    advisory: AdvisoryConfig = AdvisoryConfig()
    safety_period_s: float = 1.0
    stamp_future_tolerance_s: float = STAMP_FUTURE_TOLERANCE_S
    stamp_past_tolerance_s: float = STAMP_PAST_TOLERANCE_S
    #: what the advisory does while blind (``blind_policy``, ``blind_after_s``)
    blind: BlindPolicy = BlindPolicy()
    #: the comfort model's highest frequency, Hz (beyond it comfort is judged conservatively,
    #: :mod:`~vivride_ros.comfort.beyond`; the advisory's reason says so)
    comfort_max_hz: float = math.inf
    #: the clock rule (:mod:`vivride_ros.clock`): offsets corrected, the jump that restarts
    clock: ClockParams = ClockParams()


_ACTIVE = (TrackState.ONSET, TrackState.LOCKED, TrackState.DECAYING)
#: A component below this fraction of its smallest limit, and not growing, is minor ...
MINOR_CRITICALITY = 0.25
#: ... and re-estimated at the full updates whose :func:`update_index` is a multiple of this
#: (and at its first update as a component); its last status stands in between.
MINOR_EVERY = 3


def _jump_text(jump: tuple[float, float] | None) -> str:
    """A jump of the receive clock (from, to), for /diagnostics ("" for none)."""
    if jump is None:
        return ""
    return f"{jump[0] - jump[1]:.3f} s back, from {jump[0]:.3f} to {jump[1]:.3f} s"


_HEALTH_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
_HEALTH_RANK = {v: k for k, v in _HEALTH_NAMES.items()}


def _candidates(r: TrackerResult) -> list[TrackEstimate]:
    """Tracks observed in this update that are active or reach the amplitude gate, largest
    amplitude over gate first: the ones whose VIV criteria /diagnostics reports."""
    out = [t for t in r.tracks if t.evidence is not None
           and (t.state in _ACTIVE or t.evidence.window[0])]
    return sorted(out, key=lambda t: (-t.amplitude_m / max(t.evidence.gate_m, 1e-12), t.track_id))


def _criteria_values(r: TrackerResult) -> dict[str, str]:
    """/diagnostics values: per candidate track (see :func:`_candidates`), which VIV criteria
    hold (``track_<id>_held``), which do not (``track_<id>_failing``) and the measured values
    (``track_<id>_criteria``)."""
    out: dict[str, str] = {}
    for t in _candidates(r):
        ev = t.evidence
        key = f"track_{t.track_id}"
        out[f"{key}_held"] = ",".join(ev.held())
        out[f"{key}_failing"] = ",".join(ev.failed())
        out[f"{key}_criteria"] = (f"{t.state_name} {t.frequency_hz:.4f} Hz {t.amplitude_m:.4f} m; "
                                  + ev.describe())
    return out


class Pipeline:
    """Samples -> VIV tracker -> comfort model -> advisory policy -> one output per step."""

    def __init__(
        self,
        sensors: Sequence[SensorConfig],
        comfort: ComfortEvaluator,
        config: PipelineConfig = PipelineConfig(),
        tracker_params: TrackerParams | None = None,
        modes: Sequence[Any] | None = None,
        hold: AdvisoryHold | None = None,
        inputs: InputMap | None = None,
        nowcast_params: NowcastParams | None = None,
        wind: WindMonitor | None = None,
    ) -> None:
        self.config = config
        #: the wind branch (None: no anemometers; then every output is what it was without it)
        self.wind = wind
        self.sensors = {s.id: s for s in sensors}
        self._sensor_list = list(sensors)
        self._modes = modes
        self._nowcast_params = nowcast_params
        self.comfort = comfort
        self.hold = hold if hold is not None else AdvisoryHold(hold_s=config.advisory.hold_s)
        #: The topic / frame_id -> sensor mapping of :meth:`ingest_block` / :meth:`ingest_vector`.
        self.inputs = inputs if inputs is not None else InputMap(
            sensors, {DEFAULT_BLOCK_TOPIC: None, DEFAULT_IMU_TOPIC: None})
        #: Messages and samples by kind (what /diagnostics reports; never "blocks" of samples).
        self._unknown_ids: list[str] = []
        self.comfort_limits = ComfortLimits(ComfortCache(comfort), config.advisory)
        #: the vertical axes checked against gravity (vector messages unless ``gravity: false``;
        #: blocks with ``gravity: true``), and whether the node is blind (issue 20)
        self.gravity = GravityCheck(sensors)
        self._gravity_vector = frozenset(s.id for s in sensors if s.checks_gravity(True))
        self._gravity_block = frozenset(s.id for s in sensors if s.checks_gravity(False))
        self.blind_watch = BlindWatch()
        self.blind_status: BlindStatus = NOT_BLIND
        self._held = False  # the advisory in force is not the last step's decision
        self._gated = False  # blind: only decisions at least as restrictive pass (blind.gate)
        #: every input's clock offset and the correction of its stamps (the clock rule)
        self.clocks = ClockOffsets(config.clock)
        #: the receive clock: going back restarts the estimation (:meth:`restart`)
        self.receive_clock = ReceiveClock(config.clock.jump_back_s)
        self._schedule: StepSchedule | None = None
        #: the newest receive time of the messages taken in (fed to the clock estimate or not):
        #: what /diagnostics reports the clocks as of (a replay feeds a chunk ahead of it)
        self._received_in = -math.inf
        #: the restart not yet followed by a full window of evidence: (from_s, to_s) of its jump
        self._restart_unconfirmed: tuple[float, float] | None = None
        self._new_estimation(tracker_params)
        #: the comfort model's parts at the policy's speeds (all components at once)
        self._parts = ComfortParts(comfort, config.advisory.speeds_kmh(), config.advisory.vehicles)
        self.counters = {"block_messages": 0, "vector_messages": 0, "samples": 0,
                         "no_vertical_axis_messages": 0, "malformed_messages": 0,
                         "unknown_id_messages": 0, "stamp_rejected": 0, "decode_errors": 0}
        self._last_decode_error = ""
        self._stamp_ids: list[str] = []
        self._last_stamp_offset_s = math.nan
        self._comfort_errors = 0
        self._last_comfort_error = ""
        #: the block layouts seen (decoding reads only what changes between a sensor's blocks)
        self._block_layouts = BlockLayoutCache()
        #: (topic, layout) -> what every block of that layout on that topic gets (_block_plan)
        self._block_plans: dict[tuple[str, Any], BlockPlan | None] = {}
        #: (topic, BlockLayoutCache.key of a block) -> its layout and plan, once planned
        self._planned: dict[tuple[str, bytes], tuple[Any, BlockPlan]] = {}

    def _new_estimation(self, tracker_params: TrackerParams | None) -> None:
        """The estimation state, fresh: tracker, amplitude of now, growth, last results, the
        samples not yet handed over (at start, and at :meth:`restart`)."""
        self.tracker = VivTracker(self._sensor_list, modes=self._modes, params=tracker_params)
        self.nowcast = Nowcaster(self.tracker, self._nowcast_params, limit_m=self._limit_m)
        self._last_full_s: float | None = None
        self._last_result: TrackerResult | None = None
        self._last_out: PipelineOutput | None = None
        self._watch: set[int] = set()
        self._growing_since: dict[int, float] = {}  # component key -> its growth significant since
        self.growth = GrowthHistory()
        #: each component's amplitudes of now over the longest crossing time (comfort over a
        #: crossing)
        self.exposure = ExposureHistory(float(self.config.advisory.crossing_times_s().max()),
                                        self.tracker.params.track_gate_hz,
                                        self.tracker.params.damping_ratio_min,
                                        self.growth.window_s)
        #: id of a status -> (the status, its crossing motion): a status judged again unchanged
        #: (a safety step carries the others' last ones) is not re-derived
        self._motions: dict[int, tuple[ComponentStatus, Any]] = {}
        self._imu_pending: dict[str, ImuRun] = {}
        self._blocks: dict[str, BlockRun] = {}

    def restart(self, jump: tuple[float, float]) -> None:
        """The receive clock went back (``jump`` = (from_s, to_s)): restart the estimation from
        the new time, as a fresh pipeline would start, but keep the advisory in force (stale: it
        is only relaxed by fresh decisions, after ``hold_s`` of them), the counters and the
        input mapping. The samples not yet handed to the tracker belong to the old time and are
        dropped; the clock offsets are estimated afresh and the schedule (:meth:`new_schedule`)
        starts a new grid at the next data time."""
        self._new_estimation(self.tracker.params)
        self.clocks.reset()
        if self.wind is not None:  # (the anemometers' bins are in the old time too)
            for clocks in self.wind.input.clocks.values():
                clocks.reset()
        self._received_in = -math.inf
        self.hold.step(None, jump[1])
        if self._schedule is not None:
            self._schedule.reset()
        self._restart_unconfirmed = jump

    def note_receive_time(self, received_s: float | None) -> bool:
        """A reading of the receive clock (each message's receive time is noted as it is fed;
        the node also notes its clock at a jump and before a step on the clock): True when it
        went back more than ``clock.jump_back_s``, and the estimation restarted."""
        rc = self.receive_clock
        if not rc.note(received_s):
            return False
        assert rc.last_jump is not None
        self.restart(rc.last_jump)
        return True

    @property
    def restart_unconfirmed(self) -> tuple[float, float] | None:
        """The jump (from_s, to_s) of the last restart while the restarted estimator has no
        full window yet (None otherwise): an ERROR on /diagnostics meanwhile."""
        return self._restart_unconfirmed

    def clock_goes_back(self, received_s: float | None) -> bool:
        """Whether a message received at ``received_s`` would restart the estimation (a replay
        hands over what it holds of the old time first)."""
        return self.receive_clock.goes_back(received_s)

    def new_schedule(self) -> StepSchedule:
        """The step schedule of this pipeline (node and replay both use it): one tick every
        ``safety_period_s`` of data time; across an empty stretch of data, the ticks until the
        data would be reported stale (``stale_timeout_s``, at least two full updates) and then a
        skip. It starts afresh when the estimation restarts (:meth:`restart`)."""
        p = self.tracker.params
        period = self.config.safety_period_s
        steps = int(math.ceil(max(p.stale_timeout_s, 2 * p.update_period_s) / period))
        self._schedule = StepSchedule(period, max_catch_up=steps + 1)
        return self._schedule

    def _stamps_plausible(self, first_s: float, last_s: float, received_s: float | None) -> bool:
        """:func:`~vivride_ros.stamp_window.stamps_plausible` in this pipeline's tolerance window;
        nothing counted."""
        cfg = self.config
        return stamps_plausible(first_s, last_s, received_s, cfg.stamp_past_tolerance_s,
                                cfg.stamp_future_tolerance_s)

    def _clock(self, sensor_id: str, received_s: float | None, newest_s: float) -> float:
        """Feed ``sensor_id``'s clock estimate with one message (its newest stamp ``newest_s``,
        received at ``received_s``; None: not fed) and return the correction for its stamps, s.
        Its receive time is noted first: going back restarts the estimation (:meth:`restart`)."""
        if received_s is None:
            return self.clocks.correction(sensor_id)
        rc = self.receive_clock  # (ReceiveClock.note inline: once per message)
        if rc.newest_s < received_s < math.inf:
            rc.newest_s = received_s
        elif received_s < rc.newest_s - rc.jump_back_s and rc.note(received_s):
            assert rc.last_jump is not None
            self.restart(rc.last_jump)
        return self.clocks.take(sensor_id, received_s, newest_s - received_s)

    def _judged(self, sensor_id: str, first_s: float, last_s: float,
                received_s: float | None) -> float | None:
        """Feed ``sensor_id``'s clock with one message (stamps ``first_s``..``last_s``, received
        at ``received_s``; None: not judged) and judge its stamps once corrected: the
        correction (s, to subtract from them) when plausible, else None (counted, named)."""
        c = self._clock(sensor_id, received_s, last_s)
        if received_s is not None and received_s > self._received_in:
            self._received_in = received_s
        if self._stamps_plausible(first_s - c, last_s - c, received_s):
            return c
        assert received_s is not None
        self._refused(sensor_id, last_s - c - received_s)
        return None

    def _refused(self, sensor_id: str, offset_s: float) -> None:
        """A message of ``sensor_id`` stamped ``offset_s`` (corrected) from its receive time and
        refused: counted, the sensor named."""
        self.counters["stamp_rejected"] += 1
        self._last_stamp_offset_s = offset_s
        name = str(sensor_id)[:64]
        if name not in self._stamp_ids and len(self._stamp_ids) < MAX_NAMED_IDS:
            self._stamp_ids.append(name)

    def reconfigure(self, advisory: AdvisoryConfig, tracker_params: TrackerParams) -> None:
        """Apply changed thresholds (the node's runtime parameters) from the next step on.

        Only what every step reads afresh may change: the advisory policy's limits and hold, and
        the estimator's decision thresholds; the caller validates that the rest is unchanged.
        """
        self.config = replace(self.config, advisory=advisory)
        self.hold.hold_s = advisory.hold_s
        self.tracker.params = tracker_params
        # the comfort model's parts are at the policy's speeds: afresh
        self._parts = ComfortParts(self.comfort, advisory.speeds_kmh(), advisory.vehicles)
        self._motions = {}
        self.exposure.span_s = float(advisory.crossing_times_s().max())
        self.exposure.damping_ratio = tracker_params.damping_ratio_min

    # -- ingest ---------------------------------------------------------------------------------
    def ingest_block(self, topic: str, frame_id: str, t0_s: float, fs_hz: float,
                     samples: Sequence[float] | np.ndarray, axis_names: Sequence[str] = (VERTICAL_AXIS,),
                     sequence: int | None = None, received_s: float | None = None) -> float | None:
        """One AccelerationBlock received on ``topic``: routed by frame_id, then :meth:`add_block`
        (whose return value it returns).

        A block that matches no sensor is counted (messages and samples) and dropped.
        """
        n_axes = max(len(axis_names), 1)
        s = self.inputs.route(topic, frame_id, int(np.size(samples)) // n_axes)
        if s is None:
            return None
        return self.add_block(s.id, t0_s, fs_hz, samples, axis_names, sequence, received_s=received_s)

    def ingest_vector(self, topic: str, frame_id: str, t_s: float, ax: float, ay: float,
                      az: float, received_s: float | None = None) -> bool:
        """One sample of a 3-axis message (sensor_msgs/Imu, geometry_msgs/AccelStamped).

        Routed by topic and frame_id; the sensor's ``vertical_axis`` is taken (gravity included:
        the estimator removes the offset), then as :meth:`add_imu` (whose result it returns).
        """
        return self._ingest_vector(topic, frame_id, t_s, (ax, ay, az), received_s) is not None

    def _ingest_vector(self, topic: str, frame_id: str, t_s: float,
                       accel: tuple[float, float, float], received_s: float | None) -> float | None:
        """:meth:`ingest_vector`: the sample's stamp, corrected for its sensor's clock, when it
        was taken, else None."""
        s = self.inputs.route(topic, frame_id)
        if s is None:
            return None
        t = self._add_imu(s.id, t_s, accel[_AXIS_INDEX[s.vertical_axis]], received_s)
        if t is not None and s.id in self._gravity_vector:
            self.gravity.add_sample(s.id, *accel)
        return t

    def ingest_vector_batch(self, topic: str, frame_ids: Sequence[str], t_s: np.ndarray,
                            accel: np.ndarray, received_s: np.ndarray | None = None) -> None:
        """Many 3-axis messages of one topic at once (offline replay): ``accel`` is (n, 3);
        ``received_s`` per message as for :meth:`add_imu`."""
        self._ingest_coded(topic, *coded(frame_ids), t_s, accel, received_s)

    def _ingest_coded(self, topic: str, names: list[str], codes: np.ndarray, t_s: np.ndarray,
                      accel: np.ndarray, received_s: np.ndarray | None,
                      feed_clock: bool = True) -> None:
        """:meth:`ingest_vector_batch` of messages whose frame ids are coded: message ``i`` has
        frame id ``names[codes[i]]`` (every name used, in order of first appearance). Each
        frame id is routed once, in that order; each sensor's messages are judged in their
        order (``feed_clock``: they feed its clock estimate, else they fed it before)."""
        if received_s is not None and feed_clock:
            k = self._note_batch(received_s)
            if k is not None:  # the receive clock goes back at message k: before, then after
                for part in (slice(0, k), slice(k, None)):
                    self._ingest_coded(topic, *coded([names[c] for c in codes[part].tolist()]),
                                       t_s[part], accel[part], received_s[part])
                return
        if len(names) > 1:  # route each frame id once; then each sensor's messages in order
            counts = np.bincount(codes, minlength=len(names)).tolist()
            routed = [self.inputs.route(topic, str(frame), samples=n, messages=n)
                      for frame, n in zip(names, counts)]
            by_id = {s.id: s for s in routed if s is not None}
            ids = list(by_id)
            of_name = np.array([-1 if s is None else ids.index(s.id) for s in routed])
            per_msg = of_name[codes]
            t_s, ok = self._judged_many(ids, per_msg, t_s, received_s, feed_clock)
            # each sensor's messages together, in their order (one stable sort, then slices)
            order = np.argsort(per_msg, kind="stable")
            ends = np.cumsum(np.bincount(per_msg + 1, minlength=len(ids) + 1)).tolist()
            t_s, accel, per_ok = t_s[order], accel[order], None if ok is None else ok[order]
            rs = None if received_s is None else received_s[order]
            refused: list[tuple[int, str, float]] = []
            for j, (sid, s) in enumerate(by_id.items()):
                a, z = ends[j], ends[j + 1]  # (after the messages of no sensor, code -1)
                self._hold_imu(sid, t_s[a:z], accel[a:z, _AXIS_INDEX[s.vertical_axis]],
                               None if rs is None else rs[a:z],
                               None if per_ok is None else per_ok[a:z], refused, order[a:z])
                self._gravity_rows(sid, accel[a:z], None if per_ok is None else per_ok[a:z])
            for _i, sid, off in sorted(refused):  # named in arrival order, as one by one
                self._refused(sid, off)
            return
        n = len(codes)
        s = self.inputs.route(topic, str(names[0]), samples=n, messages=n) if names else None
        if s is not None:
            t_s, ok = self._judged_many([s.id], np.zeros(n, dtype=np.intp), t_s, received_s,
                                        feed_clock)
            self._hold_imu(s.id, t_s, accel[:, _AXIS_INDEX[s.vertical_axis]], received_s, ok)
            self._gravity_rows(s.id, accel, ok)

    def _gravity_rows(self, sensor_id: str, rows: np.ndarray, ok: np.ndarray | None) -> None:
        """The (n, 3) readings of vector messages of ``sensor_id`` to the gravity check, those
        taken (``ok``; None: all) when the sensor's vertical axis is checked."""
        if sensor_id in self._gravity_vector and sensor_id in self.sensors:
            self.gravity.add_rows(sensor_id, rows if ok is None else rows[ok])

    def _judged_many(self, sensor_ids: list[str], codes: np.ndarray, t: np.ndarray,
                     r: np.ndarray | None, feed_clock: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`_judged` of many messages (of sensors ``sensor_ids[codes]``, in arrival
        order): their stamps corrected, and where they are plausible (None: everywhere)."""
        c = self._corrections(sensor_ids, codes, t, r, feed_clock)
        if c is None:  # (not judged: the corrections in force)
            c = np.array([self.clocks.correction(x) for x in sensor_ids] + [0.0])[codes]
        if c.any():
            t = t - c
        if r is None:
            return t, None
        if r.size:
            newest = float(np.fmax.reduce(r))
            if newest > self._received_in:
                self._received_in = newest
        return t, self._plausible(t, r)

    def _note_batch(self, received_s: np.ndarray) -> int | None:
        """Note the receive times of a batch (in arrival order) as :meth:`note_receive_time`
        of each would: a jump at its first message restarts the estimation here; the index of
        a later one is returned (nothing noted: the caller takes the batch in two parts)."""
        if not received_s.size:
            return None
        self.note_receive_time(float(received_s[0]))
        k = self.receive_clock.first_back(received_s)
        if k is not None:
            return k
        finite = received_s[np.isfinite(received_s)]
        if finite.size:
            self.receive_clock.note(float(finite.max()))
        return None

    def add_block(self, sensor_id: str, t0_s: float, fs_hz: float, samples: Sequence[float] | np.ndarray,
                  axis_names: Sequence[str] = (VERTICAL_AXIS,), sequence: int | None = None,
                  received_s: float | None = None) -> float | None:
        """One AccelerationBlock: raw samples row-major [sample][axis]; the vertical axis is used.

        Calibration (sensors.yaml ``scale``/``offset``/``vertical_sign``) is applied here; the
        sensor's ``vertical_axis`` is used. Malformed blocks (length not a multiple of the axis
        count, more than MAX_BLOCK_SAMPLES values, no vertical axis) are counted, never raised; so
        is a block without ``axis_names`` (its samples cannot be read: AccelerationBlock.msg), live
        as offline. With ``received_s`` (the node clock live, the log time offline) a block
        stamped outside ``[received_s - stamp_past_tolerance_s, received_s +
        stamp_future_tolerance_s]`` is refused and counted.

        Returns the time of the block's last sample when the block was taken (the data time the
        step schedule follows), else None.
        """
        self.counters["block_messages"] += 1
        cfg = self.sensors.get(sensor_id)
        if cfg is None:
            self._unknown(sensor_id, 1)
            return None
        vertical = cfg.vertical_axis
        axes = list(axis_names)
        if not axes:  # len(samples) = n_samples * len(axis_names) (AccelerationBlock.msg)
            self.counters["malformed_messages"] += 1
            return None
        if vertical not in axes:
            self.counters["no_vertical_axis_messages"] += 1
            return None
        x = np.asarray(samples, dtype=float)
        if x.ndim != 1 or x.size % len(axes) or x.size > MAX_BLOCK_SAMPLES:
            self.counters["malformed_messages"] += 1
            return None
        z = x.reshape(-1, len(axes))[:, axes.index(vertical)]
        valid = math.isfinite(t0_s) and 0 < fs_hz <= MAX_SAMPLE_RATE_HZ  # False for NaN
        t_last = t0_s + (z.size - 1) / fs_hz if valid and z.size else t0_s
        c = self._judged(sensor_id, t0_s, t_last, received_s)
        if c is None:
            return None
        if sensor_id in self._gravity_block:
            self.gravity.add_rows(sensor_id, x.reshape(-1, len(axes)), axes)
        if c:  # the sensor's clock is off: its stamps moved onto the receive clock
            t0_s, t_last = t0_s - c, t_last - c
        self.counters["samples"] += int(z.size)
        if not valid:
            self._flush_blocks(sensor_id)
            self.tracker.add_block(sensor_id, t0_s, fs_hz, z, sequence=sequence)
            return t_last if cfg is not None and valid and z.size else None
        if z.size == 0:
            return None
        # Coalesce blocks that continue each other exactly (same rate, next sample within half a
        # sample period): the tracker gets one call per sensor and step instead of one per block,
        # with identical sample indices. Anything else (gap, jitter, duplicate, reorder) flushes
        # first and goes to the tracker as it came, where it is counted. The calibration is
        # applied once to the coalesced raw samples at the flush (elementwise: the same values).
        self._coalesce(sensor_id, t0_s, fs_hz, z, int(z.size), None)
        return t_last

    def _coalesce(self, sensor_id: str, t0_s: float, fs_hz: float, part: Any, n: int,
                  kind: tuple[Any, int, int] | None) -> None:
        """Append ``n`` samples from ``t0_s`` at ``fs_hz`` to the sensor's run when they continue
        it (see :meth:`add_block`), else flush the run and start a new one. ``part``: an array of
        samples (``kind`` None) or a serialized block's raw sample bytes (``kind``, see
        :func:`~vivride_ros.coalesce.decode_raw_samples`), kept as bytes while the run holds
        that kind only (:class:`~vivride_ros.coalesce.BlockRun`)."""
        run = self._blocks.get(sensor_id)
        if run is not None:
            if run.extend(t0_s, fs_hz, part, n, kind):
                return
            self._flush_blocks(sensor_id)
        self._blocks[sensor_id] = BlockRun(t0_s, fs_hz, [part], n, kind)

    def _flush_blocks(self, sensor_id: str | None = None) -> None:
        ids = list(self._blocks) if sensor_id is None else [sensor_id]
        for sid in ids:
            run = self._blocks.pop(sid, None)
            if run is not None:
                self.tracker.add_block(sid, run.t0_s, run.fs_hz,
                                       self.sensors[sid].to_ms2(run.samples()))

    def add_imu(self, sensor_id: str, t_s: float, accel_z_ms2: float,
                received_s: float | None = None) -> bool:
        """One sensor_msgs/Imu sample (z includes gravity; the estimator removes the offset).

        Samples are batched per sensor and handed to the tracker at the next :meth:`flush`
        (called by :meth:`step`), which keeps per-sample input cheap. With ``received_s``, a
        sample stamped outside the plausibility window is refused and counted. Returns whether
        the sample was taken.
        """
        return self._add_imu(sensor_id, t_s, accel_z_ms2, received_s) is not None

    def _add_imu(self, sensor_id: str, t_s: float, accel_z_ms2: float,
                 received_s: float | None) -> float | None:
        """:meth:`add_imu`: the sample's stamp, corrected for its sensor's clock (the data time
        the schedule follows), when it was taken, else None."""
        if sensor_id not in self.sensors:
            self._unknown(sensor_id, 1)
            return None
        self.counters["vector_messages"] += 1
        c = self._judged(sensor_id, t_s, t_s, received_s)
        if c is None:
            return None
        self.counters["samples"] += 1
        if c:  # the sensor's clock is off: its stamp moved onto the receive clock
            t_s = t_s - c
        run = self._imu_pending.get(sensor_id)
        if run is None:
            run = self._imu_pending[sensor_id] = ImuRun()
        run.add_one(t_s, accel_z_ms2)
        return t_s

    def _unknown(self, sensor_id: str, messages: int) -> None:
        """Input addressed to a sensor id the sensors file does not list: counted, named."""
        self.counters["unknown_id_messages"] += messages
        if sensor_id not in self._unknown_ids and len(self._unknown_ids) < MAX_NAMED_IDS:
            self._unknown_ids.append(str(sensor_id)[:64])

    def add_imu_batch(self, sensor_id: str, t_s: np.ndarray, accel_z_ms2: np.ndarray,
                      received_s: np.ndarray | None = None) -> None:
        """Many Imu samples (vertical axis) of one sensor at once (offline replay);
        ``received_s`` as for :meth:`add_imu`, per sample. Judged and counted as
        :meth:`add_imu` judges each sample, and held with the samples :meth:`add_imu` holds:
        the tracker gets them at the next :meth:`flush`, in one call per sensor, live as
        offline (the call boundaries place jittered stamps and count late samples)."""
        t = np.asarray(t_s, dtype=float)
        v = np.asarray(accel_z_ms2, dtype=float)
        r = None if received_s is None else np.asarray(received_s, dtype=float)
        if r is not None:
            k = self._note_batch(r)
            if k is not None:
                self.add_imu_batch(sensor_id, t[:k], v[:k], r[:k])
                self.add_imu_batch(sensor_id, t[k:], v[k:], r[k:])
                return
        t, ok = self._judged_many([sensor_id], np.zeros(t.size, dtype=np.intp), t, r,
                                  sensor_id in self.sensors)
        self._hold_imu(sensor_id, t, v, r, ok)

    def _plausible(self, t: np.ndarray, r: np.ndarray) -> np.ndarray | None:
        """:func:`~vivride_ros.stamp_window.plausible_many` in this pipeline's tolerance window."""
        cfg = self.config
        return plausible_many(t, r, cfg.stamp_past_tolerance_s, cfg.stamp_future_tolerance_s)

    def _corrections(self, sensor_ids: list[str], codes: np.ndarray, t: np.ndarray,
                     r: np.ndarray | None, feed_clock: bool) -> np.ndarray | None:
        """The corrections of messages stamped ``t``, received at ``r`` (in arrival order) of
        sensors ``sensor_ids[codes]`` (a negative code: none, 0): fed to their clock estimates
        now in that order (``feed_clock``), else looked up; None without receive times (not
        judged: the corrections in force)."""
        if r is None:
            return None
        if feed_clock:
            return self.clocks.take_coded(sensor_ids, codes, r, t - r)
        out = np.zeros(len(codes))
        if not self.clocks.ever_corrected(sensor_ids):
            return out
        for j, sid in enumerate(sensor_ids):
            at = np.flatnonzero(codes == j)
            out[at] = self.clocks.corrections_at(sid, r[at])
        return out

    def _hold_imu(self, sensor_id: str, t: np.ndarray, values: np.ndarray,
                  r: np.ndarray | None, ok: np.ndarray | None,
                  refused: list[tuple[int, str, float]] | None = None,
                  index: np.ndarray | None = None) -> None:
        """:meth:`add_imu_batch` of messages judged (:meth:`_judged_many`: ``t`` corrected,
        ``ok`` where plausible, None: everywhere). With ``refused``, a refusal is put there as
        (its ``index``, sensor, offset) for the caller to count, not counted."""
        if sensor_id not in self.sensors:
            self._unknown(sensor_id, int(t.size))
            return
        self.counters["vector_messages"] += int(t.size)
        if ok is not None and not ok.all():
            assert r is not None
            for i in np.flatnonzero(~ok).tolist():  # counted and named as add_imu does
                if refused is None:
                    self._refused(sensor_id, float(t[i] - r[i]))
                else:
                    refused.append((int(index[i]) if index is not None else i, sensor_id,
                                    float(t[i] - r[i])))
            t, values = t[ok], values[ok]
        self.counters["samples"] += int(t.size)
        run = self._imu_pending.get(sensor_id)
        if run is None:
            run = self._imu_pending[sensor_id] = ImuRun()
        run.add_many(t, values)

    # -- serialized messages (the node and replay both come in here) -------------------------
    def _decode_error(self, what: str, exc: Exception) -> None:
        self.counters["decode_errors"] += 1
        self._last_decode_error = f"{what}: {str(exc)[:200]}"

    def add_serialized_block(self, data: bytes, topic: str = DEFAULT_BLOCK_TOPIC,
                             received_s: float | None = None) -> float | None:
        """One serialized vivride_msgs/AccelerationBlock (CDR, as DDS and MCAP carry it),
        received on ``topic``.

        A message that does not decode is one counted decode error; otherwise as
        :meth:`ingest_block`. The live node and ``vivride replay`` both feed blocks through here.
        """
        key = (topic, BlockLayoutCache.key(data))
        hit = self._planned.get(key)
        if hit is not None:  # the bytes before the stamp-independent ones: a layout seen
            lay, plan = hit
            if (len(data) == lay.length and data[:2] == lay.head
                    and data[lay.seq + 4:lay.samples_at] == lay.fixed_b):
                return self._add_planned_block(plan, lay, data, received_s)
        lay = self._block_layouts.match(data)
        if lay is not None:
            plan = self._block_plans.get((topic, lay))
            if plan is None:
                plan = self._block_plan(topic, lay)
            if plan:
                if len(self._planned) >= 1024:
                    self._planned.clear()
                # (the key is the layout's bytes from the frame_id length to the rate: equal
                # keys and lengths mean equal bytes there, what match() compares)
                self._planned[key] = (lay, plan)
                return self._add_planned_block(plan, lay, data, received_s)
        try:
            b = self._block_layouts.decode(data)
        except CdrError as exc:
            self._decode_error("AccelerationBlock", exc)
            return None
        return self.ingest_block(topic, b.frame_id, b.stamp_ns * 1e-9, b.sample_rate_hz,
                                 b.samples.reshape(-1), b.axis_names, b.sequence,
                                 received_s=received_s)

    def plan_block_rows(self, rows: np.ndarray, topic: str, received_s: np.ndarray
                        ) -> PlannedBlocks | None:
        """A chunk's serialized AccelerationBlocks of ``topic`` ((n, length) uint8 rows, in
        arrival order; ``received_s`` per block) looked up at once, when every one is of a
        layout planned before (:meth:`_block_plan`), little-endian, with a finite receive time
        that does not go back, of sensors whose blocks feed no gravity check: their plans and
        stamps (one layout match per layout, not per block); each is then taken by
        :meth:`take_planned_block` in its turn (its clock fed, counted, refused or coalesced
        there, between the steps its data time makes due). None (nothing done) when any block
        needs :meth:`add_serialized_block`: the caller then sends each through it."""
        n, size = rows.shape
        r = np.asarray(received_s, dtype=float)
        rc = self.receive_clock
        if (n == 0 or not np.isfinite(r).all() or rc.goes_back(float(r[0]))
                or rc.first_back(r) is not None):
            return None
        keyed = block_keys(rows)
        if keyed is None:
            return None
        uniq, inverse = keyed
        plans: list[BlockPlan] = []
        stamp_ns = np.zeros(n, dtype=np.int64)
        for g, key in enumerate(uniq.tolist()):
            hit = self._planned.get((topic, bytes(key)))
            if hit is None:
                return None
            lay, plan = hit
            sel = np.flatnonzero(inverse == g)
            if (lay.length != size or plan.sensor_id in self._gravity_block
                    or not lay.rows_match(rows[sel]).all()):
                return None  # (a block whose axes feed the gravity check: one by one)
            stamp_ns[sel] = lay.rows_fields(rows[sel])[0]
            plans.append(plan)
        t0 = stamp_ns * 1e-9  # (the same float as (sec * 1e9 + nsec) * 1e-9 of one block)
        return PlannedBlocks([plans[g] for g in inverse.tolist()], t0.tolist(), r.tolist(),
                             size, rows.tobytes())

    def take_planned_block(self, blocks: PlannedBlocks, i: int) -> float | None:
        """Block ``i`` of :meth:`plan_block_rows`' chunk, exactly as
        :meth:`add_serialized_block` takes it (clock, counts, stamp check, coalescing): its data
        time when taken, else None."""
        return self._take_planned(blocks.plans[i], blocks.t0_s[i], blocks.raw, i * blocks.size,
                                  blocks.received_s[i], None)

    def _block_plan(self, topic: str, lay: Any) -> BlockPlan | None:
        """What :meth:`ingest_block` and :meth:`add_block` would decide for every block of layout
        ``lay`` on ``topic`` from the layout alone (the routed sensor, its vertical axis, the
        sample count and rate checks); None where a block of it needs the general path (no
        sensor, no vertical axis, malformed, invalid rate, empty)."""
        if len(self._block_plans) >= 1024:
            self._block_plans.clear()
        plan = None
        entry = self.inputs.topics.get(topic)
        s = None if entry is None else (entry.sole or entry.by_frame_id.get(lay.frame_id))
        cfg = None if s is None else self.sensors.get(s.id)
        axes = list(lay.axes)
        size = int(np.prod(lay.shape))
        if (cfg is not None and axes and cfg.vertical_axis in axes and size % len(axes) == 0
                and 0 < size <= MAX_BLOCK_SAMPLES and 0 < lay.rate <= MAX_SAMPLE_RATE_HZ):
            n = size // len(axes)
            plan = BlockPlan(s.id, lay.rate, n, (n - 1) / lay.rate, lay.samples_at,
                             lay.samples_at + 8 * size,
                             (lay.dtype, len(axes), axes.index(cfg.vertical_axis)))
        self._block_plans[(topic, lay)] = plan
        return plan

    def _add_planned_block(self, plan: BlockPlan, lay: Any, data: bytes,
                           received_s: float | None) -> float | None:
        """A block whose layout has a plan (:meth:`_block_plan`): exactly what
        :meth:`ingest_block` does with it (counts, stamp check, coalescing), reading only its
        stamp; its raw samples are kept as bytes and decoded once per coalesced run."""
        sec, nsec = lay.stamp.unpack_from(data, 4)
        return self._take_planned(plan, (sec * 1_000_000_000 + nsec) * 1e-9, data, 0,
                                  received_s, lay.axes)

    def _take_planned(self, plan: BlockPlan, t0_s: float, data: bytes, base: int,
                      received_s: float | None, axes: Any) -> float | None:
        """:meth:`_add_planned_block` of a block stamped ``t0_s`` whose message starts at
        ``data[base]`` (``axes``: its layout's, for the gravity check)."""
        sid, fs_hz, n, span_s, at, stop, raw = plan
        inputs = self.inputs
        inputs.matched_messages += 1
        inputs.matched_samples += n
        inputs.routed[sid] += n
        counters = self.counters
        counters["block_messages"] += 1
        t_last = t0_s + span_s
        c = self._clock(sid, received_s, t_last)
        if c:  # the sensor's clock is off: its stamps moved onto the receive clock
            t0_s, t_last = t0_s - c, t_last - c
        if received_s is not None and received_s > self._received_in:
            self._received_in = received_s
        cfg = self.config  # (the rule called directly: once per block)
        if not stamps_plausible(t0_s, t_last, received_s, cfg.stamp_past_tolerance_s,
                                cfg.stamp_future_tolerance_s):
            assert received_s is not None
            self._refused(sid, t_last - received_s)
            return None
        counters["samples"] += n
        samples = data[base + at:base + stop]
        if sid in self._gravity_block:
            self.gravity.add_rows(sid, np.frombuffer(samples, dtype=raw[0]).reshape(-1, raw[1]),
                                  axes)
        self._coalesce(sid, t0_s, fs_hz, samples, n, raw)
        return t_last

    def add_serialized_vector(self, data: bytes, topic: str = DEFAULT_IMU_TOPIC,
                              type_name: str = IMU, received_s: float | None = None) -> float | None:
        """One serialized sensor_msgs/Imu or geometry_msgs/AccelStamped (``type_name``) received
        on ``topic``: its stamp (corrected for its sensor's clock) when taken, else None
        (counted)."""
        what = "Imu" if type_name == IMU else "AccelStamped"
        try:
            m = decode_imu(data) if type_name == IMU else decode_accel_stamped(data)
        except CdrError as exc:
            self._decode_error(what, exc)
            return None
        return self._ingest_vector(topic, m.frame_id, m.stamp_ns * 1e-9, (m.ax, m.ay, m.az),
                                   received_s)

    # -- anemometers (the wind branch: never a data time of the step schedule) -----------------
    def add_serialized_wind(self, data: bytes, topic: str, type_name: str | None = None,
                            received_s: float | None = None) -> None:
        """One serialized Vector3Stamped / TwistStamped of an anemometer's ``topic``: kept, and
        judged and counted at the next full update (:class:`~vivride_ros.wind.ingest.
        WindInput`)."""
        if self.wind is not None:
            self.wind.input.add_serialized(data, topic, type_name, received_s)

    def add_serialized_wind_batch(self, datas: Sequence[bytes] | np.ndarray, topic: str,
                                  type_name: str | None = None,
                                  received_s: np.ndarray | None = None) -> None:
        """Many anemometer messages of one topic (offline), each judged as by
        :meth:`add_serialized_wind`."""
        if self.wind is not None:
            self.wind.input.add_serialized_batch(datas, topic, type_name, received_s)

    # -- the data time a vector message makes (replay's schedule, without adding it) -----------
    def _taker(self, topic: str, frame_id: str) -> str | None:
        """The configured sensor a vector message on ``topic`` with ``frame_id`` reaches
        (:meth:`ingest_vector`'s routing and :meth:`add_imu`'s check, nothing counted)."""
        entry = self.inputs.topics.get(topic)
        s = None if entry is None else (entry.sole or entry.by_frame_id.get(frame_id))
        return s.id if s is not None and s.id in self.sensors else None

    def vector_data_time(self, data: bytes, topic: str = DEFAULT_IMU_TOPIC,
                         type_name: str = IMU, received_s: float | None = None,
                         feed_clock: bool = False) -> float | None:
        """What :meth:`add_serialized_vector` would return for ``data`` (its stamp, corrected,
        when it would be taken, else None), without adding it: the data time the live node
        steps on. ``feed_clock``: the message feeds its sensor's clock estimate here (a replay
        that adds it later with ``feed_clock=False``), else its correction is looked up."""
        try:
            m = decode_imu(data) if type_name == IMU else decode_accel_stamped(data)
        except CdrError:
            return None
        t = m.stamp_ns * 1e-9
        sid = self._taker(topic, m.frame_id)
        if sid is None:
            return None
        if feed_clock:
            t -= self._clock(sid, received_s, t)
        else:
            t -= self.clocks.correction_at(sid, math.nan if received_s is None else received_s)
        return t if self._stamps_plausible(t, t, received_s) else None

    def vector_data_times(self, datas: Sequence[bytes] | np.ndarray | DecodedVectors,
                          topic: str = DEFAULT_IMU_TOPIC, type_name: str = IMU,
                          received_s: np.ndarray | None = None,
                          feed_clock: bool = False) -> np.ndarray:
        """:meth:`vector_data_time` of many messages of one topic (a chunk's (n, length) rows
        or a list of bytes, or those messages already decoded by
        :func:`~vivride_ros.decode.decode_vectors`; ``received_s`` per message, in arrival
        order): NaN where a message would not be taken. Decoded as
        :meth:`add_serialized_vector_batch` decodes them."""
        dec = datas if isinstance(datas, DecodedVectors) else decode_vectors(datas, type_name)
        out = np.full(dec.n, np.nan)
        names, codes, t, idx = dec.names, dec.codes, dec.t_s, dec.index
        if not idx.size:
            return out
        r = None if received_s is None else np.asarray(received_s, dtype=float)[idx]
        if r is not None and feed_clock:
            k = self._note_batch(r)
            if k is not None:  # the receive clock goes back at a message: before, then after
                cut = int(idx[k])
                rs = np.asarray(received_s, dtype=float)
                out[:cut] = self.vector_data_times(dec.rows(0, cut), topic, type_name, rs[:cut],
                                                   True)
                out[cut:] = self.vector_data_times(dec.rows(cut, dec.n), topic, type_name,
                                                   rs[cut:], True)
                return out
        sids = [self._taker(topic, name) for name in names]
        ids = list(dict.fromkeys(x for x in sids if x is not None))
        per_msg = np.array([-1 if x is None else ids.index(x) for x in sids], dtype=np.intp)[codes]
        takes = per_msg >= 0
        received_in = self._received_in  # (a look ahead, not a message taken in)
        t, ok = self._judged_many(ids, per_msg, t, r, feed_clock)
        self._received_in = received_in
        if ok is not None:
            takes &= ok
        out[idx[takes]] = t[takes]
        return out

    def add_serialized_imu(self, data: bytes, received_s: float | None = None,
                           topic: str = DEFAULT_IMU_TOPIC) -> float | None:
        """One serialized sensor_msgs/Imu (:meth:`add_serialized_vector`)."""
        return self.add_serialized_vector(data, topic, IMU, received_s)

    def add_serialized_vector_batch(self, datas: Sequence[bytes] | np.ndarray | DecodedVectors,
                                    topic: str = DEFAULT_IMU_TOPIC, type_name: str = IMU,
                                    received_s: np.ndarray | None = None,
                                    feed_clock: bool = True) -> None:
        """Many serialized Imu / AccelStamped messages of one topic (offline; or those messages
        already decoded by :func:`~vivride_ros.decode.decode_vectors`): each judged exactly as
        by :meth:`add_serialized_vector` (``received_s`` per message), decoded vectorised.
        ``feed_clock`` False: they fed the clock estimate before (:meth:`vector_data_times`
        with ``feed_clock``), their corrections are looked up."""
        what = "Imu" if type_name == IMU else "AccelStamped"
        dec = datas if isinstance(datas, DecodedVectors) else decode_vectors(datas, type_name)
        for _, why in dec.bad:
            self._decode_error(what, CdrError(why))
        if not dec.index.size:
            return
        received = None if received_s is None else np.asarray(received_s, dtype=float)
        if dec.bad and received is not None:
            received = received[dec.index]
        self._ingest_coded(topic, dec.names, dec.codes, dec.t_s, dec.accel, received, feed_clock)

    def add_serialized_imu_batch(self, datas: Sequence[bytes], received_s: np.ndarray | None = None,
                                 topic: str = DEFAULT_IMU_TOPIC) -> None:
        """Many serialized Imu messages (:meth:`add_serialized_vector_batch`)."""
        self.add_serialized_vector_batch(datas, topic, IMU, received_s)

    def flush(self) -> None:
        """Hand coalesced blocks and batched Imu samples to the tracker."""
        self._flush_blocks()
        for sid, run in self._imu_pending.items():
            taken = run.take()
            if taken is not None:
                self.tracker.add_samples(sid, taken[0], self.sensors[sid].to_ms2(taken[1]))
        self._imu_pending.clear()

    # -- step -----------------------------------------------------------------------------------
    def _limit_m(self, frequency_hz: float) -> float:
        """The smallest limit at a frequency: closure or comfort amplitude, m."""
        close = self.config.advisory.closure_coefficient_m_hz / frequency_hz
        comfort = self.comfort_limits(frequency_hz)
        return min(close, comfort) if math.isfinite(comfort) else close

    def _minor(self, now_s: float) -> dict[int, ComponentStatus]:
        """Components far below every limit and not growing, estimated at the full updates whose
        :func:`update_index` is a multiple of ``MINOR_EVERY`` (and at their first): their last
        status stands in between (it carries its time). From
        ``MINOR_CRITICALITY`` of its limit a component needs ``1 - MINOR_CRITICALITY`` of the
        limit in growth to matter: at the 60 s ramp's 4.2 mm/s, 18 s, more than the skip."""
        last = self._last_out
        period = self.tracker.params.update_period_s
        if last is None or update_index(now_s, period) % MINOR_EVERY == 0:
            return {}
        sigma = self.config.advisory.growth_sigma
        return {st.key: st for st in last.components
                if st.criticality < MINOR_CRITICALITY and not growing(st.now, sigma)
                and st.now.time_s > now_s - (MINOR_EVERY - 0.5) * period}

    def _statuses(self, result: TrackerResult, now: Sequence[ComponentNow],
                  full: bool, carried: Mapping[int, ComponentStatus] | None = None
                  ) -> tuple[ComponentStatus, ...]:
        """Every component's status: its amplitude of now, or for a tracked mode without one
        (its support not yet filled or broken by a gap) the long-window estimate; ``carried``:
        minor components not re-estimated at this update (their last status)."""
        states = {t.track_id: t for t in result.tracks}
        sigma = self.config.advisory.growth_sigma
        out = []
        if full:
            for c in now:
                self.growth.add(c)
            self.growth.forget({c.key for c in now} | {t.track_id for t in result.tracks})
            self.exposure.add(now, {c.key: c.frequency_hz for c in self.nowcast.components})
        # (the forecasts before the rates replace c's own)
        both = [self.growth.rate_and_forecast(c) for c in now]
        rates = [r for r, _ in both]
        trend = {c.key: r[2] for c, r in zip(now, rates)}
        nominal = {c.key: fc for c, (_, fc) in zip(now, both)}
        now = [replace(c, growth_rate_m_s=r[0], growth_rate_std_m_s=r[1]) for c, r in zip(now, rates)]
        for c in now:
            if growing(c, sigma):
                since = self._growing_since.setdefault(c.key, c.time_s)
            else:
                self._growing_since.pop(c.key, None)
                since = c.time_s
            out.append(assess(c, states[c.key].state in _ACTIVE if c.key in states else False,
                              self.comfort_limits, c.time_s - since, trend[c.key], nominal[c.key]))
        if full:  # a growth established holds while the amplitude does (comfort over a crossing)
            cfg = self.config.advisory
            self.exposure.note_growth(out, cfg.sustained_growth_s, cfg.growth_sigma)
        live = {c.key for c in self.nowcast.components}
        if full:  # a key of no component now (an untracked key is reused) starts afresh
            self._growing_since = {k: v for k, v in self._growing_since.items() if k in live}
        if carried:
            out.extend(st for key, st in carried.items() if key in live)
        if full:
            have = {c.key for c in now} | set(self.nowcast.merged) | set(carried or ())
            for t in result.tracks:
                if t.track_id not in have and (t.state in _ACTIVE or t.last_seen_s >= result.time_s):
                    fallback = ComponentNow(t.track_id, t.frequency_hz, t.frequency_std_hz,
                                            t.bridge_mode_index, True, t.state, result.time_s,
                                            t.amplitude_m, t.amplitude_std_m, math.nan, math.nan,
                                            result.window_s, t.sensor_ids, t.sensor_amplitude_m)
                    out.append(assess(fallback, t.state in _ACTIVE, self.comfort_limits))
            for u in result.unmodelled:  # guard-band motion without an amplitude of now yet
                if not u.in_band and u.key not in have and u.key in live:
                    fallback = ComponentNow(u.key, u.frequency_hz, u.frequency_std_hz,
                                            u.mode_index, False,
                                            TrackState.QUIET, result.time_s, u.amplitude_m,
                                            u.amplitude_std_m, math.nan, math.nan,
                                            result.window_s, u.sensor_ids, u.sensor_amplitude_m)
                    out.append(assess(fallback, False, self.comfort_limits))
        return tuple(sorted(out, key=lambda c: -c.criticality))

    def _decide(self, statuses: Sequence[ComponentStatus],
                rows_wanted: bool) -> tuple[Decision, tuple[ComfortRow, ...]]:
        """Closure on every component's amplitude of now; comfort over a crossing, of every
        component at once (:func:`~vivride_ros.advisory.decide_crossing`); the comfort rows are
        that joint comfort."""
        cfg = self.config.advisory
        shapes = {t.track_id: t for t in self._last_result.tracks} if self._last_result else {}
        motions = []
        kept = {}  # (a status the last step judged, a safety step's carried one: its motion)
        for st in statuses:
            got = self._motions.get(id(st))
            if got is None or got[0] is not st:
                tr = shapes.get(st.now.key)
                if tr is not None and not tr.shape_ok:  # the long window's shape check: say so
                    note = tr.shape_note
                else:  # no configured mode near it (the shape note says so when checked)
                    note = unmodelled_note(st.now.frequency_hz, st.now.mode_index,
                                           self.tracker.modes, (self.tracker.params.band_lo_hz,
                                                                self.tracker.params.band_hi_hz))
                if st.now.frequency_hz > self.config.comfort_max_hz:  # how comfort is judged
                    beyond = beyond_note(self.config.comfort_max_hz)
                    note = f"{note}; {beyond}" if note else beyond
                got = (st, crossing_motion(st, self.exposure, cfg, note))
            kept[id(st)] = got
            motions.append(got[1])
        self._motions = kept
        decision, joint = decide_crossing(motions, self._parts, cfg)
        if not rows_wanted:
            return decision, ()
        speeds = np.asarray(cfg.speeds_kmh(), dtype=float).tolist()
        rows: list[ComfortRow] = []
        for i, vehicle in enumerate(cfg.vehicles):
            # (tolist: the same Python floats as float() of each element, in one call per array)
            rows.extend(ComfortRow(vehicle, *r) for r in zip(
                speeds, joint.ovtv[i].tolist(), comfort_label_many(joint.ovtv[i]),
                joint.msdv[i].tolist(), joint.msi_percent[i].tolist(),
                joint.exposure_s[i].tolist()))
        return decision, tuple(rows)

    def tick(self, now_s: float) -> PipelineOutput | None:
        """One time of the step grid: a full update when ``update_period_s`` has passed since the
        last (or time went back), else a safety step; None when that safety step had nothing to
        re-estimate (no component near a limit: nothing changed)."""
        period = self.tracker.params.update_period_s
        last = self._last_full_s
        if last is None or self._last_out is None or now_s < last or now_s - last >= period - 1e-6:
            return self.step(now_s)
        return self._safety_step(now_s)

    def _safety_step(self, now_s: float) -> PipelineOutput | None:
        """Re-estimate the watched components and pass on a decision only if it restricts more
        than the advisory in force (relaxing is left to the full updates: a safety step can
        only escalate, so nothing is watched while the advisory is CLOSURE)."""
        last = self._last_out
        assert last is not None
        current = self.hold.current
        if not self._watch or (current is not None and current.level == Level.CLOSURE):
            return None
        self.flush()
        now = self.nowcast.estimate(now_s, keys=self._watch)
        if not now:
            return None
        result = self._last_result
        assert result is not None
        statuses = self._statuses(result, now, full=False)
        # every component's comfort counts: the others' last statuses beside the re-estimated
        merged = {c.key: c for c in last.components}
        merged.update({c.key: c for c in statuses})
        try:
            decision, _ = self._decide(sorted(merged.values(), key=lambda c: -c.criticality),
                                       rows_wanted=False)
        except (ValueError, ArithmeticError):
            return None  # counted at the next full update, which re-evaluates everything
        decision = gate(self._founded(decision, last.evidence), current, self._gated)
        self._watch = {st.key for st in statuses if st.watch(2.0 * self.tracker.params.update_period_s)}
        if decision is None or (current is not None and more_restrictive(current, decision)):
            return None
        advisory, changed = self.hold.step(decision, now_s)
        self._held = False
        newest = self.tracker.newest_sample_time_s()
        return replace(last, time_s=now_s, data_time_s=newest if newest is not None else now_s,
                       decision=decision, advisory=annotate(advisory, self.blind_status, False),
                       advisory_since_s=self.hold.since_s,
                       advisory_changed=changed, full_update=False,
                       components=tuple(sorted(merged.values(), key=lambda c: -c.criticality)))

    @staticmethod
    def _founded(decision: Decision | None, evidence: bool) -> Decision | None:
        """No NORMAL without evidence: from partial data only restrictions are decided."""
        if decision is None or evidence or decision.level != Level.NORMAL:
            return decision
        return None

    def step(self, now_s: float) -> PipelineOutput:
        """A full update at ``now_s``: estimator, amplitude of now, decision; never raises for bad
        data.

        The estimator holds a full window (``evidence``) only after ``min_fill * window_s`` of
        data (start, gap); before that the decision uses whatever the safety path sees, and only
        a restriction is passed on (NORMAL would be unfounded: the advisory in force is held, or
        nothing is published).
        """
        self.flush()
        # the wind branch: its statistics, watches and the classifier's persistence prior (none
        # without anemometers or wind data: the tracker's update is then exactly as without)
        wind = self.wind.update(now_s) if self.wind is not None else None
        result = self.tracker.update(now_s, axis_checks=self.gravity.evaluate(),
                                     prior=None if wind is None else wind.prior)
        if wind is not None:
            wind = self.wind.events(wind, result.tracks)  # type: ignore[union-attr]
        self._last_result = result
        self._last_full_s = now_s
        evidence = not result.stale
        self.exposure.observed(now_s, self.tracker.params.update_period_s, evidence)
        blind = self.blind_status = self.blind_watch.update(
            result.observability, now_s,
            {h.sensor_id: h.evidence for h in result.sensor_health if h.evidence})
        carried = self._minor(now_s)
        self.nowcast.refresh(result.tracks, now_s, warming_up=result.stale, skip=carried,
                             update_index=update_index(now_s, self.tracker.params.update_period_s),
                             unmodelled=result.unmodelled)
        now = self.nowcast.estimate(now_s)
        statuses = self._statuses(result, now, full=True, carried=carried)
        decision: Decision | None = None
        rows: tuple[ComfortRow, ...] = ()
        comfort_level, comfort_msg = "OK", f"method {self.config.comfort_method}"
        if evidence or now:
            try:
                decision, rows = self._decide(statuses, rows_wanted=True)
            except (ValueError, ArithmeticError) as exc:  # a comfort model fault must not kill the node
                self._comfort_errors += 1
                self._last_comfort_error = str(exc)
                comfort_level, comfort_msg = "ERROR", f"comfort evaluation failed: {exc}"
        # A blind node cannot relax. While the whole estimator is only warming up (a start, the
        # return after a gap: no full window anywhere, every sensor filling) the safety path
        # sees every sensor's partial data and NORMAL is refused anyway (_founded): no more gate.
        self._gated = blind.blind and not (blind.warming_up and result.stale)
        decision = gate(self._founded(decision, evidence), self.hold.current, self._gated)
        decision = with_precaution(decision, blind, self.config.blind, self.config.advisory, now_s)
        if decision is None:
            rows = ()
        advisory, changed = self.hold.step(decision, now_s)
        self._held = decision is None
        advisory = annotate(advisory, blind, self._held)
        self._watch = {st.key for st in statuses if st.watch(2.0 * self.tracker.params.update_period_s)}
        if decision is None and advisory is not None and comfort_level == "OK":
            comfort_level, comfort_msg = "WARN", ("blind: holding the last advisory" if blind.blind
                                                  else "no fresh estimate: holding the last advisory")
        if evidence:
            self._restart_unconfirmed = None  # the restarted estimator holds a full window
        health = tuple(self._with_clock(self._health_view(h)) for h in result.sensor_health)
        est_level, est_msg = self._estimator_status(result)
        if not evidence and now:
            est_msg += (f"; warming up ({len(now)} component(s) from partial data): "
                        "restrictions only, no NORMAL before a full window")
        if blind.blind:
            # flagged or stale sensors (or none at all) leave the mode unseen: an ERROR; only
            # windows still filling (a start, the return after a gap): a WARN
            est_level = max(est_level, "WARN" if blind.warming_up else "ERROR",
                            key=_HEALTH_RANK.__getitem__)
            est_msg += (f"; {blind.text}: the advisory cannot relax on the data (blind for "
                        f"{blind.blind_for_s(now_s):.0f} s, blind_policy "
                        f"{self.config.blind.policy})")
        out = PipelineOutput(
            time_s=now_s,
            data_time_s=result.newest_sample_time_s if result.newest_sample_time_s is not None else now_s,
            is_viv=result.is_viv,
            stale=result.stale,
            window_s=result.window_s,
            sensors_ok=result.sensors_ok,
            dominant_index=result.dominant_index,
            tracks=result.tracks,
            decision=decision,
            advisory=advisory,
            advisory_since_s=self.hold.since_s,
            advisory_changed=changed,
            comfort_rows=rows,
            sensor_health=health,
            estimator_level=est_level,
            estimator_message=est_msg,
            estimator_values={
                "tracks": len(result.tracks), "is_viv": result.is_viv, "stale": result.stale,
                "sensors_ok": result.sensors_ok, "window_s": result.window_s,
                "unknown_sensor_ids": ",".join(self._unknown_ids),
                "unmatched_inputs": ",".join(f"{t}[{f}]" for t, f in self.inputs.unmatched),
                **self.inputs.counters(),
                "stamp_rejected_ids": ",".join(self._stamp_ids),
                "clock_jumps": self.receive_clock.jumps,
                "last_clock_jump": _jump_text(self.receive_clock.last_jump),
                "clock_corrections": ",".join(
                    f"{k}:{v:+.3f}" for k, v in self.clocks.corrections(self._received_in).items()
                    if v),
                "last_decode_error": self._last_decode_error,
                "components": len(statuses), "evidence": evidence,
                "unmodelled": "; ".join(u.describe((self.tracker.params.band_lo_hz,
                                                    self.tracker.params.band_hi_hz))
                                        for u in result.unmodelled),
                "blind": blind.blind, "unobserved_modes": ",".join(blind.unobserved),
                "restoring_sensors": ";".join(blind.restoring),
                "blind_since_s": "none" if not blind.blind else f"{blind.since_s:.3f}",
                "observability": "" if result.observability is None else result.observability.values(),
                **self.counters,
                **_criteria_values(result),
            },
            comfort_level=comfort_level,
            comfort_message=comfort_msg,
            comfort_values={"method": self.config.comfort_method,
                            "road_class": self.config.road_class or "none",
                            "errors": self._comfort_errors, "last_error": self._last_comfort_error},
            components=statuses,
            full_update=True,
            evidence=evidence,
            bridge_modes=tuple((mode_label(self.tracker.modes, i), m.frequency_hz)
                               for i, m in enumerate(self.tracker.modes)),
            blind=blind.blind,
            unobserved_modes=blind.unobserved,
            restoring_sensors=blind.restoring,
            blind_since_s=blind.since_s,
            observability=result.observability,
            wind=wind,
        )
        self._last_out = out
        return out

    def advisory_in_force(self) -> Decision | None:
        """The advisory in force as published: the hold's, its reason led by the unobserved
        modes while blind (:func:`vivride_ros.blind.annotate`)."""
        return annotate(self.hold.current, self.blind_status, self._held)

    @staticmethod
    def _health_view(h: Any) -> SensorHealthView:
        return SensorHealthView(
            sensor_id=h.sensor_id, level=_HEALTH_NAMES.get(int(h.status), "ERROR"), message=h.message,
            values={"samples": h.samples, "nan_dropped": h.nan_dropped, "out_of_order": h.out_of_order,
                    "duplicates": h.duplicates, "gaps": h.gaps, "rate_mismatch": h.rate_mismatch,
                    "late_dropped": h.late_dropped,
                    "fs_hz": "unknown" if h.fs_hz is None else f"{h.fs_hz:g}",
                    "rate_changes": h.rate_changes,
                    "last_sample_time_s": "none" if h.last_sample_time_s is None else f"{h.last_sample_time_s:.3f}",
                    "window_fill": f"{h.window_fill:.2f}",
                    "evidence": h.evidence or "yes",
                    "clipped_fraction": f"{h.clipped_fraction:.2f}",
                    "saturated_beyond_use": bool(h.saturated_beyond_use)})

    def _with_clock(self, view: SensorHealthView) -> SensorHealthView:
        """A sensor's status with its clock (:meth:`ClockOffsets.status`): the offset and
        correction among its values; a WARN or ERROR of the clock raises its level (a STALE
        one stays) and is named."""
        st = self.clocks.status(view.sensor_id, self._received_in)
        level, msg = with_clock_status(view.level, view.message, st)
        return replace(view, level=level, message=msg, values={**view.values, **st.values()})

    def _estimator_status(self, r: TrackerResult) -> tuple[str, str]:
        """(level, message): ERROR (no configured sensor got data) over STALE over ERROR (shape)
        over WARN over OK; every problem found is named.

        An active track whose measured shape contradicts the configured mode is a WARN (MAC
        below ``shape_mac_warn``, or no configured mode at its frequency), an ERROR below
        ``shape_mac_error``; the message names the mode and the best alternative.
        """
        level, parts = "OK", []
        if r.stale:
            level = "STALE"
            parts.append(f"only {r.sensors_ok} sensor(s) with a full window (need "
                         f"{self.tracker.params.min_sensors}); advisory held")
        if self._restart_unconfirmed is not None:
            level = "ERROR"
            parts.insert(0, f"the receive clock went back ({_jump_text(self._restart_unconfirmed)}:"
                            " a re-play, a restarted simulation or a stepped clock): estimation "
                            "restarted from the new time, the advisory in force held (stale) "
                            "until a full window")
        c, inp = self.counters, self.inputs
        if inp.unmatched_messages and not inp.matched_messages:
            level = "ERROR"
            parts.append("no configured sensor got data: " + inp.unmatched_text())
        elif inp.unmatched_messages:
            level = "WARN" if level == "OK" else level
            parts.append(f"{inp.unmatched_messages} message(s) matched no sensor "
                         f"({', '.join(f'{t} frame_id {f!r}' for t, f in inp.unmatched)})")
        if c["unknown_id_messages"] or c["malformed_messages"] or c["no_vertical_axis_messages"]:
            level = "WARN" if level == "OK" else level
            parts.append(f"{c['unknown_id_messages']} message(s) for unknown sensor ids "
                         f"{self._unknown_ids}, {c['malformed_messages']} malformed "
                         f"message(s), {c['no_vertical_axis_messages']} without the vertical axis")
        if self.counters["decode_errors"]:
            level = "WARN" if level == "OK" else level
            parts.append(f"{self.counters['decode_errors']} message(s) that do not decode "
                         f"skipped (last: {self._last_decode_error})")
        if self.counters["stamp_rejected"]:
            level = "WARN" if level == "OK" else level
            cfg = self.config
            parts.append(f"{self.counters['stamp_rejected']} message(s) stamped outside "
                         f"-{cfg.stamp_past_tolerance_s:g}..+{cfg.stamp_future_tolerance_s:g} s "
                         f"of their receive time refused (last {self._last_stamp_offset_s:+.3g} s) "
                         f"from {self._stamp_ids}")
        dom = r.dominant
        if not r.stale:
            shape = ""  # the shape check of a track that drives the advisory
            if dom is not None and dom.state in _ACTIVE and math.isfinite(dom.shape_mac):
                shape = f", shape MAC {dom.shape_mac:.2f}"
            parts.append("no mode tracked" if dom is None else
                         f"{dom.state_name} {dom.frequency_hz:.3f} Hz, {dom.amplitude_m:.3f} m "
                         f"(track {dom.track_id}{shape})")
            # the VIV criteria of the tracks that are, or may become, VIV (largest first)
            for tr in _candidates(r)[:3]:
                parts.append(f"track {tr.track_id} {tr.frequency_hz:.3f} Hz "
                             f"{tr.amplitude_m:.4f} m {tr.state_name}: {tr.evidence.describe()}")
            # narrow-band motion the configured model does not cover (guard.py): named, a WARN
            p = self.tracker.params
            band = (p.band_lo_hz, p.band_hi_hz)
            for u in r.unmodelled:
                level = max(level, "WARN", key=_HEALTH_RANK.__getitem__)
                parts.append(f"unmodelled motion {u.describe(band)}")
            # a configured mode shape the data contradict, for a track that drives the advisory
            for tr in r.tracks:
                if tr.state in _ACTIVE and not tr.shape_ok:
                    bad = "ERROR" if tr.shape_mac < p.shape_mac_error else "WARN"  # NaN: WARN
                    level = max(level, bad, key=_HEALTH_RANK.__getitem__)
                    parts.append(f"track {tr.track_id}: {tr.shape_note}")
        return level, "; ".join(parts)

