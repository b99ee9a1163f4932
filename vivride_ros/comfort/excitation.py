"""Wheel inputs of one crossing: road roughness plus VIV deck displacement (issue 4).

Geometry: the front axle is at ``x_f(t) = v t`` (x = 0 where the bridge span starts, t = 0 when
the front axle enters), the rear axle a wheelbase behind, ``x_r = v t - (a1 + a2)``. The
vehicle starts ``lead_in_m`` before the span on an approach road of the same class, from rest
relative to its road, with the road input faded in over the first half of the lead-in (a raised
cosine, derivative included) so both solvers start from a consistent state. Comfort is
evaluated over the exposure window ``0 <= t < L / v`` (front axle on the span).

Deck input (issue 4): ``y(x, t) = psi(x) A sin(2 pi f t + theta)`` at each wheel's own x, so the
wheel sees a frequency- and amplitude-modulated input; ``r'`` includes both the ``psi' v`` and
the ``2 pi f`` terms.
"""

from __future__ import annotations

import numpy as np
from scipy import fft as sfft

from .bridge import Bridge, BridgeMode
from .road import generate_road
from .vehicles import Vehicle

DEFAULT_LEAD_IN_M = 250.0


class WheelInput:
    """Vertical wheel inputs r (4, N) in m and r' (4, N) in m/s at ``t_s`` (N,).

    ``window`` is a boolean mask (N,) of the exposure (front axle on the span).

    ``rdot_m_s`` may be given as an array or as a function returning it: the rate is then
    computed on first use. The time-stepping solver needs r'; the frequency-domain paths do not
    (they apply ``i 2 pi f`` to the spectrum of r), so they never pay for it.
    """

    __slots__ = ("t_s", "r_m", "window", "_rdot", "_rdot_fn")

    def __init__(self, t_s: np.ndarray, r_m: np.ndarray, rdot_m_s, window: np.ndarray) -> None:
        self.t_s, self.r_m, self.window = t_s, r_m, window
        if callable(rdot_m_s):
            self._rdot, self._rdot_fn = None, rdot_m_s
        else:
            self._rdot, self._rdot_fn = rdot_m_s, None

    @property
    def rdot_m_s(self) -> np.ndarray:
        if self._rdot is None:
            self._rdot = self._rdot_fn()
            self._rdot_fn = None
        return self._rdot

    @property
    def dt_s(self) -> float:
        return float(self.t_s[1] - self.t_s[0])

    def __add__(self, other: "WheelInput") -> "WheelInput":
        if self._rdot is not None and other._rdot is not None:
            rdot = self._rdot + other._rdot
        else:
            def rdot():
                return self.rdot_m_s + other.rdot_m_s
        return WheelInput(self.t_s, self.r_m + other.r_m, rdot, self.window)


def unit_phasors(step_rad: float, count: int, block: int = 64) -> np.ndarray:
    """``exp(1j * step_rad * k)`` for k = 0 .. count-1 from two short exponentials: with
    ``k = block a + b`` it is the outer product ``exp(i step block a) exp(i step b)``, one complex
    product per element instead of a complex exponential (rounding ~2 eps, no drift)."""
    rows = -(-count // block)
    hi = np.exp(1j * step_rad * block * np.arange(rows))
    lo = np.exp(1j * step_rad * np.arange(block))
    return (hi[:, None] * lo[None, :]).ravel()[:count]


def check_speed_kmh(speed_kmh: float) -> float:
    """Return the speed in m/s; ValueError unless 0 < speed_kmh <= 300."""
    if isinstance(speed_kmh, bool) or not isinstance(speed_kmh, (int, float, np.integer, np.floating)):
        raise ValueError(f"speed_kmh must be a number in (0, 300] km/h, got {speed_kmh!r}")
    if not (0.0 < float(speed_kmh) <= 300.0):
        raise ValueError(f"speed_kmh must be in (0, 300] km/h, got {speed_kmh!r}")
    return float(speed_kmh) / 3.6


def time_grid(bridge: Bridge, speed_kmh: float, dt_s: float, lead_in_m: float = DEFAULT_LEAD_IN_M):
    """Sample times from the start of the lead-in to the end of the exposure, and the window."""
    v = check_speed_kmh(speed_kmh)
    t0 = -lead_in_m / v
    t_end = bridge.length_m / v
    n = int(np.ceil((t_end - t0) / dt_s))
    t = t0 + dt_s * np.arange(n)
    window = (t >= 0.0) & (t < t_end)
    return t, window


def _fade(x_f_m: np.ndarray, lead_in_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Raised-cosine fade-in over x_f in [-lead, -lead/2] and its x-derivative (1/m)."""
    if lead_in_m <= 0:
        return np.ones_like(x_f_m), np.zeros_like(x_f_m)
    half = lead_in_m / 2.0
    s = np.clip((x_f_m + lead_in_m) / half, 0.0, 1.0)
    w = 0.5 * (1.0 - np.cos(np.pi * s))
    dw = np.where((s > 0) & (s < 1), 0.5 * np.pi * np.sin(np.pi * s) / half, 0.0)
    return w, dw


def road_input(
    vehicle: Vehicle,
    bridge: Bridge,
    speed_kmh: float,
    road_class: str,
    dt_s: float,
    *,
    seed: int | None = 0,
    lead_in_m: float = DEFAULT_LEAD_IN_M,
    model: str = "filtered",
    coherence_domain: str = "temporal",
) -> WheelInput:
    """Road roughness under the four wheels (wheels 1, 3 on the left track, 2, 4 on the right).

    The profile grid is the front axle's path (dx = v dt); rear wheels sample the same profile
    exactly a wheelbase behind (spectral phase shift, see :mod:`.road`).
    """
    v = check_speed_kmh(speed_kmh)
    t, window = time_grid(bridge, speed_kmh, dt_s, lead_in_m)
    n = t.size
    # profile period: the record plus the wheelbase (rear wheels) and a margin, a fast FFT size
    n_fft = sfft.next_fast_len(int(np.ceil(n + vehicle.wheelbase_m / (v * dt_s))) + 16, real=True)
    road = generate_road(road_class, v, n_fft, v * dt_s, seed=seed, model=model,
                         coherence_domain=coherence_domain)
    x_f = v * t
    # the four wheels' profiles and slopes in two batched inverse FFTs: the same spectral shift
    # as RoadSpectrum.sample (front: offset x0, rear: x0 - wheelbase), derivative by i 2 pi n
    nk = road.n_cyc_per_m  # k / period
    shift_f = unit_phasors(2 * np.pi * x_f[0] / road.period_m, nk.size)
    shift_r = unit_phasors(2 * np.pi * (x_f[0] - vehicle.wheelbase_m) / road.period_m, nk.size)
    spec = np.stack([road.left * shift_f, road.right * shift_f, road.left * shift_r, road.right * shift_r])
    z = sfft.irfft(spec, n_fft, axis=1)[:, :n]
    r = np.ascontiguousarray(z)
    fades = []
    for rows, back in (((0, 1), 0.0), ((2, 3), vehicle.wheelbase_m)):
        # the fade differs from 1 only over the first half of the lead-in
        m = int(np.searchsorted(x_f - back, -lead_in_m / 2.0, side="right")) if lead_in_m > 0 else 0
        if m:
            w, dw = _fade(x_f[:m] - back, lead_in_m)
            fades.append((rows, m, dw * r[rows, :m], w))
            r[rows, :m] *= w

    def rdot() -> np.ndarray:  # r' = v (w z' + w' z), computed only when a solver asks for it
        out = sfft.irfft(spec * (2j * np.pi * nk), n_fft, axis=1)[:, :n] * v
        for rows, m, dwz, w in fades:
            out[rows, :m] = out[rows, :m] * w + v * dwz
        return out

    return WheelInput(t, r, rdot, window)


def viv_input(
    vehicle: Vehicle,
    bridge: Bridge,
    mode: BridgeMode,
    speed_kmh: float,
    frequency_hz: float,
    amplitude_m: float,
    dt_s: float,
    *,
    phase_rad: float = 0.0,
    lead_in_m: float = DEFAULT_LEAD_IN_M,
) -> WheelInput:
    """Deck displacement under the wheels, ``psi(x_i(t)) A sin(2 pi f t + theta)``, and its rate."""
    v = check_speed_kmh(speed_kmh)
    check_viv(frequency_hz, amplitude_m)
    t, window = time_grid(bridge, speed_kmh, dt_s, lead_in_m)
    w = 2.0 * np.pi * frequency_hz
    turn = np.exp(1j * (w * t[0] + phase_rad)) * unit_phasors(w * dt_s, t.size)  # e^{i (w t + theta)}
    s = turn.imag
    xs = [v * t, v * t - vehicle.wheelbase_m]  # front and rear axle; both wheels of an axle alike
    psis = [mode.psi(x) for x in xs]
    r = amplitude_m * np.stack([psis[0], psis[0], psis[1], psis[1]]) * s

    def rdot() -> np.ndarray:
        c = turn.real
        out = np.empty_like(r)
        for i, (x, psi) in enumerate(zip(xs, psis)):
            out[2 * i] = amplitude_m * (mode.dpsi_dx(x) * v * s + psi * w * c)
            out[2 * i + 1] = out[2 * i]
        return out

    return WheelInput(t, r, rdot, window)


def check_viv(frequency_hz: float, amplitude_m: float) -> None:
    """ValueError unless frequency_hz > 0 (and <= 20 Hz) and amplitude_m >= 0 (and <= 20 m)."""
    if not (isinstance(frequency_hz, (int, float, np.integer, np.floating)) and 0.0 < frequency_hz <= 20.0):
        raise ValueError(f"viv_freq_hz must be in (0, 20] Hz, got {frequency_hz!r}")
    if not (isinstance(amplitude_m, (int, float, np.integer, np.floating)) and 0.0 <= amplitude_m <= 20.0):
        raise ValueError(f"viv_amp_m must be in [0, 20] m, got {amplitude_m!r}")
