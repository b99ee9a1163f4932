"""A tone growing out of rest inside the safety path's support (issue 20's fallback bound).

The amplitude of now (:mod:`~vivride_ros.estimation.nowcast`) fits a local-linear envelope over
a support of ``T`` seconds. Two things that model does not hold bias it low while a lock-in is
young, i.e. while the envelope's age ``A / (dA/dt)`` is of the order of the support:

- **The onset inside the support.** A support that reaches back before the onset holds a hinge
  (flat, then rising) that a line does not fit. For an envelope ``max(0, s (t - t_h))`` whose
  ramp fills the fraction ``L`` of the support, the least-squares line (uniform weights) ends at
  ``L^2 (2 - L) s T`` instead of ``L s T``: ``-(1 - L)^2`` of the truth (``-3.2 %`` at
  ``L = 0.82``). :func:`onset_fit` fits the hinged envelope ``C_a + C_b max(u, u_h)`` (``u =
  tau / T``, ``tau = 0`` at the newest sample) on a grid of hinges and keeps the one that
  explains the samples significantly better than the line; its end (``u = 0``) belongs to the
  ramp alone and is unbiased for a linear growth out of rest. The pre-onset level is free (the
  ambient response of the mode), so a hinge is no claim that the deck was still.
- **The frequency of a young tone.** The acceleration of a tone growing from rest,
  ``d^2/dt^2 [A(t) sin wt]``, carries ``2 A' w cos wt``, whose phase against the displacement
  decays with the tone's age; the long window, and the Kalman filter of its peaks, read its
  frequency high while the tone is young (0.06-0.13 cycles over its age in the finite-element
  case of ``tests/test_coverage.py``, 0.16 without buffeting), and the displacement ``acc / w^2``
  low by twice that fraction. Its 1-sigma from the peak's SNR (0.00044 Hz there) does not hold
  that bias (0.0057 Hz at 16 s into the growth). :func:`young_tone_frequency_std_hz` is the
  1-sigma a tone of that age can be given: ``YOUNG_TONE_CYCLES`` cycles over its age.

Both feed only the amplitude the closure rule reads (``ComponentNow.amplitude_for_closure_m``,
never comfort's: docs/modelling.md says why), of a tracked component (the long window holds its
peak) of VIV size: the hinge where it grows significantly (the caller's gate,
:meth:`~vivride_ros.estimation.nowcast.Nowcaster.estimate`), the young tone's 1-sigma
(:func:`young_tone_amplitude_std_m`) from the growth history's rate in
:func:`~vivride_ros.safety.assess` (the fit's own trend over one support is too noisy to date
the tone). A quiet mode's random envelope (buffeting) is left to the local-linear model, and so
is a component of the recent window while warming up, where two close modes beat like a young
growth (V8 and V9 ramped in together: one component at 0.342 Hz whose envelope rose like a hinge
12-14 s back; the young tone's 1-sigma lifted its A + 2 sigma to the closure amplitude, 0.117 m,
for true 0.045 and 0.043 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Hinge positions tried, as ``u_h = tau_h / T`` (-1: the support's start, i.e. the line).
ONSET_GRID: tuple[float, ...] = (-0.9, -0.8, -0.7, -0.6, -0.5, -0.4)
#: A hinge is looked for while the envelope's age ``A / (dA/dt)`` is below this many supports
#: (a line from zero at the support's start has age 1; a hinge's line, ``(2 - L)/(3 - 2 L)``).
ONSET_MAX_AGE_SUPPORTS = 1.5
#: The hinge must lower the residuals by this many of their variances (summed over sensors,
#: each scaled by its own line's residual variance) to replace the line.
ONSET_MIN_GAIN = 25.0
#: Growth is significant above this many of its 1-sigma (the advisory's default
#: ``growth_sigma``).
GROWTH_SIGMA = 3.0
#: The frequency 1-sigma of a young tone, cycles over its age (covers the measured
#: 0.06-0.13 cycles of bias at 1-sigma, 0.16 without buffeting at 2-sigma).
YOUNG_TONE_CYCLES = 0.15


def hinged_design(design: np.ndarray, u_h: float) -> np.ndarray:
    """``design`` (:func:`~vivride_ros.estimation.nowcast.design_matrix`: the first regressor's
    ``cos, sin, u cos, u sin`` first, ``1, u`` last) with the first regressor's trend columns
    on ``max(u, u_h)``: flat before the hinge, linear after; the end (``u = 0``) unchanged."""
    d = design.copy()
    uh = np.maximum(design[:, -1], u_h)
    d[:, 2], d[:, 3] = uh * design[:, 0], uh * design[:, 1]
    return d


@dataclass(frozen=True)
class OnsetFit:
    """The hinged envelope's fit (:func:`onset_fit`).

    ``u_h``: the hinge, fraction of the support before the newest sample (negative);
    ``beta``: (sensors, 4) the first regressor's ``a0, b0, a1, b1`` (trend per unit ``u``, as
    the design); ``var_ratio``: (4,) each coefficient's white-noise variance over the line's;
    ``gain``: the residuals' drop, in residual variances summed over the sensors."""

    u_h: float
    beta: np.ndarray
    var_ratio: np.ndarray
    gain: float


def _solve(d: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(coefficients (sensors, p), residual sums of squares (sensors,), the first 4 estimator
    rows' squared norms) of the least squares of each row of ``x`` on ``d``."""
    g = d.T @ d
    try:
        l_ = np.linalg.cholesky(g)
    except np.linalg.LinAlgError:
        return None
    coef = np.linalg.solve(l_.T, np.linalg.solve(l_, d.T @ x.T)).T
    resid = x - coef @ d.T
    e = np.zeros((g.shape[0], 4))
    e[:4, :4] = np.eye(4)
    sel = np.linalg.solve(l_.T, np.linalg.solve(l_, e))
    rows2 = np.sum((d @ sel) ** 2, axis=0)
    return coef, np.sum(resid**2, axis=1), rows2


def onset_fit(design: np.ndarray, x: np.ndarray,
              grid: tuple[float, ...] = ONSET_GRID,
              min_gain: float = ONSET_MIN_GAIN) -> OnsetFit | None:
    """The hinged envelope that explains the samples ``x`` (sensors, n) best, if it explains
    them better than the line by ``min_gain`` residual variances; None otherwise.

    One hinge for every sensor (the onset is the mode's); the gain is ``sum_j (RSS_line_j -
    RSS_hinge_j) / s_j^2`` with ``s_j^2 = RSS_line_j / (n - p)``, the line's residual variance
    (its misfit included: conservative)."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n, p = design.shape
    if n <= p + 1 or x.shape[1] != n:
        return None
    lin = _solve(design, x)
    if lin is None:
        return None
    _, rss_lin, rows_lin = lin
    s2 = np.maximum(rss_lin / (n - p), 1e-300)
    best: OnsetFit | None = None
    for u_h in grid:
        got = _solve(hinged_design(design, u_h), x)
        if got is None:
            continue
        coef, rss, rows2 = got
        gain = float(np.sum((rss_lin - rss) / s2))
        if gain > min_gain and (best is None or gain > best.gain):
            best = OnsetFit(u_h, coef[:, :4], rows2 / np.maximum(rows_lin, 1e-300), gain)
    return best


def young_tone_frequency_std_hz(age_s: float, cycles: float = YOUNG_TONE_CYCLES) -> float:
    """The frequency 1-sigma of a tone of ``age_s`` seconds (``A / (dA/dt)`` of a growth, or
    the time since its onset), Hz: ``cycles / age_s``; 0 for an age that is not finite and
    positive."""
    if not (math.isfinite(age_s) and age_s > 0):
        return 0.0
    return cycles / age_s


def young_tone_amplitude_std_m(amplitude_m: float, amplitude_std_m: float, frequency_hz: float,
                               frequency_std_hz: float, growth_rate_m_s: float,
                               growth_rate_std_m_s: float, onset_age_s: float = math.nan,
                               growth_sigma: float = GROWTH_SIGMA) -> float:
    """The 1-sigma of a displacement amplitude ``amplitude_m`` (m) converted from acceleration
    (``/ w^2``) at ``frequency_hz`` when its tone is young: ``amplitude_std_m`` with the
    conversion's term ``2 A sigma_f / f`` taken at the larger of ``frequency_std_hz`` and
    :func:`young_tone_frequency_std_hz` of the tone's age: ``onset_age_s`` where a hinge gave
    it, else ``A`` over the slowest growth the rate allows at ``growth_sigma`` (``dA/dt -
    growth_sigma sigma``, m/s: no step at the threshold, and a noisy rate does not make the
    tone young). Unchanged where the growth is not significant and no onset is known."""
    if math.isfinite(onset_age_s):
        age = onset_age_s
    else:
        slow = growth_rate_m_s - growth_sigma * max(growth_rate_std_m_s, 0.0)
        if not (math.isfinite(slow) and slow > 0):
            return amplitude_std_m
        age = amplitude_m / slow
    f_young = young_tone_frequency_std_hz(age)
    extra = (2.0 * amplitude_m / frequency_hz) ** 2 * max(f_young**2 - frequency_std_hz**2, 0.0)
    return math.sqrt(amplitude_std_m**2 + extra)
