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
