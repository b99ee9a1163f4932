"""Issue 24's rooms give what the code they replace gave: each rewritten function against a copy
of the old one kept here as the oracle (the code of main at eaa1b64, an independent reference
to the new one), on random inputs (Hypothesis), every number within 1e-9 relative and every
index, bin, pair and state equal.

The whole update's outputs are compared by bench/bench_worker.py against that revision."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vivride_ros.estimation.association import associate, kalman_update, predict_variance
from vivride_ros.estimation.detector import find_peaks
from vivride_ros.estimation.peaks import (
    exclusion_mask,
    interpolate_peaks,
    peak_exclusions,
    pick_peaks,
    spectral_peaks,
)
from vivride_ros.estimation.detector import clip_spikes, clip_spikes_many
from vivride_ros.estimation.spectrum import median, median_rows
from vivride_ros.estimation.state_machine import Timers, TrackState, next_state, run_timers

REL = 1e-9
FEW = settings(max_examples=40, deadline=None)


# -- the old code (eaa1b64), verbatim but for names (its median: numpy's, which spectrum.median
# is bit for bit, tests/estimation/test_full_update_equivalence.py) -------------------------
def old_noise_floor_power(power, lo, hi, exclude):
    mask = np.zeros(len(power), dtype=bool)
    mask[lo:hi] = True
    for a, b in exclude:
        mask[max(a, 0): max(b, 0)] = False
    sel = power[mask]
    if sel.size == 0:
        sel = power[lo:hi]
    if sel.size == 0:
        return 0.0
    return float(np.median(sel)) / math.log(2.0)


def old_find_peaks(power, lo, hi, max_peaks, min_ratio):
    if hi - lo < 3:
        return []
    seg = power[lo:hi]
    inner = np.flatnonzero((seg[1:-1] >= seg[:-2]) & (seg[1:-1] > seg[2:])) + 1 + lo
    if inner.size == 0:
        return []
    floor = old_noise_floor_power(power, lo, hi, [])
    inner = inner[power[inner] > min_ratio * floor]
    order = inner[np.argsort(-power[inner], kind="stable")]
    chosen = []
    for k in order:
        if all(abs(int(k) - c) > 2 for c in chosen):
            chosen.append(int(k))
        if len(chosen) >= max_peaks:
            break
    return chosen


def old_hann_kernel_at(d):
    if abs(abs(d) - 1.0) < 1e-9:
        return 0.5
    x = math.pi * d
    y = x if x != 0 else float(np.finfo(float).eps)
    return float(np.sin(y)) / y / (1.0 - d * d)


def old_hann_interpolate(mag_m1, mag_0, mag_p1):
    den = mag_m1 + 2.0 * mag_0 + mag_p1
    if not den > 0:
        return 0.0, 0.0
    delta = 2.0 * (mag_p1 - mag_m1) / den
    delta = min(max(delta, -1.0), 1.0)
    return delta, float(mag_0 / old_hann_kernel_at(delta))


def old_tracker_mask(n_bins, slo, shi, ks, ref_df, df):
    mask = np.zeros(n_bins, dtype=bool)
    mask[slo:shi] = True
    for k in ks:
        kk = int(round(k * ref_df / df))
        mask[max(kk - 4, 0): kk + 5] = False
    if not mask.any():
        mask[slo:shi] = True
    return mask


def old_guard_mask(n_bins, glo, ghi, gks, ref_df, df):
    mask = np.zeros(n_bins, dtype=bool)
    mask[max(glo - 3, 2):ghi] = True
    for k in gks:
        kk = int(round(k * ref_df / df))
        mask[max(kk - 4, 0): kk + 5] = False
    return mask


def old_associate(tracks, peaks, track_gate_hz):
    """tracks: (f, p_f, track_id); peaks: (f, f_std); the pairs in the order observed."""
    pairs = []
    for i, (tf, pf, tid) in enumerate(tracks):
        for j, (f, f_std) in enumerate(peaks):
            d = abs(f - tf)
            gate = max(track_gate_hz, 3.0 * math.sqrt(pf + f_std**2))
            if d <= gate:
                pairs.append((d, tid, i, j))
    pairs.sort()
    used_t, used_p, out = set(), set(), []
    for _, _, i, j in pairs:
        if i in used_t or j in used_p:
            continue
        used_t.add(i)
        used_p.add(j)
        out.append((i, j))
    return out


def old_advance(state, state_since, event_start, on_since, fail_since, off_since, now_s,
                on, sustain, strict, declared, lock_min_s, release_min_s, quiet_min_s):
    on_since = (on_since if on_since is not None else now_s) if on else None
    fail_since = None if sustain else (fail_since if fail_since is not None else now_s)
    off_since = None if strict else (off_since if off_since is not None else now_s)
    s = state
    new = None
    if s == TrackState.QUIET:
        if declared:
            new, event_start = TrackState.ONSET, now_s
    elif s == TrackState.ONSET:
        if fail_since is not None and now_s - fail_since >= release_min_s:
            new = TrackState.DECAYING
        elif on_since is not None and now_s - state_since >= lock_min_s:
            new = TrackState.LOCKED
    elif s == TrackState.LOCKED:
        if fail_since is not None and now_s - fail_since >= release_min_s:
            new = TrackState.DECAYING
    elif s == TrackState.DECAYING:
        if declared:
            new = TrackState.LOCKED
        elif off_since is not None and now_s - off_since >= quiet_min_s:
            new, event_start = TrackState.QUIET, None
    if new is not None:
        state, state_since = new, now_s
    return state, state_since, event_start, on_since, fail_since, off_since


# -- strategies -------------------------------------------------------------------------------
@st.composite
def spectra(draw):
    """A power spectrum: exponential noise (or integer ties) with a few tones on top."""
    n = draw(st.integers(8, 160))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    power = rng.exponential(size=n)
    if draw(st.booleans()):
        power = np.round(power * 3)  # ties and flat tops
    for _ in range(draw(st.integers(0, 4))):
        k = int(rng.integers(1, n - 1))
        power[k] += float(draw(st.floats(1.0, 1e4)))
        power[k + 1] += float(draw(st.floats(0.0, 1e3)))
    lo = draw(st.integers(0, n // 2))
    hi = draw(st.integers(lo, n))
    return power, lo, hi


@FEW
@given(spectra(), st.integers(1, 8), st.floats(1.0, 30.0))
def test_peak_picker_is_the_old_find_peaks(spec, max_peaks, min_ratio) -> None:
    power, lo, hi = spec
    want = old_find_peaks(power, lo, hi, max_peaks, min_ratio)
    assert pick_peaks(power, lo, hi, max_peaks, min_ratio).tolist() == want
    assert find_peaks(power, lo, hi, max_peaks, min_ratio) == want


@FEW
@given(spectra(), st.floats(1e-3, 1.0))
def test_every_peak_interpolated_at_once_is_the_old_one_by_one(spec, df_hz) -> None:
    power, lo, hi = spec
    n = len(power)
    ks = list(range(1, n - 1))  # every bin with two neighbours, peaks or not
    mag = np.sqrt(power)
    want = [old_hann_interpolate(float(mag[k - 1]), float(mag[k]), float(mag[k + 1]))
            for k in ks]
    f, delta, amp = interpolate_peaks(power, np.array(ks), df_hz)
    np.testing.assert_allclose(delta, [d for d, _ in want], rtol=REL, atol=0)
    np.testing.assert_allclose(amp, [a for _, a in want], rtol=REL, atol=0)
    np.testing.assert_allclose(f, [(k + d) * df_hz for k, (d, _) in zip(ks, want)],
                               rtol=REL, atol=0)
    peaks = spectral_peaks(power, df_hz, max(lo, 1), min(hi, n - 1), 6, 1.0)
    assert peaks.bins.tolist() == old_find_peaks(power, max(lo, 1), min(hi, n - 1), 6, 1.0)


@FEW
@given(spectra(), st.lists(st.integers(-6, 170), max_size=6), st.sampled_from(
    [(1.0, 1.0), (0.011, 0.0111), (0.0111, 0.011), (0.05, 0.025)]))
def test_exclusions_are_the_old_inline_ones(spec, ks, dfs) -> None:
    power, lo, hi = spec
    n = len(power)
    ref_df, df = dfs
    assert peak_exclusions(ks) == [(k - 4, k + 5) for k in ks]
    assert old_noise_floor_power(power, lo, hi, [(k - 4, k + 5) for k in ks]) == \
        old_noise_floor_power(power, lo, hi, peak_exclusions(ks))
    np.testing.assert_array_equal(exclusion_mask(n, lo, hi, ks, ref_df, df),
                                  old_tracker_mask(n, lo, hi, ks, ref_df, df))
    np.testing.assert_array_equal(
        exclusion_mask(n, max(lo - 3, 2), hi, ks, ref_df, df, fallback=False),
        old_guard_mask(n, lo, hi, ks, ref_df, df))
    sel = power[exclusion_mask(n, lo, hi, ks)]
    if sel.size:  # (the floor of what is left: numpy's median either way)
        assert median(sel) == float(np.median(sel))


@st.composite
def tracks_and_peaks(draw):
    """Tracks (frequency, variance, id) and peaks (frequency, 1-sigma): some tracks at one
    frequency (ties of distance: the older id wins), peaks near the edge of a gate."""
    n_t, n_p = draw(st.integers(0, 6)), draw(st.integers(0, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    f = rng.uniform(0.05, 1.0, n_t)
    if n_t > 1 and draw(st.booleans()):
        f[1:] = f[rng.integers(0, n_t, n_t - 1)]  # shared frequencies
    var = rng.choice([0.0, 1e-6, 1e-4], n_t) * rng.uniform(0.5, 2.0, n_t)
    ids = rng.permutation(64)[:n_t] + 1  # (unique, in no particular order)
    std = rng.choice([0.0, 0.003, 0.02], n_p) * rng.uniform(0.5, 2.0, n_p)
    gate = draw(st.sampled_from([1e-4, 0.012, 0.05]))
    pf = rng.uniform(0.05, 1.0, n_p)
    for j in range(n_p):
        if n_t and rng.random() < 0.7:  # near a track, at 0.8-1.2 of the gate, or on it
            i = int(rng.integers(n_t))
            g = max(gate, 3.0 * math.sqrt(var[i] + std[j] ** 2))
            pf[j] = f[i] + rng.choice([-1, 1]) * g * rng.choice([0.0, 0.8, 0.97, 1.03, 1.2])
    return (list(zip(f.tolist(), var.tolist(), ids.tolist())),
            list(zip(pf.tolist(), std.tolist())), gate)


@settings(max_examples=80, deadline=None)
@given(tracks_and_peaks())
def test_association_is_the_old_pairing_loop(case) -> None:
    tracks, peaks, gate = case
    want = old_associate(tracks, peaks, gate)
    got = associate([t[0] for t in tracks], [t[1] for t in tracks], [t[2] for t in tracks],
                    [p[0] for p in peaks], [p[1] for p in peaks], gate)
    assert got == want


@FEW
@given(st.floats(-1e3, 1e3), st.floats(0.0, 1e3), st.floats(-1e3, 1e3), st.floats(0.0, 1e3),
       st.floats(0.0, 0.1), st.floats(0.0, 100.0))
def test_kalman_filter_is_the_old_arithmetic(x, var, z, z_var, q, dt) -> None:
    # the old amplitude filter (the frequency one had no guard: it raised on a zero total)
    k = var / (var + z_var) if var + z_var > 0 else 1.0
    want = (x + k * (z - x), var * (1.0 - k))
    got = kalman_update(x, var, z, z_var)
    np.testing.assert_allclose(got, want, rtol=REL, atol=0)
    assert predict_variance(var, q, dt) == var + q**2 * dt


_round = st.sampled_from([0.0, 15.0, 30.0, 45.0, 60.0])  # (durations met exactly)
_opt_time = st.one_of(st.none(), _round, st.floats(0.0, 200.0))


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(list(TrackState)), st.one_of(_round, st.floats(0.0, 200.0)), _opt_time,
       _opt_time, _opt_time, _opt_time, st.one_of(_round, st.floats(0.0, 300.0)), st.booleans(), st.booleans(),
       st.booleans(), st.booleans(), st.sampled_from([0.0, 15.0, 30.0]),
       st.sampled_from([0.0, 15.0]), st.sampled_from([0.0, 30.0]))
def test_state_machine_is_the_old_advance(state, since, event, on_s, fail_s, off_s, dt, on,
                                          sustain, strict, declared, lock, release, quiet
                                          ) -> None:
    now = since + dt
    want = old_advance(state, since, event, on_s, fail_s, off_s, now, on, sustain, strict,
                       declared, lock, release, quiet)
    timers = run_timers(Timers(on_s, fail_s, off_s), now, on, sustain, strict)
    new = next_state(state, since, now, declared, timers, lock, release, quiet)
    # the tracker's application of the transition (VivTracker._advance)
    ev, st_since = event, since
    if new != state:
        if state == TrackState.QUIET:
            ev = now
        elif new == TrackState.QUIET:
            ev = None
        st_since = now
    assert (new, st_since, ev, *timers) == want


# -- the medians: one partition at n // 2 instead of numpy's three indices (the old code was
# numpy's own median, the oracle here) -----------------------------------------------------
def old_clip_spikes(x, k=10.0):
    med = float(np.median(x))
    sigma = float(np.median(np.abs(x - med))) * 1.4826
    if not sigma > 0:
        return x, 0
    lo, hi = med - k * sigma, med + k * sigma
    n = int(np.count_nonzero((x < lo) | (x > hi)))
    return (np.clip(x, lo, hi) if n else x), n


@st.composite
def windows(draw):
    """Rows of one length (a window's 1800 samples and shorter, odd and even), with ties,
    signed zeros, spikes, NaN and infinities."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.sampled_from([1, 2, 3, 8, 9, 1799, 1800]))
    rows = rng.normal(size=(draw(st.integers(1, 5)), n))
    kind = draw(st.sampled_from(["plain", "ties", "zeros", "nan", "inf", "spikes"]))
    if kind == "ties":
        rows = np.round(rows * 2) / 2
    elif kind == "zeros":
        rows = np.where(rows > 0, 0.0, -0.0)
    elif kind in ("nan", "inf", "spikes"):
        hit = rng.random(rows.shape) < 0.02
        rows[hit] = {"nan": np.nan, "inf": np.inf, "spikes": 1e3}[kind] * np.sign(
            rng.normal(size=int(hit.sum())))
    return rows


@FEW
@given(windows())
def test_medians_are_numpys_bit_for_bit(rows) -> None:
    with np.errstate(invalid="ignore"):
        want = np.median(rows, axis=1)
    got = median_rows(rows)
    assert got.tobytes() == want.tobytes()
    for r, x in enumerate(rows):
        assert np.float64(median(x)).tobytes() == want[r].tobytes()


@FEW
@given(windows())
def test_spike_clipping_is_the_old_one_row_by_row(rows) -> None:
    xs = [r for r in rows if np.isfinite(r).all()]
    for (got, n_got), x in zip(clip_spikes_many(xs), xs):
        want, n_want = old_clip_spikes(x)
        assert n_got == n_want and got.tobytes() == want.tobytes()
        got1, n1 = clip_spikes(x)
        assert n1 == n_want and got1.tobytes() == want.tobytes()


def test_medians_of_many_windows_are_numpys() -> None:
    """The lower middle of an even count is the largest value before the upper middle: numpy's
    partition leaves it next to it in most rows but not all (a few in a thousand windows of
    1800), so many rows are needed to see the difference."""
    rows = np.random.default_rng(5).normal(size=(1000, 1800))
    want = np.median(rows, axis=1)
    assert median_rows(rows).tobytes() == want.tobytes()
    assert np.array([median(x) for x in rows]).tobytes() == want.tobytes()


# -- the decision's allowed band: every vehicle in one (vehicles, speeds) comparison -------------
def old_longest_run(mask):
    best = None
    start = None
    for i, ok in enumerate(list(mask) + [False]):
        if ok and start is None:
            start = i
        elif not ok and start is not None:
            if best is None or (i - 1 - start) > (best[1] - best[0]):
                best = (start, i - 1)
            start = None
    return best


def old_band(per_vehicle, speeds, cfg, rows_wanted=True):
    from vivride_ros.advisory import Level, VehicleComfortRow, VehicleLimit

    allowed_all = np.ones(speeds.size, dtype=bool)
    limits, rows = [], []
    for vehicle, (ovtv, msi) in per_vehicle.items():
        if not (np.all(np.isfinite(ovtv)) and np.all(np.isfinite(msi))):
            raise ValueError(f"comfort model returned a non-finite value for {vehicle}")
        ok = (ovtv <= cfg.ovtv_limit) & (msi <= cfg.msi_limit_percent)
        allowed_all &= ok
        run = old_longest_run(ok)
        if run is None:
            limits.append(VehicleLimit(vehicle, False, math.nan, math.nan))
        else:
            limits.append(VehicleLimit(vehicle, True, float(speeds[run[0]]), float(speeds[run[1]])))
        if rows_wanted:
            rows.extend(VehicleComfortRow(vehicle, s, o, m)
                        for s, o, m in zip(speeds.tolist(), ovtv.tolist(), msi.tolist()))
    run = old_longest_run(allowed_all)
    level = (Level.CLOSURE if run is None else
             Level.NORMAL if run == (0, speeds.size - 1) else Level.SPEED_LIMIT)
    return level, run, tuple(limits), tuple(rows)


@st.composite
def comfort_arrays(draw):
    """Every vehicle's OVTV and MSI over the candidate speeds, values on both sides of the limits
    and exactly at them (a limit met is allowed), runs of equal length (the lower one wins),
    now and then a NaN or infinity (an error naming the first such vehicle)."""
    from vivride_ros.advisory import AdvisoryConfig

    cfg = AdvisoryConfig()
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    speeds = cfg.speeds_kmh()
    n_v = draw(st.integers(1, 5))
    grid_o = np.array([0.0, 0.2, cfg.ovtv_limit, 0.4])
    grid_m = np.array([0.0, 1.0, cfg.msi_limit_percent, 3.0])
    per = {}
    for v in range(n_v):
        o = rng.choice(grid_o, speeds.size) if draw(st.booleans()) else rng.uniform(0, 0.5, speeds.size)
        m = rng.choice(grid_m, speeds.size) if draw(st.booleans()) else rng.uniform(0, 4, speeds.size)
        if draw(st.integers(0, 9)) == 0:
            o[rng.integers(speeds.size)] = draw(st.sampled_from([np.nan, np.inf]))
        per[f"v{v}"] = (o, m)
    return per, speeds, cfg


@settings(max_examples=60, deadline=None)
@given(comfort_arrays(), st.booleans())
def test_allowed_band_is_the_old_one_vehicle_at_a_time(case, rows_wanted) -> None:
    from vivride_ros.advisory import _band

    per, speeds, cfg = case
    try:
        want = old_band(per, speeds, cfg, rows_wanted)
    except ValueError as exc:
        with pytest.raises(ValueError, match=re.escape(str(exc))):
            _band(per, speeds, cfg, rows_wanted)
        return
    got = _band(per, speeds, cfg, rows_wanted)
    assert (got.level, got.run, got.limits, got.rows) == want
