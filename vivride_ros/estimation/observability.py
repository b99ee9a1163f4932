"""Which bridge modes the healthy sensors can see (issue 20): per-mode observability.

A sensor at chainage ``x`` measures mode ``j`` as ``psi_j(x) q_j``: its share of the antinode's
motion is the *shape fraction* ``phi_ij = |psi_j(x_i)| / max|psi_j|`` (1 at an antinode, 0 at a
node). A mode is **observed** when some sensor that is healthy evidence now (a full, fresh
window; not constant, stuck, misread, saturated beyond use or diagnosed faulty: see
:class:`~vivride_ros.estimation.tracker.SensorHealth`) has ``phi_ij >= minimum``
(``estimator.observability_min``). A mode no healthy sensor observes is **unobserved**: the data
say nothing about it, so they cannot found "no VIV" for it, and the advisory cannot relax on
them (:mod:`vivride_ros.blind`).

The amplitude a sensor implies at the antinode is its own divided by ``phi_ij``, and so is its
noise: a sensor whose amplitude 1-sigma at ``f_j`` is ``sigma_i`` (m; the long window's noise
floor, :meth:`~vivride_ros.estimation.tracker.VivTracker.update`) sets a noise floor of
``sigma_i / phi_ij`` at the antinode (:func:`antinode_noise_floor_m`). The default minimum 0.3
bounds that amplification at 3.3x and keeps a sensor out of the last tenth of a half-wave around
a node, where the shape is least certain: ``|sin(k pi x / L)| < 0.3`` within 0.097 of a
half-wave of a node, where a node misplaced by 1 % of the span moves ``psi`` of the 8-half-wave
mode by up to 0.25. It is also :data:`~vivride_ros.estimation.modeshape.MIN_GAIN_SHAPE`, the
fraction from which the fault diagnosis takes a sensor to measure a mode, and the bound the
shipped sensors file was laid out to (``config/sensors.yaml``).

Pure numpy; work per update is one masked maximum over the (sensors x modes) matrix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from vivride_ros.estimation.modeshape import Mode, mode_label

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Default ``estimator.observability_min``: the shape fraction below which a sensor does not
#: observe a mode (see the module text for the choice).
DEFAULT_OBSERVABILITY_MIN = 0.3
#: Healthy sets whose best observers a layout keeps (then afresh).
MAX_HEALTHY_SETS = 64
#: Points per span at which a mode's antinode is looked for (the layout warning's hint).
ANTINODE_GRID = 2001


def shape_fractions(psi: FloatArray, antinode_value: FloatArray) -> FloatArray:
    """Shape fractions ``|psi_ij| / antinode_j`` (sensors x modes, dimensionless, in [0, 1] for a
    shape normalised to its antinode); non-finite values give 0 (the sensor sees nothing)."""
    psi = np.asarray(psi, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.abs(psi) / np.asarray(antinode_value, dtype=float)
    return np.where(np.isfinite(f), f, 0.0)


def best_observers(fractions: FloatArray, healthy: BoolArray) -> tuple[FloatArray, NDArray[np.intp]]:
    """Per mode, the largest shape fraction over the ``healthy`` sensors (0 when none) and that
    sensor's row (-1 when none is healthy). ``fractions`` is (sensors x modes)."""
    n_s, n_m = fractions.shape
    if n_s == 0 or not healthy.any():
        return np.zeros(n_m), np.full(n_m, -1, dtype=np.intp)
    masked = np.where(healthy[:, None], fractions, -1.0)
    idx = masked.argmax(axis=0)
    best = masked[idx, np.arange(n_m)]
    return np.maximum(best, 0.0), np.where(best >= 0.0, idx, -1)


def antinode_noise_floor_m(fractions: FloatArray, healthy: BoolArray,
                           sensor_sigma_m: FloatArray) -> FloatArray:
    """Per mode, the smallest noise floor at the antinode, m, that a healthy sensor implies:
    ``min_i sigma_ij / phi_ij`` over healthy sensors with ``phi_ij > 0`` (``sensor_sigma_m``:
    each sensor's amplitude 1-sigma at each mode's frequency, sensors x modes, m; NaN unknown).
    inf when no healthy sensor sees the mode at all; NaN when the noise of those that do is not
    known."""
    use = healthy[:, None] & (fractions > 0)
    if not fractions.shape[0]:
        return np.full(fractions.shape[1], np.inf)
    ratio = np.divide(sensor_sigma_m, fractions, out=np.full(fractions.shape, np.inf), where=use)
    known = np.where(np.isnan(ratio), np.inf, ratio).min(axis=0)
    return np.where(np.isinf(known) & use.any(axis=0), np.nan, known)


@dataclass(frozen=True)
class ModeObservability:
    """How one bridge mode in the estimator band is observed now.

    ``label``: the mode's name and frequency as the messages carry it (``"V8 0.328 Hz"``);
    ``fraction``: the largest shape fraction over the healthy sensors (0: none healthy);
    ``sensor_id``: that sensor ('' when none); ``noise_floor_m``: the noise floor it implies at
    the antinode, m (:func:`antinode_noise_floor_m`); ``observed``: ``fraction >= minimum``;
    ``restoring``: the configured sensors that are not healthy evidence now but would observe
    the mode if they were (empty for an observed mode; empty for an unobserved one: the layout
    cannot observe it at all).
    """

    mode_index: int
    label: str
    frequency_hz: float
    fraction: float
    sensor_id: str
    noise_floor_m: float
    observed: bool
    restoring: tuple[str, ...] = ()


@dataclass(frozen=True)
class ObservabilityLayout:
    """What :func:`observe` needs of the configuration, computed once: the sensor ids, the shape
    fractions of the modes of the band (sensors x band modes), which sensor could observe which
    (``fractions >= minimum``), and the band modes' indices, labels and ``(2 pi f)^2``; and the
    best observers per set of healthy sensors met so far (:meth:`best`, bounded)."""

    sensor_ids: tuple[str, ...]
    fractions: FloatArray
    could: BoolArray
    mode_index: tuple[int, ...]
    labels: tuple[str, ...]
    frequencies_hz: FloatArray
    omega2: FloatArray
    minimum: float
    _best: dict = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def build(cls, sensor_ids: Sequence[str], fractions: FloatArray, modes: Sequence[Mode],
              band_hz: tuple[float, float], minimum: float) -> ObservabilityLayout:
        """From all modes' fractions (sensors x modes) keep the modes of ``band_hz``."""
        cols = in_band(modes, band_hz)
        fr = np.ascontiguousarray(fractions[:, cols]) if cols else np.zeros((len(sensor_ids), 0))
        labels = mode_labels(modes)
        f = np.array([modes[j].frequency_hz for j in cols], dtype=float)
        return cls(tuple(sensor_ids), fr, fr >= minimum, tuple(cols),
                   tuple(labels[j] for j in cols), f, (2.0 * np.pi * f) ** 2, float(minimum))

    def best(self, healthy: tuple[bool, ...]) -> tuple[FloatArray, NDArray[np.intp], BoolArray, bool]:
        """:func:`best_observers` for the healthy set ``healthy`` (one flag per sensor), with
        which modes that observes and whether any is unobserved; kept per set (a function of
        the set: the sets met are few; at most :data:`MAX_HEALTHY_SETS`, then afresh)."""
        got = self._best.get(healthy)
        if got is None:
            mask = np.array(healthy, dtype=bool)
            best, idx = best_observers(self.fractions, mask)
            observed = (best >= self.minimum) & (idx >= 0)
            for a in (mask, best, idx, observed):
                a.flags.writeable = False
            if len(self._best) >= MAX_HEALTHY_SETS:
                self._best.clear()
            got = self._best[healthy] = (mask, best, idx, observed, not bool(observed.all()))
        return got


@dataclass(frozen=True)
class Observability:
    """Per-mode observability of one update (:func:`observe`): arrays over the band's modes
    (``fraction``, the best healthy ``sensor`` row or -1, ``observed``), the ``healthy`` mask over
    the sensors, the sensors' noise and the ``layout``; :attr:`noise_floor_m` and :attr:`modes`
    (objects) on demand."""

    layout: ObservabilityLayout
    healthy: BoolArray
    fraction: FloatArray
    sensor: NDArray[np.intp]
    observed: BoolArray
    blind: bool
    sensor_noise_ms2: FloatArray | None = None

    @cached_property
    def noise_floor_m(self) -> FloatArray:
        """Per mode, :func:`antinode_noise_floor_m` from the sensors' noise (NaN: not known)."""
        lay = self.layout
        if self.sensor_noise_ms2 is None:
            return np.full(len(lay.mode_index), math.nan)
        return antinode_noise_floor_m(lay.fractions, self.healthy,
                                      self.sensor_noise_ms2[:, None] / lay.omega2)

    @property
    def minimum(self) -> float:
        """The fraction a healthy sensor needs (``estimator.observability_min``)."""
        return self.layout.minimum

    @cached_property
    def modes(self) -> tuple[ModeObservability, ...]:
        """Every mode of the band as a :class:`ModeObservability`."""
        lay = self.layout
        ids = lay.sensor_ids
        floors = self.noise_floor_m
        out = []
        for k, j in enumerate(lay.mode_index):
            seen = bool(self.observed[k])
            restoring = () if seen else tuple(
                ids[i] for i in np.flatnonzero(lay.could[:, k] & ~self.healthy).tolist())
            i = int(self.sensor[k])
            out.append(ModeObservability(j, lay.labels[k], float(lay.frequencies_hz[k]),
                                         float(self.fraction[k]), ids[i] if i >= 0 else "",
                                         float(floors[k]), seen, restoring))
        return tuple(out)

    @property
    def unobserved(self) -> tuple[ModeObservability, ...]:
        """The modes of the band no healthy sensor observes."""
        return tuple(m for m in self.modes if not m.observed) if self.blind else ()

    def describe(self, why_out: dict[str, str] | None = None) -> str:
        """One sentence for /diagnostics: every unobserved mode, with the sensors that would
        restore it and (``why_out``: sensor id -> reason) why each is out; '' when none."""
        parts = []
        for m in self.unobserved:
            if not m.restoring:
                parts.append(f"{m.label} (no configured sensor observes it: a layout fault)")
                continue
            names = ", ".join(f"{s} ({why_out[s]})" if why_out and s in why_out else s
                              for s in m.restoring)
            parts.append(f"{m.label} (restored by {names})")
        if not parts:
            return ""
        return (f"blind: no healthy sensor observes {'; '.join(parts)} above "
                f"{self.minimum:g} of its antinode")

    def values(self) -> str:
        """Every mode's best fraction, sensor and antinode noise floor (the /diagnostics value),
        e.g. ``V8 0.328 Hz: 0.95 (deck_1, floor 0.41 mm)``."""
        lay = self.layout
        ids = lay.sensor_ids
        parts = []
        for label, fr, i, fl in zip(lay.labels, self.fraction.tolist(), self.sensor.tolist(),
                                    self.noise_floor_m.tolist()):
            floor = "?" if fl != fl else ("none" if fl == math.inf else f"{1e3 * fl:.2g} mm")
            parts.append(f"{label}: {fr:.2f} ({ids[i] if i >= 0 else 'no sensor'}, floor {floor})")
        return "; ".join(parts)


def mode_labels(modes: Sequence[Mode]) -> list[str]:
    """The messages' name of each mode: its bridge-file name and frequency (``"V8 0.328 Hz"``)."""
    return [f"{mode_label(modes, j)} {m.frequency_hz:.3f} Hz" for j, m in enumerate(modes)]


def in_band(modes: Sequence[Mode], band_hz: tuple[float, float]) -> list[int]:
    """Indices of the modes whose frequency lies in the estimator band (inclusive)."""
    lo, hi = band_hz
    return [j for j, m in enumerate(modes) if lo <= m.frequency_hz <= hi]


def observe(layout: ObservabilityLayout, healthy: Sequence[bool],
            sensor_noise_ms2: FloatArray | None = None) -> Observability:
    """The observability of the band's modes from the ``healthy`` sensors (one flag per sensor of
    the layout); ``sensor_noise_ms2``: each sensor's acceleration amplitude 1-sigma of the long
    window (m/s^2, NaN unknown; None: not known), divided by ``(2 pi f)^2`` per mode for
    :func:`antinode_noise_floor_m`. The best observers are kept per healthy set
    (:meth:`ObservabilityLayout.best`); the noise floors and per-mode objects are computed only
    when asked for."""
    mask, best, idx, observed, blind = layout.best(tuple(healthy))
    return Observability(layout, mask, best, idx, observed, blind, sensor_noise_ms2)


def antinode_position_m(mode: Mode, length_m: float) -> tuple[float, float]:
    """Where along ``[0, length_m]`` the mode's shape is largest (the first such point of a grid
    of :data:`ANTINODE_GRID`), m, and its fraction there."""
    x = np.linspace(0.0, length_m, ANTINODE_GRID)
    v = np.abs(np.array([float(mode.shape(float(xi))) for xi in x])) / mode.antinode_value
    i = int(np.argmax(v))
    return float(x[i]), float(v[i])


def layout_warnings(sensor_ids: Sequence[str], x_m: Sequence[float], modes: Sequence[Mode],
                    band_hz: tuple[float, float], minimum: float,
                    length_m: float | None = None) -> list[str]:
    """The startup check: one warning per mode of the band that the configured layout leaves
    unobserved even with every sensor healthy (a layout fault), naming the mode, the best sensor
    and a chainage that would observe it (its antinode; ``length_m``: the span, default the
    farthest of the modes' spans and sensors)."""
    if not modes or not sensor_ids:
        return []
    psi = np.array([[float(m.shape(float(x))) for m in modes] for x in x_m], dtype=float)
    fr = shape_fractions(psi, np.array([m.antinode_value for m in modes]))
    labels = mode_labels(modes)
    span = length_m or max([m.length_m for m in modes] + [float(max(x_m))])
    out = []
    for j in in_band(modes, band_hz):
        i = int(np.argmax(fr[:, j]))
        if fr[i, j] >= minimum:
            continue
        x_best, at = antinode_position_m(modes[j], span) if span > 0 else (math.nan, 0.0)
        where = (f"; a sensor near x = {x_best:.1f} m (|psi| {at:.2f} of the antinode) would"
                 if math.isfinite(x_best) and at >= minimum else "")
        out.append(f"sensors_file: no sensor observes {labels[j]} above "
                   f"estimator.observability_min {minimum:g} of its antinode (best: "
                   f"{sensor_ids[i]} at {fr[i, j]:.2f}): the node is blind to it with every "
                   f"sensor healthy, and never relaxes to NORMAL on evidence about it{where}")
    return out
