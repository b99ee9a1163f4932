"""Observability, sensors out of the evidence and the gravity check (issue 20, part A): the pure
functions against closed forms (sinusoidal shapes), the physical gravity convention and plain
re-implementations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.comfort.bridge import load_bridge
from vivride_ros.estimation.gravity import GRAVITY_MS2, GravityCheck, judge
from vivride_ros.estimation.health import EvidenceGate, constant_tail, constant_tails
from vivride_ros.estimation.modeshape import as_mode
from vivride_ros.estimation.observability import (
    ObservabilityLayout,
    antinode_noise_floor_m,
    best_observers,
    layout_warnings,
    observe,
    shape_fractions,
)
from vivride_ros.estimation.sensors import SensorConfig

BRIDGE = load_bridge()
MODES = [as_mode(m) for m in BRIDGE.modes]
L = BRIDGE.length_m
HALF_WAVES = [m.half_waves for m in BRIDGE.modes]  # 2, 1, 3, 4, 5, 6, 7, 8, 9, 11, 12
SHIPPED = ("deck_1", "deck_2", "deck_3", "deck_4"), (0.2, 0.5, 0.7, 0.825)


def _layout(fractions_of_span, ids=None, minimum=0.3):
    ids = ids or [f"s{i}" for i in range(len(fractions_of_span))]
    psi = np.array([[m.shape(f * L) for m in MODES] for f in fractions_of_span])
    fr = shape_fractions(psi, np.array([m.antinode_value for m in MODES]))
    return ObservabilityLayout.build(ids, fr, MODES, (0.06, 1.0), minimum), fr


def test_shape_fractions_are_the_closed_form_sine_values_on_the_shipped_layout() -> None:
    lay, fr = _layout(SHIPPED[1], list(SHIPPED[0]))
    want = np.abs(np.sin(np.outer(SHIPPED[1], HALF_WAVES) * math.pi))
    assert np.allclose(fr, want, atol=1e-12)
    # V8 (8 half-waves): 0.951 at 0.2, 0.7, 0.825 L, a node at 0.5 L
    v8 = HALF_WAVES.index(8)
    assert fr[1, v8] < 1e-12 and np.allclose(fr[[0, 2, 3], v8], math.sin(0.4 * math.pi))


def test_a_mode_whose_observers_are_out_is_unobserved_and_names_the_sensors_that_restore_it() -> None:
    lay, fr = _layout(SHIPPED[1], list(SHIPPED[0]))
    every = observe(lay, [True] * 4)
    assert not every.blind and every.observed.all()
    # the best observer of each mode is the sensor of the largest closed-form |sin|
    want = np.abs(np.sin(np.outer(SHIPPED[1], HALF_WAVES) * math.pi))
    assert np.allclose(every.fraction, want.max(axis=0))
    assert np.allclose(want[every.sensor, np.arange(len(MODES))], want.max(axis=0))  # (ties)
    only_mid = observe(lay, [False, True, False, False])  # deck_2 at mid-span alone
    names = [m.label for m in only_mid.unobserved]
    # |sin(k pi / 2)| = 0 for every even k: V1 (2), V4 (4), V6 (6), V8 (8), V11 (12)
    assert names == ["V1 0.082 Hz", "V4 0.178 Hz", "V6 0.233 Hz", "V8 0.328 Hz", "V11 0.557 Hz"]
    v8 = next(m for m in only_mid.unobserved if m.label.startswith("V8"))
    assert v8.restoring == ("deck_1", "deck_3", "deck_4") and v8.fraction < 1e-12
    text = only_mid.describe({"deck_1": "stale", "deck_3": "stuck", "deck_4": "misread"})
    assert "V8 0.328 Hz (restored by deck_1 (stale), deck_3 (stuck), deck_4 (misread))" in text
    # V6 at 0.825 L: |sin(6 pi 0.825)| = 0.156 < 0.3: deck_4 does not restore it
    v6 = next(m for m in only_mid.unobserved if m.label.startswith("V6"))
    assert v6.restoring == ("deck_1", "deck_3")
    # the minimum decides: at 0.1 deck_4 observes V6 (0.156 >= 0.1)
    lay01, _ = _layout(SHIPPED[1], list(SHIPPED[0]), minimum=0.1)
    assert "V6 0.233 Hz" not in [m.label for m in observe(lay01, [False, True, False, True]).unobserved]
    assert "V6 0.233 Hz" in [m.label for m in observe(lay, [False, True, False, True]).unobserved]


def test_best_observers_and_the_antinode_noise_floor_equal_a_plain_loop() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        n_s, n_m = rng.integers(0, 7), rng.integers(1, 6)
        fr = rng.uniform(0, 1, (n_s, n_m)) * (rng.uniform(size=(n_s, n_m)) > 0.2)
        healthy = rng.uniform(size=n_s) > 0.4
        sigma = rng.uniform(1e-4, 1e-2, (n_s, n_m))
        sigma[rng.uniform(size=(n_s, n_m)) < 0.1] = np.nan
        best, idx = best_observers(fr, healthy)
        floor = antinode_noise_floor_m(fr, healthy, sigma)
        for j in range(n_m):
            users = [i for i in range(n_s) if healthy[i]]
            if not users:
                assert best[j] == 0 and idx[j] == -1
            else:
                i = max(users, key=lambda i: (fr[i, j], -i))
                assert best[j] == fr[i, j] and idx[j] == i
            seen = [i for i in users if fr[i, j] > 0]
            known = [sigma[i, j] / fr[i, j] for i in seen if not math.isnan(sigma[i, j])]
            if known:
                assert floor[j] == pytest.approx(min(known))
            elif seen:
                assert math.isnan(floor[j])
            else:
                assert floor[j] == math.inf


def test_the_startup_check_names_every_mode_the_quarter_points_cannot_see() -> None:
    # 0.25, 0.5, 0.75 L are nodes of every mode whose half-wave count is a multiple of 4
    warnings = layout_warnings(["q1", "q2", "q3"], [0.25 * L, 0.5 * L, 0.75 * L], MODES,
                               (0.06, 1.0), 0.3, L)
    named = [w.split("observes ")[1].split(" above")[0] for w in warnings]
    assert named == [f"{m.name} {m.frequency_hz:.3f} Hz" for m, k in zip(BRIDGE.modes, HALF_WAVES)
                     if k % 4 == 0]
    assert all("estimator.observability_min" in w and "never relaxes to NORMAL" in w for w in warnings)
    # the hint is an antinode: |sin(k pi x / L)| = 1 there
    for w, k in zip(warnings, [k for k in HALF_WAVES if k % 4 == 0]):
        x = float(w.split("near x = ")[1].split(" m")[0])
        assert abs(math.sin(k * math.pi * x / L)) > 0.999
    assert layout_warnings(list(SHIPPED[0]), [f * L for f in SHIPPED[1]], MODES, (0.06, 1.0), 0.3) == []
    # a mode outside the band is not the estimator's concern
    assert layout_warnings(["q1", "q2", "q3"], [0.25 * L, 0.5 * L, 0.75 * L], MODES,
                           (0.06, 0.3), 0.3, L) == warnings[:1]


@pytest.mark.parametrize(("means", "axis", "sign", "misread", "gravity_axis", "key"), [
    ((0.02, -0.01, 9.79), "z", 1.0, None, "z", ""),                 # upright, as configured
    ((9.80, 0.01, 0.02), "z", 1.0, True, "x", "`vertical_axis: x`"),  # on its side, x up
    ((0.0, -9.81, 0.1), "z", 1.0, True, "y", "`vertical_axis: y`, `vertical_sign: -1`"),
    ((0.0, 0.0, 1.0), "z", 1.0, True, "z", "`scale`"),               # data in g, scale 1
    ((0.0, 0.0, 0.003), "z", 1.0, True, "z", "`gravity: false`"),    # gravity removed
    ((0.0, 0.0, -9.81), "z", 1.0, False, "z", "`vertical_sign: -1`"),  # upside down
    ((0.0, 0.0, -9.81), "z", -1.0, None, "z", ""),                  # upside down, configured
    ((5.0, 0.0, 8.5), "z", 1.0, None, "z", ""),                     # tilted 30 degrees: ok
])
def test_the_vertical_axis_is_judged_by_where_gravity_is(means, axis, sign, misread, gravity_axis,
                                                         key) -> None:
    v = judge(means, axis, sign, "deck_1")
    if misread is None:
        assert v is None
        return
    assert v.misread is misread and v.gravity_axis == gravity_axis
    assert "sensor deck_1" in v.message and key in v.message


def test_the_gravity_check_averages_raw_axes_times_the_scale_between_evaluations() -> None:
    sensors = [SensorConfig("a", 0.0, ("x", "y", "z")),
               SensorConfig("g", 0.0, ("x", "y", "z"), scale=GRAVITY_MS2),  # data in g
               SensorConfig("s", 0.0, ("x", "y", "z"))]
    check = GravityCheck(sensors)
    rng = np.random.default_rng(0)
    rows = rng.normal(0, 0.3, (200, 3))
    check.add_rows("a", rows + (GRAVITY_MS2, 0, 0))  # sideways: +g on x
    check.add_rows("g", rows / GRAVITY_MS2 + (0, 0, 1.0))  # 1 g on z, scaled to m/s^2: ok
    for ax, ay, az in (rows + (0, 0, GRAVITY_MS2))[:10]:  # too few samples: not judged yet
        check.add_sample("s", float(ax), float(ay), float(az))
    got = check.evaluate()
    assert set(got) == {"a"} and got["a"].gravity_axis == "x"
    check.add_rows("a", rows + (0, 0, GRAVITY_MS2))  # remounted: passes, the verdict clears
    assert check.evaluate() == {}


def test_a_constant_tail_is_found_alike_one_by_one_and_together() -> None:
    rng = np.random.default_rng(1)
    xs, ns = [], []
    for _ in range(300):
        x = rng.normal(0, 1, rng.integers(0, 60))
        k = int(rng.integers(0, 60))
        if len(x) and k:
            x[-k:] = x[-min(k, len(x))]  # the last k samples one value
        xs.append(x)
        ns.append(int(rng.integers(0, 40)))
    assert constant_tails(xs, ns) == [constant_tail(x, n) for x, n in zip(xs, ns)]
    assert constant_tail(np.r_[np.arange(5.0), np.full(10, 3.0)], 10)
    assert not constant_tail(np.r_[np.arange(5.0), np.full(9, 3.0)], 10)


def test_a_flagged_sensor_stays_out_for_a_window_after_its_last_flag() -> None:
    gate = EvidenceGate(["a"], 90.0)
    assert gate.judge("a", 0.0, "") == ""
    assert gate.judge("a", 100.0, "stuck") == "stuck"
    assert gate.judge("a", 105.0, "") == "recovering" and gate.remaining_s("a", 105.0) == 85.0
    assert gate.judge("a", 189.0, "") == "recovering"
    assert gate.judge("a", 190.0, "") == ""
    assert gate.judge("a", 50.0, "") == ""  # time went back: afresh
