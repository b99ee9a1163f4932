"""Synthetic bridge-deck vertical accelerations with a truth record (behind ``vivride synth``).

Pure numpy/scipy, no ROS. The deck is a sum of vertical modes, each with a mode shape
``psi_n(x)`` (max |psi| = 1) sampled at the sensor chainages ``x_m``:

``a(x, t) = sum_c psi_c(x) * d2/dt2[A_c(t) sin(phi_c(t))]``      (VIV, locked-in modes)
``        + sum_n psi_n(x) * b_n(t)``                             (buffeting, every mode)
``        + r(x, t) + trucks(x, t)``                              (traffic, 1-5 Hz)
``        + offset(x) [+ g] + noise``                             (sensor)

then sensor faults (spikes, saturation, dropouts, dead sensors, clock offsets) are applied.

VIV
    ``A_c(t)`` is the displacement amplitude at the mode's antinode, interpolated through
    breakpoints ``[(t_s, amplitude_m), ...]``; the frequency ``f_c(t)`` likewise through
    ``[(t_s, frequency_hz), ...]`` and ``phi_c(t) = phi_0 + 2 pi int_0^t f_c`` (integrated
    analytically, so the phase is continuous through any frequency change). The acceleration is
    the exact second derivative

    ``u'' = A'' sin(phi) + 2 A' phi' cos(phi) + A (phi'' cos(phi) - phi'^2 sin(phi))``.

    With the default ``envelope="smoothstep"`` the curves pass through the breakpoints with a
    cubic ``3u^2 - 2u^3`` between them, so ``A`` and ``f`` are C1 and ``u''`` is exact everywhere.
    With ``envelope="linear"`` (truly piecewise-linear) ``A'`` jumps at a breakpoint and the
    exact ``u''`` holds a Dirac impulse of weight ``dA' sin(phi)`` there, which sampling cannot
    represent and which is omitted: the velocity then misses a step of at most |dA'| (e.g.
    0.3 m / 240 s = 1.3 mm/s against a VIV velocity amplitude of 0.6 m/s). A mode switch is two
    components on two modes whose envelopes cross-fade (one decays while the other grows).

Buffeting
    Each mode's acceleration is Gaussian white noise filtered by the SDOF resonator
    ``H(w) = 2 zeta w_n (i w) / (w_n^2 - w^2 + 2 i zeta w_n w)`` (the velocity response of a
    lightly damped oscillator driven by white noise, normalised to unit peak gain: a peak at
    ``f_n`` with half-power bandwidth ``2 zeta f_n``), applied by FFT (circular, so the process is
    stationary from the first sample, no start-up transient) and scaled to the requested rms.

Traffic
    Per sensor, independent Gaussian noise band-limited by FFT to ``band_hz`` (default 1-5 Hz),
    plus heavy vehicles: Poisson arrivals, entering at either end and moving at road speed; when
    a vehicle passes a sensor it adds a decaying burst
    ``p * (d/tau) exp(1 - d/tau) sin(2 pi f_b d + theta)``, ``d = t - t_pass >= 0`` (peak ``p`` at
    ``d = tau``). Vehicles do not excite the global modes here.

Faults
    A sample the sensor did not deliver is NaN in ``accel_ms2`` (dropouts, dead sensors);
    :attr:`SynthResult.valid_mask` is ``~isnan``. A writer should skip NaN samples (Imu: no
    message; AccelerationBlock: split the block or mark it). A gain multiplies everything a
    sensor reports by ``factor`` (-1: mounted upside down; 2: calibration off by 2x; gravity
    included), while the truth keeps the deck's real motion. Spikes add isolated values of
    ``+-magnitude_ms2`` to single samples; saturation clips the reported value to
    ``[-limit, +limit]`` (gravity included when it is) or, ``about="gravity"``, to
    ``g +- limit`` (an Imu whose dynamic range about its rest reading is ``limit``). A stuck
    sensor keeps publishing one value
    (its last reading before the fault, or the value given) from a time on. A sideways mount
    (sensor_msgs/Imu or AccelStamped output) puts the vertical motion, and gravity when
    included, on another axis (x or y) of the messages, while z carries only lateral noise:
    :attr:`SynthResult.axes_ms2` holds such a sensor's three axes, which the writer writes. A clock offset shifts a sensor's
    stamps against the log times from a given time (:class:`ClockOffset`); the samples and the
    truth keep the true time.

Timestamps
    Samples are taken at the nominal times ``k / fs``; with ``jitter_rms_s > 0`` only the
    reported stamps ``t_s`` are perturbed (Gaussian, clipped to +-0.45/fs so they stay
    increasing), as with receive-time stamping.

Random streams
    One seed; independent child streams (:class:`numpy.random.SeedSequence`) for buffeting,
    broadband traffic, trucks, noise, faults and jitter, so switching one part off leaves the
    others' realisations unchanged. The same arguments and seed give identical output.

Expected advisory levels (``truth["expected_levels"]``): see :class:`LevelRule`.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

#: Standard gravity (m/s^2), added on z for sensor_msgs/Imu output (ISO 80000-3).
STANDARD_GRAVITY_MS2 = 9.80665
#: ROS type names used in :attr:`SynthResult.message_type`.
ACCELERATION_BLOCK = "vivride_msgs/msg/AccelerationBlock"
IMU = "sensor_msgs/msg/Imu"
ACCEL_STAMPED = "geometry_msgs/msg/AccelStamped"
MESSAGE_TYPES = (ACCELERATION_BLOCK, IMU, ACCEL_STAMPED)

#: Default bridge: a ~1700 m suspension bridge (1650 m span, as config/bridge.yaml), vertical
#: bending modes (Hz).
DEFAULT_SPAN_M = 1650.0
DEFAULT_MODE_FREQUENCIES_HZ = (
    0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557,
)
#: Half-wave numbers of the fallback sinusoidal shapes, one per default mode, the same as
#: config/bridge.yaml so that bags made with the fallback and a node using ``load_bridge()``
#: agree. A suspension bridge's lowest vertical mode is usually antisymmetric (2 half-waves, no
#: cable stretching), followed by the first symmetric one (1), then one more half-wave per mode
#: (bridge.yaml skips 10 for the top two). So 0.276 Hz -> 7, 0.328 Hz -> 8, 0.381 Hz -> 9.
DEFAULT_HALF_WAVES = (2, 1, 3, 4, 5, 6, 7, 8, 9, 11, 12)

LEVELS = ("NORMAL", "SPEED_LIMIT", "CLOSURE")
ANY_LEVEL = "ANY"
_ENVELOPES = ("smoothstep", "linear")


class ModeLike(Protocol):
    """Anything with a natural frequency and a mode shape normalised to max |psi| = 1.

    The shape is read from ``shape(x_m)``, else ``psi(x_m)`` (``comfort.bridge.BridgeMode``),
    else by calling the object: see :func:`mode_shape`.
    """

    @property
    def frequency_hz(self) -> float: ...


def mode_shape(mode: ModeLike, x_m: np.ndarray) -> np.ndarray:
    """Shape of ``mode`` at chainages ``x_m`` (m) as a float array of the same length."""
    x = np.asarray(x_m, dtype=float)
    for attr in ("shape", "psi"):
        fn = getattr(mode, attr, None)
        if callable(fn):
            return np.asarray(fn(x), dtype=float).reshape(x.shape)
    if callable(mode):
        return np.asarray(mode(x), dtype=float).reshape(x.shape)
    raise ValueError(f"mode {mode!r}: needs a shape(x_m) or psi(x_m) method")


@dataclass(frozen=True)
class SinusoidalMode:
    """Fallback vertical mode ``psi(x) = sin(half_waves * pi * x / span_m)`` (max |psi| = 1)."""

    frequency_hz: float
    half_waves: int
    span_m: float = DEFAULT_SPAN_M

    def __post_init__(self) -> None:
        _check_range("frequency_hz", self.frequency_hz, gt=0.0)
        _check_range("span_m", self.span_m, gt=0.0)
        if int(self.half_waves) != self.half_waves or self.half_waves < 1:
            raise ValueError(f"half_waves must be an integer >= 1, got {self.half_waves!r}")

    def shape(self, x_m: np.ndarray) -> np.ndarray:
        """Mode shape at chainages ``x_m`` (m), dimensionless."""
        return np.sin(self.half_waves * np.pi * np.asarray(x_m, dtype=float) / self.span_m)


def default_bridge_modes(span_m: float = DEFAULT_SPAN_M) -> list[SinusoidalMode]:
    """The default bridge's vertical modes with sinusoidal shapes (:data:`DEFAULT_HALF_WAVES`)."""
    return [
        SinusoidalMode(f, n, span_m)
        for f, n in zip(DEFAULT_MODE_FREQUENCIES_HZ, DEFAULT_HALF_WAVES, strict=True)
    ]


def mode_for_frequency(
    modes: Sequence[ModeLike], frequency_hz: float, tolerance_hz: float = 0.02
) -> ModeLike:
    """The mode whose natural frequency is nearest ``frequency_hz`` (within ``tolerance_hz``)."""
    if not modes:
        raise ValueError("modes: need at least one mode")
    freqs = np.array([float(m.frequency_hz) for m in modes])
    k = int(np.argmin(np.abs(freqs - frequency_hz)))
    if abs(freqs[k] - frequency_hz) > tolerance_hz:
        raise ValueError(
            f"frequency_hz={frequency_hz:g}: no mode within {tolerance_hz:g} Hz; "
            f"modes are at {', '.join(f'{f:g}' for f in freqs)} Hz"
        )
    return modes[k]


# --------------------------------------------------------------------------------------------
# validation helpers


def _check_range(
    name: str,
    value: float,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
) -> float:
    """Return ``value`` as float, or raise ValueError naming it and the allowed range."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    lo = f"> {gt:g}" if gt is not None else (f">= {ge:g}" if ge is not None else "")
    hi = f"< {lt:g}" if lt is not None else (f"<= {le:g}" if le is not None else "")
    allowed = " and ".join(s for s in (lo, hi) if s) or "finite"
    ok = math.isfinite(v)
    ok = ok and (gt is None or v > gt) and (ge is None or v >= ge)
    ok = ok and (lt is None or v < lt) and (le is None or v <= le)
    if not ok:
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return v


# --------------------------------------------------------------------------------------------
# piecewise curves (envelopes and frequency schedules)


@dataclass(frozen=True)
class PiecewiseCurve:
    """A curve through breakpoints ``[(t_s, value), ...]``, held constant outside them.

    ``kind="linear"`` interpolates linearly; ``kind="smoothstep"`` uses ``v_i + dv (3u^2 - 2u^3)``
    on each interval (``u`` from 0 to 1), which is C1 with zero slope at the breakpoints. Value,
    first and second time derivatives and the integral from ``t = 0`` are all analytic.
    """

    times_s: np.ndarray
    values: np.ndarray
    kind: str = "smoothstep"

    @classmethod
    def from_breakpoints(
        cls, breakpoints: Sequence[Sequence[float]], kind: str = "smoothstep", name: str = "curve"
    ) -> PiecewiseCurve:
        """Validate ``[(t_s, value), ...]`` (times strictly increasing, all finite)."""
        if kind not in _ENVELOPES:
            raise ValueError(
                f"{name}: envelope must be one of {', '.join(_ENVELOPES)}, got {kind!r}"
            )
        try:
            arr = np.asarray(breakpoints, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: breakpoints must be (t_s, value) pairs") from None
        if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
            raise ValueError(
                f"{name}: breakpoints must be a non-empty list of (t_s, value) pairs, "
                f"got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: breakpoints must be finite, got {arr.tolist()}")
        if np.any(np.diff(arr[:, 0]) <= 0):
            raise ValueError(
                f"{name}: breakpoint times must be strictly increasing, got {arr[:, 0].tolist()}"
            )
        return cls(arr[:, 0].copy(), arr[:, 1].copy(), kind)

    def _locate(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interval index, local coordinate ``u`` in [0, 1] and interval length, per time."""
        tb = self.times_s
        if tb.size == 1:
            zeros = np.zeros(t_s.shape)
            return np.zeros(t_s.shape, dtype=int), zeros, np.ones(t_s.shape)
        i = np.clip(np.searchsorted(tb, t_s, side="right") - 1, 0, tb.size - 2)
        h = tb[i + 1] - tb[i]
        u = np.clip((t_s - tb[i]) / h, 0.0, 1.0)
        return i, u, h

    def _s(self, u: np.ndarray, order: int) -> np.ndarray:
        if self.kind == "linear":
            return [u, np.ones_like(u), np.zeros_like(u), 0.5 * u**2][order]
        if order == 0:
            return 3 * u**2 - 2 * u**3
        if order == 1:
            return 6 * u - 6 * u**2
        if order == 2:
            return 6 - 12 * u
        return u**3 - 0.5 * u**4  # order 3: integral of s from 0 to u

    def _parts(
        self, t_s: np.ndarray, inside_only: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Interval index, ``u``, interval length and value step per time; with
        ``inside_only`` the step is zeroed outside the breakpoints (flat extrapolation)."""
        t = np.asarray(t_s, dtype=float)
        i, u, h = self._locate(t)
        v = self.values
        dv = np.diff(v)[i] if v.size > 1 else np.zeros(t.shape)
        if inside_only:
            dv = dv * ((t >= self.times_s[0]) & (t <= self.times_s[-1]))
        return i, u, h, dv

    def value(self, t_s: np.ndarray) -> np.ndarray:
        """Curve value at ``t_s``."""
        i, u, _, dv = self._parts(t_s, inside_only=False)
        return self.values[i] + dv * self._s(u, 0)

    def derivative(self, t_s: np.ndarray) -> np.ndarray:
        """First time derivative (per second) at ``t_s``."""
        _, u, h, dv = self._parts(t_s, inside_only=True)
        return dv * self._s(u, 1) / h

    def second_derivative(self, t_s: np.ndarray) -> np.ndarray:
        """Second time derivative (per second^2) at ``t_s`` (Dirac terms of ``linear`` omitted)."""
        _, u, h, dv = self._parts(t_s, inside_only=True)
        return dv * self._s(u, 2) / h**2

    def integral(self, t_s: np.ndarray) -> np.ndarray:
        """``int_0^t value dt'`` (analytic; constant extrapolation outside the breakpoints)."""
        t = np.asarray(t_s, dtype=float)
        return self._antiderivative(t) - self._antiderivative(np.zeros(1))[0]

    def _antiderivative(self, t: np.ndarray) -> np.ndarray:
        tb, v = self.times_s, self.values
        if tb.size == 1:
            return v[0] * (t - tb[0])
        h_all = np.diff(tb)
        cum = np.concatenate([[0.0], np.cumsum(h_all * (v[:-1] + 0.5 * np.diff(v)))])
        i, u, h = self._locate(t)
        dv = np.diff(v)[i]
        inside = h * (v[i] * u + dv * self._s(u, 3))
        out = cum[i] + inside
        out = np.where(t < tb[0], v[0] * (t - tb[0]), out)
        out = np.where(t > tb[-1], cum[-1] + v[-1] * (t - tb[-1]), out)
        return out


# --------------------------------------------------------------------------------------------
# VIV


@dataclass(frozen=True)
class VivComponent:
    """One locked-in mode.

    ``amplitude_breakpoints``: ``[(t_s, amplitude_m), ...]`` displacement amplitude at the
    antinode (where |psi| = 1). ``frequency_breakpoints``: ``[(t_s, frequency_hz), ...]``, default
    the mode's natural frequency throughout; a frequency change is given as two breakpoints a
    short time apart (a ramp). ``phase_rad``: phase at ``t = 0``. ``envelope``: interpolation of
    both curves, ``"smoothstep"`` (exact second derivative) or ``"linear"``.
    """

    mode: ModeLike
    amplitude_breakpoints: Sequence[tuple[float, float]]
    frequency_breakpoints: Sequence[tuple[float, float]] | None = None
    phase_rad: float = 0.0
    envelope: str = "smoothstep"

    def amplitude_curve(self) -> PiecewiseCurve:
        """Validated amplitude envelope (m); amplitudes must be in [0, 10] m."""
        c = PiecewiseCurve.from_breakpoints(
            self.amplitude_breakpoints, self.envelope, "amplitude_breakpoints"
        )
        for a in c.values:
            _check_range("amplitude_breakpoints amplitude_m", a, ge=0.0, le=10.0)
        return c

    def frequency_curve(self) -> PiecewiseCurve:
        """Validated frequency schedule (Hz); frequencies must be in (0, 20] Hz."""
        bps = self.frequency_breakpoints
        if bps is None:
            bps = [(0.0, float(self.mode.frequency_hz))]
        c = PiecewiseCurve.from_breakpoints(bps, self.envelope, "frequency_breakpoints")
        for f in c.values:
            _check_range("frequency_breakpoints frequency_hz", f, gt=0.0, le=20.0)
        return c


def viv_amplitude_m(component: VivComponent, t_s: np.ndarray) -> np.ndarray:
    """Antinode displacement amplitude ``A(t)`` (m)."""
    return component.amplitude_curve().value(t_s)


def viv_frequency_hz(component: VivComponent, t_s: np.ndarray) -> np.ndarray:
    """Instantaneous VIV frequency ``f(t)`` (Hz)."""
    return component.frequency_curve().value(t_s)


def viv_phase_rad(component: VivComponent, t_s: np.ndarray) -> np.ndarray:
    """Phase ``phi(t) = phi_0 + 2 pi int_0^t f`` (rad), continuous through frequency changes."""
    return component.phase_rad + 2 * np.pi * component.frequency_curve().integral(t_s)


def viv_displacement_m(component: VivComponent, t_s: np.ndarray) -> np.ndarray:
    """Antinode displacement ``u(t) = A(t) sin(phi(t))`` (m)."""
    return viv_amplitude_m(component, t_s) * np.sin(viv_phase_rad(component, t_s))


def viv_acceleration_ms2(component: VivComponent, t_s: np.ndarray) -> np.ndarray:
    """Antinode acceleration: the exact second derivative of ``A(t) sin(phi(t))`` (m/s^2)."""
    t = np.asarray(t_s, dtype=float)
    a_c, f_c = component.amplitude_curve(), component.frequency_curve()
    amp, d_amp, dd_amp = a_c.value(t), a_c.derivative(t), a_c.second_derivative(t)
    phi = component.phase_rad + 2 * np.pi * f_c.integral(t)
    w, dw = 2 * np.pi * f_c.value(t), 2 * np.pi * f_c.derivative(t)
    s, c = np.sin(phi), np.cos(phi)
    return dd_amp * s + 2 * d_amp * w * c + amp * (dw * c - w**2 * s)


# --------------------------------------------------------------------------------------------
# buffeting, traffic, noise, faults: specifications


@dataclass(frozen=True)
class BuffetingSpec:
    """Random modal response.

    ``rms_ms2``: root-sum-square over the modes of each mode's antinode acceleration rms
    (m/s^2); a sensor sees less, weighted by the shapes. ``damping_ratio``: one value or one per
    mode, each in (0, 0.2]. ``mode_weights``: relative antinode rms per mode (default equal).
    """

    rms_ms2: float = 0.01
    damping_ratio: float | Sequence[float] = 0.01
    mode_weights: Sequence[float] | None = None


@dataclass(frozen=True)
class TrafficSpec:
    """Traffic-induced vibration: band-limited noise per sensor plus heavy-vehicle bursts.

    ``broadband_rms_ms2``: rms of the band-limited noise at each sensor; ``band_hz``: its band.
    ``trucks_per_min``: mean Poisson arrival rate of heavy vehicles (both directions together);
    ``truck_peak_ms2``: median burst peak (log-normal scatter, sigma 0.3); ``truck_speed_kmh``:
    road speed; ``truck_decay_s``: burst time constant ``tau``; ``truck_carrier_hz``: range of
    the burst frequency (uniform).
    """

    broadband_rms_ms2: float = 0.01
    band_hz: tuple[float, float] = (1.0, 5.0)
    trucks_per_min: float = 1.0
    truck_peak_ms2: float = 0.08
    truck_speed_kmh: float = 80.0
    truck_decay_s: float = 0.8
    truck_carrier_hz: tuple[float, float] = (2.0, 4.0)


@dataclass(frozen=True)
class Dropout:
    """Sensor ``sensor_id`` delivers nothing (NaN) for ``t_start_s <= t < t_end_s``."""

    sensor_id: str
    t_start_s: float
    t_end_s: float


@dataclass(frozen=True)
class Spikes:
    """``count`` isolated samples of ``sensor_id`` get ``+-magnitude_ms2`` added (random times
    within ``[t_start_s, t_end_s)``, default the whole record, at least 1 s apart)."""

    sensor_id: str
    count: int = 5
    magnitude_ms2: float = 20.0
    t_start_s: float = 0.0
    t_end_s: float | None = None


#: Where a :class:`Saturation` clips: about zero, or about the gravity the sensor reads at rest.
SATURATION_ABOUT = ("zero", "gravity")


@dataclass(frozen=True)
class Saturation:
    """Sensor ``sensor_id`` reports at most ``limit_ms2`` away from its centre (clipped).

    ``about="zero"``: the reported value is clipped to ``[-limit, +limit]`` (gravity included
    when it is: with gravity on z that is a sensor pinned at its limit). ``about="gravity"``: to
    ``g +- limit`` (a sensor whose dynamic range about its rest reading, the 9.81 m/s^2 an Imu
    carries, is ``limit_ms2``); it needs ``include_gravity``.
    """

    sensor_id: str
    limit_ms2: float
    about: str = "zero"


@dataclass(frozen=True)
class DeadSensor:
    """Sensor ``sensor_id`` delivers nothing at all (all NaN)."""

    sensor_id: str


@dataclass(frozen=True)
class Gain:
    """Sensor ``sensor_id`` reports ``factor`` times what it should (a configuration fault:
    -1 for a sensor mounted upside down, 2 for a calibration off by 2x)."""

    sensor_id: str
    factor: float


@dataclass(frozen=True)
class Stuck:
    """Sensor ``sensor_id`` keeps publishing one value from ``t_start_s`` (to ``t_end_s``, default
    the end): ``value_ms2``, or (None) its last reading before ``t_start_s`` (a frozen driver)."""

    sensor_id: str
    t_start_s: float
    t_end_s: float | None = None
    value_ms2: float | None = None


@dataclass(frozen=True)
class Sideways:
    """Sensor ``sensor_id`` is mounted with its ``axis`` (x or y) pointing up (``sign`` -1: down):
    sensor_msgs/Imu and AccelStamped output carry its vertical motion (and gravity when
    included) on that axis, and lateral noise of the sensor noise's rms on the other two."""

    sensor_id: str
    axis: str = "x"
    sign: float = 1.0


@dataclass(frozen=True)
class ClockOffset:
    """Sensor ``sensor_id``'s clock runs ``offset_s`` ahead of the logging (receive) clock from
    ``t_start_s`` on (negative: behind): an unsynchronised logger or driver. Only its stamps
    move (:meth:`SynthResult.stamps_of`, as :func:`~vivride_ros.scenarios.writer.write_scenario`
    writes them); the log times (when a message is received) and the truth keep the true time.
    Offsets of one sensor add up from their starts (a clock that steps twice)."""

    sensor_id: str
    offset_s: float
    t_start_s: float = 0.0


Fault = Dropout | Spikes | Saturation | DeadSensor | Gain | Stuck | Sideways | ClockOffset


# --------------------------------------------------------------------------------------------
# expected advisory levels


@dataclass(frozen=True)
class LevelRule:
    """How ``expected_levels`` are derived from the true VIV (documented, deliberately simple).

    At each truth time step and for each VIV component with amplitude ``A`` and frequency ``f``:

    - ``A <= quiet_amplitude_m``: NORMAL;
    - ``A > closure_coefficient_m_hz / f`` (the closure amplitude, default ``0.04/f`` m, the
      design-code limit for vertical bending VIV): CLOSURE;
    - otherwise ``comfort_level_fn(f, A)`` (the caller's comfort model, returning NORMAL,
      SPEED_LIMIT, CLOSURE, or ANY where it cannot say, e.g. beyond its frequencies), or ANY
      when none is given;
    - and CLOSURE becomes *possible* (never required) when ``clearance_time_s > 0`` and the
      true amplitude, at least ``forecast_min_fraction`` of the closure amplitude and growing at
      its true rate ``dA/dt`` (from the truth timeline), reaches the closure amplitude within
      ``clearance_time_s`` (linear extrapolation): the node's forecast may escalate there (it
      needs a significant, persistent growth estimate first), and nowhere else.

    The rule is evaluated at ``A (1 - tolerance)`` and ``A (1 + tolerance)`` (the growth rate
    scaled alike for the forecast): near a threshold an estimate may fall on either side, so each step has a
    lowest and a highest possible level (ANY from ``comfort_level_fn`` spans all three). Several
    components: the highest of the lowest levels; the highest of the highest levels, or CLOSURE
    when two components could each restrict (their speed bands may not overlap).

    The node decides with an estimation lag of at most ``window_s`` and holds a decision for
    ``deescalation_hold_s``: its advisory at ``t`` is certainly at least the level that held at
    every step of some ``[d - window_s, d]`` with ``d`` in ``[t - hold, t]``, and at most the
    highest possible level over ``[t - hold - window_s, t]``. Where the two bounds agree the
    expected level is that; elsewhere ANY. So an escalation is expected ``window_s`` after it
    begins, and after a de-escalation the higher level is expected for the hold, then ANY for
    ``window_s``. ``initial_any_s``: the start of the record that is ANY (0 by default).
    """

    closure_coefficient_m_hz: float = 0.04
    window_s: float = 60.0
    deescalation_hold_s: float = 0.0
    tolerance: float = 0.1
    quiet_amplitude_m: float = 1e-3
    initial_any_s: float = 0.0
    comfort_level_fn: Callable[[float, float], str] | None = None
    clearance_time_s: float = 0.0
    forecast_min_fraction: float = 0.5

    def validate(self) -> None:
        """Raise ValueError naming a value out of range."""
        _check_range("closure_coefficient_m_hz", self.closure_coefficient_m_hz, gt=0.0)
        _check_range("window_s", self.window_s, ge=0.0)
        _check_range("deescalation_hold_s", self.deescalation_hold_s, ge=0.0)
        _check_range("tolerance", self.tolerance, ge=0.0, lt=1.0)
        _check_range("quiet_amplitude_m", self.quiet_amplitude_m, ge=0.0)
        _check_range("initial_any_s", self.initial_any_s, ge=0.0)
        _check_range("clearance_time_s", self.clearance_time_s, ge=0.0)
        _check_range("forecast_min_fraction", self.forecast_min_fraction, ge=0.0, le=1.0)

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable description of the rule (for the truth record)."""
        fn = self.comfort_level_fn
        return {
            "closure_amplitude": f"{self.closure_coefficient_m_hz:g} / frequency_hz (m)",
            "closure_coefficient_m_hz": self.closure_coefficient_m_hz,
            "window_s": self.window_s,
            "deescalation_hold_s": self.deescalation_hold_s,
            "tolerance": self.tolerance,
            "quiet_amplitude_m": self.quiet_amplitude_m,
            "initial_any_s": self.initial_any_s,
            "comfort_level_fn": None if fn is None else getattr(fn, "__qualname__", repr(fn)),
            "clearance_time_s": self.clearance_time_s,
            "forecast_min_fraction": self.forecast_min_fraction,
        }

    def forecast_possible(self, frequency_hz: float, amplitude_m: float, growth_m_s: float) -> bool:
        """Could the node's closure forecast escalate at this amplitude and growth rate?"""
        closure = self.closure_coefficient_m_hz / frequency_hz
        return (self.clearance_time_s > 0 and growth_m_s > 0
                and amplitude_m >= self.forecast_min_fraction * closure
                and amplitude_m + growth_m_s * self.clearance_time_s > closure)

    def level(self, frequency_hz: float, amplitude_m: float) -> str:
        """Level for one component at one amplitude (no tolerance, no forecast)."""
        if amplitude_m <= self.quiet_amplitude_m:
            return "NORMAL"
        closure = self.closure_coefficient_m_hz / frequency_hz
        if amplitude_m > closure:
            return "CLOSURE"
        if self.comfort_level_fn is None:
            return ANY_LEVEL
        lv = self.comfort_level_fn(float(frequency_hz), float(amplitude_m))
        if lv not in LEVELS and lv != ANY_LEVEL:  # ANY: the comfort oracle cannot say (there)
            raise ValueError(f"comfort_level_fn returned {lv!r}; allowed: "
                             f"{', '.join(LEVELS)}, {ANY_LEVEL}")
        return lv


def _interval(level: str) -> tuple[int, int]:
    """(lowest, highest) level index a rule answer allows (ANY: all three)."""
    return (0, len(LEVELS) - 1) if level == ANY_LEVEL else (LEVELS.index(level),) * 2


def _causal(x: np.ndarray, w: int, fn: Callable[..., np.ndarray]) -> np.ndarray:
    """``fn`` over the causal window ``x[k - w .. k]`` of every ``k`` (the record is taken to have
    been in its first state before it starts)."""
    padded = np.concatenate([np.full(w, x[0], dtype=x.dtype), x])
    return fn(np.lib.stride_tricks.sliding_window_view(padded, w + 1), axis=1)


def expected_levels(
    t_s: np.ndarray,
    frequency_hz: np.ndarray,
    amplitude_m: np.ndarray,
    rule: LevelRule,
    end_s: float | None = None,
) -> list[dict[str, Any]]:
    """Expected advisory levels as segments ``{t_start_s, t_end_s, level}``.

    ``t_s`` (k,) is the truth grid (uniform step); ``frequency_hz`` and ``amplitude_m`` (k, c) the
    true frequency and antinode amplitude of each of ``c`` VIV components (c may be 0). The last
    segment ends at ``end_s`` (default one step after the last grid time). See :class:`LevelRule`.
    """
    rule.validate()
    t = np.asarray(t_s, dtype=float)
    f = np.asarray(frequency_hz, dtype=float).reshape(t.size, -1)
    a = np.asarray(amplitude_m, dtype=float).reshape(t.size, -1)
    if t.size == 0:
        return []
    step = float(t[1] - t[0]) if t.size > 1 else 1.0
    tol = rule.tolerance
    g = np.gradient(a, t, axis=0) if t.size > 1 else np.zeros_like(a)
    lo = np.zeros(t.size, dtype=np.int8)
    hi = np.zeros(t.size, dtype=np.int8)
    for k in range(t.size):
        lows, highs = [0], [0]
        for c in range(f.shape[1]):
            a_lo, _ = _interval(rule.level(f[k, c], a[k, c] * (1 - tol)))
            _, a_hi = _interval(rule.level(f[k, c], a[k, c] * (1 + tol)))
            if rule.forecast_possible(f[k, c], a[k, c] * (1 + tol), g[k, c] * (1 + tol)):
                a_hi = len(LEVELS) - 1
            lows.append(a_lo)
            highs.append(a_hi)
        lo[k] = max(lows)
        restricting = sum(1 for h in highs if h >= 1)
        hi[k] = len(LEVELS) - 1 if restricting >= 2 else max(highs)
    w_n = int(round(rule.window_s / step))
    h_n = int(round(rule.deescalation_hold_s / step))
    held = _causal(lo, w_n, np.min)            # certain over the whole lag window
    lower = _causal(held, h_n, np.max)         # ... for some decision within the hold
    upper = _causal(hi, h_n + w_n, np.max)     # highest possible within hold + lag
    early = t < t[0] + rule.initial_any_s
    final = [LEVELS[int(lower[k])] if lower[k] == upper[k] and not early[k] else ANY_LEVEL
             for k in range(t.size)]
    end = float(t[-1] + step) if end_s is None else float(end_s)
    segments: list[dict[str, Any]] = []
    start = 0
    for k in range(1, t.size + 1):
        if k == t.size or final[k] != final[start]:
            seg_end = end if k == t.size else float(t[k])
            segments.append(
                {"t_start_s": float(t[start]), "t_end_s": seg_end, "level": final[start]}
            )
            start = k
    return segments


# --------------------------------------------------------------------------------------------
# result


@dataclass
class SynthResult:
    """Deck vertical accelerations at the sensors and the truth behind them.

    ``t_s`` (n,) sample stamps (s); ``sensor_ids`` (m) frame ids; ``x_m`` (m,) chainages (m);
    ``accel_ms2`` (n, m) vertical acceleration (m/s^2, NaN = not delivered); ``truth`` a
    JSON-serialisable dict (``json.dumps(truth, allow_nan=False)`` works); ``message_type`` the
    ROS type it is meant to be written as; ``gravity_included`` whether +g is on z.
    """

    t_s: np.ndarray
    sensor_ids: list[str]
    x_m: np.ndarray
    accel_ms2: np.ndarray
    truth: dict[str, Any]
    fs_hz: float
    message_type: str = ACCELERATION_BLOCK
    gravity_included: bool = False
    #: sensor id -> its (n, 3) readings on x, y, z, for the sensors not mounted z-up
    #: (:class:`Sideways`); the others read ``accel_ms2`` on z
    axes_ms2: dict[str, np.ndarray] | None = None
    #: the sensors' clock faults (:class:`ClockOffset`), applied by :meth:`stamps_of`
    clock_offsets: tuple[ClockOffset, ...] = ()
    #: the anemometers' records (:class:`~vivride_ros.scenarios.wind.WindSeries`), or None
    wind: Any = None

    def stamps_of(self, sensor_index: int) -> np.ndarray:
        """The stamps sensor ``sensor_index`` reports: :attr:`t_s` plus its clock offsets from
        their start times (:class:`ClockOffset`), s."""
        sid = self.sensor_ids[sensor_index]
        t = self.t_s
        for c in self.clock_offsets:
            if c.sensor_id == sid:
                t = t + np.where(self.t_s - self.t_s[0] >= c.t_start_s, c.offset_s, 0.0)
        return t

    def __post_init__(self) -> None:
        n, m = self.t_s.shape[0], len(self.sensor_ids)
        if self.accel_ms2.shape != (n, m) or self.x_m.shape != (m,):
            raise ValueError(
                f"inconsistent shapes: t_s {self.t_s.shape}, {m} sensor_ids, x_m {self.x_m.shape}, "
                f"accel_ms2 {self.accel_ms2.shape}"
            )
        if self.message_type not in MESSAGE_TYPES:
            raise ValueError(
                f"message_type must be one of {', '.join(MESSAGE_TYPES)}, got {self.message_type!r}"
            )

    @property
    def valid_mask(self) -> np.ndarray:
        """(n, m) True where a sample was delivered (not NaN)."""
        return ~np.isnan(self.accel_ms2)

    @property
    def duration_s(self) -> float:
        """Record length ``n / fs`` (s)."""
        return self.t_s.shape[0] / self.fs_hz


# --------------------------------------------------------------------------------------------
# generation


def _resonator_response(
    freqs_hz: np.ndarray, frequency_hz: float, damping_ratio: float
) -> np.ndarray:
    """SDOF velocity response, unit peak: ``2 zeta w_n i w / (w_n^2 - w^2 + 2 i zeta w_n w)``."""
    w = 2 * np.pi * freqs_hz
    wn = 2 * np.pi * frequency_hz
    return 2 * damping_ratio * wn * 1j * w / (wn**2 - w**2 + 2j * damping_ratio * wn * w)


def _shaped_noise(rng: np.random.Generator, n: int, gain: np.ndarray, rms: float) -> np.ndarray:
    """White Gaussian noise of length ``n`` shaped by the rfft-bin ``gain``, scaled to ``rms``."""
    if rms == 0.0 or n < 2:
        return np.zeros(n)
    y = np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * gain, n)
    s = float(np.std(y))
    return y * (rms / s) if s > 0 else y


def buffeting_ms2(
    spec: BuffetingSpec,
    modes: Sequence[ModeLike],
    x_m: np.ndarray,
    n_samples: int,
    fs_hz: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """Buffeting acceleration (n, m) at ``x_m`` and a per-mode truth list (see module doc)."""
    _check_range("buffeting.rms_ms2", spec.rms_ms2, ge=0.0, le=10.0)
    used = [m for m in modes if float(m.frequency_hz) < fs_hz / 2]
    k = len(used)
    zetas = np.broadcast_to(np.asarray(spec.damping_ratio, dtype=float), (k,)) if k else np.zeros(0)
    if np.ndim(spec.damping_ratio) and np.size(spec.damping_ratio) != k:
        raise ValueError(
            f"buffeting.damping_ratio: need one value or {k} (one per mode), "
            f"got {np.size(spec.damping_ratio)}"
        )
    for z in zetas:
        _check_range("buffeting.damping_ratio", z, gt=0.0, le=0.2)
    weights = np.ones(k) if spec.mode_weights is None else np.asarray(spec.mode_weights, float)
    if weights.shape != (k,) or np.any(~np.isfinite(weights)) or np.any(weights < 0):
        raise ValueError(
            f"buffeting.mode_weights: need {k} non-negative values, got {spec.mode_weights!r}"
        )
    norm = float(np.sqrt(np.sum(weights**2))) or 1.0
    freqs = np.fft.rfftfreq(n_samples, 1.0 / fs_hz)
    out = np.zeros((n_samples, x_m.size))
    info = []
    for mode, zeta, wgt in zip(used, zetas, weights, strict=True):
        rms = spec.rms_ms2 * wgt / norm
        gain = _resonator_response(freqs, float(mode.frequency_hz), zeta)
        q = _shaped_noise(rng, n_samples, gain, rms)
        out += np.outer(q, mode_shape(mode, x_m))
        info.append(
            {"frequency_hz": float(mode.frequency_hz), "damping_ratio": float(zeta), "rms_ms2": rms}
        )
    return out, info


def traffic_ms2(
    spec: TrafficSpec,
    x_m: np.ndarray,
    span_m: float,
    n_samples: int,
    fs_hz: float,
    rng_noise: np.random.Generator,
    rng_trucks: np.random.Generator,
) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """Traffic acceleration (n, m) at ``x_m`` and the list of heavy vehicles (see module doc)."""
    lo, hi = (float(v) for v in spec.band_hz)
    _check_range("traffic.band_hz low", lo, ge=0.0)
    _check_range("traffic.band_hz high", hi, gt=lo, le=fs_hz / 2)
    _check_range("traffic.broadband_rms_ms2", spec.broadband_rms_ms2, ge=0.0, le=10.0)
    _check_range("traffic.trucks_per_min", spec.trucks_per_min, ge=0.0, le=60.0)
    _check_range("traffic.truck_peak_ms2", spec.truck_peak_ms2, ge=0.0, le=10.0)
    v_ms = _check_range("traffic.truck_speed_kmh", spec.truck_speed_kmh, gt=0.0, le=200.0) / 3.6
    tau = _check_range("traffic.truck_decay_s", spec.truck_decay_s, gt=0.0, le=10.0)
    c_lo, c_hi = (float(v) for v in spec.truck_carrier_hz)
    _check_range("traffic.truck_carrier_hz low", c_lo, gt=0.0)
    _check_range("traffic.truck_carrier_hz high", c_hi, ge=c_lo, lt=fs_hz / 2)
    freqs = np.fft.rfftfreq(n_samples, 1.0 / fs_hz)
    gain = ((freqs >= lo) & (freqs <= hi)).astype(float)
    out = np.column_stack(
        [_shaped_noise(rng_noise, n_samples, gain, spec.broadband_rms_ms2) for _ in range(x_m.size)]
    ) if x_m.size else np.zeros((n_samples, 0))
    duration = n_samples / fs_hz
    t = np.arange(n_samples) / fs_hz
    # arrivals from one crossing time before t = 0, so the deck is already in traffic at the start
    t0, t_arr = -span_m / v_ms, []
    rate_per_s = spec.trucks_per_min / 60.0
    if rate_per_s > 0:
        tt = t0 + rng_trucks.exponential(1 / rate_per_s)
        while tt < duration:
            t_arr.append(tt)
            tt += rng_trucks.exponential(1 / rate_per_s)
    trucks = []
    for t_enter in t_arr:
        direction = 1 if rng_trucks.random() < 0.5 else -1
        peak = spec.truck_peak_ms2 * float(np.exp(0.3 * rng_trucks.standard_normal()))
        carrier = float(rng_trucks.uniform(c_lo, c_hi))
        theta = float(rng_trucks.uniform(0, 2 * np.pi))
        dist = x_m if direction == 1 else span_m - x_m
        t_pass = t_enter + dist / v_ms
        for j, tp in enumerate(t_pass):
            i0 = max(0, int(np.ceil(tp * fs_hz)))
            i1 = min(n_samples, int(np.ceil((tp + 15 * tau) * fs_hz)))
            if i1 <= i0:
                continue
            d = t[i0:i1] - tp
            envelope = (d / tau) * np.exp(1 - d / tau)
            out[i0:i1, j] += peak * envelope * np.sin(2 * np.pi * carrier * d + theta)
        trucks.append(
            {
                "t_enter_s": float(t_enter),
                "direction": "increasing_x" if direction == 1 else "decreasing_x",
                "speed_kmh": float(v_ms * 3.6),
                "peak_ms2": peak,
                "carrier_hz": carrier,
                "t_pass_s": [float(v) for v in t_pass],
            }
        )
    return out, trucks


def _sensor_index(sensor_ids: Sequence[str], sensor_id: str, what: str) -> int:
    if sensor_id not in sensor_ids:
        raise ValueError(
            f"{what}: unknown sensor_id {sensor_id!r}; allowed: {', '.join(sensor_ids)}"
        )
    return list(sensor_ids).index(sensor_id)


def apply_faults(
    accel_ms2: np.ndarray,
    t_s: np.ndarray,
    sensor_ids: Sequence[str],
    faults: Sequence[Fault],
    rng: np.random.Generator,
    gravity_ms2: float | None = None,
) -> list[dict[str, Any]]:
    """Apply ``faults`` to ``accel_ms2`` in place (gains, spikes, saturation, then NaN faults).

    ``gravity_ms2``: the gravity included in ``accel_ms2`` (None: none), the centre of a
    saturation ``about="gravity"``. Returns their truth records (type, sensor, times, and for
    spikes the sample times).
    """
    duration = float(t_s[-1]) + (float(t_s[1] - t_s[0]) if t_s.size > 1 else 0.0)
    records: list[dict[str, Any]] = []
    order = {Gain: 0, Spikes: 1, Saturation: 2, Stuck: 2.5, Dropout: 3, DeadSensor: 3, Sideways: 4,
             ClockOffset: 5}
    for fault in sorted(faults, key=lambda f: order.get(type(f), 3)):
        name = type(fault).__name__
        if type(fault) not in order:
            raise ValueError(
                f"faults: unknown fault {fault!r}; allowed: Dropout, Spikes, Saturation, "
                "DeadSensor, Gain, Stuck, Sideways, ClockOffset"
            )
        j = _sensor_index(sensor_ids, fault.sensor_id, f"faults.{name}")
        rec: dict[str, Any] = {"type": name, "sensor_id": fault.sensor_id}
        if isinstance(fault, Gain):
            factor = _check_range("faults.Gain.factor", fault.factor, ge=-100.0, le=100.0)
            if factor == 0.0:
                raise ValueError("faults.Gain.factor must be non-zero (a dead sensor is DeadSensor)")
            accel_ms2[:, j] *= factor
            rec["factor"] = factor
        elif isinstance(fault, Spikes):
            if int(fault.count) != fault.count or fault.count < 0:
                raise ValueError(
                    f"faults.Spikes.count must be an integer >= 0, got {fault.count!r}"
                )
            mag = _check_range("faults.Spikes.magnitude_ms2", fault.magnitude_ms2, gt=0.0)
            t1 = duration if fault.t_end_s is None else fault.t_end_s
            _check_range("faults.Spikes.t_start_s", fault.t_start_s, ge=0.0, lt=duration)
            _check_range("faults.Spikes.t_end_s", t1, gt=fault.t_start_s, le=duration)
            cand = np.flatnonzero((t_s >= fault.t_start_s) & (t_s < t1))
            min_gap = max(1, int(round(1.0 / (t_s[1] - t_s[0])))) if t_s.size > 1 else 1
            chosen: list[int] = []
            for i in rng.permutation(cand):
                if len(chosen) == fault.count:
                    break
                if all(abs(int(i) - c) >= min_gap for c in chosen):
                    chosen.append(int(i))
            if len(chosen) < fault.count:
                raise ValueError(
                    f"faults.Spikes.count={fault.count}: too many for "
                    f"[{fault.t_start_s:g}, {t1:g}) s at least 1 s apart"
                )
            chosen.sort()
            signs = rng.choice([-1.0, 1.0], size=len(chosen))
            accel_ms2[chosen, j] += signs * mag
            rec.update({"magnitude_ms2": mag, "t_s": [float(t_s[i]) for i in chosen],
                        "sign": [float(s) for s in signs]})
        elif isinstance(fault, Saturation):
            lim = _check_range("faults.Saturation.limit_ms2", fault.limit_ms2, gt=0.0)
            if fault.about not in SATURATION_ABOUT:
                raise ValueError(f"faults.Saturation.about must be one of "
                                 f"{', '.join(SATURATION_ABOUT)}, got {fault.about!r}")
            if fault.about == "gravity" and gravity_ms2 is None:
                raise ValueError("faults.Saturation.about: 'gravity' needs include_gravity "
                                 "(the sensor reads no gravity to clip about)")
            centre = gravity_ms2 if fault.about == "gravity" else 0.0
            col = accel_ms2[:, j]
            rec.update({"limit_ms2": lim, "about": fault.about, "centre_ms2": float(centre),
                        "fraction_clipped": (float(np.mean(np.abs(col - centre) > lim))
                                             if col.size else 0.0)})
            np.clip(col, centre - lim, centre + lim, out=col)
        elif isinstance(fault, Stuck):
            _check_range("faults.Stuck.t_start_s", fault.t_start_s, ge=0.0, lt=duration)
            t1 = duration if fault.t_end_s is None else fault.t_end_s
            _check_range("faults.Stuck.t_end_s", t1, gt=fault.t_start_s, le=duration)
            on = (t_s >= fault.t_start_s) & (t_s < t1)
            if fault.value_ms2 is not None:
                value = _check_range("faults.Stuck.value_ms2", fault.value_ms2, ge=-1e3, le=1e3)
            else:
                before = np.flatnonzero((t_s < fault.t_start_s) & np.isfinite(accel_ms2[:, j]))
                value = float(accel_ms2[before[-1], j]) if before.size else 0.0
            accel_ms2[on, j] = value
            rec.update({"t_start_s": float(fault.t_start_s), "t_end_s": float(t1),
                        "value_ms2": value})
        elif isinstance(fault, Sideways):
            if fault.axis not in ("x", "y"):
                raise ValueError(f"faults.Sideways.axis must be x or y, got {fault.axis!r}")
            if fault.sign not in (1.0, -1.0):
                raise ValueError(f"faults.Sideways.sign must be 1 or -1, got {fault.sign!r}")
            rec.update({"axis": fault.axis, "sign": float(fault.sign)})  # applied by synthesize
        elif isinstance(fault, ClockOffset):  # the stamps only (SynthResult.stamps_of)
            off = _check_range("faults.ClockOffset.offset_s", fault.offset_s, ge=-1e9, le=1e9)
            _check_range("faults.ClockOffset.t_start_s", fault.t_start_s, ge=0.0, lt=duration)
            rec.update({"offset_s": off, "t_start_s": float(fault.t_start_s)})
        elif isinstance(fault, Dropout):
            _check_range("faults.Dropout.t_start_s", fault.t_start_s, ge=0.0, lt=duration)
            _check_range("faults.Dropout.t_end_s", fault.t_end_s, gt=fault.t_start_s, le=duration)
            accel_ms2[(t_s >= fault.t_start_s) & (t_s < fault.t_end_s), j] = np.nan
            rec.update({"t_start_s": float(fault.t_start_s), "t_end_s": float(fault.t_end_s)})
        else:
            accel_ms2[:, j] = np.nan
            rec.update({"t_start_s": 0.0, "t_end_s": duration})
        records.append(rec)
    return records


def _viv_truth(
    components: Sequence[VivComponent],
    x_m: np.ndarray,
    t0_s: float,
    end_s: float,
    step_s: float,
    rule: LevelRule,
) -> dict[str, Any]:
    """Truth of the VIV: components, a timeline at ``step_s`` and the expected levels."""
    grid = t0_s + np.arange(int(np.floor((end_s - t0_s) / step_s + 1e-9)) + 1) * step_s
    grid = grid[grid < end_s] if grid.size > 1 else grid
    amps = np.zeros((grid.size, len(components)))
    frqs = np.zeros((grid.size, len(components)))
    for c, comp in enumerate(components):
        amps[:, c], frqs[:, c] = viv_amplitude_m(comp, grid), viv_frequency_hz(comp, grid)
    timeline = []
    for k, tk in enumerate(grid):
        active = [c for c in range(amps.shape[1]) if amps[k, c] > rule.quiet_amplitude_m]
        entry: dict[str, Any] = {"t_s": float(tk), "frequency_hz": None, "amplitude_m": 0.0}
        if amps.shape[1]:
            c = int(np.argmax(amps[k]))
            if amps[k, c] > 0:
                entry = {"t_s": float(tk), "frequency_hz": float(frqs[k, c]),
                         "amplitude_m": float(amps[k, c])}
        if len(active) > 1:
            entry["components"] = [
                {"frequency_hz": float(frqs[k, c]), "amplitude_m": float(amps[k, c])}
                for c in active
            ]
        timeline.append(entry)
    comps = []
    for c in components:
        comps.append(
            {
                "mode_frequency_hz": float(c.mode.frequency_hz),
                "amplitude_breakpoints": [[float(a), float(b)] for a, b in zip(
                    c.amplitude_curve().times_s, c.amplitude_curve().values, strict=True)],
                "frequency_breakpoints": [[float(a), float(b)] for a, b in zip(
                    c.frequency_curve().times_s, c.frequency_curve().values, strict=True)],
                "envelope": c.envelope,
                "phase_rad": float(c.phase_rad),
                "shape_at_sensors": [float(v) for v in mode_shape(c.mode, x_m)],
            }
        )
    return {
        "viv": {"components": comps, "timeline_step_s": float(step_s), "timeline": timeline},
        "expected_levels": expected_levels(grid, frqs, amps, rule, end_s=end_s),
        "level_rule": rule.describe(),
    }


def _half_waves(mode: ModeLike) -> int | None:
    hw = getattr(mode, "half_waves", None)
    return None if hw is None else int(hw)


def synthesize(
    *,
    name: str,
    duration_s: float,
    sensor_ids: Sequence[str],
    x_m: Sequence[float] | np.ndarray,
    fs_hz: float = 50.0,
    span_m: float = DEFAULT_SPAN_M,
    modes: Sequence[ModeLike] | None = None,
    viv: Sequence[VivComponent] = (),
    buffeting: BuffetingSpec | None = BuffetingSpec(),
    traffic: TrafficSpec | None = TrafficSpec(),
    noise_rms_ms2: float = 5e-4,
    offsets_ms2: float | Sequence[float] = 0.0,
    include_gravity: bool = False,
    faults: Sequence[Fault] = (),
    jitter_rms_s: float = 0.0,
    seed: int = 0,
    level_rule: LevelRule | None = None,
    message_type: str = ACCELERATION_BLOCK,
    truth_step_s: float = 1.0,
    wind: Any = None,
) -> SynthResult:
    """Generate deck vertical accelerations (m/s^2) at the sensors plus a truth record.

    ``duration_s`` in (0, 86400]; ``fs_hz`` in [1, 2000]; ``x_m`` chainages in [0, span_m];
    ``modes`` default :func:`default_bridge_modes` (span_m); ``viv`` locked-in components (their
    frequencies must stay below fs/2); ``buffeting`` / ``traffic`` None to switch off;
    ``noise_rms_ms2`` white sensor noise; ``offsets_ms2`` constant per-sensor offset (scalar or
    one per sensor); ``include_gravity`` adds +9.80665 m/s^2 (sensor_msgs/Imu convention);
    ``jitter_rms_s`` in [0, 0.2/fs]; ``truth_step_s`` in (0, 60] the truth timeline step;
    ``wind`` a :class:`~vivride_ros.scenarios.wind.WindSpec` for anemometer records beside the
    deck data (their own random stream: the deck data do not change with it), in
    ``truth["wind"]``.
    """
    duration_s = _check_range("duration_s", duration_s, gt=0.0, le=86400.0)
    fs_hz = _check_range("fs_hz", fs_hz, ge=1.0, le=2000.0)
    span_m = _check_range("span_m", span_m, gt=0.0)
    noise_rms_ms2 = _check_range("noise_rms_ms2", noise_rms_ms2, ge=0.0, le=10.0)
    jitter_rms_s = _check_range("jitter_rms_s", jitter_rms_s, ge=0.0, le=0.2 / fs_hz)
    truth_step_s = _check_range("truth_step_s", truth_step_s, gt=0.0, le=60.0)
    if message_type not in MESSAGE_TYPES:
        raise ValueError(
            f"message_type must be one of {', '.join(MESSAGE_TYPES)}, got {message_type!r}"
        )
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    ids = [str(s) for s in sensor_ids]
    x = np.asarray(x_m, dtype=float).reshape(-1)
    if not ids or len(ids) != x.size:
        raise ValueError(
            f"sensor_ids ({len(ids)}) and x_m ({x.size}) must be non-empty and of equal length"
        )
    if len(set(ids)) != len(ids):
        raise ValueError(f"sensor_ids must be unique, got {ids}")
    for xi in x:
        _check_range("x_m", xi, ge=0.0, le=span_m)
    offsets = np.asarray(offsets_ms2, dtype=float).reshape(-1)
    if offsets.size not in (1, x.size) or not np.all(np.isfinite(offsets)):
        raise ValueError(
            f"offsets_ms2 must be one finite number or {x.size} (one per sensor), "
            f"got {offsets_ms2!r}"
        )
    offsets = np.broadcast_to(offsets, x.shape)
    rule = level_rule if level_rule is not None else LevelRule()
    rule.validate()
    modes_used: Sequence[ModeLike] = default_bridge_modes(span_m) if modes is None else modes
    for comp in viv:
        f_max = float(np.max(comp.frequency_curve().values))
        comp.amplitude_curve()
        _check_range("viv frequency_hz", f_max, gt=0.0, lt=fs_hz / 2)

    n = int(round(duration_s * fs_hz))
    if n < 2:
        raise ValueError(f"duration_s * fs_hz must give at least 2 samples, got {n}")
    t_nominal = np.arange(n) / fs_hz
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(6)]
    rng_buff, rng_traffic, rng_trucks, rng_noise, rng_faults, rng_jitter = streams

    accel = np.zeros((n, x.size))
    for comp in viv:
        accel += np.outer(viv_acceleration_ms2(comp, t_nominal), mode_shape(comp.mode, x))
    buff_info: list[dict[str, Any]] = []
    if buffeting is not None:
        b, buff_info = buffeting_ms2(buffeting, modes_used, x, n, fs_hz, rng_buff)
        accel += b
    trucks: list[dict[str, Any]] = []
    if traffic is not None:
        tr, trucks = traffic_ms2(traffic, x, span_m, n, fs_hz, rng_traffic, rng_trucks)
        accel += tr
    accel += offsets + (STANDARD_GRAVITY_MS2 if include_gravity else 0.0)
    accel += noise_rms_ms2 * rng_noise.standard_normal(accel.shape)
    fault_records = apply_faults(accel, t_nominal, ids, faults, rng_faults,
                                 STANDARD_GRAVITY_MS2 if include_gravity else None)
    axes_ms2 = _sideways_axes(accel, ids, faults, message_type, noise_rms_ms2, rng_faults)

    t_stamp = t_nominal
    if jitter_rms_s > 0:
        lim = 0.45 / fs_hz
        t_stamp = t_nominal + np.clip(jitter_rms_s * rng_jitter.standard_normal(n), -lim, lim)

    truth: dict[str, Any] = {
        "scenario": name,
        "seed": int(seed),
        "fs_hz": fs_hz,
        "duration_s": n / fs_hz,
        "n_samples": n,
        "message_type": message_type,
        "gravity_included": bool(include_gravity),
        "units": {"accel": "m/s^2", "amplitude": "m (displacement at the mode's antinode)"},
        "span_m": span_m,
        "sensors": [{"id": i, "x_m": float(v)} for i, v in zip(ids, x, strict=True)],
        "modes": [
            {"frequency_hz": float(m.frequency_hz), "half_waves": _half_waves(m)}
            for m in modes_used
        ],
    }
    truth.update(_viv_truth(viv, x, 0.0, n / fs_hz, truth_step_s, rule))
    truth["buffeting"] = None if buffeting is None else {"modes": buff_info}
    truth["traffic"] = None if traffic is None else {
        "broadband_rms_ms2": float(traffic.broadband_rms_ms2),
        "band_hz": [float(v) for v in traffic.band_hz],
        "trucks": trucks,
    }
    truth["noise_rms_ms2"] = noise_rms_ms2
    truth["offsets_ms2"] = [float(v) for v in offsets]
    truth["faults"] = fault_records
    truth["timestamp_jitter_rms_s"] = jitter_rms_s
    series = None
    if wind is not None:
        from .wind import synthesize_wind

        # a 7th child stream: the six above are the same with and without wind
        rng_wind = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(7)[6])
        series = synthesize_wind(wind, n / fs_hz, rng_wind)
        truth["wind"] = series.truth()
    return SynthResult(t_stamp, ids, x, accel, truth, fs_hz, message_type, bool(include_gravity),
                       axes_ms2, tuple(f for f in faults if isinstance(f, ClockOffset)),
                       series)


def _sideways_axes(accel: np.ndarray, ids: Sequence[str], faults: Sequence[Fault],
                   message_type: str, noise_rms_ms2: float,
                   rng: np.random.Generator) -> dict[str, np.ndarray] | None:
    """The three axes of the sensors with a :class:`Sideways` fault: the vertical reading (NaN
    kept) on its axis times its sign, lateral noise (``noise_rms_ms2``) on the other two."""
    side = [f for f in faults if isinstance(f, Sideways)]
    if not side:
        return None
    if message_type == ACCELERATION_BLOCK:
        raise ValueError("faults.Sideways: needs sensor_msgs/Imu or AccelStamped output "
                         "(message_type), whose messages carry three axes")
    out: dict[str, np.ndarray] = {}
    for f in side:
        j = list(ids).index(f.sensor_id)
        a = noise_rms_ms2 * rng.standard_normal((accel.shape[0], 3))
        a[:, "xyz".index(f.axis)] = f.sign * accel[:, j]
        a[np.isnan(accel[:, j])] = np.nan
        out[f.sensor_id] = a
    return out


def inject_viv(
    result: SynthResult,
    components: Sequence[VivComponent],
    *,
    level_rule: LevelRule | None = None,
    name: str | None = None,
    truth_step_s: float = 1.0,
) -> SynthResult:
    """A copy of ``result`` with the VIV ``components`` added at its sensors (at its stamps).

    The component shapes are evaluated at ``result.x_m``; NaN samples stay NaN. The truth's VIV
    part (components, timeline, expected levels) is replaced by that of all VIV now present
    (components already in ``result`` are not re-derivable from a real recording, so any VIV
    recorded in ``result.truth`` is kept under ``truth["viv_before_injection"]``).
    """
    rule = level_rule if level_rule is not None else LevelRule()
    t = np.asarray(result.t_s, dtype=float)
    accel = result.accel_ms2.copy()
    for comp in components:
        f_max = float(np.max(comp.frequency_curve().values))
        _check_range("viv frequency_hz", f_max, gt=0.0, lt=result.fs_hz / 2)
        accel += np.outer(viv_acceleration_ms2(comp, t), mode_shape(comp.mode, result.x_m))
    truth = copy.deepcopy(result.truth)
    truth["viv_before_injection"] = truth.get("viv")
    truth["scenario"] = name if name is not None else f"{truth.get('scenario', 'recording')}+viv"
    end_s = float(t[0]) + t.size / result.fs_hz
    truth.update(_viv_truth(components, result.x_m, float(t[0]), end_s, truth_step_s, rule))
    truth["injected"] = True
    axes = None
    if result.axes_ms2:  # the injected motion on each sideways sensor's up axis too
        axes = {}
        mounts = {r["sensor_id"]: (r["axis"], r["sign"]) for r in result.truth.get("faults", ())
                  if r.get("type") == "Sideways"}
        for sid, a in result.axes_ms2.items():
            axis, sign = mounts[sid]
            a = a.copy()
            a[:, "xyz".index(axis)] = sign * accel[:, list(result.sensor_ids).index(sid)]
            axes[sid] = a
    return SynthResult(t.copy(), list(result.sensor_ids), result.x_m.copy(), accel, truth,
                       result.fs_hz, result.message_type, result.gravity_included, axes,
                       result.clock_offsets, result.wind)


def load_bergsoysund(path: str | Path, *, level_rule: LevelRule | None = None) -> SynthResult:
    """The real Bergsøysund ambient recording (npz, see ../shared/data/README.md) as a SynthResult.

    Vertical axis ``z`` only, ``g -> m/s^2`` with 9.80665; sensor ids from ``sensor_names``;
    ``x_m`` from ``positions_m[:, 0]`` shifted so the smallest is 0; the dead sensors' NaNs are
    kept (6S/6N). Offsets in the data (sensor bias, means 0.02-0.26 m/s^2) are kept unchanged.
    The truth says: no VIV, NORMAL throughout (after ``level_rule.initial_any_s``).
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as d:
            t = np.asarray(d["t"], dtype=float)
            names = [str(s) for s in d["sensor_names"]]
            pos = np.asarray(d["positions_m"], dtype=float)
            axes = [str(a) for a in d["axes"]]
            accel_g = np.asarray(d["accel_g"])
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"{p}: not a readable Bergsøysund npz ({exc})") from None
    if "z" not in axes or accel_g.ndim != 3 or accel_g.shape[:2] != (t.size, len(names)) \
            or t.size < 2:
        raise ValueError(
            f"{p}: unexpected array shapes t {t.shape}, accel_g {accel_g.shape}, axes {axes}"
        )
    accel = accel_g[:, :, axes.index("z")].astype(float) * STANDARD_GRAVITY_MS2
    x = pos[:, 0] - np.min(pos[:, 0])
    fs = float(1.0 / np.median(np.diff(t)))
    rule = level_rule if level_rule is not None else LevelRule()
    dead = [nm for nm, col in zip(names, accel.T, strict=True) if np.all(np.isnan(col))]
    truth: dict[str, Any] = {
        "scenario": "bergsoysund_2014-11-16_ambient",
        "source": p.name,
        "fs_hz": fs,
        "duration_s": t.size / fs,
        "n_samples": int(t.size),
        "message_type": ACCELERATION_BLOCK,
        "gravity_included": False,
        "units": {"accel": "m/s^2", "amplitude": "m (displacement at the mode's antinode)"},
        "sensors": [{"id": nm, "x_m": float(v)} for nm, v in zip(names, x, strict=True)],
        "dead_sensors": dead,
    }
    truth.update(_viv_truth([], x, float(t[0]), float(t[0]) + t.size / fs, 1.0, rule))
    return SynthResult(t, names, x, accel, truth, fs, ACCELERATION_BLOCK, False)


def result_summary(result: SynthResult) -> Mapping[str, Any]:
    """Small summary (sizes and rms per sensor) for logs and reports."""
    rms = np.full(len(result.sensor_ids), np.nan)
    for j, col in enumerate(result.accel_ms2.T):
        good = col[~np.isnan(col)]
        if good.size:
            rms[j] = float(np.std(good))
    return {
        "scenario": result.truth.get("scenario"),
        "n_samples": int(result.t_s.size),
        "sensors": list(result.sensor_ids),
        "rms_ms2": [None if not np.isfinite(v) else float(v) for v in rms],
        "bytes_float64": int(result.accel_ms2.size * 8),
    }


__all__ = [
    "ACCEL_STAMPED", "ACCELERATION_BLOCK", "ANY_LEVEL", "BuffetingSpec", "ClockOffset", "DEFAULT_HALF_WAVES",
    "DEFAULT_MODE_FREQUENCIES_HZ", "DEFAULT_SPAN_M", "DeadSensor", "Dropout", "Fault", "IMU",
    "Gain", "LEVELS", "LevelRule", "ModeLike", "PiecewiseCurve", "SATURATION_ABOUT",
    "STANDARD_GRAVITY_MS2", "Saturation",
    "Sideways", "SinusoidalMode", "Spikes", "Stuck", "SynthResult", "TrafficSpec", "VivComponent", "apply_faults",
    "buffeting_ms2", "default_bridge_modes", "expected_levels", "inject_viv", "load_bergsoysund",
    "mode_for_frequency", "mode_shape", "result_summary", "synthesize", "traffic_ms2",
    "viv_acceleration_ms2", "viv_amplitude_m", "viv_displacement_m", "viv_frequency_hz",
    "viv_phase_rad",
]
