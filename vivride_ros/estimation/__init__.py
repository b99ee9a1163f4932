"""VIV detection and frequency/amplitude estimation from deck accelerometers (pure numerics).

Public API:
    * :func:`estimate_viv` -- one array, one window: :class:`VivEstimate`.
    * :class:`VivTracker` -- streaming multi-sensor tracker fed blocks with timestamps;
      :meth:`VivTracker.update` returns a :class:`TrackerResult` of :class:`TrackEstimate`.
    * :class:`TrackerParams`, :class:`TrackState`, :class:`HealthStatus`, :class:`SensorHealth`.
    * :class:`SensorConfig`, :func:`load_sensors` -- ``config/sensors.yaml``.
    * :class:`Mode` -- a bridge mode (frequency, shape) for the antinode least squares.
"""

from vivride_ros.estimation.detector import VivEstimate, estimate_viv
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
    "HealthStatus",
    "Mode",
    "SensorConfig",
    "SensorHealth",
    "TrackEstimate",
    "TrackState",
    "TrackerParams",
    "TrackerResult",
    "VivEstimate",
    "VivTracker",
    "estimate_viv",
    "load_sensors",
    "parse_sensors",
]
