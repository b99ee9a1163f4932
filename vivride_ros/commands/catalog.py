"""`vivride catalog PATH... --out DIR`: a VIV event catalogue of a monitoring archive, on Dask."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from ..config import ConfigError
from .common import add_settings_options, config_error, fail, listed

#: Exit status when any file was skipped or damaged (the rest is catalogued).
EXIT_SKIPPED = 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "catalog", help="catalogue the VIV events of a monitoring archive (Dask, parallel)",
        description=(
            "Run every recording under PATH (MCAP files, rosbag2 directories in MCAP or sqlite3, "
            "searched recursively) through the node's pipeline as one sequential replay of the "
            "whole archive would, in parallel time slices on a Dask cluster (by default a local "
            "one of --workers processes), and write DIR/events.parquet, updates.parquet, "
            "baseline.parquet (the published 10-minute rule), summary.json and events.png. Files "
            "are ordered by data time; duplicated files are used once, overlapping ones without "
            "counting a message twice; gaps, overlaps, duplicates and bad files are reported, "
            "and a mapping summary (samples per sensor, messages that matched no sensor, "
            "sensors without data) is printed and written to summary.json. "
            "Files that hold different data of one sensor at one time (two different recordings "
            "of the same time) are refused unless --on-conflict says which to keep. "
            "The workers read the files by path: a cluster needs a shared file system."),
        epilog=f"Exit status: 0 when every file was catalogued (duplicates and overlaps are "
               f"reported, not errors); {EXIT_SKIPPED} when any file was skipped (unreadable, "
               f"truncated beyond use, foreign, empty, missing) or damaged (its readable part "
               f"was used), or nothing usable was found, and with --strict when the mapping "
               f"summary names a fault; the catalogue of the rest is written "
               f"either way; 2 for bad arguments or configuration (the message names the key), "
               f"a scheduler that cannot be reached, or conflicting recordings without "
               f"--on-conflict (nothing is written).")
    p.add_argument("paths", nargs="+", metavar="PATH", help="files or directories")
    add_settings_options(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    eng = p.add_mutually_exclusive_group()
    eng.add_argument("--workers", type=int, default=None, metavar="N",
                     help="worker processes of the local Dask cluster (default: the CPU count)")
    eng.add_argument("--scheduler", metavar="ADDRESS",
                     help="an existing Dask scheduler, e.g. tcp://host:8786 (the workers must see "
                          "the same paths)")
    p.add_argument("--slice-s", type=float, default=1800.0, metavar="S",
                   help="data time kept per task (default 1800 s); inf: the whole archive in one "
                        "task, exactly the sequential replay (no parallelism within it)")
    p.add_argument("--warmup-s", type=float, default=None, metavar="S",
                   help="initial warm-up before each slice (default 2 x estimator.window_s + "
                        "hold_s; lengthened where the stitch needs it)")
    p.add_argument("--on-conflict", choices=("first", "skip-later"), default=None,
                   help="files that hold different data of one sensor at one time: keep the "
                        "earlier file's data over the time both cover (first) or leave the later "
                        "file out (skip-later); default: refuse the set (exit 2). The earlier "
                        "file: the first by data time, then in the order the PATHs are given")
    p.add_argument("--quiet", action="store_true", help="no progress bar (and of the mapping "
                   "summary only its faults)")
    p.add_argument("--strict", action="store_true", help=f"exit {EXIT_SKIPPED} when the mapping "
                   "summary names a fault: input that matched no sensor, or a sensor that got no "
                   "data")
    p.set_defaults(func=run)


def settings_spec(args: argparse.Namespace):  # noqa: ANN201
    from ..catalog.tasks import SettingsSpec

    over: dict[str, object] = {}
    if args.sensors:
        over["sensors_file"] = str(Path(args.sensors).resolve())
    if args.bridge:
        over["bridge_file"] = str(Path(args.bridge).resolve())
    if args.comfort_method:
        over["comfort_method"] = args.comfort_method
    return SettingsSpec(str(Path(args.params).resolve()) if args.params else None,
                        tuple(sorted(over.items())))


def run(args: argparse.Namespace) -> int:
    prog = "vivride catalog"
    if args.workers is not None and not 1 <= args.workers <= 1024:
        return fail(prog, f"--workers: must be 1..1024, got {args.workers}")
    if not (args.slice_s > 0 and (args.slice_s < 1e9 or args.slice_s == math.inf)):
        return fail(prog, f"--slice-s: must be > 0 and below 1e9, or inf, got {args.slice_s:g}")
    if args.warmup_s is not None and not args.warmup_s >= 0:
        return fail(prog, f"--warmup-s: must be >= 0, got {args.warmup_s:g}")
    spec = settings_spec(args)
    try:
        from ..catalog.tasks import fresh_runtime

        rt = fresh_runtime(spec)  # validates every file the settings name, here, once
    except ConfigError as exc:
        return config_error(prog, exc)
    from ..catalog.engine import min_warmup_s, run_catalog

    least = min_warmup_s(spec)
    if args.warmup_s is not None and args.warmup_s < least:
        return fail(prog, f"--warmup-s: at least {least:g} s with these settings (2 x "
                    "estimator.window_s + the longest crossing time + hold_s: the comfort over a "
                    "crossing reads state the stitch does not compare), got "
                    f"{args.warmup_s:g}")
    from ..catalog.output import write_catalog

    progress = None if args.quiet else sys.stderr
    try:
        client, cluster = open_client(args.workers, args.scheduler)
    except (OSError, TimeoutError, ValueError) as exc:
        return fail(prog, f"--scheduler {args.scheduler}: cannot connect: {exc}")
    try:
        result = run_catalog(args.paths, spec, client, progress=progress, slice_s=args.slice_s,
                             warmup_s=args.warmup_s, on_conflict=args.on_conflict or "refuse")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    if result.refused:
        for c in result.conflicts[:20]:
            print(f"{prog}: error: {c.describe()}", file=sys.stderr)
        if len(result.conflicts) > 20:
            print(f"{prog}: error: and {len(result.conflicts) - 20} more conflicting pair(s)",
                  file=sys.stderr)
        print(f"{prog}: error: refused: these are different recordings of the same time, not "
              "copies or overlapping splits of one; nothing written (--on-conflict first keeps "
              "the earlier file's data, --on-conflict skip-later leaves the later file out)",
              file=sys.stderr)
        return 2
    mapping = mapping_summary(result, rt)
    summary = write_catalog(result, Path(args.out), tuple(rt.settings["vehicles"]),
                            [m.name for m in rt.bridge.modes], mapping.to_json())
    code = report(prog, summary)
    for line in mapping.lines(quiet=args.quiet):
        print(f"{prog}: {line}", file=sys.stderr)
    if args.strict and mapping.faults and code == 0:
        print(f"{prog}: error: --strict: the mapping summary names {len(mapping.faults)} "
              "fault(s)", file=sys.stderr)
        return EXIT_SKIPPED
    return code


def mapping_summary(result, rt):  # noqa: ANN001, ANN201
    """The mapping summary of a catalogue run (:mod:`vivride_ros.mapping`): its slices' summed
    counters judged against the sensors' topics and the input topics the archive holds."""
    from ..mapping import summarize

    present = {c.topic for f in result.archive.files for c in f.channels}
    return summarize(result.mapping, rt.pipeline.inputs, present)


def open_client(workers: int | None, scheduler: str | None):  # noqa: ANN201
    """(client, cluster): a client of ``scheduler``, or of a new LocalCluster of ``workers``
    processes with one thread each (cluster None when not ours)."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout=10), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, processes=True, threads_per_worker=1,
                           dashboard_address=None, silence_logs=40)
    return Client(cluster), cluster


def report(prog: str, summary: dict) -> int:
    """Print what was found to stderr and return the exit status."""
    print(f"{prog}: {summary['files']} file(s), {summary['hours_processed']:.2f} h, "
          f"{summary['events']} VIV event(s), {summary['baseline']['events']} by the 10-minute "
          f"rule; {summary['slices']} slice(s) on {summary['workers']} worker(s) in "
          f"{summary['wall_s']:.1f} s", file=sys.stderr)
    for g in summary["gaps"][:20]:
        print(f"{prog}: gap of {g['seconds']:.1f} s from {g['from_unix_s']:.3f} to "
              f"{g['to_unix_s']:.3f} (the estimator's window restarts)", file=sys.stderr)
    for o in summary["overlaps"][:20]:
        print(f"{prog}: warning: {o['path']} overlaps {o['with']} by {o['seconds']:.1f} s "
              "(each message used once)", file=sys.stderr)
    for c in summary["conflicts"][:20]:
        what = c["dropped"] if "dropped_from_unix_s" not in c else (
            f"its data from {c['dropped_from_unix_s']:.3f} to {c['dropped_to_unix_s']:.3f}")
        print(f"{prog}: warning: {c['path']} conflicts with {c['with']} (sensor "
              f"'{c['frame_id']}' on {c['topic']} from {c['first_conflict_unix_s']:.3f}): "
              f"{what} left out (--on-conflict {c['policy']})", file=sys.stderr)
    for d in summary["duplicates"][:20]:
        print(f"{prog}: warning: {d['path']} duplicates {d['duplicate_of']} (used once)",
              file=sys.stderr)
    bad = summary["skipped_files"] + summary["damaged_files"]
    for path, why in listed({b["path"]: f"{b['status']}: {b['reason']}" for b in bad}):
        print(f"{prog}: warning: {path}: {why}", file=sys.stderr)
    if summary["files"] == 0:
        print(f"{prog}: error: no usable recording found", file=sys.stderr)
        return EXIT_SKIPPED
    return EXIT_SKIPPED if bad else 0
