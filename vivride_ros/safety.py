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
from dataclasses import dataclass

import numpy as np

from .advisory import AdvisoryConfig, ComfortFn, VivInput, closure_amplitude_m, comfort_limit_amplitude_m, time_to_amplitude_s
from .estimation.nowcast import ComponentNow

#: A component is evaluated by the policy when its conservative amplitude reaches this fraction
#: of its smallest limit (the screen only saves comfort-model calls far below every limit; the
#: comfort limit is bisected to 1 % on a 0.01 Hz grid and interpolated: good to ~3 %).
EVALUATE_FRACTION = 0.8
#: Between full updates, the safety step re-estimates a component when its conservative
#: amplitude, extrapolated over two update periods at its growth rate, reaches this fraction.
WATCH_FRACTION = 0.6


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
    ``conservative_m`` = amplitude + k sigma; the times are the nominal forecasts (NaN: not
    approaching; 0: already above).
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

    @property
    def key(self) -> int:
        return self.now.key

    @property
    def criticality(self) -> float:
        """Conservative amplitude over the smallest limit (>= 1: a limit is broken)."""
        return self.conservative_m / self.limit_m if self.limit_m > 0 else math.inf

    def evaluate(self, cfg: AdvisoryConfig) -> bool:
        """Could this component break a limit now, or within the forecast horizon?"""
        return (self.classified or self.criticality >= EVALUATE_FRACTION
                or (self.conservative_m >= cfg.forecast_min_fraction * self.limit_m
                    and self.time_to_closure_conservative_s < 2.0 * cfg.clearance_time_s)
                or self.time_to_comfort_limit_s < 2.0 * cfg.clearance_time_s)

    def watch(self, horizon_s: float) -> bool:
        """Worth re-estimating at the safety steps before the next full update?"""
        g = self.now.growth_rate_m_s
        ahead = self.conservative_m + (max(g, 0.0) * horizon_s if math.isfinite(g) else 0.0)
        return ahead >= WATCH_FRACTION * self.limit_m

    def viv_input(self) -> VivInput:
        n = self.now
        return VivInput(n.frequency_hz, n.amplitude_m, n.frequency_std_hz, n.amplitude_std_m,
                        n.growth_rate_m_s, n.growth_rate_std_m_s, self.classified,
                        self.comfort_amplitude_m, self.growing_for_s)


class GrowthHistory:
    """Each component's growth rate from its amplitudes of now over the last ``window_s``.

    The fit's own trend has the support's short baseline (~20 s), too noisy to extrapolate over
    a clearance time of minutes. The least-squares slope of the amplitudes of now over a minute
    is exact for a linear growth, and its standard error (from the residuals, inflated for the
    overlap of successive supports) grows when the envelope does not follow a line (buffeting).
    """

    def __init__(self, window_s: float = 50.0, min_span_s: float = 15.0) -> None:
        self.window_s = window_s
        self.min_span_s = min_span_s
        self._samples: dict[int, list[tuple[float, float, float]]] = {}

    def add(self, now: ComponentNow) -> None:
        """Record one amplitude of now (call once per full update)."""
        pts = self._samples.setdefault(now.key, [])
        if pts and now.time_s <= pts[-1][0]:
            return
        pts.append((now.time_s, now.amplitude_m, now.amplitude_std_m))
        while pts and pts[0][0] < now.time_s - self.window_s:
            pts.pop(0)

    def forget(self, live: set[int]) -> None:
        self._samples = {k: v for k, v in self._samples.items() if k in live}

    def rate(self, now: ComponentNow) -> tuple[float, float, float]:
        """(growth rate, its 1-sigma, m/s; the trend line's amplitude at ``now.time_s``, m):
        the slope over the window when it spans at least ``min_span_s``, else the fit's own
        trend and amplitude."""
        pts = self._samples.get(now.key, [])
        if len(pts) < 4 or pts[-1][0] - pts[0][0] < self.min_span_s:
            return now.growth_rate_m_s, now.growth_rate_std_m_s, now.amplitude_m
        t = np.array([p[0] for p in pts])
        a = np.array([p[1] for p in pts])
        sd = np.array([p[2] for p in pts])
        tc = t - t.mean()
        sxx = float(np.dot(tc, tc))
        slope = float(np.dot(tc, a - a.mean()) / sxx)
        resid = a - a.mean() - slope * tc
        s_res = math.sqrt(float(np.dot(resid, resid)) / max(len(pts) - 2, 1))
        s_res = max(s_res, float(np.mean(sd)))  # never below the amplitude's own noise
        overlap = max(1.0, now.support_s / max(float(np.median(np.diff(t))), 1e-9))
        line_now = float(a.mean() + slope * (now.time_s - t.mean()))
        return slope, s_res / math.sqrt(sxx) * math.sqrt(overlap), line_now


def growing(now: ComponentNow, growth_sigma: float) -> bool:
    """Is the growth rate significant (> ``growth_sigma`` of its 1-sigma, positive)?"""
    g = now.growth_rate_m_s
    return math.isfinite(g) and g > 0 and g > growth_sigma * max(now.growth_rate_std_m_s, 0.0)


def assess(now: ComponentNow, classified: bool, limits: ComfortLimits,
           growing_for_s: float = 0.0, trend_amplitude_m: float | None = None) -> ComponentStatus:
    """The :class:`ComponentStatus` of one component's amplitude of now (``growing_for_s``: how
    long its growth has been significant without a break; ``trend_amplitude_m``: the growth
    trend line's amplitude now, which the nominal forecasts start from)."""
    cfg = limits.cfg
    k = cfg.uncertainty_sigma
    f, df = now.frequency_hz, k * max(now.frequency_std_hz, 0.0)
    f_low = max(f - df, 1e-3)
    cons = now.amplitude_m + k * max(now.amplitude_std_m, 0.0)
    h_close = closure_amplitude_m(f, cfg.closure_coefficient_m_hz)
    h_close_low = closure_amplitude_m(f_low, cfg.closure_coefficient_m_hz)
    comfort = limits(f)
    comfort_low = min((c for c in (limits(f_low), comfort, limits(f + df)) if math.isfinite(c)),
                      default=math.nan)
    limit = min(h_close_low, comfort_low) if math.isfinite(comfort_low) else h_close_low
    g, g_std = now.growth_rate_m_s, now.growth_rate_std_m_s
    a_trend = now.amplitude_m if trend_amplitude_m is None else trend_amplitude_m
    return ComponentStatus(
        now, classified, h_close, comfort, limit, cons,
        time_to_amplitude_s(a_trend, g, g_std, h_close, cfg.growth_sigma),
        time_to_amplitude_s(a_trend, g, g_std, comfort, cfg.growth_sigma),
        time_to_amplitude_s(cons, g, g_std, h_close_low, cfg.growth_sigma),
        growing_for_s,
    )
