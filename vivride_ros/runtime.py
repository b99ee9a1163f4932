"""Build the pipeline from validated settings: configuration files -> sensors, bridge, comfort model.

Shared by the live node and the offline replay (no ROS here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .comfort import comfort_label
from .comfort.bridge import Bridge, load_bridge
from .comfort.vehicles import load_vehicles
from .config import ConfigError
from .estimation import SensorConfig, load_sensors
from .pipeline import ComfortArrays, ComfortEvaluator, Pipeline, PipelineConfig
from .settings import Settings


@dataclass
class Runtime:
    """The pipeline and the configuration it was built from."""

    pipeline: Pipeline
    bridge: Bridge
    bridge_name: str
    sensors: list[SensorConfig]
    settings: Settings


def make_comfort_evaluator(method: str, road_class: str | None, bridge: Bridge,
                           vehicles_file: Any = None, vehicle_names: tuple[str, ...] = ()) -> ComfortEvaluator:
    """A comfort evaluator ``(vehicle, speeds_kmh, f_hz, A_m) -> ComfortArrays`` for the pipeline.

    ``method``: "table" (precomputed model, microseconds per query) or "simulate" (the
    deterministic expected-comfort evaluation, milliseconds). ``f_hz`` NaN or ``A_m`` 0 means
    no VIV; the VIV is applied in the bridge mode nearest to ``f_hz``.
    """
    from .comfort import crossing

    vehicles = load_vehicles(vehicles_file)
    unknown = [v for v in vehicle_names if v not in vehicles]
    if unknown:
        raise ConfigError(f"vehicles: unknown vehicle type(s) {', '.join(unknown)}; "
                          f"known: {', '.join(sorted(vehicles))}")
    crossing_method = {"table": "table", "simulate": "deterministic"}[method]

    def evaluate(vehicle: str, speeds_kmh: np.ndarray, frequency_hz: float, amplitude_m: float) -> ComfortArrays:
        no_viv = not (math.isfinite(frequency_hz) and amplitude_m > 0)
        res = crossing.crossing_comfort_speeds(
            vehicles[vehicle], np.asarray(speeds_kmh, dtype=float), road_class,
            frequency_hz if not no_viv else 0.0, 0.0 if no_viv else amplitude_m,
            method=crossing_method, bridge=bridge)
        return ComfortArrays(
            ovtv=np.asarray(res.ovtv, dtype=float), msdv=np.asarray(res.msdv, dtype=float),
            msi_percent=np.asarray(res.msi_percent, dtype=float),
            exposure_s=np.asarray(res.exposure_s, dtype=float),
            comfort_label=tuple(comfort_label(float(o)) for o in np.atleast_1d(res.ovtv)))

    return evaluate


def build_pipeline(settings: Settings) -> Runtime:
    """Load the configuration files named in ``settings`` and build the pipeline.

    Raises :class:`ConfigError` naming the file and key on any invalid configuration.
    """
    sensors = load_sensors(settings.path("sensors_file"))
    bridge = load_bridge(settings.path("bridge_file"))
    name = settings["bridge_name"] or bridge.name
    method = settings["comfort_method"]
    road = settings["road_class"] or None
    comfort = make_comfort_evaluator(method, road, bridge, settings.path("vehicles_file"),
                                     tuple(settings["vehicles"]))
    cfg = PipelineConfig(bridge_name=name, comfort_method=method, road_class=road,
                         advisory=settings.advisory_config())
    modes = [(m.frequency_hz, m.psi) for m in bridge.modes]
    pipeline = Pipeline(sensors, comfort, cfg, tracker_params=settings.tracker, modes=modes)
    return Runtime(pipeline, bridge, name, list(sensors), settings)
