"""Property-based fuzzing of every input boundary: the CDR decoders, the MCAP reader, the
configuration loaders and the state loader.

Two forms per boundary, with the same properties: Hypothesis tests (derandomized: the same
cases every run; they shrink a failure to a small example), and a seeded sweep of 10 000
mutated inputs, which costs far less per case than Hypothesis' generation. So each decoder and
loader sees at least 10 000 cases in CI in a few seconds; ``bench/bench_fuzz.py`` runs the same
tests with ``VIVRIDE_FUZZ_SCALE`` times as many cases, and checks time and memory per case.

Properties: nothing but the documented error escapes; what decodes is self-consistent; valid
input round-trips (oracle: the corpus encoder in craft.py, itself checked against rclpy); the
vectorised Imu decoder agrees with the per-message one on every message.
"""

from __future__ import annotations

import functools
import json
import math
import os
import random
import re
import tempfile
import time
import warnings
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import craft
from vivride_ros.bag import mcap_io as mi
from vivride_ros.bag.cdr_fast import CdrError, decode_acceleration_block, decode_imu, decode_imu_many
from vivride_ros.config import ConfigError
from vivride_ros.estimation.sensors import parse_sensors
from vivride_ros.settings import settings_from_values
from vivride_ros.state_file import StateError, load_state, validate_state
from vivride_ros.untrusted import load_yaml_text

#: Cases per property here; bench/bench_fuzz.py multiplies them (VIVRIDE_FUZZ_SCALE) and
#: sets a per-case deadline (VIVRIDE_FUZZ_DEADLINE_S; none in CI: tests do not check timings).
SCALE = float(os.environ.get("VIVRIDE_FUZZ_SCALE", "1"))
DEADLINE_S = float(os.environ.get("VIVRIDE_FUZZ_DEADLINE_S", "0")) or None
_SLOWEST = [0.0]


def fuzz(n: int):  # noqa: ANN201
    deadline = None if DEADLINE_S is None else timedelta(seconds=DEADLINE_S)
    return settings(max_examples=int(n * SCALE), deadline=deadline, derandomize=True,
                    database=None, suppress_health_check=list(HealthCheck))


def timed(fn):  # noqa: ANN001, ANN201
    """Record the slowest case (for bench/bench_fuzz.py)."""
    @functools.wraps(fn)
    def run(*a, **kw):  # noqa: ANN002, ANN003, ANN202
        t0 = time.perf_counter()
        try:
            return fn(*a, **kw)
        finally:
            _SLOWEST[0] = max(_SLOWEST[0], time.perf_counter() - t0)
    return run


@pytest.fixture(scope="module", autouse=True)
def _report_slowest():  # noqa: ANN202
    yield
    out = os.environ.get("VIVRIDE_FUZZ_REPORT")
    if out:
        Path(out).write_text(json.dumps({"slowest_s": _SLOWEST[0]}))


names = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), min_size=0, max_size=12)
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


@st.composite
def blocks(draw):  # noqa: ANN001, ANN201
    axes = draw(st.lists(st.sampled_from(["x", "y", "z", "zz", ""]), min_size=0, max_size=3))
    n = draw(st.integers(0, 12)) * max(len(axes), 1) if axes else 0
    return (draw(names) or "s", draw(st.integers(0, 2**62)), draw(floats), tuple(axes),
            draw(st.lists(floats, min_size=n, max_size=n)), draw(st.integers(0, 2**32 - 1)))


@st.composite
def mutated(draw, base: bytes):  # noqa: ANN001, ANN201
    data = bytearray(base)
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.integers(0, 3))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if kind == 0 and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == 1:
            data[at: at + 4] = draw(st.binary(min_size=4, max_size=4))
        elif kind == 2:
            del data[at: at + draw(st.integers(1, 16))]
        else:
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
    return bytes(data)


# -- CDR ------------------------------------------------------------------------------------------
@fuzz(800)
@given(blocks())
@timed
def test_acceleration_blocks_round_trip(b) -> None:  # noqa: ANN001
    frame, t_ns, fs, axes, samples, seq = b
    if t_ns // 10**9 >= 2**31:
        t_ns %= 2**31 * 10**9
    f = decode_acceleration_block(craft.block_cdr(frame, t_ns, fs, samples, axes, seq))
    assert (f.frame_id, f.stamp_ns, f.sequence, f.axis_names) == (frame, t_ns, seq, axes)
    assert f.sample_rate_hz == fs or (math.isnan(fs) and math.isnan(f.sample_rate_hz))
    assert np.array_equal(f.samples.ravel(), np.asarray(samples, dtype=float), equal_nan=True)


@fuzz(800)
@given(st.data())
@timed
def test_damaged_acceleration_blocks_raise_cdr_error_or_decode_consistently(data) -> None:  # noqa: ANN001
    frame, t_ns, fs, axes, samples, seq = data.draw(blocks())
    raw = data.draw(mutated(craft.block_cdr(frame, t_ns % (2**31 * 10**9), fs, samples, axes, seq))
                    | st.binary(max_size=80))
    try:
        f = decode_acceleration_block(raw)
    except CdrError:
        return
    assert isinstance(f.frame_id, str) and all(isinstance(a, str) for a in f.axis_names)
    assert f.samples.ndim == 2 and f.samples.shape[1] == len(f.axis_names)
    assert 8 * f.samples.size <= len(raw)


imu_messages = st.builds(lambda n, t, z: craft.imu_cdr(n or "i", t, z), names,
                         st.integers(0, 2**31 * 10**9 - 1), floats)


@fuzz(600)
@given(st.lists(imu_messages.flatmap(lambda m: st.just(m) | mutated(m)) | st.binary(max_size=400),
                min_size=1, max_size=8))
@timed
def test_vectorised_imu_decoding_judges_each_message_like_the_single_decoder(datas) -> None:  # noqa: ANN001
    batch, bad = decode_imu_many(datas)
    singles = []
    for i, d in enumerate(datas):
        try:
            singles.append((i, decode_imu(d)))
        except CdrError:
            pass
    assert [i for i, _ in bad] == sorted(set(range(len(datas))) - {i for i, _ in singles})
    assert batch.frame_ids == [f.frame_id for _, f in singles]
    assert batch.stamp_ns.tolist() == [f.stamp_ns for _, f in singles]
    assert np.array_equal(batch.accel, np.array([(f.ax, f.ay, f.az) for _, f in singles]).reshape(-1, 3),
                          equal_nan=True)
    # messages of one length as rows of one array (the replay's chunks as arrays): the same
    by_length: dict[int, list[int]] = {}
    for i, d in enumerate(datas):
        by_length.setdefault(len(d), []).append(i)
    for idx in by_length.values():
        rows = np.frombuffer(b"".join(datas[i] for i in idx), np.uint8).reshape(len(idx), -1)
        rb, rbad = decode_imu_many(rows)
        want = [f for i, f in singles if i in idx]
        assert [idx[i] for i, _ in rbad] == [i for i, _ in bad if i in idx]
        assert rb.frame_ids == [f.frame_id for f in want]
        assert rb.stamp_ns.tolist() == [f.stamp_ns for f in want]
        assert np.array_equal(rb.accel, np.array([(f.ax, f.ay, f.az) for f in want]).reshape(-1, 3),
                              equal_nan=True)


# -- MCAP -----------------------------------------------------------------------------------------
def _small_bag(compression: str, crc: bool) -> bytes:
    msgs = craft.block_stream(12, sensors=("deck_1", "deck_2"), fs_hz=20.0, block_s=0.25)
    return craft.mcap_file(craft.chunked(msgs, 8, compression=compression, crc=crc),
                           craft.block_tables())


BAGS = {(c, crc): _small_bag(c, crc) for c in ("", "zstd") for crc in (True, False)}
N_MSGS = 24


@fuzz(400)
@given(st.sampled_from(sorted(BAGS)).flatmap(lambda k: mutated(BAGS[k])))
@timed
def test_damaged_recordings_never_crash_a_read(data: bytes) -> None:
    with tempfile.NamedTemporaryFile(suffix=".mcap") as fh:
        fh.write(data)
        fh.flush()
        report = mi.ReadReport()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                got = list(mi.read_messages(fh.name, report=report))
                mi.list_channels(fh.name, mi.ReadReport())
        except mi.BagReadError:
            return
    assert report.messages == len(got) <= 2 * N_MSGS  # never invented, never multiplied
    assert all(isinstance(m.data, bytes) for m in got)


# -- configuration --------------------------------------------------------------------------------
scalars = st.none() | st.booleans() | st.integers(-10**30, 10**30) | floats | names
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(names, inner, max_size=4), max_leaves=12)
sensor_keys = st.sampled_from(["id", "x_m", "axes", "fs_hz", "scale", "offset", "mode_shape", "x"])
sensor_items = st.dictionaries(sensor_keys, values | st.sampled_from(["z", ["z"], 100.0, "deck"]),
                               max_size=7)


@fuzz(600)
@given(st.dictionaries(st.sampled_from(["sensors", "other"]),
                       st.lists(sensor_items, max_size=4) | values, max_size=2))
@timed
def test_sensors_files_load_or_raise_config_error(data) -> None:  # noqa: ANN001
    try:
        out = parse_sensors(data)
    except ConfigError as exc:
        assert len(str(exc)) < 600
        return
    assert 1 <= len(out) and all(isinstance(s.x_m, float) and s.axes for s in out)


param_names = st.sampled_from(["hold_s", "update_period_s", "vehicles", "road_class",
                               "estimator.window_s", "estimator.reorder_s", "estimator.min_sensors",
                               "estimator.max_tracks", "stamp_future_tolerance_s", "bogus"])


@fuzz(600)
@given(st.dictionaries(param_names, values | st.floats(0.01, 1e6), max_size=4))
@timed
def test_parameters_validate_or_raise_config_error(data) -> None:  # noqa: ANN001
    try:
        s = settings_from_values(data)
    except ConfigError as exc:
        assert len(str(exc)) < 600
        return
    assert s.tracker.window_s <= 1200 and s["hold_s"] / s["update_period_s"] <= 3600


@fuzz(1000)
@given(st.text(alphabet=st.sampled_from(list("[]{}:,-&*! \n\t'\"ab1.#|>?%@")), max_size=120))
@timed
def test_yaml_text_parses_or_raises_yaml_error(text: str) -> None:
    import yaml

    try:
        load_yaml_text(text)
    except yaml.YAMLError:
        pass


# -- state file -----------------------------------------------------------------------------------
decision_like = st.fixed_dictionaries(
    {"level": st.sampled_from(["NORMAL", "SPEED_LIMIT", "CLOSURE", "close", 2])},
    optional={"min_speed_kmh": values | st.floats(0, 200), "max_speed_kmh": values | st.floats(0, 200),
              "reason": values, "frequency_hz": values, "amplitude_m": values,
              "closure_amplitude_m": values, "vehicle_limits": values, "extra": values})


@fuzz(600)
@given(st.fixed_dictionaries({}, optional={"current": decision_like | values,
                                           "since_s": values, "junk": values}) | values)
@timed
def test_state_validates_or_raises_state_error(data) -> None:  # noqa: ANN001
    try:
        hold = validate_state(data, 300.0)
    except StateError:
        return
    assert hold.current is None or hold.current.level.name == data["current"]["level"]


@fuzz(400)
@given(st.binary(max_size=200) | values.map(lambda v: json.dumps(v, default=str).encode()))
@timed
def test_any_state_file_loads_and_a_closure_it_mentions_holds(raw: bytes) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "state.json"
        path.write_bytes(raw)
        loaded = load_state(path, 300.0, 40.0, 80.0)
        assert loaded is not None
        if not loaded.valid:
            assert not path.exists() and loaded.moved_to is not None
            if b"CLOSURE" in raw:
                assert loaded.hold is not None and loaded.hold.current.level.name == "CLOSURE"


# -- seeded sweeps: 10 000 cases per boundary, cheaply ---------------------------------------------
SWEEP = int(10_000 * SCALE)


def _cases(n: int):  # noqa: ANN202
    """range(n), recording the slowest iteration (a case) for bench/bench_fuzz.py."""
    last = time.perf_counter()
    for k in range(n):
        yield k
        now = time.perf_counter()
        _SLOWEST[0] = max(_SLOWEST[0], now - last)
        last = now


def _mutate(rng: random.Random, base: bytes) -> bytes:
    data = bytearray(base)
    for _ in range(rng.randint(1, 3)):
        kind = rng.randrange(4)
        at = rng.randrange(max(len(data), 1))
        if kind == 0 and data:
            data[at] ^= 1 << rng.randrange(8)
        elif kind == 1:
            data[at: at + 4] = rng.randbytes(4)
        elif kind == 2:
            del data[at: at + rng.randint(1, 16)]
        else:
            data[at:at] = rng.randbytes(rng.randint(1, 8))
    return bytes(data)


def _random_block(rng: random.Random) -> bytes:
    axes = tuple(rng.sample(["x", "y", "z"], rng.randint(1, 3)))
    n = rng.randint(0, 10) * len(axes)
    return craft.block_cdr("".join(rng.choices("abc_1", k=rng.randint(1, 10))),
                           rng.randrange(2**31) * 10**9 + rng.randrange(10**9),
                           rng.choice([50.0, 0.0, -1.0, math.nan, 1e9, 20.0]), [
                               rng.uniform(-10, 10) for _ in range(n)], axes, rng.randrange(2**32))


def test_sweep_acceleration_block_decoder() -> None:
    rng = random.Random(11)
    bases = [_random_block(rng) for _ in range(200)]
    decoded = 0
    for k in _cases(SWEEP):
        raw = _mutate(rng, bases[k % len(bases)]) if k % 5 else bases[k % len(bases)]
        try:
            f = decode_acceleration_block(raw)
        except CdrError:
            continue
        decoded += 1
        assert f.samples.ndim == 2 and f.samples.shape[1] == len(f.axis_names)
        assert 8 * f.samples.size <= len(raw)
    assert decoded >= SWEEP // 5  # the unmutated fifth decodes, at least


def test_sweep_imu_decoders_agree() -> None:
    rng = random.Random(12)
    for _ in _cases(SWEEP // 10):
        datas = [craft.imu_cdr("".join(rng.choices("imu_7", k=rng.randint(1, 9))),
                               rng.randrange(2**31) * 10**9, rng.uniform(-20, 20))
                 for _ in range(10)]
        datas = [_mutate(rng, d) if rng.random() < 0.5 else d for d in datas]
        batch, bad = decode_imu_many(datas)
        ok = []
        for i, d in enumerate(datas):
            try:
                ok.append(decode_imu(d))
            except CdrError:
                pass
        assert len(bad) + len(ok) == len(datas)
        assert batch.frame_ids == [f.frame_id for f in ok]
        assert batch.stamp_ns.tolist() == [f.stamp_ns for f in ok]


def test_sweep_mcap_chunks_and_scan() -> None:
    """The MCAP reader's parsing on bytes (a file per case would cost more than the parse)."""
    from vivride_ros.bag import mcap_scan as ms

    rng = random.Random(13)
    keys = sorted(BAGS)
    for k in _cases(SWEEP):
        data = _mutate(rng, BAGS[keys[k % len(keys)]])
        tables = ms.Tables()
        state = ms.ScanState()
        n = sum(len(g) for g in ms.scan(data, tables, state, None)) if data[:8] == craft.MAGIC else 0
        assert n == state.messages <= 2 * N_MSGS
        summary = ms.read_summary(data)
        if summary is not None:
            for ci in summary.chunk_indexes[:4]:
                if 0 <= ci.offset < len(data) - 9 and data[ci.offset] == 6:
                    msgs, _ = ms.read_chunk(data, ci.offset + 9, min(ci.offset + ci.length, len(data)),
                                            summary.tables, None)
                    assert len(msgs) <= 2 * N_MSGS


def _random_value(rng: random.Random, depth: int = 0):  # noqa: ANN202
    r = rng.random()
    if depth > 3 or r < 0.5:
        return rng.choice([None, True, 0, -1, 1e300, math.nan, "z", "deck", 330.0, [], {}, "x" * 50])
    if r < 0.75:
        return [_random_value(rng, depth + 1) for _ in range(rng.randint(0, 4))]
    return {rng.choice(["id", "x_m", "axes", "fs_hz", "scale", "level", "current", "k"]):
            _random_value(rng, depth + 1) for _ in range(rng.randint(0, 4))}


def test_sweep_config_loaders() -> None:
    import yaml

    rng = random.Random(14)
    good = "sensors:\n  - {id: deck_1, x_m: 330.0, axes: [z], fs_hz: 50.0}\n  - {id: b, x_m: 1.0, axes: [x, z]}\n"
    for k in _cases(SWEEP):
        if k % 2:
            text = _mutate(rng, good.encode()).decode("utf-8", "replace")
            try:
                data = load_yaml_text(text)
            except yaml.YAMLError:
                continue
        else:
            data = {"sensors": [_random_value(rng) for _ in range(rng.randint(0, 3))]}
        try:
            out = parse_sensors(data)
        except ConfigError as exc:
            assert len(str(exc)) < 600
            continue
        assert out and all(isinstance(s.x_m, float) for s in out)


def test_sweep_state_loader() -> None:
    rng = random.Random(15)
    for _ in _cases(SWEEP):
        data = {"current": _random_value(rng), "since_s": _random_value(rng)} \
            if rng.random() < 0.7 else _random_value(rng)
        if rng.random() < 0.3 and isinstance(data, dict):
            data["current"] = {"level": rng.choice(["CLOSURE", "NORMAL", "SPEED_LIMIT"]),
                               "min_speed_kmh": rng.choice([40.0, None, math.nan, "x"]),
                               "max_speed_kmh": rng.choice([80.0, None, -1.0]),
                               "reason": rng.choice(["r", 3, None])}
        try:
            hold = validate_state(data, 300.0)
        except StateError:
            continue
        assert hold.current is None or hold.current.level.name in ("NORMAL", "SPEED_LIMIT", "CLOSURE")


def test_sweep_vectorised_run_rates_equal_the_scalar_estimate() -> None:
    """The Imu rate checks run vectorised offline in big batches and one run at a time live;
    both must give the same rates (the same arithmetic)."""
    from vivride_ros.estimation.rate_inference import _rate_from_times, _rates_of_runs

    rng = np.random.default_rng(16)
    for _ in _cases(SWEEP // 100):
        fs = rng.choice([20.0, 50.0, 100.0, 33.3, 126.0, 2000.0, 1e5])  # (126: 125 and 128)
        runs = 1.7e9 + np.cumsum(rng.normal(1 / fs, 0.05 / fs, (100, 64)).clip(1e-9), axis=1)
        # every row clean (the usual case, one run or many), then some rows not
        for k in (1, 2, 100):
            assert _rates_of_runs(runs[:k]) == [_rate_from_times(r) for r in runs[:k]]
        runs[rng.random(100) < 0.1, 5] = np.nan            # some rows not clean
        runs[rng.random(100) < 0.1, 7:9] = runs[0, 7]       # repeated / unsorted stamps
        runs[rng.random(100) < 0.05, -1] = np.inf           # an infinite end (still increasing)
        runs[rng.random(100) < 0.05, 0] = -np.inf
        assert _rates_of_runs(runs) == [_rate_from_times(r) for r in runs]
    assert _rates_of_runs(np.zeros((0, 64))) == []


def test_sweep_first_stamp_is_the_nan_ignoring_minimum() -> None:
    """The earliest stamp of a batch (where its samples go in the ring) takes a fast path for
    stamps with a finite minimum; on stamps with NaN, +-inf, both or neither it must equal
    numpy's NaN-ignoring minimum, NaN when no stamp is finite."""
    from vivride_ros.estimation.rate_inference import _first

    rng = np.random.default_rng(17)
    for _ in _cases(SWEEP // 50):
        t = 1.7e9 + rng.random(int(rng.integers(0, 6)))
        for bad in rng.choice([np.nan, np.inf, -np.inf], size=int(rng.integers(0, 4))):
            if len(t):
                t[int(rng.integers(len(t)))] = bad
        want = float(np.nanmin(t)) if np.isfinite(t).any() else math.nan
        got = _first(t)
        assert got == want or (math.isnan(got) and math.isnan(want)), (t, got, want)


def test_sweep_block_layout_cache_decodes_as_the_decoder() -> None:
    """The replay/node block decoder remembers the sensors' layouts and reads only stamp,
    sequence and samples when the rest repeats; on interleaved streams of four sensors' blocks
    with random stamps, sequences and samples (one sensor big-endian), mutated in place (same
    length: the cache's fast case) or not, it must give exactly what decode_acceleration_block gives, or raise when it
    raises; and the unmutated blocks of a known layout must take the fast case."""
    from vivride_ros.bag.cdr_fast import BlockLayoutCache

    rng = random.Random(17)
    cache = BlockLayoutCache()
    fast = 0
    for k in _cases(SWEEP // 2):
        if k % 500 == 0:  # new layouts every 500 messages
            layouts = []
            for _ in range(4):
                axes = tuple(rng.sample(["x", "y", "z"], rng.randint(1, 3)))
                layouts.append(("".join(rng.choices("abc_1", k=rng.randint(1, 10))), axes,
                                rng.randint(0, 10) * len(axes),
                                rng.choice([50.0, 0.0, math.nan, 20.0])))
        frame, axes, n, fs = layouts[k % 4]
        raw = craft.block_cdr(frame, rng.randrange(2**31) * 10**9 + rng.randrange(10**9), fs,
                              [rng.uniform(-10, 10) for _ in range(n)], axes, rng.randrange(2**32),
                              big_endian=k % 4 == 3)  # one sensor writes big-endian XCDR1
        if k % 3 == 0:
            data = bytearray(raw)
            for _ in range(rng.randint(1, 2)):
                at = rng.randrange(len(data))
                data[at] ^= 1 << rng.randrange(8)
            raw = bytes(data)
        elif k % 7 == 0:
            raw = _mutate(rng, raw)
        elif k % 500 >= 4:
            fast += cache.key(raw) in cache._layouts
        try:
            want = decode_acceleration_block(raw)
        except CdrError as exc:
            with pytest.raises(CdrError, match=re.escape(str(exc))):
                cache.decode(raw)
            continue
        got = cache.decode(raw)
        assert (got.frame_id, got.stamp_ns, got.sequence, got.axis_names) == (
            want.frame_id, want.stamp_ns, want.sequence, want.axis_names)
        assert np.float64(got.sample_rate_hz).tobytes() == np.float64(want.sample_rate_hz).tobytes()
        assert got.samples.shape == want.samples.shape and got.samples.dtype == want.samples.dtype
        assert np.array_equal(got.samples, want.samples, equal_nan=True)
    assert fast >= 0.95 * (SWEEP // 2) * (2 / 3) * (6 / 7)
