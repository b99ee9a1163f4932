"""Wind-aware VIV (issue 25): anemometer input, wind statistics, lock-in windows and the VIV
watch. Pure numerics, no ROS; fed by the node and ``vivride replay`` like the accelerometers, as
a side branch of :mod:`vivride_ros.pipeline` that the accelerometer chain does not depend on.

* :mod:`~vivride_ros.wind.config` -- ``anemometers:`` in the sensors file
  (:class:`AnemometerConfig`).
* :mod:`~vivride_ros.wind.stats` -- conventions and statistics (:class:`WindStats`,
  :func:`wind_statistics`, :func:`mean_wind`).
* :mod:`~vivride_ros.wind.ingest` -- per-message decoding and judging, bounded rings.
* :mod:`~vivride_ros.wind.lockin` -- lock-in windows: the file, and learning them from events.
* :mod:`~vivride_ros.wind.monitor` -- the branch: reports, the VIV watch, the persistence prior.
* :mod:`~vivride_ros.wind.figure` -- the lock-in map figure (matplotlib).
"""

from .config import (TWIST_STAMPED, VECTOR3_STAMPED, WIND_TYPES, AnemometerConfig,
                     load_anemometers, parse_anemometers)
from .lockin import LockinMap, LockinWindow, learn_windows, load_lockin_file
from .monitor import WindMonitor, WindParams, WindReport
from .stats import WindStats, earth_components, mean_wind, wind_statistics

__all__ = ["AnemometerConfig", "LockinMap", "LockinWindow", "TWIST_STAMPED", "VECTOR3_STAMPED",
           "WIND_TYPES", "WindMonitor", "WindParams", "WindReport", "WindStats",
           "earth_components", "learn_windows", "load_anemometers", "load_lockin_file",
           "mean_wind", "parse_anemometers", "wind_statistics"]
