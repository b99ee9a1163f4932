"""Many modal fits at once: :func:`~vivride_ros.estimation.modeshape.modal_fit` for every peak
of a tracker update in one set of array operations (issue 24).

An update fits ~5-10 peaks, each a 16-value least squares whose cost was ~40 numpy calls on
16-value arrays. :func:`modal_fits` stacks the peaks' amplitudes and noise (``(P, n)``) and
every candidate shape of every peak (``(R, n)``, each row tagged with its peak) and takes the
usual case's arithmetic for all of them together: the floor, the aggregate SNR (noise deficit),
the MACs of every candidate, the weighted least squares on the matched shape and its reduced
chi-square. A peak whose fit is anything else — a sensor non-finite or left out of the shape or
the floor, no matched mode, no model, a matched shape that fails its check (then the
explanations: shape without a sensor, another mode, a standing wave) — is handed to
:func:`~vivride_ros.estimation.modeshape.modal_fit` itself, so every branch keeps its one
implementation; only the usual case ("shape": every sensor usable, the matched shape fits or
cannot be checked) is computed here, with the same formulas (see modeshape's docstring) summed
in other orders: within ~1e-15 relative of :func:`modal_fit`'s values (the tests hold 1e-12).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vivride_ros.estimation.modeshape import (
    DEFAULT_MAC_WARN,
    MIN_CHECK_SENSORS,
    MIN_SHAPE_FRACTION,
    NOISE_DEFICIT_MAX,
    ModalFit,
    ShapeCandidate,
    WaveFamily,
    _gains,
    modal_fit,
)
from vivride_ros.estimation.spectrum import FloatArray

#: Fewest requests of the usual case worth batching: the batch's ~80 array operations cost about
#: what two or three single fits do (16 sensors, bench_worker's recording: per fit 95-115 us
#: batched alone, 80-98 in twos, 51-67 in threes, 36-58 in fives, against 73-95 us one by one;
#: loaded 2-core machine, one BLAS thread).
MIN_BATCH = 3


@dataclass(frozen=True)
class FitRequest:
    """One :func:`~vivride_ros.estimation.modeshape.modal_fit` call's arguments (the same names
    and meanings): the per-sensor complex amplitudes, m, their noise, m, the candidate shapes,
    the matched mode index (-1: none) and the keyword options."""

    complex_amplitude_m: np.ndarray
    noise_std_m: FloatArray
    candidates: Sequence[ShapeCandidate]
    matched: int
    have_model: bool = True
    shape_untrusted: np.ndarray | None = None
    floor_untrusted: np.ndarray | None = None
    mac_warn: float = DEFAULT_MAC_WARN
    with_gains: bool = True
    wave: WaveFamily | None = None
    unshaped: bool = False

    def single(self) -> ModalFit:
        """The request fitted on its own (:func:`~vivride_ros.estimation.modeshape.modal_fit`)."""
        return modal_fit(self.complex_amplitude_m, self.noise_std_m, self.candidates,
                         self.matched, have_model=self.have_model,
                         shape_untrusted=self.shape_untrusted,
                         floor_untrusted=self.floor_untrusted, mac_warn=self.mac_warn,
                         with_gains=self.with_gains, wave=self.wave, unshaped=self.unshaped)


def _usual(r: FitRequest, n: int) -> bool:
    """The request may take the batched usual case: ``n`` sensors, every one usable and trusted,
    a model and a matched mode among the candidates (the data decide the rest)."""
    if not (r.have_model and r.matched >= 0 and n >= MIN_CHECK_SENSORS
            and np.size(r.noise_std_m) == n):
        return False
    for untrusted in (r.shape_untrusted, r.floor_untrusted):
        if untrusted is not None and np.asarray(untrusted).any():
            return False
    js = [cd.mode_index for cd in r.candidates]
    return (r.matched in js and len(set(js)) == len(js)
            and all(len(cd.psi) == n for cd in r.candidates))


def modal_fits(requests: Sequence[FitRequest]) -> list[ModalFit]:
    """:func:`~vivride_ros.estimation.modeshape.modal_fit` of every request, in order: the
    usual case of all requests with the same number of sensors batched (module docstring),
    every other one fitted on its own."""
    out: list[ModalFit | None] = [None] * len(requests)
    n = len(np.asarray(requests[0].complex_amplitude_m).reshape(-1)) if requests else 0
    batch = [i for i, r in enumerate(requests)
             if np.asarray(r.complex_amplitude_m).size == n and _usual(r, n)]
    if len(batch) >= MIN_BATCH:
        c = np.array([np.asarray(requests[i].complex_amplitude_m, dtype=complex).reshape(-1)
                      for i in batch])
        s_raw = np.array([np.asarray(requests[i].noise_std_m, dtype=float).reshape(-1)
                          for i in batch])
        ok = (np.isfinite(c) & np.isfinite(s_raw) & (s_raw >= 0)).all(axis=1)
        keep = ok.nonzero()[0]
        if len(keep) < len(batch):
            batch, c, s_raw = [batch[k] for k in keep], c[keep], s_raw[keep]
        for i, fit in zip(batch, _usual_fits([requests[i] for i in batch], c, s_raw)):
            out[i] = fit
    return [fit if fit is not None else requests[i].single() for i, fit in enumerate(out)]


def _usual_fits(reqs: list[FitRequest], c: np.ndarray, s_raw: np.ndarray
                ) -> list[ModalFit | None]:
    """The usual case of ``reqs`` (amplitudes ``c`` and noise ``s_raw``, ``(P, n)``, all
    finite): a :class:`ModalFit` per request, or None where the fit leaves it (to
    :func:`modal_fit`)."""
    p_n, n = c.shape
    if p_n == 0:
        return []
    amp = np.abs(c)
    # a noiseless input must not make the weights overflow: floor sigma far below any signal
    tiny = np.maximum(1e-9 * amp.max(axis=1), 1e-150)
    s = np.maximum(s_raw, tiny[:, None])
    rows = np.arange(p_n)
    i_floor = np.argmax(amp, axis=1)
    floor_m, floor_std = amp[rows, i_floor].tolist(), s[rows, i_floor].tolist()
    power = (amp ** 2).sum(axis=1)
    # (np.divide's where= instead of np.errstate: a context costs as much as a small batch's sum)
    deficit = np.divide(2.0 * (s ** 2).sum(axis=1), power, out=np.full(p_n, math.inf),
                        where=power > 0)
    checkable = deficit <= NOISE_DEFICIT_MAX
    # every candidate of every request: one row each, its request's index in ``of``
    of = np.array([k for k, r in enumerate(reqs) for _ in r.candidates], dtype=np.intp)
    shapes = np.array([np.asarray(cd.psi, dtype=float).reshape(-1) for r in reqs
                       for cd in r.candidates]).reshape(len(of), n)
    inside = np.isfinite(shapes)
    sh = np.where(inside, shapes, 0.0)
    first = np.searchsorted(of, np.arange(p_n + 1))
    # (each request's dot products as modal_fit takes them, one matrix-vector product: a MAC far
    # from 1 is a small difference of the products' terms, whose order sets its last digits)
    dots = np.abs(np.concatenate([sh[first[k]:first[k + 1]] @ c[k] for k in range(p_n)])) ** 2
    den_mac = (sh * sh).sum(axis=1) * (inside * amp[of] ** 2).sum(axis=1)
    macs = np.divide(dots, den_mac, out=np.full(len(of), math.nan),
                     where=(inside.sum(axis=1) >= MIN_CHECK_SENSORS) & (den_mac > 0))
    # the matched shape's weighted least squares (the sensors away from its nodes)
    at = [[cd.mode_index for cd in r.candidates].index(r.matched) for r in reqs]
    m_row = first[:-1] + np.array(at, dtype=np.intp)
    anti = np.array([r.candidates[i].antinode_value for r, i in zip(reqs, at)], dtype=float)
    psi, fin = sh[m_row], inside[m_row]  # (0 where the shape is unknown)
    use = fin & (np.abs(psi) >= MIN_SHAPE_FRACTION * anti[:, None])
    pu = np.where(use, psi, 0.0)
    w = 1.0 / s ** 2
    fitted = use.any(axis=1)
    den = np.where(fitted, (w * pu ** 2).sum(axis=1), 1.0)
    q = (w * pu * c).sum(axis=1) / den
    # reduced chi-square over the sensors where the shape is known (not only off its nodes)
    dof = fin.sum(axis=1) - 1
    r2 = np.where(fin, np.abs(c - q[:, None] * psi) ** 2 / (2.0 * s ** 2), 0.0)
    residual = np.where(checkable & fitted & (dof > 0), r2.sum(axis=1) / np.maximum(dof, 1),
                        math.nan)
    shape_amp = np.abs(q) * anti
    shape_std = anti / np.sqrt(den)
    # (Python numbers for the per-request work: the same values)
    macs_l, m_row_l, first_l, at_check = macs.tolist(), m_row.tolist(), first.tolist(), \
        checkable.tolist()
    amp_l, std_l, res_l, def_l = shape_amp.tolist(), shape_std.tolist(), residual.tolist(), \
        deficit.tolist()
    out: list[ModalFit | None] = []
    for k, (r, ok_k, fit_k) in enumerate(zip(reqs, at_check, fitted.tolist())):
        mac_m = macs_l[m_row_l[k]] if ok_k else math.nan
        if not (fit_k and (not ok_k or mac_m >= r.mac_warn)):
            out.append(None)  # the shape fails its check (or fits no sensor): modal_fit's branches
            continue
        best = alt = -1
        best_mac = alt_mac = math.nan
        if ok_k:
            for cd, m in zip(r.candidates, macs_l[first_l[k]:first_l[k + 1]]):
                j = cd.mode_index
                if not math.isfinite(m):
                    continue
                if best < 0 or (m, -j) > (best_mac, -best):
                    best, best_mac = j, m
                if j != r.matched and (alt < 0 or (m, -j) > (alt_mac, -alt)):
                    alt, alt_mac = j, m
        a_est, a_std = amp_l[k], std_l[k]
        fl, fl_std = floor_m[k], floor_std[k]
        gains = (_gains(c[k], s[k], r.candidates[at[k]], np.ones(n, dtype=bool))
                 if ok_k and r.with_gains else (complex(math.nan, math.nan),) * n)
        out.append(ModalFit(
            amplitude_m=max(a_est, fl), amplitude_std_m=max(a_std if a_est >= fl else fl_std,
                                                            fl_std),
            floor_m=fl, floor_std_m=fl_std, shape_amplitude_m=a_est, mac=mac_m,
            residual=res_l[k], checkable=ok_k, noise_deficit=def_l[k], best_mode_index=best, best_mode_mac=best_mac,
            alternative_index=alt, alternative_mac=alt_mac, shape_ok=True, basis="shape",
            basis_mode_index=r.matched, excluded=(), explained_sensor=-1,
            explained_mac=math.nan, gains=gains))
    return out
