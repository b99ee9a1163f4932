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
