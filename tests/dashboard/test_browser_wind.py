"""The dashboard shows the wind and the VIV watch (issue 25), in Chromium.

The VivStates carry the wind as the node publishes it: the wind branch itself
(:class:`vivride_ros.wind.monitor.WindMonitor`, with config/lockin.yaml) fed a steady wind of
7.9 m/s from 278 deg (inside V8's window), then 12 m/s (outside every window), converted by
vivride_ros.ros.convert into vivride_msgs messages. Oracles: the wind given, the issue's text
("V8 lock-in wind: 7.9 m/s from 278°") and the bridge file's axis (8 deg: 278 deg is square to
the deck, incidence 0).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from _browser import chromium, panel, wait_for
from test_model import T0, adv, mode, state

from conftest import ROOT

NS = "/bridge_w"
SEL = panel(NS)


def _wind_state(t: float, speed_mps: float, direction_deg: float, text: str | None = None) -> Any:
    """A VivState at ``t`` whose wind fields the wind branch and convert filled from a steady
    wind (``text``: replaces the watch's text, as a hostile sender could)."""
    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.ros import convert
    from vivride_ros.wind.config import AnemometerConfig
    from vivride_ros.wind.lockin import load_lockin_file
    from vivride_ros.wind.monitor import WindMonitor

    bridge = load_bridge()
    names = [m.name for m in bridge.modes]
    mon = WindMonitor([AnemometerConfig("anemo", "/anemo", 825.0, 30.0)],
                      lockin=load_lockin_file(ROOT / "config" / "lockin.yaml", names),
                      modes=[(m.name, m.frequency_hz) for m in bridge.modes],
                      deck_axis_azimuth_deg=bridge.deck_axis_azimuth_deg)
    ts = t - 90.0 + np.arange(360) / 4.0
    b = math.radians(direction_deg + 180.0)  # where it blows to, in the frame turned 30 deg
    east, north = speed_mps * math.sin(b), speed_mps * math.cos(b)
    a = math.radians(30.0)
    v = np.tile([east * math.sin(a) + north * math.cos(a), -east * math.cos(a) + north * math.sin(a),
                 0.0], (ts.size, 1))
    v[::2, 0] += 0.2  # some turbulence, of mean zero
    v[1::2, 0] -= 0.2
    mon.input.add_samples("anemo", ts, v)
    rep = mon.update(t)
    st = state(t, [mode(36, 0.02)])
    st.wind = convert.wind_stats_msg(rep.deck)
    st.watches = [convert.watch_msg(w) for w in rep.watches]
    if text is not None:
        for w in st.watches:
            w.text = text
    return st


@pytest.fixture(scope="module")
def served() -> Iterator[Any]:
    from vivride_ros.dashboard.model import DashboardModel
    from vivride_ros.dashboard.server import DashboardServer
    from vivride_ros.dashboard.views import advisory_view, state_view

    model = DashboardModel([NS])
    model.add_advisory(NS, advisory_view(adv(T0, 0, 40, 80, "no VIV")))
    model.add_state(NS, state_view(_wind_state(T0 + 5, 7.9, 278.0)))
    server = DashboardServer(model, "127.0.0.1", 0)
    server.start()
    try:
        yield model, server
    finally:
        server.close()


def _texts(page: Any) -> dict[str, Any]:
    return page.evaluate("""(sel) => ({
        hidden: document.querySelector(sel + ' .wind').hidden,
        deck: document.querySelector(sel + ' .wind-deck').textContent,
        watches: [...document.querySelectorAll(sel + ' .wind .watch')].map(li => li.textContent),
        titles: [...document.querySelectorAll(sel + ' .wind .watch')].map(li => li.title),
        flag: document.querySelector(sel).dataset.watch,
        level: document.querySelector(sel + ' .level').textContent})""", SEL)


def test_the_page_shows_the_wind_and_the_watch(served) -> None:
    from vivride_ros.dashboard.views import state_view

    model, server = served
    with chromium() as browser:
        page = browser.new_page()
        page.goto(server.url)
        assert wait_for(page, f"document.querySelector('{SEL} .wind .watch')", 20)
        got = _texts(page)
        assert not got["hidden"]
        assert got["watches"] == ["V8 lock-in wind: 7.9 m/s from 278\N{DEGREE SIGN}"]
        assert got["deck"].startswith("Deck wind 7.9 m/s from 278° (incidence 0°)")
        assert "7.2–8.5 m/s from 260°–296°" in got["titles"][0]  # config/lockin.yaml's window
        assert got["flag"] == "on" and got["level"] == "NORMAL"  # a watch is not a level
        # the wind leaves every window: no watch once the hold (120 s) is over
        model.add_state(NS, state_view(_wind_state(T0 + 300, 12.0, 278.0)))
        assert wait_for(page, f"document.querySelector('{SEL}').dataset.watch === 'off'", 20)
        got = _texts(page)
        assert got["watches"] == [] and got["deck"].startswith("Deck wind 12.0 m/s from 278°")
        # a watch's text from the network is shown with hidden characters escaped
        model.add_state(NS, state_view(_wind_state(T0 + 600, 7.9, 278.0,
                                                   "V8 lock-in wind \u202eEKAUQ\n")))
        assert wait_for(page, f"document.querySelector('{SEL} .wind .watch')", 20)
        (text,) = _texts(page)["watches"]
        assert "\u202e" not in text and "\n" not in text and "\\u202e" in text
        page.close()
