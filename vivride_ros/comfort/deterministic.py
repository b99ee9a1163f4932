"""Expected (ensemble-mean) comfort of a crossing without any random input (issue 4).

The model is linear, so every weighted acceleration is the sum of a road part and a VIV part.

Road part (stationary random input). The four vertical wheel inputs are written as
``r(f) = T(f) xi(f)`` with two independent unit processes of PSD ``G(f) = Gd(f/v)/v`` (the
left track and an independent track)::

    T = [[1, 0], [g, s], [e, 0], [g e, s e]],   g = sqrt(coh^2(f)), s = sqrt(1 - g^2),
    e = exp(-i 2 pi f tau), tau = wheelbase / v   (exact rear-wheel delay)

so the input cross-spectral matrix is ``S = G T T^H`` (coherence and delay included) and each
axis' weighted mean square is::

    E[a_w^2] = integral |W(f)|^2 G(f) sum_m |(H(f) T(f))_m|^2 df

(ISO 2631-1 weighting W, vehicle acceleration transfer H); the squared MSDV adds up
``E[a_wf^2] * exposure``.

VIV part (deterministic). The deck input at wheel i is ``psi(x_i(t)) A sin(w t + theta)`` --
frequency- and amplitude-modulated by the vehicle's motion along the mode shape. Writing it as
``Im(e^{i theta} A c_i(t))`` with ``c_i = psi(x_i(t)) e^{i w t}``, the exact weighted response
is ``Im(e^{i theta} A y(t))`` where ``y`` is the (linear, from rest) weighted response to
``c`` computed by zero-padded FFT. Averaged over the unknown phase theta its mean square is
``A^2 |y(t)|^2 / 2`` -- exact, seed-free, and it holds for any mode shape and speed.

Road and VIV parts add in mean square: their cross term has zero expectation (the road is
zero-mean and independent of the deck motion); tests show it is also small in one realisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft

from .bridge import Bridge, BridgeMode
from .conventions import AxisMeanSquares, Conventions, combine, weighting_on_grid
from .excitation import check_speed_kmh
from .road import N_MAX_CYC_PER_M, road_psd_temporal, track_coherence_sq
from .solvers import modal_model
from .vehicles import OUTPUT_AXES, Vehicle

N_ROAD_FREQ = 600  # log grid; 600 vs 20000 points agree to 1e-4 relative
ROAD_F_MIN_HZ = 1e-3
VIV_OVERSAMPLE = 4
VIV_PAD_S = 100.0  # > decay of the Wf-weighted impulse response


def _axes_needed(conv: Conventions) -> list[str]:
    return sorted(set(conv.ovtv_axes) | set(conv.msi_axes), key=OUTPUT_AXES.index)


def road_mean_squares(
    vehicle: Vehicle,
    bridge: Bridge,
    speed_kmh: float,
    road_class: str,
    conv: Conventions,
    *,
    road_model: str = "filtered",
    coherence_domain: str = "temporal",
    n_freq: int = N_ROAD_FREQ,
) -> AxisMeanSquares:
    """Expected weighted mean squares of the road part (see module docstring), per axis."""
    from .iso2631 import axis_weighting

    v = check_speed_kmh(speed_kmh)
    exposure = bridge.crossing_time_s(speed_kmh)
    f = np.geomspace(ROAD_F_MIN_HZ, N_MAX_CYC_PER_M * v, n_freq)
    G = road_psd_temporal(f, road_class, v, model=road_model)
    g = np.sqrt(track_coherence_sq(f, v, coherence_domain))
    s = np.sqrt(1.0 - g**2)
    e = np.exp(-2j * np.pi * f * vehicle.wheelbase_m / v)
    T = np.zeros((f.size, 4, 2), dtype=complex)
    T[:, 0, 0] = 1.0
    T[:, 1, 0], T[:, 1, 1] = g, s
    T[:, 2, 0] = e
    T[:, 3, 0], T[:, 3, 1] = g * e, s * e
    H = modal_model(vehicle, conv.kinematics).transfer(f)  # (F, 12, 4)
    HT = np.matmul(H, T)  # (F, 12, 2)
    power = np.sum(np.abs(HT) ** 2, axis=2) * G[:, None]  # (F, 12)
    ms: dict[str, float] = {}
    md: dict[str, float] = {}
    for ax in _axes_needed(conv):
        p = power[:, OUTPUT_AXES.index(ax)]
        grid = ("road", v, n_freq)
        if ax in conv.ovtv_axes:
            w = weighting_on_grid(axis_weighting(ax), grid, f, True)
            ms[ax] = float(np.trapezoid(w**2 * p, f))
        if ax in conv.msi_axes:
            w = weighting_on_grid("Wf", grid, f, True)
            md[ax] = float(np.trapezoid(w**2 * p, f)) * exposure
    return AxisMeanSquares(ms, md, exposure)


def viv_sample_rate_hz(frequency_hz: float) -> float:
    """Sampling rate of the VIV evaluation: >= 8 samples per period, at least 16 Hz (the entry
    and exit of the span, where psi has a kink, excite the body pitch modes up to ~2 Hz)."""
    return max(16.0, 8.0 * frequency_hz)


class VivEvaluator:
    """Exact phase-averaged VIV response for one vehicle and speed, reused over frequencies.

    The FFT grid and the vehicle transfer functions depend only on (vehicle, speed, sampling
    rate), so a table build evaluates many modes/frequencies with one transfer computation.
    """

    def __init__(
        self, vehicle: Vehicle, bridge: Bridge, speed_kmh: float, conv: Conventions, fs_hz: float = 4.0
    ) -> None:
        from .iso2631 import axis_weighting

        v = check_speed_kmh(speed_kmh)
        self.vehicle, self.bridge, self.conv, self.fs_hz, self.v = vehicle, bridge, conv, fs_hz, v
        self.exposure_s = bridge.crossing_time_s(speed_kmh)
        self.n = int(np.ceil(self.exposure_s * fs_hz))
        self.t = np.arange(self.n) / fs_hz
        self.nfft = sfft.next_fast_len(int(self.n + VIV_PAD_S * fs_hz))
        f = np.fft.fftfreq(self.nfft, 1.0 / fs_hz)
        n_pos = self.nfft // 2 + 1
        H_pos = modal_model(vehicle, conv.kinematics).transfer(np.abs(f[:n_pos]))
        # real system: H(-f) = H(f)*; fftfreq puts the negative bins last, in reverse order
        neg = np.conj(H_pos[1 : self.nfft - n_pos + 1][::-1])
        H = np.concatenate([H_pos, neg], axis=0)
        self.axes = _axes_needed(conv)
        # identical (output row, weighting) pairs -- e.g. seat_z, floor_z, backrest_z under Wf in
        # the paper's kinematics -- share one filter and one inverse FFT
        self.filters: dict[tuple, np.ndarray] = {}
        self.filter_of: dict[tuple[str, str], tuple] = {}
        self._stack: np.ndarray | None = None
        grid = ("viv", self.nfft, fs_hz)
        G = modal_model(vehicle, conv.kinematics).P
        for ax in self.axes:
            row = OUTPUT_AXES.index(ax)
            for kind, wname in (("ms", axis_weighting(ax)), ("msdv", "Wf")):
                if (kind == "ms" and ax not in conv.ovtv_axes) or (kind == "msdv" and ax not in conv.msi_axes):
                    continue
                key = (G[row].tobytes(), wname)
                if key not in self.filters:
                    self.filters[key] = weighting_on_grid(wname, grid, f, False)[:, None] * H[:, row, :]
                self.filter_of[(ax, kind)] = key
        self.offsets_m = np.array([0.0, 0.0, vehicle.wheelbase_m, vehicle.wheelbase_m])

    def unit_mean_squares(self, mode: BridgeMode, frequency_hz: float) -> AxisMeanSquares:
        """Phase-averaged weighted mean squares per unit amplitude (A = 1 m) over the crossing."""
        if not 0 < frequency_hz < self.fs_hz / 2:
            raise ValueError(
                f"viv_freq_hz must be in (0, {self.fs_hz / 2:g}) Hz for this evaluator, got {frequency_hz!r}"
            )
        # sample the input 4x finer and low-pass ideally to fs/2: the kink of psi at the span's
        # ends is broadband, and plain sampling at fs would alias it into the pitch response
        q = VIV_OVERSAMPLE
        t_hi = np.arange(self.n * q) / (self.fs_hz * q)
        x_hi = self.v * t_hi[None, :] - self.offsets_m[:, None]
        c = mode.psi(x_hi) * np.exp(2j * np.pi * frequency_hz * t_hi)[None, :]
        C = sfft.fft(c, n=self.nfft * q, axis=1)
        half = self.nfft // 2
        X = np.concatenate([C[:, :half], C[:, -(self.nfft - half):]], axis=1).T / q  # (F, 4)
        ms: dict[str, float] = {}
        md: dict[str, float] = {}
        keys = list(self.filters)
        if self._stack is None:
            self._stack = np.stack([self.filters[k] for k in keys])  # (K, F, 4)
        Y = sfft.ifft(np.einsum("kfi,fi->kf", self._stack, X), axis=1)[:, : self.n]
        power = 0.5 * np.mean(Y.real**2 + Y.imag**2, axis=1)
        by_key = dict(zip(keys, power.tolist()))
        for (ax, kind), key in self.filter_of.items():
            mean_sq = by_key[key]
            if kind == "ms":
                ms[ax] = mean_sq
            else:
                md[ax] = mean_sq * self.exposure_s
        return AxisMeanSquares(ms, md, self.exposure_s)


def viv_unit_mean_squares(
    vehicle: Vehicle, bridge: Bridge, speed_kmh: float, mode: BridgeMode, frequency_hz: float,
    conv: Conventions,
) -> AxisMeanSquares:
    """VIV part per unit amplitude for one case (see :class:`VivEvaluator`)."""
    return VivEvaluator(vehicle, bridge, speed_kmh, conv, viv_sample_rate_hz(frequency_hz)).unit_mean_squares(
        mode, frequency_hz
    )


def add_parts(road: AxisMeanSquares | None, viv: AxisMeanSquares | None, amp_m: float) -> AxisMeanSquares:
    """Mean squares of road + A * unit VIV (cross term zero in expectation)."""
    parts = [(p, w) for p, w in ((road, 1.0), (viv, amp_m**2)) if p is not None]
    if not parts:
        raise ValueError("need at least one of road and viv")
    keys_ms = parts[0][0].ms_weighted.keys()
    keys_md = parts[0][0].msdv2.keys()
    return AxisMeanSquares(
        {k: sum(w * p.ms_weighted[k] for p, w in parts) for k in keys_ms},
        {k: sum(w * p.msdv2[k] for p, w in parts) for k in keys_md},
        parts[0][0].exposure_s,
    )


@dataclass(frozen=True)
class ExpectedComfort:
    """Expected comfort of a crossing; ``*_road`` / ``*_viv`` are the parts alone."""

    ovtv: float
    msdv: float
    msi_percent: float
    ovtv_road: float
    ovtv_viv: float
    msdv_road: float
    msdv_viv: float
    exposure_s: float


def expected_comfort(
    vehicle: Vehicle,
    bridge: Bridge,
    speed_kmh: float,
    road_class: str | None,
    mode: BridgeMode | None,
    frequency_hz: float,
    amplitude_m: float,
    conv: Conventions,
    *,
    road_model: str = "filtered",
    coherence_domain: str = "temporal",
) -> ExpectedComfort:
    """Deterministic expected OVTV (m/s^2), MSDV (m/s^1.5) and MSI (%) of one crossing."""
    road = None
    viv = None
    if road_class is not None:
        road = road_mean_squares(vehicle, bridge, speed_kmh, road_class, conv,
                                 road_model=road_model, coherence_domain=coherence_domain)
    if mode is not None and amplitude_m > 0:
        viv = viv_unit_mean_squares(vehicle, bridge, speed_kmh, mode, frequency_hz, conv)
    exposure = bridge.crossing_time_s(speed_kmh)
    zero = AxisMeanSquares(
        {a: 0.0 for a in conv.ovtv_axes}, {a: 0.0 for a in conv.msi_axes}, exposure
    )
    total = add_parts(road or zero, viv, amplitude_m)
    o, m, msi = combine(total, conv)
    o_r, m_r, _ = combine(road or zero, conv)
    o_v, m_v, _ = combine(add_parts(zero, viv, amplitude_m), conv) if viv else (0.0, 0.0, 0.0)
    return ExpectedComfort(o, m, msi, o_r, o_v, m_r, m_v, exposure)
