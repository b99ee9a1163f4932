"""Named scenarios for ``vivride synth``, each a :class:`~vivride_ros.scenarios.synth.SynthResult`.

All run on the default ~1700 m suspension bridge, 1650 m span
(:func:`~vivride_ros.scenarios.synth.default_bridge_modes`, or pass ``modes=`` e.g.
``load_bridge().modes``, and ``extra={"span_m": ...}`` for another span) with the four sensors of
:func:`default_sensors` (``extra={"sensor_ids": [...], "x_m": [...]}`` for others),
buffeting (antinode rms 0.01 m/s^2 over all modes, 1 % damping), traffic (0.01 m/s^2 rms in
1-5 Hz plus about one heavy vehicle a minute at 80 km/h) and 0.5 mm/s^2 sensor noise.

Sizes (float64, before compression): 4 sensors x 50 Hz x 8 B = 1.6 kB/s, so the four
AccelerationBlock scenarios (10 + 18 + 15 + 13 min) hold 5.4 MB of samples; the Imu scenario is
7 min x 20 Hz x 4 sensors = 33 600 messages.

Every scenario takes ``seed``, ``fs_hz``, ``modes``, ``level_rule`` (estimation window, hold time,
comfort callable for SPEED_LIMIT/NORMAL: see :class:`~vivride_ros.scenarios.synth.LevelRule`) and
``extra`` (further keyword arguments for :func:`~vivride_ros.scenarios.synth.synthesize`, e.g.
``{"noise_rms_ms2": 1e-3, "jitter_rms_s": 0.002}``).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from vivride_ros.scenarios.synth import (
    ACCEL_STAMPED,
    ClockOffset,
    ACCELERATION_BLOCK,
    DEFAULT_SPAN_M,
    IMU,
    BuffetingSpec,
    DeadSensor,
    Dropout,
    Fault,
    Gain,
    LevelRule,
    ModeLike,
    SATURATION_ABOUT,
    Saturation,
    Sideways,
    Spikes,
    Stuck,
    SynthResult,
    TrafficSpec,
    VivComponent,
    default_bridge_modes,
    mode_for_frequency,
    synthesize,
)
from vivride_ros.config import (
    ConfigError,
    check_unknown_keys,
    get_list,
    get_number,
    get_str,
    load_yaml,
    require_mapping,
)
from vivride_ros.scenarios.wind import TWIST_STAMPED, VECTOR3_STAMPED, AnemometerSpec, WindSpec
from vivride_ros.untrusted import quote

#: Sensor chainages as fractions of the span. Not the quarter points: with the default shapes
#: 0.328 Hz has 8 half-waves, so 0.25, 0.5 and 0.75 L are all its nodes. With these, every
#: default mode is seen by at least one sensor with |psi| >= 0.59, and the three VIV modes
#: (0.276, 0.328, 0.381 Hz: 7, 8, 9 half-waves) by at least three sensors with |psi| >= 0.3
#: (0.328 Hz: 0.95 at 0.2, 0.7 and 0.825 L; a node at mid-span).
DEFAULT_SENSOR_FRACTIONS = (0.2, 0.5, 0.7, 0.825)
DEFAULT_SENSOR_IDS = ("deck_1", "deck_2", "deck_3", "deck_4")


def default_sensors(span_m: float = DEFAULT_SPAN_M) -> tuple[list[str], np.ndarray]:
    """Sensor ids and chainages (m): 0.2, 0.5, 0.7, 0.825 of ``span_m``.

    At the default 1650 m: 330, 825, 1155 and 1361.25 m.
    """
    return list(DEFAULT_SENSOR_IDS), np.array(DEFAULT_SENSOR_FRACTIONS) * float(span_m)


def lockin_envelope(
    peak_amplitude_m: float,
    quiet_s: float,
    grow_s: float,
    hold_s: float,
    decay_s: float,
    t0_s: float = 0.0,
) -> list[tuple[float, float]]:
    """Breakpoints of a quiet / grow / hold / decay / quiet envelope starting at ``t0_s``."""
    t1 = t0_s + quiet_s
    t2 = t1 + grow_s
    t3 = t2 + hold_s
    t4 = t3 + decay_s
    return [(t1, 0.0), (t2, peak_amplitude_m), (t3, peak_amplitude_m), (t4, 0.0)]


def _build(
    name: str,
    duration_s: float,
    viv: Sequence[VivComponent],
    *,
    fs_hz: float,
    seed: int,
    modes: Sequence[ModeLike],
    level_rule: LevelRule | None,
    extra: Mapping[str, Any] | None,
    **kwargs: Any,
) -> SynthResult:
    ids, x = default_sensors(float((extra or {}).get("span_m", DEFAULT_SPAN_M)))
    args: dict[str, Any] = dict(
        name=name, duration_s=duration_s, sensor_ids=ids, x_m=x, fs_hz=fs_hz, modes=modes,
        viv=viv, seed=seed, level_rule=level_rule,
    )
    args.update(kwargs)
    args.update(dict(extra or {}))
    return synthesize(**args)


def _modes(modes: Sequence[ModeLike] | None) -> Sequence[ModeLike]:
    return default_bridge_modes() if modes is None else modes


def buffeting_traffic(
    *,
    duration_s: float = 600.0,
    fs_hz: float = 50.0,
    seed: int = 1,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
) -> SynthResult:
    """Buffeting + traffic + noise only, no VIV: expected NORMAL throughout (10 min)."""
    return _build("buffeting_traffic", duration_s, [], fs_hz=fs_hz, seed=seed,
                  modes=_modes(modes), level_rule=level_rule, extra=extra)


def single_mode_lockin(
    *,
    frequency_hz: float = 0.328,
    peak_amplitude_m: float = 0.3,
    quiet_s: float = 180.0,
    grow_s: float = 240.0,
    hold_s: float = 240.0,
    decay_s: float = 240.0,
    end_quiet_s: float = 180.0,
    fs_hz: float = 50.0,
    seed: int = 2,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
    name: str = "single_mode_lockin",
    message_type: str = ACCELERATION_BLOCK,
    include_gravity: bool = False,
) -> SynthResult:
    """Lock-in at 0.328 Hz: quiet 3 min, grow 0 -> 0.3 m in 4 min, hold 4 min, decay 4 min,
    quiet 3 min (18 min). 0.3 m exceeds the closure amplitude 0.04/0.328 = 0.122 m."""
    m = _modes(modes)
    comp = VivComponent(
        mode_for_frequency(m, frequency_hz),
        lockin_envelope(peak_amplitude_m, quiet_s, grow_s, hold_s, decay_s),
        [(0.0, frequency_hz)],
    )
    duration = quiet_s + grow_s + hold_s + decay_s + end_quiet_s
    return _build(name, duration, [comp], fs_hz=fs_hz, seed=seed, modes=m, level_rule=level_rule,
                  extra=extra, message_type=message_type, include_gravity=include_gravity)


def mode_switch(
    *,
    first_frequency_hz: float = 0.276,
    second_frequency_hz: float = 0.381,
    first_amplitude_m: float = 0.12,
    second_amplitude_m: float = 0.15,
    quiet_s: float = 90.0,
    grow_s: float = 120.0,
    first_hold_s: float = 210.0,
    switch_s: float = 30.0,
    second_hold_s: float = 210.0,
    decay_s: float = 120.0,
    end_quiet_s: float = 120.0,
    fs_hz: float = 50.0,
    seed: int = 3,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
) -> SynthResult:
    """0.276 Hz locked (0.12 m, below its closure amplitude 0.145 m), then within ``switch_s``
    the first mode dies out while 0.381 Hz grows to 0.15 m (above its closure 0.105 m), holds and
    decays (15 min). The switch is a cross-fade of two components on two modes."""
    m = _modes(modes)
    t_sw = quiet_s + grow_s + first_hold_s
    t_end2 = t_sw + switch_s + second_hold_s
    first = VivComponent(
        mode_for_frequency(m, first_frequency_hz),
        [(quiet_s, 0.0), (quiet_s + grow_s, first_amplitude_m), (t_sw, first_amplitude_m),
         (t_sw + switch_s, 0.0)],
        [(0.0, first_frequency_hz)],
    )
    second = VivComponent(
        mode_for_frequency(m, second_frequency_hz),
        [(t_sw, 0.0), (t_sw + switch_s, second_amplitude_m), (t_end2, second_amplitude_m),
         (t_end2 + decay_s, 0.0)],
        [(0.0, second_frequency_hz)],
    )
    duration = t_end2 + decay_s + end_quiet_s
    return _build("mode_switch", duration, [first, second], fs_hz=fs_hz, seed=seed, modes=m,
                  level_rule=level_rule, extra=extra)


def sensor_faults(
    *,
    frequency_hz: float = 0.328,
    peak_amplitude_m: float = 0.3,
    dropout_sensor: str = "deck_3",
    dropout_s: tuple[float, float] = (300.0, 480.0),
    spiking_sensor: str = "deck_1",
    spike_count: int = 8,
    spike_magnitude_ms2: float = 20.0,
    fs_hz: float = 50.0,
    seed: int = 4,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
) -> SynthResult:
    """VIV as in :func:`single_mode_lockin`, shorter (quiet 1, grow 3, hold 4, decay 3, quiet
    2 min: 13 min), with ``dropout_sensor`` delivering nothing (NaN) during ``dropout_s`` (in the
    growth and hold) and ``spike_count`` spikes of +-20 m/s^2 on ``spiking_sensor``."""
    m = _modes(modes)
    comp = VivComponent(
        mode_for_frequency(m, frequency_hz),
        lockin_envelope(peak_amplitude_m, 60.0, 180.0, 240.0, 180.0),
        [(0.0, frequency_hz)],
    )
    faults = [
        Dropout(dropout_sensor, float(dropout_s[0]), float(dropout_s[1])),
        Spikes(spiking_sensor, spike_count, spike_magnitude_ms2),
    ]
    return _build("sensor_faults", 780.0, [comp], fs_hz=fs_hz, seed=seed, modes=m,
                  level_rule=level_rule, extra=extra, faults=faults)


def imu_single_mode(
    *,
    fs_hz: float = 20.0,
    seed: int = 5,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
) -> SynthResult:
    """The VIV of :func:`single_mode_lockin` (0.328 Hz, 0 -> 0.3 m) compressed to 7 min (quiet 1,
    grow 1.5, hold 2, decay 1.5, quiet 1 min) at 20 Hz, with gravity (+9.80665 m/s^2) included,
    flagged ``message_type = sensor_msgs/msg/Imu`` (one message per sample)."""
    return single_mode_lockin(
        quiet_s=60.0, grow_s=90.0, hold_s=120.0, decay_s=90.0, end_quiet_s=60.0, fs_hz=fs_hz,
        seed=seed, modes=modes, level_rule=level_rule, extra=extra, name="imu_single_mode",
        message_type=IMU, include_gravity=True,
    )


def growing_lockin(
    *,
    frequency_hz: float = 0.328,
    peak_amplitude_m: float = 0.25,
    quiet_s: float = 120.0,
    grow_s: float = 120.0,
    hold_s: float = 60.0,
    fs_hz: float = 50.0,
    seed: int = 6,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
    message_type: str = ACCELERATION_BLOCK,
) -> SynthResult:
    """A lock-in whose antinode amplitude rises *linearly* 0 -> ``peak_amplitude_m`` over
    ``grow_s`` after ``quiet_s`` of quiet, then holds for ``hold_s`` (the decision-speed ramps of
    issue 9: ``grow_s`` 600 slow, 120 medium, 30 fast). With the defaults (0.328 Hz, 0 -> 0.25 m
    in 120 s) the closure amplitude 0.122 m is crossed 58.6 s into the ramp."""
    m = _modes(modes)
    comp = VivComponent(
        mode_for_frequency(m, frequency_hz),
        [(quiet_s, 0.0), (quiet_s + grow_s, peak_amplitude_m),
         (quiet_s + grow_s + hold_s, peak_amplitude_m)],
        [(0.0, frequency_hz)], envelope="linear",
    )
    return _build("growing_lockin", quiet_s + grow_s + hold_s, [comp], fs_hz=fs_hz, seed=seed,
                  modes=m, level_rule=level_rule, extra=extra, message_type=message_type,
                  include_gravity=message_type == IMU)


def cold_start_event(
    *,
    frequency_hz: float = 0.381,
    amplitude_m: float = 0.2,
    duration_s: float = 120.0,
    fs_hz: float = 50.0,
    seed: int = 7,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
) -> SynthResult:
    """A recording that starts inside an event: ``amplitude_m`` at ``frequency_hz`` from the first
    sample (0.2 m at 0.381 Hz, above its closure amplitude 0.105 m) for ``duration_s``: a node
    started now must close the bridge from partial data and never say NORMAL."""
    m = _modes(modes)
    comp = VivComponent(mode_for_frequency(m, frequency_hz),
                        [(0.0, amplitude_m), (duration_s, amplitude_m)], [(0.0, frequency_hz)])
    return _build("cold_start_event", duration_s, [comp], fs_hz=fs_hz, seed=seed, modes=m,
                  level_rule=level_rule, extra=extra)


#: The anemometers of the wind scenarios (config/sensors_wind.yaml): one mid-span on a mast
#: turned 30 deg from north (Vector3Stamped), one at 0.7 L aligned with the bridge axis, 8 deg
#: (TwistStamped), so both frames and both message types are exercised.
DEFAULT_ANEMOMETERS = (
    AnemometerSpec("anemo_mid", 825.0, azimuth_deg=30.0, height_m=12.0,
                   message_type=VECTOR3_STAMPED),
    AnemometerSpec("anemo_east", 1155.0, azimuth_deg=8.0, height_m=8.0,
                   message_type=TWIST_STAMPED),
)
#: The bridge axis of config/bridge.yaml, deg: its normals are 98 and 278 deg.
DECK_AXIS_AZIMUTH_DEG = 8.0


def wind_lockin(
    *,
    frequency_hz: float = 0.328,
    deck_depth_m: float = 3.6,
    strouhal: float = 0.15,
    band_rel: float = 0.08,
    direction_deg: float = 278.0,
    speed_start_mps: float = 5.5,
    speed_end_mps: float = 10.5,
    quiet_s: float = 120.0,
    ramp_s: float = 1500.0,
    end_s: float = 180.0,
    peak_amplitude_m: float = 0.08,
    grow_s: float = 120.0,
    decay_s: float = 120.0,
    turbulence_intensity: float = 0.05,
    wind_fs_hz: float = 20.0,
    fs_hz: float = 50.0,
    seed: int = 8,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
) -> SynthResult:
    """A mean wind that sweeps through a mode's lock-in band (issue 25): from
    ``speed_start_mps`` it ramps over ``ramp_s`` to ``speed_end_mps`` from ``direction_deg``
    (square across the default deck, axis 8 deg), in low turbulence. The mode at
    ``frequency_hz`` locks in around ``U_c = f D / St`` (0.328 Hz x 3.6 m / 0.15 = 7.87 m/s),
    within ``U_c (1 +- band_rel)``: the VIV grows to ``peak_amplitude_m`` over ``grow_s`` after
    the wind enters the band, and decays over ``decay_s`` after it leaves it (30 min)."""
    from .wind import band_crossings, lockin_amplitude_breakpoints, lockin_speed_mps

    m = _modes(modes)
    duration = quiet_s + ramp_s + end_s
    u_c = lockin_speed_mps(frequency_hz, deck_depth_m, strouhal)
    band = (u_c * (1.0 - band_rel), u_c * (1.0 + band_rel))
    spec = WindSpec(DEFAULT_ANEMOMETERS,
                    ((quiet_s, speed_start_mps), (quiet_s + ramp_s, speed_end_mps)),
                    ((0.0, direction_deg),), turbulence_intensity, fs_hz=wind_fs_hz)
    crossings = band_crossings(spec, band, duration)
    spec = replace(spec, lockin={"frequency_hz": frequency_hz, "deck_depth_m": deck_depth_m,
                                 "strouhal": strouhal, "lockin_speed_mps": u_c,
                                 "band_mps": list(band), "direction_deg": direction_deg,
                                 "in_band_s": [list(c) for c in crossings]})
    comp = VivComponent(mode_for_frequency(m, frequency_hz),
                        lockin_amplitude_breakpoints(crossings, peak_amplitude_m, grow_s, decay_s),
                        [(0.0, frequency_hz)])
    return _build("wind_lockin", duration, [comp], fs_hz=fs_hz, seed=seed, modes=m,
                  level_rule=level_rule, extra=extra, wind=spec)


def wind_storm(
    *,
    duration_s: float = 1200.0,
    speed_mps: float = 20.0,
    direction_deg: float = 250.0,
    turbulence_intensity: float = 0.2,
    buffeting_disp_rms_m: float = 0.012,
    damping_ratio: float = 0.005,
    wind_fs_hz: float = 20.0,
    fs_hz: float = 50.0,
    seed: int = 9,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
) -> SynthResult:
    """A storm (issue 25): a high, turbulent wind (20 m/s from 250 deg, I_u 0.2, above every
    lock-in band) and strong buffeting, ``buffeting_disp_rms_m`` of displacement rms at every
    mode's antinode (lightly damped, ``damping_ratio``), with traffic and noise: no VIV (20 min)."""
    m = _modes(modes)
    used = [float(x.frequency_hz) for x in m if float(x.frequency_hz) < fs_hz / 2]
    w2 = (2.0 * np.pi * np.asarray(used)) ** 2
    buff = BuffetingSpec(rms_ms2=float(buffeting_disp_rms_m * np.sqrt(np.sum(w2 ** 2))),
                         damping_ratio=damping_ratio, mode_weights=tuple(w2.tolist()))
    spec = WindSpec(DEFAULT_ANEMOMETERS, ((0.0, speed_mps),), ((0.0, direction_deg),),
                    turbulence_intensity, fs_hz=wind_fs_hz,
                    lockin={"buffeting_disp_rms_m": buffeting_disp_rms_m})
    return _build("wind_storm", duration_s, [], fs_hz=fs_hz, seed=seed, modes=m,
                  level_rule=level_rule, extra=extra, buffeting=buff, wind=spec)


def steady_modes(
    *,
    frequencies_hz: Sequence[float] = (0.276, 0.381),
    amplitudes_m: Sequence[float] = (0.092, 0.078),
    quiet_s: float = 0.0,
    ramp_s: float = 0.0,
    duration_s: float = 180.0,
    fs_hz: float = 50.0,
    seed: int = 8,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
) -> SynthResult:
    """Several lock-ins at once (issue 21: comfort of every mode together), each at a constant
    antinode amplitude, after ``quiet_s`` of quiet and a linear ramp of ``ramp_s`` (0 and 0: from
    the first sample). The defaults are each at 0.8 of its own comfort amplitude (0.1148 m at
    0.276 Hz, 0.0975 m at 0.381 Hz, the shipped table) and below its closure amplitude."""
    if len(frequencies_hz) != len(amplitudes_m) or not frequencies_hz:
        raise ValueError("steady_modes: one amplitude per frequency, at least one")
    m = _modes(modes)
    comps = []
    for f, a in zip(frequencies_hz, amplitudes_m):
        bps = ([(quiet_s, 0.0), (quiet_s + ramp_s, float(a))] if ramp_s > 0 else
               [(0.0, float(a))])
        comps.append(VivComponent(mode_for_frequency(m, f), bps + [(duration_s, float(a))],
                                  [(0.0, float(f))], envelope="linear"))
    return _build("steady_modes", duration_s, comps, fs_hz=fs_hz, seed=seed, modes=m,
                  level_rule=level_rule, extra=extra)


def beating_lockin(
    *,
    frequency_hz: float = 0.328,
    low_m: float = 0.05,
    high_m: float = 0.2,
    period_s: float = 90.0,
    quiet_s: float = 60.0,
    onset_s: float = 30.0,
    duration_s: float = 480.0,
    fs_hz: float = 50.0,
    seed: int = 9,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
    extra: Mapping[str, Any] | None = None,
) -> SynthResult:
    """An amplitude-modulated lock-in (issue 21): after ``quiet_s`` of quiet and an onset of
    ``onset_s`` to ``low_m``, the antinode amplitude beats between ``low_m`` and ``high_m`` with
    period ``period_s`` (a smoothstep between the extremes, near a cosine). The defaults pass the
    closure amplitude at every peak (0.2 m against 0.122 m at 0.328 Hz), and the mean square,
    ``sqrt(0.125^2 + 0.075^2 / 2)`` = 0.136 m, is above the comfort amplitude (0.103 m)."""
    m = _modes(modes)
    t, bps, high = quiet_s + onset_s, [(quiet_s, 0.0), (quiet_s + onset_s, float(low_m))], True
    while t < duration_s:
        t += period_s / 2.0
        bps.append((t, float(high_m if high else low_m)))
        high = not high
    comp = VivComponent(mode_for_frequency(m, frequency_hz), bps, [(0.0, float(frequency_hz))])
    return _build("beating_lockin", duration_s, [comp], fs_hz=fs_hz, seed=seed, modes=m,
                  level_rule=level_rule, extra=extra)


#: The scenarios shipped as recordings in bags/ (``vivride synth --all``).
_SCENARIOS: dict[str, Callable[..., SynthResult]] = {
    "buffeting_traffic": buffeting_traffic,
    "single_mode_lockin": single_mode_lockin,
    "mode_switch": mode_switch,
    "sensor_faults": sensor_faults,
    "imu_single_mode": imu_single_mode,
}
#: Further named scenarios (written on demand: tests and benchmarks of decision speed).
_EXTRA: dict[str, Callable[..., SynthResult]] = {
    "growing_lockin": growing_lockin,
    "cold_start_event": cold_start_event,
    "wind_lockin": wind_lockin,
    "wind_storm": wind_storm,
    "steady_modes": steady_modes,
    "beating_lockin": beating_lockin,
}


def scenario_names(extra: bool = False) -> list[str]:
    """Names accepted by :func:`make_scenario`: the shipped ones (in the order of issue 6), and
    with ``extra`` the decision-speed scenarios of issue 9 and the comfort-over-a-crossing ones
    of issue 21."""
    return list(_SCENARIOS) + (list(_EXTRA) if extra else [])


def scenario_parameters(name: str) -> dict[str, Any]:
    """The keyword parameters of scenario ``name`` and their defaults."""
    fn = _lookup(name)
    return {
        p.name: p.default
        for p in inspect.signature(fn).parameters.values()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    }


def _lookup(name: str) -> Callable[..., SynthResult]:
    table = {**_SCENARIOS, **_EXTRA}
    if name not in table:
        raise ValueError(f"unknown scenario {name!r}; allowed: {', '.join(table)}")
    return table[name]


def make_scenario(name: str, **overrides: Any) -> SynthResult:
    """Build scenario ``name`` with keyword ``overrides`` of its documented parameters."""
    fn = _lookup(name)
    allowed = scenario_parameters(name)
    unknown = sorted(set(overrides) - set(allowed))
    if unknown:
        raise ValueError(
            f"scenario {name!r}: unknown parameter(s) {', '.join(unknown)}; "
            f"allowed: {', '.join(allowed)}"
        )
    return fn(**overrides)


# --------------------------------------------------------------------------------------------
# data-driven scenarios (YAML), for ``vivride synth --config FILE``

_TOP_KEYS = (
    "scenario", "parameters", "name", "duration_s", "fs_hz", "seed", "span_m", "sensors", "viv",
    "buffeting", "traffic", "noise_rms_ms2", "offsets_ms2", "include_gravity", "message_type",
    "faults", "jitter_rms_s", "truth_step_s",
)
_MESSAGE_ALIASES = {"AccelerationBlock": ACCELERATION_BLOCK, "Imu": IMU,
                    "AccelStamped": ACCEL_STAMPED, ACCELERATION_BLOCK: ACCELERATION_BLOCK,
                    IMU: IMU, ACCEL_STAMPED: ACCEL_STAMPED}


def _pairs(data: Mapping[str, Any], key: str, ctx: str) -> list[tuple[float, float]]:
    out = []
    for i, item in enumerate(get_list(data, key, ctx)):
        if not (isinstance(item, list) and len(item) == 2):
            raise ConfigError(f"{ctx}.{key}[{i}]: must be a [t_s, value] pair, got {quote(item)}")
        pair = {"t_s": item[0], "value": item[1]}
        out.append((get_number(pair, "t_s", f"{ctx}.{key}[{i}]"),
                    get_number(pair, "value", f"{ctx}.{key}[{i}]")))
    return out


def _viv_from_mapping(item: Any, ctx: str, modes: Sequence[ModeLike]) -> VivComponent:
    d = require_mapping(item, ctx)
    check_unknown_keys(d, ["frequency_hz", "amplitude_breakpoints", "frequency_breakpoints",
                           "phase_rad", "envelope"], ctx)
    f = get_number(d, "frequency_hz", ctx, gt=0.0)
    try:
        mode = mode_for_frequency(modes, f)
    except ValueError as exc:
        raise ConfigError(f"{ctx}.frequency_hz: {exc}") from None
    fb = _pairs(d, "frequency_breakpoints", ctx) if "frequency_breakpoints" in d else [(0.0, f)]
    return VivComponent(
        mode, _pairs(d, "amplitude_breakpoints", ctx), fb,
        phase_rad=get_number(d, "phase_rad", ctx, default=0.0),
        envelope=get_str(d, "envelope", ctx, default="smoothstep",
                         choices=["smoothstep", "linear"]),
    )


def _fault_from_mapping(item: Any, ctx: str) -> Fault:
    d = require_mapping(item, ctx)
    kind = get_str(d, "type", ctx, choices=["dropout", "spikes", "saturation", "dead", "gain",
                                            "stuck", "sideways", "clock_offset"])
    sid = get_str(d, "sensor_id", ctx)
    if kind == "clock_offset":
        check_unknown_keys(d, ["type", "sensor_id", "offset_s", "t_start_s"], ctx)
        return ClockOffset(sid, get_number(d, "offset_s", ctx, ge=-1e9, le=1e9),
                           get_number(d, "t_start_s", ctx, default=0.0, ge=0.0))
    if kind == "dropout":
        check_unknown_keys(d, ["type", "sensor_id", "t_start_s", "t_end_s"], ctx)
        return Dropout(sid, get_number(d, "t_start_s", ctx, ge=0.0),
                       get_number(d, "t_end_s", ctx, gt=0.0))
    if kind == "spikes":
        check_unknown_keys(
            d, ["type", "sensor_id", "count", "magnitude_ms2", "t_start_s", "t_end_s"], ctx
        )
        count = get_number(d, "count", ctx, default=5, ge=0.0)
        if count != int(count):
            raise ConfigError(f"{ctx}.count: must be a whole number, got {count:g}")
        t_end = get_number(d, "t_end_s", ctx, gt=0.0) if "t_end_s" in d else None
        return Spikes(sid, int(count), get_number(d, "magnitude_ms2", ctx, default=20.0, gt=0.0),
                      get_number(d, "t_start_s", ctx, default=0.0, ge=0.0), t_end)
    if kind == "gain":
        check_unknown_keys(d, ["type", "sensor_id", "factor"], ctx)
        factor = get_number(d, "factor", ctx, ge=-100.0, le=100.0)
        if factor == 0.0:
            raise ConfigError(f"{ctx}.factor: must be non-zero, got 0")
        return Gain(sid, factor)
    if kind == "saturation":
        check_unknown_keys(d, ["type", "sensor_id", "limit_ms2", "about"], ctx)
        return Saturation(sid, get_number(d, "limit_ms2", ctx, gt=0.0),
                          get_str(d, "about", ctx, default="zero", choices=list(SATURATION_ABOUT)))
    if kind == "stuck":
        check_unknown_keys(d, ["type", "sensor_id", "t_start_s", "t_end_s", "value_ms2"], ctx)
        return Stuck(sid, get_number(d, "t_start_s", ctx, ge=0.0),
                     get_number(d, "t_end_s", ctx, gt=0.0) if "t_end_s" in d else None,
                     get_number(d, "value_ms2", ctx) if "value_ms2" in d else None)
    if kind == "sideways":
        check_unknown_keys(d, ["type", "sensor_id", "axis", "sign"], ctx)
        sign = get_number(d, "sign", ctx, default=1.0)
        if sign not in (1.0, -1.0):
            raise ConfigError(f"{ctx}.sign: must be 1 or -1, got {sign:g}")
        return Sideways(sid, get_str(d, "axis", ctx, default="x", choices=["x", "y"]), sign)
    check_unknown_keys(d, ["type", "sensor_id"], ctx)
    return DeadSensor(sid)


def _spec_from_mapping(item: Any, ctx: str, cls: type, keys: Sequence[str]) -> Any:
    if item is None:
        return None
    d = require_mapping(item, ctx)
    check_unknown_keys(d, keys, ctx)
    kwargs: dict[str, Any] = {}
    for k in keys:
        if k not in d:
            continue
        v = d[k]
        if isinstance(v, list):
            kwargs[k] = tuple(get_number({k: x}, k, f"{ctx}.{k}") for x in v)
        else:
            kwargs[k] = get_number(d, k, ctx)
    return cls(**kwargs)


def scenario_from_mapping(
    data: Mapping[str, Any],
    ctx: str = "scenario",
    *,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
) -> SynthResult:
    """Build a scenario from a YAML-like mapping; bad keys or values raise ConfigError naming them.

    Either a named scenario with overrides of its number/string parameters::

        scenario: single_mode_lockin
        parameters: {peak_amplitude_m: 0.2, hold_s: 120, seed: 7}

    or a scenario of its own (every key but ``name`` and ``duration_s`` optional)::

        name: my_event
        duration_s: 900
        fs_hz: 50
        seed: 1
        span_m: 1650
        sensors: [{id: deck_1, x_m: 330, axes: [z]}, ...]      # default: default_sensors()
        viv: [{frequency_hz: 0.328, amplitude_breakpoints: [[120, 0], [300, 0.2]],
               frequency_breakpoints: [[0, 0.328]], envelope: smoothstep, phase_rad: 0}]
        buffeting: {rms_ms2: 0.01, damping_ratio: 0.01}       # null: off
        traffic: {broadband_rms_ms2: 0.01, trucks_per_min: 1}   # null: off
        noise_rms_ms2: 0.0005
        offsets_ms2: 0.0
        include_gravity: false
        message_type: AccelerationBlock                        # or Imu, AccelStamped
        faults: [{type: dropout, sensor_id: deck_3, t_start_s: 100, t_end_s: 200},
                 {type: spikes, sensor_id: deck_1, count: 5, magnitude_ms2: 20},
                 {type: saturation, sensor_id: deck_2, limit_ms2: 2},   # about: gravity
                                                                 # clips g +- 2 (Imu)
                 {type: dead, sensor_id: deck_4},
                 {type: gain, sensor_id: deck_2, factor: -1},     # mounted upside down
                 {type: stuck, sensor_id: deck_3, t_start_s: 100},   # keeps publishing one value
                 {type: sideways, sensor_id: deck_1, axis: x},   # Imu/AccelStamped: up is x
                 {type: clock_offset, sensor_id: deck_1, offset_s: 6, t_start_s: 0}]
        jitter_rms_s: 0.0

    A VIV frequency picks the mode shape of the nearest mode (within 0.02 Hz) of ``modes``.
    Value ranges are those of :func:`~vivride_ros.scenarios.synth.synthesize`; a ValueError from it is
    re-raised as ConfigError prefixed with ``ctx``.
    """
    d = require_mapping(data, ctx)
    check_unknown_keys(d, _TOP_KEYS, ctx)
    try:
        if "scenario" in d:
            check_unknown_keys(d, ["scenario", "parameters"], ctx)
            name = get_str(d, "scenario", ctx, choices=scenario_names(extra=True))
            params = dict(require_mapping(d.get("parameters", {}) or {}, f"{ctx}.parameters"))
            for k, v in params.items():
                if isinstance(v, (dict, list)):
                    raise ConfigError(
                        f"{ctx}.parameters.{k}: must be a number or string, got {quote(v)}"
                    )
            if modes is not None:
                params["modes"] = modes
            if level_rule is not None:
                params["level_rule"] = level_rule
            return make_scenario(name, **params)
        m = _modes(modes)
        span = get_number(d, "span_m", ctx, default=DEFAULT_SPAN_M, gt=0.0)
        if "sensors" in d:
            ids, xs = [], []
            for i, s in enumerate(get_list(d, "sensors", ctx)):
                c = f"{ctx}.sensors[{i}]"
                sm = require_mapping(s, c)
                check_unknown_keys(sm, ["id", "x_m", "axes"], c)
                ids.append(get_str(sm, "id", c))
                xs.append(get_number(sm, "x_m", c, ge=0.0, le=span))
        else:
            ids, x_arr = default_sensors(span)
            xs = list(x_arr)
        msg = get_str(d, "message_type", ctx, default="AccelerationBlock",
                      choices=list(_MESSAGE_ALIASES))
        viv = [_viv_from_mapping(v, f"{ctx}.viv[{i}]", m)
               for i, v in enumerate(get_list(d, "viv", ctx, default=[]))]
        faults = [_fault_from_mapping(f, f"{ctx}.faults[{i}]")
                  for i, f in enumerate(get_list(d, "faults", ctx, default=[]))]
        gravity = d.get("include_gravity", False)
        if not isinstance(gravity, bool):
            raise ConfigError(f"{ctx}.include_gravity: must be true or false, got {quote(gravity)}")
        offsets: Any = d.get("offsets_ms2", 0.0)
        if isinstance(offsets, list):
            offsets = [get_number({"o": v}, "o", f"{ctx}.offsets_ms2") for v in offsets]
        else:
            offsets = get_number(d, "offsets_ms2", ctx, default=0.0)
        seed = get_number(d, "seed", ctx, default=0, ge=0.0)
        if seed != int(seed):
            raise ConfigError(f"{ctx}.seed: must be a whole number, got {seed:g}")
        return synthesize(
            name=get_str(d, "name", ctx),
            duration_s=get_number(d, "duration_s", ctx, gt=0.0),
            sensor_ids=ids,
            x_m=xs,
            fs_hz=get_number(d, "fs_hz", ctx, default=50.0, gt=0.0),
            span_m=span,
            modes=m,
            viv=viv,
            buffeting=_spec_from_mapping(d.get("buffeting", {}), f"{ctx}.buffeting", BuffetingSpec,
                                         ["rms_ms2", "damping_ratio", "mode_weights"]),
            traffic=_spec_from_mapping(d.get("traffic", {}), f"{ctx}.traffic", TrafficSpec,
                                       ["broadband_rms_ms2", "band_hz", "trucks_per_min",
                                        "truck_peak_ms2", "truck_speed_kmh", "truck_decay_s",
                                        "truck_carrier_hz"]),
            noise_rms_ms2=get_number(d, "noise_rms_ms2", ctx, default=5e-4, ge=0.0),
            offsets_ms2=offsets,
            include_gravity=gravity,
            faults=faults,
            jitter_rms_s=get_number(d, "jitter_rms_s", ctx, default=0.0, ge=0.0),
            seed=int(seed),
            level_rule=level_rule,
            message_type=_MESSAGE_ALIASES[msg],
            truth_step_s=get_number(d, "truth_step_s", ctx, default=1.0, gt=0.0),
        )
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(f"{ctx}: {exc}") from None


def load_scenario_file(
    path: str | Path,
    *,
    modes: Sequence[ModeLike] | None = None,
    level_rule: LevelRule | None = None,
) -> SynthResult:
    """Read a scenario YAML file (see :func:`scenario_from_mapping`); errors name the file."""
    p = Path(path)
    data = load_yaml(p)
    try:
        return scenario_from_mapping(data, ctx="", modes=modes, level_rule=level_rule)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {str(exc).lstrip(': ')}") from None
