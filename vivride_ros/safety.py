"""The safety path between estimation and the advisory policy (pure, no ROS).

Every narrow-band component the estimator follows, VIV or not, is judged by its amplitude of
now (:mod:`~vivride_ros.estimation.nowcast`): its conservative amplitude ``A + k sigma`` against
the smallest limit it could break (the closure amplitude at ``f - k sigma_f``, the comfort
model's restriction amplitude at ``f`` and ``f +- k sigma_f``), and its forecast (time to the
closure and comfort amplitudes at the growth rate, when that rate is significant).
Classification only names what was seen (``classified``); it never decides whether a component
is evaluated.

* :class:`ComfortLimits` — the comfort model's restriction amplitude against frequency
  (:func:`~vivride_ros.advisory.comfort_limit_amplitude_m`, bisection), computed lazily on a
  grid and interpolated: used to screen components and for the published forecast, never for
  the decision itself (that is always :func:`~vivride_ros.advisory.decide`).
* :func:`assess` — one component's :class:`ComponentStatus`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .advisory import (
    AdvisoryConfig,
    ComfortFn,
    VivInput,
    closure_amplitude_m,
    comfort_limit_amplitude_m,
    conservative_for_closure_m,
    time_to_amplitude_s,
)
from .estimation.nowcast import ComponentNow
from .estimation.onset import young_tone_amplitude_std_m
from .estimation.spectrum import median

#: A component is evaluated by the policy when its conservative amplitude reaches this fraction
#: of its smallest limit (the screen only saves comfort-model calls far below every limit; the
#: comfort limit is bisected to 1 % on a 0.01 Hz grid and interpolated: good to ~3 %).
EVALUATE_FRACTION = 0.8
#: Between full updates, the safety step re-estimates a component when its conservative
#: amplitude, extrapolated over two update periods at its growth rate, reaches this fraction.
WATCH_FRACTION = 0.6
#: The nominal forecast's line starts after the newest amplitude of now whose own growth rate
#: differs from the line's slope by more than this many of their combined 1-sigma
#: (:meth:`GrowthHistory.forecast`).
LINEAR_SIGMA = 3.0


class ComfortLimits:
    """Comfort-model restriction amplitude (m) against frequency, interpolated on a grid.

    Each grid point is one :func:`~vivride_ros.advisory.comfort_limit_amplitude_m` bisection,
    computed the first time a frequency near it is asked for (bounded: one value per grid
    point of the band). NaN where nothing below the closure amplitude restricts.
    """

    def __init__(self, comfort: ComfortFn, cfg: AdvisoryConfig, grid_hz: float = 0.01) -> None:
        self.comfort = comfort
        self.cfg = cfg
        self.grid_hz = grid_hz
        self._values: dict[int, float] = {}

    def _at(self, k: int) -> float:
        if k not in self._values:
            f = max(k * self.grid_hz, 1e-3)
            self._values[k] = comfort_limit_amplitude_m(f, self.comfort, self.cfg, rel_tol=0.01)
        return self._values[k]

    def __call__(self, frequency_hz: float) -> float:
        if not (math.isfinite(frequency_hz) and frequency_hz > 0):
            return math.nan
        x = frequency_hz / self.grid_hz
        k = int(math.floor(x))
        a, b = self._at(k), self._at(k + 1)
        if not (math.isfinite(a) and math.isfinite(b)):
            return a if math.isfinite(a) and x - k < 0.5 else (b if math.isfinite(b) else math.nan)
        return a + (b - a) * (x - k)


@dataclass(frozen=True)
class ComponentStatus:
    """A component's amplitude of now, its limits and forecasts (the VivMode fields of issue 9).

    ``closure_amplitude_m`` (0.04/f) and ``comfort_amplitude_m`` are at the nominal frequency;
    ``limit_m`` is the smallest of them over the frequencies the policy considers (conservative);
    ``conservative_m`` = amplitude + k sigma; ``time_to_closure_s`` and
    ``time_to_comfort_limit_s`` are the nominal forecasts (NaN: not approaching; 0: already
    above) along :meth:`GrowthHistory.forecast`; ``time_to_closure_conservative_s`` starts from
    the conservative amplitude at the growth rate the policy uses (``now.growth_rate_m_s``,
    :meth:`GrowthHistory.rate`), and ``time_to_comfort_limit_window_s`` is the comfort forecast at
    that rate from its window's trend line (the screen :meth:`evaluate` takes the sooner of the
    two comfort forecasts).
    """

    now: ComponentNow
    classified: bool
    closure_amplitude_m: float
    comfort_amplitude_m: float
    limit_m: float
    conservative_m: float
    time_to_closure_s: float
    time_to_comfort_limit_s: float
    time_to_closure_conservative_s: float
    growing_for_s: float = 0.0
    time_to_comfort_limit_window_s: float = math.nan
    #: the conservative amplitude the closure rule reads, m: the larger of ``conservative_m``
    #: and A + k sigma of ``now.amplitude_for_closure_m`` (a young lock-in's; NaN: none)
    conservative_for_closure_m: float = math.nan
    #: the closure amplitude at the lowest plausible frequency (f - k sigma_f), m
    closure_limit_m: float = math.nan

    @property
    def key(self) -> int:
        return self.now.key

    @property
    def criticality(self) -> float:
        """Conservative amplitude over the smallest limit (>= 1: a limit is broken); the
        closure's own conservative amplitude over the closure amplitude where it is larger."""
        crit = self.conservative_m / self.limit_m if self.limit_m > 0 else math.inf
        if self.conservative_for_closure_m > self.conservative_m and self.closure_limit_m > 0:
            crit = max(crit, self.conservative_for_closure_m / self.closure_limit_m)
        return crit

    def evaluate(self, cfg: AdvisoryConfig) -> bool:
        """Could this component break a limit now, or within the forecast horizon?"""
        return (self.classified or self.criticality >= EVALUATE_FRACTION
                or (self.conservative_m >= cfg.forecast_min_fraction * self.limit_m
                    and self.time_to_closure_conservative_s < 2.0 * cfg.clearance_time_s)
                or self.time_to_comfort_limit_s < 2.0 * cfg.clearance_time_s
                or self.time_to_comfort_limit_window_s < 2.0 * cfg.clearance_time_s)

    def watch(self, horizon_s: float) -> bool:
        """Worth re-estimating at the safety steps before the next full update?"""
        g = self.now.growth_rate_m_s
        up = max(g, 0.0) * horizon_s if math.isfinite(g) else 0.0
        return (self.conservative_m + up >= WATCH_FRACTION * self.limit_m
                or self.conservative_for_closure_m + up >= WATCH_FRACTION * self.closure_limit_m)

    def viv_input(self) -> VivInput:
        n = self.now
        return VivInput(n.frequency_hz, n.amplitude_m, n.frequency_std_hz, n.amplitude_std_m,
                        n.growth_rate_m_s, n.growth_rate_std_m_s, self.classified,
                        self.comfort_amplitude_m, self.growing_for_s, note=close_modes_note(n),
                        time_to_closure_s=self.time_to_closure_s,
                        time_to_comfort_limit_s=self.time_to_comfort_limit_s,
                        amplitude_for_closure_m=n.amplitude_for_closure_m,
                        amplitude_for_closure_std_m=n.amplitude_for_closure_std_m)


def close_modes_note(now: ComponentNow) -> str:
    """The reason's note on another bridge mode close to this one over the amplitude of now's
    support (:class:`~vivride_ros.estimation.nowcast.CloseModes`): e.g. ``fitted jointly with
    0.381 Hz over 15 s`` or ``0.381 Hz not resolved over 15 s``; empty when there is none."""
    parts = []
    if now.joint_hz:
        parts.append("fitted jointly with " + ", ".join(f"{f:.3f} Hz" for f in now.joint_hz)
                     + f" over {now.support_s:.0f} s")
    if now.unresolved_hz:
        parts.append(", ".join(f"{f:.3f} Hz" for f in now.unresolved_hz)
                     + f" not resolved over {now.support_s:.0f} s")
    return "; ".join(parts)


class GrowthHistory:
    """Each component's growth rate from its amplitudes of now over the last ``window_s``.

    The fit's own trend has the support's short baseline (~20 s), too noisy to extrapolate over
    a clearance time of minutes. The least-squares slope of the amplitudes of now over a minute
    is exact for a linear growth, and its standard error (from the residuals, inflated for the
    overlap of successive supports) grows when the envelope does not follow a line (buffeting).
    That slope (:meth:`rate`) is the one the policy's conservative forecast and escalation use.

    The nominal forecasts (:meth:`forecast`) take the line only over the newest part of the
    window in which the envelope follows one: each amplitude of now is a local-linear fit over
    its support, so where the envelope bends inside the supports (the start of a growth: a flat
    envelope, then a ramp) the older amplitudes lag, and a line through them is steeper than the
    growth (on a 2 min ramp from rest, 2.8 mm/s against 2.08 mm/s, the time to closure 27 %
    early). Under a linear envelope every point's own rate (its fit's trend, unbiased there)
    equals the line's slope; a point whose own rate differs from it by more than
    ``linear_sigma`` of their combined 1-sigma is evidence of a bend, and the window starts
    after it. Shorter than ``min_span_s``: the newest fit's own trend and amplitude.
    """

    def __init__(self, window_s: float = 50.0, min_span_s: float = 15.0,
                 linear_sigma: float | None = None) -> None:
        self.window_s = window_s
        self.min_span_s = min_span_s
        self.linear_sigma = LINEAR_SIGMA if linear_sigma is None else linear_sigma
        #: per key: (time s, amplitude m, its 1-sigma m, own rate m/s, its 1-sigma m/s)
        self._samples: dict[int, list[tuple[float, float, float, float, float]]] = {}

    def add(self, now: ComponentNow) -> None:
        """Record one amplitude of now (call once per full update)."""
        pts = self._samples.setdefault(now.key, [])
        if pts and now.time_s <= pts[-1][0]:
            return
        pts.append((now.time_s, now.amplitude_m, now.amplitude_std_m, now.growth_rate_m_s,
                    now.growth_rate_std_m_s))
        while pts and pts[0][0] < now.time_s - self.window_s:
            pts.pop(0)

    def forget(self, live: set[int]) -> None:
        self._samples = {k: v for k, v in self._samples.items() if k in live}

    def _spans(self, pts: list) -> bool:
        return len(pts) >= 4 and pts[-1][0] - pts[0][0] >= self.min_span_s

    @staticmethod
    def _line(pts: list, now: ComponentNow) -> tuple[float, float, float, float]:
        """Least-squares line through ``pts``: (slope, its 1-sigma, m/s; its value at
        ``now.time_s``, m; the slope's 1-sigma from the amplitudes' own noise alone, m/s)."""
        t = np.array([p[0] for p in pts])
        a = np.array([p[1] for p in pts])
        sd = np.array([p[2] for p in pts])
        sxx, slope, s_res, t_mean, a_mean = _least_squares(t, a)
        s_noise = float(np.mean(sd))
        s_res = max(s_res, s_noise)  # never below the amplitude's own noise
        inflate = math.sqrt(max(1.0, now.support_s / max(median(np.diff(t)), 1e-9))
                            / sxx)  # the overlap of successive supports
        line_now = float(a_mean + slope * (now.time_s - t_mean))
        return slope, s_res * inflate, line_now, s_noise * inflate

    def _whole(self, pts: list, now: ComponentNow) -> tuple[float, float, float, float] | None:
        """:meth:`_line` over the whole window, None when it spans too little."""
        return self._line(pts, now) if self._spans(pts) else None

    def rate(self, now: ComponentNow) -> tuple[float, float, float]:
        """(growth rate, its 1-sigma, m/s; the trend line's amplitude at ``now.time_s``, m):
        the slope over the window when it spans at least ``min_span_s``, else the fit's own
        trend and amplitude."""
        return self.rate_and_forecast(now, with_forecast=False)[0]

    def forecast(self, now: ComponentNow) -> tuple[float, float, float]:
        """(growth rate, its 1-sigma, m/s; amplitude at ``now.time_s``, m) for the nominal
        forecasts: the line over the newest part of the window whose every point's own rate
        agrees with its slope (within ``linear_sigma``), spanning at least ``min_span_s``;
        else the fit's own trend and amplitude."""
        pts = self._samples.get(now.key, [])
        return self._forecast(pts, now, self._whole(pts, now))

    def rate_and_forecast(self, now: ComponentNow, with_forecast: bool = True
                          ) -> tuple[tuple[float, float, float], tuple[float, float, float] | None]:
        """:meth:`rate` and :meth:`forecast` (None unless ``with_forecast``) from one line
        through the whole window."""
        pts = self._samples.get(now.key, [])
        whole = self._whole(pts, now)
        own = (now.growth_rate_m_s, now.growth_rate_std_m_s, now.amplitude_m)
        rate = own if whole is None else whole[:3]
        return rate, (self._forecast(pts, now, whole) if with_forecast else None)

    def _forecast(self, pts: list, now: ComponentNow,
                  whole: tuple[float, float, float, float] | None) -> tuple[float, float, float]:
        """:meth:`forecast` of the window ``pts``, whose whole line is ``whole``."""
        k = self.linear_sigma
        for i in range(len(pts)):
            part = pts[i:]
            if not self._spans(part):
                break
            slope, sd, line_now, sd_noise = whole if i == 0 and whole is not None else \
                self._line(part, now)
            if math.isinf(k):
                return slope, sd, line_now
            own = [(p[0], p[3], p[4] if math.isfinite(p[4]) else 0.0) for p in part
                   if math.isfinite(p[3])]  # (a point without an own rate is no evidence)
            scatter = _scatter_about_trend([o[0] for o in own], [o[1] for o in own])
            # The line's noise and each rate's: its own 1-sigma and the rates' scatter about a
            # smooth (linear) change, e.g. the mode's own buffeting; not the amplitudes'
            # residuals, which a bend itself widens.
            if all(abs(r - slope) <= k * math.sqrt(sd_noise**2 + r_sd**2 + scatter**2)
                   for _, r, r_sd in own):
                return slope, sd, line_now
        return now.growth_rate_m_s, now.growth_rate_std_m_s, now.amplitude_m


def _least_squares(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float, Any, Any]:
    """The least-squares line of ``y`` in ``t``: (sum of squared centred ``t``, slope, the
    root-mean-square residual with ``n - 2`` degrees of freedom, the means of ``t`` and ``y``);
    slope 0 when ``t`` is constant."""
    t_mean, y_mean = t.mean(), y.mean()
    tc = t - t_mean
    sxx = float(np.dot(tc, tc))
    yc = y - y_mean
    slope = float(np.dot(tc, yc) / sxx) if sxx > 0 else 0.0
    r = yc - slope * tc
    return sxx, slope, math.sqrt(float(np.dot(r, r)) / max(len(y) - 2, 1)), t_mean, y_mean


def _scatter_about_trend(t: list[float], y: list[float]) -> float:
    """Root-mean-square residual of ``y`` about its least-squares line in ``t`` (``n - 2``
    degrees of freedom; 0 for fewer than three points)."""
    if len(y) < 3:
        return 0.0
    return _least_squares(np.asarray(t), np.asarray(y))[2]  # (the residual's rms)


def growing(now: ComponentNow, growth_sigma: float) -> bool:
    """Is the growth rate significant (> ``growth_sigma`` of its 1-sigma, positive)?"""
    g = now.growth_rate_m_s
    return math.isfinite(g) and g > 0 and g > growth_sigma * max(now.growth_rate_std_m_s, 0.0)


def assess(now: ComponentNow, classified: bool, limits: ComfortLimits,
           growing_for_s: float = 0.0, trend_amplitude_m: float | None = None,
           forecast: tuple[float, float, float] | None = None) -> ComponentStatus:
    """The :class:`ComponentStatus` of one component's amplitude of now (``growing_for_s``: how
    long its growth has been significant without a break; ``trend_amplitude_m``: the window's
    trend line's amplitude now, m, at ``now.growth_rate_m_s``; ``forecast``: the nominal
    forecasts' (rate, its 1-sigma, m/s; amplitude now, m), :meth:`GrowthHistory.forecast`;
    without it, the window's rate and trend amplitude). The status's ``now`` carries the
    closure's amplitude 1-sigma with a young tone's frequency term
    (:func:`~vivride_ros.estimation.onset.young_tone_amplitude_std_m` at ``now``'s growth rate,
    the growth history's): the closure reads A + k sigma of it where that is the larger."""
    cfg = limits.cfg
    k = cfg.uncertainty_sigma
    f, df = now.frequency_hz, k * max(now.frequency_std_hz, 0.0)
    f_low = max(f - df, 1e-3)
    cons = now.amplitude_m + k * max(now.amplitude_std_m, 0.0)
    if math.isfinite(now.amplitude_for_closure_m):  # a young tone's frequency 1-sigma in it
        now = replace(now, amplitude_for_closure_std_m=young_tone_amplitude_std_m(
            now.amplitude_for_closure_m, now.amplitude_for_closure_std_m, now.frequency_hz,
            now.frequency_std_hz, now.growth_rate_m_s, now.growth_rate_std_m_s,
            now.onset_age_s, cfg.growth_sigma))
    cons_close = conservative_for_closure_m(now.amplitude_for_closure_m,
                                            now.amplitude_for_closure_std_m, cons, k)
    h_close = closure_amplitude_m(f, cfg.closure_coefficient_m_hz)
    h_close_low = closure_amplitude_m(f_low, cfg.closure_coefficient_m_hz)
    comfort = limits(f)
    comfort_low = min((c for c in (limits(f_low), comfort, limits(f + df)) if math.isfinite(c)),
                      default=math.nan)
    limit = min(h_close_low, comfort_low) if math.isfinite(comfort_low) else h_close_low
    g, g_std = now.growth_rate_m_s, now.growth_rate_std_m_s
    a_trend = now.amplitude_m if trend_amplitude_m is None else trend_amplitude_m
    fg, fg_std, fa = (g, g_std, a_trend) if forecast is None else forecast
    return ComponentStatus(
        now, classified, h_close, comfort, limit, cons,
        time_to_amplitude_s(fa, fg, fg_std, h_close, cfg.growth_sigma),
        time_to_amplitude_s(fa, fg, fg_std, comfort, cfg.growth_sigma),
        time_to_amplitude_s(cons_close, g, g_std, h_close_low, cfg.growth_sigma),
        growing_for_s,
        time_to_amplitude_s(a_trend, g, g_std, comfort, cfg.growth_sigma),
        cons_close, h_close_low,
    )
