"""Close modes (issue 21): two lock-ins 0.05 Hz apart, this tree and a reference revision side by
side on the same recordings, every oracle from the truth sidecars.

Recordings (the shipped bridge and sensors, 50 Hz AccelerationBlocks, buffeting + traffic +
noise; linear envelopes): the issue's two lock-ins, 0.328 Hz at 0.090 m and 0.381 Hz at
0.085 m (closure amplitudes 0.122 and 0.105 m), starting inside and ramped in over 60 s; the
same pair at 0.276/0.328 Hz at 75 % of their closure amplitudes; the first pair with every
sensor silent from 150 to 190 s. For each, per tree: the advisory changes (CLOSURE is never
founded: the truth stays below 90 % of 0.04/f), and once 60 s of data are in, over every full
update, the worst frequency error and amplitude error of the component nearest each true mode
(PipelineOutput.components: the amplitude of now that VivState's modes carry). Then ``--seeds``
realisations of each pair starting inside: the first advisory, any CLOSURE, and the amplitude
errors and 1-sigma of the first estimates (16 s of data).

    .venv/bin/python bench/bench_close_modes.py [--reference main] [--seeds 6]

The reference is the ``vivride_ros`` of a git revision, extracted with ``git archive``; each
tree runs in a fresh process.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
T0 = 1_767_225_600.0
A276, A328 = 0.75 * 0.04 / 0.276, 0.75 * 0.04 / 0.328
CASES = {
    "inside 0.328+0.381": [(0.328, [[0, 0.090]]), (0.381, [[0, 0.085]])],
    "ramp 60 s 0.328+0.381": [(0.328, [[0, 0.0], [60, 0.090]]), (0.381, [[0, 0.0], [60, 0.085]])],
    "inside 0.276+0.328": [(0.276, [[0, A276]]), (0.328, [[0, A328]])],
    "ramp 60 s 0.276+0.328": [(0.276, [[0, 0.0], [60, A276]]), (0.328, [[0, 0.0], [60, A328]])],
    "gap 150-190 s 0.328+0.381": [(0.328, [[0, 0.090]]), (0.381, [[0, 0.085]])],
}


def _recording(tmp: Path, name: str, modes, duration_s: float, seed: int,  # noqa: ANN001
               phase_step: float = 0.0) -> Path:
    from vivride_ros.scenarios.library import scenario_from_mapping
    from vivride_ros.scenarios.writer import write_scenario

    viv = [{"frequency_hz": f, "amplitude_breakpoints": bp, "envelope": "linear",
            "phase_rad": phase_step * (k + 1)} for k, (f, bp) in enumerate(modes)]
    spec = {"name": "close", "duration_s": duration_s, "seed": seed, "viv": viv}
    if name.startswith("gap"):
        spec["faults"] = [{"type": "dropout", "sensor_id": f"deck_{k}", "t_start_s": 150,
                           "t_end_s": 190} for k in (1, 2, 3, 4)]
    bag = tmp / f"{abs(hash((name, seed))) % 10**8}.mcap"
    write_scenario(scenario_from_mapping(spec), bag, start_unix_s=T0)
    return bag


def child(code_root: str, bag: str, modes_json: str) -> None:
    """Replay ``bag`` with the ``vivride_ros`` under ``code_root``; print one JSON line."""
    sys.path.insert(0, code_root)
    import numpy as np

    from vivride_ros.replay import replay
    from vivride_ros.settings import load_node_yaml

    modes = json.loads(modes_json)
    res = replay(bag, load_node_yaml())
    changes = [(round(c.t - T0, 1), c.level, c.reason) for c in res.changes]
    worst_f, worst_a, missing, first = 0.0, 0.0, 0, []
    for out in res.outputs:
        t = out.data_time_s - T0
        if out.full_update and out.components and not first:  # the first estimates
            for f, bp in modes:
                near = [c for c in out.components if abs(c.now.frequency_hz / f - 1) <= 0.02]
                a = float(np.interp(t, *np.array(bp, dtype=float).T))
                c = min(near, key=lambda c: abs(c.now.frequency_hz - f)) if near else None
                first.append(None if c is None else (c.now.amplitude_m / a - 1,
                                                     c.now.amplitude_std_m / a))
            first.append(round(t, 1))
        if not out.full_update or t < 60.0:
            continue
        for f, bp in modes:
            near = [c for c in out.components if abs(c.now.frequency_hz / f - 1) <= 0.02]
            if not near:
                missing += 1
                continue
            c = min(near, key=lambda c: abs(c.now.frequency_hz - f))
            a = float(np.interp(c.now.time_s - T0, *np.array(bp, dtype=float).T))
            worst_f = max(worst_f, abs(c.now.frequency_hz / f - 1))
            worst_a = max(worst_a, abs(c.now.amplitude_m / a - 1))
    print(json.dumps({"changes": changes, "worst_f": worst_f, "worst_a": worst_a,
                      "missing": missing, "first": first}))


def run(code_root: Path, bag: Path, modes) -> dict:  # noqa: ANN001
    out = subprocess.run([sys.executable, __file__, "--child", str(code_root), str(bag),
                          json.dumps(modes)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def reference_tree(rev: str, tmp: Path) -> Path:
    dest = tmp / "reference"
    dest.mkdir()
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "vivride_ros", "config"],
                          capture_output=True, check=True).stdout
    (tmp / "ref.tar").write_bytes(data)
    with tarfile.open(tmp / "ref.tar") as tar:
        tar.extractall(dest, filter="data")
    return dest


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3], sys.argv[4])
        return 0
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reference", default="main", help="git revision to compare with")
    ap.add_argument("--seeds", type=int, default=6, help="realisations of each pair (cold start)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        ref = reference_tree(args.reference, tmp)
        trees = ((args.reference, ref), ("this tree", ROOT))
        print("## 1. Advisories, and the worst errors of each true mode's component once 60 s of "
              "data are in (goal: no CLOSURE; frequency within 1 %, amplitude within 15 %)")
        for k, (name, modes) in enumerate(CASES.items()):
            bag = _recording(tmp, name, modes, 300.0, 21 + k)
            print(f"\n{name}: " + ", ".join(f"{f} Hz {bp[-1][1]:.3f} m (closure {0.04 / f:.3f})"
                                            for f, bp in modes))
            for label, root in trees:
                r = run(root, bag, modes)
                closure = [c for c in r["changes"] if c[1] == "CLOSURE"]
                print(f"  {label:>10}: {len(closure)} CLOSURE; worst |df/f| {r['worst_f']:.4f}, "
                      f"|dA/A| {r['worst_a']:.3f}, missing {r['missing']}")
                for t, level, reason in r["changes"][:4]:
                    print(f"      {t:6.1f} s {level:11s} {reason[:150]}")
        print(f"\n## 2. {args.seeds} realisations of each pair starting inside: CLOSUREs, and "
              "the first estimates (error / 1-sigma relative to the truth, each mode)")
        for name in ("inside 0.328+0.381", "inside 0.276+0.328"):
            modes = CASES[name]
            for label, root in trees:
                closures, rows = 0, []
                for seed in range(args.seeds):
                    bag = _recording(tmp, name, modes, 60.0, 100 + seed, phase_step=1.3 * seed)
                    r = run(root, bag, modes)
                    closures += any(c[1] == "CLOSURE" for c in r["changes"])
                    fr = r["first"]
                    rows.append(" ".join("-" if e is None else f"{100 * e[0]:+.0f}%/{100 * e[1]:.0f}%"
                                         for e in fr[:-1]) + (f" at {fr[-1]} s" if fr else ""))
                print(f"  {name} {label:>10}: runs with a CLOSURE {closures}/{args.seeds}; "
                      "first estimates: " + " | ".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
