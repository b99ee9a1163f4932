"""The VIV watch's effect on the classifier (issue 25), with and without wind, same recordings.

1. Declaration speed inside a lock-in window: the real Bergsoysund ambient and the test deck of
   bench_detection.py (3 sensors at 10 Hz), a VIV of k = 1, 1.5, 2, 3 x the amplitude gate on its
   0.33 Hz mode, steady and with +-10 % slow wander (the seeds); the wind a lock-in wind (7.9 m/s
   from 278 deg, I_u 0.05) inside that mode's window (the V8 window of config/lockin.yaml).
   Printed per run: the time from the true amplitude's gate crossing to the VIV declaration
   without wind (no anemometers: the classifier as before) and with the watch, and their ratio
   (goal >= 2).
2. False VIV events in storms: the same deck model with 10, 12.5 and 15 mm rms per mode of
   buffeting, ``--hours`` per level and seed, under a storm wind (20 m/s from 250 deg, I_u 0.2:
   outside every lock-in window, high turbulence): events (rising edges of is_viv) without wind
   and with the storm prior (goal: no more; fewer).

The wind comes in through the wind branch itself (:class:`vivride_ros.wind.monitor.WindMonitor`,
synthetic anemometer samples from :mod:`vivride_ros.scenarios.wind`), whose persistence prior is
handed to the tracker's update as the pipeline does. Both columns see the same deck data.

3. Restrictions in storms (``--ramps``): a storm (`vivride synth wind_storm`, 5 Hz deck, 2 Hz
   anemometers) with a lock-in of its 0.381 Hz mode (V9) growing linearly from 0 to 0.2 m over
   ``RAMPS_S`` (from 300 s), replayed through the whole pipeline (`vivride replay`'s code) with
   the anemometers and the storm prior off (the node) and at 2: the first SPEED_LIMIT and
   CLOSURE of each, the first VIV declaration, and the steps where the prior's advisory is less
   restrictive than the one without it (a prior that delays a restriction is not allowed).

    .venv/bin/python bench/bench_wind.py [--hours 6] [--seeds 11 12] [--skip-storms] [--ramps]
        [--skip-declaration]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from vivride_ros.blas import single_thread_blas  # noqa: E402

single_thread_blas()  # one BLAS thread, as the `vivride` command line; before numpy loads
import numpy as np  # noqa: E402

from vivride_ros.comfort.bridge import load_bridge  # noqa: E402
from vivride_ros.estimation import SensorConfig, TrackerParams, VivTracker  # noqa: E402
from vivride_ros.estimation.evidence import amplitude_gate_m  # noqa: E402
from vivride_ros.estimation.simulate import deck_ambient, sine_modes, viv_accel  # noqa: E402
from vivride_ros.scenarios.wind import AnemometerSpec, WindSpec, synthesize_wind  # noqa: E402
from vivride_ros.wind.config import AnemometerConfig  # noqa: E402
from vivride_ros.wind.lockin import LockinMap, LockinWindow, load_lockin_file  # noqa: E402

import bench_detection as D  # noqa: E402  (the real ambient and the test deck)
from vivride_ros.wind.monitor import WindMonitor, WindParams  # noqa: E402

FS = 10.0
L_M = 1650.0
FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
HALF = [2, 1, 3, 4, 5, 6, 7, 8, 9, 11, 12]
XS = [425.0, 850.0]
V8 = 7
T_ON = 300.0
BLOCK_S = 1.0
ANEMO = AnemometerSpec("anemo", 825.0, azimuth_deg=30.0)
LOCKIN_WIND = ((0.0, 7.9),), ((0.0, 278.0),), 0.05
STORM_WIND = ((0.0, 20.0),), ((0.0, 250.0),), 0.2


def _modes() -> list:
    from vivride_ros.estimation.modeshape import Mode

    return [Mode(f, (lambda k: lambda x: float(np.sin(k * np.pi * x / L_M)))(h))
            for f, h in zip(FREQS, HALF)]


def _wind(duration_s: float, speeds, directions, ti: float, seed: int):
    spec = WindSpec([ANEMO], speeds, directions, ti, fs_hz=4.0)
    return synthesize_wind(spec, duration_s, np.random.default_rng(seed))


def _monitor() -> WindMonitor:
    bridge = load_bridge()
    lockin = load_lockin_file(ROOT / "config" / "lockin.yaml", [m.name for m in bridge.modes])
    cfg = AnemometerConfig("anemo", "/anemo", ANEMO.x_m, ANEMO.azimuth_deg)
    # the storm prior at 2 (off in the node: WindParams.storm_persistence_scale)
    return WindMonitor([cfg], WindParams(storm_persistence_scale=2.0), lockin,
                       [(m.name, m.frequency_hz) for m in bridge.modes], bridge.deck_axis_azimuth_deg)


def stream(sig: list[np.ndarray], wind=None, stop_at_viv: bool = False,
           t0: float = 0.0) -> tuple[int, float | None, int]:
    """Feed the tracker (and the wind branch) block by block, an update every 5 s: (VIV events,
    time of the first declaration, updates under a prior)."""
    sensors = [SensorConfig(f"s{i}", x, ("z",), FS) for i, x in enumerate(XS)]
    tr = VivTracker(sensors, _modes(), TrackerParams())
    mon = _monitor() if wind is not None else None
    nb = int(BLOCK_S * FS)
    n = len(sig[0])
    events, first, prev, with_prior = 0, None, False, 0
    wi = 0
    for i in range(0, n, nb):
        t_end = t0 + (i + nb) / FS
        for s, a in zip(sensors, sig):
            tr.add_block(s.id, t0 + i / FS, FS, a[i:i + nb])
        if mon is not None:
            k = int(np.searchsorted(wind.t_s, t_end - t0, side="right"))
            if k > wi:
                mon.input.add_samples("anemo", t0 + wind.t_s[wi:k], wind.velocity_mps["anemo"][wi:k])
                wi = k
        if (i + nb) % int(5 * FS):
            continue
        prior = None
        if mon is not None:
            prior = mon.update(t_end).prior
            with_prior += prior is not None
        r = tr.update(t_end, prior=prior)
        if r.is_viv and not prev:
            events += 1
            if first is None:
                first = t_end - t0
                if stop_at_viv:
                    break
        prev = r.is_viv
    return events, first, with_prior


def _test_deck_monitor() -> WindMonitor:
    """The wind branch for bench_detection's test deck: one window on its 0.33 Hz mode, the V8
    window of config/lockin.yaml (7.24-8.50 m/s from 260-296 deg)."""
    bridge = load_bridge()
    v8 = load_lockin_file(ROOT / "config" / "lockin.yaml", [m.name for m in bridge.modes]).windows[0]
    k = D.TEST_FREQS.index(0.33)
    window = LockinWindow("T3", k, v8.speed_min_mps, v8.speed_max_mps, v8.sector_start_deg,
                          v8.sector_end_deg)
    cfg = AnemometerConfig("anemo", "/anemo", ANEMO.x_m, ANEMO.azimuth_deg)
    return WindMonitor([cfg], WindParams(), LockinMap((window,), 8.0),
                       [(f"T{i + 1}", f) for i, f in enumerate(D.TEST_FREQS)], 8.0)


def _declared(t: np.ndarray, signals: list[np.ndarray], wind=None) -> float | None:
    """Seconds from the record's start to the first VIV declaration (None: not within it), the
    tracker of bench_detection.py (3 sensors, the test deck's modes, 1 s blocks, an update every
    5 s), with the wind branch's prior when ``wind`` is given."""
    sensors = [SensorConfig(u, x, ("z",), D.FS) for u, x in zip(D.USE, D.XS)]
    tr = VivTracker(sensors, D.TEST_MODES)
    mon = _test_deck_monitor() if wind is not None else None
    t0 = 1_767_225_600.0
    nb = int(D.FS)
    wi = 0
    for i in range(0, len(t), nb):
        for s, a in zip(sensors, signals):
            tr.add_block(s.id, t0 + float(t[i]), D.FS, a[i:i + nb])
        if (i + nb) % int(5 * D.FS):
            continue
        now = (i + nb) / D.FS
        prior = None
        if mon is not None:
            k = int(np.searchsorted(wind.t_s, now, side="right"))
            mon.input.add_samples("anemo", t0 + wind.t_s[wi:k], wind.velocity_mps["anemo"][wi:k])
            wi = k
            prior = mon.update(t0 + now).prior
        if tr.update(t0 + now, prior=prior).is_viv:
            return now
    return None


def declaration(seeds: list[int]) -> None:
    names, acc = D.load_record()
    noise = [acc[:, names.index(u)] for u in D.USE]
    p = TrackerParams()
    f = 0.33
    gate = amplitude_gate_m(f, p.accel_rms_on_ms2, p.amplitude_on_m)
    dur = len(noise[0]) / D.FS
    print(f"\n## Declaration speed inside a lock-in window: the real Bergsoysund ambient of "
          f"bench_detection.py (3 sensors, its test deck), a steady VIV of k x the gate on its "
          f"{f} Hz mode (gate {gate * 1e3:.2f} mm) from {D.T_ON:g} s (20 s ramp), record "
          f"{dur:.0f} s; the wind: {LOCKIN_WIND[0][0][1]} m/s from {LOCKIN_WIND[1][0][1]:g} deg, "
          f"I_u {LOCKIN_WIND[2]}, inside the mode's window (a watch)")
    print("time from the gate crossing of the true amplitude to the VIV declaration, s; the "
          "wander runs are +-10 % slow amplitude wander (seeds)")
    print(f"{'k x gate':>8} {'A mm':>6} {'wander':>6} {'no wind':>8} {'watch':>8} {'ratio':>6}")
    ratios = []
    for k in (1.0, 1.5, 2.0, 3.0):
        amp = k * gate
        for seed in [None, *seeds]:
            wander = 0.0 if seed is None else 0.1
            t, sig = D.inject(noise, f, amp, wander, seed or 1)
            t_gate = D.T_ON + 20.0 / k  # the ramp reaches the gate
            a = _declared(t, sig)
            b = _declared(t, sig, _wind(dur, *LOCKIN_WIND, (seed or 0) + 100))
            da = None if a is None else a - t_gate
            db = None if b is None else b - t_gate
            r = (da / db) if (da is not None and db) else math.nan
            if da is not None and db is not None:
                ratios.append(r)
            fmt = lambda x: "never" if x is None else f"{x:.0f}"  # noqa: E731
            print(f"{k:8.2f} {amp * 1e3:6.2f} {'-' if seed is None else seed:>6} {fmt(da):>8} "
                  f"{fmt(db):>8} {r:6.2f}", flush=True)
    print(f"ratio no wind / watch: min {min(ratios):.2f}, median {float(np.median(ratios)):.2f} "
          "(goal >= 2)" if ratios else "no ratio (nothing declared by both)")


def storms(hours: float, seeds: list[int]) -> None:
    print(f"\n## False VIV events in storms ({hours:g} h per level and seed, 11 modes at 0.5 % "
          "damping, 2 sensors at 10 Hz; wind 20 m/s from 250 deg, I_u 0.2)")
    print(f"{'seed':>4} {'rms/mode mm':>11} {'no wind':>8} {'storm prior':>11} {'x real time':>11}")
    tot_a = tot_b = 0
    for seed in seeds:
        for sigma in (0.010, 0.0125, 0.015):
            n = int(hours * 3600 * FS)
            sig = deck_ambient(np.random.default_rng(seed), n, FS, XS, L_M, FREQS, sigma)
            t1 = time.perf_counter()
            a, _, _ = stream(sig)
            ratio = hours * 3600 / (time.perf_counter() - t1)
            w = _wind(hours * 3600, *STORM_WIND, seed + 200)
            b, _, under = stream(sig, w)
            tot_a += a
            tot_b += b
            print(f"{seed:4d} {sigma * 1e3:11.1f} {a:8d} {b:11d} {ratio:11.0f}", flush=True)
    print(f"total: {tot_a} without wind, {tot_b} with the storm prior (goal: no more)")


#: Ramp times of the lock-in grown in a storm (``--ramps``), s.
RAMPS_S = (600.0, 300.0, 120.0)


def _ramp_replay(ramp_s: float, storm_scale: float, tmp: Path) -> dict:
    """The storm with a growing V9 lock-in (``ramp_s``) replayed with the storm prior at
    ``storm_scale``: first SPEED_LIMIT, CLOSURE and VIV declaration, s from the start; levels."""
    from dataclasses import replace as dc_replace

    from vivride_ros.replay import replay, replay_runtime
    from vivride_ros.ros.env import ensure_ros_environment
    from vivride_ros.scenarios.library import make_scenario
    from vivride_ros.scenarios.synth import VivComponent, default_bridge_modes, inject_viv
    from vivride_ros.scenarios.writer import write_scenario, write_sensors_file
    from vivride_ros.settings import load_node_yaml

    ensure_ros_environment()
    bag = tmp / f"storm_ramp_{ramp_s:g}.mcap"
    sensors = tmp / f"storm_ramp_{ramp_s:g}.yaml"
    if not bag.exists():
        storm = make_scenario("wind_storm", duration_s=300.0 + ramp_s + 300.0, fs_hz=5.0,
                              wind_fs_hz=2.0, extra={"traffic": None})
        mode = default_bridge_modes()[8]  # V9, 0.381 Hz: closure amplitude 0.105 m
        res = inject_viv(storm, [VivComponent(mode, [(300.0, 0.0), (300.0 + ramp_s, 0.2)],
                                              [(0.0, 0.381)], envelope="linear")])
        write_scenario(res, bag, block_s=1.0)
        write_sensors_file(res, sensors)
    settings = load_node_yaml(None, {"sensors_file": str(sensors)})
    rt = replay_runtime(settings)
    wind = rt.pipeline.wind
    wind.params = dc_replace(wind.params, storm_persistence_scale=storm_scale)
    out = replay(bag, settings, runtime=rt)
    t0 = out.start_s
    first = lambda level: next((c.t - t0 for c in out.changes if c.level == level), None)  # noqa: E731
    return {"speed_limit": first("SPEED_LIMIT"), "closure": first("CLOSURE"),
            "viv": next((o.time_s - t0 for o in out.outputs if o.is_viv), None),
            "levels": {round(o.time_s - t0, 3): int(o.advisory.level) for o in out.outputs
                       if o.advisory is not None},
            "prior_updates": sum(1 for o in out.outputs if o.full_update and o.wind is not None
                                 and o.wind.persistence_scale != 1.0)}


def ramps() -> None:
    import tempfile

    print("\n## Restrictions in a storm (20 m/s, I_u 0.2) with a V9 (0.381 Hz) lock-in growing "
          "0 -> 0.2 m from 300 s (closure amplitude 0.105 m), the whole pipeline; s from the start")
    print(f"{'ramp s':>6} {'prior':>5} {'SPEED_LIMIT':>11} {'CLOSURE':>8} {'VIV':>6} "
          f"{'under prior':>11} {'less restrictive steps':>22}")
    fmt = lambda x: "never" if x is None else f"{x:.1f}"  # noqa: E731
    with tempfile.TemporaryDirectory() as d:
        for ramp_s in RAMPS_S:
            off = _ramp_replay(ramp_s, 1.0, Path(d))
            on = _ramp_replay(ramp_s, 2.0, Path(d))
            worse = [t for t, lv in on["levels"].items() if lv < off["levels"].get(t, lv)]
            for name, r in (("off", off), ("2", on)):
                extra = "" if name == "off" else (
                    f"{len(worse)}" + (f" (first at {min(worse):.0f} s)" if worse else ""))
                print(f"{ramp_s:6.0f} {name:>5} {fmt(r['speed_limit']):>11} {fmt(r['closure']):>8} "
                      f"{fmt(r['viv']):>6} {r['prior_updates']:11d} {extra:>22}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=6.0, help="storm hours per level and seed")
    ap.add_argument("--seeds", type=int, nargs="+", default=[11, 12],
                    help="storm seeds, and the amplitude wander's of the declaration runs")
    ap.add_argument("--skip-storms", action="store_true")
    ap.add_argument("--skip-declaration", action="store_true")
    ap.add_argument("--ramps", action="store_true",
                    help="restrictions of a lock-in growing in a storm, prior off and at 2")
    args = ap.parse_args()
    if not args.skip_declaration:
        declaration(args.seeds)
    if not args.skip_storms:
        storms(args.hours, args.seeds)
    if args.ramps:
        ramps()


if __name__ == "__main__":
    main()
