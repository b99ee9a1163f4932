"""Issue 24, the modal fit's arithmetic: ``modal_fit`` (the matched shape's leave-one-out sums
computed once for the gains and a failing shape's explanation; untrusted-sensor masks with no
sensor in them taken as none; what is derived from the candidate shapes alone kept in a
``ShapeStack``) and the fault evidence's diagnoses (the sensors with new gains diagnosed
together) against main's ``modal_fit`` and ``_diagnose`` at 60f4147, kept here verbatim as the
oracles, on random inputs (Hypothesis): every field of the result equal, bit for bit (NaN alike).
The inputs reach the changed branches: a sensor with a sign or scale fault (the matched shape
fails, the others fit it: the leave-one-out explanation and the gains), all-False and random
untrusted masks, NaN amplitudes and noise, no matched mode."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vivride_ros.estimation.modeshape import (
    DEFAULT_MAC_WARN,
    MAC_GOOD,
    MIN_CHECK_SENSORS,
    MIN_FAULT_SENSORS,
    MIN_GAIN_SHAPE,
    MIN_GAIN_SNR,
    NOISE_DEFICIT_MAX,
    SCALE_TOLERANCE,
    FloatArray,
    ModalFit,
    SensorFault,
    SensorFaultEvidence,
    ShapeCandidate,
    ShapeStack,
    WaveFamily,
    _leave_one_out,
    _ls,
    _macs,
    _wave_fit,
    modal_fit,
    over_reads,
    unshaped_sigma_m,
)
from vivride_ros.estimation.spectrum import median

FEW = settings(max_examples=100, deadline=None)


# -- the old code (60f4147) ----------------------------------------------------------------
def old_modal_fit(
    complex_amplitude_m: np.ndarray,
    noise_std_m: FloatArray,
    candidates: Sequence[ShapeCandidate],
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
    """main's modal_fit at 60f4147 (verbatim but for the names and this docstring)."""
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
    if shape_untrusted is not None:
        t_shape = ok & ~np.asarray(shape_untrusted, dtype=bool)
        if not t_shape.any():
            t_shape = ok
    if floor_untrusted is not None:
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
    by_index = {cand.mode_index: cand for cand in candidates}
    if matched >= 0 and matched not in by_index:
        raise ValueError(f"matched mode {matched} is not among the candidates")

    idx = list(by_index)
    shapes = np.array([np.asarray(by_index[j].psi, dtype=float) for j in idx]).reshape(len(idx), n)
    split = t_shape is not ok and bool(left_out.any())  # usable sensors left out of the shape
    # (the MACs decide nothing unless the shape is checkable)
    whole = None if every else ok  # (the mask of every usable sensor: None when that is all)
    macs_all = dict(zip(idx, _macs(shapes, c, whole))) if checkable else {}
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
        full = _ls(c, s, psi_m, cd.antinode_value, whole)
        if full is not None and checkable:
            use = np.isfinite(psi_m) if every else ok & np.isfinite(psi_m)
            dof = int(use.sum()) - 1
            if dof > 0:
                if dof + 1 == n:  # every sensor (the same values in the same order)
                    r, su = c - full[0] * psi_m, s
                else:
                    r, su = c[use] - full[0] * psi_m[use], s[use]
                residual = float((np.abs(r) ** 2 / (2.0 * su ** 2)).sum() / dof)
        fit_t = _ls(c, s, psi_m, cd.antinode_value, t_shape) if split else full
        if fit_t is not None:
            shape_amp = fit_t[1]
    no_gains = (complex(math.nan, math.nan),) * n
    gains = old_gains(c, s, by_index[matched], ok) if (checkable and matched >= 0 and with_gains) \
        else no_gains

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
            mac_k, q_k, std_k = _leave_one_out(np.asarray(cd.psi, dtype=float), c, s, t_shape,
                                               cd.antinode_value)
            with np.errstate(invalid="ignore"):
                good = np.nonzero(mac_k >= MAC_GOOD)[0]
            if good.size and np.isfinite(q_k[good]).any():
                k = int(good[np.argmax(np.where(np.isfinite(q_k[good]), mac_k[good], -1.0))])
                # only a sensor the others show to over-read stops bounding the floor (a sign
                # fault, an unmeasurable gain, e.g. at a node of the model, or an under-reading
                # sensor still do: what it measures is at most the deck's motion)
                fmask = t_floor.copy()
                if gains is no_gains:
                    gains = old_gains(c, s, cd, ok)
                if over_reads(gains[k]):
                    fmask[k] = False
                fl, fl_std = floor_of(fmask & ok)
                options.append((abs(q_k[k]) * cd.antinode_value, float(std_k[k]), fl, fl_std,
                                "shape without sensor", matched, k, float(mac_k[k])))
        for j, m_j in macs_t.items():
            if j != matched and m_j >= mac_warn:
                cd = by_index[j]
                fit_j = _ls(c, s, np.asarray(cd.psi, dtype=float), cd.antinode_value, t_shape)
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




def old_gains(c: np.ndarray, s: np.ndarray, cand: ShapeCandidate,
           ok: np.ndarray) -> tuple[complex, ...]:
    """Per sensor ``c_k / (q_{-k} psi_k)`` where the other sensors (>= MIN_FAULT_SENSORS) fit
    the shape with MAC >= MAC_GOOD and predict well above the noise; NaN otherwise."""
    n = c.size
    nan = complex(math.nan, math.nan)
    if int(ok.sum()) - 1 < MIN_FAULT_SENSORS:
        return tuple(nan for _ in range(n))
    psi = np.asarray(cand.psi, dtype=float)
    mac_k, q_k, _ = _leave_one_out(psi, c, s, ok, cand.antinode_value)
    with np.errstate(invalid="ignore"):
        pred = q_k * np.where(np.isfinite(psi), psi, 0.0)
        measurable = (ok & (np.abs(psi) >= MIN_GAIN_SHAPE * cand.antinode_value)
                      & (mac_k >= MAC_GOOD) & (np.abs(pred) >= MIN_GAIN_SNR * s))
    if not measurable.any():
        return tuple(nan for _ in range(n))
    g = np.divide(c, pred, out=np.full(n, nan), where=measurable)
    return tuple(complex(v) for v in g.tolist())




# -- the test --------------------------------------------------------------------------------
def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, complex) and isinstance(b, complex):
        return _same(a.real, b.real) and _same(a.imag, b.imag)
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


@FEW
@given(seed=st.integers(0, 2**32 - 1))
def test_modal_fit_is_the_old_one(seed) -> None:
    """Every field of ``modal_fit``'s result is the old one's, bit for bit. Each case's inputs
    are drawn from the seed (uniformly: the faulted sensor, the masks and the flags vary
    together, as they must to reach a failing shape's leave-one-out with sensors left out)."""
    rng = np.random.default_rng(seed)
    n, n_modes = int(rng.integers(2, 10)), int(rng.integers(1, 4))
    matched = int(rng.integers(-1, n_modes))
    fault = str(rng.choice(["none", "sign", "sign", "scale", "nan"]))
    noise = float(rng.choice([1e-6, 1e-3, 1e-3, 0.3]))
    shape_mask, floor_mask = rng.choice(["none", "false", "random", "random"], 2)
    with_gains, unshaped = bool(rng.random() < 0.5), bool(rng.random() < 0.2)
    have_model = bool(rng.random() < 0.9)
    x = np.linspace(0.05, 0.95, n)
    cands = []
    for j in range(n_modes):
        psi = np.sin((j + 1) * np.pi * x)
        if rng.random() < 0.2:
            psi[int(rng.integers(n))] = np.nan
        cands.append(ShapeCandidate(j, psi, 1.0))
    base = cands[max(matched, 0)].psi
    c = (0.1 * np.exp(1j * rng.uniform(0, 6))) * np.nan_to_num(base) \
        + noise * 0.1 * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    k = int(rng.integers(n))
    if fault == "sign":
        c[k] = -c[k]
    elif fault == "scale":
        c[k] *= 3.0
    elif fault == "nan":
        c[k] = complex(math.nan, math.nan)
    s = np.full(n, noise * 0.1) * rng.uniform(0.5, 2.0, n)
    if rng.random() < 0.2:
        s[int(rng.integers(n))] = np.nan

    def mask(kind: str) -> np.ndarray | None:
        if kind == "none":
            return None
        m = np.zeros(n, dtype=bool)
        if kind == "random":
            m[rng.random(n) < 0.3] = True
        return m

    kw = dict(have_model=have_model, shape_untrusted=mask(shape_mask),
              floor_untrusted=mask(floor_mask), with_gains=with_gains, unshaped=unshaped)
    old = old_modal_fit(c, s, cands, matched, **kw)
    # the candidates as a list, and as a ShapeStack that another fit (other amplitudes, every
    # sensor usable) used first, as the tracker keeps one per set of fit inputs (twice: what
    # the first fit keeps in it must not change the second's result)
    stack = ShapeStack(cands)
    modal_fit(np.nan_to_num(c[::-1]), np.full(n, 1e-3), stack, matched)
    for new in (modal_fit(c, s, cands, matched, **kw), modal_fit(c, s, stack, matched, **kw),
                modal_fit(c, s, stack, matched, **kw)):
        for f in dataclasses.fields(ModalFit):
            assert _same(getattr(new, f.name), getattr(old, f.name)), f.name


def old_diagnose(self: SensorFaultEvidence, sensor_id: str) -> SensorFault | None:
    """SensorFaultEvidence._diagnose of 60f4147 (one sensor's gains, its own array calls)."""
    g = self._gains.get(sensor_id)
    if not g or len(g) < self.min_count:
        return None
    arr = np.array(g)
    mag = np.abs(arr)
    need = self.agree * len(arr)
    med = median(mag)
    if np.count_nonzero(arr.real < 0) >= need:
        return SensorFault(sensor_id, "sign", median(mag[arr.real < 0]), len(arr))
    if np.count_nonzero(mag > SCALE_TOLERANCE) >= need or \
            np.count_nonzero(mag < 1 / SCALE_TOLERANCE) >= need:
        return SensorFault(sensor_id, "scale", med, len(arr))
    return None


@FEW
@given(seed=st.integers(0, 2**32 - 1))
def test_fault_diagnoses_are_the_old_ones(seed) -> None:
    """The fault evidence's diagnoses (``faults``: the sensors with new gains diagnosed together,
    and ``diagnosis`` one by one) are the old per-sensor ones, field for field, after every
    round of a random feed: sensors with few gains, as many as one another or not, gains
    rolling out of a short history, signs inverted and scales off for some of them."""
    rng = np.random.default_rng(seed)
    ids = [f"s{i}" for i in range(int(rng.integers(1, 9)))]
    ev = SensorFaultEvidence(history=int(rng.integers(6, 12)), min_count=int(rng.integers(1, 6)),
                             agree=float(rng.choice([0.8, 0.6, 1.0])))
    kind = {sid: rng.choice(["ok", "sign", "scale", "mixed"]) for sid in ids}
    for _ in range(int(rng.integers(1, 14))):
        for sid in ids:
            if rng.random() < 0.8:  # (some sensors miss a round: the counts differ)
                g = complex(rng.uniform(0.9, 1.1), rng.uniform(-0.1, 0.1))
                k = kind[sid] if kind[sid] != "mixed" else rng.choice(["ok", "sign", "scale"])
                g = -g if k == "sign" else g * float(rng.choice([1.6, 0.5])) if k == "scale" else g
                ev.add(sid, g)
        want = {sid: old_diagnose(ev, sid) for sid in ids}
        assert ev.faults(ids) == {sid: d for sid, d in want.items() if d is not None}
        assert all(ev.diagnosis(sid) == want[sid] for sid in ids)
