"""Wind statistics (issue 25) against closed forms, through the node's own input path.

Oracles: the parameters the synthetic wind is made from (mean speed, direction, turbulence
intensity, angle of attack) with statistical tolerances from the sample size (white turbulence:
the standard error of a standard deviation is sigma / sqrt(2 n)); the conventions the issue
states (a velocity towards the north is a wind from 180 deg; x north and y west at azimuth 0);
rclpy's serializer for the messages (an implementation independent of our decoders).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.clock import ClockParams
from vivride_ros.wind.config import TWIST_STAMPED, VECTOR3_STAMPED, AnemometerConfig
from vivride_ros.wind.ingest import KEEP_S, MAX_PENDING, MAX_WIND_RATE_HZ, WindInput, WindRing
from vivride_ros.wind.monitor import WindMonitor
from vivride_ros.wind.stats import (direction_from_deg, earth_components, incidence_deg,
                                    mean_wind, wind_statistics)


def _serialize(kind: str, frame: str, t_s: float, v: tuple[float, float, float]) -> bytes:
    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    from geometry_msgs.msg import TwistStamped, Vector3Stamped
    from rclpy.serialization import serialize_message

    m = TwistStamped() if kind == TWIST_STAMPED else Vector3Stamped()
    vec = m.twist.linear if kind == TWIST_STAMPED else m.vector
    m.header.frame_id = frame
    ns = int(round(t_s * 1e9))
    m.header.stamp.sec, m.header.stamp.nanosec = ns // 10**9, ns % 10**9
    vec.x, vec.y, vec.z = (float(c) for c in v)
    return serialize_message(m)


def _synthetic(n: int, fs: float, speed: float, direction: float, ti: float, attack: float,
               azimuth: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """White turbulence about a mean wind, as an anemometer at ``azimuth`` measures it."""
    rng = np.random.default_rng(seed)
    t = 1_767_225_600.0 + np.arange(n) / fs
    b = math.radians(direction + 180.0)  # where it blows to
    u = speed + ti * speed * rng.standard_normal(n)
    v = 0.8 * ti * speed * rng.standard_normal(n)
    east = u * math.sin(b) + v * math.cos(b)
    north = u * math.cos(b) - v * math.sin(b)
    up = speed * math.tan(math.radians(attack)) + 0.5 * ti * speed * rng.standard_normal(n)
    a = math.radians(azimuth)  # the anemometer frame: x at bearing azimuth, y 90 deg left of it
    vx = east * math.sin(a) + north * math.cos(a)
    vy = -east * math.cos(a) + north * math.sin(a)
    return t, np.column_stack([vx, vy, up])


def test_conventions_of_the_issue() -> None:
    # azimuth 0: x north, y west; the vector is where the air blows to
    e, n, u = earth_components(np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.zeros(2), 0.0)
    assert np.allclose(e, [0.0, -1.0]) and np.allclose(n, [1.0, 0.0])
    assert direction_from_deg(0.0, 1.0) == pytest.approx(180.0)  # blowing north: from the south
    assert direction_from_deg(-1.0, 0.0) == pytest.approx(90.0)  # blowing west: from the east
    # an anemometer whose x points east (azimuth 90) measuring +x: blowing east, from the west
    e, n, _ = earth_components(np.array([1.0]), np.zeros(1), np.zeros(1), 90.0)
    assert direction_from_deg(float(e[0]), float(n[0])) == pytest.approx(270.0)
    # incidence from the deck normal (axis 8 deg: normals 98 and 278)
    assert incidence_deg(278.0, 8.0) == pytest.approx(0.0)
    assert incidence_deg(98.0, 8.0) == pytest.approx(0.0)
    assert incidence_deg(300.0, 8.0) == pytest.approx(22.0)
    assert incidence_deg(8.0, 8.0) == pytest.approx(-90.0)
    assert math.isnan(incidence_deg(278.0, None))


@pytest.mark.parametrize("kind,azimuth", [(VECTOR3_STAMPED, 0.0), (TWIST_STAMPED, 0.0),
                                          (VECTOR3_STAMPED, 30.0), (TWIST_STAMPED, 217.5)])
def test_statistics_match_the_closed_forms(kind: str, azimuth: float) -> None:
    fs, n = 20.0, 2400  # 2 minutes at 20 Hz
    speed, direction, ti, attack = 7.9, 278.0, 0.12, 3.0
    t, v = _synthetic(n, fs, speed, direction, ti, attack, azimuth, seed=int(azimuth) + len(kind))
    a = AnemometerConfig("anemo", "/deck/anemo/wind", 825.0, azimuth, 12.0, kind)
    inp = WindInput([a])
    datas = [_serialize(kind, "anemo", float(ti_), tuple(row)) for ti_, row in zip(t, v)]
    half = n // 2  # one message at a time as live, the rest in one batch as replay
    for d, r in zip(datas[:half], t[:half]):
        inp.add_serialized(d, "/deck/anemo/wind", kind, received_s=float(r) + 0.05)
    rows = np.frombuffer(b"".join(datas[half:]), np.uint8).reshape(n - half, -1)  # a chunk
    inp.add_serialized_batch(rows, "/deck/anemo/wind", kind, t[half:] + 0.05)
    inp.flush()
    assert inp.anemometers["anemo"].counters.samples == n
    ring = inp.anemometers["anemo"].ring
    s = wind_statistics(*ring.between(t[0] - 1.0, t[-1] + 1e-3), 120.0, 8.0)
    se = ti * speed / math.sqrt(n)  # the standard error of a mean
    assert s.valid and s.samples == n and s.coverage == pytest.approx(1.0)
    assert s.speed_mps == pytest.approx(speed, abs=4 * se)
    # direction: the cross-wind mean's error over U (rad)
    assert s.direction_deg == pytest.approx(direction, abs=math.degrees(4 * 0.8 * se / speed))
    assert s.turbulence_intensity == pytest.approx(ti, rel=4 / math.sqrt(2 * n))
    assert s.attack_deg == pytest.approx(attack, abs=math.degrees(4 * 0.5 * se / speed))
    assert s.incidence_deg == pytest.approx(0.0, abs=1.0)


def test_deck_wind_is_the_mean_of_the_anemometers() -> None:
    # two anemometers either side of north: the mean direction is north, not 180
    a = wind_statistics(np.arange(100.0), *earth_components(np.full(100, -8.0), np.zeros(100),
                                                            np.zeros(100), 350.0), 100.0)
    b = wind_statistics(np.arange(100.0), *earth_components(np.full(100, -6.0), np.zeros(100),
                                                            np.zeros(100), 10.0), 100.0)
    assert a.direction_deg == pytest.approx(350.0) and b.direction_deg == pytest.approx(10.0)
    m = mean_wind([a, b])
    assert m.speed_mps == pytest.approx(7.0)
    # the sum of the mean vectors: 8 at 350 and 6 at 10 deg
    want = math.degrees(math.atan2(8 * math.sin(math.radians(-10)) + 6 * math.sin(math.radians(10)),
                                   8 * math.cos(math.radians(10)) + 6 * math.cos(math.radians(10))))
    assert (m.direction_deg - want) % 360.0 == pytest.approx(0.0, abs=1e-9)


def test_hostile_input_is_counted_and_skipped() -> None:
    a = AnemometerConfig("anemo", "/w", 0.0, 0.0, 0.0, VECTOR3_STAMPED)
    inp = WindInput([a], stamp_future_tolerance_s=5.0, stamp_past_tolerance_s=60.0)
    t0 = 1_767_225_600.0
    c = inp.anemometers["anemo"].counters
    good = _serialize(VECTOR3_STAMPED, "anemo", t0, (1.0, 2.0, 0.0))

    def one(data: bytes, received: float, kind: str | None = None) -> int:
        before = c.samples
        inp.add_serialized(data, "/w", kind, received_s=received)
        inp.flush()
        return c.samples - before

    assert one(good, t0) == 1
    assert one(good[:-3], t0) == 0  # cut
    # the wrong type for this topic's type (a TwistStamped where Vector3Stamped is configured)
    assert one(_serialize(TWIST_STAMPED, "anemo", t0 + 1, (1, 2, 0)), t0 + 1) == 0
    assert c.decode_errors == 2 and c.last_error
    assert one(_serialize(VECTOR3_STAMPED, "anemo", t0 + 3600, (1, 2, 0)), t0 + 1) == 0  # ahead
    assert c.stamp_rejected == 1
    for bad in ((math.nan, 0, 0), (1e6, 0, 0), (0, math.inf, 0)):
        assert one(_serialize(VECTOR3_STAMPED, "anemo", t0 + 2, bad), t0 + 2) == 0
    assert c.implausible == 3
    assert one(good, t0) == 0  # repeated
    assert one(_serialize(VECTOR3_STAMPED, "anemo", t0 + 0.001, (1, 2, 0)), t0) == 0  # too fast
    assert c.out_of_order == 2 and c.samples == 1 and c.messages == 9
    # a topic that is not an anemometer's is not taken (and not counted against one)
    inp.add_serialized(good, "/other", received_s=t0)
    inp.flush()
    assert c.messages == 9
    # a flood is bounded: held messages are decoded once MAX_PENDING wait
    for k in range(MAX_PENDING + 5):
        inp.add_serialized(good, "/w", received_s=t0)
    assert inp.anemometers["anemo"].pending_n < MAX_PENDING
    # the monitor names them on the anemometer's status at the next update
    mon = WindMonitor([a])
    mon.input = inp
    rep = mon.update(t0 + 3.0)
    assert rep.anemometers[0].level == "WARN" and "refused" in rep.anemometers[0].message
    assert c.messages == 9 + MAX_PENDING + 5


def test_an_anemometer_clock_ahead_is_corrected_as_an_accelerometers() -> None:
    """A logger 6 s ahead of the receive clock (past stamp_future_tolerance_s 5 s: every stamp
    refused before the correction): once its offset is estimated (5 one-second bins), its stamps
    are moved onto the receive clock, and its window statistics are those of the same wind from
    an anemometer on time; its status is not STALE, names the correction (a WARN, as an
    accelerometer's) and carries the offset. Oracles: the on-time anemometer fed the same
    samples, and the offset the test makes."""
    fs, n = 10.0, 1500  # 150 s
    t, v = _synthetic(n, fs, 7.9, 278.0, 0.12, 3.0, 30.0, seed=2)
    reports = {}
    for ahead_s in (0.0, 6.0):
        a = AnemometerConfig("anemo", "/w", 825.0, 30.0, 12.0, VECTOR3_STAMPED)
        mon = WindMonitor([a], clock=ClockParams(future_s=5.0))
        for k in range(0, n, 5):  # arriving in half-second bursts (receive times: the truth)
            mon.input.add_samples("anemo", t[k:k + 5] + ahead_s, v[k:k + 5], t[k:k + 5])
        mon.update(t[600] + 0.025)  # (refusals of the first bins reported here)
        reports[ahead_s] = mon.update(t[-1] + 0.025).anemometers[0]  # (window edges between
    on_time, ahead = reports[0.0], reports[6.0]                        # samples)
    assert on_time.level == "OK" and on_time.values["clock_correction_s"] == "0.000"
    assert ahead.level == "WARN" and "6.000 s ahead of the receive clock" in ahead.message
    assert ahead.values["clock_offset_s"] == "6.000" and "refused" not in ahead.message
    for key in ("speed_mps", "direction_deg", "turbulence_intensity", "attack_deg", "coverage"):
        assert getattr(ahead.window, key) == pytest.approx(getattr(on_time.window, key),
                                                           rel=1e-9), key
    for key in ("speed_mps", "direction_deg", "turbulence_intensity", "window_coverage"):
        assert ahead.values[key] == on_time.values[key], key
    assert ahead.window.valid and ahead.window.samples == on_time.window.samples == 900
    assert 0 < int(ahead.values["stamp_rejected"]) <= 6 * fs  # the bins before the estimate


def test_the_ring_is_bounded_and_keeps_ten_minutes() -> None:
    ring = WindRing()
    fs = MAX_WIND_RATE_HZ
    for k in range(8):  # 8 x 10 min at the highest rate, in blocks
        t = k * 600.0 + np.arange(int(600 * fs)) / fs
        ring.append(t, np.ones_like(t), np.zeros_like(t), np.zeros_like(t))
        assert len(ring) <= ring.capacity
    assert ring.capacity == int(MAX_WIND_RATE_HZ * KEEP_S)
    t, *_ = ring.between(ring.newest_s - 600.0, ring.newest_s)
    assert t.size == int(600 * fs) and np.all(np.diff(t) > 0)


def test_the_rings_prefix_sums_give_the_direct_statistics() -> None:
    # the node's O(1) statistics (prefix sums) against the two-pass formulas on the same samples,
    # over windows of 90 s, 300 s and 10 min, across several compactions of a small ring
    rng = np.random.default_rng(5)
    ring = WindRing(capacity=3000)
    fs, t0 = 4.0, 1_767_225_600.0
    checked = 0
    for k in range(12):
        n = int(rng.integers(200, 1400))
        t = t0 + (ring.newest_s - t0 + 1 / fs if ring.newest_s else 0.0) + np.arange(n) / fs
        speed = 8.0 + 2.0 * k
        e = -speed * 0.97 + 1.2 * rng.standard_normal(n)
        nn = 0.2 * speed + 0.9 * rng.standard_normal(n)
        u = 0.3 + 0.4 * rng.standard_normal(n)
        ring.append(t, e, nn, u)
        for avg in (90.0, 300.0, 600.0):
            now = float(t[-1])
            got = ring.stats(now - avg, now, avg, 8.0)
            want = wind_statistics(*ring.between(now - avg, now), avg, 8.0, ring.spacing_s)
            assert got.samples == want.samples > 0
            for f in ("coverage", "speed_mps", "direction_deg", "incidence_deg",
                      "turbulence_intensity", "speed_std_mps", "attack_deg"):
                assert getattr(got, f) == pytest.approx(getattr(want, f), rel=1e-9, abs=1e-9), f
            checked += 1
    assert checked == 36 and len(ring) <= ring.capacity


def test_learned_windows_are_the_envelopes_of_their_events() -> None:
    from vivride_ros.wind.lockin import learn_windows

    def ev(mode: int, u: float, lo: float, hi: float, d: float, dlo: float, dhi: float) -> dict:
        return {"bridge_mode_index": mode, "wind_speed_mps": u, "wind_speed_min_mps": lo,
                "wind_speed_max_mps": hi, "wind_direction_deg": d, "wind_direction_min_deg": dlo,
                "wind_direction_max_deg": dhi, "updates": 10, "duration_s": 360.0,
                "peak_amplitude_m": 0.05}

    events = [ev(7, 7.8, 7.3, 8.2, 352.0, 349.0, 355.0),  # V8 through north
              ev(7, 8.0, 7.6, 8.6, 8.0, 5.0, 12.0),
              ev(7, 7.9, 7.5, 8.4, 0.0, 358.0, 2.0),
              ev(7, 7.9, 7.5, 8.4, 180.0, 179.0, 181.0),  # alone from the south: no window
              ev(8, 9.0, 8.5, 9.5, 100.0, 98.0, 102.0), ev(8, 9.2, 8.8, 9.9, 110.0, 108.0, 113.0),
              ev(8, 14.0, 13.5, 14.5, 105.0, 104.0, 106.0),  # a group of one at another speed
              {"bridge_mode_index": 8, "wind_speed_mps": float("nan")},  # no wind: left out
              ev(-1, 8.0, 7.5, 8.5, 100.0, 99.0, 101.0)]  # no mode: left out
    got = learn_windows(events, [f"V{i + 1}" for i in range(11)], min_events=2)
    assert got.events == 9 and got.with_wind == 7 and got.left_out == {"V8": 1, "V9": 1}
    (v8,), (v9,) = ([w for w in got.lockin.windows if w.mode == m] for m in ("V8", "V9"))
    assert (v8.speed_min_mps, v8.speed_max_mps) == (7.3, 8.6)
    assert v8.sector_start_deg == pytest.approx(349.0) and v8.sector_end_deg == pytest.approx(12.0)
    assert v8.in_sector(0.0) and not v8.in_sector(180.0) and v8.events == 3 and v8.updates == 30
    assert (v9.speed_min_mps, v9.speed_max_mps) == (8.5, 9.9)
    assert v9.sector_start_deg == pytest.approx(98.0) and v9.sector_end_deg == pytest.approx(113.0)
    assert v9.viv_hours == pytest.approx(0.2) and v9.events == 2


def test_event_wind_columns_and_their_absence() -> None:
    from vivride_ros.wind.tables import EVENT_COLUMNS, event_columns, update_columns

    nowind = event_columns([{**update_columns(None), "amplitude_m": 0.05}] * 3)
    assert set(nowind) == set(EVENT_COLUMNS) and nowind["lockin_watch_updates"] == 0
    assert all(math.isnan(v) for k, v in nowind.items() if k != "lockin_watch_updates")

    def row(u: float, d: float, a: float, watch: str = "") -> dict:
        return {"wind_speed_mps": u, "wind_direction_deg": d,
                "wind_incidence_deg": (d - 8.0) % 180 - 90, "turbulence_intensity": 0.05,
                "wind_attack_deg": 1.0, "lockin_watch": watch, "amplitude_m": a}

    # growth at 6.0 m/s and decay at 9.0 m/s (below half the peak) bound only the mean
    run = [row(6.0, 270, 0.01), row(7.0, 276, 0.04, "V8"), row(8.0, 280, 0.05, "V8"),
           row(9.0, 300, 0.02)]
    c = event_columns(run)
    assert c["wind_speed_mps"] == pytest.approx(7.5)
    assert (c["wind_speed_min_mps"], c["wind_speed_max_mps"]) == (7.0, 8.0)
    assert (c["wind_direction_min_deg"], c["wind_direction_max_deg"]) == pytest.approx((276, 280))
    assert c["wind_incidence_deg"] == pytest.approx((c["wind_direction_deg"] - 8.0) % 180 - 90)
    assert c["lockin_watch_updates"] == 2 and c["turbulence_intensity"] == pytest.approx(0.05)
