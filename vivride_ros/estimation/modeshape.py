"""Antinode displacement amplitude from several sensors by least squares on a mode shape.

For a standing-wave mode ``w(x, t) = Re{q e^{i omega t}} psi(x)`` the complex harmonic
amplitude measured at sensor ``s`` is ``c_s = q psi(x_s) + noise``. The least-squares modal
coordinate is ``q = sum psi_s c_s / sum psi_s^2`` (complex; phases referenced to absolute time),
with ``std(q) = sigma / sqrt(sum psi_s^2)`` for equal per-sensor noise ``sigma``, and the antinode
amplitude is ``|q| max|psi|``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vivride_ros.estimation.spectrum import FloatArray

#: Sensors whose |psi| is below this fraction of the antinode carry no information (nodes).
MIN_SHAPE_FRACTION = 0.05


@dataclass(frozen=True)
class Mode:
    """A vertical bridge mode: natural frequency, Hz, and shape ``psi(x_m)`` (normalised).

    ``antinode_value`` is ``max |psi|`` over the deck (1 for a unit-normalised shape).
    """

    frequency_hz: float
    shape: Callable[[float], float]
    antinode_value: float = 1.0


def as_mode(obj: Any) -> Mode:
    """Accept a :class:`Mode`, any object with ``frequency_hz`` and ``shape``, or a tuple.

    Shapes are assumed normalised to ``max |psi| = 1`` unless the object has ``antinode_value``.
    """
    if isinstance(obj, Mode):
        return obj
    if isinstance(obj, tuple) and len(obj) in (2, 3):
        f, shape = obj[0], obj[1]
        anti = obj[2] if len(obj) == 3 else 1.0
    else:
        try:
            f, shape = obj.frequency_hz, obj.shape
        except AttributeError:
            raise ValueError(
                f"mode {obj!r} must have frequency_hz and shape(x_m), or be a tuple "
                "(frequency_hz, shape[, antinode_value])"
            ) from None
        anti = getattr(obj, "antinode_value", 1.0)
    f = float(f)
    if not (math.isfinite(f) and f > 0):
        raise ValueError(f"mode frequency_hz must be finite and > 0, got {f!r}")
    if not callable(shape):
        raise ValueError(f"mode shape must be callable shape(x_m) -> psi, got {shape!r}")
    anti = float(anti)
    if not anti > 0:
        raise ValueError(f"mode antinode_value must be > 0, got {anti!r}")
    return Mode(f, shape, anti)


def match_mode(frequency_hz: float, modes: Sequence[Mode], rel_tol: float) -> int:
    """Index of the mode nearest ``frequency_hz`` within ``rel_tol`` (relative), else -1."""
    best, best_d = -1, math.inf
    for i, m in enumerate(modes):
        d = abs(frequency_hz - m.frequency_hz)
        if d <= rel_tol * m.frequency_hz and d < best_d:
            best, best_d = i, d
    return best


@dataclass(frozen=True)
class ModalAmplitude:
    """Result of :func:`antinode_amplitude`: amplitude and 1-sigma at the antinode, and the
    number of sensors that carried the estimate (``used``)."""

    amplitude: float
    amplitude_std: float
    used: int


def antinode_amplitude(
    complex_amplitude: np.ndarray, noise_std: FloatArray, psi: FloatArray, antinode_value: float
) -> ModalAmplitude | None:
    """Weighted least-squares modal amplitude at the antinode.

    Args:
        complex_amplitude: per-sensor complex harmonic amplitudes (same time reference).
        noise_std: per-sensor 1-sigma noise of the amplitude (same units).
        psi: mode-shape values at the sensors.
        antinode_value: ``max |psi|``.

    Returns ``None`` when no sensor is away from a node (``|psi| < 5 %`` of the antinode).
    Weights ``1 / sigma_s^2``: ``q = sum(w psi c) / sum(w psi^2)``, ``var q = 1 / sum(w psi^2)``.
    """
    c = np.asarray(complex_amplitude, dtype=complex)
    s = np.maximum(np.asarray(noise_std, dtype=float), 1e-300)
    p = np.asarray(psi, dtype=float)
    use = np.isfinite(p) & (np.abs(p) >= MIN_SHAPE_FRACTION * antinode_value)
    if not use.any():
        return None
    w = 1.0 / s[use] ** 2
    den = float(np.sum(w * p[use] ** 2))
    q = complex(np.sum(w * p[use] * c[use]) / den)
    return ModalAmplitude(abs(q) * antinode_value, antinode_value / math.sqrt(den), int(use.sum()))
