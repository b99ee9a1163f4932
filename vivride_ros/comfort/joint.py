"""Comfort of a crossing when the deck moves in several narrow-band components at once (issue 21).

The vehicle is linear and its inputs are independent (the road, and deck tones of different
frequencies with independent phases), so every weighted mean square of a crossing is a sum of
parts (:func:`~vivride_ros.comfort.deterministic.sum_parts`): for one vehicle at each speed

    OVTV^2 = road_ovtv2 + sum_j A_j^2 unit_ovtv2(f_j)
    MSDV^2 = road_msdv2 + sum_j A_j^2 unit_msdv2(f_j)          MSI = K_m MSDV

(ISO 2631-1 eq. 10 and Annex D; ``A_j`` the antinode amplitude of tone ``j``, ``unit_*`` its part
per m^2). The table stores exactly these parts (:mod:`.table`) and the deterministic evaluation
computes them (:mod:`.deterministic`); :class:`ComfortParts` reads them back from any evaluator
``(vehicle, speeds_kmh, frequency_hz, amplitude_m) -> ovtv, msdv, msi_percent, exposure_s``
(arrays over speeds) by two evaluations, at no deck motion and at ``UNIT_AMPLITUDE_M``: exact for
a model that is linear in the deck input, which the table, ``simulate`` (the deterministic
expectation) and the paper's model are. :func:`joint_comfort` adds them up.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: The amplitude at which :class:`ComfortParts` reads a tone's part per m^2, m.
UNIT_AMPLITUDE_M = 1.0
#: Where :class:`ComfortParts` reads K_m when the road alone gives no MSDV (a smooth road), Hz:
#: any frequency the model covers (K_m is a constant of the criterion, ISO 2631-1 Annex D).
KM_FREQUENCY_HZ = 0.3
#: Most tone parts :class:`ComfortParts` keeps (then afresh).
MAX_KEPT = 1024

#: evaluate(vehicle, speeds_kmh, frequency_hz (NaN: no deck motion), amplitude_m) -> an object
#: with ``ovtv`` (m/s^2), ``msdv`` (m/s^1.5), ``msi_percent`` and ``exposure_s`` arrays over speeds
Evaluator = Callable[[str, np.ndarray, float, float], Any]


@dataclass(frozen=True)
class RoadPart:
    """One vehicle's crossings without deck motion, arrays over the candidate speeds:
    ``ovtv2`` (m^2/s^4), ``msdv2`` (m^2/s^3, over the crossing), ``km`` (MSI % per m/s^1.5:
    ISO 2631-1 Annex D's K_m, in percent) and ``exposure_s`` (crossing time, s)."""

    ovtv2: np.ndarray
    msdv2: np.ndarray
    km: np.ndarray
    exposure_s: np.ndarray


@dataclass(frozen=True)
class TonePart:
    """One deck tone's part of one vehicle's crossings per m^2 of antinode amplitude, arrays over
    the candidate speeds: ``ovtv2`` (1/s^4) and ``msdv2`` (1/s^3)."""

    ovtv2: np.ndarray
    msdv2: np.ndarray

    def worst(self, other: TonePart) -> TonePart:
        """The larger of two parts at every speed (OVTV and MSI both grow with each part)."""
        return TonePart(np.maximum(self.ovtv2, other.ovtv2), np.maximum(self.msdv2, other.msdv2))


@dataclass(frozen=True)
class JointComfort:
    """One vehicle's comfort over its crossing at each candidate speed (arrays over speeds):
    ``ovtv`` m/s^2, ``msdv`` m/s^1.5, ``msi_percent``, ``exposure_s``; and each tone's share of
    OVTV^2 and MSDV^2 (``tone_ovtv2``, ``tone_msdv2``: (tones, speeds), its ``unit x mean
    square`` and its part of the uncertainty margin) beside the road's."""

    ovtv: np.ndarray
    msdv: np.ndarray
    msi_percent: np.ndarray
    exposure_s: np.ndarray
    tone_ovtv2: np.ndarray
    tone_msdv2: np.ndarray
    road: RoadPart


def _with_margin(unit: np.ndarray, ms: np.ndarray, ms_sd: np.ndarray, k: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(tones, ..., speeds) shares ``unit ms`` plus each tone's part of the margin ``k sqrt(
    sum_j (unit_j sd_j)^2)`` (in proportion to its variance), and their total."""
    base = unit * ms
    var = np.square(unit * ms_sd)
    tot_var = var.sum(axis=0)
    margin = k * np.sqrt(tot_var)
    share = base + np.divide(var * margin, tot_var, out=np.zeros_like(var), where=tot_var > 0)
    return share, base.sum(axis=0) + margin


def _per_tone(values: Sequence[np.ndarray | float] | np.ndarray, m: int, n: tuple[int, ...]
              ) -> np.ndarray:
    """(m, speeds) from one value per tone or one per tone and speed."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim < 2:
        arr = arr.reshape((m,) + (1,) * len(n))
    return np.broadcast_to(arr, (m,) + n)


def joint_comfort(road: RoadPart, tones: Sequence[TonePart],
                  mean_squares_m2: Sequence[np.ndarray | float] | np.ndarray,
                  mean_square_std_m2: Sequence[np.ndarray | float] | np.ndarray | None = None,
                  k: float = 0.0) -> JointComfort:
    """OVTV, MSDV and MSI of one vehicle's crossings of a deck moving in every tone at once:
    the road's part plus each tone's unit part times its mean square ``A_j^2`` (module doc).
    ``mean_squares_m2[j]``: tone ``j``'s squared antinode amplitude (its equivalent over the
    crossing), m^2, one for every speed or one per speed (a vehicle at another speed spends
    another time on the deck, so it may feel another amplitude). With ``mean_square_std_m2``
    (their 1-sigma, independent errors) the result is conservative by ``k`` sigma of the sum:
    ``sum_j unit_j A_j^2 + k sqrt(sum_j (unit_j sigma_j)^2)``, per criterion."""
    n = road.ovtv2.shape
    m = len(tones)
    u_o = np.array([t.ovtv2 for t in tones], dtype=float).reshape((m,) + n)
    u_m = np.array([t.msdv2 for t in tones], dtype=float).reshape((m,) + n)
    ms = _per_tone(mean_squares_m2, m, n)
    sd = np.zeros((m,) + n) if mean_square_std_m2 is None else _per_tone(mean_square_std_m2, m, n)
    return _joint(road, u_o, u_m, ms, sd, k)


def _joint(road: RoadPart, u_o: np.ndarray, u_m: np.ndarray, ms: np.ndarray, sd: np.ndarray,
           k: float) -> JointComfort:
    share_o, sum_o = _with_margin(u_o, ms, sd, k)
    share_m, sum_m = _with_margin(u_m, ms, sd, k)
    msdv = np.sqrt(np.maximum(road.msdv2 + sum_m, 0.0))
    return JointComfort(np.sqrt(np.maximum(road.ovtv2 + sum_o, 0.0)), msdv,
                        road.km * msdv, road.exposure_s, share_o, share_m, road)


class ComfortParts:
    """The road part and the tones' unit parts of an evaluator at fixed candidate speeds, for
    every vehicle type at once, read back by two evaluations each (module doc) and kept
    (bounded: ``MAX_KEPT`` frequencies, then afresh). ``speeds_kmh``: the candidate speeds every
    part is over. An evaluator with a ``many(vehicles, speeds_kmh, frequency_hz, amplitude_m)``
    attribute (arrays (vehicles, speeds) of the same four quantities, e.g. the table's
    :meth:`~vivride_ros.comfort.table.ComfortTable.query_many`) is asked once per frequency;
    one with a ``parts(vehicles, speeds_kmh, freqs_hz)`` attribute that stores the parts (the
    table's :meth:`~vivride_ros.comfort.table.ComfortTable.parts_many`: the same values without
    the square roots) gives them for many frequencies at once; ``None`` from either: the
    two evaluations."""

    def __init__(self, evaluate: Evaluator, speeds_kmh: np.ndarray,
                 vehicles: Sequence[str] = ()) -> None:
        self.evaluate = evaluate
        self.speeds_kmh = np.asarray(speeds_kmh, dtype=float)
        self.vehicles = tuple(vehicles)
        self._road: dict[str, RoadPart] = {}
        self._all_road: RoadPart | None = None
        self._tones: dict[float, tuple[np.ndarray, np.ndarray]] = {}  # f -> (V, S) ovtv2, msdv2

    def _rows(self, vehicles: Sequence[str], f: float, amp: float) -> list[Any]:
        many = getattr(self.evaluate, "many", None)
        if many is not None and tuple(vehicles) == self.vehicles:
            r = many(list(vehicles), self.speeds_kmh, f, amp)
            if r is not None:
                return [_Row(r["ovtv"][i], r["msdv"][i], r["msi_percent"][i], r["exposure_s"][i])
                        for i in range(len(vehicles))]
        return [self.evaluate(v, self.speeds_kmh, f, amp) for v in vehicles]

    def road(self, vehicle: str) -> RoadPart:
        """``vehicle``'s crossings without deck motion."""
        part = self._road.get(vehicle)
        if part is None:
            c, = self._rows((vehicle,), math.nan, 0.0)
            msdv = np.asarray(c.msdv, dtype=float)
            k = c
            if not np.all(msdv > 0):  # a smooth road: K_m from an evaluation with deck motion
                k, = self._rows((vehicle,), KM_FREQUENCY_HZ, UNIT_AMPLITUDE_M)
            k_msdv = np.asarray(k.msdv, dtype=float)
            km = np.divide(np.asarray(k.msi_percent, dtype=float), k_msdv,
                           out=np.zeros_like(k_msdv), where=k_msdv > 0)
            part = self._road[vehicle] = RoadPart(
                np.square(np.asarray(c.ovtv, dtype=float)), np.square(msdv), km,
                np.asarray(c.exposure_s, dtype=float))
        return part

    def _stored(self, freqs_hz: Sequence[float]) -> dict[str, np.ndarray] | None:
        """The evaluator's own parts (``parts`` attribute, e.g. the table's), or None."""
        fn = getattr(self.evaluate, "parts", None)
        return None if fn is None else fn(list(self.vehicles), self.speeds_kmh,
                                          np.asarray(freqs_hz, dtype=float))

    def roads(self) -> RoadPart:
        """Every vehicle's road part, arrays (vehicles, speeds) in ``vehicles`` order."""
        if self._all_road is None:
            got = self._stored([])
            if got is not None:
                v = len(self.vehicles)
                self._all_road = RoadPart(got["road_ovtv2"], got["road_msdv2"],
                                          np.broadcast_to(got["km"], (v, self.speeds_kmh.size)),
                                          np.broadcast_to(got["exposure_s"], (v, self.speeds_kmh.size)))
            else:
                parts = [self.road(v) for v in self.vehicles]
                self._all_road = RoadPart(*(np.array([getattr(p, f) for p in parts])
                                            for f in ("ovtv2", "msdv2", "km", "exposure_s")))
        return self._all_road

    def _prefetch(self, freqs_hz: Sequence[float]) -> None:
        """Read the unit parts of the frequencies not yet kept in one go where the evaluator
        keeps them itself."""
        new = sorted({f for f in map(float, freqs_hz) if f not in self._tones})
        if not new or getattr(self.evaluate, "parts", None) is None:
            return
        got = self._stored(new)
        if got is None:  # some outside what it stores: each alone (a value must not depend on
            for f in new:  # the others asked with it)
                one = self._stored([f])
                if one is not None:
                    self._keep(f, (one["unit_ovtv2"][0], one["unit_msdv2"][0]))
            return
        for f, o, m in zip(new, got["unit_ovtv2"], got["unit_msdv2"]):
            self._keep(f, (o, m))

    def _keep(self, f: float, parts: tuple[np.ndarray, np.ndarray]) -> None:
        if len(self._tones) >= MAX_KEPT:
            self._tones.clear()
        self._tones[f] = parts

    def _tone_all(self, frequency_hz: float) -> tuple[np.ndarray, np.ndarray]:
        f = float(frequency_hz)
        got = self._tones.get(f)
        if got is None and getattr(self.evaluate, "parts", None) is not None:
            self._prefetch([f])
            got = self._tones.get(f)
        if got is None:
            road = self.roads()
            rows = self._rows(self.vehicles, f, UNIT_AMPLITUDE_M)
            a2 = UNIT_AMPLITUDE_M**2
            o = np.maximum(np.square(np.array([r.ovtv for r in rows], dtype=float)) - road.ovtv2, 0.0)
            m = np.maximum(np.square(np.array([r.msdv for r in rows], dtype=float)) - road.msdv2, 0.0)
            got = (o / a2, m / a2)
            self._keep(f, got)
        return got

    def tone(self, vehicle: str, frequency_hz: float) -> TonePart:
        """A deck tone's part of ``vehicle``'s crossings per m^2 of antinode amplitude."""
        if vehicle not in self.vehicles:
            self.vehicles += (vehicle,)
            self._all_road, self._tones = None, {}
        i = self.vehicles.index(vehicle)
        o, m = self._tone_all(frequency_hz)
        return TonePart(o[i], m[i])

    def worst_tones(self, frequencies_hz: Sequence[Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
        """Every vehicle's unit parts of each tone at the worst of its frequencies (an uncertain
        frequency: f and f +- k sigma), arrays (tones, vehicles, speeds) of OVTV^2 and MSDV^2."""
        self._prefetch([f for fs in frequencies_hz for f in fs])
        v, s = len(self.vehicles), self.speeds_kmh.size
        out_o = np.zeros((len(frequencies_hz), v, s))
        out_m = np.zeros((len(frequencies_hz), v, s))
        for j, fs in enumerate(frequencies_hz):
            for f in fs:
                o, m = self._tone_all(f)
                np.maximum(out_o[j], o, out=out_o[j])
                np.maximum(out_m[j], m, out=out_m[j])
        return out_o, out_m


@dataclass(frozen=True)
class _Row:
    ovtv: np.ndarray
    msdv: np.ndarray
    msi_percent: np.ndarray
    exposure_s: np.ndarray


def joint_comfort_all(road: RoadPart, unit_ovtv2: np.ndarray, unit_msdv2: np.ndarray,
                      mean_squares_m2: np.ndarray, mean_square_std_m2: np.ndarray, k: float
                      ) -> JointComfort:
    """:func:`joint_comfort` of every vehicle at once: ``road`` arrays (vehicles, speeds), unit
    parts (tones, vehicles, speeds), mean squares and their 1-sigma (tones, speeds); the result's
    arrays are (vehicles, speeds) and its shares (tones, vehicles, speeds)."""
    ms = np.asarray(mean_squares_m2, dtype=float)[:, None, :]
    sd = np.asarray(mean_square_std_m2, dtype=float)[:, None, :]
    return _joint(road, unit_ovtv2, unit_msdv2, ms, sd, k)
