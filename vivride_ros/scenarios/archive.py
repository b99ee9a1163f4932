"""A synthetic monitoring archive for ``vivride catalog``'s tests and benchmark: one synthetic
recording cut into many short MCAP files (events cross their boundaries), with a stretch
without data (a gap) and a dead sensor, plus the one-file reference of the same messages."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..bag.mcap_io import BagWriter, read_messages
from .library import default_sensors, lockin_envelope
from .synth import DeadSensor, VivComponent, default_bridge_modes, mode_for_frequency, synthesize
from .writer import write_scenario


@dataclass(frozen=True)
class ArchiveFiles:
    """The files of :func:`write_archive`: ``files`` in data order, ``reference`` holds exactly
    their messages in one file (what one sequential replay of the archive reads)."""

    files: list[Path]
    reference: Path
    start_unix_s: float
    gap_unix_s: tuple[float, float] | None


def write_archive(directory: Path, *, duration_s: float = 1500.0, file_s: float = 150.0,
                  gap_s: tuple[float, float] | None = (760.0, 900.0), fs_hz: float = 20.0,
                  events: Sequence[tuple[float, float, float]] = ((0.328, 0.25, 150.0),
                                                                  (0.276, 0.2, 950.0)),
                  dead_sensor: str | None = "deck_4", seed: int = 11,
                  start_unix_s: float = 1_767_225_600.0,
                  sensors: tuple[Sequence[str], Sequence[float]] | None = None,
                  block_s: float = 1.0) -> ArchiveFiles:
    """Write the archive into ``directory`` (files ``part_NNN.mcap`` in nested day folders) and
    its reference beside it (``<directory>_reference.mcap``).

    ``events``: (frequency_hz, peak amplitude_m, start s) lock-ins (ramp 100 s, hold 150 s,
    decay 100 s); ``gap_s``: (from, to) s without any data; ``dead_sensor`` delivers nothing;
    ``sensors``: (ids, x_m) instead of the shipped four; ``block_s``: AccelerationBlock length.
    """
    modes = default_bridge_modes()
    ids, x = default_sensors() if sensors is None else (list(sensors[0]), list(sensors[1]))
    viv = [VivComponent(mode_for_frequency(modes, f), lockin_envelope(a, t0, 100.0, 150.0, 100.0),
                        [(0.0, f)]) for f, a, t0 in events]
    res = synthesize(name="archive", duration_s=duration_s, sensor_ids=ids, x_m=x, fs_hz=fs_hz,
                     modes=modes, viv=viv, seed=seed,
                     faults=[DeadSensor(dead_sensor)] if dead_sensor else [])
    directory.mkdir(parents=True, exist_ok=True)
    whole = directory / ".whole.mcap"
    write_scenario(res, whole, block_s=block_s, start_unix_s=start_unix_s)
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
    return ArchiveFiles(files, reference, start_unix_s,
                        None if gap_s is None else (start_unix_s + gap_s[0], start_unix_s + gap_s[1]))
