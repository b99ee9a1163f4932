"""Subcommands ``vivride comfort``, ``vivride comfort-table build`` and ``vivride study`` (issue 4).

``register(subparsers)`` adds them; each handler returns an exit code (0 ok, 2 bad input).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from vivride_ros.config import ConfigError

JSON_KEYS = ("ovtv", "msdv", "msi_percent", "comfort_label", "exposure_s")


def _error(prog: str, message: str) -> int:
    print(f"vivride {prog}: error: {message}", file=sys.stderr)
    return 2


def run_comfort(args: argparse.Namespace) -> int:
    """Print the comfort of one crossing (text, or one JSON object with ``--json``)."""
    from .bridge import load_bridge
    from .crossing import crossing_comfort

    road = None if args.road.lower() in ("none", "smooth") else args.road
    if len(args.freq) != len(args.amp):
        return _error("comfort", f"--freq and --amp: one amplitude per frequency, got "
                                 f"{len(args.freq)} --freq and {len(args.amp)} --amp")
    try:
        bridge = load_bridge(args.bridge) if args.bridge else None
        r = crossing_comfort(args.vehicle, args.speed, road, args.freq, args.amp, method=args.method,
                             bridge=bridge, seed=args.seed, viv_phase_rad=args.phase or 0.0)
    except (ValueError, ConfigError) as exc:
        return _error("comfort", str(exc))
    if args.json:
        print(json.dumps({k: getattr(r, k) for k in JSON_KEYS}))
    else:
        deck = " + ".join(f"{f:g} Hz x {a:g} m" for f, a in r.tones)
        print(f"vehicle {r.vehicle} at {r.speed_kmh:g} km/h, road {r.road_class or 'smooth'}, "
              f"VIV {deck} (mode {r.mode or '-'}), method {r.method}")
        print(f"  OVTV  {r.ovtv:.3f} m/s^2  ({r.comfort_label})   road {r.ovtv_road:.3f}, VIV {r.ovtv_viv:.3f}")
        print(f"  MSDV  {r.msdv:.3f} m/s^1.5 over {r.exposure_s:.1f} s   MSI {r.msi_percent:.2f} %")
    return 0


def run_table_build(args: argparse.Namespace) -> int:
    """Build the comfort table for the vehicles/bridge files and write it (progress on stderr)."""
    from .bridge import load_bridge
    from .table import DEFAULT_TABLE_PATH, build_table, save_table, stderr_progress
    from .vehicles import load_vehicles

    try:
        vehicles = load_vehicles(args.vehicles)
        bridge = load_bridge(args.bridge)
        t0 = time.perf_counter()
        arrays, meta = build_table(vehicles, bridge, progress=None if args.quiet else stderr_progress)
        out = save_table(args.out or DEFAULT_TABLE_PATH, arrays, meta)
    except (ValueError, ConfigError) as exc:
        return _error("comfort-table build", str(exc))
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB, {len(meta['vehicles'])} vehicles x "
          f"{arrays['speeds_kmh'].size} speeds x {arrays['freqs_hz'].size} frequencies, "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


def run_study_cmd(args: argparse.Namespace) -> int:
    """Write the paper's parameter study (figures, Tables 5 and 6) into ``--out``."""
    from .study import run_study

    try:
        written = run_study(Path(args.out), plots=not args.no_plots)
    except (ValueError, ConfigError, OSError) as exc:
        return _error("study", str(exc))
    for p in written:
        print(p)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``comfort``, ``comfort-table`` (``build``) and ``study`` to ``sub``."""
    from .crossing import METHODS

    p = sub.add_parser(
        "comfort", help="ride comfort (OVTV, MSDV, MSI) of one vehicle crossing during VIV",
        description="Ride comfort of one vehicle crossing the bridge: ISO 2631-1 OVTV with its "
                    "comfort label, MSDV and motion sickness incidence (the paper's conventions).",
        epilog="Example: vivride comfort --vehicle sedan --speed 80 --road A --freq 0.328 --amp 0.1 --json. "
               "Several modes at once: repeat the pair, e.g. --freq 0.328 --amp 0.09 --freq 0.381 --amp 0.085 "
               "(table and deterministic: the expectation over independent phases, in which the "
               "modes' mean squares add; simulate and newmark: one input of every mode, --phase each).")
    p.add_argument("--vehicle", required=True, help="vehicle name from config/vehicles.yaml (sedan, truck, van, bus)")
    p.add_argument("--speed", type=float, required=True, metavar="KMH", help="speed, km/h (> 0)")
    p.add_argument("--road", default="A", metavar="CLASS", help="ISO 8608 road class A..H, or 'none' (default A)")
    p.add_argument("--freq", type=float, required=True, action="append", metavar="HZ",
                   help="VIV frequency, Hz (> 0); repeat with --amp for several modes at once")
    p.add_argument("--amp", type=float, required=True, action="append", metavar="M",
                   help="VIV antinode amplitude, m (>= 0), one per --freq")
    p.add_argument("--phase", type=float, action="append", metavar="RAD", default=None,
                   help="VIV phase, rad, for simulate/newmark: one for all modes or one per --freq (default 0)")
    p.add_argument("--method", choices=METHODS, default="table", help="evaluation method (default table)")
    p.add_argument("--bridge", metavar="YAML", default=None, help="bridge file (default config/bridge.yaml)")
    p.add_argument("--seed", type=int, default=0, help="road seed for simulate/newmark (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_comfort)

    t = sub.add_parser("comfort-table", help="the precomputed comfort table",
                       description="Manage the precomputed comfort table (config/comfort_table.npz).")
    tsub = t.add_subparsers(dest="table_command", metavar="ACTION")
    b = tsub.add_parser("build", help="build the comfort table (progress bar on stderr)",
                        description="Evaluate the deterministic comfort model over vehicles x speeds x "
                                    "VIV frequencies and write the table.")
    b.add_argument("--out", metavar="FILE.npz", default=None, help="output (default config/comfort_table.npz)")
    b.add_argument("--vehicles", metavar="YAML", default=None, help="vehicles file (default config/vehicles.yaml)")
    b.add_argument("--bridge", metavar="YAML", default=None, help="bridge file (default config/bridge.yaml)")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=run_table_build)
    t.set_defaults(func=lambda a: (t.print_help(), 2)[1])

    s = sub.add_parser("study", help="reproduce the paper's parameter study (figures, Tables 5 and 6)",
                       description="Write OVTV/MSI figures and the amplitude limits (Tables 5 and 6, "
                                   "with the paper's values and ratios) into a directory.")
    s.add_argument("--out", required=True, metavar="DIR", help="output directory")
    s.add_argument("--no-plots", action="store_true", help="tables only")
    s.set_defaults(func=run_study_cmd)
