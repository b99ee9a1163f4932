"""The dashboard in Chromium (issue 23): it speaks in bridge modes, its times are ISO 8601 in the
chosen zone (the page's JavaScript gives what vivride_ros.timefmt gives), "in force for" counts,
and a page opened while other clients hold every event stream still gets live updates.

One in-process server and one browser for the module. The model is fed as the node publishes:
twelve tracks of which one is locked VIV (V8 0.328 Hz, near its closure amplitude 0.04/f), one is
motion the bridge model does not have (1.20 Hz, onset) and ten are quiet peaks (one with a
contradicting shape, MAC 0.51). Oracles: the bridge file's names and frequencies, the closure
amplitude 0.04/f (JTG/T 3360-01), the stamps given, and timefmt for the page's times (itself
tested against calendar.timegm and the zones' published rules in tests/test_timefmt.py).
"""

from __future__ import annotations

import calendar
import re
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from _browser import chromium, hold_stream, panel, wait_for
from test_model import T0, adv, mode, state

from vivride_ros.dashboard.model import DashboardModel
from vivride_ros.dashboard.server import MAX_SSE_CLIENTS, MAX_SSE_PER_PEER, DashboardServer
from vivride_ros.dashboard.views import MAX_MODES, advisory_view, state_view
from vivride_ros.timefmt import iso_time

NS = "/bridge_m"
SEL = panel(NS)
#: (bridge_mode_index, name, frequency) of config/bridge.yaml: the quiet peaks and the VIV mode
QUIET = [(0, "V1", 0.082), (1, "V2", 0.103), (2, "V3", 0.121), (3, "V4", 0.178), (4, "V5", 0.197),
         (5, "V6", 0.233), (6, "V7", 0.276), (8, "V9", 0.381), (9, "V10", 0.496), (10, "V11", 0.557)]
V8 = (7, "V8", 0.328)
SINCE = T0 + 100.0


def _modes(k: int) -> list[Any]:
    def bm(track: int, a: float, where: tuple[int, str, float], f: float, st: int, **extra: Any) -> Any:
        m = mode(track, a, f=f, bridge_mode_name=where[1], bridge_mode_frequency_hz=where[2],
                 closure_amplitude_m=0.04 / f, **extra)
        m.bridge_mode_index, m.state = where[0], st
        return m

    out = [bm(36, 0.02 + 0.0015 * k, V8, 0.328 + 1e-4 * (k % 3), 2, comfort_amplitude_m=0.08,
              shape_mac=0.97, shape_ok=True),
           bm(50, 0.03, (-1, "", float("nan")), 1.2, 1)]
    for i, where in enumerate(QUIET):
        shape = {"shape_mac": 0.51, "shape_ok": False} if where[1] == "V11" else {}
        out.append(bm(60 + i, 0.004 + 0.0002 * i, where, where[2], 0, **shape))
    return out


@pytest.fixture(scope="module")
def served() -> Iterator[tuple[DashboardModel, DashboardServer]]:
    model = DashboardModel([NS], time_zone="Europe/Oslo")
    model.add_advisory(NS, advisory_view(adv(SINCE, 1, 55, 80, "keep 55-80", since=SINCE)))
    for k in range(61):  # 5 min of VIV states; the advisory re-published with its decision's stamp
        model.add_state(NS, state_view(state(T0 + 5 * k, _modes(k))))
        if T0 + 5 * k > SINCE and k % 2 == 0:
            model.add_advisory(NS, advisory_view(adv(SINCE, 1, 55, 80, "keep 55-80", since=SINCE)))
    server = DashboardServer(model, "127.0.0.1", 0)
    server.httpd.socket_timeout_s = 60.0  # the idle streams below must hold for the whole test
    server.start()
    try:
        yield model, server
    finally:
        server.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chromium() as ctx:
        yield ctx


@pytest.fixture(scope="module")
def page(served, browser) -> Iterator[Any]:
    """One page load for the checks that only read (the trend, the table, the times)."""
    p = _open(browser, served[1].url, f"window.vivride.plots['{NS}'] && document.querySelector('{SEL} .modes td')")
    yield p
    p.close()


def _open(browser: Any, url: str, ready: str) -> Any:
    page = browser.new_page()
    page.goto(url)
    assert wait_for(page, ready, 20), page.evaluate("document.body.dataset.conn")
    return page


def test_the_trend_legend_and_lines_are_the_modes_that_matter(page) -> None:
    got = page.evaluate("""(sel) => {
            const u = window.vivride.plots['""" + NS + """'].amp;
            const rows = [...document.querySelectorAll(sel + ' .modes tr')].slice(1)
                .map(tr => [...tr.querySelectorAll('td')].map(td => td.textContent));
            return {labels: u.series.map(s => s.label), data: u.data.slice(1),
                    freq: window.vivride.plots['""" + NS + """'].freq.series.map(s => s.label),
                    note: document.querySelector(sel + ' .trend-note').textContent, rows: rows,
                    since: document.querySelector(sel + ' .since').textContent,
                    ticks: u.axes[0]._values, xlabel: u.axes[0].label}; }""", SEL)
    # the legend: the VIV mode and the unmodelled motion, each with its own closure (and comfort) line
    assert got["labels"] == ["time (Europe/Oslo)",
                             "V8 0.328 Hz A (m)", "V8 0.328 Hz closure amplitude (m)", "V8 0.328 Hz comfort amplitude (m)",
                             "unmodelled 1.20 Hz A (m)", "unmodelled 1.20 Hz closure amplitude (m)"]
    assert got["freq"][1:] == ["V8 0.328 Hz f (Hz)", "unmodelled 1.20 Hz f (Hz)"]
    assert f"{MAX_MODES - 2} other mode(s)" in got["note"]  # (the views keep the MAX_MODES largest)
    v8_a, v8_c, v8_k, u_a, u_c = got["data"]
    assert max(v8_a) == pytest.approx(0.02 + 0.0015 * 60)
    # each closure line is its own mode's 0.04/f at its tracked frequency: it cannot jump between modes
    assert all(c == pytest.approx(0.04 / 0.328, rel=1e-3) for c in v8_c)
    assert all(c == pytest.approx(0.04 / 1.2) for c in u_c) and set(v8_k) == {0.08}
    # the table: bridge-mode names; the shape check only where it means something
    cells = {r[0]: r for r in got["rows"]}
    assert cells["V8 0.328 Hz (governing)"][8] == "0.97"
    assert cells["V11 0.557 Hz"][8] == "—"  # a quiet peak: no "0.51 (mismatch)"
    assert cells["unmodelled 1.20 Hz"][1] == "onset"
    # "in force since / for": since the decision, to the newest state (T0 + 300 s), in the zone
    assert got["since"] == f"In force since {iso_time(SINCE, 'Europe/Oslo')} (for 3 min 20 s)"
    assert got["since"] == "In force since 2026-01-01T01:01:40+01:00 (for 3 min 20 s)"
    # the time axis: ISO 8601 date and time of day in the zone, the zone in its label; no "am"/"1/1/26"
    assert got["xlabel"] == "time (Europe/Oslo)"
    assert got["ticks"] and all(re.fullmatch(r"\d\d:\d\d(:\d\d)?(\n\d{4}-\d\d-\d\d)?", t) for t in got["ticks"])
    assert got["ticks"][0].endswith("\n2026-01-01") and got["ticks"][0].startswith("01:0")


def test_the_page_formats_times_as_timefmt_does(page) -> None:
    utc = lambda *ymdhms: calendar.timegm((*ymdhms, 0, 0, 0))  # noqa: E731
    times = [utc(2026, 1, 1, 0, 4, 43) + 0.789, utc(2026, 3, 29, 0, 59, 59), utc(2026, 3, 29, 1, 0, 0),
             utc(2026, 10, 25, 0, 59, 59), utc(2026, 10, 25, 1, 0, 0), utc(2026, 7, 1, 0, 0, 0),
             utc(1960, 2, 29, 23, 59, 59), utc(2038, 1, 19, 3, 14, 8), 12.25, -3.99, 1e20, None]
    zones = ["UTC", "Europe/Oslo", "Europe/London", "America/St_Johns", "Asia/Kolkata", "Pacific/Chatham",
             "America/Los_Angeles"]
    got = page.evaluate("""([ts, zs]) => zs.map(z => [0, 1, 3].map(d => ts.map(t => window.vivride.isoTime(t, z, d))))""",
                        [times, zones])
    want = [[[iso_time(t, z, d) for t in times] for d in (0, 1, 3)] for z in zones]
    assert got == want


def _level_shown(page: Any) -> str | None:
    return page.evaluate(f"document.querySelector('{SEL}').dataset.level")


def test_a_page_gets_live_updates_while_idle_connections_hold_every_stream(served, browser) -> None:
    model, server = served
    httpd = server.httpd
    port = httpd.server_address[1]
    held: list[socket.socket] = []
    try:
        # Four other addresses take every stream (their fair share each) and never read.
        for i in range(MAX_SSE_CLIENTS):
            held.append(hold_stream(f"127.0.0.{2 + i // MAX_SSE_PER_PEER}", port))
        assert wait_for_count(lambda: len(httpd.sse_slots) == MAX_SSE_CLIENTS)
        # A control-room page from another address takes the oldest stream of one of them.
        page = _open(browser, server.url, "document.body.dataset.conn === 'open'")
        assert httpd.sse_slots.taken == 1 and _level_shown(page) == "SPEED_LIMIT", httpd.stats()
        t_push = time.monotonic()
        model.add_advisory(NS, advisory_view(adv(T0 + 305, 2, reason="closure", since=T0 + 305)))
        assert wait_for(page, f"document.querySelector('{SEL}').dataset.level === 'CLOSURE'", 5)
        lag_stream = time.monotonic() - t_push
        # Its own address holds its share too: a second page is refused the stream, says so, and
        # polls /api/state; it still follows the advisory.
        for _ in range(MAX_SSE_PER_PEER):
            held.append(hold_stream("127.0.0.1", port))
        time.sleep(0.3)
        refused = httpd.sse_slots.refused
        page2 = _open(browser, server.url, "document.body.dataset.conn === 'polling'")
        conn = page2.evaluate("document.getElementById('conn').textContent")
        assert httpd.sse_slots.refused > refused and "live by polling" in conn and "event streams are taken" in conn
        assert page2.evaluate("document.querySelector('#banner').hidden")  # not "connection lost"
        t_push = time.monotonic()
        model.add_advisory(NS, advisory_view(adv(T0 + 310, 1, 60, 80, "keep 60-80", since=T0 + 310)))
        assert wait_for(page2, f"document.querySelector('{SEL}').dataset.level === 'SPEED_LIMIT'", 5)
        lag_poll = time.monotonic() - t_push
        assert wait_for(page, f"document.querySelector('{SEL}').dataset.level === 'SPEED_LIMIT'", 5)
        alerts = page2.evaluate("window.vivride.alerts.raised")
        page.close()
        page2.close()
    finally:
        for s in held:
            s.close()
    assert lag_stream < 1.5 and lag_poll < 2.5, (lag_stream, lag_poll)
    assert alerts == 0  # a refused stream is not a lost connection: no alarm
    print(f"live update: {lag_stream:.2f} s by the stream taken over, {lag_poll:.2f} s by polling")


def wait_for_count(done: Any, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and not done():
        time.sleep(0.05)
    return bool(done())
