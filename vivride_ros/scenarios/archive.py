"""A synthetic monitoring archive for ``vivride catalog``'s tests and benchmark: one synthetic
recording cut into many short MCAP files (events cross their boundaries), with a stretch
without data (a gap) and a dead sensor, plus the one-file reference of the same messages and
the truth of its lock-ins (when each one's amplitude passes the VIV gate, on the way up and
down: the oracle of the catalogue's hindsight onsets and ends).

:func:`write_wind_archive` is an archive with anemometers whose wind sweeps through known
lock-in bands and sectors, several episodes per mode (``vivride lockin-map``'s verification)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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
                  block_s: float = 1.0, faults: Sequence[Any] = ()) -> ArchiveFiles:
    """Write the archive into ``directory`` (files ``part_NNN.mcap`` in nested day folders), its
    reference beside it (``<directory>_reference.mcap``) and the reference's truth sidecar
    (``<directory>_reference.truth.json``).

    ``events``: lock-ins (:data:`EventSpec`: frequency, peak amplitude, start and, optionally,
    grow, hold and decay times; each on the default bridge's mode nearest its frequency);
    ``gap_s``: (from, to) s without any data; ``dead_sensor`` delivers nothing; ``sensors``:
    (ids, x_m) instead of the shipped four; ``block_s``: AccelerationBlock length; ``faults``:
    more sensor faults (:data:`~vivride_ros.scenarios.synth.Fault`, e.g. a ClockOffset).
    """
    modes = default_bridge_modes()
    ids, x = default_sensors() if sensors is None else (list(sensors[0]), list(sensors[1]))
    viv = [VivComponent(mode_for_frequency(modes, e[0]), lockin_breakpoints(e), [(0.0, e[0])])
           for e in events]
    res = synthesize(name="archive", duration_s=duration_s, sensor_ids=ids, x_m=x, fs_hz=fs_hz,
                     modes=modes, viv=viv, seed=seed,
                     faults=([DeadSensor(dead_sensor)] if dead_sensor else []) + list(faults))
    return _write_files(res, directory, file_s, gap_s, block_s, start_unix_s)


def _write_files(res: Any, directory: Path, file_s: float, gap_s: tuple[float, float] | None,
                 block_s: float, start_unix_s: float) -> ArchiveFiles:
    """``res`` cut into files of ``file_s`` (``gap_s``: a stretch left out) and the reference."""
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


@dataclass(frozen=True)
class WindEpisode:
    """One lock-in episode of :func:`write_wind_archive`: the mode at ``frequency_hz`` locks in
    while the mean wind, from ``direction_deg``, sweeps through ``band_mps`` (upward or down)."""

    frequency_hz: float
    band_mps: tuple[float, float]
    direction_deg: float
    upward: bool = True


#: Two modes, three episodes each, at the lock-in speeds U_c = f D / St +- 8 % of a 3.6 m deep
#: deck (St 0.15): V8 (0.328 Hz) from 264-292 deg, V9 (0.381 Hz) from the other side, 82-108.
WIND_EPISODES = (
    WindEpisode(0.328, (7.24, 8.50), 264.0, True), WindEpisode(0.381, (8.41, 9.88), 95.0, True),
    WindEpisode(0.328, (7.24, 8.50), 278.0, False), WindEpisode(0.381, (8.41, 9.88), 108.0, False),
    WindEpisode(0.328, (7.24, 8.50), 292.0, True), WindEpisode(0.381, (8.41, 9.88), 82.0, False),
)


def wind_archive_result(episodes: Sequence[WindEpisode] = WIND_EPISODES, *, fs_hz: float = 5.0,
                        wind_fs_hz: float = 1.0, sweep_mps_per_min: float = 0.25,
                        margin_mps: float = 0.4, calm_mps: float = 4.0, gap_s: float = 90.0,
                        ramp_s: float = 40.0,
                        peak_amplitude_m: float = 0.05, grow_s: float = 60.0,
                        decay_s: float = 60.0, turbulence_intensity: float = 0.05,
                        seed: int = 12,
                        sensors: tuple[Sequence[str], Sequence[float]] | None = None) -> Any:
    """The record of :func:`write_wind_archive` (a :class:`~vivride_ros.scenarios.synth.
    SynthResult` with wind): between calm stretches (``calm_mps``, ``gap_s``, the direction
    turning there) each episode's wind ramps in ``ramp_s`` to ``margin_mps`` outside its band,
    sweeps through it at ``sweep_mps_per_min`` to ``margin_mps`` beyond, and falls back to calm
    in ``ramp_s``; the mode's VIV (``peak_amplitude_m``) grows over ``grow_s`` from the band's entry and
    decays over ``decay_s`` from its exit during the sweep (none during the quick ramps). The
    truth's ``wind.lockin.episodes`` lists them; ``wind.lockin.windows`` the true window of
    each mode (its band, and the sector its episodes' directions span)."""
    from .library import DEFAULT_ANEMOMETERS
    from .synth import LevelRule
    from .wind import WindSpec, band_crossings, lockin_amplitude_breakpoints

    modes = default_bridge_modes()
    ids, x = (["deck_1", "deck_4"], [330.0, 1361.25]) if sensors is None else (
        list(sensors[0]), list(sensors[1]))
    speed: list[tuple[float, float]] = [(0.0, calm_mps)]
    direction: list[tuple[float, float]] = [(0.0, episodes[0].direction_deg)]
    t = gap_s
    sweeps = []
    for ep in episodes:
        lo, hi = ep.band_mps
        a, b = (lo - margin_mps, hi + margin_mps) if ep.upward else (hi + margin_mps, lo - margin_mps)
        if direction[-1][1] != ep.direction_deg:
            direction += [(t - gap_s / 2 - 1.0, direction[-1][1]), (t - 1.0, ep.direction_deg)]
        t_b = t + ramp_s
        t_c = t_b + abs(b - a) / (sweep_mps_per_min / 60.0)
        speed += [(t, calm_mps), (t_b, a), (t_c, b), (t_c + ramp_s, calm_mps)]
        sweeps.append((ep, t_b, t_c))
        t = t_c + ramp_s + gap_s
    duration = t
    spec = WindSpec(DEFAULT_ANEMOMETERS, tuple(speed), tuple(direction), turbulence_intensity,
                    fs_hz=wind_fs_hz)
    comps = []
    for f in sorted({ep.frequency_hz for ep in episodes}):
        crossings = []
        for ep, t_b, t_c in sweeps:
            if ep.frequency_hz == f:
                crossings += [(max(c0, t_b), min(c1, t_c)) for c0, c1 in
                              band_crossings(spec, ep.band_mps, duration) if c1 > t_b and c0 < t_c]
        comps.append(VivComponent(mode_for_frequency(modes, f),
                                  lockin_amplitude_breakpoints(crossings, peak_amplitude_m, grow_s,
                                                               decay_s), [(0.0, f)]))
    windows: dict[float, dict[str, Any]] = {}
    for ep in episodes:
        w = windows.setdefault(ep.frequency_hz, {"frequency_hz": ep.frequency_hz,
                                                 "band_mps": list(ep.band_mps), "directions": []})
        w["directions"].append(ep.direction_deg)
    for w in windows.values():
        w["sector_deg"] = [min(w["directions"]), max(w["directions"])]
    lockin = {"episodes": [{"frequency_hz": ep.frequency_hz, "band_mps": list(ep.band_mps),
                            "direction_deg": ep.direction_deg, "upward": ep.upward,
                            "sweep_s": [t_b, t_c]} for ep, t_b, t_c in sweeps],
              "windows": list(windows.values())}
    spec = WindSpec(spec.anemometers, spec.speed_breakpoints, spec.direction_breakpoints,
                    spec.turbulence_intensity, fs_hz=wind_fs_hz, lockin=lockin)
    return synthesize(name="wind_archive", duration_s=duration, sensor_ids=ids, x_m=x,
                      fs_hz=fs_hz, modes=modes, viv=comps, seed=seed, wind=spec, traffic=None,
                      level_rule=LevelRule())


def write_wind_archive(directory: Path, *, file_s: float = 1800.0,
                       start_unix_s: float = 1_767_225_600.0, block_s: float = 1.0,
                       **kwargs: Any) -> tuple[ArchiveFiles, Any]:
    """:func:`wind_archive_result` (``kwargs``) cut into files of ``file_s`` in day folders,
    with its truth beside the directory (``<directory>.truth.json``); the files and the record."""
    res = wind_archive_result(**kwargs)
    files = _write_files(res, directory, file_s, None, block_s, start_unix_s)
    truth = dict(res.truth)
    truth["start_unix_s"] = start_unix_s
    directory.with_suffix(".truth.json").write_text(json.dumps(truth, allow_nan=False) + "\n")
    return files, res


def _plain(x: object) -> object:
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")
