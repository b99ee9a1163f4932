"""Recordings whose true deck shape differs from the configured one (issue 15).

Each case is a short lock-in (:func:`~vivride_ros.scenarios.library.single_mode_lockin`: quiet
30 s, growth to 0.3 m in 60 s, hold 210 s, decay 30 s; 5.5 min, the deck moving in the default
bridge's 0.328 Hz mode, 8 half-waves over 1650 m) written with its truth sidecar, plus the
sensors file and, where the bridge model is the fault, the bridge file a user would have:

* ``correct``: the shipped model (the no-regression case);
* ``fe_wrong_length``: a finite-element export of 6 modes over 1200 m (mode ``M<k>`` has ``k``
  half-waves; M5 at 0.33 Hz), with the three shipped sensors inside that span;
* ``swapped_modes``: the shipped bridge with the shapes of V8 and V9 swapped;
* ``sign_inverted``: ``deck_3`` mounted upside down (:class:`~.synth.Gain` -1);
* ``scaled_2x``: ``deck_1`` reading twice the motion (:class:`~.synth.Gain` 2).

Used by the tests (tests/test_shape_check.py) and bench/bench_modeshape.py.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import CONFIG_DIR
from .library import single_mode_lockin
from .synth import Gain, LevelRule
from .writer import write_scenario, write_sensors_file

MODEL_FAULT_CASES = ("correct", "fe_wrong_length", "swapped_modes", "sign_inverted", "scaled_2x")
#: The lock-in of every case (keyword arguments of single_mode_lockin).
LOCKIN = dict(peak_amplitude_m=0.3, quiet_s=30.0, grow_s=60.0, hold_s=210.0, decay_s=30.0,
              end_quiet_s=0.0)
FE_LENGTH_M = 1200.0
FE_FREQUENCIES_HZ = (0.09, 0.14, 0.2, 0.26, 0.33, 0.41)
#: The shipped sensors inside the 1200 m span (deck_4 at 1361 m is outside it).
FE_SENSORS = {"sensor_ids": ["deck_1", "deck_2", "deck_3"], "x_m": [330.0, 825.0, 1155.0]}


def fe_bridge_yaml() -> str:
    """A bridge file with 6 tabulated modes over 1200 m, as exported from a finite-element model
    (25 points per mode; mode ``M<k>`` has ``k`` half-waves)."""
    x = np.linspace(0.0, FE_LENGTH_M, 25)
    lines = ["name: fe model", f"length_m: {FE_LENGTH_M:g}", "modes:"]
    for k, f in enumerate(FE_FREQUENCIES_HZ, start=1):
        psi = np.sin(k * np.pi * x / FE_LENGTH_M)
        lines.append(f"  - name: M{k}\n    frequency_hz: {f}\n    shape:\n"
                     f"      x_m: [{', '.join(f'{v:g}' for v in x)}]\n"
                     f"      psi: [{', '.join(f'{v:.5f}' for v in psi)}]")
    return "\n".join(lines) + "\n"


def swapped_bridge_yaml() -> str:
    """The shipped bridge file with the shapes of V8 (0.328 Hz) and V9 (0.381 Hz) swapped."""
    text = (CONFIG_DIR / "bridge.yaml").read_text()
    a = "{name: V8, frequency_hz: 0.328, half_waves: 8}"
    b = "{name: V9, frequency_hz: 0.381, half_waves: 9}"
    if a not in text or b not in text:
        raise ValueError("config/bridge.yaml: V8/V9 entries not found to swap")
    return text.replace(a, a.replace("half_waves: 8", "half_waves: 9")).replace(
        b, b.replace("half_waves: 9", "half_waves: 8"))


@dataclass(frozen=True)
class ModelFaultCase:
    """A written case: the recording, its truth and the node parameter overrides to replay it
    with (``sensors_file``; ``bridge_file`` and ``comfort_method: simulate`` when the bridge
    differs from the one the shipped comfort table was built for)."""

    name: str
    bag: Path
    truth: dict[str, Any]
    overrides: dict[str, Any]


def write_model_fault_case(name: str, directory: Path, *, level_rule: LevelRule | None = None,
                           seed: int = 11) -> ModelFaultCase:
    """Write case ``name`` (one of :data:`MODEL_FAULT_CASES`) into ``directory``."""
    if name not in MODEL_FAULT_CASES:
        raise ValueError(f"unknown case {name!r}; allowed: {', '.join(MODEL_FAULT_CASES)}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    extra: dict[str, Any] = dict(FE_SENSORS) if name == "fe_wrong_length" else {}
    extra["faults"] = {"sign_inverted": [Gain("deck_3", -1.0)],
                       "scaled_2x": [Gain("deck_1", 2.0)]}.get(name, [])
    res = single_mode_lockin(level_rule=level_rule, seed=seed, extra=extra, **LOCKIN)
    bag = directory / f"{name}.mcap"
    write_scenario(res, bag)
    sensors = write_sensors_file(res, directory / f"{name}.sensors.yaml")
    overrides: dict[str, Any] = {"sensors_file": str(sensors)}
    bridge = {"fe_wrong_length": fe_bridge_yaml, "swapped_modes": swapped_bridge_yaml}.get(name)
    if bridge is not None:
        path = directory / f"{name}.bridge.yaml"
        path.write_text(bridge())
        overrides.update(bridge_file=str(path), comfort_method="simulate")
    truth = json.loads(bag.with_suffix(".truth.json").read_text())
    return ModelFaultCase(name, bag, truth, overrides)
