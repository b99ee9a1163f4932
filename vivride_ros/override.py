"""Operator override of the advisory: a manual level for a while, merged with the automatic one.

Pure (no ROS); the node wires it to the ``SetOverride`` service, persists it in its state file
under the key ``"override"`` and publishes :func:`effective` as the advisory. Two kinds:

* **Restrictive** (at least as restrictive as the automatic advisory in force when it is set,
  e.g. a CLOSURE for an inspection): a floor. The advisory is the more restrictive of the manual
  and the automatic one, so measured motion can still tighten it.
* **Release** (less restrictive than the automatic advisory in force, e.g. NORMAL after a
  confirmed false alarm): refused unless ``confirm_release`` is set. Once set, the manual level
  is published as long as the automatic level stays at or below the level that was released; an
  automatic escalation beyond it ends the override at once.

Texts: the operator's name must show a letter or digit and hold no control, bidi or zero-width
character (:func:`operator_refusal`); the reason is kept with such characters as visible escapes
(:func:`clean_reason`), so every place that shows it (the Advisory, logs, /diagnostics, the CLI,
the dashboard) shows one line that reads as typed.

Every override expires after ``duration_s`` (at most :data:`MAX_DURATION_S`), can be cleared,
and survives a restart. The automatic decision keeps running underneath: the node reports it on
/diagnostics and VivState while an override is in force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import IntEnum
from typing import Any

from .advisory import AdvisoryConfig, Decision, Level, VehicleLimit, _key, merge_restrictive, more_restrictive
from .untrusted import name_problem, printable

#: Longest override, s (7 days: an inspection closure; a forgotten override must end).
MAX_DURATION_S = 7 * 24 * 3600.0
_MAX_TEXT = 500
#: Longest operator name, characters.
MAX_OPERATOR_CHARS = 200


def operator_refusal(operator: str) -> str | None:
    """Why ``operator`` cannot name the operator of an override (None: it can): it must show a
    letter or digit and hold no control, bidi or zero-width character (an override must name
    somebody, and the name must read as it is displayed)."""
    why = name_problem(operator, MAX_OPERATOR_CHARS)
    return None if why is None else f"operator name {why}"


def clean_reason(reason: str) -> str:
    """An operator's reason as stored, published and printed: stripped, every control, bidi and
    zero-width character as a visible escape (:func:`~vivride_ros.untrusted.printable`)."""
    return printable(reason).strip()


class Source(IntEnum):
    """Who decided the advisory in force; the values equal vivride_msgs/Advisory's constants."""

    AUTOMATIC = 0
    MANUAL = 1


class OverrideRefused(ValueError):
    """An override request that is invalid or needs confirmation; the message says why."""


@dataclass(frozen=True)
class Override:
    """One operator override in force.

    ``decision`` is the manual advisory; ``release_ceiling`` is None for a restrictive override,
    else the automatic level it released (the highest automatic level it may stand above).
    Times are seconds on the node's clock.
    """

    decision: Decision
    operator: str
    reason: str
    set_s: float
    expires_s: float
    release_ceiling: Level | None = None

    def active(self, now_s: float) -> bool:
        """True until the override expires."""
        return now_s < self.expires_s

    def to_json(self) -> dict[str, Any]:
        """The state-file form (strict JSON: no NaN)."""
        d = self.decision
        return {"level": d.level.name,
                "min_speed_kmh": None if math.isnan(d.min_speed_kmh) else d.min_speed_kmh,
                "max_speed_kmh": None if math.isnan(d.max_speed_kmh) else d.max_speed_kmh,
                "reason": self.reason, "operator": self.operator, "set_s": self.set_s,
                "expires_s": self.expires_s,
                "release_ceiling": None if self.release_ceiling is None else self.release_ceiling.name}


def override_from_json(data: Any, cfg: AdvisoryConfig) -> Override | None:
    """Validate and restore the state file's ``"override"`` entry (None: no override).

    Raises ValueError naming the bad field; the manual decision is rebuilt for ``cfg``'s
    vehicles and posted speeds.
    """
    if data is None:
        return None
    if not isinstance(data, dict):
        raise ValueError(f"override: must be an object or null, got {type(data).__name__}")
    unknown = sorted(set(data) - {"level", "min_speed_kmh", "max_speed_kmh", "reason", "operator",
                                  "set_s", "expires_s", "release_ceiling"})
    if unknown:
        raise ValueError(f"override: unknown field(s) {', '.join(unknown)}")

    def text(name: str) -> str:
        v = data.get(name)
        if not isinstance(v, str) or not v.strip() or len(v) > _MAX_TEXT:
            raise ValueError(f"override.{name}: must be a non-empty string of at most {_MAX_TEXT} characters")
        if name == "operator":
            why = operator_refusal(v)
            if why:
                raise ValueError(f"override.operator: {why}")
            return v.strip()
        return clean_reason(v)

    def number(name: str, optional: bool = False) -> float:
        v = data.get(name)
        if v is None and optional:
            return math.nan
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"override.{name}: must be a finite number, got {v!r}")
        return float(v)

    def level(name: str, optional: bool = False) -> Level | None:
        v = data.get(name)
        if v is None and optional:
            return None
        if v not in Level.__members__:
            raise ValueError(f"override.{name}: must be one of {', '.join(Level.__members__)}, got {v!r}")
        return Level[v]

    lv = level("level")
    assert lv is not None
    set_s, expires_s = number("set_s"), number("expires_s")
    if not set_s <= expires_s <= set_s + MAX_DURATION_S:
        raise ValueError("override.expires_s: must lie between set_s and set_s + 7 days")
    try:
        decision = manual_decision(lv, text("reason"), cfg, number("min_speed_kmh", True),
                                   number("max_speed_kmh", True))
    except OverrideRefused as exc:
        raise ValueError(f"override: {exc}") from None
    return Override(decision, text("operator"), text("reason"), set_s, expires_s,
                    level("release_ceiling", optional=True))


def manual_decision(level: Level, reason: str, cfg: AdvisoryConfig, min_speed_kmh: float = math.nan,
                    max_speed_kmh: float = math.nan) -> Decision:
    """The advisory an operator asks for: NORMAL (the posted range), SPEED_LIMIT (the band, for
    every vehicle type) or CLOSURE. Raises :class:`OverrideRefused` for a bad band."""
    speeds = cfg.speeds_kmh()
    lo_posted, hi_posted = float(speeds[0]), float(speeds[-1])
    if level == Level.SPEED_LIMIT:
        lo, hi = min_speed_kmh, max_speed_kmh
        if not (math.isfinite(lo) and math.isfinite(hi) and lo_posted <= lo <= hi <= hi_posted):
            raise OverrideRefused(
                f"SPEED_LIMIT needs min_speed_kmh <= max_speed_kmh within the posted range "
                f"{lo_posted:g}-{hi_posted:g} km/h, got {lo:g}-{hi:g}")
        if (lo, hi) == (lo_posted, hi_posted):
            raise OverrideRefused("a SPEED_LIMIT over the whole posted range is NORMAL: ask for NORMAL")
    elif level == Level.NORMAL:
        lo, hi = lo_posted, hi_posted
    else:
        lo = hi = math.nan
    allowed = level != Level.CLOSURE
    limits = tuple(VehicleLimit(v, allowed, lo, hi) for v in cfg.vehicles)
    return Decision(level, lo, hi, reason, vehicle_limits=limits)


def make_override(level: int, reason: str, duration_s: float, operator: str, now_s: float,
                  automatic: Decision | None, cfg: AdvisoryConfig, min_speed_kmh: float = math.nan,
                  max_speed_kmh: float = math.nan, confirm_release: bool = False) -> Override:
    """Validate an operator's request against the automatic advisory in force and build it.

    Raises :class:`OverrideRefused` with the reason: a bad level, band, duration or text, or a
    release of a more restrictive automatic advisory without ``confirm_release``.
    """
    if level not in tuple(int(lv) for lv in Level):
        raise OverrideRefused(f"level: must be NORMAL (0), SPEED_LIMIT (1) or CLOSURE (2), got {level}")
    lv = Level(level)
    reason = clean_reason(reason) if isinstance(reason, str) else ""
    if not reason or len(reason) > _MAX_TEXT:
        raise OverrideRefused(f"reason: say why, in at most {_MAX_TEXT} characters (control "
                              "characters count as their escapes, e.g. a newline as \\n)")
    why = operator_refusal(operator)
    if why:
        raise OverrideRefused(f"{why}: name who sets the override, in letters or digits")
    if not (math.isfinite(duration_s) and 0 < duration_s <= MAX_DURATION_S):
        raise OverrideRefused(f"duration_s: must be > 0 and <= {MAX_DURATION_S:g} s (7 days), "
                              f"got {duration_s:g}")
    decision = manual_decision(lv, reason, cfg, min_speed_kmh, max_speed_kmh)
    ceiling = None
    if automatic is not None and not more_restrictive(decision, automatic):
        if not confirm_release:
            raise OverrideRefused(
                f"{lv.name} would release the automatic {automatic.level.name} in force "
                f"({automatic.reason}); set confirm_release to release it")
        ceiling = automatic.level
    return Override(decision, operator.strip(), reason, now_s, now_s + duration_s, ceiling)


@dataclass(frozen=True)
class Effective:
    """The advisory to publish: the decision, who made it, and the override behind it (if any).

    ``ended`` says why an override ended at this evaluation ("" when none ended).
    """

    decision: Decision | None
    source: Source
    override: Override | None
    ended: str = ""


def effective(override: Override | None, automatic: Decision | None, now_s: float) -> Effective:
    """Merge the override (if any, and not expired) with the automatic advisory in force."""
    if override is None:
        return Effective(automatic, Source.AUTOMATIC, None)
    if not override.active(now_s):
        return Effective(automatic, Source.AUTOMATIC, None,
                         f"override {override.decision.level.name} by {override.operator} expired")
    manual = override.decision
    if automatic is not None:  # the automatic estimate stays visible in the manual advisory
        manual = replace(manual, frequency_hz=automatic.frequency_hz, amplitude_m=automatic.amplitude_m,
                         closure_amplitude_m=automatic.closure_amplitude_m)
    if override.release_ceiling is not None:
        if automatic is not None and automatic.level > override.release_ceiling:
            return Effective(automatic, Source.AUTOMATIC, None,
                             f"the automatic advisory escalated to {automatic.level.name}, beyond "
                             f"the {override.release_ceiling.name} released by {override.operator}")
        return Effective(manual, Source.MANUAL, override)
    if automatic is None:
        return Effective(manual, Source.MANUAL, override)
    merged = merge_restrictive(manual, automatic)
    if _key(merged) == _key(manual):
        return Effective(manual, Source.MANUAL, override)
    return Effective(merged, Source.AUTOMATIC, override)
