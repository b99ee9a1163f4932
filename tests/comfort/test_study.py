"""The paper's parameter study and the comfort / comfort-table / study subcommands."""

from __future__ import annotations

import argparse
import csv
import json
import math

import numpy as np
import pytest

from vivride_ros.comfort import commands
from vivride_ros.comfort.bridge import load_bridge
from vivride_ros.comfort.study import PAPER_TABLE6_1PCT, limit_amplitude, table6
from vivride_ros.comfort.table import load_table
from vivride_ros.comfort.vehicles import load_vehicles


def _parser():
    p = argparse.ArgumentParser(prog="vivride")
    commands.register(p.add_subparsers(dest="command"))
    return p


def _run(argv):
    args = _parser().parse_args(argv)
    return args.func(args)


def test_limit_amplitude_closed_form():
    assert limit_amplitude(0.3, 2.0, 0.5) == pytest.approx(0.2)  # sqrt(0.25 - 0.09) / 2
    assert math.isnan(limit_amplitude(0.6, 2.0, 0.5))


def test_table6_within_about_20_percent_of_paper_at_most_frequencies():
    rows = table6(load_vehicles(), load_bridge())
    ratios = np.array([r["msi1_ratio"] for r in rows])
    assert len(rows) == len(PAPER_TABLE6_1PCT)
    assert np.sum(np.abs(ratios - 1) <= 0.2) >= 8  # paper-published values, 11 frequencies
    assert np.all((ratios > 0.6) & (ratios < 1.5))
    # MSI is close to linear in amplitude: 10 % needs ~10x the 1 % amplitude
    for r in rows:
        assert r["msi10_m"] / r["msi1_m"] == pytest.approx(10, rel=0.02)


def test_study_writes_tables_and_figures(tmp_path):
    assert _run(["study", "--out", str(tmp_path)]) == 0
    for name in ("table5.csv", "table5.md", "table6.csv", "table6.md", "README.md",
                 "fig8_ovtv_vs_speed.png", "fig9_ovtv_vs_viv.png", "fig10_msi_vs_speed.png",
                 "fig11_msi_vs_viv.png"):
        assert (tmp_path / name).stat().st_size > 100, name
    with open(tmp_path / "table5.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["freq_hz"]) for r in rows] == [0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
    assert float(rows[0]["truck_paper_m"]) == 1.45
    assert float(rows[0]["truck_ratio"]) == pytest.approx(float(rows[0]["truck_ours_m"]) / 1.45, rel=1e-3)
    assert (tmp_path / "fig8_ovtv_vs_speed.png").read_bytes()[:4] == b"\x89PNG"


def test_comfort_command_json(capsys):
    assert _run(["comfort", "--vehicle", "sedan", "--speed", "80", "--road", "A", "--freq", "0.328",
                 "--amp", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"ovtv", "msdv", "msi_percent", "comfort_label", "exposure_s"}
    assert out["exposure_s"] == pytest.approx(74.25)
    assert out["msi_percent"] == pytest.approx(out["msdv"] / 3)


def test_comfort_command_text_and_bad_input(capsys):
    assert _run(["comfort", "--vehicle", "bus", "--speed", "60", "--road", "none", "--freq", "0.3",
                 "--amp", "0.2", "--method", "deterministic"]) == 0
    assert "OVTV" in capsys.readouterr().out
    assert _run(["comfort", "--vehicle", "tank", "--speed", "60", "--freq", "0.3", "--amp", "0.2"]) == 2
    assert "unknown vehicle 'tank'" in capsys.readouterr().err
    assert _run(["comfort", "--vehicle", "bus", "--speed", "-5", "--freq", "0.3", "--amp", "0.2"]) == 2
    assert "speed_kmh" in capsys.readouterr().err


def test_comfort_table_build_command(tmp_path, capsys, monkeypatch):
    import vivride_ros.comfort.table as table_mod

    # a small grid keeps the test fast; the shipped default is built with the defaults
    monkeypatch.setattr(table_mod, "DEFAULT_SPEEDS_KMH", np.array([40.0, 80.0]))
    orig = table_mod.build_table

    def small(vehicles, bridge, progress=None, **kw):
        return orig({"van": vehicles["van"]}, bridge, speeds_kmh=np.array([40.0, 80.0]), progress=progress)

    monkeypatch.setattr(table_mod, "build_table", small)
    out = tmp_path / "t.npz"
    assert _run(["comfort-table", "build", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "2/2" in cap.err and "wrote" in cap.out
    t = load_table(out)
    assert t.vehicles == ["van"]
