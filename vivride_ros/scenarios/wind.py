"""Synthetic anemometer records with their truth (behind ``vivride synth``'s wind scenarios).

Pure numpy, no ROS. The mean wind follows breakpoints of its speed ``U(t)`` (m/s) and its
direction ``theta(t)`` (from, clockwise from north, deg; unwrapped: 350 -> 370 turns through
north), each a :class:`~vivride_ros.scenarios.synth.PiecewiseCurve` (linear between the
breakpoints unless ``kind`` says "smoothstep"). Turbulence
is Gaussian, per anemometer independent: along-wind ``u'``, cross-wind ``v'`` and vertical
``w'`` first-order (exponentially correlated) processes of integral time ``integral_time_s``
(the AR(1) recursion ``x_k = a x_{k-1} + sqrt(1 - a^2) e_k``, ``a = exp(-dt / T)``, started in
its stationary state) with standard deviations ``I_u U``, ``lateral_ratio I_u U`` and
``vertical_ratio I_u U``. With ``integral_time_s`` 0 the turbulence is white (the closed-form
tests). The velocity (where the air blows to) in east/north/up is::

    (E, N) = (U + u') (sin b, cos b) + v' (cos b, -sin b),   b = theta + 180 deg
    up     = U tan(attack) + w'

and each anemometer reports it in its own frame (the inverse of
:func:`vivride_ros.wind.stats.earth_components`): ``vx = E sin(az) + N cos(az)``,
``vy = -E cos(az) + N sin(az)``, ``vz = up``.

**Lock-in.** A mode of frequency ``f`` locks in around ``U_c = f D / St`` (``D`` the deck
depth, ``St`` the Strouhal number); :func:`lockin_amplitude_breakpoints` gives the VIV
envelope of a wind that sweeps through a band ``[U_lo, U_hi]``: growing over ``grow_s`` from
the time the mean speed enters the band, held, decaying over ``decay_s`` from the time it
leaves (the amplitude appears and disappears with the wind).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .synth import PiecewiseCurve

VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"


@dataclass(frozen=True)
class AnemometerSpec:
    """One synthetic anemometer (the sensors file's keys); ``topic`` default
    ``/deck/<id>/wind``."""

    id: str
    x_m: float
    azimuth_deg: float = 0.0
    height_m: float = 10.0
    message_type: str = VECTOR3_STAMPED
    topic: str | None = None

    @property
    def topic_name(self) -> str:
        return self.topic or f"/deck/{self.id}/wind"


@dataclass(frozen=True)
class WindSpec:
    """The mean wind, its turbulence and the anemometers (see the module docstring)."""

    anemometers: Sequence[AnemometerSpec]
    speed_breakpoints: Sequence[tuple[float, float]] = ((0.0, 8.0),)
    direction_breakpoints: Sequence[tuple[float, float]] = ((0.0, 278.0),)
    turbulence_intensity: float = 0.06
    attack_deg: float = 0.0
    integral_time_s: float = 10.0
    lateral_ratio: float = 0.8
    vertical_ratio: float = 0.5
    fs_hz: float = 20.0
    #: what the truth sidecar says about the lock-in behind the scenario (free form)
    lockin: dict[str, Any] = field(default_factory=dict)
    #: interpolation of the mean speed and direction between their breakpoints
    kind: str = "linear"


@dataclass
class WindSeries:
    """Anemometer samples: stamps ``t_s`` (n,) from 0, and per anemometer id the velocity (n,
    3) in its own frame, m/s."""

    spec: WindSpec
    t_s: np.ndarray
    velocity_mps: dict[str, np.ndarray]

    def truth(self, step_s: float = 10.0) -> dict[str, Any]:
        """The sidecar's ``wind`` entry: the specification and the mean wind every ``step_s``."""
        sp = self.spec
        grid = np.arange(0.0, float(self.t_s[-1]) + 1e-9, step_s) if self.t_s.size else np.zeros(0)
        u = mean_speed_mps(sp, grid)
        d = mean_direction_deg(sp, grid)
        return {
            "units": {"speed": "m/s", "direction": "deg, from, clockwise from north"},
            "fs_hz": float(sp.fs_hz),
            "anemometers": [{"id": a.id, "topic": a.topic_name, "type": a.message_type,
                             "x_m": float(a.x_m), "height_m": float(a.height_m),
                             "azimuth_deg": float(a.azimuth_deg)} for a in sp.anemometers],
            "turbulence_intensity": float(sp.turbulence_intensity),
            "attack_deg": float(sp.attack_deg),
            "integral_time_s": float(sp.integral_time_s),
            "lateral_ratio": float(sp.lateral_ratio),
            "vertical_ratio": float(sp.vertical_ratio),
            "speed_breakpoints": [[float(a), float(b)] for a, b in sp.speed_breakpoints],
            "direction_breakpoints": [[float(a), float(b)] for a, b in sp.direction_breakpoints],
            "timeline_step_s": float(step_s),
            "timeline": [{"t_s": float(t), "speed_mps": float(a), "direction_deg": float(b % 360.0)}
                         for t, a, b in zip(grid, u, d)],
            "lockin": dict(sp.lockin),
        }


def mean_speed_mps(spec: WindSpec, t_s: np.ndarray) -> np.ndarray:
    """The mean wind speed U(t), m/s."""
    return PiecewiseCurve.from_breakpoints(spec.speed_breakpoints, spec.kind,
                                           "wind speed").value(np.asarray(t_s, dtype=float))


def mean_direction_deg(spec: WindSpec, t_s: np.ndarray) -> np.ndarray:
    """The mean wind direction theta(t) (from, clockwise from north; unwrapped), deg."""
    return PiecewiseCurve.from_breakpoints(spec.direction_breakpoints, spec.kind,
                                           "wind direction").value(np.asarray(t_s, float))


def _ar1(rng: np.random.Generator, n: int, dt_s: float, integral_time_s: float) -> np.ndarray:
    """A unit-variance stationary AR(1) sequence of correlation time ``integral_time_s``."""
    e = rng.standard_normal(n)
    if integral_time_s <= 0 or n == 0:
        return e
    from scipy.signal import lfilter

    a = math.exp(-dt_s / integral_time_s)
    b = math.sqrt(1.0 - a * a)
    x, _ = lfilter([b], [1.0, -a], e[1:], zi=[a * e[0]])
    return np.concatenate([[e[0]], x])


def synthesize_wind(spec: WindSpec, duration_s: float, rng: np.random.Generator) -> WindSeries:
    """The anemometers' samples over ``duration_s`` (see the module docstring)."""
    if not spec.anemometers:
        raise ValueError("wind.anemometers: need at least one anemometer")
    if not 0.1 <= spec.fs_hz <= 50.0:
        raise ValueError(f"wind.fs_hz: must be in [0.1, 50], got {spec.fs_hz!r}")
    if not 0.0 <= spec.turbulence_intensity <= 1.0:
        raise ValueError("wind.turbulence_intensity: must be in [0, 1]")
    ids = [a.id for a in spec.anemometers]
    if len(set(ids)) != len(ids):
        raise ValueError(f"wind.anemometers: ids must be unique, got {ids}")
    n = int(round(duration_s * spec.fs_hz))
    t = np.arange(n) / spec.fs_hz
    u_mean = mean_speed_mps(spec, t)
    if np.any(u_mean < 0):
        raise ValueError("wind.speed_breakpoints: speeds must be >= 0")
    b = np.radians(mean_direction_deg(spec, t) + 180.0)
    sigma = spec.turbulence_intensity * u_mean
    out: dict[str, np.ndarray] = {}
    for a in spec.anemometers:
        du = sigma * _ar1(rng, n, 1.0 / spec.fs_hz, spec.integral_time_s)
        dv = spec.lateral_ratio * sigma * _ar1(rng, n, 1.0 / spec.fs_hz, spec.integral_time_s)
        dw = spec.vertical_ratio * sigma * _ar1(rng, n, 1.0 / spec.fs_hz, spec.integral_time_s)
        east = (u_mean + du) * np.sin(b) + dv * np.cos(b)
        north = (u_mean + du) * np.cos(b) - dv * np.sin(b)
        up = u_mean * math.tan(math.radians(spec.attack_deg)) + dw
        az = math.radians(a.azimuth_deg)
        vx = east * math.sin(az) + north * math.cos(az)
        vy = -east * math.cos(az) + north * math.sin(az)
        out[a.id] = np.column_stack([vx, vy, up])
    return WindSeries(spec, t, out)


def lockin_speed_mps(frequency_hz: float, deck_depth_m: float, strouhal: float) -> float:
    """The lock-in wind speed ``U_c = f D / St``, m/s (vortex shedding at the mode's frequency)."""
    return frequency_hz * deck_depth_m / strouhal


def band_crossings(spec: WindSpec, band_mps: tuple[float, float], duration_s: float,
                   step_s: float = 0.5) -> list[tuple[float, float]]:
    """The (enter, leave) times, s, of the mean speed's stretches inside ``band_mps``."""
    t = np.arange(0.0, duration_s + step_s / 2, step_s)
    u = mean_speed_mps(spec, t)
    inside = (u >= band_mps[0]) & (u <= band_mps[1])
    out: list[tuple[float, float]] = []
    k = 0
    while k < t.size:
        if inside[k]:
            j = k
            while j + 1 < t.size and inside[j + 1]:
                j += 1
            out.append((float(t[k]), float(t[j])))
            k = j + 1
        else:
            k += 1
    return out


def lockin_amplitude_breakpoints(crossings: Sequence[tuple[float, float]], peak_amplitude_m: float,
                                 grow_s: float = 120.0, decay_s: float = 120.0
                                 ) -> list[tuple[float, float]]:
    """A VIV envelope ``[(t_s, amplitude_m)]`` that grows from each band entry over ``grow_s``
    (or until the wind leaves), holds, and decays from each band exit over ``decay_s``."""
    pts: list[tuple[float, float]] = [(0.0, 0.0)]
    for enter, leave in crossings:
        top = peak_amplitude_m * min(1.0, (leave - enter) / grow_s) if grow_s > 0 else peak_amplitude_m
        t_top = min(enter + grow_s, leave)
        if enter <= pts[-1][0]:
            enter = pts[-1][0] + 1e-3
        pts.append((enter, 0.0))
        if t_top > enter:
            pts.append((t_top, top))
        if leave > pts[-1][0]:
            pts.append((leave, top))
        pts.append((max(leave, pts[-1][0]) + decay_s, 0.0))
    return pts
