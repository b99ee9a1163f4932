"""Random-input equivalence of the full update's rewritten numerics with a reference revision
(issue 11, per-worker throughput: every output must stay bit-identical).

bench/bench_worker.py hashes every output of three replays; this sweeps the functions that were
rewritten for speed over inputs the replays do not reach (NaN amplitudes and noise, untrusted
sensors, standing waves, no sensor; random component plans; overlapping noise peaks) and
compares each result with the reference revision's function, repr for repr (floats round-trip):

1. ``modeshape.modal_fit`` (the every-sensor fast paths, the MACs only when checkable);
2. ``Nowcaster._support_and_neighbours`` (Python floats instead of array passes), with the
   hysteresis it leaves behind;
3. ``nowcast.estimator_variance`` (one handled peak without ``maximum.at``).

The reference's module files are extracted with ``git archive`` and loaded beside this tree's.

    .venv/bin/python bench/bench_equivalence.py [--reference REV] [--cases N]
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import subprocess
import sys
import tarfile
import tempfile
import warnings
from pathlib import Path
from types import ModuleType

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _load(path: Path, name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _pair(rev: str, tmp: Path, rel: str) -> tuple[ModuleType, ModuleType]:
    """(reference, this tree) versions of module file ``rel``."""
    tar = tmp / "ref.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(tar), rev, rel], check=True)
    with tarfile.open(tar) as tf:
        tf.extractall(tmp / "ref", filter="data")
    stem = rel.replace("/", "_").removesuffix(".py")
    return _load(tmp / "ref" / rel, f"ref_{stem}"), _load(ROOT / rel, f"new_{stem}")


def modal_fits(old: ModuleType, new: ModuleType, cases: int, rng: np.random.Generator) -> int:
    differ = 0
    for trial in range(cases):
        n = int(rng.integers(0, 9))
        xs = np.sort(rng.uniform(0, 1650, n))
        k = int(rng.integers(1, 4))
        psis = [np.sin((7 + j) * np.pi * xs / 1650) for j in range(k)]
        if trial % 7 == 0 and n:
            psis[0][rng.integers(n)] = np.nan
        q = rng.normal() + 1j * rng.normal()
        noise = (rng.normal(size=n) + 1j * rng.normal(size=n)) * 10 ** rng.uniform(-5, -2)
        c = q * 0.05 * psis[0] + noise
        if trial % 5 == 0 and n:
            c[rng.integers(n)] *= rng.choice([-1, 3, 0.2])
        sig = np.full(n, 10 ** rng.uniform(-5, -2))
        if trial % 11 == 0 and n:
            c[rng.integers(n)] = np.nan
        if trial % 13 == 0 and n:
            sig[rng.integers(n)] = rng.choice([np.nan, -1.0, 0.0])
        su = rng.random(n) < 0.2 if trial % 3 == 0 else None
        fu = rng.random(n) < 0.2 if trial % 4 == 0 else None
        matched = int(rng.integers(-1, k))
        wave = trial % 2 == 0 and n
        kw = dict(shape_untrusted=su, floor_untrusted=fu, with_gains=bool(trial % 2),
                  have_model=bool(trial % 9), mac_warn=0.9)
        out = []
        for mod in (old, new):
            cands = [mod.ShapeCandidate(j, psis[j]) for j in range(k)]
            w = mod.WaveFamily(xs, 6 * math.pi / 1650, 8 * math.pi / 1650) if wave else None
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    fit = mod.modal_fit(c.copy(), sig.copy(), cands, matched, wave=w, **kw)
                    out.append(repr(fit).split("(", 1)[1])
                except Exception as exc:  # noqa: BLE001 (the same error, or a difference)
                    out.append(f"raised {exc!r}")
        differ += out[0] != out[1]
    return differ


def plans(old: ModuleType, new: ModuleType, cases: int, rng: np.random.Generator) -> int:
    differ = 0
    for _ in range(cases):
        k = int(rng.integers(1, 9))
        base = rng.uniform(0.08, 0.6)
        comps = []
        for j in range(k):
            f = base + rng.choice([0, 1, -1]) * rng.uniform(0, 0.2) if j else base
            f = float(rng.choice([f, base + rng.uniform(-0.02, 0.02)]))
            comps.append((int(rng.integers(-3, 20)), f, int(rng.integers(-1, 4)),
                          float(10 ** rng.uniform(-4, -0.5))))
        comps.sort(key=lambda c: (c[1], c[0]))
        keys = [c[0] for c in comps]
        neigh = {key: frozenset(o for o in keys if rng.random() < 0.3) for key in keys
                 if rng.random() < 0.5}
        sup = {key: float(rng.choice([15.0, 17.5, 20.0, 25.0, 40.0])) for key in keys
               if rng.random() < 0.5}
        t_max = float(rng.choice([15.0, 30.0, 60.0]))
        lim = float(rng.uniform(0.01, 0.2))
        out = []
        for mod in (old, new):
            nc = mod.Nowcaster.__new__(mod.Nowcaster)
            nc.params = mod.NowcastParams()
            nc.components = [mod.Component(key, f, 0.001, m, True, mod.TrackState.QUIET, a, 0.0)
                             for key, f, m, a in comps]
            nc._neighbours, nc._supports = dict(neigh), dict(sup)
            nc.limit_m = lambda f: lim / f
            arrays = nc._component_arrays()
            r = [nc._support_and_neighbours(i, t_max, arrays) for i in range(k)]
            out.append(repr((r, sorted(nc._neighbours.items()), sorted(nc._supports.items()))))
        differ += out[0] != out[1]
    return differ


def variances(old: ModuleType, new: ModuleType, cases: int, rng: np.random.Generator) -> int:
    differ = 0
    for _ in range(cases):
        n = 1800
        nb = n // 2 + 1
        raw = rng.exponential(size=nb) * 1e-6
        raw[rng.integers(20, 60, size=3)] *= 1e3
        comps = {key: float(rng.uniform(0.08, 0.6)) for key in range(int(rng.integers(1, 5)))}
        h2 = rng.random((4, nb))
        handled = [key for key in comps if rng.random() < 0.6] + [99]
        out = []
        for mod in (old, new):
            sn = mod._SensorNoise(raw.copy(), n, 20.0, (-1.0, 1.0), raw=raw.copy())
            sn.exclude(comps)
            out.append(mod.estimator_variance(h2, sn, handled, h2 @ sn.raw).tobytes()
                       + mod.estimator_variance(h2, sn, handled).tobytes())
        differ += out[0] != out[1]
    return differ


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reference", default="5e09d31",
                    help="git revision to compare with (default: before the full-update work)")
    ap.add_argument("--cases", type=int, default=20000, help="random cases per function")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    rng = np.random.default_rng(5)
    bad = 0
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        old, new = _pair(args.reference, tmp, "vivride_ros/estimation/modeshape.py")
        n = modal_fits(old, new, args.cases, rng)
        print(f"modal_fit: {args.cases} random fits, {n} differ from {args.reference}'s")
        bad += n
        old, new = _pair(args.reference, tmp, "vivride_ros/estimation/nowcast.py")
        n = plans(old, new, args.cases, rng)
        print(f"_support_and_neighbours: {args.cases} random plans, {n} differ")
        bad += n
        n = variances(old, new, args.cases // 4, rng)
        print(f"estimator_variance: {args.cases // 4} random noise spectra, {n} differ")
        bad += n
    print("every result bit-identical" if not bad else "RESULTS DIFFER")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
