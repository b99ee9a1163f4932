"""`vivride synth`: make scenario recordings (MCAP + truth sidecar) for replay, play and tests."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..config import ConfigError
from .common import fail


def register(sub: argparse._SubParsersAction) -> None:
    from ..bag.scenarios import scenario_names

    p = sub.add_parser(
        "synth", help="synthesize a deck-acceleration scenario recording (MCAP + truth JSON)",
        description=(
            "Write a scenario recording: deck vertical accelerations at the sensors (sum of bridge "
            "modes with their shapes, VIV lock-in, buffeting, traffic, sensor noise and faults) as "
            "vivride_msgs/AccelerationBlock (or sensor_msgs/Imu) messages, plus BAG.truth.json with "
            "the true VIV frequency/amplitude over time and the expected advisory levels. "
            f"Scenarios: {', '.join(scenario_names())}."),
        epilog="Examples: `vivride synth single_mode_lockin --out bags/single_mode_lockin.mcap`; "
               "`vivride synth --config config/scenarios/example_event.yaml --out my.mcap`; "
               "`vivride synth --all --out-dir bags`.")
    p.add_argument("scenario", nargs="?", choices=scenario_names(), metavar="SCENARIO",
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
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bag.scenarios import load_scenario_file, make_scenario, scenario_names
    from ..bag.writer_synth import write_scenario

    prog = "vivride synth"
    if sum(bool(x) for x in (args.scenario, args.config, args.all)) != 1:
        return fail(prog, "give exactly one of SCENARIO, --config YAML or --all")
    if args.block_s <= 0:
        return fail(prog, f"--block-s must be > 0, got {args.block_s:g}")
    overrides = {}
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.fs is not None:
        overrides["fs_hz"] = args.fs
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
