"""Comfort over a crossing and over every component at once (issue 21), at the policy level, with
a hand-made linear comfort model whose limits are known in closed form.

Model (not the project's): for a vehicle at speed v and a deck of tones (f_j, A_j),
OVTV^2 = R_O^2 + sum_j A_j^2 c(f_j) (v / 80) and MSDV^2 = R_M^2 + sum_j A_j^2 d(f_j) (40 / v),
MSI = MSDV / 3 %. A tone alone reaches the OVTV limit at A = sqrt((L_O^2 - R_O^2) / (c v / 80))
and the MSI limit at A = sqrt(((3 L_M)^2 - R_M^2) / (d 40 / v)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from vivride_ros.advisory import (
    AdvisoryConfig,
    CrossingMotion,
    Level,
    VivInput,
    closure_decision,
    decide,
    decide_crossing,
)
from vivride_ros.comfort.joint import ComfortParts, joint_comfort

CFG = AdvisoryConfig(vehicles=("car",), speed_min_kmh=40, speed_max_kmh=80, speed_step_kmh=10,
                     ovtv_limit=0.315, msi_limit_percent=1.0, uncertainty_sigma=2.0)
R_O, R_M = 0.2, 0.5
C = {0.2: 1.0, 0.3: 2.0}  # OVTV^2 per m^2 at 80 km/h
D = {0.2: 600.0, 0.3: 900.0}  # MSDV^2 per m^2 at 40 km/h


@dataclass
class _Arrays:
    ovtv: np.ndarray
    msdv: np.ndarray
    msi_percent: np.ndarray
    exposure_s: np.ndarray


def model(vehicle: str, speeds: np.ndarray, f: float, amp: float) -> _Arrays:
    a2 = amp * amp if math.isfinite(f) and amp > 0 else 0.0
    c, d = (C[round(f, 3)], D[round(f, 3)]) if a2 else (0.0, 0.0)
    o = np.sqrt(R_O**2 + a2 * c * speeds / 80.0)
    m = np.sqrt(R_M**2 + a2 * d * 40.0 / speeds)
    return _Arrays(o, m, m / 3.0, 1650.0 / (speeds / 3.6))


def msi_limit_amplitude(f: float, v: float) -> float:
    return math.sqrt(((3.0 * CFG.msi_limit_percent) ** 2 - R_M**2) / (D[f] * 40.0 / v))


def ovtv_limit_amplitude(f: float, v: float) -> float:
    return math.sqrt((CFG.ovtv_limit**2 - R_O**2) / (C[f] * v / 80.0))


def _sustained(f: float, amp: float) -> CrossingMotion:
    n = CFG.speeds_kmh().size
    return CrossingMotion(VivInput(f, amp), (amp * amp,) * n, (0.0,) * n, True)


@pytest.fixture()
def parts() -> ComfortParts:
    return ComfortParts(model, CFG.speeds_kmh(), CFG.vehicles)


def test_the_parts_read_back_from_an_evaluator_are_its_closed_form(parts) -> None:
    s = CFG.speeds_kmh()
    r = parts.road("car")
    assert r.ovtv2 == pytest.approx(np.full(s.size, R_O**2))
    assert r.msdv2 == pytest.approx(np.full(s.size, R_M**2))
    assert r.km == pytest.approx(np.full(s.size, 1 / 3))
    t = parts.tone("car", 0.2)
    assert t.ovtv2 == pytest.approx(C[0.2] * s / 80.0) and t.msdv2 == pytest.approx(D[0.2] * 40.0 / s)
    j = joint_comfort(r, [parts.tone("car", 0.3), t], [0.01, 0.04])
    assert j.msdv == pytest.approx(np.sqrt(R_M**2 + 0.01 * D[0.3] * 40 / s + 0.04 * D[0.2] * 40 / s))


def test_two_tones_each_under_its_limit_restrict_together_and_the_reason_names_both(parts) -> None:
    # MSI governs at 40 km/h for both tones here; each at 0.8 of its own limit amplitude
    a1, a2 = 0.8 * msi_limit_amplitude(0.3, 40), 0.8 * msi_limit_amplitude(0.2, 40)
    assert a1 < ovtv_limit_amplitude(0.3, 80) and a2 < ovtv_limit_amplitude(0.2, 80)
    for f, a in ((0.3, a1), (0.2, a2)):
        alone, _ = decide_crossing([_sustained(f, a)], parts, CFG)
        assert alone.level == Level.NORMAL, alone.reason
        # the one-component rule of the amplitude of now gives the same
        assert decide(VivInput(f, a), lambda v, s, f_, a_: (model(v, s, f_, a_).ovtv,
                                                            model(v, s, f_, a_).msi_percent),
                      CFG).level == Level.NORMAL
    both, joint = decide_crossing([_sustained(0.3, a1), _sustained(0.2, a2)], parts, CFG)
    # 0.64 + 0.64 of the deck's MSI budget at 40 km/h: above; at 50 km/h (x 40/50): 1.02 above;
    # at 60 km/h 0.85: met
    assert both.level == Level.SPEED_LIMIT and (both.min_speed_kmh, both.max_speed_kmh) == (60, 80)
    assert "0.300 Hz" in both.reason and "0.200 Hz" in both.reason and "together" in both.reason
    assert "MSI" in both.reason and "at 50 km/h" in both.reason
    assert joint.msi_percent[0, 0] == pytest.approx(
        math.sqrt(R_M**2 + 2 * 0.64 * ((3.0 * CFG.msi_limit_percent) ** 2 - R_M**2)) / 3)


def test_closure_stays_on_the_amplitude_of_now_whatever_the_crossing_says(parts) -> None:
    n = CFG.speeds_kmh().size
    # 0.15 m now at 0.3 Hz (closure 0.133 m), but a tiny equivalent over the crossing
    now = VivInput(0.3, 0.15, classified=False)
    calm = CrossingMotion(now, (1e-6,) * n, (0.0,) * n, False)
    d, _ = decide_crossing([_sustained(0.2, 0.001), calm], parts, CFG)
    assert d.level == Level.CLOSURE
    assert d == closure_decision(now, CFG)
    assert d.reason == "deck motion 0.300 Hz, 0.150 m (conservative; not yet classified as VIV) " \
                       "exceeds the closure amplitude 0.133 m"
    # and the forecast escalation
    rising = VivInput(0.3, 0.1, growth_rate_m_s=0.001, growth_rate_std_m_s=1e-5, growing_for_s=90.0)
    d, _ = decide_crossing([CrossingMotion(rising, (1e-6,) * n, (0.0,) * n, False)], parts, CFG)
    assert d.level == Level.CLOSURE and "forecast in 33 s" in d.reason


def test_a_motion_not_sustained_is_judged_on_its_equivalent_over_the_crossing(parts) -> None:
    s = CFG.speeds_kmh()
    a_lim = msi_limit_amplitude(0.3, 40)
    now = VivInput(0.3, 1.2 * a_lim, classified=False)  # a buffeting peak above the limit now
    eq = 0.6 * a_lim  # its equivalent over every crossing
    n = s.size
    windowed = CrossingMotion(now, (eq * eq,) * n, (1e-8,) * n, False)
    d, _ = decide_crossing([windowed], parts, CFG)
    assert d.level == Level.NORMAL, d.reason
    crossing = 1650.0 / (80 / 3.6)  # the deciding speed: nearest to a limit
    assert d.reason.startswith(f"deck motion 0.300 Hz: {1.2 * a_lim:.3f} m now, ")
    assert "m equivalent over a" in d.reason and "s crossing (conservative; not classified as VIV)" in d.reason
    assert crossing > 0
    # the same motion sustained (a lock-in) is judged on its amplitude of now
    d, _ = decide_crossing([_sustained(0.3, 1.2 * a_lim)], parts, CFG)
    assert d.level != Level.NORMAL


def test_the_sum_is_conservative_by_k_sigma_of_the_sum(parts) -> None:
    s = CFG.speeds_kmh()
    r = parts.road("car")
    t1, t2 = parts.tone("car", 0.3), parts.tone("car", 0.2)
    ms, sd = [0.004, 0.002], [0.001, 0.0005]
    j = joint_comfort(r, [t1, t2], ms, sd, 2.0)
    u = np.array([t1.msdv2, t2.msdv2])
    expect = R_M**2 + u[0] * ms[0] + u[1] * ms[1] + 2.0 * np.sqrt((u[0] * sd[0]) ** 2 + (u[1] * sd[1]) ** 2)
    assert j.msdv == pytest.approx(np.sqrt(expect))
    # the shares add up to the deck part
    assert j.tone_msdv2.sum(axis=0) == pytest.approx(expect - R_M**2)
    assert s.size == j.msdv.size
