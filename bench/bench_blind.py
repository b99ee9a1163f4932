"""Benchmark of issue 20 part A (observability, sensors out of the evidence, the blind policy,
the gravity check), every oracle from the truth sidecars, in one run:

1. Fault cases on the shipped layout (config/bridge.yaml, config/sensors.yaml: 0.2, 0.5, 0.7,
   0.825 L) and on another layout (five sensors at 0.125, 0.3, 0.5, 0.75, 0.9 L), a lock-in of the
   0.328 Hz mode (V8, a node at 0.5 L) to 0.20 m (1.6x its closure amplitude 0.122 m), written
   with `vivride synth`'s writer and replayed with `vivride replay`'s code (the live node's
   pipeline). Per case: seconds of NORMAL (or silence after the first 30 s) while the true
   amplitude exceeds 0.04/f; the lag from the true crossing to CLOSURE (observable cases); for
   blind cases, the delay from the mode becoming unobserved to the first blind advisory, whether
   every later advisory carries the flag and names V8, and whether a plain NORMAL (unflagged) was
   ever published while the mode was unobserved.
2. The blind policy: the "silent before the event" case with blind_policy closure and
   speed_limit, blind_after_s 120 s: when the precaution came after the blind start.
3. Cost of the observability check per update at 16 channels and 11 modes, side by side with a
   full tracker update (the check is `VivTracker._observability`; the stuck-tail test and the
   evidence gate are timed with it), and the whole update with and without them (A/B).
4. Item 9: after a 20 s gap of every sensor during the lock-in, the frequency and amplitude of
   the decisions made from the partial data, against the truth.

Columns of 1-2: seconds of NORMAL, and of no advisory at all, after the first 30 s while the true
amplitude exceeds 0.04/f (blind cases with blind_policy hold publish nothing when nothing was in
force: the goal there is no plain NORMAL); the true crossing and the first CLOSURE (s); when V8 became unobserved (the
fault's truth) and the first update that named it; "flagged": every update from 30 s after that
(while it stays unobserved) is blind, names V8 and its reason starts with it; "held": the level in
force when it became unobserved stayed in force; "plain N": NORMAL published without the flag
while V8 was unobserved (goal 0).

    .venv/bin/python bench/bench_blind.py            # every section (~10 min loaded)
    .venv/bin/python bench/bench_blind.py --cost     # section 3 only
    .venv/bin/python bench/bench_blind.py --gap      # section 4 only
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import vivride_ros  # noqa: E402,F401  (single-threaded BLAS before numpy)
import numpy as np  # noqa: E402

from vivride_ros.comfort.bridge import load_bridge  # noqa: E402
from vivride_ros.replay import replay  # noqa: E402
from vivride_ros.scenarios.library import lockin_envelope  # noqa: E402
from vivride_ros.scenarios.synth import (  # noqa: E402
    ACCEL_STAMPED, ACCELERATION_BLOCK, IMU, Dropout, Sideways, Stuck, VivComponent,
    mode_for_frequency, synthesize)
from vivride_ros.scenarios.truth import first_crossing_s, timeline  # noqa: E402
from vivride_ros.scenarios.writer import write_scenario, write_sensors_file  # noqa: E402
from vivride_ros.settings import load_node_yaml  # noqa: E402

F0 = 0.328
PEAK_M = 0.20
SHIPPED = ("deck_1", "deck_2", "deck_3", "deck_4"), (0.2, 0.5, 0.7, 0.825)
#: another layout: V8 is seen only by s2 (0.3 L, |psi| 0.95) and s5 (0.9 L, 0.59); 0.125, 0.5
#: and 0.75 L are its nodes, and they observe every other mode
OTHER = ("s1", "s2", "s3", "s4", "s5"), (0.125, 0.3, 0.5, 0.75, 0.9)
#: quiet 150 s, grow 150 s to PEAK_M, hold 600 s, decay 150 s, quiet 150 s
ENVELOPE = lockin_envelope(PEAK_M, 150.0, 150.0, 600.0, 150.0)
DURATION_S = 1200.0


@dataclass
class Case:
    name: str
    layout: tuple
    faults: list
    message_type: str = ACCELERATION_BLOCK
    blind_from_s: float = math.nan  # when V8 becomes unobserved (truth of the fault), s
    blind_until_s: float = math.inf  # when it is observable again (a sensor recovers), s
    overrides: dict | None = None
    kind: str = "blind"  # "blind" or "observable"
    vertical_axis: str = ""  # written into the sensors file (a fixed mount)


def synth(case: Case, seed: int = 20):
    bridge = load_bridge()
    ids, fr = case.layout
    x = [f * bridge.length_m for f in fr]
    comp = VivComponent(mode_for_frequency(bridge.modes, F0), ENVELOPE, [(0.0, F0)])
    return synthesize(name=case.name, duration_s=DURATION_S, sensor_ids=list(ids), x_m=x,
                      fs_hz=20.0, span_m=bridge.length_m, modes=bridge.modes, viv=[comp],
                      faults=case.faults, seed=seed, message_type=case.message_type,
                      include_gravity=case.message_type != ACCELERATION_BLOCK)


def run(case: Case, tmp: Path) -> dict:
    res = synth(case)
    bag = tmp / f"{case.name}.mcap"
    write_scenario(res, bag, block_s=1.0)
    sensors = write_sensors_file(res, tmp / f"{case.name}.sensors.yaml")
    if case.vertical_axis:
        sensors.write_text(sensors.read_text().replace(
            "axes: [x, y, z]", f"axes: [x, y, z], vertical_axis: {case.vertical_axis}"))
    settings = load_node_yaml(None, {"sensors_file": str(sensors), **(case.overrides or {})})
    out = replay(bag, settings)
    t0 = 1_767_225_600.0
    tt, _, amp = timeline(res.truth)
    closure = 0.04 / F0
    over = amp > closure
    t_cross = first_crossing_s(tt, amp, closure)
    rows = [(o.time_s - t0, o) for o in out.outputs if o.full_update]
    # seconds of NORMAL or silence while over the closure amplitude (after the first 30 s)
    step = settings["update_period_s"]
    normal_s = silent_s = 0.0
    for t, o in rows:
        k = min(int(t), len(over) - 1)
        if over[k] and t >= 30.0:
            if o.advisory is None:
                silent_s += step
            elif o.advisory.level.name == "NORMAL":
                normal_s += step
    first_closure = next((t for t, o in rows if o.advisory is not None
                          and o.advisory.level.name == "CLOSURE"), math.nan)
    blind_rows = [(t, o) for t, o in rows if t >= case.blind_from_s] if math.isfinite(
        case.blind_from_s) else []
    # the first step at which V8 is named unobserved, and whether every step from 30 s after the
    # mode became unobserved (while it stays so: the fault's end, or the record's) carries the
    # flag, names V8 and has a reason that starts with it
    first_blind = next((t for t, o in blind_rows if "V8 0.328 Hz" in o.unobserved_modes), math.nan)
    until = case.blind_until_s
    flagged_after = all(o.blind and "V8 0.328 Hz" in o.unobserved_modes
                        and (o.advisory is None or o.advisory.reason.startswith("blind"))
                        for t, o in blind_rows
                        if case.blind_from_s + 30.0 <= t < until) if blind_rows else None
    plain_normal = sum(1 for t, o in blind_rows if o.advisory is not None
                       and o.advisory.level.name == "NORMAL" and not o.blind)
    # the level in force when the mode became unobserved stays in force while it is
    at_blind = next((o.advisory for t, o in blind_rows), None)
    held = None if at_blind is None else all(
        o.advisory is not None and o.advisory.level >= at_blind.level
        for t, o in blind_rows if t < case.blind_until_s)
    levels = " -> ".join(f"{c.level}@{c.t - t0:.0f}" for c in out.changes) or "none"
    last = out.outputs[-1]
    errors = sorted({h.message for h in last.sensor_health if h.level == "ERROR"})
    return {"case": case.name, "kind": case.kind, "normal_s": normal_s, "silent_s": silent_s,
            "t_cross": t_cross,
            "first_closure": first_closure, "blind_from": case.blind_from_s,
            "first_blind": first_blind, "flagged_after": flagged_after, "held": held,
            "plain_normal": plain_normal, "levels": levels, "errors": errors,
            "warnings": out.warnings}


def cases() -> list[Case]:
    ids = SHIPPED[0]
    three = (ids[0], ids[2], ids[3])  # the sensors that see V8 (deck_2 sits at its node)
    out = [
        Case("dying_one_by_one", SHIPPED, [Dropout("deck_1", 400.0, DURATION_S),
                                           Dropout("deck_3", 500.0, DURATION_S),
                                           Dropout("deck_4", 600.0, DURATION_S)],
             blind_from_s=600.0),
        Case("silent_before", SHIPPED, [Dropout(s, 60.0, DURATION_S) for s in three],
             blind_from_s=60.0),
        Case("stuck_before", SHIPPED, [Stuck(s, 60.0) for s in three], blind_from_s=60.0),
        Case("stuck_during", SHIPPED, [Stuck(s, 400.0 + 50.0 * k) for k, s in enumerate(three)],
             blind_from_s=500.0),
        Case("recovering", SHIPPED, [Dropout(s, 60.0, 500.0) for s in three],
             blind_from_s=60.0, blind_until_s=500.0),
        Case("two_silent_observable", SHIPPED, [Dropout(s, 60.0, DURATION_S) for s in three[:2]],
             kind="observable"),
        Case("sideways_imu", SHIPPED, [Sideways(s, "x") for s in ids], IMU, blind_from_s=0.0),
        Case("sideways_accelstamped", SHIPPED, [Sideways(s, "x") for s in ids], ACCEL_STAMPED,
             blind_from_s=0.0),
        Case("sideways_imu_fixed", SHIPPED, [Sideways(s, "x") for s in ids], IMU,
             kind="observable", vertical_axis="x"),
    ]
    for policy in ("closure", "speed_limit"):
        out.append(Case(f"silent_before_{policy}", SHIPPED,
                        [Dropout(s, 60.0, DURATION_S) for s in three], blind_from_s=60.0,
                        overrides={"blind_policy": policy, "blind_after_s": 120.0}))
    oid = OTHER[0]
    out += [
        Case("other_dying_one_by_one", OTHER, [Dropout(oid[1], 350.0, DURATION_S),
                                               Dropout(oid[4], 450.0, DURATION_S)],
             blind_from_s=450.0),
        Case("other_one_dead_observable", OTHER, [Dropout(oid[1], 60.0, DURATION_S)],
             kind="observable"),
    ]
    return out


def gap_reasons(seeds=(20, 21, 22), gaps_s=(200.0, 280.0, 450.0)) -> None:
    """Section 4 (item 9): every sensor silent 20 s during the lock-in, 10 Hz blocks fed to the
    pipeline as the node gets them; the first decisions after the gap against the truth."""
    from vivride_ros.runtime import build_pipeline

    print("\n## 4. After a 20 s gap: the decisions from the partial data against the truth "
          "(10 Hz blocks, 0.20 m lock-in of 0.328 Hz)")
    print(f"{'gap at s':>8} {'seed':>5} {'decisions':>9} {'worst |f - 0.328| Hz':>20} "
          f"{'worst A / true':>14}  first reason")
    bridge = load_bridge()
    ids, fr = SHIPPED
    for gap in gaps_s:
        for seed in seeds:
            comp = VivComponent(mode_for_frequency(bridge.modes, F0), ENVELOPE, [(0.0, F0)])
            res = synthesize(name="gap", duration_s=gap + 90.0, sensor_ids=list(ids),
                             x_m=[f * bridge.length_m for f in fr], fs_hz=10.0,
                             modes=bridge.modes, viv=[comp], seed=seed,
                             faults=[Dropout(s, gap, gap + 20.0) for s in ids])
            pipe = build_pipeline(load_node_yaml()).pipeline
            sched = pipe.new_schedule()
            tt, _, amp = timeline(res.truth)
            rows = []
            for i in range(0, res.t_s.size, 10):
                t = res.t_s[i:i + 10]
                for j, sid in enumerate(ids):
                    a = res.accel_ms2[i:i + 10, j]
                    if np.isfinite(a).any():
                        pipe.add_block(sid, float(t[0]), 10.0, a)
                for ts in sched.advance(float(t[-1])):
                    o = pipe.tick(ts)
                    if o is not None and o.decision is not None and gap + 20.0 < ts <= gap + 60.0:
                        rows.append((o.decision, amp[min(int(ts), amp.size - 1)]))
            if not rows:
                print(f"{gap:8.0f} {seed:5d} {0:9d}")
                continue
            df = max(abs(d.frequency_hz - F0) for d, _ in rows)
            ratio = max((d.amplitude_m / a for d, a in rows), key=lambda r: abs(r - 1))
            print(f"{gap:8.0f} {seed:5d} {len(rows):9d} {df:20.4f} {ratio:14.2f}  "
                  f"{rows[0][0].reason[:70]}")


def cost(n_sensors: int = 16, rounds: int = 9) -> None:
    """Section 3: the observability check's cost per update, side by side with the update."""
    import timeit

    from vivride_ros.estimation import SensorConfig, VivTracker
    from vivride_ros.estimation import tracker as tracker_mod
    from vivride_ros.estimation.modeshape import as_mode

    bridge = load_bridge()
    modes = [as_mode(m) for m in bridge.modes]
    fs = 20.0
    xs = np.linspace(0.05, 0.95, n_sensors) * bridge.length_m
    sensors = [SensorConfig(f"s{i}", float(x), ("z",), fs) for i, x in enumerate(xs)]
    rng = np.random.default_rng(1)
    t = np.arange(0, 120.0, 1 / fs)

    def fed() -> VivTracker:
        tr = VivTracker(sensors, modes=modes)
        for s in sensors:
            psi = np.sin(8 * np.pi * s.x_m / bridge.length_m)
            a = -((2 * np.pi * F0) ** 2) * 0.05 * psi * np.sin(2 * np.pi * F0 * t)
            tr.add_block(s.id, 0.0, fs, a + rng.normal(0, 0.01, t.size))
        tr.update(120.0)
        return tr

    tr = fed()
    windows = [w for w in tr.last_windows[1]]
    n_tail = int(np.ceil(tr.params.stale_timeout_s * 20.0))
    from vivride_ros.estimation.health import constant_tails

    k = 2000
    obs_ms = timeit.timeit(lambda: tr._observability(windows), number=k) / k * 1e3
    xs, ns = [w.x for w in windows], [n_tail] * len(windows)
    tail_ms = timeit.timeit(lambda: constant_tails(xs, ns), number=k) / k * 1e3
    _, health, flags = tr._collect(120.0)
    gate_ms = timeit.timeit(lambda: tr._out_of_evidence(120.0, list(windows), health, flags, {}),
                            number=k) / k * 1e3
    # the whole update with and without the new work (A/B interleaved, the median of rounds)
    with_s, without_s = [], []
    real_obs, real_gate, real_tail = (tracker_mod.VivTracker._observability,
                                      tracker_mod.VivTracker._out_of_evidence,
                                      tracker_mod.constant_tails)
    for _ in range(rounds):
        with_s.append(timeit.timeit(lambda: tr.update(120.0), number=20) / 20)
        tracker_mod.VivTracker._observability = lambda self, w: None
        tracker_mod.VivTracker._out_of_evidence = lambda self, now, w, h, f, c: (w, h)
        tracker_mod.constant_tails = lambda xs, ns: [False] * len(xs)
        try:
            without_s.append(timeit.timeit(lambda: tr.update(120.0), number=20) / 20)
        finally:
            tracker_mod.VivTracker._observability = real_obs
            tracker_mod.VivTracker._out_of_evidence = real_gate
            tracker_mod.constant_tails = real_tail
    a, b = float(np.median(with_s)) * 1e3, float(np.median(without_s)) * 1e3
    # the pipeline's part per full update: the /diagnostics observability value (noise floors and
    # text), the blind watch, and the gravity check's evaluation (16 sensors with 100 samples)
    from vivride_ros.blind import BlindWatch
    from vivride_ros.estimation.gravity import GravityCheck

    obs = tr._observability(windows)
    values_ms = timeit.timeit(lambda: tr._observability(windows).values(), number=k) / k * 1e3
    watch = BlindWatch()
    watch_ms = timeit.timeit(lambda: watch.update(obs, 120.0, {}), number=k) / k * 1e3
    check = GravityCheck(sensors)
    rows = np.column_stack([np.zeros(100), np.zeros(100), np.full(100, 9.8)])

    def gravity() -> None:
        for s in sensors:
            check.add_rows(s.id, rows)
        check.evaluate()
    gravity_ms = timeit.timeit(gravity, number=200) / 200 * 1e3
    print(f"\n## 3. Cost per update, {n_sensors} channels, {len(modes)} modes (20 Hz, 90 s window)")
    print(f"  observability (_observability): {obs_ms:.3f} ms; stuck-tail tests: {tail_ms:.3f} ms; "
          f"evidence gate (_out_of_evidence): {gate_ms:.3f} ms; together "
          f"{obs_ms + tail_ms + gate_ms:.3f} ms (goal < 0.2 ms)")
    print(f"  whole tracker update: {a:.2f} ms with, {b:.2f} ms without (median of {rounds} x 20; "
          f"difference {a - b:+.3f} ms, ratio {a / b:.3f})")
    print(f"  pipeline, per full update: observability value for /diagnostics {values_ms:.3f} ms, "
          f"blind watch {watch_ms:.3f} ms, gravity check (16 x 100 samples added, then judged) "
          f"{gravity_ms:.3f} ms")


def _fmt(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.0f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cost", action="store_true", help="section 3 only")
    ap.add_argument("--gap", action="store_true", help="section 4 only")
    ap.add_argument("--only", nargs="*", help="these cases of sections 1-2 only")
    args = ap.parse_args()
    if args.cost:
        cost()
        return
    if args.gap:
        gap_reasons()
        return
    print("## 1-2. Fault cases (0.20 m lock-in of V8 0.328 Hz; true closure crossing at t_cross)")
    print(f"{'case':<26} {'kind':<10} {'NORMAL s':>8} {'silent s':>8} {'t_cross':>7} {'CLOSURE':>7} "
          f"{'unobs. from':>11} {'named at':>8} {'flagged':>7} {'held':>5} {'plain N':>7}  advisories")
    with tempfile.TemporaryDirectory() as d:
        for case in cases():
            if args.only and case.name not in args.only:
                continue
            t1 = time.perf_counter()
            r = run(case, Path(d))
            print(f"{r['case']:<26} {r['kind']:<10} {r['normal_s']:8.0f} {r['silent_s']:8.0f} "
                  f"{_fmt(r['t_cross']):>7} "
                  f"{_fmt(r['first_closure']):>7} {_fmt(r['blind_from']):>11} "
                  f"{_fmt(r['first_blind']):>8} {str(r['flagged_after']):>7} {str(r['held']):>5} "
                  f"{r['plain_normal']:7d}  {r['levels']}  ({time.perf_counter() - t1:.0f} s)")
            for e in r["errors"][:1]:
                print(f"{'':<26} ERROR: {e}")
    if not args.only:
        cost()
        gap_reasons()


if __name__ == "__main__":
    main()
