"""The deck moving in several modes at once (issue 21): the table's sum of parts, the
deterministic evaluation of the same tones, and time-domain simulations of one multi-tone input
averaged over the tones' phases (an independent method: no part is added there, the response to
the summed input is integrated in time); and the issue's measured case."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from vivride_ros.comfort.commands import register
from vivride_ros.comfort.crossing import crossing_comfort
from vivride_ros.comfort.joint import ComfortParts, joint_comfort
from vivride_ros.comfort.table import load_table
from vivride_ros.comfort.bridge import load_bridge
from vivride_ros.runtime import make_comfort_evaluator

TONES = ([0.328, 0.381], [0.09, 0.085])


def test_two_tones_simulated_in_the_time_domain_average_to_the_deterministic_evaluation() -> None:
    """Phases (theta_1, theta_2) on {0, pi/2} x {0, pi/2, pi, 3 pi/2}: the mean of
    Im(e^{i t1} y1 + e^{i t2} y2)^2 over the design is (|y1|^2 + |y2|^2) / 2 exactly, what the
    deterministic evaluation integrates (the cross term averages out)."""
    sims = [crossing_comfort("bus", 40.0, None, *TONES, method="simulate", viv_phase_rad=[p1, p2])
            for p1 in (0.0, math.pi / 2) for p2 in (0.0, math.pi / 2, math.pi, 1.5 * math.pi)]
    det = crossing_comfort("bus", 40.0, None, *TONES, method="deterministic")
    assert math.sqrt(np.mean([s.msdv**2 for s in sims])) == pytest.approx(det.msdv, rel=0.01)
    assert math.sqrt(np.mean([s.ovtv**2 for s in sims])) == pytest.approx(det.ovtv, rel=0.01)
    # one phase pair alone carries the cross term: the design is what removes it
    assert abs(sims[0].msdv - det.msdv) > 0.02 * det.msdv


@pytest.mark.parametrize(("vehicle", "speed", "tones"), [
    ("bus", 40.0, TONES),
    ("sedan", 63.0, ([0.233, 0.30, 0.557], [0.05, 0.04, 0.02])),  # off-grid speed and frequency
])
def test_the_tables_sum_equals_the_deterministic_evaluation_of_the_same_tones(vehicle, speed, tones) -> None:
    table = load_table()
    t = crossing_comfort(vehicle, speed, "A", *tones, method="table", table=table)
    d = crossing_comfort(vehicle, speed, "A", *tones, method="deterministic")
    for field in ("ovtv", "msdv", "msi_percent", "ovtv_viv", "msdv_viv"):
        assert getattr(t, field) == pytest.approx(getattr(d, field), rel=0.03), field
    # and the pipeline's parts, read back from its table evaluator, add up to the table's sum
    evaluate = make_comfort_evaluator("table", "A", load_bridge(), None, (vehicle,))
    parts = ComfortParts(evaluate, np.array([speed]))
    j = joint_comfort(parts.road(vehicle), [parts.tone(vehicle, f) for f in tones[0]],
                      [a * a for a in tones[1]])
    assert j.msdv[0] == pytest.approx(t.msdv, rel=1e-9) and j.ovtv[0] == pytest.approx(t.ovtv, rel=1e-9)


def _comfort(capsys, *argv: str) -> str:
    ap = argparse.ArgumentParser()
    register(ap.add_subparsers())
    args = ap.parse_args(["comfort", *argv])
    assert args.func(args) == 0
    return capsys.readouterr().out


def test_the_issues_case_two_modes_under_their_limits_add_in_quadrature(capsys) -> None:
    """Issue 21: `vivride comfort --vehicle bus --speed 40 --road A --method deterministic` gives
    MSDV 2.627 and 2.616 for 0.328 Hz x 0.090 m and 0.381 Hz x 0.085 m alone, 0.122 for the
    road; together 3.705 (MSI 1.24 %, above the 1 % limit)."""
    base = ("--vehicle", "bus", "--speed", "40", "--road", "A", "--method", "deterministic")
    one = _comfort(capsys, *base, "--freq", "0.328", "--amp", "0.090")
    two = _comfort(capsys, *base, "--freq", "0.381", "--amp", "0.085")
    road = _comfort(capsys, *base, "--freq", "0.328", "--amp", "0")
    both = _comfort(capsys, *base, "--freq", "0.328", "--amp", "0.090", "--freq", "0.381", "--amp", "0.085")
    assert "MSDV  2.627" in one and "MSDV  2.616" in two and "MSDV  0.122" in road
    assert "MSDV  3.705" in both and "MSI 1.24 %" in both
    assert "0.328 Hz x 0.09 m + 0.381 Hz x 0.085 m (mode V8+V9)" in both
