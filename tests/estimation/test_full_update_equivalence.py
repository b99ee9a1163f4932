"""The full update's fast paths and kept values (issue 11, per-worker throughput) give what
the plain computation gives, bit for bit: the median is numpy's, the batched window checks are
the per-window ones, the scalar Hann kernel is the array one, and every kept value follows what
it depends on (the diagnosed sensor faults, a reconfigured speed range, the table's speeds)."""

from __future__ import annotations

import warnings
from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from vivride_ros.estimation import SensorConfig, VivTracker
from vivride_ros.estimation.modeshape import ShapeCandidate, SensorFault, modal_fit
from vivride_ros.estimation.spectrum import median, median_rows
from vivride_ros.pipeline import ComfortArrays, Pipeline, PipelineConfig


def _bits(x: object) -> bytes:
    return np.asarray(x, dtype=np.float64).tobytes()


def test_median_is_numpys_bit_for_bit() -> None:
    """Odd and even counts, signed zeros (numpy's mean sums from +0.0), NaN and infinities."""
    rng = np.random.default_rng(11)
    for k in range(3000):
        n = int(rng.integers(1, 60))
        x = rng.normal(size=n)
        if k % 5 == 1:
            x = np.round(x) * 0.0 * np.sign(rng.normal(size=n))  # +0.0 and -0.0
        elif k % 5 == 2:
            x[rng.integers(n)] = np.nan
        elif k % 5 == 3:
            x[rng.integers(n)] = np.inf * np.sign(rng.normal())
        elif k % 5 == 4:
            x = np.round(x)  # ties
        rows = np.stack([x, x[::-1], rng.permutation(x)])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            want, want_rows = float(np.median(x)), np.median(rows, axis=1)
        assert _bits(median(x)) == _bits(want), x
        assert _bits(median_rows(rows)) == _bits(want_rows), rows
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        empty, got = float(np.median(np.zeros(0))), median(np.zeros(0))
    assert _bits(got) == _bits(empty)


def test_modal_fit_inputs_follow_the_diagnosed_faults() -> None:
    """The shape candidates and trusted sensors of a modal fit are kept per set of sensors; a
    sensor diagnosed to over-read must leave the fit at once, and come back when the
    diagnosis goes."""
    xs = np.linspace(100.0, 1550.0, 6)
    sensors = [SensorConfig(f"s{i}", float(x)) for i, x in enumerate(xs)]

    def shape(x: object) -> np.ndarray:
        return np.sin(8 * np.pi * np.asarray(x) / 1650.0)

    tracker = VivTracker(sensors, modes=[(0.328, shape)])
    windows = [SimpleNamespace(sid=s.id, mode_shape=None) for s in sensors]
    psi = shape(xs)
    c = (0.1 * psi).astype(complex)
    c[2] *= 3.0  # s2 reads 3x what the deck does
    sig = np.full(6, 1e-4)
    before = tracker._modal_fit(0.328, 0, windows, c, sig, record_evidence=False)
    tracker._set_faults({"s2": SensorFault("s2", "scale", 3.0, 10)})
    after = tracker._modal_fit(0.328, 0, windows, c, sig, record_evidence=False)
    bad = np.arange(6) == 2
    want = modal_fit(c, sig, [ShapeCandidate(0, psi)], 0, shape_untrusted=bad,
                     floor_untrusted=bad, mac_warn=tracker.params.shape_mac_warn,
                     with_gains=False)
    assert repr(after) == repr(want)
    # the fault known, the fit needs no explanation of its own (a kept "no fault" gives one)
    assert (before.explained_sensor, after.explained_sensor) == (2, -1)
    tracker._set_faults({})
    again = tracker._modal_fit(0.328, 0, windows, c, sig, record_evidence=False)
    assert repr(again) == repr(before)


def _by_speed(vehicle: str, speeds: np.ndarray, f: float, amp: float) -> ComfortArrays:
    z = np.zeros_like(speeds)
    return ComfortArrays(speeds / 1000.0, z, z, 1650 / (speeds / 3.6),
                         tuple("not uncomfortable" for _ in speeds))


def test_comfort_rows_follow_a_reconfigured_speed_range() -> None:
    """The comfort rows (and the decisions' comfort values) are kept by (f, A) while the policy's
    speeds stand; a reconfigured speed range gives the rows of that range at once."""
    sensors = [SensorConfig("a", 330.0), SensorConfig("b", 1155.0)]
    p = Pipeline(sensors, _by_speed, PipelineConfig())
    rng = np.random.default_rng(0)

    def feed(t_start: float, t_end: float) -> None:
        for t0 in np.arange(t_start, t_end, 1.0):
            for s in sensors:
                p.add_block(s.id, float(t0), 50.0, 1e-3 * rng.standard_normal(50), ["z"])

    feed(0.0, 120.0)
    first = p.step(120.0)
    assert [r.speed_kmh for r in first.comfort_rows if r.vehicle == "sedan"][0] == 40.0
    cfg = replace(p.config.advisory, speed_min_kmh=50.0)
    p.reconfigure(cfg, p.tracker.params)
    feed(120.0, 125.0)
    out = p.step(125.0)
    assert out.decision is not None and out.decision.level.name == "NORMAL"
    for vehicle in cfg.vehicles:
        rows = [r for r in out.comfort_rows if r.vehicle == vehicle]
        assert [r.speed_kmh for r in rows] == cfg.speeds_kmh().tolist()
        assert [r.ovtv for r in rows] == (cfg.speeds_kmh() / 1000.0).tolist()


def test_batched_window_checks_equal_the_per_window_ones() -> None:
    """The spike clipping and the dead/saturated checks of all full windows at once give, per
    window, what the one-window functions give: random windows with spikes, constant, clipped
    at their extremes, with signed zeros or NaN, of one length or mixed lengths."""
    from vivride_ros.estimation.detector import clip_spikes, clip_spikes_many
    from vivride_ros.estimation.tracker import _flat_or_saturated, _flat_or_saturated_many

    rng = np.random.default_rng(12)
    for k in range(400):
        xs = []
        for j in range(int(rng.integers(1, 6))):
            n = 200 if k % 3 else int(rng.integers(0, 250))
            x = rng.normal(size=n) * 10 ** rng.uniform(-3, 1)
            kind = (k + j) % 7
            if kind == 1 and n:
                x[rng.integers(n)] += 1e3  # a spike
            elif kind == 2:
                x = np.full(n, rng.choice([0.0, -0.0, 1.5]))  # dead
            elif kind == 3 and n:
                x[: int(rng.integers(0, 5))] = x.max()  # saturated: around 1 % at the edge
            elif kind == 6 and n:
                x = np.full(n, 0.25)
                x[rng.integers(n)] = 3.0  # a spike on a constant (no robust scale)
            elif kind == 4 and n:
                x[rng.integers(n)] = np.nan
            elif kind == 5:
                x = np.round(x) * 0.0  # signed zeros
            xs.append(x)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for (got, n_got), x in zip(clip_spikes_many(xs), xs):
                want, n_want = clip_spikes(x)
                assert n_got == n_want and _bits(got) == _bits(want)
            assert _flat_or_saturated_many(xs) == [_flat_or_saturated(x) for x in xs]


def test_comfort_labels_at_once_are_the_one_value_labels() -> None:
    """Every table lookup labels its speeds at once: the same labels as one value at a time,
    at and around every band edge of ISO 2631-1 (overlapping bands: the worse reaction), and
    the same error for a value that is no acceleration."""
    import pytest

    from vivride_ros.comfort.metrics import COMFORT_BANDS, comfort_label, comfort_label_many

    edges = sorted({e for _, lo, hi in COMFORT_BANDS for e in (lo, hi) if np.isfinite(e)})
    v = np.array([x for e in edges for x in (np.nextafter(e, -1.0), e, np.nextafter(e, 9.0))
                  if x >= 0] + [-0.0, 1e9])
    assert comfort_label_many(v) == tuple(comfort_label(float(x)) for x in v)
    assert comfort_label_many(v)[v.tolist().index(0.5)] == "fairly uncomfortable"
    for bad in (np.nan, -1e-3, np.inf):
        with pytest.raises(ValueError):
            comfort_label(bad)
        with pytest.raises(ValueError):
            comfort_label_many(np.array([0.1, bad]))


def test_table_queries_keep_the_speed_part_of_their_own_speeds_class_and_vehicles() -> None:
    """The comfort table keeps the speed interpolation and the road's part per (vehicles,
    speeds, road class): queries alternating between those give what one-crossing queries give
    (an independent pure-Python interpolation), and bit for bit what a table without kept
    parts gives."""
    from vivride_ros.comfort.table import load_table

    table, fresh = load_table(None), load_table(None)
    cases = [(["sedan", "bus"], np.array([40.0, 52.5, 80.0]), "B", 0.35, 0.12),
             (["sedan", "bus"], np.array([40.0, 52.5, 80.0]), "D", 0.35, 0.12),
             (["bus", "sedan"], np.array([40.0, 52.5, 80.0]), "D", 0.2, 0.05),
             (["sedan", "bus"], np.array([45.0, 60.0]), "D", 0.2, 0.0),
             (["truck"], np.array([40.0, 52.5, 80.0]), None, 0.5, 0.3)]
    for names, speeds, road, f, amp in cases * 2:
        out = table.query_many(names, speeds, road, f, amp)
        fresh._speed_parts.clear()
        want = fresh.query_many(names, speeds, road, f, amp)
        assert all(_bits(out[k]) == _bits(want[k]) for k in want)
        for i, name in enumerate(names):
            for j, s in enumerate(speeds.tolist()):
                r = table.query(name, s, road, f, amp)
                assert abs(out["ovtv"][i, j] - r.ovtv) <= 1e-12 * r.ovtv
                assert abs(out["msi_percent"][i, j] - r.msi_percent) <= 1e-12 * r.msi_percent
                assert out["exposure_s"][i, j] == r.exposure_s


def test_the_scalar_hann_kernel_is_the_array_one_bit_for_bit() -> None:
    """The peak interpolation's kernel of one value (np.sinc's steps without the array calls),
    across the interpolation range, its ends (0.5 by definition) and NaN."""
    from vivride_ros.estimation.spectrum import _hann_kernel_at, hann_kernel

    rng = np.random.default_rng(13)
    edge = [0.0, -0.0, 1.0, -1.0, 1 - 1e-10, -1 + 1e-10, 1 - 1e-8, 0.5, 1e-300, 5e-324, np.nan]
    for d in rng.uniform(-1.0, 1.0, 20000).tolist() + edge:
        assert _bits(_hann_kernel_at(d)) == _bits(hann_kernel(d)), d
