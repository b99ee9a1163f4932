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
4. No false alarms: hours of buffeting (11 modes, 0.5 % damping, N mm rms per mode) + traffic +
   heavy vehicles + spikes + drift + noise (the estimator tests' stream, 2 sensors at 10 Hz)
   through the whole pipeline: false VIV events and non-NORMAL advisories per buffeting level.
5. The real Bergsoysund recording (../shared/data) through the pipeline: levels published.

    .venv/bin/python bench/bench_decision.py            # full run (24 h streams; ~20 min)
    .venv/bin/python bench/bench_decision.py --quick    # 2 h streams
    .venv/bin/python bench/bench_decision.py --ramps -v # sections 1 and 3, every update
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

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


def _buffeting_stream(hours: float, sigma: float, seed: int):  # noqa: ANN202
    """The estimator tests' stream (deck_ambient: 11 modes, 0.5 % damping, traffic, heavy
    vehicles, spikes, drift, noise; 2 sensors at 425/850 m of 1700 m, 10 Hz) and the TRUE
    displacement envelope of each mode at its antinode (the same random draws, Hilbert
    transform of the noise-free modal displacement)."""
    from scipy.signal import hilbert

    from vivride_ros.estimation.simulate import deck_ambient, sdof_random_accel

    fs, n = 10.0, int(hours * 3600 * 10.0)
    sig = deck_ambient(np.random.default_rng(seed), n, fs, [425.0, 850.0], 1700.0, FREQS, sigma)
    rng = np.random.default_rng(seed)  # deck_ambient draws the modal responses first
    w = 2 * np.pi * np.fft.rfftfreq(n, 1.0 / fs)
    w[0] = np.inf
    env = []
    for f in FREQS:
        acc = sdof_random_accel(rng, n, fs, f, 0.005, sigma)
        disp = np.fft.irfft(np.fft.rfft(acc) / -(w**2), n)
        env.append(np.abs(hilbert(disp)))
    return fs, sig, np.array(env)


FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]


def false_alarms(hours: float, sigmas: list[float]) -> None:
    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.estimation import SensorConfig
    from vivride_ros.estimation.simulate import sine_modes
    from vivride_ros.pipeline import Pipeline, PipelineConfig, StepSchedule
    from vivride_ros.runtime import make_comfort_evaluator

    settings = load_node_yaml()
    cfg = settings.advisory_config(1650.0)
    comfort = make_comfort_evaluator("table", "A", load_bridge(), None, tuple(settings["vehicles"]))
    limits = []
    for f in FREQS:
        c = comfort_restriction_amplitude_m(comfort, f, cfg.vehicles, cfg.speeds_kmh(),
                                            cfg.ovtv_limit, cfg.msi_limit_percent,
                                            upper_m=cfg.closure_coefficient_m_hz / f)
        limits.append(min(c, cfg.closure_coefficient_m_hz / f) if math.isfinite(c)
                      else cfg.closure_coefficient_m_hz / f)
    limits = np.array(limits)
    print(f"\n## 4. False alarms over {hours:g} h of buffeting + traffic + faults (the estimator "
          "tests' stream, 2 sensors at 10 Hz) through the pipeline")
    print("Oracle: the TRUE modal envelopes against each mode's smallest limit (comfort model at "
          "its frequency, or 0.04/f): a restriction is founded when some mode's true envelope "
          "reached 90 % of its limit within 60 s before it.")
    print(f"{'rms/mode m':>10} {'seed':>5} {'false VIV':>9} {'restrictions':>12} {'unfounded':>9} "
          f"{'true env>limit s':>16} {'max env/limit':>13} {'max A+2s/limit':>14} {'x real time':>11}")
    runs = [(0.006, 2026)] + [(s, 11) for s in sigmas]
    for sigma, seed in runs:
        fs, sig, env = _buffeting_stream(hours, sigma, seed)
        ratio = env / limits[:, None]
        worst_true = ratio.max(axis=0)  # per sample
        sensors = [SensorConfig(f"s{i}", x, ("z",), fs) for i, x in enumerate((425.0, 850.0))]
        pipe = Pipeline(sensors, comfort, PipelineConfig(advisory=cfg),
                        tracker_params=settings.tracker, modes=sine_modes(FREQS, 1700.0))
        sched = StepSchedule(settings["safety_period_s"])
        events, restrict, unfounded, prev, worst = 0, 0, 0, False, 0.0
        n, nb = sig[0].size, int(fs)
        t1 = time.perf_counter()
        for i in range(0, n, nb):
            t = i / fs
            for s, a in zip(sensors, sig):
                pipe.add_block(s.id, t, fs, a[i:i + nb])
            for ts in sched.advance(t + (nb - 1) / fs):
                out = pipe.tick(ts)
                if out is None:
                    continue
                if out.is_viv and not prev:
                    events += 1
                prev = out.is_viv
                if (out.advisory_changed and out.advisory is not None
                        and out.advisory.level.name != "NORMAL"):
                    restrict += 1
                    k = int(ts * fs)
                    if worst_true[max(k - int(60 * fs), 0):k + 1].max(initial=0.0) < 0.9:
                        unfounded += 1
                worst = max([worst] + [c.criticality for c in out.components])
        wall = time.perf_counter() - t1
        print(f"{sigma:10.3f} {seed:5d} {events:9d} {restrict:12d} {unfounded:9d} "
              f"{np.sum(worst_true > 1.0) / fs:16.0f} {worst_true.max():13.2f} {worst:14.2f} "
              f"{hours * 3600 / wall:11.0f}")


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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="2 h false-alarm streams")
    ap.add_argument("--ramps", action="store_true",
                    help="sections 1 and 3 only (the ramps' lags and forecasts; ~1 min)")
    ap.add_argument("-v", "--verbose", action="store_true",
                    help="every update of the forecast table, not every sixth")
    args = ap.parse_args()
    global VERBOSE
    VERBOSE = args.verbose
    settings = load_node_yaml()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        ramps(tmp, settings)
        if args.ramps:
            _print_forecasts()
            return 0
        cold_start(tmp, settings)
        _print_forecasts()
        false_alarms(2.0 if args.quick else 24.0, [0.004, 0.006, 0.008, 0.010, 0.012])
        bergsoysund(tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
