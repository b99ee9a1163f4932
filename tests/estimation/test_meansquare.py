"""The band mean square over a fit's support (issue 21, estimation/meansquare.py) and its
tiling over a crossing (exposure.band_equivalent_m).

Oracles: Parseval over a support for tones on its own Fourier bins (the mean of |C|^2 of a tone
and a side-band one bin away is A0^2 + A1^2 exactly); the covariance of an Ornstein-Uhlenbeck
complex envelope (the expected capture of the bins, a double integral of exp(-lambda |u - v|)
against the bins' exponentials, computed here independently of the estimator); exact means of
piecewise-constant envelopes for the tiling.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.estimation.meansquare import (
    BIN_CLEAR_CYCLES,
    band_bins,
    band_mean_square,
    band_rows,
    band_squares,
    bin_capture,
    tone_mismatch_loss,
    truncation_ratio,
)
from vivride_ros.exposure import band_equivalent_m

FSD, T_S = 10.0, 40.0
N = int(FSD * T_S)
F0 = 0.557
NEIGHBOUR_HZ = 0.328  # a neighbour the fit holds (outside the band)


def _fit(x: np.ndarray, bins: tuple[int, ...] = (-1, 0, 1)) -> np.ndarray:
    return _squares(x, bins)[0]


def _squares(x: np.ndarray, bins: tuple[int, ...] = (-1, 0, 1)) -> tuple[np.ndarray, np.ndarray]:
    omegas = (2 * math.pi * F0, 2 * math.pi * NEIGHBOUR_HZ)
    rows = band_rows(N, FSD, omegas, T_S, frozenset(), bins)
    coef = np.atleast_2d(x) @ rows.T
    total, side = band_squares(coef, 2 * math.pi * F0, N, FSD, bins)
    assert np.array_equal(total, band_mean_square(coef, 2 * math.pi * F0, N, FSD, bins))
    return total, side


def _tau() -> np.ndarray:
    return (np.arange(N) - (N - 1)) / FSD


def test_a_tone_and_a_side_band_one_bin_away_give_their_mean_square_by_parseval() -> None:
    tau = _tau()
    w0, w1 = 2 * math.pi * F0, 2 * math.pi * (F0 + 1.0 / T_S)
    # (acceleration amplitudes scaled so each is a unit of the component's displacement units:
    # band_mean_square refers every bin to the component's own frequency)
    a0, a1 = 0.03, 0.012
    x = (a0 * np.cos(w0 * tau + 0.4) + a1 * (w1 / w0) ** 2 * np.cos(w1 * tau - 1.1)
         + 0.02 * np.cos(2 * math.pi * NEIGHBOUR_HZ * tau) + 0.005 + 1e-4 * tau)
    assert _fit(x)[0] == pytest.approx(a0**2 + a1**2, rel=1e-6)
    # the centre bin alone: the tone, not the side band (orthogonal over the support; the
    # offset and trend columns leave 0.3 % of it)
    assert _fit(x, (0,))[0] == pytest.approx(a0**2, rel=0.01)


def test_a_tone_off_its_bin_keeps_its_power_in_the_side_bins() -> None:
    tau = _tau()
    x = 0.03 * np.cos(2 * math.pi * (F0 + 0.15 / T_S) * tau)  # 0.15 cycles off the centre
    # (pi 0.15)^2 / 3 = 7 % off the centre bin, most in the side bins; beyond them
    # sin^2(0.15 pi) / pi^2 sum_{|k| >= 2} (k - 0.15)^-2 = 1.6 %, lost (the regressor is
    # within 0.02 cycles of the tracked frequency in use: 0.001 Hz grid, 42.5 s)
    got = _fit(x)[0] / 0.03**2
    assert 0.97 < got < 1.0
    assert _fit(x, (0,))[0] / 0.03**2 < 0.95  # (which the centre bin alone misses)


@pytest.mark.parametrize("cycles", [0.0, 0.15, 0.4, 0.9])
def test_the_mismatch_loss_is_what_the_bins_miss_of_a_tone_off_the_centre(cycles: float) -> None:
    """:func:`tone_mismatch_loss` (a start band's mismatch term): against the support's own
    Fourier coefficients of a tone ``cycles`` off the centre (numerically, Parseval), and
    against the band fit of a real tone, which misses no more than it says (three bins and
    the centre alone)."""
    u = np.arange(N) / N
    tau = _tau()
    w = 2 * math.pi * (F0 + cycles / T_S)  # (0.03 m of displacement in the component's units)
    x = 0.03 * (w / (2 * math.pi * F0)) ** 2 * np.cos(w * tau + 0.3)
    for bins in ((-1, 0, 1), (0,)):
        dft = sum(abs(np.mean(np.exp(2j * math.pi * (cycles - k) * u))) ** 2 for k in bins)
        assert 1.0 - tone_mismatch_loss(cycles, bins) == pytest.approx(math.sqrt(dft), abs=2e-3)
        rows = band_rows(N, FSD, (2 * math.pi * F0,), T_S, frozenset(), bins)
        got = math.sqrt(float(band_squares(np.atleast_2d(x) @ rows.T, 2 * math.pi * F0, N, FSD,
                                           bins)[0][0])) / 0.03
        # (each bin's displacement conversion at its own frequency, the offset and trend
        # columns: within 1 %)
        assert got >= 1.0 - tone_mismatch_loss(cycles, bins) - 0.01, bins


def test_narrow_band_noise_reads_its_expected_capture_not_the_endpoints_inflation() -> None:
    """An OU complex envelope, E|C|^2 = 1, lambda T = 0.74 (0.557 Hz, 0.5 % damping, 42.5 s):
    the mean band square over many draws matches sum_k e_k^H R e_k / N^2 (R the envelope's
    covariance over the support), which is below E|C|^2 (0.918: the Lorentzian's tails beyond
    the bins), where the endpoint of a local-linear fit reads 1.125 (the issue's closed form)."""
    lam = 0.74 / T_S
    tau = _tau()
    r = np.exp(-lam * np.abs(tau[:, None] - tau[None, :]))
    expected = sum(float(np.real(e.conj() @ r @ e)) / N**2
                   for e in (np.exp(-2j * math.pi * k / T_S * tau) for k in (-1, 0, 1)))
    assert 0.90 < expected < 0.93
    rng = np.random.default_rng(5)
    draws = 1600
    a = math.exp(-lam / FSD)
    c = np.empty((draws, N), dtype=complex)
    c[:, 0] = (rng.standard_normal(draws) + 1j * rng.standard_normal(draws)) / math.sqrt(2)
    kick = (rng.standard_normal((draws, N)) + 1j * rng.standard_normal((draws, N))) * math.sqrt(
        (1 - a * a) / 2)
    for i in range(1, N):
        c[:, i] = a * c[:, i - 1] + kick[:, i]
    x = np.real(c * np.exp(1j * 2 * math.pi * F0 * tau))  # amplitude |C|, E|C|^2 = 1
    total, side = _squares(x)
    got = float(np.mean(total))
    assert got == pytest.approx(expected, abs=4 * 0.8 / math.sqrt(draws))  # (sd of one: ~0.8)
    # the closed form of each bin's capture against the covariance's double integral
    caps = [bin_capture(0.74, k) for k in (-1, 0, 1)]
    assert sum(caps) == pytest.approx(expected, rel=2e-3)
    # the truncation, measured from the side bins and capped at the closed form's ratio,
    # restores most of each draw's own mean square over the support (paired: the draws' truth,
    # not the estimator's): -0.077 of E|C|^2 without it, -0.027 with it (+0.005 uncapped)
    truth = np.mean(np.abs(c) ** 2, axis=1)
    ratio = np.array([truncation_ratio(s, b, 0.74, (-1, 0, 1)) for s, b in zip(side, total)])
    assert -0.035 < np.mean(total * (1 + ratio) - truth) < 0.0
    assert np.mean(total - truth) < -0.06


def test_the_truncation_is_nothing_for_a_tone_and_the_lorentzians_tails_for_a_line() -> None:
    """Parseval over every bin (the captures of all ``k`` sum to 1); a tone on its bin (and a
    little white noise) has nothing in its side bins, so no truncation; with the centre bin
    alone the ratio is the closed form's beyond / inside, checked against the covariance's
    double integral (independent of ``bin_capture``)."""
    for lam_t in (0.19, 0.74, 2.0):
        assert math.fsum(bin_capture(lam_t, k) for k in range(-4000, 4001)) == pytest.approx(
            1.0, abs=1e-4)
    assert bin_capture(0.0, 0) == 1.0 and bin_capture(0.0, 1) == 0.0
    tau = _tau()
    noise = 1e-4 * np.random.default_rng(2).standard_normal(N)
    x = 0.03 * np.cos(2 * math.pi * F0 * tau + 0.3) + noise
    total, side = _squares(x)
    assert truncation_ratio(float(side[0]), float(total[0]), 0.74, (-1, 0, 1)) < 1e-4
    lam = 0.74 / T_S
    r = np.exp(-lam * np.abs(tau[:, None] - tau[None, :]))
    inside = float(r.sum()) / N**2  # (the centre bin's exponential is 1 in the envelope)
    assert truncation_ratio(0.0, 1.0, 0.74, (0,)) == pytest.approx((1 - inside) / inside, rel=5e-3)
    # whatever the side bin holds (a neighbour's leak), at most the closed form's own ratio
    e1 = np.exp(-2j * math.pi / T_S * tau)
    inside += float(np.real(e1.conj() @ r @ e1)) / N**2
    assert truncation_ratio(1.0, 1.0, 0.74, (0, 1)) == pytest.approx((1 - inside) / inside,
                                                                     rel=5e-3)


def test_a_side_bin_on_another_mode_is_left_out() -> None:
    # 0.381 Hz over 20 s: its lower bin (0.331 Hz) is 0.06 cycles from the 0.328 Hz mode
    assert band_bins(0.381, 20.0, (0.328, 0.496)) == (0, 1)
    assert band_bins(0.557, 42.5, (0.496,)) == (-1, 0, 1)  # 1.6 cycles from 0.534 Hz: kept
    assert band_bins(0.557, 42.5, (0.496,)) == band_bins(0.557, 42.5, (0.496,), 1)
    assert abs(0.557 - 1 / 42.5 - 0.496) * 42.5 > BIN_CLEAR_CYCLES


def test_the_tiling_gives_the_windows_mean_square() -> None:
    """Supports of 40 s every 5 s; the envelope 0.02 m before t = 1000 s and 0.04 m after: each
    sample's band equivalent is its support's true sqrt(mean A^2), and the window's comes out
    exactly where the tiles hold one level each (80 s window: tiles (960, 1000] and (1000,
    1040]), and as the data seen after a start."""
    t = np.arange(1005.0, 1040.01, 5.0)  # the first support after the step: (965, 1005]

    def support_eq(ti: float) -> float:
        before = max(min(1000.0, ti) - (ti - 40.0), 0.0)
        return math.sqrt((before * 0.02**2 + (40.0 - before) * 0.04**2) / 40.0)

    times = np.concatenate([np.arange(900.0, 1000.01, 5.0), t])
    b = np.array([support_eq(x) for x in times])
    sd = np.full(b.shape, 1e-4)
    eq, eq_sd, cover = band_equivalent_m(times, b, sd, np.full(b.shape, 40.0), 1040.0,
                                         np.array([80.0, 40.0, 120.0]))
    assert eq[0] == pytest.approx(math.sqrt((0.02**2 + 0.04**2) / 2), rel=1e-9)
    assert eq[1] == pytest.approx(0.04, rel=1e-9)
    assert eq[2] == pytest.approx(math.sqrt((2 * 0.02**2 + 0.04**2) / 3), rel=1e-9)
    assert np.all(cover == 1.0)
    # two independent tiles of 40 s in 80 s: the mean square's sd is that of one over sqrt(2)
    v = [4 * 0.02**2 * 1e-8 + 4e-16, 4 * 0.04**2 * 1e-8 + 4e-16]
    ms = eq[0] ** 2
    assert eq_sd[0] == pytest.approx(math.sqrt(ms + math.sqrt(sum(v) / 4)) - eq[0], rel=1e-6)
    # a start: only the samples since 1005 s; the first stands for its own support (965,
    # 1000] (data its fit saw), and for the time before it only while the deck was observed
    first = support_eq(1005.0)
    for observed_s, known in ((math.inf, 75.0), (950.0, 80.0)):
        eq, _, cover = band_equivalent_m(t, b[-t.size:], sd[-t.size:], np.full(t.size, 40.0),
                                         1040.0, np.array([80.0]), observed_since_s=observed_s)
        want = (40 * 0.04**2 + (known - 40) * first**2) / known
        assert eq[0] == pytest.approx(math.sqrt(want), rel=1e-9)
        assert cover[0] == pytest.approx(known / 80.0)
