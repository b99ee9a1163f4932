"""Time and memory of every former attack of issue 13, each in its own process.

Each attack is a file or configuration crafted by tests/hostile/craft.py (or a recording from
bags/ rewritten), run through the CLI as a user would (``vivride replay`` / ``play`` / ``node``)
or through one library call. Each run gets a wall-clock limit (``--timeout``, default 120 s)
and an address-space limit (``--max-gib``, default 8); what it cost and how it ended is
printed: wall time, peak RSS, exit status, and the last line it wrote.

``--baseline DIR`` runs the same attacks against another source tree side by side, e.g. the
code before the fix: ``git archive <rev> | tar -x -C /tmp/base`` then
``--baseline /tmp/base`` (the tree's ``vivride_ros`` is put first on PYTHONPATH; the venv is
this one). Run: ``.venv/bin/python bench/bench_attacks.py [--only NAME..] [--baseline DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "hostile"))

import craft  # noqa: E402

PY = sys.executable
VIVRIDE = [PY, "-m", "vivride_ros.cli"]
BAGS = ROOT / "bags"


def build(tmp: Path) -> dict[str, tuple[str, list[str]]]:
    """name -> (what it is, command)."""
    from vivride_ros.bag.cdr_fast import decode_acceleration_block
    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    lockin, imu = BAGS / "single_mode_lockin.mcap", BAGS / "imu_single_mode.mcap"
    out: dict[str, tuple[str, list[str]]] = {}

    code_rate = (
        "import numpy as np, resource\n"
        "from vivride_ros.runtime import build_pipeline\n"
        "from vivride_ros.settings import load_node_yaml\n"
        "p = build_pipeline(load_node_yaml()).pipeline\n"
        "for s in ('deck_1','deck_2','deck_3'):\n"
        "    p.add_block(s, 1.767e9, {fs}, np.zeros(100), ['z'])\n"
        "p.step(1.767e9 + 10)\n"
        "print('survived', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024, 'MB')\n")
    out["rate_1e9"] = ("three blocks at 1e9 Hz from configured sensors",
                       [PY, "-c", code_rate.format(fs="1e9")])
    out["rate_1e6"] = ("three blocks at 1e6 Hz (memory per sensor)",
                       [PY, "-c", code_rate.format(fs="1e6")])

    seen: set[str] = set()

    def first_50_5(m):  # noqa: ANN001, ANN202
        b = decode_acceleration_block(m.data)
        if b.frame_id in seen:
            return [(m.log_time_ns, m.data)]
        seen.add(b.frame_id)
        return [(m.log_time_ns, craft.block_cdr(b.frame_id, b.stamp_ns, 50.5,
                                                b.samples.ravel().tolist(), b.axis_names,
                                                b.sequence))]

    p = craft.rewrite(lockin, tmp / "first_50_5.mcap", first_50_5)
    out["first_block_50_5"] = ("first block per sensor at 50.5 Hz (CLOSURE due)",
                               VIVRIDE + ["replay", str(p), "--quiet"])
    last = [None]

    def bad_imu(m):  # noqa: ANN001, ANN202
        o = [(m.log_time_ns, m.data)]
        if last[0] is None or m.log_time_ns - last[0] >= 60 * 10**9:
            last[0] = m.log_time_ns
            o.append((m.log_time_ns, b"\x00\x01\x00\x00" + b"\x00" * 8))
        return o

    p = craft.rewrite(imu, tmp / "bad_imu.mcap", bad_imu)
    out["bad_imu_every_60s"] = ("a 12-byte Imu every 60 s (CLOSURE due at 160 s)",
                                VIVRIDE + ["replay", str(p), "--quiet"])
    for name, shift in (("log_time_1970", "1970"), ("log_time_30_days_late", "late")):
        n = [0]

        def wild(m, shift=shift, n=n):  # noqa: ANN001, ANN202
            n[0] += 1
            if n[0] == 5000:
                log = 123_456_789 if shift == "1970" else m.log_time_ns + 30 * 86400 * 10**9
                return [(log, m.data)]
            return [(m.log_time_ns, m.data)]

        p = craft.rewrite(lockin, tmp / f"{name}.mcap", wild)
        out[name] = (f"one message logged {'at 1970' if shift == '1970' else '30 days late'}",
                     VIVRIDE + ["replay", str(p), "--quiet"])
    out["zstd_bomb"] = ("32 KB MCAP, a chunk of 1 GiB of zeros",
                        VIVRIDE + ["replay", str(craft.zstd_bomb(tmp / "bomb.mcap")), "--quiet"])
    out["zstd_bomb_cut"] = ("the bomb, cut inside its chunk",
                            VIVRIDE + ["replay", str(craft.zstd_bomb(tmp / "bomb_cut.mcap", cut=True)),
                                       "--quiet"])
    out["chunk_index_x400"] = ("400 repeated chunk-index entries (34 KB)",
                               VIVRIDE + ["replay", str(craft.repeated_chunk_index(tmp / "dup.mcap")),
                                          "--quiet"])
    fifo = tmp / "fifo.mcap"
    os.mkfifo(fifo)
    out["fifo"] = ("a FIFO given as the bag", VIVRIDE + ["replay", str(fifo)])
    bomb = tmp / "bomb_node.yaml"
    bomb.write_text(craft.billion_laughs_node_yaml())
    out["billion_laughs"] = (f"{bomb.stat().st_size}-byte node.yaml, billion laughs",
                             VIVRIDE + ["replay", str(lockin), "--params", str(bomb)])
    deep = tmp / "deep_sensors.yaml"
    deep.write_text(f"sensors: {craft.deep_list()}\n")
    out["deep_sensors_yaml"] = ("20k-deep list in sensors.yaml",
                                VIVRIDE + ["replay", str(lockin), "--sensors", str(deep)])
    bag_dir = tmp / "deep_meta"
    bag_dir.mkdir()
    shutil.copy(lockin, bag_dir / "x_0.mcap")
    (bag_dir / "metadata.yaml").write_text(f"rosbag2_bagfile_information: {craft.deep_list()}\n")
    out["deep_metadata_yaml"] = ("20k-deep list in a rosbag2 metadata.yaml",
                                 VIVRIDE + ["replay", str(bag_dir)])
    out["deep_qos_play"] = ("20k-deep MCAP QoS metadata, `vivride play`",
                            VIVRIDE + ["play", str(craft.deep_qos(tmp / "qos.mcap")), "--rate", "0"])
    for name, body in (("half_waves_1e9", None), ("window_1e9", "estimator:\n      window_s: 1.0e+9"),
                       ("reorder_1e7", "estimator:\n      reorder_s: 1.0e+7"),
                       ("hold_7200_period_0.1", "hold_s: 7200.0\n    update_period_s: 0.1")):
        if body is None:
            b = tmp / "bridge.yaml"
            b.write_text("name: x\nlength_m: 1650\nmodes:\n  - {name: m, frequency_hz: 0.328, "
                         "half_waves: 1.0e+9}\n")
            out[name] = ("bridge mode with 1e9 half-waves",
                         VIVRIDE + ["replay", str(lockin), "--bridge", str(b), "--quiet"])
            continue
        y = tmp / f"{name}.yaml"
        y.write_text("/**:\n  ros__parameters:\n    " + body + "\n")
        out[name] = (name.replace("_", " "), VIVRIDE + ["replay", str(lockin), "--params", str(y),
                                                        "--quiet"])
    allbad = tmp / "all_bad.mcap"
    allbad.write_bytes(craft.mcap_file(craft.chunked(
        craft.block_stream(40, sensors=("deck_1", "deck_2"), rate_of=lambda k, j: 0.0), 20),
        craft.block_tables()))
    out["all_rejected"] = ("every block at 0 Hz", VIVRIDE + ["replay", str(allbad), "--quiet"])
    out["cut_magic"] = ("finished file, 3 bytes of its trailing magic cut",
                        VIVRIDE + ["replay", str(craft.cut_magic(tmp / "cut.mcap", 3)), "--quiet"])
    out["schema_this"] = ("a schema named this/x/Y, `vivride play`",
                          VIVRIDE + ["play", str(craft.weird_schema(tmp / "zen.mcap")), "--rate", "0"])
    outside = tmp / "outside_bag"
    outside.mkdir()
    (outside / "metadata.yaml").write_text(json.dumps(
        {"rosbag2_bagfile_information": {"relative_file_paths": [str(lockin)]}}))
    out["metadata_abs_path"] = ("metadata.yaml naming a file outside the bag",
                                VIVRIDE + ["replay", str(outside), "--quiet"])
    state = tmp / "state.json"
    state.write_text('{"current":"CLOSURE"}')
    out["corrupt_state_node"] = ("node started with state.json {\"current\":\"CLOSURE\"} (8 s)",
                                 ["timeout", "-s", "INT", "8", *VIVRIDE, "node", "--ros-args",
                                  "-p", f"state_file:={state}"])
    return out


def measure(cmd: list[str], pythonpath: str | None, timeout: float, max_gib: float,
            cwd: Path) -> dict[str, object]:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    limit = int(max_gib * 2**30)

    def pre() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        os.setsid()

    wrapper = ("import json, resource, subprocess, sys, time\n"
               "t = time.monotonic()\n"
               "try:\n"
               "    r = subprocess.run(sys.argv[2:], capture_output=True, text=True, timeout=float(sys.argv[1]))\n"
               "    rc, out = r.returncode, (r.stdout + r.stderr)\n"
               "except subprocess.TimeoutExpired as e:\n"
               "    rc, out = 'timeout', ''\n"
               "print(json.dumps({'wall_s': time.monotonic() - t, 'rc': rc,\n"
               "                  'rss_mb': resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,\n"
               "                  'tail': [ln for ln in out.splitlines() if ln.strip()][-3:]}))\n")
    res = subprocess.run([PY, "-c", wrapper, str(timeout), *cmd], capture_output=True, text=True,
                         env=env, cwd=cwd, preexec_fn=pre, timeout=timeout + 60)
    try:
        return json.loads(res.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        return {"wall_s": float("nan"), "rc": "?", "rss_mb": float("nan"),
                "tail": res.stderr.splitlines()[-3:]}


def _short(r: dict[str, object]) -> str:
    tail = " | ".join(str(t) for t in r["tail"])
    tail = tail if len(tail) < 110 else tail[:107] + "..."
    return f"{r['wall_s']:7.1f} s {r['rss_mb']:7.0f} MB  rc={r['rc']!s:<7} {tail}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", metavar="DIR", help="a source tree to compare against")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these attacks")
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--max-gib", type=float, default=8.0)
    ap.add_argument("--json", action="store_true", help="print one JSON object at the end")
    args = ap.parse_args()
    results: dict[str, dict[str, object]] = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        attacks = build(tmp)
        run_dir = tmp / "cwd"
        run_dir.mkdir()
        for name, (what, cmd) in attacks.items():
            if args.only and name not in args.only:
                continue
            print(f"== {name}: {what}", flush=True)
            row: dict[str, object] = {"what": what}
            if args.baseline:
                row["baseline"] = measure(cmd, str(Path(args.baseline).resolve()), args.timeout,
                                          args.max_gib, run_dir)
                print(f"   baseline {_short(row['baseline'])}", flush=True)
            row["this"] = measure(cmd, str(ROOT), args.timeout, args.max_gib, run_dir)
            print(f"   this     {_short(row['this'])}", flush=True)
            results[name] = row
    if args.json:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
