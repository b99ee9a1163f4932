"""crossing_comfort: methods agree, fields, bad input."""

from __future__ import annotations

import dataclasses
import math

import pytest

from vivride_ros.comfort.bridge import load_bridge
from vivride_ros.comfort.crossing import crossing_comfort, crossing_comfort_many


def _short():
    return dataclasses.replace(load_bridge(), length_m=500.0)


def test_simulate_and_newmark_agree_within_2_percent():
    b = _short()
    s = crossing_comfort("bus", 50, "B", 0.4, 0.2, method="simulate", bridge=b, seed=3)
    n = crossing_comfort("bus", 50, "B", 0.4, 0.2, method="newmark", bridge=b, seed=3)
    for field in ("ovtv", "msdv", "msi_percent", "ovtv_road", "msdv_viv"):
        assert getattr(s, field) == pytest.approx(getattr(n, field), rel=0.02), field


def test_fields_and_labels():
    r = crossing_comfort("sedan", 80, "A", 0.328, 0.1)
    assert r.method == "table" and r.vehicle == "sedan" and r.mode == "V8"
    assert r.exposure_s == pytest.approx(1650 / (80 / 3.6))
    assert r.msi_percent == pytest.approx(r.msdv / 3)
    assert r.comfort_label == ("not uncomfortable" if r.ovtv < 0.315 else r.comfort_label)
    assert r.ovtv == pytest.approx(math.hypot(r.ovtv_road, r.ovtv_viv))
    smooth = crossing_comfort("sedan", 80, None, 0.328, 0.0)
    assert smooth.ovtv == 0.0 and smooth.msdv == 0.0 and smooth.mode is None
    big = crossing_comfort("sedan", 80, "A", 0.557, 1.0)
    assert big.comfort_label != "not uncomfortable"


def test_deterministic_default_bridge_equals_table_closely():
    d = crossing_comfort("truck", 55, "B", 0.276, 0.2, method="deterministic")
    t = crossing_comfort("truck", 55, "B", 0.276, 0.2, method="table")
    assert d.ovtv == pytest.approx(t.ovtv, rel=0.03)
    assert d.msi_percent == pytest.approx(t.msi_percent, rel=0.03)


def test_many_vehicles_and_speeds_at_once():
    import numpy as np

    out = crossing_comfort_many(["sedan", "bus"], np.array([40.0, 60.0, 80.0]), "A", 0.381, 0.1)
    assert out["ovtv"].shape == (2, 3)
    single = crossing_comfort("bus", 60.0, "A", 0.381, 0.1)
    assert out["ovtv"][1, 1] == pytest.approx(single.ovtv, rel=1e-12)


@pytest.mark.parametrize("kwargs,match", [
    (dict(vehicle="tank"), "unknown vehicle 'tank'"),
    (dict(speed_kmh=0.0), r"speed_kmh must be in \(0, 300\]"),
    (dict(speed_kmh=-10.0), r"speed_kmh must be in \(0, 300\]"),
    (dict(road_class="K"), "A..H"),
    (dict(viv_freq_hz=0.0), r"viv_freq_hz must be in \(0, 20\]"),
    (dict(viv_amp_m=-0.1), r"viv_amp_m must be in \[0, 20\]"),
    (dict(method="exact"), "method must be one of table, deterministic, simulate, newmark"),
])
def test_bad_input_names_value_and_range(kwargs, match):
    args = dict(vehicle="sedan", speed_kmh=60.0, road_class="A", viv_freq_hz=0.3, viv_amp_m=0.1)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        crossing_comfort(**args)


def test_iso_conventions_need_deterministic_not_table():
    with pytest.raises(ValueError, match="other conventions"):
        crossing_comfort("sedan", 60, "A", 0.3, 0.1, conventions="iso")
    iso = crossing_comfort("sedan", 60, "A", 0.3, 0.1, method="deterministic", conventions="iso")
    paper = crossing_comfort("sedan", 60, "A", 0.3, 0.1, method="deterministic")
    assert iso.msi_percent < paper.msi_percent  # vertical seat axis only vs five axes


def test_spatial_coherence_option_equals_temporal_at_1_m_s_and_differs_otherwise():
    """At 1 m/s the temporal frequency in Hz equals the spatial one in cycles/m."""
    kw = dict(method="deterministic")
    t1 = crossing_comfort("van", 3.6, "B", 0.3, 0.0, coherence_domain="temporal", **kw)
    s1 = crossing_comfort("van", 3.6, "B", 0.3, 0.0, coherence_domain="spatial", **kw)
    assert s1.ovtv == pytest.approx(t1.ovtv, rel=1e-12)
    t2 = crossing_comfort("van", 72.0, "B", 0.3, 0.0, coherence_domain="temporal", **kw)
    s2 = crossing_comfort("van", 72.0, "B", 0.3, 0.0, coherence_domain="spatial", **kw)
    assert abs(s2.ovtv / t2.ovtv - 1) > 0.01
    with pytest.raises(ValueError, match="coherence domain must be one of temporal, spatial"):
        crossing_comfort("van", 72.0, "B", 0.3, 0.0, coherence_domain="lateral", **kw)
