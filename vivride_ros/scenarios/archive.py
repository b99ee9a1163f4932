"""A synthetic monitoring archive for ``vivride catalog``'s tests and benchmark: one synthetic
recording cut into many short MCAP files (events cross their boundaries), with a stretch
without data (a gap) and a dead sensor, plus the one-file reference of the same messages and
the truth of its lock-ins (when each one's amplitude passes the VIV gate, on the way up and
down: the oracle of the catalogue's hindsight onsets and ends)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..bag.mcap_io import BagWriter, read_messages
from .library import default_sensors, lockin_envelope
from .synth import DeadSensor, VivComponent, default_bridge_modes, mode_for_frequency, synthesize
from .writer import write_scenario

#: (frequency_hz, peak amplitude_m, start s) of a lock-in with the default ramps (grow 100 s,
#: hold 150 s, decay 100 s), or (frequency_hz, peak amplitude_m, start s, grow_s, hold_s,
#: decay_s).
EventSpec = tuple[float, ...]


@dataclass(frozen=True)
class ArchiveFiles:
    """The files of :func:`write_archive`: ``files`` in data order, ``reference`` holds exactly
    their messages in one file (what one sequential replay of the archive reads), ``truth`` its
    truth sidecar (times in s from ``start_unix_s``)."""

    files: list[Path]
    reference: Path
    start_unix_s: float
    gap_unix_s: tuple[float, float] | None
    truth: Path | None = None


def lockin_breakpoints(event: EventSpec) -> list[tuple[float, float]]:
    """The amplitude breakpoints (s, m) of one :data:`EventSpec` (smoothstep between them)."""
    f, a, t0 = event[:3]
    grow, hold, decay = (event[3:6] if len(event) >= 6 else (100.0, 150.0, 100.0))
    return lockin_envelope(a, t0, grow, hold, decay)


def gate_crossings_s(breakpoints: Sequence[tuple[float, float]], gate_m: float,
                     envelope: str = "smoothstep") -> tuple[float, float]:
    """When an envelope through ``breakpoints`` (quiet, grow, hold, decay) first rises to
    ``gate_m`` and last falls to it, s: on a smoothstep ramp from 0 to A over [t1, t2] the
    amplitude is A (3u² - 2u³) with u = (t - t1) / (t2 - t1), monotone in u, so the crossing is
    the root of A (3u² - 2u³) = gate on [0, 1] (bisection to 1e-24 of the ramp); the same on the
    decay. NaN when the peak stays below the gate."""
    (t1, _), (t2, a), (t3, _), (t4, _) = breakpoints[:4]
    if a <= gate_m:
        return math.nan, math.nan
    q = gate_m / a

    def solve(target: float) -> float:
        lo, hi = 0.0, 1.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            s = mid if envelope == "linear" else 3 * mid**2 - 2 * mid**3
            lo, hi = (mid, hi) if s < target else (lo, mid)
        return 0.5 * (lo + hi)

    up = t1 + solve(q) * (t2 - t1)
    down = t3 + solve(1.0 - q) * (t4 - t3)
    return up, down


def write_archive(directory: Path, *, duration_s: float = 1500.0, file_s: float = 150.0,
                  gap_s: tuple[float, float] | None = (760.0, 900.0), fs_hz: float = 20.0,
                  events: Sequence[EventSpec] = ((0.328, 0.25, 150.0), (0.276, 0.2, 950.0)),
                  dead_sensor: str | None = "deck_4", seed: int = 11,
                  start_unix_s: float = 1_767_225_600.0,
                  sensors: tuple[Sequence[str], Sequence[float]] | None = None,
                  block_s: float = 1.0) -> ArchiveFiles:
    """Write the archive into ``directory`` (files ``part_NNN.mcap`` in nested day folders), its
    reference beside it (``<directory>_reference.mcap``) and the reference's truth sidecar
    (``<directory>_reference.truth.json``).

    ``events``: lock-ins (:data:`EventSpec`: frequency, peak amplitude, start and, optionally,
    grow, hold and decay times; each on the default bridge's mode nearest its frequency);
    ``gap_s``: (from, to) s without any data; ``dead_sensor`` delivers nothing; ``sensors``:
    (ids, x_m) instead of the shipped four; ``block_s``: AccelerationBlock length.
    """
    modes = default_bridge_modes()
    ids, x = default_sensors() if sensors is None else (list(sensors[0]), list(sensors[1]))
    viv = [VivComponent(mode_for_frequency(modes, e[0]), lockin_breakpoints(e), [(0.0, e[0])])
           for e in events]
    res = synthesize(name="archive", duration_s=duration_s, sensor_ids=ids, x_m=x, fs_hz=fs_hz,
                     modes=modes, viv=viv, seed=seed,
                     faults=[DeadSensor(dead_sensor)] if dead_sensor else [])
    directory.mkdir(parents=True, exist_ok=True)
    whole = directory / ".whole.mcap"
    write_scenario(res, whole, block_s=block_s, start_unix_s=start_unix_s)
    truth = json.loads(whole.with_suffix(".truth.json").read_text())
    whole.with_suffix(".truth.json").unlink(missing_ok=True)
    msgs = list(read_messages(whole))
    whole.unlink()
    t_first = msgs[0].log_time_ns
    gap_ns = None if gap_s is None else (int((start_unix_s + gap_s[0]) * 1e9),
                                         int((start_unix_s + gap_s[1]) * 1e9))
    kept = [m for m in msgs if gap_ns is None or not gap_ns[0] <= m.log_time_ns < gap_ns[1]]
    files: list[Path] = []
    writers: dict[int, BagWriter] = {}
    reference = directory.parent / f"{directory.name}_reference.mcap"
    ref = BagWriter(reference)
    for m in kept:
        k = int((m.log_time_ns - t_first) // int(file_s * 1e9))
        if k not in writers:
            path = directory / f"day_{k // 4}" / f"part_{k:03d}.mcap"
            path.parent.mkdir(parents=True, exist_ok=True)
            writers[k] = BagWriter(path)
            files.append(path)
        for w in (writers[k], ref):
            if m.topic not in w.topics:
                w.add_topic(m.topic, m.type_name)
            w.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
    for w in (*writers.values(), ref):
        w.close()
    truth["start_unix_s"] = start_unix_s
    truth["gap_s"] = None if gap_s is None else list(gap_s)
    truth_path = reference.with_suffix(".truth.json")
    truth_path.write_text(json.dumps(truth, default=_plain) + "\n")
    return ArchiveFiles(files, reference, start_unix_s,
                        None if gap_s is None else (start_unix_s + gap_s[0], start_unix_s + gap_s[1]),
                        truth_path)


def _plain(x: object) -> object:
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")
