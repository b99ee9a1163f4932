"""The measured deflection shapes of one tracker update, batched over frequencies (issue 24).

A sensor's complex displacement amplitude at a frequency ``f`` is the windowed DTFT of its
detrended, Hann-windowed window ``x_j`` (``j = 0 .. n-1`` at the decimated rate ``fs``)::

    c(f) = scale * sum_j x_j exp(-2 pi i f t_j),    t_j = j / fs

referred to absolute time zero (``exp(-2 pi i f t_first)``), corrected for the block mean's gain
(:func:`~vivride_ros.estimation.spectrum.block_mean_gain`) and turned from acceleration into
displacement (``/ (2 pi f)^2``). An update asks for it at ~5-11 frequencies (its peaks, the guard
band's, the tracks' history references): one matrix product of the rows (sensors x samples) with
the kernels (frequencies x samples) instead of one matrix-vector product each.

The kernels are the per-frequency form's values to the bit (``np.exp`` of ``(-2 pi i f) t_j``,
the same arguments; :class:`DtftKernels` keeps them from one update to the next, since a track's
history reference frequency is fixed over its segment), so the shapes differ from that form by
the order of the matrix product's sums only (~1e-16 relative). Kernels as the outer product of
coarse and fine factors (``exp(-2 pi i f (a B + b) / fs)``, ``2 sqrt(n)`` exponentials per
frequency instead of ``n``) were measured too (``docs/performance.md``): 4x cheaper, but their
arguments round differently (~1e-12 rad over a 90-200 s window), which moves a sensor's phase
near the reference's (7e-4 rad) by more than 1e-9 of itself.

**Phase convention.** The sensors' phases of a shape (:func:`reference_phases`) are referred
to the reference sensor (the largest amplitude), whose own phase is 0 by construction: computed
as ``angle(c conj(c))`` it was a rounding residue (~1e-18 rad) whose value depended on the order
of the sums.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vivride_ros.estimation.spectrum import FloatArray, argmax_measured, block_mean_gain

ComplexArray = NDArray[np.complex128]


def dtft_kernels(frequency_hz: FloatArray, n_samples: int, fs_hz: float) -> ComplexArray:
    """``exp(-2 pi i f_k t_j)`` for the frequencies ``f_k`` (Hz, rows) and the sample times
    ``t_j = j / fs_hz`` (``j = 0 .. n_samples - 1``, columns): a ``(K, n_samples)`` matrix, each
    row ``np.exp((-2 pi i f_k) t)`` as one frequency's kernel alone (the same values)."""
    f = np.asarray(frequency_hz, dtype=float).reshape(-1)
    times = np.arange(n_samples) / fs_hz
    return np.exp((-2j * np.pi * f)[:, None] * times[None, :])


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
