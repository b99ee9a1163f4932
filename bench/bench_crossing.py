"""Benchmark: one crossing of a 2 km bridge at 40 km/h for all four vehicles (issue 4).

Measures side by side, in one run: the Newmark-beta path, the fast FFT path (both: inputs,
solver, ISO weighting and metrics), and the deterministic expected-comfort evaluation; prints
times and ratios, plus peak memory. Run: ``.venv/bin/python bench/bench_crossing.py``.

Baseline: Newmark-beta, average acceleration, at the solvers' default step (5 ms, > 20 steps
per period of the fastest wheel hop, ~10 Hz), weighted with the exact analog ISO weighting.

Caches: the per-vehicle modal model is built once, outside the timing (the Newmark path
assembles its matrices on every call; that costs < 0.1 ms). The deterministic path also keeps
per-vehicle, speed-independent partial fractions of its transfers (~0.05 ms to build): its first
timed call builds them, so, like the modal model, they are not in the best of five. The fast
and deterministic paths cache what depends on the crossing's grid or speed (transfers and
weightings on the FFT grid, the deterministic VIV evaluator and road transfers). They are
timed twice:

* *cold* (the ratios' first figure): every repetition is a crossing the process has not seen,
  so every per-grid / per-speed cache misses -- the fast path runs with a step 1e-9 relative
  longer per repetition (a new FFT grid, the same number of samples and the same physics), the
  deterministic evaluation 3 % slower per repetition (a new speed, a new VIV grid and a longer
  exposure, so never less work). Clearing the caches instead would also make the allocator hand
  the freed memory back to the OS and time the page faults of re-touching it (on this VM up to
  ~25 ms per 10 MB of fresh memory), which a running process does not pay.
* *warm*: the same crossing again (per-(vehicle, speed) precomputation reused, as in a table
  build, a parameter sweep or a Monte-Carlo run over seeds).
"""

from __future__ import annotations

import dataclasses
import resource
import time

from vivride_ros.blas import single_thread_blas

single_thread_blas()  # one BLAS thread, as the `vivride` command line; before numpy loads
from vivride_ros.comfort.bridge import load_bridge, sinusoidal_mode  # noqa: E402
from vivride_ros.comfort.conventions import PAPER, axis_mean_squares_from_timeseries, combine  # noqa: E402
from vivride_ros.comfort.deterministic import expected_comfort  # noqa: E402
from vivride_ros.comfort.excitation import road_input, viv_input  # noqa: E402
from vivride_ros.comfort.solvers import DEFAULT_DT_S, fast_axis_mean_squares, fft_response, newmark_response  # noqa: E402
from vivride_ros.comfort.vehicles import load_vehicles  # noqa: E402

SPEED_KMH = 40.0
F_HZ, A_M = 0.328, 0.1


def _best(fn, repeat, fresh=False):
    """Best time of ``repeat`` calls; ``fresh``: call ``fn(k)`` with the repetition number."""
    best = float("inf")
    out = None
    for k in range(repeat):
        t0 = time.perf_counter()
        out = fn(k) if fresh else fn()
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

        def path(fast, step=dt):
            def run():
                i = road_input(v, bridge, SPEED_KMH, "A", step, seed=1) + viv_input(
                    v, bridge, mode, SPEED_KMH, F_HZ, A_M, step)
                if fast:  # frequency-domain response and weighting
                    return combine(fast_axis_mean_squares(v, i, PAPER), PAPER)
                acc = newmark_response(v, i)  # time stepping, then the ISO weighting of the histories
                return combine(axis_mean_squares_from_timeseries(acc, 1 / step, i.window, PAPER), PAPER)
            return run

        def det(speed_kmh=SPEED_KMH):
            return expected_comfort(v, bridge, speed_kmh, "A", mode, F_HZ, A_M, PAPER)

        fft_response(v, inp)  # builds the vehicle's modal model outside the timing
        inp.rdot_m_s  # r' (computed on first use) is an input, not part of the solver-only timing
        t_nm_s, _ = _best(lambda: newmark_response(v, inp), 1)
        t_ff_s, _ = _best(lambda: fft_response(v, inp), 5)
        t_nm, r_nm = _best(path(False), 1)
        t_ff, _ = _best(lambda k: path(True, dt * (1 + 1e-9 * (k + 1)))(), 3, fresh=True)
        t_ffw, r_ff = _best(path(True), 3)
        t_det, _ = _best(lambda k: det(SPEED_KMH / (1 + 0.03 * (k + 1))), 5, fresh=True)
        t_detw, e = _best(det, 5)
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
    print(f"deterministic, one vehicle/speed/VIV case: {1e3 * tot['det'] / len(vehicles):.2f} ms mean cold, "
          f"{1e3 * tot['det_warm'] / len(vehicles):.2f} ms warm (target < 10 ms)")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB (target < 500 MB)")


if __name__ == "__main__":
    main()
