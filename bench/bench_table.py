"""Benchmark: build, load and query the comfort table (issue 4).

Prints the build time of the default table on one core, the file size, the load time, a single
query (table.query and crossing_comfort(method="table")), the vectorised query for 4 vehicles x
9 speeds, and, side by side, one deterministic evaluation it replaces; plus peak memory.
Run: ``.venv/bin/python bench/bench_table.py``.
"""

from __future__ import annotations

import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from vivride_ros.comfort.bridge import load_bridge
from vivride_ros.comfort.conventions import PAPER
from vivride_ros.comfort.crossing import crossing_comfort, crossing_comfort_many
from vivride_ros.comfort.deterministic import expected_comfort
from vivride_ros.comfort.table import build_table, load_table, save_table
from vivride_ros.comfort.vehicles import get_vehicle


def main() -> None:
    t0 = time.perf_counter()
    arrays, meta = build_table()
    t_build = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:
        p = save_table(Path(d) / "t.npz", arrays, meta)
        size = p.stat().st_size
        t0 = time.perf_counter()
        table = load_table(p)
        t_load = time.perf_counter() - t0
    n = 20000
    speeds = np.random.default_rng(0).uniform(40, 80, n)
    t0 = time.perf_counter()
    for s in speeds:
        table.query("sedan", s, "A", 0.35, 0.1)
    t_q = (time.perf_counter() - t0) / n
    crossing_comfort("sedan", 60.0, "A", 0.35, 0.1, table=table)
    t0 = time.perf_counter()
    for s in speeds[:5000]:
        crossing_comfort("sedan", s, "A", 0.35, 0.1, table=table)
    t_cc = (time.perf_counter() - t0) / 5000
    grid = np.arange(40.0, 80.0 + 1e-9, 5.0)
    names = ["sedan", "truck", "van", "bus"]
    t0 = time.perf_counter()
    for _ in range(2000):
        crossing_comfort_many(names, grid, "A", 0.35, 0.1, table=table)
    t_many = (time.perf_counter() - t0) / 2000
    b = load_bridge()
    v = get_vehicle("sedan")
    expected_comfort(v, b, 60.0, "A", b.nearest_mode(0.35), 0.35, 0.1, PAPER)
    t0 = time.perf_counter()
    for _ in range(10):
        expected_comfort(v, b, 60.0, "A", b.nearest_mode(0.35), 0.35, 0.1, PAPER)
    t_det = (time.perf_counter() - t0) / 10
    print(f"build default table: {t_build:.1f} s ({len(meta['vehicles'])} vehicles x "
          f"{arrays['speeds_kmh'].size} speeds x {arrays['freqs_hz'].size} frequencies), {size / 1024:.0f} KiB")
    print(f"load: {t_load * 1e3:.1f} ms")
    print(f"table.query: {t_q * 1e6:.2f} us; crossing_comfort(method='table'): {t_cc * 1e6:.2f} us")
    print(f"vectorised 4 vehicles x {grid.size} speeds: {t_many * 1e6:.1f} us "
          f"({t_many / (4 * grid.size) * 1e6:.2f} us per cell)")
    print(f"deterministic evaluation: {t_det * 1e3:.1f} ms  -> ratio deterministic / table query "
          f"{t_det / t_q:.0f}x")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
