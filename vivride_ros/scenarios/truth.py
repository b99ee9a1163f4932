"""Reading a truth sidecar: the oracle side of decision-speed checks (tests and bench/).

Everything here comes from the truth record (``BAG.truth.json``) or from the comfort model
evaluated at the *true* frequency, never from the estimator or the advisory policy:

* :func:`timeline` — the true time, frequency and amplitude of the strongest component;
* :func:`first_crossing_s` — when the true amplitude first exceeds a threshold;
* :func:`comfort_restriction_amplitude_m` — the smallest antinode amplitude at which the comfort
  model restricts traffic at a frequency (some vehicle type at some posted speed beyond the OVTV
  or MSI limit), by bisection on the model itself (not :mod:`vivride_ros.advisory`);
* :func:`expected_level_at` — the expected advisory level of the sidecar at a time;
* comfort over a crossing (issue 21): :func:`equivalent_envelope_m`, :class:`CrossingOracle`
  (which restrictions true modal envelopes found), :func:`component_amplitudes` (every
  component's true amplitude), :func:`restricts_jointly` (the deterministic model on every
  true tone at once), :func:`joint_crossing_scale`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

#: comfort(vehicle, speeds_kmh, frequency_hz, amplitude_m) -> object with ``ovtv`` and
#: ``msi_percent`` arrays over the speeds (the pipeline's ComfortEvaluator).
Comfort = Callable[[str, np.ndarray, float, float], Any]


def timeline(truth: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t_s, frequency_hz, amplitude_m)`` of the truth timeline (frequency NaN when no VIV)."""
    tl = truth["viv"]["timeline"]
    t = np.array([p["t_s"] for p in tl], dtype=float)
    f = np.array([math.nan if p["frequency_hz"] is None else p["frequency_hz"] for p in tl])
    a = np.array([p["amplitude_m"] for p in tl], dtype=float)
    return t, f, a


def first_crossing_s(t_s: np.ndarray, amplitude_m: np.ndarray,
                     threshold_m: float | np.ndarray) -> float:
    """First time the amplitude exceeds the threshold, linearly interpolated (NaN: never)."""
    thr = np.broadcast_to(np.asarray(threshold_m, dtype=float), amplitude_m.shape)
    above = np.flatnonzero(amplitude_m > thr)
    if not above.size:
        return math.nan
    k = int(above[0])
    if k == 0:
        return float(t_s[0])
    d0, d1 = amplitude_m[k - 1] - thr[k - 1], amplitude_m[k] - thr[k]
    return float(t_s[k - 1] + (t_s[k] - t_s[k - 1]) * (-d0) / (d1 - d0))


def comfort_restriction_amplitude_m(comfort: Comfort, frequency_hz: float,
                                    vehicles: Sequence[str], speeds_kmh: np.ndarray,
                                    ovtv_limit: float, msi_limit_percent: float,
                                    upper_m: float = 1.0, rel_tol: float = 1e-4) -> float:
    """Smallest amplitude at which some vehicle at some speed breaks OVTV or MSI limits, m.

    Bisection on the comfort model at ``frequency_hz`` (OVTV and MSI grow with the amplitude);
    NaN when nothing up to ``upper_m`` breaks a limit.
    """
    speeds = np.asarray(speeds_kmh, dtype=float)

    def restricted(a: float) -> bool:
        for v in vehicles:
            c = comfort(v, speeds, frequency_hz, a)
            if np.any(np.asarray(c.ovtv) > ovtv_limit) or np.any(np.asarray(c.msi_percent) > msi_limit_percent):
                return True
        return False

    if restricted(0.0):
        return 0.0
    if not restricted(upper_m):
        return math.nan
    lo, hi = 0.0, upper_m
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if restricted(mid) else (mid, hi)
    return hi


def expected_level_at(truth: Mapping[str, Any], t_rel_s: float) -> str:
    """The sidecar's expected level at ``t_rel_s`` s after the first sample (ANY outside)."""
    for seg in truth["expected_levels"]:
        if seg["t_start_s"] <= t_rel_s < seg["t_end_s"]:
            return seg["level"]
    return "ANY"


def equivalent_envelope_m(envelope_m: np.ndarray, step_s: float, window_s: float) -> np.ndarray:
    """The equivalent amplitude ``sqrt(mean A^2)`` of true envelopes over the last ``window_s``
    at every sample (``envelope_m``: (..., n), uniform steps of ``step_s``; near the start, over
    what there is), m. A crossing of duration ``window_s`` that ends now felt this (issue 21)."""
    e2 = np.square(np.asarray(envelope_m, dtype=float))
    c = np.concatenate([np.zeros(e2.shape[:-1] + (1,)), np.cumsum(e2, axis=-1)], axis=-1)
    n = e2.shape[-1]
    w = max(int(round(window_s / step_s)), 1)
    k = np.arange(1, n + 1)
    lo = np.maximum(k - w, 0)
    return np.sqrt((c[..., k] - c[..., lo]) / (k - lo))


class CrossingOracle:
    """Which restrictions the true motion founds (issue 21's rule), from the TRUE envelopes of
    every mode (``envelope_m``: (modes, n) at ``fs_hz``; frequencies ``frequencies_hz``) and the
    comfort model at the true frequencies (``comfort``: the pipeline's evaluator; never the
    estimator or the policy):

    * comfort at speed v is founded at t when some mode's equivalent amplitude over the crossing
      window ``[t - L/v, t]`` reaches ``margin`` (0.9) of that mode's comfort amplitude for v
      (the smallest amplitude at which the model restricts v, by bisection; :meth:`founded`);
      ``joint``: when the model's evaluation of every mode together, each at its equivalent
      amplitude over ``margin``, restricts v (mean squares add; it contains the first);
    * closure is founded at t when some mode's true amplitude reaches ``margin`` of 0.04/f.

    A SPEED_LIMIT is founded when some speed it rules out is; a CLOSURE when closure is, or
    comfort at every posted speed (:meth:`judge`). Envelopes are averaged to ``step_s`` first.
    """

    def __init__(self, envelope_m: np.ndarray, fs_hz: float, frequencies_hz: Sequence[float],
                 comfort: Comfort, cfg: Any, margin: float = 0.9, step_s: float = 1.0) -> None:
        from vivride_ros.comfort.joint import ComfortParts

        env = np.atleast_2d(np.asarray(envelope_m, dtype=float))
        per = max(int(round(step_s * fs_hz)), 1)
        n = env.shape[1] // per
        self.step_s = per / fs_hz
        e2 = np.square(env[:, :n * per]).reshape(env.shape[0], n, per).mean(axis=2)
        self.envelope_m = np.sqrt(e2)  # (modes, n) at step_s
        self.frequencies_hz = np.asarray(frequencies_hz, dtype=float)
        self.cfg = cfg
        self.margin = margin
        self.speeds_kmh = cfg.speeds_kmh()
        closure = cfg.closure_coefficient_m_hz / self.frequencies_hz
        self.closure_m = closure
        self.comfort_m = np.array([[comfort_restriction_amplitude_m(
            comfort, f, cfg.vehicles, np.array([v]), cfg.ovtv_limit, cfg.msi_limit_percent,
            upper_m=2.0 * c) for v in self.speeds_kmh] for f, c in zip(self.frequencies_hz, closure)])
        self._eq = [equivalent_envelope_m(self.envelope_m, self.step_s, T)
                    for T in cfg.crossing_times_s()]  # per speed: (modes, n)
        parts = ComfortParts(comfort, self.speeds_kmh)
        self._road = {v: parts.road(v) for v in cfg.vehicles}
        self._tones = {v: [parts.tone(v, float(f)) for f in self.frequencies_hz] for v in cfg.vehicles}

    def _index(self, t_s: float) -> int:
        return int(min(max(math.floor(t_s / self.step_s + 1e-9) - 1, 0), self.envelope_m.shape[1] - 1))

    def founded(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(per-mode rule, joint rule): is comfort founded at each candidate speed at ``t_s``
        (s from the first sample)?"""
        k = self._index(t_s)
        per_mode = np.zeros(self.speeds_kmh.size, dtype=bool)
        joint = np.zeros(self.speeds_kmh.size, dtype=bool)
        cfg = self.cfg
        for s in range(self.speeds_kmh.size):
            eq = self._eq[s][:, k]
            lim = self.comfort_m[:, s]
            per_mode[s] = bool(np.any(np.isfinite(lim) & (eq >= self.margin * lim)))
            a2 = (eq / self.margin) ** 2
            for v in cfg.vehicles:
                r = self._road[v]
                o2 = r.ovtv2[s] + sum(a * t.ovtv2[s] for a, t in zip(a2, self._tones[v]))
                m2 = r.msdv2[s] + sum(a * t.msdv2[s] for a, t in zip(a2, self._tones[v]))
                if math.sqrt(o2) > cfg.ovtv_limit or r.km[s] * math.sqrt(m2) > cfg.msi_limit_percent:
                    joint[s] = True
                    break
        return per_mode, joint | per_mode

    def closure_founded(self, t_s: float) -> bool:
        """Does some mode's true amplitude reach ``margin`` of its closure amplitude at ``t_s``?"""
        k = self._index(t_s)
        return bool(np.any(self.envelope_m[:, k] >= self.margin * self.closure_m))

    def judge(self, level: str, min_speed_kmh: float, max_speed_kmh: float, t_s: float
              ) -> tuple[bool, bool]:
        """(founded by the per-mode rule, founded by the joint rule) of an advisory posted at
        ``t_s``: ``level`` SPEED_LIMIT with its band, or CLOSURE."""
        per_mode, joint = self.founded(t_s)
        if level == "CLOSURE":
            close = self.closure_founded(t_s)
            return close or bool(per_mode.all()), close or bool(joint.all())
        out = ~((self.speeds_kmh >= min_speed_kmh - 1e-9) & (self.speeds_kmh <= max_speed_kmh + 1e-9))
        return bool(np.any(per_mode & out)), bool(np.any(joint & out))


def component_amplitudes(truth: Mapping[str, Any], t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(frequency_hz (c,), amplitude_m (c, n))``: every VIV component's true frequency (its
    first frequency breakpoint) and antinode amplitude at ``t_s`` (s after the first sample),
    from the sidecar's breakpoints."""
    from vivride_ros.scenarios.synth import PiecewiseCurve

    comps = truth["viv"]["components"]
    t = np.asarray(t_s, dtype=float)
    f = np.array([c["frequency_breakpoints"][0][1] for c in comps], dtype=float)
    a = np.array([PiecewiseCurve.from_breakpoints(c["amplitude_breakpoints"], c["envelope"]).value(t)
                  for c in comps]).reshape(len(comps), t.size)
    return f, a


def restricts_jointly(tones: Sequence[tuple[float, float]], cfg: Any, road_class: str | None = "A",
                      bridge: Any = None) -> bool:
    """Does the comfort model's own deterministic evaluation of one crossing of the deck moving
    in every tone at once ((frequency Hz, antinode amplitude m) each) break the OVTV or MSI
    limit for some vehicle type of ``cfg`` at some posted speed?"""
    from vivride_ros.comfort.crossing import crossing_comfort

    freqs = [f for f, _ in tones]
    amps = [a for _, a in tones]
    for v in cfg.vehicles:
        for s in cfg.speeds_kmh():
            c = crossing_comfort(v, float(s), road_class, freqs, amps, method="deterministic",
                                 bridge=bridge)
            if c.ovtv > cfg.ovtv_limit or c.msi_percent > cfg.msi_limit_percent:
                return True
    return False


def joint_crossing_scale(comfort: Comfort, cfg: Any, tones: Sequence[tuple[float, float]],
                         rel_tol: float = 1e-4) -> float:
    """The factor s at which the deck moving in every tone at s times its amplitude first
    restricts some posted speed for some vehicle type (the comfort model's parts at the true
    frequencies, every tone at once; bisection on [0, 1], 1.0 when nothing up to 1 restricts):
    on a common linear ramp of every tone it dates the true joint crossing."""
    from vivride_ros.comfort.joint import ComfortParts, joint_comfort

    parts = ComfortParts(comfort, cfg.speeds_kmh(), cfg.vehicles)

    def restricts(x: float) -> bool:
        for v in cfg.vehicles:
            j = joint_comfort(parts.road(v), [parts.tone(v, f) for f, _ in tones],
                              [(x * a) ** 2 for _, a in tones])
            if np.any(j.ovtv > cfg.ovtv_limit) or np.any(j.msi_percent > cfg.msi_limit_percent):
                return True
        return False

    lo, hi = 0.0, 1.0
    while hi - lo > rel_tol:
        lo, hi = (lo, (lo + hi) / 2) if restricts((lo + hi) / 2) else ((lo + hi) / 2, hi)
    return hi


#: The mode's own buffeting is its response within this fraction of its frequency (the
#: resonance: at 0.5-1 % damping over 97 % of its motion; the off-resonance tail of a
#: velocity-shaped drive divided by w^2 grows without bound toward 0 Hz).
MODE_BAND_REL = 0.1


def mode_envelope_m(truth: Mapping[str, Any], mode_frequency_hz: float, *,
                    buffeting: bool = True, analytic: bool = False) -> np.ndarray:
    """The whole motion of one bridge mode at its antinode, m, at every sample (``t = i /
    fs_hz``): the Hilbert envelope of its displacement, the VIV components of that mode plus
    the mode's own buffeting (the truth's VIV timeline leaves the buffeting out), as issue 21's
    true modal envelopes (:func:`~vivride_ros.estimation.simulate.deck_ambient_truth`).

    The buffeting is drawn again from the sidecar of :func:`~vivride_ros.scenarios.synth.
    synthesize` (its ``seed``, ``n_samples``, ``fs_hz`` and per-mode ``buffeting`` record: the
    same stream, the same draws; periodic over the record, so its analytic signal by the FFT
    is exact); the VIV's analytic displacement is ``-i A(t) e^{i phi(t)}`` from the
    breakpoints and ``phase_rad``. The mode is the one within 1e-9 Hz of
    ``mode_frequency_hz``; its buffeting, its response within ``MODE_BAND_REL`` of it.

    ``buffeting=False``: the VIV components alone (the truth's lock-in envelope, for
    comparison); ``analytic=True``: the complex analytic displacement ``z`` itself, m (its real
    part the antinode displacement, its modulus the envelope), for a window measure of it
    (bench/bench_catalog.py's whole-motion onset truth)."""
    from scipy.signal import hilbert

    from vivride_ros.scenarios.synth import PiecewiseCurve, _resonator_response, _shaped_noise

    n, fs = int(truth["n_samples"]), float(truth["fs_hz"])
    t = np.arange(n) / fs
    z = np.zeros(n, dtype=complex)
    buff = truth.get("buffeting") if buffeting else None
    if buff:
        rng = np.random.default_rng(np.random.SeedSequence(int(truth["seed"])).spawn(6)[0])
        freqs = np.fft.rfftfreq(n, 1.0 / fs)
        w = 2 * np.pi * freqs
        w[0] = np.inf
        for m in buff["modes"]:  # every mode's draw, in the generator's order
            q = _shaped_noise(rng, n, _resonator_response(freqs, m["frequency_hz"],
                                                          m["damping_ratio"]), m["rms_ms2"])
            if abs(m["frequency_hz"] - mode_frequency_hz) <= 1e-9:
                near = np.abs(freqs - mode_frequency_hz) <= MODE_BAND_REL * mode_frequency_hz
                z += hilbert(np.fft.irfft(np.fft.rfft(q) * near / -(w**2), n))
    for c in truth["viv"]["components"]:
        if abs(c["mode_frequency_hz"] - mode_frequency_hz) > 1e-9:
            continue
        a = PiecewiseCurve.from_breakpoints(c["amplitude_breakpoints"], c["envelope"]).value(t)
        phi = c["phase_rad"] + 2 * np.pi * PiecewiseCurve.from_breakpoints(
            c["frequency_breakpoints"], c["envelope"]).integral(t)
        z += -1j * a * np.exp(1j * phi)
    return z if analytic else np.abs(z)
