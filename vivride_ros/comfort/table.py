"""Precomputed comfort model: road and VIV parts over (vehicle, speed, VIV frequency) (issue 4).

The vehicle is linear, so for one vehicle and speed every weighted mean square is
``road(class) + A^2 viv(f)`` (cross term zero in expectation, see :mod:`.deterministic`), and the
road part scales with the ISO 8608 class's Gd(n0) (x4 per class). The table therefore stores,
from the deterministic evaluation with the default conventions:

* ``road_ovtv2[v, s]``  sum_i k_i^2 E[a_wi^2] of the class-A road (m^2/s^4)
* ``road_msdv2_rate[v, s]``  sum over the MSI axes of E[a_wf^2] (m^2/s^4 = MSDV^2 per second)
* ``viv_ovtv2[v, s, f]``, ``viv_msdv2_rate[v, s, f]``  the same per unit VIV amplitude (1/m^2)

and a query combines them: ``OVTV^2 = 4^k road_ovtv2 + A^2 viv_ovtv2``,
``MSDV^2 = (4^k road_msdv2_rate + A^2 viv_msdv2_rate) L / v``, ``MSI = K_m MSDV``; linear
interpolation in speed and in log frequency. Each frequency of the grid uses the shape of the
bridge mode nearest in frequency; the grid contains every mode frequency exactly.
"""

from __future__ import annotations

import bisect
import hashlib
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from vivride_ros.config import CONFIG_DIR

from .bridge import Bridge, load_bridge
from .conventions import PAPER, Conventions
from .deterministic import ExpectedComfort, VivEvaluator, road_mean_squares
from .road import check_road_class
from .vehicles import Vehicle, load_vehicles

DEFAULT_TABLE_PATH = CONFIG_DIR / "comfort_table.npz"
FORMAT_VERSION = 1
DEFAULT_SPEEDS_KMH = np.arange(20.0, 120.0 + 1e-9, 5.0)
TABLE_FS_HZ = 16.0


def default_frequency_grid(bridge: Bridge, n: int = 24, f_min_hz: float = 0.05, f_max_hz: float = 1.0) -> np.ndarray:
    """Log grid from ``f_min_hz`` to ``f_max_hz`` merged with every mode frequency (Hz)."""
    grid = np.geomspace(f_min_hz, f_max_hz, n)
    modes = bridge.mode_frequencies_hz
    keep = [g for g in grid if np.min(np.abs(np.log(g / modes))) > 0.04]  # avoid near-duplicates
    return np.unique(np.concatenate([keep, modes]))


def _fingerprint(obj: object) -> str:
    return hashlib.sha256(repr(obj).encode()).hexdigest()[:16]


def bridge_fingerprint(bridge: Bridge) -> str:
    """Identity of the bridge's length and modes (frequencies and shapes)."""
    parts = [bridge.length_m] + [
        (m.frequency_hz, m.half_waves, np.round(m.psi_grid, 9).tolist()) for m in bridge.modes
    ]
    return _fingerprint(parts)


def vehicle_fingerprint(vehicle: Vehicle) -> str:
    return _fingerprint(vehicle)


#: Sets of (vehicles, speeds, road class) whose interpolation :meth:`ComfortTable.query_many`
#: keeps (then afresh).
_SPEED_PARTS_KEPT = 16


def _interp_speed(table: np.ndarray, idx: np.ndarray, j: np.ndarray, ws: np.ndarray) -> np.ndarray:
    """Rows ``idx`` of ``table`` (vehicles x speeds of the table) linearly interpolated at the
    speeds of bracket ``j`` and weight ``ws``: (len(idx), len(j))."""
    t = table[idx]
    return t[:, j] * (1.0 - ws) + t[:, j + 1] * ws


class ComfortTable:
    """The loaded table; :meth:`query` answers in microseconds (pure-Python interpolation)."""

    def __init__(self, arrays: dict[str, np.ndarray], meta: dict) -> None:
        self.meta = meta
        self.vehicles: list[str] = list(meta["vehicles"])
        self.vehicle_fingerprints: dict[str, str] = dict(meta["vehicle_fingerprints"])
        self.speeds_kmh = np.asarray(arrays["speeds_kmh"], dtype=float)
        self.freqs_hz = np.asarray(arrays["freqs_hz"], dtype=float)
        self.road_ovtv2 = np.asarray(arrays["road_ovtv2"], dtype=float)
        self.road_msdv2_rate = np.asarray(arrays["road_msdv2_rate"], dtype=float)
        self.viv_ovtv2 = np.asarray(arrays["viv_ovtv2"], dtype=float)
        self.viv_msdv2_rate = np.asarray(arrays["viv_msdv2_rate"], dtype=float)
        self.length_m = float(meta["bridge_length_m"])
        self.km = float(meta["km"])
        self._index = {n: i for i, n in enumerate(self.vehicles)}
        self._speeds = self.speeds_kmh.tolist()
        self._logf = np.log(self.freqs_hz).tolist()
        self._road_o = self.road_ovtv2.tolist()
        self._road_m = self.road_msdv2_rate.tolist()
        self._viv_o = self.viv_ovtv2.tolist()
        self._viv_m = self.viv_msdv2_rate.tolist()
        #: query_many's parts of (vehicles, speeds, road class) (see there)
        self._speed_parts: dict[tuple, tuple] = {}

    # ------------------------------------------------------------------ checks
    def _vehicle_index(self, vehicle: str) -> int:
        i = self._index.get(vehicle)
        if i is None:
            raise ValueError(
                f"vehicle {vehicle!r} is not in the comfort table (has {', '.join(self.vehicles)}); "
                "rebuild it with `vivride comfort-table build` or use method='deterministic'"
            )
        return i

    def _bracket(self, grid: list[float], x: float, what: str, shown: float, unit: str) -> tuple[int, float]:
        if not (grid[0] <= x <= grid[-1]):
            lo, hi = (self.speeds_kmh[[0, -1]] if what == "speed_kmh" else self.freqs_hz[[0, -1]])
            raise ValueError(f"{what} must be in [{lo:g}, {hi:g}] {unit} for the comfort table, got {shown!r}")
        j = bisect.bisect_right(grid, x) - 1
        j = min(max(j, 0), len(grid) - 2)
        w = (x - grid[j]) / (grid[j + 1] - grid[j])
        return j, w

    # ------------------------------------------------------------------ queries
    def query(
        self, vehicle: str, speed_kmh: float, road_class: str | None, viv_freq_hz: float, viv_amp_m: float
    ) -> ExpectedComfort:
        """OVTV, MSDV, MSI of one crossing by interpolation in the table (see module doc)."""
        if not viv_freq_hz > 0:
            raise ValueError(f"viv_freq_hz must be > 0 Hz, got {viv_freq_hz!r}")
        return self.query_tones(vehicle, speed_kmh, road_class, [(viv_freq_hz, viv_amp_m)])

    def query_tones(
        self, vehicle: str, speed_kmh: float, road_class: str | None,
        tones: Sequence[tuple[float, float]],
    ) -> ExpectedComfort:
        """OVTV, MSDV, MSI of one crossing of a deck moving in several tones at once (``tones``:
        (frequency Hz, antinode amplitude m) each, independent phases): the table's VIV parts
        add, ``OVTV^2 = road + sum_j A_j^2 viv_ovtv2(f_j)`` and ``MSDV^2 = (road + sum_j A_j^2
        viv_msdv2_rate(f_j)) L / v`` (the weighted mean squares of a linear system add over
        inputs whose cross terms have zero expectation). ``*_viv``: all tones together."""
        i = self._vehicle_index(vehicle)
        if not speed_kmh > 0:
            raise ValueError(f"speed_kmh must be > 0, got {speed_kmh!r}")
        for f, a in tones:
            if not a >= 0:
                raise ValueError(f"viv_amp_m must be >= 0 m, got {a!r}")
            if not f > 0:
                raise ValueError(f"viv_freq_hz must be > 0 Hz, got {f!r}")
        s, ws = self._bracket(self._speeds, float(speed_kmh), "speed_kmh", speed_kmh, "km/h")
        scale = 0.0 if road_class is None else 4.0 ** check_road_class(road_class)
        ro, rm = self._road_o[i], self._road_m[i]
        road_o = scale * (ro[s] + ws * (ro[s + 1] - ro[s]))
        road_m = scale * (rm[s] + ws * (rm[s + 1] - rm[s]))
        viv_o = viv_m = 0.0
        vo, vm = self._viv_o[i], self._viv_m[i]
        for viv_freq_hz, viv_amp_m in tones:
            if not viv_amp_m > 0:
                continue
            f, wf = self._bracket(self._logf, math.log(viv_freq_hz), "viv_freq_hz", viv_freq_hz, "Hz")
            a2 = viv_amp_m * viv_amp_m
            o0 = vo[s][f] + wf * (vo[s][f + 1] - vo[s][f])
            o1 = vo[s + 1][f] + wf * (vo[s + 1][f + 1] - vo[s + 1][f])
            m0 = vm[s][f] + wf * (vm[s][f + 1] - vm[s][f])
            m1 = vm[s + 1][f] + wf * (vm[s + 1][f + 1] - vm[s + 1][f])
            viv_o += a2 * (o0 + ws * (o1 - o0))
            viv_m += a2 * (m0 + ws * (m1 - m0))
        exposure = self.length_m * 3.6 / speed_kmh
        ovtv = math.sqrt(road_o + viv_o)
        msdv = math.sqrt((road_m + viv_m) * exposure)
        return ExpectedComfort(
            ovtv, msdv, self.km * msdv, math.sqrt(road_o), math.sqrt(viv_o),
            math.sqrt(road_m * exposure), math.sqrt(viv_m * exposure), exposure,
        )

    def query_many(
        self,
        vehicles: Sequence[str],
        speeds_kmh: np.ndarray,
        road_class: str | None,
        viv_freq_hz: float,
        viv_amp_m: float,
    ) -> dict[str, np.ndarray]:
        """Vectorised query for one (f, A): arrays (n_vehicles, n_speeds) of ovtv, msdv,
        msi_percent, exposure_s (the advisory's every-vehicle x every-speed evaluation).

        What depends only on the vehicles, speeds and road class (the speed interpolation, the
        road's part, the exposure) is kept for the next query with the same ones (the table is
        fixed; bounded: ``_SPEED_PARTS_KEPT`` sets)."""
        sp = np.atleast_1d(np.asarray(speeds_kmh, dtype=float))
        key = (tuple(vehicles), sp.tobytes(), road_class)
        part = self._speed_parts.get(key)
        if part is None:
            idx = np.array([self._vehicle_index(v) for v in vehicles])
            lo, hi = self.speeds_kmh[0], self.speeds_kmh[-1]
            if np.any(~(sp >= lo)) or np.any(~(sp <= hi)):
                raise ValueError(f"speeds_kmh must be in [{lo:g}, {hi:g}] km/h for the comfort table, got {sp}")
        if not viv_amp_m >= 0:
            raise ValueError(f"viv_amp_m must be >= 0 m, got {viv_amp_m!r}")
        if part is None:
            scale = 0.0 if road_class is None else 4.0 ** check_road_class(road_class)
            j = np.clip(np.searchsorted(self.speeds_kmh, sp, side="right") - 1, 0,
                        self.speeds_kmh.size - 2)
            ws = (sp - self.speeds_kmh[j]) / (self.speeds_kmh[j + 1] - self.speeds_kmh[j])
            road_o = scale * _interp_speed(self.road_ovtv2, idx, j, ws)
            road_m = scale * _interp_speed(self.road_msdv2_rate, idx, j, ws)
            if len(self._speed_parts) >= _SPEED_PARTS_KEPT:
                self._speed_parts.clear()
            part = self._speed_parts[key] = (idx, j, ws, road_o, road_m, self.length_m * 3.6 / sp)
        idx, j, ws, road_o, road_m, exposure = part
        if viv_amp_m > 0:
            if not (self.freqs_hz[0] <= viv_freq_hz <= self.freqs_hz[-1]):
                raise ValueError(
                    f"viv_freq_hz must be in [{self.freqs_hz[0]:g}, {self.freqs_hz[-1]:g}] Hz for the "
                    f"comfort table, got {viv_freq_hz!r}"
                )
            k, wf = self._bracket(self._logf, math.log(viv_freq_hz), "viv_freq_hz", viv_freq_hz, "Hz")
            vo = self.viv_ovtv2[:, :, k] * (1.0 - wf) + self.viv_ovtv2[:, :, k + 1] * wf
            vm = self.viv_msdv2_rate[:, :, k] * (1.0 - wf) + self.viv_msdv2_rate[:, :, k + 1] * wf
            a2 = viv_amp_m**2
            viv_o = a2 * _interp_speed(vo, idx, j, ws)
            viv_m = a2 * _interp_speed(vm, idx, j, ws)
        else:
            viv_o = viv_m = np.zeros_like(road_o)
        msdv = np.sqrt((road_m + viv_m) * exposure[None, :])
        return {
            "ovtv": np.sqrt(road_o + viv_o),
            "msdv": msdv,
            "msi_percent": self.km * msdv,
            "exposure_s": np.broadcast_to(exposure, msdv.shape).copy(),
        }


    def parts_many(
        self,
        vehicles: Sequence[str],
        speeds_kmh: np.ndarray,
        road_class: str | None,
        freqs_hz: np.ndarray,
    ) -> dict[str, np.ndarray]:
        """The table's parts themselves at the speeds (over the crossing: MSDV^2 = rate x L / v)
        for many VIV frequencies at once: ``road_ovtv2``, ``road_msdv2`` (vehicles, speeds) of
        the road class, ``unit_ovtv2``, ``unit_msdv2`` (frequencies, vehicles, speeds) per m^2
        of antinode amplitude, ``km`` and ``exposure_s`` (speeds). :meth:`query_many` of one
        (f, A) is ``sqrt(road + A^2 unit)``. ValueError outside the table's grid."""
        sp = np.atleast_1d(np.asarray(speeds_kmh, dtype=float))
        f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        lo, hi = self.freqs_hz[0], self.freqs_hz[-1]
        if np.any(~(f >= lo)) or np.any(~(f <= hi)):
            raise ValueError(f"viv_freq_hz must be in [{lo:g}, {hi:g}] Hz for the comfort table, got {f}")
        key = (tuple(vehicles), sp.tobytes(), road_class)
        if key not in self._speed_parts:
            self.query_many(vehicles, sp, road_class, 1.0, 0.0)  # validates, keeps the speed part
        idx, j, ws, road_o, road_m, exposure = self._speed_parts[key]
        key = ("units", tuple(vehicles), sp.tobytes())
        units = self._speed_parts.get(key)
        if units is None:  # every grid frequency at these speeds: (vehicles, speeds, grid)
            def at(table: np.ndarray) -> np.ndarray:
                t = table[idx]
                return t[:, j, :] * (1.0 - ws)[None, :, None] + t[:, j + 1, :] * ws[None, :, None]
            if len(self._speed_parts) >= _SPEED_PARTS_KEPT:
                self._speed_parts.clear()
            units = self._speed_parts[key] = (at(self.viv_ovtv2), at(self.viv_msdv2_rate))
        # each frequency alone as query_many brackets it (math.log: the same value in any batch)
        kw = [self._bracket(self._logf, math.log(x), "viv_freq_hz", x, "Hz") for x in f.tolist()]
        k = np.array([b[0] for b in kw], dtype=int)
        wf = np.array([b[1] for b in kw], dtype=float)
        vo, vm = units

        def interp(u: np.ndarray) -> np.ndarray:  # -> (freqs, vehicles, speeds)
            out = u[:, :, k] * (1.0 - wf) + u[:, :, k + 1] * wf
            return np.moveaxis(out, 2, 0)

        return {"road_ovtv2": road_o, "road_msdv2": road_m * exposure[None, :],
                "unit_ovtv2": interp(vo), "unit_msdv2": interp(vm) * exposure[None, None, :],
                "km": np.full(sp.shape, self.km), "exposure_s": exposure}


def build_table(
    vehicles: dict[str, Vehicle] | None = None,
    bridge: Bridge | None = None,
    *,
    speeds_kmh: np.ndarray = DEFAULT_SPEEDS_KMH,
    freqs_hz: np.ndarray | None = None,
    conv: Conventions = PAPER,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[dict[str, np.ndarray], dict]:
    """Evaluate the table by the deterministic method; returns (arrays, metadata)."""
    vehicles = load_vehicles() if vehicles is None else vehicles
    bridge = load_bridge() if bridge is None else bridge
    speeds = np.asarray(speeds_kmh, dtype=float)
    freqs = default_frequency_grid(bridge) if freqs_hz is None else np.asarray(freqs_hz, dtype=float)
    if freqs.max() >= TABLE_FS_HZ / 2:
        raise ValueError(f"table frequencies must be < {TABLE_FS_HZ / 2:g} Hz")
    names = list(vehicles)
    shape = (len(names), speeds.size)
    road_o = np.zeros(shape)
    road_m = np.zeros(shape)
    viv_o = np.zeros(shape + (freqs.size,))
    viv_m = np.zeros(shape + (freqs.size,))
    modes = [bridge.nearest_mode(f) for f in freqs]
    total = len(names) * speeds.size
    done = 0
    from .iso2631 import axis_factor

    def ovtv2(ms: dict[str, float]) -> float:
        return sum(axis_factor(a, conv.factors) ** 2 * ms[a] for a in conv.ovtv_axes)

    for i, name in enumerate(names):
        v = vehicles[name]
        for j, sp in enumerate(speeds):
            r = road_mean_squares(v, bridge, float(sp), "A", conv)
            road_o[i, j] = ovtv2(r.ms_weighted)
            road_m[i, j] = sum(r.msdv2[a] for a in conv.msi_axes) / r.exposure_s
            ev = VivEvaluator(v, bridge, float(sp), conv, TABLE_FS_HZ)
            for k, (f, mode) in enumerate(zip(freqs, modes)):
                u = ev.unit_mean_squares(mode, float(f))
                viv_o[i, j, k] = ovtv2(u.ms_weighted)
                viv_m[i, j, k] = sum(u.msdv2[a] for a in conv.msi_axes) / u.exposure_s
            done += 1
            if progress is not None:
                progress(done, total)
    arrays = {
        "speeds_kmh": speeds,
        "freqs_hz": freqs,
        "road_ovtv2": road_o,
        "road_msdv2_rate": road_m,
        "viv_ovtv2": viv_o,
        "viv_msdv2_rate": viv_m,
    }
    meta = {
        "format_version": FORMAT_VERSION,
        "vehicles": names,
        "vehicle_fingerprints": {n: vehicle_fingerprint(vehicles[n]) for n in names},
        "bridge_name": bridge.name,
        "bridge_length_m": bridge.length_m,
        "bridge_fingerprint": bridge_fingerprint(bridge),
        "mode_shape_per_frequency": [m.name for m in modes],
        "conventions": {
            "factors": conv.factors,
            "msi_axes": list(conv.msi_axes),
            "ovtv_axes": list(conv.ovtv_axes),
            "kinematics": conv.kinematics,
        },
        "km": conv.km,
        "road_model": "filtered",
        "coherence_domain": "temporal",
    }
    return arrays, meta


def save_table(path: str | Path, arrays: dict[str, np.ndarray], meta: dict) -> Path:
    """Write the table as a compressed .npz with the metadata as JSON."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "wb") as fh:
        np.savez_compressed(fh, meta_json=np.array(json.dumps(meta)), **arrays)
    return p


_LOADED: dict[Path | None, ComfortTable] = {}


def load_table(path: str | Path | None = None) -> ComfortTable:
    """Load (once, cached) the comfort table; ValueError naming the file if it is unusable."""
    if path is None and None in _LOADED:
        return _LOADED[None]
    p = Path(path) if path is not None else DEFAULT_TABLE_PATH
    key = p.resolve() if path is not None else None
    if key in _LOADED:
        return _LOADED[key]
    try:
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(str(z["meta_json"]))
            arrays = {k: z[k] for k in z.files if k != "meta_json"}
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"{p}: cannot read comfort table: {exc}") from None
    if meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{p}: comfort table format {meta.get('format_version')!r}, expected {FORMAT_VERSION}")
    table = ComfortTable(arrays, meta)
    _LOADED[key] = table
    return table


def check_table_matches(table: ComfortTable, vehicle: Vehicle, bridge: Bridge, conv: Conventions) -> None:
    """ValueError if the table was built for another bridge, vehicle parameters or conventions."""
    if table.meta["bridge_fingerprint"] != bridge_fingerprint(bridge):
        raise ValueError(
            f"the comfort table was built for bridge {table.meta['bridge_name']!r} with other modes/length; "
            "rebuild it (`vivride comfort-table build`) or use method='deterministic'"
        )
    fp = table.vehicle_fingerprints.get(vehicle.name)
    if fp is None or fp != vehicle_fingerprint(vehicle):
        raise ValueError(
            f"vehicle {vehicle.name!r} is not in the comfort table or its parameters changed; "
            "rebuild the table or use method='deterministic'"
        )
    c = table.meta["conventions"]
    if (c["factors"], tuple(c["msi_axes"]), tuple(c["ovtv_axes"]), c["kinematics"], table.km) != (
        conv.factors, conv.msi_axes, conv.ovtv_axes, conv.kinematics, conv.km
    ):
        raise ValueError("the comfort table was built with other conventions; use method='deterministic'")


def stderr_progress(done: int, total: int, width: int = 40) -> None:
    """A text progress bar on stderr."""
    filled = int(width * done / total)
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()
