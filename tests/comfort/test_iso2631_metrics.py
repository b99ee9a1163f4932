"""ISO 2631-1 evaluation quantities against hand computations and closed forms.

Oracles: weighting factors from ISO 2631-1:1997 Tables 3 and 4 (x 1000, three significant
figures, at nominal band centres), the axis weightings and factors of ISO 2631-1:1997 8.2 as
listed in issue 3, the comfort bands of ISO 2631-1:1997 C.2.3, and closed forms for sinusoids:
rms = A/sqrt(2), VDV = A (3T/8)^(1/4), MSDV = |Wf| A sqrt(T/2).  Tolerances: the tables'
rounding (<= 0.1 % for the entries used) plus the 1 % accuracy of the sampled weighting
(issue 3), unless stated otherwise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vivride_ros.comfort import (
    AXES,
    AXIS_FACTOR_SETS,
    axis_factor,
    axis_weighting,
    combine_axes,
    comfort_label,
    comfort_labels,
    crest_factor,
    evaluate_axis,
    msdv,
    msi,
    mtvv,
    ovtv,
    running_rms,
    vdv,
    weight,
)

FS = 100.0


def sine(freq_hz: float, amp: float, dur_s: float, fs: float = FS, phase: float = 0.0):
    t = np.arange(int(round(dur_s * fs))) / fs
    return amp * np.sin(2 * np.pi * freq_hz * t + phase)


def test_axes_weightings_and_factors_are_those_of_iso_2631_1() -> None:
    expected = {
        "seat_x": ("Wd", 1.0), "seat_y": ("Wd", 1.0), "seat_z": ("Wk", 1.0),
        "seat_rx": ("We", 0.63), "seat_ry": ("We", 0.40), "seat_rz": ("We", 0.20),
        "backrest_x": ("Wc", 0.8), "backrest_y": ("Wd", 0.5), "backrest_z": ("Wd", 0.4),
        "floor_x": ("Wk", 0.25), "floor_y": ("Wk", 0.25), "floor_z": ("Wk", 0.4),
    }  # fmt: skip
    assert AXES == expected
    for axis, (w, k) in expected.items():
        assert axis_weighting(axis) == w
        assert axis_factor(axis) == k
    paper = dict(AXIS_FACTOR_SETS["paper"])
    assert (paper.pop("seat_rx"), paper.pop("seat_ry"), paper.pop("seat_rz")) == (0.2, 0.4, 0.63)
    assert all(paper[a] == k for a, (_, k) in expected.items() if a in paper)


def test_ovtv_of_known_eight_axis_signal_equals_hand_computation() -> None:
    """The paper's eight axes, each a sinusoid at an ISO band centre; factors from ISO 8.2."""
    # axis: (frequency Hz, amplitude, tabulated factor of the axis weighting at that frequency)
    spec = {
        "seat_z": (5.0, 0.8, 1.039),  # Wk, Table 3
        "seat_y": (1.0, 0.5, 1.011),  # Wd, Table 3
        "seat_rx": (0.8, 0.3, 0.941),  # We, Table 4 (rad/s^2)
        "seat_ry": (2.0, 0.2, 0.512),  # We, Table 4 (rad/s^2)
        "backrest_y": (2.5, 0.6, 0.776),  # Wd, Table 3
        "backrest_z": (1.25, 0.4, 1.008),  # Wd, Table 3
        "floor_y": (6.3, 1.0, 1.054),  # Wk, Table 3
        "floor_z": (4.0, 1.2, 0.967),  # Wk, Table 3
    }
    k_iso = {"seat_z": 1.0, "seat_y": 1.0, "seat_rx": 0.63, "seat_ry": 0.40,
             "backrest_y": 0.5, "backrest_z": 0.4, "floor_y": 0.25, "floor_z": 0.4}  # fmt: skip
    k_paper = {**k_iso, "seat_rx": 0.20}
    dur = 400.0
    axes = {a: sine(f, amp, dur) for a, (f, amp, _) in spec.items()}
    for factors, k in (("iso", k_iso), ("paper", k_paper)):
        hand = math.sqrt(sum((k[a] * amp * w / math.sqrt(2)) ** 2 for a, (_, amp, w) in spec.items()))
        assert ovtv(axes, FS, factors=factors) == pytest.approx(hand, rel=0.01)
    # the two factor sets differ only through seat_rx here: a real, visible difference
    assert ovtv(axes, FS, factors="iso") > 1.01 * ovtv(axes, FS, factors="paper")


def test_combine_axes_is_root_sum_square_with_factors() -> None:
    assert combine_axes({"seat_z": 0.3, "floor_z": 0.5, "seat_rz": 1.0}) == pytest.approx(
        math.sqrt(0.3**2 + (0.4 * 0.5) ** 2 + (0.2 * 1.0) ** 2)
    )
    assert combine_axes({"seat_rz": 1.0}, factors="paper") == pytest.approx(0.63)


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    axes=st.lists(st.sampled_from(sorted(AXES)), min_size=2, max_size=6, unique=True),
    data=st.data(),
)
def test_ovtv_does_not_depend_on_axis_order(seed: int, axes: list[str], data) -> None:
    rng = np.random.default_rng(seed)
    signals = {a: rng.standard_normal(600) for a in axes}
    order = data.draw(st.permutations(axes))
    reordered = {a: signals[a] for a in order}
    assert ovtv(reordered, FS) == pytest.approx(ovtv(signals, FS), rel=1e-12)


def test_msdv_of_02hz_sinusoid_over_2h_matches_closed_form() -> None:
    """MSDV = |Wf(0.2 Hz)| * A * sqrt(T / 2); |Wf(0.2)| = 0.992 (ISO 2631-1 Table 3)."""
    fs, dur_s = 20.0, 7200.0
    x = sine(0.2, 1.0, dur_s, fs)
    expected = 0.992 * math.sqrt(dur_s / 2)  # 59.52 m/s^1.5
    # table rounding 0.05 %; start transient of the causal filter < 0.1 %
    assert msdv({"seat_z": x}, fs) == pytest.approx(expected, rel=0.002)
    assert msi({"seat_z": x}, fs) == pytest.approx(expected / 3, rel=0.002)
    assert msi({"seat_z": x}, fs, km=0.5) == pytest.approx(expected / 2, rel=0.002)


def test_total_msdv_is_root_sum_square_over_the_axes_given() -> None:
    fs = 20.0
    a = sine(0.2, 1.0, 1800.0, fs)
    b = sine(0.16, 0.5, 1800.0, fs, phase=0.4)
    one = msdv({"seat_z": a}, fs)
    two = msdv({"seat_z": b}, fs)
    five = msdv({"seat_z": a, "floor_z": b, "backrest_z": a, "seat_rx": b, "seat_ry": a}, fs)
    assert five == pytest.approx(math.sqrt(3 * one**2 + 2 * two**2), rel=1e-12)


@settings(max_examples=8, deadline=None)
@given(freq_hz=st.sampled_from([0.125, 0.2, 0.25, 0.4]), repeats=st.integers(2, 6))
def test_msdv_grows_as_square_root_of_exposure(freq_hz: float, repeats: int) -> None:
    fs = 20.0
    base = sine(freq_hz, 1.0, 1000.0, fs)  # an integer number of cycles
    ratio = msdv({"seat_z": np.tile(base, repeats)}, fs) / msdv({"seat_z": base}, fs)
    # the only non-stationary part is the causal start transient (~0.4 % of the 1000 s energy
    # at 0.125 Hz, where the Wf filter rings longest)
    assert ratio == pytest.approx(math.sqrt(repeats), rel=0.005)


def test_running_rms_mtvv_vdv_and_crest_factor_of_sinusoid_and_burst() -> None:
    fs, amp = 200.0, 1.7
    x = sine(2.0, amp, 30.0, fs)
    rr = running_rms(x, fs, tau_s=1.0)  # 1 s = two full periods
    assert rr.shape == (x.size - 200 + 1,)
    np.testing.assert_allclose(rr, amp / math.sqrt(2), rtol=1e-9)
    assert vdv(x, fs) == pytest.approx(amp * (3 * 30.0 / 8) ** 0.25, rel=1e-9)
    assert crest_factor(x) == pytest.approx(math.sqrt(2), rel=1e-4)
    burst = np.zeros(int(20 * fs))
    burst[1000:1200] = sine(5.0, 3.0, 1.0, fs)  # one second of 5 Hz, amplitude 3
    assert mtvv(burst, fs) == pytest.approx(3.0 / math.sqrt(2), rel=1e-9)
    impulse = np.zeros(400)
    impulse[17] = -2.0
    assert crest_factor(impulse) == pytest.approx(20.0)  # sqrt(N) for a single spike


def test_evaluate_axis_flags_high_crest_factor() -> None:
    fs = 100.0
    rng = np.random.default_rng(5)
    smooth = sine(4.0, 1.0, 60.0, fs)
    shock = 0.05 * rng.standard_normal(6000)
    shock[3000:3003] += 50.0  # a short shock in low-level vibration
    e_smooth = evaluate_axis(smooth, fs, "Wk")
    e_shock = evaluate_axis(shock, fs, "Wk")
    assert not e_smooth.additional_required and e_smooth.crest_factor < 2.0
    assert e_shock.additional_required and e_shock.crest_factor > 9.0
    assert e_shock.mtvv_ratio > 1.5 and e_shock.vdv_ratio > 1.75
    y = weight(smooth, fs, "Wk")
    assert e_smooth.rms == pytest.approx(float(np.sqrt(np.mean(y**2))))
    assert e_smooth.vdv == pytest.approx(vdv(y, fs))


@pytest.mark.parametrize(
    ("value", "labels", "primary"),
    [
        (0.0, ("not uncomfortable",), "not uncomfortable"),
        (0.3149, ("not uncomfortable",), "not uncomfortable"),
        (0.315, ("a little uncomfortable",), "a little uncomfortable"),
        (0.5, ("a little uncomfortable", "fairly uncomfortable"), "fairly uncomfortable"),
        (0.63, ("fairly uncomfortable",), "fairly uncomfortable"),
        (0.9, ("fairly uncomfortable", "uncomfortable"), "uncomfortable"),
        (1.0, ("uncomfortable",), "uncomfortable"),
        (1.3, ("uncomfortable", "very uncomfortable"), "very uncomfortable"),
        (1.6, ("very uncomfortable",), "very uncomfortable"),
        (2.2, ("very uncomfortable", "extremely uncomfortable"), "extremely uncomfortable"),
        (2.5, ("extremely uncomfortable",), "extremely uncomfortable"),
        (40.0, ("extremely uncomfortable",), "extremely uncomfortable"),
    ],
)
def test_comfort_bands_of_iso_2631_1_annex_c(value: float, labels: tuple, primary: str) -> None:
    assert comfort_labels(value) == labels
    assert comfort_label(value) == primary


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: ovtv({"seat_q": np.ones(10)}, FS), "unknown axis 'seat_q'"),
        (lambda: ovtv({}, FS), "empty"),
        (lambda: ovtv({"seat_z": [1.0, math.nan]}, FS), "seat_z.*NaN"),
        (lambda: ovtv({"seat_z": []}, FS), "seat_z.*empty"),
        (lambda: ovtv({"seat_z": np.ones(10), "floor_z": np.ones(11)}, FS), "same number"),
        (lambda: ovtv({"seat_z": np.ones(10)}, FS, factors="vdi"), "factor set 'vdi'"),
        (lambda: ovtv({"seat_z": np.ones(10)}, 0.0), "fs_hz"),
        (lambda: ovtv({"seat_z": np.ones(10)}, 5.0), "too low"),
        (lambda: msdv({"seat_z": [math.inf]}, FS), "NaN/inf"),
        (lambda: msdv([1.0, 2.0], FS), "mapping"),
        (lambda: msi({"seat_z": np.ones(10)}, FS, km=0.0), "km"),
        (lambda: msi({"seat_z": np.ones(10)}, FS, km=math.nan), "km"),
        (lambda: axis_factor("seat_w"), "unknown axis"),
        (lambda: axis_weighting("z"), "unknown axis"),
        (lambda: running_rms(np.ones(50), FS, tau_s=1.0), "shorter than the integration"),
        (lambda: running_rms(np.ones(500), FS, tau_s=0.0), "tau_s"),
        (lambda: vdv(np.ones((2, 5)), FS), "1-D"),
        (lambda: crest_factor(np.zeros(10)), "identically zero"),
        (lambda: comfort_labels(-0.1), "ovtv_ms2"),
        (lambda: comfort_label(math.nan), "ovtv_ms2"),
        (lambda: combine_axes({"seat_z": -1.0}), "seat_z"),
    ],
)
def test_bad_input_raises_value_error_naming_the_problem(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


def test_every_axis_is_accepted_by_ovtv() -> None:
    rng = np.random.default_rng(11)
    axes = {a: rng.standard_normal(300) for a in AXES}
    total = ovtv(axes, FS)
    parts = [ovtv({a: x}, FS) for a, x in axes.items()]
    assert total == pytest.approx(math.sqrt(sum(p**2 for p in parts)), rel=1e-12)


def test_comfort_label_many_is_comfort_label_of_each_value() -> None:
    """The table path labels every speed of a query at once (``comfort_label_many``); each label
    must be the one ``comfort_label`` gives: at every band edge of ISO 2631-1 C.2.3, just below
    each edge, inside the overlaps, far above; a value that is not finite and >= 0 raises."""
    from vivride_ros.comfort.metrics import COMFORT_BANDS, comfort_label, comfort_label_many

    edges = sorted({b for _, lo, hi in COMFORT_BANDS for b in (lo, hi) if math.isfinite(b)})
    values = np.array(edges + [np.nextafter(e, -1.0) for e in edges if e > 0]
                      + list(np.linspace(0.0, 3.0, 301)) + [0.55, 0.7, 2.2, 40.0])
    assert comfort_label_many(values) == tuple(comfort_label(float(v)) for v in values)
    assert comfort_label_many(np.array([0.6]))[0] == "fairly uncomfortable"  # the standard's overlap
    for bad in (np.nan, -0.1, np.inf):
        with pytest.raises(ValueError):
            comfort_label_many(np.array([0.2, bad]))
