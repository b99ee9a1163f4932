"""Build the pipeline from validated settings: configuration files -> sensors, bridge, comfort model.

Shared by the live node and the offline replay (no ROS here).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .comfort import comfort_label
from .comfort.bridge import Bridge, load_bridge
from .comfort.vehicles import load_vehicles
from .config import ConfigError
from .estimation import Mode, SensorConfig, load_sensors
from .ingest import ACCELERATION_BLOCK, IMU, InputMap, resolve_topic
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
                           vehicles_file: Any = None, vehicle_names: tuple[str, ...] = (),
                           table_file: Any = None) -> ComfortEvaluator:
    """A comfort evaluator ``(vehicle, speeds_kmh, f_hz, A_m) -> ComfortArrays`` for the pipeline.

    ``method`` "table": the precomputed comfort model (checked at start to match the bridge and
    vehicles; a VIV frequency outside its grid falls back to the direct evaluation);
    "simulate": the deterministic expected-comfort evaluation of every crossing (milliseconds
    each). ``f_hz`` NaN or ``A_m`` 0 means no VIV. Raises ConfigError for unknown vehicle types
    or a table that does not match.
    """
    from .comfort.conventions import get_conventions
    from .comfort.crossing import crossing_comfort
    from .comfort.table import check_table_matches, load_table

    vehicles = load_vehicles(vehicles_file)
    unknown = [v for v in vehicle_names if v not in vehicles]
    if unknown:
        raise ConfigError(f"vehicles: unknown vehicle type(s) {', '.join(unknown)}; "
                          f"known: {', '.join(sorted(vehicles))}")
    table = None
    if method == "table":
        try:
            table = load_table(table_file)
            for name in vehicle_names:
                check_table_matches(table, vehicles[name], bridge, get_conventions(None))
        except ValueError as exc:
            raise ConfigError(f"comfort_method 'table': {exc}") from None
    names = list(vehicle_names)

    def direct(vehicle: str, speeds: np.ndarray, f: float, amp: float) -> ComfortArrays:
        res = [crossing_comfort(vehicles[vehicle], float(s), road_class, f if amp > 0 else 1.0, amp,
                                method="deterministic", bridge=bridge) for s in speeds]
        return ComfortArrays(np.array([r.ovtv for r in res]), np.array([r.msdv for r in res]),
                             np.array([r.msi_percent for r in res]), np.array([r.exposure_s for r in res]),
                             tuple(r.comfort_label for r in res))

    cache: dict[tuple[float, float, tuple[float, ...]], dict[str, np.ndarray]] = {}

    def tabled(vehicle: str, speeds: np.ndarray, f: float, amp: float) -> ComfortArrays:
        assert table is not None
        key = (f, amp, tuple(speeds))
        if key not in cache:
            cache.clear()
            try:
                cache[key] = table.query_many(names, speeds, road_class, f if amp > 0 else 1.0, amp)
            except ValueError:
                return direct(vehicle, speeds, f, amp)  # outside the table's grid
        r = cache[key]
        i = names.index(vehicle)
        ovtv = r["ovtv"][i]
        return ComfortArrays(ovtv, r["msdv"][i], r["msi_percent"][i], r["exposure_s"][i],
                             tuple(comfort_label(float(o)) for o in ovtv))

    def evaluate(vehicle: str, speeds_kmh: np.ndarray, frequency_hz: float, amplitude_m: float) -> ComfortArrays:
        amp = amplitude_m if (math.isfinite(frequency_hz) and amplitude_m > 0) else 0.0
        speeds = np.asarray(speeds_kmh, dtype=float)
        return tabled(vehicle, speeds, frequency_hz, amp) if table is not None else direct(
            vehicle, speeds, frequency_hz, amp)

    return evaluate


def default_input_topics(settings: Settings) -> dict[str, str | None]:
    """The default input topics (of the sensors without ``topic``) and their types."""
    return {settings["block_topic"]: ACCELERATION_BLOCK, settings["imu_topic"]: IMU}


def build_pipeline(settings: Settings, resolve: Callable[[str], str] = resolve_topic,
                   default_topics: Mapping[str, str | None] | None = None) -> Runtime:
    """Load the configuration files named in ``settings`` and build the pipeline.

    ``resolve`` makes topic names absolute (the live node passes its own, which applies its
    namespace); ``default_topics`` replaces the parameters ``block_topic``/``imu_topic`` as the
    topics of the sensors without ``topic`` (type None: from the recording). Raises
    :class:`ConfigError` naming the file and key on any invalid configuration.
    """
    try:
        sensors = load_sensors(settings.path("sensors_file"))
        inputs = InputMap(sensors, default_input_topics(settings) if default_topics is None
                          else default_topics, resolve)
    except (ConfigError, ValueError) as exc:
        raise ConfigError(f"sensors_file: {exc}") from None
    try:
        bridge = load_bridge(settings.path("bridge_file"))
    except (ConfigError, ValueError) as exc:
        raise ConfigError(f"bridge_file: {exc}") from None
    name = settings["bridge_name"] or bridge.name
    method = settings["comfort_method"]
    road = settings["road_class"] or None
    comfort = make_comfort_evaluator(method, road, bridge, settings.path("vehicles_file"),
                                     tuple(settings["vehicles"]), settings.path("comfort_table_file"))
    cfg = PipelineConfig(bridge_name=name, comfort_method=method, road_class=road,
                         advisory=settings.advisory_config(bridge.length_m),
                         safety_period_s=settings["safety_period_s"])
    modes = [Mode(m.frequency_hz, m.psi, name=m.name) for m in bridge.modes]
    pipeline = Pipeline(sensors, comfort, cfg, tracker_params=settings.tracker, modes=modes,
                        inputs=inputs)
    return Runtime(pipeline, bridge, name, list(sensors), settings)
