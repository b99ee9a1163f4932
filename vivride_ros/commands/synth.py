"""`vivride synth`: make scenario recordings (MCAP + truth sidecar) for replay, play and tests."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..config import ConfigError
from .common import fail


def register(sub: argparse._SubParsersAction) -> None:
    from ..scenarios.library import scenario_names

    p = sub.add_parser(
        "synth", help="synthesize a deck-acceleration scenario recording (MCAP + truth JSON)",
        description=(
            "Write a scenario recording: deck vertical accelerations at the sensors (sum of bridge "
            "modes with their shapes, VIV lock-in, buffeting, traffic, sensor noise and faults) as "
            "vivride_msgs/AccelerationBlock (or sensor_msgs/Imu, or geometry_msgs/AccelStamped on "
            "one topic per sensor, /<id>/accel, which the sensors file must name) messages, plus "
            "BAG.truth.json with "
            "the true VIV frequency/amplitude over time and the expected advisory levels. "
            f"Scenarios: {', '.join(scenario_names(extra=True))} (--all writes the first "
            f"{len(scenario_names())}, the recordings shipped in bags/)."),
        epilog="Examples: `vivride synth single_mode_lockin --out bags/single_mode_lockin.mcap`; "
               "`vivride synth --config config/scenarios/example_event.yaml --out my.mcap`; "
               "`vivride synth --all --out-dir bags`.")
    p.add_argument("scenario", nargs="?", choices=scenario_names(extra=True), metavar="SCENARIO",
                   help="named scenario (see the list above)")
    p.add_argument("--config", metavar="YAML", help="scenario file instead of a named scenario")
    p.add_argument("--all", action="store_true", help="write every named scenario into --out-dir")
    p.add_argument("--out", metavar="BAG.mcap", help="output recording")
    p.add_argument("--out-dir", metavar="DIR", help="output directory for --all")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    p.add_argument("--fs", type=float, default=None, metavar="HZ", help="sampling rate, Hz")
    p.add_argument("--block-s", type=float, default=0.5, metavar="S",
                   help="AccelerationBlock length, s (default 0.5: each sensor publishes at 2 Hz)")
    p.add_argument("--start-unix-s", type=float, default=1_767_225_600.0, metavar="T",
                   help="time stamp of the first sample, s since 1970 (default 2026-01-01T00:00Z)")
    p.add_argument("--params", metavar="NODE_YAML", default=None,
                   help="node parameters the expected levels follow (default: config/node.yaml)")
    p.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE",
                   help="scenario parameters, e.g. end_quiet_s=420 peak_amplitude_m=0.2 "
                        "(see the scenario functions in vivride_ros/scenarios/library.py)")
    p.set_defaults(func=run)


#: Lag allowed between a change of the truth's level and the advisory, s: the safety path decides
#: from the amplitude of now (short support, a safety step every second near a limit), so 30 s is
#: three times the issue-9 goal of 10 s; it was one 90 s estimation window before.
DECISION_LAG_S = 30.0


def level_rule_for(settings, bridge_length_m: float | None = None):  # noqa: ANN001, ANN201
    """Expected advisory levels in the truth sidecar, consistent with the node's settings.

    CLOSURE above the closure amplitude; NORMAL below 1 mm; in between SPEED_LIMIT (or worse)
    where the paper's Table 6 puts MSI above 1 % at the lowest posted speed (when the MSI limit
    is the default 1 %), NORMAL below it; CLOSURE also where the true amplitude, growing at its
    true rate, reaches the closure amplitude within the node's clearance time (the forecast
    rule); +-10 % around each threshold and one estimation window after each change (plus the
    de-escalation hold) are ANY. The paper, not our comfort model, is the oracle here.
    """
    from ..scenarios.synth import LevelRule
    from ..paper import msi1_amplitude_m

    def comfort_level(f: float, a: float) -> str:
        try:
            return "SPEED_LIMIT" if a > msi1_amplitude_m(f) else "NORMAL"
        except ValueError:
            return "ANY"

    use_paper = settings["msi_limit_percent"] == 1.0 and settings["speed_min_kmh"] == 40.0
    return LevelRule(closure_coefficient_m_hz=settings["closure_coefficient_m_hz"],
                     window_s=DECISION_LAG_S, deescalation_hold_s=settings["hold_s"],
                     comfort_level_fn=comfort_level if use_paper else None,
                     clearance_time_s=settings.clearance_time_s(bridge_length_m),
                     forecast_min_fraction=settings["forecast_min_fraction"])


def run(args: argparse.Namespace) -> int:
    from ..scenarios.library import load_scenario_file, make_scenario, scenario_names
    from ..scenarios.writer import write_scenario
    from ..settings import load_node_yaml

    prog = "vivride synth"
    if sum(bool(x) for x in (args.scenario, args.config, args.all)) != 1:
        return fail(prog, "give exactly one of SCENARIO, --config YAML or --all")
    if args.block_s <= 0:
        return fail(prog, f"--block-s must be > 0, got {args.block_s:g}")
    try:
        settings = load_node_yaml(args.params)
    except ConfigError as exc:
        return fail(prog, f"invalid configuration: {exc}")
    overrides: dict = {"level_rule": level_rule_for(settings)}
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.fs is not None:
        overrides["fs_hz"] = args.fs
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            return fail(prog, f"--set {item!r}: expected KEY=VALUE")
        try:
            overrides[key] = float(value)
        except ValueError:
            overrides[key] = value
    jobs = []
    try:
        if args.all:
            if not args.out_dir:
                return fail(prog, "--all needs --out-dir DIR")
            out_dir = Path(args.out_dir)
            out_dir.mkdir(parents=True, exist_ok=True)
            jobs = [(make_scenario(n, **overrides), out_dir / f"{n}.mcap") for n in scenario_names()]
        else:
            if not args.out:
                return fail(prog, "--out BAG.mcap is required")
            res = (load_scenario_file(args.config) if args.config
                   else make_scenario(args.scenario, **overrides))
            jobs = [(res, Path(args.out))]
    except (ConfigError, ValueError) as exc:
        return fail(prog, str(exc))
    for res, path in jobs:
        path.parent.mkdir(parents=True, exist_ok=True)
        n = write_scenario(res, path, block_s=args.block_s, start_unix_s=args.start_unix_s)
        truth = path.with_suffix(".truth.json")
        print(f"{path}: {n} messages, {path.stat().st_size / 1e6:.2f} MB; truth: {truth}",
              file=sys.stderr)
    return 0
