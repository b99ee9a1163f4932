"""Per-worker throughput of offline replay (issues 11 and 24), the reference code and this tree
side by side in one run, on the same recordings, alternating runs (the machine is shared and
noisy); every run also keeps all its outputs (every step's PipelineOutput, the advisory changes,
the counters) and the two trees' outputs are compared (issue 24's rule): the same advisory
sequence (time, level, band: ``min_speed_kmh``, ``max_speed_kmh``) and every numeric output
within ``--rel-tol`` (1e-9) relative of the reference's; the largest relative difference found
is printed (0: bit-identical):

1. ratio to real time for 8 sensors x 100 Hz as AccelerationBlocks (10 blocks/s per sensor;
   target >= 2000x) and as sensor_msgs/Imu per sample (target >= 1000x), with this tree's time
   budget: the full updates' share, the ratio with free full updates (the ceiling of the rest:
   reading, decoding, ingest, safety steps), and the full-update time the target would need;
2. for 16 channels (16 sensors x 100 Hz blocks, a lock-in near the limits so that the safety
   steps re-estimate): the median CPU time of a full update (``Pipeline.step``: estimator,
   amplitude of now, comfort, decision; issue 24's target <= 1.5 ms) and of a safety step
   between two (``Pipeline._safety_step``; target <= 0.4 ms). CPU time (``time.process_time``,
   one BLAS thread), not wall time: on a shared machine the wall time of a step is mostly
   other processes';
3. the MCAP reader alone on the same recordings (the ceiling of any replay).

The reference is the ``vivride_ros`` package of a git revision (``--reference``, default
``issue-24``: ``eaa1b64``, main's head where issue 24's work started; ``issue-11``: ``f3d27ce``,
the tree before the issue-11 optimisations; or any revision), extracted with ``git archive``
into a temporary directory; each measurement runs in a fresh process that imports either that
package or this tree's. Against ``issue-11`` the outputs have other fields (later issues added
them): the comparison then reports them as differing structure.

The one declared exception (issue 24, the lead's decisions): ``--phase-abs-tol 1e-10`` passes a
sensor's phase against its shape's reference sensor (``sensor_phase``, ``sensor_phase_rad``, the
only angles among the outputs) within 1e-10 rad absolute: a phase's relative error is meaningless
near 0 rad. The reference sensor's own phase is 0 by construction (``estimation/shapes.py``; it
was a rounding residue of ~1e-18 rad), a sensor in phase with it is 0 in exact arithmetic, and
the DTFT kernels as coarse x fine factors round their arguments differently (~1e-12 rad over a
window). How many phases it passed, and the largest such difference, are printed; every other
number stays within ``--rel-tol``.

    .venv/bin/python bench/bench_worker.py [--quick] [--reference REV] [--repeat N] [--rel-tol R]
                                           [--phase-abs-tol 1e-10]
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import json
import math
import pickle
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Named reference revisions (``--reference``): where each issue's comparison starts.
REFERENCES = {"issue-24": "eaa1b64", "issue-11": "f3d27ce"}
#: Issue 24's rule: every numeric output within this relative difference of the reference's.
REL_TOL = 1e-9
#: The fields of a sensor's phase against its shape's reference sensor (``--phase-abs-tol``).
PHASE_FIELDS = ("sensor_phase", "sensor_phase_rad")


def plain(x: object) -> object:
    """``x`` as builtins only (dicts with a ``__type__``, lists, numbers, strings), so that two
    trees' outputs compare in a process that imports neither: dataclasses and named tuples by
    field name, enums by name, arrays and tuples as lists."""
    if x is None or isinstance(x, (bool, str)):
        return x
    if isinstance(x, enum.Enum):
        return f"{type(x).__name__}.{x.name}"
    if isinstance(x, (int, float, complex)):
        return x
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if np is not None:
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return [plain(v) for v in x.tolist()]
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {"__type__": type(x).__name__,
                **{f.name: plain(getattr(x, f.name)) for f in dataclasses.fields(x)}}
    if isinstance(x, tuple) and hasattr(x, "_asdict"):
        return {"__type__": type(x).__name__, **{k: plain(v) for k, v in x._asdict().items()}}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    return repr(x)


@dataclasses.dataclass
class Comparison:
    """Two trees' outputs compared (:func:`compare`): the largest relative difference of a
    number (``|a - b| / max(|a|, |b|)``; NaN equals NaN, an infinity only itself), where it is,
    and the places that differ beyond the tolerance or in anything but a number."""

    max_rel: float = 0.0
    max_at: str = ""
    numbers: int = 0
    beyond: list[str] = dataclasses.field(default_factory=list)
    other: list[str] = dataclasses.field(default_factory=list)
    #: phases beyond the relative tolerance passed by ``phase_abs_tol``, and their largest
    #: absolute difference, rad
    phase_excused: int = 0
    phase_max_abs: float = 0.0
    #: the largest relative difference of the numbers that are not phases, and where
    max_rel_other: float = 0.0
    max_at_other: str = ""

    def ok(self) -> bool:
        return not self.beyond and not self.other


def _rel(a: complex, b: complex) -> float:
    """``|a - b| / max(|a|, |b|)`` (complex numbers too); 0 for equal values and for two NaNs,
    infinite when only one is NaN or an infinity differs."""
    if isinstance(a, complex) or isinstance(b, complex):
        a, b = complex(a), complex(b)
        if not (math.isfinite(abs(a)) and math.isfinite(abs(b))):
            return max(_rel(a.real, b.real), _rel(a.imag, b.imag))
    if a == b or (a != a and b != b):
        return 0.0
    if not (math.isfinite(abs(a)) and math.isfinite(abs(b))):
        return math.inf
    return abs(a - b) / max(abs(a), abs(b))


def is_phase(at: str) -> bool:
    """The place ``at`` (as :func:`compare` names it) is a sensor's phase against the reference
    sensor of its shape (a field ``sensor_phase`` or ``sensor_phase_rad``, rad)."""
    return at.rsplit(".", 1)[-1].split("[", 1)[0] in PHASE_FIELDS


def compare(a: object, b: object, tol: float = REL_TOL, at: str = "",
            out: Comparison | None = None, abs_tol: float = 0.0,
            phase_abs_tol: float = 0.0) -> Comparison:
    """Compare two :func:`plain` values leaf by leaf (numbers within ``tol`` relative or
    ``abs_tol`` absolute, a phase (:func:`is_phase`) also within ``phase_abs_tol`` absolute,
    anything else equal); at most 20 places of each kind are kept. The largest relative
    difference is of every number (the absolute tolerances excuse none of it)."""
    out = out or Comparison()
    num = (int, float, complex)
    if isinstance(a, num) and isinstance(b, num) and not isinstance(a, bool) \
            and not isinstance(b, bool):
        out.numbers += 1
        r = _rel(a, b)
        if r > out.max_rel:
            out.max_rel, out.max_at = r, at
        if r > out.max_rel_other and not is_phase(at):
            out.max_rel_other, out.max_at_other = r, at
        if r > tol and not abs(complex(a) - complex(b)) <= abs_tol:
            d = abs(complex(a) - complex(b))
            if phase_abs_tol > 0 and d <= phase_abs_tol and is_phase(at):
                out.phase_excused += 1
                out.phase_max_abs = max(out.phase_max_abs, d)
            elif len(out.beyond) < 20:
                out.beyond.append(f"{at}: {a!r} vs {b!r}")
        return out
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            if len(out.other) < 20:
                out.other.append(f"{at}: fields {sorted(set(a) ^ set(b))} in one only")
        for k in a.keys() & b.keys():
            compare(a[k], b[k], tol, f"{at}.{k}", out, abs_tol, phase_abs_tol)
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b) and len(out.other) < 20:
            out.other.append(f"{at}: {len(a)} vs {len(b)} items")
        for i, (x, y) in enumerate(zip(a, b)):
            compare(x, y, tol, f"{at}[{i}]", out, abs_tol, phase_abs_tol)
        return out
    if a != b and len(out.other) < 20:
        out.other.append(f"{at}: {str(a)[:80]!r} vs {str(b)[:80]!r}")
    return out


def child(code_root: str, bag: str, sensors: str, timings: bool, dump: str) -> None:
    """Replay ``bag`` with the ``vivride_ros`` under ``code_root``; print one JSON line and
    pickle every output (as :func:`plain` builtins) to ``dump``."""
    sys.path.insert(0, code_root)
    import vivride_ros  # (one BLAS thread: the parent's environment, set in main)
    from vivride_ros import pipeline as P
    from vivride_ros.replay import replay
    from vivride_ros.ros.env import ensure_ros_environment
    from vivride_ros.settings import load_node_yaml

    ensure_ros_environment()
    assert Path(vivride_ros.__file__).resolve().is_relative_to(Path(code_root).resolve())
    calls: dict[str, list[float]] = {"step": [], "_safety_step": []}
    watched = [0]
    if timings:
        for name in calls:
            f = getattr(P.Pipeline, name)

            def timed(*a, _f=f, _n=name, **k):  # noqa: ANN002, ANN003, ANN202
                if _n == "_safety_step":  # one that re-estimates (the code's own early return)
                    cur = a[0].hold.current
                    watched[0] += bool(a[0]._watch) and not (cur is not None
                                                             and cur.level.name == "CLOSURE")
                t = time.process_time()
                try:
                    return _f(*a, **k)
                finally:
                    calls[_n].append(time.process_time() - t)
            setattr(P.Pipeline, name, timed)
    settings = load_node_yaml(None, {"sensors_file": sensors})
    t, cpu = time.perf_counter(), time.process_time()
    res = replay(bag, settings)
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    # every output of every step, compared by the parent (issue 24's rule)
    Path(dump).write_bytes(pickle.dumps(plain({
        "outputs": res.outputs, "changes": res.changes, "messages": res.messages,
        "decode_errors": res.decode_errors, "rejected": res.rejected, "start_s": res.start_s,
        "end_s": res.end_s})))
    print(json.dumps({"wall_s": wall, "cpu_s": cpu, "data_s": res.end_s - res.start_s,
                      "dump": dump,
                      "advisories": [(c.t, c.level, c.min_speed_kmh, c.max_speed_kmh)
                                     for c in res.changes],
                      "full_ms": 1e3 * statistics.median(calls["step"]) if calls["step"] else None,
                      "safety_ms": (1e3 * statistics.median(calls["_safety_step"])
                                    if calls["_safety_step"] else None),
                      "safety_steps": len(calls["_safety_step"]),
                      "safety_watched": watched[0],
                      "full_n": len(calls["step"]), "full_sum_s": sum(calls["step"]),
                      "safety_sum_s": sum(calls["_safety_step"])}))


def read_bound(bag: Path, data_s: float, repeat: int) -> None:
    """The reader alone (every message yielded, nothing done): the ceiling of any replay."""
    from vivride_ros.bag.storage import ReadReport, read_messages

    best, n = math.inf, 0
    for _ in range(repeat):
        cpu, n = time.process_time(), 0
        for _m in read_messages(bag, report=ReadReport()):
            n += 1
        best = min(best, time.process_time() - cpu)
    print(f"  reading alone: {n} messages in {best:.3f} s of CPU ({n / best / 1e3:.0f} k msg/s): "
          f"{data_s / best:.0f}x real time at most")
    from vivride_ros.bag.storage import MessageBatch, read_batches

    best = math.inf
    for _ in range(repeat):
        cpu, n = time.process_time(), 0
        for m in read_batches(bag, report=ReadReport()):
            n += len(m.log_time_ns) if isinstance(m, MessageBatch) else 1
        best = min(best, time.process_time() - cpu)
    print(f"  reading chunks as arrays (replay's reader): {n} messages in {best:.3f} s of CPU "
          f"({n / best / 1e3:.0f} k msg/s): {data_s / best:.0f}x real time at most")


def reference_tree(rev: str, into: Path) -> Path:
    """``vivride_ros`` (and the shipped ``config/`` it reads) of git revision ``rev``, extracted
    under ``into``."""
    tar = into / "ref.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(tar), rev, "vivride_ros", "config"],
                   check=True)
    with tarfile.open(tar) as tf:
        tf.extractall(into / "ref", filter="data")
    return into / "ref"


def run(code_root: Path, bag: Path, sensors: Path, timings: bool, dump: Path) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", str(code_root), str(bag),
                          str(sensors), "1" if timings else "0", str(dump)],
                         capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"replay with {code_root} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def side_by_side(label: str, ref: Path, bag: Path, sensors: Path, repeat: int,
                 timings: bool = False, target: float | None = None,
                 tol: float = REL_TOL, abs_tol: float = 0.0,
                 phase_abs_tol: float = 0.0) -> tuple[dict, dict]:
    """Best of ``repeat`` alternating runs of the reference and this tree; the outputs of the
    last run of each compared (:func:`compare`)."""
    best: dict[str, dict] = {}
    for _ in range(repeat):
        for name, root in (("reference", ref), ("this tree", ROOT)):
            r = run(root, bag, sensors, timings, bag.with_suffix(f".{name[:3]}.pkl"))
            if name not in best or r["cpu_s"] < best[name]["cpu_s"]:
                best[name] = r
    a, b = best["reference"], best["this tree"]
    cmp = compare(pickle.loads(Path(a["dump"]).read_bytes()),
                  pickle.loads(Path(b["dump"]).read_bytes()), tol, abs_tol=abs_tol,
                  phase_abs_tol=phase_abs_tol)
    adv_a, adv_b = ([(round(t, 6), lvl, lo, hi) for t, lvl, lo, hi in r["advisories"]]
                    for r in (a, b))
    same = (f"same advisory sequence ({len(adv_a)} changes: time, level, band)"
            if adv_a == adv_b else "ADVISORY SEQUENCES DIFFER")
    same += (", every output bit-identical" if cmp.ok() and cmp.max_rel == 0 else
             f", every output within {tol:g} relative"
             + (f" or {abs_tol:g} absolute" if abs_tol else "") if cmp.ok() else
             f", OUTPUTS DIFFER ({len(cmp.beyond)}+ numbers beyond {tol:g} relative"
             + (f" and {abs_tol:g} absolute" if abs_tol else "") + ", "
             f"{len(cmp.other)}+ other differences)")
    print(f"## {label}")
    for name, r in best.items():
        print(f"  {name:10s} {r['data_s']:.0f} s of data in {r['cpu_s']:.3f} s of CPU "
              f"({r['wall_s']:.3f} s wall): {r['data_s'] / r['cpu_s']:.0f}x real time")
    print(f"  speed-up {a['cpu_s'] / b['cpu_s']:.2f}x ({same})")
    print(f"  largest relative difference {cmp.max_rel:.3g} over {cmp.numbers} numbers"
          + (f" (at {cmp.max_at})" if cmp.max_rel else ""))
    if phase_abs_tol:
        print(f"  phases (sensor_phase, sensor_phase_rad) beyond {tol:g} relative passed by "
              f"--phase-abs-tol {phase_abs_tol:g} rad: {cmp.phase_excused}, the largest "
              f"absolute difference {cmp.phase_max_abs:.3g} rad; the largest relative "
              f"difference of the other numbers {cmp.max_rel_other:.3g}"
              + (f" (at {cmp.max_at_other})" if cmp.max_rel_other else ""))
    for line in (cmp.beyond + cmp.other)[:8]:
        print(f"    differs: {line}")
    if timings and target:
        budget(b, target)
    return a, b


def budget(r: dict, target: float) -> None:
    """Where this tree's replay spends its time: the full updates (``Pipeline.step``) against
    the rest (reading, decoding, ingest, safety steps), the ceiling with free full updates, and
    the full-update time a ``target`` ratio would need with the rest as it is."""
    full, n, data = r["full_sum_s"], r["full_n"], r["data_s"]
    rest = max(r["cpu_s"] - full, 1e-9)  # (CPU times both: the machine is shared)
    need_ms = 1e3 * (data / target - rest) / n if n else math.nan
    print(f"  this tree: {n} full updates take {full:.3f} s ({100 * full / r['cpu_s']:.0f} % of "
          f"the replay's CPU time), {1e3 * full / max(n, 1):.2f} ms each; the rest {rest:.3f} s of CPU. "
          f"With free full updates: {data / rest:.0f}x at most. {target:.0f}x needs full updates of "
          + (f"{need_ms:.2f} ms at most" if need_ms > 0 else "less than nothing (the rest alone is too slow)"))


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5] == "1", sys.argv[6])
        return 0
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="5 min blocks, 2 min Imu, 3 min x 16")
    ap.add_argument("--reference", default="issue-24",
                    help="git revision to compare with, or issue-24 (eaa1b64, the default: "
                         "main where issue 24 started) or issue-11 (f3d27ce: before issue 11)")
    ap.add_argument("--rel-tol", type=float, default=REL_TOL,
                    help="largest relative difference of a numeric output (default 1e-9)")
    ap.add_argument("--abs-tol", type=float, default=0.0,
                    help="a difference this small passes whatever its relative size (default 0: "
                         "the rule is relative only; a value that is 0 in exact arithmetic, e.g. "
                         "a sensor's phase against a sensor in phase with it, ~1e-17 rad, "
                         "differs by its whole size when sums change order)")
    ap.add_argument("--phase-abs-tol", type=float, default=0.0,
                    help="a sensor's phase (sensor_phase, sensor_phase_rad) passes within this "
                         "absolute difference, rad (default 0; issue 24's declared exception: "
                         "1e-10, the lead's rule for angles: a phase is judged absolutely, its "
                         "relative error is meaningless near 0 rad; the coarse x fine DTFT "
                         "kernels move phases by ~1e-12 rad); the count and largest are printed")
    ap.add_argument("--repeat", type=int, default=5, help="runs of each, the best is kept")
    ap.add_argument("--only", choices=("blocks", "imu", "16"),
                    help="one section only: 1a (blocks), 1b (imu) or 2 (16 channels)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "bench"))
    from vivride_ros.blas import single_thread_blas

    single_thread_blas()  # one BLAS thread here and in the children, as the `vivride` command line
    import numpy as np

    from bench_replay import make_recording, sensors_yaml
    from vivride_ros.ros.env import ensure_ros_environment
    from vivride_ros.scenarios.synth import SinusoidalMode, VivComponent, synthesize
    from vivride_ros.scenarios.writer import write_scenario

    ensure_ros_environment()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        rev = REFERENCES.get(args.reference, args.reference)
        ref = reference_tree(rev, tmp)
        print(f"reference: vivride_ros of {args.reference} "
              f"({subprocess.run(['git', '-C', str(ROOT), 'rev-parse', '--short', rev], capture_output=True, text=True).stdout.strip()}); "
              f"this tree: {subprocess.run(['git', '-C', str(ROOT), 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True).stdout.strip()}")
        (tmp / "blocks").mkdir()
        (tmp / "imu").mkdir()
        (tmp / "s16").mkdir()
        blocks = imu = None
        if args.only in (None, "blocks"):
            bag, sensors = make_recording(tmp / "blocks", 5.0 if args.quick else 20.0,
                                          "vivride_msgs/msg/AccelerationBlock")
            a, b = side_by_side("1a. AccelerationBlock, 8 sensors x 100 Hz", ref, bag, sensors,
                                args.repeat, timings=True, target=2000.0, tol=args.rel_tol,
                                abs_tol=args.abs_tol,
                                phase_abs_tol=args.phase_abs_tol)
            blocks = b["data_s"] / b["cpu_s"]
            read_bound(bag, b["data_s"], args.repeat)
        if args.only in (None, "imu"):
            bag, sensors = make_recording(tmp / "imu", 2.0 if args.quick else 5.0,
                                          "sensor_msgs/msg/Imu")
            a, b = side_by_side("1b. sensor_msgs/Imu per sample, 8 sensors x 100 Hz", ref, bag,
                                sensors, args.repeat, timings=True, target=1000.0, tol=args.rel_tol,
                                abs_tol=args.abs_tol,
                                phase_abs_tol=args.phase_abs_tol)
            imu = b["data_s"] / b["cpu_s"]
            read_bound(bag, b["data_s"], args.repeat)
        if args.only in (None, "16"):
            # 16 channels, a 0.328 Hz lock-in at 0.09 m from 30 s on, held just under its comfort
            # amplitude (~0.1035 m; closure 0.122 m): its conservative amplitude stays above
            # WATCH_FRACTION of the limit, so nearly every safety step re-estimates it (in --quick
            # 123 of 143; before, with a 0.08 m lock-in from 120 s, 67 of 143 and the median was a
            # step that re-estimates nothing, ~5 us)
            span, n = 1650.0, 16
            ids = [f"s{i}" for i in range(n)]
            xs = np.linspace(0.05, 0.95, n) * span
            dur = 180.0 if args.quick else 600.0
            viv = VivComponent(SinusoidalMode(0.328, 8, span),
                               [(0.0, 0.0), (10.0, 0.0), (30.0, 0.09), (dur, 0.09)])
            res = synthesize(name="bench16", duration_s=dur, sensor_ids=ids, x_m=xs, fs_hz=100.0,
                             viv=[viv], seed=2)
            bag = tmp / "s16" / "bench16.mcap"
            write_scenario(res, bag, block_s=0.1)
            sensors = sensors_yaml(tmp / "s16" / "sensors.yaml", ids, xs)
            a, b = side_by_side("2. 16 channels x 100 Hz blocks (per-step times)", ref, bag,
                                sensors, args.repeat, timings=True, tol=args.rel_tol,
                                abs_tol=args.abs_tol,
                                phase_abs_tol=args.phase_abs_tol)
            for name, r in (("reference", a), ("this tree", b)):
                print(f"  {name:10s} full update {r['full_ms']:.2f} ms (target <= 1.5), safety step "
                      f"{r['safety_ms'] if r['safety_ms'] is None else round(r['safety_ms'], 3)} ms "
                      f"(target <= 0.4; CPU-time medians; {r['safety_steps']} safety steps, "
                      f"{r['safety_watched']} of them re-estimating)")
    print("\n## summary (this tree)")
    if blocks is not None:
        print(f"  blocks: {blocks:.0f}x real time (target >= 2000x): {'OK' if blocks >= 2000 else 'MISSED'}")
    if imu is not None:
        print(f"  imu:    {imu:.0f}x real time (target >= 1000x): {'OK' if imu >= 1000 else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
