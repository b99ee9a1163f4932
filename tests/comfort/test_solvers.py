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


# ------------------------------------------------------------------ fast-path building blocks
def test_s2_weighting_equals_weighting_response_times_s2():
    from vivride_ros.comfort.solvers import clear_grid_caches, s2_weighting
    from vivride_ros.comfort.weighting import WEIGHTINGS, weighting_response

    clear_grid_caches()
    f = np.concatenate([-np.geomspace(1e-3, 100, 300), [0.0], np.geomspace(1e-3, 100, 300)])
    for name in WEIGHTINGS:  # shared sections between weightings must not mix
        ref = (2j * np.pi * f) ** 2 * weighting_response(name, f)
        np.testing.assert_allclose(s2_weighting(name, ("test", f.size), f), ref, rtol=1e-13, atol=0)


def test_matmul_blocks_and_unit_phasors_are_exact():
    from vivride_ros.comfort.excitation import unit_phasors
    from vivride_ros.comfort.solvers import MATMUL_BLOCK_COLS, matmul_blocks

    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 14)) + 1j * rng.normal(size=(3, 14))
    b = rng.normal(size=(14, 2 * MATMUL_BLOCK_COLS + 17)) + 1j * rng.normal(size=(14, 2 * MATMUL_BLOCK_COLS + 17))
    np.testing.assert_allclose(matmul_blocks(a, b), a @ b, rtol=1e-14, atol=1e-13)
    for step, n in ((-0.43, 32769), (0.003, 11520), (2.0, 1), (0.1, 64)):
        np.testing.assert_allclose(unit_phasors(step, n), np.exp(1j * step * np.arange(n)), rtol=0, atol=1e-11)


def test_weighted_outputs_dedupe_proportional_rows():
    """Paper kinematics: 13 axis/weighting uses collapse to 10 (direction, weighting) pairs on 3
    directions; the seat_x use is h_s^2 times the pitch direction's Wd pair."""
    v = get_vehicle("sedan")
    uo = modal_model(v, "paper").unique_outputs(PAPER)
    assert len(uo.pairs) == 10 and uo.rows.shape[0] == 3  # heave, pitch, roll (seat_y = -h_s roll)
    k_x, sc_x = uo.uses[("seat_x", "ms")]
    k_ry, sc_ry = uo.uses[("seat_ry", "ms")]
    assert uo.pairs[k_x][0] == uo.pairs[k_ry][0] and uo.pairs[k_x][1] == "Wd" and uo.pairs[k_ry][1] == "We"
    assert sc_x == pytest.approx(v.h_s_m**2) and sc_ry == 1.0
    assert uo.uses[("seat_z", "ms")] == uo.uses[("floor_z", "ms")]
    assert uo.uses[("seat_z", "msdv")] == uo.uses[("backrest_z", "msdv")]


def test_rate_of_road_input_is_lazy_and_exact():
    """r' is computed only on first use, equals the spectral slope of the profile (faded), and
    adds up lazily."""
    from vivride_ros.comfort.bridge import sinusoidal_mode
    from scipy import fft as sfft

    from vivride_ros.comfort.excitation import DEFAULT_LEAD_IN_M, _fade
    from vivride_ros.comfort.road import generate_road

    v = get_vehicle("van")
    b = _short_bridge()
    inp = road_input(v, b, 50, "C", DT, seed=5)
    assert inp._rdot is None
    vs = 50 / 3.6
    n = inp.t_s.size
    n_fft = sfft.next_fast_len(int(np.ceil(n + v.wheelbase_m / (vs * DT))) + 16, real=True)
    road = generate_road("C", vs, n_fft, vs * DT, seed=5)
    x_f = vs * inp.t_s
    for i, (track, back) in enumerate([("left", 0.0), ("right", 0.0), ("left", v.wheelbase_m), ("right", v.wheelbase_m)]):
        z = road.sample(track, x_f[0] - back)[:n]
        dz = road.sample(track, x_f[0] - back, derivative=True)[:n]
        w, dw = _fade(x_f - back, DEFAULT_LEAD_IN_M)
        np.testing.assert_allclose(inp.r_m[i], w * z, rtol=0, atol=1e-12 * np.abs(z).max())
        np.testing.assert_allclose(inp.rdot_m_s[i], vs * (w * dz + dw * z), rtol=0, atol=1e-11 * np.abs(vs * dz).max())
    mode = sinusoidal_mode("S", 0.5, 1, b.length_m)
    r2 = road_input(v, b, 50, "C", DT, seed=5)
    w2 = viv_input(v, b, mode, 50, 0.5, 0.1, DT)
    both = r2 + w2
    assert both._rdot is None
    np.testing.assert_array_equal(both.rdot_m_s, r2.rdot_m_s + w2.rdot_m_s)


@pytest.mark.parametrize("kin", ["paper", "seat_point"])
def test_output_transfer_equals_direct_solve(kin):
    """The cached partial-fraction transfers of the distinct outputs = G (M s^2 + C s + K)^-1
    (K_r + s C_r) from a direct solve (acceleration transfer / s^2)."""
    from vivride_ros.comfort.conventions import Conventions

    conv = Conventions(kinematics=kin)
    v = get_vehicle("truck")
    mm = modal_model(v, kin)
    uo = mm.unique_outputs(conv)
    f = np.linspace(0.01, 60.0, 700)
    H = mm.output_transfer(conv, ("test", f.size), f)  # (D, 4, F)
    direct = acceleration_transfer(v, f, kin)[:, :, :4] / (2j * np.pi * f)[:, None, None] ** 2
    from vivride_ros.comfort.vehicles import output_matrix

    G = output_matrix(v, kin)[:, mm.dofs]
    for ax, (k, sc) in uo.uses.items():
        if k < 0:
            continue
        d = uo.pairs[k][0]
        row = OUTPUT_AXES.index(ax[0])
        scale = G[row][np.argmax(np.abs(G[row]))]
        np.testing.assert_allclose(scale * H[d].T, direct[:, row], rtol=1e-9, atol=1e-12 * np.abs(direct[:, row]).max())
