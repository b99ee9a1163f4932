"""The one place that chains ingest -> estimation -> comfort -> advisory.

Used by the live node and by ``vivride replay`` alike, so both give the same answers: a difference
between live and offline results is a bug by construction. Pure Python (no ROS): the callers
convert messages into the plain calls :meth:`Pipeline.add_block` / :meth:`Pipeline.add_imu` and
call :meth:`Pipeline.step` every ``update_period_s`` of data (or ROS) time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .advisory import AdvisoryConfig, AdvisoryHold, Decision, VivInput, decide, merge_restrictive
from .estimation import SensorConfig, TrackerParams, TrackerResult, TrackEstimate, TrackState, VivTracker
from .bag.cdr_fast import CdrError, decode_acceleration_block, decode_imu, decode_imu_many
from .estimation.buffer import MAX_BLOCK_SAMPLES, MAX_SAMPLE_RATE_HZ

#: Axis used for VIV (vertical).
VERTICAL_AXIS = "z"
#: Most samples coalesced per sensor before they are handed to the tracker.
_COALESCE_MAX = 1 << 16


@dataclass(frozen=True)
class ComfortArrays:
    """Comfort of one vehicle type over candidate speeds for one VIV input (arrays over speeds)."""

    ovtv: np.ndarray
    msdv: np.ndarray
    msi_percent: np.ndarray
    exposure_s: np.ndarray
    comfort_label: tuple[str, ...]


#: evaluate(vehicle, speeds_kmh, frequency_hz (NaN: no VIV), amplitude_m) -> ComfortArrays
ComfortEvaluator = Callable[[str, np.ndarray, float, float], ComfortArrays]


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


#: Default plausibility window of a sample stamp around its receive time (the node clock live,
#: the log time offline), s: stamps further ahead or behind are refused and counted.
STAMP_FUTURE_TOLERANCE_S = 5.0
STAMP_PAST_TOLERANCE_S = 60.0
#: Sensor ids with refused stamps named on /diagnostics (the count goes on).
MAX_NAMED_IDS = 16


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of the chain (the node's parameters of the same names)."""

    bridge_name: str = "bridge"
    comfort_method: str = "table"
    road_class: str | None = "A"
    advisory: AdvisoryConfig = AdvisoryConfig()
    stamp_future_tolerance_s: float = STAMP_FUTURE_TOLERANCE_S
    stamp_past_tolerance_s: float = STAMP_PAST_TOLERANCE_S


_ACTIVE = (TrackState.ONSET, TrackState.LOCKED, TrackState.DECAYING)
_HEALTH_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


@dataclass(frozen=True)
class ScheduleGap:
    """An empty stretch of data time the schedule skipped: ``skipped_steps`` grid times between
    ``from_s`` and ``to_s`` (the data time that ended it) were not stepped."""

    from_s: float
    to_s: float
    skipped_steps: int


class StepSchedule:
    """When the pipeline steps: at every ``period_s`` of data time, driven by the data.

    The first data time ``t0`` fixes the grid ``t0 + k * period_s``; :meth:`advance` returns the
    grid times that the data time ``t_s`` has reached since the last call. The live node and
    ``vivride replay`` both step through this one schedule, so they step at the same data times.

    Steps happen only where there is data. ``max_catch_up`` bounds the steps one call may return
    (None: unbounded): when the data jumps further ahead (an empty stretch of a recording, one
    message logged decades off), only the first ``max_catch_up`` grid times after the previous
    data are due (they report the data as stale), the rest of the stretch is skipped in O(1)
    keeping the grid's phase, and the skip is recorded (:attr:`gaps`, the first
    :data:`MAX_GAPS_KEPT`; :attr:`gap_count`, :attr:`skipped_steps` in total). Non-finite data
    times are ignored.
    """

    #: Gaps kept in :attr:`gaps` (the counters go on).
    MAX_GAPS_KEPT = 100

    def __init__(self, period_s: float, max_catch_up: int | None = None) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s: must be > 0, got {period_s!r}")
        if max_catch_up is not None and max_catch_up < 1:
            raise ValueError(f"max_catch_up: must be >= 1 or None, got {max_catch_up!r}")
        self.period_s = float(period_s)
        self.max_catch_up = max_catch_up
        self.next_s: float | None = None
        self.gaps: list[ScheduleGap] = []
        self.gap_count = 0
        self.skipped_steps = 0

    def advance(self, t_s: float) -> list[float]:
        """Step times due now that the data has reached ``t_s`` (oldest first)."""
        if not math.isfinite(t_s):
            return []
        if self.next_s is None:
            self.next_s = t_s + self.period_s
            return []
        if t_s < self.next_s:
            return []
        n_due = int((t_s - self.next_s) // self.period_s) + 1
        limit = n_due if self.max_catch_up is None else min(n_due, self.max_catch_up)
        due: list[float] = []
        for _ in range(limit):
            due.append(self.next_s)
            self.next_s += self.period_s
        if n_due > limit:  # an empty stretch: skip it in O(1), on the same grid
            skipped = n_due - limit
            gap_from = self.next_s
            self.next_s += skipped * self.period_s
            while self.next_s <= t_s:  # float rounding of the multiplication
                self.next_s += self.period_s
            self.gap_count += 1
            self.skipped_steps += skipped
            if len(self.gaps) < self.MAX_GAPS_KEPT:
                self.gaps.append(ScheduleGap(gap_from, t_s, skipped))
        return due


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
    ) -> None:
        self.config = config
        self.sensors = {s.id: s for s in sensors}
        self.tracker = VivTracker(sensors, modes=modes, params=tracker_params)
        self.comfort = comfort
        self.hold = hold if hold is not None else AdvisoryHold(hold_s=config.advisory.hold_s)
        self.counters = {"blocks": 0, "imu": 0, "no_vertical_axis": 0, "bad_block": 0,
                         "stamp_rejected": 0, "decode_errors": 0}
        self._last_decode_error = ""
        self._stamp_ids: list[str] = []
        self._last_stamp_offset_s = math.nan
        self._comfort_errors = 0
        self._last_comfort_error = ""
        self._imu_pending: dict[str, tuple[list[float], list[float]]] = {}
        self._blocks: dict[str, list[Any]] = {}  # sensor -> [t0_s, fs_hz, [arrays], n]

    def new_schedule(self) -> StepSchedule:
        """The step schedule of this pipeline (node and replay both use it): one step every
        ``update_period_s`` of data time; across an empty stretch of data, the steps until the
        data would be reported stale (``stale_timeout_s``) and then a skip."""
        p = self.tracker.params
        steps = int(math.ceil(max(p.stale_timeout_s, 2 * p.update_period_s) / p.update_period_s))
        return StepSchedule(p.update_period_s, max_catch_up=steps + 1)

    # -- ingest ---------------------------------------------------------------------------------
    def _stamp_ok(self, sensor_id: str, first_s: float, last_s: float,
                  received_s: float | None) -> bool:
        """Whether stamps ``first_s``..``last_s`` are plausible for data received at
        ``received_s`` (None: not judged); a refusal is counted and the sensor named."""
        if received_s is None or not math.isfinite(received_s):
            return True
        cfg = self.config
        if (math.isfinite(first_s) and math.isfinite(last_s)
                and received_s - cfg.stamp_past_tolerance_s <= first_s
                and last_s <= received_s + cfg.stamp_future_tolerance_s):
            return True
        self.counters["stamp_rejected"] += 1
        off = last_s - received_s if math.isfinite(last_s) else math.nan
        self._last_stamp_offset_s = off
        name = str(sensor_id)[:64]
        if name not in self._stamp_ids and len(self._stamp_ids) < MAX_NAMED_IDS:
            self._stamp_ids.append(name)
        return False

    def add_block(self, sensor_id: str, t0_s: float, fs_hz: float, samples: Sequence[float] | np.ndarray,
                  axis_names: Sequence[str] = (VERTICAL_AXIS,), sequence: int | None = None,
                  received_s: float | None = None) -> float | None:
        """One AccelerationBlock: raw samples row-major [sample][axis]; the vertical axis is used.

        Calibration (sensors.yaml ``scale``/``offset``) is applied here. Malformed blocks (length
        not a multiple of the axis count, more than MAX_BLOCK_SAMPLES values, no vertical axis)
        are counted, never raised; so is a block without ``axis_names`` (its samples cannot be
        read: AccelerationBlock.msg), live as offline. With ``received_s`` (the node clock live,
        the log time offline) a block stamped outside ``[received_s - stamp_past_tolerance_s,
        received_s + stamp_future_tolerance_s]`` is refused and counted.

        Returns the time of the block's last sample when the block was taken (the data time the
        step schedule follows), else None.
        """
        self.counters["blocks"] += 1
        cfg = self.sensors.get(sensor_id)
        axes = list(axis_names)
        if not axes:  # len(samples) = n_samples * len(axis_names) (AccelerationBlock.msg)
            self.counters["bad_block"] += 1
            return None
        if VERTICAL_AXIS not in axes:
            self.counters["no_vertical_axis"] += 1
            return None
        x = np.asarray(samples, dtype=float)
        if x.ndim != 1 or x.size % len(axes) or x.size > MAX_BLOCK_SAMPLES:
            self.counters["bad_block"] += 1
            return None
        z = x.reshape(-1, len(axes))[:, axes.index(VERTICAL_AXIS)]
        valid = math.isfinite(t0_s) and 0 < fs_hz <= MAX_SAMPLE_RATE_HZ  # False for NaN
        t_last = t0_s + (z.size - 1) / fs_hz if valid and z.size else t0_s
        if not self._stamp_ok(sensor_id, t0_s, t_last, received_s):
            return None
        if cfg is None or not valid:
            self._flush_blocks(sensor_id)
            self.tracker.add_block(sensor_id, t0_s, fs_hz, z, sequence=sequence)
            return t_last if cfg is not None and valid and z.size else None
        if z.size == 0:
            return None
        z = cfg.to_ms2(z)
        # Coalesce blocks that continue each other exactly (same rate, next sample within half a
        # sample period): the tracker gets one call per sensor and step instead of one per block,
        # with identical sample indices. Anything else (gap, jitter, duplicate, reorder) flushes
        # first and goes to the tracker as it came, where it is counted.
        pend = self._blocks.get(sensor_id)
        if pend is not None:
            t_next = pend[0] + pend[3] / pend[1]
            if pend[1] == fs_hz and abs(t0_s - t_next) <= 0.5 / fs_hz and pend[3] < _COALESCE_MAX:
                pend[2].append(z)
                pend[3] += z.size
                return t_last
            self._flush_blocks(sensor_id)
        self._blocks[sensor_id] = [t0_s, fs_hz, [z], z.size]
        return t_last

    def _flush_blocks(self, sensor_id: str | None = None) -> None:
        ids = list(self._blocks) if sensor_id is None else [sensor_id]
        for sid in ids:
            pend = self._blocks.pop(sid, None)
            if pend is not None:
                z = pend[2][0] if len(pend[2]) == 1 else np.concatenate(pend[2])
                self.tracker.add_block(sid, pend[0], pend[1], z)

    def add_imu(self, sensor_id: str, t_s: float, accel_z_ms2: float,
                received_s: float | None = None) -> bool:
        """One sensor_msgs/Imu sample (z includes gravity; the estimator removes the offset).

        Samples are batched per sensor and handed to the tracker at the next :meth:`flush`
        (called by :meth:`step`), which keeps per-sample input cheap. With ``received_s``, a
        sample stamped outside the plausibility window is refused and counted. Returns whether
        the sample was taken.
        """
        self.counters["imu"] += 1
        if not self._stamp_ok(sensor_id, t_s, t_s, received_s):
            return False
        ts, vs = self._imu_pending.setdefault(sensor_id, ([], []))
        ts.append(t_s)
        vs.append(accel_z_ms2)
        return True

    def add_imu_batch(self, sensor_id: str, t_s: np.ndarray, accel_z_ms2: np.ndarray,
                      received_s: np.ndarray | None = None) -> None:
        """Many Imu samples of one sensor at once (offline replay); ``received_s`` as for
        :meth:`add_imu`, per sample."""
        t = np.asarray(t_s, dtype=float)
        values = np.asarray(accel_z_ms2, dtype=float)
        self.counters["imu"] += int(np.size(t))
        if received_s is not None:
            r = np.asarray(received_s, dtype=float)
            cfg = self.config
            ok = ~np.isfinite(r) | ((t >= r - cfg.stamp_past_tolerance_s)
                                    & (t <= r + cfg.stamp_future_tolerance_s))
            if not ok.all():
                bad = np.flatnonzero(~ok)
                for i in bad:  # counted and named exactly as add_imu does
                    self._stamp_ok(sensor_id, float(t[i]), float(t[i]), float(r[i]))
                t, values = t[ok], values[ok]
        cfg_s = self.sensors.get(sensor_id)
        if cfg_s is not None:
            values = cfg_s.to_ms2(values)
        self.tracker.add_samples(sensor_id, t, values)

    # -- serialized messages (the node and replay both come in here) -------------------------
    def _decode_error(self, what: str, exc: Exception) -> None:
        self.counters["decode_errors"] += 1
        self._last_decode_error = f"{what}: {str(exc)[:200]}"

    def add_serialized_block(self, data: bytes, received_s: float | None = None) -> float | None:
        """One serialized vivride_msgs/AccelerationBlock (CDR, as DDS and MCAP carry it).

        A message that does not decode is one counted decode error; otherwise as
        :meth:`add_block`. The live node and ``vivride replay`` both feed blocks through here.
        """
        try:
            b = decode_acceleration_block(data)
        except CdrError as exc:
            self._decode_error("AccelerationBlock", exc)
            return None
        return self.add_block(b.frame_id, b.stamp_ns * 1e-9, b.sample_rate_hz,
                              b.samples.reshape(-1), b.axis_names, b.sequence,
                              received_s=received_s)

    def add_serialized_imu(self, data: bytes, received_s: float | None = None) -> float | None:
        """One serialized sensor_msgs/Imu: its stamp when taken, else None (counted)."""
        try:
            m = decode_imu(data)
        except CdrError as exc:
            self._decode_error("Imu", exc)
            return None
        t = m.stamp_ns * 1e-9
        return t if self.add_imu(m.frame_id, t, m.az, received_s=received_s) else None

    def add_serialized_imu_batch(self, datas: Sequence[bytes],
                                 received_s: np.ndarray | None = None) -> None:
        """Many serialized Imu messages (offline): each judged exactly as by
        :meth:`add_serialized_imu` (``received_s`` per message), decoded vectorised."""
        batch, bad = decode_imu_many(datas)
        for _, why in bad:
            self._decode_error("Imu", CdrError(why))
        if bad and received_s is not None:
            keep = np.ones(len(datas), dtype=bool)
            keep[[i for i, _ in bad]] = False
            received_s = np.asarray(received_s, dtype=float)[keep]
        if not batch.frame_ids:
            return
        ids = np.asarray(batch.frame_ids)
        t = batch.stamp_ns.astype(np.float64) * 1e-9
        for sid in dict.fromkeys(batch.frame_ids):
            sel = ids == sid
            self.add_imu_batch(str(sid), t[sel], batch.accel[sel, 2],
                               None if received_s is None else received_s[sel])

    def flush(self) -> None:
        """Hand coalesced blocks and batched Imu samples to the tracker."""
        self._flush_blocks()
        for sid, (ts, vs) in self._imu_pending.items():
            if ts:
                cfg = self.sensors.get(sid)
                values = np.asarray(vs, dtype=float)
                if cfg is not None:
                    values = cfg.to_ms2(values)
                self.tracker.add_samples(sid, np.asarray(ts, dtype=float), values)
        self._imu_pending.clear()

    # -- step -----------------------------------------------------------------------------------
    def _comfort_fn(self, cache: dict[tuple[str, float, float], ComfortArrays]):
        def fn(vehicle: str, speeds: np.ndarray, f: float, amp: float) -> tuple[np.ndarray, np.ndarray]:
            key = (vehicle, float(f), float(amp))
            if key not in cache:
                cache[key] = self.comfort(vehicle, speeds, f, amp)
            c = cache[key]
            return c.ovtv, c.msi_percent
        return fn

    def _decide(self, result: TrackerResult) -> tuple[Decision, tuple[ComfortRow, ...]]:
        cfg = self.config.advisory
        cache: dict[tuple[str, float, float], ComfortArrays] = {}
        fn = self._comfort_fn(cache)
        active = [t for t in result.tracks if t.state in _ACTIVE]
        decision: Decision | None = None
        governing: VivInput | None = None
        for tr in active:
            viv = VivInput(tr.frequency_hz, tr.amplitude_m, tr.frequency_std_hz, tr.amplitude_std_m)
            d = decide(viv, fn, cfg)
            if decision is None or merge_restrictive(d, decision) is d:
                governing = viv
            decision = d if decision is None else merge_restrictive(decision, d)
        if decision is None:
            decision = decide(None, fn, cfg)
        # Comfort rows at the governing (conservative) input, nominal frequency.
        speeds = cfg.speeds_kmh()
        if governing is None:
            f, amp = math.nan, 0.0
        else:
            f = governing.frequency_hz
            amp = governing.amplitude_m + cfg.uncertainty_sigma * max(governing.amplitude_std_m, 0.0)
        rows: list[ComfortRow] = []
        for vehicle in cfg.vehicles:
            c = cache.get((vehicle, float(f), float(amp))) or self.comfort(vehicle, speeds, f, amp)
            rows.extend(ComfortRow(vehicle, float(s), float(c.ovtv[i]), c.comfort_label[i],
                                   float(c.msdv[i]), float(c.msi_percent[i]), float(c.exposure_s[i]))
                        for i, s in enumerate(speeds))
        return decision, tuple(rows)

    def step(self, now_s: float) -> PipelineOutput:
        """Run the estimator at ``now_s`` and decide; never raises for bad data."""
        self.flush()
        result = self.tracker.update(now_s)
        decision: Decision | None = None
        rows: tuple[ComfortRow, ...] = ()
        comfort_level, comfort_msg = "OK", f"method {self.config.comfort_method}"
        if not result.stale:
            try:
                decision, rows = self._decide(result)
            except (ValueError, ArithmeticError) as exc:  # a comfort model fault must not kill the node
                self._comfort_errors += 1
                self._last_comfort_error = str(exc)
                comfort_level, comfort_msg = "ERROR", f"comfort evaluation failed: {exc}"
        advisory, changed = self.hold.step(decision, now_s)
        if decision is None and advisory is not None and comfort_level == "OK":
            comfort_level, comfort_msg = "WARN", "no fresh estimate: holding the last advisory"
        health = tuple(self._health_view(h) for h in result.sensor_health)
        est_level, est_msg = self._estimator_status(result)
        return PipelineOutput(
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
                "unknown_sensor_blocks": result.unknown_sensor_blocks,
                "unknown_sensor_ids": ",".join(result.unknown_sensor_ids),
                "stamp_rejected_ids": ",".join(self._stamp_ids),
                "last_decode_error": self._last_decode_error,
                **self.counters,
            },
            comfort_level=comfort_level,
            comfort_message=comfort_msg,
            comfort_values={"method": self.config.comfort_method,
                            "road_class": self.config.road_class or "none",
                            "errors": self._comfort_errors, "last_error": self._last_comfort_error},
        )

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
                    "window_fill": f"{h.window_fill:.2f}"})

    def _estimator_status(self, r: TrackerResult) -> tuple[str, str]:
        """(level, message): STALE over WARN over OK; every problem found is named."""
        level, parts = "OK", []
        if r.stale:
            level = "STALE"
            parts.append(f"only {r.sensors_ok} sensor(s) with a full window (need "
                         f"{self.tracker.params.min_sensors}); advisory held")
        if r.unknown_sensor_blocks or self.counters["bad_block"] or self.counters["no_vertical_axis"]:
            level = "WARN" if level == "OK" else level
            parts.append(f"{r.unknown_sensor_blocks} block(s) from unknown sensors "
                         f"{list(r.unknown_sensor_ids)}, {self.counters['bad_block']} malformed, "
                         f"{self.counters['no_vertical_axis']} without a z axis")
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
            parts.append("no mode tracked" if dom is None else
                         f"{dom.state_name} {dom.frequency_hz:.3f} Hz, {dom.amplitude_m:.3f} m "
                         f"(track {dom.track_id})")
        return level, "; ".join(parts)

