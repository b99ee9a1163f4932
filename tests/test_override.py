"""Operator override merged with the automatic advisory (pure): floors, confirmed releases,
expiry, and the state-file form."""

from __future__ import annotations

import json
import math

import pytest

from vivride_ros.advisory import AdvisoryConfig, Decision, Level, more_restrictive
from vivride_ros.override import (
    MAX_DURATION_S,
    OverrideRefused,
    Source,
    effective,
    make_override,
    override_from_json,
)

CFG = AdvisoryConfig()


def auto(level: Level, lo: float = math.nan, hi: float = math.nan) -> Decision:
    if level == Level.NORMAL:
        lo, hi = 40.0, 80.0
    return Decision(level, lo, hi, f"automatic {level.name}", frequency_hz=0.328, amplitude_m=0.2,
                    closure_amplitude_m=0.122)


def test_a_manual_closure_is_a_floor_that_measured_motion_can_only_tighten() -> None:
    ov = make_override(Level.CLOSURE, "deck inspection", 600.0, "alice", 1000.0, auto(Level.NORMAL), CFG)
    e = effective(ov, auto(Level.NORMAL), 1100.0)
    assert (e.decision.level, e.source, e.decision.reason) == (Level.CLOSURE, Source.MANUAL, "deck inspection")
    assert e.decision.frequency_hz == 0.328  # the automatic estimate stays visible
    assert all(not v.allowed for v in e.decision.vehicle_limits)
    limit = make_override(Level.SPEED_LIMIT, "works", 600.0, "bob", 1000.0, auto(Level.NORMAL), CFG,
                          50.0, 70.0)
    tighter = effective(limit, auto(Level.SPEED_LIMIT, 55.0, 80.0), 1100.0)
    assert tighter.source == Source.AUTOMATIC and (tighter.decision.min_speed_kmh,
                                                    tighter.decision.max_speed_kmh) == (55.0, 70.0)
    assert effective(limit, auto(Level.CLOSURE), 1100.0).decision.level == Level.CLOSURE
    for a in (None, auto(Level.NORMAL), auto(Level.SPEED_LIMIT, 45, 80), auto(Level.CLOSURE)):
        got = effective(ov, a, 1200.0).decision
        assert a is None or more_restrictive(got, a)  # a floor is never below the automatic


def test_releasing_an_automatic_closure_needs_confirmation_and_ends_on_a_new_escalation() -> None:
    closure = auto(Level.CLOSURE)
    with pytest.raises(OverrideRefused, match="would release the automatic CLOSURE.*confirm_release"):
        make_override(Level.NORMAL, "false alarm: sensor 3 loose", 600.0, "alice", 0.0 + 10, closure, CFG)
    ov = make_override(Level.NORMAL, "false alarm: sensor 3 loose", 600.0, "alice", 10.0, closure, CFG,
                       confirm_release=True)
    assert ov.release_ceiling == Level.CLOSURE
    e = effective(ov, closure, 20.0)
    assert (e.decision.level, e.source) == (Level.NORMAL, Source.MANUAL)
    part = make_override(Level.NORMAL, "false alarm", 600.0, "alice", 10.0, auto(Level.SPEED_LIMIT, 50, 80),
                         CFG, confirm_release=True)
    assert effective(part, auto(Level.SPEED_LIMIT, 60, 80), 20.0).source == Source.MANUAL
    ended = effective(part, closure, 20.0)  # escalated beyond what was released
    assert ended.decision is closure and ended.source == Source.AUTOMATIC and "escalated" in ended.ended


def test_an_override_expires_and_bad_requests_are_refused_by_name() -> None:
    ov = make_override(Level.CLOSURE, "inspection", 60.0, "alice", 100.0, None, CFG)
    assert effective(ov, None, 159.9).source == Source.MANUAL
    e = effective(ov, auto(Level.NORMAL), 160.0)
    assert e.source == Source.AUTOMATIC and e.decision.level == Level.NORMAL and "expired" in e.ended
    for kwargs, match in [({"duration_s": 0.0}, "duration_s"), ({"duration_s": MAX_DURATION_S + 1}, "duration_s"),
                          ({"reason": " "}, "reason"), ({"operator": ""}, "operator"),
                          ({"level": 7}, "level")]:
        args = {"level": Level.CLOSURE, "reason": "r", "duration_s": 10.0, "operator": "o", **kwargs}
        with pytest.raises(OverrideRefused, match=match):
            make_override(args["level"], args["reason"], args["duration_s"], args["operator"], 0.0, None, CFG)
    with pytest.raises(OverrideRefused, match="within the posted range 40-80"):
        make_override(Level.SPEED_LIMIT, "r", 10.0, "o", 0.0, None, CFG, 30.0, 60.0)


def test_the_state_file_form_round_trips_as_strict_json_and_is_validated() -> None:
    ov = make_override(Level.SPEED_LIMIT, "works on lane 2", 3600.0, "bob", 5000.0, auto(Level.NORMAL),
                       CFG, 40.0, 60.0)
    text = json.dumps(ov.to_json(), allow_nan=False)
    back = override_from_json(json.loads(text), CFG)
    assert back == ov
    assert override_from_json(None, CFG) is None
    bad = [({"level": "PANIC"}, "override.level"), ({"expires_s": 1e12}, "expires_s"),
           ({"operator": 3}, "override.operator"), ({"extra": 1}, "unknown field"),
           ({"min_speed_kmh": None}, "SPEED_LIMIT needs")]
    for change, match in bad:
        with pytest.raises(ValueError, match=match):
            override_from_json({**ov.to_json(), **change}, CFG)
    with pytest.raises(ValueError, match="must be an object"):
        override_from_json([1], CFG)
