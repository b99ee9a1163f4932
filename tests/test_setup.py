"""Set-up from README's two commands: from a clean clone, idempotent, and self-repairing."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from conftest import ROOT, run


def test_setup_again_verifies_without_rebuilding() -> None:
    res = run(["bash", str(ROOT / "scripts" / "setup.sh")], timeout=300)
    assert res.returncode == 0, res.stderr
    assert "environment ready" in res.stderr
    assert "installing" not in res.stderr and "building" not in res.stderr


def test_missing_system_tool_is_named_with_its_fix(tmp_path: Path) -> None:
    fake_bin = tmp_path / "bin"
    fake_bin.mkdir()
    for d in ("/usr/local/bin", "/usr/bin", "/bin", str(Path(os.path.realpath(shutil.which("python3.11") or "")).parent)):
        for entry in Path(d).iterdir() if Path(d).is_dir() else []:
            if entry.name != "cmake" and not (fake_bin / entry.name).exists():
                (fake_bin / entry.name).symlink_to(entry)
    env = {**os.environ, "PATH": str(fake_bin)}
    res = run(["bash", str(ROOT / "scripts" / "setup.sh")], timeout=120, env=env)
    assert res.returncode != 0
    assert "missing system tool(s): cmake" in res.stderr and "apt-get" in res.stderr


def test_readme_commands_work_from_a_clean_clone_and_a_broken_build_is_rebuilt(tmp_path: Path) -> None:
    clone = tmp_path / "vivride"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True, timeout=120)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "_ROS_WHEELS", "AMENT", "PYTHONPATH"))}
    env["PATH"] = ":".join(p for p in env.get("PATH", "").split(":") if ".venv" not in p)
    demo = run(["make", "demo"], cwd=clone, env=env, timeout=900)
    assert demo.returncode == 0, demo.stdout[-3000:] + demo.stderr[-3000:]
    assert "CLOSURE" in demo.stdout and "advisories: NORMAL" in demo.stdout
    # A half-built environment (the generated messages gone) is detected and rebuilt: from the
    # build tree the first set-up left (seconds), not by a second full build (about a minute).
    shutil.rmtree(clone / ".venv" / "lib" / "python3.11" / "site-packages" / "vivride_msgs")
    again = run(["bash", "scripts/setup.sh"], cwd=clone, env=env, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "building the vivride_msgs" in again.stderr
    assert "from its last build tree" in again.stderr and "afresh" not in again.stderr, again.stderr
    version = run([str(clone / ".venv" / "bin" / "vivride"), "--version"], cwd=tmp_path,
                  env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}, timeout=60)
    assert version.returncode == 0 and version.stdout.startswith("vivride ")
