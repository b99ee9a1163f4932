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
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from .bridge import Bridge, BridgeMode, load_bridge
from .conventions import AxisMeanSquares, Conventions, axis_mean_squares_from_timeseries, combine, get_conventions
from .deterministic import add_parts, expected_comfort_tones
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
    #: every deck tone of the input, (frequency Hz, antinode amplitude m); ``viv_freq_hz`` and
    #: ``viv_amp_m`` are the first's
    tones: tuple[tuple[float, float], ...] = ()

    def as_dict(self) -> dict:
        return asdict(self)


def _check_inputs(speed_kmh, road_class, tones, method) -> None:
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    check_speed_kmh(speed_kmh)
    if road_class is not None:
        check_road_class(road_class)
    if not tones:
        raise ValueError("need at least one (viv_freq_hz, viv_amp_m) tone")
    for f, a in tones:
        check_viv(f, a)


def _tones(viv_freq_hz, viv_amp_m) -> list[tuple[float, float]]:
    """(frequency, amplitude) pairs of one value each or of two sequences of equal length."""
    if isinstance(viv_freq_hz, (list, tuple, np.ndarray)) or isinstance(viv_amp_m, (list, tuple, np.ndarray)):
        fs, amps = list(np.atleast_1d(viv_freq_hz)), list(np.atleast_1d(viv_amp_m))
        if len(fs) != len(amps):
            raise ValueError(f"viv_freq_hz and viv_amp_m: one amplitude per frequency, got "
                             f"{len(fs)} frequencies and {len(amps)} amplitudes")
        return list(zip(fs, amps))
    return [(viv_freq_hz, viv_amp_m)]


def _simulated(
    v: Vehicle, bridge: Bridge, speed_kmh: float, road_class: str | None,
    tones: Sequence[tuple[BridgeMode, float, float, float]], conv: Conventions, solver: str,
    seed: int | None, dt_s: float, coherence_domain: str = "temporal",
) -> tuple[float, float, float, float, float, float, float]:
    """One seeded road realisation and the deck's tones (mode, f, A, phase each) summed into one
    input, solved in the time domain; the road and deck parts alone, and both together (with the
    realisation's small cross terms)."""
    def evaluate(inp) -> AxisMeanSquares:
        if solver == "simulate":
            return fast_axis_mean_squares(v, inp, conv)
        return axis_mean_squares_from_timeseries(newmark_response(v, inp, conv.kinematics), 1 / dt_s,
                                                 inp.window, conv)

    def road_in():
        return road_input(v, bridge, speed_kmh, road_class, dt_s, seed=seed, coherence_domain=coherence_domain)

    def deck_in():
        inputs = [viv_input(v, bridge, mode, speed_kmh, f, amp, dt_s, phase_rad=phase)
                  for mode, f, amp, phase in tones]
        return sum(inputs[1:], inputs[0])

    exposure = bridge.crossing_time_s(speed_kmh)
    zero = AxisMeanSquares({a: 0.0 for a in conv.ovtv_axes}, {a: 0.0 for a in conv.msi_axes}, exposure)
    road = evaluate(road_in()) if road_class is not None else zero
    viv = evaluate(deck_in()) if tones else zero
    o_r, m_r, _ = combine(road, conv)
    o_v, m_v, _ = combine(viv, conv)
    if road_class is not None and tones:
        total = evaluate(road_in() + deck_in())  # one realisation, both inputs together
    else:
        total = add_parts(road, viv, 1.0)
    o, m, msi = combine(total, conv)
    return o, m, msi, o_r, o_v, m_r, m_v


def crossing_comfort(
    vehicle: str | Vehicle,
    speed_kmh: float,
    road_class: str | None,
    viv_freq_hz: float | Sequence[float],
    viv_amp_m: float | Sequence[float],
    method: str = "table",
    bridge: Bridge | None = None,
    *,
    conventions: str | Conventions | None = None,
    table: ComfortTable | None = None,
    seed: int | None = 0,
    viv_phase_rad: float | Sequence[float] = 0.0,
    dt_s: float = DEFAULT_DT_S,
    coherence_domain: str = "temporal",
) -> CrossingComfort:
    """Ride comfort of one crossing of ``bridge`` (default: config/bridge.yaml).

    ``road_class`` None = smooth road; ``viv_amp_m`` 0 = no VIV (antinode amplitude, m); the VIV
    mode shape is the bridge mode nearest to ``viv_freq_hz``. Several tones at once (the deck
    moving in several modes): ``viv_freq_hz`` and ``viv_amp_m`` sequences of equal length (and
    ``viv_phase_rad`` one phase per tone, for "simulate"/"newmark"); "table" and
    "deterministic" give the expectation over independent phases, in which the tones' mean
    squares add. ``conventions`` "paper"
    (default) or "iso" (see :mod:`.conventions`); the table holds the paper's conventions.
    ``seed``/``viv_phase_rad``/``dt_s`` apply to "simulate" and "newmark"; ``coherence_domain``
    "temporal" (the paper's eq. 20 in Hz, default) or "spatial" (eq. 20 in cycles/m) to all but
    "table" (built with "temporal").
    Raises ValueError naming any bad value and its allowed range.
    """
    from .iso2631 import comfort_label

    tones = _tones(viv_freq_hz, viv_amp_m)
    _check_inputs(speed_kmh, road_class, tones, method)
    phases = np.atleast_1d(np.asarray(viv_phase_rad, dtype=float))
    if phases.size not in (1, len(tones)):
        raise ValueError(f"viv_phase_rad: one phase per tone, got {phases.size} for {len(tones)} tones")
    phases = np.broadcast_to(phases, (len(tones),)) if phases.size == 1 else phases
    v = get_vehicle(vehicle)
    b = load_bridge() if bridge is None else bridge
    conv = get_conventions(conventions)
    modes = [b.nearest_mode(f) if a > 0 else None for f, a in tones]
    moving = [(m, float(f), float(a), float(p)) for m, (f, a), p in zip(modes, tones, phases)
              if m is not None]
    if method == "table" and coherence_domain != "temporal":
        raise ValueError("the comfort table uses coherence_domain='temporal'; use method='deterministic'")
    if method == "table":
        t = load_table() if table is None else table
        key = (id(t), v, id(b), conv)
        if key not in _VERIFIED:
            check_table_matches(t, v, b, conv)
            _VERIFIED.add(key)
        r = t.query_tones(v.name, float(speed_kmh), road_class, [(float(f), float(a)) for f, a in tones])
        vals = (r.ovtv, r.msdv, r.msi_percent, r.ovtv_road, r.ovtv_viv, r.msdv_road, r.msdv_viv)
        exposure = r.exposure_s
    elif method == "deterministic":
        e = expected_comfort_tones(v, b, float(speed_kmh), road_class, [m[:3] for m in moving], conv,
                                   coherence_domain=coherence_domain)
        vals = (e.ovtv, e.msdv, e.msi_percent, e.ovtv_road, e.ovtv_viv, e.msdv_road, e.msdv_viv)
        exposure = e.exposure_s
    else:
        vals = _simulated(v, b, float(speed_kmh), road_class, moving, conv, method, seed, dt_s,
                          coherence_domain)
        exposure = b.crossing_time_s(float(speed_kmh))
    ovtv, msdv, msi, o_r, o_v, m_r, m_v = (float(x) for x in vals)
    named = [m.name for m in modes if m is not None]
    return CrossingComfort(
        ovtv=ovtv, msdv=msdv, msi_percent=msi, comfort_label=comfort_label(ovtv), exposure_s=exposure,
        method=method, vehicle=v.name, speed_kmh=float(speed_kmh), road_class=road_class,
        viv_freq_hz=float(tones[0][0]), viv_amp_m=float(tones[0][1]),
        mode="+".join(named) if named else None,
        ovtv_road=o_r, ovtv_viv=o_v, msdv_road=m_r, msdv_viv=m_v,
        tones=tuple((float(f), float(a)) for f, a in tones),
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
