"""The anemometers judged together equal each judged on its own (issue 25, replay cost).

:func:`~vivride_ros.wind.joint.flush_joint` decodes and judges all anemometers' pending
messages in one pass, and :func:`~vivride_ros.clock.take_each` feeds their clocks at once. The
oracle is the path they replace, itself tested against the rules written out
(``test_wind_batching.py``): each anemometer flushed on its own (``WindInput._flush``), each clock
fed by its ``take_many``. Random streams (Hypothesis) of three anemometers of one type, some
messages hostile (cut, not finite, implausible, late, far off), one anemometer's clock seconds
ahead and stepping (its stamps corrected inside a batch), arriving one by one and in runs of
lists and chunk rows: every report (levels, texts, values, statistics) must be equal, bit for
bit, and so must the rings and the clocks' states.
"""

from __future__ import annotations

import math
import struct
from unittest import mock

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vivride_ros.clock import ClockOffsets, ClockParams, take_each
from vivride_ros.wind import joint
from vivride_ros.wind.config import VECTOR3_STAMPED, AnemometerConfig
from vivride_ros.wind.monitor import WindMonitor, WindParams

T0 = 1_767_225_600.0
IDS = ("a", "b", "c")


def _cdr(frame: bytes, t_s: float, v: tuple[float, float, float]) -> bytes:
    """A little-endian Vector3Stamped from its layout (header, padding to 8, vector)."""
    ns = int(round(t_s * 1e9))
    body = struct.pack("<iII", ns // 10**9, ns % 10**9, len(frame) + 1) + frame + b"\0"
    body += b"\0" * (-len(body) % 8)
    return b"\x00\x01\x00\x00" + body + struct.pack("<3d", *v)


@st.composite
def _streams(draw: st.DrawFn) -> tuple[list[tuple[str, bytes, float]], list[int], bool]:
    """Messages of anemometers a, b, c at 4 Hz over 50-100 s (b's clock 6 s ahead, then 6.5 s
    from the middle), some hostile; the cut points of their runs; whether any is hostile."""
    n = draw(st.integers(600, 1200))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    hostile = draw(st.booleans())
    msgs = []
    for i in range(n):
        who = IDS[i % 3]
        received = T0 + 0.25 * (i // 3) + float(rng.uniform(0.01, 0.1))
        t = received - float(rng.uniform(0.0, 0.03))
        if who == "b":
            t += 6.0 if i < 2 * n // 3 else 6.5
        v = (7.0 + rng.normal(0, 1.0), -2.0 + rng.normal(0, 0.8), rng.normal(0, 0.4))
        roll = rng.random() if hostile else 0.5
        if roll < 0.02:
            t += 3600.0
        elif roll < 0.04:
            v = (math.nan, v[1], v[2])
        elif roll < 0.06:
            v = (150.0, v[1], v[2])
        elif roll < 0.09:
            t -= 0.3  # late
        data = _cdr(b"anemo_" + who.encode(), t, v)
        if roll > 0.98:
            data = data[:-3]  # cut
        msgs.append((who, data, received))
    cuts = sorted(set(draw(st.lists(st.integers(1, n - 1), max_size=30))))
    return msgs, cuts, hostile


def _feed(msgs, cuts, joint_path: bool, batched: bool) -> tuple[list, WindMonitor]:
    """The reports at an update every 17 s (68 messages of each anemometer: more than the 65
    stamps of a ring's spacing) and after the last message, by the joint path
    or (``joint_path`` False) each anemometer on its own."""
    with mock.patch("vivride_ros.wind.ingest.flush_joint",
                    joint.flush_joint if joint_path else (lambda *a: False)), \
            mock.patch("vivride_ros.wind.joint.moment_rows", wraps=joint.moment_rows) as clean:
        reports, mon = _fed(msgs, cuts, batched)
    mon.clean_flushes = clean.call_count  # (the joint path's clean ends: each flush's, once)
    return reports, mon


def _fed(msgs, cuts, batched: bool) -> tuple[list, WindMonitor]:
    cfgs = [AnemometerConfig(a, f"/{a}", 100.0 * k, 40.0 * k - 30.0, type=VECTOR3_STAMPED)
            for k, a in enumerate(IDS)]
    mon = WindMonitor(cfgs, WindParams(window_s=20.0), deck_axis_azimuth_deg=8.0,
                      resolve=lambda x: x)
    updates = [*np.arange(T0 + 17.0, msgs[-1][2], 17.0).tolist(), msgs[-1][2] + 1.0]
    at = [next((i for i, m in enumerate(msgs) if m[2] > t), len(msgs)) for t in updates]
    bounds = sorted({0, *cuts, *at, len(msgs)}) if batched else range(len(msgs) + 1)
    pending, reports = list(updates), []
    for i, j in zip(bounds[:-1], bounds[1:]):
        run = msgs[i:j]
        while pending and run[0][2] > pending[0]:
            reports.append(mon.update(pending.pop(0)))
        for who in IDS:
            mine = [m for m in run if m[0] == who]
            if not mine:
                continue
            datas, r = [m[1] for m in mine], np.array([m[2] for m in mine])
            if not batched:
                mon.input.add_serialized(datas[0], f"/{who}", VECTOR3_STAMPED, float(r[0]))
            elif len({len(d) for d in datas}) == 1 and len(datas) % 2:
                rows = np.frombuffer(b"".join(datas), np.uint8).reshape(len(datas), -1)
                mon.input.add_serialized_batch(rows, f"/{who}", VECTOR3_STAMPED, r)
            else:
                mon.input.add_serialized_batch(datas, f"/{who}", VECTOR3_STAMPED, r)
    reports.extend(mon.update(t) for t in pending)
    return reports, mon


def _state(mon: WindMonitor) -> list:
    out = []
    for aid, a in mon.input.anemometers.items():
        ring = a.ring
        st_ = mon.input.clocks[aid]._inputs.get(aid)
        out.append((a.counters.values(), ring.spacing_s, ring._cols[:, ring._lo:ring._hi].tolist(),
                    ring._cum[:, ring._lo:ring._hi + 1].tolist(),
                    None if st_ is None else (st_.bin, st_.values, list(st_.closed),
                                              st_.changes, list(st_.estimates))))
    return out


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_streams(), st.booleans())
def test_joint_flush_equals_each_anemometer_on_its_own(stream, batched) -> None:
    msgs, cuts, hostile = stream
    old, old_mon = _feed(msgs, cuts, False, batched)
    new, new_mon = _feed(msgs, cuts, True, batched)
    assert len(old) == len(new)
    for r1, r2 in zip(old, new):
        for x, y in zip(r1.anemometers, r2.anemometers):
            assert (x.level, x.message, x.values) == (y.level, y.message, y.values)
            assert (x.window, x.ten_minute) == (y.window, y.ten_minute)
        assert (r1.deck, r1.deck_10min) == (r2.deck, r2.deck_10min)
    assert _state(old_mon) == _state(new_mon)
    b = new_mon.input.anemometers["b"]
    assert b.counters.samples > 0 and new_mon.input.clocks["b"].correction("b") != 0.0
    assert old_mon.clean_flushes == 0
    if not hostile:  # (b's first stamps, 6 s ahead, are refused until its clock is corrected)
        assert all(new_mon.input.anemometers[a].counters.refused == 0 for a in "ac")
        assert new_mon.clean_flushes > 0


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.lists(st.integers(0, 60), min_size=1, max_size=4),
       st.booleans())
def test_take_each_equals_take_many_per_clock(seed, counts, wild) -> None:
    """Clocks fed at once by take_each: the corrections and every clock's state after are
    those of take_many per clock, over batches that open, continue and close bins, with
    offsets beyond the stamp window (corrections that change inside a batch), wild stamps and
    an unfed (NaN) receive time."""
    rng = np.random.default_rng(seed)
    params = ClockParams()
    keys = [f"k{i}" for i in range(len(counts))]
    one = [ClockOffsets(params) for _ in keys]
    many = [ClockOffsets(params) for _ in keys]
    base = [float(rng.choice([0.0, 0.01, 6.0, -70.0])) for _ in keys]
    t = [T0 + float(rng.uniform(0, 0.9)) for _ in keys]
    for _batch in range(6):
        rs, ds, spans = [], [], []
        for k, n in enumerate(counts):
            m = int(rng.integers(0, n + 1))
            r = t[k] + np.cumsum(rng.uniform(0.0, 0.6, m))
            t[k] = float(r[-1]) if m else t[k]
            d = base[k] + rng.uniform(-0.02, 0.0, m)
            if wild and m:
                d[rng.random(m) < 0.05] += 3600.0
            if rng.random() < 0.2:
                base[k] += float(rng.choice([0.5, -3.0]))  # a clock step
            spans.append((len(np.concatenate(rs)) if rs else 0, 0))
            rs.append(r)
            ds.append(d)
            spans[-1] = (spans[-1][0], spans[-1][0] + m)
        r_all, d_all = np.concatenate(rs), np.concatenate(ds)
        if wild and r_all.size and rng.random() < 0.2:
            r_all[int(rng.integers(r_all.size))] = math.nan
        want = np.concatenate([c.take_many(key, r_all[i:j], d_all[i:j])
                               for c, key, (i, j) in zip(one, keys, spans)])
        got = take_each(many, keys, spans, r_all, d_all)
        assert got.tolist() == want.tolist()
        for c1, c2 in zip(one, many):
            assert c1._inputs == c2._inputs


def test_a_late_first_message_is_judged_on_its_own() -> None:
    """A run whose first message repeats the stamp of its anemometer's newest sample (every
    other message clean): the rules make it late (one out of order, the rest taken), and the
    joint path gives what each anemometer on its own gives."""
    msgs = [(IDS[i % 3], _cdr(b"anemo_" + IDS[i % 3].encode(), T0 + 0.25 * (i // 3),
                              (7.0, 1.0, 0.1)), T0 + 0.25 * (i // 3) + 0.05) for i in range(240)]
    who, data, _ = msgs[3 * 67 + 1]  # b's newest at the first update (17 s), again after it
    msgs.insert(3 * 68, (who, data, T0 + 17.01))
    (old, _), (new, mon) = (_feed(msgs, [], path, True) for path in (False, True))
    assert [(a.values, a.window) for r in old for a in r.anemometers] == \
        [(a.values, a.window) for r in new for a in r.anemometers]
    b = mon.input.anemometers["b"].counters
    assert (b.out_of_order, b.samples, b.messages) == (1, 80, 81)


def test_a_component_alone_out_of_bounds_is_judged_on_its_own() -> None:
    """Runs clean but for one component, implausible (150 m/s) in one and not finite (NaN, then
    -inf) in others, each the only fault of its run: the joint path's test of the extremes sends
    each run to the per-message rules, and gives what each anemometer on its own gives (those
    samples counted implausible and dropped)."""
    bad = {3 * 20 + 1: 150.0, 3 * 90 + 2: math.nan, 3 * 150: -math.inf}
    msgs = [(IDS[i % 3], _cdr(b"anemo_" + IDS[i % 3].encode(), T0 + 0.25 * (i // 3),
                              (bad.get(i, 7.0), 1.0, 0.1)), T0 + 0.25 * (i // 3) + 0.05)
            for i in range(900)]
    (old, _), (new, mon) = (_feed(msgs, [], path, True) for path in (False, True))
    assert [(a.values, a.window) for r in old for a in r.anemometers] == \
        [(a.values, a.window) for r in new for a in r.anemometers]
    assert [mon.input.anemometers[a].counters.implausible for a in IDS] == [1, 1, 1]
    assert mon.clean_flushes > 0
