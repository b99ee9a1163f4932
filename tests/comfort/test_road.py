"""ISO 8608 road roughness: class band, sigma, coherence, exact delay, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from vivride_ros.comfort.road import (
    coherence_sq,
    generate_road,
    gd_n0_m3,
    road_psd_spatial,
)

# ISO 8608 Table values: class-mean sigma over 0.011..2.83 cycles/m
ISO_SIGMA_MM = {"A": 3.81, "B": 7.61, "C": 15.23}


def test_class_mean_values_iso_8608():
    assert gd_n0_m3("A") == pytest.approx(16e-6)
    assert gd_n0_m3("B") == pytest.approx(64e-6)
    assert gd_n0_m3("H") == pytest.approx(16e-6 * 4**7)


@pytest.mark.parametrize("road_class", ["A", "B", "C"])
def test_sigma_at_10_m_s_over_165_s_near_iso(road_class):
    speed, duration = 10.0, 165.0
    n = 2**15
    road = generate_road(road_class, speed, n, speed * duration / n, seed=3)
    sigma_mm = road.sample("left").std() * 1e3
    assert sigma_mm == pytest.approx(ISO_SIGMA_MM[road_class], rel=0.03)
    # the right track is random in amplitude too; its ensemble has the same variance
    sig_r = np.mean([generate_road(road_class, speed, n, speed * duration / n, seed=s).sample("right").std()
                     for s in range(8)]) * 1e3
    assert sig_r == pytest.approx(ISO_SIGMA_MM[road_class], rel=0.06)


@pytest.mark.parametrize("model", ["filtered", "iso"])
def test_welch_spectrum_of_class_b_profile_within_class_b_band(model):
    """ISO 8608 class B: Gd(n0) between 32e-6 and 128e-6 m^3 (normalised by (n/n0)^2)."""
    dx = 0.05
    n = 2**18
    road = generate_road("B", 20.0, n, dx, seed=7, model=model)
    z = road.sample("left")
    nn, p = signal.welch(z, fs=1 / dx, nperseg=2**13)
    sel = (nn > 0.05) & (nn < 2.5)
    norm = p[sel] * (nn[sel] / 0.1) ** 2
    assert np.all(norm > 32e-6) and np.all(norm < 128e-6)
    # and the estimate follows the model PSD on average
    ratio = p[sel] / road_psd_spatial(nn[sel], "B", model=model)
    assert np.median(ratio) == pytest.approx(1.0, abs=0.1)


def test_left_right_coherence_as_paper_eq20():
    speed = 15.0
    dt = 0.02
    n = 2**18
    road = generate_road("C", speed, n, speed * dt, seed=11)
    f, coh = signal.coherence(road.sample("left"), road.sample("right"), fs=1 / dt, nperseg=1024)
    for f0 in (0.3, 0.8, 1.5, 3.0, 10.0):
        i = np.argmin(np.abs(f - f0))
        expect = 1 - 0.45 * f0 if f0 <= 2 else 0.1
        band = coh[i - 3 : i + 4].mean()
        assert band == pytest.approx(expect, abs=0.07), f0
    assert coherence_sq(np.array([0.0, 2.0, 2.01])).tolist() == pytest.approx([1.0, 0.1, 0.1])


def test_rear_wheel_sees_front_profile_exactly_one_wheelbase_later():
    dx = 0.1
    road = generate_road("A", 20.0, 4096, dx, seed=5)
    front = road.sample("left")
    rear = road.sample("left", offset_m=-3.1)  # 31 samples behind
    np.testing.assert_allclose(rear, np.roll(front, 31), atol=1e-12)
    # fractional shift is exact too: the slope equals a fine central difference
    h = 1e-4
    fd = (road.sample("left", offset_m=-3.1 + h) - road.sample("left", offset_m=-3.1 - h)) / (2 * h)
    slope = road.sample("left", offset_m=-3.1, derivative=True)
    np.testing.assert_allclose(fd, slope, atol=1e-5 * np.abs(slope).max())


def test_same_seed_same_profile_and_different_seed_differs():
    a = generate_road("B", 10.0, 1024, 0.1, seed=1).sample("left")
    b = generate_road("B", 10.0, 1024, 0.1, seed=1).sample("left")
    c = generate_road("B", 10.0, 1024, 0.1, seed=2).sample("left")
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("bad", ["I", "a1", "", "Z", 3])
def test_bad_road_class_names_allowed_range(bad):
    with pytest.raises(ValueError, match="A..H"):
        gd_n0_m3(bad)
