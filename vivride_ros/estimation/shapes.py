"""The measured deflection shapes of one tracker update, batched over frequencies (issue 24).

A sensor's complex displacement amplitude at a frequency ``f`` is the windowed DTFT of its
detrended, Hann-windowed window ``x_j`` (``j = 0 .. n-1`` at the decimated rate ``fs``)::

    c(f) = scale * sum_j x_j exp(-2 pi i f j / fs)

referred to absolute time zero (``exp(-2 pi i f t_first)``), corrected for the block mean's gain
(:func:`~vivride_ros.estimation.spectrum.block_mean_gain`) and turned from acceleration into
displacement (``/ (2 pi f)^2``). An update asks for it at ~5-11 frequencies (its peaks, the guard
band's, the tracks' history references): one matrix product of the rows (sensors x samples) with
the kernels (samples x frequencies) instead of one matrix-vector product each, and each kernel as
the outer product of a coarse and a fine factor, ``exp(-2 pi i f (a B + b) / fs) = exp(-2 pi i f a
B / fs) exp(-2 pi i f b / fs)`` with ``B = ceil(sqrt(n))`` (``2 sqrt(n)`` complex exponentials
per frequency instead of ``n``: the exponentials were ~3/4 of a new frequency's cost).

Accuracy: the two forms differ by the rounding of the phase argument (``2 pi f j / fs``, up to
~1e3 rad over a 90 s window, so ~1e-13 rad absolute in either form) and the order of the sums:
~1e-12 relative in each amplitude (measured 6e-13 on 16 x 1800 rows; the tests hold the old
per-frequency form to 1e-10).

**Phase convention.** The sensors' phases of a shape (:func:`reference_phases`) are referred
to the reference sensor (the largest amplitude), whose own phase is 0 by construction: computed
as ``angle(c conj(c))`` it was a rounding residue (~1e-18 rad) whose value depended on the order
of the sums.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from vivride_ros.estimation.spectrum import FloatArray, block_mean_gain

ComplexArray = NDArray[np.complex128]


def dtft_kernels(frequency_hz: FloatArray, n_samples: int, fs_hz: float) -> ComplexArray:
    """``exp(-2 pi i f_k j / fs_hz)`` for the samples ``j = 0 .. n_samples - 1`` (rows) and the
    frequencies ``f_k`` (Hz, columns): an ``(n_samples, K)`` C-contiguous matrix, each column the
    outer product of a coarse factor (steps of ``B = ceil(sqrt(n_samples))`` samples) and a fine
    one (``B`` single steps), see the module docstring. ``fs_hz``: the samples' rate, Hz."""
    f = np.asarray(frequency_hz, dtype=float).reshape(-1)
    if n_samples <= 0:
        return np.zeros((0, f.size), dtype=complex)
    fine_n = math.isqrt(n_samples - 1) + 1  # ceil(sqrt(n)): fine_n ** 2 >= n_samples
    coarse_n = -(-n_samples // fine_n)
    w = (-2j * np.pi / fs_hz) * f  # rad per sample, times i
    fine = np.exp(np.arange(fine_n)[:, None] * w[None, :])
    coarse = np.exp((fine_n * np.arange(coarse_n))[:, None] * w[None, :])
    return (coarse[:, None, :] * fine[None, :, :]).reshape(coarse_n * fine_n, f.size)[:n_samples]


def windowed_dtfts(rows: ComplexArray, kernels: ComplexArray, scale: float) -> ComplexArray:
    """The windowed DTFTs ``(m, K)`` of the windowed rows ``rows`` (``(m, n)``, complex, as
    :func:`~vivride_ros.estimation.spectrum.windowed_rows` gives them, cast once per update) at
    the frequencies of ``kernels`` (:func:`dtft_kernels`), times their amplitude ``scale`` (2 / the
    window's sum): amplitudes in the rows' units."""
    return (rows @ kernels) * scale


def block_mean_gains(frequency_hz: FloatArray, rates: list[tuple[float, int]]) -> FloatArray:
    """The block mean's amplitude gain ``(len(rates), K)`` at each frequency (Hz) for each
    (raw rate, Hz; decimation factor) of ``rates``
    (:func:`~vivride_ros.estimation.spectrum.block_mean_gain`)."""
    f = np.asarray(frequency_hz, dtype=float).reshape(-1)
    return np.array([block_mean_gain(f, fs, factor) for fs, factor in rates],
                    dtype=float).reshape(len(rates), f.size)


def displacement_shapes(dtfts: ComplexArray, t_first_s: FloatArray, gains: FloatArray,
                        frequency_hz: FloatArray) -> ComplexArray:
    """Every sensor's complex displacement amplitude, m, ``(K, m)`` (one contiguous row per
    frequency), from the windowed DTFTs of acceleration ``dtfts`` (``(m, K)``, m/s^2), the
    windows' first sample times ``t_first_s`` (s: the phase referred to absolute time zero), the
    block-mean gains ``gains`` (``(m, K)``) and the frequencies ``frequency_hz`` (``K``, Hz)."""
    f = np.asarray(frequency_hz, dtype=float).reshape(-1)
    t = np.asarray(t_first_s, dtype=float).reshape(-1)
    out = dtfts * np.exp((-2j * np.pi * f)[None, :] * t[:, None]) / gains \
        / ((2.0 * np.pi * f) ** 2)[None, :]
    return np.ascontiguousarray(out.T)


def reference_phases(c: ComplexArray) -> tuple[int, FloatArray]:
    """(the reference sensor: the largest finite amplitude; each sensor's phase against it, rad)
    of one shape ``c`` (complex, NaN: measured nothing). The reference's own phase is exactly 0
    (the convention, not a computed residue); all phases 0 when the reference's amplitude is 0."""
    amp = np.abs(c)
    ref = int(np.argmax(amp))
    if math.isnan(amp[ref]):  # (np.argmax stops at the first NaN)
        ref = int(np.argmax(np.where(np.isnan(amp), -np.inf, amp)))
    c_ref = c[ref]
    if not abs(c_ref) > 0:
        return ref, np.zeros(len(c))
    phase = np.angle(c * np.conj(c_ref))
    phase[ref] = 0.0
    return ref, phase
