#!/usr/bin/env bash
# Regenerate the scenario recordings in bags/ (MCAP + truth sidecars) with the shipped settings.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
V="$ROOT/.venv/bin/vivride"
"$V" synth --all --out-dir "$ROOT/bags"
# The demo recording gets a longer quiet tail, so the advisory's 300 s de-escalation hold ends
# inside it and the timeline shows the return to NORMAL.
"$V" synth single_mode_lockin --set end_quiet_s=480 --out "$ROOT/bags/single_mode_lockin.mcap"
