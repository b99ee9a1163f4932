"""config/bridge.yaml loader and mode shapes."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from vivride_ros.comfort.bridge import load_bridge, sinusoidal_mode, tabulated_mode
from vivride_ros.config import ConfigError

PAPER_MODES_HZ = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]


def test_default_bridge_has_paper_modes_and_speeds():
    b = load_bridge()
    assert b.mode_frequencies_hz.tolist() == PAPER_MODES_HZ
    assert (b.speed_min_kmh, b.speed_max_kmh) == (40.0, 80.0)
    assert b.length_m == 1650.0
    x = np.linspace(0, b.length_m, 20001)
    for m in b.modes:
        assert np.max(np.abs(m.psi(x))) == pytest.approx(1.0, abs=1e-6)  # antinode normalised
        assert m.psi(np.array([-1.0, b.length_m + 1]))[0] == 0.0


def test_sinusoidal_mode_slope_matches_finite_difference():
    m = sinusoidal_mode("S", 0.3, 3, 1000.0)
    x = np.linspace(1, 999, 50)
    h = 1e-4
    np.testing.assert_allclose(m.dpsi_dx(x), (m.psi(x + h) - m.psi(x - h)) / (2 * h), atol=1e-7)


def test_tabulated_mode_normalised_and_interpolated():
    m = tabulated_mode("T", 0.2, [0, 100, 200], [0, -2.0, 0], 200)
    assert m.psi(50.0) == pytest.approx(-0.5)
    assert m.dpsi_dx(150.0) == pytest.approx(0.01)


def test_mode_table_not_increasing_is_rejected():
    with pytest.raises(ValueError, match=r"strictly increasing, got x_m\[1\]=100 then x_m\[2\]=90"):
        tabulated_mode("T", 0.2, [0, 100, 90], [0, 1, 0], 200)


def test_bad_bridge_file_names_key(tmp_path):
    data = {"name": "b", "length_m": 500, "modes": [
        {"name": "V1", "frequency_hz": 0.2, "shape": {"x_m": [0, 300, 200], "psi": [0, 1, 0]}}]}
    p = tmp_path / "bridge.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"bridge.yaml: modes\[0\].shape: .*strictly increasing"):
        load_bridge(p)
    data["modes"][0] = {"name": "V1", "frequency_hz": -0.2, "half_waves": 1}
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"modes\[0\].frequency_hz: must be > 0"):
        load_bridge(p)
    data["modes"][0] = {"name": "V1", "frequency_hz": 0.2, "half_waves": 1}
    data["length_mm"] = 3
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="unknown key.*length_mm"):
        load_bridge(p)
