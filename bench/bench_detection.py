"""VIV detection against published practice (issue 14): our tracker and the published 10-minute
rule (vivride_ros.estimation.baseline) side by side on the same data.

1. Sensitivity on the real Bergsoysund ambient (../shared/data), three real sensors on a test
   deck with one sinusoidal mode at each of 0.10, 0.197, 0.33 and 0.52 Hz, a steady VIV injected
   120 s into the record: the smallest amplitude each detector declares within the record (as a
   multiple of the published 3 cm/s^2 RMS equivalent, bisection), and the detection delay at 1x,
   2x and 5x that amplitude.
2. The same at 1x with a realistic lock-in envelope (+-10 % slow random amplitude wander).
3. False alarms over 24 h of buffeting (11 modes, 0.5 % damping) + traffic + heavy vehicles +
   spikes + drift + noise, 2 sensors at 10 Hz (the setting of bench_estimation.py): VIV events of
   our tracker, of the fixed 3 cm gate it replaces, of the physical gate with the old persistence
   (no curve, no span evidence) and of the 10-minute rule; and for our tracker the spans below
   the fast amplitude that reached their persistence, with the span criteria that refused them.
4. The real Bergsoysund record alone: events of both detectors.

    .venv/bin/python bench/bench_detection.py            # full run (about 15 minutes)
    .venv/bin/python bench/bench_detection.py --quick    # 2 h of buffeting instead of 24 h
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from vivride_ros.blas import single_thread_blas

single_thread_blas()  # one BLAS thread, as the `vivride` command line; before numpy loads
import numpy as np  # noqa: E402

from vivride_ros.estimation import SensorConfig, TrackerParams, VivTracker, ten_minute_rule  # noqa: E402
from vivride_ros.estimation.baseline import viv_events  # noqa: E402
from vivride_ros.estimation.evidence import SPAN_CRITERIA, amplitude_gate_m  # noqa: E402
from vivride_ros.estimation.simulate import deck_ambient, lockin_envelope, sine_modes, viv_accel  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RECORD = ROOT.parent / "shared" / "data" / "bergsoysund_2014-11-16_ambient_10hz.npz"
FS = 10.0
L_M = 1700.0
TEST_FREQS = [0.10, 0.197, 0.33, 0.52]
TEST_MODES = sine_modes(TEST_FREQS, L_M)
USE = ("2S", "4N", "5S")
#: Sensor chainages: every test mode has a sensor within 3 % of its antinode (the 10-minute rule
#: judges a sensor, our tracker the antinode), none below 0.44 of it (the shape fit uses all three).
XS = (0.145 * L_M, 0.21 * L_M, 0.42 * L_M)
T_ON = 120.0
FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
MODES = sine_modes(FREQS, L_M)
#: The rule before issue 14: the 3 cm / 2 cm displacement gates alone.
FIXED_GATE = dict(accel_rms_on_ms2=1e3, accel_rms_off_ms2=1e3)
#: The physical gate with the old persistence (onset_min_s only) and no span evidence.
GATE_ONLY = dict(persistence_slow_tau=0.0, span_coherence_min=0.0, span_coherence_off=0.0,
                 span_envelope_cv_max=1e9, span_frequency_std_max=1e9, span_min_tau=0.0,
                 evidence_amplitude_multiple=1.0)


def published_amplitude_m(f_hz: float) -> float:
    """Displacement amplitude of a harmonic of 3 cm/s^2 RMS acceleration."""
    return math.sqrt(2.0) * 0.03 / (2.0 * math.pi * f_hz) ** 2


def load_record() -> tuple[list[str], np.ndarray]:
    d = np.load(RECORD)
    return [str(s) for s in d["sensor_names"]], d["accel_g"][:, :, 2] * 9.80665


def inject(noise: list[np.ndarray], f_hz: float, amp_m: float, wander: float = 0.0,
           seed: int = 1) -> tuple[np.ndarray, list[np.ndarray]]:
    """The real noise plus a VIV of antinode amplitude ``amp_m`` from T_ON (20 s ramp), on the
    test deck's mode at ``f_hz``; ``wander``: +-wander slow random amplitude modulation."""
    t = np.arange(len(noise[0])) / FS
    env = lockin_envelope(t, amp_m, start_s=T_ON, wander=wander, seed=seed)
    mi = TEST_FREQS.index(f_hz)
    return t, [x + viv_accel(t, f_hz, env * math.sin((mi + 1) * math.pi * xs / L_M), 0.7)
               for x, xs in zip(noise, XS)]


def ours_delay(t: np.ndarray, signals: list[np.ndarray], **params) -> float | None:
    """Seconds from T_ON to our tracker's first VIV declaration (None: not within the record)."""
    sensors = [SensorConfig(u, x, ("z",), FS) for u, x in zip(USE, XS)]
    tr = VivTracker(sensors, TEST_MODES, **params)
    nb = int(FS)
    for i in range(0, len(t), nb):
        for s, a in zip(sensors, signals):
            tr.add_block(s.id, float(t[i]), FS, a[i:i + nb])
        if (i + nb) % int(5 * FS) == 0 and tr.update((i + nb) / FS).is_viv:
            return (i + nb) / FS - T_ON
    return None


def baseline_delay(signals: list[np.ndarray]) -> float | None:
    """Seconds from T_ON to the end of the first 10-minute window the rule flags (windows from
    the record's start; None: none)."""
    r = ten_minute_rule(np.column_stack(signals), FS)
    hit = np.flatnonzero(r.is_viv)
    return None if hit.size == 0 else float(r.start_s[hit[0]] + r.window_s - T_ON)


def smallest(declares, lo: float = 0.3, hi: float = 1.0, steps: int = 6) -> float | None:
    """Bisection for the smallest multiple k in [lo, hi] with ``declares(k)`` (None if not at hi)."""
    if not declares(hi):
        return None
    if declares(lo):
        return lo
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if declares(mid) else (mid, hi)
    return hi


def _fmt(v: float | None, unit: str = "s") -> str:
    return "never" if v is None else f"{v:.0f} {unit}"


def sensitivity(noise: list[np.ndarray]) -> None:
    p = TrackerParams()
    print("\n## Sensitivity on the real Bergsoysund ambient (3 sensors 2S/4N/5S, VIV from "
          f"{T_ON:g} s, record {len(noise[0]) / FS:.0f} s)")
    print("1x = the published 3 cm/s^2 RMS as an antinode displacement amplitude; max|psi|: the "
          "best sensor's share of it; smallest: the smallest multiple of 1x declared within the "
          "record (bisection to 1 %); delays from the VIV's start")
    print(f"{'f Hz':>6} {'1x m':>8} {'our gate m':>10} {'max|psi|':>8} {'ours: smallest':>14} "
          f"{'rule: smallest':>14} "
          f"{'ours 1x':>8} {'ours 2x':>8} {'ours 5x':>8} {'rule 1x':>8} {'rule 2x':>8} "
          f"{'rule 5x':>8}")
    for f in TEST_FREQS:
        a1 = published_amplitude_m(f)
        gate = amplitude_gate_m(f, p.accel_rms_on_ms2, p.amplitude_on_m)
        k_ours = smallest(lambda k: ours_delay(*inject(noise, f, k * a1)) is not None, lo=0.2)
        k_rule = smallest(lambda k: baseline_delay(inject(noise, f, k * a1)[1]) is not None,
                          lo=0.5, hi=1.5)
        d_ours = [ours_delay(*inject(noise, f, k * a1)) for k in (1, 2, 5)]
        d_rule = [baseline_delay(inject(noise, f, k * a1)[1]) for k in (1, 2, 5)]
        ks = lambda k: "never" if k is None else f"{k:.2f}x"  # noqa: E731
        psi = max(abs(math.sin((TEST_FREQS.index(f) + 1) * math.pi * x / L_M)) for x in XS)
        print(f"{f:6.3f} {a1:8.4f} {gate:10.4f} {psi:8.3f} {ks(k_ours):>14} {ks(k_rule):>14} "
              + " ".join(f"{_fmt(d):>8}" for d in d_ours + d_rule))
    print("(the rule's delay is the end of the first flagged 10-minute window; its windows start "
          "at the record's start, so the first one holds 480 s of VIV)")


def envelopes(noise: list[np.ndarray]) -> None:
    print("\n## A realistic lock-in envelope: +-10 % slow amplitude wander (3 random envelopes, "
          "periods 100-400 s) at 1x and 1.5x the published amplitude")
    print(f"{'f Hz':>6} {'k':>4} {'ours: delays (steady, wander x3)':>34} "
          f"{'rule: delays (steady, wander x3)':>34}")
    for f in TEST_FREQS:
        for k in (1.0, 1.5):
            a = k * published_amplitude_m(f)
            runs = [inject(noise, f, a)] + [inject(noise, f, a, 0.1, seed) for seed in (1, 2, 3)]
            ours = [ours_delay(*r) for r in runs]
            rule = [baseline_delay(r[1]) for r in runs]
            print(f"{f:6.3f} {k:4.1f} {', '.join(_fmt(d) for d in ours):>34} "
                  f"{', '.join(_fmt(d) for d in rule):>34}")


def _stream(sig: list[np.ndarray], sensors: list[SensorConfig], **params):
    """Events (rising edges of is_viv), updates with VIV, and for the spans below the fast
    amplitude that reached their persistence: how many, and how many each criterion refused."""
    tr = VivTracker(sensors, MODES, **params)
    nb = int(10 * FS)
    events, viv_updates, prev = 0, 0, False
    spans, refused = 0, dict.fromkeys(SPAN_CRITERIA, 0)
    held_min = math.inf
    for i in range(0, len(sig[0]), nb):
        for s, a in zip(sensors, sig):
            tr.add_block(s.id, i / FS, FS, a[i:i + nb])
        r = tr.update(i / FS + 10.0)
        events += r.is_viv and not prev
        viv_updates += r.is_viv
        prev = r.is_viv
        for tk in r.tracks:
            ev = tk.evidence
            if ev is not None and ev.span is not None and tk.state.name == "QUIET":
                spans += 1
                held_min = min(held_min, ev.held_amplitude_m)
                for name, ok in zip(SPAN_CRITERIA, ev.span):
                    refused[name] += not ok
    return events, viv_updates, spans, refused


def false_alarms(hours: float, sigmas_m: list[float], seeds: list[int]) -> None:
    print(f"\n## False VIV events over {hours:g} h of buffeting (11 modes, 0.5 % damping) + traffic "
          "1-4.5 Hz 0.05 m/s^2 + 30 heavy vehicles/h + spikes + drift + noise, 2 sensors at 10 Hz")
    print("ours: the defaults; fixed 3 cm: the gate before issue 14; gate only: the physical gate "
          "with the old 25 s persistence; rule: the 10-minute rule on both sensors (events = "
          "merged windows); spans: our sub-3 cm spans that reached their persistence, and how "
          "many each span criterion refused")
    print(f"{'seed':>4} {'rms/mode m':>10} {'ours':>5} {'fixed 3 cm':>10} {'gate only':>9} "
          f"{'rule':>5} {'rule windows':>12} {'spans':>6}  refused by (coherence, span_envelope, "
          "frequency, shape)  x real time")
    xs = [425.0, 850.0]
    sensors = [SensorConfig(f"s{i}", x, ("z",), FS) for i, x in enumerate(xs)]
    for seed in seeds:
        for sigma in sigmas_m:
            n = int(hours * 3600 * FS)
            sig = deck_ambient(np.random.default_rng(seed), n, FS, xs, L_M, FREQS, sigma)
            t1 = time.perf_counter()
            ours = _stream(sig, sensors)
            ratio = hours * 3600 / (time.perf_counter() - t1)
            fixed = _stream(sig, sensors, **FIXED_GATE)
            naive = _stream(sig, sensors, **GATE_ONLY)
            rule = ten_minute_rule(np.column_stack(sig), FS)
            refused = ", ".join(str(ours[3][k]) for k in SPAN_CRITERIA)
            print(f"{seed:4d} {sigma:10.3f} {ours[0]:5d} {fixed[0]:10d} {naive[0]:9d} "
                  f"{len(viv_events(rule)):5d} {int(rule.is_viv.sum()):5d}/{len(rule.is_viv):<6d} "
                  f"{ours[2]:6d}  {refused:>36}  {ratio:8.0f}", flush=True)


def real_record_alone(names: list[str], acc: np.ndarray) -> None:
    print("\n## The real Bergsoysund record alone (1311 s)")
    live = [i for i in range(acc.shape[1]) if np.isfinite(acc[:, i]).any()]
    noise = [acc[:, names.index(u)] for u in USE]
    t = np.arange(acc.shape[0]) / FS
    d3 = ours_delay(t, noise)
    # all eight live sensors on the bridge's own geometry, no mode model (as in the tests)
    pos = {nm: 300.0 + 100.0 * k for k, nm in enumerate(names)}
    sensors = [SensorConfig(names[i], pos[names[i]], ("z",), FS) for i in live]
    tr = VivTracker(sensors)
    viv8 = 0
    for i in range(0, len(t), 10):
        for s in sensors:
            tr.add_block(s.id, float(t[i]), FS, acc[i:i + 10, names.index(s.id)])
        if (i + 10) % 50 == 0:
            viv8 += tr.update((i + 10) / FS).is_viv
    rule = ten_minute_rule(acc, FS)
    print(f"ours, 3-sensor test deck: {'no event' if d3 is None else f'event at {d3 + T_ON:.0f} s'}; "
          f"ours, 8 live sensors: {viv8} VIV updates; 10-minute rule, 8 live sensors x "
          f"{len(rule.start_s)} windows: {int(rule.sensor_viv.sum())} VIV (largest RMS "
          f"{np.nanmax(rule.rms_ms2):.4f} m/s^2, largest peak ratio {np.nanmax(rule.peak_ratio):.1f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="2 h of buffeting instead of 24 h")
    ap.add_argument("--seeds", type=int, nargs="+", default=[11],
                    help="buffeting seeds (11: the setting of bench_estimation.py)")
    args = ap.parse_args()
    names, acc = load_record()
    noise = [acc[:, names.index(u)] for u in USE]
    real_record_alone(names, acc)
    sensitivity(noise)
    envelopes(noise)
    false_alarms(2.0 if args.quick else 24.0, [0.004, 0.006, 0.008, 0.010], args.seeds)


if __name__ == "__main__":
    main()
