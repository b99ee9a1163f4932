"""The ring buffer takes a block's indices as strictly increasing (no repeated index within one
call, so no de-duplication pass); the general path (per-sample stamps) de-duplicates. Oracle:
the same blocks given as per-sample stamps, which take the general path, must leave the same
ring and counters, also across duplicated, overlapping, late, NaN-holding and jittered blocks."""

from __future__ import annotations

import numpy as np

from vivride_ros.estimation.buffer import SensorBuffer


def _state(b: SensorBuffer) -> tuple:
    x, t_first, fill, ok = b.window_with_mask()
    return (x.tobytes(), t_first, fill, ok.tobytes(), b.sums.tobytes(), b.counts.tobytes(),
            b.covered.tobytes(), b.newest_raw, vars(b.counters))


def test_blocks_fill_the_ring_as_their_samples_stamped_one_by_one() -> None:
    rng = np.random.default_rng(3)
    fs = 100.0
    blocks = SensorBuffer("s", fs, 20.0, 5.0, 2.0, 0.002)
    stamped = SensorBuffer("s", fs, 20.0, 5.0, 2.0, 0.002)
    t0 = 1_700_000_000.0
    k = 0
    for i in range(400):
        n = int(rng.integers(1, 40))
        kind = rng.random()
        start = k - int(rng.integers(1, 30)) if kind < 0.1 else k  # overlapping / duplicate
        if kind > 0.97:
            start = k + int(rng.integers(300, 600))  # a gap
        v = rng.normal(0, 0.01, n)
        if kind > 0.9:
            v[int(rng.integers(n))] = np.nan
        t_start = t0 + start / fs
        blocks.add(t_start, fs, v)
        stamped.add(t_start, fs, v, t_s=t_start + np.arange(n) / fs)
        k = max(k, start + n)
        assert _state(blocks) == _state(stamped), i


def test_window_is_the_block_means_of_the_newest_samples_wherever_the_ring_stands() -> None:
    """A window is the means of the newest complete slots of ``factor`` samples (an independent
    reshape-mean of what was fed), read straight from the ring when every slot holds data,
    whether or not the window wraps around the ring's end; a hole gives the interpolated
    general read, whose slots with data are still the same means."""
    fs = 100.0
    buf = SensorBuffer("s", fs, 20.0, 5.0, 2.0, 0.002)
    m, n_win = buf.factor, buf.n_window
    rng = np.random.default_rng(9)
    fed = rng.standard_normal(40 * 1000)
    for k in range(40):  # 400 s in 10 s blocks: the window's place in the ring moves around
        buf.add(1000.0 + 10.0 * k, fs, fed[k * 1000:(k + 1) * 1000])
        x, t_first, fill, ok = buf.window_with_mask()
        n_fed = (k + 1) * 1000
        if n_fed // m < n_win:
            continue
        slots = fed[:n_fed // m * m].reshape(-1, m).mean(axis=1)[-n_win:]
        assert fill == 1.0 and ok.all() and len(x) == n_win
        np.testing.assert_allclose(x, slots, rtol=0, atol=1e-12)
        assert abs(t_first - (1000.0 + ((n_fed // m - n_win) * m + 0.5 * (m - 1)) / fs)) < 1e-9
    buf.add(1000.0 + 400.5, fs, fed[:500])  # 0.5 s after the end: a hole of 50 samples
    x, _, fill, ok = buf.window_with_mask()
    assert fill < 1.0 and not ok.all() and np.isfinite(x).all()


class _GeneralOnly(SensorBuffer):
    """Every insert through the general path (no shortcut for in-order samples)."""

    def _insert(self, idx, values, increasing=False):  # noqa: ANN001, ANN202
        self._insert_any(idx, values, increasing)


def test_in_order_samples_leave_the_ring_the_general_path_leaves() -> None:
    """The shortcut for samples that continue the ring (strictly increasing, after the newest,
    within one ring span) against the general path, on calls of every other kind too:
    unsorted, repeated, overlapping, late, NaN, a gap, a jump back, one longer than the ring."""
    rng = np.random.default_rng(11)
    fs = 100.0
    fast = SensorBuffer("s", fs, 20.0, 5.0, 2.0, 0.002)
    general = _GeneralOnly("s", fs, 20.0, 5.0, 2.0, 0.002)
    t0, k = 1_700_000_000.0, 0
    for i in range(600):
        n = int(rng.integers(1, 120))
        kind = rng.random()
        start = k
        if kind < 0.08:
            start = k - int(rng.integers(1, 60))  # overlapping the newest
        elif kind < 0.1:
            start = k - int(rng.integers(3000, 6000))  # late beyond the ring
        elif kind > 0.99:
            start = k - 10**6  # a jump back (window reset)
        elif kind > 0.97:
            start = k + int(rng.integers(300, 600))  # a gap
        if i % 150 == 75:
            n = 4000  # longer than the ring (2700 samples)
        rel = np.arange(n, dtype=float)
        if 0.5 < kind < 0.55:
            rel = rng.permutation(rel)  # unsorted
        if 0.55 < kind < 0.6 and n > 2:
            rel[1] = rel[0]  # a repeated stamp
        t = t0 + (start + rel + rng.normal(0, 0.05, n)) / fs  # jittered stamps
        v = rng.normal(0, 0.01, n)
        if 0.6 < kind < 0.63:
            v[int(rng.integers(n))] = np.nan
        for b in (fast, general):
            b.add(float(t.min()), fs, v, t_s=t)
        assert _state(fast) == _state(general), i
        k = max(k, start + n)
    c = vars(general.counters)
    assert min(c["duplicates"], c["out_of_order"], c["late_dropped"], c["nan_dropped"]) > 0
    assert general.resets > 0


def test_unsorted_stamps_cover_their_own_indices_only() -> None:
    buf = SensorBuffer("s", 100.0, 20.0, 5.0, 2.0, 0.002)
    t = 1_700_000_000.0 + np.array([3.0, 0.0, 5.0]) / 100.0  # the first and last span 3 samples
    buf.add(float(t.min()), 100.0, np.ones(3), t_s=t)
    assert np.flatnonzero(buf.covered).tolist() == [0, 3, 5]
    assert buf.counters.samples == 3 and buf.newest_raw == 5
