"""Benchmark of issue 20 part C: saturation, motion the model does not cover, the mode-shape
fallback bound. Every case is a synthetic recording with its truth sidecar, replayed through the
node's pipeline (``vivride replay``'s path) on the shipped layout (four sensors, one Imu or
AccelerationBlock stream per sensor) unless said otherwise; the oracle is the truth (the true
antinode amplitude against 0.04/f at the true frequency), never the estimator.

Per case it prints: the true crossing of the closure amplitude, the first CLOSURE and its delay,
the time the advisory was NORMAL (or silent after the first 30 s) while the truth exceeded 0.04/f,
the time it was less restrictive than CLOSURE there, and what /diagnostics said.

    .venv/bin/python bench/bench_coverage.py            # every case (~5 min on a quiet machine)
    .venv/bin/python bench/bench_coverage.py --comfort  # also the comfort model beyond 1 Hz (slow)
    .venv/bin/python bench/bench_coverage.py --only sat_cold u12
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from vivride_ros.commands.synth import level_rule_for
from vivride_ros.replay import replay
from vivride_ros.scenarios.library import default_sensors, growing_lockin
from vivride_ros.scenarios.model_faults import FE_SENSORS, fe_bridge_yaml
from vivride_ros.scenarios.synth import (
    ACCELERATION_BLOCK,
    IMU,
    Saturation,
    SinusoidalMode,
    VivComponent,
    default_bridge_modes,
    synthesize,
)
from vivride_ros.scenarios.truth import first_crossing_s, mode_envelope_m, timeline
from vivride_ros.scenarios.writer import write_scenario, write_sensors_file
from vivride_ros.settings import load_node_yaml

T0 = 1_767_225_600.0
CLIP_MS2 = 0.4


def _record(d: Path, name: str, res) -> Path:  # noqa: ANN001
    bag = d / f"{name}.mcap"
    write_scenario(res, bag, start_unix_s=T0)
    return bag


def _judge(name: str, res, out, note: str = "") -> dict:  # noqa: ANN001
    """Truth against the advisory: crossing, first CLOSURE, NORMAL and under-restrictive time."""
    t, f, a = timeline(res.truth)
    f0 = float(np.nanmax(f))
    limit = 0.04 / f0
    t_cross = first_crossing_s(t, a, limit)
    closed = next((c.t - T0 for c in out.changes if c.level == "CLOSURE"), math.nan)
    normal = under = 0.0
    steps = [o for o in out.outputs if o.full_update]
    for o in steps:
        tt = o.time_s - T0
        if float(np.interp(tt, t, a)) <= limit or tt < 30.0:
            continue
        adv = o.advisory
        normal += 5.0 if adv is None or adv.level.name == "NORMAL" else 0.0
        under += 5.0 if adv is None or adv.level.name != "CLOSURE" else 0.0
    named = [v for v in (o.estimator_values.get("unmodelled", "") for o in steps) if v]
    sensors = sorted({f"{h.sensor_id}: {h.message}" for o in steps[-1:] for h in o.sensor_health
                      if h.level != "OK"})
    delay = closed - t_cross
    print(f"{name:14} f {f0:.3f} Hz, 0.04/f {limit:.4f} m, peak {a.max():.4f} m | crossing "
          f"{t_cross:6.1f} s, CLOSURE {closed:6.1f} s (delay {delay:+6.1f} s) | NORMAL over "
          f"0.04/f {normal:3.0f} s, under-restrictive {under:3.0f} s {note}")
    if named:
        print(f"{'':16}unmodelled on /diagnostics ({len(named)} updates), at the last: "
              f"{named[-1][:150]}")
    for s in sensors:
        print(f"{'':16}{s[:150]}")
    return {"delay_s": delay, "normal_s": normal, "under_s": under,
            "changes": [(round(c.t - T0, 1), c.level) for c in out.changes]}


def saturation_cases(d: Path, settings) -> None:  # noqa: ANN001
    rule = level_rule_for(settings)
    ids, x = default_sensors()
    v8 = default_bridge_modes()[7]
    a_cold = 1.5 * 0.04 / 0.328
    every = [Saturation(s, CLIP_MS2, "gravity") for s in ids]
    cold = synthesize(name="sat_cold", duration_s=240.0, sensor_ids=ids, x_m=x, fs_hz=20.0,
                      viv=[VivComponent(v8, [(0.0, a_cold), (240.0, a_cold)], [(0.0, 0.328)])],
                      include_gravity=True, message_type=IMU, faults=every, seed=3,
                      level_rule=rule)
    out = replay(_record(d, "sat_cold", cold), settings)
    first = out.changes[0] if out.changes else None
    _judge("sat_cold", cold, out, f"| first advisory {first.level if first else '-'} at "
                                  f"{(first.t - T0) if first else math.nan:.1f} s")
    grow = {}
    for label, faults in (("unclipped", []), ("one_clipped", [every[0]]), ("all_clipped", every)):
        res = growing_lockin(level_rule=rule, fs_hz=20.0, message_type=IMU, quiet_s=100.0,
                             grow_s=120.0, hold_s=60.0, extra={"faults": faults})
        grow[label] = _judge(f"grow_{label}", res, replay(_record(d, label, res), settings))
    def levels(changes):  # noqa: ANN001, ANN202 (each level and when it was first taken)
        out = []
        for t, lv in changes:
            if not out or out[-1][1] != lv:
                out.append((t, lv))
        return out

    a, b = levels(grow["unclipped"]["changes"]), levels(grow["one_clipped"]["changes"])
    same = [x[1] for x in a] == [x[1] for x in b] and all(
        abs(p[0] - q[0]) <= settings["update_period_s"] for p, q in zip(a, b))
    print(f"{'':16}one sensor clipped vs none: levels {[x[1] for x in b]} vs {[x[1] for x in a]}, "
          f"first taken at {[x[0] for x in b]} vs {[x[0] for x in a]} s: "
          f"{'the same (within one update)' if same else 'DIFFERENT'}; advisory changes "
          f"{len(grow['one_clipped']['changes'])} vs {len(grow['unclipped']['changes'])}")


def unmodelled_cases(d: Path, settings, only: set[str]) -> None:  # noqa: ANN001
    rule = level_rule_for(settings)
    ids, x = default_sensors()
    for key, f, half_waves in (("u12", 1.20, 25), ("u07", 0.70, 15), ("u102", 1.02, 21),
                               ("u105", 1.05, 21)):
        if only and key not in only:
            continue
        amp = 1.3 * 0.04 / f
        comp = VivComponent(SinusoidalMode(f, half_waves), [(60.0, 0.0), (180.0, amp),
                                                            (420.0, amp)], [(0.0, f)])
        res = synthesize(name=key, duration_s=420.0, sensor_ids=ids, x_m=x, fs_hz=50.0,
                         viv=[comp], seed=3, level_rule=rule, message_type=ACCELERATION_BLOCK)
        psi = np.abs(np.sin(half_waves * np.pi * x / 1650.0))
        _judge(key, res, replay(_record(d, key, res), settings),
               f"| |psi| at sensors {np.round(psi, 2).tolist()}")


def fallback_cases(d: Path, fs_hz: float = 50.0, hold_s: float = 120.0) -> None:
    """The growing lock-in (0 -> 0.25 m in 120 s, held) replayed against the finite-element
    bridge file that does not fit it (model_faults), at the FE case's three sensors and at a
    layout whose best sensor sees 0.86 of the antinode (there the old rule gave +26..+32 %)."""
    bridge = d / "fe.bridge.yaml"
    bridge.write_text(fe_bridge_yaml())
    rule = level_rule_for(load_node_yaml())
    for label, xs in (("FE sensors", FE_SENSORS["x_m"]), ("other layout", [260.0, 671.0, 893.0])):
        ids = [f"deck_{i + 1}" for i in range(len(xs))]
        res = growing_lockin(level_rule=rule, seed=6, hold_s=hold_s, fs_hz=fs_hz,
                             extra={"sensor_ids": ids, "x_m": xs})
        bag = _record(d, f"fe_{len(xs)}_{int(xs[0])}", res)
        sensors = write_sensors_file(res, d / f"fe_{int(xs[0])}.sensors.yaml")
        settings = load_node_yaml(None, {"sensors_file": str(sensors),
                                         "bridge_file": str(bridge), "comfort_method": "simulate"})
        t, _, a = timeline(res.truth)
        # the truth of the bound: the mode's whole motion (VIV and its own buffeting); the
        # sidecar's VIV amplitude alongside
        env = mode_envelope_m(res.truth, res.truth["viv"]["components"][0]["mode_frequency_hz"])
        te = np.arange(env.size) / res.fs_hz
        rows = []

        def on_step(o, t=t, a=a, te=te, env=env, rows=rows) -> None:  # noqa: ANN001
            tt = o.time_s - T0
            whole, viv = float(np.interp(tt, te, env)), float(np.interp(tt, t, a))
            dec = o.decision
            near = [c for c in o.components if abs(c.now.frequency_hz - 0.328) <= 0.01]
            if dec is None or whole < 0.05 or not near:
                return
            # the closure's conservative amplitude (issue 20's bound), and comfort's (main's)
            st = max(near, key=lambda c: c.conservative_for_closure_m)
            used, comfort = st.conservative_for_closure_m, st.conservative_m
            rows.append((tt, used / whole, "standing wave" in dec.reason, used / viv,
                         comfort / whole))

        replay(bag, settings, on_step=on_step)
        r = np.array(rows)
        held = r[r[:, 0] >= 240.0]
        growing = r[r[:, 0] < 240.0]
        psi = np.abs(np.sin(8 * np.pi * np.array(xs) / 1650.0))
        print(f"fallback {label:13} x {xs} (|psi| {np.round(psi, 3).tolist()}): amplitude used "
              f"(the closure's A + 2 sigma) / the mode's whole motion while growing {growing[:, 1].min():.3f}.."
              f"{growing[:, 1].max():.3f}, held {held[:, 1].min():.3f}..{held[:, 1].max():.3f} "
              f"(/ the VIV alone {growing[:, 3].min():.3f}..{growing[:, 3].max():.3f}, "
              f"{held[:, 3].min():.3f}..{held[:, 3].max():.3f}; comfort's A + 2 sigma / the "
              f"whole motion {growing[:, 4].min():.3f}..{growing[:, 4].max():.3f}, "
              f"{held[:, 4].min():.3f}..{held[:, 4].max():.3f}; {len(r)} decisions, "
              f"{int(r[:, 2].sum())} on the standing wave)")
        low = r[r[:, 1] < 1.0]
        if len(low):
            print("  below the whole motion at " + ", ".join(
                f"{x[0]:.1f} s ({x[1]:.4f})" for x in low))


def comfort_beyond() -> None:
    """The comfort model's restriction amplitude A_c(f) beyond its table's top (direct model,
    bisection) against comfort/beyond.py's rule: conservative where BEYOND_FACTOR * (f / f_max) ^
    BEYOND_EXPONENT * A_c(f) >= A_c(f_max)."""
    from vivride_ros.advisory import comfort_limit_amplitude_m
    from vivride_ros.comfort.beyond import BEYOND_EXPONENT, BEYOND_FACTOR
    from vivride_ros.comfort_cache import ComfortCache
    from vivride_ros.runtime import build_pipeline

    p = build_pipeline(load_node_yaml()).pipeline
    cfg = p.config.advisory
    raw = p.comfort.evaluate  # the model itself, without the rule beyond its range
    f_max = p.config.comfort_max_hz
    fn = ComfortCache(p.comfort)

    def direct(vehicle, speeds, f, amp):  # noqa: ANN001, ANN202
        c = raw(vehicle, speeds, f, amp)
        return c.ovtv, c.msi_percent

    ref = comfort_limit_amplitude_m(f_max, fn, cfg, upper_m=0.2, rel_tol=0.01)
    print(f"\ncomfort beyond the model's {f_max:g} Hz: A_c({f_max:g}) = {1e3 * ref:.2f} mm; rule "
          f"factor {BEYOND_FACTOR:g}, exponent {BEYOND_EXPONENT:g}")
    worst = math.inf
    for f in (1.05, 1.1, 1.2, 1.3, 1.4, 1.5, 1.7, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0):
        t0 = time.perf_counter()
        a_c = comfort_limit_amplitude_m(f, direct, cfg, upper_m=0.2, rel_tol=0.01)
        margin = BEYOND_FACTOR * (f / f_max) ** BEYOND_EXPONENT * a_c / ref
        worst = min(worst, margin)
        print(f"  {f:4.2f} Hz: A_c {1e3 * a_c:.2f} mm ({a_c * (2 * math.pi * f) ** 2:.3f} m/s^2), "
              f"the rule restricts at {1e3 * ref / (BEYOND_FACTOR * (f / f_max) ** BEYOND_EXPONENT):.2f}"
              f" mm: margin {margin:.2f} ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"  smallest margin {worst:.2f} ({'conservative' if worst >= 1 else 'NOT conservative'}"
          " at every frequency measured)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--comfort", action="store_true", help="also the comfort model beyond 1 Hz")
    ap.add_argument("--only", nargs="*", default=[], help="sat, u12, u07, u102, u105, fallback")
    ap.add_argument("--fallback-fs", type=float, default=50.0,
                    help="the fallback case's sample rate, Hz (20: 2.5x faster)")
    ap.add_argument("--fallback-hold", type=float, default=120.0,
                    help="the fallback case's hold after the growth, s")
    args = ap.parse_args()
    only = set(args.only)
    settings = load_node_yaml()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        if not only or "sat" in only:
            print("# Saturation: every sensor clipped at +-0.4 m/s^2 about gravity (Imu, 20 Hz)")
            saturation_cases(d, settings)
        if not only or only & {"u12", "u07", "u102", "u105"}:
            print("\n# Motion the model does not cover: lock-ins at 1.3x their closure amplitude "
                  "of modes the bridge file does not list")
            unmodelled_cases(d, settings, only)
        if not only or "fallback" in only:
            print("\n# The mode-shape fallback against the FE bridge file that does not fit")
            fallback_cases(d, args.fallback_fs, args.fallback_hold)
    if args.comfort:
        comfort_beyond()
    print("\n" + json.dumps({"note": "delays: CLOSURE minus the true crossing (cold start: minus "
                                     "the start); negative = before the truth crossed"}))


if __name__ == "__main__":
    main()
