"""Close modes (issue 21): two lock-ins 0.05 Hz apart, end to end through `vivride replay`'s path.

Oracle: the truth sidecars of the synthetic recordings (each mode's frequency and amplitude
breakpoints; linear envelopes) and the closure amplitude 0.04/f at the TRUE frequency. On main,
starting inside the 0.328 + 0.381 Hz motion posted CLOSURE at 16 s at 0.313 Hz (a frequency
that is not there) and, ramped in over 60 s, at 41.5 s at 0.335 Hz; neither motion reaches a
closure amplitude.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from vivride_ros.replay import replay
from vivride_ros.scenarios.library import scenario_from_mapping
from vivride_ros.scenarios.writer import write_scenario
from vivride_ros.settings import load_node_yaml

T0 = 1_767_225_600.0
#: (frequency_hz, amplitude breakpoints [t_s, m]) of each lock-in, at 74-81 % of 0.04/f
CASES = {
    "inside 0.328+0.381": [(0.328, [[0, 0.090]]), (0.381, [[0, 0.085]])],  # the issue's
    "ramp 0.328+0.381": [(0.328, [[0, 0.0], [60, 0.090]]), (0.381, [[0, 0.0], [60, 0.085]])],
    "inside 0.276+0.328": [(0.276, [[0, 0.75 * 0.04 / 0.276]]),
                           (0.328, [[0, 0.75 * 0.04 / 0.328]])],
}
DURATION_S = 100.0  # the tracker's first full window (VivState's modes) at 81 s


@pytest.fixture(scope="module")
def replays(tmp_path_factory: pytest.TempPathFactory) -> dict:
    settings = load_node_yaml()
    out = {}
    for k, (name, modes) in enumerate(CASES.items()):
        viv = [{"frequency_hz": f, "amplitude_breakpoints": bp, "envelope": "linear"}
               for f, bp in modes]
        sc = scenario_from_mapping({"name": f"close_{k}", "duration_s": DURATION_S,
                                    "fs_hz": 20.0, "seed": 21 + k, "viv": viv})
        bag = tmp_path_factory.mktemp("close") / f"close_{k}.mcap"
        write_scenario(sc, bag, start_unix_s=T0)
        truth = [(c["mode_frequency_hz"], np.array(c["amplitude_breakpoints"], dtype=float))
                 for c in sc.truth["viv"]["components"]]
        out[name] = (truth, replay(bag, settings))
    return out


def _true_amplitude_m(bp: np.ndarray, t_rel_s: float) -> float:
    return float(np.interp(t_rel_s, bp[:, 0], bp[:, 1]))


#: Started inside 0.276 Hz 0.109 m + 0.328 Hz 0.091 m, the first decision (16.5 s of data,
#: warming up) judged both at once at amplitudes of now of 0.143 m and about 0.1 m
#: (conservative), found no posted speed meeting the comfort limits jointly and closed, where
#: the true joint motion restricts 40-65 km/h by the deterministic model (a strict xfail until
#: issue 21's start rule): the 15 s fit of 0.276 Hz cannot resolve the configured 0.233 Hz
#: (0.65 cycles), so comfort waits for the full window and closure stays on the amplitude of
#: now (SPEED_LIMIT 70-80 km/h at 81.5 s).


@pytest.mark.parametrize("name", list(CASES))
def test_two_close_modes_never_close_the_bridge(replays, name: str) -> None:  # noqa: ANN001
    truth, res = replays[name]
    for f, bp in truth:  # the oracle's premise: no CLOSURE is founded (issue 21: the true
        assert bp[:, 1].max() < 0.9 * 0.04 / f  # amplitude reaching 90 % of 0.04/f)
    assert res.changes, "nothing published"
    assert all(c.level != "CLOSURE" for c in res.changes), [
        (round(c.t - T0, 1), c.reason) for c in res.changes if c.level == "CLOSURE"]


@pytest.mark.parametrize("name", list(CASES))
def test_both_modes_are_reported_at_their_frequencies_and_amplitudes(replays, name: str) -> None:  # noqa: ANN001
    """Once 60 s of data are in, at every full update: a component within 1 % of each true
    frequency with its amplitude of now within 15 % of the truth; from the tracker's first
    full window the VivModes (tracks, with their amplitude of now) too. Every reason names only
    frequencies that are there."""
    truth, res = replays[name]
    checked = tracked = 0
    for out in res.outputs:
        t_rel = out.data_time_s - T0
        if not out.full_update or t_rel < 60.0:
            continue
        for f, bp in truth:
            near = [c for c in out.components if abs(c.now.frequency_hz / f - 1) <= 0.01]
            assert near, (t_rel, f, [(c.now.frequency_hz, c.now.amplitude_m) for c in out.components])
            c = min(near, key=lambda c: abs(c.now.frequency_hz - f))
            a = _true_amplitude_m(bp, c.now.time_s - T0)
            assert c.now.amplitude_m == pytest.approx(a, rel=0.15), (t_rel, f, c.now)
            checked += 1
            modes = [t for t in out.tracks if abs(t.frequency_hz / f - 1) <= 0.01]
            if out.evidence:
                assert modes, (t_rel, f, [t.frequency_hz for t in out.tracks])
                now = out.component(modes[0].track_id)
                assert now is not None and now.now.amplitude_m == pytest.approx(a, rel=0.15)
                tracked += 1
    assert checked >= 2 * 8 and tracked >= 2 * 3
    for c in res.changes:
        for f_txt in re.findall(r"(\d+\.\d{3}) Hz", c.reason):
            assert any(abs(float(f_txt) / f - 1) <= 0.01 for f, _ in truth), c.reason


def test_while_the_support_holds_under_two_cycles_both_are_fitted_jointly_and_the_reason_says_so(
        replays) -> None:  # noqa: ANN001
    """Starting inside, the first estimates (16 s of data: 0.8 cycles between the modes) are
    one joint fit of both modes, within 1 % and 15 % of the truth, and a decision on either
    names the other."""
    from vivride_ros.advisory import decide
    from vivride_ros.comfort_cache import ComfortCache
    from vivride_ros.runtime import build_pipeline

    truth, res = replays["inside 0.328+0.381"]
    first = next(o for o in res.outputs if o.components)
    assert first.data_time_s - T0 <= 17.0
    pipe = build_pipeline(load_node_yaml()).pipeline
    for (f, bp), (other, _) in zip(truth, truth[::-1]):
        c = next(c for c in first.components if abs(c.now.frequency_hz / f - 1) <= 0.01)
        assert c.now.amplitude_m == pytest.approx(_true_amplitude_m(bp, 16.0), rel=0.15)
        assert c.now.support_s * abs(other - f) < 2.0
        (joint,) = c.now.joint_hz
        assert joint == pytest.approx(other, rel=0.01)
        reason = decide(c.viv_input(), ComfortCache(pipe.comfort), pipe.config.advisory).reason
        assert f"fitted jointly with {joint:.3f} Hz" in reason, reason
