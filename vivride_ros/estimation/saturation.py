"""Saturated (clipped) sensors: where a window is clipped, and the tone from the samples that are not.

A sensor driven beyond its range reports its limit. In a block-mean decimated window the clipped
stretches are runs of slots exactly at the window's largest (or smallest) value: every raw
sample of such a slot sat at the limit. The slot on either side of a run may hold a few
clipped raw samples among unclipped ones (a clipped stretch rarely starts on a slot boundary),
so with decimation (``factor > 1``) those slots are not used either.

A clipped sample is a lower bound of the motion, never a measurement of it: a spectrum or a
windowed DTFT of the clipped window reads a tone low (a sine clipped at half its amplitude keeps
about 61 % of its fundamental). The samples away from the limits are measurements, and where a
tone dominates the window they determine it: :func:`fit_tones` is the weighted least squares of
``sum_j a_j cos(w_j tau) + b_j sin(w_j tau) + c0 + c1 tau`` over those samples alone, with the
Hann weights of the DTFT it replaces, so on an unclipped window it is the DTFT's estimate up to
the leakage it removes, and on a clipped one it is unbiased while the tone model holds on the
samples it uses. Its noise grows with the fraction clipped (roughly as ``u^-1.5`` for a fraction
``u`` used, the samples left being near the zero crossings), and the fit reports that growth
(``inflation``) so the sensor's noise sigma can carry it.

A window in which fewer than ``MIN_USABLE_FRACTION`` of the slots are usable is *saturated
beyond use*: its amplitude is a lower bound only (:class:`Clipping`), and such a sensor is not
evidence of the motion's size (it stays in the amplitude floor, which is a lower bound itself).

References: Hann-weighted least squares of a sinusoid, e.g. Stoica & Moses (2005), Spectral
Analysis of Signals, ch. 4; clipped sinusoid's fundamental, e.g. Gelb & Vander Velde (1968),
Multiple-Input Describing Functions, ch. 2 (the saturation describing function).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vivride_ros.estimation.spectrum import MAD_NORMAL_SCALE, FloatArray, hann_periodic

#: More than this fraction of a window's samples at its extremes is saturation (as before).
SATURATED_FRACTION = 0.01
#: Below this fraction of usable slots a clipped window is saturated beyond use (a clip at
#: ``sin(pi * 0.1 / 2) = 0.16`` of a tone's amplitude leaves 10 % of its samples).
MIN_USABLE_FRACTION = 0.1
#: Relative tolerance of "at the extreme" (block means of equal raw values differ by an ulp).
EDGE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Clipping:
    """Where one sensor's window is clipped.

    ``high_ms2`` / ``low_ms2``: the clip levels (the window's extremes), m/s^2, None for a side
    not clipped; ``usable``: per slot, not at a clip level nor (with decimation) next to one;
    ``tolerance_ms2``: how close to a level counts as on it; ``dilate``: slots dropped on each
    side of a clipped run (1 with block-mean decimation, 0 without).
    """

    high_ms2: float | None
    low_ms2: float | None
    usable: np.ndarray
    tolerance_ms2: float
    dilate: int

    @property
    def fraction_clipped(self) -> float:
        """Fraction of the window's slots not usable."""
        n = len(self.usable)
        return 1.0 - int(np.count_nonzero(self.usable)) / n if n else 1.0

    @property
    def beyond_use(self) -> bool:
        """Too few usable slots to recover the motion: its amplitude is a lower bound only."""
        return 1.0 - self.fraction_clipped < MIN_USABLE_FRACTION

    def usable_of(self, x: FloatArray) -> np.ndarray:
        """The usable samples of ``x`` (newer samples of the same sensor) at these levels."""
        return _usable(x, self.high_ms2, self.low_ms2, self.tolerance_ms2, self.dilate)

    def describe(self) -> str:
        """The levels for a diagnostic, e.g. ``9.41 and 10.21 m/s^2``."""
        levels = [f"{v:.3g}" for v in (self.low_ms2, self.high_ms2) if v is not None]
        return " and ".join(levels) + " m/s^2"


def _usable(x: FloatArray, high: float | None, low: float | None, tol: float,
            dilate: int) -> np.ndarray:
    bad = np.zeros(len(x), dtype=bool)
    if high is not None:
        bad |= x >= high - tol
    if low is not None:
        bad |= x <= low + tol
    if dilate and bad.any():
        grown = bad.copy()
        for d in range(1, dilate + 1):
            grown[d:] |= bad[:-d]
            grown[:-d] |= bad[d:]
        bad = grown
    return ~bad


def find_clipping(x: FloatArray, factor: int = 1) -> Clipping | None:
    """The clipping of window ``x`` (decimation ``factor``), or None when it is not saturated.

    Saturated: more than ``SATURATED_FRACTION`` of the samples sit at the window's maximum or
    minimum (within ``EDGE_TOLERANCE`` of its range; the criterion of the tracker's health
    check). A side with at least two samples at its extreme is a clip level.
    """
    n = len(x)
    if n == 0:
        return None
    lo, hi = float(x.min()), float(x.max())
    if not hi - lo > 1e-12 * max(abs(hi), 1.0):
        return None  # constant: a dead sensor, not a clipped one
    tol = EDGE_TOLERANCE * (hi - lo)
    n_hi = int(np.count_nonzero(x >= hi - tol))
    n_lo = int(np.count_nonzero(x <= lo + tol))
    if not n_hi + n_lo > SATURATED_FRACTION * n:
        return None
    high = hi if n_hi >= 2 else None
    low = lo if n_lo >= 2 else None
    dilate = 1 if factor > 1 else 0
    return Clipping(high, low, _usable(x, high, low, tol, dilate), tol, dilate)


#: Integer multiples checked by :func:`harmonic_order` (clipping makes odd ones, any counts; 25
#: reaches the guard band's top, 8 Hz, from 0.33 Hz).
MAX_HARMONIC = 25


def harmonic_order(f_hz: float, g_hz: float, tol_hz: float) -> int:
    """``m`` when ``f_hz`` is within ``tol_hz`` (or 1 %) of the ``m``-th harmonic of ``g_hz``
    (``2 <= m <= MAX_HARMONIC``), else 0.

    A clipped tone's samples away from the clip levels lie near its zero crossings, where its
    harmonics are nearly proportional to it (``sin 3x ~ 3 sin x`` for small ``x``): on those
    samples a tone and its harmonics cannot be told apart. So a clipped sensor's fit of a tone
    holds no harmonic of it as a neighbour, and at a harmonic of a stronger tone (the clipping's
    own products, or a harmonic the deck really has) a clipped sensor measures nothing."""
    if not (g_hz > 0 and f_hz > g_hz):
        return 0
    m = int(round(f_hz / g_hz))
    if 2 <= m <= MAX_HARMONIC and abs(f_hz - m * g_hz) <= max(tol_hz, 0.01 * m * g_hz):
        return m
    return 0


#: A sample is used when the fitted tone (not the noisy sample) stays this many residual
#: sigmas inside the clip levels: selecting on the noisy value would keep a sample near a level
#: only when its noise pulls it inward, and bias the amplitude low (a truncated regression).
SELECT_MARGIN_SIGMA = 2.5


def _wls(d: np.ndarray, w: np.ndarray, y: np.ndarray, use: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Weighted least squares of ``y`` on ``d`` over ``use`` (weights ``w``): the
    coefficients, the inverse normal matrix and ``D^T W^2 D`` (None when singular)."""
    du, wu = d[use], w[use]
    dw = du * wu[:, None]
    g = du.T @ dw
    try:
        g_inv = np.linalg.inv(g)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(g_inv)):
        return None
    return g_inv @ (dw.T @ y[use]), g_inv, dw.T @ dw


def fit_tones(x: FloatArray, usable: np.ndarray, fsd_hz: float, frequencies_hz: Sequence[float],
              clip: Clipping | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Complex amplitudes of tones at ``frequencies_hz`` in window ``x`` from its ``usable``
    samples alone, each one's noise inflation and its 1-sigma.

    Weighted least squares of ``x(tau) = sum_j [a_j cos(w_j tau) + b_j sin(w_j tau)] + c0 + c1
    tau`` (``tau = k / fsd_hz`` from the window's first sample) with the periodic Hann weights of
    the window, restricted to ``usable``: ``C_j = a_j - i b_j``, the convention of the windowed
    DTFT ``2 sum w x e^{-i w tau} / sum w`` (same units as ``x``, phase at the first sample).
    With ``clip`` the fit is made twice: the second time over the usable samples where the
    first fit stays ``SELECT_MARGIN_SIGMA`` residual sigmas inside the clip levels.

    ``inflation[j]``: the 1-sigma of ``C_j`` per real component for white noise, over that of the
    unclipped window's DTFT (``sqrt(2 sum w^2) / sum w`` per unit noise), along its worse
    direction: 1 for an unclipped, well-resolved tone, growing with the fraction clipped.
    ``sigma[j]``: that 1-sigma for the noise the fit's own residuals show (whatever its colour:
    the mask mixes noise from other frequencies into the tone's). NaN amplitudes and infinite
    inflation when the usable samples cannot determine the fit.
    """
    n = len(x)
    k = len(frequencies_hz)
    nan = (np.full(k, complex(math.nan, math.nan)), np.full(k, math.inf), np.full(k, math.inf))
    use = np.asarray(usable, dtype=bool)
    p = 2 * k + 2
    if k == 0 or int(use.sum()) < p + 1:
        return nan
    w = hann_periodic(n)
    tau = np.arange(n) / fsd_hz
    cols = []
    for f in frequencies_hz:
        ph = 2.0 * math.pi * float(f) * tau
        cols += [np.cos(ph), np.sin(ph)]
    cols += [np.ones(n), tau / max(n / fsd_hz, 1e-9) - 0.5]
    d = np.column_stack(cols)
    y = np.asarray(x, dtype=float)
    got = _wls(d, w, y, use)
    if got is None:
        return nan
    if clip is not None:
        beta = got[0]
        resid = (y - d @ beta)[use & (w > 0)]
        sig = MAD_NORMAL_SCALE * float(np.median(np.abs(resid - np.median(resid)))) if resid.size else 0.0
        pred = d @ beta
        inside = use.copy()
        margin = SELECT_MARGIN_SIGMA * sig + clip.tolerance_ms2
        if clip.high_ms2 is not None:
            inside &= pred < clip.high_ms2 - margin
        if clip.low_ms2 is not None:
            inside &= pred > clip.low_ms2 + margin
        if int(inside.sum()) >= p + 1:
            again = _wls(d, w, y, inside)
            if again is not None:
                use, got = inside, again
    beta, g_inv, dw2 = got
    # covariance for unit white noise: G^-1 (D^T W^2 D) G^-1; the residuals' scale beside it
    cov = g_inv @ dw2 @ g_inv
    r = (y - d @ beta)[use]
    wu = w[use]
    dof = max(int(use.sum()) - p, 1)
    s2 = float(np.sum(wu * r * r) / max(float(np.sum(wu)), 1e-300)) * int(use.sum()) / dof
    ref = math.sqrt(2.0 * float(np.sum(w ** 2))) / float(np.sum(w))
    c = beta[0:2 * k:2] - 1j * beta[1:2 * k:2]
    infl, sigma = np.empty(k), np.empty(k)
    for j in range(k):
        lam = float(np.max(np.linalg.eigvalsh(cov[2 * j:2 * j + 2, 2 * j:2 * j + 2])))
        infl[j] = math.sqrt(lam) / ref if lam > 0 else math.inf
        sigma[j] = math.sqrt(max(lam, 0.0) * s2)
    if not np.all(np.isfinite(c)):
        return nan
    return c, infl, sigma


def masked_fit(design: np.ndarray, x: FloatArray, usable: np.ndarray, n_rows: int,
               clip: Clipping | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The least-squares fit of ``x`` on ``design`` (samples x columns) over its ``usable``
    samples: the first ``n_rows`` coefficients, each one's white-noise variance over that of the
    same coefficient without a mask (``|r_masked|^2 / |r_full|^2``, ``r`` the estimator row),
    and its variance for the noise the fit's residuals show. With ``clip`` the fit is made
    twice, as :func:`fit_tones` does (the second time over the samples where the first fit stays
    ``SELECT_MARGIN_SIGMA`` residual sigmas inside the levels). None when the usable samples
    cannot determine the fit.

    The safety path's short-support fit on a clipped sensor (:mod:`~vivride_ros.estimation.
    nowcast`): the same model, only the samples that measure it.
    """
    use = np.asarray(usable, dtype=bool)
    p = design.shape[1]
    y = np.asarray(x, dtype=float)

    def solve(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        if int(mask.sum()) < p + 1:
            return None
        du = design[mask]
        try:
            g_inv = np.linalg.inv(du.T @ du)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(g_inv)):
            return None
        return g_inv @ (du.T @ y[mask]), g_inv, du

    got = solve(use)
    if got is None:
        return None
    if clip is not None:
        pred = design @ got[0]
        resid = (y - pred)[use]
        sig = MAD_NORMAL_SCALE * float(np.median(np.abs(resid - np.median(resid))))
        margin = SELECT_MARGIN_SIGMA * sig + clip.tolerance_ms2
        inside = use.copy()
        if clip.high_ms2 is not None:
            inside &= pred < clip.high_ms2 - margin
        if clip.low_ms2 is not None:
            inside &= pred > clip.low_ms2 + margin
        again = solve(inside)
        if again is not None:
            use, got = inside, again
    beta, g_inv, du = got
    rows = g_inv[:n_rows] @ du.T  # the estimator rows over the samples used
    try:
        full = np.linalg.solve(design.T @ design, np.eye(p)[:, :n_rows])
    except np.linalg.LinAlgError:
        return None
    norm2 = (rows ** 2).sum(axis=1)
    ratio = norm2 / np.maximum(((design @ full) ** 2).sum(axis=0), 1e-300)
    r = y[use] - du @ beta
    s2 = float(r @ r) / max(int(use.sum()) - p, 1)
    out = beta[:n_rows], ratio, s2 * norm2
    if not all(np.all(np.isfinite(v)) for v in out):
        return None
    return out
