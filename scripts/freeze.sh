#!/usr/bin/env bash
# Regenerate requirements.lock from .venv: exact pins of every distribution pip installed.
# The ROS wheels also carry egg-info records of their inner packages (std_msgs, rclpy, ...): those
# have no INSTALLER record and are not on PyPI, so they are left out.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
{
  echo "# Exact pins of everything in .venv; regenerate with scripts/freeze.sh"
  "$ROOT/.venv/bin/python" -m pip inspect 2>/dev/null | "$ROOT/.venv/bin/python" -c '
import json, sys
rows = []
for dist in json.load(sys.stdin)["installed"]:
    name, version = dist["metadata"]["name"], dist["metadata"]["version"]
    if dist.get("installer") == "pip" and not name.lower().startswith("vivride") and name.lower() != "pip":
        rows.append(f"{name}=={version}")
print("\n".join(sorted(rows, key=str.lower)))'
} > "$ROOT/requirements.lock"
