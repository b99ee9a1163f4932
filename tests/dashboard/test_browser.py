"""End to end in a real headless Chromium: play -> node -> dashboard -> browser, over DDS.

One run of processes (module fixture), in phases:

1. `/bridge_a`: single_mode_lockin played at 40x with /clock into a sim-time node (the session's
   live run, tests/_lockin_live.py, which tests/ros/test_node_e2e.py judges too). Oracle for the
   levels shown: the advisories as an independent subscriber (`vivride watch`) received them; each
   level change must be on the page within 1 s of its arrival there (and of its arrival at the
   dashboard). The trend plot must have data; its peak is checked against the truth sidecar.
2. `/bridge_b`: a slice (200-430 s) of sensor_faults, where deck_3 is dead from 300 s (truth
   sidecar): its row must show as failing while deck_1 stays OK.
3. `/bridge_b`'s node is stopped -> "connection lost"; started again -> live again.
4. The dashboard itself is stopped -> the page says "connection lost"; started again on the same
   port -> the page reconnects by itself.
"""

from __future__ import annotations

import json
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest
from _browser import SCREENSHOTS, chromium, panel, start_dashboard, stop, wait_for
from _lockin_live import BAG as LOCKIN, PLAY

from conftest import ROOT, vivride_cmd

FAULTS = ROOT / "bags" / "sensor_faults.mcap"


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(vivride_cmd(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _slice(src: Path, dst: Path, t_from_s: float, t_to_s: float) -> None:
    """The messages of ``src`` logged between t_from_s and t_to_s after its first message."""
    from vivride_ros.bag import mcap_io as mi

    msgs = list(mi.read_messages(src))
    t0 = msgs[0].log_time_ns
    with mi.BagWriter(dst) as w:
        for ch in mi.list_channels(src):
            w.add_topic(ch.topic, ch.type_name)
        for m in msgs:
            if t_from_s * 1e9 <= m.log_time_ns - t0 < t_to_s * 1e9:
                w.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory, lockin_live) -> dict:  # noqa: ANN001
    tmp = tmp_path_factory.mktemp("dash")
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    res: dict = {}
    node_b = dash = None
    # sim time from the player's /clock: a node on the wall clock refuses the recording's stamps
    # (months off its clock; see the stamp tolerance parameters)
    # (its player's /clock remapped for it alone: /bridge_a's node, which tests/ros/test_node_e2e.py
    # judges whole, sees only the lock-in's clock, as it did when it had a run of its own)
    node_b_args = ["node", "--ros-args", "-p", "bridge_name:=bridge_b", "-p", f"state_file:={tmp / 'b.json'}",
                   "-p", "use_sim_time:=true", "-r", "__ns:=/bridge_b", "-r", "/clock:=/bridge_b/clock"]
    # /bridge_a's node and the independent subscriber (`vivride watch`) of its advisories run
    # until the end of phase 4
    with chromium() as browser, lockin_live.running() as run_a:
        try:
            dash, url = start_dashboard("--ns", "/bridge_a", "/bridge_b", "--port", "0", "--lost-after", "6")
            res["url"] = url
            watched = run_a.watched
            page = browser.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.goto(url)
            assert wait_for(page, "document.body.dataset.conn === 'open'", 20)
            page.click("#sound")  # the user gesture that lets the page sound alerts
            # -- phase 1 --------------------------------------------------------------------------
            play = _start(*PLAY)
            shots: dict[str, str] = {}
            while play.poll() is None:
                level = page.evaluate("s => { const e = document.querySelector(s); return e && e.dataset.level; }",
                                      panel("/bridge_a"))
                if level in ("NORMAL", "CLOSURE") and level not in shots:
                    time.sleep(0.5)  # a long-lived state: let the plot catch up
                    path = SCREENSHOTS / f"live_{level}.png"
                    page.locator(panel("/bridge_a")).screenshot(path=str(path))
                    shots[level] = str(path)
                time.sleep(0.1)
            res["play_rc"], res["play_err"] = play.returncode, play.stderr.read() if play.stderr else ""
            wait_for(page, "window.vivride.levelLog.filter(e => e.ns === '/bridge_a').length >= 6", 10)
            time.sleep(1.0)
            res["shots"] = shots
            res["level_log"] = page.evaluate("window.vivride.levelLog")
            res["alerts"] = page.evaluate("window.vivride.alerts")
            res["watched"] = [(t, json.loads(x)) for t, x in watched.lines if x.startswith("{")]
            res["plot"] = page.evaluate("""(sel) => {
                const u = window.vivride.plots['/bridge_a'].amp;
                const counts = u.data.slice(1).map(s => s.filter(v => v !== null && v !== undefined).length);
                const c = document.querySelector(sel + ' .plot.amp canvas');
                const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                const colours = u.series.slice(1).map(s => s.stroke()).filter(c => /^#[0-9a-f]{6}$/i.test(c))
                    .map(c => [1, 3, 5].map(i => parseInt(c.slice(i, i + 2), 16)));
                let drawn = 0;  // pixels of the series' colours on the canvas
                for (let i = 0; i < d.length; i += 4)
                    if (d[i+3] > 100 && colours.some(c => Math.abs(d[i] - c[0]) + Math.abs(d[i+1] - c[1]) + Math.abs(d[i+2] - c[2]) < 40)) drawn++;
                return {series: u.series.map(s => s.label), counts: counts, drawn: drawn};
            }""", panel("/bridge_a"))
            with urllib.request.urlopen(url + "api/history?ns=/bridge_a", timeout=10) as r:
                res["history"] = json.loads(r.read())
            res["since"] = page.evaluate("(sel) => [document.querySelector(sel + ' .since').textContent, "
                                         "window.vivride.state.bridges.find(b => b.ns === '/bridge_a').advisory]",
                                         panel("/bridge_a"))
            run_a.late_subscriber()  # (for tests/ros/test_node_e2e.py: the advisory in force at once)
            # -- phase 2 --------------------------------------------------------------------------
            faults = tmp / "faults_slice.mcap"
            _slice(FAULTS, faults, 200.0, 430.0)
            node_b = _start(*node_b_args)
            play = _start("play", str(faults), "--clock", "--rate", "40", "--wait-subscribers", "20", "--quiet",
                          "--ros-args", "-r", "/vivride/acceleration:=/bridge_b/vivride/acceleration",
                          "-r", "/clock:=/bridge_b/clock")
            dead = f"{panel('/bridge_b')} tr[data-kind=sensor][data-id=deck_3]"
            ok = f"{panel('/bridge_b')} tr[data-kind=sensor][data-id=deck_1]"
            seen = None
            end = time.monotonic() + 60
            while time.monotonic() < end and seen is None:
                seen = page.evaluate("""([d, o]) => { const r = document.querySelector(d), q = document.querySelector(o);
                    return r && r.classList.contains('failing') ? [r.dataset.level, q && q.dataset.level, r.textContent] : null; }""",
                                     [dead, ok])
                if play.poll() is not None and seen is None and time.monotonic() > end - 50:
                    end = min(end, time.monotonic() + 5)
                time.sleep(0.1)
            res["dead"] = seen
            if seen:
                page.locator(panel("/bridge_b")).screenshot(path=str(SCREENSHOTS / "live_dead_sensor.png"))
            stop(play)
            # -- phase 3 --------------------------------------------------------------------------
            assert wait_for(page, f"document.querySelector('{panel('/bridge_b')}').dataset.link === 'live'", 20)
            stop(node_b)
            res["lost_b"] = wait_for(page, f"document.querySelector('{panel('/bridge_b')}').dataset.link === 'lost'", 15)
            res["lost_b_text"] = page.locator(f"{panel('/bridge_b')} .lost").text_content()
            node_b = _start(*node_b_args)
            res["back_b"] = wait_for(page, f"document.querySelector('{panel('/bridge_b')}').dataset.link === 'live'", 40)
            res["errors"] = list(errors)  # (phase 4 refuses connections on purpose)
            # -- phase 4 --------------------------------------------------------------------------
            port = url.rsplit(":", 1)[1].strip("/")
            last = res["level_log"][-1]["level"]
            stop(dash)
            res["lost_server"] = wait_for(page, "document.body.dataset.conn === 'lost'", 15)
            res["lost_server_text"] = page.locator("#banner").text_content()
            dash, _ = start_dashboard("--ns", "/bridge_a", "/bridge_b", "--port", port, "--lost-after", "6")
            res["back_server"] = wait_for(
                page, f"document.body.dataset.conn === 'open' && document.querySelector('#banner').hidden && "
                f"document.querySelector('{panel('/bridge_a')}').dataset.level === arg", 30, last)
        finally:
            for p in (node_b, dash):
                stop(p)
    return res


def _collapse(levels: list) -> list:
    return [lv for i, lv in enumerate(levels) if i == 0 or levels[i - 1] != lv]


def test_level_shown_follows_the_published_advisories_within_1_s(live: dict) -> None:
    assert live["play_rc"] == 0, live["play_err"]
    watched = [(t, m["level"]) for t, m in live["watched"]]
    changes = [(t, lv) for i, (t, lv) in enumerate(watched) if i == 0 or watched[i - 1][1] != lv]
    shown = [e for e in live["level_log"] if e["ns"] == "/bridge_a" and e["level"] is not None]
    assert [lv for _, lv in changes] == ["NORMAL", "SPEED_LIMIT", "CLOSURE", "SPEED_LIMIT", "NORMAL"]
    assert [e["level"] for e in shown] == [lv for _, lv in changes], (shown, changes)
    for (t_sub, lv), e in zip(changes, shown):
        lag_sub = e["wall_ms"] / 1000 - t_sub               # vs the independent subscriber
        lag_dash = e["wall_ms"] / 1000 - e["received_wall_s"]  # vs the arrival at the dashboard
        assert lag_sub < 1.0 and lag_dash < 1.0, (lv, lag_sub, lag_dash)
    assert not [x for x in live["errors"] if "favicon" not in x], live["errors"]


def test_trend_plot_has_data_and_its_peak_is_the_deck_amplitude(live: dict) -> None:
    plot = live["plot"]
    assert max(plot["counts"]) > 100, plot          # 23 min at 5 s updates ~ 270 rows
    assert "V8 0.328 Hz closure amplitude (m)" in plot["series"], plot["series"]  # config/bridge.yaml's V8
    assert plot["drawn"] > 1000, plot                # the lines are drawn, not just held in memory
    truth = json.loads(LOCKIN.with_suffix(".truth.json").read_text())
    peak = max(a for _, a in truth["viv"]["components"][0]["amplitude_breakpoints"])
    rows = live["history"]["rows"]
    got = max((r["modes"][k]["a"] or 0.0) for r in rows for k in r["modes"])
    assert got == pytest.approx(peak, rel=0.1)       # the estimator is within 5 % while locked


def test_the_trend_speaks_in_bridge_modes_and_in_force_for_counts(live: dict) -> None:
    """Issue 23 on the live path: the legend names the bridge file's modes (the recording's VIV
    mode 0.328 Hz is V8 there), only the modes that matter; "in force for" is the time from the
    advisory's `since` to the newest VIV state (the trend's last row), not "0 s"."""
    import re

    import yaml

    truth = json.loads(LOCKIN.with_suffix(".truth.json").read_text())
    f_viv = truth["viv"]["components"][0]["mode_frequency_hz"]
    modes = yaml.safe_load((ROOT / "config" / "bridge.yaml").read_text())["modes"]
    name = next(m["name"] for m in modes if m["frequency_hz"] == f_viv)
    labels = [lbl for lbl in live["plot"]["series"][1:] if lbl.endswith(" A (m)")]
    assert f"{name} {f_viv:.3f} Hz A (m)" in labels and len(labels) <= 4, labels
    assert not any("#" in lbl for lbl in live["plot"]["series"])
    text, adv = live["since"]
    got = re.fullmatch(r"In force since (\S+) \(for ((?:\d+ (?:h|min|s) ?)+)\)", text)
    assert got and got.group(1).endswith("Z"), text  # ISO 8601 in UTC, the default
    unit = {"h": 3600, "min": 60, "s": 1}
    shown = sum(int(n) * unit[u] for n, u in re.findall(r"(\d+) (h|min|s)", got.group(2)))
    want = live["history"]["rows"][-1]["t"] - adv["since_s"]
    assert want > 60 and abs(shown - want) <= 6, (text, want)


def test_escalations_raise_visual_and_audible_alerts(live: dict) -> None:
    # NORMAL -> SPEED_LIMIT (45-80, 50-80, ... narrowing) -> CLOSURE: each escalation alerts.
    assert live["alerts"]["raised"] >= 2 and live["alerts"]["sounds"] >= 2, live["alerts"]


def test_live_screenshots_saved(live: dict) -> None:
    for level in ("NORMAL", "CLOSURE"):
        path = Path(live["shots"][level])
        assert path.stat().st_size > 20_000 and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_dead_sensor_shows_as_failing(live: dict) -> None:
    assert live["dead"] is not None, "deck_3 never showed as failing"
    level, deck_1, text = live["dead"]
    assert level in ("ERROR", "STALE") and "FAILING" in text and deck_1 in ("OK", "WARN")


def test_node_restart_shows_connection_lost_then_recovers(live: dict) -> None:
    assert live["lost_b"] and "CONNECTION LOST" in live["lost_b_text"], live.get("lost_b_text")
    assert live["back_b"]


def test_page_reconnects_by_itself_after_the_dashboard_restarts(live: dict) -> None:
    assert live["lost_server"] and "CONNECTION LOST" in live["lost_server_text"]
    assert live["back_server"]


def test_a_reason_with_a_script_tag_is_shown_as_text(ros_context) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from vivride_msgs.msg import Advisory

    from vivride_ros.ros.node import ADVISORY_QOS, OUTPUT_QOS

    nasty = '<script>window.__pwned=1</script><img src=x onerror="window.__pwned=2"> & "q" \'s\''
    bridge = "x<b>bold</b>"
    me = rclpy.create_node("escape_probe", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(me)
    pub = me.create_publisher(Advisory, "/bridge_x/vivride/advisory", ADVISORY_QOS)
    diag = me.create_publisher(DiagnosticArray, "/diagnostics", OUTPUT_QOS)
    msg = Advisory(bridge=bridge, level=Advisory.CLOSURE, level_name="CLOSURE", reason=nasty,
                   min_speed_kmh=float("nan"), max_speed_kmh=float("nan"))
    msg.header.stamp.sec = 1_767_225_600
    pub.publish(msg)
    dash, url = start_dashboard("--ns", "/bridge_x", "--port", "0")
    try:
        with chromium() as browser:
            page = browser.new_page()
            page.goto(url)
            sel = panel("/bridge_x")
            end = time.monotonic() + 40
            while time.monotonic() < end:
                arr = DiagnosticArray()
                arr.status = [DiagnosticStatus(level=DiagnosticStatus.ERROR, name=f"vivride/{bridge}/sensor/<svg onload=alert(1)>",
                                               message=nasty, hardware_id="h")]
                diag.publish(arr)
                ex.spin_once(timeout_sec=0.05)
                if page.evaluate(f"!!document.querySelector('{sel} tr[data-kind=sensor]')"):
                    break
                time.sleep(0.3)
            got = page.evaluate(f"""(sel) => ({{
                reason: document.querySelector(sel + ' .reason').textContent,
                bridge: document.querySelector(sel + ' h2').textContent,
                health: document.querySelector(sel + ' tr[data-kind=sensor] td.msg').textContent,
                sensor: document.querySelector(sel + ' tr[data-kind=sensor] td').textContent,
                event: document.querySelector(sel + ' .events li .ev-text').textContent,
                injected: document.querySelectorAll('#panels script, #panels img, #panels svg, #panels b').length,
                pwned: window.__pwned === undefined ? null : window.__pwned }})""", sel)
    finally:
        stop(dash)
        ex.shutdown()
        me.destroy_node()
    assert got["reason"] == nasty and got["health"] == nasty and got["event"].endswith(nasty)
    assert got["bridge"] == bridge and got["sensor"] == "<svg onload=alert(1)>"
    assert got["injected"] == 0 and got["pwned"] is None


def test_fields_of_later_issues_are_shown_once_the_messages_carry_them() -> None:
    """Override source (issue 10), forecast and comfort amplitudes (issue 9), mode-shape check
    (issue 15): stand-in messages with those fields, served in-process, shown by the page."""
    from test_model import T0, adv, mode, state

    from vivride_ros.dashboard.model import DashboardModel
    from vivride_ros.dashboard.server import DashboardServer
    from vivride_ros.dashboard.views import advisory_view, state_view

    model = DashboardModel(["/bridge_n"])
    model.add_advisory("/bridge_n", advisory_view(adv(T0, 1, 55, 80, "keep 55-80", source=1, source_name="console 2",
                                                      operator_name="kari", time_to_closure_s=300.0)))
    for k in range(20):
        model.add_state("/bridge_n", state_view(state(T0 + 5 * k, [mode(1, 0.05 + 0.002 * k, comfort_amplitude_m=0.08,
                                                                        closure_amplitude_m=0.122, amplitude_now_m=0.09,
                                                                        time_to_closure_s=300.0, shape_mac=0.42,
                                                                        shape_ok=False)])))
    server = DashboardServer(model, "127.0.0.1", 0).start()
    try:
        with chromium() as browser:
            page = browser.new_page()
            page.goto(server.url)
            sel = panel("/bridge_n")
            assert wait_for(page, f"window.vivride.plots['/bridge_n'] && document.querySelector('{sel} .modes td')", 20)
            got = page.evaluate("""(sel) => ({
                source: document.querySelector(sel + ' .badge.source').textContent,
                forecast: document.querySelector(sel + ' .forecast').textContent,
                cells: [...document.querySelectorAll(sel + ' .modes tr:nth-child(2) td')].map(td => td.textContent),
                series: window.vivride.plots['/bridge_n'].amp.series.map(s => s.label) })""", sel)
    finally:
        server.close()
    assert got["source"] == "MANUAL — kari, console 2" and got["forecast"] == "Forecast: closure limit in 5 min 0 s"
    assert got["cells"][5] == "0.080 m" and got["cells"][7] == "0.090 m" and got["cells"][8] == "0.42 (mismatch)"
    # (a message without bridge_mode_name: the index and the tracked frequency name the mode)
    assert "mode 7 0.328 Hz closure amplitude (m)" in got["series"]
    assert "mode 7 0.328 Hz comfort amplitude (m)" in got["series"]
