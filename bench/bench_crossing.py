"""Benchmark: one crossing of a 2 km bridge at 40 km/h for all four vehicles (issue 4).

Measures side by side, in one run: the Newmark-beta path, the fast FFT path (both: inputs,
solver, ISO weighting and metrics), and the deterministic expected-comfort evaluation; prints
times and ratios, plus peak memory. Run: ``.venv/bin/python bench/bench_crossing.py``.

Baseline: Newmark-beta, average acceleration, at the solvers' default step (5 ms, > 20 steps
per period of the fastest wheel hop, ~10 Hz), weighted with the exact analog ISO weighting.

Caches: the per-vehicle modal model is built once, outside the timing (the Newmark path
assembles its matrices on every call; that costs < 0.1 ms). Everything that depends on the
crossing -- weightings on the FFT grid, the deterministic VIV evaluator and the road grid --
is timed *cold* (caches cleared before every repetition) for the ratios; the *warm* figures
(per-(vehicle, speed) precomputation reused, as in a table build or a Monte-Carlo run) are
printed beside them.
"""

from __future__ import annotations

import dataclasses
import resource
import time

from vivride_ros.comfort.bridge import load_bridge, sinusoidal_mode
from vivride_ros.comfort.conventions import PAPER, axis_mean_squares_from_timeseries, combine
from vivride_ros.comfort.deterministic import clear_caches, expected_comfort
from vivride_ros.comfort.excitation import road_input, viv_input
from vivride_ros.comfort.solvers import DEFAULT_DT_S, fast_axis_mean_squares, fft_response, newmark_response
from vivride_ros.comfort.vehicles import load_vehicles

SPEED_KMH = 40.0
F_HZ, A_M = 0.328, 0.1


def _best(fn, repeat, cold=False):
    best = float("inf")
    out = None
    for _ in range(repeat):
        if cold:
            clear_caches()
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    bridge = dataclasses.replace(load_bridge(), length_m=2000.0)
    mode = sinusoidal_mode("V8", F_HZ, 8, bridge.length_m)
    vehicles = load_vehicles()
    dt = DEFAULT_DT_S
    tot = dict.fromkeys(("newmark", "fast", "fast_warm", "newmark_solver", "fast_solver", "det", "det_warm"), 0.0)
    print(f"{bridge.length_m:g} m bridge, {SPEED_KMH:g} km/h, class A + VIV {F_HZ} Hz x {A_M} m, dt {dt} s")
    for name, v in vehicles.items():
        inp = road_input(v, bridge, SPEED_KMH, "A", dt, seed=1) + viv_input(v, bridge, mode, SPEED_KMH, F_HZ, A_M, dt)

        def path(fast):
            def run():
                i = road_input(v, bridge, SPEED_KMH, "A", dt, seed=1) + viv_input(
                    v, bridge, mode, SPEED_KMH, F_HZ, A_M, dt)
                if fast:  # frequency-domain response and weighting
                    return combine(fast_axis_mean_squares(v, i, PAPER), PAPER)
                acc = newmark_response(v, i)  # time stepping, then the ISO weighting of the histories
                return combine(axis_mean_squares_from_timeseries(acc, 1 / dt, i.window, PAPER), PAPER)
            return run

        def det():
            return expected_comfort(v, bridge, SPEED_KMH, "A", mode, F_HZ, A_M, PAPER)

        fft_response(v, inp)  # builds the vehicle's modal model outside the timing
        t_nm_s, _ = _best(lambda: newmark_response(v, inp), 1)
        t_ff_s, _ = _best(lambda: fft_response(v, inp), 5)
        t_nm, r_nm = _best(path(False), 1)
        t_ff, r_ff = _best(path(True), 3, cold=True)
        path(True)()
        t_ffw, _ = _best(path(True), 3)
        t_det, e = _best(det, 5, cold=True)
        det()
        t_detw, _ = _best(det, 5)
        for k, t in (("newmark", t_nm), ("fast", t_ff), ("fast_warm", t_ffw), ("newmark_solver", t_nm_s),
                     ("fast_solver", t_ff_s), ("det", t_det), ("det_warm", t_detw)):
            tot[k] += t
        print(f"{name:6s} samples {inp.t_s.size}: newmark {t_nm * 1e3:6.1f} ms (solver {t_nm_s * 1e3:6.1f}), "
              f"fast {t_ff * 1e3:5.1f} ms (warm {t_ffw * 1e3:4.1f}; solver {t_ff_s * 1e3:4.1f}), "
              f"deterministic {t_det * 1e3:4.2f} ms (warm {t_detw * 1e3:4.2f}) | "
              f"OVTV newmark {r_nm[0]:.4f} fast {r_ff[0]:.4f} expected {e.ovtv:.4f}; "
              f"MSI {r_nm[2]:.3f} {r_ff[2]:.3f} {e.msi_percent:.3f}")
    print(f"all four vehicles: newmark {tot['newmark']:.3f} s, fast {tot['fast']:.4f} s "
          f"(warm {tot['fast_warm']:.4f}), deterministic {tot['det']:.4f} s (warm {tot['det_warm']:.4f})")
    print(f"ratio newmark / fast (end to end, incl. inputs and weighting)  {tot['newmark'] / tot['fast']:6.1f}x"
          f"   (warm {tot['newmark'] / tot['fast_warm']:.1f}x)   target >= 20x")
    print(f"ratio newmark / fast (solver only)                             {tot['newmark_solver'] / tot['fast_solver']:6.1f}x")
    print(f"ratio newmark / deterministic                                  {tot['newmark'] / tot['det']:6.0f}x"
          f"   (warm {tot['newmark'] / tot['det_warm']:.0f}x)   target >= 200x")
    print(f"deterministic, one vehicle/speed/VIV case: {1e3 * tot['det'] / len(vehicles):.2f} ms mean, cold "
          f"(target < 10 ms)")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB (target < 500 MB)")


if __name__ == "__main__":
    main()
