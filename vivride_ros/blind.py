"""What the advisory does while the node is blind to a bridge mode (issue 20). Pure, no ROS.

The node is **blind** while some bridge mode in the estimator band is observed by no healthy
sensor (:mod:`vivride_ros.estimation.observability`): its data say nothing about that mode, so
they can neither found "no VIV" for it nor relax the advisory. While blind:

* :func:`gate`: a decision passes only where it restricts at least as much as the advisory in
  force (the observed modes can still escalate it, at once); a less restrictive one is withheld
  (the advisory in force is held, ``stale_data``, and the de-escalation hold restarts: relaxing
  needs ``hold_s`` of evidence once the modes are observed again). Nothing in force (a start):
  only a restriction passes, never NORMAL. (The pipeline does not gate while the whole estimator
  is only warming up, every sensor filling its window after a start or a gap: the safety path
  then sees every sensor's partial data, and no NORMAL is founded before a full window anyway.)
* :func:`precaution`: with ``blind_policy`` ``speed_limit`` or ``closure``, once blind for
  ``blind_after_s`` without a break, a precautionary SPEED_LIMIT (the lowest posted speed only)
  or CLOSURE is decided, merged with the measured decision; ``hold`` (the default) decides none.
* :func:`annotate`: the advisory published carries ``blind`` and the unobserved modes, and its
  reason says so first (a held NORMAL reads "blind: ... NORMAL held", never plain "no VIV").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .advisory import AdvisoryConfig, Decision, Level, VehicleLimit, _key, merge_restrictive, more_restrictive
from .estimation.observability import Observability

#: ``blind_policy`` values.
BLIND_POLICIES = ("hold", "speed_limit", "closure")
#: Default ``blind_after_s``: a precautionary restriction (policy ``speed_limit``/``closure``)
#: after this long blind, s (the default de-escalation hold).
DEFAULT_BLIND_AFTER_S = 300.0


@dataclass(frozen=True)
class BlindPolicy:
    """``blind_policy`` and ``blind_after_s`` (node parameters of the same names)."""

    policy: str = "hold"
    after_s: float = DEFAULT_BLIND_AFTER_S

    def __post_init__(self) -> None:
        if self.policy not in BLIND_POLICIES:
            raise ValueError(f"blind_policy: must be one of {', '.join(BLIND_POLICIES)}, "
                             f"got {self.policy!r}")
        if not (math.isfinite(self.after_s) and self.after_s >= 0):
            raise ValueError(f"blind_after_s: must be >= 0, got {self.after_s!r}")


@dataclass(frozen=True)
class BlindStatus:
    """The node's blindness at one full update.

    ``unobserved``: the unobserved modes (``"V8 0.328 Hz"``); ``restoring``: per unobserved mode,
    the ids of the sensors that would restore it, comma-separated ('' none: a layout fault);
    ``since_s``: since when it is blind for a cause other than windows still filling (NaN: not
    blind, or only warming up: ``warming_up``); ``text``: one sentence naming the modes and why
    the sensors are out (for reasons and /diagnostics).
    """

    blind: bool = False
    unobserved: tuple[str, ...] = ()
    restoring: tuple[str, ...] = ()
    since_s: float = math.nan
    text: str = ""
    warming_up: bool = False

    def blind_for_s(self, now_s: float) -> float:
        """How long the node has been blind at ``now_s``, s (0 when not blind or only warming
        up)."""
        return max(0.0, now_s - self.since_s) if self.blind and math.isfinite(self.since_s) else 0.0


NOT_BLIND = BlindStatus()


class BlindWatch:
    """Since when the node is blind (one time: bounded state).

    The clock starts at the first full update that is blind for a cause other than windows
    still filling (a start, or the return after a gap, is not a blindness of its own: every
    sensor is filling then, and no NORMAL is founded anyway), and runs on, also while the
    sensors that would restore the modes fill their windows again, until an update is not
    blind."""

    def __init__(self) -> None:
        self.since_s = math.nan

    def update(self, obs: Observability | None, now_s: float,
               why_out: dict[str, str] | None = None) -> BlindStatus:
        """The status at a full update at ``now_s`` from its observability (None: no bridge
        modes configured, never blind); ``why_out``: sensor id -> why it is not evidence
        (``filling``: its window is still filling)."""
        if obs is None or not obs.blind:
            self.since_s = math.nan
            return NOT_BLIND
        why = why_out or {}
        modes = obs.unobserved
        warming = all(m.restoring and all(why.get(s) == "filling" for s in m.restoring)
                      for m in modes)
        if now_s < self.since_s or (math.isnan(self.since_s) and not warming):
            self.since_s = now_s
        return BlindStatus(True, tuple(m.label for m in modes),
                           tuple(",".join(m.restoring) for m in modes), self.since_s,
                           obs.describe(why_out), warming)


def gate(decision: Decision | None, current: Decision | None, blind: bool) -> Decision | None:
    """The decision the hold may take while ``blind``: ``decision`` when it restricts at least as
    much as ``current``; their merge when that restricts more than ``current`` alone (a speed
    band partly inside the one in force); else None (withheld: the advisory in force holds)."""
    if not blind or decision is None:
        return decision
    if current is None:
        return None if decision.level == Level.NORMAL else decision
    if more_restrictive(decision, current):
        return decision
    merged = merge_restrictive(current, decision)
    return merged if _key(merged) != _key(current) else None


def precaution(status: BlindStatus, policy: BlindPolicy, cfg: AdvisoryConfig,
               now_s: float) -> Decision | None:
    """The precautionary decision of ``policy`` at ``now_s`` (None: none due)."""
    if (policy.policy == "hold" or not status.blind
            or status.blind_for_s(now_s) < policy.after_s):
        return None
    why = (f"blind for {status.blind_for_s(now_s):.0f} s to {', '.join(status.unobserved)} (no "
           f"healthy sensor observes it): precautionary {policy.policy.upper()} (blind_policy "
           f"{policy.policy}, blind_after_s {policy.after_s:g})")
    if policy.policy == "closure":
        return Decision(Level.CLOSURE, math.nan, math.nan, why,
                        vehicle_limits=tuple(VehicleLimit(v, False, math.nan, math.nan)
                                             for v in cfg.vehicles))
    lo = float(cfg.speed_min_kmh)
    return Decision(Level.SPEED_LIMIT, lo, lo, f"{why}: keep {lo:.0f}-{lo:.0f} km/h",
                    vehicle_limits=tuple(VehicleLimit(v, True, lo, lo) for v in cfg.vehicles))


def with_precaution(decision: Decision | None, status: BlindStatus, policy: BlindPolicy,
                    cfg: AdvisoryConfig, now_s: float) -> Decision | None:
    """``decision`` merged with the precaution due (the more restrictive of the two)."""
    p = precaution(status, policy, cfg, now_s)
    if p is None:
        return decision
    return p if decision is None else merge_restrictive(decision, p)


def annotate(decision: Decision | None, status: BlindStatus, held: bool) -> Decision | None:
    """The advisory as published while blind: its reason led by the unobserved modes (while only
    warming up, by how many are not yet observed). ``held``: the advisory in force is not this
    step's decision (it is held: the data cannot relax it); else it was decided now from the
    observed modes. A precaution's reason is left as it is."""
    if decision is None or not status.blind or decision.reason.startswith("blind"):
        return decision
    modes = ", ".join(status.unobserved)
    if status.warming_up:  # a start or the return after a gap: every window still filling
        what = (f"{decision.level.name} held" if held else decision.reason)
        tail = f"; last founded on: {decision.reason}" if held else ""
        return replace(decision, reason=f"warming up, {len(status.unobserved)} mode(s) not yet "
                                        f"observed by a full window: {what}{tail}")
    if held:
        reason = (f"blind to {modes} (no healthy sensor observes it): {decision.level.name} held, "
                  f"the data cannot relax it; last founded on: {decision.reason}")
    else:
        reason = (f"blind to {modes} (no healthy sensor observes it): {decision.reason}; from "
                  "the observed modes, it cannot relax while blind")
    return replace(decision, reason=reason)
