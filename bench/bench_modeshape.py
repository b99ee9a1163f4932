"""Benchmark of the mode-shape check (issue 15): MAC and amplitude error per case, side by side.

Each case is a recording whose true deck shape differs from the configured one
(vivride_ros.scenarios.model_faults), plus the real Bergsøysund ambient record with a 0.15 m VIV
injected in the configured shape, replayed through the node's pipeline. During the steady hold
(the true amplitude constant over the whole analysis window) it prints, per case: the MAC of the
measured shape with the matched mode, the best-fitting configured mode, whether the check
passed, what /diagnostics names, and the amplitude errors against the truth of the least-squares
fit on the configured shape alone (what the estimator did before this check), of the estimate
now and of the conservative amplitude the advisory uses (estimate + 2 sigma). Last, the cost of
the combination per peak, new vs old, measured side by side.

    .venv/bin/python bench/bench_modeshape.py
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from vivride_ros.commands.synth import level_rule_for
from vivride_ros.comfort.bridge import load_bridge
from vivride_ros.estimation import load_sensors
from vivride_ros.estimation.modeshape import (
    Mode,
    ShapeCandidate,
    antinode_amplitude,
    modal_fit,
    wave_family,
)
from vivride_ros.replay import replay
from vivride_ros.scenarios.model_faults import MODEL_FAULT_CASES, write_model_fault_case
from vivride_ros.scenarios.synth import VivComponent, inject_viv, load_bergsoysund
from vivride_ros.scenarios.writer import write_scenario, write_sensors_file
from vivride_ros.settings import load_node_yaml

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def _ls_only(tr, x_of: dict[str, float], bridge) -> float:  # noqa: ANN001
    """Least squares on the configured shape alone, from the published ODS (the old estimate)."""
    if tr.bridge_mode_index < 0:
        return max(tr.sensor_amplitude_m)
    c = np.asarray(tr.sensor_amplitude_m) * np.exp(1j * np.asarray(tr.sensor_phase_rad))
    psi = bridge.modes[tr.bridge_mode_index].psi(np.array([x_of[s] for s in tr.sensor_ids]))
    return float(abs(psi @ c) / (psi @ psi))


def _bergsoysund(directory: Path, rule) -> tuple[Path, dict, dict] | None:  # noqa: ANN001
    npz = SHARED / "bergsoysund_2014-11-16_ambient_10hz.npz"
    if not npz.exists():
        return None
    amb = load_bergsoysund(npz)
    comp = VivComponent(load_bridge().modes[7], [(120.0, 0.0), (240.0, 0.15), (900.0, 0.15),
                                                (1020.0, 0.0)], [(0.0, 0.328)])
    res = inject_viv(amb, [comp], level_rule=rule)
    bag = directory / "bergsoysund_viv.mcap"
    write_scenario(res, bag, block_s=1.0)
    sensors = write_sensors_file(res, directory / "bergsoysund.sensors.yaml")
    truth = json.loads(bag.with_suffix(".truth.json").read_text())
    return bag, truth, {"sensors_file": str(sensors)}


def _row(name: str, bag: Path, truth: dict, overrides: dict) -> str:
    settings = load_node_yaml(None, overrides)
    x_of = {c.id: c.x_m for c in load_sensors(settings.path("sensors_file"))}
    bridge = load_bridge(settings.path("bridge_file"))
    peak = max(p["amplitude_m"] for p in truth["viv"]["timeline"])
    steady: list[tuple] = []
    named: set[str] = set()

    def on_step(out) -> None:  # noqa: ANN001
        for h in out.sensor_health:
            if "inverted" in h.message or "scaled by" in h.message:
                named.add(f"{h.sensor_id}: {h.message.split(':')[0]}")
        t_rel = out.time_s - truth["start_unix_s"]
        tl = [p["amplitude_m"] for p in truth["viv"]["timeline"] if t_rel - 120 < p["t_s"] <= t_rel]
        if out.dominant_index < 0 or not tl or min(tl) < 0.999 * peak or out.decision is None:
            return
        tr = out.tracks[out.dominant_index]
        steady.append((tr, out.decision.amplitude_m, _ls_only(tr, x_of, bridge)))
        if not tr.shape_ok:
            named.add(tr.shape_note.split("; amplitude")[0])

    replay(bag, settings, on_step=on_step)
    if not steady:
        return f"{name:18} (no steady hold)"
    tr = steady[-1][0]
    macs = np.array([s[0].shape_mac for s in steady])
    est = np.array([s[0].amplitude_m / peak - 1 for s in steady]) * 100
    used = np.array([s[1] / peak - 1 for s in steady]) * 100
    old = np.array([s[2] / peak - 1 for s in steady]) * 100
    best = (f"{bridge.modes[tr.best_mode_index].name}:{tr.best_mode_mac:.2f}"
            if tr.best_mode_index >= 0 else "-")
    return (f"{name:18} {np.nanmedian(macs):6.3f} {best:>9} {str(tr.shape_ok):>6} "
            f"{np.median(old):+8.1f} {np.median(est):+8.1f} {used.min():+7.1f}..{used.max():+5.1f}"
            f"\n{'':20}{' | '.join(sorted(named)) or 'nothing flagged'}")


def cost_ratio(n: int = 3000) -> None:
    rng = np.random.default_rng(0)
    x = np.array([0.2, 0.5, 0.7, 0.825])
    cands = [ShapeCandidate(j, np.sin(k * np.pi * x)) for j, k in ((6, 7), (7, 8), (8, 9))]
    cs = [(rng.standard_normal(4) + 1j * rng.standard_normal(4)) for _ in range(64)]
    sig = np.full(4, 1e-3)
    wave = wave_family(Mode(0.328, lambda v: 0.0, length_m=1.0, half_waves=8), x)
    t = time.perf_counter()
    for i in range(n):
        antinode_amplitude(cs[i % 64], sig, cands[1].psi, 1.0)
    t_old = (time.perf_counter() - t) / n
    t = time.perf_counter()
    for i in range(n):
        modal_fit(cs[i % 64], sig, cands, 7, wave=wave)
    t_new = (time.perf_counter() - t) / n
    print(f"\ncost per peak (4 sensors, 3 candidate modes, random shapes, so every explanation "
          f"is tried, {wave.points} standing waves included): "
          f"old {1e6 * t_old:.0f} us, new {1e6 * t_new:.0f} us, ratio {t_new / t_old:.1f}x "
          f"(an update is ~1.5 ms for its spectra)")


def main() -> None:
    rule = level_rule_for(load_node_yaml())
    print("# Mode-shape check: steady hold of each case (amplitude errors vs the truth, %)")
    print(f"{'case':18} {'MAC':>6} {'best':>9} {'ok':>6} {'LS-only':>8} {'estim.':>8} "
          f"{'used (A+2sd)':>14}\n{'':20}what /diagnostics names")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for name in MODEL_FAULT_CASES:
            case = write_model_fault_case(name, d / name, level_rule=rule)
            print(_row(name, case.bag, case.truth, case.overrides), flush=True)
        b = _bergsoysund(d, rule)
        if b is not None:
            print(_row("bergsoysund+viv", *b), flush=True)
        else:
            print("bergsoysund+viv    (../shared/data not found)")
    print("\nLS-only: least squares on the configured shape alone (the estimate before issue 15);"
          " best: name:MAC of the best-fitting configured mode near the frequency.")
    cost_ratio()


if __name__ == "__main__":
    main()
