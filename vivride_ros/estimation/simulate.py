"""Synthetic deck accelerations with known truth, for verification tests and benchmarks.

Everything is generated independently of the estimator: the truth is the parameters passed in.
Random processes are synthesised in the frequency domain (white Gaussian noise shaped by a
transfer function), which is exact for stationary processes and fast for day-long records.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vivride_ros.estimation.spectrum import FloatArray


def _shaped(rng: np.random.Generator, n: int, gain: FloatArray) -> FloatArray:
    """Real Gaussian noise whose one-sided spectrum is shaped by ``gain`` (rfft bins)."""
    spec = (rng.standard_normal(len(gain)) + 1j * rng.standard_normal(len(gain))) * gain
    return np.fft.irfft(spec, n)


def sdof_random_accel(
    rng: np.random.Generator,
    n: int,
    fs_hz: float,
    frequency_hz: float,
    damping_ratio: float,
    disp_rms_m: float,
) -> FloatArray:
    """Acceleration, m/s^2, of a single mode under white-noise (buffeting) forcing.

    The displacement has the SDOF transfer ``1 / (w_n^2 - w^2 + 2 i zeta w_n w)`` and rms
    ``disp_rms_m``; acceleration = ``-w^2`` times displacement in the frequency domain. Lightly
    damped modes (zeta ~ 0.5 %) give narrow peaks with a slowly varying, Rayleigh envelope.
    """
    f = np.fft.rfftfreq(n, 1.0 / fs_hz)
    wn, w = 2 * np.pi * frequency_hz, 2 * np.pi * f
    h = 1.0 / (wn**2 - w**2 + 2j * damping_ratio * wn * w)
    h[0] = 0.0
    disp = _shaped(rng, n, np.abs(h))
    scale = disp_rms_m / np.std(disp)
    acc_spec = -(w**2) * np.fft.rfft(disp * scale)
    return np.fft.irfft(acc_spec, n)


def band_noise_accel(
    rng: np.random.Generator, n: int, fs_hz: float, band_hz: tuple[float, float], rms_ms2: float
) -> FloatArray:
    """Band-limited white acceleration noise (e.g. traffic-induced vibration, 1-5 Hz), m/s^2."""
    f = np.fft.rfftfreq(n, 1.0 / fs_hz)
    gain = ((f >= band_hz[0]) & (f <= band_hz[1])).astype(float)
    x = _shaped(rng, n, gain)
    return x * (rms_ms2 / np.std(x))


def vehicle_transients(
    rng: np.random.Generator,
    n: int,
    fs_hz: float,
    rate_per_hour: float,
    peak_ms2: float,
    frequency_hz: float = 2.5,
    damping_ratio: float = 0.03,
) -> FloatArray:
    """Heavy-vehicle passages: decaying bursts ``peak e^{-zeta w t} sin(w t)`` at random times."""
    out = np.zeros(n)
    duration = n / fs_hz
    k = rng.poisson(rate_per_hour * duration / 3600.0)
    w = 2 * np.pi * frequency_hz
    tb = np.arange(int(min(6.0 / (damping_ratio * w), duration) * fs_hz)) / fs_hz
    burst = np.exp(-damping_ratio * w * tb) * np.sin(w * tb)
    for start in rng.integers(0, n, size=k):
        m = min(len(burst), n - start)
        out[start : start + m] += peak_ms2 * rng.uniform(0.5, 1.0) * burst[:m]
    return out


def viv_accel(
    t_s: FloatArray, frequency_hz: float, amplitude_m: FloatArray, phase_rad: float = 0.0
) -> FloatArray:
    """Acceleration of ``u(t) = A(t) sin(w t + phase)`` with a slowly varying amplitude, m/s^2.

    ``u'' = -w^2 A sin + 2 w A' cos + A'' sin``; ``A'`` is taken by finite differences and
    ``A''`` neglected (piecewise-linear envelopes).
    """
    w = 2 * np.pi * frequency_hz
    a = np.asarray(amplitude_m, dtype=float) * np.ones_like(t_s)
    da = np.gradient(a, t_s) if len(t_s) > 1 else np.zeros_like(a)
    ph = w * t_s + phase_rad
    return -(w**2) * a * np.sin(ph) + 2 * w * da * np.cos(ph)


def lockin_envelope(
    t_s: FloatArray,
    amplitude_m: float,
    *,
    start_s: float = 0.0,
    ramp_s: float = 20.0,
    wander: float = 0.0,
    seed: int = 0,
) -> FloatArray:
    """A lock-in's amplitude over time, m: 0 until ``start_s``, a linear ramp over ``ramp_s``,
    then ``amplitude_m`` times ``1 + wander * w(t)``, where ``w`` is a slow random modulation
    (three sinusoids of random periods 100-400 s and phases, scaled to a peak of exactly 1):
    the slow amplitude wander of a real lock-in (``wander = 0.1``: +-10 %)."""
    t = np.asarray(t_s, dtype=float)
    env = np.clip((t - start_s) / max(ramp_s, 1e-9), 0.0, 1.0) * amplitude_m
    if wander:
        rng = np.random.default_rng(seed)
        w = sum(np.sin(2 * np.pi * t / rng.uniform(100, 400) + rng.uniform(0, 2 * np.pi))
                for _ in range(3))
        env = env * (1 + wander * w / np.abs(w).max())
    return env


def sine_modes(frequencies_hz: list[float], length_m: float) -> list:
    """Simply supported beam modes ``psi_n(x) = sin(n pi x / L)`` (n = 1, 2, ...), unit antinode."""
    from vivride_ros.estimation.modeshape import Mode

    return [Mode(f, (lambda n: lambda x: float(np.sin(n * np.pi * x / length_m)))(i + 1))
            for i, f in enumerate(frequencies_hz)]


def deck_ambient(
    rng: np.random.Generator,
    n: int,
    fs_hz: float,
    x_m: list[float],
    length_m: float,
    modes_hz: list[float],
    buffeting_disp_rms_m: float,
    *,
    damping_ratio: float = 0.005,
    traffic_rms_ms2: float = 0.05,
    vehicles_per_hour: float = 30.0,
    vehicle_peak_ms2: float = 0.5,
    noise_ms2: float = 0.003,
    spikes_per_hour: float = 5.0,
    spike_ms2: float = 2.0,
    drift_ms2: float = 0.01,
    modal_out: list[FloatArray] | None = None,
) -> list[FloatArray]:
    """Vertical deck accelerations without VIV at sensors ``x_m``, m/s^2 (one array each).

    Buffeting: every mode (shape ``sin(n pi x / L)``) responds as a lightly damped SDOF to white
    forcing with displacement rms ``buffeting_disp_rms_m`` at its antinode (random, several modes,
    Rayleigh envelopes); traffic: band-limited noise 1-4.5 Hz (capped below Nyquist) plus
    heavy-vehicle bursts; sensor noise, isolated spikes and a slow thermal drift (2 h period).
    ``modal_out``: a list that receives each mode's acceleration at its antinode.
    """
    t = np.arange(n) / fs_hz
    modal = [sdof_random_accel(rng, n, fs_hz, f, damping_ratio, buffeting_disp_rms_m)
             for f in modes_hz]
    if modal_out is not None:
        modal_out.extend(modal)
    out = []
    hours = n / fs_hz / 3600.0
    for x in x_m:
        a = np.zeros(n)
        for i, m in enumerate(modal):
            a += m * np.sin((i + 1) * np.pi * x / length_m)
        a += band_noise_accel(rng, n, fs_hz, (1.0, min(4.5, 0.45 * fs_hz)), traffic_rms_ms2)
        a += vehicle_transients(rng, n, fs_hz, vehicles_per_hour, vehicle_peak_ms2)
        a += rng.normal(0.0, noise_ms2, n) + drift_ms2 * np.sin(2 * np.pi * t / 7200.0)
        sp = rng.integers(0, n, int(round(spikes_per_hour * hours)))
        a[sp] += rng.choice([-spike_ms2, spike_ms2], len(sp))
        out.append(a)
    return out


def deck_ambient_truth(rng: np.random.Generator, n: int, fs_hz: float, *args: Any, **kwargs: Any
                       ) -> tuple[list[FloatArray], FloatArray]:
    """:func:`deck_ambient` (the same arguments, draws and signals) and the TRUE displacement
    envelope of every mode at its antinode, m, shape (modes, n): the Hilbert envelope of the
    noise-free modal displacement (acceleration / -w^2 in the frequency domain)."""
    from scipy.signal import hilbert

    modal: list[FloatArray] = []
    sig = deck_ambient(rng, n, fs_hz, *args, modal_out=modal, **kwargs)
    w = 2 * np.pi * np.fft.rfftfreq(n, 1.0 / fs_hz)
    w[0] = np.inf
    env = np.array([np.abs(hilbert(np.fft.irfft(np.fft.rfft(acc) / -(w**2), n))) for acc in modal])
    return sig, env
