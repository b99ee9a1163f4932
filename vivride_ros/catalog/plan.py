"""The archive and its slices: files found, ordered by data time, duplicates and overlaps found,
gaps reported, and the time axis cut into slices with a warm-up (pure; no Dask here)."""

from __future__ import annotations

import math
import os
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from .tasks import FileScan, SliceSpec

#: rosbag2 storage files inside a recording directory.
_STORAGE_SUFFIXES = (".mcap", ".db3")


def discover(paths: Sequence[str]) -> tuple[list[str], list[tuple[str, str]]]:
    """The recordings under ``paths`` (searched recursively): MCAP files, rosbag2 directories
    (a directory with ``metadata.yaml`` or storage files is one recording) and bare ``.db3``
    files; a file named on the command line is taken whatever its name. Returns (recordings,
    in the order of ``paths`` and by name within a directory, each once; [(path, why)] of paths
    that do not exist)."""
    found: list[str] = []
    missing: list[tuple[str, str]] = []
    for p in paths:
        path = Path(p)
        if not path.exists():
            missing.append((p, "no such file or directory"))
        elif path.is_dir():
            _walk(path, found)
        else:
            found.append(str(path.resolve()))
    return list(dict.fromkeys(found)), missing


def _walk(d: Path, found: list[str]) -> None:
    try:
        entries = sorted(os.scandir(d), key=lambda e: e.name)
    except OSError:
        found.append(str(d.resolve()))  # scanning it says why
        return
    names = {e.name for e in entries}
    if "metadata.yaml" in names or any(n.endswith(".db3") for n in names):
        found.append(str(d.resolve()))  # a rosbag2 directory: one recording
        return
    for e in entries:
        if e.name.startswith("."):
            continue
        if e.is_dir(follow_symlinks=False):
            _walk(Path(e.path), found)
        elif e.name.endswith(_STORAGE_SUFFIXES) and e.is_file():
            found.append(str(Path(e.path).resolve()))


@dataclass
class Archive:
    """The usable files in data order, with what was found about the rest."""

    files: list[FileScan]  # usable, each once, ordered by first log time
    skipped: list[dict[str, str]] = field(default_factory=list)  # path, status, reason
    damaged: list[dict[str, str]] = field(default_factory=list)
    duplicates: list[dict[str, str]] = field(default_factory=list)  # path, duplicate_of
    overlaps: list[dict[str, Any]] = field(default_factory=list)  # path, with, seconds
    gaps: list[dict[str, float]] = field(default_factory=list)  # from/to unix s, seconds
    runs: list[tuple[int, int]] = field(default_factory=list)  # (first, last+1) file indices

    @property
    def start_ns(self) -> int:
        return self.files[0].first_ns

    @property
    def end_ns(self) -> int:
        return max(f.last_ns for f in self.files)


def assemble(scans: Sequence[FileScan], gap_limit_s: float, run_gap_s: float,
             leave_out: Collection[str] = ()) -> Archive:
    """Order the usable scans by data time (ties in the order given: the PATH arguments'); a
    file whose messages equal an earlier one's (same digest) is a duplicate and left out, and
    so are the files ``leave_out`` names; overlaps of log-time ranges and gaps longer than
    ``gap_limit_s`` between files are recorded; runs are cut where a gap exceeds ``run_gap_s``
    (where the sequential replay's schedule skips, and its full updates start anew)."""
    arch = Archive([])
    by_digest: dict[tuple[str, int], str] = {}
    for s in sorted(scans, key=lambda s: s.first_ns):  # (stable: ties keep the given order)
        if not s.usable:
            arch.skipped.append({"path": s.path, "status": s.status, "reason": s.reason})
            continue
        key = (s.digest, s.messages)
        if key in by_digest:
            arch.duplicates.append({"path": s.path, "duplicate_of": by_digest[key]})
            continue
        by_digest[key] = s.path
        if s.path in leave_out:
            continue  # (and so are its duplicates)
        if s.status == "damaged":
            arch.damaged.append({"path": s.path, "status": s.status, "reason": s.reason})
        arch.files.append(s)
    end = None
    end_path = ""
    run_start = 0
    for i, s in enumerate(arch.files):
        if end is not None:
            if s.first_ns <= end:
                arch.overlaps.append({"path": s.path, "with": end_path,
                                      "seconds": (min(end, s.last_ns) - s.first_ns) * 1e-9})
            else:
                gap = (s.first_ns - end) * 1e-9
                if gap > gap_limit_s:
                    arch.gaps.append({"from_unix_s": end * 1e-9, "to_unix_s": s.first_ns * 1e-9,
                                      "seconds": gap})
                if gap > run_gap_s:
                    arch.runs.append((run_start, i))
                    run_start = i
        if end is None or s.last_ns > end:
            end, end_path = s.last_ns, s.path
    if arch.files:
        arch.runs.append((run_start, len(arch.files)))
    return arch


@dataclass(frozen=True)
class Timing:
    """The pipeline's step grid and the slicing parameters, s."""

    t0_s: float  # the sequential replay's first data time (its grid origin)
    period_s: float  # safety_period_s: the step grid
    update_s: float  # update_period_s: the full updates
    slice_s: float  # keep length of a slice
    warmup_s: float  # initial warm-up
    verify_s: float  # stretch over which two slices are compared
    read_margin_s: float  # read beyond the comparison stretch (blocks logged late)
    baseline_s: float = 600.0


def first_full_time(timing: Timing, run_first_data_s: float, first_run: bool) -> float:
    """The first full update of a run in the sequential replay: the first grid time after the
    run's first data time (a fresh schedule, or the first step after a skip, is a full
    update)."""
    if first_run:
        return timing.t0_s + timing.period_s
    k = math.floor((run_first_data_s - timing.t0_s) / timing.period_s) + 1
    return timing.t0_s + k * timing.period_s


def slices(arch: Archive, timing: Timing, run_anchor_s: Sequence[float]) -> list[SliceSpec]:
    """Cut the time axis into slices: boundaries on each run's full-update grid, about
    ``slice_s`` apart; the first run's start (no warm-up) and every later run's first full
    update are boundaries. Keep ranges partition the time axis.

    ``slice_s`` infinite: one task from the archive's start to its end, which is the sequential
    replay by construction (no warm-up, no stitch), for a catalogue that must be exact."""
    if math.isinf(timing.slice_s):
        return [slice_spec(arch, timing, 0, -math.inf, math.inf, run_anchor_s[0], timing.warmup_s)]
    bounds: list[tuple[float, float]] = []  # (boundary, its run's anchor)
    for r, (a, b) in enumerate(arch.runs):
        anchor = run_anchor_s[r]
        end_s = max(f.last_ns for f in arch.files[a:b]) * 1e-9
        bounds.append((-math.inf if r == 0 else anchor, anchor))
        n = max(1, round((end_s - anchor) / timing.slice_s))
        step = math.ceil((end_s - anchor) / n / timing.update_s) * timing.update_s
        for j in range(1, n):
            bounds.append((anchor + j * step, anchor))
    out: list[SliceSpec] = []
    for i, (ks, anchor) in enumerate(bounds):
        ke = bounds[i + 1][0] if i + 1 < len(bounds) else math.inf
        out.append(slice_spec(arch, timing, i, ks, ke, anchor, timing.warmup_s))
    return out


def slice_spec(arch: Archive, timing: Timing, index: int, keep_start_s: float,
               keep_end_s: float, anchor_s: float, warmup_s: float) -> SliceSpec:
    """The task of one slice: the files its read range touches, the read range (``warmup_s`` of
    data before the keep start, counted over the covered time only, so a gap does not eat the
    warm-up; to the end of the comparison stretch and the baseline windows started in it)."""
    if math.isinf(keep_start_s):
        read_start_s, first_full = None, None
    else:
        read_start_s = _back_over_data(arch, keep_start_s, warmup_s)
        first_full = anchor_s
        if read_start_s <= arch.start_ns * 1e-9:
            read_start_s, first_full = None, None  # from the archive's start: exact
    tail_end = keep_end_s + timing.verify_s
    read_end_s = math.inf if math.isinf(keep_end_s) else tail_end + timing.read_margin_s
    lo = -math.inf if read_start_s is None else read_start_s
    if not math.isinf(keep_start_s):
        lo = min(lo, keep_start_s - timing.baseline_s)  # the baseline task reads from here
    hi = read_end_s if math.isinf(keep_end_s) else max(read_end_s, keep_end_s + timing.baseline_s + 1)
    files = tuple(f.path for f in arch.files if f.last_ns * 1e-9 >= lo and f.first_ns * 1e-9 < hi)
    return SliceSpec(
        index=index, files=files or (arch.files[0].path,),
        read_start_ns=None if read_start_s is None else int(math.floor(read_start_s * 1e9)),
        read_end_ns=None if math.isinf(read_end_s) else int(math.ceil(read_end_s * 1e9)),
        keep_start_s=keep_start_s, keep_end_s=keep_end_s,
        head_end_s=keep_start_s + timing.verify_s, tail_end_s=tail_end,
        first_full_s=first_full, full_every_s=timing.update_s,
        baseline_t0_s=0.0, warmup_s=warmup_s)  # 10-minute windows on the UTC clock


def _back_over_data(arch: Archive, t_s: float, seconds: float) -> float:
    """The time ``seconds`` of covered time (the union of the files' log-time ranges) before
    ``t_s``."""
    spans: list[tuple[float, float]] = []
    for f in arch.files:
        a, b = f.first_ns * 1e-9, f.last_ns * 1e-9
        if spans and a <= spans[-1][1]:
            spans[-1] = (spans[-1][0], max(spans[-1][1], b))
        else:
            spans.append((a, b))
    left = seconds
    for a, b in reversed(spans):
        if a >= t_s:
            continue
        hi = min(b, t_s)
        if hi - a >= left:
            return hi - left
        left -= hi - a
    return -math.inf


def continuation(arch: Archive, timing: Timing, prev: SliceSpec, keep_start_s: float,
                 keep_end_s: float, index: int) -> SliceSpec:
    """The task that keeps [keep_start_s, keep_end_s) by running ``prev`` (an accepted slice)
    on: the same read start, schedule and counters, read further. It continues a run that equals
    the sequential replay, so its steps do too, whatever state they carry."""
    tail_end = keep_end_s + timing.verify_s
    read_end_s = math.inf if math.isinf(keep_end_s) else tail_end + timing.read_margin_s
    lo = -math.inf if prev.read_start_ns is None else prev.read_start_ns * 1e-9
    hi = read_end_s if math.isinf(keep_end_s) else max(read_end_s, keep_end_s + timing.baseline_s + 1)
    files = tuple(f.path for f in arch.files if f.last_ns * 1e-9 >= lo and f.first_ns * 1e-9 < hi)
    return replace(prev, index=index, files=files or prev.files, keep_start_s=keep_start_s,
                   keep_end_s=keep_end_s, head_end_s=keep_start_s + timing.verify_s,
                   tail_end_s=tail_end,
                   read_end_ns=None if math.isinf(read_end_s) else int(math.ceil(read_end_s * 1e9)),
                   warmup_s=prev.warmup_s + (keep_start_s - prev.keep_start_s))
