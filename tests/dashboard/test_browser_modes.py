"""The dashboard in Chromium (issue 23): a page opened while other clients hold every event
stream still gets live updates.

One in-process server and one browser for the module. The model is fed as the node publishes:
twelve tracks of which one is locked VIV (V8 0.328 Hz, near its closure amplitude 0.04/f), one is
motion the bridge model does not have (1.20 Hz, onset) and ten are quiet peaks (one with a
contradicting shape, MAC 0.51). Oracles: the bridge file's names and frequencies, the closure
amplitude 0.04/f (JTG/T 3360-01), the stamps given, and timefmt for the page's times (itself
tested against calendar.timegm and the zones' published rules in tests/test_timefmt.py).
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from _browser import chromium, hold_stream, panel, wait_for
from test_model import T0, adv, mode, state

from vivride_ros.dashboard.model import DashboardModel
from vivride_ros.dashboard.server import MAX_SSE_CLIENTS, MAX_SSE_PER_PEER, DashboardServer
from vivride_ros.dashboard.views import advisory_view, state_view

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


def _open(browser: Any, url: str, ready: str) -> Any:
    page = browser.new_page()
    page.goto(url)
    assert wait_for(page, ready, 20), page.evaluate("document.body.dataset.conn")
    return page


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
