"""Can the dashboard's live stream be taken? (issue 23, item 11), measured in one run.

Two servers side by side in this process, each with a live-like model (one bridge, 12 modes, an
hour of 5 s trend rows, a new VIV state every second):

* ``before``: the limits as they were (16 streams, no per-address share, no socket timeout);
* ``after``: the shipped limits (vivride_ros/dashboard/server.py: per-address share, timeouts).

For each, sixteen connections from 127.0.0.1 ask for the event stream and never read (the issue's
attack), and a client from the same address asks for the stream every 30 ms for ``--seconds``
(a control-room browser's retries, faster). Printed per server: its answers (refused / streams
got), when it first got a stream, how many of the held streams the server dropped and when (a
client that stops reading is cut once its buffers are full and a write times out), and how many
/api/state polls (the page's fallback) answered. Then the same with the held streams coming from
four other addresses (127.0.0.2-5): how long a page from 127.0.0.1 waits for a stream.

    .venv/bin/python bench/bench_dashboard_streams.py [--seconds 60]
"""

from __future__ import annotations

import argparse
import http.client
import socket
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "dashboard"))

from _browser import hold_stream  # noqa: E402
from test_model import T0, adv, mode, state  # noqa: E402

from vivride_ros.dashboard import server as srv  # noqa: E402
from vivride_ros.dashboard.model import DashboardModel  # noqa: E402
from vivride_ros.dashboard.views import advisory_view, state_view  # noqa: E402

NS = "/bridge_a"


def live_model(rows: int = 720) -> DashboardModel:
    model = DashboardModel([NS])
    model.add_advisory(NS, advisory_view(adv(T0, 1, 55, 80, "VIV 0.328 Hz: keep 55-80 km/h")))
    for k in range(rows):
        model.add_state(NS, state_view(state(T0 + 5 * k, [mode(i, 0.01 + 0.001 * i, f=0.1 + 0.04 * i)
                                                         for i in range(12)])))
    return model


class FirstComeSlots(srv.StreamSlots):
    """The slots as they were: a semaphore of 16, first come first served, no takeover."""

    def acquire(self, peer: str, sock: socket.socket | None = None) -> srv.Stream | None:
        with self._lock:
            if len(self._streams) >= self.total:
                self.refused += 1
                return None
            stream = srv.Stream(peer, sock)
            self._streams.append(stream)
            return stream


def start(model: DashboardModel, before: bool) -> srv.DashboardServer:
    server = srv.DashboardServer(model, "127.0.0.1", 0)
    if before:
        server.httpd.sse_slots = FirstComeSlots(srv.MAX_SSE_CLIENTS, srv.MAX_SSE_CLIENTS)
        server.httpd.socket_timeout_s = None
        server.httpd.sse_send_buffer_bytes = 1 << 22
        server.httpd.max_connections = 1 << 20
    return server.start()


def feeder(model: DashboardModel, stop: threading.Event) -> None:
    k = 1000
    while not stop.wait(1.0):
        k += 1
        model.add_state(NS, state_view(state(T0 + 5 * k, [mode(i, 0.01 + 0.001 * i, f=0.1 + 0.04 * i)
                                                         for i in range(12)])))


def try_stream(port: int, src: str = "127.0.0.1") -> bool:
    """One EventSource-like attempt: True when the server answered 200 with an event."""
    s = socket.socket()
    s.settimeout(5)
    try:
        s.bind((src, 0))
        s.connect(("127.0.0.1", port))
        s.sendall(b"GET /api/events HTTP/1.1\r\nHost: x\r\n\r\n")
        head = s.recv(64)
        return head.startswith(b"HTTP/1.0 200") or head.startswith(b"HTTP/1.1 200")
    except OSError:
        return False
    finally:
        s.close()


def poll_ok(port: int) -> bool:
    try:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        c.request("GET", "/api/state")
        ok = c.getresponse().status == 200
        c.close()
        return ok
    except OSError:
        return False


def run_same_address(before: bool, seconds: float, rows: int) -> dict:
    model = live_model(rows)
    server = start(model, before)
    port = server.httpd.server_address[1]
    stop = threading.Event()
    threading.Thread(target=feeder, args=(model, stop), daemon=True).start()
    held = [hold_stream("127.0.0.1", port) for _ in range(16)]
    time.sleep(0.5)
    t0 = time.monotonic()
    res = {"refused": 0, "got": 0, "first_s": None, "polls": 0, "polls_ok": 0, "dropped": [], "max_held": 0}
    base_timeouts = 0
    while time.monotonic() - t0 < seconds:
        res["max_held"] = max(res["max_held"], len(server.httpd.sse_slots))
        if try_stream(port):
            res["got"] += 1
            res["first_s"] = res["first_s"] if res["first_s"] is not None else time.monotonic() - t0
        else:
            res["refused"] += 1
            res["polls"] += 1
            res["polls_ok"] += poll_ok(port)
        while server.httpd.stream_timeouts > base_timeouts:
            base_timeouts += 1
            res["dropped"].append(time.monotonic() - t0)
        time.sleep(0.03)
    res["held_at_end"] = len(server.httpd.sse_slots)
    stop.set()
    for s in held:
        s.close()
    server.close()
    return res


def run_other_addresses(before: bool) -> float | None:
    """Seconds until a stream for 127.0.0.1 while four other addresses hold 16 (None: none in 10 s)."""
    model = live_model()
    server = start(model, before)
    port = server.httpd.server_address[1]
    held = [hold_stream(f"127.0.0.{2 + i // 4}", port) for i in range(16)]
    time.sleep(0.5)
    t0 = time.monotonic()
    got = None
    while time.monotonic() - t0 < 10:
        if try_stream(port):
            got = time.monotonic() - t0
            break
        time.sleep(0.03)
    for s in held:
        s.close()
    server.close()
    return got


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    print(f"limits after: {srv.MAX_SSE_CLIENTS} streams, {srv.MAX_SSE_PER_PEER} per address, "
          f"socket timeout {srv.SOCKET_TIMEOUT_S:g} s, stream send buffer {srv.SSE_SEND_BUFFER_BYTES} B, "
          f"{srv.MAX_CONNECTIONS} connections")
    print(f"\n16 idle streams from 127.0.0.1, a client there retrying every 30 ms for {args.seconds:g} s")
    print("(an hour of trend rows: a large first snapshot; one row: only the 1 s heartbeats fill the buffers)")
    print(f"{'':16} {'refused':>8} {'streams':>8} {'first (s)':>10} {'polls ok':>10} {'held max':>9} "
          f"{'held end':>9}  dropped idle streams at (s)")
    for rows in (720, 1):
        for before in (True, False):
            r = run_same_address(before, args.seconds, rows)
            first = "never" if r["first_s"] is None else f"{r['first_s']:.1f}"
            drops = ", ".join(f"{t:.0f}" for t in r["dropped"][:16]) or "none"
            name = f"{'before' if before else 'after'}, {rows} row{'s' if rows > 1 else ''}"
            print(f"{name:16} {r['refused']:>8} {r['got']:>8} {first:>10} "
                  f"{r['polls_ok']:>4}/{r['polls']:<5} {r['max_held']:>9} {r['held_at_end']:>9}  {drops}")
    print("\n16 idle streams from 127.0.0.2-5 (4 each), a page from 127.0.0.1:")
    for before in (True, False):
        t = run_other_addresses(before)
        print(f"{'before' if before else 'after':8} stream after: {'never (10 s)' if t is None else f'{t:.2f} s'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
