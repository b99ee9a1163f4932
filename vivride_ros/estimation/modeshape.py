"""Antinode displacement amplitude from several sensors, checked against the bridge model.

For a standing-wave mode ``w(x, t) = Re{q e^{i omega t}} psi(x)`` the complex harmonic
amplitude measured at sensor ``s`` is ``c_s = q psi(x_s) + noise``. The vector ``c`` over the
sensors is the measured *operational deflection shape* (ODS) at that frequency. The weighted
least-squares modal coordinate is ``q = sum w_s psi_s c_s / sum w_s psi_s^2`` (``w_s = 1 /
sigma_s^2``; complex, phases referenced to one absolute time), ``std(q) = 1 / sqrt(sum w_s
psi_s^2)``, and the antinode amplitude is ``|q| max|psi|``. That is right when the shape is right.
:func:`modal_fit` therefore also checks the shape against the data and bounds the amplitude:

* **Floor.** Shapes are normalised to ``max |psi| = 1``, so the antinode amplitude is never less
  than the largest amplitude measured at any sensor, ``max_s |c_s|``. The amplitude returned is
  never below it, and its 1-sigma never below that sensor's noise (so ``A + k sigma >= floor +
  k sigma_floor`` for every ``k >= 0``).
* **MAC.** The modal assurance criterion of the ODS against a configured shape
  (Allemang & Brown 1982), ``MAC = |psi^T c|^2 / ((psi^T psi)(c^H c))``, 1 for a perfect fit, for
  the frequency-matched mode and for every configured mode near the frequency (the best match
  is reported).
* **Noise.** For ``c = q psi + n`` with independent complex noise of per-component variance
  ``sigma_s^2``, ``1 - MAC = |P_perp c|^2 / |c|^2`` and ``E|P_perp n|^2 = 2 sum sigma_s^2 (1 -
  psi_s^2 / |psi|^2)``: a MAC from noisy amplitudes is biased low by at most
  ``D = 2 sum sigma_s^2 / sum |c_s|^2`` (the inverse of the aggregate SNR). The shape is only
  *checked* when ``D <= NOISE_DEFICIT_MAX`` (aggregate SNR >= 20 dB) and at least
  ``MIN_CHECK_SENSORS`` sensors are in use; then noise alone costs a right shape less than
  ``D`` of MAC on average and, for 2 to 10 sensors of equal noise, ``1 - MAC < 0.047`` with
  probability 1 - 1e-4 (``1 - MAC`` is about ``D / (2n)`` times a chi-square with ``2(n - 1)``
  degrees of freedom; the worst case is n = 2), far from the 0.9 warning. Below that SNR the MAC
  is NaN: nothing is claimed either way.
* **Residual.** ``chi2 / dof`` of the weighted fit on the matched mode, ``sum |c_s - q psi_s|^2
  / (2 sigma_s^2) / (n - 1)``: about 1 when the misfit is what the noise explains, >> 1 when the
  shape does not fit (with the SNR of a VIV even a percent of model error is >> 1).
* **When the shape does not fit** (checked and ``MAC < mac_warn``) the amplitude is the
  conservative one, taken as the largest of the explanations that fit the data
  (``MAC >= MAC_GOOD`` without one sensor, another configured mode near the frequency with
  ``MAC >= mac_warn``, or the best-fitting standing wave within one half-wave over the span of
  the matched mode's wavelength if ``MAC >= MAC_GOOD``, :class:`WaveFamily`) and the floor; when it rests
  on such an explanation, the part of it that no sensor measured directly (``A - floor``) is
  added to its 1-sigma as model uncertainty. With no explanation it is the floor with its
  uncertainty. The floor alone is the amplitude of the best-placed sensor, less than the
  antinode's unless a sensor sits on it; the standing wave reaches the antinode when the
  configured shape is wrong but its wavelength nearly right (a finite-element table of the
  wrong length, say).
* **Sensor faults.** With at least ``MIN_FAULT_SENSORS + 1`` sensors, each sensor's gain
  ``g_s = c_s / (q_{-s} psi_s)`` against the fit of the others is measured whenever those others
  fit (``MAC >= MAC_GOOD``): ``g = -1`` is a sign inversion, a real ``g`` far from 1 a scale
  error. :class:`SensorFaultEvidence` accumulates gains over tracks and time and names a sensor
  only when they agree.

References: Allemang, R. J., Brown, D. L. (1982). A correlation coefficient for modal vector
analysis. Proc. 1st IMAC, 110-116. Pastor, M., Binda, M., Harcarik, T. (2012). Modal assurance
criterion. Procedia Engineering 48, 543-548.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vivride_ros.estimation.spectrum import FloatArray, median

ComplexArray = NDArray[np.complex128]

#: Sensors whose |psi| is below this fraction of the antinode carry no information (nodes).
MIN_SHAPE_FRACTION = 0.05
#: The shape is checked only when noise would cost a right shape at most this much MAC (``D``).
NOISE_DEFICIT_MAX = 0.01
#: Fewest sensors for a shape check (with one sensor every shape fits).
MIN_CHECK_SENSORS = 2
#: MAC at which a subset of the sensors, or a fault hypothesis, is taken to fit.
MAC_GOOD = 0.98
#: Sensors that must remain, and fit, for a single-sensor explanation or a gain measurement.
MIN_FAULT_SENSORS = 3
#: Shape value (fraction of the antinode) a sensor needs for its gain to be measured.
MIN_GAIN_SHAPE = 0.3
#: The others' prediction at a sensor must exceed its noise this many times to measure its gain.
MIN_GAIN_SNR = 20.0
#: A gain magnitude within [1 / SCALE_TOLERANCE, SCALE_TOLERANCE] counts as "scale right".
SCALE_TOLERANCE = 1.25
#: Fewest sensors for the standing-wave bound (a wave has two complex coefficients).
MIN_WAVE_SENSORS = 3
#: Wavenumbers tried in a :class:`WaveFamily`.
WAVE_POINTS = 241
#: Smallest ``det G / (G11 G22)`` at which the sensors tell a sine from a cosine.
WAVE_MIN_DET = 1e-3
#: Diagnoses a :class:`SensorFaultEvidence` keeps (sensors; beyond, the cache starts afresh).
MAX_DIAGNOSED = 1024
#: Without a configured mode shape the antinode amplitude is not measured: over the largest
#: sensor amplitude it is at most :func:`unshaped_ratio` with this probability, for sensors whose
#: phases along the unknown wave are spread uniformly (the one-sided 2-sigma coverage).
UNSHAPED_COVERAGE = 0.977
#: ... and its 1-sigma is the rest of the way to that bound over this many sigmas (the advisory's
#: default ``uncertainty_sigma``: amplitude + 2 sigma reaches the bound).
UNSHAPED_SIGMAS = 2.0
#: A frequency farther than this (relative) from every configured mode is of no configured mode:
#: three times the default matching tolerance, more than a frequency estimate's error and most
#: adjacent modes' spacing of a long-span deck (the shipped bridge's: 11-47 %).
UNMODELLED_REL_TOL = 0.15
#: Default thresholds (node parameters ``estimator.shape_mac_warn`` / ``shape_mac_error``).
DEFAULT_MAC_WARN = 0.9
DEFAULT_MAC_ERROR = 0.5


@dataclass(frozen=True)
class Mode:
    """A vertical bridge mode: natural frequency, Hz, and shape ``psi(x_m)`` (normalised).

    ``antinode_value`` is ``max |psi|`` over the deck (1 for a unit-normalised shape); ``name``
    as in the bridge file (empty: reported as ``mode <index>``); ``length_m`` the span the shape
    is defined on and ``half_waves`` its number of half-waves there (0: unknown; then no
    standing-wave bound, see :class:`WaveFamily`).
    """

    frequency_hz: float
    shape: Callable[[float], float]
    antinode_value: float = 1.0
    name: str = ""
    length_m: float = 0.0
    half_waves: int = 0


def as_mode(obj: Any) -> Mode:
    """Accept a :class:`Mode`, any object with ``frequency_hz`` and ``shape`` (or ``psi``, as
    :class:`~vivride_ros.comfort.bridge.BridgeMode`), or a tuple ``(f, shape[, antinode])``.

    Shapes are assumed normalised to ``max |psi| = 1`` unless the object has ``antinode_value``.
    """
    if isinstance(obj, Mode):
        return obj
    name = ""
    if isinstance(obj, tuple) and len(obj) in (2, 3):
        f, shape = obj[0], obj[1]
        anti = obj[2] if len(obj) == 3 else 1.0
    else:
        f = getattr(obj, "frequency_hz", None)
        shape = getattr(obj, "shape", None)
        if not callable(shape):
            shape = getattr(obj, "psi", shape)
        if f is None or shape is None:
            raise ValueError(
                f"mode {obj!r} must have frequency_hz and shape(x_m), or be a tuple "
                "(frequency_hz, shape[, antinode_value])"
            )
        anti = getattr(obj, "antinode_value", 1.0)
        name = str(getattr(obj, "name", "") or "")
    f = float(f)
    if not (math.isfinite(f) and f > 0):
        raise ValueError(f"mode frequency_hz must be finite and > 0, got {f!r}")
    if not callable(shape):
        raise ValueError(f"mode shape must be callable shape(x_m) -> psi, got {shape!r}")
    anti = float(anti)
    if not anti > 0:
        raise ValueError(f"mode antinode_value must be > 0, got {anti!r}")
    length = float(getattr(obj, "length_m", 0.0) or 0.0)
    if not (math.isfinite(length) and length > 0):
        return Mode(f, shape, anti, name)
    hw = getattr(obj, "half_waves", None)
    half = int(hw) if hw else count_half_waves(shape, length, anti)
    return Mode(f, shape, anti, name, length, half)


def count_half_waves(shape: Callable[[float], float], length_m: float,
                     antinode_value: float = 1.0) -> int:
    """Half-waves of ``shape`` over ``[0, length_m]``: one more than its sign changes between
    values of at least ``MIN_SHAPE_FRACTION`` of the antinode (a tabulated finite-element shape's
    count; 0 when the shape is nowhere that large)."""
    x = np.linspace(0.0, length_m, 4097)
    try:
        v = np.asarray(shape(x), dtype=float).reshape(-1)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        v = np.empty(0)
    if v.shape != x.shape:  # a scalar-only shape function
        v = np.array([float(shape(float(xi))) for xi in x])
    big = v[np.abs(v) >= MIN_SHAPE_FRACTION * antinode_value]
    if big.size == 0:
        return 0
    return int(np.count_nonzero(np.diff(np.sign(big)) != 0)) + 1


def far_from_modes(frequency_hz: float, modes: Sequence[Mode],
                   rel_tol: float = UNMODELLED_REL_TOL) -> bool:
    """Whether ``frequency_hz`` lies farther than ``rel_tol`` (relative to each mode's
    frequency) from every one of ``modes`` (a bridge model is given): motion of no configured
    mode, whose antinode amplitude no shape gives (False without a model: then nothing is
    configured to be far from)."""
    if not modes:
        return False
    for m in modes:  # (modes_near's test, without its list)
        if abs(frequency_hz - m.frequency_hz) <= rel_tol * m.frequency_hz:
            return False
    return True


def unshaped_ratio(n_sensors: int, coverage: float = UNSHAPED_COVERAGE) -> float:
    """Antinode over largest sensor amplitude that a wave of unknown shape exceeds with
    probability ``1 - coverage`` at ``n_sensors`` sensors.

    A sensor at phase ``phi`` along a standing wave ``sin(phi)`` sees ``|sin phi|`` of its
    antinode; for ``n`` sensors with phases independent and uniform the largest is below ``s``
    with probability ``(2 asin(s) / pi)^n``, so the bound is ``1 / sin(pi/2 (1 - coverage)^(1/n))``:
    1.74 for 4 sensors, 2.3 for 3, 4.2 for 2, 28 for one (inf for none)."""
    if n_sensors < 1:
        return math.inf
    return 1.0 / math.sin(0.5 * math.pi * (1.0 - coverage) ** (1.0 / n_sensors))


def unshaped_sigma_m(floor_m: float, n_sensors: int) -> float:
    """The model 1-sigma of an antinode amplitude taken as the largest sensor amplitude
    ``floor_m`` without a configured shape: ``floor (unshaped_ratio(n) - 1) / UNSHAPED_SIGMAS``,
    so ``floor + 2 sigma`` reaches :func:`unshaped_ratio`'s bound."""
    ratio = unshaped_ratio(n_sensors)
    return floor_m * (ratio - 1.0) / UNSHAPED_SIGMAS if math.isfinite(ratio) else math.inf


def mode_label(modes: Sequence[Mode], index: int) -> str:
    """The name of ``modes[index]`` for messages (``mode <index>`` when unnamed)."""
    if 0 <= index < len(modes) and modes[index].name:
        return modes[index].name
    return f"mode {index}"


def match_mode(frequency_hz: float, modes: Sequence[Mode], rel_tol: float) -> int:
    """Index of the mode nearest ``frequency_hz`` within ``rel_tol`` (relative), else -1."""
    best, best_d = -1, math.inf
    for i, m in enumerate(modes):
        d = abs(frequency_hz - m.frequency_hz)
        if d <= rel_tol * m.frequency_hz and d < best_d:
            best, best_d = i, d
    return best


def modes_near(frequency_hz: float, modes: Sequence[Mode], rel_tol: float) -> list[int]:
    """Indices of the modes within ``rel_tol`` (relative to the mode's frequency) of
    ``frequency_hz``: the candidates a measured shape is compared with."""
    return [i for i, m in enumerate(modes)
            if abs(frequency_hz - m.frequency_hz) <= rel_tol * m.frequency_hz]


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
    """Weighted least-squares modal amplitude at the antinode (no check, no floor).

    Args:
        complex_amplitude: per-sensor complex harmonic amplitudes (same time reference).
        noise_std: per-sensor 1-sigma noise of the amplitude (same units).
        psi: mode-shape values at the sensors (NaN: sensor not used).
        antinode_value: ``max |psi|``.

    Returns ``None`` when no sensor is away from a node (``|psi| < 5 %`` of the antinode).
    Weights ``1 / sigma_s^2``: ``q = sum(w psi c) / sum(w psi^2)``, ``var q = 1 / sum(w psi^2)``.
    """
    return antinode_amplitudes([complex_amplitude], noise_std, psi, antinode_value)[0]


def antinode_amplitudes(
    complex_amplitudes: Sequence[np.ndarray], noise_std: FloatArray, psi: FloatArray,
    antinode_value: float
) -> list[ModalAmplitude | None]:
    """:func:`antinode_amplitude` of each set of amplitudes in ``complex_amplitudes``, all with
    the noise ``noise_std`` (the weights are computed once; the same arithmetic)."""
    s = np.maximum(np.asarray(noise_std, dtype=float), 1e-300)
    p = np.asarray(psi, dtype=float)
    use = np.isfinite(p) & (np.abs(p) >= MIN_SHAPE_FRACTION * antinode_value)
    if not use.any():
        return [None] * len(complex_amplitudes)
    w = 1.0 / s[use] ** 2
    den = float(np.sum(w * p[use] ** 2))
    wp = w * p[use]
    std, used = antinode_value / math.sqrt(den), int(use.sum())
    out: list[ModalAmplitude | None] = []
    for ca in complex_amplitudes:
        q = complex(np.sum(wp * np.asarray(ca, dtype=complex)[use]) / den)
        out.append(ModalAmplitude(abs(q) * antinode_value, std, used))
    return out


def mac(psi: FloatArray, c: np.ndarray) -> float:
    """Modal assurance criterion ``|psi^T c|^2 / ((psi^T psi)(c^H c))`` (NaN if either is 0)."""
    p = np.asarray(psi, dtype=float)
    v = np.asarray(c, dtype=complex)
    den = float(np.dot(p, p)) * float(np.vdot(v, v).real)
    if not den > 0:
        return math.nan
    return float(abs(np.dot(p, v)) ** 2 / den)


@dataclass(frozen=True)
class ShapeCandidate:
    """A configured mode's shape at the sensors (``psi`` in sensor order, NaN: unknown)."""

    mode_index: int
    psi: FloatArray
    antinode_value: float = 1.0


@dataclass(frozen=True)
class ModalFit:
    """Result of :func:`modal_fit` (amplitudes in the units of the input, here m).

    Attributes:
        amplitude_m, amplitude_std_m: the antinode amplitude to use downstream and its 1-sigma
            (>= the floor and the floor's noise; includes the model uncertainty when the shape
            does not fit).
        floor_m, floor_std_m: the largest amplitude measured at a trusted sensor, its noise.
        shape_amplitude_m: least squares on the matched mode's shape (NaN when none).
        mac: MAC of the measured ODS (all sensors in use) vs the matched mode (NaN when not
            checkable or no mode matched).
        residual: reduced chi-square of the weighted fit on the matched mode (NaN likewise).
        checkable: the SNR allows a meaningful check (see the module docstring).
        noise_deficit: ``D = 2 sum sigma^2 / sum |c|^2``, the most noise can cost the MAC.
        best_mode_index, best_mode_mac: best-fitting candidate (any, matched included); -1/NaN.
        alternative_index, alternative_mac: best-fitting candidate other than the matched one.
        shape_ok: False only when the check was made and the shape contradicts the data (MAC of
            the matched mode < ``mac_warn``, or no configured mode at the frequency).
        basis: what the amplitude rests on: ``"shape"``, ``"floor"``, ``"mode"`` (another
            configured mode, ``basis_mode_index``), ``"shape without sensor"`` or ``"wave"``
            (the best-fitting standing wave near the matched mode's wavelength,
            :class:`WaveFamily`).
        basis_mode_index: the mode whose shape carried the amplitude (-1: the floor).
        excluded: sensor indices left out of the amplitude (diagnosed or explained faults).
        explained_sensor, explained_mac: the single sensor whose exclusion makes the matched
            shape fit in this update (-1 / NaN when none was needed or found).
        gains: per sensor ``c_s / (q_{-s} psi_s)`` against the fit of the other sensors (NaN
            when not measurable): the evidence for :class:`SensorFaultEvidence`.
        wave_mac: MAC of the standing wave that carried the amplitude (basis ``"wave"``; NaN
            otherwise).
    """

    amplitude_m: float
    amplitude_std_m: float
    floor_m: float
    floor_std_m: float
    shape_amplitude_m: float
    mac: float
    residual: float
    checkable: bool
    noise_deficit: float
    best_mode_index: int
    best_mode_mac: float
    alternative_index: int
    alternative_mac: float
    shape_ok: bool
    basis: str
    basis_mode_index: int
    excluded: tuple[int, ...]
    explained_sensor: int
    explained_mac: float
    gains: tuple[complex, ...]
    wave_mac: float = math.nan


@dataclass(frozen=True)
class WaveFamily:
    """The standing waves a mode of the wrong configured shape may really have.

    A vertical bending mode is locally a wave ``a sin(k x) + b cos(k x)`` along the deck; the
    configured mode with ``n`` half-waves over its span ``L`` says ``k = n pi / L``. When its shape
    does not fit the data, :func:`modal_fit` tries every wave with ``k`` from ``k_min_rad_m`` to
    ``k_max_rad_m`` (:func:`wave_family`: one half-wave fewer to one more over the span, which
    holds a span length error of up to ``1/n`` and any phase, e.g. a finite-element table of the
    wrong length) and, if the best of them fits (``MAC >= MAC_GOOD``), takes its amplitude on the
    deck as one explanation of the data. The floor (the largest sensor amplitude) is only the
    amplitude of the best-placed sensor; the wave's extrapolation beyond it (``A - floor``) is
    counted as model uncertainty like any explanation's (:func:`modal_fit`).

    ``x_m``: the sensors' positions along the deck, m, in the order of the amplitudes;
    ``k_min_rad_m >= pi / L``, so every wave has at least a half period on the deck.
    """

    x_m: FloatArray
    k_min_rad_m: float
    k_max_rad_m: float
    points: int = WAVE_POINTS


def wave_family(mode: Mode, x_m: FloatArray) -> WaveFamily | None:
    """The :class:`WaveFamily` of ``mode`` at sensors ``x_m`` (None without span or count)."""
    if not (mode.length_m > 0 and mode.half_waves > 0):
        return None
    k = math.pi / mode.length_m
    return WaveFamily(np.asarray(x_m, dtype=float), max(mode.half_waves - 1, 1) * k,
                      (mode.half_waves + 1) * k)


def _wave_fit(c: np.ndarray, s: np.ndarray, wave: WaveFamily,
              mask: np.ndarray) -> tuple[float, float, float, float] | None:
    """(amplitude, its 1-sigma from the noise, MAC, its 1-sigma from the wavenumber) of the wave
    of ``wave`` that fits the sensors in ``mask`` best, if its ``MAC >= MAC_GOOD``; else None
    (too few sensors, none fits).

    For each ``k``: the weighted least squares of complex ``a, b`` in ``c = a sin(k x) + b cos(k
    x)`` (2 x 2 normal equations, vectorised over the grid of ``k``); the MAC of the fitted
    vector against ``c``; the amplitude on the deck ``max_x |a sin(kx) + b cos(kx)|``, which for
    ``k span >= pi`` (a half period on the deck) is ``sqrt`` of the largest eigenvalue of
    ``[[|a|^2, Re(a b*)], [Re(a b*), |b|^2]]``, and its 1-sigma ``sqrt(u^T G^-1 u)`` along that
    eigenvector ``u`` (``G`` the normal matrix; per real component, as for the mode fit). Grids
    where the sensors cannot tell sine from cosine (``det G`` below ``WAVE_MIN_DET`` of ``G11
    G22``) are skipped: there the data bound nothing.

    The wavenumber is fitted too, so the amplitude has a second uncertainty: the spread of the
    amplitudes of the waves the data cannot tell from the best one, its profile-likelihood
    1-sigma interval (every ``k`` whose weighted misfit ``chi2(k) = sum |c - pred_k|^2 / s^2``
    is within ``max(1, chi2_best / (2 n - 5))`` of the best's: one parameter of interest, the
    scale of a misfit the noise does not explain taken from the best fit itself, Birge's ratio;
    and the best's two grid neighbours, for the grid's resolution). That spread, not the whole
    extrapolation from the floor to the antinode, is the wave's model uncertainty."""
    use = mask & np.isfinite(wave.x_m)
    n_use = int(use.sum())
    if n_use < MIN_WAVE_SENSORS:
        return None
    x, v, w = wave.x_m[use], c[use], 1.0 / s[use] ** 2
    k = np.linspace(wave.k_min_rad_m, wave.k_max_rad_m, wave.points)[:, None]
    sn, cs = np.sin(k * x), np.cos(k * x)
    g11, g12, g22 = (w * sn * sn).sum(1), (w * sn * cs).sum(1), (w * cs * cs).sum(1)
    r1, r2 = (w * sn) @ v, (w * cs) @ v
    det = g11 * g22 - g12 * g12
    good = det > WAVE_MIN_DET * g11 * g22
    if not good.any():
        return None
    det = np.where(good, det, 1.0)
    a = (g22 * r1 - g12 * r2) / det
    b = (g11 * r2 - g12 * r1) / det
    pred = a[:, None] * sn + b[:, None] * cs
    num = np.abs((pred.conj() * v).sum(1)) ** 2
    den = (np.abs(pred) ** 2).sum(1) * float(np.sum(np.abs(v) ** 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        fit_mac = np.where(den > 0, num / den, 0.0)
    m11, m22, m12 = np.abs(a) ** 2, np.abs(b) ** 2, (a * b.conj()).real
    half = np.hypot(0.5 * (m11 - m22), m12)
    amp = np.sqrt(np.maximum(0.5 * (m11 + m22) + half, 0.0))
    i = int(np.argmax(np.where(good, fit_mac, -1.0)))
    if not fit_mac[i] >= MAC_GOOD:
        return None
    # eigenvector of the largest eigenvalue (the direction (sin kx*, cos kx*) of the antinode)
    theta = 0.5 * math.atan2(2.0 * m12[i], m11[i] - m22[i])
    u1, u2 = math.cos(theta), math.sin(theta)
    var = (g22[i] * u1 * u1 - 2.0 * g12[i] * u1 * u2 + g11[i] * u2 * u2) / det[i]
    # the profile over k: the waves as good as the best within the (scaled) 1-sigma misfit
    chi2 = (w * np.abs(v - pred) ** 2).sum(1)
    scale = max(1.0, float(chi2[i]) / max(2 * n_use - 5, 1))
    fits = good & (fit_mac >= MAC_GOOD)
    alike = fits & (chi2 <= chi2[i] + scale)
    near = slice(max(i - 1, 0), i + 2)
    alike[near] |= fits[near]
    model = float(np.max(np.abs(amp[alike] - amp[i]))) if alike.any() else 0.0
    return float(amp[i]), math.sqrt(max(float(var), 0.0)), float(fit_mac[i]), model


def over_reads(gain: complex) -> bool:
    """A measured gain (see :attr:`ModalFit.gains`) shows the sensor reads too much."""
    return math.isfinite(abs(gain)) and abs(gain) > SCALE_TOLERANCE


def _ls(c: np.ndarray, s: np.ndarray, psi: np.ndarray, anti: float,
        mask: np.ndarray | None, use0: np.ndarray | None = None
        ) -> tuple[complex, float, float] | None:
    """(q, antinode amplitude, its 1-sigma) of the weighted fit over ``mask`` (None: every
    sensor), or None. ``use0``: :meth:`ShapeStack.ls_use` of the shape when the caller has it."""
    use = np.isfinite(psi) & (np.abs(psi) >= MIN_SHAPE_FRACTION * anti) if use0 is None else use0
    if mask is not None:
        use = use & mask
    k = np.count_nonzero(use)
    if k == 0:
        return None
    if k == use.size:  # (every sensor: the arrays as they are, the same values in the same order)
        w, p, cu = 1.0 / s ** 2, psi, c
    else:
        w, p, cu = 1.0 / s[use] ** 2, psi[use], c[use]
    den = float((w * p ** 2).sum())
    q = complex((w * p * cu).sum() / den)
    return q, abs(q) * anti, anti / math.sqrt(den)


def _macs(shapes: np.ndarray, c: np.ndarray, mask: np.ndarray | None) -> list[float]:
    """MAC of ``c`` against every row of ``shapes`` over the sensors in ``mask`` (None: every
    sensor) where that row is finite (NaN with fewer than MIN_CHECK_SENSORS such sensors)."""
    inside = np.isfinite(shapes) if mask is None else np.isfinite(shapes) & mask
    p = np.where(inside, shapes, 0.0)
    dots = np.abs(p @ (c if mask is None else np.where(mask, c, 0.0))) ** 2
    den = (p * p).sum(axis=1) * (inside * (np.abs(c) ** 2)).sum(axis=1)
    enough = inside.sum(axis=1) >= MIN_CHECK_SENSORS
    # (Python floats: the same IEEE quotients as numpy's, without a numpy scalar per row)
    return [d / e if (ok and e > 0) else math.nan
            for d, e, ok in zip(dots.tolist(), den.tolist(), enough.tolist())]


class ShapeStack:
    """Candidate shapes (:class:`ShapeCandidate`) with what :func:`modal_fit` derives from the
    shapes alone, computed once for every fit that takes the same candidates (issue 24: the
    tracker keeps one per set of fit inputs) instead of once per fit: the shapes stacked, and
    over every sensor (the usual case: every sensor usable) the MACs' zeroed shapes, their
    squared norms and sensor counts, and each shape's finite and least-squares sensors. The
    same arrays :func:`_macs`, :func:`_ls` and the residual compute, so the same values. The
    candidates' shapes must not change afterwards (the tracker's are read-only)."""

    def __init__(self, candidates: Sequence[ShapeCandidate]) -> None:
        self.by_index = {cand.mode_index: cand for cand in candidates}
        self.idx = list(self.by_index)
        self._n: int | None = None

    def shapes(self, n: int) -> np.ndarray:
        """The shapes ``(len(idx), n)`` in :attr:`idx` order (as :func:`modal_fit` stacks them),
        and (the first time) what is derived from them alone."""
        if self._n != n:
            self._shapes = np.array([np.asarray(self.by_index[j].psi, dtype=float)
                                     for j in self.idx]).reshape(len(self.idx), n)
            inside = np.isfinite(self._shapes)  # (_macs over every sensor: mask None)
            p = np.where(inside, self._shapes, 0.0)
            self._macs_every = (inside, p, (p * p).sum(axis=1),
                                inside.sum(axis=1) >= MIN_CHECK_SENSORS)
            for a in (self._shapes, *self._macs_every):
                a.flags.writeable = False
            self._finite: dict[int, tuple[np.ndarray, int]] = {}
            self._ls_use: dict[int, np.ndarray] = {}
            self._n = n
        return self._shapes

    def macs_every(self, c: np.ndarray) -> list[float]:
        """:func:`_macs` ``(shapes, c, None)`` (call :meth:`shapes` first)."""
        inside, p, pp, enough = self._macs_every
        dots = np.abs(p @ c) ** 2
        den = pp * (inside * (np.abs(c) ** 2)).sum(axis=1)
        return [d / e if (ok and e > 0) else math.nan
                for d, e, ok in zip(dots.tolist(), den.tolist(), enough.tolist())]

    def finite(self, j: int) -> tuple[np.ndarray, int]:
        """(mode ``j``'s finite sensors, their count)."""
        got = self._finite.get(j)
        if got is None:
            use = np.isfinite(np.asarray(self.by_index[j].psi, dtype=float))
            use.flags.writeable = False
            got = self._finite[j] = (use, int(use.sum()))
        return got

    def ls_use(self, j: int) -> np.ndarray:
        """The sensors :func:`_ls` uses for mode ``j`` before any mask."""
        got = self._ls_use.get(j)
        if got is None:
            cd = self.by_index[j]
            psi = np.asarray(cd.psi, dtype=float)
            got = np.isfinite(psi) & (np.abs(psi) >= MIN_SHAPE_FRACTION * cd.antinode_value)
            got.flags.writeable = False
            self._ls_use[j] = got
        return got


def modal_fit(
    complex_amplitude_m: np.ndarray,
    noise_std_m: FloatArray,
    candidates: Sequence[ShapeCandidate] | ShapeStack,
    matched: int,
    *,
    have_model: bool = True,
    shape_untrusted: np.ndarray | None = None,
    floor_untrusted: np.ndarray | None = None,
    mac_warn: float = DEFAULT_MAC_WARN,
    with_gains: bool = True,
    wave: WaveFamily | None = None,
    unshaped: bool = False,
) -> ModalFit:
    """Combine per-sensor complex amplitudes into the antinode amplitude, checking the shape.

    The one place where sensors are combined (see the module docstring for the method).

    Args:
        complex_amplitude_m: per-sensor complex displacement amplitudes at one frequency, m,
            phases referenced to one absolute time (the measured operational deflection shape).
        noise_std_m: per-sensor 1-sigma noise of each real component of those amplitudes, m.
        candidates: the configured modes near the frequency, their shapes at the sensors (or a
            :class:`ShapeStack` of them, which keeps what is derived from the shapes alone).
        matched: mode index of the mode matched by frequency (must be among the candidates), or
            -1 when none.
        have_model: False when no bridge modes are configured at all (then nothing is checked
            and the amplitude is the floor, as before a model existed).
        shape_untrusted: sensors left out of the shape fit (diagnosed faults: sign or scale).
        floor_untrusted: sensors left out of the floor too (diagnosed to over-read: such a
            sensor must not set the floor).
        mac_warn: the MAC below which the matched shape fails the check.
        with_gains: measure every sensor's gain against the others (:attr:`ModalFit.gains`);
            False saves the work when no fault evidence is wanted (gains needed to explain a
            misfit are measured anyway).
        wave: the standing waves the matched mode may really have (:func:`wave_family`); when
            its shape fails, the best-fitting one is one of the explanations (basis ``"wave"``)
            if it fits. None: the floor and the configured shapes only.
        unshaped: no configured mode is near the frequency (:func:`far_from_modes`): an
            amplitude that rests on the floor is only a lower bound of the antinode's, and its
            1-sigma gets :func:`unshaped_sigma_m` (for the sensors in use).

    Returns a :class:`ModalFit`. Never raises for non-finite input: sensors with non-finite
    amplitude or noise are not used; with none usable the amplitude is 0 and nothing is checked.
    """
    c = np.asarray(complex_amplitude_m, dtype=complex).reshape(-1)
    n = c.size
    s_raw = np.asarray(noise_std_m, dtype=float).reshape(-1)
    ok = np.isfinite(c) & np.isfinite(s_raw) & (s_raw >= 0)
    # every sensor usable (the usual case): the masks below select everything, so the values
    # are taken as they are (the same values and sums, fewer array passes)
    every = n > 0 and bool(ok.all())
    if not every:
        c = np.where(ok, c, 0.0)
    amp = np.abs(c)
    # a noiseless input must not make the weights overflow: floor sigma far below any signal
    tiny = max(1e-9 * float(amp.max()) if n else 0.0, 1e-150)
    s = (np.maximum(s_raw, tiny) if every
         else np.where(ok, np.maximum(np.where(ok, s_raw, 1.0), tiny), 1.0))
    t_shape = t_floor = ok
    # (an untrusted mask with no sensor in it leaves ok as it is: the same values, fewer passes)
    if shape_untrusted is not None and np.any(shape_untrusted):
        t_shape = ok & ~np.asarray(shape_untrusted, dtype=bool)
        if not t_shape.any():
            t_shape = ok
    if floor_untrusted is not None and np.any(floor_untrusted):
        t_floor = ok & ~np.asarray(floor_untrusted, dtype=bool)
        if not t_floor.any():
            t_floor = ok
    # (t_shape holds only sensors of ok)
    left_out = np.zeros(n, dtype=bool) if t_shape is ok else ok & ~t_shape

    def floor_of(mask: np.ndarray) -> tuple[float, float]:
        if mask is ok and every:
            i = int(np.argmax(amp))
        elif not mask.any():
            return 0.0, 0.0
        else:
            i = int(np.argmax(np.where(mask, amp, -1.0)))
        return float(amp[i]), float(s[i])

    floor_m, floor_std = floor_of(t_floor)
    power = float((amp ** 2 if every else amp[ok] ** 2).sum())
    deficit = (2.0 * float((s ** 2 if every else s[ok] ** 2).sum()) / power if power > 0
               else math.inf)
    checkable = bool(have_model and (n if every else ok.sum()) >= MIN_CHECK_SENSORS
                     and deficit <= NOISE_DEFICIT_MAX)
    stack = candidates if isinstance(candidates, ShapeStack) else ShapeStack(candidates)
    by_index = stack.by_index
    if matched >= 0 and matched not in by_index:
        raise ValueError(f"matched mode {matched} is not among the candidates")

    idx = stack.idx
    shapes = stack.shapes(n)
    split = t_shape is not ok and bool(left_out.any())  # usable sensors left out of the shape
    # (the MACs decide nothing unless the shape is checkable)
    whole = None if every else ok  # (the mask of every usable sensor: None when that is all)
    macs_all = (dict(zip(idx, stack.macs_every(c) if every else _macs(shapes, c, whole)))
                if checkable else {})
    macs_t = dict(zip(idx, _macs(shapes, c, t_shape))) if checkable and split else macs_all
    finite = {j: m for j, m in macs_all.items() if math.isfinite(m)}
    best = max(finite, key=lambda j: (finite[j], -j)) if finite and checkable else -1
    alts = {j: m for j, m in finite.items() if j != matched}
    alt = max(alts, key=lambda j: (alts[j], -j)) if alts and checkable else -1

    mac_m = macs_all.get(matched, math.nan) if checkable else math.nan
    residual = math.nan
    shape_amp = math.nan
    fit_t = None
    if matched >= 0:
        cd = by_index[matched]
        psi_m = np.asarray(cd.psi, dtype=float)
        full = _ls(c, s, psi_m, cd.antinode_value, whole, stack.ls_use(matched))
        if full is not None and checkable:
            use, count = stack.finite(matched)
            if not every:
                use = ok & use
                count = int(use.sum())
            dof = count - 1
            if dof > 0:
                if dof + 1 == n:  # every sensor (the same values in the same order)
                    r, su = c - full[0] * psi_m, s
                else:
                    r, su = c[use] - full[0] * psi_m[use], s[use]
                residual = float((np.abs(r) ** 2 / (2.0 * su ** 2)).sum() / dof)
        fit_t = (_ls(c, s, psi_m, cd.antinode_value, t_shape, stack.ls_use(matched)) if split
                 else full)
        if fit_t is not None:
            shape_amp = fit_t[1]
    no_gains = (complex(math.nan, math.nan),) * n
    # the matched shape's leave-one-out sums over every usable sensor: taken by the gains and,
    # when no usable sensor is left out of the shape (not split: t_shape holds ok's values), by
    # the failing shape's explanation too (the same arguments, the same values: computed once)
    loo_ok = None
    if checkable and matched >= 0 and with_gains:
        loo_ok = _leave_one_out_of(by_index[matched], c, s, ok)
        gains = _gains(c, s, by_index[matched], ok, loo_ok)
    else:
        gains = no_gains

    shape_ok = not checkable or (matched >= 0 and mac_m >= mac_warn)
    excluded = tuple(np.flatnonzero(left_out).tolist()) if split else ()
    explained, explained_mac = -1, math.nan
    wave_mac = math.nan
    basis, basis_mode = "floor", -1
    a_est, a_std, a_floor, a_floor_std = floor_m, floor_std, floor_m, floor_std
    mac_t = macs_t.get(matched, math.nan)
    if fit_t is not None and (not checkable or mac_t >= mac_warn):
        a_est, a_std = fit_t[1], fit_t[2]
        basis, basis_mode = ("shape without sensor" if excluded else "shape"), matched
    elif checkable and have_model:
        # the matched shape fails (or none matched): the explanations that fit, conservatively
        options: list[tuple[float, float, float, float, str, int, int, float]] = []
        if matched >= 0 and int(t_shape.sum()) - 1 >= MIN_FAULT_SENSORS:
            cd = by_index[matched]
            if not split and loo_ok is None:
                loo_ok = _leave_one_out_of(cd, c, s, ok)
            mac_k, q_k, std_k = loo_ok if not split else _leave_one_out_of(cd, c, s, t_shape)
            with np.errstate(invalid="ignore"):
                good = np.nonzero(mac_k >= MAC_GOOD)[0]
            if good.size and np.isfinite(q_k[good]).any():
                k = int(good[np.argmax(np.where(np.isfinite(q_k[good]), mac_k[good], -1.0))])
                # only a sensor the others show to over-read stops bounding the floor (a sign
                # fault, an unmeasurable gain, e.g. at a node of the model, or an under-reading
                # sensor still do: what it measures is at most the deck's motion)
                fmask = t_floor.copy()
                if gains is no_gains:
                    gains = _gains(c, s, cd, ok, loo_ok)
                if over_reads(gains[k]):
                    fmask[k] = False
                fl, fl_std = floor_of(fmask & ok)
                options.append((abs(q_k[k]) * cd.antinode_value, float(std_k[k]), fl, fl_std,
                                "shape without sensor", matched, k, float(mac_k[k])))
        for j, m_j in macs_t.items():
            if j != matched and m_j >= mac_warn:
                cd = by_index[j]
                fit_j = _ls(c, s, np.asarray(cd.psi, dtype=float), cd.antinode_value, t_shape,
                            stack.ls_use(j))
                if fit_j is not None:
                    options.append((fit_j[1], fit_j[2], floor_m, floor_std, "mode", j, -1,
                                    math.nan))
        wave_fit = None if wave is None or matched < 0 else _wave_fit(c, s, wave, t_shape)
        if wave_fit is not None:
            wave_mac = wave_fit[2]
            # its model uncertainty is the spread of the waves the data allow (_wave_fit)
            options.append((wave_fit[0], math.hypot(wave_fit[1], wave_fit[3]), floor_m,
                            floor_std, "wave", matched, -1, math.nan))
        if options:
            opt = max(options, key=lambda o: (max(o[0], o[2]), -o[5]))
            a_est, a_std, a_floor, a_floor_std, basis, basis_mode, explained, explained_mac = opt
            if explained >= 0:
                excluded = tuple(sorted(set(excluded) | {explained}))
    amplitude = max(a_est, a_floor)
    std = max(a_std if a_est >= a_floor else a_floor_std, a_floor_std)
    if not shape_ok and basis not in ("floor", "wave"):
        # the amplitude rests on a shape the configuration did not give: what no sensor
        # measured (the extrapolation from the floor to the antinode) is model uncertainty (a
        # standing wave's is the spread of the waves the data allow, in its option's 1-sigma)
        std = math.hypot(std, amplitude - a_floor)
    if unshaped and basis == "floor" and amplitude > 0:
        # no configured mode at this frequency: the antinode is not measured, the floor is a
        # lower bound; its 1-sigma reaches what sensors spread along an unknown wave allow
        std = math.hypot(std, unshaped_sigma_m(amplitude, int(ok.sum())))
    return ModalFit(
        amplitude_m=float(amplitude), amplitude_std_m=float(std), floor_m=float(a_floor),
        floor_std_m=float(a_floor_std), shape_amplitude_m=float(shape_amp), mac=float(mac_m),
        residual=float(residual), checkable=checkable, noise_deficit=float(deficit),
        best_mode_index=int(best), best_mode_mac=float(finite[best]) if best >= 0 else math.nan,
        alternative_index=int(alt), alternative_mac=float(alts[alt]) if alt >= 0 else math.nan,
        shape_ok=bool(shape_ok), basis=basis, basis_mode_index=int(basis_mode),
        excluded=excluded, explained_sensor=int(explained), explained_mac=float(explained_mac),
        gains=gains, wave_mac=float(wave_mac) if basis == "wave" else math.nan,
    )


def _leave_one_out(psi: np.ndarray, c: np.ndarray, s: np.ndarray, mask: np.ndarray,
                   anti: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every sensor k in ``mask``: the MAC of the other sensors in ``mask`` against ``psi``,
    and their weighted least-squares modal coordinate ``q_{-k}`` with the 1-sigma of its
    antinode amplitude (NaN where undefined). Vectorised: the sums minus sensor k's terms."""
    inside = mask & np.isfinite(psi)
    p = np.where(inside, psi, 0.0)
    v = np.where(inside, c, 0.0)
    pc, pp, cc = p * v, p * p, np.abs(v) ** 2
    count = int(inside.sum()) - inside.astype(int)
    with np.errstate(invalid="ignore", divide="ignore"):
        den = (pp.sum() - pp) * (cc.sum() - cc)
        mac_k = np.where((den > 0) & (count >= MIN_CHECK_SENSORS),
                         np.abs(pc.sum() - pc) ** 2 / den, np.nan)
        use = inside & (np.abs(p) >= MIN_SHAPE_FRACTION * anti)
        w = np.where(use, 1.0 / s**2, 0.0)
        wpc, wpp = w * pc, w * pp
        den_q = wpp.sum() - wpp
        q_k = np.where(den_q > 0, (wpc.sum() - wpc) / den_q, np.nan)
        std_k = np.where(den_q > 0, anti / np.sqrt(den_q), np.nan)
    mac_k[~mask] = np.nan
    q_k[~mask] = np.nan
    return mac_k, q_k, std_k


def _leave_one_out_of(cand: ShapeCandidate, c: np.ndarray, s: np.ndarray, mask: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_leave_one_out` of the candidate ``cand``'s shape over the sensors ``mask``."""
    return _leave_one_out(np.asarray(cand.psi, dtype=float), c, s, mask, cand.antinode_value)


def _gains(c: np.ndarray, s: np.ndarray, cand: ShapeCandidate, ok: np.ndarray,
           loo: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
           ) -> tuple[complex, ...]:
    """Per sensor ``c_k / (q_{-k} psi_k)`` where the other sensors (>= MIN_FAULT_SENSORS) fit
    the shape with MAC >= MAC_GOOD and predict well above the noise; NaN otherwise. ``loo``:
    :func:`_leave_one_out_of` ``(cand, c, s, ok)`` when the caller has it (else computed)."""
    n = c.size
    nan = complex(math.nan, math.nan)
    if int(ok.sum()) - 1 < MIN_FAULT_SENSORS:
        return tuple(nan for _ in range(n))
    psi = np.asarray(cand.psi, dtype=float)
    mac_k, q_k, _ = loo if loo is not None else _leave_one_out_of(cand, c, s, ok)
    with np.errstate(invalid="ignore"):
        pred = q_k * np.where(np.isfinite(psi), psi, 0.0)
        measurable = (ok & (np.abs(psi) >= MIN_GAIN_SHAPE * cand.antinode_value)
                      & (mac_k >= MAC_GOOD) & (np.abs(pred) >= MIN_GAIN_SNR * s))
    if not measurable.any():
        return tuple(nan for _ in range(n))
    g = np.divide(c, pred, out=np.full(n, nan), where=measurable)
    return tuple(complex(v) for v in g.tolist())


@dataclass(frozen=True)
class SensorFault:
    """A configuration fault inferred from a sensor's gains: ``kind`` is ``"sign"`` (inverted;
    ``factor`` its magnitude, near 1), or ``"scale"`` (``factor`` = measured / expected)."""

    sensor_id: str
    kind: str
    factor: float
    observations: int

    @property
    def magnitude_wrong(self) -> bool:
        """The sensor's magnitude is off too."""
        return not 1 / SCALE_TOLERANCE <= self.factor <= SCALE_TOLERANCE

    @property
    def over_reads(self) -> bool:
        """The sensor reads more than the deck moves: it must not set the amplitude floor."""
        return self.factor > SCALE_TOLERANCE

    def describe(self) -> str:
        """The diagnostic text, e.g. ``sign inverted: reads -1.00 x what ... predict``."""
        if self.kind == "sign":
            what = "sign inverted" + (f" and scaled by {self.factor:.2f}"
                                      if self.magnitude_wrong else "")
        else:
            what = f"scaled by {self.factor:.2f}"
        g = -self.factor if self.kind == "sign" else self.factor
        hint = ("mounted upside down or 'vertical_sign' wrong in sensors.yaml"
                if self.kind == "sign" else "calibration 'scale' in sensors.yaml off")
        return (f"{what}: reads {g:+.2f} x what the other sensors and the mode shape predict "
                f"({self.observations} updates); {hint}?")


class SensorFaultEvidence:
    """Bounded memory of per-sensor gains (:attr:`ModalFit.gains`) across tracks and time.

    A sensor is diagnosed when at least ``min_count`` of its last ``history`` gains exist and a
    fraction ``agree`` of them agree: negative real part (sign inverted), or a magnitude outside
    ``[1 / SCALE_TOLERANCE, SCALE_TOLERANCE]`` on the same side (scaled by the median magnitude).
    """

    def __init__(self, history: int = 36, min_count: int = 6, agree: float = 0.8) -> None:
        if history < 1 or not 1 <= min_count <= history or not 0.5 < agree <= 1:
            raise ValueError("SensorFaultEvidence: need 1 <= min_count <= history and "
                             "0.5 < agree <= 1")
        self.history = int(history)
        self.min_count = int(min_count)
        self.agree = float(agree)
        self._gains: dict[str, deque[complex]] = {}
        #: sensor -> its last diagnosis, dropped when a gain is added (a value of the gains)
        self._diagnosed: dict[str, SensorFault | None] = {}

    def add(self, sensor_id: str, gain: complex) -> None:
        """Record one gain of ``sensor_id`` (non-finite gains are ignored)."""
        if not (math.isfinite(gain.real) and math.isfinite(gain.imag)):
            return
        self._gains.setdefault(sensor_id, deque(maxlen=self.history)).append(gain)
        self._diagnosed.pop(sensor_id, None)

    def diagnosis(self, sensor_id: str) -> SensorFault | None:
        """The fault ``sensor_id``'s gains agree on, or None (computed once per new gain)."""
        if sensor_id not in self._diagnosed:
            self._diagnose_new([sensor_id])
        return self._diagnosed[sensor_id]

    def _diagnose_new(self, sensor_ids: Sequence[str]) -> None:
        """Diagnose the sensors ``sensor_ids`` (distinct, none diagnosed since its last gain)
        into ``_diagnosed`` (bounded: cleared at ``MAX_DIAGNOSED`` entries): the sensors with
        as many gains as one another together, as one array (issue 24: an update's VIV-sized
        fits give every sensor a new gain, and each was diagnosed with its own array calls).
        Row by row the same values as one sensor's alone: counts, and medians of the same
        magnitudes (:func:`~vivride_ros.estimation.spectrum.median`)."""
        if len(self._diagnosed) + len(sensor_ids) > MAX_DIAGNOSED:
            self._diagnosed.clear()
        by_count: dict[int, list[str]] = {}
        for sid in sensor_ids:
            g = self._gains.get(sid)
            if not g or len(g) < self.min_count:
                self._diagnosed[sid] = None
            else:
                by_count.setdefault(len(g), []).append(sid)
        for count, sids in by_count.items():
            arr = np.array([tuple(self._gains[sid]) for sid in sids])  # (sensors, count)
            mag = np.abs(arr)
            need = self.agree * count
            neg = arr.real < 0
            signs = np.count_nonzero(neg, axis=1).tolist()
            high = np.count_nonzero(mag > SCALE_TOLERANCE, axis=1).tolist()
            low = np.count_nonzero(mag < 1 / SCALE_TOLERANCE, axis=1).tolist()
            for i, sid in enumerate(sids):
                d = None
                if signs[i] >= need:
                    d = SensorFault(sid, "sign", median(mag[i][neg[i]]), count)
                elif high[i] >= need or low[i] >= need:
                    d = SensorFault(sid, "scale", median(mag[i]), count)
                self._diagnosed[sid] = d

    def faults(self, sensor_ids: Sequence[str]) -> dict[str, SensorFault]:
        """Every diagnosed fault among ``sensor_ids`` (those with new gains diagnosed
        together)."""
        new = [sid for sid in dict.fromkeys(sensor_ids) if sid not in self._diagnosed]
        if new:
            self._diagnose_new(new)
        out = {}
        for sid in sensor_ids:
            d = self._diagnosed.get(sid)
            if d is None and sid not in self._diagnosed:  # (cleared meanwhile: bounded)
                d = self.diagnosis(sid)
            if d is not None:
                out[sid] = d
        return out


def describe_fit(fit: ModalFit, frequency_hz: float, matched: int, modes: Sequence[Mode],
                 sensor_ids: Sequence[str]) -> str:
    """One sentence on the shape check and what the amplitude rests on, for /diagnostics and
    the advisory's reason, e.g. ``measured shape at 0.328 Hz fits M5 with MAC 0.31; no
    configured mode fits better than 0.40; amplitude: the largest sensor amplitude (floor)``.
    Empty when there is no model; says so when the SNR is too low to check."""
    if not modes:
        return ""
    head = f"measured shape at {frequency_hz:.3f} Hz"
    if not fit.checkable:
        return f"{head} not checked (SNR too low: noise could cost {fit.noise_deficit:.2g} of MAC)"
    if matched >= 0:
        parts = [f"{head} fits {mode_label(modes, matched)} with MAC {fit.mac:.2f}"]
    else:
        parts = [f"{head}: no configured mode at this frequency"]
    if not fit.shape_ok:
        if fit.alternative_index >= 0:
            parts.append(f"best alternative {mode_label(modes, fit.alternative_index)} "
                         f"with MAC {fit.alternative_mac:.2f}")
        else:
            parts.append("no other configured mode near this frequency")
    if fit.explained_sensor >= 0:
        sid = sensor_ids[fit.explained_sensor]
        parts.append(f"without {sid} MAC {fit.explained_mac:.2f}")
    if fit.basis == "floor" and matched < 0 and far_from_modes(frequency_hz, modes):
        parts.append("amplitude: the largest sensor amplitude, a floor (no shape: its 1-sigma "
                     "allows for sensors spread along an unknown wave)")
    elif fit.basis == "floor" and not fit.shape_ok:
        parts.append("amplitude: the largest sensor amplitude (floor)")
    elif fit.basis == "wave":
        parts.append(f"amplitude from the standing wave within one half-wave of "
                     f"{mode_label(modes, fit.basis_mode_index)}'s that fits best "
                     f"(MAC {fit.wave_mac:.2f})")
    elif fit.basis == "mode" and fit.basis_mode_index >= 0:
        parts.append(f"amplitude from the shape of {mode_label(modes, fit.basis_mode_index)}")
    elif fit.excluded:
        ids = ", ".join(sensor_ids[i] for i in fit.excluded)
        parts.append(f"amplitude from {mode_label(modes, fit.basis_mode_index)} without {ids}")
    return "; ".join(parts)
