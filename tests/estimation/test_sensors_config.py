"""config/sensors.yaml loader: the shipped file and every kind of mistake, named."""

from __future__ import annotations

import pytest

from vivride_ros.config import ConfigError
from vivride_ros.estimation import SensorConfig, load_sensors, parse_sensors


def test_shipped_sensors_file_describes_3_to_8_vertical_sensors_on_the_deck():
    sensors = load_sensors()
    assert 3 <= len(sensors) <= 8
    assert all("z" in s.axes for s in sensors)
    xs = [s.x_m for s in sensors]
    assert all(0 <= x <= 1700 for x in xs) and xs == sorted(xs)
    assert len(set(s.id for s in sensors)) == len(sensors)


def test_shipped_sensors_see_every_mode_of_the_shipped_bridge():
    """No layout on mode nodes: every mode seen by one sensor with |psi| >= 0.5, and the
    mid-range lock-in modes by three with |psi| >= 0.3 (the mode-shape least squares needs them)."""
    import numpy as np

    from vivride_ros.comfort.bridge import load_bridge

    bridge = load_bridge()
    xs = np.array([s.x_m for s in load_sensors()])
    assert np.all((xs >= 0) & (xs <= bridge.length_m))
    for mode in bridge.modes:
        psi = np.abs(mode.psi(xs))
        assert psi.max() >= 0.5, (mode.name, psi)
        if 0.25 <= mode.frequency_hz <= 0.4:
            assert (psi >= 0.3).sum() >= 3, (mode.name, psi)


def test_shipped_file_header_lists_every_key_and_its_example_loads(tmp_path):
    """Issue 23: the header listed only some keys. Oracles: the fields of SensorConfig (what a
    sensor is made of), the loader (the header's example, uncommented, loads) and the README's
    Configuration section (it names every key too)."""
    import dataclasses
    import re

    import yaml

    from conftest import ROOT

    header = []
    for line in (ROOT / "config" / "sensors.yaml").read_text().splitlines():
        if not line.startswith("#"):
            break
        header.append(line[1:])
    listed = [m.group(1) for line in header if (m := re.match(r"   (\w+) {2,}\S", line))]
    fields = [f.name for f in dataclasses.fields(SensorConfig)]
    assert listed == fields
    start = next(i for i, line in enumerate(header) if line.startswith("   - {"))
    end = next(i for i in range(start, len(header)) if not header[i].strip())
    example = "sensors:\n" + "\n".join(line[1:] for line in header[start:end])
    (entry,) = yaml.safe_load(example)["sensors"]
    assert list(entry) == fields  # the example uses every key
    f = tmp_path / "example.yaml"
    f.write_text(example)
    (s,) = load_sensors(f)
    assert dataclasses.asdict(s) == {k: tuple(v) if isinstance(v, list) else v for k, v in entry.items()}
    readme = (ROOT / "docs" / "configuration.md").read_text()
    section = readme[readme.index("- **`sensors.yaml`**"):readme.index("- **`bridge.yaml`**")]
    assert not [k for k in fields if f"`{k}`" not in section]


def test_minimal_form_is_accepted_with_defaults():
    (s,) = parse_sensors({"sensors": [{"id": "a", "x_m": 10, "axes": ["z"]}]})
    assert s == SensorConfig("a", 10.0, ("z",), None, 1.0, 0.0, None)


def test_optional_keys_and_calibration():
    (s,) = parse_sensors({"sensors": [{"id": "a", "x_m": 1, "axes": ["x", "z"], "fs_hz": 50,
                                       "scale": 9.80665, "offset": 0.5, "mode_shape": -0.7}]})
    assert s.fs_hz == 50 and s.mode_shape == -0.7
    assert s.to_ms2(1.5) == pytest.approx(9.80665)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({}, "sensors: required"),
        ({"sensors": []}, "at least one"),
        ({"sensors": [{"id": "a", "x_m": 1}]}, r"sensors\[0\]\.axes"),
        ({"sensors": [{"id": "a", "x_m": -1, "axes": ["z"]}]}, r"x_m: must be >= 0"),
        ({"sensors": [{"id": "a", "x_m": 1, "axes": ["w"]}]}, "one of x, y, z"),
        ({"sensors": [{"id": "a", "x_m": 1, "axes": ["z"], "fs_hz": 0}]}, "fs_hz: must be > 0"),
        ({"sensors": [{"id": "a", "x_m": 1, "axes": ["z"], "scale": 0}]}, "scale"),
        ({"sensors": [{"id": "a", "x_m": 1, "axes": ["z"], "x_mm": 3}]}, "unknown key"),
        ({"sensors": [{"id": "a", "x_m": 1, "axes": ["z"]},
                      {"id": "a", "x_m": 2, "axes": ["z"]}]}, "duplicate sensor id"),
        ({"sensors": [{"id": "", "x_m": 1, "axes": ["z"]}]}, "non-empty"),
        ({"sensors": [{"id": "a", "x_m": "ten", "axes": ["z"]}]}, "must be a number"),
    ],
)
def test_mistakes_raise_config_error_naming_the_key(data, match):
    with pytest.raises(ConfigError, match=match):
        parse_sensors(data, "sensors.yaml")


def test_missing_file_names_the_file(tmp_path):
    with pytest.raises(ConfigError, match="nope.yaml"):
        load_sensors(tmp_path / "nope.yaml")
