"""The advisory policy, table-driven, with a hand-made comfort model whose answers are known.

Comfort model used here (not the project's): OVTV = 0.1 + 0.002·v + c_o·A rises with speed v;
MSI = c_m·A·100/v falls with speed (exposure ∝ 1/v). Limits: OVTV 0.315, MSI 2 %.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vivride_ros.advisory import (
    AdvisoryConfig,
    AdvisoryHold,
    Decision,
    Level,
    VivInput,
    closure_amplitude_m,
    comfort_limit_amplitude_m,
    decide,
    time_to_amplitude_s,
)

CFG = AdvisoryConfig(vehicles=("car", "bus"), speed_min_kmh=40, speed_max_kmh=80, speed_step_kmh=10,
                     ovtv_limit=0.315, msi_limit_percent=2.0, uncertainty_sigma=2.0, hold_s=60)


def comfort(vehicle: str, speeds: np.ndarray, f: float, amp: float) -> tuple[np.ndarray, np.ndarray]:
    c_o = {"car": 0.5, "bus": 0.3}[vehicle]
    c_m = {"car": 10.0, "bus": 20.0}[vehicle]
    return 0.1 + 0.002 * speeds + c_o * amp, c_m * amp * 100.0 / speeds


@pytest.mark.parametrize(
    ("amp", "level", "band"),
    [
        # A=0: OVTV max 0.26, MSI 0 -> everything allowed.
        (0.0, Level.NORMAL, (40, 80)),
        # A=0.03: car OVTV = 0.115+0.002v <= 0.315 for all v<=100; bus MSI = 60/v <= 2 -> v >= 30.
        (0.03, Level.NORMAL, (40, 80)),
        # A=0.05: bus MSI = 100/v <= 2 -> v >= 50; car OVTV 0.125+0.002v <= .315 -> v <= 95; band 50-80.
        (0.05, Level.SPEED_LIMIT, (50, 80)),
        # A=0.08: bus MSI = 160/v -> v >= 80; car OVTV = 0.14+0.002v -> v <= 87.5 -> band 80-80.
        (0.08, Level.SPEED_LIMIT, (80, 80)),
        # A=0.09: bus MSI needs v >= 90 > 80 -> nothing allowed.
        (0.09, Level.CLOSURE, None),
    ],
)
def test_levels_and_bands_follow_the_limits(amp: float, level: Level, band: tuple | None) -> None:
    # f = 0.1 Hz -> closure amplitude 0.4 m, not reached here.
    d = decide(VivInput(frequency_hz=0.1, amplitude_m=amp), comfort, CFG)
    assert d.level == level, d.reason
    if band is None:
        assert math.isnan(d.min_speed_kmh) and math.isnan(d.max_speed_kmh)
    else:
        assert (d.min_speed_kmh, d.max_speed_kmh) == band


def test_closure_when_amplitude_exceeds_code_limit() -> None:
    assert closure_amplitude_m(0.328) == pytest.approx(0.04 / 0.328)
    calm = lambda v, s, f, a: (np.zeros_like(s), np.zeros_like(s))  # noqa: E731
    d = decide(VivInput(frequency_hz=0.4, amplitude_m=0.11), calm, CFG)  # limit 0.1 m
    assert d.level == Level.CLOSURE and "closure amplitude" in d.reason
    d = decide(VivInput(frequency_hz=0.4, amplitude_m=0.09), calm, CFG)
    assert d.level == Level.NORMAL


def test_the_closure_reads_its_own_amplitude_and_never_less_than_comforts() -> None:
    """The closure's amplitude (a young lock-in's, issue 20) closes where comfort's A + 2 sigma
    is under 0.04/f (0.1 m at 0.4 Hz), a comfort decision keeps comfort's amplitude, and a
    closure amplitude below comfort's does not relax the closure. Oracle: 0.04/f."""
    calm = lambda v, s, f, a: (np.zeros_like(s), np.zeros_like(s))  # noqa: E731
    steep = lambda v, s, f, a: (np.zeros_like(s), np.full_like(s, 100.0 * a))  # noqa: E731
    young = VivInput(0.4, 0.09, amplitude_std_m=0.004, amplitude_for_closure_m=0.092,
                     amplitude_for_closure_std_m=0.005)  # 0.098 m for comfort, 0.102 m closure
    d = decide(young, calm, CFG)
    assert d.level == Level.CLOSURE and d.amplitude_m == pytest.approx(0.102)
    assert "0.102 m" in d.reason and "closure amplitude" in d.reason
    d = decide(replace(young, amplitude_for_closure_m=0.0935, amplitude_for_closure_std_m=0.0025),
               steep, CFG)  # the closure's 0.0985 m: under 0.1 m
    assert d.level == Level.CLOSURE and "comfort limits" in d.reason  # (MSI 9.8 % > 2 %)
    assert d.amplitude_m == pytest.approx(0.098)
    low = replace(young, amplitude_m=0.095, amplitude_for_closure_m=0.05)  # 0.103 m comfort's
    assert decide(low, calm, CFG).amplitude_m == pytest.approx(0.103)
    assert decide(low, calm, CFG).level == Level.CLOSURE


def test_uncertainty_is_taken_conservatively() -> None:
    calm = lambda v, s, f, a: (np.zeros_like(s), np.zeros_like(s))  # noqa: E731
    # 0.09 m + 2 x 0.01 m = 0.11 m > 0.1 m at 0.4 Hz.
    d = decide(VivInput(0.4, 0.09, amplitude_std_m=0.01), calm, CFG)
    assert d.level == Level.CLOSURE
    assert d.amplitude_m == pytest.approx(0.11)
    # The closure limit is taken at the lowest plausible frequency: 0.04/0.42 < 0.1 would pass,
    # but f - 2 sigma = 0.38 Hz gives 0.105 m: 0.1 m stays below it, 0.104 m too.
    d = decide(VivInput(0.40, 0.104, frequency_std_hz=0.01), calm, CFG)
    assert d.level == Level.NORMAL and d.closure_amplitude_m == pytest.approx(0.04 / 0.38)
    # The comfort model is evaluated at f - 2 sigma, f and f + 2 sigma; the worst counts.
    seen: list[float] = []

    def spy(v: str, s: np.ndarray, f: float, a: float) -> tuple[np.ndarray, np.ndarray]:
        seen.append(f)
        return np.zeros_like(s), np.where(np.isclose(f, 0.3), 5.0, 0.0) * np.ones_like(s)

    d = decide(VivInput(0.32, 0.01, frequency_std_hz=0.01), spy, CFG)
    assert sorted(set(np.round(seen, 6))) == [0.3, 0.32, 0.34]
    assert d.level == Level.CLOSURE  # MSI 5 % at 0.30 Hz everywhere


def test_no_viv_evaluates_the_road_alone() -> None:
    d = decide(None, comfort, CFG)
    assert d.level == Level.NORMAL and "no VIV" in d.reason
    rough = lambda v, s, f, a: (0.25 + 0.001 * s, np.zeros_like(s))  # noqa: E731
    d = decide(None, rough, CFG)  # 0.25 + 0.001 v <= 0.315 -> v <= 65
    assert d.level == Level.SPEED_LIMIT and (d.min_speed_kmh, d.max_speed_kmh) == (40, 60)


def test_bad_estimate_is_rejected_with_a_named_value() -> None:
    with pytest.raises(ValueError, match="frequency_hz"):
        decide(VivInput(0.0, 0.1), comfort, CFG)
    with pytest.raises(ValueError, match="amplitude_m"):
        decide(VivInput(0.3, -0.1), comfort, CFG)
    with pytest.raises(ValueError, match="speed"):
        AdvisoryConfig(speed_min_kmh=90, speed_max_kmh=80)
    with pytest.raises(ValueError, match="ovtv_limit"):
        AdvisoryConfig(ovtv_limit=0)


def _d(level: Level, lo: float = math.nan, hi: float = math.nan) -> Decision:
    return Decision(level, lo, hi, reason=level.name)


N, S50, S60, C = _d(Level.NORMAL, 40, 80), _d(Level.SPEED_LIMIT, 50, 80), _d(Level.SPEED_LIMIT, 60, 80), _d(Level.CLOSURE)


@pytest.mark.parametrize(
    ("sequence", "expected"),
    [
        # (time, decision or None = stale) -> level/band in force after each step
        ([(0, N), (10, S50), (20, C)], ["NORMAL", "SPEED_LIMIT 50", "CLOSURE"]),  # escalate at once
        ([(0, C), (10, N), (69, N), (70, N)], ["CLOSURE", "CLOSURE", "CLOSURE", "NORMAL"]),  # hold 60 s
        ([(0, C), (10, N), (40, S50), (70, N)], ["CLOSURE"] * 3 + ["SPEED_LIMIT 50"]),  # worst in hold
        ([(0, C), (10, N), (40, C), (100, N)], ["CLOSURE"] * 4),  # re-escalation restarts the hold
        ([(0, C), (10, None), (500, None), (510, N)], ["CLOSURE"] * 4),  # stale never relaxes
        ([(0, S50), (5, S60), (10, S50), (70, S50)],
         ["SPEED_LIMIT 50", "SPEED_LIMIT 60", "SPEED_LIMIT 60", "SPEED_LIMIT 50"]),  # band widens late
    ],
)
def test_hold_escalates_at_once_and_relaxes_after_hold(sequence: list, expected: list[str]) -> None:
    hold = AdvisoryHold(hold_s=60)
    got = []
    for t, d in sequence:
        cur, _ = hold.step(d, t)
        assert cur is not None
        got.append(cur.level.name + ("" if cur.level != Level.SPEED_LIMIT else f" {cur.min_speed_kmh:.0f}"))
    assert got == expected


def test_changed_flag_and_since_time() -> None:
    hold = AdvisoryHold(hold_s=60)
    assert hold.step(N, 0) == (N, True)
    assert hold.step(N, 5)[1] is False
    assert hold.step(S50, 10)[1] is True and hold.since_s == 10
    assert hold.step(None, 20) == (S50, False)


def test_state_survives_a_restart_through_json() -> None:
    import json

    hold = AdvisoryHold(hold_s=60)
    hold.step(decide(VivInput(0.1, 0.05), comfort, CFG), 100.0)
    text = json.dumps(hold.to_json())
    back = AdvisoryHold.from_json(json.loads(text), hold_s=60)
    assert back.current is not None and hold.current is not None
    assert back.current.level == Level.SPEED_LIMIT and back.since_s == 100.0
    assert (back.current.min_speed_kmh, back.current.max_speed_kmh) == (50, 80)
    assert [v.vehicle for v in back.current.vehicle_limits] == ["car", "bus"]
    with pytest.raises(ValueError, match="advisory state"):
        AdvisoryHold.from_json({"current": {"level": "BOGUS"}}, hold_s=60)


def test_a_held_advisory_says_it_is_held_and_what_is_measured_now() -> None:
    """Issue 23: a relaxation under the hold quoted the held amplitude as if measured now. The
    oracle is the two decisions fed in: the band's (0.050 m) and the newest (0.005 m)."""
    band = decide(VivInput(0.1, 0.05), comfort, CFG)
    calm = decide(VivInput(0.1, 0.005), comfort, CFG)
    assert (band.level, calm.level) == (Level.SPEED_LIMIT, Level.NORMAL)
    hold = AdvisoryHold(hold_s=60)
    assert hold.step(band, 0.0)[0] == band  # in force at once: its own reason
    cur, changed = hold.step(calm, 10.0)
    assert cur is not None and not changed and cur.level == Level.SPEED_LIMIT
    assert cur.reason == f"held (60 s hold): {band.reason}; now: {calm.reason}"
    assert "0.050 m" in cur.reason and "0.005 m" in cur.reason.split("; now: ")[1]
    assert (cur.amplitude_m, cur.min_speed_kmh) == (band.amplitude_m, band.min_speed_kmh)
    # Through stale data and a restart (the state file) the hold quotes the decision, not itself.
    assert hold.step(None, 20.0)[0] == cur
    back = AdvisoryHold.from_json(hold.to_json(), hold_s=60)
    for h in (hold, back):
        again, _ = h.step(calm, 30.0)
        assert again is not None and again.reason == f"held (60 s hold): {band.reason}; now: {calm.reason}"
        assert h.step(calm, 90.0)[0] == calm  # relaxed after 60 s of calm: the newest decision
    # An escalation is never "held".
    assert AdvisoryHold(hold_s=60).step(calm, 0.0)[0] == calm
    up = AdvisoryHold(hold_s=60)
    up.step(calm, 0.0)
    assert up.step(band, 5.0)[0] == band


# ------------------------------------------------------------------ issue 9: what was seen, forecast

CALM = lambda v, s, f, a: (np.zeros_like(s), np.zeros_like(s))  # noqa: E731
FCFG = AdvisoryConfig(vehicles=("car", "bus"), speed_min_kmh=40, speed_max_kmh=80, speed_step_kmh=10,
                      uncertainty_sigma=2.0, hold_s=60, clearance_time_s=150.0, growth_sigma=3.0,
                      forecast_min_fraction=0.5, forecast_persist_s=60.0)


def test_reason_says_what_was_seen_whether_classified_or_not() -> None:
    seen = decide(VivInput(0.381, 0.2, classified=False), CALM, FCFG)
    assert seen.level == Level.CLOSURE
    assert seen.reason.startswith("deck motion 0.381 Hz, 0.200 m") and "not yet classified as VIV" in seen.reason
    viv = decide(VivInput(0.381, 0.2), CALM, FCFG)
    assert viv.level == Level.CLOSURE and viv.reason.startswith("VIV 0.381 Hz")


def test_time_to_amplitude_is_the_linear_extrapolation_or_nan() -> None:
    assert time_to_amplitude_s(0.06, 0.001, 0.0001, 0.1, 3.0) == pytest.approx(40.0)
    assert time_to_amplitude_s(0.12, 0.001, 0.0001, 0.1, 3.0) == 0.0           # already above
    assert math.isnan(time_to_amplitude_s(0.06, 0.001, 0.0004, 0.1, 3.0))      # 2.5 sigma only
    assert math.isnan(time_to_amplitude_s(0.06, -0.001, 0.0001, 0.1, 3.0))     # decaying
    assert math.isnan(time_to_amplitude_s(0.06, 0.001, 0.0001, math.nan, 3.0))  # no limit


@pytest.mark.parametrize(
    ("amp", "growth", "growth_std", "growing_for", "level"),
    [
        # f = 0.4 Hz: closure 0.1 m. 0.06 + 2 x 0.001 m = 0.062 m, growing 0.5 mm/s: 76 s < 150 s
        (0.06, 0.0005, 0.00005, 90.0, Level.CLOSURE),
        (0.06, 0.0002, 0.00005, 90.0, Level.NORMAL),    # 190 s: after the deck could be cleared
        (0.06, 0.0005, 0.0002, 90.0, Level.NORMAL),     # 2.5 sigma: not significant
        (0.06, 0.0005, 0.00005, 30.0, Level.NORMAL),    # growing for 30 s only (buffeting rises too)
        (0.04, 0.001, 0.00005, 90.0, Level.NORMAL),     # 0.042 m < half the closure amplitude
    ],
)
def test_closure_forecast_escalates_only_on_significant_persistent_growth(
        amp: float, growth: float, growth_std: float, growing_for: float, level: Level) -> None:
    d = decide(VivInput(0.4, amp, amplitude_std_m=0.001, growth_rate_m_s=growth,
                        growth_rate_std_m_s=growth_std, growing_for_s=growing_for), CALM, FCFG)
    assert d.level == level, d.reason
    if level == Level.CLOSURE:
        assert "forecast in 76 s" in d.reason and "150 s" in d.reason
        assert not any(v.allowed for v in d.vehicle_limits)
    # the published forecast is at the nominal amplitude, whatever the level
    expected = (0.1 - amp) / growth if growth > 3 * growth_std else math.nan
    assert d.time_to_closure_s == pytest.approx(expected, nan_ok=True)


def test_comfort_limit_amplitude_is_where_the_comfort_model_starts_to_restrict() -> None:
    # hand-made model above: the bus's MSI = 20 A 100 / v reaches 2 % at 40 km/h for A = 0.04 m
    # (the car's OVTV 0.1 + 0.002 v + 0.5 A reaches 0.315 at 80 km/h only for A = 0.11 m)
    assert comfort_limit_amplitude_m(0.1, comfort, CFG) == pytest.approx(0.04, rel=2e-3)
    assert math.isnan(comfort_limit_amplitude_m(0.1, CALM, CFG))  # nothing below the closure amplitude
