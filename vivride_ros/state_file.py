"""The node's state file: the advisory in force, persisted so a restarted node starts from it.

A state file can be damaged (a crash while writing on an old filesystem, a full disk, a hand
edit, a hostile user). It must never stop the node from starting nor make it relax:

* :func:`load_state` reads at most :data:`MAX_STATE_BYTES` from a regular file, parses strict
  JSON (nesting and size bounded) and validates the whole schema. A valid file restores its
  advisory. Anything else is moved aside as ``<name>.corrupt-<UTC time>`` and the node starts
  with the most restrictive level the file's readable part supports (:func:`salvage_level`):
  CLOSURE if the text names CLOSURE anywhere, or names SPEED_LIMIT without a readable band;
  SPEED_LIMIT with its band; NORMAL; or nothing at all. The advisory is marked stale until fresh
  data confirms or changes it.
* :func:`held_across_restart`: only a restriction is held by a restarted node. A saved NORMAL
  may be stale (the disk filled, or turned read-only, after it was saved, and an escalation
  could not be written): it is never published before fresh evidence founds a NORMAL.
* :func:`save_state` writes strict JSON (NaN/inf as ``null``), via a temporary file in the same
  directory, fsync and an atomic rename; on any error the temporary file is removed, so a full
  disk leaves neither a 0-byte state file nor a stray temporary file.

Pure Python (no ROS); the node calls it.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
import time
from collections.abc import Collection
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from .advisory import AdvisoryHold, Decision, Level, VehicleLimit
from .untrusted import FileRefused, quote, read_regular

__all__ = ["MAX_STATE_BYTES", "StateLoad", "load_state", "save_state", "salvage_level",
           "validate_state", "StateError", "held_across_restart"]

#: Largest state file read, bytes (a valid one is about 1 kB).
MAX_STATE_BYTES = 64 * 1024
#: Limits inside a state file.
MAX_REASON_CHARS = 4000
MAX_VEHICLE_LIMITS = 64
MAX_NAME_CHARS = 128
#: Plausible ranges of the numbers a state file holds.
_SPEED_KMH = (0.0, 1000.0)
_FREQUENCY_HZ = (0.0, 100.0)
_AMPLITUDE_M = (0.0, 100.0)
_TIME_S = (-1e12, 1e12)


class StateError(ValueError):
    """A state file that does not hold a valid state (the message says what is wrong)."""


@dataclass
class StateLoad:
    """What :func:`load_state` found: the hold to start with (None: say nothing until data),
    whether it is restored from a valid file, the problem if the file was invalid, where it was
    moved, and the values of the caller's own top-level keys (``extra_keys``; the caller
    validates them)."""

    hold: AdvisoryHold | None
    valid: bool
    problem: str = ""
    moved_to: Path | None = None
    extras: dict[str, Any] = field(default_factory=dict)


# -- validation -------------------------------------------------------------------------------
def _number(d: dict[str, Any], key: str, where: str, rng: tuple[float, float],
            nullable: bool = True, default: float | None = None) -> float:
    if key not in d:
        if default is not None:
            return default
        raise StateError(f"{where}.{key}: missing")
    v = d[key]
    if v is None and nullable:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise StateError(f"{where}.{key}: must be a number{' or null' if nullable else ''}, "
                         f"got {quote(v)}")
    v = float(v)
    if math.isnan(v) and nullable:  # files written before strict JSON held NaN
        return math.nan
    if not (rng[0] <= v <= rng[1]):
        raise StateError(f"{where}.{key}: {v:g} is outside {rng[0]:g}..{rng[1]:g}")
    return v


def _string(d: dict[str, Any], key: str, where: str, limit: int) -> str:
    if key not in d:
        raise StateError(f"{where}.{key}: missing")
    v = d[key]
    if not isinstance(v, str):
        raise StateError(f"{where}.{key}: must be a string, got {quote(v)}")
    if len(v) > limit:
        raise StateError(f"{where}.{key}: longer than {limit} characters")
    return v


_DECISION_FIELDS = {f.name for f in fields(Decision)}
_DECISION_KNOWN = {"level", "min_speed_kmh", "max_speed_kmh", "reason", "frequency_hz",
                   "amplitude_m", "closure_amplitude_m", "vehicle_limits"}


def _decision(d: Any, where: str) -> Decision:
    if not isinstance(d, dict):
        raise StateError(f"{where}: must be an object, got {quote(d)}")
    unknown = [k for k in d if k not in _DECISION_FIELDS or k == "comfort"]
    if unknown:
        raise StateError(f"{where}: unknown field(s) {quote(unknown)}")
    for k in set(d) - _DECISION_KNOWN:  # fields a newer Decision writes: plain values only
        if not (d[k] is None or isinstance(d[k], (bool, int, float, str))) or (
                isinstance(d[k], str) and len(d[k]) > MAX_REASON_CHARS):
            raise StateError(f"{where}.{k}: must be a plain value, got {quote(d[k])}")
    level_name = _string(d, "level", where, 32)
    if level_name not in Level.__members__:
        raise StateError(f"{where}.level: must be one of {', '.join(Level.__members__)}, got "
                         f"{quote(level_name)}")
    level = Level[level_name]
    lo = _number(d, "min_speed_kmh", where, _SPEED_KMH)
    hi = _number(d, "max_speed_kmh", where, _SPEED_KMH)
    if level == Level.SPEED_LIMIT and not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise StateError(f"{where}: SPEED_LIMIT needs a band min_speed_kmh <= max_speed_kmh")
    limits_raw = d.get("vehicle_limits", [])
    if not isinstance(limits_raw, list) or len(limits_raw) > MAX_VEHICLE_LIMITS:
        raise StateError(f"{where}.vehicle_limits: must be a list of at most "
                         f"{MAX_VEHICLE_LIMITS} objects")
    limits = []
    for i, v in enumerate(limits_raw):
        w = f"{where}.vehicle_limits[{i}]"
        if not isinstance(v, dict) or set(v) != {"vehicle", "allowed", "min_speed_kmh",
                                                  "max_speed_kmh"}:
            raise StateError(f"{w}: must be an object with vehicle, allowed, min_speed_kmh, "
                             "max_speed_kmh")
        if not isinstance(v["allowed"], bool):
            raise StateError(f"{w}.allowed: must be true or false, got {quote(v['allowed'])}")
        limits.append(VehicleLimit(_string(v, "vehicle", w, MAX_NAME_CHARS), v["allowed"],
                                   _number(v, "min_speed_kmh", w, _SPEED_KMH),
                                   _number(v, "max_speed_kmh", w, _SPEED_KMH)))
    return Decision(
        level=level, min_speed_kmh=lo, max_speed_kmh=hi,
        reason=_string(d, "reason", where, MAX_REASON_CHARS),
        frequency_hz=_number(d, "frequency_hz", where, _FREQUENCY_HZ, default=math.nan),
        amplitude_m=_number(d, "amplitude_m", where, _AMPLITUDE_M, nullable=False, default=0.0),
        closure_amplitude_m=_number(d, "closure_amplitude_m", where, _AMPLITUDE_M,
                                    default=math.nan),
        vehicle_limits=tuple(limits))


def validate_state(data: Any, hold_s: float, extra_keys: Collection[str] = ()) -> AdvisoryHold:
    """The hold a parsed state file describes; :class:`StateError` naming the first problem.

    Schema: ``{"current": null | {level, min_speed_kmh, max_speed_kmh, reason, frequency_hz,
    amplitude_m, closure_amplitude_m, vehicle_limits: [{vehicle, allowed, min_speed_kmh,
    max_speed_kmh}]}, "since_s": number | null}``, plus the caller's ``extra_keys`` (validated by
    their owner); numbers may be null where NaN is meant.
    """
    if not isinstance(data, dict):
        raise StateError(f"top level must be an object, got {quote(data)}")
    unknown = sorted(str(k) for k in data if k not in ("current", "since_s", *extra_keys))
    if unknown:
        raise StateError(f"unknown field(s) {quote(unknown)}")
    if "current" not in data:
        raise StateError("current: missing")
    cur = data["current"]
    decision = None if cur is None else _decision(cur, "current")
    since = _number(data, "since_s", "state", _TIME_S, default=math.nan)
    return AdvisoryHold(hold_s=hold_s, current=decision, since_s=since)


# -- salvage ----------------------------------------------------------------------------------
_LEVEL_RE = re.compile(r"\b(NORMAL|SPEED_LIMIT|CLOSURE)\b")
_NUM = r"(-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)"
_BAND_RE = re.compile(r'"min_speed_kmh"\s*:\s*' + _NUM + r'\s*,\s*"max_speed_kmh"\s*:\s*' + _NUM)


def salvage_level(text: str, speed_min_kmh: float, speed_max_kmh: float,
                  ) -> Decision | None:
    """The most restrictive advisory the readable part of a damaged state file supports.

    Any mention of CLOSURE gives CLOSURE. SPEED_LIMIT gives SPEED_LIMIT with the first readable
    band inside the posted range, else CLOSURE (a limit whose band is unknown cannot be relaxed
    to a guess). NORMAL alone gives NORMAL. Nothing readable gives None (the node says nothing
    until it has fresh data).
    """
    levels = {m.group(1) for m in _LEVEL_RE.finditer(text)}
    why = "restored from a damaged state file"
    if "CLOSURE" in levels:
        return Decision(Level.CLOSURE, math.nan, math.nan, f"CLOSURE {why}")
    if "SPEED_LIMIT" in levels:
        for m in _BAND_RE.finditer(text):
            lo, hi = float(m.group(1)), float(m.group(2))
            if speed_min_kmh <= lo <= hi <= speed_max_kmh:
                return Decision(Level.SPEED_LIMIT, lo, hi,
                                f"SPEED_LIMIT {lo:.0f}-{hi:.0f} km/h {why}")
        return Decision(Level.CLOSURE, math.nan, math.nan,
                        f"CLOSURE: SPEED_LIMIT {why}, its band unreadable")
    if "NORMAL" in levels:
        return Decision(Level.NORMAL, speed_min_kmh, speed_max_kmh, f"NORMAL {why}")
    return None


def held_across_restart(hold: AdvisoryHold | None) -> AdvisoryHold | None:
    """The hold a restarted node starts with from a restored (or salvaged) ``hold``: the hold
    when its advisory is a restriction (SPEED_LIMIT, CLOSURE: held, stale, until fresh data
    relaxes it after ``hold_s``), None for a NORMAL or nothing (the node publishes nothing
    until fresh data found a decision: a saved NORMAL may be older than a restriction whose
    save failed)."""
    if hold is None or hold.current is None or hold.current.level == Level.NORMAL:
        return None
    return hold


# -- load / save ------------------------------------------------------------------------------
def _parse(raw: bytes) -> Any:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StateError(f"not UTF-8 (byte {exc.start})") from None
    try:
        return json.loads(text)
    except RecursionError:
        raise StateError("nested too deeply") from None
    except ValueError as exc:
        raise StateError(f"not valid JSON ({exc})") from None


def _corrupt_name(path: Path) -> Path:
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    cand = path.with_name(f"{path.name}.corrupt-{stamp}")
    n = 1
    while cand.exists():
        cand = path.with_name(f"{path.name}.corrupt-{stamp}-{n}")
        n += 1
    return cand


def load_state(path: Path, hold_s: float, speed_min_kmh: float, speed_max_kmh: float,
               extra_keys: Collection[str] = ()) -> StateLoad | None:
    """Read the state file at ``path``; None when there is none.

    A valid file gives its hold (``valid``). An invalid one is moved aside (``moved_to``) and
    gives a hold with the salvaged advisory (:func:`salvage_level`) or None, and ``problem``.
    Never raises for the file's content; an unreadable file (permissions, a directory, a FIFO)
    is reported the same way, left in place if it cannot be moved.
    """
    if not os.path.lexists(path):
        return None
    raw = b""
    try:
        raw = read_regular(path, MAX_STATE_BYTES)
        data = _parse(raw)
        hold = validate_state(data, hold_s, extra_keys)
        return StateLoad(hold, valid=True, extras={k: data[k] for k in extra_keys if k in data})
    except (StateError, FileRefused, OSError) as exc:
        problem = str(exc)
    try:
        text = raw.decode("utf-8", "replace")
    except Exception:  # pragma: no cover
        text = ""
    decision = salvage_level(text, speed_min_kmh, speed_max_kmh)
    moved: Path | None = None
    try:
        target = _corrupt_name(path)
        os.replace(path, target)
        moved = target
    except OSError as exc:
        problem += f"; could not move it aside ({exc.strerror or exc})"
    hold = None if decision is None else AdvisoryHold(hold_s=hold_s, current=decision,
                                                      since_s=math.nan)
    return StateLoad(hold, valid=False, problem=problem, moved_to=moved)


def _strict(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (strict JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value


def state_text(hold: AdvisoryHold, extras: dict[str, Any] | None = None) -> str:
    """The strict-JSON text of ``hold`` (and the caller's ``extras``) as :func:`save_state`
    writes it."""
    data = {**hold.to_json(), **(extras or {})}
    return json.dumps(_strict(data), allow_nan=False, sort_keys=True) + "\n"


def save_state(path: Path, hold: AdvisoryHold, extras: dict[str, Any] | None = None) -> None:
    """Write ``hold`` (and ``extras``: the caller's own top-level keys) to ``path`` atomically
    (temp file, fsync, rename); raises OSError.

    On any error the temporary file is removed and ``path`` keeps its previous content.
    """
    text = state_text(hold, extras).encode("utf-8")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
