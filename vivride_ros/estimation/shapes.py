"""The measured deflection shapes of one tracker update, batched over frequencies (issue 24).

A sensor's complex displacement amplitude at a frequency ``f`` is the windowed DTFT of its
detrended, Hann-windowed window ``x_j`` (``j = 0 .. n-1`` at the decimated rate ``fs``)::

    c(f) = scale * sum_j x_j exp(-2 pi i f t_j),    t_j = j / fs

referred to absolute time zero (``exp(-2 pi i f t_first)``), corrected for the block mean's gain
(:func:`~vivride_ros.estimation.spectrum.block_mean_gain`) and turned from acceleration into
displacement (``/ (2 pi f)^2``). An update asks for it at ~5-11 frequencies (its peaks, the guard
band's, the tracks' history references): one matrix product of the rows (sensors x samples) with
the kernels (frequencies x samples) instead of one matrix-vector product each.

The kernels are the outer products of a coarse and a fine factor (:func:`dtft_kernels`,
``exp(-2 pi i f (a B + b) / fs) = exp(-2 pi i f a B / fs) exp(-2 pi i f b / fs)``, ``2 sqrt(n)``
complex exponentials per frequency instead of ``n``; :class:`DtftKernels` keeps them from one
update to the next, since a track's history reference frequency is fixed over its segment). Their
arguments round differently from the per-frequency form's ``np.exp((-2 pi i f) t_j)``: each kernel
value moves by ~``|2 pi f t_j|`` x 2.2e-16 rad (~1e-12 rad at most over a 200 s window at 5 Hz),
so the amplitudes move by ~1e-12 relative and a sensor's phase by ~1e-12 rad absolute. That is
inside the rule for angles (the lead's decision, issue 24: phases are judged absolutely, at 1e-10
rad; ``bench/bench_worker.py --phase-abs-tol 1e-10``): near 0 rad a phase's relative error is
meaningless. Measured in ``docs/performance.md``.

**Phase convention.** The sensors' phases of a shape (:func:`reference_phases`) are referred
to the reference sensor (the largest amplitude), whose own phase is 0 by construction: computed
as ``angle(c conj(c))`` it was a rounding residue (~1e-18 rad) whose value depended on the order
of the sums.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from vivride_ros.estimation.spectrum import FloatArray, argmax_measured, block_mean_gain

ComplexArray = NDArray[np.complex128]


def dtft_kernels(frequency_hz: FloatArray, n_samples: int, fs_hz: float) -> ComplexArray:
    """``exp(-2 pi i f_k t_j)`` for the frequencies ``f_k`` (Hz, rows) and the sample times
    ``t_j = j / fs_hz`` (``j = 0 .. n_samples - 1``, columns): a ``(K, n_samples)`` matrix. With
    ``B = ceil(sqrt(n_samples))`` and ``j = a B + b`` each value is the product of a coarse
    factor ``exp(-2 pi i f_k a B / fs)`` and a fine one ``exp(-2 pi i f_k b / fs)``: ``2 B``
    exponentials per frequency (within ~``|2 pi f t_j|`` x 2.2e-16 of ``np.exp`` of the product's
    argument, the arguments' own rounding)."""
    f = np.asarray(frequency_hz, dtype=float).reshape(-1)
    if n_samples <= 0:
        return np.ones((f.size, 0), dtype=complex)
    fine_n = math.isqrt(n_samples - 1) + 1  # ceil(sqrt(n)): fine_n ** 2 >= n_samples
    coarse_n = -(-n_samples // fine_n)
    w = (-2j * np.pi / fs_hz) * f  # (K,): the phase step per sample, rad
    fine = np.exp(w[:, None] * np.arange(fine_n)[None, :])  # (K, B)
    coarse = np.exp(w[:, None] * (fine_n * np.arange(coarse_n))[None, :])  # (K, ceil(n / B))
    out = (coarse[:, :, None] * fine[:, None, :]).reshape(f.size, coarse_n * fine_n)
    return np.ascontiguousarray(out[:, :n_samples])


class DtftKernels:
    """:func:`dtft_kernels` by (frequency, samples, rate), kept from the last update to this one
    (:meth:`roll` at each update's end; bounded: two updates' frequencies)."""

    def __init__(self) -> None:
        self._now: dict[tuple[float, int, float], np.ndarray] = {}
        self._last: dict[tuple[float, int, float], np.ndarray] = {}

    def matrix(self, frequency_hz: list[float], n_samples: int, fs_hz: float) -> ComplexArray:
        """The ``(K, n_samples)`` kernels of ``frequency_hz`` (Hz) at ``n_samples`` samples of
        rate ``fs_hz``: the kept rows, the others computed together."""
        rows: list[np.ndarray | None] = []
        missing = []
        for f in frequency_hz:
            key = (f, n_samples, fs_hz)
            row = self._now.get(key)
            if row is None:
                row = self._last.get(key)
                if row is not None:
                    self._now[key] = row
            if row is None:
                missing.append(len(rows))
            rows.append(row)
        if missing:
            new = dtft_kernels([frequency_hz[i] for i in missing], n_samples, fs_hz)
            for i, row in zip(missing, new):
                rows[i] = self._now[(frequency_hz[i], n_samples, fs_hz)] = row
            if len(missing) == len(rows):
                return new
        return np.stack(rows)  # type: ignore[arg-type]

    def roll(self) -> None:
        """An update ended: what it asked for is kept for the next one, the rest dropped."""
        self._last, self._now = self._now, {}


def windowed_dtfts(rows: ComplexArray, kernels: ComplexArray, scale: float) -> ComplexArray:
    """The windowed DTFTs ``(m, K)`` of the windowed rows ``rows`` (``(m, n)``, complex, as
    :func:`~vivride_ros.estimation.spectrum.windowed_rows` gives them, cast once per update) at
    the frequencies of ``kernels`` (``(K, n)``, :func:`dtft_kernels`), times their amplitude
    ``scale`` (2 / the window's sum): amplitudes in the rows' units."""
    return (rows @ kernels.T) * scale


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
    ref = argmax_measured(np.abs(c))
    c_ref = c[ref]
    if not abs(c_ref) > 0:
        return ref, np.zeros(len(c))
    phase = np.angle(c * np.conj(c_ref))
    phase[ref] = 0.0
    return ref, phase
