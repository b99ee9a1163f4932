"""The node's parameters: one table of names, types, defaults, ranges and descriptions.

The live node declares its ROS parameters from :data:`PARAMETERS` (with descriptors: description,
ranges); ``vivride replay``/``demo`` read the same ``config/node.yaml`` (the ``ros__parameters``
section a ``--params-file`` uses) through :func:`load_node_yaml`. Both validate through
:func:`settings_from_values`, so a bad value is refused with the same message naming the
parameter, and live and offline runs use identical settings.

Numbers are accepted as integer or float literals alike (``hold_s: 300``). The parameters marked
``runtime`` (:func:`runtime_parameters`: the advisory thresholds, the republish period and the
estimator's decision thresholds) may change while the node runs; :func:`updated_settings`
validates a change exactly as at start. The others are read-only once the node runs.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from .advisory import AdvisoryConfig
from .blind import BLIND_POLICIES, DEFAULT_BLIND_AFTER_S, BlindPolicy
from .config import CONFIG_DIR, ConfigError, load_yaml
from .untrusted import quote
from .estimation import TrackerParams
from .estimation.params import ORDERED_PAIRS, TrackerParamError

DEFAULT_NODE_YAML = CONFIG_DIR / "node.yaml"
#: Span of the shipped config/bridge.yaml, m (for clearance_time_s = 0 without a bridge at hand).
DEFAULT_BRIDGE_LENGTH_M = 1650.0
ESTIMATOR_PREFIX = "estimator."


@dataclass(frozen=True)
class Param:
    """One node parameter."""

    name: str
    default: Any
    description: str
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] | None = None
    #: May change while the node runs (through the ROS parameter services).
    runtime: bool = False


_VEHICLES = ["sedan", "truck", "van", "bus"]

PARAMETERS: tuple[Param, ...] = (
    Param("bridge_name", "", "Bridge name in messages and /diagnostics; empty: the bridge file's name"),
    Param("sensors_file", "", "Sensors YAML (id, x_m, axes, ...); empty: the shipped config/sensors.yaml"),
    Param("bridge_file", "", "Bridge YAML (length, modes, posted speeds); empty: config/bridge.yaml"),
    Param("vehicles_file", "", "Vehicles YAML; empty: the shipped config/vehicles.yaml"),
    Param("comfort_table_file", "", "Comfort table (.npz, `vivride comfort-table build`); empty: the shipped one"),
    Param("block_topic", "vivride/acceleration",
          "Input topic of vivride_msgs/AccelerationBlock for the sensors without a `topic` key"),
    Param("imu_topic", "vivride/imu", "Input topic of sensor_msgs/Imu (one sample per message, frame_id "
          "= sensor id or its `frame_id` key) for the sensors without a `topic` key"),
    Param("vehicles", list(_VEHICLES), "Vehicle types the advisory must keep within the comfort limits"),
    Param("speed_min_kmh", 40.0, "Lowest posted speed, km/h", 1.0, 200.0),
    Param("speed_max_kmh", 80.0, "Highest posted speed, km/h", 1.0, 200.0),
    Param("speed_step_kmh", 5.0, "Step between candidate speeds, km/h", 0.5, 50.0),
    Param("comfort_method", "table", "Comfort model: precomputed table or direct deterministic simulation",
          choices=("table", "simulate")),
    Param("road_class", "A", "ISO 8608 road class A..H assumed on the deck; empty: smooth road",
          choices=("", "A", "B", "C", "D", "E", "F", "G", "H")),
    Param("ovtv_limit", 0.315, "OVTV limit, m/s^2 (ISO 2631-1: below 0.315 not uncomfortable)", 0.01, 5.0,
          runtime=True),
    Param("msi_limit_percent", 1.0, "Motion sickness incidence limit over one crossing, percent", 0.01, 100.0,
          runtime=True),
    Param("closure_coefficient_m_hz", 0.04,
          "Closure amplitude h = coefficient / f, m (0.04/f: JTG/T 3360-01 limit for vertical VIV)", 0.001, 1.0,
          runtime=True),
    Param("uncertainty_sigma", 2.0, "Estimates are taken as value + k sigma (frequency: +-k sigma); k", 0.0, 5.0,
          runtime=True),
    Param("update_period_s", 5.0, "Estimator and advisory update period, s", 0.1, 5.0),
    Param("safety_period_s", 1.0,
          "Safety step period, s: between updates, components near a limit are re-estimated "
          "(amplitude of now) and the advisory re-decided; update_period_s must be a multiple", 0.1, 5.0),
    Param("clearance_time_s", 0.0,
          "Time vehicles need to clear the deck, s: CLOSURE as soon as the closure amplitude is "
          "forecast within it; 0: bridge length / speed_min_kmh", 0.0, 3600.0),
    Param("growth_sigma", 3.0,
          "A growth rate counts for the forecast when it exceeds this many of its sigmas", 1.0, 10.0),
    Param("forecast_min_fraction", 0.5,
          "The closure forecast acts once the amplitude is this fraction of the closure amplitude",
          0.0, 1.0),
    Param("forecast_persist_s", 60.0,
          "... and once its growth has been significant for this long, s", 0.0, 600.0),
    Param("sustained_growth_s", 30.0,
          "Comfort: a component not classified as VIV is judged on its amplitude of now (as a "
          "sustained lock-in), not its equivalent over the last crossing, once its growth has "
          "been significant for this long and is beyond what buffeting shows by chance, s",
          0.0, 600.0),
    Param("advisory_period_s", 2.0, "Period of re-publishing the advisory in force, s", 0.1, 60.0,
          runtime=True),
    Param("hold_s", 300.0, "De-escalation hold: a less restrictive advisory must hold this long, s", 0.0, 7200.0,
          runtime=True),
    Param("state_file", "", "JSON file the advisory in force (and an operator override) is persisted to and "
          "restored from; empty: none"),
    Param("input_record_file", "", "MCAP file the node writes every input message it receives to (the raw bytes, "
          "its receive time as log time), so `vivride replay` of it reproduces the node's advisories; "
          "empty: none"),
    Param("output_frame_id", "bridge", "header.frame_id of every output (VivState, ComfortEstimate, Advisory, "
          "/diagnostics): the bridge's TF frame"),
    Param("stamp_future_tolerance_s", 5.0,
          "Input stamped more than this ahead of its receive time (node clock; log time offline) is refused, s",
          0.1, 3600.0),
    Param("stamp_past_tolerance_s", 60.0,
          "Input stamped more than this before its receive time (node clock; log time offline) is refused, s",
          1.0, 86400.0),
    Param("blind_policy", "hold",
          "While a bridge mode of the band is observed by no healthy sensor (blind) the advisory "
          "cannot relax; hold: it holds, nothing more; speed_limit / closure: after blind_after_s "
          "blind, a precautionary SPEED_LIMIT (the lowest posted speed) or CLOSURE",
          choices=BLIND_POLICIES),
    Param("blind_after_s", DEFAULT_BLIND_AFTER_S,
          "Blind this long without a break before blind_policy's precautionary restriction, s",
          0.0, 86400.0),
    Param("clock_offset_bound_s", 0.25,
          "A sensor whose stamps lie consistently further than this from the receive clock has a clock "
          "of its own: its offset is corrected and reported (WARN); within it, stamps are used as "
          "they come, s", 0.01, 60.0),
    Param("clock_offset_max_s", 3600.0,
          "Largest sensor clock offset corrected, s; stamps consistently further off stay refused "
          "(a clock at 1970, or far ahead)", 1.0, 86400.0),
    Param("clock_jump_back_s", 1.0,
          "The receive clock going back by more than this (a re-play, a restarted simulation, a "
          "stepped system clock) restarts the estimation from the new time, s", 0.01, 3600.0),
    Param("state_retry_s", 10.0,
          "A state_file write that failed is retried this often while it fails, s", 1.0, 3600.0),
    # the wind branch (issue 25; used only with `anemometers` in sensors_file)
    Param("lockin_file", "", "Lock-in windows YAML (per bridge mode a wind-speed band and direction sector; "
          "`vivride lockin-map` learns it from a catalogue); empty: none, so no VIV watch"),
    Param("wind_watch_persistence_scale", 0.25,
          "Under a VIV watch (the wind in a mode's lock-in window) the classifier needs this share of "
          "the persistence for that mode", 0.05, 1.0),
    Param("wind_hold_s", 120.0, "A VIV watch is held this long after its wind left the lock-in window, s",
          0.0, 360.0),
    Param("wind_update_period_s", 10.0,
          "The wind statistics, VIV watches and persistence prior are computed at a full update at "
          "least this long after the last computed one (the anemometers' messages judged then, "
          "their silences reported whatever their length), else the last wind report is carried "
          "with its own time; 0: every full update, s", 0.0, 60.0),
)

#: Estimator parameters that may change while the node runs: the decision thresholds, read at
#: every update (the window, band, ingest and tracking parameters size the buffers and tracks).
RUNTIME_ESTIMATOR = ("amplitude_on_m", "amplitude_off_m", "dominance_on", "dominance_off",
                     "envelope_cv_max", "min_snr_db", "onset_min_s", "lock_min_s", "release_min_s",
                     "quiet_min_s", "stale_timeout_s", "min_sensors", "accel_rms_on_ms2",
                     "accel_rms_off_ms2", "persistence_slow_tau", "damping_ratio_min",
                     "span_coherence_min", "span_coherence_off", "span_envelope_cv_max",
                     "span_frequency_std_max", "evidence_amplitude_multiple", "span_min_tau")

#: Most decisions the de-escalation hold keeps (hold_s / update_period_s): each update merges them.
MAX_HOLD_DECISIONS = 3600

_BY_NAME = {p.name: p for p in PARAMETERS}
#: Estimator parameters exposed as ``estimator.<name>`` (its update period is the node's own).
_TRACKER_DEFAULTS = {f.name: getattr(TrackerParams(), f.name) for f in fields(TrackerParams)
                     if f.name != "update_period_s"}


class ParameterError(ConfigError):
    """A refused value or combination; ``names`` are the node parameters it involves (the one
    refused first)."""

    def __init__(self, message: str, names: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.names = names

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (str(self), self.names))


def parameter_name(field_name: str) -> str:
    """The node parameter of a :class:`TrackerParams` field: ``estimator.<field>``, except
    ``update_period_s``, which is the node's own."""
    return field_name if field_name == "update_period_s" else ESTIMATOR_PREFIX + field_name


def ordered_with(name: str) -> tuple[str, str] | None:
    """For a parameter of an ordered pair (``estimator.amplitude_off_m`` <=
    ``estimator.amplitude_on_m``, ...): ("<=" or ">=", the other parameter); else None."""
    for low, high in ORDERED_PAIRS:
        if name == parameter_name(low):
            return "<=", parameter_name(high)
        if name == parameter_name(high):
            return ">=", parameter_name(low)
    return None


@dataclass(frozen=True)
class Settings:
    """Validated node settings."""

    values: dict[str, Any]
    tracker: TrackerParams

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def advisory_config(self, bridge_length_m: float | None = None) -> AdvisoryConfig:
        """The policy settings; ``clearance_time_s`` 0 resolves to ``bridge_length_m`` at
        ``speed_min_kmh`` (needs the bridge length; 1650 m, the default bridge, when None)."""
        v = self.values
        return AdvisoryConfig(
            vehicles=tuple(v["vehicles"]), speed_min_kmh=v["speed_min_kmh"],
            speed_max_kmh=v["speed_max_kmh"], speed_step_kmh=v["speed_step_kmh"],
            ovtv_limit=v["ovtv_limit"], msi_limit_percent=v["msi_limit_percent"],
            closure_coefficient_m_hz=v["closure_coefficient_m_hz"],
            uncertainty_sigma=v["uncertainty_sigma"], hold_s=v["hold_s"],
            clearance_time_s=self.clearance_time_s(bridge_length_m),
            growth_sigma=v["growth_sigma"], forecast_min_fraction=v["forecast_min_fraction"],
            forecast_persist_s=v["forecast_persist_s"],
            sustained_growth_s=v["sustained_growth_s"],
            bridge_length_m=DEFAULT_BRIDGE_LENGTH_M if bridge_length_m is None else float(bridge_length_m))

    def blind_policy(self) -> BlindPolicy:
        """``blind_policy`` and ``blind_after_s``."""
        return BlindPolicy(self.values["blind_policy"], float(self.values["blind_after_s"]))

    def clearance_time_s(self, bridge_length_m: float | None = None) -> float:
        """``clearance_time_s``, or (0) the crossing time of ``bridge_length_m`` at the lowest
        posted speed: 1650 m at 40 km/h = 148.5 s."""
        t = self.values["clearance_time_s"]
        if t > 0:
            return float(t)
        length = DEFAULT_BRIDGE_LENGTH_M if bridge_length_m is None else bridge_length_m
        return float(length) / (self.values["speed_min_kmh"] / 3.6)

    def path(self, name: str) -> Path | None:
        """A file parameter as a Path, None when empty (use the shipped default)."""
        value = self.values[name]
        return Path(value) if value else None

    def as_values(self) -> dict[str, Any]:
        """Every parameter name -> value (estimator parameters as ``estimator.<name>``)."""
        out = dict(self.values)
        out.update({ESTIMATOR_PREFIX + k: getattr(self.tracker, k) for k in _TRACKER_DEFAULTS})
        return out


def all_defaults() -> dict[str, Any]:
    """Every parameter name -> default, estimator parameters as ``estimator.<name>``."""
    d = {p.name: p.default for p in PARAMETERS}
    d.update({ESTIMATOR_PREFIX + k: v for k, v in _TRACKER_DEFAULTS.items()})
    return d


def runtime_parameters() -> tuple[str, ...]:
    """Names of the parameters that may change while the node runs."""
    return tuple(p.name for p in PARAMETERS if p.runtime) + tuple(
        ESTIMATOR_PREFIX + k for k in RUNTIME_ESTIMATOR)


def updated_settings(settings: Settings, changes: Mapping[str, Any]) -> Settings:
    """``settings`` with the runtime ``changes`` applied, validated as at start.

    Raises :class:`ConfigError` naming the parameter: one that cannot change at runtime, or a
    value (or a combination, e.g. ``estimator.amplitude_off_m`` above
    ``estimator.amplitude_on_m``) that is invalid. A combination that only some of ``changes``
    break (lowering ``estimator.amplitude_on_m`` below ``estimator.amplitude_off_m`` alone) is
    a :class:`ParameterError` that says which parameters change together.
    """
    allowed = set(runtime_parameters())
    for name in changes:
        if name not in allowed:
            if name not in all_defaults():
                raise ConfigError(f"{name}: unknown parameter")
            raise ConfigError(f"{name}: cannot change while the node runs (it sizes buffers, "
                              "topics or models built at start); restart the node to change it")
    try:
        return settings_from_values({**settings.as_values(), **changes})
    except ParameterError as exc:
        pair = tuple(exc.names)
        if ordered_with(pair[0]) is None or len(pair) != 2 or all(n in changes for n in pair):
            raise
        pair = tuple(sorted(pair, key=lambda n: n not in changes))  # the one changed first
        example = " ".join(f"{n}={changes[n]!r}" if n in changes else f"{n}=..." for n in pair)
        raise ParameterError(f"{exc}; {exc.names[0]} <= {exc.names[1]} always, so one moves "
                             f"past the other only together with it: set both in one call "
                             f"(`vivride param set {example}`)", exc.names) from None


def value_type(default: Any) -> str:
    """The type of a parameter with ``default``, as rcl_interfaces names its ParameterType:
    ``bool``, ``integer``, ``double``, ``string`` or ``string_array``."""
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "integer"
    if isinstance(default, float):
        return "double"
    return "string_array" if isinstance(default, list) else "string"


def check_value(name: str, value: Any) -> Any:
    """One parameter's value judged alone (its type, range or choices), as
    :func:`settings_from_values` judges it; the combinations are judged there. Raises
    :class:`ConfigError` naming the parameter."""
    defaults = all_defaults()
    if name not in defaults:
        raise ConfigError(f"{name}: unknown parameter")
    return _check(name, value, defaults[name], _BY_NAME.get(name), "")


def _check(name: str, value: Any, default: Any, param: Param | None, where: str) -> Any:
    label = f"{where}{name}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{label}: must be true or false, got {quote(value)}")
        return value
    if isinstance(default, (int, float)) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{label}: must be a number, got {quote(value)}")
        try:
            as_float = float(value)
        except OverflowError:  # an integer beyond any float
            as_float = math.inf
        if not math.isfinite(as_float):
            raise ConfigError(f"{label}: must be finite, got {quote(value)}")
        if isinstance(default, int) and not isinstance(default, bool):
            if as_float != int(as_float):
                raise ConfigError(f"{label}: must be an integer, got {quote(value)}")
            value = int(as_float)
        else:
            value = as_float
        if param is not None and param.min_value is not None and value < param.min_value:
            raise ConfigError(f"{label}: must be >= {param.min_value:g}, got {value:g}")
        if param is not None and param.max_value is not None and value > param.max_value:
            raise ConfigError(f"{label}: must be <= {param.max_value:g}, got {value:g}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{label}: must be a string, got {quote(value)}")
        if param is not None and param.choices is not None and value not in param.choices:
            raise ConfigError(f"{label}: must be one of {', '.join(repr(c) for c in param.choices)}, got {quote(value)}")
        return value
    if isinstance(default, list):
        if not isinstance(value, (list, tuple)) or not all(isinstance(x, str) and x for x in value):
            raise ConfigError(f"{label}: must be a list of names, got {quote(value)}")
        if not value:
            raise ConfigError(f"{label}: must name at least one entry")
        return list(value)
    raise ConfigError(f"{label}: unsupported parameter type")  # pragma: no cover


def settings_from_values(values: Mapping[str, Any], where: str = "") -> Settings:
    """Validate a mapping of parameter name -> value (missing names take their defaults).

    ``where`` prefixes messages (e.g. ``"config/node.yaml: "``). Raises :class:`ConfigError`
    naming the parameter.
    """
    defaults = all_defaults()
    unknown = sorted((str(k) for k in values if k not in defaults))
    if unknown:
        names = ", ".join(k if len(k) <= 40 else quote(k) for k in unknown[:5])
        more = f" (and {len(unknown) - 5} more)" if len(unknown) > 5 else ""
        raise ConfigError(f"{where}unknown parameter(s) {names}{more}")
    out: dict[str, Any] = {}
    tracker_kw: dict[str, Any] = {}
    for name, default in defaults.items():
        value = values.get(name, default)
        checked = _check(name, value, default, _BY_NAME.get(name), where)
        if name.startswith(ESTIMATOR_PREFIX):
            tracker_kw[name[len(ESTIMATOR_PREFIX):]] = checked
        else:
            out[name] = checked
    if out["speed_min_kmh"] > out["speed_max_kmh"]:
        raise ParameterError(f"{where}speed_min_kmh: must be <= speed_max_kmh "
                             f"({out['speed_min_kmh']:g} > {out['speed_max_kmh']:g})",
                             ("speed_min_kmh", "speed_max_kmh"))
    ratio = out["update_period_s"] / out["safety_period_s"]
    if out["safety_period_s"] > out["update_period_s"] or abs(ratio - round(ratio)) > 1e-6:
        raise ParameterError(f"{where}safety_period_s: must divide update_period_s "
                             f"({out['update_period_s']:g} s) a whole number of times, "
                             f"got {out['safety_period_s']:g}", ("safety_period_s", "update_period_s"))
    if out["clock_offset_bound_s"] > out["clock_offset_max_s"]:
        raise ParameterError(f"{where}clock_offset_bound_s: must be <= clock_offset_max_s "
                             f"({out['clock_offset_bound_s']:g} > {out['clock_offset_max_s']:g})",
                             ("clock_offset_bound_s", "clock_offset_max_s"))
    # The hold keeps one decision per full update (a safety step adds one only when it
    # escalates beyond the advisory in force, which is bounded by the levels and speed bands).
    decisions = out["hold_s"] / out["update_period_s"]
    if decisions > MAX_HOLD_DECISIONS:
        raise ParameterError(
            f"{where}hold_s: {out['hold_s']:g} s at update_period_s {out['update_period_s']:g} s "
            f"keeps {decisions:.0f} decisions, more than {MAX_HOLD_DECISIONS} (each update merges "
            f"them all); raise update_period_s to >= {out['hold_s'] / MAX_HOLD_DECISIONS:g} s or "
            "shorten hold_s", ("hold_s", "update_period_s"))
    tracker_kw["update_period_s"] = out["update_period_s"]
    try:
        tracker = TrackerParams(**tracker_kw)
    except TrackerParamError as exc:
        raise ParameterError(where + exc.describe(parameter_name),
                             tuple(parameter_name(f) for f in exc.fields)) from None
    except ValueError as exc:  # pragma: no cover (every refusal of TrackerParams is the above)
        raise ConfigError(f"{where}estimator: {exc}") from None
    return Settings(out, tracker)


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            flat.update(_flatten(v, key + "."))
        else:
            flat[key] = v
    return flat


def load_node_yaml(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> Settings:
    """Settings from a ROS 2 parameters file (``<node or /**>: ros__parameters: {...}``).

    Nested mappings become dotted names (``estimator: {window_s: 90}`` -> ``estimator.window_s``),
    as rcl does. ``overrides`` (e.g. command-line options) win over the file.
    """
    p = Path(path) if path is not None else DEFAULT_NODE_YAML
    data = load_yaml(p)
    values: dict[str, Any] = {}
    for node_key, section in data.items():
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise ConfigError(f"{p}: {quote(node_key)}: expected a mapping with 'ros__parameters'")
        params = section["ros__parameters"]
        if not isinstance(params, Mapping):
            raise ConfigError(f"{p}: {quote(node_key)}.ros__parameters: must be a mapping")
        values.update(_flatten(params))
    values.pop("use_sim_time", None)
    if overrides:
        values.update(overrides)
    return settings_from_values(values, where=f"{p}: ")


_PLAIN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
#: bare words YAML 1.1 reads as booleans or null
_YAML_WORDS = frozenset({"true", "false", "yes", "no", "on", "off", "y", "n", "null"})


def yaml_value(value: Any) -> str:
    """``value`` as a YAML flow scalar or list that rcl and :func:`load_node_yaml` read back as
    the same value and type (strings double-quoted, floats with a point or an exponent)."""
    if isinstance(value, str):
        return json.dumps(value)  # (a JSON string is a YAML double-quoted scalar)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):  # (plain names bare, as the shipped file writes them)
        return "[" + ", ".join(v if isinstance(v, str) and _PLAIN_NAME.fullmatch(v)
                               and v.lower() not in _YAML_WORDS else yaml_value(v)
                               for v in value) + "]"
    if isinstance(value, float):
        if "e" in repr(value):
            return f"{value:.12f}".rstrip("0")  # YAML 1.1 reads 1e-05 as a string
        return repr(value)
    return repr(value)


def node_yaml_text(values: Mapping[str, Any] | None = None, extra: Mapping[str, Any] | None = None,
                   header: Sequence[str] | None = None) -> str:
    """A parameters file: every parameter with its description and its value in ``values``
    (default: the defaults, the shipped config/node.yaml), then the ``extra`` ones (e.g.
    ``use_sim_time``).

    ``vivride node --print-params-file`` prints the defaults; a test checks the shipped file
    equals them, so the defaults live in one place (this module and TrackerParams) and the file
    documents them. ``vivride param dump`` prints a running node's values with ``header``.
    """
    v = {**all_defaults(), **(values or {})}
    lines = list(header) if header is not None else [
        "# Parameters of the vivride node (`vivride node --ros-args --params-file config/node.yaml`).",
        "# `vivride replay` and `vivride demo` read the same file. Regenerate after changing a default:",
        "# `vivride node --print-params-file > config/node.yaml`. Relative topic names follow the",
        "# node's namespace (`-r __ns:=/bridge_a`).",
    ]
    lines += ["/**:", "  ros__parameters:"]
    for p in PARAMETERS:
        rng = ""
        if p.min_value is not None:
            rng = f" [{p.min_value:g}..{p.max_value:g}]"
        if p.choices:
            rng = f" (one of {', '.join(repr(c) for c in p.choices)})"
        runtime = "; settable while the node runs" if p.runtime else ""
        lines.append(f"    # {p.description}{rng}{runtime}")
        lines.append(f"    {p.name}: {yaml_value(v[p.name])}")
    for name, value in (extra or {}).items():
        lines.append(f"    {name}: {yaml_value(value)}")
    lines.append("    # VIV estimator (vivride_ros.estimation.TrackerParams; README: the estimator);")
    lines.append("    # those marked `runtime` can be set while the node runs")
    lines.append("    estimator:")
    for k in _TRACKER_DEFAULTS:
        mark = "  # runtime" if k in RUNTIME_ESTIMATOR else ""
        lines.append(f"      {k}: {yaml_value(v[ESTIMATOR_PREFIX + k])}{mark}")
    return "\n".join(lines) + "\n"
