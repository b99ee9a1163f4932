"""`vivride lockin-map` on a catalogue of a synthetic archive with several lock-in episodes per
mode at known wind bands and sectors (issue 25's verification), and the lock-in file's rules.

Oracle: the archive's truth (``vivride_ros.scenarios.archive.WIND_EPISODES``: each mode's lock-in
band U_c (1 +- 8 %), U_c = f D / St, and the directions its episodes come from); the catalogue is
the real command (`vivride catalog`, one worker, one task), the map the real `lockin-map`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from conftest import ROOT, run, vivride_cmd


@pytest.fixture(scope="module")
def catalogue(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    from vivride_ros.scenarios.archive import write_wind_archive
    from vivride_ros.scenarios.writer import write_sensors_file

    d = tmp_path_factory.mktemp("wind_archive")
    files, res = write_wind_archive(d / "archive")
    sensors = write_sensors_file(res, d / "sensors.yaml")
    cat = run(vivride_cmd("catalog", str(d / "archive"), "--sensors", str(sensors), "--out",
                          str(d / "cat"), "--workers", "1", "--slice-s", "inf", "--quiet"),
              timeout=600)
    assert cat.returncode == 0, cat.stderr[-3000:]
    lock = run(vivride_cmd("lockin-map", str(d / "cat" / "events.parquet"), "--out",
                           str(d / "lockin.yaml")), timeout=300)
    return {"dir": d, "truth": res.truth, "cat": cat, "lock": lock, "sensors": sensors}


def test_lockin_map_recovers_every_band_and_sector(catalogue: dict[str, Any]) -> None:
    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.wind.lockin import load_lockin_file

    lock = catalogue["lock"]
    assert lock.returncode == 0, lock.stderr
    names = [m.name for m in load_bridge().modes]
    lmap = load_lockin_file(catalogue["dir"] / "lockin.yaml", names)
    truth = catalogue["truth"]["wind"]["lockin"]["windows"]
    assert len(lmap.windows) == len(truth) == 2
    freqs = {m.name: m.frequency_hz for m in load_bridge().modes}
    for t in truth:
        (w,) = [w for w in lmap.windows if freqs[w.mode] == t["frequency_hz"]]
        assert w.speed_min_mps == pytest.approx(t["band_mps"][0], abs=0.5)
        assert w.speed_max_mps == pytest.approx(t["band_mps"][1], abs=0.5)
        start, end = t["sector_deg"]
        assert (w.sector_start_deg - start + 180) % 360 - 180 == pytest.approx(0, abs=10)
        assert (w.sector_end_deg - end + 180) % 360 - 180 == pytest.approx(0, abs=10)
        # the counts behind it: its mode's three episodes
        assert w.events == 3 and w.updates > 0 and w.viv_hours > 0
    assert lmap.deck_axis_azimuth_deg == pytest.approx(8.0)
    assert (catalogue["dir"] / "lockin.png").stat().st_size > 10_000
    # the file is a lockin_file the node takes
    from vivride_ros.runtime import build_pipeline
    from vivride_ros.settings import load_node_yaml

    rt = build_pipeline(load_node_yaml(None, {"sensors_file": str(catalogue["sensors"]),
                                              "lockin_file": str(catalogue["dir"] / "lockin.yaml")}))
    assert len(rt.pipeline.wind.lockin.windows) == 2


def test_catalogue_tables_carry_the_wind(catalogue: dict[str, Any]) -> None:
    import pyarrow.parquet as pq

    d = catalogue["dir"] / "cat"
    events = pq.read_table(d / "events.parquet").to_pylist()
    assert len(events) == 6
    eps = catalogue["truth"]["wind"]["lockin"]["episodes"]
    t0 = 1_767_225_600.0
    for e in events:
        ep = next(p for p in eps if p["sweep_s"][0] - 60 <= e["start_unix_s"] - t0 <= p["sweep_s"][1] + 60)
        lo, hi = ep["band_mps"]
        assert lo - 0.5 < e["wind_speed_mps"] < hi + 0.5
        assert (e["wind_direction_deg"] - ep["direction_deg"] + 180) % 360 - 180 == pytest.approx(0, abs=5)
        # incidence from the deck normal (axis 8 deg: normals 98 and 278)
        assert e["wind_incidence_deg"] == pytest.approx((ep["direction_deg"] - 8.0) % 180 - 90, abs=5)
        assert 0.02 < e["turbulence_intensity"] < 0.08  # I_u 0.05
    base = pq.read_table(d / "baseline.parquet").to_pylist()
    tl = catalogue["truth"]["wind"]["timeline"]
    steady = 0
    for r in base:  # the 10-minute mean where the direction did not turn (vector means)
        pts = [p for p in tl if r["start_unix_s"] <= t0 + p["t_s"] < r["end_unix_s"]]
        if r["wind_coverage"] < 0.9 or len({p["direction_deg"] for p in pts}) > 1:
            continue
        steady += 1
        u = sum(p["speed_mps"] for p in pts) / len(pts)
        assert r["wind_speed_mps"] == pytest.approx(u, abs=0.3)
        assert r["wind_direction_deg"] == pytest.approx(pts[0]["direction_deg"], abs=5)
    assert steady >= 2
    assert sum(1 for r in base if math.isfinite(r["wind_speed_mps"])) >= len(base) // 2
    ups = pq.read_table(d / "updates.parquet", columns=["wind_speed_mps", "lockin_watch"]).to_pylist()
    assert all(math.isfinite(r["wind_speed_mps"]) for r in ups[30:])


def test_lockin_file_errors_name_the_key(tmp_path: Path) -> None:
    from vivride_ros.config import ConfigError
    from vivride_ros.wind.lockin import load_lockin_file

    names = ["V1", "V8"]
    cases = {
        "windows: [{mode: V9, speed_min_mps: 7, speed_max_mps: 8, sector_start_deg: 260, sector_end_deg: 290}]":
            "windows[0].mode",
        "windows: [{mode: V8, speed_min_mps: 8, speed_max_mps: 7, sector_start_deg: 260, sector_end_deg: 290}]":
            "windows[0].speed_max_mps",
        "windows: [{mode: V8, speed_min_mps: 7, speed_max_mps: 8, sector_start_deg: 400, sector_end_deg: 290}]":
            "windows[0].sector_start_deg",
        "windows: [{mode: V8, speed_min_mps: 7, speed_max_mps: 8, sector_start_deg: 260, sector_end_deg: 290, gust: 1}]":
            "gust",
        "windows: [{mode: V8, speed_min_mps: 7, speed_max_mps: 8, sector_start_deg: 260}]":
            "windows[0].sector_end_deg",
        "windos: []": "windos",
    }
    for text, key in cases.items():
        p = tmp_path / "lockin.yaml"
        p.write_text(text + "\n")
        with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
            load_lockin_file(p, names)
    # a sector through north holds 350 and 10 deg, not 180
    p.write_text("windows: [{mode: V8, speed_min_mps: 7, speed_max_mps: 8, sector_start_deg: 340, "
                 "sector_end_deg: 20}]\n")
    w = load_lockin_file(p, names).windows[0]
    assert w.in_sector(350.0) and w.in_sector(10.0) and not w.in_sector(180.0)
    assert w.sector_width_deg == pytest.approx(40.0)
    # the node refuses a bad lockin_file at start, naming it
    r = run(vivride_cmd("replay", str(ROOT / "bags" / "imu_single_mode.mcap"), "--params",
                        str(_params(tmp_path, tmp_path / "missing.yaml"))), timeout=120)
    assert r.returncode == 2 and "lockin_file" in r.stderr


def _params(d: Path, lockin: Path) -> Path:
    p = d / "node.yaml"
    p.write_text(f"/**:\n  ros__parameters:\n    lockin_file: {json.dumps(str(lockin))}\n")
    return p
