"""Benchmark of vivride_ros.estimation: accuracy vs the Cramer-Rao bound, speed as a ratio to
real time, streaming update latency, ingest cost, memory over a 24 h stream, and false VIV
events over simulated hours of buffeting + traffic + sensor noise. Everything is measured side
by side in this one run.

    .venv/bin/python bench/bench_estimation.py            # full run (a few minutes)
    .venv/bin/python bench/bench_estimation.py --quick    # shorter streams
"""

from __future__ import annotations

import argparse
import math
import time
import tracemalloc

from vivride_ros.blas import single_thread_blas

single_thread_blas()  # one BLAS thread, as the `vivride` command line; before numpy loads
import numpy as np  # noqa: E402

from vivride_ros.estimation import SensorConfig, VivTracker, estimate_viv  # noqa: E402
from vivride_ros.estimation.simulate import deck_ambient, sine_modes, viv_accel  # noqa: E402
from vivride_ros.estimation.spectrum import crb_frequency_std_hz  # noqa: E402

L_M = 1700.0
FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
MODES = sine_modes(FREQS, L_M)


def crb_table(trials: int) -> None:
    print("\n## Frequency error vs Cramer-Rao bound, amplitude error (120 s window, 20 Hz)")
    print(f"{'method':6} {'f0 Hz':>6} {'SNR dB':>6} {'rmse/CRB':>9} {'std rep/CRB':>11} "
          f"{'amp rms %':>9} {'amp max %':>9}")
    fs, win = 20.0, 120.0
    n = int(fs * win)
    t = np.arange(n) / fs
    amp = 0.1
    for method in ("nls", "hann3"):
        for f_base in (0.1, 0.33):
            for snr_db in (0, 10, 20, 30, 40):
                rng = np.random.default_rng(1000 + snr_db)
                sigma = amp / math.sqrt(2 * 10 ** (snr_db / 10))
                fe, ae, rep = [], [], []
                for _ in range(trials):
                    f0 = f_base + rng.uniform(-0.5, 0.5) / win
                    x = amp * np.cos(2 * np.pi * f0 * t + rng.uniform(0, 2 * np.pi))
                    e = estimate_viv(x + rng.normal(0, sigma, n), fs, method=method)
                    fe.append(e.frequency_hz - f0)
                    ae.append(e.accel_amplitude_ms2 / amp - 1)
                    rep.append(e.frequency_std_hz)
                crb = crb_frequency_std_hz(amp, sigma, n, fs)
                print(f"{method:6} {f_base:6.2f} {snr_db:6d} "
                      f"{math.sqrt(np.mean(np.square(fe))) / crb:9.2f} {np.mean(rep) / crb:11.2f} "
                      f"{100 * math.sqrt(np.mean(np.square(ae))):9.3f} "
                      f"{100 * np.max(np.abs(ae)):9.3f}")


def _channels(n_ch: int, fs: float, seconds: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    t = np.arange(n) / fs
    xs = np.linspace(100.0, L_M - 100.0, n_ch)
    viv = viv_accel(t, 0.276, np.full(n, 0.06))
    data = [viv * math.sin(7 * math.pi * x / L_M) + rng.normal(0, 0.02, n) for x in xs]
    return [SensorConfig(f"s{i:02d}", float(x), ("z",), fs) for i, x in enumerate(xs)], t, data


def offline_speed(n_ch: int, fs: float, seconds: float) -> None:
    print(f"\n## Offline speed, {n_ch} channels at {fs:g} Hz, {seconds:g} s of data")
    sensors, t, data = _channels(n_ch, fs, seconds)
    win = int(120 * fs)
    t1 = time.perf_counter()
    for x in data:
        for a in range(0, len(x) - win + 1, win // 2):
            estimate_viv(x[a : a + win], fs)
    wall = time.perf_counter() - t1
    print(f"estimate_viv, 120 s windows, 50 % overlap: {seconds / wall:8.0f} x real time "
          f"({wall:.2f} s wall)")
    for method in ("hann3",):
        t1 = time.perf_counter()
        for x in data:
            for a in range(0, len(x) - win + 1, win // 2):
                estimate_viv(x[a : a + win], fs, method=method)
        wall = time.perf_counter() - t1
        print(f"estimate_viv method={method}:                  {seconds / wall:8.0f} x real time")
    for update_s in (5.0, 30.0):
        tr = VivTracker(sensors, MODES, update_period_s=update_s)
        nb = int(10 * fs)
        upd = []
        t1 = time.perf_counter()
        for i in range(0, len(t), nb):
            for s, x in zip(sensors, data):
                tr.add_block(s.id, float(t[i]), fs, x[i : i + nb])
            if round((i + nb) / fs) % update_s == 0:
                u0 = time.perf_counter()
                tr.update(float(t[i]) + 10.0)
                upd.append(time.perf_counter() - u0)
        wall = time.perf_counter() - t1
        upd_ms = np.array(upd) * 1e3
        print(f"VivTracker, 10 s blocks, update every {update_s:g} s: {seconds / wall:8.0f} x real "
              f"time; update() median {np.median(upd_ms):.2f} ms, p99 "
              f"{np.percentile(upd_ms, 99):.2f} ms, max {upd_ms.max():.2f} ms")


def ingest_cost(fs: float) -> None:
    print(f"\n## Ingest cost, one sample per call (sensor_msgs/Imu) at {fs:g} Hz")
    sensors, t, data = _channels(1, fs, 60.0)
    tr = VivTracker(sensors)
    x, ts = data[0], t
    t1 = time.perf_counter()
    for k in range(len(x)):
        tr.add_samples("s00", ts[k : k + 1], x[k : k + 1])
    per = (time.perf_counter() - t1) / len(x)
    print(f"add_samples: {per * 1e6:.1f} us per sample -> {1 / (per * fs):.0f} channels at "
          f"{fs:g} Hz per core")
    tr = VivTracker(sensors)
    t1 = time.perf_counter()
    for k in range(0, len(x), 10):
        tr.add_block("s00", float(ts[k]), fs, x[k : k + 10])
    per = (time.perf_counter() - t1) / len(x)
    print(f"add_block (10-sample blocks): {per * 1e6:.2f} us per sample")


def memory_24h(n_ch: int, fs: float, hours: float) -> None:
    print(f"\n## Memory over a {hours:g} h stream, {n_ch} channels at {fs:g} Hz "
          "(tracemalloc, Python + numpy allocations)")
    sensors, t, data = _channels(n_ch, fs, 600.0, seed=3)
    tr = VivTracker(sensors, MODES)
    nb = int(5 * fs)
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    marks = {1, 6, 12, 24, int(hours)}
    total_blocks = int(hours * 3600 / 5)
    t1 = time.perf_counter()
    for b in range(total_blocks):
        i = (b * nb) % len(t)
        t0 = b * 5.0
        for s, x in zip(sensors, data):
            tr.add_block(s.id, t0, fs, x[i : i + nb])
        tr.update(t0 + 5.0)  # every 5 s of stream
        h = (b + 1) * 5 / 3600
        if abs(h - round(h)) < 1e-9 and round(h) in marks:
            cur, peak = tracemalloc.get_traced_memory()
            print(f"after {h:5.1f} h: current {(cur - base) / 1e6:7.2f} MB, peak "
                  f"{(peak - base) / 1e6:7.2f} MB, tracks {len(tr._tracks)}")
    tracemalloc.stop()
    print(f"({hours * 3600 / (time.perf_counter() - t1):.0f} x real time under tracemalloc)")


def false_alarms(hours: float, sigmas_m: list[float], onset_min_s: float,
                 dominance_on: float = 0.5) -> None:
    print(f"\n## False VIV events over {hours:g} h of buffeting (11 modes, 0.5 % damping) + "
          "traffic 1-4.5 Hz 0.05 m/s^2 + 30 heavy vehicles/h + spikes + drift + noise, "
          f"2 sensors at 10 Hz, onset_min_s={onset_min_s:g}, dominance_on={dominance_on:g}")
    print(f"{'buffeting disp rms per mode, m':>31} {'false events':>12} {'max track amp, m':>16} "
          f"{'x real time':>11}")
    for sigma in sigmas_m:
        ev, maxa, ratio = _buffeting_run(hours, sigma, 11, onset_min_s, dominance_on)
        print(f"{sigma:31.3f} {ev:12d} {maxa:16.4f} {ratio:11.0f}")


def _buffeting_run(hours: float, sigma_m: float, seed: int, onset_min_s: float,
                   dominance_on: float = 0.5):
    fs = 10.0
    rng = np.random.default_rng(seed)
    n = int(hours * 3600 * fs)
    t = np.arange(n) / fs
    xs = [425.0, 850.0]
    sensors = [SensorConfig(f"s{i}", x, ("z",), fs) for i, x in enumerate(xs)]
    sig = deck_ambient(rng, n, fs, xs, L_M, FREQS, sigma_m)
    tr = VivTracker(sensors, MODES, onset_min_s=onset_min_s, dominance_on=dominance_on)
    nb = int(10 * fs)
    ev, maxa, prev = 0, 0.0, False
    t1 = time.perf_counter()
    for i in range(0, n, nb):
        for s, a in zip(sensors, sig):
            tr.add_block(s.id, float(t[i]), fs, a[i : i + nb])
        r = tr.update(float(t[i]) + 10.0)
        if r.is_viv and not prev:
            ev += 1
        prev = r.is_viv
        maxa = max([maxa] + [tk.amplitude_m for tk in r.tracks])
    return ev, maxa, hours * 3600 / (time.perf_counter() - t1)


def detection_and_antinode() -> None:
    print("\n## Detection delay after the amplitude crosses the gate, and antinode amplitude error")
    print("(3 sensors at 425/850/1275 m, mode 7 = 0.276 Hz rising 0 -> 0.1 m, white noise "
          "0.01 m/s^2, 20 Hz, 1 s blocks, update every 5 s)")
    fs = 20.0
    xs = [425.0, 850.0, 1275.0]
    sensors = [SensorConfig(f"s{i}", x, ("z",), fs) for i, x in enumerate(xs)]
    for ramp_s in (30.0, 60.0, 200.0, 600.0):
        t = np.arange(int((200 + ramp_s + 200) * fs)) / fs
        amp = np.clip((t - 100.0) / ramp_s, 0, 1) * 0.1
        rng = np.random.default_rng(int(ramp_s))
        sig = [viv_accel(t, 0.276, amp * math.sin(7 * math.pi * x / L_M))
               + rng.normal(0, 0.01, len(t)) for x in xs]
        tr = VivTracker(sensors, MODES)
        first = None
        last = None
        for i in range(0, len(t), int(fs)):
            for s, a in zip(sensors, sig):
                tr.add_block(s.id, float(t[i]), fs, a[i : i + int(fs)])
            if round((i + fs) / fs) % 5 == 0:
                last = tr.update(float(t[i]) + 1.0)
                if last.is_viv and first is None:
                    first = last.time_s
        t_cross = 100.0 + ramp_s * tr.params.amplitude_on_m / 0.1
        d = last.dominant
        print(f"ramp {ramp_s:5.0f} s: detected {first - t_cross:5.1f} s after the crossing "
              f"(window {tr.params.window_s:g} s); final amplitude {d.amplitude_m:.4f} m "
              f"({100 * (d.amplitude_m / 0.1 - 1):+.2f} %), 1-sigma {d.amplitude_std_m:.4f} m, "
              f"f {d.frequency_hz:.5f} Hz +- {d.frequency_std_hz:.5f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="shorter streams")
    args = ap.parse_args()
    q = args.quick
    crb_table(40 if q else 100)
    detection_and_antinode()
    offline_speed(16, 100.0, 600.0 if q else 3600.0)
    ingest_cost(100.0)
    memory_24h(16 if not q else 4, 100.0, 2.0 if q else 24.0)
    for onset, dom in ((10.0, 0.3), (25.0, 0.5)):  # the old and the current defaults
        false_alarms(2.0 if q else 24.0, [0.004, 0.006, 0.008, 0.010, 0.012], onset, dom)


if __name__ == "__main__":
    main()
