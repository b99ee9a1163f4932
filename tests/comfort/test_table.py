"""The precomputed comfort table against direct evaluation, and its API."""

from __future__ import annotations

import numpy as np
import pytest

from vivride_ros.comfort.bridge import load_bridge
from vivride_ros.comfort.conventions import PAPER
from vivride_ros.comfort.crossing import crossing_comfort
from vivride_ros.comfort.table import build_table, check_table_matches, load_table, save_table
from vivride_ros.comfort.vehicles import get_vehicle, load_vehicles


@pytest.fixture(scope="module")
def table():
    return load_table()


def test_shipped_table_matches_shipped_bridge_and_vehicles(table):
    b = load_bridge()
    for name, v in load_vehicles().items():
        check_table_matches(table, v, b, PAPER)
    assert set(b.mode_frequencies_hz) <= set(table.freqs_hz)


@pytest.mark.parametrize("name", ["sedan", "truck", "van", "bus"])
@pytest.mark.parametrize("speed,road,f,amp", [
    (47.0, "A", 0.328, 0.1),    # off-grid speed, mode frequency
    (63.0, "C", 0.233, 0.3),
    (78.0, "B", 0.30, 0.05),    # off-grid speed and frequency
    (40.0, None, 0.121, 0.5),
    (80.0, "A", 0.557, 0.0),
])
def test_table_within_3_percent_of_deterministic(table, name, speed, road, f, amp):
    t = crossing_comfort(name, speed, road, f, amp, method="table", table=table)
    d = crossing_comfort(name, speed, road, f, amp, method="deterministic")
    for field in ("ovtv", "msdv", "msi_percent"):
        assert getattr(t, field) == pytest.approx(getattr(d, field), rel=0.03), field
    assert t.exposure_s == pytest.approx(d.exposure_s)


def test_table_within_3_percent_of_direct_simulation(table):
    """VIV-dominated crossing: table vs the FFT simulation averaged over the VIV phase."""
    sims = [crossing_comfort("van", 45.0, None, 0.381, 0.1, method="simulate", viv_phase_rad=p)
            for p in (0.0, np.pi / 2)]
    msdv = np.sqrt(np.mean([s.msdv**2 for s in sims]))
    ovtv = np.sqrt(np.mean([s.ovtv**2 for s in sims]))
    t = crossing_comfort("van", 45.0, None, 0.381, 0.1, table=table)
    assert t.msdv == pytest.approx(msdv, rel=0.03)
    assert t.ovtv == pytest.approx(ovtv, rel=0.03)


def test_vectorised_query_equals_single_queries(table):
    names = ["sedan", "truck", "van", "bus"]
    speeds = np.array([40.0, 52.5, 80.0])
    out = table.query_many(names, speeds, "B", 0.35, 0.12)
    for i, n in enumerate(names):
        for j, s in enumerate(speeds):
            r = table.query(n, s, "B", 0.35, 0.12)
            assert out["ovtv"][i, j] == pytest.approx(r.ovtv, rel=1e-12)
            assert out["msi_percent"][i, j] == pytest.approx(r.msi_percent, rel=1e-12)
            assert out["exposure_s"][i, j] == pytest.approx(r.exposure_s)


def test_amplitude_and_class_scaling_are_exact(table):
    """VIV part scales with A^2 and the road part with Gd(n0) (x4 per class), in square."""
    a = table.query("bus", 60.0, None, 0.276, 0.1)
    b = table.query("bus", 60.0, None, 0.276, 0.3)
    assert b.ovtv == pytest.approx(3 * a.ovtv, rel=1e-12)
    ra = table.query("bus", 60.0, "A", 0.276, 0.0)
    rc = table.query("bus", 60.0, "C", 0.276, 0.0)
    assert rc.ovtv == pytest.approx(4 * ra.ovtv, rel=1e-12)
    both = table.query("bus", 60.0, "A", 0.276, 0.1)
    assert both.ovtv == pytest.approx(np.hypot(ra.ovtv, a.ovtv), rel=1e-12)


def test_small_table_roundtrip(tmp_path):
    v = get_vehicle("sedan")
    b = load_bridge()
    calls = []
    arrays, meta = build_table({"sedan": v}, b, speeds_kmh=np.array([40.0, 60.0]),
                               freqs_hz=np.array([0.2, 0.4]), progress=lambda d, n: calls.append((d, n)))
    assert calls[-1] == (2, 2)
    p = save_table(tmp_path / "t.npz", arrays, meta)
    t = load_table(p)
    r = t.query("sedan", 50.0, "A", 0.3, 0.1)
    assert r.ovtv > 0 and r.msdv > 0
    with pytest.raises(ValueError, match="vehicle 'truck' is not in the comfort table"):
        t.query("truck", 50.0, "A", 0.3, 0.1)


@pytest.mark.parametrize("args,match", [
    (("sedan", 10.0, "A", 0.3, 0.1), r"speed_kmh must be in \[20, 120\]"),
    (("sedan", 60.0, "A", 3.0, 0.1), r"viv_freq_hz must be in \[0.05, 1\]"),
    (("sedan", 60.0, "A", 0.3, -0.1), r"viv_amp_m must be >= 0"),
    (("sedan", 60.0, "J", 0.3, 0.1), r"A..H"),
])
def test_table_bad_queries_name_value_and_range(table, args, match):
    with pytest.raises(ValueError, match=match):
        table.query(*args)


def test_changed_vehicle_parameters_are_detected(table):
    import dataclasses

    v = dataclasses.replace(get_vehicle("sedan"), m_s_kg=1700.0)
    with pytest.raises(ValueError, match="parameters changed"):
        check_table_matches(table, v, load_bridge(), PAPER)


def test_the_runtime_table_evaluator_equals_the_table_whatever_the_order_of_queries() -> None:
    """The node's "table" evaluator keeps the results of many (f, A) inputs (a step evaluates a
    few inputs for every vehicle, again and again); interleaved, repeated and outside-the-grid
    queries must give exactly what the table's query_many gives for each (oracle: a query of
    its own), and the labels ISO 2631-1's bands give."""
    import numpy as np

    from vivride_ros.comfort import comfort_label
    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.comfort.table import load_table
    from vivride_ros.runtime import make_comfort_evaluator
    from vivride_ros.settings import load_node_yaml

    settings = load_node_yaml()
    vehicles = tuple(settings["vehicles"])
    ev = make_comfort_evaluator("table", "A", load_bridge(), None, vehicles)
    table = load_table(None)
    speeds = settings.advisory_config(1650.0).speeds_kmh()
    rng = np.random.default_rng(5)
    inputs = [(float(f), float(a)) for f in rng.uniform(0.1, 0.6, 3) for a in rng.uniform(0, 0.3, 3)]
    inputs += [(0.33, 0.0), (0.33, 0.1)]
    for k in rng.integers(0, len(inputs), 60):
        f, a = inputs[k]
        v = vehicles[int(rng.integers(len(vehicles)))]
        got = ev(v, speeds, f, a)
        want = table.query_many([v], speeds, "A", f if a > 0 else 1.0, a)
        for name in ("ovtv", "msdv", "msi_percent", "exposure_s"):
            assert np.array_equal(getattr(got, name), want[name][0]), (f, a, v, name)
        assert got.comfort_label == tuple(comfort_label(float(o)) for o in want["ovtv"][0])
