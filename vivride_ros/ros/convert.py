"""Conversion between the pipeline's plain results and ROS messages (vivride_msgs, diagnostics).

No numerics here: every value is computed by the pure modules; this only copies fields. The
caller must have run :func:`vivride_ros.ros.env.ensure_ros_environment` first.
"""

from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from vivride_msgs import msg as vm

from ..advisory import Decision, Level
from ..override import Source
from ..pipeline import PipelineOutput, SensorHealthView

_HEALTH_LEVEL = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
                 "ERROR": DiagnosticStatus.ERROR, "STALE": DiagnosticStatus.STALE}


def time_msg(t_s: float) -> Time:
    """builtin_interfaces/Time from seconds (NaN or negative -> zero time)."""
    if not math.isfinite(t_s) or t_s <= 0:
        return Time()
    ns = int(round(t_s * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_s(stamp: Any) -> float:
    """Seconds from a builtin_interfaces/Time."""
    return stamp.sec + stamp.nanosec * 1e-9


def viv_state_msg(out: PipelineOutput, bridge: str, frame_id: str = "") -> vm.VivState:
    """vivride_msgs/VivState for one pipeline step (``frame_id``: the bridge's frame)."""
    msg = vm.VivState()
    msg.header.stamp = time_msg(out.data_time_s)
    msg.header.frame_id = frame_id
    msg.bridge = bridge
    msg.is_viv = bool(out.is_viv)
    msg.stale = bool(out.stale)
    msg.blind = bool(out.blind)
    msg.unobserved_modes = list(out.unobserved_modes)
    msg.restoring_sensors = list(out.restoring_sensors)
    msg.window_s = float(out.window_s)
    msg.sensors_ok = int(out.sensors_ok)
    msg.dominant_index = int(out.dominant_index)
    for tr in out.tracks:
        m = vm.VivMode()
        m.track_id = int(tr.track_id)
        m.state = int(tr.state)
        m.state_name = tr.state_name
        m.frequency_hz = float(tr.frequency_hz)
        m.frequency_std_hz = float(tr.frequency_std_hz)
        m.amplitude_m = float(tr.amplitude_m)
        m.amplitude_std_m = float(tr.amplitude_std_m)
        m.bridge_mode_index = int(tr.bridge_mode_index)
        m.bridge_mode_name, m.bridge_mode_frequency_hz = _bridge_mode(out, tr.bridge_mode_index)
        m.accel_rms_ms2 = float(tr.accel_rms_ms2)
        m.dominance = float(tr.dominance)
        m.sensor_ids = [str(s) for s in tr.sensor_ids]
        m.sensor_amplitude_m = [float(a) for a in tr.sensor_amplitude_m]
        m.event_start = time_msg(tr.event_start_s if tr.event_start_s is not None else math.nan)
        m.shape_mac = float(tr.shape_mac)
        m.shape_residual = float(tr.shape_residual)
        m.best_mode_index = int(tr.best_mode_index)
        m.best_mode_mac = float(tr.best_mode_mac)
        m.shape_ok = bool(tr.shape_ok)
        m.sensor_phase_rad = [float(p) for p in tr.sensor_phase_rad]
        _now_fields(m, out.component(tr.track_id))
        msg.modes.append(m)
    if out.wind is not None:  # (issue 25: without anemometers the fields stay empty/NaN)
        msg.wind = wind_stats_msg(out.wind.deck)
        msg.wind_time = time_msg(out.wind.time_s)
        msg.watches = [watch_msg(w) for w in out.wind.watches]
        msg.event_winds = [event_wind_msg(e) for e in out.wind.events]
    else:
        msg.wind = wind_stats_msg(None)
    return msg


def wind_stats_msg(st: Any) -> vm.WindStats:
    """vivride_msgs/WindStats from a :class:`~vivride_ros.wind.stats.WindStats` (None: empty,
    NaN, not valid)."""
    m = vm.WindStats()
    if st is None:
        m.averaging_s = m.speed_mps = m.direction_deg = m.incidence_deg = math.nan
        m.turbulence_intensity = m.speed_std_mps = m.attack_deg = math.nan
        return m
    m.averaging_s = float(st.averaging_s)
    m.samples = int(st.samples)
    m.coverage = float(st.coverage)
    m.valid = bool(st.valid)
    m.speed_mps = float(st.speed_mps)
    m.direction_deg = float(st.direction_deg)
    m.incidence_deg = float(st.incidence_deg)
    m.turbulence_intensity = float(st.turbulence_intensity)
    m.speed_std_mps = float(st.speed_std_mps)
    m.attack_deg = float(st.attack_deg)
    return m


def watch_msg(w: Any) -> vm.LockinWatch:
    """vivride_msgs/LockinWatch from a :class:`~vivride_ros.wind.monitor.Watch`."""
    win = w.window
    return vm.LockinWatch(
        bridge_mode_index=int(win.mode_index), bridge_mode_name=str(win.mode),
        bridge_mode_frequency_hz=float(w.mode_frequency_hz),
        speed_min_mps=float(win.speed_min_mps), speed_max_mps=float(win.speed_max_mps),
        sector_start_deg=float(win.sector_start_deg), sector_end_deg=float(win.sector_end_deg),
        window_events=int(win.events), speed_mps=float(w.wind.speed_mps),
        direction_deg=float(w.wind.direction_deg),
        turbulence_intensity=float(w.wind.turbulence_intensity), since=time_msg(w.since_s),
        held=bool(w.held), persistence_scale=float(w.persistence_scale), text=w.text)


def event_wind_msg(e: Any) -> vm.EventWind:
    """vivride_msgs/EventWind from a :class:`~vivride_ros.wind.monitor.EventWind`."""
    return vm.EventWind(track_id=int(e.track_id), bridge_mode_index=int(e.mode_index),
                        event_start=time_msg(e.since_s), wind=wind_stats_msg(e.wind))


def wind_state_msg(out: PipelineOutput, bridge: str, frame_id: str = "") -> vm.WindState | None:
    """vivride_msgs/WindState of a full update with a wind branch (None without one)."""
    w = out.wind
    if w is None:
        return None
    msg = vm.WindState()
    msg.header.stamp = time_msg(w.time_s)
    msg.header.frame_id = frame_id
    msg.bridge = bridge
    msg.anemometers = [vm.AnemometerWind(id=a.id, level=a.level, window=wind_stats_msg(a.window),
                                         ten_minute=wind_stats_msg(a.ten_minute))
                       for a in w.anemometers]
    msg.deck = wind_stats_msg(w.deck)
    msg.deck_ten_minute = wind_stats_msg(w.deck_10min)
    msg.watches = [watch_msg(x) for x in w.watches]
    msg.persistence_scale = float(w.persistence_scale)
    msg.event_winds = [event_wind_msg(e) for e in w.events]
    return msg


def _bridge_mode(out: PipelineOutput, index: int) -> tuple[str, float]:
    """(name, frequency_hz) of the bridge configuration's mode ``index``; ("", NaN) for -1."""
    if 0 <= index < len(out.bridge_modes):
        name, f_hz = out.bridge_modes[index]
        return str(name), float(f_hz)
    return "", math.nan


def _now_fields(m: Any, st: Any) -> None:
    """VivMode's safety-path fields from a :class:`~vivride_ros.safety.ComponentStatus` (NaN
    when the mode has no amplitude of now at this step)."""
    nan = math.nan
    if st is None:
        m.amplitude_now_m = m.amplitude_now_std_m = m.growth_rate_m_s = m.growth_rate_std_m_s = nan
        m.closure_amplitude_m = m.comfort_amplitude_m = m.time_to_closure_s = nan
        m.time_to_comfort_limit_s = nan
        return
    n = st.now
    m.amplitude_now_m = float(n.amplitude_m)
    m.amplitude_now_std_m = float(n.amplitude_std_m)
    m.growth_rate_m_s = float(n.growth_rate_m_s)
    m.growth_rate_std_m_s = float(n.growth_rate_std_m_s)
    m.closure_amplitude_m = float(st.closure_amplitude_m)
    m.comfort_amplitude_m = float(st.comfort_amplitude_m)
    m.time_to_closure_s = float(st.time_to_closure_s)
    m.time_to_comfort_limit_s = float(st.time_to_comfort_limit_s)


def comfort_msg(out: PipelineOutput, bridge: str, method: str, road_class: str | None,
                frame_id: str = "") -> vm.ComfortEstimate:
    """vivride_msgs/ComfortEstimate from the decision's comfort rows."""
    msg = vm.ComfortEstimate()
    msg.header.stamp = time_msg(out.data_time_s)
    msg.header.frame_id = frame_id
    msg.bridge = bridge
    msg.method = method
    msg.road_class = road_class or ""
    d = out.decision
    if d is None:
        return msg
    msg.viv_frequency_hz = float(d.frequency_hz)
    msg.viv_amplitude_m = float(d.amplitude_m)
    for row in out.comfort_rows:
        msg.entries.append(vm.VehicleComfort(
            vehicle=row.vehicle, speed_kmh=float(row.speed_kmh), ovtv=float(row.ovtv),
            comfort_label=row.comfort_label, msdv=float(row.msdv),
            msi_percent=float(row.msi_percent), exposure_s=float(row.exposure_s)))
    return msg


def advisory_msg(decision: Decision, bridge: str, stamp_s: float, since_s: float,
                 stale: bool, frame_id: str = "", source: int = 0, operator: str = "",
                 override_expires_s: float = math.nan, blind: bool = False,
                 unobserved_modes: tuple[str, ...] | list[str] = (),
                 state_persisted: bool = False) -> vm.Advisory:
    """vivride_msgs/Advisory for the advisory in force.

    ``source``: :class:`vivride_ros.override.Source` (AUTOMATIC 0 / MANUAL 1); ``operator`` and
    ``override_expires_s`` describe the operator override in force (empty / NaN: none);
    ``blind`` and ``unobserved_modes``: the node's blindness (:mod:`vivride_ros.blind`).
    ``state_persisted``: the advisory in force is saved in the state file.
    """
    msg = vm.Advisory()
    msg.header.stamp = time_msg(stamp_s)
    msg.header.frame_id = frame_id
    msg.bridge = bridge
    msg.level = int(decision.level)
    msg.level_name = Level(decision.level).name
    msg.min_speed_kmh = float(decision.min_speed_kmh)
    msg.max_speed_kmh = float(decision.max_speed_kmh)
    msg.reason = decision.reason
    msg.frequency_hz = float(decision.frequency_hz)
    msg.amplitude_m = float(decision.amplitude_m)
    msg.closure_amplitude_m = float(decision.closure_amplitude_m)
    msg.since = time_msg(since_s)
    msg.stale_data = bool(stale)
    msg.blind = bool(blind)
    msg.unobserved_modes = list(unobserved_modes)
    msg.state_persisted = bool(state_persisted)
    msg.source = int(source)
    msg.source_name = Source(source).name
    msg.operator_name = operator
    msg.override_expires = time_msg(override_expires_s)
    msg.time_to_closure_s = float(decision.time_to_closure_s)
    msg.time_to_comfort_limit_s = float(decision.time_to_comfort_limit_s)
    msg.vehicle_limits = [vm.VehicleLimit(vehicle=v.vehicle, allowed=v.allowed,
                                          min_speed_kmh=float(v.min_speed_kmh),
                                          max_speed_kmh=float(v.max_speed_kmh))
                          for v in decision.vehicle_limits]
    return msg


def _status(name: str, hardware_id: str, level: str, message: str, values: dict[str, Any]) -> DiagnosticStatus:
    st = DiagnosticStatus()
    st.level = _HEALTH_LEVEL[level]  # diagnostic_msgs byte constants (b"\x00".. b"\x03")
    st.name = name
    st.hardware_id = hardware_id
    st.message = message
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return st


def diagnostics_msg(out: PipelineOutput, bridge: str, stamp_s: float, node_name: str,
                    extra: list[tuple[str, str, str, dict[str, Any]]] = (),  # type: ignore[assignment]
                    frame_id: str = "") -> DiagnosticArray:
    """/diagnostics: one status per sensor, the estimator, the comfort model and ``extra``.

    Status names are ``vivride/<bridge>/...`` so several bridges share /diagnostics unambiguously.
    ``extra`` items are (name suffix, level, message, values).
    """
    arr = DiagnosticArray()
    arr.header.stamp = time_msg(stamp_s)
    arr.header.frame_id = frame_id
    prefix = f"vivride/{bridge}"
    for h in out.sensor_health:
        arr.status.append(_sensor_status(prefix, h))
    if out.wind is not None:  # the anemometers are sensors too (their ids are distinct)
        for a in out.wind.anemometers:
            arr.status.append(_status(f"{prefix}/sensor/{a.id}", a.id, a.level, a.message,
                                      a.values))
        arr.status.append(_wind_status(prefix, node_name, out.wind))
    arr.status.append(_status(f"{prefix}/estimator", node_name, out.estimator_level,
                              out.estimator_message, out.estimator_values))
    arr.status.append(_status(f"{prefix}/comfort_model", node_name, out.comfort_level,
                              out.comfort_message, out.comfort_values))
    for suffix, level, message, values in extra:
        arr.status.append(_status(f"{prefix}/{suffix}", node_name, level, message, values))
    return arr


def _wind_status(prefix: str, node_name: str, w: Any) -> DiagnosticStatus:
    """``vivride/<bridge>/wind``: the deck wind, the watches, the classifier's prior."""
    parts = [f"deck wind {w.deck.describe()} over {w.deck.averaging_s:g} s, "
             f"{w.deck_10min.describe()} over 10 min"]
    parts += [x.text for x in w.watches]
    if w.persistence_scale != 1.0:
        parts.append(f"high turbulence outside every lock-in window: the classifier needs "
                     f"x{w.persistence_scale:g} the persistence")
    values = {"speed_mps": f"{w.deck.speed_mps:.2f}", "direction_deg": f"{w.deck.direction_deg:.1f}",
              "incidence_deg": f"{w.deck.incidence_deg:.1f}",
              "turbulence_intensity": f"{w.deck.turbulence_intensity:.3f}",
              "watches": ",".join(x.window.mode for x in w.watches),
              "persistence_scale": f"{w.persistence_scale:g}"}
    level = "OK" if w.deck.valid else "WARN"
    return _status(f"{prefix}/wind", node_name, level, "; ".join(parts), values)


def _sensor_status(prefix: str, h: SensorHealthView) -> DiagnosticStatus:
    return _status(f"{prefix}/sensor/{h.sensor_id}", h.sensor_id, h.level, h.message, h.values)
