"""Every shipped scenario (and the extra ones of issues 9 and 21) replayed by a reference
revision and by this tree: the same advisory sequence and every output within 1e-9 relative
(issue 24's rule, :func:`bench_worker.compare`; 0 printed: bit-identical), each replay in a
fresh process (:func:`bench_worker.run`), its CPU time printed beside (one run each: not a
speed measurement).

    nice .venv/bin/python bench/bench_scenario_equivalence.py [--reference REV] [--shipped-only]
                                                              [--phase-abs-tol 1e-10]

``--phase-abs-tol``: bench_worker's one declared exception (a sensor's phase against its shape's
reference sensor within that many rad absolute; counted and printed).
"""

from __future__ import annotations

import argparse
import pickle
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reference", default="58fa036", help="git revision to compare with")
    ap.add_argument("--shipped-only", action="store_true", help="the five shipped scenarios only")
    ap.add_argument("--phase-abs-tol", type=float, default=0.0,
                    help="a sensor's phase passes within this absolute difference, rad (as "
                         "bench_worker.py's; default 0)")
    args = ap.parse_args()
    from vivride_ros.blas import single_thread_blas

    single_thread_blas()
    import bench_worker as bw
    from vivride_ros.ros.env import ensure_ros_environment
    from vivride_ros.scenarios.library import make_scenario, scenario_names
    from vivride_ros.scenarios.writer import write_scenario, write_sensors_file

    ensure_ros_environment()
    bad = 0
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        ref = bw.reference_tree(args.reference, tmp)
        for name in scenario_names(extra=not args.shipped_only):
            sc = make_scenario(name)
            bag, sensors = tmp / f"{name}.mcap", tmp / f"{name}.sensors.yaml"
            write_scenario(sc, bag)
            write_sensors_file(sc, sensors)
            a = bw.run(ref, bag, sensors, False, tmp / f"{name}.ref.pkl")
            b = bw.run(ROOT, bag, sensors, False, tmp / f"{name}.new.pkl")
            cmp = bw.compare(pickle.loads(Path(a["dump"]).read_bytes()),
                             pickle.loads(Path(b["dump"]).read_bytes()), bw.REL_TOL,
                             phase_abs_tol=args.phase_abs_tol)
            same = a["advisories"] == b["advisories"]
            bad += not (same and cmp.ok())
            print(f"{name:22s} {b['data_s']:6.0f} s: advisories "
                  f"{'same' if same else 'DIFFER'} ({len(a['advisories'])} changes), outputs "
                  + ("bit-identical" if cmp.ok() and cmp.max_rel == 0 else
                     f"within {bw.REL_TOL:g}" if cmp.ok() else "DIFFER")
                  + f" ({cmp.numbers} numbers, largest relative difference {cmp.max_rel:.3g}"
                  + (f"; {cmp.phase_excused} phases within {args.phase_abs_tol:g} rad "
                     f"(largest {cmp.phase_max_abs:.3g}), the other numbers' largest relative "
                     f"difference {cmp.max_rel_other:.3g}" if args.phase_abs_tol else "") + "); "
                  f"CPU {a['cpu_s']:.2f} s / {b['cpu_s']:.2f} s", flush=True)
            for line in (cmp.beyond + cmp.other)[:4]:
                print(f"    differs: {line}")
    print("every scenario equivalent" if not bad else f"{bad} scenarios DIFFER")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
