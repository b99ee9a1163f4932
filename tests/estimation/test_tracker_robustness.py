"""Property test: whatever data arrive, add_block/add_samples/update never raise and never
let a NaN into an estimate."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vivride_ros.estimation import SensorConfig, VivTracker

finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)
values = st.lists(finite_or_not, min_size=0, max_size=40)
times = st.one_of(st.floats(min_value=-1e3, max_value=1e4), st.sampled_from([math.nan, math.inf, 1e9]))
rates = st.sampled_from([20.0, 20.0, 20.0, 10.0, 0.0, -5.0, float("nan"), float("inf"), 20.0001])
ops = st.lists(
    st.tuples(st.sampled_from(["block", "samples", "update"]), st.sampled_from(["a", "b", "zz"]),
              times, rates, values),
    min_size=1, max_size=30,
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops)
def test_garbage_in_never_raises_and_never_yields_nan_estimates(seq):
    sensors = [SensorConfig("a", 100.0, ("z",), 20.0), SensorConfig("b", 800.0, ("z",), None)]
    tr = VivTracker(sensors, window_s=70.0, update_period_s=5.0)
    # a good base so that windows exist
    t = np.arange(int(80 * 20)) / 20.0
    base = np.sin(2 * np.pi * 0.3 * t)
    tr.add_block("a", 0.0, 20.0, base)
    now = 80.0
    for kind, sid, t0, fs, vals in seq:
        v = np.array(vals, dtype=float)
        if kind == "block":
            tr.add_block(sid, t0, fs, v)
        elif kind == "samples":
            ts = (t0 if math.isfinite(t0) else 0.0) + np.arange(len(v)) / 20.0
            tr.add_samples(sid, ts, v)
        else:
            now = t0 if math.isfinite(t0) else now
            r = tr.update(now)
            for tk in r.tracks:
                assert math.isfinite(tk.frequency_hz) and math.isfinite(tk.amplitude_m)
                assert all(math.isfinite(a) for a in tk.sensor_amplitude_m)
            assert len(r.sensor_health) == 2
    tr.update(now)
