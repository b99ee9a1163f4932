"""``vivride catalog`` on Dask: scan, find conflicts, plan, replay the slices in parallel, stitch
and verify.

The stitch: slice i's first steps (its head, ``verify_s`` from its keep start) must agree, in
every signature (:func:`~vivride_ros.catalog.tasks.signature`), with slice i-1's steps over the
same stretch (its tail), which continue slice i-1's own history and so, slice by slice from the
archive's start, the sequential replay's; and slice i's replay must hold the track history its
kept steps read (:attr:`~vivride_ros.catalog.steps.EventTracks.history_from_s`). A slice that
fails either is run again as the continuation of a final slice (its read start, schedule and
counters, read on): of slice i-1, or of the latest final slice whose replay began early enough
for that history; from the archive's start it is exact by construction.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, TextIO

from ..mapping import MappingCounts
from .conflicts import Conflict, overlapping_pairs, pair_conflict, resolve
from .plan import Archive, Timing, assemble, continuation, discover, first_full_time, slices
from .tasks import (FileScan, SettingsSpec, SliceResult, first_data_time, held_from_before,
                    run_slice, same_signatures, scan_file, settings_of, sketch_of, timed_baseline,
                    without_sketch)


@dataclass
class CatalogRun:
    """What a catalogue run produced (before writing)."""

    archive: Archive
    missing: list[tuple[str, str]]
    rows: list[dict[str, Any]] = field(default_factory=list)
    event_rows: list[dict[str, Any]] = field(default_factory=list)  # steps.EventTracks rows
    conflicts: list[Conflict] = field(default_factory=list)  # found (refused when not resolved)
    conflict_report: list[dict[str, Any]] = field(default_factory=list)  # what was left out
    drops: tuple[tuple[str, int, int], ...] = ()  # (path, from_ns, to_ns) left out (first)
    refused: bool = False  # conflicts and no --on-conflict policy: nothing was catalogued
    window_s: float = 90.0  # estimator.window_s (an update's estimate is of the window before)
    match_hz: float = 0.012  # estimator.track_gate_hz (an advisory's component and an event's)
    baseline: list[dict[str, Any]] = field(default_factory=list)
    sensor_ok_steps: dict[str, int] = field(default_factory=dict)
    full_steps: int = 0
    slices: int = 0
    reruns: list[dict[str, Any]] = field(default_factory=list)
    timing: Timing | None = None
    workers: int = 0
    wall_s: float = 0.0
    task_s: float = 0.0  # the slice tasks' wall time on their workers, summed
    task_cpu_s: float = 0.0  # their CPU time, summed
    replayed_s: float = 0.0  # data time the slice tasks replayed (warm-ups and reruns included)
    mapping: MappingCounts = field(default_factory=MappingCounts)  # the slices' summed
    #: every slice and baseline task in order of completion: ``kind`` ("first pass", "run-on",
    #: "baseline"), ``slice``, its wall and CPU time on its worker and the data time it replayed
    #: (``elapsed_s``, ``cpu_s``, ``data_s``; a baseline's data_s 0: raw samples, no pipeline)
    tasks: list[dict[str, Any]] = field(default_factory=list)
    #: the client's wall time per phase, s: ``scan``, ``conflicts``, ``probe`` (first data
    #: times), ``slices`` (from their submission until all are final), ``baselines`` (waiting
    #: for them after), ``assemble``; and ``stitch_cpu`` (the stitch's CPU time in the client:
    #: comparing signatures, planning run-ons)
    client_s: dict[str, float] = field(default_factory=dict)


class Progress:
    """A one-line progress bar on a terminal (stderr), plain lines otherwise."""

    def __init__(self, stream: TextIO | None, label: str, total: int) -> None:
        self.stream, self.label, self.total, self.done = stream, label, total, 0
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self._draw()

    def _draw(self) -> None:
        if self.stream is None:
            return
        n = 30
        k = n * self.done // max(self.total, 1)
        line = f"{self.label:<8} [{'#' * k}{'.' * (n - k)}] {self.done}/{self.total}"
        if self.tty:
            self.stream.write("\r" + line + ("\n" if self.done >= self.total else ""))
        elif self.done in (0, self.total) or self.done % max(1, self.total // 10) == 0:
            self.stream.write(line + "\n")
        self.stream.flush()

    def step(self) -> None:
        self.done += 1
        self._draw()


def timing_of(spec: SettingsSpec, t0_s: float, slice_s: float | None,
              warmup_s: float | None) -> tuple[Timing, float]:
    """The slicing parameters from the node settings, and the gap above which the sequential
    schedule skips (a new run)."""
    from ..runtime import build_pipeline

    settings = settings_of(spec)
    pipe = build_pipeline(settings).pipeline
    p = pipe.tracker.params
    period = pipe.config.safety_period_s
    sched = pipe.new_schedule()
    run_gap_s = (sched.max_catch_up or 1) * period
    hold_s = pipe.config.advisory.hold_s
    # (the comfort over a crossing remembers the amplitudes of now of the longest crossing
    # time: a replay started that much earlier, too, holds the same state, issue 21)
    crossing_s = float(pipe.config.advisory.crossing_times_s().max())
    w = warmup_s if warmup_s is not None else 2 * p.window_s + crossing_s + hold_s
    verify = p.window_s + 2 * p.update_period_s
    t = Timing(t0_s=t0_s, period_s=period, update_s=p.update_period_s,
               slice_s=slice_s if slice_s is not None else 1800.0, warmup_s=w, verify_s=verify,
               read_margin_s=10.0 + 2 * p.update_period_s)
    return t, run_gap_s


def min_warmup_s(spec: SettingsSpec) -> float:
    """The shortest first warm-up a slice may be given: the default (2 x ``window_s`` + the
    longest crossing time + ``hold_s``). Shorter, the comfort over a crossing (the exposure
    history of the amplitudes of now, which the stitch's signature does not hold) can differ
    from the sequential replay's without the stitch seeing it: with 200 s on a 900 s archive at
    10 Hz, rows' ``*_msi_percent`` differed by up to 1.4e-2 relative."""
    return timing_of(spec, 0.0, None, None)[0].warmup_s


def _gather(client: Any, futures: list[Any], progress: Progress) -> list[Any]:
    from distributed import as_completed

    for _ in as_completed(futures):
        progress.step()
    return client.gather(futures)


def find_conflicts(client: Any, arch: Archive, topics: Sequence[str],
                   sketches: dict[str, Any] | None = None) -> list[Conflict]:
    """The conflicts between the archive's files whose log-time ranges overlap, in archive order
    of their later file (:mod:`.conflicts`): one task per such pair, judged on the two files'
    sketches (``sketches``: path -> the future of its scan's sketches, kept on the cluster;
    None: the scans' own), reading the files only over the windows those leave unsettled."""
    pairs = overlapping_pairs([(f.first_ns, f.last_ns) for f in arch.files])

    def sketch(f: FileScan) -> Any:
        return f.sketch if sketches is None else sketches[f.path]

    futs = [client.submit(pair_conflict, arch.files[i].path, arch.files[j].path, list(topics),
                          sketch(arch.files[i]), sketch(arch.files[j]), pure=False)
            for i, j, _, _ in pairs]
    out = []
    for (i, j, lo, hi), g in zip(pairs, client.gather(futs)):
        if g is not None:
            out.append(Conflict(arch.files[j].path, arch.files[i].path, g[0], g[1], g[2],
                                lo, hi))
    return sorted(out, key=lambda c: [f.path for f in arch.files].index(c.path))


def run_catalog(paths: Sequence[str], spec: SettingsSpec, client: Any,
                progress: TextIO | None = sys.stderr, slice_s: float | None = None,
                warmup_s: float | None = None,
                on_slices: Callable[[list[Any]], None] | None = None,
                on_conflict: str = "refuse") -> CatalogRun:
    """Catalogue ``paths`` on the Dask ``client``'s cluster; ``on_slices`` is called with the
    slice futures once submitted (tests kill a worker there). Conflicting files
    (:mod:`.conflicts`) are refused (``refused``: nothing catalogued) unless ``on_conflict`` is
    ``first`` or ``skip-later``."""
    t_start = time.perf_counter()
    if warmup_s is not None and warmup_s < min_warmup_s(spec):
        raise ValueError(f"warmup_s: at least {min_warmup_s(spec):g} s (min_warmup_s), got "
                         f"{warmup_s:g}")
    files, missing = discover(paths)
    futures = client.map(scan_file, files, spec=spec, pure=False)
    # the sketches (the conflict check's input) stay on the cluster; the client gathers the rest
    sketches = {p: client.submit(sketch_of, f, pure=False) for p, f in zip(files, futures)}
    light = [client.submit(without_sketch, f, pure=False) for f in futures]
    del futures
    scans: list[FileScan] = _gather(client, light, Progress(progress, "scan", len(light)))
    t_phase = time.perf_counter()
    run_client_s = {"scan": t_phase - t_start}
    settings = settings_of(spec)
    p = settings.tracker
    # the run gap needs the timing (schedule), which needs t0: use a placeholder t0 first
    timing0, run_gap_s = timing_of(spec, 0.0, slice_s, warmup_s)
    arch = assemble(scans, p.gap_limit_s, run_gap_s)
    run = CatalogRun(arch, missing, window_s=p.window_s, match_hz=p.track_gate_hz,
                     client_s=run_client_s)

    def phase(name: str) -> None:
        nonlocal t_phase
        now = time.perf_counter()
        run.client_s[name] = now - t_phase
        t_phase = now
    run.workers = len(client.scheduler_info().get("workers", {}))
    if not arch.files:
        run.wall_s = time.perf_counter() - t_start
        return run
    channels = _union_channels(arch.files)
    drops: tuple[tuple[str, int, int], ...] = ()
    run.conflicts = find_conflicts(client, arch, [c.topic for c in channels], sketches)
    del sketches  # (released on the cluster)
    phase("conflicts")
    if run.conflicts:
        if on_conflict == "refuse":
            run.refused = True
            run.wall_s = time.perf_counter() - t_start
            return run
        res = resolve(run.conflicts, on_conflict)
        run.conflict_report = res.report
        drops = run.drops = res.drops
        pairs = {(c.path, c.other) for c in run.conflicts}
        if res.skipped:
            arch = assemble(scans, p.gap_limit_s, run_gap_s, leave_out=res.skipped)
            run.archive = arch
            channels = _union_channels(arch.files)
        arch.overlaps = [o for o in arch.overlaps if (o["path"], o["with"]) not in pairs]
    # each run's first data time, as the sequential replay takes it
    probes = [client.submit(first_data_time, [f.path for f in arch.files[a:b]],
                            None if r == 0 else arch.files[a].first_ns, spec, channels, drops,
                            pure=False)
              for r, (a, b) in enumerate(arch.runs)]
    firsts = client.gather(probes)
    phase("probe")
    t0 = firsts[0] if firsts[0] is not None else arch.start_ns * 1e-9
    timing = replace(timing0, t0_s=t0)
    run.timing = timing
    anchors = [first_full_time(timing, t if t is not None else arch.files[a].first_ns * 1e-9, r == 0)
               for r, ((a, _), t) in enumerate(zip(arch.runs, firsts))]
    specs = [replace(s, drops=drops) for s in slices(arch, timing, anchors)]
    run.slices = len(specs)
    futs = [client.submit(run_slice, s, spec, channels, pure=False) for s in specs]
    bfuts = [client.submit(timed_baseline, s, spec, channels, pure=False) for s in specs]
    if on_slices is not None:
        on_slices(futs)
    from distributed import as_completed

    # stitch and verify in data order while the slices complete: slice k is final when its head
    # agrees with the tail of the final slice k-1 (the final slices are a prefix) and its replay
    # held the track history its steps read; one that does not is run on at once, while the
    # others still run, from its predecessor's start, or from the start of the latest final
    # slice whose replay holds that history
    n = len(specs)
    results: list[SliceResult | None] = [None] * n
    pending = {f: i for i, f in enumerate(futs)}
    rerunning: set[int] = set()
    continued: set[int] = set()  # slices whose spec is a continuation of a final slice
    lead_s = p.window_s + 2 * p.update_period_s  # (steps.EventTracks: a run begun with a replay)
    first_pass_s = first_pass_data_s = first_pass_cpu_s = 0.0  # runs that a rerun replaced
    k = 1  # slices [0, k) are final
    base_of: dict[int, int] = {}  # run-on slice -> the final slice it continues

    def run_on(i: int, new: Any, base: int, reason: str) -> None:
        # slice i's first pass (done) is replaced by ``new``, a continuation of final slice
        # ``base``. The record's ``final_slices`` (the slices final when it was submitted) tells
        # a run-on submitted at once beside its predecessor's (``held``: fewer than i) from one
        # submitted in the chain (slices [0, i) final)
        nonlocal first_pass_s, first_pass_data_s, first_pass_cpu_s
        run.reruns.append({"slice": i, "keep_start_unix_s": specs[i].keep_start_s,
                           "warmup_s_before": specs[i].warmup_s, "warmup_s_after": new.warmup_s,
                           "from_slice": base, "reason": reason, "final_slices": k})
        got = results[i]
        assert got is not None
        first_pass_s += got.elapsed_s
        first_pass_data_s += got.data_s
        first_pass_cpu_s += got.cpu_s
        specs[i] = new
        base_of[i] = base
        rerunning.add(i)
        continued.add(i)
        f2 = client.submit(run_slice, new, spec, channels, pure=False, priority=1)
        pending[f2] = i
        queue.add(f2)

    def run_on_held() -> None:
        # a slice whose first pass is done, blind with no advisory in force, after one that runs
        # on would most likely run on from that one's run-on once done (its state is a
        # restriction held from before its replay): run it on now, from the same final slice,
        # beside it (a continuation of a final slice is exact: no stitch needed)
        for j in range(k + 1, n):
            got = results[j]
            if j - 1 not in base_of or j in continued or got is None \
                    or not held_from_before(got.head):
                continue
            b = base_of[j - 1]
            nxt = continuation(arch, timing, specs[b], specs[j].keep_start_s,
                               specs[j].keep_end_s, j)
            if progress is not None:
                print(f"catalog: slice {j}: blind with no advisory in force at "
                      f"{specs[j].keep_start_s:.1f}; run on from slice {b}'s start beside "
                      f"slice {j - 1} (warm-up {specs[j].warmup_s:.0f} s -> "
                      f"{nxt.warmup_s:.0f} s)", file=progress)
            run_on(j, nxt, b, "held")

    bar = Progress(progress, "slices", n)
    queue = as_completed(futs)
    stitch_cpu_s = 0.0
    for fut in queue:
        i = pending.pop(fut)
        kind = "run-on" if i in rerunning else "first pass"
        if i in rerunning:
            rerunning.discard(i)
        else:
            bar.step()
        got = results[i] = fut.result()
        run.tasks.append({"kind": kind, "slice": i, "elapsed_s": got.elapsed_s,
                          "cpu_s": got.cpu_s, "data_s": got.data_s})
        c0 = time.process_time()
        # (slice 0 is final once done: it starts at the archive's start; a later slice can
        # finish before it)
        while k < n and results[k - 1] is not None and results[k] is not None \
                and k not in rerunning:
            prev, cur = results[k - 1], results[k]
            assert prev is not None and cur is not None
            need = None if specs[k].read_start_ns is None else cur.history_from_s
            if need is None and (k in continued or same_signatures(cur.head, prev.tail)):
                k += 1  # (a continuation of a final slice is final itself)
                continue
            base = k - 1 if need is None else max(
                j for j in range(k) if specs[j].read_start_ns is None
                or specs[j].read_start_ns * 1e-9 + lead_s <= need)
            new = continuation(arch, timing, specs[base], specs[k].keep_start_s,
                               specs[k].keep_end_s, k)
            if progress is not None:
                what = (f"its state at {specs[k].keep_start_s:.1f} still depends on earlier data"
                        if need is None else f"its tracks' history from {need:.1f} on is "
                        "older than its replay")
                print(f"catalog: slice {k}: {what}; run on from slice {base}'s start (warm-up "
                      f"{specs[k].warmup_s:.0f} s -> {new.warmup_s:.0f} s)", file=progress)
            # (a run-on goes before the first passes and baselines still queued: the stitch
            # waits on it)
            run_on(k, new, base, "state" if need is None else "history")
            break
        run_on_held()
        stitch_cpu_s += time.process_time() - c0
    assert k == n and all(r is not None for r in results)
    phase("slices")
    timed = client.gather(bfuts)
    phase("baselines")
    baselines = [b for b, _, _ in timed]
    run.tasks += [{"kind": "baseline", "slice": i, "elapsed_s": w, "cpu_s": c, "data_s": 0.0}
                  for i, (_, w, c) in enumerate(timed)]
    run.task_s = sum(r.elapsed_s for r in results if r) + first_pass_s
    run.task_cpu_s = sum(r.cpu_s for r in results if r) + first_pass_cpu_s
    run.replayed_s = sum(r.data_s for r in results if r) + first_pass_data_s
    for r, b in zip(results, baselines):
        assert r is not None
        run.rows.extend(r.rows)
        run.event_rows.extend(r.event_rows)
        run.baseline.extend(b)
        run.full_steps += r.full_steps
        run.mapping = run.mapping + r.mapping
        for k, v in r.sensor_ok_steps.items():
            run.sensor_ok_steps[k] = run.sensor_ok_steps.get(k, 0) + v
    phase("assemble")
    run.client_s["stitch_cpu"] = stitch_cpu_s
    run.wall_s = time.perf_counter() - t_start
    return run


def _union_channels(files: Sequence[FileScan]) -> list[Any]:
    out: dict[str, Any] = {}
    for f in files:
        for c in f.channels:
            out.setdefault(c.topic, c)
    return list(out.values())
