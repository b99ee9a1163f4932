"""The dashboard's HTTP server (stdlib ``http.server``): the page, a read-only JSON API and SSE.

Routes (GET and HEAD only; every other method is answered 405 — the dashboard is read-only, the
override stays on the node's ROS service and CLI):

* ``/``                      the page (``static/index.html``)
* ``/static/<file>``         the page's assets, a fixed list shipped inside the package (no CDN)
* ``/api/state[?t=S]``       everything the page shows, as JSON (review mode: at time S)
* ``/api/history?ns=NS``     the trend rows of one namespace
* ``/api/events``            Server-Sent Events: ``snapshot`` (state + every history) on connect,
                             then ``state`` on every change (at most 10 a second, and at least
                             every :data:`HEARTBEAT_S` as a heartbeat), ``rows`` with new trend
                             rows, ``history`` when a client must replace its rows.

Binds to 127.0.0.1 unless told otherwise. Responses carry a strict Content-Security-Policy
(scripts only from this server), so even a string that escaped escaping could not run.

Nobody can take the live view away (README: the dashboard, "Limits"):

* every connection has :data:`SOCKET_TIMEOUT_S` to send its whole request (however slowly it
  trickles in), and every write to it must complete within that time: an idle or slow
  connection, or an event stream whose client stopped reading (its kernel buffers full: the
  stream's send buffer is :data:`SSE_SEND_BUFFER_BYTES`), is closed and its slot freed;
* at most :data:`MAX_CONNECTIONS` connections are served at once (more are closed at once) and at
  most :data:`MAX_SSE_CLIENTS` event streams, of which one peer address holds at most
  :data:`MAX_SSE_PER_PEER`; when every stream is taken, a peer that holds fewer than the peer with
  the most takes that peer's oldest stream (:class:`StreamSlots`: max-min fair shares);
* a refused stream is answered 503, and the page then polls ``/api/state`` (and says so) until a
  stream is free again. Refusals, takeovers and timeouts are counted in ``/api/state``
  (``server``).
"""

from __future__ import annotations

import json
import math
import socket
import sys
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from ..timefmt import iso_time
from ..untrusted import printable
from .model import DashboardModel

STATIC_DIR = Path(__file__).resolve().parent / "static"
VENDOR_DIR = STATIC_DIR / "vendor"
#: The files the server hands out: URL name -> (file, content type). Nothing else is served.
ASSETS: dict[str, tuple[Path, str]] = {
    "app.js": (STATIC_DIR / "app.js", "text/javascript; charset=utf-8"),
    "app.css": (STATIC_DIR / "app.css", "text/css; charset=utf-8"),
    "uPlot.iife.min.js": (VENDOR_DIR / "uPlot.iife.min.js", "text/javascript; charset=utf-8"),
    "uPlot.min.css": (VENDOR_DIR / "uPlot.min.css", "text/css; charset=utf-8"),
    "uPlot.LICENSE": (VENDOR_DIR / "uPlot.LICENSE", "text/plain; charset=utf-8"),
}
INDEX = STATIC_DIR / "index.html"
CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
       "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
HEARTBEAT_S = 1.0
MIN_PUSH_INTERVAL_S = 0.1
#: Event streams served at once (one thread each).
MAX_SSE_CLIENTS = 16
#: Event streams one peer address may hold (a fair share: four or more peers always get one).
MAX_SSE_PER_PEER = 4
#: Connections served at once (streams included); more are closed without an answer.
MAX_CONNECTIONS = 64
#: Time a connection has to send its whole request, and every write to it to complete, s.
SOCKET_TIMEOUT_S = 10.0
#: Kernel send buffer of an event stream, bytes: what may wait for a client that stopped reading
#: (with its own receive buffer) before a write blocks and times out.
SSE_SEND_BUFFER_BYTES = 64 * 1024


class Stream:
    """One event stream's slot: its peer, when it started, and ``taken`` when another peer took it."""

    def __init__(self, peer: str, sock: socket.socket | None) -> None:
        self.peer = peer
        self.sock = sock
        self.started = time.monotonic()
        self.taken = threading.Event()


class StreamSlots:
    """The event-stream slots: at most ``total`` streams, at most ``per_peer`` per peer address.

    When every slot is taken, a peer holding ``c`` streams takes the oldest stream of the peer
    holding the most, if that peer holds more than ``c + 1`` (so shares only ever become more
    equal); else it is refused. A taken stream's socket is shut down, so its thread ends at once.
    Thread-safe; counts refusals and takeovers.
    """

    def __init__(self, total: int = MAX_SSE_CLIENTS, per_peer: int = MAX_SSE_PER_PEER) -> None:
        if not (total >= 1 and 1 <= per_peer <= total):
            raise ValueError("StreamSlots: total >= 1 and 1 <= per_peer <= total")
        self.total = total
        self.per_peer = per_peer
        self._streams: list[Stream] = []
        self._lock = threading.Lock()
        self.refused = 0
        self.taken = 0

    def __len__(self) -> int:
        return len(self._streams)

    def held(self, peer: str) -> int:
        with self._lock:
            return sum(1 for s in self._streams if s.peer == peer)

    def acquire(self, peer: str, sock: socket.socket | None = None) -> Stream | None:
        """A slot for ``peer`` (None: refused)."""
        with self._lock:
            counts: dict[str, int] = {}
            for st in self._streams:
                counts[st.peer] = counts.get(st.peer, 0) + 1
            mine = counts.get(peer, 0)
            if mine >= self.per_peer:
                self.refused += 1
                return None
            if len(self._streams) >= self.total:
                richest = max(counts, key=lambda p: counts[p])
                if counts[richest] <= mine + 1:
                    self.refused += 1
                    return None
                victim = min((st for st in self._streams if st.peer == richest), key=lambda st: st.started)
                self._streams.remove(victim)
                self.taken += 1
                victim.taken.set()
                if victim.sock is not None:
                    try:
                        victim.sock.shutdown(socket.SHUT_RDWR)
                    except OSError:
                        pass
            stream = Stream(peer, sock)
            self._streams.append(stream)
            return stream

    def release(self, stream: Stream) -> None:
        with self._lock:
            if stream in self._streams:
                self._streams.remove(stream)


def plot_library_missing() -> str | None:
    """Why the trend plots cannot be drawn (the vendored uPlot is absent), or None."""
    if (VENDOR_DIR / "uPlot.iife.min.js").is_file() and (VENDOR_DIR / "uPlot.min.css").is_file():
        return None
    return (f"the plotting library (uPlot) is not installed in {VENDOR_DIR}: run scripts/setup.sh "
            "with npm available (it vendors the pinned, integrity-checked package)")


class _Handler(BaseHTTPRequestHandler):
    server: DashboardHTTPServer
    server_version = "vivride-dashboard"
    sys_version = ""

    def setup(self) -> None:
        limit = self.server.socket_timeout_s
        self.timeout = limit  # every read and write
        super().setup()
        # ... and the whole request: a client trickling a byte at a time is cut too
        self._request_timer = threading.Timer(limit, self._request_too_slow) if limit else None
        if self._request_timer is not None:
            self._request_timer.daemon = True
            self._request_timer.start()

    def _request_too_slow(self) -> None:
        self.server.count("requests_timed_out")
        try:
            self.connection.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass

    def _request_read(self) -> None:
        if self._request_timer is not None:
            self._request_timer.cancel()

    def finish(self) -> None:
        self._request_read()
        super().finish()

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - quiet by default
        """--verbose: one line per request, its time as ISO 8601 (UTC), the client's text escaped."""
        if self.server.verbose:
            sys.stderr.write(f"{self.address_string()} - [{iso_time(time.time(), digits=3)}] "
                             f"{printable(format % args)}\n")

    # -- read-only: every method but GET/HEAD is refused ----------------------------------------
    def _refuse(self) -> None:
        self._request_read()
        self.send_response(HTTPStatus.METHOD_NOT_ALLOWED)
        self.send_header("Allow", "GET, HEAD")
        self.send_header("Content-Length", "0")
        self.end_headers()

    do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = do_TRACE = do_CONNECT = _refuse  # type: ignore[assignment]

    def do_HEAD(self) -> None:
        self._dispatch(head=True)

    def do_GET(self) -> None:
        self._dispatch(head=False)

    # -- responses ------------------------------------------------------------------------------
    def _headers(self, status: int, ctype: str, length: int | None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        if length is not None:
            self.send_header("Content-Length", str(length))
        self.send_header("Cache-Control", "no-store")
        self.send_header("Content-Security-Policy", CSP)
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.end_headers()

    def _send(self, status: int, ctype: str, body: bytes, head: bool) -> None:
        self._headers(status, ctype, len(body))
        if not head:
            self.wfile.write(body)

    def _json(self, obj: Any, head: bool, status: int = HTTPStatus.OK) -> None:
        text = obj if isinstance(obj, str) else json.dumps(obj, allow_nan=False, separators=(",", ":"))
        self._send(status, "application/json; charset=utf-8", text.encode(), head)

    def _error(self, status: int, message: str, head: bool) -> None:
        self._json({"error": message}, head, status)

    def _dispatch(self, head: bool) -> None:
        self._request_read()
        url = urlsplit(self.path)
        query = parse_qs(url.query)
        model = self.server.model
        try:
            if url.path in ("/", "/index.html"):
                self._send(HTTPStatus.OK, "text/html; charset=utf-8", INDEX.read_bytes(), head)
            elif url.path == "/favicon.ico":
                self._send(HTTPStatus.NO_CONTENT, "image/x-icon", b"", head)
            elif url.path.startswith("/static/"):
                asset = ASSETS.get(url.path[len("/static/"):])
                if asset is None or not asset[0].is_file():
                    self._error(HTTPStatus.NOT_FOUND, "no such asset", head)
                else:
                    self._send(HTTPStatus.OK, asset[1], asset[0].read_bytes(), head)
            elif url.path == "/api/state":
                t = self._time(query)
                if t is False:
                    self._error(HTTPStatus.BAD_REQUEST, "t must be a finite number of seconds", head)
                else:
                    self._json(model.snapshot_json(t), head)  # type: ignore[arg-type]
            elif url.path == "/api/history":
                ns = (query.get("ns") or [""])[0]
                ns = "" if ns == "/" else ns
                if ns not in model.panels:
                    self._error(HTTPStatus.NOT_FOUND, "no such namespace", head)
                else:
                    self._json(model.history(ns), head)
            elif url.path == "/api/events" and not head:
                self._events()
            else:
                self._error(HTTPStatus.NOT_FOUND, "not found", head)
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            self.close_connection = True  # the client went away, or stopped reading

    @staticmethod
    def _time(query: dict[str, list[str]]) -> float | None | bool:
        if "t" not in query:
            return None
        try:
            t = float(query["t"][0])
        except ValueError:
            return False
        return t if math.isfinite(t) else False

    # -- Server-Sent Events ---------------------------------------------------------------------
    def _event(self, name: str, data: str) -> None:
        self.wfile.write(f"event: {name}\ndata: {data}\n\n".encode())
        self.wfile.flush()

    def _events(self) -> None:
        srv = self.server
        peer = str(self.client_address[0])
        stream = srv.sse_slots.acquire(peer, self.connection)
        if stream is None:
            self._error(HTTPStatus.SERVICE_UNAVAILABLE,
                        f"no event stream free ({len(srv.sse_slots)} of {srv.sse_slots.total} taken, at "
                        f"most {srv.sse_slots.per_peer} per address): poll /api/state", False)
            return
        try:
            try:
                self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, srv.sse_send_buffer_bytes)
            except OSError:
                pass
            self._headers(HTTPStatus.OK, "text/event-stream; charset=utf-8", None)
            self.wfile.write(b"retry: 1000\n\n")
            model = srv.model
            version = model.version
            hist = {ns: model.history(ns) for ns in model.panels}
            self._event("snapshot", json.dumps({"state": json.loads(model.snapshot_json()),
                                                "history": list(hist.values())},
                                               allow_nan=False, separators=(",", ":")))
            cursor = {ns: (h["epoch"], h["seq"]) for ns, h in hist.items()}
            last_push = time.monotonic()
            while not srv.closing.is_set() and not stream.taken.is_set():
                v = model.wait(version, HEARTBEAT_S)
                if srv.closing.is_set() or stream.taken.is_set():
                    break
                now = time.monotonic()
                if v == version and now - last_push < HEARTBEAT_S:
                    continue
                if v != version and now - last_push < MIN_PUSH_INTERVAL_S:
                    time.sleep(MIN_PUSH_INTERVAL_S - (now - last_push))  # coalesce bursts
                version = model.version
                self._event("state", model.snapshot_json())
                for ns, (epoch, seq) in list(cursor.items()):
                    rows = model.rows_since(ns, epoch, seq)
                    if rows is None:
                        h = model.history(ns)
                        cursor[ns] = (h["epoch"], h["seq"])
                        self._event("history", json.dumps(h, allow_nan=False, separators=(",", ":")))
                    elif rows:
                        cursor[ns] = (epoch, rows[-1]["seq"])
                        self._event("rows", json.dumps({"ns": ns or "/", "epoch": epoch, "rows": rows},
                                                       allow_nan=False, separators=(",", ":")))
                last_push = time.monotonic()
        except TimeoutError:
            srv.count("stream_timeouts")  # the client stopped reading: its slot is freed
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass
        finally:
            srv.sse_slots.release(stream)
            self.close_connection = True


class DashboardHTTPServer(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, model: DashboardModel, bind: str, port: int, verbose: bool = False) -> None:
        self.model = model
        self.verbose = verbose
        self.closing = threading.Event()
        self.sse_slots = StreamSlots(MAX_SSE_CLIENTS, MAX_SSE_PER_PEER)
        self.socket_timeout_s = SOCKET_TIMEOUT_S
        self.sse_send_buffer_bytes = SSE_SEND_BUFFER_BYTES
        self.max_connections = MAX_CONNECTIONS
        self.connections = 0
        self.refused_connections = 0
        self.stream_timeouts = 0
        self.requests_timed_out = 0
        self._conn_lock = threading.Lock()
        self.address_family = socket.AF_INET6 if ":" in bind else socket.AF_INET
        super().__init__((bind, port), _Handler)
        model.server_stats = self.stats

    def count(self, counter: str) -> None:
        """Add one to the counter attribute ``counter`` (thread-safe)."""
        with self._conn_lock:
            setattr(self, counter, getattr(self, counter) + 1)

    def stats(self) -> dict[str, int]:
        """The limits and what they refused (``server`` in /api/state)."""
        slots = self.sse_slots
        return {"streams": len(slots), "max_streams": slots.total, "max_streams_per_address": slots.per_peer,
                "streams_refused": slots.refused, "streams_taken_over": slots.taken,
                "streams_timed_out": self.stream_timeouts, "requests_timed_out": self.requests_timed_out,
                "connections": self.connections,
                "max_connections": self.max_connections, "connections_refused": self.refused_connections,
                "socket_timeout_s": self.socket_timeout_s}  # type: ignore[dict-item]

    def process_request(self, request: Any, client_address: Any) -> None:
        with self._conn_lock:
            if self.connections >= self.max_connections:
                self.refused_connections += 1
                self.shutdown_request(request)
                return
            self.connections += 1
        try:
            super().process_request(request, client_address)
        except BaseException:
            with self._conn_lock:
                self.connections -= 1
            raise

    def process_request_thread(self, request: Any, client_address: Any) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            with self._conn_lock:
                self.connections -= 1

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        host = f"[{host}]" if ":" in str(host) else host
        return f"http://{host}:{port}/"


class DashboardServer:
    """The HTTP server on its own thread; :meth:`close` ends the event streams and the server."""

    def __init__(self, model: DashboardModel, bind: str = "127.0.0.1", port: int = 8080,
                 verbose: bool = False) -> None:
        self.httpd = DashboardHTTPServer(model, bind, port, verbose)
        missing = plot_library_missing()
        if missing:
            model.notes.append(missing)
        self._thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="dashboard-http", daemon=True)

    @property
    def url(self) -> str:
        return self.httpd.url

    def start(self) -> DashboardServer:
        self._thread.start()
        return self

    def close(self) -> None:
        self.httpd.closing.set()
        with self.httpd.model.cond:
            self.httpd.model.cond.notify_all()
        if self._thread.is_alive():
            self.httpd.shutdown()  # (waits for serve_forever: only when it runs)
        self.httpd.server_close()
