"""Frequency weightings of ISO 2631-1 against the standard's tables and against closed forms.

Oracles (all from outside the code under test):

* ISO 2631-1:1997, Table 3 (principal weightings Wk, Wd, Wf) and Table 4 (additional weightings
  Wc, We, Wj): weighting factors x 1000 at the one-third-octave band centres, printed to three
  significant figures (two for the smallest Wf entries).  The tables are evaluated at the
  *nominal* band centres (the exact centres 10^(n/10) differ by up to 1.8 % from the entries).
  Tolerance: half a unit of the last printed digit (the rounding) plus 0.2 % of the value,
  because two Wk entries of the printed table (1.25 Hz: 484, 16 Hz: 768) lie 0.1 % off the
  standard's own formulas (Annex A), beyond rounding; 0.2 % still exposes a 2 % error in any
  corner frequency or Q (checked by ``test_table_comparison_detects_wrong_parameters``).
  Wd at 10 Hz is entered as 202: a public transcription prints 212, which contradicts the
  table's own 1/f slope (253 at 8 Hz, 161 at 12.5 Hz) and We at 5 Hz (202, the same a-v
  transition one octave lower).
* ISO 8041:2005 values of the weightings at their reference frequency 100 rad/s, as listed by
  https://zetlab.com/en/shop/virtual-devices/frequency-weighting-functions (four significant
  figures): Wb 0.8126, Wc 0.5145, Wd 0.1261, We 0.06287, Wj 1.019.  No one-third-octave table of
  Wb was available, so Wb is also checked against the BS 6841:1987 formulation (gain 0.4 and an
  upward step rising from 1 to (f6/f5)^2), written out independently below.
* Time-domain filtering: steady sinusoids must come out with amplitude A * |W(f)| within 1 %
  (issue 3) from 0.1 Hz (Wf) / 0.5 Hz (others) up to fs/4.
"""

from __future__ import annotations

import dataclasses
import math
from decimal import Decimal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal as sps

from vivride_ros.comfort import (
    WEIGHTING_PARAMETERS,
    WEIGHTINGS,
    design_weighting,
    weight,
    weight_block,
    weighted_rms,
    weighting_gain,
    weighting_response,
)

# ISO 2631-1:1997 nominal one-third-octave band centres, Hz.
BANDS_HZ = (
    "0.1 0.125 0.16 0.2 0.25 0.315 0.4 0.5 0.63 0.8 1 1.25 1.6 2 2.5 3.15 4 5 6.3 8 10 12.5 16 "
    "20 25 31.5 40 50 63 80"
).split()
WF_BANDS_HZ = (
    "0.02 0.025 0.0315 0.04 0.05 0.063 0.08 0.1 0.125 0.16 0.2 0.25 0.315 0.4 0.5 0.63 0.8 1 "
    "1.25 1.6 2 2.5 3.15 4"
).split()

# ISO 2631-1:1997 Table 3 (Wk, Wd, Wf) and Table 4 (Wc, We, Wj): factor x 1000, as printed.
ISO_TABLES: dict[str, tuple[list[str], str]] = {
    "Wk": (
        BANDS_HZ,
        "31.2 48.6 79.0 121 182 263 352 418 459 477 482 484 494 531 631 804 967 1039 1054 1036 "
        "988 902 768 636 513 405 314 246 186 132",
    ),
    "Wd": (
        BANDS_HZ,
        "62.4 97.3 158 243 365 530 713 853 944 992 1011 1008 968 890 776 642 512 409 323 253 "
        "202 161 125 100 80.0 63.2 49.4 38.8 29.5 21.1",
    ),
    "Wf": (
        WF_BANDS_HZ,
        "24.2 37.7 59.7 97.1 157 267 461 695 895 1006 992 854 619 384 224 116 53.0 23.5 9.98 "
        "3.77 1.55 0.64 0.25 0.097",
    ),
    "Wc": (
        BANDS_HZ,
        "62.4 97.2 158 243 364 527 708 843 929 972 991 1000 1007 1012 1017 1022 1024 1013 974 "
        "891 776 647 512 409 325 256 199 156 118 84.4",
    ),
    "We": (
        BANDS_HZ,
        "62.5 97.5 159 245 368 536 723 862 939 941 880 772 632 512 409 323 253 202 160 125 100 "
        "80.1 62.5 50.0 39.9 31.6 24.7 19.4 14.8 10.5",
    ),
    "Wj": (
        BANDS_HZ,
        "31.0 48.3 78.5 120 181 262 351 417 458 478 484 485 483 482 489 524 628 793 946 1017 "
        "1030 1026 1018 1012 1007 1001 991 972 931 843",
    ),
}

TABLE_EXTRA_REL = 0.002  # see module docstring


def table(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frequency Hz, factor, tolerance) of one ISO table, factor and tolerance as fractions."""
    freqs, values = ISO_TABLES[name]
    vals = values.split()
    assert len(vals) == len(freqs)
    f = np.array([float(x) for x in freqs])
    v = np.array([float(x) for x in vals]) / 1000.0
    half_unit = np.array([0.5 * 10.0 ** Decimal(x).as_tuple().exponent for x in vals]) / 1000.0
    return f, v, half_unit + TABLE_EXTRA_REL * v


@pytest.mark.parametrize("name", sorted(ISO_TABLES))
def test_gain_equals_iso_2631_1_tables_at_band_centres(name: str) -> None:
    f, expected, tol = table(name)
    got = weighting_gain(name, f)
    bad = [(fi, e, g) for fi, e, g, t in zip(f, expected, got, tol) if abs(g - e) > t]
    assert not bad, f"{name}: (Hz, table, computed) beyond rounding: {bad}"


@pytest.mark.parametrize(
    ("name", "param"),
    [
        (n, p)
        for n in sorted(ISO_TABLES)
        for p in ("f1", "f3", "f4", "q4", "f5", "q5", "f6", "q6", "k")
        if math.isfinite(getattr(WEIGHTING_PARAMETERS[n], p.replace("q", "f")))
    ],
)
def test_table_comparison_detects_wrong_parameters(
    name: str, param: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A 2 % error in any active parameter must fail the table check (the oracle is sharp)."""
    p = WEIGHTING_PARAMETERS[name]
    monkeypatch.setitem(
        WEIGHTING_PARAMETERS, name, dataclasses.replace(p, **{param: getattr(p, param) * 1.02})
    )
    f, expected, tol = table(name)
    assert np.any(np.abs(weighting_gain(name, f) - expected) > tol)


@pytest.mark.parametrize(
    ("name", "value"),
    [("Wb", "0.8126"), ("Wc", "0.5145"), ("Wd", "0.1261"), ("We", "0.06287"), ("Wj", "1.019")],
)
def test_gain_at_iso_8041_reference_frequency(name: str, value: str) -> None:
    half_unit = 0.5 * 10.0 ** Decimal(value).as_tuple().exponent
    assert weighting_gain(name, 100.0 / (2 * math.pi)) == pytest.approx(
        float(value), abs=half_unit
    )


def _bs6841_wb(freq_hz: np.ndarray) -> np.ndarray:
    """Wb as written in BS 6841:1987 (K = 0.4, step normalised to 1 at DC), evaluated directly."""
    s = 2j * np.pi * freq_hz
    w1, w2, w3, w4, w5, w6 = (2 * np.pi * f for f in (0.4, 100.0, 16.0, 16.0, 2.5, 4.0))
    q1 = q2 = 1 / np.sqrt(2)
    hp = 1 / (1 + w1 / (q1 * s) + (w1 / s) ** 2)
    lp = 1 / (1 + s / (q2 * w2) + (s / w2) ** 2)
    av = (1 + s / w3) / (1 + s / (0.55 * w4) + (s / w4) ** 2)
    step = (1 + s / (0.9 * w5) + (s / w5) ** 2) / (1 + s / (0.95 * w6) + (s / w6) ** 2)
    return 0.4 * hp * lp * av * step


def test_wb_equals_bs_6841_formulation() -> None:
    f = np.geomspace(0.1, 400.0, 500)
    np.testing.assert_allclose(weighting_response("Wb", f), _bs6841_wb(f), rtol=1e-12)


def _iso_polynomials(name: str) -> tuple[np.ndarray, np.ndarray]:
    """The whole weighting as one rational function in s, built with numpy polynomials."""
    p = WEIGHTING_PARAMETERS[name]
    w = {k: 2 * np.pi * getattr(p, k) for k in ("f1", "f2", "f3", "f4", "f5", "f6")}
    num, den = np.array([p.k]), np.array([1.0])
    blocks = [
        ([1, 0, 0], [1, w["f1"] * np.sqrt(2), w["f1"] ** 2]),
        ([w["f2"] ** 2], [1, w["f2"] * np.sqrt(2), w["f2"] ** 2]),
    ]
    if np.isfinite(w["f4"]):
        n_av = [1 / w["f3"], 1] if np.isfinite(w["f3"]) else [1]
        blocks.append((n_av, [1 / w["f4"] ** 2, 1 / (p.q4 * w["f4"]), 1]))
    if np.isfinite(w["f5"]):
        r = (w["f5"] / w["f6"]) ** 2
        blocks.append(
            (
                [r / w["f5"] ** 2, r / (p.q5 * w["f5"]), r],
                [1 / w["f6"] ** 2, 1 / (p.q6 * w["f6"]), 1],
            )
        )
    for b, a in blocks:
        num, den = np.polymul(num, b), np.polymul(den, a)
    return num, den


@pytest.mark.parametrize("name", WEIGHTINGS)
def test_complex_response_matches_scipy_freqs_including_phase(name: str) -> None:
    f = np.geomspace(0.01, 500.0, 10_000)
    num, den = _iso_polynomials(name)
    _, h_ref = sps.freqs(num, den, worN=2 * np.pi * f)
    h = weighting_response(name, f)
    assert h.dtype == np.complex128 and h.shape == f.shape
    np.testing.assert_allclose(h, h_ref, rtol=1e-9)
    np.testing.assert_allclose(weighting_response(name, -f), np.conj(h), rtol=1e-12)


def test_response_keeps_array_shape() -> None:
    f = np.array([[0.5, 1.0], [2.0, 4.0]])
    assert weighting_gain("Wk", f).shape == (2, 2)
    assert weighting_response("Wk", 1.0).shape == ()
    assert weighting_gain("Wk", 0.0) == 0.0


FS_LIST = (20.0, 50.0, 100.0, 200.0, 1000.0)


@pytest.mark.parametrize("fs_hz", (*FS_LIST, 33.3, 512.0))
@pytest.mark.parametrize("name", WEIGHTINGS)
def test_digital_response_within_1_percent_up_to_quarter_fs(name: str, fs_hz: float) -> None:
    f_lo = WEIGHTING_PARAMETERS[name].band_low_hz
    f = np.unique(np.concatenate([np.geomspace(f_lo, fs_hz / 4, 3001), [fs_hz / 4]]))
    d = design_weighting(name, fs_hz)
    _, h = sps.sosfreqz(d.sos, worN=f, fs=fs_hz)
    rel = np.abs(np.abs(h) - weighting_gain(name, f)) / weighting_gain(name, f)
    assert rel.max() < 0.01, f"{name} @ {fs_hz} Hz: max error {rel.max():.4%} at {f[rel.argmax()]}"
    z, p, _ = sps.sos2zpk(d.sos)
    assert np.all(np.abs(p) < 1.0), "unstable design"
    # bounded above fs/4 too: never more than the weighting's peak gain (+1 %)
    f_hi = np.linspace(fs_hz / 4, 0.499 * fs_hz, 200)
    _, h_hi = sps.sosfreqz(d.sos, worN=f_hi, fs=fs_hz)
    peak = weighting_gain(name, np.geomspace(0.01, 1e3, 4000)).max()
    assert np.abs(h_hi).max() < 1.01 * peak


def _steady_amplitudes(name: str, fs_hz: float, freqs: np.ndarray) -> np.ndarray:
    """Amplitude of the causally weighted unit sinusoids, measured after the transients."""
    settle_s = 120.0 if name == "Wf" else 20.0
    cycles = 20
    n_meas = np.round(cycles / freqs * fs_hz).astype(int)
    n_total = int(settle_s * fs_hz) + n_meas.max()
    t = np.arange(n_total) / fs_hz
    x = np.sin(2 * np.pi * freqs[:, None] * t[None, :])
    y = weight(x, fs_hz, name)
    amps = [np.sqrt(2 * np.mean(row[-n:] ** 2)) for row, n in zip(y, n_meas)]
    return np.array(amps)


@pytest.mark.parametrize("fs_hz", FS_LIST)
@pytest.mark.parametrize("name", sorted(ISO_TABLES))
def test_steady_sinusoid_amplitude_equals_table_factor(name: str, fs_hz: float) -> None:
    """A*|W| for steady sinusoids at every tabulated band centre in [f_low, fs/4]."""
    f, expected, tol = table(name)
    keep = (f >= WEIGHTING_PARAMETERS[name].band_low_hz) & (f <= fs_hz / 4)
    f, expected, tol = f[keep], expected[keep], tol[keep]
    got = _steady_amplitudes(name, fs_hz, f)
    assert np.all(np.abs(got - expected) <= tol + 0.01 * expected), list(
        zip(f, expected, got.round(5))
    )


@pytest.mark.parametrize(
    ("name", "freq_band"), [("Wk", "5"), ("Wk", "0.5"), ("Wd", "1.25"), ("Wf", "0.16")]
)
def test_weighted_rms_of_sinusoid_is_amplitude_over_root2_times_table(
    name: str, freq_band: str
) -> None:
    f_tab, v_tab, tol_tab = table(name)
    i = list(ISO_TABLES[name][0]).index(freq_band)
    fs, amp, f = 100.0, 2.5, f_tab[i]
    dur_s = 2000.0 / f if name != "Wf" else 600.0 / f  # start transient < 0.1 % of the energy
    t = np.arange(int(dur_s * fs)) / fs
    rms = weighted_rms(amp * np.sin(2 * np.pi * f * t), fs, name)
    assert rms == pytest.approx(amp / np.sqrt(2) * v_tab[i], abs=amp * (tol_tab[i] + 0.01 * v_tab[i]))


@pytest.mark.parametrize("name", ("Wk", "Wf"))
def test_causal_filter_does_not_look_ahead(name: str) -> None:
    fs = 100.0
    x = np.zeros(5000)
    x[3000] = 1.0
    y = weight(x, fs, name)
    assert np.all(y[:3000] == 0.0) and np.any(y[3000:] != 0.0)
    rng = np.random.default_rng(1)
    a = rng.standard_normal(4000)
    b = a.copy()
    b[2500:] = rng.standard_normal(1500)
    np.testing.assert_array_equal(weight(a, fs, name)[:2500], weight(b, fs, name)[:2500])


@pytest.mark.parametrize("name", WEIGHTINGS)
def test_causal_and_exact_fft_weighting_agree_on_broadband_signal(name: str) -> None:
    """Second method: the exact analog response applied by FFT gives the same r.m.s."""
    fs = 100.0
    rng = np.random.default_rng(7)
    n = int(1200 * fs)
    x = sps.sosfilt(sps.butter(2, 20.0, fs=fs, output="sos"), rng.standard_normal(n))
    skip = int(200 * fs)  # past the start transient of the slowest (Wf) poles
    y_causal = weight(x, fs, name)[skip:]
    y_exact = weight(x, fs, name, causal=False)[skip:]
    rms_c, rms_e = np.sqrt(np.mean(y_causal**2)), np.sqrt(np.mean(y_exact**2))
    assert rms_c == pytest.approx(rms_e, rel=0.01)


def test_weight_filters_along_last_axis() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal((2, 3, 500))
    y = weight(x, 50.0, "Wd")
    assert y.shape == x.shape
    np.testing.assert_allclose(y[1, 2], weight(x[1, 2], 50.0, "Wd"), rtol=1e-12, atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(
    a=st.floats(-1e3, 1e3, allow_nan=False),
    b=st.floats(-1e3, 1e3, allow_nan=False),
    seed=st.integers(0, 2**32 - 1),
    name=st.sampled_from(WEIGHTINGS),
)
def test_weighting_is_linear(a: float, b: float, seed: int, name: str) -> None:
    rng = np.random.default_rng(seed)
    x, y = rng.standard_normal((2, 400))
    lhs = weight(a * x + b * y, 50.0, name)
    rhs = a * weight(x, 50.0, name) + b * weight(y, 50.0, name)
    scale = (abs(a) + abs(b) + 1e-300) * np.max(np.abs(weight(x, 50.0, name)) + 1.0)
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"signal": [0.0, math.nan, 1.0]}, "NaN/inf"),
        ({"signal": [0.0, math.inf]}, "NaN/inf"),
        ({"signal": []}, "empty"),
        ({"signal": 1.0}, "scalar"),
        ({"signal": ["a", "b"]}, "real numbers"),
        ({"fs_hz": 0.0}, "fs_hz"),
        ({"fs_hz": -100.0}, "fs_hz"),
        ({"fs_hz": math.nan}, "fs_hz"),
        ({"fs_hz": 10.0}, "too low"),
        ({"name": "Wz"}, "unknown weighting 'Wz'"),
        ({"name": "wk"}, "unknown weighting"),
    ],
)
def test_bad_input_raises_value_error_naming_the_problem(kwargs: dict, match: str) -> None:
    args = {"signal": np.ones(100), "fs_hz": 100.0, "name": "Wk", **kwargs}
    with pytest.raises(ValueError, match=match):
        weight(args["signal"], args["fs_hz"], args["name"])
    with pytest.raises(ValueError, match=match):
        weighted_rms(args["signal"], args["fs_hz"], args["name"])


def test_bad_frequency_or_name_in_response_raises() -> None:
    with pytest.raises(ValueError, match="unknown weighting"):
        weighting_response("W", [1.0])
    with pytest.raises(ValueError, match="finite"):
        weighting_gain("Wk", [1.0, math.nan])
    with pytest.raises(ValueError, match="too low"):
        design_weighting("Wf", 5.0)


def test_block_by_block_streaming_equals_whole_record() -> None:
    rng = np.random.default_rng(21)
    x = rng.standard_normal((3, 2000))
    whole = weight(x, 50.0, "Wk")
    state = None
    parts = []
    for start in range(0, 2000, 137):
        y, state = weight_block(x[:, start : start + 137], 50.0, "Wk", state)
        parts.append(y)
    np.testing.assert_allclose(np.concatenate(parts, axis=-1), whole, rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="state has shape"):
        weight_block(x[0, :10], 50.0, "Wk", state)
