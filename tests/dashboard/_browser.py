"""Helpers for the dashboard's browser tests: Debian's Chromium driven by Playwright, and the
dashboard as a subprocess. A missing browser, driver or plotting library is a test failure, never a
skip: CI must run these tests (.ci/run installs chromium)."""

from __future__ import annotations

import os
import selectors
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from conftest import ROOT, vivride_cmd

CHROMIUM = "/usr/bin/chromium"
#: The flags this machine needs (no GPU, no network beyond loopback, nothing in the background).
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SCREENSHOTS = Path(os.environ.get("VIVRIDE_SCREENSHOTS", ROOT / "out" / "dashboard"))


def require_browser() -> None:
    if not Path(CHROMIUM).is_file():
        pytest.fail(f"Debian's chromium is not installed ({CHROMIUM}); the browser tests must run: "
                    "`.ci/run` installs it (as root: apt-get update && apt-get install -y chromium)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError as exc:
        pytest.fail(f"playwright is not installed ({exc}); run scripts/setup.sh (requirements.lock pins it)")
    from vivride_ros.dashboard.server import plot_library_missing

    missing = plot_library_missing()
    if missing:
        pytest.fail(missing)


@contextmanager
def chromium(width: int = 1400, height: int = 1000) -> Iterator[Any]:
    """A fresh headless Chromium (new empty user-data-dir) as a Playwright browser context."""
    require_browser()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="vivride-chromium-") as profile, sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=FLAGS,
            viewport={"width": width, "height": height})
        try:
            yield ctx
        finally:
            ctx.close()


def start_dashboard(*args: str, timeout: float = 60.0) -> tuple[subprocess.Popen[str], str]:
    """`vivride dashboard ARGS` in the background; returns it and the URL it printed."""
    p = subprocess.Popen(vivride_cmd("dashboard", *args), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    sel = selectors.DefaultSelector()
    assert p.stdout is not None
    sel.register(p.stdout, selectors.EVENT_READ)
    line = p.stdout.readline() if sel.select(timeout) else ""
    if "http://" not in line:
        p.kill()
        out, err = p.communicate(timeout=10)
        pytest.fail(f"vivride dashboard did not start: {line}{out}{err[-2000:]}")
    return p, line[line.index("http://"):].split()[0]


def wait_for(page: Any, js: str, timeout: float, arg: Any = None) -> bool:
    """Poll ``js`` (an expression of ``arg``) in the page until truthy or ``timeout`` s passed."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if page.evaluate(f"(arg) => {{ try {{ return !!({js}); }} catch (e) {{ return false; }} }}", arg):
            return True
        time.sleep(0.1)
    return False


def panel(ns: str) -> str:
    """CSS selector of the panel of namespace ``ns``."""
    return f'.panel[data-ns="{ns}"]'


def stop(p: subprocess.Popen[str] | None, timeout: float = 20.0) -> tuple[str, str]:
    """SIGINT, then kill after ``timeout``; returns (stdout, stderr)."""
    if p is None:
        return "", ""
    if p.poll() is None:
        p.send_signal(2)
    try:
        return p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.communicate(timeout=10)


def hold_stream(src: str, port: int) -> socket.socket:
    """An event-stream request to 127.0.0.1:``port`` from address ``src`` (any of 127.0.0.0/8)
    that never reads what it is sent: a client holding a stream slot."""
    s = socket.socket()
    s.bind((src, 0))
    s.connect(("127.0.0.1", port))
    s.sendall(b"GET /api/events HTTP/1.1\r\nHost: x\r\n\r\n")
    return s
