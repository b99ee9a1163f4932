"""The band mean square and its 1-sigma against the truth under buffeting (issue 21), with and
without the bins' truncation term (:func:`~vivride_ros.estimation.meansquare.truncation_ratio`).

bench_decision's buffeting stream (the estimator tests': 11 modes at 0.5 % damping, N mm rms per
mode, traffic, heavy vehicles, spikes, drift, noise; 2 sensors at 10 Hz) through the pipeline;
every component's band estimate (``ComponentNow.band_amplitude_m``, ``sqrt(mean A^2)`` over its
fit's support) against the TRUE modal envelope's ``sqrt(mean A^2)`` over the same support
(``deck_ambient_truth``), and at every full update the comfort path's equivalent over each
crossing window (``ExposureHistory.equivalent``) against the truth's over that window
(``scenarios.truth.equivalent_envelope_m``). Printed per level and seed: the median and 5th
percentile of band / truth, and of (band + 2 sigma) / truth, with the term and without it
(``truncation_ratio`` set to 0 in the same process: the same stream, the same fits). Pairs
whose truth is below 2 mm (quiet modes: their ratio is noise over nothing) are left out.

    nice .venv/bin/python bench/bench_band_sigma.py --hours 2 --levels 0.010 0.012 --seeds 11
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from vivride_ros.blas import single_thread_blas  # noqa: E402

single_thread_blas()
import numpy as np  # noqa: E402

#: truths below this (m) are left out of the ratios
MIN_TRUTH_M = 0.002


def run(hours: float, sigma: float, seed: int, truncation: bool) -> dict[str, np.ndarray]:
    """(per fit: band / truth and (band + 2 sigma) / truth; per full update and crossing
    window: the same of the comfort path's equivalent) for one stream."""
    from bench_decision import FREQS, XS, stream_outputs

    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.estimation import nowcast
    from vivride_ros.estimation.simulate import deck_ambient_truth
    from vivride_ros.runtime import make_comfort_evaluator
    from vivride_ros.scenarios.truth import equivalent_envelope_m
    from vivride_ros.settings import load_node_yaml

    saved = nowcast.truncation_ratio
    if not truncation:
        nowcast.truncation_ratio = lambda *a, **k: 0.0  # noqa: E731
    try:
        settings = load_node_yaml()
        cfg = settings.advisory_config(1650.0)
        comfort = make_comfort_evaluator("table", "A", load_bridge(), None,
                                         tuple(settings["vehicles"]))
        fs, n = 10.0, int(hours * 3600 * 10.0)
        sig, env = deck_ambient_truth(np.random.default_rng(seed), n, fs, XS, 1700.0, FREQS, sigma)
        c2 = np.concatenate([np.zeros((env.shape[0], 1)), np.cumsum(env**2, axis=1)], axis=1)
        windows = cfg.crossing_times_s()
        eq_true = [equivalent_envelope_m(env, 1.0 / fs, w) for w in windows]
        seen: set[tuple[int, float]] = set()
        fit_r, fit_c, cross_r, cross_c, fit_mode = [], [], [], [], []
        for pipe, _, out in stream_outputs(sig, fs, settings, cfg, comfort):
            for st in out.components:
                c = st.now
                if not (0 <= c.mode_index < len(FREQS) and math.isfinite(c.band_amplitude_m)
                        and math.isfinite(c.band_amplitude_std_m)):
                    continue
                if (c.key, c.time_s) in seen:
                    continue
                seen.add((c.key, c.time_s))
                hi = min(int(round(c.time_s * fs)) + 1, n)
                span = c.band_support_s if math.isfinite(c.band_support_s) else c.support_s
                lo = max(hi - int(round(span * fs)), 0)  # (a start band: all the data since)
                truth = math.sqrt((c2[c.mode_index, hi] - c2[c.mode_index, lo]) / (hi - lo))
                if truth >= MIN_TRUTH_M:
                    fit_r.append(c.band_amplitude_m / truth)
                    fit_c.append((c.band_amplitude_m + 2 * c.band_amplitude_std_m) / truth)
                    fit_mode.append(c.mode_index)
                if out.full_update and c.time_s > windows.max() and not st.classified:
                    eq, eq_sd, _ = pipe.exposure.equivalent(c, windows)
                    k = min(hi - 1, n - 1)
                    for j in range(windows.size):
                        tr = eq_true[j][c.mode_index, k]
                        if tr >= MIN_TRUTH_M and math.isfinite(eq[j]):
                            cross_r.append(eq[j] / tr)
                            cross_c.append((eq[j] + 2 * eq_sd[j]) / tr)
        return {k: np.array(v) for k, v in (("fit", fit_r), ("fit+2s", fit_c), ("mode", fit_mode),
                                             ("crossing", cross_r), ("crossing+2s", cross_c))}
    finally:
        nowcast.truncation_ratio = saved


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--levels", type=float, nargs="+", default=[0.010, 0.012])
    ap.add_argument("--seeds", type=int, nargs="+", default=[11])
    args = ap.parse_args()
    from bench_decision import FREQS
    print(f"{'rms m':>6} {'seed':>5} {'term':>5} {'fits':>6} | {'band/truth':>17} "
          f"{'(band+2s)/truth':>17} | {'crossings':>9} {'eq/truth':>17} {'(eq+2s)/truth':>17} | "
          "per mode (Hz): median band/truth, p5 (band+2s)/truth")
    print(f"{'':>26} | {'median':>8} {'p5':>8} {'median':>8} {'p5':>8} | {'':>9} "
          f"{'median':>8} {'p5':>8} {'median':>8} {'p5':>8}")
    for sigma in args.levels:
        for seed in args.seeds:
            for term in (False, True):
                r = run(args.hours, sigma, seed, term)

                def q(x: np.ndarray) -> str:
                    return (f"{np.median(x):8.3f} {np.percentile(x, 5):8.3f}" if x.size
                            else f"{'-':>8} {'-':>8}")

                print(f"{sigma:6.3f} {seed:5d} {'with' if term else 'none':>5} "
                      f"{r['fit'].size:6d} | {q(r['fit'])} {q(r['fit+2s'])} | "
                      f"{r['crossing'].size:9d} {q(r['crossing'])} {q(r['crossing+2s'])} | "
                      + " ".join(f"{FREQS[m]:.3f}: {np.median(r['fit'][r['mode'] == m]):.3f} "
                                 f"{np.percentile(r['fit+2s'][r['mode'] == m], 5):.3f}"
                                 for m in sorted(set(r['mode'].tolist()))
                                 if np.sum(r['mode'] == m) >= 20))
    return 0


if __name__ == "__main__":
    sys.exit(main())
