"""The vertical axis checked against gravity (issue 20, item 6).

An accelerometer at rest reads the specific force: +9.81 m/s^2 on the axis that points up
(REP 145; sensor_msgs/Imu and geometry_msgs/AccelStamped carry it). Deck motion adds a few
tenths at most, with a mean of zero. So the mean of each axis over a few seconds tells which axis
points up, and a sensors file whose ``vertical_axis`` (or ``scale``, ``vertical_sign``) does not
say the same reads the wrong motion: a sensor mounted on its side with the default
``vertical_axis: z`` measures lateral motion as "vertical" and would report a quiet deck through
any VIV.

:class:`GravityCheck` keeps, per sensor, the sums of each axis's raw samples since the last
:meth:`~GravityCheck.evaluate` (O(1) memory, a few additions per sample) and judges them at every
full update (:data:`MIN_SAMPLES` at least; with fewer the last verdict stands):

* the axis with the largest ``|mean| * |scale|`` holds gravity. If that is not the configured
  vertical axis, or the vertical axis's ``|mean| * |scale|`` is outside
  ``[1 - GRAVITY_TOLERANCE, 1 + GRAVITY_TOLERANCE] * g`` (a tilt beyond 37 degrees, a wrong
  ``scale``, data in g, or a driver that removed gravity), the sensor is **misread**: an ERROR
  naming the axis that holds gravity and the key to fix, and out of the evidence until the check
  passes again (:mod:`~vivride_ros.estimation.health`);
* the vertical axis reading ``-g`` (``vertical_sign`` wrong: mounted upside down) is an ERROR
  too, but the sensor stays in the evidence (its amplitude is right; the shape fit's fault
  diagnosis names the inversion as well).

Which sensors are checked: those whose messages are sensor_msgs/Imu or AccelStamped, unless the
sensors file says ``gravity: false`` (a driver that removes gravity); AccelerationBlock sensors
only with ``gravity: true`` (blocks carry gravity only when their acquisition says so).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

#: Standard gravity, m/s^2 (ISO 80000-3).
GRAVITY_MS2 = 9.80665
#: Accepted relative deviation of the vertical axis's mean from g (0.2: tilt up to 37 degrees,
#: a scale within 20 %).
GRAVITY_TOLERANCE = 0.2
#: Fewest samples of a sensor between two evaluations for a verdict.
MIN_SAMPLES = 16
_AXES = "xyz"


@dataclass(frozen=True)
class GravityVerdict:
    """A failed check: ``message`` for /diagnostics (names the sensor's axis holding gravity and
    the sensors-file key to fix); ``misread``: the vertical axis does not carry the vertical
    (the sensor is out of the evidence), False for a sign only."""

    message: str
    misread: bool
    gravity_axis: str


def judge(means_ms2: Sequence[float], vertical_axis: str, vertical_sign: float,
          sensor_id: str = "") -> GravityVerdict | None:
    """The verdict on one sensor's per-axis means (x, y, z; m/s^2 after ``scale``, NaN for an axis
    not delivered), or None when the configured vertical axis carries +g. (Three numbers: plain
    Python, the text only for a failed check.)"""
    m = [float(v) for v in means_ms2]
    mags = [abs(v) if math.isfinite(v) else -1.0 for v in m]
    g_axis = _AXES[mags.index(max(mags))]
    mv = m[_AXES.index(vertical_axis)]
    if not math.isfinite(mv):
        return None

    def who_and_means() -> tuple[str, str]:
        fmt = ", ".join(f"{a} {x:+.2f}" for a, x in zip(_AXES, m) if math.isfinite(x))
        return (f"sensor {sensor_id}: " if sensor_id else ""), fmt

    if g_axis != vertical_axis and max(mags) > abs(mv):
        who, fmt = who_and_means()
        sign = 1 if m[_AXES.index(g_axis)] > 0 else -1
        fix = f"`vertical_axis: {g_axis}`" + (", `vertical_sign: -1`" if sign < 0 else "")
        return GravityVerdict(
            f"{who}gravity is on axis {g_axis}, not on the vertical axis {vertical_axis} "
            f"(means {fmt} m/s^2): mounted otherwise than sensors_file says; set {fix} "
            "(or `gravity: false` if its driver removes gravity)", True, g_axis)
    if abs(abs(mv) - GRAVITY_MS2) > GRAVITY_TOLERANCE * GRAVITY_MS2:
        who, fmt = who_and_means()
        return GravityVerdict(
            f"{who}the vertical axis {vertical_axis} carries {abs(mv):.2f} m/s^2 of mean, not "
            f"about {GRAVITY_MS2:.2f} (gravity; means {fmt} m/s^2): check `scale` (data in g? "
            f"scale: {GRAVITY_MS2:g}), or set `gravity: false` if its driver removes gravity",
            True, g_axis)
    if mv * vertical_sign < 0:
        who, _ = who_and_means()
        return GravityVerdict(
            f"{who}the vertical axis {vertical_axis} reads {mv * vertical_sign:+.2f} m/s^2 of "
            f"gravity (upside down?): set `vertical_sign: {-int(vertical_sign)}`", False, g_axis)
    return None


class GravityCheck:
    """Running per-axis sums of the sensors whose vertical axis is checked (see the module)."""

    def __init__(self, sensors: Iterable[object]) -> None:
        #: sensor id -> (vertical axis, vertical sign, |scale|, scale sign) of the checked ones
        self._cfg: dict[str, tuple[str, float, float]] = {}
        self._sums: dict[str, list[float]] = {}
        self.verdicts: dict[str, GravityVerdict] = {}
        for s in sensors:
            sid = getattr(s, "id")
            self._cfg[sid] = (getattr(s, "vertical_axis", "z"), float(getattr(s, "vertical_sign", 1.0)),
                              float(getattr(s, "scale", 1.0)))
            self._sums[sid] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # sum x, y, z; count x, y, z

    def add_sample(self, sensor_id: str, ax: float, ay: float, az: float) -> None:
        """One raw 3-axis sample (non-finite values are skipped)."""
        s = self._sums[sensor_id]
        if math.isfinite(ax) and math.isfinite(ay) and math.isfinite(az):
            s[0] += ax
            s[1] += ay
            s[2] += az
            s[3] += 1.0
            s[4] += 1.0
            s[5] += 1.0

    def add_rows(self, sensor_id: str, rows: np.ndarray, axes: Sequence[str] = _AXES) -> None:
        """Raw samples, one row per sample, columns the axes ``axes`` (non-finite skipped)."""
        if not rows.size:
            return
        s = self._sums[sensor_id]
        total_rows = rows.sum(axis=0)
        if np.isfinite(total_rows).all():  # the usual case: every value finite
            sums, counts = total_rows.tolist(), [rows.shape[0]] * rows.shape[1]
        else:
            ok = np.isfinite(rows)
            sums, counts = np.where(ok, rows, 0.0).sum(axis=0).tolist(), ok.sum(axis=0).tolist()
        for a, total, n in zip(axes, sums, counts):
            k = _AXES.find(a)
            if k >= 0:
                s[k] += total
                s[3 + k] += n

    def evaluate(self) -> dict[str, GravityVerdict]:
        """Judge every sensor with at least :data:`MIN_SAMPLES` samples since the last call (the
        others keep their verdict), restart the sums, and return the failed checks."""
        for sid, s in self._sums.items():
            if max(s[3:]) < MIN_SAMPLES:
                continue
            axis, sign, scale = self._cfg[sid]
            means = [s[k] / s[3 + k] * scale if s[3 + k] >= MIN_SAMPLES else math.nan
                     for k in range(3)]
            verdict = judge(means, axis, sign, sid)
            if verdict is None:
                self.verdicts.pop(sid, None)
            else:
                self.verdicts[sid] = verdict
            s[:] = [0.0] * 6
        return self.verdicts
