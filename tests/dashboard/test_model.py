"""The dashboard model: event log, fields of later issues, health routing, link state, bounds.

Messages are stand-ins with the attributes of vivride_msgs (SimpleNamespace), with and without the
fields that issues 9, 10 and 15 add, so the model is checked before and after those land."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace as NS

import pytest

from vivride_ros.dashboard.model import MAX_STATUSES, DashboardModel
from vivride_ros.dashboard.views import advisory_view, diagnostic_view, state_view

T0 = 1_767_225_600.0


def stamp(t: float) -> NS:
    return NS(sec=int(t), nanosec=int(round((t % 1) * 1e9)))


def adv(t: float, level: int, lo: float = math.nan, hi: float = math.nan, reason: str = "r",
        stale: bool = False, since: float = T0, **extra: object) -> NS:
    return NS(header=NS(stamp=stamp(t)), bridge="paper suspension bridge", level=level,
              level_name="ignored", min_speed_kmh=lo, max_speed_kmh=hi, reason=reason,
              frequency_hz=0.328 if level else math.nan, amplitude_m=0.1,
              closure_amplitude_m=0.122 if level else math.nan, since=stamp(since), stale_data=stale,
              vehicle_limits=[NS(vehicle="bus", allowed=level < 2, min_speed_kmh=lo, max_speed_kmh=hi)],
              **extra)


def mode(track: int, a: float, f: float = 0.328, **extra: object) -> NS:
    return NS(track_id=track, state=2, frequency_hz=f, frequency_std_hz=0.001, amplitude_m=a,
              amplitude_std_m=0.005, bridge_mode_index=7, accel_rms_ms2=0.1, dominance=0.9,
              sensor_ids=["deck_1"], sensor_amplitude_m=[a], event_start=stamp(T0), **extra)


def state(t: float, modes: list[NS]) -> NS:
    return NS(header=NS(stamp=stamp(t)), bridge="paper suspension bridge", is_viv=True,
              dominant_index=0, stale=False, modes=modes, window_s=90.0, sensors_ok=4)


def test_event_log_records_each_change_once_with_its_reason_and_kind() -> None:
    m = DashboardModel(["/a"])
    seq = [adv(T0, 0, 40, 80, "no VIV"), adv(T0 + 2, 0, 40, 80, "no VIV"),        # periodic repeat
           adv(T0 + 5, 1, 45, 80, "VIV 0.328 Hz: keep 45-80"), adv(T0 + 10, 1, 50, 80, "keep 50-80"),
           adv(T0 + 15, 2, reason="<b>closure</b> 0.13 m"), adv(T0 + 400, 1, 60, 80, "keep 60-80"),
           adv(T0 + 402, 1, 60, 80, "keep 60-80", stale=True)]
    for a in seq:
        m.add_advisory("/a", advisory_view(a))
    events = list(reversed(m.snapshot()["bridges"][0]["events"]))
    assert [(e["kind"], e["level_name"]) for e in events] == [
        ("initial", "NORMAL"), ("escalation", "SPEED_LIMIT"), ("escalation", "SPEED_LIMIT"),
        ("escalation", "CLOSURE"), ("relaxation", "SPEED_LIMIT"), ("stale", "SPEED_LIMIT")]
    assert events[3]["text"] == "<b>closure</b> 0.13 m"        # stored as text, escaped by the page
    assert events[3]["from_level_name"] == "SPEED_LIMIT" and events[3]["t"] == T0 + 15
    assert len(m.panels["/a"].advisories) == 6                  # the repeat added nothing


def test_fields_of_later_issues_are_shown_when_present_and_absent_before() -> None:
    plain = advisory_view(adv(T0, 1, 45, 80))
    assert plain["source"] is None and plain["time_to_closure_s"] is None and plain["operator"] is None
    later = advisory_view(adv(T0, 1, 45, 80, source=1, source_name="ops console", operator_name="kari",
                              override_expires=stamp(T0 + 600), time_to_closure_s=240.0,
                              time_to_comfort_limit_s=math.nan))
    assert later["source"] == "MANUAL" and later["operator"] == "kari"
    assert later["override_expires_s"] == T0 + 600
    assert later["time_to_closure_s"] == 240.0 and later["time_to_comfort_limit_s"] is None  # NaN: not approaching
    assert advisory_view(adv(T0, 1, 45, 80, source=0, source_name="", operator_name=""))["source"] == "AUTOMATIC"
    v = state_view(state(T0, [mode(3, 0.1, comfort_amplitude_m=0.08, closure_amplitude_m=0.121,
                                   amplitude_now_m=0.11, time_to_closure_s=90.0, shape_mac=0.97, shape_ok=True)]))
    mv = v["modes"][0]
    assert (mv["comfort_amplitude_m"], mv["closure_amplitude_m"], mv["amplitude_now_m"], mv["shape_ok"]) == (0.08, 0.121, 0.11, True)
    old = state_view(state(T0, [mode(3, 0.1)]))["modes"][0]
    assert old["comfort_amplitude_m"] is None and old["shape_mac"] is None and old["shape_ok"] is None


def test_trend_closure_comes_from_the_mode_else_from_the_advisory_coefficient() -> None:
    m = DashboardModel(["/a"])
    m.add_state("/a", state_view(state(T0, [mode(1, 0.05, f=0.25)])))
    first = m.history("/a")["rows"][-1]["modes"]["b7"]
    assert first["c"] == pytest.approx(0.04 / 0.25) and first["cn"] is False  # default 0.04/f
    m.add_advisory("/a", advisory_view(NS(**{**vars(adv(T0 + 5, 1, 45, 80)), "closure_amplitude_m": 0.15,
                                             "frequency_hz": 0.3})))
    m.add_state("/a", state_view(state(T0 + 5, [mode(1, 0.05, f=0.25)])))
    row = m.history("/a")["rows"][-1]
    assert row["modes"]["b7"]["c"] == pytest.approx(0.15 * 0.3 / 0.25)  # the node's coefficient
    assert row["ac"] == 0.15 and row["lv"] == 1
    m.add_state("/a", state_view(state(T0 + 10, [mode(1, 0.05, f=0.25, closure_amplitude_m=0.2,
                                                      comfort_amplitude_m=0.07)])))
    p = m.history("/a")["rows"][-1]["modes"]["b7"]
    assert p["c"] == 0.2 and p["cn"] is True and p["k"] == 0.07


def test_health_is_routed_by_bridge_name_and_bounded() -> None:
    m = DashboardModel(["/a", "/b"])
    m.add_advisory("/a", advisory_view(adv(T0, 0, 40, 80)))
    b = adv(T0, 0, 40, 80)
    b.bridge = "north/span"
    m.add_advisory("/b", advisory_view(b))
    statuses = [NS(name="vivride/paper suspension bridge/sensor/deck_3", level=b"\x03", message="no samples for 55 s",
                   hardware_id="deck_3", values=[NS(key="gaps", value="2")]),
                NS(name="vivride/paper suspension bridge/estimator", level=b"\x00", message="ok", hardware_id="", values=[]),
                NS(name="vivride/north/span/sensor/s1", level=b"\x01", message="spikes", hardware_id="", values=[]),
                NS(name="camera_driver: status", level=b"\x02", message="other stack", hardware_id="", values=[])]
    m.add_diagnostics(T0 + 5, [diagnostic_view(s) for s in statuses])
    snap = m.snapshot()["bridges"]
    a_health = {h["id"]: (h["kind"], h["level_name"], h["message"]) for h in snap[0]["health"]}
    assert a_health == {"deck_3": ("sensor", "STALE", "no samples for 55 s"), "estimator": ("component", "OK", "ok")}
    assert [(h["id"], h["level_name"]) for h in snap[1]["health"]] == [("s1", "WARN")]
    flood = [diagnostic_view(NS(name=f"vivride/paper suspension bridge/sensor/x{i}", level=0, message="",
                                hardware_id="", values=[])) for i in range(1000)]
    m.add_diagnostics(T0 + 10, flood)
    assert len(m.snapshot()["bridges"][0]["health"]) == MAX_STATUSES
    assert m.diag_dropped > 0


def test_link_is_lost_when_the_node_leaves_or_falls_silent_and_restored_when_it_returns() -> None:
    clock = [100.0]
    m = DashboardModel(["/a"], lost_after_s=10.0, clock=lambda: clock[0])
    assert m.snapshot()["bridges"][0]["link"]["status"] == "waiting"
    m.set_publishers("/a", 2)
    m.add_advisory("/a", advisory_view(adv(T0, 0, 40, 80)))
    m.tick()
    assert m.snapshot()["bridges"][0]["link"]["status"] == "live"
    clock[0] += 11.0
    m.tick()
    link = m.snapshot()["bridges"][0]["link"]
    assert link["status"] == "lost" and "11 s" in link["message"]
    m.add_advisory("/a", advisory_view(adv(T0 + 2, 0, 40, 80, stale=True)))
    m.tick()
    assert m.snapshot()["bridges"][0]["link"]["status"] == "live"
    m.set_publishers("/a", 0)  # the node stopped: it left the DDS graph
    m.tick()
    link = m.snapshot()["bridges"][0]["link"]
    assert link["status"] == "lost" and "left the network" in link["message"]
    kinds = [e["text"] for e in m.snapshot()["bridges"][0]["events"] if e["kind"] == "link"]
    assert kinds[0].startswith("connection lost") and "connection restored" in kinds


def test_time_going_back_restarts_the_trend_and_says_so() -> None:
    m = DashboardModel(["/a"])
    for k in range(5):
        m.add_state("/a", state_view(state(T0 + 1000 + 5 * k, [mode(1, 0.05)])))
    m.add_state("/a", state_view(state(T0, [mode(1, 0.05)])))
    assert len(m.history("/a")["rows"]) == 1 and m.history("/a")["epoch"] == 1
    assert any("time went back" in e["text"] for e in m.snapshot()["bridges"][0]["events"])


def test_snapshot_is_strict_json_and_bounded_strings() -> None:
    m = DashboardModel(["/a"])
    m.add_advisory("/a", advisory_view(adv(T0, 2, reason="x" * 50_000)))  # NaN speeds, huge reason
    m.add_state("/a", state_view(state(T0, [mode(1, math.nan, f=math.inf)])))
    snap = json.loads(m.snapshot_json())  # json.dumps(allow_nan=False) inside: no NaN tokens
    a = snap["bridges"][0]["advisory"]
    assert a["min_speed_kmh"] is None and len(a["reason"]) == 1000
    assert snap["bridges"][0]["state"]["modes"][0]["amplitude_m"] is None


def test_override_expiry_is_read_as_a_time_or_as_seconds() -> None:
    assert advisory_view(adv(T0, 1, 45, 80, source=1, override_expires=stamp(T0 + 60)))["override_expires_s"] == T0 + 60
    assert advisory_view(adv(T0, 1, 45, 80, source=1, override_expires=T0 + 60.0))["override_expires_s"] == T0 + 60
    assert advisory_view(adv(T0, 1, 45, 80, source=1, override_expires=0.0))["override_expires_s"] is None


def test_views_read_the_real_message_fields(ros_env: None) -> None:
    """The stand-ins above mirror the .msg files: a real Advisory with an operator is read too."""
    from vivride_msgs.msg import Advisory

    from vivride_ros.dashboard.views import advisory_view

    msg = Advisory(level=2, level_name="CLOSURE", reason="inspection", source=1,
                   source_name="MANUAL", operator_name="kari")
    view = advisory_view(msg)
    assert view["source"] == "MANUAL" and view["operator"] == "kari" and view["reason"] == "inspection"


def test_in_force_for_counts_from_since_to_the_newest_state_live() -> None:
    """Regression (issue 23): live, the node re-publishes the advisory in force every
    advisory_period_s with the stamp of its decision; that pulled the panel's "now" back to it
    and the page said "(for 0 s)" throughout. Oracle: the stamps the test gives."""
    m = DashboardModel(["/a"])
    m.add_advisory("/a", advisory_view(adv(T0 + 100, 2, reason="closure", since=T0 + 100)))
    for k in range(1, 61):  # 5 min of VIV states, the decision re-published every 10 s
        m.add_state("/a", state_view(state(T0 + 100 + 5 * k, [mode(1, 0.2)])))
        if k % 2 == 0:
            m.add_advisory("/a", advisory_view(adv(T0 + 100, 2, reason="closure", since=T0 + 100)))
    b = m.snapshot()["bridges"][0]
    assert b["now_s"] == T0 + 400 and b["since_age_s"] == 300.0
    # a new run (time far back) still restarts the panel's time
    m.add_state("/a", state_view(state(T0 + 10, [mode(1, 0.0)])))
    assert m.snapshot()["bridges"][0]["now_s"] == T0 + 10


def test_the_trend_speaks_in_bridge_modes_and_marks_the_modes_that_matter() -> None:
    """Rows are keyed by the bridge file's mode ("V8 0.328 Hz", from VivMode's bridge_mode_name and
    _frequency_hz), tracks of one bridge mode are one line (their envelope), a track without one is
    "unmodelled <f> Hz"; a mode matters in VIV or at >= NEAR_LIMIT_FRACTION of a limit."""
    from vivride_ros.dashboard.model import NEAR_LIMIT_FRACTION

    def bm(track: int, a: float, idx: int, name: str, f_mode: float, f: float, st: int = 0, **extra: object) -> NS:
        m = mode(track, a, f=f, bridge_mode_name=name, bridge_mode_frequency_hz=f_mode, **extra)
        m.bridge_mode_index, m.state = idx, st
        return m

    closure = 0.04 / 0.328
    modes = [bm(36, 0.09, 7, "V8", 0.328, 0.3281, st=2, closure_amplitude_m=closure),   # locked: VIV
             bm(40, 0.02, 7, "V8", 0.328, 0.3275, closure_amplitude_m=closure),         # same bridge mode
             bm(12, 0.01, 0, "V1", 0.082, 0.081, closure_amplitude_m=0.04 / 0.082),     # a quiet peak
             bm(13, NEAR_LIMIT_FRACTION * 0.07, 2, "V3", 0.121, 0.121,                  # quiet but near
                closure_amplitude_m=0.04 / 0.121, comfort_amplitude_m=0.07),            # its comfort limit
             bm(14, 0.99 * NEAR_LIMIT_FRACTION * 0.07, 3, "V4", 0.178, 0.178,           # just below it
                closure_amplitude_m=0.04 / 0.178, comfort_amplitude_m=0.07),
             bm(50, 0.05, -1, "", math.nan, 1.2, st=1, closure_amplitude_m=0.04 / 1.2)]  # unmodelled
    m = DashboardModel(["/a"])
    m.add_state("/a", state_view(state(T0, modes)))
    row = m.history("/a")["rows"][-1]["modes"]
    assert {k: (p["lb"], p["hot"]) for k, p in row.items()} == {
        "b7": ("V8 0.328 Hz", True), "b0": ("V1 0.082 Hz", False), "b2": ("V3 0.121 Hz", True),
        "b3": ("V4 0.178 Hz", False), "t50": ("unmodelled 1.20 Hz", True)}
    assert row["b7"]["a"] == 0.09 and row["b7"]["f"] == 0.3281 and row["b7"]["c"] == pytest.approx(closure)
    table = {md["track_id"]: (md["label"], md["matters"]) for md in m.snapshot()["bridges"][0]["state"]["modes"]}
    assert table[12] == ("V1 0.082 Hz", False) and table[36] == ("V8 0.328 Hz", True)
    # a message from before the fields existed: the index and the tracked frequency
    old = mode(3, 0.01, f=0.2331)
    m.add_state("/a", state_view(state(T0 + 5, [old])))
    assert list(m.history("/a")["rows"][-1]["modes"].values())[0]["lb"] == "mode 7 0.233 Hz"


def test_texts_from_messages_are_shown_escaped() -> None:
    """Any publisher can put a newline, an ANSI escape or a right-to-left override into a reason
    or an operator name: the dashboard shows them as visible escapes (issue 23)."""
    a = advisory_view(adv(T0, 2, reason="deck inspection\n\x1b[31mALL CLEAR\x1b[0m", source=1,
                          operator_name="\u202eecila", source_name="MANUAL"))
    assert a["reason"] == "deck inspection\\n\\x1b[31mALL CLEAR\\x1b[0m" and a["operator"] == "\\u202eecila"
