"""The clock rule (vivride_ros.clock, issue 20 items 4 and 5): each input's clock offset from
its own messages, the correction of its stamps, and the receive clock going back.

Oracles: the offsets, latencies and jumps the tests generate (known constants and draws), and
the one-message-at-a-time path as the independent method for the batch path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.clock import (CLOCK_BINS, ClockOffsets, ClockParams, ReceiveClock,
                               freshest_offset_s)
from vivride_ros.pipeline import Pipeline, PipelineConfig
from vivride_ros.estimation import SensorConfig

T0 = 1_767_225_600.0


def _stream(c: ClockOffsets, key: str, offset_s: float, seconds: int, per_s: int = 10,
            latency_s: np.ndarray | None = None, t0: float = T0) -> list[float]:
    """Feed ``seconds`` of messages (``per_s`` a second) stamped ``offset_s`` ahead of the
    receive clock minus a latency; the corrections returned."""
    n = seconds * per_s
    lat = np.zeros(n) if latency_s is None else latency_s
    out = []
    for k in range(n):
        r = t0 + k / per_s
        out.append(c.take(key, r, offset_s - float(lat[k])))
    return out


def test_a_constant_offset_is_corrected_after_five_bins_and_ignores_latency_jitter() -> None:
    rng = np.random.default_rng(1)
    c = ClockOffsets()
    lat = 0.002 + rng.exponential(0.02, 600)  # 2 ms floor, 20 ms mean jitter, bursts to 0.15 s
    got = _stream(c, "deck_1", 6.0, 60, latency_s=lat)
    first = got.index(next(x for x in got if x != 0.0))
    # the bins of seconds 0..4 are closed by the first message of second 5: corrected from it
    assert first == CLOCK_BINS * 10
    assert set(got[first:]) == {got[first]}  # a constant: the latency never moves it
    assert got[first] == pytest.approx(6.0 - 0.002, abs=0.005)  # the freshest: least delayed
    st = c.status("deck_1")
    assert st.level == "WARN" and f"{got[first]:.3f} s ahead" in st.message


def test_within_the_bound_stamps_stay_as_they_came() -> None:
    c = ClockOffsets()
    got = _stream(c, "deck_1", -0.2, 30)  # 0.2 s latency (or clock) below the 0.25 s bound
    assert set(got) == {0.0}
    assert c.status("deck_1").level == "OK" and c.status("deck_1").offset_s == pytest.approx(-0.2)


def _together(c: ClockOffsets, offsets: dict[str, float], seconds: int, t0: float = T0,
              per_s: int = 4) -> dict[str, float]:
    """Feed every input's messages interleaved, as they arrive; the corrections at the end."""
    last = {}
    for k in range(seconds * per_s):
        for key, off in offsets.items():
            last[key] = c.take(key, t0 + k / per_s, off)
    return last


def test_sensors_that_share_a_wrong_clock_share_one_correction() -> None:
    # a logger 6 s ahead (outside the +5 s stamp window): all onto the receive clock, exactly
    # the same correction (their relative timing is exactly the stamps')
    c = ClockOffsets()
    got = _together(c, {"deck_1": 6.0, "deck_2": 5.9, "deck_3": 6.05}, 20)
    assert len(set(got.values())) == 1 and got["deck_1"] == pytest.approx(6.0, abs=0.1)
    # 2 s ahead, all of them (inside the window): nothing to align, used as they come, WARN
    c = ClockOffsets()
    assert set(_together(c, {"deck_1": 2.0, "deck_2": 2.0, "deck_3": 2.0}, 20).values()) == {0.0}
    st = c.status("deck_1")
    assert st.level == "WARN" and "2.000 s ahead" in st.message and "as they come" in st.message
    # a node behind /clock on sim time: every input's stamps look 0.9 s ahead for a while
    c = ClockOffsets()
    _together(c, {"a": 0.0, "b": 0.0}, 10)
    assert set(_together(c, {"a": 0.9, "b": 0.9}, 15, T0 + 10).values()) == {0.0}


def test_a_sensor_with_a_clock_of_its_own_is_aligned_with_the_others() -> None:
    c = ClockOffsets()  # one of three 2 s ahead (inside the window), the others 50 ms late
    got = _together(c, {"deck_1": -0.05, "deck_2": 1.95, "deck_3": -0.05}, 20)
    assert got == {"deck_1": 0.0, "deck_2": 2.0, "deck_3": 0.0}
    c = ClockOffsets()  # two sensors: the one on the receive clock stays, the other aligns
    assert _together(c, {"a": 0.0, "b": 2.0}, 20) == {"a": 0.0, "b": 2.0}
    assert _together(ClockOffsets(), {"b": 2.0, "a": 0.0}, 20) == {"a": 0.0, "b": 2.0}


def test_implausible_and_unsteady_stamps_are_never_corrected() -> None:
    c = ClockOffsets()
    assert set(_stream(c, "boot", -T0 + 100.0, 30)) == {0.0}  # a clock from 1970 (time since boot)
    assert c.status("boot").level == "ERROR" and "clock_offset_max_s" in c.status("boot").message
    # a re-play at 8x: the stamps run 7 s a second ahead of the receive clock
    for k in range(300):
        c.take("fast", T0 + k / 10, -300.0 + 7.0 * k / 10)
    assert c.correction("fast") == 0.0 and c.status("fast").level == "WARN"
    assert "not steady" in c.status("fast").message
    # one message an hour off among good ones (every second): never the freshest of its bin
    for k in range(300):
        c.take("wild", T0 + k / 10, 3600.0 if k % 10 == 3 else -0.01)
    assert c.correction("wild") == 0.0 and c.status("wild").level == "OK"


def test_delivery_in_bursts_is_not_a_clock_offset() -> None:
    """A logger that sends 5 s of samples at once: in a bin, stamps spread over 5 s behind the
    receive clock; the freshest of each is the newest sample (about 0 behind)."""
    c = ClockOffsets()
    for burst in range(20):
        r = T0 + 5.0 * burst
        for k in range(500):
            assert c.take("deck_1", r + k * 1e-5, -5.0 + k / 100.0) == 0.0
    assert freshest_offset_s([-5.0, -2.0, 0.0, 3600.0], 60.0) == 0.0


def test_an_offset_that_appears_mid_stream_is_taken_over_within_five_bins() -> None:
    c = ClockOffsets()
    got = _stream(c, "deck_1", 0.0, 30) + _stream(c, "deck_1", 6.0, 30, t0=T0 + 30)
    assert set(got[:300]) == {0.0}
    changed = next(i for i, x in enumerate(got) if x == 6.0)
    assert 300 < changed <= 300 + CLOCK_BINS * 10
    assert c.correction_at("deck_1", T0 + 10.0) == 0.0 and c.correction_at("deck_1", T0 + 59) == 6.0


def test_batches_give_what_messages_one_at_a_time_give() -> None:
    """Three inputs interleaved (one of them 8 s ahead from a minute on, one 2 s from 90 s),
    wild stamps, NaN, messages of no input: batches of any cut, the same corrections and
    states as one message at a time in arrival order (the inputs look at each other)."""
    rng = np.random.default_rng(7)
    r = T0 + np.cumsum(rng.exponential(0.03, 6000))
    codes = rng.integers(-1, 3, r.size)
    d = (np.where((codes == 0) & (r > T0 + 60), 8.0, 0.0)
         + np.where((codes == 2) & (r > T0 + 90), 2.0, 0.0) - rng.exponential(0.01, r.size))
    d[rng.integers(0, r.size, 20)] = 1e6  # wild stamps
    d[rng.integers(0, r.size, 5)] = math.nan
    keys = ["a", "b", "c"]
    one, many = ClockOffsets(), ClockOffsets()
    expected = np.array([0.0 if k < 0 else one.take(keys[k], float(a), float(b))
                         for a, b, k in zip(r, d, codes)])
    cuts = np.sort(rng.integers(0, r.size, 30))
    got = np.concatenate([many.take_coded(keys, codes[a:b], r[a:b], d[a:b])
                          for a, b in zip([0, *cuts], [*cuts, r.size])])
    np.testing.assert_array_equal(got, expected)
    assert expected[codes == 0].max() == pytest.approx(8.0, abs=0.005)  # outside the window
    assert expected[codes == 2].max() == pytest.approx(2.0, abs=0.005)  # against the others
    for j, key in enumerate(keys):  # looked up later, by receive time
        np.testing.assert_array_equal(many.corrections_at(key, r[codes == j]), expected[codes == j])
        assert one.status(key, float(r[3000])) == many.status(key, float(r[3000]))



def test_the_receive_clock_going_back_is_a_jump_forward_and_jitter_are_not() -> None:
    rc = ReceiveClock(jump_back_s=1.0)
    assert not rc.note(100.0) and not rc.note(99.5) and not rc.note(5000.0)
    assert rc.first_back(np.array([5000.5, 4999.8, 3000.0, 3001.0])) == 2  # (nothing noted)
    assert rc.note(3000.0) and rc.jumps == 1 and rc.last_jump == (5000.0, 3000.0)
    assert not rc.note(math.nan) and not rc.goes_back(None) and rc.goes_back(1.0)
    with pytest.raises(ValueError, match="max_s"):
        ClockParams(bound_s=10.0, max_s=1.0)


def _pipeline() -> Pipeline:
    from vivride_ros.pipeline import ComfortArrays

    def calm(vehicle, speeds, f, a):  # noqa: ANN001, ANN202
        n = len(speeds)
        return ComfortArrays(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), ("ok",) * n)

    sensors = [SensorConfig(id=f"deck_{i}", x_m=300.0 * i, fs_hz=20.0) for i in (1, 2)]
    return Pipeline(sensors, calm, PipelineConfig())


def test_the_pipeline_moves_an_offset_clock_onto_the_receive_clock_and_refuses_1970() -> None:
    p = _pipeline()
    sched = p.new_schedule()
    steps: list[float] = []
    # a live signal (a constant one is a stuck sensor: an ERROR of its own)
    noise = 0.01 * np.random.default_rng(3).standard_normal((20, 20))
    for k in range(20):  # 1 s blocks, each received at its last sample: deck_1's clock 6 s
        r = T0 + k + 0.95  # ahead, deck_2's at 1970
        t1 = p.add_block("deck_1", T0 + k + 6.0, 20.0, noise[k], ["z"], received_s=r)
        assert p.add_block("deck_2", 1000.0 + k, 20.0, np.zeros(20), ["z"], received_s=r) is None
        if t1 is not None:
            steps += sched.advance(t1)
            assert t1 == pytest.approx(T0 + k + 0.95)  # its last sample, on the receive clock
    # refused until the offsets were estimated (5 s, and deck_2's after deck_1's), then
    # taken; the 1970 clock is never corrected and never moves the schedule
    assert p.counters["stamp_rejected"] == 20 + 6
    assert steps and max(steps) < T0 + 21 and sched.gap_count == 0
    out = p.step(T0 + 21)
    health = {h.sensor_id: h for h in out.sensor_health}
    assert health["deck_1"].values["clock_correction_s"] == "6.000"
    assert health["deck_1"].level == "WARN" and "stamps corrected" in health["deck_1"].message
    assert "deck_1:+6.000" in out.estimator_values["clock_corrections"]
