"""``vivride catalog`` on Dask: scan, plan, replay the slices in parallel, stitch and verify.

The stitch: slice i's first steps (its head, ``verify_s`` from its keep start) must equal, bit
for bit in every signature (:func:`~vivride_ros.catalog.tasks.signature`), slice i-1's steps
over the same stretch (its tail), which continue slice i-1's own history and so, slice by slice
from the archive's start, the sequential replay's. When they differ, slice i is run again with
a longer warm-up (back to the earliest time its predecessor's state still depends on: the start
of an event in progress, a decision still within the advisory hold; at least double), and with
the predecessor's full-update phase; from the archive's start it is exact by construction.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, TextIO

from ..mapping import MappingCounts
from .plan import Archive, Timing, assemble, continuation, discover, first_full_time, slices
from .tasks import (FileScan, SettingsSpec, SliceResult, first_data_time, run_baseline, run_slice,
                    same_signatures, scan_file, settings_of)


@dataclass
class CatalogRun:
    """What a catalogue run produced (before writing)."""

    archive: Archive
    missing: list[tuple[str, str]]
    rows: list[dict[str, Any]] = field(default_factory=list)
    baseline: list[dict[str, Any]] = field(default_factory=list)
    sensor_ok_steps: dict[str, int] = field(default_factory=dict)
    full_steps: int = 0
    slices: int = 0
    reruns: list[dict[str, Any]] = field(default_factory=list)
    timing: Timing | None = None
    workers: int = 0
    wall_s: float = 0.0
    task_s: float = 0.0  # the slice tasks' wall time on their workers, summed
    replayed_s: float = 0.0  # data time the slice tasks replayed (warm-ups and reruns included)
    mapping: MappingCounts = field(default_factory=MappingCounts)  # the slices' summed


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
    w = warmup_s if warmup_s is not None else 2 * p.window_s + hold_s
    verify = p.window_s + 2 * p.update_period_s
    t = Timing(t0_s=t0_s, period_s=period, update_s=p.update_period_s,
               slice_s=slice_s if slice_s is not None else 1800.0, warmup_s=w, verify_s=verify,
               read_margin_s=10.0 + 2 * p.update_period_s)
    return t, run_gap_s


def _gather(client: Any, futures: list[Any], progress: Progress) -> list[Any]:
    from distributed import as_completed

    for _ in as_completed(futures):
        progress.step()
    return client.gather(futures)


def run_catalog(paths: Sequence[str], spec: SettingsSpec, client: Any,
                progress: TextIO | None = sys.stderr, slice_s: float | None = None,
                warmup_s: float | None = None,
                on_slices: Callable[[list[Any]], None] | None = None) -> CatalogRun:
    """Catalogue ``paths`` on the Dask ``client``'s cluster; ``on_slices`` is called with the
    slice futures once submitted (tests kill a worker there)."""
    t_start = time.perf_counter()
    files, missing = discover(paths)
    futures = client.map(scan_file, files, spec=spec, pure=False)
    scans: list[FileScan] = _gather(client, futures, Progress(progress, "scan", len(futures)))
    settings = settings_of(spec)
    p = settings.tracker
    # the run gap needs the timing (schedule), which needs t0: use a placeholder t0 first
    timing0, run_gap_s = timing_of(spec, 0.0, slice_s, warmup_s)
    arch = assemble(scans, p.gap_limit_s, run_gap_s)
    run = CatalogRun(arch, missing)
    run.workers = len(client.scheduler_info().get("workers", {}))
    if not arch.files:
        run.wall_s = time.perf_counter() - t_start
        return run
    channels = _union_channels(arch.files)
    # each run's first data time, as the sequential replay takes it
    probes = [client.submit(first_data_time, [f.path for f in arch.files[a:b]],
                            None if r == 0 else arch.files[a].first_ns, spec, channels, pure=False)
              for r, (a, b) in enumerate(arch.runs)]
    firsts = client.gather(probes)
    t0 = firsts[0] if firsts[0] is not None else arch.start_ns * 1e-9
    timing = replace(timing0, t0_s=t0)
    run.timing = timing
    anchors = [first_full_time(timing, t if t is not None else arch.files[a].first_ns * 1e-9, r == 0)
               for r, ((a, _), t) in enumerate(zip(arch.runs, firsts))]
    specs = slices(arch, timing, anchors)
    run.slices = len(specs)
    futs = [client.submit(run_slice, s, spec, channels, pure=False) for s in specs]
    bfuts = [client.submit(run_baseline, s, spec, channels, pure=False) for s in specs]
    if on_slices is not None:
        on_slices(futs)
    from distributed import as_completed

    # stitch and verify in data order while the slices complete: slice k is final when its head
    # agrees with the tail of the final slice k-1 (the final slices are a prefix); one that
    # does not is run on from its predecessor's start at once, while the others still run
    n = len(specs)
    results: list[SliceResult | None] = [None] * n
    pending = {f: i for i, f in enumerate(futs)}
    rerunning: set[int] = set()
    first_pass_s = first_pass_data_s = 0.0  # the speculative runs that a rerun replaced
    k = 1  # slices [0, k) are final
    bar = Progress(progress, "slices", n)
    queue = as_completed(futs)
    for fut in queue:
        i = pending.pop(fut)
        if i in rerunning:
            rerunning.discard(i)  # a continuation of a final slice: final itself
            results[i] = fut.result()
            k = i + 1
        else:
            results[i] = fut.result()
            bar.step()
        # (slice 0 is final once done: it starts at the archive's start; a later slice can
        # finish before it)
        while k < n and results[k - 1] is not None and results[k] is not None \
                and k not in rerunning:
            prev, cur = results[k - 1], results[k]
            assert prev is not None and cur is not None
            if same_signatures(cur.head, prev.tail):
                k += 1
                continue
            new = continuation(arch, timing, specs[k - 1], specs[k].keep_start_s,
                               specs[k].keep_end_s, k)
            run.reruns.append({"slice": k, "keep_start_unix_s": specs[k].keep_start_s,
                               "warmup_s_before": specs[k].warmup_s,
                               "warmup_s_after": new.warmup_s})
            if progress is not None:
                print(f"catalog: slice {k}: its state at {specs[k].keep_start_s:.1f} still "
                      f"depends on earlier data; run on from slice {k - 1}'s start (warm-up "
                      f"{specs[k].warmup_s:.0f} s -> {new.warmup_s:.0f} s)", file=progress)
            first_pass_s += cur.elapsed_s
            first_pass_data_s += cur.data_s
            specs[k] = new
            rerunning.add(k)
            f2 = client.submit(run_slice, new, spec, channels, pure=False)
            pending[f2] = k
            queue.add(f2)
            break
    assert k == n and all(r is not None for r in results)
    baselines = client.gather(bfuts)
    run.task_s = sum(r.elapsed_s for r in results if r) + first_pass_s
    run.replayed_s = sum(r.data_s for r in results if r) + first_pass_data_s
    for r, b in zip(results, baselines):
        assert r is not None
        run.rows.extend(r.rows)
        run.baseline.extend(b)
        run.full_steps += r.full_steps
        run.mapping = run.mapping + r.mapping
        for k, v in r.sensor_ok_steps.items():
            run.sensor_ok_steps[k] = run.sensor_ok_steps.get(k, 0) + v
    run.wall_s = time.perf_counter() - t_start
    return run


def _union_channels(files: Sequence[FileScan]) -> list[Any]:
    out: dict[str, Any] = {}
    for f in files:
        for c in f.channels:
            out.setdefault(c.topic, c)
    return list(out.values())
