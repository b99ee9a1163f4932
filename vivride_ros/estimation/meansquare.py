"""A component's mean square over its fit's support, from the power in its band (issue 21).

The amplitude of now (:mod:`~vivride_ros.estimation.nowcast`) is the endpoint of a local-linear
fit: for a steady tone it is unbiased, but for narrow-band random motion (buffeting: a complex
envelope correlated as ``exp(-lambda |tau|)``, ``lambda = 2 pi f zeta``) the endpoint
extrapolates, and ``E |C_end|^2 = B E |C|^2`` with ``B = 1.125`` at ``lambda T = 0.74`` (0.557 Hz,
42.5 s support), plus an error variance ``~0.19 E |C|^2``: the mean of squared amplitudes of now
over a crossing read 1.27x the true mean square on bench_decision's 10 mm stream.

Here the same support is fitted with ``2 K + 1`` constant-amplitude tones at the component's
frequency and ``k / T`` beside it (``k = -K .. K``, ``T`` the support: the support's own Fourier
bins, orthogonal over it), beside the same neighbours, offset and trend as the amplitude of now.
By Parseval the sum of the bins' squared amplitudes is the mean of ``|C(tau)|^2`` over the
support of the motion the bins hold: ``A^2`` for a tone within half a bin of the component
(a frequency error of ``df`` moves ``(pi df T)^2 / 3`` of it to the side bins, kept), the mean
square of a beating envelope whose side bands lie within the bins, and for narrow-band noise the
part of its Lorentzian within ``(K + 1/2) / T``: at ``K = 1``, 0.918 of ``E |C|^2`` at ``lambda T
= 0.74`` (0.976 at 0.19; an OU envelope's Fourier coefficients over a support, numerically) —
an estimate a little low under buffeting, never above the truth by the endpoint's inflation,
unbiased for a tone. ``K = 1`` and not more: the side bin of 0.557 Hz at 42.5 s (0.534 Hz) is
1.6 cycles from the 0.496 Hz mode, ``K = 2`` would put one 0.6 cycles from it.

Noise (white over the band): each bin's coefficients have the variance of its estimator row,
so the 1-sigma per quadrature is the amplitude of now's ``s0`` times the ratio of the rows'
norms (:func:`band_rows`); the sum over ``2 K + 1`` bins holds ``2 K + 1`` times that noise power
(a bias on the safe side).

Truncation (:func:`truncation_ratio`): the Lorentzian's tails beyond the bins are a bias the
noise terms do not hold, so the 1-sigma holds it as a term of its own. Over a support ``T``, bin
``k`` of an envelope correlated as ``exp(-lambda |tau|)`` captures (:func:`bin_capture`)

    E |c_k|^2 / E |C|^2 = 2 Re[1 / z - (1 - exp(-z)) / z^2],   z = lambda T + 2 pi i k

(the double integral of the covariance against the bin's exponential over the support; the
sum over every ``k`` is 1, Parseval). At ``lambda T = 0.74``: 0.793 in the centre, 0.125 in the
side bins, 0.082 beyond them; at 0.19: 0.940, 0.036, 0.024. The part beyond is estimated from
what the side bins measured: ``kappa = beyond / side`` of that closed form times the side bins'
mean square (0.646 at ``lambda T`` 0.19, 0.659 at 0.74, 0.737 at 2: the tails of a Lorentzian
fall as ``k^-2`` once ``2 pi k >> lambda T``), at most the closed form's own ratio at
``lambda`` (beyond / inside: 0.090 at 0.74 with the three bins). ``lambda`` is that of the
configured least damping ratio (``TrackerParams.damping_ratio_min``: the narrowest line buffeting
has, the stream's 0.5 %). So a tone on its bin (nothing in the side bins but the noise) keeps
its 1-sigma, and buffeting gets its expected truncation. Not on the safe side for a mode more
damped than ``damping_ratio_min`` (its tails are larger; the cap holds the term to the least
damped line's), and the cap is needed: side bins also hold what is not a line's tail (a
neighbour's leak, a ramp's side bands), and uncapped, one side bin of a weak ghost beside a
strong mode set a 1-sigma of 12.5 mm on an 18 mm band (tests/test_close_modes.py's ramp).
Where the side bins are left out (:func:`band_bins`) nothing measures the width: the ratio is
then the closed form's (0.26 at 0.74 with the centre bin alone), whatever the motion.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

#: Bins each side of the component's frequency (module doc).
BAND_BINS = 1
#: A side bin closer than this many cycles over the support to another bridge mode or a
#: neighbour the fit holds is left out (it would hold that motion, or be collinear with its
#: regressor): on bench_decision's 10 mm stream the 0.381 Hz component's 20 s support put its
#: lower bin at 0.331 Hz, on the 0.328 Hz mode (per-support mean square 2.97x the truth).
BIN_CLEAR_CYCLES = 1.0


def band_bins(frequency_hz: float, support_s: float, others_hz: tuple[float, ...],
              bins: int = BAND_BINS) -> tuple[int, ...]:
    """The bins ``k`` (of ``-bins .. bins``) of a component at ``frequency_hz`` over
    ``support_s``: the centre always, a side bin unless within ``BIN_CLEAR_CYCLES`` of one of
    ``others_hz`` (other bridge modes, neighbours, Hz)."""
    return tuple(k for k in range(-bins, bins + 1)
                 if k == 0 or all(abs(frequency_hz + k / support_s - g) * support_s
                                  >= BIN_CLEAR_CYCLES for g in others_hz))


def band_omegas(omega: float, n: int, fsd: float, bins: tuple[int, ...]) -> np.ndarray:
    """The bins' angular frequencies, rad/s: ``omega + 2 pi k / T`` for ``k`` in ``bins``,
    ``T = n / fsd`` the support."""
    return omega + 2 * math.pi * np.asarray(bins, dtype=float) * fsd / n


def band_rows(n: int, fsd: float, omegas: tuple[float, ...], support_s: float,
              steady: frozenset[int], bins: tuple[int, ...]) -> np.ndarray:
    """Estimator rows, shape ``(2 len(bins), n)``: (cos, sin) coefficients of each bin of the
    first regressor of ``omegas`` (rad/s; :func:`band_omegas`), fitted over the newest ``n``
    samples at ``fsd`` Hz beside the other regressors (neighbours, with the amplitude of now's
    columns: trends, or constant where in ``steady``), an offset and a trend; ``tau = 0`` at the
    newest sample (phases as the amplitude of now's)."""
    from vivride_ros.estimation.nowcast import design_matrix  # (nowcast imports this module)

    tau = (np.arange(n) - (n - 1)) / fsd
    w = band_omegas(omegas[0], n, fsd, bins)
    tones = np.empty((n, 2 * w.size))
    tones[:, 0::2] = np.cos(np.outer(tau, w))
    tones[:, 1::2] = np.sin(np.outer(tau, w))
    rest = design_matrix(n, fsd, tuple(omegas[1:]), support_s,
                         frozenset(i - 1 for i in steady if i >= 1))
    d = np.hstack([tones, rest])
    g = d.T @ d  # (normal equations, as the amplitude of now's design: bins a cycle apart)
    e = np.zeros((g.shape[0], tones.shape[1]))
    e[: tones.shape[1]] = np.eye(tones.shape[1])
    try:
        l_ = np.linalg.cholesky(g)
        sel = np.linalg.solve(l_.T, np.linalg.solve(l_, e))
    except np.linalg.LinAlgError:
        sel = np.linalg.lstsq(g, e, rcond=None)[0]
    return np.ascontiguousarray((d @ sel).T)


def band_mean_square(coef: np.ndarray, omega: float, n: int, fsd: float,
                     bins: tuple[int, ...]) -> np.ndarray:
    """Per sensor (rows of ``coef``, the products with :func:`band_rows`: (cos, sin) per bin,
    acceleration), the sum over the bins of the squared amplitudes, each scaled by ``(omega /
    omega_k)^4`` (its own acceleration-to-displacement factor relative to the component's, which
    the caller applies): the mean of ``|C|^2`` over the support, in the component's units."""
    return band_squares(coef, omega, n, fsd, bins)[0]


def band_squares(coef: np.ndarray, omega: float, n: int, fsd: float,
                 bins: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Per sensor: :func:`band_mean_square`, and its part in the side bins (``k != 0``; the
    measure of the motion's width, :func:`truncation_ratio`), the same units."""
    w = band_omegas(omega, n, fsd, bins)
    p = coef[:, 0::2] ** 2 + coef[:, 1::2] ** 2
    scale = (omega / w) ** 4
    side = [i for i, k in enumerate(bins) if k]
    return p @ scale, p[:, side] @ scale[side]


def tone_mismatch_loss(offset_bins: float, bins: tuple[int, ...]) -> float:
    """The fraction of a steady tone's amplitude that ``bins`` (of a support ``T``) miss when
    the tone is ``offset_bins`` (its frequency error times ``T``) off the centre bin: ``1 -
    sqrt(sum_k sinc^2(offset - k))`` (the support's Fourier coefficients of a tone between
    bins; the side bins keep what moves off the centre). 0 on the centre bin; with the centre
    bin alone, ``1 - |sinc(offset)|``."""
    x = abs(float(offset_bins))
    capture = math.fsum(float(np.sinc(x - k)) ** 2 for k in bins)
    return max(1.0 - math.sqrt(min(capture, 1.0)), 0.0)


def bin_capture(lambda_t: float, k: int) -> float:
    """The expected share of ``E |C|^2`` that bin ``k`` (``k / T`` from the component's
    frequency, the support's own Fourier bin) captures over a support ``T`` of a complex
    envelope correlated as ``exp(-lambda |tau|)``, ``lambda_t = lambda T`` (module doc: ``2
    Re[1 / z - (1 - exp(-z)) / z^2]``, ``z = lambda T + 2 pi i k``; a steady tone, ``lambda_t =
    0``: 1 at ``k = 0``, 0 elsewhere)."""
    z = complex(lambda_t, 2 * math.pi * k)
    if abs(z) < 1e-6:  # (the series' limit: 1 - z / 3)
        return 1.0 - lambda_t / 3.0
    return 2.0 * (1.0 / z - (1.0 - cmath.exp(-z)) / (z * z)).real


def truncation_ratio(side_square: float, band_square: float, lambda_t: float,
                     bins: tuple[int, ...]) -> float:
    """The mean square beyond ``bins`` over the mean square in them (a ratio, >= 0): the bins'
    truncation of narrow-band motion (module doc). ``band_square``: the bins' sum of squared
    amplitudes (:func:`band_squares`), ``side_square`` its part in the side bins (same units);
    ``lambda_t``: ``lambda T`` of the least damped line (``2 pi f damping_ratio_min T``). The
    side bins' share times ``kappa``, at most the closed form's own ratio at ``lambda_t`` (with
    no side bin, that ratio): side bins also hold what is not a line's tail — a neighbour's
    leak, a ramp's or a beat's side bands, which the bins capture in full — and one side bin
    of a weak component beside a strong neighbour made the ratio 2.3 times its side share (a
    0.489 Hz ghost of 8 mm beside 0.381 Hz at 85 mm: sigma 0.2 -> 12.5 mm)."""
    cap = [bin_capture(lambda_t, k) for k in bins]
    beyond = max(1.0 - math.fsum(cap), 0.0)
    inside = 1.0 - beyond
    closed = beyond / inside if inside > 0.0 else math.inf
    side = math.fsum(c for k, c in zip(bins, cap) if k)
    if side <= 0.0 or not any(bins):
        return closed
    if not band_square > 0.0:
        return 0.0
    return min(beyond / side * max(side_square, 0.0) / band_square, closed)
