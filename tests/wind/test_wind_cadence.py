"""The wind branch's cadence (issue 25, replay cost: ``wind_update_period_s``).

The oracle is the every-update path (``update_period_s=0``, the path before the cadence, itself
tested against closed forms and the rules written out in the other tests of this folder): fed
the same messages at the same times, a monitor with a cadence must give, at each update it
computes, exactly the report of the every-update monitor at that update (statistics, levels,
texts, values, the watches of the present wind: same data, same window end; floats to 1e-5 relative, see
_close), and between them its last report
unchanged, stating its own time; a watch starts at the first computed report in its window (at
most one period after the every-update one) and ends no later, and the prior is that of the
watches. A silence of an anemometer (no sample for more than
``stale_timeout_s``) that falls between two reports is still reported (written out: its start
and end stamps are those of the stream), and one longer than the cadence is STALE at a report
inside it.
"""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest

from vivride_ros.wind.config import VECTOR3_STAMPED, AnemometerConfig
from vivride_ros.wind.lockin import LockinMap, LockinWindow
from vivride_ros.wind.monitor import WindMonitor, WindParams

T0 = 1_767_225_600.0  # (a multiple of 10 s)
IDS = ("a", "b")
UPDATE_S = 5.0  # the node's default update_period_s
SPAN_S = 240.0


def _cdr(frame: bytes, t_s: float, v: tuple[float, float, float]) -> bytes:
    """A little-endian Vector3Stamped from its layout (header, padding to 8, vector)."""
    ns = int(round(t_s * 1e9))
    body = struct.pack("<iII", ns // 10**9, ns % 10**9, len(frame) + 1) + frame + b"\0"
    body += b"\0" * (-len(body) % 8)
    return b"\x00\x01\x00\x00" + body + struct.pack("<3d", *v)


def _stream(silences: dict[str, tuple[float, float]]) -> list[tuple[str, bytes, float]]:
    """Two anemometers at 4 Hz over SPAN_S, the mean speed ramping 5 -> 11 m/s (through the
    lock-in band 7-9 m/s), turbulent; no sample of an anemometer stamped inside its silence
    (from, to), s after T0."""
    rng = np.random.default_rng(7)
    out = []
    for i in range(int(SPAN_S * 4)):
        for who in IDS:
            t = T0 + 0.25 * i + 0.01
            lo, hi = silences.get(who, (math.inf, math.inf))
            if T0 + lo < t < T0 + hi:
                continue
            u = 5.0 + 6.0 * (t - T0) / SPAN_S
            v = (u + rng.normal(0, 0.4), rng.normal(0, 0.3), rng.normal(0, 0.2))
            out.append((who, _cdr(b"anemo_" + who.encode(), t, v), t + 0.02))
    return out


def _run(msgs, period_s: float, stale_s: float = 10.0) -> list:
    """The monitor's report at each full update (every UPDATE_S), the messages received before
    it handed to it one by one (as live)."""
    cfgs = [AnemometerConfig(a, f"/{a}", 100.0 * k, 10.0, type=VECTOR3_STAMPED)
            for k, a in enumerate(IDS)]
    lockin = LockinMap((LockinWindow("V1", 0, 7.0, 9.0, 0.0, 0.0),), 8.0)
    mon = WindMonitor(cfgs, WindParams(window_s=30.0, stale_timeout_s=stale_s, hold_s=20.0,
                                       update_period_s=period_s),
                      lockin, [("V1", 0.4)], deck_axis_azimuth_deg=8.0, resolve=lambda x: x)
    reports, k = [], 0
    for t in np.arange(T0 + UPDATE_S, T0 + SPAN_S + UPDATE_S, UPDATE_S).tolist():
        while k < len(msgs) and msgs[k][2] <= t:
            mon.input.add_serialized(msgs[k][1], f"/{msgs[k][0]}", VECTOR3_STAMPED, msgs[k][2])
            k += 1
        reports.append((t, mon.update(t)))
    return reports


def _close(x, y) -> bool:
    """Equal, floats within 1e-5 relative, NaN equal to NaN: messages judged in other batches
    give the same samples, but the rings' prefix sums are summed in other runs (1e-15) and the
    coverage's sample spacing is the median of another append's newest stamps (their ns
    rounding: 1e-6 relative)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return type(x) is type(y) and all(_close(getattr(x, f.name), getattr(y, f.name))
                                          for f in dataclasses.fields(x))
    if isinstance(x, (tuple, list)):
        return type(x) is type(y) and len(x) == len(y) and all(map(_close, x, y))
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(_close(x[k], y[k]) for k in x)
    if isinstance(x, float) and isinstance(y, float):
        return (math.isnan(x) and math.isnan(y)) or math.isclose(x, y, rel_tol=1e-5,
                                                                 abs_tol=1e-12)
    return x == y


def _key(r) -> tuple:
    return (r.time_s, r.deck, r.deck_10min, r.persistence_scale,
            [(a.id, a.level, a.window, a.ten_minute, a.message, a.values)
             for a in r.anemometers])


@pytest.fixture(scope="module")
def steady():
    msgs = _stream({})
    return _run(msgs, 0.0), _run(msgs, 10.0), _run(msgs, 30.0)


@pytest.mark.parametrize("which,period_s", [(1, 10.0), (2, 30.0)])
def test_reports_at_the_cadence_equal_the_every_update_ones(steady, which, period_s) -> None:
    every, cadenced = steady[0], steady[which]
    computed = 0
    for (t, ref), (t2, got) in zip(every, cadenced):
        assert t == t2
        if got.time_s == t:  # computed at this update: the every-update report, exactly
            computed += 1
            assert _close(_key(got), _key(ref))
            # the watches of the wind now are the same; a watch's start is the first computed
            # report in its window (within one period of the every-update one's), and a held
            # watch ends no later (its last wind in the window is a computed report's)
            live = [(w.window, w.wind) for w in got.watches if not w.held]
            assert _close(live, [(w.window, w.wind) for w in ref.watches if not w.held])
            for w in got.watches:
                r = ref.watch_for(w.window.mode_index)
                assert r is not None and r.since_s <= w.since_s < r.since_s + period_s
            # the prior is the watches' (the wind's lies in no window of the every-update
            # one's that has ended in this one)
            assert (got.prior.by_mode.keys() if got.prior else set()) == \
                {w.window.mode_index for w in got.watches}
        else:  # carried: the last computed report as it was, its time the statistics' end
            assert t - period_s < got.time_s < t
            assert math.floor(got.time_s / period_s + 1e-9) == math.floor(t / period_s + 1e-9)
    # on the data-time grid: every multiple of the period, and the first update
    assert computed == 1 + int(SPAN_S // period_s)
    assert any(r.watches for _, r in cadenced) and any(not r.watches for _, r in cadenced)


def test_silences_are_reported_whatever_the_cadence() -> None:
    # b silent 12 s from 100.6 s (shorter than a 30 s period; no update lands in (110.6,
    # 112.6), where its newest sample is more than 10 s old); a silent 45 s from 150.6 s
    msgs = _stream({"b": (100.6, 112.6), "a": (150.6, 195.6)})
    for period_s in (0.0, 10.0, 30.0):
        reps = _run(msgs, period_s)
        b = [(t, next(x for x in r.anemometers if x.id == "b"))
             for t, r in reps if r.time_s == t]
        said = [x for t, x in b if "silence_s" in x.values]
        assert len(said) == 1, period_s  # reported once, at the first report after it
        assert said[0].level == "WARN"
        # (b's last sample before it is stamped 100.51 s, its first after it 112.76 s)
        assert "no wind sample for 12 s (1767225700.5 to 1767225712.8 s)" in said[0].message
        assert abs(float(said[0].values["silence_s"]) - 12.25) < 0.06
        assert not any(x.level == "STALE" for _, x in b)
        a = [(t, next(x for x in r.anemometers if x.id == "a")) for t, r in reps if r.time_s == t]
        stale = [t - T0 for t, x in a if x.level == "STALE"]
        assert stale and all(160.6 < s < 195.6 for s in stale), (period_s, stale)
        # (seen STALE inside it: not reported again after it)
        assert not any("silence_s" in x.values for _, x in a)
