"""`vivride lockin-map`: lock-in windows learned from catalogue events (issue 25)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .common import fail


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "lockin-map", help="learn lock-in windows (wind band and sector per mode) from catalogues",
        description=(
            "Read the events.parquet of one or more catalogues (`vivride catalog`), group each "
            "mode's events by their mean wind (direction, then speed) and write the lock-in "
            "windows (per group of at least --min-events events: the band of estimator-window "
            "mean speeds and the sector of directions its events saw while VIV, with the "
            "events, updates and hours behind it) as the YAML the node's lockin_file reads, and "
            "a figure of the events in the wind speed-incidence plane with the windows drawn."),
        epilog="Example: `vivride lockin-map catalog_2025/events.parquet catalog_2026/events.parquet "
               "--out config/lockin.yaml`, then `-p lockin_file:=config/lockin.yaml`.")
    p.add_argument("events", nargs="+", metavar="EVENTS.parquet", help="events tables")
    p.add_argument("--out", required=True, metavar="LOCKIN.yaml", help="the lock-in file to write")
    p.add_argument("--figure", metavar="FILE.png", default=None,
                   help="the lock-in map figure (default: --out with .png)")
    p.add_argument("--bridge", metavar="FILE", default=None,
                   help="bridge YAML whose mode names the events' bridge_mode_index counts in "
                        "(default: config/bridge.yaml); its deck_axis_azimuth_deg is used when "
                        "the events carry no incidence")
    p.add_argument("--min-events", type=int, default=2, metavar="N",
                   help="least events behind a window (default 2)")
    p.add_argument("--sector-gap-deg", type=float, default=45.0, metavar="DEG",
                   help="a new window where the events' directions lie this far apart (45)")
    p.add_argument("--speed-gap-mps", type=float, default=2.0, metavar="M_S",
                   help="a new window where the events' speed ranges lie this far apart (2)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..comfort.bridge import load_bridge
    from ..config import ConfigError
    from ..wind.figure import write_lockin_figure
    from ..wind.lockin import dump_lockin_yaml, learn_windows
    from ..wind.tables import deck_axis_of

    prog = "vivride lockin-map"
    if args.min_events < 1:
        return fail(prog, f"--min-events must be >= 1, got {args.min_events}")
    for name, v in (("--sector-gap-deg", args.sector_gap_deg), ("--speed-gap-mps", args.speed_gap_mps)):
        if not (math.isfinite(v) and v > 0):
            return fail(prog, f"{name} must be > 0, got {v:g}")
    try:
        bridge = load_bridge(args.bridge)
    except (ConfigError, ValueError) as exc:
        return fail(prog, f"--bridge: {exc}")
    try:
        events = read_events(args.events)
    except ValueError as exc:
        return fail(prog, str(exc))
    names = [m.name for m in bridge.modes]
    axis = deck_axis_of(events)
    if axis is None:
        axis = bridge.deck_axis_azimuth_deg
    learned = learn_windows(events, names, min_events=args.min_events,
                            sector_gap_deg=args.sector_gap_deg, speed_gap_mps=args.speed_gap_mps,
                            deck_axis_azimuth_deg=axis)
    header = (f"vivride lockin-map: {learned.events} event(s) read, {learned.with_wind} with a "
              f"mode and a wind ({', '.join(f'{k} {v}' for k, v in learned.per_mode.items()) or 'none'})"
              f"; {len(learned.lockin.windows)} window(s) of at least {args.min_events} event(s)"
              + (f"; left out (groups too small): "
                 f"{', '.join(f'{k} {v}' for k, v in learned.left_out.items())}"
                 if learned.left_out else ""))
    out = Path(args.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(dump_lockin_yaml(learned.lockin, header, args.events))
        figure = Path(args.figure) if args.figure else out.with_suffix(".png")
        write_lockin_figure(figure, events, learned.lockin, names)
    except OSError as exc:
        return fail(prog, f"cannot write: {exc}")
    print(header, file=sys.stderr)
    for w in learned.lockin.windows:
        print(f"  {w.describe()}: {w.events} events, {w.updates} updates, {w.viv_hours:.2f} h",
              file=sys.stderr)
    print(f"wrote {out} and {figure}", file=sys.stderr)
    return 0 if learned.with_wind else 1


def read_events(paths: list[str]) -> list[dict]:
    """The rows of events tables (columns as `vivride catalog` writes them; the wind columns
    may be missing: those events have no wind). Raises ValueError naming a bad file."""
    import pyarrow.parquet as pq

    rows: list[dict] = []
    for path in paths:
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"{path}: not a regular file")
        try:
            table = pq.read_table(p)
        except Exception as exc:  # noqa: BLE001 (pyarrow raises several types for a bad file)
            raise ValueError(f"{path}: not a readable Parquet file ({str(exc)[:200]})") from None
        if "bridge_mode_index" not in table.column_names:
            raise ValueError(f"{path}: no bridge_mode_index column: not a vivride events table")
        rows.extend(table.to_pylist())
    return rows
