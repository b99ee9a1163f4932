"""VIV detection and frequency/amplitude estimation from deck accelerometers (pure numerics).

Public API:
    * :func:`estimate_viv` -- one array, one window: :class:`VivEstimate`.
    * :func:`ten_minute_rule` -- the published 10-minute rule, a named baseline detector
      (:mod:`~vivride_ros.estimation.baseline`): :class:`TenMinuteWindows`, :func:`viv_events`.
    * :class:`VivTracker` -- streaming multi-sensor tracker fed blocks with timestamps;
      :meth:`VivTracker.update` returns a :class:`TrackerResult` of :class:`TrackEstimate`.
    * :class:`TrackerParams`, :class:`TrackState`, :class:`HealthStatus`, :class:`SensorHealth`;
      :class:`DecisionEvidence` (which VIV criteria hold per track,
      :mod:`~vivride_ros.estimation.evidence`).
    * :class:`SensorConfig`, :func:`load_sensors` -- ``config/sensors.yaml``.
    * :class:`Mode` -- a bridge mode (frequency, shape) for the antinode least squares.
"""

from vivride_ros.estimation.baseline import TenMinuteWindows, ten_minute_rule, viv_events
from vivride_ros.estimation.detector import VivEstimate, estimate_viv
from vivride_ros.estimation.evidence import DecisionEvidence
from vivride_ros.estimation.modeshape import Mode
from vivride_ros.estimation.sensors import SensorConfig, load_sensors, parse_sensors
from vivride_ros.estimation.tracker import (
    HealthStatus,
    SensorHealth,
    TrackerParams,
    TrackerResult,
    TrackEstimate,
    TrackState,
    VivTracker,
)

__all__ = [
    "DecisionEvidence",
    "HealthStatus",
    "Mode",
    "SensorConfig",
    "SensorHealth",
    "TenMinuteWindows",
    "TrackEstimate",
    "TrackState",
    "TrackerParams",
    "TrackerResult",
    "VivEstimate",
    "VivTracker",
    "estimate_viv",
    "load_sensors",
    "parse_sensors",
    "ten_minute_rule",
    "viv_events",
]
