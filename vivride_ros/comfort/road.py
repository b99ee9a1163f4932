"""Road roughness per ISO 8608 with left/right coherence and exact rear-wheel delay (issue 4).

Spatial displacement PSD (one-sided, m^3), class k = 0..7 for A..H::

    Gd(n0) = 16e-6 * 4**k m^3 at n0 = 0.1 cycles/m, waviness w = 2.

Two shapes (``model``):

* ``"filtered"`` (default) -- the paper's eq. 16, white noise through a first-order filter with
  a low-frequency cut-off n_c: ``Gd(n) = Gd(n0) n0^2 / (n^2 + n_c^2)``, truncated at n_max.
  The paper's n_c = 0.011 m^-1 gives sigma 25 % above ISO's band value; the default
  n_c = 0.01735 m^-1 is chosen so that the profile variance equals ISO's band-limited class
  variance ``Gd(n0) n0^2 (1/n_min - 1/n_max)`` (sigma 3.81 mm for class A).
* ``"iso"`` -- the pure power law ``Gd(n0) (n/n0)^-w`` on [n_min, n_max] = [0.011, 2.83].

Realisations use the random-phase (spectral) method: cosines at n_k = k / P with amplitudes
``sqrt(2 Gd(n_k) dn)`` and seeded random phases, summed by inverse FFT, so the profile is
periodic in P and reproducible from a seed.

Left/right coherence (the paper's eq. 20): ``coh^2 = 1 - 0.45 f`` for f <= 2, 0.1 above, with
f the *temporal* frequency (Hz) at the crossing speed (as the paper states; ``domain="temporal"``)
or, as an option, the spatial frequency n in cycles/m (``domain="spatial"``). The right track is
``Z_R = g Z_L + sqrt(1 - g^2) Z_2`` with g = sqrt(coh^2) and Z_2 independent, so both tracks
have the same PSD and the stated coherence.

Rear wheels: the same spatial profile a wheelbase behind, ``z_rear(t) = z(v t - L)``, applied
exactly as a phase factor ``exp(-i 2 pi n L)`` on the spectral coefficients. This is the exact
delay; the paper's second-order Pade approximation distorts phase above ~v / (2 L) Hz, which
matters for pitch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ROAD_CLASSES = "ABCDEFGH"
N0_CYC_PER_M = 0.1
N_MIN_CYC_PER_M = 0.011
N_MAX_CYC_PER_M = 2.83


def _cutoff_matching_iso_variance() -> float:
    """n_c with Gd0 n0^2 atan(n_max/n_c)/n_c = Gd0 n0^2 (1/n_min - 1/n_max) (fixed point)."""
    target = 1.0 / N_MIN_CYC_PER_M - 1.0 / N_MAX_CYC_PER_M
    nc = N_MIN_CYC_PER_M
    for _ in range(50):
        nc = np.arctan(N_MAX_CYC_PER_M / nc) / target
    return float(nc)


#: Low cut-off of the filtered model giving ISO's band variance (see module docstring).
N_CUTOFF_CYC_PER_M = _cutoff_matching_iso_variance()
ROAD_MODELS = ("filtered", "iso")
COHERENCE_DOMAINS = ("temporal", "spatial")


def check_road_class(road_class: str) -> int:
    """Return the index 0..7 of an ISO 8608 class letter; ValueError naming the allowed range."""
    if not isinstance(road_class, str) or road_class.upper() not in ROAD_CLASSES or len(road_class) != 1:
        raise ValueError(f"road_class must be one of A..H (ISO 8608), got {road_class!r}")
    return ROAD_CLASSES.index(road_class.upper())


def gd_n0_m3(road_class: str) -> float:
    """ISO 8608 class mean Gd(n0) (m^3): 16e-6 * 4**k for class A (k=0) .. H (k=7)."""
    return 16e-6 * 4.0 ** check_road_class(road_class)


def road_psd_spatial(
    n_cyc_per_m: np.ndarray,
    road_class: str,
    *,
    model: str = "filtered",
    n_cutoff_cyc_per_m: float = N_CUTOFF_CYC_PER_M,
    waviness: float = 2.0,
) -> np.ndarray:
    """One-sided spatial displacement PSD Gd(n) (m^3) of an ISO 8608 class (see module doc)."""
    if model not in ROAD_MODELS:
        raise ValueError(f"road model must be one of {', '.join(ROAD_MODELS)}, got {model!r}")
    n = np.abs(np.asarray(n_cyc_per_m, dtype=float))
    g0 = gd_n0_m3(road_class)
    out = np.zeros_like(n)
    if model == "iso":
        band = (n >= N_MIN_CYC_PER_M) & (n <= N_MAX_CYC_PER_M)
        out[band] = g0 * (n[band] / N0_CYC_PER_M) ** (-waviness)
    else:
        band = n <= N_MAX_CYC_PER_M
        out[band] = g0 * N0_CYC_PER_M**2 / (n[band] ** 2 + n_cutoff_cyc_per_m**2)
    return out


def road_psd_temporal(freq_hz: np.ndarray, road_class: str, speed_m_s: float, **kw) -> np.ndarray:
    """One-sided temporal PSD (m^2/Hz) under a wheel at ``speed_m_s``: Gd(f/v) / v."""
    if not speed_m_s > 0:
        raise ValueError(f"speed must be > 0, got {speed_m_s!r}")
    f = np.asarray(freq_hz, dtype=float)
    return road_psd_spatial(f / speed_m_s, road_class, **kw) / speed_m_s


def coherence_sq(freq: np.ndarray) -> np.ndarray:
    """Left/right coherence of the paper's eq. 20: 1 - 0.45 f for f <= 2, else 0.1."""
    f = np.abs(np.asarray(freq, dtype=float))
    return np.where(f <= 2.0, 1.0 - 0.45 * f, 0.1)


def track_coherence_sq(freq_hz: np.ndarray, speed_m_s: float, domain: str = "temporal") -> np.ndarray:
    """coh^2 at temporal frequency ``freq_hz``; ``domain="spatial"`` evaluates eq. 20 at n = f/v."""
    if domain not in COHERENCE_DOMAINS:
        raise ValueError(f"coherence domain must be one of {', '.join(COHERENCE_DOMAINS)}, got {domain!r}")
    f = np.asarray(freq_hz, dtype=float)
    return coherence_sq(f if domain == "temporal" else f / speed_m_s)


@dataclass(frozen=True)
class RoadSpectrum:
    """Spectral coefficients of one left/right realisation on the periodic length ``period_m``.

    ``z(x) = irfft(coef * exp(i 2 pi n x0))`` sampled at ``x0 + j dx``.
    """

    dx_m: float
    n_points: int
    left: np.ndarray
    right: np.ndarray

    @property
    def period_m(self) -> float:
        return self.dx_m * self.n_points

    @property
    def n_cyc_per_m(self) -> np.ndarray:
        return np.fft.rfftfreq(self.n_points, self.dx_m)

    def sample(self, track: str, offset_m: float = 0.0, *, derivative: bool = False) -> np.ndarray:
        """Profile (m) or its slope dz/dx (m/m) at ``offset_m + j dx``, j = 0..n_points-1 (exact shift)."""
        coef = self.left if track == "left" else self.right
        n = self.n_cyc_per_m
        c = coef * np.exp(2j * np.pi * n * offset_m)
        if derivative:
            c = c * (2j * np.pi * n)
        return np.fft.irfft(c, self.n_points)


def generate_road(
    road_class: str,
    speed_m_s: float,
    n_points: int,
    dx_m: float,
    *,
    seed: int | None = 0,
    model: str = "filtered",
    coherence_domain: str = "temporal",
) -> RoadSpectrum:
    """A seeded left/right realisation of an ISO 8608 class by the random-phase method.

    The grid is ``x_j = j dx`` (period ``n_points dx``); coherence per the paper's eq. 20 at the
    crossing speed ``speed_m_s``.
    """
    if n_points < 16 or not dx_m > 0:
        raise ValueError(f"need n_points >= 16 and dx_m > 0, got {n_points}, {dx_m}")
    rng = np.random.default_rng(seed)
    n = np.fft.rfftfreq(n_points, dx_m)
    dn = 1.0 / (n_points * dx_m)
    amp = np.sqrt(2.0 * road_psd_spatial(n, road_class, model=model) * dn)
    amp[0] = 0.0
    if n_points % 2 == 0:
        amp[-1] = 0.0  # Nyquist bin: keep the synthesis exactly real
    ph1 = np.exp(2j * np.pi * rng.random(n.size))
    ph2 = np.exp(2j * np.pi * rng.random(n.size))
    g = np.sqrt(track_coherence_sq(n * speed_m_s, speed_m_s, coherence_domain))
    sa = (n_points / 2.0) * amp
    right = ph2
    right *= sa * np.sqrt(1.0 - g**2)
    right += ph1 * (sa * g)
    left = ph1
    left *= sa
    return RoadSpectrum(dx_m=dx_m, n_points=n_points, left=left, right=right)


def iso_class_sigma_m(road_class: str) -> float:
    """ISO 8608 band-limited class r.m.s. sqrt(Gd(n0) n0^2 (1/n_min - 1/n_max)) (m)."""
    return float(
        np.sqrt(gd_n0_m3(road_class) * N0_CYC_PER_M**2 * (1 / N_MIN_CYC_PER_M - 1 / N_MAX_CYC_PER_M))
    )
