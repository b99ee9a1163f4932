"""Traffic advisory policy: from a VIV estimate and a comfort model to NORMAL / SPEED_LIMIT / CLOSURE.

Pure (no ROS). Two parts:

* :func:`decide` — a pure function. For the current VIV estimate, taken conservatively
  (amplitude + k·sigma, and the worst of the frequencies f - k·sigma_f, f, f + k·sigma_f), it
  evaluates OVTV and MSI for every vehicle type and every candidate speed of the posted range
  (exposure = crossing time at that speed, inside the comfort model). A speed is allowed for a
  vehicle type when OVTV <= ``ovtv_limit`` and MSI <= ``msi_limit_percent``; the recommended band is
  the longest run of consecutive candidate speeds allowed for *every* type (OVTV rises and MSI
  falls with speed, so the allowed speeds normally form one band).
  NORMAL: the whole posted range is allowed. SPEED_LIMIT: part of it is. CLOSURE: none is, or the
  conservative amplitude exceeds the closure amplitude ``closure_coefficient_m_hz / f``
  (default 0.04/f m: the limit for vertical bending VIV of the Chinese wind-resistant design
  specification for highway bridges, JTG/T 3360-01-2018), or the forecast says the closure
  amplitude will be reached within ``clearance_time_s`` (the time vehicles on the deck need to
  leave it), with a growth rate that is statistically significant (rate > ``growth_sigma``
  sigma) and has been so for ``forecast_persist_s`` (a buffeting envelope rises for a while too),
  once the amplitude is at least ``forecast_min_fraction`` of the closure amplitude. The estimate may be of any narrow-band deck motion, classified as VIV or not
  (:class:`VivInput` ``classified``): classification names what was seen, it never holds back a
  restriction the motion requires.
* :func:`decide_crossing` — the policy the pipeline runs (issue 21): what "the measured motion
  requires" is per limit. Closure: each component's conservative amplitude of now against
  0.04/f, and the closure forecast (:func:`closure_decision`, as :func:`decide`). Comfort: the
  motion a vehicle entering now would feel over its crossing at each candidate speed, every
  component together (weighted mean squares add, :mod:`~vivride_ros.comfort.joint`), each
  sustained one at its amplitude of now and any other at its equivalent amplitude over the last
  crossing time (:mod:`~vivride_ros.exposure`).
* :func:`comfort_limit_amplitude_m` / :func:`time_to_amplitude_s` — the comfort model's
  restriction amplitude at a frequency (bisection) and the forecast time to reach an amplitude.
* :class:`AdvisoryHold` — the small state: the advisory in force is the most restrictive decision
  of the last ``hold_s`` seconds, so it escalates at once and relaxes only after ``hold_s`` of
  less restrictive decisions; never relaxes because data stopped (stale input keeps the advisory
  in force and restarts the hold).
  Its state round-trips through JSON so a restarted node starts from its last advisory.
"""

from __future__ import annotations

import math
import re
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # (the comfort package imports scipy: only where the policy uses it)
    from .comfort.joint import ComfortParts, JointComfort


class Level(IntEnum):
    """Advisory level; the values equal the constants of vivride_msgs/Advisory."""

    NORMAL = 0
    SPEED_LIMIT = 1
    CLOSURE = 2


#: comfort(vehicle, speeds_kmh, frequency_hz, amplitude_m) -> (ovtv m/s², msi %) arrays over speeds.
ComfortFn = Callable[[str, np.ndarray, float, float], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class AdvisoryConfig:
    """Limits and candidate speeds of the policy (node parameters of the same names)."""

    vehicles: tuple[str, ...] = ("sedan", "truck", "van", "bus")
    speed_min_kmh: float = 40.0
    speed_max_kmh: float = 80.0
    speed_step_kmh: float = 5.0
    ovtv_limit: float = 0.315
    msi_limit_percent: float = 2.0
    closure_coefficient_m_hz: float = 0.04
    uncertainty_sigma: float = 2.0
    hold_s: float = 300.0
    clearance_time_s: float = 150.0
    growth_sigma: float = 3.0
    forecast_min_fraction: float = 0.5
    forecast_persist_s: float = 60.0
    #: comfort: a component not classified as VIV counts as sustained (judged on its amplitude
    #: of now) once its growth has been significant for this long, s
    sustained_growth_s: float = 30.0
    #: the deck's length, m: a vehicle's crossing time at speed v is ``bridge_length_m / v``
    bridge_length_m: float = 1650.0

    def __post_init__(self) -> None:
        if not self.vehicles:
            raise ValueError("vehicles: at least one vehicle type is required")
        if not 0 < self.speed_min_kmh <= self.speed_max_kmh:
            raise ValueError(
                f"speed range: need 0 < speed_min_kmh <= speed_max_kmh, got "
                f"{self.speed_min_kmh:g}..{self.speed_max_kmh:g}"
            )
        for name in ("speed_step_kmh", "ovtv_limit", "msi_limit_percent", "closure_coefficient_m_hz",
                     "bridge_length_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be > 0, got {value!r}")
        for name in ("uncertainty_sigma", "hold_s", "clearance_time_s", "growth_sigma",
                     "forecast_min_fraction", "forecast_persist_s", "sustained_growth_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: must be >= 0, got {value!r}")
        n = int(math.floor((self.speed_max_kmh - self.speed_min_kmh) / self.speed_step_kmh + 1e-9))
        speeds = self.speed_min_kmh + self.speed_step_kmh * np.arange(n + 1)
        if speeds[-1] < self.speed_max_kmh - 1e-9:
            speeds = np.append(speeds, self.speed_max_kmh)
        # (derived once: every decision asks for them; not fields, so not compared or saved)
        object.__setattr__(self, "_speeds", speeds)
        object.__setattr__(self, "_crossings", self.bridge_length_m / (speeds / 3.6))

    def speeds_kmh(self) -> np.ndarray:
        """Candidate speeds: speed_min_kmh to speed_max_kmh in steps of speed_step_kmh (both ends kept)."""
        return self._speeds.copy()  # type: ignore[attr-defined]

    def crossing_times_s(self) -> np.ndarray:
        """A vehicle's time on the deck at each candidate speed, s: ``bridge_length_m / v``
        (the comfort model's exposure; 148.5 s at 40 km/h, 74.25 s at 80 km/h on 1650 m)."""
        return self._crossings.copy()  # type: ignore[attr-defined]


@dataclass(frozen=True)
class VivInput:
    """The estimate of one narrow-band deck motion the policy acts on (antinode displacement
    amplitude, m; its growth rate, m/s, NaN when unknown).

    ``classified``: the tracker calls it VIV (only the reason text depends on it).
    ``comfort_amplitude_m``: the comfort model's restriction amplitude at this frequency (for the
    forecast time to the comfort limit; NaN: not known). ``growing_for_s``: how long the growth
    rate has been significant without a break, s.
    ``note``: what the amplitude rests on when that is not the configured mode shape (e.g. the
    measured shape did not fit it); it is quoted in the decision's reason.
    ``time_to_closure_s`` / ``time_to_comfort_limit_s``: the nominal forecasts to report, s (the
    safety path's :meth:`~vivride_ros.safety.GrowthHistory.forecast`, so the Advisory says what
    the governing VivMode says); None: forecast here from the amplitude and growth rate. They are
    reported only; the decision's escalation uses its own conservative forecast.
    """

    frequency_hz: float
    amplitude_m: float
    frequency_std_hz: float = 0.0
    amplitude_std_m: float = 0.0
    growth_rate_m_s: float = math.nan
    growth_rate_std_m_s: float = math.nan
    classified: bool = True
    comfort_amplitude_m: float = math.nan
    growing_for_s: float = math.inf
    note: str = ""
    time_to_closure_s: float | None = None
    time_to_comfort_limit_s: float | None = None
    #: the amplitude the closure rule reads and its 1-sigma, m (NaN: ``amplitude_m`` and
    #: ``amplitude_std_m``; :attr:`~vivride_ros.estimation.nowcast.ComponentNow.
    #: amplitude_for_closure_m`): the closure takes the larger conservative amplitude of the
    #: two (:func:`conservative_for_closure_m`), comfort ``amplitude_m``'s alone
    amplitude_for_closure_m: float = math.nan
    amplitude_for_closure_std_m: float = math.nan


def conservative_for_closure_m(amplitude_m: float, amplitude_std_m: float,
                               conservative_m: float, k: float) -> float:
    """The conservative amplitude the closure rule reads, m: the larger of ``conservative_m``
    (A + k sigma of the amplitude comfort reads) and ``amplitude_m + k amplitude_std_m`` (the
    closure's own amplitude, :attr:`VivInput.amplitude_for_closure_m`; ignored where NaN), so
    that the closure is never less restrictive than on comfort's amplitude."""
    if not (math.isfinite(amplitude_m) and math.isfinite(amplitude_std_m)):
        return conservative_m
    return max(conservative_m, amplitude_m + k * max(amplitude_std_m, 0.0))


@dataclass(frozen=True)
class VehicleLimit:
    """Allowed speed band of one vehicle type (NaN band when not allowed)."""

    vehicle: str
    allowed: bool
    min_speed_kmh: float
    max_speed_kmh: float


@dataclass(frozen=True)
class VehicleComfortRow:
    """Worst-case comfort of one vehicle type at one candidate speed."""

    vehicle: str
    speed_kmh: float
    ovtv: float
    msi_percent: float


@dataclass(frozen=True)
class Decision:
    """One policy decision (what vivride_msgs/Advisory carries, minus the header)."""

    level: Level
    min_speed_kmh: float
    max_speed_kmh: float
    reason: str
    frequency_hz: float = math.nan
    amplitude_m: float = 0.0
    closure_amplitude_m: float = math.nan
    vehicle_limits: tuple[VehicleLimit, ...] = ()
    comfort: tuple[VehicleComfortRow, ...] = field(default=(), compare=False)
    time_to_closure_s: float = math.nan
    time_to_comfort_limit_s: float = math.nan

    def to_json(self) -> dict[str, Any]:
        """JSON-serialisable form (the comfort rows are left out)."""
        d = asdict(self)
        d.pop("comfort")
        d["level"] = self.level.name
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Decision:
        """Inverse of :meth:`to_json`; raises ValueError naming a bad field."""
        try:
            limits = tuple(VehicleLimit(**v) for v in d.get("vehicle_limits", ()))
            return cls(
                level=Level[d["level"]],
                min_speed_kmh=float(d["min_speed_kmh"]),
                max_speed_kmh=float(d["max_speed_kmh"]),
                reason=str(d["reason"]),
                frequency_hz=float(d.get("frequency_hz", math.nan)),
                amplitude_m=float(d.get("amplitude_m", 0.0)),
                closure_amplitude_m=float(d.get("closure_amplitude_m", math.nan)),
                vehicle_limits=limits,
                time_to_closure_s=float(d.get("time_to_closure_s", math.nan)),
                time_to_comfort_limit_s=float(d.get("time_to_comfort_limit_s", math.nan)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"advisory state: bad or missing field: {exc}") from None


def closure_amplitude_m(frequency_hz: float, coefficient_m_hz: float = 0.04) -> float:
    """Closure amplitude h = coefficient / f (m); JTG/T 3360-01-2018 gives 0.04/f for vertical VIV."""
    if not frequency_hz > 0:
        raise ValueError(f"frequency_hz: must be > 0, got {frequency_hz!r}")
    return coefficient_m_hz / frequency_hz


def time_to_amplitude_s(amplitude_m: float, growth_rate_m_s: float, growth_rate_std_m_s: float,
                        target_m: float, growth_sigma: float) -> float:
    """Forecast time until ``amplitude_m`` growing at ``growth_rate_m_s`` reaches ``target_m``, s.

    0 when already there; NaN when the target is unknown or the amplitude is not approaching it
    with statistical significance (rate <= ``growth_sigma`` x its 1-sigma, or not finite). Linear
    extrapolation: ``(target - amplitude) / rate``.
    """
    if not math.isfinite(target_m):
        return math.nan
    if amplitude_m >= target_m:
        return 0.0
    if not (math.isfinite(growth_rate_m_s) and growth_rate_m_s > 0
            and growth_rate_m_s > growth_sigma * max(growth_rate_std_m_s, 0.0)):
        return math.nan
    return (target_m - amplitude_m) / growth_rate_m_s


def comfort_limit_amplitude_m(frequency_hz: float, comfort: ComfortFn, cfg: AdvisoryConfig,
                              upper_m: float | None = None, rel_tol: float = 1e-3) -> float:
    """Smallest antinode amplitude at which the comfort model restricts traffic at
    ``frequency_hz`` (the estimate taken as exact: no uncertainty), by bisection, m.

    OVTV and MSI grow with the amplitude, so the restricted amplitudes form one interval. 0 when
    the road alone already restricts; NaN when nothing up to ``upper_m`` (default: the closure
    amplitude there, beyond which the closure rule governs) restricts.
    """
    hi = closure_amplitude_m(frequency_hz, cfg.closure_coefficient_m_hz) if upper_m is None else upper_m
    exact = replace(cfg, uncertainty_sigma=0.0)

    def restricts(a: float) -> bool:
        return _comfort_level(VivInput(frequency_hz, a), comfort, exact) != Level.NORMAL

    if restricts(0.0):
        return 0.0
    if not restricts(hi):
        return math.nan
    lo = 0.0
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if restricts(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _comfort_level(viv: VivInput, comfort: ComfortFn, cfg: AdvisoryConfig) -> Level:
    """The level the comfort limits alone give (no closure rule, no forecast)."""
    speeds = cfg.speeds_kmh()
    ok = np.ones(speeds.size, dtype=bool)
    for vehicle in cfg.vehicles:
        o, m = comfort(vehicle, speeds, viv.frequency_hz, viv.amplitude_m)
        ok &= (np.asarray(o, dtype=float) <= cfg.ovtv_limit) & (np.asarray(m, dtype=float) <= cfg.msi_limit_percent)
    if ok.all():
        return Level.NORMAL
    return Level.SPEED_LIMIT if ok.any() else Level.CLOSURE


def _longest_run(mask: np.ndarray | Sequence[bool]) -> tuple[int, int] | None:
    """(first, last) index of the longest run of True in ``mask``, the lower one on ties."""
    best: tuple[int, int] | None = None
    start = None
    flags = mask.tolist() if isinstance(mask, np.ndarray) else list(mask)  # (Python bools)
    for i, ok in enumerate(flags + [False]):
        if ok and start is None:
            start = i
        elif not ok and start is not None:
            if best is None or (i - 1 - start) > (best[1] - best[0]):
                best = (start, i - 1)
            start = None
    return best


def _fmt_band(lo: float, hi: float) -> str:
    return f"{lo:.0f}-{hi:.0f} km/h"


@dataclass(frozen=True)
class _Estimate:
    """One estimate taken conservatively (:func:`decide`), and the decision fields it gives."""

    amplitude_m: float  # A + k sigma
    frequencies_hz: list[float]  # f - k sigma_f, f, f + k sigma_f (those > 0)
    closure_amplitude_m: float  # at the lowest of them
    what: str  # the reason's description of the amplitude of now
    time_to_closure_conservative_s: float  # (from amplitude_for_closure_m)
    common: dict[str, float]
    amplitude_for_closure_m: float  # the closure's A + k sigma (>= amplitude_m)
    what_for_closure: str  # (and its description)


def _estimate(viv: VivInput, cfg: AdvisoryConfig) -> _Estimate:
    if not (viv.frequency_hz > 0 and math.isfinite(viv.frequency_hz)):
        raise ValueError(f"frequency_hz: must be > 0, got {viv.frequency_hz!r}")
    if not (viv.amplitude_m >= 0 and math.isfinite(viv.amplitude_m)):
        raise ValueError(f"amplitude_m: must be >= 0, got {viv.amplitude_m!r}")
    k = cfg.uncertainty_sigma
    amp = viv.amplitude_m + k * max(viv.amplitude_std_m, 0.0)
    df = k * max(viv.frequency_std_hz, 0.0)
    freqs = sorted({f for f in (viv.frequency_hz - df, viv.frequency_hz, viv.frequency_hz + df) if f > 0})
    f_used = viv.frequency_hz
    h_close = closure_amplitude_m(min(freqs), cfg.closure_coefficient_m_hz)
    note = f": {viv.note}" if viv.note else ""

    def describe(a: float) -> str:
        return (f"VIV {f_used:.3f} Hz, {a:.3f} m (conservative{note})" if viv.classified else
                f"deck motion {f_used:.3f} Hz, {a:.3f} m (conservative; not yet classified as "
                f"VIV{note})")

    what = describe(amp)
    amp_close = conservative_for_closure_m(viv.amplitude_for_closure_m,
                                           viv.amplitude_for_closure_std_m, amp, k)
    g, g_std = viv.growth_rate_m_s, viv.growth_rate_std_m_s
    t_close = time_to_amplitude_s(viv.amplitude_m, g, g_std, closure_amplitude_m(
        f_used, cfg.closure_coefficient_m_hz), cfg.growth_sigma)
    t_comfort = time_to_amplitude_s(viv.amplitude_m, g, g_std, viv.comfort_amplitude_m,
                                    cfg.growth_sigma)
    t_close_cons = time_to_amplitude_s(amp_close, g, g_std, h_close, cfg.growth_sigma)
    if viv.time_to_closure_s is not None:
        t_close = viv.time_to_closure_s
    if viv.time_to_comfort_limit_s is not None:
        t_comfort = viv.time_to_comfort_limit_s
    common = dict(frequency_hz=f_used, amplitude_m=amp, closure_amplitude_m=h_close,
                  time_to_closure_s=t_close, time_to_comfort_limit_s=t_comfort)
    return _Estimate(amp, freqs, h_close, what, t_close_cons, common, amp_close,
                     what if amp_close == amp else describe(amp_close))


def _closure(e: _Estimate, viv: VivInput, cfg: AdvisoryConfig) -> Decision | None:
    """The closure rule on the amplitude of now and the closure forecast (:func:`decide`), on
    the closure's own conservative amplitude (:func:`conservative_for_closure_m`: at least
    comfort's); a CLOSURE reports and names that amplitude."""
    amp, h_close, t_close_cons = (e.amplitude_for_closure_m, e.closure_amplitude_m,
                                  e.time_to_closure_conservative_s)
    if not (amp > h_close or amp >= cfg.forecast_min_fraction * h_close):
        return None  # (most calls: far from closing)
    closed = tuple(VehicleLimit(v, False, math.nan, math.nan) for v in cfg.vehicles)
    common = e.common if amp == e.amplitude_m else dict(e.common, amplitude_m=amp)
    if amp > h_close:
        return Decision(Level.CLOSURE, math.nan, math.nan,
                        f"{e.what_for_closure} exceeds the closure amplitude {h_close:.3f} m",
                        vehicle_limits=closed, **common)
    if (amp >= cfg.forecast_min_fraction * h_close
            and viv.growing_for_s >= cfg.forecast_persist_s
            and math.isfinite(t_close_cons) and t_close_cons < cfg.clearance_time_s):
        return Decision(Level.CLOSURE, math.nan, math.nan,
                        f"{e.what_for_closure}, growing {1e3 * viv.growth_rate_m_s:.1f} mm/s: the "
                        f"closure amplitude {h_close:.3f} m is forecast in {t_close_cons:.0f} s, "
                        f"within the {cfg.clearance_time_s:.0f} s the deck needs to clear",
                        vehicle_limits=closed, **common)
    return None


def closure_decision(viv: VivInput, cfg: AdvisoryConfig) -> Decision | None:
    """CLOSURE by the limit on the amplitude of now, or None: the conservative amplitude (A +
    k sigma_A) exceeds the closure amplitude at the lowest plausible frequency (f - k sigma_f),
    or, at least ``cfg.forecast_min_fraction`` of it and growing at a significant rate for
    ``cfg.forecast_persist_s``, it is forecast to reach it within ``cfg.clearance_time_s``.
    The comfort model is not consulted."""
    return _closure(_estimate(viv, cfg), viv, cfg)


@dataclass(frozen=True)
class _Band:
    """The speeds the comfort limits allow, from every vehicle's (OVTV, MSI) over the speeds."""

    level: Level
    run: tuple[int, int] | None
    limits: tuple[VehicleLimit, ...]
    rows: tuple[VehicleComfortRow, ...]


def _band(per_vehicle: dict[str, tuple[np.ndarray, np.ndarray]], speeds: np.ndarray,
          cfg: AdvisoryConfig, rows_wanted: bool = True) -> _Band:
    """The allowed band of every vehicle and of all together (the longest run of candidate
    speeds where OVTV and MSI are within their limits; the lower run on ties). Every vehicle's
    arrays as one (vehicles, speeds) comparison when each has one value per speed (the same
    comparisons as one vehicle at a time), else one at a time."""
    names = list(per_vehicle)
    n = speeds.size
    if any(np.shape(o) != (n,) or np.shape(m) != (n,) for o, m in per_vehicle.values()):
        return _band_each(per_vehicle, speeds, cfg, rows_wanted)
    ovtv = np.array([per_vehicle[v][0] for v in names], dtype=float).reshape(len(names), n)
    msi = np.array([per_vehicle[v][1] for v in names], dtype=float).reshape(len(names), n)
    finite = (np.isfinite(ovtv).all(axis=1) & np.isfinite(msi).all(axis=1)).tolist()
    if not all(finite):
        raise ValueError(f"comfort model returned a non-finite value for {names[finite.index(False)]}")
    ok = (ovtv <= cfg.ovtv_limit) & (msi <= cfg.msi_limit_percent)
    sp = speeds.tolist()
    limits: list[VehicleLimit] = []
    for vehicle, row in zip(names, ok.tolist()):
        run = _longest_run(row)
        limits.append(VehicleLimit(vehicle, False, math.nan, math.nan) if run is None else
                      VehicleLimit(vehicle, True, float(sp[run[0]]), float(sp[run[1]])))
    rows: list[VehicleComfortRow] = []
    if rows_wanted:
        for i, vehicle in enumerate(names):
            rows.extend(VehicleComfortRow(vehicle, s, o, m)
                        for s, o, m in zip(sp, ovtv[i].tolist(), msi[i].tolist()))
    return _band_of(_longest_run(ok.all(axis=0).tolist()), n, limits, rows)


def _band_each(per_vehicle: dict[str, tuple[np.ndarray, np.ndarray]], speeds: np.ndarray,
               cfg: AdvisoryConfig, rows_wanted: bool) -> _Band:
    """:func:`_band` one vehicle at a time (arrays that broadcast against the speeds)."""
    allowed_all = np.ones(speeds.size, dtype=bool)
    limits: list[VehicleLimit] = []
    rows: list[VehicleComfortRow] = []
    for vehicle, (ovtv, msi) in per_vehicle.items():
        if not (np.all(np.isfinite(ovtv)) and np.all(np.isfinite(msi))):
            raise ValueError(f"comfort model returned a non-finite value for {vehicle}")
        ok = (ovtv <= cfg.ovtv_limit) & (msi <= cfg.msi_limit_percent)
        allowed_all &= ok
        run = _longest_run(ok)
        if run is None:
            limits.append(VehicleLimit(vehicle, False, math.nan, math.nan))
        else:
            limits.append(VehicleLimit(vehicle, True, float(speeds[run[0]]), float(speeds[run[1]])))
        if rows_wanted:
            rows.extend(VehicleComfortRow(vehicle, s, o, m)
                        for s, o, m in zip(speeds.tolist(), ovtv.tolist(), msi.tolist()))
    return _band_of(_longest_run(allowed_all), speeds.size, limits, rows)


def _band_of(run: tuple[int, int] | None, n: int, limits: list[VehicleLimit],
             rows: list[VehicleComfortRow]) -> _Band:
    level = (Level.CLOSURE if run is None else
             Level.NORMAL if run == (0, n - 1) else Level.SPEED_LIMIT)
    return _Band(level, run, tuple(limits), tuple(rows))


def _violations(per_vehicle: dict[str, tuple[np.ndarray, np.ndarray]], speeds: np.ndarray, i: int,
                cfg: AdvisoryConfig) -> str:
    """What rules out candidate speed ``speeds[i]``: the worst vehicle per criterion."""
    parts = []
    o_v = max(per_vehicle, key=lambda v: per_vehicle[v][0][i])
    m_v = max(per_vehicle, key=lambda v: per_vehicle[v][1][i])
    if per_vehicle[m_v][1][i] > cfg.msi_limit_percent:
        parts.append(f"MSI {per_vehicle[m_v][1][i]:.2f} % > {cfg.msi_limit_percent:g} % "
                     f"for {m_v} at {speeds[i]:.0f} km/h")
    if per_vehicle[o_v][0][i] > cfg.ovtv_limit:
        parts.append(f"OVTV {per_vehicle[o_v][0][i]:.3f} m/s² > {cfg.ovtv_limit:g} "
                     f"for {o_v} at {speeds[i]:.0f} km/h")
    return ", ".join(parts)


def _band_decision(band: _Band, what: str, per_vehicle: dict[str, tuple[np.ndarray, np.ndarray]],
                   speeds: np.ndarray, cfg: AdvisoryConfig, common: dict[str, Any]) -> Decision:
    """The decision of a speed band, with a reason that says what rules out the speeds outside."""
    common = dict(common, vehicle_limits=band.limits, comfort=band.rows)
    run = band.run
    if run is None:
        ends = "; ".join(dict.fromkeys(x for x in (_violations(per_vehicle, speeds, 0, cfg),
                                                    _violations(per_vehicle, speeds, speeds.size - 1, cfg))
                                       if x))
        return Decision(Level.CLOSURE, math.nan, math.nan,
                        f"{what}: no speed in {_fmt_band(speeds[0], speeds[-1])} meets the comfort "
                        f"limits ({ends})", **common)
    lo, hi = float(speeds[run[0]]), float(speeds[run[1]])
    if band.level == Level.NORMAL:
        return Decision(Level.NORMAL, lo, hi, f"{what}: comfort limits met at all posted speeds",
                        **common)
    why = [_violations(per_vehicle, speeds, i, cfg) for i in (run[0] - 1, run[1] + 1)
           if 0 <= i < speeds.size]
    return Decision(Level.SPEED_LIMIT, lo, hi,
                    f"{what}: keep {_fmt_band(lo, hi)} ({'; '.join(w for w in why if w)})", **common)


_NO_ESTIMATE = dict(frequency_hz=math.nan, amplitude_m=0.0, closure_amplitude_m=math.nan,
                    time_to_closure_s=math.nan, time_to_comfort_limit_s=math.nan)


def decide(viv: VivInput | None, comfort: ComfortFn, cfg: AdvisoryConfig) -> Decision:
    """The advisory for one deck-motion estimate (``None``: no narrow-band motion to act on, the
    road alone is evaluated), the comfort model evaluated at its amplitude of now.

    Conservative in the estimate's uncertainty: amplitude + k·sigma_A and the worst of the
    frequencies f and f ± k·sigma_f (k = ``cfg.uncertainty_sigma``); closure amplitude at the
    lowest of those frequencies (the largest limit is not assumed). CLOSURE when that amplitude
    exceeds the closure amplitude (then no vehicle is allowed and the comfort model is not
    consulted), when no speed meets the comfort limits, or when the conservative amplitude, at
    least ``cfg.forecast_min_fraction`` of the closure amplitude and growing at a significant
    rate for ``cfg.forecast_persist_s``, is forecast to reach the closure amplitude within
    ``cfg.clearance_time_s`` (:func:`closure_decision`). ``time_to_closure_s`` /
    ``time_to_comfort_limit_s`` of the decision are the nominal forecasts (``viv``'s when it
    carries them, else from the nominal amplitude and growth rate; NaN: not approaching).
    The node judges comfort over a crossing and over every component at once
    (:func:`decide_crossing`); this is the one-component rule at the amplitude of now.
    """
    speeds = cfg.speeds_kmh()
    if viv is None:
        freqs, amp, what, common = [math.nan], 0.0, "no VIV", dict(_NO_ESTIMATE)
    else:
        e = _estimate(viv, cfg)
        closed = _closure(e, viv, cfg)
        if closed is not None:
            return closed
        freqs, amp, what, common = e.frequencies_hz, e.amplitude_m, e.what, e.common
    per_vehicle: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for vehicle in cfg.vehicles:
        ovtv = np.zeros(speeds.size)
        msi = np.zeros(speeds.size)
        for f in freqs:
            o, m = comfort(vehicle, speeds, f, amp)
            ovtv = np.maximum(ovtv, np.asarray(o, dtype=float))
            msi = np.maximum(msi, np.asarray(m, dtype=float))
        per_vehicle[vehicle] = (ovtv, msi)
    return _band_decision(_band(per_vehicle, speeds, cfg), what, per_vehicle, speeds, cfg, common)


@dataclass(frozen=True)
class CrossingMotion:
    """One narrow-band component as a vehicle entering now would feel it over its crossing
    (:mod:`~vivride_ros.exposure`), at each candidate speed: ``viv`` its amplitude of now (the
    closure rule, the forecast, the reason); ``mean_square_m2`` the squared antinode amplitude
    the comfort model gets, m^2, and ``mean_square_std_m2`` its 1-sigma. ``sustained``
    (classified as VIV, or ``grown``: its growth significant for ``sustained_growth_s``): its
    conservative amplitude of now squared, sigma 0 (as the one-component rule, :func:`decide`);
    else its equivalent mean square over that speed's crossing time, with its own sigma.
    ``key``: the component's."""

    viv: VivInput
    mean_square_m2: tuple[float, ...]
    mean_square_std_m2: tuple[float, ...]
    sustained: bool
    grown: bool = False
    key: int = 0
    #: could it break a limit on its own (the safety path's screen)? A NORMAL decision names
    #: its estimate only then (else "no component governs": NaN), a restriction always
    governs: bool = True

    def amplitude_m(self, k: float) -> np.ndarray:
        """The conservative amplitude per speed alone, ``sqrt(mean square + k sigma)``, m."""
        return np.sqrt(np.asarray(self.mean_square_m2) + k * np.asarray(self.mean_square_std_m2))


#: The reason names the components that make up this share of the deciding criterion's deck
#: part (largest first) ...
DRIVER_SHARE = 0.9
#: ... at most this many.
MAX_DRIVERS = 3


def _describe(m: CrossingMotion, e: _Estimate, i: int, cfg: AdvisoryConfig) -> str:
    """What the reason says of one component at candidate speed ``speeds[i]``."""
    v = m.viv
    f, now = v.frequency_hz, e.amplitude_m
    if v.classified:
        return f"VIV {f:.3f} Hz: {now:.3f} m now (conservative{': ' + v.note if v.note else ''})"
    note = f"; {v.note}" if v.note else ""
    if m.sustained:
        return (f"deck motion {f:.3f} Hz: {now:.3f} m now (conservative; growing "
                f"{1e3 * v.growth_rate_m_s:.1f} mm/s for {v.growing_for_s:.0f} s, not yet "
                f"classified as VIV{note})")
    crossing = cfg.crossing_times_s()[i]
    eq = float(m.amplitude_m(cfg.uncertainty_sigma)[i])
    return (f"deck motion {f:.3f} Hz: {now:.3f} m now, {eq:.3f} m equivalent over a "
            f"{crossing:.0f} s crossing (conservative; not classified as VIV{note})")


def _deciding_cell(band: _Band, joint: JointComfort, cfg: AdvisoryConfig) -> tuple[int, int, str]:
    """(vehicle index, speed index, criterion "ovtv" or "msi") that decided: the first speed
    ruled out beside the band (the worst criterion there), or, at NORMAL or CLOSURE, the nearest
    to a limit anywhere."""
    ratios = {"msi": joint.msi_percent / cfg.msi_limit_percent, "ovtv": joint.ovtv / cfg.ovtv_limit}
    if band.level == Level.SPEED_LIMIT and band.run is not None:
        i = band.run[0] - 1 if band.run[0] > 0 else band.run[1] + 1
        crit = max(ratios, key=lambda c: float(ratios[c][:, i].max()))
        return int(np.argmax(ratios[crit][:, i])), i, crit
    crit = max(ratios, key=lambda c: float(ratios[c].max()))
    v, i = np.unravel_index(int(np.argmax(ratios[crit])), ratios[crit].shape)
    return int(v), int(i), crit


def decide_crossing(motions: Sequence[CrossingMotion], parts: ComfortParts, cfg: AdvisoryConfig
                    ) -> tuple[Decision, JointComfort]:
    """The advisory for every narrow-band component at once (issue 21), and every vehicle's
    comfort over its crossing (arrays (vehicles, speeds) in ``cfg.vehicles`` order, for the
    ComfortEstimate; the decision's ``comfort`` rows are left empty).

    Closure is a limit on each component's amplitude of now (:func:`closure_decision`, the
    most restrictive over the components): nothing here delays it. Comfort is judged on the
    motion a vehicle entering now would feel over its crossing, of every component together as
    the model's physics says (:func:`~vivride_ros.comfort.joint.joint_comfort`: the weighted
    mean squares of the road and of every component add): each component at its mean square
    for each candidate speed, its unit part taken at the worst of f and f ± k sigma_f, and the
    sum conservative by k sigma of the sum (the components' errors independent; a sustained
    component's conservative amplitude carries its own). The allowed band and levels are
    :func:`decide`'s. The reason names the components that drove the decision — those making up
    ``DRIVER_SHARE`` of the deciding criterion's deck part at the deciding vehicle and speed
    (:func:`_deciding_cell`), at most ``MAX_DRIVERS`` — with their amplitude of now and, for
    those judged over the crossing, their equivalent amplitude; the decision's estimate fields
    are the largest driver's. At NORMAL the reason names one component, the largest of those
    that ``governs`` (could break a limit on its own) or else the largest, and the estimate
    fields are NaN when none governs. ``parts``: the comfort model's parts at
    ``cfg.speeds_kmh()`` for ``cfg.vehicles``.
    """
    from .comfort.joint import joint_comfort_all

    speeds = cfg.speeds_kmh()
    if (parts.speeds_kmh.shape != speeds.shape or not np.array_equal(parts.speeds_kmh, speeds)
            or tuple(parts.vehicles) != tuple(cfg.vehicles)):
        raise ValueError("comfort parts: not at the policy's candidate speeds and vehicles")
    estimates = [_estimate(m.viv, cfg) for m in motions]
    closure: Decision | None = None
    for m, e in zip(motions, estimates):
        d = _closure(e, m.viv, cfg)
        if d is not None:
            closure = d if closure is None else merge_restrictive(closure, d)
    u_o, u_m = parts.worst_tones([e.frequencies_hz for e in estimates])
    n = speeds.size
    ms = np.array([m.mean_square_m2 for m in motions], dtype=float).reshape(len(motions), n)
    sd = np.array([m.mean_square_std_m2 for m in motions], dtype=float).reshape(len(motions), n)
    joint = joint_comfort_all(parts.roads(), u_o, u_m, ms, sd, cfg.uncertainty_sigma)
    if not (np.all(np.isfinite(joint.ovtv)) and np.all(np.isfinite(joint.msi_percent))):
        raise ValueError("comfort model returned a non-finite value")
    if closure is not None:
        return closure, joint
    per_vehicle = {v: (joint.ovtv[i], joint.msi_percent[i]) for i, v in enumerate(cfg.vehicles)}
    band = _band(per_vehicle, speeds, cfg, rows_wanted=False)  # (the joint arrays are returned)
    if not motions:
        return _band_decision(band, "no VIV", per_vehicle, speeds, cfg, dict(_NO_ESTIMATE)), joint
    vi, i, crit = _deciding_cell(band, joint, cfg)
    share = (joint.tone_msdv2 if crit == "msi" else joint.tone_ovtv2)[:, vi, i]
    order = sorted(range(len(motions)), key=lambda n_: (-share[n_], -estimates[n_].amplitude_m))
    if band.level == Level.NORMAL:  # the largest that could break a limit names the estimate
        order = [n_ for n_ in order if motions[n_].governs] or order
    total = float(share.sum())
    drivers, acc = [], 0.0
    for n_ in order[:MAX_DRIVERS if band.level != Level.NORMAL else 1]:
        drivers.append(n_)
        acc += float(share[n_])
        if total <= 0 or acc >= DRIVER_SHARE * total:
            break
    what = " and ".join(_describe(motions[n_], estimates[n_], i, cfg) for n_ in drivers)
    if len(drivers) > 1:
        what += ", together"
    top = drivers[0]
    common = (estimates[top].common if band.level != Level.NORMAL or motions[top].governs
              else dict(_NO_ESTIMATE))
    return _band_decision(band, what, per_vehicle, speeds, cfg, common), joint


def more_restrictive(a: Decision, b: Decision) -> bool:
    """True when ``a`` restricts traffic at least as much as ``b``.

    Higher level is more restrictive; at SPEED_LIMIT a band contained in the other's is.
    """
    if a.level != b.level:
        return a.level > b.level
    if a.level == Level.SPEED_LIMIT:
        return a.min_speed_kmh >= b.min_speed_kmh and a.max_speed_kmh <= b.max_speed_kmh
    return True


def merge_restrictive(a: Decision, b: Decision) -> Decision:
    """The more restrictive of two decisions; two speed limits give their band intersection."""
    if a.level != b.level:
        return a if a.level > b.level else b
    if a.level != Level.SPEED_LIMIT:
        return a
    lo, hi = max(a.min_speed_kmh, b.min_speed_kmh), min(a.max_speed_kmh, b.max_speed_kmh)
    if lo > hi:
        return replace(a, level=Level.CLOSURE, min_speed_kmh=math.nan, max_speed_kmh=math.nan,
                       reason=f"{a.reason}; and {b.reason} (no common band)")
    base = a if (a.min_speed_kmh, a.max_speed_kmh) == (lo, hi) else b
    return replace(base, min_speed_kmh=lo, max_speed_kmh=hi)


def _key(d: Decision) -> tuple[int, float, float]:
    """What a traffic-control subscriber acts on: level and band (NaN-safe for comparison)."""
    lo = -1.0 if math.isnan(d.min_speed_kmh) else d.min_speed_kmh
    hi = -1.0 if math.isnan(d.max_speed_kmh) else d.max_speed_kmh
    return (int(d.level), lo, hi)


#: What :meth:`AdvisoryHold.held_reason` makes of a reason (the decided reason in group 1; no
#: decision's own reason contains "; now: ").
_HELD_REASON = re.compile(r"held \([^)]*\): (.*); now: .*", re.S)


@dataclass
class AdvisoryHold:
    """The advisory in force = the most restrictive decision still within the hold.

    A decision stays in force until the decisions after it have lasted ``hold_s``; so an
    escalation takes effect at once and a relaxation only after every decision for ``hold_s``
    was less restrictive (then the most restrictive of those holds). Stale input
    (``None``) keeps the advisory in force and restarts the hold: only fresh data can relax it.
    ``current`` is the advisory in force and ``since_s`` when its level took effect. While a
    decision is held above the newest one, ``current`` is that held decision with a reason that
    says so and what is measured now (:meth:`held_reason`); its other fields (amplitude,
    frequency, closure amplitude, vehicle limits) stay those of the decision that set the band.
    """

    hold_s: float
    current: Decision | None = None
    since_s: float = math.nan
    _recent: deque[tuple[float, Decision]] = field(default_factory=deque, repr=False)
    _resume: bool = True

    def step(self, decision: Decision | None, now_s: float) -> tuple[Decision | None, bool]:
        """Feed one decision (``None`` = no fresh data). Returns (advisory in force, changed).

        ``changed`` is True when the level or the speed band in force changed.
        """
        if decision is None:
            self._resume = True
            return self.current, False
        if self._resume:
            # First fresh decision (after start, restore or stale data): the advisory in force
            # counts as decided now, so it can only relax hold_s from here.
            self._recent.clear()
            if self.current is not None:  # (as decided, without a "held" text of its own)
                self._recent.append((now_s, replace(self.current,
                                                    reason=self.decided_reason(self.current.reason))))
            self._resume = False
        if len(self._recent) > 1 and _key(self._recent[-1][1]) == _key(decision):
            # The same level and band as the last entry: one entry (its first time, the newest
            # decision) gives the same advisory and keeps the hold O(changes), not O(steps).
            self._recent[-1] = (self._recent[-1][0], decision)
        else:
            self._recent.append((now_s, decision))
        # A decision stops counting once the decisions after it have lasted hold_s.
        while len(self._recent) > 1 and self._recent[1][0] <= now_s - self.hold_s:
            self._recent.popleft()
        candidate = self._recent[0][1]
        for _, d in list(self._recent)[1:]:
            candidate = merge_restrictive(candidate, d)
        # Within the same level and band, report the newest estimate (reason, amplitude);
        # above the newest decision, say that the advisory is held and what is measured now.
        if _key(candidate) == _key(decision):
            candidate = decision
        else:
            candidate = replace(candidate, reason=self.held_reason(candidate.reason, decision.reason))
        changed = self.current is None or _key(candidate) != _key(self.current)
        if self.current is None or candidate.level != self.current.level:
            self.since_s = now_s
        self.current = candidate
        return self.current, changed

    def held_reason(self, held: str, now: str) -> str:
        """The reason of an advisory held above the newest decision: ``held``, the reason of
        the decision that set it, and ``now``, that of the newest decision, e.g. ``held (300 s
        hold): VIV 0.328 Hz, 0.116 m (conservative): keep 55-80 km/h (...); now: VIV 0.328 Hz,
        0.017 m (conservative): comfort limits met at all posted speeds``."""
        return f"held ({self.hold_s:g} s hold): {held}; now: {now}"

    @staticmethod
    def decided_reason(reason: str) -> str:
        """``reason`` without the text :meth:`held_reason` adds (e.g. of an advisory restored
        from the state file), so that a hold never quotes a hold."""
        m = _HELD_REASON.match(reason)
        return m.group(1) if m else reason

    def memory(self) -> tuple[bool, tuple[tuple[float, Decision], ...]]:
        """What the next :meth:`step` depends on besides ``current``: whether the next fresh
        decision restarts the hold, and the decisions still within it (time, decision), oldest
        first (read only; the catalogue compares it between two runs)."""
        return self._resume, tuple(self._recent)

    def to_json(self) -> dict[str, Any]:
        """The state to persist (advisory in force and since when)."""
        return {"current": None if self.current is None else self.current.to_json(),
                "since_s": self.since_s}

    @classmethod
    def from_json(cls, d: dict[str, Any], hold_s: float) -> AdvisoryHold:
        """Restore a persisted state; raises ValueError on a malformed one."""
        cur = d.get("current")
        return cls(hold_s=hold_s, current=None if cur is None else Decision.from_json(cur),
                   since_s=float(d.get("since_s", math.nan)))

