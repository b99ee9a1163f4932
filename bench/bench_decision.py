"""Benchmark of decision speed (issue 9), every oracle from the truth sidecars, in one run:

1. Ramps (0.328 Hz, antinode amplitude linear 0 -> 0.25 m over 10 min, 2 min and 30 s; four
   deck sensors, AccelerationBlocks at 50 Hz, buffeting + traffic + noise): the lag from the
   true crossing to the advisory, per limit. Comfort limit: the smallest amplitude at which the
   comfort model (the shipped table) restricts traffic at the TRUE frequency, by bisection;
   SPEED_LIMIT lag: to the first advisory at least as restrictive. Closure: 0.04/f at the true
   frequency. Goals: <= 10 s on ramps of 60 s or longer. Negative lags are leads (forecast).
2. Cold start inside a 0.20 m event at 0.381 Hz: the first advisory and its time after the
   first sample (goal: CLOSURE within 30 s), and whether NORMAL is ever published.
3. Forecast on the linear ramps: the predicted time to closure (VivMode time_to_closure_s of
   the governing component) against the truth, once the amplitude is above half the closure
   amplitude (goal: within 20 %): the nominal forecast along the linear part of the growth
   window (now) and along the whole window's line (before; each ramp replayed again with
   ``safety.LINEAR_SIGMA = inf``), side by side, and whether their advisories are identical.
4. Buffeting: hours of buffeting (11 modes, 0.5 % damping, N mm rms per mode) + traffic +
   heavy vehicles + spikes + drift + noise (the estimator tests' stream, 2 sensors at 10 Hz)
   through the whole pipeline, per level and seed: restrictions, founded and unfounded by issue
   21's rule from the TRUE modal envelopes (scenarios.truth.CrossingOracle), false VIV events;
   with ``--reference REV`` the same streams through that revision's pipeline, side by side.
   4b (``--starts N``): N starts inside that stream per level (180 s each, seeds 1..N), the
   same oracle: the first fits after a start (15 s supports) cannot resolve 0.496 from 0.557 Hz.
5. The real Bergsoysund recording (../shared/data) through the pipeline: levels published.
6. Comfort of every component together, and over a crossing (issue 21): two and three steady
   modes under their own comfort amplitudes, alone and together; an amplitude-modulated lock-in.

    .venv/bin/python bench/bench_decision.py            # full run (24 h x 3 seeds x 4 levels: hours)
    .venv/bin/python bench/bench_decision.py --quick    # 2 h streams, one seed
    .venv/bin/python bench/bench_decision.py --ramps -v # sections 1 and 3, every update
    .venv/bin/python bench/bench_decision.py --buffeting --hours 8 --reference a434cac
    .venv/bin/python bench/bench_decision.py --starts 40 --levels 0.010 0.012 --reference main
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# (a child of --reference imports that revision's vivride_ros, before anything imports this one's)
sys.path.insert(0, sys.argv[2] if len(sys.argv) > 2 and sys.argv[1] == "--child" else str(ROOT))

from vivride_ros.blas import single_thread_blas  # noqa: E402

single_thread_blas()  # one BLAS thread, as the `vivride` command line; before numpy loads
import numpy as np  # noqa: E402

from vivride_ros import safety  # noqa: E402
from vivride_ros.commands.synth import level_rule_for  # noqa: E402
from vivride_ros.replay import replay  # noqa: E402
from vivride_ros.runtime import build_pipeline  # noqa: E402
from vivride_ros.scenarios.library import make_scenario  # noqa: E402
from vivride_ros.scenarios.truth import (  # noqa: E402
    comfort_restriction_amplitude_m,
    first_crossing_s,
    timeline,
)
from vivride_ros.scenarios.writer import write_scenario  # noqa: E402
from vivride_ros.settings import load_node_yaml  # noqa: E402

RAMPS = (("slow", 600.0), ("medium", 120.0), ("fast", 30.0))
#: Time stamp of every recording's first sample, s (truth times are relative to it).
T0 = 1_767_225_600.0


def first_change(res, t0: float, levels: set[str]) -> float:  # noqa: ANN001
    return next((c.t - t0 for c in res.changes if c.level in levels), math.nan)


def run_scenario(tmp: Path, name: str, settings, **params):  # noqa: ANN001, ANN201
    sc = make_scenario(name, level_rule=level_rule_for(settings), **params)
    bag = tmp / f"{name}_{abs(hash(tuple(sorted(params.items())))) % 10**8}.mcap"
    write_scenario(sc, bag, start_unix_s=T0)
    t = time.perf_counter()
    res = replay(bag, settings)
    return sc, res, time.perf_counter() - t


def ramps(tmp: Path, settings) -> None:  # noqa: ANN001
    print("\n## 1. Lag from the true crossing to the advisory (0.328 Hz, 0 -> 0.25 m linear; "
          "negative: a lead)")
    rt = build_pipeline(settings)
    cfg = rt.pipeline.config.advisory
    print(f"{'ramp':>8} {'grow s':>6} | {'comfort A m':>11} {'true s':>7} {'>=SPEED_LIMIT':>13} "
          f"{'lag s':>6} | {'closure m':>9} {'true s':>7} {'CLOSURE':>8} {'lag s':>6} "
          f"{'A/limit':>7} | {'x real time':>11}")
    worst = {}
    for label, grow in RAMPS:
        sc, res, wall = run_scenario(tmp, "growing_lockin", settings, grow_s=grow, quiet_s=120.0,
                                     hold_s=60.0)
        t_true, f_true, a_true = timeline(sc.truth)
        f0 = float(np.nanmax(f_true))
        a_comfort = comfort_restriction_amplitude_m(rt.pipeline.comfort, f0, cfg.vehicles,
                                                    cfg.speeds_kmh(), cfg.ovtv_limit,
                                                    cfg.msi_limit_percent)
        a_close = cfg.closure_coefficient_m_hz / f0
        t_comfort = first_crossing_s(t_true, a_true, a_comfort)
        t_close = first_crossing_s(t_true, a_true, a_close)
        t_sl = first_change(res, T0, {"SPEED_LIMIT", "CLOSURE"})
        t_cl = first_change(res, T0, {"CLOSURE"})
        a_at = float(np.interp(t_cl, t_true, a_true)) / a_close if math.isfinite(t_cl) else math.nan
        dur = res.end_s - res.start_s
        print(f"{label:>8} {grow:6.0f} | {a_comfort:11.4f} {t_comfort:7.1f} {t_sl:13.1f} "
              f"{t_sl - t_comfort:6.1f} | {a_close:9.4f} {t_close:7.1f} {t_cl:8.1f} "
              f"{t_cl - t_close:6.1f} {a_at:7.2f} | {dur / wall:11.0f}")
        worst[label] = (t_sl - t_comfort, t_cl - t_close)
        # the same ramp with the nominal forecast along the whole window's line (the rule before
        # the forecast looked for the linear part; the advisories are the same, by construction)
        linear_sigma, safety.LINEAR_SIGMA = safety.LINEAR_SIGMA, math.inf
        try:
            _, before, _ = run_scenario(tmp, "growing_lockin", settings, grow_s=grow,
                                        quiet_s=120.0, hold_s=60.0)
        finally:
            safety.LINEAR_SIGMA = linear_sigma
        same = ([(c.t, c.level, c.reason) for c in before.changes]
                == [(c.t, c.level, c.reason) for c in res.changes])
        forecast(sc, {"whole window (before)": before, "linear part (now)": res}, rt, label,
                 same)
    ok = all(v[0] <= 10 and v[1] <= 10 for k, v in worst.items() if k != "fast")
    print(f"goal (<= 10 s on ramps >= 60 s): {'met' if ok else 'MISSED'}")


_FORECAST: list[str] = []
VERBOSE = False


def _forecast_errors(sc, res, a_close: float) -> list[tuple[float, float, float, float]]:  # noqa: ANN001
    """(time s, true time to closure s, predicted s, relative error) per full update with the
    true amplitude in (A_c/2, A_c) and a true time to closure of at least 5 s."""
    t_true, _, a_true = timeline(sc.truth)
    g = float(np.nanmax(np.gradient(a_true, t_true)))
    errs = []
    for out in res.outputs:
        if not out.full_update:
            continue
        t = out.data_time_s - T0
        a = float(np.interp(t, t_true, a_true))
        if not a_close / 2 < a < a_close:
            continue
        ttc_true = (a_close - a) / g
        st = max(out.components, key=lambda c: c.now.amplitude_m, default=None)
        if st is None or ttc_true < 5.0:
            continue
        pred = st.time_to_closure_s
        errs.append((t, ttc_true, pred, (pred - ttc_true) / ttc_true if math.isfinite(pred) else math.nan))
    return errs


def forecast(sc, runs: dict, rt, label: str, same_levels: bool) -> None:  # noqa: ANN001
    """Section 3's lines for one ramp: per rule (``runs``: name -> replay result of the same
    recording), the error statistics, then the updates side by side."""
    _, f_true, _ = timeline(sc.truth)
    a_close = rt.pipeline.config.advisory.closure_coefficient_m_hz / float(np.nanmax(f_true))
    table = {name: _forecast_errors(sc, res, a_close) for name, res in runs.items()}
    for name, errs in table.items():
        if not errs:
            continue
        e = np.array([x[3] for x in errs])
        fin = e[np.isfinite(e)]
        far = np.array([x[3] for x in errs if x[1] >= 15.0 and math.isfinite(x[3])])
        _FORECAST.append(f"{label:>8} {name:>21}: {len(errs):3d} updates with A in (A_c/2, A_c) "
                         f"and true TTC >= 5 s; forecast NaN in {int(np.sum(~np.isfinite(e)))}; "
                         f"|error| median {100 * np.median(np.abs(fin)) if fin.size else math.nan:.1f} %, "
                         f"max {100 * np.max(np.abs(fin)) if fin.size else math.nan:.1f} %; "
                         f"with true TTC >= 15 s max "
                         f"{100 * np.max(np.abs(far)) if far.size else math.nan:.1f} % (goal 20 %)")
    _FORECAST.append(f"{label:>8} advisories of the two rules identical: {same_levels}")
    rows = {}
    for k, (name, errs) in enumerate(table.items()):
        for t, tt, pr, er in errs:
            rows.setdefault(round(t, 1), [tt, [(math.nan, math.nan)] * len(table)])[1][k] = (pr, er)
    keys = sorted(rows)
    if not keys:
        return
    _FORECAST.append(f"{'':>11}{'t s':>8} {'true s':>7} | " + " | ".join(
        f"{name:>21}" for name in table))
    for t in (keys if VERBOSE else keys[:: max(1, len(keys) // 6)]):
        tt, preds = rows[t]
        _FORECAST.append(f"{'':>11}{t:8.1f} {tt:7.1f} | " + " | ".join(
            f"{pr:8.1f} s ({100 * er:+6.1f} %)" for pr, er in preds))


def cold_start(tmp: Path, settings) -> None:  # noqa: ANN001
    print("\n## 2. Cold start inside a 0.20 m event at 0.381 Hz (closure amplitude 0.105 m)")
    sc, res, _ = run_scenario(tmp, "cold_start_event", settings)
    start = T0
    first = res.changes[0] if res.changes else None
    normal = [c for c in res.changes if c.level == "NORMAL"]
    if first is None:
        print("  no advisory published")
    else:
        print(f"  first advisory {first.level} at {first.t - start:.1f} s after the first sample "
              f"(goal: CLOSURE within 30 s): {first.reason}")
    print(f"  NORMAL published: {len(normal)} time(s) (goal: never)")


FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
XS = [425.0, 850.0]


def buffeting_events(code_root: str | None, hours: float, sigma: float, seed: int) -> dict:
    """The estimator tests' stream (deck_ambient: 11 modes, 0.5 % damping, traffic, heavy
    vehicles, spikes, drift, noise; 2 sensors at 425/850 m of 1700 m, 10 Hz) through the
    pipeline of this tree (``code_root`` None) or of another (a child process importing it):
    every advisory change to a restriction (time s, level, band), false VIV events, CPU s."""
    if code_root is not None:
        out = subprocess.run([sys.executable, __file__, "--child", code_root, str(hours),
                              str(sigma), str(seed)], capture_output=True, text=True)
        if out.returncode:
            raise RuntimeError(out.stderr[-2000:])
        return json.loads(out.stdout.strip().splitlines()[-1])
    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.estimation.simulate import deck_ambient
    from vivride_ros.runtime import make_comfort_evaluator

    settings = load_node_yaml()
    cfg = settings.advisory_config(1650.0)
    comfort = make_comfort_evaluator("table", "A", load_bridge(), None, tuple(settings["vehicles"]))
    fs, n = 10.0, int(hours * 3600 * 10.0)
    sig = deck_ambient(np.random.default_rng(seed), n, fs, XS, 1700.0, FREQS, sigma)
    events, viv, prev = [], 0, False
    cpu = time.process_time()
    for _, ts, out in stream_outputs(sig, fs, settings, cfg, comfort):
        viv += out.is_viv and not prev
        prev = out.is_viv
        a = out.advisory
        if out.advisory_changed and a is not None and a.level.name != "NORMAL":
            events.append((ts, a.level.name, a.min_speed_kmh, a.max_speed_kmh, a.reason))
    return {"events": events, "viv": int(viv), "cpu_s": time.process_time() - cpu}


def stream_outputs(sig, fs: float, settings, cfg, comfort):  # noqa: ANN001, ANN201
    """(pipeline, step time s, PipelineOutput) of every step of the buffeting stream ``sig`` (one
    acceleration series per sensor at ``XS``, ``fs`` Hz, 1-s blocks) through a pipeline of
    ``settings`` with the advisory config ``cfg`` and the comfort evaluator ``comfort``."""
    from vivride_ros.estimation import SensorConfig
    from vivride_ros.estimation.simulate import sine_modes
    from vivride_ros.pipeline import Pipeline, PipelineConfig, StepSchedule

    sensors = [SensorConfig(f"s{i}", x, ("z",), fs) for i, x in enumerate(XS)]
    pipe = Pipeline(sensors, comfort, PipelineConfig(advisory=cfg),
                    tracker_params=settings.tracker, modes=sine_modes(FREQS, 1700.0))
    sched = StepSchedule(settings["safety_period_s"])
    nb = int(fs)
    for i in range(0, len(sig[0]), nb):
        t = i / fs
        for s, a in zip(sensors, sig):
            pipe.add_block(s.id, t, fs, a[i:i + nb])
        for ts in sched.advance(t + (nb - 1) / fs):
            out = pipe.tick(ts)
            if out is not None:
                yield pipe, ts, out


def _judging(reference: str | None, tmp: Path):  # noqa: ANN202
    """(advisory config, the shipped comfort table, the trees to run: this one and
    ``reference``'s, extracted under ``tmp``) of sections 4 and 4b."""
    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.runtime import make_comfort_evaluator

    settings = load_node_yaml()
    cfg = settings.advisory_config(1650.0)
    comfort = make_comfort_evaluator("table", "A", load_bridge(), None, tuple(settings["vehicles"]))
    trees: list[tuple[str, str | None]] = [("this tree", None)]
    if reference:
        from bench_worker import reference_tree

        trees.append((reference, str(reference_tree(reference, tmp))))
    return cfg, comfort, trees


def false_alarms(hours: float, sigmas: list[float], seeds: list[int], reference: str | None,
                 tmp: Path) -> None:
    from vivride_ros.estimation.simulate import deck_ambient_truth
    from vivride_ros.scenarios.truth import CrossingOracle

    cfg, comfort, trees = _judging(reference, tmp)
    print(f"\n## 4. Buffeting over {hours:g} h per level and seed (the estimator tests' stream, 2 "
          "sensors at 10 Hz: 11 modes at N mm rms each, traffic, heavy vehicles, spikes, drift)")
    print("Oracle (issue 21), from the TRUE modal envelopes and the comfort model at the true "
          "frequencies: a SPEED_LIMIT is founded when some speed it rules out is founded: some "
          "mode's sqrt(mean A^2) over the crossing window [t - L/v, t] reaches 90 % of its comfort "
          "amplitude for v ('per mode'), or the modes together, each at that amplitude / 0.9, "
          "restrict v by the model ('joint'); a CLOSURE when some mode's true amplitude reaches 90 % "
          "of 0.04/f (or comfort at every speed). 'closures' counts CLOSUREs the closure rule does "
          "not found; 'at start': unfounded ones within the first crossing time (148.5 s), where "
          "no history exists and the equivalent is the amplitude of now.")
    print(f"{'tree':>10} {'rms m':>6} {'seed':>5} {'restrictions':>12} {'founded':>7} "
          f"{'unfounded':>9} {'(joint)':>7} {'at start':>8} {'closures':>8} {'false VIV':>9} "
          f"{'x real time':>11}  unfounded by cause")
    start_s = float(cfg.crossing_times_s().max())
    for sigma in sigmas:
        for seed in seeds:
            fs, n = 10.0, int(hours * 3600 * 10.0)
            _, env = deck_ambient_truth(np.random.default_rng(seed), n, fs, XS, 1700.0, FREQS, sigma)
            oracle = CrossingOracle(env, fs, FREQS, comfort, cfg)
            for label, root in trees:
                r = buffeting_events(root, hours, sigma, seed)
                per_mode = joint = bad_close = at_start = 0
                causes: dict[str, int] = {}
                for t, level, lo, hi, reason in r["events"]:
                    lo = math.nan if lo is None else lo
                    hi = math.nan if hi is None else hi
                    pm, jt = oracle.judge(level, lo, hi, t)
                    per_mode += pm
                    joint += jt
                    bad_close += level == "CLOSURE" and not oracle.closure_founded(t)
                    # unfounded within one crossing time of the start: no history yet, the
                    # equivalent is the amplitude of now (no NORMAL without evidence)
                    at_start += not pm and t < start_s
                    if not pm:
                        cause = unfounded_cause(t, reason, start_s)
                        causes[cause] = causes.get(cause, 0) + 1
                    if VERBOSE:
                        print(f"{'':>24}{t:8.0f} s {level:11s} {lo:4.0f}-{hi:<4.0f} founded "
                              f"{pm}/{jt}: {reason}")
                k = len(r["events"])
                print(f"{label:>10} {sigma:6.3f} {seed:5d} {k:12d} {per_mode:7d} {k - per_mode:9d} "
                      f"{k - joint:7d} {at_start:8d} {bad_close:8d} {r['viv']:9d} "
                      f"{hours * 3600 / r['cpu_s']:11.0f}  "
                      + ", ".join(f"{c} {n}" for c, n in sorted(causes.items())))


#: A start's stream, h: 180 s (the first full window at 81 s, the first crossing time 148.5 s)
START_HOURS = 0.05


def starts(sigmas: list[float], n_seeds: int, reference: str | None, tmp: Path) -> None:
    """Section 4b: ``n_seeds`` starts inside the buffeting stream per level (180 s each, seeds
    1..n), every restriction judged by the truth (issue 21's oracle, as section 4)."""
    from vivride_ros.estimation.simulate import deck_ambient_truth
    from vivride_ros.scenarios.truth import CrossingOracle

    cfg, comfort, trees = _judging(reference, tmp)
    print(f"\n## 4b. {n_seeds} starts inside the buffeting stream per level (180 s each, seeds "
          f"1-{n_seeds}; oracle as section 4)")
    print(f"{'tree':>10} {'rms m':>6} {'restrictions':>12} {'unfounded':>9} {'starts with one':>15} "
          f"{'closures':>8}  first unfounded (s)")
    n = int(START_HOURS * 3600 * 10.0)
    for sigma in sigmas:
        oracles = {}
        for seed in range(1, n_seeds + 1):
            _, env = deck_ambient_truth(np.random.default_rng(seed), n, 10.0, XS, 1700.0, FREQS, sigma)
            oracles[seed] = CrossingOracle(env, 10.0, FREQS, comfort, cfg)
        for label, root in trees:
            k = bad = seeds_bad = bad_close = 0
            first = []
            for seed, oracle in oracles.items():
                r = buffeting_events(root, START_HOURS, sigma, seed)
                u = [t for t, level, lo, hi, _ in r["events"] if not oracle.judge(
                    level, math.nan if lo is None else lo, math.nan if hi is None else hi, t)[0]]
                bad_close += sum(level == "CLOSURE" and not oracle.closure_founded(t)
                                 for t, level, *_ in r["events"])
                k += len(r["events"])
                bad += len(u)
                seeds_bad += bool(u)
                first += u[:1]
            print(f"{label:>10} {sigma:6.3f} {k:12d} {bad:9d} {seeds_bad:15d} {bad_close:8d}  "
                  + " ".join(f"{t:.0f}" for t in sorted(first)))


def unfounded_cause(t_s: float, reason: str, start_s: float) -> str:
    """The cause of an unfounded restriction, from its time and reason (issue 21's causes):
    'start' within the first crossing time (a short history), 'VIV' a component classified as
    VIV, 'growth' one judged sustained by its growth ('growing ... not yet classified'),
    'joint' several components together over the crossing, 'single' one component's
    equivalent over the crossing, 'other' anything else (closure, coverage, unmodelled)."""
    if t_s < start_s:
        return "start"
    if re.search(r"\bVIV \d", reason):
        return "VIV"
    if "growing" in reason:
        return "growth"
    if "together" in reason:
        return "joint"
    if "equivalent over" in reason:
        return "single"
    return "other"


def _child(code_root: str, hours: str, sigma: str, seed: str) -> None:
    sys.path.insert(0, code_root)
    import vivride_ros as v  # noqa: F401

    assert Path(v.__file__).resolve().is_relative_to(Path(code_root).resolve())
    print(json.dumps(buffeting_events(None, float(hours), float(sigma), int(seed))))


def bergsoysund(tmp: Path) -> None:
    from vivride_ros.scenarios.synth import load_bergsoysund

    path = ROOT.parent / "shared" / "data" / "bergsoysund_2014-11-16_ambient_10hz.npz"
    print("\n## 5. The real Bergsoysund ambient recording through the pipeline")
    if not path.exists():
        print(f"  not found: {path}")
        return
    rec = load_bergsoysund(path)
    bag = tmp / "bergsoysund.mcap"
    write_scenario(rec, bag, block_s=1.0)
    sensors = tmp / "berg_sensors.yaml"
    sensors.write_text("sensors:\n" + "".join(
        f"  - {{id: '{s}', x_m: {x:.2f}, axes: [z]}}\n" for s, x in zip(rec.sensor_ids, rec.x_m)))
    res = replay(bag, load_node_yaml(None, {"sensors_file": str(sensors)}))
    worst = max((c.criticality for o in res.outputs for c in o.components), default=0.0)
    print(f"  advisories: {' -> '.join(c.level for c in res.changes)}; largest A+2s / limit "
          f"{worst:.3f}")


def _print_forecasts() -> None:
    print("\n## 3. Forecast: predicted vs true time to closure, A in (A_c/2, A_c); the nominal "
          "forecast along the whole window's line (before) and along its linear part (now), "
          "the same recording")
    print("\n".join(_FORECAST))


def crossing(tmp: Path, settings) -> None:  # noqa: ANN001
    """Section 6: comfort of every component together, and over a crossing."""
    from vivride_ros.scenarios.truth import (component_amplitudes, equivalent_envelope_m,
                                             joint_crossing_scale, restricts_jointly)

    rt = build_pipeline(settings)
    cfg = rt.pipeline.config.advisory

    def a_comfort(f: float) -> float:
        return comfort_restriction_amplitude_m(rt.pipeline.comfort, f, cfg.vehicles,
                                               cfg.speeds_kmh(), cfg.ovtv_limit, cfg.msi_limit_percent)

    print("\n## 6. Comfort of every component together, and over a crossing (issue 21)")
    print("Steady modes, each ramped in over 60 s (after 100 s quiet) to a fraction of its own "
          "comfort amplitude, alone and together; the true joint crossing from the comfort model's "
          "parts at the true amplitudes; the joint truth checked by its deterministic evaluation. "
          "Columns: first restriction, its lag from the true joint crossing, first CLOSURE.")
    no_forecast = load_node_yaml(None, {"forecast_persist_s": 600.0})
    for freqs, frac in (((0.276, 0.381), 0.8), ((0.197, 0.276, 0.381), 0.62)):
        amps = [frac * a_comfort(f) for f in freqs]
        tones = list(zip(freqs, amps))
        t_joint = 100.0 + 60.0 * joint_crossing_scale(rt.pipeline.comfort, cfg, tones)
        print(f"  {' + '.join(f'{f:g} Hz x {a:.4f} m' for f, a in tones)}: jointly over by the "
              f"deterministic model {restricts_jointly(tones, cfg)}, alone "
              f"{[restricts_jointly([t], cfg) for t in tones]}; true joint crossing {t_joint:.1f} s")
        for label, st in (("forecast off", no_forecast), ("defaults", settings)):
            for which in [tones] + [[t] for t in tones]:
                sc, res, _ = run_scenario(tmp, "steady_modes", st, fs_hz=10.0,
                                          frequencies_hz=tuple(f for f, _ in which),
                                          amplitudes_m=tuple(a for _, a in which),
                                          quiet_s=100.0, ramp_s=60.0, duration_s=300.0)
                t_r = first_change(res, T0, {"SPEED_LIMIT", "CLOSURE"})
                t_c = first_change(res, T0, {"CLOSURE"})
                lag = t_r - t_joint if len(which) > 1 else math.nan
                print(f"    {label:>12} {'+'.join(f'{f:g}' for f, _ in which):>18}: restricted "
                      f"{t_r:6.1f} s (lag {lag:5.1f} s), CLOSURE {t_c:6.1f} s")
    print("Amplitude-modulated lock-in, 0.328 Hz, envelope 0.05-0.2 m with a 90 s period (the "
          "mean square's equivalent 0.136 m > comfort 0.103 m; 0.2 m > closure 0.122 m):")
    sc, res, _ = run_scenario(tmp, "beating_lockin", settings, fs_hz=10.0)
    t = np.arange(0.0, sc.truth["duration_s"], 0.1)
    (f0,), (a,) = component_amplitudes(sc.truth, t)
    eq40 = equivalent_envelope_m(a, 0.1, cfg.crossing_times_s()[0])
    a_c40 = comfort_restriction_amplitude_m(rt.pipeline.comfort, f0, cfg.vehicles, np.array([40.0]),
                                            cfg.ovtv_limit, cfg.msi_limit_percent)
    fresh = [(o.time_s - T0, o.decision) for o in res.outputs if o.decision is not None]

    def founded(pairs):  # noqa: ANN001, ANN202
        return [(tt, d) for tt, d in pairs if tt >= 90.0 + 148.5
                and eq40[min(int(tt * 10), a.size - 1)] >= a_c40 / 0.9]

    def met(pairs) -> int:  # noqa: ANN001
        return sum(d.level.name != "NORMAL" and not d.min_speed_kmh <= 40.0 for _, d in pairs)

    # the advisory in force (the hold keeps a restriction between the envelope's peaks), and
    # each step's own decision
    advised = founded([(o.time_s - T0, o.advisory) for o in res.outputs if o.advisory is not None])
    decided = founded(fresh)
    ups = t[1:][(a[1:] > 0.04 / f0) & (a[:-1] <= 0.04 / f0)]
    lags = [min((tt - tc for tt, d in fresh if tt >= tc and d.level.name == "CLOSURE"),
                default=math.nan) for tc in ups]
    print(f"  steps where the true mean square founds the 40 km/h restriction: advisory in force "
          f"{len(advised)}, restricted in {met(advised)}; decisions {len(decided)}, restricting in "
          f"{met(decided)}; true passings of 0.04/f: {len(ups)}, the decision CLOSURE after "
          f"{', '.join(f'{x:.1f}' for x in lags)} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="2 h buffeting streams, one seed")
    ap.add_argument("--ramps", action="store_true",
                    help="sections 1 and 3 only (the ramps' lags and forecasts; ~1 min)")
    ap.add_argument("--buffeting", action="store_true", help="section 4 only")
    ap.add_argument("--crossing", action="store_true", help="section 6 only")
    ap.add_argument("--starts", type=int, default=0, metavar="N",
                    help="section 4b only: N starts inside the buffeting stream per level")
    ap.add_argument("--hours", type=float, default=None, help="buffeting hours per level and seed")
    ap.add_argument("--levels", type=float, nargs="+", default=[0.008, 0.010, 0.012, 0.015],
                    metavar="M", help="buffeting rms per mode, m (default 8, 10, 12, 15 mm)")
    ap.add_argument("--seeds", type=int, nargs="+", default=None,
                    help="buffeting seeds (default 11 12 13; --quick 11)")
    ap.add_argument("--reference", default=None, metavar="REV",
                    help="also run section 4 on the vivride_ros of git revision REV, same streams")
    ap.add_argument("-v", "--verbose", action="store_true",
                    help="every update of the forecast table, every restriction of section 4")
    ap.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(*args.child)
        return 0
    global VERBOSE
    VERBOSE = args.verbose
    settings = load_node_yaml()
    hours = args.hours if args.hours is not None else (2.0 if args.quick else 24.0)
    seeds = args.seeds or ([11] if args.quick else [11, 12, 13])
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if args.starts:
            starts(args.levels, args.starts, args.reference, tmp)
            return 0
        if args.buffeting or args.crossing:
            if args.buffeting:
                false_alarms(hours, args.levels, seeds, args.reference, tmp)
            if args.crossing:
                crossing(tmp, settings)
            return 0
        ramps(tmp, settings)
        if args.ramps:
            _print_forecasts()
            return 0
        cold_start(tmp, settings)
        _print_forecasts()
        false_alarms(hours, args.levels, seeds, args.reference, tmp)
        crossing(tmp, settings)
        bergsoysund(tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
