"""The dashboard's trend history is bounded and decimated, and decimation never hides an event.

Oracle: the raw input series, reduced independently with numpy (per-bucket maxima and minima)."""

from __future__ import annotations

import numpy as np
import pytest

from vivride_ros.dashboard.history import TrendHistory, merge_rows

HOUR, DAY = 3600.0, 86400.0


def _row(t: float, a: float, f: float = 0.328, tc: float | None = None, lv: int = 0,
         st: int = 2, stale: bool = False) -> dict:
    return {"t": t, "lv": lv, "viv": a > 0.03, "stale": stale, "ok": 4, "ac": 0.04 / f,
            "modes": {"1": {"a": a, "s": 0.01, "f": f, "c": 0.04 / f, "cn": False, "k": None,
                            "an": None, "tc": tc, "tk": None, "st": st}}}


def test_a_day_and_more_of_default_updates_is_bounded_full_res_recently_and_an_envelope_before() -> None:
    step = 5.0  # the node's default update_period_s
    t = np.arange(0.0, DAY + 2 * HOUR, step)
    rng = np.random.default_rng(1)
    amp = 0.02 + 0.01 * rng.random(t.size)
    spike_i = int(round(7 * HOUR / step))           # one 5 s burst to 0.4 m, 19 h before the end
    amp[spike_i] = 0.4
    freq = 0.3 + 0.05 * rng.random(t.size)
    tc = np.where(rng.random(t.size) < 0.1, 100 + 1000 * rng.random(t.size), np.nan)
    h = TrendHistory(full_res_s=HOUR, bucket_s=60.0, span_s=DAY, max_full_rows=2000)
    for i in range(t.size):
        h.append(_row(float(t[i]), float(amp[i]), float(freq[i]), None if np.isnan(tc[i]) else float(tc[i])))
        if i % 997 == 0:
            assert len(h) <= h.max_rows
    rows = h.rows()
    assert len(rows) <= h.max_rows == 2000 + 1440 + 1
    assert len(rows) < t.size / 5  # really decimated: 26 h at 5 s would be 18 720 rows
    last = t[-1]
    # The last hour at full resolution: exactly the inputs.
    recent = [r for r in rows if r["t"] >= last - HOUR]
    assert [r["t"] for r in recent] == list(t[t >= last - HOUR])
    # Older: one row per 60 s bucket within the last day, each the envelope of its inputs.
    older = [r for r in rows if r["t"] < last - HOUR]
    assert older[0]["t"] >= last - DAY - 60.0
    for r in older:
        b0 = np.floor(r["t"] / 60.0) * 60.0
        sel = (t >= b0) & (t < b0 + 60.0) & (t < last - HOUR)
        assert r["n"] == int(sel.sum())
        p = r["modes"]["1"]
        assert p["a"] == pytest.approx(amp[sel].max())
        assert p["f"] == pytest.approx(freq[sel][np.argmax(amp[sel])])  # the peak's own frequency
        want_tc = np.nanmin(tc[sel]) if np.isfinite(tc[sel]).any() else None
        assert p["tc"] == (pytest.approx(want_tc) if want_tc is not None else None)
    # The burst survives decimation: the largest amplitude of the kept span is the input's.
    kept = t >= older[0]["t"]
    assert max(r["modes"]["1"]["a"] for r in rows) == pytest.approx(amp[kept].max()) == 0.4


def test_a_flood_of_updates_cannot_grow_it_past_its_bound() -> None:
    h = TrendHistory(full_res_s=HOUR, bucket_s=60.0, span_s=DAY, max_full_rows=2000)
    for i in range(60_000):  # 100 ms updates: 30x the full-resolution cap within the hour
        h.append(_row(i * 0.1, 0.01 + (i % 7) * 1e-3))
    assert len(h) <= h.max_rows
    assert len(h.rows()) == len(h)


def test_review_history_is_capped_by_count() -> None:
    h = TrendHistory(full_res_s=float("inf"), span_s=float("inf"), max_full_rows=100)
    for i in range(1000):
        h.append(_row(i * 5.0, 0.01))
    assert len(h) <= 100 and h.max_rows == 100
    assert h.last_t == 999 * 5.0


def test_merging_keeps_the_most_restrictive_of_everything() -> None:
    a = _row(0.0, 0.10, f=0.30, tc=500.0, lv=1, st=1)
    b = _row(5.0, 0.20, f=0.33, tc=900.0, lv=2, st=3, stale=True)
    a["modes"]["1"]["c"], b["modes"]["1"]["c"] = 0.12, 0.13
    a["modes"]["1"]["hot"], b["modes"]["1"]["hot"] = True, False
    a["seq"], b["seq"] = 1, 2
    m = merge_rows(a, b)
    p = m["modes"]["1"]
    assert p["a"] == 0.20 and p["f"] == 0.33          # the larger amplitude with its own frequency
    assert p["c"] == 0.12 and p["tc"] == 500.0        # the smaller limit, the more urgent forecast
    assert p["st"] == 1                                # ONSET is more severe than DECAYING
    assert p["hot"] is True                            # it mattered in one of them: it is drawn
    assert m["lv"] == 2 and m["stale"] is True and m["t"] == 0.0 and m["n"] == 2


def test_rows_since_tells_a_client_that_fell_behind_to_refetch() -> None:
    h = TrendHistory(full_res_s=10.0, bucket_s=5.0, span_s=100.0, max_full_rows=100)
    for i in range(5):
        h.append(_row(float(i), 0.01))
    assert [r["seq"] for r in h.rows_since(2)] == [3, 4, 5]
    assert h.rows_since(5) == []
    for i in range(5, 40):
        h.append(_row(float(i), 0.01))
    assert h.rows_since(2) is None  # rows 3.. were merged into buckets meanwhile
    epoch = h.epoch
    h.clear()
    assert h.epoch == epoch + 1 and len(h) == 0
