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
        W = np.linalg.inv(V)[:, n:] @ Minv
        G = output_matrix(vehicle, kinematics)[:, dofs]  # (12, n)
        self.dofs = dofs
        self.lam = lam
        self.P = G @ V[:n, :]  # (12, 2n)
        self.Q0 = W @ K_r[dofs]  # (2n, 4)
        self.Q1 = W @ C_r[dofs]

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


#: Zero padding of the fast path's frequency-domain weighting (decay of the Wf-weighted response).
WEIGHTING_PAD_S = 100.0


def fast_axis_mean_squares(vehicle: Vehicle, inp: WheelInput, conv) -> "AxisMeanSquares":
    """The fast path end to end: response spectra times the ISO 2631-1 weighting responses, one
    inverse FFT per weighted axis, mean square / squared MSDV over the exposure window.

    Same quantity as ``axis_mean_squares_from_timeseries(fft_response(...))`` (weighting with the
    exact analog response), without forming the unweighted time histories.
    """
    from .conventions import AxisMeanSquares, weighting_on_grid
    from .iso2631 import axis_weighting
    from .vehicles import OUTPUT_AXES

    n = inp.t_s.size
    dt = inp.dt_s
    nfft = sfft.next_fast_len(n + int(np.ceil(WEIGHTING_PAD_S / dt)), real=True)
    R = sfft.rfft(inp.r_m, n=nfft, axis=1)
    f = np.fft.rfftfreq(nfft, dt)
    axes = sorted(set(conv.ovtv_axes) | set(conv.msi_axes), key=OUTPUT_AXES.index)
    mm = modal_model(vehicle, conv.kinematics)
    rows = [OUTPUT_AXES.index(a) for a in axes]
    # bins where the input spectrum vanishes (road band-limited to n_max v, VIV at a few Hz)
    # contribute nothing: evaluate the modal response only where |R| > 1e-12 max |R|
    mag = np.max(np.abs(R), axis=0)
    live = np.nonzero(mag > 1e-12 * mag.max())[0] if mag.max() > 0 else np.zeros(0, dtype=int)
    s = 2j * np.pi * f[live]
    Rl = R[:, live]
    d = 1.0 / (s[None, :] - mm.lam[:, None])
    Y = d * (mm.Q0 @ Rl + s[None, :] * (mm.Q1 @ Rl))
    A = np.zeros((len(rows), f.size), dtype=complex)
    A[:, live] = (s**2)[None, :] * (mm.P[rows] @ Y)  # (len(axes), F)
    window = inp.window
    exposure = float(np.count_nonzero(window)) * dt
    grid = ("fast", nfft, dt)
    done: dict[tuple, float] = {}  # identical output rows (e.g. seat_z = floor_z) computed once

    def weighted_ms(k: int, name: str) -> float:
        key = (mm.P[rows[k]].tobytes(), name)
        if key not in done:
            y = sfft.irfft(A[k] * weighting_on_grid(name, grid, f, False), n=nfft)[:n][window]
            done[key] = float(np.mean(y * y))
        return done[key]

    ms = {ax: weighted_ms(k, axis_weighting(ax)) for k, ax in enumerate(axes) if ax in conv.ovtv_axes}
    md = {ax: weighted_ms(k, "Wf") * exposure for k, ax in enumerate(axes) if ax in conv.msi_axes}
    return AxisMeanSquares(ms, md, exposure)
