"""Wind statistics of an anemometer's samples (pure numerics, no ROS).

Conventions (README "Wind"):

* The measured vector is the air's velocity (where it blows *to*), m/s, in the anemometer's
  frame, right-handed with z up; ``azimuth_deg`` is the bearing of its +x axis, clockwise from
  north, so +y points to ``azimuth_deg - 90`` (with ``azimuth_deg`` 0: x north, y west). In
  east/north/up components (:func:`earth_components`)::

      east  = vx sin(az) - vy cos(az)
      north = vx cos(az) + vy sin(az)
      up    = vz

* Directions are meteorological: where the wind comes *from*, degrees clockwise from north,
  in [0, 360): a velocity towards the south is a wind from 0 (north).
* Over an averaging time (10 min, the convention of wind engineering, e.g. EN 1991-1-4 and
  ESDU 85020; and the estimator window) the statistics are, from the mean horizontal velocity
  vector ``(E, N)`` (Kaimal & Finnigan 1994, ch. 1, "natural wind coordinates"):

  - mean speed ``U = |(E, N)|`` (the mean of the along-wind component; the scalar mean of the
    horizontal speeds is larger by the cross-wind turbulence, about ``sigma_v^2 / 2U``),
  - direction from the bearing of ``-(E, N)``,
  - turbulence intensity ``I_u = sigma_u / U``, ``sigma_u`` the standard deviation (population)
    of the along-wind component ``u = (e, n) . (E, N) / U``,
  - vertical angle of attack ``atan2(W, U)``, ``W`` the mean of the vertical component (deg,
    positive when the air rises),
  - incidence relative to the deck normal: the signed angle from the deck's normal bearing
    ``deck_axis_azimuth_deg + 90`` to the wind direction, folded into [-90, 90) (0: the wind
    blows square across the deck, from either side; +-90: along it; positive: the direction
    lies clockwise of the normal). NaN without ``deck_axis_azimuth_deg``.

A mean speed below :data:`CALM_MPS` is calm: its direction, incidence, turbulence intensity and
angle of attack are NaN (undefined).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Below this mean speed, m/s, the direction (and what depends on it) is undefined.
CALM_MPS = 0.5
#: Least share of the averaging time the samples must cover for statistics (else not valid).
MIN_COVERAGE = 0.5


@dataclass(frozen=True)
class WindStats:
    """Wind statistics over one averaging time (see the module docstring).

    ``averaging_s`` the averaging time, s; ``samples`` used; ``coverage`` the share of the
    averaging time they cover (0..1: samples x their median spacing / averaging time);
    ``speed_mps`` U, m/s; ``direction_deg`` from, clockwise from north, [0, 360);
    ``incidence_deg`` from the deck normal, [-90, 90); ``turbulence_intensity`` sigma_u / U;
    ``speed_std_mps`` sigma_u, m/s; ``attack_deg`` the vertical angle of attack, deg. NaN where
    undefined (no samples, calm, no deck axis).
    """

    averaging_s: float
    samples: int = 0
    coverage: float = 0.0
    speed_mps: float = math.nan
    direction_deg: float = math.nan
    incidence_deg: float = math.nan
    turbulence_intensity: float = math.nan
    speed_std_mps: float = math.nan
    attack_deg: float = math.nan

    @property
    def valid(self) -> bool:
        """Enough samples (:data:`MIN_COVERAGE`) for a mean speed."""
        return self.coverage >= MIN_COVERAGE and math.isfinite(self.speed_mps)

    def describe(self) -> str:
        """``7.9 m/s from 278 deg, I_u 0.06`` (or ``no wind data``)."""
        if not self.valid:
            return "no wind data"
        if not math.isfinite(self.direction_deg):
            return f"calm ({self.speed_mps:.1f} m/s)"
        return (f"{self.speed_mps:.1f} m/s from {self.direction_deg:.0f} deg, "
                f"I_u {self.turbulence_intensity:.2f}")


def earth_components(vx: np.ndarray, vy: np.ndarray, vz: np.ndarray, azimuth_deg: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(east, north, up), m/s, of velocities measured in an anemometer frame whose +x axis has
    the bearing ``azimuth_deg`` (clockwise from north; z up, right-handed)."""
    a = math.radians(azimuth_deg)
    return rotated(np.asarray(vx, dtype=float), np.asarray(vy, dtype=float),
                   np.asarray(vz, dtype=float), math.sin(a), math.cos(a))


def rotated(vx: np.ndarray, vy: np.ndarray, vz: np.ndarray, sin_az: float | np.ndarray,
            cos_az: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`earth_components` given the sine and cosine of the bearing: scalars, or one per
    sample (several anemometers' samples at once, :mod:`~vivride_ros.wind.joint`)."""
    return vx * sin_az - vy * cos_az, vx * cos_az + vy * sin_az, vz


def direction_from_deg(east_mps: float, north_mps: float) -> float:
    """Meteorological direction (from, clockwise from north, [0, 360)) of a velocity (east,
    north), deg; NaN for a zero or non-finite vector."""
    if not (math.isfinite(east_mps) and math.isfinite(north_mps)) or (east_mps == 0.0
                                                                        and north_mps == 0.0):
        return math.nan
    return math.degrees(math.atan2(-east_mps, -north_mps)) % 360.0


def incidence_deg(direction_deg: float, deck_axis_azimuth_deg: float | None) -> float:
    """The signed angle from the deck normal (bearing ``deck_axis_azimuth_deg + 90``) to the
    wind direction, folded into [-90, 90) deg (0: square across the deck from either side);
    NaN without a deck axis or a direction."""
    if deck_axis_azimuth_deg is None or not math.isfinite(direction_deg):
        return math.nan
    # (direction - (axis + 90) + 90) mod 180 - 90
    return (direction_deg - deck_axis_azimuth_deg) % 180.0 - 90.0


def wind_statistics(t_s: np.ndarray, east: np.ndarray, north: np.ndarray, up: np.ndarray,
                    averaging_s: float, deck_axis_azimuth_deg: float | None = None,
                    spacing_s: float | None = None) -> WindStats:
    """:class:`WindStats` of samples (stamps ``t_s``, s, increasing; east/north/up velocity,
    m/s) that cover one averaging time ``averaging_s``. ``spacing_s``: the anemometer's sample
    spacing, s, for the coverage (None: the median spacing of these samples)."""
    t = np.asarray(t_s, dtype=float)
    n = int(t.size)
    if n == 0:
        return WindStats(float(averaging_s))
    e = np.asarray(east, dtype=float)
    nn = np.asarray(north, dtype=float)
    me, mn, mw = float(e.sum()) / n, float(nn.sum()) / n, float(np.asarray(up).sum()) / n
    de, dn = e - me, nn - mn  # (two passes: the deviations from the means)
    return stats_from_moments(averaging_s, n, coverage_of(t, averaging_s, spacing_s), me, mn, mw,
                              float(np.dot(de, de)) / n, float(np.dot(dn, dn)) / n,
                              float(np.dot(de, dn)) / n, deck_axis_azimuth_deg)


def coverage_of(t_s: np.ndarray, averaging_s: float, spacing_s: float | None = None) -> float:
    """The share (0..1) of ``averaging_s`` that samples stamped ``t_s`` cover: their count times
    ``spacing_s`` (None or NaN: their median spacing) over the averaging time."""
    n = int(np.size(t_s))
    dt = spacing_s if spacing_s is not None and math.isfinite(spacing_s) else (
        float(np.median(np.diff(t_s))) if n >= 2 else 0.0)
    return min(1.0, n * dt / averaging_s) if dt > 0 else 0.0


def stats_from_moments(averaging_s: float, n: int, coverage: float, mean_east_mps: float,
                       mean_north_mps: float, mean_up_mps: float, var_east: float,
                       var_north: float, cov_east_north: float,
                       deck_axis_azimuth_deg: float | None = None) -> WindStats:
    """:class:`WindStats` of ``n`` samples from their horizontal moments (means, m/s; population
    variances and covariance of east and north, m^2/s^2): ``sigma_u^2 = (E^2 var_e + 2 E N
    cov_en + N^2 var_n) / U^2``, the variance of the along-wind component (module docstring)."""
    if n == 0:
        return WindStats(float(averaging_s))
    me, mn = mean_east_mps, mean_north_mps
    speed = math.hypot(me, mn)
    if speed < CALM_MPS:
        return WindStats(float(averaging_s), n, coverage, speed)
    var_u = (me * me * var_east + 2.0 * me * mn * cov_east_north + mn * mn * var_north) \
        / (speed * speed)
    sigma_u = math.sqrt(max(var_u, 0.0))
    direction = direction_from_deg(me, mn)
    return WindStats(float(averaging_s), n, coverage, speed, direction,
                     incidence_deg(direction, deck_axis_azimuth_deg), sigma_u / speed, sigma_u,
                     math.degrees(math.atan2(mean_up_mps, speed)))


def _median(x: np.ndarray) -> float:
    """``np.median`` of a short 1-d array (the same value, without its overhead)."""
    x = np.sort(x)
    m = x.size // 2
    return float(x[m]) if x.size % 2 else float((x[m - 1] + x[m]) / 2.0)


def spacing_of(t: np.ndarray) -> float:
    """The median spacing of the newest (at most 64) of stamps ``t`` (at least 3), s: a ring's
    :attr:`~vivride_ros.wind.ingest.WindRing.spacing_s` after they are appended."""
    return _median(np.diff(t[-65:]))


def spacing_rows(t: np.ndarray) -> list[float]:
    """:func:`spacing_of` of each row of ``t`` (m, k), k >= 3, s: the same values (the same
    sort and middle), for several anemometers at once."""
    gaps = np.sort(np.diff(t[:, -65:], axis=1), axis=1)
    h = gaps.shape[1] // 2
    return (gaps[:, h] if gaps.shape[1] % 2 else (gaps[:, h - 1] + gaps[:, h]) / 2.0).tolist()


def moment_rows(e: np.ndarray, n: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(6, k): east, north, up and east^2, north^2, east x north of k samples, m/s and m^2/s^2
    (the rows whose prefix sums :class:`~vivride_ros.wind.ingest.WindRing` keeps)."""
    vals = np.empty((6, np.size(e)))
    vals[0], vals[1], vals[2] = e, n, u
    np.multiply(vals[0], vals[0], out=vals[3])
    np.multiply(vals[1], vals[1], out=vals[4])
    np.multiply(vals[0], vals[1], out=vals[5])
    return vals


class WindMean:
    """The running mean of several valid statistics (:func:`mean_wind`'s, one at a time: an
    event's wind over its updates), in O(1) memory."""

    def __init__(self) -> None:
        self.n = 0  # valid entries
        self.speed_sum = 0.0
        self.samples = 0
        self.coverage_sum = 0.0
        self.directed = 0  # of them not calm
        self.east_sum = self.north_sum = 0.0  # the mean velocity vectors, m/s
        self.ti_sum = self.sigma_sum = self.attack_sum = 0.0
        self.averaging_s: float | None = None

    def add(self, s: WindStats) -> None:
        if self.averaging_s is None:
            self.averaging_s = s.averaging_s
        if not s.valid:
            return
        self.n += 1
        self.speed_sum += s.speed_mps
        self.samples += s.samples
        self.coverage_sum += s.coverage
        if math.isfinite(s.direction_deg):
            # a direction "from" d is a velocity towards d + 180
            r = math.radians(s.direction_deg)
            self.directed += 1
            self.east_sum -= s.speed_mps * math.sin(r)
            self.north_sum -= s.speed_mps * math.cos(r)
            self.ti_sum += s.turbulence_intensity
            self.sigma_sum += s.speed_std_mps
            self.attack_sum += s.attack_deg

    def result(self, deck_axis_azimuth_deg: float | None = None,
               averaging_s: float | None = None) -> WindStats:
        avg = float(averaging_s if averaging_s is not None else (self.averaging_s or 0.0))
        if not self.n:
            return WindStats(avg)
        speed = self.speed_sum / self.n
        coverage = self.coverage_sum / self.n
        if not self.directed or speed < CALM_MPS:
            return WindStats(avg, self.samples, coverage, speed)
        direction = direction_from_deg(self.east_sum, self.north_sum)
        k = self.directed
        return WindStats(avg, self.samples, coverage, speed, direction,
                         incidence_deg(direction, deck_axis_azimuth_deg), self.ti_sum / k,
                         self.sigma_sum / k, self.attack_sum / k)


def mean_wind(stats: Sequence[WindStats], deck_axis_azimuth_deg: float | None = None,
              averaging_s: float | None = None) -> WindStats:
    """The mean of several valid statistics (the deck's wind from its anemometers; an event's
    wind from its updates): U the mean of the U's, the direction that of the sum of the mean
    velocity vectors (each U along its direction), I_u, sigma_u and the angle of attack their
    means over the non-calm ones, ``samples`` their sum and ``coverage`` their mean. Invalid
    entries are left out; none valid gives an empty :class:`WindStats` (of ``averaging_s``, else
    the first entry's)."""
    acc = WindMean()
    for s in stats:
        acc.add(s)
    return acc.result(deck_axis_azimuth_deg, averaging_s)


def angle_offset_deg(direction_deg: float | np.ndarray, center_deg: float) -> float | np.ndarray:
    """The signed angle from ``center_deg`` to ``direction_deg``, in [-180, 180) deg."""
    out = (np.asarray(direction_deg, dtype=float) - center_deg + 180.0) % 360.0 - 180.0
    return float(out) if out.ndim == 0 else out
