"""Response of the 13-DOF vehicle to wheel inputs: Newmark-beta and a fast FFT path (issue 4).

Both return the twelve axis accelerations (``OUTPUT_AXES`` order) of the output matrix G.

* :func:`newmark_response` -- the paper's time stepping, average acceleration (gamma = 1/2,
  beta = 1/4; the paper's text swaps the constants), starting from rest::

      (M + gamma dt C + beta dt^2 K) a_{n+1} = F_{n+1} - C (v_n + (1-gamma) dt a_n)
                                               - K (q_n + dt v_n + (1/2-beta) dt^2 a_n)

  with ``F = K_r r + C_r r'`` and the usual displacement/velocity updates.
* :func:`fft_response` -- the system is linear time-invariant: ``A(f) = H(f) R(f)`` with
  ``H`` from :func:`vehicles.acceleration_transfer`, zero padding making the circular
  convolution a linear one from rest (the inputs start at zero, see :mod:`.excitation`).
* :func:`fast_axis_mean_squares` -- the fast path end to end (weighted mean squares without
  time histories of the unweighted axes).

Performance notes (issue 4's benchmark, bench/bench_crossing.py): everything is evaluated in
modal coordinates for the *distinct* weighted outputs only (:class:`WeightedOutputs`); what
depends only on the vehicle and the FFT grid -- output transfers, ``s^2 W`` per weighting, each
shared weighting section once -- is cached per grid (bounded), so repeated crossings of the
same length reuse it; wide complex products run in single-threaded column blocks
(:func:`matmul_blocks`).
"""

from __future__ import annotations

import numpy as np
from scipy import fft as sfft

from .excitation import WheelInput
from .vehicles import N_DOF, Vehicle, assemble_matrices, output_matrix

NEWMARK_GAMMA = 0.5
NEWMARK_BETA = 0.25
DEFAULT_DT_S = 0.005
DEFAULT_PAD_S = 20.0


def newmark_response(
    vehicle: Vehicle,
    inp: WheelInput,
    kinematics: str = "paper",
    *,
    gamma: float = NEWMARK_GAMMA,
    beta: float = NEWMARK_BETA,
) -> np.ndarray:
    """Axis accelerations (12, N) by Newmark-beta time stepping from rest (see module doc)."""
    mats = assemble_matrices(vehicle)
    dt = inp.dt_s
    n = inp.t_s.size
    force = mats.K_r[:, :4] @ inp.r_m + mats.C_r[:, :4] @ inp.rdot_m_s  # (13, N)
    M, C, K = mats.M, mats.C, mats.K
    S_inv = np.linalg.inv(M + gamma * dt * C + beta * dt * dt * K)
    # a_{n+1} = S_inv (F_{n+1} - Cp @ [q, v, a]) ; fold the constant matrices once
    Pq = S_inv @ K
    Pv = S_inv @ (C + dt * K)
    Pa = S_inv @ ((1 - gamma) * dt * C + (0.5 - beta) * dt * dt * K)
    Fs = (S_inv @ force).T.copy()
    q = np.zeros(N_DOF)
    v = np.zeros(N_DOF)
    a = np.linalg.solve(M, force[:, 0] - C @ v - K @ q)
    acc = np.empty((n, N_DOF))
    acc[0] = a
    c1, c2, c3, c4 = dt, (0.5 - beta) * dt * dt, beta * dt * dt, (1 - gamma) * dt
    for i in range(1, n):
        a_new = Fs[i] - Pq @ q - Pv @ v - Pa @ a
        q = q + c1 * v + c2 * a + c3 * a_new
        v = v + c4 * a + gamma * dt * a_new
        a = a_new
        acc[i] = a
    return output_matrix(vehicle, kinematics) @ acc.T


#: columns per block of :func:`matmul_blocks`: keeps each BLAS call below OpenBLAS's threading
#: threshold (M N K < 4 * 65536 for the small M, K here)
MATMUL_BLOCK_COLS = 4096


def matmul_blocks(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for a small ``a`` (M, K) and a wide ``b`` (K, F), in column blocks.

    One call on the whole ``b`` makes OpenBLAS split the work over threads, which on a loaded
    two-core machine is 10-30x slower (8 ms instead of 0.3 ms for (3, 14) x (14, 22500)
    complex); blocks of 4096 columns stay single-threaded and cache-resident.
    """
    out = np.empty((a.shape[0], b.shape[1]), dtype=np.result_type(a, b))
    for j in range(0, b.shape[1], MATMUL_BLOCK_COLS):
        np.matmul(a, b[:, j : j + MATMUL_BLOCK_COLS], out=out[:, j : j + MATMUL_BLOCK_COLS])
    return out


def pole_matrix(omega: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """``1 / (i omega - lambda)`` (len(lam), len(omega)) in real arithmetic: with
    ``i omega - lambda = a + i b``, ``1 / (a + i b) = (a - i b) / (a^2 + b^2)`` (a few times
    faster than numpy's complex division; no overflow concern for these stable poles)."""
    a = -lam.real[:, None]
    b = omega[None, :] - lam.imag[:, None]
    inv = 1.0 / (a * a + b * b)
    out = np.empty(b.shape, dtype=complex)
    np.multiply(a, inv, out=out.real)
    np.multiply(b, inv, out=out.imag)
    np.negative(out.imag, out=out.imag)
    return out


def _coupled_dofs(K: np.ndarray, C: np.ndarray, K_r: np.ndarray, C_r: np.ndarray) -> np.ndarray:
    """DOFs reachable from the used inputs through the coupling graph of K and C (sorted)."""
    adj = (np.abs(K) + np.abs(C)) > 0
    reached = set(np.nonzero((np.abs(K_r) + np.abs(C_r)).sum(axis=1) > 0)[0].tolist())
    frontier = list(reached)
    while frontier:
        i = frontier.pop()
        for j in np.nonzero(adj[i])[0].tolist():
            if j not in reached:
                reached.add(j)
                frontier.append(j)
    return np.array(sorted(reached))


#: e-folds of the slowest pole that the zero padding must cover (see ModalModel.decay_time_s)
DECAY_E_FOLDS = 14.0
MAX_DECAY_S = 600.0
#: transfers on FFT grids kept per modal model (one crossing length/step each, ~6 MB)
GRID_TRANSFERS_PER_VEHICLE = 2


def _min_weighting_decay() -> float:
    from .weighting import WEIGHTINGS, _analog_sections

    return float(min(np.min(-np.roots(den).real) for w in WEIGHTINGS for _, den in _analog_sections(w)))


_WEIGHTING_MIN_DECAY = _min_weighting_decay()


class WeightedOutputs:
    """Deduplicated weighted outputs of a set of axes.

    Axes whose output rows are proportional (e.g. ``seat_x = h_s theta''`` and ``seat_ry =
    theta''``; ``seat_z = floor_z = backrest_z = z''`` in the paper's kinematics) share one
    *direction*; each (direction, weighting) pair is computed once and an axis' weighted mean
    square is ``scale^2`` times its pair's. ``rows`` (D, n) are the unit directions (largest
    entry 1), ``pairs`` the (direction index, weighting name) list, ``uses`` maps
    ``(axis, "ms" | "msdv")`` to ``(pair index or -1 for an identically zero row, scale^2)``.
    """

    def __init__(self, rows: np.ndarray, pairs: list[tuple[int, str]], uses: dict) -> None:
        self.rows, self.pairs, self.uses = rows, pairs, uses

    @classmethod
    def build(cls, G: np.ndarray, conv) -> "WeightedOutputs":
        from .iso2631 import axis_weighting
        from .vehicles import OUTPUT_AXES

        dirs: list[np.ndarray] = []
        dir_keys: dict[bytes, int] = {}
        pairs: list[tuple[int, str]] = []
        pair_keys: dict[tuple[int, str], int] = {}
        uses: dict[tuple[str, str], tuple[int, float]] = {}
        for ax in sorted(set(conv.ovtv_axes) | set(conv.msi_axes), key=OUTPUT_AXES.index):
            g = G[OUTPUT_AXES.index(ax)]
            big = int(np.argmax(np.abs(g)))
            scale = float(g[big])
            kinds = [("ms", axis_weighting(ax))] if ax in conv.ovtv_axes else []
            kinds += [("msdv", "Wf")] if ax in conv.msi_axes else []
            if scale == 0.0:
                for kind, _ in kinds:
                    uses[(ax, kind)] = (-1, 0.0)
                continue
            unit = g / scale
            key = (np.round(unit, 12) + 0.0).tobytes()  # + 0.0: -0.0 and 0.0 alike
            if key not in dir_keys:
                dir_keys[key] = len(dirs)
                dirs.append(unit)
            d = dir_keys[key]
            for kind, wname in kinds:
                if (d, wname) not in pair_keys:
                    pair_keys[(d, wname)] = len(pairs)
                    pairs.append((d, wname))
                uses[(ax, kind)] = (pair_keys[(d, wname)], scale * scale)
        rows = np.array(dirs) if dirs else np.zeros((0, G.shape[1]))
        return cls(rows, pairs, uses)

    def pair_weightings(self) -> list[str]:
        return [w for _, w in self.pairs]

    def collect(self, pair_ms: np.ndarray, exposure_s: float) -> "AxisMeanSquares":
        """AxisMeanSquares from the mean squares of the pairs (msdv^2 = mean square x exposure)."""
        from .conventions import AxisMeanSquares

        ms: dict[str, float] = {}
        md: dict[str, float] = {}
        for (ax, kind), (k, sc) in self.uses.items():
            val = float(sc * pair_ms[k]) if k >= 0 else 0.0
            if kind == "ms":
                ms[ax] = val
            else:
                md[ax] = val * exposure_s
        return AxisMeanSquares(ms, md, exposure_s)


class ModalModel:
    """State-space modal form of ``M q'' + C q' + K q = K_r r + C_r r'`` for fast transfer functions.

    With ``A = [[0, I], [-M^-1 K, -M^-1 C]] = V diag(lambda) V^-1`` the receptance is
    ``(M s^2 + C s + K)^-1 = V_top diag(1/(s - lambda)) V^-1[:, n:] M^-1``, so the body
    acceleration transfer is ``s^2 P diag(1/(s - lambda)) (Q0 + s Q1)`` -- O(states) per frequency
    instead of a linear solve. Only the DOFs coupled to the vertical inputs are kept (the lateral
    and yaw DOFs get no input; their response is exactly zero).
    """

    def __init__(self, vehicle: Vehicle, kinematics: str = "paper") -> None:
        mats = assemble_matrices(vehicle)
        K_r, C_r = mats.K_r[:, :4], mats.C_r[:, :4]
        dofs = _coupled_dofs(mats.K, mats.C, K_r, C_r)
        n = dofs.size
        M = mats.M[np.ix_(dofs, dofs)]
        C = mats.C[np.ix_(dofs, dofs)]
        K = mats.K[np.ix_(dofs, dofs)]
        Minv = np.linalg.inv(M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
        lam, V = np.linalg.eig(A)
        self._unique: dict[tuple, WeightedOutputs] = {}
        self._grid_transfer: dict[tuple, np.ndarray] = {}
        W = np.linalg.inv(V)[:, n:] @ Minv
        G = output_matrix(vehicle, kinematics)[:, dofs]  # (12, n)
        self.dofs = dofs
        self.lam = lam
        self.G = G  # real output rows on the kept DOFs
        self.P = G @ V[:n, :]  # (12, 2n)
        self.Vtop = V[:n, :]
        self.Q0 = W @ K_r[dofs]  # (2n, 4)
        self.Q1 = W @ C_r[dofs]
        #: slowest decay rate (1/s) of the vehicle modes and of the ISO weightings (Wf's 0.08 Hz
        #: high-pass, 0.355 1/s): sets the zero padding that makes circular convolution linear
        self.min_decay_rate = float(min(np.min(-lam.real), _WEIGHTING_MIN_DECAY))

    @property
    def decay_time_s(self) -> float:
        """Time after which any (weighted) free response has decayed by e^-14, with margin for the
        t e^(-sigma t) of coinciding poles (~1e-5 in amplitude; its mean-square share of the window is far below 1e-9)."""
        return min(DECAY_E_FOLDS / self.min_decay_rate, MAX_DECAY_S)

    def output_transfer(self, conv, grid: tuple, freq_hz: np.ndarray) -> np.ndarray:
        """Displacement transfers (D, 4, F) of the distinct output directions of ``conv`` from
        the four wheel inputs, ``H_di = g_d V_top diag(1/(s - lambda)) (Q0 + s Q1)[:, i]``,
        on a frequency grid; cached per grid (a few, bounded), so repeated crossings of the
        same length reuse them."""
        key = (conv.ovtv_axes, conv.msi_axes, grid)
        H = self._grid_transfer.get(key)
        if H is None:
            if len(self._grid_transfer) >= GRID_TRANSFERS_PER_VEHICLE:
                self._grid_transfer.pop(next(iter(self._grid_transfer)))
            Pd = self.unique_outputs(conv).rows @ self.Vtop  # (D, 2n)
            res, direct = self.residues(Pd, self.Q0, self.Q1)  # (D, 4, 2n), (D, 4)
            om = 2.0 * np.pi * np.asarray(freq_hz, dtype=float)
            H = matmul_blocks(res.reshape(-1, self.lam.size), pole_matrix(om, self.lam))
            H = H.reshape(*res.shape[:2], om.size)
            H += direct[:, :, None]
            self._grid_transfer[key] = H
        return H

    def residues(self, Pd: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Partial fractions of ``sum_m Pd[d, m] (q0[m, i] + s q1[m, i]) / (s - lambda_m)``:
        ``sum_m r[d, i, m] / (s - lambda_m) + direct[d, i]`` with ``r = Pd (q0 + lambda q1)``
        and ``direct = Pd q1`` (``s / (s - lambda) = 1 + lambda / (s - lambda)``)."""
        q0 = q0.reshape(self.lam.size, -1)
        q1 = q1.reshape(self.lam.size, -1)
        res = Pd[:, None, :] * (q0 + self.lam[:, None] * q1).T[None]
        return res, Pd @ q1

    def unique_outputs(self, conv) -> "WeightedOutputs":
        """The distinct (output direction, weighting) pairs ``conv`` needs (cached per conv)."""
        key = (conv.ovtv_axes, conv.msi_axes)
        out = self._unique.get(key)
        if out is None:
            out = self._unique[key] = WeightedOutputs.build(self.G, conv)
        return out

    def transfer(self, freq_hz: np.ndarray) -> np.ndarray:
        """Acceleration transfer (F, 12, 4), equal to :func:`vehicles.acceleration_transfer`."""
        s = 2j * np.pi * np.asarray(freq_hz, dtype=float)
        d = 1.0 / (s[:, None] - self.lam[None, :])  # (F, 2n)
        DQ = d[:, :, None] * (self.Q0[None] + s[:, None, None] * self.Q1[None])  # (F, 2n, 4)
        return (s**2)[:, None, None] * np.matmul(self.P[None], DQ)

    def response_spectrum(self, freq_hz: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Axis acceleration spectra (12, F) for input spectra R (4, F): modal coordinates first."""
        s = 2j * np.pi * np.asarray(freq_hz, dtype=float)
        d = 1.0 / (s[None, :] - self.lam[:, None])  # (2n, F)
        Y = d * (self.Q0 @ R + s[None, :] * (self.Q1 @ R))  # (2n, F)
        return (s**2)[None, :] * (self.P @ Y)


_MODAL_CACHE: dict[tuple[Vehicle, str], ModalModel] = {}


def modal_model(vehicle: Vehicle, kinematics: str = "paper") -> ModalModel:
    """Cached :class:`ModalModel` for ``vehicle`` (vehicles are frozen dataclasses)."""
    key = (vehicle, kinematics)
    if key not in _MODAL_CACHE:
        _MODAL_CACHE[key] = ModalModel(vehicle, kinematics)
    return _MODAL_CACHE[key]


def fft_response(
    vehicle: Vehicle, inp: WheelInput, kinematics: str = "paper", *, pad_s: float = DEFAULT_PAD_S
) -> np.ndarray:
    """Axis accelerations (12, N) through the frequency-domain transfer functions (from rest)."""
    n = inp.t_s.size
    dt = inp.dt_s
    nfft = sfft.next_fast_len(n + int(np.ceil(pad_s / dt)), real=True)
    R = sfft.rfft(inp.r_m, n=nfft, axis=1)  # (4, F)
    f = np.fft.rfftfreq(nfft, dt)
    A = modal_model(vehicle, kinematics).response_spectrum(f, R)
    return sfft.irfft(A, n=nfft, axis=1)[:, :n]


def fast_axis_mean_squares(vehicle: Vehicle, inp: WheelInput, conv) -> "AxisMeanSquares":
    """The fast path end to end: response spectra times the ISO 2631-1 weighting responses, one
    inverse FFT per distinct weighted output, mean square / squared MSDV over the exposure window.

    Same quantity as ``axis_mean_squares_from_timeseries(fft_response(...))`` (weighting with the
    exact analog response), without forming the unweighted time histories:

    * only the distinct (output direction, weighting) pairs are evaluated (:class:`WeightedOutputs`;
      10 pairs for the paper's 13 axis/weighting uses), in modal coordinates;
    * zero padding: the circular wrap of the response tail lands on the start of the record, so the
      samples before the exposure window (the lead-in) count towards the decay time; the padding
      is ``decay_time_s`` (e^-14 of the slowest vehicle or weighting pole) minus that lead-in.
    """
    n = inp.t_s.size
    dt = inp.dt_s
    mm = modal_model(vehicle, conv.kinematics)
    uo = mm.unique_outputs(conv)
    window = inp.window
    exposure = float(np.count_nonzero(window)) * dt
    if not uo.pairs or exposure == 0.0:
        return uo.collect(np.zeros(len(uo.pairs)), exposure)
    first = int(np.argmax(window))
    last = n - int(np.argmax(window[::-1]))
    contiguous = last - first == np.count_nonzero(window)
    pad = max(0, int(np.ceil(mm.decay_time_s / dt)) - first)
    nfft = sfft.next_fast_len(n + pad, real=True)
    R = sfft.rfft(inp.r_m, n=nfft, axis=1)  # (4, F)
    f = np.fft.rfftfreq(nfft, dt)
    s = 2j * np.pi * f
    H = mm.output_transfer(conv, ("fast", nfft, dt), f)  # (D, 4, F) displacement transfers
    A = H[:, 0] * R[0]
    for i in range(1, 4):
        A += H[:, i] * R[i]
    grid = ("fast", nfft, dt)
    spec = np.empty((len(uo.pairs), f.size), dtype=complex)
    for k, (d, wname) in enumerate(uo.pairs):
        np.multiply(A[d], s2_weighting(wname, grid, f), out=spec[k])
    y = sfft.irfft(spec, n=nfft, axis=1, overwrite_x=True)
    y = y[:, first:last] if contiguous else y[:, :n][:, window]
    return uo.collect(np.einsum("kt,kt->k", y, y) / y.shape[1], exposure)


_S2W_CACHE: dict[tuple, np.ndarray] = {}
_S2W_CACHE_MAX_BYTES = 64 * 2**20
_S2W_CACHE_BYTES = 0
_SECTION_KEYS: dict[str, list] = {}  # weighting name -> [(section key, num, den)]
_SECTIONS: tuple = (None, {})  # (grid, {section: values}) of the latest grid


def s2_weighting(name: str, grid: tuple, f: np.ndarray) -> np.ndarray:
    """``(i 2 pi f)^2 W(f)`` on a frequency grid (cached by ``grid``): acceleration from modal
    displacement times the ISO 2631-1 weighting's exact analog response.

    Evaluated section by section (the blocks of :func:`.weighting.weighting_response`, same
    formula, quadratics in real arithmetic on the imaginary axis), each distinct section once
    per grid (kept for the latest grid only): Wc, Wd, We and Wk share their band-limiting high-
    and low-pass, so the five weightings of the paper's axes cost 11 section evaluations instead
    of 20.
    """
    from .weighting import WEIGHTING_PARAMETERS, _analog_sections

    key = (name, grid)
    w = _S2W_CACHE.get(key)
    if w is None:
        global _S2W_CACHE_BYTES, _SECTIONS
        if _S2W_CACHE_BYTES > _S2W_CACHE_MAX_BYTES:  # running total: O(1) per miss
            _S2W_CACHE.clear()
            _S2W_CACHE_BYTES = 0
        om = 2.0 * np.pi * np.asarray(f, dtype=float)
        om2 = om * om
        w = (-WEIGHTING_PARAMETERS[name].k) * om2 + 0j  # k s^2 at s = i om
        current = _SECTIONS  # sections are kept for the latest grid only (memory); one tuple
        if current[0] != grid:  # per grid, so concurrent callers never mix two grids
            current = _SECTIONS = (grid, {})
        secs = _SECTION_KEYS.get(name)
        if secs is None:
            secs = _SECTION_KEYS[name] = [((num.tobytes(), den.tobytes()), num, den)
                                          for num, den in _analog_sections(name)]
        for skey, num, den in secs:
            sec = current[1].get(skey)
            if sec is None:
                sec = current[1][skey] = _quadratic_on_jw(num, om, om2) / _quadratic_on_jw(den, om, om2)
            w *= sec
        _S2W_CACHE[key] = w
        _S2W_CACHE_BYTES += w.nbytes
    return w


def s2_weighting_powers(names, f: np.ndarray) -> dict[str, np.ndarray]:
    """``|(i 2 pi f)^2 W(f)|^2`` per weighting name, in real arithmetic (not cached):
    ``k^2 om^4`` times each section's ``|num(i om)|^2 / |den(i om)|^2`` with
    ``|c(i om)|^2 = (c0 - c2 om^2)^2 + (c1 om)^2``; the distinct sections of all the names
    (Wc, Wd, We, Wk share their band limits) are evaluated together as one (sections, F) array
    -- the power the road part needs, without forming complex responses."""
    from .weighting import WEIGHTING_PARAMETERS

    index: dict[tuple, int] = {}
    coefs: list[tuple] = []
    rows_of: dict[str, list[int]] = {}
    for name in names:
        if name in rows_of:
            continue
        rows = []
        for sec in _section_power_coefficients(name)[1]:
            if sec not in index:
                index[sec] = len(coefs)
                coefs.append(sec)
            rows.append(index[sec])
        rows_of[name] = rows
    om2 = (2.0 * np.pi * np.asarray(f, dtype=float)) ** 2
    c = np.array(coefs)  # (S, 2, 3): num / den, descending coefficients
    re = c[:, :, 2, None] - c[:, :, 0, None] * om2  # (S, 2, F)
    p = re * re
    p += (c[:, :, 1, None] ** 2) * om2
    sec = p[:, 0] / p[:, 1]  # (S, F)
    om4 = om2 * om2
    out: dict[str, np.ndarray] = {}
    for name, rows in rows_of.items():
        k = WEIGHTING_PARAMETERS[name].k
        w = om4 * (k * k)
        for r in rows:
            w *= sec[r]
        out[name] = w
    return out


_SECTION_POWER: dict[str, tuple] = {}


def _section_power_coefficients(name: str) -> tuple[float, tuple]:
    """(gain k, ((num c0, c1, c2), (den c0, c1, c2)) per section) of a weighting, as floats."""
    got = _SECTION_POWER.get(name)
    if got is None:
        from .weighting import WEIGHTING_PARAMETERS, _analog_sections

        secs = []
        for num, den in _analog_sections(name):
            pad = [tuple(float(x) for x in np.concatenate([np.zeros(3 - c.size), c])) for c in (num, den)]
            secs.append(tuple(pad))
        got = _SECTION_POWER[name] = (float(WEIGHTING_PARAMETERS[name].k), tuple(secs))
    return got


def _quadratic_on_jw(c: np.ndarray, om: np.ndarray, om2: np.ndarray):
    """Polynomial ``c`` (descending, degree <= 2) at ``s = i om``: ``(c0 - c2 om^2) + i c1 om``
    in real arithmetic (a fraction of ``np.polyval``'s cost on complex arrays)."""
    c = np.concatenate([np.zeros(3 - c.size), c])
    if c[0] == 0.0 and c[1] == 0.0:
        return c[2]
    out = np.empty(om.shape, dtype=complex)
    out.real = c[2] - c[0] * om2 if c[0] else c[2]
    out.imag = c[1] * om if c[1] else 0.0
    return out


def clear_grid_caches() -> None:
    """Forget the per-grid caches (weightings and transfers on FFT grids); the vehicles' modal
    models are kept."""
    global _SECTIONS, _S2W_CACHE_BYTES
    _S2W_CACHE.clear()
    _S2W_CACHE_BYTES = 0
    _SECTIONS = (None, {})
    for mm in _MODAL_CACHE.values():
        mm._grid_transfer.clear()
