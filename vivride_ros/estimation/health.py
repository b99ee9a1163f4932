"""Which sensors are evidence (issue 20): dead, stuck and misread sensors are missing data.

A sensor whose window says nothing about the deck (no samples, one value repeated, the wrong
axis, clipped beyond use) is *out of the evidence*: it is left out of the spectra, of the
amplitude of now and of the observability (:mod:`~vivride_ros.estimation.observability`), so a
mode it alone would see is unobserved, never quiet. Reasons, as
:attr:`~vivride_ros.estimation.tracker.SensorHealth.evidence` names them:

* ``stale``: no samples for ``stale_timeout_s``; ``filling``: fresh samples, the window not yet
  full (``min_fill``; these still feed the safety path, which decides restrictions only);
* ``constant``: the whole window is one value; ``stuck``: its newest ``stale_timeout_s`` are
  (:func:`constant_tail`; a sensor that keeps publishing one value delivers no news, like one
  that stopped);
* ``misread``: its vertical axis fails the gravity check (:mod:`~vivride_ros.estimation.gravity`);
* ``saturated``: clipped beyond use (its amplitude only a lower bound; flagged by the saturation
  handling through ``SensorHealth.saturated_beyond_use``);
* ``recovering``: one of the four above held within the last window (``window_s``): the window
  still holds the flagged samples, so the sensor is evidence again only when they have left it
  (:class:`EvidenceGate`);
* ``faulty``: a diagnosed sign or scale fault (:class:`~vivride_ros.estimation.modeshape.
  SensorFaultEvidence`): it stays in the estimate (the modal fit leaves it out of the shape and
  floor as before, and its diagnosis can clear) but observes no mode.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

#: Reasons that take a sensor out of the spectra and the safety path and start its probation.
FLAGS = ("constant", "stuck", "misread", "saturated")
#: Fewest samples for the stuck test (fewer: not judged).
MIN_TAIL_SAMPLES = 8


def constant_tail(x: NDArray[np.float64], n: int) -> bool:
    """Whether the newest ``n`` samples of ``x`` (at least :data:`MIN_TAIL_SAMPLES`, and ``x``
    holds them) are one value, within ``1e-12`` of its magnitude (the whole window's test)."""
    n = max(int(n), MIN_TAIL_SAMPLES)
    if len(x) < n:
        return False
    tail = x[-n:]
    lo, hi = float(tail.min()), float(tail.max())
    return hi - lo <= 1e-12 * max(abs(hi), 1.0)


def constant_tails(xs: Sequence[NDArray[np.float64]], ns: Sequence[int]) -> list[bool]:
    """:func:`constant_tail` of each ``(xs[i], ns[i])``; the tails of one length at once (a row's
    min and max are its own: the same results)."""
    out = [False] * len(xs)
    groups: dict[int, list[int]] = {}
    for i, (x, n) in enumerate(zip(xs, ns)):
        n = max(int(n), MIN_TAIL_SAMPLES)
        if len(x) >= n:
            groups.setdefault(n, []).append(i)
    for n, idx in groups.items():
        rows = np.stack([xs[i][-n:] for i in idx])
        lo, hi = rows.min(axis=1), rows.max(axis=1)
        flat = hi - lo <= 1e-12 * np.maximum(np.abs(hi), 1.0)
        for i, f in zip(idx, flat.tolist()):
            out[i] = f
    return out


class EvidenceGate:
    """The probation of sensors after a flag: a sensor flagged (:data:`FLAGS`) at an update stays
    out of the evidence until ``probation_s`` (the analysis window) has passed since the last
    update that flagged it. Bounded: one time per configured sensor."""

    def __init__(self, sensor_ids: Iterable[str], probation_s: float) -> None:
        self.probation_s = float(probation_s)
        self._flagged_s: dict[str, float] = {sid: -np.inf for sid in sensor_ids}

    def judge(self, sensor_id: str, now_s: float, flag: str) -> str:
        """The sensor's reason to be out of the evidence from its ``flag`` at ``now_s`` ('' when
        none): the flag itself, ``recovering`` while on probation, else ''."""
        if flag:
            self._flagged_s[sensor_id] = now_s
            return flag
        last = self._flagged_s.get(sensor_id, -np.inf)
        if now_s < last:  # time went back: the flag's time is in the future; start afresh
            self._flagged_s[sensor_id] = -np.inf
            return ""
        return "recovering" if now_s - last < self.probation_s else ""

    def remaining_s(self, sensor_id: str, now_s: float) -> float:
        """Seconds of probation left at ``now_s`` (0 when none)."""
        return max(0.0, self.probation_s - (now_s - self._flagged_s.get(sensor_id, -np.inf)))
