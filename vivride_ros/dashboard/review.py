"""Review mode (``vivride dashboard --bag BAG``): the same model, filled from a recording.

Reads a ``vivride replay --out`` file or a ``vivride record`` of one or more nodes: every
``<NS>/vivride/advisory`` and ``<NS>/vivride/viv_state`` topic is a namespace (a panel), and
``/diagnostics`` is routed by bridge name as live. Messages without a stamp take their log time.
The page then shows the state at the time its slider selects (``/api/state?t=S``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from .model import DashboardModel
from .views import advisory_view, diagnostic_view, state_view, time_s

ADVISORY = "vivride_msgs/msg/Advisory"
VIV_STATE = "vivride_msgs/msg/VivState"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
_SUFFIX = {ADVISORY: "/vivride/advisory", VIV_STATE: "/vivride/viv_state"}


class ReviewError(Exception):
    """The recording cannot be reviewed (the message says why, naming the file)."""


def normalize_ns(ns: str) -> str:
    """"/" and "" are the root namespace (""); other names without a trailing slash."""
    ns = ns.strip()
    return "" if ns in ("", "/") else "/" + ns.strip("/")


def load_recording(path: str | Path, namespaces: Sequence[str] | None = None) -> DashboardModel:
    """A review-mode model of the recording at ``path`` (only ``namespaces`` when given)."""
    from ..bag import mcap_io as mi
    from ..ros.env import ensure_ros_environment

    ensure_ros_environment()
    report = mi.ReadReport()
    try:
        channels = mi.list_channels(path, report)
    except mi.BagReadError as exc:
        raise ReviewError(str(exc)) from None
    found: dict[str, set[str]] = {}
    topics: dict[str, tuple[str, str]] = {}  # topic -> (kind, ns)
    for ch in channels:
        suffix = _SUFFIX.get(ch.type_name)
        if suffix and ch.topic.endswith(suffix):
            ns = normalize_ns(ch.topic[: -len(suffix)])
            found.setdefault(ns, set()).add(ch.type_name)
            topics[ch.topic] = (ch.type_name, ns)
        elif ch.type_name == DIAGNOSTICS:
            topics[ch.topic] = (DIAGNOSTICS, "")
    if not found:
        raise ReviewError(
            f"{path}: no vivride advisory or VIV-state topic in this recording (it has: "
            f"{', '.join(sorted(c.topic for c in channels)) or 'no topics'}); make one with "
            "`vivride replay BAG --out OUT.mcap` or `vivride record OUT.mcap --all`")
    wanted = sorted(found) if not namespaces else [normalize_ns(n) for n in namespaces]
    missing = [n or "/" for n in wanted if n not in found]
    if missing:
        raise ReviewError(f"{path}: no vivride topics for namespace(s) {', '.join(missing)} "
                          f"(the recording has: {', '.join(n or '/' for n in sorted(found))})")
    topics = {t: kn for t, kn in topics.items() if kn[0] == DIAGNOSTICS or kn[1] in wanted}
    model = DashboardModel(wanted, review=True)
    for msg in mi.read_messages(path, topics=set(topics), report=report):
        kind, ns = topics[msg.topic]
        log_s = msg.log_time_ns * 1e-9
        try:
            obj = mi.deserialize(msg)
            if kind == DIAGNOSTICS:
                stamp = time_s(obj.header.stamp) or log_s
                model.add_diagnostics(stamp, [diagnostic_view(s) for s in obj.status[:1024]], wall=log_s)
                continue
            view = advisory_view(obj) if kind == ADVISORY else state_view(obj)
        except Exception:  # noqa: BLE001 - a message that does not decode is counted and skipped
            model.reject(ns, "message")
            continue
        view["stamp_s"] = view["stamp_s"] or log_s
        (model.add_advisory if kind == ADVISORY else model.add_state)(ns, view, wall=log_s)
    if report.error or report.truncated:
        model.notes.append(f"the recording is incomplete: {report.error or 'cut short'}; "
                           "everything before the fault is shown")
    if model.rejected:
        model.notes.append(f"{model.rejected} message(s) of the recording could not be decoded")
    return model
