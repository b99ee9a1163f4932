"""13-DOF vehicle model: loading, assembly and modal checks against closed forms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vivride_ros.config import ConfigError
from vivride_ros.comfort.vehicles import (
    OUTPUT_AXES,
    Vehicle,
    acceleration_transfer,
    assemble_matrices,
    get_vehicle,
    load_vehicles,
    modes,
    natural_frequencies_hz,
)

VERTICAL = [0, 1, 2, 5, 6, 7, 8]
LATERAL = [3, 4, 9, 10, 11, 12]


def test_shipped_vehicles_load_with_paper_values():
    v = load_vehicles()
    assert set(v) == {"sedan", "truck", "van", "bus"}
    assert v["sedan"].m_s_kg == 1600
    assert v["sedan"].k_tz_front_n_per_m == 192e3  # kN/m converted to N/m
    assert v["bus"].c_sz_rear_ns_per_m == pytest.approx(18.3e3)
    assert v["van"].wheelbase_m == pytest.approx(5.6)


@pytest.mark.parametrize("name", ["sedan", "truck", "van", "bus"])
def test_matrices_symmetric_and_positive_definite(name):
    m = assemble_matrices(get_vehicle(name))
    for A in (m.M, m.C, m.K):
        np.testing.assert_allclose(A, A.T, atol=0)
    assert np.linalg.eigvalsh(m.M).min() > 0
    assert np.linalg.eigvalsh(m.K).min() > 0  # tyres ground every DOF
    assert np.linalg.eigvalsh(m.C).min() >= -1e-9 * np.abs(m.C).max()


@pytest.mark.parametrize("name", ["sedan", "truck", "van", "bus"])
def test_rigid_translation_under_uniform_input(name):
    """Static check: lifting all four contact points by 1 m lifts body and wheels by 1 m."""
    m = assemble_matrices(get_vehicle(name))
    r = np.zeros(8)
    r[:4] = 1.0
    q = np.linalg.solve(m.K, m.K_r @ r)
    expected = np.zeros(13)
    expected[[0, 5, 6, 7, 8]] = 1.0
    np.testing.assert_allclose(q, expected, atol=1e-12)


def _dominant(phi_col, idx):
    return int(np.argmax(np.abs(phi_col[idx]) / np.abs(phi_col).max()))


def test_sedan_body_bounce_and_wheel_hop():
    f, phi = modes(get_vehicle("sedan"))
    # mode whose kinetic energy is mostly in the body vertical DOF
    M = assemble_matrices(get_vehicle("sedan")).M
    energy = (phi**2) * np.diag(M)[:, None]
    bounce = f[np.argmax(energy[0] / energy.sum(axis=0))]
    assert 1.3 < bounce < 1.7  # paper: about 1.5 Hz
    hop = f[np.argmax(energy[5:9].sum(axis=0) / energy.sum(axis=0))]
    assert 8.0 < hop < 10.0  # paper: about 9 Hz


@pytest.mark.parametrize("name,lo,hi", [("truck", 3.3, 5.0), ("van", 3.8, 5.5)])
def test_heavy_wheels_hop_near_4_to_5_hz(name, lo, hi):
    v = get_vehicle(name)
    f, phi = modes(v)
    M = assemble_matrices(v).M
    energy = (phi**2) * np.diag(M)[:, None]
    wheel_vertical = energy[5:9].sum(axis=0) / energy.sum(axis=0)
    hop = f[wheel_vertical > 0.5]
    assert hop.size >= 4
    assert lo < hop.min() and hop.max() < hi


def test_symmetric_vehicle_heave_equals_quarter_car_closed_form():
    """A vehicle with identical corners (a1 = a2) has a heave pair equal to the quarter car.

    Quarter car: masses ms/4, mt; eigenvalues of the 2x2 problem solved by the quadratic formula.
    """
    base = get_vehicle("sedan")
    v = dataclasses.replace(
        base, a2_m=base.a1_m, c_sz_rear_ns_per_m=base.c_sz_front_ns_per_m
    )
    ms, mt = v.m_s_kg / 4, v.m_t_front_kg
    ks, kt = v.k_sz_front_n_per_m, v.k_tz_front_n_per_m
    # det([[ks - ms w2, -ks], [-ks, ks + kt - mt w2]]) = 0
    a = ms * mt
    b = -(ks * mt + (ks + kt) * ms)
    c = ks * kt
    w2 = np.array([(-b - np.sqrt(b * b - 4 * a * c)) / (2 * a), (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)])
    f_qc = np.sqrt(w2) / (2 * np.pi)
    f = natural_frequencies_hz(v)
    for fq in f_qc:
        assert np.min(np.abs(f - fq)) < 1e-9 * fq


def test_lateral_dofs_decoupled_and_without_vertical_input():
    m = assemble_matrices(get_vehicle("bus"))
    np.testing.assert_array_equal(m.K[np.ix_(VERTICAL, LATERAL)], 0)
    np.testing.assert_array_equal(m.C[np.ix_(VERTICAL, LATERAL)], 0)
    np.testing.assert_array_equal(m.K_r[LATERAL, :4], 0)
    assert np.all(m.K_r[LATERAL, 4:].sum(axis=0) > 0)  # lateral inputs exist, unused


def test_low_frequency_uniform_input_gives_rigid_body_acceleration():
    """At 0.05 Hz the body follows a uniform deck motion: seat_z/r = -w^2 (sum over 4 wheels)."""
    f = np.array([0.05])
    H = acceleration_transfer(get_vehicle("sedan"), f)
    z = OUTPUT_AXES.index("seat_z")
    np.testing.assert_allclose(H[0, z].sum().real, -(2 * np.pi * 0.05) ** 2, rtol=3e-3)  # (f/f_bounce)^2 ~ 1e-3


def test_seat_point_kinematics_adds_pitch_lever():
    v = get_vehicle("sedan")
    f = np.array([1.0, 2.0])
    Hp = acceleration_transfer(v, f, "paper")
    Hs = acceleration_transfer(v, f, "seat_point")
    z, ry, rx = (OUTPUT_AXES.index(a) for a in ("seat_z", "seat_ry", "seat_rx"))
    np.testing.assert_allclose(Hs[:, z], Hp[:, z] + v.d_s_m * Hp[:, ry] + v.y_s_m * Hp[:, rx])
    with pytest.raises(ValueError, match="kinematics"):
        acceleration_transfer(v, f, "driver")


def test_unknown_vehicle_names_known_ones():
    with pytest.raises(ValueError, match="unknown vehicle 'tank'.*sedan"):
        get_vehicle("tank")


def test_bad_vehicle_file_names_file_and_key(tmp_path):
    import yaml

    data = yaml.safe_load(open(load_vehicles.__globals__["DEFAULT_VEHICLES_PATH"]))
    data["vehicles"]["sedan"]["m_s_kg"] = -3
    p = tmp_path / "vehicles.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"vehicles.yaml: vehicles.sedan.m_s_kg: must be > 0"):
        load_vehicles(p)
    data["vehicles"]["sedan"]["m_s_kg"] = 1600
    data["vehicles"]["sedan"]["m_s_kgg"] = 1600
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="unknown key.*m_s_kgg"):
        load_vehicles(p)


def test_user_vehicle_accepted(tmp_path):
    import yaml

    data = yaml.safe_load(open(load_vehicles.__globals__["DEFAULT_VEHICLES_PATH"]))
    data["vehicles"]["suv"] = dict(data["vehicles"]["sedan"], m_s_kg=2200, label="SUV")
    p = tmp_path / "vehicles.yaml"
    p.write_text(yaml.safe_dump(data))
    v = load_vehicles(p)
    assert isinstance(v["suv"], Vehicle) and v["suv"].m_s_kg == 2200
