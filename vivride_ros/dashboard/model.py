"""The dashboard's in-memory state: one panel per bridge namespace, bounded, thread-safe.

Fed by the ROS subscriber (live) or by a recording (review) with the plain dicts of
:mod:`.views`; read by the HTTP server as JSON-ready snapshots. Every store is bounded:

* the advisory log keeps an entry only when what an operator sees changes (the periodic
  re-publications add nothing), at most ``MAX_LOG`` entries and ``span_s`` of time;
* the event log (advisory changes with their reasons) at most :data:`MAX_EVENTS`;
* health: at most :data:`MAX_STATUSES` /diagnostics statuses per bridge name and
  :data:`MAX_DIAG_BRIDGES` bridge names, each a bounded log;
* the trend: :class:`~.history.TrendHistory`.

Times: every entry is keyed by its message's stamp (ROS time: the recording's time under
``use_sim_time``), so "since" and the trend are in the node's time; the link state (connection
lost) is judged on the dashboard's wall clock.
"""

from __future__ import annotations

import bisect
import json
import secrets
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

from ..timefmt import UTC_NAME
from .history import TrendHistory, merge_points
from .views import split_status_name

MAX_EVENTS = 500
MAX_STATUSES = 128
MAX_DIAG_BRIDGES = 32
#: Time going back by more than this (s) on a topic means a new run (recording replayed again,
#: node clock reset): that panel's logs restart, with an event saying so.
TIME_BACK_TOLERANCE_S = 2.0
#: Closure coefficient used for 0.04/f until the messages carry the closure amplitude per mode
#: (JTG/T 3360-01, the node's default `closure_coefficient_m_hz`).
DEFAULT_CLOSURE_COEFFICIENT_M_HZ = 0.04
#: A mode matters (its trend is drawn, its shape check shown) while the tracker calls it VIV or
#: its amplitude (window estimate or amplitude of now) reaches this share of its closure or
#: comfort amplitude.
NEAR_LIMIT_FRACTION = 0.5
#: VivMode states of a VIV event: ONSET, LOCKED, DECAYING.
VIV_STATES = frozenset({1, 2, 3})


def mode_key_label(m: dict[str, Any]) -> tuple[str, str]:
    """The trend key and the label people read of one mode view (:func:`~.views.mode_view`).

    A track matched to a bridge mode is that mode: key ``b<index>``, label the bridge file's name
    and frequency ("V8 0.328 Hz"; tracks of the same bridge mode share a key). A track without one
    (``bridge_mode_index`` -1: motion the bridge model does not have) is keyed by its track id and
    labelled by its frequency ("unmodelled 1.20 Hz")."""
    idx = m["bridge_mode_index"]
    f = m["frequency_hz"]
    if idx >= 0:
        name = m.get("bridge_mode_name") or f"mode {idx}"
        f_mode = m.get("bridge_mode_frequency_hz") or f
        return f"b{idx}", (f"{name} {f_mode:.3f} Hz" if f_mode else name)
    return f"t{m['track_id']}", "unmodelled " + (f"{f:.2f} Hz" if f else "(frequency unknown)")


def mode_matters(state: int, amplitude_m: float | None, amplitude_now_m: float | None,
                 closure_amplitude_m: float | None, comfort_amplitude_m: float | None) -> bool:
    """True while the mode is in a VIV event (:data:`VIV_STATES`) or near a limit: its window
    amplitude or amplitude of now, m, at least :data:`NEAR_LIMIT_FRACTION` of its closure or
    comfort amplitude, m."""
    if state in VIV_STATES:
        return True
    limits = [x for x in (closure_amplitude_m, comfort_amplitude_m) if x is not None and x > 0]
    amps = [x for x in (amplitude_m, amplitude_now_m) if x is not None]
    return bool(limits and amps) and max(amps) >= NEAR_LIMIT_FRACTION * min(limits)


class TimedLog:
    """Items keyed by non-decreasing time; at most ``cap`` items and ``span_s`` of time."""

    def __init__(self, cap: int, span_s: float = float("inf")) -> None:
        self.cap = cap
        self.span_s = span_s
        self.times: list[float] = []
        self.items: list[Any] = []

    def __len__(self) -> int:
        return len(self.items)

    def append(self, t: float, item: Any) -> bool:
        """Add ``item`` at ``t``; returns True when time went back and the log restarted."""
        restarted = False
        if self.times and t < self.times[-1]:
            if t < self.times[-1] - TIME_BACK_TOLERANCE_S:
                self.times.clear()
                self.items.clear()
                restarted = True
            else:
                t = self.times[-1]
        self.times.append(t)
        self.items.append(item)
        drop = 0
        if len(self.items) > self.cap:
            drop = max(len(self.items) - self.cap, self.cap // 4)  # amortised: drop a chunk
        if self.span_s != float("inf"):
            drop = max(drop, bisect.bisect_left(self.times, t - self.span_s))
        if drop:
            del self.times[:drop]
            del self.items[:drop]
        return restarted

    def replace_last(self, item: Any) -> None:
        self.items[-1] = item

    def latest(self) -> Any:
        return self.items[-1] if self.items else None

    def at(self, t: float | None) -> Any:
        """The newest item at or before ``t`` (``None``: the newest of all)."""
        if t is None:
            return self.latest()
        i = bisect.bisect_right(self.times, t)
        return self.items[i - 1] if i else None


def _key(adv: dict[str, Any]) -> tuple:
    return (adv["level"], adv["min_speed_kmh"], adv["max_speed_kmh"], adv["stale_data"], adv["source"])


def _restrictiveness(adv: dict[str, Any]) -> tuple[int, float]:
    """Ordering of advisories by restriction: level, then the narrowness of the speed band."""
    lo, hi = adv["min_speed_kmh"], adv["max_speed_kmh"]
    width = (hi - lo) if lo is not None and hi is not None else 0.0
    return adv["level"], -width


def event_kind(prev: dict[str, Any] | None, adv: dict[str, Any]) -> str:
    """initial, escalation, relaxation, stale, fresh or source — what changed from ``prev``."""
    if prev is None:
        return "initial"
    a, b = _restrictiveness(prev), _restrictiveness(adv)
    if b > a:
        return "escalation"
    if b < a:
        return "relaxation"
    if adv["source"] != prev["source"]:
        return "source"
    if adv["stale_data"] != prev["stale_data"]:
        return "stale" if adv["stale_data"] else "fresh"
    return "change"


class Panel:
    """One bridge namespace: what its node published, and whether it is still there."""

    def __init__(self, ns: str, review: bool, span_s: float) -> None:
        self.ns = ns
        self.topic_prefix = (ns.rstrip("/") if ns else "") + "/vivride/"
        self.bridge: str | None = None
        cap = 50_000 if review else 5_000
        self.advisories = TimedLog(cap, span_s)
        self.states = TimedLog(50_000 if review else 2, span_s)
        self.events: deque[dict[str, Any]] = deque(maxlen=MAX_EVENTS)
        self.events_dropped = 0
        self.event_seq = 0
        if review:
            self.history = TrendHistory(full_res_s=float("inf"), span_s=float("inf"), max_full_rows=50_000)
        else:
            self.history = TrendHistory(full_res_s=3600.0, bucket_s=60.0, span_s=span_s, max_full_rows=2000)
        self.now_s: float | None = None
        self.publishers = 0
        self.ever_published = False
        self.last_msg_wall: float | None = None
        self.rejected = 0
        self.closure_coefficient = DEFAULT_CLOSURE_COEFFICIENT_M_HZ
        self.closure_coefficient_from = "default"
        self.link_status = ("waiting", "")

    def _event(self, t: float | None, kind: str, adv: dict[str, Any] | None, text: str,
               prev: dict[str, Any] | None = None) -> None:
        self.event_seq += 1
        if len(self.events) == self.events.maxlen:
            self.events_dropped += 1
        ev = {"seq": self.event_seq, "t": t, "kind": kind, "text": text,
              "level": None, "level_name": None, "min_speed_kmh": None, "max_speed_kmh": None,
              "stale_data": None, "source": None,
              "from_level_name": prev["level_name"] if prev else None}
        if adv is not None:
            for k in ("level", "level_name", "min_speed_kmh", "max_speed_kmh", "stale_data", "source"):
                ev[k] = adv[k]
        self.events.append(ev)

    def _saw(self, stamp: float | None, wall: float, forward_only: bool = False) -> float:
        """Note a message at ``stamp`` (s) arriving at ``wall``; the panel's time "now" follows the
        newest stamp, and goes back with a stamp far older (a new run) unless ``forward_only``."""
        self.last_msg_wall = wall
        t = stamp if stamp is not None else (self.now_s if self.now_s is not None else 0.0)
        if self.now_s is None or t > self.now_s or (not forward_only and t < self.now_s - TIME_BACK_TOLERANCE_S):
            self.now_s = t
        return t

    def add_advisory(self, adv: dict[str, Any], wall: float, wall_epoch: float) -> None:
        # The node re-publishes the advisory in force with the stamp of its decision, which can be
        # long ago: it says nothing about "now" (that is the VIV state's newest sample), so it
        # must not pull the panel's time back (it did: "in force ... (for 0 s)" live).
        t = self._saw(adv["stamp_s"], wall, forward_only=True)
        if adv["bridge"]:
            self.bridge = adv["bridge"]
        if adv["closure_amplitude_m"] is not None and adv["frequency_hz"] is not None:
            self.closure_coefficient = adv["closure_amplitude_m"] * adv["frequency_hz"]
            self.closure_coefficient_from = "advisory"
        adv = dict(adv, received_wall_s=wall_epoch)
        prev = self.advisories.latest()
        same = prev is not None and {k: v for k, v in prev.items() if k not in ("stamp_s", "received_wall_s")} \
            == {k: v for k, v in adv.items() if k not in ("stamp_s", "received_wall_s")}
        if same:
            return
        if self.advisories.append(t, adv):
            self._event(t, "info", None, "time went back: a new run of the node or of the recording")
            self.now_s = t
            prev = None
        if prev is None or _key(prev) != _key(adv):
            self._event(t, event_kind(prev, adv), adv, adv["reason"], prev)

    def add_state(self, st: dict[str, Any], wall: float) -> None:
        t = self._saw(st["stamp_s"], wall)
        if st["bridge"]:
            self.bridge = st["bridge"]
        self.states.append(t, st)
        last = self.history.last_t
        if last is not None and t < last - TIME_BACK_TOLERANCE_S:
            self.history.clear()
            self._event(t, "info", None, "time went back: trend history restarted")
        adv = self.advisories.latest()
        modes: dict[str, dict[str, Any]] = {}
        for m in st["modes"]:
            f = m["frequency_hz"]
            closure = m["closure_amplitude_m"]
            from_node = closure is not None
            if closure is None and f:
                closure = self.closure_coefficient / f
            key, label = mode_key_label(m)
            hot = mode_matters(m["state"], m["amplitude_m"], m["amplitude_now_m"], closure,
                               m["comfort_amplitude_m"])
            m.update(key=key, label=label, matters=hot)  # for the page's table
            point = {"a": m["amplitude_m"], "s": m["amplitude_std_m"], "f": f, "c": closure, "cn": from_node,
                     "k": m["comfort_amplitude_m"], "an": m["amplitude_now_m"],
                     "tc": m["time_to_closure_s"], "tk": m["time_to_comfort_limit_s"], "st": m["state"],
                     "lb": label, "hot": hot}
            modes[key] = merge_points(modes[key], point) if key in modes else point
        self.history.append({"t": t, "lv": adv["level"] if adv else -1, "viv": st["is_viv"],
                             "stale": st["stale"], "ok": st["sensors_ok"],
                             "ac": adv["closure_amplitude_m"] if adv else None, "modes": modes})

    def link(self, wall: float, lost_after_s: float) -> tuple[str, str]:
        """("live" | "lost" | "waiting", why) on the dashboard's wall clock."""
        topic = self.topic_prefix + "advisory"
        if self.publishers == 0:
            if not self.ever_published and self.last_msg_wall is None:
                return "waiting", f"no vivride node found: nobody publishes {topic}"
            return "lost", f"the node left the network: nobody publishes {topic}"
        if self.last_msg_wall is None:
            return "waiting", "node found; waiting for its first message"
        silent = wall - self.last_msg_wall
        if silent > lost_after_s:
            return "lost", (f"no message from the node for {silent:.0f} s (it is on the network but "
                            "silent: hung, or its clock stopped)")
        return "live", ""


class DashboardModel:
    """All panels, a version counter and a condition for the SSE clients to wait on."""

    def __init__(self, namespaces: Iterable[str], review: bool = False, lost_after_s: float = 10.0,
                 span_s: float = 86400.0, clock: Callable[[], float] = time.monotonic,
                 epoch_clock: Callable[[], float] = time.time, time_zone: str = UTC_NAME) -> None:
        self.review = review
        #: the zone the page shows times in (an IANA name or "UTC"; :mod:`vivride_ros.timefmt`)
        self.time_zone = time_zone
        #: the server's limits and counters for the snapshot (set by the HTTP server)
        self.server_stats: Callable[[], dict[str, Any]] | None = None
        self.lost_after_s = lost_after_s
        self.span_s = span_s
        self.clock = clock
        self.epoch_clock = epoch_clock
        self.panels: dict[str, Panel] = {}
        for ns in namespaces:
            self.panels.setdefault(ns, Panel(ns, review, float("inf") if review else span_s))
        self.diag: dict[str, dict[str, TimedLog]] = {}
        self.diag_dropped = 0
        self.rejected = 0
        self.notes: list[str] = []
        self.version = 0
        self.instance = secrets.token_hex(8)  # a page seeing a new instance renumbers its events
        self.cond = threading.Condition()
        self._cache: tuple[int, float | None, str] | None = None

    # -- writing (any thread) -------------------------------------------------------------------
    def _changed(self) -> None:
        self.version += 1
        self._cache = None
        self.cond.notify_all()

    def _wall(self, wall: float | None) -> float:
        return self.clock() if wall is None else wall

    def add_advisory(self, ns: str, adv: dict[str, Any], wall: float | None = None) -> None:
        with self.cond:
            self.panels[ns].add_advisory(adv, self._wall(wall), self.epoch_clock())
            self._changed()

    def add_state(self, ns: str, st: dict[str, Any], wall: float | None = None) -> None:
        with self.cond:
            self.panels[ns].add_state(st, self._wall(wall))
            self._changed()

    def add_diagnostics(self, stamp_s: float | None, statuses: list[dict[str, Any]],
                        wall: float | None = None) -> None:
        """One /diagnostics array; statuses are routed to panels by the bridge name they carry."""
        with self.cond:
            w = self._wall(wall)
            seen: set[str] = set()
            for st in statuses:
                parsed = split_status_name(st["name"])
                if parsed is None:
                    continue
                bridge, rest = parsed
                seen.add(bridge)
                logs = self.diag.get(bridge)
                if logs is None:
                    if len(self.diag) >= MAX_DIAG_BRIDGES:
                        self.diag_dropped += 1
                        continue
                    logs = self.diag[bridge] = {}
                log = logs.get(rest)
                if log is None:
                    if len(logs) >= MAX_STATUSES:
                        self.diag_dropped += 1
                        continue
                    log = logs[rest] = TimedLog(50_000 if self.review else 1, float("inf") if self.review else self.span_s)
                t = stamp_s if stamp_s is not None else 0.0
                prev = log.latest()
                item = dict(st, t=t)
                if self.review and prev is not None and (prev["level"], prev["message"]) == (st["level"], st["message"]):
                    continue  # review: a log of changes is enough for "at time T"
                log.append(t, item)
            for p in self.panels.values():
                if p.bridge is not None and p.bridge in seen:
                    p.last_msg_wall = w  # the node is alive: its diagnostics arrive
                    if stamp_s is not None and (p.now_s is None or stamp_s > p.now_s):
                        p.now_s = stamp_s
            self._changed()

    def reject(self, ns: str | None, what: str) -> None:
        with self.cond:
            self.rejected += 1
            if ns in self.panels:
                self.panels[ns].rejected += 1
            self._changed()

    def set_publishers(self, ns: str, count: int) -> None:
        with self.cond:
            p = self.panels[ns]
            if count != p.publishers:
                p.publishers = count
                p.ever_published = p.ever_published or count > 0
                self._changed()

    def tick(self, wall: float | None = None) -> None:
        """Re-judge the link of every panel (called a few times a second by the live loop)."""
        with self.cond:
            w = self._wall(wall)
            changed = False
            for p in self.panels.values():
                status = p.link(w, self.lost_after_s)
                if status[0] != p.link_status[0]:
                    changed = True
                    if status[0] == "lost" or (status[0] == "live" and p.link_status[0] == "lost"):
                        p._event(p.now_s, "link", None, "connection lost: " + status[1]
                                 if status[0] == "lost" else "connection restored")
                p.link_status = status
            if changed:
                self._changed()

    # -- reading --------------------------------------------------------------------------------
    def time_range(self) -> tuple[float | None, float | None]:
        lo = hi = None
        for p in self.panels.values():
            for log in (p.advisories, p.states):
                if log.times:
                    lo = log.times[0] if lo is None else min(lo, log.times[0])
                    hi = log.times[-1] if hi is None else max(hi, log.times[-1])
        return lo, hi

    def _health(self, p: Panel, t: float | None) -> list[dict[str, Any]]:
        logs = self.diag.get(p.bridge or "", {}) if p.bridge is not None else {}
        out = []
        for rest, log in logs.items():
            item = log.at(t)
            if item is None:
                continue
            kind, _, ident = rest.partition("/") if rest.startswith("sensor/") else ("component", "", rest)
            out.append(dict(item, kind=kind, id=ident))
        out.sort(key=lambda s: (s["kind"] != "sensor", s["id"]))
        return out

    def _panel(self, p: Panel, t: float | None, wall: float) -> dict[str, Any]:
        adv = p.advisories.at(t)
        now = t if t is not None else p.now_s
        events = [e for e in p.events if t is None or (e["t"] is not None and e["t"] <= t)]
        status, why = ("review", "") if self.review else p.link(wall, self.lost_after_s)
        same_bridge = [q.ns for q in self.panels.values() if q is not p and q.bridge and q.bridge == p.bridge]
        notes = []
        if same_bridge:
            notes.append(f"namespace(s) {', '.join(same_bridge)} report the same bridge name "
                         f"{p.bridge!r}: their /diagnostics cannot be told apart (give each node its own bridge_name)")
        if p.rejected:
            notes.append(f"{p.rejected} message(s) from this node could not be read")
        return {
            "ns": p.ns or "/",
            "bridge": p.bridge,
            "now_s": now,
            "link": {"status": status, "message": why, "publishers": p.publishers,
                     "silent_s": None if p.last_msg_wall is None or self.review else round(wall - p.last_msg_wall, 1)},
            "advisory": adv,
            "since_age_s": (now - adv["since_s"]) if adv and adv["since_s"] is not None and now is not None else None,
            "state": p.states.at(t),
            "closure_coefficient_m_hz": p.closure_coefficient,
            "closure_coefficient_from": p.closure_coefficient_from,
            "health": self._health(p, t),
            "events": list(reversed(events))[:200],
            "events_dropped": p.events_dropped,
            "history": {"epoch": p.history.epoch, "rows": len(p.history), "max_rows": p.history.max_rows,
                        "seq": p.history._seq},
            "notes": notes,
        }

    def snapshot(self, t: float | None = None) -> dict[str, Any]:
        """Everything the page shows (without the trend rows), at time ``t`` (None: now)."""
        with self.cond:
            wall = self.clock()
            lo, hi = self.time_range()
            if self.review and t is None:
                t = hi
            return {
                "mode": "review" if self.review else "live",
                "version": self.version,
                "instance": self.instance,
                "server_time_s": self.epoch_clock(),
                "time_zone": self.time_zone,
                "server": self.server_stats() if self.server_stats is not None else None,
                "lost_after_s": self.lost_after_s,
                "time": {"t": t, "first_s": lo, "last_s": hi},
                "rejected": self.rejected,
                "notes": list(self.notes),
                "bridges": [self._panel(p, t, wall) for p in self.panels.values()],
            }

    def snapshot_json(self, t: float | None = None) -> str:
        """:meth:`snapshot` as strict JSON (cached per version for the live view)."""
        with self.cond:
            if t is None and not self.review and self._cache is not None and self._cache[0] == self.version \
                    and self.clock() - self._cache[1] < 0.5:
                return self._cache[2]
            text = json.dumps(self.snapshot(t), allow_nan=False, separators=(",", ":"))
            if t is None and not self.review:
                self._cache = (self.version, self.clock(), text)
            return text

    def history(self, ns: str) -> dict[str, Any]:
        with self.cond:
            p = self.panels[ns]
            return {"ns": p.ns or "/", "epoch": p.history.epoch, "max_rows": p.history.max_rows,
                    "seq": p.history._seq, "rows": p.history.rows()}

    def rows_since(self, ns: str, epoch: int, seq: int) -> list[dict[str, Any]] | None:
        """New trend rows of ``ns`` after ``seq``; None when the client must refetch the history."""
        with self.cond:
            h = self.panels[ns].history
            return None if epoch != h.epoch else h.rows_since(seq)

    def wait(self, version: int, timeout: float) -> int:
        """Block until the version differs from ``version`` or ``timeout`` passed."""
        with self.cond:
            if self.version == version:
                self.cond.wait(timeout)
            return self.version
