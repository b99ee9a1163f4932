"""Hostile and broken configuration: every one is a ConfigError (exit 2) with a short message
naming the key, never a traceback, MemoryError or RecursionError (issue 13, items 7 and 8)."""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import pytest
import yaml

import craft
from conftest import ROOT, run, vivride_cmd
from vivride_ros.config import CONFIG_DIR, ConfigError, load_yaml
from vivride_ros.runtime import build_pipeline
from vivride_ros.settings import load_node_yaml, settings_from_values

BAG = ROOT / "bags" / "single_mode_lockin.mcap"
SENSORS = (CONFIG_DIR / "sensors.yaml").read_text()
BRIDGE = (CONFIG_DIR / "bridge.yaml").read_text()


def _node_yaml(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "node.yaml"
    p.write_text("/**:\n  ros__parameters:\n" + "".join(f"    {ln}\n" for ln in body.splitlines()))
    return p


def test_billion_laughs_params_file_is_refused_quickly_with_a_short_message(tmp_path: Path) -> None:
    p = tmp_path / "bomb.yaml"
    p.write_text(craft.billion_laughs_node_yaml())
    assert p.stat().st_size < 500
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as exc:
            load_node_yaml(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "alias" in str(exc.value) and len(str(exc.value)) < 400
    assert peak < 50 * 2**20  # the expansion (9**9 strings) is never built


@pytest.mark.parametrize("where", ["sensors", "bridge", "node"])
def test_a_20000_deep_yaml_list_is_a_config_error(tmp_path: Path, where: str) -> None:
    deep = craft.deep_list()
    if where == "sensors":
        p = tmp_path / "sensors.yaml"
        p.write_text(f"sensors: {deep}\n")
        call = lambda: build_pipeline(load_node_yaml(overrides={"sensors_file": str(p)}))  # noqa: E731
    elif where == "bridge":
        p = tmp_path / "bridge.yaml"
        p.write_text(f"name: x\nlength_m: 100\nmodes: {deep}\n")
        call = lambda: build_pipeline(load_node_yaml(overrides={"bridge_file": str(p)}))  # noqa: E731
    else:
        p = _node_yaml(tmp_path, f"vehicles: {deep}")
        call = lambda: load_node_yaml(p)  # noqa: E731
    with pytest.raises(ConfigError, match="nesting deeper than"):
        call()


def test_duplicate_yaml_keys_are_refused(tmp_path: Path) -> None:
    p = _node_yaml(tmp_path, "hold_s: 300.0\nhold_s: 0.0")
    with pytest.raises(ConfigError, match="duplicate key 'hold_s'"):
        load_node_yaml(p)
    s = tmp_path / "sensors.yaml"
    s.write_text("sensors:\n  - {id: a, x_m: 10.0, axes: [z], x_m: 20.0}\n")
    with pytest.raises(ConfigError, match="duplicate key 'x_m'"):
        load_yaml(s)
    # Merge keys are not duplicates: an explicit key overrides a merged one, as YAML says.
    m = tmp_path / "merge.yaml"
    m.write_text("base: &b {x: 1, y: 2}\nthing: {<<: *b, y: 3}\n")
    assert load_yaml(m)["thing"] == {"x": 1, "y": 3}


@pytest.mark.parametrize(("key", "value", "named"), [
    ("estimator.window_s", 1e9, "window_s"),
    ("estimator.reorder_s", 1e7, "reorder_s"),
    ("estimator.max_tracks", 10**6, "max_tracks"),
    ("hold_s", 7200.0, "hold_s"),  # with update_period_s 0.1: 72 000 decisions merged per step
])
def test_costly_parameters_are_refused_by_name(key: str, value: float, named: str) -> None:
    values = {key: value, "update_period_s": 0.1 if key == "hold_s" else 5.0,
              "safety_period_s": 0.1 if key == "hold_s" else 1.0}
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=named):
        build_pipeline(settings_from_values(values))
    assert time.perf_counter() - t0 < 30  # behaviour, not a speed target: it must not hang
    if key == "hold_s":  # the same hold at the default period costs 1440 decisions: accepted
        settings_from_values({key: value})


def test_half_waves_1e9_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "bridge.yaml"
    p.write_text("name: x\nlength_m: 1650\nmodes:\n  - {name: m, frequency_hz: 0.3, half_waves: 1.0e+9}\n")
    with pytest.raises(ConfigError, match="half_waves: must be <= 200"):
        build_pipeline(load_node_yaml(overrides={"bridge_file": str(p)}))


def test_sensor_outside_the_span_is_refused_naming_it(tmp_path: Path) -> None:
    p = tmp_path / "sensors.yaml"
    p.write_text("sensors:\n  - {id: deck_1, x_m: 330.0, axes: [z]}\n  - {id: far_away, x_m: 5000.0, axes: [z]}\n")
    with pytest.raises(ConfigError, match=r"far_away.*5000 m lies outside the bridge span 0\.\.1650"):
        build_pipeline(load_node_yaml(overrides={"sensors_file": str(p)}))


def test_min_sensors_above_the_sensor_count_is_refused() -> None:
    with pytest.raises(ConfigError, match="min_sensors: 5 is more than the 4 sensor"):
        build_pipeline(settings_from_values({"estimator.min_sensors": 5}))
    build_pipeline(settings_from_values({"estimator.min_sensors": 4}))


def test_messages_quote_only_a_few_dozen_characters_of_a_bad_value(tmp_path: Path) -> None:
    p = _node_yaml(tmp_path, "bridge_name: [" + ", ".join(["x" * 200] * 2000) + "]")
    with pytest.raises(ConfigError) as exc:
        load_node_yaml(p)
    assert "bridge_name" in str(exc.value) and len(str(exc.value)) < 200
    with pytest.raises(ConfigError) as exc:
        settings_from_values({"ovtv_limit": 10**400})
    assert "ovtv_limit: must be finite" in str(exc.value) and len(str(exc.value)) < 200


def test_oversized_or_special_config_files_are_refused(tmp_path: Path) -> None:
    import os

    big = tmp_path / "big.yaml"
    big.write_text("a: " + "x" * (2 << 20) + "\n")
    with pytest.raises(ConfigError, match="larger than"):
        load_yaml(big)
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="a FIFO, not a regular file"):
        load_yaml(fifo)  # would block forever on a plain open()


def test_replay_with_a_hostile_params_file_exits_2_without_traceback(tmp_path: Path) -> None:
    p = tmp_path / "bomb.yaml"
    p.write_text(craft.billion_laughs_node_yaml())
    res = run(vivride_cmd("replay", str(BAG), "--params", str(p)), timeout=60)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr[-2000:]
    assert "alias" in res.stderr and len(res.stderr) < 1000


@pytest.mark.parametrize("case", ["vehicles_empty", "missing", "malformed", "bomb", "dup"])
def test_node_refuses_bad_parameter_input_with_exit_2(tmp_path: Path, case: str) -> None:
    args = ["node", "--ros-args"]
    if case == "vehicles_empty":
        args += ["-p", "vehicles:=[]"]
    elif case == "missing":
        args += ["--params-file", str(tmp_path / "nope.yaml")]
    else:
        p = tmp_path / "p.yaml"
        p.write_text({"malformed": "a: [\n", "bomb": craft.billion_laughs_node_yaml(),
                      "dup": "/**:\n  ros__parameters:\n    hold_s: 1.0\n    hold_s: 2.0\n"}[case])
        args += ["--params-file", str(p)]
    res = run(vivride_cmd(*args), timeout=60)
    text = res.stdout + res.stderr
    assert res.returncode == 2, text[-2000:]
    assert "refusing to start" in text and "Traceback" not in text, text[-2000:]
    assert len(text) < 2000
    if case == "vehicles_empty":
        assert "vehicles" in text


def test_yaml_limits_accept_the_shipped_files() -> None:
    for p in sorted(CONFIG_DIR.rglob("*.yaml")):
        assert isinstance(load_yaml(p), dict), p
    assert yaml.safe_load((CONFIG_DIR / "node.yaml").read_text()) == load_yaml(CONFIG_DIR / "node.yaml")
