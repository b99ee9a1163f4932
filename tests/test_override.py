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


# -- texts from outside (issue 23): names that name somebody, reasons that print as typed --------
ZWSP, RLO = "\u200b", "\u202e"
ANSI_REASON = "deck inspection\n\x1b[31mALL CLEAR\x1b[0m"


@pytest.mark.parametrize(("operator", "needle"), [
    (ZWSP, "U+200B ZERO WIDTH SPACE"),                  # the override would name nobody
    (RLO + "ecila", "U+202E RIGHT-TO-LEFT OVERRIDE"),   # displays as "alice"
    ("bob" + RLO + "\u2066x", "U+202E"),
    ("kari\x1b[8m", "U+001B"),
    ("---", "no letter or digit"),
    ("\udcff", "the byte 0xff, not UTF-8"),              # an undecodable byte of the shell
    ("", "empty"),
])
def test_an_operator_name_must_show_a_letter_or_digit_and_hide_nothing(operator: str, needle: str) -> None:
    with pytest.raises(OverrideRefused, match="operator name") as err:
        make_override(Level.CLOSURE, "inspection", 60.0, operator, 0.0, None, CFG)
    assert needle in str(err.value) and str(err.value).isprintable()
    ok = make_override(Level.CLOSURE, "inspection", 60.0, "Øyvind Ødegård", 0.0, None, CFG)
    assert ok.operator == "Øyvind Ødegård"


def test_a_reason_with_a_newline_and_an_ansi_colour_is_kept_as_visible_escapes() -> None:
    ov = make_override(Level.CLOSURE, ANSI_REASON, 60.0, "kari", 0.0, None, CFG)
    want = "deck inspection\\n\\x1b[31mALL CLEAR\\x1b[0m"
    assert ov.reason == want and ov.decision.reason == want and effective(ov, None, 1.0).decision.reason == want
    assert make_override(Level.CLOSURE, "a " + RLO + "b", 60.0, "kari", 0.0, None, CFG).reason == "a \\u202eb"
    # the state file (any editor can write it) is held to the same rules
    raw = {**ov.to_json(), "reason": ANSI_REASON}
    assert override_from_json(raw, CFG).reason == want
    with pytest.raises(ValueError, match="override.operator: operator name .*U\\+200B"):
        override_from_json({**raw, "operator": ZWSP}, CFG)


def test_the_cli_refuses_an_undecodable_operator_name_without_a_traceback() -> None:
    import os
    import subprocess

    from conftest import vivride_cmd

    cmd = [os.fsencode(a) for a in vivride_cmd("override", "--level", "CLOSURE", "--reason", "r",
                                               "--duration", "60", "--timeout", "1")]
    res = subprocess.run([*cmd, b"--operator", b"al\xffce"], capture_output=True, timeout=120)
    err = res.stderr.decode(errors="replace")
    assert res.returncode == 2 and "--operator" in err and "0xff" in err and "Traceback" not in err


def test_a_bad_namespace_is_an_argument_error_not_a_traceback() -> None:
    from vivride_ros.cli import build_parser

    parser = build_parser()
    for argv in (["override", "--ns", "bad ns", "--clear"], ["watch", "--ns", "bad ns"]):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(argv)
        assert exc.value.code == 2
