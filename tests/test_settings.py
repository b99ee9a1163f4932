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


def test_the_configuration_page_documents_every_parameter() -> None:
    page = (ROOT / "docs" / "configuration.md").read_text()
    missing = [p.name for p in PARAMETERS if f"`{p.name}`" not in page]
    assert not missing, f"docs/configuration.md does not document: {missing}"


def test_clearance_time_defaults_to_crossing_the_bridge_at_the_lowest_posted_speed() -> None:
    s = load_node_yaml()
    assert s["clearance_time_s"] == 0.0
    assert s.clearance_time_s(1650.0) == pytest.approx(1650.0 / (40.0 / 3.6))  # 148.5 s
    assert s.advisory_config(1650.0).clearance_time_s == pytest.approx(148.5)
    assert load_node_yaml(None, {"clearance_time_s": 90.0}).clearance_time_s(1650.0) == 90.0


# -- refusals name the node's parameters (issue 23) ------------------------------------------
def _dotted(text: str) -> set[str]:
    """Every dotted lower-case name in a message (a parameter path, or a class path)."""
    import re

    return set(re.findall(r"\b[A-Za-z_]+\.[A-Za-z_.]+[A-Za-z_]\b", text))


def test_every_estimator_refusal_names_node_parameters_only() -> None:
    """Each estimator field refused alone (a negative value) and every ordered pair crossed: the
    message's parameter paths are names of `vivride node --list-parameters`, never a class path
    ("estimator.TrackerParams.amplitude_off_m", the issue's text)."""
    from vivride_ros.estimation.tracker import ORDERED_PAIRS
    from vivride_ros.settings import ParameterError, settings_from_values

    names = set(all_defaults())
    cases = [{n: -1} for n in names if n.startswith("estimator.")]
    cases += [{f"estimator.{low}": 0.9, f"estimator.{high}": 0.1} for low, high in ORDERED_PAIRS]
    refused = 0
    for values in cases:
        try:
            settings_from_values(values)
        except ParameterError as exc:
            refused += 1
            text = str(exc)
            assert "TrackerParams" not in text and _dotted(text) <= names, text
            assert set(exc.names) <= names and exc.names[0] in text
    assert refused == len(cases) - 1  # (an SNR of -1 dB is a valid threshold)


def test_crossing_an_ordered_pair_alone_says_they_change_together() -> None:
    """The issue's case: lowering estimator.amplitude_on_m to 0.01 alone (off is 0.02)."""
    from vivride_ros.settings import updated_settings

    s = load_node_yaml()
    with pytest.raises(ConfigError) as info:
        updated_settings(s, {"estimator.amplitude_on_m": 0.01})
    text = str(info.value)
    assert text.startswith("estimator.amplitude_off_m: must be <= estimator.amplitude_on_m (0.01)")
    assert "vivride param set estimator.amplitude_on_m=0.01 estimator.amplitude_off_m=" in text
    assert _dotted(text) <= set(all_defaults()) | {"estimator.amplitude_off_m=..."}
    both = updated_settings(s, {"estimator.amplitude_on_m": 0.01, "estimator.amplitude_off_m": 0.005})
    assert (both.tracker.amplitude_on_m, both.tracker.amplitude_off_m) == (0.01, 0.005)
    with pytest.raises(ConfigError) as info:  # both given, still crossed: no hint to set both
        updated_settings(s, {"estimator.amplitude_on_m": 0.01, "estimator.amplitude_off_m": 0.02})
    assert "in one call" not in str(info.value)


def test_a_runtime_change_is_judged_against_the_configuration_as_at_start() -> None:
    """Regression: estimator.min_sensors above the 4 shipped sensors passed at runtime (every
    estimate would then be stale for ever) although the start refuses it."""
    from vivride_ros.runtime import build_pipeline, runtime_change

    rt = build_pipeline(load_node_yaml())
    with pytest.raises(ConfigError, match="estimator.min_sensors: 5 is more than the 4 sensor"):
        runtime_change(rt, rt.settings, {"estimator.min_sensors": 5})
    assert runtime_change(rt, rt.settings, {"estimator.min_sensors": 4}).tracker.min_sensors == 4


def test_a_params_file_of_any_values_reads_back_the_same(tmp_path: Path) -> None:
    """`vivride param dump` writes node_yaml_text(values): strings with quotes and backslashes,
    a vehicle named like a YAML boolean, small floats, integers for floats read back equal."""
    from vivride_ros.settings import node_yaml_text

    values = {"bridge_name": 'A "quoted" \\ bridge', "output_frame_id": "no", "hold_s": 120,
              "estimator.freq_process_std_hz": 1e-5, "estimator.min_sensors": 2,
              "vehicles": ["sedan", "no", "van x"], "road_class": ""}
    f = tmp_path / "dump.yaml"
    f.write_text(node_yaml_text(values, {"use_sim_time": True}, header=["# dumped"]))
    got = load_node_yaml(f).as_values()
    assert {k: got[k] for k in values} == {**values, "hold_s": 120.0}
    assert "use_sim_time: true" in f.read_text()


@pytest.mark.parametrize(("text", "kind", "value"), [
    ("300", "double", 300.0), ("1e-3", "double", 1e-3), ("2", "integer", 2),
    ("true", "bool", True), ("[sedan, truck]", "string_array", ["sedan", "truck"]),
    ("bus,van", "string_array", ["bus", "van"]), ("B", "string", "B"), ("", "string", ""),
])
def test_param_values_are_typed_as_declared(text: str, kind: str, value: object) -> None:
    from vivride_ros.commands.param import declared_type, typed_value

    got = typed_value(text, kind)
    assert got == value and type(got) is type(value)
    assert declared_type("hold_s") == "double" and declared_type("estimator.min_sensors") == "integer"


@pytest.mark.parametrize(("text", "kind"), [("2.5", "integer"), ("long", "double"),
                                            ("yes please", "bool"), ("[a, ]", "string_array")])
def test_param_values_not_of_the_declared_type_are_refused(text: str, kind: str) -> None:
    from vivride_ros.commands.param import typed_value

    with pytest.raises(ValueError):
        typed_value(text, kind)
