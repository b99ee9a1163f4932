"""The nominal forecast's time to closure at the start of a growth (issue 9's forecast goal).

Oracle from outside the code: a closed-form envelope, flat and then linear (0 until ``T_ONSET``,
then ``G`` m/s: the 2 min ramp of the bench, 0 -> 0.25 m over 120 s at 0.328 Hz), and the
amplitudes of now that an endpoint fit with an amplitude trend over its support gives for it:
the least-squares line of the envelope over the support (``numpy.polyfit`` on a dense grid), its
value and slope at the newest sample. The true time to closure is ``(A_c - E(t)) / G`` with
``A_c = 0.04 / f``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vivride_ros.advisory import AdvisoryConfig
from vivride_ros.estimation.nowcast import ComponentNow
from vivride_ros.estimation.tracker import TrackState
from vivride_ros.safety import ComfortLimits, GrowthHistory, assess

F_HZ = 0.328
G_M_S = 0.25 / 120.0
T_ONSET_S = 120.0
A_CLOSE_M = 0.04 / F_HZ


def _envelope(t: np.ndarray | float) -> np.ndarray:
    return G_M_S * np.maximum(np.asarray(t, dtype=float) - T_ONSET_S, 0.0)


def _now(t: float, support_s: float) -> ComponentNow:
    """The amplitude of now (and its rate) a local-linear fit over ``support_s`` gives at ``t``;
    1-sigma of the size the nowcast reports on the bench's ramps."""
    tau = np.linspace(t - support_s, t, 2001)
    slope, value = np.polyfit(tau - t, _envelope(tau), 1)
    return ComponentNow(7, F_HZ, 1e-4, 7, True, TrackState.LOCKED, t, float(value), 4e-4,
                        float(slope), 3e-5, support_s)


def _forecast_errors(history: GrowthHistory, support_s: float) -> list[tuple[float, float]]:
    """(relative error of time_to_closure_s, true time s) at each 5 s update with the true
    amplitude in (A_c/2, A_c) and a true time to closure of at least 15 s (the bench's goal)."""
    cfg = AdvisoryConfig()
    no_comfort = ComfortLimits(lambda v, s, f, a: (np.zeros(len(s)), np.zeros(len(s))), cfg)
    out = []
    for t in np.arange(61.5, 200.0, 5.0):
        c = _now(float(t), support_s)
        history.add(c)
        g, g_std, trend = history.rate(c)
        st = assess(replace(c, growth_rate_m_s=g, growth_rate_std_m_s=g_std), True, no_comfort,
                    0.0, trend, history.forecast(c))
        e = float(_envelope(t))
        ttc = (A_CLOSE_M - e) / G_M_S
        if A_CLOSE_M / 2 < e < A_CLOSE_M and ttc >= 15.0:
            out.append(((st.time_to_closure_s - ttc) / ttc, ttc))
    return out


@pytest.mark.parametrize("support_s", [20.0, 25.0])
def test_forecast_from_rest_follows_the_ramp_not_a_line_through_the_flat_start(support_s: float) -> None:
    """A line through the whole 50 s window holds the flat start (the forecast was 76 % late
    here) and amplitudes whose supports straddle the bend; the line over the window's linear
    part is within 20 %."""
    errors = _forecast_errors(GrowthHistory(), support_s)
    assert len(errors) >= 3
    assert all(math.isfinite(e) and abs(e) <= 0.2 for e, _ in errors), errors
    # the rule before (the whole window's line) is what failed
    before = _forecast_errors(GrowthHistory(linear_sigma=math.inf), support_s)
    assert max(abs(e) for e, _ in before) > 0.3


def test_on_a_line_the_forecast_is_the_whole_window_s_line() -> None:
    """Where the envelope is linear over every support, no point is evidence of a bend: the
    forecast's line is the whole window's, and its time to closure is the truth's."""
    h = GrowthHistory()
    for t in np.arange(150.0, 201.0, 5.0):
        c = _now(float(t), 20.0)
        h.add(c)
    assert h.forecast(c) == pytest.approx(h.rate(c), rel=1e-9, abs=1e-12)
    g, _, a = h.forecast(c)
    assert g == pytest.approx(G_M_S, rel=1e-6) and a == pytest.approx(float(_envelope(200.0)), abs=1e-9)


def test_the_advisory_reports_the_governing_component_s_forecast(tmp_path) -> None:  # noqa: ANN001
    """One forecast, one name: the Advisory's time_to_closure_s / time_to_comfort_limit_s are
    those of a component the decision evaluated (the VivMode fields), not a second forecast from
    the amplitude of now and the window's slope (they differed by up to ~30 % on the 2 min ramp)."""
    from vivride_ros.commands.synth import level_rule_for
    from vivride_ros.replay import replay
    from vivride_ros.runtime import build_pipeline
    from vivride_ros.scenarios.library import make_scenario
    from vivride_ros.scenarios.writer import write_scenario
    from vivride_ros.settings import load_node_yaml

    settings = load_node_yaml()
    sc = make_scenario("growing_lockin", level_rule=level_rule_for(settings), grow_s=120.0,
                       quiet_s=120.0, hold_s=30.0)
    bag = tmp_path / "ramp.mcap"
    write_scenario(sc, bag, start_unix_s=1_767_225_600.0)
    res = replay(bag, settings)
    cfg = build_pipeline(settings).pipeline.config.advisory
    finite = 0
    for out in res.outputs:
        d = out.decision
        if d is None or not out.full_update:
            continue
        evaluated = [c for c in out.components if c.evaluate(cfg)]
        if not evaluated:
            assert math.isnan(d.time_to_closure_s)
            continue
        pairs = {(c.time_to_closure_s, c.time_to_comfort_limit_s) for c in evaluated}
        got = (d.time_to_closure_s, d.time_to_comfort_limit_s)
        assert any(all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(got, p))
                   for p in pairs), (out.time_s, got, pairs)
        finite += math.isfinite(d.time_to_closure_s)
    assert finite >= 5  # the ramp's forecasts were really compared
