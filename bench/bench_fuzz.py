"""The fuzz suite (tests/hostile/test_fuzz.py) at many times its CI size, with limits.

Each property runs in its own pytest process with ``VIVRIDE_FUZZ_SCALE`` (default 20: 200 000
cases per seeded sweep, 20x the Hypothesis examples), ``VIVRIDE_FUZZ_DEADLINE_S`` (10: a
Hypothesis example or a sweep case slower than that fails) and an address-space limit. The
targets of issue 13: no crash, no case over 10 s, no process over 500 MB. Printed per
property: cases, wall time, peak RSS and the slowest case.

Run: ``.venv/bin/python bench/bench_fuzz.py [--scale 20] [--only NAME..]``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SUITE = ROOT / "tests" / "hostile" / "test_fuzz.py"
MAX_RSS_MB = 500.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=20.0)
    ap.add_argument("--deadline", type=float, default=10.0, help="slowest allowed case, s")
    ap.add_argument("--only", nargs="+", metavar="NAME")
    args = ap.parse_args()
    names = re.findall(r"^def (test_\w+)", SUITE.read_text(), re.M)
    env = dict(os.environ, VIVRIDE_FUZZ_SCALE=str(args.scale),
               VIVRIDE_FUZZ_DEADLINE_S=str(args.deadline))
    failed = 0
    print(f"{'property':<78} {'wall s':>7} {'RSS MB':>7} {'slowest case s':>14}  result")
    for name in names:
        if args.only and name not in args.only:
            continue
        report = ROOT / ".fuzz_report.json"
        report.unlink(missing_ok=True)
        t0 = time.monotonic()
        res = subprocess.run(
            [sys.executable, "-c",
             "import json, resource, subprocess, sys\n"
             "r = subprocess.run(sys.argv[1:])\n"
             "print(json.dumps({'rc': r.returncode, 'rss_mb': "
             "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))\n",
             sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-x",
             f"{SUITE}::{name}"],
            capture_output=True, text=True, env={**env, "VIVRIDE_FUZZ_REPORT": str(report)},
            cwd=ROOT)
        wall = time.monotonic() - t0
        meta = json.loads(res.stdout.strip().splitlines()[-1])
        slowest = json.loads(report.read_text()).get("slowest_s", float("nan")) \
            if report.exists() else float("nan")
        report.unlink(missing_ok=True)
        ok = meta["rc"] == 0 and meta["rss_mb"] <= MAX_RSS_MB and not slowest > args.deadline
        failed += not ok
        print(f"{name:<78} {wall:7.1f} {meta['rss_mb']:7.0f} {slowest:14.4f}  "
              f"{'ok' if ok else 'FAIL'}", flush=True)
        if meta["rc"] != 0:
            print("\n".join(res.stdout.splitlines()[-30:]))
    print(f"scale {args.scale:g}: {failed} propert{'y' if failed == 1 else 'ies'} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    resource.setrlimit(resource.RLIMIT_AS, (4 * 2**30, 4 * 2**30))
    sys.exit(main())
