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

Cost: only the distinct weighted outputs are evaluated (:class:`.solvers.WeightedOutputs`),
in modal coordinates; the transfers of the road part and the VIV evaluator (grid, weighted
front/rear-axle transfers) depend only on (vehicle, conventions, speed) and are cached per
speed (bounded, :func:`clear_caches`), so a case costs ~1.3 ms once its speed has been seen and
~3 ms otherwise (two cores shared, bench/bench_crossing.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft

from .bridge import Bridge, BridgeMode
from .conventions import AxisMeanSquares, Conventions, combine
from .excitation import check_speed_kmh, unit_phasors
from .road import N_MAX_CYC_PER_M, road_psd_temporal, track_coherence_sq
from .solvers import clear_grid_caches, matmul_blocks, modal_model, s2_weighting
from .vehicles import Vehicle

N_ROAD_FREQ = 600  # log grid; 600 vs 20000 points agree to 1e-4 relative
ROAD_F_MIN_HZ = 1e-3
VIV_OVERSAMPLE = 4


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
    """Expected weighted mean squares of the road part (see module docstring), per axis.

    Only the distinct weighted outputs are evaluated (:class:`.solvers.WeightedOutputs`), in
    modal coordinates: ``(H T)_d = s^2 g_d V_top diag(1/(s - lambda)) (Q0 + s Q1) T``; the
    transfers depend only on (vehicle, conventions, speed) and are cached per speed
    (:class:`_RoadTransfer`), the road class, model and coherence are applied per call.
    """
    v = check_speed_kmh(speed_kmh)
    exposure = bridge.crossing_time_s(speed_kmh)
    rt = _road_transfer(vehicle, conv, v, n_freq)
    f = rt.f
    G = road_psd_temporal(f, road_class, v, model=road_model)
    g = np.sqrt(track_coherence_sq(f, v, coherence_domain))
    # T = [[1, 0], [g, sqrt(1 - g^2)], [e, 0], [g e, sqrt(1 - g^2) e]] applied to the transfers
    x1 = rt.left + g[:, None] * rt.right  # independent unit process 1
    x2 = rt.right * np.sqrt(1.0 - g**2)[:, None]  # process 2
    power = (x1.real**2 + x1.imag**2 + x2.real**2 + x2.imag**2) * G[:, None]  # (F, D), displacement
    pair_ms = np.array([np.trapezoid(w2 * power[:, dd], f) for (dd, _), w2 in zip(rt.outputs.pairs, rt.w2)])
    return rt.outputs.collect(pair_ms, exposure)


class _RoadTransfer:
    """Per (vehicle, conventions, speed, grid): the displacement transfers of the distinct
    outputs (:class:`.solvers.WeightedOutputs`) from the left and right track, rear wheels
    delayed exactly (``e = exp(-i 2 pi f tau)``), in modal coordinates:
    ``H_d,i = g_d V_top diag(1/(s - lambda)) (Q0 + s Q1)[:, i]``; plus ``|s^2 W|^2``."""

    def __init__(self, vehicle: Vehicle, conv: Conventions, v: float, n_freq: int) -> None:
        mm = modal_model(vehicle, conv.kinematics)
        self.outputs = uo = mm.unique_outputs(conv)
        self.f = f = np.geomspace(ROAD_F_MIN_HZ, N_MAX_CYC_PER_M * v, n_freq)
        sj = 2j * np.pi * f
        e = np.exp(-2j * np.pi * f * vehicle.wheelbase_m / v)
        d = 1.0 / (sj[:, None] - mm.lam[None, :])  # (F, 2n)
        Pd = uo.rows @ mm.Vtop  # (D, 2n)
        H = [(d * (mm.Q0[:, i] + sj[:, None] * mm.Q1[:, i])) @ Pd.T for i in range(4)]  # (F, D) each
        self.left = H[0] + e[:, None] * H[2]
        self.right = H[1] + e[:, None] * H[3]
        grid = ("road", v, n_freq)
        self.w2 = []  # |s^2 W|^2: acceleration from displacement, weighted
        for _, wname in uo.pairs:
            w = s2_weighting(wname, grid, f)
            self.w2.append(w.real**2 + w.imag**2)


_ROAD_CACHE: dict[tuple, _RoadTransfer] = {}


def _road_transfer(vehicle: Vehicle, conv: Conventions, v: float, n_freq: int) -> _RoadTransfer:
    key = (vehicle, conv, v, n_freq)
    rt = _ROAD_CACHE.get(key)
    if rt is None:
        if len(_ROAD_CACHE) >= _VIV_CACHE_MAX:
            _ROAD_CACHE.pop(next(iter(_ROAD_CACHE)))
        rt = _ROAD_CACHE[key] = _RoadTransfer(vehicle, conv, v, n_freq)
    return rt


def viv_sample_rate_hz(frequency_hz: float) -> float:
    """Sampling rate of the VIV evaluation: >= 8 samples per period, at least 16 Hz (the entry
    and exit of the span, where psi has a kink, excite the body pitch modes up to ~2 Hz)."""
    return max(16.0, 8.0 * frequency_hz)


class VivEvaluator:
    """Exact phase-averaged VIV response for one vehicle and speed, reused over frequencies.

    The FFT grid and the weighted vehicle transfer functions depend only on (vehicle, speed,
    sampling rate), so a table build evaluates many modes/frequencies with one transfer
    computation. Both wheels of an axle see the same deck input, and the rear axle's is the
    front axle's delayed by ``tau = wheelbase / v``::

        c_r(t) = psi(v t - wheelbase) e^{i w t} = c_f(t - tau) e^{i w tau}
        C_r(f) = C_f(f) e^{-i 2 pi f tau} e^{i w tau}

    so one input spectrum serves the four wheels, ``Y_k = W_k s^2 (H_k,front + e^{i w tau}
    H_k,rear e^{-i 2 pi f tau}) C_f`` for each distinct weighted output k
    (:class:`.solvers.WeightedOutputs`), the delayed rear transfer cached per speed.

    The exposure is the time the front axle is on the span, ``[0, L/v)``; the rear axle enters
    ``tau`` later and leaves at ``L/v + tau``, after the window. The delayed input is the whole
    of the rear axle's input (it runs on into the zero padding), and the response -- causal,
    from rest -- is measured over the window only, as in a time simulation of the crossing.
    (Sampling each axle's input over the window alone would cut the rear input at ``L/v``,
    still on the span; the ideal low-pass of that jump rings back into the window and
    overstated the small outputs of the slow modes, e.g. the sedan's seat_z at 0.082 Hz by
    +47 %, the bus's by +160 %.) Padding: the rear delay plus the decay of the slowest vehicle
    or weighting pole (:attr:`.solvers.ModalModel.decay_time_s`).
    """

    def __init__(
        self, vehicle: Vehicle, bridge: Bridge, speed_kmh: float, conv: Conventions, fs_hz: float = 4.0
    ) -> None:
        v = check_speed_kmh(speed_kmh)
        self.vehicle, self.bridge, self.conv, self.fs_hz, self.v = vehicle, bridge, conv, fs_hz, v
        self.exposure_s = bridge.crossing_time_s(speed_kmh)
        self.n = int(np.ceil(self.exposure_s * fs_hz))
        self.t = np.arange(self.n) / fs_hz
        mm = modal_model(vehicle, conv.kinematics)
        self.tau_s = vehicle.wheelbase_m / v
        # zero padding: the delayed rear input runs tau past the window, then every (weighted)
        # free response must decay before the circular convolution wraps onto the window
        self.nfft = sfft.next_fast_len(self.n + int(np.ceil((self.tau_s + mm.decay_time_s) * fs_hz)))
        # the input c is complex, so both signs of f are needed; the system and the weightings
        # are real (X(-f) = conj X(f)): evaluate on f >= 0 and mirror
        n_pos = self.nfft // 2 + 1
        f = np.arange(n_pos) * (fs_hz / self.nfft)
        s = 2j * np.pi * f
        self.outputs = uo = mm.unique_outputs(conv)
        # H_axle = sum_m Pd[:, m] (a_m + s b_m) / (s - lambda_m), a/b the modal input
        # coefficients summed over the axle's two wheels: one matrix product of partial fractions
        Pd = uo.rows @ mm.Vtop  # (D, 2n)
        q0 = np.stack([mm.Q0[:, :2].sum(axis=1), mm.Q0[:, 2:].sum(axis=1)], axis=1)  # front, rear
        q1 = np.stack([mm.Q1[:, :2].sum(axis=1), mm.Q1[:, 2:].sum(axis=1)], axis=1)
        res, direct = mm.residues(Pd, q0, q1)  # (D, 2, 2n), (D, 2)
        H = matmul_blocks(res.reshape(-1, mm.lam.size), 1.0 / (s[None, :] - mm.lam[:, None]))
        H = H.reshape(*res.shape[:2], s.size) + direct[:, :, None]  # displacement transfers
        grid = ("viv+", self.nfft, fs_hz)
        rows = [dd for dd, _ in uo.pairs]
        W = np.stack([s2_weighting(wname, grid, f) for _, wname in uo.pairs])  # (K, n_pos)
        self._front = _mirrored(W * H[rows, 0], self.nfft)
        # the rear axle's transfer times the exact delay e^{-i 2 pi f tau} (real operation, so
        # mirrored like the others)
        self._rear = _mirrored(W * H[rows, 1] * np.exp(-s * self.tau_s), self.nfft)

    def unit_mean_squares(self, mode: BridgeMode, frequency_hz: float) -> AxisMeanSquares:
        """Phase-averaged weighted mean squares per unit amplitude (A = 1 m) over the crossing."""
        if not 0 < frequency_hz < self.fs_hz / 2:
            raise ValueError(
                f"viv_freq_hz must be in (0, {self.fs_hz / 2:g}) Hz for this evaluator, got {frequency_hz!r}"
            )
        # sample the front axle's input 4x finer and low-pass ideally to fs/2: the kink of psi at
        # the span's ends is broadband, and plain sampling at fs would alias it into the pitch
        # response. Off the span psi = 0, so [0, L/v) holds all of it.
        q = VIV_OVERSAMPLE
        w = 2 * np.pi * frequency_hz
        t_hi = np.arange(self.n * q) / (self.fs_hz * q)
        c = mode.psi(self.v * t_hi) * unit_phasors(w / (self.fs_hz * q), t_hi.size)  # (n q,)
        C = sfft.fft(c, n=self.nfft * q)
        half = self.nfft // 2
        X = np.concatenate([C[:half], C[-(self.nfft - half):]]) / q  # (F,)
        # rear axle: the front input delayed by tau (in self._rear) times e^{i w tau}
        Hc = self._rear * np.exp(1j * w * self.tau_s)
        Hc += self._front
        Hc *= X
        Y = sfft.ifft(Hc, axis=1, overwrite_x=True)[:, : self.n]
        power = 0.5 * np.mean(Y.real**2 + Y.imag**2, axis=1)
        return self.outputs.collect(power, self.exposure_s)


def _mirrored(x_pos: np.ndarray, nfft: int) -> np.ndarray:
    """Values on the ``np.fft.fftfreq(nfft)`` grid of a conjugate-symmetric function given on
    its ``nfft // 2 + 1`` bins ``f >= 0`` (last axis): ``X(-f) = conj X(f)``."""
    n_pos = nfft // 2 + 1
    out = np.empty(x_pos.shape[:-1] + (nfft,), dtype=complex)
    out[..., :n_pos] = x_pos
    out[..., n_pos:] = np.conj(x_pos[..., 1 : nfft - n_pos + 1][..., ::-1])
    if nfft % 2 == 0:  # fftfreq puts -fs/2 at nfft/2
        out[..., nfft // 2] = np.conj(x_pos[..., nfft // 2])
    return out


_VIV_CACHE: dict[tuple, VivEvaluator] = {}
_VIV_CACHE_MAX = 16


def viv_evaluator(vehicle: Vehicle, bridge: Bridge, speed_kmh: float, conv: Conventions, fs_hz: float) -> VivEvaluator:
    """Cached :class:`VivEvaluator` per (vehicle, crossing time, speed, conventions, rate)."""
    key = (vehicle, bridge.length_m, float(speed_kmh), conv, float(fs_hz))
    ev = _VIV_CACHE.get(key)
    if ev is None:
        if len(_VIV_CACHE) >= _VIV_CACHE_MAX:
            _VIV_CACHE.pop(next(iter(_VIV_CACHE)))
        ev = _VIV_CACHE[key] = VivEvaluator(vehicle, bridge, speed_kmh, conv, fs_hz)
    return ev


def clear_caches() -> None:
    """Forget the per-speed caches (road transfers, VIV evaluators, weightings on grids); the
    vehicles' modal models are kept."""
    from .conventions import _W_CACHE

    _VIV_CACHE.clear()
    _ROAD_CACHE.clear()
    _W_CACHE.clear()
    clear_grid_caches()


def viv_unit_mean_squares(
    vehicle: Vehicle, bridge: Bridge, speed_kmh: float, mode: BridgeMode, frequency_hz: float,
    conv: Conventions,
) -> AxisMeanSquares:
    """VIV part per unit amplitude for one case (see :class:`VivEvaluator`, cached per speed)."""
    ev = viv_evaluator(vehicle, bridge, speed_kmh, conv, viv_sample_rate_hz(frequency_hz))
    return ev.unit_mean_squares(mode, frequency_hz)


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
