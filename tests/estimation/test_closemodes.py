"""Close modes (issue 21): two bridge modes inside one spectral peak of a short window.

Oracles: injected tones of known frequency and amplitude (the split must find them, or find
nothing where there is one tone); the leak bound of the endpoint fit for the 1-sigma of a mode
the support cannot tell apart.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.estimation import SensorConfig, VivTracker
from vivride_ros.estimation.closemodes import split_peak
from vivride_ros.estimation.nowcast import (
    Component,
    ComponentNow,
    Nowcaster,
    leak_bound,
)
from vivride_ros.estimation.simulate import sine_modes
from vivride_ros.estimation.tracker import TrackState

L_M = 1650.0
FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
HALF_WAVES = [2, 1, 3, 4, 5, 6, 7, 8, 9, 11, 12]
XS = np.array([0.2, 0.5, 0.7, 0.825]) * L_M  # the shipped sensors
FSD = 25.0


def _shape(k: int) -> np.ndarray:
    return np.sin(HALF_WAVES[k] * np.pi * XS / L_M)


def _windows(t_s: float, tones, noise_ms2: float = 0.01, seed: int = 1) -> np.ndarray:  # noqa: ANN001
    """Vertical acceleration at the four sensors over ``t_s``: ``tones`` of (mode index,
    antinode displacement envelope (function of time, m), phase) plus white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(t_s * FSD)) / FSD
    x = rng.normal(0.0, noise_ms2, (len(XS), t.size))
    for k, env, phase in tones:
        w = 2 * math.pi * FREQS[k]
        x += -(w * w) * np.outer(_shape(k), env(t) * np.cos(w * t + phase))
    return x


def _const(a: float):  # noqa: ANN202
    return lambda t: np.full(t.size, a)


def _rms_hint(k: int, a: float) -> float:
    """The split's amplitude hint for a tone of antinode amplitude ``a``: rms over sensors."""
    return a * float(np.sqrt(np.mean(_shape(k) ** 2)))


@pytest.mark.parametrize("pair, amps", [((7, 8), (0.090, 0.085)), ((6, 7), (0.109, 0.091))])
def test_two_modes_005_hz_apart_in_16_s_are_split_at_their_frequencies(pair, amps) -> None:  # noqa: ANN001
    """16.5 s of two steady tones 0.05 Hz apart (0.85 cycles: one Hann peak in between)."""
    (ka, kb), (aa, ab) = pair, amps
    x = _windows(16.5, [(ka, _const(aa), 0.3), (kb, _const(ab), 2.0)])
    peak_hz = 0.5 * (FREQS[ka] + FREQS[kb])
    sp = split_peak(x, FSD, peak_hz, FREQS, 0.05)
    assert sp is not None
    assert sp.mode_index == (ka, kb) and sp.steady
    for f, f_std, a, k, amp in zip(sp.frequency_hz, sp.frequency_std_hz, sp.amplitude_m,
                                    (ka, kb), (aa, ab)):
        assert f == pytest.approx(FREQS[k], rel=0.01)
        assert abs(f - FREQS[k]) < 3 * f_std + 1e-4
        assert a == pytest.approx(_rms_hint(k, amp), rel=0.1)


def test_a_ramping_pair_is_split_with_trends() -> None:
    """Both modes growing from rest (0 -> 0.09 m over 60 s), seen over the first 30 s."""
    ramp = lambda a: (lambda t: a * t / 60.0)  # noqa: E731
    x = _windows(30.0, [(7, ramp(0.09), 0.3), (8, ramp(0.085), 2.0)])
    sp = split_peak(x, FSD, 0.35, FREQS, 0.05)
    assert sp is not None and not sp.steady
    assert sp.frequency_hz == pytest.approx((0.328, 0.381), rel=0.01)


@pytest.mark.parametrize("env", [
    _const(0.2),                                            # a steady lock-in
    lambda t: 0.25 * np.minimum(t / 30.0, 1.0),             # a 30 s ramp from rest ...
    lambda t: 0.25 * np.minimum(t / 15.0, 1.0),             # ... bending inside the window
], ids=["steady", "ramp", "bent-ramp"])
def test_one_tone_is_never_split(env) -> None:  # noqa: ANN001
    """A single tone, steady or growing fast (its long-window side peaks are one motion), is
    one component: the split needs a pair that explains the window 3x better than one growing
    tone."""
    for k, t_s in ((7, 16.5), (7, 30.0), (8, 16.5)):
        x = _windows(t_s, [(k, env, 0.7)], seed=k)
        assert split_peak(x, FSD, FREQS[k], FREQS, 0.05) is None


def _nowcaster_with(comps: list[Component]) -> Nowcaster:
    sensors = [SensorConfig(f"s{i}", float(x), ("z",), 50.0) for i, x in enumerate(XS)]
    nc = Nowcaster(VivTracker(sensors, sine_modes(FREQS, L_M)))
    nc.components = comps
    return nc


def _plan_of(comps: list[Component], t_max_s: float = 15.0):  # noqa: ANN202
    nc = _nowcaster_with(comps)
    return nc._support_and_neighbours(0, t_max_s, nc._component_arrays())


def _pair(key: int, f: float, mode: int, a: float, steady_rate: float = math.nan) -> Component:
    return Component(key, f, 0.001, mode, key > 0, TrackState.LOCKED, a, a, close_pair=True,
                     steady_rate_m_s=steady_rate)


def test_a_close_pair_the_support_cannot_tell_apart_is_named_and_its_leak_is_in_the_sigma() -> None:
    """A close pair 0.019 Hz apart (V4, V5) with only 15 s of data (0.29 cycles): too close for a
    joint fit. The other mode's motion can be in the amplitude up to its leak bound, which the
    plan carries into the 1-sigma. A steady pair 0.8 cycles apart is fitted jointly (a trend
    pair only from 1 cycle); a neighbour of the same bridge mode (a side peak), or two modes
    not split from one peak (buffeting peaks of tracked modes), are absorbed silently as before."""
    t, fitted, absorbed, unresolved = _plan_of([_pair(1, 0.178, 3, 0.08), _pair(2, 0.197, 4, 0.06)])
    assert (t, fitted, absorbed) == (15.0, [], [1])
    (j, leak), = unresolved
    cycles = (0.197 - 0.178) * 15.0
    assert j == 1 and leak == pytest.approx(leak_bound(cycles) * 0.06 * (0.197 / 0.178) ** 2)
    assert _plan_of([_pair(1, 0.178, 3, 0.08), _pair(2, 0.185, 3, 0.06)])[3] == []
    tracked = [Component(1, 0.178, 0.001, 3, True, TrackState.LOCKED, 0.08),
               Component(2, 0.197, 0.001, 4, True, TrackState.LOCKED, 0.06)]
    assert _plan_of(tracked)[1:] == ([], [1], [])
    steady = [_pair(-1, 0.328, 7, 0.09, 1e-4), _pair(-2, 0.381, 8, 0.085, 1e-4)]
    assert _plan_of(steady)[1:] == ([1], [], [])
    growing = [_pair(-1, 0.328, 7, 0.09), _pair(-2, 0.381, 8, 0.085)]
    assert _plan_of(growing)[1:] == ([], [1], [(1, pytest.approx(
        1.4 * 0.085 * (0.381 / 0.328) ** 2))])
    t, fitted, _, _ = _plan_of(growing, t_max_s=20.0)  # lengthened to 1 cycle: jointly fitted
    assert t == 20.0 and fitted == [1]


def test_the_reason_names_the_mode_it_could_not_resolve() -> None:
    from vivride_ros.advisory import AdvisoryConfig, decide
    from vivride_ros.safety import ComponentStatus, close_modes_note

    now = ComponentNow(1, 0.178, 0.001, 3, True, TrackState.LOCKED, 100.0, 0.08, 0.09, 0.0,
                       0.001, 15.0, unresolved_hz=(0.197,))
    assert close_modes_note(now) == "0.197 Hz not resolved over 15 s"
    st = ComponentStatus(now, True, 0.04 / 0.178, 0.2, 0.2, 0.08 + 2 * 0.09, math.nan, math.nan,
                         math.nan)
    comfort = lambda v, s, f, a: type("C", (), {"ovtv": np.zeros(len(s)),  # noqa: E731
                                                "msi_percent": np.zeros(len(s))})()
    d = decide(st.viv_input(), comfort, AdvisoryConfig())
    assert d.level.name == "CLOSURE"
    assert "0.178 Hz" in d.reason and "0.197 Hz not resolved" in d.reason


def test_hostile_or_degenerate_windows_give_no_split_and_no_error() -> None:
    """NaN samples, too short a window, a flat window, and the lowest modes (V1/V2 0.021 Hz
    apart: decimation keeps enough samples) are answered, not raised."""
    x = _windows(16.5, [(7, _const(0.09), 0.3), (8, _const(0.085), 2.0)])
    bad = x.copy()
    bad[1, 10] = np.nan
    assert split_peak(bad, FSD, 0.35, FREQS, 0.05) is None
    assert split_peak(x[:, :10], FSD, 0.35, FREQS, 0.05) is None
    assert split_peak(np.zeros_like(x), FSD, 0.35, FREQS, 0.05) is None
    low = _windows(40.0, [(0, _const(0.3), 0.3), (1, _const(0.3), 2.0)])
    sp = split_peak(low, FSD, 0.092, FREQS, 0.05)
    assert sp is None or sp.frequency_hz == pytest.approx((0.082, 0.103), rel=0.02)
