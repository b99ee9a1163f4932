"""Node settings: one table of parameters; the shipped file documents its defaults; errors name keys."""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import ROOT
from vivride_ros.config import ConfigError
from vivride_ros.settings import PARAMETERS, all_defaults, load_node_yaml, node_yaml_text


def test_shipped_node_yaml_lists_every_default() -> None:
    assert (ROOT / "config" / "node.yaml").read_text() == node_yaml_text(), (
        "config/node.yaml is out of date: `vivride node --print-params-file > config/node.yaml`")
    s = load_node_yaml()
    assert s["ovtv_limit"] == 0.315 and s.tracker.window_s == all_defaults()["estimator.window_s"]


@pytest.mark.parametrize(("body", "match"), [
    ("ovtv_limitt: 0.3", "unknown parameter.*ovtv_limitt"),
    ("ovtv_limit: fast", "ovtv_limit: must be a number"),
    ("ovtv_limit: -1.0", "ovtv_limit: must be >= 0.01"),
    ("comfort_method: magic", "comfort_method: must be one of"),
    ("vehicles: []", "vehicles: must name at least one"),
    ("speed_min_kmh: 90.0", "speed_min_kmh: must be <= speed_max_kmh"),
    ("estimator: {window_s: -5.0}", "estimator.*window_s"),
    ("safety_period_s: 2.0", "safety_period_s: must divide update_period_s"),
    ("clearance_time_s: -1.0", "clearance_time_s: must be >= 0"),
])
def test_bad_values_are_refused_naming_the_key(tmp_path: Path, body: str, match: str) -> None:
    f = tmp_path / "node.yaml"
    f.write_text("/**:\n  ros__parameters:\n    " + body + "\n")
    with pytest.raises(ConfigError, match=match) as info:
        load_node_yaml(f)
    assert str(f) in str(info.value)


def test_not_a_params_file_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "node.yaml"
    f.write_text("ovtv_limit: 0.3\n")
    with pytest.raises(ConfigError, match="ros__parameters"):
        load_node_yaml(f)


def test_readme_documents_every_parameter() -> None:
    readme = (ROOT / "README.md").read_text()
    missing = [p.name for p in PARAMETERS if f"`{p.name}`" not in readme]
    assert not missing, f"README.md does not document: {missing}"


def test_clearance_time_defaults_to_crossing_the_bridge_at_the_lowest_posted_speed() -> None:
    s = load_node_yaml()
    assert s["clearance_time_s"] == 0.0
    assert s.clearance_time_s(1650.0) == pytest.approx(1650.0 / (40.0 / 3.6))  # 148.5 s
    assert s.advisory_config(1650.0).clearance_time_s == pytest.approx(148.5)
    assert load_node_yaml(None, {"clearance_time_s": 90.0}).clearance_time_s(1650.0) == 90.0
