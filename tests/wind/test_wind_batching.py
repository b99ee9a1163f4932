"""Batched anemometer reads give what message-by-message judging gives (issue 25, replay cost).

The wind branch decodes a run of anemometer messages at once (rows of one length over their
CDR bytes, :func:`~vivride_ros.bag.cdr_fast.decode_stamped_vector_rows`, with a fall-back to
per-message decoding when any message of the run is odd) and takes them into its ring in one
block. Oracle: a reference written here from the message layout and the rules the module states
(each message on its own, in arrival order: a message that does not decode is a decode error,
a stamp outside [received - 60 s, received + 5 s] is refused, a component not finite or beyond
120 m/s is implausible, a stamp less than 1/50 s after the newest taken is late), the messages
built byte by byte from the CDR layout (not by the code under test), and the statistics of the
kept samples by the two-pass :func:`~vivride_ros.wind.stats.wind_statistics`. Random inputs
(Hypothesis): hostile messages among good ones, arriving one by one (the node) or in random
runs of lists and chunk rows (``vivride replay``); both must give the reference's counters and
statistics (1e-9 relative; the coverage, from the ring's spacing estimate, only each other's),
and each other's.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vivride_ros.wind.config import TWIST_STAMPED, VECTOR3_STAMPED, AnemometerConfig
from vivride_ros.wind.monitor import WindMonitor, WindParams
from vivride_ros.wind.stats import earth_components, wind_statistics

T0 = 1_767_225_600.0
AZIMUTH = {"a": 30.0, "b": -75.0}
TYPES = {"a": VECTOR3_STAMPED, "b": TWIST_STAMPED}


def _cdr(kind: str, frame: bytes, sec: int, nsec: int, v: tuple[float, float, float],
         big: bool = False) -> bytes:
    """A Vector3Stamped / TwistStamped message, XCDR1, from the layout: header (stamp, frame id
    with its NUL), padding to 8 (offsets from the end of the 4-byte encapsulation), vector (or
    twist.linear then twist.angular)."""
    e = ">" if big else "<"
    body = struct.pack(e + "iI", sec, nsec) + struct.pack(e + "I", len(frame) + 1) + frame + b"\0"
    body += b"\0" * (-len(body) % 8)
    body += struct.pack(e + "3d", *v)
    if kind == TWIST_STAMPED:
        body += struct.pack(e + "3d", 0.1, 0.2, 0.3)  # angular
    return (b"\x00\x00" if big else b"\x00\x01") + b"\x00\x00" + body


def _reference(msgs: list[tuple[str, bytes, float]], now_s: float) -> dict[str, dict]:
    """Per anemometer: counters and the statistics over 90 s and 600 s ending ``now_s`` of what
    the rules keep of the messages received by then (see the module docstring)."""
    out: dict[str, dict] = {}
    msgs = [m for m in msgs if m[2] <= now_s]
    for aid in ("a", "b"):
        c = dict(messages=0, samples=0, decode_errors=0, stamp_rejected=0, implausible=0,
                 out_of_order=0)
        kept: list[tuple[float, float, float, float]] = []
        newest = -math.inf
        for who, data, received in msgs:
            if who != aid:
                continue
            c["messages"] += 1
            fields = _decode_reference(data, TYPES[aid])
            if fields is None:
                c["decode_errors"] += 1
                continue
            t, v = fields
            if not received - 60.0 <= t <= received + 5.0:
                c["stamp_rejected"] += 1
                continue
            if not all(math.isfinite(x) and abs(x) <= 120.0 for x in v):
                c["implausible"] += 1
                continue
            if t - newest < 1.0 / 50.0:
                c["out_of_order"] += 1
                continue
            newest = t
            c["samples"] += 1
            kept.append((t, *v))
        k = np.array(kept).reshape(-1, 4)
        e, n, u = earth_components(k[:, 1], k[:, 2], k[:, 3], AZIMUTH[aid])
        stats = {}
        for avg in (90.0, 600.0):
            sel = (k[:, 0] > now_s - avg) & (k[:, 0] <= now_s)
            stats[avg] = wind_statistics(k[sel, 0], e[sel], n[sel], u[sel], avg, 8.0, 0.5)
        out[aid] = {"counters": c, "stats": stats}
    return out


def _decode_reference(data: bytes, kind: str) -> tuple[float, tuple[float, ...]] | None:
    """(stamp s, vector) of a message, or None where it does not decode (too short, wrong
    length for its frame id, no NUL, not UTF-8, not CDR)."""
    if len(data) < 8 or data[0] != 0 or data[1] not in (0, 1):
        return None
    e = "<" if data[1] == 1 else ">"
    tail = 24 if kind == VECTOR3_STAMPED else 48
    if len(data) < 16 + tail:
        return None
    sec, nsec, slen = struct.unpack_from(e + "iII", data, 4)
    pad = -(12 + slen) % 8
    if slen == 0 or len(data) != 4 + 12 + slen + pad + tail or data[15 + slen] != 0:
        return None
    try:
        data[16:15 + slen].decode("utf-8")
    except UnicodeDecodeError:
        return None
    v = struct.unpack_from(e + "3d", data, 4 + 12 + slen + pad)
    return (sec * 1_000_000_000 + nsec) * 1e-9, v


@st.composite
def _streams(draw: st.DrawFn) -> tuple[list[tuple[str, bytes, float]], list[int]]:
    """Messages of anemometers a and b at 2 Hz (with a random latency) over 700 s, some hostile,
    and the cut points of the runs they arrive in."""
    n = draw(st.integers(200, 1000))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    frames = [b"anemo_a", b"x", "\u00fcber".encode(), b"anemo_b0"]
    msgs = []
    for i in range(n):
        who = "ab"[i % 2]
        t = T0 + 0.5 * (i // 2) + (0.0 if who == "a" else 0.25)
        v = (7.0 + rng.normal(0, 1.0), -2.0 + rng.normal(0, 0.8), rng.normal(0, 0.4))
        frame = frames[0] if rng.random() < 0.97 else frames[int(rng.integers(len(frames)))]
        big = False
        roll = rng.random()
        if roll < 0.01:
            t += 3600.0  # far future
        elif roll < 0.02:
            v = (math.nan, v[1], v[2])
        elif roll < 0.03:
            v = (150.0, v[1], v[2])
        elif roll < 0.06:
            t -= 0.5  # late: repeats the stamp of the one before it
        elif roll < 0.07:
            big = True  # big-endian: decodes (the reference decoder's path)
        ns = int(round(t * 1e9))
        data = _cdr(TYPES[who], frame, ns // 10**9, ns % 10**9, v, big)
        if roll > 0.99:
            data = data[:-3]  # cut
        elif 0.98 < roll <= 0.99:
            data = data[:16] + b"\xff" + data[17:]  # a frame id byte that is not UTF-8
        msgs.append((who, data, T0 + 0.5 * (i // 2) + float(rng.uniform(0.0, 0.4))))
    cuts = sorted(set(draw(st.lists(st.integers(1, n - 1), max_size=40))))
    return msgs, cuts


def _monitor() -> WindMonitor:
    cfgs = [AnemometerConfig(a, f"/{a}", 100.0, AZIMUTH[a], type=TYPES[a]) for a in "ab"]
    return WindMonitor(cfgs, WindParams(), deck_axis_azimuth_deg=8.0, resolve=lambda x: x)


def _feed(msgs: list[tuple[str, bytes, float]], cuts: list[int], batched: bool, now_s: list[float]
          ) -> list:
    """The monitor's reports at ``now_s`` (updates after the messages received before each),
    messages given one by one or in runs (a run of one length as a chunk's rows, else a
    list)."""
    mon = _monitor()
    reports = []
    # (a run ends where an update comes, as the node's updates fall between its messages)
    at = [next((i for i, m in enumerate(msgs) if m[2] > t), len(msgs)) for t in now_s]
    bounds = sorted({0, *cuts, *at, len(msgs)})
    runs = [msgs[i:j] for i, j in zip(bounds[:-1], bounds[1:])] if batched else [[m] for m in msgs]
    pending = list(now_s)
    for run in runs:
        while pending and run[0][2] > pending[0]:
            reports.append(mon.update(pending.pop(0)))
        for who in "ab":
            mine = [m for m in run if m[0] == who]
            if not mine:
                continue
            datas = [m[1] for m in mine]
            r = np.array([m[2] for m in mine])
            if not batched:
                mon.input.add_serialized(datas[0], f"/{who}", TYPES[who], float(r[0]))
            elif len({len(d) for d in datas}) == 1 and len(datas) % 2:
                rows = np.frombuffer(b"".join(datas), np.uint8).reshape(len(datas), -1)
                mon.input.add_serialized_batch(rows, f"/{who}", TYPES[who], r)
            else:
                mon.input.add_serialized_batch(datas, f"/{who}", TYPES[who], r)
    reports.extend(mon.update(t) for t in pending)
    return reports


def _close(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-9, abs=1e-12)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_streams())
def test_batched_reads_equal_the_message_by_message_rules(stream) -> None:
    msgs, cuts = stream
    end = msgs[-1][2]
    now_s = [*np.arange(T0 + 20.0, end, 20.0).tolist(), end + 1.0]  # updates every 20 s
    one, many = _feed(msgs, cuts, False, now_s), _feed(msgs, cuts, True, now_s)
    fields = ("speed_mps", "direction_deg", "incidence_deg", "turbulence_intensity",
              "speed_std_mps", "attack_deg")
    for r1, r2 in zip(one, many):  # the node's path and the replay's: the same at every update
        for x, y in zip(r1.anemometers, r2.anemometers):
            assert x.values == y.values and x.level == y.level
            for s1, s2 in ((x.window, y.window), (x.ten_minute, y.ten_minute)):
                assert s1.samples == s2.samples
                assert all(_close(getattr(s1, f), getattr(s2, f)) for f in fields + ("coverage",))
    for k in sorted({0, len(now_s) // 2, len(now_s) - 1}):  # and the reference's
        ref = _reference(msgs, now_s[k])
        for a in (*one[k].anemometers, *many[k].anemometers):
            want = ref[a.id]
            assert {k: a.values[k] for k in want["counters"]} == want["counters"]
            for got, avg in ((a.window, 90.0), (a.ten_minute, 600.0)):
                w = want["stats"][avg]
                # (the coverage is not compared here: it rests on the ring's estimate of the
                # spacing from its last append, a heuristic; the two paths give the same)
                assert got.samples == w.samples
                for f in fields:
                    assert _close(getattr(got, f), getattr(w, f)), (a.id, avg, f)
