"""Newmark-beta vs the fast FFT path, and the modal transfer vs a direct linear solve."""

from __future__ import annotations

import numpy as np
import pytest

from vivride_ros.comfort.bridge import load_bridge
from vivride_ros.comfort.conventions import PAPER, axis_mean_squares_from_timeseries, combine
from vivride_ros.comfort.excitation import road_input, viv_input
from vivride_ros.comfort.solvers import fft_response, modal_model, newmark_response
from vivride_ros.comfort.vehicles import OUTPUT_AXES, acceleration_transfer, get_vehicle

DT = 0.005
FS = 1 / DT


@pytest.mark.parametrize("name", ["sedan", "truck", "van", "bus"])
@pytest.mark.parametrize("kin", ["paper", "seat_point"])
def test_modal_transfer_equals_direct_solve(name, kin):
    v = get_vehicle(name)
    f = np.concatenate([np.linspace(0.0, 30.0, 301), [0.082, 1.5, 8.8]])
    direct = acceleration_transfer(v, f, kin)
    modal = modal_model(v, kin).transfer(f)
    np.testing.assert_allclose(modal, direct, rtol=0, atol=1e-9 * np.abs(direct).max())


def _short_bridge():
    import dataclasses

    b = load_bridge()
    return dataclasses.replace(b, length_m=300.0)


@pytest.fixture(scope="module")
def responses():
    b = _short_bridge()
    from vivride_ros.comfort.bridge import sinusoidal_mode

    mode = sinusoidal_mode("S", 0.5, 1, b.length_m)
    out = {}
    for name in ("sedan", "truck"):
        v = get_vehicle(name)
        inp = road_input(v, b, 60, "B", DT, seed=4) + viv_input(v, b, mode, 60, 0.5, 0.05, DT)
        out[name] = (inp, newmark_response(v, inp), fft_response(v, inp))
    return out


@pytest.mark.parametrize("name", ["sedan", "truck"])
def test_newmark_and_fft_time_histories_agree(responses, name):
    inp, an, af = responses[name]
    for ax in ("seat_z", "seat_rx", "seat_ry", "seat_x"):
        i = OUTPUT_AXES.index(ax)
        err = np.sqrt(np.mean((an[i] - af[i]) ** 2)) / np.sqrt(np.mean(af[i] ** 2))
        # pointwise difference includes Newmark period elongation ~ (w dt)^2 / 12 at wheel hop
        assert err < 0.03, (ax, err)


@pytest.mark.parametrize("name", ["sedan", "truck"])
def test_newmark_and_fft_ovtv_msi_within_2_percent(responses, name):
    inp, an, af = responses[name]
    fs = 1 / DT
    o1, _, m1 = combine(axis_mean_squares_from_timeseries(an, fs, inp.window, PAPER), PAPER)
    o2, _, m2 = combine(axis_mean_squares_from_timeseries(af, fs, inp.window, PAPER), PAPER)
    assert o1 == pytest.approx(o2, rel=0.02)
    assert m1 == pytest.approx(m2, rel=0.02)


def test_steady_sinusoid_amplitude_matches_closed_form_gain():
    """Uniform sinusoidal lift of all wheels: Newmark steady state = |sum_i H_i(f)| (direct solve)."""
    v = get_vehicle("van")
    b = _short_bridge()
    f0 = 1.3
    inp = road_input(v, b, 40, "A", DT, seed=0)
    t = inp.t_s - inp.t_s[0]
    ramp = np.clip(t / 5.0, 0, 1)
    r = np.tile(0.01 * ramp * np.sin(2 * np.pi * f0 * t), (4, 1))
    rdot = np.tile(0.01 * (ramp * 2 * np.pi * f0 * np.cos(2 * np.pi * f0 * t)
                           + (t < 5.0) / 5.0 * np.sin(2 * np.pi * f0 * t)), (4, 1))
    from vivride_ros.comfort.excitation import WheelInput

    an = newmark_response(v, WheelInput(inp.t_s, r, rdot, inp.window))
    z = OUTPUT_AXES.index("seat_z")
    tail = t > t[-1] - 10.0
    amp = np.sqrt(2 * np.mean(an[z][tail] ** 2))
    gain = abs(acceleration_transfer(v, np.array([f0]))[0, z].sum())
    assert amp == pytest.approx(0.01 * gain, rel=0.01)


def test_symmetric_left_right_input_gives_no_roll():
    v = get_vehicle("sedan")
    b = _short_bridge()
    inp = road_input(v, b, 50, "C", DT, seed=1)
    inp.r_m[1] = inp.r_m[0]
    inp.r_m[3] = inp.r_m[2]
    inp.rdot_m_s[1] = inp.rdot_m_s[0]
    inp.rdot_m_s[3] = inp.rdot_m_s[2]
    an = newmark_response(v, inp)
    assert np.abs(an[OUTPUT_AXES.index("seat_rx")]).max() < 1e-9
    assert np.abs(an[OUTPUT_AXES.index("seat_ry")]).max() > 0.01


@pytest.mark.parametrize("name", ["van", "bus"])
def test_fast_path_weighting_in_frequency_domain_equals_weighting_time_histories(responses, name):
    """fast_axis_mean_squares (spectra x weighting) = weight(fft_response(...)) time histories."""
    from vivride_ros.comfort.solvers import fast_axis_mean_squares

    b = _short_bridge()
    v = get_vehicle(name)
    inp = road_input(v, b, 70, "C", DT, seed=2) + viv_input(v, b, b.modes[5], 70, 0.233, 0.2, DT)
    ref = axis_mean_squares_from_timeseries(fft_response(v, inp), FS, inp.window, PAPER)
    fast = fast_axis_mean_squares(v, inp, PAPER)
    for ax in PAPER.ovtv_axes:
        assert fast.ms_weighted[ax] == pytest.approx(ref.ms_weighted[ax], rel=1e-4, abs=1e-20), ax  # paddings differ (20 s vs 100 s)
    for ax in PAPER.msi_axes:
        assert fast.msdv2[ax] == pytest.approx(ref.msdv2[ax], rel=1e-4, abs=1e-20), ax  # paddings differ (20 s vs 100 s)


def test_seat_point_kinematics_raise_road_only_ovtv():
    from vivride_ros.comfort.conventions import Conventions
    from vivride_ros.comfort.deterministic import expected_comfort

    b = load_bridge()
    for name in ("sedan", "van"):
        v = get_vehicle(name)
        paper = expected_comfort(v, b, 80, "A", None, 0.3, 0.0, PAPER).ovtv
        seat = expected_comfort(v, b, 80, "A", None, 0.3, 0.0, Conventions(kinematics="seat_point")).ovtv
        assert seat > 1.2 * paper, name
