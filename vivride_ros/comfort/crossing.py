"""``crossing_comfort``: ride comfort of one vehicle crossing the bridge during VIV (issue 4).

Methods (all give OVTV in m/s^2, MSDV in m/s^1.5, MSI in %, exposure = length / speed):

* ``"table"`` -- the precomputed comfort model (:mod:`.table`), microseconds per query;
* ``"deterministic"`` -- the expected (ensemble-mean) comfort, no random input
  (:mod:`.deterministic`), milliseconds;
* ``"simulate"`` -- one seeded road realisation plus the VIV input with phase ``viv_phase_rad``,
  solved by the fast FFT path with frequency-domain weighting
  (:func:`.solvers.fast_axis_mean_squares`);
* ``"newmark"`` -- the same inputs through the paper's Newmark-beta time stepping.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .bridge import Bridge, BridgeMode, load_bridge
from .conventions import AxisMeanSquares, Conventions, axis_mean_squares_from_timeseries, combine, get_conventions
from .deterministic import add_parts, expected_comfort
from .excitation import check_speed_kmh, check_viv, road_input, viv_input
from .road import check_road_class
from .solvers import DEFAULT_DT_S, fast_axis_mean_squares, newmark_response
from .table import ComfortTable, check_table_matches, load_table
from .vehicles import Vehicle, get_vehicle

METHODS = ("table", "deterministic", "simulate", "newmark")
_VERIFIED: set = set()  # (table, vehicle, bridge, conventions) already checked to match


@dataclass(frozen=True)
class CrossingComfort:
    """Comfort of one crossing. ``*_road``/``*_viv``: the parts alone (they add in square)."""

    ovtv: float  # m/s^2
    msdv: float  # m/s^1.5
    msi_percent: float
    comfort_label: str
    exposure_s: float
    method: str
    vehicle: str
    speed_kmh: float
    road_class: str | None
    viv_freq_hz: float
    viv_amp_m: float
    mode: str | None
    ovtv_road: float
    ovtv_viv: float
    msdv_road: float
    msdv_viv: float

    def as_dict(self) -> dict:
        return asdict(self)


def _check_inputs(speed_kmh, road_class, viv_freq_hz, viv_amp_m, method) -> None:
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    check_speed_kmh(speed_kmh)
    if road_class is not None:
        check_road_class(road_class)
    check_viv(viv_freq_hz, viv_amp_m)


def _simulated(
    v: Vehicle, bridge: Bridge, speed_kmh: float, road_class: str | None, mode: BridgeMode | None,
    f: float, amp: float, conv: Conventions, solver: str, seed: int | None, phase: float, dt_s: float,
    coherence_domain: str = "temporal",
) -> tuple[float, float, float, float, float, float, float]:
    def evaluate(inp) -> AxisMeanSquares:
        if solver == "simulate":
            return fast_axis_mean_squares(v, inp, conv)
        return axis_mean_squares_from_timeseries(newmark_response(v, inp, conv.kinematics), 1 / dt_s,
                                                 inp.window, conv)

    parts: list[AxisMeanSquares] = []
    for kind in ("road", "viv"):
        if kind == "road" and road_class is None or kind == "viv" and (mode is None or amp == 0):
            continue
        if kind == "road":
            inp = road_input(v, bridge, speed_kmh, road_class, dt_s, seed=seed, coherence_domain=coherence_domain)
        else:
            inp = viv_input(v, bridge, mode, speed_kmh, f, amp, dt_s, phase_rad=phase)
        parts.append(evaluate(inp))
    exposure = bridge.crossing_time_s(speed_kmh)
    zero = AxisMeanSquares({a: 0.0 for a in conv.ovtv_axes}, {a: 0.0 for a in conv.msi_axes}, exposure)
    road = parts[0] if road_class is not None else zero
    viv = parts[-1] if (mode is not None and amp > 0) else zero
    o_r, m_r, _ = combine(road, conv)
    o_v, m_v, _ = combine(viv, conv)
    if road_class is not None and mode is not None and amp > 0:
        # one realisation, both inputs together (includes the realisation's small cross term)
        r = road_input(v, bridge, speed_kmh, road_class, dt_s, seed=seed, coherence_domain=coherence_domain)
        w = viv_input(v, bridge, mode, speed_kmh, f, amp, dt_s, phase_rad=phase)
        total = evaluate(r + w)
    else:
        total = add_parts(road, viv, 1.0)
    o, m, msi = combine(total, conv)
    return o, m, msi, o_r, o_v, m_r, m_v


def crossing_comfort(
    vehicle: str | Vehicle,
    speed_kmh: float,
    road_class: str | None,
    viv_freq_hz: float,
    viv_amp_m: float,
    method: str = "table",
    bridge: Bridge | None = None,
    *,
    conventions: str | Conventions | None = None,
    table: ComfortTable | None = None,
    seed: int | None = 0,
    viv_phase_rad: float = 0.0,
    dt_s: float = DEFAULT_DT_S,
    coherence_domain: str = "temporal",
) -> CrossingComfort:
    """Ride comfort of one crossing of ``bridge`` (default: config/bridge.yaml).

    ``road_class`` None = smooth road; ``viv_amp_m`` 0 = no VIV (antinode amplitude, m); the VIV
    mode shape is the bridge mode nearest to ``viv_freq_hz``. ``conventions`` "paper"
    (default) or "iso" (see :mod:`.conventions`); the table holds the paper's conventions.
    ``seed``/``viv_phase_rad``/``dt_s`` apply to "simulate" and "newmark"; ``coherence_domain``
    "temporal" (the paper's eq. 20 in Hz, default) or "spatial" (eq. 20 in cycles/m) to all but
    "table" (built with "temporal").
    Raises ValueError naming any bad value and its allowed range.
    """
    from .iso2631 import comfort_label

    _check_inputs(speed_kmh, road_class, viv_freq_hz, viv_amp_m, method)
    v = get_vehicle(vehicle)
    b = load_bridge() if bridge is None else bridge
    conv = get_conventions(conventions)
    mode = b.nearest_mode(viv_freq_hz) if viv_amp_m > 0 else None
    if method == "table" and coherence_domain != "temporal":
        raise ValueError("the comfort table uses coherence_domain='temporal'; use method='deterministic'")
    if method == "table":
        t = load_table() if table is None else table
        key = (id(t), v, id(b), conv)
        if key not in _VERIFIED:
            check_table_matches(t, v, b, conv)
            _VERIFIED.add(key)
        r = t.query(v.name, float(speed_kmh), road_class, float(viv_freq_hz), float(viv_amp_m))
        vals = (r.ovtv, r.msdv, r.msi_percent, r.ovtv_road, r.ovtv_viv, r.msdv_road, r.msdv_viv)
        exposure = r.exposure_s
    elif method == "deterministic":
        e = expected_comfort(v, b, float(speed_kmh), road_class, mode, float(viv_freq_hz), float(viv_amp_m), conv,
                             coherence_domain=coherence_domain)
        vals = (e.ovtv, e.msdv, e.msi_percent, e.ovtv_road, e.ovtv_viv, e.msdv_road, e.msdv_viv)
        exposure = e.exposure_s
    else:
        vals = _simulated(v, b, float(speed_kmh), road_class, mode, float(viv_freq_hz), float(viv_amp_m),
                          conv, method, seed, viv_phase_rad, dt_s, coherence_domain)
        exposure = b.crossing_time_s(float(speed_kmh))
    ovtv, msdv, msi, o_r, o_v, m_r, m_v = (float(x) for x in vals)
    return CrossingComfort(
        ovtv=ovtv, msdv=msdv, msi_percent=msi, comfort_label=comfort_label(ovtv), exposure_s=exposure,
        method=method, vehicle=v.name, speed_kmh=float(speed_kmh), road_class=road_class,
        viv_freq_hz=float(viv_freq_hz), viv_amp_m=float(viv_amp_m), mode=None if mode is None else mode.name,
        ovtv_road=o_r, ovtv_viv=o_v, msdv_road=m_r, msdv_viv=m_v,
    )


def crossing_comfort_many(
    vehicles: list[str],
    speeds_kmh: np.ndarray,
    road_class: str | None,
    viv_freq_hz: float,
    viv_amp_m: float,
    *,
    table: ComfortTable | None = None,
) -> dict[str, np.ndarray]:
    """Table answers for every vehicle x every speed at one (f, A): arrays (n_vehicles, n_speeds)
    of ``ovtv``, ``msdv``, ``msi_percent``, ``exposure_s`` (default bridge and conventions)."""
    if road_class is not None:
        check_road_class(road_class)
    if not (isinstance(viv_freq_hz, (int, float, np.floating)) and viv_freq_hz > 0 and math.isfinite(viv_freq_hz)):
        raise ValueError(f"viv_freq_hz must be > 0 Hz, got {viv_freq_hz!r}")
    t = load_table() if table is None else table
    return t.query_many(vehicles, speeds_kmh, road_class, float(viv_freq_hz), float(viv_amp_m))
