#!/usr/bin/env python3
"""Vendor the dashboard's third-party web assets (uPlot) from the npm registry, pinned and checked.

Called by scripts/setup.sh. For each package of vivride_ros/dashboard/vendor.json: ``npm pack
NAME@VERSION`` (the ordinary npm client) into a temporary folder, the tarball's SHA-512 compared
with the pinned Subresource-Integrity value (a mismatch stops here), and only the listed files
extracted into vivride_ros/dashboard/static/vendor/ (gitignored), with the licence beside them.
Idempotent: when the stamp and the files' SHA-256 match, nothing is fetched (works offline).

Exit status: 0 done or up to date; 1 integrity or extraction failure; 3 npm not available.
"""

from __future__ import annotations

import base64
import hashlib
import json
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PINS = ROOT / "vivride_ros" / "dashboard" / "vendor.json"
DEST = ROOT / "vivride_ros" / "dashboard" / "static" / "vendor"
STAMP = DEST / ".vendor-stamp.json"


def say(text: str) -> None:
    print(f"vivride setup: {text}", file=sys.stderr)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def sri_sha512(path: Path) -> str:
    return "sha512-" + base64.b64encode(hashlib.sha512(path.read_bytes()).digest()).decode()


def up_to_date(pkgs: list[dict], stamp: dict) -> bool:
    for pkg in pkgs:
        entry = stamp.get(f"{pkg['name']}@{pkg['version']}")
        if not entry or entry.get("integrity") != pkg["integrity"]:
            return False
        for out in pkg["files"].values():
            f = DEST / out
            if not f.is_file() or sha256(f) != entry["files"].get(out):
                return False
    return True


def fetch(pkg: dict, tmp: Path) -> Path:
    spec = f"{pkg['name']}@{pkg['version']}"
    res = subprocess.run(["npm", "pack", spec, "--pack-destination", str(tmp), "--json", "--ignore-scripts"],
                         capture_output=True, text=True, timeout=300)
    if res.returncode != 0:
        raise RuntimeError(f"npm pack {spec} failed: {res.stderr.strip()[-800:]}")
    info = json.loads(res.stdout)
    return tmp / info[0]["filename"]


def main() -> int:
    pkgs = json.loads(PINS.read_text(encoding="utf-8"))["packages"]
    try:
        stamp = json.loads(STAMP.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        stamp = {}
    if up_to_date(pkgs, stamp):
        return 0
    if shutil.which("npm") is None:
        say("npm not found: cannot vendor the dashboard's plotting library (uPlot); the dashboard "
            "will show no trend plots. Install it (apt-get install -y npm) and re-run scripts/setup.sh")
        return 3
    DEST.mkdir(parents=True, exist_ok=True)
    new_stamp: dict = {}
    with tempfile.TemporaryDirectory(prefix="vivride-vendor-") as tmpdir:
        tmp = Path(tmpdir)
        for pkg in pkgs:
            spec = f"{pkg['name']}@{pkg['version']}"
            say(f"vendoring {spec} for the dashboard (npm pack, integrity-checked)")
            try:
                tgz = fetch(pkg, tmp)
            except (RuntimeError, OSError, ValueError, subprocess.TimeoutExpired) as exc:
                say(f"ERROR: {exc}")
                return 1
            got = sri_sha512(tgz)
            if got != pkg["integrity"]:
                say(f"ERROR: {spec}: integrity mismatch (pinned {pkg['integrity']}, got {got}); not installed")
                return 1
            files = {}
            with tarfile.open(tgz, "r:gz") as tar:
                for member, out in pkg["files"].items():
                    info = tar.getmember(member)
                    if not info.isfile():
                        say(f"ERROR: {spec}: {member} is not a regular file")
                        return 1
                    data = tar.extractfile(info).read()  # type: ignore[union-attr]
                    part = DEST / (out + ".part")
                    part.write_bytes(data)
                    part.replace(DEST / out)
                    files[out] = hashlib.sha256(data).hexdigest()
            new_stamp[spec] = {"integrity": pkg["integrity"], "licence": pkg["licence"], "files": files}
    STAMP.write_text(json.dumps(new_stamp, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
