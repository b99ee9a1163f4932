"""Messages → plain, JSON-ready dicts for the dashboard (no ROS import: duck-typed on attributes).

The dashboard is an input boundary: every value from the network is bounded here (string
lengths, list lengths, finite numbers or ``None``) so nothing behind it defends itself again.
Fields that other issues add to the messages (the forecast and comfort amplitudes of issue 9,
the mode-shape checks of issue 15, the override source of issue 10) are read with ``getattr``
and a default: the dashboard works with the messages as they are and shows the new fields once
they exist.
"""

from __future__ import annotations

import math
from typing import Any

from ..replay import finite_or_none
from ..untrusted import printable

LEVEL_NAMES = ("NORMAL", "SPEED_LIMIT", "CLOSURE")
#: Advisory.source values (issue 10): AUTOMATIC=0, MANUAL=1.
SOURCE_NAMES = ("AUTOMATIC", "MANUAL")
#: VivMode.state values and their severity order for merging (QUIET < DECAYING < ONSET < LOCKED).
STATE_NAMES = ("quiet", "onset", "locked", "decaying")
STATE_SEVERITY = {0: 0, 3: 1, 1: 2, 2: 3}
#: diagnostic_msgs/DiagnosticStatus levels.
DIAG_LEVEL_NAMES = ("OK", "WARN", "ERROR", "STALE")

MAX_TEXT = 1000        # reason, diagnostic message
MAX_NAME = 200         # bridge, vehicle, sensor id, status name, key/value
MAX_MODES = 8          # tracked modes kept per VivState (largest amplitudes)
MAX_SENSORS = 64       # per-sensor amplitudes kept per mode
MAX_VEHICLES = 16      # vehicle limits kept per advisory
MAX_VALUES = 32        # key/value pairs kept per diagnostic status
MAX_WATCHES = 16       # VIV watches kept per VivState


def text(value: Any, limit: int = MAX_TEXT) -> str:
    """``value`` as a string of at most ``limit`` characters (marked with … when cut), every
    control, bidi and zero-width character as a visible escape (a reason with a newline, an ANSI
    colour code or a right-to-left override shows as typed: :func:`~vivride_ros.untrusted.printable`)."""
    s = printable(value if isinstance(value, str) else str(value))
    return s if len(s) <= limit else s[: limit - 1] + "…"


def num(value: Any) -> float | None:
    """A finite float, or None (NaN, inf, missing or not a number)."""
    try:
        return finite_or_none(float(value))
    except (TypeError, ValueError):
        return None


def opt(msg: Any, name: str) -> float | None:
    """An optional numeric field: None when the message has no such field or it is not finite."""
    return num(getattr(msg, name, None))


def time_s(stamp: Any) -> float | None:
    """Seconds of a builtin_interfaces/Time (or of a float of seconds); None for zero (= not set)."""
    if stamp is None:
        return None
    if isinstance(stamp, (int, float)) and not isinstance(stamp, bool):  # a field in seconds
        return num(stamp) if stamp > 0 else None
    try:
        t = float(getattr(stamp, "sec", 0)) + float(getattr(stamp, "nanosec", 0)) * 1e-9
    except (TypeError, ValueError):
        return None
    return t if math.isfinite(t) and t > 0 else None


def level_name(level: int) -> str:
    return LEVEL_NAMES[level] if 0 <= level < len(LEVEL_NAMES) else f"UNKNOWN({level})"


def _int(value: Any, default: int = 0) -> int:
    if isinstance(value, (bytes, bytearray)):
        return value[0] if value else default
    try:
        return int(value)
    except (TypeError, ValueError):
        return default


def advisory_view(msg: Any) -> dict[str, Any]:
    """vivride_msgs/Advisory → dict. ``source`` is None until the message carries the field."""
    level = _int(getattr(msg, "level", -1), -1)
    source = getattr(msg, "source", None)
    view: dict[str, Any] = {
        "stamp_s": time_s(getattr(msg, "header", None) and msg.header.stamp),
        "bridge": text(getattr(msg, "bridge", ""), MAX_NAME),
        "level": level,
        "level_name": level_name(level),
        "min_speed_kmh": opt(msg, "min_speed_kmh"),
        "max_speed_kmh": opt(msg, "max_speed_kmh"),
        "reason": text(getattr(msg, "reason", "")),
        "frequency_hz": opt(msg, "frequency_hz"),
        "amplitude_m": opt(msg, "amplitude_m"),
        "closure_amplitude_m": opt(msg, "closure_amplitude_m"),
        "since_s": time_s(getattr(msg, "since", None)),
        "stale_data": bool(getattr(msg, "stale_data", False)),
        "vehicle_limits": [
            {"vehicle": text(getattr(v, "vehicle", ""), MAX_NAME),
             "allowed": bool(getattr(v, "allowed", False)),
             "min_speed_kmh": opt(v, "min_speed_kmh"), "max_speed_kmh": opt(v, "max_speed_kmh")}
            for v in list(getattr(msg, "vehicle_limits", []))[:MAX_VEHICLES]],
        # issue 9 (decision speed): forecast of the governing component; None = not approaching
        "time_to_closure_s": opt(msg, "time_to_closure_s"),
        "time_to_comfort_limit_s": opt(msg, "time_to_comfort_limit_s"),
        # issue 10 (sensor stack): AUTOMATIC or MANUAL once the field exists
        "source": None if source is None else (
            SOURCE_NAMES[_int(source)] if 0 <= _int(source) < len(SOURCE_NAMES) else f"UNKNOWN({_int(source)})"),
        "source_name": text(getattr(msg, "source_name", ""), MAX_NAME) if source is not None else None,
        "operator": text(getattr(msg, "operator_name", ""), MAX_NAME) if source is not None else None,
        "override_expires_s": time_s(getattr(msg, "override_expires", None)),
    }
    return view


def mode_view(m: Any) -> dict[str, Any]:
    """vivride_msgs/VivMode → dict (new fields of issues 9 and 15 when present, else None)."""
    state = _int(getattr(m, "state", 0))
    ids = [text(s, MAX_NAME) for s in list(getattr(m, "sensor_ids", []))[:MAX_SENSORS]]
    amps = [num(a) for a in list(getattr(m, "sensor_amplitude_m", []))[:MAX_SENSORS]]
    shape_ok = getattr(m, "shape_ok", None)
    return {
        "track_id": _int(getattr(m, "track_id", 0)),
        "state": state,
        "state_name": STATE_NAMES[state] if 0 <= state < len(STATE_NAMES) else f"unknown({state})",
        "frequency_hz": opt(m, "frequency_hz"),
        "frequency_std_hz": opt(m, "frequency_std_hz"),
        "amplitude_m": opt(m, "amplitude_m"),
        "amplitude_std_m": opt(m, "amplitude_std_m"),
        "bridge_mode_index": _int(getattr(m, "bridge_mode_index", -1), -1),
        # issue 23: the bridge file's name and frequency of that mode ("" / None: none, or a
        # message from before the fields existed)
        "bridge_mode_name": text(getattr(m, "bridge_mode_name", ""), MAX_NAME),
        "bridge_mode_frequency_hz": opt(m, "bridge_mode_frequency_hz"),
        "dominance": opt(m, "dominance"),
        "sensors": dict(zip(ids, amps)),
        "event_start_s": time_s(getattr(m, "event_start", None)),
        # issue 9
        "amplitude_now_m": opt(m, "amplitude_now_m"),
        "growth_rate_m_s": opt(m, "growth_rate_m_s"),
        "closure_amplitude_m": opt(m, "closure_amplitude_m"),
        "comfort_amplitude_m": opt(m, "comfort_amplitude_m"),
        "time_to_closure_s": opt(m, "time_to_closure_s"),
        "time_to_comfort_limit_s": opt(m, "time_to_comfort_limit_s"),
        # issue 15
        "shape_mac": opt(m, "shape_mac"),
        "shape_ok": None if shape_ok is None else bool(shape_ok),
    }


def state_view(msg: Any) -> dict[str, Any]:
    """vivride_msgs/VivState → dict; at most :data:`MAX_MODES` modes (the largest, dominant first)."""
    modes = [mode_view(m) for m in getattr(msg, "modes", [])]
    dom = _int(getattr(msg, "dominant_index", -1), -1)
    dominant = modes[dom] if 0 <= dom < len(modes) else None
    if len(modes) > MAX_MODES:
        rest = sorted((m for m in modes if m is not dominant), key=lambda m: -(m["amplitude_m"] or 0.0))
        modes = ([dominant] if dominant else []) + rest[: MAX_MODES - (1 if dominant else 0)]
    return {
        "stamp_s": time_s(getattr(msg, "header", None) and msg.header.stamp),
        "bridge": text(getattr(msg, "bridge", ""), MAX_NAME),
        "is_viv": bool(getattr(msg, "is_viv", False)),
        "stale": bool(getattr(msg, "stale", False)),
        "dominant_track": dominant["track_id"] if dominant else None,
        "window_s": opt(msg, "window_s"),
        "sensors_ok": _int(getattr(msg, "sensors_ok", 0)),
        "modes": modes,
        # issue 25: the deck wind and the VIV watches (None / []: no anemometers, or a message
        # from before the fields existed)
        "wind": wind_view(getattr(msg, "wind", None)),
        "watches": [watch_view(w) for w in list(getattr(msg, "watches", []))[:MAX_WATCHES]],
    }


def wind_view(w: Any) -> dict[str, Any] | None:
    """vivride_msgs/WindStats -> dict; None when absent or not valid (no wind data)."""
    if w is None or not bool(getattr(w, "valid", False)):
        return None
    return {"averaging_s": opt(w, "averaging_s"), "speed_mps": opt(w, "speed_mps"),
            "direction_deg": opt(w, "direction_deg"), "incidence_deg": opt(w, "incidence_deg"),
            "turbulence_intensity": opt(w, "turbulence_intensity"),
            "attack_deg": opt(w, "attack_deg"), "coverage": opt(w, "coverage")}


def watch_view(w: Any) -> dict[str, Any]:
    """vivride_msgs/LockinWatch -> dict (texts bounded and made printable)."""
    return {"bridge_mode_index": _int(getattr(w, "bridge_mode_index", -1), -1),
            "bridge_mode_name": text(getattr(w, "bridge_mode_name", ""), MAX_NAME),
            "bridge_mode_frequency_hz": opt(w, "bridge_mode_frequency_hz"),
            "speed_min_mps": opt(w, "speed_min_mps"), "speed_max_mps": opt(w, "speed_max_mps"),
            "sector_start_deg": opt(w, "sector_start_deg"),
            "sector_end_deg": opt(w, "sector_end_deg"),
            "speed_mps": opt(w, "speed_mps"), "direction_deg": opt(w, "direction_deg"),
            "held": bool(getattr(w, "held", False)), "since_s": time_s(getattr(w, "since", None)),
            "text": text(getattr(w, "text", ""), MAX_NAME)}


def diagnostic_view(status: Any) -> dict[str, Any]:
    """diagnostic_msgs/DiagnosticStatus → dict (level as int 0..3, names bounded)."""
    level = _int(getattr(status, "level", 0))
    values = {}
    for kv in list(getattr(status, "values", []))[:MAX_VALUES]:
        values[text(getattr(kv, "key", ""), MAX_NAME)] = text(getattr(kv, "value", ""), MAX_NAME)
    return {
        "name": text(getattr(status, "name", ""), MAX_NAME),
        "hardware_id": text(getattr(status, "hardware_id", ""), MAX_NAME),
        "level": level,
        "level_name": DIAG_LEVEL_NAMES[level] if 0 <= level < len(DIAG_LEVEL_NAMES) else f"UNKNOWN({level})",
        "message": text(getattr(status, "message", "")),
        "values": values,
    }


def split_status_name(name: str) -> tuple[str, str] | None:
    """``vivride/<bridge>/sensor/<id>`` or ``vivride/<bridge>/<component>`` → (bridge, rest).

    None for statuses that are not the node's (another stack sharing /diagnostics)."""
    parts = name.split("/")
    if len(parts) < 3 or parts[0] != "vivride":
        return None
    if len(parts) >= 4 and parts[-2] == "sensor":
        return "/".join(parts[1:-2]), "sensor/" + parts[-1]
    return "/".join(parts[1:-1]), parts[-1]
