"""Benchmark: one crossing of a 2 km bridge at 40 km/h for all four vehicles (issue 4).

Measures side by side, in one run: the Newmark-beta path, the fast FFT path (both: inputs,
solver, ISO weighting and metrics), and the deterministic expected-comfort evaluation; prints
times and ratios, plus peak memory. Run: ``.venv/bin/python bench/bench_crossing.py``.
"""

from __future__ import annotations

import dataclasses
import resource
import time

from vivride_ros.comfort.bridge import load_bridge, sinusoidal_mode
from vivride_ros.comfort.conventions import PAPER, axis_mean_squares_from_timeseries, combine
from vivride_ros.comfort.deterministic import expected_comfort
from vivride_ros.comfort.excitation import road_input, viv_input
from vivride_ros.comfort.solvers import DEFAULT_DT_S, fast_axis_mean_squares, fft_response, newmark_response
from vivride_ros.comfort.vehicles import load_vehicles

SPEED_KMH = 40.0
F_HZ, A_M = 0.328, 0.1


def _best(fn, repeat):
    best = float("inf")
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    bridge = dataclasses.replace(load_bridge(), length_m=2000.0)
    mode = sinusoidal_mode("V8", F_HZ, 8, bridge.length_m)
    vehicles = load_vehicles()
    dt = DEFAULT_DT_S
    tot = {"newmark": 0.0, "fast": 0.0, "newmark_solver": 0.0, "fast_solver": 0.0, "det": 0.0}
    print(f"2000 m bridge, {SPEED_KMH:g} km/h, class A + VIV {F_HZ} Hz x {A_M} m, dt {dt} s")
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

        fft_response(v, inp)  # warm caches (modal model) outside the timing
        t_nm_s, _ = _best(lambda: newmark_response(v, inp), 1)
        t_ff_s, _ = _best(lambda: fft_response(v, inp), 5)
        t_nm, r_nm = _best(path(False), 1)
        path(True)()  # warm the weighting cache of this grid
        t_ff, r_ff = _best(path(True), 3)
        expected_comfort(v, bridge, SPEED_KMH, "A", mode, F_HZ, A_M, PAPER)  # warm weighting caches
        t_det, e = _best(lambda: expected_comfort(v, bridge, SPEED_KMH, "A", mode, F_HZ, A_M, PAPER), 5)
        tot["newmark"] += t_nm
        tot["fast"] += t_ff
        tot["newmark_solver"] += t_nm_s
        tot["fast_solver"] += t_ff_s
        tot["det"] += t_det
        print(f"{name:6s} samples {inp.t_s.size}: newmark {t_nm * 1e3:7.1f} ms (solver {t_nm_s * 1e3:6.1f}), "
              f"fast {t_ff * 1e3:6.1f} ms (solver {t_ff_s * 1e3:5.1f}), deterministic {t_det * 1e3:5.1f} ms | "
              f"OVTV newmark {r_nm[0]:.4f} fast {r_ff[0]:.4f} expected {e.ovtv:.4f}; "
              f"MSI {r_nm[2]:.3f} {r_ff[2]:.3f} {e.msi_percent:.3f}")
    print(f"all four vehicles: newmark {tot['newmark']:.3f} s, fast {tot['fast']:.3f} s, "
          f"deterministic {tot['det']:.4f} s")
    print(f"ratio newmark / fast (end to end, incl. common weighting)  {tot['newmark'] / tot['fast']:.1f}x")
    print(f"ratio newmark / fast (solver only)                         {tot['newmark_solver'] / tot['fast_solver']:.1f}x")
    print(f"ratio newmark / deterministic                              {tot['newmark'] / tot['det']:.0f}x")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
