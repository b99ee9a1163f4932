"""Review mode (`vivride dashboard --bag`) on a `vivride replay --out` file, without a browser.

Oracles: the offline replay's own change list (`vivride replay --json`: levels, bands and times)
and the scenario's truth sidecar (deck_3 drops out from 300 to 480 s)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from conftest import ROOT, run, vivride_cmd
from vivride_ros.dashboard.review import ReviewError, load_recording

BAG = ROOT / "bags" / "sensor_faults.mcap"


@pytest.fixture(scope="module")
def replayed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    out = tmp_path_factory.mktemp("review") / "sensor_faults_out.mcap"
    res = run(vivride_cmd("replay", str(BAG), "--out", str(out), "--json"), timeout=180)
    assert res.returncode == 0, res.stderr
    return out, [json.loads(x) for x in res.stdout.splitlines() if x.startswith("{")]


def test_review_shows_every_advisory_change_of_the_replay_at_its_time(replayed, ros_env) -> None:
    out, changes = replayed
    model = load_recording(out)
    assert list(model.panels) == [""]  # replay --out writes the default namespace
    # the bridge named as the live node names it: the bridge file's own name (bridge_name empty)
    bridge = yaml.safe_load((ROOT / "config" / "bridge.yaml").read_text())["name"]
    assert model.snapshot()["bridges"][0]["bridge"] == bridge
    events = [e for e in reversed(model.snapshot()["bridges"][0]["events"]) if e["level_name"]]
    got = [(round(e["t"], 3), e["level_name"], e["min_speed_kmh"], e["max_speed_kmh"]) for e in events]
    want = [(c["t"], c["level"], c["min_speed_kmh"], c["max_speed_kmh"]) for c in changes]
    assert got == want
    for c in changes:  # the advisory in force at each change time, and just before the next
        a = model.snapshot(c["t"])["bridges"][0]["advisory"]
        assert (a["level_name"], a["min_speed_kmh"]) == (c["level"], c["min_speed_kmh"])


def test_review_shows_the_dead_sensor_failing_only_while_it_is_dead(replayed, ros_env) -> None:
    out, _ = replayed
    truth = json.loads(BAG.with_suffix(".truth.json").read_text())
    t0 = truth["start_unix_s"]
    model = load_recording(out, ["/"])

    def deck(t: float, sensor: str) -> str:
        h = {s["id"]: s for s in model.snapshot(t0 + t)["bridges"][0]["health"]}
        return h[sensor]["level_name"]

    assert deck(250, "deck_3") == "OK"
    assert deck(400, "deck_3") in ("ERROR", "STALE") and deck(400, "deck_1") == "OK"
    assert deck(600, "deck_3") in ("OK", "WARN")  # back, no longer failing
    rows = model.history("")["rows"]
    assert len(rows) > 100 and max(r["modes"][k]["a"] or 0 for r in rows for k in r["modes"]) == pytest.approx(0.3, rel=0.1)
    # The trend speaks in the bridge file's modes (VivMode's bridge_mode_name/_frequency_hz, written
    # by replay --out as the node publishes them): the VIV mode of the truth sidecar by its name.
    import yaml

    f_viv = truth["viv"]["components"][0]["mode_frequency_hz"]
    bridge = yaml.safe_load((ROOT / "config" / "bridge.yaml").read_text())
    name = next(m["name"] for m in bridge["modes"] if m["frequency_hz"] == f_viv)
    hot = {r["modes"][k]["lb"] for r in rows for k in r["modes"] if r["modes"][k]["hot"]}
    assert f"{name} {f_viv:.3f} Hz" in hot, hot


def test_review_refuses_a_recording_without_vivride_outputs_or_a_missing_namespace(replayed, ros_env) -> None:
    with pytest.raises(ReviewError, match="no vivride advisory or VIV-state topic"):
        load_recording(BAG)
    with pytest.raises(ReviewError, match="namespace"):
        load_recording(replayed[0], ["/bridge_z"])


def test_review_page_slider_shows_each_state_and_saves_screenshots(replayed) -> None:
    """In the browser: the slider selects a time; NORMAL, SPEED_LIMIT and CLOSURE are shown at the
    times the replay says, each saved as a screenshot; deck_3 shows failing while dead."""
    from _browser import SCREENSHOTS, chromium, panel, start_dashboard, stop, wait_for

    out, changes = replayed
    truth = json.loads(BAG.with_suffix(".truth.json").read_text())
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    dash, url = start_dashboard("--bag", str(out), "--port", "0")
    seen: dict[str, str] = {}
    try:
        with chromium() as browser:
            page = browser.new_page()
            page.goto(url)
            assert wait_for(page, "document.body.dataset.conn === 'open' && !document.querySelector('#review').hidden", 20)
            lo, hi = page.evaluate("[Number(slider.min), Number(slider.max)]")
            assert lo <= changes[0]["t"] and hi >= changes[-1]["t"]

            def select(t: float) -> None:  # what dragging the slider does
                page.evaluate("t => { slider.value = String(t); slider.dispatchEvent(new Event('input')); }", t)
                assert wait_for(page, "document.body.dataset.reviewT === String(arg)", 10, t)

            for c in changes:
                if c["level"] in seen:
                    continue
                t = int(c["t"]) + 1  # slider steps are whole seconds
                select(t)
                shown = page.evaluate("s => document.querySelector(s).dataset.level", panel("/"))
                want = next(x["level"] for x in reversed(changes) if x["t"] <= t)
                assert shown == want
                path = SCREENSHOTS / f"review_{shown}.png"
                page.locator(panel("/")).screenshot(path=str(path))
                seen[shown] = str(path)
            select(int(truth["start_unix_s"]) + 400)
            row = f"{panel('/')} tr[data-kind=sensor][data-id=deck_3]"
            assert page.evaluate("s => document.querySelector(s).classList.contains('failing')", row)
    finally:
        stop(dash)
    assert sorted(seen) == ["CLOSURE", "NORMAL", "SPEED_LIMIT"]
    for path in seen.values():
        assert Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and Path(path).stat().st_size > 20_000
