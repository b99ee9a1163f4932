"""The bridge: span length, posted speeds and vertical mode shapes (issue 4).

A mode is either sinusoidal over the span, ``psi(x) = sin(k pi x / L)`` (k half-waves), or a
table ``(x_m, psi)`` as exported from a finite-element model, interpolated linearly and zero
outside the table. Every shape is normalised to ``max |psi| = 1`` at the antinode, so a VIV
amplitude A means the antinode's displacement amplitude. The deck displacement is
``y(x, t) = psi(x) A sin(2 pi f t + theta)``.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vivride_ros.config import (
    CONFIG_DIR,
    ConfigError,
    check_unknown_keys,
    get_list,
    get_number,
    get_str,
    load_yaml,
    require_mapping,
)
from vivride_ros.untrusted import quote

DEFAULT_BRIDGE_PATH = CONFIG_DIR / "bridge.yaml"
#: Limits on a bridge file (each mode's shape is held on a grid of 64 points per half-wave).
MAX_BRIDGE_LENGTH_M = 20_000.0
MAX_MODES = 64
MAX_HALF_WAVES = 200
MAX_SHAPE_POINTS = 10_000
MAX_MODE_FREQUENCY_HZ = 50.0
MAX_SPEED_KMH = 300.0


@dataclass(frozen=True)
class BridgeMode:
    """One vertical mode: name, natural frequency (Hz) and its shape on a grid (x_m, psi)."""

    name: str
    frequency_hz: float
    x_m: np.ndarray
    psi_grid: np.ndarray
    half_waves: int | None = None
    length_m: float = 0.0

    def psi(self, x_m: np.ndarray | float) -> np.ndarray:
        """Mode shape psi(x), max |psi| = 1, zero off the span (exact sine for sinusoidal modes)."""
        x = np.asarray(x_m, dtype=float)
        if self.half_waves is not None:
            inside = (x >= 0.0) & (x <= self.length_m)
            return np.where(inside, np.sin(self.half_waves * np.pi * x / self.length_m), 0.0)
        return np.interp(x, self.x_m, self.psi_grid, left=0.0, right=0.0)

    def dpsi_dx(self, x_m: np.ndarray | float) -> np.ndarray:
        """Slope d psi / dx (1/m): exact for sinusoidal modes, piecewise for tabulated ones."""
        x = np.asarray(x_m, dtype=float)
        if self.half_waves is not None:
            k = self.half_waves * np.pi / self.length_m
            inside = (x >= 0.0) & (x <= self.length_m)
            return np.where(inside, k * np.cos(k * x), 0.0)
        slope = np.diff(self.psi_grid) / np.diff(self.x_m)
        i = np.clip(np.searchsorted(self.x_m, x, side="right") - 1, 0, slope.size - 1)
        inside = (x >= self.x_m[0]) & (x <= self.x_m[-1])
        return np.where(inside, slope[i], 0.0)

    def __call__(self, x_m: np.ndarray | float) -> np.ndarray:
        return self.psi(x_m)


def sinusoidal_mode(name: str, frequency_hz: float, half_waves: int, length_m: float) -> BridgeMode:
    """A mode ``psi(x) = sin(k pi x / L)`` over a simply supported span of ``length_m``."""
    x = np.linspace(0.0, length_m, 64 * half_waves + 1)
    return BridgeMode(
        name=name,
        frequency_hz=float(frequency_hz),
        x_m=x,
        psi_grid=np.sin(half_waves * np.pi * x / length_m),
        half_waves=int(half_waves),
        length_m=float(length_m),
    )


def tabulated_mode(name: str, frequency_hz: float, x_m, psi, length_m: float) -> BridgeMode:
    """A mode from a table; x strictly increasing within [0, length_m]; normalised to max|psi|=1.

    Raises ValueError naming the offending value.
    """
    x = np.asarray(x_m, dtype=float)
    p = np.asarray(psi, dtype=float)
    if x.ndim != 1 or x.shape != p.shape or x.size < 2:
        raise ValueError(f"mode {name}: x_m and psi must be 1-D of equal length >= 2")
    if not np.all(np.isfinite(x)) or not np.all(np.isfinite(p)):
        raise ValueError(f"mode {name}: x_m and psi must be finite")
    bad = np.nonzero(np.diff(x) <= 0)[0]
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"mode {name}: x_m must be strictly increasing, got x_m[{i}]={x[i]:g} then "
            f"x_m[{i + 1}]={x[i + 1]:g}"
        )
    if x[0] < 0 or x[-1] > length_m:
        raise ValueError(f"mode {name}: x_m must lie in [0, {length_m:g}] m, got [{x[0]:g}, {x[-1]:g}]")
    peak = np.max(np.abs(p))
    if peak <= 0:
        raise ValueError(f"mode {name}: psi is identically zero")
    return BridgeMode(name=name, frequency_hz=float(frequency_hz), x_m=x, psi_grid=p / peak,
                      length_m=float(length_m))


@dataclass(frozen=True)
class Bridge:
    """A bridge deck: the crossed span, posted speed range and vertical modes (ascending f)."""

    name: str
    length_m: float
    speed_min_kmh: float
    speed_max_kmh: float
    modes: tuple[BridgeMode, ...]
    #: bearing of the bridge axis, degrees clockwise from north (the wind's incidence on the deck
    #: is measured from its normal, ``+ 90``); None: not given (incidences are NaN)
    deck_axis_azimuth_deg: float | None = None

    @property
    def mode_frequencies_hz(self) -> np.ndarray:
        return np.array([m.frequency_hz for m in self.modes])

    def nearest_mode(self, frequency_hz: float) -> BridgeMode:
        """The mode whose frequency is nearest (in log frequency) to ``frequency_hz``."""
        if not frequency_hz > 0:
            raise ValueError(f"frequency_hz must be > 0, got {frequency_hz!r}")
        lf = math.log(frequency_hz)
        return min(self.modes, key=lambda m: abs(math.log(m.frequency_hz) - lf))

    def crossing_time_s(self, speed_kmh: float) -> float:
        """Exposure of one crossing: length / speed (s)."""
        return self.length_m / (speed_kmh / 3.6)


def _mode_from_mapping(data: object, ctx: str, length_m: float) -> BridgeMode:
    d = require_mapping(data, ctx)
    check_unknown_keys(d, ["name", "frequency_hz", "half_waves", "shape"], ctx)
    name = get_str(d, "name", ctx)
    f = get_number(d, "frequency_hz", ctx, gt=0.0, le=MAX_MODE_FREQUENCY_HZ)
    if ("half_waves" in d) == ("shape" in d):
        raise ConfigError(f"{ctx}: give exactly one of half_waves or shape")
    if "half_waves" in d:
        k = get_number(d, "half_waves", ctx, ge=1.0, le=MAX_HALF_WAVES)
        if k != int(k):
            raise ConfigError(f"{ctx}.half_waves: must be a whole number >= 1, got {k:g}")
        return sinusoidal_mode(name, f, int(k), length_m)
    shape = require_mapping(d["shape"], f"{ctx}.shape")
    check_unknown_keys(shape, ["x_m", "psi"], f"{ctx}.shape")
    xs = get_list(shape, "x_m", f"{ctx}.shape")
    ps = get_list(shape, "psi", f"{ctx}.shape")
    for key, values in (("x_m", xs), ("psi", ps)):
        if len(values) > MAX_SHAPE_POINTS:
            raise ConfigError(f"{ctx}.shape.{key}: {len(values)} points, at most "
                              f"{MAX_SHAPE_POINTS} are allowed")
        bad = next((v for v in values if isinstance(v, bool) or not isinstance(v, (int, float))),
                   None)
        if bad is not None:
            raise ConfigError(f"{ctx}.shape.{key}: every entry must be a number, got "
                              f"{quote(bad)}")
    try:
        return tabulated_mode(name, f, xs, ps, length_m)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{ctx}.shape: {exc}") from None


_CACHE: dict[Path | None, Bridge] = {}


def load_bridge(path: str | Path | None = None) -> Bridge:
    """Load and validate ``config/bridge.yaml`` (or ``path``); errors name the file and key."""
    p = Path(path) if path is not None else DEFAULT_BRIDGE_PATH
    key = p.resolve() if path is not None else None  # default: skip the filesystem lookup
    if key in _CACHE:
        return _CACHE[key]
    data = load_yaml(p)
    try:
        check_unknown_keys(
            data, ["name", "length_m", "speed_min_kmh", "speed_max_kmh", "modes",
                   "deck_axis_azimuth_deg"], ""
        )
        length = get_number(data, "length_m", "", gt=0.0, le=MAX_BRIDGE_LENGTH_M)
        vmin = get_number(data, "speed_min_kmh", "", default=40.0, gt=0.0, le=MAX_SPEED_KMH)
        vmax = get_number(data, "speed_max_kmh", "", default=80.0, gt=vmin, le=MAX_SPEED_KMH)
        raw = get_list(data, "modes", "")
        if not raw:
            raise ConfigError("modes: must list at least one mode")
        if len(raw) > MAX_MODES:
            raise ConfigError(f"modes: lists {len(raw)} modes, at most {MAX_MODES} are allowed")
        modes = [_mode_from_mapping(m, f"modes[{i}]", length) for i, m in enumerate(raw)]
        modes.sort(key=lambda m: m.frequency_hz)
        axis = None
        if data.get("deck_axis_azimuth_deg") is not None:
            axis = get_number(data, "deck_axis_azimuth_deg", "", ge=0.0, lt=360.0)
        bridge = Bridge(
            name=get_str(data, "name", "", default=p.stem),
            length_m=length,
            speed_min_kmh=vmin,
            speed_max_kmh=vmax,
            modes=tuple(modes),
            deck_axis_azimuth_deg=axis,
        )
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    _CACHE[key] = bridge
    return bridge


ModeShape = Callable[[np.ndarray], np.ndarray]
