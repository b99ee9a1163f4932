"""Build the pipeline from validated settings: configuration files -> sensors, bridge, comfort model.

Shared by the live node and the offline replay (no ROS here).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .comfort import comfort_label_many
from .comfort.beyond import BeyondRange
from .comfort.bridge import Bridge, load_bridge
from .comfort.vehicles import load_vehicles
from .clock import ClockParams
from .config import ConfigError
from .estimation import SensorConfig, load_sensors
from .estimation.guard import coverage_warnings
from .estimation.modeshape import UNMODELLED_REL_TOL, as_mode
from .ingest import ACCELERATION_BLOCK, IMU, InputMap, resolve_topic
from .pipeline import ComfortArrays, ComfortEvaluator, Pipeline, PipelineConfig
from .settings import Settings, updated_settings
from .untrusted import quote


@dataclass
class Runtime:
    """The pipeline and the configuration it was built from."""

    pipeline: Pipeline
    bridge: Bridge
    bridge_name: str
    sensors: list[SensorConfig]
    settings: Settings
    #: the startup checks' warnings (:func:`startup_warnings`): the node logs them and puts them
    #: on /diagnostics, ``vivride replay`` prints them
    warnings: tuple[str, ...] = ()
    #: the startup check's notes (logged at info): the frequencies no configured mode covers,
    #: where motion is judged without a mode shape (:func:`~vivride_ros.estimation.guard.
    #: coverage_warnings`)
    notes: tuple[str, ...] = ()
    #: the sensors file's anemometers (empty: none; the pipeline then has no wind branch)
    anemometers: list[Any] = field(default_factory=list)


#: (f, A, speeds) inputs whose table results are kept (the oldest is dropped beyond).
_TABLE_CACHE_KEYS = 256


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

    # (f, A, speeds) -> (every vehicle's arrays, the ComfortArrays built per vehicle): a step
    # evaluates a few (f, A) inputs for every vehicle, again and again (the table is fixed)
    cache: dict[tuple[float, float, tuple[float, ...]],
                tuple[dict[str, np.ndarray], dict[str, ComfortArrays]]] = {}

    def tabled(vehicle: str, speeds: np.ndarray, f: float, amp: float) -> ComfortArrays:
        assert table is not None
        key = (f, amp, tuple(speeds.tolist()))
        entry = cache.get(key)
        if entry is None:
            try:
                r = table.query_many(names, speeds, road_class, f if amp > 0 else 1.0, amp)
            except ValueError:
                return direct(vehicle, speeds, f, amp)  # outside the table's grid
            if len(cache) >= _TABLE_CACHE_KEYS:
                del cache[next(iter(cache))]  # the oldest
            entry = cache[key] = (r, {})
        r, built = entry
        out = built.get(vehicle)
        if out is None:
            i = names.index(vehicle)
            ovtv = r["ovtv"][i]
            out = built[vehicle] = ComfortArrays(
                ovtv, r["msdv"][i], r["msi_percent"][i], r["exposure_s"][i],
                comfort_label_many(ovtv))
        return out

    def evaluate(vehicle: str, speeds_kmh: np.ndarray, frequency_hz: float, amplitude_m: float) -> ComfortArrays:
        amp = amplitude_m if (math.isfinite(frequency_hz) and amplitude_m > 0) else 0.0
        speeds = np.asarray(speeds_kmh, dtype=float)
        return tabled(vehicle, speeds, frequency_hz, amp) if table is not None else direct(
            vehicle, speeds, frequency_hz, amp)

    def many(vehicles: list[str], speeds_kmh: np.ndarray, frequency_hz: float,
             amplitude_m: float) -> dict[str, np.ndarray] | None:
        """Every vehicle at once, arrays (vehicles, speeds) (the table's one query; None:
        no table or outside its grid, ask ``evaluate`` per vehicle)."""
        if table is None:
            return None
        amp = amplitude_m if (math.isfinite(frequency_hz) and amplitude_m > 0) else 0.0
        try:
            return table.query_many(vehicles, np.asarray(speeds_kmh, dtype=float), road_class,
                                    frequency_hz if amp > 0 else 1.0, amp)
        except ValueError:
            return None

    def parts(vehicles: list[str], speeds_kmh: np.ndarray, freqs_hz: np.ndarray
              ) -> dict[str, np.ndarray] | None:
        """The table's road and unit parts for many frequencies at once
        (:meth:`~vivride_ros.comfort.table.ComfortTable.parts_many`; None: no table or a
        frequency outside its grid, read them back from ``evaluate``)."""
        if table is None:
            return None
        try:
            return table.parts_many(vehicles, np.asarray(speeds_kmh, dtype=float), road_class,
                                    np.asarray(freqs_hz, dtype=float))
        except ValueError:
            return None

    # (comfort.joint.ComfortParts asks these when they are there)
    evaluate.many = many  # type: ignore[attr-defined]
    evaluate.parts = parts  # type: ignore[attr-defined]
    # beyond the model's frequencies, conservatively (comfort/beyond.py): the table's top, or
    # the default table's for the direct evaluation (whose cost grows with the frequency)
    f_max = float(table.freqs_hz[-1]) if table is not None else COMFORT_MAX_HZ
    return BeyondRange(evaluate, f_max)


#: The comfort model's top frequency for the direct evaluation (``simulate``), Hz: the default
#: table's (comfort/table.py), beyond which comfort/beyond.py judges.
COMFORT_MAX_HZ = 1.0


#: Largest estimator work accepted: decimated samples analysed per second of operation
#: (sensors x window x decimated rate / update period). At ~150 ns per sample and update
#: (bench: tracker update, 4-256 sensors) this is ~0.3 s of CPU per second.
MAX_ESTIMATOR_SAMPLES_PER_S = 2_000_000
#: The decimated rate assumed for that estimate: the highest block-mean rate (< 40 Hz).
_WORST_DECIMATED_HZ = 40.0
#: Largest memory of all sensors' ring buffers, bytes (an unknown rate counts as the highest).
MAX_BUFFER_BYTES = 256 * 2**20
#: Conservative CPU time of one direct (``simulate``) crossing evaluation, s (bench: ~2 ms).
SIMULATE_CROSSING_S = 0.003


def check_cost(settings: Settings, sensors: list[SensorConfig], bridge: Bridge) -> None:
    """Refuse a configuration whose parts are valid alone but not together: sensors off the
    span, more ``min_sensors`` than sensors, or a combination whose per-update work or memory
    exceeds the limits above (each message says what to change)."""
    from .estimation.buffer import MAX_SAMPLE_RATE_HZ, ring_bytes

    p = settings.tracker
    for s in sensors:
        if not 0.0 <= s.x_m <= bridge.length_m:
            raise ConfigError(
                f"sensors_file: sensor {quote(s.id)}: x_m {s.x_m:g} m lies outside the bridge "
                f"span 0..{bridge.length_m:g} m (bridge_file)")
    if p.min_sensors > len(sensors):
        raise ConfigError(
            f"estimator.min_sensors: {p.min_sensors} is more than the {len(sensors)} sensor(s) "
            "of sensors_file, so no estimate would ever be made")
    work = len(sensors) * p.window_s * _WORST_DECIMATED_HZ / p.update_period_s
    if work > MAX_ESTIMATOR_SAMPLES_PER_S:
        raise ConfigError(
            f"estimator.window_s: {len(sensors)} sensors x {p.window_s:g} s windows every "
            f"update_period_s {p.update_period_s:g} s is {work:.3g} samples/s to analyse, more "
            f"than {MAX_ESTIMATOR_SAMPLES_PER_S:.3g}; shorten the window, raise "
            "update_period_s or split the sensors over nodes")
    memory = sum(ring_bytes(s.fs_hz or MAX_SAMPLE_RATE_HZ, p.window_s, p.reorder_s)
                 for s in sensors)
    if memory > MAX_BUFFER_BYTES:
        raise ConfigError(
            f"estimator.window_s: the sensors' buffers would need {memory / 2**20:.0f} MiB "
            f"((window_s {p.window_s:g} s + reorder_s {p.reorder_s:g} s) x rate; a sensor "
            f"without fs_hz counts at {MAX_SAMPLE_RATE_HZ:g} Hz), more than "
            f"{MAX_BUFFER_BYTES // 2**20} MiB; give fs_hz, or shorten window_s / reorder_s")
    if settings["comfort_method"] == "simulate":
        speeds = settings.advisory_config(bridge.length_m).speeds_kmh().size
        step_s = (len(settings["vehicles"]) * speeds * 3 * p.max_tracks * SIMULATE_CROSSING_S)
        if step_s > settings["update_period_s"]:
            raise ConfigError(
                f"comfort_method: 'simulate' needs up to {step_s:.2g} s per update "
                f"({len(settings['vehicles'])} vehicles x {speeds} speeds x 3 frequencies x "
                f"{p.max_tracks} tracks), more than update_period_s "
                f"{settings['update_period_s']:g} s; use 'table' or fewer speeds/vehicles")


def runtime_change(rt: Runtime, settings: Settings, changes: Mapping[str, Any]) -> Settings:
    """``settings`` with the runtime ``changes`` (:func:`~vivride_ros.settings.updated_settings`),
    judged as at start also against the configuration loaded (e.g. ``estimator.min_sensors``
    above the number of sensors, which would hold every estimate stale). Raises
    :class:`ConfigError` naming the parameter."""
    new = updated_settings(settings, changes)
    check_cost(new, rt.sensors, rt.bridge)
    return new


def startup_warnings(settings: Settings, sensors: list[SensorConfig], bridge: Bridge) -> list[str]:
    """What the configuration allows but the operator should know: every bridge mode of the
    estimator band that the sensor layout leaves unobserved even with every sensor healthy
    (:func:`~vivride_ros.estimation.observability.layout_warnings`: the node is blind to it
    for good and never relaxes to NORMAL on evidence about it)."""
    from .estimation.observability import layout_warnings

    p = settings.tracker
    return layout_warnings([s.id for s in sensors], [s.x_m for s in sensors],
                           [as_mode(m) for m in bridge.modes], (p.band_lo_hz, p.band_hi_hz),
                           p.observability_min, bridge.length_m)


def coverage_checks(settings: Settings, sensors: list[SensorConfig],
                    modes: list) -> list[tuple[str, str]]:  # noqa: ANN001
    """What the estimator band, the guard band, the sensors' rates and the bridge file leave
    uncovered (:func:`~vivride_ros.estimation.guard.coverage_warnings`): ``(level, sentence)``,
    "WARN" for motion the configuration leaves unseen or unclassified, "INFO" for the
    frequencies judged without a mode shape."""
    p = settings.tracker
    return coverage_warnings((p.band_lo_hz, p.band_hi_hz), p.guard_hi_hz,
                             [m.frequency_hz for m in modes], UNMODELLED_REL_TOL,
                             [s.fs_hz for s in sensors])


def default_input_topics(settings: Settings) -> dict[str, str | None]:
    """The default input topics (of the sensors without ``topic``) and their types."""
    return {settings["block_topic"]: ACCELERATION_BLOCK, settings["imu_topic"]: IMU}


def clock_params(settings: Settings) -> ClockParams:
    """The clock rule's limits from the node parameters (one set for accelerometers and
    anemometers: :mod:`vivride_ros.clock`)."""
    return ClockParams(bound_s=settings["clock_offset_bound_s"],
                       max_s=settings["clock_offset_max_s"],
                       jump_back_s=settings["clock_jump_back_s"],
                       past_s=settings["stamp_past_tolerance_s"],
                       future_s=settings["stamp_future_tolerance_s"])


def build_pipeline(settings: Settings, resolve: Callable[[str], str] = resolve_topic,
                   default_topics: Mapping[str, str | None] | None = None) -> Runtime:
    """Load the configuration files named in ``settings`` and build the pipeline.

    ``resolve`` makes topic names absolute (the live node passes its own, which applies its
    namespace); ``default_topics`` replaces the parameters ``block_topic``/``imu_topic`` as the
    topics of the sensors without ``topic`` (type None: from the recording). Raises
    :class:`ConfigError` naming the file and key on any invalid configuration, also for
    combinations :func:`check_cost` refuses.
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
    check_cost(settings, list(sensors), bridge)
    name = settings["bridge_name"] or bridge.name
    method = settings["comfort_method"]
    road = settings["road_class"] or None
    comfort = make_comfort_evaluator(method, road, bridge, settings.path("vehicles_file"),
                                     tuple(settings["vehicles"]), settings.path("comfort_table_file"))
    cfg = PipelineConfig(bridge_name=name, comfort_method=method, road_class=road,
                         advisory=settings.advisory_config(bridge.length_m),
                         safety_period_s=settings["safety_period_s"],
                         stamp_future_tolerance_s=settings["stamp_future_tolerance_s"],
                         stamp_past_tolerance_s=settings["stamp_past_tolerance_s"],
                         blind=settings.blind_policy(),
                         comfort_max_hz=float(getattr(comfort, "frequency_max_hz", math.inf)),
                         clock=clock_params(settings))
    modes = [as_mode(m) for m in bridge.modes]  # shape, name, span and half-waves
    anemometers, wind = build_wind(settings, sensors, bridge, resolve)
    clash = sorted(set(wind.input.by_topic) & set(inputs.topics)) if wind is not None else []
    if clash:
        raise ConfigError(f"sensors_file: topic {clash[0]} is both an anemometer's and an "
                          "accelerometer input topic; give the anemometer a topic of its own")
    pipeline = Pipeline(sensors, comfort, cfg, tracker_params=settings.tracker, modes=modes,
                        inputs=inputs, wind=wind)
    coverage = coverage_checks(settings, list(sensors), modes)
    return Runtime(pipeline, bridge, name, list(sensors), settings,
                   tuple(startup_warnings(settings, list(sensors), bridge))
                   + tuple(t for lv, t in coverage if lv == "WARN"),
                   tuple(t for lv, t in coverage if lv != "WARN"), anemometers)


def build_wind(settings: Settings, sensors: list[SensorConfig], bridge: Bridge,
               resolve: Callable[[str], str] = resolve_topic) -> tuple[list[Any], Any]:
    """The sensors file's anemometers and the wind branch (:class:`~vivride_ros.wind.monitor.
    WindMonitor`; None without anemometers), with the lock-in windows of ``lockin_file``
    (validated even without anemometers). Raises :class:`ConfigError` naming the file and key."""
    from .wind.config import load_anemometers
    from .wind.lockin import load_lockin_file
    from .wind.monitor import WindMonitor, WindParams

    try:
        anemometers = load_anemometers(settings.path("sensors_file"), [s.id for s in sensors],
                                       bridge.length_m)
    except (ConfigError, ValueError) as exc:
        raise ConfigError(f"sensors_file: {exc}") from None
    lockin = None
    path = settings.path("lockin_file")
    if path is not None:
        try:
            lockin = load_lockin_file(path, [m.name for m in bridge.modes])
        except (ConfigError, ValueError) as exc:
            raise ConfigError(f"lockin_file: {exc}") from None
    if not anemometers:
        return [], None
    p = settings.tracker
    params = WindParams(window_s=p.window_s, stale_timeout_s=p.stale_timeout_s,
                        watch_persistence_scale=settings["wind_watch_persistence_scale"],
                        hold_s=settings["wind_hold_s"],
                        update_period_s=settings["wind_update_period_s"])
    try:
        wind = WindMonitor(anemometers, params, lockin,
                           [(m.name, m.frequency_hz) for m in bridge.modes],
                           bridge.deck_axis_azimuth_deg, resolve,
                           settings["stamp_future_tolerance_s"], settings["stamp_past_tolerance_s"],
                           clock_params(settings))
    except (ConfigError, ValueError) as exc:
        raise ConfigError(f"sensors_file: {exc}") from None
    return anemometers, wind
