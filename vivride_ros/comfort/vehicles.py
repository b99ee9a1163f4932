"""Two-axle vehicles and their 13-degree-of-freedom linear model (issue 4).

Degrees of freedom (index: meaning, unit), body motion about the centre of gravity (CG)::

    0 z      body vertical (m, up positive)
    1 theta  body pitch (rad, positive raises the front axle)
    2 phi    body roll  (rad, positive raises the left wheels)
    3 y      body lateral (m, left positive)
    4 psi    body yaw (rad, positive moves the front to the left)
    5..8     wheel vertical z_w1..z_w4 (m)
    9..12    wheel lateral  y_w1..y_w4 (m)

Wheels: 1 front-left (x = +a1, y = +b), 2 front-right (+a1, -b), 3 rear-left (-a2, +b),
4 rear-right (-a2, -b).

The matrices are *derived* from the energy of the connections rather than copied from the
paper, whose printed matrices and wheel equations contain typos (body mass in the wheel
equations). Each spring k (damper c) between two points adds ``k e e^T`` to K (``c e e^T`` to C),
where ``e`` maps the DOFs to the spring elongation (Lagrange's equations for
``V = 1/2 k (e.q)^2``, ``D = 1/2 c (e.qdot)^2``):

* vertical suspension i: ``e.q = z + x_i theta + y_i phi - z_wi``
* vertical tyre i:       ``e.q = z_wi - r_zi``  (r_zi: road + deck displacement under wheel i)
* lateral suspension i:  ``e.q = y + x_i psi - y_wi``
* lateral tyre i:        ``e.q = y_wi - r_yi``

so ``M q'' + C q' + K q = K_r r + C_r r'`` with 8 inputs r = (r_z1..r_z4, r_y1..r_y4).
As in the paper, the lateral suspension acts at the CG level, so the lateral/yaw DOFs are
decoupled from the vertical ones and get no input (the paper models no lateral road or VIV
excitation); they are kept, with their input columns, so that a lateral input can be added.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from vivride_ros.config import (
    CONFIG_DIR,
    ConfigError,
    check_unknown_keys,
    get_number,
    get_str,
    load_yaml,
    require_mapping,
)

N_DOF = 13
DOF_NAMES = (
    "z", "theta", "phi", "y", "psi",
    "z_w1", "z_w2", "z_w3", "z_w4",
    "y_w1", "y_w2", "y_w3", "y_w4",
)
#: Inputs: vertical displacement under wheels 1..4, then lateral 1..4.
N_INPUT = 8

DEFAULT_VEHICLES_PATH = CONFIG_DIR / "vehicles.yaml"


@dataclass(frozen=True)
class Vehicle:
    """Parameters of a two-axle vehicle (SI units; the paper's Table A1)."""

    name: str
    label: str
    m_s_kg: float
    m_t_front_kg: float
    m_t_rear_kg: float
    j_pitch_kgm2: float
    j_roll_kgm2: float
    j_yaw_kgm2: float
    k_sz_front_n_per_m: float
    k_sz_rear_n_per_m: float
    c_sz_front_ns_per_m: float
    c_sz_rear_ns_per_m: float
    k_tz_front_n_per_m: float
    k_tz_rear_n_per_m: float
    c_tz_ns_per_m: float
    k_sy_front_n_per_m: float
    k_sy_rear_n_per_m: float
    c_sy_front_ns_per_m: float
    c_sy_rear_ns_per_m: float
    k_ty_front_n_per_m: float
    k_ty_rear_n_per_m: float
    c_ty_ns_per_m: float
    a1_m: float
    a2_m: float
    b_m: float
    h_s_m: float
    h_v_m: float
    d_s_m: float
    y_s_m: float

    @property
    def wheelbase_m(self) -> float:
        """Axle distance a1 + a2 (m)."""
        return self.a1_m + self.a2_m

    def wheel_x_m(self) -> np.ndarray:
        """Longitudinal wheel positions relative to the CG (m), wheels 1..4."""
        return np.array([self.a1_m, self.a1_m, -self.a2_m, -self.a2_m])

    def wheel_y_m(self) -> np.ndarray:
        """Lateral wheel positions relative to the CG (m, left positive), wheels 1..4."""
        return np.array([self.b_m, -self.b_m, self.b_m, -self.b_m])


# YAML key -> (Vehicle field, scale to SI, kind) ; kind "pos" > 0, "nonneg" >= 0
_YAML_KEYS: dict[str, tuple[str, float, str]] = {
    "m_s_kg": ("m_s_kg", 1.0, "pos"),
    "m_t_front_kg": ("m_t_front_kg", 1.0, "pos"),
    "m_t_rear_kg": ("m_t_rear_kg", 1.0, "pos"),
    "j_pitch_kgm2": ("j_pitch_kgm2", 1.0, "pos"),
    "j_roll_kgm2": ("j_roll_kgm2", 1.0, "pos"),
    "j_yaw_kgm2": ("j_yaw_kgm2", 1.0, "pos"),
    "k_sz_front_kn_per_m": ("k_sz_front_n_per_m", 1e3, "pos"),
    "k_sz_rear_kn_per_m": ("k_sz_rear_n_per_m", 1e3, "pos"),
    "c_sz_front_kns_per_m": ("c_sz_front_ns_per_m", 1e3, "nonneg"),
    "c_sz_rear_kns_per_m": ("c_sz_rear_ns_per_m", 1e3, "nonneg"),
    "k_tz_front_kn_per_m": ("k_tz_front_n_per_m", 1e3, "pos"),
    "k_tz_rear_kn_per_m": ("k_tz_rear_n_per_m", 1e3, "pos"),
    "c_tz_kns_per_m": ("c_tz_ns_per_m", 1e3, "nonneg"),
    "k_sy_front_kn_per_m": ("k_sy_front_n_per_m", 1e3, "pos"),
    "k_sy_rear_kn_per_m": ("k_sy_rear_n_per_m", 1e3, "pos"),
    "c_sy_front_kns_per_m": ("c_sy_front_ns_per_m", 1e3, "nonneg"),
    "c_sy_rear_kns_per_m": ("c_sy_rear_ns_per_m", 1e3, "nonneg"),
    "k_ty_front_kn_per_m": ("k_ty_front_n_per_m", 1e3, "pos"),
    "k_ty_rear_kn_per_m": ("k_ty_rear_n_per_m", 1e3, "pos"),
    "c_ty_kns_per_m": ("c_ty_ns_per_m", 1e3, "nonneg"),
    "a1_m": ("a1_m", 1.0, "pos"),
    "a2_m": ("a2_m", 1.0, "pos"),
    "b_m": ("b_m", 1.0, "pos"),
    "h_s_m": ("h_s_m", 1.0, "nonneg"),
    "h_v_m": ("h_v_m", 1.0, "nonneg"),
    "d_s_m": ("d_s_m", 1.0, "nonneg"),
    "y_s_m": ("y_s_m", 1.0, "nonneg"),
}
assert {f for f, _, _ in _YAML_KEYS.values()} | {"name", "label"} == {f.name for f in fields(Vehicle)}


def vehicle_from_mapping(name: str, data: object, ctx: str) -> Vehicle:
    """Build a :class:`Vehicle` from one YAML mapping, converting kN to N; errors name ``ctx``."""
    data = require_mapping(data, ctx)
    check_unknown_keys(data, ["label", *_YAML_KEYS], ctx)
    values: dict[str, object] = {"name": name, "label": get_str(data, "label", ctx, default=name)}
    for key, (field_name, scale, kind) in _YAML_KEYS.items():
        if kind == "pos":
            v = get_number(data, key, ctx, gt=0.0)
        else:
            v = get_number(data, key, ctx, ge=0.0)
        values[field_name] = v * scale
    return Vehicle(**values)  # type: ignore[arg-type]


_CACHE: dict[Path | None, dict[str, Vehicle]] = {}


def load_vehicles(path: str | Path | None = None) -> dict[str, Vehicle]:
    """Load and validate ``config/vehicles.yaml`` (or ``path``); returns name -> Vehicle.

    Raises :class:`ConfigError` naming the file and key for any invalid entry.
    """
    p = Path(path) if path is not None else DEFAULT_VEHICLES_PATH
    key = p.resolve() if path is not None else None  # default: skip the filesystem lookup
    if key in _CACHE:
        return dict(_CACHE[key])
    data = load_yaml(p)
    try:
        check_unknown_keys(data, ["vehicles"], "")
        vehicles_raw = require_mapping(data.get("vehicles"), "vehicles")
        if not vehicles_raw:
            raise ConfigError("vehicles: must define at least one vehicle")
        out = {
            str(n): vehicle_from_mapping(str(n), v, f"vehicles.{n}") for n, v in vehicles_raw.items()
        }
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    _CACHE[key] = out
    return dict(out)


def get_vehicle(vehicle: str | Vehicle, path: str | Path | None = None) -> Vehicle:
    """Return ``vehicle`` itself or the named vehicle from the vehicles file.

    Raises ValueError naming the unknown vehicle and the known names.
    """
    if isinstance(vehicle, Vehicle):
        return vehicle
    known = _CACHE.get(None) if path is None else None
    if known is None:
        known = load_vehicles(path)
    if vehicle in known:
        return known[vehicle]
    if vehicle not in known:
        raise ValueError(f"unknown vehicle {vehicle!r}; known vehicles: {', '.join(known)}")
    return known[vehicle]


@dataclass(frozen=True)
class VehicleMatrices:
    """``M q'' + C q' + K q = K_r r + C_r r'`` for the 13 DOFs and 8 wheel inputs (SI)."""

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    K_r: np.ndarray
    C_r: np.ndarray


def assemble_matrices(vehicle: Vehicle) -> VehicleMatrices:
    """Assemble M, C, K and the input matrices from the connections (see module docstring).

    Each spring/damper with elongation ``e.q - r`` adds ``k e e^T`` to K and ``k e`` to the
    input column of r (Lagrange's equations of the quadratic potential / dissipation).
    """
    v = vehicle
    m_t = [v.m_t_front_kg, v.m_t_front_kg, v.m_t_rear_kg, v.m_t_rear_kg]
    M = np.diag(
        [v.m_s_kg, v.j_pitch_kgm2, v.j_roll_kgm2, v.m_s_kg, v.j_yaw_kgm2, *m_t, *m_t]
    ).astype(float)
    K = np.zeros((N_DOF, N_DOF))
    C = np.zeros((N_DOF, N_DOF))
    K_r = np.zeros((N_DOF, N_INPUT))
    C_r = np.zeros((N_DOF, N_INPUT))
    xs, ys = v.wheel_x_m(), v.wheel_y_m()
    front = [True, True, False, False]

    def connect(elong: dict[int, float], k: float, c: float, input_col: int | None = None) -> None:
        """Add a spring-damper whose elongation is sum(coeff * q[dof]) - r[input_col]."""
        e = np.zeros(N_DOF)
        for dof, coeff in elong.items():
            e[dof] = coeff
        K[:] += k * np.outer(e, e)
        C[:] += c * np.outer(e, e)
        if input_col is not None:
            K_r[:, input_col] += k * e
            C_r[:, input_col] += c * e

    for i in range(4):
        ksz = v.k_sz_front_n_per_m if front[i] else v.k_sz_rear_n_per_m
        csz = v.c_sz_front_ns_per_m if front[i] else v.c_sz_rear_ns_per_m
        ktz = v.k_tz_front_n_per_m if front[i] else v.k_tz_rear_n_per_m
        ksy = v.k_sy_front_n_per_m if front[i] else v.k_sy_rear_n_per_m
        csy = v.c_sy_front_ns_per_m if front[i] else v.c_sy_rear_ns_per_m
        kty = v.k_ty_front_n_per_m if front[i] else v.k_ty_rear_n_per_m
        connect({0: 1.0, 1: xs[i], 2: ys[i], 5 + i: -1.0}, ksz, csz)  # vertical suspension
        connect({5 + i: 1.0}, ktz, v.c_tz_ns_per_m, i)  # vertical tyre, input r_z,i
        connect({3: 1.0, 4: xs[i], 9 + i: -1.0}, ksy, csy)  # lateral suspension
        connect({9 + i: 1.0}, kty, v.c_ty_ns_per_m, 4 + i)  # lateral tyre, input r_y,i
    return VehicleMatrices(M=M, C=C, K=K, K_r=K_r, C_r=C_r)


def natural_frequencies_hz(vehicle: Vehicle) -> np.ndarray:
    """Undamped natural frequencies (Hz, ascending): sqrt of eig(K, M) / 2 pi."""
    mats = assemble_matrices(vehicle)
    import scipy.linalg

    w2 = scipy.linalg.eigh(mats.K, mats.M, eigvals_only=True)
    return np.sqrt(np.clip(w2, 0.0, None)) / (2.0 * np.pi)


def modes(vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """Undamped modes: (frequencies_hz ascending, mass-normalised mode shapes as columns)."""
    import scipy.linalg

    mats = assemble_matrices(vehicle)
    w2, phi = scipy.linalg.eigh(mats.K, mats.M)
    return np.sqrt(np.clip(w2, 0.0, None)) / (2.0 * np.pi), phi


# ----------------------------------------------------------------------------- outputs
#: The axes the model produces (names of the ISO 2631-1 module's ``AXES``).
OUTPUT_AXES = (
    "seat_x", "seat_y", "seat_z", "seat_rx", "seat_ry", "seat_rz",
    "backrest_x", "backrest_y", "backrest_z", "floor_x", "floor_y", "floor_z",
)
KINEMATICS = ("paper", "seat_point")


def output_matrix(vehicle: Vehicle, kinematics: str = "paper") -> np.ndarray:
    """Matrix G (12 x 13) with ``a_axes = G q''`` (m/s^2 translational, rad/s^2 rotational).

    ``kinematics="paper"`` (default, the paper's eq. 33): vertical and lateral accelerations
    at the body's CG; pitch and roll converted to the seat's translational axes with the seat
    height h_s: ``seat_x = backrest_x = h_s theta''``, ``seat_y = backrest_y = y'' - h_s phi''``,
    ``seat_z = backrest_z = floor_z = z''``, rotations ``seat_rx = phi''``,
    ``seat_ry = theta''``, ``seat_rz = psi''``; floor_x = 0, floor_y = y''.

    ``kinematics="seat_point"``: the verticals are taken at the driver's seat point instead,
    ``z'' + d_s theta'' + y_s phi''`` (seat, backrest and floor), which adds the pitch and roll
    lever arms and raises the road-only OVTV considerably.
    """
    if kinematics not in KINEMATICS:
        raise ValueError(f"kinematics must be one of {', '.join(KINEMATICS)}, got {kinematics!r}")
    G = np.zeros((len(OUTPUT_AXES), N_DOF))
    row = {n: i for i, n in enumerate(OUTPUT_AXES)}
    hs = vehicle.h_s_m
    vertical = np.zeros(N_DOF)
    vertical[0] = 1.0
    if kinematics == "seat_point":
        vertical[1] = vehicle.d_s_m
        vertical[2] = vehicle.y_s_m
    for ax in ("seat_z", "backrest_z", "floor_z"):
        G[row[ax]] = vertical
    for ax in ("seat_x", "backrest_x"):
        G[row[ax], 1] = hs
    for ax in ("seat_y", "backrest_y"):
        G[row[ax], 3] = 1.0
        G[row[ax], 2] = -hs
    G[row["floor_y"], 3] = 1.0
    G[row["seat_rx"], 2] = 1.0
    G[row["seat_ry"], 1] = 1.0
    G[row["seat_rz"], 4] = 1.0
    return G


def acceleration_transfer(
    vehicle: Vehicle, freq_hz: np.ndarray, kinematics: str = "paper", *, vertical_only: bool = True
) -> np.ndarray:
    """Complex transfer functions from wheel input displacement to axis acceleration.

    Returns ``H`` of shape (n_freq, 12 axes, 4 or 8 inputs): ``A_axes(f) = H(f) R(f)``, with
    ``H = -w^2 G (-w^2 M + i w C + K)^-1 (K_r + i w C_r)``, w = 2 pi f (frequency-domain form
    of the equations of motion). ``vertical_only`` keeps only the four vertical inputs.
    """
    f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
    mats = assemble_matrices(vehicle)
    G = output_matrix(vehicle, kinematics)
    n_in = 4 if vertical_only else N_INPUT
    w = 2.0 * np.pi * f
    Z = (
        -(w**2)[:, None, None] * mats.M
        + 1j * w[:, None, None] * mats.C
        + mats.K[None, :, :]
    )
    F = mats.K_r[None, :, :n_in] + 1j * w[:, None, None] * mats.C_r[None, :, :n_in]
    Q = np.linalg.solve(Z, F)
    return -(w**2)[:, None, None] * np.einsum("ad,fdi->fai", G, Q)
