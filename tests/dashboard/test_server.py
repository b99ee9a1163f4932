"""The dashboard's HTTP side without a browser: read-only JSON API, SSE, assets, binding, CLI errors.

Oracle for the API: the model's own snapshot of data put in by the test; for the events: what the
test adds after connecting."""

from __future__ import annotations

import http.client
import json
import socket
import threading
import time
from collections.abc import Iterator

import pytest
from test_model import T0, adv, mode, state

from conftest import ROOT, run, vivride_cmd
from vivride_ros.cli import build_parser
from vivride_ros.dashboard.model import DashboardModel
from vivride_ros.dashboard.server import CSP, DashboardServer, plot_library_missing
from vivride_ros.dashboard.views import advisory_view, state_view


@pytest.fixture
def served() -> Iterator[tuple[DashboardModel, DashboardServer]]:
    model = DashboardModel(["/bridge_a"])
    model.add_advisory("/bridge_a", advisory_view(adv(T0, 1, 45, 80, "keep 45-80")))
    model.add_state("/bridge_a", state_view(state(T0, [mode(1, 0.1)])))
    server = DashboardServer(model, "127.0.0.1", 0).start()
    try:
        yield model, server
    finally:
        server.close()


def _get(server: DashboardServer, path: str, method: str = "GET") -> tuple[int, dict[str, str], bytes]:
    host, port = server.httpd.server_address[:2]
    c = http.client.HTTPConnection(host, port, timeout=10)
    c.request(method, path)
    r = c.getresponse()
    body = r.read()
    c.close()
    return r.status, {k.lower(): v for k, v in r.getheaders()}, body


def test_api_state_is_the_models_snapshot_as_strict_json(served) -> None:
    model, server = served
    status, headers, body = _get(server, "/api/state")
    assert status == 200 and headers["content-type"].startswith("application/json")
    got = json.loads(body)
    want = model.snapshot()
    for key in ("server_time_s", "server"):  # (the server's counters move with every request)
        got.pop(key), want.pop(key)
    got["bridges"][0]["link"].pop("silent_s"), want["bridges"][0]["link"].pop("silent_s")
    assert got == json.loads(json.dumps(want))
    b = got["bridges"][0]
    assert b["ns"] == "/bridge_a" and b["advisory"]["level_name"] == "SPEED_LIMIT"
    assert b["advisory"]["min_speed_kmh"] == 45 and b["state"]["modes"][0]["amplitude_m"] == 0.1
    status, _, body = _get(server, "/api/history?ns=/bridge_a")
    assert status == 200 and json.loads(body)["rows"][0]["modes"]["b7"]["a"] == 0.1
    assert _get(server, "/api/history?ns=/nope")[0] == 404
    assert _get(server, "/api/state?t=nan")[0] == 400


@pytest.mark.parametrize("method", ["POST", "PUT", "DELETE", "PATCH"])
def test_it_is_read_only(served, method: str) -> None:
    status, headers, _ = _get(served[1], "/api/state", method)
    assert status == 405 and headers["allow"] == "GET, HEAD"


def test_only_the_shipped_assets_are_served_with_a_strict_content_security_policy(served) -> None:
    server = served[1]
    status, headers, body = _get(server, "/")
    assert status == 200 and b"/static/app.js" in body
    assert headers["content-security-policy"] == CSP and "script-src 'self'" in CSP
    assert "'unsafe-inline'" not in CSP
    status, headers, body = _get(server, "/static/app.js")
    assert status == 200 and headers["content-type"].startswith("text/javascript")
    for sink in (b"innerHTML", b"outerHTML", b"insertAdjacentHTML", b"document.write", b"eval("):
        assert sink not in body, sink  # data goes in through textContent only
    for path in ("/static/../server.py", "/static/%2e%2e/server.py", "/static/vendor.json", "/etc/passwd",
                 "/static/../../../../etc/passwd"):
        assert _get(server, path)[0] == 404, path
    assert plot_library_missing() is None, plot_library_missing()  # set-up vendored uPlot
    status, _, body = _get(server, "/static/uPlot.iife.min.js")
    assert status == 200 and b"uPlot" in body


def test_event_stream_sends_a_snapshot_then_every_change(served) -> None:
    model, server = served
    host, port = server.httpd.server_address[:2]
    sock = socket.create_connection((host, port), timeout=10)
    sock.sendall(b"GET /api/events HTTP/1.1\r\nHost: x\r\n\r\n")
    buf = b""
    events: list[tuple[str, dict]] = []

    def read_until(pred, timeout: float = 10.0) -> None:
        nonlocal buf
        end = time.monotonic() + timeout
        while time.monotonic() < end and not pred():
            buf += sock.recv(65536)
            while b"\n\n" in buf:
                block, buf = buf.split(b"\n\n", 1)
                lines = block.decode().splitlines()
                name = next((ln[7:] for ln in lines if ln.startswith("event: ")), None)
                data = next((ln[6:] for ln in lines if ln.startswith("data: ")), None)
                if name and data:
                    events.append((name, json.loads(data)))

    read_until(lambda: any(n == "snapshot" for n, _ in events))
    snap = next(d for n, d in events if n == "snapshot")
    assert snap["state"]["bridges"][0]["advisory"]["level_name"] == "SPEED_LIMIT"
    assert snap["history"][0]["rows"][0]["modes"]["b7"]["a"] == 0.1
    threading.Timer(0.2, lambda: (model.add_advisory("/bridge_a", advisory_view(adv(T0 + 5, 2, reason="closed"))),
                                  model.add_state("/bridge_a", state_view(state(T0 + 5, [mode(1, 0.2)]))))).start()
    read_until(lambda: any(n == "state" and d["bridges"][0]["advisory"]["level_name"] == "CLOSURE" for n, d in events)
               and any(n == "rows" for n, _ in events))
    sock.close()
    rows = [d for n, d in events if n == "rows"]
    assert rows and rows[-1]["rows"][-1]["modes"]["b7"]["a"] == 0.2 and rows[-1]["ns"] == "/bridge_a"


@pytest.mark.beside  # (judges nothing against the wall clock)
def test_it_binds_to_loopback_by_default() -> None:
    args = build_parser().parse_args(["dashboard"])
    assert args.bind == "127.0.0.1" and args.port == 8080 and args.ns is None
    server = DashboardServer(DashboardModel([""]), args.bind, 0)
    try:
        assert server.httpd.server_address[0] == "127.0.0.1"
    finally:
        server.close()
    assert build_parser().parse_args(["dashboard", "--ns", "/a", "/b", "--ns", "/c"]).ns == ["/a", "/b", "/c"]


@pytest.mark.beside  # (judges nothing against the wall clock)
@pytest.mark.parametrize(("argv", "needle"), [
    (["--ns", "bad ns!"], "not a ROS namespace"),
    (["--port", "70000"], "0..65535"),
    (["--bag", "/nonexistent/x.mcap"], "no such file"),
    (["--bag", str(ROOT / "bags" / "single_mode_lockin.mcap")], "no vivride advisory or VIV-state topic"),
])
def test_bad_arguments_exit_2_with_a_message_not_a_traceback(argv: list[str], needle: str) -> None:
    res = run(vivride_cmd("dashboard", "--port", "0", *argv), timeout=60)
    assert res.returncode == 2, res.stdout + res.stderr
    assert needle in res.stderr and "Traceback" not in res.stderr


@pytest.mark.beside  # (judges nothing against the wall clock)
def test_a_port_in_use_is_refused_by_name() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        res = run(vivride_cmd("dashboard", "--port", str(port), "--bag", str(ROOT / "bags" / "none.mcap")), timeout=60)
        assert res.returncode == 2  # bag checked first
        model = DashboardModel([""])
        with pytest.raises(OSError):
            DashboardServer(model, "127.0.0.1", port)


# -- the live stream cannot be taken (issue 23) -----------------------------------------------------
def test_stream_slots_are_fair_shares_per_peer_address() -> None:
    """Max-min fairness (the oracle): one address holds at most per_peer; when all are taken, a
    newcomer takes the oldest stream of the address holding the most, while that holds more than
    the newcomer would; then it is refused."""
    from vivride_ros.dashboard.server import StreamSlots

    slots = StreamSlots(total=8, per_peer=4)
    mine = [slots.acquire("10.0.0.1") for _ in range(4)]
    assert all(mine) and slots.acquire("10.0.0.1") is None          # at most its share
    theirs = [slots.acquire("10.0.0.2") for _ in range(4)]
    assert all(theirs) and len(slots) == 8
    newcomer = slots.acquire("10.0.0.3")                             # full: it takes the oldest
    assert newcomer is not None and mine[0].taken.is_set() and slots.held("10.0.0.1") == 3
    second = slots.acquire("10.0.0.3")
    assert second is not None and theirs[0].taken.is_set()           # now from the other richest
    assert slots.acquire("10.0.0.3") is None                          # 3, 3, 2: no one richer by 2
    assert (slots.refused, slots.taken) == (2, 2)
    slots.release(newcomer)
    assert slots.acquire("10.0.0.4") is not None and len(slots) == 8


def _served(**limits: float) -> DashboardServer:
    model = DashboardModel(["/bridge_a"])
    model.add_advisory("/bridge_a", advisory_view(adv(T0, 1, 45, 80, "keep 45-80")))
    server = DashboardServer(model, "127.0.0.1", 0)
    for name, value in limits.items():
        setattr(server.httpd, name, value)
    return server.start()


def test_idle_and_stalled_clients_time_out_and_free_their_slot() -> None:
    server = _served(socket_timeout_s=0.5, sse_send_buffer_bytes=4096, max_connections=6)
    model, httpd = server.httpd.model, server.httpd
    host, port = httpd.server_address[:2]
    try:
        # an idle connection (no request) is closed after the timeout
        idle = socket.create_connection((host, port), timeout=10)
        t0 = time.monotonic()
        assert idle.recv(1) == b"" and time.monotonic() - t0 < 5
        # ... and so is one that trickles its request in, a byte every 0.2 s (each read is quick)
        before = httpd.requests_timed_out
        slow = socket.create_connection((host, port), timeout=10)
        slow.sendall(b"GET /api/state HTTP/1.1\r\n")
        t0, cut = time.monotonic(), False
        while time.monotonic() - t0 < 5 and not cut:
            try:
                slow.sendall(b"X")
                time.sleep(0.2)
            except OSError:
                cut = True
        assert cut and httpd.requests_timed_out == before + 1 and time.monotonic() - t0 < 3
        slow.close()
        # a client that asks for the stream and stops reading: once its buffers are full, the
        # write times out and its slot is free again
        stalled = socket.socket()
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stalled.settimeout(10)
        stalled.connect((host, port))
        stalled.sendall(b"GET /api/events HTTP/1.1\r\nHost: x\r\n\r\n")
        end = time.monotonic() + 15
        k = 0
        while httpd.stream_timeouts == 0 and time.monotonic() < end:
            k += 1  # big state events: 200 events of 1000 characters
            model.add_advisory("/bridge_a", advisory_view(adv(T0 + k, 1 + k % 2, 45, 80, "x" * 1000)))
            time.sleep(0.02)
        assert httpd.stream_timeouts == 1 and len(httpd.sse_slots) == 0
        stalled.close()
        # beyond max_connections, a connection is closed at once (and counted)
        held = [socket.create_connection((host, port), timeout=10) for _ in range(6)]
        time.sleep(0.2)
        extra = socket.create_connection((host, port), timeout=10)
        assert extra.recv(1) == b"" and httpd.refused_connections >= 1
        for s in held + [extra]:
            s.close()
        time.sleep(0.7)  # the held ones time out; the server answers again
        status, _, body = _get(server, "/api/state")
        assert status == 200 and json.loads(body)["server"]["streams_timed_out"] == 1
    finally:
        server.close()
