"""Issue 15: the bridge model is trusted only as far as the data support it.

Scenario recordings whose true deck shape differs from the configured one
(:mod:`vivride_ros.scenarios.model_faults`: a finite-element table of the wrong length, two mode
shapes swapped, a sensor mounted upside down, a sensor reading 2x, and the correct model),
5.5 min each, written here and replayed through the node's pipeline as a user would (sensors and
bridge files, ``vivride replay``), and the real Bergsøysund record with injected VIV.

Oracles: the truth sidecars (true antinode amplitude, true shape at the sensors, expected levels
from the closure amplitude 0.04/f and the paper's Table 6), never our own estimate.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from conftest import ROOT, levels_against_truth, run, vivride_cmd
from vivride_ros.commands.synth import level_rule_for
from vivride_ros.replay import replay
from vivride_ros.scenarios.model_faults import LOCKIN, MODEL_FAULT_CASES, write_model_fault_case
from vivride_ros.scenarios.writer import write_scenario, write_sensors_file
from vivride_ros.settings import load_node_yaml

LEVELS = {"NORMAL": 0, "SPEED_LIMIT": 1, "CLOSURE": 2}
PEAK_M = LOCKIN["peak_amplitude_m"]
#: what the diagnostic must name: (where: "estimator" or the sensor id, regular expression)
FAULT_NAMED = {
    "fe_wrong_length": ("estimator", r"fits M5 with MAC 0\.\d\d; best alternative M\d with MAC"),
    "swapped_modes": ("estimator", r"fits V8 with MAC 0\.\d\d; best alternative V9 with MAC 1\.00"),
    "sign_inverted": ("deck_3", r"sign inverted"),
    "scaled_2x": ("deck_1", r"scaled by 2\.0"),
}


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    rule = level_rule_for(load_node_yaml())
    out = {}
    for name in MODEL_FAULT_CASES:
        case = write_model_fault_case(name, tmp_path_factory.mktemp(name), level_rule=rule)
        out[name] = (replay(case.bag, load_node_yaml(None, case.overrides)), case.truth,
                     case.bag, case.overrides)
    return out


def _steady(truth: dict, t_rel: float, window_s: float = 120.0) -> bool:
    """The true amplitude held at its peak over the whole analysis window before ``t_rel``."""
    tl = truth["viv"]["timeline"]
    a = [p["amplitude_m"] for p in tl if t_rel - window_s < p["t_s"] <= t_rel]
    return t_rel > window_s and bool(a) and min(a) >= 0.999 * PEAK_M


@pytest.mark.parametrize("name", MODEL_FAULT_CASES)
def test_no_advisory_is_less_restrictive_than_the_truth(name, cases):
    res, truth, _, _ = cases[name]
    rows = levels_against_truth(res.outputs, truth)
    for t_rel, advisory, want in rows:
        assert LEVELS[advisory.level.name] >= LEVELS[want], (name, t_rel, advisory.reason)
    assert len(rows) >= 20
    assert any(o.advisory is not None and o.advisory.level.name == "CLOSURE" for o in res.outputs)


@pytest.mark.parametrize("name", list(FAULT_NAMED))
def test_the_diagnostic_names_the_fault(name, cases):
    res, _, _, _ = cases[name]
    where, pattern = FAULT_NAMED[name]
    last = res.outputs[-1]
    if where == "estimator":
        hits = [o for o in res.outputs if re.search(pattern, o.estimator_message)]
        assert hits, res.outputs[len(res.outputs) // 2].estimator_message
        assert all(o.estimator_level == "ERROR" for o in hits)  # MAC < 0.5 for the mode used
    else:
        h = {x.sensor_id: x for x in last.sensor_health}
        assert h[where].level == "ERROR" and re.search(pattern, h[where].message), h[where]
        others = [x for x in last.sensor_health if x.sensor_id != where]
        assert not any("inverted" in x.message or "scaled by" in x.message for x in others)
        # and the estimator says that the measured shape did not fit, naming the mode
        assert any("measured shape at 0.328 Hz fits V8" in o.estimator_message
                   and o.estimator_level in ("WARN", "ERROR") for o in res.outputs)


@pytest.mark.parametrize("name", MODEL_FAULT_CASES)
def test_amplitude_used_is_bounded_by_the_truth(name, cases):
    """Whenever the shape fails the check, the conservative amplitude the advisory uses lies in
    [truth, 1.2 truth]; with the right shape the estimate is within 5 % of the truth.

    In the finite-element case no configured shape explains the data and no sensor sits at an
    antinode (the best moves 0.951 of it, the truth sidecar's shape): the floor alone would be
    4.9 % short; the standing wave near the configured mode's wavelength reaches the antinode."""
    res, truth, _, _ = cases[name]
    t0 = truth["start_unix_s"]
    shape_true = np.abs(truth["viv"]["components"][0]["shape_at_sensors"])
    if name == "fe_wrong_length":
        assert shape_true.max() < 0.96  # the case tests what it says: no sensor at an antinode
    rows = []
    for out in res.outputs:
        if out.dominant_index < 0 or not _steady(truth, out.time_s - t0):
            continue
        tr = out.tracks[out.dominant_index]
        assert tr.state_name == "locked" and tr.frequency_hz == pytest.approx(0.328, abs=0.002)
        rows.append((tr, out.decision.amplitude_m, out.decision.reason))
    assert len(rows) >= 15
    for tr, used, reason in rows:
        if name == "correct":
            assert tr.shape_ok and tr.shape_mac > 0.95
            assert tr.amplitude_m == pytest.approx(PEAK_M, rel=0.05)
            assert used == pytest.approx(PEAK_M, rel=0.05)
            assert "shape" not in reason
        else:
            assert not tr.shape_ok
            assert PEAK_M <= used <= 1.2 * PEAK_M, (name, used)
            assert tr.amplitude_m >= tr.amplitude_floor_m
            # the advisory says it used the conservative amplitude, and why
            assert "conservative: measured shape at 0.328 Hz" in reason
            if name == "fe_wrong_length":
                assert "amplitude from the standing wave within one half-wave of M5's" in reason


def test_correct_model_gives_no_warning(cases):
    res, _, _, _ = cases["correct"]
    live = [o for o in res.outputs if not o.stale]
    assert live and all(o.estimator_level == "OK" for o in live), \
        next(o.estimator_message for o in live if o.estimator_level != "OK")
    # (a fast growth clips a few samples as spikes: a WARN of its own, not about the shape)
    assert not any(h.level == "ERROR" or "inverted" in h.message or "scaled by" in h.message
                   for o in live for h in o.sensor_health)
    macs = [t.shape_mac for o in live for t in o.tracks if t.state_name != "quiet"]
    assert len(macs) > 30 and min(macs) > 0.95


def test_replay_out_holds_the_measured_shape_and_the_readme_compares_it(cases, tmp_path):
    """`vivride replay --out` records the ODS per track; the README's snippet reads it back with
    an independent decoder and computes the same MAC against the model as the node published."""
    _, _, bag, overrides = cases["sign_inverted"]
    out = tmp_path / "out.mcap"
    cli = run(vivride_cmd("replay", str(bag), "--sensors", overrides["sensors_file"], "--out",
                          str(out), "--quiet"), timeout=180)
    assert cli.returncode == 0, cli.stderr
    readme = (ROOT / "docs" / "commands.md").read_text()
    m = re.search(r"<!-- ods-snippet -->\n```python\n(.*?)```", readme, re.S)
    assert m, "docs/commands.md: the ODS snippet is missing"
    code = m.group(1).replace('"out.mcap"', repr(str(out))).replace(
        '"config/sensors.yaml"', repr(overrides["sensors_file"])).replace(
        '"config/bridge.yaml"', repr(str(ROOT / "config" / "bridge.yaml")))
    scope: dict = {}
    exec(compile(code, "README snippet", "exec"), scope)  # noqa: S102 - our own README
    rows = scope["rows"]
    assert len(rows) > 10
    for _t, _f, name, mac_fe, mac_node, ods in rows:
        assert name == "V8" and mac_fe == pytest.approx(mac_node, abs=1e-6)
        assert set(ods) == {"deck_1", "deck_2", "deck_3", "deck_4"}
    # deck_3 is mounted upside down: its phase is opposite to what V8 predicts
    psi3, psi1 = math.sin(8 * math.pi * 0.7), math.sin(8 * math.pi * 0.2)
    _, _, _, _, _, ods = rows[-1]
    same_sign_in_model = psi3 * psi1 > 0
    measured_same = math.cos(ods["deck_3"][1] - ods["deck_1"][1]) > 0
    assert same_sign_in_model != measured_same


def test_real_bergsoysund_noise_with_the_correct_model_fits_and_warns_of_nothing(tmp_path,
                                                                                 shared_data):
    """No regression on real data: the Bergsøysund ambient record (real wind, wave and traffic
    response of a floating bridge, a dead sensor pair) with a 0.328 Hz VIV of 0.15 m injected in
    the shape of the default bridge's V8 at its sensors, replayed with that bridge: every checked
    track fits with MAC > 0.95, no shape or sensor-fault warning, amplitude within 5 %."""
    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.scenarios.synth import VivComponent, inject_viv, load_bergsoysund

    rule = level_rule_for(load_node_yaml())
    amb = load_bergsoysund(shared_data / "bergsoysund_2014-11-16_ambient_10hz.npz")
    v8 = load_bridge().modes[7]
    comp = VivComponent(v8, [(120.0, 0.0), (240.0, 0.15), (900.0, 0.15), (1020.0, 0.0)],
                        [(0.0, 0.328)])
    res = inject_viv(amb, [comp], level_rule=rule)
    bag = tmp_path / "bergsoysund_viv.mcap"
    write_scenario(res, bag, block_s=1.0)
    truth = json.loads(bag.with_suffix(".truth.json").read_text())
    sensors = write_sensors_file(res, tmp_path / "sensors.yaml")
    out = replay(bag, load_node_yaml(None, {"sensors_file": str(sensors)}))
    t0 = truth["start_unix_s"]
    checked, errs = [], []
    for o in out.outputs:
        assert o.estimator_level != "ERROR" and "measured shape" not in o.estimator_message
        assert not any("inverted" in h.message or "scaled by" in h.message for h in o.sensor_health)
        for t in o.tracks:
            if t.state_name != "quiet":
                assert t.shape_ok, t.shape_note
                if math.isfinite(t.shape_mac):
                    checked.append(t.shape_mac)
        tl = [p["amplitude_m"] for p in truth["viv"]["timeline"]
              if o.time_s - t0 - 120 < p["t_s"] <= o.time_s - t0]
        if o.dominant_index >= 0 and tl and min(tl) >= 0.1499:
            errs.append(o.tracks[o.dominant_index].amplitude_m / 0.15 - 1)
    assert len(checked) > 100 and min(checked) > 0.95
    rows = levels_against_truth(out.outputs, truth)
    assert len(rows) > 50
    for t_rel, advisory, want in rows:
        assert LEVELS[advisory.level.name] >= LEVELS[want], (t_rel, advisory.reason)
    assert len(errs) > 50 and max(abs(e) for e in errs) < 0.05
