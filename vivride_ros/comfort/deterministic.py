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
in modal coordinates, as partial fractions over the vehicle's poles (per vehicle, independent
of speed: :class:`_PartialFractions`); the VIV part skips the pairs the deck cannot excite
(roll). The transfers of the road part and the VIV evaluator (grid, weighted front/rear-axle
transfers) depend on (vehicle, conventions, speed) and are cached per speed (bounded,
:func:`clear_caches`), so a case costs ~0.6 ms once its speed has been seen and ~1.6 ms
otherwise (2 km at 40 km/h, two cores shared, bench/bench_crossing.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft

from .bridge import Bridge, BridgeMode
from .conventions import AxisMeanSquares, Conventions, combine
from .excitation import check_speed_kmh, unit_phasors
from .road import N_MAX_CYC_PER_M, road_psd_temporal, track_coherence_sq
from .solvers import clear_grid_caches, matmul_blocks, modal_model, pole_matrix, s2_weighting, s2_weighting_powers
from .vehicles import Vehicle

N_ROAD_FREQ = 600  # log grid; 600 vs 20000 points agree to 1e-4 relative
ROAD_F_MIN_HZ = 1e-3
VIV_OVERSAMPLE = 4
#: an output direction whose axle-summed modal residues are below this fraction of one wheel's
#: gets no deck input at all (the roll direction: both wheels of an axle see the same deck)
VIV_ZERO_DIRECTION_RTOL = 1e-9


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
    x1 = rt.right * g
    x1 += rt.left  # independent unit process 1
    x2 = rt.right * np.sqrt(1.0 - g * g)  # process 2
    power = x1.real**2
    power += x1.imag**2
    power += x2.real**2
    power += x2.imag**2
    power *= G  # (D, F), displacement
    # trapezoidal rule on the (non-uniform) grid, its weights folded into |s^2 W|^2 per pair
    pair_ms = np.einsum("kf,kf->k", rt.w2, power[rt.pair_rows])
    return rt.outputs.collect(pair_ms, exposure)


class _RoadTransfer:
    """Per (vehicle, conventions, speed, grid): the displacement transfers (D, F) of the distinct
    outputs (:class:`.solvers.WeightedOutputs`) from the left and right track, rear wheels
    delayed exactly (``e = exp(-i 2 pi f tau)``), in modal coordinates:
    ``H_d,i = g_d V_top diag(1/(s - lambda)) (Q0 + s Q1)[:, i]`` (as partial fractions, one
    matrix product); plus ``|s^2 W|^2`` per pair times the trapezoidal weights of the grid."""

    def __init__(self, vehicle: Vehicle, conv: Conventions, v: float, n_freq: int) -> None:
        mm = modal_model(vehicle, conv.kinematics)
        self.outputs = uo = mm.unique_outputs(conv)
        self.f = f = np.geomspace(ROAD_F_MIN_HZ, N_MAX_CYC_PER_M * v, n_freq)
        pf = _partial_fractions(mm, conv)
        res = pf.wheel_res
        H = matmul_blocks(res.reshape(-1, mm.lam.size), pole_matrix(2.0 * np.pi * f, mm.lam))
        H = H.reshape(*res.shape[:2], f.size)
        H += pf.wheel_direct[:, :, None]  # (D, 4, F)
        e = np.exp(f * (-2j * np.pi * vehicle.wheelbase_m / v))
        self.left = H[:, 2] * e
        self.left += H[:, 0]
        self.right = H[:, 3] * e
        self.right += H[:, 1]
        self.pair_rows = np.array([dd for dd, _ in uo.pairs], dtype=int)
        # trapezoidal weights: integral y df = sum_i y_i wt_i
        df = np.diff(f)
        wt = np.empty_like(f)
        wt[0], wt[-1] = 0.5 * df[0], 0.5 * df[-1]
        wt[1:-1] = 0.5 * (df[:-1] + df[1:])
        self.w2 = np.empty((len(uo.pairs), f.size))  # |s^2 W|^2 wt: acceleration, weighted
        power_of = s2_weighting_powers(uo.pair_weightings(), f)
        for k, (_, wname) in enumerate(uo.pairs):
            np.multiply(power_of[wname], wt, out=self.w2[k])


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
        mm = modal_model(vehicle, conv.kinematics)
        self.tau_s = vehicle.wheelbase_m / v
        # zero padding: the delayed rear input runs tau past the window, then every (weighted)
        # free response must decay before the circular convolution wraps onto the window
        self.nfft = sfft.next_fast_len(self.n + int(np.ceil((self.tau_s + mm.decay_time_s) * fs_hz)))
        # the input c is complex, so both signs of f are needed; the system and the weightings
        # are real (X(-f) = conj X(f)): evaluate on f >= 0 and mirror
        n_pos = self.nfft // 2 + 1
        f = np.arange(n_pos) * (fs_hz / self.nfft)
        self.outputs = uo = mm.unique_outputs(conv)
        pf = _partial_fractions(mm, conv)
        res, direct, self._live = pf.axle_res, pf.axle_direct, pf.live
        H = matmul_blocks(res.reshape(-1, mm.lam.size), pole_matrix(2.0 * np.pi * f, mm.lam))
        H = H.reshape(*res.shape[:2], n_pos)
        H += direct[:, :, None]  # displacement transfers (D, 2, n_pos)
        # the rear axle's transfer times the exact delay e^{-i 2 pi f tau} (a real operation, so
        # mirrored like the others)
        H[:, 1] *= unit_phasors(-2.0 * np.pi * self.tau_s * fs_hz / self.nfft, n_pos)
        grid = ("viv+", self.nfft, fs_hz)
        k = len(self._live)
        self._front = np.empty((k, self.nfft), dtype=complex)
        self._rear = np.empty((k, self.nfft), dtype=complex)
        for j, (dd, wname) in enumerate(uo.pairs[i] for i in self._live):
            w = s2_weighting(wname, grid, f)
            np.multiply(w, H[dd, 0], out=self._front[j, :n_pos])
            np.multiply(w, H[dd, 1], out=self._rear[j, :n_pos])
        _mirror(self._front)
        _mirror(self._rear)
        self._band: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def unit_mean_squares(self, mode: BridgeMode, frequency_hz: float) -> AxisMeanSquares:
        """Phase-averaged weighted mean squares per unit amplitude (A = 1 m) over the crossing."""
        if not 0 < frequency_hz < self.fs_hz / 2:
            raise ValueError(
                f"viv_freq_hz must be in (0, {self.fs_hz / 2:g}) Hz for this evaluator, got {frequency_hz!r}"
            )
        # the front axle's input sampled 4x finer and low-passed ideally to fs/2: the kink of psi
        # at the span's ends is broadband, and plain sampling at fs would alias it into the pitch
        # response. Off the span psi = 0, so [0, L/v) holds all of it.
        w = 2 * np.pi * frequency_hz
        X = self._front_spectrum(mode, w)  # (F,)
        # rear axle: the front input delayed by tau (in self._rear) times e^{i w tau}
        Hc = self._rear * np.exp(1j * w * self.tau_s)
        Hc += self._front
        Hc *= X
        Y = sfft.ifft(Hc, axis=1, overwrite_x=True)[:, : self.n].view(float)  # re, im interleaved
        power = np.zeros(len(self.outputs.pairs))
        power[self._live] = np.einsum("kt,kt->k", Y, Y) * (0.5 / self.n)
        return self.outputs.collect(power, self.exposure_s)

    def _front_spectrum(self, mode: BridgeMode, w: float) -> np.ndarray:
        """Band of the DFT (the ``nfft`` bins of ``fftfreq(nfft)``, divided by q) of the front
        input ``c_f = psi(v t) e^{i w t}`` sampled q times finer, at ``t_j = j dt``, ``dt = 1 /
        (q fs)``, j < n q, zero-padded to ``nfft q``.

        A sinusoidal mode gives the same values in closed form: ``sin(kappa t) e^{i w t} =
        (e^{i (w + kappa) t} - e^{i (w - kappa) t}) / 2i`` on the span (the first M samples,
        ``v t <= L``), and the DFT of a truncated geometric sequence is ``sum_{j<M} u^j =
        (1 - u^M) / (1 - u)``, ``u = e^{i alpha dt} e^{-i 2 pi k / (nfft q)}`` (the Dirichlet
        form ``e^{i theta (M-1)/2} sin(M theta/2) / sin(theta/2)`` where ``u`` is within 1e-3 of 1):
        no FFT of the oversampled record per case."""
        q = VIV_OVERSAMPLE
        count = self.n * q
        dt = 1.0 / (self.fs_hz * q)
        if mode.half_waves is None:
            c = mode.psi(self.v * (np.arange(count) * dt)) * unit_phasors(w * dt, count)
            C = sfft.fft(c, n=self.nfft * q)
            half = self.nfft // 2
            return np.concatenate([C[:half], C[-(self.nfft - half):]]) / q
        on = min(count, int(np.floor(mode.length_m / (self.v * dt))) + 1)  # samples with v t <= L
        wk, wkm = self._band_phasors(on)
        kappa = mode.half_waves * np.pi * self.v / mode.length_m
        X = np.zeros(self.nfft, dtype=complex)
        for sign, alpha in ((1.0, w + kappa), (-1.0, w - kappa)):
            u = wk * np.exp(1j * alpha * dt)
            den = 1.0 - u
            g = 1.0 - wkm * np.exp(1j * alpha * dt * on)
            with np.errstate(divide="ignore", invalid="ignore"):  # u = 1 exactly: replaced below
                g /= den
            near = np.abs(den) < 1e-3
            if near.any():
                theta = np.angle(u[near])
                half_t = 0.5 * theta
                sin_h = np.sin(half_t)
                ratio = np.divide(np.sin(on * half_t), sin_h, out=np.full(theta.shape, float(on)),
                                  where=np.abs(sin_h) > 1e-300)
                g[near] = np.exp(1j * half_t * (on - 1)) * ratio
            if sign > 0:
                X += g
            else:
                X -= g
        X *= -0.5j / q
        return X

    def _band_phasors(self, on: int) -> tuple[np.ndarray, np.ndarray]:
        """``e^{-i 2 pi k / (nfft q)}`` and its ``on``-th power (exact integer phase) on the band
        bins k of :meth:`_front_spectrum` (cached per evaluator and ``on``)."""
        got = self._band.get(on)
        if got is None:
            nq = self.nfft * VIV_OVERSAMPLE
            half = self.nfft // 2
            # bins k = 0 .. half-1 and k = nq - m, m = nfft-half .. 1: e^{-i 2 pi k x / nq} is
            # e^{+i 2 pi m x / nq} there
            wk = np.empty(self.nfft, dtype=complex)
            wkm = np.empty(self.nfft, dtype=complex)
            for out, x in ((wk, 1), (wkm, on % nq)):
                p = unit_phasors(-2.0 * np.pi * x / nq, max(half, self.nfft - half + 1))
                out[:half] = p[:half]
                np.conjugate(p[1 : self.nfft - half + 1][::-1], out=out[half:])
            if len(self._band) > 8:
                self._band.clear()
            got = self._band[on] = (wk, wkm)
        return got


class _PartialFractions:
    """Per vehicle (modal model) and conventions, independent of speed: the partial fractions
    ``H_d,i = sum_m res[d, i, m] / (s - lambda_m) + direct[d, i]`` of the distinct output
    directions' displacement transfers from each wheel (road part) and from each axle (VIV
    part, both wheels of an axle summed), and the pairs the deck input can excite."""

    def __init__(self, mm, conv: Conventions) -> None:
        self.mm = mm
        uo = mm.unique_outputs(conv)
        Pd = uo.rows @ mm.Vtop  # (D, 2n)
        self.wheel_res, self.wheel_direct = mm.residues(Pd, mm.Q0, mm.Q1)  # (D, 4, 2n), (D, 4)
        # H_axle = sum_m Pd[:, m] (a_m + s b_m) / (s - lambda_m), a/b the modal input
        # coefficients summed over the axle's two wheels
        q0 = np.stack([mm.Q0[:, :2].sum(axis=1), mm.Q0[:, 2:].sum(axis=1)], axis=1)  # front, rear
        q1 = np.stack([mm.Q1[:, :2].sum(axis=1), mm.Q1[:, 2:].sum(axis=1)], axis=1)
        self.axle_res, self.axle_direct = mm.residues(Pd, q0, q1)  # (D, 2, 2n), (D, 2)
        # directions the deck input cannot excite: both wheels of an axle see the same deck, so
        # for a laterally symmetric vehicle the roll direction's wheel contributions cancel to
        # round-off (~1e-14 of one wheel's); those pairs are exactly 0 and are not evaluated
        excited = (np.abs(self.axle_res).max(axis=(1, 2))
                   > VIV_ZERO_DIRECTION_RTOL * np.abs(self.wheel_res).max(axis=(1, 2)))
        self.live = [j for j, (dd, _) in enumerate(uo.pairs) if excited[dd]]


_PF_CACHE: dict[tuple, _PartialFractions] = {}


def _partial_fractions(mm, conv: Conventions) -> _PartialFractions:
    """Cached :class:`_PartialFractions` (per modal model and conventions; kept like the modal
    models, a few KB each)."""
    key = (id(mm), conv.ovtv_axes, conv.msi_axes)
    pf = _PF_CACHE.get(key)
    if pf is None or pf.mm is not mm:
        pf = _PF_CACHE[key] = _PartialFractions(mm, conv)
    return pf


def _mirror(x: np.ndarray) -> None:
    """Complete, in place, the values on the ``np.fft.fftfreq(nfft)`` grid (last axis, length
    nfft) of a conjugate-symmetric function whose ``nfft // 2 + 1`` bins ``f >= 0`` are set:
    ``X(-f) = conj X(f)``."""
    nfft = x.shape[-1]
    n_pos = nfft // 2 + 1
    np.conjugate(x[..., 1 : nfft - n_pos + 1][..., ::-1], out=x[..., n_pos:])
    if nfft % 2 == 0:  # fftfreq puts -fs/2 at nfft/2
        np.conjugate(x[..., nfft // 2 : nfft // 2 + 1], out=x[..., nfft // 2 : nfft // 2 + 1])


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
    return sum_parts([(road, 1.0), (viv, amp_m**2)])


def sum_parts(parts: Sequence[tuple[AxisMeanSquares | None, float]]) -> AxisMeanSquares:
    """Mean squares of a sum of independent inputs: ``sum_k w_k parts_k`` per axis (``None``
    parts are left out). The weighted mean squares and the squared MSDV of a linear system add
    over inputs whose cross terms have zero expectation: the road and the deck, and deck tones
    of different frequencies with independent phases (each tone's own phase average is
    :class:`VivEvaluator`'s); ``w_k`` is 1 for the road and ``A_k^2`` for a unit tone."""
    kept = [(p, w) for p, w in parts if p is not None]
    if not kept:
        raise ValueError("need at least one of road and viv")
    keys_ms = kept[0][0].ms_weighted.keys()
    keys_md = kept[0][0].msdv2.keys()
    return AxisMeanSquares(
        {k: sum(w * p.ms_weighted[k] for p, w in kept) for k in keys_ms},
        {k: sum(w * p.msdv2[k] for p, w in kept) for k in keys_md},
        kept[0][0].exposure_s,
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
    tones = [(mode, frequency_hz, amplitude_m)] if mode is not None else []
    return expected_comfort_tones(vehicle, bridge, speed_kmh, road_class, tones, conv,
                                  road_model=road_model, coherence_domain=coherence_domain)


def expected_comfort_tones(
    vehicle: Vehicle,
    bridge: Bridge,
    speed_kmh: float,
    road_class: str | None,
    tones: Sequence[tuple[BridgeMode, float, float]],
    conv: Conventions,
    *,
    road_model: str = "filtered",
    coherence_domain: str = "temporal",
) -> ExpectedComfort:
    """Deterministic expected comfort of one crossing of a deck moving in several tones at
    once, ``y(x, t) = sum_j psi_j(x) A_j sin(2 pi f_j t + theta_j)`` (``tones``: (mode shape,
    frequency Hz, antinode amplitude m) each), with independent phases: every weighted mean
    square is the road's plus ``sum_j A_j^2`` times the tone's unit part (:func:`sum_parts`).
    ``*_viv`` of the result: all tones together, without the road."""
    exposure = bridge.crossing_time_s(speed_kmh)
    zero = AxisMeanSquares(
        {a: 0.0 for a in conv.ovtv_axes}, {a: 0.0 for a in conv.msi_axes}, exposure
    )
    road = zero
    if road_class is not None:
        road = road_mean_squares(vehicle, bridge, speed_kmh, road_class, conv,
                                 road_model=road_model, coherence_domain=coherence_domain)
    vivs = [(viv_unit_mean_squares(vehicle, bridge, speed_kmh, mode, f, conv), a * a)
            for mode, f, a in tones if a > 0]
    o, m, msi = combine(sum_parts([(road, 1.0)] + vivs), conv)
    o_r, m_r, _ = combine(road, conv)
    o_v, m_v, _ = combine(sum_parts([(zero, 1.0)] + vivs), conv) if vivs else (0.0, 0.0, 0.0)
    return ExpectedComfort(o, m, msi, o_r, o_v, m_r, m_v, exposure)
