"""Benchmark: weighting 8 axes x 1 h at 100 Hz (issue 3 target: < 0.2 s on one core).

Prints the time of :func:`vivride_ros.comfort.weight` for the paper's eight OVTV axes (each with
its ISO weighting) and, measured in the same run on the same data, two plain
``scipy.signal.sosfilt`` baselines:

* ``conventional``: the textbook realisation of each weighting, the four analog blocks mapped
  by the bilinear transform (4 biquads, ``scipy.signal.bilinear_zpk``) -- cheaper but not
  within 1 % up to fs/4;
* ``same sos``: ``sosfilt`` called directly on this module's designed sections (the floor for
  the chosen design; the difference is the wrapper's validation and cache look-up).

Run: ``.venv/bin/python bench/bench_weighting.py``.  Machines are noisy: the best of several
repeats is reported and only the ratios are meant to be compared.
"""

from __future__ import annotations

import time

import numpy as np
from scipy import signal as sps

from vivride_ros.comfort import AXES, axis_weighting, design_weighting, weight
from vivride_ros.comfort.weighting import _analog_sections

FS_HZ = 100.0
DURATION_S = 3600.0
PAPER_AXES = (
    "seat_y", "seat_z", "seat_rx", "seat_ry", "backrest_y", "backrest_z", "floor_y", "floor_z",
)  # fmt: skip
REPEATS = 5


def _conventional_sos(name: str, fs_hz: float) -> np.ndarray:
    """Bilinear transform (no prewarping) of each analog block: the usual 4-biquad design."""
    sections = []
    for num, den in _analog_sections(name):
        z, p, k = sps.tf2zpk(num, den)
        zd, pd, kd = sps.bilinear_zpk(z, p, k, fs_hz)
        sections.append(sps.zpk2sos(zd, pd, kd))
    return np.vstack(sections)


def _best_of(fn, repeats: int = REPEATS) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    assert all(a in AXES for a in PAPER_AXES)
    rng = np.random.default_rng(0)
    n = int(FS_HZ * DURATION_S)
    data = {a: rng.standard_normal(n) for a in PAPER_AXES}
    names = {a: axis_weighting(a) for a in PAPER_AXES}

    t0 = time.perf_counter()
    for name in set(names.values()):
        design_weighting(name, FS_HZ)
    t_design = time.perf_counter() - t0

    ours_sos = {a: np.array(design_weighting(names[a], FS_HZ).sos) for a in PAPER_AXES}
    conv_sos = {a: _conventional_sos(names[a], FS_HZ) for a in PAPER_AXES}

    def run_ours() -> None:
        for a in PAPER_AXES:
            weight(data[a], FS_HZ, names[a])

    def run_same_sos() -> None:
        for a in PAPER_AXES:
            sps.sosfilt(ours_sos[a], data[a])

    def run_conventional() -> None:
        for a in PAPER_AXES:
            sps.sosfilt(conv_sos[a], data[a])

    t_ours = _best_of(run_ours)
    t_same = _best_of(run_same_sos)
    t_conv = _best_of(run_conventional)
    n_ours = sum(len(s) for s in ours_sos.values())
    n_conv = sum(len(s) for s in conv_sos.values())
    print(f"8 axes x {DURATION_S / 3600:g} h at {FS_HZ:g} Hz ({n} samples per axis)")
    print(f"  design of {len(set(names.values()))} weightings (first call, then cached): "
          f"{t_design:.3f} s")
    print(f"  vivride weight():            {t_ours:.3f} s  ({n_ours} biquads in total)"
          f"  target < 0.2 s: {'OK' if t_ours < 0.2 else 'MISSED'}")
    print(f"  sosfilt, same sections:      {t_same:.3f} s  ratio ours/this = {t_ours / t_same:.2f}")
    print(f"  sosfilt, bilinear 4 biquads: {t_conv:.3f} s  ({n_conv} biquads)"
          f"  ratio ours/this = {t_ours / t_conv:.2f}")


if __name__ == "__main__":
    main()
