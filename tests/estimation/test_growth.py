"""The safety path's batched growth terms and sensor rows against the formulas they replaced
(issue 24: the same numbers, bit for bit, on random inputs).

Oracles: the code of 60f4147 kept here verbatim (``_old_*``): the nowcast's two calls of
``tracker.combine_sensor_amplitudes_many`` / ``combine_sensor_amplitudes`` through
``modeshape.antinode_amplitudes`` for the growth terms, and ``Nowcaster.estimate``'s one slice
per sensor stacked for a fit's samples.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vivride_ros.estimation.growth import growth_terms, sensor_terms
from vivride_ros.estimation.nowcast import SensorRows

MIN_SHAPE_FRACTION = 0.05  # (modeshape's, as at 60f4147)


# -- the formulas of 60f4147, the oracle -----------------------------------------------------
def _old_antinode_amplitudes(cs, noise_std, psi, antinode_value):  # noqa: ANN001, ANN202
    s = np.maximum(np.asarray(noise_std, dtype=float), 1e-300)
    p = np.asarray(psi, dtype=float)
    use = np.isfinite(p) & (np.abs(p) >= MIN_SHAPE_FRACTION * antinode_value)
    if not use.any():
        return [None] * len(cs)
    w = 1.0 / s[use] ** 2
    den = float(np.sum(w * p[use] ** 2))
    wp = w * p[use]
    std = antinode_value / math.sqrt(den)
    out = []
    for ca in cs:
        q = complex(np.sum(wp * np.asarray(ca, dtype=complex)[use]) / den)
        out.append((abs(q) * antinode_value, std))
    return out


def _old_combine_many(cs, sig_m, psi, antinode_value=1.0):  # noqa: ANN001, ANN202
    ests = (_old_antinode_amplitudes(cs, sig_m, psi, antinode_value) if psi is not None
            else [None] * len(cs))
    out = []
    for c_m, est in zip(cs, ests):
        if est is not None:
            out.append(est)
            continue
        amp = np.abs(c_m)
        i_max = int(np.argmax(amp))
        out.append((float(amp[i_max]), float(sig_m[i_max])))
    return out


def _old_growth(c0, c1, s0, s1, psi, anti, d):  # noqa: ANN001, ANN202
    (a_plain, _), (a_hi, _), (a_lo, _) = _old_combine_many([c0, c0 + d * c1, c0 - d * c1], s0,
                                                           psi, anti)
    _, g_std = _old_combine_many([c1], s1, psi, anti)[0]
    return a_plain, a_hi, a_lo, g_std


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 16), st.sampled_from(["shape", "none", "nodes"]))
def test_growth_terms_equal_the_four_combinations(seed: int, n: int, kind: str) -> None:
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-4, 0)
    c0 = (rng.normal(size=n) + 1j * rng.normal(size=n)) * scale
    c1 = (rng.normal(size=n) + 1j * rng.normal(size=n)) * scale * rng.uniform(0, 0.2)
    s0 = np.abs(rng.normal(size=n)) * scale * 0.1 + (0.0 if rng.random() < 0.2 else 1e-6)
    s1 = np.abs(rng.normal(size=n)) * scale * 0.05
    anti = float(rng.uniform(0.5, 1.5))
    psi = None
    if kind == "shape":
        psi = rng.uniform(-anti, anti, size=n)
        psi[rng.random(n) < 0.2] = math.nan  # (sensors not used)
        psi[rng.random(n) < 0.2] = 0.01 * anti  # (near a node)
    elif kind == "nodes":  # every sensor near a node: the largest sensor amplitude
        psi = rng.uniform(-0.04, 0.04, size=n) * anti
    d = float(rng.choice([1.0, 0.5, 2.0]))
    got = growth_terms(c0, c1, s0, s1, psi, anti, d)
    want = _old_growth(c0, c1, s0, s1, psi, anti, d)
    assert tuple(got) == want  # (bit for bit)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_sensor_rows_take_equals_the_stacked_slices(seed: int) -> None:
    rng = np.random.default_rng(seed)
    k, n_max = int(rng.integers(1, 17)), int(rng.integers(8, 400))
    sids = [f"s{i}" for i in range(k)]
    x = rng.normal(size=(k, n_max))
    rows = SensorRows.of(sids, x)
    n = int(rng.integers(1, n_max + 1))
    pick = [s for s in sids if rng.random() < 0.7] or sids[:1]
    if rng.random() < 0.3:
        pick = sids  # (every row in order: the contiguous copy)
    order = list(rng.permutation(len(pick))) if rng.random() < 0.3 else range(len(pick))
    pick = [pick[i] for i in order]
    old = np.stack([x[sids.index(s)][-n:] for s in pick])  # (60f4147: one slice per sensor)
    got = rows.take(pick, n)
    assert got is not None and got.flags["C_CONTIGUOUS"]
    assert np.array_equal(got, old) and got.dtype == old.dtype
    assert np.array_equal(rows.tail(pick[0], n), old[0])
    assert rows.take([*pick, "absent"], n) is None
    r = rng.normal(size=(4, n))  # (the fit's product: the same values in, the same out)
    assert np.array_equal(got @ r.T, old @ r.T)


def _old_sensor_terms(beta, var, rot, gain):  # noqa: ANN001, ANN202
    c0 = (beta[:, 0] - 1j * beta[:, 1]) * rot / gain
    c1 = (beta[:, 2] - 1j * beta[:, 3]) * rot / gain
    s0 = np.sqrt(np.maximum((var[:, 0] + var[:, 1]) / 2, 1e-30)) / gain
    s1 = np.sqrt(np.maximum((var[:, 2] + var[:, 3]) / 2, 1e-36)) / gain
    return c0, c1, s0, s1


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 16))
def test_sensor_terms_equal_the_separate_formulas(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    beta = rng.normal(size=(n, 4)) * 10.0 ** rng.uniform(-6, 1)
    var = np.abs(rng.normal(size=(n, 4))) * 10.0 ** rng.uniform(-40, -2, size=(n, 4))
    if rng.random() < 0.2:  # (NaN and inf pass through alike)
        beta[rng.integers(n), rng.integers(4)] = rng.choice([math.nan, math.inf])
        var[rng.integers(n), rng.integers(4)] = math.nan
    rot = np.exp(-2j * math.pi * rng.uniform(0.05, 5) * rng.uniform(0, 1e5, size=n))
    gain = rng.uniform(0.5, 1.0, size=n) * (2 * math.pi * rng.uniform(0.05, 5)) ** 2
    with np.errstate(invalid="ignore"):  # (inf - i inf: NaN in both)
        got, want = sensor_terms(beta, var, rot, gain), _old_sensor_terms(beta, var, rot, gain)
    for g, w in zip(got, want):
        assert g.dtype == w.dtype and np.array_equal(g, w, equal_nan=True)
        assert np.array_equal(np.signbit(g.real if np.iscomplexobj(g) else g),
                              np.signbit(w.real if np.iscomplexobj(w) else w))
