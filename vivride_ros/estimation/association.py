"""Peak-to-track association and the tracks' scalar Kalman filters
(:class:`~vivride_ros.estimation.tracker.VivTracker`, step 5 of an update).

Each track carries its frequency and amplitude as scalar random-walk Kalman filters (the state
and its variance); between updates the variances grow by the process noise
(:func:`predict_variance`), an observation updates them (:func:`kalman_update`). A peak is
associated with a track by frequency: a pair is allowed when their distance is within the gate
``max(min_gate_hz, 3 sqrt(var_track + std_peak^2))`` (three sigma of the innovation, never
below the configured gate), and the allowed pairs are taken nearest first, each track and each
peak at most once (:func:`associate`: greedy nearest-neighbour, ties by the older track).

Pure functions of arrays: no state.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

#: The association gate in innovation sigmas.
GATE_SIGMAS = 3.0


def predict_variance(variance: float, process_std_per_sqrt_s: float, dt_s: float) -> float:
    """A random walk's variance ``dt_s`` later: ``variance + q^2 dt`` (``q`` per sqrt(s))."""
    return variance + process_std_per_sqrt_s**2 * dt_s


def kalman_update(x: float, variance: float, z: float, z_variance: float
                  ) -> tuple[float, float]:
    """A scalar Kalman update of the state ``x`` (its ``variance``) by the measurement ``z``
    (its ``z_variance``): ``(x + k (z - x), variance (1 - k))`` with the gain ``k = variance /
    (variance + z_variance)``; with both variances 0 the gain is 1 (the measurement)."""
    total = variance + z_variance
    k = variance / total if total > 0 else 1.0
    return x + k * (z - x), variance * (1.0 - k)


def associate(track_f_hz: ArrayLike, track_var_hz2: ArrayLike, track_ids: ArrayLike,
              peak_f_hz: ArrayLike, peak_std_hz: ArrayLike, min_gate_hz: float
              ) -> list[tuple[int, int]]:
    """The (track, peak) index pairs associated (module docstring): every pair within its gate,
    taken by increasing distance (then track id, track index, peak index), each track and peak
    at most once. Tracks' frequencies ``track_f_hz`` with variances ``track_var_hz2`` and ids
    ``track_ids``; peaks' frequencies ``peak_f_hz`` with 1-sigma ``peak_std_hz``, Hz.

    The gates and distances of all pairs are one array expression; the greedy assignment is a
    loop over the allowed pairs (at most ``tracks x peaks``, a few dozen)."""
    tf = np.asarray(track_f_hz, dtype=float)
    pf = np.asarray(peak_f_hz, dtype=float)
    if tf.size == 0 or pf.size == 0:
        return []
    d = np.abs(pf[None, :] - tf[:, None])
    # (fmax: a NaN sigma leaves the configured gate, as Python's max(gate, nan) did)
    gate = np.fmax(min_gate_hz, GATE_SIGMAS * np.sqrt(
        np.asarray(track_var_hz2, dtype=float)[:, None]
        + np.asarray(peak_std_hz, dtype=float)[None, :] ** 2))
    i, j = np.nonzero(d <= gate)
    if i.size == 0:
        return []
    ids = np.asarray(track_ids)[i]
    order = np.lexsort((j, i, ids, d[i, j]))
    used_t: set[int] = set()
    used_p: set[int] = set()
    out: list[tuple[int, int]] = []
    for a, b in zip(i[order].tolist(), j[order].tolist()):
        if a in used_t or b in used_p:
            continue
        used_t.add(a)
        used_p.add(b)
        out.append((a, b))
    return out
